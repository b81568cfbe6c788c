//! Closest and any hits of up to sixteen rays at once, as a packet that falls back to
//! single rays (the hybrid traversal of Embree and of Benthin et al. 2012).
//!
//! The packet walks the tree together: at each node every ray is tested against every
//! child box side by side (the rays in the lanes of one sixteen-lane vector, one child
//! at a time, with the operations of [`super::traverse`]'s test of one ray, so that
//! each ray enters the boxes it would enter alone). A child is visited when some ray
//! enters it, nearest first by the least of their entry distances, and each ray keeps
//! its own entry distance on the stack, so that a ray whose best hit is nearer than a
//! box skips it. Triangle leaves are tested with the rays in the lanes, a triangle at a
//! time (the rays grouped by the axis order of their triangle test). Once no more than
//! [`SWITCH`] rays are left in a subtree, each of them walks the rest of it alone.
//!
//! Rays that leave from nearly one point, or go toward one (the samples of one pixel:
//! camera rays; shadow rays toward a light), share most of their nodes, and the packet
//! visits each node once for all of them. Each ray's hit is the least distance over
//! the triangles it was tested against, ties to the lowest primitive number, which is
//! what the single-ray walk finds: the same bits.

// Loops over children and lanes index several arrays by the same number.
#![allow(clippy::needless_range_loop)]
use super::layout::{Bvh, EMPTY, GENERAL, ID_ROW, LEAF, WIDTH, triangle_leaf};
use super::ray::Ray;
use super::shapes::{Hit, watertight};
use super::simd::{Kernel, Lanes};
use super::traverse::{
    Best, SHALLOW, SLACK, TravRay, closest_from, leaf_any, leaf_closest, occluded_from, shallow,
};
use std::mem::MaybeUninit;

/// Rays of a packet, at most.
pub const PACKET_RAYS: usize = 16;
/// A subtree entered by at most this many of the packet's rays is walked by each of
/// them alone.
const SWITCH: u32 = 3;

type F = [f32; PACKET_RAYS];

/// `$body` for each lane `$l` of `$bits`, lowest first. (A loop, not a function taking
/// a closure: closures are compiled without the kernels' target features, and the
/// vector operations inside would become calls.)
macro_rules! each {
    ($bits:expr, |$l:ident| $body:expr) => {{
        let mut bits: u32 = $bits;
        while bits != 0 {
            let $l = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            $body;
        }
    }};
}

/// The values of `a` as a sixteen-lane vector.
#[inline(always)]
fn vec<X: Lanes>(k: X::Token, a: &F) -> X {
    X::load(k, a)
}

/// Three rows of values as vectors.
#[inline(always)]
fn vecs<X: Lanes>(k: X::Token, a: &[F; 3]) -> [X; 3] {
    [vec(k, &a[0]), vec(k, &a[1]), vec(k, &a[2])]
}

/// The lanes of `x` as values.
#[inline(always)]
fn arr<X: Lanes>(x: X) -> F {
    let mut a = [0.0; PACKET_RAYS];
    x.store(&mut a);
    a
}

/// The vector mask of bits `m`, lane `l` set where bit `l` is.
#[inline(always)]
fn mask_of<X: Lanes>(k: X::Token, m: u32) -> X {
    let mut lanes = [0.0f32; PACKET_RAYS];
    for (l, x) in lanes.iter_mut().enumerate() {
        *x = f32::from_bits(if m >> l & 1 != 0 { u32::MAX } else { 0 });
    }
    X::load(k, &lanes)
}

/// The packet's rays, lane by lane, as the node and leaf tests need them.
struct Packet<X> {
    /// Lanes that hold a ray.
    live: u32,
    org: [X; 3],
    inv: [X; 3],
    /// The inverse direction made larger by the slack, for exit planes.
    inv_far: [X; 3],
    /// Per axis, all-ones lanes where the direction is negative (the ray enters a box
    /// by its largest plane).
    neg: [X; 3],
    /// Per axis, whether every ray's direction has the same sign (and whether it is
    /// negative): then the planes are chosen once for all.
    agree: [Option<bool>; 3],
    /// Each lane's origin and shear in its triangle test's axis order (`kx`, `ky`,
    /// `kz`), for the leaves tested with the rays in the lanes.
    o_k: [X; 3],
    s_k: [X; 3],
    /// The lanes by their triangle test's axis order, and those orders: six of them
    /// (`kz`, and the order of the other two, which depends on its sign).
    by_axes: [(u32, [usize; 3]); 6],
    /// Each lane's ray as the single-ray tests take it.
    trav: [TravRay; PACKET_RAYS],
}

impl<X: Lanes> Packet<X> {
    #[inline(always)]
    fn new(k: X::Token, rays: &[Ray; PACKET_RAYS], live: u32) -> Self {
        // Empty lanes copy a live ray, so that every lane holds numbers.
        let first = live.trailing_zeros() as usize % PACKET_RAYS;
        let trav: [TravRay; PACKET_RAYS] =
            std::array::from_fn(|l| TravRay::new(&rays[if live >> l & 1 != 0 { l } else { first }]));
        let mut rows = [[[0.0f32; PACKET_RAYS]; 3]; 6];
        let mut by_axes = [(0u32, [0usize; 3]); 6];
        let mut agree = [None; 3];
        for a in 0..3 {
            let mut negatives = 0u32;
            for l in 0..PACKET_RAYS {
                let t = &trav[l];
                let inv = t.pre.inv_d[a];
                let negative = inv.is_sign_negative();
                rows[0][a][l] = t.ray.o[a];
                rows[1][a][l] = inv;
                rows[2][a][l] = inv * SLACK;
                rows[3][a][l] = f32::from_bits(if negative { u32::MAX } else { 0 });
                rows[4][a][l] = t.o[a];
                rows[5][a][l] = t.pre.s[a];
                negatives |= (negative as u32) << l;
            }
            agree[a] = match negatives & live {
                0 => Some(false),
                n if n == live => Some(true),
                _ => None,
            };
        }
        for (l, t) in trav.iter().enumerate() {
            let group = 2 * t.pre.kz + usize::from(t.pre.kx != [1, 2, 0][t.pre.kz]);
            by_axes[group].0 |= (live >> l & 1) << l;
            by_axes[group].1 = [t.pre.kx, t.pre.ky, t.pre.kz];
        }
        Packet {
            live,
            org: vecs(k, &rows[0]),
            inv: vecs(k, &rows[1]),
            inv_far: vecs(k, &rows[2]),
            neg: vecs(k, &rows[3]),
            agree,
            o_k: vecs(k, &rows[4]),
            s_k: vecs(k, &rows[5]),
            by_axes,
            trav,
        }
    }

    /// Every ray's entry distance into child `c` of a node with box planes `planes`
    /// (+infinity for the rays that miss it or enter it beyond their `t_max`), and
    /// those rays as bits: the operations of `traverse::node_test`, ray by ray.
    #[inline(always)]
    fn child_test(&self, k: X::Token, planes: &[[f32; WIDTH]; 6], c: usize, t_max: X) -> (X, u32) {
        let zero = X::splat(k, 0.0);
        let mut near_t = [zero; 3];
        let mut far_t = [zero; 3];
        for a in 0..3 {
            let (lo, hi) = (X::splat(k, planes[a][c]), X::splat(k, planes[3 + a][c]));
            let (near_p, far_p) = match self.agree[a] {
                Some(true) => (hi, lo),
                Some(false) => (lo, hi),
                None => (self.neg[a].select(hi, lo), self.neg[a].select(lo, hi)),
            };
            near_t[a] = near_p.sub(self.org[a]).mul(self.inv[a]);
            far_t[a] = far_p.sub(self.org[a]).mul(self.inv_far[a]);
        }
        // As `traverse::node_test`: a NaN gives the other operand of max and min.
        let near = near_t[0].max(near_t[1]).max(near_t[2].max(zero));
        let far = far_t[0].min(far_t[1]).min(far_t[2].min(t_max));
        let hit = near.le(far);
        (hit.select(near, X::splat(k, f32::INFINITY)), hit.bits())
    }
}

/// A subtree some rays of the packet enter, with their entry distances.
#[derive(Clone, Copy)]
struct Entry {
    word: u32,
    entry: F,
}

/// The packet's stack: a ring of entries, never cleared (as `traverse::Stack`; a tree
/// that [`shallow`] accepts leaves fewer entries pending than it holds).
struct Stack {
    items: [MaybeUninit<Entry>; SHALLOW],
    len: usize,
}

impl Stack {
    #[inline(always)]
    fn push(&mut self, e: Entry) {
        self.items[self.len % SHALLOW] = MaybeUninit::new(e);
        self.len += 1;
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<Entry> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: the entry below `len` was written by the push that passed it.
        Some(unsafe { self.items[self.len % SHALLOW].assume_init() })
    }
}

/// What the walk does with the rays: closest hits or any hits.
trait Query<X: Lanes> {
    /// Per lane, the distance beyond which it needs nothing (its best hit, or its end).
    fn t_max(&self) -> X;
    /// Lanes still looking.
    fn open(&self) -> u32;
    /// Whether children are visited nearest first.
    const ORDERED: bool;
    /// Lane `l` walks the subtree `word` alone.
    fn alone(&mut self, l: usize, p: &Packet<X>, word: u32);
    /// Lane `l` is tested against leaf `word`.
    fn leaf(&mut self, l: usize, p: &Packet<X>, word: u32);
    /// The lanes of `rays` (all of one axis order, `axes`) are tested against the
    /// triangle leaf `word` side by side, a triangle at a time.
    fn packet_leaf(&mut self, p: &Packet<X>, word: u32, rays: u32, axes: [usize; 3]);
}

/// The corners of lane `t` of a triangle leaf of `stride` lanes (its values `leaf`), in
/// the axis order `axes`, in every lane of a vector.
#[inline(always)]
fn corners<X: Lanes>(k: X::Token, leaf: &[f32], stride: usize, t: usize, axes: [usize; 3]) -> [[X; 3]; 3] {
    let mut p = [[X::splat(k, 0.0); 3]; 3];
    for (c, corner) in p.iter_mut().enumerate() {
        for (i, x) in corner.iter_mut().enumerate() {
            *x = X::splat(k, leaf[stride * (3 * c + axes[i]) + t]);
        }
    }
    p
}

/// The values of triangle leaf `word` (one without a record) and its lanes.
#[inline(always)]
fn triangles(bvh: &Bvh, word: u32) -> (&[f32], usize) {
    let (at, packets) = triangle_leaf(word);
    let stride = 4 * packets;
    (&bvh.floats()[8 * at..8 * at + 10 * stride], stride)
}

/// Each lane's nearest hit so far, lane by lane (as `traverse::Best`; primitive
/// numbers as the bits of `f32` lanes, `found` as all-ones lanes).
struct Closest<'b, K> {
    k: K,
    bvh: &'b Bvh,
    t: F,
    id: F,
    v: F,
    w: F,
    det: F,
    found: F,
}

impl<K: Kernel> Closest<'_, K> {
    #[inline(always)]
    fn get(&self, l: usize) -> Best {
        let (t, id, v, w, det) = (self.t[l], self.id[l].to_bits(), self.v[l], self.w[l], self.det[l]);
        Best { t, id, v, w, det, found: self.found[l].to_bits() != 0 }
    }

    #[inline(always)]
    fn set(&mut self, l: usize, b: Best) {
        (self.t[l], self.id[l], self.v[l], self.w[l], self.det[l]) =
            (b.t, f32::from_bits(b.id), b.v, b.w, b.det);
        self.found[l] = f32::from_bits(if b.found { u32::MAX } else { 0 });
    }
}

impl<K: Kernel> Query<K::X> for Closest<'_, K> {
    const ORDERED: bool = true;
    #[inline(always)]
    fn t_max(&self) -> K::X {
        vec(self.k.x(), &self.t)
    }
    #[inline(always)]
    fn open(&self) -> u32 {
        u32::MAX
    }
    #[inline(always)]
    fn alone(&mut self, l: usize, p: &Packet<K::X>, word: u32) {
        let mut b = self.get(l);
        closest_from::<K, SHALLOW>(self.k, self.bvh, &p.trav[l], word, &mut b);
        self.set(l, b);
    }
    #[inline(always)]
    fn leaf(&mut self, l: usize, p: &Packet<K::X>, word: u32) {
        let mut b = self.get(l);
        leaf_closest(self.k, self.bvh, word, &p.trav[l], &mut b);
        self.set(l, b);
    }
    #[inline(always)]
    fn packet_leaf(&mut self, p: &Packet<K::X>, word: u32, rays: u32, axes: [usize; 3]) {
        let k = self.k.x();
        let (leaf, stride) = triangles(self.bvh, word);
        let (mut t, mut id, mut v) =
            (vec::<K::X>(k, &self.t), vec::<K::X>(k, &self.id), vec::<K::X>(k, &self.v));
        let (mut w, mut det, mut found) =
            (vec::<K::X>(k, &self.w), vec::<K::X>(k, &self.det), vec::<K::X>(k, &self.found));
        for lane in 0..stride {
            let prim = leaf[ID_ROW * stride + lane].to_bits();
            if prim == u32::MAX {
                continue;
            }
            let hits = watertight::<K::X, true>(k, &corners(k, leaf, stride, lane, axes), &p.o_k, &p.s_k, t);
            let hit = hits.mask & rays;
            if hit == 0 {
                continue;
            }
            // Nearer, or as near with a lower number (as `traverse::Best::offer`).
            let mut take = hits.t.lt(t).bits() & hit;
            let tied = hit & !take;
            if tied != 0 {
                let ids = arr(id);
                each!(tied, |r| if prim < ids[r].to_bits() {
                    take |= 1 << r
                });
            }
            let sel = mask_of::<K::X>(k, take);
            t = sel.select(hits.t, t);
            id = sel.select(K::X::splat(k, f32::from_bits(prim)), id);
            v = sel.select(hits.v, v);
            w = sel.select(hits.w, w);
            det = sel.select(hits.det, det);
            found = found.or(sel);
        }
        (self.t, self.id, self.v, self.w, self.det, self.found) =
            (arr(t), arr(id), arr(v), arr(w), arr(det), arr(found));
    }
}

/// Which lanes something blocks.
struct Any<'b, K: Kernel> {
    k: K,
    bvh: &'b Bvh,
    t_max: K::X,
    blocked: u32,
}

impl<K: Kernel> Query<K::X> for Any<'_, K> {
    const ORDERED: bool = false;
    #[inline(always)]
    fn t_max(&self) -> K::X {
        self.t_max
    }
    #[inline(always)]
    fn open(&self) -> u32 {
        !self.blocked
    }
    #[inline(always)]
    fn alone(&mut self, l: usize, p: &Packet<K::X>, word: u32) {
        if occluded_from::<K, SHALLOW>(self.k, self.bvh, &p.trav[l], word) {
            self.blocked |= 1 << l;
        }
    }
    #[inline(always)]
    fn leaf(&mut self, l: usize, p: &Packet<K::X>, word: u32) {
        if leaf_any(self.k, self.bvh, word, &p.trav[l]) {
            self.blocked |= 1 << l;
        }
    }
    #[inline(always)]
    fn packet_leaf(&mut self, p: &Packet<K::X>, word: u32, rays: u32, axes: [usize; 3]) {
        let k = self.k.x();
        let (leaf, stride) = triangles(self.bvh, word);
        let mut open = rays;
        for lane in 0..stride {
            if leaf[ID_ROW * stride + lane].to_bits() == u32::MAX {
                continue;
            }
            let corners = corners(k, leaf, stride, lane, axes);
            let hits = watertight::<K::X, false>(k, &corners, &p.o_k, &p.s_k, self.t_max);
            self.blocked |= hits.mask & open;
            open &= !hits.mask;
            if open == 0 {
                break;
            }
        }
    }
}

/// Walks the tree with the packet `p` for query `q`, with the vectors of `k`.
#[inline(always)]
fn walk<K: Kernel, Q: Query<K::X>>(k: K, bvh: &Bvh, p: &Packet<K::X>, q: &mut Q) {
    let x = k.x();
    let inf = K::X::splat(x, f32::INFINITY);
    let mut stack = Stack { items: [const { MaybeUninit::uninit() }; SHALLOW], len: 0 };
    stack.push(Entry { word: 0, entry: [0.0; PACKET_RAYS] });
    while let Some(Entry { word, entry }) = stack.pop() {
        // The rays still looking whose best hit is not nearer than the box (as near may
        // hold an equal hit of lower number), with the slack the child test let it in by.
        let t_max = q.t_max();
        let limit = t_max.mul(K::X::splat(x, SLACK));
        let active = vec::<K::X>(x, &entry).le(limit).bits() & p.live & q.open();
        if active == 0 {
            continue;
        }
        if active.count_ones() <= SWITCH {
            each!(active, |l| q.alone(l, p, word));
            continue;
        }
        if word & LEAF != 0 {
            if word & GENERAL != 0 {
                each!(active, |l| q.leaf(l, p, word));
                continue;
            }
            // A triangle leaf: the rays side by side, in groups of one axis order.
            for &(lanes, axes) in &p.by_axes {
                let rays = active & lanes;
                if rays != 0 {
                    q.packet_leaf(p, word, rays, axes);
                }
            }
            continue;
        }
        let n = &bvh.wide[word as usize];
        let keep = mask_of::<K::X>(x, active);
        // The children some active ray enters, the nearest last, to be popped first.
        let mut kids = [(0.0f32, 0usize); WIDTH];
        let mut entries = [[0.0f32; PACKET_RAYS]; WIDTH];
        let mut count = 0;
        for c in 0..WIDTH {
            if n.child[c] == EMPTY {
                break;
            }
            let (e, bits) = p.child_test(x, &n.planes, c, limit);
            if bits & active == 0 {
                continue;
            }
            // Inactive rays enter nothing.
            let e = keep.select(e, inf);
            e.store(&mut entries[c]);
            // Insertion by distance, farthest first; equal ones keep slot order, the
            // first of them on top. Any hit will do for occlusion: slot order.
            let key = if Q::ORDERED { e.hmin() } else { -(c as f32) };
            let mut j = count;
            while j > 0 && kids[j - 1].0 < key {
                kids[j] = kids[j - 1];
                j -= 1;
            }
            kids[j] = (key, c);
            count += 1;
        }
        for &(_, c) in &kids[..count] {
            stack.push(Entry { word: n.child[c], entry: entries[c] });
        }
    }
}

/// The closest hits of the rays of `live` (the others get None), as
/// [`Bvh::intersect`] finds them one by one.
#[inline(always)]
pub(super) fn closest16<K: Kernel>(
    k: K,
    bvh: &Bvh,
    rays: &[Ray; PACKET_RAYS],
    live: u32,
) -> [Option<Hit>; PACKET_RAYS] {
    let mut out = [None; PACKET_RAYS];
    if bvh.wide.is_empty() || live == 0 {
        return out;
    }
    if !shallow(bvh) {
        each!(live, |l| out[l] = bvh.intersect(&rays[l]));
        return out;
    }
    let p = Packet::new(k.x(), rays, live);
    let none = Best::none(0.0);
    let mut q = Closest {
        k,
        bvh,
        t: std::array::from_fn(|l| rays[l].t_max),
        id: [f32::from_bits(none.id); PACKET_RAYS],
        v: [none.v; PACKET_RAYS],
        w: [none.w; PACKET_RAYS],
        det: [none.det; PACKET_RAYS],
        found: [0.0; PACKET_RAYS],
    };
    walk(k, bvh, &p, &mut q);
    each!(live, |l| out[l] = q.get(l).hit(bvh));
    out
}

/// Which rays of `live` something blocks before their `t_max`, as bits.
#[inline(always)]
pub(super) fn occluded16<K: Kernel>(k: K, bvh: &Bvh, rays: &[Ray; PACKET_RAYS], live: u32) -> u32 {
    if bvh.wide.is_empty() || live == 0 {
        return 0;
    }
    if !shallow(bvh) {
        let mut out = 0;
        each!(live, |l| out |= (bvh.occluded(&rays[l]) as u32) << l);
        return out;
    }
    let p = Packet::new(k.x(), rays, live);
    let t_max: F = std::array::from_fn(|l| rays[l].t_max);
    let mut q = Any { k, bvh, t_max: vec(k.x(), &t_max), blocked: 0 };
    walk(k, bvh, &p, &mut q);
    q.blocked & live
}

/// [`closest16`] with the baseline vectors.
pub(super) fn closest16_baseline(
    bvh: &Bvh,
    rays: &[Ray; PACKET_RAYS],
    live: u32,
) -> [Option<Hit>; PACKET_RAYS] {
    closest16(super::traverse::BASELINE, bvh, rays, live)
}

/// [`occluded16`] with the baseline vectors.
pub(super) fn occluded16_baseline(bvh: &Bvh, rays: &[Ray; PACKET_RAYS], live: u32) -> u32 {
    occluded16(super::traverse::BASELINE, bvh, rays, live)
}

/// Entry points compiled with the given target features and kernel vectors.
macro_rules! hybrid_kernels {
    ($closest:ident, $occluded:ident, $kernel:expr, $features:literal) => {
        /// [`closest16`] compiled with these target features.
        ///
        /// # Safety
        /// The machine must run them.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        pub(super) unsafe fn $closest(
            bvh: &Bvh,
            rays: &[Ray; PACKET_RAYS],
            live: u32,
        ) -> [Option<Hit>; PACKET_RAYS] {
            // SAFETY: the caller checked that the machine runs these features.
            closest16(unsafe { $kernel }, bvh, rays, live)
        }

        /// [`occluded16`] compiled with these target features.
        ///
        /// # Safety
        /// The machine must run them.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        pub(super) unsafe fn $occluded(bvh: &Bvh, rays: &[Ray; PACKET_RAYS], live: u32) -> u32 {
            // SAFETY: as above.
            occluded16(unsafe { $kernel }, bvh, rays, live)
        }
    };
}

hybrid_kernels!(
    closest16_avx2,
    occluded16_avx2,
    super::simd::AvxKernel(super::simd::Avx::new()),
    "avx2,fma,bmi1,bmi2,lzcnt,popcnt"
);
hybrid_kernels!(
    closest16_avx512,
    occluded16_avx512,
    super::simd::Avx512Kernel(super::simd::Avx::new(), super::simd::Avx512::new()),
    "avx2,fma,bmi1,bmi2,lzcnt,popcnt,avx512f,avx512vl,avx512bw,avx512dq,avx512cd"
);

#[cfg(test)]
mod tests {
    use super::super::bvh::tests::{bits, mixed_geometry, random_geometry, rays};
    use super::super::isa::Isa;
    use super::super::simd::PlainKernel;
    use super::*;
    use glam::Vec3;

    /// Groups of rays from nearly one point in nearby directions (as one pixel's
    /// samples), and groups of unrelated rays, some lanes empty.
    fn groups(geo: &super::super::Geometry) -> Vec<([Ray; PACKET_RAYS], u32)> {
        let loose = rays(geo, PACKET_RAYS * 150, 17);
        let mut out: Vec<([Ray; PACKET_RAYS], u32)> = Vec::new();
        for (g, c) in loose.chunks_exact(PACKET_RAYS).enumerate() {
            let live = match g % 4 {
                0 => u32::MAX >> 16,
                1 => 0x00ff,
                2 => 0x8421,
                _ => 0xfffe,
            };
            out.push((std::array::from_fn(|l| c[l]), live));
            // The same origin, directions spread about the first one's.
            let (o, d) = (c[0].o, c[0].d);
            let spread = [0.002, 0.05, 0.4][g % 3];
            out.push((
                std::array::from_fn(|l| {
                    let j = c[l].d * spread;
                    Ray { o: o + j * 0.01, d: (d + j).normalize_or(Vec3::X), t_max: c[l].t_max }
                }),
                0xffff,
            ));
        }
        out
    }

    /// Every lane finds what the single-ray walk finds, bit for bit, closest and any
    /// hits, in every build of the kernels.
    #[test]
    fn packets_find_the_hits_of_single_rays() {
        for geo in [random_geometry(90), random_geometry(5000), mixed_geometry()] {
            let bvh = Bvh::build(&geo);
            let mut hits = 0;
            for (i, (pk, live)) in groups(&geo).iter().enumerate() {
                let want: Vec<_> = (0..PACKET_RAYS)
                    .map(|l| if live >> l & 1 != 0 { bits(bvh.intersect(&pk[l])) } else { None })
                    .collect();
                let blocked = (0..PACKET_RAYS).filter(|&l| live >> l & 1 != 0 && bvh.occluded(&pk[l]));
                let blocked = blocked.fold(0u32, |b, l| b | 1 << l);
                for isa in Isa::available() {
                    let b = bvh.clone().with_isa(isa);
                    assert_eq!(b.intersect16(pk, *live).map(bits).to_vec(), want, "{isa:?} packet {i}");
                    assert_eq!(b.occluded16(pk, *live), blocked, "{isa:?} packet {i}");
                }
                assert_eq!(closest16(PlainKernel, &bvh, pk, *live).map(bits).to_vec(), want, "plain {i}");
                assert_eq!(occluded16(PlainKernel, &bvh, pk, *live), blocked, "plain {i}");
                hits += want.iter().filter(|h| h.is_some()).count();
            }
            assert!(hits > 1000, "{hits} hits");
        }
    }
}
