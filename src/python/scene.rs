//! `rayfile.load`, `rayfile.loads` and the `Scene` they give: a scene read, validated
//! and with its files loaded, described by what `rayfile check` prints.

use super::errors::{SceneWarning, io_error, scene_error};
use super::render::{AovArg, Progress, Settings, whole};
use crate::guiding::GuidingMode;
use crate::light::LightSampler;
use crate::scene::{self, IntegratorKind};
use crate::world::LoadedScene;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

/// A scene, read, validated and with the files it names (textures, meshes) loaded.
///
/// Made by `rayfile.load(path)` or `rayfile.loads(text)`; `render()` renders it, as
/// often and with whatever settings one likes. Its attributes are what
/// `rayfile check` prints.
#[pyclass(module = "rayfile", frozen)]
pub struct Scene {
    pub(super) loaded: LoadedScene,
}

type Point = (f32, f32, f32);

#[pymethods]
impl Scene {
    /// The scene file as given to `load()` (a pathlib.Path), `<string>` for `loads()`.
    #[getter]
    fn path(&self) -> PathBuf {
        self.loaded.file.path.clone()
    }

    /// The image size (width, height) of `#resolution`.
    #[getter]
    fn resolution(&self) -> (u32, u32) {
        let s = &self.loaded.file.scene.settings;
        (s.width, s.height)
    }

    /// Samples per pixel: `#N` times the `#SW` x `#SH` stratification cells.
    #[getter]
    fn samples(&self) -> u64 {
        self.loaded.file.scene.settings.samples_per_pixel()
    }

    /// Samples per stratification cell (`#N`): what `render(samples=...)` replaces.
    #[getter]
    fn samples_per_cell(&self) -> u32 {
        self.loaded.file.scene.settings.samples_per_cell
    }

    /// Stratification cells across and down a pixel (`#SW`, `#SH`).
    #[getter]
    fn strata(&self) -> (u32, u32) {
        let s = &self.loaded.file.scene.settings;
        (s.strata_x, s.strata_y)
    }

    /// The integrator the scene chooses: "regular", "backward", "backandreg" or
    /// "bidirectional".
    #[getter]
    fn integrator(&self) -> &'static str {
        self.loaded.file.scene.settings.integrator.name()
    }

    /// The depositories of the backward integrators as (width, height, rays per light),
    /// None for the others.
    #[getter]
    fn depositories(&self) -> Option<(u32, u32, u64)> {
        let s = &self.loaded.file.scene.settings;
        s.integrator
            .uses_depositories()
            .then(|| s.depositories.unwrap_or(scene::DepositorySettings::DEFAULT))
            .map(|d| (d.width, d.height, d.rays_per_light))
    }

    /// Number of shapes (a mesh counts as one).
    #[getter]
    fn shapes(&self) -> usize {
        self.loaded.file.scene.shapes.len()
    }

    /// Number of shapes that emit light.
    #[getter]
    fn lights(&self) -> usize {
        self.loaded.file.scene.light_count()
    }

    /// Number of mesh files the scene reads.
    #[getter]
    fn meshes(&self) -> usize {
        self.loaded.file.scene.meshes.len()
    }

    /// Number of materials.
    #[getter]
    fn materials(&self) -> usize {
        self.loaded.file.scene.materials.len()
    }

    /// Number of textures.
    #[getter]
    fn textures(&self) -> usize {
        self.loaded.file.scene.textures.len()
    }

    /// Number of `#vertex` commands.
    #[getter]
    fn vertices(&self) -> usize {
        self.loaded.file.scene.vertices.len()
    }

    /// The corners ((x, y, z), (x, y, z)) of a box around every shape, None for a
    /// scene without shapes.
    #[getter]
    fn bounds(&self) -> Option<(Point, Point)> {
        self.loaded.bounds().map(|(lo, hi)| ((lo.x, lo.y, lo.z), (hi.x, hi.y, hi.z)))
    }

    /// The scene's warnings, each as `rayfile check` prints it (file, line, column,
    /// the line and a caret). `load()` also gives each as a `rayfile.SceneWarning`.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.loaded.rendered_warnings()
    }

    fn __repr__(&self) -> String {
        let (w, h) = self.resolution();
        format!(
            "<rayfile.Scene {:?}: {w} x {h}, {} spp, {}, {} shapes, {} lights>",
            self.loaded.file.path.to_string_lossy(),
            self.samples(),
            self.integrator(),
            self.shapes(),
            self.lights()
        )
    }

    /// Renders the scene; returns the image as a float32 numpy array of shape
    /// (height, width, 3), linear RGB, rows top to bottom: the very values that
    /// `rayfile render -o image.pfm` writes with the same settings.
    ///
    /// Every setting is optional; each does what the option of `rayfile render` does.
    ///
    /// samples: samples per stratification cell, replacing `#N` (`--samples`); the
    ///     image gets `samples` x `#SW` x `#SH` samples per pixel.
    /// integrator: "regular", "backward", "backandreg" or "bidirectional" instead of
    ///     the scene's (`--integrator`).
    /// seed: seed of every random stream (`--seed`). The same scene, seed and
    ///     samples give the same image bits for any number of threads.
    /// threads: worker threads; None uses every core (`--threads`).
    /// max_depth: largest number of scattering events of a path (`--max-depth`).
    /// russian: False ignores the scene's `#russian`: paths end at the maximum
    ///     depth only (`--no-russian`).
    /// resolution: the image size (width, height) instead of `#resolution`
    ///     (`--resolution`).
    /// aov: first-hit AOVs to render besides the image, any of "albedo", "normal",
    ///     "depth" and "spp" (a sequence, or one comma-separated string; `--aov`).
    ///     With any, the result is a dict of arrays keyed "image" and each AOV's
    ///     name: albedo and normal of shape (height, width, 3), depth and spp of
    ///     shape (height, width).
    /// time_limit: stop after about this many seconds, counted from this call:
    ///     pass after pass, none started that is predicted to end more than 5% late,
    ///     at least one (`--time-limit`).
    /// target_error: stop once the image's estimated relative MSE is at most this
    ///     (`--target-error`); the samples per pixel stay the most it renders.
    /// adaptive: with target_error, give each pass's samples only to the pixels
    ///     whose error is above their share of the target (`--adaptive`).
    /// denoise: denoise the image with Open Image Denoise (`--denoise`; the
    ///     library as the command line finds it, e.g. `pip install pyoidn`); with
    ///     aov, the dict holds the noisy image as "noisy" too.
    /// light_sampler: how next-event estimation chooses a light: "power", "tree"
    ///     or "auto", the default (`--light-sampler`).
    /// guiding: path guiding for the regular integrator: "on" (a share of the
    ///     bounces drawn from distributions of incident light learned from the
    ///     render's first passes), "off", or "auto", the default (on where most of
    ///     the direct light at the surfaces the camera sees is blocked; `--guiding`).
    /// progress: True shows a progress bar on sys.stderr when it is a terminal or a
    ///     notebook's; False shows nothing; a callable is called as
    ///     progress(done, total) with the passes done and the passes in all after
    ///     every pass, on the calling thread (an exception it raises stops the
    ///     render and is raised by render()).
    ///
    /// The GIL is released while the render runs. Ctrl-C (KeyboardInterrupt) stops
    /// it between two tiles, as it stops the command line, and is raised here.
    /// Bad settings raise ValueError (TypeError for a wrong type), a render that
    /// would not fit in memory MemoryError.
    #[pyo3(
        signature = (samples=None, integrator=None, seed=0, threads=None, max_depth=None, russian=true, resolution=None, aov=AovArg::default(), time_limit=None, target_error=None, adaptive=false, denoise=false, light_sampler=LightSampler::Auto, guiding=GuidingMode::Auto, progress=Progress::default()),
        text_signature = "($self, samples=None, integrator=None, seed=0, threads=None, max_depth=None, russian=True, resolution=None, aov=(), time_limit=None, target_error=None, adaptive=False, denoise=False, light_sampler='auto', guiding='auto', progress=True)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        samples: Option<i128>,
        integrator: Option<IntegratorKind>,
        seed: i128,
        threads: Option<i128>,
        max_depth: Option<i128>,
        russian: bool,
        resolution: Option<(i128, i128)>,
        aov: AovArg,
        time_limit: Option<f64>,
        target_error: Option<f64>,
        adaptive: bool,
        denoise: bool,
        light_sampler: LightSampler,
        guiding: GuidingMode,
        progress: Progress,
    ) -> PyResult<Bound<'py, PyAny>> {
        let resolution = match resolution {
            Some((w, h)) => {
                Some((whole("the resolution's width", w, 1)?, whole("the resolution's height", h, 1)?))
            }
            None => None,
        };
        let settings = Settings {
            samples: samples.map(|n| whole("samples", n, 1)).transpose()?,
            integrator,
            seed: whole("seed", seed, 0)?,
            threads: threads.map(|n| whole("threads", n, 1)).transpose()?,
            max_depth: max_depth.map(|n| whole("max_depth", n, 0)).transpose()?,
            russian,
            resolution,
            aovs: aov.0,
            time_limit,
            target_error,
            adaptive,
            denoise,
            light_sampler,
            guiding,
        };
        super::render::render(py, &self.loaded, &settings, progress)
    }
}

/// Reads a scene file, validates it and loads the files it names.
///
/// path: the scene file (str or os.PathLike); the files it names are found relative
///     to its folder.
///
/// Raises rayfile.SceneError for a scene with errors (or a texture or mesh that
/// cannot be loaded), with the message `rayfile check` prints and the place as
/// `file`, `line` and `column`; an OSError subclass (FileNotFoundError,
/// PermissionError, ...) naming the file when it cannot be read. Warnings are
/// given as rayfile.SceneWarning.
#[pyfunction]
pub fn load(py: Python<'_>, path: PathBuf) -> PyResult<Scene> {
    let bytes = py.detach(|| std::fs::read(&path)).map_err(|e| io_error(&path, &e))?;
    let file = py.detach(|| scene::parse_bytes(&path, bytes)).map_err(|e| scene_error(py, &e))?;
    let (source, scene) = file;
    loaded(py, scene::SceneFile { path, source, scene })
}

/// Reads a scene from its text, validates it and loads the files it names.
///
/// text: the scene, in the Rayfile format.
/// base_dir: the folder the files it names (textures, meshes) are relative to.
///
/// Messages name the scene `<string>`. Raises rayfile.SceneError as load() does.
#[pyfunction]
#[pyo3(signature = (text, base_dir=PathBuf::from(".")), text_signature = "(text, base_dir='.')")]
pub fn loads(py: Python<'_>, text: String, base_dir: PathBuf) -> PyResult<Scene> {
    let name = Path::new("<string>");
    let file = py.detach(|| scene::from_text(name, text, &base_dir)).map_err(|e| scene_error(py, &e))?;
    loaded(py, file)
}

/// The scene with its files loaded, its warnings given as `SceneWarning`s.
fn loaded(py: Python<'_>, file: scene::SceneFile) -> PyResult<Scene> {
    let loaded = py.detach(|| LoadedScene::new(file)).map_err(|e| scene_error(py, &e))?;
    let category = py.get_type::<SceneWarning>();
    for w in loaded.rendered_warnings() {
        // A NUL byte of the scene's text would end the C string early.
        let text = std::ffi::CString::new(w.replace('\0', " ")).unwrap_or_default();
        PyErr::warn(py, &category, &text, 1)?;
    }
    Ok(Scene { loaded })
}

/// Loads a scene file and renders it: `rayfile.load(path).render(**settings)`.
///
/// path: the scene file (str or os.PathLike).
/// settings: the keyword arguments of Scene.render (samples, integrator, seed,
///     threads, max_depth, russian, resolution, aov, time_limit, target_error,
///     adaptive, denoise, light_sampler, guiding, progress).
///
/// Returns and raises what rayfile.load and Scene.render return and raise.
#[pyfunction]
#[pyo3(name = "render", signature = (path, **settings))]
pub fn render_file<'py>(
    py: Python<'py>,
    path: PathBuf,
    settings: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let scene = Bound::new(py, load(py, path)?)?;
    scene.call_method("render", (), settings)
}
