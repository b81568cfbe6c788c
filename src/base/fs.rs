//! Files: errors that name the file, and writes that a reader never sees half done.

use std::io::Write;
use std::path::{Path, PathBuf};

/// An I/O error on a named file.
#[derive(Debug, thiserror::Error)]
#[error("cannot {action} `{}`: {source}", path.display())]
pub struct FileError {
    /// What was being done: "read", "write", "create".
    pub action: &'static str,
    /// The file (or folder).
    pub path: PathBuf,
    /// What the system said.
    #[source]
    pub source: std::io::Error,
}

impl FileError {
    /// An error of `action` on `path`.
    pub fn new(action: &'static str, path: &Path, source: std::io::Error) -> FileError {
        FileError { action, path: path.to_path_buf(), source }
    }
}

/// Reads a whole file.
pub fn read(path: &Path) -> Result<Vec<u8>, FileError> {
    std::fs::read(path).map_err(|e| FileError::new("read", path, e))
}

/// Creates a folder and the folders above it.
pub fn create_dir_all(path: &Path) -> Result<(), FileError> {
    std::fs::create_dir_all(path).map_err(|e| FileError::new("create", path, e))
}

/// Writes `bytes` to a temporary file in `path`'s folder, then renames it over `path`,
/// so that a reader never sees a half-written file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let Some(name) = path.file_name() else {
        let e = std::io::Error::new(std::io::ErrorKind::InvalidInput, "it is not a file name");
        return Err(FileError::new("write", path, e));
    };
    let tmp: PathBuf = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        FileError::new("write", path, e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_file_and_the_action() {
        let missing = Path::new("no-such-folder-here/x.bin");
        let e = read(missing).expect_err("missing");
        assert!(e.to_string().starts_with("cannot read `no-such-folder-here/x.bin`: "), "{e}");
        let e = write_atomically(missing, b"x").expect_err("no folder");
        assert!(e.to_string().starts_with("cannot write `no-such-folder-here/x.bin`: "), "{e}");
        assert!(!missing.exists());
    }
}
