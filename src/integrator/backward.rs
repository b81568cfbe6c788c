//! Backward path tracing (Arvo's illumination maps): light paths deposit flux into the
//! shapes' depositories, then the camera looks the irradiance up.
//!
//! `#backward`: every non-delta hit of a light path deposits, and the camera follows
//! delta bounces to the first non-delta surface, returning its emission plus
//! (1 - kt) D / pi times the irradiance there.
//!
//! `#backandreg`: only caustic light deposits (a light path that leaves the light,
//! bounces off one or more delta vertices and nothing else, and lands on a non-delta
//! surface: L S+ D); the regular path tracer renders the rest and skips the camera paths
//! those deposits account for (see [`super::path`]).

use super::depository::{Depositories, FluxMap, Layout, add_flux, key};
use super::guide::CameraScatter;
use super::walk::{self, PathState};
use super::{Counters, Integrator, SampleContext};
use crate::base::Rgb;
use crate::geometry::{Ray, record};
use crate::light::cosine_emission;
use crate::material::TransportMode;
use crate::sampler::Rng;
use crate::scene::DepositorySettings;
use crate::schedule::{Monitor, run_jobs};
use crate::world::World;
use glam::Vec2;
use std::ops::Range;

/// Which light paths deposit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepositMode {
    /// Every non-delta hit (`#backward`).
    All,
    /// Only L S+ D paths, at their first non-delta hit (`#backandreg`).
    Caustic,
}

/// A light job's deposits (texel key, flux) and counts.
type JobResult = (Vec<(u64, Rgb)>, LightPassStats);

/// Light paths traced per job; jobs are merged in index order.
const JOB: u64 = 4096;

/// Counts of a light pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct LightPassStats {
    /// Light paths traced.
    pub paths: u64,
    /// Deposits made.
    pub deposits: u64,
    /// Rays traced.
    pub rays: u64,
}

impl std::ops::AddAssign for LightPassStats {
    fn add_assign(&mut self, o: LightPassStats) {
        self.paths += o.paths;
        self.deposits += o.deposits;
        self.rays += o.rays;
    }
}

/// Bytes a light pass may need at most: one texel entry (key, flux and hash-table
/// overhead) per deposit, bounded by the number of texels.
pub fn memory_bound(world: &World, d: &DepositorySettings, mode: DepositMode) -> u128 {
    let layout = Layout::new(&world.geometry, d.width, d.height);
    let texels: u128 = (0..world.geometry.prims.len()).map(|i| 2 * layout.texel_count(i) as u128).sum();
    let rr = world.path.russian_roulette;
    let per_path = match mode {
        DepositMode::Caustic => 1.0,
        DepositMode::All if rr > 0.0 => (1.0 / rr as f64).min(world.path.max_depth as f64),
        DepositMode::All => world.path.max_depth as f64,
    };
    let deposits = (d.rays_per_light as f64 * world.lights.len() as f64 * per_path) as u128;
    texels.min(deposits) * 64
}

/// One light pass: paths `paths` (indices among each light's paths) from every light,
/// each carrying its light's full power (the depositories divide by the paths traced).
///
/// Jobs of 4096 paths run on the pass scheduler, their deposits merged in job order,
/// so that the f64 sums are the same for any number of threads. Returns None, with
/// nothing kept, when the monitor asks to stop before the pass is done (it is asked
/// before every job).
pub fn light_paths(
    world: &World,
    layout: &Layout,
    mode: DepositMode,
    seed: u64,
    paths: Range<u64>,
    monitor: &dyn Monitor,
) -> Option<(FluxMap, LightPassStats)> {
    let mut flux = FluxMap::default();
    let mut stats = LightPassStats::default();
    let per_light = pass_jobs(&paths);
    let jobs = world.lights.len() * per_light as usize;
    let trace_job = |index: usize| {
        let (l, job) = (index / per_light as usize, index as u64 % per_light);
        let mut out = Vec::new();
        let mut st = LightPassStats::default();
        let first = paths.start + job * JOB;
        for j in first..(first + JOB).min(paths.end) {
            trace_light_path(world, layout, mode, seed, l, j, &paths, &mut out, &mut st);
        }
        (out, st)
    };
    // A few jobs per thread at a time bound the deposits held before they are merged.
    let window = 4 * rayon::current_num_threads().max(1);
    let done = run_jobs(jobs, window, monitor, trace_job, |(deposits, st): JobResult| {
        for (k, f) in deposits {
            add_flux(&mut flux, k, f);
        }
        stats += st;
    });
    done.then_some((flux, stats))
}

/// Jobs of one light's share of a pass.
fn pass_jobs(paths: &Range<u64>) -> u64 {
    (paths.end.saturating_sub(paths.start)).div_ceil(JOB)
}

/// Number of jobs of the light paths `paths` of every light (for progress bars).
pub fn light_jobs_in(world: &World, paths: &Range<u64>) -> u64 {
    world.lights.len() as u64 * pass_jobs(paths)
}

/// The j-th light path of light `l`, in the pass of paths `pass`.
#[allow(clippy::too_many_arguments)]
fn trace_light_path(
    world: &World,
    layout: &Layout,
    mode: DepositMode,
    seed: u64,
    l: usize,
    j: u64,
    pass: &Range<u64>,
    out: &mut Vec<(u64, Rgb)>,
    st: &mut LightPassStats,
) {
    let mut rng = Rng::new(seed ^ 0x4c49_4748_5420_5041, l as u64, j);
    record::sample(u32::MAX, j as u32);
    st.paths += 1;
    let Some(mut path) = emit(world, seed, l, j, pass, &mut rng) else { return };
    let max_depth = world.path.max_depth;
    let mut counters = Counters::default();
    // Delta scatterings since the last non-delta one.
    let mut delta_chain = 0u32;
    // A deposit after k scattering events is light of depth k + 1.
    while let Some(hit) = walk::find_surface(world, &path, &mut counters) {
        let bsdf = walk::bsdf_at(world, &hit);
        let non_delta = !bsdf.is_delta_only();
        let deposit = match mode {
            DepositMode::All => non_delta,
            DepositMode::Caustic => non_delta && delta_chain > 0,
        };
        if deposit && path.depth < max_depth {
            let (texel, _) = layout.texel(&world.geometry, &hit.sp);
            out.push((key(hit.sp.prim, hit.wo.dot(hit.sp.ng) >= 0.0, texel), path.beta));
            st.deposits += 1;
        }
        if (mode == DepositMode::Caustic && non_delta) || path.depth >= max_depth || bsdf.is_black() {
            break;
        }
        let unguided = CameraScatter::Unguided;
        let Some(s) = walk::sample_direction(&path, &hit, &bsdf, &unguided, &mut rng) else { break };
        delta_chain = if s.delta { delta_chain + 1 } else { 0 };
        if !walk::scatter_onward(world, &mut path, &hit, &s, &mut rng) {
            break;
        }
    }
    st.rays += counters.rays;
}

/// The start of the j-th light path of light `l`: a point on the light and a cosine
/// direction, stratified over the pass; None when its density vanishes.
fn emit(world: &World, seed: u64, l: usize, j: u64, pass: &Range<u64>, rng: &mut Rng) -> Option<PathState> {
    // Stratified emission: the point's first coordinate by the path's index within its
    // pass (so that every pass, and so every prefix of passes, covers the whole light),
    // its second by a radical inverse, both shifted by a random offset per light.
    let shift = {
        let mut light_rng = Rng::new(seed ^ 0x5348_4946_5400, l as u64, 0);
        light_rng.uniform2()
    };
    let n = (pass.end - pass.start).max(1);
    let u_pos = Vec2::new(
        (((j - pass.start) as f64 + rng.uniform() as f64) / n as f64) as f32 + shift.x,
        radical_inverse_2(j) + shift.y,
    );
    let u_pos = Vec2::new(u_pos.x.fract(), u_pos.y.fract()).min(Vec2::splat(1.0 - f32::EPSILON));
    let o = world.lights.origin_on(&world.geometry, l, 1.0, u_pos);
    let (dir, pdf_dir) = cosine_emission(o.point.ng, rng.uniform2());
    let cos = dir.dot(o.point.ng).abs();
    if o.pdf_area <= 0.0 || pdf_dir <= 0.0 {
        return None;
    }
    let beta = o.radiance * (cos / (o.pdf_area * pdf_dir));
    Some(PathState::new(world.spawn(&o.point, dir), beta, pdf_dir, TransportMode::Importance))
}

/// Van der Corput's radical inverse in base 2.
fn radical_inverse_2(i: u64) -> f32 {
    (i.reverse_bits() >> 40) as f32 / (1u64 << 24) as f32
}

/// The camera pass of `#backward`.
pub struct BackwardCamera<'a> {
    /// The filled depositories.
    pub deps: &'a Depositories,
}

impl Integrator for BackwardCamera<'_> {
    fn radiance(&self, world: &World, ray: Ray, ctx: &mut SampleContext) -> Rgb {
        let mut path = PathState::camera(ray);
        let mut l = Rgb::ZERO;
        while let Some(hit) = walk::find_surface(world, &path, ctx.counters) {
            // Only delta bounces lead here, so the emission counts in full.
            l += walk::emitted(world, &path, &hit);
            let bsdf = walk::bsdf_at(world, &hit);
            if bsdf.is_black() {
                break;
            }
            if !bsdf.is_delta_only() {
                l += self.deps.reflected(&world.geometry, path.beta, &hit.sp, &bsdf, hit.wo);
            }
            if path.depth == world.path.max_depth {
                break;
            }
            // Follow delta lobes only; a non-delta choice ends the path (its light is
            // what the lookup above returned). No roulette: a chain of mirrors and glass
            // costs little, and ending it would only add noise.
            let unguided = CameraScatter::Unguided;
            match walk::sample_direction(&path, &hit, &bsdf, &unguided, ctx.rng) {
                Some(s) if s.delta => {
                    walk::take_scattering(&mut path, &hit, &s);
                    walk::leave(world, &mut path, &hit, s.wi);
                }
                _ => break,
            }
        }
        l
    }
}
