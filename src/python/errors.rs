//! The library's errors as Python exceptions: scene errors as `rayfile.SceneError` with
//! the place they point at, files as the `OSError` subclass of their errno, bad
//! settings as `ValueError`.

use crate::base::fs::FileError;
use crate::film::ImageError;
use crate::scene;
use crate::session::RenderError;
use pyo3::exceptions::{PyException, PyMemoryError, PyOSError, PyRuntimeError, PyUserWarning, PyValueError};
use pyo3::prelude::*;
use std::path::Path;

pyo3::create_exception!(
    rayfile,
    SceneError,
    PyException,
    "A scene that could not be loaded.\n\nIts message is the diagnostic `rayfile check` prints (every error, each with\nits line and a caret). `file`, `line` and `column` (1-based, as printed) say where\nthe first error is; `errors` lists every error as (line, column, message)."
);

pyo3::create_exception!(
    rayfile,
    SceneWarning,
    PyUserWarning,
    "Something a scene does that is allowed but probably not meant (the warnings\n`rayfile check` prints)."
);

/// A scene error as `rayfile.SceneError`, with its place as attributes.
pub fn scene_error(py: Python<'_>, e: &scene::SceneError) -> PyErr {
    let err = SceneError::new_err(e.to_string());
    let first = e.diagnostics.first().map(|d| d.span);
    let errors: Vec<(u32, u32, String)> =
        e.diagnostics.iter().map(|d| (d.span.line, d.span.col, d.message.clone())).collect();
    let value = err.value(py);
    let set = || -> PyResult<()> {
        value.setattr("file", e.file.to_string_lossy().into_owned())?;
        value.setattr("line", first.map(|s| s.line))?;
        value.setattr("column", first.map(|s| s.col))?;
        value.setattr("errors", errors)
    };
    match set() {
        Ok(()) => err,
        Err(failed) => failed,
    }
}

/// An I/O error on `path` as the `OSError` subclass of its errno (`FileNotFoundError`,
/// `PermissionError`, ...), with the file as its `filename`.
pub fn io_error(path: &Path, e: &std::io::Error) -> PyErr {
    let name = path.to_string_lossy().into_owned();
    match e.raw_os_error() {
        // OSError(errno, strerror, filename) builds the subclass of the errno.
        Some(code) => {
            let text = e.to_string();
            let strerror = text.strip_suffix(&format!(" (os error {code})")).unwrap_or(&text).to_string();
            PyOSError::new_err((code, strerror, name))
        }
        None => PyOSError::new_err(format!("`{name}`: {e}")),
    }
}

/// A file error as [`io_error`] gives it.
pub fn file_error(e: &FileError) -> PyErr {
    io_error(&e.path, &e.source)
}

/// An image that could not be read or written: `OSError` for the file, `ValueError`
/// for a format or a content that does not do.
pub fn image_error(e: &ImageError) -> PyErr {
    match e {
        ImageError::File(f) => file_error(f),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// A render that could not be done.
pub fn render_error(e: &RenderError) -> PyErr {
    match e {
        RenderError::Settings(m) => PyValueError::new_err(m.clone()),
        RenderError::Memory(m) => PyMemoryError::new_err(m.to_string()),
        RenderError::File(f) => file_error(f),
        RenderError::Image(i) => image_error(i),
        other => PyRuntimeError::new_err(other.to_string()),
    }
}
