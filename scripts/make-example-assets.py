#!/usr/bin/env python3
"""Writes the files the example scenes name: examples/meshes/knot.ply, a (2, 3) torus
knot as a tube of triangle strips (binary little-endian PLY, a `tristrips` element, as
scanners wrote), and examples/textures/tiles.png, floor tiles. Only the standard
library; the same bytes every run."""

import math
import struct
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def knot_point(t):
    """The (2, 3) torus knot, in the scene's units, centred at the origin."""
    r = 2.0 + math.cos(3.0 * t)
    return (0.17 * r * math.cos(2.0 * t), 0.17 * r * math.sin(2.0 * t), -0.17 * math.sin(3.0 * t))


def sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def unit(a):
    n = math.sqrt(sum(x * x for x in a))
    return tuple(x / n for x in a)


def knot_ply(segments=160, sides=12, radius=0.06):
    """A tube around the knot: a ring of `sides` vertices per segment, and one strip
    per band between two rings, strips separated by -1."""
    vertices = []
    for i in range(segments):
        t = 2.0 * math.pi * i / segments
        h = 1e-3
        p, ahead, behind = knot_point(t), knot_point(t + h), knot_point(t - h)
        tangent = unit(sub(ahead, behind))
        # The Frenet frame: the knot bends everywhere, and the frame closes on itself.
        bend = sub(sub(ahead, p), sub(p, behind))
        normal = unit(cross(cross(tangent, bend), tangent))
        binormal = cross(tangent, normal)
        for j in range(sides):
            a = 2.0 * math.pi * j / sides
            d = tuple(math.cos(a) * n + math.sin(a) * b for n, b in zip(normal, binormal))
            vertices.append(tuple(c + radius * e for c, e in zip(p, d)))
    strips = []
    for i in range(segments):
        ring, nxt = i * sides, ((i + 1) % segments) * sides
        for j in range(sides + 1):
            # Next ring first: the triangles' normals then point out of the tube.
            strips += [nxt + j % sides, ring + j % sides]
        strips.append(-1)
    strips.pop()
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment a (2, 3) torus knot, written by scripts/make-example-assets.py\n"
        f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
        "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
    )
    body = b"".join(struct.pack("<3f", *v) for v in vertices)
    body += struct.pack("<i", len(strips)) + struct.pack(f"<{len(strips)}i", *strips)
    return header.encode() + body


def png(width, height, rows):
    """An 8-bit RGB PNG of `rows` (each a bytes of width * 3)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    raw = b"".join(b"\x00" + r for r in rows)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")


def tiles(size=128, tile=32):
    """Two tones of terracotta in a checker, with light grout between the tiles."""
    rows = []
    for y in range(size):
        row = bytearray()
        for x in range(size):
            if x % tile < 2 or y % tile < 2:
                row += bytes((200, 195, 185))
            elif (x // tile + y // tile) % 2:
                row += bytes((170, 85, 50))
            else:
                row += bytes((120, 60, 40))
        rows.append(bytes(row))
    return png(size, size, rows)


def main():
    (ROOT / "examples/meshes").mkdir(parents=True, exist_ok=True)
    (ROOT / "examples/textures").mkdir(parents=True, exist_ok=True)
    (ROOT / "examples/meshes/knot.ply").write_bytes(knot_ply())
    (ROOT / "examples/textures/tiles.png").write_bytes(tiles())


if __name__ == "__main__":
    main()
