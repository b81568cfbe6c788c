//! `rayfile race`: which integrator reaches the lowest error on a scene in the same
//! time.
//!
//! Each integrator renders the scene at 1, 2, 4, ... samples per stratification cell,
//! as long as the next render is predicted to take at most half the time given to each,
//! then once more at the samples per cell predicted to take that whole time, so that
//! every integrator's last image took about the same time. Every point of the race is
//! a complete render of its own, the one that `rayfile render` makes with the same
//! integrator, samples per cell, light paths and seed ([`PointSpec::arguments`]): a
//! stopped render's prefix is not such an image, since a pixel's samples are placed in
//! its cells by the total count, and the depository integrators' light passes keep
//! step with it. The time of a point is that render's own (its light and camera passes,
//! as `rayfile render` reports it); its error is measured after it ended, so measuring
//! adds nothing to it. An integrator's renders take about twice the time given to it in
//! all.
//!
//! The backward integrators trace light paths in proportion to camera samples: a point
//! of `n` samples per cell has `ceil(r n / N)` light paths per light, for the scene's
//! `#N` and `r`, so that the light pass grows with the camera pass as it does in the
//! scene's own render (which is the point `n = N`).
//!
//! Without a reference image, one is rendered first, for the time of all the raced
//! integrators together, by whichever of the regular and the bidirectional tracer has
//! the least error per time on a short trial: each renders twice with other seeds, and
//! the difference of the two estimates their error ([`crate::metrics::pair_rel_mse`]).
//! The depository integrators are not candidates: they converge to their texels'
//! blurred image, and a reference made by one would favour it. Its own error is in
//! every measurement (it is about 1/k of the error of a raced integrator as efficient,
//! for k raced), so a reference rendered for longer (`--ref`) gives cleaner curves.

use crate::film::{Image, ImageError};
use crate::interrupt::StopFlag;
use crate::metrics::{pair_rel_mse, rel_mse};
use crate::plot::{LogLogPlot, PlotError, PlotFormat, Series};
use crate::scene::{DepositorySettings, IntegratorKind};
use crate::session::{MAX_LIGHT_PATHS, RenderError, RenderOptions, StopReason, render_sums};
use crate::world::LoadedScene;
use std::path::{Path, PathBuf};

/// The most samples per cell a point renders (`#N` accepts no more).
pub const MAX_SAMPLES_PER_CELL: u32 = 1 << 20;

/// The integrators a reference may be rendered with: those whose error vanishes with
/// more samples.
pub const REFERENCE_CANDIDATES: [IntegratorKind; 2] =
    [IntegratorKind::Regular, IntegratorKind::Bidirectional];

/// The share of an integrator's time a reference candidate's trial may take.
const TRIAL_SHARE: f64 = 0.25;

/// What to race, and how.
#[derive(Clone, Debug)]
pub struct RaceOptions {
    /// The integrators, in the order of the table and the legend.
    pub integrators: Vec<IntegratorKind>,
    /// The time each integrator's last render is to take, in seconds.
    pub seconds: f64,
    /// The reference, if given (else one is rendered).
    pub reference: Option<GivenReference>,
    /// The seed of every raced render (the reference and the trial use the next three).
    pub seed: u64,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Replaces `#resolution`.
    pub resolution: Option<(u32, u32)>,
    /// Once set, the render in progress stops and the race ends with nothing.
    pub stop: StopFlag,
}

/// A reference image the user gave.
#[derive(Clone, Debug)]
pub struct GivenReference {
    /// The image.
    pub image: Image,
    /// How the plot names it (its file's name).
    pub name: String,
}

/// What a point of the race renders: one `rayfile render`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PointSpec {
    /// The integrator.
    pub integrator: IntegratorKind,
    /// Samples per stratification cell (`--samples`).
    pub samples_per_cell: u32,
    /// Light paths per light (`--light-paths`), for the depository integrators.
    pub light_paths: Option<u64>,
}

/// One measured point of the race.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// What was rendered.
    pub spec: PointSpec,
    /// Samples per pixel.
    pub samples_per_pixel: u64,
    /// The render's time (light and camera passes).
    pub seconds: f64,
    /// Relative MSE against the reference.
    pub rel_mse: f64,
}

/// The points of one integrator, and its last image.
#[derive(Clone, Debug)]
pub struct Lane {
    /// The integrator.
    pub integrator: IntegratorKind,
    /// Its points, in the order rendered (of growing samples).
    pub points: Vec<Point>,
    /// The image of its last point.
    pub image: Image,
}

/// One reference candidate's trial: two renders of other seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trial {
    /// The candidate.
    pub integrator: IntegratorKind,
    /// Samples per cell of its last pair of renders.
    pub samples_per_cell: u32,
    /// The mean time of one render of that pair.
    pub seconds: f64,
    /// The relative MSE of one, estimated from the pair's difference.
    pub error: f64,
}

impl Trial {
    /// Error times time: what stays about constant as an unbiased render goes on, and
    /// is least for the most efficient.
    pub fn cost(&self) -> f64 {
        self.error * self.seconds
    }
}

/// A reference the race rendered.
#[derive(Clone, Debug)]
pub struct RenderedReference {
    /// What it rendered.
    pub spec: PointSpec,
    /// Its seed.
    pub seed: u64,
    /// Samples per pixel.
    pub samples_per_pixel: u64,
    /// The render's time.
    pub seconds: f64,
    /// The trials that chose its integrator.
    pub trials: Vec<Trial>,
}

/// What a race found.
#[derive(Clone, Debug)]
pub struct Race {
    /// One lane per integrator, in the order asked.
    pub lanes: Vec<Lane>,
    /// The reference the errors were measured against.
    pub reference: Image,
    /// How the reference was made, if the race rendered it.
    pub rendered_reference: Option<RenderedReference>,
    /// The given reference's name, if one was given.
    pub reference_name: Option<String>,
    /// The seed of the raced renders.
    pub seed: u64,
    /// The threads every render ran on.
    pub threads: usize,
    /// The time asked of each integrator.
    pub seconds: f64,
}

/// Why a race could not be run or written.
#[derive(Debug, thiserror::Error)]
pub enum RaceError {
    /// The options ask for what cannot be done; nothing was started.
    #[error("{0}")]
    Settings(String),
    /// The reference's size is not the render's.
    #[error("the reference is {} x {}, the race renders {} x {}: give a reference of the render's size (or --resolution)", reference.0, reference.1, render.0, render.1)]
    ReferenceSize {
        /// The reference's size.
        reference: (u32, u32),
        /// The render's size.
        render: (u32, u32),
    },
    /// A render failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A stop was requested; nothing was written.
    #[error("interrupted: the race was stopped before its end, and nothing was written")]
    Interrupted,
    /// An image could not be written.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// The plot could not be made or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The table could not be written.
    #[error(transparent)]
    File(#[from] crate::base::fs::FileError),
}

impl PointSpec {
    /// The point of `n` samples per cell of `integrator` on the scene: for the depository
    /// integrators, with the scene's light paths per camera sample.
    pub fn new(loaded: &LoadedScene, integrator: IntegratorKind, n: u32) -> PointSpec {
        let s = &loaded.file.scene.settings;
        let light_paths = integrator.uses_depositories().then(|| {
            let r = s.depositories.unwrap_or(DepositorySettings::DEFAULT).rays_per_light as u128;
            let scaled = (r * n as u128).div_ceil(s.samples_per_cell.max(1) as u128);
            scaled.clamp(1, MAX_LIGHT_PATHS as u128) as u64
        });
        PointSpec { integrator, samples_per_cell: n, light_paths }
    }

    /// The options of `rayfile render` that render this point.
    pub fn render_options(&self, race: &RaceOptions, seed: u64) -> RenderOptions {
        RenderOptions {
            samples_per_cell: Some(self.samples_per_cell),
            integrator: Some(self.integrator),
            light_paths: self.light_paths,
            seed,
            threads: race.threads,
            resolution: race.resolution,
            stop: race.stop.clone(),
            ..Default::default()
        }
    }

    /// The arguments of `rayfile render` (after the scene) that render this point.
    pub fn arguments(&self, seed: u64, resolution: Option<(u32, u32)>) -> String {
        let mut s = format!("--integrator {} --samples {}", self.integrator.name(), self.samples_per_cell);
        if let Some(r) = self.light_paths {
            s += &format!(" --light-paths {r}");
        }
        s += &format!(" --seed {seed}");
        if let Some((w, h)) = resolution {
            s += &format!(" --resolution {w}x{h}");
        }
        s
    }
}

/// A finished render of a point.
struct Rendered {
    image: Image,
    seconds: f64,
    samples_per_pixel: u64,
    threads: usize,
}

/// Renders one point; a stop request ends the race.
fn render_point(
    loaded: &LoadedScene,
    race: &RaceOptions,
    spec: PointSpec,
    seed: u64,
) -> Result<Rendered, RaceError> {
    let r = render_sums(loaded, &spec.render_options(race, seed))?;
    if r.stats.stop == StopReason::Interrupted {
        return Err(RaceError::Interrupted);
    }
    Ok(Rendered {
        image: r.acc.image(),
        seconds: r.stats.render_seconds,
        samples_per_pixel: r.stats.samples_per_pixel,
        threads: r.stats.threads,
    })
}

/// Checks the options against the scene before any work.
pub fn check(loaded: &LoadedScene, race: &RaceOptions) -> Result<(), RaceError> {
    let refuse = |m: String| Err(RaceError::Settings(m));
    if race.integrators.is_empty() {
        return refuse("--integrators names no integrator".into());
    }
    for (i, k) in race.integrators.iter().enumerate() {
        if race.integrators[..i].contains(k) {
            return refuse(format!("--integrators names {} twice", k.name()));
        }
    }
    if !(race.seconds > 0.0 && race.seconds.is_finite()) {
        return refuse("--time must be a number of seconds greater than 0".into());
    }
    let s = &loaded.file.scene.settings;
    let size = race.resolution.unwrap_or((s.width, s.height));
    if let Some(r) = &race.reference
        && (r.image.width, r.image.height) != size
    {
        return Err(RaceError::ReferenceSize { reference: (r.image.width, r.image.height), render: size });
    }
    // The plan refuses what a render would (a resolution too large, say) before any.
    for &k in &race.integrators {
        crate::session::plan(loaded, &PointSpec::new(loaded, k, 1).render_options(race, race.seed))?;
    }
    Ok(())
}

/// Runs the race: the reference first if none was given, then each integrator in
/// turn. `log` is told of every render as it ends.
pub fn run(loaded: &LoadedScene, race: &RaceOptions, log: &mut dyn FnMut(&str)) -> Result<Race, RaceError> {
    check(loaded, race)?;
    let (reference, rendered_reference, threads) = match &race.reference {
        Some(given) => (given.image.clone(), None, None),
        None => {
            let (image, made, threads) = render_reference(loaded, race, log)?;
            (image, Some(made), Some(threads))
        }
    };
    let mut lanes = Vec::new();
    let mut threads = threads;
    for &k in &race.integrators {
        let (lane, t) = race_lane(loaded, race, k, &reference, log)?;
        lanes.push(lane);
        threads = threads.or(Some(t));
    }
    Ok(Race {
        lanes,
        reference,
        rendered_reference,
        reference_name: race.reference.as_ref().map(|r| r.name.clone()),
        seed: race.seed,
        threads: threads.unwrap_or(1),
        seconds: race.seconds,
    })
}

/// What comes after a point of `n` samples per cell that took `seconds`, with `limit`
/// seconds for the last: double while the next is predicted to take at most half the
/// limit, then the samples predicted to take the limit (marked `true`: the last), then
/// nothing.
fn next_samples(n: u32, seconds: f64, limit: f64) -> Option<(u32, bool)> {
    if n >= MAX_SAMPLES_PER_CELL {
        return None;
    }
    let per_sample = seconds.max(1e-9) / n as f64;
    let doubled = n.saturating_mul(2).min(MAX_SAMPLES_PER_CELL);
    if doubled as f64 * per_sample <= limit / 2.0 {
        return Some((doubled, false));
    }
    let fits = (limit / per_sample).floor().min(MAX_SAMPLES_PER_CELL as f64) as u32;
    (fits > n).then_some((fits, true))
}

/// Races one integrator against the reference; also returns the renders' threads.
fn race_lane(
    loaded: &LoadedScene,
    race: &RaceOptions,
    integrator: IntegratorKind,
    reference: &Image,
    log: &mut dyn FnMut(&str),
) -> Result<(Lane, usize), RaceError> {
    let mut points = Vec::new();
    let mut n = 1;
    let mut last = false;
    loop {
        let spec = PointSpec::new(loaded, integrator, n);
        let r = render_point(loaded, race, spec, race.seed)?;
        let point = Point {
            spec,
            samples_per_pixel: r.samples_per_pixel,
            seconds: r.seconds,
            rel_mse: rel_mse(&r.image, reference),
        };
        log(&format!(
            "{}: {} spp in {:.2} s, relMSE {:.3e}",
            integrator.name(),
            point.samples_per_pixel,
            point.seconds,
            point.rel_mse
        ));
        points.push(point);
        match next_samples(n, r.seconds, race.seconds).filter(|_| !last) {
            Some(next) => (n, last) = next,
            None => return Ok((Lane { integrator, points, image: r.image }, r.threads)),
        }
    }
}

/// Renders the reference with the candidate of least error per time, for the raced
/// integrators' time together. Returns the image, how it was made, and its threads.
fn render_reference(
    loaded: &LoadedScene,
    race: &RaceOptions,
    log: &mut dyn FnMut(&str),
) -> Result<(Image, RenderedReference, usize), RaceError> {
    let mut trials = Vec::new();
    for k in REFERENCE_CANDIDATES {
        let t = trial(loaded, race, k)?;
        log(&format!(
            "trial of {}: estimated relMSE {:.3e} in {:.2} s (relMSE x seconds {:.3e})",
            k.name(),
            t.error,
            t.seconds,
            t.cost()
        ));
        trials.push(t);
    }
    let best = trials.iter().min_by(|a, b| a.cost().total_cmp(&b.cost())).copied().unwrap_or(trials[0]);
    let budget = race.seconds * race.integrators.len() as f64;
    let per_sample = best.seconds.max(1e-9) / best.samples_per_cell as f64;
    let n = (budget / per_sample).floor().clamp(1.0, MAX_SAMPLES_PER_CELL as f64) as u32;
    let spec = PointSpec::new(loaded, best.integrator, n);
    let seed = race.seed.wrapping_add(1);
    let r = render_point(loaded, race, spec, seed)?;
    log(&format!(
        "reference: {}, {} spp in {:.2} s ({})",
        best.integrator.name(),
        r.samples_per_pixel,
        r.seconds,
        spec.arguments(seed, race.resolution)
    ));
    let made =
        RenderedReference { spec, seed, samples_per_pixel: r.samples_per_pixel, seconds: r.seconds, trials };
    Ok((r.image, made, r.threads))
}

/// A reference candidate's trial: pairs of renders of two other seeds, at doubling
/// samples per cell while they fit in its share of the time.
fn trial(loaded: &LoadedScene, race: &RaceOptions, integrator: IntegratorKind) -> Result<Trial, RaceError> {
    let budget = race.seconds * TRIAL_SHARE;
    let (mut n, mut spent) = (1u32, 0.0);
    loop {
        let spec = PointSpec::new(loaded, integrator, n);
        let a = render_point(loaded, race, spec, race.seed.wrapping_add(2))?;
        let b = render_point(loaded, race, spec, race.seed.wrapping_add(3))?;
        spent += a.seconds + b.seconds;
        let seconds = 0.5 * (a.seconds + b.seconds);
        if spent + 4.0 * seconds > budget || n >= MAX_SAMPLES_PER_CELL {
            let error = pair_rel_mse(&a.image, &b.image);
            return Ok(Trial { integrator, samples_per_cell: n, seconds, error });
        }
        n *= 2;
    }
}

/// How the winner of a race compares with another integrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lead {
    /// The other integrator.
    pub integrator: IntegratorKind,
    /// Its last point's error.
    pub final_error: f64,
    /// Its last point's time.
    pub final_seconds: f64,
    /// When the winner's curve reached that error (interpolated on log-log axes
    /// between its points).
    pub reached_after: f64,
    /// Whether the winner's first point was already below it (so it reached it
    /// sooner still).
    pub by_first_point: bool,
}

impl Lead {
    /// How many times sooner the winner reached the other's last error.
    pub fn times_sooner(&self) -> f64 {
        self.final_seconds / self.reached_after.max(1e-12)
    }
}

/// The race's outcome: which integrator reached the lowest error, and its lead.
#[derive(Clone, Debug, PartialEq)]
pub struct Verdict {
    /// The integrator.
    pub winner: IntegratorKind,
    /// Its point of lowest error.
    pub best: Point,
    /// How much sooner it reached each other integrator's last error.
    pub leads: Vec<Lead>,
}

/// When the curve of `points` first reaches `error`: the time, and whether its first
/// point already had (None: it never does).
fn reached(points: &[Point], error: f64) -> Option<(f64, bool)> {
    let mut sorted: Vec<&Point> = points.iter().collect();
    sorted.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
    let i = sorted.iter().position(|p| p.rel_mse <= error)?;
    if i == 0 {
        return Some((sorted[0].seconds, true));
    }
    let (a, b) = (sorted[i - 1], sorted[i]);
    let (la, lb, le) = (a.rel_mse.ln(), b.rel_mse.ln(), error.ln());
    let f = if (la - lb).abs() > 0.0 { ((la - le) / (la - lb)).clamp(0.0, 1.0) } else { 1.0 };
    let t = (a.seconds.max(1e-12).ln() + f * (b.seconds.max(1e-12).ln() - a.seconds.max(1e-12).ln())).exp();
    Some((t, false))
}

impl Race {
    /// Which integrator reached the lowest error, and how much sooner than each other
    /// it reached their last errors (None for a race without points).
    pub fn verdict(&self) -> Option<Verdict> {
        let (lane, best) = self
            .lanes
            .iter()
            .flat_map(|l| l.points.iter().map(move |p| (l, p)))
            .min_by(|a, b| a.1.rel_mse.total_cmp(&b.1.rel_mse))?;
        let leads = self
            .lanes
            .iter()
            .filter(|l| l.integrator != lane.integrator)
            .filter_map(|l| {
                let last = l.points.last()?;
                let (reached_after, by_first_point) = reached(&lane.points, last.rel_mse)?;
                Some(Lead {
                    integrator: l.integrator,
                    final_error: last.rel_mse,
                    final_seconds: last.seconds,
                    reached_after,
                    by_first_point,
                })
            })
            .collect();
        Some(Verdict { winner: lane.integrator, best: best.clone(), leads })
    }

    /// The table of points: `integrator,seconds,samples_per_pixel,rel_mse`, then what
    /// `rayfile render` needs to make the point's image again (`samples_per_cell`,
    /// `light_paths`, empty for the integrators without, and `seed`).
    pub fn csv(&self) -> String {
        let mut out =
            String::from("integrator,seconds,samples_per_pixel,rel_mse,samples_per_cell,light_paths,seed\n");
        for lane in &self.lanes {
            for p in &lane.points {
                let light = p.spec.light_paths.map_or(String::new(), |r| r.to_string());
                out += &format!(
                    "{},{:.6},{},{:.6e},{},{light},{}\n",
                    lane.integrator.name(),
                    p.seconds,
                    p.samples_per_pixel,
                    p.rel_mse,
                    p.spec.samples_per_cell,
                    self.seed
                );
            }
        }
        out
    }

    /// What the errors were measured against, and how the race ran: the plot's lines
    /// under its title.
    pub fn notes(&self) -> Vec<String> {
        let against = match (&self.rendered_reference, &self.reference_name) {
            (Some(r), _) => {
                let names: Vec<&str> = r.trials.iter().map(|t| t.integrator.name()).collect();
                format!(
                    "against a reference by {}, {} spp in {:.1} s (of {}, least error per time on a trial)",
                    r.spec.integrator.name(),
                    r.samples_per_pixel,
                    r.seconds,
                    names.join(" and ")
                )
            }
            (None, Some(name)) => format!("against {name}"),
            (None, None) => "against the reference given".to_string(),
        };
        let how = format!(
            "each integrator's last render {} s; every point a render of its own; {} threads, seed {}",
            self.seconds, self.threads, self.seed
        );
        vec![against, how]
    }

    /// The verdict in sentences, one a line.
    pub fn summary(&self) -> Vec<String> {
        let Some(v) = self.verdict() else { return Vec::new() };
        let mut lines = vec![format!(
            "lowest error: {}, relMSE {:.3e} at {} spp after {:.2} s",
            v.winner.name(),
            v.best.rel_mse,
            v.best.samples_per_pixel,
            v.best.seconds
        )];
        for l in &v.leads {
            let r = l.times_sooner();
            let ratio = if r >= 1.0 {
                format!("{} times sooner", two_digits(r))
            } else {
                format!("later, in {} times its time", two_digits(1.0 / r))
            };
            let when = if l.by_first_point {
                format!("by its first point, after {:.2} s: {ratio} or more", l.reached_after)
            } else {
                format!("after {:.2} s: {ratio}", l.reached_after)
            };
            lines.push(format!(
                "  {} reached the final error of {} ({:.3e} after {:.2} s) {when}",
                v.winner.name(),
                l.integrator.name(),
                l.final_error,
                l.final_seconds
            ));
        }
        lines
    }

    /// Writes every output: the plot, the table, each integrator's last image and, if the
    /// race rendered it, the reference. The plot is drawn first, so that a plot that
    /// cannot be drawn leaves no file.
    pub fn write(&self, scene_name: &str, outputs: &Outputs) -> Result<(), RaceError> {
        let plot = self.plot(scene_name, PlotFormat::from_path(&outputs.plot)?)?;
        for (lane, path) in self.lanes.iter().zip(&outputs.images) {
            lane.image.write(path)?;
        }
        if self.rendered_reference.is_some() {
            self.reference.write(&outputs.reference)?;
        }
        crate::base::fs::write_atomically(&outputs.table, self.csv().as_bytes())?;
        Ok(crate::base::fs::write_atomically(&outputs.plot, &plot)?)
    }

    /// The plot's file, in `format`.
    pub fn plot(&self, scene_name: &str, format: PlotFormat) -> Result<Vec<u8>, RaceError> {
        let series: Vec<Series> = self
            .lanes
            .iter()
            .map(|l| {
                let mut points: Vec<(f64, f64)> = l.points.iter().map(|p| (p.seconds, p.rel_mse)).collect();
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                Series { name: l.integrator.name().to_string(), points }
            })
            .collect();
        let title = format!("{scene_name}: relative MSE against render time");
        let notes = self.notes();
        let plot = LogLogPlot {
            title: &title,
            notes: &notes,
            x_label: "seconds",
            y_label: "relative MSE",
            series: &series,
        };
        Ok(crate::plot::encode(&plot, format)?)
    }
}

/// A ratio in two significant digits (1.04, 2.7, 14).
fn two_digits(r: f64) -> String {
    match r {
        r if r < 10.0 => format!("{:.1$}", r, if r < 2.0 { 2 } else { 1 }),
        r => format!("{r:.0}"),
    }
}

/// The files a race writes, named after the plot's.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Outputs {
    /// The plot (`NAME.svg` or `NAME.png`).
    pub plot: PathBuf,
    /// The table (`NAME.csv`).
    pub table: PathBuf,
    /// Each integrator's last image (`NAME-INTEGRATOR.png`), in the race's order.
    pub images: Vec<PathBuf>,
    /// The reference, if the race renders it (`NAME-reference.pfm`).
    pub reference: PathBuf,
}

impl Outputs {
    /// The outputs beside `plot`; refuses a plot of no known format, in a folder that
    /// does not exist, or that no font is there to draw, before any work.
    pub fn beside(plot: &Path, integrators: &[IntegratorKind]) -> Result<Outputs, RaceError> {
        PlotFormat::from_path(plot)?;
        crate::plot::register_font()?;
        let dir = plot.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(RaceError::Settings(format!(
                "cannot write `{}`: the folder `{}` does not exist",
                plot.display(),
                dir.display()
            )));
        }
        let stem = plot.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let named = |tail: &str| dir.join(format!("{stem}{tail}"));
        Ok(Outputs {
            plot: plot.to_path_buf(),
            table: named(".csv"),
            images: integrators.iter().map(|k| named(&format!("-{}.png", k.name()))).collect(),
            reference: named("-reference.pfm"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(seconds: f64, rel_mse: f64) -> Point {
        let spec = PointSpec { integrator: IntegratorKind::Regular, samples_per_cell: 1, light_paths: None };
        Point { spec, samples_per_pixel: 1, seconds, rel_mse }
    }

    #[test]
    fn samples_double_then_fill_the_time() {
        // 0.1 s a sample per cell, 4 s for the last render.
        assert_eq!(next_samples(1, 0.1, 4.0), Some((2, false)));
        assert_eq!(next_samples(16, 1.6, 4.0), Some((40, true)));
        // A first render already past half the time: the one that fits, if larger.
        assert_eq!(next_samples(1, 3.0, 4.0), None);
        assert_eq!(next_samples(1, 1.5, 4.0), Some((2, true)));
        assert_eq!(next_samples(MAX_SAMPLES_PER_CELL, 1e-6, 4.0), None);
    }

    fn lane(integrator: IntegratorKind, points: &[(f64, f64)]) -> Lane {
        let points = points
            .iter()
            .map(|&(t, e)| Point { spec: PointSpec { integrator, ..point(t, e).spec }, ..point(t, e) })
            .collect();
        Lane { integrator, points, image: Image { width: 1, height: 1, pixels: vec![[0.0; 3]] } }
    }

    #[test]
    fn the_verdict_names_the_lowest_error_and_its_lead() {
        let race = Race {
            lanes: vec![
                lane(IntegratorKind::Regular, &[(1.0, 4e-2), (3.0, 1e-2)]),
                lane(IntegratorKind::Bidirectional, &[(0.5, 2e-2), (1.0, 1e-2), (2.0, 5e-3)]),
                lane(IntegratorKind::Backward, &[(2.0, 3e-2)]),
            ],
            reference: Image { width: 1, height: 1, pixels: vec![[0.0; 3]] },
            rendered_reference: None,
            reference_name: Some("ref.exr".into()),
            seed: 0,
            threads: 2,
            seconds: 2.0,
        };
        let v = race.verdict().unwrap();
        assert_eq!(v.winner, IntegratorKind::Bidirectional);
        assert_eq!(v.best.rel_mse, 5e-3);
        let [regular, backward] = [&v.leads[0], &v.leads[1]];
        // Regular's last error, 1e-2, is the winner's second point: 3 times sooner.
        assert_eq!((regular.reached_after, regular.by_first_point), (1.0, false));
        assert_eq!(regular.times_sooner(), 3.0);
        // Backward's, 3e-2, was beaten by the first point already.
        assert_eq!((backward.reached_after, backward.by_first_point), (0.5, true));
        let lines = race.summary();
        assert_eq!(lines[0], "lowest error: bidirectional, relMSE 5.000e-3 at 1 spp after 2.00 s");
        assert!(lines[1].ends_with("(1.000e-2 after 3.00 s) after 1.00 s: 3.0 times sooner"), "{}", lines[1]);
        assert!(
            lines[2].ends_with("by its first point, after 0.50 s: 4.0 times sooner or more"),
            "{}",
            lines[2]
        );
        assert_eq!(race.notes()[0], "against ref.exr");
        assert!(race.notes()[1].starts_with("each integrator's last render 2 s;"), "{:?}", race.notes());
        assert!(race.csv().lines().nth(1).unwrap().starts_with("regular,1.000000,1,4.000000e-2,1,,0"));
    }

    #[test]
    fn ratios_read_in_two_digits() {
        assert_eq!(two_digits(1.04), "1.04");
        assert_eq!(two_digits(2.74), "2.7");
        assert_eq!(two_digits(13.9), "14");
    }

    #[test]
    fn the_curve_is_read_between_its_points() {
        let pts = [point(1.0, 1e-1), point(4.0, 1e-3), point(2.0, 1e-2)];
        // 1e-2 is the point at 2 s; 1e-1.5 lies halfway (log-log) between 1 s and 2 s.
        assert_eq!(reached(&pts, 1e-2), Some((2.0, false)));
        let (t, first) = reached(&pts, 10f64.powf(-1.5)).unwrap();
        assert!((t - 2f64.sqrt()).abs() < 1e-9 && !first, "{t}");
        assert_eq!(reached(&pts, 0.5), Some((1.0, true)));
        assert_eq!(reached(&pts, 1e-4), None);
    }
}
