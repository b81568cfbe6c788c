//! The scheduler of every pass, camera or light: units of work on the worker threads,
//! their results handed over in order, progress reported and stop requests heeded
//! through a [`Monitor`]. It knows nothing of what the work is.

use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

/// What the render loop reports to whoever runs it, and asks of them: progress, and
/// whether to stop. The core knows nothing of progress bars or signals.
pub trait Monitor: Sync {
    /// `units` more units of work (tiles of a camera pass, jobs of a light pass) are done.
    fn advance(&self, units: u64);
    /// Whether the work should stop; asked before every unit of work.
    fn stop_requested(&self) -> bool;
}

/// A monitor that shows nothing and never asks to stop.
#[derive(Clone, Copy, Debug, Default)]
pub struct Unmonitored;

impl Monitor for Unmonitored {
    fn advance(&self, _: u64) {}
    fn stop_requested(&self) -> bool {
        false
    }
}

/// The scheduler of every pass: runs `jobs` units of work on the worker threads,
/// `window` at a time (each thread taking the next job as it finishes one), and hands
/// each window's results to `consume` in job order, so that sums made in that order
/// are the same for any number of threads. The window bounds the results held at once.
///
/// The monitor is asked before every job; once it asks to stop, the jobs not yet
/// started are skipped, the window's results are dropped and false is returned (the
/// caller discards what it consumed of the pass).
pub fn run_jobs<R: Send>(
    jobs: usize,
    window: usize,
    monitor: &dyn Monitor,
    work: impl Fn(usize) -> R + Sync,
    mut consume: impl FnMut(R),
) -> bool {
    let window = window.max(1);
    let threads = rayon::current_num_threads().max(1);
    for start in (0..jobs).step_by(window) {
        let end = (start + window).min(jobs);
        let next = AtomicUsize::new(start);
        let done: Option<Vec<Vec<(usize, R)>>> = (0..threads.min(end - start))
            .into_par_iter()
            .map(|_| {
                let mut out = Vec::new();
                loop {
                    let job = next.fetch_add(1, Ordering::Relaxed);
                    if job >= end {
                        return Some(out);
                    }
                    if monitor.stop_requested() {
                        return None;
                    }
                    out.push((job, work(job)));
                    monitor.advance(1);
                }
            })
            .collect();
        let Some(done) = done else { return false };
        let mut results: Vec<(usize, R)> = done.into_iter().flatten().collect();
        results.sort_unstable_by_key(|(job, _)| *job);
        results.into_iter().for_each(|(_, r)| consume(r));
    }
    true
}
