//! The binary tree of the hierarchy, built with the binned surface area heuristic
//! (16 bins on all three axes in one pass, the top levels by all threads). The wide tree
//! that traversal uses is collapsed from it (`bvh.rs`).

use super::ray::Aabb;
use super::shapes::{Geometry, Prim};
use glam::{Vec3, Vec4};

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

/// One primitive of the build: its box as two four-lane corners, with the shape number
/// in the fourth lane of `lo` and the triangle of a mesh (0 for other shapes) in that of
/// `hi`, so that a box's union, its centroid and its bin each take a few vector
/// instructions. The fourth lanes are bits, never read as numbers.
#[derive(Clone, Copy)]
pub(super) struct Ref {
    lo: Vec4,
    hi: Vec4,
}

impl Ref {
    fn new(bounds: Aabb, index: u32, tri: u32) -> Ref {
        Ref { lo: bounds.min.extend(f32::from_bits(index)), hi: bounds.max.extend(f32::from_bits(tri)) }
    }

    /// Shape number.
    pub(super) fn index(&self) -> u32 {
        self.lo.w.to_bits()
    }

    /// Triangle of a mesh (0 for other shapes).
    pub(super) fn tri(&self) -> u32 {
        self.hi.w.to_bits()
    }

    /// Twice the box's centre: the build bins doubled centroids, which saves a product.
    #[inline(always)]
    fn centroid2(&self) -> Vec4 {
        self.lo + self.hi
    }
}

/// A box of four-lane corners (the fourth lanes unused): the build's boxes of shapes and
/// of centroids.
#[derive(Clone, Copy)]
struct Box4 {
    lo: Vec4,
    hi: Vec4,
}

impl Box4 {
    const EMPTY: Box4 = Box4 { lo: Vec4::splat(f32::INFINITY), hi: Vec4::splat(f32::NEG_INFINITY) };

    #[inline(always)]
    fn union(self, o: Box4) -> Box4 {
        Box4 { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }

    #[inline(always)]
    fn grow(self, p: Vec4) -> Box4 {
        Box4 { lo: self.lo.min(p), hi: self.hi.max(p) }
    }

    #[inline(always)]
    fn of(r: &Ref) -> Box4 {
        Box4 { lo: r.lo, hi: r.hi }
    }

    fn aabb(&self) -> Aabb {
        Aabb { min: self.lo.truncate(), max: self.hi.truncate() }
    }

    #[inline(always)]
    fn half_area(&self) -> f32 {
        let d = (self.hi - self.lo).max(Vec4::ZERO);
        d.x * d.y + d.y * d.z + d.z * d.x
    }
}

/// Bounds of a set of refs and of their doubled centroids.
#[derive(Clone, Copy)]
struct Extent {
    bounds: Box4,
    centroids: Box4,
}

impl Extent {
    const EMPTY: Extent = Extent { bounds: Box4::EMPTY, centroids: Box4::EMPTY };

    #[inline(always)]
    fn add(&mut self, r: &Ref) {
        self.bounds = self.bounds.union(Box4::of(r));
        self.centroids = self.centroids.grow(r.centroid2());
    }

    fn join(self, o: Extent) -> Extent {
        Extent { bounds: self.bounds.union(o.bounds), centroids: self.centroids.union(o.centroids) }
    }

    fn of(refs: &[Ref]) -> Extent {
        let mut e = Extent::EMPTY;
        refs.iter().for_each(|r| e.add(r));
        e
    }
}

/// The binary tree over every shape of `geo`, each triangle of a mesh on its own, in
/// shape order (so that a mesh and the same triangles as shapes give the same tree):
/// its nodes, root first, and the primitives in leaf order. With `single`, every leaf
/// holds one shape (unless their centroids coincide). The tree is the same for any
/// number of threads.
/// `ids` gives each shape's first primitive number and the one after its last.
pub(super) fn build_binary(geo: &Geometry, ids: &[(u32, u32)], single: bool) -> (Vec<Node>, Vec<Ref>) {
    use rayon::prelude::*;
    let mut refs = primitives(geo, ids);
    let mut nodes = Vec::with_capacity(refs.len() / 2 + 1);
    if !refs.is_empty() {
        let extent = refs.par_chunks(CHUNK).map(Extent::of).reduce(|| Extent::EMPTY, Extent::join);
        build(&mut refs, 0, extent, &mut nodes, 0, single);
    }
    (nodes, refs)
}

/// The SAH cost of a leaf of `n` triangles, in packets (fractions of one when every
/// leaf holds a single shape).
pub(super) fn leaf_cost(n: u32, single: bool) -> f32 {
    let packets = if single { n as f32 / PACKET as f32 } else { n.div_ceil(PACKET as u32) as f32 };
    PACKET_COST * packets
}

/// Refs per task of the parallel passes (fixed, so that results do not depend on the
/// number of threads).
const CHUNK: usize = PARALLEL_MIN / 4;

/// The build's primitives: every shape, meshes as their triangles, in shape order.
fn primitives(geo: &Geometry, ids: &[(u32, u32)]) -> Vec<Ref> {
    use rayon::prelude::*;
    let total = ids.last().map_or(0, |&(_, end)| end as usize);
    let mut refs = vec![Ref { lo: Vec4::ZERO, hi: Vec4::ZERO }; total];
    // Chunks of refs in parallel, each starting from the shape that holds its first.
    refs.par_chunks_mut(CHUNK).enumerate().for_each(|(c, chunk)| {
        let start = c * CHUNK;
        // The shape holding ref `start`: the first one that ends after it.
        let mut shape = ids.partition_point(|&(_, end)| end as usize <= start);
        for (k, r) in chunk.iter_mut().enumerate() {
            let id = start + k;
            while ids[shape].1 as usize <= id {
                shape += 1;
            }
            let tri = id - ids[shape].0 as usize;
            let bounds = match geo.prims[shape] {
                Prim::Mesh(m) => {
                    let p = geo.meshes[m as usize].corners(tri);
                    Aabb { min: p[0].min(p[1]).min(p[2]), max: p[0].max(p[1]).max(p[2]) }
                }
                _ => geo.bounds(shape),
            };
            *r = Ref::new(bounds, shape as u32, tri as u32);
        }
    });
    refs
}

/// Builds the subtree over `refs` (which start at `offset` in the whole array and have
/// the given extent) into `nodes`; the subtree's root is the first node it pushes.
fn build(refs: &mut [Ref], offset: usize, extent: Extent, nodes: &mut Vec<Node>, depth: usize, single: bool) {
    let bounds = extent.bounds.aabb();
    let n = refs.len();
    if n <= 1 || depth >= MAX_DEPTH {
        nodes.push(Node::leaf(bounds, offset, n));
        return;
    }
    let cb = extent.centroids;
    let (axis, m, left, right) = match best_split(refs, &cb, extent.bounds.half_area(), single) {
        Some((axis, bin, cost)) => {
            if n <= MAX_LEAF && cost >= leaf_cost(n as u32, false) && !single {
                nodes.push(Node::leaf(bounds, offset, n));
                return;
            }
            let (min, scale) = bin_frame(&cb);
            match partition(refs, |r| in_left(r.centroid2(), min, scale, axis, bin)) {
                // Binning and partition classify alike, so neither side is empty; this
                // only guards the tree's shape.
                (m, ..) if m == 0 || m == n => {
                    let m = n / 2;
                    (axis, m, Extent::of(&refs[..m]), Extent::of(&refs[m..]))
                }
                (m, left, right) => (axis, m, left, right),
            }
        }
        None => {
            // All centroids coincide: split by count so the tree stays shallow.
            if n <= MAX_LEAF * 2 {
                nodes.push(Node::leaf(bounds, offset, n));
                return;
            }
            let m = n / 2;
            let extent = (cb.hi - cb.lo).truncate();
            (extent.max_position(), m, Extent::of(&refs[..m]), Extent::of(&refs[m..]))
        }
    };
    let me = nodes.len();
    nodes.push(Node { min: bounds.min, a: 0, max: bounds.max, b: INTERIOR | axis as u32 });
    let (lrefs, rrefs) = refs.split_at_mut(m);
    if n >= PARALLEL_MIN {
        let (mut ln, mut rn) = (Vec::new(), Vec::new());
        rayon::join(
            || build(lrefs, offset, left, &mut ln, depth + 1, single),
            || build(rrefs, offset + m, right, &mut rn, depth + 1, single),
        );
        append_subtree(nodes, ln);
        nodes[me].a = nodes.len() as u32;
        append_subtree(nodes, rn);
    } else {
        build(lrefs, offset, left, nodes, depth + 1, single);
        nodes[me].a = nodes.len() as u32;
        build(rrefs, offset + m, right, nodes, depth + 1, single);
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

/// The binning of a node's centroids: the lowest doubled centroid and the bins per unit
/// on each axis (0 on an axis where the centroids do not spread).
fn bin_frame(cb: &Box4) -> (Vec4, Vec4) {
    let extent = cb.hi - cb.lo;
    let scale = Vec4::select(extent.cmpgt(Vec4::ZERO), Vec4::splat(BINS as f32) / extent, Vec4::ZERO);
    (cb.lo, scale * Vec4::new(1.0, 1.0, 1.0, 0.0))
}

/// The bins of a doubled centroid on the three axes (and 0 in the fourth lane).
#[inline(always)]
fn bin_of(c2: Vec4, min: Vec4, scale: Vec4) -> [usize; 4] {
    // Clamped as floats, then truncated. The clamp maps NaN to 0 (a lane's `max` keeps
    // its second operand when the first is NaN; the fourth lane's scale is 0).
    let k = ((c2 - min) * scale).max(Vec4::ZERO).min(Vec4::splat((BINS - 1) as f32));
    // SAFETY: each lane is a number in [0, BINS - 1], which a u32 holds.
    let lane = |x: f32| unsafe { x.to_int_unchecked::<u32>() } as usize;
    [lane(k.x), lane(k.y), lane(k.z), 0]
}

/// Whether a doubled centroid falls in bin `bin` or below on `axis`: [`bin_of`]'s
/// answer (truncation to at most `bin` is being below `bin + 1`, and NaN bins to 0),
/// for one axis only.
#[inline(always)]
fn in_left(c2: Vec4, min: Vec4, scale: Vec4, axis: usize, bin: usize) -> bool {
    !((c2[axis] - min[axis]) * scale[axis] >= (bin + 1) as f32)
}

/// Shape counts and bounds per bin, on all three axes.
#[derive(Clone, Copy)]
struct Bins {
    counts: [[u32; BINS]; 3],
    boxes: [[Box4; BINS]; 3],
}

impl Bins {
    fn empty() -> Bins {
        Bins { counts: [[0; BINS]; 3], boxes: [[Box4::EMPTY; BINS]; 3] }
    }

    /// Bins `refs` along all three axes in one pass.
    fn fill(refs: &[Ref], min: Vec4, scale: Vec4) -> Bins {
        let mut b = Bins::empty();
        refs.iter().for_each(|r| b.add(r, min, scale));
        b
    }

    #[inline(always)]
    fn add(&mut self, r: &Ref, min: Vec4, scale: Vec4) {
        let k = bin_of(r.centroid2(), min, scale);
        let rb = Box4::of(r);
        for (axis, &k) in k[..3].iter().enumerate() {
            self.counts[axis][k] += 1;
            self.boxes[axis][k] = self.boxes[axis][k].union(rb);
        }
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
fn best_split(refs: &[Ref], cb: &Box4, parent_area: f32, single: bool) -> Option<(usize, usize, f32)> {
    use rayon::prelude::*;
    let (min, scale) = bin_frame(cb);
    // Large nodes are binned by all threads, in chunks merged in order.
    let bins = if refs.len() >= PARALLEL_MIN {
        refs.par_chunks(CHUNK).map(|c| Bins::fill(c, min, scale)).reduce(Bins::empty, Bins::merge)
    } else {
        Bins::fill(refs, min, scale)
    };
    let mut best: Option<(usize, usize, f32)> = None;
    for axis in 0..3 {
        if scale[axis] == 0.0 {
            continue;
        }
        let (counts, boxes) = (&bins.counts[axis], &bins.boxes[axis]);
        // Sweep from the right to get the right-hand areas and counts.
        let mut right_area = [0.0f32; BINS];
        let mut right_count = [0u32; BINS];
        let (mut acc, mut cnt) = (Box4::EMPTY, 0);
        for i in (1..BINS).rev() {
            acc = acc.union(boxes[i]);
            cnt += counts[i];
            right_area[i] = acc.half_area();
            right_count[i] = cnt;
        }
        let (mut acc, mut cnt) = (Box4::EMPTY, 0);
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

/// Moves the refs for which `left` holds to the front; returns how many there are and
/// the extents of both sides, gathered as each ref is placed.
fn partition(refs: &mut [Ref], left: impl Fn(&Ref) -> bool) -> (usize, Extent, Extent) {
    // Without branches (which the split's sides would mispredict half the time):
    // refs[..m] are the left ones, refs[m..k] the right ones, and each step swaps the
    // k-th with the m-th, which keeps both true.
    let mut sides = [Extent::EMPTY; 2];
    let mut m = 0;
    for k in 0..refs.len() {
        let r = refs[k];
        let is_left = left(&r);
        sides[is_left as usize].add(&r);
        refs[k] = refs[m];
        refs[m] = r;
        m += is_left as usize;
    }
    (m, sides[1], sides[0])
}
