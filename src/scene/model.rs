//! The scene as the file describes it: settings, materials, textures, vertices, shapes.
//!
//! This is the validated model, before any acceleration structure is built. All
//! references between items are checked indices.

use super::diagnostics::{Diagnostic, Span};
use glam::Vec3;
use std::path::PathBuf;

pub use crate::base::Rgb;

/// Exponents at or above this value are perfect (delta) mirrors or refractions.
pub const DELTA_EXPONENT: f32 = 10000.0;

/// The light-transport algorithms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegratorKind {
    /// Forward path tracing with next-event estimation (the default).
    Regular,
    /// `#backward w h r`: light tracing into per-shape depositories.
    Backward,
    /// `#backandreg w h r`: caustic depositories plus regular path tracing.
    BackAndReg,
    /// `#bidirectional`.
    Bidirectional,
}

impl IntegratorKind {
    /// Every integrator.
    pub const ALL: [IntegratorKind; 4] = [
        IntegratorKind::Regular,
        IntegratorKind::Backward,
        IntegratorKind::BackAndReg,
        IntegratorKind::Bidirectional,
    ];

    /// The integrator's name, as `--integrator` and `--stats` spell it.
    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::Regular => "regular",
            IntegratorKind::Backward => "backward",
            IntegratorKind::BackAndReg => "backandreg",
            IntegratorKind::Bidirectional => "bidirectional",
        }
    }

    /// Whether it fills depositories in light passes (`#backward`, `#backandreg`).
    pub fn uses_depositories(self) -> bool {
        matches!(self, IntegratorKind::Backward | IntegratorKind::BackAndReg)
    }
}

/// A name that is not an integrator's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown integrator `{0}`: use regular, backward, backandreg or bidirectional")]
pub struct UnknownIntegrator(pub String);

impl std::str::FromStr for IntegratorKind {
    type Err = UnknownIntegrator;
    fn from_str(s: &str) -> Result<Self, UnknownIntegrator> {
        IntegratorKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownIntegrator(s.to_string()))
    }
}

/// The numbers of `#backward` and `#backandreg`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DepositorySettings {
    /// Depository texels across.
    pub width: u32,
    /// Depository texels down.
    pub height: u32,
    /// Light paths shot from each light.
    pub rays_per_light: u64,
}

impl DepositorySettings {
    /// What a depository integrator chosen on the command line uses when the scene
    /// gives no `#backward` or `#backandreg`.
    pub const DEFAULT: DepositorySettings =
        DepositorySettings { width: 128, height: 128, rays_per_light: 1_000_000 };
}

/// The thin lens of `#depthoffield fl aper`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthOfField {
    /// Distance of the plane in focus along the view direction.
    pub focal_distance: f32,
    /// The f-number: the aperture's diameter is `focal_distance / f_number`.
    pub f_number: f32,
}

/// Every setting command, with the syntax's defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// `#N`: samples per stratification cell.
    pub samples_per_cell: u32,
    /// `#SW`: stratification cells across a pixel.
    pub strata_x: u32,
    /// `#SH`: stratification cells down a pixel.
    pub strata_y: u32,
    /// `#depthoffield`, if any.
    pub depth_of_field: Option<DepthOfField>,
    /// `#russian p`: probability that a path ends after each scattering event.
    pub russian_roulette: Option<f32>,
    /// `#resolution w h`.
    pub width: u32,
    /// `#resolution w h`.
    pub height: u32,
    /// The integrator that the settings choose.
    pub integrator: IntegratorKind,
    /// The numbers of the last `#backward` or `#backandreg`.
    pub depositories: Option<DepositorySettings>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            samples_per_cell: 1,
            strata_x: 1,
            strata_y: 1,
            depth_of_field: None,
            russian_roulette: None,
            width: 320,
            height: 240,
            integrator: IntegratorKind::Regular,
            depositories: None,
        }
    }
}

impl Settings {
    /// Samples per pixel: N x SW x SH.
    pub fn samples_per_pixel(&self) -> u64 {
        self.samples_per_cell as u64 * self.strata_x as u64 * self.strata_y as u64
    }
}

/// One side's reflection coefficients (surface or internal).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SideCoefficients {
    /// Diffuse colour D.
    pub diffuse: Rgb,
    /// Specular colour S.
    pub specular: Rgb,
    /// Phong exponent n (>= 10000 or infinite: perfect mirror).
    pub exponent: f32,
}

/// A `#material` declaration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// `sd ss sn`: the side the normal points to.
    pub surface: SideCoefficients,
    /// `er eg eb`: emitted radiance.
    pub emission: Rgb,
    /// `id is in`: the other side.
    pub internal: SideCoefficients,
    /// `rd`: diffuse transmission colour.
    pub transmit_diffuse: Rgb,
    /// `rs`: specular transmission colour.
    pub transmit_specular: Rgb,
    /// `rn`: exponent of the refraction lobe.
    pub transmit_exponent: f32,
    /// `kt`: the share of transmission.
    pub kt: f32,
    /// `ir`: index of refraction of the inside relative to the outside.
    pub ior: f32,
    /// `texid`, when non-negative.
    pub texture: Option<u32>,
}

impl Material {
    /// Whether the material emits light.
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }

    /// Whether a side reflects, or the material transmits, through a perfect mirror or
    /// refraction (an exponent of at least [`DELTA_EXPONENT`] with some weight): light
    /// that leaves it forms caustics that no connection to the camera can find.
    pub fn has_delta_lobe(&self) -> bool {
        let mirror = |s: &SideCoefficients| {
            (1.0 - self.kt) * s.specular.max_element() > 0.0 && s.exponent >= DELTA_EXPONENT
        };
        let refraction =
            self.kt * self.transmit_specular.max_element() > 0.0 && self.transmit_exponent >= DELTA_EXPONENT;
        mirror(&self.surface) || mirror(&self.internal) || refraction
    }

    /// The largest fraction of energy a side may return, per channel:
    /// (1-kt)(D+S) + kt(rd+rs), the worse of both sides.
    pub fn max_albedo(&self) -> f32 {
        let t = self.kt * (self.transmit_diffuse + self.transmit_specular);
        let side = |s: &SideCoefficients| ((1.0 - self.kt) * (s.diffuse + s.specular) + t).max_element();
        side(&self.surface).max(side(&self.internal))
    }
}

/// A `#vertex` declaration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vertex {
    /// Position.
    pub position: Vec3,
    /// Normal, used when a triangle interpolates normals (not normalised).
    pub normal: Vec3,
    /// Texture coordinates; (0, 0) is the image's bottom-left corner.
    pub uv: [f32; 2],
}

/// The geometry of a shape, before translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShapeKind {
    /// `#shape_sphere` or `#shape_spherelight`.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius (> 0).
        radius: f32,
    },
    /// `#shape_box`: axis-aligned.
    Box {
        /// Centre.
        center: Vec3,
        /// Full edge lengths (> 0).
        size: Vec3,
    },
    /// `#mesh` or `#meshlight`: a triangle mesh from a file, as one shape.
    Mesh {
        /// Index into [`Scene::meshes`].
        mesh: u32,
        /// Interpolate the vertex normals (`in` > 0): the file's, or smooth ones made
        /// from the faces when it has none.
        interpolate_normals: bool,
    },
    /// `#shape_triangle` or `#shape_trianglelight`.
    Triangle {
        /// Indices into [`Scene::vertices`].
        vertices: [u32; 3],
        /// Interpolate the vertex normals (`in` > 0).
        interpolate_normals: bool,
    },
}

/// A shape declaration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shape {
    /// Index into [`Scene::materials`].
    pub material: u32,
    /// Geometry.
    pub kind: ShapeKind,
    /// Declared with a `*light` command.
    pub declared_light: bool,
    /// Sum of all `#translate` offsets applied to it.
    pub translation: Vec3,
    /// Where it was declared.
    pub span: Span,
}

/// A `#texture` declaration.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureDecl {
    /// The file name as written.
    pub name: String,
    /// Resolved against the scene file's folder.
    pub path: PathBuf,
    /// Where it was declared.
    pub span: Span,
}

/// A `#mesh` or `#meshlight` file.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshDecl {
    /// The file name as written.
    pub name: String,
    /// Resolved against the scene file's folder.
    pub path: PathBuf,
    /// Where it was declared.
    pub span: Span,
}

/// `#camera`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraDecl {
    /// Eye position.
    pub position: Vec3,
    /// View direction, scaled to unit length.
    pub towards: Vec3,
    /// Approximate up, scaled to unit length, not parallel to `towards`.
    pub up: Vec3,
    /// Half the vertical field of view, in radians.
    pub half_height_angle: f32,
}

/// A parsed, validated scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Settings, with defaults for what the file leaves out.
    pub settings: Settings,
    /// Textures, in declaration order.
    pub textures: Vec<TextureDecl>,
    /// Mesh files, in declaration order (one per `#mesh` or `#meshlight`).
    pub meshes: Vec<MeshDecl>,
    /// Materials, in declaration order.
    pub materials: Vec<Material>,
    /// The camera.
    pub camera: CameraDecl,
    /// Vertices, in declaration order.
    pub vertices: Vec<Vertex>,
    /// Shapes, in declaration order.
    pub shapes: Vec<Shape>,
    /// Warnings found while parsing.
    pub warnings: Vec<Diagnostic>,
}

impl Scene {
    /// Number of shapes whose material emits.
    pub fn light_count(&self) -> usize {
        self.shapes.iter().filter(|s| self.materials[s.material as usize].is_emissive()).count()
    }

    /// The corners of a box around every shape, after translation. `mesh_bounds(k)`
    /// gives the box of mesh file `k` as read (None: not loaded, the mesh is left out).
    pub fn bounds(&self, mesh_bounds: &dyn Fn(u32) -> Option<(Vec3, Vec3)>) -> Option<(Vec3, Vec3)> {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for s in &self.shapes {
            let (a, b) = match s.kind {
                ShapeKind::Sphere { center, radius } => (center - radius, center + radius),
                ShapeKind::Box { center, size } => (center - size * 0.5, center + size * 0.5),
                ShapeKind::Triangle { vertices, .. } => {
                    let p = vertices.map(|v| self.vertices[v as usize].position);
                    (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
                }
                ShapeKind::Mesh { mesh, .. } => match mesh_bounds(mesh) {
                    Some(b) => b,
                    None => continue,
                },
            };
            lo = lo.min(a + s.translation);
            hi = hi.max(b + s.translation);
        }
        (lo.x <= hi.x).then_some((lo, hi))
    }
}
