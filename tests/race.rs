//! `rayfile race` on a small scene: it writes a plot, a table and an image per
//! integrator; every point of its table is the image `rayfile render` makes with the
//! table's integrator, samples, light paths and seed, on other threads; bad arguments
//! are refused before any work, leaving no file.

mod common;

use common::{rayfile, text};
use rayfile::film::Image;
use rayfile::metrics::rel_mse;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The glass and mirror spheres' scene, small: 32 x 24 pixels, 2 x 2 cells of one
/// sample, depositories of 16 x 16 texels and 4,000 light paths per light at that
/// sample count.
fn small_scene(dir: &Path) -> PathBuf {
    let full = std::fs::read_to_string(common::data("cornell-spheres.ray")).expect("read the scene");
    let body: String = full
        .lines()
        .filter(|l| {
            !l.starts_with("#resolution")
                && !l.starts_with("#SW")
                && !l.starts_with("#SH")
                && !l.starts_with("#N")
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let path = dir.join("small.ray");
    let text = format!("#resolution 32 24\n#SW 2\n#SH 2\n#N 1\n#backward 16 16 4000\n{body}");
    std::fs::write(&path, text).expect("write the scene");
    path
}

/// One row of the race's table.
#[derive(Debug)]
struct Row {
    integrator: String,
    samples_per_pixel: u64,
    rel_mse: String,
    samples_per_cell: String,
    light_paths: String,
    seed: String,
}

fn rows(csv: &str) -> Vec<Row> {
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("integrator,seconds,samples_per_pixel,rel_mse,samples_per_cell,light_paths,seed")
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 7, "{l}");
            let seconds: f64 = f[1].parse().expect("seconds");
            assert!(seconds > 0.0, "{l}");
            Row {
                integrator: f[0].into(),
                samples_per_pixel: f[2].parse().expect("spp"),
                rel_mse: f[3].into(),
                samples_per_cell: f[4].into(),
                light_paths: f[5].into(),
                seed: f[6].into(),
            }
        })
        .collect()
}

/// `rayfile render` of a row's point, into `out`.
fn render_row(scene: &Path, row: &Row, out: &Path, dir: &Path) {
    let mut args = vec!["render", scene.to_str().unwrap(), "--quiet", "--threads", "1"];
    args.extend(["--integrator", &row.integrator, "--samples", &row.samples_per_cell, "--seed", &row.seed]);
    if !row.light_paths.is_empty() {
        args.extend(["--light-paths", &row.light_paths]);
    }
    args.extend(["-o", out.to_str().unwrap()]);
    let o = rayfile(&args, dir);
    assert!(o.status.success(), "{args:?}: {}", text(&o.stderr));
}

#[test]
fn a_race_writes_its_outputs_and_every_point_renders_again() {
    let dir = common::temp_dir("race");
    let scene = small_scene(&dir);
    let o = rayfile(
        &["race", scene.to_str().unwrap(), "--time", "0.1", "--threads", "2", "-o", "race.svg"],
        &dir,
    );
    let (stdout, stderr) = (text(&o.stdout), text(&o.stderr));
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.starts_with("lowest error: "), "{stdout}");
    assert_eq!(stdout.lines().filter(|l| l.contains("reached the final error of")).count(), 3, "{stdout}");
    let svg = std::fs::read_to_string(dir.join("race.svg")).expect("the plot");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{svg}");
    for want in ["small: relative MSE against render time", "seconds", "relative MSE", "least error per time"]
    {
        assert!(svg.contains(want), "the plot lacks `{want}`");
    }
    let csv = std::fs::read_to_string(dir.join("race.csv")).expect("the table");
    let rows = rows(&csv);
    let reference = Image::read_pfm(&dir.join("race-reference.pfm")).expect("the reference");
    for kind in ["regular", "backward", "backandreg", "bidirectional"] {
        assert!(svg.contains(kind), "the legend lacks {kind}");
        let mine: Vec<&Row> = rows.iter().filter(|r| r.integrator == kind).collect();
        assert!(!mine.is_empty(), "no point of {kind}");
        assert!(mine.windows(2).all(|w| w[0].samples_per_pixel < w[1].samples_per_pixel), "{mine:?}");
        // The last point's image is the one the race wrote, byte for byte.
        let last = mine[mine.len() - 1];
        render_row(&scene, last, &dir.join("again.png"), &dir);
        let again = std::fs::read(dir.join("again.png")).expect("the render");
        let raced = std::fs::read(dir.join(format!("race-{kind}.png"))).expect("the race's image");
        assert!(again == raced, "{kind}: `rayfile render` made another image than the race's last");
    }
    // Every point, as `rayfile render` makes it on one thread, has the table's error.
    for row in &rows {
        render_row(&scene, row, &dir.join("again.pfm"), &dir);
        let img = Image::read_pfm(&dir.join("again.pfm")).expect("the render");
        assert_eq!(format!("{:.6e}", rel_mse(&img, &reference)), row.rel_mse, "{row:?}");
    }
    // The reference is what its printed command renders.
    let line = stderr.lines().find(|l| l.starts_with("reference: ")).unwrap_or_else(|| panic!("{stderr}"));
    let command = line.rsplit_once('(').map(|(_, c)| c.trim_end_matches(')')).expect("the command");
    let mut args = vec!["render", scene.to_str().unwrap(), "--quiet", "-o", "ref-again.pfm"];
    args.extend(command.split_whitespace());
    assert!(rayfile(&args, &dir).status.success());
    let again = Image::read_pfm(&dir.join("ref-again.pfm")).expect("the reference again");
    assert!(again == reference, "the reference is not what `{command}` renders");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_given_reference_is_used_and_a_png_plot_written() {
    let dir = common::temp_dir("race-ref");
    let scene = small_scene(&dir);
    // A reference of the scene: the regular tracer at 64 samples per cell.
    let o = rayfile(
        &["render", scene.to_str().unwrap(), "--quiet", "--samples", "64", "--seed", "9", "-o", "ref.exr"],
        &dir,
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let args = ["race", scene.to_str().unwrap(), "--integrators", "bidirectional,regular", "--time", "0.1"];
    let o = rayfile(&[&args[..], &["--ref", "ref.exr", "-o", "plot.png", "--quiet"]].concat(), &dir);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(o.stderr.is_empty(), "--quiet: {}", text(&o.stderr));
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["plot-bidirectional.png", "plot-regular.png", "plot.csv", "plot.png", "ref.exr", "small.ray"]
    );
    let png = std::fs::read(dir.join("plot.png")).unwrap();
    let reader = png::Decoder::new(std::io::Cursor::new(png)).read_info().expect("a PNG plot");
    assert_eq!((reader.info().width, reader.info().height), rayfile::plot::SIZE);
    let rows = rows(&std::fs::read_to_string(dir.join("plot.csv")).unwrap());
    assert_eq!(rows[0].integrator, "bidirectional", "the table keeps the order asked");
    assert!(rows.iter().all(|r| r.light_paths.is_empty()));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arguments_are_refused_before_any_work() {
    let dir = common::temp_dir("race-bad");
    let scene = small_scene(&dir);
    let s = scene.to_str().unwrap();
    std::fs::write(
        dir.join("small.pfm"),
        Image { width: 8, height: 8, pixels: vec![[0.5; 3]; 64] }.encode(rayfile::film::Format::Pfm).unwrap(),
    )
    .unwrap();
    std::fs::write(dir.join("junk.exr"), b"not an image").unwrap();
    let cases: [(&[&str], &str); 11] = [
        (&["--integrators", "regular,forward"], "unknown integrator `forward`"),
        (&["--integrators", "regular,regular"], "names regular twice"),
        (&["--time", "0"], "greater than 0"),
        (&["--time", "soon"], "not a number of seconds"),
        (&["--ref", "missing.pfm"], "cannot read `missing.pfm`"),
        (&["--ref", "junk.exr"], "`junk.exr` is not a valid EXR file"),
        (&["--ref", "small.ray"], "use a .exr or .pfm file"),
        (&["--ref", "small.pfm"], "the reference is 8 x 8, the race renders 32 x 24"),
        (&["-o", "race.jpg"], "unknown format `.jpg`; use .svg or .png"),
        (&["-o", "nowhere/race.svg"], "the folder `nowhere` does not exist"),
        (&["--resolution", "0x4"], "greater than 0"),
    ];
    for (extra, message) in cases {
        let time: &[&str] = if extra.contains(&"--time") { &[] } else { &["--time", "0.1"] };
        let o = rayfile(&[&["race", s][..], time, extra].concat(), &dir);
        let stderr = text(&o.stderr);
        assert!(!o.status.success(), "{extra:?} was accepted");
        assert!(stderr.contains(message), "{extra:?}: expected `{message}` in: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let o = rayfile(&["race", "no-such.ray"], &dir);
    assert!(!o.status.success() && text(&o.stderr).contains("no-such.ray"), "{}", text(&o.stderr));
    let mut left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["junk.exr", "small.pfm", "small.ray"], "a refused race wrote files");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn light_paths_replace_the_scenes_and_only_for_depositories() {
    let dir = common::temp_dir("race-light");
    let scene = small_scene(&dir);
    let s = scene.to_str().unwrap();
    // The scene with r = 1500 written in, and the same through --light-paths.
    let changed =
        std::fs::read_to_string(&scene).unwrap().replace("#backward 16 16 4000", "#backward 16 16 1500");
    std::fs::write(dir.join("r1500.ray"), changed).unwrap();
    let o = rayfile(&["render", "r1500.ray", "--quiet", "--integrator", "backandreg", "-o", "a.pfm"], &dir);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let args = ["render", s, "--quiet", "--integrator", "backandreg", "--light-paths", "1500", "-o", "b.pfm"];
    assert!(rayfile(&args, &dir).status.success());
    let read = |n: &str| Image::read_pfm(&dir.join(n)).unwrap();
    assert!(read("a.pfm") == read("b.pfm"), "--light-paths 1500 is not the scene's r = 1500");
    for (integrator, paths, message) in [
        (
            "regular",
            "10",
            "--light-paths needs a depository integrator (backward or backandreg), not regular",
        ),
        ("backward", "0", "--light-paths must be 1 to 2^48"),
        ("backward", "281474976710657", "--light-paths must be 1 to 2^48"),
    ] {
        let o =
            rayfile(&["render", s, "--integrator", integrator, "--light-paths", paths, "-o", "c.pfm"], &dir);
        assert!(!o.status.success() && text(&o.stderr).contains(message), "{}", text(&o.stderr));
        assert!(!dir.join("c.pfm").exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stopped_race_writes_nothing() {
    use std::process::Stdio;
    let dir = common::temp_dir("race-stop");
    let scene = small_scene(&dir);
    let child = Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(["race", scene.to_str().unwrap(), "--time", "60", "-o", "race.svg"])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rayfile");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let pid = i32::try_from(child.id()).expect("pid");
    // SAFETY: kill() has no memory effects; the pid is our own live child.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().expect("wait for rayfile");
    assert_eq!(o.status.code(), Some(128 + libc::SIGTERM), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("interrupted: the race was stopped"), "{}", text(&o.stderr));
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["small.ray"], "a stopped race left files");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_example_scene_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("examples/")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "ray"))
        .collect();
    scenes.sort();
    assert!(scenes.len() >= 5, "{scenes:?}");
    for scene in &scenes {
        let loaded = rayfile::world::load(scene).unwrap_or_else(|e| panic!("{e}"));
        assert!(loaded.rendered_warnings().is_empty(), "{}", scene.display());
        // The knot's file is triangle strips: 160 bands of 24 triangles; the mesh light
        // is a torus of 24 rings of 20 quads.
        let triangles = match scene.file_name().and_then(|n| n.to_str()) {
            Some("mesh-light.ray") => 960,
            _ => 3840,
        };
        for mesh in &loaded.assets.meshes {
            assert_eq!(mesh.triangles.len(), triangles, "{}", scene.display());
        }
    }
}
