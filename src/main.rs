//! The `rayfile` command line: check a scene, render it.

use clap::{Parser, Subcommand};
use rayfile::scene;
use rayfile::session::{self, IntegratorChoice, RenderOptions, RenderStats};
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
    Render(RenderArgs),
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
    integrator: Option<IntegratorChoice>,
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
    /// No progress bar, no summary.
    #[arg(short, long)]
    quiet: bool,
}

fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or("expected WxH, e.g. 640x480")?;
    let w: u32 = w.trim().parse().map_err(|_| format!("bad width `{w}`"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("bad height `{h}`"))?;
    if w == 0 || h == 0 {
        return Err("width and height must be greater than 0".into());
    }
    Ok((w, h))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { scene } => check(&scene),
        Command::Render(args) => render(args),
        Command::Compare { image, reference } => compare(&image, &reference),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("{msg}");
            ExitCode::FAILURE
        }
    }
}

fn load(path: &Path) -> Result<(scene::LoadedScene, f64), String> {
    let t = Instant::now();
    let loaded = scene::load(path).map_err(|e| e.to_string())?;
    Ok((loaded, t.elapsed().as_secs_f64()))
}

fn check(path: &Path) -> Result<(), String> {
    let (loaded, _) = load(path)?;
    for w in loaded.rendered_warnings() {
        eprintln!("{w}");
    }
    let s = &loaded.scene;
    let st = &s.settings;
    let integrator = match st.integrator {
        scene::IntegratorKind::Regular => "regular path tracing".to_string(),
        scene::IntegratorKind::Backward(d) => {
            format!("backward ({} x {} depositories, {} rays per light)", d.width, d.height, d.rays_per_light)
        }
        scene::IntegratorKind::BackAndReg(d) => format!(
            "backward and regular ({} x {} depositories, {} rays per light)",
            d.width, d.height, d.rays_per_light
        ),
        scene::IntegratorKind::Bidirectional => "bidirectional path tracing".to_string(),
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
    println!("  lights       {}", s.light_count());
    match s.bounds() {
        Some((lo, hi)) => {
            println!("  bounds       ({}, {}, {}) to ({}, {}, {})", lo.x, lo.y, lo.z, hi.x, hi.y, hi.z)
        }
        None => println!("  bounds       (empty scene)"),
    }
    println!("  warnings     {}", s.warnings.len());
    Ok(())
}

fn compare(image: &Path, reference: &Path) -> Result<(), String> {
    let a = rayfile::film::Image::read_pfm(image)?;
    let b = rayfile::film::Image::read_pfm(reference)?;
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!(
            "the images differ in size: {} x {} and {} x {}",
            a.width, a.height, b.width, b.height
        ));
    }
    println!("{}", rayfile::metrics::summary(&a, &b));
    Ok(())
}

fn render(args: RenderArgs) -> Result<(), String> {
    let output = match &args.output {
        Some(o) => o.clone(),
        None => {
            let stem = args.scene.file_stem().ok_or("the scene path has no file name")?;
            PathBuf::from(stem).with_extension("png")
        }
    };
    // Refuse a bad output name before any work.
    rayfile::film::Format::from_path(&output)?;
    let (loaded, parse_seconds) = load(&args.scene)?;
    if !args.quiet {
        for w in loaded.rendered_warnings() {
            eprintln!("{w}");
        }
    }
    let opts = RenderOptions {
        samples_per_cell: args.samples,
        resolution: args.resolution,
        max_depth: args.max_depth,
        no_russian: args.no_russian,
        integrator: args.integrator,
        seed: args.seed,
        threads: args.threads,
        progress: !args.quiet,
        dump_depositories: args.dump_depositories.clone(),
    };
    let (image, stats) =
        session::render(&loaded, &opts).map_err(|e| format!("{}: error: {e}", args.scene.display()))?;
    image.write(&output)?;
    if let Some(p) = &args.stats {
        rayfile::film::write_atomically(p, stats_json(&stats, parse_seconds).as_bytes())?;
    }
    if stats.dropped > 0 {
        eprintln!("warning: {} samples were NaN or infinite and were dropped", stats.dropped);
    }
    if !args.quiet {
        let secs = stats.render_seconds.max(1e-9);
        eprintln!(
            "{}: {} x {}, {} spp, {} in {:.2} s ({:.2} M samples/s, {:.2} M rays/s)",
            output.display(),
            stats.width,
            stats.height,
            stats.samples_per_pixel,
            stats.integrator,
            secs,
            stats.samples as f64 / secs / 1e6,
            stats.rays as f64 / secs / 1e6
        );
    }
    Ok(())
}

fn stats_json(s: &RenderStats, parse_seconds: f64) -> String {
    let fields = [
        ("parse_seconds", format!("{parse_seconds:.6}")),
        ("bvh_seconds", format!("{:.6}", s.bvh_seconds)),
        ("render_seconds", format!("{:.6}", s.render_seconds)),
        ("samples_per_pixel", s.samples_per_pixel.to_string()),
        ("samples", s.samples.to_string()),
        ("rays", s.rays.to_string()),
        ("light_paths", s.light_paths.to_string()),
        ("deposits", s.deposits.to_string()),
        ("dropped_samples", s.dropped.to_string()),
    ];
    let settings = [
        ("width", s.width.to_string()),
        ("height", s.height.to_string()),
        ("integrator", format!("\"{}\"", s.integrator)),
        ("max_depth", s.max_depth.to_string()),
        ("russian_roulette", s.russian_roulette.to_string()),
        ("seed", s.seed.to_string()),
        ("threads", s.threads.to_string()),
    ];
    let join = |f: &[(&str, String)], indent: &str| {
        f.iter().map(|(k, v)| format!("{indent}\"{k}\": {v}")).collect::<Vec<_>>().join(",\n")
    };
    format!("{{\n{},\n  \"settings\": {{\n{}\n  }}\n}}\n", join(&fields, "  "), join(&settings, "    "))
}
