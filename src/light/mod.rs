//! Emitters: every shape whose material emits, and how next-event estimation and
//! light paths choose points on them.
//!
//! Next-event estimation chooses its light by one of two strategies
//! ([`LightSampler`]): by power (each emitting shape with probability proportional to
//! its power, a mesh light's triangles by area), or by a light tree ([`tree`]), which
//! sees every triangle of a mesh light as an emitter of its own and weighs them by
//! what they can send to the receiving point and normal. Either way spheres are
//! sampled by the solid angle they subtend, triangles and boxes by area. Light paths
//! start at a point chosen by power and area ([`Lights::sample_origin`]); their
//! directions are the integrators' choice (a cosine, or the targeted mixture of
//! [`crate::targets`]).

pub mod tree;

use crate::base::Rgb;
use crate::base::wide::{Gather, W3, Wf, Wm};
use crate::geometry::mesh::triangle_area;
use crate::geometry::shapes::intersect_sphere;
use crate::geometry::{Aabb, Geometry, Prim, Ray, SurfacePoint};
use crate::sampling::{self, Distribution1D, Frame, sphere_cone};
use crate::scene::Material;
use glam::{Vec2, Vec3};
use std::f32::consts::PI;
use tree::{LaneChoice, LightBounds, LightTree};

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

/// How next-event estimation chooses the light it samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LightSampler {
    /// The light tree where the scene's emitters make it pay ([`TREE_MIN_EMITTERS`],
    /// [`TREE_WASTE`], [`TREE_GAIN`]), by power elsewhere.
    #[default]
    Auto,
    /// Each emitting shape by its power, a mesh light's triangles by area.
    Power,
    /// The light tree, every triangle of a mesh light an emitter of its own.
    Tree,
}

impl LightSampler {
    /// Every choice.
    pub const ALL: [LightSampler; 3] = [LightSampler::Auto, LightSampler::Power, LightSampler::Tree];

    /// Its name, as the command line and the Python module spell it.
    pub fn name(self) -> &'static str {
        match self {
            LightSampler::Auto => "auto",
            LightSampler::Power => "power",
            LightSampler::Tree => "tree",
        }
    }
}

/// A name that is not a light sampler's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown light sampler `{0}`: use auto, power or tree")]
pub struct UnknownLightSampler(pub String);

impl std::str::FromStr for LightSampler {
    type Err = UnknownLightSampler;
    fn from_str(s: &str) -> Result<Self, UnknownLightSampler> {
        LightSampler::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownLightSampler(s.to_string()))
    }
}

/// `auto` considers the tree only for scenes of at least this many emitters (a mesh
/// light's triangles each count); below, power.
pub const TREE_MIN_EMITTERS: usize = 2;

/// `auto` takes the tree where power chooses, on average over the receivers, emitters
/// whose backs face the receiver with more than this probability (the tree's cones of
/// normals never choose them): a room lit by a two-sided panel (four triangles, two
/// facing each way; 0.50) renders 1.54 times as efficiently with the tree, the Blender
/// add-on's test room of emitting meshes (0.57) 1.67 times, mesh-light (0.53) 1.26
/// times; many-lights is at 0.07, the corridors and the Cornell scenes at 0.
pub const TREE_WASTE: f64 = 0.25;

/// Above this many emitters `auto` takes the tree without weighing it.
const TREE_ALWAYS_EMITTERS: usize = 4096;

/// `auto` also takes the tree where choosing by power would have more than this many times
/// the second moment of the tree's choice at the receivers (`Lights::second_moments`).
/// Measured (80 x 60, 128 spp, depth 8, one thread, against references): the Cornell
/// box (ratio 1.00) renders 0.85 times as efficiently with the tree, many-lights (1.96)
/// 1.09 times, mesh-light (2.51) 1.95 times; corridors of 4, 16 and 64 ceiling lights
/// (2.74, 3.44, 3.59) 2.9, 3.5 and 3.7 times (with a slower descent, which then left
/// many-lights at 0.73). The bound is where the first two meet, interpolated; every
/// other scene of the project is at 1.00.
pub const TREE_GAIN: f64 = 1.6;

/// One emitter of the light tree: a shape, or one triangle of a mesh light.
#[derive(Clone, Copy, Debug)]
struct Emitter {
    /// Shape index.
    prim: u32,
    /// Triangle of a mesh (0 otherwise).
    tri: u32,
    /// Emitted radiance.
    emission: Rgb,
    /// Surface area (of the triangle, for a mesh).
    area: f32,
}

/// The light tree over a scene's emitters.
#[derive(Clone, Debug, Default)]
struct TreeChoice {
    emitters: Vec<Emitter>,
    /// Of each shape, its first emitter (a mesh's triangles follow in order), or
    /// `u32::MAX`.
    first: Vec<u32>,
    tree: LightTree,
}

/// All lights of a scene.
#[derive(Clone, Debug, Default)]
pub struct Lights {
    /// The lights.
    pub lights: Vec<Light>,
    /// Choice of light, by power.
    choice: Distribution1D,
    /// Light index of each shape, or `u32::MAX`.
    of_prim: Vec<u32>,
    /// Next-event estimation's choice by the light tree, when it is used.
    tree: Option<TreeChoice>,
}

impl Lights {
    /// Every shape whose material emits, next-event estimation choosing among them as
    /// `sampler` says; `auto` weighs the tree against power at `receivers` (points and
    /// their normals: those the camera sees, say; no other sampler reads them).
    pub fn new(
        geo: &Geometry,
        materials: &[Material],
        sampler: LightSampler,
        receivers: &[(Vec3, Vec3)],
    ) -> Lights {
        let mut lights = Vec::new();
        let mut of_prim = vec![u32::MAX; geo.prims.len()];
        for i in 0..geo.prims.len() {
            let m = &materials[geo.material[i] as usize];
            let area = geo.area(i);
            if m.is_emissive() && area > 0.0 && area.is_finite() {
                of_prim[i] = lights.len() as u32;
                lights.push(Light { prim: i as u32, emission: m.emission, area });
            }
        }
        let choice = Distribution1D::new(lights.iter().map(|l: &Light| {
            let p = l.power();
            ((p.x + p.y + p.z) / 3.0) as f64
        }));
        let emitters: usize = lights.iter().map(|l| geo.triangle_count(l.prim as usize).max(1)).sum();
        let mut all = Lights { lights, choice, of_prim, tree: None };
        let tree = match sampler {
            LightSampler::Power => return all,
            LightSampler::Auto if emitters < TREE_MIN_EMITTERS => return all,
            LightSampler::Tree if all.lights.is_empty() => return all,
            _ => TreeChoice::new(geo, &all.lights),
        };
        let (tree, bounds) = tree;
        let take = match sampler {
            LightSampler::Auto if emitters <= TREE_ALWAYS_EMITTERS => {
                let (power, by_tree, waste) = all.second_moments(&tree, &bounds, receivers);
                waste > TREE_WASTE || power > TREE_GAIN * by_tree
            }
            _ => true,
        };
        all.tree = take.then_some(tree);
        all
    }

    /// The second moments of next-event estimation's weights when choosing by power
    /// and by `tree`, summed over `receivers` (points and normals): for a receiver,
    /// sum over emitters of (f_e / F)^2 / p_e, where f_e estimates what emitter e sends
    /// there (its power, the cosines at both ends toward its centre, over the squared
    /// distance), F is their sum and p_e the probability of choosing e. One where the
    /// choice follows f exactly, larger the worse it follows; their ratio is about the
    /// ratio of the noise of the two choices. Third, the mean probability with which
    /// power chooses an emitter whose back faces the receiver, at receivers some
    /// emitter faces.
    fn second_moments(
        &self,
        tree: &TreeChoice,
        bounds: &[LightBounds],
        receivers: &[(Vec3, Vec3)],
    ) -> (f64, f64, f64) {
        let (mut power, mut by_tree) = (0.0f64, 0.0f64);
        let (mut waste, mut lit) = (0.0f64, 0.0f64);
        let mut f = vec![0.0f64; tree.emitters.len()];
        for &(p, n) in receivers {
            for (e, b) in bounds.iter().enumerate() {
                let d = b.bounds.center() - p;
                let d2 = d.length_squared();
                let w = d / d2.sqrt();
                let at_light = if b.cos_theta_o <= -1.0 { 1.0 } else { (-w).dot(b.axis).max(0.0) };
                f[e] = if d2 > 0.0 { f64::from(b.phi * at_light * n.dot(w).abs() / d2) } else { 0.0 };
            }
            let total: f64 = f.iter().sum();
            if !(total > 0.0 && total.is_finite()) {
                continue;
            }
            lit += 1.0;
            for (e, &fe) in f.iter().enumerate() {
                let em = &tree.emitters[e];
                let li = self.of_shape(em.prim).unwrap_or(0);
                // Power chooses the shape, then area the triangle.
                let p_power = f64::from(self.choice.pmf(li)) * f64::from(em.area / self.lights[li].area);
                if fe <= 0.0 {
                    waste += p_power;
                    continue;
                }
                let p_tree = f64::from(tree.tree.pmf(p, n, e));
                let share2 = (fe / total).powi(2);
                power += share2 / p_power.max(1e-12);
                by_tree += share2 / p_tree.max(1e-12);
            }
        }
        (power, by_tree, if lit > 0.0 { waste / lit } else { 0.0 })
    }

    /// Whether the scene has any light.
    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }

    /// Number of lights.
    pub fn len(&self) -> usize {
        self.lights.len()
    }

    /// Whether next-event estimation chooses by the light tree.
    pub fn uses_tree(&self) -> bool {
        self.tree.is_some()
    }

    /// The light of shape `prim`, if it emits.
    #[inline(always)]
    pub fn of_shape(&self, prim: u32) -> Option<usize> {
        match self.of_prim.get(prim as usize) {
            Some(&l) if l != u32::MAX => Some(l as usize),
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

    /// The choice of light, by power.
    pub fn choice(&self) -> &Distribution1D {
        &self.choice
    }

    /// A light chosen by power with `u`, and the probability of choosing it.
    #[inline(always)]
    pub fn choose(&self, u: f32) -> Option<(usize, f32)> {
        self.choice.sample(u)
    }

    /// Samples a point on a light as seen from `p`, a receiver of geometric normal `n`
    /// (zero where there is none), for next-event estimation: the light chosen with
    /// `u_choice` (by power, or by the tree for `p` and `n`), the point with `u`.
    #[inline]
    pub fn sample(&self, geo: &Geometry, p: Vec3, n: Vec3, u_choice: f32, u: Vec2) -> Option<LightSample> {
        if let Some(t) = &self.tree {
            return t.sample(geo, p, n, u_choice, u);
        }
        let (li, pick) = self.choice.sample(u_choice)?;
        self.sample_light(geo, li, pick, p, u)
    }

    /// The light sample of [`Lights::sample`] by power, from the receiver at `p`, once
    /// it has chosen light `li` with probability `pick` (as [`Lights::choose`] does).
    #[inline]
    pub fn sample_light(
        &self,
        geo: &Geometry,
        li: usize,
        pick: f32,
        p: Vec3,
        u: Vec2,
    ) -> Option<LightSample> {
        let light = &self.lights[li];
        let i = light.prim as usize;
        shape_sample(geo, light.prim, light.emission, (pick, light.area), p, u, || geo.sample_area(i, u))
    }

    /// Density (solid angle at `p`, a receiver of normal `n`) with which
    /// [`Lights::sample`] picks point `q` of the light hit in direction `wi`.
    pub fn pdf(&self, geo: &Geometry, p: Vec3, n: Vec3, q: &SurfacePoint, wi: Vec3) -> f32 {
        if let Some(t) = &self.tree {
            return t.pdf(geo, p, n, q, wi);
        }
        let Some(li) = self.of_shape(q.prim) else { return 0.0 };
        shape_density(geo, q, (self.choice.pmf(li), self.lights[li].area), p, wi)
    }

    /// The light tree's choice for the receivers at the lanes of `on` (points `p`,
    /// normals `n`, numbers `u_choice`; in the instruction set `how` names), side by side: what [`Lights::sample`] chooses
    /// at each lane, bit for bit, before the point ([`Lights::sample_chosen`]). None
    /// when lights are chosen by power.
    #[inline(always)]
    pub fn choose_lanes(&self, p: &W3, n: &W3, u_choice: Wf, on: Wm, how: Gather) -> Option<LaneChoice> {
        self.tree.as_ref().map(|t| t.tree.sample_lanes(p, n, u_choice, on, how))
    }

    /// The light sample of [`Lights::sample`] by the tree, from the receiver at `p`,
    /// once it has chosen emitter `e` with probability `pick` ([`Lights::choose_lanes`]).
    #[inline]
    pub fn sample_chosen(
        &self,
        geo: &Geometry,
        e: usize,
        pick: f32,
        p: Vec3,
        u: Vec2,
    ) -> Option<LightSample> {
        self.tree.as_ref()?.point_on(geo, e, pick, p, u)
    }

    /// Number of the light tree's emitters (none when lights are chosen by power).
    pub fn emitter_count(&self) -> usize {
        self.tree.as_ref().map_or(0, |t| t.emitters.len())
    }

    /// The light tree's emitter `e` as [`LaneEmitter`], where it is one.
    pub fn tree_emitter(&self, geo: &Geometry, e: usize) -> Option<LaneEmitter> {
        let em = self.tree.as_ref()?.emitters.get(e)?;
        lane_emitter(geo, em.prim, em.tri, em.emission, em.area)
    }

    /// Light `l` (chosen by power) as [`LaneEmitter`], where it is one.
    pub fn power_emitter(&self, geo: &Geometry, l: usize) -> Option<LaneEmitter> {
        let light = self.lights.get(l)?;
        match geo.prims[light.prim as usize] {
            // A mesh light's triangle is chosen by area first.
            Prim::Mesh(_) => None,
            _ => lane_emitter(geo, light.prim, 0, light.emission, light.area),
        }
    }

    /// How much likelier next-event estimation from the receiver at `p` (normal `n`)
    /// picks emitter point `q` than a light path starts there: the ratio of the two
    /// area densities, which bidirectional MIS weighs the s = 1 strategy by. One when
    /// lights are chosen by power (whose weights treat the two as the same).
    pub fn sample_over_origin(&self, geo: &Geometry, p: Vec3, n: Vec3, q: &SurfacePoint) -> f32 {
        let Some(t) = &self.tree else { return 1.0 };
        let origin = self.origin_pdf(q);
        if !(origin > 0.0) {
            return 0.0;
        }
        let w = q.p - p;
        let dist2 = w.length_squared();
        if !(dist2 > 0.0) {
            return 0.0;
        }
        let wi = w / dist2.sqrt();
        // Solid angle to area at q.
        let to_area = wi.dot(q.ng).abs() / dist2;
        t.pdf(geo, p, n, q, wi) * to_area / origin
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

impl TreeChoice {
    /// The tree over `lights`, each triangle of a mesh an emitter of its own, and what
    /// it knows of each emitter (which `auto` weighs, then drops).
    fn new(geo: &Geometry, lights: &[Light]) -> (TreeChoice, Vec<LightBounds>) {
        let mut emitters = Vec::new();
        let mut first = vec![u32::MAX; geo.prims.len()];
        let mut bounds = Vec::new();
        for l in lights {
            let i = l.prim as usize;
            first[i] = emitters.len() as u32;
            let mut add = |tri: u32, area: f32, b: (Aabb, Vec3, f32)| {
                let e = Emitter { prim: l.prim, tri, emission: l.emission, area };
                let phi = (l.emission.x + l.emission.y + l.emission.z) / 3.0 * PI * area;
                bounds.push(LightBounds::new(b.0, phi, b.1, b.2));
                emitters.push(e);
            };
            match geo.prims[i] {
                Prim::Mesh(m) => {
                    // Every triangle, even one without area (never chosen), so that a
                    // triangle's emitter is found by its index.
                    let mesh = &geo.meshes[m as usize];
                    for k in 0..mesh.len() {
                        let c = mesh.corners(k);
                        add(k as u32, triangle_area(&c), triangle_bounds(&c, mesh.normals(k)));
                    }
                }
                Prim::Triangle(c) => add(0, l.area, triangle_bounds(&c, geo.shading[i].normals)),
                // Spheres and boxes emit outward at every point: every direction.
                _ => add(0, l.area, (geo.bounds(i), Vec3::Z, -1.0)),
            }
        }
        (TreeChoice { tree: LightTree::new(&bounds), emitters, first }, bounds)
    }

    /// The emitter of surface point `sp`, if it emits.
    #[inline(always)]
    fn emitter_of(&self, sp: &SurfacePoint) -> Option<usize> {
        match self.first.get(sp.prim as usize) {
            Some(&e) if e != u32::MAX => {
                let e = e as usize + sp.tri as usize;
                self.emitters.get(e).filter(|em| em.prim == sp.prim).map(|_| e)
            }
            _ => None,
        }
    }

    /// [`Lights::sample`] by the tree.
    #[inline]
    fn sample(&self, geo: &Geometry, p: Vec3, n: Vec3, u_choice: f32, u: Vec2) -> Option<LightSample> {
        let (e, pick) = self.tree.sample(p, n, u_choice)?;
        self.point_on(geo, e, pick, p, u)
    }

    /// A point on emitter `e`, chosen with probability `pick`, for the receiver at `p`.
    #[inline]
    fn point_on(&self, geo: &Geometry, e: usize, pick: f32, p: Vec3, u: Vec2) -> Option<LightSample> {
        let em = &self.emitters[e];
        let i = em.prim as usize;
        let by_area = || match geo.prims[i] {
            // Uniform barycentrics by the square-root warp, as `sample_area`.
            Prim::Mesh(m) => {
                let su = u.x.sqrt();
                let b = Vec2::new(su * (1.0 - u.y), su * u.y);
                geo.mesh_point(i, &geo.meshes[m as usize], em.tri, b)
            }
            _ => geo.sample_area(i, u),
        };
        shape_sample(geo, em.prim, em.emission, (pick, em.area), p, u, by_area)
    }

    /// [`Lights::pdf`] by the tree.
    #[inline]
    fn pdf(&self, geo: &Geometry, p: Vec3, n: Vec3, q: &SurfacePoint, wi: Vec3) -> f32 {
        let Some(e) = self.emitter_of(q) else { return 0.0 };
        let pick = self.tree.pmf(p, n, e);
        if pick == 0.0 {
            return 0.0;
        }
        shape_density(geo, q, (pick, self.emitters[e].area), p, wi)
    }
}

/// An emitter whose light points the batch makes on its lanes, with the numbers it
/// makes them from: the same points and densities as [`Lights::sample`].
#[derive(Clone, Copy, Debug)]
pub enum LaneEmitter {
    /// A flat triangle (no vertex normals), sampled by area: corners, unit normal,
    /// radiance, area.
    Triangle([Vec3; 3], Vec3, Rgb, f32),
    /// A sphere, sampled in the cone it subtends: centre, radius, radiance.
    Sphere(Vec3, f32, Rgb),
}

/// Triangle `tri` of shape `prim` (or the shape itself) as [`LaneEmitter`], where it
/// is one: an untextured flat triangle or sphere (the batch's light points carry no
/// texture coordinates).
fn lane_emitter(geo: &Geometry, prim: u32, tri: u32, emission: Rgb, area: f32) -> Option<LaneEmitter> {
    let i = prim as usize;
    if geo.textured[i] {
        return None;
    }
    match geo.prims[i] {
        Prim::Triangle(c) if geo.shading[i].normals.is_none() => {
            Some(LaneEmitter::Triangle(c, geo.shading[i].face_normal, emission, area))
        }
        Prim::Mesh(m) => {
            let mesh = &geo.meshes[m as usize];
            let k = tri as usize;
            if mesh.normals(k).is_some() {
                return None;
            }
            let c = mesh.corners(k);
            // The normal `Geometry::mesh_point` gives.
            let normal = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
            Some(LaneEmitter::Triangle(c, normal, emission, area))
        }
        Prim::Sphere { center, radius } => Some(LaneEmitter::Sphere(center, radius, emission)),
        _ => None,
    }
}

/// A triangle's box and the cone of its emitting side's normals: the side of its
/// interpolated normal (see `Geometry::shade_triangle`), one side wherever the corners'
/// normals agree on it, as interpolation keeps the sign of a linear function; both
/// sides (every direction) where they do not.
fn triangle_bounds(c: &[Vec3; 3], normals: Option<[Vec3; 3]>) -> (Aabb, Vec3, f32) {
    let bounds = Aabb { min: c[0].min(c[1]).min(c[2]), max: c[0].max(c[1]).max(c[2]) };
    let face = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or(Vec3::Z);
    let (axis, cos_theta_o) = match normals {
        None => (face, 1.0),
        Some(n) => {
            let side = n.map(|n| face.dot(n));
            if side.iter().all(|&s| s > 0.0) {
                (face, 1.0)
            } else if side.iter().all(|&s| s < 0.0) {
                (-face, 1.0)
            } else {
                (face, -1.0)
            }
        }
    };
    (bounds, axis, cos_theta_o)
}

/// The light sample, seen from `p`, of emitter shape `prim` (radiance `radiance`),
/// chosen with probability `pick` (of `(pick, area)`): a sphere by the cone it
/// subtends, anything else by area, at the point `by_area` gives (on an emitter of area
/// `area`).
#[inline(always)]
fn shape_sample(
    geo: &Geometry,
    prim: u32,
    radiance: Rgb,
    (pick, area): (f32, f32),
    p: Vec3,
    u: Vec2,
    by_area: impl FnOnce() -> SurfacePoint,
) -> Option<LightSample> {
    match geo.prims[prim as usize] {
        Prim::Sphere { center, radius } => sphere_point(geo, prim, center, radius, p, u)
            .map(|(point, one_minus)| sphere_sample(point, p, radiance, pick / (2.0 * PI * one_minus))),
        _ => area_sample(by_area(), p, radiance, pick, area),
    }
}

/// The density in solid angle at `p` with which [`shape_sample`] gives point `q`,
/// seen in direction `wi`.
#[inline(always)]
fn shape_density(geo: &Geometry, q: &SurfacePoint, (pick, area): (f32, f32), p: Vec3, wi: Vec3) -> f32 {
    match geo.prims[q.prim as usize] {
        // From inside, the sphere is never sampled (its back does not emit).
        Prim::Sphere { center, radius } => {
            sphere_cone(center, radius, p).map_or(0.0, |(_, one_minus)| pick / (2.0 * PI * one_minus))
        }
        _ => area_density(p, q, wi, pick, area),
    }
}

/// A point on the part of a sphere light that `p` sees, sampled uniformly in the cone
/// the sphere subtends, and 1 - cos of the cone's half-angle (its solid angle over 2
/// pi); None from inside, where the sphere shows only its back, which does not emit.
#[inline(always)]
fn sphere_point(
    geo: &Geometry,
    prim: u32,
    center: Vec3,
    radius: f32,
    p: Vec3,
    u: Vec2,
) -> Option<(SurfacePoint, f32)> {
    let to_c = center - p;
    let (_, one_minus) = sphere_cone(center, radius, p)?;
    let axis = to_c / to_c.length();
    let wi = Frame::new(axis).to_world(sampling::uniform_cone(u, one_minus));
    let t = intersect_sphere(center, radius, &Ray::new(p, wi)).unwrap_or_else(|| (center - p).dot(wi));
    let n = (p + wi * t - center).normalize_or(-axis);
    let q = center + n * radius;
    let point = SurfacePoint {
        p: q,
        ng: n,
        ns: n,
        uv: geo.uv(prim as usize, || crate::geometry::shapes::sphere_uv(n)),
        prim,
        tri: 0,
    };
    Some((point, one_minus))
}

/// The light sample of sphere point `point` seen from `p`, of density `pdf`.
#[inline(always)]
fn sphere_sample(point: SurfacePoint, p: Vec3, radiance: Rgb, pdf: f32) -> LightSample {
    let w = point.p - p;
    let dist = w.length();
    LightSample { point, wi: w / dist, dist, radiance, pdf }
}

/// The light sample of `point`, drawn by area on an emitter of area `area` chosen
/// with probability `pick`, seen from `p`; None where `p` sees its back.
#[inline(always)]
fn area_sample(point: SurfacePoint, p: Vec3, radiance: Rgb, pick: f32, area: f32) -> Option<LightSample> {
    let w = point.p - p;
    let dist2 = w.length_squared();
    let dist = dist2.sqrt();
    if dist == 0.0 {
        return None;
    }
    let wi = w / dist;
    let cos_l = -wi.dot(point.ng);
    if cos_l <= 0.0 {
        return None;
    }
    let pdf = pick * dist2 / (cos_l * area);
    Some(LightSample { point, wi, dist, radiance, pdf })
}

/// The density in solid angle at `p` of [`area_sample`] drawing `q`, seen in
/// direction `wi`.
#[inline(always)]
fn area_density(p: Vec3, q: &SurfacePoint, wi: Vec3, pick: f32, area: f32) -> f32 {
    let dist2 = (q.p - p).length_squared();
    let cos_l = -wi.dot(q.ng);
    if cos_l <= 0.0 {
        return 0.0;
    }
    pick * dist2 / (cos_l * area)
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
    use crate::mesh::MeshData;
    use crate::sampler::Rng;
    use crate::scene::SideCoefficients;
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

    /// The shapes `prims` and a mesh placed last, with materials cycling through
    /// [`materials`], and their lights chosen by `sampler`.
    fn scene(mut prims: Vec<Prim>, mesh: MeshData, sampler: LightSampler) -> (Geometry, Lights) {
        prims.push(Prim::Mesh(0));
        let mut geo = Geometry::from_prims(prims);
        geo.meshes = vec![MeshShape::new(Arc::new(mesh), Vec3::ZERO, true)];
        geo.material = (0..geo.prims.len() as u32).map(|i| i % 3).collect();
        let lights = Lights::new(&geo, &materials(), sampler, &[]);
        (geo, lights)
    }

    /// Every point where the ray from `p` along `d` meets an emitter from its emitting
    /// side.
    fn hits(geo: &Geometry, lights: &Lights, p: Vec3, d: Vec3) -> Vec<SurfacePoint> {
        let ray = Ray::new(p, d);
        let pre = RayPre::new(&ray);
        let mut found = Vec::new();
        for l in &lights.lights {
            let i = l.prim as usize;
            if let Prim::Mesh(m) = geo.prims[i] {
                let mesh = &geo.meshes[m as usize];
                for k in 0..mesh.len() {
                    if let Some((_, b)) = intersect_triangle(&mesh.corners(k), &ray, &pre) {
                        found.push(geo.mesh_point(i, mesh, k as u32, b));
                    }
                }
            } else if let Some(h) = geo.intersect(l.prim, &ray, &pre) {
                found.push(geo.surface_point(&ray, &h));
            }
        }
        found.retain(|q| d.dot(q.ng) < 0.0);
        found
    }

    /// A strip of 12 triangles above the origin, facing down.
    fn strip() -> MeshData {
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
        mesh
    }

    /// Two dozen spheres and triangles of different power, and a mesh whose
    /// triangles are emitters of their own, all around a receiver at the origin, by
    /// power and by the tree: the density of `Lights::sample` integrates to one over
    /// the sphere, each sample's density is the one `Lights::pdf` gives its point, and
    /// the emitters are drawn as often as their share of the density says (chi-square
    /// below the 0.1% quantile of their degrees of freedom).
    #[test]
    fn light_sampling_matches_its_density() {
        let mut rng = Rng::new(21, 0, 0);
        let mut prims = Vec::new();
        for k in 0..24 {
            let d = sampling::uniform_sphere(rng.uniform2());
            let c = d * (1.2 + 1.5 * rng.uniform());
            let r = 0.05 + 0.15 * rng.uniform();
            // (Boxes are sampled over all their faces, so that a point on a far face
            // is refused: their density integrates to less than one.)
            prims.push(match k % 2 {
                0 => Prim::Sphere { center: c, radius: r },
                _ => {
                    // Facing the receiver at the origin.
                    let f = Frame::new(-d);
                    let t = [f.s * r, f.t * r, -(f.s + f.t) * r].map(|v| c + v);
                    Prim::Triangle(if (t[1] - t[0]).cross(t[2] - t[0]).dot(d) < 0.0 {
                        t
                    } else {
                        [t[0], t[2], t[1]]
                    })
                }
            });
        }
        for sampler in [LightSampler::Power, LightSampler::Tree] {
            let (geo, lights) = scene(prims.clone(), strip(), sampler);
            assert_eq!(lights.uses_tree(), sampler == LightSampler::Tree);
            let p = Vec3::ZERO;
            let density = |n: Vec3, d: Vec3| -> f64 {
                hits(&geo, &lights, p, d).iter().map(|q| f64::from(lights.pdf(&geo, p, n, q, d))).sum()
            };
            for n in [Vec3::new(0.2, 1.0, -0.1).normalize(), Vec3::ZERO] {
                // The density over the whole sphere, by 768 x 1536 directions.
                let (nc, nphi) = (768usize, 1536usize);
                let mut integral = 0.0;
                for jc in 0..nc {
                    let c = -1.0 + 2.0 * (jc as f32 + 0.5) / nc as f32;
                    let s = (1.0 - c * c).max(0.0).sqrt();
                    for jp in 0..nphi {
                        let phi = 2.0 * PI * (jp as f32 + 0.5) / nphi as f32;
                        integral += density(n, Vec3::new(s * phi.cos(), s * phi.sin(), c));
                    }
                }
                integral *= 4.0 * std::f64::consts::PI / (nc * nphi) as f64;
                assert!((integral - 1.0).abs() < 2e-2, "{sampler:?}: the density integrates to {integral}");
                // Each light (a mesh as one) drawn as often as its choice's probability.
                let chance = |li: usize| -> f64 {
                    match &lights.tree {
                        None => f64::from(lights.choice.pmf(li)),
                        Some(t) => (0..t.emitters.len())
                            .filter(|&e| t.emitters[e].prim == lights.lights[li].prim)
                            .map(|e| f64::from(t.tree.pmf(p, n, e)))
                            .sum(),
                    }
                };
                let mut r = Rng::new(5, 5, 5);
                let draws = 100_000;
                let mut counts = vec![0.0f64; lights.len()];
                for _ in 0..draws {
                    let ls =
                        lights.sample(&geo, p, n, r.uniform(), r.uniform2()).expect("every light faces p");
                    assert_eq!(ls.pdf, lights.pdf(&geo, p, n, &ls.point, ls.wi), "{sampler:?}");
                    counts[lights.of_shape(ls.point.prim).expect("a light's point")] += 1.0;
                }
                let chi2: f64 = (0..lights.len())
                    .map(|li| {
                        let want = chance(li) * draws as f64;
                        (counts[li] - want).powi(2) / want
                    })
                    .sum();
                // The 0.1% quantile of chi-square with 24 degrees of freedom.
                assert!(chi2 < 51.2, "{sampler:?}: chi-square {chi2} of the lights drawn");
            }
        }
    }
}
