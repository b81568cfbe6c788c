//! The Stanford PLY reader.
//!
//! The header is read first and checked whole: the format (`ascii 1.0`,
//! `binary_little_endian 1.0` or `binary_big_endian 1.0`), the elements and their
//! properties, of types `char uchar short ushort int uint float double` or their sized
//! names `int8 uint8 int16 uint16 int32 uint32 float32 float64`.
//!
//! Of the data, the `vertex` element gives positions (`x y z`, required), normals
//! (`nx ny nz`) and texture coordinates (`u v`, `s t`, `texture_u texture_v` or
//! `texture_s texture_t`), each of any numeric type; the `face` element gives polygons
//! as a list `vertex_indices` (or `vertex_index`) of integers, split into triangles as
//! the [module documentation](crate::mesh) says; the `tristrips` element (as scanners
//! of the 1990s wrote, Stanford's and Cyberware's among them) gives triangle strips in
//! the same list, strips separated by -1. Every other property and element is skipped,
//! whatever its type, with a note.
//!
//! A strip `a b c d e ...` is the triangles `a b c`, `c b d`, `c d e`, ...: every
//! second one turned back, so that all keep the first one's winding. A triangle with a
//! repeated corner (how writers join strips without a -1) is skipped; it still counts
//! in the alternation.
//!
//! Element numbers in messages count from 0, as face indices count vertices.
//!
//! # Speed and memory
//!
//! Binary vertices without lists are read as fixed-size records straight from the
//! bytes, and when the positions, normals and texture coordinates are little-endian
//! `float`s (the usual layout) without any conversion; binary faces of one list with a
//! `uchar` count and `int` or `uint` indices, little-endian, have a loop of their own.
//! Every other layout goes through the general path, property by property.
//!
//! A count from the header reserves memory only up to what the bytes after the header
//! could hold, so a ten-byte file that claims four billion vertices asks for almost
//! nothing, and is refused, naming the element where its data runs out.

use super::triangulate::Triangulator;
use super::{MeshData, Notes, shown};
use glam::{Vec2, Vec3};

/// Why a PLY file could not be read, and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlyError {
    /// The header is wrong.
    #[error("header line {line}: {problem}")]
    Header {
        /// 1-based line of the header.
        line: usize,
        /// What is wrong.
        problem: HeaderProblem,
    },
    /// An element of the data is wrong.
    #[error("{element} {number}{}: {problem}", match line { Some(l) => format!(" (line {l})"), None => String::new() })]
    Data {
        /// The element's name, as the header gives it (`vertex`, `face`...).
        element: String,
        /// Which one, counted from 0.
        number: u64,
        /// In ASCII files, the line it is on.
        line: Option<usize>,
        /// What is wrong.
        problem: PlyProblem,
    },
}

/// What is wrong in a PLY header.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HeaderProblem {
    /// The first line is not `ply`.
    #[error("the file does not start with the line `ply`, so it is not a PLY file")]
    NotPly,
    /// The file ends before `end_header`.
    #[error("the header has no `end_header` line: the file ends after {lines} lines of header")]
    NoEndHeader {
        /// How many lines were read.
        lines: usize,
    },
    /// A format this reader does not know.
    #[error(
        "unknown format `{found}`: expected `ascii 1.0`, `binary_little_endian 1.0` or `binary_big_endian 1.0`"
    )]
    UnknownFormat {
        /// The format as written.
        found: String,
    },
    /// No `format` line before `end_header`, or more than one.
    #[error("the header needs exactly one `format` line before `end_header`, found {found}")]
    FormatCount {
        /// How many there were.
        found: usize,
    },
    /// A property type that is not one of PLY's.
    #[error(
        "unknown property type `{found}`: expected char, uchar, short, ushort, int, uint, float, double, or \
         int8, uint8, int16, uint16, int32, uint32, float32, float64"
    )]
    UnknownType {
        /// The type as written.
        found: String,
    },
    /// A list whose count is not an integer type.
    #[error("the list `{property}` has a count of type `{ty}`: list counts must be integers")]
    ListCountNotInteger {
        /// The property's name.
        property: String,
        /// The type as written.
        ty: &'static str,
    },
    /// A header line that does not read as what its first word says.
    #[error("expected {expected}, found `{found}`")]
    Malformed {
        /// The form the line should have.
        expected: &'static str,
        /// The line as written.
        found: String,
    },
    /// A header line with an unknown first word.
    #[error(
        "unknown header line `{found}`: expected `format`, `comment`, `obj_info`, `element`, `property` or \
         `end_header`"
    )]
    UnknownLine {
        /// The line as written.
        found: String,
    },
    /// `property` before any `element`.
    #[error("a `property` line before any `element` line: properties belong to the element above them")]
    PropertyOutsideElement,
    /// An element count that is not a number.
    #[error("the count `{found}` of element `{element}` is not a whole number of at most 20 digits")]
    BadCount {
        /// The element's name.
        element: String,
        /// The count as written.
        found: String,
    },
    /// A second `vertex`, `face` or `tristrips` element.
    #[error("a second `{element}` element: a mesh file has only one")]
    SecondElement {
        /// `vertex` or `face`.
        element: &'static str,
    },
    /// The vertex element lacks a coordinate.
    #[error("the `vertex` element has no `{axis}` property: positions need x, y and z")]
    MissingCoordinate {
        /// `x`, `y` or `z`.
        axis: &'static str,
    },
    /// A vertex property that must be a number is a list.
    #[error("the vertex property `{property}` is a list: coordinates must be single numbers")]
    ListCoordinate {
        /// The property's name.
        property: String,
    },
    /// The face or strip element has no index list.
    #[error("the `{element}` element has no `vertex_indices` (or `vertex_index`) list")]
    NoIndexList {
        /// `face` or `tristrips`.
        element: &'static str,
    },
    /// The face or strip index property is not a list of integers.
    #[error(
        "the {element} property `{property}` must be a list of integers (for example `property list uchar int {property}`)"
    )]
    BadIndexList {
        /// `face` or `tristrips`.
        element: &'static str,
        /// The property's name.
        property: String,
    },
    /// More vertices than 32-bit indices can number.
    #[error("{count} vertices are more than 32-bit indices can number")]
    TooManyVertices {
        /// The count in the header.
        count: u64,
    },
}

/// What is wrong in an element of a PLY file's data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlyProblem {
    /// The data ends inside this element.
    #[error(
        "the file ends inside this element, and the header declares {count}: the data is cut short, or the count is wrong"
    )]
    Truncated {
        /// How many elements of this name the header declares.
        count: u64,
    },
    /// An ASCII value that does not read as its property's type.
    #[error("`{token}` is not a valid {ty} for property `{property}`")]
    BadValue {
        /// The property's name.
        property: String,
        /// The type as written in the header.
        ty: &'static str,
        /// The value as written.
        token: String,
    },
    /// A coordinate that is NaN, infinite, or too large for a 32-bit float.
    #[error("`{property}` is {value}, which is not a finite number that fits a 32-bit float")]
    NotFinite {
        /// The property's name.
        property: String,
        /// The value as read.
        value: f64,
    },
    /// A negative list length.
    #[error("the list `{property}` has a negative length, {length}")]
    NegativeLength {
        /// The property's name.
        property: String,
        /// The length as read.
        length: i64,
    },
    /// A negative vertex index (other than a strip's -1).
    #[error("index {index} is negative: PLY indices count vertices from 0")]
    NegativeIndex {
        /// The index as read.
        index: i64,
    },
    /// A vertex index past the last vertex.
    #[error("index {index} is out of range (the file has {vertices} vertices)")]
    IndexOutOfRange {
        /// The index as read.
        index: i64,
        /// How many vertices there are.
        vertices: u64,
    },
    /// A face of fewer than three corners.
    #[error("a face needs at least 3 corners, this one has {corners}")]
    TooFewCorners {
        /// How many it has.
        corners: u64,
    },
}

/// Reads a PLY file's bytes into a mesh.
pub fn read_ply(bytes: &[u8]) -> Result<MeshData, PlyError> {
    let mut header = Header::read(bytes)?;
    let notes = std::mem::take(&mut header.notes);
    let data = &bytes[header.data_start..];
    let mut reader = Reader::new(&header, data, notes);
    for (e, element) in header.elements.iter().enumerate() {
        if Some(e) == header.vertex {
            reader.vertices(element)?;
        } else if Some(e) == header.face {
            reader.faces(element)?;
        } else if Some(e) == header.strips {
            reader.strips(element)?;
        } else {
            reader.skip(element)?;
        }
    }
    reader.finish()
}

/// A property's numeric type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn parse(name: &[u8]) -> Option<Ty> {
        Some(match name {
            b"char" | b"int8" => Ty::I8,
            b"uchar" | b"uint8" => Ty::U8,
            b"short" | b"int16" => Ty::I16,
            b"ushort" | b"uint16" => Ty::U16,
            b"int" | b"int32" => Ty::I32,
            b"uint" | b"uint32" => Ty::U32,
            b"float" | b"float32" => Ty::F32,
            b"double" | b"float64" => Ty::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Ty::F32 | Ty::F64)
    }

    /// The name messages use: the traditional one.
    fn name(self) -> &'static str {
        match self {
            Ty::I8 => "char",
            Ty::U8 => "uchar",
            Ty::I16 => "short",
            Ty::U16 => "ushort",
            Ty::I32 => "int",
            Ty::U32 => "uint",
            Ty::F32 => "float",
            Ty::F64 => "double",
        }
    }

    /// The value at the start of `b` (which holds at least [`Ty::size`] bytes). Every
    /// type's values fit an `f64` exactly, so one carrier serves them all.
    #[inline]
    fn read(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! get {
            ($t:ty) => {{
                let mut a = [0u8; std::mem::size_of::<$t>()];
                a.copy_from_slice(&b[..std::mem::size_of::<$t>()]);
                if big_endian { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }
            }};
        }
        match self {
            Ty::I8 => f64::from(get!(i8)),
            Ty::U8 => f64::from(get!(u8)),
            Ty::I16 => f64::from(get!(i16)),
            Ty::U16 => f64::from(get!(u16)),
            Ty::I32 => f64::from(get!(i32)),
            Ty::U32 => f64::from(get!(u32)),
            Ty::F32 => f64::from(get!(f32)),
            Ty::F64 => get!(f64),
        }
    }

    /// An ASCII value of this type, or `None` if it does not read as one.
    fn parse_value(self, token: &[u8]) -> Option<f64> {
        let text = std::str::from_utf8(token).ok()?;
        let (min, max) = match self {
            Ty::F32 => return text.parse::<f32>().ok().map(f64::from),
            Ty::F64 => return text.parse::<f64>().ok(),
            Ty::I8 => (i64::from(i8::MIN), i64::from(i8::MAX)),
            Ty::U8 => (0, i64::from(u8::MAX)),
            Ty::I16 => (i64::from(i16::MIN), i64::from(i16::MAX)),
            Ty::U16 => (0, i64::from(u16::MAX)),
            Ty::I32 => (i64::from(i32::MIN), i64::from(i32::MAX)),
            Ty::U32 => (0, i64::from(u32::MAX)),
        };
        text.parse::<i64>().ok().filter(|v| (min..=max).contains(v)).map(|v| v as f64)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Ascii,
    LittleEndian,
    BigEndian,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Scalar(Ty),
    List { count: Ty, item: Ty },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
    /// The header line that declares it.
    line: usize,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
    /// The header line that declares it.
    line: usize,
}

impl Element {
    /// How many of these elements `available` bytes could hold at most, in `format`
    /// (never more than the header's count): what may be reserved for them.
    fn most(&self, format: Format, available: usize) -> usize {
        let ascii = format == Format::Ascii;
        // The least one element takes: in binary its scalars and list counts, in ASCII
        // a character and a separator per value; an index list as a triangle, the
        // least a valid face has.
        let min: usize = self
            .properties
            .iter()
            .map(|p| match p.kind {
                Kind::List { count, item } if p.name.starts_with("vertex_ind") => {
                    if ascii {
                        8
                    } else {
                        count.size() + 3 * item.size()
                    }
                }
                Kind::List { count: t, .. } | Kind::Scalar(t) => {
                    if ascii {
                        2
                    } else {
                        t.size()
                    }
                }
            })
            .sum();
        let most = available / min.max(1);
        usize::try_from(self.count).map_or(most, |c| c.min(most))
    }

    /// The record size when no property is a list.
    fn fixed_size(&self) -> Option<usize> {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(t) => Some(t.size()),
                Kind::List { .. } => None,
            })
            .sum()
    }
}

/// What a vertex property is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    X,
    Y,
    Z,
    Nx,
    Ny,
    Nz,
    U,
    V,
}

impl Role {
    const ALL: [Role; 8] = [Role::X, Role::Y, Role::Z, Role::Nx, Role::Ny, Role::Nz, Role::U, Role::V];
}

/// The header, checked.
struct Header {
    format: Format,
    elements: Vec<Element>,
    /// Where the data starts in the file.
    data_start: usize,
    /// How many lines the header has.
    lines: usize,
    /// Which element is `vertex`, which `face`, and which `tristrips`.
    vertex: Option<usize>,
    face: Option<usize>,
    strips: Option<usize>,
    /// For each property of the vertex element, what it is for.
    roles: Vec<Option<Role>>,
    /// The index list among the face element's properties, and among the strips'.
    index_list: usize,
    strip_list: usize,
    notes: Notes,
}

/// Splits a header line into words.
fn words(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace()).filter(|w| !w.is_empty())
}

/// An `element NAME COUNT` line of the header, its words after `element` in `rest`.
fn element_line(rest: &[&[u8]], number: usize, whole: impl Fn() -> String) -> Result<Element, PlyError> {
    let err = |problem| PlyError::Header { line: number, problem };
    let [name, count] = rest else {
        return Err(err(HeaderProblem::Malformed { expected: "`element NAME COUNT`", found: whole() }));
    };
    let name = shown(name);
    let parsed = std::str::from_utf8(count).ok().and_then(|c| c.parse::<u64>().ok());
    let Some(count) = parsed.filter(|_| count.iter().all(u8::is_ascii_digit)) else {
        return Err(err(HeaderProblem::BadCount { element: name, found: shown(count) }));
    };
    Ok(Element { name, count, properties: Vec::new(), line: number })
}

/// A `property` line of the header, its words after `property` in `rest`.
fn property_line(rest: &[&[u8]], number: usize, whole: impl Fn() -> String) -> Result<Property, PlyError> {
    let err = |problem| PlyError::Header { line: number, problem };
    let ty =
        |name: &[u8]| Ty::parse(name).ok_or_else(|| err(HeaderProblem::UnknownType { found: shown(name) }));
    match rest {
        [b"list", count, item, name] => {
            let (count, item, name) = (ty(count)?, ty(item)?, shown(name));
            if !count.is_integer() {
                return Err(err(HeaderProblem::ListCountNotInteger { property: name, ty: count.name() }));
            }
            Ok(Property { name, kind: Kind::List { count, item }, line: number })
        }
        [t, name] if *t != b"list" => {
            Ok(Property { name: shown(name), kind: Kind::Scalar(ty(t)?), line: number })
        }
        _ => {
            let expected = "`property TYPE NAME` or `property list COUNT_TYPE ITEM_TYPE NAME`";
            Err(err(HeaderProblem::Malformed { expected, found: whole() }))
        }
    }
}

impl Header {
    fn read(file: &[u8]) -> Result<Header, PlyError> {
        let mut pos = 0;
        let mut number = 0;
        let mut format = None;
        let mut formats = 0;
        let mut elements: Vec<Element> = Vec::new();
        let err = |line, problem| PlyError::Header { line, problem };
        let data_start = loop {
            if pos >= file.len() {
                let problem = if number == 0 {
                    HeaderProblem::NotPly
                } else {
                    HeaderProblem::NoEndHeader { lines: number }
                };
                return Err(err(number.max(1), problem));
            }
            let rest = &file[pos..];
            let (line, next) = match rest.iter().position(|&b| b == b'\n') {
                Some(i) => (&rest[..i], pos + i + 1),
                None => (rest, file.len()),
            };
            pos = next;
            number += 1;
            let mut w = words(line);
            let first = w.next();
            if number == 1 {
                if first != Some(b"ply") || w.next().is_some() {
                    return Err(err(1, HeaderProblem::NotPly));
                }
                continue;
            }
            let whole = || shown(line.trim_ascii());
            match first {
                None | Some(b"comment") | Some(b"obj_info") => {}
                Some(b"end_header") => break next,
                Some(b"format") => {
                    formats += 1;
                    let rest: Vec<&[u8]> = w.collect();
                    format = Some(match rest.as_slice() {
                        [b"ascii", b"1.0"] => Format::Ascii,
                        [b"binary_little_endian", b"1.0"] => Format::LittleEndian,
                        [b"binary_big_endian", b"1.0"] => Format::BigEndian,
                        _ => {
                            let found = shown(&rest.join(&b' '));
                            return Err(err(number, HeaderProblem::UnknownFormat { found }));
                        }
                    });
                }
                Some(b"element") => {
                    let rest: Vec<&[u8]> = w.collect();
                    elements.push(element_line(&rest, number, whole)?);
                }
                Some(b"property") => {
                    let Some(element) = elements.last_mut() else {
                        return Err(err(number, HeaderProblem::PropertyOutsideElement));
                    };
                    let rest: Vec<&[u8]> = w.collect();
                    element.properties.push(property_line(&rest, number, whole)?);
                }
                Some(_) => return Err(err(number, HeaderProblem::UnknownLine { found: whole() })),
            }
        };
        let format = match (format, formats) {
            (Some(f), 1) => f,
            _ => return Err(err(number, HeaderProblem::FormatCount { found: formats })),
        };
        let mut header = Header {
            format,
            elements,
            data_start,
            lines: number,
            vertex: None,
            face: None,
            strips: None,
            roles: Vec::new(),
            index_list: 0,
            strip_list: 0,
            notes: Notes::default(),
        };
        header.check()?;
        Ok(header)
    }

    /// Finds the vertex and face elements and what their properties are for.
    fn check(&mut self) -> Result<(), PlyError> {
        let err = |line, problem| PlyError::Header { line, problem };
        for (e, element) in self.elements.iter().enumerate() {
            let slot = match element.name.as_str() {
                "vertex" => &mut self.vertex,
                "face" => &mut self.face,
                "tristrips" => &mut self.strips,
                _ => {
                    let (name, count, line) = (&element.name, element.count, element.line);
                    self.notes.once("element", name.as_bytes(), || {
                        format!("The element `{name}` ({count} of them, header line {line}) is skipped.")
                    });
                    continue;
                }
            };
            if slot.is_some() {
                let element = ["vertex", "face", "tristrips"].into_iter().find(|n| *n == element.name);
                let element = element.unwrap_or("face");
                return Err(err(self.elements[e].line, HeaderProblem::SecondElement { element }));
            }
            *slot = Some(e);
        }
        if let Some(v) = self.vertex {
            let element = &self.elements[v];
            if element.count > u64::from(u32::MAX) {
                return Err(err(element.line, HeaderProblem::TooManyVertices { count: element.count }));
            }
            self.roles = vertex_roles(element)?;
        }
        if let Some(f) = self.face {
            self.index_list = self.index_list_of(f, "face")?;
        }
        if let Some(t) = self.strips {
            self.strip_list = self.index_list_of(t, "tristrips")?;
        }
        if self.face.is_none() && self.strips.is_none() {
            self.notes.once("no-faces", b"", || {
                "The file has no `face` element (nor `tristrips`), so the mesh has no triangles.".to_string()
            });
        }
        if let Some(v) = self.vertex {
            let element = &self.elements[v];
            let ignored: Vec<&str> = element
                .properties
                .iter()
                .zip(&self.roles)
                .filter(|(_, r)| r.is_none())
                .map(|(p, _)| p.name.as_str())
                .collect();
            if !ignored.is_empty() {
                let line = element.line;
                self.notes.once("vertex-properties", b"", || {
                    format!("Vertex properties {} are ignored (header line {line}).", quoted_list(&ignored))
                });
            }
            let has = |name: &str| element.properties.iter().any(|p| p.name == name);
            let normals = ["nx", "ny", "nz"].map(has);
            if normals.contains(&true) && normals.contains(&false) {
                self.notes.once("partial-normals", b"", || {
                    "Normals are ignored: the `vertex` element has some of `nx`, `ny`, `nz` but not all three."
                        .to_string()
                });
            }
        }
        Ok(())
    }
}

impl Header {
    /// The index list of element `e` (`face` or `tristrips`, its `kind`), with a note
    /// on the element's other properties, which are skipped.
    fn index_list_of(&mut self, e: usize, kind: &'static str) -> Result<usize, PlyError> {
        let element = &self.elements[e];
        let err = |line, problem| PlyError::Header { line, problem };
        let found = element.properties.iter().position(|p| p.name == "vertex_indices");
        let found = found.or_else(|| element.properties.iter().position(|p| p.name == "vertex_index"));
        let Some(index) = found else {
            return Err(err(element.line, HeaderProblem::NoIndexList { element: kind }));
        };
        let property = &element.properties[index];
        if !matches!(property.kind, Kind::List { item, .. } if item.is_integer()) {
            let problem = HeaderProblem::BadIndexList { element: kind, property: property.name.clone() };
            return Err(err(property.line, problem));
        }
        let others: Vec<&str> =
            element.properties.iter().filter(|p| p.name != property.name).map(|p| p.name.as_str()).collect();
        if !others.is_empty() {
            let line = element.line;
            let whose = if kind == "face" { "Face" } else { "Strip" };
            self.notes.once(kind, b"properties", || {
                format!("{whose} properties {} are ignored (header line {line}).", quoted_list(&others))
            });
        }
        Ok(index)
    }
}

/// What each property of the vertex element is for. Normals count only when all three
/// are there, texture coordinates only as a pair; the rest is skipped.
fn vertex_roles(element: &Element) -> Result<Vec<Option<Role>>, PlyError> {
    let err = |problem| PlyError::Header { line: element.line, problem };
    let find = |name: &str| element.properties.iter().position(|p| p.name == name);
    let mut roles = vec![None; element.properties.len()];
    let mut assign = |names: &[&str], which: &[Role]| -> Result<bool, PlyError> {
        let found: Vec<Option<usize>> = names.iter().map(|n| find(n)).collect();
        if found.iter().any(Option::is_none) {
            return Ok(false);
        }
        for (&index, &role) in found.iter().flatten().zip(which) {
            if let Kind::List { .. } = element.properties[index].kind {
                return Err(err(HeaderProblem::ListCoordinate {
                    property: element.properties[index].name.clone(),
                }));
            }
            roles[index] = Some(role);
        }
        Ok(true)
    };
    for (axis, role) in [("x", Role::X), ("y", Role::Y), ("z", Role::Z)] {
        if !assign(&[axis], &[role])? {
            return Err(err(HeaderProblem::MissingCoordinate { axis }));
        }
    }
    assign(&["nx", "ny", "nz"], &[Role::Nx, Role::Ny, Role::Nz])?;
    for pair in [["u", "v"], ["s", "t"], ["texture_u", "texture_v"], ["texture_s", "texture_t"]] {
        if assign(&pair, &[Role::U, Role::V])? {
            break;
        }
    }
    Ok(roles)
}

/// "`a`, `b` and `c`".
fn quoted_list(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
    match quoted.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
        _ => quoted.concat(),
    }
}

/// A triangle strip being read: its last two corners, and whether its next triangle is
/// one that is turned back.
#[derive(Default)]
struct Strip {
    last: [Option<u32>; 2],
    odd: bool,
}

impl Strip {
    /// Adds a corner; returns the triangle it closes, unless it has a repeated corner.
    fn push(&mut self, c: u32) -> Option<[u32; 3]> {
        let closed = match self.last {
            [Some(a), Some(b)] => {
                let t = if self.odd { [b, a, c] } else { [a, b, c] };
                self.odd = !self.odd;
                (a != b && b != c && a != c).then_some(t)
            }
            _ => None,
        };
        self.last = [self.last[1], Some(c)];
        closed
    }
}

/// Why reading a value failed, before it is known which element it belongs to.
enum Fail {
    Truncated,
    BadValue { ty: Ty, token: String },
}

/// The data after the header, read in order.
struct Source<'a> {
    data: &'a [u8],
    pos: usize,
    format: Format,
    /// In ASCII, the 1-based line of the last word read.
    line: usize,
}

impl<'a> Source<'a> {
    /// The next ASCII word.
    fn word(&mut self) -> Option<&'a [u8]> {
        let data = self.data;
        let mut i = self.pos;
        while i < data.len() && data[i].is_ascii_whitespace() {
            if data[i] == b'\n' {
                self.line += 1;
            }
            i += 1;
        }
        let start = i;
        while i < data.len() && !data[i].is_ascii_whitespace() {
            i += 1;
        }
        self.pos = i;
        (i > start).then(|| &data[start..i])
    }

    /// The next `n` bytes of binary data.
    #[inline]
    fn bytes(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len())?;
        let b = &self.data[self.pos..end];
        self.pos = end;
        Some(b)
    }

    /// The next value of type `ty`.
    #[inline]
    fn value(&mut self, ty: Ty) -> Result<f64, Fail> {
        match self.format {
            Format::Ascii => {
                let word = self.word().ok_or(Fail::Truncated)?;
                ty.parse_value(word).ok_or_else(|| Fail::BadValue { ty, token: shown(word) })
            }
            f => {
                let b = self.bytes(ty.size()).ok_or(Fail::Truncated)?;
                Ok(ty.read(b, f == Format::BigEndian))
            }
        }
    }

    /// Skips `n` values of type `ty`.
    fn skip(&mut self, ty: Ty, n: u64) -> Result<(), Fail> {
        match self.format {
            Format::Ascii => {
                for _ in 0..n {
                    self.word().ok_or(Fail::Truncated)?;
                }
                Ok(())
            }
            _ => {
                let size =
                    usize::try_from(n).ok().and_then(|n| n.checked_mul(ty.size())).ok_or(Fail::Truncated)?;
                self.bytes(size).map(|_| ()).ok_or(Fail::Truncated)
            }
        }
    }
}

struct Reader<'a> {
    header: &'a Header,
    src: Source<'a>,
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    uvs: Vec<Vec2>,
    with_normals: bool,
    with_uvs: bool,
    triangles: Vec<[u32; 3]>,
    /// How many vertices the header declares: what indices are checked against.
    vertex_count: u64,
    /// Faces read before the vertices (the format allows any order): their corners,
    /// flat, and each face's number and first corner, to split once positions are known.
    deferred: Vec<u32>,
    deferred_faces: Vec<(u64, usize)>,
    vertices_read: bool,
    notes: Notes,
    triangulator: Triangulator,
    /// Scratch for one face: its corners, their positions, its triangles.
    corners: Vec<u32>,
    polygon: Vec<Vec3>,
    pieces: Vec<[u32; 3]>,
}

impl<'a> Reader<'a> {
    fn new(header: &'a Header, data: &'a [u8], notes: Notes) -> Self {
        let vertex_count = header.vertex.map_or(0, |v| header.elements[v].count);
        // Reserve what the header says, but never more than the bytes could hold: a
        // short file with a huge count is then refused when the data runs out, having
        // asked for no more memory than its size.
        let vertices = header.vertex.map_or(0, |v| header.elements[v].most(header.format, data.len()));
        let with_normals = header.roles.contains(&Some(Role::Nx));
        let with_uvs = header.roles.contains(&Some(Role::U));
        let faces = header.face.map_or(0, |f| header.elements[f].most(header.format, data.len()));
        Reader {
            header,
            src: Source { data, pos: 0, format: header.format, line: header.lines + 1 },
            positions: Vec::with_capacity(vertices),
            normals: if with_normals { Vec::with_capacity(vertices) } else { Vec::new() },
            uvs: if with_uvs { Vec::with_capacity(vertices) } else { Vec::new() },
            with_normals,
            with_uvs,
            triangles: Vec::with_capacity(faces),
            vertex_count,
            deferred: Vec::new(),
            deferred_faces: Vec::new(),
            vertices_read: false,
            notes,
            triangulator: Triangulator::default(),
            corners: Vec::new(),
            polygon: Vec::new(),
            pieces: Vec::new(),
        }
    }

    /// An error in element `number` of `element`; in ASCII it names the line reached.
    fn error(&self, element: &Element, number: u64, problem: PlyProblem) -> PlyError {
        let line = (self.header.format == Format::Ascii).then_some(self.src.line);
        PlyError::Data { element: element.name.clone(), number, line, problem }
    }

    /// The error for a value of `property` that could not be read.
    fn failed(&self, element: &Element, number: u64, property: &Property, fail: Fail) -> PlyError {
        let problem = match fail {
            Fail::Truncated => PlyProblem::Truncated { count: element.count },
            Fail::BadValue { ty, token } => {
                PlyProblem::BadValue { property: property.name.clone(), ty: ty.name(), token }
            }
        };
        self.error(element, number, problem)
    }

    /// Reads a list's length, refusing negative ones.
    fn list_length(
        &mut self,
        element: &Element,
        number: u64,
        property: &Property,
        ty: Ty,
    ) -> Result<u64, PlyError> {
        let n = self.src.value(ty).map_err(|f| self.failed(element, number, property, f))?;
        if n < 0.0 {
            let problem = PlyProblem::NegativeLength { property: property.name.clone(), length: n as i64 };
            return Err(self.error(element, number, problem));
        }
        Ok(n as u64)
    }

    /// Reads the vertex element.
    fn vertices(&mut self, element: &Element) -> Result<(), PlyError> {
        let binary = self.header.format != Format::Ascii;
        match element.fixed_size() {
            Some(stride) if binary && stride > 0 => self.fixed_vertices(element, stride)?,
            _ => self.general_vertices(element)?,
        }
        self.vertices_read = true;
        // Faces given before the vertices can be split now.
        let deferred = std::mem::take(&mut self.deferred);
        let faces = std::mem::take(&mut self.deferred_faces);
        for (k, &(number, start)) in faces.iter().enumerate() {
            let end = faces.get(k + 1).map_or(deferred.len(), |f| f.1);
            self.corners.clear();
            self.corners.extend_from_slice(&deferred[start..end]);
            self.emit(number);
        }
        Ok(())
    }

    /// Binary vertices without lists: records of one size, read in place.
    fn fixed_vertices(&mut self, element: &Element, stride: usize) -> Result<(), PlyError> {
        let roles = &self.header.roles;
        let big_endian = self.header.format == Format::BigEndian;
        let available = self.src.data.len() - self.src.pos;
        let need = usize::try_from(element.count).ok().and_then(|c| c.checked_mul(stride));
        let Some(need) = need.filter(|&n| n <= available) else {
            let number = (available / stride) as u64;
            return Err(self.error(element, number, PlyProblem::Truncated { count: element.count }));
        };
        let records = &self.src.data[self.src.pos..self.src.pos + need];
        self.src.pos += need;
        // Where each role's value lies in a record, and its type.
        let mut at = [(0usize, Ty::F32); 8];
        let mut offset = 0;
        for (p, role) in element.properties.iter().zip(roles) {
            if let Kind::Scalar(ty) = p.kind {
                if let Some(r) = role {
                    at[*r as usize] = (offset, ty);
                }
                offset += ty.size();
            }
        }
        let (with_normals, with_uvs) = (self.with_normals, self.with_uvs);
        let present = |r: &Role| roles.contains(&Some(*r));
        if !big_endian && Role::ALL.iter().filter(|r| present(r)).all(|r| at[*r as usize].1 == Ty::F32) {
            // The common layout: plain little-endian floats, no conversion, no branch on
            // the type.
            let f = |rec: &[u8], r: Role| {
                let o = at[r as usize].0;
                let mut a = [0u8; 4];
                a.copy_from_slice(&rec[o..o + 4]);
                f32::from_le_bytes(a)
            };
            for rec in records.chunks_exact(stride) {
                self.positions.push(Vec3::new(f(rec, Role::X), f(rec, Role::Y), f(rec, Role::Z)));
                if with_normals {
                    self.normals.push(Vec3::new(f(rec, Role::Nx), f(rec, Role::Ny), f(rec, Role::Nz)));
                }
                if with_uvs {
                    self.uvs.push(Vec2::new(f(rec, Role::U), f(rec, Role::V)));
                }
            }
        } else {
            let f = |rec: &[u8], r: Role| {
                let (o, ty) = at[r as usize];
                ty.read(&rec[o..], big_endian) as f32
            };
            for rec in records.chunks_exact(stride) {
                self.positions.push(Vec3::new(f(rec, Role::X), f(rec, Role::Y), f(rec, Role::Z)));
                if with_normals {
                    self.normals.push(Vec3::new(f(rec, Role::Nx), f(rec, Role::Ny), f(rec, Role::Nz)));
                }
                if with_uvs {
                    self.uvs.push(Vec2::new(f(rec, Role::U), f(rec, Role::V)));
                }
            }
        }
        // Finite values are checked in one pass after reading, which keeps the loops
        // above free of early exits; an error re-reads the value as the file has it.
        let bad = (0..self.positions.len()).find_map(|i| {
            let p = self.positions[i];
            let n = self.normals.get(i).copied().unwrap_or(Vec3::ZERO);
            let uv = self.uvs.get(i).copied().unwrap_or(Vec2::ZERO);
            let values = [p.x, p.y, p.z, n.x, n.y, n.z, uv.x, uv.y];
            values.iter().position(|v| !v.is_finite()).map(|r| (i, Role::ALL[r]))
        });
        if let Some((i, role)) = bad {
            let (o, ty) = at[role as usize];
            let value = ty.read(&records[i * stride + o..], big_endian);
            return Err(self.not_finite(element, i as u64, role, value));
        }
        Ok(())
    }

    /// Vertices with lists, or in ASCII: property by property.
    fn general_vertices(&mut self, element: &Element) -> Result<(), PlyError> {
        let header = self.header;
        let present: Vec<Role> = Role::ALL.into_iter().filter(|r| header.roles.contains(&Some(*r))).collect();
        for number in 0..element.count {
            let mut values = [0.0f64; 8];
            for (p, role) in element.properties.iter().zip(&header.roles) {
                match (p.kind, role) {
                    (Kind::Scalar(ty), Some(r)) => {
                        values[*r as usize] =
                            self.src.value(ty).map_err(|f| self.failed(element, number, p, f))?;
                    }
                    (Kind::Scalar(ty), None) => {
                        self.src.skip(ty, 1).map_err(|f| self.failed(element, number, p, f))?
                    }
                    (Kind::List { count, item }, _) => {
                        let n = self.list_length(element, number, p, count)?;
                        self.src.skip(item, n).map_err(|f| self.failed(element, number, p, f))?;
                    }
                }
            }
            if let Some(&r) = present.iter().find(|&&r| !(values[r as usize] as f32).is_finite()) {
                return Err(self.not_finite(element, number, r, values[r as usize]));
            }
            let v = values.map(|v| v as f32);
            self.positions.push(Vec3::new(v[0], v[1], v[2]));
            if self.with_normals {
                self.normals.push(Vec3::new(v[3], v[4], v[5]));
            }
            if self.with_uvs {
                self.uvs.push(Vec2::new(v[6], v[7]));
            }
        }
        Ok(())
    }

    /// The error for a coordinate that is not finite, naming the property as the file does.
    fn not_finite(&self, element: &Element, number: u64, role: Role, value: f64) -> PlyError {
        let property = element
            .properties
            .iter()
            .zip(&self.header.roles)
            .find(|(_, r)| **r == Some(role))
            .map_or_else(String::new, |(p, _)| p.name.clone());
        self.error(element, number, PlyProblem::NotFinite { property, value })
    }

    /// Reads the face element.
    fn faces(&mut self, element: &Element) -> Result<(), PlyError> {
        let header = self.header;
        let index_list = header.index_list;
        if let (Format::LittleEndian, [p]) = (header.format, element.properties.as_slice())
            && let Kind::List { count: Ty::U8, item: item @ (Ty::I32 | Ty::U32) } = p.kind
        {
            return self.fast_faces(element, item == Ty::U32);
        }
        for number in 0..element.count {
            self.corners.clear();
            for (i, p) in element.properties.iter().enumerate() {
                match p.kind {
                    Kind::Scalar(ty) => {
                        self.src.skip(ty, 1).map_err(|f| self.failed(element, number, p, f))?
                    }
                    Kind::List { count, item } => {
                        let n = self.list_length(element, number, p, count)?;
                        if i != index_list {
                            self.src.skip(item, n).map_err(|f| self.failed(element, number, p, f))?;
                            continue;
                        }
                        for _ in 0..n {
                            let v = self.src.value(item).map_err(|f| self.failed(element, number, p, f))?;
                            // Integer types only (the header says so): exact in an f64.
                            let index = self.index(element, number, v as i64)?;
                            self.corners.push(index);
                        }
                    }
                }
            }
            self.face(element, number)?;
        }
        Ok(())
    }

    /// Little-endian faces of one list, a `uchar` count and `int` or `uint` indices:
    /// the layout most writers use, read without going through the general path.
    fn fast_faces(&mut self, element: &Element, unsigned: bool) -> Result<(), PlyError> {
        let data = self.src.data;
        let mut pos = self.src.pos;
        let read = |b: &[u8]| {
            let a = [b[0], b[1], b[2], b[3]];
            if unsigned { i64::from(u32::from_le_bytes(a)) } else { i64::from(i32::from_le_bytes(a)) }
        };
        let truncated = PlyProblem::Truncated { count: element.count };
        for number in 0..element.count {
            let Some(&n) = data.get(pos) else { return Err(self.error(element, number, truncated)) };
            let end = pos + 1 + 4 * usize::from(n);
            let Some(items) = data.get(pos + 1..end) else {
                return Err(self.error(element, number, truncated));
            };
            pos = end;
            if n == 3 && self.vertices_read {
                let t = [read(&items[0..]), read(&items[4..]), read(&items[8..])];
                // One comparison each: a negative index is huge as u64.
                if t.iter().all(|&i| (i as u64) < self.vertex_count) {
                    self.triangles.push(t.map(|i| i as u32));
                    continue;
                }
            }
            self.corners.clear();
            for item in items.chunks_exact(4) {
                let index = self.index(element, number, read(item))?;
                self.corners.push(index);
            }
            self.face(element, number)?;
        }
        self.src.pos = pos;
        Ok(())
    }

    /// Reads the tristrips element: each of its lists is strips separated by -1.
    fn strips(&mut self, element: &Element) -> Result<(), PlyError> {
        let strip_list = self.header.strip_list;
        for number in 0..element.count {
            for (i, p) in element.properties.iter().enumerate() {
                match p.kind {
                    Kind::Scalar(ty) => {
                        self.src.skip(ty, 1).map_err(|f| self.failed(element, number, p, f))?
                    }
                    Kind::List { count, item } => {
                        let n = self.list_length(element, number, p, count)?;
                        if i != strip_list {
                            self.src.skip(item, n).map_err(|f| self.failed(element, number, p, f))?;
                            continue;
                        }
                        let mut strip = Strip::default();
                        for _ in 0..n {
                            let v = self.src.value(item).map_err(|f| self.failed(element, number, p, f))?;
                            // Integer types only (the header says so): exact in an f64.
                            if v == -1.0 {
                                strip = Strip::default();
                                continue;
                            }
                            let index = self.index(element, number, v as i64)?;
                            if let Some(t) = strip.push(index) {
                                self.triangles.push(t);
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks a vertex index.
    #[inline]
    fn index(&self, element: &Element, number: u64, index: i64) -> Result<u32, PlyError> {
        if index < 0 {
            return Err(self.error(element, number, PlyProblem::NegativeIndex { index }));
        }
        if index as u64 >= self.vertex_count {
            let problem = PlyProblem::IndexOutOfRange { index, vertices: self.vertex_count };
            return Err(self.error(element, number, problem));
        }
        // Below the vertex count, which fits u32 (the header was checked).
        Ok(index as u32)
    }

    /// Takes the face whose corners are in `self.corners`: splits it now, or keeps it
    /// for when the positions are read.
    fn face(&mut self, element: &Element, number: u64) -> Result<(), PlyError> {
        let n = self.corners.len();
        if n < 3 {
            return Err(self.error(element, number, PlyProblem::TooFewCorners { corners: n as u64 }));
        }
        if self.vertices_read {
            self.emit(number);
        } else {
            self.deferred_faces.push((number, self.deferred.len()));
            self.deferred.extend_from_slice(&self.corners);
        }
        Ok(())
    }

    /// Splits the face in `self.corners` (checked, positions read) into triangles.
    fn emit(&mut self, number: u64) {
        let corners = &self.corners;
        if let [a, b, c] = corners[..] {
            self.triangles.push([a, b, c]);
            return;
        }
        self.polygon.clear();
        // A face that names a vertex the file has no position for was refused already;
        // `get` keeps that a matter of this reader's logic, not of the input.
        self.polygon
            .extend(corners.iter().map(|&i| self.positions.get(i as usize).copied().unwrap_or(Vec3::ZERO)));
        self.pieces.clear();
        let split = self.triangulator.split(&self.polygon, &mut self.pieces);
        self.triangles.extend(self.pieces.iter().map(|t| t.map(|i| corners[i as usize])));
        if let Some((key, words)) = split.note() {
            self.notes.once(key, b"", || format!("{words}; first at face {number}."));
        }
    }

    /// Skips an element of no use here.
    fn skip(&mut self, element: &Element) -> Result<(), PlyError> {
        if element.properties.is_empty() {
            // Nothing to read, however many the header says.
            return Ok(());
        }
        if let (Format::LittleEndian | Format::BigEndian, Some(size)) =
            (self.header.format, element.fixed_size())
        {
            let available = self.src.data.len() - self.src.pos;
            let need = usize::try_from(element.count).ok().and_then(|c| c.checked_mul(size));
            let Some(need) = need.filter(|&n| n <= available) else {
                let number = (available / size) as u64;
                return Err(self.error(element, number, PlyProblem::Truncated { count: element.count }));
            };
            self.src.pos += need;
            return Ok(());
        }
        for number in 0..element.count {
            for p in &element.properties {
                match p.kind {
                    Kind::Scalar(ty) => {
                        self.src.skip(ty, 1).map_err(|f| self.failed(element, number, p, f))?
                    }
                    Kind::List { count, item } => {
                        let n = self.list_length(element, number, p, count)?;
                        self.src.skip(item, n).map_err(|f| self.failed(element, number, p, f))?;
                    }
                }
            }
        }
        Ok(())
    }

    fn finish(mut self) -> Result<MeshData, PlyError> {
        match self.header.format {
            Format::Ascii => {
                if self.src.word().is_some() {
                    let line = self.src.line;
                    self.notes.once("trailing", b"", || {
                        format!("Data after the last element (from line {line}) is ignored.")
                    });
                }
            }
            _ => {
                let left = self.src.data.len() - self.src.pos;
                if left > 0 {
                    self.notes.once("trailing", b"", || {
                        format!("{left} bytes after the last element are ignored.")
                    });
                }
            }
        }
        Ok(MeshData {
            positions: self.positions,
            normals: self.normals,
            uvs: self.uvs,
            triangles: self.triangles,
            notes: self.notes.into_messages(),
        })
    }
}
