//! The scene language: lexer, parser, validated model and diagnostics.

pub mod commands;
pub mod diagnostics;
pub mod lexer;
pub mod model;
pub mod parser;
pub mod writer;

pub use diagnostics::{Diagnostic, SceneError, Severity, Span};
pub use model::*;
pub use parser::{check_image_memory, parse};

use std::path::{Path, PathBuf};

/// A scene file, read, parsed and validated. The files it names (textures) are not
/// opened here: building the world loads them.
#[derive(Debug)]
pub struct SceneFile {
    /// The file as given.
    pub path: PathBuf,
    /// Its text (for printing warnings).
    pub source: String,
    /// The validated model.
    pub scene: Scene,
}

impl SceneFile {
    /// The warnings, each formatted with file, line, column and caret.
    pub fn rendered_warnings(&self) -> Vec<String> {
        self.scene.warnings.iter().map(|w| w.render(&self.path, &self.source)).collect()
    }

    /// An error at `span` of this file, with its text to point into.
    pub fn error(&self, diagnostics: Vec<Diagnostic>) -> SceneError {
        SceneError { file: self.path.clone(), source: self.source.clone(), diagnostics }
    }
}

/// Reads, parses and validates a scene file.
pub fn load(path: &Path) -> Result<SceneFile, SceneError> {
    let bytes = std::fs::read(path).map_err(|e| SceneError {
        file: path.to_path_buf(),
        source: String::new(),
        diagnostics: vec![Diagnostic::error(
            Span { line: 1, col: 1, ..Span::default() },
            format!("cannot read the scene file: {e}"),
        )],
    })?;
    let (source, scene) = parse_bytes(path, bytes)?;
    Ok(SceneFile { path: path.to_path_buf(), source, scene })
}

/// Parses and validates a scene given as text rather than read from a file: `name`
/// names it in messages (e.g. `<string>`), and the files it names are relative to `dir`.
pub fn from_text(name: &Path, source: String, dir: &Path) -> Result<SceneFile, SceneError> {
    match parse(&source, dir) {
        Ok(scene) => Ok(SceneFile { path: name.to_path_buf(), source, scene }),
        Err(diagnostics) => Err(SceneError { file: name.to_path_buf(), source, diagnostics }),
    }
}

/// Checks that a scene file's bytes are UTF-8 text, then parses and validates them.
/// `path` names the file in messages, and texture names are relative to its folder;
/// the textures themselves are not opened (building the world does that).
///
/// Returns the text with the scene, or the errors with the text they point into.
pub fn parse_bytes(path: &Path, bytes: Vec<u8>) -> Result<(String, Scene), SceneError> {
    let fail = |source: String, diagnostics| SceneError { file: path.to_path_buf(), source, diagnostics };
    let source = match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => {
            let good = e.utf8_error().valid_up_to();
            let prefix = &e.as_bytes()[..good];
            let lines = prefix.iter().filter(|&&b| b == b'\n').count();
            let line = u32::try_from(lines).unwrap_or(u32::MAX).saturating_add(1);
            let line_start = prefix.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
            // The prefix is valid UTF-8, so counting its characters is exact.
            let chars = String::from_utf8_lossy(&prefix[line_start..]).chars().count();
            let col = u32::try_from(chars).unwrap_or(u32::MAX).saturating_add(1);
            let byte = e.as_bytes().get(good).copied().unwrap_or(0);
            // The bytes before the bad one are valid, so the lossy text keeps their
            // offsets and the caret lands on the replacement character.
            let text = String::from_utf8_lossy(e.as_bytes()).into_owned();
            let span = Span { offset: good.min(text.len()), line, col, len: 1 };
            let text = if text.is_char_boundary(span.offset) { text } else { String::new() };
            let msg =
                format!("the file is not UTF-8 text: byte 0x{byte:02X} is not valid here; save it as UTF-8");
            return Err(fail(text, vec![Diagnostic::error(span, msg)]));
        }
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    match parse(&source, dir) {
        Ok(scene) => Ok((source, scene)),
        Err(d) => Err(fail(source, d)),
    }
}
