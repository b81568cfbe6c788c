//! A physically based renderer for the Rayfile scene format.
//!
//! The pipeline: [`scene::load`] reads and validates a file; [`world::World`] builds
//! the geometry, hierarchy, lights and camera; an [`integrator`] estimates radiance per
//! camera sample; [`render`] drives it over the image into a [`film::Film`]; and
//! [`film::Image`] writes PNG, EXR or PFM files. With the feature `python` the crate
//! is also the Python module `rayfile` (`docs/python.md`).

// `!(a > b)` is how this code says "not greater, or NaN": deliberate, not a slip.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod aov;
pub mod base;
pub mod camera;
pub mod checkpoint;
pub mod convergence;
pub mod denoise;
pub mod display;
pub mod film;
pub mod geometry;
pub mod guiding;
pub mod integrator;
pub mod interrupt;
pub mod light;
pub mod material;
pub mod merge;
pub mod mesh;
pub mod metrics;
pub mod output;
pub mod passes;
pub mod plot;
#[cfg(feature = "python")]
mod python;
pub mod race;
pub mod render;
pub mod sampler;
pub mod sampling;
pub mod scene;
pub mod schedule;
pub mod session;
pub mod targets;
pub mod world;
