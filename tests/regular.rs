//! The regular path tracer against the Mitsuba 3 references and against closed forms
//! (the furnaces, which every integrator renders, are in `analytic.rs`).

mod common;

use common::*;
use rayfile::film::Image;
use rayfile::light::LightSampler;
use rayfile::metrics::{block_rel_error, mean};
use rayfile::session::RenderOptions;
use rayfile::world::PathSettings;

fn check_against_reference(scene: &str, reference: &str, samples_per_cell: u32) {
    let img = render(&load(scene), &samples(samples_per_cell));
    let r = common::reference(reference);
    let (m, mr) = (mean(&img), mean(&r));
    let block = block_rel_error(&img, &r, 8, 1e-3);
    println!("{scene}: {}", rayfile::metrics::summary(&img, &r));
    assert!((m / mr - 1.0).abs() < 0.02, "{scene}: mean {m} vs reference {mr}");
    assert!(block < 0.04, "{scene}: 8x8 block error {block}");
}

#[test]
fn cornell_matches_reference() {
    check_against_reference("cornell.ray", "cornell.pfm", 4);
}

#[test]
fn cornell_spheres_matches_reference() {
    // Caustics through glass are noisy for a path tracer: more samples.
    check_against_reference("cornell-spheres.ray", "cornell-spheres.pfm", 16);
}

#[test]
fn textured_matches_reference() {
    check_against_reference("textured.ray", "textured.pfm", 2);
}

/// Renders `scene` at depth 8 without roulette, `n` samples per cell, and holds it to
/// the depth-8 reference: mean within 2%, 8 x 8 block error below 4%.
fn check_depth_8(scene: &str, reference: &str, n: u32) {
    check_depth_8_by(scene, reference, n, LightSampler::Auto);
}

/// [`check_depth_8`] with lights chosen by `sampler`.
fn check_depth_8_by(scene: &str, reference: &str, n: u32, sampler: LightSampler) {
    let opts = RenderOptions {
        samples_per_cell: Some(n),
        max_depth: Some(8),
        no_russian: true,
        light_sampler: sampler,
        ..Default::default()
    };
    let img = render(&load(scene), &opts);
    let r = common::reference(reference);
    println!("{scene} depth 8, {}: {}", sampler.name(), rayfile::metrics::summary(&img, &r));
    assert!(
        (mean(&img) / mean(&r) - 1.0).abs() < 0.02,
        "{scene}: mean {} vs reference {}",
        mean(&img),
        mean(&r)
    );
    let block = block_rel_error(&img, &r, 8, 1e-3);
    assert!(block < 0.04, "{scene}: 8x8 block error {block}");
}

#[test]
fn depth_limited_renders_match_depth_8_references() {
    check_depth_8("cornell.ray", "cornell-d8.pfm", 4);
    check_depth_8("cornell-spheres.ray", "cornell-spheres-d8.pfm", 16);
}

/// The rooms lit by many lights (24 spheres and triangles of different power) and by a
/// mesh light (a torus of 960 emitting triangles and a dim ceiling light), against
/// Mitsuba at depth 8, with lights chosen by power and by the light tree.
#[test]
fn many_lights_and_mesh_lights_match_their_references() {
    for sampler in [LightSampler::Power, LightSampler::Tree] {
        check_depth_8_by("many-lights.ray", "many-lights-d8.pfm", 4, sampler);
        check_depth_8_by("mesh-light.ray", "mesh-light-d8.pfm", 4, sampler);
    }
}

/// `auto` takes the light tree where it pays and power elsewhere: the mesh light's
/// room, the room lit by a two-sided panel (where power sends half its samples to the
/// side facing away) and the room of 24 lights of a range of powers by the tree, the
/// Cornell box (two emitting triangles, where the tree measured slower to the same
/// error) by power.
#[test]
fn auto_chooses_the_tree_where_it_pays() {
    for (scene, tree) in [
        ("mesh-light.ray", true),
        ("two-sided-panel.ray", true),
        ("many-lights.ray", true),
        ("cornell.ray", false),
    ] {
        let world = rayfile::world::World::new(
            &load(scene),
            32,
            24,
            PathSettings { max_depth: 4, russian_roulette: 0.0 },
        );
        assert_eq!(world.lights.uses_tree(), tree, "{scene}");
    }
}

/// A diffuse plane under a sphere light: direct light only, L = a L_e (r/d)^2 cos(theta),
/// with d the distance to the centre and theta its angle to the normal.
#[test]
fn plane_under_sphere_light() {
    let dir = temp_dir("plane");
    let (albedo, le, r, h) = (0.5f32, 4.0f32, 0.3f32, 1.0f32);
    let mut text =
        String::from("#resolution 48 36\n#SW 8\n#SH 8\n#camera 0 2.2 3.2  0 -0.8 -1  0 1 0  0.45\n");
    text += &diffuse_material([albedo; 3], [0.0; 3]);
    text += "#material 0 0 0 0 0 0 0  4 4 4  0 0 0 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n";
    text += "#vertex -50 0 -50 0 1 0 0 0\n#vertex 50 0 -50 0 1 0 0 0\n#vertex 50 0 50 0 1 0 0 0\n#vertex -50 0 50 0 1 0 0 0\n";
    text += "#shape_triangle 0 0 2 1 0\n#shape_triangle 0 0 3 2 0\n";
    text += &format!("#shape_spherelight 1 0 {h} 0 {r}\n");
    let loaded = load_text(&dir, &text);
    let img = render(
        &loaded,
        &RenderOptions { samples_per_cell: Some(2), max_depth: Some(1), ..Default::default() },
    );
    let cam = rayfile::camera::Camera::new(&loaded.file.scene.camera, None, 48, 36);
    let centre = glam::Vec3::new(0.0, h, 0.0);
    let (mut checked, mut sum, mut sum_sq) = (0, 0.0, 0.0);
    for y in 0..36 {
        for x in 0..48 {
            let ray = cam.generate_ray(glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5), glam::Vec2::ZERO);
            // Near the horizon a pixel spans too wide a range of distances for the
            // 8 x 8 quadrature below.
            if ray.d.y >= -0.3 {
                continue;
            }
            // Skip pixels that see the sphere itself, or its silhouette's neighbours.
            let t_c = (centre - ray.o).dot(ray.d);
            if (ray.at(t_c) - centre).length() < r * 1.5 {
                continue;
            }
            // The pixel's mean over an 8 x 8 grid of positions in it.
            let mut expect = 0.0;
            for k in 0..64 {
                let film = glam::Vec2::new(
                    x as f32 + (k % 8) as f32 / 8.0 + 1.0 / 16.0,
                    y as f32 + (k / 8) as f32 / 8.0 + 1.0 / 16.0,
                );
                let ray = cam.generate_ray(film, glam::Vec2::ZERO);
                let p = ray.at(-ray.o.y / ray.d.y);
                let to_c = centre - p;
                let d = to_c.length();
                expect += albedo * le * (r / d).powi(2) * (to_c.y / d) / 64.0;
            }
            let got = img.pixels[y * 48 + x][0];
            // Cone sampling leaves some noise (the cosine varies over the cone): bound each
            // pixel loosely, and the mean and spread of the ratios tightly.
            let ratio = (got / expect) as f64;
            assert!((ratio - 1.0).abs() < 0.08, "pixel ({x}, {y}): {got} vs {expect}");
            sum += ratio;
            sum_sq += (ratio - 1.0) * (ratio - 1.0);
            checked += 1;
        }
    }
    assert!(checked > 800, "only {checked} pixels checked");
    let (mean_ratio, rms) = (sum / checked as f64, (sum_sq / checked as f64).sqrt());
    assert!((mean_ratio - 1.0).abs() < 0.005, "mean ratio {mean_ratio}");
    assert!(rms < 0.02, "rms deviation {rms}");
}

#[test]
fn any_thread_count_gives_the_same_bytes() {
    for (scene, sampler) in
        [("cornell-spheres.ray", LightSampler::Auto), ("many-lights.ray", LightSampler::Tree)]
    {
        same_bytes_for_any_thread_count(scene, sampler);
    }
}

fn same_bytes_for_any_thread_count(scene: &str, light_sampler: LightSampler) {
    let loaded = load(scene);
    let opts = |t| RenderOptions {
        light_sampler,
        samples_per_cell: Some(1),
        resolution: Some((64, 48)),
        threads: Some(t),
        seed: 7,
        ..Default::default()
    };
    let one: Image = render(&loaded, &opts(1));
    let two: Image = render(&loaded, &opts(2));
    let three: Image = render(&loaded, &opts(3));
    assert!(one == two && two == three, "images differ between thread counts");
    let other = render(&loaded, &RenderOptions { seed: 8, ..opts(2) });
    assert!(one != other, "the seed must change the image");
}

/// A quad filling the view with a 2 x 2 texture: each quadrant shows its texel, with
/// (u, v) = (0, 0) at the image's bottom-left.
#[test]
fn texture_texels_land_where_uv_puts_them() {
    let dir = temp_dir("texture");
    // Top row: red, green; bottom row: blue, white (as stored in the file).
    let texels: [[u8; 3]; 4] = [[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]];
    let img = image::RgbImage::from_fn(2, 2, |x, y| image::Rgb(texels[(y * 2 + x) as usize]));
    img.save(dir.join("quad.png")).expect("write texture");
    // A quad at z = 0 seen from +z, filling the view exactly (tan(ha) = 1/2 at distance
    // 2), uv (0,0) at its bottom-left corner, lit by an emitting wall behind the camera.
    let mut text =
        String::from("#resolution 40 40\n#camera 0 0 2  0 0 -1  0 1 0  0.463647609\n#texture quad.png\n");
    text += "#material 1 1 1 0 0 0 0  0 0 0  1 1 1 0 0 0 0  0 0 0 0 0 0 0  0 1 0\n";
    text += "#vertex -1 -1 0 0 0 1 0 0\n#vertex 1 -1 0 0 0 1 1 0\n#vertex 1 1 0 0 0 1 1 1\n#vertex -1 1 0 0 0 1 0 1\n";
    text += "#shape_triangle 0 0 1 2 0\n#shape_triangle 0 0 2 3 0\n";
    text += "#material 0 0 0 0 0 0 0  1 1 1  0 0 0 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n";
    text += "#vertex -5 -5 4 0 0 -1 0 0\n#vertex 5 -5 4 0 0 -1 0 0\n#vertex 5 5 4 0 0 -1 0 0\n#vertex -5 5 4 0 0 -1 0 0\n";
    text += "#shape_trianglelight 1 4 6 5 0\n#shape_trianglelight 1 4 7 6 0\n";
    let out = render(
        &load_text(&dir, &text),
        &RenderOptions { samples_per_cell: Some(4), max_depth: Some(1), ..Default::default() },
    );
    let px = |x: usize, y: usize| out.pixels[y * 40 + x];
    let dominant = |p: [f32; 3]| {
        let m = p.iter().cloned().fold(0.0, f32::max);
        p.map(|c| c > 0.5 * m)
    };
    assert_eq!(dominant(px(10, 10)), [true, false, false], "top-left is red");
    assert_eq!(dominant(px(30, 10)), [false, true, false], "top-right is green");
    assert_eq!(dominant(px(10, 30)), [false, false, true], "bottom-left is blue");
    assert_eq!(dominant(px(30, 30)), [true, true, true], "bottom-right is white");
}
