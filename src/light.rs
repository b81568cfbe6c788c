//! Emitters: every shape whose material emits. Lights are chosen by power; spheres are
//! sampled by the solid angle they subtend, triangles and boxes by area.

use crate::geometry::shapes::intersect_sphere;
use crate::geometry::{Geometry, Prim, Ray, SurfacePoint};
use crate::sampling::{self, Distribution1D, Frame};
use crate::scene::{Material, Rgb};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// One emitting shape.
#[derive(Clone, Copy, Debug)]
pub struct Light {
    /// Shape index.
    pub prim: u32,
    /// Emitted radiance.
    pub emission: Rgb,
    /// Surface area.
    pub area: f32,
}

impl Light {
    /// Emitted power per channel: pi * radiance * area.
    pub fn power(&self) -> Rgb {
        PI * self.emission * self.area
    }
}

/// A point sampled on a light for next-event estimation.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// The point on the light.
    pub point: SurfacePoint,
    /// Unit direction from the reference point to it.
    pub wi: Vec3,
    /// Distance from the reference point.
    pub dist: f32,
    /// Radiance emitted toward the reference point.
    pub radiance: Rgb,
    /// Density in solid angle at the reference point, including the choice of light.
    pub pdf: f32,
}

/// A light path's first vertex and direction, for the backward and bidirectional
/// integrators.
#[derive(Clone, Copy, Debug)]
pub struct EmissionSample {
    /// Index into [`Lights::lights`].
    pub light: usize,
    /// Point on the light.
    pub point: SurfacePoint,
    /// Direction of emission (cosine-distributed about the emitting normal).
    pub dir: Vec3,
    /// Emitted radiance.
    pub radiance: Rgb,
    /// Density of the point in area (including the choice of light).
    pub pdf_area: f32,
    /// Density of the direction in solid angle.
    pub pdf_dir: f32,
}

/// The cone a sphere subtends from `p`: the cosine of its half-angle and its solid
/// angle, or None when `p` is inside (or on) the sphere.
fn sphere_cone(center: Vec3, radius: f32, p: Vec3) -> Option<(f32, f32)> {
    let d2 = (center - p).length_squared();
    if !(d2 > radius * radius * 1.0001) {
        return None;
    }
    let sin2 = radius * radius / d2;
    let cos_max = (1.0 - sin2).max(0.0).sqrt();
    // 1 - cos_max written as sin^2 / (1 + cos_max), which keeps precision for far spheres.
    Some((cos_max, 2.0 * PI * (sin2 / (1.0 + cos_max))))
}

/// All lights of a scene.
#[derive(Clone, Debug, Default)]
pub struct Lights {
    /// The lights.
    pub lights: Vec<Light>,
    /// Choice of light, by power.
    pub choice: Distribution1D,
    /// Light index of each shape, or `u32::MAX`.
    pub of_prim: Vec<u32>,
}

impl Lights {
    /// Every shape whose material emits.
    pub fn new(geo: &Geometry, materials: &[Material]) -> Lights {
        let mut lights = Vec::new();
        let mut of_prim = vec![u32::MAX; geo.prims.len()];
        for i in 0..geo.prims.len() {
            let m = &materials[geo.material[i] as usize];
            let area = geo.area(i);
            if m.is_emissive() && area > 0.0 && area.is_finite() {
                of_prim[i] = lights.len() as u32;
                lights.push(Light { prim: i as u32, emission: m.emission, area });
            }
        }
        let choice = Distribution1D::new(lights.iter().map(|l: &Light| {
            let p = l.power();
            ((p.x + p.y + p.z) / 3.0) as f64
        }));
        Lights { lights, choice, of_prim }
    }

    /// Whether the scene has any light.
    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }

    /// Radiance leaving the emitter at `sp` toward direction `w` (pointing away).
    pub fn emitted(&self, sp: &SurfacePoint, w: Vec3) -> Rgb {
        match self.of_prim.get(sp.prim as usize) {
            Some(&l) if l != u32::MAX && w.dot(sp.ng) > 0.0 => self.lights[l as usize].emission,
            _ => Rgb::ZERO,
        }
    }

    /// Samples a point on a light as seen from `p`.
    pub fn sample(&self, geo: &Geometry, p: Vec3, u_choice: f32, u: Vec2) -> Option<LightSample> {
        let (li, pick) = self.choice.sample(u_choice)?;
        let light = &self.lights[li];
        let i = light.prim as usize;
        if let Prim::Sphere { center, radius } = geo.prims[i] {
            let to_c = center - p;
            if let Some((cos_max, solid)) = sphere_cone(center, radius, p) {
                let axis = to_c / to_c.length();
                let wi = Frame::new(axis).to_world(sampling::uniform_cone(u, cos_max));
                let t = intersect_sphere(center, radius, &Ray::new(p, wi))
                    .unwrap_or_else(|| (center - p).dot(wi));
                let n = (p + wi * t - center).normalize_or(-axis);
                let q = center + n * radius;
                let point = SurfacePoint {
                    p: q,
                    ng: n,
                    ns: n,
                    uv: geo.uv(i, || crate::geometry::shapes::sphere_uv(n)),
                    prim: light.prim,
                };
                let w = q - p;
                let dist = w.length();
                return Some(LightSample {
                    point,
                    wi: w / dist,
                    dist,
                    radiance: light.emission,
                    pdf: pick / solid,
                });
            }
            // From inside, the sphere shows only its back, which does not emit.
            return None;
        }
        let point = geo.sample_area(i, u);
        let w = point.p - p;
        let dist2 = w.length_squared();
        let dist = dist2.sqrt();
        if dist == 0.0 {
            return None;
        }
        let wi = w / dist;
        let cos_l = -wi.dot(point.ng);
        if cos_l <= 0.0 {
            return None;
        }
        let pdf = pick * dist2 / (cos_l * light.area);
        Some(LightSample { point, wi, dist, radiance: light.emission, pdf })
    }

    /// Density (solid angle at `p`) with which [`Lights::sample`] picks point `q` of the
    /// light hit in direction `wi`.
    pub fn pdf(&self, geo: &Geometry, p: Vec3, q: &SurfacePoint, wi: Vec3) -> f32 {
        let li = match self.of_prim.get(q.prim as usize) {
            Some(&l) if l != u32::MAX => l as usize,
            _ => return 0.0,
        };
        let light = &self.lights[li];
        let pick = self.choice.pmf(li);
        if let Prim::Sphere { center, radius } = geo.prims[q.prim as usize] {
            // From inside, the sphere is never sampled (its back does not emit).
            return sphere_cone(center, radius, p).map_or(0.0, |(_, solid)| pick / solid);
        }
        let dist2 = (q.p - p).length_squared();
        let cos_l = -wi.dot(q.ng);
        if cos_l <= 0.0 {
            return 0.0;
        }
        pick * dist2 / (cos_l * light.area)
    }

    /// Samples a light, a point on it by area and a cosine-distributed direction.
    pub fn sample_emission(
        &self,
        geo: &Geometry,
        u_choice: f32,
        u_pos: Vec2,
        u_dir: Vec2,
    ) -> Option<EmissionSample> {
        let (li, pick) = self.choice.sample(u_choice)?;
        Some(self.sample_emission_of(geo, li, pick, u_pos, u_dir))
    }

    /// Like [`Lights::sample_emission`] for a given light chosen with probability `pick`.
    pub fn sample_emission_of(
        &self,
        geo: &Geometry,
        li: usize,
        pick: f32,
        u_pos: Vec2,
        u_dir: Vec2,
    ) -> EmissionSample {
        let light = &self.lights[li];
        let point = geo.sample_area(light.prim as usize, u_pos);
        let local = sampling::cosine_hemisphere(u_dir);
        let dir = Frame::new(point.ng).to_world(local);
        EmissionSample {
            light: li,
            point,
            dir,
            radiance: light.emission,
            pdf_area: pick / light.area,
            pdf_dir: local.z / PI,
        }
    }
}
