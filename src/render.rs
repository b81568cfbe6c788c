//! Drives an integrator over the image: camera passes over tiles in parallel, on the
//! pass scheduler ([`run_jobs`]), with progress and counters. Every sample's random stream derives from (seed, pixel,
//! sample index), and the film sums exactly, so any thread count gives the same image.

use crate::aov::{Aov, AovFilms, AovSet, first_hit, sample_values};
use crate::base::Rgb;
use crate::film::{Channel, FIXED_SCALE, Film, Image, add_fixed, to_fixed};
use crate::integrator::{CameraSample, Counters, Integrator};
use crate::passes::SampleSet;
use crate::sampler::{PixelSeeds, Rng, Sampler};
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
    /// Sums of splats (light paths reaching the camera), divided at the end by the
    /// camera samples per pixel of the whole image (see [`Accumulator::image`]).
    pub splats: Film,
    /// Samples per pixel of the passes taken so far (with adaptive sampling, the most
    /// any pixel holds).
    pub samples: u64,
    /// Counters.
    pub counters: Counters,
    /// Sums of the AOVs asked for (no films when none are).
    pub aovs: AovFilms,
    /// Sums of the odd-numbered samples alone, for error estimates; None when not kept.
    pub odd: Option<OddSums>,
    /// Samples each pixel holds, when pixels hold different numbers (adaptive
    /// sampling): pixel p holds its samples 0 .. n_p. None: every pixel holds `samples`.
    pub pixel_samples: Option<Vec<u64>>,
}

/// The sums of a render's odd-numbered samples (sample index 1, 3, 5, ...), beside the
/// sums of all: the two halves of every pixel, whose difference estimates its error.
#[derive(Clone, Debug, PartialEq)]
pub struct OddSums {
    /// Camera samples.
    pub film: Film,
    /// Splats of odd-numbered camera samples.
    pub splats: Film,
}

/// What a render keeps besides the image's sums.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Keep {
    /// The AOVs asked for.
    pub aovs: AovSet,
    /// The odd samples' sums ([`OddSums`]).
    pub halves: bool,
    /// Per-pixel sample counts (adaptive sampling).
    pub pixel_samples: bool,
}

impl Keep {
    /// Films of sums kept per pixel: camera samples and splats, their odd halves, and
    /// one for each AOV that is averaged (`spp` is the counts).
    fn films(self) -> u128 {
        let aov_films = self.aovs.iter().filter(|a| *a != Aov::Spp).count() as u128;
        2 + 2 * self.halves as u128 + aov_films
    }

    /// Bytes an [`Accumulator`] keeping this holds per pixel.
    pub fn kept_bytes_per_pixel(self) -> u128 {
        let counts = if self.pixel_samples { std::mem::size_of::<u64>() as u128 } else { 0 };
        self.films() * crate::film::FILM_BYTES_PER_PIXEL + counts
    }

    /// Bytes a render keeping this needs per pixel at its peak, when the output is
    /// written: the sums kept, the copy of the camera sums the image is made from, the
    /// f32 image, and each output channel twice in f32 (its plane and the file's bytes).
    pub fn bytes_per_pixel(self) -> u128 {
        let channels = 3 + self.aovs.iter().map(|a| a.channels().len() as u128).sum::<u128>();
        self.kept_bytes_per_pixel() + crate::film::FILM_BYTES_PER_PIXEL + 3 * 4 + 2 * 4 * channels
    }
}

impl Accumulator {
    /// An empty accumulator for a `width x height` image, keeping the image's sums only.
    pub fn new(width: u32, height: u32) -> Accumulator {
        Accumulator::keeping(width, height, Keep::default())
    }

    /// An empty accumulator that keeps what `keep` asks for besides the image.
    pub fn keeping(width: u32, height: u32, keep: Keep) -> Accumulator {
        let pixels = width as usize * height as usize;
        Accumulator {
            film: Film::new(width, height),
            splats: Film::new(width, height),
            samples: 0,
            counters: Counters::default(),
            aovs: AovFilms::new(keep.aovs, width, height),
            odd: keep
                .halves
                .then(|| OddSums { film: Film::new(width, height), splats: Film::new(width, height) }),
            pixel_samples: keep.pixel_samples.then(|| vec![0; pixels]),
        }
    }

    /// What this accumulator keeps besides the image.
    pub fn keep(&self) -> Keep {
        Keep { aovs: self.aovs.set, halves: self.odd.is_some(), pixel_samples: self.pixel_samples.is_some() }
    }

    /// Samples that pixel `index` holds.
    #[inline]
    pub fn samples_of(&self, index: usize) -> u64 {
        self.pixel_samples.as_ref().map_or(self.samples, |n| n[index])
    }

    /// Camera samples over the whole image.
    pub fn total_samples(&self) -> u64 {
        match &self.pixel_samples {
            Some(n) => n.iter().sum(),
            None => self.samples * self.film.sum.len() as u64,
        }
    }

    /// The image so far: each pixel's camera samples' mean plus its splats divided by
    /// the camera samples per pixel of the whole image.
    ///
    /// A splat comes from a light path that a camera sample traced, and lands on any
    /// pixel: the light paths are N = sum of n_p over all pixels, so a pixel's splats
    /// estimate its light-tracing share as P / N times their sum (P pixels), whatever
    /// number n_p of camera samples the pixel itself holds. With equal counts that is
    /// the sum divided by spp.
    pub fn image(&self) -> Image {
        let Some(counts) = &self.pixel_samples else {
            let mut f = self.film.clone();
            f.merge(&self.splats);
            return f.image(self.samples as f64);
        };
        let splat_scale = per_camera_sample(self.film.sum.len() as u64, self.total_samples());
        let pixels = (self.film.sum.iter().zip(&self.splats.sum).zip(counts))
            .map(|((f, s), &n)| {
                let inv = per_camera_sample(1, n);
                std::array::from_fn(|c| (f[c] as f64 * inv + s[c] as f64 * splat_scale) as f32)
            })
            .collect();
        Image { width: self.film.width, height: self.film.height, pixels }
    }

    /// The AOVs asked for, as named channels (`albedo.R`, ..., `spp.Y`), rows top to bottom.
    pub fn aov_channels(&self) -> Vec<(Aov, Vec<Channel>)> {
        let n = self.film.sum.len();
        let mut out = Vec::new();
        for aov in self.aovs.set.iter() {
            let channel = |c: usize, values: Vec<f32>| Channel {
                name: format!("{}.{}", aov.name(), aov.channels()[c]),
                values,
            };
            let channels = match self.aovs.films().find(|(a, _)| *a == aov) {
                Some((_, film)) => (0..aov.channels().len())
                    .map(|c| {
                        let values = (0..n)
                            .map(|i| {
                                (film.sum[i][c] as f64 * per_camera_sample(1, self.samples_of(i))) as f32
                            })
                            .collect();
                        channel(c, values)
                    })
                    .collect(),
                None => vec![channel(0, (0..n).map(|i| self.samples_of(i) as f32).collect())],
            };
            out.push((aov, channels));
        }
        out
    }

    /// The image and the AOVs as named channels: `R`, `G`, `B`, then
    /// [`Accumulator::aov_channels`].
    pub fn channels(&self) -> Vec<Channel> {
        let mut out = self.image().planes(["R", "G", "B"]);
        out.extend(self.aov_channels().into_iter().flat_map(|(_, c)| c));
        out
    }

    /// Adds `other`'s sums and counts (an accumulator of the same size and outputs,
    /// holding other samples, e.g. another part).
    pub fn merge(&mut self, other: &Accumulator) {
        self.film.merge(&other.film);
        self.splats.merge(&other.splats);
        self.samples += other.samples;
        self.counters += other.counters;
        self.aovs.merge(&other.aovs);
        if let (Some(a), Some(b)) = (self.odd.as_mut(), other.odd.as_ref()) {
            a.film.merge(&b.film);
            a.splats.merge(&b.splats);
        }
        if let (Some(a), Some(b)) = (self.pixel_samples.as_mut(), other.pixel_samples.as_ref()) {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
        }
    }
}

/// The factor that turns a fixed-point sum over `samples` samples into `units` times
/// their mean (0 for no samples).
#[inline]
pub fn per_camera_sample(units: u64, samples: u64) -> f64 {
    if samples == 0 { 0.0 } else { units as f64 / (samples as f64 * FIXED_SCALE) }
}

/// The stratification cell of a pixel's sample `s`, and its position in the pixel's
/// sequence of random numbers.
///
/// The samples take the cells round by round: round r = s / C (C cells) visits every
/// cell once, cell c taking its sample r, starting from cell r mod C, so that any first
/// samples of a pixel (a pass, a render stopped early) cover its cells evenly, and its
/// odd and its even samples each visit every cell once in any two rounds.
///
/// A pixel's sequence holds the N samples of cell 0, then the N of cell 1, and so on:
/// consecutive positions of a scrambled Sobol sequence jitter one cell well. Over all
/// N C samples this is a permutation, so a complete render holds the very samples that
/// taking the cells one after the other would.
///
/// Renders that keep halves ([`Keep::halves`]) draw their even and their odd samples
/// from two sequences scrambled independently, sample s at position s / 2 of its half's:
/// the two halves are then independent estimates, whose difference measures the error
/// of their mean. Samples of one sequence are not: consecutive ones are stratified
/// against each other, and halves of one sequence differ by more than their mean errs.
#[inline]
pub fn sample_place(world: &World, s: u64, halves: bool) -> (u64, u64) {
    let st = &world.settings;
    let cells = (st.strata_x as u64 * st.strata_y as u64).max(1);
    let round = s / cells;
    let cell = (s % cells + round % cells) % cells;
    let index = if halves { s / 2 } else { cell * st.samples_per_cell as u64 + round };
    (cell, index)
}

/// The sums of one pixel's samples in a pass: the image's, the odd samples' and the
/// AOVs' (albedo, normal, depth, by [`Aov`] number), the last two left at zero when not
/// kept.
#[derive(Clone, Copy, Default)]
struct PixelSums {
    value: [i128; 3],
    odd: [i128; 3],
    aovs: [[i128; 3]; 3],
}

/// A splat of a tile: pixel index, value, and whether an odd-numbered sample made it.
type TileSplat = (u32, Rgb, bool);

/// What one tile of a camera pass rendered: its pixels' sums (index, sums), its splats
/// sorted into bands of rows, its counters, and how many pixels it sampled.
#[derive(Default)]
struct TileResult {
    sums: Vec<(usize, PixelSums)>,
    splats: Vec<Vec<TileSplat>>,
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
/// advances by one per tile. As [`render_pixels`] with every pixel active.
pub fn render_samples(
    world: &World,
    integrator: &dyn Integrator,
    seed: u64,
    set: &SampleSet,
    acc: &mut Accumulator,
    monitor: &dyn Monitor,
) -> bool {
    render_pixels(world, integrator, seed, set, None, acc, monitor)
}

/// Renders one pass and adds it to `acc`: `set.len()` samples of every pixel that
/// `active` marks (all when None). Where `acc` counts samples per pixel, pixel p renders
/// its next samples `n_p .. n_p + set.len()`, otherwise the samples `set`. The monitor
/// advances by one per tile.
///
/// Once the monitor asks to stop, the tiles not yet started are skipped, the pass is
/// discarded (`acc` is left as it was) and false is returned: an image must hold the
/// samples of whole passes.
pub fn render_pixels(
    world: &World,
    integrator: &dyn Integrator,
    seed: u64,
    set: &SampleSet,
    active: Option<&[bool]>,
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
    // With pixels left out (adaptive sampling), the active ones are dealt out in row
    // order to as many jobs as there are tiles: late in a render the few pixels that
    // still need samples sit in a few tiles, which one or two threads would do alone.
    let active_list: Vec<u32> =
        active.map_or(Vec::new(), |a| (0..a.len()).filter(|&i| a[i]).map(|i| i as u32).collect());
    let share = active_list.len().div_ceil(tiles.len()).max(1);
    let pass = PassJob {
        world,
        integrator,
        seed,
        set,
        starts: acc.pixel_samples.as_deref(),
        keep: acc.keep(),
        band_rows,
        bands,
    };
    let job = |k: usize| match active {
        None => pass.tile(tiles[k]),
        Some(_) => {
            let range = (k * share).min(active_list.len())..((k + 1) * share).min(active_list.len());
            pass.pixels(active_list[range].iter().map(|&i| (i % w, i / w)))
        }
    };
    let mut results = Vec::with_capacity(tiles.len());
    if !run_jobs(tiles.len(), tiles.len(), monitor, job, |r| results.push(r)) {
        return false;
    }
    add_splats(acc, &results, (band_rows * w) as usize);
    for result in results {
        for (index, v) in result.sums {
            add_sums(&mut acc.film.sum[index], &v.value);
            if let Some(odd) = acc.odd.as_mut() {
                add_sums(&mut odd.film.sum[index], &v.odd);
            }
            for (aov, film) in acc.aovs.films_mut() {
                add_sums(&mut film.sum[index], &v.aovs[aov as usize]);
            }
            if let Some(n) = acc.pixel_samples.as_mut() {
                n[index] += set.len();
            }
        }
        acc.counters += result.counters;
    }
    acc.samples += set.len();
    true
}

#[inline]
fn add_sums(a: &mut [i128; 3], b: &[i128; 3]) {
    (0..3).for_each(|c| a[c] += b[c]);
}

/// Adds the tiles' splats to the film (and the odd ones to the odd samples' film), band
/// by band in parallel; counts those that were not finite as dropped.
fn add_splats(acc: &mut Accumulator, results: &[TileResult], band_len: usize) {
    let odd = acc.odd.as_mut().map(|o| &mut o.splats.sum[..]);
    let add_band = |band: usize, pixels: &mut [[i128; 3]], mut odd: Option<&mut [[i128; 3]]>| {
        let mut dropped = 0;
        for &(index, v, is_odd) in results.iter().flat_map(|r| &r.splats[band]) {
            let i = index as usize - band * band_len;
            if !add_fixed(&mut pixels[i], v) {
                dropped += 1;
            } else if let (true, Some(odd)) = (is_odd, odd.as_deref_mut()) {
                add_fixed(&mut odd[i], v);
            }
        }
        dropped
    };
    let dropped: u64 = match odd {
        Some(odd) => acc
            .splats
            .sum
            .par_chunks_mut(band_len)
            .zip(odd.par_chunks_mut(band_len))
            .enumerate()
            .map(|(band, (pixels, odd))| add_band(band, pixels, Some(odd)))
            .sum(),
        None => acc
            .splats
            .sum
            .par_chunks_mut(band_len)
            .enumerate()
            .map(|(band, pixels)| add_band(band, pixels, None))
            .sum(),
    };
    acc.counters.dropped += dropped;
}

/// One camera pass, as its tiles need it.
struct PassJob<'a> {
    world: &'a World,
    integrator: &'a dyn Integrator,
    seed: u64,
    set: &'a SampleSet,
    /// Samples each pixel holds, where pixels count their own.
    starts: Option<&'a [u64]>,
    keep: Keep,
    band_rows: u32,
    bands: usize,
}

impl PassJob<'_> {
    /// Renders the pixels of tile (tx, ty).
    fn tile(&self, (tx, ty): (u32, u32)) -> TileResult {
        let (w, h) = (self.world.camera.width, self.world.camera.height);
        let rows = ty * TILE..((ty + 1) * TILE).min(h);
        self.pixels(rows.flat_map(|y| (tx * TILE..((tx + 1) * TILE).min(w)).map(move |x| (x, y))))
    }

    /// Renders the pixels `pixels`, (x, y) each: their camera samples go to the
    /// integrator all at once (the even and the odd ones apart, where halves are kept,
    /// so that their splats stay apart too).
    fn pixels(&self, pixels: impl Iterator<Item = (u32, u32)>) -> TileResult {
        let world = self.world;
        let (w, h) = (world.camera.width, world.camera.height);
        let pixels: Vec<(u32, u32)> = pixels.collect();
        let index_of = |(x, y): (u32, u32)| (y * w + x) as usize;
        let seeds: Vec<PixelSeeds> =
            pixels.iter().map(|&p| PixelSeeds::new(self.seed, index_of(p) as u64)).collect();
        let odd_seeds: Vec<PixelSeeds> = match self.keep.halves {
            true => {
                pixels.iter().map(|&p| PixelSeeds::new(self.seed ^ ODD_HALF, index_of(p) as u64)).collect()
            }
            false => Vec::new(),
        };
        // Each sample, with the slot of its pixel and its number there.
        let mut samples: [Vec<CameraSample>; 2] = [Vec::new(), Vec::new()];
        let mut owners: [Vec<(usize, u64)>; 2] = [Vec::new(), Vec::new()];
        for (slot, &(x, y)) in pixels.iter().enumerate() {
            let set = match self.starts {
                Some(n) => SampleSet::range(n[index_of((x, y))]..n[index_of((x, y))] + self.set.len()),
                None => self.set.clone(),
            };
            for s in set.iter() {
                let (cell, index) = sample_place(world, s, self.keep.halves);
                let odd = self.keep.halves && s % 2 == 1;
                let seeds = if odd { &odd_seeds[slot] } else { &seeds[slot] };
                samples[usize::from(odd)].push(CameraSample { x, y, cell, index, seeds });
                owners[usize::from(odd)].push((slot, s));
            }
        }
        let mut result = TileResult { splats: vec![Vec::new(); self.bands], ..TileResult::default() };
        let mut sums = vec![PixelSums::default(); pixels.len()];
        for odd in [false, true] {
            let (samples, owners) = (&samples[usize::from(odd)], &owners[usize::from(odd)]);
            if samples.is_empty() {
                continue;
            }
            let mut values = vec![Rgb::ZERO; samples.len()];
            let mut splats = Vec::new();
            self.integrator.radiance_of(world, samples, &mut values, &mut splats, &mut result.counters);
            for (&v, &(slot, _)) in values.iter().zip(owners) {
                match to_fixed(v) {
                    Some(f) => {
                        add_sums(&mut sums[slot].value, &f);
                        if odd {
                            add_sums(&mut sums[slot].odd, &f);
                        }
                    }
                    None => result.counters.dropped += 1,
                }
            }
            for s in splats {
                let (x, y) = (s.film.x as u32, s.film.y as u32);
                if x < w && y < h {
                    result.splats[(y / self.band_rows) as usize].push((y * w + x, s.value, odd));
                }
            }
            if self.keep.aovs.needs_first_hit() {
                self.first_hits(samples, owners, &mut sums, &mut result.counters);
            }
        }
        result.sums = pixels.iter().zip(sums).map(|(&p, s)| (index_of(p), s)).collect();
        result
    }

    /// Adds the first-hit AOVs of `samples` (owned by the pixel slots `owners`) to their
    /// pixels' sums. Their camera rays are drawn again from the samples' numbers; the
    /// hits' own random choices come from a stream of their own.
    fn first_hits(
        &self,
        samples: &[CameraSample],
        owners: &[(usize, u64)],
        sums: &mut [PixelSums],
        counters: &mut Counters,
    ) {
        let world = self.world;
        for (sample, &(slot, s)) in samples.iter().zip(owners) {
            let mut rng = Sampler::of_pixel(sample.seeds, sample.index);
            let ray = world.primary_ray(sample.x, sample.y, sample.cell, &mut rng);
            let pixel = (sample.y * world.camera.width + sample.x) as u64;
            let mut aov_rng = Rng::new(self.seed ^ AOV_STREAM, pixel, s);
            let hit = first_hit(world, ray, &mut aov_rng, counters);
            for (sum, v) in sums[slot].aovs.iter_mut().zip(sample_values(&hit)) {
                add_fixed(sum, v);
            }
        }
    }
}

/// Keys the first-hit queries' random streams apart from every other stream of a sample.
const AOV_STREAM: u64 = 0x414f_5653_5452_4d00;
/// Keys the odd samples' sequences apart from the even ones', where halves are kept.
const ODD_HALF: u64 = 0x4f44_4448_414c_4600;

#[cfg(test)]
mod tests {
    use super::*;

    /// What `Keep` counts is what an accumulator holds, for every combination of
    /// outputs, and the scene language's least figure is the image's alone.
    #[test]
    fn memory_figures_count_what_accumulators_hold() {
        let (w, h) = (5u32, 3u32);
        let pixels = (w * h) as u128;
        for bits in 0..16u8 {
            let aovs = AovSet::from_bits(bits).expect("four AOV bits");
            for (halves, pixel_samples) in [(false, false), (true, false), (true, true)] {
                let keep = Keep { aovs, halves, pixel_samples };
                let acc = Accumulator::keeping(w, h, keep);
                let films = [&acc.film, &acc.splats]
                    .into_iter()
                    .chain(acc.odd.iter().flat_map(|o| [&o.film, &o.splats]))
                    .chain(acc.aovs.films().map(|(_, f)| f));
                let mut held: u128 = films.map(|f| f.sum.len() as u128 * 48).sum();
                held += acc.pixel_samples.as_ref().map_or(0, |n| n.len() as u128 * 8);
                assert_eq!(keep.kept_bytes_per_pixel() * pixels, held, "{keep:?}");
                let channels: u128 = acc.channels().iter().map(|c| c.values.len() as u128).sum();
                let written = held + 48 * pixels + 12 * pixels + 8 * channels;
                assert_eq!(keep.bytes_per_pixel() * pixels, written, "{keep:?}");
            }
        }
        assert_eq!(Keep::default().bytes_per_pixel(), crate::scene::parser::image_bytes(1, 1));
    }

    /// With per-pixel sample counts a pixel's camera samples are averaged over its own
    /// count, and the splats over the camera samples of the whole image: light paths
    /// land anywhere, and every camera sample traced one.
    #[test]
    fn adaptive_images_normalise_splats_by_the_whole_image() {
        let keep = Keep { pixel_samples: true, ..Keep::default() };
        let mut acc = Accumulator::keeping(2, 1, keep);
        let one = crate::film::to_fixed(Rgb::ONE).expect("finite");
        acc.film.sum = vec![one.map(|c| c * 2), one.map(|c| c * 6)];
        acc.splats.sum = vec![one.map(|c| c * 8), [0; 3]];
        acc.pixel_samples = Some(vec![2, 6]);
        acc.samples = 6;
        let img = acc.image();
        // Pixel 0: 2 / 2 + 8 * 2 pixels / 8 camera samples; pixel 1: 6 / 6.
        assert_eq!(img.pixels, vec![[3.0; 3], [1.0; 3]]);
        // Equal counts give what the uniform image gives (up to rounding).
        acc.pixel_samples = Some(vec![6, 6]);
        let mut uniform = acc.clone();
        uniform.pixel_samples = None;
        for (a, b) in acc.image().pixels.iter().zip(&uniform.image().pixels) {
            assert!((0..3).all(|c| (a[c] - b[c]).abs() <= 1e-6 * b[c].abs()), "{a:?} vs {b:?}");
        }
        assert_eq!(acc.total_samples(), uniform.total_samples());
    }
}
