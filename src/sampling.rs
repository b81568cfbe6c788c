//! Warps from the unit square to directions and points, with their densities.

use crate::base::wide::Wf;
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Uniform direction on the unit sphere; density 1 / (4 pi).
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Uniform point on the unit disk, by Shirley and Chiu's concentric map.
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    // The angle is pi/4 times a ratio in [-1, 1], or pi/2 minus that, whose cosine and
    // sine are the sine and cosine of the smaller angle.
    if o.x.abs() > o.y.abs() {
        let (sin, cos) = sin_cos_quarter(FRAC_PI_4 * (o.y / o.x));
        Vec2::new(o.x * cos, o.x * sin)
    } else {
        let (sin, cos) = sin_cos_quarter(FRAC_PI_4 * (o.x / o.y));
        Vec2::new(o.y * sin, o.y * cos)
    }
}

/// Sine and cosine of `x` in [-pi/4, pi/4], by the minimax polynomials of the Cephes
/// library's `sinf` and `cosf` for that interval (within 2e-7 of the exact values). A
/// general `sin_cos` first reduces its argument to this interval; the concentric map
/// needs no reduction, and the library call cost 4% of a Cornell box render.
#[inline]
pub fn sin_cos_quarter(x: f32) -> (f32, f32) {
    let z = x * x;
    let sin = x + x * z * ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1);
    let cos = 1.0 - 0.5 * z + z * z * ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2);
    (sin, cos)
}

/// Sine and cosine of 2 pi `u` for `u` in [0, 1): the nearest quarter turn, and the
/// rest by [`sin_cos_quarter`] (within 3e-7 of the exact values). The batch computes
/// the same bits on its lanes, which a library call would not give it.
#[inline]
pub fn sin_cos_turn(u: f32) -> (f32, f32) {
    let x = 4.0 * u;
    let q = (x + 0.5).floor();
    let (s, c) = sin_cos_quarter((x - q) * FRAC_PI_2);
    match q as i32 & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// The angle of `(x, y)` from the +x axis toward +y, in turns: `atan2(y, x) / 2 pi`
/// taken into [0, 1] (0 for the origin). The arc tangent of the smaller over the larger
/// magnitude is the Cephes library's `atanf` (its argument reduced by pi/4 above
/// tan(pi/8), then a polynomial; within 2e-7 of the exact value), and the rest follows
/// by symmetry: no library call, and close enough to invert [`sin_cos_turn`] to the
/// precision of its result.
#[inline]
pub fn atan2_turns(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    if !(hi > 0.0) {
        return 0.0;
    }
    let a = lo / hi;
    let (base, r) = if a > 0.414_213_57 { (FRAC_PI_4, (a - 1.0) / (a + 1.0)) } else { (0.0, a) };
    let z = r * r;
    let p = ((8.053_744_5e-2 * z - 1.387_768_6e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1;
    let mut t = (base + (r + r * z * p)) * (0.5 / PI);
    if ay > ax {
        t = 0.25 - t;
    }
    if x < 0.0 {
        t = 0.5 - t;
    }
    if y < 0.0 {
        t = 1.0 - t;
    }
    t
}

/// [`atan2_turns`] of each lane, the same operations: the same bits.
#[inline(always)]
pub fn atan2_turns_lanes(y: Wf, x: Wf) -> Wf {
    let (zero, one) = (Wf::splat(0.0), Wf::splat(1.0));
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    let a = lo / hi;
    let reduce = a.gt(Wf::splat(0.414_213_57));
    let base = reduce.select(Wf::splat(FRAC_PI_4), zero);
    let r = reduce.select((a - one) / (a + one), a);
    let z = r * r;
    let p = ((Wf::splat(8.053_744_5e-2) * z - Wf::splat(1.387_768_6e-1)) * z + Wf::splat(1.997_771_1e-1)) * z
        - Wf::splat(3.333_295e-1);
    let mut t = (base + (r + r * z * p)) * Wf::splat(0.5 / PI);
    t = ay.gt(ax).select(Wf::splat(0.25) - t, t);
    t = x.lt(zero).select(Wf::splat(0.5) - t, t);
    t = y.lt(zero).select(one - t, t);
    // `!(hi > 0)`: the origin (or a NaN) is at 0.
    hi.gt(zero).select(t, zero)
}

/// The largest f32 below one: where a uniform number rescaled from part of [0, 1) is
/// clamped, so that it stays in [0, 1).
pub const ONE_MINUS_EPS: f32 = 1.0 - f32::EPSILON / 2.0;

/// Cosine-weighted direction about +z; density cos(theta) / pi.
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    Vec3::new(d.x, d.y, (1.0 - d.length_squared()).max(0.0).sqrt())
}

/// Direction about +z with density (n + 1) / (2 pi) cos^n(theta): the Phong lobe.
pub fn phong_lobe(u: Vec2, n: f32) -> Vec3 {
    let cos_t = u.x.powf(1.0 / (n + 1.0));
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t)
}

/// Density of [`phong_lobe`] for a direction at cosine `cos_t` to the lobe axis.
pub fn phong_lobe_pdf(cos_t: f32, n: f32) -> f32 {
    if cos_t <= 0.0 { 0.0 } else { (n + 1.0) / (2.0 * PI) * cos_t.powf(n) }
}

/// Uniform direction in the cone about +z whose half-angle has cosine 1 -
/// `one_minus_cos` (given so, rather than as the cosine, it keeps its precision for
/// narrow cones); the density is 1 / (2 pi `one_minus_cos`).
pub fn uniform_cone(u: Vec2, one_minus_cos: f32) -> Vec3 {
    let cos_t = 1.0 - u.x * one_minus_cos;
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let (sin_phi, cos_phi) = sin_cos_turn(u.y);
    Vec3::new(sin_t * cos_phi, sin_t * sin_phi, cos_t)
}

/// The cone a sphere subtends from `p`: the cosine of its half-angle and 1 minus that
/// cosine (its solid angle over 2 pi), or None when `p` is inside (or on) the sphere.
pub fn sphere_cone(center: Vec3, radius: f32, p: Vec3) -> Option<(f32, f32)> {
    let d2 = (center - p).length_squared();
    if !(d2 > radius * radius * 1.0001) {
        return None;
    }
    let sin2 = radius * radius / d2;
    let cos_max = (1.0 - sin2).max(0.0).sqrt();
    // 1 - cos_max written as sin^2 / (1 + cos_max), which keeps precision for far spheres.
    Some((cos_max, sin2 / (1.0 + cos_max)))
}

/// An orthonormal basis with `n` as its third axis (Duff et al. 2017).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// First tangent.
    pub s: Vec3,
    /// Second tangent.
    pub t: Vec3,
    /// The axis.
    pub n: Vec3,
}

impl Frame {
    /// A frame about the unit vector `n`.
    pub fn new(n: Vec3) -> Frame {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        Frame {
            s: Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
            t: Vec3::new(b, sign + n.y * n.y * a, -n.y),
            n,
        }
    }

    /// World direction of local `v`.
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.s * v.x + self.t * v.y + self.n * v.z
    }
}

/// Power heuristic (beta = 2) weight of a strategy with density `a` against `b`.
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    if a.is_infinite() {
        return 1.0;
    }
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 == 0.0 { 0.0 } else { a2 / (a2 + b2) }
}

/// A discrete distribution over items with given weights, sampled by its CDF.
#[derive(Clone, Debug, Default)]
pub struct Distribution1D {
    cdf: Vec<f64>,
    total: f64,
    /// Each item's probability, computed once (lights are chosen at every vertex).
    pmf: Vec<f32>,
}

impl Distribution1D {
    /// A distribution proportional to `weights` (non-negative).
    pub fn new(weights: impl IntoIterator<Item = f64>) -> Distribution1D {
        let mut cdf = Vec::new();
        let mut total = 0.0;
        for w in weights {
            total += w.max(0.0);
            cdf.push(total);
        }
        let pmf = (0..cdf.len())
            .map(|i| {
                let prev = if i == 0 { 0.0 } else { cdf[i - 1] };
                if total > 0.0 { ((cdf[i] - prev) / total) as f32 } else { 0.0 }
            })
            .collect();
        Distribution1D { cdf, total, pmf }
    }

    /// The cumulative weights (not normalized), one per item.
    pub fn cdf(&self) -> &[f64] {
        &self.cdf
    }

    /// Sum of the weights.
    pub fn total(&self) -> f64 {
        self.total
    }

    /// Probability of item `i`.
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmf.get(i).copied().unwrap_or(0.0)
    }

    /// An item for `u` in [0, 1), and its probability; None when all weights are zero.
    pub fn sample(&self, u: f32) -> Option<(usize, f32)> {
        if self.total <= 0.0 {
            return None;
        }
        let x = u as f64 * self.total;
        let i = self.cdf.partition_point(|&c| c <= x).min(self.cdf.len() - 1);
        Some((i, self.pmf(i)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atan2_turns_lanes_are_the_scalar_bits() {
        let mut rng = crate::sampler::Rng::new(6, 6, 6);
        for round in 0..2000 {
            let mut y = Wf::splat(0.0);
            let mut x = Wf::splat(0.0);
            for i in 0..crate::base::wide::W {
                let d = crate::sampling::uniform_sphere(crate::sampler::Random::uniform2(&mut rng));
                // Axis-aligned and zero cases too.
                let (a, b) = match (round + i) % 7 {
                    0 => (0.0, d.x),
                    1 => (d.y, 0.0),
                    2 => (-0.0, 0.0),
                    3 => (d.y, d.y),
                    _ => (d.y, d.x),
                };
                (y.0[i], x.0[i]) = (a, b);
            }
            let t = atan2_turns_lanes(y, x);
            for i in 0..crate::base::wide::W {
                assert_eq!(
                    t.0[i].to_bits(),
                    atan2_turns(y.0[i], x.0[i]).to_bits(),
                    "({}, {})",
                    y.0[i],
                    x.0[i]
                );
            }
        }
    }

    #[test]
    fn atan2_turns_is_the_arc_tangent_in_turns() {
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let a = i as f64 * 0.000_031_415_9 * 1.000_37;
            let (y, x) = ((a.sin() * 3.0) as f32, (a.cos() * 3.0) as f32);
            let exact = (y as f64).atan2(x as f64).rem_euclid(2.0 * std::f64::consts::PI)
                / (2.0 * std::f64::consts::PI);
            let d = (atan2_turns(y, x) as f64 - exact).abs();
            worst = worst.max(d.min(1.0 - d));
        }
        assert!(worst < 1e-7, "worst {worst} turns");
        assert_eq!(atan2_turns(0.0, 0.0), 0.0);
        assert_eq!(atan2_turns(0.0, 1.0), 0.0);
        assert!((atan2_turns(1.0, 0.0) - 0.25).abs() < 1e-7);
        assert!((atan2_turns(0.0, -1.0) - 0.5).abs() < 1e-7);
        assert!((atan2_turns(-1.0, 0.0) - 0.75).abs() < 1e-7);
    }

    /// The turn's sine and cosine are within 3e-7 of the library's over [0, 1), and
    /// exact at the quarter turns.
    #[test]
    fn turns_give_their_sines_and_cosines() {
        for k in 0..100_000 {
            let u = k as f32 / 100_000.0;
            let (s, c) = sin_cos_turn(u);
            let (ws, wc) = (f64::from(u) * std::f64::consts::TAU).sin_cos();
            assert!((f64::from(s) - ws).abs() < 3e-7 && (f64::from(c) - wc).abs() < 3e-7, "{u}: {s} {c}");
        }
        assert_eq!(sin_cos_turn(0.25), (1.0, 0.0));
        assert_eq!(sin_cos_turn(0.5), (0.0, -1.0));
    }

    #[test]
    fn frame_is_orthonormal() {
        for n in [Vec3::X, Vec3::NEG_Z, Vec3::new(0.3, -0.4, 0.866).normalize(), Vec3::new(0.0, 0.0, -1.0)] {
            let f = Frame::new(n);
            assert!(f.s.dot(f.t).abs() < 1e-5 && f.s.dot(f.n).abs() < 1e-5 && f.t.dot(f.n).abs() < 1e-5);
            assert!((f.s.length() - 1.0).abs() < 1e-5 && (f.t.length() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn quarter_sine_and_cosine_are_accurate() {
        let steps = 100_000;
        let mut worst = 0.0f64;
        for k in 0..=steps {
            let x = (-1.0 + 2.0 * k as f64 / steps as f64) * std::f64::consts::FRAC_PI_4;
            let (s, c) = sin_cos_quarter(x as f32);
            // Against the f64 functions at the f32 argument actually passed.
            let xf = x as f32 as f64;
            worst = worst.max((s as f64 - xf.sin()).abs()).max((c as f64 - xf.cos()).abs());
        }
        assert!(worst < 2e-7, "{worst}");
    }

    #[test]
    fn phong_pdf_integrates_to_one() {
        for n in [0.0f32, 1.0, 10.0, 200.0] {
            // Integrate over the hemisphere in theta: 2 pi sin(theta) pdf d theta.
            let steps = 200_000;
            let mut sum = 0.0f64;
            for k in 0..steps {
                let th = (k as f64 + 0.5) / steps as f64 * std::f64::consts::FRAC_PI_2;
                sum += 2.0 * std::f64::consts::PI * th.sin() * phong_lobe_pdf(th.cos() as f32, n) as f64;
            }
            sum *= std::f64::consts::FRAC_PI_2 / steps as f64;
            assert!((sum - 1.0).abs() < 1e-3, "n = {n}: {sum}");
        }
    }

    #[test]
    fn distribution_samples_by_weight() {
        let d = Distribution1D::new([1.0, 0.0, 3.0]);
        assert_eq!(d.sample(0.1).unwrap().0, 0);
        assert_eq!(d.sample(0.3).unwrap().0, 2);
        assert!((d.pmf(2) - 0.75).abs() < 1e-6);
        assert_eq!(d.pmf(1), 0.0);
    }
}
