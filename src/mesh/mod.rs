//! Readers for triangle meshes stored as Wavefront OBJ or Stanford PLY files.
//!
//! Both readers turn a file into the same [`MeshData`]: one list of vertices, each with a
//! position and, when the file gives them for every vertex, a normal and a texture
//! coordinate, and a list of triangles indexing those vertices. Polygons are split into
//! triangles; statements and properties the renderer has no use for are accepted,
//! skipped and listed once each in [`MeshData::notes`]. Anything that would make the
//! mesh wrong (an index past the end, a coordinate that is not a finite number, a face
//! of fewer than three corners, data cut short) is an error that says where it is: the
//! line (and column) in an OBJ file, the element and its number in a PLY file.
//!
//! This module stands on its own: it knows nothing of scenes or shapes, so that the
//! geometry can take what it reads in whatever form it needs.
//!
//! # Polygons
//!
//! A face of more than three corners is split in the plane that fits it best (the
//! normal by Newell's method, which stays meaningful for slightly warped faces):
//!
//! - a convex polygon becomes a fan around its first corner: the cheapest split, and
//!   exact for the quads that most files are made of;
//! - a concave one (up to [`MAX_EAR_CLIPPING_CORNERS`] corners) is split by ear
//!   clipping, which a fan would get wrong by covering area outside the polygon;
//! - a polygon with no plane (all corners on a line), a larger concave one, or a
//!   self-intersecting one where ear clipping finds no ear, becomes a fan, and a note
//!   says so: there is no right answer for those, and a fan keeps every corner.
//!
//! Every triangle keeps the polygon's winding, so front faces stay front faces.
//!
//! # Why readers of our own
//!
//! The crates `tobj` 4.0.5 (OBJ) and `ply-rs-bw` 4.0.1 (PLY) were timed on the grid of
//! the `parse` benchmark (1,000,000 triangles, 501,501 vertices), read from memory, one
//! process per reader, best of three on a shared two-core machine:
//!
//! | file                                   | this module | the crate |
//! | -------------------------------------- | ----------- | --------- |
//! | binary little-endian PLY (19 MB)       | 0.020 s     | 0.45 s    |
//! | OBJ, positions only (34 MB)            | 0.165 s     | 0.37 s    |
//! | OBJ, `v/vt/vn` corners (89 MB)         | 0.43 s      | 0.61 s    |
//!
//! Speed aside, `tobj` reports a bad number or index without its line
//! (`PositionParseError`, `FaceVertexOutOfBounds`), and `ply-rs-bw` returns a map of
//! named values per element (a hash map each) that would still need converting, its
//! indices checking and its polygons splitting. Readers of our own give messages that
//! say where the problem is, check everything on the way, and keep allocations within
//! what the file's size could hold.

mod obj;
mod ply;
mod triangulate;

#[cfg(test)]
mod tests;

pub use obj::{ObjError, ObjProblem, read_obj};
pub use ply::{HeaderProblem, PlyError, PlyProblem, read_ply};
pub use triangulate::MAX_EAR_CLIPPING_CORNERS;

use glam::{Vec2, Vec3};
use std::path::{Path, PathBuf};

/// A triangle mesh as read from a file: vertices with optional attributes, and
/// triangles indexing them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshData {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Empty, or one per position (unit length not required; the renderer normalizes).
    pub normals: Vec<Vec3>,
    /// Empty, or one per position; (0, 0) is the texture's bottom-left corner, as OBJ
    /// and PLY mean it.
    pub uvs: Vec<Vec2>,
    /// Three vertex indices per triangle, each less than `positions.len()`, in the
    /// winding order of the file's faces.
    pub triangles: Vec<[u32; 3]>,
    /// Things accepted and ignored (OBJ groups, objects, smoothing, materials; PLY
    /// properties and elements of no use here), and choices made (attributes dropped,
    /// polygons split as fans), one sentence per kind, each naming where it first occurs.
    pub notes: Vec<String>,
}

impl MeshData {
    /// The box around the triangles' corners (None without triangles).
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let corners = self.triangles.iter().flatten().map(|&v| self.positions[v as usize]);
        corners.fold(None, |b, p| Some(b.map_or((p, p), |(lo, hi): (Vec3, Vec3)| (lo.min(p), hi.max(p)))))
    }

    /// How many triangles enclose no area (they are never hit).
    pub fn degenerate_count(&self) -> usize {
        let area2 = |t: &[u32; 3]| {
            let p = t.map(|v| self.positions[v as usize]);
            (p[1] - p[0]).cross(p[2] - p[0]).length()
        };
        self.triangles.iter().filter(|t| !(area2(t) > 0.0)).count()
    }
}

/// Why a mesh file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be read.
    #[error("{}: cannot read the mesh file: {source}", path.display())]
    Io {
        /// The file as given.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// The file name does not say which format it is in.
    #[error(
        "{}: unknown mesh format: the file name should end in `.obj` (Wavefront OBJ) or `.ply` (Stanford PLY)",
        path.display()
    )]
    UnknownFormat {
        /// The file as given.
        path: PathBuf,
    },
    /// The file is not a valid OBJ file.
    #[error("{}: {source}", path.display())]
    Obj {
        /// The file as given.
        path: PathBuf,
        /// Where and what (boxed: the error stays small on the happy path).
        source: Box<ObjError>,
    },
    /// The file is not a valid PLY file.
    #[error("{}: {source}", path.display())]
    Ply {
        /// The file as given.
        path: PathBuf,
        /// Where and what (boxed: the error stays small on the happy path).
        source: Box<PlyError>,
    },
}

/// Reads a mesh file, choosing the reader by the file name's extension: `.obj` or
/// `.ply`, in any case.
///
/// The extension is checked before the file is read, so that a misnamed file is
/// refused without reading it.
pub fn load(path: &Path) -> Result<MeshData, MeshError> {
    let format = MeshFormat::of(path).ok_or_else(|| MeshError::UnknownFormat { path: path.to_path_buf() })?;
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io { path: path.to_path_buf(), source })?;
    read(format, path, &bytes)
}

/// The formats a mesh file may be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    /// Wavefront OBJ.
    Obj,
    /// Stanford PLY.
    Ply,
}

impl MeshFormat {
    /// The format a file name's extension names: `.obj` or `.ply`, in any case.
    pub fn of(path: &Path) -> Option<MeshFormat> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("obj") => Some(MeshFormat::Obj),
            Some("ply") => Some(MeshFormat::Ply),
            _ => None,
        }
    }
}

/// Reads the bytes of the mesh file `path` in `format`.
pub fn read(format: MeshFormat, path: &Path, bytes: &[u8]) -> Result<MeshData, MeshError> {
    match format {
        MeshFormat::Obj => {
            read_obj(bytes).map_err(|e| MeshError::Obj { path: path.to_path_buf(), source: Box::new(e) })
        }
        MeshFormat::Ply => {
            read_ply(bytes).map_err(|e| MeshError::Ply { path: path.to_path_buf(), source: Box::new(e) })
        }
    }
}

/// Notes past this many kinds are summed up in one, so that a file full of odd
/// statements (or a fuzzer) cannot grow the list without bound.
const MAX_NOTES: usize = 32;

/// The notes of one read: each kind said once.
#[derive(Default)]
struct Notes {
    /// The kinds said so far: a fixed kind, and for some (unknown statements, say) the
    /// name that makes it a kind of its own.
    keys: Vec<(&'static str, Vec<u8>)>,
    messages: Vec<String>,
    /// Some kinds were not listed because there were too many.
    omitted: bool,
}

impl Notes {
    /// Says `message()` unless a note of kind (`kind`, `detail`) was already said. The
    /// message is made only when said, so that the places it names (counted from the
    /// start of the file) cost nothing for the millionth statement of a kind.
    fn once(&mut self, kind: &'static str, detail: &[u8], message: impl FnOnce() -> String) {
        if self.keys.iter().any(|(k, d)| *k == kind && d == detail) {
            return;
        }
        if self.keys.len() >= MAX_NOTES {
            self.omitted = true;
            return;
        }
        self.keys.push((kind, detail.to_vec()));
        self.messages.push(message());
    }

    fn into_messages(mut self) -> Vec<String> {
        if self.omitted {
            self.messages
                .push(format!("more kinds of ignored content than the {MAX_NOTES} above are not listed."));
        }
        self.messages
    }
}

/// A token or name from a file, for messages: lossy UTF-8, and cut short if long, so
/// that a message never carries a whole line of binary data.
fn shown(bytes: &[u8]) -> String {
    const MAX: usize = 40;
    let text = String::from_utf8_lossy(bytes);
    if text.chars().count() <= MAX {
        text.into_owned()
    } else {
        let mut s: String = text.chars().take(MAX).collect();
        s.push_str("...");
        s
    }
}

/// A hasher for the small integer keys of vertex unification: a multiply-and-fold per
/// word, several times faster than the default SipHash, which guards against attacks
/// that do not matter for a mesh file (the worst a hostile file gets is a slow load of
/// its own).
#[derive(Default, Clone, Copy)]
struct FoldHasher(u64);

impl FoldHasher {
    /// An odd constant with well-spread bits (from the digits of pi).
    const K: u64 = 0x243f_6a88_85a3_08d3;

    #[inline]
    fn mix(&mut self, word: u64) {
        let p = u128::from(self.0 ^ word) * u128::from(Self::K);
        self.0 = (p as u64) ^ ((p >> 64) as u64);
    }
}

impl std::hash::Hasher for FoldHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.mix(u64::from_le_bytes(word));
        }
    }

    #[inline]
    fn write_u64(&mut self, n: u64) {
        self.mix(n);
    }
}

type FastHashMap<K, V> = std::collections::HashMap<K, V, std::hash::BuildHasherDefault<FoldHasher>>;
