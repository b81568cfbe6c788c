//! `Scene.render` and `rayfile.render`: the settings of `rayfile render` as keyword
//! arguments, the render run by the session on a thread of its own while the calling
//! thread, without the GIL, waits for it and in between runs Python's signal handlers
//! (Ctrl-C stops the render), calls the progress callable and draws the progress bar.

use super::errors::render_error;
use crate::aov::AovSet;
use crate::guiding::GuidingMode;
use crate::interrupt::StopFlag;
use crate::light::LightSampler;
use crate::scene::IntegratorKind;
use crate::session::{self, PassObserver, PassReport, ProgressSink, RenderOptions, StopReason, TimeLimit};
use crate::world::LoadedScene;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyRuntimeWarning, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyString;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

/// How long the waiting thread sleeps between two looks at Python's signals: a
/// Ctrl-C is noticed within this, and the render stops at its next tile.
const POLL: Duration = Duration::from_millis(50);

/// Least time between two drawings of the progress bar.
const BAR_INTERVAL: Duration = Duration::from_millis(200);

/// The keyword arguments of `Scene.render` but `progress`, converted (each is
/// explained by the docstring of `Scene.render`).
pub struct Settings {
    pub samples: Option<u32>,
    pub integrator: Option<IntegratorKind>,
    pub seed: u64,
    pub threads: Option<usize>,
    pub max_depth: Option<u32>,
    pub russian: bool,
    pub resolution: Option<(u32, u32)>,
    pub aovs: AovSet,
    pub time_limit: Option<f64>,
    pub target_error: Option<f64>,
    pub adaptive: bool,
    pub denoise: bool,
    pub light_sampler: LightSampler,
    pub guiding: GuidingMode,
}

impl<'a, 'py> FromPyObject<'a, 'py> for LightSampler {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let name: String = obj.extract().map_err(|_| PyTypeError::new_err("light_sampler must be a str"))?;
        name.parse().map_err(|e: crate::light::UnknownLightSampler| PyValueError::new_err(e.to_string()))
    }
}

impl<'a, 'py> FromPyObject<'a, 'py> for GuidingMode {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let name: String = obj.extract().map_err(|_| PyTypeError::new_err("guiding must be a str"))?;
        name.parse().map_err(|e: crate::guiding::UnknownGuidingMode| PyValueError::new_err(e.to_string()))
    }
}

impl<'a, 'py> FromPyObject<'a, 'py> for IntegratorKind {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let name: String = obj.extract().map_err(|_| PyTypeError::new_err("integrator must be a str"))?;
        name.parse().map_err(|e: crate::scene::UnknownIntegrator| PyValueError::new_err(e.to_string()))
    }
}

/// The `aov` argument: a sequence of AOV names, or one comma-separated string.
#[derive(Default)]
pub struct AovArg(pub AovSet);

impl<'a, 'py> FromPyObject<'a, 'py> for AovArg {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let list = if let Ok(s) = obj.cast::<PyString>() {
            s.to_string()
        } else {
            let names: Vec<String> = obj
                .try_iter()
                .and_then(|items| items.map(|i| i?.extract::<String>()).collect::<PyResult<_>>())
                .map_err(|_| PyTypeError::new_err("aov must be a sequence of AOV names (str)"))?;
            if names.is_empty() {
                return Ok(AovArg(AovSet::NONE));
            }
            names.join(",")
        };
        list.parse().map(AovArg).map_err(|e: crate::aov::BadAovList| PyValueError::new_err(e.to_string()))
    }
}

/// The `progress` argument.
pub enum Progress {
    /// A progress bar on `sys.stderr`, or nothing.
    Bar(bool),
    /// Called as `progress(done, total)` after every pass.
    Call(Py<PyAny>),
}

impl Default for Progress {
    fn default() -> Self {
        Progress::Bar(true)
    }
}

impl<'a, 'py> FromPyObject<'a, 'py> for Progress {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if obj.is_callable() {
            return Ok(Progress::Call(obj.to_owned().unbind()));
        }
        if obj.is_none() {
            return Ok(Progress::Bar(false));
        }
        obj.extract::<bool>().map(Progress::Bar).map_err(|_| {
            PyTypeError::new_err("progress must be True, False or a callable taking (done, total)")
        })
    }
}

/// Units of work done and ahead, as the session reports them (for the bar).
#[derive(Debug, Default)]
struct WorkCounter {
    total: AtomicU64,
    done: AtomicU64,
}

impl ProgressSink for WorkCounter {
    fn start(&self, units: u64) {
        self.done.store(0, Ordering::Relaxed);
        self.total.store(units, Ordering::Relaxed);
    }

    fn advance(&self, units: u64) {
        self.done.fetch_add(units, Ordering::Relaxed);
    }

    fn finish(&self) {}
}

/// What the render thread tells the waiting one.
enum Event {
    /// (passes done, passes in all).
    Pass(usize, usize),
    /// The render returned.
    Finished,
}

/// Sends every completed pass to the waiting thread (never blocking the render).
#[derive(Debug)]
struct PassEvents(Sender<Event>);

impl PassObserver for PassEvents {
    fn pass_done(&self, report: &PassReport) {
        // The waiting thread may have given up already (its error is what counts).
        let _ = self.0.send(Event::Pass(report.passes_done, report.passes));
    }
}

/// An integer argument as a `T` of at least `least`, or a ValueError naming it.
pub fn whole<T: TryFrom<i128>>(name: &str, value: i128, least: i128) -> PyResult<T> {
    if value < least {
        return Err(PyValueError::new_err(format!("{name} must be at least {least}, not {value}")));
    }
    T::try_from(value).map_err(|_| PyValueError::new_err(format!("{name} is too large: {value}")))
}

/// Refuses the settings that the session would refuse in the words of the command
/// line (`--adaptive needs --target-error`), in the words of the arguments.
fn check(settings: &Settings) -> PyResult<()> {
    let refuse = |m: String| Err(PyValueError::new_err(m));
    if let Some(t) = settings.time_limit
        && !(t > 0.0 && t <= 1e9)
    {
        return refuse(format!("time_limit must be a number of seconds greater than 0, not {t}"));
    }
    match settings.target_error {
        Some(e) if !(e > 0.0 && e.is_finite()) => {
            refuse(format!("target_error must be a relative MSE greater than 0, such as 0.005, not {e}"))
        }
        None if settings.adaptive => refuse("adaptive=True needs target_error: the error it aims at".into()),
        _ => Ok(()),
    }
}

/// The session's options for `settings`, the render reporting to `work` and `events`.
fn options(
    settings: &Settings,
    started: Instant,
    stop: &StopFlag,
    work: Arc<WorkCounter>,
    events: Sender<Event>,
) -> PyResult<RenderOptions> {
    check(settings)?;
    Ok(RenderOptions {
        samples_per_cell: settings.samples,
        resolution: settings.resolution,
        max_depth: settings.max_depth,
        no_russian: !settings.russian,
        integrator: settings.integrator,
        light_sampler: settings.light_sampler,
        guiding: settings.guiding,
        seed: settings.seed,
        threads: settings.threads,
        progress: Some(work),
        time_limit: settings.time_limit.map(|seconds| TimeLimit { start: started, seconds }),
        stop: stop.clone(),
        aovs: settings.aovs,
        target_error: settings.target_error,
        adaptive: settings.adaptive,
        observer: Some(Arc::new(PassEvents(events))),
        denoise: settings.denoise,
        ..RenderOptions::default()
    })
}

/// Renders `loaded` with `settings`: the image's array, or a dict with the AOVs.
pub fn render<'py>(
    py: Python<'py>,
    loaded: &LoadedScene,
    settings: &Settings,
    progress: Progress,
) -> PyResult<Bound<'py, PyAny>> {
    let started = Instant::now();
    let stop = StopFlag::new();
    let work = Arc::new(WorkCounter::default());
    let (tx, rx) = std::sync::mpsc::channel();
    let opts = options(settings, started, &stop, Arc::clone(&work), tx.clone())?;
    let mut bar = Bar::new(py, &progress, work)?;
    let (joined, failure) = std::thread::scope(|s| {
        let worker = s.spawn(move || {
            let r = session::render_sums(loaded, &opts);
            let _ = tx.send(Event::Finished);
            r
        });
        let failure = wait(py, rx, &stop, &progress, bar.as_mut());
        (py.detach(|| worker.join()), failure)
    });
    if let Some(b) = bar.as_mut() {
        b.clear();
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let rendered = match joined {
        Ok(r) => r.map_err(|e| render_error(&e))?,
        Err(_) => return Err(PyRuntimeError::new_err("the render failed: an internal error (a panic)")),
    };
    if rendered.stats.stop == StopReason::Interrupted {
        return Err(PyKeyboardInterrupt::new_err("the render was interrupted"));
    }
    warn_of(py, &rendered.stats)?;
    let denoised = match rendered.denoised {
        Some(Ok(d)) => Some(d.image),
        Some(Err(e)) => return Err(PyRuntimeError::new_err(format!("the image could not be denoised: {e}"))),
        None => None,
    };
    super::arrays::outputs(py, &rendered.acc, settings.aovs, denoised)
}

/// Waits for the render to finish, without the GIL but for the moments it runs
/// Python's signal handlers, calls the progress callable and draws the bar. The first
/// exception one of them raises stops the render and is returned.
fn wait(
    py: Python<'_>,
    rx: Receiver<Event>,
    stop: &StopFlag,
    progress: &Progress,
    mut bar: Option<&mut Bar<'_>>,
) -> Option<PyErr> {
    let mut failure = None;
    // A receiver is not shared between threads, a lock of one is (it is only taken
    // here, so it is never held by a thread that panics).
    let rx = std::sync::Mutex::new(rx);
    loop {
        let event = py.detach(|| rx.lock().unwrap_or_else(|e| e.into_inner()).recv_timeout(POLL));
        match event {
            Ok(Event::Finished) | Err(RecvTimeoutError::Disconnected) => return failure,
            Ok(Event::Pass(done, total)) => {
                if let (Progress::Call(f), None) = (progress, &failure)
                    && let Err(e) = f.call1(py, (done, total))
                {
                    failure = Some(e);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
        }
        if failure.is_none()
            && let Err(e) = py.check_signals()
        {
            failure = Some(e);
        }
        if failure.is_some() {
            stop.request();
        } else if let Some(b) = bar.as_deref_mut() {
            b.draw();
        }
    }
}

/// What the command line warns of after a render: samples dropped, a target error
/// not reached. Given as `RuntimeWarning`s.
fn warn_of(py: Python<'_>, stats: &session::RenderStats) -> PyResult<()> {
    let mut messages = Vec::new();
    if stats.dropped > 0 {
        messages.push(format!("{} samples were NaN or infinite and were dropped", stats.dropped));
    }
    if let (Some(target), StopReason::Complete) = (stats.target_error, stats.stop) {
        messages.push(match stats.error_estimate {
            Some(e) => format!(
                "the target error {target} was not reached: estimated relMSE {e:.3e} after all {} passes; raise samples to go on",
                stats.passes
            ),
            None => format!(
                "the target error {target} was not reached: no estimate is made below {} samples per pixel; raise samples",
                crate::convergence::MIN_ESTIMATE_SAMPLES
            ),
        });
    }
    let category = py.get_type::<PyRuntimeWarning>();
    for m in messages {
        let text = std::ffi::CString::new(m).unwrap_or_default();
        PyErr::warn(py, &category, &text, 1)?;
    }
    Ok(())
}

/// A one-line progress bar on `sys.stderr`, redrawn in place.
struct Bar<'py> {
    stderr: Bound<'py, PyAny>,
    work: Arc<WorkCounter>,
    started: Instant,
    last: Option<Instant>,
}

impl<'py> Bar<'py> {
    /// The bar, if `progress` asks for one and `sys.stderr` is a terminal or a
    /// notebook's (where `\r` redraws the line too); None otherwise.
    fn new(py: Python<'py>, progress: &Progress, work: Arc<WorkCounter>) -> PyResult<Option<Bar<'py>>> {
        if !matches!(progress, Progress::Bar(true)) {
            return Ok(None);
        }
        let sys = py.import("sys")?;
        let stderr = sys.getattr("stderr")?;
        if stderr.is_none() {
            return Ok(None);
        }
        let terminal = stderr.call_method0("isatty").and_then(|t| t.is_truthy()).unwrap_or(false);
        let notebook = sys.getattr("modules")?.contains("ipykernel")?;
        Ok((terminal || notebook).then(|| Bar { stderr, work, started: Instant::now(), last: None }))
    }

    /// Redraws the bar, unless it was drawn a moment ago. A stream that fails to
    /// write costs the bar, never the render.
    fn draw(&mut self) {
        if self.last.is_some_and(|t| t.elapsed() < BAR_INTERVAL) {
            return;
        }
        let total = self.work.total.load(Ordering::Relaxed);
        if total == 0 {
            return;
        }
        let done = self.work.done.load(Ordering::Relaxed).min(total);
        let width = 40u64;
        let filled = (done * width / total) as usize;
        let line = format!(
            "\r    render [{}{}] {:>3}% {:.1} s",
            "=".repeat(filled),
            " ".repeat(width as usize - filled),
            done * 100 / total,
            self.started.elapsed().as_secs_f64()
        );
        self.write(&line);
        self.last = Some(Instant::now());
    }

    /// Clears the bar's line, if it was drawn.
    fn clear(&mut self) {
        if self.last.is_some() {
            self.write(&format!("\r{}\r", " ".repeat(72)));
        }
    }

    fn write(&self, text: &str) {
        let _ = self.stderr.call_method1("write", (text,));
        let _ = self.stderr.call_method0("flush");
    }
}
