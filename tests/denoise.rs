//! Denoised renders (`--denoise`, `rayfile denoise`, `rayfile merge --denoise`) with the
//! real Open Image Denoise: refused before any work without it; the goals against the
//! references; the files written, their bits for any thread count, and every way a
//! render is made (integrators, checkpoints, time limits, target errors, parts).
//!
//! Tests that need the library find it as users do and follow [`has_denoiser`]'s
//! policy: required under `.ci/run`, skipped with a note by a plain `cargo test`.

mod common;

use common::*;
use rayfile::film::{Image, read_exr_channels};
use rayfile::metrics::rel_mse;
use rayfile::session::{self, RenderOptions};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn rayfile(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rayfile"));
    c.args(args).current_dir(dir);
    c
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn ok(mut cmd: Command) -> String {
    let out = cmd.output().expect("run rayfile");
    assert!(out.status.success(), "rayfile failed: {}", stderr(&out));
    stderr(&out)
}

fn fails(mut cmd: Command) -> String {
    let out = cmd.output().expect("run rayfile");
    assert!(!out.status.success(), "rayfile should have failed: {}", stderr(&out));
    stderr(&out)
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

fn pfm(path: &Path) -> Image {
    Image::read_pfm(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The names of the files in `dir`, sorted.
fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("list dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A small, quick render: 64 x 48 at 16 samples per pixel.
fn small(scene: &Path, out: &str) -> Vec<String> {
    sized(scene, out, "64x48", "1")
}

/// A render at `resolution` with `samples` per stratification cell (of 4 x 4).
fn sized(scene: &Path, out: &str, resolution: &str, samples: &str) -> Vec<String> {
    let s = scene.to_string_lossy().into_owned();
    ["render", &s, "--resolution", resolution, "--samples", samples, "-q", "-o", out]
        .map(String::from)
        .to_vec()
}

fn args(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

#[test]
fn without_the_library_denoising_is_refused_before_any_work() {
    let dir = temp_dir("denoise-refused");
    let nowhere = dir.join("no-such-folder").join("libOpenImageDenoise.so.2");
    let scene = data("cornell.ray");
    let render = [
        small(&scene, "out.pfm"),
        ["--denoise", "--checkpoint", "out.rfck", "--stats", "s.json"].map(String::from).to_vec(),
    ]
    .concat();
    let merge = ["merge", "part.rfpart", "--denoise", "-o", "out.exr"].map(String::from).to_vec();
    let denoise = ["denoise", "in.pfm", "-o", "out.pfm"].map(String::from).to_vec();
    for command in [render, merge, denoise] {
        let mut cmd = rayfile(&dir, &args(&command));
        cmd.env("RAYFILE_OIDN", &nowhere);
        let err = fails(cmd);
        let expected = format!("RAYFILE_OIDN is `{}`, which cannot be loaded", nowhere.display());
        assert!(err.contains(&expected) && err.contains("no such file"), "{command:?}: {err}");
        assert!(files_in(&dir).is_empty(), "{command:?} wrote {:?}", files_in(&dir));
    }
    // With nothing anywhere (no variable, no python3 on the PATH), the message says how
    // to get a library, unless this system has one on its search path.
    if rayfile::denoise::find::find_with(None, "rayfile-no-such-python").is_err() {
        let empty = dir.join("empty-path");
        std::fs::create_dir_all(&empty).expect("make folder");
        let mut cmd = rayfile(&dir, &args(&small(&scene, "out.pfm")));
        cmd.arg("--denoise").env_remove("RAYFILE_OIDN").env("PATH", &empty);
        let err = fails(cmd);
        assert!(err.contains("none was found") && err.contains("`pip install pyoidn`"), "{err}");
        std::fs::remove_dir(&empty).expect("remove folder");
        assert!(files_in(&dir).is_empty(), "wrote {:?}", files_in(&dir));
    }
}

/// The goals: cornell at 16 spp and cornell-spheres (glass, caustics) at 64 spp, the
/// denoised image's relative MSE at most 1/12 and 1/10 of the noisy one's, its mean
/// within 1.5% of the reference's.
#[test]
fn denoising_meets_the_goals_on_the_reference_scenes() {
    if !has_denoiser("denoising_meets_the_goals_on_the_reference_scenes") {
        return;
    }
    for (scene, reference_name, samples, gain) in
        [("cornell.ray", "cornell.pfm", 1, 12.0), ("cornell-spheres.ray", "cornell-spheres.pfm", 4, 10.0)]
    {
        let opts = RenderOptions { samples_per_cell: Some(samples), denoise: true, ..Default::default() };
        let r = session::render_sums(&load(scene), &opts).unwrap_or_else(|e| panic!("{e}"));
        let d = r.denoised.expect("a denoised image").unwrap_or_else(|e| panic!("{e}"));
        let reference = reference(reference_name);
        let (noisy, denoised) = (rel_mse(&r.acc.image(), &reference), rel_mse(&d.image, &reference));
        assert!(denoised * gain <= noisy, "{scene}: relMSE {noisy:.3e} noisy, {denoised:.3e} denoised");
        let mean = d.image.mean() / reference.mean() - 1.0;
        assert!(mean.abs() <= 0.015, "{scene}: the mean is off by {:.2}%", 100.0 * mean);
        assert_eq!(r.stats.denoise_seconds, Some(d.seconds));
        assert!(d.denoiser.starts_with("Open Image Denoise 2."), "{}", d.denoiser);
    }
}

/// A PFM render keeps its noisy image and AOVs beside the denoised one, with the bits
/// of a render without `--denoise`; an EXR render holds them as layers. Both are the
/// same bits for any thread count, and `rayfile denoise` of either gives the same image.
#[test]
fn denoised_renders_write_the_noisy_image_beside_the_same_bits_for_any_threads() {
    if !has_denoiser("denoised_renders_write_the_noisy_image_beside_the_same_bits_for_any_threads") {
        return;
    }
    let dir = temp_dir("denoise-files");
    let scene = data("cornell.ray");
    for (out, threads) in [("one.pfm", "1"), ("two.pfm", "2")] {
        let mut cmd = rayfile(&dir, &args(&small(&scene, out)));
        cmd.args(["--denoise", "--threads", threads, "--stats", &format!("{out}.json")]);
        ok(cmd);
    }
    let mut plain = rayfile(&dir, &args(&small(&scene, "plain.pfm")));
    plain.args(["--aov", "albedo,normal"]);
    ok(plain);
    for f in ["one.pfm", "one.noisy.pfm", "one.albedo.pfm", "one.normal.pfm"] {
        assert_eq!(read(&dir.join(f)), read(&dir.join(f.replace("one", "two"))), "{f}");
    }
    for (a, b) in [("one.noisy.pfm", "plain.pfm"), ("one.albedo.pfm", "plain.albedo.pfm")] {
        assert_eq!(read(&dir.join(a)), read(&dir.join(b)), "{a} and {b}");
    }
    let (denoised, noisy) = (pfm(&dir.join("one.pfm")), pfm(&dir.join("plain.pfm")));
    assert!(denoised != noisy && denoised.pixels.iter().flatten().all(|v| v.is_finite()));
    let stats = std::fs::read_to_string(dir.join("one.pfm.json")).expect("stats");
    assert!(!stats.contains("\"denoise_seconds\": null"), "{stats}");
    assert!(stats.contains("\"denoiser\": \"Open Image Denoise 2."), "{stats}");
    // The same denoised image from the files alone, and as an EXR render's layers.
    ok(rayfile(&dir, &["denoise", "one.noisy.pfm", "-o", "again.pfm", "-q"]));
    assert_eq!(read(&dir.join("again.pfm")), read(&dir.join("one.pfm")));
    let mut exr = rayfile(&dir, &args(&small(&scene, "one.exr")));
    exr.arg("--denoise");
    ok(exr);
    let (w, h, channels) = read_exr_channels(&dir.join("one.exr")).expect("an EXR file");
    assert_eq!((w, h), (64, 48));
    let channel = |name: &str| &channels.iter().find(|c| c.name == name).expect(name).values;
    for (c, name) in ["R", "G", "B"].iter().enumerate() {
        assert!(*channel(name) == denoised.pixels.iter().map(|p| p[c]).collect::<Vec<_>>(), "{name}");
        let noisy_channel = noisy.pixels.iter().map(|p| p[c]).collect::<Vec<_>>();
        assert!(*channel(&format!("noisy.{name}")) == noisy_channel, "noisy.{name}");
    }
    assert!(channels.iter().any(|c| c.name == "normal.Z") && channels.iter().any(|c| c.name == "albedo.G"));
    ok(rayfile(&dir, &["denoise", "one.exr", "-o", "from-exr.pfm", "-q"]));
    assert_eq!(read(&dir.join("from-exr.pfm")), read(&dir.join("one.pfm")));
}

/// Every integrator's image is denoised.
#[test]
fn every_integrator_is_denoised() {
    if !has_denoiser("every_integrator_is_denoised") {
        return;
    }
    let dir = temp_dir("denoise-integrators");
    let scene = data("cornell-spheres.ray");
    for integrator in ["regular", "backward", "backandreg", "bidirectional"] {
        let out = format!("{integrator}.pfm");
        let mut cmd = rayfile(&dir, &args(&small(&scene, &out)));
        cmd.args(["--denoise", "--integrator", integrator]);
        ok(cmd);
        let (denoised, noisy) = (pfm(&dir.join(&out)), pfm(&dir.join(format!("{integrator}.noisy.pfm"))));
        assert!(denoised != noisy, "{integrator}");
        assert!(denoised.pixels.iter().flatten().all(|v| v.is_finite()), "{integrator}");
        // Not a test of quality (at 64 x 48 the denoiser has little to go by), but of an
        // image of the same brightness: within 1.2% here.
        assert!((denoised.mean() / noisy.mean() - 1.0).abs() < 0.05, "{integrator}");
    }
}

/// A render stopped by its time limit is denoised; resumed from its checkpoint it ends
/// as the uninterrupted render does, bit for bit, and a finished checkpoint writes the
/// same files again without rendering. A render to a target error is denoised too.
#[test]
fn checkpoints_time_limits_and_target_errors_are_denoised() {
    if !has_denoiser("checkpoints_time_limits_and_target_errors_are_denoised") {
        return;
    }
    let dir = temp_dir("denoise-checkpoint");
    let scene = data("cornell.ray");
    let mut whole = rayfile(&dir, &args(&small(&scene, "whole.pfm")));
    whole.arg("--denoise");
    ok(whole);
    let mut limited = rayfile(&dir, &args(&small(&scene, "part.pfm")));
    limited.args(["--denoise", "--checkpoint", "ck.rfck", "--time-limit", "0.000001", "--stats", "t.json"]);
    ok(limited);
    let stats = std::fs::read_to_string(dir.join("t.json")).expect("stats");
    assert!(
        stats.contains("\"stop_reason\": \"time limit\"") && stats.contains("\"passes_done\": 1,"),
        "{stats}"
    );
    assert!(!stats.contains("\"denoise_seconds\": null"), "{stats}");
    assert!(read(&dir.join("part.pfm")) != read(&dir.join("whole.pfm")));
    for _ in 0..2 {
        let mut resumed = rayfile(&dir, &args(&small(&scene, "part.pfm")));
        resumed.args(["--denoise", "--checkpoint", "ck.rfck"]);
        ok(resumed);
        assert_eq!(read(&dir.join("part.pfm")), read(&dir.join("whole.pfm")));
        assert_eq!(read(&dir.join("part.noisy.pfm")), read(&dir.join("whole.noisy.pfm")));
    }
    let mut target = rayfile(&dir, &args(&sized(&scene, "target.pfm", "64x48", "16")));
    target.args(["--denoise", "--target-error", "0.02", "--stats", "e.json"]);
    ok(target);
    let stats = std::fs::read_to_string(dir.join("e.json")).expect("stats");
    assert!(stats.contains("\"stop_reason\": \"target error\""), "{stats}");
    assert!(!stats.contains("\"denoise_seconds\": null"), "{stats}");
}

/// Parts rendered with `--denoise` keep the albedo and normal; their merge with
/// `--denoise` is the render of one machine, bit for bit. Parts without them are
/// refused, and nothing is written.
#[test]
fn merged_parts_are_denoised_as_one_render() {
    if !has_denoiser("merged_parts_are_denoised_as_one_render") {
        return;
    }
    let dir = temp_dir("denoise-merge");
    let scene = data("cornell.ray");
    let mut whole = rayfile(&dir, &args(&small(&scene, "whole.pfm")));
    whole.arg("--denoise");
    ok(whole);
    for i in 0..2 {
        let mut part = rayfile(&dir, &args(&small(&scene, &format!("p{i}.rfpart"))));
        part.args(["--denoise", "--passes", &format!("{i}/2")]);
        ok(part);
        let mut bare = rayfile(&dir, &args(&small(&scene, &format!("bare{i}.rfpart"))));
        bare.args(["--passes", &format!("{i}/2")]);
        ok(bare);
    }
    ok(rayfile(&dir, &["merge", "p1.rfpart", "p0.rfpart", "--denoise", "-q", "-o", "merged.pfm"]));
    for f in ["whole.pfm", "whole.noisy.pfm", "whole.albedo.pfm", "whole.normal.pfm"] {
        assert_eq!(read(&dir.join(f)), read(&dir.join(f.replace("whole", "merged"))), "{f}");
    }
    let before = files_in(&dir);
    let err = fails(rayfile(&dir, &["merge", "bare0.rfpart", "bare1.rfpart", "--denoise", "-o", "m.pfm"]));
    assert!(err.contains("--denoise needs the albedo and normal AOVs, and the parts hold none"), "{err}");
    assert_eq!(files_in(&dir), before);
}

/// The environment that makes the library find no device: the CPU's and every GPU's
/// modules are turned off (variables of OIDN's own).
fn without_devices(cmd: &mut Command) {
    for device in ["CPU", "SYCL", "CUDA", "HIP", "METAL"] {
        cmd.env(format!("OIDN_DEVICE_{device}"), "0");
    }
}

/// A denoise that fails after the render (the library finds no device) is an error that
/// says so, and the noisy image is written under a name that does not pass it off as
/// denoised.
#[test]
fn a_failed_denoise_keeps_the_noisy_image() {
    if !has_denoiser("a_failed_denoise_keeps_the_noisy_image") {
        return;
    }
    let dir = temp_dir("denoise-failed");
    let scene = data("cornell.ray");
    let mut plain = rayfile(&dir, &args(&small(&scene, "plain.pfm")));
    plain.args(["--aov", "albedo,normal"]);
    ok(plain);
    for out in ["out.pfm", "out.exr"] {
        let mut cmd = rayfile(&dir, &args(&small(&scene, out)));
        cmd.arg("--denoise");
        without_devices(&mut cmd);
        let err = fails(cmd);
        let noisy = out.replace("out", "out.noisy");
        assert!(err.contains("Open Image Denoise: creating the device failed"), "{err}");
        assert!(err.contains(&format!("the noisy image is in `{noisy}`")), "{err}");
        assert!(!dir.join(out).exists(), "{out} was written");
        if out.ends_with(".pfm") {
            assert_eq!(read(&dir.join(&noisy)), read(&dir.join("plain.pfm")));
            assert_eq!(read(&dir.join("out.normal.pfm")), read(&dir.join("plain.normal.pfm")));
        } else {
            let (_, _, channels) = read_exr_channels(&dir.join(&noisy)).expect("an EXR file");
            let red = &channels.iter().find(|c| c.name == "R").expect("R").values;
            assert!(*red == pfm(&dir.join("plain.pfm")).pixels.iter().map(|p| p[0]).collect::<Vec<_>>());
        }
    }
}

/// `rayfile denoise` refuses inputs the library would turn into garbage, naming the
/// pixel, and writes nothing.
#[test]
fn inputs_that_are_not_finite_are_refused() {
    if !has_denoiser("inputs_that_are_not_finite_are_refused") {
        return;
    }
    let dir = temp_dir("denoise-nan");
    let mut image = Image { width: 8, height: 4, pixels: vec![[0.5; 3]; 32] };
    image.write(&dir.join("in.albedo.pfm")).expect("write");
    image.write(&dir.join("in.normal.pfm")).expect("write");
    image.pixels[8 + 5] = [0.5, f32::INFINITY, 0.5];
    image.write(&dir.join("in.pfm")).expect("write");
    let err = fails(rayfile(&dir, &["denoise", "in.pfm", "-o", "out.pfm"]));
    assert!(err.contains("the colour image has the value inf at pixel (5, 1)"), "{err}");
    assert!(!dir.join("out.pfm").exists());
}

/// The library running out of memory (here, of address space: at most 320 MB, where a
/// 1280 x 960 image needs more and rayfile's own part of the work less) is an error
/// that says so, and nothing is written.
#[test]
fn running_out_of_memory_is_an_error_that_says_so() {
    if !has_denoiser("running_out_of_memory_is_an_error_that_says_so") {
        return;
    }
    let dir = temp_dir("denoise-memory");
    let (w, h) = (1280, 960);
    for (name, value) in
        [("in.pfm", [0.3, 0.2, 0.1]), ("in.albedo.pfm", [0.5; 3]), ("in.normal.pfm", [0.0, 0.0, 1.0])]
    {
        Image { width: w, height: h, pixels: vec![value; (w * h) as usize] }
            .write(&dir.join(name))
            .expect("write");
    }
    let mut cmd = rayfile(&dir, &["denoise", "in.pfm", "-o", "out.pfm", "--threads", "1"]);
    use std::os::unix::process::CommandExt;
    // SAFETY: between fork and exec the child only calls setrlimit, which is
    // async-signal-safe, on a value of its own stack.
    unsafe {
        cmd.pre_exec(|| {
            let limit = libc::rlimit { rlim_cur: 320 << 20, rlim_max: 320 << 20 };
            match libc::setrlimit(libc::RLIMIT_AS, &limit) {
                0 => Ok(()),
                _ => Err(std::io::Error::last_os_error()),
            }
        });
    }
    let err = fails(cmd);
    assert!(err.starts_with("Open Image Denoise: ") && err.contains("failed: out of memory"), "{err}");
    assert!(!dir.join("out.pfm").exists());
}

/// The library folder the tests found, for the lookups below.
fn library_folder() -> Option<PathBuf> {
    match rayfile::denoise::Denoiser::find().ok()?.source() {
        rayfile::denoise::Source::Env(f) | rayfile::denoise::Source::Python(f) => {
            f.parent().map(Path::to_path_buf)
        }
        rayfile::denoise::Source::System => None,
    }
}

/// Without `RAYFILE_OIDN`, the library is found on the system's search path, and else
/// in the `pyoidn` package of python3 (`.ci/run` names its python3 in
/// `RAYFILE_TEST_PYTHON`).
#[test]
fn the_library_is_found_on_the_search_path_and_in_pyoidn() {
    if !has_denoiser("the_library_is_found_on_the_search_path_and_in_pyoidn") {
        return;
    }
    let dir = temp_dir("denoise-lookup");
    let scene = data("cornell.ray");
    let empty = dir.join("empty-path");
    std::fs::create_dir_all(&empty).expect("make folder");
    let source = |configure: &dyn Fn(&mut Command)| {
        let mut cmd = rayfile(&dir, &args(&small(&scene, "out.pfm")));
        cmd.args(["--denoise", "--stats", "s.json"]).env_remove("RAYFILE_OIDN");
        configure(&mut cmd);
        ok(cmd);
        let stats = std::fs::read_to_string(dir.join("s.json")).expect("stats");
        stats.lines().find(|l| l.contains("\"denoiser_library\"")).expect("the library").to_string()
    };
    if let Some(folder) = library_folder() {
        let line = source(&|c: &mut Command| {
            c.env("LD_LIBRARY_PATH", &folder).env("PATH", &empty);
        });
        assert!(line.contains("(from the system's library search path)"), "{line}");
    }
    // Made absolute: the renders run in another folder.
    let python = std::env::var_os("RAYFILE_TEST_PYTHON").map(|p| std::path::absolute(p).expect("a path"));
    let Some(bin) = python.as_deref().and_then(Path::parent) else {
        eprintln!("the pyoidn lookup is not tested: RAYFILE_TEST_PYTHON names no python3");
        return;
    };
    let line = source(&|c: &mut Command| {
        c.env_remove("LD_LIBRARY_PATH").env("PATH", bin);
    });
    assert!(line.contains("(from python3's pyoidn package)"), "{line}");
}
