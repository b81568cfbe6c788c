//! Directions spread uniformly over the solid angle that a triangle (Arvo 1995) or a
//! rectangle (Urena, Fajardo and King 2013) subtends from a point, and the inverse map
//! of the triangle's, which the density of a warped sample needs.

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// The angle between unit vectors `a` and `b`, accurate near 0 and pi (where the arc
/// cosine of their dot product is not).
#[inline]
fn angle_between(a: Vec3, b: Vec3) -> f32 {
    if a.dot(b) < 0.0 {
        PI - 2.0 * ((a + b).length() * 0.5).min(1.0).asin()
    } else {
        2.0 * ((b - a).length() * 0.5).min(1.0).asin()
    }
}

/// `v` made orthogonal to the unit vector `w`, and unit (zero when `v` is along `w`).
#[inline]
fn orthonormal(v: Vec3, w: Vec3) -> Vec3 {
    (v - w * v.dot(w)).normalize_or_zero()
}

/// The solid angle of the spherical triangle with unit corners `a`, `b`, `c`
/// (Van Oosterom and Strackee 1983): tan(omega / 2) = |a . (b x c)| / (1 + a.b + b.c + c.a).
pub fn triangle_solid_angle(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let num = a.dot(b.cross(c)).abs();
    let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
    2.0 * num.atan2(den)
}

/// A triangle on the unit sphere, by its corners as seen from a point.
#[derive(Clone, Copy, Debug)]
pub struct SphericalTriangle {
    a: Vec3,
    b: Vec3,
    c: Vec3,
    /// Sine and cosine of the interior angle at `a`.
    sin_alpha: f32,
    cos_alpha: f32,
    /// Its area: the solid angle.
    pub area: f32,
}

impl SphericalTriangle {
    /// The triangle with unit corners `a`, `b`, `c`; None when it is degenerate.
    #[inline]
    pub fn new(a: Vec3, b: Vec3, c: Vec3) -> Option<SphericalTriangle> {
        // The interior angle at a is the angle between the planes through a and b and
        // through a and c, whose normals are a x b and a x c = -(c x a).
        let (n_ab, n_ca) = (a.cross(b), c.cross(a));
        let norms = n_ab.length_squared() * n_ca.length_squared();
        if !(norms > 0.0) {
            return None;
        }
        let cos_alpha = (-n_ab.dot(n_ca) / norms.sqrt()).clamp(-1.0, 1.0);
        let sin_alpha = (1.0 - cos_alpha * cos_alpha).max(0.0).sqrt();
        // The area by Van Oosterom and Strackee's formula rather than as the angle excess
        // alpha + beta + gamma - pi, which cancels for small triangles.
        let area = triangle_solid_angle(a, b, c);
        (area > 0.0 && area.is_finite()).then_some(SphericalTriangle { a, b, c, sin_alpha, cos_alpha, area })
    }

    /// A direction uniformly distributed over the triangle (density 1 / `area`): `u.x`
    /// chooses the sub-triangle a b c' of area `u.x * area`, with c' on the side a c;
    /// `u.y` the point on the arc from b to c', uniform in the cosine to b, which makes
    /// the area density uniform.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Vec3 {
        let (a, b, c) = (self.a, self.b, self.c);
        let (sin_alpha, cos_alpha) = (self.sin_alpha, self.cos_alpha);
        // Sine and cosine of A' - alpha, A' the sub-triangle's area.
        let (sin_sub, cos_sub) = (u.x * self.area).sin_cos();
        let s = sin_sub * cos_alpha - cos_sub * sin_alpha;
        let t = cos_sub * cos_alpha + sin_sub * sin_alpha;
        // Arvo's closed form for the cosine of the arc a c'.
        let k_u = t - cos_alpha;
        let k_v = s + sin_alpha * a.dot(b);
        let q = ((k_v * t - k_u * s) * cos_alpha - k_v) / ((k_v * s + k_u * t) * sin_alpha);
        let q = if q.is_finite() { q.clamp(-1.0, 1.0) } else { 1.0 };
        let c_sub = a * q + orthonormal(c, a) * (1.0 - q * q).max(0.0).sqrt();
        let z = 1.0 - u.y * (1.0 - c_sub.dot(b));
        b * z + orthonormal(c_sub, b) * (1.0 - z * z).max(0.0).sqrt()
    }

    /// The numbers for which [`SphericalTriangle::sample`] gives direction `w` (inside the
    /// triangle): the share of the area of the sub-triangle a b c', where the great
    /// circle through b and `w` crosses the side a c, and the position along the arc.
    #[inline]
    pub fn invert(&self, w: Vec3) -> Vec2 {
        let (a, b, c) = (self.a, self.b, self.c);
        let mut c_sub = b.cross(w).cross(c.cross(a)).normalize_or_zero();
        if c_sub.dot(a + c) < 0.0 {
            c_sub = -c_sub;
        }
        let ux = if c_sub == Vec3::ZERO { 0.0 } else { triangle_solid_angle(a, b, c_sub) / self.area };
        let span = 1.0 - c_sub.dot(b);
        let uy = if span > 0.0 { (1.0 - w.dot(b)) / span } else { 0.0 };
        Vec2::new(ux.clamp(0.0, 1.0), uy.clamp(0.0, 1.0))
    }
}

/// A rectangle as seen from a point: Urena et al.'s frame, with the rectangle in the
/// plane z = z0 < 0 and spanning [x0, x1] x [y0, y1].
#[derive(Clone, Copy, Debug)]
pub struct SphericalRectangle {
    o: Vec3,
    x: Vec3,
    y: Vec3,
    z: Vec3,
    z0: f32,
    x0: f32,
    x1: f32,
    y0: f32,
    y1: f32,
    b0: f32,
    b1: f32,
    k: f32,
    /// The solid angle it subtends.
    pub area: f32,
}

impl SphericalRectangle {
    /// The rectangle with corner `s` and perpendicular sides `ex`, `ey`, seen from `o`;
    /// None when `o` lies in its plane or it is degenerate.
    pub fn new(o: Vec3, s: Vec3, ex: Vec3, ey: Vec3) -> Option<SphericalRectangle> {
        let (lx, ly) = (ex.length(), ey.length());
        if !(lx > 0.0 && ly > 0.0) {
            return None;
        }
        let (x, y) = (ex / lx, ey / ly);
        let mut z = x.cross(y);
        let d = s - o;
        let mut z0 = d.dot(z);
        if z0 > 0.0 {
            z = -z;
            z0 = -z0;
        }
        if z0 == 0.0 {
            return None;
        }
        let (x0, y0) = (d.dot(x), d.dot(y));
        let (x1, y1) = (x0 + lx, y0 + ly);
        // The corners in the local frame, and the normals of the planes through o and
        // each side; the solid angle is the angle excess of the four angles between them.
        let v00 = Vec3::new(x0, y0, z0);
        let v01 = Vec3::new(x0, y1, z0);
        let v10 = Vec3::new(x1, y0, z0);
        let v11 = Vec3::new(x1, y1, z0);
        let n0 = v00.cross(v10).normalize_or_zero();
        let n1 = v10.cross(v11).normalize_or_zero();
        let n2 = v11.cross(v01).normalize_or_zero();
        let n3 = v01.cross(v00).normalize_or_zero();
        let g0 = angle_between(n0, -n1);
        let g1 = angle_between(n1, -n2);
        let g2 = angle_between(n2, -n3);
        let g3 = angle_between(n3, -n0);
        let k = 2.0 * PI - g2 - g3;
        let area = g0 + g1 - k;
        (area > 0.0 && area.is_finite()).then_some(SphericalRectangle {
            o,
            x,
            y,
            z,
            z0,
            x0,
            x1,
            y0,
            y1,
            b0: n0.z,
            b1: n2.z,
            k,
            area,
        })
    }

    /// A point of the rectangle whose direction from `o` is uniformly distributed over
    /// the solid angle (density 1 / `area`): `u.x` chooses the x that cuts off its share
    /// of the solid angle, `u.y` the y along that line, uniform in the height of its
    /// projection onto the unit sphere.
    pub fn sample(&self, u: Vec2) -> Vec3 {
        let au = u.x * self.area + self.k;
        let (sin_au, cos_au) = au.sin_cos();
        let fu = (cos_au * self.b0 - self.b1) / sin_au;
        let cu = (1.0 / (fu * fu + self.b0 * self.b0).sqrt()).copysign(fu).clamp(-1.0, 1.0);
        let xu = -(cu * self.z0) / (1.0 - cu * cu).max(0.0).sqrt();
        let xu = if xu.is_nan() { self.x0 } else { xu.clamp(self.x0, self.x1) };
        let d2 = xu * xu + self.z0 * self.z0;
        let d = d2.sqrt();
        let h0 = self.y0 / (d2 + self.y0 * self.y0).sqrt();
        let h1 = self.y1 / (d2 + self.y1 * self.y1).sqrt();
        let hv = h0 + u.y * (h1 - h0);
        let hv2 = hv * hv;
        let yv =
            if hv2 < 1.0 - 1e-6 { (hv * d / (1.0 - hv2).sqrt()).clamp(self.y0, self.y1) } else { self.y1 };
        self.o + self.x * xu + self.y * yv + self.z * self.z0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;

    #[test]
    fn solid_angles_agree() {
        // One octant of the sphere: pi / 2.
        let t = SphericalTriangle::new(Vec3::X, Vec3::Y, Vec3::Z).unwrap();
        assert!((t.area - PI / 2.0).abs() < 1e-5, "{}", t.area);
        assert!((triangle_solid_angle(Vec3::X, Vec3::Y, Vec3::Z) - PI / 2.0).abs() < 1e-5);
        // A square seen from a point over its centre at the distance of its half-side:
        // a sixth of the sphere (a cube's face from its centre).
        let r = SphericalRectangle::new(Vec3::ZERO, Vec3::new(-1.0, -1.0, 1.0), Vec3::X * 2.0, Vec3::Y * 2.0);
        assert!((r.unwrap().area - 4.0 * PI / 6.0).abs() < 1e-4);
    }

    #[test]
    fn triangle_inverse_undoes_the_sample() {
        let mut rng = Rng::new(1, 2, 3);
        for _ in 0..200 {
            let corners: [Vec3; 3] = std::array::from_fn(|_| {
                Vec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, 1.0 + rng.uniform()).normalize()
            });
            let Some(t) = SphericalTriangle::new(corners[0], corners[1], corners[2]) else { continue };
            if t.area < 1e-2 {
                continue;
            }
            for _ in 0..20 {
                let u = Vec2::new(0.02 + 0.96 * rng.uniform(), 0.02 + 0.96 * rng.uniform());
                let back = t.invert(t.sample(u));
                assert!((back - u).abs().max_element() < 2e-3, "{u} came back as {back}");
            }
        }
    }
}
