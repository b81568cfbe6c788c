//! How camera paths leave a surface: by the BSDF's own sampling, mixed with directions
//! toward the shapes that have a mirror or a refraction (the light's targets, see
//! [`Targets::cones`]).
//!
//! A caustic seen on a diffuse surface (light -> glass or mirror -> diffuse -> camera)
//! is found from the camera side only when the bounce at the diffuse point happens to
//! go to the glass or mirror, and then on to the light. Sending a share of those
//! bounces into the cones of the targets finds it far more often. The mixture's density
//! (one-sample MIS, the balance heuristic) goes into the path's throughput and into
//! every MIS weight that asks how the camera side samples a direction, so the estimate
//! keeps its expectation. Only BSDFs without delta lobes are guided: delta directions
//! have no density to mix.
//!
//! With path guiding ([`crate::guiding`]), a share of the bounces at such BSDFs is drawn
//! from the distribution learned at the point instead, the rest as above: one mixture
//! more, its density in the same places.

use crate::geometry::SurfacePoint;
use crate::guiding::Guide;
use crate::guiding::quadtree::DirTree;
use crate::material::{Bsdf, BsdfSample, TransportMode};
use crate::sampling::ONE_MINUS_EPS;
use crate::targets::{TargetCones, Targets};
use glam::{Vec2, Vec3};

/// The share of guided bounces at a surface point that sees a target. Measured on
/// `cornell-spheres.ray` (see docs/integrators.md).
pub const GUIDED_SHARE: f32 = 0.2;

/// The share of bounces drawn from the learned distribution where there is one (Müller
/// et al. mix half and half; a little less measured better here: docs/integrators.md).
pub const LEARNED_SHARE: f32 = 0.4;

/// The camera side's direction sampling at one surface vertex, for a path arriving
/// from `wo`.
// An enum, so that the unguided case (every vertex of a scene without mirrors or
// glass) writes a tag rather than the cones' 170 bytes.
#[derive(Clone, Copy, Debug)]
pub enum CameraScatter<'g> {
    /// By the BSDF alone.
    Unguided,
    /// [`GUIDED_SHARE`] of the directions uniform in these cones, the rest by the BSDF.
    Guided(TargetCones),
    /// [`LEARNED_SHARE`] of the directions from a learned distribution, the rest as
    /// [`CameraScatter::Guided`] with these cones would choose them (by the BSDF alone
    /// when there are none).
    Learned(&'g DirTree, TargetCones),
}

impl<'g> CameraScatter<'g> {
    /// The sampling at `sp` of `bsdf`, the BSDF for a path arriving from `wo`: guided
    /// when `guided` is set, the BSDF has no delta lobe and a target is in view.
    #[inline(always)]
    pub fn new(
        targets: &Targets,
        sp: &SurfacePoint,
        bsdf: &Bsdf,
        wo: Vec3,
        guided: bool,
    ) -> CameraScatter<'g> {
        CameraScatter::with_cones(targets, bsdf, guided, || targets.cones(sp.p, side_normal(sp.ng, wo)))
    }

    /// As [`CameraScatter::new`], with the cones of the targets that `cones` gives (what
    /// [`Targets::cones`] gives at the point, on the side of `wo`; [`side_normal`]),
    /// asked for only where they are needed: a caller that needs them at one vertex for
    /// several strategies computes them once.
    #[inline(always)]
    pub fn with_cones(
        targets: &Targets,
        bsdf: &Bsdf,
        guided: bool,
        cones: impl FnOnce() -> TargetCones,
    ) -> CameraScatter<'g> {
        if !guided || !is_guidable(targets, bsdf) {
            return CameraScatter::Unguided;
        }
        let cones = cones();
        if cones.is_empty() { CameraScatter::Unguided } else { CameraScatter::Guided(cones) }
    }

    /// The same sampling, a share of it from what `guide` learned at `sp` (for a path
    /// arriving from `wo`): where there is a guide that has learned there, and the BSDF
    /// has no delta lobe.
    #[inline(always)]
    pub fn learned(
        self,
        guide: Option<&'g Guide>,
        sp: &SurfacePoint,
        bsdf: &Bsdf,
        wo: Vec3,
    ) -> CameraScatter<'g> {
        let learned =
            guide.filter(|_| !bsdf.has_delta_lobe()).and_then(|g| g.at(g.spot(sp.p, side_normal(sp.ng, wo))));
        let Some(dist) = learned else {
            return self;
        };
        match self {
            CameraScatter::Guided(cones) => CameraScatter::Learned(dist, cones),
            _ => CameraScatter::Learned(dist, TargetCones::NONE),
        }
    }

    /// Whether some directions are guided here (toward targets or by a learned
    /// distribution).
    pub fn is_guided(&self) -> bool {
        !matches!(self, CameraScatter::Unguided)
    }

    /// Whether [`CameraScatter::sample`] uses its `u_lobe`: not for an unguided
    /// Lambertian BSDF, which has no choice to make (its caller may skip the number).
    #[inline(always)]
    pub fn uses_lobe_number(&self, bsdf: &Bsdf) -> bool {
        self.is_guided() || !bsdf.is_lambertian()
    }

    /// A direction for the path: `u_lobe` picks a guided direction or the BSDF's lobe,
    /// `u` places it. The sample's `pdf` is the mixture's density.
    #[inline(always)]
    pub fn sample(&self, bsdf: &Bsdf, wo: Vec3, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
        match self {
            CameraScatter::Unguided => bsdf.sample(wo, u_lobe, u, TransportMode::Radiance),
            CameraScatter::Guided(cones) => sample_guided(cones, bsdf, wo, u_lobe, u),
            CameraScatter::Learned(dist, cones) => sample_learned(dist, cones, bsdf, wo, u_lobe, u),
        }
    }

    /// The density (solid angle) with which [`CameraScatter::sample`] picks `wi` other
    /// than through a delta lobe.
    #[inline(always)]
    pub fn pdf(&self, bsdf: &Bsdf, wo: Vec3, wi: Vec3) -> f32 {
        self.mix(bsdf.pdf(wo, wi, TransportMode::Radiance), wi)
    }

    /// The mixture's density for a direction whose BSDF density is `bsdf_pdf`.
    #[inline(always)]
    pub fn mix(&self, bsdf_pdf: f32, wi: Vec3) -> f32 {
        match self {
            CameraScatter::Unguided => bsdf_pdf,
            CameraScatter::Guided(cones) => mix(cones, bsdf_pdf, wi),
            CameraScatter::Learned(dist, cones) => mix_learned(dist, cones, bsdf_pdf, wi),
        }
    }
}

/// The normal of the side of a surface of geometric normal `ng` that direction `w`
/// points to (`ng` itself for directions in its plane): the side whose targets a path
/// arriving from `w` sees.
#[inline(always)]
pub fn side_normal(ng: Vec3, w: Vec3) -> Vec3 {
    if w.dot(ng) >= 0.0 { ng } else { -ng }
}

/// Whether bounces from `bsdf` are guided where a target is in view: a scene with
/// targets, and a BSDF without delta lobes.
#[inline(always)]
pub fn is_guidable(targets: &Targets, bsdf: &Bsdf) -> bool {
    !targets.is_empty() && !bsdf.has_delta_lobe()
}

/// The density of [`CameraScatter::mix`] where the bounce is guidable
/// ([`is_guidable`]) and `cones` are the targets' cones in view, without making the
/// sampling (which would copy them).
#[inline(always)]
pub fn mix_in(cones: &TargetCones, bsdf_pdf: f32, wi: Vec3) -> f32 {
    if cones.is_empty() { bsdf_pdf } else { mix(cones, bsdf_pdf, wi) }
}

fn mix(cones: &TargetCones, bsdf_pdf: f32, wi: Vec3) -> f32 {
    (1.0 - GUIDED_SHARE) * bsdf_pdf + cones.density(GUIDED_SHARE, wi)
}

// Out of line: unguided vertices pay only the test of the tag.
#[inline(never)]
fn sample_guided(cones: &TargetCones, bsdf: &Bsdf, wo: Vec3, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
    if u_lobe < GUIDED_SHARE {
        let wi = cones.sample(u);
        let f = bsdf.eval(wo, wi, TransportMode::Radiance);
        let pdf = mix(cones, bsdf.pdf(wo, wi, TransportMode::Radiance), wi);
        if f == crate::base::Rgb::ZERO || !(pdf > 0.0) {
            return None;
        }
        let transmitted = wi.dot(bsdf.geometric_normal()) < 0.0;
        return Some(BsdfSample { wi, f, pdf, delta: false, transmitted });
    }
    let u_lobe = ((u_lobe - GUIDED_SHARE) / (1.0 - GUIDED_SHARE)).min(ONE_MINUS_EPS);
    let s = bsdf.sample(wo, u_lobe, u, TransportMode::Radiance)?;
    Some(BsdfSample { pdf: mix(cones, s.pdf, s.wi), ..s })
}

fn mix_learned(dist: &DirTree, cones: &TargetCones, bsdf_pdf: f32, wi: Vec3) -> f32 {
    learned_mix(dist.pdf(wi), mix_in(cones, bsdf_pdf, wi))
}

/// The learned mixture's density from the learned distribution's and the rest's (the
/// cones' mixture, or the BSDF's): the batch computes it in the same order.
#[inline(always)]
pub fn learned_mix(learned_pdf: f32, rest_pdf: f32) -> f32 {
    LEARNED_SHARE * learned_pdf + (1.0 - LEARNED_SHARE) * rest_pdf
}

#[inline(never)]
fn sample_learned(
    dist: &DirTree,
    cones: &TargetCones,
    bsdf: &Bsdf,
    wo: Vec3,
    u_lobe: f32,
    u: Vec2,
) -> Option<BsdfSample> {
    if u_lobe < LEARNED_SHARE {
        let (wi, learned_pdf) = dist.sample(u);
        let f = bsdf.eval(wo, wi, TransportMode::Radiance);
        let pdf = learned_mix(learned_pdf, mix_in(cones, bsdf.pdf(wo, wi, TransportMode::Radiance), wi));
        if f == crate::base::Rgb::ZERO || !(pdf > 0.0) {
            return None;
        }
        let transmitted = wi.dot(bsdf.geometric_normal()) < 0.0;
        return Some(BsdfSample { wi, f, pdf, delta: false, transmitted });
    }
    // The rest as the cones' mixture (or the BSDF) would choose, its density theirs.
    let u_lobe = ((u_lobe - LEARNED_SHARE) / (1.0 - LEARNED_SHARE)).min(ONE_MINUS_EPS);
    let s = if cones.is_empty() {
        bsdf.sample(wo, u_lobe, u, TransportMode::Radiance)?
    } else {
        sample_guided(cones, bsdf, wo, u_lobe, u)?
    };
    Some(BsdfSample { pdf: learned_mix(dist.pdf(s.wi), s.pdf), ..s })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::Rgb;
    use crate::sampler::Rng;
    use crate::sampling::uniform_sphere;
    use crate::scene::{Material, SideCoefficients};
    use crate::targets::Target;

    fn material(diffuse: f32, specular: f32, exponent: f32) -> Material {
        let side =
            SideCoefficients { diffuse: Rgb::splat(diffuse), specular: Rgb::splat(specular), exponent };
        Material {
            surface: side,
            emission: Rgb::ZERO,
            internal: side,
            transmit_diffuse: Rgb::ZERO,
            transmit_specular: Rgb::ZERO,
            transmit_exponent: 0.0,
            kt: 0.0,
            ior: 1.5,
            texture: None,
        }
    }

    /// A surface point at the origin facing +z, with a glossy-and-diffuse BSDF (no delta
    /// lobe), seen from `wo`; two overlapping targets and one half behind the surface.
    fn setup() -> (Targets, SurfacePoint, Bsdf, Vec3) {
        let sp = SurfacePoint { p: Vec3::ZERO, ng: Vec3::Z, ns: Vec3::Z, uv: Vec2::ZERO, prim: 0, tri: 0 };
        let wo = Vec3::new(0.6, 0.0, 0.8);
        let targets = vec![
            Target { center: Vec3::new(0.3, 0.2, 1.0), radius: 0.3 },
            Target { center: Vec3::new(0.5, 0.3, 1.1), radius: 0.25 },
            Target { center: Vec3::new(-1.0, 0.5, 0.0), radius: 0.4 },
        ];
        (Targets { spheres: targets }, sp, Bsdf::new(&material(0.5, 0.3, 20.0), &[], &sp, wo), wo)
    }

    /// The mixture's density integrates to the probability that a direction is made
    /// (the BSDF's own integral, mixed with the cones' one).
    #[test]
    fn guided_density_integrates_to_the_bsdf_share_plus_the_cones() {
        let (targets, sp, bsdf, wo) = setup();
        let guided = CameraScatter::new(&targets, &sp, &bsdf, wo, true);
        assert!(guided.is_guided(), "targets in view guide the bounce");
        let mut rng = Rng::new(3, 1, 4);
        let n = 2_000_000;
        let (mut mix, mut plain) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let w = uniform_sphere(rng.uniform2());
            mix += guided.pdf(&bsdf, wo, w) as f64;
            plain += bsdf.pdf(wo, w, TransportMode::Radiance) as f64;
        }
        let scale = 4.0 * std::f64::consts::PI / n as f64;
        let (mix, plain) = (mix * scale, plain * scale);
        let expected = (1.0 - GUIDED_SHARE as f64) * plain + GUIDED_SHARE as f64;
        assert!((mix - expected).abs() < 0.01, "integral {mix}, expected {expected}");
    }

    /// Sampled directions follow the density: E[g / pdf] over the samples made is the
    /// integral of g f |cos| for a smooth g, and each sample's pdf and f are the
    /// mixture's and the BSDF's.
    #[test]
    fn guided_samples_follow_the_mixture_density() {
        let (targets, sp, bsdf, wo) = setup();
        let guided = CameraScatter::new(&targets, &sp, &bsdf, wo, true);
        let g = |w: Vec3| 1.0 + 4.0 * (w.x + w.y).max(0.0) as f64 + if w.z > 0.9 { 3.0 } else { 0.0 };
        let mut rng = Rng::new(2, 7, 1);
        let n = 1_000_000;
        let mut estimate = 0.0f64;
        let mut guided_hits = 0usize;
        for _ in 0..n {
            let Some(s) = guided.sample(&bsdf, wo, rng.uniform(), rng.uniform2()) else { continue };
            assert!((s.pdf - guided.pdf(&bsdf, wo, s.wi)).abs() <= 1e-4 * s.pdf);
            let f = bsdf.eval(wo, s.wi, TransportMode::Radiance);
            assert!((s.f - f).abs().max_element() <= 1e-5);
            estimate += g(s.wi) * (s.f.x * s.wi.z.abs() / s.pdf) as f64;
            guided_hits += usize::from(guided.mix(0.0, s.wi) > 0.0);
        }
        estimate /= n as f64;
        let mut rng = Rng::new(9, 9, 9);
        let m = 4_000_000;
        let mut exact = 0.0f64;
        for _ in 0..m {
            let w = uniform_sphere(rng.uniform2());
            exact += g(w) * (bsdf.eval(wo, w, TransportMode::Radiance).x * w.z.abs()) as f64;
        }
        exact *= 4.0 * std::f64::consts::PI / m as f64;
        assert!((estimate - exact).abs() < 0.01 * exact, "estimate {estimate}, integral {exact}");
        // At least the guided share lands in the cones.
        assert!(guided_hits as f64 > GUIDED_SHARE as f64 * n as f64 * 0.95, "{guided_hits} in the cones");
    }

    /// No guiding without targets in view, for BSDFs with a delta lobe, or when asked
    /// for none: the BSDF's own sampling, number for number.
    #[test]
    fn unguided_cases_are_the_bsdf_itself() {
        let (targets, sp, bsdf, wo) = setup();
        let none = Targets::default();
        let mirror = Bsdf::new(&material(0.2, 0.7, 1e9), &[], &sp, wo);
        assert!(mirror.has_delta_lobe() && !bsdf.has_delta_lobe());
        assert!(!CameraScatter::new(&none, &sp, &bsdf, wo, true).is_guided());
        assert!(!CameraScatter::new(&targets, &sp, &bsdf, wo, false).is_guided());
        assert!(!CameraScatter::new(&targets, &sp, &mirror, wo, true).is_guided());
        // Every target wholly behind the surface.
        let behind = Targets { spheres: vec![Target { center: -Vec3::Z, radius: 0.5 }] };
        assert!(!CameraScatter::new(&behind, &sp, &bsdf, wo, true).is_guided());
        // Where no lobe number is used, none changes the sample (callers skip it).
        let lambert = Bsdf::new(&material(0.7, 0.0, 1.0), &[], &sp, wo);
        assert!(!CameraScatter::Unguided.uses_lobe_number(&lambert));
        assert!(CameraScatter::Unguided.uses_lobe_number(&bsdf));
        assert!(CameraScatter::new(&targets, &sp, &lambert, wo, true).uses_lobe_number(&lambert));
        let mut rng = Rng::new(8, 8, 8);
        for _ in 0..1000 {
            let (u, v) = (rng.uniform(), rng.uniform2());
            let a = CameraScatter::Unguided.sample(&lambert, wo, u, v).map(|s| (s.wi, s.pdf));
            let b = CameraScatter::Unguided.sample(&lambert, wo, 0.0, v).map(|s| (s.wi, s.pdf));
            assert_eq!(a.map(|x| x.0), b.map(|x| x.0));
            assert_eq!(a.map(|x| x.1), b.map(|x| x.1));
        }
        let plain = CameraScatter::Unguided;
        let mut rng = Rng::new(1, 1, 1);
        for _ in 0..1000 {
            let (u, v) = (rng.uniform(), rng.uniform2());
            let a = plain.sample(&bsdf, wo, u, v).map(|s| (s.wi, s.pdf));
            let b = bsdf.sample(wo, u, v, TransportMode::Radiance).map(|s| (s.wi, s.pdf));
            assert_eq!(a.map(|x| x.0), b.map(|x| x.0));
            assert_eq!(a.map(|x| x.1), b.map(|x| x.1));
        }
    }
}
