//! Traversal of the wide hierarchy by one ray: the closest hit and the any-hit
//! (occlusion) walks, and their builds for each [`super::Isa`].
//!
//! Everything here is `#[inline(always)]` down to the node and triangle tests, and
//! generic over the vector types of a `Kernel`, so that the `#[target_feature]` entry
//! points at the end compile all of it with their instructions: eight lanes for the
//! nodes and two-packet leaves, four for one-packet leaves.

use super::layout::{Bvh, GENERAL, ID_ROW, LEAF, WIDTH, WideNode, intersect_other, triangle_leaf};
use super::ray::Ray;
use super::sah::MAX_DEPTH;
use super::shapes::{Hit, RayPre, triangle_lanes};
use super::simd::{Kernel, Lanes};
use glam::Vec2;
use std::mem::MaybeUninit;

/// The slack on a box's exit distance keeps rays that graze a box edge from slipping
/// through it.
pub(super) const SLACK: f32 = 1.0 + 4.0 * f32::EPSILON;

/// A ray with what the node and triangle tests need.
pub(super) struct TravRay {
    pub(super) ray: Ray,
    org: [f32; 3],
    inv: [f32; 3],
    /// Per axis, the side of the boxes the ray enters by: 0 the smallest corners (a
    /// positive direction), 1 the largest.
    near: [usize; 3],
    pub(super) pre: RayPre,
    /// The origin in the triangle test's axis order (`kx`, `ky`, `kz`).
    pub(super) o: [f32; 3],
}

impl TravRay {
    #[inline(always)]
    pub(super) fn new(ray: &Ray) -> TravRay {
        let pre = RayPre::new(ray);
        let inv = pre.inv_d.to_array();
        let org = ray.o.to_array();
        TravRay {
            ray: *ray,
            org,
            inv,
            near: [
                inv[0].is_sign_negative() as usize,
                inv[1].is_sign_negative() as usize,
                inv[2].is_sign_negative() as usize,
            ],
            o: [org[pre.kx], org[pre.ky], org[pre.kz]],
            pre,
        }
    }
}

/// The ray's origin and inverse direction in every lane, for the node tests, and the
/// rows of the node it enters the boxes by and leaves them by, per axis.
struct NodeRay<W> {
    org: [W; 3],
    inv: [W; 3],
    /// The inverse direction for the exit planes, made larger in magnitude by the slack
    /// that keeps rays grazing a box edge from slipping through it (Ize 2013).
    inv_far: [W; 3],
    zero: W,
    near: [usize; 3],
    far: [usize; 3],
}

impl<W: Lanes> NodeRay<W> {
    #[inline(always)]
    fn new(k: W::Token, r: &TravRay) -> Self {
        NodeRay {
            org: [W::splat(k, r.org[0]), W::splat(k, r.org[1]), W::splat(k, r.org[2])],
            inv: [W::splat(k, r.inv[0]), W::splat(k, r.inv[1]), W::splat(k, r.inv[2])],
            inv_far: [
                W::splat(k, r.inv[0] * SLACK),
                W::splat(k, r.inv[1] * SLACK),
                W::splat(k, r.inv[2] * SLACK),
            ],
            zero: W::splat(k, 0.0),
            near: [3 * r.near[0], 3 * r.near[1] + 1, 3 * r.near[2] + 2],
            far: [3 * (1 - r.near[0]), 3 * (1 - r.near[1]) + 1, 3 * (1 - r.near[2]) + 2],
        }
    }
}

/// The distances to row `row` of the node's planes, along axis `i % 3`, entry planes
/// for `i < 3` and exit planes (with the slack) above.
#[inline(always)]
fn plane<W: Lanes>(k: W::Token, n: &WideNode, nr: &NodeRay<W>, i: usize, row: usize) -> W {
    let inv = if i < 3 { nr.inv[i] } else { nr.inv_far[i - 3] };
    W::load(k, &n.planes[row]).sub(nr.org[i % 3]).mul(inv)
}

/// Distance at which the ray enters each child's box, and the children it enters
/// before `t_max` as bits. The planes it enters by are chosen by the signs of its
/// direction, so that each axis costs two subtractions, two products, one minimum and
/// one maximum for all eight children; the three axes are combined pairwise.
#[inline(always)]
fn node_test<W: Lanes>(k: W::Token, n: &WideNode, nr: &NodeRay<W>, t_max: W) -> (W, u32) {
    let (nx, ny, nz) =
        (plane(k, n, nr, 0, nr.near[0]), plane(k, n, nr, 1, nr.near[1]), plane(k, n, nr, 2, nr.near[2]));
    let (fx, fy, fz) =
        (plane(k, n, nr, 3, nr.far[0]), plane(k, n, nr, 4, nr.far[1]), plane(k, n, nr, 5, nr.far[2]));
    // `maxps` and `minps`: a NaN (ray in a slab plane with a zero direction component)
    // gives the other operand, and the box counts as hit on that axis.
    let near = nx.max(ny).max(nz.max(nr.zero));
    let far = fx.min(fy).min(fz.min(t_max));
    (near, near.le(far).bits())
}

/// The traversal stack: a ring of `N` entries on the machine stack, never cleared.
/// A node leaves at most `WIDTH - 1` children pending, so a tree of depth `D` needs at
/// most `(WIDTH - 1) D + 1` entries; [`closest`] and [`occluded`] pick `N` from the
/// tree's depth, and the ring's wrap-around only keeps every index in bounds.
pub(super) struct Stack<T: Copy, const N: usize> {
    items: [MaybeUninit<T>; N],
    len: usize,
}

/// Entries for trees of any depth the build makes (at most `MAX_DEPTH + 1` levels).
const DEEP: usize = 1024;
/// Entries for the trees of almost every scene (2 KiB: below a page, so that the
/// stack frame needs no probing).
pub(super) const SHALLOW: usize = 256;
const _: () = assert!((WIDTH - 1) * (MAX_DEPTH + 1) < DEEP);

impl<T: Copy, const N: usize> Stack<T, N> {
    #[inline(always)]
    pub(super) fn new() -> Self {
        Stack { items: [const { MaybeUninit::uninit() }; N], len: 0 }
    }

    #[inline(always)]
    fn push(&mut self, v: T) {
        self.items[self.len % N] = MaybeUninit::new(v);
        self.len += 1;
    }

    #[inline(always)]
    fn get(&self, i: usize) -> T {
        // SAFETY: entry `i % N` was written by the push that made `len` pass `i`
        // (callers read below `len`), and entries are never de-initialized.
        unsafe { self.items[i % N].assume_init() }
    }

    #[inline(always)]
    pub(super) fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        Some(self.get(self.len))
    }
}

impl<const N: usize> Stack<(u32, f32), N> {
    /// Pushes `(child, t)` into the entries from `base` up, which are kept sorted with
    /// the nearest on top (equal distances in push order, the first on top).
    #[inline(always)]
    fn insert_sorted(&mut self, base: usize, child: u32, t: f32) {
        let mut j = self.len;
        while j > base && self.get(j - 1).1 < t {
            self.items[j % N] = MaybeUninit::new(self.get(j - 1));
            j -= 1;
        }
        self.items[j % N] = MaybeUninit::new((child, t));
        self.len += 1;
    }
}

/// Asks for the memory of child `c` ahead of its visit: a node's four cache lines, or
/// the first four of a leaf.
#[inline(always)]
fn prefetch(bvh: &Bvh, c: u32) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = if c & LEAF == 0 {
            bvh.wide.as_ptr().wrapping_add(c as usize) as *const i8
        } else {
            bvh.floats().as_ptr().wrapping_add(8 * triangle_leaf(c).0) as *const i8
        };
        // SAFETY: prefetches of any address are harmless (SSE is part of every x86-64);
        // a general leaf's index read as a block's only wastes them.
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>(p);
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64));
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(128));
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(192));
        }
    }
}

/// The child to visit next of a node whose entered children are `mask`, the nearest;
/// the others go onto the stack, farthest deepest. None when it enters none.
#[inline(always)]
pub(super) fn nearest_first<const N: usize>(
    bvh: &Bvh,
    n: &WideNode,
    near: &[f32; WIDTH],
    mask: u32,
    stack: &mut Stack<(u32, f32), N>,
) -> Option<u32> {
    if mask == 0 {
        return None;
    }
    let a = mask.trailing_zeros() as usize;
    let rest = mask & (mask - 1);
    if rest == 0 {
        return Some(n.child[a]);
    }
    let b = rest.trailing_zeros() as usize;
    if rest & (rest - 1) == 0 {
        let (first, second) = if near[b] < near[a] { (b, a) } else { (a, b) };
        prefetch(bvh, n.child[second]);
        stack.push((n.child[second], near[second]));
        return Some(n.child[first]);
    }
    // Three or more (rare): sorted onto the stack, then the nearest off it again.
    let base = stack.len;
    let mut m = mask;
    while m != 0 {
        let i = m.trailing_zeros() as usize;
        m &= m - 1;
        prefetch(bvh, n.child[i]);
        stack.insert_sorted(base, n.child[i], near[i]);
    }
    stack.pop().map(|(c, _)| c)
}

/// The child to visit next of a node whose entered children are `mask`, for a ray
/// that any hit ends: the first in slot order, the others onto the stack. Whether a ray
/// is blocked does not depend on the order, and sorting by distance costs more than it
/// saves there (shadow rays of cornell-mesh and objects, 3-5% faster).
#[inline(always)]
fn any_first<const N: usize>(n: &WideNode, mask: u32, stack: &mut Stack<u32, N>) -> Option<u32> {
    if mask == 0 {
        return None;
    }
    let mut rest = mask & (mask - 1);
    while rest != 0 {
        stack.push(n.child[rest.trailing_zeros() as usize]);
        rest &= rest - 1;
    }
    Some(n.child[mask.trailing_zeros() as usize])
}

/// The nearest hit so far: distance, primitive number, and the barycentric numerators
/// and determinant (divided once, at the end).
#[derive(Clone, Copy, Debug)]
pub(super) struct Best {
    pub(super) t: f32,
    pub(super) id: u32,
    pub(super) v: f32,
    pub(super) w: f32,
    pub(super) det: f32,
    pub(super) found: bool,
}

impl Best {
    /// No hit yet, along a ray that ends at `t_max`.
    #[inline(always)]
    pub(super) fn none(t_max: f32) -> Best {
        Best { t: t_max, id: 0, v: 0.0, w: 0.0, det: 1.0, found: false }
    }

    /// Takes a hit at `t <= self.t` if it is nearer, or as near with a lower number.
    #[inline(always)]
    fn offer(&mut self, t: f32, id: u32, v: f32, w: f32, det: f32) {
        if t < self.t || id < self.id {
            *self = Best { t, id, v, w, det, found: true };
        }
    }

    #[inline(always)]
    pub(super) fn hit(&self, bvh: &Bvh) -> Option<Hit> {
        self.found.then(|| {
            let (prim, tri) = bvh.decode(self.id);
            Hit { t: self.t, prim, tri, b: Vec2::new(self.v / self.det, self.w / self.det) }
        })
    }
}

/// The watertight test of the ray against lanes `lane..lane + V::N` of the leaf of
/// `stride` lanes at block `at`.
#[inline(always)]
fn packet_test<V: Lanes, const CLOSED: bool>(
    k: V::Token,
    bvh: &Bvh,
    (at, stride, lane): (usize, usize, usize),
    r: &TravRay,
    t_max: f32,
) -> super::shapes::LaneHits<V> {
    let leaf = &bvh.floats()[8 * at..8 * at + 10 * stride];
    triangle_lanes::<V, CLOSED>(k, leaf, stride, lane, &r.pre, r.o, t_max)
}

/// Offers the hits of lanes `lane..lane + V::N` of the leaf of `stride` lanes at block
/// `at` to `best`.
#[inline(always)]
fn packet_closest<V: Lanes>(
    k: V::Token,
    bvh: &Bvh,
    leaf: (usize, usize, usize),
    r: &TravRay,
    best: &mut Best,
) {
    let h = packet_test::<V, true>(k, bvh, leaf, r, best.t);
    if h.mask == 0 {
        return;
    }
    // The nearest lane; of equal ones, the lowest primitive number.
    let m = h.t.hmin();
    let eq = h.t.eq(V::splat(k, m)).bits() & h.mask;
    let (at, stride, first) = leaf;
    let ids = &bvh.floats()[8 * at + ID_ROW * stride + first..][..V::N];
    let mut lane = eq.trailing_zeros() as usize;
    let mut id = ids[lane].to_bits();
    let mut rest = eq & (eq - 1);
    while rest != 0 {
        let i = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        if ids[i].to_bits() < id {
            (lane, id) = (i, ids[i].to_bits());
        }
    }
    let (v, w, det) = (h.v.to_array(), h.w.to_array(), h.det.to_array());
    best.offer(m, id, v[lane], w[lane], det[lane]);
}

/// Offers the hits of leaf `word` to `best`: a leaf of `k` packets in eight lanes at a
/// time, and four for an odd last packet.
#[inline(always)]
pub(super) fn leaf_closest<K: Kernel>(k: K, bvh: &Bvh, word: u32, r: &TravRay, best: &mut Best) {
    if word & GENERAL == 0 {
        let (at, packets) = triangle_leaf(word);
        let stride = 4 * packets;
        let mut lane = 0;
        while lane + 8 <= stride {
            packet_closest::<K::W>(k.w(), bvh, (at, stride, lane), r, best);
            lane += 8;
        }
        if lane < stride {
            packet_closest::<K::Q>(k.q(), bvh, (at, stride, lane), r, best);
        }
        return;
    }
    let leaf = bvh.leaves[(word & !(LEAF | GENERAL)) as usize];
    for p in 0..leaf.packet_count as usize {
        packet_closest::<K::Q>(k.q(), bvh, (leaf.packets as usize + 5 * p, 4, 0), r, best);
    }
    for i in leaf.others as usize..(leaf.others + leaf.other_count) as usize {
        // Hits as far as the best one count too, for the tie to go to the lower number.
        let ray = Ray { t_max: best.t.next_up(), ..r.ray };
        if let Some(t) = intersect_other(&bvh.others[i], &ray, &r.pre) {
            best.offer(t, bvh.other_ids[i], 0.0, 0.0, 1.0);
        }
    }
}

/// Whether leaf `word` holds a shape the ray hits before its `t_max`.
#[inline(always)]
pub(super) fn leaf_any<K: Kernel>(k: K, bvh: &Bvh, word: u32, r: &TravRay) -> bool {
    let t_max = r.ray.t_max;
    if word & GENERAL == 0 {
        let (at, packets) = triangle_leaf(word);
        let stride = 4 * packets;
        let mut lane = 0;
        while lane + 8 <= stride {
            if packet_test::<K::W, false>(k.w(), bvh, (at, stride, lane), r, t_max).mask != 0 {
                return true;
            }
            lane += 8;
        }
        return lane < stride
            && packet_test::<K::Q, false>(k.q(), bvh, (at, stride, lane), r, t_max).mask != 0;
    }
    let leaf = bvh.leaves[(word & !(LEAF | GENERAL)) as usize];
    for p in 0..leaf.packet_count as usize {
        if packet_test::<K::Q, false>(k.q(), bvh, (leaf.packets as usize + 5 * p, 4, 0), r, t_max).mask != 0 {
            return true;
        }
    }
    bvh.others[leaf.others as usize..(leaf.others + leaf.other_count) as usize]
        .iter()
        .any(|o| intersect_other(o, &r.ray, &r.pre).is_some())
}

/// The closest hit, with a stack of `N` entries.
#[inline(always)]
pub(super) fn closest_with<K: Kernel, const N: usize>(k: K, bvh: &Bvh, ray: &Ray) -> Option<Hit> {
    if bvh.wide.is_empty() {
        return None;
    }
    let mut best = Best::none(ray.t_max);
    closest_from::<K, N>(k, bvh, &TravRay::new(ray), 0, &mut best);
    best.hit(bvh)
}

/// Offers every hit of the ray in the subtree of `start` (a node or a leaf) to `best`,
/// with a stack of `N` entries.
#[inline(always)]
pub(super) fn closest_from<K: Kernel, const N: usize>(
    k: K,
    bvh: &Bvh,
    r: &TravRay,
    start: u32,
    best: &mut Best,
) {
    let nr = NodeRay::<K::W>::new(k.w(), r);
    let mut stack = Stack::<(u32, f32), N>::new();
    let mut cur = start;
    loop {
        if cur & LEAF == 0 {
            let n = &bvh.wide[cur as usize];
            let (near, mask) = node_test(k.w(), n, &nr, K::W::splat(k.w(), best.t * SLACK));
            if let Some(next) = nearest_first(bvh, n, &near.to_array(), mask, &mut stack) {
                cur = next;
                continue;
            }
        } else {
            leaf_closest(k, bvh, cur, r, best);
        }
        cur = loop {
            let Some((c, t)) = stack.pop() else { return };
            // Children as near as the best hit may hold an equal one of lower number
            // (with the slack of `node_test`, which let them in: a box's entry distance
            // may round above that of a hit on its face).
            if t <= best.t * SLACK {
                break c;
            }
        };
    }
}

/// Whether anything blocks the ray, with a stack of `N` entries. Any hit ends the
/// walk; children are still visited nearest first, which finds the hit sooner.
#[inline(always)]
fn occluded_with<K: Kernel, const N: usize>(k: K, bvh: &Bvh, ray: &Ray) -> bool {
    !bvh.wide.is_empty() && occluded_from::<K, N>(k, bvh, &TravRay::new(ray), 0)
}

/// Whether anything in the subtree of `start` blocks the ray, with a stack of `N`
/// entries.
#[inline(always)]
pub(super) fn occluded_from<K: Kernel, const N: usize>(k: K, bvh: &Bvh, r: &TravRay, start: u32) -> bool {
    let nr = NodeRay::<K::W>::new(k.w(), r);
    let t_max = K::W::splat(k.w(), r.ray.t_max * SLACK);
    let mut stack = Stack::<u32, N>::new();
    let mut cur = start;
    loop {
        if cur & LEAF == 0 {
            let n = &bvh.wide[cur as usize];
            let (_, mask) = node_test(k.w(), n, &nr, t_max);
            if let Some(next) = any_first(n, mask, &mut stack) {
                cur = next;
                continue;
            }
        } else if leaf_any(k, bvh, cur, r) {
            return true;
        }
        match stack.pop() {
            Some(c) => cur = c,
            None => return false,
        }
    }
}

/// Whether the tree is shallow enough for the smaller stack.
#[inline(always)]
pub(super) fn shallow(bvh: &Bvh) -> bool {
    (bvh.depth as usize) * (WIDTH - 1) < SHALLOW
}

/// The closest hit along `ray` (see [`Bvh::intersect`]), with the vectors of `k`.
#[cfg(test)]
fn closest<K: Kernel>(k: K, bvh: &Bvh, ray: &Ray) -> Option<Hit> {
    if shallow(bvh) { closest_with::<K, SHALLOW>(k, bvh, ray) } else { closest_with::<K, DEEP>(k, bvh, ray) }
}

/// Whether anything blocks `ray` (see [`Bvh::occluded`]), with the vectors of `k`.
#[cfg(test)]
fn occluded<K: Kernel>(k: K, bvh: &Bvh, ray: &Ray) -> bool {
    if shallow(bvh) {
        occluded_with::<K, SHALLOW>(k, bvh, ray)
    } else {
        occluded_with::<K, DEEP>(k, bvh, ray)
    }
}

/// The target's baseline vectors: SSE2 on x86-64, arrays elsewhere.
#[cfg(target_arch = "x86_64")]
pub(super) const BASELINE: super::simd::SseKernel = super::simd::SseKernel;
#[cfg(not(target_arch = "x86_64"))]
pub(super) const BASELINE: super::simd::PlainKernel = super::simd::PlainKernel;

/// The closest hit with the baseline vectors. Deep trees, which need the larger stack,
/// take a call of their own, so that the common case keeps a small stack frame.
#[inline(always)]
pub(super) fn closest_baseline(bvh: &Bvh, ray: &Ray) -> Option<Hit> {
    if shallow(bvh) {
        closest_with::<_, SHALLOW>(BASELINE, bvh, ray)
    } else {
        closest_baseline_deep(bvh, ray)
    }
}

#[inline(never)]
fn closest_baseline_deep(bvh: &Bvh, ray: &Ray) -> Option<Hit> {
    closest_with::<_, DEEP>(BASELINE, bvh, ray)
}

/// Whether anything blocks the ray, with the baseline vectors (deep trees as above).
#[inline(always)]
pub(super) fn occluded_baseline(bvh: &Bvh, ray: &Ray) -> bool {
    if shallow(bvh) {
        occluded_with::<_, SHALLOW>(BASELINE, bvh, ray)
    } else {
        occluded_baseline_deep(bvh, ray)
    }
}

#[inline(never)]
fn occluded_baseline_deep(bvh: &Bvh, ray: &Ray) -> bool {
    occluded_with::<_, DEEP>(BASELINE, bvh, ray)
}

/// Entry points that compile the walks above with the given target features and AVX
/// vectors, each with a second function for deep trees.
macro_rules! avx_kernels {
    ($closest:ident, $closest_deep:ident, $occluded:ident, $occluded_deep:ident, $features:literal) => {
        /// The closest hit, compiled with these target features.
        ///
        /// # Safety
        /// The machine must run them.
        #[target_feature(enable = $features)]
        pub(super) unsafe fn $closest(bvh: &Bvh, ray: &Ray) -> Option<Hit> {
            // SAFETY: the caller checked that the machine runs AVX2.
            let k = super::simd::AvxKernel(unsafe { super::simd::Avx::new() });
            if shallow(bvh) { closest_with::<_, SHALLOW>(k, bvh, ray) } else { $closest_deep(bvh, ray) }
        }

        #[target_feature(enable = $features)]
        #[inline(never)]
        fn $closest_deep(bvh: &Bvh, ray: &Ray) -> Option<Hit> {
            // SAFETY: only called from the entry above.
            closest_with::<_, DEEP>(super::simd::AvxKernel(unsafe { super::simd::Avx::new() }), bvh, ray)
        }

        /// Whether anything blocks the ray, compiled with these target features.
        ///
        /// # Safety
        /// The machine must run them.
        #[target_feature(enable = $features)]
        pub(super) unsafe fn $occluded(bvh: &Bvh, ray: &Ray) -> bool {
            // SAFETY: as above.
            let k = super::simd::AvxKernel(unsafe { super::simd::Avx::new() });
            if shallow(bvh) { occluded_with::<_, SHALLOW>(k, bvh, ray) } else { $occluded_deep(bvh, ray) }
        }

        #[target_feature(enable = $features)]
        #[inline(never)]
        fn $occluded_deep(bvh: &Bvh, ray: &Ray) -> bool {
            // SAFETY: only called from the entry above.
            occluded_with::<_, DEEP>(super::simd::AvxKernel(unsafe { super::simd::Avx::new() }), bvh, ray)
        }
    };
}

#[cfg(target_arch = "x86_64")]
avx_kernels!(
    closest_avx2,
    closest_deep_avx2,
    occluded_avx2,
    occluded_deep_avx2,
    "avx2,fma,bmi1,bmi2,lzcnt,popcnt"
);
#[cfg(target_arch = "x86_64")]
avx_kernels!(
    closest_avx512,
    closest_deep_avx512,
    occluded_avx512,
    occluded_deep_avx512,
    "avx2,fma,bmi1,bmi2,lzcnt,popcnt,avx512f,avx512vl,avx512bw,avx512dq,avx512cd"
);

#[cfg(test)]
mod tests {
    use super::super::bvh::tests::{bits, mixed_geometry, random_geometry, rays, stream};
    use super::super::isa::Isa;
    use super::super::shapes::intersect_triangle;
    use super::super::simd::{Arr, Plain, PlainKernel};
    use super::*;
    use glam::Vec3;

    /// Every build of the kernels this machine runs, and the plain arrays of other
    /// targets, find the same hits as the baseline, bit for bit.
    #[test]
    fn every_instruction_set_finds_the_same_hits() {
        let isas = Isa::available();
        assert!(isas.contains(&Isa::Baseline));
        for geo in [random_geometry(90), random_geometry(5000), mixed_geometry()] {
            let bvh = Bvh::build(&geo);
            let builds: Vec<Bvh> = isas.iter().map(|&i| bvh.clone().with_isa(i)).collect();
            let mut hits = 0;
            for ray in rays(&geo, 3000, 31) {
                let want = bits(bvh.clone().with_isa(Isa::Baseline).intersect(&ray));
                let blocked = want.is_some();
                for b in &builds {
                    assert_eq!(bits(b.intersect(&ray)), want, "{:?} {ray:?}", b.isa());
                    assert_eq!(b.occluded(&ray), blocked, "{:?} {ray:?}", b.isa());
                }
                assert_eq!(bits(closest(PlainKernel, &bvh, &ray)), want, "plain {ray:?}");
                assert_eq!(occluded(PlainKernel, &bvh, &ray), blocked, "plain {ray:?}");
                hits += blocked as usize;
            }
            assert!(hits > 300, "{hits}");
        }
    }

    /// Lane by lane, the packet test gives the scalar test's distance and barycentric
    /// numerators, in every vector implementation.
    #[test]
    fn triangle_lanes_match_the_scalar_test() {
        let mut rnd = stream(3);
        let mut p3 = || Vec3::new(rnd(), rnd(), rnd()) * 2.0 - 1.0;
        let mut hits = 0;
        for _ in 0..3000 {
            // Eight triangles, the last two unused (NaN).
            let tris: Vec<[Vec3; 3]> = (0..6).map(|_| [p3(), p3(), p3()]).collect();
            let mut rows = [[f32::NAN; 8]; 9];
            for (lane, t) in tris.iter().enumerate() {
                for c in 0..3 {
                    for a in 0..3 {
                        rows[3 * c + a][lane] = t[c][a];
                    }
                }
            }
            let o = p3() * 2.0;
            let ray = Ray::new(o, (p3() - o).normalize_or(Vec3::X));
            let pre = RayPre::new(&ray);
            let r = TravRay::new(&ray);
            let flat8: Vec<f32> = rows.iter().flatten().copied().collect();
            let flat4: Vec<f32> = rows.iter().flat_map(|r| r[..4].iter().copied()).collect();
            let t_max = if hits % 2 == 0 { f32::INFINITY } else { 2.0 };
            let want: Vec<Option<u32>> = tris
                .iter()
                .map(|t| intersect_triangle(t, &Ray { t_max, ..ray }, &pre).map(|h| h.0.to_bits()))
                .collect();
            let check = |t: [f32; 8], mask: u32, n: usize| {
                for (lane, t) in t.iter().enumerate().take(n) {
                    let got = (mask >> lane & 1 != 0).then(|| t.to_bits());
                    assert_eq!(got, want.get(lane).copied().flatten(), "lane {lane} of {n}");
                }
            };
            let h = triangle_lanes::<Arr<8>, false>(Plain, &flat8, 8, 0, &pre, r.o, t_max);
            check(h.t.to_array(), h.mask, 8);
            let h = triangle_lanes::<Arr<4>, false>(Plain, &flat4, 4, 0, &pre, r.o, t_max);
            check(h.t.to_array(), h.mask, 4);
            #[cfg(target_arch = "x86_64")]
            {
                use super::super::simd::{Avx, Avx8, Sse, Sse4, Sse8};
                let h = triangle_lanes::<Sse4, false>(Sse, &flat4, 4, 0, &pre, r.o, t_max);
                check(h.t.to_array(), h.mask, 4);
                let h = triangle_lanes::<Sse8, false>(Sse, &flat8, 8, 0, &pre, r.o, t_max);
                check(h.t.to_array(), h.mask, 8);
                if Isa::Avx2.is_available() {
                    // SAFETY: checked just above.
                    let k = unsafe { Avx::new() };
                    let h = triangle_lanes::<Avx8, false>(k, &flat8, 8, 0, &pre, r.o, t_max);
                    check(h.t.to_array(), h.mask, 8);
                }
            }
            hits += want.iter().filter(|w| w.is_some()).count();
        }
        assert!(hits > 500, "only {hits} hits: the test shows little");
    }
}
