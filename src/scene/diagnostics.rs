//! Errors and warnings that point into a scene file.
//!
//! Every diagnostic carries a [`Span`] (line, column, length in characters) and is
//! printed compiler-style:
//!
//! ```text
//! scene.ray:12:5: error: expected a number for `sdg` of #material, found `x`
//!    12 |   0.8 x 0.8 0 0 0 0
//!       |       ^
//! ```

use std::fmt;
use std::path::{Path, PathBuf};

/// A place in a scene file: 1-based line and column (in characters), and the length of
/// the token it points at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Span {
    /// Byte offset of the token's first byte in the file.
    pub offset: usize,
    /// 1-based line number.
    pub line: u32,
    /// 1-based column, counted in characters.
    pub col: u32,
    /// Length of the token in characters (at least 1 when printed).
    pub len: u32,
}

/// How serious a diagnostic is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// The scene is refused.
    Error,
    /// The scene is accepted; the user may want to know.
    Warning,
}

/// One message about a place in a scene file.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// Where in the file.
    pub span: Span,
    /// What is wrong, in one sentence.
    pub message: String,
}

impl Diagnostic {
    /// An error at `span`.
    pub fn error(span: Span, message: impl Into<String>) -> Self {
        Diagnostic { severity: Severity::Error, span, message: message.into() }
    }

    /// A warning at `span`.
    pub fn warning(span: Span, message: impl Into<String>) -> Self {
        Diagnostic { severity: Severity::Warning, span, message: message.into() }
    }

    /// Formats the diagnostic with the file name, the offending line and a caret.
    pub fn render(&self, file: &Path, source: &str) -> String {
        let kind = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        let mut out =
            format!("{}:{}:{}: {}: {}", file.display(), self.span.line, self.span.col, kind, self.message);
        if let Some(text) = source_line(source, self.span.offset) {
            let number = self.span.line.to_string();
            let gutter = " ".repeat(number.len());
            // Keep tabs in the caret line so the caret lines up under the token.
            let pad: String = text
                .chars()
                .take(self.span.col.saturating_sub(1) as usize)
                .map(|c| if c == '\t' { '\t' } else { ' ' })
                .collect();
            let carets = "^".repeat(self.span.len.clamp(1, 80) as usize);
            out.push_str(&format!("\n {number} | {text}\n {gutter} | {pad}{carets}"));
        }
        out
    }
}

/// The text of the line that contains byte `offset`, without its line ending.
fn source_line(source: &str, offset: usize) -> Option<&str> {
    if offset > source.len() || !source.is_char_boundary(offset) {
        return None;
    }
    let start = source[..offset].rfind('\n').map_or(0, |i| i + 1);
    let end = source[offset..].find('\n').map_or(source.len(), |i| offset + i);
    let line = source[start..end].trim_end_matches('\r');
    // A caret under an empty line (end of file) says nothing useful.
    (!line.trim().is_empty()).then_some(line)
}

/// A scene that could not be loaded: the file, its text, and every error found.
#[derive(Debug)]
pub struct SceneError {
    /// The scene file's path as given by the user.
    pub file: PathBuf,
    /// The file's text (empty when it could not be read).
    pub source: String,
    /// The errors, in file order.
    pub diagnostics: Vec<Diagnostic>,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.diagnostics.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}", d.render(&self.file, &self.source))?;
        }
        Ok(())
    }
}

impl std::error::Error for SceneError {}
