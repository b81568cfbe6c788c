//! Drives an integrator over the image: camera passes over tiles in parallel, on the
//! pass scheduler ([`run_jobs`]), with progress and counters. Every sample's random stream derives from (seed, pixel,
//! sample index), and the film sums exactly, so any thread count gives the same image.

use crate::base::Rgb;
use crate::film::{Film, add_fixed};
use crate::integrator::{CameraSample, Counters, Integrator};
use crate::passes::SampleSet;
use crate::sampler::PixelSeeds;
use crate::schedule::{Monitor, Unmonitored, run_jobs};
use crate::world::World;
use rayon::prelude::*;
use std::ops::Range;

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

/// What one tile of a camera pass rendered: its pixels' sums (index, fixed-point sum),
/// its splats (pixel index and value) sorted into bands of rows, and its counters.
#[derive(Default)]
struct TileResult {
    sums: Vec<(usize, [i128; 3])>,
    splats: Vec<Vec<(u32, Rgb)>>,
    counters: Counters,
}

/// Renders samples `samples` (indices into each pixel's sequence) of every pixel and
/// adds them to `acc`.
pub fn render_pass(
    world: &World,
    integrator: &dyn Integrator,
    seed: u64,
    samples: Range<u64>,
    acc: &mut Accumulator,
) {
    render_samples(world, integrator, seed, &SampleSet::range(samples), acc, &Unmonitored);
}

/// Renders the samples `set` of every pixel and adds them to `acc`; the monitor
/// advances by one per tile.
///
/// Once the monitor asks to stop, the tiles not yet started are skipped, the pass is
/// discarded (`acc` is left as it was) and false is returned: an image must hold the
/// same samples in every pixel.
pub fn render_samples(
    world: &World,
    integrator: &dyn Integrator,
    seed: u64,
    set: &SampleSet,
    acc: &mut Accumulator,
    monitor: &dyn Monitor,
) -> bool {
    let (w, h) = (world.camera.width, world.camera.height);
    let tiles_x = w.div_ceil(TILE);
    let tiles: Vec<(u32, u32)> =
        (0..h.div_ceil(TILE)).flat_map(|ty| (0..tiles_x).map(move |tx| (tx, ty))).collect();
    // Pixels sum their samples in fixed point: integer sums make the order in which
    // tiles finish irrelevant, so the whole pass is one window. Splats are sorted into
    // bands of rows, to be summed in parallel.
    let band_rows = h.div_ceil(SPLAT_BANDS).max(1);
    let bands = h.div_ceil(band_rows) as usize;
    let mut results = Vec::with_capacity(tiles.len());
    let render_tile = |job: usize| {
        let (tx, ty) = tiles[job];
        let mut result = TileResult { splats: vec![Vec::new(); bands], ..TileResult::default() };
        let mut splats = Vec::new();
        let (xs, ys) = (tx * TILE..((tx + 1) * TILE).min(w), ty * TILE..((ty + 1) * TILE).min(h));
        let pixels: Vec<(u32, u32)> = ys.flat_map(|y| xs.clone().map(move |x| (x, y))).collect();
        let seeds: Vec<PixelSeeds> =
            pixels.iter().map(|&(x, y)| PixelSeeds::new(seed, (y * w + x) as u64)).collect();
        let samples: Vec<CameraSample> = pixels
            .iter()
            .zip(&seeds)
            .flat_map(|(&(x, y), seeds)| set.iter().map(move |index| CameraSample { x, y, index, seeds }))
            .collect();
        let mut values = vec![Rgb::ZERO; samples.len()];
        integrator.radiance_of(world, &samples, &mut values, &mut splats, &mut result.counters);
        let per_pixel = set.len() as usize;
        for (&(x, y), values) in pixels.iter().zip(values.chunks(per_pixel.max(1))) {
            let mut sum = [0i128; 3];
            for &v in values {
                if !add_fixed(&mut sum, v) {
                    result.counters.dropped += 1;
                }
            }
            result.sums.push(((y * w + x) as usize, sum));
        }
        for s in splats {
            let (x, y) = (s.film.x as u32, s.film.y as u32);
            if x < w && y < h {
                result.splats[(y / band_rows) as usize].push((y * w + x, s.value));
            }
        }
        result
    };
    if !run_jobs(tiles.len(), tiles.len(), monitor, render_tile, |r| results.push(r)) {
        return false;
    }
    let band_len = (band_rows * w) as usize;
    let dropped: u64 = acc
        .splats
        .sum
        .par_chunks_mut(band_len)
        .enumerate()
        .map(|(band, pixels)| {
            let mut dropped = 0;
            for &(index, v) in results.iter().flat_map(|r| &r.splats[band]) {
                if !add_fixed(&mut pixels[index as usize - band * band_len], v) {
                    dropped += 1;
                }
            }
            dropped
        })
        .sum();
    acc.counters.dropped += dropped;
    for result in results {
        for (index, v) in result.sums {
            let px = &mut acc.film.sum[index];
            (0..3).for_each(|c| px[c] += v[c]);
        }
        acc.counters += result.counters;
    }
    acc.samples += set.len();
    true
}
