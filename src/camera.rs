//! The pinhole or thin-lens camera of `#camera` and `#depthoffield`.

use crate::geometry::Ray;
use crate::sampling;
use crate::scene::{CameraDecl, DepthOfField};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// A lens point chosen to connect a scene point to the camera (light paths that reach
/// the image, Veach's t = 1 strategy).
#[derive(Clone, Copy, Debug)]
pub struct LensSample {
    /// The point on the lens (the eye, for the pinhole).
    pub lens: Vec3,
    /// Image position (pixels) of the ray from the lens point toward the scene point.
    pub raster: Vec2,
    /// Unit direction from the scene point toward the lens point.
    pub wi: Vec3,
    /// Distance from the scene point to the lens point.
    pub dist: f32,
    /// Importance We emitted by the lens point toward the scene point.
    pub importance: f32,
    /// Density of the lens point in solid angle as seen from the scene point.
    pub pdf: f32,
}

/// A perspective camera; image x grows right, y grows down.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    /// Eye (lens centre).
    pub position: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
    /// Unit right.
    pub right: Vec3,
    /// Unit true up.
    pub up: Vec3,
    /// tan(ha): half the image height on the plane at distance 1.
    pub tan_half: f32,
    /// Width / height.
    pub aspect: f32,
    /// Image size in pixels.
    pub width: u32,
    /// Image size in pixels.
    pub height: u32,
    /// Lens radius (0: pinhole).
    pub lens_radius: f32,
    /// Distance of the plane in focus, along the view direction.
    pub focal_distance: f32,
}

impl Camera {
    /// The camera of a scene at a given resolution.
    pub fn new(decl: &CameraDecl, dof: Option<DepthOfField>, width: u32, height: u32) -> Camera {
        let forward = decl.towards.normalize();
        let right = forward.cross(decl.up).normalize();
        let up = right.cross(forward);
        let (lens_radius, focal_distance) = match dof {
            Some(d) => (d.focal_distance / (2.0 * d.f_number), d.focal_distance),
            None => (0.0, 1.0),
        };
        Camera {
            position: decl.position,
            forward,
            right,
            up,
            tan_half: decl.half_height_angle.tan(),
            aspect: width as f32 / height as f32,
            width,
            height,
            lens_radius,
            focal_distance,
        }
    }

    /// Direction (forward component 1) through the continuous image position `film`
    /// (pixels, y down).
    pub fn direction_through(&self, film: Vec2) -> Vec3 {
        let x = (2.0 * film.x / self.width as f32 - 1.0) * self.aspect * self.tan_half;
        let y = (1.0 - 2.0 * film.y / self.height as f32) * self.tan_half;
        self.forward + self.right * x + self.up * y
    }

    /// The primary ray through image position `film`, with `u_lens` choosing the point
    /// on the lens.
    pub fn generate_ray(&self, film: Vec2, u_lens: Vec2) -> Ray {
        let d = self.direction_through(film);
        if self.lens_radius <= 0.0 {
            return Ray::new(self.position, d.normalize());
        }
        let focus = self.position + d * self.focal_distance;
        let l = sampling::concentric_disk(u_lens) * self.lens_radius;
        let o = self.position + self.right * l.x + self.up * l.y;
        Ray::new(o, (focus - o).normalize())
    }

    /// Area of the image plane at distance 1 from the lens.
    pub fn film_area(&self) -> f32 {
        4.0 * self.tan_half * self.tan_half * self.aspect
    }

    /// Area of the lens aperture; 1 for the pinhole, whose single point is "sampled"
    /// with density 1 (pbrt's convention: the delta cancels in every estimator).
    pub fn lens_area(&self) -> f32 {
        if self.lens_radius > 0.0 { PI * self.lens_radius * self.lens_radius } else { 1.0 }
    }

    /// Density (area) with which [`Camera::generate_ray`] picks its lens point.
    pub fn pdf_lens(&self) -> f32 {
        1.0 / self.lens_area()
    }

    /// Importance We(lens, w) of the ray leaving lens point `lens` in unit direction
    /// `w`, and the image position it passes through; None outside the image.
    ///
    /// Film positions are uniform over the image plane at distance 1 (area A), so a
    /// lens point sends directions with density 1 / (A cos^3 theta) (see
    /// [`Camera::pdf_direction`]). We = 1 / (A A_lens cos^4 theta) makes a camera ray's
    /// weight We cos theta / (pdf_lens pdf_dir) exactly 1, as `generate_ray`'s
    /// estimator assumes; it integrates to 1 over the whole image, which is what a
    /// splat needs: each of the spp x pixels light paths adds to one pixel, and the
    /// image divides splats by spp.
    pub fn importance(&self, lens: Vec3, w: Vec3) -> Option<(f32, Vec2)> {
        let cos = w.dot(self.forward);
        if cos <= 0.0 {
            return None;
        }
        let raster = self.raster_of(lens, lens + w)?;
        let cos2 = cos * cos;
        Some((1.0 / (self.film_area() * self.lens_area() * cos2 * cos2), raster))
    }

    /// Density in solid angle with which [`Camera::generate_ray`] sends unit direction
    /// `w` from lens point `lens`: 1 / (A cos^3 theta) inside the image, else 0. The
    /// film point maps to the plane in focus at distance fl / cos theta from the lens
    /// point, and the A fl^2 of that plane's image-sized window cancels the fl^2.
    pub fn pdf_direction(&self, lens: Vec3, w: Vec3) -> f32 {
        if self.raster_of(lens, lens + w).is_none() {
            return 0.0;
        }
        self.pdf_direction_in_image(w)
    }

    /// [`Camera::pdf_direction`] for a direction known to pass through the image (a
    /// camera ray, or one that [`Camera::importance`] found a raster position for).
    pub fn pdf_direction_in_image(&self, w: Vec3) -> f32 {
        let cos = w.dot(self.forward);
        if cos <= 0.0 { 0.0 } else { 1.0 / (self.film_area() * cos * cos * cos) }
    }

    /// Picks a lens point (`u` uniform in the unit square) to connect scene point `p`
    /// to the camera; None when `p` is behind the lens or out of the picture.
    pub fn sample_lens_toward(&self, p: Vec3, u: Vec2) -> Option<LensSample> {
        let lens = if self.lens_radius > 0.0 {
            let l = sampling::concentric_disk(u) * self.lens_radius;
            self.position + self.right * l.x + self.up * l.y
        } else {
            self.position
        };
        let to_lens = lens - p;
        let dist = to_lens.length();
        if !(dist > 0.0) {
            return None;
        }
        let wi = to_lens / dist;
        let (importance, raster) = self.importance(lens, -wi)?;
        // Area density on the lens, 1 / A_lens, in solid angle at `p`.
        let cos_lens = (-wi).dot(self.forward);
        let pdf = dist * dist / (cos_lens * self.lens_area());
        Some(LensSample { lens, raster, wi, dist, importance, pdf })
    }

    /// Image position (pixels) that a ray from the lens centre toward `p` passes
    /// through on its way from a lens point `lens` to `p`, or None when `p` is behind
    /// the camera or outside the image.
    pub fn raster_of(&self, lens: Vec3, p: Vec3) -> Option<Vec2> {
        let w = p - lens;
        let z = w.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        // Where the ray from the lens point meets the plane in focus, as seen from the
        // lens centre.
        let t = self.focal_distance / z;
        let focus = lens + w * t - self.position;
        let fz = focus.dot(self.forward);
        let x = focus.dot(self.right) / fz / (self.aspect * self.tan_half);
        let y = focus.dot(self.up) / fz / self.tan_half;
        let px = (x + 1.0) * 0.5 * self.width as f32;
        let py = (1.0 - y) * 0.5 * self.height as f32;
        (px >= 0.0 && px < self.width as f32 && py >= 0.0 && py < self.height as f32)
            .then_some(Vec2::new(px, py))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_and_raster_round_trip() {
        let decl = CameraDecl {
            position: Vec3::new(0.0, 0.0, 3.0),
            towards: Vec3::NEG_Z,
            up: Vec3::Y,
            half_height_angle: 0.5,
        };
        for dof in [None, Some(DepthOfField { focal_distance: 2.0, f_number: 4.0 })] {
            let cam = Camera::new(&decl, dof, 64, 48);
            assert!((cam.right - Vec3::X).length() < 1e-6);
            let film = Vec2::new(10.5, 40.25);
            let ray = cam.generate_ray(film, Vec2::new(0.3, 0.7));
            let p = ray.at(5.0);
            let back = cam.raster_of(ray.o, p).unwrap();
            assert!((back - film).length() < 1e-3, "{back} vs {film}");
            // Row 0 is the top of the picture.
            assert!(cam.generate_ray(Vec2::new(32.0, 0.5), Vec2::splat(0.5)).d.y > 0.0);
        }
    }

    fn camera(dof: Option<DepthOfField>) -> Camera {
        let decl = CameraDecl {
            position: Vec3::new(0.5, -0.2, 3.0),
            towards: Vec3::new(0.1, 0.05, -1.0),
            up: Vec3::Y,
            half_height_angle: 0.4,
        };
        Camera::new(&decl, dof, 64, 48)
    }

    #[test]
    fn camera_rays_have_unit_weight_and_directions_integrate_to_one() {
        for dof in [None, Some(DepthOfField { focal_distance: 2.5, f_number: 2.0 })] {
            let cam = camera(dof);
            let mut rng = crate::sampler::Rng::new(5, 6, 7);
            for _ in 0..100 {
                let film = rng.uniform2() * Vec2::new(64.0, 48.0);
                let ray = cam.generate_ray(film, rng.uniform2());
                let (we, raster) = cam.importance(ray.o, ray.d).unwrap();
                assert!((raster - film).length() < 1e-3);
                let weight = we * ray.d.dot(cam.forward) / (cam.pdf_lens() * cam.pdf_direction(ray.o, ray.d));
                assert!((weight - 1.0).abs() < 1e-4, "{weight}");
            }
            // The direction density integrates to 1 over the sphere, from any lens point.
            let lens = cam.generate_ray(Vec2::new(3.0, 40.0), Vec2::new(0.9, 0.2)).o;
            let n = 400_000;
            let sum: f64 = (0..n)
                .map(|_| cam.pdf_direction(lens, sampling::uniform_sphere(rng.uniform2())) as f64)
                .sum();
            let integral = sum * 4.0 * std::f64::consts::PI / n as f64;
            assert!((integral - 1.0).abs() < 0.02, "{integral}");
        }
    }

    #[test]
    fn lens_samples_see_the_point_through_their_raster_position() {
        let dof = Some(DepthOfField { focal_distance: 2.5, f_number: 2.0 });
        for dof in [None, dof] {
            let cam = camera(dof);
            let p = Vec3::new(0.7, 0.1, -0.5);
            let u = Vec2::new(0.8, 0.35);
            let ls = cam.sample_lens_toward(p, u).unwrap();
            // The camera ray through that raster position from the same lens point
            // heads for `p`.
            let ray = cam.generate_ray(ls.raster, u);
            assert!((ray.o - ls.lens).length() < 1e-5);
            assert!((ray.d + ls.wi).length() < 1e-3, "{} vs {}", ray.d, -ls.wi);
            assert!((ls.dist - (p - ls.lens).length()).abs() < 1e-5);
        }
        // Behind the camera: no connection.
        assert!(camera(None).sample_lens_toward(Vec3::new(0.5, -0.2, 5.0), Vec2::ZERO).is_none());
    }
}
