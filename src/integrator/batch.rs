//! The regular tracer over a batch of paths at once: [`LANES`] camera paths advance
//! together, their state held field by field (structure of arrays), and each step runs
//! as a loop over the lanes that the compiler turns into vector instructions.
//!
//! Every lane computes what [`super::path::trace`] computes for its sample, operation
//! for operation (the loops are the same scalar arithmetic, with selections where the
//! scalar code branches), so a sample's value is the same bits whichever way it is
//! traced: the scalar tracer is the lane-by-lane reference that the tests hold this one
//! to.
//!
//! The steps the batch runs side by side are those of a diffuse bounce: a Lambertian,
//! untextured surface where bounces are not guided, which is what most vertices of
//! most scenes are. A lane at any other surface (glossy, mirror, glass, textured, or
//! any surface where bounces are guided toward mirrors and glass) takes the scalar
//! steps of [`super::walk`] there, lane by lane, and stays in the batch: its shadow
//! ray and its next ray go with the others'. With depositories (`#backandreg`) every
//! lane looks up the caustics they hold and leaves out the light they already count,
//! as the scalar tracer does. Lanes whose paths end take new samples, so the batch
//! stays full until the stream runs out. Camera rays of a pinhole, and rays through
//! scenes of a few shapes (see [`crate::geometry::small`]) are computed side by side
//! too; light points (the light tree's choice and the solid-angle sampling of
//! [`crate::light`]), lenses and larger scenes lane by lane, with the scalar code.
//!
//! The vector width is chosen when the program runs: the loops are compiled for
//! AVX-512, for AVX2 and for the baseline, and [`trace_stream`] picks the widest the
//! processor has.

// Lane loops index several arrays by the lane: the form the vectorizer wants.
#![allow(clippy::needless_range_loop)]
use super::depository::Depositories;
use super::guide::CameraScatter;
use super::path::CausticChain;
use super::walk::{self, Hit, LastScatter, LightShare, PathState};
use super::{CameraSample, Counters};
use crate::base::Rgb;
#[cfg(target_arch = "x86_64")]
use crate::geometry::Isa;
use crate::geometry::record::{self, RayKind};
use crate::geometry::shapes::{box_face, box_face_normal};
use crate::geometry::small::Rays;
use crate::geometry::{Prim, Ray, SurfacePoint};
use crate::material::{Bsdf, TransportMode};
use crate::sampler::SamplerLanes;
use crate::sampling::{Frame, ONE_MINUS_EPS, power_heuristic, sin_cos_quarter};
use crate::world::World;
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, FRAC_PI_4};

/// Paths per batch.
pub const LANES: usize = 16;

/// Whether the batch traces `world` faster than single paths do. It traces every scene
/// (the same bits either way), but where bounces are guided toward mirrors and glass
/// (no depositories, a scene with targets) every vertex takes the scalar steps lane by
/// lane, and the batch measured 7% slower than single paths (`cornell-spheres.ray`).
pub fn is_faster(world: &World, caustics: Option<&Depositories>) -> bool {
    caustics.is_some() || world.targets.is_empty()
}

/// Traces the camera samples `samples` with the regular tracer, [`LANES`] at a time;
/// `out[k]` gets the radiance of `samples[k]`. With `caustics`, L S+ D paths come from
/// those depositories instead (`#backandreg`), as [`super::path::CameraPath`] takes them.
pub fn trace_stream(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    caustics: Option<&Depositories>,
) {
    debug_assert_eq!(samples.len(), out.len());
    // The same variant as the traversal kernels (`RAYFILE_ISA` chooses it for both).
    #[cfg(target_arch = "x86_64")]
    match Isa::selected() {
        // SAFETY: `selected` gives only variants whose features the processor has.
        Isa::Avx512 => return unsafe { stream_avx512(world, samples, out, counters, caustics) },
        // SAFETY: as above.
        Isa::Avx2 => return unsafe { stream_avx2(world, samples, out, counters, caustics) },
        Isa::Baseline => {}
    }
    stream(world, samples, out, counters, caustics)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn stream_avx512(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    caustics: Option<&Depositories>,
) {
    stream(world, samples, out, counters, caustics)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn stream_avx2(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    caustics: Option<&Depositories>,
) {
    stream(world, samples, out, counters, caustics)
}

type F = [f32; LANES];
type Mask = [bool; LANES];

/// Three coordinates per lane.
#[derive(Clone, Copy, Debug)]
struct V3 {
    x: F,
    y: F,
    z: F,
}

impl V3 {
    const ZERO: V3 = V3 { x: [0.0; LANES], y: [0.0; LANES], z: [0.0; LANES] };

    #[inline(always)]
    fn get(&self, i: usize) -> Vec3 {
        Vec3::new(self.x[i], self.y[i], self.z[i])
    }

    #[inline(always)]
    fn set(&mut self, i: usize, v: Vec3) {
        self.x[i] = v.x;
        self.y[i] = v.y;
        self.z[i] = v.z;
    }

    /// Lane `i` becomes `v` where `m` holds.
    #[inline(always)]
    fn set_if(&mut self, m: bool, i: usize, v: Vec3) {
        self.x[i] = if m { v.x } else { self.x[i] };
        self.y[i] = if m { v.y } else { self.y[i] };
        self.z[i] = if m { v.z } else { self.z[i] };
    }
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
    /// Of each shape: whether it emits.
    emitter: Vec<bool>,
}

impl Tables {
    fn new(world: &World) -> Tables {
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
        let emitter = (0..geo.prims.len()).map(|i| world.lights.of_shape(i as u32).is_some()).collect();
        Tables { shading, lambert, emitter }
    }
}

/// The paths of a batch, field by field.
struct Lanes<'s> {
    /// Which lanes trace a sample, and which sample of the stream.
    busy: Mask,
    job: [usize; LANES],
    rng: SamplerLanes<'s, LANES>,
    /// The path's state (see [`PathState`]).
    o: V3,
    d: V3,
    beta: V3,
    l: V3,
    depth: [u32; LANES],
    last_from: V3,
    last_pdf: F,
    last_delta: Mask,
    last_n: V3,
    /// The surface each lane's ray reached.
    p: V3,
    ng: V3,
    ns: V3,
    uv: [Vec2; LANES],
    prim: [u32; LANES],
    tri: [u32; LANES],
    /// The pixel (y * width + x) and sample number of each lane's sample, to tell the
    /// ray log ([`record`]) whose rays it is given.
    sample_of: [(u32, u32); LANES],
    /// Whether the path's light is now a caustic, which depositories hold.
    chain: [CausticChain; LANES],
}

impl<'s> Lanes<'s> {
    fn new(first: &CameraSample<'s>) -> Lanes<'s> {
        Lanes {
            busy: [false; LANES],
            job: [0; LANES],
            rng: SamplerLanes::new(first.seeds),
            o: V3::ZERO,
            d: V3::ZERO,
            beta: V3::ZERO,
            l: V3::ZERO,
            depth: [0; LANES],
            last_from: V3::ZERO,
            last_pdf: [0.0; LANES],
            last_delta: [false; LANES],
            last_n: V3::ZERO,
            p: V3::ZERO,
            ng: V3::ZERO,
            ns: V3::ZERO,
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
            pdf: self.last_pdf[i],
            delta: self.last_delta[i],
            n: self.last_n.get(i),
        };
        PathState { ray, beta: self.beta.get(i), depth: self.depth[i], mode: TransportMode::Radiance, last }
    }

    /// Lane `i` takes up the path `p` (after the scalar steps moved it on).
    #[inline(always)]
    fn set_path(&mut self, i: usize, p: &PathState) {
        self.o.set(i, p.ray.o);
        self.d.set(i, p.ray.d);
        self.beta.set(i, p.beta);
        self.depth[i] = p.depth;
        self.last_from.set(i, p.last.from);
        self.last_pdf[i] = p.last.pdf;
        self.last_delta[i] = p.last.delta;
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

    /// Lane `i`'s path ends: its radiance goes out and the lane is free.
    #[inline(always)]
    fn finish(&mut self, i: usize, out: &mut [Rgb]) {
        out[self.job[i]] = self.l.get(i);
        self.busy[i] = false;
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
}

#[inline(always)]
fn stream(
    world: &World,
    samples: &[CameraSample],
    out: &mut [Rgb],
    counters: &mut Counters,
    caustics: Option<&Depositories>,
) {
    let Some(first) = samples.first() else { return };
    let tables = Tables::new(world);
    let mode = Mode { caustics, guided: caustics.is_none() && !world.targets.is_empty() };
    let mut lanes = Lanes::new(first);
    let mut next = 0;
    // Kept across steps and filled in place: the array is large (a BSDF per lane), and
    // returning it by value copied it at every step.
    let mut general = [None; LANES];
    loop {
        start_samples(world, &mut lanes, samples, &mut next);
        if !lanes.busy.iter().any(|&b| b) {
            return;
        }
        intersect(world, &tables, &mut lanes, out, counters);
        let diffuse = surfaces(world, &tables, &mut lanes, &mode, &mut general, out, counters);
        direct_light(world, &mut lanes, &diffuse, &general, counters);
        bounce(world, &mut lanes, &diffuse, &general, out);
    }
}

/// Free lanes take the next samples of the stream, and their camera rays.
#[inline(always)]
fn start_samples<'s>(world: &World, lanes: &mut Lanes<'s>, samples: &[CameraSample<'s>], next: &mut usize) {
    let mut fresh = [false; LANES];
    let mut pixel = [Vec2::ZERO; LANES];
    let mut film_cell = [(0.0f32, 0.0f32); LANES];
    for i in 0..LANES {
        if lanes.busy[i] || *next >= samples.len() {
            continue;
        }
        let s = &samples[*next];
        lanes.rng.start(i, s.seeds, s.index);
        lanes.busy[i] = true;
        lanes.job[i] = *next;
        lanes.sample_of[i] = (s.y * world.camera.width + s.x, s.index as u32);
        lanes.chain[i] = CausticChain::default();
        *next += 1;
        fresh[i] = true;
        let strata_x = world.settings.strata_x as u64;
        film_cell[i] = ((s.cell % strata_x) as f32, (s.cell / strata_x) as f32);
        pixel[i] = Vec2::new(s.x as f32, s.y as f32);
    }
    let (jx, jy) = lanes.rng.uniform2(&fresh);
    let cam = &world.camera;
    let st = &world.settings;
    let pinhole = cam.lens_radius <= 0.0;
    let (ux, uy) = if pinhole {
        lanes.rng.skip(&fresh);
        ([0.0; LANES], [0.0; LANES])
    } else {
        lanes.rng.uniform2(&fresh)
    };
    for i in 0..LANES {
        let (cx, cy) = film_cell[i];
        let film = Vec2::new(
            pixel[i].x + (cx + jx[i]) / st.strata_x as f32,
            pixel[i].y + (cy + jy[i]) / st.strata_y as f32,
        );
        let d = cam.direction_through(film);
        let ray = if pinhole {
            Ray::new(cam.position, d.normalize())
        } else {
            cam.generate_ray(film, Vec2::new(ux[i], uy[i]))
        };
        if fresh[i] {
            lanes.o.set(i, ray.o);
            lanes.d.set(i, ray.d);
            lanes.beta.set(i, Rgb::ONE);
            lanes.l.set(i, Rgb::ZERO);
            lanes.depth[i] = 0;
            // The camera's "bounce" is delta: nothing but this path sees its first hit.
            lanes.last_from.set(i, ray.o);
            lanes.last_pdf[i] = 0.0;
            lanes.last_delta[i] = true;
            lanes.last_n.set(i, Vec3::ZERO);
        }
    }
}

/// Each busy lane's ray meets its surface (or its path ends).
#[inline(always)]
fn intersect(world: &World, tables: &Tables, lanes: &mut Lanes, out: &mut [Rgb], counters: &mut Counters) {
    let busy = lanes.busy;
    counters.rays += busy.iter().filter(|&&b| b).count() as u64;
    let Some(small) = &world.small else {
        for i in 0..LANES {
            if busy[i] {
                let ray = lanes.path(i).ray;
                let (pixel, sample) = lanes.sample_of[i];
                record::sample(pixel, sample);
                let kind = if lanes.depth[i] == 0 { RayKind::Camera } else { RayKind::Bounce };
                record::note(kind, lanes.depth[i], &ray);
                match world.intersect(&ray) {
                    Some(sp) => lanes.set_surface(i, &sp),
                    None => lanes.finish(i, out),
                }
            }
        }
        return;
    };
    let rays: [Ray; LANES] = std::array::from_fn(|i| Ray::new(lanes.o.get(i), lanes.d.get(i)));
    let hits = small.intersect(&Rays::new(&rays), &busy);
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
        if !busy[i] {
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
struct Diffuse {
    /// Lanes whose surface is plain Lambertian and whose path goes on.
    on: Mask,
    /// Shading frame, its normal on the side the path arrived from.
    s: V3,
    t: V3,
    n: V3,
    /// Geometric normal on that side.
    ng: V3,
    /// The diffuse colour (1 - kt) D.
    colour: V3,
}

/// What a lane at a surface that the scalar steps serve carries from the surface to
/// its bounce.
#[derive(Clone, Copy)]
struct General {
    hit: Hit,
    bsdf: Bsdf,
    scatter: CameraScatter,
    /// Next-event estimation's share, waiting on its shadow ray.
    light: Option<LightShare>,
}

/// Sorts the busy lanes: those at a plain Lambertian surface (where bounces are not
/// guided) gather its emission and get their frames for the batch's diffuse bounce;
/// the others take the scalar steps at their surface, lane by lane, and stay in the
/// batch. Paths at their last vertex end here.
#[inline(always)]
fn surfaces(
    world: &World,
    tables: &Tables,
    lanes: &mut Lanes,
    mode: &Mode,
    general: &mut [Option<General>; LANES],
    out: &mut [Rgb],
    counters: &mut Counters,
) -> Diffuse {
    let mut colour = V3::ZERO;
    let mut plain = [false; LANES];
    let mut outside = [false; LANES];
    for i in 0..LANES {
        let wo = -lanes.d.get(i);
        outside[i] = wo.dot(lanes.ng.get(i)) >= 0.0;
        // Free lanes hold no shape (a scene may have none): they look up nothing.
        let c = match lanes.busy[i] && !mode.guided {
            true => {
                let m = world.geometry.material[lanes.prim[i] as usize] as usize;
                tables.lambert[m][usize::from(!outside[i])]
            }
            false => None,
        };
        plain[i] = lanes.busy[i] && c.is_some();
        colour.set(i, c.unwrap_or(Rgb::ZERO));
    }
    for i in 0..LANES {
        general[i] = None;
        if lanes.busy[i] && !plain[i] {
            general_surface(world, lanes, i, mode, &mut general[i], out, counters);
        }
    }
    plain_surfaces(world, tables, lanes, mode, &plain, &colour, out);
    let mut d = Diffuse { on: [false; LANES], s: V3::ZERO, t: V3::ZERO, n: V3::ZERO, ng: V3::ZERO, colour };
    for i in 0..LANES {
        // `Bsdf::placed`: the frame about the shading normal of the side arrived from.
        let sign = if outside[i] { 1.0 } else { -1.0 };
        let frame = Frame::new(lanes.ns.get(i) * sign);
        d.on[i] = lanes.busy[i] && plain[i];
        d.s.set(i, frame.s);
        d.t.set(i, frame.t);
        d.n.set(i, frame.n);
        d.ng.set(i, lanes.ng.get(i) * sign);
    }
    d
}

/// `CameraPath::bounce` up to its bounce, for lane `i`: emission, the depositories'
/// caustics, next-event estimation but for its shadow ray, into `general` (left None
/// when the path ends here).
#[inline(always)]
fn general_surface(
    world: &World,
    lanes: &mut Lanes,
    i: usize,
    mode: &Mode,
    general: &mut Option<General>,
    out: &mut [Rgb],
    counters: &mut Counters,
) {
    let hit = Hit { sp: lanes.surface(i), wo: -lanes.d.get(i) };
    let path = lanes.path(i);
    let mut l = lanes.l.get(i);
    if !(mode.caustics.is_some() && lanes.chain[i].active) {
        l += walk::emitted(world, &path, &hit);
    }
    let bsdf = (path.depth < world.path.max_depth).then(|| walk::bsdf_at(world, &hit));
    let Some(bsdf) = bsdf.filter(|b| !b.is_black()) else {
        lanes.l.set(i, l);
        lanes.finish(i, out);
        return;
    };
    let scatter = CameraScatter::new(&world.targets, &hit.sp, &bsdf, hit.wo, mode.guided);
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
    plain: &Mask,
    colour: &V3,
    out: &mut [Rgb],
) {
    // Emission is rare: its lanes are sorted out side by side, then served one by one.
    let (mut emits, mut last) = ([false; LANES], [false; LANES]);
    let caustic_light = mode.caustics.is_some();
    for i in 0..LANES {
        let wo = -lanes.d.get(i);
        let front = wo.dot(lanes.ng.get(i)) > 0.0;
        emits[i] = plain[i] && tables.emitter[lanes.prim[i] as usize] && front;
        emits[i] &= !(caustic_light && lanes.chain[i].active);
        last[i] = plain[i] && lanes.depth[i] >= world.path.max_depth;
    }
    for i in 0..LANES {
        if emits[i] {
            let hit = Hit { sp: lanes.surface(i), wo: -lanes.d.get(i) };
            lanes.l.set(i, lanes.l.get(i) + walk::emitted(world, &lanes.path(i), &hit));
        }
    }
    if let Some(deps) = mode.caustics {
        for i in 0..LANES {
            if plain[i] && !last[i] {
                let (sp, wo, beta) = (lanes.surface(i), -lanes.d.get(i), lanes.beta.get(i));
                let r = deps.reflected_by(&world.geometry, beta, colour.get(i), &sp, wo);
                lanes.l.set(i, lanes.l.get(i) + r);
            }
        }
    }
    for i in 0..LANES {
        if last[i] {
            lanes.finish(i, out);
        }
    }
}

/// A light point chosen for each lane of `on` (see `Lights::sample`): the direction,
/// distance, radiance and solid-angle density toward it, and the point itself.
struct LightPoints {
    found: Mask,
    wi: V3,
    radiance: V3,
    pdf: F,
    /// The point and its geometric normal.
    q: V3,
    qn: V3,
}

/// `Lights::sample` for each lane of `on`, lane by lane.
#[inline(always)]
fn sample_lights(world: &World, lanes: &mut Lanes, on: &Mask) -> LightPoints {
    let u_light = lanes.rng.uniform(on);
    let (ux, uy) = lanes.rng.uniform2(on);
    let mut lp = LightPoints {
        found: [false; LANES],
        wi: V3::ZERO,
        radiance: V3::ZERO,
        pdf: [0.0; LANES],
        q: V3::ZERO,
        qn: V3::ZERO,
    };
    for i in 0..LANES {
        if !on[i] {
            continue;
        }
        let (p, n) = (lanes.p.get(i), lanes.ng.get(i));
        if let Some(ls) = world.lights.sample(&world.geometry, p, n, u_light[i], Vec2::new(ux[i], uy[i])) {
            lp.found[i] = true;
            lp.wi.set(i, ls.wi);
            lp.radiance.set(i, ls.radiance);
            lp.pdf[i] = ls.pdf;
            lp.q.set(i, ls.point.p);
            lp.qn.set(i, ls.point.ng);
        }
    }
    lp
}

/// The diffuse lanes' light points, their BSDF toward them, and the shadow rays.
struct DiffuseLight {
    lp: LightPoints,
    f: V3,
    /// Lanes whose light point adds something if visible.
    lit: Mask,
    shadow: [Ray; LANES],
    /// Lanes whose shadow ray is traced.
    tested: Mask,
}

/// `Lights::sample` at every diffuse lane, the Lambertian BSDF toward the light, and the
/// shadow ray between the two points (`World::shadow_ray`), side by side.
#[inline(always)]
fn diffuse_light(world: &World, lanes: &mut Lanes, d: &Diffuse) -> DiffuseLight {
    let lp = sample_lights(world, lanes, &d.on);
    let mut f = V3::ZERO;
    let mut lit = [false; LANES];
    let mut shadow = [Ray::new(Vec3::ZERO, Vec3::Z); LANES];
    let mut tested = [false; LANES];
    for i in 0..LANES {
        let w = lp.wi.get(i);
        let reflect = w.dot(d.ng.get(i)) > 0.0;
        let cos = w.dot(d.n.get(i));
        let fi = if reflect && cos > 0.0 { d.colour.get(i) * FRAC_1_PI } else { Rgb::ZERO };
        f.set(i, fi);
        lit[i] = d.on[i] && lp.found[i] && fi != Rgb::ZERO;
        let (a, an, b, bn) = (lanes.p.get(i), lanes.ng.get(i), lp.q.get(i), lp.qn.get(i));
        let dir = b - a;
        let o = offset_origin(a, an, dir);
        let t = offset_origin(b, bn, -dir);
        let seg = t - o;
        let len = seg.length();
        shadow[i] = Ray { o, d: seg / len, t_max: len * (1.0 - 1e-5) };
        tested[i] = lit[i] && len > 0.0;
    }
    DiffuseLight { lp, f, lit, shadow, tested }
}

/// Next-event estimation at every diffuse lane (weighted against the bounce's cosine
/// sampling), and the shadow rays of the other lanes' light points: all traced side by
/// side.
#[inline(always)]
fn direct_light(
    world: &World,
    lanes: &mut Lanes,
    d: &Diffuse,
    general: &[Option<General>; LANES],
    counters: &mut Counters,
) {
    let diffuse = d.on.iter().any(|&b| b).then(|| diffuse_light(world, lanes, d));
    let (mut shadow, mut tested) = match &diffuse {
        Some(dl) => (dl.shadow, dl.tested),
        None => ([Ray::new(Vec3::ZERO, Vec3::Z); LANES], [false; LANES]),
    };
    if let Some(dl) = &diffuse {
        counters.rays += dl.lit.iter().filter(|&&l| l).count() as u64;
    }
    let mut waiting = [false; LANES];
    for i in 0..LANES {
        if let Some(share) = general[i].as_ref().and_then(|g| g.light) {
            waiting[i] = share.shadow.is_some();
            if let Some(ray) = share.shadow {
                shadow[i] = ray;
            }
        }
        tested[i] |= waiting[i];
    }
    let blocked = match &world.small {
        Some(small) => small.occluded(&Rays::new(&shadow), &tested),
        None => std::array::from_fn(|i| {
            if tested[i] {
                record::sample(lanes.sample_of[i].0, lanes.sample_of[i].1);
                record::note(RayKind::Shadow, lanes.depth[i], &shadow[i]);
            }
            tested[i] && world.blocked(&shadow[i])
        }),
    };
    if let Some(DiffuseLight { lp, f, lit, .. }) = &diffuse {
        for i in 0..LANES {
            let w = lp.wi.get(i);
            let n = d.n.get(i);
            let cos = w.dot(n);
            let bsdf_pdf = if w.dot(d.ng.get(i)) > 0.0 && cos > 0.0 { cos * FRAC_1_PI } else { 0.0 };
            let weight = power_heuristic(lp.pdf[i], bsdf_pdf);
            let c = lanes.beta.get(i) * f.get(i) * lp.radiance.get(i) * (w.dot(n).abs() * weight / lp.pdf[i]);
            let add = lit[i] && !blocked[i];
            lanes.l.set_if(add, i, lanes.l.get(i) + c);
        }
    }
    for i in 0..LANES {
        if let Some(share) = general[i].as_ref().and_then(|g| g.light)
            && !(waiting[i] && blocked[i])
        {
            lanes.l.set(i, lanes.l.get(i) + share.value);
        }
    }
}

/// `offset_origin`, with its branch as a selection.
#[inline(always)]
fn offset_origin(p: Vec3, ng: Vec3, dir: Vec3) -> Vec3 {
    let eps = 2e-5 * (1.0 + p.abs().max_element());
    let (up, down) = (p + ng * eps, p - ng * eps);
    if ng.dot(dir) >= 0.0 { up } else { down }
}

/// `cosine_hemisphere` (by the concentric map), with its branches as selections.
#[inline(always)]
fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let o = 2.0 * u - Vec2::ONE;
    let wide = o.x.abs() > o.y.abs();
    let ratio = if wide { o.y / o.x } else { o.x / o.y };
    let scale = if wide { o.x } else { o.y };
    let (sin, cos) = sin_cos_quarter(FRAC_PI_4 * ratio);
    let disk = if wide { Vec2::new(scale * cos, scale * sin) } else { Vec2::new(scale * sin, scale * cos) };
    let disk = if o.x == 0.0 && o.y == 0.0 { Vec2::ZERO } else { disk };
    Vec3::new(disk.x, disk.y, (1.0 - disk.length_squared()).max(0.0).sqrt())
}

/// Every lane bounces: the diffuse ones side by side, the others lane by lane.
#[inline(always)]
fn bounce(
    world: &World,
    lanes: &mut Lanes,
    d: &Diffuse,
    general: &[Option<General>; LANES],
    out: &mut [Rgb],
) {
    if d.on.iter().any(|&b| b) {
        diffuse_bounce(world, lanes, d, out);
    }
    for i in 0..LANES {
        if let Some(g) = &general[i] {
            general_bounce(world, lanes, i, g, out);
        }
    }
}

/// The diffuse lanes bounce: a cosine-distributed direction, the throughput, roulette
/// and the next ray.
#[inline(always)]
fn diffuse_bounce(world: &World, lanes: &mut Lanes, d: &Diffuse, out: &mut [Rgb]) {
    // A Lambertian bounce has no lobe to choose: its number is skipped.
    lanes.rng.skip(&d.on);
    let (ux, uy) = lanes.rng.uniform2(&d.on);
    let mut wi = V3::ZERO;
    let mut ok = [false; LANES];
    for i in 0..LANES {
        let li = cosine_hemisphere(Vec2::new(ux[i], uy[i]));
        let frame = Frame { s: d.s.get(i), t: d.t.get(i), n: d.n.get(i) };
        let w = frame.to_world(li);
        let pdf = li.z * FRAC_1_PI;
        // As `sample_lambert` refuses it: `<=`, so that a NaN passes as it does there.
        ok[i] = d.on[i] && !(w.dot(d.ng.get(i)) <= 0.0 || pdf <= 0.0);
        wi.set(i, w);
        let f = d.colour.get(i) * FRAC_1_PI;
        let beta = lanes.beta.get(i) * (f * (w.dot(lanes.ns.get(i)).abs() / pdf));
        lanes.beta.set_if(ok[i], i, beta);
        lanes.depth[i] += u32::from(ok[i]);
        lanes.last_from.set_if(ok[i], i, lanes.p.get(i));
        lanes.last_pdf[i] = if ok[i] { pdf } else { lanes.last_pdf[i] };
        lanes.last_delta[i] &= !ok[i];
        lanes.last_n.set_if(ok[i], i, lanes.ng.get(i));
    }
    // Russian roulette (`PathSettings::survives`).
    let rr = world.path.russian_roulette;
    let u = if rr > 0.0 { lanes.rng.uniform(&ok) } else { [ONE_MINUS_EPS; LANES] };
    let mut go = [false; LANES];
    for i in 0..LANES {
        let mut beta = lanes.beta.get(i);
        let survives = !(rr > 0.0 && u[i] < rr);
        if rr > 0.0 {
            beta /= 1.0 - rr;
        }
        go[i] = ok[i] && survives && beta.max_element() > 0.0 && beta.is_finite();
        lanes.beta.set_if(go[i], i, beta);
        let (p, ng, w) = (lanes.p.get(i), lanes.ng.get(i), wi.get(i));
        lanes.o.set_if(go[i], i, offset_origin(p, ng, w));
        lanes.d.set_if(go[i], i, w);
    }
    for i in 0..LANES {
        // A diffuse scattering breaks a chain of delta ones.
        if d.on[i] {
            lanes.chain[i] = lanes.chain[i].after(false, false);
        }
        if d.on[i] && !go[i] {
            lanes.finish(i, out);
        }
    }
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
            walk::scatter_onward(world, &mut path, &g.hit, &s, &mut rng)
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
        trace_stream(&world, &samples, &mut out, &mut Counters::default(), None);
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
        let mut deps = Depositories::new(layout);
        for prim in 0..world.geometry.prims.len() as u32 {
            for texel in 0..256 {
                let f = (prim * 256 + texel) as f32 * 1e-3;
                for outside in [true, false] {
                    deps.add(
                        crate::integrator::depository::key(prim, outside, texel),
                        Rgb::new(f, 0.5 * f, 2.0),
                    );
                }
            }
        }
        deps.paths = 100;
        deps
    }

    type Stream = fn(&World, &[CameraSample], &mut [Rgb], &mut Counters, Option<&Depositories>);

    /// The batch's builds this processor runs, and the baseline.
    fn widths() -> Vec<(&'static str, Stream)> {
        let mut widths: Vec<(&str, Stream)> = vec![("baseline", stream)];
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

    /// Every sample of the batch is the bits of the same sample traced alone, on every
    /// test scene: all-diffuse ones (the batch's own steps), glossy and textured
    /// surfaces, mirrors and glass with guided bounces (lanes that take the scalar
    /// steps), a lens; with depositories for the caustics and without.
    #[test]
    fn batch_samples_are_the_scalar_samples_bit_for_bit() {
        let scenes = [
            "cornell.ray",
            "textured.ray",
            "glossy-glass.ray",
            "cornell-spheres.ray",
            "cornell-mesh.ray",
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
            for caustics in [None, Some(&deps)] {
                let runs: Vec<_> = widths()
                    .into_iter()
                    .map(|(name, run)| {
                        let mut out = vec![Rgb::ZERO; samples.len()];
                        let mut counters = Counters::default();
                        run(&world, &samples, &mut out, &mut counters, caustics);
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
                    let want = crate::integrator::path::trace(&world, ray, &mut ctx, caustics);
                    for (name, out, _) in &runs {
                        let (got, want) =
                            (out[k].to_array().map(f32::to_bits), want.to_array().map(f32::to_bits));
                        assert_eq!(got, want, "{scene}, {name}, caustics {}: sample {k}", caustics.is_some());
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
