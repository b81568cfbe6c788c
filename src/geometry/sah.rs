//! The binary tree of the hierarchy, built with the binned surface area heuristic
//! (16 bins on all three axes in one pass, the top levels by all threads). The wide tree
//! that traversal uses is collapsed from it (`bvh.rs`).

use super::ray::Aabb;
use super::shapes::{Geometry, Prim};
use glam::Vec3;

const BINS: usize = 16;
/// Triangles per packet: the leaves store their triangles in packets of four lanes.
pub(super) const PACKET: usize = 4;
/// Leaves never hold more than this many shapes, unless their centroids coincide or the
/// tree is too deep: four packets, which eight-lane vector units test in two passes.
pub(super) const MAX_LEAF: usize = 4 * PACKET;
/// Relative cost of testing one packet of four triangles against visiting a node. Low,
/// for large leaves: incoherent rays wait on memory more than they compute. On the
/// 1M-triangle benchmark scene 0.75 against 1.5: 11% faster bounce rays, 19% faster
/// shadow rays, 8% slower camera packets, 47 instead of 53 bytes per triangle; on
/// `cornell-mesh.ray` (10k triangles, cached) renders take the same time with either.
pub(super) const PACKET_COST: f32 = 0.75;
/// Subtrees larger than this are built in parallel.
const PARALLEL_MIN: usize = 16 * 1024;
/// Relative cost of visiting a node (the unit of the SAH costs).
const TRAVERSAL_COST: f32 = 1.0;
/// Depth at which a node becomes a leaf whatever it holds (bounds the traversal stack:
/// see `traverse.rs`).
pub(super) const MAX_DEPTH: usize = 96;

/// A node of the binary tree (depth first: an interior node's left child follows it).
#[derive(Clone, Copy, Debug)]
#[repr(C)]
pub(super) struct Node {
    pub(super) min: Vec3,
    /// Leaf: first index into the refs. Interior: index of the right child.
    pub(super) a: u32,
    pub(super) max: Vec3,
    /// Leaf: shape count. Interior: `INTERIOR | axis`.
    pub(super) b: u32,
}

pub(super) const INTERIOR: u32 = 1 << 31;

impl Node {
    fn leaf(bounds: Aabb, first: usize, count: usize) -> Node {
        Node { min: bounds.min, a: first as u32, max: bounds.max, b: count as u32 }
    }

    /// Whether it has children.
    pub(super) fn is_interior(&self) -> bool {
        self.b & INTERIOR != 0
    }

    /// Half its box's surface area.
    pub(super) fn area(&self) -> f32 {
        Aabb { min: self.min, max: self.max }.half_area()
    }
}

/// One primitive of the build: a shape, or one triangle of a mesh.
#[derive(Clone, Copy)]
pub(super) struct Ref {
    bounds: Aabb,
    centroid: Vec3,
    /// Shape number.
    pub(super) index: u32,
    /// Triangle of a mesh (0 for other shapes).
    pub(super) tri: u32,
}

/// The binary tree over every shape of `geo`, each triangle of a mesh on its own, in
/// shape order (so that a mesh and the same triangles as shapes give the same tree):
/// its nodes, root first, and the primitives in leaf order. With `single`, every leaf
/// holds one shape (unless their centroids coincide).
pub(super) fn build_binary(geo: &Geometry, single: bool) -> (Vec<Node>, Vec<Ref>) {
    let mut refs = primitives(geo);
    let mut nodes = Vec::with_capacity(refs.len() / 2 + 1);
    if !refs.is_empty() {
        build(&mut refs, 0, &mut nodes, 0, single);
    }
    (nodes, refs)
}

/// The SAH cost of a leaf of `n` triangles, in packets (fractions of one when every
/// leaf holds a single shape).
pub(super) fn leaf_cost(n: u32, single: bool) -> f32 {
    let packets = if single { n as f32 / PACKET as f32 } else { n.div_ceil(PACKET as u32) as f32 };
    PACKET_COST * packets
}

/// The build's primitives: every shape, meshes as their triangles, in shape order.
fn primitives(geo: &Geometry) -> Vec<Ref> {
    use rayon::prelude::*;
    let of_shape = |i: usize| -> Vec<Ref> {
        let index = i as u32;
        match geo.prims[i] {
            Prim::Mesh(m) => {
                let mesh = &geo.meshes[m as usize];
                (0..mesh.len())
                    .map(|k| {
                        let p = mesh.corners(k);
                        let bounds = Aabb { min: p[0].min(p[1]).min(p[2]), max: p[0].max(p[1]).max(p[2]) };
                        Ref { bounds, centroid: bounds.center(), index, tri: k as u32 }
                    })
                    .collect()
            }
            _ => {
                let bounds = geo.bounds(i);
                vec![Ref { bounds, centroid: bounds.center(), index, tri: 0 }]
            }
        }
    };
    // Shapes in parallel, each mesh's triangles in order within it.
    (0..geo.prims.len()).into_par_iter().flat_map_iter(of_shape).collect()
}

/// Builds the subtree over `refs` (which start at `offset` in the whole array) into
/// `nodes`; returns nothing, the subtree's root is the first node it pushes.
fn build(refs: &mut [Ref], offset: usize, nodes: &mut Vec<Node>, depth: usize, single: bool) {
    use rayon::prelude::*;
    // Bounds of the shapes and of their centroids, in one pass (by all threads when large).
    let grow = |(b, c): (Aabb, Aabb), r: &Ref| (b.union(r.bounds), c.grow(r.centroid));
    let join = |(b1, c1): (Aabb, Aabb), (b2, c2): (Aabb, Aabb)| (b1.union(b2), c1.union(c2));
    let (bounds, cbounds) = if refs.len() >= PARALLEL_MIN {
        refs.par_chunks(PARALLEL_MIN / 4)
            .map(|c| c.iter().fold((Aabb::EMPTY, Aabb::EMPTY), grow))
            .reduce(|| (Aabb::EMPTY, Aabb::EMPTY), join)
    } else {
        refs.iter().fold((Aabb::EMPTY, Aabb::EMPTY), grow)
    };
    let n = refs.len();
    if n <= 1 || depth >= MAX_DEPTH {
        nodes.push(Node::leaf(bounds, offset, n));
        return;
    }
    let extent = cbounds.max - cbounds.min;
    let split = best_split(refs, &cbounds, bounds.half_area(), single);
    let mid = match split {
        Some((axis, bin, cost)) => {
            if n <= MAX_LEAF && cost >= leaf_cost(n as u32, false) && !single {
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
            || build(left, offset, &mut ln, depth + 1, single),
            || build(right, offset + m, &mut rn, depth + 1, single),
        );
        append_subtree(nodes, ln);
        nodes[me].a = nodes.len() as u32;
        append_subtree(nodes, rn);
    } else {
        build(left, offset, nodes, depth + 1, single);
        nodes[me].a = nodes.len() as u32;
        build(right, offset + m, nodes, depth + 1, single);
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

/// Shape counts and bounds per bin, on all three axes.
#[derive(Clone, Copy)]
struct Bins {
    counts: [[u32; BINS]; 3],
    boxes: [[Aabb; BINS]; 3],
}

impl Bins {
    fn empty() -> Bins {
        Bins { counts: [[0; BINS]; 3], boxes: [[Aabb::EMPTY; BINS]; 3] }
    }

    /// Bins `refs` along all three axes in one pass.
    fn fill(refs: &[Ref], min: Vec3, scale: Vec3) -> Bins {
        let mut b = Bins::empty();
        for r in refs {
            for axis in 0..3 {
                let k = bin_of(r.centroid[axis], min[axis], scale[axis]);
                b.counts[axis][k] += 1;
                b.boxes[axis][k] = b.boxes[axis][k].union(r.bounds);
            }
        }
        b
    }

    fn merge(mut self, o: Bins) -> Bins {
        for axis in 0..3 {
            for k in 0..BINS {
                self.counts[axis][k] += o.counts[axis][k];
                self.boxes[axis][k] = self.boxes[axis][k].union(o.boxes[axis][k]);
            }
        }
        self
    }
}

/// The cheapest binned split: (axis, last bin of the left side, SAH cost in units of
/// one node visit), or None when the centroids do not spread on any axis.
fn best_split(refs: &[Ref], cb: &Aabb, parent_area: f32, single: bool) -> Option<(usize, usize, f32)> {
    use rayon::prelude::*;
    let extent = cb.max - cb.min;
    let scale = Vec3::select(extent.cmpgt(Vec3::ZERO), Vec3::splat(BINS as f32) / extent, Vec3::ZERO);
    // Large nodes are binned by all threads, in chunks merged in order.
    let bins = if refs.len() >= PARALLEL_MIN {
        refs.par_chunks(PARALLEL_MIN / 4)
            .map(|c| Bins::fill(c, cb.min, scale))
            .reduce(Bins::empty, Bins::merge)
    } else {
        Bins::fill(refs, cb.min, scale)
    };
    let mut best: Option<(usize, usize, f32)> = None;
    for axis in 0..3 {
        if !(extent[axis] > 0.0) {
            continue;
        }
        let (counts, boxes) = (&bins.counts[axis], &bins.boxes[axis]);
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
            // Triangles are tested a packet at a time, so a side costs whole packets,
            // unless every leaf will hold a single shape.
            let cost = TRAVERSAL_COST
                + (leaf_cost(cnt, single) * acc.half_area()
                    + leaf_cost(right_count[i + 1], single) * right_area[i + 1])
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
