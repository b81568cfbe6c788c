//! Drives an integrator over the image: tiles in parallel, samples in passes, with
//! progress and counters. Every sample's random stream derives from (seed, pixel,
//! sample index), and the film sums exactly, so any thread count gives the same image.

use crate::base::Rgb;
use crate::film::{Film, add_fixed};
use crate::integrator::{Counters, Integrator, SampleContext};
use crate::interrupt::StopFlag;
use crate::passes::SampleSet;
use crate::sampler::{PixelSeeds, Sampler};
use crate::world::World;
use glam::Vec2;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

/// What one worker of a pass rendered: its pixels' sums (index, fixed-point sum), its
/// splats (pixel index and value) sorted into bands of rows, and its counters.
#[derive(Default)]
struct WorkerResult {
    sums: Vec<(usize, [i128; 3])>,
    splats: Vec<Vec<(u32, Rgb)>>,
    counters: Counters,
}

/// Splats are summed band by band: a band of the film fits a core's cache, where the
/// whole film (48 bytes a pixel) would not, and splats land anywhere on the image.
const SPLAT_BANDS: u32 = 16;

/// Tile edge in pixels: small enough to balance two cores to the end of a pass.
pub const TILE: u32 = 16;

/// The accumulated result of camera passes.
#[derive(Clone, Debug)]
pub struct Accumulator {
    /// Per-pixel sums of camera samples.
    pub film: Film,
    /// Sums of splats (light paths reaching the camera), divided by spp at the end.
    pub splats: Film,
    /// Samples per pixel taken so far.
    pub samples: u64,
    /// Counters.
    pub counters: Counters,
}

impl Accumulator {
    /// An empty accumulator for a `width x height` image.
    pub fn new(width: u32, height: u32) -> Accumulator {
        Accumulator {
            film: Film::new(width, height),
            splats: Film::new(width, height),
            samples: 0,
            counters: Counters::default(),
        }
    }

    /// The image so far: camera samples' mean plus splats / spp.
    pub fn image(&self) -> crate::film::Image {
        let mut f = self.film.clone();
        f.merge(&self.splats);
        f.image(self.samples as f64)
    }
}

/// Image position of sample `s` of pixel (x, y): the sample's stratum (N samples per
/// cell, SW x SH cells) jittered by two random numbers.
#[inline]
pub fn film_position(world: &World, x: u32, y: u32, s: u64, rng: &mut Sampler) -> Vec2 {
    let st = &world.settings;
    let cell = s / st.samples_per_cell as u64;
    let cells = st.strata_x as u64 * st.strata_y as u64;
    let cell = cell % cells;
    let (cx, cy) = ((cell % st.strata_x as u64) as f32, (cell / st.strata_x as u64) as f32);
    let j = rng.uniform2();
    Vec2::new(x as f32 + (cx + j.x) / st.strata_x as f32, y as f32 + (cy + j.y) / st.strata_y as f32)
}

/// Renders samples `samples` (indices into each pixel's sequence) of every pixel and
/// adds them to `acc`. `progress` advances by one per tile.
pub fn render_pass(
    world: &World,
    integrator: &dyn Integrator,
    seed: u64,
    samples: Range<u64>,
    acc: &mut Accumulator,
    progress: &ProgressBar,
) {
    render_samples(world, integrator, seed, &SampleSet::range(samples), acc, progress, &StopFlag::new());
}

/// Renders the samples `set` of every pixel and adds them to `acc`; `progress`
/// advances by one per tile.
///
/// `stop` is checked before each tile. Once it is set, the tiles not yet started are
/// skipped, the pass is discarded (`acc` is left as it was) and false is returned: an
/// image must hold the same samples in every pixel.
pub fn render_samples(
    world: &World,
    integrator: &dyn Integrator,
    seed: u64,
    set: &SampleSet,
    acc: &mut Accumulator,
    progress: &ProgressBar,
    stop: &StopFlag,
) -> bool {
    let (w, h) = (world.camera.width, world.camera.height);
    let tiles_x = w.div_ceil(TILE);
    let tiles: Vec<(u32, u32)> =
        (0..h.div_ceil(TILE)).flat_map(|ty| (0..tiles_x).map(move |tx| (tx, ty))).collect();
    // One worker per thread takes tiles in turn until none is left, and sums its
    // pixels' samples in fixed point: integer sums make the order in which tiles finish
    // irrelevant. Splats are sorted into bands of rows, to be summed in parallel.
    let band_rows = h.div_ceil(SPLAT_BANDS).max(1);
    let bands = h.div_ceil(band_rows) as usize;
    let next = AtomicUsize::new(0);
    let workers: Option<Vec<WorkerResult>> = (0..rayon::current_num_threads())
        .into_par_iter()
        .map(|_| {
            let mut result = WorkerResult { splats: vec![Vec::new(); bands], ..WorkerResult::default() };
            let mut splats = Vec::new();
            while let Some(&(tx, ty)) = tiles.get(next.fetch_add(1, Ordering::Relaxed)) {
                if stop.requested() {
                    return None;
                }
                for y in ty * TILE..((ty + 1) * TILE).min(h) {
                    for x in tx * TILE..((tx + 1) * TILE).min(w) {
                        let index = (y * w + x) as usize;
                        let mut sum = [0i128; 3];
                        let seeds = PixelSeeds::new(seed, index as u64);
                        for s in set.iter() {
                            let mut rng = Sampler::of_pixel(&seeds, s);
                            let film = film_position(world, x, y, s, &mut rng);
                            // A pinhole needs no lens point: skipping its dimension keeps
                            // the later ones where they were.
                            let u_lens = if world.camera.lens_radius > 0.0 {
                                rng.uniform2()
                            } else {
                                rng.skip(1);
                                Vec2::ZERO
                            };
                            let ray = world.camera.generate_ray(film, u_lens);
                            let mut ctx = SampleContext {
                                rng: &mut rng,
                                splats: &mut splats,
                                counters: &mut result.counters,
                            };
                            let v = integrator.radiance(world, ray, &mut ctx);
                            if !add_fixed(&mut sum, v) {
                                result.counters.dropped += 1;
                            }
                        }
                        result.sums.push((index, sum));
                    }
                }
                for s in splats.drain(..) {
                    let (x, y) = (s.film.x as u32, s.film.y as u32);
                    if x < w && y < h {
                        result.splats[(y / band_rows) as usize].push((y * w + x, s.value));
                    }
                }
                progress.inc(1);
            }
            Some(result)
        })
        .collect();
    let Some(workers) = workers else { return false };
    let band_len = (band_rows * w) as usize;
    let dropped: u64 = acc
        .splats
        .sum
        .par_chunks_mut(band_len)
        .enumerate()
        .map(|(band, pixels)| {
            let mut dropped = 0;
            for &(index, v) in workers.iter().flat_map(|r| &r.splats[band]) {
                if !add_fixed(&mut pixels[index as usize - band * band_len], v) {
                    dropped += 1;
                }
            }
            dropped
        })
        .sum();
    acc.counters.dropped += dropped;
    for result in workers {
        for (index, v) in result.sums {
            let px = &mut acc.film.sum[index];
            (0..3).for_each(|c| px[c] += v[c]);
        }
        acc.counters += result.counters;
    }
    acc.samples += set.len();
    true
}

/// A progress bar on stderr when it is a terminal and `show` is set; hidden otherwise.
pub fn progress_bar(len: u64, message: &str, show: bool) -> ProgressBar {
    use std::io::IsTerminal;
    if !show || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:>10} [{bar:40}] {percent:>3}% {elapsed_precise} ETA {eta_precise}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(message.to_string());
    bar
}
