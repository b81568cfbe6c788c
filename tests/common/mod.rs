//! Helpers shared by the integration tests: scenes from text, renders, references.
#![allow(dead_code)]

use rayfile::film::Image;
use rayfile::session::{self, RenderOptions};
use rayfile::world::{self, LoadedScene};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The folder of the test data (scenes, textures, references).
pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// Runs the `rayfile` binary with `args` in folder `dir`.
pub fn rayfile(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run rayfile: {e}"))
}

/// A process's output as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A fresh folder for one test's files.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rayfile-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}

/// Loads a scene of the test data.
pub fn load(name: &str) -> LoadedScene {
    world::load(&data(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// Loads a scene written as text (textures relative to `dir`).
pub fn load_text(dir: &Path, text: &str) -> LoadedScene {
    let path = dir.join("scene.ray");
    std::fs::write(&path, text).expect("write scene");
    world::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Renders with the given options.
pub fn render(loaded: &LoadedScene, opts: &RenderOptions) -> Image {
    session::render(loaded, opts).unwrap_or_else(|e| panic!("{e}")).0
}

/// A reference image of the test data.
pub fn reference(name: &str) -> Image {
    Image::read_pfm(&data(&format!("refs/{name}"))).unwrap_or_else(|e| panic!("{e}"))
}

/// The image at half the width and height. Pixels are box-filtered, so each pixel of
/// the half-size reference is exactly the mean of four.
pub fn half_size(img: &Image) -> Image {
    let (w, h) = (img.width / 2, img.height / 2);
    let px = |x: u32, y: u32| img.pixels[(y * img.width + x) as usize];
    let pixels = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let q = [px(2 * x, 2 * y), px(2 * x + 1, 2 * y), px(2 * x, 2 * y + 1), px(2 * x + 1, 2 * y + 1)];
            std::array::from_fn(|c| q.iter().map(|p| p[c]).sum::<f32>() / 4.0)
        })
        .collect();
    Image { width: w, height: h, pixels }
}

/// Options with a sample count per cell and everything else default.
pub fn samples(n: u32) -> RenderOptions {
    RenderOptions { samples_per_cell: Some(n), ..Default::default() }
}

/// A material command: diffuse `d` on both sides, emission `e`.
pub fn diffuse_material(d: [f32; 3], e: [f32; 3]) -> String {
    format!(
        "#material {} {} {} 0 0 0 0  {} {} {}  {} {} {} 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n",
        d[0], d[1], d[2], e[0], e[1], e[2], d[0], d[1], d[2]
    )
}

/// Twelve triangles of a cube of half-size `h` about the origin, normals pointing in,
/// with material `m`; vertices are numbered from `first_vertex`.
pub fn inward_cube(h: f32, m: u32, first_vertex: u32) -> String {
    let mut s = String::new();
    let c = |x: i32, y: i32, z: i32| {
        format!("#vertex {} {} {} 0 0 0 0 0\n", x as f32 * h, y as f32 * h, z as f32 * h)
    };
    for z in [-1, 1] {
        for y in [-1, 1] {
            for x in [-1, 1] {
                s += &c(x, y, z);
            }
        }
    }
    // Corner index = (x+1)/2 + (y+1) + 2 (z+1). Each face's corners are listed clockwise seen
    // from inside, so each triangle below, listed (0, 2, 1), has its normal pointing in.
    let faces: [[u32; 4]; 6] = [
        [0, 2, 3, 1], // z = -1, normal +z
        [4, 5, 7, 6], // z = +1, normal -z
        [0, 1, 5, 4], // y = -1, normal +y
        [2, 6, 7, 3], // y = +1, normal -y
        [0, 4, 6, 2], // x = -1, normal +x
        [1, 3, 7, 5], // x = +1, normal -x
    ];
    for f in faces {
        let v = f.map(|i| i + first_vertex);
        s += &format!(
            "#shape_triangle {m} {} {} {} 0\n#shape_triangle {m} {} {} {} 0\n",
            v[0], v[2], v[1], v[0], v[3], v[2]
        );
    }
    s
}

/// Whether a test that needs Open Image Denoise can run: the library is looked for as a
/// user's render looks for it (`RAYFILE_OIDN`, the system's search path, python3's
/// `pyoidn`). Without one, a run that requires it (`RAYFILE_TEST_OIDN=require`, as
/// `.ci/run` sets) fails the test; a plain `cargo test` skips it and says so on stderr.
pub fn has_denoiser(test: &str) -> bool {
    match rayfile::denoise::Denoiser::find() {
        Ok(_) => true,
        Err(e) if std::env::var("RAYFILE_TEST_OIDN").as_deref() == Ok("require") => {
            panic!("{test} needs Open Image Denoise, and RAYFILE_TEST_OIDN=require: {e}")
        }
        Err(e) => {
            eprintln!("skipped {test}: {e}");
            false
        }
    }
}
