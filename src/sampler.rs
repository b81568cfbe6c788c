//! Deterministic random numbers: every pixel sample has its own stream, derived from
//! (seed, pixel, sample index), so images do not depend on thread scheduling.

use crate::base::hash::{mix64, mix64_lanes};
use crate::base::wide::{W, Wf, Wm, Wq, Wu};
use glam::Vec2;

/// Where the steps of a path draw their numbers from: a camera sample's [`Sampler`]
/// or a light path's [`Rng`].
pub trait Random {
    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f32;
    /// A point uniform in [0, 1)^2.
    fn uniform2(&mut self) -> Vec2;
    /// Moves past one 1D request without using it, so that the requests after it get
    /// the numbers they would have had.
    fn skip_uniform(&mut self);
}

/// A PCG32 generator (O'Neill 2014): small state, good statistics, fast.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    /// The stream for one key, e.g. (seed, pixel, sample).
    pub fn new(seed: u64, a: u64, b: u64) -> Rng {
        let s = mix64(seed ^ mix64(a.wrapping_add(0x9e37_79b9_7f4a_7c15) ^ mix64(b)));
        let mut r = Rng { state: 0, inc: (mix64(s ^ 0xda3e_39cb_94b9_5bdb) << 1) | 1 };
        r.next_u32();
        r.state = r.state.wrapping_add(s);
        r.next_u32();
        r
    }

    /// Next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// Two uniforms in [0, 1).
    #[inline]
    pub fn uniform2(&mut self) -> Vec2 {
        Vec2::new(self.uniform(), self.uniform())
    }
}

impl Random for Rng {
    #[inline(always)]
    fn uniform(&mut self) -> f32 {
        Rng::uniform(self)
    }

    #[inline(always)]
    fn uniform2(&mut self) -> Vec2 {
        Rng::uniform2(self)
    }

    /// A stream serves its numbers in order: the one skipped is drawn and dropped.
    #[inline(always)]
    fn skip_uniform(&mut self) {
        self.next_u32();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u32> = {
            let mut r = Rng::new(1, 2, 3);
            (0..4).map(|_| r.next_u32()).collect()
        };
        let b: Vec<u32> = {
            let mut r = Rng::new(1, 2, 3);
            (0..4).map(|_| r.next_u32()).collect()
        };
        let c: Vec<u32> = {
            let mut r = Rng::new(1, 2, 4);
            (0..4).map(|_| r.next_u32()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    /// Lanes draw what their samplers draw alone, through any mix of requests, skips
    /// and lanes that sit out, into the stream past the scrambled dimensions.
    #[test]
    fn lanes_draw_their_samplers_numbers() {
        let seeds: Vec<PixelSeeds> = (0..W as u64).map(|p| PixelSeeds::new(11, p)).collect();
        let mut lanes = SamplerLanes::new(&seeds[0]);
        let mut alone: Vec<Sampler> =
            (0..W).map(|i| Sampler::of_pixel(&seeds[i], 3 * i as u64 + 1)).collect();
        (0..W).for_each(|i| lanes.start(i, &seeds[i], 3 * i as u64 + 1));
        let mut rng = Rng::new(1, 2, 3);
        for step in 0..90 {
            let mask: [bool; W] = std::array::from_fn(|_| rng.uniform() < 0.8);
            let m = Wm::from_bools(&mask);
            match step % 4 {
                0 => {
                    let got = lanes.uniform(m);
                    for i in 0..W {
                        let want = if mask[i] { alone[i].uniform() } else { 0.0 };
                        assert_eq!(got.0[i].to_bits(), want.to_bits(), "step {step}, lane {i}");
                    }
                }
                1 => {
                    let (x, y) = lanes.uniform2(m);
                    for i in 0..W {
                        let want = if mask[i] { alone[i].uniform2() } else { Vec2::ZERO };
                        assert_eq!(
                            (x.0[i].to_bits(), y.0[i].to_bits()),
                            (want.x.to_bits(), want.y.to_bits()),
                            "step {step}, lane {i}"
                        );
                    }
                }
                2 => {
                    lanes.skip(m);
                    (0..W).filter(|&i| mask[i]).for_each(|i| alone[i].skip(1));
                }
                _ => {
                    // A lane served on its own, by its sampler, and taken back.
                    let i = step % W;
                    let mut one = lanes.lane(i);
                    assert_eq!(one.uniform2(), alone[i].uniform2());
                    lanes.set_lane(i, &one);
                }
            }
        }
        let mut a = lanes.lane(5);
        assert_eq!(a.uniform().to_bits(), alone[5].uniform().to_bits());
    }

    #[test]
    fn uniform_mean_is_one_half() {
        let mut r = Rng::new(7, 0, 0);
        let n = 100_000;
        let mean: f64 = (0..n).map(|_| r.uniform() as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005);
    }
}

/// The Laine-Karras permutation at the heart of Burley's (2020) hash-based Owen
/// scrambling, on bit-reversed values: each output bit depends only on the input bits
/// below it, which in reversed order are the bits above it.
#[inline]
fn laine_karras(mut v: u32, seed: u32) -> u32 {
    v = v.wrapping_add(seed);
    for m in LAINE_KARRAS {
        v ^= v.wrapping_mul(m);
    }
    v
}

/// The multipliers of [`laine_karras`]'s four steps.
const LAINE_KARRAS: [u32; 4] = [0x6c50_b47c, 0xb82f_1e52, 0xc7af_e638, 0x8d22_f6e6];

/// What a dimension's number is multiplied by before it is mixed into its pixel's seed
/// (`PixelSeeds::new`).
const DIMENSION_MIX: u64 = 0xd1b5_4a32_d192_ed03;

/// Nested uniform (Owen) scrambling of `x`: reverse the bits, permute, reverse back.
#[cfg(test)]
fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

/// The second dimension of the Sobol sequence (the first is the bit reversal), bit
/// reversed, by tables of its generator matrix applied to each byte of the index.
/// Reversal commutes with the XOR of the matrix product, so the tables hold the
/// reversed direction numbers.
#[inline]
fn sobol_dim1_reversed(index: u32) -> u32 {
    let t = &SOBOL_DIM1_TABLES;
    t[0][(index & 0xff) as usize]
        ^ t[1][((index >> 8) & 0xff) as usize]
        ^ t[2][((index >> 16) & 0xff) as usize]
        ^ t[3][(index >> 24) as usize]
}

/// `SOBOL_DIM1_TABLES[k][b]`: the XOR of the reversed direction numbers of the set bits
/// of byte `b` at byte position `k` of the index.
static SOBOL_DIM1_TABLES: [[u32; 256]; 4] = sobol_dim1_tables();

const fn sobol_dim1_tables() -> [[u32; 256]; 4] {
    // Direction numbers of dimension 1: v_0 = 2^31, v_i = v_{i-1} ^ (v_{i-1} >> 1).
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut i = 1;
    while i < 32 {
        v[i] = v[i - 1] ^ (v[i - 1] >> 1);
        i += 1;
    }
    let mut t = [[0u32; 256]; 4];
    let mut k = 0;
    while k < 4 {
        let mut b = 0;
        while b < 256 {
            let mut x = 0;
            let mut bit = 0;
            while bit < 8 {
                if b & (1 << bit) != 0 {
                    x ^= v[k * 8 + bit];
                }
                bit += 1;
            }
            t[k][b] = x.reverse_bits();
            b += 1;
        }
        k += 1;
    }
    t
}

#[inline]
fn unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Dimensions served from the scrambled Sobol points; later ones (deep bounces, where
/// stratification no longer shows) come from a PCG stream.
const SOBOL_DIMENSIONS: u32 = 24;

/// The random numbers of one pixel sample.
///
/// Each request (1D or 2D) is its own dimension: the sample's index within the pixel is
/// shuffled by a nested uniform scramble seeded by (pixel, dimension), and the point
/// of the first two Sobol dimensions at that index is Owen-scrambled. So every
/// dimension is well stratified over a pixel's samples, and dimensions are decorrelated
/// (Burley, "Practical Hash-based Owen Scrambling", 2020).
#[derive(Clone, Debug)]
pub struct Sampler<'a> {
    index: u32,
    /// `index` bit reversed: the first Sobol dimension's point, which the index shuffle
    /// scrambles.
    reversed_index: u32,
    /// The pixel's seeds, borrowed from the render loop (a copy per sample cost 1% of a
    /// render's instructions), or owned by a sampler made on its own.
    seeds: std::borrow::Cow<'a, PixelSeeds>,
    dim: u32,
    rng: Option<Rng>,
}

/// The seeds of one pixel's scrambled dimensions: for each, the seed of the index
/// shuffle and of the scrambles of its two coordinates. They are the same for every
/// sample of the pixel, so they are hashed once per pixel.
#[derive(Clone, Debug)]
pub struct PixelSeeds {
    seed: u64,
    dims: [[u32; 3]; SOBOL_DIMENSIONS as usize],
}

impl PixelSeeds {
    /// The seeds of pixel `pixel`, for a render seed.
    pub fn new(seed: u64, pixel: u64) -> PixelSeeds {
        let pixel_seed = mix64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ mix64(pixel ^ 0x5555_5555_0000));
        let dims = std::array::from_fn(|d| {
            let h = mix64(pixel_seed ^ (d as u64).wrapping_mul(DIMENSION_MIX));
            [h as u32, (h >> 32) as u32, mix64(h) as u32]
        });
        PixelSeeds { seed: pixel_seed, dims }
    }
}

impl Sampler<'static> {
    /// The sampler of sample `sample` of pixel `pixel`, for a render seed.
    pub fn new(seed: u64, pixel: u64, sample: u64) -> Sampler<'static> {
        Sampler::with_seeds(std::borrow::Cow::Owned(PixelSeeds::new(seed, pixel)), sample)
    }
}

impl<'a> Sampler<'a> {
    /// The sampler of sample `sample` of the pixel whose seeds are `seeds`.
    pub fn of_pixel(seeds: &'a PixelSeeds, sample: u64) -> Sampler<'a> {
        Sampler::with_seeds(std::borrow::Cow::Borrowed(seeds), sample)
    }

    fn with_seeds(seeds: std::borrow::Cow<'a, PixelSeeds>, sample: u64) -> Sampler<'a> {
        let index = sample as u32;
        Sampler { index, reversed_index: index.reverse_bits(), seeds, dim: 0, rng: None }
    }

    /// The PCG stream for dimensions past the scrambled ones, started on first use
    /// (most samples never need it).
    fn stream(&mut self) -> &mut Rng {
        let (seed, index) = (self.seeds.seed, self.index);
        self.rng.get_or_insert_with(|| Rng::new(seed, index as u64, 0x5052_4e47))
    }

    /// The next dimension's seeds (shuffle, first and second coordinate), or None past
    /// the scrambled dimensions.
    #[inline]
    fn dimension_seed(&mut self) -> Option<[u32; 3]> {
        let d = self.dim as usize;
        self.dim += 1;
        self.seeds.dims.get(d).copied()
    }

    /// Moves past `n` requests (1D or 2D) without computing them, so that the requests
    /// after them keep their dimensions. Past the scrambled dimensions, where numbers
    /// come from one stream in order, it only counts.
    #[inline]
    pub fn skip(&mut self, n: u32) {
        self.dim += n;
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        match self.dimension_seed() {
            Some([shuffle, sx, _]) => {
                // The shuffled index i, then the first Sobol dimension at i (the reversal
                // of i), Owen scrambled: the two middle reversals cancel.
                let i = laine_karras(self.reversed_index, shuffle).reverse_bits();
                unit(laine_karras(i, sx).reverse_bits())
            }
            None => self.stream().uniform(),
        }
    }

    /// A point uniform in [0, 1)^2.
    #[inline]
    pub fn uniform2(&mut self) -> Vec2 {
        match self.dimension_seed() {
            Some([shuffle, sx, sy]) => {
                let i = laine_karras(self.reversed_index, shuffle).reverse_bits();
                let x = laine_karras(i, sx).reverse_bits();
                // Left alone, the compiler pairs the two scrambles into vector
                // multiplications, whose latency (10 cycles on recent Intel cores, 3 for
                // a scalar one) each of the four steps pays in full. The barrier keeps
                // `y` scalar: 4% faster renders of the Cornell box.
                let y = std::hint::black_box(laine_karras(sobol_dim1_reversed(i), sy)).reverse_bits();
                Vec2::new(unit(x), unit(y))
            }
            None => self.stream().uniform2(),
        }
    }
}

impl Random for Sampler<'_> {
    #[inline(always)]
    fn uniform(&mut self) -> f32 {
        Sampler::uniform(self)
    }

    #[inline(always)]
    fn uniform2(&mut self) -> Vec2 {
        Sampler::uniform2(self)
    }

    #[inline(always)]
    fn skip_uniform(&mut self) {
        self.skip(1);
    }
}

/// The samplers of a batch of camera samples, one per lane ([`W`] lanes), drawing side
/// by side. Each lane draws the very numbers its own [`Sampler`] would: the scrambles,
/// the Sobol point and the PCG streams past the scrambled dimensions are the same
/// operations, run over the lanes as vector instructions.
#[derive(Clone, Debug)]
pub struct SamplerLanes<'a> {
    seeds: [&'a PixelSeeds; W],
    /// The seed of each lane's pixel (`PixelSeeds::seed`), whose dimensions' seeds the
    /// lanes hash side by side rather than gather from the pixels' tables.
    pixel: Wq,
    index: Wu,
    reversed: Wu,
    dim: Wu,
    /// The PCG streams (`Rng`), of the lanes where `streaming` is set.
    state: Wq,
    inc: Wq,
    streaming: Wm,
}

impl<'a> SamplerLanes<'a> {
    /// Lanes all holding sample 0 of the pixel of `seeds` (until they start their own).
    pub fn new(seeds: &'a PixelSeeds) -> SamplerLanes<'a> {
        SamplerLanes {
            seeds: [seeds; W],
            pixel: Wq::splat(seeds.seed),
            index: Wu::splat(0),
            reversed: Wu::splat(0),
            dim: Wu::splat(0),
            state: Wq::splat(0),
            inc: Wq::splat(0),
            streaming: Wm::FALSE,
        }
    }

    /// Lane `i` takes the sampler of sample `sample` of the pixel of `seeds`.
    #[inline(always)]
    pub fn start(&mut self, i: usize, seeds: &'a PixelSeeds, sample: u64) {
        let index = sample as u32;
        self.seeds[i] = seeds;
        self.pixel.0[i] = seeds.seed;
        self.index.0[i] = index;
        self.reversed.0[i] = index.reverse_bits();
        self.dim.0[i] = 0;
        self.streaming.set(i, false);
    }

    /// Lane `i`'s sampler on its own, in the state the lane left it.
    pub fn lane(&self, i: usize) -> Sampler<'a> {
        let rng = self.streaming.get(i).then(|| Rng { state: self.state.0[i], inc: self.inc.0[i] });
        Sampler {
            index: self.index.0[i],
            reversed_index: self.reversed.0[i],
            seeds: std::borrow::Cow::Borrowed(self.seeds[i]),
            dim: self.dim.0[i],
            rng,
        }
    }

    /// Lane `i` takes up the state of `s`, its own sampler on its own (from
    /// [`SamplerLanes::lane`]) after the requests it served.
    #[inline(always)]
    pub fn set_lane(&mut self, i: usize, s: &Sampler<'a>) {
        debug_assert_eq!(s.index, self.index.0[i], "another sample's sampler");
        self.dim.0[i] = s.dim;
        self.streaming.set(i, s.rng.is_some());
        if let Some(r) = &s.rng {
            (self.state.0[i], self.inc.0[i]) = (r.state, r.inc);
        }
    }

    /// Moves the lanes of `mask` past one request.
    #[inline(always)]
    pub fn skip(&mut self, mask: Wm) {
        self.dim = mask.select_u(self.dim + Wu::splat(1), self.dim);
    }

    /// The next dimension of the lanes of `mask`: the hash its seeds come from (see
    /// [`dimension_hash`]; any number where the lane is past the scrambled
    /// dimensions), the lanes that draw from their scrambled dimensions and those that
    /// draw from their streams, which are started here where they were not.
    #[inline(always)]
    fn dimension(&mut self, mask: Wm) -> (Wq, Wm, Wm) {
        let scrambled = mask & self.dim.lt(Wu::splat(SOBOL_DIMENSIONS));
        let h = dimension_hash(self.pixel, self.dim);
        self.skip(mask);
        let streamed = scrambled.andnot(mask);
        let starting = self.streaming.andnot(streamed);
        if starting.any() {
            for i in starting.lanes() {
                let r = Rng::new(self.seeds[i].seed, self.index.0[i] as u64, 0x5052_4e47);
                (self.state.0[i], self.inc.0[i]) = (r.state, r.inc);
            }
            self.streaming = self.streaming | starting;
        }
        (h, scrambled, streamed)
    }

    /// `Rng::next_u32` of the streams of the lanes of `mask` (the others keep their
    /// state and give any number).
    #[inline(always)]
    fn next_u32(&mut self, mask: Wm) -> Wu {
        let old = self.state;
        self.state = mask.select_q(old * Wq::splat(6_364_136_223_846_793_005) + self.inc, old);
        let xorshifted = (((old >> 18) ^ old) >> 27).low();
        xorshifted.rotate_right((old >> 59).low())
    }

    /// The shuffled index of each lane in the dimension whose shuffle seeds are `shuffle`.
    #[inline(always)]
    fn shuffled(&self, shuffle: Wu) -> Wu {
        laine_karras_lanes(self.reversed, shuffle).reverse_bits()
    }

    /// Uniform in [0, 1) for each lane of `mask` (zero for the others).
    #[inline(always)]
    pub fn uniform(&mut self, mask: Wm) -> Wf {
        let (h, scrambled, streamed) = self.dimension(mask);
        let (shuffle, sx) = (h.low(), (h >> 32).low());
        let idx = self.shuffled(shuffle);
        let mut x = scrambled.select(laine_karras_lanes(idx, sx).reverse_bits().unit(), Wf::splat(0.0));
        if streamed.any() {
            x = streamed.select(self.next_u32(streamed).unit(), x);
        }
        x
    }

    /// A point uniform in [0, 1)^2 for each lane of `mask` (zero for the others).
    #[inline(always)]
    pub fn uniform2(&mut self, mask: Wm) -> (Wf, Wf) {
        let (h, scrambled, streamed) = self.dimension(mask);
        let (shuffle, sx, sy) = (h.low(), (h >> 32).low(), mix64_lanes(h).low());
        let idx = self.shuffled(shuffle);
        let zero = Wf::splat(0.0);
        let mut x = scrambled.select(laine_karras_lanes(idx, sx).reverse_bits().unit(), zero);
        let sobol = sobol_dim1_reversed_lanes(idx);
        let mut y = scrambled.select(laine_karras_lanes(sobol, sy).reverse_bits().unit(), zero);
        if streamed.any() {
            x = streamed.select(self.next_u32(streamed).unit(), x);
            y = streamed.select(self.next_u32(streamed).unit(), y);
        }
        (x, y)
    }
}

/// [`laine_karras`] of each lane.
#[inline(always)]
fn laine_karras_lanes(mut v: Wu, seed: Wu) -> Wu {
    v = v + seed;
    for m in LAINE_KARRAS {
        v = v ^ (v * Wu::splat(m));
    }
    v
}

/// The hash of dimension `dim` of the pixels of seeds `pixel` whose words are the
/// dimension's seeds (`PixelSeeds::new`: shuffle, first and second coordinate from
/// `h`, `h >> 32` and `mix64(h)`).
#[inline(always)]
fn dimension_hash(pixel: Wq, dim: Wu) -> Wq {
    mix64_lanes(pixel ^ (dim.widen() * Wq::splat(DIMENSION_MIX)))
}

/// [`sobol_dim1_reversed`] of each lane, without tables. Reversed direction number i
/// is (1 + x)^i over GF(2): its bit j is set where j's bits are a subset of i's
/// (Lucas). So bit j of the result is the parity of the index's set bits i that
/// contain j, a superset sum over the five bits of a position, one shift and mask each.
#[inline(always)]
fn sobol_dim1_reversed_lanes(index: Wu) -> Wu {
    let mut w = index;
    for (shift, keep) in
        [(1, 0x5555_5555), (2, 0x3333_3333), (4, 0x0f0f_0f0f), (8, 0x00ff_00ff), (16, 0x0000_ffff)]
    {
        w = w ^ ((w >> shift) & Wu::splat(keep));
    }
    w
}

#[cfg(test)]
mod sobol_tests {
    use super::*;

    #[test]
    fn sobol_tables_match_the_direction_numbers() {
        for index in [0u32, 1, 2, 3, 255, 256, 12345, 0xdead_beef, u32::MAX] {
            let (mut v, mut x, mut i) = (1u32 << 31, 0u32, index);
            while i != 0 {
                if i & 1 != 0 {
                    x ^= v;
                }
                i >>= 1;
                v ^= v >> 1;
            }
            assert_eq!(sobol_dim1_reversed(index), x.reverse_bits(), "index {index}");
        }
        let mut rng = Rng::new(4, 5, 6);
        for _ in 0..1000 {
            let index = Wu(std::array::from_fn(|_| rng.next_u32()));
            let got = sobol_dim1_reversed_lanes(index);
            for i in 0..W {
                assert_eq!(got.0[i], sobol_dim1_reversed(index.0[i]), "index {}", index.0[i]);
            }
        }
    }

    /// The first 2^k samples of a pixel put exactly one point in each cell of every
    /// 2^a x 2^b grid with a + b = k: the (0, 2)-sequence property survives scrambling.
    #[test]
    fn scrambled_sobol_points_are_stratified() {
        for dim_skip in 0..3 {
            let pts: Vec<Vec2> = (0..64)
                .map(|s| {
                    let mut sm = Sampler::new(11, 42, s);
                    for _ in 0..dim_skip {
                        sm.uniform2();
                    }
                    sm.uniform2()
                })
                .collect();
            for a in 0..=6 {
                let (nx, ny) = (1usize << a, 1usize << (6 - a));
                let mut seen = [false; 64];
                for p in &pts {
                    let c = (p.y * ny as f32) as usize * nx + (p.x * nx as f32) as usize;
                    assert!(!seen[c], "dimension {dim_skip}: two points in one {nx} x {ny} cell");
                    seen[c] = true;
                }
            }
        }
    }

    /// The sampler's shortcuts (reversals that cancel, reversed tables) give exactly
    /// Burley's composition: shuffle the index, take the Sobol point there, scramble it.
    #[test]
    fn sampler_matches_the_textbook_composition() {
        let sobol_dim1 = |mut i: u32| {
            let (mut v, mut x) = (1u32 << 31, 0u32);
            while i != 0 {
                if i & 1 != 0 {
                    x ^= v;
                }
                i >>= 1;
                v ^= v >> 1;
            }
            x
        };
        for s in [0u64, 1, 5, 63, 1000] {
            let mut sm = Sampler::new(3, 9, s);
            for d in 0..6u64 {
                let h = mix64(sm.seeds.seed ^ d.wrapping_mul(DIMENSION_MIX));
                let i = nested_uniform_scramble(s as u32, h as u32);
                let x = nested_uniform_scramble(i.reverse_bits(), (h >> 32) as u32);
                if d % 2 == 0 {
                    assert_eq!(sm.uniform(), unit(x));
                } else {
                    let y = nested_uniform_scramble(sobol_dim1(i), mix64(h) as u32);
                    assert_eq!(sm.uniform2(), Vec2::new(unit(x), unit(y)));
                }
            }
        }
    }

    #[test]
    fn skipping_keeps_the_later_dimensions() {
        let mut a = Sampler::new(1, 2, 3);
        let mut b = a.clone();
        a.uniform();
        a.uniform2();
        b.skip(2);
        assert_eq!(a.uniform2(), b.uniform2());
    }

    #[test]
    fn one_dimensional_samples_are_stratified() {
        let mut seen = [false; 32];
        for s in 0..32 {
            let mut sm = Sampler::new(5, 7, s);
            sm.uniform2();
            let x = sm.uniform();
            let c = (x * 32.0) as usize;
            assert!(!seen[c]);
            seen[c] = true;
        }
    }
}
