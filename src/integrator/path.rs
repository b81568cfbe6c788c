//! Forward path tracing with next-event estimation and multiple importance sampling
//! (power heuristic) between light sampling and BSDF sampling, the latter guided
//! toward mirrors and glass ([`CameraScatter`]).

use super::guide::CameraScatter;
use super::{Integrator, SampleContext};
use crate::base::Rgb;
use crate::geometry::{Ray, SurfacePoint};
use crate::material::{Bsdf, TransportMode};
use crate::sampling::power_heuristic;
use crate::world::World;
use glam::Vec3;

/// Caustic irradiance stored by a light pass, looked up at non-delta camera vertices
/// (`#backandreg`).
pub trait CausticLookup: Sync {
    /// Irradiance of caustic light at the surface point, on the side `wo` points to.
    fn irradiance(&self, sp: &crate::geometry::SurfacePoint, wo: glam::Vec3) -> Rgb;
}

/// The regular path tracer, optionally leaving caustic paths to depositories.
pub struct PathTracer<'a> {
    /// When set, L S+ D paths come from these depositories instead.
    pub caustics: Option<&'a dyn CausticLookup>,
}

impl Integrator for PathTracer<'_> {
    fn radiance(&self, world: &World, ray: Ray, ctx: &mut SampleContext) -> Rgb {
        trace(world, ray, ctx, self.caustics)
    }
}

/// The MIS weight of next-event estimation toward a light point in direction `wi`,
/// sampled with solid-angle density `light_pdf`, against the vertex's bounce sampling.
#[inline(always)]
fn light_sample_weight(scatter: &CameraScatter, bsdf: &Bsdf, wo: Vec3, wi: Vec3, light_pdf: f32) -> f32 {
    power_heuristic(light_pdf, scatter.pdf(bsdf, wo, wi))
}

/// The MIS weight of emitter point `sp`, hit in direction `d` by a bounce from `prev_p`
/// of solid-angle density `bounce_pdf`, against light sampling from `prev_p`.
#[inline(always)]
fn bounce_hit_weight(world: &World, prev_p: Vec3, bounce_pdf: f32, sp: &SurfacePoint, d: Vec3) -> f32 {
    power_heuristic(bounce_pdf, world.lights.pdf(&world.geometry, prev_p, sp, d))
}

/// One path from the camera.
pub fn trace(
    world: &World,
    mut ray: Ray,
    ctx: &mut SampleContext,
    caustics: Option<&dyn CausticLookup>,
) -> Rgb {
    let max_depth = world.path.max_depth;
    let mut l = Rgb::ZERO;
    let mut beta = Rgb::ONE;
    // The camera "bounce" is delta: nothing but this path sees what it hits first.
    let mut delta_bounce = true;
    // Since the last non-delta vertex, only delta vertices (and at least one).
    let mut caustic_chain = false;
    let mut seen_non_delta = false;
    let mut prev_p = ray.o;
    let mut prev_pdf = 0.0f32;
    let mut bounces = 0u32;
    // Depositories hold the caustics that guided bounces would find.
    let guided = caustics.is_none() && !world.targets.is_empty();
    loop {
        ctx.counters.rays += 1;
        let Some(sp) = world.intersect(&ray) else { break };
        let wo = -ray.d;
        let le = world.emitted(&sp, wo);
        if le != Rgb::ZERO && !(caustics.is_some() && caustic_chain) {
            if delta_bounce {
                l += beta * le;
            } else {
                l += beta * le * bounce_hit_weight(world, prev_p, prev_pdf, &sp, ray.d);
            }
        }
        if bounces >= max_depth {
            break;
        }
        let bsdf = world.bsdf(&sp, wo);
        if bsdf.is_black() {
            break;
        }
        let n = bsdf.normal();
        let scatter = CameraScatter::new(&world.targets, &sp, &bsdf, wo, guided);
        if !bsdf.is_delta_only() {
            if let Some(c) = caustics {
                l += beta * bsdf.diffuse_reflectance() * std::f32::consts::FRAC_1_PI * c.irradiance(&sp, wo);
            }
            let (u_light, u_pos) = (ctx.rng.uniform(), ctx.rng.uniform2());
            if let Some(ls) = world.lights.sample(&world.geometry, sp.p, u_light, u_pos) {
                let f = bsdf.eval(wo, ls.wi, TransportMode::Radiance);
                if f != Rgb::ZERO {
                    ctx.counters.rays += 1;
                    if !world.occluded(&sp, &ls.point) {
                        let w = light_sample_weight(&scatter, &bsdf, wo, ls.wi, ls.pdf);
                        l += beta * f * ls.radiance * (ls.wi.dot(n).abs() * w / ls.pdf);
                    }
                }
            }
        }
        // A bounce without a choice to make skips its dimension.
        let u_lobe = if scatter.uses_lobe_number(&bsdf) {
            ctx.rng.uniform()
        } else {
            ctx.rng.skip(1);
            0.0
        };
        let u_dir = ctx.rng.uniform2();
        let Some(s) = scatter.sample(&bsdf, wo, u_lobe, u_dir) else { break };
        beta *= s.f * (s.wi.dot(n).abs() / s.pdf);
        caustic_chain = s.delta && seen_non_delta && (caustic_chain || !delta_bounce);
        if !s.delta {
            seen_non_delta = true;
            caustic_chain = false;
        }
        delta_bounce = s.delta;
        prev_pdf = s.pdf;
        prev_p = sp.p;
        bounces += 1;
        if !world.path.survives(&mut beta, || ctx.rng.uniform()) {
            break;
        }
        ray = world.spawn(&sp, s.wi);
    }
    l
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
            let Some(ls) = world.lights.sample(&world.geometry, sp.p, rng.uniform(), rng.uniform2()) else {
                continue;
            };
            let bounce_pdf = scatter.pdf(&bsdf, wo, ls.wi);
            if bounce_pdf == 0.0 {
                continue;
            }
            let w_light = light_sample_weight(&scatter, &bsdf, wo, ls.wi, ls.pdf);
            let w_bounce = bounce_hit_weight(&world, sp.p, bounce_pdf, &ls.point, ls.wi);
            assert!((w_light + w_bounce - 1.0).abs() < 1e-4, "weights {w_light} + {w_bounce}");
            checked += 1;
            in_cones += usize::from(scatter.mix(0.0, ls.wi) > 0.0);
        }
        assert!(checked > 2000 && in_cones > 100, "{checked} checked, {in_cones} in the cones");
    }
}
