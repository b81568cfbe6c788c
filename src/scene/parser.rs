//! Reads the Rayfile commands into a [`Scene`], checking every rule of the format.
//!
//! The parser reads a command name, then exactly as many arguments as the command takes;
//! a token that starts with `#` always begins the next command, so a command cut short
//! is reported where the next one starts (or where the file ends) rather than eating it.
//! After an error in a command the rest of that command is skipped and checking goes on
//! with the next one, so that one run reports many errors.

use super::commands::Command;
use super::diagnostics::{Diagnostic, Span};
use super::lexer::{Lexer, Token};
use super::model::*;
use crate::base::memory::MemoryShortage;
use glam::Vec3;
use std::path::Path;

/// Stop collecting after this many errors: later ones are usually echoes.
const MAX_ERRORS: usize = 20;

/// Warnings of one kind past this many are summed up in a single warning, so that a
/// generated scene with a million degenerate triangles stays readable (and small).
const MAX_SIMILAR_WARNINGS: usize = 10;

/// How messages name vertices.
const VERTEX: (&str, &str) = ("vertex", "vertices");

/// Kinds of warnings that are counted so that the long runs can be summed up.
#[derive(Clone, Copy)]
enum Warn {
    Twice,
    Energy,
    Degenerate,
    Unused,
}

const WARN_KINDS: usize = 4;

impl Warn {
    /// How the omitted ones are summed up: "N more ...".
    fn plural(self) -> &'static str {
        match self {
            Warn::Twice => "settings given again",
            Warn::Energy => "materials that may return more energy than they receive",
            Warn::Degenerate => "degenerate triangles",
            Warn::Unused => "unused materials",
        }
    }
}

/// Parses a scene's text. `scene_dir` is the folder texture names are relative to.
///
/// Returns the scene (with its warnings) or every error found, in file order. Texture
/// files are not opened here: [`crate::scene::load`] does that.
pub fn parse(source: &str, scene_dir: &Path) -> Result<Scene, Vec<Diagnostic>> {
    let mut p = Parser::new(source, scene_dir);
    p.run();
    p.finish()
}

struct Parser<'a> {
    lexer: Lexer<'a>,
    /// The token looked at but not yet taken.
    peeked: Option<Token<'a>>,
    /// Just past the last token taken: where a missing argument at the end of the file
    /// would have gone.
    end: Span,
    scene_dir: &'a Path,
    settings: Settings,
    textures: Vec<TextureDecl>,
    meshes: Vec<MeshDecl>,
    materials: Vec<Material>,
    material_spans: Vec<Span>,
    material_used: Vec<bool>,
    camera: Option<(CameraDecl, Span)>,
    /// A `#camera` command was read, even if its arguments were wrong.
    camera_seen: bool,
    vertices: Vec<Vertex>,
    shapes: Vec<Shape>,
    /// Last place each setting was given, for "given twice" warnings.
    seen: [Option<Span>; Command::COUNT],
    bidirectional: Option<Span>,
    depository: Option<Span>,
    resolution_span: Option<Span>,
    /// The file was not read to its end because of too many errors.
    stopped: bool,
    errors: Vec<Diagnostic>,
    warnings: Vec<Diagnostic>,
    /// Warnings of each kind so far, and the first one left out.
    warn_counts: [usize; WARN_KINDS],
    warn_first_omitted: [Option<Span>; WARN_KINDS],
}

/// Why reading a command's arguments stopped (the error is already recorded).
struct Abort;

/// A number as written: its value, its token.
type Num<'a> = (f32, Token<'a>);

impl<'a> Parser<'a> {
    fn new(source: &'a str, scene_dir: &'a Path) -> Self {
        Parser {
            lexer: Lexer::new(source),
            peeked: None,
            end: Span { offset: 0, line: 1, col: 1, len: 1 },
            scene_dir,
            settings: Settings::default(),
            textures: Vec::new(),
            meshes: Vec::new(),
            materials: Vec::new(),
            material_spans: Vec::new(),
            material_used: Vec::new(),
            camera: None,
            camera_seen: false,
            vertices: Vec::new(),
            shapes: Vec::new(),
            seen: [None; Command::COUNT],
            bidirectional: None,
            depository: None,
            resolution_span: None,
            stopped: false,
            errors: Vec::new(),
            warnings: Vec::new(),
            warn_counts: [0; WARN_KINDS],
            warn_first_omitted: [None; WARN_KINDS],
        }
    }

    fn peek(&mut self) -> Option<Token<'a>> {
        if self.peeked.is_none() {
            self.peeked = self.lexer.next();
        }
        self.peeked
    }

    /// The next token, taken.
    #[inline]
    fn bump(&mut self) -> Option<Token<'a>> {
        let t = match self.peeked.take() {
            Some(t) => t,
            None => self.lexer.next()?,
        };
        self.end = t.end();
        Some(t)
    }

    fn run(&mut self) {
        while let Some(tok) = self.bump() {
            if self.errors.len() >= MAX_ERRORS {
                self.error(
                    tok.span,
                    format!("too many errors ({MAX_ERRORS}); the rest of the file is not checked"),
                );
                self.stopped = true;
                return;
            }
            let Some(cmd) = Command::lookup(tok.text) else {
                let msg = if tok.text.starts_with('#') {
                    format!("unknown command `{}`", tok.text)
                } else {
                    format!("expected a command (a name starting with `#`), found `{}`", tok.text)
                };
                self.error(tok.span, msg);
                self.skip_to_next_command();
                continue;
            };
            let declared = self.declared();
            if self.command(cmd, tok.span).is_err() {
                self.placeholder(cmd, declared, tok.span);
                self.skip_to_next_command();
            }
        }
    }

    /// How many items of each numbered kind have been declared.
    fn declared(&self) -> [usize; 4] {
        [self.textures.len(), self.materials.len(), self.vertices.len(), self.shapes.len()]
    }

    /// After a declaration failed, stands in for it, so that the numbering of later
    /// items stays as the user wrote it and references to them raise no echo errors.
    /// The scene is refused anyway, so the stand-in's values never matter.
    fn placeholder(&mut self, cmd: Command, before: [usize; 4], span: Span) {
        match cmd {
            Command::Texture if self.textures.len() == before[0] => {
                self.textures.push(TextureDecl { name: String::new(), path: Default::default(), span })
            }
            Command::Material if self.materials.len() == before[1] => {
                let side = SideCoefficients { diffuse: Vec3::ZERO, specular: Vec3::ZERO, exponent: 0.0 };
                self.materials.push(Material {
                    surface: side,
                    emission: Vec3::ZERO,
                    internal: side,
                    transmit_diffuse: Vec3::ZERO,
                    transmit_specular: Vec3::ZERO,
                    transmit_exponent: 0.0,
                    kt: 0.0,
                    ior: 1.0,
                    texture: None,
                });
                self.material_spans.push(span);
                self.material_used.push(true);
            }
            Command::Vertex if self.vertices.len() == before[2] => {
                self.vertices.push(Vertex { position: Vec3::ZERO, normal: Vec3::Z, uv: [0.0; 2] })
            }
            Command::ShapeBox
            | Command::ShapeSphere
            | Command::ShapeSphereLight
            | Command::ShapeTriangle
            | Command::ShapeTriangleLight
            | Command::Mesh
            | Command::MeshLight
                if self.shapes.len() == before[3] =>
            {
                let kind = ShapeKind::Sphere { center: Vec3::ZERO, radius: 1.0 };
                self.push_shape(0, kind, false, span)
            }
            _ => {}
        }
    }

    fn skip_to_next_command(&mut self) {
        while let Some(t) = self.peek() {
            if t.text.starts_with('#') {
                break;
            }
            self.bump();
        }
    }

    fn error(&mut self, span: Span, msg: impl Into<String>) {
        self.errors.push(Diagnostic::error(span, msg));
    }

    /// Records a warning of a counted kind; past [`MAX_SIMILAR_WARNINGS`] of that kind
    /// only the count goes on (and the message is never built).
    fn warn(&mut self, kind: Warn, span: Span, msg: impl FnOnce() -> String) {
        let k = kind as usize;
        self.warn_counts[k] += 1;
        if self.warn_counts[k] <= MAX_SIMILAR_WARNINGS {
            self.warnings.push(Diagnostic::warning(span, msg()));
        } else if self.warn_first_omitted[k].is_none() {
            self.warn_first_omitted[k] = Some(span);
        }
    }

    /// The next argument token of `cmd`, or an error if the command is cut short.
    fn arg(&mut self, cmd: Command, field: &str) -> Result<Token<'a>, Abort> {
        // Take the token first and put a command back: one move on the hot path.
        let next = match self.peeked.take() {
            Some(t) => Some(t),
            None => self.lexer.next(),
        };
        match next {
            Some(t) if !t.text.starts_with('#') => {
                self.end = t.end();
                Ok(t)
            }
            Some(t) => {
                self.peeked = Some(t);
                self.error(
                    t.span,
                    format!(
                        "missing argument `{field}` of {}: found `{}` (usage: {})",
                        cmd.name(),
                        t.text,
                        cmd.usage()
                    ),
                );
                Err(Abort)
            }
            None => {
                let end = self.end;
                self.error(
                    end,
                    format!(
                        "missing argument `{field}` of {}: the file ends (usage: {})",
                        cmd.name(),
                        cmd.usage()
                    ),
                );
                Err(Abort)
            }
        }
    }

    /// Any number, `inf` and overflowing ones included (but not NaN), as an f64.
    fn raw_number(&mut self, cmd: Command, field: &str) -> Result<(f64, Token<'a>), Abort> {
        let tok = self.arg(cmd, field)?;
        match parse_decimal(tok.text) {
            Some(v) if v.is_nan() => {
                self.error(
                    tok.span,
                    format!(
                        "`{field}` of {} must be a number, found `{}` (not a number)",
                        cmd.name(),
                        tok.text
                    ),
                );
                Err(Abort)
            }
            Some(v) => Ok((v, tok)),
            None => {
                self.error(
                    tok.span,
                    format!("expected a number for `{field}` of {}, found `{}`", cmd.name(), tok.text),
                );
                Err(Abort)
            }
        }
    }

    /// A finite number that fits an f32.
    fn number(&mut self, cmd: Command, field: &str) -> Result<Num<'a>, Abort> {
        let (v, tok) = self.raw_number(cmd, field)?;
        if v.is_infinite() {
            self.error(
                tok.span,
                format!("`{field}` of {} must be a finite number, found `{}`", cmd.name(), tok.text),
            );
            return Err(Abort);
        }
        let x = v as f32;
        if x.is_infinite() {
            self.error(
                tok.span,
                format!(
                    "`{field}` of {} is too large: `{}` (the largest magnitude is about 3.4e38)",
                    cmd.name(),
                    tok.text
                ),
            );
            return Err(Abort);
        }
        Ok((x, tok))
    }

    /// A Phong exponent: a number >= 0, where `inf` (or anything too large for an f32)
    /// means a perfect mirror or refraction.
    fn exponent(&mut self, cmd: Command, field: &str) -> Result<f32, Abort> {
        let (v, tok) = self.raw_number(cmd, field)?;
        if v < 0.0 {
            self.error(
                tok.span,
                format!(
                    "exponent `{field}` of {} must be >= 0 (>= 10000 or `inf` for a perfect lobe), found `{}`",
                    cmd.name(),
                    tok.text
                ),
            );
        }
        // f64 -> f32 saturates to infinity, which is the delta lobe it means.
        Ok(v as f32)
    }

    /// An integer: digits with an optional sign, no decimal point or exponent.
    fn integer(&mut self, cmd: Command, field: &str) -> Result<(i64, Span), Abort> {
        let tok = self.arg(cmd, field)?;
        match parse_integer(tok.text) {
            Ok(v) => Ok((v, tok.span)),
            Err(IntError::Overflow) => {
                self.error(tok.span, format!("`{field}` of {} is out of range: `{}`", cmd.name(), tok.text));
                Err(Abort)
            }
            Err(IntError::Invalid) => {
                let hint = if parse_decimal(tok.text).is_some() {
                    " (write it without a decimal point or exponent)"
                } else {
                    ""
                };
                self.error(
                    tok.span,
                    format!(
                        "expected an integer for `{field}` of {}, found `{}`{hint}",
                        cmd.name(),
                        tok.text
                    ),
                );
                Err(Abort)
            }
        }
    }

    /// A count that must be > 0 and at most `max`.
    fn count(&mut self, cmd: Command, field: &str, max: u64) -> Result<u64, Abort> {
        let (v, span) = self.integer(cmd, field)?;
        if v <= 0 {
            self.error(span, format!("`{field}` of {} must be greater than 0, found {v}", cmd.name()));
            return Err(Abort);
        }
        if v as u64 > max {
            self.error(span, format!("`{field}` of {} must be at most {max}, found {v}", cmd.name()));
            return Err(Abort);
        }
        Ok(v as u64)
    }

    /// An index into a list of `len` items declared before.
    fn index(&mut self, cmd: Command, field: &str, what: (&str, &str), len: usize) -> Result<u32, Abort> {
        let (what, plural) = what;
        let (v, span) = self.integer(cmd, field)?;
        if v < 0 || v as u64 >= len as u64 {
            let declared = match len {
                0 => format!("no {what} has been declared before it"),
                1 => format!("only {what} 0 has been declared before it"),
                n => format!("{plural} 0 to {} have been declared before it", n - 1),
            };
            self.error(span, format!("`{field}` of {} refers to {what} {v}, but {declared}", cmd.name()));
            return Err(Abort);
        }
        // `len` comes from a Vec of fewer than 2^32 items of a file that is smaller.
        Ok(v as u32)
    }

    /// Three numbers, with their tokens (so that a check can point at the bad one).
    fn vec3(&mut self, cmd: Command, fields: [&str; 3]) -> Result<(Vec3, [Token<'a>; 3]), Abort> {
        let (x, tx) = self.number(cmd, fields[0])?;
        let (y, ty) = self.number(cmd, fields[1])?;
        let (z, tz) = self.number(cmd, fields[2])?;
        Ok((Vec3::new(x, y, z), [tx, ty, tz]))
    }

    /// Records a setting; warns when it was given before.
    fn setting(&mut self, cmd: Command, span: Span) {
        if let Some(first) = self.seen[cmd as usize].replace(span) {
            self.warn(Warn::Twice, span, || {
                format!("{} is given twice (before on line {}); the later one wins", cmd.name(), first.line)
            });
        }
    }

    fn command(&mut self, cmd: Command, span: Span) -> Result<(), Abort> {
        match cmd {
            Command::N
            | Command::Sw
            | Command::Sh
            | Command::DepthOfField
            | Command::Russian
            | Command::Resolution => self.image_setting(cmd, span),
            Command::Backward | Command::BackAndReg => self.depositories(cmd, span),
            Command::Bidirectional => {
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
                Ok(())
            }
            Command::Texture => {
                let t = self.arg(cmd, "filename")?;
                self.textures.push(TextureDecl {
                    name: t.text.to_string(),
                    path: self.scene_dir.join(t.text),
                    span: t.span,
                });
                Ok(())
            }
            Command::Material => self.material(span),
            Command::Camera => self.camera(span),
            Command::ShapeBox => self.shape_box(span),
            Command::ShapeSphere | Command::ShapeSphereLight => self.sphere(cmd, span),
            Command::Vertex => {
                let (position, _) = self.vec3(cmd, ["px", "py", "pz"])?;
                let (normal, _) = self.vec3(cmd, ["nx", "ny", "nz"])?;
                let (u, _) = self.number(cmd, "tu")?;
                let (v, _) = self.number(cmd, "tv")?;
                self.vertices.push(Vertex { position, normal, uv: [u, v] });
                Ok(())
            }
            Command::ShapeTriangle | Command::ShapeTriangleLight => self.triangle(cmd, span),
            Command::Mesh | Command::MeshLight => self.mesh(cmd, span),
            Command::Translate => {
                let n = self.shapes.len();
                let s = self.index(cmd, "s", ("shape", "shapes"), n)?;
                let (d, _) = self.vec3(cmd, ["dx", "dy", "dz"])?;
                if let Some(shape) = self.shapes.get_mut(s as usize) {
                    shape.translation += d;
                }
                Ok(())
            }
        }
    }

    /// The settings of the image: sampling, lens, roulette and resolution.
    fn image_setting(&mut self, cmd: Command, span: Span) -> Result<(), Abort> {
        match cmd {
            Command::N | Command::Sw | Command::Sh => {
                let v = self.count(cmd, cmd.fields()[0], 1 << 20)? as u32;
                self.setting(cmd, span);
                match cmd {
                    Command::N => self.settings.samples_per_cell = v,
                    Command::Sw => self.settings.strata_x = v,
                    _ => self.settings.strata_y = v,
                }
            }
            Command::DepthOfField => {
                let (fl, ft) = self.number(cmd, "fl")?;
                let (aper, at) = self.number(cmd, "aper")?;
                if fl <= 0.0 {
                    self.error(
                        ft.span,
                        format!("focal distance `fl` of #depthoffield must be > 0, found `{}`", ft.text),
                    );
                }
                if aper <= 0.0 {
                    self.error(
                        at.span,
                        format!("aperture number `aper` of #depthoffield must be > 0, found `{}`", at.text),
                    );
                }
                self.setting(cmd, span);
                self.settings.depth_of_field = Some(DepthOfField { focal_distance: fl, f_number: aper });
            }
            Command::Russian => {
                let (p, pt) = self.number(cmd, "p")?;
                if !(0.0..1.0).contains(&p) {
                    self.error(
                        pt.span,
                        format!("probability `p` of #russian must be in [0, 1), found `{}`", pt.text),
                    );
                }
                self.setting(cmd, span);
                self.settings.russian_roulette = Some(p);
            }
            _ => {
                let w = self.count(cmd, "w", u32::MAX as u64)? as u32;
                let h = self.count(cmd, "h", u32::MAX as u64)? as u32;
                self.setting(cmd, span);
                self.settings.width = w;
                self.settings.height = h;
                self.resolution_span = Some(span);
            }
        }
        Ok(())
    }

    /// `#backward` and `#backandreg`: one setting, which depositories to fill.
    fn depositories(&mut self, cmd: Command, span: Span) -> Result<(), Abort> {
        let width = self.count(cmd, "w", 1 << 16)? as u32;
        let height = self.count(cmd, "h", 1 << 16)? as u32;
        let rays_per_light = self.count(cmd, "r", 1 << 48)?;
        if let Some(b) = self.bidirectional {
            self.error(
                span,
                format!("{} cannot be combined with #bidirectional (line {})", cmd.name(), b.line),
            );
        }
        if let Some(first) = self.depository {
            let name = cmd.name();
            self.warn(Warn::Twice, span, || {
                format!("{name} replaces the depository setting of line {}; the later one wins", first.line)
            });
        }
        self.depository = Some(span);
        self.settings.depositories = Some(DepositorySettings { width, height, rays_per_light });
        self.settings.integrator =
            if cmd == Command::Backward { IntegratorKind::Backward } else { IntegratorKind::BackAndReg };
        Ok(())
    }

    fn shape_box(&mut self, span: Span) -> Result<(), Abort> {
        let cmd = Command::ShapeBox;
        let material = self.material_ref(cmd)?;
        let (center, _) = self.vec3(cmd, ["cx", "cy", "cz"])?;
        let fields = ["lx", "ly", "lz"];
        let (size, st) = self.vec3(cmd, fields)?;
        if let Some(i) = (0..3).find(|&i| !(size[i] > 0.0)) {
            self.error(
                st[i].span,
                format!(
                    "the size `{}` of #shape_box must be > 0 (a box has a positive size on every axis), found `{}`",
                    fields[i], st[i].text
                ),
            );
        }
        self.push_shape(material, ShapeKind::Box { center, size }, false, span);
        Ok(())
    }

    fn sphere(&mut self, cmd: Command, span: Span) -> Result<(), Abort> {
        let material = self.material_ref(cmd)?;
        let (center, _) = self.vec3(cmd, ["cx", "cy", "cz"])?;
        let (radius, rt) = self.number(cmd, "r")?;
        if !(radius > 0.0) {
            self.error(rt.span, format!("the radius `r` of {} must be > 0, found `{}`", cmd.name(), rt.text));
        }
        let light = cmd == Command::ShapeSphereLight;
        self.push_shape(material, ShapeKind::Sphere { center, radius }, light, span);
        Ok(())
    }

    fn camera(&mut self, span: Span) -> Result<(), Abort> {
        let cmd = Command::Camera;
        self.camera_seen = true;
        let (position, _) = self.vec3(cmd, ["x", "y", "z"])?;
        let (towards, tt) = self.vec3(cmd, ["tx", "ty", "tz"])?;
        let (up, ut) = self.vec3(cmd, ["ux", "uy", "uz"])?;
        let (ha, ht) = self.number(cmd, "ha")?;
        let forward = unit(towards);
        let up_dir = unit(up);
        match (forward, up_dir) {
            (None, _) => self.error(tt[0].span, "the `towards` direction (tx ty tz) of #camera is zero"),
            (Some(_), None) => self.error(ut[0].span, "the `up` direction (ux uy uz) of #camera is zero"),
            // The sine of the angle between them: the camera's right vector is their
            // cross product, which must not vanish.
            (Some(f), Some(u)) if f.cross(u).length() < 1e-6 => {
                self.error(ut[0].span, "the `up` direction (ux uy uz) of #camera is parallel to `towards`")
            }
            _ => {}
        }
        if !(ha > 0.0 && ha < std::f32::consts::FRAC_PI_2) {
            self.error(
                ht.span,
                format!(
                    "half height angle `ha` of #camera must be in (0, pi/2) radians, found `{}`",
                    ht.text
                ),
            );
        }
        if let Some((_, first)) = self.camera {
            self.error(
                span,
                format!("a second #camera (the first is on line {}); exactly one is required", first.line),
            );
        }
        let decl = CameraDecl {
            position,
            towards: forward.unwrap_or(Vec3::NEG_Z),
            up: up_dir.unwrap_or(Vec3::Y),
            half_height_angle: ha,
        };
        self.camera.get_or_insert((decl, span));
        Ok(())
    }

    fn triangle(&mut self, cmd: Command, span: Span) -> Result<(), Abort> {
        let material = self.material_ref(cmd)?;
        let n = self.vertices.len();
        let v0 = self.index(cmd, "v0", VERTEX, n)?;
        let v1 = self.index(cmd, "v1", VERTEX, n)?;
        let v2 = self.index(cmd, "v2", VERTEX, n)?;
        let (interp, _) = self.number(cmd, "in")?;
        let vertices = [v0, v1, v2];
        let interpolate_normals = interp > 0.0;
        // The indices were checked against `n` above.
        let vs = vertices.map(|i| self.vertices[i as usize]);
        let area2 = (vs[1].position - vs[0].position).cross(vs[2].position - vs[0].position).length();
        if !(area2 > 0.0) {
            self.warn(Warn::Degenerate, span, || {
                format!("degenerate triangle: vertices {v0}, {v1} and {v2} enclose no area; it is never hit")
            });
        }
        if interpolate_normals && let Some(i) = (0..3).find(|&k| vs[k].normal == Vec3::ZERO) {
            self.error(
                span,
                format!(
                    "{} interpolates normals (`in` > 0), but vertex {} has a zero normal",
                    cmd.name(),
                    vertices[i]
                ),
            );
        }
        let light = cmd == Command::ShapeTriangleLight;
        self.push_shape(material, ShapeKind::Triangle { vertices, interpolate_normals }, light, span);
        Ok(())
    }

    /// `#mesh PATH m in`: the file is named here and read when the world is built.
    fn mesh(&mut self, cmd: Command, span: Span) -> Result<(), Abort> {
        let file = self.arg(cmd, "path")?;
        let material = self.material_ref(cmd)?;
        let (interp, _) = self.number(cmd, "in")?;
        let mesh = self.meshes.len() as u32;
        let (name, path) = (file.text.to_string(), self.scene_dir.join(file.text));
        self.meshes.push(MeshDecl { name, path, span: file.span });
        let kind = ShapeKind::Mesh { mesh, interpolate_normals: interp > 0.0 };
        self.push_shape(material, kind, cmd == Command::MeshLight, span);
        Ok(())
    }

    fn material_ref(&mut self, cmd: Command) -> Result<u32, Abort> {
        let m = self.index(cmd, "m", ("material", "materials"), self.materials.len())?;
        if let Some(used) = self.material_used.get_mut(m as usize) {
            *used = true;
        }
        Ok(m)
    }

    fn push_shape(&mut self, material: u32, kind: ShapeKind, declared_light: bool, span: Span) {
        self.shapes.push(Shape { material, kind, declared_light, translation: Vec3::ZERO, span });
    }

    fn material(&mut self, span: Span) -> Result<(), Abort> {
        let cmd = Command::Material;
        let mut v = [0.0f32; 26];
        for (i, field) in Command::Material.fields()[..26].iter().enumerate() {
            if matches!(*field, "sn" | "in" | "rn") {
                v[i] = self.exponent(cmd, field)?;
                continue;
            }
            let (x, t) = self.number(cmd, field)?;
            // Every field before `kt` but the exponents is a colour.
            let colour = i < 24;
            if colour && x < 0.0 {
                self.error(
                    t.span,
                    format!("colour component `{field}` of #material must be >= 0, found `{}`", t.text),
                );
            }
            if *field == "kt" && !(0.0..=1.0).contains(&x) {
                self.error(
                    t.span,
                    format!("transmission `kt` of #material must be in [0, 1], found `{}`", t.text),
                );
            }
            if *field == "ir" && !(x > 0.0) {
                self.error(
                    t.span,
                    format!("index of refraction `ir` of #material must be > 0, found `{}`", t.text),
                );
            }
            v[i] = x;
        }
        let n = self.textures.len();
        let (tex, ts) = self.integer(cmd, "texid")?;
        let texture = if tex < 0 {
            None
        } else if (tex as u64) < n as u64 {
            Some(tex as u32)
        } else {
            let declared = match n {
                0 => "no texture has been declared before it".to_string(),
                1 => "only texture 0 has been declared before it".to_string(),
                _ => format!("textures 0 to {} have been declared before it", n - 1),
            };
            self.error(
                ts,
                format!("`texid` of #material refers to texture {tex}, but {declared} (use -1 for none)"),
            );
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
            let index = self.materials.len();
            self.warn(Warn::Energy, span, || {
                format!(
                    "material {index} may return more energy than it receives: \
                     (1-kt)(D+S) + kt(rd+rs) reaches {albedo:.3} on a channel"
                )
            });
        }
        self.materials.push(m);
        self.material_spans.push(span);
        self.material_used.push(false);
        Ok(())
    }

    fn finish(mut self) -> Result<Scene, Vec<Diagnostic>> {
        if !self.camera_seen && !self.stopped {
            let end = self.end;
            self.error(
                end,
                format!(
                    "the scene has no #camera; exactly one is required (usage: {})",
                    Command::Camera.usage()
                ),
            );
        }
        if let Some(span) = self.resolution_span
            && let Err(shortage) = check_image_memory(self.settings.width, self.settings.height)
        {
            self.error(span, shortage.to_string());
        }
        let camera = self.camera.map(|(c, _)| c);
        let Some(camera) = camera.filter(|_| self.errors.is_empty()) else {
            if self.errors.is_empty() {
                // Unreachable in practice: a #camera that failed recorded its error.
                let end = self.end;
                self.error(end, "the scene has no valid #camera");
            }
            self.errors.sort_by_key(|d| d.span.offset);
            return Err(self.errors);
        };
        for i in 0..self.material_used.len() {
            if !self.material_used[i] {
                let span = self.material_spans[i];
                self.warn(Warn::Unused, span, || format!("material {i} is never used by a shape"));
            }
        }
        for (k, kind) in [Warn::Twice, Warn::Energy, Warn::Degenerate, Warn::Unused].into_iter().enumerate() {
            if let Some(span) = self.warn_first_omitted[k] {
                let more = self.warn_counts[k] - MAX_SIMILAR_WARNINGS;
                self.warnings.push(Diagnostic::warning(
                    span,
                    format!("{more} more {} from here on are not listed", kind.plural()),
                ));
            }
        }
        self.warnings.sort_by_key(|d| d.span.offset);
        Ok(Scene {
            settings: self.settings,
            textures: self.textures,
            meshes: self.meshes,
            materials: self.materials,
            camera,
            vertices: self.vertices,
            shapes: self.shapes,
            warnings: self.warnings,
        })
    }
}

/// `v` scaled to unit length, or None when it is zero. Dividing by the largest
/// component first keeps huge and tiny vectors from overflowing or underflowing.
fn unit(v: Vec3) -> Option<Vec3> {
    let m = v.abs().max_element();
    (m > 0.0 && m.is_finite()).then(|| (v / m).normalize())
}

/// Exact powers of ten for the decimal fast path.
const POW10: [f64; 16] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15];

/// A decimal number as Rust reads it (`1`, `-2.5`, `.5`, `3e-4`, `inf`, `nan`, ...),
/// or None.
///
/// Plain decimals of up to 15 digits, the bulk of any scene, skip the general parser:
/// mantissa and power of ten are then exact in an f64, so one division is correctly
/// rounded and gives the same value the general parser would.
pub(crate) fn parse_decimal(text: &str) -> Option<f64> {
    fast_decimal(text.as_bytes()).or_else(|| text.parse::<f64>().ok())
}

fn fast_decimal(b: &[u8]) -> Option<f64> {
    let (negative, digits) = match b.first()? {
        b'-' => (true, &b[1..]),
        b'+' => (false, &b[1..]),
        _ => (false, b),
    };
    if digits.is_empty() || digits.len() > 16 {
        return None;
    }
    let mut mantissa = 0u64;
    let mut count = 0usize;
    let mut fraction: Option<usize> = None;
    for &c in digits {
        match c {
            b'0'..=b'9' => {
                mantissa = mantissa * 10 + (c - b'0') as u64;
                count += 1;
            }
            b'.' if fraction.is_none() => fraction = Some(count),
            _ => return None,
        }
    }
    if count == 0 || count > 15 {
        return None;
    }
    let decimals = fraction.map_or(0, |at| count - at);
    let v = mantissa as f64 / POW10[decimals];
    Some(if negative { -v } else { v })
}

enum IntError {
    Invalid,
    Overflow,
}

/// An optionally signed decimal integer.
fn parse_integer(text: &str) -> Result<i64, IntError> {
    let b = text.as_bytes();
    let (negative, digits) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        Some(b'+') => (false, &b[1..]),
        _ => (false, b),
    };
    if digits.is_empty() || !digits.iter().all(u8::is_ascii_digit) {
        return Err(IntError::Invalid);
    }
    let mut v: i64 = 0;
    for &c in digits {
        let d = (c - b'0') as i64;
        // Accumulate negatively so that i64::MIN is reachable.
        v = v.checked_mul(10).and_then(|v| v.checked_sub(d)).ok_or(IntError::Overflow)?;
    }
    if negative { Ok(v) } else { v.checked_neg().ok_or(IntError::Overflow) }
}

/// Bytes a render of a `width x height` image needs at the least: the fixed-point sums
/// (three i128 channels) of its camera samples and of its splats, a copy of the first
/// that the image is made from, the f32 image, and its three channels twice in f32 as
/// they are written. (`render::Keep::bytes_per_pixel` counts the same, and what AOVs
/// and error estimates add; a test holds the two together.)
pub fn image_bytes(width: u32, height: u32) -> u128 {
    const SUMS: u128 = 3 * 16;
    width as u128 * height as u128 * (3 * SUMS + 3 * 4 + 2 * 3 * 4)
}

/// Refuses a resolution whose film would not fit in this machine's memory.
pub fn check_image_memory(width: u32, height: u32) -> Result<(), MemoryShortage> {
    let what = || format!("a {width} x {height} image");
    MemoryShortage::exact(" to render", "").check(what, image_bytes(width, height))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_decimals_agree_with_the_general_parser() {
        for s in [
            "0",
            "-0",
            "1",
            "+1",
            "0.1",
            "-0.5",
            ".5",
            "5.",
            "0.343024",
            "123456789012345",
            "1.00000000000001",
            "0.1234567890123",
            "17",
            "-1",
            "3.14159265358979",
            "0.000000000000001",
        ] {
            let general: f64 = s.parse().unwrap_or(f64::NAN);
            let fast = parse_decimal(s).unwrap_or(f64::NAN);
            assert_eq!(fast.to_bits(), general.to_bits(), "{s}");
        }
        for s in ["", "-", ".", "+.", "1..2", "1.2.3", "x", "1e", "--1", "0x10", "1,5"] {
            assert_eq!(parse_decimal(s), None, "{s:?}");
        }
        assert_eq!(parse_decimal("1e3"), Some(1000.0));
        assert_eq!(parse_decimal("inf"), Some(f64::INFINITY));
    }

    #[test]
    fn integers() {
        assert!(matches!(parse_integer("42"), Ok(42)));
        assert!(matches!(parse_integer("-1"), Ok(-1)));
        assert!(matches!(parse_integer("+7"), Ok(7)));
        assert!(matches!(parse_integer("-9223372036854775808"), Ok(i64::MIN)));
        assert!(matches!(parse_integer("9223372036854775808"), Err(IntError::Overflow)));
        for s in ["", "-", "1.0", "1e3", " 1", "x"] {
            assert!(matches!(parse_integer(s), Err(IntError::Invalid)), "{s:?}");
        }
    }
}
