//! Hits at the same distance on two shapes go to the lower shape number, whichever
//! query finds them: the hierarchy one ray at a time, its packets, and the test of
//! every shape at once that batches of rays use in small scenes.

mod common;

use common::*;
use rayfile::geometry::small::Rays;
use rayfile::geometry::{Isa, PACKET_RAYS, Ray};
use rayfile::world::{PathSettings, World};

/// A ray of a `#backward` render of `cornell-spheres.ray` that meets the floor (shape 0)
/// and the left wall (shape 7) on their shared edge at the same distance, to the bit.
fn edge_ray() -> Ray {
    let v = |x: u32, y: u32, z: u32| glam::Vec3::new(f32::from_bits(x), f32::from_bits(y), f32::from_bits(z));
    Ray {
        o: v(0xbf383301, 0xbf5f78dd, 0xbe7224dd),
        d: v(0xbf6724f5, 0xbed16e36, 0x3e073bb0),
        t_max: f32::INFINITY,
    }
}

#[test]
fn a_tie_on_a_shared_edge_goes_to_the_lower_shape() {
    let loaded = load("cornell-spheres.ray");
    let world = World::new(&loaded, 8, 8, PathSettings { max_depth: 1, russian_roulette: 0.0 });
    let ray = edge_ray();
    let small = world.small.as_ref().expect("a scene of few shapes");
    let all = small.intersect(&Rays::new(&[ray]), &[true])[0].expect("the ray meets the room");
    assert_eq!(all.prim, 0, "the test of every shape keeps the floor");
    for isa in Isa::ALL.into_iter().filter(|i| i.is_available()) {
        let bvh = world.bvh.clone().with_isa(isa);
        let name = isa.name();
        let one = bvh.intersect(&ray).expect("the ray meets the room");
        assert_eq!((one.prim, one.t.to_bits()), (0, all.t.to_bits()), "the hierarchy, one ray ({name})");
        for (k, hit) in bvh.intersect16(&[ray; PACKET_RAYS], u32::MAX).iter().enumerate() {
            assert_eq!(hit.map(|h| h.prim), Some(0), "ray {k} of a packet of 16 ({name})");
        }
        for (k, hit) in bvh.intersect8(&[ray; 8]).iter().enumerate() {
            assert_eq!(hit.map(|h| h.prim), Some(0), "ray {k} of a packet of 8 ({name})");
        }
    }
}
