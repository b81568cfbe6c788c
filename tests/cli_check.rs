//! The command line on valid and invalid scenes: `rayfile check` prints a summary and
//! the warnings, and refuses a bad scene; `rayfile render` refuses it the same way,
//! before any work, leaving no file behind.

mod common;

use common::{rayfile, text};
use std::path::{Path, PathBuf};

const CAM: &str = "#camera 0 0 4  0 0 -1  0 1 0  0.5\n";
const MAT: &str = "#material 0.5 0.5 0.5 0 0 0 0  0 0 0  0.5 0.5 0.5 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n";

/// A fresh, empty folder under the system's temporary folder.
fn temp_dir(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("rayfile-cli-{tag}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

fn write(path: &Path, bytes: impl AsRef<[u8]>) {
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
}

/// The names in a folder, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// The value of a summary line `  NAME   VALUE`.
fn field<'a>(stdout: &'a str, name: &str) -> &'a str {
    stdout
        .lines()
        .find_map(|l| l.trim_start().strip_prefix(name).filter(|rest| rest.starts_with(' ')))
        .map(str::trim)
        .unwrap_or_else(|| panic!("no `{name}` line in:\n{stdout}"))
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// The README's first command, `rayfile render examples/cornell.ray`, writes the
/// README's image, byte for byte. When a change of the renderer changes the image on
/// purpose, make it again with `-o docs/images/cornell.png`.
#[test]
fn the_readme_example_renders_the_readme_image() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = temp_dir("readme");
    let scene = root.join("examples/cornell.ray");
    let scene = scene.to_str().expect("the checkout's path is UTF-8");
    let out = rayfile(&["render", scene, "--quiet"], &dir);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let made = std::fs::read(dir.join("cornell.png")).expect("the render writes cornell.png");
    let shown = std::fs::read(root.join("docs/images/cornell.png")).expect("the README's image exists");
    assert!(made == shown, "examples/cornell.ray no longer renders docs/images/cornell.png");
}

#[test]
fn check_prints_the_summary_of_a_valid_scene() {
    let out = rayfile(&["check", "cornell.ray"], &data(""));
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(stdout.starts_with("cornell.ray: valid"), "{stdout}");
    assert_eq!(field(&stdout, "resolution"), "320 x 240");
    assert!(field(&stdout, "samples").starts_with("64 per pixel"), "{stdout}");
    assert!(field(&stdout, "integrator").contains("regular"), "{stdout}");
    assert_eq!(field(&stdout, "materials"), "4");
    assert_eq!(field(&stdout, "textures"), "0");
    assert_eq!(field(&stdout, "vertices"), "24");
    assert_eq!(field(&stdout, "shapes"), "14");
    assert_eq!(field(&stdout, "lights"), "2");
    assert_eq!(field(&stdout, "bounds"), "(-1, -1, -1) to (1, 1, 1)");
    assert!(text(&out.stderr).is_empty(), "a clean scene has no warnings: {}", text(&out.stderr));
}

#[test]
fn check_counts_textures_and_other_integrators() {
    let out = rayfile(&["check", "textured.ray"], &data(""));
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(field(&text(&out.stdout), "textures"), "1");

    let dir = temp_dir("bidir");
    write(
        &dir.join("s.ray"),
        format!(
            "#bidirectional\n#N 2 #SW 3 #SH 1\n#resolution 16 8\n{CAM}{MAT}#shape_spherelight 0 1 2 3 0.5\n"
        ),
    );
    let out = rayfile(&["check", "s.ray"], &dir);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(field(&stdout, "resolution"), "16 x 8");
    assert!(field(&stdout, "samples").starts_with("6 per pixel"), "{stdout}");
    assert!(field(&stdout, "integrator").contains("bidirectional"), "{stdout}");
    assert_eq!(field(&stdout, "bounds"), "(0.5, 1.5, 2.5) to (1.5, 2.5, 3.5)");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_prints_warnings_and_still_succeeds() {
    let dir = temp_dir("warn");
    write(&dir.join("w.ray"), format!("#N 2\n{CAM}{MAT}{MAT}#shape_sphere 1 0 0 0 1\n#N 3\n"));
    let out = rayfile(&["check", "w.ray"], &dir);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("w.ray:3:1: warning: material 0 is never used by a shape\n 3 | #material"),
        "{stderr}"
    );
    assert!(
        stderr.contains(
            "w.ray:6:1: warning: #N is given twice (before on line 1); the later one wins\n 6 | #N 3\n   | ^^"
        ),
        "{stderr}"
    );
    let stdout = text(&out.stdout);
    assert!(field(&stdout, "samples").starts_with("3 per pixel"), "the later #N wins: {stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_refuses_an_invalid_scene() {
    let dir = temp_dir("bad");
    write(&dir.join("bad.ray"), format!("{CAM}#foo 1\n{MAT}#shape_sphere 0 0 0 0 -1\n"));
    let out = rayfile(&["check", "bad.ray"], &dir);
    assert!(!out.status.success());
    assert!(text(&out.stdout).is_empty(), "no summary for a bad scene: {}", text(&out.stdout));
    assert_eq!(
        text(&out.stderr),
        "bad.ray:2:1: error: unknown command `#foo`\n 2 | #foo 1\n   | ^^^^\n\
         bad.ray:4:23: error: the radius `r` of #shape_sphere must be > 0, found `-1`\n 4 | #shape_sphere 0 0 0 0 -1\n   |                       ^^\n"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_refuses_a_missing_file() {
    let dir = temp_dir("nofile");
    let out = rayfile(&["check", "nowhere.ray"], &dir);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).starts_with("nowhere.ray:1:1: error: cannot read the scene file: "),
        "{}",
        text(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `render` refuses like `check`, writes nothing, and leaves the folder as it was.
fn render_refuses(tag: &str, scene: &[u8], extra: &[(&str, &[u8])], first_line: &str) {
    let dir = temp_dir(tag);
    write(&dir.join("scene.ray"), scene);
    for (name, bytes) in extra {
        write(&dir.join(name), bytes);
    }
    let before = listing(&dir);
    let check = rayfile(&["check", "scene.ray"], &dir);
    assert!(!check.status.success());
    let stderr = text(&check.stderr);
    assert!(stderr.starts_with(first_line), "{stderr}");
    for out_name in ["out.png", "out.exr", "out.pfm"] {
        let render = rayfile(&["render", "scene.ray", "-o", out_name, "--stats", "stats.json"], &dir);
        assert!(!render.status.success(), "{tag}: render accepted a bad scene");
        assert_eq!(text(&render.stderr), stderr, "{tag}: render and check report alike");
        assert!(!dir.join(out_name).exists(), "{tag}: {out_name} was written");
        assert_eq!(listing(&dir), before, "{tag}: render left files behind");
    }
    // Without -o the image would be named after the scene: nothing there either.
    let render = rayfile(&["render", "scene.ray"], &dir);
    assert!(!render.status.success());
    assert_eq!(listing(&dir), before, "{tag}: render left files behind");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn render_refuses_an_invalid_scene_before_any_work() {
    render_refuses(
        "render-syntax",
        format!("#resolution 64 48\n{CAM}{MAT}#shape_sphere 0 0 0 0\n").as_bytes(),
        &[],
        "scene.ray:4:22: error: missing argument `r` of #shape_sphere: the file ends",
    );
    render_refuses(
        "render-nocam",
        format!("{MAT}#shape_sphere 0 0 0 0 1\n").as_bytes(),
        &[],
        "scene.ray:2:24: error: the scene has no #camera",
    );
    render_refuses(
        "render-huge",
        format!("#resolution 4000000000 4000000000\n{CAM}").as_bytes(),
        &[],
        "scene.ray:1:1: error: a 4000000000 x 4000000000 image needs ",
    );
}

#[test]
fn render_refuses_a_scene_whose_texture_cannot_be_loaded() {
    let scene = format!(
        "{CAM}#texture tex.png\n#material 1 1 1 0 0 0 0 0 0 0 1 1 1 0 0 0 0 0 0 0 0 0 0 0 0 1 0\n#shape_sphere 0 0 0 0 1\n"
    );
    render_refuses(
        "render-notex",
        scene.as_bytes(),
        &[],
        "scene.ray:2:10: error: cannot load texture `tex.png` (resolved to `tex.png`): ",
    );
    render_refuses(
        "render-badtex",
        scene.as_bytes(),
        &[("tex.png", b"not a png at all")],
        "scene.ray:2:10: error: cannot load texture `tex.png` (resolved to `tex.png`): ",
    );
}

#[test]
fn render_refuses_a_file_that_is_not_utf8() {
    render_refuses(
        "render-latin1",
        b"#camera 0 0 4 0 0 -1 0 1 0 0.5 // \xb5m\n",
        &[],
        "scene.ray:1:35: error: the file is not UTF-8 text: byte 0xB5 is not valid here",
    );
}

#[test]
fn render_refuses_an_output_folder_that_does_not_exist_before_any_work() {
    let dir = temp_dir("no-folder");
    write(&dir.join("scene.ray"), format!("{CAM}#resolution 4000 3000\n#N 64\n"));
    let started = std::time::Instant::now();
    for args in [
        &["render", "scene.ray", "-o", "missing/out.png", "--quiet"][..],
        &["render", "scene.ray", "-o", "out.png", "--stats", "missing/s.json", "--quiet"][..],
    ] {
        let out = rayfile(args, &dir);
        assert!(!out.status.success());
        assert!(text(&out.stderr).contains("the folder `missing` does not exist"), "{}", text(&out.stderr));
    }
    // A 4000 x 3000 render at 64 spp takes far longer than refusing it.
    assert!(started.elapsed().as_secs() < 10, "the render must be refused before it starts");
    assert_eq!(listing(&dir), vec!["scene.ray".to_string()]);
}
