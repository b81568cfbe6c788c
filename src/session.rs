//! One render from start to end: options, the integrator the scene chooses, passes,
//! timing and statistics. The command line and the tests both go through here.

use crate::aov::{Aov, AovSet};
use crate::base::fs::FileError;
use crate::base::memory::MemoryShortage;
use crate::checkpoint::{Fingerprint, Kind, StateError, View};
use crate::convergence::{ErrorEstimate, Sampling, active_pixels, estimate};
use crate::denoise::{DenoiseError, Denoised, Denoiser};
use crate::film::{Image, ImageError};
use crate::guiding::{Guide, GuidingMode};
use crate::integrator::Integrator;
use crate::integrator::backward::{
    BackwardCamera, DepositMode, LightPassStats, light_jobs_in, light_paths, memory_bound,
};
use crate::integrator::bdpt::{Bidirectional, StrategyImages};
use crate::integrator::depository::{Depositories, Layout};
use crate::integrator::path::Guiding;
use crate::integrator::regular::PathTracer;
use crate::interrupt::StopFlag;
use crate::light::LightSampler;
use crate::passes::{LARGEST_PASS, LARGEST_TARGET_PASS, SampleSet, Schedule, Subset};
use crate::render::{Accumulator, Keep, render_pixels};
use crate::scene::{DepositorySettings, IntegratorKind, check_image_memory};
use crate::schedule::Monitor;
use crate::world::LoadedScene;
use crate::world::{PathSettings, World};
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
    pub integrator: Option<IntegratorKind>,
    /// How next-event estimation chooses lights.
    pub light_sampler: LightSampler,
    /// Whether the regular tracer's camera paths are guided ([`crate::guiding`]).
    pub guiding: GuidingMode,
    /// Replaces `r` of `#backward` and `#backandreg` (light paths per light); only for
    /// those integrators.
    pub light_paths: Option<u64>,
    /// Seed of every random stream.
    pub seed: u64,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Where to report progress (a progress bar), if anywhere.
    pub progress: Option<std::sync::Arc<dyn ProgressSink>>,
    /// Write every shape's depository as an image into this folder.
    pub dump_depositories: Option<std::path::PathBuf>,
    /// Bidirectional only: write each strategy's weighted contribution into this
    /// folder, as `s<S>_t<T>.pfm`.
    pub strategy_images: Option<std::path::PathBuf>,
    /// Stop between passes before the time runs out (at least one pass is rendered).
    pub time_limit: Option<TimeLimit>,
    /// Checked between tiles and light jobs: once set, the render stops and returns
    /// the passes it completed (a pass in progress is discarded).
    pub stop: StopFlag,
    /// Save the state there now and then and when stopped; resume from it if it exists.
    pub checkpoint: Option<CheckpointOptions>,
    /// Render only this part of every pixel's samples.
    pub subset: Subset,
    /// The AOVs to keep besides the image.
    pub aovs: AovSet,
    /// Stop once the image's estimated relative MSE is at most this (the scene's
    /// samples per pixel stay the most any pixel gets).
    pub target_error: Option<f64>,
    /// With `target_error`: give the samples of each pass only to the pixels whose
    /// error is above their share of the target.
    pub adaptive: bool,
    /// Told what the render holds after every completed pass (to show it as it goes).
    pub observer: Option<std::sync::Arc<dyn PassObserver>>,
    /// Denoise the image at the end with Open Image Denoise ([`crate::denoise`]), keeping
    /// the albedo and normal AOVs it needs; refused before any work if no library is
    /// found. A part (`subset`) only keeps the AOVs: its merge denoises.
    pub denoise: bool,
}

/// What a render holds after a completed pass, for a [`PassObserver`].
#[derive(Clone, Copy, Debug)]
pub struct PassReport<'a> {
    /// The sums so far (images and AOVs come from them).
    pub acc: &'a Accumulator,
    /// Passes completed (with those a checkpoint held).
    pub passes_done: usize,
    /// Passes in all.
    pub passes: usize,
    /// The image's estimated relative MSE, where the render estimates it.
    pub error_estimate: Option<f64>,
}

/// Whoever wants to see a render as it goes: told after every completed pass, on the
/// thread that runs the render, between passes (so a slow observer delays the render
/// but never changes it).
pub trait PassObserver: Send + Sync + std::fmt::Debug {
    /// A pass was completed.
    fn pass_done(&self, report: &PassReport);

    /// The render's image was denoised (after its last pass): `acc` holds the noisy
    /// image's sums, `denoised` is the result.
    fn denoised(&self, _acc: &Accumulator, _denoised: &Image) {}
}

/// Where a render reports its progress: a progress bar, a log. It is told how many
/// units of work lie ahead (tiles of camera passes, jobs of light passes), then each
/// unit done, then that the render ended however it ended.
pub trait ProgressSink: Send + Sync + std::fmt::Debug {
    /// The render has `units` units of work ahead.
    fn start(&self, units: u64);
    /// `units` more are done.
    fn advance(&self, units: u64);
    /// The render ended (completed, stopped or failed).
    fn finish(&self);
}

/// The monitor of one render's passes: its progress sink and its stop flag.
struct PassMonitor<'a> {
    progress: Option<&'a dyn ProgressSink>,
    stop: &'a StopFlag,
}

impl Monitor for PassMonitor<'_> {
    fn advance(&self, units: u64) {
        if let Some(p) = self.progress {
            p.advance(units);
        }
    }

    fn stop_requested(&self) -> bool {
        self.stop.requested()
    }
}

/// A time budget: no pass starts that is predicted to end more than
/// [`TIME_LIMIT_SLACK`] past `start + seconds`.
#[derive(Clone, Copy, Debug)]
pub struct TimeLimit {
    /// When the clock started (the command's start, so that loading counts too).
    pub start: Instant,
    /// The budget.
    pub seconds: f64,
}

/// How far past its limit a pass may be predicted to end and still be started, as a
/// share of the limit: passes have fixed sizes, and stopping a pass early for a small
/// predicted overrun would waste most of a pass's worth of time.
pub const TIME_LIMIT_SLACK: f64 = 0.05;

/// Where and how often to save a render's state.
#[derive(Clone, Debug)]
pub struct CheckpointOptions {
    /// The checkpoint file.
    pub path: PathBuf,
    /// Least time between two saves (zero: after every pass).
    pub interval: Duration,
}

/// Why a render ended.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StopReason {
    /// Every pass was rendered.
    #[default]
    Complete,
    /// The time limit left no room for the next pass.
    TimeLimit,
    /// A stop was requested (Ctrl-C, SIGTERM).
    Interrupted,
    /// The estimated error reached the target.
    TargetError,
}

impl StopReason {
    /// The reason as `--stats` writes it.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::Complete => "complete",
            StopReason::TimeLimit => "time limit",
            StopReason::Interrupted => "interrupted",
            StopReason::TargetError => "target error",
        }
    }
}

/// Times and counts of a finished render.
#[derive(Clone, Debug, Default)]
pub struct RenderStats {
    /// Building geometry, hierarchy and lights.
    pub bvh_seconds: f64,
    /// Triangles in the scene (meshes' included).
    pub triangles: u64,
    /// Bytes of the shapes and their hierarchy.
    pub geometry_bytes: u64,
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
    /// How next-event estimation chose lights: `power` or `tree`.
    pub light_sampler: &'static str,
    /// Whether camera paths were guided: `on` or `off`.
    pub guiding: &'static str,
    /// Regions of space the guide learned distributions for (0 without guiding).
    pub guide_regions: u64,
    /// Maximum depth used.
    pub max_depth: u32,
    /// Russian roulette probability used (0: none).
    pub russian_roulette: f32,
    /// Seed.
    pub seed: u64,
    /// Threads.
    pub threads: usize,
    /// The kernels' instruction set (`avx512`, `avx2` or `baseline`; see
    /// [`crate::geometry::Isa`]): it changes the speed, never the image.
    pub isa: &'static str,
    /// Passes rendered (this run and any it resumed), of `passes`.
    pub passes_done: u32,
    /// Passes in all.
    pub passes: u32,
    /// Passes that a checkpoint already held when this run started.
    pub resumed_passes: u32,
    /// Samples per pixel that a checkpoint already held when this run started (the
    /// counts above, `samples`, `rays`, `light_paths`, `deposits`, are this run's own).
    pub resumed_samples_per_pixel: u64,
    /// Samples per pixel that the whole render (this part of it) takes when complete.
    pub target_samples_per_pixel: u64,
    /// Why the render ended.
    pub stop: StopReason,
    /// The relative MSE the render stops at, if any.
    pub target_error: Option<f64>,
    /// The image's estimated relative MSE at the end, where the render estimates it.
    pub error_estimate: Option<f64>,
    /// Camera samples per pixel, the mean over the image (all runs).
    pub mean_samples_per_pixel: f64,
    /// How samples were spent ("uniform", ...).
    pub sampling: String,
    /// Seconds the denoiser took, if the image was denoised.
    pub denoise_seconds: Option<f64>,
    /// The denoiser's version and device, if the image was denoised.
    pub denoiser: Option<String>,
    /// Where the denoiser's library was found, if the image was denoised.
    pub denoiser_library: Option<String>,
}

impl RenderStats {
    /// The statistics as JSON, with the parse time measured by the caller.
    pub fn to_json(&self, parse_seconds: f64) -> String {
        let stop = self.stop.name();
        let number = |v: Option<f64>| v.map_or("null".to_string(), |v| format!("{v:e}"));
        let fields = [
            ("parse_seconds", format!("{parse_seconds:.6}")),
            ("bvh_seconds", format!("{:.6}", self.bvh_seconds)),
            ("triangles", self.triangles.to_string()),
            ("geometry_bytes", self.geometry_bytes.to_string()),
            (
                "bytes_per_triangle",
                format!("{:.1}", self.geometry_bytes as f64 / self.triangles.max(1) as f64),
            ),
            ("render_seconds", format!("{:.6}", self.render_seconds)),
            ("samples_per_pixel", self.samples_per_pixel.to_string()),
            ("samples", self.samples.to_string()),
            ("rays", self.rays.to_string()),
            ("light_paths", self.light_paths.to_string()),
            ("deposits", self.deposits.to_string()),
            ("dropped_samples", self.dropped.to_string()),
            ("target_samples_per_pixel", self.target_samples_per_pixel.to_string()),
            ("resumed_samples_per_pixel", self.resumed_samples_per_pixel.to_string()),
            ("passes_done", self.passes_done.to_string()),
            ("passes", self.passes.to_string()),
            ("stop_reason", format!("\"{stop}\"")),
            ("target_error", number(self.target_error)),
            ("error_estimate", number(self.error_estimate)),
            ("mean_samples_per_pixel", format!("{:.3}", self.mean_samples_per_pixel)),
            ("guide_regions", self.guide_regions.to_string()),
            ("denoise_seconds", self.denoise_seconds.map_or("null".to_string(), |s| format!("{s:.6}"))),
        ];
        let settings = [
            ("width", self.width.to_string()),
            ("height", self.height.to_string()),
            ("integrator", format!("\"{}\"", self.integrator)),
            ("light_sampler", format!("\"{}\"", self.light_sampler)),
            ("guiding", format!("\"{}\"", self.guiding)),
            ("max_depth", self.max_depth.to_string()),
            ("russian_roulette", self.russian_roulette.to_string()),
            ("seed", self.seed.to_string()),
            ("threads", self.threads.to_string()),
            ("isa", format!("\"{}\"", self.isa)),
            ("sampling", format!("\"{}\"", self.sampling)),
            // Words and digits of the library's version: nothing to escape.
            ("denoiser", self.denoiser.as_ref().map_or("null".to_string(), |d| format!("\"{d}\""))),
            ("denoiser_library", self.denoiser_library.as_deref().map_or("null".to_string(), json_string)),
        ];
        let join = |f: &[(&str, String)], indent: &str| {
            f.iter().map(|(k, v)| format!("{indent}\"{k}\": {v}")).collect::<Vec<_>>().join(",\n")
        };
        format!("{{\n{},\n  \"settings\": {{\n{}\n  }}\n}}\n", join(&fields, "  "), join(&settings, "    "))
    }
}

/// `s` as a JSON string, quoted and escaped.
fn json_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Why a render could not be done.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The options combine badly, or ask for what cannot be.
    #[error("{0}")]
    Settings(String),
    /// The render would need more memory than this machine has.
    #[error(transparent)]
    Memory(#[from] MemoryShortage),
    /// A checkpoint could not be resumed from or saved.
    #[error(transparent)]
    State(#[from] StateError),
    /// An image (the depositories', the strategies') could not be written.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// A file could not be read or written.
    #[error(transparent)]
    File(#[from] FileError),
    /// The worker threads could not be started.
    #[error("cannot start worker threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
    /// The integrator was asked for a pass its state does not allow (a bug).
    #[error("the {0} integrator has no depositories to render from")]
    NoDepositories(&'static str),
    /// The denoiser could not be loaded, or failed.
    #[error(transparent)]
    Denoise(#[from] DenoiseError),
}

/// The effective settings and integrator of a render, checked before any work.
pub struct Plan {
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Depth and roulette.
    pub path: PathSettings,
    /// The integrator.
    pub integrator: IntegratorKind,
    /// Its depositories' settings, if it fills depositories.
    pub depositories: Option<DepositorySettings>,
    /// Samples per pixel.
    pub spp: u64,
    /// How samples are spent.
    pub sampling: Sampling,
}

/// Checks the options against the scene and works out what will be rendered.
pub fn plan(loaded: &LoadedScene, opts: &RenderOptions) -> Result<Plan, RenderError> {
    let s = &loaded.file.scene.settings;
    let (width, height) = opts.resolution.unwrap_or((s.width, s.height));
    if width == 0 || height == 0 {
        return Err(RenderError::Settings("the resolution must be at least 1 x 1".into()));
    }
    check_image_memory(width, height)?;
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
    let integrator = opts.integrator.unwrap_or(s.integrator);
    let depositories = depositories_of(integrator, s.depositories, opts.light_paths)?;
    if opts.strategy_images.is_some() && integrator != IntegratorKind::Bidirectional {
        return Err(RenderError::Settings("--strategy-images needs the bidirectional integrator".into()));
    }
    if opts.strategy_images.is_some() && (opts.checkpoint.is_some() || opts.subset != Subset::ALL) {
        return Err(RenderError::Settings(
            "--strategy-images cannot be combined with --checkpoint or --passes: strategy images are not kept with the sums".into(),
        ));
    }
    let sampling = sampling_of(opts)?;
    if opts.strategy_images.is_some() && sampling.is_adaptive() {
        return Err(RenderError::Settings(
            "--strategy-images cannot be combined with --adaptive: strategy images are normalised by one sample count for every pixel".into(),
        ));
    }
    check_output_memory(width, height, kept_aovs(opts), sampling)?;
    Ok(Plan { width, height, path, integrator, depositories, spp, sampling })
}

/// The most light paths per light: what `#backward` and `#backandreg` accept.
pub const MAX_LIGHT_PATHS: u64 = 1 << 48;

/// The depositories an integrator fills (None for those that fill none): the scene's,
/// or the defaults, with the light paths of `--light-paths` if given.
fn depositories_of(
    integrator: IntegratorKind,
    scene: Option<DepositorySettings>,
    light_paths: Option<u64>,
) -> Result<Option<DepositorySettings>, RenderError> {
    if !integrator.uses_depositories() {
        return match light_paths {
            Some(_) => Err(RenderError::Settings(format!(
                "--light-paths needs a depository integrator (backward or backandreg), not {}",
                integrator.name()
            ))),
            None => Ok(None),
        };
    }
    let mut d = scene.unwrap_or(DepositorySettings::DEFAULT);
    if let Some(r) = light_paths {
        if !(1..=MAX_LIGHT_PATHS).contains(&r) {
            return Err(RenderError::Settings(format!(
                "--light-paths must be 1 to 2^48 ({MAX_LIGHT_PATHS}), not {r}"
            )));
        }
        d.rays_per_light = r;
    }
    Ok(Some(d))
}

/// Refuses an image whose sums, with those its AOVs and error estimates add, would not
/// fit in this machine's memory (the image alone was checked by `check_image_memory`).
fn check_output_memory(
    width: u32,
    height: u32,
    aovs: AovSet,
    sampling: Sampling,
) -> Result<(), MemoryShortage> {
    let keep = Keep { aovs, halves: sampling.keeps_halves(), pixel_samples: sampling.is_adaptive() };
    let what = || {
        let mut extras = Vec::new();
        if !aovs.is_empty() {
            extras.push("its AOVs");
        }
        if keep.halves {
            extras.push("its error estimates");
        }
        let with = if extras.is_empty() { String::new() } else { format!(" with {}", extras.join(" and ")) };
        format!("a {width} x {height} image{with}")
    };
    let need = width as u128 * height as u128 * keep.bytes_per_pixel();
    MemoryShortage::exact(" to render", "").check(what, need)
}

/// The AOVs a render keeps: those asked for, and the denoiser's guides.
fn kept_aovs(opts: &RenderOptions) -> AovSet {
    if opts.denoise { opts.aovs.with(Aov::Albedo).with(Aov::Normal) } else { opts.aovs }
}

/// How the options spend samples; refuses targets that are no number above 0, adaptive
/// sampling without a target, and targets for a part of the samples.
fn sampling_of(opts: &RenderOptions) -> Result<Sampling, RenderError> {
    let refuse = |m: &str| Err(RenderError::Settings(m.to_string()));
    match opts.target_error {
        None if opts.adaptive => refuse("--adaptive needs --target-error: the error it aims at"),
        None => Ok(Sampling::Uniform),
        Some(e) if !(e > 0.0 && e.is_finite()) => {
            refuse("--target-error must be a relative MSE greater than 0, such as 0.005")
        }
        Some(_) if opts.subset != Subset::ALL => refuse(
            "--target-error cannot be combined with --passes: deciding when to stop needs every sample's sums, which no part holds",
        ),
        Some(target_error) if opts.adaptive => Ok(Sampling::Adaptive { target_error }),
        Some(_) => Ok(Sampling::Estimated),
    }
}

/// Renders a loaded scene; returns the image (denoised if the options ask) and
/// statistics.
pub fn render(loaded: &LoadedScene, opts: &RenderOptions) -> Result<(Image, RenderStats), RenderError> {
    let r = render_sums(loaded, opts)?;
    match r.denoised {
        Some(d) => Ok((d?.image, r.stats)),
        None => Ok((r.acc.image(), r.stats)),
    }
}

/// A render's result as sums: what images, part files and merges are made from.
pub struct Rendered {
    /// Film and splat sums of the completed passes.
    pub acc: Accumulator,
    /// Statistics.
    pub stats: RenderStats,
    /// What was rendered.
    pub fingerprint: Fingerprint,
    /// Which part of the samples.
    pub subset: Subset,
    /// Rendering time of all runs (with the ones a checkpoint recorded).
    pub seconds: f64,
    /// Light pass counts of all runs.
    pub light: LightPassStats,
    /// The denoised image, when the options asked for one and a pass was completed; an
    /// error if denoising failed (the sums above still hold the noisy image).
    pub denoised: Option<Result<Denoised, DenoiseError>>,
}

impl Rendered {
    /// Writes the sums as a part file, for `rayfile merge`.
    pub fn write_part(&self, path: &std::path::Path) -> Result<(), StateError> {
        View {
            kind: Kind::Part,
            fingerprint: &self.fingerprint,
            subset: self.subset,
            passes_done: self.stats.passes_done,
            seconds: self.seconds,
            acc: &self.acc,
            light: self.light,
            deps: None,
            guide: None,
        }
        .save(path)
    }
}

/// Renders a loaded scene in passes, resuming from and saving to a checkpoint if asked,
/// until every pass is done, the time limit leaves no room, or a stop is requested.
pub fn render_sums(loaded: &LoadedScene, opts: &RenderOptions) -> Result<Rendered, RenderError> {
    let plan = plan(loaded, opts)?;
    // Loaded before any work, so that a render that cannot be denoised is not made.
    let denoiser = if opts.denoise && opts.subset == Subset::ALL { Some(Denoiser::find()?) } else { None };
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = opts.threads {
            b = b.num_threads(t.max(1));
        }
        b.build()?
    };
    let mut rendered = pool.install(|| render_planned(loaded, opts, &plan, pool.current_num_threads()))?;
    if let Some(denoiser) = denoiser
        && rendered.stats.passes_done > 0
    {
        rendered.denoise(&denoiser, opts);
    }
    Ok(rendered)
}

impl Rendered {
    /// Denoises the image of the sums into [`Rendered::denoised`], and tells the
    /// observer.
    fn denoise(&mut self, denoiser: &Denoiser, opts: &RenderOptions) {
        let result = denoiser.denoise_sums(&self.acc, opts.threads);
        if let Ok(d) = &result {
            self.stats.denoise_seconds = Some(d.seconds);
            self.stats.denoiser = Some(d.denoiser.clone());
            self.stats.denoiser_library = Some(d.library.to_string());
            if let Some(observer) = &opts.observer {
                observer.denoised(&self.acc, &d.image);
            }
        }
        self.denoised = Some(result);
    }
}

/// The light pass a depository integrator needs: its settings and what it deposits.
fn light_pass_of(plan: &Plan) -> Option<(DepositorySettings, DepositMode)> {
    let mode = match plan.integrator {
        IntegratorKind::Backward => DepositMode::All,
        IntegratorKind::BackAndReg => DepositMode::Caustic,
        _ => return None,
    };
    plan.depositories.map(|d| (d, mode))
}

/// Refuses, before any work, depositories that may not fit in this machine's memory.
fn check_depository_memory(
    world: &World,
    d: &DepositorySettings,
    mode: DepositMode,
) -> Result<(), RenderError> {
    let what = || {
        format!("depositories of {} x {} texels with {} rays per light", d.width, d.height, d.rays_per_light)
    };
    let shortage = MemoryShortage::estimated("", "; use fewer texels or rays");
    Ok(shortage.check(what, memory_bound(world, d, mode))?)
}

/// What a render holds between its passes: the sums of the passes completed, and the
/// time and passes that a checkpoint recorded of earlier runs.
struct Progress {
    acc: Accumulator,
    light: LightPassStats,
    deps: Option<Depositories>,
    /// Path guiding's distributions, learned from the passes completed.
    guide: Option<Guide>,
    /// Passes completed, by this run and the runs it resumed.
    done: usize,
    /// Rendering time of the runs it resumed.
    earlier_seconds: f64,
    /// Whether passes were completed since the last checkpoint was saved.
    unsaved: bool,
}

/// Counts a run resumed with, so that its statistics count only its own work.
#[derive(Clone, Copy)]
struct Resumed {
    passes: usize,
    spp: u64,
    /// Camera samples over the image.
    samples: u64,
    rays: u64,
    light: LightPassStats,
}

impl Progress {
    /// Nothing rendered yet: an empty film, and empty depositories if the integrator has them.
    fn new(
        world: &World,
        plan: &Plan,
        keep: Keep,
        light: Option<(DepositorySettings, DepositMode)>,
        guided: bool,
    ) -> Progress {
        Progress {
            acc: Accumulator::keeping(plan.width, plan.height, keep),
            light: LightPassStats::default(),
            deps: light.map(|(d, _)| Depositories::new(Layout::new(&world.geometry, d.width, d.height))),
            guide: guided.then(|| new_guide(world)),
            done: 0,
            earlier_seconds: 0.0,
            unsaved: false,
        }
    }

    /// Takes over the state saved in `ck`, if it exists and was saved for this render.
    fn resume(
        &mut self,
        ck: &CheckpointOptions,
        fingerprint: &Fingerprint,
        subset: Subset,
        schedule: &Schedule,
    ) -> Result<(), RenderError> {
        let Some(saved) = crate::checkpoint::resume(&ck.path, fingerprint, subset, schedule)? else {
            return Ok(());
        };
        self.acc = saved.acc;
        self.light = saved.light;
        self.done = saved.passes_done as usize;
        self.earlier_seconds = saved.seconds;
        if let (Some(deps), Some(sd)) = (self.deps.as_mut(), saved.deps) {
            deps.restore(sd.flux.into_iter().collect(), sd.paths);
        }
        if self.guide.is_some() {
            self.guide = saved.guide;
        }
        Ok(())
    }

    /// The counts this run starts from.
    fn resumed(&self) -> Resumed {
        Resumed {
            passes: self.done,
            spp: self.acc.samples,
            samples: self.acc.total_samples(),
            rays: self.acc.counters.rays,
            light: self.light,
        }
    }

    /// Writes a checkpoint of this state, `seconds` of rendering in all.
    fn save(
        &mut self,
        ck: &CheckpointOptions,
        fingerprint: &Fingerprint,
        subset: Subset,
        seconds: f64,
    ) -> Result<(), RenderError> {
        View {
            kind: Kind::Checkpoint,
            fingerprint,
            subset,
            passes_done: self.done as u32,
            seconds,
            acc: &self.acc,
            light: self.light,
            deps: self.deps.as_ref().map(|d| (d.paths(), d.flux())),
            guide: self.guide.as_ref(),
        }
        .save(&ck.path)?;
        self.unsaved = false;
        Ok(())
    }
}

/// A guide that knows nothing yet, over the scene's box, its records' weights scaled by
/// the brightest emitted radiance.
fn new_guide(world: &World) -> Guide {
    let bounds = world.geometry.scene_bounds();
    let brightest =
        world.materials.iter().map(|m| crate::base::color::average(m.emission)).fold(0.0f32, f32::max);
    Guide::new(bounds, brightest)
}

/// The scene's world at the plan's resolution, with the sample count of the options.
fn world_of(loaded: &LoadedScene, opts: &RenderOptions, plan: &Plan) -> World {
    let mut world = World::with_light_sampler(loaded, plan.width, plan.height, plan.path, opts.light_sampler);
    if let Some(n) = opts.samples_per_cell {
        world.settings.samples_per_cell = n;
    }
    world
}

/// The fingerprint of the render `plan` of `loaded` makes in `world` with `schedule`.
fn fingerprint_of(
    loaded: &LoadedScene,
    opts: &RenderOptions,
    plan: &Plan,
    world: &World,
    schedule: &Schedule,
) -> Fingerprint {
    Fingerprint::new(
        loaded,
        plan.width,
        plan.height,
        world.settings.samples_per_cell,
        plan.path,
        plan.integrator,
        plan.depositories,
        opts.seed,
        schedule.len() as u32,
    )
    .with_outputs(kept_aovs(opts), plan.sampling)
    .with_light_tree(world.lights.uses_tree())
}

/// Whether this render's camera paths are guided: the regular tracer's (without
/// depositories), where asked or where `auto`'s rule says it pays.
fn guiding_of(mode: GuidingMode, plan: &Plan, world: &World) -> bool {
    if plan.integrator != IntegratorKind::Regular {
        return false;
    }
    match mode {
        GuidingMode::On => true,
        GuidingMode::Off => false,
        GuidingMode::Auto => crate::integrator::path::guiding_pays(world),
    }
}

fn render_planned(
    loaded: &LoadedScene,
    opts: &RenderOptions,
    plan: &Plan,
    threads: usize,
) -> Result<Rendered, RenderError> {
    let t0 = Instant::now();
    let world = world_of(loaded, opts, plan);
    let bvh_seconds = t0.elapsed().as_secs_f64();
    let light = light_pass_of(plan);
    if let Some((d, mode)) = light {
        check_depository_memory(&world, &d, mode)?;
    }
    let t1 = Instant::now();
    // Each pass renders its samples and, for the depository integrators, first traces
    // its share of the light paths, so any prefix of passes is a valid image.
    let largest = if opts.target_error.is_some() { LARGEST_TARGET_PASS } else { LARGEST_PASS };
    let schedule = Schedule::with_largest_pass(plan.spp, light.map(|(d, _)| d.rays_per_light), largest);
    let guided = guiding_of(opts.guiding, plan, &world);
    let fingerprint = fingerprint_of(loaded, opts, plan, &world, &schedule).with_guiding(guided);
    let mut progress = Progress::new(&world, plan, crate::checkpoint::keep_of(&fingerprint), light, guided);
    if let Some(ck) = &opts.checkpoint {
        progress.resume(ck, &fingerprint, opts.subset, &schedule)?;
    }
    let resumed = progress.resumed();
    let strategies = opts
        .strategy_images
        .as_ref()
        .map(|_| std::sync::Arc::new(StrategyImages::new(plan.width, plan.height)));
    let passes =
        Passes { world: &world, opts, plan, schedule: &schedule, fingerprint: &fingerprint, light, t1 };
    let stop = passes.run(&mut progress, strategies.as_ref())?;
    let render_seconds = t1.elapsed().as_secs_f64();
    // Whatever ended the render, the checkpoint gets the passes completed so far; a
    // finished render keeps a complete checkpoint, so that running the command again
    // writes the image without rendering anything.
    if let Some(ck) = &opts.checkpoint
        && progress.unsaved
    {
        progress.save(ck, &fingerprint, opts.subset, progress.earlier_seconds + render_seconds)?;
    }
    if let (Some(dir), Some(deps)) = (&opts.dump_depositories, &progress.deps) {
        dump_depositories(deps, world.geometry.prims.len(), dir)?;
    }
    if let (Some(dir), Some(images)) = (&opts.strategy_images, &strategies) {
        images.write(dir, progress.acc.samples)?;
    }
    let guide_regions = progress.guide.as_ref().map_or(0, |g| g.regions() as u64);
    let (acc, light_stats) = (progress.acc, progress.light);
    let pixels = plan.width as u64 * plan.height as u64;
    let stats = RenderStats {
        bvh_seconds,
        triangles: (0..world.geometry.prims.len()).map(|i| world.geometry.triangle_count(i) as u64).sum(),
        geometry_bytes: (world.geometry.memory_bytes() + world.bvh.memory_bytes()) as u64,
        render_seconds,
        samples_per_pixel: acc.samples,
        samples: acc.total_samples() - resumed.samples,
        rays: acc.counters.rays - resumed.rays + light_stats.rays - resumed.light.rays,
        light_paths: light_stats.paths - resumed.light.paths,
        deposits: light_stats.deposits - resumed.light.deposits,
        dropped: acc.counters.dropped,
        width: plan.width,
        height: plan.height,
        integrator: plan.integrator.name(),
        light_sampler: if world.lights.uses_tree() { "tree" } else { "power" },
        guiding: if guided { "on" } else { "off" },
        guide_regions,
        max_depth: plan.path.max_depth,
        russian_roulette: plan.path.russian_roulette,
        seed: opts.seed,
        threads,
        isa: world.bvh.isa().name(),
        passes_done: progress.done as u32,
        passes: schedule.len() as u32,
        resumed_passes: resumed.passes as u32,
        resumed_samples_per_pixel: resumed.spp,
        target_samples_per_pixel: schedule.samples_before(schedule.len(), opts.subset),
        stop,
        target_error: opts.target_error,
        error_estimate: estimate(&acc).map(|e| e.image),
        mean_samples_per_pixel: acc.total_samples() as f64 / pixels.max(1) as f64,
        sampling: plan.sampling.describe(),
        // The denoiser's, filled in after the render.
        ..Default::default()
    };
    let seconds = progress.earlier_seconds + render_seconds;
    Ok(Rendered { acc, stats, fingerprint, subset: opts.subset, seconds, light: light_stats, denoised: None })
}

/// The pass loop of one render.
struct Passes<'a> {
    world: &'a World,
    opts: &'a RenderOptions,
    plan: &'a Plan,
    schedule: &'a Schedule,
    fingerprint: &'a Fingerprint,
    light: Option<(DepositorySettings, DepositMode)>,
    /// When rendering started (after the world was built).
    t1: Instant,
}

impl Passes<'_> {
    /// Renders the passes `progress` has not done yet, saving checkpoints as asked,
    /// until all are done, the time limit leaves no room for the next, or a stop is
    /// requested. A pass in progress when the render stops is discarded.
    fn run(
        &self,
        progress: &mut Progress,
        strategies: Option<&std::sync::Arc<StrategyImages>>,
    ) -> Result<StopReason, RenderError> {
        let (world, opts, plan) = (self.world, self.opts, self.plan);
        let tiles = plan.width.div_ceil(crate::render::TILE) as u64
            * plan.height.div_ceil(crate::render::TILE) as u64;
        let work: u64 = self.schedule.passes[progress.done..]
            .iter()
            .map(|p| {
                let cam = if opts.subset.samples_in(p.samples.clone()).is_empty() { 0 } else { tiles };
                cam + if self.light.is_some() { light_jobs_in(world, &p.light) } else { 0 }
            })
            .sum();
        let sink = opts.progress.as_deref();
        if let Some(p) = sink {
            p.start(work);
        }
        let monitor = PassMonitor { progress: sink, stop: &opts.stop };
        let stop = self.run_with(progress, strategies, &monitor);
        if let Some(p) = sink {
            p.finish();
        }
        stop
    }

    /// The loop of [`Passes::run`], which tells the progress sink it ended however it
    /// ends.
    fn run_with(
        &self,
        progress: &mut Progress,
        strategies: Option<&std::sync::Arc<StrategyImages>>,
        monitor: &PassMonitor,
    ) -> Result<StopReason, RenderError> {
        let (opts, plan) = (self.opts, self.plan);
        let resumed = progress.done;
        let mut budget = opts.time_limit.map(PassTimer::new);
        let mut last_save = Instant::now();
        let mut est = estimate(&progress.acc);
        loop {
            if let (Some(target), Some(e)) = (opts.target_error, &est)
                && e.image <= target
            {
                return Ok(StopReason::TargetError);
            }
            if progress.done >= self.schedule.len() {
                return Ok(StopReason::Complete);
            }
            let pass = &self.schedule.passes[progress.done];
            let set = opts.subset.samples_in(pass.samples.clone());
            let active = match plan.sampling {
                Sampling::Adaptive { target_error } => {
                    Some(active_pixels(&progress.acc, est.as_ref(), target_error))
                }
                _ => None,
            };
            let pixels = active
                .as_ref()
                .map_or(plan.width as u64 * plan.height as u64, |a| a.iter().filter(|&&x| x).count() as u64);
            // The light of this pass may already be in the depositories: a checkpoint
            // saved after a light pass whose camera pass was interrupted.
            let light_todo = match &progress.deps {
                Some(d) if d.paths() < pass.light.end => pass.light.clone(),
                _ => 0..0,
            };
            let light_count = (light_todo.end - light_todo.start) * self.world.lights.len() as u64;
            if opts.stop.requested() {
                return Ok(StopReason::Interrupted);
            }
            if let Some(b) = &budget
                && progress.done > resumed
                && !b.fits(light_count, set.len() * pixels)
            {
                return Ok(StopReason::TimeLimit);
            }
            let t_pass = Instant::now();
            if !self.light_pass(progress, light_todo, monitor) {
                return Ok(StopReason::Interrupted);
            }
            let t_light = t_pass.elapsed().as_secs_f64();
            // Strategy images of this pass alone, added to the totals only when it
            // completes, so that an interrupted pass leaves them out like it leaves out
            // the image.
            let pass_strategies =
                strategies.map(|_| std::sync::Arc::new(StrategyImages::new(plan.width, plan.height)));
            let trains = self.trains(progress.done);
            let camera = CameraPass {
                set: &set,
                active: active.as_deref(),
                strategies: pass_strategies.clone(),
                trains,
            };
            if !set.is_empty() && !self.camera_pass(progress, camera, monitor)? {
                if let Some(g) = progress.guide.as_mut() {
                    g.forget_pass();
                }
                return Ok(StopReason::Interrupted);
            }
            if let (Some(g), true) = (progress.guide.as_mut(), trains) {
                g.refine(pass.samples.end - pass.samples.start);
            }
            if let (Some(total), Some(pass)) = (strategies, &pass_strategies) {
                total.merge(pass);
            }
            if let Some(b) = budget.as_mut() {
                let t_camera = t_pass.elapsed().as_secs_f64() - t_light;
                b.record(light_count, t_light, set.len() * pixels, t_camera);
            }
            progress.done += 1;
            progress.unsaved = true;
            est = estimate(&progress.acc);
            self.report(progress, est.as_ref());
            if let Some(ck) = &opts.checkpoint
                && last_save.elapsed() >= ck.interval
                && progress.done < self.schedule.len()
            {
                let seconds = progress.earlier_seconds + self.t1.elapsed().as_secs_f64();
                progress.save(ck, self.fingerprint, opts.subset, seconds)?;
                last_save = Instant::now();
            }
        }
    }

    /// Whether pass `k`'s camera paths record into the guide, which learns from them
    /// for the passes after: every pass smaller than the schedule's largest (the
    /// doubling ones), but never the last.
    fn trains(&self, k: usize) -> bool {
        let passes = &self.schedule.passes;
        let largest = passes.iter().map(|p| p.samples.end - p.samples.start).max().unwrap_or(0);
        k + 1 < passes.len() && passes[k].samples.end - passes[k].samples.start < largest
    }

    /// Traces the light paths `todo` of every light into the depositories, if the
    /// integrator has them; false when a stop was requested.
    fn light_pass(&self, progress: &mut Progress, todo: std::ops::Range<u64>, monitor: &PassMonitor) -> bool {
        if let (Some(deps), Some((_, mode))) = (progress.deps.as_mut(), self.light)
            && !todo.is_empty()
        {
            let Some((flux, st)) =
                light_paths(self.world, &deps.layout, mode, self.opts.seed, todo.clone(), monitor)
            else {
                return false;
            };
            deps.add_pass(flux, todo.end);
            progress.light += st;
            progress.unsaved = true;
        }
        true
    }

    /// Tells the observer, if any, what the render holds after a pass.
    fn report(&self, progress: &Progress, est: Option<&ErrorEstimate>) {
        if let Some(observer) = &self.opts.observer {
            observer.pass_done(&PassReport {
                acc: &progress.acc,
                passes_done: progress.done,
                passes: self.schedule.len(),
                error_estimate: est.map(|e| e.image),
            });
        }
    }

    /// Renders the camera samples of one pass into `progress`'s film, with the
    /// integrator of the plan (and the depositories of its light passes); false when a
    /// stop was requested.
    fn camera_pass(
        &self,
        progress: &mut Progress,
        pass: CameraPass,
        monitor: &PassMonitor,
    ) -> Result<bool, RenderError> {
        let (world, plan) = (self.world, self.plan);
        let strategies = pass.strategies;
        let guiding = Guiding { guide: progress.guide.as_ref(), record: pass.trains };
        let integrator: Box<dyn Integrator + '_> = match (plan.integrator, &progress.deps) {
            (IntegratorKind::Regular, _) => Box::new(PathTracer { caustics: None, guiding }),
            (IntegratorKind::Backward, Some(deps)) => Box::new(BackwardCamera { deps }),
            (IntegratorKind::BackAndReg, Some(_)) => {
                Box::new(PathTracer { caustics: progress.deps.as_ref(), guiding: Default::default() })
            }
            (IntegratorKind::Bidirectional, _) => {
                Box::new(Bidirectional { strategies, ..Default::default() })
            }
            _ => return Err(RenderError::NoDepositories(plan.integrator.name())),
        };
        let seed = self.opts.seed;
        Ok(render_pixels(world, integrator.as_ref(), seed, pass.set, pass.active, &mut progress.acc, monitor))
    }
}

/// The camera side of one pass: its samples, the pixels that get them (None: all),
/// and where to record the strategies' contributions.
struct CameraPass<'a> {
    set: &'a SampleSet,
    active: Option<&'a [bool]>,
    strategies: Option<std::sync::Arc<StrategyImages>>,
    /// Whether its paths record into the guide.
    trains: bool,
}

/// Predicts the time of the next pass from the passes so far, for a time limit.
struct PassTimer {
    limit: TimeLimit,
    /// Seconds per light path and per camera sample, measured (None: none yet).
    light_rate: Option<f64>,
    camera_rate: Option<f64>,
}

impl PassTimer {
    fn new(limit: TimeLimit) -> PassTimer {
        PassTimer { limit, light_rate: None, camera_rate: None }
    }

    /// Records a pass that traced `light` light paths in `light_s` seconds and
    /// rendered `camera` samples in `camera_s`. The latest pass counts most: it is the
    /// largest so far, and the closest in kind to the next one.
    fn record(&mut self, light: u64, light_s: f64, camera: u64, camera_s: f64) {
        if light > 0 {
            self.light_rate = Some(light_s / light as f64);
        }
        if camera > 0 {
            self.camera_rate = Some(camera_s / camera as f64);
        }
    }

    /// Whether a pass of `light` light paths and `camera` samples may start.
    fn fits(&self, light: u64, camera: u64) -> bool {
        let elapsed = self.limit.start.elapsed().as_secs_f64();
        let predicted =
            light as f64 * self.light_rate.unwrap_or(0.0) + camera as f64 * self.camera_rate.unwrap_or(0.0);
        elapsed < self.limit.seconds && elapsed + predicted <= self.limit.seconds * (1.0 + TIME_LIMIT_SLACK)
    }
}

/// Writes each shape's depository (irradiance per texel, linear PFM) into `dir`:
/// `shape{i}-outside.pfm` and `shape{i}-inside.pfm`, for the sides that received light.
fn dump_depositories(deps: &Depositories, shapes: usize, dir: &std::path::Path) -> Result<(), RenderError> {
    crate::base::fs::create_dir_all(dir)?;
    for i in 0..shapes {
        for (outside, side) in [(true, "outside"), (false, "inside")] {
            if let Some(img) = deps.image(i, outside) {
                img.write(&dir.join(format!("shape{i}-{side}.pfm")))?;
            }
        }
    }
    Ok(())
}
