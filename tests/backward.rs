//! Backward path tracing into depositories (`#backward`) and caustic depositories with
//! regular tracing (`#backandreg`), against the references and the regular tracer.

mod common;

use common::*;
use rayfile::film::Image;
use rayfile::metrics::{block_rel_error, mean, rel_mse};
use rayfile::session::RenderOptions;

/// The scene's text with a setting line added (later settings win).
fn with_setting(scene: &str, line: &str) -> String {
    let text = std::fs::read_to_string(data(scene)).expect("read scene");
    format!("{text}\n{line}\n")
}

fn render_text(tag: &str, text: &str, opts: &RenderOptions) -> Image {
    let dir = temp_dir(tag);
    std::fs::create_dir_all(dir.join("textures")).expect("textures dir");
    render(&load_text(&dir, text), opts)
}

#[test]
fn backward_converges_to_the_reference_on_a_diffuse_scene() {
    let r = reference("cornell.pfm");
    let coarse = render_text("bw-coarse", &with_setting("cornell.ray", "#backward 16 16 20000"), &samples(1));
    let fine = render_text("bw-fine", &with_setting("cornell.ray", "#backward 128 128 1000000"), &samples(1));
    let (e_coarse, e_fine) = (rel_mse(&coarse, &r), rel_mse(&fine, &r));
    println!(
        "coarse: {}\nfine:   {}",
        rayfile::metrics::summary(&coarse, &r),
        rayfile::metrics::summary(&fine, &r)
    );
    assert!((mean(&fine) / mean(&r) - 1.0).abs() < 0.03, "mean {} vs {}", mean(&fine), mean(&r));
    assert!(e_fine < 0.5 * e_coarse, "finer depositories must converge: {e_fine} vs {e_coarse}");
    assert!(block_rel_error(&fine, &r, 8, 1e-3) < 0.05);
}

#[test]
fn backandreg_matches_the_reference_with_the_caustic_in_place() {
    let r = reference("cornell-spheres.pfm");
    let img =
        render_text("bar", &with_setting("cornell-spheres.ray", "#backandreg 128 128 1000000"), &samples(4));
    println!("{}", rayfile::metrics::summary(&img, &r));
    assert!((mean(&img) / mean(&r) - 1.0).abs() < 0.02, "mean {} vs {}", mean(&img), mean(&r));
    assert!(block_rel_error(&img, &r, 8, 1e-3) < 0.04);
    // The glass sphere's caustic on the floor: counted once, where it belongs. Counting
    // caustic paths twice would about double this region.
    let region = |im: &Image| {
        let mut s = 0.0;
        for y in 205..225 {
            for x in 185..225 {
                s += im.pixels[y * 320 + x].iter().map(|&c| c as f64).sum::<f64>();
            }
        }
        s
    };
    let ratio = region(&img) / region(&r);
    assert!((ratio - 1.0).abs() < 0.05, "caustic region ratio {ratio}");
}

#[test]
fn depository_renders_do_not_depend_on_threads() {
    for setting in ["#backward 32 32 30000", "#backandreg 32 32 30000"] {
        let text = with_setting("cornell-spheres.ray", setting);
        let opts = |t| RenderOptions {
            samples_per_cell: Some(1),
            resolution: Some((64, 48)),
            threads: Some(t),
            ..Default::default()
        };
        let a = render_text("bw-t1", &text, &opts(1));
        let b = render_text("bw-t2", &text, &opts(2));
        assert!(a == b, "{setting}: images differ between thread counts");
    }
}

#[test]
fn depositories_that_would_not_fit_in_memory_are_refused_before_any_work() {
    let dir = temp_dir("bw-memory");
    let text = with_setting("cornell.ray", "#backward 65536 65536 281474976710656");
    std::fs::write(dir.join("scene.ray"), text).expect("write");
    let out = dir.join("out.png");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(["render", "scene.ray", "-o", "out.png", "--quiet"])
        .current_dir(&dir)
        .output()
        .expect("run rayfile");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(stderr.contains("may need") && stderr.contains("available"), "{stderr}");
    assert!(!out.exists(), "no image may be written");
}

#[test]
fn dump_depositories_writes_what_the_light_pass_stored() {
    let dir = temp_dir("bw-dump");
    let dump = dir.join("deps");
    let text = with_setting("cornell.ray", "#backward 16 8 20000");
    let loaded = load_text(&dir, &text);
    let opts = RenderOptions {
        samples_per_cell: Some(1),
        resolution: Some((32, 24)),
        dump_depositories: Some(dump.clone()),
        ..Default::default()
    };
    render(&loaded, &opts);
    // Shape 0 is half the floor, lit from above on its normal side.
    let floor = Image::read_pfm(&dump.join("shape0-outside.pfm")).expect("floor depository");
    assert_eq!((floor.width, floor.height), (16, 8));
    assert!(floor.mean() > 0.0);
    assert!(!dump.join("shape0-inside.pfm").exists(), "no light reaches the floor's underside");
}

/// A closed box whose walls interpolate strongly tilted vertex normals: light paths
/// need the adjoint BSDF's shading-normal correction (Veach 1997, 5.3) to carry the
/// same light as camera paths. Without it the mean is 2.5% and the blocks 8% off.
#[test]
fn light_paths_correct_for_shading_normals() {
    let mut text = String::from("#resolution 48 36\n#camera 0 0 0.9  0 0 -1  0 1 0  0.6\n#russian 0.2\n");
    text += &diffuse_material([0.8; 3], [0.0; 3]);
    text += &diffuse_material([0.0; 3], [20.0; 3]);
    let faces: [([f32; 3], [[f32; 3]; 4]); 6] = [
        ([0.0, 0.0, 1.0], [[-1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [1.0, 1.0, -1.0], [-1.0, 1.0, -1.0]]),
        ([0.0, 0.0, -1.0], [[-1.0, -1.0, 1.0], [-1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, -1.0, 1.0]]),
        ([0.0, 1.0, 0.0], [[-1.0, -1.0, -1.0], [-1.0, -1.0, 1.0], [1.0, -1.0, 1.0], [1.0, -1.0, -1.0]]),
        ([0.0, -1.0, 0.0], [[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]]),
        ([1.0, 0.0, 0.0], [[-1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, 1.0, 1.0], [-1.0, -1.0, 1.0]]),
        ([-1.0, 0.0, 0.0], [[1.0, -1.0, -1.0], [1.0, -1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, -1.0]]),
    ];
    let mut rng = rayfile::sampler::Rng::new(3, 0, 0);
    for (f, (n, quad)) in faces.iter().enumerate() {
        for p in quad {
            let t = n.map(|c| c + 0.6 * (rng.uniform() - 0.5));
            text += &format!("#vertex {} {} {} {} {} {} 0 0\n", p[0], p[1], p[2], t[0], t[1], t[2]);
        }
        let b = 4 * f;
        text += &format!(
            "#shape_triangle 0 {b} {} {} 1\n#shape_triangle 0 {b} {} {} 1\n",
            b + 1,
            b + 2,
            b + 2,
            b + 3
        );
    }
    text += "#shape_spherelight 1 0 0.3 -0.2 0.1\n";
    let regular = render_text("sn-reg", &text, &samples(256));
    let backward = render_text("sn-bw", &format!("{text}#backward 8 8 2000000\n"), &samples(16));
    let block = block_rel_error(&backward, &regular, 8, 1e-3);
    println!("{}", rayfile::metrics::summary(&backward, &regular));
    assert!((mean(&backward) / mean(&regular) - 1.0).abs() < 0.02);
    assert!(block < 0.05, "8x8 block error {block}");
}
