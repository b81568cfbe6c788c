//! The regular integrator: forward path tracing ([`super::path`]), its camera samples
//! traced in batches of paths side by side ([`super::batch`]), with or without
//! depositories for the caustics (`#backandreg`).

use super::depository::Depositories;
use super::path::{Guiding, trace};
use super::{CameraSample, Counters, Integrator, SampleContext, Splat, batch};
use crate::base::Rgb;
use crate::geometry::Ray;
use crate::world::World;

/// The regular path tracer, optionally leaving caustic paths to depositories.
pub struct PathTracer<'a> {
    /// When set, L S+ D paths come from these depositories instead (`#backandreg`).
    pub caustics: Option<&'a Depositories>,
    /// Path guiding, if any (only without depositories).
    pub guiding: Guiding<'a>,
}

impl Integrator for PathTracer<'_> {
    fn radiance(&self, world: &World, ray: Ray, ctx: &mut SampleContext) -> Rgb {
        trace(world, ray, ctx, self.caustics, self.guiding)
    }

    fn radiance_of(
        &self,
        world: &World,
        samples: &[CameraSample],
        out: &mut [Rgb],
        _splats: &mut Vec<Splat>,
        counters: &mut Counters,
    ) {
        let Guiding { guide, record } = self.guiding;
        batch::trace_stream(world, samples, out, counters, self.caustics, (guide, record));
    }
}
