//! A log of the rays a render traces, for measuring traversal on real rays rather
//! than random ones (`cargo bench --bench rays`).
//!
//! The integrators tell [`note`] of every ray they trace, with its kind and the camera
//! sample it belongs to ([`sample`]). Without the `record-rays` feature both are empty
//! and compile to nothing; with it, and `RAYFILE_RECORD_RAYS` naming a file, the rays are
//! kept in the order they are traced and written there by [`finish`]. Render on one
//! thread for that order to be the order of a render.

use super::ray::Ray;

/// What a ray is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum RayKind {
    /// A camera path's first ray (closest hit).
    Camera = 0,
    /// A camera path's ray after a bounce (closest hit).
    Bounce = 1,
    /// Next-event estimation toward a light point (any hit).
    Shadow = 2,
    /// A light path's ray, from a light or after a bounce (closest hit).
    LightPath = 3,
    /// A bidirectional connection between two subpath vertices (any hit).
    Connection = 4,
}

impl RayKind {
    /// Every kind.
    pub const ALL: [RayKind; 5] =
        [RayKind::Camera, RayKind::Bounce, RayKind::Shadow, RayKind::LightPath, RayKind::Connection];

    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            RayKind::Camera => "camera",
            RayKind::Bounce => "bounce",
            RayKind::Shadow => "shadow",
            RayKind::LightPath => "light path",
            RayKind::Connection => "connection",
        }
    }

    /// Whether its query is any-hit (occlusion) rather than closest-hit.
    pub fn is_shadow(self) -> bool {
        matches!(self, RayKind::Shadow | RayKind::Connection)
    }

    fn from_u8(k: u8) -> Option<RayKind> {
        RayKind::ALL.into_iter().find(|r| *r as u8 == k)
    }
}

/// One traced ray: the ray, its kind, the depth of its path (scattering events before
/// it) and the camera sample it belongs to (`u32::MAX` for light passes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Recorded {
    /// The ray.
    pub ray: Ray,
    /// Its kind.
    pub kind: RayKind,
    /// Scattering events before it.
    pub depth: u8,
    /// Pixel index (y * width + x) of its camera sample.
    pub pixel: u32,
    /// Its camera sample's number in the pixel.
    pub sample: u32,
}

/// Bytes of one record in a file: seven f32 (origin, direction, t_max), kind and depth
/// (a byte each, two bytes unused), pixel and sample (u32), little endian.
pub const RECORD_BYTES: usize = 40;

impl Recorded {
    /// The record's bytes in a file.
    pub fn to_bytes(&self) -> [u8; RECORD_BYTES] {
        let mut b = [0u8; RECORD_BYTES];
        let r = &self.ray;
        for (i, v) in [r.o.x, r.o.y, r.o.z, r.d.x, r.d.y, r.d.z, r.t_max].into_iter().enumerate() {
            b[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
        b[28] = self.kind as u8;
        b[29] = self.depth;
        b[32..36].copy_from_slice(&self.pixel.to_le_bytes());
        b[36..40].copy_from_slice(&self.sample.to_le_bytes());
        b
    }

    /// A record from its bytes; None when its kind is unknown.
    pub fn from_bytes(b: &[u8; RECORD_BYTES]) -> Option<Recorded> {
        let f = |i: usize| f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
        let u = |at: usize| u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
        let o = glam::Vec3::new(f(0), f(1), f(2));
        let d = glam::Vec3::new(f(3), f(4), f(5));
        let ray = Ray { o, d, t_max: f(6) };
        Some(Recorded { ray, kind: RayKind::from_u8(b[28])?, depth: b[29], pixel: u(32), sample: u(36) })
    }
}

/// Reads a file of records.
pub fn read(path: &std::path::Path) -> std::io::Result<Vec<Recorded>> {
    let bytes = std::fs::read(path)?;
    if bytes.len() % RECORD_BYTES != 0 {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "not a whole number of ray records",
        ));
    }
    bytes
        .chunks_exact(RECORD_BYTES)
        .map(|c| {
            let c: &[u8; RECORD_BYTES] = c.try_into().map_err(|_| std::io::ErrorKind::InvalidData)?;
            Recorded::from_bytes(c)
                .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidData, "unknown ray kind"))
        })
        .collect()
}

/// The camera sample that the calling thread's next rays belong to.
#[inline(always)]
pub fn sample(_pixel: u32, _sample: u32) {
    #[cfg(feature = "record-rays")]
    log::set_sample(_pixel, _sample);
}

/// A ray the calling thread traces now.
#[inline(always)]
pub fn note(_kind: RayKind, _depth: u32, _ray: &Ray) {
    #[cfg(feature = "record-rays")]
    log::note(_kind, _depth, _ray);
}

/// Writes the rays noted so far to the file `RAYFILE_RECORD_RAYS` names, if recording;
/// returns how many were written.
pub fn finish() -> std::io::Result<usize> {
    #[cfg(feature = "record-rays")]
    return log::finish();
    #[cfg(not(feature = "record-rays"))]
    Ok(0)
}

#[cfg(feature = "record-rays")]
mod log {
    use super::{RayKind, Recorded};
    use crate::geometry::Ray;
    use std::cell::Cell;
    use std::sync::Mutex;

    static RAYS: Mutex<Vec<Recorded>> = Mutex::new(Vec::new());

    thread_local! {
        static SAMPLE: Cell<(u32, u32)> = const { Cell::new((u32::MAX, u32::MAX)) };
    }

    fn on() -> bool {
        static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *ON.get_or_init(|| std::env::var_os("RAYFILE_RECORD_RAYS").is_some())
    }

    pub(super) fn set_sample(pixel: u32, sample: u32) {
        SAMPLE.with(|s| s.set((pixel, sample)));
    }

    pub(super) fn note(kind: RayKind, depth: u32, ray: &Ray) {
        if !on() {
            return;
        }
        let (pixel, sample) = SAMPLE.with(|s| s.get());
        let r = Recorded { ray: *ray, kind, depth: depth.min(255) as u8, pixel, sample };
        RAYS.lock().unwrap_or_else(|e| e.into_inner()).push(r);
    }

    pub(super) fn finish() -> std::io::Result<usize> {
        let Some(path) = std::env::var_os("RAYFILE_RECORD_RAYS") else { return Ok(0) };
        let rays = std::mem::take(&mut *RAYS.lock().unwrap_or_else(|e| e.into_inner()));
        let mut bytes = Vec::with_capacity(rays.len() * super::RECORD_BYTES);
        for r in &rays {
            bytes.extend_from_slice(&r.to_bytes());
        }
        std::fs::write(path, bytes)?;
        Ok(rays.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn records_read_back_as_written() {
        let r = Recorded {
            ray: Ray { o: Vec3::new(1.0, -2.0, 3.5), d: Vec3::new(0.0, 0.6, -0.8), t_max: 7.25 },
            kind: RayKind::Connection,
            depth: 3,
            pixel: 76_799,
            sample: 63,
        };
        assert_eq!(Recorded::from_bytes(&r.to_bytes()), Some(r));
        let mut bad = r.to_bytes();
        bad[28] = 9;
        assert_eq!(Recorded::from_bytes(&bad), None);
    }
}
