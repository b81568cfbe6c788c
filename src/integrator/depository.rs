//! Depositories (illumination maps): a grid of texels over every shape's surface, each
//! holding the flux that light paths brought to it, on each side of the surface.
//!
//! Parameterizations, chosen so that every texel has a known area on the real surface:
//! - spheres: the cylindrical equal-area map, u = 0.5 + atan2(x, z) / 2pi, v = (y + 1) / 2
//!   for the unit direction (x, y, z) from the centre; all texels have area 4 pi r^2 / (w h);
//! - triangles: the square-root warp that samples triangles uniformly,
//!   (s, t) = ((b1 + b2)^2, b2 / (b1 + b2)), which maps the whole unit square onto the
//!   triangle with constant Jacobian: all texels have area A / (w h), none is wasted;
//! - boxes: the w h texels are shared among the six faces in proportion to their areas,
//!   each face's grid as close to square texels as whole numbers allow; a face's texels
//!   have area A_face / (w_face h_face);
//! - meshes: the w h texels are shared among the triangles in proportion to their
//!   areas (at least one each), each triangle's grid laid over it by the triangles'
//!   warp above.
//!
//! Lookups are nearest-texel: each texel belongs to one face of one shape, so no light
//! leaks across edges, and the flux a texel received is divided by exactly the area it
//! was gathered over. Storage is sparse (only texels that received light exist), so
//! memory follows the light paths, not w x h times the number of shapes.

use crate::base::Rgb;
use crate::geometry::mesh::triangle_area;
use crate::geometry::shapes::{box_face, box_face_area, box_face_uv};
use crate::geometry::{Geometry, MeshShape, Prim, SurfacePoint};
use crate::material::Bsdf;
use glam::Vec3;
use std::collections::HashMap;
use std::f32::consts::PI;
use std::hash::{BuildHasherDefault, Hasher};

/// How one shape's texels are laid out.
#[derive(Clone, Copy, Debug)]
enum ShapeLayout {
    /// One w x h grid with equal texel areas (spheres, triangles).
    Grid { texel_area: f32 },
    /// Six grids, one per face: (width, height, first texel) and texel area.
    Box { faces: [(u32, u32, u32, f32); 6] },
    /// One grid per triangle, `grids[first..first + count]` of [`Layout::triangle_grids`],
    /// with `texels` texels in all.
    Mesh { first: usize, count: usize, texels: u64 },
}

/// A grid of texels over one triangle of a mesh.
#[derive(Clone, Copy, Debug)]
struct TriangleGrid {
    width: u32,
    height: u32,
    /// Index of its first texel among the mesh's.
    first: u32,
    /// Area of each of its texels.
    texel_area: f32,
}

/// Texel layout of every shape.
#[derive(Clone, Debug)]
pub struct Layout {
    width: u32,
    height: u32,
    shapes: Vec<ShapeLayout>,
    /// The grids of every mesh's triangles.
    triangle_grids: Vec<TriangleGrid>,
}

impl Layout {
    /// A `width x height` budget of texels for each shape of `geo`.
    pub fn new(geo: &Geometry, width: u32, height: u32) -> Layout {
        let budget = width as f64 * height as f64;
        let mut triangle_grids = Vec::new();
        let shapes = (0..geo.prims.len())
            .map(|i| match geo.prims[i] {
                Prim::Mesh(m) => {
                    let first = triangle_grids.len();
                    let texels = mesh_grids(&geo.meshes[m as usize], budget, &mut triangle_grids);
                    ShapeLayout::Mesh { first, count: triangle_grids.len() - first, texels }
                }
                Prim::Box(b) => {
                    let areas: [f32; 6] = std::array::from_fn(|f| box_face_area(&b, f));
                    let total: f32 = areas.iter().sum();
                    let d = b.max - b.min;
                    let mut first = 0u32;
                    let faces = std::array::from_fn(|f| {
                        let n = (budget * (areas[f] / total) as f64).round().max(1.0);
                        // Face extents along its u and v (see `box_face_uv`).
                        let (eu, ev) = match f / 2 {
                            0 => (d.z, d.y),
                            1 => (d.x, d.z),
                            _ => (d.x, d.y),
                        };
                        let fw = (n * (eu / ev) as f64).sqrt().round().clamp(1.0, 65536.0) as u32;
                        let fh = (n / fw as f64).round().clamp(1.0, 65536.0) as u32;
                        let entry = (fw, fh, first, areas[f] / (fw * fh) as f32);
                        first += fw * fh;
                        entry
                    });
                    ShapeLayout::Box { faces }
                }
                _ => ShapeLayout::Grid { texel_area: geo.area(i) / (width as f32 * height as f32) },
            })
            .collect();
        Layout { width, height, shapes, triangle_grids }
    }

    /// The texel of shape `sp.prim` that contains `sp.p`, and its area.
    pub fn texel(&self, geo: &Geometry, sp: &SurfacePoint) -> (u32, f32) {
        let i = sp.prim as usize;
        let cell = |s: f32, t: f32, w: u32, h: u32| -> u32 {
            let x = ((s * w as f32) as u32).min(w - 1);
            let y = ((t * h as f32) as u32).min(h - 1);
            y * w + x
        };
        match (self.shapes[i], geo.prims[i]) {
            (ShapeLayout::Grid { texel_area }, Prim::Sphere { center, .. }) => {
                let d = (sp.p - center).normalize_or(Vec3::Y);
                let u = (0.5 + d.x.atan2(d.z) / (2.0 * PI)).clamp(0.0, 1.0);
                let v = ((d.y + 1.0) * 0.5).clamp(0.0, 1.0);
                (cell(u, v, self.width, self.height), texel_area)
            }
            (ShapeLayout::Grid { texel_area }, Prim::Triangle(p)) => {
                let (s, t) = triangle_warp(&p, sp.p);
                (cell(s, t, self.width, self.height), texel_area)
            }
            (ShapeLayout::Box { faces }, Prim::Box(b)) => {
                let f = box_face(&b, sp.p);
                let uv = box_face_uv(&b, f, sp.p);
                let (fw, fh, first, area) = faces[f];
                (first + cell(uv.x, uv.y, fw, fh), area)
            }
            (ShapeLayout::Mesh { first, count, .. }, Prim::Mesh(_)) if (sp.tri as usize) < count => {
                let g = self.triangle_grids[first + sp.tri as usize];
                let Some(p) = geo.triangle_corners(i, sp.tri) else { return (0, f32::INFINITY) };
                let (s, t) = triangle_warp(&p, sp.p);
                (g.first + cell(s, t, g.width, g.height), g.texel_area)
            }
            _ => (0, f32::INFINITY),
        }
    }

    /// Size of shape `i`'s depository image (boxes: the six faces side by side) and,
    /// for each texel index, its position in that image.
    pub fn image_size(&self, i: usize) -> (u32, u32) {
        match self.shapes[i] {
            ShapeLayout::Grid { .. } => (self.width, self.height),
            ShapeLayout::Mesh { texels, .. } => {
                let w = (texels as f64).sqrt().ceil().max(1.0) as u32;
                (w, (texels.div_ceil(w as u64) as u32).max(1))
            }
            ShapeLayout::Box { faces } => {
                (faces.iter().map(|f| f.0).sum(), faces.iter().map(|f| f.1).max().unwrap_or(1))
            }
        }
    }

    /// Where texel `texel` of shape `i` goes in its depository image (x right, y down,
    /// v up), and its area.
    pub fn texel_position(&self, i: usize, texel: u32) -> (u32, u32, f32) {
        match self.shapes[i] {
            ShapeLayout::Grid { texel_area } => {
                let (x, y) = (texel % self.width, texel / self.width);
                (x, self.height - 1 - y, texel_area)
            }
            ShapeLayout::Box { faces } => {
                let mut x0 = 0;
                let (_, h) = self.image_size(i);
                for (fw, fh, first, area) in faces {
                    if texel < first + fw * fh {
                        let t = texel - first;
                        return (x0 + t % fw, h - 1 - t / fw, area);
                    }
                    x0 += fw;
                }
                (0, 0, 0.0)
            }
            ShapeLayout::Mesh { first, count, .. } => {
                // The mesh's texels row by row; each has its triangle's texel area.
                let (w, h) = self.image_size(i);
                let grids = &self.triangle_grids[first..first + count];
                let k = grids.partition_point(|g| g.first <= texel).saturating_sub(1);
                let area = grids.get(k).map_or(0.0, |g| g.texel_area);
                (texel % w, h - 1 - texel / w, area)
            }
        }
    }

    /// Number of texels of shape `i`.
    pub fn texel_count(&self, i: usize) -> u64 {
        match self.shapes[i] {
            ShapeLayout::Grid { .. } => self.width as u64 * self.height as u64,
            ShapeLayout::Box { faces } => faces.iter().map(|f| f.0 as u64 * f.1 as u64).sum(),
            ShapeLayout::Mesh { texels, .. } => texels,
        }
    }
}

/// Shares `budget` texels among the triangles of `mesh` by area, at least one each,
/// appending a grid per triangle to `grids`; returns the mesh's texel count. When the
/// shares would not fit 32-bit texel numbers, every triangle gets one texel.
fn mesh_grids(mesh: &MeshShape, budget: f64, grids: &mut Vec<TriangleGrid>) -> u64 {
    let areas: Vec<f32> = (0..mesh.len()).map(|k| triangle_area(&mesh.corners(k))).collect();
    let total: f64 = areas.iter().map(|&a| a as f64).sum();
    let share = |a: f32| if total > 0.0 { (budget * a as f64 / total).round().max(1.0) } else { 1.0 };
    let sum: f64 = areas.iter().map(|&a| share(a)).sum();
    let one_each = sum > u32::MAX as f64;
    let mut first = 0u64;
    for &a in &areas {
        let n = if one_each { 1.0 } else { share(a) };
        let w = n.sqrt().round().clamp(1.0, 65536.0) as u32;
        let h = (n / w as f64).round().clamp(1.0, 65536.0) as u32;
        grids.push(TriangleGrid { width: w, height: h, first: first as u32, texel_area: a / (w * h) as f32 });
        first += w as u64 * h as u64;
    }
    first
}

/// The equal-area square-root warp of a point `q` of triangle `p` onto the unit square:
/// (s, t) = ((b1 + b2)^2, b2 / (b1 + b2)).
fn triangle_warp(p: &[Vec3; 3], q: Vec3) -> (f32, f32) {
    let (b1, b2) = barycentrics(p, q);
    let sum = b1 + b2;
    let s = (sum * sum).clamp(0.0, 1.0);
    let t = if sum > 0.0 { (b2 / sum).clamp(0.0, 1.0) } else { 0.0 };
    (s, t)
}

/// Barycentric weights of corners 1 and 2 of triangle `p` at point `q` (in its plane).
fn barycentrics(p: &[Vec3; 3], q: Vec3) -> (f32, f32) {
    let (e1, e2, d) = (p[1] - p[0], p[2] - p[0], q - p[0]);
    let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (d20, d21) = (d.dot(e1), d.dot(e2));
    let denom = d00 * d11 - d01 * d01;
    if denom == 0.0 {
        return (0.0, 0.0);
    }
    ((d11 * d20 - d01 * d21) / denom, (d00 * d21 - d01 * d20) / denom)
}

/// A fast hasher for texel keys (a multiplicative mix; keys are already well spread).
#[derive(Default)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_u64(&mut self, k: u64) {
        self.0 = crate::base::hash::mix64(k);
    }
}

/// The key of a texel: shape, side (outside = the normal's side) and texel index.
pub fn key(prim: u32, outside: bool, texel: u32) -> u64 {
    ((prim as u64) << 33) | ((outside as u64) << 32) | texel as u64
}

/// Flux sums per texel key.
pub type FluxMap = HashMap<u64, [f64; 3], BuildHasherDefault<KeyHasher>>;

/// Adds `flux` to a texel of `map`.
#[inline]
pub fn add_flux(map: &mut FluxMap, key: u64, flux: Rgb) {
    let e = map.entry(key).or_insert([0.0; 3]);
    e[0] += flux.x as f64;
    e[1] += flux.y as f64;
    e[2] += flux.z as f64;
}

/// The flux gathered by every texel that received light.
#[derive(Clone, Debug)]
pub struct Depositories {
    /// Texel layout.
    pub layout: Layout,
    /// Flux per texel key: the sums of the flux that light paths carried, each path
    /// carrying its light's full power (f64 sums, merged in a fixed order).
    flux: FluxMap,
    /// Light paths traced from each light so far: the flux is divided by it, so that
    /// the depositories are a valid estimate after any number of light passes.
    paths: u64,
    /// The flux of every texel of both sides of every shape in one array, for the
    /// camera pass's lookups, where the texels are few enough.
    dense: Option<Dense>,
}

/// Where a texel's flux is ([`Depositories::texel_of`]), with the texel's area.
#[derive(Clone, Copy, Debug)]
pub enum Texel {
    /// In the dense array, at this index.
    Dense(usize, f32),
    /// In the hash map, under this key.
    Key(u64, f32),
    /// Nowhere: no flux.
    Empty,
}

/// Every texel's flux over the paths traced, `(sum * scale) as f32`, in an array:
/// shape `i`'s outside texels from `first[i]` on, then its inside ones, up to
/// `first[i + 1]`. A lookup is one load where a hash map's costs two cache misses (its
/// control bytes and its bucket).
#[derive(Clone, Debug)]
struct Dense {
    first: Vec<usize>,
    flux: Vec<[f32; 3]>,
}

impl Dense {
    /// The index of texel `texel` of shape `prim` on its outside or inside; None past
    /// the shape's texels (the layout's answer for a shape it has none of), which hold
    /// no flux, as they have no key in the map.
    #[inline(always)]
    fn slot(&self, prim: usize, outside: bool, texel: u32) -> Option<usize> {
        let (&at, &end) = (self.first.get(prim)?, self.first.get(prim + 1)?);
        let count = (end - at) / 2;
        let texel = texel as usize;
        (texel < count).then(|| at + if outside { texel } else { count + texel })
    }
}

/// Texels of both sides of every shape, at most, for [`Dense`] (48 MiB): more, and the
/// lookups go to the hash map.
const DENSE_TEXELS: u64 = 1 << 22;

impl Depositories {
    /// Empty depositories over `layout`.
    pub fn new(layout: Layout) -> Depositories {
        Depositories { layout, flux: HashMap::default(), paths: 0, dense: None }
    }

    /// Depositories over `layout` of the flux sums `flux` of `paths` paths per light
    /// (a light pass's, or a checkpoint's).
    pub fn of_flux(layout: Layout, flux: FluxMap, paths: u64) -> Depositories {
        let mut d = Depositories::new(layout);
        d.add_pass(flux, paths);
        d
    }

    /// The depositories hold the flux sums `flux` of `paths` paths per light (a
    /// checkpoint's) instead of their own.
    pub fn restore(&mut self, flux: FluxMap, paths: u64) {
        (self.flux, self.paths) = (flux, paths);
        self.dense = self.make_dense();
    }

    /// The flux sums per texel key.
    pub fn flux(&self) -> &FluxMap {
        &self.flux
    }

    /// Light paths traced per light.
    pub fn paths(&self) -> u64 {
        self.paths
    }

    /// Adds the flux of a light pass, after which `paths` paths per light have been
    /// traced. Each texel gets one addition, so the order of `pass` does not matter.
    pub fn add_pass(&mut self, pass: FluxMap, paths: u64) {
        for (k, v) in pass {
            let e = self.flux.entry(k).or_insert([0.0; 3]);
            (0..3).for_each(|c| e[c] += v[c]);
        }
        self.paths = paths;
        self.dense = self.make_dense();
    }

    /// [`Dense`] of the flux as it is now, where the texels are few enough.
    fn make_dense(&self) -> Option<Dense> {
        let shapes = self.layout.shapes.len();
        let mut first = Vec::with_capacity(shapes + 1);
        let mut total = 0u64;
        first.push(0);
        for i in 0..shapes {
            total += 2 * self.layout.texel_count(i);
            if total > DENSE_TEXELS {
                return None;
            }
            first.push(total as usize);
        }
        let mut dense = Dense { first, flux: vec![[0.0f32; 3]; total as usize] };
        for (&k, f) in &self.flux {
            let (prim, outside, texel) = ((k >> 33) as usize, k >> 32 & 1 != 0, k as u32);
            if let Some(at) = dense.slot(prim, outside, texel) {
                dense.flux[at] = self.scaled(f);
            }
        }
        Some(dense)
    }

    /// A texel's flux sums over the paths traced, as the lookups return it.
    #[inline(always)]
    fn scaled(&self, f: &[f64; 3]) -> [f32; 3] {
        let s = self.scale();
        [(f[0] * s) as f32, (f[1] * s) as f32, (f[2] * s) as f32]
    }

    /// The factor from flux sums to flux: one over the paths traced per light.
    #[inline]
    fn scale(&self) -> f64 {
        if self.paths > 0 { 1.0 / self.paths as f64 } else { 0.0 }
    }

    /// The radiance that `bsdf`'s diffuse reflection at `sp` sends toward `wo` of the
    /// irradiance stored there, (1 - kt) D / pi E, times a path's throughput `beta`.
    pub fn reflected(&self, geo: &Geometry, beta: Rgb, sp: &SurfacePoint, bsdf: &Bsdf, wo: Vec3) -> Rgb {
        self.reflected_by(geo, beta, bsdf.diffuse_reflectance(), sp, wo)
    }

    /// [`Depositories::reflected`] of a BSDF whose diffuse reflectance (1 - kt) D is
    /// `reflectance`.
    pub fn reflected_by(
        &self,
        geo: &Geometry,
        beta: Rgb,
        reflectance: Rgb,
        sp: &SurfacePoint,
        wo: Vec3,
    ) -> Rgb {
        Depositories::reflected_of(beta, reflectance, self.irradiance(geo, sp, wo))
    }

    /// [`Depositories::reflected_by`] of the irradiance `e` found apart.
    #[inline]
    pub fn reflected_of(beta: Rgb, reflectance: Rgb, e: Rgb) -> Rgb {
        beta * reflectance * std::f32::consts::FRAC_1_PI * e
    }

    /// Irradiance at `sp` on the side that direction `w` points to: the texel's flux
    /// divided by its area.
    pub fn irradiance(&self, geo: &Geometry, sp: &SurfacePoint, w: Vec3) -> Rgb {
        self.irradiance_of(self.texel_of(geo, sp, w))
    }

    /// The texel of `sp` on the side that `w` points to, for [`Depositories::irradiance_of`]:
    /// found apart from its flux, so that a batch of lookups finds every texel first and
    /// then loads their flux, whose cache misses overlap.
    #[inline]
    pub fn texel_of(&self, geo: &Geometry, sp: &SurfacePoint, w: Vec3) -> Texel {
        let (texel, area) = self.layout.texel(geo, sp);
        let outside = w.dot(sp.ng) >= 0.0;
        match &self.dense {
            Some(d) => {
                d.slot(sp.prim as usize, outside, texel).map_or(Texel::Empty, |at| Texel::Dense(at, area))
            }
            None => Texel::Key(key(sp.prim, outside, texel), area),
        }
    }

    /// The irradiance of texel `t`.
    #[inline]
    pub fn irradiance_of(&self, t: Texel) -> Rgb {
        match (t, &self.dense) {
            (Texel::Dense(at, area), Some(d)) => match d.flux[at] {
                [0.0, 0.0, 0.0] => Rgb::ZERO,
                f => Rgb::new(f[0], f[1], f[2]) / area,
            },
            (Texel::Key(k, area), _) => match self.flux.get(&k) {
                Some(f) => {
                    let [r, g, b] = self.scaled(f);
                    Rgb::new(r, g, b) / area
                }
                None => Rgb::ZERO,
            },
            _ => Rgb::ZERO,
        }
    }

    /// Shape `i`'s irradiance on one side as an image (None when no light landed there).
    pub fn image(&self, i: usize, outside: bool) -> Option<crate::film::Image> {
        let (w, h) = self.layout.image_size(i);
        let mut pixels = vec![[0.0f32; 3]; w as usize * h as usize];
        let mut any = false;
        for t in 0..self.layout.texel_count(i) as u32 {
            if let Some(f) = self.flux.get(&key(i as u32, outside, t)) {
                let (x, y, area) = self.layout.texel_position(i, t);
                pixels[(y * w + x) as usize] = f.map(|c| (c * self.scale() / area as f64) as f32);
                any = true;
            }
        }
        any.then_some(crate::film::Image { width: w, height: h, pixels })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Aabb;

    /// A sphere, a triangle and a box, and their layout of 8 x 6 texels each.
    fn three_shapes() -> (Geometry, Layout) {
        let geo = Geometry::from_prims(vec![
            Prim::Sphere { center: Vec3::new(1.0, 2.0, 3.0), radius: 0.7 },
            Prim::Triangle([Vec3::ZERO, Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.3, 1.0, 0.5)]),
            Prim::Box(Aabb { min: Vec3::ZERO, max: Vec3::new(1.0, 2.0, 0.5) }),
        ]);
        let layout = Layout::new(&geo, 8, 6);
        (geo, layout)
    }

    /// Uniform points on each shape fall evenly into its texels, and texel areas add up
    /// to the shape's area: the parameterizations are equal-area and use the whole grid.
    #[test]
    fn texels_are_equal_area_and_cover_the_shape() {
        let (geo, layout) = three_shapes();
        let mut rng = crate::sampler::Rng::new(3, 4, 5);
        for i in 0..3 {
            let n = layout.texel_count(i) as usize;
            let mut counts = vec![0u32; n];
            let mut area_sum = 0.0f64;
            let mut seen = vec![false; n];
            let samples = 400 * n;
            for _ in 0..samples {
                let sp = geo.sample_area(i, rng.uniform2());
                let (t, a) = layout.texel(&geo, &sp);
                counts[t as usize] += 1;
                if !seen[t as usize] {
                    seen[t as usize] = true;
                    area_sum += a as f64;
                }
            }
            assert!(
                (area_sum / geo.area(i) as f64 - 1.0).abs() < 1e-4,
                "shape {i}: texel areas sum to {area_sum}"
            );
            for (t, &c) in counts.iter().enumerate() {
                let (_, _, a) = layout.texel_position(i, t as u32);
                let expect = samples as f64 * a as f64 / geo.area(i) as f64;
                assert!((c as f64 / expect - 1.0).abs() < 0.3, "shape {i} texel {t}: {c} vs {expect}");
            }
        }
    }

    /// The dense array's irradiance is the hash map's, bit for bit, on both sides of
    /// every shape, lit texels and unlit ones.
    #[test]
    fn dense_lookups_are_the_hash_maps() {
        let (geo, layout) = three_shapes();
        let mut rng = crate::sampler::Rng::new(7, 8, 9);
        let mut flux = FluxMap::default();
        for i in 0..3u32 {
            for t in 0..layout.texel_count(i as usize) as u32 {
                // Two texels in three lit, on one side or both.
                for outside in [true, false] {
                    if rng.uniform() < 0.67 {
                        let f = Rgb::new(rng.uniform(), 3.0 * rng.uniform(), 0.1 * rng.uniform());
                        add_flux(&mut flux, key(i, outside, t), f);
                    }
                }
            }
        }
        let dense = Depositories::of_flux(layout.clone(), flux.clone(), 37);
        assert!(dense.dense.is_some());
        let mut hashed = Depositories::of_flux(layout, flux, 37);
        hashed.dense = None;
        let mut lit = 0;
        for i in 0..3 {
            for _ in 0..2000 {
                let sp = geo.sample_area(i, rng.uniform2());
                for w in [sp.ng, -sp.ng] {
                    let (a, b) = (dense.irradiance(&geo, &sp, w), hashed.irradiance(&geo, &sp, w));
                    assert_eq!(a.to_array().map(f32::to_bits), b.to_array().map(f32::to_bits));
                    lit += usize::from(a != Rgb::ZERO);
                }
            }
        }
        assert!(lit > 4000, "{lit} lookups of 12000 lit");
    }
}
