//! Rays, shapes and the bounding volume hierarchy that finds what a ray hits.

pub mod bvh;
mod collapse;
mod hybrid;
pub mod isa;
mod layout;
pub mod mesh;
mod packet;
pub mod ray;
pub mod record;
mod sah;
pub mod shapes;
mod simd;
pub mod small;
pub mod traverse;

pub use bvh::Bvh;
pub use hybrid::PACKET_RAYS;
pub use isa::Isa;
pub use mesh::MeshShape;
pub use ray::{Aabb, Ray, offset_origin};
pub use shapes::{Geometry, Hit, Prim, SurfacePoint};
