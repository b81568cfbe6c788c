//! Points on one emitter sampled for a receiving point, by the solid angle the emitter
//! subtends there, and the density of that sampling in solid angle.
//!
//! Solid angles below [`MIN_SOLID_ANGLE`] or above [`MAX_SOLID_ANGLE`] are sampled by
//! area instead (the bounds pbrt-v4 uses): there the spherical formulas lose their
//! precision in single floats, and a far emitter's area sampling is nearly as good.

use super::spherical::{SphericalRectangle, SphericalTriangle};
use crate::geometry::shapes::{box_face_normal, box_face_uv, intersect_sphere, sphere_uv};
use crate::geometry::{Aabb, Geometry, Prim, Ray, SurfacePoint};
use crate::sampling::{self, Frame, bilinear_pdf, sample_bilinear, sphere_cone};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Smallest solid angle sampled as such.
pub const MIN_SOLID_ANGLE: f32 = 3e-4;
/// Largest solid angle sampled as such.
pub const MAX_SOLID_ANGLE: f32 = 6.22;

/// An emitter's geometry.
#[derive(Clone, Copy, Debug)]
pub enum EmitterShape {
    /// A sphere: sampled in the cone it subtends.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius.
        radius: f32,
    },
    /// A triangle: sampled as a spherical triangle.
    Triangle {
        /// Corners.
        corners: [Vec3; 3],
        /// Area.
        area: f32,
        /// The normal of its emitting side, and the cosine of the cone that holds it
        /// (-1 where interpolated normals put the emitting side on both).
        axis: Vec3,
        cos_theta_o: f32,
        /// The centre and squared radius of a sphere around it.
        centroid: Vec3,
        radius2: f32,
    },
    /// A box: sampled over the spherical rectangles of the faces that face the receiver.
    Box(Aabb),
}

impl EmitterShape {
    /// Triangle `tri` of shape `i` (a triangle or a mesh).
    pub fn triangle(geo: &Geometry, i: usize, tri: u32) -> EmitterShape {
        let corners = geo.triangle_corners(i, tri).unwrap_or([Vec3::ZERO; 3]);
        let normals = match &geo.prims[i] {
            Prim::Mesh(m) => geo.meshes[*m as usize].normals(tri as usize),
            _ => geo.shading[i].normals,
        };
        let face = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
        let area = 0.5 * face.length();
        let face = face.normalize_or(Vec3::Z);
        // The emitting side is the interpolated normal's (see `Geometry::shade_triangle`):
        // one side wherever the corners' normals agree on it, as interpolation keeps
        // the sign of a linear function.
        let (axis, cos_theta_o) = match normals {
            None => (face, 1.0),
            Some(n) => {
                let side = n.map(|n| face.dot(n));
                if side.iter().all(|&s| s > 0.0) {
                    (face, 1.0)
                } else if side.iter().all(|&s| s < 0.0) {
                    (-face, 1.0)
                } else {
                    (face, -1.0)
                }
            }
        };
        let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
        let radius2 = corners.iter().map(|c| (*c - centroid).length_squared()).fold(0.0, f32::max);
        EmitterShape::Triangle { corners, area, axis, cos_theta_o, centroid, radius2 }
    }

    /// Surface area.
    pub fn area(&self) -> f32 {
        match *self {
            EmitterShape::Sphere { radius, .. } => 4.0 * PI * radius * radius,
            EmitterShape::Triangle { area, .. } => area,
            EmitterShape::Box(b) => 2.0 * b.half_area(),
        }
    }

    /// Its box, and the cone of its normals (axis and cosine).
    pub fn bounds(&self) -> (Aabb, Vec3, f32) {
        match *self {
            EmitterShape::Sphere { center, radius } => {
                (Aabb { min: center - radius, max: center + radius }, Vec3::Z, -1.0)
            }
            EmitterShape::Triangle { corners: c, axis, cos_theta_o, .. } => {
                (Aabb { min: c[0].min(c[1]).min(c[2]), max: c[0].max(c[1]).max(c[2]) }, axis, cos_theta_o)
            }
            EmitterShape::Box(b) => (b, Vec3::Z, -1.0),
        }
    }

    /// A point of the emitter (shape `prim`, triangle `tri`) for the receiver at `p` of
    /// normal `n` (or zero), and its density in solid angle at `p`.
    #[inline]
    pub fn sample(
        &self,
        geo: &Geometry,
        prim: u32,
        tri: u32,
        p: Vec3,
        n: Vec3,
        u: Vec2,
    ) -> Option<(SurfacePoint, f32)> {
        match self {
            &EmitterShape::Sphere { center, radius } => sample_sphere(geo, prim, center, radius, p, u),
            EmitterShape::Triangle { corners, area, centroid, radius2, .. } => {
                let st = spherical_triangle(corners, *centroid, *radius2, p);
                sample_triangle(geo, prim, tri, corners, *area, st, p, n, u)
            }
            EmitterShape::Box(b) => sample_box(geo, prim, b, p, u),
        }
    }

    /// The density in solid angle at `p` (normal `n`) with which [`EmitterShape::sample`]
    /// gives point `q` of the emitter, seen in direction `wi` (toward its emitting side).
    #[inline]
    pub fn pdf(&self, p: Vec3, n: Vec3, q: &SurfacePoint, wi: Vec3) -> f32 {
        match self {
            &EmitterShape::Sphere { center, radius } => {
                // From inside, the sphere is never sampled (its back does not emit).
                sphere_cone(center, radius, p).map_or(0.0, |(_, one_minus)| 1.0 / (2.0 * PI * one_minus))
            }
            EmitterShape::Triangle { corners, area, centroid, radius2, .. } => {
                match spherical_triangle(corners, *centroid, *radius2, p) {
                    Some((st, dirs)) => {
                        let warp = if n == Vec3::ZERO {
                            1.0
                        } else {
                            bilinear_pdf(st.invert(wi), warp_weights(&dirs, n))
                        };
                        warp / st.area
                    }
                    None => area_density(p, q, *area),
                }
            }
            EmitterShape::Box(b) => match facing_faces(b, p) {
                (_, total) if in_range(total) => 1.0 / total,
                _ => area_density(p, q, 2.0 * b.half_area()),
            },
        }
    }
}

#[inline]
fn in_range(solid_angle: f32) -> bool {
    (MIN_SOLID_ANGLE..=MAX_SOLID_ANGLE).contains(&solid_angle)
}

/// The solid-angle density at `p` of area sampling that gave point `q`, on a surface of
/// total area `area`: squared distance over cosine and area.
#[inline]
fn area_density(p: Vec3, q: &SurfacePoint, area: f32) -> f32 {
    let w = q.p - p;
    let d2 = w.length_squared();
    let cos = (w.dot(q.ng)).abs() / d2.sqrt();
    if cos > 0.0 && area > 0.0 { d2 / (cos * area) } else { 0.0 }
}

/// A point in the cone that the sphere subtends from `p`, uniform in solid angle.
fn sample_sphere(
    geo: &Geometry,
    prim: u32,
    center: Vec3,
    radius: f32,
    p: Vec3,
    u: Vec2,
) -> Option<(SurfacePoint, f32)> {
    // From inside, the sphere shows only its back, which does not emit.
    let (_, one_minus) = sphere_cone(center, radius, p)?;
    let to_c = center - p;
    let axis = to_c / to_c.length();
    let wi = Frame::new(axis).to_world(sampling::uniform_cone(u, one_minus));
    let t = intersect_sphere(center, radius, &Ray::new(p, wi)).unwrap_or_else(|| to_c.dot(wi));
    let n = (p + wi * t - center).normalize_or(-axis);
    let point = SurfacePoint {
        p: center + n * radius,
        ng: n,
        ns: n,
        uv: geo.uv(prim as usize, || sphere_uv(n)),
        prim,
        tri: 0,
    };
    Some((point, 1.0 / (2.0 * PI * one_minus)))
}

/// The spherical triangle of `corners` (within `radius2` of `centroid`, squared) seen
/// from `p`, and the unit directions to the corners, when its solid angle is one to
/// sample as such. The cone of the sphere around the triangle bounds its solid angle,
/// so that far triangles are sent to area sampling at the cost of a division.
#[inline]
fn spherical_triangle(
    corners: &[Vec3; 3],
    centroid: Vec3,
    radius2: f32,
    p: Vec3,
) -> Option<(SphericalTriangle, [Vec3; 3])> {
    let d2 = (centroid - p).length_squared();
    if d2 > radius2 && 2.0 * PI * radius2 / d2 < MIN_SOLID_ANGLE {
        // The cone's solid angle is 2 pi (1 - cos) < 2 pi sin^2.
        return None;
    }
    let dirs = corners.map(|c| (c - p).normalize_or_zero());
    let st = SphericalTriangle::new(dirs[0], dirs[1], dirs[2])?;
    in_range(st.area).then_some((st, dirs))
}

/// Weights of the bilinear warp over the spherical triangle's square of numbers: the
/// receiver's cosine toward the corner that each corner of the square maps to ((x, 0)
/// to corner 1, (0, 1) to corner 0, (1, 1) to corner 2; see [`SphericalTriangle::sample`]),
/// kept from zero so that every direction can still be drawn.
#[inline]
fn warp_weights(dirs: &[Vec3; 3], n: Vec3) -> [f32; 4] {
    let w = dirs.map(|d| d.dot(n).abs().max(0.01));
    [w[1], w[1], w[0], w[2]]
}

/// The point of triangle `tri` of shape `prim` at barycentrics `b`.
#[inline]
fn triangle_point(geo: &Geometry, prim: u32, tri: u32, corners: &[Vec3; 3], b: Vec2) -> SurfacePoint {
    let i = prim as usize;
    match &geo.prims[i] {
        Prim::Mesh(m) => geo.mesh_point(i, &geo.meshes[*m as usize], tri, b),
        _ => geo.triangle_point(i, corners, b),
    }
}

/// A point of a triangle for the receiver at `p`: by the spherical triangle, warped
/// toward the cosine at the receiver when it has a normal, or by area.
#[allow(clippy::too_many_arguments)]
#[inline]
fn sample_triangle(
    geo: &Geometry,
    prim: u32,
    tri: u32,
    corners: &[Vec3; 3],
    area: f32,
    spherical: Option<(SphericalTriangle, [Vec3; 3])>,
    p: Vec3,
    n: Vec3,
    u: Vec2,
) -> Option<(SurfacePoint, f32)> {
    let Some((st, dirs)) = spherical else {
        // Uniform barycentrics by the square-root warp.
        let su = u.x.sqrt();
        let point = triangle_point(geo, prim, tri, corners, Vec2::new(su * (1.0 - u.y), su * u.y));
        let pdf = area_density(p, &point, area);
        return Some((point, pdf));
    };
    let warp = (n != Vec3::ZERO).then(|| warp_weights(&dirs, n));
    let d = st.sample(warp.map_or(u, |w| sample_bilinear(u, w)));
    // Where the ray from p along d meets the triangle's plane (Moller and Trumbore).
    let (e1, e2) = (corners[1] - corners[0], corners[2] - corners[0]);
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 {
        return None;
    }
    let tv = p - corners[0];
    let qv = tv.cross(e1);
    let (mut b1, mut b2) = ((tv.dot(pv) / det).max(0.0), (d.dot(qv) / det).max(0.0));
    let sum = b1 + b2;
    if sum > 1.0 {
        (b1, b2) = (b1 / sum, b2 / sum);
    }
    if !(b1.is_finite() && b2.is_finite()) {
        return None;
    }
    let point = triangle_point(geo, prim, tri, corners, Vec2::new(b1, b2));
    // The density of the direction to the point, as `EmitterShape::pdf` gives it (by the
    // inverse map, not the numbers drawn): next-event estimation and the bounces that
    // hit the light weigh it by one and the same function.
    let pdf = match warp {
        None => 1.0 / st.area,
        Some(w) => {
            let to = point.p - p;
            bilinear_pdf(st.invert(to / to.length()), w) / st.area
        }
    };
    Some((point, pdf))
}

/// The faces of box `b` that face `p` (at most three, one per axis), as spherical
/// rectangles with their face numbers, and their total solid angle.
#[inline]
fn facing_faces(b: &Aabb, p: Vec3) -> ([Option<(usize, SphericalRectangle)>; 3], f32) {
    let mut faces = [None; 3];
    let mut total = 0.0;
    let size = b.max - b.min;
    for (axis, face) in faces.iter_mut().enumerate() {
        let f = if p[axis] < b.min[axis] {
            2 * axis
        } else if p[axis] > b.max[axis] {
            2 * axis + 1
        } else {
            continue;
        };
        let (ax, ay) = ((axis + 1) % 3, (axis + 2) % 3);
        let mut corner = b.min;
        corner[axis] = if f % 2 == 1 { b.max[axis] } else { b.min[axis] };
        let (mut ex, mut ey) = (Vec3::ZERO, Vec3::ZERO);
        ex[ax] = size[ax];
        ey[ay] = size[ay];
        if let Some(r) = SphericalRectangle::new(p, corner, ex, ey) {
            total += r.area;
            *face = Some((f, r));
        }
    }
    (faces, total)
}

/// A point of box `b` for the receiver at `p`: uniform over the solid angle of the
/// faces that face it (a face chosen by its share, then its spherical rectangle), or
/// uniform by area over all faces.
#[inline]
fn sample_box(geo: &Geometry, prim: u32, b: &Aabb, p: Vec3, u: Vec2) -> Option<(SurfacePoint, f32)> {
    let (faces, total) = facing_faces(b, p);
    if !in_range(total) {
        let point = geo.sample_area(prim as usize, u);
        let pdf = area_density(p, &point, 2.0 * b.half_area());
        return Some((point, pdf));
    }
    let mut x = u.x * total;
    let mut chosen = None;
    for (f, r) in faces.iter().flatten() {
        chosen = Some((*f, r, x / r.area));
        if x < r.area {
            break;
        }
        x -= r.area;
    }
    let (f, r, ux) = chosen?;
    let mut q = r.sample(Vec2::new(ux.clamp(0.0, sampling::ONE_MINUS_EPS), u.y)).clamp(b.min, b.max);
    // Exactly on the face's plane.
    q[f / 2] = if f % 2 == 1 { b.max[f / 2] } else { b.min[f / 2] };
    let ng = box_face_normal(f);
    let point =
        SurfacePoint { p: q, ng, ns: ng, uv: geo.uv(prim as usize, || box_face_uv(b, f, q)), prim, tri: 0 };
    Some((point, 1.0 / total))
}
