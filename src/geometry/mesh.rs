//! A triangle mesh as one shape: its triangles share their vertices (indices, not
//! copies), and the shape's translation is applied as its corners are read.

use super::ray::Aabb;
use crate::mesh::MeshData;
use glam::{Vec2, Vec3};
use std::sync::Arc;

/// A mesh shape in world space.
#[derive(Clone, Debug)]
pub struct MeshShape {
    /// The vertices and triangles as loaded (normals already unit length, and present
    /// only when the shape interpolates them).
    pub data: Arc<MeshData>,
    /// The shape's `#translate` offsets.
    pub translation: Vec3,
    /// Total area.
    pub area: f32,
    /// Box around every triangle.
    pub bounds: Aabb,
    /// For an emitting mesh, the cumulative areas of its triangles over the total, to
    /// pick a triangle by area (empty otherwise: only lights are sampled by area).
    area_cdf: Vec<f64>,
}

impl MeshShape {
    /// The mesh `data` moved by `translation`; `sampled` when points must be sampled
    /// on it by area (it emits).
    pub fn new(data: Arc<MeshData>, translation: Vec3, sampled: bool) -> MeshShape {
        let mut shape = MeshShape { data, translation, area: 0.0, bounds: Aabb::EMPTY, area_cdf: Vec::new() };
        let mut total = 0.0f64;
        let mut cdf = Vec::with_capacity(if sampled { shape.len() } else { 0 });
        for k in 0..shape.len() {
            let p = shape.corners(k);
            shape.bounds = shape.bounds.grow(p[0]).grow(p[1]).grow(p[2]);
            total += triangle_area(&p) as f64;
            if sampled {
                cdf.push(total);
            }
        }
        if total > 0.0 {
            cdf.iter_mut().for_each(|c| *c /= total);
        }
        shape.area = total as f32;
        shape.area_cdf = cdf;
        shape
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.data.triangles.len()
    }

    /// Whether it has no triangle.
    pub fn is_empty(&self) -> bool {
        self.data.triangles.is_empty()
    }

    /// The world-space corners of triangle `k`.
    #[inline(always)]
    pub fn corners(&self, k: usize) -> [Vec3; 3] {
        self.data.triangles[k].map(|v| self.data.positions[v as usize] + self.translation)
    }

    /// The unit vertex normals of triangle `k`, when the shape interpolates them.
    #[inline(always)]
    pub fn normals(&self, k: usize) -> Option<[Vec3; 3]> {
        (!self.data.normals.is_empty()).then(|| self.data.triangles[k].map(|v| self.data.normals[v as usize]))
    }

    /// The texture coordinates of triangle `k`'s corners (zero when the file has none).
    #[inline(always)]
    pub fn uvs(&self, k: usize) -> [Vec2; 3] {
        if self.data.uvs.is_empty() {
            [Vec2::ZERO; 3]
        } else {
            self.data.triangles[k].map(|v| self.data.uvs[v as usize])
        }
    }

    /// A triangle chosen by area with `u` in [0, 1), and `u` rescaled to [0, 1) within
    /// its share (None for a mesh that is not sampled, or has no area).
    pub fn pick_by_area(&self, u: f32) -> Option<(usize, f32)> {
        let last = self.area_cdf.len().checked_sub(1)?;
        let x = u as f64;
        let k = self.area_cdf.partition_point(|&c| c <= x).min(last);
        let lo = if k == 0 { 0.0 } else { self.area_cdf[k - 1] };
        let width = self.area_cdf[k] - lo;
        let v = if width > 0.0 { ((x - lo) / width) as f32 } else { 0.0 };
        Some((k, v.clamp(0.0, crate::sampling::ONE_MINUS_EPS)))
    }

    /// Bytes it holds: vertices, triangles and the area table (the data is shared with
    /// the loaded scene but counted here, its only user).
    pub fn memory_bytes(&self) -> usize {
        let d = &self.data;
        d.positions.len() * 12
            + d.normals.len() * 12
            + d.uvs.len() * 8
            + d.triangles.len() * 12
            + self.area_cdf.len() * 8
    }
}

/// The area of a triangle.
pub fn triangle_area(p: &[Vec3; 3]) -> f32 {
    0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
}
