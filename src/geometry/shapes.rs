//! Triangles, spheres and boxes in world space: intersection, surface points, area
//! sampling and surface parameterization.

use super::mesh::{MeshShape, triangle_area};
use super::ray::{Aabb, Ray};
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
    kx: usize,
    ky: usize,
    kz: usize,
    s: Vec3,
    /// 1 / direction, for slab tests.
    pub inv_d: Vec3,
}

impl RayPre {
    /// Precomputes the permutation and shear of `ray`.
    pub fn new(ray: &Ray) -> RayPre {
        let a = ray.d.abs();
        let kz = if a.x > a.y {
            if a.x > a.z { 0 } else { 2 }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if ray.d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let dz = ray.d[kz];
        RayPre { kx, ky, kz, s: Vec3::new(ray.d[kx] / dz, ray.d[ky] / dz, 1.0 / dz), inv_d: ray.d.recip() }
    }
}

/// Watertight ray-triangle test; returns distance and barycentrics of corners 1, 2.
#[inline]
pub fn intersect_triangle(p: &[Vec3; 3], ray: &Ray, pre: &RayPre) -> Option<(f32, Vec2)> {
    let (kx, ky, kz, s) = (pre.kx, pre.ky, pre.kz, pre.s);
    let a = p[0] - ray.o;
    let b = p[1] - ray.o;
    let c = p[2] - ray.o;
    let ax = a[kx] - s.x * a[kz];
    let ay = a[ky] - s.y * a[kz];
    let bx = b[kx] - s.x * b[kz];
    let by = b[ky] - s.y * b[kz];
    let cx = c[kx] - s.x * c[kz];
    let cy = c[ky] - s.y * c[kz];
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let t_scaled = s.z * (u * a[kz] + v * b[kz] + w * c[kz]);
    let t = t_scaled / det;
    if !(t > 0.0 && t < ray.t_max) {
        return None;
    }
    Some((t, Vec2::new(v / det, w / det)))
}

/// Triangles tested side by side, one per lane of a [`TrianglePacket`].
pub const LANES: usize = 8;

/// Up to [`LANES`] triangles, their corners stored axis by axis so that one ray is
/// tested against all of them with vector instructions. Unused lanes hold NaN corners,
/// which no ray hits.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub struct TrianglePacket {
    /// `p[corner][axis][lane]`.
    pub p: [[[f32; LANES]; 3]; 3],
    /// Shape number of each lane (`u32::MAX` for unused lanes).
    pub prim: [u32; LANES],
    /// Triangle of each lane within its mesh (0 for a triangle shape).
    pub tri: [u32; LANES],
}

impl TrianglePacket {
    /// A packet of the given triangles (at most [`LANES`]), with their shape and
    /// triangle numbers.
    pub fn new(triangles: &[([Vec3; 3], u32, u32)]) -> TrianglePacket {
        debug_assert!(triangles.len() <= LANES);
        let mut pk =
            TrianglePacket { p: [[[f32::NAN; LANES]; 3]; 3], prim: [u32::MAX; LANES], tri: [0; LANES] };
        for (lane, (corners, prim, tri)) in triangles.iter().enumerate() {
            for (c, corner) in corners.iter().enumerate() {
                for axis in 0..3 {
                    pk.p[c][axis][lane] = corner[axis];
                }
            }
            pk.prim[lane] = *prim;
            pk.tri[lane] = *tri;
        }
        pk
    }
}

/// The distance to each lane's triangle along the ray, infinity where it misses before
/// `t_max`, and the barycentric numerators and determinant. Lane by lane this is
/// [`intersect_triangle`], operation for operation, so both give the same bits.
#[inline(always)]
fn packet_distances(pk: &TrianglePacket, ray: &Ray, pre: &RayPre, t_max: f32) -> [[f32; LANES]; 4] {
    let (kx, ky, kz, s) = (pre.kx, pre.ky, pre.kz, pre.s);
    let (ox, oy, oz) = (ray.o[kx], ray.o[ky], ray.o[kz]);
    let corner = |c: usize| {
        let (px, py, pz) = (&pk.p[c][kx], &pk.p[c][ky], &pk.p[c][kz]);
        let mut x = [0.0f32; LANES];
        let mut y = [0.0f32; LANES];
        let mut z = [0.0f32; LANES];
        for i in 0..LANES {
            let (ax, ay, az) = (px[i] - ox, py[i] - oy, pz[i] - oz);
            x[i] = ax - s.x * az;
            y[i] = ay - s.y * az;
            z[i] = az;
        }
        (x, y, z)
    };
    let (ax, ay, az) = corner(0);
    let (bx, by, bz) = corner(1);
    let (cx, cy, cz) = corner(2);
    let mut t = [f32::INFINITY; LANES];
    let mut v = [0.0f32; LANES];
    let mut w = [0.0f32; LANES];
    let mut det = [0.0f32; LANES];
    for i in 0..LANES {
        let ui = cx[i] * by[i] - cy[i] * bx[i];
        let vi = ax[i] * cy[i] - ay[i] * cx[i];
        let wi = bx[i] * ay[i] - by[i] * ax[i];
        let outside = (ui < 0.0 || vi < 0.0 || wi < 0.0) && (ui > 0.0 || vi > 0.0 || wi > 0.0);
        let d = ui + vi + wi;
        let ti = s.z * (ui * az[i] + vi * bz[i] + wi * cz[i]) / d;
        // NaN lanes (unused, or a zero determinant's 0/0) fail the range test.
        let hit = !outside && d != 0.0 && ti > 0.0 && ti < t_max;
        t[i] = if hit { ti } else { f32::INFINITY };
        v[i] = vi;
        w[i] = wi;
        det[i] = d;
    }
    [t, v, w, det]
}

/// The nearest of a packet's triangles hit before `t_max`: (lane, distance,
/// barycentrics of corners 1 and 2). Ties go to the lowest lane.
#[inline(always)]
pub fn intersect_packet(
    pk: &TrianglePacket,
    ray: &Ray,
    pre: &RayPre,
    t_max: f32,
) -> Option<(usize, f32, Vec2)> {
    let [t, v, w, det] = packet_distances(pk, ray, pre, t_max);
    // A vector minimum, then its first lane: no branch per lane.
    let best_t = t.iter().fold(f32::INFINITY, |a, &b| a.min(b));
    if best_t == f32::INFINITY {
        return None;
    }
    let i = t.iter().position(|&x| x == best_t)?;
    Some((i, best_t, Vec2::new(v[i] / det[i], w[i] / det[i])))
}

/// Whether the ray hits any of a packet's triangles before `t_max`.
#[inline(always)]
pub fn packet_occluded(pk: &TrianglePacket, ray: &Ray, pre: &RayPre, t_max: f32) -> bool {
    packet_distances(pk, ray, pre, t_max)[0].iter().fold(false, |hit, &t| hit | (t < f32::INFINITY))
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

#[cfg(test)]
mod packet_tests {
    use super::*;

    /// Lane by lane, the packet test gives the scalar test's distance and barycentrics,
    /// bit for bit, and the nearest lane wins.
    #[test]
    fn packets_match_the_scalar_triangle_test() {
        let mut rng = crate::sampler::Rng::new(1, 2, 3);
        let mut p3 = || Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0 - 1.0;
        let mut hits = 0;
        for _ in 0..2000 {
            let tris: Vec<([Vec3; 3], u32, u32)> =
                (0..LANES as u32 - 2).map(|k| ([p3(), p3(), p3()], k + 10, k)).collect();
            let pk = TrianglePacket::new(&tris);
            let o = p3() * 2.0;
            let d = (p3() - o).normalize_or(Vec3::X);
            let ray = Ray::new(o, d);
            let pre = RayPre::new(&ray);
            let mut best: Option<(usize, f32, Vec2)> = None;
            for (lane, (t, _, _)) in tris.iter().enumerate() {
                let r = Ray { t_max: best.map_or(f32::INFINITY, |b| b.1), ..ray };
                if let Some((t, b)) = intersect_triangle(t, &r, &pre) {
                    best = Some((lane, t, b));
                }
            }
            let got = intersect_packet(&pk, &ray, &pre, f32::INFINITY);
            assert_eq!(
                got.map(|g| (g.0, g.1.to_bits(), g.2.x.to_bits(), g.2.y.to_bits())),
                best.map(|b| (b.0, b.1.to_bits(), b.2.x.to_bits(), b.2.y.to_bits()))
            );
            assert_eq!(packet_occluded(&pk, &ray, &pre, f32::INFINITY), best.is_some());
            if let Some((lane, t, _)) = best {
                assert_eq!(pk.prim[lane], lane as u32 + 10);
                // A limit at the hit excludes it.
                assert!(intersect_packet(&pk, &ray, &pre, t).is_none_or(|g| g.1 < t));
                hits += 1;
            }
        }
        assert!(hits > 200, "only {hits} rays hit: the test shows little");
    }
}
