//! Parser throughput on a large generated scene: 1,000,000 triangles over a grid of
//! about 500,000 vertices, written as text in memory and parsed once. Then the mesh
//! readers on the same grid: written in memory as binary PLY and as OBJ, read once
//! each from memory and once from a file (with [`rayfile::mesh::load`]).
//!
//! Run with `cargo bench --bench parse`. It prints the time, the throughput and the
//! peak memory each read added, relative to the size of its input. It is a
//! measurement, not a test: nothing fails when the machine is slow.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// Grid cells across and down: 1000 x 500 cells, two triangles each.
const CELLS_X: usize = 1000;
const CELLS_Y: usize = 500;

fn main() {
    let text = generate();
    let mb = text.len() as f64 / 1e6;
    // Forget the peak that building the text left behind, so that the high-water mark
    // measured below belongs to the parse alone (Linux >= 4.0; otherwise the figure
    // includes the generation's peak and says so).
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let before = vm_hwm_kib();

    let cpu_start = cpu_seconds();
    let start = Instant::now();
    let scene = rayfile::scene::parse(&text, Path::new("."));
    let seconds = start.elapsed().as_secs_f64();
    let cpu = cpu_start.zip(cpu_seconds()).map(|(a, b)| b - a);
    let after = vm_hwm_kib();

    let scene = match scene {
        Ok(s) => s,
        Err(errors) => {
            for e in errors.iter().take(5) {
                eprintln!("{}", e.render(Path::new("generated.ray"), &text));
            }
            std::process::exit(1);
        }
    };
    println!(
        "parse: {} vertices, {} shapes, {} warnings from {:.1} MB of text",
        scene.vertices.len(),
        scene.shapes.len(),
        scene.warnings.len(),
        mb
    );
    // On a shared machine the wall time includes waiting for a core; the time this
    // thread spent on one is the steadier figure.
    match cpu {
        Some(c) => println!(
            "parse: {seconds:.3} s, {:.0} MB/s ({c:.3} s on the CPU, {:.0} MB/s)",
            mb / seconds,
            mb / c
        ),
        None => println!("parse: {seconds:.3} s, {:.0} MB/s", mb / seconds),
    }
    match (before, after) {
        (Some(b), Some(a)) => {
            let added = a.saturating_sub(b) as f64 * 1024.0 / 1e6;
            println!(
                "parse: peak memory {:.1} MB before, {:.1} MB after: +{added:.1} MB, {:.2} x the text{}",
                b as f64 * 1024.0 / 1e6,
                a as f64 * 1024.0 / 1e6,
                added / mb,
                if reset { "" } else { " (peak not reset: includes generating the text)" }
            );
        }
        _ => println!("parse: peak memory unknown (no /proc/self/status)"),
    }
    drop(scene);

    // For profiling: how much of it is splitting the text into tokens.
    let start = Instant::now();
    let tokens = rayfile::scene::lexer::Lexer::new(&text).count();
    let lex = start.elapsed().as_secs_f64();
    println!("lexing alone: {lex:.3} s for {tokens} tokens ({:.1} ns a token)", lex * 1e9 / tokens as f64);
    drop(text);

    mesh_readers();
}

/// Times the mesh readers on the grid, as binary little-endian PLY (float x y z; faces
/// as a uchar count and int indices) and as OBJ, positions only and with `v/vt/vn`
/// corners.
fn mesh_readers() {
    let files = [
        ("binary PLY", "grid.ply", grid_ply()),
        ("OBJ", "grid.obj", grid_obj(false)),
        ("OBJ v/vt/vn", "grid.obj", grid_obj(true)),
    ];
    let dir = std::env::temp_dir().join(format!("rayfile-bench-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("mesh: cannot make a folder for the files: {e}");
    }
    for (what, name, bytes) in &files {
        let mb = bytes.len() as f64 / 1e6;
        let read = |bytes: &[u8]| {
            if name.ends_with(".ply") {
                rayfile::mesh::read_ply(bytes).map_err(|e| e.to_string())
            } else {
                rayfile::mesh::read_obj(bytes).map_err(|e| e.to_string())
            }
        };
        let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
        let before = vm_hwm_kib();
        let start = Instant::now();
        let mesh = read(bytes);
        let seconds = start.elapsed().as_secs_f64();
        let after = vm_hwm_kib();
        let mesh = match mesh {
            Ok(m) => m,
            Err(e) => {
                eprintln!("mesh: {what}: {e}");
                std::process::exit(1);
            }
        };
        let peak = match (before, after) {
            (Some(b), Some(a)) if reset => {
                let added = a.saturating_sub(b) as f64 * 1024.0 / 1e6;
                format!(", peak memory +{added:.0} MB ({:.2} x the file)", added / mb)
            }
            _ => String::new(),
        };
        println!(
            "mesh: {what}, {} triangles, {} vertices, {mb:.1} MB: {seconds:.3} s, {:.0} MB/s{peak}",
            mesh.triangles.len(),
            mesh.positions.len(),
            mb / seconds
        );
        drop(mesh);
        // From a file, through `load`: the reading included.
        let path = dir.join(name);
        if let Err(e) = std::fs::write(&path, bytes) {
            eprintln!("mesh: cannot write {}: {e}", path.display());
            continue;
        }
        let start = Instant::now();
        let loaded = rayfile::mesh::load(&path);
        let seconds = start.elapsed().as_secs_f64();
        match loaded {
            Ok(m) => {
                println!("mesh: {what}, {} triangles, load from a file: {seconds:.3} s", m.triangles.len())
            }
            Err(e) => eprintln!("mesh: {e}"),
        }
        let _ = std::fs::remove_file(&path);
    }
    let _ = std::fs::remove_dir(&dir);
}

/// The grid's vertex `(i, j)`: a gently bumpy sheet, as the scene above has it.
fn grid_vertex(i: usize, j: usize) -> [f32; 3] {
    let (u, v) = (i as f32 / CELLS_X as f32, j as f32 / CELLS_Y as f32);
    [u, v * 0.5, 0.01 * ((i * 7 + j * 13) % 17) as f32]
}

/// The grid's triangles, two per cell.
fn grid_triangles() -> impl Iterator<Item = [usize; 3]> {
    let row = CELLS_X + 1;
    (0..CELLS_Y).flat_map(move |j| {
        (0..CELLS_X).flat_map(move |i| {
            let a = j * row + i;
            [[a, a + 1, a + row + 1], [a, a + row + 1, a + row]]
        })
    })
}

fn grid_ply() -> Vec<u8> {
    let verts = (CELLS_X + 1) * (CELLS_Y + 1);
    let tris = 2 * CELLS_X * CELLS_Y;
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment generated grid: reader benchmark\nelement vertex {verts}\n\
         property float x\nproperty float y\nproperty float z\nelement face {tris}\n\
         property list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    out.reserve(verts * 12 + tris * 13);
    for j in 0..=CELLS_Y {
        for i in 0..=CELLS_X {
            for c in grid_vertex(i, j) {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    for t in grid_triangles() {
        out.push(3);
        for v in t {
            out.extend_from_slice(&(v as i32).to_le_bytes());
        }
    }
    out
}

/// The grid as OBJ; with `full`, each vertex also has a `vt` and a `vn` and corners
/// name all three, which the reader must unify.
fn grid_obj(full: bool) -> Vec<u8> {
    let verts = (CELLS_X + 1) * (CELLS_Y + 1);
    let mut s = String::with_capacity(verts * if full { 70 } else { 30 } + 2 * CELLS_X * CELLS_Y * 40);
    s.push_str("# generated grid: reader benchmark\no grid\n");
    for j in 0..=CELLS_Y {
        for i in 0..=CELLS_X {
            let [x, y, z] = grid_vertex(i, j);
            let _ = writeln!(s, "v {x:.5} {y:.5} {z:.3}");
            if full {
                let _ = writeln!(
                    s,
                    "vt {:.5} {:.5}\nvn 0 0 1",
                    i as f32 / CELLS_X as f32,
                    j as f32 / CELLS_Y as f32
                );
            }
        }
    }
    for [a, b, c] in grid_triangles() {
        let (a, b, c) = (a + 1, b + 1, c + 1);
        let _ = if full {
            writeln!(s, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")
        } else {
            writeln!(s, "f {a} {b} {c}")
        };
    }
    s.into_bytes()
}

/// The scene: settings, a camera, one material, the grid's vertices and triangles.
fn generate() -> String {
    let verts = (CELLS_X + 1) * (CELLS_Y + 1);
    let tris = 2 * CELLS_X * CELLS_Y;
    // Reserve about what the text needs, so building it does not peak at twice its size.
    let mut s = String::with_capacity(verts * 48 + tris * 40 + 4096);
    s.push_str("// generated grid: parser benchmark\n#resolution 640 480\n#SW 2\n#SH 2\n");
    s.push_str("#camera 0.5 0.25 2  0 0 -1  0 1 0  0.5\n");
    s.push_str("#material\n  0.8 0.8 0.8 0 0 0 0\n  0 0 0\n  0.8 0.8 0.8 0 0 0 0\n");
    s.push_str("  0 0 0 0 0 0 0\n  0 1 -1\n");
    for j in 0..=CELLS_Y {
        for i in 0..=CELLS_X {
            let (u, v) = (i as f64 / CELLS_X as f64, j as f64 / CELLS_Y as f64);
            let z = 0.01 * ((i * 7 + j * 13) % 17) as f64;
            // `write!` into a String cannot fail.
            let _ = writeln!(s, "#vertex {:.5} {:.5} {z:.3}  0 0 1  {u:.5} {v:.5}", u, v * 0.5);
        }
    }
    let row = CELLS_X + 1;
    for j in 0..CELLS_Y {
        for i in 0..CELLS_X {
            let a = j * row + i;
            let _ = writeln!(s, "#shape_triangle 0 {a} {} {} 0", a + 1, a + row + 1);
            let _ = writeln!(s, "#shape_triangle 0 {a} {} {} 0", a + row + 1, a + row);
        }
    }
    s
}

/// Time this thread has spent running, from the scheduler's statistics (Linux).
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns / 1e9)
}

/// The process's peak resident memory in KiB (VmHWM), if the system tells.
fn vm_hwm_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
