//! The pinhole or thin-lens camera of `#camera` and `#depthoffield`.

use crate::geometry::Ray;
use crate::sampling;
use crate::scene::{CameraDecl, DepthOfField};
use glam::{Vec2, Vec3};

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
}
