//! The scene language: lexer, parser, validated model and diagnostics.

pub mod diagnostics;
pub mod lexer;
pub mod model;
pub mod parser;

pub use diagnostics::{Diagnostic, SceneError, Severity, Span};
pub use model::*;
pub use parser::{check_image_memory, human_bytes, parse};

use crate::material::texture::Texture;
use std::path::{Path, PathBuf};

/// A scene read from a file, with its textures decoded.
#[derive(Debug)]
pub struct LoadedScene {
    /// The file as given.
    pub path: PathBuf,
    /// Its text (for printing warnings).
    pub source: String,
    /// The validated model.
    pub scene: Scene,
    /// Decoded textures, indexed like `scene.textures`.
    pub textures: Vec<Texture>,
}

impl LoadedScene {
    /// The warnings, each formatted with file, line, column and caret.
    pub fn rendered_warnings(&self) -> Vec<String> {
        self.scene.warnings.iter().map(|w| w.render(&self.path, &self.source)).collect()
    }
}

/// Reads, parses and validates a scene file and decodes its textures.
pub fn load(path: &Path) -> Result<LoadedScene, SceneError> {
    let fail = |source: String, diagnostics| SceneError { file: path.to_path_buf(), source, diagnostics };
    let bytes = std::fs::read(path).map_err(|e| {
        fail(
            String::new(),
            vec![Diagnostic::error(
                Span { line: 1, col: 1, ..Span::default() },
                format!("cannot read the scene file: {e}"),
            )],
        )
    })?;
    let source = match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => {
            let good = e.utf8_error().valid_up_to();
            let text = String::from_utf8_lossy(e.as_bytes()).into_owned();
            let prefix = &e.as_bytes()[..good];
            let line = 1 + prefix.iter().filter(|&&b| b == b'\n').count() as u32;
            let line_start = prefix.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
            let col = 1 + String::from_utf8_lossy(&prefix[line_start..]).chars().count() as u32;
            let span = Span { offset: good.min(text.len()), line, col, len: 1 };
            let text = if text.is_char_boundary(span.offset) { text } else { String::new() };
            return Err(fail(text, vec![Diagnostic::error(span, "the file is not UTF-8 text")]));
        }
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let scene = match parse(&source, dir) {
        Ok(s) => s,
        Err(d) => return Err(fail(source, d)),
    };
    let mut textures = Vec::with_capacity(scene.textures.len());
    let mut errors = Vec::new();
    for t in &scene.textures {
        match Texture::load(&t.path) {
            Ok(tex) => textures.push(tex),
            Err(e) => errors.push(Diagnostic::error(
                t.span,
                format!("cannot load texture `{}` ({}): {e}", t.name, t.path.display()),
            )),
        }
    }
    if !errors.is_empty() {
        return Err(fail(source, errors));
    }
    Ok(LoadedScene { path: path.to_path_buf(), source, scene, textures })
}
