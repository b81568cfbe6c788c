//! Closest and any hits of up to sixteen rays at once, as a packet that falls back to
//! single rays (the hybrid traversal of Embree and of Benthin et al. 2012).
//!
//! The packet walks the tree together: at each node every ray is tested against every
//! child box side by side (the rays in the lanes, one child at a time, with the same
//! operations as [`super::traverse`]'s test of one ray, so that each ray enters the
//! boxes it would enter alone). A child is visited when some ray enters it, nearest
//! first by the least of their entry distances, and each ray keeps its own entry
//! distance on the stack, so that a ray whose best hit is nearer than a box skips it.
//! Leaves are tested ray by ray with the single-ray tests. Once no more than
//! [`SWITCH`] rays are left in a subtree, each of them walks the rest of it alone.
//!
//! Rays that leave from nearly one point (the samples of one pixel: camera rays,
//! shadow rays toward a light, a first bounce) share most of their nodes, and the
//! packet visits each node once for all of them. Rays that have drifted apart leave
//! the packet early and pay little for having been in it. Each ray's hit is the least
//! distance over the triangles it was tested against, ties to the lowest primitive
//! number, which is what the single-ray walk finds: the same bits.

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
const _: () = assert!(PACKET_RAYS == 16, "the packet is two halves of eight lanes");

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

/// Half `h` of the lanes of `a` (lanes `8 h .. 8 h + 8`) as a vector.
#[inline(always)]
fn half<W: Lanes>(k: W::Token, a: &F, h: usize) -> W {
    W::load(k, &a[8 * h..])
}

/// Stores `x` into half `h` of the lanes of `a`.
#[inline(always)]
fn put<W: Lanes>(a: &mut F, h: usize, x: W) {
    a[8 * h..8 * h + 8].copy_from_slice(&x.to_array()[..8]);
}

/// The three rows of `a`'s half `h`.
#[inline(always)]
fn halves<W: Lanes>(k: W::Token, a: &[F; 3], h: usize) -> [W; 3] {
    [half(k, &a[0], h), half(k, &a[1], h), half(k, &a[2], h)]
}

/// The packet's rays, lane by lane, as the node tests need them.
struct Packet {
    /// Lanes that hold a ray.
    live: u32,
    org: [F; 3],
    inv: [F; 3],
    /// The inverse direction made larger by the slack, for exit planes.
    inv_far: [F; 3],
    /// Per axis, all-ones bits where the direction is negative (the ray enters a box by
    /// its largest plane).
    neg: [F; 3],
    /// Per axis, whether every ray's direction has the same sign (and which): then the
    /// planes are chosen once for all.
    agree: [Option<bool>; 3],
    /// Each lane's ray as the single-ray tests take it.
    trav: [TravRay; PACKET_RAYS],
    /// Each lane's origin and shear in its triangle test's axis order (`kx`, `ky`,
    /// `kz`), for the leaves tested with the rays in the lanes.
    o_k: [F; 3],
    s_k: [F; 3],
    /// The lanes by their triangle test's axis order, and those orders: six of them
    /// (`kz` and the order of the other two, which depends on its sign).
    by_axes: [(u32, [usize; 3]); 6],
}

impl Packet {
    #[inline(always)]
    fn new(rays: &[Ray; PACKET_RAYS], live: u32) -> Packet {
        // Empty lanes copy a live ray, so that every lane holds numbers.
        let first = live.trailing_zeros() as usize % PACKET_RAYS;
        let trav: [TravRay; PACKET_RAYS] =
            std::array::from_fn(|l| TravRay::new(&rays[if live >> l & 1 != 0 { l } else { first }]));
        let mut p = Packet {
            live,
            org: [[0.0; PACKET_RAYS]; 3],
            inv: [[0.0; PACKET_RAYS]; 3],
            inv_far: [[0.0; PACKET_RAYS]; 3],
            neg: [[0.0; PACKET_RAYS]; 3],
            agree: [None; 3],
            trav,
            o_k: [[0.0; PACKET_RAYS]; 3],
            s_k: [[0.0; PACKET_RAYS]; 3],
            by_axes: [(0, [0; 3]); 6],
        };
        for l in 0..PACKET_RAYS {
            let t = &p.trav[l];
            for i in 0..3 {
                p.o_k[i][l] = t.o[i];
                p.s_k[i][l] = t.pre.s[i];
            }
            let group = 2 * t.pre.kz + usize::from(t.pre.kx != [1, 2, 0][t.pre.kz]);
            p.by_axes[group].0 |= (live >> l & 1) << l;
            p.by_axes[group].1 = [t.pre.kx, t.pre.ky, t.pre.kz];
        }
        for a in 0..3 {
            let mut negatives = 0u32;
            for l in 0..PACKET_RAYS {
                let t = &p.trav[l];
                let inv = t.pre.inv_d[a];
                p.org[a][l] = t.ray.o[a];
                p.inv[a][l] = inv;
                p.inv_far[a][l] = inv * SLACK;
                let negative = inv.is_sign_negative();
                p.neg[a][l] = f32::from_bits(if negative { u32::MAX } else { 0 });
                negatives |= (negative as u32) << l;
            }
            let negatives = negatives & live;
            p.agree[a] = match negatives {
                0 => Some(false),
                n if n == live => Some(true),
                _ => None,
            };
        }
        p
    }

    /// For the rays of half `h` (lanes `8 h .. 8 h + 8`): their entry distances into
    /// child `c` of a node with box planes `planes` (+infinity for the rays that miss
    /// it or enter it beyond `t_max`), and those rays as bits. The operations of
    /// `traverse::node_test`, ray by ray.
    #[inline(always)]
    fn child_test<W: Lanes>(
        &self,
        k: W::Token,
        planes: &[[f32; WIDTH]; 6],
        c: usize,
        h: usize,
        t_max: W,
    ) -> (W, u32) {
        let at = 8 * h;
        let mut near_t = [W::splat(k, 0.0); 3];
        let mut far_t = [W::splat(k, 0.0); 3];
        for a in 0..3 {
            let (lo, hi) = (planes[a][c], planes[3 + a][c]);
            let (near_p, far_p) = match self.agree[a] {
                Some(true) => (W::splat(k, hi), W::splat(k, lo)),
                Some(false) => (W::splat(k, lo), W::splat(k, hi)),
                None => {
                    let (lo, hi, neg) = (W::splat(k, lo), W::splat(k, hi), W::load(k, &self.neg[a][at..]));
                    (neg.select(hi, lo), neg.select(lo, hi))
                }
            };
            let o = W::load(k, &self.org[a][at..]);
            near_t[a] = near_p.sub(o).mul(W::load(k, &self.inv[a][at..]));
            far_t[a] = far_p.sub(o).mul(W::load(k, &self.inv_far[a][at..]));
        }
        // As `traverse::node_test`: a NaN gives the other operand of max and min.
        let near = near_t[0].max(near_t[1]).max(near_t[2].max(W::splat(k, 0.0)));
        let far = far_t[0].min(far_t[1]).min(far_t[2].min(t_max));
        let hit = near.le(far);
        (hit.select(near, W::splat(k, f32::INFINITY)), hit.bits())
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
trait Query {
    /// The distance beyond which lane `l` needs nothing (its best hit, or its end).
    fn t_max(&self, l: usize) -> f32;
    /// Lanes still looking.
    fn open(&self) -> u32;
    /// Lane `l` walks the subtree `word` alone.
    fn alone(&mut self, l: usize, p: &Packet, word: u32);
    /// Lane `l` is tested against leaf `word`.
    fn leaf(&mut self, l: usize, p: &Packet, word: u32);
    /// The lanes of `rays` (all of one axis order, `axes`) are tested against the
    /// triangle leaf `word` side by side, a triangle at a time.
    fn packet_leaf(&mut self, p: &Packet, word: u32, rays: u32, axes: [usize; 3]);
}

/// The corners of lane `t` of a triangle leaf of `stride` lanes (its values `leaf`), in
/// the axis order `axes`, in every lane of a vector.
#[inline(always)]
fn corners<W: Lanes>(k: W::Token, leaf: &[f32], stride: usize, t: usize, axes: [usize; 3]) -> [[W; 3]; 3] {
    let mut p = [[W::splat(k, 0.0); 3]; 3];
    for (c, corner) in p.iter_mut().enumerate() {
        for (i, x) in corner.iter_mut().enumerate() {
            *x = W::splat(k, leaf[stride * (3 * c + axes[i]) + t]);
        }
    }
    p
}

/// The values of triangle leaf `word` (no record) and its lanes.
#[inline(always)]
fn triangles(bvh: &Bvh, word: u32) -> (&[f32], usize) {
    let (at, packets) = triangle_leaf(word);
    let stride = 4 * packets;
    (&bvh.floats()[8 * at..8 * at + 10 * stride], stride)
}

/// Each lane's nearest hit so far, lane by lane (as `traverse::Best`; primitive
/// numbers as the bits of `f32` lanes, `found` as all-ones bits).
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

impl<K: Kernel> Query for Closest<'_, K> {
    #[inline(always)]
    fn t_max(&self, l: usize) -> f32 {
        self.t[l]
    }
    #[inline(always)]
    fn open(&self) -> u32 {
        u32::MAX
    }
    #[inline(always)]
    fn alone(&mut self, l: usize, p: &Packet, word: u32) {
        let mut b = self.get(l);
        closest_from::<K, SHALLOW>(self.k, self.bvh, &p.trav[l], word, &mut b);
        self.set(l, b);
    }
    #[inline(always)]
    fn leaf(&mut self, l: usize, p: &Packet, word: u32) {
        let mut b = self.get(l);
        leaf_closest(self.k, self.bvh, word, &p.trav[l], &mut b);
        self.set(l, b);
    }
    #[inline(always)]
    fn packet_leaf(&mut self, p: &Packet, word: u32, rays: u32, axes: [usize; 3]) {
        let k = self.k.w();
        let (leaf, stride) = triangles(self.bvh, word);
        for h in 0..2 {
            let m = rays >> (8 * h) & 0xff;
            if m == 0 {
                continue;
            }
            let (o, s) = (halves::<K::W>(k, &p.o_k, h), halves::<K::W>(k, &p.s_k, h));
            let (mut t, mut id) = (half::<K::W>(k, &self.t, h), half::<K::W>(k, &self.id, h));
            let (mut v, mut w) = (half::<K::W>(k, &self.v, h), half::<K::W>(k, &self.w, h));
            let (mut det, mut found) = (half::<K::W>(k, &self.det, h), half::<K::W>(k, &self.found, h));
            for lane in 0..stride {
                let prim = leaf[ID_ROW * stride + lane].to_bits();
                if prim == u32::MAX {
                    continue;
                }
                let hits = watertight::<K::W, true>(k, &corners(k, leaf, stride, lane, axes), &o, &s, t);
                let hit = hits.mask & m;
                if hit == 0 {
                    continue;
                }
                // Nearer, or as near with a lower number (as `traverse::Best::offer`).
                let mut take = hits.t.lt(t).bits() & hit;
                let tied = hit & !take;
                if tied != 0 {
                    let ids = id.to_array();
                    each!(tied, |r| if prim < ids[r].to_bits() {
                        take |= 1 << r
                    });
                }
                let sel = mask_of::<K::W>(k, take);
                t = sel.select(hits.t, t);
                id = sel.select(K::W::splat(k, f32::from_bits(prim)), id);
                v = sel.select(hits.v, v);
                w = sel.select(hits.w, w);
                det = sel.select(hits.det, det);
                found = found.or(sel);
            }
            put(&mut self.t, h, t);
            put(&mut self.id, h, id);
            put(&mut self.v, h, v);
            put(&mut self.w, h, w);
            put(&mut self.det, h, det);
            put(&mut self.found, h, found);
        }
    }
}

struct Any<'b, K> {
    k: K,
    bvh: &'b Bvh,
    t_max: F,
    blocked: u32,
}

impl<K: Kernel> Query for Any<'_, K> {
    #[inline(always)]
    fn t_max(&self, l: usize) -> f32 {
        self.t_max[l]
    }
    #[inline(always)]
    fn open(&self) -> u32 {
        !self.blocked
    }
    #[inline(always)]
    fn alone(&mut self, l: usize, p: &Packet, word: u32) {
        if occluded_from::<K, SHALLOW>(self.k, self.bvh, &p.trav[l], word) {
            self.blocked |= 1 << l;
        }
    }
    #[inline(always)]
    fn leaf(&mut self, l: usize, p: &Packet, word: u32) {
        if leaf_any(self.k, self.bvh, word, &p.trav[l]) {
            self.blocked |= 1 << l;
        }
    }
    #[inline(always)]
    fn packet_leaf(&mut self, p: &Packet, word: u32, rays: u32, axes: [usize; 3]) {
        let k = self.k.w();
        let (leaf, stride) = triangles(self.bvh, word);
        for h in 0..2 {
            let base = 8 * h;
            let mut m = rays >> base & 0xff;
            if m == 0 {
                continue;
            }
            let (o, s) = (halves::<K::W>(k, &p.o_k, h), halves::<K::W>(k, &p.s_k, h));
            let t_max = half::<K::W>(k, &self.t_max, h);
            for lane in 0..stride {
                if leaf[ID_ROW * stride + lane].to_bits() == u32::MAX {
                    continue;
                }
                let hits = watertight::<K::W, false>(k, &corners(k, leaf, stride, lane, axes), &o, &s, t_max);
                self.blocked |= (hits.mask & m) << base;
                m &= !hits.mask;
                if m == 0 {
                    break;
                }
            }
        }
    }
}

/// Walks the tree with the packet `p` for query `q`, with the vectors of `k`.
#[inline(always)]
fn walk<K: Kernel>(k: K, bvh: &Bvh, p: &Packet, q: &mut impl Query) {
    let w = k.w();
    let inf = K::W::splat(w, f32::INFINITY);
    let mut stack = Stack { items: [const { MaybeUninit::uninit() }; SHALLOW], len: 0 };
    stack.push(Entry { word: 0, entry: [0.0; PACKET_RAYS] });
    while let Some(Entry { word, entry }) = stack.pop() {
        // The rays still looking whose best hit is not nearer than the box (as near may
        // hold an equal hit of lower number).
        let mut t_max: F = [0.0; PACKET_RAYS];
        for (l, t) in t_max.iter_mut().enumerate() {
            *t = q.t_max(l);
        }
        let (t0, t1) = (half::<K::W>(w, &t_max, 0), half::<K::W>(w, &t_max, 1));
        let (e0, e1) = (half::<K::W>(w, &entry, 0), half::<K::W>(w, &entry, 1));
        let active = (e0.le(t0).bits() | e1.le(t1).bits() << 8) & p.live & q.open();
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
        let slack = K::W::splat(w, SLACK);
        let (m0, m1) = (t0.mul(slack), t1.mul(slack));
        // The children some active ray enters, nearest last, to be popped first.
        let mut kids = [(0.0f32, 0usize); WIDTH];
        let mut count = 0;
        let mut entries = [[0.0f32; PACKET_RAYS]; WIDTH];
        for c in 0..WIDTH {
            if n.child[c] == EMPTY {
                break;
            }
            let (a0, b0) = p.child_test::<K::W>(w, &n.planes, c, 0, m0);
            let (a1, b1) = p.child_test::<K::W>(w, &n.planes, c, 1, m1);
            let bits = (b0 | b1 << 8) & active;
            if bits == 0 {
                continue;
            }
            // Inactive rays enter nothing.
            let (a0, a1) =
                (mask_of::<K::W>(w, bits).select(a0, inf), mask_of::<K::W>(w, bits >> 8).select(a1, inf));
            put(&mut entries[c], 0, a0);
            put(&mut entries[c], 1, a1);
            // Insertion by distance, farthest first; equal ones keep slot order, the
            // first of them on top.
            let key = a0.min(a1).hmin();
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

/// The vector mask of the lowest eight bits of `m`, lane `r` set where bit `r` is.
#[inline(always)]
fn mask_of<W: Lanes>(k: W::Token, m: u32) -> W {
    let mut lanes = [0.0f32; 8];
    for (r, x) in lanes.iter_mut().enumerate() {
        *x = f32::from_bits(if m >> r & 1 != 0 { u32::MAX } else { 0 });
    }
    W::load(k, &lanes)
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
    let p = Packet::new(rays, live);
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
    let p = Packet::new(rays, live);
    let mut q = Any { k, bvh, t_max: std::array::from_fn(|l| rays[l].t_max), blocked: 0 };
    walk(k, bvh, &p, &mut q);
    q.blocked & live
}

/// [`closest16`] and [`occluded16`] with the baseline vectors.
pub(super) fn closest16_baseline(
    bvh: &Bvh,
    rays: &[Ray; PACKET_RAYS],
    live: u32,
) -> [Option<Hit>; PACKET_RAYS] {
    closest16(super::traverse::BASELINE, bvh, rays, live)
}

/// See [`closest16_baseline`].
pub(super) fn occluded16_baseline(bvh: &Bvh, rays: &[Ray; PACKET_RAYS], live: u32) -> u32 {
    occluded16(super::traverse::BASELINE, bvh, rays, live)
}

/// Entry points compiled with the given target features.
macro_rules! hybrid_kernels {
    ($closest:ident, $occluded:ident, $features:literal) => {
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
            // SAFETY: the caller checked that the machine runs AVX2.
            closest16(super::simd::AvxKernel(unsafe { super::simd::Avx::new() }), bvh, rays, live)
        }

        /// [`occluded16`] compiled with these target features.
        ///
        /// # Safety
        /// The machine must run them.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        pub(super) unsafe fn $occluded(bvh: &Bvh, rays: &[Ray; PACKET_RAYS], live: u32) -> u32 {
            // SAFETY: as above.
            occluded16(super::simd::AvxKernel(unsafe { super::simd::Avx::new() }), bvh, rays, live)
        }
    };
}

hybrid_kernels!(closest16_avx2, occluded16_avx2, "avx2,fma,bmi1,bmi2,lzcnt,popcnt");
hybrid_kernels!(
    closest16_avx512,
    occluded16_avx512,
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
