//! The regular tracer over a batch of paths at once: [`LANES`] camera paths advance
//! together, their state held field by field in the vector types of
//! [`crate::base::wide`] (structure of arrays), and each step that runs side by side is
//! written in their operations: masks and selections where the scalar code branches.
//!
//! Every lane computes what [`super::path::trace`] computes for its sample, operation
//! for operation, so a sample's value is the same bits whichever way it is traced: the
//! scalar tracer is the lane-by-lane reference that the tests hold this one to.
//!
//! The steps the batch runs side by side are the sampler's numbers, the camera rays
//! (pinhole and lens), next-event estimation toward triangle lights (the point on the
//! light, the shadow ray, the MIS weight) and the diffuse bounce with its roulette,
//! guided toward mirrors and glass where the scalar tracer guides it (the targets'
//! cones made and sampled lane by lane, the mixture's densities side by side) and by
//! path guiding's learned distributions (looked up and sampled lane by lane, the
//! bounces recorded from the lanes in a training pass): a Lambertian, untextured
//! surface, which is what most vertices of most scenes are. A
//! lane at any other surface (glossy, mirror, glass, textured) takes the scalar steps
//! of [`super::walk`] there, lane by lane, and stays in the batch: its
//! shadow ray and its next ray go with the others'. With depositories (`#backandreg`)
//! every lane looks up the caustics they hold and leaves out the light they already
//! count, as the scalar tracer does. Lanes whose paths end take new samples, so the
//! batch stays full until the stream runs out. Rays through scenes of a few shapes (see
//! [`crate::geometry::small`]) are tested side by side too; other lights and larger
//! scenes' rays go lane by lane.
//!
//! The vector width is chosen when the program runs: the batch is compiled for
//! AVX-512 (one `zmm` register a vector), for AVX2 (two `ymm`) and for the baseline,
//! and [`trace_stream`] picks the widest the processor has.

// Lane loops index several arrays by the lane: the form the vectorizer wants.
#![allow(clippy::needless_range_loop)]
use super::depository::{Depositories, Texel};
use super::guide::{CameraScatter, GUIDED_SHARE, LEARNED_SHARE, learned_mix, side_normal};
use super::path::{CausticChain, Trail};
use super::walk::{self, Hit, LastScatter, LightShare, PathState};
use super::{CameraSample, Counters};
use crate::base::Rgb;
use crate::base::wide::{Gather, W, W3, Wd, Wf, Wm, Wu};
#[cfg(target_arch = "x86_64")]
use crate::geometry::Isa;
use crate::geometry::record::{self, RayKind};
use crate::geometry::shapes::{box_face, box_face_normal};
use crate::geometry::small::Rays;
use crate::geometry::{Prim, Ray, SurfacePoint};
use crate::guiding::quadtree::{DirTree, pdf_lanes, sample_lanes, to_square_lanes};
use crate::guiding::{Guide, Spot};
use crate::light::{LaneEmitter, LightSample};
use crate::material::{Bsdf, TransportMode};
use crate::sampler::SamplerLanes;
use crate::sampling::ONE_MINUS_EPS;
use crate::targets::TargetCones;
use crate::world::World;
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, FRAC_PI_2, FRAC_PI_4, PI};

/// Paths per batch.
pub const LANES: usize = W;

/// Traces the camera samples `samples` with the regular tracer, [`LANES`] at a time;
/// `out[k]` gets the radiance of `samples[k]`. With `caustics`, L S+ D paths come from
/// those depositories instead (`#backandreg`), as [`super::path::CameraPath`] takes them.
pub fn trace_stream(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    caustics: Option<&Depositories>,
    (learned, record): (Option<&Guide>, bool),
) {
    debug_assert_eq!(samples.len(), out.len());
    let mode = Mode { caustics, guided: caustics.is_none() && !world.targets.is_empty(), learned, record };
    // The same variant as the traversal kernels (`RAYFILE_ISA` chooses it for both).
    #[cfg(target_arch = "x86_64")]
    match Isa::selected() {
        // SAFETY: `selected` gives only variants whose features the processor has.
        Isa::Avx512 => return unsafe { stream_avx512(world, samples, out, counters, &mode) },
        // SAFETY: as above.
        Isa::Avx2 => return unsafe { stream_avx2(world, samples, out, counters, &mode) },
        Isa::Baseline => {}
    }
    stream(world, samples, out, counters, &mode, Gather::Lanes)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn stream_avx512(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    mode: &Mode,
) {
    // SAFETY: this function runs only where the processor has AVX-512.
    stream(world, samples, out, counters, mode, unsafe { Gather::avx512() })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn stream_avx2(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    mode: &Mode,
) {
    // SAFETY: this function runs only where the processor has AVX2.
    stream(world, samples, out, counters, mode, unsafe { Gather::avx2() })
}

/// What the batch knows of a shape of a small scene, to make its surface points.
#[derive(Clone, Copy, Debug)]
enum Shading {
    /// A flat triangle without texture coordinates to read: corners, unit normal.
    Triangle([Vec3; 3], Vec3),
    /// An untextured box.
    Box(Vec3, Vec3),
    /// Anything else: surface points from the scalar code.
    Scalar,
}

/// Per-scene tables of the batch.
struct Tables {
    /// Of each shape, when the scene is small.
    shading: Vec<Shading>,
    /// Of each material and side (outside, inside): its colour when plain Lambertian.
    lambert: Vec<[Option<Rgb>; 2]>,
    /// Of each light (chosen by power): its shape, when it is one the batch samples.
    lights: Vec<Option<LaneEmitter>>,
    /// Of each shape: whether it emits.
    emitter: Vec<bool>,
    /// The choice of light (`Distribution1D`), when there are few enough lights to
    /// choose among them side by side: cumulative weights, their total, and each
    /// light's probability.
    choice: Option<([f64; MAX_LIGHTS], usize, f64, [f32; MAX_LIGHTS])>,
    /// How this build of the batch gathers lanes from tables.
    gather: Gather,
    /// Of each emitter of the light tree (when it is used): its shape, when it is one
    /// the batch samples.
    tree_emitters: Vec<Option<LaneEmitter>>,
}

/// Lights chosen side by side, at most.
const MAX_LIGHTS: usize = 8;

impl Tables {
    fn new(world: &World, gather: Gather) -> Tables {
        let geo = &world.geometry;
        let shading = match world.small {
            None => Vec::new(),
            Some(_) => (0..geo.prims.len())
                .map(|i| match geo.prims[i] {
                    _ if geo.textured[i] => Shading::Scalar,
                    Prim::Triangle(p) if geo.shading[i].normals.is_none() => {
                        Shading::Triangle(p, geo.shading[i].face_normal)
                    }
                    Prim::Box(b) => Shading::Box(b.min, b.max),
                    _ => Shading::Scalar,
                })
                .collect(),
        };
        let lambert = (0..world.materials.len())
            .map(|m| {
                [true, false].map(|outside| {
                    let b = world.unplaced_bsdf(m, outside)?;
                    b.is_lambertian().then(|| b.diffuse_reflectance())
                })
            })
            .collect();
        let lights = (0..world.lights.len()).map(|l| world.lights.power_emitter(geo, l)).collect();
        let emitter = (0..geo.prims.len()).map(|i| world.lights.of_shape(i as u32).is_some()).collect();
        let d = world.lights.choice();
        let n = d.cdf().len();
        let by_power = !world.lights.uses_tree();
        let choice = (by_power && n > 0 && n <= MAX_LIGHTS && d.total() > 0.0).then(|| {
            let mut cdf = [f64::INFINITY; MAX_LIGHTS];
            cdf[..n].copy_from_slice(d.cdf());
            (cdf, n, d.total(), std::array::from_fn(|k| d.pmf(k)))
        });
        let tree_emitters =
            (0..world.lights.emitter_count()).map(|e| world.lights.tree_emitter(geo, e)).collect();
        Tables { shading, lambert, lights, emitter, choice, gather, tree_emitters }
    }
}

/// The paths of a batch, field by field.
struct Lanes<'s, 'g> {
    /// Which lanes trace a sample, and which sample of the stream.
    busy: Wm,
    job: [usize; LANES],
    rng: SamplerLanes<'s>,
    /// The path's state (see [`PathState`]).
    o: W3,
    d: W3,
    beta: W3,
    l: W3,
    depth: Wu,
    last_from: W3,
    last_pdf: Wf,
    last_delta: Wm,
    last_n: W3,
    /// The surface each lane's ray reached.
    p: W3,
    ng: W3,
    ns: W3,
    uv: [Vec2; LANES],
    prim: [u32; LANES],
    tri: [u32; LANES],
    /// The pixel (y * width + x) and sample number of each lane's sample, to tell the
    /// ray log ([`record`]) whose rays it is given.
    sample_of: [(u32, u32); LANES],
    /// Whether the path's light is now a caustic, which depositories hold.
    chain: [CausticChain; LANES],
    /// In a training pass, the guide the paths record into, and each lane's bounces.
    recorder: Option<&'g Guide>,
    trails: Vec<Trail>,
}

impl<'s, 'g> Lanes<'s, 'g> {
    fn new(first: &CameraSample<'s>, recorder: Option<&'g Guide>) -> Lanes<'s, 'g> {
        Lanes {
            recorder,
            trails: if recorder.is_some() {
                (0..LANES).map(|_| Trail::default()).collect()
            } else {
                Vec::new()
            },
            busy: Wm::FALSE,
            job: [0; LANES],
            rng: SamplerLanes::new(first.seeds),
            o: W3::ZERO,
            d: W3::ZERO,
            beta: W3::ZERO,
            l: W3::ZERO,
            depth: Wu::splat(0),
            last_from: W3::ZERO,
            last_pdf: Wf::splat(0.0),
            last_delta: Wm::FALSE,
            last_n: W3::ZERO,
            p: W3::ZERO,
            ng: W3::ZERO,
            ns: W3::ZERO,
            uv: [Vec2::ZERO; LANES],
            prim: [0; LANES],
            tri: [0; LANES],
            sample_of: [(0, 0); LANES],
            chain: [CausticChain::default(); LANES],
        }
    }

    /// Lane `i`'s path as the scalar steps hold it.
    #[inline(always)]
    fn path(&self, i: usize) -> PathState {
        let ray = Ray::new(self.o.get(i), self.d.get(i));
        let last = LastScatter {
            from: self.last_from.get(i),
            pdf: self.last_pdf.0[i],
            delta: self.last_delta.get(i),
            n: self.last_n.get(i),
        };
        PathState { ray, beta: self.beta.get(i), depth: self.depth.0[i], mode: TransportMode::Radiance, last }
    }

    /// Lane `i` takes up the path `p` (after the scalar steps moved it on).
    #[inline(always)]
    fn set_path(&mut self, i: usize, p: &PathState) {
        self.o.set(i, p.ray.o);
        self.d.set(i, p.ray.d);
        self.beta.set(i, p.beta);
        self.depth.0[i] = p.depth;
        self.last_from.set(i, p.last.from);
        self.last_pdf.0[i] = p.last.pdf;
        self.last_delta.set(i, p.last.delta);
        self.last_n.set(i, p.last.n);
    }

    /// Lane `i`'s surface point.
    #[inline(always)]
    fn surface(&self, i: usize) -> SurfacePoint {
        let (p, ng, ns) = (self.p.get(i), self.ng.get(i), self.ns.get(i));
        SurfacePoint { p, ng, ns, uv: self.uv[i], prim: self.prim[i], tri: self.tri[i] }
    }

    #[inline(always)]
    fn set_surface(&mut self, i: usize, sp: &SurfacePoint) {
        self.p.set(i, sp.p);
        self.ng.set(i, sp.ng);
        self.ns.set(i, sp.ns);
        self.uv[i] = sp.uv;
        self.prim[i] = sp.prim;
        self.tri[i] = sp.tri;
    }

    /// Lane `i`'s path ends: its radiance goes out (and its bounces into the guide, in
    /// a training pass) and the lane is free.
    #[inline(always)]
    fn finish(&mut self, i: usize, out: &mut [Rgb]) {
        out[self.job[i]] = self.l.get(i);
        if let Some(g) = self.recorder {
            self.trails[i].record(g, self.l.get(i));
        }
        self.busy.set(i, false);
    }

    /// The paths of the lanes of `done` end.
    #[inline(always)]
    fn finish_all(&mut self, done: Wm, out: &mut [Rgb]) {
        for i in done.lanes() {
            out[self.job[i]] = self.l.get(i);
            if let Some(g) = self.recorder {
                self.trails[i].record(g, self.l.get(i));
            }
        }
        self.busy = done.andnot(self.busy);
    }
}

/// How a stream's paths run.
#[derive(Clone, Copy)]
struct Mode<'d> {
    /// Depositories that hold the caustics (`#backandreg`).
    caustics: Option<&'d Depositories>,
    /// Whether bounces are guided toward the targets (without depositories, in a scene
    /// with mirrors or glass): then every surface takes the scalar steps.
    guided: bool,
    /// Path guiding's learned distributions, if any.
    learned: Option<&'d Guide>,
    /// Whether the paths record their bounces into `learned` (a training pass).
    record: bool,
}

#[inline(always)]
fn stream(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    mode: &Mode,
    gather: Gather,
) {
    let Some(first) = samples.first() else { return };
    let tables = Tables::new(world, gather);
    let mut lanes = Lanes::new(first, mode.learned.filter(|_| mode.record));
    let mut next = 0;
    // Kept across steps and filled in place: the array is large (a BSDF per lane), and
    // returning it by value copied it at every step.
    let mut general = [None; LANES];
    let mut cones = [TargetCones::NONE; LANES];
    loop {
        start_samples(world, &mut lanes, samples, &mut next);
        if !lanes.busy.any() {
            return;
        }
        intersect(world, &tables, &mut lanes, out, counters);
        let diffuse = surfaces(world, &tables, &mut lanes, mode, (&mut general, &mut cones), out, counters);
        direct_light(world, &tables, &mut lanes, (&diffuse, &cones), &general, counters);
        bounce(world, &mut lanes, (&diffuse, &cones), &general, out);
    }
}

/// Free lanes take the next samples of the stream, and their camera rays
/// (`World::primary_ray`).
#[inline(always)]
fn start_samples<'s>(
    world: &World,
    lanes: &mut Lanes<'s, '_>,
    samples: &[CameraSample<'s>],
    next: &mut usize,
) {
    let mut fresh = Wm::FALSE;
    let (mut px, mut py, mut cx, mut cy) = (Wf::splat(0.0), Wf::splat(0.0), Wf::splat(0.0), Wf::splat(0.0));
    let strata_x = world.settings.strata_x as u64;
    for i in 0..LANES {
        if lanes.busy.get(i) || *next >= samples.len() {
            continue;
        }
        let s = &samples[*next];
        lanes.rng.start(i, s.seeds, s.index);
        lanes.job[i] = *next;
        lanes.sample_of[i] = (s.y * world.camera.width + s.x, s.index as u32);
        lanes.chain[i] = CausticChain::default();
        *next += 1;
        fresh.set(i, true);
        (cx.0[i], cy.0[i]) = ((s.cell % strata_x) as f32, (s.cell / strata_x) as f32);
        (px.0[i], py.0[i]) = (s.x as f32, s.y as f32);
    }
    if !fresh.any() {
        return;
    }
    lanes.busy = lanes.busy | fresh;
    let (jx, jy) = lanes.rng.uniform2(fresh);
    let cam = &world.camera;
    let st = &world.settings;
    let pinhole = cam.lens_radius <= 0.0;
    let (ux, uy) = if pinhole {
        lanes.rng.skip(fresh);
        (Wf::splat(0.0), Wf::splat(0.0))
    } else {
        lanes.rng.uniform2(fresh)
    };
    // `Camera::direction_through` of the jittered film positions.
    let one = Wf::splat(1.0);
    let fx = px + (cx + jx) / Wf::splat(st.strata_x as f32);
    let fy = py + (cy + jy) / Wf::splat(st.strata_y as f32);
    let x = (Wf::splat(2.0) * fx / Wf::splat(cam.width as f32) - one) * cam.aspect * cam.tan_half;
    let y = (one - Wf::splat(2.0) * fy / Wf::splat(cam.height as f32)) * cam.tan_half;
    let d = W3::splat(cam.forward) + W3::splat(cam.right) * x + W3::splat(cam.up) * y;
    let position = W3::splat(cam.position);
    let (o, d) = if pinhole {
        (position, d.normalize())
    } else {
        // `Camera::generate_ray`: a point on the lens toward the point in focus.
        let focus = position + d * Wf::splat(cam.focal_distance);
        let (lx, ly) = concentric_disk(ux, uy);
        let (lx, ly) = (lx * cam.lens_radius, ly * cam.lens_radius);
        let o = position + W3::splat(cam.right) * lx + W3::splat(cam.up) * ly;
        (o, (focus - o).normalize())
    };
    lanes.o = fresh.select3(o, lanes.o);
    lanes.d = fresh.select3(d, lanes.d);
    lanes.beta = fresh.select3(W3::splat(Rgb::ONE), lanes.beta);
    lanes.l = fresh.select3(W3::ZERO, lanes.l);
    lanes.depth = fresh.select_u(Wu::splat(0), lanes.depth);
    // The camera's "bounce" is delta: nothing but this path sees its first hit.
    lanes.last_from = fresh.select3(o, lanes.last_from);
    lanes.last_pdf = fresh.select(Wf::splat(0.0), lanes.last_pdf);
    lanes.last_delta = lanes.last_delta | fresh;
    lanes.last_n = fresh.select3(W3::ZERO, lanes.last_n);
}

/// Each busy lane's ray meets its surface (or its path ends).
#[inline(always)]
fn intersect(world: &World, tables: &Tables, lanes: &mut Lanes, out: &mut [Rgb], counters: &mut Counters) {
    let busy = lanes.busy;
    counters.rays += u64::from(busy.count());
    let Some(small) = &world.small else {
        for i in 0..LANES {
            if busy.get(i) {
                let ray = lanes.path(i).ray;
                let (pixel, sample) = lanes.sample_of[i];
                record::sample(pixel, sample);
                let kind = if lanes.depth.0[i] == 0 { RayKind::Camera } else { RayKind::Bounce };
                record::note(kind, lanes.depth.0[i], &ray);
                match world.intersect(&ray) {
                    Some(sp) => lanes.set_surface(i, &sp),
                    None => lanes.finish(i, out),
                }
            }
        }
        return;
    };
    let rays: [Ray; LANES] = std::array::from_fn(|i| Ray::new(lanes.o.get(i), lanes.d.get(i)));
    let hits = small.intersect(&Rays::new(&rays), &busy.bools());
    let mut scalar = [false; LANES];
    for i in 0..LANES {
        let Some(hit) = hits[i] else { continue };
        let (o, d) = (lanes.o.get(i), lanes.d.get(i));
        let at = o + d * hit.t;
        let b = hit.b;
        let (p, n) = match tables.shading[hit.prim as usize] {
            Shading::Triangle(c, n) => {
                let b0 = 1.0 - b.x - b.y;
                (c[0] * b0 + c[1] * b.x + c[2] * b.y, n)
            }
            Shading::Box(min, max) => {
                let p = at.clamp(min, max);
                let f = box_face(&crate::geometry::Aabb { min, max }, p);
                (p, box_face_normal(f))
            }
            Shading::Scalar => {
                scalar[i] = true;
                (at, Vec3::Z)
            }
        };
        lanes.p.set(i, p);
        lanes.ng.set(i, n);
        lanes.ns.set(i, n);
        lanes.uv[i] = Vec2::ZERO;
        lanes.prim[i] = hit.prim;
        lanes.tri[i] = 0;
    }
    for i in 0..LANES {
        if !busy.get(i) {
            continue;
        }
        match hits[i] {
            None => lanes.finish(i, out),
            Some(hit) if scalar[i] => {
                let ray = Ray::new(lanes.o.get(i), lanes.d.get(i));
                let sp = world.geometry.surface_point(&ray, &hit);
                lanes.set_surface(i, &sp);
            }
            Some(_) => {}
        }
    }
}

/// What a diffuse bounce needs of each lane's surface: its BSDF's frame and colour.
struct Diffuse<'g> {
    /// Lanes whose surface is plain Lambertian and whose path goes on.
    on: Wm,
    /// Shading frame, its normal on the side the path arrived from.
    s: W3,
    t: W3,
    n: W3,
    /// Geometric normal on that side.
    ng: W3,
    /// The diffuse colour (1 - kt) D.
    colour: W3,
    /// Lanes whose bounce is guided toward the targets (`CameraScatter::Guided`); the
    /// targets' cones each of them sees are in the stream's `cones`.
    guide: Wm,
    /// Of each lane, the distribution path guiding learned at its point, if any; the
    /// lanes that have one.
    learned: [Option<&'g DirTree>; LANES],
    learn: Wm,
    /// Of each lane, its place in the guide, where there is one.
    spots: [Option<Spot>; LANES],
}

/// What a lane at a surface that the scalar steps serve carries from the surface to
/// its bounce.
#[derive(Clone, Copy)]
struct General<'g> {
    hit: Hit,
    bsdf: Bsdf,
    scatter: CameraScatter<'g>,
    /// Next-event estimation's share, waiting on its shadow ray.
    light: Option<LightShare>,
}

/// Sorts the busy lanes: those at a plain Lambertian surface (where bounces are not
/// guided) gather its emission and get their frames for the batch's diffuse bounce;
/// the others take the scalar steps at their surface, lane by lane, and stay in the
/// batch. Paths at their last vertex end here.
#[inline(always)]
fn surfaces<'g>(
    world: &World,
    tables: &Tables,
    lanes: &mut Lanes,
    mode: &Mode<'g>,
    (general, cones): (&mut [Option<General<'g>>; LANES], &mut [TargetCones; LANES]),
    out: &mut [Rgb],
    counters: &mut Counters,
) -> Diffuse<'g> {
    let outside = (-lanes.d).dot(lanes.ng).ge(Wf::splat(0.0));
    let mut colour = W3::ZERO;
    let mut plain = Wm::FALSE;
    for i in 0..LANES {
        // Free lanes hold no shape (a scene may have none): they look up nothing.
        if lanes.busy.get(i) {
            let m = world.geometry.material[lanes.prim[i] as usize] as usize;
            if let Some(c) = tables.lambert[m][usize::from(!outside.get(i))] {
                plain.set(i, true);
                colour.set(i, c);
            }
        }
    }
    let others = plain.andnot(lanes.busy);
    for i in 0..LANES {
        general[i] = None;
        if others.get(i) {
            general_surface(world, lanes, i, mode, &mut general[i], out, counters);
        }
    }
    plain_surfaces(world, tables, lanes, mode, plain, colour, out);
    // `Bsdf::placed`: the frame about the shading normal of the side arrived from.
    let sign = outside.select(Wf::splat(1.0), Wf::splat(-1.0));
    let (s, t, n) = frame(lanes.ns * sign);
    let (on, ng) = (lanes.busy & plain, lanes.ng * sign);
    // `CameraScatter::new`: a Lambertian bounce is guided where a target is in view.
    let mut guide = Wm::FALSE;
    if mode.guided {
        for i in on.lanes() {
            cones[i] = world.targets.cones(lanes.p.get(i), ng.get(i));
            guide.set(i, !cones[i].is_empty());
        }
    }
    // `CameraScatter::learned`: and by path guiding where its region has learned.
    let (mut learned, mut learn, mut spots) = ([None; LANES], Wm::FALSE, [None; LANES]);
    if let Some(g) = mode.learned {
        for i in on.lanes() {
            let spot = g.spot(lanes.p.get(i), ng.get(i));
            (spots[i], learned[i]) = (Some(spot), g.at(spot));
            learn.set(i, learned[i].is_some());
        }
    }
    Diffuse { on, s, t, n, ng, colour, guide, learned, learn, spots }
}

/// `CameraScatter::mix` of the lanes `on` of `d` (learned ones), given the density
/// `rest` of the rest of their mixture (the cones' mixture or the BSDF's) toward `w`.
#[inline(always)]
fn mix_learned(on: Wm, d: &Diffuse, rest: Wf, w: W3) -> Wf {
    if !on.any() {
        return rest;
    }
    // The directions' points of the square side by side, then the lanes' trees.
    let (x, y) = to_square_lanes(w);
    let learned = pdf_lanes(&d.learned, on, x, y);
    let mut mixed = rest;
    for i in on.lanes() {
        if d.learned[i].is_some() {
            mixed.0[i] = learned_mix(learned.0[i], rest.0[i]);
        }
    }
    mixed
}

/// `CameraScatter::mix` at the guided lanes of `d`: the mixture's density of the
/// directions `w` whose Lambertian density is `pdf`.
#[inline(always)]
fn mix_guided(d: &Diffuse, cones: &[TargetCones; LANES], pdf: Wf, w: W3) -> Wf {
    let mut mixed = pdf;
    for i in d.guide.lanes() {
        mixed.0[i] = (1.0 - GUIDED_SHARE) * pdf.0[i] + cones[i].density(GUIDED_SHARE, w.get(i));
    }
    mixed
}

/// `Frame::new` of each lane's unit vector `n`: the two tangents and `n`.
#[inline(always)]
fn frame(n: W3) -> (W3, W3, W3) {
    let sign = n.z.sign();
    let a = Wf::splat(-1.0) / (sign + n.z);
    let b = n.x * n.y * a;
    let s = W3 { x: Wf::splat(1.0) + sign * n.x * n.x * a, y: sign * b, z: -sign * n.x };
    let t = W3 { x: b, y: sign + n.y * n.y * a, z: -n.y };
    (s, t, n)
}

/// `CameraPath::bounce` up to its bounce, for lane `i`: emission, the depositories'
/// caustics, next-event estimation but for its shadow ray, into `general` (left None
/// when the path ends here).
#[inline(always)]
fn general_surface<'g>(
    world: &World,
    lanes: &mut Lanes,
    i: usize,
    mode: &Mode<'g>,
    general: &mut Option<General<'g>>,
    out: &mut [Rgb],
    counters: &mut Counters,
) {
    let hit = Hit { sp: lanes.surface(i), wo: -lanes.d.get(i) };
    let path = lanes.path(i);
    let mut l = lanes.l.get(i);
    if !(mode.caustics.is_some() && lanes.chain[i].active) {
        let e = walk::emitted(world, &path, &hit);
        if lanes.recorder.is_some() {
            lanes.trails[i].found_emission(world, &path, &hit, e);
        }
        l += e;
    }
    let bsdf = (path.depth < world.path.max_depth).then(|| walk::bsdf_at(world, &hit));
    let Some(bsdf) = bsdf.filter(|b| !b.is_black()) else {
        lanes.l.set(i, l);
        lanes.finish(i, out);
        return;
    };
    let scatter = CameraScatter::new(&world.targets, &hit.sp, &bsdf, hit.wo, mode.guided).learned(
        mode.learned,
        &hit.sp,
        &bsdf,
        hit.wo,
    );
    let mut light = None;
    if !bsdf.is_delta_only() {
        if let Some(deps) = mode.caustics {
            l += deps.reflected(&world.geometry, path.beta, &hit.sp, &bsdf, hit.wo);
        }
        record::sample(lanes.sample_of[i].0, lanes.sample_of[i].1);
        let mut rng = lanes.rng.lane(i);
        light = walk::light_share(world, &path, &hit, &bsdf, &scatter, &mut rng);
        lanes.rng.set_lane(i, &rng);
        counters.rays += u64::from(light.is_some());
    }
    lanes.l.set(i, l);
    *general = Some(General { hit, bsdf, scatter, light });
}

/// The plain Lambertian lanes of `plain` (colour `colour`): their emission (unless it
/// is a caustic the depositories hold), the depositories' caustics, and the end of the
/// paths at their last vertex.
#[inline(always)]
fn plain_surfaces(
    world: &World,
    tables: &Tables,
    lanes: &mut Lanes,
    mode: &Mode,
    plain: Wm,
    colour: W3,
    out: &mut [Rgb],
) {
    // Emission is rare: its lanes are sorted out side by side, then served one by one.
    let front = (-lanes.d).dot(lanes.ng).gt(Wf::splat(0.0));
    let caustic_light = mode.caustics.is_some();
    let mut emits = Wm::FALSE;
    for i in 0..LANES {
        let e = plain.get(i) && front.get(i) && tables.emitter[lanes.prim[i] as usize];
        emits.set(i, e && !(caustic_light && lanes.chain[i].active));
    }
    let last = plain & !lanes.depth.lt(Wu::splat(world.path.max_depth));
    for i in emits.lanes() {
        let hit = Hit { sp: lanes.surface(i), wo: -lanes.d.get(i) };
        let path = lanes.path(i);
        let e = walk::emitted(world, &path, &hit);
        if lanes.recorder.is_some() {
            lanes.trails[i].found_emission(world, &path, &hit, e);
        }
        lanes.l.set(i, lanes.l.get(i) + e);
    }
    if let Some(deps) = mode.caustics {
        // Every lane's texel first, then their flux: the lanes' cache misses overlap.
        let on = last.andnot(plain);
        let mut texels = [Texel::Empty; LANES];
        for i in on.lanes() {
            texels[i] = deps.texel_of(&world.geometry, &lanes.surface(i), -lanes.d.get(i));
        }
        for i in on.lanes() {
            let e = deps.irradiance_of(texels[i]);
            let r = Depositories::reflected_of(lanes.beta.get(i), colour.get(i), e);
            lanes.l.set(i, lanes.l.get(i) + r);
        }
    }
    if last.any() {
        lanes.finish_all(last, out);
    }
}

/// A light point chosen for each lane of `on` (see `Lights::sample`): the direction,
/// distance, radiance and solid-angle density toward it, and the point itself.
struct LightPoints {
    found: Wm,
    wi: W3,
    radiance: W3,
    pdf: Wf,
    /// The point and its geometric normal.
    q: W3,
    qn: W3,
}

impl LightPoints {
    /// Lane `i` takes the light point `ls` that the scalar code sampled.
    #[inline(always)]
    fn set(&mut self, i: usize, ls: &LightSample) {
        self.found.set(i, true);
        self.wi.set(i, ls.wi);
        self.radiance.set(i, ls.radiance);
        self.pdf.0[i] = ls.pdf;
        self.q.set(i, ls.point.p);
        self.qn.set(i, ls.point.ng);
    }
}

/// `Lights::sample` for each lane of `on`: triangle lights side by side, other lights
/// lane by lane.
#[inline(always)]
fn sample_lights(world: &World, tables: &Tables, lanes: &mut Lanes, on: Wm) -> LightPoints {
    let u_light = lanes.rng.uniform(on);
    let (ux, uy) = lanes.rng.uniform2(on);
    let mut lp = LightPoints {
        found: Wm::FALSE,
        wi: W3::ZERO,
        radiance: W3::ZERO,
        pdf: Wf::splat(0.0),
        q: W3::ZERO,
        qn: W3::ZERO,
    };
    // The chosen triangles gathered into lanes; other lights sampled by the scalar code.
    let mut ch = Chosen::none();
    match &tables.choice {
        // The light of each lane (`Distribution1D::sample`: the first whose cumulative
        // weight exceeds u times the total), side by side when the lights are few, and
        // each light's triangle selected into the lanes that chose it.
        Some((cdf, n, total, pmf)) => {
            let x = u_light.to_f64() * Wd::splat(*total);
            let mut k = Wu::splat(0);
            for c in &cdf[..*n] {
                k = k + Wd::splat(*c).le(x).select_u(Wu::splat(1), Wu::splat(0));
            }
            let k = k.min(Wu::splat(*n as u32 - 1));
            for j in 0..*n {
                let chose = on & k.eq(Wu::splat(j as u32));
                if !chose.any() {
                    continue;
                }
                ch.pick = chose.select(Wf::splat(pmf[j]), ch.pick);
                match tables.lights[j] {
                    Some(t) => ch.take_all(chose, &t),
                    None => sample_other_lights(world, lanes, chose, (j, pmf[j]), (ux, uy), &mut lp),
                }
            }
        }
        None if world.lights.uses_tree() => {
            tree_light_points(world, tables, lanes, on, (u_light, ux, uy), &mut lp)
        }
        None => {
            let mut light = [usize::MAX; LANES];
            for i in 0..LANES {
                if !on.get(i) {
                    continue;
                }
                if let Some((k, pk)) = world.lights.choose(u_light.0[i]) {
                    (light[i], ch.pick.0[i]) = (k, pk);
                }
            }
            for i in 0..LANES {
                if light[i] == usize::MAX {
                    continue;
                }
                match tables.lights[light[i]] {
                    Some(t) => ch.take(i, &t),
                    None => {
                        let u = Vec2::new(ux.0[i], uy.0[i]);
                        let (li, pick) = (light[i], ch.pick.0[i]);
                        if let Some(ls) =
                            world.lights.sample_light(&world.geometry, li, pick, lanes.p.get(i), u)
                        {
                            lp.set(i, &ls);
                        }
                    }
                }
            }
        }
    }
    ch.points(lanes, ux, uy, &mut lp);
    lp
}

/// The lights chosen at the lanes, side by side: the triangles at the lanes of
/// `triangle` (corners, normal, area), the spheres at those of `sphere` (centre,
/// radius), the emission of both, and the probability of the choice (of every lane).
struct Chosen {
    triangle: Wm,
    corners: [W3; 3],
    normal: W3,
    area: Wf,
    sphere: Wm,
    center: W3,
    radius: Wf,
    emission: W3,
    pick: Wf,
}

impl Chosen {
    /// No lane's light yet.
    #[inline(always)]
    fn none() -> Chosen {
        Chosen {
            triangle: Wm::FALSE,
            corners: [W3::ZERO; 3],
            normal: W3::ZERO,
            area: Wf::splat(1.0),
            sphere: Wm::FALSE,
            center: W3::ZERO,
            radius: Wf::splat(1.0),
            emission: W3::ZERO,
            pick: Wf::splat(0.0),
        }
    }

    /// Lane `i` chose emitter `t` (its probability set apart).
    #[inline(always)]
    fn take(&mut self, i: usize, t: &LaneEmitter) {
        match *t {
            LaneEmitter::Triangle(corners, normal, emission, area) => {
                self.triangle.set(i, true);
                for c in 0..3 {
                    self.corners[c].set(i, corners[c]);
                }
                self.normal.set(i, normal);
                self.emission.set(i, emission);
                self.area.0[i] = area;
            }
            LaneEmitter::Sphere(center, radius, emission) => {
                self.sphere.set(i, true);
                self.center.set(i, center);
                self.radius.0[i] = radius;
                self.emission.set(i, emission);
            }
        }
    }

    /// The lanes of `chose` chose emitter `t`.
    #[inline(always)]
    fn take_all(&mut self, chose: Wm, t: &LaneEmitter) {
        match *t {
            LaneEmitter::Triangle(corners, normal, emission, area) => {
                self.triangle = self.triangle | chose;
                for c in 0..3 {
                    self.corners[c] = chose.select3(W3::splat(corners[c]), self.corners[c]);
                }
                self.normal = chose.select3(W3::splat(normal), self.normal);
                self.emission = chose.select3(W3::splat(emission), self.emission);
                self.area = chose.select(Wf::splat(area), self.area);
            }
            LaneEmitter::Sphere(center, radius, emission) => {
                self.sphere = self.sphere | chose;
                self.center = chose.select3(W3::splat(center), self.center);
                self.radius = chose.select(Wf::splat(radius), self.radius);
                self.emission = chose.select3(W3::splat(emission), self.emission);
            }
        }
    }

    /// The chosen lights' points, into `lp`.
    #[inline(always)]
    fn points(&self, lanes: &Lanes, ux: Wf, uy: Wf, lp: &mut LightPoints) {
        if self.triangle.any() {
            triangle_light_points(lanes, self, ux, uy, lp);
        }
        if self.sphere.any() {
            sphere_light_points(lanes, self, ux, uy, lp);
        }
    }
}

/// A point on each chosen sphere (`Lights::sample` of a sphere light: uniform in the
/// cone it subtends, where the ray that direction takes meets it), into `lp`.
#[inline(always)]
fn sphere_light_points(lanes: &Lanes, ch: &Chosen, ux: Wf, uy: Wf, lp: &mut LightPoints) {
    let (one, zero) = (Wf::splat(1.0), Wf::splat(0.0));
    let (p, c, r) = (lanes.p, ch.center, ch.radius);
    // `sphere_cone`: from inside nothing is sampled.
    let to_c = c - p;
    let d2 = to_c.length_squared();
    let outside = d2.gt(r * r * Wf::splat(1.0001));
    let sin2 = r * r / d2;
    let cos_max = (one - sin2).max(zero).sqrt();
    let one_minus = sin2 / (one + cos_max);
    let axis = to_c / to_c.length();
    // `uniform_cone` in `Frame::new(axis)`.
    let cos_t = one - ux * one_minus;
    let sin_t = (one - cos_t * cos_t).max(zero).sqrt();
    let (sin_phi, cos_phi) = sin_cos_turn(uy);
    let wi = frame_to_world(axis, W3 { x: sin_t * cos_phi, y: sin_t * sin_phi, z: cos_t });
    // `intersect_sphere` along wi, or the closest approach where rounding misses it.
    let f = p - c;
    let b = f.dot(wi);
    let cc = f.length_squared() - r * r;
    let l = f - wi * b;
    let disc = r * r - l.length_squared();
    let q = -(b + disc.sqrt().copysign(b));
    let q_zero = q.eq(zero);
    let (t0, t1) = (q_zero.select(zero, cc / q), q_zero.select(zero, q));
    let ordered = t0.le(t1);
    let (near, far) = (ordered.select(t0, t1), ordered.select(t1, t0));
    let inf = Wf::splat(f32::INFINITY);
    let near_ok = near.gt(zero) & near.lt(inf);
    let far_ok = far.gt(zero) & far.lt(inf);
    let hit = disc.lt(zero).andnot(near_ok | far_ok);
    let t = hit.select(near_ok.select(near, far), (c - p).dot(wi));
    // The point's normal (`normalize_or(-axis)`), the point, and the light sample.
    let m = p + wi * t - c;
    let rcp = one / m.length();
    let unit = rcp.is_finite() & rcp.gt(zero);
    let n = unit.select3(m * rcp, -axis);
    let qp = c + n * r;
    let w = qp - p;
    let dist = w.length();
    let pdf = ch.pick / (Wf::splat(2.0 * PI) * one_minus);
    let ok = ch.sphere & outside;
    lp.found = lp.found | ok;
    lp.wi = ok.select3(w / dist, lp.wi);
    lp.radiance = ok.select3(ch.emission, lp.radiance);
    lp.pdf = ok.select(pdf, lp.pdf);
    lp.q = ok.select3(qp, lp.q);
    lp.qn = ok.select3(n, lp.qn);
}

/// `Frame::new(n).to_world(v)` of each lane (Duff et al.'s basis).
#[inline(always)]
fn frame_to_world(n: W3, v: W3) -> W3 {
    let one = Wf::splat(1.0);
    let sign = n.z.sign();
    let a = -one / (sign + n.z);
    let b = n.x * n.y * a;
    let s = W3 { x: one + sign * n.x * n.x * a, y: sign * b, z: -sign * n.x };
    let t = W3 { x: b, y: sign + n.y * n.y * a, z: -n.y };
    s * v.x + t * v.y + n * v.z
}

/// `sin_cos_turn` of each lane.
#[inline(always)]
fn sin_cos_turn(u: Wf) -> (Wf, Wf) {
    let x = Wf::splat(4.0) * u;
    let q = (x + Wf::splat(0.5)).floor();
    let (s, c) = sin_cos_quarter((x - q) * Wf::splat(FRAC_PI_2));
    let quadrant = q.to_i32_bits() & Wu::splat(3);
    let (odd, high) =
        ((quadrant & Wu::splat(1)).eq(Wu::splat(1)), quadrant.eq(Wu::splat(2)) | quadrant.eq(Wu::splat(3)));
    // Quadrants 0..3: (s, c), (c, -s), (-s, -c), (-c, s).
    let (sin, cos) = (odd.select(c, s), odd.select(-s, c));
    (high.select(-sin, sin), high.select(-cos, cos))
}

/// A point on each chosen triangle (`Lights::sample` of a triangle light), into `lp`.
#[inline(always)]
fn triangle_light_points(lanes: &Lanes, ch: &Chosen, ux: Wf, uy: Wf, lp: &mut LightPoints) {
    // `Geometry::sample_area` of a triangle: uniform barycentrics by the square root.
    let one = Wf::splat(1.0);
    let su = ux.sqrt();
    let (bx, by) = (su * (one - uy), su * uy);
    let b0 = one - bx - by;
    let [c0, c1, c2] = ch.corners;
    let q = c0 * b0 + c1 * bx + c2 * by;
    let w = q - lanes.p;
    let dist2 = w.length_squared();
    let dist = dist2.sqrt();
    let wi = w / dist;
    let cos_l = -wi.dot(ch.normal);
    let pdf = ch.pick * dist2 / (cos_l * ch.area);
    let ok = ch.triangle & dist.ne(Wf::splat(0.0)) & cos_l.gt(Wf::splat(0.0));
    lp.found = lp.found | ok;
    lp.wi = ok.select3(wi, lp.wi);
    lp.radiance = ok.select3(ch.emission, lp.radiance);
    lp.pdf = ok.select(pdf, lp.pdf);
    lp.q = ok.select3(q, lp.q);
    lp.qn = ok.select3(ch.normal, lp.qn);
}

/// `Lights::sample` by the scalar code at the lanes of `on`, which chose light `li`
/// with probability `pick`: lights the batch does not sample itself.
#[inline(always)]
fn sample_other_lights(
    world: &World,
    lanes: &Lanes,
    on: Wm,
    (li, pick): (usize, f32),
    (ux, uy): (Wf, Wf),
    lp: &mut LightPoints,
) {
    for i in on.lanes() {
        let u = Vec2::new(ux.0[i], uy.0[i]);
        if let Some(ls) = world.lights.sample_light(&world.geometry, li, pick, lanes.p.get(i), u) {
            lp.set(i, &ls);
        }
    }
}

/// `Lights::sample` by the light tree at the lanes of `on`: the lanes go down the
/// tree side by side, then each samples its emitter.
#[inline(always)]
fn tree_light_points(
    world: &World,
    tables: &Tables,
    lanes: &Lanes,
    on: Wm,
    (u_light, ux, uy): (Wf, Wf, Wf),
    lp: &mut LightPoints,
) {
    let Some(choice) = world.lights.choose_lanes(&lanes.p, &lanes.ng, u_light, on, tables.gather) else {
        return;
    };
    let mut ch = Chosen::none();
    ch.pick = choice.pmf;
    for i in choice.found.lanes() {
        let e = choice.emitter.0[i] as usize;
        match tables.tree_emitters[e] {
            Some(t) => ch.take(i, &t),
            None => {
                let u = Vec2::new(ux.0[i], uy.0[i]);
                if let Some(ls) =
                    world.lights.sample_chosen(&world.geometry, e, choice.pmf.0[i], lanes.p.get(i), u)
                {
                    lp.set(i, &ls);
                }
            }
        }
    }
    ch.points(lanes, ux, uy, lp);
}

/// The diffuse lanes' light points, their BSDF toward them, and the shadow rays.
struct DiffuseLight {
    lp: LightPoints,
    f: W3,
    /// Lanes whose light point adds something if visible.
    lit: Wm,
    /// The shadow rays: origins, unit directions and lengths.
    shadow_o: W3,
    shadow_d: W3,
    shadow_t: Wf,
    /// Lanes whose shadow ray is traced.
    tested: Wm,
}

/// `Lights::sample` at every diffuse lane, the Lambertian BSDF toward the light, and the
/// shadow ray between the two points (`World::shadow_ray`), side by side.
#[inline(always)]
fn diffuse_light(world: &World, tables: &Tables, lanes: &mut Lanes, d: &Diffuse) -> DiffuseLight {
    let lp = sample_lights(world, tables, lanes, d.on);
    let zero = Wf::splat(0.0);
    let w = lp.wi;
    let reflect = w.dot(d.ng).gt(zero) & w.dot(d.n).gt(zero);
    let f = reflect.select3(d.colour * Wf::splat(FRAC_1_PI), W3::ZERO);
    let black = f.x.eq(zero) & f.y.eq(zero) & f.z.eq(zero);
    let lit = black.andnot(d.on & lp.found);
    let dir = lp.q - lanes.p;
    let o = offset_origin(lanes.p, lanes.ng, dir);
    let t = offset_origin(lp.q, lp.qn, -dir);
    let seg = t - o;
    let len = seg.length();
    let shadow_d = seg / len;
    let shadow_t = len * Wf::splat(1.0 - 1e-5);
    let tested = lit & len.gt(zero);
    DiffuseLight { lp, f, lit, shadow_o: o, shadow_d, shadow_t, tested }
}

/// Next-event estimation at every diffuse lane (weighted against the bounce's cosine
/// sampling), and the shadow rays of the other lanes' light points: all traced side by
/// side.
#[inline(always)]
fn direct_light(
    world: &World,
    tables: &Tables,
    lanes: &mut Lanes,
    (d, cones): (&Diffuse, &[TargetCones; LANES]),
    general: &[Option<General>; LANES],
    counters: &mut Counters,
) {
    // No closures here: one left out of line runs without the build's target features.
    let diffuse = if d.on.any() { Some(diffuse_light(world, tables, lanes, d)) } else { None };
    let mut shadow = [Ray::new(Vec3::ZERO, Vec3::Z); LANES];
    let mut tested = Wm::FALSE;
    if let Some(dl) = &diffuse {
        counters.rays += u64::from(dl.lit.count());
        tested = dl.tested;
        for i in tested.lanes() {
            shadow[i] = Ray { o: dl.shadow_o.get(i), d: dl.shadow_d.get(i), t_max: dl.shadow_t.0[i] };
        }
    }
    let mut waiting = Wm::FALSE;
    for i in 0..LANES {
        if let Some(General { light: Some(LightShare { shadow: Some(ray), .. }), .. }) = &general[i] {
            waiting.set(i, true);
            shadow[i] = *ray;
        }
    }
    tested = tested | waiting;
    let blocked = match &world.small {
        Some(small) => Wm::from_bools(&small.occluded(&Rays::new(&shadow), &tested.bools())),
        None => {
            let mut blocked = Wm::FALSE;
            for i in tested.lanes() {
                record::sample(lanes.sample_of[i].0, lanes.sample_of[i].1);
                record::note(RayKind::Shadow, lanes.depth.0[i], &shadow[i]);
                blocked.set(i, world.blocked(&shadow[i]));
            }
            blocked
        }
    };
    if let Some(DiffuseLight { lp, f, lit, .. }) = &diffuse {
        let w = lp.wi;
        let (cos, _, bsdf_pdf) = lambert_toward(d, w);
        let add = blocked.andnot(*lit);
        // The learned densities only where the light arrives: a blocked lane's weight
        // is not used, and in rooms that guiding serves most lanes are blocked.
        let weight =
            power_heuristic(lp.pdf, mix_learned(d.learn & add, d, mix_guided(d, cones, bsdf_pdf, w), w));
        let c = lanes.beta * *f * lp.radiance * (cos.abs() * weight / lp.pdf);
        lanes.l = add.select3(lanes.l + c, lanes.l);
    }
    for i in 0..LANES {
        if let Some(General { light: Some(share), .. }) = &general[i]
            && !(waiting.get(i) && blocked.get(i))
        {
            lanes.l.set(i, lanes.l.get(i) + share.value);
        }
    }
}

/// `power_heuristic` of each lane.
#[inline(always)]
fn power_heuristic(a: Wf, b: Wf) -> Wf {
    let (a2, b2) = (a * a, b * b);
    let sum = a2 + b2;
    let w = sum.eq(Wf::splat(0.0)).select(Wf::splat(0.0), a2 / sum);
    a.is_infinite().select(Wf::splat(1.0), w)
}

/// `offset_origin` of each lane.
#[inline(always)]
fn offset_origin(p: W3, ng: W3, dir: W3) -> W3 {
    let eps = Wf::splat(2e-5) * (Wf::splat(1.0) + p.abs().max_element());
    let (up, down) = (p + ng * eps, p - ng * eps);
    ng.dot(dir).ge(Wf::splat(0.0)).select3(up, down)
}

/// `sin_cos_quarter` of each lane.
#[inline(always)]
fn sin_cos_quarter(x: Wf) -> (Wf, Wf) {
    let z = x * x;
    let sin = x + x
        * z
        * ((Wf::splat(-1.951_529_6e-4) * z + Wf::splat(8.332_161e-3)) * z - Wf::splat(1.666_665_5e-1));
    let cos = Wf::splat(1.0) - Wf::splat(0.5) * z
        + z * z
            * ((Wf::splat(2.443_315_7e-5) * z - Wf::splat(1.388_731_6e-3)) * z + Wf::splat(4.166_664_6e-2));
    (sin, cos)
}

/// `concentric_disk` of each lane, its branches as selections.
#[inline(always)]
fn concentric_disk(ux: Wf, uy: Wf) -> (Wf, Wf) {
    let (two, one, zero) = (Wf::splat(2.0), Wf::splat(1.0), Wf::splat(0.0));
    let (ox, oy) = (two * ux - one, two * uy - one);
    let wide = ox.abs().gt(oy.abs());
    let ratio = wide.select(oy, ox) / wide.select(ox, oy);
    let scale = wide.select(ox, oy);
    let (sin, cos) = sin_cos_quarter(Wf::splat(FRAC_PI_4) * ratio);
    let (x, y) = (scale * wide.select(cos, sin), scale * wide.select(sin, cos));
    let centre = ox.eq(zero) & oy.eq(zero);
    (centre.select(zero, x), centre.select(zero, y))
}

/// Every lane bounces: the diffuse ones side by side, the others lane by lane.
#[inline(always)]
fn bounce(
    world: &World,
    lanes: &mut Lanes,
    (d, cones): (&Diffuse, &[TargetCones; LANES]),
    general: &[Option<General>; LANES],
    out: &mut [Rgb],
) {
    if d.on.any() {
        diffuse_bounce(world, lanes, d, cones, out);
    }
    for i in 0..LANES {
        if let Some(g) = &general[i] {
            general_bounce(world, lanes, i, g, out);
        }
    }
}

/// The diffuse lanes bounce: a cosine-distributed direction (`cosine_hemisphere`), the
/// throughput, roulette and the next ray.
#[inline(always)]
fn diffuse_bounce(
    world: &World,
    lanes: &mut Lanes,
    d: &Diffuse,
    cones: &[TargetCones; LANES],
    out: &mut [Rgb],
) {
    let (one, zero) = (Wf::splat(1.0), Wf::splat(0.0));
    // An unguided Lambertian bounce has no lobe to choose: its number is skipped.
    let chooses = d.guide | d.learn;
    let u_lobe = match chooses.any() {
        true => lanes.rng.uniform(d.on & chooses),
        false => Wf::splat(1.0),
    };
    lanes.rng.skip(chooses.andnot(d.on));
    let (ux, uy) = lanes.rng.uniform2(d.on);
    // Learned lanes leave the learned share of the numbers to their distribution, and
    // choose with the rest as the others do.
    let u_rest = match d.learn.any() {
        true => {
            let share = Wf::splat(LEARNED_SHARE);
            let rest = ((u_lobe - share) / (Wf::splat(1.0) - share)).min(Wf::splat(ONE_MINUS_EPS));
            d.learn.select(rest, u_lobe)
        }
        false => u_lobe,
    };
    let (lx, ly) = concentric_disk(ux, uy);
    let lz = (one - (lx * lx + ly * ly)).max(zero).sqrt();
    let mut w = d.s * lx + d.t * ly + d.n * lz;
    let mut pdf = lz * Wf::splat(FRAC_1_PI);
    // As `sample_lambert` refuses it: `<=`, so that a NaN passes as it does there.
    let mut ok = (w.dot(d.ng).le(zero) | pdf.le(zero)).andnot(d.on);
    if d.guide.any() {
        (w, pdf, ok) = guided_bounce(d, cones, u_rest, (ux, uy), (w, pdf, ok));
    }
    if d.learn.any() {
        (w, pdf, ok) = learned_bounce(d, cones, u_lobe, (ux, uy), (w, pdf, ok));
    }
    let f = d.colour * Wf::splat(FRAC_1_PI);
    let beta = lanes.beta * (f * (w.dot(lanes.ns).abs() / pdf));
    lanes.beta = ok.select3(beta, lanes.beta);
    lanes.depth = ok.select_u(lanes.depth + Wu::splat(1), lanes.depth);
    lanes.last_from = ok.select3(lanes.p, lanes.last_from);
    lanes.last_pdf = ok.select(pdf, lanes.last_pdf);
    lanes.last_delta = ok.andnot(lanes.last_delta);
    lanes.last_n = ok.select3(lanes.ng, lanes.last_n);
    // Russian roulette (`PathSettings::survives`).
    let rr = world.path.russian_roulette;
    let mut go = ok;
    let mut beta = lanes.beta;
    if rr > 0.0 {
        let u = lanes.rng.uniform(ok);
        go = u.lt(Wf::splat(rr)).andnot(go);
        beta = beta / Wf::splat(1.0 - rr);
    }
    go = go & beta.max_element().gt(zero) & beta.is_finite();
    lanes.beta = go.select3(beta, lanes.beta);
    if lanes.recorder.is_some() {
        // `Trail::bounced` after `scatter_onward`, whether the path goes on or not.
        for i in ok.lanes() {
            if let Some(spot) = d.spots[i] {
                lanes.trails[i].bounced(
                    spot,
                    lanes.ns.get(i),
                    w.get(i),
                    pdf.0[i],
                    lanes.beta.get(i),
                    lanes.l.get(i),
                );
            }
        }
    }
    lanes.o = go.select3(offset_origin(lanes.p, lanes.ng, w), lanes.o);
    lanes.d = go.select3(w, lanes.d);
    // A diffuse scattering breaks a chain of delta ones.
    for i in d.on.lanes() {
        lanes.chain[i] = lanes.chain[i].after(false, false);
    }
    lanes.finish_all(go.andnot(d.on), out);
}

/// `CameraScatter::sample` at the learned lanes of `d`, given the direction, density and
/// success `(w, pdf, ok)` of the rest of their mixture: the learned share of them
/// (`u_lobe` below [`LEARNED_SHARE`]) take a direction from their distribution
/// instead, and every one's density is the whole mixture's.
#[inline(always)]
fn learned_bounce(
    d: &Diffuse,
    cones: &[TargetCones; LANES],
    u_lobe: Wf,
    (ux, uy): (Wf, Wf),
    (w, pdf, ok): (W3, Wf, Wm),
) -> (W3, Wf, Wm) {
    let zero = Wf::splat(0.0);
    let drawn = d.learn & u_lobe.lt(Wf::splat(LEARNED_SHARE));
    let (drawn_w, learned_pdf) = sample_lanes(&d.learned, drawn, ux, uy);
    let w = drawn.select3(drawn_w, w);
    // The Lambertian BSDF's value and density toward them, and the cones' mixture.
    let (_, seen, bsdf_pdf) = lambert_toward(d, w);
    let rest = mix_guided(d, cones, bsdf_pdf, w);
    // The drawn lanes' learned density is their cell's; the others' is looked up.
    let mut pdf = mix_learned(drawn.andnot(d.learn), d, pdf, w);
    for i in drawn.lanes() {
        pdf.0[i] = learned_mix(learned_pdf.0[i], rest.0[i]);
    }
    // A learned direction is refused where the BSDF is black or the density is not
    // positive, as `sample_learned` refuses it.
    (w, pdf, drawn.select_m(seen & pdf.gt(zero), ok))
}

/// The Lambertian BSDF of `d` toward directions `w`: the cosine to the shading normal,
/// where the BSDF is not black (`eval` and `pdf` agree on where they are zero: above
/// the geometric and the shading side), and the density there (`cos / pi`, else 0).
#[inline(always)]
fn lambert_toward(d: &Diffuse, w: W3) -> (Wf, Wm, Wf) {
    let zero = Wf::splat(0.0);
    let cos = w.dot(d.n);
    let seen = w.dot(d.ng).gt(zero) & cos.gt(zero);
    (cos, seen, seen.select(cos * Wf::splat(FRAC_1_PI), zero))
}

/// `CameraScatter::sample` at the guided lanes of `d` (whose cones are `cones`), given
/// the cosine-distributed directions `w` (density `pdf`, made where `ok`) of every
/// lane: a share of them go into the targets' cones instead, and every guided direction
/// takes the mixture's density (`sample_guided`).
#[inline(always)]
fn guided_bounce(
    d: &Diffuse,
    cones: &[TargetCones; LANES],
    u_lobe: Wf,
    (ux, uy): (Wf, Wf),
    (w, pdf, ok): (W3, Wf, Wm),
) -> (W3, Wf, Wm) {
    let zero = Wf::splat(0.0);
    let coned = d.guide & u_lobe.lt(Wf::splat(GUIDED_SHARE));
    let mut toward = w;
    for i in coned.lanes() {
        toward.set(i, cones[i].sample(Vec2::new(ux.0[i], uy.0[i])));
    }
    // The Lambertian BSDF's value and density toward the cones' directions.
    let (_, seen, cone_pdf) = lambert_toward(d, toward);
    let w = coned.select3(toward, w);
    let pdf = mix_guided(d, cones, coned.select(cone_pdf, pdf), w);
    // A cone's direction is refused where the BSDF is black or the density is not
    // positive (`!(pdf > 0)`, so that a NaN is refused as there).
    let cone_ok = seen & pdf.gt(zero);
    (w, pdf, coned.select_m(cone_ok, ok))
}

/// `CameraPath::bounce` from its bounce on, for lane `i` at the surface of `g`: a
/// direction by its sampling, the throughput, roulette and the next ray.
#[inline(always)]
fn general_bounce(world: &World, lanes: &mut Lanes, i: usize, g: &General, out: &mut [Rgb]) {
    let mut rng = lanes.rng.lane(i);
    let mut path = lanes.path(i);
    let go = match walk::sample_direction(&path, &g.hit, &g.bsdf, &g.scatter, &mut rng) {
        Some(s) => {
            lanes.chain[i] = lanes.chain[i].after(s.delta, path.last.delta);
            let go = walk::scatter_onward(world, &mut path, &g.hit, &s, &mut rng);
            if let Some(guide) = lanes.recorder
                && !s.delta
            {
                let spot = guide.spot(g.hit.sp.p, side_normal(g.hit.sp.ng, g.hit.wo));
                lanes.trails[i].bounced(spot, g.hit.sp.ns, s.wi, s.pdf, path.beta, lanes.l.get(i));
            }
            go
        }
        None => false,
    };
    lanes.rng.set_lane(i, &rng);
    if go {
        lanes.set_path(i, &path);
    } else {
        lanes.finish(i, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::SampleContext;
    use crate::sampler::{PixelSeeds, Sampler};

    /// A scene without shapes (or lights) is traced too: every ray misses.
    #[test]
    fn scenes_without_shapes_are_black() {
        let text = "#resolution 8 6\n#camera 0 0 3.9  0 0 -1  0 1 0  0.34\n";
        let scene = crate::scene::parse(text, std::path::Path::new(".")).expect("a valid scene");
        let file = crate::scene::SceneFile { path: "t.ray".into(), source: text.into(), scene };
        let loaded = crate::world::LoadedScene { file, assets: Default::default() };
        let world =
            World::new(&loaded, 8, 6, crate::world::PathSettings { max_depth: 4, russian_roulette: 0.1 });
        let seeds = PixelSeeds::new(1, 0);
        let samples: Vec<CameraSample> = (0..40)
            .map(|s| CameraSample { x: s as u32 % 8, y: 0, cell: 0, index: s, seeds: &seeds })
            .collect();
        let mut out = vec![Rgb::ONE; samples.len()];
        trace_stream(&world, &samples, &mut out, &mut Counters::default(), None, (None, false));
        assert!(out.iter().all(|v| *v == Rgb::ZERO));
    }

    /// A room whose light also reflects diffusely, seen in a mirror: plain Lambertian
    /// lanes that reach an emitter after a delta chain (a caustic the depositories hold).
    fn reflecting_light() -> World {
        let text = "#resolution 24 18\n#camera 0 0 3.9  0 0 -1  0 1 0  0.6\n\
            #material 0.7 0.7 0.7 0 0 0 0  0 0 0  0.7 0.7 0.7 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n\
            #material 0.5 0.5 0.5 0 0 0 0  4 4 4  0.5 0.5 0.5 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n\
            #material 0 0 0 0.95 0.95 0.95 100000  0 0 0  0 0 0 0.95 0.95 0.95 100000  0 0 0 0 0 0 0  0 1 -1\n\
            #vertex -2 -1 -2  0 1 0  0 0\n#vertex 2 -1 -2  0 1 0  0 0\n\
            #vertex 2 -1 2  0 1 0  0 0\n#vertex -2 -1 2  0 1 0  0 0\n\
            #vertex -1 1.2 -1  0 -1 0  0 0\n#vertex 1 1.2 -1  0 -1 0  0 0\n\
            #vertex 1 1.2 1  0 -1 0  0 0\n#vertex -1 1.2 1  0 -1 0  0 0\n\
            #shape_triangle 0 0 2 1 0\n#shape_triangle 0 0 3 2 0\n\
            #shape_trianglelight 1 4 5 6 0\n#shape_trianglelight 1 4 6 7 0\n\
            #shape_sphere 2 0.5 -0.5 0 0.5\n#shape_sphere 0 -0.6 -0.6 0.4 0.4\n";
        let scene = crate::scene::parse(text, std::path::Path::new(".")).expect("a valid scene");
        let file = crate::scene::SceneFile { path: "t.ray".into(), source: text.into(), scene };
        let loaded = crate::world::LoadedScene { file, assets: Default::default() };
        World::new(&loaded, 24, 18, crate::world::PathSettings { max_depth: 8, russian_roulette: 0.0 })
    }

    /// Depositories over `world` holding made-up flux on every shape's texels.
    fn made_up_depositories(world: &World) -> Depositories {
        let layout = crate::integrator::depository::Layout::new(&world.geometry, 16, 16);
        let mut flux = crate::integrator::depository::FluxMap::default();
        for prim in 0..world.geometry.prims.len() as u32 {
            for texel in 0..256 {
                let f = (prim * 256 + texel) as f32 * 1e-3;
                for outside in [true, false] {
                    crate::integrator::depository::add_flux(
                        &mut flux,
                        crate::integrator::depository::key(prim, outside, texel),
                        Rgb::new(f, 0.5 * f, 2.0),
                    );
                }
            }
        }
        Depositories::of_flux(layout, flux, 100)
    }

    type Stream = fn(&World, &[CameraSample], &mut [Rgb], &mut Counters, &Mode);

    /// The batch's builds this processor runs, and the baseline.
    fn widths() -> Vec<(&'static str, Stream)> {
        let mut widths: Vec<(&str, Stream)> =
            vec![("baseline", |w, s, o, c, d| stream(w, s, o, c, d, Gather::Lanes))];
        #[cfg(target_arch = "x86_64")]
        {
            if crate::geometry::Isa::Avx2.is_available() {
                // SAFETY: the processor has AVX2 and FMA.
                widths.push(("avx2", |w, s, o, c, d| unsafe { stream_avx2(w, s, o, c, d) }));
            }
            if crate::geometry::Isa::Avx512.is_available() {
                // SAFETY: the processor has these AVX-512 subsets.
                widths.push(("avx512", |w, s, o, c, d| unsafe { stream_avx512(w, s, o, c, d) }));
            }
        }
        widths
    }

    /// Whether bounces are guided toward targets without depositories.
    fn caustics_free(world: &World) -> bool {
        !world.targets.is_empty()
    }

    /// A guide that has learned from two passes of `samples` of `world`, traced one by
    /// one (`stream` None) or by the batch build `stream`.
    fn trained_guide(
        world: &World,
        samples: &[CameraSample],
        stream: Option<Stream>,
    ) -> crate::guiding::Guide {
        let mut guide = crate::guiding::Guide::new(world.geometry.scene_bounds(), 1.0);
        for pass in 0..2u64 {
            let shifted: Vec<CameraSample> =
                samples.iter().map(|s| CameraSample { index: s.index + 100 * pass, ..*s }).collect();
            match stream {
                Some(run) => {
                    let mode = Mode {
                        caustics: None,
                        guided: caustics_free(world),
                        learned: Some(&guide),
                        record: true,
                    };
                    let mut out = vec![Rgb::ZERO; shifted.len()];
                    run(world, &shifted, &mut out, &mut Counters::default(), &mode);
                }
                None => {
                    for s in &shifted {
                        let mut rng = Sampler::of_pixel(s.seeds, s.index);
                        let ray = world.primary_ray(s.x, s.y, s.cell, &mut rng);
                        let (mut splats, mut counters) = (Vec::new(), Counters::default());
                        let mut ctx =
                            SampleContext { rng: &mut rng, splats: &mut splats, counters: &mut counters };
                        let guiding = crate::integrator::path::Guiding { guide: Some(&guide), record: true };
                        crate::integrator::path::trace(world, ray, &mut ctx, None, guiding);
                    }
                }
            }
            guide.refine(1 << pass);
        }
        guide
    }

    fn encoded(guide: &crate::guiding::Guide) -> Vec<u8> {
        let mut bytes = Vec::new();
        guide.encode(&mut bytes);
        bytes
    }

    /// Every sample of the batch is the bits of the same sample traced alone, on every
    /// test scene: all-diffuse ones (the batch's own steps), glossy and textured
    /// surfaces, mirrors and glass with guided bounces (lanes that take the scalar
    /// steps), a lens, more lights than the batch chooses among side by side (24 spheres,
    /// a mesh light's triangles), a hierarchy of meshes, a room lit through a doorway;
    /// with depositories for the caustics, without, and with path guiding.
    #[test]
    fn batch_samples_are_the_scalar_samples_bit_for_bit() {
        let scenes = [
            "cornell.ray",
            "textured.ray",
            "glossy-glass.ray",
            "cornell-spheres.ray",
            "cornell-mesh.ray",
            "many-lights.ray",
            "mesh-light.ray",
            "objects.ray",
            "doorway.ray",
            "",
        ];
        for scene in scenes {
            let world = match scene {
                "" => reflecting_light(),
                _ => World::of_test_scene(scene, 24, 18, 8),
            };
            let deps = made_up_depositories(&world);
            let seeds: Vec<PixelSeeds> = (0..24 * 18).map(|p| PixelSeeds::new(3, p)).collect();
            let samples: Vec<CameraSample> = (0..24 * 18u32)
                .flat_map(|p| {
                    let seeds = &seeds[p as usize];
                    (0..5).map(move |s| CameraSample { x: p % 24, y: p / 24, cell: s % 3, index: s, seeds })
                })
                .collect();
            let guide = trained_guide(&world, &samples, None);
            assert!(guide.regions() > 0 && guide.passes() == 2);
            // The batch's paths record what the single paths record, bit for bit.
            for (name, run) in widths() {
                let by_batch = trained_guide(&world, &samples, Some(run));
                assert!(encoded(&by_batch) == encoded(&guide), "{scene}, {name}: the guides differ");
            }
            let guided = caustics_free(&world);
            let modes = [
                Mode { caustics: None, guided, learned: None, record: false },
                Mode { caustics: Some(&deps), guided: false, learned: None, record: false },
                Mode { caustics: None, guided, learned: Some(&guide), record: false },
            ];
            for mode in modes {
                let caustics = mode.caustics;
                let runs: Vec<_> = widths()
                    .into_iter()
                    .map(|(name, run)| {
                        let mut out = vec![Rgb::ZERO; samples.len()];
                        let mut counters = Counters::default();
                        run(&world, &samples, &mut out, &mut counters, &mode);
                        (name, out, counters)
                    })
                    .collect();
                let mut scalar_counters = Counters::default();
                let mut splats = Vec::new();
                for (k, s) in samples.iter().enumerate() {
                    let mut rng = Sampler::of_pixel(s.seeds, s.index);
                    let ray = world.primary_ray(s.x, s.y, s.cell, &mut rng);
                    let mut ctx =
                        SampleContext { rng: &mut rng, splats: &mut splats, counters: &mut scalar_counters };
                    let guiding = crate::integrator::path::Guiding { guide: mode.learned, record: false };
                    let want = crate::integrator::path::trace(&world, ray, &mut ctx, caustics, guiding);
                    for (name, out, _) in &runs {
                        let (got, want) =
                            (out[k].to_array().map(f32::to_bits), want.to_array().map(f32::to_bits));
                        let (c, g) = (caustics.is_some(), mode.learned.is_some());
                        assert_eq!(got, want, "{scene}, {name}, caustics {c}, learned {g}: sample {k}");
                    }
                }
                for (name, out, counters) in &runs {
                    assert_eq!(counters.rays, scalar_counters.rays, "{scene}, {name}");
                    assert!(out.iter().any(|v| *v != Rgb::ZERO));
                }
            }
        }
    }
}
