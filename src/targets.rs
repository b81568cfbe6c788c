//! Targets: the shapes with a mirror or a refraction, which the caustics of a scene
//! come from. Light paths of the bidirectional tracer are sent toward them more often
//! than a cosine would ([`Targets::sample_emission_direction`]), and camera bounces are
//! guided toward them (the integrators' `CameraScatter`): the caustics they cast are
//! found from one side only.
//!
//! Each target is a bounding sphere; from a point, the targets appear as cones
//! ([`TargetCones`]), sampled uniformly by solid angle.

use crate::geometry::{Geometry, Prim};
use crate::sampling::{self, Frame, ONE_MINUS_EPS, sphere_cone};
use crate::scene::Material;
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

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

/// The targets of a scene: bounding spheres of the shapes with a mirror or refraction
/// that do not emit, one per shape, or one about them all when there are more than
/// [`MAX_TARGETS`] (of a list set by hand, only the first [`MAX_TARGETS`] are used).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Targets {
    /// The spheres.
    pub spheres: Vec<Target>,
}

impl Targets {
    /// The targets of a scene's shapes.
    pub fn new(geo: &Geometry, materials: &[Material]) -> Targets {
        Targets { spheres: targets_of(geo, materials) }
    }

    /// Whether the scene has no target.
    pub fn is_empty(&self) -> bool {
        self.spheres.is_empty()
    }

    /// The cones of the targets seen from point `p` on the side its normal `n` points
    /// to: those not wholly behind its surface, and not around it.
    pub fn cones(&self, p: Vec3, n: Vec3) -> TargetCones {
        let mut tc = TargetCones::NONE;
        for cone in self.visible_cones(p, n) {
            tc.cones[tc.len] = cone;
            tc.len += 1;
            tc.one_minus_sum += cone.2;
        }
        tc
    }

    /// The cones of [`Targets::cones`], one by one: axis, cosine of the half-angle, and
    /// 1 - that cosine.
    #[inline(always)]
    fn visible_cones(&self, p: Vec3, n: Vec3) -> impl Iterator<Item = (Vec3, f32, f32)> + '_ {
        self.spheres.iter().take(MAX_TARGETS).filter_map(move |t| {
            if (t.center - p).dot(n) <= -t.radius {
                return None;
            }
            let (cos_max, one_minus) = sphere_cone(t.center, t.radius, p)?;
            // A cone too narrow for f32 (a tiny or far target) is left out: its density
            // would be infinite.
            if !(one_minus > 0.0 && one_minus.is_finite()) {
                return None;
            }
            Some(((t.center - p).normalize(), cos_max, one_minus))
        })
    }

    /// A light path's direction from emitter point `p` of normal `ng`, and its density
    /// (solid angle): with probability [`TARGETED_SHARE`] uniform in a target's cone
    /// (chosen by solid angle), otherwise cosine-distributed about `ng`. Points that see
    /// no target use the cosine alone. The direction may leave behind the surface,
    /// where the emitter sends nothing.
    pub fn sample_emission_direction(&self, p: Vec3, ng: Vec3, u: Vec2) -> (Vec3, f32) {
        let tc = self.cones(p, ng);
        let dir = if tc.len == 0 || u.x >= TARGETED_SHARE {
            let ux = if tc.len == 0 { u.x } else { (u.x - TARGETED_SHARE) / (1.0 - TARGETED_SHARE) };
            Frame::new(ng).to_world(sampling::cosine_hemisphere(Vec2::new(ux.min(ONE_MINUS_EPS), u.y)))
        } else {
            tc.sample(Vec2::new(u.x / TARGETED_SHARE, u.y))
        };
        (dir, Self::targeted_pdf_of(&tc, ng, dir))
    }

    /// The density (solid angle) with which [`Targets::sample_emission_direction`] picks
    /// unit direction `w` at emitter point `p` of normal `ng`.
    pub fn emission_direction_pdf(&self, p: Vec3, ng: Vec3, w: Vec3) -> f32 {
        // `targeted_pdf_of` of the cones, counted as they come rather than gathered
        // first: the bidirectional tracer asks this of every light point it connects.
        let (mut len, mut one_minus_sum, mut holding) = (0usize, 0.0f32, 0usize);
        for (axis, cos_max, one_minus) in self.visible_cones(p, ng) {
            len += 1;
            one_minus_sum += one_minus;
            holding += usize::from(w.dot(axis) >= cos_max);
        }
        let cosine = w.dot(ng).max(0.0) * FRAC_1_PI;
        if len == 0 {
            return cosine;
        }
        (1.0 - TARGETED_SHARE) * cosine + TARGETED_SHARE * holding as f32 / (2.0 * PI * one_minus_sum)
    }

    fn targeted_pdf_of(tc: &TargetCones, ng: Vec3, w: Vec3) -> f32 {
        let cosine = w.dot(ng).max(0.0) * FRAC_1_PI;
        if tc.len == 0 {
            return cosine;
        }
        (1.0 - TARGETED_SHARE) * cosine + tc.density(TARGETED_SHARE, w)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;

    /// An emitter point at the origin facing +y, three targets: one in front, one that
    /// overlaps it, one half behind the emitter's plane; and one wholly behind it, which
    /// must be left out.
    fn scene() -> (Targets, Vec3, Vec3) {
        let targets = vec![
            Target { center: Vec3::new(0.3, 1.0, 0.2), radius: 0.3 },
            Target { center: Vec3::new(0.5, 1.1, 0.3), radius: 0.25 },
            Target { center: Vec3::new(-1.0, 0.0, 0.5), radius: 0.4 },
            Target { center: Vec3::new(0.0, -1.0, 0.0), radius: 0.5 },
        ];
        (Targets { spheres: targets }, Vec3::ZERO, Vec3::Y)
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
        let geo = Geometry::new(&scene, &[]);
        Targets::new(&geo, &scene.materials).spheres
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
        let (targets, p, ng) = scene();
        assert_eq!(targets.cones(p, ng).len, 3);
        let total = integrate(|w| targets.emission_direction_pdf(p, ng, w) as f64);
        assert!((total - 1.0).abs() < 2e-3, "{total}");
        // Without targets in view, the density is the cosine's.
        let behind = Targets { spheres: vec![targets.spheres[3]] };
        let w = Vec3::new(0.3, 0.8, 0.1).normalize();
        assert_eq!(behind.emission_direction_pdf(p, ng, w), w.dot(ng) * FRAC_1_PI);
    }

    /// The emission density counted cone by cone is the bits of the one computed from
    /// the gathered cones, at points that see every number of the targets.
    #[test]
    fn emission_densities_are_those_of_the_gathered_cones() {
        let (targets, _, _) = scene();
        let mut rng = Rng::new(5, 6, 7);
        let mut seen = [0usize; MAX_TARGETS + 1];
        for _ in 0..20_000 {
            let p = 2.0 * sampling::uniform_sphere(rng.uniform2()) * rng.uniform();
            let ng = sampling::uniform_sphere(rng.uniform2());
            let w = sampling::uniform_sphere(rng.uniform2());
            let tc = targets.cones(p, ng);
            seen[tc.len] += 1;
            let want = Targets::targeted_pdf_of(&tc, ng, w);
            assert_eq!(targets.emission_direction_pdf(p, ng, w).to_bits(), want.to_bits(), "{p} {ng} {w}");
        }
        assert!(seen[..4].iter().all(|&n| n > 100), "points seeing 0, 1, 2, 3 targets: {seen:?}");
    }

    #[test]
    fn targeted_directions_follow_their_density() {
        // E[g(w) / pdf(w)] over sampled directions is the integral of g, for g zero
        // where the density is: the cosine (pi), and the inside of each cone.
        let (targets, p, ng) = scene();
        let tc = targets.cones(p, ng);
        let mut rng = Rng::new(7, 1, 2);
        let n = 400_000;
        let mut cosine = 0.0f64;
        let mut in_cone = [0.0f64; 3];
        for _ in 0..n {
            let (w, pdf) = targets.sample_emission_direction(p, ng, Vec2::new(rng.uniform(), rng.uniform()));
            assert!((w.length() - 1.0).abs() < 1e-4 && pdf > 0.0);
            assert!((pdf - targets.emission_direction_pdf(p, ng, w)).abs() <= 1e-5 * pdf);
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
