//! A bounding volume hierarchy built with the binned surface area heuristic.
//!
//! The binary tree is built first (32-byte nodes, depth first), then collapsed into
//! eight-wide nodes (`WIDTH`) whose children's boxes are tested side by side; closest-hit
//! traversal visits the nearest child first, so that far hits are culled early. A leaf's
//! triangles are stored in packets of [`LANES`] and tested side by side too; the SAH
//! counts whole packets, so that leaves fill them.

use super::ray::{Aabb, Ray};
use super::shapes::{
    Geometry, Hit, LANES, Prim, RayPre, TrianglePacket, intersect_box, intersect_packet, intersect_sphere,
    packet_occluded,
};
use glam::Vec3;

const BINS: usize = 16;
/// Leaves never hold more than this many shapes, unless their centroids coincide: one
/// packet of triangles.
const MAX_LEAF: usize = LANES;
/// Scenes of at most this many shapes get one shape per leaf. Their tree stays in
/// cache, and visiting the nearest leaves first culls the rest: on the Cornell box (14
/// shapes) that is 9% faster than full packets. With 1,000 triangles and more, full
/// packets are faster (3% at 1,000, 2x for incoherent rays at 1,000,000), as they
/// halve the nodes and the memory traffic.
const SINGLE_SHAPE_LEAVES: usize = 128;
/// Relative cost of testing one packet of triangles against visiting a node.
const PACKET_COST: f32 = 3.0;
/// Subtrees larger than this are built in parallel.
const PARALLEL_MIN: usize = 16 * 1024;
/// Relative cost of visiting a node (the unit of the SAH costs).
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

/// Children per node of the collapsed tree. Eight boxes fill one 256-bit register per
/// coordinate, and a shallower tree means fewer node visits: on the Cornell box (eight
/// leaves) one node instead of 2.6 per ray, 10% fewer instructions per render than
/// four-wide nodes, and the same speed within noise on the 1M-triangle benchmarks.
const WIDTH: usize = 8;

impl Node {
    fn leaf(bounds: Aabb, first: usize, count: usize) -> Node {
        Node { min: bounds.min, a: first as u32, max: bounds.max, b: count as u32 }
    }
}

/// A node with up to [`WIDTH`] children, its boxes stored axis by axis so that the slab
/// tests run side by side.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct WideNode {
    min: [[f32; WIDTH]; 3],
    max: [[f32; WIDTH]; 3],
    /// Interior child: node index. Leaf: `LEAF | leaf index`. Empty slot: `EMPTY`.
    child: [u32; WIDTH],
}

/// A leaf's shapes: packets of triangles, then the other shapes one by one.
#[derive(Clone, Copy, Debug)]
struct Leaf {
    /// First packet in [`Bvh::packets`].
    packets: u32,
    packet_count: u32,
    /// First shape in [`Bvh::others`].
    others: u32,
    other_count: u32,
}

impl Leaf {
    /// Indices of its packets in [`Bvh::packets`].
    fn packets(&self) -> std::ops::Range<usize> {
        self.packets as usize..(self.packets + self.packet_count) as usize
    }

    /// Indices of its other shapes in [`Bvh::others`].
    fn others(&self) -> std::ops::Range<usize> {
        self.others as usize..(self.others + self.other_count) as usize
    }
}

const LEAF: u32 = 1 << 31;
const EMPTY: u32 = u32::MAX;

impl WideNode {
    /// Distance at which the ray enters each child's box, or infinity if it misses it
    /// before `t_max`.
    #[inline(always)]
    fn entry_distances(&self, org: &[f32; 3], inv: &[f32; 3], t_max: f32) -> [f32; WIDTH] {
        let mut near = [0.0f32; WIDTH];
        let mut far = [t_max; WIDTH];
        for axis in 0..3 {
            for i in 0..WIDTH {
                let t0 = (self.min[axis][i] - org[axis]) * inv[axis];
                let t1 = (self.max[axis][i] - org[axis]) * inv[axis];
                // Plain comparisons (single min/max instructions). A NaN (ray in a slab
                // plane with a zero direction component) falls through to the other
                // operand, and in the end to the running bound: the box counts as hit.
                let (lo, hi) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
                near[i] = if lo > near[i] { lo } else { near[i] };
                far[i] = if hi < far[i] { hi } else { far[i] };
            }
        }
        // The slack keeps rays that graze a box edge from slipping through it.
        std::array::from_fn(|i| {
            if near[i] <= far[i] * (1.0 + 4.0 * f32::EPSILON) { near[i] } else { f32::INFINITY }
        })
    }
}

/// The traversal stack of pending children (reference, entry distance):
/// small and on the machine stack, spilling to the heap only for pathological trees.
/// Every traversal zeroes `items`, so it is kept short enough for that to be a few
/// vector stores rather than a call to `memset`; 32 entries cover four levels of
/// eight-wide nodes even when every level leaves seven children pending (rays rarely
/// enter more than two or three of a node's children).
struct Stack {
    items: [(u32, f32); 32],
    len: usize,
    spill: Vec<(u32, f32)>,
}

impl Stack {
    #[inline(always)]
    fn new() -> Stack {
        Stack { items: [(0, 0.0); 32], len: 0, spill: Vec::new() }
    }

    #[inline(always)]
    fn push(&mut self, v: (u32, f32)) {
        if self.len < self.items.len() {
            self.items[self.len] = v;
            self.len += 1;
        } else {
            self.spill.push(v);
        }
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<(u32, f32)> {
        if let Some(v) = self.spill.pop() {
            return Some(v);
        }
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        Some(self.items[self.len])
    }
}

/// Collapses the binary subtree at `b` into wide nodes; returns the index of its
/// root in `out`. `leaf(first, count)` makes a leaf of shapes `first..first + count`
/// (in leaf order) and returns its index.
fn collapse(bin: &[Node], b: usize, out: &mut Vec<WideNode>, leaf: &mut impl FnMut(u32, u32) -> u32) -> u32 {
    let me = out.len();
    out.push(WideNode {
        min: [[f32::INFINITY; WIDTH]; 3],
        max: [[f32::NEG_INFINITY; WIDTH]; 3],
        child: [EMPTY; WIDTH],
    });
    // Gather up to WIDTH descendants, opening the largest interior one each time.
    let mut kids: Vec<usize> =
        if bin[b].b & INTERIOR != 0 { vec![b + 1, bin[b].a as usize] } else { vec![b] };
    while kids.len() < WIDTH {
        let open = kids
            .iter()
            .enumerate()
            .filter(|(_, k)| bin[**k].b & INTERIOR != 0)
            .max_by(|a, b| area(&bin[*a.1]).total_cmp(&area(&bin[*b.1])))
            .map(|(i, _)| i);
        let Some(i) = open else { break };
        let k = kids.swap_remove(i);
        kids.push(k + 1);
        kids.push(bin[k].a as usize);
    }
    for (slot, &k) in kids.iter().enumerate() {
        let n = &bin[k];
        for axis in 0..3 {
            out[me].min[axis][slot] = n.min[axis];
            out[me].max[axis][slot] = n.max[axis];
        }
        if n.b & INTERIOR == 0 {
            out[me].child[slot] = LEAF | leaf(n.a, n.b);
        } else {
            let c = collapse(bin, k, out, leaf);
            out[me].child[slot] = c;
        }
    }
    me as u32
}

fn area(n: &Node) -> f32 {
    Aabb { min: n.min, max: n.max }.half_area()
}

/// The hierarchy over every shape of a [`Geometry`].
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    /// The binary SAH tree collapsed to [`WIDTH`] children per node, which traversal
    /// uses (the binary tree is dropped once collapsed).
    wide: Vec<WideNode>,
    leaves: Vec<Leaf>,
    /// The triangles of each leaf, in packets.
    packets: Vec<TrianglePacket>,
    /// The other shapes of each leaf (spheres, boxes), contiguous per leaf.
    others: Vec<Other>,
    /// Shape numbers of `others`.
    other_ids: Vec<u32>,
}

/// One primitive of the build: a shape, or one triangle of a mesh.
#[derive(Clone, Copy)]
struct Ref {
    bounds: Aabb,
    centroid: Vec3,
    /// Shape number.
    index: u32,
    /// Triangle of a mesh (0 for other shapes).
    tri: u32,
}

impl Bvh {
    /// Builds the hierarchy over all shapes of `geo`, each triangle of a mesh on its
    /// own, in shape order (so that a mesh and the same triangles as shapes give the
    /// same tree).
    pub fn build(geo: &Geometry) -> Bvh {
        let mut refs = primitives(geo);
        if refs.is_empty() {
            return Bvh::default();
        }
        let mut nodes = Vec::with_capacity(refs.len() / 2 + 1);
        let single = refs.len() <= SINGLE_SHAPE_LEAVES;
        build(&mut refs, 0, &mut nodes, 0, single);
        let mut wide = Vec::with_capacity(nodes.len() / 3 + 1);
        let (mut leaves, mut packets, mut others, mut other_ids) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut make_leaf = |first: u32, count: u32| {
            let shapes = &refs[first as usize..(first + count) as usize];
            let (first_packet, first_other) = (packets.len() as u32, others.len() as u32);
            let mut triangles = [([Vec3::ZERO; 3], 0u32, 0u32); LANES];
            let mut n = 0;
            for r in shapes {
                match geo.prims[r.index as usize] {
                    Prim::Triangle(_) | Prim::Mesh(_) => {
                        let p = geo.triangle_corners(r.index as usize, r.tri).unwrap_or([Vec3::NAN; 3]);
                        triangles[n] = (p, r.index, r.tri);
                        n += 1;
                        if n == LANES {
                            packets.push(TrianglePacket::new(&triangles));
                            n = 0;
                        }
                    }
                    Prim::Sphere { center, radius } => {
                        others.push(Other::Sphere { center, radius });
                        other_ids.push(r.index);
                    }
                    Prim::Box(b) => {
                        others.push(Other::Box(b));
                        other_ids.push(r.index);
                    }
                }
            }
            if n > 0 {
                packets.push(TrianglePacket::new(&triangles[..n]));
            }
            leaves.push(Leaf {
                packets: first_packet,
                packet_count: packets.len() as u32 - first_packet,
                others: first_other,
                other_count: others.len() as u32 - first_other,
            });
            leaves.len() as u32 - 1
        };
        collapse(&nodes, 0, &mut wide, &mut make_leaf);
        Bvh { wide, leaves, packets, others, other_ids }
    }

    /// Number of wide nodes (for statistics).
    pub fn node_count(&self) -> usize {
        self.wide.len()
    }

    /// Bytes the hierarchy holds: nodes, leaves, triangle packets and other shapes.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        self.wide.capacity() * size_of::<WideNode>()
            + self.leaves.capacity() * size_of::<Leaf>()
            + self.packets.capacity() * size_of::<TrianglePacket>()
            + self.others.capacity() * size_of::<Other>()
            + self.other_ids.capacity() * 4
    }

    /// The nearest hit along the ray, if any.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let mut best = None;
        self.traverse(ray, false, |leaf, t_max, pre| {
            let mut t_max = t_max;
            let mut found = false;
            for pk in &self.packets[leaf.packets()] {
                if let Some((lane, t, b)) = intersect_packet(pk, ray, pre, t_max) {
                    best = Some(Hit { t, prim: pk.prim[lane], tri: pk.tri[lane], b });
                    (t_max, found) = (t, true);
                }
            }
            for k in leaf.others() {
                if let Some(t) = intersect_other(&self.others[k], &Ray { t_max, ..*ray }, pre) {
                    best = Some(Hit { t, prim: self.other_ids[k], tri: 0, b: glam::Vec2::ZERO });
                    (t_max, found) = (t, true);
                }
            }
            found.then_some(t_max)
        });
        best
    }

    /// Whether anything blocks the ray before its `t_max`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        let mut hit = false;
        self.traverse(ray, true, |leaf, t_max, pre| {
            hit = self.packets[leaf.packets()].iter().any(|pk| packet_occluded(pk, ray, pre, t_max))
                || self.others[leaf.others()].iter().any(|p| intersect_other(p, ray, pre).is_some());
            hit.then_some(0.0)
        });
        hit
    }

    /// Walks the nodes the ray enters. `visit(leaf, t_max, pre)` tests a leaf's shapes
    /// and returns the new `t_max` when one is hit. Without `any`, children are visited
    /// nearest first, so that far hits are culled early; with `any`, the first hit ends
    /// the walk and children are visited in slot order (sorting them cost more than it
    /// saved).
    #[inline(always)]
    fn traverse(&self, ray: &Ray, any: bool, mut visit: impl FnMut(&Leaf, f32, &RayPre) -> Option<f32>) {
        if self.wide.is_empty() {
            return;
        }
        let pre = RayPre::new(ray);
        let inv = pre.inv_d.to_array();
        let org = ray.o.to_array();
        let mut t_max = ray.t_max;
        let mut stack = Stack::new();
        let mut current = Some(0u32);
        loop {
            let child = match current.take() {
                Some(c) => c,
                None => loop {
                    let Some((c, t)) = stack.pop() else { return };
                    if t <= t_max {
                        break c;
                    }
                },
            };
            if child & LEAF != 0 {
                if let Some(t) = visit(&self.leaves[(child & !LEAF) as usize], t_max, &pre) {
                    if any {
                        return;
                    }
                    t_max = t;
                }
                continue;
            }
            let n = &self.wide[child as usize];
            let near = n.entry_distances(&org, &inv, t_max);
            // Visit the first child now and push the others, last first.
            let mut hits = [(0u32, 0.0f32); WIDTH];
            let mut nh = 0;
            for (c, &t) in near.iter().enumerate() {
                // An empty slot's inverted box can pass the slab test; its reference can't.
                if t < f32::INFINITY && n.child[c] != EMPTY {
                    // Insertion keeps `hits` sorted by distance, unless any hit will do.
                    let mut k = nh;
                    while !any && k > 0 && hits[k - 1].1 > t {
                        hits[k] = hits[k - 1];
                        k -= 1;
                    }
                    hits[k] = (n.child[c], t);
                    nh += 1;
                }
            }
            if nh > 0 {
                for &h in hits[1..nh].iter().rev() {
                    stack.push(h);
                }
                current = Some(hits[0].0);
            }
        }
    }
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

/// A leaf's shape other than a triangle (triangles come in packets).
#[derive(Clone, Copy, Debug)]
enum Other {
    Sphere { center: Vec3, radius: f32 },
    Box(Aabb),
}

/// Intersects a sphere or a box.
#[inline(always)]
fn intersect_other(other: &Other, ray: &Ray, pre: &RayPre) -> Option<f32> {
    match other {
        Other::Sphere { center, radius } => intersect_sphere(*center, *radius, ray),
        Other::Box(b) => intersect_box(b, ray, pre.inv_d),
    }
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
            if n <= MAX_LEAF && cost >= PACKET_COST && !single {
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
            let packets =
                |n: u32| if single { n as f32 / LANES as f32 } else { n.div_ceil(LANES as u32) as f32 };
            let cost = TRAVERSAL_COST
                + PACKET_COST
                    * (packets(cnt) * acc.half_area() + packets(right_count[i + 1]) * right_area[i + 1])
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
        Geometry::from_prims(prims)
    }

    /// Both leaf layouts: single shapes (small scenes) and full packets.
    #[test]
    fn bvh_finds_the_same_nearest_hit_as_brute_force() {
        for n in [SINGLE_SHAPE_LEAVES / 2, 3000] {
            nearest_hits_match_brute_force(n);
        }
    }

    fn nearest_hits_match_brute_force(n: usize) {
        let geo = random_geometry(n);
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
            let fast = bvh.intersect(&ray);
            assert_eq!(brute.map(|h| h.prim), fast.map(|h| h.prim));
            assert_eq!(brute.is_some(), bvh.occluded(&ray));
        }
    }
}
