//! The regular integrator: forward path tracing ([`super::path`]), in batches of paths
//! side by side ([`super::batch`]) where the scene allows, one path at a time elsewhere
//! and wherever depositories take the caustics (`#backandreg`).

use super::depository::Depositories;
use super::path::trace;
use super::{CameraSample, Counters, Integrator, SampleContext, Splat, batch};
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

    fn radiance_of(
        &self,
        world: &World,
        samples: &[CameraSample],
        out: &mut [Rgb],
        splats: &mut Vec<Splat>,
        counters: &mut Counters,
    ) {
        if self.caustics.is_none() && batch::traces(world) {
            return batch::trace_stream(world, samples, out, counters);
        }
        super::one_at_a_time(world, samples, out, splats, counters, |ray, ctx| {
            trace(world, ray, ctx, self.caustics)
        });
    }
}
