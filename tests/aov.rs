//! The first-hit AOVs against closed forms (albedo of walls seen directly and in a
//! mirror, normals and distances of a sphere), the same for every integrator, and kept
//! exactly by checkpoints, parts and merges, in EXR layers and PFM files.

mod common;

use common::*;
use glam::{Vec2, Vec3};
use rayfile::aov::{Aov, AovSet};
use rayfile::camera::Camera;
use rayfile::film::{Channel, Image};
use rayfile::render::Accumulator;
use rayfile::scene::IntegratorKind;
use rayfile::session::{self, RenderOptions};
use rayfile::world::LoadedScene;
use std::path::Path;
use std::process::{Command, Output};

const ALL: &str = "albedo,normal,depth,spp";

fn aovs(list: &str) -> AovSet {
    list.parse().unwrap_or_else(|e| panic!("{e}"))
}

fn render_sums(loaded: &LoadedScene, opts: &RenderOptions) -> Accumulator {
    session::render_sums(loaded, opts).unwrap_or_else(|e| panic!("{e}")).acc
}

/// The channels of one AOV.
fn channels(acc: &Accumulator, aov: Aov) -> Vec<Channel> {
    acc.aov_channels().into_iter().find(|(a, _)| *a == aov).map(|(_, c)| c).expect("the AOV was asked for")
}

/// A material line: diffuse `d` and specular `s` with exponent `n` on both sides.
fn material(d: [f32; 3], s: f32, n: f32) -> String {
    let side = format!("{} {} {} {s} {s} {s} {n}", d[0], d[1], d[2]);
    format!("#material {side}  0 0 0  {side}  0 0 0 0 0 0 0  0 1 -1\n")
}

/// A square of half-size `h` in the plane z = `z`, its normal toward +z if `up`,
/// spanning x from `x0` to `x1`; vertices numbered from `first`.
fn quad(m: u32, z: f32, x0: f32, x1: f32, h: f32, up: bool, first: u32) -> String {
    let nz = if up { 1 } else { -1 };
    let mut s = String::new();
    for (x, y) in [(x0, -h), (x1, -h), (x1, h), (x0, h)] {
        s += &format!("#vertex {x} {y} {z} 0 0 {nz} 0 0\n");
    }
    let [a, b, c, d] = [first, first + 1, first + 2, first + 3];
    if up {
        s += &format!("#shape_triangle {m} {a} {b} {c} 0\n#shape_triangle {m} {a} {c} {d} 0\n");
    } else {
        s += &format!("#shape_triangle {m} {a} {c} {b} 0\n#shape_triangle {m} {a} {d} {c} 0\n");
    }
    s
}

/// The camera looks down -z from z = 3 at a diffuse wall (left half of the view) and a
/// mirror (right half) in the plane z = -1; behind the camera, at z = 5, a second wall
/// faces the mirror. A pixel on the wall has the wall's albedo; one on the mirror has the
/// mirror's reflectance times the wall behind the camera's.
#[test]
fn albedo_is_the_diffuse_colour_and_follows_mirrors() {
    let dir = temp_dir("aov-albedo");
    let (front, back, mirror) = ([0.3, 0.5, 0.7], [0.6, 0.4, 0.2], 0.9f32);
    let mut text = String::from("#resolution 32 16\n#SW 2\n#SH 2\n#N 2\n#camera 0 0 3  0 0 -1  0 1 0  0.3\n");
    text += &material(front, 0.0, 1.0);
    text += &material(back, 0.0, 1.0);
    text += &material([0.0; 3], mirror, 100000.0);
    text += "#material 0 0 0 0 0 0 0  5 5 5  0 0 0 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n";
    text += &quad(0, -1.0, -20.0, 0.0, 20.0, true, 0);
    text += &quad(2, -1.0, 0.0, 20.0, 20.0, true, 4);
    text += &quad(1, 5.0, -40.0, 40.0, 40.0, false, 8);
    text += "#shape_spherelight 3 -3 0 2 0.2\n";
    let loaded = load_text(&dir, &text);
    let acc = render_sums(&loaded, &RenderOptions { aovs: aovs("albedo"), ..Default::default() });
    let albedo = channels(&acc, Aov::Albedo);
    let names: Vec<&str> = albedo.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["albedo.R", "albedo.G", "albedo.B"]);
    let (mut on_wall, mut in_mirror) = (0, 0);
    for y in 0..16 {
        for x in (0..32).filter(|x| !(15..=16).contains(x)) {
            let i = y * 32 + x;
            let expected = if x < 16 { front } else { back.map(|c| c * mirror) };
            for c in 0..3 {
                let v = albedo[c].values[i];
                assert!(
                    (v - expected[c]).abs() < 1e-6,
                    "pixel ({x}, {y}) channel {c}: {v} vs {}",
                    expected[c]
                );
            }
            if x < 16 { on_wall += 1 } else { in_mirror += 1 }
        }
    }
    assert_eq!((on_wall, in_mirror), (240, 240));
}

/// The Cornell box's light has no diffuse colour: where the camera sees it, the albedo
/// is zero, not the one that a ray that goes on unchanged would carry.
#[test]
fn an_emitter_has_no_albedo() {
    let loaded = load("cornell.ray");
    let (w, h) = (80u32, 60u32);
    let opts = RenderOptions {
        resolution: Some((w, h)),
        samples_per_cell: Some(1),
        aovs: aovs("albedo"),
        ..Default::default()
    };
    let acc = render_sums(&loaded, &opts);
    let albedo = channels(&acc, Aov::Albedo);
    let cam = Camera::new(&loaded.file.scene.camera, None, w, h);
    // Pixels whose every corner sees the light's rectangle on the ceiling (y = 0.99).
    let on_light = |x: u32, y: u32| {
        [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)].iter().all(|(dx, dy)| {
            let ray = cam.generate_ray(Vec2::new(x as f32 + dx, y as f32 + dy), Vec2::ZERO);
            let t = (0.99 - ray.o.y) / ray.d.y;
            let p = ray.o + t * ray.d;
            t > 0.0 && p.x.abs() < 0.25 && p.z.abs() < 0.2
        })
    };
    let lit: Vec<usize> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| on_light(x, y))
        .map(|(x, y)| (y * w + x) as usize)
        .collect();
    assert!(lit.len() >= 4, "{} pixels see the light", lit.len());
    for i in lit {
        assert_eq!([albedo[0].values[i], albedo[1].values[i], albedo[2].values[i]], [0.0; 3], "pixel {i}");
    }
    // The walls beside it have theirs.
    assert!((albedo[0].values[(h / 2 * w + w / 2) as usize] - 0.8).abs() < 1e-6);
}

/// A sphere of radius 0.7 about the origin: the normal AOV is the mean of the unit
/// hit positions over each pixel, the depth the mean distance from the camera, both
/// computed here by intersecting the rays of a 16 x 16 grid over every pixel; a pixel
/// that sees nothing has zero normal and depth.
#[test]
fn normals_and_depths_of_a_sphere_match_the_closed_form() {
    let dir = temp_dir("aov-sphere");
    let (w, h, r) = (40u32, 30u32, 0.7f32);
    let mut text = format!("#resolution {w} {h}\n#SW 4\n#SH 4\n#N 4\n#camera 0 0 3  0 0 -1  0 1 0  0.3\n");
    text += &material([0.5; 3], 0.0, 1.0);
    text += "#material 0 0 0 0 0 0 0  5 5 5  0 0 0 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n";
    text += &format!("#shape_sphere 0 0 0 0 {r}\n#shape_spherelight 1 2 2 2 0.2\n");
    let loaded = load_text(&dir, &text);
    let acc = render_sums(&loaded, &RenderOptions { aovs: aovs("normal,depth"), ..Default::default() });
    let (normal, depth) = (channels(&acc, Aov::Normal), channels(&acc, Aov::Depth));
    assert_eq!(depth.len(), 1);
    assert_eq!(depth[0].name, "depth.Z");
    let cam = Camera::new(&loaded.file.scene.camera, None, w, h);
    let (mut inside, mut empty) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            // Ray-sphere: |o + t d|^2 = r^2 with |d| = 1.
            let hits: Vec<(Vec3, f32)> = (0..256)
                .filter_map(|k| {
                    let film = Vec2::new(
                        x as f32 + (k % 16) as f32 / 16.0 + 1.0 / 32.0,
                        y as f32 + (k / 16) as f32 / 16.0 + 1.0 / 32.0,
                    );
                    let ray = cam.generate_ray(film, Vec2::ZERO);
                    let b = ray.o.dot(ray.d);
                    let disc = b * b - (ray.o.length_squared() - r * r);
                    (disc > 0.0).then(|| {
                        let t = -b - disc.sqrt();
                        ((ray.o + t * ray.d) / r, t)
                    })
                })
                .collect();
            let i = (y * w + x) as usize;
            let got = Vec3::new(normal[0].values[i], normal[1].values[i], normal[2].values[i]);
            if hits.is_empty() {
                assert_eq!((got, depth[0].values[i]), (Vec3::ZERO, 0.0), "pixel ({x}, {y}) sees nothing");
                empty += 1;
            } else if hits.len() == 256 && hits.iter().all(|(n, _)| n.z > 0.3) {
                let n = hits.iter().map(|h| h.0).sum::<Vec3>() / 256.0;
                let t = hits.iter().map(|h| h.1).sum::<f32>() / 256.0;
                assert!((got - n).abs().max_element() < 2e-3, "pixel ({x}, {y}): normal {got} vs {n}");
                assert!(
                    (depth[0].values[i] - t).abs() < 1e-3,
                    "pixel ({x}, {y}): depth {} vs {t}",
                    depth[0].values[i]
                );
                inside += 1;
            }
        }
    }
    assert!(inside > 150 && empty > 300, "{inside} pixels inside, {empty} empty");
}

/// The AOVs come from the camera ray's first hit, traced apart from the integrator:
/// every integrator gives the same bits.
#[test]
fn every_integrator_gives_the_same_aovs() {
    let text = std::fs::read_to_string(data("cornell-spheres.ray")).expect("read scene");
    let loaded = load_text(&temp_dir("aov-integrators"), &format!("{text}\n#backward 8 8 2000\n"));
    let of = |integrator| {
        let opts = RenderOptions {
            samples_per_cell: Some(1),
            resolution: Some((40, 30)),
            integrator: Some(integrator),
            aovs: aovs(ALL),
            ..Default::default()
        };
        let acc = render_sums(&loaded, &opts);
        (acc.aov_channels(), acc.image())
    };
    let (regular, image) = of(IntegratorKind::Regular);
    assert!(image.mean() > 0.0);
    let albedo = &regular[0].1;
    // The glass and mirror spheres show the walls: the albedo there is not zero.
    assert!(albedo[0].values.iter().all(|v| v.is_finite()) && albedo[0].values.iter().sum::<f32>() > 100.0);
    for integrator in [IntegratorKind::Backward, IntegratorKind::BackAndReg, IntegratorKind::Bidirectional] {
        let (other, other_image) = of(integrator);
        assert!(other == regular, "{integrator:?} gives other AOVs");
        assert!(other_image != image, "{integrator:?} rendered the regular image");
    }
}

fn rayfile(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run rayfile");
    assert!(out.status.success(), "rayfile {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

/// The channels of an EXR file, by name, in the file's order.
fn exr_channels(path: &Path) -> Vec<(String, Vec<f32>)> {
    use exr::prelude::*;
    let image = read_all_flat_layers_from_file(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(image.layer_data.len(), 1, "one part");
    image.layer_data[0]
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect()
}

/// Parts rendered with `--passes` and merged give the very files one render gives:
/// the PFM image and its four AOV files, and the EXR with every layer; the EXR's layers
/// hold what the PFM files hold.
#[test]
fn parts_and_merges_keep_the_aovs_exactly_in_exr_layers_and_pfm_files() {
    let dir = temp_dir("aov-merge");
    std::fs::copy(data("cornell-spheres.ray"), dir.join("scene.ray")).expect("copy scene");
    let base = [
        "render",
        "scene.ray",
        "--resolution",
        "24x18",
        "--samples",
        "1",
        "-q",
        "--aov",
        "spp,depth,normal,albedo",
    ];
    let with =
        |extra: &[&'static str]| -> Vec<&str> { base.iter().copied().chain(extra.iter().copied()).collect() };
    rayfile(&dir, &with(&["-o", "one.pfm"]));
    rayfile(&dir, &with(&["-o", "one.exr"]));
    rayfile(&dir, &with(&["--passes", "0/2", "-o", "p0.rfpart"]));
    rayfile(&dir, &with(&["--passes", "1/2", "-o", "p1.rfpart"]));
    rayfile(&dir, &["merge", "p1.rfpart", "p0.rfpart", "-o", "merged.pfm"]);
    rayfile(&dir, &["merge", "p0.rfpart", "p1.rfpart", "-o", "merged.exr"]);
    for suffix in ["", ".albedo", ".normal", ".depth", ".spp"] {
        let (a, b) = (format!("one{suffix}.pfm"), format!("merged{suffix}.pfm"));
        assert!(read(&dir.join(&a)) == read(&dir.join(&b)), "{b} differs from {a}");
    }
    assert!(read(&dir.join("one.exr")) == read(&dir.join("merged.exr")), "the merged EXR differs");

    let layers = exr_channels(&dir.join("one.exr"));
    let names: Vec<&str> = layers.iter().map(|(n, _)| n.as_str()).collect();
    let mut expected = [
        "R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "normal.X", "normal.Y", "normal.Z", "depth.Z",
        "spp.Y",
    ];
    expected.sort_unstable();
    assert_eq!(names, expected);
    let channel = |name: &str| &layers.iter().find(|(n, _)| n == name).expect("a channel").1;
    let pfm = |suffix: &str| Image::read_pfm(&dir.join(format!("one{suffix}.pfm"))).expect("a PFM file");
    for (suffix, names) in [
        ("", ["R", "G", "B"]),
        (".albedo", ["albedo.R", "albedo.G", "albedo.B"]),
        (".normal", ["normal.X", "normal.Y", "normal.Z"]),
        (".depth", ["depth.Z"; 3]),
        (".spp", ["spp.Y"; 3]),
    ] {
        let img = pfm(suffix);
        for (c, name) in names.iter().enumerate() {
            let plane: Vec<f32> = img.pixels.iter().map(|p| p[c]).collect();
            assert!(plane == *channel(name), "{name} differs from one{suffix}.pfm");
        }
    }
    assert!(pfm(".spp").pixels.iter().all(|p| p[0] == 16.0));
    let depth = pfm(".depth");
    // The back wall is 4.9 from the camera; the view reaches past the box's open front.
    assert!(depth.pixels.iter().all(|p| p[0] >= 0.0 && p[0] < 6.0));
    assert!((4.8..5.0).contains(&depth.pixels[9 * 24 + 12][0]), "{:?}", depth.pixels[9 * 24 + 12]);
    // Depth and spp are one channel each: greyscale PFM.
    assert!(read(&dir.join("one.depth.pfm")).starts_with(b"Pf\n"));
    assert!(read(&dir.join("one.albedo.pfm")).starts_with(b"PF\n"));
}

/// A render resumed from a checkpoint, pass after pass, writes the very AOV files of
/// an uninterrupted render; a checkpoint of other AOVs is refused, naming them.
#[test]
fn checkpoints_keep_the_aovs_exactly() {
    let dir = temp_dir("aov-resume");
    std::fs::copy(data("cornell.ray"), dir.join("scene.ray")).expect("copy scene");
    let base = ["render", "scene.ray", "--resolution", "24x18", "--samples", "2", "-q", "--aov", ALL];
    let with =
        |extra: &[&'static str]| -> Vec<&str> { base.iter().copied().chain(extra.iter().copied()).collect() };
    rayfile(&dir, &with(&["-o", "full.pfm"]));
    // A time limit this small renders exactly one pass per run.
    let step = with(&["-o", "out.pfm", "--checkpoint", "ck.rfck", "--time-limit", "0.000001"]);
    let mut runs = 0;
    while !rayfile::checkpoint::load(&dir.join("ck.rfck")).map(|s| s.complete()).unwrap_or(false) {
        rayfile(&dir, &step);
        runs += 1;
        assert!(runs < 20, "the render does not advance");
    }
    assert!(runs > 3, "expected several runs, not {runs}");
    for suffix in ["", ".albedo", ".normal", ".depth", ".spp"] {
        let (a, b) = (format!("full{suffix}.pfm"), format!("out{suffix}.pfm"));
        assert!(read(&dir.join(&a)) == read(&dir.join(&b)), "{b} differs from {a}");
    }
    let other = ["render", "scene.ray", "--resolution", "24x18", "--samples", "2", "-q", "--aov", "albedo"];
    let out = Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(other)
        .args(["-o", "out.pfm", "--checkpoint", "ck.rfck"])
        .current_dir(&dir)
        .output()
        .expect("run rayfile");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("AOVs: albedo,normal,depth,spp in `ck.rfck`, albedo in this render"), "{err}");
}

/// An image that fits in memory alone but not with the sums of every AOV and of error
/// estimates is refused before anything is allocated, saying what it would need.
#[test]
fn outputs_that_do_not_fit_in_memory_are_refused() {
    let loaded = load("cornell.ray");
    // About 300 bytes a pixel of what is available: the image alone needs 180 bytes a
    // pixel, with every AOV and adaptive sampling's sums 492.
    let pixels = rayfile::base::memory::available_memory() / 300;
    let (w, h) = ((pixels / 1000) as u32, 1000);
    let bare = RenderOptions { resolution: Some((w, h)), ..Default::default() };
    assert!(session::plan(&loaded, &bare).is_ok());
    let all = RenderOptions {
        aovs: aovs("albedo,normal,depth,spp"),
        target_error: Some(0.01),
        adaptive: true,
        ..bare
    };
    let e = session::plan(&loaded, &all).err().expect("refused").to_string();
    let want = format!("a {w} x {h} image with its AOVs and its error estimates needs ");
    assert!(e.starts_with(&want) && e.contains(" of memory to render, but only "), "{e}");
}
