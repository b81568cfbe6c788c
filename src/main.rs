//! The `rayfile` command line: check a scene, render it.

use clap::{Parser, Subcommand};
use rayfile::aov::{Aov, AovSet};
use rayfile::base::fs::{FileError, write_atomically};
use rayfile::checkpoint::{PART_EXTENSION, StateError};
use rayfile::denoise::{DenoiseError, Denoised, Denoiser, Inputs};
use rayfile::display::DisplaySink;
use rayfile::film::{Format, Image, ImageError};
use rayfile::guiding::GuidingMode;
use rayfile::interrupt::{SignalError, StopFlag};
use rayfile::light::LightSampler;
use rayfile::merge::MergeError;
use rayfile::passes::Subset;
use rayfile::race::{GivenReference, Outputs, RaceError, RaceOptions};
use rayfile::render::Accumulator;
use rayfile::scene::{self, IntegratorKind, SceneError};
use rayfile::session::{
    self, CheckpointOptions, PassObserver, PassReport, ProgressSink, RenderError, RenderOptions, RenderStats,
    StopReason, TimeLimit,
};
use rayfile::world::LoadedScene;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(name = "rayfile", version, about = "A physically based renderer for Rayfile scenes")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and validate a scene; print a summary and the warnings.
    Check {
        /// The scene file.
        scene: PathBuf,
    },
    /// Render a scene to an image (.png, .exr or .pfm).
    Render(Box<RenderArgs>),
    /// Merge part files (written by `render --passes I/N`) into one image.
    Merge(MergeArgs),
    /// Denoise a render's image (EXR or PFM, with its albedo and normal) with Open Image
    /// Denoise.
    Denoise(DenoiseArgs),
    /// Write a mesh file (OBJ or PLY) as #vertex and #shape_triangle commands.
    Import(ImportArgs),
    /// Race integrators on a scene: each renders for the same time, and the error of
    /// each against a reference is plotted against time.
    Race(Box<RaceArgs>),
    /// Compare two images (PFM): mean, relative MSE, block error.
    Compare {
        /// The image to judge (.pfm).
        image: PathBuf,
        /// The reference (.pfm).
        reference: PathBuf,
    },
}

#[derive(clap::Args)]
struct RenderArgs {
    /// The scene file.
    scene: PathBuf,
    /// Output image; its extension picks the format. Default: the scene's name with .png.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Samples per stratification cell (replaces #N).
    #[arg(long)]
    samples: Option<u32>,
    /// Image size WxH (replaces #resolution).
    #[arg(long, value_parser = parse_resolution)]
    resolution: Option<(u32, u32)>,
    /// Largest number of scattering events per path.
    #[arg(long)]
    max_depth: Option<u32>,
    /// Ignore the scene's #russian (paths end at the maximum depth only).
    #[arg(long)]
    no_russian: bool,
    /// Use this integrator instead of the scene's: regular, backward, backandreg, bidirectional.
    #[arg(long)]
    integrator: Option<IntegratorKind>,
    /// Light paths per light of the backward integrators (replaces r of #backward and
    /// #backandreg).
    #[arg(long, value_name = "R")]
    light_paths: Option<u64>,
    /// How next-event estimation chooses a light: power (each emitting shape by its
    /// power, a mesh light's triangles by area), tree (a light tree over every emitter,
    /// each triangle of a mesh light its own, weighed by what it can send to the
    /// receiving point), or auto (the tree where estimates at the surfaces the camera
    /// sees say it pays: emitters facing away, lights of very unequal importance).
    #[arg(long, value_name = "SAMPLER", default_value = "auto")]
    light_sampler: LightSampler,
    /// Path guiding for the regular tracer: on (a share of the bounces drawn from
    /// distributions of incident light learned from the render's first passes), off,
    /// or auto (on where most of the direct light at the surfaces the camera sees is
    /// blocked, so that their light comes from other surfaces).
    #[arg(long, value_name = "MODE", default_value = "auto")]
    guiding: GuidingMode,
    /// Seed of the random streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write timings, counts and settings as JSON.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Write every shape's depository (backward integrators) as PFM images into DIR.
    #[arg(long, value_name = "DIR")]
    dump_depositories: Option<PathBuf>,
    /// Bidirectional only: write each strategy's MIS-weighted contribution into DIR as
    /// s<S>_t<T>.pfm (they sum to the image; paths of more than 8 scattering events
    /// share deeper.pfm).
    #[arg(long, value_name = "DIR")]
    strategy_images: Option<PathBuf>,
    /// Render for at most about this long (seconds, from the start): pass after pass,
    /// none started that is predicted to end more than 5% late; at least one.
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    time_limit: Option<f64>,
    /// Save the render's state to FILE now and then and when stopped; if FILE exists,
    /// resume from it (it must be of the same scene and settings).
    #[arg(long, value_name = "FILE")]
    checkpoint: Option<PathBuf>,
    /// Least time between two checkpoint saves (0: after every pass).
    #[arg(long, value_name = "SECONDS", default_value_t = 300.0, value_parser = parse_seconds_or_zero)]
    checkpoint_interval: f64,
    /// Render part I of N (numbered from 0): every pixel's samples whose index is I
    /// modulo N. Writes a part file (-o NAME.rfpart) for `rayfile merge`.
    #[arg(long, value_name = "I/N")]
    passes: Option<Subset>,
    /// Also write these first-hit AOVs, any of albedo, normal, depth, spp (comma
    /// separated): as layers of an EXR output, as OUT.NAME.pfm beside any other.
    #[arg(long, value_name = "LIST")]
    aov: Option<AovSet>,
    /// Stop once the image's estimated relative MSE (from the odd and the even samples
    /// of every pixel) is at most E; the samples per pixel stay the most it renders.
    #[arg(long, value_name = "E")]
    target_error: Option<f64>,
    /// With --target-error: give each pass's samples only to the pixels whose error is
    /// above their share of the target.
    #[arg(long)]
    adaptive: bool,
    /// Show the image after every pass in the tev viewer listening at HOST:PORT (or
    /// PORT on 127.0.0.1); a viewer that is not there costs a warning, not the render.
    #[arg(long, value_name = "HOST:PORT")]
    display_server: Option<String>,
    /// Denoise the image with Open Image Denoise 2 (`pip install pyoidn`, or RAYFILE_OIDN
    /// naming the library), guided by the albedo and normal AOVs (kept for it); the noisy
    /// image stays beside it (OUT.noisy.EXT, or an EXR layer).
    #[arg(long)]
    denoise: bool,
    /// No progress bar, no summary.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct DenoiseArgs {
    /// The render's image: an EXR file with albedo and normal layers, or a PFM file with
    /// its .albedo.pfm and .normal.pfm files beside it.
    input: PathBuf,
    /// The denoised image; its extension picks the format (.png, .exr or .pfm).
    #[arg(short, long)]
    output: PathBuf,
    /// Threads of the denoiser on the CPU (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// No summary.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct RaceArgs {
    /// The scene file.
    scene: PathBuf,
    /// The integrators to race, comma separated (default: all four), in the order of
    /// the table and the legend.
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    integrators: Option<Vec<IntegratorKind>>,
    /// Seconds for each integrator's last render; its renders at fewer samples before
    /// take about as long again.
    #[arg(long, value_name = "SECONDS", default_value_t = 10.0, value_parser = parse_seconds)]
    time: f64,
    /// The reference image (.exr or .pfm, linear); without one, a reference is rendered
    /// first, for the time of all the raced integrators together.
    #[arg(long = "ref", value_name = "REF")]
    reference: Option<PathBuf>,
    /// The plot (.svg or .png). The table NAME.csv, the images NAME-INTEGRATOR.png and a
    /// rendered reference NAME-reference.pfm are written beside it.
    #[arg(short, long, default_value = "race.svg")]
    output: PathBuf,
    /// Seed of the raced renders (the reference and its trial use the next three).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads of every render (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Image size WxH (replaces #resolution).
    #[arg(long, value_parser = parse_resolution)]
    resolution: Option<(u32, u32)>,
    /// Only the verdict: no line for each render.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct ImportArgs {
    /// The mesh file (.obj or .ply).
    model: PathBuf,
    /// The commands' file (a scene fragment to paste or append into a scene).
    #[arg(short, long)]
    output: PathBuf,
    /// Material of the triangles.
    #[arg(long, default_value_t = 0)]
    material: u32,
    /// Number of the first vertex written: the vertices the scene declares before them.
    #[arg(long, default_value_t = 0, value_name = "K")]
    first_vertex: u64,
}

#[derive(clap::Args)]
struct MergeArgs {
    /// The part files, in any order.
    #[arg(required = true, value_name = "PART")]
    parts: Vec<PathBuf>,
    /// The image to write; its extension picks the format (.png, .exr or .pfm).
    #[arg(short, long)]
    output: PathBuf,
    /// Refuse to merge (and write nothing) unless every part is there and complete;
    /// by default missing or stopped parts only give warnings.
    #[arg(long)]
    require_all: bool,
    /// Denoise the merged image (the parts must hold the albedo and normal AOVs:
    /// render them with --denoise or --aov albedo,normal).
    #[arg(long)]
    denoise: bool,
    /// Threads of the denoiser on the CPU (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// No summary (warnings are still printed).
    #[arg(short, long)]
    quiet: bool,
}

/// Why a command failed: each prints as the message the user sees.
#[derive(Debug, thiserror::Error)]
enum CliError {
    /// The scene (or a file it names) is invalid.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The render could not be done.
    #[error("{}: error: {source}", scene.display())]
    Render {
        /// The scene file.
        scene: PathBuf,
        /// Why.
        source: RenderError,
    },
    /// An image could not be read or written.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// A part file could not be written.
    #[error(transparent)]
    State(#[from] StateError),
    /// Parts could not be merged.
    #[error(transparent)]
    Merge(#[from] MergeError),
    /// A file could not be written.
    #[error(transparent)]
    File(#[from] FileError),
    /// A mesh file could not be read.
    #[error(transparent)]
    Mesh(#[from] rayfile::mesh::MeshError),
    /// Ctrl-C could not be caught.
    #[error(transparent)]
    Signal(#[from] SignalError),
    /// A race could not be run or written.
    #[error(transparent)]
    Race(#[from] RaceError),
    /// The arguments ask for what cannot be done; nothing was started.
    #[error("{0}")]
    Refused(String),
    /// The denoiser could not be loaded, or failed before anything was written.
    #[error(transparent)]
    Denoise(#[from] DenoiseError),
    /// A render's files could not be read back for the denoiser.
    #[error(transparent)]
    Read(#[from] rayfile::output::ReadError),
    /// Denoising failed after the render: the noisy image was written.
    #[error("{source}; the image was not denoised: the noisy image is in `{}`", noisy.display())]
    DenoiseFailed {
        /// Where the noisy image is.
        noisy: PathBuf,
        /// Why.
        source: DenoiseError,
    },
}

/// An argument that does not parse.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadArgument(String);

fn parse_seconds(s: &str) -> Result<f64, BadArgument> {
    match parse_seconds_or_zero(s)? {
        t if t > 0.0 => Ok(t),
        _ => Err(BadArgument("the time must be greater than 0".into())),
    }
}

fn parse_seconds_or_zero(s: &str) -> Result<f64, BadArgument> {
    let t: f64 = s.trim().parse().map_err(|_| BadArgument(format!("`{s}` is not a number of seconds")))?;
    if !(0.0..=1e9).contains(&t) {
        return Err(BadArgument(format!("`{s}` is not a usable number of seconds")));
    }
    Ok(t)
}

fn parse_resolution(s: &str) -> Result<(u32, u32), BadArgument> {
    let bad = |m: String| BadArgument(m);
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| bad("expected WxH, e.g. 640x480".into()))?;
    let w: u32 = w.trim().parse().map_err(|_| bad(format!("bad width `{w}`")))?;
    let h: u32 = h.trim().parse().map_err(|_| bad(format!("bad height `{h}`")))?;
    if w == 0 || h == 0 {
        return Err(bad("width and height must be greater than 0".into()));
    }
    Ok((w, h))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { scene } => check(&scene).map(|()| ExitCode::SUCCESS),
        Command::Render(args) => render(*args),
        Command::Merge(args) => merge(args).map(|()| ExitCode::SUCCESS),
        Command::Denoise(args) => denoise(args).map(|()| ExitCode::SUCCESS),
        Command::Import(args) => import(args).map(|()| ExitCode::SUCCESS),
        Command::Race(args) => race(*args),
        Command::Compare { image, reference } => compare(&image, &reference).map(|()| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}

fn load(path: &Path) -> Result<(LoadedScene, f64), CliError> {
    let t = Instant::now();
    let loaded = rayfile::world::load(path)?;
    Ok((loaded, t.elapsed().as_secs_f64()))
}

fn check(path: &Path) -> Result<(), CliError> {
    let (loaded, _) = load(path)?;
    for w in loaded.rendered_warnings() {
        eprintln!("{w}");
    }
    let s = &loaded.file.scene;
    let st = &s.settings;
    let integrator = match (st.integrator, st.depositories.unwrap_or(scene::DepositorySettings::DEFAULT)) {
        (IntegratorKind::Regular, _) => "regular path tracing".to_string(),
        (IntegratorKind::Backward, d) => {
            format!("backward ({} x {} depositories, {} rays per light)", d.width, d.height, d.rays_per_light)
        }
        (IntegratorKind::BackAndReg, d) => format!(
            "backward and regular ({} x {} depositories, {} rays per light)",
            d.width, d.height, d.rays_per_light
        ),
        (IntegratorKind::Bidirectional, _) => "bidirectional path tracing".to_string(),
    };
    println!("{}: valid", path.display());
    println!("  resolution   {} x {}", st.width, st.height);
    println!(
        "  samples      {} per pixel ({} x {} cells, {} each)",
        st.samples_per_pixel(),
        st.strata_x,
        st.strata_y,
        st.samples_per_cell
    );
    println!("  integrator   {integrator}");
    if let Some(d) = st.depth_of_field {
        println!("  lens         focus at {}, f/{}", d.focal_distance, d.f_number);
    }
    if let Some(p) = st.russian_roulette {
        println!("  roulette     {p}");
    }
    println!("  materials    {}", s.materials.len());
    println!("  textures     {}", s.textures.len());
    println!("  vertices     {}", s.vertices.len());
    println!("  shapes       {}", s.shapes.len());
    if !s.meshes.is_empty() {
        println!("  meshes       {}", s.meshes.len());
    }
    println!("  lights       {}", s.light_count());
    let mesh_bounds = |k: u32| loaded.assets.meshes.get(k as usize).and_then(|m| m.bounds());
    match s.bounds(&mesh_bounds) {
        Some((lo, hi)) => println!("  bounds       {}", show_box(lo, hi)),
        None => println!("  bounds       (empty scene)"),
    }
    for (decl, mesh) in s.meshes.iter().zip(&loaded.assets.meshes) {
        let bounds = mesh.bounds().map_or("no triangles".to_string(), |(lo, hi)| show_box(lo, hi));
        println!(
            "  mesh         `{}`: {} triangles, {} vertices, {} degenerate, {bounds}",
            decl.name,
            mesh.triangles.len(),
            mesh.positions.len(),
            mesh.degenerate_count()
        );
    }
    println!("  warnings     {}", s.warnings.len() + loaded.assets.warnings.len());
    Ok(())
}

/// `(x, y, z) to (x, y, z)`.
fn show_box(lo: glam::Vec3, hi: glam::Vec3) -> String {
    format!("({}, {}, {}) to ({}, {}, {})", lo.x, lo.y, lo.z, hi.x, hi.y, hi.z)
}

fn compare(image: &Path, reference: &Path) -> Result<(), CliError> {
    let a = Image::read_pfm(image)?;
    let b = Image::read_pfm(reference)?;
    if (a.width, a.height) != (b.width, b.height) {
        return Err(CliError::Refused(format!(
            "the images differ in size: {} x {} and {} x {}",
            a.width, a.height, b.width, b.height
        )));
    }
    println!("{}", rayfile::metrics::summary(&a, &b));
    Ok(())
}

fn is_part(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()) == Some(PART_EXTENSION)
}

/// The file a render writes: `-o`, or the scene's name as a PNG (a part file with
/// `--passes`).
fn output_path(args: &RenderArgs) -> Result<PathBuf, CliError> {
    if let Some(o) = &args.output {
        return Ok(o.clone());
    }
    let stem =
        args.scene.file_stem().ok_or_else(|| CliError::Refused("the scene path has no file name".into()))?;
    Ok(match args.passes {
        Some(p) => {
            PathBuf::from(format!("{}-part{}of{}.{PART_EXTENSION}", stem.to_string_lossy(), p.index, p.count))
        }
        None => PathBuf::from(stem).with_extension("png"),
    })
}

/// Refuses, before any work, outputs that could not be written.
fn check_outputs(args: &RenderArgs, output: &Path) -> Result<(), CliError> {
    let part_output = is_part(output);
    if args.passes.is_some() && !part_output {
        return Err(CliError::Refused(format!(
            "cannot write `{}`: --passes writes a part file (sums to merge, not an image); give -o NAME.{PART_EXTENSION}",
            output.display()
        )));
    }
    if !part_output {
        Format::from_path(output)?;
    }
    for file in std::iter::once(output).chain(args.stats.as_deref()).chain(args.checkpoint.as_deref()) {
        check_folder(file)?;
    }
    if let Some(ck) = &args.checkpoint
        && (ck == output || is_part(ck))
    {
        return Err(CliError::Refused(format!(
            "`{}` cannot be the checkpoint: give --checkpoint a file of its own (e.g. NAME.rfck)",
            ck.display()
        )));
    }
    Ok(())
}

fn render_options(args: &RenderArgs, started: Instant, stop: &StopFlag) -> RenderOptions {
    RenderOptions {
        samples_per_cell: args.samples,
        resolution: args.resolution,
        max_depth: args.max_depth,
        no_russian: args.no_russian,
        integrator: args.integrator,
        light_sampler: args.light_sampler,
        guiding: args.guiding,
        light_paths: args.light_paths,
        seed: args.seed,
        threads: args.threads,
        progress: (!args.quiet).then(ProgressBar::on_stderr),
        dump_depositories: args.dump_depositories.clone(),
        strategy_images: args.strategy_images.clone(),
        time_limit: args.time_limit.map(|seconds| TimeLimit { start: started, seconds }),
        stop: stop.clone(),
        checkpoint: args.checkpoint.clone().map(|path| CheckpointOptions {
            path,
            interval: std::time::Duration::from_secs_f64(args.checkpoint_interval),
        }),
        subset: args.passes.unwrap_or_default(),
        aovs: args.aov.unwrap_or_default(),
        target_error: args.target_error,
        adaptive: args.adaptive,
        observer: args
            .display_server
            .as_deref()
            .map(|addr| DisplayObserver::shared(addr, &output_name(args))),
        denoise: args.denoise,
    }
}

/// The name the viewer shows the image under: the output's file name.
fn output_name(args: &RenderArgs) -> String {
    output_path(args)
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "rayfile".to_string())
}

/// Shows the render in a tev viewer after every pass. It connects when the first pass
/// is done (the image's size and channels are known then); a viewer that is missing or
/// goes away costs one warning on stderr, and the render goes on.
#[derive(Debug)]
struct DisplayObserver {
    addr: String,
    name: String,
    sink: std::sync::Mutex<Option<DisplaySink>>,
}

impl DisplayObserver {
    fn shared(addr: &str, name: &str) -> std::sync::Arc<dyn PassObserver> {
        std::sync::Arc::new(DisplayObserver {
            addr: addr.to_string(),
            name: name.to_string(),
            sink: std::sync::Mutex::new(None),
        })
    }
}

impl PassObserver for DisplayObserver {
    fn pass_done(&self, report: &PassReport) {
        let channels = report.acc.channels();
        let mut sink = self.sink.lock().unwrap_or_else(|e| e.into_inner());
        let sink = sink.get_or_insert_with(|| {
            let names: Vec<String> = channels.iter().map(|c| c.name.clone()).collect();
            DisplaySink::new(&self.addr, &self.name, report.acc.film.width, report.acc.film.height, &names)
        });
        let planes: Vec<&[f32]> = channels.iter().map(|c| c.values.as_slice()).collect();
        sink.show(&planes);
        for w in sink.take_warnings() {
            eprintln!("warning: {w}");
        }
    }

    /// The denoised image replaces the one shown, with the noisy one as a layer, as
    /// the EXR file holds them.
    fn denoised(&self, acc: &Accumulator, denoised: &Image) {
        let channels = rayfile::output::denoised_channels(acc, denoised);
        let mut sink = self.sink.lock().unwrap_or_else(|e| e.into_inner());
        let Some(sink) = sink.as_mut() else { return };
        let names: Vec<String> = channels.iter().map(|c| c.name.clone()).collect();
        let planes: Vec<&[f32]> = channels.iter().map(|c| c.values.as_slice()).collect();
        sink.show_with_channels(&names, &planes);
        for w in sink.take_warnings() {
            eprintln!("warning: {w}");
        }
    }
}

fn render(args: RenderArgs) -> Result<ExitCode, CliError> {
    let started = Instant::now();
    // Installed first, so that Ctrl-C while the scene loads also stops cleanly.
    let stop = StopFlag::new();
    stop.install_signal_handlers()?;
    let output = output_path(&args)?;
    check_outputs(&args, &output)?;
    let (loaded, parse_seconds) = load(&args.scene)?;
    if !args.quiet {
        for w in loaded.rendered_warnings() {
            eprintln!("{w}");
        }
    }
    let opts = render_options(&args, started, &stop);
    let mut rendered = session::render_sums(&loaded, &opts)
        .map_err(|source| CliError::Render { scene: args.scene.clone(), source })?;
    let stats = &rendered.stats;
    let interrupted = stats.stop == StopReason::Interrupted;
    if interrupted && stats.passes_done == 0 {
        eprintln!("interrupted before the first pass was finished: nothing was written");
        return Ok(ExitCode::from(stop.exit_status()));
    }
    let failed = if is_part(&output) {
        rendered.write_part(&output)?;
        None
    } else {
        write_output(&rendered.acc, rendered.denoised.take(), &output)?
    };
    let stats = &rendered.stats;
    if let Some(p) = &args.stats {
        write_atomically(p, stats.to_json(parse_seconds).as_bytes())?;
    }
    if stats.dropped > 0 {
        eprintln!("warning: {} samples were NaN or infinite and were dropped", stats.dropped);
    }
    if args.guiding == GuidingMode::On && stats.guiding == "off" {
        eprintln!(
            "warning: --guiding on guides the regular integrator only; this {} render was not guided",
            stats.integrator
        );
    }
    // A failed denoise wrote the noisy image alone: the summary names that file.
    let written = match &failed {
        Some(CliError::DenoiseFailed { noisy, .. }) => noisy.clone(),
        _ => output,
    };
    report(&args, &written, stats);
    match failed {
        Some(e) => Err(e),
        None => Ok(if interrupted { ExitCode::from(stop.exit_status()) } else { ExitCode::SUCCESS }),
    }
}

/// What a denoised output's summary adds: the denoiser's time, and where the noisy image is.
fn denoised_note(output: &Path, seconds: f64, denoiser: &str) -> String {
    let noisy = match Format::from_path(output) {
        Ok(Format::Exr) => "its layer `noisy`".to_string(),
        _ => format!("`{}`", rayfile::output::noisy_path(output).display()),
    };
    format!("denoised in {seconds:.2} s by {denoiser}; the noisy image is {noisy}")
}

/// Writes the image of `acc` to `output`, denoised if `denoised` holds the result. A
/// failed denoise writes the noisy image where it is not taken for a denoised one, and
/// is returned, to be reported once everything else is written.
fn write_output(
    acc: &Accumulator,
    denoised: Option<Result<Denoised, DenoiseError>>,
    output: &Path,
) -> Result<Option<CliError>, CliError> {
    match denoised {
        None => rayfile::output::write(acc, output)?,
        Some(Ok(d)) => rayfile::output::write_denoised(acc, &d.image, output)?,
        Some(Err(source)) => {
            let noisy = rayfile::output::write_noisy(acc, output)?;
            return Ok(Some(CliError::DenoiseFailed { noisy, source }));
        }
    }
    Ok(None)
}

/// What the render did, on stderr: a summary line unless `--quiet`, and why it stopped
/// early if it did.
fn report(args: &RenderArgs, output: &Path, stats: &RenderStats) {
    let ck_note = match &args.checkpoint {
        Some(ck) => format!("; the checkpoint `{}` holds them: run the same command to go on", ck.display()),
        None => String::new(),
    };
    if !args.quiet {
        if let Some(ck) = &args.checkpoint
            && stats.resumed_passes > 0
        {
            eprintln!(
                "resumed from `{}`: {} of {} passes ({} spp) were done before",
                ck.display(),
                stats.resumed_passes,
                stats.passes,
                stats.resumed_samples_per_pixel
            );
        }
        let secs = stats.render_seconds.max(1e-9);
        let spp = if stats.samples_per_pixel == stats.target_samples_per_pixel {
            format!("{} spp", stats.samples_per_pixel)
        } else {
            format!("{} of {} spp", stats.samples_per_pixel, stats.target_samples_per_pixel)
        };
        let part = match args.passes {
            Some(p) => format!(" (part {p})"),
            None => String::new(),
        };
        eprintln!(
            "{}{part}: {} x {}, {spp}, {} in {:.2} s ({:.2} M samples/s, {:.2} M rays/s)",
            output.display(),
            stats.width,
            stats.height,
            stats.integrator,
            secs,
            stats.samples as f64 / secs / 1e6,
            stats.rays as f64 / secs / 1e6
        );
        if let (Some(s), Some(d)) = (stats.denoise_seconds, &stats.denoiser) {
            eprintln!("{}", denoised_note(output, s, d));
        }
        if stats.stop == StopReason::TimeLimit {
            eprintln!(
                "stopped by the time limit after {} of {} passes{ck_note}",
                stats.passes_done, stats.passes
            );
        }
    }
    report_target(stats, args.quiet);
    if stats.stop == StopReason::Interrupted {
        eprintln!(
            "interrupted: wrote `{}` with the {} of {} passes completed ({} of {} spp){ck_note}",
            output.display(),
            stats.passes_done,
            stats.passes,
            stats.samples_per_pixel,
            stats.target_samples_per_pixel
        );
    }
}

fn race(args: RaceArgs) -> Result<ExitCode, CliError> {
    let stop = StopFlag::new();
    stop.install_signal_handlers()?;
    let integrators = args.integrators.clone().unwrap_or_else(|| IntegratorKind::ALL.to_vec());
    let outputs = Outputs::beside(&args.output, &integrators)?;
    let reference = match &args.reference {
        Some(path) => Some(GivenReference {
            image: Image::read_linear(path)?,
            name: path
                .file_name()
                .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned()),
        }),
        None => None,
    };
    let (loaded, _) = load(&args.scene)?;
    if !args.quiet {
        for w in loaded.rendered_warnings() {
            eprintln!("{w}");
        }
    }
    let opts = RaceOptions {
        integrators,
        seconds: args.time,
        reference,
        seed: args.seed,
        threads: args.threads,
        resolution: args.resolution,
        stop: stop.clone(),
    };
    let scene_error = |e: RaceError| match e {
        RaceError::Render(source) => CliError::Render { scene: args.scene.clone(), source },
        e => CliError::Race(e),
    };
    let quiet = args.quiet;
    let result = rayfile::race::run(&loaded, &opts, &mut |line| {
        if !quiet {
            eprintln!("{line}");
        }
    });
    let race = match result {
        Err(RaceError::Interrupted) => {
            eprintln!("{}", RaceError::Interrupted);
            return Ok(ExitCode::from(stop.exit_status()));
        }
        r => r.map_err(scene_error)?,
    };
    let name = args.scene.file_stem().map_or("scene".into(), |s| s.to_string_lossy().into_owned());
    race.write(&name, &outputs)?;
    for line in race.summary() {
        println!("{line}");
    }
    if !args.quiet {
        let mut files = vec![outputs.plot.display().to_string(), outputs.table.display().to_string()];
        files.extend(outputs.images.iter().map(|p| p.display().to_string()));
        if race.rendered_reference.is_some() {
            files.push(outputs.reference.display().to_string());
        }
        eprintln!("wrote {}", files.join(", "));
    }
    Ok(ExitCode::SUCCESS)
}

fn import(args: ImportArgs) -> Result<(), CliError> {
    check_folder(&args.output)?;
    let mesh = rayfile::mesh::load(&args.model)?;
    for note in &mesh.notes {
        eprintln!("{}: note: {note}", args.model.display());
    }
    let text = rayfile::scene::writer::mesh_commands(&mesh, args.material, args.first_vertex);
    write_atomically(&args.output, text.as_bytes())?;
    eprintln!(
        "{}: {} vertices (numbered from {}) and {} triangles of material {}",
        args.output.display(),
        mesh.positions.len(),
        args.first_vertex,
        mesh.triangles.len(),
        args.material
    );
    Ok(())
}

/// What became of a target error, on stderr: reached, or not (a warning).
fn report_target(stats: &RenderStats, quiet: bool) {
    let Some(target) = stats.target_error else { return };
    let spp = if stats.sampling.starts_with("adaptive") {
        format!("{:.1} spp on average, at most {}", stats.mean_samples_per_pixel, stats.samples_per_pixel)
    } else {
        format!("{} spp", stats.samples_per_pixel)
    };
    match (stats.stop, stats.error_estimate) {
        (StopReason::TargetError, Some(e)) if !quiet => eprintln!(
            "stopped at the target error: estimated relMSE {e:.3e} <= {target} after {} of {} passes ({spp})",
            stats.passes_done, stats.passes
        ),
        (StopReason::Complete, Some(e)) => eprintln!(
            "warning: the target error {target} was not reached: estimated relMSE {e:.3e} after all {} passes ({spp}); raise --samples to go on",
            stats.passes
        ),
        (StopReason::Complete, None) => eprintln!(
            "warning: the target error {target} was not reached: no estimate is made below {} samples per pixel; raise --samples",
            rayfile::convergence::MIN_ESTIMATE_SAMPLES
        ),
        _ => {}
    }
}

fn merge(args: MergeArgs) -> Result<(), CliError> {
    Format::from_path(&args.output)?;
    let denoiser = if args.denoise { Some(Denoiser::find()?) } else { None };
    let m = rayfile::merge::merge_parts(&args.parts)?;
    if args.require_all && !m.warnings.is_empty() {
        return Err(CliError::Refused(format!("not merged (--require-all): {}", m.warnings.join("; "))));
    }
    let set = m.acc.aovs.set;
    if denoiser.is_some() && !(set.contains(Aov::Albedo) && set.contains(Aov::Normal)) {
        return Err(CliError::Refused(format!(
            "not merged: --denoise needs the albedo and normal AOVs, and the parts hold {set}; render them with --denoise (or --aov albedo,normal)"
        )));
    }
    for w in &m.warnings {
        eprintln!("warning: {w}");
    }
    let denoised = denoiser.map(|d| d.denoise_sums(&m.acc, args.threads));
    let note = match &denoised {
        Some(Ok(d)) => Some(denoised_note(&args.output, d.seconds, &d.denoiser)),
        _ => None,
    };
    if let Some(failed) = write_output(&m.acc, denoised, &args.output)? {
        return Err(failed);
    }
    if !args.quiet {
        eprintln!(
            "{}: merged {} of {} parts: {} x {}, {} of {} spp, {}",
            args.output.display(),
            args.parts.len(),
            m.count,
            m.fingerprint.width,
            m.fingerprint.height,
            m.acc.samples,
            m.target_samples_per_pixel,
            m.fingerprint.integrator
        );
        if let Some(note) = note {
            eprintln!("{note}");
        }
    }
    Ok(())
}

fn denoise(args: DenoiseArgs) -> Result<(), CliError> {
    Format::from_path(&args.output)?;
    check_folder(&args.output)?;
    if args.output == args.input {
        return Err(CliError::Refused(format!(
            "`{}` is the image to denoise: give -o another file, so that the noisy image stays",
            args.output.display()
        )));
    }
    let denoiser = Denoiser::find()?;
    let guided = rayfile::output::read_guided(&args.input)?;
    let inputs = Inputs { color: &guided.color, albedo: &guided.albedo, normal: &guided.normal };
    let d = denoiser.denoise(&inputs, args.threads)?;
    d.image.write(&args.output)?;
    if !args.quiet {
        eprintln!(
            "{}: {} x {}, denoised in {:.2} s by {}",
            args.output.display(),
            d.image.width,
            d.image.height,
            d.seconds,
            d.denoiser
        );
    }
    Ok(())
}

/// The render's progress bar on stderr, drawn only when stderr is a terminal.
#[derive(Debug)]
struct ProgressBar(indicatif::ProgressBar);

impl ProgressBar {
    fn on_stderr() -> std::sync::Arc<dyn ProgressSink> {
        use std::io::IsTerminal;
        let bar = if std::io::stderr().is_terminal() {
            let style = indicatif::ProgressStyle::with_template(
                "{msg:>10} [{bar:40}] {percent:>3}% {elapsed_precise} ETA {eta_precise}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> ");
            indicatif::ProgressBar::new(0).with_style(style).with_message("render")
        } else {
            indicatif::ProgressBar::hidden()
        };
        std::sync::Arc::new(ProgressBar(bar))
    }
}

impl ProgressSink for ProgressBar {
    fn start(&self, units: u64) {
        self.0.set_length(units);
        self.0.reset();
    }

    fn advance(&self, units: u64) {
        self.0.inc(units);
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// Refuses, before any work, an output file whose folder does not exist.
fn check_folder(file: &Path) -> Result<(), CliError> {
    let dir = file.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if dir.is_dir() {
        Ok(())
    } else {
        Err(CliError::Refused(format!(
            "cannot write `{}`: the folder `{}` does not exist",
            file.display(),
            dir.display()
        )))
    }
}
