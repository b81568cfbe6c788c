//! Splits a scene file into whitespace-separated tokens, each with its place.
//!
//! `//` starts a comment that runs to the end of the line. Any Unicode whitespace
//! separates tokens; CRLF line endings are whitespace like any other.

use super::diagnostics::Span;

/// One token: its text and where it starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Token<'a> {
    /// The token's text (never empty, no whitespace).
    pub text: &'a str,
    /// Where it is.
    pub span: Span,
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
}

impl<'a> Lexer<'a> {
    /// A lexer at the start of `src`.
    pub fn new(src: &'a str) -> Self {
        Lexer { src, pos: 0, line: 1, mark: 0, mark_col: 1 }
    }

    /// The place just past the last character (for "file ends here" errors).
    pub fn end_span(&self) -> Span {
        let mut lexer = Lexer { pos: self.pos, ..*self };
        lexer.pos = self.src.len();
        lexer.span_at(self.src.len(), 1)
    }

    fn span_at(&mut self, start: usize, len: u32) -> Span {
        let col = self.mark_col + self.src[self.mark..start].chars().count() as u32;
        self.mark = start;
        self.mark_col = col;
        Span { offset: start, line: self.line, col, len }
    }

    fn newline(&mut self, after: usize) {
        self.line += 1;
        self.mark = after;
        self.mark_col = 1;
    }

    /// Skips whitespace and comments; returns false at the end of the input.
    fn skip_blank(&mut self) -> bool {
        let bytes = self.src.as_bytes();
        while self.pos < bytes.len() {
            let b = bytes[self.pos];
            match b {
                b'\n' => {
                    self.pos += 1;
                    self.newline(self.pos);
                }
                b' ' | b'\t' | b'\r' | 0x0b | 0x0c => self.pos += 1,
                b'/' if bytes.get(self.pos + 1) == Some(&b'/') => {
                    let rest = &self.src[self.pos..];
                    self.pos += rest.find('\n').unwrap_or(rest.len());
                }
                b if b < 0x80 => return true,
                _ => {
                    let c = self.src[self.pos..].chars().next().unwrap_or(' ');
                    if !c.is_whitespace() {
                        return true;
                    }
                    self.pos += c.len_utf8();
                }
            }
        }
        false
    }
}

impl<'a> Iterator for Lexer<'a> {
    type Item = Token<'a>;

    fn next(&mut self) -> Option<Token<'a>> {
        if !self.skip_blank() {
            return None;
        }
        let start = self.pos;
        let bytes = self.src.as_bytes();
        let mut end = start;
        while end < bytes.len() {
            let b = bytes[end];
            if b < 0x80 {
                if b.is_ascii_whitespace() || b == 0x0b {
                    break;
                }
                // A comment glued to a token ends it.
                if b == b'/' && bytes.get(end + 1) == Some(&b'/') {
                    break;
                }
                end += 1;
            } else {
                let c = self.src[end..].chars().next().unwrap_or(' ');
                if c.is_whitespace() {
                    break;
                }
                end += c.len_utf8();
            }
        }
        self.pos = end;
        let text = &self.src[start..end];
        let len = text.chars().count().min(u32::MAX as usize) as u32;
        let span = self.span_at(start, len);
        Some(Token { text, span })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_lines_columns_and_comments() {
        let src = "#N 4 // samples\r\n\t#SW  2\n// whole line\n  #SH\n3";
        let toks: Vec<_> = Lexer::new(src).map(|t| (t.text, t.span.line, t.span.col)).collect();
        assert_eq!(
            toks,
            vec![("#N", 1, 1), ("4", 1, 4), ("#SW", 2, 2), ("2", 2, 7), ("#SH", 4, 3), ("3", 5, 1)]
        );
    }

    #[test]
    fn columns_count_characters_not_bytes() {
        let toks: Vec<_> = Lexer::new("é\u{a0}x").map(|t| (t.text, t.span.col)).collect();
        assert_eq!(toks, vec![("é", 1), ("x", 3)]);
    }
}
