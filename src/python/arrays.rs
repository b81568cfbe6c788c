//! Images as numpy arrays: a render's image and AOVs handed to Python, arrays taken
//! back to write (`rayfile.write`) or compare (`rayfile.compare`) them.

use super::errors::{file_error, image_error};
use crate::aov::{Aov, AovSet};
use crate::film::{Channel, Format, Image, encode_pfm_grey};
use crate::render::Accumulator;
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use std::path::PathBuf;

/// An array of `dims` holding `values` (row-major, rows top to bottom).
fn array<'py>(py: Python<'py>, dims: &[usize], values: Vec<f32>) -> PyResult<Bound<'py, PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(dims), values)
        .map_err(|e| PyValueError::new_err(format!("cannot shape the image as {dims:?}: {e}")))?;
    Ok(a.into_pyarray(py).into_any())
}

/// The image as an array of shape (height, width, 3).
fn image_array<'py>(py: Python<'py>, image: Image) -> PyResult<Bound<'py, PyAny>> {
    let dims = [image.height as usize, image.width as usize, 3];
    array(py, &dims, image.pixels.into_iter().flatten().collect())
}

/// One AOV's channels as an array: (height, width) for one channel, (height, width,
/// channels) for more.
fn channels_array<'py>(
    py: Python<'py>,
    (width, height): (u32, u32),
    channels: &[Channel],
) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = (width as usize, height as usize);
    match channels {
        [one] => array(py, &[h, w], one.values.clone()),
        many => {
            let values = (0..w * h).flat_map(|i| many.iter().map(move |c| c.values[i])).collect();
            array(py, &[h, w, many.len()], values)
        }
    }
}

/// What `Scene.render` returns of a render's sums: the image's array alone (the
/// denoised one, when `denoised` holds it), or with the AOVs `asked` a dict of arrays
/// keyed "image", "noisy" (when denoised) and each AOV's name.
pub fn outputs<'py>(
    py: Python<'py>,
    acc: &Accumulator,
    asked: AovSet,
    denoised: Option<Image>,
) -> PyResult<Bound<'py, PyAny>> {
    let noisy = acc.image();
    let size = (noisy.width, noisy.height);
    let (image, noisy) = match denoised {
        Some(d) => (d, Some(noisy)),
        None => (noisy, None),
    };
    let image = image_array(py, image)?;
    if asked.is_empty() {
        return Ok(image);
    }
    let dict = PyDict::new(py);
    dict.set_item("image", image)?;
    if let Some(n) = noisy {
        dict.set_item("noisy", image_array(py, n)?)?;
    }
    for (aov, channels) in acc.aov_channels() {
        if asked.contains(aov) {
            dict.set_item(aov.name(), channels_array(py, size, &channels)?)?;
        }
    }
    Ok(dict.into_any())
}

/// An array-like as contiguous float32 values with their shape.
fn values_of(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<usize>, Vec<f32>)> {
    let np = obj.py().import("numpy")?;
    let kwargs = PyDict::new(obj.py());
    kwargs.set_item("dtype", "float32")?;
    let converted = np.call_method("ascontiguousarray", (obj,), Some(&kwargs)).map_err(|e| {
        PyTypeError::new_err(format!("{what} must be an array of numbers: {}", e.value(obj.py())))
    })?;
    let a: PyReadonlyArrayDyn<'_, f32> = converted.extract()?;
    let values = a.as_slice().map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?.to_vec();
    Ok((a.shape().to_vec(), values))
}

/// An array of shape (height, width, 3) as an image.
fn image_of(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Image> {
    let (shape, values) = values_of(obj, what)?;
    let [h, w, 3] = shape[..] else {
        return Err(PyValueError::new_err(format!(
            "{what} must have the shape (height, width, 3), not {}",
            show_shape(&shape)
        )));
    };
    let (width, height) = size(w, h, what)?;
    let pixels = values.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    Ok(Image { width, height, pixels })
}

/// A width and height in pixels, at least 1 x 1.
fn size(w: usize, h: usize, what: &str) -> PyResult<(u32, u32)> {
    match (u32::try_from(w), u32::try_from(h)) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => Err(PyValueError::new_err(format!("{what} has {w} x {h} pixels: it must have at least 1 x 1"))),
    }
}

/// `(2, 3, 4)` as Python writes a shape.
fn show_shape(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        many => format!("({})", many.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// An image given as an array or as the path of a PFM file.
fn image_or_file(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Image> {
    if obj.is_instance_of::<PyString>() || obj.hasattr("__fspath__")? {
        let path: PathBuf = obj.extract()?;
        return Image::read_pfm(&path).map_err(|e| image_error(&e));
    }
    image_of(obj, what)
}

/// The AOVs of a dict such as `Scene.render(aov=...)` returns, checked against the
/// image's size, in the order the renderer writes them.
fn aovs_of(dict: &Bound<'_, PyDict>, image: &Image) -> PyResult<Vec<(Aov, Vec<Channel>)>> {
    let mut out = Vec::new();
    for (key, value) in dict.iter() {
        let name: String = key.extract().map_err(|_| PyTypeError::new_err("the dict's keys must be str"))?;
        if name == "image" {
            continue;
        }
        let Some(aov) = Aov::ALL.into_iter().find(|a| a.name() == name) else {
            let known: Vec<&str> = Aov::ALL.iter().map(|a| a.name()).collect();
            return Err(PyValueError::new_err(format!(
                "unknown AOV `{name}`: the dict holds \"image\" and any of {}",
                known.join(", ")
            )));
        };
        let names = aov.channels();
        let (shape, values) = values_of(&value, &format!("the AOV `{name}`"))?;
        let (h, w) = (image.height as usize, image.width as usize);
        let expected: Vec<usize> = if names.len() == 1 { vec![h, w] } else { vec![h, w, names.len()] };
        if shape != expected {
            return Err(PyValueError::new_err(format!(
                "the AOV `{name}` must have the shape {} (the image's size), not {}",
                show_shape(&expected),
                show_shape(&shape)
            )));
        }
        let k = names.len();
        let channels = (0..k)
            .map(|c| Channel {
                name: format!("{name}.{}", names[c]),
                values: values.iter().skip(c).step_by(k).copied().collect(),
            })
            .collect();
        out.push((aov, channels));
    }
    out.sort_by_key(|(a, _)| Aov::ALL.iter().position(|b| b == a));
    Ok(out)
}

/// Writes an image file as the renderer writes it; the extension of `path` picks the
/// format, and the file is written atomically (a reader never sees half of it).
///
/// path: the file (str or os.PathLike): .png (8-bit sRGB, clamped), .exr or .pfm
///     (32-bit float, linear).
/// image: an array of shape (height, width, 3), linear RGB, rows top to bottom; or
///     one of shape (height, width) for a greyscale .pfm; or a dict such as
///     Scene.render(aov=...) returns, whose AOVs become layers of an .exr file or
///     PFM files beside any other (`out.albedo.pfm`, ...), as `rayfile render
///     --aov` writes them.
///
/// Raises ValueError for an unknown extension or an array of the wrong shape,
/// an OSError subclass naming the file when it cannot be written.
#[pyfunction]
pub fn write(py: Python<'_>, path: PathBuf, image: &Bound<'_, PyAny>) -> PyResult<()> {
    let format = Format::from_path(&path).map_err(|e| image_error(&e))?;
    if let Ok(dict) = image.cast::<PyDict>() {
        let main = dict
            .get_item("image")?
            .ok_or_else(|| PyValueError::new_err("the dict has no \"image\" to write"))?;
        let picture = image_of(&main, "the image")?;
        let aovs = aovs_of(dict, &picture)?;
        let written = py.detach(|| crate::output::write_image(&picture, &aovs, &path));
        return written.map_err(|e| image_error(&e));
    }
    let (shape, values) = values_of(image, "the image")?;
    if let ([h, w], Format::Pfm) = (&shape[..], format) {
        let (w, h) = size(*w, *h, "the image")?;
        let bytes = encode_pfm_grey(w, h, &values);
        return py.detach(|| crate::base::fs::write_atomically(&path, &bytes)).map_err(|e| file_error(&e));
    }
    if shape.len() == 2 {
        return Err(PyValueError::new_err(format!(
            "a greyscale image (height, width) is written as PFM only, not as {}; give it 3 channels",
            format.name()
        )));
    }
    let picture = image_of(image, "the image")?;
    py.detach(|| picture.write(&path)).map_err(|e| image_error(&e))
}

/// The figures of `rayfile compare`: how an image differs from a reference.
///
/// str() gives the line `rayfile compare` prints.
#[pyclass(module = "rayfile", frozen)]
pub struct Comparison {
    figures: crate::metrics::Comparison,
}

#[pymethods]
impl Comparison {
    /// Mean of the image's channels over all pixels.
    #[getter]
    fn mean(&self) -> f64 {
        self.figures.mean
    }

    /// Mean of the reference's channels over all pixels.
    #[getter]
    fn reference_mean(&self) -> f64 {
        self.figures.reference_mean
    }

    /// mean / reference_mean - 1 (0.01: the image is 1% brighter).
    #[getter]
    fn mean_difference(&self) -> f64 {
        self.figures.mean_difference()
    }

    /// Relative MSE: the mean over pixels and channels of
    /// (x - ref)^2 / (ref^2 + 0.01).
    #[getter]
    fn rel_mse(&self) -> f64 {
        self.figures.rel_mse
    }

    /// Mean relative error of the means of 8 x 8 pixel blocks, over the blocks whose
    /// reference mean is above 0.001 (0.01: 1%).
    #[getter]
    fn block_error(&self) -> f64 {
        self.figures.block_error
    }

    fn __str__(&self) -> String {
        self.figures.to_string()
    }

    fn __repr__(&self) -> String {
        format!("<rayfile.Comparison: {}>", self.figures)
    }
}

/// Compares an image with a reference: the figures `rayfile compare` prints.
///
/// image: the image to judge: an array of shape (height, width, 3), or the path of a
///     PFM file.
/// reference: the reference, the same way, of the same size.
///
/// Returns a rayfile.Comparison (mean, reference_mean, mean_difference, rel_mse,
/// block_error; str() gives the line `rayfile compare` prints). Raises ValueError for
/// images of different sizes.
#[pyfunction]
pub fn compare(
    py: Python<'_>,
    image: &Bound<'_, PyAny>,
    reference: &Bound<'_, PyAny>,
) -> PyResult<Comparison> {
    let a = image_or_file(image, "the image")?;
    let b = image_or_file(reference, "the reference")?;
    if (a.width, a.height) != (b.width, b.height) {
        return Err(PyValueError::new_err(format!(
            "the images differ in size: {} x {} and {} x {}",
            a.width, a.height, b.width, b.height
        )));
    }
    Ok(Comparison { figures: py.detach(|| crate::metrics::compare(&a, &b)) })
}
