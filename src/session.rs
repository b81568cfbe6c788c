//! One render from start to end: options, the integrator the scene chooses, passes,
//! timing and statistics. The command line and the tests both go through here.

use crate::film::Image;
use crate::integrator::Integrator;
use crate::integrator::backward::{
    BackwardCamera, CausticMaps, DepositMode, LightPassStats, light_jobs, light_pass, memory_bound,
};
use crate::integrator::depository::Depositories;
use crate::integrator::path::{CausticLookup, PathTracer};
use crate::render::{Accumulator, progress_bar, render_pass};
use crate::scene::{IntegratorKind, LoadedScene, check_image_memory};
use crate::world::{PathSettings, World};
use std::time::Instant;

/// What the command line can change about a scene's render.
#[derive(Clone, Debug, Default)]
pub struct RenderOptions {
    /// Replaces `#N` (samples per stratification cell).
    pub samples_per_cell: Option<u32>,
    /// Replaces `#resolution`.
    pub resolution: Option<(u32, u32)>,
    /// Largest number of scattering events.
    pub max_depth: Option<u32>,
    /// Ignore the scene's `#russian`.
    pub no_russian: bool,
    /// Replaces the integrator the scene chooses.
    pub integrator: Option<IntegratorChoice>,
    /// Seed of every random stream.
    pub seed: u64,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Show progress bars (when stderr is a terminal).
    pub progress: bool,
    /// Write every shape's depository as an image into this folder.
    pub dump_depositories: Option<std::path::PathBuf>,
}

/// An integrator named on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegratorChoice {
    /// Forward path tracing.
    Regular,
    /// `#backward`.
    Backward,
    /// `#backandreg`.
    BackAndReg,
    /// `#bidirectional`.
    Bidirectional,
}

impl std::str::FromStr for IntegratorChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "regular" => Ok(Self::Regular),
            "backward" => Ok(Self::Backward),
            "backandreg" => Ok(Self::BackAndReg),
            "bidirectional" => Ok(Self::Bidirectional),
            _ => Err(format!("unknown integrator `{s}`: use regular, backward, backandreg or bidirectional")),
        }
    }
}

/// Times and counts of a finished render.
#[derive(Clone, Debug, Default)]
pub struct RenderStats {
    /// Building geometry, hierarchy and lights.
    pub bvh_seconds: f64,
    /// Light passes and camera passes.
    pub render_seconds: f64,
    /// Samples per pixel.
    pub samples_per_pixel: u64,
    /// Camera samples in all.
    pub samples: u64,
    /// Rays traced.
    pub rays: u64,
    /// Light paths of the depository integrators' light pass.
    pub light_paths: u64,
    /// Deposits made by the light pass.
    pub deposits: u64,
    /// Samples dropped for being NaN or infinite.
    pub dropped: u64,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Integrator name.
    pub integrator: &'static str,
    /// Maximum depth used.
    pub max_depth: u32,
    /// Russian roulette probability used (0: none).
    pub russian_roulette: f32,
    /// Seed.
    pub seed: u64,
    /// Threads.
    pub threads: usize,
}

/// Why a render could not be done (the scene was valid).
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The settings ask for more than this machine has, or combine badly.
    #[error("{0}")]
    Settings(String),
}

/// The effective settings and integrator of a render, checked before any work.
pub struct Plan {
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Depth and roulette.
    pub path: PathSettings,
    /// The integrator, with its depository settings if any.
    pub integrator: IntegratorKind,
    /// Samples per pixel.
    pub spp: u64,
}

/// Checks the options against the scene and works out what will be rendered.
pub fn plan(loaded: &LoadedScene, opts: &RenderOptions) -> Result<Plan, RenderError> {
    let s = &loaded.scene.settings;
    let (width, height) = opts.resolution.unwrap_or((s.width, s.height));
    if width == 0 || height == 0 {
        return Err(RenderError::Settings("the resolution must be at least 1 x 1".into()));
    }
    check_image_memory(width, height).map_err(RenderError::Settings)?;
    let mut settings = s.clone();
    if opts.no_russian {
        settings.russian_roulette = None;
    }
    let path = PathSettings::new(&settings, opts.max_depth);
    let n = opts.samples_per_cell.unwrap_or(s.samples_per_cell);
    if n == 0 {
        return Err(RenderError::Settings("--samples must be at least 1".into()));
    }
    let spp = n as u64 * s.strata_x as u64 * s.strata_y as u64;
    let integrator = match opts.integrator {
        None => s.integrator,
        Some(IntegratorChoice::Regular) => IntegratorKind::Regular,
        Some(IntegratorChoice::Bidirectional) => IntegratorKind::Bidirectional,
        Some(c) => {
            let d = match s.integrator {
                IntegratorKind::Backward(d) | IntegratorKind::BackAndReg(d) => d,
                _ => crate::scene::DepositorySettings { width: 128, height: 128, rays_per_light: 1_000_000 },
            };
            if c == IntegratorChoice::Backward {
                IntegratorKind::Backward(d)
            } else {
                IntegratorKind::BackAndReg(d)
            }
        }
    };
    Ok(Plan { width, height, path, integrator, spp })
}

/// Renders a loaded scene; returns the image and statistics.
pub fn render(loaded: &LoadedScene, opts: &RenderOptions) -> Result<(Image, RenderStats), RenderError> {
    let plan = plan(loaded, opts)?;
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = opts.threads {
            b = b.num_threads(t.max(1));
        }
        b.build().map_err(|e| RenderError::Settings(format!("cannot start worker threads: {e}")))?
    };
    pool.install(|| render_planned(loaded, opts, &plan, pool.current_num_threads()))
}

fn render_planned(
    loaded: &LoadedScene,
    opts: &RenderOptions,
    plan: &Plan,
    threads: usize,
) -> Result<(Image, RenderStats), RenderError> {
    let mut scene_settings = loaded.scene.settings.clone();
    if let Some(n) = opts.samples_per_cell {
        scene_settings.samples_per_cell = n;
    }
    let t0 = Instant::now();
    let mut world = World::new(loaded, plan.width, plan.height, plan.path);
    world.settings = scene_settings;
    let bvh_seconds = t0.elapsed().as_secs_f64();
    if let IntegratorKind::Backward(d) | IntegratorKind::BackAndReg(d) = plan.integrator {
        let mode = if matches!(plan.integrator, IntegratorKind::Backward(_)) {
            DepositMode::All
        } else {
            DepositMode::Caustic
        };
        let need = memory_bound(&world, &d, mode);
        let have = crate::scene::parser::available_memory() as u128;
        if need > have {
            return Err(RenderError::Settings(format!(
                "depositories of {} x {} texels with {} rays per light may need {} of memory, but only {} is available; use fewer texels or rays",
                d.width,
                d.height,
                d.rays_per_light,
                crate::scene::human_bytes(need),
                crate::scene::human_bytes(have)
            )));
        }
    }
    let t1 = Instant::now();
    let mut acc = Accumulator::new(plan.width, plan.height);
    let tiles =
        plan.width.div_ceil(crate::render::TILE) as u64 * plan.height.div_ceil(crate::render::TILE) as u64;
    let name = match plan.integrator {
        IntegratorKind::Regular => "regular",
        IntegratorKind::Backward(_) => "backward",
        IntegratorKind::BackAndReg(_) => "backandreg",
        IntegratorKind::Bidirectional => "bidirectional",
    };
    // The light pass of the depository integrators comes first.
    let mut light_stats = LightPassStats::default();
    let deps = match plan.integrator {
        IntegratorKind::Backward(d) | IntegratorKind::BackAndReg(d) => {
            let mode = if matches!(plan.integrator, IntegratorKind::Backward(_)) {
                DepositMode::All
            } else {
                DepositMode::Caustic
            };
            let bar = progress_bar(light_jobs(&world, &d), "light", opts.progress);
            let (deps, st) = light_pass(&world, &d, mode, opts.seed, &bar);
            bar.finish_and_clear();
            light_stats = st;
            if let Some(dir) = &opts.dump_depositories {
                dump_depositories(&deps, world.geometry.prims.len(), dir)?;
            }
            Some(deps)
        }
        _ => None,
    };
    let caustics = deps.as_ref().map(|deps| CausticMaps { deps, world: &world });
    let integrator: Box<dyn Integrator + '_> = match (plan.integrator, &deps) {
        (IntegratorKind::Regular, _) => Box::new(PathTracer { caustics: None }),
        (IntegratorKind::Backward(_), Some(deps)) => Box::new(BackwardCamera { deps }),
        (IntegratorKind::BackAndReg(_), Some(_)) => {
            Box::new(PathTracer { caustics: caustics.as_ref().map(|c| c as &dyn CausticLookup) })
        }
        _ => return Err(RenderError::Settings(format!("the {name} integrator is not available yet"))),
    };
    let passes = pass_sizes(plan.spp);
    let bar = progress_bar(tiles * passes.len() as u64, "render", opts.progress);
    let mut start = 0;
    for n in passes {
        render_pass(&world, integrator.as_ref(), opts.seed, start..start + n, &mut acc, &bar);
        start += n;
    }
    bar.finish_and_clear();
    let stats = RenderStats {
        bvh_seconds,
        render_seconds: t1.elapsed().as_secs_f64(),
        samples_per_pixel: acc.samples,
        samples: acc.samples * plan.width as u64 * plan.height as u64,
        rays: acc.counters.rays + light_stats.rays,
        light_paths: light_stats.paths,
        deposits: light_stats.deposits,
        dropped: acc.counters.dropped,
        width: plan.width,
        height: plan.height,
        integrator: name,
        max_depth: plan.path.max_depth,
        russian_roulette: plan.path.russian_roulette,
        seed: opts.seed,
        threads,
    };
    Ok((acc.image(), stats))
}

/// Splits `spp` samples into passes: a first pass of one sample (a quick full preview),
/// then doubling passes of at most 64.
pub fn pass_sizes(spp: u64) -> Vec<u64> {
    let mut out = Vec::new();
    let mut left = spp;
    let mut n = 1;
    while left > 0 {
        let k = n.min(left);
        out.push(k);
        left -= k;
        n = (n * 2).min(64);
    }
    out
}

/// Writes each shape's depository (irradiance per texel, linear PFM) into `dir`:
/// `shape{i}-outside.pfm` and `shape{i}-inside.pfm`, for the sides that received light.
fn dump_depositories(deps: &Depositories, shapes: usize, dir: &std::path::Path) -> Result<(), RenderError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| RenderError::Settings(format!("cannot create `{}`: {e}", dir.display())))?;
    for i in 0..shapes {
        for (outside, side) in [(true, "outside"), (false, "inside")] {
            if let Some(img) = deps.image(i, outside) {
                img.write(&dir.join(format!("shape{i}-{side}.pfm"))).map_err(RenderError::Settings)?;
            }
        }
    }
    Ok(())
}
