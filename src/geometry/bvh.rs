//! A bounding volume hierarchy built with the binned surface area heuristic.
//!
//! Nodes are 32 bytes, stored depth first: an interior node's left child follows it,
//! and it stores the index of its right child and its split axis. Traversal visits the
//! child on the ray's side of the split first, so that far hits are culled early.

use super::ray::{Aabb, Ray};
use super::shapes::{Geometry, Hit, RayPre};
use glam::Vec3;

const BINS: usize = 16;
/// Leaves never hold more than this many shapes, unless their centroids coincide.
const MAX_LEAF: usize = 4;
/// Subtrees larger than this are built in parallel.
const PARALLEL_MIN: usize = 16 * 1024;
/// Relative cost of visiting a node against intersecting one shape.
const TRAVERSAL_COST: f32 = 1.0;
/// Depth at which a node becomes a leaf whatever it holds (bounds the traversal stack).
const MAX_DEPTH: usize = 96;

#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Node {
    min: Vec3,
    /// Leaf: first index into `indices`. Interior: index of the right child.
    a: u32,
    max: Vec3,
    /// Leaf: shape count. Interior: `INTERIOR | axis`.
    b: u32,
}

const INTERIOR: u32 = 1 << 31;

impl Node {
    fn leaf(bounds: Aabb, first: usize, count: usize) -> Node {
        Node { min: bounds.min, a: first as u32, max: bounds.max, b: count as u32 }
    }
}

/// The hierarchy over every shape of a [`Geometry`].
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    indices: Vec<u32>,
}

#[derive(Clone, Copy)]
struct Ref {
    bounds: Aabb,
    centroid: Vec3,
    index: u32,
}

impl Bvh {
    /// Builds the hierarchy over all shapes of `geo`.
    pub fn build(geo: &Geometry) -> Bvh {
        use rayon::prelude::*;
        let mut refs: Vec<Ref> = (0..geo.prims.len())
            .into_par_iter()
            .map(|i| {
                let bounds = geo.bounds(i);
                Ref { bounds, centroid: bounds.center(), index: i as u32 }
            })
            .collect();
        if refs.is_empty() {
            return Bvh::default();
        }
        let mut nodes = Vec::with_capacity(refs.len() / 2 + 1);
        build(&mut refs, 0, &mut nodes, 0);
        Bvh { nodes, indices: refs.iter().map(|r| r.index).collect() }
    }

    /// Number of nodes (for statistics).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bounds of everything.
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, |n| Aabb { min: n.min, max: n.max })
    }

    /// The nearest hit along the ray, if any.
    pub fn intersect(&self, geo: &Geometry, ray: &Ray) -> Option<Hit> {
        let mut best = None;
        self.traverse(
            ray,
            |t_max, i, pre| {
                let h = geo.intersect(i, &Ray { t_max, ..*ray }, pre)?;
                best = Some(h);
                Some(h.t)
            },
            false,
        );
        best
    }

    /// Whether anything blocks the ray before its `t_max`.
    pub fn occluded(&self, geo: &Geometry, ray: &Ray) -> bool {
        let mut hit = false;
        self.traverse(
            ray,
            |_, i, pre| {
                if geo.intersect(i, ray, pre).is_some() {
                    hit = true;
                    return Some(0.0);
                }
                None
            },
            true,
        );
        hit
    }

    /// Walks the nodes the ray enters, nearest first. `visit(t_max, shape, pre)` tests a
    /// shape and returns the new `t_max` when it hits; with `any`, the first hit ends the walk.
    #[inline]
    fn traverse(&self, ray: &Ray, mut visit: impl FnMut(f32, u32, &RayPre) -> Option<f32>, any: bool) {
        if self.nodes.is_empty() {
            return;
        }
        let pre = RayPre::new(ray);
        let inv_d = pre.inv_d;
        let neg = [inv_d.x < 0.0, inv_d.y < 0.0, inv_d.z < 0.0];
        let mut t_max = ray.t_max;
        let mut stack = [0u32; MAX_DEPTH + 8];
        let mut sp = 0usize;
        let mut node = 0u32;
        loop {
            let n = &self.nodes[node as usize];
            let t0 = (n.min - ray.o) * inv_d;
            let t1 = (n.max - ray.o) * inv_d;
            let near = t0.min(t1).max_element().max(0.0);
            // A NaN (zero direction component on a slab plane) counts as a hit, never a miss.
            let far = t0.max(t1).min_element().min(t_max);
            let enter = !(near > far * (1.0 + 2.0 * 1.2e-7));
            if enter {
                if n.b & INTERIOR == 0 {
                    let first = n.a as usize;
                    for &i in &self.indices[first..first + n.b as usize] {
                        if let Some(t) = visit(t_max, i, &pre) {
                            if any {
                                return;
                            }
                            t_max = t;
                        }
                    }
                } else {
                    let axis = (n.b & 3) as usize;
                    let (first, second) = if neg[axis] { (n.a, node + 1) } else { (node + 1, n.a) };
                    stack[sp] = second;
                    sp += 1;
                    node = first;
                    continue;
                }
            }
            if sp == 0 {
                return;
            }
            sp -= 1;
            node = stack[sp];
        }
    }
}

/// Builds the subtree over `refs` (which start at `offset` in the whole array) into
/// `nodes`; returns nothing, the subtree's root is the first node it pushes.
fn build(refs: &mut [Ref], offset: usize, nodes: &mut Vec<Node>, depth: usize) {
    let bounds = refs.iter().fold(Aabb::EMPTY, |b, r| b.union(r.bounds));
    let n = refs.len();
    if n <= 1 || depth >= MAX_DEPTH {
        nodes.push(Node::leaf(bounds, offset, n));
        return;
    }
    let cbounds = refs.iter().fold(Aabb::EMPTY, |b, r| b.grow(r.centroid));
    let extent = cbounds.max - cbounds.min;
    let split = best_split(refs, &cbounds, bounds.half_area());
    let mid = match split {
        Some((axis, bin, cost)) => {
            if n <= MAX_LEAF && cost >= n as f32 {
                nodes.push(Node::leaf(bounds, offset, n));
                return;
            }
            let scale = BINS as f32 / extent[axis];
            let m = partition(refs, |r| bin_of(r.centroid[axis], cbounds.min[axis], scale) <= bin);
            (axis, m)
        }
        None => {
            // All centroids coincide: split by count so the tree stays shallow.
            if n <= MAX_LEAF * 2 {
                nodes.push(Node::leaf(bounds, offset, n));
                return;
            }
            let axis = extent.max_position();
            (axis, n / 2)
        }
    };
    let (axis, m) = mid;
    let m = if m == 0 || m == n { n / 2 } else { m };
    let me = nodes.len();
    nodes.push(Node { min: bounds.min, a: 0, max: bounds.max, b: INTERIOR | axis as u32 });
    let (left, right) = refs.split_at_mut(m);
    if n >= PARALLEL_MIN {
        let (mut ln, mut rn) = (Vec::new(), Vec::new());
        rayon::join(
            || build(left, offset, &mut ln, depth + 1),
            || build(right, offset + m, &mut rn, depth + 1),
        );
        append_subtree(nodes, ln);
        nodes[me].a = nodes.len() as u32;
        append_subtree(nodes, rn);
    } else {
        build(left, offset, nodes, depth + 1);
        nodes[me].a = nodes.len() as u32;
        build(right, offset + m, nodes, depth + 1);
    }
}

/// Appends a subtree built on its own, shifting its right-child links.
fn append_subtree(nodes: &mut Vec<Node>, sub: Vec<Node>) {
    let base = nodes.len() as u32;
    nodes.extend(sub.into_iter().map(|mut n| {
        if n.b & INTERIOR != 0 {
            n.a += base;
        }
        n
    }));
}

#[inline]
fn bin_of(c: f32, min: f32, scale: f32) -> usize {
    (((c - min) * scale) as usize).min(BINS - 1)
}

/// The cheapest binned split: (axis, last bin of the left side, SAH cost in units of
/// one shape test), or None when the centroids do not spread on any axis.
fn best_split(refs: &[Ref], cb: &Aabb, parent_area: f32) -> Option<(usize, usize, f32)> {
    let extent = cb.max - cb.min;
    let mut best: Option<(usize, usize, f32)> = None;
    for axis in 0..3 {
        if !(extent[axis] > 0.0) {
            continue;
        }
        let scale = BINS as f32 / extent[axis];
        let mut counts = [0u32; BINS];
        let mut boxes = [Aabb::EMPTY; BINS];
        for r in refs {
            let b = bin_of(r.centroid[axis], cb.min[axis], scale);
            counts[b] += 1;
            boxes[b] = boxes[b].union(r.bounds);
        }
        // Sweep from the right to get the right-hand areas and counts.
        let mut right_area = [0.0f32; BINS];
        let mut right_count = [0u32; BINS];
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for i in (1..BINS).rev() {
            acc = acc.union(boxes[i]);
            cnt += counts[i];
            right_area[i] = acc.half_area();
            right_count[i] = cnt;
        }
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for i in 0..BINS - 1 {
            acc = acc.union(boxes[i]);
            cnt += counts[i];
            if cnt == 0 || right_count[i + 1] == 0 {
                continue;
            }
            let cost = TRAVERSAL_COST
                + (cnt as f32 * acc.half_area() + right_count[i + 1] as f32 * right_area[i + 1])
                    / parent_area.max(f32::MIN_POSITIVE);
            if best.is_none_or(|b| cost < b.2) {
                best = Some((axis, i, cost));
            }
        }
    }
    best
}

/// Moves the refs for which `left` holds to the front; returns how many there are.
fn partition(refs: &mut [Ref], left: impl Fn(&Ref) -> bool) -> usize {
    let mut i = 0;
    let mut j = refs.len();
    while i < j {
        if left(&refs[i]) {
            i += 1;
        } else {
            j -= 1;
            refs.swap(i, j);
        }
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes::Prim;
    use crate::geometry::shapes::TriangleShading;
    use glam::Vec2;

    fn random_geometry(n: usize) -> Geometry {
        let mut s = 12345u64;
        let mut rnd = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut prims = Vec::new();
        for k in 0..n {
            let c = Vec3::new(rnd(), rnd(), rnd()) * 10.0;
            prims.push(match k % 3 {
                0 => Prim::Sphere { center: c, radius: 0.2 * rnd() + 0.01 },
                1 => Prim::Box(Aabb { min: c, max: c + Vec3::new(rnd(), rnd(), rnd()) * 0.5 + 0.01 }),
                _ => Prim::Triangle([
                    c,
                    c + Vec3::new(rnd(), rnd(), rnd()),
                    c + Vec3::new(rnd(), rnd(), rnd()),
                ]),
            });
        }
        let shading = vec![TriangleShading { normals: None, uv: [Vec2::ZERO; 3] }; n];
        Geometry { material: vec![0; n], prims, shading }
    }

    #[test]
    fn bvh_finds_the_same_nearest_hit_as_brute_force() {
        let geo = random_geometry(3000);
        let bvh = Bvh::build(&geo);
        let mut s = 99u64;
        let mut rnd = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let o = Vec3::new(rnd(), rnd(), rnd()) * 8.0 + 5.0;
            let d = Vec3::new(rnd(), rnd(), rnd()).normalize_or(Vec3::X);
            let ray = Ray::new(o, d);
            let pre = RayPre::new(&ray);
            let mut brute: Option<Hit> = None;
            for i in 0..geo.prims.len() as u32 {
                let mut r = ray;
                r.t_max = brute.map_or(f32::INFINITY, |h| h.t);
                if let Some(h) = geo.intersect(i, &r, &pre) {
                    brute = Some(h);
                }
            }
            let fast = bvh.intersect(&geo, &ray);
            assert_eq!(brute.map(|h| h.prim), fast.map(|h| h.prim));
            assert_eq!(brute.is_some(), bvh.occluded(&geo, &ray));
        }
    }
}
