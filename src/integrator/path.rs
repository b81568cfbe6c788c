//! Forward path tracing with next-event estimation and multiple importance sampling
//! (power heuristic) between light sampling and BSDF sampling, the latter guided
//! toward mirrors and glass ([`CameraScatter`]).

use super::guide::CameraScatter;
use super::{Integrator, SampleContext};
use crate::geometry::Ray;
use crate::material::TransportMode;
use crate::sampling::power_heuristic;
use crate::scene::Rgb;
use crate::world::World;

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
    let guided = caustics.is_none() && !world.lights.targets.is_empty();
    loop {
        ctx.counters.rays += 1;
        let Some(sp) = world.intersect(&ray) else { break };
        let wo = -ray.d;
        let le = world.emitted(&sp, wo);
        if le != Rgb::ZERO && !(caustics.is_some() && caustic_chain) {
            if delta_bounce {
                l += beta * le;
            } else {
                let light_pdf = world.lights.pdf(&world.geometry, prev_p, &sp, ray.d);
                l += beta * le * power_heuristic(prev_pdf, light_pdf);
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
        let scatter = CameraScatter::new(&world.lights, &sp, &bsdf, wo, guided);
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
                        let w = power_heuristic(ls.pdf, scatter.pdf(&bsdf, wo, ls.wi));
                        l += beta * f * ls.radiance * (ls.wi.dot(n).abs() * w / ls.pdf);
                    }
                }
            }
        }
        // An unguided Lambertian bounce has no choice to make: its dimension is skipped.
        let u_lobe = if scatter.is_guided() || !bsdf.is_lambertian() {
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
