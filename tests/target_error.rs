//! Rendering to a target error: the estimate against the true error of the Mitsuba
//! references, what stops and what is said, adaptive sampling with splats and with
//! depositories, checkpoints, and determinism.
//!
//! The comparison of adaptive and uniform sampling on the full-size `cornell-spheres`
//! is in `adaptive.rs`, alone in its binary so that its timings are its own.

mod common;

use common::*;
use rayfile::interrupt::StopFlag;
use rayfile::metrics::{block_rel_error, mean, rel_mse};
use rayfile::passes::{LARGEST_TARGET_PASS, Schedule};
use rayfile::render::Accumulator;
use rayfile::scene::IntegratorKind;
use rayfile::session::{
    self, CheckpointOptions, PassObserver, PassReport, RenderOptions, Rendered, StopReason,
};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

/// The error the figures of the documentation are for.
const TARGET: f64 = 0.005;

fn render_sums(loaded: &rayfile::world::LoadedScene, opts: &RenderOptions) -> Rendered {
    session::render_sums(loaded, opts).unwrap_or_else(|e| panic!("{e}"))
}

/// The true error of a render against a reference is within 1.5 times of the target,
/// either way.
fn assert_near_target(name: &str, true_error: f64, target: f64) {
    println!("{name}: true relMSE {true_error:.4e} for the target {target}");
    assert!(
        true_error <= 1.5 * target && true_error >= target / 1.5,
        "{name}: true relMSE {true_error:.4e}, target {target}"
    );
}

/// The Cornell box at the references' resolution (the scene's), to 0.005: it stops
/// well before the 256 samples per pixel it may take, and the estimate was right.
#[test]
fn the_cornell_box_stops_near_the_target() {
    let loaded = load("cornell.ray");
    let reference = reference("cornell.pfm");
    let s = &loaded.file.scene.settings;
    assert_eq!((s.width, s.height), (reference.width, reference.height));
    let opts = RenderOptions { samples_per_cell: Some(16), target_error: Some(TARGET), ..Default::default() };
    let r = render_sums(&loaded, &opts);
    assert_eq!(r.stats.stop, StopReason::TargetError);
    let estimate = r.stats.error_estimate.expect("an estimate");
    assert!(estimate <= TARGET, "{estimate}");
    assert!(r.stats.samples_per_pixel < 128, "{} spp", r.stats.samples_per_pixel);
    assert_near_target("cornell", rel_mse(&r.acc.image(), &reference), TARGET);
    assert_eq!(r.stats.sampling, "uniform with error estimates");
}

fn rayfile(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rayfile")).args(args).current_dir(dir).output().expect("run rayfile")
}

/// The command line says why the render stopped, in the summary and in `--stats`, and
/// warns when the samples ran out first.
#[test]
fn the_command_line_says_what_stopped_the_render() {
    let dir = temp_dir("te-cli");
    std::fs::copy(data("cornell.ray"), dir.join("scene.ray")).expect("copy");
    let base = ["render", "scene.ray", "--resolution", "40x30", "--stats", "s.json"];
    let run = |extra: &[&str]| {
        let out = rayfile(&dir, &[&base[..], extra].concat());
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{err}");
        (err, std::fs::read_to_string(dir.join("s.json")).expect("stats"))
    };
    let (err, stats) = run(&["-o", "out.pfm", "--samples", "16", "--target-error", "0.05"]);
    assert!(err.contains("stopped at the target error: estimated relMSE"), "{err}");
    assert!(stats.contains("\"stop_reason\": \"target error\""), "{stats}");
    assert!(stats.contains("\"target_error\": 5e-2"), "{stats}");
    let estimate: f64 = stats
        .lines()
        .find_map(|l| l.trim().strip_prefix("\"error_estimate\": "))
        .and_then(|v| v.trim_end_matches(',').parse().ok())
        .expect("an estimate in the stats");
    assert!(estimate <= 0.05 && estimate > 0.0, "{estimate}");
    let (err, stats) = run(&["-o", "out.pfm", "--samples", "1", "--target-error", "0.0001"]);
    assert!(err.contains("warning: the target error 0.0001 was not reached: estimated relMSE"), "{err}");
    assert!(stats.contains("\"stop_reason\": \"complete\""), "{stats}");
    for (args, message) in [
        (&["--adaptive"][..], "--adaptive needs --target-error"),
        (&["--target-error", "0"][..], "--target-error must be a relative MSE greater than 0"),
        (
            &["--target-error", "0.1", "--passes", "0/2", "-o", "p.rfpart"][..],
            "cannot be combined with --passes",
        ),
    ] {
        let out = rayfile(&dir, &[&base[..], args].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(message), "{args:?}: {err}");
    }
}

/// Options for adaptive renders of `cornell-spheres` at 80 x 60, to a target that each
/// integrator reaches after adaptive sampling began (63 samples per pixel) and before
/// its 256 samples per pixel.
fn adaptive(threads: usize, integrator: IntegratorKind) -> RenderOptions {
    let target = match integrator {
        IntegratorKind::Regular => 0.01,
        IntegratorKind::Bidirectional => 0.003,
        _ => 0.001,
    };
    RenderOptions {
        samples_per_cell: Some(16),
        resolution: Some((80, 60)),
        integrator: Some(integrator),
        threads: Some(threads),
        target_error: Some(target),
        adaptive: true,
        aovs: "spp,albedo".parse().expect("AOVs"),
        ..Default::default()
    }
}

/// Everything an accumulator holds, bit for bit.
fn assert_same_sums(a: &Accumulator, b: &Accumulator, what: &str) {
    assert!(a.film == b.film && a.splats == b.splats, "{what}: the image sums differ");
    assert!(a.odd == b.odd, "{what}: the halves differ");
    assert!(a.pixel_samples == b.pixel_samples, "{what}: the sample counts differ");
    assert!(a.aovs == b.aovs, "{what}: the AOVs differ");
    assert_eq!(a.samples, b.samples, "{what}");
}

/// Adaptive decisions come from exact sums: one thread and two make the same choices,
/// for the regular tracer and for the bidirectional one with its splats.
#[test]
fn adaptive_renders_do_not_depend_on_the_thread_count() {
    let loaded = load("cornell-spheres.ray");
    for integrator in [IntegratorKind::Regular, IntegratorKind::Bidirectional] {
        let one = render_sums(&loaded, &adaptive(1, integrator));
        let two = render_sums(&loaded, &adaptive(2, integrator));
        assert_same_sums(&one.acc, &two.acc, &format!("{integrator:?}"));
        assert_eq!(one.stats.stop, StopReason::TargetError, "{integrator:?}");
        let counts = one.acc.pixel_samples.as_ref().expect("counts");
        let (least, most) = (counts.iter().min().expect("pixels"), counts.iter().max().expect("pixels"));
        assert!(least < most, "{integrator:?}: every pixel holds {least} samples");
        assert_eq!(one.acc.aov_channels()[1].1[0].values[0], counts[0] as f32, "the spp AOV");
    }
}

/// The light-tracing share of an image: its splats alone, normalised as in the image.
fn splats_only(acc: &Accumulator) -> rayfile::film::Image {
    let mut splats = acc.clone();
    splats.film.sum.iter_mut().for_each(|p| *p = [0; 3]);
    splats.image()
}

/// Splats land anywhere and come from every camera sample's light path, so they are
/// normalised by the camera samples of the whole image, whatever the pixel's own count:
/// the light-tracing share of an adaptive render matches a uniform render's block by
/// block. Normalised by the pixel's own count, it would be too bright where pixels
/// stopped early and too dark where they went on. The image matches the reference.
#[test]
fn adaptive_bidirectional_renders_match_the_reference() {
    let loaded = load("cornell-spheres.ray");
    let r = half_size(&reference("cornell-spheres.pfm"));
    let target = 0.003;
    let opts = RenderOptions {
        samples_per_cell: Some(16),
        resolution: Some((r.width, r.height)),
        integrator: Some(IntegratorKind::Bidirectional),
        target_error: Some(target),
        adaptive: true,
        ..Default::default()
    };
    let out = render_sums(&loaded, &opts);
    assert_eq!(out.stats.stop, StopReason::TargetError);
    let counts = out.acc.pixel_samples.as_ref().expect("counts");
    let stopped = counts.iter().filter(|&&n| 2 * n < out.acc.samples).count();
    assert!(stopped > counts.len() / 4, "{stopped} of {} pixels stopped early", counts.len());
    let img = out.acc.image();
    let (m, mr) = (mean(&img), mean(&r));
    println!("adaptive bidirectional: mean {m:.5} vs {mr:.5}, {:.1} spp", out.stats.mean_samples_per_pixel);
    assert!((m / mr - 1.0).abs() < 0.01, "mean {m} vs reference {mr}");
    assert_near_target("adaptive bidirectional", rel_mse(&img, &r), target);

    let uniform = RenderOptions { target_error: None, adaptive: false, ..opts };
    let uniform = render_sums(&loaded, &uniform);
    let (a, u) = (splats_only(&out.acc), splats_only(&uniform.acc));
    let block = block_rel_error(&a, &u, 16, 1e-3);
    println!(
        "light tracing: mean {:.5} adaptive, {:.5} uniform, 16 x 16 block error {block:.4}",
        mean(&a),
        mean(&u)
    );
    assert!(block < 0.05, "16 x 16 block error of the splats {block}");
}

/// A checkpoint of an adaptive render, stopped after a few passes by an observer, resumes
/// to the very sums of an uninterrupted render: the decisions are made again from the
/// same sums. The depositories' light keeps pace with the passes done.
#[test]
fn adaptive_renders_resume_exactly_and_depositories_keep_their_schedule() {
    #[derive(Debug)]
    struct StopAfter(usize, StopFlag);
    impl PassObserver for StopAfter {
        fn pass_done(&self, r: &PassReport) {
            if r.passes_done == self.0 {
                self.1.request();
            }
        }
    }
    let text = std::fs::read_to_string(data("cornell-spheres.ray")).expect("read scene");
    let dir = temp_dir("te-resume");
    let loaded = load_text(&dir, &format!("{text}\n#backward 16 16 20000\n"));
    for integrator in [IntegratorKind::Regular, IntegratorKind::Backward] {
        let ck = dir.join(format!("{integrator:?}.rfck"));
        let checkpoint = Some(CheckpointOptions { path: ck.clone(), interval: Duration::ZERO });
        let whole = render_sums(&loaded, &adaptive(2, integrator));
        let stop = StopFlag::new();
        let first = RenderOptions {
            checkpoint: checkpoint.clone(),
            stop: stop.clone(),
            observer: Some(Arc::new(StopAfter(9, stop))),
            ..adaptive(2, integrator)
        };
        assert_eq!(render_sums(&loaded, &first).stats.stop, StopReason::Interrupted);
        let resumed = render_sums(&loaded, &RenderOptions { checkpoint, ..adaptive(2, integrator) });
        assert_eq!(resumed.stats.resumed_passes, 9);
        assert_same_sums(&whole.acc, &resumed.acc, &format!("{integrator:?}"));
        let saved = rayfile::checkpoint::load(&ck).expect("checkpoint");
        if integrator == IntegratorKind::Backward {
            let schedule = Schedule::with_largest_pass(256, Some(20000), LARGEST_TARGET_PASS);
            let done = saved.passes_done as usize;
            assert!(done < schedule.len(), "the target stops it early");
            let paths = saved.deps.expect("depositories").paths;
            assert_eq!(paths, schedule.passes[done - 1].light.end);
            assert!(paths < 20000);
        }
    }
}

/// A render stopped at a target keeps a checkpoint that a lower target goes on from:
/// uniform sums do not depend on the target, so the result is the render made to the
/// lower target at once.
#[test]
fn a_lower_target_goes_on_from_the_checkpoint() {
    let loaded = load("cornell.ray");
    let ck = temp_dir("te-lower").join("ck.rfck");
    let opts = |target: f64, checkpoint: bool| RenderOptions {
        samples_per_cell: Some(16),
        resolution: Some((80, 60)),
        target_error: Some(target),
        checkpoint: checkpoint
            .then(|| CheckpointOptions { path: ck.clone(), interval: Duration::from_secs(600) }),
        ..Default::default()
    };
    let first = render_sums(&loaded, &opts(0.02, true));
    assert_eq!(first.stats.stop, StopReason::TargetError);
    let again = render_sums(&loaded, &opts(0.02, true));
    assert_eq!((again.stats.samples, again.stats.stop), (0, StopReason::TargetError), "nothing left to do");
    let lower = render_sums(&loaded, &opts(0.005, true));
    assert!(
        lower.stats.resumed_samples_per_pixel == first.stats.samples_per_pixel && lower.stats.samples > 0
    );
    let direct = render_sums(&loaded, &opts(0.005, false));
    assert_same_sums(&lower.acc, &direct.acc, "lower target");
    // An adaptive render makes other sums: its checkpoint is another render's.
    let adaptive = RenderOptions { adaptive: true, ..opts(0.005, true) };
    let e = session::render_sums(&loaded, &adaptive).err().expect("refused").to_string();
    assert!(e.contains("sampling: uniform with error estimates in `"), "{e}");
    assert!(e.contains("adaptive to relMSE 0.005 in this render"), "{e}");
}
