//! Every lobe integrates to its albedo, every pdf to the probability of sampling it,
//! and sampling agrees with `eval` and `pdf`.

use super::*;
use crate::sampler::Rng;
use crate::sampling::uniform_sphere;
use crate::scene::SideCoefficients;

fn material(d: f32, s: f32, n: f32, kt: f32, rd: f32, rs: f32, rn: f32) -> Material {
    let side = SideCoefficients { diffuse: Rgb::splat(d), specular: Rgb::splat(s), exponent: n };
    Material {
        surface: side,
        emission: Rgb::ZERO,
        internal: side,
        transmit_diffuse: Rgb::splat(rd),
        transmit_specular: Rgb::splat(rs),
        transmit_exponent: rn,
        kt,
        ior: 1.5,
        texture: None,
    }
}

fn point() -> SurfacePoint {
    SurfacePoint { p: Vec3::ZERO, ng: Vec3::Z, ns: Vec3::Z, uv: Vec2::ZERO, prim: 0, tri: 0 }
}

fn wo_at(theta: f32) -> Vec3 {
    Vec3::new(theta.sin(), 0.0, theta.cos())
}

/// ∫ f |cos| dω by uniform sphere sampling, and ∫ pdf dω.
fn integrate(b: &Bsdf, wo: Vec3, mode: TransportMode, n: usize) -> (f64, f64) {
    let mut rng = Rng::new(1, 2, 3);
    let (mut f_sum, mut p_sum) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let wi = uniform_sphere(rng.uniform2());
        f_sum += (b.eval(wo, wi, mode).x * wi.z.abs()) as f64;
        p_sum += b.pdf(wo, wi, mode) as f64;
    }
    let scale = 4.0 * std::f64::consts::PI / n as f64;
    (f_sum * scale, p_sum * scale)
}

/// E[f |cos| / pdf] over `sample`, and the probability that a non-delta sample is made.
fn sampled(b: &Bsdf, wo: Vec3, mode: TransportMode, n: usize) -> (f64, f64, f64) {
    let mut rng = Rng::new(4, 5, 6);
    let (mut non_delta, mut delta, mut made) = (0.0f64, 0.0f64, 0usize);
    for _ in 0..n {
        if let Some(s) = b.sample(wo, rng.uniform(), rng.uniform2(), mode) {
            let w = (s.f.x * s.wi.z.abs() / s.pdf) as f64;
            if s.delta {
                delta += w;
            } else {
                non_delta += w;
                made += 1;
                // The sample's value and density are the BSDF's own.
                let f = b.eval(wo, s.wi, mode).x;
                let p = b.pdf(wo, s.wi, mode);
                assert!((f - s.f.x).abs() <= 1e-4 * f.max(1.0), "f {f} vs {}", s.f.x);
                assert!((p - s.pdf).abs() <= 1e-4 * p.max(1.0), "pdf {p} vs {}", s.pdf);
            }
        }
    }
    (non_delta / n as f64, delta / n as f64, made as f64 / n as f64)
}

#[test]
fn lambert_integrates_to_its_albedo() {
    let b = Bsdf::new(&material(0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), &[], &point(), wo_at(0.6));
    let (albedo, pdf) = integrate(&b, wo_at(0.6), TransportMode::Radiance, 400_000);
    assert!((albedo - 0.7).abs() < 0.01, "{albedo}");
    assert!((pdf - 1.0).abs() < 0.01, "{pdf}");
    let (est, _, made) = sampled(&b, wo_at(0.6), TransportMode::Radiance, 100_000);
    assert!((est - 0.7).abs() < 1e-3 && made == 1.0, "{est} {made}");
}

#[test]
fn phong_lobe_integrates_to_its_albedo_at_normal_incidence() {
    for n in [1.0, 10.0, 100.0] {
        let b = Bsdf::new(&material(0.0, 0.9, n, 0.0, 0.0, 0.0, 0.0), &[], &point(), Vec3::Z);
        let (albedo, pdf) = integrate(&b, Vec3::Z, TransportMode::Radiance, 2_000_000);
        assert!((albedo - 0.9).abs() < 0.02, "n {n}: {albedo}");
        assert!((pdf - 1.0).abs() < 0.02, "n {n}: {pdf}");
        let (est, _, _) = sampled(&b, Vec3::Z, TransportMode::Radiance, 200_000);
        assert!((est - 0.9).abs() < 0.01, "n {n}: {est}");
    }
}

/// Materials mixing the lobes: glossy reflection on a diffuse base, diffuse
/// transmission, glossy refraction among other lobes, and glossy glass with a broad
/// lobe and a narrower one (still broad enough for the uniform sampling of
/// [`integrate`] to meet the tolerances).
fn mixtures() -> [Material; 5] {
    [
        material(0.3, 0.5, 20.0, 0.0, 0.0, 0.0, 0.0),
        material(0.2, 0.2, 5.0, 0.5, 0.4, 0.0, 0.0),
        material(0.1, 0.2, 5.0, 0.8, 0.2, 0.7, 30.0),
        material(0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 8.0),
        material(0.0, 0.0, 0.0, 1.0, 0.3, 0.7, 40.0),
    ]
}

#[test]
fn every_mixture_samples_what_it_evaluates() {
    // Oblique incidence: lobes are cut by the horizon, so albedos fall below their
    // weights, but sampling and evaluation must still agree.
    for (k, m) in mixtures().iter().enumerate() {
        for theta in [0.0f32, 0.7, 1.3] {
            for mode in [TransportMode::Radiance, TransportMode::Importance] {
                for outside in [true, false] {
                    let wo = if outside { wo_at(theta) } else { -wo_at(theta) };
                    let b = Bsdf::new(m, &[], &point(), wo);
                    let (albedo, pdf) = integrate(&b, wo, mode, 1_000_000);
                    let (est, _, made) = sampled(&b, wo, mode, 300_000);
                    assert!(
                        (albedo - est).abs() < 0.02 * albedo.max(0.1),
                        "case {k} theta {theta}: {albedo} vs {est}"
                    );
                    assert!((pdf - made).abs() < 0.02, "case {k} theta {theta}: pdf {pdf} vs sampled {made}");
                    // Flux is conserved; radiance may grow by eta^2 when it leaves a denser medium.
                    if mode == TransportMode::Importance {
                        assert!(albedo <= m.max_albedo() as f64 * 1.02 + 0.01, "case {k}: albedo {albedo}");
                    }
                }
            }
        }
    }
}

#[test]
fn smooth_glass_conserves_energy_and_scales_radiance() {
    let glass = material(0.0, 0.0, 0.0, 1.0, 0.0, 1.0, f32::INFINITY);
    for theta in [0.0f32, 0.5, 1.2, 1.5] {
        // Importance is conserved: reflected plus refracted is one.
        let b = Bsdf::new(&glass, &[], &point(), wo_at(theta));
        let (_, delta, _) = sampled(&b, wo_at(theta), TransportMode::Importance, 100_000);
        assert!((delta - 1.0).abs() < 1e-3, "theta {theta}: {delta}");
        // Radiance entering the glass (wo outside, light inside) is divided by eta^2.
        let f = fresnel::dielectric(theta.cos(), 1.5) as f64;
        let (_, delta, _) = sampled(&b, wo_at(theta), TransportMode::Radiance, 200_000);
        let expect = f + (1.0 - f) / 2.25;
        assert!((delta - expect).abs() < 0.01, "theta {theta}: {delta} vs {expect}");
        assert!(b.is_delta_only());
        assert_eq!(b.eval(wo_at(theta), -wo_at(theta), TransportMode::Radiance), Rgb::ZERO);
    }
}

#[test]
fn mirror_reflects_its_specular_colour() {
    let b = Bsdf::new(&material(0.0, 0.95, 1e5, 0.0, 0.0, 0.0, 0.0), &[], &point(), wo_at(0.4));
    let s = b.sample(wo_at(0.4), 0.5, Vec2::new(0.3, 0.3), TransportMode::Radiance).unwrap();
    assert!(s.delta);
    assert!((s.wi - Vec3::new(-0.4f32.sin(), 0.0, 0.4f32.cos())).length() < 1e-5);
    assert!((s.f.x * s.wi.z / s.pdf - 0.95).abs() < 1e-5);
}

#[test]
fn internal_side_uses_internal_coefficients() {
    let mut m = material(0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    m.internal.diffuse = Rgb::new(0.1, 0.2, 0.3);
    let below = Vec3::new(0.0, 0.0, -1.0);
    let b = Bsdf::new(&m, &[], &point(), below);
    let f = b.eval(below, Vec3::new(0.0, 0.6, -0.8), TransportMode::Radiance);
    assert!((f - Rgb::new(0.1, 0.2, 0.3) / PI).length() < 1e-6);
}

/// Light paths carry the adjoint BSDF: f*(wo, wi) = f(wi, wo), with f(wi, wo) the BSDF
/// of the side `wi` lies on. Checked for every lobe over random pairs of directions,
/// glossy refraction included (whose Phong lobe about the refracted direction is not
/// reciprocal, so that importance evaluates the other side's lobe).
#[test]
fn importance_carries_the_adjoint_bsdf() {
    let mut rng = Rng::new(8, 9, 10);
    for (k, m) in mixtures().iter().enumerate() {
        let mut transmitted = 0;
        for _ in 0..20_000 {
            let (wo, wi) = (uniform_sphere(rng.uniform2()), uniform_sphere(rng.uniform2()));
            let light_side = Bsdf::new(m, &[], &point(), wo).eval(wo, wi, TransportMode::Importance);
            let camera_side = Bsdf::new(m, &[], &point(), wi).eval(wi, wo, TransportMode::Radiance);
            let tol = 1e-4 * camera_side.x.max(light_side.x).max(1e-3);
            assert!(
                (light_side - camera_side).abs().max_element() <= tol,
                "case {k}, wo {wo}, wi {wi}: importance {light_side} vs radiance reversed {camera_side}"
            );
            transmitted += usize::from(wo.z * wi.z < 0.0 && camera_side.x > 0.0);
        }
        assert!(m.kt == 0.0 || transmitted > 1000, "case {k}: {transmitted} transmitting pairs");
    }
}
