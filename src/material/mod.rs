//! The material model of the format as a BSDF with `eval`, `sample` and `pdf`.
//!
//! For a hit on the side the shape's normal points to, the surface coefficients
//! (D, S, n) apply, otherwise the internal ones. With kt the transmission share:
//!
//! ```text
//! f = (1 - kt) [ D/pi + S Phong_n(mirror) ]
//!   +      kt  [ rd/pi (other hemisphere) + rs (F Phong_rn(mirror) + (1 - F) Phong_rn(refracted)) ]
//! ```
//!
//! Phong_n = (n + 2) / (2 pi) cos^n(alpha) is the normalized modified Phong lobe; an
//! exponent of at least [`DELTA_EXPONENT`] makes the lobe a perfect (delta) mirror or
//! refraction. All directions point away from the surface; `wo` is the direction the
//! path came from, `wi` the one it goes to.
//!
//! Light paths ([`TransportMode::Importance`]) carry the adjoint f*(wo, wi) = f(wi, wo),
//! f being the BSDF of the side `wi` lies on. Every lobe but the glossy refraction
//! (and the reflectance of its reflection half) is symmetric, so f* is f itself there;
//! the glossy refraction lobe is evaluated and sampled per mode.

pub mod fresnel;
pub mod texture;

use crate::base::Rgb;
use crate::base::color::average;
use crate::geometry::SurfacePoint;
use crate::sampling::{self, Frame};
use crate::scene::{DELTA_EXPONENT, Material};
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};
use texture::Texture;

/// Which quantity a path carries: radiance (camera paths) or importance (light paths).
/// Refraction scales radiance by 1/eta^2 and importance not at all (Veach, ch. 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransportMode {
    /// Paths from the camera.
    Radiance,
    /// Paths from the lights.
    Importance,
}

impl TransportMode {
    /// The mode of the paths that go the other way.
    pub fn reverse(self) -> TransportMode {
        match self {
            TransportMode::Radiance => TransportMode::Importance,
            TransportMode::Importance => TransportMode::Radiance,
        }
    }
}

/// A sampled direction.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// The new direction (world space, unit).
    pub wi: Vec3,
    /// BSDF value for (wo, wi); for delta lobes, the lobe's weight divided by |cos|.
    pub f: Rgb,
    /// Density of `wi` (solid angle); for delta lobes, the discrete probability.
    pub pdf: f32,
    /// Whether a delta lobe was sampled (no other strategy can find `wi`).
    pub delta: bool,
    /// Whether `wi` crosses the surface.
    pub transmitted: bool,
}

/// The BSDF at one surface point, for one side.
#[derive(Clone, Copy, Debug)]
pub struct Bsdf {
    /// Shading frame, its normal on the side the path arrived from.
    frame: Frame,
    /// Geometric normal on the side the path arrived from.
    ng: Vec3,
    diffuse: Rgb,
    specular: Rgb,
    exponent: f32,
    trans_diffuse: Rgb,
    trans_specular: Rgb,
    trans_exponent: f32,
    /// n_other_side / n_this_side.
    eta: f32,
    /// Lobe selection probabilities: diffuse, specular, diffuse transmission, dielectric.
    prob: [f32; 4],
}

fn phong(cos_a: f32, n: f32) -> f32 {
    if cos_a <= 0.0 { 0.0 } else { (n + 2.0) / (2.0 * PI) * cos_a.powf(n) }
}

impl Bsdf {
    /// The BSDF of `material` at `sp`, for a path arriving from direction `wo`.
    pub fn new(material: &Material, textures: &[Texture], sp: &SurfacePoint, wo: Vec3) -> Bsdf {
        let outside = wo.dot(sp.ng) >= 0.0;
        let texel =
            material.texture.and_then(|t| textures.get(t as usize)).map(|t| t.lookup(sp.uv.x, sp.uv.y));
        Bsdf::unplaced(material, outside, texel).placed(sp, outside)
    }

    /// The BSDF of `material` on one side, before it is placed at a surface point (its
    /// frame is the world's axes): everything but the frame is the same at every point
    /// of an untextured material, so it can be made once. `texel` scales the diffuse
    /// colour.
    pub fn unplaced(material: &Material, outside: bool, texel: Option<Rgb>) -> Bsdf {
        let side = if outside { &material.surface } else { &material.internal };
        let d = texel.map_or(side.diffuse, |t| side.diffuse * t);
        let kt = material.kt;
        let diffuse = (1.0 - kt) * d;
        let specular = (1.0 - kt) * side.specular;
        let trans_diffuse = kt * material.transmit_diffuse;
        let trans_specular = kt * material.transmit_specular;
        let w = [average(diffuse), average(specular), average(trans_diffuse), average(trans_specular)];
        let total: f32 = w.iter().sum();
        let prob = if total > 0.0 { w.map(|x| x / total) } else { [0.0; 4] };
        Bsdf {
            frame: Frame::new(Vec3::Z),
            ng: Vec3::Z,
            diffuse,
            specular,
            exponent: side.exponent,
            trans_diffuse,
            trans_specular,
            trans_exponent: material.transmit_exponent,
            eta: if outside { material.ior } else { 1.0 / material.ior },
            prob,
        }
    }

    /// This BSDF at `sp`, for a path arriving on the `outside` (normal) side or not.
    #[inline]
    pub fn placed(mut self, sp: &SurfacePoint, outside: bool) -> Bsdf {
        let sign = if outside { 1.0 } else { -1.0 };
        self.frame = Frame::new(sp.ns * sign);
        self.ng = sp.ng * sign;
        self
    }

    /// The shading normal on the side the path arrived from.
    pub fn normal(&self) -> Vec3 {
        self.frame.n
    }

    /// Whether every lobe is a delta lobe (next-event estimation is pointless).
    pub fn is_delta_only(&self) -> bool {
        self.non_delta_weight() == 0.0
    }

    /// Whether some lobe is a delta lobe (a mirror or a sharp refraction).
    pub fn has_delta_lobe(&self) -> bool {
        (self.prob[1] > 0.0 && self.exponent >= DELTA_EXPONENT)
            || (self.prob[3] > 0.0 && self.trans_exponent >= DELTA_EXPONENT)
    }

    /// The geometric normal on the side the path arrived from.
    pub fn geometric_normal(&self) -> Vec3 {
        self.ng
    }

    fn non_delta_weight(&self) -> f32 {
        let mut w = self.prob[0] + self.prob[2];
        if self.exponent < DELTA_EXPONENT {
            w += self.prob[1];
        }
        if self.trans_exponent < DELTA_EXPONENT {
            w += self.prob[3];
        }
        w
    }

    /// Whether diffuse reflection is the only lobe (sampling then ignores `u_lobe`).
    pub fn is_lambertian(&self) -> bool {
        self.prob[0] == 1.0
    }

    /// Whether the surface scatters at all.
    pub fn is_black(&self) -> bool {
        self.prob == [0.0; 4]
    }

    /// The diffuse reflection colour (1-kt) D of this side, as depositories use it.
    pub fn diffuse_reflectance(&self) -> Rgb {
        self.diffuse
    }

    fn local(&self, w: Vec3) -> Vec3 {
        Vec3::new(w.dot(self.frame.s), w.dot(self.frame.t), w.dot(self.frame.n))
    }

    /// Local wo, kept just above the surface when a shading normal tilts it below.
    fn local_wo(&self, wo: Vec3) -> Vec3 {
        let mut l = self.local(wo);
        if l.z < 1e-6 {
            l.z = 1e-6;
            l = l.normalize();
        }
        l
    }

    /// Fresnel reflectance for `wo` and the refracted direction (None: total internal
    /// reflection).
    fn dielectric(&self, wo: Vec3) -> (f32, Option<Vec3>) {
        let t = fresnel::refract(wo, self.eta);
        let f = if t.is_some() { fresnel::dielectric(wo.z, self.eta) } else { 1.0 };
        (f, t)
    }

    fn transmit_scale(&self, mode: TransportMode) -> f32 {
        match mode {
            TransportMode::Radiance => 1.0 / (self.eta * self.eta),
            TransportMode::Importance => 1.0,
        }
    }

    /// The refraction of local `li` (below the surface) back to this side: the axis of
    /// the glossy refraction lobe of the other side's BSDF for a path arriving from
    /// `li`; None where that side reflects `li` totally.
    fn refract_back(&self, li: Vec3) -> Option<Vec3> {
        let t = fresnel::refract(Vec3::new(li.x, li.y, -li.z), 1.0 / self.eta)?;
        // At the critical angle the refraction grazes; its density ratio would divide by 0.
        (t.z < 0.0).then(|| Vec3::new(t.x, t.y, -t.z))
    }

    /// The probability that sampling the glossy dielectric lobe for a path arriving from
    /// local `lo` reflects, and the refracted direction of `lo` (None: total internal
    /// reflection). For radiance it is the Fresnel reflectance of `lo`, the lobe's own
    /// split. The adjoint BSDF that importance carries splits by the reflectance of the
    /// other direction, and transmits even where `lo` is totally reflected, so its
    /// choice stays inside [0.1, 0.9]: both halves keep bounded weights.
    fn glossy_reflect_share(&self, lo: Vec3, mode: TransportMode) -> (f32, Option<Vec3>) {
        let (fr, t) = self.dielectric(lo);
        match mode {
            TransportMode::Radiance => (fr, t),
            TransportMode::Importance => (fr.clamp(0.1, 0.9), t),
        }
    }

    /// The glossy refraction lobe's value for local `lo` above and `li` below the
    /// surface, per unit of `trans_specular`. Radiance: (1 - F(lo)) Phong(li . T(lo)) /
    /// eta^2, with T the refraction. The Phong lobe about the refracted direction is not
    /// reciprocal, so importance carries the adjoint, the other side's radiance BSDF with
    /// the directions swapped: (1 - F'(li)) Phong(lo . T'(li)) eta^2, with F', T' and
    /// 1 / eta that side's reflectance, refraction and index ratio.
    fn glossy_transmission(&self, lo: Vec3, li: Vec3, mode: TransportMode) -> f32 {
        match mode {
            TransportMode::Radiance => match self.dielectric(lo) {
                (fr, Some(t)) => {
                    (1.0 - fr)
                        * phong(li.dot(t), self.trans_exponent)
                        * self.transmit_scale(TransportMode::Radiance)
                }
                (_, None) => 0.0,
            },
            TransportMode::Importance => match self.refract_back(li) {
                Some(t) => {
                    let fr = fresnel::dielectric(-li.z, 1.0 / self.eta);
                    (1.0 - fr) * phong(lo.dot(t), self.trans_exponent) * (self.eta * self.eta)
                }
                None => 0.0,
            },
        }
    }

    /// The non-delta part of f(wo, wi) (world directions), without the cosine.
    pub fn eval(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> Rgb {
        let reflect = wi.dot(self.ng) > 0.0;
        let li = self.local(wi);
        if reflect && self.is_lambertian() {
            // What the general case gives when only the diffuse lobe has weight.
            return if li.z <= 0.0 { Rgb::ZERO } else { self.diffuse * FRAC_1_PI };
        }
        let lo = self.local_wo(wo);
        if reflect {
            if li.z <= 0.0 {
                return Rgb::ZERO;
            }
            let mut f = self.diffuse * FRAC_1_PI;
            let cos_a = li.dot(fresnel::reflect(lo));
            if self.exponent < DELTA_EXPONENT && self.prob[1] > 0.0 {
                f += self.specular * phong(cos_a, self.exponent);
            }
            if self.trans_exponent < DELTA_EXPONENT && self.prob[3] > 0.0 {
                // Importance carries the adjoint f(wi, wo): the reflectance is that of wi.
                let fr = match mode {
                    TransportMode::Radiance => self.dielectric(lo).0,
                    TransportMode::Importance => fresnel::dielectric(li.z, self.eta),
                };
                f += self.trans_specular * (fr * phong(cos_a, self.trans_exponent));
            }
            f
        } else {
            if li.z >= 0.0 {
                return Rgb::ZERO;
            }
            let mut f = self.trans_diffuse * FRAC_1_PI;
            if self.trans_exponent < DELTA_EXPONENT && self.prob[3] > 0.0 {
                f += self.trans_specular * self.glossy_transmission(lo, li, mode);
            }
            f
        }
    }

    /// [`Bsdf::eval`] toward `wi` together with the densities of sampling `wi` from `wo`
    /// in `mode` and `wo` from `wi` in the reverse mode (both [`Bsdf::pdf`], as this
    /// side's BSDF gives them), as a connection between two subpaths needs them; a
    /// Lambertian BSDF shares the work.
    pub fn eval_pdfs(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> (Rgb, f32, f32) {
        if self.is_lambertian() {
            let cos_i = wi.dot(self.frame.n);
            if !(wi.dot(self.ng) > 0.0 && cos_i > 0.0) {
                return (Rgb::ZERO, 0.0, 0.0);
            }
            let cos_o = wo.dot(self.frame.n);
            let pdf_rev = if wo.dot(self.ng) > 0.0 && cos_o > 0.0 { cos_o * FRAC_1_PI } else { 0.0 };
            return (self.diffuse * FRAC_1_PI, cos_i * FRAC_1_PI, pdf_rev);
        }
        (self.eval(wo, wi, mode), self.pdf(wo, wi, mode), self.pdf(wi, wo, mode.reverse()))
    }

    /// Density with which [`Bsdf::sample`] in `mode` picks `wi` through a non-delta lobe.
    /// Only the glossy refraction lobe samples differently per mode.
    pub fn pdf(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> f32 {
        let reflect = wi.dot(self.ng) > 0.0;
        let li = self.local(wi);
        if self.is_lambertian() {
            // The density does not depend on `wo`.
            return if reflect && li.z > 0.0 { li.z * FRAC_1_PI } else { 0.0 };
        }
        let lo = self.local_wo(wo);
        let glossy_t = self.trans_exponent < DELTA_EXPONENT && self.prob[3] > 0.0;
        if reflect {
            if li.z <= 0.0 {
                return 0.0;
            }
            let mut p = self.prob[0] * li.z * FRAC_1_PI;
            let glossy = self.exponent < DELTA_EXPONENT && self.prob[1] > 0.0;
            if !(glossy || glossy_t) {
                return p;
            }
            let cos_a = li.dot(fresnel::reflect(lo));
            if glossy {
                p += self.prob[1] * sampling::phong_lobe_pdf(cos_a, self.exponent);
            }
            if glossy_t {
                let (fr, _) = self.glossy_reflect_share(lo, mode);
                p += self.prob[3] * fr * sampling::phong_lobe_pdf(cos_a, self.trans_exponent);
            }
            p
        } else {
            if li.z >= 0.0 {
                return 0.0;
            }
            let mut p = self.prob[2] * -li.z * FRAC_1_PI;
            if glossy_t {
                let (fr, t) = self.glossy_reflect_share(lo, mode);
                let lobe = match mode {
                    TransportMode::Radiance => {
                        t.map_or(0.0, |t| sampling::phong_lobe_pdf(li.dot(t), self.trans_exponent))
                    }
                    // The lobe about `lo`, in the directions t above the surface that
                    // refract to `li`: times the solid-angle ratio of the refraction,
                    // d omega_t / d omega_i = eta^2 |cos_i| / cos_t.
                    TransportMode::Importance => self.refract_back(li).map_or(0.0, |t| {
                        sampling::phong_lobe_pdf(lo.dot(t), self.trans_exponent) * self.eta * self.eta * -li.z
                            / t.z
                    }),
                };
                p += self.prob[3] * (1.0 - fr) * lobe;
            }
            p
        }
    }

    /// Cosine sampling of a Lambertian BSDF: the density and value need no other lobe.
    #[inline(always)]
    fn sample_lambert(&self, u: Vec2) -> Option<BsdfSample> {
        let li = sampling::cosine_hemisphere(u);
        let wi = self.frame.to_world(li);
        let pdf = li.z * FRAC_1_PI;
        if wi.dot(self.ng) <= 0.0 || pdf <= 0.0 {
            return None;
        }
        let f = self.diffuse * FRAC_1_PI;
        Some(BsdfSample { wi, f, pdf, delta: false, transmitted: false })
    }

    /// Samples a direction: `u_lobe` picks the lobe, `u` the direction within it.
    pub fn sample(&self, wo: Vec3, u_lobe: f32, u: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        // A Lambertian BSDF's only lobe needs neither `wo` in its frame nor the lobe
        // choice (which picks it for every u_lobe < 1).
        if self.is_lambertian() && u_lobe < 1.0 {
            return self.sample_lambert(u);
        }
        let lo = self.local_wo(wo);
        let mut x = u_lobe;
        let mut lobe = 3;
        for (k, p) in self.prob.iter().enumerate() {
            if x < *p {
                lobe = k;
                break;
            }
            x -= p;
        }
        if self.prob[lobe] == 0.0 {
            return None;
        }
        match lobe {
            0 => self.non_delta_sample(wo, sampling::cosine_hemisphere(u), true, mode),
            1 => {
                let r = fresnel::reflect(lo);
                if self.exponent >= DELTA_EXPONENT {
                    self.delta_sample(r, self.specular * self.prob[1], self.prob[1])
                } else {
                    let li = Frame::new(r).to_world(sampling::phong_lobe(u, self.exponent));
                    self.non_delta_sample(wo, li, true, mode)
                }
            }
            2 => {
                let l = sampling::cosine_hemisphere(u);
                self.non_delta_sample(wo, Vec3::new(l.x, l.y, -l.z), false, mode)
            }
            _ => self.sample_dielectric(wo, lo, x / self.prob[3], u, mode),
        }
    }

    /// Samples the dielectric lobe: `u_split` (uniform in [0, 1)) chooses reflection or
    /// refraction by the Fresnel term (computed only here), `u` the direction.
    fn sample_dielectric(
        &self,
        wo: Vec3,
        lo: Vec3,
        u_split: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        let glossy_t = self.trans_exponent < DELTA_EXPONENT;
        let (fr, t) = if glossy_t { self.glossy_reflect_share(lo, mode) } else { self.dielectric(lo) };
        // The adjoint's glossy refraction (importance) transmits even where `lo` is
        // totally reflected.
        let can_transmit = t.is_some() || (glossy_t && mode == TransportMode::Importance);
        let choose_reflect = !can_transmit || u_split < fr;
        let lobe_about = |axis: Vec3| Frame::new(axis).to_world(sampling::phong_lobe(u, self.trans_exponent));
        if choose_reflect {
            let axis = fresnel::reflect(lo);
            if glossy_t {
                return self.non_delta_sample(wo, lobe_about(axis), true, mode);
            }
            let p = self.prob[3] * fr;
            return self.delta_sample(axis, self.trans_specular * p, p);
        }
        match (glossy_t, mode, t) {
            (false, _, Some(axis)) => {
                let p = self.prob[3] * (1.0 - fr);
                self.delta_sample(axis, self.trans_specular * (p * self.transmit_scale(mode)), p)
            }
            (true, TransportMode::Radiance, Some(axis)) => {
                self.non_delta_sample(wo, lobe_about(axis), false, mode)
            }
            // The adjoint's lobe is about `lo` in the directions above that refract to
            // `wi`: sample one of those and refract it.
            (true, TransportMode::Importance, _) => {
                let above = lobe_about(lo);
                if above.z <= 0.0 {
                    return None;
                }
                self.non_delta_sample(wo, fresnel::refract(above, self.eta)?, false, mode)
            }
            // Refraction was chosen only where it exists.
            _ => None,
        }
    }

    /// A sampled non-delta direction `li` (local) of a lobe that reflects or not. A
    /// lobe's sample on the wrong side of the surface fails: `pdf` counts each lobe only
    /// on its own side, so the density of the samples made is exactly `pdf`.
    fn non_delta_sample(
        &self,
        wo: Vec3,
        li: Vec3,
        reflect_lobe: bool,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        let wi = self.frame.to_world(li);
        if reflect_lobe != (li.z > 0.0) || reflect_lobe != (wi.dot(self.ng) > 0.0) {
            return None;
        }
        let pdf = self.pdf(wo, wi, mode);
        if pdf <= 0.0 {
            return None;
        }
        Some(BsdfSample {
            wi,
            f: self.eval(wo, wi, mode),
            pdf,
            delta: false,
            transmitted: wi.dot(self.ng) < 0.0,
        })
    }

    /// A delta direction `li` (local) of a lobe of weight `weight` chosen with
    /// probability `pdf`.
    fn delta_sample(&self, li: Vec3, weight: Rgb, pdf: f32) -> Option<BsdfSample> {
        let wi = self.frame.to_world(li);
        let transmitted = li.z < 0.0;
        // A shading normal can bend a delta direction to the wrong geometric side.
        if transmitted != (wi.dot(self.ng) < 0.0) || li.z == 0.0 || pdf <= 0.0 {
            return None;
        }
        Some(BsdfSample { wi, f: weight / li.z.abs(), pdf, delta: true, transmitted })
    }
}

/// The cosine factor of a scattering from `wo` (where the subpath came from) to `wi`.
/// Radiance: |wi . ns|. Importance: with shading normals the adjoint BSDF is not the
/// BSDF (Veach 1997, 5.3), which gives |wo . ns| |wi . ng| / |wo . ng| instead.
pub fn scattering_cosine(sp: &SurfacePoint, wo: Vec3, wi: Vec3, mode: TransportMode) -> f32 {
    match mode {
        TransportMode::Radiance => wi.dot(sp.ns).abs(),
        TransportMode::Importance => {
            let den = wo.dot(sp.ng).abs();
            if den == 0.0 { 0.0 } else { wo.dot(sp.ns).abs() * wi.dot(sp.ng).abs() / den }
        }
    }
}

#[cfg(test)]
mod tests;
