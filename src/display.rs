//! Showing a render while it renders: a client for the TCP protocol of the tev image
//! viewer.
//!
//! tev listens on 127.0.0.1:14158 unless told otherwise. A client creates an empty image
//! with named channels, then sends rectangles of pixels into it; tev groups channels by
//! the part of their name before the last dot (`R`, `G`, `B` form one layer,
//! `albedo.R`, `albedo.G`, `albedo.B` another, `depth.Z` a third).
//!
//! Packets (integers and floats little-endian; a string is its UTF-8 bytes and a NUL):
//!
//! ```text
//! any packet       u32 length of the whole packet, these 4 bytes included; u8 type; payload
//! CreateImage (4)  u8 grab focus, string image name, i32 width, i32 height,
//!                  i32 channel count, count x string channel name
//! UpdateImage (6)  u8 grab focus, string image name, i32 channel count,
//!                  count x string channel name, i32 x, i32 y, i32 width, i32 height,
//!                  count x i64 offset, count x i64 stride, f32 values
//! ```
//!
//! Type 6 is the third and newest version of the update packet. In it, channel `c`'s value
//! at pixel `i` of the rectangle (row by row, top to bottom) is `values[offset[c] + i *
//! stride[c]]`; this client sends the channels one after the other (offset `c * pixels`,
//! stride 1). tev never answers, so the client only writes.
//!
//! The encoder is this module's own rather than the `tev_client` crate's: that crate
//! asserts (panics) on inconsistent input, writes only to a `TcpStream` it owns (so its
//! bytes cannot be checked without a socket), and wants one buffer for the whole
//! rectangle, which this code would have to assemble anyway. The two packets above are a
//! few dozen lines, return errors instead, and are tested byte for byte.
//!
//! A dead or stuck viewer must not stall a render: connecting gives up after
//! [`CONNECT_TIMEOUT`], sending fails once the viewer took no byte for [`WRITE_TIMEOUT`], and
//! no packet holds more than [`MAX_FLOATS_PER_PACKET`] values. Writes to a closed
//! connection return an error, not a SIGPIPE (the standard library sends with
//! `MSG_NOSIGNAL` or sets `SO_NOSIGPIPE`). [`DisplaySink`] wraps a [`Display`] for a
//! render loop that must never fail because of the viewer.

use std::io::{self, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

/// The port tev listens on by default.
pub const DEFAULT_PORT: u16 = 14158;
/// How long connecting to the viewer may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(1);
/// How long the viewer may take no data at all before sending fails.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// How long one write call may block. Far below [`WRITE_TIMEOUT`]: a blocked call that
/// gets a few bytes through returns only at its timeout, so with calls as long as
/// `WRITE_TIMEOUT` a viewer that stopped reading (while the system's buffers still grow)
/// held a render for several times that.
const WRITE_SLICE: Duration = Duration::from_millis(100);
/// The most values (floats, all channels together) that one update packet carries, so
/// that tev never has to buffer a huge packet (this is 4 MiB of data).
pub const MAX_FLOATS_PER_PACKET: usize = 1 << 20;

const CREATE_IMAGE: u8 = 4;
const UPDATE_IMAGE_V3: u8 = 6;

/// Why talking to the viewer failed.
#[derive(Debug, thiserror::Error)]
pub enum DisplayError {
    /// The address is neither `HOST:PORT` nor a port.
    #[error("the display server address {0:?} is neither HOST:PORT nor a port")]
    Address(String),
    /// Nothing answered at the address.
    #[error("the display server at {addr} is not reachable ({})", reason(.source))]
    Connect {
        /// The address, as `HOST:PORT`.
        addr: String,
        /// What the system said.
        #[source]
        source: io::Error,
    },
    /// A write failed or timed out; the connection is closed.
    #[error("sending the image to the display server at {addr} failed ({})", reason(.source))]
    Send {
        /// The address, as `HOST:PORT`.
        addr: String,
        /// What the system said.
        #[source]
        source: io::Error,
    },
    /// An earlier failure closed the connection and nothing reconnected since.
    #[error("the connection to the display server at {addr} was closed by an earlier failure")]
    Closed {
        /// The address, as `HOST:PORT`.
        addr: String,
    },
    /// The image, its names, or the pixels given do not fit the protocol or each other.
    #[error("{0}")]
    Image(String),
}

/// A short, lower-case reason for messages: "connection refused" reads better in a
/// sentence than "Connection refused (os error 111)".
fn reason(e: &io::Error) -> String {
    use io::ErrorKind as K;
    match e.kind() {
        K::WouldBlock | K::TimedOut => "timed out".to_string(),
        k @ (K::ConnectionRefused
        | K::ConnectionReset
        | K::ConnectionAborted
        | K::BrokenPipe
        | K::NotConnected
        | K::AddrNotAvailable
        | K::HostUnreachable
        | K::NetworkUnreachable
        | K::WriteZero) => k.to_string(),
        _ => e.to_string(),
    }
}

/// A rectangle of pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Rect {
    x: u32,
    y: u32,
    width: u32,
    height: u32,
}

/// A connection to a tev viewer that shows one image of a render.
#[derive(Debug)]
pub struct Display {
    /// `HOST:PORT`, for reconnecting and for messages.
    addr: String,
    /// `None` after a failed write: the viewer may hold half a packet, so nothing more
    /// may go over that connection.
    stream: Option<TcpStream>,
    image_name: String,
    width: u32,
    height: u32,
    channels: Vec<String>,
    /// Whether this connection has created the image in the viewer.
    created: bool,
    /// The packet being built, kept to spare an allocation per packet.
    packet: Vec<u8>,
}

impl Display {
    /// Connects to `addr` ("HOST:PORT"; a bare port means 127.0.0.1) for an image of
    /// `width` x `height` pixels with the given channels.
    ///
    /// Connecting gives up after [`CONNECT_TIMEOUT`] for each address of the host (a bare
    /// port or an IP address has one), and sending once the viewer took no byte for
    /// [`WRITE_TIMEOUT`], so a dead viewer never stalls a render for long (looking up a
    /// host name is the system's affair and has no such limit). Nothing is sent until the
    /// first [`Display::update`].
    pub fn connect(
        addr: &str,
        image_name: &str,
        width: u32,
        height: u32,
        channels: &[String],
    ) -> Result<Display, DisplayError> {
        let addr = normalize_address(addr)?;
        check_image(image_name, width, height, channels)?;
        let stream = open(&addr)?;
        Ok(Display {
            addr,
            stream: Some(stream),
            image_name: image_name.to_string(),
            width,
            height,
            channels: channels.to_vec(),
            created: false,
            packet: Vec::new(),
        })
    }

    /// The viewer's address, as `HOST:PORT`.
    pub fn address(&self) -> &str {
        &self.addr
    }

    /// Sends the image so far: `planes[c]` is channel `c`'s `width * height` values, rows
    /// top to bottom.
    ///
    /// The first call on a connection creates the image in the viewer (with all channel
    /// names; an image of that name already there is replaced), then sends the pixels in
    /// bands of rows (or tiles, for very wide images) of at most
    /// [`MAX_FLOATS_PER_PACKET`] values each. After a failed write the connection is
    /// closed and every later call fails with [`DisplayError::Closed`] until
    /// [`Display::reconnect`].
    pub fn update(&mut self, planes: &[&[f32]]) -> Result<(), DisplayError> {
        self.update_region(0, 0, self.width, self.height, planes)
    }

    /// Sends the rectangle of `width` x `height` pixels whose top left corner is at
    /// (`x`, `y`): `planes[c]` is channel `c`'s `width * height` values of it, rows top to
    /// bottom. Otherwise as [`Display::update`].
    pub fn update_region(
        &mut self,
        x: u32,
        y: u32,
        width: u32,
        height: u32,
        planes: &[&[f32]],
    ) -> Result<(), DisplayError> {
        let region = Rect { x, y, width, height };
        self.check_region(region, planes)?;
        if self.stream.is_none() {
            return Err(DisplayError::Closed { addr: self.addr.clone() });
        }
        if !self.created {
            encode_create(&mut self.packet, &self.image_name, self.width, self.height, &self.channels)?;
            self.send()?;
            self.created = true;
        }
        for tile in tiles(width, height, self.channels.len(), MAX_FLOATS_PER_PACKET) {
            encode_update(&mut self.packet, &self.image_name, &self.channels, region, planes, tile)?;
            self.send()?;
        }
        Ok(())
    }

    /// Gives the image the channels `channels` instead of those it had: the next update
    /// creates it again with them, replacing the image of that name in the viewer.
    pub fn set_channels(&mut self, channels: &[String]) -> Result<(), DisplayError> {
        check_image(&self.image_name, self.width, self.height, channels)?;
        self.channels = channels.to_vec();
        self.created = false;
        Ok(())
    }

    /// Closes the connection (if open) and opens a new one; the next update creates the
    /// image again, so a viewer that was restarted shows it whole.
    pub fn reconnect(&mut self) -> Result<(), DisplayError> {
        self.stream = None;
        self.created = false;
        self.stream = Some(open(&self.addr)?);
        Ok(())
    }

    fn check_region(&self, r: Rect, planes: &[&[f32]]) -> Result<(), DisplayError> {
        let fits = |start: u32, len: u32, size: u32| start.checked_add(len).is_some_and(|end| end <= size);
        if !fits(r.x, r.width, self.width) || !fits(r.y, r.height, self.height) {
            return Err(DisplayError::Image(format!(
                "the region {}x{} at ({}, {}) is not inside the {}x{} image",
                r.width, r.height, r.x, r.y, self.width, self.height
            )));
        }
        if planes.len() != self.channels.len() {
            return Err(DisplayError::Image(format!(
                "{} planes were given for an image of {} channels",
                planes.len(),
                self.channels.len()
            )));
        }
        let pixels = r.width as usize * r.height as usize;
        if let Some((c, plane)) = planes.iter().enumerate().find(|(_, p)| p.len() != pixels) {
            return Err(DisplayError::Image(format!(
                "the plane of channel {} holds {} values, not {}x{} = {pixels}",
                self.channels[c],
                plane.len(),
                r.width,
                r.height
            )));
        }
        Ok(())
    }

    /// Writes the packet built; on failure closes the connection.
    fn send(&mut self) -> Result<(), DisplayError> {
        let Some(stream) = self.stream.as_mut() else {
            return Err(DisplayError::Closed { addr: self.addr.clone() });
        };
        if let Err(source) = write_patiently(stream, &self.packet) {
            self.stream = None;
            self.created = false;
            return Err(DisplayError::Send { addr: self.addr.clone(), source });
        }
        Ok(())
    }
}

/// Writes all of `bytes`, failing once no byte went through for [`WRITE_TIMEOUT`]: a
/// slow viewer is waited for, a stuck one is not.
fn write_patiently(stream: &mut TcpStream, mut bytes: &[u8]) -> io::Result<()> {
    let mut progress = Instant::now();
    while !bytes.is_empty() {
        match stream.write(bytes) {
            Ok(0) => return Err(io::ErrorKind::WriteZero.into()),
            Ok(n) => {
                bytes = &bytes[n..];
                progress = Instant::now();
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            // A write timeout shows up as EAGAIN on Unix, as a timeout elsewhere.
            Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {
                if progress.elapsed() >= WRITE_TIMEOUT {
                    return Err(io::ErrorKind::TimedOut.into());
                }
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// `HOST:PORT` from what a user typed; a bare port means this machine.
fn normalize_address(addr: &str) -> Result<String, DisplayError> {
    let addr = addr.trim();
    let bad = || DisplayError::Address(addr.to_string());
    if !addr.is_empty() && addr.bytes().all(|b| b.is_ascii_digit()) {
        let port: u16 = addr.parse().map_err(|_| bad())?;
        return Ok(format!("127.0.0.1:{port}"));
    }
    // The last colon: an IPv6 host is written in brackets, "[::1]:14158".
    let (host, port) = addr.rsplit_once(':').ok_or_else(bad)?;
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(bad());
    }
    Ok(addr.to_string())
}

/// Connects to the first address of `addr` that answers.
fn open(addr: &str) -> Result<TcpStream, DisplayError> {
    let fail = |source| DisplayError::Connect { addr: addr.to_string(), source };
    let targets: Vec<SocketAddr> = addr.to_socket_addrs().map_err(fail)?.collect();
    let mut last = io::Error::new(io::ErrorKind::NotFound, "the host name has no address");
    for target in targets {
        match TcpStream::connect_timeout(&target, CONNECT_TIMEOUT) {
            Ok(stream) => {
                stream.set_write_timeout(Some(WRITE_SLICE)).map_err(fail)?;
                // Small packets (the create packet, narrow tiles) should not wait for an
                // acknowledgement; failing to say so costs only latency.
                let _ = stream.set_nodelay(true);
                return Ok(stream);
            }
            Err(e) => last = e,
        }
    }
    Err(fail(last))
}

/// Checks what the packets will carry: sizes that fit an i32, names without NUL.
fn check_image(image_name: &str, width: u32, height: u32, channels: &[String]) -> Result<(), DisplayError> {
    let max = i32::MAX as u32;
    if width == 0 || height == 0 || width > max || height > max {
        return Err(DisplayError::Image(format!("an image of {width}x{height} pixels cannot be displayed")));
    }
    if channels.is_empty() || channels.len() > max as usize {
        return Err(DisplayError::Image(format!(
            "an image of {} channels cannot be displayed",
            channels.len()
        )));
    }
    for name in std::iter::once(image_name).chain(channels.iter().map(String::as_str)) {
        if name.contains('\0') {
            return Err(DisplayError::Image(format!("the name {name:?} holds a NUL character")));
        }
    }
    Ok(())
}

/// The tiles that cover a `width` x `height` region in packets of at most `max_floats`
/// values for `channels` channels: whole rows where a row fits, else pieces of rows.
/// A single pixel is one tile even if its channels alone exceed the limit.
fn tiles(width: u32, height: u32, channels: usize, max_floats: usize) -> Vec<Rect> {
    if width == 0 || height == 0 {
        return Vec::new();
    }
    let channels = channels.max(1);
    let cols = (max_floats / channels).clamp(1, width as usize);
    let rows = (max_floats / (cols * channels)).clamp(1, height as usize);
    // Both fit a u32: they are at most `width` and `height`.
    let (cols, rows) = (cols as u32, rows as u32);
    let mut out = Vec::new();
    for y in (0..height).step_by(rows as usize) {
        for x in (0..width).step_by(cols as usize) {
            out.push(Rect { x, y, width: cols.min(width - x), height: rows.min(height - y) });
        }
    }
    out
}

/// Starts a packet of `kind`: room for the length, then the type.
fn begin(packet: &mut Vec<u8>, kind: u8) {
    packet.clear();
    packet.extend_from_slice(&[0; 4]);
    packet.push(kind);
}

/// Fills in the length of the packet.
fn finish(packet: &mut [u8]) -> Result<(), DisplayError> {
    let len = u32::try_from(packet.len())
        .map_err(|_| DisplayError::Image(format!("a packet of {} bytes is too long", packet.len())))?;
    packet[..4].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

fn put_str(packet: &mut Vec<u8>, s: &str) {
    packet.extend_from_slice(s.as_bytes());
    packet.push(0);
}

fn put_i32(packet: &mut Vec<u8>, v: i32) {
    packet.extend_from_slice(&v.to_le_bytes());
}

/// A size or coordinate that [`check_image`] and [`Display::check_region`] keep within
/// an i32.
fn coord(v: u32) -> i32 {
    i32::try_from(v).unwrap_or(i32::MAX)
}

/// Builds a CreateImage packet (focus grabbed, so the render comes to the front).
fn encode_create(
    packet: &mut Vec<u8>,
    image_name: &str,
    width: u32,
    height: u32,
    channels: &[String],
) -> Result<(), DisplayError> {
    begin(packet, CREATE_IMAGE);
    packet.push(1);
    put_str(packet, image_name);
    put_i32(packet, coord(width));
    put_i32(packet, coord(height));
    put_i32(packet, coord(channels.len() as u32));
    for name in channels {
        put_str(packet, name);
    }
    finish(packet)
}

/// Builds an UpdateImage packet for `tile` (in the coordinates of `region`) of the
/// planes of `region` (in the image's coordinates). Focus is not grabbed, so that the
/// user can look at another image while the render goes on.
fn encode_update(
    packet: &mut Vec<u8>,
    image_name: &str,
    channels: &[String],
    region: Rect,
    planes: &[&[f32]],
    tile: Rect,
) -> Result<(), DisplayError> {
    let pixels = tile.width as usize * tile.height as usize;
    begin(packet, UPDATE_IMAGE_V3);
    packet.push(0);
    put_str(packet, image_name);
    put_i32(packet, coord(channels.len() as u32));
    for name in channels {
        put_str(packet, name);
    }
    put_i32(packet, coord(region.x + tile.x));
    put_i32(packet, coord(region.y + tile.y));
    put_i32(packet, coord(tile.width));
    put_i32(packet, coord(tile.height));
    for c in 0..channels.len() {
        packet.extend_from_slice(&((c * pixels) as i64).to_le_bytes());
    }
    for _ in channels {
        packet.extend_from_slice(&1i64.to_le_bytes());
    }
    packet.reserve(pixels * channels.len() * 4);
    let (x0, x1) = (tile.x as usize, (tile.x + tile.width) as usize);
    for plane in planes {
        for row in tile.y as usize..(tile.y + tile.height) as usize {
            let start = row * region.width as usize;
            let Some(values) = plane.get(start + x0..start + x1) else {
                return Err(DisplayError::Image("a tile lies outside the planes given".to_string()));
            };
            for v in values {
                packet.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    finish(packet)
}

/// A [`Display`] for a render loop that must go on whatever the viewer does.
///
/// It connects once, when made. The first failure, of connecting or of sending, becomes
/// one warning (see [`DisplaySink::take_warnings`]) and the sink does nothing after
/// that: it does not reconnect, because a connection attempt to a host that drops
/// packets stalls the render for the whole connect timeout each time, and a viewer that
/// comes and goes would fill the log. To see a render in a viewer started later,
/// restart the render (or continue it from a checkpoint).
#[derive(Debug)]
pub struct DisplaySink {
    display: Option<Display>,
    warnings: Vec<String>,
}

impl DisplaySink {
    /// Connects to the viewer at `addr` as [`Display::connect`] does; a failure becomes
    /// a warning.
    pub fn new(addr: &str, image_name: &str, width: u32, height: u32, channels: &[String]) -> DisplaySink {
        let mut sink = DisplaySink { display: None, warnings: Vec::new() };
        match Display::connect(addr, image_name, width, height, channels) {
            Ok(display) => sink.display = Some(display),
            Err(e) => sink.give_up(e),
        }
        sink
    }

    /// Sends the image so far as [`Display::update`] does, if the viewer is still there;
    /// never fails.
    pub fn show(&mut self, planes: &[&[f32]]) {
        if let Some(display) = self.display.as_mut()
            && let Err(e) = display.update(planes)
        {
            self.give_up(e);
        }
    }

    /// Sends a rectangle as [`Display::update_region`] does, if the viewer is still
    /// there; never fails.
    pub fn show_region(&mut self, x: u32, y: u32, width: u32, height: u32, planes: &[&[f32]]) {
        if let Some(display) = self.display.as_mut()
            && let Err(e) = display.update_region(x, y, width, height, planes)
        {
            self.give_up(e);
        }
    }

    /// Shows the whole image with the channels `channels`, which replace those it had
    /// (see [`Display::set_channels`]), if the viewer is still there; never fails.
    pub fn show_with_channels(&mut self, channels: &[String], planes: &[&[f32]]) {
        if let Some(display) = self.display.as_mut()
            && let Err(e) = display.set_channels(channels).and_then(|()| display.update(planes))
        {
            self.give_up(e);
        }
    }

    /// Whether the sink still sends to a viewer.
    pub fn is_active(&self) -> bool {
        self.display.is_some()
    }

    /// The warnings since the last call, for the caller to print (at most one in the
    /// sink's life).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    fn give_up(&mut self, e: DisplayError) {
        self.display = None;
        self.warnings.push(format!("{e}; rendering goes on without it"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn create_packet_is_laid_out_as_tev_reads_it() {
        let mut packet = Vec::new();
        encode_create(&mut packet, "ab", 3, 2, &names(&["R", "n.X"])).expect("encodes");
        #[rustfmt::skip]
        let expected: Vec<u8> = vec![
            27, 0, 0, 0,         // u32 length of the whole packet
            4,                   // u8 type: CreateImage
            1,                   // u8 grab focus
            b'a', b'b', 0,       // image name
            3, 0, 0, 0,          // i32 width
            2, 0, 0, 0,          // i32 height
            2, 0, 0, 0,          // i32 channel count
            b'R', 0,             // channel 0
            b'n', b'.', b'X', 0, // channel 1
        ];
        assert_eq!(packet, expected);
    }

    #[test]
    fn update_packet_is_laid_out_as_tev_reads_it() {
        // The planes of a 2x2 region at (1, 0) of the image; the tile is its bottom row,
        // so the packet is for the 2x1 rectangle at (1, 1).
        let red = [1.0, 2.0, 4.0, 5.0];
        let normal = [11.0, 12.0, 14.0, 15.0];
        let region = Rect { x: 1, y: 0, width: 2, height: 2 };
        let tile = Rect { x: 0, y: 1, width: 2, height: 1 };
        let mut packet = Vec::new();
        encode_update(&mut packet, "ab", &names(&["R", "n.X"]), region, &[&red, &normal], tile)
            .expect("encodes");
        #[rustfmt::skip]
        let expected: Vec<u8> = vec![
            83, 0, 0, 0,             // u32 length of the whole packet
            6,                       // u8 type: UpdateImage, version 3
            0,                       // u8 grab focus
            b'a', b'b', 0,           // image name
            2, 0, 0, 0,              // i32 channel count
            b'R', 0,                 // channel 0
            b'n', b'.', b'X', 0,     // channel 1
            1, 0, 0, 0,              // i32 x
            1, 0, 0, 0,              // i32 y
            2, 0, 0, 0,              // i32 width
            1, 0, 0, 0,              // i32 height
            0, 0, 0, 0, 0, 0, 0, 0,  // i64 offset of channel 0
            2, 0, 0, 0, 0, 0, 0, 0,  // i64 offset of channel 1: after channel 0's 2 values
            1, 0, 0, 0, 0, 0, 0, 0,  // i64 stride of channel 0
            1, 0, 0, 0, 0, 0, 0, 0,  // i64 stride of channel 1
            0x00, 0x00, 0x80, 0x40,  // f32 4.0: R at (1, 1)
            0x00, 0x00, 0xa0, 0x40,  // f32 5.0: R at (2, 1)
            0x00, 0x00, 0x60, 0x41,  // f32 14.0: n.X at (1, 1)
            0x00, 0x00, 0x70, 0x41,  // f32 15.0: n.X at (2, 1)
        ];
        assert_eq!(packet, expected);
    }

    /// Every pixel of the region in exactly one tile, and no tile over the limit unless
    /// it is a single pixel.
    fn check_tiling(width: u32, height: u32, channels: usize, max: usize) -> Vec<Rect> {
        let tiles = tiles(width, height, channels, max);
        let mut hits = vec![0u32; width as usize * height as usize];
        for t in &tiles {
            let floats = t.width as usize * t.height as usize * channels;
            assert!(floats <= max || (t.width == 1 && t.height == 1), "{t:?} holds {floats} values");
            for y in t.y..t.y + t.height {
                for x in t.x..t.x + t.width {
                    hits[(y * width + x) as usize] += 1;
                }
            }
        }
        assert!(hits.iter().all(|&h| h == 1), "{width}x{height}, {channels} channels, max {max}: {tiles:?}");
        tiles
    }

    #[test]
    fn tiles_cover_the_region_once_within_the_limit() {
        // Everything in one packet.
        assert_eq!(check_tiling(7, 5, 4, 1000), vec![Rect { x: 0, y: 0, width: 7, height: 5 }]);
        // Bands of whole rows: 2 rows of 7 pixels x 4 channels = 56 values.
        let bands = check_tiling(7, 5, 4, 60);
        assert_eq!(bands.len(), 3);
        assert!(bands.iter().all(|t| t.x == 0 && t.width == 7));
        // A row longer than the limit: pieces of 3 pixels.
        let pieces = check_tiling(7, 2, 4, 12);
        assert_eq!(pieces.len(), 6);
        assert!(pieces.iter().all(|t| t.height == 1 && t.width <= 3));
        // One pixel's channels over the limit: one pixel per tile.
        assert_eq!(check_tiling(3, 2, 5, 4).len(), 6);
        assert!(tiles(0, 5, 3, 100).is_empty());
        check_tiling(1100, 700, 4, MAX_FLOATS_PER_PACKET);
    }

    #[test]
    fn addresses() {
        assert_eq!(normalize_address("14158").expect("a port"), "127.0.0.1:14158");
        assert_eq!(normalize_address(" localhost:9 ").expect("host and port"), "localhost:9");
        assert_eq!(normalize_address("[::1]:14158").expect("IPv6"), "[::1]:14158");
        for bad in ["", "localhost", "host:", ":14158", "host:70000", "99999", "host:port"] {
            assert!(matches!(normalize_address(bad), Err(DisplayError::Address(_))), "{bad:?}");
        }
    }

    #[test]
    fn images_that_do_not_fit_the_protocol_are_refused() {
        let rgb = names(&["R", "G", "B"]);
        assert!(check_image("render", 4, 3, &rgb).is_ok());
        assert!(check_image("ren\0der", 4, 3, &rgb).is_err());
        assert!(check_image("render", 4, 3, &names(&["R", "G\0"])).is_err());
        assert!(check_image("render", 0, 3, &rgb).is_err());
        assert!(check_image("render", 1 << 31, 3, &rgb).is_err());
        assert!(check_image("render", 4, 3, &[]).is_err());
    }

    #[test]
    fn reasons_read_well_in_a_sentence() {
        let refused = io::Error::from(io::ErrorKind::ConnectionRefused);
        assert_eq!(reason(&refused), "connection refused");
        assert_eq!(reason(&io::Error::from(io::ErrorKind::WouldBlock)), "timed out");
        let e = DisplayError::Connect { addr: "127.0.0.1:14158".into(), source: refused };
        assert_eq!(
            e.to_string(),
            "the display server at 127.0.0.1:14158 is not reachable (connection refused)"
        );
    }
}
