"""Type stubs of the native module of rayfile (see the package's docstring)."""

import os
import pathlib
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

_Path = Union[str, "os.PathLike[str]"]
_Array = npt.NDArray[np.float32]
_Point = Tuple[float, float, float]
_Progress = Union[bool, Callable[[int, int], object]]

__version__: str

class SceneError(Exception):
    """A scene that could not be loaded.

    Its message is the diagnostic `rayfile check` prints (every error, each with
    its line and a caret). `file`, `line` and `column` (1-based, as printed) say where
    the first error is; `errors` lists every error as (line, column, message).
    """

    file: str
    """The scene file as given (`<string>` for a scene given as text)."""
    line: Optional[int]
    """The line of the first error, counted from 1."""
    column: Optional[int]
    """The column of the first error, counted in characters from 1."""
    errors: List[Tuple[int, int, str]]
    """Every error as (line, column, message), in file order."""

class SceneWarning(UserWarning):
    """Something a scene does that is allowed but probably not meant (the warnings
    `rayfile check` prints).
    """

class Scene:
    """A scene, read, validated and with the files it names (textures, meshes) loaded.

    Made by `rayfile.load(path)` or `rayfile.loads(text)`; `render()` renders it, as
    often and with whatever settings one likes. Its attributes are what
    `rayfile check` prints.
    """

    @property
    def path(self) -> pathlib.Path:
        """The scene file as given to `load()` (a pathlib.Path), `<string>` for `loads()`."""
    @property
    def resolution(self) -> Tuple[int, int]:
        """The image size (width, height) of `#resolution`."""
    @property
    def samples(self) -> int:
        """Samples per pixel: `#N` times the `#SW` x `#SH` stratification cells."""
    @property
    def samples_per_cell(self) -> int:
        """Samples per stratification cell (`#N`): what `render(samples=...)` replaces."""
    @property
    def strata(self) -> Tuple[int, int]:
        """Stratification cells across and down a pixel (`#SW`, `#SH`)."""
    @property
    def integrator(self) -> str:
        """The integrator the scene chooses: "regular", "backward", "backandreg" or
        "bidirectional".
        """
    @property
    def depositories(self) -> Optional[Tuple[int, int, int]]:
        """The depositories of the backward integrators as (width, height, rays per light),
        None for the others.
        """
    @property
    def shapes(self) -> int:
        """Number of shapes (a mesh counts as one)."""
    @property
    def lights(self) -> int:
        """Number of shapes that emit light."""
    @property
    def meshes(self) -> int:
        """Number of mesh files the scene reads."""
    @property
    def materials(self) -> int:
        """Number of materials."""
    @property
    def textures(self) -> int:
        """Number of textures."""
    @property
    def vertices(self) -> int:
        """Number of `#vertex` commands."""
    @property
    def bounds(self) -> Optional[Tuple[_Point, _Point]]:
        """The corners ((x, y, z), (x, y, z)) of a box around every shape, None for a
        scene without shapes.
        """
    @property
    def warnings(self) -> List[str]:
        """The scene's warnings, each as `rayfile check` prints it (file, line, column,
        the line and a caret). `load()` also gives each as a `rayfile.SceneWarning`.
        """
    @overload
    def render(
        self,
        samples: Optional[int] = None,
        integrator: Optional[str] = None,
        seed: int = 0,
        threads: Optional[int] = None,
        max_depth: Optional[int] = None,
        russian: bool = True,
        resolution: Optional[Tuple[int, int]] = None,
        aov: Tuple[()] = (),
        time_limit: Optional[float] = None,
        target_error: Optional[float] = None,
        adaptive: bool = False,
        denoise: bool = False,
        light_sampler: str = "auto",
        guiding: str = "auto",
        progress: _Progress = True,
    ) -> _Array:
        """Renders the scene; returns the image as a float32 numpy array of shape
        (height, width, 3), linear RGB, rows top to bottom: the very values that
        `rayfile render -o image.pfm` writes with the same settings.

        Every setting is optional; each does what the option of `rayfile render` does.

        samples: samples per stratification cell, replacing `#N` (`--samples`); the
            image gets `samples` x `#SW` x `#SH` samples per pixel.
        integrator: "regular", "backward", "backandreg" or "bidirectional" instead of
            the scene's (`--integrator`).
        seed: seed of every random stream (`--seed`). The same scene, seed and
            samples give the same image bits for any number of threads.
        threads: worker threads; None uses every core (`--threads`).
        max_depth: largest number of scattering events of a path (`--max-depth`).
        russian: False ignores the scene's `#russian`: paths end at the maximum
            depth only (`--no-russian`).
        resolution: the image size (width, height) instead of `#resolution`
            (`--resolution`).
        aov: first-hit AOVs to render besides the image, any of "albedo", "normal",
            "depth" and "spp" (a sequence, or one comma-separated string; `--aov`).
            With any, the result is a dict of arrays keyed "image" and each AOV's
            name: albedo and normal of shape (height, width, 3), depth and spp of
            shape (height, width).
        time_limit: stop after about this many seconds, counted from this call:
            pass after pass, none started that is predicted to end more than 5% late,
            at least one (`--time-limit`).
        target_error: stop once the image's estimated relative MSE is at most this
            (`--target-error`); the samples per pixel stay the most it renders.
        adaptive: with target_error, give each pass's samples only to the pixels
            whose error is above their share of the target (`--adaptive`).
        denoise: denoise the image with Open Image Denoise (`--denoise`; the
            library as the command line finds it, e.g. `pip install pyoidn`); with
            aov, the dict holds the noisy image as "noisy" too.
        light_sampler: how next-event estimation chooses a light: "power", "tree"
            or "auto", the default (`--light-sampler`).
        guiding: path guiding for the regular integrator: "on" (a share of the
            bounces drawn from distributions of incident light learned from the
            render's first passes), "off", or "auto", the default (on where most of
            the direct light at the surfaces the camera sees is blocked; `--guiding`).
        progress: True shows a progress bar on sys.stderr when it is a terminal or a
            notebook's; False shows nothing; a callable is called as
            progress(done, total) with the passes done and the passes in all after
            every pass, on the calling thread (an exception it raises stops the
            render and is raised by render()).

        The GIL is released while the render runs. Ctrl-C (KeyboardInterrupt) stops
        it between two tiles, as it stops the command line, and is raised here.
        Bad settings raise ValueError (TypeError for a wrong type), a render that
        would not fit in memory MemoryError.
        """
    @overload
    def render(
        self,
        samples: Optional[int] = None,
        integrator: Optional[str] = None,
        seed: int = 0,
        threads: Optional[int] = None,
        max_depth: Optional[int] = None,
        russian: bool = True,
        resolution: Optional[Tuple[int, int]] = None,
        aov: Union[str, Sequence[str]] = (),
        time_limit: Optional[float] = None,
        target_error: Optional[float] = None,
        adaptive: bool = False,
        denoise: bool = False,
        light_sampler: str = "auto",
        guiding: str = "auto",
        progress: _Progress = True,
    ) -> Union[_Array, Dict[str, _Array]]:
        """Renders the scene; returns the image as a float32 numpy array of shape
        (height, width, 3), linear RGB, rows top to bottom: the very values that
        `rayfile render -o image.pfm` writes with the same settings.

        Every setting is optional; each does what the option of `rayfile render` does.

        samples: samples per stratification cell, replacing `#N` (`--samples`); the
            image gets `samples` x `#SW` x `#SH` samples per pixel.
        integrator: "regular", "backward", "backandreg" or "bidirectional" instead of
            the scene's (`--integrator`).
        seed: seed of every random stream (`--seed`). The same scene, seed and
            samples give the same image bits for any number of threads.
        threads: worker threads; None uses every core (`--threads`).
        max_depth: largest number of scattering events of a path (`--max-depth`).
        russian: False ignores the scene's `#russian`: paths end at the maximum
            depth only (`--no-russian`).
        resolution: the image size (width, height) instead of `#resolution`
            (`--resolution`).
        aov: first-hit AOVs to render besides the image, any of "albedo", "normal",
            "depth" and "spp" (a sequence, or one comma-separated string; `--aov`).
            With any, the result is a dict of arrays keyed "image" and each AOV's
            name: albedo and normal of shape (height, width, 3), depth and spp of
            shape (height, width).
        time_limit: stop after about this many seconds, counted from this call:
            pass after pass, none started that is predicted to end more than 5% late,
            at least one (`--time-limit`).
        target_error: stop once the image's estimated relative MSE is at most this
            (`--target-error`); the samples per pixel stay the most it renders.
        adaptive: with target_error, give each pass's samples only to the pixels
            whose error is above their share of the target (`--adaptive`).
        denoise: denoise the image with Open Image Denoise (`--denoise`; the
            library as the command line finds it, e.g. `pip install pyoidn`); with
            aov, the dict holds the noisy image as "noisy" too.
        light_sampler: how next-event estimation chooses a light: "power", "tree"
            or "auto", the default (`--light-sampler`).
        guiding: path guiding for the regular integrator: "on" (a share of the
            bounces drawn from distributions of incident light learned from the
            render's first passes), "off", or "auto", the default (on where most of
            the direct light at the surfaces the camera sees is blocked; `--guiding`).
        progress: True shows a progress bar on sys.stderr when it is a terminal or a
            notebook's; False shows nothing; a callable is called as
            progress(done, total) with the passes done and the passes in all after
            every pass, on the calling thread (an exception it raises stops the
            render and is raised by render()).

        The GIL is released while the render runs. Ctrl-C (KeyboardInterrupt) stops
        it between two tiles, as it stops the command line, and is raised here.
        Bad settings raise ValueError (TypeError for a wrong type), a render that
        would not fit in memory MemoryError.
        """

class Comparison:
    """The figures of `rayfile compare`: how an image differs from a reference.

    str() gives the line `rayfile compare` prints.
    """

    @property
    def mean(self) -> float:
        """Mean of the image's channels over all pixels."""
    @property
    def reference_mean(self) -> float:
        """Mean of the reference's channels over all pixels."""
    @property
    def mean_difference(self) -> float:
        """mean / reference_mean - 1 (0.01: the image is 1% brighter)."""
    @property
    def rel_mse(self) -> float:
        """Relative MSE: the mean over pixels and channels of
        (x - ref)^2 / (ref^2 + 0.01).
        """
    @property
    def block_error(self) -> float:
        """Mean relative error of the means of 8 x 8 pixel blocks, over the blocks whose
        reference mean is above 0.001 (0.01: 1%).
        """

def load(path: _Path) -> Scene:
    """Reads a scene file, validates it and loads the files it names.

    path: the scene file (str or os.PathLike); the files it names are found relative
        to its folder.

    Raises rayfile.SceneError for a scene with errors (or a texture or mesh that
    cannot be loaded), with the message `rayfile check` prints and the place as
    `file`, `line` and `column`; an OSError subclass (FileNotFoundError,
    PermissionError, ...) naming the file when it cannot be read. Warnings are
    given as rayfile.SceneWarning.
    """

def loads(text: str, base_dir: _Path = ".") -> Scene:
    """Reads a scene from its text, validates it and loads the files it names.

    text: the scene, in the Rayfile format.
    base_dir: the folder the files it names (textures, meshes) are relative to.

    Messages name the scene `<string>`. Raises rayfile.SceneError as load() does.
    """

def render(path: _Path, **settings: object) -> Union[_Array, Dict[str, _Array]]:
    """Loads a scene file and renders it: `rayfile.load(path).render(**settings)`.

    path: the scene file (str or os.PathLike).
    settings: the keyword arguments of Scene.render (samples, integrator, seed,
        threads, max_depth, russian, resolution, aov, time_limit, target_error,
        adaptive, denoise, light_sampler, guiding, progress).

    Returns and raises what rayfile.load and Scene.render return and raise.
    """

def compare(image: Union[npt.ArrayLike, _Path], reference: Union[npt.ArrayLike, _Path]) -> Comparison:
    """Compares an image with a reference: the figures `rayfile compare` prints.

    image: the image to judge: an array of shape (height, width, 3), or the path of a
        PFM file.
    reference: the reference, the same way, of the same size.

    Returns a rayfile.Comparison (mean, reference_mean, mean_difference, rel_mse,
    block_error; str() gives the line `rayfile compare` prints). Raises ValueError for
    images of different sizes.
    """

def write(path: _Path, image: Union[npt.ArrayLike, Dict[str, npt.ArrayLike]]) -> None:
    """Writes an image file as the renderer writes it; the extension of `path` picks the
    format, and the file is written atomically (a reader never sees half of it).

    path: the file (str or os.PathLike): .png (8-bit sRGB, clamped), .exr or .pfm
        (32-bit float, linear).
    image: an array of shape (height, width, 3), linear RGB, rows top to bottom; or
        one of shape (height, width) for a greyscale .pfm; or a dict such as
        Scene.render(aov=...) returns, whose AOVs become layers of an .exr file or
        PFM files beside any other (`out.albedo.pfm`, ...), as `rayfile render
        --aov` writes them.

    Raises ValueError for an unknown extension or an array of the wrong shape,
    an OSError subclass naming the file when it cannot be written.
    """
