//! Forward path tracing with next-event estimation and multiple importance sampling
//! (power heuristic) between light sampling and BSDF sampling, the latter guided
//! toward mirrors and glass ([`CameraScatter`]), one path at a time. Every step is one
//! of [`super::walk`]'s. The regular integrator ([`super::regular`]) runs these paths,
//! or the batch that computes the same ones side by side.

use super::depository::Depositories;
use super::guide::CameraScatter;
use super::walk::{self, Hit, PathState};
use super::{Counters, SampleContext};
use crate::base::Rgb;
use crate::geometry::Ray;
use crate::sampler::Random;
use crate::world::World;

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

/// A camera path of the regular tracer in progress: what it carries between bounces.
#[derive(Clone, Copy, Debug)]
pub struct CameraPath {
    /// The ray, throughput, depth and last scattering.
    pub path: PathState,
    /// The radiance gathered so far.
    pub l: Rgb,
    chain: CausticChain,
    /// Whether bounces are guided toward the targets.
    guided: bool,
}

impl CameraPath {
    /// A path starting along the primary ray `ray`.
    pub fn new(world: &World, ray: Ray, caustics: Option<&Depositories>) -> CameraPath {
        // Depositories hold the caustics that guided bounces would find.
        let guided = caustics.is_none() && !world.targets.is_empty();
        CameraPath { path: PathState::camera(ray), l: Rgb::ZERO, chain: CausticChain::default(), guided }
    }

    /// A regular (depository-free) path in progress, handed over with its radiance
    /// so far (by a batch lane that leaves the batch).
    pub fn resume(world: &World, path: PathState, l: Rgb) -> CameraPath {
        CameraPath { path, l, chain: CausticChain::default(), guided: !world.targets.is_empty() }
    }

    /// What the path does at the surface it reached: gathers the emission and the
    /// light there and scatters on. False when it ends here.
    #[inline(always)]
    pub fn bounce(
        &mut self,
        world: &World,
        hit: &Hit,
        caustics: Option<&Depositories>,
        rng: &mut impl Random,
        counters: &mut Counters,
    ) -> bool {
        let path = &mut self.path;
        if !(caustics.is_some() && self.chain.active) {
            self.l += walk::emitted(world, path, hit);
        }
        if path.depth >= world.path.max_depth {
            return false;
        }
        let bsdf = walk::bsdf_at(world, hit);
        if bsdf.is_black() {
            return false;
        }
        let scatter = CameraScatter::new(&world.targets, &hit.sp, &bsdf, hit.wo, self.guided);
        if !bsdf.is_delta_only() {
            if let Some(deps) = caustics {
                self.l += deps.reflected(&world.geometry, path.beta, &hit.sp, &bsdf, hit.wo);
            }
            self.l += walk::direct_light(world, path, hit, &bsdf, &scatter, rng, counters);
        }
        let Some(s) = walk::sample_direction(path, hit, &bsdf, &scatter, rng) else { return false };
        self.chain = self.chain.after(s.delta, path.last.delta);
        walk::scatter_onward(world, path, hit, &s, rng)
    }

    /// The rest of the path from its current ray: the radiance it brings in all.
    pub fn finish(
        mut self,
        world: &World,
        caustics: Option<&Depositories>,
        rng: &mut impl Random,
        counters: &mut Counters,
    ) -> Rgb {
        while let Some(hit) = walk::find_surface(world, &self.path, counters) {
            if !self.bounce(world, &hit, caustics, rng, counters) {
                break;
            }
        }
        self.l
    }
}

/// One path from the camera.
pub fn trace(world: &World, ray: Ray, ctx: &mut SampleContext, caustics: Option<&Depositories>) -> Rgb {
    CameraPath::new(world, ray, caustics).finish(world, caustics, ctx.rng, ctx.counters)
}
