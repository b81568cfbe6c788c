//! The scene language's diagnostics: every error class and warning, rendered exactly as
//! the user sees them (`FILE:LINE:COL: severity: MESSAGE`, the line, a caret), and the
//! inputs that must be accepted.

use rayfile::scene::{self, IntegratorKind, Scene, Severity, ShapeKind};
use std::path::{Path, PathBuf};

const FILE: &str = "t.ray";
const CAM: &str = "#camera 0 0 4  0 0 -1  0 1 0  0.5\n";
/// A grey diffuse material, the values each on their own.
const MAT: &str = "#material 0.5 0.5 0.5 0 0 0 0  0 0 0  0.5 0.5 0.5 0 0 0 0  0 0 0 0 0 0 0  0 1 -1\n";
const SPHERE: &str = "#shape_sphere 0 0 0 0 1\n";

fn parse(src: &str) -> Result<Scene, Vec<scene::Diagnostic>> {
    scene::parse(src, Path::new("."))
}

/// Every error of a refused scene, rendered.
fn errors(src: &str) -> Vec<String> {
    match parse(src) {
        Ok(_) => panic!("accepted a bad scene:\n{src}"),
        Err(d) => {
            assert!(d.iter().all(|d| d.severity == Severity::Error));
            d.iter().map(|d| d.render(Path::new(FILE), src)).collect()
        }
    }
}

/// The one error of a refused scene, rendered.
fn error(src: &str) -> String {
    let e = errors(src);
    assert_eq!(e.len(), 1, "expected one error, got:\n{}", e.join("\n"));
    e.into_iter().next().unwrap_or_default()
}

/// A scene that must be accepted.
fn ok(src: &str) -> Scene {
    parse(src).unwrap_or_else(|d| {
        let shown: Vec<_> = d.iter().map(|d| d.render(Path::new(FILE), src)).collect();
        panic!("refused a good scene:\n{}", shown.join("\n"))
    })
}

/// The warnings of an accepted scene, rendered.
fn warnings(src: &str) -> Vec<String> {
    ok(src).warnings.iter().map(|w| w.render(Path::new(FILE), src)).collect()
}

/// A material with the 27 given numbers.
fn material(fields: &str) -> String {
    assert_eq!(fields.split_whitespace().count(), 27, "{fields}");
    format!("#material {fields}\n")
}

/// The grey material with field `i` (0-based) replaced by `value`.
fn material_with(i: usize, value: &str) -> String {
    let mut f: Vec<&str> = MAT.split_whitespace().skip(1).collect();
    f[i] = value;
    material(&f.join(" "))
}

// ---------------------------------------------------------------------------------------
// Commands and arguments

#[test]
fn unknown_command() {
    let src = format!("{CAM}#foo 1 2\n{MAT}{SPHERE}");
    assert_eq!(error(&src), "t.ray:2:1: error: unknown command `#foo`\n 2 | #foo 1 2\n   | ^^^^");
}

#[test]
fn unknown_command_is_case_sensitive() {
    let src = format!("{CAM}  #Camera 0 0 4 0 0 -1 0 1 0 0.5\n");
    assert_eq!(
        error(&src),
        "t.ray:2:3: error: unknown command `#Camera`\n 2 |   #Camera 0 0 4 0 0 -1 0 1 0 0.5\n   |   ^^^^^^^"
    );
}

#[test]
fn token_that_is_not_a_command() {
    let src = format!("{CAM}#N 4 5\n");
    assert_eq!(
        error(&src),
        "t.ray:2:6: error: expected a command (a name starting with `#`), found `5`\n 2 | #N 4 5\n   |      ^"
    );
    // The rest of a bad line is skipped, up to the next command.
    let src = format!("hello world\n{CAM}");
    assert_eq!(
        error(&src),
        "t.ray:1:1: error: expected a command (a name starting with `#`), found `hello`\n 1 | hello world\n   | ^^^^^"
    );
}

#[test]
fn missing_argument_cut_by_the_next_command() {
    let src = format!("{CAM}#resolution 320\n#N 4\n");
    assert_eq!(
        error(&src),
        "t.ray:3:1: error: missing argument `h` of #resolution: found `#N` (usage: #resolution w h)\n 3 | #N 4\n   | ^^"
    );
}

#[test]
fn missing_argument_cut_by_the_end_of_the_file() {
    // The caret points just past the last token, where the argument should be.
    let src = format!("{CAM}#vertex 0 0 0  0 0 1  0");
    assert_eq!(
        error(&src),
        "t.ray:2:24: error: missing argument `tv` of #vertex: the file ends \
         (usage: #vertex px py pz nx ny nz tu tv)\n 2 | #vertex 0 0 0  0 0 1  0\n   |                        ^"
    );
    // Also with a line ending, blank lines and a comment after it.
    let src = format!("{CAM}{MAT}#shape_sphere 0 0 0\r\n\n// the end\n");
    assert_eq!(
        error(&src),
        "t.ray:3:20: error: missing argument `cz` of #shape_sphere: the file ends \
         (usage: #shape_sphere m cx cy cz r)\n 3 | #shape_sphere 0 0 0\n   |                    ^"
    );
}

#[test]
fn missing_material_argument_names_the_field() {
    let src = format!("{CAM}#material\n  0.5 0.5 0.5 0 0 0 0\n  0 0 0\n{SPHERE}");
    let e = error(&src);
    assert!(e.starts_with("t.ray:5:1: error: missing argument `idr` of #material: found `#shape_sphere` (usage: #material sdr sdg sdb"), "{e}");
    assert!(e.ends_with("kt ir texid)\n 5 | #shape_sphere 0 0 0 0 1\n   | ^^^^^^^^^^^^^"), "{e}");
}

#[test]
fn non_numeric_argument() {
    let src = format!("#camera 0 0 four  0 0 -1  0 1 0  0.5\n{MAT}{SPHERE}");
    assert_eq!(
        error(&src),
        "t.ray:1:13: error: expected a number for `z` of #camera, found `four`\n 1 | #camera 0 0 four  0 0 -1  0 1 0  0.5\n   |             ^^^^"
    );
    let src = format!("{CAM}#material\n  0.8 0,8 0.8 0 0 0 0\n");
    assert_eq!(
        error(&src),
        "t.ray:3:7: error: expected a number for `sdg` of #material, found `0,8`\n 3 |   0.8 0,8 0.8 0 0 0 0\n   |       ^^^"
    );
}

#[test]
fn non_integer_index_and_count() {
    let src = format!("{CAM}{MAT}#shape_sphere 0.0 0 0 0 1\n");
    assert_eq!(
        error(&src),
        "t.ray:3:15: error: expected an integer for `m` of #shape_sphere, found `0.0` \
         (write it without a decimal point or exponent)\n 3 | #shape_sphere 0.0 0 0 0 1\n   |               ^^^"
    );
    let src = format!("{CAM}#N 4.5\n");
    assert_eq!(
        error(&src),
        "t.ray:2:4: error: expected an integer for `n` of #N, found `4.5` \
         (write it without a decimal point or exponent)\n 2 | #N 4.5\n   |    ^^^"
    );
    let src = format!("{CAM}#resolution 1e3 200\n");
    assert!(
        error(&src).starts_with("t.ray:2:13: error: expected an integer for `w` of #resolution, found `1e3`")
    );
    let src = format!("{CAM}#SW two\n");
    assert_eq!(
        error(&src),
        "t.ray:2:5: error: expected an integer for `w` of #SW, found `two`\n 2 | #SW two\n   |     ^^^"
    );
    let src = format!("{CAM}{MAT}#translate 99999999999999999999 0 0 0\n");
    assert!(
        error(&src)
            .starts_with("t.ray:3:12: error: `s` of #translate is out of range: `99999999999999999999`")
    );
}

#[test]
fn material_index_refers_to_nothing_declared_before() {
    // Used before it is declared.
    let src = format!("{CAM}{SPHERE}{MAT}");
    assert_eq!(
        error(&src),
        "t.ray:2:15: error: `m` of #shape_sphere refers to material 0, but no material has been declared before it\n \
         2 | #shape_sphere 0 0 0 0 1\n   |               ^"
    );
    let src = format!("{CAM}{MAT}#shape_box 1 0 0 0 1 1 1\n");
    assert_eq!(
        error(&src),
        "t.ray:3:12: error: `m` of #shape_box refers to material 1, but only material 0 has been declared before it\n \
         3 | #shape_box 1 0 0 0 1 1 1\n   |            ^"
    );
    let src = format!("{CAM}{MAT}{MAT}#shape_spherelight -1 0 0 0 1\n");
    assert_eq!(
        error(&src),
        "t.ray:4:20: error: `m` of #shape_spherelight refers to material -1, but materials 0 to 1 have been declared before it\n \
         4 | #shape_spherelight -1 0 0 0 1\n   |                    ^^"
    );
}

#[test]
fn vertex_index_refers_to_nothing_declared_before() {
    let v = "#vertex 0 0 0 0 0 1 0 0\n#vertex 1 0 0 0 0 1 0 0\n#vertex 0 1 0 0 0 1 0 0\n";
    let src = format!("{CAM}{MAT}{v}#shape_triangle 0 0 1 3 0\n");
    assert_eq!(
        error(&src),
        "t.ray:6:23: error: `v2` of #shape_triangle refers to vertex 3, but vertices 0 to 2 have been declared before it\n \
         6 | #shape_triangle 0 0 1 3 0\n   |                       ^"
    );
    // A vertex declared after the triangle does not count.
    let src = format!("{CAM}{MAT}#shape_trianglelight 0 0 1 2 0\n{v}");
    assert_eq!(
        error(&src),
        "t.ray:3:24: error: `v0` of #shape_trianglelight refers to vertex 0, but no vertex has been declared before it\n \
         3 | #shape_trianglelight 0 0 1 2 0\n   |                        ^"
    );
}

#[test]
fn texture_index_refers_to_nothing_declared_before() {
    let src = format!("{CAM}{}{SPHERE}", material_with(26, "0"));
    assert_eq!(
        error(&src),
        format!(
            "t.ray:2:75: error: `texid` of #material refers to texture 0, but no texture has been declared before it \
             (use -1 for none)\n 2 | #material 0.5 0.5 0.5 0 0 0 0 0 0 0 0.5 0.5 0.5 0 0 0 0 0 0 0 0 0 0 0 0 1 0\n   | \
             {}^",
            " ".repeat(74)
        )
    );
    let src = format!("{CAM}#texture a.png\n{}{SPHERE}", material_with(26, "1"));
    assert!(
        error(&src).starts_with(
            "t.ray:3:75: error: `texid` of #material refers to texture 1, but only texture 0 has been declared before it"
        )
    );
}

#[test]
fn shape_index_of_translate_refers_to_nothing_declared_before() {
    let src = format!("{CAM}{MAT}#translate 0 1 0 0\n{SPHERE}");
    assert_eq!(
        error(&src),
        "t.ray:3:12: error: `s` of #translate refers to shape 0, but no shape has been declared before it\n \
         3 | #translate 0 1 0 0\n   |            ^"
    );
    let src = format!("{CAM}{MAT}{SPHERE}{SPHERE}#translate 2 1 0 0\n");
    assert_eq!(
        error(&src),
        "t.ray:5:12: error: `s` of #translate refers to shape 2, but shapes 0 to 1 have been declared before it\n \
         5 | #translate 2 1 0 0\n   |            ^"
    );
}

// ---------------------------------------------------------------------------------------
// Settings

#[test]
fn counts_must_be_greater_than_zero() {
    let cases = [
        ("#N 0", 4, 1, "`n` of #N must be greater than 0, found 0"),
        ("#SW 0", 5, 1, "`w` of #SW must be greater than 0, found 0"),
        ("#SH -2", 5, 2, "`h` of #SH must be greater than 0, found -2"),
        ("#resolution 0 240", 13, 1, "`w` of #resolution must be greater than 0, found 0"),
        ("#resolution 320 0", 17, 1, "`h` of #resolution must be greater than 0, found 0"),
        ("#backward 0 8 100", 11, 1, "`w` of #backward must be greater than 0, found 0"),
        ("#backward 8 -1 100", 13, 2, "`h` of #backward must be greater than 0, found -1"),
        ("#backandreg 8 8 0", 17, 1, "`r` of #backandreg must be greater than 0, found 0"),
    ];
    for (line, col, width, msg) in cases {
        let src = format!("{CAM}{line}\n{MAT}{SPHERE}");
        let caret = format!("{}{}", " ".repeat(col - 1), "^".repeat(width));
        assert_eq!(error(&src), format!("t.ray:2:{col}: error: {msg}\n 2 | {line}\n   | {caret}"), "{line}");
    }
}

#[test]
fn backward_or_backandreg_with_bidirectional() {
    let src = format!("#bidirectional\n{CAM}#backward 4 4 100\n");
    assert_eq!(
        error(&src),
        "t.ray:3:1: error: #backward cannot be combined with #bidirectional (line 1)\n 3 | #backward 4 4 100\n   | ^^^^^^^^^"
    );
    let src = format!("#backandreg 4 4 100\n{CAM}\t#bidirectional\n");
    assert_eq!(
        error(&src),
        "t.ray:3:2: error: #bidirectional cannot be combined with #backward or #backandreg (line 1)\n \
         3 | \t#bidirectional\n   | \t^^^^^^^^^^^^^^"
    );
}

#[test]
fn russian_probability_outside_zero_to_one() {
    for p in ["1", "1.5", "-0.1"] {
        let src = format!("{CAM}#russian {p}\n");
        assert_eq!(
            error(&src),
            format!(
                "t.ray:2:10: error: probability `p` of #russian must be in [0, 1), found `{p}`\n 2 | #russian {p}\n   |          {}",
                "^".repeat(p.len())
            )
        );
    }
    assert_eq!(ok(&format!("{CAM}#russian 0\n")).settings.russian_roulette, Some(0.0));
    assert_eq!(ok(&format!("{CAM}#russian 0.999\n")).settings.russian_roulette, Some(0.999));
}

#[test]
fn depth_of_field_needs_positive_numbers() {
    let src = format!("{CAM}#depthoffield 0 -2\n");
    assert_eq!(
        errors(&src),
        vec![
            "t.ray:2:15: error: focal distance `fl` of #depthoffield must be > 0, found `0`\n 2 | #depthoffield 0 -2\n   |               ^",
            "t.ray:2:17: error: aperture number `aper` of #depthoffield must be > 0, found `-2`\n 2 | #depthoffield 0 -2\n   |                 ^^",
        ]
    );
}

#[test]
fn resolution_that_does_not_fit_in_memory() {
    let src = format!("{CAM}#resolution 4294967295 4294967295\n");
    let e = error(&src);
    assert!(
        e.starts_with(
            "t.ray:2:1: error: a 4294967295 x 4294967295 image needs 2880.0 EiB of memory to render, but only "
        ),
        "{e}"
    );
    assert!(e.ends_with(" is available\n 2 | #resolution 4294967295 4294967295\n   | ^^^^^^^^^^^"), "{e}");
    let src = format!("{CAM}#resolution 4294967296 1\n");
    assert!(
        error(&src).starts_with(
            "t.ray:2:13: error: `w` of #resolution must be at most 4294967295, found 4294967296"
        )
    );
}

// ---------------------------------------------------------------------------------------
// Materials

#[test]
fn negative_colours() {
    let src = format!(
        "{CAM}#material\n  0.5 -0.1 0.5 0 0 0 0\n  0 0 -4\n  0.5 0.5 0.5 0 0 0 0\n  0 0 0 0 0 0 0\n  0 1 -1\n{SPHERE}"
    );
    assert_eq!(
        errors(&src),
        vec![
            "t.ray:3:7: error: colour component `sdg` of #material must be >= 0, found `-0.1`\n 3 |   0.5 -0.1 0.5 0 0 0 0\n   |       ^^^^",
            "t.ray:4:7: error: colour component `eb` of #material must be >= 0, found `-4`\n 4 |   0 0 -4\n   |       ^^",
        ]
    );
    // Every colour field is checked, transmission colours included.
    for i in [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12, 13, 14, 15, 17, 18, 19, 20, 21, 22] {
        let src = format!("{CAM}{}{SPHERE}", material_with(i, "-1"));
        assert!(error(&src).contains("colour component"), "field {i}");
    }
    // Minus zero is zero.
    ok(&format!("{CAM}{}{SPHERE}", material_with(0, "-0")));
}

#[test]
fn index_of_refraction_must_be_positive() {
    let src = format!("{CAM}#material 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1 1 1 inf 1 0 -1\n{SPHERE}");
    assert_eq!(
        error(&src),
        format!(
            "t.ray:2:63: error: index of refraction `ir` of #material must be > 0, found `0`\n 2 | {}\n   | {}^",
            src.lines().nth(1).unwrap_or(""),
            " ".repeat(62)
        )
    );
    let src = format!("{CAM}{}{SPHERE}", material_with(25, "-1.5"));
    assert!(error(&src).contains("error: index of refraction `ir` of #material must be > 0, found `-1.5`"));
}

#[test]
fn transmission_outside_zero_to_one() {
    for kt in ["1.01", "-0.5"] {
        let src = format!("{CAM}{}{SPHERE}", material_with(24, kt));
        let e = error(&src);
        assert!(
            e.starts_with(&format!(
                "t.ray:2:71: error: transmission `kt` of #material must be in [0, 1], found `{kt}`"
            )),
            "{e}"
        );
    }
    ok(&format!("{CAM}{}{SPHERE}", material_with(24, "1")));
}

#[test]
fn exponents_accept_inf_and_huge_values() {
    let src = format!(
        "{CAM}{}{SPHERE}",
        material("0 0 0 1 1 1 inf  0 0 0  0 0 0 1 1 1 INF  0 0 0 1 1 1 infinity  0.5 1.5 -1",)
    );
    let s = ok(&src);
    let m = s.materials[0];
    assert!(m.surface.exponent.is_infinite() && m.internal.exponent.is_infinite());
    assert!(m.transmit_exponent.is_infinite());
    // Beyond an f32 is still a perfect lobe.
    let s = ok(&format!("{CAM}{}{SPHERE}", material_with(6, "1e300")));
    assert!(s.materials[0].surface.exponent.is_infinite());
    let s = ok(&format!("{CAM}{}{SPHERE}", material_with(16, "1e4")));
    assert_eq!(s.materials[0].internal.exponent, 10000.0);
}

#[test]
fn negative_exponents() {
    let src = format!("{CAM}{}{SPHERE}", material_with(6, "-1"));
    let e = error(&src);
    assert!(
        e.starts_with(
            "t.ray:2:29: error: exponent `sn` of #material must be >= 0 (>= 10000 or `inf` for a perfect lobe), found `-1`"
        ),
        "{e}"
    );
    let src = format!("{CAM}{}{SPHERE}", material_with(23, "-inf"));
    assert!(error(&src).contains("error: exponent `rn` of #material must be >= 0"));
    let src = format!("{CAM}{}{SPHERE}", material_with(16, "nan"));
    assert!(error(&src).contains("error: `in` of #material must be a number, found `nan` (not a number)"));
}

// ---------------------------------------------------------------------------------------
// Numbers

#[test]
fn non_finite_numbers() {
    let src = format!("#camera nan 0 4  0 0 -1  0 1 0  0.5\n{MAT}{SPHERE}");
    assert_eq!(
        error(&src),
        "t.ray:1:9: error: `x` of #camera must be a number, found `nan` (not a number)\n \
         1 | #camera nan 0 4  0 0 -1  0 1 0  0.5\n   |         ^^^"
    );
    let src = format!("{CAM}{MAT}#shape_sphere 0 0 0 0 inf\n");
    assert_eq!(
        error(&src),
        "t.ray:3:23: error: `r` of #shape_sphere must be a finite number, found `inf`\n \
         3 | #shape_sphere 0 0 0 0 inf\n   |                       ^^^"
    );
    for bad in ["-inf", "Infinity", "NaN", "1e400"] {
        let src = format!("{CAM}#vertex 0 {bad} 0 0 0 1 0 0\n");
        let e = error(&src);
        assert!(e.starts_with("t.ray:2:11: error: `py` of #vertex must be a"), "{e}");
    }
    // Finite, but too large for the renderer's 32-bit floats.
    let src = format!("{CAM}#vertex 0 0 1e39 0 0 1 0 0\n");
    assert!(error(&src).starts_with(
        "t.ray:2:13: error: `pz` of #vertex is too large: `1e39` (the largest magnitude is about 3.4e38)"
    ));
    // Colours are not exponents: inf is an error there.
    let src = format!("{CAM}{}{SPHERE}", material_with(7, "inf"));
    assert!(error(&src).contains("error: `er` of #material must be a finite number, found `inf`"));
}

#[test]
fn scientific_notation_and_signs() {
    let src =
        format!("{CAM}{MAT}#shape_sphere 0 +1.5e0 -2E-1 .25 5e-1\n#shape_box 0 1. 0 0 1e0 2.5E+0 0.125\n");
    let s = ok(&src);
    assert_eq!(s.shapes[0].kind, ShapeKind::Sphere { center: glam::Vec3::new(1.5, -0.2, 0.25), radius: 0.5 });
    assert_eq!(
        s.shapes[1].kind,
        ShapeKind::Box { center: glam::Vec3::new(1.0, 0.0, 0.0), size: glam::Vec3::new(1.0, 2.5, 0.125) }
    );
}

// ---------------------------------------------------------------------------------------
// Shapes and camera

#[test]
fn sphere_radius_and_box_size_must_be_positive() {
    let src = format!("{CAM}{MAT}#shape_sphere 0 0 0 0 0\n");
    assert_eq!(
        error(&src),
        "t.ray:3:23: error: the radius `r` of #shape_sphere must be > 0, found `0`\n 3 | #shape_sphere 0 0 0 0 0\n   |                       ^"
    );
    let src = format!("{CAM}{MAT}#shape_spherelight 0 0 0 0 -1\n");
    assert!(
        error(&src)
            .starts_with("t.ray:3:28: error: the radius `r` of #shape_spherelight must be > 0, found `-1`")
    );
    // The caret points at the axis that is wrong.
    let src = format!("{CAM}{MAT}#shape_box 0  0 0 0  1 0 1\n");
    assert_eq!(
        error(&src),
        "t.ray:3:24: error: the size `ly` of #shape_box must be > 0 (a box has a positive size on every axis), found `0`\n \
         3 | #shape_box 0  0 0 0  1 0 1\n   |                        ^"
    );
    let src = format!("{CAM}{MAT}#shape_box 0 0 0 0 1 1 -1e-3\n");
    assert!(error(&src).starts_with("t.ray:3:24: error: the size `lz` of #shape_box must be > 0"));
}

#[test]
fn camera_towards_zero_and_up_parallel() {
    let src = format!("#camera 0 0 4  0 0 0  0 1 0  0.5\n{MAT}{SPHERE}");
    assert_eq!(
        error(&src),
        "t.ray:1:16: error: the `towards` direction (tx ty tz) of #camera is zero\n \
         1 | #camera 0 0 4  0 0 0  0 1 0  0.5\n   |                ^"
    );
    let src = format!("#camera 0 0 4  0 0 -1  0 0 2  0.5\n{MAT}{SPHERE}");
    assert_eq!(
        error(&src),
        "t.ray:1:24: error: the `up` direction (ux uy uz) of #camera is parallel to `towards`\n \
         1 | #camera 0 0 4  0 0 -1  0 0 2  0.5\n   |                        ^"
    );
    let src = format!("#camera 0 0 4  0 0 -1  0 0 0  0.5\n{MAT}{SPHERE}");
    assert!(error(&src).starts_with("t.ray:1:24: error: the `up` direction (ux uy uz) of #camera is zero"));
    // Huge and tiny directions are fine: only their direction counts.
    let s = ok(&format!("#camera 0 0 4  0 0 -3e38  0 1e-30 0  0.5\n{MAT}{SPHERE}"));
    assert_eq!(s.camera.towards, glam::Vec3::NEG_Z);
    assert_eq!(s.camera.up, glam::Vec3::Y);
}

#[test]
fn half_height_angle_outside_zero_to_half_pi() {
    for ha in ["0", "1.5708", "-0.3", "2"] {
        let src = format!("#camera 0 0 4 0 0 -1 0 1 0 {ha}\n{MAT}{SPHERE}");
        assert_eq!(
            error(&src),
            format!(
                "t.ray:1:28: error: half height angle `ha` of #camera must be in (0, pi/2) radians, found `{ha}`\n \
                 1 | #camera 0 0 4 0 0 -1 0 1 0 {ha}\n   | {}{}",
                " ".repeat(27),
                "^".repeat(ha.len())
            )
        );
    }
    ok(&format!("#camera 0 0 4 0 0 -1 0 1 0 1.5707\n{MAT}{SPHERE}"));
}

#[test]
fn missing_camera() {
    let src = format!("{MAT}{SPHERE}");
    assert_eq!(
        error(&src),
        "t.ray:2:24: error: the scene has no #camera; exactly one is required \
         (usage: #camera x y z tx ty tz ux uy uz ha)\n 2 | #shape_sphere 0 0 0 0 1\n   |                        ^"
    );
    // An empty file: nothing to show under the message.
    assert_eq!(
        error(""),
        "t.ray:1:1: error: the scene has no #camera; exactly one is required (usage: #camera x y z tx ty tz ux uy uz ha)"
    );
}

#[test]
fn two_cameras() {
    let src = format!("{CAM}{MAT}{SPHERE}\n{CAM}");
    assert_eq!(
        error(&src),
        "t.ray:5:1: error: a second #camera (the first is on line 1); exactly one is required\n \
         5 | #camera 0 0 4  0 0 -1  0 1 0  0.5\n   | ^^^^^^^"
    );
}

#[test]
fn interpolated_normals_need_nonzero_normals() {
    let v = "#vertex 0 0 0 0 0 1 0 0\n#vertex 1 0 0 0 0 0 0 0\n#vertex 0 1 0 0 0 1 0 0\n";
    let src = format!("{CAM}{MAT}{v}#shape_triangle 0 0 1 2 1\n");
    assert_eq!(
        error(&src),
        "t.ray:6:1: error: #shape_triangle interpolates normals (`in` > 0), but vertex 1 has a zero normal\n \
         6 | #shape_triangle 0 0 1 2 1\n   | ^^^^^^^^^^^^^^^"
    );
    // Without interpolation the vertex normals are not used.
    ok(&format!("{CAM}{MAT}{v}#shape_triangle 0 0 1 2 0\n"));
}

// ---------------------------------------------------------------------------------------
// Files: textures and encodings

/// A fresh folder under the system's temporary folder.
fn temp_dir(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("rayfile-scene-{tag}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

fn write(path: &Path, bytes: impl AsRef<[u8]>) {
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
}

fn load_error(path: &Path) -> String {
    match rayfile::world::load(path) {
        Ok(_) => panic!("loaded a bad scene {}", path.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn texture_that_cannot_be_read() {
    let dir = temp_dir("notex");
    let scene = dir.join("scene.ray");
    let src = format!("{CAM}#texture  maps/missing.png\n{}{SPHERE}", material_with(26, "0"));
    write(&scene, &src);
    let e = load_error(&scene);
    let resolved = dir.join("maps/missing.png");
    let expected = format!(
        "{}:2:11: error: cannot load texture `maps/missing.png` (resolved to `{}`): ",
        scene.display(),
        resolved.display()
    );
    assert!(e.starts_with(&expected), "{e}\n---\n{expected}");
    assert!(e.ends_with("\n 2 | #texture  maps/missing.png\n   |           ^^^^^^^^^^^^^^^^"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn texture_that_cannot_be_decoded() {
    let dir = temp_dir("badtex");
    let scene = dir.join("scene.ray");
    write(&dir.join("bad.png"), b"\x89PNG\r\n\x1a\n this is not an image");
    write(&scene, format!("{CAM}#texture bad.png\n{}{SPHERE}", material_with(26, "0")));
    let e = load_error(&scene);
    let expected = format!(
        "{}:2:10: error: cannot load texture `bad.png` (resolved to `{}`): ",
        scene.display(),
        dir.join("bad.png").display()
    );
    assert!(e.starts_with(&expected), "{e}");
    assert!(e.ends_with("\n 2 | #texture bad.png\n   |          ^^^^^^^"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn texture_paths_are_relative_to_the_scene_file() {
    let dir = temp_dir("reltex");
    std::fs::create_dir_all(dir.join("scenes")).unwrap_or_else(|e| panic!("{e}"));
    std::fs::create_dir_all(dir.join("maps")).unwrap_or_else(|e| panic!("{e}"));
    let png = std::fs::read(data("textures/grid.png")).unwrap_or_else(|e| panic!("{e}"));
    write(&dir.join("maps/grid.png"), png);
    let scene = dir.join("scenes/scene.ray");
    write(&scene, format!("{CAM}#texture ../maps/grid.png\n{}{SPHERE}", material_with(26, "0")));
    // The tests run in the package folder, which has no `../maps`.
    let loaded = rayfile::world::load(&scene).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.assets.textures.len(), 1);
    assert_eq!(loaded.file.scene.textures[0].name, "../maps/grid.png");
    assert_eq!(loaded.file.scene.textures[0].path, dir.join("scenes/../maps/grid.png"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn file_that_is_not_utf8() {
    let dir = temp_dir("latin1");
    let scene = dir.join("scene.ray");
    // "é" in Latin-1, in a comment on line 2.
    write(&scene, b"#N 4\n// caf\xe9 scene\n#SW 2\n");
    assert_eq!(
        load_error(&scene),
        format!(
            "{}:2:7: error: the file is not UTF-8 text: byte 0xE9 is not valid here; save it as UTF-8\n \
             2 | // caf\u{fffd} scene\n   |       ^",
            scene.display()
        )
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn scene_file_that_cannot_be_read() {
    let path = std::env::temp_dir().join(format!("rayfile-no-such-scene-{}.ray", std::process::id()));
    let e = load_error(&path);
    assert!(e.starts_with(&format!("{}:1:1: error: cannot read the scene file: ", path.display())), "{e}");
}

// ---------------------------------------------------------------------------------------
// Several errors

#[test]
fn errors_are_reported_in_file_order_and_checking_goes_on() {
    let src = format!("{CAM}#N 0\n#foo\n{MAT}#shape_sphere 0 0 0 0 -1\n#SW x\n");
    let e = errors(&src);
    let heads: Vec<&str> = e.iter().filter_map(|e| e.lines().next()).collect();
    assert_eq!(
        heads,
        vec![
            "t.ray:2:4: error: `n` of #N must be greater than 0, found 0",
            "t.ray:3:1: error: unknown command `#foo`",
            "t.ray:5:23: error: the radius `r` of #shape_sphere must be > 0, found `-1`",
            "t.ray:6:5: error: expected an integer for `w` of #SW, found `x`",
        ]
    );
}

#[test]
fn a_failed_declaration_keeps_the_numbering() {
    // Material 0 is wrong, but it still counts: material 1 is the second one, and the
    // sphere that uses it raises no second error. Likewise for vertices and shapes.
    let src = format!(
        "{CAM}{}{MAT}#shape_sphere 1 0 0 0 1\n#vertex 0 0 x 0 0 1 0 0\n#vertex 1 0 0 0 0 1 0 0\n\
         #vertex 0 1 0 0 0 1 0 0\n#shape_triangle 1 0 1 2 0\n#shape_box 9 0 0 0 1 1 1\n#translate 2 0 0 1\n",
        material_with(3, "x")
    );
    let heads: Vec<String> = errors(&src).iter().filter_map(|e| e.lines().next().map(String::from)).collect();
    assert_eq!(
        heads,
        vec![
            "t.ray:2:23: error: expected a number for `ssr` of #material, found `x`",
            "t.ray:5:13: error: expected a number for `pz` of #vertex, found `x`",
            "t.ray:9:12: error: `m` of #shape_box refers to material 9, but materials 0 to 1 have been declared before it",
        ]
    );
}

#[test]
fn too_many_errors_stop_the_check() {
    let src = format!("{CAM}{}", "#N 0\n".repeat(30));
    let e = errors(&src);
    assert_eq!(e.len(), 21);
    assert_eq!(
        e[20],
        "t.ray:22:1: error: too many errors (20); the rest of the file is not checked\n 22 | #N 0\n    | ^^"
    );
}

// ---------------------------------------------------------------------------------------
// Warnings

#[test]
fn setting_given_twice_later_wins() {
    let src = format!("#N 2\n{CAM}{MAT}{SPHERE}#N 4\n#resolution 10 10\n#resolution 20 30\n");
    let s = ok(&src);
    assert_eq!(s.settings.samples_per_cell, 4);
    assert_eq!((s.settings.width, s.settings.height), (20, 30));
    assert_eq!(
        warnings(&src),
        vec![
            "t.ray:5:1: warning: #N is given twice (before on line 1); the later one wins\n 5 | #N 4\n   | ^^",
            "t.ray:7:1: warning: #resolution is given twice (before on line 6); the later one wins\n \
             7 | #resolution 20 30\n   | ^^^^^^^^^^^",
        ]
    );
}

#[test]
fn backward_and_backandreg_together_later_wins() {
    let src = format!("#backward 4 4 100\n{CAM}{MAT}{SPHERE}#backandreg 8 2 50\n");
    let s = ok(&src);
    assert!(
        s.settings.integrator == IntegratorKind::BackAndReg
            && s.settings.depositories.map(|d| (d.width, d.height, d.rays_per_light)) == Some((8, 2, 50))
    );
    assert_eq!(
        warnings(&src),
        vec![
            "t.ray:5:1: warning: #backandreg replaces the depository setting of line 1; the later one wins\n \
             5 | #backandreg 8 2 50\n   | ^^^^^^^^^^^"
        ]
    );
}

#[test]
fn material_that_returns_more_energy_than_it_receives() {
    let src = format!(
        "{CAM}{}{SPHERE}",
        material("0.8 0.5 0.5 0.5 0.5 0.5 10  0 0 0  0 0 0 0 0 0 0  0 0 0 0 0 0 0  0 1 -1")
    );
    assert_eq!(
        warnings(&src),
        vec![format!(
            "t.ray:2:1: warning: material 0 may return more energy than it receives: \
             (1-kt)(D+S) + kt(rd+rs) reaches 1.300 on a channel\n 2 | {}\n   | ^^^^^^^^^",
            src.lines().nth(1).unwrap_or("")
        )]
    );
    // The internal side counts too, and so does transmission.
    let inside = material("0 0 0 0 0 0 0  0 0 0  1 0 0 0.5 0 0 0  0 0 0 0 0 0 0  0 1 -1");
    assert_eq!(ok(&format!("{CAM}{inside}{SPHERE}")).warnings.len(), 1);
    let glass = material("0 0 0 0 0 0 0  0 0 0  0 0 0 0 0 0 0  0.5 0 0 1 1 1 inf  0.9 1.5 -1");
    assert_eq!(ok(&format!("{CAM}{glass}{SPHERE}")).warnings.len(), 1);
    // Exactly one is fine: a perfect white diffuser or mirror.
    let white = material("1 1 1 0 0 0 0  0 0 0  0.5 0.5 0.5 0.5 0.5 0.5 inf  0 0 0 0 0 0 0  0 1 -1");
    assert!(ok(&format!("{CAM}{white}{SPHERE}")).warnings.is_empty());
}

#[test]
fn degenerate_triangle() {
    let v = "#vertex 0 0 0 0 0 1 0 0\n#vertex 1 1 1 0 0 1 0 0\n#vertex 2 2 2 0 0 1 0 0\n";
    let src = format!("{CAM}{MAT}{v}#shape_triangle 0 0 1 2 0\n#shape_triangle 0 0 0 1 0\n");
    assert_eq!(
        warnings(&src),
        vec![
            "t.ray:6:1: warning: degenerate triangle: vertices 0, 1 and 2 enclose no area; it is never hit\n \
             6 | #shape_triangle 0 0 1 2 0\n   | ^^^^^^^^^^^^^^^",
            "t.ray:7:1: warning: degenerate triangle: vertices 0, 0 and 1 enclose no area; it is never hit\n \
             7 | #shape_triangle 0 0 0 1 0\n   | ^^^^^^^^^^^^^^^",
        ]
    );
}

#[test]
fn unused_material() {
    let src = format!("{CAM}{MAT}{MAT}#shape_sphere 1 0 0 0 1\n");
    assert_eq!(
        warnings(&src),
        vec![format!(
            "t.ray:2:1: warning: material 0 is never used by a shape\n 2 | {}\n   | ^^^^^^^^^",
            MAT.trim_end()
        )]
    );
}

#[test]
fn long_runs_of_one_warning_are_summed_up() {
    let v = "#vertex 0 0 0 0 0 1 0 0\n";
    let src = format!("{CAM}{MAT}{v}{}", "#shape_triangle 0 0 0 0 0\n".repeat(25));
    let s = ok(&src);
    assert_eq!(s.shapes.len(), 25);
    let w = warnings(&src);
    assert_eq!(w.len(), 11);
    assert_eq!(
        w[10],
        "t.ray:14:1: warning: 15 more degenerate triangles from here on are not listed\n \
         14 | #shape_triangle 0 0 0 0 0\n    | ^^^^^^^^^^^^^^^"
    );
}

// ---------------------------------------------------------------------------------------
// What must be accepted

#[test]
fn defaults_where_the_file_sets_nothing() {
    let s = ok(CAM);
    let st = &s.settings;
    assert_eq!((st.samples_per_cell, st.strata_x, st.strata_y), (1, 1, 1));
    assert_eq!((st.width, st.height), (320, 240));
    assert_eq!(st.depth_of_field, None);
    assert_eq!(st.russian_roulette, None);
    assert_eq!(st.integrator, IntegratorKind::Regular);
    assert!(s.shapes.is_empty() && s.materials.is_empty() && s.warnings.is_empty());
}

#[test]
fn every_setting_is_read() {
    let s = ok(&format!(
        "#N 3 #SW 2 #SH 5\n#depthoffield 4.5 2.8\n#russian 0.2\n#resolution 64 48\n#bidirectional\n{CAM}"
    ));
    let st = &s.settings;
    assert_eq!((st.samples_per_cell, st.strata_x, st.strata_y), (3, 2, 5));
    assert_eq!(st.samples_per_pixel(), 30);
    let d = st.depth_of_field.unwrap_or_else(|| panic!("no depth of field"));
    assert_eq!((d.focal_distance, d.f_number), (4.5, 2.8));
    assert_eq!(st.russian_roulette, Some(0.2));
    assert_eq!((st.width, st.height), (64, 48));
    assert_eq!(st.integrator, IntegratorKind::Bidirectional);
    let s = ok(&format!("#backward 16 8 1000000\n{CAM}"));
    assert!(
        s.settings.integrator == IntegratorKind::Backward
            && s.settings.depositories.map(|d| (d.width, d.height, d.rays_per_light))
                == Some((16, 8, 1_000_000))
    );
}

#[test]
fn multi_line_commands_any_whitespace_and_comments() {
    let src = "// a scene written in many styles\r\n\
               #camera\t0 0 4\r\n   0 0 -1 // towards\r\n\t0 1 0\u{a0}0.5\r\n\
               #material // grey\n  0.5 0.5 0.5  0 0 0  0\n\n  0 0 0\n  0.5 0.5 0.5 0 0 0 0\n\
               \x0c 0 0 0 0 0 0 0\n  0 1//comment glued to a number\n -1\n\
               #shape_sphere 0\n 0 0 0\n 1\n\
               #translate 0 0.5 0 0 #translate 0 0.25 0 0\n";
    let s = ok(src);
    assert_eq!(s.materials.len(), 1);
    assert_eq!(s.shapes.len(), 1);
    assert_eq!(s.shapes[0].translation, glam::Vec3::new(0.75, 0.0, 0.0));
    assert_eq!(s.camera.half_height_angle, 0.5);
    assert!(s.warnings.is_empty());
    // A byte-order mark is not a token.
    ok(&format!("\u{feff}{CAM}"));
}

#[test]
fn columns_count_characters_and_keep_tabs() {
    // "é" is one column, and the caret line repeats the tab so the caret lines up.
    let src = format!("{CAM}// é\n\t#SW \u{e9}\n");
    assert_eq!(
        error(&src),
        "t.ray:3:6: error: expected an integer for `w` of #SW, found `é`\n 3 | \t#SW é\n   | \t    ^"
    );
}

#[test]
fn shared_scenes_parse() {
    for (name, materials, shapes, lights, textures) in
        [("cornell.ray", 4, 14, 2, 0), ("cornell-spheres.ray", 6, 14, 2, 0), ("textured.ray", 5, 14, 2, 1)]
    {
        let loaded = rayfile::world::load(&data(name)).unwrap_or_else(|e| panic!("{e}"));
        let s = &loaded.file.scene;
        assert_eq!(s.materials.len(), materials, "{name}");
        assert_eq!(s.shapes.len(), shapes, "{name}");
        assert_eq!(s.light_count(), lights, "{name}");
        assert_eq!(s.textures.len(), textures, "{name}");
        assert_eq!(loaded.assets.textures.len(), textures, "{name}");
        assert!(s.warnings.is_empty(), "{name}: {:?}", loaded.file.rendered_warnings());
        let st = &s.settings;
        assert_eq!((st.width, st.height, st.strata_x, st.strata_y), (320, 240, 4, 4), "{name}");
        assert_eq!(st.russian_roulette, Some(0.1), "{name}");
        // Not set in the files: the defaults.
        assert_eq!(st.depth_of_field, None, "{name}");
        assert_eq!(st.integrator, IntegratorKind::Regular, "{name}");
        let (lo, hi) = s.bounds(&|_| None).unwrap_or_else(|| panic!("{name}: no bounds"));
        assert_eq!((lo, hi), (glam::Vec3::splat(-1.0), glam::Vec3::splat(1.0)), "{name}");
    }
}

#[test]
fn shared_scenes_with_their_settings_removed_get_the_defaults() {
    for name in ["cornell.ray", "cornell-spheres.ray", "textured.ray"] {
        let text = std::fs::read_to_string(data(name)).unwrap_or_else(|e| panic!("{e}"));
        let stripped: String = text
            .lines()
            .filter(|l| {
                !["#resolution", "#SW", "#SH", "#N", "#russian"]
                    .iter()
                    .any(|c| l.starts_with(&format!("{c} ")))
            })
            .map(|l| format!("{l}\n"))
            .collect();
        let s = scene::parse(&stripped, &data("")).unwrap_or_else(|_| panic!("{name}"));
        let st = &s.settings;
        assert_eq!((st.samples_per_cell, st.strata_x, st.strata_y, st.width, st.height), (1, 1, 1, 320, 240));
        assert_eq!(
            (st.depth_of_field, st.russian_roulette, st.integrator),
            (None, None, IntegratorKind::Regular)
        );
    }
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

#[test]
fn a_scene_from_text_is_named_and_finds_its_files_in_the_folder_given() {
    let name = Path::new("<string>");
    let src = format!("{CAM}{MAT}#texture textures/grid.png\n{SPHERE}");
    let file = scene::from_text(name, src.clone(), Path::new("tests/data")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(file.path, name);
    assert_eq!(file.scene.textures[0].path, Path::new("tests/data/textures/grid.png"));
    let bad = format!("{CAM}#SW x\n");
    let e = scene::from_text(name, bad.clone(), Path::new(".")).err().unwrap_or_else(|| panic!("accepted"));
    assert_eq!((e.file.as_path(), e.source.as_str()), (name, bad.as_str()));
    assert!(e.to_string().starts_with("<string>:2:5: error: "), "{e}");
}
