//! Adaptive against uniform sampling on `cornell-spheres.ray` at the references'
//! resolution, to the relative MSE 0.005: both stop with a true error within 1.5 times
//! of the target, and adaptive sampling gets there with fewer samples and less time.
//! Alone in its binary, so that no other test shares the processor with it; the time
//! compared is the processor time of this process, which other processes on the
//! machine change little.

mod common;

use common::*;
use rayfile::metrics::rel_mse;
use rayfile::session::{self, RenderOptions, StopReason};

/// User and system time of this process so far, in seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given and nothing else.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    assert_eq!(rc, 0, "getrusage failed");
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

#[test]
fn adaptive_sampling_reaches_the_target_sooner_than_uniform_sampling() {
    let loaded = load("cornell-spheres.ray");
    let reference = reference("cornell-spheres.pfm");
    let s = &loaded.file.scene.settings;
    assert_eq!((s.width, s.height), (reference.width, reference.height));
    let target = 0.005;
    // 512 samples per pixel at most; uniform sampling needs about 270.
    let opts = |adaptive| RenderOptions {
        samples_per_cell: Some(32),
        target_error: Some(target),
        adaptive,
        ..Default::default()
    };
    let mut runs = Vec::new();
    for adaptive in [false, true] {
        let cpu = cpu_seconds();
        let r = session::render_sums(&loaded, &opts(adaptive)).unwrap_or_else(|e| panic!("{e}"));
        let cpu = cpu_seconds() - cpu;
        let name = if adaptive { "adaptive" } else { "uniform" };
        let true_error = rel_mse(&r.acc.image(), &reference);
        println!(
            "{name}: {:.1} spp on average ({} at most), estimate {:.4e}, true relMSE {true_error:.4e}, \
             {:.2} s ({cpu:.2} s of processor time)",
            r.stats.mean_samples_per_pixel,
            r.stats.samples_per_pixel,
            r.stats.error_estimate.unwrap_or(f64::NAN),
            r.stats.render_seconds
        );
        assert_eq!(r.stats.stop, StopReason::TargetError, "{name}");
        assert!(
            true_error <= 1.5 * target && true_error >= target / 1.5,
            "{name}: true relMSE {true_error:.4e} for the target {target}"
        );
        runs.push((r.acc.total_samples(), cpu));
    }
    let ((uniform_samples, uniform_cpu), (adaptive_samples, adaptive_cpu)) = (runs[0], runs[1]);
    assert!(
        (adaptive_samples as f64) < 0.75 * uniform_samples as f64,
        "adaptive {adaptive_samples} samples, uniform {uniform_samples}"
    );
    assert!(adaptive_cpu < uniform_cpu, "adaptive {adaptive_cpu:.2} s, uniform {uniform_cpu:.2} s");
}
