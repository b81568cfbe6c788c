//! Tests of the OBJ and PLY readers, with small writers of both formats to feed them.

use super::*;
use glam::{Vec2, Vec3};
use std::fmt::Write as _;

// ---------------------------------------------------------------------------------
// Writers and helpers.
// ---------------------------------------------------------------------------------

/// A PLY value: one number or a list.
#[derive(Clone, Debug)]
enum Val {
    N(f64),
    L(Vec<f64>),
}

/// A property of a test PLY file: a name and a type (`"float"`), or a list's types.
#[derive(Clone, Debug)]
enum Prop {
    Scalar(&'static str, &'static str),
    List(&'static str, &'static str, &'static str),
}

/// An element of a test PLY file, with its rows of values.
#[derive(Clone, Debug)]
struct Elem {
    name: &'static str,
    props: Vec<Prop>,
    rows: Vec<Vec<Val>>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Enc {
    Ascii,
    Le,
    Be,
}

const ENCODINGS: [Enc; 3] = [Enc::Ascii, Enc::Le, Enc::Be];

/// Writes one value of PLY type `ty` in `enc`.
fn put(out: &mut Vec<u8>, enc: Enc, ty: &str, v: f64) {
    if enc == Enc::Ascii {
        let text = match ty {
            "float" | "float32" => format!("{}", v as f32),
            "double" | "float64" => format!("{v}"),
            _ => format!("{}", v as i64),
        };
        out.extend_from_slice(text.as_bytes());
        out.push(b' ');
        return;
    }
    macro_rules! b {
        ($x:expr) => {
            if enc == Enc::Le {
                out.extend_from_slice(&$x.to_le_bytes())
            } else {
                out.extend_from_slice(&$x.to_be_bytes())
            }
        };
    }
    match ty {
        "char" | "int8" => b!(v as i8),
        "uchar" | "uint8" => b!(v as u8),
        "short" | "int16" => b!(v as i16),
        "ushort" | "uint16" => b!(v as u16),
        "int" | "int32" => b!(v as i32),
        "uint" | "uint32" => b!(v as u32),
        "float" | "float32" => b!(v as f32),
        "double" | "float64" => b!(v),
        _ => panic!("test writer: unknown type {ty}"),
    }
}

/// A PLY file of the given elements.
fn ply_file(enc: Enc, elements: &[Elem]) -> Vec<u8> {
    let mut h = String::from("ply\n");
    h += match enc {
        Enc::Ascii => "format ascii 1.0\n",
        Enc::Le => "format binary_little_endian 1.0\n",
        Enc::Be => "format binary_big_endian 1.0\n",
    };
    h += "comment written by the mesh tests\n";
    for e in elements {
        let _ = writeln!(h, "element {} {}", e.name, e.rows.len());
        for p in &e.props {
            match p {
                Prop::Scalar(name, ty) => {
                    let _ = writeln!(h, "property {ty} {name}");
                }
                Prop::List(name, count, item) => {
                    let _ = writeln!(h, "property list {count} {item} {name}");
                }
            }
        }
    }
    h += "end_header\n";
    let mut out = h.into_bytes();
    for e in elements {
        for row in &e.rows {
            for (p, v) in e.props.iter().zip(row) {
                match (p, v) {
                    (Prop::Scalar(_, ty), Val::N(x)) => put(&mut out, enc, ty, *x),
                    (Prop::List(_, count, item), Val::L(xs)) => {
                        put(&mut out, enc, count, xs.len() as f64);
                        for &x in xs {
                            put(&mut out, enc, item, x);
                        }
                    }
                    _ => panic!("test writer: value does not match property"),
                }
            }
            if enc == Enc::Ascii {
                out.pop();
                out.push(b'\n');
            }
        }
    }
    out
}

/// The vertex element of `mesh` (float coordinates, normals and uvs if it has them).
fn vertex_element(mesh: &MeshData, uv_names: (&'static str, &'static str)) -> Elem {
    let mut props = vec![Prop::Scalar("x", "float"), Prop::Scalar("y", "float"), Prop::Scalar("z", "float")];
    if !mesh.normals.is_empty() {
        props.extend([Prop::Scalar("nx", "float"), Prop::Scalar("ny", "float"), Prop::Scalar("nz", "float")]);
    }
    if !mesh.uvs.is_empty() {
        props.extend([Prop::Scalar(uv_names.0, "float"), Prop::Scalar(uv_names.1, "float")]);
    }
    let rows = (0..mesh.positions.len())
        .map(|i| {
            let p = mesh.positions[i];
            let mut row = vec![Val::N(p.x.into()), Val::N(p.y.into()), Val::N(p.z.into())];
            if let Some(n) = mesh.normals.get(i) {
                row.extend([Val::N(n.x.into()), Val::N(n.y.into()), Val::N(n.z.into())]);
            }
            if let Some(t) = mesh.uvs.get(i) {
                row.extend([Val::N(t.x.into()), Val::N(t.y.into())]);
            }
            row
        })
        .collect();
    Elem { name: "vertex", props, rows }
}

/// The face element of the given polygons.
fn face_element(faces: &[Vec<u32>]) -> Elem {
    Elem {
        name: "face",
        props: vec![Prop::List("vertex_indices", "uchar", "int")],
        rows: faces.iter().map(|f| vec![Val::L(f.iter().map(|&i| f64::from(i)).collect())]).collect(),
    }
}

/// `mesh`'s vertices and the given faces as a PLY file.
fn mesh_ply(enc: Enc, mesh: &MeshData, faces: &[Vec<u32>]) -> Vec<u8> {
    ply_file(enc, &[vertex_element(mesh, ("u", "v")), face_element(faces)])
}

/// How an OBJ writer names corners.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Corners {
    /// Whatever attributes the mesh has, by positive indices.
    Positive,
    /// The same, counted back from the end.
    Negative,
}

/// `mesh`'s vertices and the given faces as OBJ: one `v` (and `vt`, `vn`) per vertex, so
/// that a corner's three indices are all equal.
fn mesh_obj(mesh: &MeshData, faces: &[Vec<u32>], corners: Corners) -> String {
    let mut s = String::from("# written by the mesh tests\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for t in &mesh.uvs {
        let _ = writeln!(s, "vt {} {}", t.x, t.y);
    }
    for n in &mesh.normals {
        let _ = writeln!(s, "vn {} {} {}", n.x, n.y, n.z);
    }
    let count = mesh.positions.len() as i64;
    for f in faces {
        s.push('f');
        for &i in f {
            let i = match corners {
                Corners::Positive => i64::from(i) + 1,
                Corners::Negative => i64::from(i) - count,
            };
            let _ = match (mesh.uvs.is_empty(), mesh.normals.is_empty()) {
                (true, true) => write!(s, " {i}"),
                (false, true) => write!(s, " {i}/{i}"),
                (true, false) => write!(s, " {i}//{i}"),
                (false, false) => write!(s, " {i}/{i}/{i}"),
            };
        }
        s.push('\n');
    }
    s
}

/// Each triangle as its three corners' (position, normal, uv): what a mesh means,
/// whatever order its vertices are in.
type Corner = (Vec3, Option<Vec3>, Option<Vec2>);
fn meaning(m: &MeshData) -> Vec<[Corner; 3]> {
    m.triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                let i = i as usize;
                (m.positions[i], m.normals.get(i).copied(), m.uvs.get(i).copied())
            })
        })
        .collect()
}

/// What every mesh the readers return must satisfy.
fn check_invariants(m: &MeshData) {
    let n = m.positions.len();
    assert!(m.normals.is_empty() || m.normals.len() == n, "normals: {} for {n} positions", m.normals.len());
    assert!(m.uvs.is_empty() || m.uvs.len() == n, "uvs: {} for {n} positions", m.uvs.len());
    assert!(m.triangles.iter().flatten().all(|&i| (i as usize) < n), "an index is out of range");
    assert!(m.positions.iter().all(|p| p.is_finite()));
    assert!(m.normals.iter().all(|p| p.is_finite()));
    assert!(m.uvs.iter().all(|p| p.is_finite()));
}

fn obj(text: &str) -> MeshData {
    let m = read_obj(text.as_bytes()).unwrap_or_else(|e| panic!("{e}\n{text}"));
    check_invariants(&m);
    m
}

fn obj_err(text: &str) -> ObjError {
    match read_obj(text.as_bytes()) {
        Ok(m) => panic!("accepted: {m:?}\n{text}"),
        Err(e) => e,
    }
}

fn ply(bytes: &[u8]) -> MeshData {
    let m = read_ply(bytes).unwrap_or_else(|e| panic!("{e}\n{}", String::from_utf8_lossy(bytes)));
    check_invariants(&m);
    m
}

fn ply_err(bytes: &[u8]) -> PlyError {
    match read_ply(bytes) {
        Ok(m) => panic!("accepted: {m:?}"),
        Err(e) => e,
    }
}

/// The sum of the triangles' areas, and the least of their normals' alignment with
/// the direction from `centre` (positive for a closed mesh wound outwards).
fn area_and_outwardness(m: &MeshData, centre: Vec3) -> (f32, f32) {
    let mut area = 0.0;
    let mut least = f32::INFINITY;
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.positions[i as usize]);
        let n = (b - a).cross(c - a);
        area += 0.5 * n.length();
        least = least.min(n.normalize().dot(((a + b + c) / 3.0 - centre).normalize()));
    }
    (area, least)
}

// ---------------------------------------------------------------------------------
// OBJ.
// ---------------------------------------------------------------------------------

/// A cube of side 2 about the origin, its quads wound counter-clockwise seen from
/// outside.
const CUBE_POSITIONS: &str =
    "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n";
const CUBE_QUADS: [[i64; 4]; 6] =
    [[1, 4, 3, 2], [5, 6, 7, 8], [1, 2, 6, 5], [2, 3, 7, 6], [3, 4, 8, 7], [4, 1, 5, 8]];
/// The outward normal of each quad above.
const CUBE_NORMALS: [[f32; 3]; 6] =
    [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]];

fn cube_obj(corner: impl Fn(usize, usize, i64) -> String) -> String {
    let mut s = String::from(CUBE_POSITIONS);
    s += "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n";
    for n in CUBE_NORMALS {
        let _ = writeln!(s, "vn {} {} {}", n[0], n[1], n[2]);
    }
    for (f, quad) in CUBE_QUADS.iter().enumerate() {
        s.push('f');
        for (k, &v) in quad.iter().enumerate() {
            s.push(' ');
            s += &corner(f, k, v);
        }
        s.push('\n');
    }
    s
}

#[test]
fn obj_cube_of_quads_gives_twelve_outward_triangles() {
    let m = obj(&cube_obj(|_, _, v| v.to_string()));
    assert_eq!(m.positions.len(), 8);
    assert_eq!(m.triangles.len(), 12);
    assert!(m.normals.is_empty() && m.uvs.is_empty());
    let (area, outward) = area_and_outwardness(&m, Vec3::ZERO);
    assert!((area - 24.0).abs() < 1e-5, "area {area}");
    assert!(outward > 0.5, "a triangle faces inwards ({outward})");
    // The given vt and vn are unused: said so.
    assert!(m.notes.iter().any(|n| n.contains("`vt`")), "{:?}", m.notes);
}

#[test]
fn obj_cube_with_full_corners_unifies_into_24_vertices() {
    let m = obj(&cube_obj(|f, k, v| format!("{v}/{}/{}", k + 1, f + 1)));
    assert_eq!(m.positions.len(), 24);
    assert_eq!((m.normals.len(), m.uvs.len()), (24, 24));
    assert_eq!(m.triangles.len(), 12);
    for (t, tri) in m.triangles.iter().enumerate() {
        let face = CUBE_NORMALS[t / 2];
        for &i in tri {
            assert_eq!(m.normals[i as usize], Vec3::from(face), "triangle {t}");
        }
    }
    let uvs: std::collections::BTreeSet<[u32; 2]> = m.uvs.iter().map(|t| [t.x as u32, t.y as u32]).collect();
    assert_eq!(uvs.len(), 4);
    assert!(m.notes.is_empty(), "{:?}", m.notes);
}

#[test]
fn obj_shared_corners_are_one_vertex() {
    // Two triangles sharing an edge with the same (v, vt, vn): 4 vertices, not 6.
    let m = obj(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf 1/1/1 3/1/1 4/1/1\n",
    );
    assert_eq!(m.positions.len(), 4);
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn obj_negative_indices_equal_positive_ones() {
    let positive = obj(&cube_obj(|f, k, v| format!("{v}/{}/{}", k + 1, f + 1)));
    // Counted back from the end: 8 positions, 4 uvs and 6 normals precede the faces.
    let negative = obj(&cube_obj(|f, k, v| format!("{}/{}/{}", v - 9, k as i64 - 4, f as i64 - 6)));
    assert_eq!(positive, negative);
    let plain = obj(&cube_obj(|_, _, v| v.to_string()));
    let plain_negative = obj(&cube_obj(|_, _, v| (v - 9).to_string()));
    assert_eq!(plain, plain_negative);
}

#[test]
fn obj_position_and_normal_corners() {
    let m = obj(&cube_obj(|f, _, v| format!("{v}//{}", f + 1)));
    assert_eq!(m.positions.len(), 24);
    assert_eq!(m.normals.len(), 24);
    assert!(m.uvs.is_empty());
    // And position with uv only: as many vertices as distinct pairs.
    let m = obj(&cube_obj(|_, k, v| format!("{v}/{}", k + 1)));
    let pairs: std::collections::BTreeSet<(i64, usize)> =
        CUBE_QUADS.iter().flat_map(|q| q.iter().enumerate().map(|(k, &v)| (v, k))).collect();
    assert_eq!((m.positions.len(), m.uvs.len(), m.normals.len()), (pairs.len(), pairs.len(), 0));
}

#[test]
fn obj_comments_crlf_tabs_and_continuations_read_alike() {
    let plain = obj(&cube_obj(|f, k, v| format!("{v}/{}/{}", k + 1, f + 1)));
    let mut odd = String::from("\u{feff}# a cube\r\n\r\n");
    for line in cube_obj(|f, k, v| format!("{v}/{}/{}", k + 1, f + 1)).lines() {
        let mut words = line.split(' ');
        let first = words.next().unwrap_or_default();
        let rest: Vec<&str> = words.collect();
        // Tabs between words, a comment after, and faces broken over two lines.
        if first == "f" {
            let _ = write!(odd, "f\t{} \\\r\n  {} # a face\r\n", rest[..2].join("\t"), rest[2..].join(" "));
        } else {
            let _ = write!(odd, "{first}\t{}\t# comment\r\n", rest.join("  "));
        }
    }
    let m = obj(&odd);
    assert_eq!(m, plain);
}

#[test]
fn obj_ignored_statements_are_noted_once_each_with_their_first_line() {
    let text = format!(
        "mtllib cube.mtl\no cube\n{CUBE_POSITIONS}g side\nusemtl red\ns 1\nf 1 2 3\ng other\nusemtl blue\ns off\n\
         l 1 2\np 3\nfrobnicate 7\nf 1 3 4\nfrobnicate 8\n"
    );
    let m = obj(&text);
    assert_eq!(m.triangles.len(), 2);
    let expect = [
        ("`mtllib`", 1),
        ("`o`", 2),
        ("`g`", 11),
        ("`usemtl`", 12),
        ("`s`", 13),
        ("`l`", 18),
        ("`p`", 19),
        ("`frobnicate`", 20),
    ];
    assert_eq!(m.notes.len(), expect.len(), "{:#?}", m.notes);
    for (word, line) in expect {
        let note = m.notes.iter().find(|n| n.contains(word)).unwrap_or_else(|| panic!("no note of {word}"));
        assert!(note.ends_with(&format!("first at line {line}.")), "{note}");
    }
}

#[test]
fn obj_normals_on_some_corners_only_are_dropped_with_a_note() {
    let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1 3 4\n";
    let m = obj(text);
    assert!(m.normals.is_empty());
    assert_eq!(m.positions.len(), 4);
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    let note = m.notes.iter().find(|n| n.starts_with("Normals are dropped")).expect("a note");
    assert!(note.contains("line 6") && note.contains("line 7"), "{note}");
}

#[test]
fn obj_vertex_extras_are_accepted() {
    let m = obj("v 0 0 0 1\nv 1 0 0 1 0.5 0.5 0.5\nv 0 1 0\nvt 0.5\nvt 0 1 0\nvt 1 1\nf 1/1 2/2 3/3\n");
    assert_eq!(m.uvs[0], Vec2::new(0.5, 0.0));
    assert!(m.notes.iter().any(|n| n.contains("colours") && n.contains("line 2")), "{:?}", m.notes);
}

#[test]
fn obj_concave_polygon_is_ear_clipped() {
    // An L of area 3, starting at its reflex corner's neighbour so that a fan from the
    // first corner would cover the missing square.
    let text = "v 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\nv 0 0 0\nv 2 0 0\nf 1 2 3 4 5 6\n";
    let m = obj(text);
    assert_eq!(m.triangles.len(), 4);
    let mut area = 0.0;
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.positions[i as usize]);
        let z = (b - a).cross(c - a).z;
        assert!(z >= 0.0, "triangle {t:?} is wound the other way");
        area += 0.5 * z;
    }
    assert!((area - 3.0).abs() < 1e-6, "area {area}");
    assert!(m.notes.is_empty(), "{:?}", m.notes);
}

#[test]
fn obj_degenerate_polygon_is_a_fan_with_a_note() {
    let m = obj("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3 4\n");
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert!(m.notes.iter().any(|n| n.contains("one line") && n.contains("line 5")), "{:?}", m.notes);
}

#[test]
fn obj_errors_name_their_line_and_column() {
    let cases: &[(&str, usize, usize, &str)] = &[
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", 4, 7, "out of range: 3 positions"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", 4, 7, "count back"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", 4, 3, "start at 1"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/2 2 3\n", 4, 3, "texture coordinates"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//1 2//1 3//1\n", 4, 3, "0 normals"),
        ("v 0 0 0\n\nv 1 nan 0\n", 3, 5, "not a finite"),
        ("v 0 0 0\nv 1 inf 0\n", 2, 5, "not a finite"),
        ("v 0 0 0\nv 1 1e39 0\n", 2, 5, "not a finite"),
        ("vn 0 0 infinity\n", 1, 8, "not a finite"),
        ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3, 1, "at least 3 corners, this one has 2"),
        ("v 0 0 0\nv 1 0 0\nf\n", 3, 1, "has 0"),
        ("v 0 0.5.1 0\n", 1, 5, "expected a number, found `0.5.1`"),
        ("v 0 0\n", 1, 1, "takes 3 numbers"),
        ("v 0 0 0 0 0 0 0 0\n", 1, 1, "found 8 numbers"),
        ("vt\n", 1, 1, "`vt` takes 1 to 3"),
        ("vn 1 2\n", 1, 1, "`vn` takes 3"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/\n", 4, 7, "not a face corner"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3//\n", 4, 7, "not a face corner"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/1/1/1\n", 4, 7, "not a face corner"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", 4, 7, "not a face corner"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 /3\n", 4, 7, "not a face corner"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", 4, 7, "not a face corner"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9999999999\n", 4, 7, "out of range"),
        // Forward references are refused: faces use what comes before them.
        ("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", 1, 3, "0 positions are defined before"),
        // CRLF does not shift the line, a continuation names the line of the token.
        ("v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 \\\r\n 2 5\r\n", 5, 4, "out of range"),
        // Columns count characters, not bytes.
        ("# é\nv é 0 0\n", 2, 3, "found `é`"),
    ];
    for &(text, line, column, words) in cases {
        let e = obj_err(text);
        assert_eq!((e.line, e.column), (line, column), "{e}\n{text}");
        assert!(e.to_string().contains(words), "{e}\n{text}");
        assert!(e.to_string().starts_with(&format!("line {line}, column {column}: ")), "{e}");
    }
}

#[test]
fn obj_error_kinds_are_exposed() {
    let e = obj_err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    let expected = ObjProblem::IndexOutOfRange { token: "4".into(), index: 4, count: 3, what: "positions" };
    assert_eq!(e.problem, expected);
}

#[test]
fn obj_non_utf8_names_are_fine() {
    let mut bytes = b"g caf\xe9\nusemtl \xff\xfe\n".to_vec();
    bytes.extend_from_slice(CUBE_POSITIONS.as_bytes());
    bytes.extend_from_slice(b"f 1 2 3\n");
    let m = read_obj(&bytes).expect("read");
    assert_eq!(m.triangles.len(), 1);
}

#[test]
fn obj_empty_and_blank_files_are_empty_meshes() {
    for text in ["", "\n\n", "# nothing\n", "\\", "\\\n"] {
        let m = obj(text);
        assert!(m.positions.is_empty() && m.triangles.is_empty());
    }
}

// ---------------------------------------------------------------------------------
// PLY.
// ---------------------------------------------------------------------------------

/// A UV sphere: `rings` bands of `segments` quads (triangles at the poles), with
/// normals and texture coordinates; returned with its faces as polygons.
fn uv_sphere(rings: u32, segments: u32) -> (MeshData, Vec<Vec<u32>>) {
    let mut m = MeshData::default();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            let n = Vec3::new(theta.sin() * phi.cos(), theta.cos(), -theta.sin() * phi.sin());
            m.positions.push(n * 1.5);
            m.normals.push(n);
            m.uvs.push(Vec2::new(s as f32 / segments as f32, 1.0 - r as f32 / rings as f32));
        }
    }
    let row = segments + 1;
    let mut faces = Vec::new();
    for r in 0..rings {
        for s in 0..segments {
            let (a, b) = (r * row + s, (r + 1) * row + s);
            if r == 0 {
                faces.push(vec![a, b, b + 1]);
            } else if r == rings - 1 {
                faces.push(vec![a, b, a + 1]);
            } else {
                faces.push(vec![a, b, b + 1, a + 1]);
            }
        }
    }
    (m, faces)
}

#[test]
fn ply_sphere_reads_the_same_in_every_encoding() {
    let (sphere, faces) = uv_sphere(12, 16);
    let meshes: Vec<MeshData> = ENCODINGS.iter().map(|&e| ply(&mesh_ply(e, &sphere, &faces))).collect();
    assert_eq!(meshes[0], meshes[1]);
    assert_eq!(meshes[1], meshes[2]);
    let m = &meshes[0];
    assert_eq!(m.positions, sphere.positions);
    assert_eq!(m.normals, sphere.normals);
    assert_eq!(m.uvs, sphere.uvs);
    assert_eq!(m.triangles.len(), 2 * 16 * (12 - 2) + 2 * 16);
    assert!(m.notes.is_empty(), "{:?}", m.notes);
    // Outward everywhere; the area approaches the sphere's from below.
    let (area, outward) = area_and_outwardness(m, Vec3::ZERO);
    let full = 4.0 * std::f32::consts::PI * 1.5 * 1.5;
    assert!(area < full && area > 0.95 * full, "area {area} of {full}");
    assert!(outward > 0.0, "a triangle faces inwards ({outward})");
    // The OBJ reader agrees.
    let from_obj = obj(&mesh_obj(&sphere, &faces, Corners::Positive));
    assert_eq!(meaning(&from_obj), meaning(m));
}

#[test]
fn ply_extra_properties_and_elements_are_skipped() {
    let (sphere, faces) = uv_sphere(4, 6);
    let mut vertex = vertex_element(&sphere, ("u", "v"));
    // Extra properties of several types before, between and after the used ones.
    vertex.props.insert(0, Prop::Scalar("confidence", "double"));
    vertex.props.insert(4, Prop::List("neighbours", "ushort", "int"));
    vertex.props.push(Prop::Scalar("red", "uchar"));
    for (i, row) in vertex.rows.iter_mut().enumerate() {
        row.insert(0, Val::N(0.25 * i as f64));
        row.insert(4, Val::L((0..(i % 4)).map(|k| k as f64).collect()));
        row.push(Val::N((i % 256) as f64));
    }
    let mut face = face_element(&faces);
    face.props.insert(0, Prop::Scalar("flags", "short"));
    face.props.push(Prop::List("texcoord", "uchar", "float"));
    for row in &mut face.rows {
        row.insert(0, Val::N(-3.0));
        row.push(Val::L(vec![0.5; 6]));
    }
    let edge = Elem {
        name: "edge",
        props: vec![Prop::Scalar("vertex1", "int"), Prop::Scalar("vertex2", "int")],
        rows: vec![vec![Val::N(0.0), Val::N(1.0)]; 5],
    };
    let material = Elem {
        name: "material",
        props: vec![Prop::List("name", "uint", "uchar"), Prop::Scalar("shine", "float")],
        rows: vec![vec![Val::L(b"red".iter().map(|&b| f64::from(b)).collect()), Val::N(0.5)]; 2],
    };
    let plain: MeshData = ply(&mesh_ply(Enc::Le, &sphere, &faces));
    for enc in ENCODINGS {
        let file = ply_file(enc, &[edge.clone(), vertex.clone(), material.clone(), face.clone()]);
        let m = ply(&file);
        assert_eq!(
            (&m.positions, &m.normals, &m.uvs, &m.triangles),
            (&plain.positions, &plain.normals, &plain.uvs, &plain.triangles)
        );
        let notes = m.notes.join("\n");
        for word in
            ["`edge` (5 of them", "`material` (2 of them", "`confidence`, `neighbours` and `red`", "`flags`"]
        {
            assert!(notes.contains(word), "{enc:?}: no {word} in\n{notes}");
        }
    }
}

#[test]
fn ply_texture_coordinate_names() {
    let (sphere, faces) = uv_sphere(3, 4);
    for names in [("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t")] {
        for enc in ENCODINGS {
            let m = ply(&ply_file(enc, &[vertex_element(&sphere, names), face_element(&faces)]));
            assert_eq!(m.uvs, sphere.uvs, "{names:?} {enc:?}");
        }
    }
    // A lone `u` is no texture coordinate.
    let mut vertex = vertex_element(&sphere, ("u", "v"));
    vertex.props.truncate(7);
    for row in &mut vertex.rows {
        row.truncate(7);
    }
    let m = ply(&ply_file(Enc::Ascii, &[vertex, face_element(&faces)]));
    assert!(m.uvs.is_empty());
    assert!(m.notes.iter().any(|n| n.contains("`u`")), "{:?}", m.notes);
}

#[test]
fn ply_every_type_reads() {
    let types = ["char", "uchar", "short", "ushort", "int", "uint", "float", "double"];
    let sized = ["int8", "uint8", "int16", "uint16", "int32", "uint32", "float32", "float64"];
    let positions = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 2.0, 1.0], [0.0, 2.0, 1.0]];
    for names in [types, sized] {
        for &ty in &names {
            for (count, index) in [("uchar", ty), (ty, "uint")] {
                // Float counts and indices are refused; those cases are tested apart.
                let float = ty.starts_with("float") || ty == "double";
                if float && (count == ty || index == ty) {
                    continue;
                }
                let vertex = Elem {
                    name: "vertex",
                    props: vec![Prop::Scalar("x", ty), Prop::Scalar("y", ty), Prop::Scalar("z", ty)],
                    rows: positions.iter().map(|p| p.iter().map(|&c| Val::N(c)).collect()).collect(),
                };
                let face = Elem {
                    name: "face",
                    props: vec![Prop::List("vertex_index", count, index)],
                    rows: vec![vec![Val::L(vec![0.0, 1.0, 2.0, 3.0])]],
                };
                for enc in ENCODINGS {
                    let m = ply(&ply_file(enc, &[vertex.clone(), face.clone()]));
                    let expect: Vec<Vec3> =
                        positions.iter().map(|p| Vec3::from(p.map(|c| c as f32))).collect();
                    assert_eq!(m.positions, expect, "{ty} {enc:?}");
                    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]], "{ty} {count} {index} {enc:?}");
                }
            }
        }
    }
}

#[test]
fn ply_faces_before_vertices_read_the_same() {
    let (sphere, faces) = uv_sphere(5, 7);
    for enc in ENCODINGS {
        let usual = ply(&mesh_ply(enc, &sphere, &faces));
        let swapped = ply(&ply_file(enc, &[face_element(&faces), vertex_element(&sphere, ("u", "v"))]));
        assert_eq!(usual, swapped, "{enc:?}");
    }
}

#[test]
fn ply_crlf_header_and_point_clouds() {
    let (sphere, faces) = uv_sphere(3, 4);
    let file = mesh_ply(Enc::Le, &sphere, &faces);
    let end = file.windows(11).position(|w| w == b"end_header\n").expect("header") + 11;
    let header = String::from_utf8_lossy(&file[..end]).replace('\n', "\r\n");
    let mut crlf = header.into_bytes();
    crlf.extend_from_slice(&file[end..]);
    assert_eq!(ply(&crlf).triangles, ply(&file).triangles);
    let cloud = ply(&ply_file(Enc::Ascii, &[vertex_element(&sphere, ("u", "v"))]));
    assert!(cloud.triangles.is_empty());
    assert!(cloud.notes.iter().any(|n| n.contains("no `face` element")), "{:?}", cloud.notes);
}

/// A small valid file to break: 4 vertices, two faces (a triangle and a quad).
fn small(enc: Enc) -> Vec<u8> {
    let mesh = MeshData {
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
        ..MeshData::default()
    };
    mesh_ply(enc, &mesh, &[vec![0, 1, 2], vec![0, 1, 2, 3]])
}

fn data_error(e: &PlyError) -> (&str, u64, &PlyProblem) {
    match e {
        PlyError::Data { element, number, problem, .. } => (element.as_str(), *number, problem),
        PlyError::Header { .. } => panic!("a header error: {e}"),
    }
}

#[test]
fn ply_truncated_files_say_which_element_ran_out() {
    for enc in [Enc::Le, Enc::Be] {
        let file = small(enc);
        let data = file.windows(11).position(|w| w == b"end_header\n").expect("header") + 11;
        // Every cut inside the data: vertices are 12 bytes, faces 13 and 17.
        for cut in data..file.len() {
            let e = ply_err(&file[..cut]);
            let (element, number, problem) = data_error(&e);
            let at = cut - data;
            let expected = if at < 48 {
                ("vertex", at as u64 / 12)
            } else if at < 48 + 13 {
                ("face", 0)
            } else {
                ("face", 1)
            };
            assert_eq!((element, number), expected, "cut at {at}: {e}");
            assert!(matches!(problem, PlyProblem::Truncated { .. }), "{e}");
            assert!(e.to_string().contains("the file ends inside this element"), "{e}");
        }
        // Every cut inside the header (a last line `end_header` without its line end
        // still ends it).
        for cut in 0..data - 1 {
            assert!(matches!(ply_err(&file[..cut]), PlyError::Header { .. }), "cut at {cut}");
        }
    }
    let file = small(Enc::Ascii);
    let text = String::from_utf8_lossy(&file).into_owned();
    let cut = text.rfind(" 3").expect("last index");
    let e = ply_err(&file[..cut]);
    assert_eq!(
        e.to_string(),
        "face 1 (line 16): the file ends inside this element, and the header declares 2: the data is cut short, \
         or the count is wrong"
    );
}

#[test]
fn ply_data_errors_name_the_element_and_number() {
    let le = |vertex_rows: Vec<Vec<Val>>, face_rows: Vec<Vec<Val>>, enc: Enc| {
        let vertex = Elem {
            name: "vertex",
            props: vec![Prop::Scalar("x", "double"), Prop::Scalar("y", "float"), Prop::Scalar("z", "float")],
            rows: vertex_rows,
        };
        let face =
            Elem { name: "face", props: vec![Prop::List("vertex_indices", "uchar", "int")], rows: face_rows };
        ply_file(enc, &[vertex, face])
    };
    let v = |x: f64, y: f64| vec![Val::N(x), Val::N(y), Val::N(0.0)];
    let verts = || vec![v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0), v(1.0, 1.0)];
    let f = |ix: &[f64]| vec![Val::L(ix.to_vec())];
    for enc in ENCODINGS {
        let e = ply_err(&le(verts(), vec![f(&[0.0, 1.0, 2.0]), f(&[0.0, 1.0, 4.0])], enc));
        assert_eq!(
            data_error(&e),
            ("face", 1, &PlyProblem::IndexOutOfRange { index: 4, vertices: 4 }),
            "{enc:?}"
        );
        let line = if enc == Enc::Ascii { " (line 16)" } else { "" };
        assert_eq!(e.to_string(), format!("face 1{line}: index 4 is out of range (the file has 4 vertices)"));
        let e = ply_err(&le(verts(), vec![f(&[0.0, -1.0, 2.0])], enc));
        assert_eq!(data_error(&e), ("face", 0, &PlyProblem::NegativeIndex { index: -1 }), "{enc:?}");
        let e = ply_err(&le(verts(), vec![f(&[0.0, 1.0, 2.0]), f(&[0.0, 1.0])], enc));
        assert_eq!(data_error(&e), ("face", 1, &PlyProblem::TooFewCorners { corners: 2 }), "{enc:?}");
        let mut bad = verts();
        bad[2] = v(0.0, f64::NAN);
        let e = ply_err(&le(bad, vec![f(&[0.0, 1.0, 2.0])], enc));
        let (element, number, problem) = data_error(&e);
        assert_eq!((element, number), ("vertex", 2), "{enc:?}");
        assert!(
            matches!(problem, PlyProblem::NotFinite { property, value } if property == "y" && value.is_nan())
        );
        // A double that a 32-bit float cannot hold.
        let mut bad = verts();
        bad[3] = v(1e300, 0.0);
        let e = ply_err(&le(bad, vec![f(&[0.0, 1.0, 2.0])], enc));
        assert!(e.to_string().starts_with("vertex 3"), "{e}");
        assert!(e.to_string().contains("`x` is 1000000"), "{e}");
        let mut bad = verts();
        bad[0] = v(f64::NEG_INFINITY, 0.0);
        let e = ply_err(&le(bad, vec![f(&[0.0, 1.0, 2.0])], enc));
        assert!(e.to_string().contains("`x` is -inf"), "{e}");
    }
    // ASCII values that are not of their type.
    let file = String::from_utf8_lossy(&small(Enc::Ascii)).replace("\n1 1 0\n", "\n1 one 0\n");
    let e = ply_err(file.as_bytes());
    assert_eq!(e.to_string(), "vertex 2 (line 13): `one` is not a valid float for property `y`");
    let file = String::from_utf8_lossy(&small(Enc::Ascii)).replace("\n3 0 1 2\n", "\n3 0 1 2.5\n");
    let e = ply_err(file.as_bytes());
    assert!(e.to_string().starts_with("face 0 (line 15): `2.5` is not a valid int"), "{e}");
    let file = String::from_utf8_lossy(&small(Enc::Ascii)).replace("\n3 0 1 2\n", "\n-3 0 1 2\n");
    assert!(matches!(data_error(&ply_err(file.as_bytes())).2, PlyProblem::BadValue { .. }));
}

#[test]
fn ply_header_errors_name_the_line() {
    let good = String::from_utf8_lossy(&small(Enc::Ascii)).into_owned();
    let cases: &[(&str, &str, usize, &str)] = &[
        ("ply\n", "plyx\n", 1, "not a PLY file"),
        ("format ascii 1.0", "format ascii 1.1", 2, "unknown format `ascii 1.1`"),
        (
            "format ascii 1.0",
            "format binary_middle_endian 1.0",
            2,
            "unknown format `binary_middle_endian 1.0`",
        ),
        ("format ascii 1.0\n", "", 9, "exactly one `format` line"),
        ("format ascii 1.0\n", "format ascii 1.0\nformat ascii 1.0\n", 11, "found 2"),
        ("property float y", "property flaot y", 6, "unknown property type `flaot`"),
        ("property float y", "property float", 6, "expected `property TYPE NAME`"),
        ("property float y", "property list y", 6, "expected `property TYPE NAME`"),
        ("property float y", "property float y z", 6, "expected `property TYPE NAME`"),
        (
            "property list uchar int vertex_indices",
            "property list float int vertex_indices",
            9,
            "must be integers",
        ),
        (
            "property list uchar int vertex_indices",
            "property list uchar float vertex_indices",
            9,
            "list of integers",
        ),
        ("property list uchar int vertex_indices", "property int vertex_indices", 9, "list of integers"),
        (
            "property list uchar int vertex_indices",
            "property list uchar int corners",
            8,
            "no `vertex_indices`",
        ),
        ("property float x\n", "", 4, "no `x` property"),
        ("property float x\n", "property list uchar float x\n", 4, "`x` is a list"),
        ("element vertex 4", "element vertex four", 4, "count `four`"),
        ("element vertex 4", "element vertex -4", 4, "count `-4`"),
        ("element vertex 4", "element vertex 99999999999999999999999", 4, "count"),
        ("element vertex 4", "element vertex", 4, "expected `element NAME COUNT`"),
        ("element vertex 4", "elemnt vertex 4", 4, "unknown header line `elemnt vertex 4`"),
        ("element vertex 4\n", "", 4, "before any `element`"),
        ("element face 2", "element vertex 2", 8, "a second `vertex` element"),
        ("element vertex 4", "element vertex 4294967296", 4, "more than 32-bit indices"),
        // Without `end_header`, the data is read as header lines.
        ("end_header\n", "", 10, "unknown header line `0 0 0`"),
    ];
    for &(from, to, line, words) in cases {
        assert!(good.contains(from), "{from}");
        let file = good.replacen(from, to, 1);
        let e = ply_err(file.as_bytes());
        let PlyError::Header { line: got, .. } = e else { panic!("not a header error: {e}") };
        assert_eq!(got, line, "{e}\n{file}");
        assert!(e.to_string().contains(words), "{e}\n{file}");
        assert!(e.to_string().starts_with(&format!("header line {line}: ")), "{e}");
    }
}

#[test]
fn ply_header_without_end_is_refused() {
    let file = small(Enc::Le);
    let end = file.windows(11).position(|w| w == b"end_header\n").expect("header");
    let e = ply_err(&file[..end]);
    assert_eq!(
        e.to_string(),
        "header line 9: the header has no `end_header` line: the file ends after 9 lines of header"
    );
    assert!(matches!(ply_err(b""), PlyError::Header { line: 1, problem: HeaderProblem::NotPly }));
}

#[test]
fn ply_huge_counts_in_tiny_files_are_refused_before_allocating() {
    for format in ["binary_little_endian", "binary_big_endian", "ascii"] {
        for data in [&b""[..], b"1 2 3 ", &[0; 12]] {
            if format == "ascii" && data.first() == Some(&0) {
                continue;
            }
            let mut file = format!(
                "ply\nformat {format} 1.0\nelement vertex 4294967295\nproperty float x\nproperty float y\n\
                 property float z\nelement face 18446744073709551615\nproperty list uint uint vertex_indices\n\
                 end_header\n"
            )
            .into_bytes();
            file.extend_from_slice(data);
            let e = ply_err(&file);
            let (element, number, problem) = data_error(&e);
            assert_eq!(element, "vertex");
            assert!(number <= 1, "{e}");
            assert_eq!(problem, &PlyProblem::Truncated { count: 4294967295 });
            assert!(e.to_string().contains("the count is wrong"), "{e}");
        }
    }
    // A list that claims four billion items in a few bytes.
    let mut file =
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                     property float z\nelement face 1\nproperty list uint uint vertex_indices\nend_header\n"
            .to_vec();
    file.extend_from_slice(&[0; 36]);
    file.extend_from_slice(&u32::MAX.to_le_bytes());
    file.extend_from_slice(&[0; 12]);
    let e = ply_err(&file);
    assert!(matches!(data_error(&e), ("face", 0, PlyProblem::Truncated { count: 1 })), "{e}");
    // Elements with no properties take no bytes, however many.
    let file = "ply\nformat ascii 1.0\nelement nothing 18446744073709551615\nend_header\n";
    assert!(ply(file.as_bytes()).positions.is_empty());
}

// ---------------------------------------------------------------------------------
// Property test: random meshes through every writer.
// ---------------------------------------------------------------------------------

/// SplitMix64: a seeded generator, enough for test data.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    fn float(&mut self) -> f32 {
        // Values with short and long decimal forms, and a few exact ones.
        match self.below(4) {
            0 => self.below(9) as f32 - 4.0,
            _ => (self.next() >> 40) as f32 / (1u64 << 24) as f32 * 20.0 - 10.0,
        }
    }
}

#[test]
fn random_meshes_read_back_alike_from_obj_and_ply() {
    let mut rng = Rng(0x5eed);
    for round in 0..300 {
        let n = 3 + rng.below(30) as usize;
        let mut mesh = MeshData::default();
        for _ in 0..n {
            mesh.positions.push(Vec3::new(rng.float(), rng.float(), rng.float()));
        }
        if rng.below(2) == 0 {
            mesh.normals = (0..n).map(|_| Vec3::new(rng.float(), rng.float(), rng.float())).collect();
        }
        if rng.below(2) == 0 {
            mesh.uvs = (0..n).map(|_| Vec2::new(rng.float(), rng.float())).collect();
        }
        let faces: Vec<Vec<u32>> = (0..1 + rng.below(20))
            .map(|_| {
                // Mostly triangles and quads; now and then a larger polygon, which is
                // rarely planar or convex here: the split must still agree.
                let corners = match rng.below(10) {
                    0..=4 => 3,
                    5..=7 => 4,
                    _ => 5 + rng.below(6),
                };
                (0..corners).map(|_| rng.below(n as u64) as u32).collect()
            })
            .collect();
        let plys: Vec<MeshData> = ENCODINGS.iter().map(|&e| ply(&mesh_ply(e, &mesh, &faces))).collect();
        assert_eq!(plys[0], plys[1], "round {round}");
        assert_eq!(plys[1], plys[2], "round {round}");
        assert_eq!(plys[0].positions, mesh.positions, "round {round}");
        assert_eq!(plys[0].normals, mesh.normals, "round {round}");
        assert_eq!(plys[0].uvs, mesh.uvs, "round {round}");
        let expected_triangles: usize = faces.iter().map(|f| f.len() - 2).sum();
        assert_eq!(plys[0].triangles.len(), expected_triangles, "round {round}");
        for corners in [Corners::Positive, Corners::Negative] {
            let from_obj = obj(&mesh_obj(&mesh, &faces, corners));
            assert_eq!(meaning(&from_obj), meaning(&plys[0]), "round {round} {corners:?}");
            if mesh.normals.is_empty() && mesh.uvs.is_empty() {
                // Positions only: the same vertices, in the same order.
                assert_eq!(from_obj.positions, plys[0].positions, "round {round}");
                assert_eq!(from_obj.triangles, plys[0].triangles, "round {round}");
            }
        }
    }
}

#[test]
fn no_prefix_or_single_byte_change_panics() {
    // Every prefix of a few files, and every one-byte change of them, must read or be
    // refused: never panic. (The fuzz targets go much further.)
    let (sphere, faces) = uv_sphere(2, 3);
    let mut files: Vec<Vec<u8>> = ENCODINGS.iter().map(|&e| mesh_ply(e, &sphere, &faces)).collect();
    files.push(mesh_obj(&sphere, &faces, Corners::Negative).into_bytes());
    for file in &files {
        for cut in 0..file.len() {
            let _ = read_ply(&file[..cut]);
            let _ = read_obj(&file[..cut]);
        }
        let mut changed = file.clone();
        for i in 0..file.len() {
            for b in [0u8, b'\n', b'9', b'-', 0xff] {
                let keep = changed[i];
                changed[i] = b;
                if let Ok(m) = read_ply(&changed) {
                    check_invariants(&m);
                }
                if let Ok(m) = read_obj(&changed) {
                    check_invariants(&m);
                }
                changed[i] = keep;
            }
        }
    }
}

#[test]
fn load_picks_the_reader_by_extension() {
    let dir = std::env::temp_dir().join(format!("rayfile-mesh-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (sphere, faces) = uv_sphere(3, 4);
    let ply_path = dir.join("sphere.PLY");
    let obj_path = dir.join("sphere.Obj");
    std::fs::write(&ply_path, mesh_ply(Enc::Le, &sphere, &faces)).expect("write");
    std::fs::write(&obj_path, mesh_obj(&sphere, &faces, Corners::Positive)).expect("write");
    let a = load(&ply_path).expect("ply");
    let b = load(&obj_path).expect("obj");
    assert_eq!(meaning(&a), meaning(&b));
    let e = load(&dir.join("sphere.stl")).expect_err("unknown extension");
    assert!(matches!(e, MeshError::UnknownFormat { .. }), "{e}");
    assert!(e.to_string().contains("sphere.stl: unknown mesh format"), "{e}");
    let e = load(&dir.join("missing.obj")).expect_err("missing");
    assert!(matches!(e, MeshError::Io { .. }) && e.to_string().contains("cannot read the mesh file"), "{e}");
    std::fs::write(&obj_path, "v 0 0\n").expect("write");
    let e = load(&obj_path).expect_err("bad obj");
    assert!(e.to_string().ends_with("sphere.Obj: line 1, column 1: `v` takes 3 numbers (x y z), then optionally w, then optionally r g b, found 2 numbers"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fuzz_seeds_are_valid_files() {
    // The fuzz targets start from these; a seed that no longer reads would leave the
    // fuzzer exploring error paths only.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let mut seen = 0;
    for kind in ["obj", "ply"] {
        let Ok(dir) = std::fs::read_dir(root.join(kind)) else { continue };
        for entry in dir.flatten() {
            let path = entry.path();
            if !path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("seed-")) {
                continue;
            }
            let m = load(&path).unwrap_or_else(|e| panic!("{e}"));
            check_invariants(&m);
            assert!(!m.triangles.is_empty(), "{}", path.display());
            seen += 1;
        }
    }
    assert!(seen >= 8, "found {seen} seeds");
}

/// A 4 x 3 grid of vertices in the plane z = 0 (vertex y * 4 + x at (x, y)), and the
/// tristrips element of the given lists.
fn grid_with_strips(lists: &[Vec<f64>], count: &'static str, item: &'static str) -> (MeshData, Elem) {
    let positions = (0..12).map(|i| Vec3::new((i % 4) as f32, (i / 4) as f32, 0.0)).collect();
    let grid = MeshData { positions, ..Default::default() };
    let strips = Elem {
        name: "tristrips",
        props: vec![Prop::List("vertex_indices", count, item)],
        rows: lists.iter().map(|l| vec![Val::L(l.clone())]).collect(),
    };
    (grid, strips)
}

#[test]
fn ply_tristrips_read_as_the_same_triangles_written_as_faces() {
    // The two rows of quads as two strips, separated by -1; then the same strips joined
    // by repeated corners (the degenerate triangles between them are skipped, and the
    // second strip keeps its turn: two repeats keep the count even).
    let rows = [[4.0, 0.0, 5.0, 1.0, 6.0, 2.0, 7.0, 3.0], [8.0, 4.0, 9.0, 5.0, 10.0, 6.0, 11.0, 7.0]];
    let restarted: Vec<f64> = [&rows[0][..], &[-1.0], &rows[1][..]].concat();
    let joined: Vec<f64> = [&rows[0][..], &[3.0, 8.0], &rows[1][..]].concat();
    let mut faces: Vec<Vec<u32>> = Vec::new();
    for row in rows {
        let ix: Vec<u32> = row.iter().map(|&v| v as u32).collect();
        for k in 0..ix.len() - 2 {
            let (a, b, c) = (ix[k], ix[k + 1], ix[k + 2]);
            faces.push(if k % 2 == 0 { vec![a, b, c] } else { vec![b, a, c] });
        }
    }
    let twice: Vec<Vec<u32>> = faces.iter().chain(&faces).cloned().collect();
    for enc in ENCODINGS {
        for (count, item) in [("int", "int"), ("uchar", "int"), ("uint", "short")] {
            let (grid, strips) = grid_with_strips(&[restarted.clone(), joined.clone()], count, item);
            let m = ply(&ply_file(enc, &[vertex_element(&grid, ("u", "v")), strips.clone()]));
            let as_faces = ply(&mesh_ply(enc, &grid, &twice));
            assert_eq!(m.triangles, as_faces.triangles, "{enc:?} {count} {item}");
            assert_eq!(m.triangles.len(), 24);
            // Every triangle keeps the first one's winding: all face +z.
            for t in &m.triangles {
                let p = t.map(|i| m.positions[i as usize]);
                assert!((p[1] - p[0]).cross(p[2] - p[0]).z > 0.0, "{t:?} is turned over ({enc:?})");
            }
            // Strips before the vertices read the same.
            let swapped = ply(&ply_file(enc, &[strips, vertex_element(&grid, ("u", "v"))]));
            assert_eq!(swapped.triangles, m.triangles);
        }
    }
}

#[test]
fn ply_tristrips_errors_name_the_element() {
    for enc in ENCODINGS {
        let (grid, strips) = grid_with_strips(&[vec![0.0, 1.0, 4.0, -1.0, 5.0, 12.0, 6.0]], "int", "int");
        let e = ply_err(&ply_file(enc, &[vertex_element(&grid, ("u", "v")), strips]));
        assert_eq!(
            data_error(&e),
            ("tristrips", 0, &PlyProblem::IndexOutOfRange { index: 12, vertices: 12 }),
            "{enc:?}"
        );
        let (grid, strips) = grid_with_strips(&[vec![0.0, 1.0, -2.0]], "int", "int");
        let e = ply_err(&ply_file(enc, &[vertex_element(&grid, ("u", "v")), strips]));
        assert_eq!(data_error(&e), ("tristrips", 0, &PlyProblem::NegativeIndex { index: -2 }), "{enc:?}");
        // A strip cut short by the end of the file.
        let (grid, strips) = grid_with_strips(&[vec![4.0, 0.0, 5.0, 1.0]], "int", "int");
        let file = ply_file(enc, &[vertex_element(&grid, ("u", "v")), strips]);
        let e = ply_err(&file[..file.len() - 3]);
        assert!(matches!(data_error(&e), ("tristrips", 0, PlyProblem::Truncated { count: 1 })), "{e}");
    }
    let (grid, mut strips) = grid_with_strips(&[vec![4.0, 0.0, 5.0]], "int", "int");
    strips.props = vec![Prop::List("corners", "int", "int")];
    let e = ply_err(&ply_file(Enc::Ascii, &[vertex_element(&grid, ("u", "v")), strips.clone()]));
    assert!(e.to_string().contains("the `tristrips` element has no `vertex_indices`"), "{e}");
    strips.props = vec![Prop::List("vertex_indices", "int", "float")];
    let e = ply_err(&ply_file(Enc::Ascii, &[vertex_element(&grid, ("u", "v")), strips.clone()]));
    assert!(
        e.to_string().contains("the tristrips property `vertex_indices` must be a list of integers"),
        "{e}"
    );
    strips.props = vec![Prop::List("vertex_indices", "int", "int")];
    let e = ply_err(&ply_file(Enc::Ascii, &[vertex_element(&grid, ("u", "v")), strips.clone(), strips]));
    assert!(e.to_string().contains("a second `tristrips` element"), "{e}");
}
