//! Bidirectional path tracing (Veach 1997, ch. 10) with multiple importance sampling.
//!
//! Each camera sample traces a camera subpath z_0 .. z_{t-1} (z_0 on the lens) and a
//! light subpath y_0 .. y_{s-1} (y_0 on a light), and joins every prefix pair into a
//! complete path x = y_0 .. y_{s-1} z_{t-1} .. z_0 of s + t vertices, s + t - 2
//! scattering events. The strategies:
//!
//! - s = 0: the camera subpath hits an emitter by itself (z_{t-1} is on a light);
//! - s = 1: z_{t-1} is joined to a light point chosen afresh by [`Lights::sample`]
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
//! area densities of one vertex each (see [`mis_weight`]).
//!
//! Strategies that need a light subpath cost several times more than the others and
//! are not used in every sample ([`StrategyRates`]); the weights account for it.
//!
//! A maximum depth D keeps the paths with at most D scattering events (s + t - 2 <= D),
//! the same set the regular tracer renders. Russian roulette ends each subpath after
//! each scattering event. Roulette does not enter the MIS densities: every strategy
//! evaluates the same expressions for the same path, so the weights still sum to one.

use super::{Integrator, SampleContext, Splat};
use crate::film::{Film, Image};
use crate::geometry::{Ray, SurfacePoint};
use crate::light::Lights;
use crate::material::{Bsdf, TransportMode, scattering_cosine};
use crate::scene::Rgb;
use crate::world::World;
use glam::{Vec2, Vec3};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::f32::consts::FRAC_1_PI;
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
    /// times the render time is about half that of [`StrategyRates::ALL`], and 10% to
    /// 15% below that of light paths at 0.4 or 0.25, or joins at 0.5.
    fn default() -> Self {
        StrategyRates { light_path: 0.3, connect: 0.25 }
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
    /// Whether this vertex scattered its subpath through a delta lobe.
    delta: bool,
}

impl Vertex {
    fn endpoint(kind: Kind, sp: SurfacePoint, beta: Rgb, pdf_fwd: f32) -> Vertex {
        Vertex { kind, sp, wo: Vec3::ZERO, beta, pdf_fwd, pdf_rev: 0.0, delta: false }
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

    /// f(wo, w) |cos| at a surface vertex: the BSDF toward `w` with the cosine that the
    /// transport equation pairs with it (see [`cosine`]).
    fn scatter(&self, w: Vec3, mode: TransportMode) -> Rgb {
        match &self.kind {
            Kind::Surface(bsdf) => {
                bsdf.eval(self.wo, w, mode) * scattering_cosine(&self.sp, self.wo, w, mode)
            }
            Kind::Camera | Kind::Light => Rgb::ZERO,
        }
    }
}

/// Converts a solid-angle density at `from` toward `to` into an area density at `to`.
fn to_area(pdf: f32, from: Vec3, to: &Vertex) -> f32 {
    let w = to.p() - from;
    let d2 = w.length_squared();
    if !(d2 > 0.0) {
        return 0.0;
    }
    let cos = match to.kind {
        // The lens is a point or a disk that nothing samples toward; no cosine.
        Kind::Camera => 1.0,
        Kind::Light | Kind::Surface(_) => to.sp.ng.dot(w).abs() / d2.sqrt(),
    };
    pdf * cos / d2
}

/// The power heuristic's 0 for a delta density: delta factors cancel in the ratios.
fn remap0(pdf: f32) -> f32 {
    if pdf != 0.0 { pdf } else { 1.0 }
}

/// Density (solid angle) with which the BSDF at surface vertex `v`, for a path
/// arriving from `wp`, samples `wn`. The vertex's BSDF was made for its own subpath's
/// arrival side; a path that arrives from the other side sees the other side's
/// coefficients and index ratio.
fn bsdf_pdf(world: &World, v: &Vertex, bsdf: &Bsdf, wp: Vec3, wn: Vec3) -> f32 {
    let ng = v.sp.ng;
    if (wp.dot(ng) >= 0.0) == (v.wo.dot(ng) >= 0.0) {
        bsdf.pdf(wp, wn)
    } else {
        world.bsdf(&v.sp, wp).pdf(wp, wn)
    }
}

/// Area density with which an emitter at `light` sends a light path to `next`: the
/// cosine-distributed direction of [`Lights::sample_emission`], cos / pi.
fn emission_pdf(light: &SurfacePoint, next: &Vertex) -> f32 {
    let w = next.p() - light.p;
    let d = w.length();
    if !(d > 0.0) {
        return 0.0;
    }
    let cos = w.dot(light.ng) / d;
    if cos <= 0.0 { 0.0 } else { to_area(cos * FRAC_1_PI, light.p, next) }
}

/// Area density with which a light path starts at emitter point `sp`: the choice of
/// its light by power, then a uniform point on it.
fn light_origin_pdf(lights: &Lights, sp: &SurfacePoint) -> f32 {
    match lights.of_prim.get(sp.prim as usize) {
        Some(&li) if li != u32::MAX => lights.choice.pmf(li as usize) / lights.lights[li as usize].area,
        _ => 0.0,
    }
}

/// Area density with which vertex `v`, reached from `prev`, samples `next`.
fn pdf_area(world: &World, v: &Vertex, prev: Option<&Vertex>, next: &Vertex) -> f32 {
    let wn = || (next.p() - v.p()).normalize_or_zero();
    match &v.kind {
        Kind::Light => emission_pdf(&v.sp, next),
        // Only the lens point of t = 1 asks this, for a direction it found in the image.
        Kind::Camera => to_area(world.camera.pdf_direction_in_image(wn()), v.p(), next),
        Kind::Surface(bsdf) => {
            let Some(prev) = prev else { return 0.0 };
            let wp = (prev.p() - v.p()).normalize_or_zero();
            to_area(bsdf_pdf(world, v, bsdf, wp, wn()), v.p(), next)
        }
    }
}

/// Continues a subpath whose last vertex is `path.last()` along `ray`, whose direction
/// was sampled with solid-angle density `pdf_dir`. With D the maximum depth, a camera
/// subpath (radiance) has at most D + 2 vertices: the lens, D scattering vertices and
/// an emitter; a light subpath (importance) at most D + 1: the light and D scattering
/// vertices, to be joined to the lens.
fn random_walk(
    world: &World,
    mut ray: Ray,
    mut beta: Rgb,
    mut pdf_dir: f32,
    mode: TransportMode,
    path: &mut Vec<Vertex>,
    ctx: &mut SampleContext,
) {
    let max_vertices = world.path.max_depth as usize
        + match mode {
            TransportMode::Radiance => 2,
            TransportMode::Importance => 1,
        };
    while path.len() < max_vertices {
        ctx.counters.rays += 1;
        let Some(sp) = world.intersect(&ray) else { break };
        let wo = -ray.d;
        let bsdf = world.bsdf(&sp, wo);
        let n = path.len();
        let mut v = Vertex::endpoint(Kind::Surface(bsdf), sp, beta, 0.0);
        v.wo = wo;
        v.pdf_fwd = to_area(pdf_dir, path[n - 1].p(), &v);
        path.push(v);
        if path.len() >= max_vertices || bsdf.is_black() {
            break;
        }
        let (u_lobe, u_dir) = (ctx.rng.uniform(), ctx.rng.uniform2());
        let Some(s) = bsdf.sample(wo, u_lobe, u_dir, mode) else { break };
        beta *= s.f * (scattering_cosine(&sp, wo, s.wi, mode) / s.pdf);
        // The density of going back: the successor samples this vertex's predecessor.
        let pdf_rev = if s.delta {
            path[n].delta = true;
            pdf_dir = 0.0;
            0.0
        } else {
            pdf_dir = s.pdf;
            bsdf_pdf(world, &path[n], &bsdf, s.wi, wo)
        };
        let p = sp.p;
        path[n - 1].pdf_rev = to_area(pdf_rev, p, &path[n - 1]);
        if !world.path.survives(&mut beta, || ctx.rng.uniform()) {
            break;
        }
        ray = world.spawn(&sp, s.wi);
    }
}

/// The camera subpath of the primary ray: z_0 on the lens, then up to D + 1 surface
/// vertices (the last one may be an emitter seen after D scattering events).
fn camera_subpath(world: &World, ray: Ray, path: &mut Vec<Vertex>, ctx: &mut SampleContext) {
    let cam = &world.camera;
    let lens = SurfacePoint { p: ray.o, ng: cam.forward, ns: cam.forward, uv: Vec2::ZERO, prim: u32::MAX };
    path.push(Vertex::endpoint(Kind::Camera, lens, Rgb::ONE, cam.pdf_lens()));
    let pdf_dir = cam.pdf_direction_in_image(ray.d);
    random_walk(world, ray, Rgb::ONE, pdf_dir, TransportMode::Radiance, path, ctx);
}

/// The light subpath: y_0 on a light chosen by power, then up to D surface vertices.
/// `u` picks the light, the point on it and the direction.
fn light_subpath(world: &World, u: (f32, Vec2, Vec2), path: &mut Vec<Vertex>, ctx: &mut SampleContext) {
    let (u_choice, u_pos, u_dir) = u;
    let Some(e) = world.lights.sample_emission(&world.geometry, u_choice, u_pos, u_dir) else { return };
    path.push(Vertex::endpoint(Kind::Light, e.point, e.radiance, e.pdf_area));
    let cos = e.dir.dot(e.point.ng);
    if !(e.pdf_dir > 0.0 && cos > 0.0) {
        return;
    }
    let beta = e.radiance * (cos / (e.pdf_area * e.pdf_dir));
    let ray = world.spawn(&e.point, e.dir);
    random_walk(world, ray, beta, e.pdf_dir, TransportMode::Importance, path, ctx);
}

/// The power-heuristic weight of strategy (s, t) for the path it made. `sampled` is
/// the endpoint chosen afresh by the s = 1 or t = 1 strategies (it replaces y_0 or
/// z_0); otherwise it is ignored.
///
/// With p_s the density of strategy (s, t), walking the connection one vertex toward
/// the camera gives p_{s+1} / p_s = pdf_rev(z_{t-1}) / pdf_fwd(z_{t-1}), and so on
/// (Veach 10.9); toward the light, p_{s-1} / p_s = pdf_rev(y_{s-1}) / pdf_fwd(y_{s-1}).
/// The reverse densities of the four vertices next to the connection depend on the
/// connection, so they are computed here; the rest were stored by the random walks.
/// A strategy that would connect at a delta vertex cannot make the path and is left
/// out; remapping a delta's 0 densities to 1 lets its factors cancel in the ratios.
fn mis_weight(
    world: &World,
    rates: &StrategyRates,
    camera: &[Vertex],
    light: &[Vertex],
    sampled: &Vertex,
    s: usize,
    t: usize,
) -> f32 {
    if s + t == 2 {
        return 1.0;
    }
    let qs = match s {
        0 => None,
        1 => Some(sampled),
        _ => Some(&light[s - 1]),
    };
    let pt = if t == 1 { sampled } else { &camera[t - 1] };
    let qs_minus = (s > 1).then(|| &light[s - 2]);
    let pt_minus = (t > 1).then(|| &camera[t - 2]);

    // Reverse densities at z_{t-1} and z_{t-2}; z_0's is never used.
    let pt_rev = match qs {
        _ if t < 2 => 0.0,
        Some(q) => pdf_area(world, q, qs_minus, pt),
        None => light_origin_pdf(&world.lights, &pt.sp),
    };
    let pt_minus_rev = match (pt_minus, qs) {
        _ if t < 3 => 0.0,
        (Some(pm), Some(q)) => pdf_area(world, pt, Some(q), pm),
        (Some(pm), None) => emission_pdf(&pt.sp, pm),
        (None, _) => 0.0,
    };
    // Reverse densities at y_{s-1} and y_{s-2}.
    let qs_rev = qs.map_or(0.0, |q| pdf_area(world, pt, pt_minus, q));
    let qs_minus_rev = match (qs_minus, qs) {
        (Some(qm), Some(q)) => pdf_area(world, q, Some(pt), qm),
        _ => 0.0,
    };

    // Each hypothetical strategy's term is scaled by its rate, relative to this one's.
    let rate = rates.of(s, t);
    let mut sum = 0.0f32;
    // Strategies that move the connection toward the camera: (s + 1, t - 1), ...
    let mut r = 1.0f32;
    for i in (1..t).rev() {
        let rev = if i == t - 1 {
            pt_rev
        } else if i == t - 2 {
            pt_minus_rev
        } else {
            camera[i].pdf_rev
        };
        r *= remap0(rev) / remap0(camera[i].pdf_fwd);
        // The connection vertex scatters through its non-delta part.
        let delta = i != t - 1 && camera[i].delta;
        if !delta && !camera[i - 1].delta {
            let n = rates.of(s + t - i, i) / rate;
            sum += (n * r) * (n * r);
        }
    }
    // Strategies that move it toward the light: (s - 1, t + 1), ...
    let mut r = 1.0f32;
    for i in (0..s).rev() {
        let (rev, fwd) = if i == s - 1 {
            (qs_rev, qs.map_or(0.0, |q| q.pdf_fwd))
        } else if i == s - 2 {
            (qs_minus_rev, light[i].pdf_fwd)
        } else {
            (light[i].pdf_rev, light[i].pdf_fwd)
        };
        r *= remap0(rev) / remap0(fwd);
        let delta = i != s - 1 && light[i].delta;
        // Area lights are never delta, so y_0 never blocks (1, ...).
        let delta_before = i > 0 && light[i - 1].delta;
        if !delta && !delta_before {
            let n = rates.of(i, s + t - i) / rate;
            sum += (n * r) * (n * r);
        }
    }
    let w = 1.0 / (1.0 + sum);
    if w.is_finite() { w } else { 0.0 }
}

/// A complete path made by one strategy, before its visibility is known.
struct Connection {
    /// The unweighted contribution, were the connection unoccluded.
    value: Rgb,
    /// The endpoint sampled afresh (s = 1: on a light; t = 1: on the lens).
    sampled: Option<Vertex>,
    /// The image position (t = 1).
    raster: Option<Vec2>,
    /// The segment that must be clear (all but s = 0).
    shadow: Option<(SurfacePoint, SurfacePoint)>,
}

/// Strategy (s, t)'s path; None when it adds nothing.
fn connect(
    world: &World,
    camera: &[Vertex],
    light: &[Vertex],
    s: usize,
    t: usize,
    ctx: &mut SampleContext,
) -> Option<Connection> {
    if s == 0 {
        // The camera subpath ends on an emitter by itself.
        let pt = &camera[t - 1];
        let le = world.emitted(&pt.sp, pt.wo);
        return (le != Rgb::ZERO).then_some(Connection {
            value: pt.beta * le,
            sampled: None,
            raster: None,
            shadow: None,
        });
    }
    if t == 1 {
        // Join y_{s-1} (s >= 2: a surface) to a lens point; the value lands where that
        // ray meets the image.
        let qs = &light[s - 1];
        if !qs.connectible() {
            return None;
        }
        let ls = world.camera.sample_lens_toward(qs.p(), ctx.rng.uniform2())?;
        let l = qs.beta * qs.scatter(ls.wi, TransportMode::Importance) * (ls.importance / ls.pdf);
        if l == Rgb::ZERO {
            return None;
        }
        let cam = &world.camera;
        let lens =
            SurfacePoint { p: ls.lens, ng: cam.forward, ns: cam.forward, uv: Vec2::ZERO, prim: u32::MAX };
        let sampled = Vertex::endpoint(Kind::Camera, lens, Rgb::ONE, cam.pdf_lens());
        return Some(Connection {
            value: l,
            sampled: Some(sampled),
            raster: Some(ls.raster),
            shadow: Some((qs.sp, lens)),
        });
    }
    // t >= 2: z_{t-1} is a surface.
    let pt = &camera[t - 1];
    if !pt.connectible() {
        return None;
    }
    if s == 1 {
        // Next-event estimation: join z_{t-1} to a fresh point on a light.
        let (u_light, u_pos) = (ctx.rng.uniform(), ctx.rng.uniform2());
        let ls = world.lights.sample(&world.geometry, pt.p(), u_light, u_pos)?;
        let l = pt.beta * pt.scatter(ls.wi, TransportMode::Radiance) * ls.radiance / ls.pdf;
        if l == Rgb::ZERO {
            return None;
        }
        let pdf_fwd = light_origin_pdf(&world.lights, &ls.point);
        let sampled = Vertex::endpoint(Kind::Light, ls.point, ls.radiance, pdf_fwd);
        return Some(Connection {
            value: l,
            sampled: Some(sampled),
            raster: None,
            shadow: Some((pt.sp, ls.point)),
        });
    }
    // Join y_{s-1} and z_{t-1} (s >= 2: a surface) by a shadow ray.
    let qs = &light[s - 1];
    if !qs.connectible() {
        return None;
    }
    let d = pt.p() - qs.p();
    let d2 = d.length_squared();
    if !(d2 > 0.0) {
        return None;
    }
    let w = d / d2.sqrt();
    let l = qs.beta
        * qs.scatter(w, TransportMode::Importance)
        * pt.scatter(-w, TransportMode::Radiance)
        * pt.beta
        / d2;
    if l == Rgb::ZERO {
        return None;
    }
    Some(Connection { value: l, sampled: None, raster: None, shadow: Some((qs.sp, pt.sp)) })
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
                let Some(conn) = connect(world, camera, light, s, t, ctx) else { continue };
                let w = if self.mis {
                    let endpoint = conn.sampled.as_ref().unwrap_or(&camera[0]);
                    mis_weight(world, rates, camera, light, endpoint, s, t)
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
                if let Some((a, b)) = &conn.shadow {
                    ctx.counters.rays += 1;
                    if world.occluded(a, b) {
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
    pub fn write(&self, dir: &Path, spp: u64) -> Result<(), String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create `{}`: {e}", dir.display()))?;
        let films = self.films.lock().unwrap_or_else(|e| e.into_inner());
        for (bucket, film) in films.iter() {
            film.image(spp as f64).write(&dir.join(bucket.file_name()))?;
        }
        Ok(())
    }
}
