//! Emitters: every shape whose material emits. Lights are chosen by power; spheres are
//! sampled by the solid angle they subtend, triangles and boxes by area.
//!
//! Light paths leave an emitter point in a cosine-distributed direction, or, for the
//! bidirectional tracer, from a mixture that sends some of them toward the shapes with
//! a mirror or refraction ([`Lights::sample_targeted_direction`]): the caustics those
//! shapes cast can be found only from the light side.

use crate::base::Rgb;
use crate::geometry::shapes::intersect_sphere;
use crate::geometry::{Geometry, Prim, Ray, SurfacePoint};
use crate::sampling::{self, Distribution1D, Frame, ONE_MINUS_EPS};
use crate::scene::Material;
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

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

/// The cone a sphere subtends from `p`: the cosine of its half-angle and 1 minus that
/// cosine (its solid angle over 2 pi), or None when `p` is inside (or on) the sphere.
fn sphere_cone(center: Vec3, radius: f32, p: Vec3) -> Option<(f32, f32)> {
    let d2 = (center - p).length_squared();
    if !(d2 > radius * radius * 1.0001) {
        return None;
    }
    let sin2 = radius * radius / d2;
    let cos_max = (1.0 - sin2).max(0.0).sqrt();
    // 1 - cos_max written as sin^2 / (1 + cos_max), which keeps precision for far spheres.
    Some((cos_max, sin2 / (1.0 + cos_max)))
}

/// The share of targeted light-path directions, at emitter points that see a target.
pub const TARGETED_SHARE: f32 = 0.7;

/// At most this many shapes are targeted one by one; more are targeted as one sphere
/// about them all.
pub const MAX_TARGETS: usize = 8;

/// A bounding sphere of shapes that light paths are sent toward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Centre.
    pub center: Vec3,
    /// Radius.
    pub radius: f32,
}

/// The cones in which the targets appear from a point: each with its axis, the cosine
/// of its half-angle and 1 - that cosine (its solid angle over 2 pi).
#[derive(Clone, Copy, Debug)]
pub struct TargetCones {
    cones: [(Vec3, f32, f32); MAX_TARGETS],
    len: usize,
    /// The sum of their solid angles over 2 pi.
    one_minus_sum: f32,
}

impl TargetCones {
    /// No cones (a point that sees no target, or a scene without targets).
    pub const NONE: TargetCones =
        TargetCones { cones: [(Vec3::ZERO, 0.0, 0.0); MAX_TARGETS], len: 0, one_minus_sum: 0.0 };

    /// Whether no target is seen.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// A direction uniform in the union of the cones, counted with multiplicity where
    /// they overlap: `u.x` picks a cone by solid angle (what is left of it and `u.y`
    /// place the direction in the cone). Not for empty cones.
    pub fn sample(&self, u: Vec2) -> Vec3 {
        let mut x = u.x * self.one_minus_sum;
        let mut k = 0;
        while k + 1 < self.len && x >= self.cones[k].2 {
            x -= self.cones[k].2;
            k += 1;
        }
        let (axis, _, one_minus) = self.cones[k];
        let ux = (x / one_minus).clamp(0.0, ONE_MINUS_EPS);
        Frame::new(axis).to_world(sampling::uniform_cone(Vec2::new(ux, u.y), one_minus))
    }

    /// `share` times the density (solid angle) with which [`TargetCones::sample`] picks
    /// unit direction `w`: each cone is chosen with probability solid_k / solid and
    /// samples `w` with density 1 / solid_k when it holds `w`.
    pub fn density(&self, share: f32, w: Vec3) -> f32 {
        if self.len == 0 {
            return 0.0;
        }
        let holding =
            self.cones[..self.len].iter().filter(|(axis, cos_max, _)| w.dot(*axis) >= *cos_max).count();
        share * holding as f32 / (2.0 * PI * self.one_minus_sum)
    }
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
    /// Bounding spheres of the shapes with a mirror or refraction that do not emit: one
    /// per shape, or one about them all when there are more than [`MAX_TARGETS`] (of a
    /// list set by hand, only the first [`MAX_TARGETS`] are used).
    pub targets: Vec<Target>,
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
        let targets = targets_of(geo, materials);
        Lights { lights, choice, of_prim, targets }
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
        let li = match self.of_prim.get(q.prim as usize) {
            Some(&l) if l != u32::MAX => l as usize,
            _ => return 0.0,
        };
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

    /// Samples a light by power, a point on it by area and a direction by
    /// [`Lights::sample_targeted_direction`] (the bidirectional tracer's light paths).
    pub fn sample_targeted_emission(
        &self,
        geo: &Geometry,
        u_choice: f32,
        u_pos: Vec2,
        u_dir: Vec2,
    ) -> Option<EmissionSample> {
        let (li, pick) = self.choice.sample(u_choice)?;
        let light = &self.lights[li];
        let point = geo.sample_area(light.prim as usize, u_pos);
        let (dir, pdf_dir) = self.sample_targeted_direction(point.p, point.ng, u_dir);
        Some(EmissionSample {
            light: li,
            point,
            dir,
            radiance: light.emission,
            pdf_area: pick / light.area,
            pdf_dir,
        })
    }

    /// For light `li`, chosen with probability `pick`: a point on it by area and a
    /// cosine-distributed direction (the backward tracer's light paths).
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

/// The bounding spheres of the non-emitting shapes whose material has a delta lobe: one
/// per shape, or one about them all when there are more than [`MAX_TARGETS`].
fn targets_of(geo: &Geometry, materials: &[Material]) -> Vec<Target> {
    let shapes: Vec<usize> = (0..geo.prims.len())
        .filter(|&i| {
            let m = &materials[geo.material[i] as usize];
            m.has_delta_lobe() && !m.is_emissive()
        })
        .collect();
    let sphere_of =
        |min: Vec3, max: Vec3| Target { center: 0.5 * (min + max), radius: 0.5 * (max - min).length() };
    let target = |i: usize| match geo.prims[i] {
        Prim::Sphere { center, radius } => Target { center, radius },
        _ => {
            let b = geo.bounds(i);
            sphere_of(b.min, b.max)
        }
    };
    let targets: Vec<Target> = if shapes.len() <= MAX_TARGETS {
        shapes.iter().map(|&i| target(i)).collect()
    } else {
        let (min, max) = shapes.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &i| {
            let b = geo.bounds(i);
            (lo.min(b.min), hi.max(b.max))
        });
        vec![sphere_of(min, max)]
    };
    targets.into_iter().filter(|t| t.center.is_finite() && t.radius.is_finite() && t.radius > 0.0).collect()
}

impl Lights {
    /// The cones of the targets seen from point `p` on the side its normal `n` points
    /// to: those not wholly behind its surface, and not around it.
    pub fn target_cones(&self, p: Vec3, n: Vec3) -> TargetCones {
        let mut tc = TargetCones::NONE;
        for t in self.targets.iter().take(MAX_TARGETS) {
            if (t.center - p).dot(n) <= -t.radius {
                continue;
            }
            let Some((cos_max, one_minus)) = sphere_cone(t.center, t.radius, p) else { continue };
            // A cone too narrow for f32 (a tiny or far target) is left out: its density
            // would be infinite.
            if !(one_minus > 0.0 && one_minus.is_finite()) {
                continue;
            }
            let axis = (t.center - p).normalize();
            tc.cones[tc.len] = (axis, cos_max, one_minus);
            tc.len += 1;
            tc.one_minus_sum += one_minus;
        }
        tc
    }

    /// A light path's direction from emitter point `p` of normal `ng`, and its density
    /// (solid angle): with probability [`TARGETED_SHARE`] uniform in a target's cone
    /// (chosen by solid angle), otherwise cosine-distributed about `ng`. Points that see
    /// no target use the cosine alone. The direction may leave behind the surface,
    /// where the emitter sends nothing.
    pub fn sample_targeted_direction(&self, p: Vec3, ng: Vec3, u: Vec2) -> (Vec3, f32) {
        let tc = self.target_cones(p, ng);
        let dir = if tc.len == 0 || u.x >= TARGETED_SHARE {
            let ux = if tc.len == 0 { u.x } else { (u.x - TARGETED_SHARE) / (1.0 - TARGETED_SHARE) };
            Frame::new(ng).to_world(sampling::cosine_hemisphere(Vec2::new(ux.min(ONE_MINUS_EPS), u.y)))
        } else {
            tc.sample(Vec2::new(u.x / TARGETED_SHARE, u.y))
        };
        (dir, Self::targeted_pdf_of(&tc, ng, dir))
    }

    /// The density (solid angle) with which [`Lights::sample_targeted_direction`] picks
    /// unit direction `w` at emitter point `p` of normal `ng`.
    pub fn targeted_direction_pdf(&self, p: Vec3, ng: Vec3, w: Vec3) -> f32 {
        Self::targeted_pdf_of(&self.target_cones(p, ng), ng, w)
    }

    fn targeted_pdf_of(tc: &TargetCones, ng: Vec3, w: Vec3) -> f32 {
        let cosine = w.dot(ng).max(0.0) * FRAC_1_PI;
        if tc.len == 0 {
            return cosine;
        }
        (1.0 - TARGETED_SHARE) * cosine + tc.density(TARGETED_SHARE, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;

    /// An emitter point at the origin facing +y, three targets: one in front, one that
    /// overlaps it, one half behind the emitter's plane; and one wholly behind it, which
    /// must be left out.
    fn scene() -> (Lights, Vec3, Vec3) {
        let targets = vec![
            Target { center: Vec3::new(0.3, 1.0, 0.2), radius: 0.3 },
            Target { center: Vec3::new(0.5, 1.1, 0.3), radius: 0.25 },
            Target { center: Vec3::new(-1.0, 0.0, 0.5), radius: 0.4 },
            Target { center: Vec3::new(0.0, -1.0, 0.0), radius: 0.5 },
        ];
        (Lights { targets, ..Lights::default() }, Vec3::ZERO, Vec3::Y)
    }

    /// The integral of `g` over the sphere of directions, by the midpoint rule in
    /// (cos theta, phi), which is uniform in solid angle.
    fn integrate(g: impl Fn(Vec3) -> f64) -> f64 {
        let (nz, nphi) = (1000, 2000);
        let mut sum = 0.0;
        for i in 0..nz {
            let z = -1.0 + 2.0 * (i as f64 + 0.5) / nz as f64;
            let r = (1.0 - z * z).sqrt();
            for j in 0..nphi {
                let phi = 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / nphi as f64;
                sum += g(Vec3::new((r * phi.cos()) as f32, z as f32, (r * phi.sin()) as f32));
            }
        }
        sum * 4.0 * std::f64::consts::PI / (nz * nphi) as f64
    }

    /// The targets of a scene of four materials (emitting, mirror, glass, glossy), an
    /// emitting sphere and `shapes`.
    fn targets(shapes: &str) -> Vec<Target> {
        let text = format!(
            "#camera 0 0 5  0 0 -1  0 1 0  0.5\n#material\n 0 0 0 0 0 0 0\n 5 5 5\n 0 0 0 0 0 0 0\n 0 0 0 0 0 0 0\n 0 1 -1\n\
             #material\n 0 0 0 0.9 0.9 0.9 100000\n 0 0 0\n 0 0 0 0.9 0.9 0.9 100000\n 0 0 0 0 0 0 0\n 0 1 -1\n\
             #material\n 0 0 0 0 0 0 0\n 0 0 0\n 0 0 0 0 0 0 0\n 0 0 0 1 1 1 100000\n 1 1.5 -1\n\
             #material\n 0.5 0.5 0.5 0.4 0.4 0.4 50\n 0 0 0\n 0.5 0.5 0.5 0.4 0.4 0.4 50\n 0 0 0 0 0 0 0\n 0 1 -1\n\
             #shape_sphere 0 0 3 0 0.2\n{shapes}"
        );
        let scene = crate::scene::parse(&text, std::path::Path::new(".")).expect("a valid scene");
        let geo = Geometry::new(&scene);
        Lights::new(&geo, &scene.materials).targets
    }

    #[test]
    fn mirrors_and_glass_are_targets_and_nothing_else() {
        // The emitting sphere, the glossy one and the diffuse box are not targets; the
        // mirror and the glass sphere are, as they are.
        let t =
            targets("#shape_sphere 1 -1 0 0 0.5\n#shape_sphere 2 1 0 0 0.25\n#shape_sphere 3 0 -1 0 0.5\n");
        assert_eq!(
            t,
            vec![
                Target { center: Vec3::new(-1.0, 0.0, 0.0), radius: 0.5 },
                Target { center: Vec3::new(1.0, 0.0, 0.0), radius: 0.25 }
            ]
        );
        // A mirror box is targeted by the sphere about its bounds.
        let t = targets("#shape_box 1 0 0 0 2 2 2\n");
        assert_eq!(t.len(), 1);
        assert!((t[0].radius - 3.0f32.sqrt()).abs() < 1e-6 && t[0].center.length() < 1e-6, "{t:?}");
        // More than MAX_TARGETS shapes share one sphere about them all.
        let many: String =
            (0..=MAX_TARGETS).map(|i| format!("#shape_sphere 2 {} 0 0 0.5\n", 2 * i)).collect();
        let t = targets(&many);
        assert_eq!(t.len(), 1);
        let last = 2.0 * MAX_TARGETS as f32;
        assert!((t[0].center.x - last / 2.0).abs() < 1e-5, "{t:?}");
        assert!(t[0].radius >= last / 2.0 + 0.5, "{t:?}");
    }

    #[test]
    fn targeted_direction_pdf_integrates_to_one() {
        let (lights, p, ng) = scene();
        assert_eq!(lights.target_cones(p, ng).len, 3);
        let total = integrate(|w| lights.targeted_direction_pdf(p, ng, w) as f64);
        assert!((total - 1.0).abs() < 2e-3, "{total}");
        // Without targets in view, the density is the cosine's.
        let behind = Lights { targets: vec![lights.targets[3]], ..Lights::default() };
        let w = Vec3::new(0.3, 0.8, 0.1).normalize();
        assert_eq!(behind.targeted_direction_pdf(p, ng, w), w.dot(ng) * FRAC_1_PI);
    }

    #[test]
    fn targeted_directions_follow_their_density() {
        // E[g(w) / pdf(w)] over sampled directions is the integral of g, for g zero
        // where the density is: the cosine (pi), and the inside of each cone.
        let (lights, p, ng) = scene();
        let tc = lights.target_cones(p, ng);
        let mut rng = Rng::new(7, 1, 2);
        let n = 400_000;
        let mut cosine = 0.0f64;
        let mut in_cone = [0.0f64; 3];
        for _ in 0..n {
            let (w, pdf) = lights.sample_targeted_direction(p, ng, Vec2::new(rng.uniform(), rng.uniform()));
            assert!((w.length() - 1.0).abs() < 1e-4 && pdf > 0.0);
            assert!((pdf - lights.targeted_direction_pdf(p, ng, w)).abs() <= 1e-5 * pdf);
            cosine += w.dot(ng).max(0.0) as f64 / pdf as f64;
            for (k, (axis, cos_max, _)) in tc.cones[..3].iter().enumerate() {
                if w.dot(*axis) >= *cos_max {
                    in_cone[k] += 1.0 / pdf as f64;
                }
            }
        }
        let cosine = cosine / n as f64;
        assert!((cosine / std::f64::consts::PI - 1.0).abs() < 0.01, "{cosine}");
        for (k, (_, _, one_minus)) in tc.cones[..3].iter().enumerate() {
            let solid = 2.0 * std::f64::consts::PI * *one_minus as f64;
            let est = in_cone[k] / n as f64;
            assert!((est / solid - 1.0).abs() < 0.01, "cone {k}: {est} against {solid}");
        }
    }
}
