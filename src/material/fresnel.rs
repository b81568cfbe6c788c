//! Fresnel reflectance of a smooth dielectric interface, and the refraction direction.

use glam::Vec3;

/// Unpolarized Fresnel reflectance for light arriving at cosine `cos_i` (> 0) to the
/// normal, where `eta` = n_transmitted / n_incident. Total internal reflection gives 1.
pub fn dielectric(cos_i: f32, eta: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let r_parl = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (r_parl * r_parl + r_perp * r_perp)
}

/// Refracts `wo` (pointing away from the surface, on the +z side of the local frame)
/// through the interface with relative index `eta`; None on total internal reflection.
/// The result points into the -z side.
pub fn refract(wo: Vec3, eta: f32) -> Option<Vec3> {
    let cos_i = wo.z;
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta * eta);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some(Vec3::new(-wo.x / eta, -wo.y / eta, -cos_t))
}

/// Mirror of local `w` about +z.
pub fn reflect(w: Vec3) -> Vec3 {
    Vec3::new(-w.x, -w.y, w.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_incidence_and_total_internal_reflection() {
        // ((1.5 - 1) / (1.5 + 1))^2 = 0.04
        assert!((dielectric(1.0, 1.5) - 0.04).abs() < 1e-6);
        assert_eq!(dielectric(0.1, 1.0 / 1.5), 1.0);
        assert!(refract(Vec3::new(0.99, 0.0, 0.141).normalize(), 1.0 / 1.5).is_none());
    }

    #[test]
    fn refraction_obeys_snell() {
        let wo = Vec3::new(0.5, 0.0, 0.75f32.sqrt());
        let wt = refract(wo, 1.5).unwrap();
        let sin_i = (1.0 - wo.z * wo.z).sqrt();
        let sin_t = (1.0 - wt.z * wt.z).sqrt();
        assert!((sin_i - 1.5 * sin_t).abs() < 1e-5);
        assert!((wt.length() - 1.0).abs() < 1e-5);
    }
}
