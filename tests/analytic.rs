//! Every integrator on scenes whose images are known in closed form, as a renderer's
//! integrators are tested together: the same scene, the same expected image, four
//! different estimators.

mod common;

use common::*;
use glam::Vec3;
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

/// The furnace again, its walls one mesh (an OBJ of twelve triangles facing in) and
/// its sphere one more: meshes emit, are sampled as lights, hold depositories and are
/// joined by light paths as any shape.
#[test]
fn white_furnace_of_meshes_for_every_integrator() {
    let a = 0.6f32;
    let (walls, ball) = (inward_cube_obj(1.0), sphere_obj(Vec3::new(0.4, 0.2, -0.3), 0.25, 8, 12));
    for integrator in IntegratorKind::ALL {
        let dir = temp_dir(&format!("mesh-furnace-{}", integrator.name()));
        std::fs::write(dir.join("walls.obj"), &walls).expect("write mesh");
        std::fs::write(dir.join("ball.obj"), &ball).expect("write mesh");
        let mut text = String::from("#resolution 16 12\n#camera 0.1 -0.2 0.3  1 0.3 0.2  0 1 0  0.8\n");
        text += &diffuse_material([a; 3], [1.0; 3]);
        text += "#mesh walls.obj 0 0\n#mesh ball.obj 0 0\n";
        let text = for_integrator(&text, integrator);
        let depth = 3;
        let img = render(&load_text(&dir, &text), &options(integrator, 64, Some(depth)));
        let expect = ((1.0 - a.powi(depth as i32 + 1)) / (1.0 - a)) as f64;
        let m = mean(&img);
        assert!((m / expect - 1.0).abs() < 0.01, "{}: mean {m} against {expect}", integrator.name());
    }
}

/// The cube of `inward_cube` as an OBJ file: quads wound so that their normals point in.
fn inward_cube_obj(h: f32) -> String {
    let mut s = String::new();
    for z in [-1.0, 1.0] {
        for y in [-1.0, 1.0] {
            for x in [-1.0, 1.0] {
                s += &format!("v {} {} {}\n", x * h, y * h, z * h);
            }
        }
    }
    // Corner index = (x+1)/2 + (y+1) + 2 (z+1), from 1; each face listed clockwise
    // seen from inside.
    for f in [[1, 3, 4, 2], [5, 6, 8, 7], [1, 2, 6, 5], [3, 7, 8, 4], [1, 5, 7, 3], [2, 4, 8, 6]] {
        s += &format!("f {} {} {} {}\n", f[0], f[3], f[2], f[1]);
    }
    s
}

/// A UV sphere about `c` as an OBJ file, its triangles facing out.
fn sphere_obj(c: Vec3, r: f32, rings: u32, segments: u32) -> String {
    let mut s = String::new();
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=segments {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / segments as f32;
            let p = c + Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * r;
            s += &format!("v {} {} {}\n", p.x, p.y, p.z);
        }
    }
    for i in 0..rings {
        for j in 0..segments {
            let a = i * (segments + 1) + j + 1;
            s += &format!(
                "f {} {} {}\nf {} {} {}\n",
                a,
                a + 1,
                a + segments + 1,
                a + 1,
                a + segments + 2,
                a + segments + 1
            );
        }
    }
    s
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
