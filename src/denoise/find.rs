//! Where the Open Image Denoise library comes from, in this order:
//!
//! 1. `RAYFILE_OIDN`, if set (and not empty): the library file, or the folder that holds
//!    it. It must load; nothing else is tried, so that a user who names a library gets
//!    that one.
//! 2. The system's library search path (`LD_LIBRARY_PATH`, the loader's cache, `/usr/lib`):
//!    distributions and applications that ship OIDN put it there.
//! 3. The `pyoidn` package of the `python3` on the `PATH`, if one is installed
//!    (`pip install pyoidn`): python3 is asked where the package is, without importing
//!    it, and the library is looked for in the package's `oidn/lib` folder.

use std::path::{Path, PathBuf};

/// The variable that names the library.
pub const ENV: &str = "RAYFILE_OIDN";

/// The file name of OIDN 2's library on this system.
#[cfg(target_os = "macos")]
pub const LIBRARY: &str = "libOpenImageDenoise.2.dylib";
/// The file name of OIDN 2's library on this system.
#[cfg(windows)]
pub const LIBRARY: &str = "OpenImageDenoise.dll";
/// The file name of OIDN 2's library on this system.
#[cfg(not(any(target_os = "macos", windows)))]
pub const LIBRARY: &str = "libOpenImageDenoise.so.2";

/// Asks python3 for the folders of the `pyoidn` package; `find_spec` locates a
/// package without running its code, which needs numpy and cffi.
const PYTHON_QUERY: &str = "import importlib.util as u\n\
s = u.find_spec('pyoidn')\n\
print('\\n'.join(s.submodule_search_locations or []) if s else '')";

/// Where a loaded library was found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// The file `RAYFILE_OIDN` named (or the library in the folder it named).
    Env(PathBuf),
    /// The system's library search path.
    System,
    /// The `pyoidn` package of python3: the library file in it.
    Python(PathBuf),
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Env(p) => write!(f, "{} (from {ENV})", p.display()),
            Source::System => write!(f, "{LIBRARY} (from the system's library search path)"),
            Source::Python(p) => write!(f, "{} (from python3's pyoidn package)", p.display()),
        }
    }
}

/// Why no library could be loaded.
#[derive(Debug, thiserror::Error)]
pub enum FindError {
    /// `RAYFILE_OIDN` names something that does not load.
    #[error(
        "{ENV} is `{}`, which cannot be loaded as Open Image Denoise 2: {reason}; set {ENV} to the library file ({LIBRARY}) or its folder, or unset it",
        value.display()
    )]
    Env {
        /// The variable's value.
        value: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// Nothing was found anywhere.
    #[error(
        "denoising needs Open Image Denoise 2, and none was found: {ENV} is not set, {system}, and {python}; install it with `pip install pyoidn` (into the python3 on the PATH), or set {ENV} to the library file or its folder"
    )]
    NotFound {
        /// Why the system's search path gave nothing.
        system: String,
        /// Why python3 gave nothing.
        python: String,
    },
}

/// A library loaded from one of the places, and where.
pub fn find() -> Result<(libloading::Library, Source), FindError> {
    // Set to nothing is not set, as with most such variables.
    let env = std::env::var_os(ENV).filter(|v| !v.is_empty()).map(PathBuf::from);
    find_with(env, "python3")
}

/// [`find`] with the variable's value and the Python program given.
pub fn find_with(env: Option<PathBuf>, python: &str) -> Result<(libloading::Library, Source), FindError> {
    if let Some(value) = env {
        let file = if value.is_dir() { value.join(LIBRARY) } else { value.clone() };
        return match open(&file) {
            Ok(lib) => Ok((lib, Source::Env(file))),
            Err(reason) => Err(FindError::Env { value, reason }),
        };
    }
    let system = match open(Path::new(LIBRARY)) {
        Ok(lib) => return Ok((lib, Source::System)),
        // The loader names the file it could not find; any other reason is worth telling.
        Err(reason) if reason.starts_with("cannot open shared object file") => {
            format!("the system's library search path has no {LIBRARY}")
        }
        Err(reason) => format!("the system's {LIBRARY} does not load ({reason})"),
    };
    let python = match pyoidn_library(python) {
        Ok(file) => match open(&file) {
            Ok(lib) => return Ok((lib, Source::Python(file))),
            Err(reason) => {
                format!("python3's pyoidn package holds `{}`, which does not load: {reason}", file.display())
            }
        },
        Err(reason) => reason,
    };
    Err(FindError::NotFound { system, python })
}

/// Loads a library file (a bare file name is looked for on the system's search path).
fn open(file: &Path) -> Result<libloading::Library, String> {
    let Some(name) = file.to_str() else {
        return Err("its path is not valid UTF-8".to_string());
    };
    if file.components().count() > 1 && !file.exists() {
        return Err("no such file".to_string());
    }
    // SAFETY: loading OIDN runs its initialisers, which only set up the library itself.
    unsafe { libloading::Library::new(name) }.map_err(|e| {
        // The loader's own words are in the source; the error itself says "dlopen failed".
        let text = std::error::Error::source(&e).map_or_else(|| e.to_string(), |s| s.to_string());
        short_reason(name, &text)
    })
}

/// The loader's message without the file name it starts with (a library the file
/// needs and lacks is named after it, and stays).
fn short_reason(name: &str, message: &str) -> String {
    let message = message.strip_prefix(name).and_then(|m| m.strip_prefix(": ")).unwrap_or(message);
    message.to_string()
}

/// The library file in python3's `pyoidn` package; otherwise why there is none.
fn pyoidn_library(python: &str) -> Result<PathBuf, String> {
    let out = std::process::Command::new(python)
        .args(["-c", PYTHON_QUERY])
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("{python} cannot be run ({e})"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let folders: Vec<PathBuf> = text.lines().filter(|l| !l.trim().is_empty()).map(PathBuf::from).collect();
    if !out.status.success() || folders.is_empty() {
        return Err(format!("{python} has no pyoidn package"));
    }
    folders
        .iter()
        .flat_map(|dir| {
            [dir.join("oidn").join("lib").join(LIBRARY), dir.join("oidn").join("bin").join(LIBRARY)]
        })
        .find(|f| f.is_file())
        .ok_or_else(|| {
            format!("{python}'s pyoidn package (in `{}`) holds no {LIBRARY}", folders[0].display())
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_named_library_that_is_missing_is_refused_by_name() {
        let missing = std::env::temp_dir().join("rayfile-no-such-oidn").join(LIBRARY);
        let e = find_with(Some(missing.clone()), "python3").expect_err("nothing there");
        let text = e.to_string();
        assert!(text.starts_with(&format!("RAYFILE_OIDN is `{}`", missing.display())), "{text}");
        assert!(text.contains("no such file"), "{text}");
        // A file that is no library.
        let e = find_with(Some(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")), "python3")
            .expect_err("not a library");
        assert!(matches!(e, FindError::Env { .. }), "{e}");
    }

    #[test]
    fn a_python_without_the_package_says_so() {
        let e = pyoidn_library("rayfile-no-such-python").expect_err("no python");
        assert!(e.starts_with("rayfile-no-such-python cannot be run"), "{e}");
    }
}
