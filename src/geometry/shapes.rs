//! Triangles, spheres and boxes in world space: intersection, surface points, area
//! sampling and surface parameterization.

use super::mesh::{MeshShape, triangle_area};
use super::ray::{Aabb, Ray};
use super::simd::Plain;
use crate::mesh::MeshData;
use crate::scene::{Scene, ShapeKind};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;
use std::sync::Arc;

/// One shape's geometry, after translation.
#[derive(Clone, Copy, Debug)]
pub enum Prim {
    /// A triangle by its corners.
    Triangle([Vec3; 3]),
    /// A sphere.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius.
        radius: f32,
    },
    /// An axis-aligned box.
    Box(Aabb),
    /// A triangle mesh: index into [`Geometry::meshes`].
    Mesh(u32),
}

/// What a triangle needs for shading: optional vertex normals and texture coordinates.
#[derive(Clone, Copy, Debug)]
pub struct TriangleShading {
    /// Unit vertex normals, when the triangle interpolates them.
    pub normals: Option<[Vec3; 3]>,
    /// Vertex texture coordinates.
    pub uv: [Vec2; 3],
    /// Unit normal of the triangle's plane, (v1 - v0) x (v2 - v0) normalized.
    pub face_normal: Vec3,
}

impl TriangleShading {
    /// Shading data of a triangle with corners `p`.
    pub fn new(p: &[Vec3; 3], normals: Option<[Vec3; 3]>, uv: [Vec2; 3]) -> TriangleShading {
        TriangleShading { normals, uv, face_normal: (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero() }
    }
}

/// The nearest hit of a ray: distance, shape, and barycentrics for triangles.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f32,
    /// Shape index (as in the scene file).
    pub prim: u32,
    /// The triangle of a mesh (0 for other shapes).
    pub tri: u32,
    /// Barycentric weights of corners 1 and 2 (triangles only).
    pub b: Vec2,
}

/// A point on a surface with everything shading needs.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// Position.
    pub p: Vec3,
    /// Unit geometric normal, pointing to the shape's "outside" (the normal side).
    pub ng: Vec3,
    /// Unit shading normal, in the same hemisphere as `ng`.
    pub ns: Vec3,
    /// Surface texture coordinates.
    pub uv: Vec2,
    /// Shape index.
    pub prim: u32,
    /// The triangle of a mesh (0 for other shapes).
    pub tri: u32,
}

/// Per-ray constants of the watertight triangle test (Woop, Benthin and Wald 2013).
#[derive(Clone, Copy, Debug)]
pub struct RayPre {
    pub(crate) kx: usize,
    pub(crate) ky: usize,
    pub(crate) kz: usize,
    pub(crate) s: Vec3,
    /// 1 / direction, for slab tests.
    pub inv_d: Vec3,
}

impl RayPre {
    /// Precomputes the permutation and shear of `ray`: the largest component of the
    /// direction (the first of equal x and y, z of equal others) is the shear's z axis,
    /// the other two follow it cyclically, swapped when the ray points down that axis.
    /// All by selection rather than branches or indexing: directions are random to the
    /// branch predictor, and a loop of these over many rays is vectorized.
    #[inline(always)]
    pub fn new(ray: &Ray) -> RayPre {
        let (d, a) = (ray.d, ray.d.abs());
        let kz: u32 = if a.x > a.y {
            if a.x > a.z { 0 } else { 2 }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let (kx, ky) = (next_axis(kz), next_axis(next_axis(kz)));
        let dz = axis(d, kz);
        let (kx, ky) = if dz < 0.0 { (ky, kx) } else { (kx, ky) };
        RayPre {
            kx: kx as usize,
            ky: ky as usize,
            kz: kz as usize,
            s: Vec3::new(axis(d, kx) / dz, axis(d, ky) / dz, 1.0 / dz),
            inv_d: d.recip(),
        }
    }
}

/// The axis after `k` (0, 1, 2 for x, y, z), cyclically.
#[inline(always)]
fn next_axis(k: u32) -> u32 {
    if k == 2 { 0 } else { k + 1 }
}

/// Component `k` (0, 1, 2) of `v`, by selection rather than indexing, so that lanes of
/// different axes stay in vector registers.
#[inline(always)]
pub(super) fn axis(v: Vec3, k: u32) -> f32 {
    let xy = if k == 0 { v.x } else { v.y };
    if k == 2 { v.z } else { xy }
}

/// Watertight ray-triangle test; returns distance and barycentrics of corners 1, 2.
/// It is `watertight` with one lane: the corners and the origin on the ray's axes.
#[inline]
pub fn intersect_triangle(p: &[Vec3; 3], ray: &Ray, pre: &RayPre) -> Option<(f32, Vec2)> {
    let axes = [pre.kx, pre.ky, pre.kz];
    let corners = p.map(|c| axes.map(|k| c[k]));
    let o = axes.map(|k| ray.o[k]);
    let h = watertight::<f32, false>(Plain, &corners, &o, &pre.s.to_array(), ray.t_max);
    (h.mask != 0).then(|| (h.t, Vec2::new(h.v / h.det, h.w / h.det)))
}

/// One ray against the triangles of a packet, one per lane: the distance (infinity
/// where the ray misses), the barycentric numerators of corners 1 and 2, the
/// determinant, and the lanes hit as bits.
pub(super) struct LaneHits<V> {
    /// The lanes hit, as a vector mask.
    pub hit: V,
    pub t: V,
    pub v: V,
    pub w: V,
    pub det: V,
    pub mask: u32,
}

/// The watertight test of one ray against triangles side by side, their coordinates
/// stored axis by axis in `leaf`: row `3 * corner + axis`, of `stride` values from
/// `stride * (3 * corner + axis)` on, holds that coordinate of each lane's triangle,
/// and the `V::N` lanes tested start at `lane`. `o` is the ray's origin in
/// `(kx, ky, kz)` order.
/// A lane is hit when `0 < t < t_max`, or `t <= t_max` with `CLOSED` (for the
/// closest-hit search, which breaks ties between equal distances by primitive number).
///
/// Everything here is inlined without closures: a closure is a function of its own,
/// compiled without the target features of the kernel it was inlined into.
#[inline(always)]
pub(super) fn triangle_lanes<V: super::simd::Lanes, const CLOSED: bool>(
    k: V::Token,
    leaf: &[f32],
    stride: usize,
    lane: usize,
    pre: &RayPre,
    o: [f32; 3],
    t_max: f32,
) -> LaneHits<V> {
    let axes = [pre.kx, pre.ky, pre.kz];
    let mut p = [[V::splat(k, 0.0); 3]; 3];
    for (c, corner) in p.iter_mut().enumerate() {
        for (i, x) in corner.iter_mut().enumerate() {
            *x = V::load(k, &leaf[stride * (3 * c + axes[i]) + lane..]);
        }
    }
    let o = [V::splat(k, o[0]), V::splat(k, o[1]), V::splat(k, o[2])];
    let s = [V::splat(k, pre.s.x), V::splat(k, pre.s.y), V::splat(k, pre.s.z)];
    watertight::<V, CLOSED>(k, &p, &o, &s, V::splat(k, t_max))
}

/// The watertight test lane by lane: triangle corners `p[corner][i]`, ray origins `o`
/// and shears `s` in the ray's axis order (`kx`, `ky`, `kz`), limits `t_max`. Lanes may
/// be triangles (one ray, its values in every lane) or rays (one triangle, each ray
/// with its own axes); one lane is [`intersect_triangle`]. It is the crate's one
/// triangle test, so every traversal gives the same bits whatever the vector width. A
/// zero determinant gives an infinite or NaN distance, which no test accepts as a hit
/// nearer than another; NaN corners, which fill unused lanes, are never hit.
#[inline(always)]
pub(super) fn watertight<V: super::simd::Lanes, const CLOSED: bool>(
    k: V::Token,
    p: &[[V; 3]; 3],
    o: &[V; 3],
    s: &[V; 3],
    t_max: V,
) -> LaneHits<V> {
    let mut q = [[V::splat(k, 0.0); 3]; 3];
    for c in 0..3 {
        let (x, y, z) = (p[c][0].sub(o[0]), p[c][1].sub(o[1]), p[c][2].sub(o[2]));
        q[c] = [x.sub(s[0].mul(z)), y.sub(s[1].mul(z)), z];
    }
    let [[ax, ay, az], [bx, by, bz], [cx, cy, cz]] = q;
    let u = cx.mul(by).sub(cy.mul(bx));
    let v = ax.mul(cy).sub(ay.mul(cx));
    let w = bx.mul(ay).sub(by.mul(ax));
    // Signs both ways: outside. (A NaN among them makes the distance NaN.)
    let zero = V::splat(k, 0.0);
    let outside = u.min(v).min(w).lt(zero).and(u.max(v).max(w).gt(zero));
    let det = u.add(v).add(w);
    let t = s[2].mul(u.mul(az).add(v.mul(bz)).add(w.mul(cz))).div(det);
    let within = if CLOSED { t.le(t_max) } else { t.lt(t_max) };
    let hit = outside.andnot(t.gt(zero).and(within));
    LaneHits { hit, t: hit.select(t, V::splat(k, f32::INFINITY)), v, w, det, mask: hit.bits() }
}

/// Ray-sphere test, robust for far rays (Haines et al., Ray Tracing Gems ch. 7).
#[inline]
pub fn intersect_sphere(center: Vec3, radius: f32, ray: &Ray) -> Option<f32> {
    let f = ray.o - center;
    let b = f.dot(ray.d);
    let c = f.length_squared() - radius * radius;
    let l = f - b * ray.d;
    let disc = radius * radius - l.length_squared();
    if disc < 0.0 {
        return None;
    }
    let q = -(b + disc.sqrt().copysign(b));
    let (t0, t1) = if q == 0.0 { (0.0, 0.0) } else { (c / q, q) };
    let (t0, t1) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
    if t0 > 0.0 && t0 < ray.t_max {
        Some(t0)
    } else if t1 > 0.0 && t1 < ray.t_max {
        Some(t1)
    } else {
        None
    }
}

/// Ray-box slab test: the entry distance, or the exit distance from inside.
#[inline]
pub fn intersect_box(b: &Aabb, ray: &Ray, inv_d: Vec3) -> Option<f32> {
    let t0 = (b.min - ray.o) * inv_d;
    let t1 = (b.max - ray.o) * inv_d;
    let near = t0.min(t1).max_element();
    let far = t0.max(t1).min_element();
    if near > far {
        return None;
    }
    if near > 0.0 && near < ray.t_max {
        Some(near)
    } else if far > 0.0 && far < ray.t_max {
        Some(far)
    } else {
        None
    }
}

/// The face of a box a point lies on: 0..6 for -x, +x, -y, +y, -z, +z.
pub fn box_face(b: &Aabb, p: Vec3) -> usize {
    let c = b.center();
    let half = (b.max - b.min) * 0.5;
    let r = (p - c) / half;
    let a = r.abs();
    let axis = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    axis * 2 + usize::from(r[axis] > 0.0)
}

/// Outward normal of box face `f` (see [`box_face`]).
pub fn box_face_normal(f: usize) -> Vec3 {
    let mut n = Vec3::ZERO;
    n[f / 2] = if f % 2 == 1 { 1.0 } else { -1.0 };
    n
}

/// (u, v) of a point on box face `f`: the face maps to the unit square as seen from
/// outside, v up (+y on the side faces, -z on the top, +z on the bottom).
pub fn box_face_uv(b: &Aabb, f: usize, p: Vec3) -> Vec2 {
    let r = (p - b.min) / (b.max - b.min);
    let (u, v) = match f {
        0 => (r.z, r.y),       // -x: right is +z
        1 => (1.0 - r.z, r.y), // +x: right is -z
        2 => (r.x, r.z),       // -y: seen from below, up is +z
        3 => (r.x, 1.0 - r.z), // +y: seen from above, up is -z
        4 => (1.0 - r.x, r.y), // -z: right is -x
        _ => (r.x, r.y),       // +z: right is +x
    };
    Vec2::new(u.clamp(0.0, 1.0), v.clamp(0.0, 1.0))
}

/// The point of box face `f` at (u, v); the inverse of [`box_face_uv`].
pub fn box_face_point(b: &Aabb, f: usize, uv: Vec2) -> Vec3 {
    let (u, v) = (uv.x, uv.y);
    let r = match f {
        0 => Vec3::new(0.0, v, u),
        1 => Vec3::new(1.0, v, 1.0 - u),
        2 => Vec3::new(u, 0.0, v),
        3 => Vec3::new(u, 1.0, 1.0 - v),
        4 => Vec3::new(1.0 - u, v, 0.0),
        _ => Vec3::new(u, v, 1.0),
    };
    b.min + r * (b.max - b.min)
}

/// Area of box face `f`.
pub fn box_face_area(b: &Aabb, f: usize) -> f32 {
    let d = b.max - b.min;
    match f / 2 {
        0 => d.y * d.z,
        1 => d.x * d.z,
        _ => d.x * d.y,
    }
}

/// Sphere texture coordinates of the unit direction `d` from the centre.
pub fn sphere_uv(d: Vec3) -> Vec2 {
    Vec2::new(0.5 + d.x.atan2(d.z) / (2.0 * PI), 0.5 + d.y.clamp(-1.0, 1.0).asin() / PI)
}

/// All shapes of a scene in world space, indexed by shape number.
#[derive(Clone, Debug)]
pub struct Geometry {
    /// Shape geometry.
    pub prims: Vec<Prim>,
    /// Material of each shape.
    pub material: Vec<u32>,
    /// Shading data of each triangle, indexed like `prims` (unused for other shapes).
    pub shading: Vec<TriangleShading>,
    /// Whether each shape's material has a texture: surface points of the others skip
    /// their texture coordinates (a sphere's cost two inverse trigonometric functions).
    pub textured: Vec<bool>,
    /// The meshes that [`Prim::Mesh`] shapes refer to.
    pub meshes: Vec<MeshShape>,
}

impl Geometry {
    /// Geometry made of the given shapes (material 0, no vertex normals or uvs).
    pub fn from_prims(prims: Vec<Prim>) -> Geometry {
        let shading = prims
            .iter()
            .map(|p| match p {
                Prim::Triangle(c) => TriangleShading::new(c, None, [Vec2::ZERO; 3]),
                _ => TriangleShading { normals: None, uv: [Vec2::ZERO; 3], face_normal: Vec3::ZERO },
            })
            .collect();
        let n = prims.len();
        Geometry { material: vec![0; n], textured: vec![false; n], prims, shading, meshes: Vec::new() }
    }

    /// World-space geometry of every shape in `scene`, with `meshes` the loaded data of
    /// its mesh files (by index of `scene.meshes`).
    pub fn new(scene: &Scene, meshes: &[Arc<MeshData>]) -> Geometry {
        let n = scene.shapes.len();
        let mut mesh_shapes = Vec::new();
        let mut prims = Vec::with_capacity(n);
        let mut material = Vec::with_capacity(n);
        let mut shading = Vec::with_capacity(n);
        let mut textured = Vec::with_capacity(n);
        for s in &scene.shapes {
            let t = s.translation;
            let mut sh = TriangleShading { normals: None, uv: [Vec2::ZERO; 3], face_normal: Vec3::ZERO };
            let prim = match s.kind {
                ShapeKind::Sphere { center, radius } => Prim::Sphere { center: center + t, radius },
                ShapeKind::Box { center, size } => {
                    let c = center + t;
                    Prim::Box(Aabb { min: c - size * 0.5, max: c + size * 0.5 })
                }
                ShapeKind::Triangle { vertices, interpolate_normals } => {
                    let v = vertices.map(|i| scene.vertices[i as usize]);
                    let p = v.map(|v| v.position + t);
                    let normals = interpolate_normals.then(|| v.map(|v| v.normal.normalize_or_zero()));
                    sh = TriangleShading::new(&p, normals, v.map(|v| Vec2::from(v.uv)));
                    Prim::Triangle(p)
                }
                ShapeKind::Mesh { mesh, .. } => {
                    let data = meshes.get(mesh as usize).cloned().unwrap_or_default();
                    let emits = scene.materials.get(s.material as usize).is_some_and(|m| m.is_emissive());
                    mesh_shapes.push(MeshShape::new(data, t, emits));
                    Prim::Mesh(mesh_shapes.len() as u32 - 1)
                }
            };
            prims.push(prim);
            material.push(s.material);
            shading.push(sh);
            textured.push(scene.materials.get(s.material as usize).is_some_and(|m| m.texture.is_some()));
        }
        Geometry { prims, material, shading, textured, meshes: mesh_shapes }
    }

    /// The corners of triangle `tri` of shape `i` (a triangle shape or a mesh).
    #[inline(always)]
    pub fn triangle_corners(&self, i: usize, tri: u32) -> Option<[Vec3; 3]> {
        match &self.prims[i] {
            Prim::Triangle(p) => Some(*p),
            Prim::Mesh(m) => Some(self.meshes[*m as usize].corners(tri as usize)),
            _ => None,
        }
    }

    /// Bytes the shapes hold (meshes included).
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        self.prims.capacity() * size_of::<Prim>()
            + self.material.capacity() * 4
            + self.shading.capacity() * size_of::<TriangleShading>()
            + self.textured.capacity()
            + self.meshes.iter().map(MeshShape::memory_bytes).sum::<usize>()
    }

    /// Number of triangles of shape `i`: 1 for a triangle, its count for a mesh, 0
    /// for a sphere or box.
    pub fn triangle_count(&self, i: usize) -> usize {
        match &self.prims[i] {
            Prim::Triangle(_) => 1,
            Prim::Mesh(m) => self.meshes[*m as usize].len(),
            _ => 0,
        }
    }

    /// Texture coordinates of a point of shape `i`, if its material reads them (zero
    /// otherwise).
    #[inline(always)]
    pub fn uv(&self, i: usize, uv: impl FnOnce() -> Vec2) -> Vec2 {
        if self.textured.get(i).copied().unwrap_or(false) { uv() } else { Vec2::ZERO }
    }

    /// Bounds of every shape together (empty for a scene without shapes).
    pub fn scene_bounds(&self) -> Aabb {
        (0..self.prims.len()).fold(Aabb::EMPTY, |b, i| b.union(self.bounds(i)))
    }

    /// Bounds of shape `i`.
    pub fn bounds(&self, i: usize) -> Aabb {
        match self.prims[i] {
            Prim::Triangle(p) => Aabb { min: p[0].min(p[1]).min(p[2]), max: p[0].max(p[1]).max(p[2]) },
            Prim::Sphere { center, radius } => Aabb { min: center - radius, max: center + radius },
            Prim::Box(b) => b,
            Prim::Mesh(m) => self.meshes[m as usize].bounds,
        }
    }

    /// Intersects shape `i` with the ray.
    #[inline]
    pub fn intersect(&self, i: u32, ray: &Ray, pre: &RayPre) -> Option<Hit> {
        match &self.prims[i as usize] {
            Prim::Triangle(p) => intersect_triangle(p, ray, pre).map(|(t, b)| Hit { t, prim: i, tri: 0, b }),
            Prim::Sphere { center, radius } => {
                intersect_sphere(*center, *radius, ray).map(|t| Hit { t, prim: i, tri: 0, b: Vec2::ZERO })
            }
            Prim::Box(b) => {
                intersect_box(b, ray, pre.inv_d).map(|t| Hit { t, prim: i, tri: 0, b: Vec2::ZERO })
            }
            Prim::Mesh(m) => {
                let mesh = &self.meshes[*m as usize];
                let mut best: Option<Hit> = None;
                for k in 0..mesh.len() {
                    let r = Ray { t_max: best.map_or(ray.t_max, |h| h.t), ..*ray };
                    if let Some((t, b)) = intersect_triangle(&mesh.corners(k), &r, pre) {
                        best = Some(Hit { t, prim: i, tri: k as u32, b });
                    }
                }
                best
            }
        }
    }

    /// The surface point of a hit.
    #[inline]
    pub fn surface_point(&self, ray: &Ray, hit: &Hit) -> SurfacePoint {
        let i = hit.prim as usize;
        // Corners by reference: a copy on the stack, read back at other widths, stalls
        // the loads that forward from its stores.
        match &self.prims[i] {
            Prim::Triangle(p) => self.triangle_point(i, p, hit.b),
            &Prim::Sphere { center, radius } => {
                let d = (ray.at(hit.t) - center).normalize();
                SurfacePoint {
                    p: center + d * radius,
                    ng: d,
                    ns: d,
                    uv: self.uv(i, || sphere_uv(d)),
                    prim: hit.prim,
                    tri: 0,
                }
            }
            &Prim::Box(b) => {
                let p = ray.at(hit.t).clamp(b.min, b.max);
                let f = box_face(&b, p);
                let n = box_face_normal(f);
                SurfacePoint {
                    p,
                    ng: n,
                    ns: n,
                    uv: self.uv(i, || box_face_uv(&b, f, p)),
                    prim: hit.prim,
                    tri: 0,
                }
            }
            &Prim::Mesh(m) => self.mesh_point(i, &self.meshes[m as usize], hit.tri, hit.b),
        }
    }

    /// The point of triangle shape `i` at barycentrics `b` (weights of corners 1 and 2).
    #[inline(always)]
    pub fn triangle_point(&self, i: usize, p: &[Vec3; 3], b: Vec2) -> SurfacePoint {
        let sh = &self.shading[i];
        self.shade_triangle(i, 0, p, sh.face_normal, sh.normals, || sh.uv, b)
    }

    /// The point of triangle `tri` of mesh shape `i` at barycentrics `b`.
    #[inline(always)]
    pub fn mesh_point(&self, i: usize, mesh: &MeshShape, tri: u32, b: Vec2) -> SurfacePoint {
        let k = tri as usize;
        let p = mesh.corners(k);
        let face_normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        self.shade_triangle(i, tri, &p, face_normal, mesh.normals(k), || mesh.uvs(k), b)
    }

    /// A point of a triangle with corners `p`, unit plane normal `face_normal`, vertex
    /// normals to interpolate (if any) and corner texture coordinates.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn shade_triangle(
        &self,
        i: usize,
        tri: u32,
        p: &[Vec3; 3],
        face_normal: Vec3,
        normals: Option<[Vec3; 3]>,
        uvs: impl FnOnce() -> [Vec2; 3],
        b: Vec2,
    ) -> SurfacePoint {
        let b0 = 1.0 - b.x - b.y;
        let pos = p[0] * b0 + p[1] * b.x + p[2] * b.y;
        let mut ng = face_normal;
        let mut ns = ng;
        if let Some(n) = normals {
            let ni = (n[0] * b0 + n[1] * b.x + n[2] * b.y).normalize_or_zero();
            if ni != Vec3::ZERO {
                ns = ni;
                // The interpolated normal defines the triangle's outside.
                if ng.dot(ns) < 0.0 {
                    ng = -ng;
                }
            }
        }
        let uv = self.uv(i, || {
            let t = uvs();
            t[0] * b0 + t[1] * b.x + t[2] * b.y
        });
        SurfacePoint { p: pos, ng, ns, uv, prim: i as u32, tri }
    }

    /// Surface area of shape `i`.
    pub fn area(&self, i: usize) -> f32 {
        match self.prims[i] {
            Prim::Triangle(p) => triangle_area(&p),
            Prim::Sphere { radius, .. } => 4.0 * PI * radius * radius,
            Prim::Box(b) => 2.0 * b.half_area(),
            Prim::Mesh(m) => self.meshes[m as usize].area,
        }
    }

    /// A point uniformly distributed over the area of shape `i`; `u` in [0,1)^2.
    #[inline(always)]
    pub fn sample_area(&self, i: usize, u: Vec2) -> SurfacePoint {
        // Corners by reference, as in `surface_point`.
        match &self.prims[i] {
            Prim::Triangle(p) => {
                // Uniform barycentrics by the square-root warp.
                let su = u.x.sqrt();
                self.triangle_point(i, p, Vec2::new(su * (1.0 - u.y), su * u.y))
            }
            &Prim::Sphere { center, radius } => {
                let d = crate::sampling::uniform_sphere(u);
                SurfacePoint {
                    p: center + d * radius,
                    ng: d,
                    ns: d,
                    uv: self.uv(i, || sphere_uv(d)),
                    prim: i as u32,
                    tri: 0,
                }
            }
            &Prim::Box(b) => {
                // Pick a face by area, then a uniform point on it.
                let areas: [f32; 6] = std::array::from_fn(|f| box_face_area(&b, f));
                let total: f32 = areas.iter().sum();
                let mut x = u.x * total;
                let mut f = 5;
                for (k, a) in areas.iter().enumerate() {
                    if x < *a {
                        f = k;
                        break;
                    }
                    x -= a;
                }
                let uu = (x / areas[f]).clamp(0.0, 1.0 - f32::EPSILON);
                let p = box_face_point(&b, f, Vec2::new(uu, u.y));
                let n = box_face_normal(f);
                SurfacePoint {
                    p,
                    ng: n,
                    ns: n,
                    uv: self.uv(i, || box_face_uv(&b, f, p)),
                    prim: i as u32,
                    tri: 0,
                }
            }
            &Prim::Mesh(m) => {
                let mesh = &self.meshes[m as usize];
                // Pick a triangle by area, then a uniform point on it.
                let Some((k, ux)) = mesh.pick_by_area(u.x) else {
                    let p = mesh.bounds.center();
                    return SurfacePoint {
                        p,
                        ng: Vec3::Z,
                        ns: Vec3::Z,
                        uv: Vec2::ZERO,
                        prim: i as u32,
                        tri: 0,
                    };
                };
                let su = ux.sqrt();
                self.mesh_point(i, mesh, k as u32, Vec2::new(su * (1.0 - u.y), su * u.y))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_uv_round_trips_on_every_face() {
        let b = Aabb { min: Vec3::new(-1.0, 0.0, 2.0), max: Vec3::new(1.0, 3.0, 2.5) };
        for f in 0..6 {
            let uv = Vec2::new(0.3, 0.8);
            let p = box_face_point(&b, f, uv);
            assert_eq!(box_face(&b, p), f);
            assert!((box_face_uv(&b, f, p) - uv).length() < 1e-5, "face {f}");
        }
    }

    #[test]
    fn watertight_edge_is_hit_by_one_of_two_triangles() {
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let t1 = [p[0], p[1], p[2]];
        let t2 = [p[0], p[2], p[3]];
        for k in 0..1000 {
            let x = k as f32 / 1000.0;
            let ray = Ray::new(Vec3::new(x, x, 1.0), Vec3::new(0.0, 0.0, -1.0));
            let pre = RayPre::new(&ray);
            let hits = intersect_triangle(&t1, &ray, &pre).is_some() as u32
                + intersect_triangle(&t2, &ray, &pre).is_some() as u32;
            assert!(hits >= 1, "ray through the shared edge at {x} missed both");
        }
    }

    #[test]
    fn sphere_hit_from_inside_and_outside() {
        let r = Ray::new(Vec3::new(0.0, 0.0, -5.0), Vec3::Z);
        assert!((intersect_sphere(Vec3::ZERO, 1.0, &r).unwrap() - 4.0).abs() < 1e-5);
        let r = Ray::new(Vec3::ZERO, Vec3::Z);
        assert!((intersect_sphere(Vec3::ZERO, 1.0, &r).unwrap() - 1.0).abs() < 1e-5);
    }
}
