//! Path guiding (`--guiding`): guided renders against the references and unguided ones,
//! the same bits for any number of threads and across a resume, and `auto`'s rule.

mod common;

use common::*;
use rayfile::guiding::GuidingMode;
use rayfile::metrics::{block_rel_error, mean};
use rayfile::session::RenderOptions;
use rayfile::world::{PathSettings, World};

fn guided(n: u32, guiding: GuidingMode) -> RenderOptions {
    RenderOptions {
        samples_per_cell: Some(n),
        max_depth: Some(8),
        no_russian: true,
        guiding,
        ..Default::default()
    }
}

/// Holds a depth-8 render of `scene` to its reference: mean within 2%, 8 x 8 block
/// error below 4%; returns its relative MSE.
fn check(scene: &str, reference: &str, opts: &RenderOptions) -> f64 {
    let (img, stats) = rayfile::session::render(&load(scene), opts).unwrap_or_else(|e| panic!("{e}"));
    let r = common::reference(reference);
    println!("{scene}, guiding {}: {}", stats.guiding, rayfile::metrics::summary(&img, &r));
    let (m, mr) = (mean(&img), mean(&r));
    assert!((m / mr - 1.0).abs() < 0.02, "{scene}: mean {m} vs reference {mr}");
    let block = block_rel_error(&img, &r, 8, 1e-3);
    assert!(block < 0.04, "{scene}: 8x8 block error {block}");
    rayfile::metrics::rel_mse(&img, &r)
}

/// The room lit through a doorway, where guiding pays most, guided and not, against
/// Mitsuba's reference of 262,144 samples per pixel; guided, the error at equal
/// samples is well below the unguided one's.
#[test]
fn guided_doorway_matches_the_reference_with_less_error() {
    let on = check("doorway.ray", "doorway-d8.pfm", &guided(64, GuidingMode::On));
    let off = check("doorway.ray", "doorway-d8.pfm", &guided(128, GuidingMode::Off));
    // Half the samples, and still less error.
    assert!(on < off, "relMSE guided at 1024 spp {on}, unguided at 2048 spp {off}");
}

/// Guided bounces elsewhere keep the image too: the Cornell box (lit directly) and the
/// room of mirrors and glass (guiding mixed with the bounces toward the targets).
#[test]
fn guided_renders_of_other_rooms_match_their_references() {
    check("cornell.ray", "cornell-d8.pfm", &guided(4, GuidingMode::On));
    check("cornell-spheres.ray", "cornell-spheres-d8.pfm", &guided(16, GuidingMode::On));
}

/// The guide learns from the exact sums of finished passes, never from the order
/// threads finish in: the same bits on 1, 2 and 3 threads.
#[test]
fn guided_renders_are_the_same_bits_on_any_number_of_threads() {
    let scene = load("doorway.ray");
    let images: Vec<_> = [1, 2, 3]
        .into_iter()
        .map(|t| {
            let opts =
                RenderOptions { threads: Some(t), resolution: Some((40, 30)), ..guided(8, GuidingMode::On) };
            let (img, stats) = rayfile::session::render(&scene, &opts).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(stats.guiding, "on");
            assert!(stats.guide_regions > 1, "{} regions", stats.guide_regions);
            img
        })
        .collect();
    for img in &images[1..] {
        assert!(img.pixels == images[0].pixels, "a thread count changed the image");
    }
}

/// A guided render stopped after each pass and resumed from its checkpoint (which
/// keeps the guide) ends as the same bytes as one uninterrupted run.
#[test]
fn guided_renders_resume_to_the_same_bytes() {
    let dir = temp_dir("guided-resume");
    std::fs::copy(data("doorway.ray"), dir.join("scene.ray")).expect("copy scene");
    let base = ["render", "scene.ray", "--resolution", "32x24", "--samples", "4", "--guiding", "on", "-q"];
    let with =
        |extra: &[&'static str]| -> Vec<&str> { base.iter().copied().chain(extra.iter().copied()).collect() };
    let full = rayfile(&with(&["-o", "full.pfm"]), &dir);
    assert!(full.status.success(), "{}", text(&full.stderr));
    // A time limit this small renders exactly one pass per run.
    let step = with(&["-o", "out.pfm", "--checkpoint", "ck.rfck", "--time-limit", "0.000001"]);
    let mut runs = 0;
    loop {
        let out = rayfile(&step, &dir);
        assert!(out.status.success(), "{}", text(&out.stderr));
        runs += 1;
        let saved = rayfile::checkpoint::load(&dir.join("ck.rfck")).expect("checkpoint");
        assert!(saved.guide.is_some(), "a guided render's checkpoint keeps its guide");
        if saved.complete() {
            break;
        }
        assert!(runs < 20, "the render does not advance");
    }
    assert!(runs > 3, "expected several runs, got {runs}");
    let (a, b) = (std::fs::read(dir.join("out.pfm")), std::fs::read(dir.join("full.pfm")));
    assert!(a.expect("resumed image") == b.expect("full image"), "the resumed render differs");
    // Resuming the checkpoint without guiding is refused, naming the difference.
    let other = rayfile(
        &[
            "render",
            "scene.ray",
            "--resolution",
            "32x24",
            "--samples",
            "4",
            "--guiding",
            "off",
            "-q",
            "-o",
            "x.pfm",
            "--checkpoint",
            "ck.rfck",
        ],
        &dir,
    );
    assert!(!other.status.success());
    assert!(text(&other.stderr).contains("guiding"), "{}", text(&other.stderr));
}

/// `auto` guides where most of the direct light at the surfaces the camera sees is
/// blocked and what comes after one bounce comes unevenly: the rooms lit through a
/// doorway or a gap (`bench/mkscenes.py doorway`, `gap`, `wide`) or from a cove
/// (`cove`), and none of the rooms their lights see. (The Blender add-on's tests hold
/// its doorway room, of spread 10.2, to `on` too.)
#[test]
fn auto_guides_the_rooms_lit_from_elsewhere() {
    let path = PathSettings { max_depth: 8, russian_roulette: 0.0 };
    for (scene, expected) in [
        ("doorway.ray", true),
        ("gap.ray", true),
        ("wide.ray", true),
        ("cove.ray", true),
        ("cornell.ray", false),
        ("cornell-mesh.ray", false),
        ("cornell-spheres.ray", false),
        ("many-lights.ray", false),
        ("mesh-light.ray", false),
        ("objects.ray", false),
        ("textured.ray", false),
    ] {
        let world = World::new(&load(scene), 32, 24, path);
        let share = rayfile::integrator::path::blocked_light_share(&world);
        let spread = rayfile::integrator::path::bounce_light_spread(&world);
        println!("{scene}: blocked share {share:.3}, spread {spread:.2}");
        assert_eq!(rayfile::integrator::path::guiding_pays(&world), expected, "{scene}: share {share}");
    }
}

/// Only the regular tracer is guided: asking another integrator for guiding renders it
/// unguided and says so.
#[test]
fn guiding_another_integrator_renders_it_unguided_with_a_warning() {
    let dir = temp_dir("guided-bidir");
    std::fs::copy(data("cornell.ray"), dir.join("scene.ray")).expect("copy scene");
    let args =
        ["render", "scene.ray", "--integrator", "bidirectional", "--guiding", "on", "--samples", "1", "-q"];
    let out = rayfile(&[&args[..], &["-o", "out.pfm", "--stats", "stats.json"]].concat(), &dir);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("regular integrator only"), "{}", text(&out.stderr));
    let stats = std::fs::read_to_string(dir.join("stats.json")).expect("stats");
    assert!(stats.contains("\"guiding\": \"off\""), "{stats}");
}
