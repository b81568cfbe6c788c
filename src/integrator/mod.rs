//! Light-transport algorithms. Each estimates the radiance arriving through one camera
//! sample, over the shared scene queries of [`World`].

pub mod backward;
pub mod batch;
pub mod bdpt;
pub mod depository;
pub mod guide;
pub mod path;
pub mod regular;
pub mod walk;

use crate::base::Rgb;
use crate::geometry::{Ray, record};
use crate::sampler::{PixelSeeds, Sampler};
use crate::world::World;
use glam::Vec2;

/// A contribution to a pixel other than the one being sampled (light paths that reach
/// the camera).
#[derive(Clone, Copy, Debug)]
pub struct Splat {
    /// Image position in pixels.
    pub film: Vec2,
    /// Value to add, already divided by nothing: the image adds splats / spp.
    pub value: Rgb,
}

/// Per-thread counters, summed for statistics.
#[derive(Clone, Copy, Debug, Default)]
pub struct Counters {
    /// Rays traced (closest-hit and shadow).
    pub rays: u64,
    /// Samples whose value was not finite and was dropped.
    pub dropped: u64,
}

impl std::ops::AddAssign for Counters {
    fn add_assign(&mut self, o: Counters) {
        self.rays += o.rays;
        self.dropped += o.dropped;
    }
}

/// What one camera sample needs besides the world: its random stream, a place for
/// splats and the counters.
pub struct SampleContext<'a, 's> {
    /// This sample's random numbers.
    pub rng: &'a mut Sampler<'s>,
    /// Splats produced by this sample.
    pub splats: &'a mut Vec<Splat>,
    /// Counters.
    pub counters: &'a mut Counters,
}

/// One camera sample of a pass: its pixel and its index in the pixel's sequence.
#[derive(Clone, Copy, Debug)]
pub struct CameraSample<'s> {
    /// Pixel column.
    pub x: u32,
    /// Pixel row.
    pub y: u32,
    /// Its stratification cell of the pixel (SW x SH cells, in row order).
    pub cell: u64,
    /// Its place in the pixel's sequence of random numbers.
    pub index: u64,
    /// The pixel's seeds.
    pub seeds: &'s PixelSeeds,
}

/// A camera-side estimator.
pub trait Integrator: Sync {
    /// Radiance arriving along the primary ray `ray` (its origin is on the lens).
    fn radiance(&self, world: &World, ray: Ray, ctx: &mut SampleContext) -> Rgb;

    /// The radiance of each camera sample of `samples` into `out` (`out[k]` for
    /// `samples[k]`), its splats into `splats`. By default one sample at a time through
    /// [`Integrator::radiance`]; the regular tracer traces them in batches.
    fn radiance_of(
        &self,
        world: &World,
        samples: &[CameraSample],
        out: &mut [Rgb],
        splats: &mut Vec<Splat>,
        counters: &mut Counters,
    ) {
        one_at_a_time(world, samples, out, splats, counters, |ray, ctx| self.radiance(world, ray, ctx));
    }
}

/// The radiance of each camera sample of `samples` into `out`, one sample at a time:
/// its sampler and primary ray, then `radiance` of that ray.
pub fn one_at_a_time(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    splats: &mut Vec<Splat>,
    counters: &mut Counters,
    mut radiance: impl FnMut(Ray, &mut SampleContext) -> Rgb,
) {
    for (s, o) in samples.iter().zip(out) {
        record::sample(s.y * world.camera.width + s.x, s.index as u32);
        let mut rng = Sampler::of_pixel(s.seeds, s.index);
        let ray = world.primary_ray(s.x, s.y, s.cell, &mut rng);
        let mut ctx = SampleContext { rng: &mut rng, splats, counters };
        *o = radiance(ray, &mut ctx);
    }
}
