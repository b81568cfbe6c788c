//! Bidirectional path tracing (`#bidirectional`) against the regular tracer: the same
//! image on every kind of scene, each strategy on its own, and determinism.

mod common;

use common::*;
use rayfile::film::Image;
use rayfile::integrator::bdpt::{Bidirectional, StrategyImages, StrategyRates};
use rayfile::light::LightSampler;
use rayfile::metrics::{mean, rel_mse};
use rayfile::render::{Accumulator, render_pass};
use rayfile::scene::IntegratorKind;
use rayfile::session::RenderOptions;
use rayfile::world::LoadedScene;
use rayfile::world::{PathSettings, World};
use std::sync::Arc;

/// Test renders are small: the means agree at any resolution.
const SMALL: (u32, u32) = (80, 60);

fn opts(integrator: IntegratorKind, samples_per_cell: u32) -> RenderOptions {
    RenderOptions {
        samples_per_cell: Some(samples_per_cell),
        resolution: Some(SMALL),
        integrator: Some(integrator),
        ..Default::default()
    }
}

/// The cornell box with extra lines (materials from index 4, shapes from 12).
fn cornell_with(tag: &str, extra: &str) -> LoadedScene {
    let text = std::fs::read_to_string(data("cornell.ray")).expect("read scene");
    load_text(&temp_dir(tag), &format!("{text}\n{extra}\n"))
}

/// Renders with both integrators and checks that the mean brightness agrees. Equal
/// sample counts give both the same camera rays, so what those see directly (the same
/// estimate in both) adds no noise to the comparison.
fn check_agreement(name: &str, loaded: &LoadedScene, samples_per_cell: u32, tol: f64) {
    let reg = render(loaded, &opts(IntegratorKind::Regular, samples_per_cell));
    let bd = render(loaded, &opts(IntegratorKind::Bidirectional, samples_per_cell));
    let (m_reg, m_bd) = (mean(&reg), mean(&bd));
    println!("{name}: regular {m_reg:.5}, bidirectional {m_bd:.5} ({:+.2}%)", (m_bd / m_reg - 1.0) * 100.0);
    assert!((m_bd / m_reg - 1.0).abs() < tol, "{name}: bidirectional {m_bd} vs regular {m_reg}");
}

#[test]
fn agrees_with_regular_on_the_cornell_box() {
    check_agreement("cornell", &load("cornell.ray"), 2, 0.02);
}

#[test]
fn agrees_with_regular_on_the_glass_and_mirror_spheres() {
    check_agreement("cornell-spheres", &load("cornell-spheres.ray"), 4, 0.02);
}

#[test]
fn agrees_with_regular_under_many_lights_and_a_mesh_light() {
    check_agreement("many-lights", &load("many-lights.ray"), 2, 0.02);
    check_agreement("mesh-light", &load("mesh-light.ray"), 2, 0.02);
}

/// The same with next-event estimation choosing by the light tree in both integrators
/// (and bidirectional's MIS weighing its connections to lights by the tree's density),
/// and by power, against the Mitsuba reference.
#[test]
fn agrees_with_the_reference_under_both_light_samplers() {
    for sampler in [LightSampler::Tree, LightSampler::Power] {
        for (scene, reference) in
            [("many-lights.ray", "many-lights-d8.pfm"), ("mesh-light.ray", "mesh-light-d8.pfm")]
        {
            let o = RenderOptions {
                samples_per_cell: Some(2),
                max_depth: Some(8),
                no_russian: true,
                integrator: Some(IntegratorKind::Bidirectional),
                light_sampler: sampler,
                ..Default::default()
            };
            let img = render(&load(scene), &o);
            let r = common::reference(reference);
            println!("{scene}, {}: {}", sampler.name(), rayfile::metrics::summary(&img, &r));
            let ratio = mean(&img) / mean(&r);
            assert!((ratio - 1.0).abs() < 0.02, "{scene}, {}: mean ratio {ratio}", sampler.name());
            let block = rayfile::metrics::block_rel_error(&img, &r, 8, 1e-3);
            assert!(block < 0.05, "{scene}, {}: 8x8 block error {block}", sampler.name());
        }
    }
}

#[test]
fn agrees_with_regular_on_the_textured_scene() {
    check_agreement("textured", &load("textured.ray"), 2, 0.02);
}

const MIRROR: &str = "#material 0 0 0 0.9 0.9 0.9 inf  0 0 0  0 0 0 0.9 0.9 0.9 inf  0 0 0 0 0 0 0  0 1 -1";
const GLASS: &str = "#material 0 0 0 0 0 0 0  0 0 0  0 0 0 0 0 0 0  0 0 0 1 1 1 inf  1 1.5 -1";
/// Glossy Phong on a diffuse base, both sides.
const GLOSSY: &str =
    "#material 0.3 0.25 0.2 0.5 0.5 0.5 30  0 0 0  0.3 0.25 0.2 0.5 0.5 0.5 30  0 0 0 0 0 0 0  0 1 -1";

#[test]
fn agrees_with_regular_with_a_mirror() {
    // A mirror sphere and a mirror wall panel: light reaches the box via delta vertices.
    let loaded = cornell_with(
        "bd-mirror",
        &format!(
            "{MIRROR}\n#shape_sphere 4 -0.4 -0.55 0.1 0.4\n\
             #vertex 0.99 -0.6 -0.6 -1 0 0 0 0\n#vertex 0.99 0.6 -0.6 -1 0 0 0 0\n#vertex 0.99 0.6 0.6 -1 0 0 0 0\n\
             #shape_triangle 4 24 25 26 0"
        ),
    );
    check_agreement("mirror", &loaded, 4, 0.02);
}

#[test]
fn agrees_with_regular_with_glass() {
    // A glass sphere and a glass box: caustics, paths through refraction, total internal
    // reflection.
    let loaded = cornell_with(
        "bd-glass",
        &format!("{GLASS}\n#shape_sphere 4 0.35 -0.55 0.2 0.42\n#shape_box 4 -0.4 -0.69 -0.3 0.5 0.6 0.5"),
    );
    check_agreement("glass", &loaded, 4, 0.02);
}

#[test]
fn agrees_with_regular_with_glossy_phong() {
    // A glossy sphere and a glossy floor (exponent 30), lit partly by its own highlight.
    let loaded = cornell_with(
        "bd-glossy",
        &format!("{GLOSSY}\n#shape_sphere 4 0.0 -0.5 0.0 0.5\n#shape_box 4 0 -1.0 0 1.98 0.02 1.98"),
    );
    check_agreement("glossy", &loaded, 2, 0.02);
}

#[test]
fn agrees_with_regular_with_depth_of_field() {
    // A thin lens focused on a sphere near the open side, with a wide aperture: light
    // paths must reach the image through lens points too.
    let loaded = cornell_with("bd-dof", "#shape_sphere 0 0.3 -0.6 0.5 0.4\n#depthoffield 3.4 2.0");
    check_agreement("depth of field", &loaded, 2, 0.02);
}

#[test]
fn agrees_with_regular_with_interpolated_normals() {
    // A floor whose vertex normals lean: shading normals differ from the geometric one,
    // so light paths need the adjoint's correction.
    let loaded = cornell_with(
        "bd-normals",
        &format!(
            "{GLOSSY}\n\
             #vertex -0.9 -0.95 -0.9 0.3 1 0.2 0 0\n#vertex 0.9 -0.95 -0.9 -0.2 1 0.3 1 0\n\
             #vertex 0.9 -0.95 0.9 0.1 1 -0.3 1 1\n#vertex -0.9 -0.95 0.9 -0.3 1 -0.2 0 1\n\
             #shape_triangle 4 24 26 25 1\n#shape_triangle 4 24 27 26 1"
        ),
    );
    check_agreement("interpolated normals", &loaded, 2, 0.02);
}

#[test]
fn agrees_with_regular_with_every_strategy_in_every_sample() {
    // The default rates skip light subpaths in most samples; Veach's tracer as such
    // must give the same image.
    let loaded = load("cornell-spheres.ray");
    let (img, _, _) = render_strategies(&loaded, SMALL, 2, 16, true, StrategyRates::ALL);
    let o = RenderOptions { max_depth: Some(16), no_russian: true, ..opts(IntegratorKind::Regular, 2) };
    let reg = render(&loaded, &o);
    let (m_reg, m_bd) = (mean(&reg), mean(&img));
    println!("all strategies: regular {m_reg:.5}, bidirectional {m_bd:.5}");
    assert!((m_bd / m_reg - 1.0).abs() < 0.02, "bidirectional {m_bd} vs regular {m_reg}");
}

/// A sphere floating just above a floor, under a panel light, with `extra` lines (shape 0
/// is the sphere, materials 0 and 2 the floor's and the sphere's). No two scattering
/// surfaces meet: a connection's 1 / d^2 is bounded, so each strategy on its own has
/// finite variance (in a box, the corners give the inner connections a heavy tail).
fn floating_sphere(tag: &str, sphere: &str, floor_normals: bool, extra: &str) -> LoadedScene {
    let n =
        if floor_normals { ["0.2 1 0.1", "-0.1 1 0.2", "0.1 1 -0.2", "-0.2 1 -0.1"] } else { ["0 1 0"; 4] };
    let interpolate = u32::from(floor_normals);
    let text = format!(
        "#SW 2\n#SH 2\n#camera 0 1.4 4.5  0 -0.3 -1  0 1 0  0.45\n{}{}{sphere}\n\
         #shape_sphere 2 0 0.9 0 0.8\n\
         #vertex -3 0 -3 {} 0 0\n#vertex -3 0 3 {} 0 1\n#vertex 3 0 3 {} 1 1\n#vertex 3 0 -3 {} 1 0\n\
         #shape_triangle 0 0 1 2 {interpolate}\n#shape_triangle 0 0 2 3 {interpolate}\n\
         #vertex -1.5 2.6 -1.5 0 0 0 0 0\n#vertex 1.5 2.6 -1.5 0 0 0 0 0\n#vertex 1.5 2.6 1.5 0 0 0 0 0\n#vertex -1.5 2.6 1.5 0 0 0 0 0\n\
         #shape_trianglelight 1 4 5 6 0\n#shape_trianglelight 1 4 6 7 0\n{extra}\n",
        diffuse_material([0.9, 0.85, 0.8], [0.0; 3]),
        diffuse_material([0.0; 3], [2.0, 2.0, 2.0]),
        n[0],
        n[1],
        n[2],
        n[3],
    );
    load_text(&temp_dir(tag), &text)
}

/// Renders with the bidirectional tracer directly, so that MIS and the strategy rates
/// can be chosen; returns the image, the strategy images and the samples per pixel.
fn render_strategies(
    loaded: &LoadedScene,
    size: (u32, u32),
    samples_per_cell: u32,
    max_depth: u32,
    mis: bool,
    rates: StrategyRates,
) -> (Image, Arc<StrategyImages>, u64) {
    let path = PathSettings { max_depth, russian_roulette: 0.0 };
    let mut world = World::new(loaded, size.0, size.1, path);
    world.settings.samples_per_cell = samples_per_cell;
    let spp = world.settings.samples_per_pixel();
    let images = Arc::new(StrategyImages::new(size.0, size.1));
    let integrator = Bidirectional { mis, rates, strategies: Some(images.clone()) };
    let mut acc = Accumulator::new(size.0, size.1);
    render_pass(&world, &integrator, 7, 0..spp, &mut acc);
    (acc.image(), images, spp)
}

/// Mean of the regular tracer's paths of exactly `depth` scattering events: the same
/// random streams with one depth less trace the same shorter paths, so the difference
/// of the two images is exactly their longest paths.
fn regular_mean_at_depth(loaded: &LoadedScene, size: (u32, u32), samples_per_cell: u32, depth: u32) -> f64 {
    let run = |d: u32| {
        mean(&render(
            loaded,
            &RenderOptions {
                samples_per_cell: Some(samples_per_cell),
                resolution: Some(size),
                max_depth: Some(d),
                no_russian: true,
                integrator: Some(IntegratorKind::Regular),
                ..Default::default()
            },
        ))
    };
    if depth == 0 { run(0) } else { run(depth) - run(depth - 1) }
}

/// Each strategy (s, t) with weight 1 estimates all paths of its length by itself:
/// checked for paths of 0, 1 and 2 scattering events (1 to 3 segments).
fn check_unweighted_strategies(name: &str, loaded: &LoadedScene) {
    // Unweighted, the inner strategies are noisy: at 128 samples per cell the mean of
    // (2, 2) strayed by 3% to 5% as the order of the sample's dimensions changed; at
    // 2048 every strategy was within 0.4%. 1024 keeps the noise well inside the 3%.
    const SAMPLES: u32 = 1024;
    let size = (64, 48);
    let (_, images, spp) = render_strategies(loaded, size, SAMPLES, 2, false, StrategyRates::ALL);
    for depth in 0..=2usize {
        let want = regular_mean_at_depth(loaded, size, SAMPLES, depth as u32);
        for s in 0..=depth + 1 {
            let t = depth + 2 - s;
            if (s, t) == (1, 1) {
                continue;
            }
            let got = images.image(s, t, spp).map_or(0.0, |i| mean(&i));
            println!("{name}: depth {depth} (s={s}, t={t}): {got:.5} vs regular {want:.5}");
            let close = if want == 0.0 { got == 0.0 } else { (got / want - 1.0).abs() < 0.03 };
            assert!(close, "{name}: strategy s={s}, t={t}: {got} vs {want}");
        }
    }
}

#[test]
fn each_unweighted_strategy_converges_alone_on_a_diffuse_scene() {
    let diffuse = diffuse_material([0.9, 0.9, 0.9], [0.0; 3]);
    check_unweighted_strategies("diffuse", &floating_sphere("bd-unweighted-diffuse", &diffuse, false, ""));
}

#[test]
fn each_unweighted_strategy_converges_alone_on_a_glossy_scene_with_a_lens() {
    // Glossy Phong on the sphere, shading normals on the floor, a thin lens.
    let loaded = floating_sphere("bd-unweighted-glossy", GLOSSY, true, "#depthoffield 4.5 3");
    check_unweighted_strategies("glossy with lens", &loaded);
}

#[test]
fn each_unweighted_strategy_converges_alone_through_glossy_glass() {
    // A broad glossy refraction lobe (exponent 10): light paths carry its adjoint, the
    // lobe about the refraction of the other direction. Carrying the lobe itself made
    // (s=2, t=2) 74% too bright here.
    const GLOSSY_GLASS: &str = "#material 0 0 0 0 0 0 0  0 0 0  0 0 0 0 0 0 0  0 0 0 1 1 1 10  1 1.5 -1";
    let loaded = floating_sphere("bd-unweighted-glossy-glass", GLOSSY_GLASS, false, "");
    check_unweighted_strategies("glossy glass", &loaded);
}

#[test]
fn strategy_images_sum_to_the_image() {
    let loaded = load("cornell-spheres.ray");
    let (img, images, spp) = render_strategies(&loaded, (48, 36), 1, 6, true, StrategyRates::default());
    let mut sum = 0.0;
    for depth in 0..=6usize {
        for s in 0..=depth + 1 {
            sum += images.image(s, depth + 2 - s, spp).map_or(0.0, |i| mean(&i));
        }
    }
    assert!((sum / mean(&img) - 1.0).abs() < 1e-4, "strategies sum to {sum}, the image is {}", mean(&img));

    // Through the command-line options: one file per strategy that contributed.
    let dir = temp_dir("bd-strategies");
    let o = RenderOptions {
        resolution: Some((32, 24)),
        samples_per_cell: Some(1),
        max_depth: Some(3),
        integrator: Some(IntegratorKind::Bidirectional),
        strategy_images: Some(dir.clone()),
        ..Default::default()
    };
    let img = render(&loaded, &o);
    let mut sum = 0.0;
    for entry in std::fs::read_dir(&dir).expect("strategy images") {
        let path = entry.expect("entry").path();
        sum += mean(&Image::read_pfm(&path).expect("pfm"));
    }
    for name in ["s0_t2.pfm", "s1_t2.pfm", "s2_t1.pfm", "s3_t2.pfm"] {
        assert!(dir.join(name).exists(), "{name} missing");
    }
    assert!((sum / mean(&img) - 1.0).abs() < 1e-4, "files sum to {sum}, the image is {}", mean(&img));
    // Other integrators have no strategies to show.
    let o = RenderOptions { integrator: Some(IntegratorKind::Regular), ..o };
    assert!(rayfile::session::render(&loaded, &o).is_err());
}

#[test]
fn any_thread_count_gives_the_same_bytes() {
    let loaded = load("cornell-spheres.ray");
    let dirs = [temp_dir("bd-threads-1"), temp_dir("bd-threads-2")];
    let images: Vec<Image> = [1, 2]
        .iter()
        .zip(&dirs)
        .map(|(&threads, dir)| {
            let o = RenderOptions {
                resolution: Some((48, 36)),
                samples_per_cell: Some(1),
                integrator: Some(IntegratorKind::Bidirectional),
                threads: Some(threads),
                strategy_images: Some(dir.clone()),
                ..Default::default()
            };
            render(&loaded, &o)
        })
        .collect();
    assert_eq!(images[0], images[1]);
    let bytes = |dir: &std::path::Path, name: &str| std::fs::read(dir.join(name)).expect("strategy image");
    for name in ["s0_t2.pfm", "s2_t1.pfm", "s3_t3.pfm"] {
        assert_eq!(bytes(&dirs[0], name), bytes(&dirs[1], name), "{name}");
    }
}

#[test]
fn is_closer_to_the_reference_than_regular_at_equal_samples_with_caustics() {
    // The glass sphere's caustic comes from light paths; the regular tracer only finds it
    // by hitting the small light through the glass.
    let loaded = load("cornell-spheres.ray");
    let r = half_size(&reference("cornell-spheres.pfm"));
    let half = |i| RenderOptions { resolution: Some((r.width, r.height)), ..opts(i, 1) };
    let reg = render(&loaded, &half(IntegratorKind::Regular));
    let bd = render(&loaded, &half(IntegratorKind::Bidirectional));
    let (e_reg, e_bd) = (rel_mse(&reg, &r), rel_mse(&bd, &r));
    println!("relMSE at 16 spp: regular {e_reg:.4e}, bidirectional {e_bd:.4e}");
    assert!(e_bd < 0.5 * e_reg, "bidirectional {e_bd} vs regular {e_reg}");
}
