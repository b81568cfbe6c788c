//! Closest hits of eight coherent rays at once (camera rays through neighbouring
//! pixels): the packet walks the tree once, and each triangle is tested against the
//! eight rays side by side.
//!
//! A node's boxes are tested against the packet as a whole, by interval arithmetic over
//! the rays' origins and inverse directions: for each child the bound is at most every
//! ray's own entry distance and at least its own exit distance, computed with the same
//! roundings (a rounded difference or product only grows with its operands), so the
//! packet enters every box that one of its rays would. That needs the rays to agree in
//! the signs of their directions; the triangle test needs them to agree in its axis
//! order too. A packet that does not is traced ray by ray.
//!
//! Each ray's hit is the least distance over the triangles tested, ties to the lowest
//! primitive number, as in the single-ray walk; the triangle test is the same function,
//! with rays in the lanes instead of triangles.

use super::layout::{Bvh, GENERAL, ID_ROW, LEAF, WideNode, intersect_other, triangle_leaf};
use super::ray::Ray;
use super::shapes::{Hit, LaneHits, RayPre, watertight};
use super::simd::{Kernel, Lanes};
use super::traverse::{SLACK, Stack, closest_with, nearest_first, shallow};
use glam::Vec2;

/// A function of the ray number, in lanes.
#[inline(always)]
fn lanes(f: impl Fn(usize) -> f32) -> [f32; 8] {
    std::array::from_fn(f)
}

/// The smallest and largest of eight values.
#[inline(always)]
fn range(x: [f32; 8]) -> (f32, f32) {
    x.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
}

/// The packet's rays, lane by lane, and its bounds per axis.
struct Packet<W> {
    /// Origins and shears in the triangle test's axis order.
    o: [W; 3],
    s: [W; 3],
    axes: [usize; 3],
    /// Per axis: the rows of the node's entry and exit planes, the origin bound each is
    /// measured from, and the smallest and largest inverse directions (for the exit
    /// planes, with the slack).
    near_row: [usize; 3],
    far_row: [usize; 3],
    near_o: [W; 3],
    far_o: [W; 3],
    inv: [(W, W); 3],
    inv_far: [(W, W); 3],
    zero: W,
}

impl<W: Lanes> Packet<W> {
    /// The packet of `rays`, or None when they disagree in their directions' signs or
    /// their triangle test's axis order.
    #[inline(always)]
    fn new(k: W::Token, rays: &[Ray; 8], pres: &[RayPre; 8]) -> Option<Self> {
        let p0 = &pres[0];
        let axes = [p0.kx, p0.ky, p0.kz];
        let sign = [0, 1, 2].map(|a| p0.inv_d[a].is_sign_negative() as usize);
        for p in &pres[1..] {
            let signs = [0, 1, 2].map(|a| p.inv_d[a].is_sign_negative() as usize);
            if signs != sign || [p.kx, p.ky, p.kz] != axes {
                return None;
            }
        }
        let zero = W::splat(k, 0.0);
        let mut p = Packet {
            o: [zero; 3],
            s: [zero; 3],
            axes,
            near_row: [0; 3],
            far_row: [0; 3],
            near_o: [zero; 3],
            far_o: [zero; 3],
            inv: [(zero, zero); 3],
            inv_far: [(zero, zero); 3],
            zero,
        };
        for a in 0..3 {
            p.o[a] = W::load(k, &lanes(|r| rays[r].o[axes[a]]));
            p.s[a] = W::load(k, &lanes(|r| pres[r].s[a]));
            let (o_lo, o_hi) = range(lanes(|r| rays[r].o[a]));
            let (i_lo, i_hi) = range(lanes(|r| pres[r].inv_d[a]));
            let (f_lo, f_hi) = range(lanes(|r| pres[r].inv_d[a] * SLACK));
            let positive = sign[a] == 0;
            p.near_row[a] = 3 * sign[a] + a;
            p.far_row[a] = 3 * (1 - sign[a]) + a;
            // Entry planes: the least plane - origin along a positive direction, the
            // largest along a negative one; exit planes the other way round.
            p.near_o[a] = W::splat(k, if positive { o_hi } else { o_lo });
            p.far_o[a] = W::splat(k, if positive { o_lo } else { o_hi });
            p.inv[a] = (W::splat(k, i_lo), W::splat(k, i_hi));
            p.inv_far[a] = (W::splat(k, f_lo), W::splat(k, f_hi));
        }
        Some(p)
    }

    /// For each child of `n`, a distance at most every ray's entry distance, and the
    /// children some ray may enter before `t_max` as bits.
    #[inline(always)]
    fn node_test(&self, k: W::Token, n: &WideNode, t_max: W) -> (W, u32) {
        let mut near = self.zero;
        let mut far = t_max;
        for a in 0..3 {
            // The bound of x * inverse over the rays: x times the smallest inverse where
            // x >= 0 and the largest where it is negative (entry), the reverse (exit).
            let x = W::load(k, &n.planes[self.near_row[a]]).sub(self.near_o[a]);
            let lo = self.zero.le(x).select(self.inv[a].0, self.inv[a].1).mul(x);
            let y = W::load(k, &n.planes[self.far_row[a]]).sub(self.far_o[a]);
            let hi = self.zero.le(y).select(self.inv_far[a].1, self.inv_far[a].0).mul(y);
            near = lo.max(near);
            far = hi.min(far);
        }
        (near, near.le(far).bits())
    }
}

/// Each ray's nearest hit so far (primitive numbers as the bits of `id`'s lanes).
struct Best<W> {
    t: W,
    id: W,
    v: W,
    w: W,
    det: W,
    found: W,
}

impl<W: Lanes> Best<W> {
    /// Takes, for the rays `h` hits, its hits of primitive `id` that are nearer than
    /// their best, or as near with a lower number. Without ties (the common case) this
    /// is branch-free: whether a triangle is hit is random to the branch predictor.
    #[inline(always)]
    fn offer(&mut self, k: W::Token, h: &LaneHits<W>, id: u32) {
        let mut take = h.hit.and(h.t.lt(self.t));
        let tied = h.mask & !take.bits();
        if tied != 0 {
            let best = self.id.to_array();
            let m =
                (0..8).filter(|&r| tied >> r & 1 != 0 && id < best[r].to_bits()).fold(0, |m, r| m | 1 << r);
            take = take.or(mask_of(k, m));
        }
        self.t = take.select(h.t, self.t);
        self.id = take.select(W::splat(k, f32::from_bits(id)), self.id);
        self.v = take.select(h.v, self.v);
        self.w = take.select(h.w, self.w);
        self.det = take.select(h.det, self.det);
        self.found = self.found.or(take);
    }
}

/// The vector mask of bits `m`, lane `r` set where bit `r` is.
#[inline(always)]
fn mask_of<W: Lanes>(k: W::Token, m: u32) -> W {
    W::load(k, &lanes(|r| if m >> r & 1 != 0 { f32::from_bits(u32::MAX) } else { 0.0 }))
}

/// Tests the `n` triangles of the packet at block `at` against every ray.
#[inline(always)]
fn packet<W: Lanes>(k: W::Token, bvh: &Bvh, at: usize, n: usize, p: &Packet<W>, best: &mut Best<W>) {
    let leaf = &bvh.floats()[8 * at..8 * at + 10 * n];
    // The nine rows the test reads, in its axis order, and the primitive numbers.
    let row = |c: usize, i: usize| &leaf[n * (3 * c + p.axes[i])..][..n];
    let rows =
        [row(0, 0), row(0, 1), row(0, 2), row(1, 0), row(1, 1), row(1, 2), row(2, 0), row(2, 1), row(2, 2)];
    let ids = &leaf[ID_ROW * n..][..n];
    for lane in 0..n {
        let id = ids[lane].to_bits();
        if id == u32::MAX {
            continue;
        }
        // (A loop, not a closure: see `shapes::triangle_lanes`.)
        let mut corners = [[p.zero; 3]; 3];
        for (j, row) in rows.iter().enumerate() {
            corners[j / 3][j % 3] = W::splat(k, row[lane]);
        }
        let h = watertight::<W, true>(k, &corners, &p.o, &p.s, best.t);
        best.offer(k, &h, id);
    }
}

/// Tests leaf `word` against every ray.
#[inline(always)]
fn leaf<W: Lanes>(
    k: W::Token,
    bvh: &Bvh,
    word: u32,
    rays: &[Ray; 8],
    pres: &[RayPre; 8],
    p: &Packet<W>,
    best: &mut Best<W>,
) {
    if word & GENERAL == 0 {
        let (at, packets) = triangle_leaf(word);
        packet(k, bvh, at, 4 * packets, p, best);
        return;
    }
    let rec = bvh.leaves[(word & !(LEAF | GENERAL)) as usize];
    for q in 0..rec.packet_count as usize {
        packet(k, bvh, rec.packets as usize + 5 * q, 4, p, best);
    }
    for i in rec.others as usize..(rec.others + rec.other_count) as usize {
        let bt = best.t.to_array();
        let mut ts = [f32::INFINITY; 8];
        let mut m = 0u32;
        for r in 0..8 {
            // Hits as far as the best one count too, for ties to go to the lower number.
            let ray = Ray { t_max: bt[r].next_up(), ..rays[r] };
            if let Some(t) = intersect_other(&bvh.others[i], &ray, &pres[r]) {
                (ts[r], m) = (t, m | 1 << r);
            }
        }
        if m != 0 {
            let (zero, one) = (p.zero, W::splat(k, 1.0));
            let h = LaneHits { hit: mask_of(k, m), t: W::load(k, &ts), v: zero, w: zero, det: one, mask: m };
            best.offer(k, &h, bvh.other_ids[i]);
        }
    }
}

/// The closest hits of eight rays, with a stack of `N` entries.
#[inline(always)]
fn closest8_with<K: Kernel, const N: usize>(k: K, bvh: &Bvh, rays: &[Ray; 8]) -> [Option<Hit>; 8] {
    let mut out = [None; 8];
    if bvh.wide.is_empty() {
        return out;
    }
    let pres: [RayPre; 8] = std::array::from_fn(|r| RayPre::new(&rays[r]));
    let wk = k.w();
    let Some(p) = Packet::<K::W>::new(wk, rays, &pres) else {
        for (o, r) in out.iter_mut().zip(rays) {
            *o = closest_with::<K, N>(k, bvh, r);
        }
        return out;
    };
    let zero = p.zero;
    let t0 = K::W::load(wk, &lanes(|r| rays[r].t_max));
    let mut best = Best { t: t0, id: zero, v: zero, w: zero, det: K::W::splat(wk, 1.0), found: zero };
    let mut t_all = best.t.hmax();
    let mut stack = Stack::<(u32, f32), N>::new();
    let mut cur = 0u32;
    loop {
        if cur & LEAF == 0 {
            let n = &bvh.wide[cur as usize];
            let (near, mask) = p.node_test(wk, n, K::W::splat(wk, t_all * SLACK));
            if let Some(next) = nearest_first(bvh, n, &near.to_array(), mask, &mut stack) {
                cur = next;
                continue;
            }
        } else {
            leaf(wk, bvh, cur, rays, &pres, &p, &mut best);
            t_all = best.t.hmax();
        }
        cur = loop {
            let Some((c, t)) = stack.pop() else {
                let (t, bv, bw) =
                    (best.t.to_array(), best.v.div(best.det).to_array(), best.w.div(best.det).to_array());
                let (found, ids) = (best.found.bits(), best.id.to_array());
                for (r, o) in out.iter_mut().enumerate() {
                    if found >> r & 1 != 0 {
                        let (prim, tri) = bvh.decode(ids[r].to_bits());
                        *o = Some(Hit { t: t[r], prim, tri, b: Vec2::new(bv[r], bw[r]) });
                    }
                }
                return out;
            };
            // As near as the farthest best hit, with the node test's slack.
            if t <= t_all * SLACK {
                break c;
            }
        };
    }
}

/// The closest hits of eight rays with the vectors of `k`: as one packet when the tree
/// is shallow enough for the smaller stack (the others go ray by ray).
#[inline(always)]
pub(super) fn closest8<K: Kernel>(k: K, bvh: &Bvh, rays: &[Ray; 8]) -> [Option<Hit>; 8] {
    if shallow(bvh) {
        closest8_with::<K, { super::traverse::SHALLOW }>(k, bvh, rays)
    } else {
        let mut out = [None; 8];
        for (o, r) in out.iter_mut().zip(rays) {
            *o = bvh.intersect(r);
        }
        out
    }
}

/// [`closest8`] with the baseline vectors.
pub(super) fn closest8_baseline(bvh: &Bvh, rays: &[Ray; 8]) -> [Option<Hit>; 8] {
    closest8(super::traverse::BASELINE, bvh, rays)
}

/// [`closest8`] compiled with AVX2 and AVX vectors.
///
/// # Safety
/// The machine must run AVX2, FMA, BMI1, BMI2, LZCNT and POPCNT.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
pub(super) unsafe fn closest8_avx2(bvh: &Bvh, rays: &[Ray; 8]) -> [Option<Hit>; 8] {
    // SAFETY: the caller checked that the machine runs AVX2.
    closest8(super::simd::AvxKernel(unsafe { super::simd::Avx::new() }), bvh, rays)
}

/// [`closest8`] compiled with AVX-512 and AVX vectors.
///
/// # Safety
/// The machine must run the features of [`closest8_avx2`] and AVX-512 F, VL, BW, DQ
/// and CD.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt,avx512f,avx512vl,avx512bw,avx512dq,avx512cd")]
pub(super) unsafe fn closest8_avx512(bvh: &Bvh, rays: &[Ray; 8]) -> [Option<Hit>; 8] {
    // SAFETY: the caller checked that the machine runs these.
    closest8(super::simd::AvxKernel(unsafe { super::simd::Avx::new() }), bvh, rays)
}

#[cfg(test)]
mod tests {
    use super::super::bvh::tests::{bits, mixed_geometry, random_geometry, rays};
    use super::super::isa::Isa;
    use super::super::simd::PlainKernel;
    use super::*;
    use crate::geometry::Geometry;
    use glam::Vec3;

    /// Camera rays through blocks of 4 x 2 pixels, from a pinhole before the scene, some
    /// of them bounded.
    fn camera_packets(geo: &Geometry, side: usize) -> Vec<[Ray; 8]> {
        let b = geo.scene_bounds();
        let (c, size) = (b.center(), (b.max - b.min).max_element());
        let eye = c + Vec3::new(0.1, 0.2, 1.5) * size;
        let mut out = Vec::new();
        for y0 in (0..side).step_by(2) {
            for x0 in (0..side).step_by(4) {
                out.push(std::array::from_fn(|l| {
                    let (x, y) = ((x0 + (l & 3)) as f32 / side as f32, (y0 + (l >> 2)) as f32 / side as f32);
                    let target = c + Vec3::new(x - 0.5, y - 0.5, 0.0) * size;
                    let t_max = if (x0 + y0) % 24 == 0 { size * 1.4 } else { f32::INFINITY };
                    Ray { o: eye, d: (target - eye).normalize(), t_max }
                }));
            }
        }
        out
    }

    /// Packets of camera rays find, ray by ray, the hits of the single-ray walk, bit for
    /// bit, in every build of the kernels; so do packets of rays in all directions,
    /// which go ray by ray.
    #[test]
    fn packets_find_the_hits_of_single_rays() {
        for geo in [random_geometry(90), random_geometry(5000), mixed_geometry()] {
            let bvh = Bvh::build(&geo);
            let mut packets = camera_packets(&geo, 96);
            let coherent = packets.len();
            let loose = rays(&geo, 8 * 200, 5);
            packets.extend(loose.chunks(8).map(|c| std::array::from_fn(|l| c[l])));
            let (mut hits, mut as_packets) = (0, 0);
            for (i, pk) in packets.iter().enumerate() {
                let want: Vec<_> = pk.iter().map(|r| bits(bvh.intersect(r))).collect();
                let pres: [RayPre; 8] = std::array::from_fn(|r| RayPre::new(&pk[r]));
                as_packets += Packet::<super::super::simd::Arr<8>>::new(super::super::simd::Plain, pk, &pres)
                    .is_some() as usize;
                for isa in Isa::available() {
                    let got = bvh.clone().with_isa(isa).intersect8(pk);
                    assert_eq!(got.map(bits).to_vec(), want, "{isa:?} packet {i}");
                }
                let plain = closest8(PlainKernel, &bvh, pk);
                assert_eq!(plain.map(bits).to_vec(), want, "plain packet {i}");
                hits += want.iter().filter(|h| h.is_some()).count();
            }
            assert!(as_packets * 10 > coherent * 9, "{as_packets} of {coherent} camera packets coherent");
            assert!(hits > 1000, "{hits} hits");
        }
    }
}
