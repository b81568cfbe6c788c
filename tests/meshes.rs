//! Meshes from OBJ and PLY files (`#mesh`, `#meshlight`): the same images as the shapes
//! and triangles they stand for, in every file format, and clear errors for bad files.

mod common;

use common::*;
use glam::{Vec2, Vec3};
use rayfile::film::Image;
use rayfile::metrics::{block_rel_error, mean};
use rayfile::scene::IntegratorKind;
use rayfile::session::RenderOptions;
use std::fmt::Write as _;
use std::path::Path;

/// A UV sphere of `rings` x `segments` quads (split in two) about `c`, with outward
/// normals and texture coordinates: (positions, normals, uvs, triangles).
type Mesh = (Vec<Vec3>, Vec<Vec3>, Vec<Vec2>, Vec<[u32; 3]>);

fn uv_sphere(c: Vec3, r: f32, rings: u32, segments: u32) -> Mesh {
    let (mut p, mut n, mut uv, mut t) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=segments {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / segments as f32;
            let d = Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin());
            p.push(c + d * r);
            n.push(d);
            uv.push(Vec2::new(j as f32 / segments as f32, 1.0 - i as f32 / rings as f32));
        }
    }
    for i in 0..rings {
        for j in 0..segments {
            let a = i * (segments + 1) + j;
            let (b, cc, d) = (a + 1, a + segments + 1, a + segments + 2);
            t.push([a, b, cc]);
            t.push([b, d, cc]);
        }
    }
    (p, n, uv, t)
}

fn obj_text(m: &Mesh) -> String {
    let mut s = String::from("# a sphere\n");
    for v in &m.0 {
        let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
    }
    for v in &m.2 {
        let _ = writeln!(s, "vt {} {}", v.x, v.y);
    }
    for v in &m.1 {
        let _ = writeln!(s, "vn {} {} {}", v.x, v.y, v.z);
    }
    for t in &m.3 {
        let c = t.map(|i| i + 1);
        let _ = writeln!(s, "f {0}/{0}/{0} {1}/{1}/{1} {2}/{2}/{2}", c[0], c[1], c[2]);
    }
    s
}

fn ply_header(m: &Mesh, format: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment a sphere\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty float u\nproperty float v\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        m.0.len(),
        m.3.len()
    )
}

fn ply_ascii(m: &Mesh) -> Vec<u8> {
    let mut s = ply_header(m, "ascii");
    for k in 0..m.0.len() {
        let (p, n, uv) = (m.0[k], m.1[k], m.2[k]);
        let _ = writeln!(s, "{} {} {} {} {} {} {} {}", p.x, p.y, p.z, n.x, n.y, n.z, uv.x, uv.y);
    }
    for t in &m.3 {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    s.into_bytes()
}

fn ply_binary(m: &Mesh, big_endian: bool) -> Vec<u8> {
    let format = if big_endian { "binary_big_endian" } else { "binary_little_endian" };
    let mut b = ply_header(m, format).into_bytes();
    let f = |b: &mut Vec<u8>, x: f32| b.extend(if big_endian { x.to_be_bytes() } else { x.to_le_bytes() });
    for k in 0..m.0.len() {
        let (p, n, uv) = (m.0[k], m.1[k], m.2[k]);
        [p.x, p.y, p.z, n.x, n.y, n.z, uv.x, uv.y].into_iter().for_each(|x| f(&mut b, x));
    }
    for t in &m.3 {
        b.push(3);
        for &i in t {
            b.extend(if big_endian { (i as i32).to_be_bytes() } else { (i as i32).to_le_bytes() });
        }
    }
    b
}

fn small(samples_per_cell: u32) -> RenderOptions {
    RenderOptions {
        samples_per_cell: Some(samples_per_cell),
        resolution: Some((64, 48)),
        ..Default::default()
    }
}

/// The Cornell box with its two boxes taken out, and `extra` lines after it.
fn cornell_without_boxes(extra: &str) -> String {
    let text = std::fs::read_to_string(data("cornell.ray")).expect("read scene");
    let kept: String =
        text.lines().filter(|l| !l.starts_with("#shape_box")).map(|l| format!("{l}\n")).collect();
    format!("{kept}{extra}")
}

/// A cube of quads, corners at +-1, wound counterclockwise seen from outside.
const CUBE_OBJ: &str = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
                        f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 4 8 7 3\nf 1 5 8 4\nf 2 3 7 6\n";

/// The Cornell box's two boxes as OBJ cubes, scaled and moved to where the boxes are,
/// give the reference image as the boxes do.
#[test]
fn cubes_of_quads_render_the_boxes_they_replace() {
    let dir = temp_dir("mesh-cubes");
    let text = std::fs::read_to_string(data("cornell.ray")).expect("read scene");
    let mut extra = String::new();
    for (k, line) in text.lines().filter(|l| l.starts_with("#shape_box")).enumerate() {
        let v: Vec<f32> = line.split_whitespace().skip(2).map(|x| x.parse().expect("number")).collect();
        let (c, size) = (Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5]));
        let mut obj = String::new();
        for l in CUBE_OBJ.lines() {
            if let Some(rest) = l.strip_prefix("v ") {
                let p: Vec<f32> = rest.split_whitespace().map(|x| x.parse().expect("number")).collect();
                let q = Vec3::new(p[0], p[1], p[2]) * size * 0.5;
                let _ = writeln!(obj, "v {} {} {}", q.x, q.y, q.z);
            } else {
                let _ = writeln!(obj, "{l}");
            }
        }
        std::fs::write(dir.join(format!("box{k}.obj")), obj).expect("write mesh");
        // The boxes were the last shapes (12 and 13); the meshes take their numbers.
        let _ = writeln!(extra, "#mesh box{k}.obj 0 0\n#translate {} {} {} {}", 12 + k, c.x, c.y, c.z);
    }
    let loaded = load_text(&dir, &cornell_without_boxes(&extra));
    assert_eq!(loaded.file.scene.shapes.len(), 14);
    let img = render(&loaded, &samples(8));
    let r = reference("cornell.pfm");
    let (m, mr) = (mean(&img), mean(&r));
    let block = block_rel_error(&img, &r, 8, 1e-3);
    assert!((m / mr - 1.0).abs() < 0.02, "mean {m} against the reference's {mr}");
    assert!(block < 0.04, "8x8 block error {block}");
}

/// The same sphere as OBJ, ascii PLY and both binary PLYs is the same mesh, so the
/// same image, bit for bit; and with interpolated normals and texture coordinates.
#[test]
fn one_sphere_in_every_format_gives_one_image() {
    let dir = temp_dir("mesh-formats");
    let sphere = uv_sphere(Vec3::new(0.0, -0.5, 0.0), 0.45, 12, 24);
    let files: [(&str, Vec<u8>); 4] = [
        ("s.obj", obj_text(&sphere).into_bytes()),
        ("s-ascii.ply", ply_ascii(&sphere)),
        ("s-le.ply", ply_binary(&sphere, false)),
        ("s-be.ply", ply_binary(&sphere, true)),
    ];
    let mut images: Vec<(String, Image)> = Vec::new();
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).expect("write mesh");
        let loaded = load_text(&dir, &cornell_without_boxes(&format!("#mesh {name} 0 1\n")));
        images.push((name.to_string(), render(&loaded, &small(1))));
    }
    assert!(mean(&images[0].1) > 0.0);
    for (name, img) in &images[1..] {
        assert!(img.pixels == images[0].1.pixels, "{name} renders another image than s.obj");
    }
}

/// The textured floor of `textured.ray` as an OBJ quad with `vt` coordinates renders
/// the bits of the same quad written as `#vertex` lines.
#[test]
fn a_textured_obj_quad_matches_the_same_vertex_lines() {
    let dir = temp_dir("mesh-quad");
    std::fs::create_dir_all(dir.join("textures")).expect("dir");
    std::fs::copy(data("textures/grid.png"), dir.join("textures/grid.png")).expect("copy texture");
    let text = std::fs::read_to_string(data("textured.ray")).expect("read scene");
    let floor = "#shape_triangle 0 0 1 2 0\n#shape_triangle 0 0 2 3 0\n";
    assert!(text.contains(floor));
    let quad =
        "v -1 -1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 -1 -1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n";
    std::fs::write(dir.join("floor.obj"), quad).expect("write mesh");
    let with_mesh = text.replacen(floor, "#mesh floor.obj 0 0\n", 1);
    let a = render(&load_text(&dir, &text), &small(1));
    let b = render(&load_text(&dir, &with_mesh), &small(1));
    assert!(mean(&a) > 0.0);
    assert!(a.pixels == b.pixels, "the OBJ quad renders another image");
}

/// `rayfile import` writes a mesh as commands that render the bits of the `#mesh`
/// scene, with every integrator that keeps to shapes (the regular tracer).
#[test]
fn an_imported_model_renders_the_bits_of_the_mesh() {
    let dir = temp_dir("mesh-import");
    let sphere = uv_sphere(Vec3::new(0.2, -0.6, 0.1), 0.35, 9, 17);
    std::fs::write(dir.join("s.ply"), ply_binary(&sphere, false)).expect("write mesh");
    let base = cornell_without_boxes("");
    let vertices = base.lines().filter(|l| l.starts_with("#vertex")).count();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(["import", "s.ply", "-o", "s.ray", "--first-vertex", &vertices.to_string()])
        .current_dir(&dir)
        .output()
        .expect("run rayfile import");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let imported = std::fs::read_to_string(dir.join("s.ray")).expect("read import");
    assert_eq!(imported.lines().filter(|l| l.starts_with("#shape_triangle")).count(), sphere.3.len());
    let a = render(&load_text(&dir, &format!("{base}#mesh s.ply 0 1\n")), &small(1));
    let b = render(&load_text(&dir, &format!("{base}{imported}")), &small(1));
    assert!(a.pixels == b.pixels, "the imported triangles render another image");
}

/// A quad light as one `#meshlight` and as two `#shape_trianglelight`s lights the box
/// the same (light sampling picks a triangle by area within the mesh, by power among
/// the triangles: the same density).
#[test]
fn a_mesh_light_lights_as_its_triangles_do() {
    let dir = temp_dir("mesh-light");
    let text = std::fs::read_to_string(data("cornell.ray")).expect("read scene");
    let lights: Vec<&str> = text.lines().filter(|l| l.starts_with("#shape_trianglelight")).collect();
    assert_eq!(lights.len(), 2);
    // The light's four corners, from its two triangles' vertex numbers.
    let vertices: Vec<&str> = text.lines().filter(|l| l.starts_with("#vertex")).collect();
    let corner = |i: usize| vertices[i].split_whitespace().skip(1).take(3).collect::<Vec<_>>().join(" ");
    let ids: Vec<Vec<usize>> = lights
        .iter()
        .map(|l| l.split_whitespace().skip(2).take(3).map(|x| x.parse().expect("index")).collect())
        .collect();
    let mut obj = String::new();
    let mut corners = Vec::new();
    for t in &ids {
        for &v in t {
            if !corners.contains(&v) {
                corners.push(v);
                let _ = writeln!(obj, "v {}", corner(v));
            }
        }
    }
    for t in &ids {
        let f: Vec<String> = t
            .iter()
            .map(|v| (corners.iter().position(|c| c == v).expect("corner") + 1).to_string())
            .collect();
        let _ = writeln!(obj, "f {}", f.join(" "));
    }
    std::fs::write(dir.join("light.obj"), obj).expect("write mesh");
    let material = lights[0].split_whitespace().nth(1).expect("material");
    let mut with_mesh: String =
        text.lines().filter(|l| !l.starts_with("#shape_trianglelight")).map(|l| format!("{l}\n")).collect();
    with_mesh += &format!("#meshlight light.obj {material} 0\n");
    let opts = RenderOptions { samples_per_cell: Some(4), resolution: Some((64, 48)), ..Default::default() };
    for integrator in IntegratorKind::ALL {
        let o = RenderOptions { integrator: Some(integrator), ..opts.clone() };
        let a = mean(&render(&load_text(&dir, &text), &o));
        let b = mean(&render(&load_text(&dir, &with_mesh), &o));
        assert!((a / b - 1.0).abs() < 0.02, "{}: {a} with triangles, {b} with the mesh", integrator.name());
    }
}

/// Renders `scene` with the binary and returns its stderr, checking that it failed and
/// wrote no image.
fn refused(dir: &Path, scene: &str) -> String {
    std::fs::write(dir.join("scene.ray"), scene).expect("write scene");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(["render", "scene.ray", "-o", "out.png", "--quiet"])
        .current_dir(dir)
        .output()
        .expect("run rayfile");
    assert!(!out.status.success());
    assert!(!dir.join("out.png").exists(), "no image may be written");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A bad mesh file is an error that names the file, where in it (the line of an OBJ,
/// the element of a PLY) and the scene line of its `#mesh`; nothing is rendered.
#[test]
fn bad_mesh_files_are_refused_with_where_and_why() {
    let dir = temp_dir("mesh-bad");
    let base = cornell_without_boxes("");
    let line = base.lines().count() + 1;
    let sphere = uv_sphere(Vec3::ZERO, 0.3, 3, 5);
    let mut truncated = ply_binary(&sphere, false);
    truncated.truncate(truncated.len() - 7);
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("missing.obj", Vec::new(), "cannot read it"),
        ("range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n".to_vec(), "line 4"),
        ("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(), "line 2"),
        ("short.obj", b"v 0 0 0\nv 1 0 0\nf 1 2\n".to_vec(), "line 3"),
        ("cut.ply", truncated, "face"),
        ("odd.ply", b"ply\nformat binary_middle_endian 1.0\nend_header\n".to_vec(), "binary_middle_endian"),
        ("cube.stl", b"solid\n".to_vec(), "unknown mesh format"),
    ];
    for (name, bytes, what) in cases {
        if name != "missing.obj" {
            std::fs::write(dir.join(name), bytes).expect("write mesh");
        }
        let err = refused(&dir, &format!("{base}#mesh {name} 0 0\n"));
        let at = format!("scene.ray:{line}:7: error: cannot load mesh `{name}`");
        assert!(err.contains(&at), "{name}: {err}");
        assert!(err.contains(what), "{name}: `{what}` not in {err}");
    }
}

/// A mesh of about 100,000 triangles with normals and texture coordinates costs at most
/// 100 bytes per triangle, vertices, indices, area table and hierarchy included, as
/// `--stats` reports them (`geometry_bytes` over `triangles`).
#[test]
fn a_large_mesh_costs_at_most_100_bytes_per_triangle() {
    let dir = temp_dir("mesh-memory");
    let sphere = uv_sphere(Vec3::new(0.0, -0.5, 0.0), 0.45, 224, 224);
    std::fs::write(dir.join("big.ply"), ply_binary(&sphere, false)).expect("write mesh");
    let loaded = load_text(&dir, &cornell_without_boxes("#mesh big.ply 0 1\n"));
    let opts = RenderOptions { samples_per_cell: Some(1), resolution: Some((8, 6)), ..Default::default() };
    let stats = rayfile::session::render(&loaded, &opts).unwrap_or_else(|e| panic!("{e}")).1;
    let mesh = sphere.3.len() as u64;
    assert!(stats.triangles >= mesh && mesh > 100_000, "{} triangles", stats.triangles);
    let per = stats.geometry_bytes as f64 / stats.triangles as f64;
    assert!(per <= 100.0, "{per:.1} bytes per triangle");
    let json = stats.to_json(0.0);
    assert!(json.contains(&format!("\"bytes_per_triangle\": {per:.1}")), "{json}");
}
