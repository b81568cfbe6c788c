"""A receiver of the tev viewer's protocol, which ``rayfile render --display-server``
speaks: it lets the render engine show every pass as the command line finishes it.

Only the two packets the renderer sends are understood (src/display.rs documents
them): CreateImage (type 4) and UpdateImage version 3 (type 6). Nothing here imports
bpy.
"""

import socket
import struct
import threading

CREATE_IMAGE = 4
UPDATE_IMAGE_V3 = 6


def _string(data, pos):
    end = data.index(b"\0", pos)
    return data[pos:end].decode("utf-8"), end + 1


class Image:
    """The RGB image being received: ``rgb`` holds width x height x 3 floats, rows top
    to bottom; ``frames`` counts the times its last rows arrived (one a pass)."""

    def __init__(self, width, height):
        self.width = width
        self.height = height
        self.rgb = [0.0] * (width * height * 3)
        self.frames = 0

    def update(self, names, x, y, w, h, offsets, strides, values):
        """Store a rectangle; channels other than R, G, B are ignored."""
        for c, name in enumerate(names):
            if name not in ("R", "G", "B"):
                continue
            k = "RGB".index(name)
            off, stride = offsets[c], strides[c]
            for row in range(h):
                base = ((y + row) * self.width + x) * 3 + k
                src = off + row * w * stride
                self.rgb[base : base + 3 * w : 3] = values[src : src + w * stride : stride]
        if y + h == self.height and x + w == self.width:
            self.frames += 1
            return True
        return False


def parse_packet(packet, image):
    """Apply one packet (its type byte first, the length already taken off) to
    ``image`` (None before CreateImage); returns ``(image, whole)``, ``whole`` telling
    that the packet finished an image."""
    kind = packet[0]
    pos = 2  # the type, then "grab focus"
    if kind == CREATE_IMAGE:
        _, pos = _string(packet, pos)
        width, height, _count = struct.unpack_from("<3i", packet, pos)
        return Image(width, height), False
    if kind != UPDATE_IMAGE_V3 or image is None:
        return image, False
    _, pos = _string(packet, pos)
    (count,) = struct.unpack_from("<i", packet, pos)
    pos += 4
    names = []
    for _ in range(count):
        name, pos = _string(packet, pos)
        names.append(name)
    x, y, w, h = struct.unpack_from("<4i", packet, pos)
    pos += 16
    offsets = struct.unpack_from(f"<{count}q", packet, pos)
    pos += 8 * count
    strides = struct.unpack_from(f"<{count}q", packet, pos)
    pos += 8 * count
    n = (len(packet) - pos) // 4
    values = struct.unpack_from(f"<{n}f", packet, pos)
    return image, image.update(names, x, y, w, h, offsets, strides, values)


class Receiver:
    """Listens on 127.0.0.1 at a free port and keeps the latest whole image; a thread
    reads the connection. ``on_frame(image)`` is called (on that thread) after every
    whole image."""

    def __init__(self, on_frame=None):
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(1)
        self.server.settimeout(0.2)
        self.port = self.server.getsockname()[1]
        self.on_frame = on_frame
        self.lock = threading.Lock()
        self.latest = None  # (frames, rgb copy, width, height)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def address(self):
        return f"127.0.0.1:{self.port}"

    def take(self):
        """The latest whole image as ``(frames, rgb, width, height)``, or None."""
        with self.lock:
            return self.latest

    def close(self):
        self._stop.set()
        self.thread.join(5.0)
        self.server.close()

    def _run(self):
        conn = None
        while not self._stop.is_set() and conn is None:
            try:
                conn, _ = self.server.accept()
            except socket.timeout:
                continue
        if conn is None:
            return
        conn.settimeout(0.2)
        buf = bytearray()
        image = None
        with conn:
            while True:
                try:
                    chunk = conn.recv(1 << 20)
                except socket.timeout:
                    if self._stop.is_set():
                        break
                    continue
                if not chunk:
                    break
                buf += chunk
                while len(buf) >= 4:
                    (length,) = struct.unpack_from("<I", buf, 0)
                    if len(buf) < length:
                        break
                    packet = bytes(buf[4:length])
                    del buf[:length]
                    image, whole = parse_packet(packet, image)
                    if whole:
                        with self.lock:
                            self.latest = (image.frames, list(image.rgb), image.width, image.height)
                        if self.on_frame is not None:
                            self.on_frame(image)
