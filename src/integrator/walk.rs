//! The steps every path takes, shared by the four integrators: find the next surface,
//! gather what it emits, estimate the light arriving there directly, choose a new
//! direction, and carry the path on (throughput, roulette, the next ray).
//!
//! A path between two scattering events is a [`PathState`], plain data that the steps
//! read and write, so that a batch of paths can hold the same fields lane by lane and
//! run each step over all of them. An integrator is the loop that calls these steps in
//! its order, with its own bookkeeping between them (the bidirectional tracer's vertex
//! densities, the backward tracer's deposits).
//!
//! The regular tracer's estimator at each non-delta vertex is next-event estimation
//! plus the emission found by its bounce, the two weighted by the power heuristic:
//!
//! ```text
//! L += beta f(wo, wi) Le |cos| w_light / p_light        (a light point sampled)
//! L += beta Le w_bounce                                 (a bounce that hits a light)
//! w_light = p_light^2 / (p_light^2 + p_bounce^2),  w_bounce = 1 - w_light for the same point
//! ```

use super::Counters;
use super::guide::CameraScatter;
use crate::base::Rgb;
use crate::geometry::record::{self, RayKind};
use crate::geometry::{Ray, SurfacePoint};
use crate::material::{Bsdf, BsdfSample, TransportMode, scattering_cosine};
use crate::sampler::Random;
use crate::sampling::power_heuristic;
use crate::world::World;
use glam::Vec3;

/// How a path's last direction was chosen.
#[derive(Clone, Copy, Debug)]
pub struct LastScatter {
    /// Where the path left from (a surface point, the lens or a light).
    pub from: Vec3,
    /// The density of the direction (solid angle); for a delta lobe, its probability.
    pub pdf: f32,
    /// Whether nothing but this path could have chosen the direction (a delta lobe or
    /// the camera's primary ray): no other strategy weighs what it finds.
    pub delta: bool,
    /// The geometric normal at `from`, by which next-event estimation there chose its
    /// light (zero at the lens or a light).
    pub n: Vec3,
}

/// One path between two scattering events.
#[derive(Clone, Copy, Debug)]
pub struct PathState {
    /// The ray to the next surface.
    pub ray: Ray,
    /// The throughput: the source's weight times f |cos| / pdf of every scattering.
    pub beta: Rgb,
    /// Scattering events so far.
    pub depth: u32,
    /// Radiance (camera paths) or importance (light paths).
    pub mode: TransportMode,
    /// How the current ray's direction was chosen.
    pub last: LastScatter,
}

impl PathState {
    /// A camera path starting along the primary ray `ray`, whose direction nothing
    /// else samples (the first hit's emission counts in full).
    pub fn camera(ray: Ray) -> PathState {
        let last = LastScatter { from: ray.o, pdf: 0.0, delta: true, n: Vec3::ZERO };
        PathState { ray, beta: Rgb::ONE, depth: 0, mode: TransportMode::Radiance, last }
    }

    /// A path along `ray`, with throughput `beta`, whose direction was sampled with
    /// solid-angle density `pdf` (a light path leaving its light, or a camera path
    /// whose lens density matters).
    pub fn new(ray: Ray, beta: Rgb, pdf: f32, mode: TransportMode) -> PathState {
        let last = LastScatter { from: ray.o, pdf, delta: false, n: Vec3::ZERO };
        PathState { ray, beta, depth: 0, mode, last }
    }
}

/// A surface point that a path reached, and the direction back along the path.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// The point.
    pub sp: SurfacePoint,
    /// Unit direction toward where the path came from.
    pub wo: Vec3,
}

/// Step 1: the surface the path's ray reaches first, if any (one ray counted).
#[inline(always)]
pub fn find_surface(world: &World, path: &PathState, counters: &mut Counters) -> Option<Hit> {
    counters.rays += 1;
    let kind = match (path.mode, path.depth) {
        (TransportMode::Importance, _) => RayKind::LightPath,
        (_, 0) => RayKind::Camera,
        _ => RayKind::Bounce,
    };
    record::note(kind, path.depth, &path.ray);
    let sp = world.intersect(&path.ray)?;
    Some(Hit { sp, wo: -path.ray.d })
}

/// Step 2: the BSDF the path sees at its hit (the side it arrived on).
#[inline(always)]
pub fn bsdf_at(world: &World, hit: &Hit) -> Bsdf {
    world.bsdf(&hit.sp, hit.wo)
}

/// Step 3: the radiance the hit emits toward the path, times the throughput, weighted
/// against next-event estimation from the previous vertex (in full when that vertex
/// chose the direction by a delta lobe, or when it was the lens).
#[inline(always)]
pub fn emitted(world: &World, path: &PathState, hit: &Hit) -> Rgb {
    let le = world.emitted(&hit.sp, hit.wo);
    if le == Rgb::ZERO {
        return Rgb::ZERO;
    }
    if path.last.delta {
        path.beta * le
    } else {
        path.beta * le * bounce_hit_weight(world, &path.last, &hit.sp, path.ray.d)
    }
}

/// Step 4: next-event estimation at a non-delta vertex: a light point sampled from the
/// hit, its shadow ray (counted), and the contribution through the BSDF, weighted
/// against the vertex's own bounce sampling `scatter`. Draws a 1D and a 2D number.
#[inline(always)]
pub fn direct_light(
    world: &World,
    path: &PathState,
    hit: &Hit,
    bsdf: &Bsdf,
    scatter: &CameraScatter,
    rng: &mut impl Random,
    counters: &mut Counters,
) -> Rgb {
    let Some(share) = light_share(world, path, hit, bsdf, scatter, rng) else { return Rgb::ZERO };
    counters.rays += 1;
    // `World::occluded`, with the ray noted.
    if let Some(ray) = &share.shadow {
        record::note(RayKind::Shadow, path.depth, ray);
        if world.blocked(ray) {
            return Rgb::ZERO;
        }
    }
    share.value
}

/// What next-event estimation adds at a vertex if its light point is visible.
#[derive(Clone, Copy, Debug)]
pub struct LightShare {
    /// The contribution, times the throughput and the MIS weight.
    pub value: Rgb,
    /// The shadow ray between the vertex and the light point (None when they
    /// coincide, and nothing can block them).
    pub shadow: Option<Ray>,
}

/// Step 4 before the shadow ray is traced ([`direct_light`] is this and the test): the
/// light point's share, or None when it adds nothing (no point, or a BSDF that is zero
/// toward it). Draws a 1D and a 2D number.
#[inline(always)]
pub fn light_share(
    world: &World,
    path: &PathState,
    hit: &Hit,
    bsdf: &Bsdf,
    scatter: &CameraScatter,
    rng: &mut impl Random,
) -> Option<LightShare> {
    let (u_light, u_pos) = (rng.uniform(), rng.uniform2());
    let ls = world.lights.sample(&world.geometry, hit.sp.p, hit.sp.ng, u_light, u_pos)?;
    let f = bsdf.eval(hit.wo, ls.wi, TransportMode::Radiance);
    if f == Rgb::ZERO {
        return None;
    }
    let w = light_sample_weight(scatter, bsdf, hit.wo, ls.wi, ls.pdf);
    let value = path.beta * f * ls.radiance * (ls.wi.dot(bsdf.normal()).abs() * w / ls.pdf);
    Some(LightShare { value, shadow: world.shadow_ray(&hit.sp, &ls.point) })
}

/// Step 5: a new direction by `scatter` (the BSDF's own sampling, or a camera
/// bounce's guided mixture). Draws a lobe number, skipped when nothing uses it, and a
/// 2D number.
#[inline(always)]
pub fn sample_direction(
    path: &PathState,
    hit: &Hit,
    bsdf: &Bsdf,
    scatter: &CameraScatter,
    rng: &mut impl Random,
) -> Option<BsdfSample> {
    let u_lobe = if scatter.uses_lobe_number(bsdf) {
        rng.uniform()
    } else {
        rng.skip_uniform();
        0.0
    };
    let u_dir = rng.uniform2();
    match path.mode {
        TransportMode::Radiance => scatter.sample(bsdf, hit.wo, u_lobe, u_dir),
        TransportMode::Importance => bsdf.sample(hit.wo, u_lobe, u_dir, TransportMode::Importance),
    }
}

/// Step 6: the path takes the scattering `s` at `hit`: its throughput gains
/// f |cos| / pdf, russian roulette may end it (one number drawn when the scene plays
/// roulette), and its ray leaves the surface. False when the path ends here.
#[inline(always)]
pub fn scatter_onward(
    world: &World,
    path: &mut PathState,
    hit: &Hit,
    s: &BsdfSample,
    rng: &mut impl Random,
) -> bool {
    take_scattering(path, hit, s);
    if !world.path.survives(&mut path.beta, || rng.uniform()) {
        return false;
    }
    leave(world, path, hit, s.wi);
    true
}

/// Step 6 without roulette: the throughput gains f |cos| / pdf of scattering `s`.
#[inline(always)]
pub fn take_scattering(path: &mut PathState, hit: &Hit, s: &BsdfSample) {
    path.beta *= s.f * (scattering_cosine(&hit.sp, hit.wo, s.wi, path.mode) / s.pdf);
    path.depth += 1;
    path.last = LastScatter { from: hit.sp.p, pdf: s.pdf, delta: s.delta, n: hit.sp.ng };
}

/// The path's next ray, leaving `hit` in direction `wi`.
#[inline(always)]
pub fn leave(world: &World, path: &mut PathState, hit: &Hit, wi: Vec3) {
    path.ray = world.spawn(&hit.sp, wi);
}

/// The MIS weight of next-event estimation toward a light point in direction `wi`,
/// sampled with solid-angle density `light_pdf`, against the vertex's bounce sampling.
#[inline(always)]
fn light_sample_weight(scatter: &CameraScatter, bsdf: &Bsdf, wo: Vec3, wi: Vec3, light_pdf: f32) -> f32 {
    power_heuristic(light_pdf, scatter.pdf(bsdf, wo, wi))
}

/// The MIS weight of emitter point `sp`, hit in direction `d` by the bounce `last`,
/// against light sampling from where that bounce left (its point and normal).
#[inline(always)]
fn bounce_hit_weight(world: &World, last: &LastScatter, sp: &SurfacePoint, d: Vec3) -> f32 {
    power_heuristic(last.pdf, world.lights.pdf(&world.geometry, last.from, last.n, sp, d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;

    /// Next-event estimation and a bounce that hits the same light point weigh that point
    /// by the same two densities, so their weights sum to one: checked at diffuse points
    /// of `cornell-spheres.ray` whose bounces are guided, for light points both in and out
    /// of the targets' cones.
    #[test]
    fn light_and_bounce_weights_sum_to_one() {
        let world = World::of_test_scene("cornell-spheres.ray", 32, 24, 4);
        let mut rng = Rng::new(4, 2, 1);
        let (mut checked, mut in_cones) = (0, 0);
        for _ in 0..20_000 {
            let film = glam::Vec2::new(rng.uniform() * 32.0, rng.uniform() * 24.0);
            let ray = world.camera.generate_ray(film, rng.uniform2());
            let Some(sp) = world.intersect(&ray) else { continue };
            let wo = -ray.d;
            let bsdf = world.bsdf(&sp, wo);
            let scatter = CameraScatter::new(&world.targets, &sp, &bsdf, wo, true);
            if !scatter.is_guided() {
                continue;
            }
            let Some(ls) = world.lights.sample(&world.geometry, sp.p, sp.ng, rng.uniform(), rng.uniform2())
            else {
                continue;
            };
            let bounce_pdf = scatter.pdf(&bsdf, wo, ls.wi);
            if bounce_pdf == 0.0 {
                continue;
            }
            let w_light = light_sample_weight(&scatter, &bsdf, wo, ls.wi, ls.pdf);
            let last = LastScatter { from: sp.p, pdf: bounce_pdf, delta: false, n: sp.ng };
            let w_bounce = bounce_hit_weight(&world, &last, &ls.point, ls.wi);
            assert!((w_light + w_bounce - 1.0).abs() < 1e-4, "weights {w_light} + {w_bounce}");
            checked += 1;
            in_cones += usize::from(scatter.mix(0.0, ls.wi) > 0.0);
        }
        assert!(checked > 2000 && in_cones > 100, "{checked} checked, {in_cones} in the cones");
    }
}
