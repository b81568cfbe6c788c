//! Scenes of a few shapes, tested against a batch of rays at once: every ray against
//! every shape. For a scene this small (a room, a few boxes and lights) that takes fewer
//! operations than a traversal of any hierarchy, and the tests run side by side across
//! the rays, as vector instructions.
//!
//! Each ray's test against each shape is the scalar test's arithmetic, operation for
//! operation (the one triangle test, `shapes::watertight`, on the ray's own axes; the sphere
//! and box tests), so a ray finds the hit it would find alone: the same distance and
//! barycentrics, the nearest shape winning (ties, which need a ray through a shared
//! edge, go to the shape declared first).

// Lane loops index several arrays by the lane: the form the vectorizer wants.
#![allow(clippy::needless_range_loop)]
use super::ray::{Aabb, Ray};
use super::shapes::{Geometry, Hit, Prim, RayPre, axis, watertight};
use super::simd::Plain;
use glam::{Vec2, Vec3};

/// Shapes in a scene at most this large are tested one by one.
pub const MAX_SHAPES: usize = 48;

/// The shapes of a small scene, by kind.
#[derive(Clone, Debug, Default)]
pub struct SmallScene {
    triangles: Vec<([Vec3; 3], u32)>,
    spheres: Vec<(Vec3, f32, u32)>,
    boxes: Vec<(Aabb, u32)>,
}

/// A batch of `L` rays, coordinate by coordinate, with what each ray's tests need.
#[derive(Clone, Copy, Debug)]
pub struct Rays<const L: usize> {
    o: [[f32; L]; 3],
    d: [[f32; L]; 3],
    t_max: [f32; L],
    /// The watertight test's axis permutation (0, 1, 2 for x, y, z) and shear (see
    /// `RayPre`).
    k: [[u32; L]; 3],
    s: [[f32; L]; 3],
    inv_d: [[f32; L]; 3],
}

impl<const L: usize> Rays<L> {
    /// The rays `rays`.
    #[inline(always)]
    pub fn new(rays: &[Ray; L]) -> Rays<L> {
        let mut r = Rays {
            o: [[0.0; L]; 3],
            d: [[0.0; L]; 3],
            t_max: [0.0; L],
            k: [[0; L]; 3],
            s: [[0.0; L]; 3],
            inv_d: [[0.0; L]; 3],
        };
        for i in 0..L {
            let (o, d) = (rays[i].o, rays[i].d);
            // The single-ray test's axes and shear.
            let pre = RayPre::new(&rays[i]);
            for c in 0..3 {
                r.o[c][i] = o[c];
                r.d[c][i] = d[c];
                r.inv_d[c][i] = pre.inv_d[c];
                r.s[c][i] = pre.s[c];
            }
            r.t_max[i] = rays[i].t_max;
            r.k[0][i] = pre.kx as u32;
            r.k[1][i] = pre.ky as u32;
            r.k[2][i] = pre.kz as u32;
        }
        r
    }
}

impl SmallScene {
    /// The shapes of `geo`, if there are at most [`MAX_SHAPES`] and no mesh.
    pub fn new(geo: &Geometry) -> Option<SmallScene> {
        if geo.prims.len() > MAX_SHAPES {
            return None;
        }
        let mut scene = SmallScene::default();
        for (i, p) in geo.prims.iter().enumerate() {
            let id = i as u32;
            match *p {
                Prim::Triangle(c) => scene.triangles.push((c, id)),
                Prim::Sphere { center, radius } => scene.spheres.push((center, radius, id)),
                Prim::Box(b) => scene.boxes.push((b, id)),
                Prim::Mesh(_) => return None,
            }
        }
        Some(scene)
    }

    /// The nearest hit of each ray that `active` marks (None for the others), as
    /// [`super::Bvh::intersect`] finds it.
    #[inline(always)]
    pub fn intersect<const L: usize>(&self, rays: &Rays<L>, active: &[bool; L]) -> [Option<Hit>; L] {
        let mut t = rays.t_max;
        let mut prim = [u32::MAX; L];
        // The nearest triangle's v, w and determinant: its barycentrics are divided out
        // once, at the end.
        let (mut b1, mut b2, mut det) = ([0.0f32; L], [0.0f32; L], [1.0f32; L]);
        for &(p, id) in &self.triangles {
            for i in 0..L {
                let (hit, ti, v, w, d) = triangle(&p, rays, i, t[i]);
                t[i] = if hit { ti } else { t[i] };
                prim[i] = if hit { id } else { prim[i] };
                b1[i] = if hit { v } else { b1[i] };
                b2[i] = if hit { w } else { b2[i] };
                det[i] = if hit { d } else { det[i] };
            }
        }
        for &(center, radius, id) in &self.spheres {
            for i in 0..L {
                let (hit, ti) = sphere(center, radius, rays, i, t[i]);
                t[i] = if hit { ti } else { t[i] };
                prim[i] = if hit { id } else { prim[i] };
                b1[i] = if hit { 0.0 } else { b1[i] };
                b2[i] = if hit { 0.0 } else { b2[i] };
                det[i] = if hit { 1.0 } else { det[i] };
            }
        }
        for &(bx, id) in &self.boxes {
            for i in 0..L {
                let (hit, ti) = aabb(&bx, rays, i, t[i]);
                t[i] = if hit { ti } else { t[i] };
                prim[i] = if hit { id } else { prim[i] };
                b1[i] = if hit { 0.0 } else { b1[i] };
                b2[i] = if hit { 0.0 } else { b2[i] };
                det[i] = if hit { 1.0 } else { det[i] };
            }
        }
        std::array::from_fn(|i| {
            let b = Vec2::new(b1[i] / det[i], b2[i] / det[i]);
            (active[i] && prim[i] != u32::MAX).then_some(Hit { t: t[i], prim: prim[i], tri: 0, b })
        })
    }

    /// Whether anything blocks each ray that `active` marks before its `t_max`.
    #[inline(always)]
    pub fn occluded<const L: usize>(&self, rays: &Rays<L>, active: &[bool; L]) -> [bool; L] {
        let mut blocked = [false; L];
        for &(p, _) in &self.triangles {
            for i in 0..L {
                blocked[i] |= triangle(&p, rays, i, rays.t_max[i]).0;
            }
        }
        for &(center, radius, _) in &self.spheres {
            for i in 0..L {
                blocked[i] |= sphere(center, radius, rays, i, rays.t_max[i]).0;
            }
        }
        for &(bx, _) in &self.boxes {
            for i in 0..L {
                blocked[i] |= aabb(&bx, rays, i, rays.t_max[i]).0;
            }
        }
        std::array::from_fn(|i| active[i] && blocked[i])
    }
}

/// Ray `i` against the triangle of corners `p`: whether it hits before `t_max`, the
/// distance, and the numerators and denominator of the barycentrics of corners 1 and 2.
/// It is [`watertight`] with one lane, the corners and the origin put on the ray's axes
/// by selection (the loops over the rays that call it are what is vectorized).
#[inline(always)]
fn triangle<const L: usize>(
    p: &[Vec3; 3],
    rays: &Rays<L>,
    i: usize,
    t_max: f32,
) -> (bool, f32, f32, f32, f32) {
    let (kx, ky, kz) = (rays.k[0][i], rays.k[1][i], rays.k[2][i]);
    let on_axes = |v: Vec3| [axis(v, kx), axis(v, ky), axis(v, kz)];
    let corners = [on_axes(p[0]), on_axes(p[1]), on_axes(p[2])];
    let o = on_axes(Vec3::new(rays.o[0][i], rays.o[1][i], rays.o[2][i]));
    let s = [rays.s[0][i], rays.s[1][i], rays.s[2][i]];
    let h = watertight::<f32, false>(Plain, &corners, &o, &s, t_max);
    (h.hit.to_bits() >> 31 != 0, h.t, h.v, h.w, h.det)
}

/// Ray `i` against a sphere: the scalar sphere test's arithmetic, without its early
/// returns.
#[inline(always)]
fn sphere<const L: usize>(center: Vec3, radius: f32, rays: &Rays<L>, i: usize, t_max: f32) -> (bool, f32) {
    let (o, d) = (
        Vec3::new(rays.o[0][i], rays.o[1][i], rays.o[2][i]),
        Vec3::new(rays.d[0][i], rays.d[1][i], rays.d[2][i]),
    );
    let f = o - center;
    let b = f.dot(d);
    let c = f.length_squared() - radius * radius;
    let l = f - b * d;
    let disc = radius * radius - l.length_squared();
    let q = -(b + disc.sqrt().copysign(b));
    let zero = q == 0.0;
    let (t0, t1) = (if zero { 0.0 } else { c / q }, if zero { 0.0 } else { q });
    let swap = !(t0 <= t1);
    let (t0, t1) = (if swap { t1 } else { t0 }, if swap { t0 } else { t1 });
    let first = (t0 > 0.0) & (t0 < t_max);
    let second = (t1 > 0.0) & (t1 < t_max);
    (!(disc < 0.0) & (first | second), if first { t0 } else { t1 })
}

/// Ray `i` against a box: the scalar box test's arithmetic, without its early returns.
#[inline(always)]
fn aabb<const L: usize>(bx: &Aabb, rays: &Rays<L>, i: usize, t_max: f32) -> (bool, f32) {
    let o = Vec3::new(rays.o[0][i], rays.o[1][i], rays.o[2][i]);
    let inv_d = Vec3::new(rays.inv_d[0][i], rays.inv_d[1][i], rays.inv_d[2][i]);
    let t0 = (bx.min - o) * inv_d;
    let t1 = (bx.max - o) * inv_d;
    let near = t0.min(t1).max_element();
    let far = t0.max(t1).min_element();
    let first = (near > 0.0) & (near < t_max);
    let second = (far > 0.0) & (far < t_max);
    (!(near > far) & (first | second), if first { near } else { far })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Bvh;
    use crate::sampler::Rng;

    /// Every ray of many batches finds the hit the hierarchy finds for it alone, bit for
    /// bit, and is blocked where the hierarchy says it is.
    #[test]
    fn batches_find_what_the_hierarchy_finds() {
        let mut rng = Rng::new(4, 4, 4);
        let mut v = || Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0 - 1.0;
        let mut prims = Vec::new();
        for _ in 0..20 {
            prims.push(Prim::Triangle([v(), v(), v()]));
        }
        for _ in 0..6 {
            let c = v();
            prims.push(Prim::Sphere { center: c, radius: 0.2 });
            let d = v().abs() * 0.3;
            prims.push(Prim::Box(Aabb { min: c - d, max: c + d }));
        }
        let geo = Geometry::from_prims(prims);
        let bvh = Bvh::build(&geo);
        let small = SmallScene::new(&geo).expect("a small scene");
        let mut rng = Rng::new(9, 1, 2);
        let mut hits = 0;
        for _ in 0..400 {
            let rays: [Ray; 16] = std::array::from_fn(|_| {
                let o = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 4.0 - 2.0;
                // Aimed into the shapes' cube, so that most rays hit something.
                let target = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0 - 1.0;
                let d = (target - o).normalize_or(Vec3::X);
                Ray {
                    t_max: if rng.uniform() < 0.3 { rng.uniform() * 3.0 } else { f32::INFINITY },
                    ..Ray::new(o, d)
                }
            });
            let active = std::array::from_fn(|i| i % 5 != 3);
            let batch = Rays::new(&rays);
            let found = small.intersect(&batch, &active);
            let blocked = small.occluded(&batch, &active);
            for i in 0..16 {
                let want = bvh.intersect(&rays[i]).filter(|_| active[i]);
                let got = found[i];
                assert_eq!(
                    want.map(|h| (h.t.to_bits(), h.prim)),
                    got.map(|h| (h.t.to_bits(), h.prim)),
                    "ray {i}"
                );
                assert_eq!(
                    want.map(|h| h.b.to_array().map(f32::to_bits)),
                    got.map(|h| h.b.to_array().map(f32::to_bits))
                );
                assert_eq!(blocked[i], active[i] && bvh.occluded(&rays[i]), "ray {i}");
                hits += usize::from(got.is_some());
            }
        }
        assert!(hits > 1000, "{hits} hits");
    }
}
