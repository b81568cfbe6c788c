//! Every integrator on scenes whose images are known in closed form, as a renderer's
//! integrators are tested together: the same scene, the same expected image, four
//! different estimators.

mod common;

use common::*;
use rayfile::metrics::mean;
use rayfile::scene::IntegratorKind;
use rayfile::session::RenderOptions;

/// Light paths per light for the depository integrators: enough that a texel's flux
/// is known to a few percent.
const DEPOSITORIES: &str = "#backward 4 4 40000\n";

/// The scene's text with the depository settings that `integrator` needs.
fn for_integrator(text: &str, integrator: IntegratorKind) -> String {
    match integrator {
        IntegratorKind::Backward => format!("{text}{DEPOSITORIES}"),
        IntegratorKind::BackAndReg => format!("{text}{}", DEPOSITORIES.replace("#backward", "#backandreg")),
        IntegratorKind::Regular | IntegratorKind::Bidirectional => text.to_string(),
    }
}

fn options(integrator: IntegratorKind, samples_per_cell: u32, max_depth: Option<u32>) -> RenderOptions {
    RenderOptions {
        samples_per_cell: Some(samples_per_cell),
        max_depth,
        integrator: Some(integrator),
        ..Default::default()
    }
}

/// The camera inside a closed box whose walls emit 1 and reflect albedo a, with a
/// sphere of the same material floating in it: radiance is the same everywhere and in
/// every direction. With paths of at most D scattering events every pixel is
/// (1 - a^(D+1)) / (1 - a), and 1 / (1 - a) with roulette. Each integrator splits the
/// same sum differently (emission seen, light sampled, light deposited, light paths
/// joined), so each of its parts must carry its share exactly.
#[test]
fn white_furnace_for_every_integrator() {
    let a = 0.6f32;
    for integrator in IntegratorKind::ALL {
        let dir = temp_dir(&format!("furnace-{}", integrator.name()));
        for (depth, russian) in [(Some(0), None), (Some(1), None), (Some(4), None), (None, Some(0.3))] {
            let mut text = String::from("#resolution 16 12\n#camera 0.1 -0.2 0.3  1 0.3 0.2  0 1 0  0.8\n");
            if let Some(p) = russian {
                text += &format!("#russian {p}\n");
            }
            text += &diffuse_material([a; 3], [1.0; 3]);
            text += &inward_cube(1.0, 0, 0);
            text += "#shape_sphere 0 0.4 0.2 -0.3 0.25\n";
            let text = for_integrator(&text, integrator);
            let img = render(&load_text(&dir, &text), &options(integrator, 64, depth));
            let expect = match depth {
                Some(d) => (1.0 - a.powi(d as i32 + 1)) / (1.0 - a),
                None => 1.0 / (1.0 - a),
            } as f64;
            let what = format!("{} at depth {depth:?}", integrator.name());
            let m = mean(&img);
            assert!((m / expect - 1.0).abs() < 0.01, "{what}: mean {m} against {expect}");
            // Roulette adds noise; without it every pixel is close.
            if russian.is_none() {
                for p in &img.pixels {
                    assert!((p[0] as f64 / expect - 1.0).abs() < 0.1, "{what}: pixel {p:?} against {expect}");
                }
            }
        }
    }
}

/// A closed glass sphere inside a uniformly emitting black enclosure is invisible:
/// every path carries radiance 1, through any number of refractions and reflections,
/// and light paths cast nothing that a black wall could show.
#[test]
fn glass_sphere_in_a_furnace_is_invisible_to_every_integrator() {
    for integrator in IntegratorKind::ALL {
        let dir = temp_dir(&format!("glass-{}", integrator.name()));
        let mut text = String::from("#resolution 24 18\n#camera 0 0 1.8  0 0 -1  0 1 0  0.5\n");
        text += &diffuse_material([0.0; 3], [1.0; 3]);
        text += "#material 0 0 0 0 0 0 0  0 0 0  0 0 0 0 0 0 0  0 0 0 1 1 1 inf  1 1.5 -1\n";
        text += &inward_cube(2.0, 0, 0);
        text += "#shape_sphere 1 0 0 0 0.8\n";
        let text = for_integrator(&text, integrator);
        let img = render(&load_text(&dir, &text), &options(integrator, 16, Some(64)));
        for p in &img.pixels {
            for c in p {
                assert!((c - 1.0).abs() < 2e-3, "{}: pixel {p:?}", integrator.name());
            }
        }
    }
}
