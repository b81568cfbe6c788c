//! Emitters: every shape whose material emits. Lights are chosen by power; for
//! next-event estimation spheres are sampled by the solid angle they subtend, triangles
//! and boxes by area. Light paths start at a point chosen by power and area
//! ([`Lights::sample_origin`]); their directions are the integrators' choice (a cosine,
//! or the targeted mixture of [`crate::targets`]).

use crate::base::Rgb;
use crate::geometry::shapes::intersect_sphere;
use crate::geometry::{Geometry, Prim, Ray, SurfacePoint};
use crate::sampling::{self, Distribution1D, Frame, sphere_cone};
use crate::scene::Material;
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

/// A light path's first vertex: a point on a light.
#[derive(Clone, Copy, Debug)]
pub struct LightOrigin {
    /// Index of the light.
    pub light: usize,
    /// The point.
    pub point: SurfacePoint,
    /// Radiance emitted there (on the side its normal points to).
    pub radiance: Rgb,
    /// Density of the point in area, the choice of light included.
    pub pdf_area: f32,
}

/// All lights of a scene.
#[derive(Clone, Debug, Default)]
pub struct Lights {
    /// The lights.
    pub lights: Vec<Light>,
    /// Choice of light, by power.
    choice: Distribution1D,
    /// Light index of each shape, or `u32::MAX`.
    of_prim: Vec<u32>,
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

    /// Number of lights.
    pub fn len(&self) -> usize {
        self.lights.len()
    }

    /// The light of shape `prim`, if it emits.
    #[inline(always)]
    pub fn of_shape(&self, prim: u32) -> Option<usize> {
        match self.of_prim.get(prim as usize) {
            Some(&l) if l != u32::MAX => Some(l as usize),
            _ => None,
        }
    }

    /// Radiance leaving the emitter at `sp` toward direction `w` (pointing away).
    pub fn emitted(&self, sp: &SurfacePoint, w: Vec3) -> Rgb {
        match self.of_shape(sp.prim) {
            Some(l) if w.dot(sp.ng) > 0.0 => self.lights[l].emission,
            _ => Rgb::ZERO,
        }
    }

    /// The choice of light, by power.
    pub fn choice(&self) -> &Distribution1D {
        &self.choice
    }

    /// A light chosen by power with `u`, and the probability of choosing it.
    #[inline(always)]
    pub fn choose(&self, u: f32) -> Option<(usize, f32)> {
        self.choice.sample(u)
    }

    /// Samples a point on a light as seen from `p`.
    pub fn sample(&self, geo: &Geometry, p: Vec3, u_choice: f32, u: Vec2) -> Option<LightSample> {
        let (li, pick) = self.choice.sample(u_choice)?;
        let light = &self.lights[li];
        let i = light.prim as usize;
        if let Prim::Sphere { center, radius } = geo.prims[i] {
            let to_c = center - p;
            if let Some((_, one_minus)) = sphere_cone(center, radius, p) {
                let axis = to_c / to_c.length();
                let wi = Frame::new(axis).to_world(sampling::uniform_cone(u, one_minus));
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
                    tri: 0,
                };
                let w = q - p;
                let dist = w.length();
                return Some(LightSample {
                    point,
                    wi: w / dist,
                    dist,
                    radiance: light.emission,
                    pdf: pick / (2.0 * PI * one_minus),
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
        let Some(li) = self.of_shape(q.prim) else { return 0.0 };
        let light = &self.lights[li];
        let pick = self.choice.pmf(li);
        if let Prim::Sphere { center, radius } = geo.prims[q.prim as usize] {
            // From inside, the sphere is never sampled (its back does not emit).
            return sphere_cone(center, radius, p)
                .map_or(0.0, |(_, one_minus)| pick / (2.0 * PI * one_minus));
        }
        let dist2 = (q.p - p).length_squared();
        let cos_l = -wi.dot(q.ng);
        if cos_l <= 0.0 {
            return 0.0;
        }
        pick * dist2 / (cos_l * light.area)
    }

    /// A light path's first vertex: a light chosen by power and a point on it by area.
    pub fn sample_origin(&self, geo: &Geometry, u_choice: f32, u_pos: Vec2) -> Option<LightOrigin> {
        let (li, pick) = self.choice.sample(u_choice)?;
        Some(self.origin_on(geo, li, pick, u_pos))
    }

    /// A point by area on light `li`, the light being chosen with probability `pick`.
    pub fn origin_on(&self, geo: &Geometry, li: usize, pick: f32, u_pos: Vec2) -> LightOrigin {
        let light = &self.lights[li];
        let point = geo.sample_area(light.prim as usize, u_pos);
        LightOrigin { light: li, point, radiance: light.emission, pdf_area: pick / light.area }
    }

    /// The area density with which [`Lights::sample_origin`] picks emitter point `sp`
    /// (zero where nothing emits).
    pub fn origin_pdf(&self, sp: &SurfacePoint) -> f32 {
        self.of_shape(sp.prim).map_or(0.0, |li| self.choice.pmf(li) / self.lights[li].area)
    }
}

/// A cosine-distributed direction about `n` and its density (solid angle): how light
/// leaves a diffuse emitter.
pub fn cosine_emission(n: Vec3, u: Vec2) -> (Vec3, f32) {
    let local = sampling::cosine_hemisphere(u);
    (Frame::new(n).to_world(local), local.z / PI)
}
