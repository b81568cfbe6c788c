//! Emitters: every shape whose material emits.
//!
//! Next-event estimation sees every emitter on its own: each `#shape_trianglelight`,
//! each triangle of a `#meshlight`, each sphere and each box. A light tree
//! ([`tree::LightTree`]) chooses one for the receiving point and normal, and a point
//! on it is sampled by the solid angle it subtends: spheres by their cone, triangles by
//! the spherical triangle (Arvo 1995) warped toward the receiver's cosine, boxes by the
//! spherical rectangles of the faces that face the receiver (Urena et al. 2013). Tiny
//! and huge solid angles, where those formulas lose precision, are sampled by area
//! ([`shape`]). [`Lights::sample`] and [`Lights::pdf`] are that strategy and its density.
//!
//! Light paths start at a point chosen by power and area ([`Lights::sample_origin`]),
//! shape by shape; their directions are the integrators' choice (a cosine, or the
//! targeted mixture of [`crate::targets`]).

mod shape;
pub mod spherical;
pub mod tree;

use crate::base::Rgb;
use crate::geometry::{Aabb, Geometry, Prim, SurfacePoint};
use crate::sampling::{self, Distribution1D, Frame};
use crate::scene::Material;
use glam::{Vec2, Vec3};
use shape::EmitterShape;
use std::f32::consts::PI;
use tree::{LightBounds, LightTree};

/// One emitting shape.
#[derive(Clone, Copy, Debug)]
pub struct Light {
    /// Shape index.
    pub prim: u32,
    /// Emitted radiance.
    pub emission: Rgb,
    /// Surface area.
    pub area: f32,
}

impl Light {
    /// Emitted power per channel: pi * radiance * area.
    pub fn power(&self) -> Rgb {
        PI * self.emission * self.area
    }
}

/// One emitter of next-event estimation: a shape, or one triangle of a mesh.
#[derive(Clone, Copy, Debug)]
struct Emitter {
    /// Shape index.
    prim: u32,
    /// Triangle of a mesh (0 otherwise).
    tri: u32,
    /// Emitted radiance.
    emission: Rgb,
    /// Its geometry.
    shape: EmitterShape,
}

/// A point sampled on a light for next-event estimation.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// The point on the light.
    pub point: SurfacePoint,
    /// Unit direction from the reference point to it.
    pub wi: Vec3,
    /// Distance from the reference point.
    pub dist: f32,
    /// Radiance emitted toward the reference point.
    pub radiance: Rgb,
    /// Density in solid angle at the reference point, including the choice of light.
    pub pdf: f32,
}

/// A light path's first vertex: a point on a light.
#[derive(Clone, Copy, Debug)]
pub struct LightOrigin {
    /// Index of the light.
    pub light: usize,
    /// The point.
    pub point: SurfacePoint,
    /// Radiance emitted there (on the side its normal points to).
    pub radiance: Rgb,
    /// Density of the point in area, the choice of light included.
    pub pdf_area: f32,
}

/// All lights of a scene.
#[derive(Clone, Debug, Default)]
pub struct Lights {
    /// The emitting shapes, which light paths start from.
    pub lights: Vec<Light>,
    /// Choice of emitting shape, by power (light paths).
    choice: Distribution1D,
    /// Light index of each shape, or `u32::MAX`.
    of_prim: Vec<u32>,
    /// The emitters of next-event estimation.
    emitters: Vec<Emitter>,
    /// Of each shape, its first emitter (a mesh's triangles follow in order), or
    /// `u32::MAX`.
    first_emitter: Vec<u32>,
    /// The choice of emitter for a receiving point.
    tree: LightTree,
}

impl Lights {
    /// Every shape whose material emits.
    pub fn new(geo: &Geometry, materials: &[Material]) -> Lights {
        let mut lights = Vec::new();
        let mut of_prim = vec![u32::MAX; geo.prims.len()];
        let mut emitters = Vec::new();
        let mut first_emitter = vec![u32::MAX; geo.prims.len()];
        for i in 0..geo.prims.len() {
            let m = &materials[geo.material[i] as usize];
            let area = geo.area(i);
            if m.is_emissive() && area > 0.0 && area.is_finite() {
                of_prim[i] = lights.len() as u32;
                lights.push(Light { prim: i as u32, emission: m.emission, area });
                first_emitter[i] = emitters.len() as u32;
                let emitter = |tri: usize, shape| Emitter {
                    prim: i as u32,
                    tri: tri as u32,
                    emission: m.emission,
                    shape,
                };
                match geo.prims[i] {
                    Prim::Mesh(_) => {
                        // Every triangle, even one without area (never chosen), so that
                        // a triangle's emitter is found by its index.
                        for k in 0..geo.triangle_count(i) {
                            emitters.push(emitter(k, EmitterShape::triangle(geo, i, k as u32)));
                        }
                    }
                    Prim::Triangle(_) => emitters.push(emitter(0, EmitterShape::triangle(geo, i, 0))),
                    Prim::Sphere { center, radius } => {
                        emitters.push(emitter(0, EmitterShape::Sphere { center, radius }))
                    }
                    Prim::Box(b) => emitters.push(emitter(0, EmitterShape::Box(b))),
                }
            }
        }
        let choice = Distribution1D::new(lights.iter().map(|l: &Light| {
            let p = l.power();
            ((p.x + p.y + p.z) / 3.0) as f64
        }));
        let bounds: Vec<LightBounds> = emitters.iter().map(Emitter::bounds).collect();
        let tree = LightTree::new(&bounds);
        Lights { lights, choice, of_prim, emitters, first_emitter, tree }
    }

    /// Whether the scene has any light.
    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }

    /// Number of emitting shapes.
    pub fn len(&self) -> usize {
        self.lights.len()
    }

    /// Number of emitters that next-event estimation chooses among (a mesh's triangles
    /// each count).
    pub fn emitter_count(&self) -> usize {
        self.emitters.len()
    }

    /// The light of shape `prim`, if it emits.
    #[inline(always)]
    pub fn of_shape(&self, prim: u32) -> Option<usize> {
        match self.of_prim.get(prim as usize) {
            Some(&l) if l != u32::MAX => Some(l as usize),
            _ => None,
        }
    }

    /// The emitter of surface point `sp`, if it emits.
    #[inline(always)]
    fn emitter_of(&self, sp: &SurfacePoint) -> Option<usize> {
        match self.first_emitter.get(sp.prim as usize) {
            Some(&e) if e != u32::MAX => {
                let e = e as usize + sp.tri as usize;
                self.emitters.get(e).filter(|em| em.prim == sp.prim).map(|_| e)
            }
            _ => None,
        }
    }

    /// Radiance leaving the emitter at `sp` toward direction `w` (pointing away).
    pub fn emitted(&self, sp: &SurfacePoint, w: Vec3) -> Rgb {
        match self.of_shape(sp.prim) {
            Some(l) if w.dot(sp.ng) > 0.0 => self.lights[l].emission,
            _ => Rgb::ZERO,
        }
    }

    /// The choice of emitting shape, by power, that light paths start with.
    pub fn choice(&self) -> &Distribution1D {
        &self.choice
    }

    /// An emitting shape chosen by power with `u`, and the probability of choosing it.
    #[inline(always)]
    pub fn choose(&self, u: f32) -> Option<(usize, f32)> {
        self.choice.sample(u)
    }

    /// Samples a point on a light as seen from `p`, a receiver of geometric normal `n`
    /// (zero where there is none): an emitter chosen by the light tree with `u_choice`,
    /// a point on it by its solid angle with `u`.
    #[inline]
    pub fn sample(&self, geo: &Geometry, p: Vec3, n: Vec3, u_choice: f32, u: Vec2) -> Option<LightSample> {
        let (e, pick) = self.tree.sample(p, n, u_choice)?;
        let em = &self.emitters[e];
        let (point, pdf) = em.shape.sample(geo, em.prim, em.tri, p, n, u)?;
        let w = point.p - p;
        let dist = w.length();
        if !(dist > 0.0) {
            return None;
        }
        let wi = w / dist;
        if wi.dot(point.ng) >= 0.0 || !(pdf > 0.0) {
            return None;
        }
        Some(LightSample { point, wi, dist, radiance: em.emission, pdf: pick * pdf })
    }

    /// Density (solid angle at `p`, a receiver of normal `n`) with which
    /// [`Lights::sample`] picks point `q` of the light hit in direction `wi`.
    #[inline]
    pub fn pdf(&self, p: Vec3, n: Vec3, q: &SurfacePoint, wi: Vec3) -> f32 {
        let Some(e) = self.emitter_of(q) else { return 0.0 };
        if wi.dot(q.ng) >= 0.0 {
            return 0.0;
        }
        let pick = self.tree.pmf(p, n, e);
        if pick == 0.0 {
            return 0.0;
        }
        pick * self.emitters[e].shape.pdf(p, n, q, wi)
    }

    /// A light path's first vertex: a light chosen by power and a point on it by area.
    pub fn sample_origin(&self, geo: &Geometry, u_choice: f32, u_pos: Vec2) -> Option<LightOrigin> {
        let (li, pick) = self.choice.sample(u_choice)?;
        Some(self.origin_on(geo, li, pick, u_pos))
    }

    /// A point by area on light `li`, the light being chosen with probability `pick`.
    pub fn origin_on(&self, geo: &Geometry, li: usize, pick: f32, u_pos: Vec2) -> LightOrigin {
        let light = &self.lights[li];
        let point = geo.sample_area(light.prim as usize, u_pos);
        LightOrigin { light: li, point, radiance: light.emission, pdf_area: pick / light.area }
    }

    /// The area density with which [`Lights::sample_origin`] picks emitter point `sp`
    /// (zero where nothing emits).
    pub fn origin_pdf(&self, sp: &SurfacePoint) -> f32 {
        self.of_shape(sp.prim).map_or(0.0, |li| self.choice.pmf(li) / self.lights[li].area)
    }
}

impl Emitter {
    /// What the light tree knows of it.
    fn bounds(&self) -> LightBounds {
        let phi = (self.emission.x + self.emission.y + self.emission.z) / 3.0 * PI * self.shape.area();
        let (bounds, axis, cos_theta_o): (Aabb, Vec3, f32) = self.shape.bounds();
        LightBounds::new(bounds, phi, axis, cos_theta_o)
    }
}

/// A cosine-distributed direction about `n` and its density (solid angle): how light
/// leaves a diffuse emitter.
pub fn cosine_emission(n: Vec3, u: Vec2) -> (Vec3, f32) {
    let local = sampling::cosine_hemisphere(u);
    (Frame::new(n).to_world(local), local.z / PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::MeshShape;
    use crate::geometry::shapes::{RayPre, intersect_triangle};
    use crate::geometry::{Geometry, Ray};
    use crate::mesh::MeshData;
    use crate::sampler::Rng;
    use crate::scene::SideCoefficients;
    use spherical::SphericalTriangle;
    use std::sync::Arc;

    /// Emitting materials of radiance 1, 3 and 0.2 (numbers 0, 1, 2).
    fn materials() -> Vec<Material> {
        let side = SideCoefficients { diffuse: Rgb::ZERO, specular: Rgb::ZERO, exponent: 0.0 };
        [1.0, 3.0, 0.2]
            .map(|e| Material {
                surface: side,
                emission: Rgb::new(e, e * 0.5, e * 0.25),
                internal: side,
                transmit_diffuse: Rgb::ZERO,
                transmit_specular: Rgb::ZERO,
                transmit_exponent: 0.0,
                kt: 0.0,
                ior: 1.0,
                texture: None,
            })
            .to_vec()
    }

    /// The scene of `prims` (and `mesh`, a mesh shape placed last), with materials
    /// cycling through [`materials`], and its lights.
    fn scene(prims: Vec<Prim>, mesh: Option<MeshData>) -> (Geometry, Lights) {
        let mut prims = prims;
        let mut meshes = Vec::new();
        if let Some(data) = mesh {
            meshes.push(MeshShape::new(Arc::new(data), Vec3::ZERO, true));
            prims.push(Prim::Mesh(0));
        }
        let mut geo = Geometry::from_prims(prims);
        geo.meshes = meshes;
        geo.material = (0..geo.prims.len() as u32).map(|i| i % 3).collect();
        let lights = Lights::new(&geo, &materials());
        (geo, lights)
    }

    /// Where the ray from `p` along `d` meets emitter `e` from its emitting side.
    fn hit(geo: &Geometry, e: &Emitter, p: Vec3, d: Vec3) -> Option<SurfacePoint> {
        let ray = Ray::new(p, d);
        let pre = RayPre::new(&ray);
        let q = match e.shape {
            EmitterShape::Triangle { corners, .. } => {
                let (_, b) = intersect_triangle(&corners, &ray, &pre)?;
                match geo.prims[e.prim as usize] {
                    Prim::Mesh(m) => geo.mesh_point(e.prim as usize, &geo.meshes[m as usize], e.tri, b),
                    _ => geo.triangle_point(e.prim as usize, &corners, b),
                }
            }
            _ => {
                let h = geo.intersect(e.prim, &ray, &pre)?;
                geo.surface_point(&ray, &h)
            }
        };
        (d.dot(q.ng) < 0.0).then_some(q)
    }

    /// The density in solid angle at `p` with which `Lights::sample` draws direction `d`:
    /// the sum over the emitters that direction meets (the sampler does not know which
    /// hides which).
    fn density(geo: &Geometry, lights: &Lights, p: Vec3, n: Vec3, d: Vec3) -> f64 {
        (0..lights.emitters.len())
            .filter_map(|e| {
                let q = hit(geo, &lights.emitters[e], p, d)?;
                Some(f64::from(lights.tree.pmf(p, n, e) * lights.emitters[e].shape.pdf(p, n, &q, d)))
            })
            .sum()
    }

    /// `Lights::sample` from `p` (normal `n`) against its density: the density
    /// integrates to one over the sphere (the cap of directions about `axis` down to
    /// cosine `c_min`, which must hold every emitter), each sample's density is the one
    /// `Lights::pdf` gives its point, and a histogram of 300,000 directions over 24 x 48
    /// cells of the cap matches the density integrated over each cell (chi-square below
    /// the 0.1% quantile, cells expected fewer than 5 times pooled). The integral over a
    /// cell is a sum over 32 x 32 directions, fine enough that a light's edge crossing a
    /// cell moves its expected count by less than the count's own noise; so the lights
    /// must not be much smaller than a cell.
    fn check(geo: &Geometry, lights: &Lights, p: Vec3, n: Vec3, axis: Vec3, c_min: f32, what: &str) {
        let frame = Frame::new(axis);
        let (nc, nphi, sub) = (24usize, 48usize, 32usize);
        let cell = |d: Vec3| {
            let l = Vec3::new(d.dot(frame.s), d.dot(frame.t), d.dot(frame.n));
            if l.z < c_min {
                return None;
            }
            let ic = (((l.z - c_min) / (1.0 - c_min) * nc as f32) as usize).min(nc - 1);
            let phi = l.y.atan2(l.x).rem_euclid(2.0 * PI);
            let ip = ((phi / (2.0 * PI) * nphi as f32) as usize).min(nphi - 1);
            Some(ic * nphi + ip)
        };
        let mut expected = vec![0.0f64; nc * nphi];
        let d_omega = f64::from(1.0 - c_min) * 2.0 * std::f64::consts::PI / (nc * nphi * sub * sub) as f64;
        for jc in 0..nc * sub {
            let c = c_min + (1.0 - c_min) * (jc as f32 + 0.5) / (nc * sub) as f32;
            let s = (1.0 - c * c).max(0.0).sqrt();
            for jp in 0..nphi * sub {
                let phi = 2.0 * PI * (jp as f32 + 0.5) / (nphi * sub) as f32;
                let d = frame.to_world(Vec3::new(s * phi.cos(), s * phi.sin(), c));
                expected[(jc / sub) * nphi + jp / sub] += density(geo, lights, p, n, d) * d_omega;
            }
        }
        let total: f64 = expected.iter().sum();
        let draws = 300_000;
        let mut counts = vec![0.0f64; nc * nphi];
        let (mut outside, mut worst) = (0.0f64, 0.0f32);
        let mut rng = Rng::new(9, 1, 2);
        for _ in 0..draws {
            let Some(ls) = lights.sample(geo, p, n, rng.uniform(), rng.uniform2()) else {
                outside += 1.0;
                continue;
            };
            let again = lights.pdf(p, n, &ls.point, ls.wi);
            worst = worst.max((again - ls.pdf).abs() / ls.pdf);
            match cell(ls.wi) {
                Some(k) => counts[k] += 1.0,
                None => outside += 1.0,
            }
        }
        assert!(worst < 1e-6, "{what}: a sample's density and its point's differ by {worst}");
        let (mut chi2, mut dof, mut pooled) =
            (0.0f64, 0usize, (outside, (1.0 - total).max(0.0) * draws as f64));
        for (c, e) in counts.iter().zip(&expected) {
            let e = e * draws as f64;
            if e < 5.0 {
                pooled = (pooled.0 + c, pooled.1 + e);
            } else {
                chi2 += (c - e).powi(2) / e;
                dof += 1;
            }
        }
        if pooled.1 >= 1.0 {
            chi2 += (pooled.0 - pooled.1).powi(2) / pooled.1;
            dof += 1;
        }
        // The 0.1% quantile, by the Wilson-Hilferty approximation.
        let k = dof.saturating_sub(1).max(1) as f64;
        let limit = k * (1.0 - 2.0 / (9.0 * k) + 3.09 * (2.0 / (9.0 * k)).sqrt()).powi(3);
        assert!(dof > 20, "{what}: only {dof} cells");
        assert!(chi2 < limit, "{what}: chi-square {chi2} over {dof} cells, limit {limit}");
    }

    /// A cap about the direction from `p` to `c` wide enough for a shape of radius `r` there.
    fn cap(p: Vec3, c: Vec3, r: f32) -> (Vec3, f32) {
        let d = c - p;
        let sin = (r / d.length()).min(1.0);
        (d.normalize(), if sin >= 0.999 { -1.0 } else { (1.0 - sin * sin).sqrt() - 0.02 })
    }

    #[test]
    fn spherical_triangle_matches_its_density() {
        let corners = [Vec3::new(-0.4, 1.0, -0.3), Vec3::new(0.5, 1.1, -0.2), Vec3::new(0.1, 0.9, 0.6)];
        // Wound so that it emits downward, toward the receivers.
        let (geo, lights) = scene(vec![Prim::Triangle(corners)], None);
        let c = (corners[0] + corners[1] + corners[2]) / 3.0;
        for (p, n, what) in [
            (Vec3::new(0.2, 0.0, 0.1), Vec3::new(0.3, 1.0, 0.2).normalize(), "warped toward a tilted cosine"),
            (Vec3::new(-0.6, 0.2, 0.4), Vec3::X, "warped toward a grazing cosine"),
            (Vec3::new(0.0, 0.3, 0.0), Vec3::ZERO, "uniform in solid angle"),
        ] {
            let (axis, c_min) = cap(p, c, 0.75);
            check(&geo, &lights, p, n, axis, c_min, what);
        }
    }

    /// Triangles seen under a solid angle too small or too large for the spherical
    /// formulas are sampled by area: density squared distance over cosine and area.
    #[test]
    fn extreme_triangles_are_sampled_by_area() {
        let s = 0.004;
        let tiny = [Vec3::new(0.0, 1.0, 0.0), Vec3::new(s, 1.0, 0.0), Vec3::new(0.0, 1.0, s)];
        let huge = [Vec3::new(-1.0, 1.0, -1.0), Vec3::new(1.0, 1.0, -1.0), Vec3::new(0.0, 1.0, 1.0)];
        for (corners, p) in [(tiny, Vec3::new(0.1, 0.0, 0.2)), (huge, Vec3::new(0.0, 0.998, -0.3))] {
            let (geo, lights) = scene(vec![Prim::Triangle(corners)], None);
            let dirs = corners.map(|c| (c - p).normalize());
            let omega = SphericalTriangle::new(dirs[0], dirs[1], dirs[2]).map_or(0.0, |st| st.area);
            assert!(!(shape::MIN_SOLID_ANGLE..=shape::MAX_SOLID_ANGLE).contains(&omega), "{omega}");
            let area = 0.5 * (corners[1] - corners[0]).cross(corners[2] - corners[0]).length();
            let mut rng = Rng::new(4, 0, 0);
            let mut mean = Vec3::ZERO;
            for _ in 0..10_000 {
                let ls = lights.sample(&geo, p, Vec3::Y, rng.uniform(), rng.uniform2()).unwrap();
                let want = ls.dist * ls.dist / (ls.wi.y.abs() * area);
                assert!((ls.pdf - want).abs() < 1e-4 * want, "{} against {want}", ls.pdf);
                assert_eq!(ls.pdf, lights.pdf(p, Vec3::Y, &ls.point, ls.wi));
                mean += ls.point.p / 10_000.0;
            }
            // Uniform by area: the points' mean is the centroid.
            let c = (corners[0] + corners[1] + corners[2]) / 3.0;
            assert!((mean - c).length() < 0.02 * (corners[1] - corners[0]).length(), "{mean} against {c}");
        }
    }

    #[test]
    fn box_faces_match_their_density() {
        let b = Aabb { min: Vec3::new(-0.3, 0.8, -0.2), max: Vec3::new(0.4, 1.2, 0.3) };
        let (geo, lights) = scene(vec![Prim::Box(b)], None);
        let c = b.center();
        for (p, what) in [
            (Vec3::new(-0.9, 0.1, -0.8), "three faces"),
            (Vec3::new(0.9, 1.0, 0.0), "one face"),
            (Vec3::new(0.0, 0.2, 0.0), "one face, from below"),
        ] {
            let (axis, c_min) = cap(p, c, 0.5);
            check(&geo, &lights, p, Vec3::Y, axis, c_min, what);
        }
    }

    #[test]
    fn spheres_match_their_density() {
        let (geo, lights) = scene(vec![Prim::Sphere { center: Vec3::new(0.3, 1.0, 0.2), radius: 0.3 }], None);
        let p = Vec3::new(0.0, 0.0, 0.0);
        let (axis, c_min) = cap(p, Vec3::new(0.3, 1.0, 0.2), 0.3);
        check(&geo, &lights, p, Vec3::Y, axis, c_min, "sphere");
    }

    /// Two dozen lights of every kind and of different power, and a mesh whose triangles
    /// are emitters of their own, all around the receiver: the tree's choice and each
    /// emitter's sampling together.
    #[test]
    fn many_lights_match_their_density() {
        let mut rng = Rng::new(21, 0, 0);
        let mut prims = Vec::new();
        for k in 0..24 {
            let d = sampling::uniform_sphere(rng.uniform2());
            let c = d * (1.2 + 1.5 * rng.uniform());
            let r = 0.05 + 0.15 * rng.uniform();
            prims.push(match k % 3 {
                0 => Prim::Sphere { center: c, radius: r },
                1 => {
                    // Facing the receiver at the origin.
                    let f = Frame::new(-d);
                    let t = [f.s * r, f.t * r, -(f.s + f.t) * r].map(|v| c + v);
                    Prim::Triangle(if (t[1] - t[0]).cross(t[2] - t[0]).dot(d) < 0.0 {
                        t
                    } else {
                        [t[0], t[2], t[1]]
                    })
                }
                _ => Prim::Box(Aabb { min: c - r, max: c + r }),
            });
        }
        // A strip of 12 triangles above, facing down.
        let mut mesh = MeshData::default();
        for k in 0..7 {
            let x = -0.6 + 0.2 * k as f32;
            mesh.positions.push(Vec3::new(x, 0.9, -0.3));
            mesh.positions.push(Vec3::new(x, 0.95, 0.3));
        }
        for k in 0..6u32 {
            mesh.triangles.push([2 * k, 2 * k + 2, 2 * k + 1]);
            mesh.triangles.push([2 * k + 1, 2 * k + 2, 2 * k + 3]);
        }
        let (geo, lights) = scene(prims, Some(mesh));
        assert_eq!(lights.emitter_count(), 24 + 12);
        let p = Vec3::ZERO;
        for n in [Vec3::new(0.2, 1.0, -0.1).normalize(), Vec3::ZERO] {
            let pmf: Vec<f64> =
                (0..lights.emitter_count()).map(|e| f64::from(lights.tree.pmf(p, n, e))).collect();
            let total: f64 = pmf.iter().sum();
            assert!((total - 1.0).abs() < 1e-5, "the choices sum to {total}");
            // The density over the whole sphere, by 1536 x 3072 directions.
            let (nc, nphi) = (1536usize, 3072usize);
            let mut integral = 0.0;
            for jc in 0..nc {
                let c = -1.0 + 2.0 * (jc as f32 + 0.5) / nc as f32;
                let s = (1.0 - c * c).max(0.0).sqrt();
                for jp in 0..nphi {
                    let phi = 2.0 * PI * (jp as f32 + 0.5) / nphi as f32;
                    integral += density(&geo, &lights, p, n, Vec3::new(s * phi.cos(), s * phi.sin(), c));
                }
            }
            integral *= 4.0 * std::f64::consts::PI / (nc * nphi) as f64;
            assert!((integral - 1.0).abs() < 1e-2, "the density integrates to {integral}");
            // Each emitter is drawn as often as the tree's choice says (chi-square below
            // the 0.1% quantile of 35 degrees of freedom, 66.6), and each sample's density
            // is the choice's probability times the emitter's.
            let draws = 200_000;
            let mut counts = vec![0.0f64; pmf.len()];
            let mut rng = Rng::new(5, 5, 5);
            for _ in 0..draws {
                let ls =
                    lights.sample(&geo, p, n, rng.uniform(), rng.uniform2()).expect("every light faces p");
                let e = lights.emitter_of(&ls.point).expect("the point is on an emitter");
                assert_eq!(ls.pdf, lights.pdf(p, n, &ls.point, ls.wi));
                counts[e] += 1.0;
            }
            let chi2: f64 = counts
                .iter()
                .zip(&pmf)
                .map(|(c, q)| (c - q * draws as f64).powi(2) / (q * draws as f64))
                .sum();
            assert!(chi2 < 66.6, "chi-square {chi2} of the emitters drawn");
        }
    }
}
