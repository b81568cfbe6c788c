//! Rays, shapes and the bounding volume hierarchy that finds what a ray hits.

pub mod bvh;
pub mod mesh;
pub mod ray;
pub mod shapes;
pub mod small;

pub use bvh::Bvh;
pub use mesh::MeshShape;
pub use ray::{Aabb, Ray, offset_origin};
pub use shapes::{Geometry, Hit, Prim, SurfacePoint};
