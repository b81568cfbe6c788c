//! The Wavefront OBJ reader.
//!
//! Statements read: `v x y z [w] [r g b]` (w and colours ignored), `vt u [v [w]]` (v
//! defaults to 0, w ignored), `vn x y z`, and `f` with corners `v`, `v/vt`, `v/vt/vn` or
//! `v//vn`, indices counted from 1, or from the end when negative (-1 is the latest). A
//! face refers to data given before it, as the format intends; that is what lets every
//! index be checked, and every polygon split, on the line that names it.
//!
//! Everything else (`g`, `o`, `s`, `usemtl`, `mtllib`, `l`, `p`, curves, unknown
//! statements) is accepted and ignored, with one note per statement kind. `#` starts a
//! comment, a backslash at the end of a line joins the next one to it, lines may end
//! in CRLF, and words may be separated by spaces or tabs.
//!
//! # Vertices
//!
//! A corner names a position, a texture coordinate and a normal separately; the mesh
//! has one index per vertex. When no face corner names a texture coordinate or a normal,
//! corners index the positions directly and every position is kept. Otherwise each
//! distinct (position, texture coordinate, normal) triple becomes one vertex, in the
//! order they first occur, and positions no face uses are left out.
//!
//! Texture coordinates are kept only if every corner of every face names one, and so
//! are normals: a mesh with some corners lacking them has no sensible value for those,
//! and inventing one (a face normal, say) would change the shading the file asked for.
//! When some corners have them and others do not, they are dropped with a note.

use super::triangulate::Triangulator;
use super::{FastHashMap, MeshData, Notes, shown};
use glam::{Vec2, Vec3};

/// Why an OBJ file could not be read, and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, column {column}: {problem}")]
pub struct ObjError {
    /// 1-based line number (the physical line, when a statement continues over several).
    pub line: usize,
    /// 1-based column of the token concerned, in characters.
    pub column: usize,
    /// What is wrong.
    pub problem: ObjProblem,
}

/// What is wrong in an OBJ file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObjProblem {
    /// A token that should be a number is not one.
    #[error("expected a number, found `{token}`")]
    BadNumber {
        /// The token as written.
        token: String,
    },
    /// A number that is NaN, infinite, or too large for a 32-bit float.
    #[error("`{token}` is not a finite number that fits a 32-bit float")]
    NotFinite {
        /// The token as written.
        token: String,
    },
    /// A vertex statement with too few or too many numbers.
    #[error("`{statement}` takes {expected}, found {found} numbers")]
    NumberCount {
        /// `v`, `vt` or `vn`.
        statement: &'static str,
        /// What it takes, in words.
        expected: &'static str,
        /// How many there were.
        found: usize,
    },
    /// A face corner that is not `v`, `v/vt`, `v/vt/vn` or `v//vn`.
    #[error(
        "`{token}` is not a face corner: corners are written v, v/vt, v/vt/vn or v//vn, with integer indices"
    )]
    BadCorner {
        /// The corner as written.
        token: String,
    },
    /// An index of 0, which OBJ does not use.
    #[error("index 0 in corner `{token}`: OBJ indices start at 1 (or count back from -1)")]
    ZeroIndex {
        /// The corner as written.
        token: String,
    },
    /// An index past the data given so far.
    #[error(
        "index {index} in corner `{token}` is out of range: {count} {what} are defined before this line{}",
        if *index < 0 { " (negative indices count back from the latest one)" } else { "" }
    )]
    IndexOutOfRange {
        /// The corner as written.
        token: String,
        /// The index as written.
        index: i64,
        /// How many of that kind there were.
        count: usize,
        /// "positions", "texture coordinates" or "normals".
        what: &'static str,
    },
    /// A face of fewer than three corners.
    #[error("a face needs at least 3 corners, this one has {corners}")]
    TooFewCorners {
        /// How many it has.
        corners: usize,
    },
    /// More vertices or corners than 32-bit indices can number.
    #[error("the file has more {what} than 32-bit indices can number")]
    TooMany {
        /// What there are too many of.
        what: &'static str,
    },
}

/// "Not given" in a corner's texture coordinate or normal slot.
const NONE: u32 = u32::MAX;

/// Reads an OBJ file's bytes into a mesh.
///
/// The bytes need not be UTF-8: only the statements read must be ASCII, so names in
/// comments, groups and materials may be in any encoding.
pub fn read_obj(bytes: &[u8]) -> Result<MeshData, ObjError> {
    let mut reader = Reader::new(bytes);
    reader.run()?;
    reader.finish()
}

/// One piece of a statement that runs over several lines: where its text starts in the
/// joined statement and in the file.
#[derive(Clone, Copy)]
struct Piece {
    joined: usize,
    file: usize,
}

struct Reader<'a> {
    file: &'a [u8],
    positions: Vec<Vec3>,
    uvs: Vec<Vec2>,
    normals: Vec<Vec3>,
    /// Every face corner, as (position, texture coordinate, normal) indices from 0,
    /// [`NONE`] where not given.
    corners: Vec<[u32; 3]>,
    /// Triangles, as indices into `corners` until [`Reader::finish`] maps them to vertices.
    triangles: Vec<[u32; 3]>,
    /// First place (file offset) of a corner with and without a texture coordinate.
    uv_with: Option<usize>,
    uv_without: Option<usize>,
    /// The same for normals.
    normal_with: Option<usize>,
    normal_without: Option<usize>,
    notes: Notes,
    triangulator: Triangulator,
    /// Scratch for one polygon's corner positions and its triangles.
    polygon: Vec<Vec3>,
    split_triangles: Vec<[u32; 3]>,
    /// The joined text of a statement continued over lines, and its pieces.
    joined: Vec<u8>,
    pieces: Vec<Piece>,
}

impl<'a> Reader<'a> {
    fn new(file: &'a [u8]) -> Self {
        // Reserve for a typical mesh file: about 30 bytes a position and two faces per
        // position. A guess only, bounded by the file's size, so a small file never
        // asks for much.
        let guess = file.len() / 90;
        Reader {
            file,
            positions: Vec::with_capacity(guess),
            uvs: Vec::new(),
            normals: Vec::new(),
            corners: Vec::with_capacity(guess * 6),
            triangles: Vec::with_capacity(guess * 2),
            uv_with: None,
            uv_without: None,
            normal_with: None,
            normal_without: None,
            notes: Notes::default(),
            triangulator: Triangulator::default(),
            polygon: Vec::new(),
            split_triangles: Vec::new(),
            joined: Vec::new(),
            pieces: Vec::new(),
        }
    }

    /// Reads every statement.
    fn run(&mut self) -> Result<(), ObjError> {
        let file = self.file;
        // A byte-order mark some editors write is not part of the first statement.
        let mut pos = if file.starts_with(b"\xef\xbb\xbf") { 3 } else { 0 };
        while pos < file.len() {
            let start = pos;
            let (line, next) = physical_line(file, pos);
            pos = next;
            if line.last() != Some(&b'\\') {
                self.statement(line, start, None)?;
                continue;
            }
            // A continued statement: join its lines, each backslash becoming a space,
            // and remember where each piece came from for messages.
            let mut joined = std::mem::take(&mut self.joined);
            let mut pieces = std::mem::take(&mut self.pieces);
            joined.clear();
            pieces.clear();
            let mut line = line;
            let mut line_start = start;
            loop {
                pieces.push(Piece { joined: joined.len(), file: line_start });
                match line.split_last() {
                    Some((b'\\', body)) => {
                        joined.extend_from_slice(body);
                        joined.push(b' ');
                        // A backslash on the last line has nothing to join.
                        if pos >= file.len() {
                            break;
                        }
                        line_start = pos;
                        (line, pos) = physical_line(file, pos);
                    }
                    _ => {
                        joined.extend_from_slice(line);
                        break;
                    }
                }
            }
            let result = self.statement(&joined, 0, Some(&pieces));
            self.joined = joined;
            self.pieces = pieces;
            result?;
        }
        Ok(())
    }

    /// Reads one statement. `text_start` is where `text` begins in the file, or, for a
    /// joined statement, `pieces` maps offsets in `text` to the file.
    fn statement(
        &mut self,
        text: &[u8],
        text_start: usize,
        pieces: Option<&[Piece]>,
    ) -> Result<(), ObjError> {
        let text = match text.iter().position(|&b| b == b'#') {
            Some(i) => &text[..i],
            None => text,
        };
        let at = |token: &[u8]| {
            let offset = token.as_ptr() as usize - text.as_ptr() as usize;
            match pieces {
                None => text_start + offset,
                Some(pieces) => {
                    let k = pieces.partition_point(|p| p.joined <= offset).saturating_sub(1);
                    pieces[k].file + (offset - pieces[k].joined)
                }
            }
        };
        let mut words = Words { text, pos: 0 };
        let Some(keyword) = words.next() else { return Ok(()) };
        match keyword {
            b"v" => {
                let mut xyz = [0.0f32; 3];
                let found = self.numbers(&mut words, &mut xyz, &at)?;
                if !(3..=7).contains(&found) {
                    let expected = "3 numbers (x y z), then optionally w, then optionally r g b";
                    return Err(
                        self.error(at(keyword), ObjProblem::NumberCount { statement: "v", expected, found })
                    );
                }
                if found > 4 {
                    let (file, offset) = (self.file, at(keyword));
                    self.notes.once("v-colour", b"", || {
                        format!(
                            "Vertex colours after the positions (`v x y z r g b`) are ignored; first at line {}.",
                            line_of(file, offset)
                        )
                    });
                }
                self.positions.push(Vec3::from_array(xyz));
            }
            b"vt" => {
                let mut uvw = [0.0f32; 3];
                let found = self.numbers(&mut words, &mut uvw, &at)?;
                if !(1..=3).contains(&found) {
                    let expected = "1 to 3 numbers (u, then optionally v and w)";
                    return Err(
                        self.error(at(keyword), ObjProblem::NumberCount { statement: "vt", expected, found })
                    );
                }
                self.uvs.push(Vec2::new(uvw[0], uvw[1]));
            }
            b"vn" => {
                let mut xyz = [0.0f32; 3];
                let found = self.numbers(&mut words, &mut xyz, &at)?;
                if found != 3 {
                    let expected = "3 numbers (x y z)";
                    return Err(
                        self.error(at(keyword), ObjProblem::NumberCount { statement: "vn", expected, found })
                    );
                }
                self.normals.push(Vec3::from_array(xyz));
            }
            b"f" => self.face(keyword, words, &at)?,
            _ => self.ignored(keyword, at(keyword)),
        }
        Ok(())
    }

    /// Reads the numbers left in a statement, the first `out.len()` into `out`; returns
    /// how many there were. Every one must parse; those kept must be finite.
    fn numbers(
        &self,
        words: &mut Words,
        out: &mut [f32],
        at: &impl Fn(&[u8]) -> usize,
    ) -> Result<usize, ObjError> {
        let mut found = 0;
        for word in words {
            let value = parse_f32(word)
                .ok_or_else(|| self.error(at(word), ObjProblem::BadNumber { token: shown(word) }))?;
            if let Some(slot) = out.get_mut(found) {
                if !value.is_finite() {
                    return Err(self.error(at(word), ObjProblem::NotFinite { token: shown(word) }));
                }
                *slot = value;
            }
            found += 1;
        }
        Ok(found)
    }

    /// Reads an `f` statement: its corners, then its triangles.
    fn face(&mut self, keyword: &[u8], words: Words, at: &impl Fn(&[u8]) -> usize) -> Result<(), ObjError> {
        let first = self.corners.len();
        for word in words {
            let corner = self.corner(word, at(word))?;
            self.corners.push(corner);
        }
        let count = self.corners.len() - first;
        if count < 3 {
            return Err(self.error(at(keyword), ObjProblem::TooFewCorners { corners: count }));
        }
        let Ok(first32) = u32::try_from(first) else {
            return Err(self.error(at(keyword), ObjProblem::TooMany { what: "face corners" }));
        };
        if u32::try_from(self.corners.len()).is_err() {
            return Err(self.error(at(keyword), ObjProblem::TooMany { what: "face corners" }));
        }
        if count == 3 {
            self.triangles.push([first32, first32 + 1, first32 + 2]);
            return Ok(());
        }
        self.polygon.clear();
        self.polygon.extend(self.corners[first..].iter().map(|c| self.positions[c[0] as usize]));
        self.split_triangles.clear();
        let split = self.triangulator.split(&self.polygon, &mut self.split_triangles);
        self.triangles.extend(self.split_triangles.iter().map(|t| t.map(|i| first32 + i)));
        if let Some((key, words)) = split.note() {
            let (file, offset) = (self.file, at(keyword));
            self.notes.once(key, b"", || format!("{words}; first at line {}.", line_of(file, offset)));
        }
        Ok(())
    }

    /// Reads one face corner at file offset `offset`.
    fn corner(&mut self, word: &[u8], offset: usize) -> Result<[u32; 3], ObjError> {
        let bad = || ObjProblem::BadCorner { token: shown(word) };
        let mut parts = word.split(|&b| b == b'/');
        let v = parts.next().unwrap_or_default();
        let vt = parts.next();
        let vn = parts.next();
        if parts.next().is_some() || v.is_empty() || vt.is_some_and(|t| t.is_empty() && vn.is_none()) {
            return Err(self.error(offset, bad()));
        }
        if vn.is_some_and(|n| n.is_empty()) {
            return Err(self.error(offset, bad()));
        }
        let v = self.index(word, v, self.positions.len(), "positions", offset)?;
        let vt = match vt {
            Some(t) if !t.is_empty() => self.index(word, t, self.uvs.len(), "texture coordinates", offset)?,
            _ => NONE,
        };
        let vn = match vn {
            Some(n) => self.index(word, n, self.normals.len(), "normals", offset)?,
            None => NONE,
        };
        // Only the first place of each kind is kept, for the notes.
        if vt == NONE {
            self.uv_without.get_or_insert(offset);
        } else {
            self.uv_with.get_or_insert(offset);
        }
        if vn == NONE {
            self.normal_without.get_or_insert(offset);
        } else {
            self.normal_with.get_or_insert(offset);
        }
        Ok([v, vt, vn])
    }

    /// Resolves one index of a corner against the `count` items defined so far.
    fn index(
        &self,
        word: &[u8],
        digits: &[u8],
        count: usize,
        what: &'static str,
        offset: usize,
    ) -> Result<u32, ObjError> {
        let index = parse_index(digits)
            .ok_or_else(|| self.error(offset, ObjProblem::BadCorner { token: shown(word) }))?;
        let resolved = match index {
            0 => return Err(self.error(offset, ObjProblem::ZeroIndex { token: shown(word) })),
            i if i > 0 => usize::try_from(i - 1).ok().filter(|&i| i < count),
            i => usize::try_from(-i).ok().and_then(|back| count.checked_sub(back)),
        };
        let out_of_range = || ObjProblem::IndexOutOfRange { token: shown(word), index, count, what };
        let resolved = resolved.ok_or_else(|| self.error(offset, out_of_range()))?;
        // Items are numbered by u32 with NONE kept apart; more is a file of 100 GB.
        u32::try_from(resolved)
            .ok()
            .filter(|&i| i != NONE)
            .ok_or_else(|| self.error(offset, ObjProblem::TooMany { what }))
    }

    /// Notes a statement that is accepted and ignored.
    fn ignored(&mut self, keyword: &[u8], offset: usize) {
        let what = match keyword {
            b"g" => "Groups (`g`) are ignored",
            b"o" => "Object names (`o`) are ignored",
            b"s" => "Smoothing groups (`s`) are ignored: normals come from `vn` only",
            b"usemtl" => "Material names (`usemtl`) are ignored",
            b"mtllib" => "Material libraries (`mtllib`) are not read",
            b"l" => "Lines (`l`) are ignored: only faces make triangles",
            b"p" => "Points (`p`) are ignored: only faces make triangles",
            b"vp" => "Parameter-space vertices (`vp`) are ignored",
            _ => "",
        };
        let file = self.file;
        if what.is_empty() {
            self.notes.once("unknown", keyword, || {
                format!(
                    "Unknown statements `{}` are ignored; first at line {}.",
                    shown(keyword),
                    line_of(file, offset)
                )
            });
        } else {
            self.notes.once(what, b"", || format!("{what}; first at line {}.", line_of(file, offset)));
        }
    }

    /// Turns corners into vertices (see the module documentation) and the triangles'
    /// corner numbers into vertex numbers.
    fn finish(mut self) -> Result<MeshData, ObjError> {
        let keep_uv = self.uv_with.is_some() && self.uv_without.is_none();
        let keep_normal = self.normal_with.is_some() && self.normal_without.is_none();
        let file = self.file;
        if let (Some(with), Some(without)) = (self.uv_with, self.uv_without) {
            let (with, without) = (line_of(file, with), line_of(file, without));
            self.notes.once("uv-partial", b"", || {
                format!(
                    "Texture coordinates are dropped: some face corners name one (first at line {with}) and \
                     some do not (first at line {without})."
                )
            });
        } else if self.uv_with.is_none() && !self.uvs.is_empty() {
            self.notes.once("uv-unused", b"", || {
                "Texture coordinates (`vt`) are given but no face uses them.".into()
            });
        }
        if let (Some(with), Some(without)) = (self.normal_with, self.normal_without) {
            let (with, without) = (line_of(file, with), line_of(file, without));
            self.notes.once("normal-partial", b"", || {
                format!(
                    "Normals are dropped: some face corners name one (first at line {with}) and some do not \
                     (first at line {without})."
                )
            });
        } else if self.normal_with.is_none() && !self.normals.is_empty() {
            self.notes
                .once("normal-unused", b"", || "Normals (`vn`) are given but no face uses them.".into());
        }
        let mut triangles = std::mem::take(&mut self.triangles);
        let corners = std::mem::take(&mut self.corners);
        let mut mesh = MeshData::default();
        if !keep_uv && !keep_normal {
            for t in &mut triangles {
                *t = t.map(|c| corners[c as usize][0]);
            }
            mesh.positions = std::mem::take(&mut self.positions);
        } else {
            let mask = |c: [u32; 3]| {
                [c[0], if keep_uv { c[1] } else { NONE }, if keep_normal { c[2] } else { NONE }]
            };
            let mut vertex_of = FastHashMap::<Key, u32>::default();
            vertex_of.reserve(self.positions.len());
            let mut vertex = Vec::with_capacity(corners.len());
            let mut keys = Vec::with_capacity(self.positions.len());
            for &c in &corners {
                let key = mask(c);
                let next = keys.len() as u32;
                let id = *vertex_of.entry(Key(key)).or_insert(next);
                if id == next {
                    keys.push(key);
                }
                vertex.push(id);
            }
            drop(vertex_of);
            for t in &mut triangles {
                *t = t.map(|c| vertex[c as usize]);
            }
            mesh.positions = keys.iter().map(|k| self.positions[k[0] as usize]).collect();
            if keep_uv {
                mesh.uvs = keys.iter().map(|k| self.uvs[k[1] as usize]).collect();
            }
            if keep_normal {
                mesh.normals = keys.iter().map(|k| self.normals[k[2] as usize]).collect();
            }
        }
        mesh.triangles = triangles;
        mesh.notes = self.notes.into_messages();
        Ok(mesh)
    }

    /// An error at file offset `offset`.
    fn error(&self, offset: usize, problem: ObjProblem) -> ObjError {
        let before = &self.file[..offset.min(self.file.len())];
        let line_start = before.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        // Columns count characters; continuation bytes of UTF-8 are not characters.
        let column = before[line_start..].iter().filter(|&&b| (b & 0xc0) != 0x80).count() + 1;
        ObjError { line: line_of(self.file, offset), column, problem }
    }
}

/// The 1-based line of file offset `offset`. Counted only when a note or an error needs
/// it, so that reading a file never pays for it.
fn line_of(file: &[u8], offset: usize) -> usize {
    file[..offset.min(file.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// A unified vertex key, hashed as two words.
#[derive(PartialEq, Eq)]
struct Key([u32; 3]);

impl std::hash::Hash for Key {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        state.write_u64(u64::from(self.0[0]) << 32 | u64::from(self.0[1]));
        state.write_u64(u64::from(self.0[2]));
    }
}

/// The line starting at `pos`, without its line ending, and where the next one starts.
fn physical_line(file: &[u8], pos: usize) -> (&[u8], usize) {
    let rest = &file[pos..];
    let (mut line, next) = match rest.iter().position(|&b| b == b'\n') {
        Some(i) => (&rest[..i], pos + i + 1),
        None => (rest, file.len()),
    };
    if let Some((b'\r', body)) = line.split_last() {
        line = body;
    }
    (line, next)
}

/// The words of a statement: runs of bytes between spaces, tabs and other ASCII blanks.
struct Words<'t> {
    text: &'t [u8],
    pos: usize,
}

impl<'t> Iterator for Words<'t> {
    type Item = &'t [u8];

    #[inline]
    fn next(&mut self) -> Option<&'t [u8]> {
        let text = self.text;
        let mut i = self.pos;
        while i < text.len() && is_blank(text[i]) {
            i += 1;
        }
        if i == text.len() {
            self.pos = i;
            return None;
        }
        let start = i;
        while i < text.len() && !is_blank(text[i]) {
            i += 1;
        }
        self.pos = i;
        Some(&text[start..i])
    }
}

#[inline]
fn is_blank(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | 0x0b | 0x0c)
}

/// A number as `f32` parses it (decimal, exponent, `inf` and `nan` included: the
/// caller refuses those that are not finite, with a better message than "not a number").
#[inline]
fn parse_f32(word: &[u8]) -> Option<f32> {
    std::str::from_utf8(word).ok()?.parse().ok()
}

/// An index: an optional sign and up to 18 digits (more would overflow, and no file
/// has that many of anything).
#[inline]
fn parse_index(digits: &[u8]) -> Option<i64> {
    let (negative, digits) = match digits.split_first() {
        Some((b'-', rest)) => (true, rest),
        Some((b'+', rest)) => (false, rest),
        _ => (false, digits),
    };
    if digits.is_empty() || digits.len() > 18 {
        return None;
    }
    let mut n: i64 = 0;
    for &d in digits {
        if !d.is_ascii_digit() {
            return None;
        }
        n = n * 10 + i64::from(d - b'0');
    }
    Some(if negative { -n } else { n })
}
