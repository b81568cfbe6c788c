//! Forward path tracing with next-event estimation and multiple importance sampling
//! (power heuristic) between light sampling and BSDF sampling, the latter guided
//! toward mirrors and glass ([`CameraScatter`]). Every step is one of [`super::walk`]'s.

use super::depository::Depositories;
use super::guide::CameraScatter;
use super::walk::{self, PathState};
use super::{Integrator, SampleContext};
use crate::base::Rgb;
use crate::geometry::Ray;
use crate::world::World;

/// The regular path tracer, optionally leaving caustic paths to depositories.
pub struct PathTracer<'a> {
    /// When set, L S+ D paths come from these depositories instead (`#backandreg`).
    pub caustics: Option<&'a Depositories>,
}

impl Integrator for PathTracer<'_> {
    fn radiance(&self, world: &World, ray: Ray, ctx: &mut SampleContext) -> Rgb {
        trace(world, ray, ctx, self.caustics)
    }
}

/// Whether a camera path's last vertices are delta vertices after a non-delta one: the
/// light it finds then is a caustic (L S+ D), which depositories already hold.
#[derive(Clone, Copy, Debug, Default)]
struct CausticChain {
    /// A non-delta vertex has been seen.
    seen_non_delta: bool,
    /// Since the last non-delta vertex, only delta vertices (and at least one).
    active: bool,
}

impl CausticChain {
    /// After a scattering that was `delta`, following one that was `last_delta`.
    fn after(self, delta: bool, last_delta: bool) -> CausticChain {
        if delta {
            CausticChain { active: self.seen_non_delta && (self.active || !last_delta), ..self }
        } else {
            CausticChain { seen_non_delta: true, active: false }
        }
    }
}

/// One path from the camera.
pub fn trace(world: &World, ray: Ray, ctx: &mut SampleContext, caustics: Option<&Depositories>) -> Rgb {
    let mut path = PathState::camera(ray);
    let mut l = Rgb::ZERO;
    let mut chain = CausticChain::default();
    // Depositories hold the caustics that guided bounces would find.
    let guided = caustics.is_none() && !world.targets.is_empty();
    while let Some(hit) = walk::find_surface(world, &path, ctx.counters) {
        if !(caustics.is_some() && chain.active) {
            l += walk::emitted(world, &path, &hit);
        }
        if path.depth >= world.path.max_depth {
            break;
        }
        let bsdf = walk::bsdf_at(world, &hit);
        if bsdf.is_black() {
            break;
        }
        let scatter = CameraScatter::new(&world.targets, &hit.sp, &bsdf, hit.wo, guided);
        if !bsdf.is_delta_only() {
            if let Some(deps) = caustics {
                l += deps.reflected(&world.geometry, path.beta, &hit.sp, &bsdf, hit.wo);
            }
            l += walk::direct_light(world, &path, &hit, &bsdf, &scatter, ctx.rng, ctx.counters);
        }
        let Some(s) = walk::sample_direction(&path, &hit, &bsdf, &scatter, ctx.rng) else { break };
        chain = chain.after(s.delta, path.last.delta);
        if !walk::scatter_onward(world, &mut path, &hit, &s, ctx.rng) {
            break;
        }
    }
    l
}
