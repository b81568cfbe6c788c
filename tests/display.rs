//! The tev client against a fake viewer on 127.0.0.1: what it receives decodes to the
//! image sent, big images arrive in several packets, and a viewer that is missing, goes
//! away or stops reading costs the render one warning and no more.
//!
//! The decoder here is written from the protocol, apart from the encoder it checks.

mod common;

use rayfile::display::{Display, DisplayError, DisplaySink, MAX_FLOATS_PER_PACKET};
use std::io::{ErrorKind, Read};
use std::net::{TcpListener, TcpStream};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

#[derive(Debug)]
struct Create {
    grab_focus: bool,
    name: String,
    width: i32,
    height: i32,
    channels: Vec<String>,
}

#[derive(Debug)]
struct Update {
    name: String,
    channels: Vec<String>,
    x: i32,
    y: i32,
    width: i32,
    height: i32,
    offsets: Vec<i64>,
    strides: Vec<i64>,
    values: Vec<f32>,
}

#[derive(Debug)]
enum Packet {
    Create(Create),
    Update(Update),
}

/// Reads one packet's fields in order.
struct Fields<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Fields<'_> {
    fn take(&mut self, n: usize) -> &[u8] {
        assert!(self.at + n <= self.bytes.len(), "a field runs past the end of the packet");
        let out = &self.bytes[self.at..self.at + n];
        self.at += n;
        out
    }
    fn u8(&mut self) -> u8 {
        self.take(1)[0]
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take(4).try_into().expect("4 bytes"))
    }
    fn i64(&mut self) -> i64 {
        i64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take(4).try_into().expect("4 bytes"))
    }
    fn string(&mut self) -> String {
        let rest = &self.bytes[self.at..];
        let end = rest.iter().position(|&b| b == 0).expect("a string ends with a NUL");
        let s = String::from_utf8(rest[..end].to_vec()).expect("UTF-8");
        self.at += end + 1;
        s
    }
    fn strings(&mut self, n: i32) -> Vec<String> {
        (0..n).map(|_| self.string()).collect()
    }
}

/// Decodes a whole packet, length field included, and checks that nothing is left over.
fn decode(bytes: &[u8]) -> Packet {
    let mut f = Fields { bytes, at: 0 };
    assert_eq!(f.i32() as usize, bytes.len(), "the length counts the whole packet");
    let packet = match f.u8() {
        4 => {
            let grab_focus = f.u8() == 1;
            let name = f.string();
            let (width, height) = (f.i32(), f.i32());
            let n = f.i32();
            Packet::Create(Create { grab_focus, name, width, height, channels: f.strings(n) })
        }
        6 => {
            assert_eq!(f.u8(), 0, "updates do not grab focus");
            let name = f.string();
            let n = f.i32();
            let channels = f.strings(n);
            let (x, y, width, height) = (f.i32(), f.i32(), f.i32(), f.i32());
            let offsets: Vec<i64> = (0..n).map(|_| f.i64()).collect();
            let strides: Vec<i64> = (0..n).map(|_| f.i64()).collect();
            let pixels = i64::from(width) * i64::from(height);
            let count =
                (0..n as usize).map(|c| offsets[c] + (pixels - 1) * strides[c] + 1).max().unwrap_or(0);
            let values = (0..count).map(|_| f.f32()).collect();
            Packet::Update(Update { name, channels, x, y, width, height, offsets, strides, values })
        }
        t => panic!("unexpected packet type {t}"),
    };
    assert_eq!(f.at, bytes.len(), "bytes left over in the packet");
    packet
}

/// Reads length-prefixed packets until the client closes the connection.
fn read_packets(stream: &mut TcpStream) -> Vec<Packet> {
    stream.set_read_timeout(Some(Duration::from_secs(20))).expect("read timeout");
    let mut packets = Vec::new();
    loop {
        let mut len = [0u8; 4];
        match stream.read_exact(&mut len) {
            Ok(()) => {}
            Err(e) if e.kind() == ErrorKind::UnexpectedEof => return packets,
            Err(e) => panic!("reading a packet length: {e}"),
        }
        let len = u32::from_le_bytes(len) as usize;
        assert!(len > 5, "a packet of {len} bytes");
        let mut bytes = vec![0u8; len];
        bytes[..4].copy_from_slice(&(len as u32).to_le_bytes());
        stream.read_exact(&mut bytes[4..]).expect("a whole packet");
        packets.push(decode(&bytes));
    }
}

/// A fake viewer that accepts `connections` connections one after the other and returns
/// the packets of each.
fn viewer(connections: usize) -> (String, JoinHandle<Vec<Vec<Packet>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address").to_string();
    let handle = thread::spawn(move || {
        (0..connections)
            .map(|_| {
                let (mut stream, _) = listener.accept().expect("accept");
                read_packets(&mut stream)
            })
            .collect()
    });
    (addr, handle)
}

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

/// Distinct values for each channel and pixel, varied by `seed`.
fn planes(width: u32, height: u32, channels: usize, seed: f32) -> Vec<Vec<f32>> {
    (0..channels)
        .map(|c| (0..width * height).map(|i| seed + c as f32 * 1e7 + i as f32 * 0.5).collect())
        .collect()
}

fn refs(planes: &[Vec<f32>]) -> Vec<&[f32]> {
    planes.iter().map(Vec::as_slice).collect()
}

/// Checks the create packet and paints the updates that follow it into an image;
/// returns the image (channels in the created order) and how often each pixel was sent.
fn reassemble(
    packets: &[Packet],
    name: &str,
    width: u32,
    height: u32,
    channels: &[String],
) -> (Vec<Vec<f32>>, Vec<u32>) {
    let Some(Packet::Create(create)) = packets.first() else { panic!("the first packet is no CreateImage") };
    assert!(create.grab_focus);
    assert_eq!(create.name, name);
    assert_eq!((create.width, create.height), (width as i32, height as i32));
    assert_eq!(create.channels, channels);
    let pixels = (width * height) as usize;
    let mut image = vec![vec![f32::NAN; pixels]; channels.len()];
    let mut hits = vec![0u32; pixels];
    for packet in &packets[1..] {
        let Packet::Update(u) = packet else { panic!("a second CreateImage on one connection") };
        assert_eq!(u.name, name);
        assert!(
            u.x >= 0 && u.y >= 0 && u.x + u.width <= width as i32 && u.y + u.height <= height as i32,
            "{u:?}"
        );
        assert!(u.values.len() <= MAX_FLOATS_PER_PACKET, "a packet of {} values", u.values.len());
        for i in 0..(u.width * u.height) as usize {
            let (x, y) = (u.x as usize + i % u.width as usize, u.y as usize + i / u.width as usize);
            let pixel = y * width as usize + x;
            hits[pixel] += 1;
            for (c, channel) in u.channels.iter().enumerate() {
                let target = channels.iter().position(|n| n == channel).expect("a created channel");
                image[target][pixel] = u.values[(u.offsets[c] + i as i64 * u.strides[c]) as usize];
            }
        }
    }
    (image, hits)
}

fn count_updates(packets: &[Packet]) -> usize {
    packets.iter().filter(|p| matches!(p, Packet::Update(_))).count()
}

#[test]
fn a_non_square_image_with_many_channels_arrives_whole() {
    let (addr, viewer) = viewer(1);
    let channels = names(&["R", "G", "B", "albedo.R", "normal.X", "depth.Z", "spp.Y"]);
    let (w, h) = (7, 5);
    let mut display = Display::connect(&addr, "scene.rf", w, h, &channels).expect("connects");
    let first = planes(w, h, channels.len(), 0.0);
    let second = planes(w, h, channels.len(), 1000.0);
    display.update(&refs(&first)).expect("first update");
    display.update(&refs(&second)).expect("second update");
    drop(display);

    let received = viewer.join().expect("viewer thread");
    // One image created, then the whole image twice, the second over the first.
    let (image, hits) = reassemble(&received[0], "scene.rf", w, h, &channels);
    assert!(hits.iter().all(|&n| n == 2), "{hits:?}");
    assert_eq!(image, second);
}

#[test]
fn a_large_image_is_split_into_several_packets() {
    let (addr, viewer) = viewer(1);
    let channels = names(&["R", "G", "B", "depth.Z"]);
    let (w, h) = (1100, 700);
    let sent = planes(w, h, channels.len(), 0.25);
    let mut display = Display::connect(&addr, "big", w, h, &channels).expect("connects");
    display.update(&refs(&sent)).expect("update");
    drop(display);

    let received = viewer.join().expect("viewer thread");
    let (image, hits) = reassemble(&received[0], "big", w, h, &channels);
    // 3.08 million values need at least 3 packets of at most 2^20 values.
    assert!(count_updates(&received[0]) >= 3, "{} update packets", count_updates(&received[0]));
    assert!(hits.iter().all(|&n| n == 1));
    assert_eq!(image, sent);
}

#[test]
fn a_region_update_changes_only_that_region() {
    let (addr, viewer) = viewer(1);
    let channels = names(&["R", "G", "B", "normal.X"]);
    let (w, h) = (9, 4);
    let whole = planes(w, h, channels.len(), 0.0);
    let patch = planes(3, 2, channels.len(), -500.0);
    let mut display = Display::connect(&addr, "tiles", w, h, &channels).expect("connects");
    display.update(&refs(&whole)).expect("whole image");
    display.update_region(5, 1, 3, 2, &refs(&patch)).expect("region");
    // A region outside the image is refused before anything is sent.
    assert!(matches!(display.update_region(7, 0, 3, 1, &refs(&patch)), Err(DisplayError::Image(_))));
    drop(display);

    let received = viewer.join().expect("viewer thread");
    let (image, hits) = reassemble(&received[0], "tiles", w, h, &channels);
    let mut expected = whole.clone();
    for (c, plane) in expected.iter_mut().enumerate() {
        for y in 0..2 {
            for x in 0..3 {
                plane[((1 + y) * w + 5 + x) as usize] = patch[c][(y * 3 + x) as usize];
            }
        }
    }
    assert_eq!(image, expected);
    assert_eq!(hits.iter().filter(|&&n| n == 2).count(), 6);
}

#[test]
fn a_reconnect_creates_the_image_again() {
    let (addr, viewer) = viewer(2);
    let channels = names(&["R", "G", "B", "spp.Y"]);
    let (w, h) = (6, 3);
    let sent = planes(w, h, channels.len(), 3.0);
    let mut display = Display::connect(&addr, "again", w, h, &channels).expect("connects");
    display.update(&refs(&sent)).expect("first connection");
    display.reconnect().expect("reconnects");
    display.update(&refs(&sent)).expect("second connection");
    drop(display);

    let received = viewer.join().expect("viewer thread");
    for packets in &received {
        let (image, _) = reassemble(packets, "again", w, h, &channels);
        assert_eq!(image, sent);
    }
}

/// A port on 127.0.0.1 where nothing listens (the system gave it out a moment ago).
fn dead_port() -> String {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("address").port();
    drop(listener);
    port.to_string()
}

#[test]
fn a_missing_viewer_fails_fast_and_warns_once() {
    let port = dead_port();
    let channels = names(&["R", "G", "B"]);
    let start = Instant::now();
    let error = Display::connect(&port, "none", 4, 4, &channels).expect_err("nothing listens");
    assert!(start.elapsed() < Duration::from_secs(2), "took {:?}", start.elapsed());
    assert!(matches!(error, DisplayError::Connect { .. }), "{error:?}");

    let start = Instant::now();
    let mut sink = DisplaySink::new(&port, "none", 4, 4, &channels);
    let image = planes(4, 4, 3, 0.0);
    for _ in 0..5 {
        sink.show(&refs(&image));
    }
    assert!(start.elapsed() < Duration::from_secs(2), "took {:?}", start.elapsed());
    assert!(!sink.is_active());
    let warnings = sink.take_warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    let expected = format!(
        "the display server at 127.0.0.1:{port} is not reachable (connection refused); rendering goes on without it"
    );
    assert_eq!(warnings[0], expected);
    sink.show(&refs(&image));
    assert!(sink.take_warnings().is_empty());
}

#[test]
fn a_viewer_that_hangs_up_mid_render_costs_one_warning() {
    // Rust programs ignore SIGPIPE, but a host that embeds the library may not: restore
    // the default (which ends the process), so this test dies if a write raises it.
    // SAFETY: installs the default disposition; no handler runs.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address").to_string();
    let hang_up = thread::spawn(move || {
        let (mut stream, _) = listener.accept().expect("accept");
        // Take part of the first packet, then go away with the rest unread.
        let mut some = [0u8; 64];
        let _ = stream.read(&mut some);
    });

    let channels = names(&["R", "G", "B", "albedo.R"]);
    let (w, h) = (512, 512);
    let image = planes(w, h, channels.len(), 0.0);
    let mut sink = DisplaySink::new(&addr, "gone", w, h, &channels);
    assert!(sink.is_active());
    let start = Instant::now();
    // The first writes may still land in the system's buffers; the failure shows on one
    // of the next.
    for _ in 0..100 {
        sink.show(&refs(&image));
        if !sink.is_active() {
            break;
        }
        thread::sleep(Duration::from_millis(10));
    }
    assert!(!sink.is_active(), "the sink never noticed the viewer leave");
    assert!(start.elapsed() < Duration::from_secs(10), "took {:?}", start.elapsed());
    for _ in 0..3 {
        sink.show(&refs(&image));
    }
    let warnings = sink.take_warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].ends_with("; rendering goes on without it"), "{}", warnings[0]);
    hang_up.join().expect("viewer thread");
}

#[test]
fn a_viewer_that_stops_reading_times_out_with_one_warning() {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address").to_string();
    let channels = names(&["R", "G", "B", "depth.Z"]);
    // 64 MiB of values: far more than the system buffers of a connection hold.
    let (w, h) = (2048, 2048);
    let image = planes(w, h, channels.len(), 0.0);
    let mut sink = DisplaySink::new(&addr, "stuck", w, h, &channels);
    // Accepted, never read.
    let (_stuck, _) = listener.accept().expect("accept");
    let start = Instant::now();
    sink.show(&refs(&image));
    let took = start.elapsed();
    assert!(!sink.is_active());
    // The system buffers fill in well under a second, then two seconds without progress.
    assert!(took < Duration::from_secs(5), "took {took:?}");
    let warnings = sink.take_warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("(timed out)"), "{}", warnings[0]);
}

/// The channels of a render's files: `R`, `G`, `B` of the image, then each AOV's from its
/// PFM file beside it.
fn written_channels(dir: &std::path::Path, names: &[String]) -> Vec<Vec<f32>> {
    names
        .iter()
        .map(|name| {
            let (file, c) = match name.split_once('.') {
                None => ("out.pfm".to_string(), ["R", "G", "B"].iter().position(|n| n == name).expect("RGB")),
                Some((aov, ch)) => {
                    let c = ["R", "G", "B"]
                        .iter()
                        .chain(&["X", "Y", "Z"])
                        .position(|n| *n == ch)
                        .expect("a channel");
                    let c = if aov == "depth" || aov == "spp" { 0 } else { c % 3 };
                    (format!("out.{aov}.pfm"), c)
                }
            };
            let img = rayfile::film::Image::read_pfm(&dir.join(file)).expect("a written file");
            img.pixels.iter().map(|p| p[c]).collect()
        })
        .collect()
}

/// A real render with `--display-server`: the viewer gets the image created with the
/// image's and the AOVs' channels, then one update after every pass, the last of which
/// is the image written.
#[test]
fn a_render_shows_every_pass_and_ends_with_the_image_written() {
    let (addr, viewer) = viewer(1);
    let dir = std::env::temp_dir().join(format!("rayfile-test-display-render-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cornell-spheres.ray");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .arg("render")
        .arg(&scene)
        .args(["--resolution", "24x18", "--samples", "1", "-q", "-o", "out.pfm"])
        .args(["--aov", "depth,albedo,spp,normal", "--display-server", &addr])
        .current_dir(&dir)
        .output()
        .expect("run rayfile");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && err.is_empty(), "{err}");
    let received = viewer.join().expect("viewer thread");
    let channels = names(&[
        "R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "normal.X", "normal.Y", "normal.Z", "depth.Z",
        "spp.Y",
    ]);
    let (image, hits) = reassemble(&received[0], "out.pfm", 24, 18, &channels);
    // 16 samples per pixel in passes of 1, 2, 4, 8 and 1: five updates of the whole image.
    assert_eq!(count_updates(&received[0]), 5);
    assert!(hits.iter().all(|&n| n == 5), "{hits:?}");
    let written = written_channels(&dir, &channels);
    for (c, name) in channels.iter().enumerate() {
        assert!(image[c] == written[c], "the last {name} shown is not the one written");
    }
    assert!(image[10].iter().all(|&n| n == 16.0), "spp");
}

/// A render whose viewer is not there ends as it would without one, with one warning.
#[test]
fn a_render_without_its_viewer_warns_once_and_goes_on() {
    let port = dead_port();
    let dir = std::env::temp_dir().join(format!("rayfile-test-display-none-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cornell.ray");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .arg("render")
        .arg(&scene)
        .args(["--resolution", "24x18", "--samples", "1", "-q", "-o", "out.pfm"])
        .args(["--display-server", &format!("127.0.0.1:{port}")])
        .current_dir(&dir)
        .output()
        .expect("run rayfile");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let expected = format!(
        "warning: the display server at 127.0.0.1:{port} is not reachable (connection refused); rendering goes on without it\n"
    );
    assert_eq!(err, expected);
    let img = rayfile::film::Image::read_pfm(&dir.join("out.pfm")).expect("the image");
    assert!(img.mean() > 0.0);
}

/// A denoised render shows its passes, then the denoised image last: created again with
/// the noisy image as a layer, as the EXR file holds them, and equal to the files written.
#[test]
fn a_denoised_render_shows_the_denoised_image_last() {
    if !common::has_denoiser("a_denoised_render_shows_the_denoised_image_last") {
        return;
    }
    let (addr, viewer) = viewer(1);
    let dir = common::temp_dir("display-denoised");
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cornell.ray");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .arg("render")
        .arg(&scene)
        .args(["--resolution", "32x24", "--samples", "1", "-q", "-o", "out.pfm"])
        .args(["--denoise", "--display-server", &addr])
        .current_dir(&dir)
        .output()
        .expect("run rayfile");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && err.is_empty(), "{err}");
    let received = viewer.join().expect("viewer thread");
    let packets = &received[0];
    let last = packets.iter().rposition(|p| matches!(p, Packet::Create(_))).expect("a CreateImage");
    assert!(last > 0, "the passes were not shown before the denoised image");
    let channels = names(&[
        "R", "G", "B", "noisy.R", "noisy.G", "noisy.B", "albedo.R", "albedo.G", "albedo.B", "normal.X",
        "normal.Y", "normal.Z",
    ]);
    let (image, hits) = reassemble(&packets[last..], "out.pfm", 32, 24, &channels);
    assert!(hits.iter().all(|&n| n == 1), "{hits:?}");
    let file = |name: &str| rayfile::film::Image::read_pfm(&dir.join(name)).expect("a written file");
    for (offset, name) in [(0, "out.pfm"), (3, "out.noisy.pfm"), (6, "out.albedo.pfm"), (9, "out.normal.pfm")]
    {
        let written = file(name);
        for c in 0..3 {
            let plane: Vec<f32> = written.pixels.iter().map(|p| p[c]).collect();
            assert!(image[offset + c] == plane, "{} shown is not {name}", channels[offset + c]);
        }
    }
}
