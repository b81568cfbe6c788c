//! Bidirectional path tracing (Veach 1997, ch. 10) with multiple importance sampling.
//!
//! Each camera sample traces a camera subpath z_0 .. z_{t-1} (z_0 on the lens) and a
//! light subpath y_0 .. y_{s-1} (y_0 on a light), and joins every prefix pair into a
//! complete path x = y_0 .. y_{s-1} z_{t-1} .. z_0 of s + t vertices, s + t - 2
//! scattering events. The strategies:
//!
//! - s = 0: the camera subpath hits an emitter by itself (z_{t-1} is on a light);
//! - s = 1: z_{t-1} is joined to a light point chosen afresh by [`crate::light::Lights::sample`]
//!   (next-event estimation), not to y_0;
//! - t = 1: y_{s-1} is joined to a lens point chosen afresh, and the value lands on the
//!   image where that ray crosses it: a splat;
//! - otherwise y_{s-1} and z_{t-1} are joined by a shadow ray.
//!
//! A connection needs a non-delta BSDF at both ends; paths through delta vertices are
//! left to the strategies that sample them. The strategies are combined by the power
//! heuristic, w_s = p_s^2 / sum_i p_i^2, where p_i is the density with which strategy
//! (i, s + t - i) would have produced the same path. Those sums are computed, as in
//! pbrt, from the ratios p_{i+1} / p_i, which only involve the forward and reverse
//! area densities of one vertex each (see `mis_weight`).
//!
//! Strategies that need a light subpath cost several times more than the others and
//! are not used in every sample ([`StrategyRates`]); the weights account for it. Light
//! subpaths leave their emitter toward shapes with a mirror or refraction more often
//! than a cosine would ([`crate::targets::Targets::sample_emission_direction`]): the caustics those
//! cast are what the light side is for. Camera subpaths are guided toward the same
//! shapes ([`CameraScatter`]), and every density of the camera side's sampling in the
//! MIS weights is the guided mixture's.
//!
//! A maximum depth D keeps the paths with at most D scattering events (s + t - 2 <= D),
//! the same set the regular tracer renders. Russian roulette ends each subpath after
//! each scattering event. Roulette does not enter the MIS densities: every strategy
//! evaluates the same expressions for the same path, so the weights still sum to one.

use super::guide::{CameraScatter, is_guidable, mix_in, side_normal};
use super::walk::{self, Hit, PathState};
use super::{Integrator, SampleContext, Splat};
use crate::base::Rgb;
use crate::film::{Film, Image, ImageError};
use crate::geometry::record::{self, RayKind};
use crate::geometry::{Ray, SurfacePoint};
use crate::material::{Bsdf, TransportMode, scattering_cosine};
use crate::targets::TargetCones;
use crate::world::World;
use glam::{Vec2, Vec3};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// The bidirectional path tracer.
#[derive(Clone, Debug)]
pub struct Bidirectional {
    /// Weight the strategies by the power heuristic. Without it every strategy counts
    /// in full, so the image is wrong, but each strategy image on its own must
    /// converge to the paths of its length: the classic check of the estimators.
    pub mis: bool,
    /// How often the strategies that need a light subpath are used.
    pub rates: StrategyRates,
    /// Where to record each strategy's contribution, if anywhere.
    pub strategies: Option<Arc<StrategyImages>>,
}

impl Default for Bidirectional {
    fn default() -> Self {
        Bidirectional { mis: true, rates: StrategyRates::default(), strategies: None }
    }
}

/// How often each kind of strategy is used per camera sample: Veach's multi-sample
/// model with n_i samples of technique i (1997, 9.2.2), where an n_i below 1 is the
/// probability that a camera sample uses it. Such a strategy's value is divided by
/// n_i, and the power heuristic weighs n_i p_i.
///
/// The strategies without a light subpath (s <= 1) cost about what a regular path
/// tracer's sample costs, and are the only ones for paths that see a caustic through
/// a mirror or glass (L S+ D S+ E): there, every strategy's noise is the same as the
/// regular tracer's. Light subpaths and their connections cost several times more,
/// and mostly help with other caustics, which a fraction of the samples renders well
/// enough, so that more camera samples fit in the same time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StrategyRates {
    /// Probability that a camera sample traces a light subpath (for t = 1, and for
    /// s >= 2 with t >= 2).
    pub light_path: f32,
    /// Probability, given a light subpath, of joining its vertices to the camera
    /// subpath's (s >= 2, t >= 2).
    pub connect: f32,
}

impl Default for StrategyRates {
    /// Measured on the glass and mirror spheres of `cornell-spheres.ray`: the error
    /// times the render time is about half that of [`StrategyRates::ALL`]. Around it
    /// the optimum is flat. With light paths sent toward the spheres (see
    /// [`crate::targets::Targets::sample_emission_direction`]), light paths at 0.25 or 0.3 do 2% to 5%
    /// worse, joins at 0.15 or 0.4 (with light paths at 0.25) about the same.
    fn default() -> Self {
        StrategyRates { light_path: 0.2, connect: 0.25 }
    }
}

impl StrategyRates {
    /// Every strategy in every sample: Veach's bidirectional path tracer as such.
    pub const ALL: StrategyRates = StrategyRates { light_path: 1.0, connect: 1.0 };

    /// The expected number of uses of strategy (s, t) per camera sample.
    fn of(&self, s: usize, t: usize) -> f32 {
        if s <= 1 {
            1.0
        } else if t == 1 {
            self.light_path
        } else {
            self.light_path * self.connect
        }
    }
}

/// What a subpath vertex is.
#[derive(Clone, Copy, Debug)]
enum Kind {
    /// z_0, on the lens; its point's `ng` is the view direction.
    Camera,
    /// y_0, on an emitter.
    Light,
    /// A surface hit, with the BSDF for the subpath's direction of arrival.
    Surface(Bsdf),
}

/// A vertex of a camera or light subpath.
#[derive(Clone, Copy, Debug)]
struct Vertex {
    kind: Kind,
    sp: SurfacePoint,
    /// Unit direction toward the previous vertex of its subpath (zero at endpoints).
    wo: Vec3,
    /// Throughput of the subpath up to this vertex, not counting its own scattering.
    beta: Rgb,
    /// Area density of this vertex, sampled from its predecessor.
    pdf_fwd: f32,
    /// Area density of this vertex, were it sampled from its successor (the other way).
    pdf_rev: f32,
    /// Turns a solid-angle density at this vertex toward its predecessor into an area
    /// density there: |cos| at the predecessor over the squared distance (no cosine at
    /// the lens). Zero at endpoints.
    to_prev_area: f32,
    /// The MIS sum of the strategies that would join this subpath at this vertex or
    /// before it, relative to a strategy that joins it two vertices later (see
    /// [`mis_tails`]).
    mis_tail: f32,
    /// Whether this vertex scattered its subpath through a delta lobe.
    delta: bool,
    /// The cones of the targets seen from this vertex on its own side (the side of
    /// `wo`), once computed: the camera side's guided sampling asks for them at one
    /// vertex for its own bounce and for several connections.
    cones: Option<TargetCones>,
}

impl Vertex {
    fn endpoint(kind: Kind, sp: SurfacePoint, beta: Rgb, pdf_fwd: f32) -> Vertex {
        Vertex {
            kind,
            sp,
            wo: Vec3::ZERO,
            beta,
            pdf_fwd,
            pdf_rev: 0.0,
            to_prev_area: 0.0,
            mis_tail: 0.0,
            delta: false,
            cones: None,
        }
    }

    /// The vertex a subpath `path` makes at `hit`, after `prev`: its densities turned
    /// from solid angle into area, forward at this vertex and reverse at `prev`.
    fn surface(prev: &Vertex, hit: &Hit, bsdf: Bsdf, path: &PathState) -> Vertex {
        let (sp, wo) = (hit.sp, hit.wo);
        let d2 = (sp.p - prev.p()).length_squared();
        let (to_here, to_prev) = if d2 > 0.0 {
            let cos_prev = match prev.kind {
                Kind::Camera => 1.0,
                Kind::Light | Kind::Surface(_) => prev.sp.ng.dot(wo).abs(),
            };
            let inv_d2 = 1.0 / d2;
            (sp.ng.dot(wo).abs() * inv_d2, cos_prev * inv_d2)
        } else {
            (0.0, 0.0)
        };
        let pdf_dir = if path.last.delta { 0.0 } else { path.last.pdf };
        let mut v = Vertex::endpoint(Kind::Surface(bsdf), sp, path.beta, pdf_dir * to_here);
        v.wo = wo;
        v.to_prev_area = to_prev;
        v
    }

    fn p(&self) -> Vec3 {
        self.sp.p
    }

    /// Whether a connection can end here: a BSDF with a non-delta part, or an endpoint.
    fn connectible(&self) -> bool {
        match &self.kind {
            Kind::Surface(bsdf) => !bsdf.is_delta_only(),
            Kind::Camera | Kind::Light => true,
        }
    }

    /// Whether direction `w` lies on the side of the surface that its subpath arrived
    /// from, the side its BSDF was made for.
    fn on_own_side(&self, w: Vec3) -> bool {
        let ng = self.sp.ng;
        (w.dot(ng) >= 0.0) == (self.wo.dot(ng) >= 0.0)
    }

    /// The cones of the targets that a path arriving here from `w` sees: this vertex's
    /// own, where they were computed and `w` is on its own side.
    fn cones_toward(&self, world: &World, w: Vec3) -> TargetCones {
        match &self.cones {
            Some(cones) if self.on_own_side(w) => *cones,
            _ => world.targets.cones(self.sp.p, side_normal(self.sp.ng, w)),
        }
    }

    /// The camera side's sampling here, of `bsdf`, for a path arriving from `arrival`.
    fn camera_scatter(&self, world: &World, bsdf: &Bsdf, arrival: Vec3) -> CameraScatter<'static> {
        CameraScatter::with_cones(&world.targets, bsdf, true, || self.cones_toward(world, arrival))
    }

    /// `camera_scatter(world, bsdf, arrival).mix(bsdf_pdf, wi)`, reading the cones in
    /// place where this vertex holds them.
    fn camera_mix(&self, world: &World, bsdf: &Bsdf, arrival: Vec3, bsdf_pdf: f32, wi: Vec3) -> f32 {
        if !is_guidable(&world.targets, bsdf) {
            return bsdf_pdf;
        }
        match &self.cones {
            Some(cones) if self.on_own_side(arrival) => mix_in(cones, bsdf_pdf, wi),
            _ => mix_in(&world.targets.cones(self.sp.p, side_normal(self.sp.ng, arrival)), bsdf_pdf, wi),
        }
    }

    /// The BSDF that a path arriving here from `w` sees, or None when `w` is on this
    /// vertex's own side (its BSDF then serves): from the other side, a path sees the
    /// other side's coefficients and index ratio.
    fn other_side_bsdf(&self, world: &World, w: Vec3) -> Option<Bsdf> {
        (!self.on_own_side(w)).then(|| world.bsdf(&self.sp, w))
    }

    /// For a connection leaving surface vertex `self` in unit direction `w`: f(wo, w)
    /// |cos| (the BSDF with the cosine that the transport equation pairs with it, see
    /// [`scattering_cosine`]), and the solid-angle densities with which the BSDF samples
    /// `w` when the path arrives from `wo` (forward) and `wo` when it arrives from `w`
    /// (reverse). Zeros when the BSDF does not scatter from `wo` to `w`.
    fn scatter(&self, world: &World, w: Vec3, mode: TransportMode) -> (Rgb, f32, f32) {
        let Kind::Surface(bsdf) = &self.kind else { return (Rgb::ZERO, 0.0, 0.0) };
        let (f, pdf_fwd, pdf_rev) = bsdf.eval_pdfs(self.wo, w, mode);
        let f = f * scattering_cosine(&self.sp, self.wo, w, mode);
        if f == Rgb::ZERO {
            return (f, 0.0, 0.0);
        }
        let other = self.other_side_bsdf(world, w);
        let pdf_rev = other.map_or(pdf_rev, |b| b.pdf(w, self.wo, mode.reverse()));
        // The camera side samples by the guided mixture: forward on a camera subpath,
        // backward on a light subpath.
        match mode {
            TransportMode::Radiance => (f, self.camera_mix(world, bsdf, self.wo, pdf_fwd, w), pdf_rev),
            TransportMode::Importance => {
                let b = other.as_ref().unwrap_or(bsdf);
                (f, pdf_fwd, self.camera_mix(world, b, w, pdf_rev, self.wo))
            }
        }
    }
}

/// The power heuristic's 0 for a delta density: delta factors cancel in the ratios.
fn remap0(pdf: f32) -> f32 {
    if pdf != 0.0 { pdf } else { 1.0 }
}

/// Density (solid angle) with which a light path at surface vertex `v`, arriving from
/// `wp`, samples `wn` (`bsdf` is the vertex's BSDF, made for its own subpath's side).
fn light_pdf(world: &World, v: &Vertex, bsdf: &Bsdf, wp: Vec3, wn: Vec3) -> f32 {
    v.other_side_bsdf(world, wp).as_ref().unwrap_or(bsdf).pdf(wp, wn, TransportMode::Importance)
}

/// Like [`light_pdf`], for a camera path and its guided sampling ([`CameraScatter`]).
fn camera_pdf(world: &World, v: &Vertex, bsdf: &Bsdf, wp: Vec3, wn: Vec3) -> f32 {
    let other = v.other_side_bsdf(world, wp);
    let b = other.as_ref().unwrap_or(bsdf);
    v.camera_mix(world, b, wp, b.pdf(wp, wn, TransportMode::Radiance), wn)
}

/// Solid-angle density with which a light path leaves emitter point `sp` in unit
/// direction `w` (see [`crate::targets::Targets::sample_emission_direction`]).
fn emission_pdf(world: &World, sp: &SurfacePoint, w: Vec3) -> f32 {
    world.targets.emission_direction_pdf(sp.p, sp.ng, w)
}

/// Continues a subpath whose last vertex is `vertices.last()` along `path`'s ray. With D
/// the maximum depth, a camera subpath (radiance) has at most D + 2 vertices: the lens,
/// D scattering vertices and an emitter; a light subpath (importance) at most D + 1: the
/// light and D scattering vertices, to be joined to the lens.
fn random_walk(world: &World, mut path: PathState, vertices: &mut Vec<Vertex>, ctx: &mut SampleContext) {
    let mode = path.mode;
    let max_vertices = world.path.max_depth as usize
        + match mode {
            TransportMode::Radiance => 2,
            TransportMode::Importance => 1,
        };
    while vertices.len() < max_vertices {
        let Some(hit) = walk::find_surface(world, &path, ctx.counters) else { break };
        let bsdf = walk::bsdf_at(world, &hit);
        let n = vertices.len();
        let v = Vertex::surface(&vertices[n - 1], &hit, bsdf, &path);
        let to_prev = v.to_prev_area;
        vertices.push(v);
        if vertices.len() >= max_vertices || bsdf.is_black() {
            break;
        }
        // A vertex the subpath leaves, where the camera side's sampling is guided, needs
        // its cones for its bounce or its reverse density, and again for connections.
        if is_guidable(&world.targets, &bsdf) {
            vertices[n].cones = Some(world.targets.cones(hit.sp.p, side_normal(hit.sp.ng, hit.wo)));
        }
        let scatter = match mode {
            TransportMode::Radiance => vertices[n].camera_scatter(world, &bsdf, hit.wo),
            TransportMode::Importance => CameraScatter::Unguided,
        };
        let Some(s) = walk::sample_direction(&path, &hit, &bsdf, &scatter, ctx.rng) else { break };
        // The density of going back: the other side samples this vertex's predecessor.
        let pdf_rev = if s.delta {
            vertices[n].delta = true;
            0.0
        } else {
            match mode {
                TransportMode::Radiance => light_pdf(world, &vertices[n], &bsdf, s.wi, hit.wo),
                TransportMode::Importance => camera_pdf(world, &vertices[n], &bsdf, s.wi, hit.wo),
            }
        };
        vertices[n - 1].pdf_rev = pdf_rev * to_prev;
        if !walk::scatter_onward(world, &mut path, &hit, &s, ctx.rng) {
            break;
        }
    }
}

/// The camera subpath of the primary ray: z_0 on the lens, then up to D + 1 surface
/// vertices (the last one may be an emitter seen after D scattering events).
fn camera_subpath(world: &World, ray: Ray, path: &mut Vec<Vertex>, ctx: &mut SampleContext) {
    let cam = &world.camera;
    let lens =
        SurfacePoint { p: ray.o, ng: cam.forward, ns: cam.forward, uv: Vec2::ZERO, prim: u32::MAX, tri: 0 };
    path.push(Vertex::endpoint(Kind::Camera, lens, Rgb::ONE, cam.pdf_lens()));
    let pdf_dir = cam.pdf_direction_in_image(ray.d);
    random_walk(world, PathState::new(ray, Rgb::ONE, pdf_dir, TransportMode::Radiance), path, ctx);
}

/// The light subpath: y_0 on a light chosen by power, then up to D surface vertices.
/// `u` picks the light, the point on it and the direction.
fn light_subpath(world: &World, u: (f32, Vec2, Vec2), path: &mut Vec<Vertex>, ctx: &mut SampleContext) {
    let (u_choice, u_pos, u_dir) = u;
    let Some(o) = world.lights.sample_origin(&world.geometry, u_choice, u_pos) else {
        return;
    };
    let (dir, pdf_dir) = world.targets.sample_emission_direction(o.point.p, o.point.ng, u_dir);
    path.push(Vertex::endpoint(Kind::Light, o.point, o.radiance, o.pdf_area));
    let cos = dir.dot(o.point.ng);
    if !(pdf_dir > 0.0 && cos > 0.0) {
        return;
    }
    let beta = o.radiance * (cos / (o.pdf_area * pdf_dir));
    let ray = world.spawn(&o.point, dir);
    random_walk(world, PathState::new(ray, beta, pdf_dir, TransportMode::Importance), path, ctx);
}

/// The reverse area densities of the four vertices next to a connection, which depend
/// on the connection: z_{t-1}, z_{t-2}, y_{s-1}, y_{s-2} (zero where absent).
#[derive(Clone, Copy, Debug, Default)]
struct Reverse {
    pt: f32,
    pt_minus: f32,
    qs: f32,
    qs_minus: f32,
}

/// Fills in each vertex's `mis_tail`, the part of the MIS sum of [`mis_weight`] that
/// depends on its subpath alone.
///
/// A strategy that joins a camera subpath at z_{t-1} weighs the strategies that join
/// it at z_{i-1} instead, i < t, by (n_i r_i)^2, where r_i is the product of the
/// density ratios pdf_rev / pdf_fwd of z_i .. z_{t-1} and n_i the rate of that
/// strategy. All but the last two ratios are the camera subpath's own, so the terms
/// with i <= t - 3 sum to r^2 D_{t-3}, r the product of those last two ratios and
///
///   D_m = sum over i <= m of n_i^2 prod_{j = i..m} (pdf_rev_j / pdf_fwd_j)^2
///       = (pdf_rev_m / pdf_fwd_m)^2 (D_{m-1} + n_m^2),
///
/// with terms that would join at a delta vertex left out. Light subpaths are the same
/// with i from 0. Each strategy's weight then costs the same, whatever its length.
///
/// `nee` is the s = 1 strategy's area density of y_0 over the light subpath's, for the
/// path through y_0 and y_1 (see [`mis_weight`]); its term, added at y_1, is scaled by
/// its square. Camera subpaths ignore it.
fn mis_tails(path: &mut [Vertex], rates: &StrategyRates, mode: TransportMode, nee: f32) {
    let mut tail = 0.0f32;
    // z_0 (the lens) begins no camera-side term; y_0 begins the light-side ones.
    let first = match mode {
        TransportMode::Radiance => 1,
        TransportMode::Importance => 0,
    };
    for m in first..path.len() {
        let v = &path[m];
        let blocked = v.delta || (m > 0 && path[m - 1].delta);
        // The strategies these terms stand for join the other subpath at its second
        // vertex or later, so their rate is that of (2, i) or (i, 2).
        let n = match mode {
            TransportMode::Radiance => rates.of(2, m),
            TransportMode::Importance => rates.of(m, 2),
        };
        if !blocked {
            tail += match mode {
                TransportMode::Importance if m == 1 => n * n * (nee * nee),
                _ => n * n,
            };
        }
        let ratio = remap0(v.pdf_rev) / remap0(v.pdf_fwd);
        // (0 stays 0 should a ratio overflow.)
        if tail > 0.0 {
            tail *= ratio * ratio;
        }
        path[m].mis_tail = tail;
    }
}

/// The power-heuristic weight of strategy (s, t) for the path it made, given the
/// reverse densities next to the connection and `qs_fwd`, the forward density of
/// y_{s-1} (for s = 1, of the light point chosen afresh).
///
/// With p_s the density of strategy (s, t), walking the connection one vertex toward
/// the camera gives p_{s+1} / p_s = pdf_rev(z_{t-1}) / pdf_fwd(z_{t-1}), and so on
/// (Veach 10.9); toward the light, p_{s-1} / p_s = pdf_rev(y_{s-1}) / pdf_fwd(y_{s-1}).
/// The terms of the two vertices next to the connection on each side are computed
/// here; the others come from [`mis_tails`]. A strategy that would connect at a delta
/// vertex cannot make the path and is left out; remapping a delta's 0 densities to 1
/// lets its factors cancel in the ratios.
///
/// The ratios take y_0's density to be the light subpath's (`Lights::origin_pdf`) in
/// every strategy; but s = 1 chooses its light point by next-event estimation, whose
/// area density is `nee` times that (one when lights are chosen by power, the light
/// tree's own otherwise). So the term of (1, s + t - 1) is scaled by `nee` squared.
#[allow(clippy::too_many_arguments)]
fn mis_weight(
    rates: &StrategyRates,
    camera: &[Vertex],
    light: &[Vertex],
    s: usize,
    t: usize,
    rev: &Reverse,
    qs_fwd: f32,
    nee: f32,
) -> f32 {
    if s + t == 2 {
        return 1.0;
    }
    // Each term is n_i^2 r_i^2, with n_i the rate of its strategy; dividing by this
    // strategy's rate is left to the end.
    let mut sum = 0.0f32;
    let nee2 = nee * nee;
    // Strategies that move the connection toward the camera: (s + 1, t - 1), ...
    if t >= 2 {
        let r = remap0(rev.pt) / remap0(camera[t - 1].pdf_fwd);
        if !camera[t - 2].delta {
            let n = rates.of(s + 1, t - 1);
            let term = (n * r) * (n * r);
            sum += if s == 0 { term * nee2 } else { term };
        }
        if t >= 3 {
            let pm = &camera[t - 2];
            let r = r * (remap0(rev.pt_minus) / remap0(pm.pdf_fwd));
            if !pm.delta && !camera[t - 3].delta {
                let n = rates.of(s + 2, t - 2);
                sum += (n * r) * (n * r);
            }
            sum += r * r * camera[t - 3].mis_tail;
        }
    }
    // Strategies that move it toward the light: (s - 1, t + 1), ...
    if s >= 1 {
        let r = remap0(rev.qs) / remap0(qs_fwd);
        // Area lights are never delta, so y_0 never blocks (1, ...).
        if !(s >= 2 && light[s - 2].delta) {
            let n = rates.of(s - 1, t + 1);
            let term = (n * r) * (n * r);
            sum += if s == 2 { term * nee2 } else { term };
        }
        if s >= 2 {
            let qm = &light[s - 2];
            let r = r * (remap0(rev.qs_minus) / remap0(qm.pdf_fwd));
            if !(qm.delta || (s >= 3 && light[s - 3].delta)) {
                let n = rates.of(s - 2, t + 2);
                let term = (n * r) * (n * r);
                sum += if s == 3 { term * nee2 } else { term };
            }
            if s >= 3 {
                sum += r * r * light[s - 3].mis_tail;
            }
        }
    }
    let rate = rates.of(s, t);
    let own = if s == 1 { rate * rate * nee2 } else { rate * rate };
    let w = own / (own + sum);
    if w.is_finite() { w } else { 0.0 }
}

/// A complete path made by one strategy, before its visibility is known.
struct Connection {
    /// The unweighted contribution, were the connection unoccluded.
    value: Rgb,
    /// The reverse densities next to the connection.
    rev: Reverse,
    /// The forward density of y_{s-1} (s = 1: of the light point chosen afresh).
    qs_fwd: f32,
    /// The s = 1 strategy's density of the path's light point over its light subpath
    /// density (see [`mis_weight`]); for s >= 2, the light subpath's own.
    nee: f32,
    /// The image position (t = 1).
    raster: Option<Vec2>,
    /// The shadow ray that must be clear (all but s = 0; None for s = 0 and for
    /// coinciding ends).
    shadow: Option<Ray>,
}

/// Strategy (s, t)'s path; None when it adds nothing. `light_nee` is the light
/// subpath's [`light_nee`].
fn connect(
    world: &World,
    camera: &[Vertex],
    light: &[Vertex],
    (s, t): (usize, usize),
    light_nee: f32,
    ctx: &mut SampleContext,
) -> Option<Connection> {
    if s == 0 {
        return connect_emitter(world, &camera[t - 1], &camera[t - 2]);
    }
    if t == 1 {
        return connect_lens(world, &light[s - 1], light_nee, ctx);
    }
    // t >= 2: z_{t-1} is a surface.
    let pt = &camera[t - 1];
    if !pt.connectible() {
        return None;
    }
    if s == 1 {
        return connect_light(world, pt, ctx);
    }
    connect_inner(world, &light[s - 1], light_nee, pt)
}

/// [`Connection::nee`] of a path whose light point is `q` and whose next vertex is
/// `next`, a surface where next-event estimation could have chosen `q`.
fn nee_ratio(world: &World, q: &SurfacePoint, next: &Vertex) -> f32 {
    match next.kind {
        Kind::Surface(_) => world.lights.sample_over_origin(&world.geometry, next.p(), next.sp.ng, q),
        Kind::Camera | Kind::Light => 1.0,
    }
}

/// [`Connection::nee`] of the paths that keep light subpath `light`'s first two
/// vertices (one where it has fewer): `light_nee` of [`connect`].
fn light_nee(world: &World, light: &[Vertex]) -> f32 {
    match light {
        [y0, y1, ..] => nee_ratio(world, &y0.sp, y1),
        _ => 1.0,
    }
}

/// s = 0: the camera subpath ends on an emitter by itself (`pt`, after `before`).
fn connect_emitter(world: &World, pt: &Vertex, before: &Vertex) -> Option<Connection> {
    let le = world.emitted(&pt.sp, pt.wo);
    if le == Rgb::ZERO {
        return None;
    }
    let rev = Reverse {
        pt: world.lights.origin_pdf(&pt.sp),
        pt_minus: emission_pdf(world, &pt.sp, pt.wo) * pt.to_prev_area,
        ..Reverse::default()
    };
    let nee = nee_ratio(world, &pt.sp, before);
    Some(Connection { value: pt.beta * le, rev, qs_fwd: 0.0, nee, raster: None, shadow: None })
}

/// t = 1: y_{s-1} (s >= 2, a surface) joined to a lens point; the value lands where
/// that ray meets the image.
fn connect_lens(world: &World, qs: &Vertex, nee: f32, ctx: &mut SampleContext) -> Option<Connection> {
    if !qs.connectible() {
        return None;
    }
    let ls = world.camera.sample_lens_toward(qs.p(), ctx.rng.uniform2())?;
    let (f, _, pdf_back) = qs.scatter(world, ls.wi, TransportMode::Importance);
    let l = qs.beta * f * (ls.importance / ls.pdf);
    if l == Rgb::ZERO {
        return None;
    }
    // The lens would sample y_{s-1} through its image.
    let to_qs = qs.sp.ng.dot(ls.wi).abs() / (ls.dist * ls.dist);
    let rev = Reverse {
        qs: world.camera.pdf_direction_in_image(-ls.wi) * to_qs,
        qs_minus: pdf_back * qs.to_prev_area,
        ..Reverse::default()
    };
    let cam = &world.camera;
    let lens =
        SurfacePoint { p: ls.lens, ng: cam.forward, ns: cam.forward, uv: Vec2::ZERO, prim: u32::MAX, tri: 0 };
    Some(Connection {
        value: l,
        rev,
        qs_fwd: qs.pdf_fwd,
        nee,
        raster: Some(ls.raster),
        shadow: world.shadow_ray(&qs.sp, &lens),
    })
}

/// s = 1, next-event estimation: z_{t-1} joined to a fresh point on a light.
fn connect_light(world: &World, pt: &Vertex, ctx: &mut SampleContext) -> Option<Connection> {
    let (u_light, u_pos) = (ctx.rng.uniform(), ctx.rng.uniform2());
    let ls = world.lights.sample(&world.geometry, pt.p(), pt.sp.ng, u_light, u_pos)?;
    let (f, pdf_w, pdf_back) = pt.scatter(world, ls.wi, TransportMode::Radiance);
    let l = pt.beta * f * ls.radiance / ls.pdf;
    if l == Rgb::ZERO {
        return None;
    }
    let d2 = ls.dist * ls.dist;
    let rev = Reverse {
        // The light would have sent its path to z_{t-1}, which z_{t-1} would have
        // continued to z_{t-2}; z_{t-1} would have sampled the light point.
        pt: emission_pdf(world, &ls.point, -ls.wi) * (pt.sp.ng.dot(ls.wi).abs() / d2),
        pt_minus: pdf_back * pt.to_prev_area,
        qs: pdf_w * (ls.point.ng.dot(ls.wi).abs() / d2),
        qs_minus: 0.0,
    };
    Some(Connection {
        value: l,
        rev,
        qs_fwd: world.lights.origin_pdf(&ls.point),
        nee: nee_ratio(world, &ls.point, pt),
        raster: None,
        shadow: world.shadow_ray(&pt.sp, &ls.point),
    })
}

/// s >= 2, t >= 2: y_{s-1} and z_{t-1} joined by a shadow ray.
fn connect_inner(world: &World, qs: &Vertex, nee: f32, pt: &Vertex) -> Option<Connection> {
    if !qs.connectible() {
        return None;
    }
    let d = pt.p() - qs.p();
    let d2 = d.length_squared();
    if !(d2 > 0.0) {
        return None;
    }
    let w = d / d2.sqrt();
    let (fq, q_w, q_back) = qs.scatter(world, w, TransportMode::Importance);
    if fq == Rgb::ZERO {
        return None;
    }
    let (fp, p_w, p_back) = pt.scatter(world, -w, TransportMode::Radiance);
    let l = qs.beta * fq * fp * pt.beta / d2;
    if l == Rgb::ZERO {
        return None;
    }
    let rev = Reverse {
        pt: q_w * (pt.sp.ng.dot(w).abs() / d2),
        pt_minus: p_back * pt.to_prev_area,
        qs: p_w * (qs.sp.ng.dot(w).abs() / d2),
        qs_minus: q_back * qs.to_prev_area,
    };
    Some(Connection {
        value: l,
        rev,
        qs_fwd: qs.pdf_fwd,
        nee,
        raster: None,
        shadow: world.shadow_ray(&qs.sp, &pt.sp),
    })
}

/// Subpath buffers reused by every sample a thread renders, so that samples do not
/// allocate.
#[derive(Default)]
struct Scratch {
    camera: Vec<Vertex>,
    light: Vec<Vertex>,
    /// This sample's strategy contributions, when strategy images are recorded.
    records: Vec<(Bucket, usize, Rgb)>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

impl Integrator for Bidirectional {
    fn radiance(&self, world: &World, ray: Ray, ctx: &mut SampleContext) -> Rgb {
        SCRATCH.with(|scratch| self.sample(world, ray, ctx, &mut scratch.borrow_mut()))
    }
}

impl Bidirectional {
    fn sample(&self, world: &World, ray: Ray, ctx: &mut SampleContext, scratch: &mut Scratch) -> Rgb {
        let Scratch { camera, light, records } = scratch;
        camera.clear();
        light.clear();
        records.clear();
        // The light path's first numbers come before the camera path's, so that both
        // have a fixed place in every sample's sequence (a stratified sampler serves
        // each request from its own dimension).
        // A sample without a light subpath skips its four requests (leaving the
        // dimensions in place) rather than computing them.
        let rates = &self.rates;
        let light_numbers = if ctx.rng.uniform() < rates.light_path {
            let u_emit = (ctx.rng.uniform(), ctx.rng.uniform2(), ctx.rng.uniform2());
            Some((u_emit, ctx.rng.uniform() < rates.connect))
        } else {
            ctx.rng.skip(4);
            None
        };
        camera_subpath(world, ray, camera, ctx);
        if let Some((u_emit, _)) = light_numbers {
            light_subpath(world, u_emit, light, ctx);
        }
        let inner = light_numbers.is_some_and(|(_, inner)| inner);
        let light_nee = light_nee(world, light);
        if self.mis {
            mis_tails(camera, rates, TransportMode::Radiance, 1.0);
            mis_tails(light, rates, TransportMode::Importance, light_nee);
        }
        let max_depth = world.path.max_depth as usize;
        // The pixel of this camera sample, for strategy images only, found from its ray
        // (one that passes within rounding of a pixel's edge may count in the next).
        let pixel = self.strategies.as_ref().and_then(|_| {
            let cam = &world.camera;
            cam.raster_of(ray.o, ray.o + ray.d).map(|r| r.y as usize * cam.width as usize + r.x as usize)
        });
        let mut l = Rgb::ZERO;
        // s = 1 picks its own light point, so it needs no light subpath.
        let max_s = light.len().max(usize::from(!world.lights.is_empty()));
        for t in 1..=camera.len() {
            // Without inner connections, t >= 2 joins only s <= 1; no path may exceed
            // the maximum depth (s + t - 2 <= D).
            let s_max = if t >= 2 && !inner { max_s.min(1) } else { max_s };
            for s in 0..=s_max.min((max_depth + 2).saturating_sub(t)) {
                if s + t < 2 || (s, t) == (1, 1) {
                    continue;
                }
                let Some(conn) = connect(world, camera, light, (s, t), light_nee, ctx) else { continue };
                let w = if self.mis {
                    mis_weight(rates, camera, light, s, t, &conn.rev, conn.qs_fwd, conn.nee)
                } else {
                    1.0
                };
                let c = conn.value * (w / rates.of(s, t));
                if !c.is_finite() {
                    ctx.counters.dropped += 1;
                    continue;
                }
                if c == Rgb::ZERO {
                    continue;
                }
                // Visibility last: the cheap tests above may make the ray pointless.
                if let Some(ray) = &conn.shadow {
                    ctx.counters.rays += 1;
                    record::note(RayKind::Connection, (s + t).saturating_sub(2) as u32, ray);
                    if world.blocked(ray) {
                        continue;
                    }
                }
                let index = match conn.raster {
                    Some(film) => {
                        ctx.splats.push(Splat { film, value: c });
                        let cam = &world.camera;
                        Some(film.y as usize * cam.width as usize + film.x as usize)
                    }
                    None => {
                        l += c;
                        pixel
                    }
                };
                if let Some(index) = index.filter(|_| self.strategies.is_some()) {
                    records.push((Bucket::of(s, t), index, c));
                }
            }
        }
        if let Some(images) = &self.strategies {
            images.add(records);
        }
        l
    }
}

/// Paths of up to this many scattering events keep one strategy image per (s, t);
/// longer ones share one image.
pub const STRATEGY_IMAGE_DEPTH: usize = 8;

/// Which strategy image a contribution goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Bucket {
    /// Strategy (s, t).
    Strategy(usize, usize),
    /// Every strategy of paths longer than [`STRATEGY_IMAGE_DEPTH`].
    Deeper,
}

impl Bucket {
    fn of(s: usize, t: usize) -> Bucket {
        if s + t - 2 <= STRATEGY_IMAGE_DEPTH { Bucket::Strategy(s, t) } else { Bucket::Deeper }
    }

    fn file_name(&self) -> String {
        match self {
            Bucket::Strategy(s, t) => format!("s{s}_t{t}.pfm"),
            Bucket::Deeper => "deeper.pfm".to_string(),
        }
    }
}

/// The weighted contribution of each strategy (s, t), summed per pixel in the film's
/// exact fixed point: the images sum to the rendered image (up to the rounding of each
/// contribution), and do not depend on the order in which threads add to them.
#[derive(Debug)]
pub struct StrategyImages {
    width: u32,
    height: u32,
    /// Films by strategy, made when a strategy first contributes.
    films: Mutex<BTreeMap<Bucket, Film>>,
}

impl StrategyImages {
    /// Empty images for a `width x height` render.
    pub fn new(width: u32, height: u32) -> StrategyImages {
        StrategyImages { width, height, films: Mutex::new(BTreeMap::new()) }
    }

    fn add(&self, records: &[(Bucket, usize, Rgb)]) {
        if records.is_empty() {
            return;
        }
        // A poisoned lock only means another thread panicked; the sums are still whole.
        let mut films = self.films.lock().unwrap_or_else(|e| e.into_inner());
        for &(bucket, index, value) in records {
            let film = films.entry(bucket).or_insert_with(|| Film::new(self.width, self.height));
            if index < film.sum.len() {
                film.add(index, value);
            }
        }
    }

    /// Adds the sums of `other` (the same size).
    pub fn merge(&self, other: &StrategyImages) {
        let theirs = other.films.lock().unwrap_or_else(|e| e.into_inner());
        let mut films = self.films.lock().unwrap_or_else(|e| e.into_inner());
        for (bucket, film) in theirs.iter() {
            films.entry(*bucket).or_insert_with(|| Film::new(self.width, self.height)).merge(film);
        }
    }

    /// The image of strategy (s, t) after `spp` samples per pixel, if it contributed;
    /// (s, t) must be a path of at most [`STRATEGY_IMAGE_DEPTH`] scattering events.
    pub fn image(&self, s: usize, t: usize, spp: u64) -> Option<Image> {
        let films = self.films.lock().unwrap_or_else(|e| e.into_inner());
        films.get(&Bucket::Strategy(s, t)).map(|f| f.image(spp as f64))
    }

    /// Writes every strategy that contributed as `dir/s<S>_t<T>.pfm` (and the longer
    /// paths as `dir/deeper.pfm`), after `spp` samples per pixel.
    pub fn write(&self, dir: &Path, spp: u64) -> Result<(), ImageError> {
        crate::base::fs::create_dir_all(dir)?;
        let films = self.films.lock().unwrap_or_else(|e| e.into_inner());
        for (bucket, film) in films.iter() {
            film.image(spp as f64).write(&dir.join(bucket.file_name()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;

    /// The MIS weight as Veach writes it: the products of density ratios walked one
    /// vertex at a time, in f64. [`mis_weight`] must give the same from its prefix sums.
    #[allow(clippy::too_many_arguments)]
    fn direct_weight(
        rates: &StrategyRates,
        camera: &[Vertex],
        light: &[Vertex],
        s: usize,
        t: usize,
        rev: &Reverse,
        qs_fwd: f32,
        nee: f32,
    ) -> f64 {
        // The term of strategy (1, ...) has next-event estimation's density.
        let nee2 = f64::from(nee).powi(2);
        let scale = |strategy: usize| if strategy == 1 { nee2 } else { 1.0 };
        if s + t == 2 {
            return 1.0;
        }
        let remap = |x: f32| f64::from(remap0(x));
        let rate = f64::from(rates.of(s, t));
        let mut sum = 0.0f64;
        let mut r = 1.0f64;
        for i in (1..t).rev() {
            let rev_i = if i == t - 1 {
                rev.pt
            } else if i == t - 2 {
                rev.pt_minus
            } else {
                camera[i].pdf_rev
            };
            r *= remap(rev_i) / remap(camera[i].pdf_fwd);
            let delta = i != t - 1 && camera[i].delta;
            if !delta && !camera[i - 1].delta {
                let n = f64::from(rates.of(s + t - i, i)) / rate;
                sum += (n * r).powi(2) * scale(s + t - i);
            }
        }
        let mut r = 1.0f64;
        for i in (0..s).rev() {
            let (rev_i, fwd_i) = if i == s - 1 {
                (rev.qs, qs_fwd)
            } else if i == s - 2 {
                (rev.qs_minus, light[i].pdf_fwd)
            } else {
                (light[i].pdf_rev, light[i].pdf_fwd)
            };
            r *= remap(rev_i) / remap(fwd_i);
            let delta = i != s - 1 && light[i].delta;
            let delta_before = i > 0 && light[i - 1].delta;
            if !delta && !delta_before {
                let n = f64::from(rates.of(i, s + t - i)) / rate;
                sum += (n * r).powi(2) * scale(i);
            }
        }
        1.0 / (1.0 + sum / scale(s))
    }

    /// A made-up density over several orders of magnitude, now and then a delta's 0.
    fn density(rng: &mut Rng) -> f32 {
        if rng.uniform() < 0.1 { 0.0 } else { (10.0f32).powf(4.0 * rng.uniform() - 2.0) }
    }

    fn subpath(rng: &mut Rng, kind: Kind, len: usize) -> Vec<Vertex> {
        let sp = SurfacePoint { p: Vec3::ZERO, ng: Vec3::Z, ns: Vec3::Z, uv: Vec2::ZERO, prim: 0, tri: 0 };
        (0..len)
            .map(|i| {
                let mut v =
                    Vertex::endpoint(if i == 0 { kind } else { Kind::Light }, sp, Rgb::ONE, density(rng));
                v.pdf_rev = density(rng);
                v.delta = i > 0 && rng.uniform() < 0.2;
                v
            })
            .collect()
    }

    /// The area densities with which the light side (`light[j]`) and the camera side
    /// (`camera[j]`) sample each point x_j of a complete path x_0 (on a light) ..
    /// x_{m-1}, seen from the lens at `lens`, computed from scratch along the path: what
    /// each strategy's density p_s = prod_{j<s} light[j] prod_{j>=s} camera[j] is made of
    /// (the lens's own density is common to all and left out); and the area density
    /// with which next-event estimation at x_1 chooses x_0, which replaces light[0] in
    /// p_1 (zero where x_1 is the lens).
    fn path_densities(world: &World, x: &[SurfacePoint], lens: Vec3) -> (Vec<f64>, Vec<f64>, f64) {
        let m = x.len();
        let to_area = |from: Vec3, j: usize| {
            let d = x[j].p - from;
            f64::from(x[j].ng.dot(d.normalize()).abs() / d.length_squared())
        };
        let dir = |a: Vec3, b: Vec3| (b - a).normalize();
        let mut light = vec![f64::from(world.lights.origin_pdf(&x[0]))];
        for j in 1..m {
            let pdf = if j == 1 {
                emission_pdf(world, &x[0], dir(x[0].p, x[1].p))
            } else {
                let (arrival, toward) = (dir(x[j - 1].p, x[j - 2].p), dir(x[j - 1].p, x[j].p));
                world.bsdf(&x[j - 1], arrival).pdf(arrival, toward, TransportMode::Importance)
            };
            light.push(f64::from(pdf) * to_area(x[j - 1].p, j));
        }
        let mut camera = vec![0.0; m];
        for j in (0..m).rev() {
            let pdf = if j == m - 1 {
                world.camera.pdf_direction_in_image(dir(lens, x[j].p))
            } else {
                let next = if j + 2 < m { x[j + 2].p } else { lens };
                let (arrival, toward) = (dir(x[j + 1].p, next), dir(x[j + 1].p, x[j].p));
                let bsdf = world.bsdf(&x[j + 1], arrival);
                CameraScatter::new(&world.targets, &x[j + 1], &bsdf, arrival, true)
                    .pdf(&bsdf, arrival, toward)
            };
            let from = if j + 1 < m { x[j + 1].p } else { lens };
            camera[j] = f64::from(pdf) * to_area(from, j);
        }
        let nee = match x.get(1) {
            Some(x1) => {
                let wi = (x[0].p - x1.p).normalize();
                f64::from(world.lights.pdf(&world.geometry, x1.p, x1.ng, &x[0], wi)) * to_area(x1.p, 0)
            }
            None => 0.0,
        };
        (light, camera, nee)
    }

    /// Every strategy weighs the path it made by densities that each other strategy would
    /// use for the same path, so that the weights sum to one: checked against the
    /// power heuristic over densities computed afresh along the whole path, for paths of
    /// `cornell-spheres.ray` (guided camera bounces, targeted light paths) without delta
    /// vertices.
    #[test]
    fn weights_match_the_power_heuristic_over_the_whole_path() {
        let world = World::of_test_scene("cornell-spheres.ray", 32, 24, 6);
        // Count the paths where guiding changed some camera-side density.
        let (weights, guided) = weights_along_paths(&world, |x, lens| {
            let m = x.len();
            (0..m.saturating_sub(1)).any(|j| {
                let next = if j + 2 < m { x[j + 2].p } else { lens };
                let arrival = (next - x[j + 1].p).normalize();
                let bsdf = world.bsdf(&x[j + 1], arrival);
                CameraScatter::new(&world.targets, &x[j + 1], &bsdf, arrival, true).is_guided()
            })
        });
        for (deviation, what) in &weights {
            assert!(*deviation <= 2e-3, "{what}");
        }
        let checked = weights.len();
        assert!(checked > 1000 && guided > checked / 4, "{checked} weights checked, {guided} guided");
    }

    /// The same with next-event estimation choosing by the light tree, whose density
    /// of a light point differs from the light subpath's: in `cornell-spheres.ray` (the
    /// two triangles of its light weighed by where they face) and in `many-lights.ray`
    /// (spheres and triangles of many powers). In the second a few light subpaths leave
    /// their light toward a wall close by, where the ray's moved origin (see the glossy
    /// glass test below) moves the light side's densities by a few tenths of a percent:
    /// so nearly all weights must match as closely as above, and every one within 1%.
    /// (With the light subpath's density standing in for the tree's, as by power, the
    /// weights of many-lights miss by factors.)
    #[test]
    fn weights_match_the_power_heuristic_with_the_light_tree() {
        for scene in ["cornell-spheres.ray", "many-lights.ray"] {
            let mut world = World::of_test_scene(scene, 32, 24, 6);
            world.set_light_sampler(crate::light::LightSampler::Tree);
            let (weights, _) = weights_along_paths(&world, |_, _| false);
            let close = weights.iter().filter(|(deviation, _)| *deviation <= 2e-3).count();
            for (deviation, what) in &weights {
                assert!(*deviation <= 1e-2, "{scene}: {what}");
            }
            let checked = weights.len();
            assert!(close as f64 >= 0.995 * checked as f64, "{scene}: {close} of {checked} within 2e-3");
            assert!(checked > 1000, "{scene}: {checked} weights checked");
        }
    }

    /// The same through glossy glass, whose refraction lobe light paths sample about
    /// another axis than camera paths do, with other densities. The tracer's rays leave
    /// from origins moved about 4e-5 off their surfaces, which the path rebuilt here
    /// from its vertices does not know; on a Phong lobe of exponent n a direction that
    /// much off moves a density by about n tan(alpha) 4e-5 / d, a few tenths of a
    /// percent on short segments. So nearly every weight must match as closely as on
    /// the other scene, and all within 3%. Densities of the wrong transport mode are
    /// off by factors (with glossy refraction sampled one way in both modes, weights
    /// of 1e-4 stood against 0.3).
    #[test]
    fn weights_match_the_power_heuristic_through_glossy_glass() {
        let world = World::of_test_scene("glossy-glass.ray", 32, 24, 6);
        // Count the paths that cross the glass.
        let (weights, crossing) = weights_along_paths(&world, |x, _| {
            x.windows(2).any(|w| world.material(&w[0]).kt > 0.0 && (w[1].p - w[0].p).dot(w[0].ng) < 0.0)
        });
        let close = weights.iter().filter(|(deviation, _)| *deviation <= 2e-3).count();
        for (deviation, what) in &weights {
            assert!(*deviation <= 3e-2, "{what}");
        }
        let checked = weights.len();
        assert!(close as f64 >= 0.99 * checked as f64, "{close} of {checked} weights within 2e-3");
        assert!(checked > 1000 && crossing > checked / 10, "{checked} weights checked, {crossing} crossing");
    }

    /// The weight of every strategy of 1000 samples' subpaths of `world` against the
    /// power heuristic, as [`weights_match_the_power_heuristic_over_the_whole_path`]
    /// says: for each, the deviation |w - w_ph| / max(w_ph, 0.05) and a description;
    /// also for how many of their paths (x_0 on a light .. x_{m-1}, and the lens point)
    /// `count` held.
    fn weights_along_paths(
        world: &World,
        count: impl Fn(&[SurfacePoint], Vec3) -> bool,
    ) -> (Vec<(f64, String)>, usize) {
        use crate::sampler::Sampler;
        let rates = StrategyRates::default();
        let (mut splats, mut counters) = (Vec::new(), super::super::Counters::default());
        let (mut checked, mut counted) = (Vec::new(), 0);
        for sample in 0..1000u64 {
            let mut rng = Sampler::new(5, sample % 768, sample);
            let film = Vec2::new(rng.uniform() * 32.0, rng.uniform() * 24.0);
            let ray = world.camera.generate_ray(film, rng.uniform2());
            let mut ctx = SampleContext { rng: &mut rng, splats: &mut splats, counters: &mut counters };
            let (mut camera, mut light) = (Vec::new(), Vec::new());
            let u_emit = (ctx.rng.uniform(), ctx.rng.uniform2(), ctx.rng.uniform2());
            camera_subpath(world, ray, &mut camera, &mut ctx);
            light_subpath(world, u_emit, &mut light, &mut ctx);
            let light_nee = light_nee(world, &light);
            mis_tails(&mut camera, &rates, TransportMode::Radiance, 1.0);
            mis_tails(&mut light, &rates, TransportMode::Importance, light_nee);
            for t in 1..=camera.len() {
                for s in 0..=light.len().max(1) {
                    if s + t < 2 || (s, t) == (1, 1) || s + t > 8 {
                        continue;
                    }
                    let numbers = ctx.rng.clone();
                    let Some(conn) = connect(world, &camera, &light, (s, t), light_nee, &mut ctx) else {
                        continue;
                    };
                    if conn.value == Rgb::ZERO
                        || camera[..t].iter().any(|v| v.delta)
                        || light[..s.min(light.len())].iter().any(|v| v.delta)
                    {
                        continue;
                    }
                    // The points the connection chose afresh, from the same numbers.
                    let mut again = numbers;
                    let mut x: Vec<SurfacePoint> = if s == 1 {
                        let (u_light, u_pos) = (again.uniform(), again.uniform2());
                        let pt = &camera[t - 1];
                        let ls = world.lights.sample(&world.geometry, pt.p(), pt.sp.ng, u_light, u_pos);
                        vec![ls.expect("the connection found this light point").point]
                    } else {
                        light[..s].iter().map(|v| v.sp).collect()
                    };
                    let lens = if t == 1 {
                        let ls = world.camera.sample_lens_toward(light[s - 1].p(), again.uniform2());
                        ls.expect("the connection found this lens point").lens
                    } else {
                        camera[0].p()
                    };
                    x.extend(camera[1..t].iter().rev().map(|v| v.sp));
                    let (lp, cp, nee) = path_densities(world, &x, lens);
                    let m = x.len();
                    let density = |i: usize| {
                        // Strategy (1, ...) chooses x_0 by next-event estimation.
                        let first = if i == 1 { nee } else { lp[0] };
                        let p: f64 =
                            lp[1..i.max(1)].iter().product::<f64>() * cp[i..].iter().product::<f64>();
                        let p = if i == 0 { p } else { first * p };
                        f64::from(rates.of(i, m + 1 - i)) * p
                    };
                    let sum: f64 = (0..=m).filter(|&i| !(i == 1 && m == 1)).map(|i| density(i).powi(2)).sum();
                    let want = density(s).powi(2) / sum;
                    let w = f64::from(mis_weight(
                        &rates,
                        &camera,
                        &light,
                        s,
                        t,
                        &conn.rev,
                        conn.qs_fwd,
                        conn.nee,
                    ));
                    checked.push((
                        (w - want).abs() / want.max(0.05),
                        format!("sample {sample}, ({s}, {t}): weight {w}, power heuristic {want}"),
                    ));
                    counted += usize::from(count(&x, lens));
                }
            }
        }
        (checked, counted)
    }

    #[test]
    fn prefix_sums_give_the_weights_of_the_direct_recurrence() {
        let mut rng = Rng::new(7, 0, 0);
        for rates in
            [StrategyRates::default(), StrategyRates::ALL, StrategyRates { light_path: 0.5, connect: 0.1 }]
        {
            for _ in 0..200 {
                let (nc, nl) = (1 + (rng.uniform() * 9.0) as usize, (rng.uniform() * 9.0) as usize);
                let mut camera = subpath(&mut rng, Kind::Camera, nc);
                let mut light = subpath(&mut rng, Kind::Light, nl);
                // Next-event estimation's density of y_0 over the light subpath's.
                let light_nee = (10.0f32).powf(2.0 * rng.uniform() - 1.0);
                mis_tails(&mut camera, &rates, TransportMode::Radiance, 1.0);
                mis_tails(&mut light, &rates, TransportMode::Importance, light_nee);
                for t in 1..=camera.len() {
                    for s in 0..=light.len().max(1) {
                        if s + t < 2 || (s, t) == (1, 1) {
                            continue;
                        }
                        let rev = Reverse {
                            pt: density(&mut rng),
                            pt_minus: density(&mut rng),
                            qs: density(&mut rng),
                            qs_minus: density(&mut rng),
                        };
                        let qs_fwd = density(&mut rng);
                        let nee = if s >= 2 { light_nee } else { (10.0f32).powf(2.0 * rng.uniform() - 1.0) };
                        let w = mis_weight(&rates, &camera, &light, s, t, &rev, qs_fwd, nee);
                        let want = direct_weight(&rates, &camera, &light, s, t, &rev, qs_fwd, nee);
                        assert!(
                            (f64::from(w) - want).abs() <= 1e-4 * want.max(1e-6),
                            "({s}, {t}): {w} against {want}"
                        );
                    }
                }
            }
        }
    }
}
