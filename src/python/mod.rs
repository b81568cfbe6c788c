//! The Python module `rayfile` (cargo feature `python`, built by maturin from
//! `pyproject.toml`; docs/python.md): scenes loaded and rendered to numpy arrays,
//! images compared and written. The package `python/rayfile/` re-exports it and
//! holds its type stubs.

mod arrays;
mod errors;
mod render;
mod scene;

use pyo3::prelude::*;

/// Renders Rayfile scenes to numpy arrays.
#[pymodule]
#[pyo3(name = "_rayfile")]
fn rayfile_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SceneError", py.get_type::<errors::SceneError>())?;
    m.add("SceneWarning", py.get_type::<errors::SceneWarning>())?;
    m.add_class::<scene::Scene>()?;
    m.add_class::<arrays::Comparison>()?;
    m.add_function(wrap_pyfunction!(scene::load, m)?)?;
    m.add_function(wrap_pyfunction!(scene::loads, m)?)?;
    m.add_function(wrap_pyfunction!(scene::render_file, m)?)?;
    m.add_function(wrap_pyfunction!(arrays::compare, m)?)?;
    m.add_function(wrap_pyfunction!(arrays::write, m)?)?;
    Ok(())
}
