//! Long renders: interrupts, checkpoints and resuming, time limits, parts and merging.
//! These run the built binary, as a user or a render farm would.

mod common;

use common::*;
use rayfile::film::Image;
use rayfile::session::{self, RenderOptions, StopReason, TimeLimit};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Generous: the machine running the tests may be slow and busy.
const TIMEOUT: Duration = Duration::from_secs(600);

fn rayfile(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayfile")).args(args).current_dir(dir).output().expect("run rayfile")
}

fn spawn(dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rayfile")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn ok(out: Output) -> Output {
    assert!(out.status.success(), "rayfile failed: {}", stderr(&out));
    out
}

fn fails(out: Output) -> String {
    assert!(!out.status.success(), "rayfile should have failed: {}", stderr(&out));
    stderr(&out)
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

/// A folder holding the Cornell box scene as `scene.ray`, and `other.ray` with a
/// brighter light (a different scene of the same size).
fn scenes(tag: &str) -> PathBuf {
    let dir = temp_dir(tag);
    let text = std::fs::read_to_string(data("cornell.ray")).expect("read scene");
    std::fs::write(dir.join("scene.ray"), &text).expect("write scene");
    std::fs::write(dir.join("other.ray"), text.replace("17 12 4", "20 14 5")).expect("write scene");
    dir
}

/// Waits until `path` exists or the child ends; true if the file appeared.
fn wait_for_file(child: &mut Child, path: &Path) -> bool {
    let start = Instant::now();
    while start.elapsed() < TIMEOUT {
        if path.exists() {
            return true;
        }
        if child.try_wait().expect("poll child").is_some() {
            return path.exists();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("`{}` did not appear within {TIMEOUT:?}", path.display());
}

fn terminate(child: &Child) {
    let pid = i32::try_from(child.id()).expect("pid");
    // SAFETY: kill() has no memory effects; the pid is our own live child.
    let rc = unsafe { libc::kill(pid, libc::SIGTERM) };
    assert_eq!(rc, 0, "kill failed");
}

fn wait(mut child: Child) -> Output {
    let start = Instant::now();
    while child.try_wait().expect("poll child").is_none() {
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            panic!("rayfile did not finish within {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().expect("collect output")
}

/// Settings of a render long enough to be interrupted: 512 spp in 14 passes, the first
/// of one sample.
const LONG: [&str; 4] = ["--resolution", "40x30", "--samples", "32"];

#[test]
fn interrupted_render_leaves_an_image_and_a_checkpoint_and_resumes_to_the_same_bytes() {
    let dir = scenes("lr-interrupt");
    let args: Vec<&str> = ["render", "scene.ray", "-o", "out.pfm", "--checkpoint", "ck.rfck"]
        .into_iter()
        .chain(["--checkpoint-interval", "0"])
        .chain(LONG)
        .collect();
    let mut child = spawn(&dir, &args);
    // The first checkpoint is written after the first pass: from then on there is an
    // image to keep.
    assert!(wait_for_file(&mut child, &dir.join("ck.rfck")), "no checkpoint was written");
    terminate(&child);
    let out = wait(child);
    let err = stderr(&out);
    assert!(!out.status.success(), "an interrupted render must fail: {err}");
    assert!(err.contains("interrupted"), "{err}");
    assert!(err.contains("of 512 spp"), "{err}");
    let partial = Image::read_pfm(&dir.join("out.pfm")).expect("a valid image after the interrupt");
    assert_eq!((partial.width, partial.height), (40, 30));
    assert!(partial.mean() > 0.0);
    assert!(dir.join("ck.rfck").exists());

    // Resume, then render the same without interruption: the same bytes.
    let resumed = ok(rayfile(&dir, &args));
    assert!(stderr(&resumed).contains("resumed from `ck.rfck`"), "{}", stderr(&resumed));
    let full: Vec<&str> = ["render", "scene.ray", "-o", "full.pfm", "-q"].into_iter().chain(LONG).collect();
    ok(rayfile(&dir, &full));
    assert!(read(&dir.join("out.pfm")) == read(&dir.join("full.pfm")), "the resumed render differs");
    // The interrupted image was a valid, noisier estimate of the same picture.
    let whole = Image::read_pfm(&dir.join("full.pfm")).expect("full image");
    assert!((partial.mean() / whole.mean() - 1.0).abs() < 0.1, "{} vs {}", partial.mean(), whole.mean());

    // A finished render keeps a complete checkpoint: running again renders nothing
    // and writes the same image.
    std::fs::remove_file(dir.join("out.pfm")).expect("remove");
    let again = ok(rayfile(&dir, &args));
    let err = stderr(&again);
    assert!(err.contains("(512 spp) were done before") && err.contains("512 spp, regular"), "{err}");
    assert!(read(&dir.join("out.pfm")) == read(&dir.join("full.pfm")));
}

#[test]
fn depository_renders_resume_to_the_same_bytes() {
    // The light pass is split over the passes too; a checkpoint carries the
    // depositories. Resume after each of a few passes.
    for setting in ["#backward 16 16 20000", "#backandreg 16 16 20000"] {
        let dir = temp_dir("lr-deps");
        let text = std::fs::read_to_string(data("cornell-spheres.ray")).expect("read scene");
        std::fs::write(dir.join("scene.ray"), format!("{text}\n{setting}\n")).expect("write scene");
        let base = ["render", "scene.ray", "--resolution", "24x18", "--samples", "2", "-q"];
        let with = |extra: &[&'static str]| -> Vec<&str> {
            base.iter().copied().chain(extra.iter().copied()).collect()
        };
        ok(rayfile(&dir, &with(&["-o", "full.pfm"])));
        // A time limit this small renders exactly one pass per run.
        let step = with(&["-o", "out.pfm", "--checkpoint", "ck.rfck", "--time-limit", "0.000001"]);
        let mut runs = 0;
        loop {
            ok(rayfile(&dir, &step));
            runs += 1;
            let saved = rayfile::checkpoint::load(&dir.join("ck.rfck")).expect("checkpoint");
            if saved.complete() {
                break;
            }
            assert!(runs < 20, "the render does not advance");
        }
        assert!(runs > 1, "{setting}: expected several runs");
        assert!(
            read(&dir.join("out.pfm")) == read(&dir.join("full.pfm")),
            "{setting}: resumed render differs"
        );
    }
}

#[test]
fn parts_merged_in_any_order_equal_one_render() {
    let dir = scenes("lr-parts");
    let text = std::fs::read_to_string(data("cornell-spheres.ray")).expect("read scene");
    std::fs::write(dir.join("caustic.ray"), format!("{text}\n#backandreg 16 16 20000\n")).expect("write");
    std::fs::write(dir.join("bidir.ray"), format!("{text}\n#bidirectional\n")).expect("write");
    for scene in ["scene.ray", "caustic.ray", "bidir.ray"] {
        let base = ["render", scene, "--resolution", "24x18", "--samples", "1", "-q"];
        let with = |extra: &[&str]| -> Vec<String> {
            base.iter().chain(extra.iter()).map(|s| s.to_string()).collect()
        };
        let run = |args: Vec<String>| ok(rayfile(&dir, &args.iter().map(String::as_str).collect::<Vec<_>>()));
        run(with(&["-o", "full.pfm"]));
        for i in 0..3 {
            run(with(&["--passes", &format!("{i}/3"), "-o", &format!("p{i}.rfpart")]));
        }
        ok(rayfile(&dir, &["merge", "p2.rfpart", "p0.rfpart", "p1.rfpart", "-o", "merged.pfm"]));
        assert!(read(&dir.join("merged.pfm")) == read(&dir.join("full.pfm")), "{scene}: merged parts differ");
        // An incomplete set still makes an image, with a warning naming what is missing.
        let out = ok(rayfile(&dir, &["merge", "p0.rfpart", "p2.rfpart", "-o", "some.pfm"]));
        let err = stderr(&out);
        assert!(err.contains("warning") && err.contains("1/3 is missing"), "{err}");
        assert!(Image::read_pfm(&dir.join("some.pfm")).expect("image").mean() > 0.0);
    }
}

#[test]
fn bad_merges_are_refused_with_the_reason() {
    let dir = scenes("lr-badmerge");
    let part = |scene: &str, part: &str, out: &str, extra: &[&str]| {
        let mut args =
            vec!["render", scene, "--resolution", "16x12", "--samples", "1", "-q", "--passes", part];
        args.extend(["-o", out]);
        args.extend(extra);
        ok(rayfile(&dir, &args));
    };
    part("scene.ray", "0/2", "a0.rfpart", &[]);
    part("scene.ray", "1/2", "a1.rfpart", &[]);
    part("other.ray", "1/2", "b1.rfpart", &[]);
    part("scene.ray", "1/2", "s1.rfpart", &["--seed", "9"]);
    part("scene.ray", "1/3", "c1.rfpart", &[]);
    let merge = |parts: &[&str]| {
        let mut args = vec!["merge"];
        args.extend(parts);
        args.extend(["-o", "m.pfm"]);
        fails(rayfile(&dir, &args))
    };
    let err = merge(&["a0.rfpart", "b1.rfpart"]);
    assert!(err.contains("different renders") && err.contains("scene file"), "{err}");
    let err = merge(&["a0.rfpart", "s1.rfpart"]);
    assert!(err.contains("seed: 0 in `a0.rfpart`, 9 in `s1.rfpart`"), "{err}");
    let err = merge(&["a0.rfpart", "a1.rfpart", "a1.rfpart"]);
    assert!(err.contains("overlap") && err.contains("1/2"), "{err}");
    let err = merge(&["a0.rfpart", "c1.rfpart"]);
    assert!(err.contains("different splits"), "{err}");
    // Damaged files give errors that name them, never a crash.
    let bytes = read(&dir.join("a1.rfpart"));
    std::fs::write(dir.join("cut.rfpart"), &bytes[..bytes.len() / 2]).expect("write");
    let err = merge(&["a0.rfpart", "cut.rfpart"]);
    assert!(err.contains("`cut.rfpart` is truncated"), "{err}");
    std::fs::write(dir.join("junk.rfpart"), b"not a part").expect("write");
    let err = merge(&["junk.rfpart"]);
    assert!(err.contains("`junk.rfpart` is not a rayfile checkpoint or part file"), "{err}");
    assert!(!dir.join("m.pfm").exists(), "no image may be written by a refused merge");
    // --passes writes part files only.
    let err = fails(rayfile(&dir, &["render", "scene.ray", "--passes", "0/2", "-o", "x.png"]));
    assert!(err.contains(".rfpart"), "{err}");
    let err = fails(rayfile(&dir, &["render", "scene.ray", "--passes", "2/2", "-o", "x.rfpart"]));
    assert!(err.contains("0 to 1"), "{err}");
}

#[test]
fn stale_checkpoints_are_refused_with_what_differs() {
    let dir = scenes("lr-stale");
    let args = |extra: &[&'static str]| -> Vec<&'static str> {
        let mut a = vec!["render", "scene.ray", "-o", "out.pfm", "--checkpoint", "ck.rfck"];
        a.extend(["--resolution", "16x12", "-q"]);
        if !extra.contains(&"--samples") {
            a.extend(["--samples", "1"]);
        }
        a.extend(extra);
        a
    };
    ok(rayfile(&dir, &args(&[])));
    assert!(dir.join("ck.rfck").exists());
    let err = fails(rayfile(&dir, &args(&["--seed", "3"])));
    assert!(err.contains("cannot resume") && err.contains("seed: 0 in `ck.rfck`, 3 in this render"), "{err}");
    let err = fails(rayfile(&dir, &args(&["--max-depth", "3"])));
    assert!(err.contains("max depth"), "{err}");
    let err = fails(rayfile(&dir, &args(&["--samples", "2"])));
    assert!(err.contains("samples per cell: 1 in `ck.rfck`, 2 in this render"), "{err}");
    let err = fails(rayfile(&dir, &args(&["--light-sampler", "tree"])));
    assert!(err.contains("light sampler: power in `ck.rfck`, tree in this render"), "{err}");
    let part = ["render", "scene.ray", "-o", "p.rfpart", "--checkpoint", "ck.rfck", "--passes", "0/2"];
    let err = fails(rayfile(&dir, &[&part[..], &["--resolution", "16x12", "--samples", "1"]].concat()));
    assert!(err.contains("part 0/1") && err.contains("part 0/2"), "{err}");
    // Editing the scene, even by a comment, makes it another scene.
    let text = std::fs::read_to_string(dir.join("scene.ray")).expect("read");
    std::fs::write(dir.join("scene.ray"), format!("{text}// edited\n")).expect("write");
    let err = fails(rayfile(&dir, &args(&[])));
    assert!(err.contains("scene file") && err.contains("edited"), "{err}");
    // A damaged checkpoint is an error, not a crash and not silently replaced.
    std::fs::write(dir.join("scene.ray"), &text).expect("write");
    let bytes = read(&dir.join("ck.rfck"));
    std::fs::write(dir.join("ck.rfck"), &bytes[..bytes.len() - 10]).expect("write");
    let err = fails(rayfile(&dir, &args(&[])));
    assert!(err.contains("`ck.rfck` is truncated"), "{err}");
    assert_eq!(read(&dir.join("ck.rfck")).len(), bytes.len() - 10, "the checkpoint must be left alone");
}

#[test]
fn time_limit_stops_between_passes_and_reports_the_samples() {
    let dir = scenes("lr-time");
    // 16384 spp would take far longer than the limit.
    let start = Instant::now();
    let out = ok(rayfile(
        &dir,
        &[
            "render",
            "scene.ray",
            "-o",
            "out.pfm",
            "--resolution",
            "40x30",
            "--samples",
            "1024",
            "--time-limit",
            "1",
            "--stats",
            "stats.json",
        ],
    ));
    let elapsed = start.elapsed();
    let err = stderr(&out);
    assert!(err.contains("of 16384 spp") && err.contains("time limit"), "{err}");
    let stats = std::fs::read_to_string(dir.join("stats.json")).expect("stats");
    assert!(stats.contains("\"stop_reason\": \"time limit\""), "{stats}");
    // The kernels' variant is the one this machine's processor (or RAYFILE_ISA) selects.
    let isa = format!("\"isa\": \"{}\"", rayfile::geometry::Isa::selected().name());
    assert!(stats.contains(&isa), "{stats}");
    let spp: u64 = stats
        .lines()
        .find_map(|l| l.trim().strip_prefix("\"samples_per_pixel\": "))
        .and_then(|v| v.trim_end_matches(',').parse().ok())
        .expect("samples_per_pixel in the stats");
    assert!((1..16384).contains(&spp), "{spp} spp");
    assert!(err.contains(&format!("{spp} of 16384 spp")), "{err}");
    // Well under the full render's time, even on a slow machine (one pass of 64 spp
    // at 40 x 30 is a fraction of a second).
    assert!(elapsed < Duration::from_secs(60), "took {elapsed:?}");
    assert!(Image::read_pfm(&dir.join("out.pfm")).expect("image").mean() > 0.0);
}

/// Any prefix of passes is a valid image: after one pass (a time limit too short for
/// more), every integrator's image has about the full render's mean. One sample per
/// pixel is noisy, mostly where pixels see the light, and the camera samples are the
/// same for all integrators: so the depository integrators are held to the regular
/// tracer's ratio, which shows whether their light pass, split over the passes, is
/// biased.
#[test]
fn the_first_pass_alone_is_a_valid_image() {
    let dir = temp_dir("lr-prefix");
    let text = std::fs::read_to_string(data("cornell.ray")).expect("read scene");
    let mut baseline = None;
    for setting in ["", "#backward 16 16 80000", "#backandreg 16 16 80000"] {
        let loaded = load_text(&dir, &format!("{text}\n{setting}\n"));
        let opts =
            RenderOptions { samples_per_cell: Some(1), resolution: Some((64, 48)), ..Default::default() };
        let (full, fs) = session::render(&loaded, &opts).expect("render");
        let limited = RenderOptions {
            time_limit: Some(TimeLimit { start: Instant::now(), seconds: 1e-9 }),
            ..opts.clone()
        };
        let (first, st) = session::render(&loaded, &limited).expect("render");
        assert_eq!((st.passes_done, st.samples_per_pixel, st.stop), (1, 1, StopReason::TimeLimit));
        assert_eq!((fs.passes_done, fs.stop), (fs.passes, StopReason::Complete));
        let ratio = first.mean() / full.mean();
        println!("`{setting}`: first pass mean / full mean = {ratio}");
        let base = *baseline.get_or_insert(ratio);
        assert!((base - 1.0).abs() < 0.25, "regular: first pass mean / full mean = {base}");
        assert!(
            (ratio - base).abs() < 0.1,
            "`{setting}`: first pass mean / full mean = {ratio}, regular {base}"
        );
    }
}

/// A stop requested before the first pass renders nothing; one requested during the
/// render keeps only whole passes.
#[test]
fn a_stop_keeps_whole_passes_only() {
    let loaded = load("cornell.ray");
    let opts = RenderOptions { samples_per_cell: Some(1), resolution: Some((16, 12)), ..Default::default() };
    opts.stop.request();
    let r = session::render_sums(&loaded, &opts).expect("render");
    assert_eq!((r.stats.passes_done, r.acc.samples, r.stats.stop), (0, 0, StopReason::Interrupted));
    assert!(r.acc.film.sum.iter().all(|p| *p == [0; 3]));
}
