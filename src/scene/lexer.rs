//! Splits a scene file into whitespace-separated tokens, each with its place.
//!
//! `//` starts a comment that runs to the end of the line. Any Unicode whitespace
//! separates tokens; CRLF line endings are whitespace like any other. A byte-order mark
//! at the very start is skipped.

use super::diagnostics::Span;

/// One token: its text and where it starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Token<'a> {
    /// The token's text (never empty, no whitespace).
    pub text: &'a str,
    /// Where it is.
    pub span: Span,
}

impl Token<'_> {
    /// The place just past the token's last character, on the same line (where a
    /// missing argument would have gone).
    pub fn end(&self) -> Span {
        Span {
            offset: self.span.offset + self.text.len(),
            line: self.span.line,
            col: self.span.col.saturating_add(self.span.len),
            len: 1,
        }
    }
}

/// An iterator over the tokens of a scene file.
pub struct Lexer<'a> {
    src: &'a str,
    pos: usize,
    line: u32,
    /// Byte offset and column of a position on the current line, so that columns are
    /// counted incrementally even on very long lines.
    mark: usize,
    mark_col: u32,
    /// Whether everything from `mark` to `pos` is ASCII: then a column is a byte
    /// difference and the characters need not be counted (the common case, and the
    /// parser's hot path).
    ascii: bool,
}

const BOM: &str = "\u{feff}";

impl<'a> Lexer<'a> {
    /// A lexer at the start of `src`.
    pub fn new(src: &'a str) -> Self {
        // Editors that write a byte-order mark do not show it: columns start after it.
        let start = if src.starts_with(BOM) { BOM.len() } else { 0 };
        Lexer { src, pos: start, line: 1, mark: start, mark_col: 1, ascii: true }
    }

    /// The place just past the last character of the file.
    pub fn end_span(&self) -> Span {
        let src = self.src;
        let line_start = src.rfind('\n').map_or(0, |i| i + 1);
        let lines = src.as_bytes().iter().filter(|&&b| b == b'\n').count();
        let line = u32::try_from(lines).unwrap_or(u32::MAX).saturating_add(1);
        let chars = src[line_start..].trim_start_matches(BOM).chars().count();
        let col = u32::try_from(chars).unwrap_or(u32::MAX).saturating_add(1);
        Span { offset: src.len(), line, col, len: 1 }
    }

    /// The span of a token starting at `start` (on the current line, at or after
    /// `mark`), which becomes the new mark.
    #[inline]
    fn span_at(&mut self, start: usize) -> Span {
        let skipped = if self.ascii { start - self.mark } else { self.src[self.mark..start].chars().count() };
        let col = self.mark_col.saturating_add(u32::try_from(skipped).unwrap_or(u32::MAX));
        self.mark = start;
        self.mark_col = col;
        self.ascii = true;
        Span { offset: start, line: self.line, col, len: 0 }
    }

    fn newline(&mut self, after: usize) {
        self.line = self.line.saturating_add(1);
        self.mark = after;
        self.mark_col = 1;
        self.ascii = true;
    }

    /// Skips whitespace and comments; returns false at the end of the input.
    #[inline]
    fn skip_blank(&mut self) -> bool {
        let bytes = self.src.as_bytes();
        while let Some(&b) = bytes.get(self.pos) {
            match CLASS[b as usize] {
                TOKEN => return true,
                BLANK => self.pos += 1,
                NEWLINE => {
                    self.pos += 1;
                    self.newline(self.pos);
                }
                SLASH => {
                    if bytes.get(self.pos + 1) != Some(&b'/') {
                        return true;
                    }
                    let rest = &bytes[self.pos..];
                    let len = rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
                    if !rest[..len].is_ascii() {
                        self.ascii = false;
                    }
                    self.pos += len;
                }
                _ => {
                    let c = self.src[self.pos..].chars().next().unwrap_or(' ');
                    if !c.is_whitespace() {
                        return true;
                    }
                    self.ascii = false;
                    self.pos += c.len_utf8();
                }
            }
        }
        false
    }

    /// The end of the token that starts at `start`.
    #[inline]
    fn token_end(&mut self, start: usize) -> usize {
        let bytes = self.src.as_bytes();
        let mut end = start;
        loop {
            // The hot loop: plain ASCII token bytes.
            while let Some(&b) = bytes.get(end) {
                if CLASS[b as usize] != TOKEN {
                    break;
                }
                end += 1;
            }
            let Some(&b) = bytes.get(end) else { return end };
            match CLASS[b as usize] {
                // A comment glued to a token ends it; a lone slash is part of it.
                SLASH if bytes.get(end + 1) == Some(&b'/') => return end,
                SLASH => end += 1,
                NON_ASCII => {
                    let c = self.src[end..].chars().next().unwrap_or(' ');
                    if c.is_whitespace() {
                        return end;
                    }
                    self.ascii = false;
                    end += c.len_utf8();
                }
                _ => return end,
            }
        }
    }
}

/// Byte classes for the lexer's loops.
const TOKEN: u8 = 0;
const BLANK: u8 = 1;
const NEWLINE: u8 = 2;
const SLASH: u8 = 3;
const NON_ASCII: u8 = 4;

/// The class of every byte: ASCII whitespace is space, tab, CR, vertical tab, form feed
/// and line feed; bytes from 0x80 start or continue a multi-byte character.
static CLASS: [u8; 256] = {
    let mut t = [TOKEN; 256];
    let mut i = 0x80;
    while i < 256 {
        t[i] = NON_ASCII;
        i += 1;
    }
    t[b' ' as usize] = BLANK;
    t[b'\t' as usize] = BLANK;
    t[b'\r' as usize] = BLANK;
    t[0x0b] = BLANK;
    t[0x0c] = BLANK;
    t[b'\n' as usize] = NEWLINE;
    t[b'/' as usize] = SLASH;
    t
};

impl<'a> Iterator for Lexer<'a> {
    type Item = Token<'a>;

    #[inline]
    fn next(&mut self) -> Option<Token<'a>> {
        if !self.skip_blank() {
            return None;
        }
        let start = self.pos;
        let mut span = self.span_at(start);
        let end = self.token_end(start);
        self.pos = end;
        let text = &self.src[start..end];
        let len = if self.ascii { text.len() } else { text.chars().count() };
        span.len = u32::try_from(len).unwrap_or(u32::MAX);
        Some(Token { text, span })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lex(src: &str) -> Vec<(&str, u32, u32, u32)> {
        Lexer::new(src).map(|t| (t.text, t.span.line, t.span.col, t.span.len)).collect()
    }

    #[test]
    fn tokens_lines_columns_and_comments() {
        let src = "#N 4 // samples\r\n\t#SW  2\n// whole line\n  #SH\n3";
        assert_eq!(
            lex(src),
            vec![
                ("#N", 1, 1, 2),
                ("4", 1, 4, 1),
                ("#SW", 2, 2, 3),
                ("2", 2, 7, 1),
                ("#SH", 4, 3, 3),
                ("3", 5, 1, 1)
            ]
        );
    }

    #[test]
    fn columns_count_characters_not_bytes() {
        assert_eq!(lex("é\u{a0}x"), vec![("é", 1, 1, 1), ("x", 1, 3, 1)]);
        // A non-ASCII comment or token earlier on the line shifts later columns by
        // characters, and a new line starts counting afresh.
        assert_eq!(
            lex("ab // café\nx ñé y\n z"),
            vec![("ab", 1, 1, 2), ("x", 2, 1, 1), ("ñé", 2, 3, 2), ("y", 2, 6, 1), ("z", 3, 2, 1)]
        );
    }

    #[test]
    fn comment_glued_to_a_token_ends_it() {
        assert_eq!(lex("4//x\n5"), vec![("4", 1, 1, 1), ("5", 2, 1, 1)]);
    }

    #[test]
    fn byte_order_mark_is_skipped() {
        assert_eq!(lex("\u{feff}#N 2"), vec![("#N", 1, 1, 2), ("2", 1, 4, 1)]);
    }

    #[test]
    fn end_span_is_past_the_last_character() {
        let s = Lexer::new("#N 4\n  #SW 2").end_span();
        assert_eq!((s.line, s.col, s.offset), (2, 8, 12));
        let s = Lexer::new("#N 4\n").end_span();
        assert_eq!((s.line, s.col), (2, 1));
        let t = Lexer::new("  #N").next();
        assert_eq!(t.map(|t| (t.end().col, t.end().offset)), Some((5, 4)));
    }
}
