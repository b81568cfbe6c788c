//! Reads the Rayfile commands into a [`Scene`], checking every rule of the format.

use super::diagnostics::{Diagnostic, Span};
use super::lexer::{Lexer, Token};
use super::model::*;
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

/// Stop collecting after this many errors: later ones are usually echoes.
const MAX_ERRORS: usize = 20;

/// Every command of the format and the number of arguments it takes.
pub const COMMANDS: &[(&str, usize)] = &[
    ("#N", 1),
    ("#SW", 1),
    ("#SH", 1),
    ("#depthoffield", 2),
    ("#russian", 1),
    ("#resolution", 2),
    ("#backward", 3),
    ("#bidirectional", 0),
    ("#backandreg", 3),
    ("#texture", 1),
    ("#material", 27),
    ("#camera", 10),
    ("#shape_box", 7),
    ("#shape_sphere", 5),
    ("#shape_spherelight", 5),
    ("#vertex", 8),
    ("#shape_triangle", 5),
    ("#shape_trianglelight", 5),
    ("#translate", 4),
];

/// Names of the 27 numbers of `#material`, in order.
const MATERIAL_FIELDS: [&str; 27] = [
    "sdr", "sdg", "sdb", "ssr", "ssg", "ssb", "sn", "er", "eg", "eb", "idr", "idg", "idb", "isr", "isg",
    "isb", "in", "rdr", "rdg", "rdb", "rsr", "rsg", "rsb", "rn", "kt", "ir", "texid",
];

/// Parses a scene's text. `scene_dir` is the folder texture names are relative to.
///
/// Returns the scene (with its warnings) or every error found, in file order.
pub fn parse(source: &str, scene_dir: &Path) -> Result<Scene, Vec<Diagnostic>> {
    let mut p = Parser::new(source, scene_dir);
    p.run();
    p.finish()
}

struct Parser<'a> {
    lexer: std::iter::Peekable<Lexer<'a>>,
    end: Span,
    scene_dir: &'a Path,
    settings: Settings,
    textures: Vec<TextureDecl>,
    materials: Vec<Material>,
    material_spans: Vec<Span>,
    material_used: Vec<bool>,
    camera: Option<(CameraDecl, Span)>,
    vertices: Vec<Vertex>,
    shapes: Vec<Shape>,
    /// First place each setting was given, for "given twice" warnings.
    seen: HashMap<&'static str, Span>,
    bidirectional: Option<Span>,
    depository: Option<Span>,
    resolution_span: Option<Span>,
    errors: Vec<Diagnostic>,
    warnings: Vec<Diagnostic>,
}

/// Why reading a command's arguments stopped.
struct Abort;

impl<'a> Parser<'a> {
    fn new(source: &'a str, scene_dir: &'a Path) -> Self {
        let lexer = Lexer::new(source);
        let end = lexer.end_span();
        Parser {
            lexer: lexer.peekable(),
            end,
            scene_dir,
            settings: Settings::default(),
            textures: Vec::new(),
            materials: Vec::new(),
            material_spans: Vec::new(),
            material_used: Vec::new(),
            camera: None,
            vertices: Vec::new(),
            shapes: Vec::new(),
            seen: HashMap::new(),
            bidirectional: None,
            depository: None,
            resolution_span: None,
            errors: Vec::new(),
            warnings: Vec::new(),
        }
    }

    fn run(&mut self) {
        while let Some(tok) = self.lexer.next() {
            if self.errors.len() >= MAX_ERRORS {
                return;
            }
            let Some(&(name, arity)) = COMMANDS.iter().find(|(n, _)| *n == tok.text) else {
                let msg = if tok.text.starts_with('#') {
                    format!("unknown command `{}`", tok.text)
                } else {
                    format!("expected a command (a name starting with `#`), found `{}`", tok.text)
                };
                self.errors.push(Diagnostic::error(tok.span, msg));
                self.skip_to_next_command();
                continue;
            };
            if self.command(name, arity, tok).is_err() {
                self.skip_to_next_command();
            }
        }
    }

    fn skip_to_next_command(&mut self) {
        while let Some(t) = self.lexer.peek() {
            if t.text.starts_with('#') {
                break;
            }
            self.lexer.next();
        }
    }

    fn error(&mut self, span: Span, msg: impl Into<String>) {
        self.errors.push(Diagnostic::error(span, msg));
    }

    /// The next argument token of `cmd`, or an error if the command is cut short.
    fn arg(&mut self, cmd: &str, field: &str) -> Result<Token<'a>, Abort> {
        match self.lexer.peek() {
            Some(t) if !t.text.starts_with('#') => Ok(self.lexer.next().expect("peeked token")),
            Some(t) => {
                let t = *t;
                self.error(
                    t.span,
                    format!("missing argument `{field}` of {cmd}: found the command `{}`", t.text),
                );
                Err(Abort)
            }
            None => {
                let end = self.end;
                self.error(end, format!("missing argument `{field}` of {cmd}: the file ends"));
                Err(Abort)
            }
        }
    }

    /// A finite number.
    fn number(&mut self, cmd: &str, field: &str) -> Result<(f32, Span), Abort> {
        let (v, span) = self.raw_number(cmd, field)?;
        if !v.is_finite() {
            self.error(span, format!("`{field}` of {cmd} must be a finite number, found `{v}`"));
            return Err(Abort);
        }
        Ok((v, span))
    }

    /// A number that may also be `inf` (Phong exponents), never negative.
    fn exponent(&mut self, cmd: &str, field: &str) -> Result<f32, Abort> {
        let (v, span) = self.raw_number(cmd, field)?;
        if v.is_nan() || v < 0.0 {
            self.error(span, format!("exponent `{field}` of {cmd} must be >= 0 (or `inf`), found `{v}`"));
        }
        Ok(v)
    }

    fn raw_number(&mut self, cmd: &str, field: &str) -> Result<(f32, Span), Abort> {
        let tok = self.arg(cmd, field)?;
        match tok.text.parse::<f64>() {
            Ok(v) if v.is_nan() => {
                self.error(tok.span, format!("`{field}` of {cmd} is not a number (`{}`)", tok.text));
                Err(Abort)
            }
            Ok(v) if v.is_finite() && (v as f32).is_infinite() => {
                self.error(tok.span, format!("`{field}` of {cmd} is out of range: `{}`", tok.text));
                Err(Abort)
            }
            Ok(v) => Ok((v as f32, tok.span)),
            Err(_) => {
                self.error(
                    tok.span,
                    format!("expected a number for `{field}` of {cmd}, found `{}`", tok.text),
                );
                Err(Abort)
            }
        }
    }

    /// An integer (digits with an optional sign).
    fn integer(&mut self, cmd: &str, field: &str) -> Result<(i64, Span), Abort> {
        let tok = self.arg(cmd, field)?;
        let digits = tok.text.strip_prefix(['+', '-']).unwrap_or(tok.text);
        let ok = !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit());
        match tok.text.parse::<i64>() {
            Ok(v) if ok => Ok((v, tok.span)),
            _ if ok => {
                self.error(tok.span, format!("`{field}` of {cmd} is out of range: `{}`", tok.text));
                Err(Abort)
            }
            _ => {
                self.error(
                    tok.span,
                    format!("expected an integer for `{field}` of {cmd}, found `{}`", tok.text),
                );
                Err(Abort)
            }
        }
    }

    /// A count that must be > 0 and fit `max`.
    fn count(&mut self, cmd: &str, field: &str, max: u64) -> Result<u64, Abort> {
        let (v, span) = self.integer(cmd, field)?;
        if v <= 0 {
            self.error(span, format!("`{field}` of {cmd} must be greater than 0, found {v}"));
            return Err(Abort);
        }
        if v as u64 > max {
            self.error(span, format!("`{field}` of {cmd} must be at most {max}, found {v}"));
            return Err(Abort);
        }
        Ok(v as u64)
    }

    /// An index into a list of `len` items declared before.
    fn index(&mut self, cmd: &str, field: &str, what: &str, len: usize) -> Result<u32, Abort> {
        let (v, span) = self.integer(cmd, field)?;
        if v < 0 || v as u64 >= len as u64 {
            let declared = match len {
                0 => format!("no {what} has been declared before it"),
                1 => format!("only {what} 0 has been declared before it"),
                n => format!("{what}s 0 to {} have been declared before it", n - 1),
            };
            self.error(span, format!("`{field}` of {cmd} refers to {what} {v}, but {declared}"));
            return Err(Abort);
        }
        Ok(v as u32)
    }

    fn vec3(&mut self, cmd: &str, fields: [&str; 3]) -> Result<(Vec3, Span), Abort> {
        let (x, span) = self.number(cmd, fields[0])?;
        let (y, _) = self.number(cmd, fields[1])?;
        let (z, _) = self.number(cmd, fields[2])?;
        Ok((Vec3::new(x, y, z), span))
    }

    /// Records a setting; warns when it was given before.
    fn setting(&mut self, name: &'static str, span: Span) {
        if let Some(first) = self.seen.insert(name, span) {
            self.warnings.push(Diagnostic::warning(
                span,
                format!("{name} is given twice (first on line {}); the later one wins", first.line),
            ));
        }
    }

    fn command(&mut self, cmd: &'static str, _arity: usize, tok: Token<'a>) -> Result<(), Abort> {
        let span = tok.span;
        match cmd {
            "#N" | "#SW" | "#SH" => {
                let v = self.count(cmd, "n", 1 << 20)? as u32;
                self.setting(cmd, span);
                match cmd {
                    "#N" => self.settings.samples_per_cell = v,
                    "#SW" => self.settings.strata_x = v,
                    _ => self.settings.strata_y = v,
                }
            }
            "#depthoffield" => {
                let (fl, fs) = self.number(cmd, "fl")?;
                let (aper, aspan) = self.number(cmd, "aper")?;
                if fl <= 0.0 {
                    self.error(fs, format!("focal distance `fl` of {cmd} must be > 0, found {fl}"));
                }
                if aper <= 0.0 {
                    self.error(aspan, format!("aperture number `aper` of {cmd} must be > 0, found {aper}"));
                }
                self.setting(cmd, span);
                self.settings.depth_of_field = Some(DepthOfField { focal_distance: fl, f_number: aper });
            }
            "#russian" => {
                let (p, ps) = self.number(cmd, "p")?;
                if !(0.0..1.0).contains(&p) {
                    self.error(ps, format!("probability `p` of {cmd} must be in [0, 1), found {p}"));
                }
                self.setting(cmd, span);
                self.settings.russian_roulette = Some(p);
            }
            "#resolution" => {
                let w = self.count(cmd, "w", u32::MAX as u64)? as u32;
                let h = self.count(cmd, "h", u32::MAX as u64)? as u32;
                self.setting(cmd, span);
                self.settings.width = w;
                self.settings.height = h;
                self.resolution_span = Some(span);
            }
            "#backward" | "#backandreg" => {
                let width = self.count(cmd, "w", 1 << 16)? as u32;
                let height = self.count(cmd, "h", 1 << 16)? as u32;
                let rays_per_light = self.count(cmd, "r", 1 << 48)?;
                if let Some(b) = self.bidirectional {
                    self.error(
                        span,
                        format!("{cmd} cannot be combined with #bidirectional (line {})", b.line),
                    );
                }
                if let Some(first) = self.depository {
                    self.warnings.push(Diagnostic::warning(
                        span,
                        format!(
                            "{cmd} replaces the depository setting of line {}; the later one wins",
                            first.line
                        ),
                    ));
                } else {
                    self.seen.insert(cmd, span);
                }
                self.depository = Some(span);
                let d = DepositorySettings { width, height, rays_per_light };
                self.settings.integrator = if cmd == "#backward" {
                    IntegratorKind::Backward(d)
                } else {
                    IntegratorKind::BackAndReg(d)
                };
            }
            "#bidirectional" => {
                if let Some(d) = self.depository {
                    self.error(
                        span,
                        format!(
                            "#bidirectional cannot be combined with #backward or #backandreg (line {})",
                            d.line
                        ),
                    );
                }
                self.setting(cmd, span);
                self.bidirectional = Some(span);
                self.settings.integrator = IntegratorKind::Bidirectional;
            }
            "#texture" => {
                let t = self.arg(cmd, "filename")?;
                self.textures.push(TextureDecl {
                    name: t.text.to_string(),
                    path: self.scene_dir.join(t.text),
                    span: t.span,
                });
            }
            "#material" => self.material(span)?,
            "#camera" => {
                let (position, _) = self.vec3(cmd, ["x", "y", "z"])?;
                let (towards, ts) = self.vec3(cmd, ["tx", "ty", "tz"])?;
                let (up, us) = self.vec3(cmd, ["ux", "uy", "uz"])?;
                let (ha, hs) = self.number(cmd, "ha")?;
                if towards.length_squared() == 0.0 || !towards.length_squared().is_normal() {
                    self.error(ts, "the `towards` direction of #camera is zero");
                } else if up.normalize_or_zero().cross(towards.normalize()).length() < 1e-6 {
                    self.error(us, "the `up` direction of #camera is zero or parallel to `towards`");
                }
                if !(ha > 0.0 && ha < std::f32::consts::FRAC_PI_2) {
                    self.error(
                        hs,
                        format!("half height angle `ha` of #camera must be in (0, pi/2) radians, found {ha}"),
                    );
                }
                if let Some((_, first)) = self.camera {
                    self.error(
                        span,
                        format!(
                            "a second #camera (the first is on line {}); exactly one is required",
                            first.line
                        ),
                    );
                }
                let decl = CameraDecl { position, towards, up, half_height_angle: ha };
                self.camera.get_or_insert((decl, span));
            }
            "#shape_box" => {
                let material = self.material_ref(cmd)?;
                let (center, _) = self.vec3(cmd, ["cx", "cy", "cz"])?;
                let (size, ss) = self.vec3(cmd, ["lx", "ly", "lz"])?;
                if size.min_element() <= 0.0 {
                    self.error(
                        ss,
                        format!(
                            "the size of #shape_box must be > 0 on every axis, found ({}, {}, {})",
                            size.x, size.y, size.z
                        ),
                    );
                }
                self.push_shape(material, ShapeKind::Box { center, size }, false, span);
            }
            "#shape_sphere" | "#shape_spherelight" => {
                let material = self.material_ref(cmd)?;
                let (center, _) = self.vec3(cmd, ["cx", "cy", "cz"])?;
                let (radius, rs) = self.number(cmd, "r")?;
                if radius <= 0.0 {
                    self.error(rs, format!("the radius of {cmd} must be > 0, found {radius}"));
                }
                self.push_shape(material, ShapeKind::Sphere { center, radius }, cmd.ends_with("light"), span);
            }
            "#vertex" => {
                let (position, _) = self.vec3(cmd, ["px", "py", "pz"])?;
                let (normal, _) = self.vec3(cmd, ["nx", "ny", "nz"])?;
                let (u, _) = self.number(cmd, "tu")?;
                let (v, _) = self.number(cmd, "tv")?;
                self.vertices.push(Vertex { position, normal, uv: [u, v] });
            }
            "#shape_triangle" | "#shape_trianglelight" => {
                let material = self.material_ref(cmd)?;
                let n = self.vertices.len();
                let v0 = self.index(cmd, "v0", "vertex", n)?;
                let v1 = self.index(cmd, "v1", "vertex", n)?;
                let v2 = self.index(cmd, "v2", "vertex", n)?;
                let (interp, _) = self.number(cmd, "in")?;
                let vertices = [v0, v1, v2];
                let interpolate_normals = interp > 0.0;
                let p = vertices.map(|i| self.vertices[i as usize].position);
                let area2 = (p[1] - p[0]).cross(p[2] - p[0]).length();
                if !(area2 > 0.0) {
                    self.warnings.push(Diagnostic::warning(
                        span,
                        format!(
                            "degenerate triangle (vertices {v0}, {v1}, {v2} enclose no area); it is never hit"
                        ),
                    ));
                }
                if interpolate_normals {
                    for i in vertices {
                        let nrm = self.vertices[i as usize].normal;
                        if !(nrm.length_squared() > 0.0) || !nrm.length_squared().is_finite() {
                            self.error(
                                span,
                                format!("{cmd} interpolates normals, but vertex {i} has a zero normal"),
                            );
                            break;
                        }
                    }
                }
                self.push_shape(
                    material,
                    ShapeKind::Triangle { vertices, interpolate_normals },
                    cmd.ends_with("light"),
                    span,
                );
            }
            "#translate" => {
                let n = self.shapes.len();
                let s = self.index(cmd, "s", "shape", n)?;
                let (d, _) = self.vec3(cmd, ["dx", "dy", "dz"])?;
                self.shapes[s as usize].translation += d;
            }
            _ => unreachable!("every command of COMMANDS is handled"),
        }
        Ok(())
    }

    fn material_ref(&mut self, cmd: &str) -> Result<u32, Abort> {
        let m = self.index(cmd, "m", "material", self.materials.len())?;
        self.material_used[m as usize] = true;
        Ok(m)
    }

    fn push_shape(&mut self, material: u32, kind: ShapeKind, declared_light: bool, span: Span) {
        self.shapes.push(Shape { material, kind, declared_light, translation: Vec3::ZERO, span });
    }

    fn material(&mut self, span: Span) -> Result<(), Abort> {
        const CMD: &str = "#material";
        let mut v = [0.0f32; 26];
        for (i, field) in MATERIAL_FIELDS[..26].iter().enumerate() {
            let exponent = matches!(*field, "sn" | "in" | "rn");
            if exponent {
                v[i] = self.exponent(CMD, field)?;
            } else {
                let (x, s) = self.number(CMD, field)?;
                let colour = i < 24;
                if colour && x < 0.0 {
                    self.error(s, format!("colour component `{field}` of #material must be >= 0, found {x}"));
                }
                if *field == "kt" && !(0.0..=1.0).contains(&x) {
                    self.error(s, format!("transmission `kt` of #material must be in [0, 1], found {x}"));
                }
                if *field == "ir" && x <= 0.0 {
                    self.error(s, format!("index of refraction `ir` of #material must be > 0, found {x}"));
                }
                v[i] = x;
            }
        }
        let n = self.textures.len();
        let (tex, ts) = self.integer(CMD, "texid")?;
        let texture = if tex < 0 {
            None
        } else if (tex as u64) < n as u64 {
            Some(tex as u32)
        } else {
            let declared = if n == 0 {
                "no texture has been declared before it".to_string()
            } else {
                format!("textures 0 to {} have been declared before it", n - 1)
            };
            self.error(ts, format!("`texid` of #material refers to texture {tex}, but {declared}"));
            return Err(Abort);
        };
        let rgb = |i: usize| Vec3::new(v[i], v[i + 1], v[i + 2]);
        let m = Material {
            surface: SideCoefficients { diffuse: rgb(0), specular: rgb(3), exponent: v[6] },
            emission: rgb(7),
            internal: SideCoefficients { diffuse: rgb(10), specular: rgb(13), exponent: v[16] },
            transmit_diffuse: rgb(17),
            transmit_specular: rgb(20),
            transmit_exponent: v[23],
            kt: v[24],
            ior: v[25],
            texture,
        };
        let albedo = m.max_albedo();
        if albedo > 1.0 {
            self.warnings.push(Diagnostic::warning(
                span,
                format!(
                    "material {} may return more energy than it receives (albedo up to {albedo})",
                    self.materials.len()
                ),
            ));
        }
        self.materials.push(m);
        self.material_spans.push(span);
        self.material_used.push(false);
        Ok(())
    }

    fn finish(mut self) -> Result<Scene, Vec<Diagnostic>> {
        if self.camera.is_none() && self.errors.is_empty() {
            let end = self.end;
            self.error(end, "the scene has no #camera; exactly one is required");
        }
        if let Some(span) = self.resolution_span
            && let Err(msg) = check_image_memory(self.settings.width, self.settings.height)
        {
            self.error(span, msg);
        }
        if !self.errors.is_empty() {
            self.errors.sort_by_key(|d| d.span.offset);
            return Err(self.errors);
        }
        for (i, used) in self.material_used.iter().enumerate() {
            if !used {
                self.warnings
                    .push(Diagnostic::warning(self.material_spans[i], format!("material {i} is never used")));
            }
        }
        self.warnings.sort_by_key(|d| d.span.offset);
        let (camera, _) = self.camera.expect("checked above");
        Ok(Scene {
            settings: self.settings,
            textures: self.textures,
            materials: self.materials,
            camera,
            vertices: self.vertices,
            shapes: self.shapes,
            warnings: self.warnings,
        })
    }
}

/// Bytes the film of a `width x height` image needs while rendering: f64 sums of
/// three channels plus the f32 image written at the end.
pub fn image_bytes(width: u32, height: u32) -> u128 {
    width as u128 * height as u128 * (3 * 8 + 3 * 4)
}

/// Refuses a resolution whose film would not fit in this machine's memory.
pub fn check_image_memory(width: u32, height: u32) -> Result<(), String> {
    let need = image_bytes(width, height);
    let have = available_memory();
    if need > have as u128 {
        return Err(format!(
            "a {width} x {height} image needs {} of memory to render, but only {} is available",
            human_bytes(need),
            human_bytes(have as u128)
        ));
    }
    Ok(())
}

/// Memory the program may use: what the system reports as available, or 8 GiB if it
/// cannot tell.
pub fn available_memory() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map_or(8 << 30, |kib| kib.saturating_mul(1024))
}

/// `1536` -> `1.5 KiB`.
pub fn human_bytes(n: u128) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = n as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 { format!("{n} bytes") } else { format!("{v:.1} {}", units[u]) }
}
