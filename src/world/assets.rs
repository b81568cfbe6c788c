//! The files a scene names, read and decoded: what building its world needs besides
//! the scene itself.

use crate::material::texture::Texture;
use crate::mesh::{MeshData, MeshError, MeshFormat};
use crate::scene::{Diagnostic, MeshDecl, SceneError, SceneFile, ShapeKind};
use glam::Vec3;
use std::path::Path;
use std::sync::Arc;

/// The decoded files of a scene.
#[derive(Clone, Debug, Default)]
pub struct Assets {
    /// Textures, indexed like the scene's `#texture` declarations (shared with every
    /// world built from them rather than copied).
    pub textures: Arc<[Texture]>,
    /// Meshes, indexed like the scene's mesh files, ready for their shape: unit vertex
    /// normals when it interpolates them (the file's, or smooth ones made from its
    /// faces), none when it does not.
    pub meshes: Vec<Arc<MeshData>>,
    /// FNV-1a hash of each mesh file's bytes, so checkpoints can tell an edited mesh.
    pub mesh_hashes: Vec<u64>,
    /// What loading noticed (statements of a mesh file that were ignored, empty
    /// meshes), at the command that names the file.
    pub warnings: Vec<Diagnostic>,
}

impl Assets {
    /// Reads and decodes every file `file` names; each one that fails is an error at
    /// the command that names it.
    pub fn load(file: &SceneFile) -> Result<Assets, SceneError> {
        let scene = &file.scene;
        let mut textures = Vec::with_capacity(scene.textures.len());
        let mut errors = Vec::new();
        for t in &scene.textures {
            match Texture::load(&t.path) {
                Ok(tex) => textures.push(tex),
                Err(e) => errors.push(Diagnostic::error(
                    t.span,
                    format!("cannot load texture `{}` (resolved to `{}`): {e}", t.name, t.path.display()),
                )),
            }
        }
        let mut assets = Assets::default();
        // Which mesh files are read with normals to interpolate.
        let mut interpolated = vec![false; scene.meshes.len()];
        for s in &scene.shapes {
            if let ShapeKind::Mesh { mesh, interpolate_normals } = s.kind {
                interpolated[mesh as usize] = interpolate_normals;
            }
        }
        for (decl, &interpolate) in scene.meshes.iter().zip(&interpolated) {
            match load_mesh(decl, interpolate, &mut assets.warnings) {
                Ok((mesh, hash)) => {
                    assets.meshes.push(Arc::new(mesh));
                    assets.mesh_hashes.push(hash);
                }
                Err(d) => errors.push(d),
            }
        }
        if !errors.is_empty() {
            return Err(file.error(errors));
        }
        assets.textures = textures.into();
        assets.warnings.sort_by_key(|d| d.span.offset);
        Ok(assets)
    }
}

/// Reads the mesh file of `decl` and readies it for its shape; the error or warnings
/// point at the file name in the scene.
fn load_mesh(
    decl: &MeshDecl,
    interpolate: bool,
    warnings: &mut Vec<Diagnostic>,
) -> Result<(MeshData, u64), Diagnostic> {
    let fail = |problem: String| {
        Diagnostic::error(
            decl.span,
            format!("cannot load mesh `{}` (resolved to `{}`): {problem}", decl.name, decl.path.display()),
        )
    };
    let unknown = MeshError::UnknownFormat { path: decl.path.clone() };
    let format = MeshFormat::of(&decl.path).ok_or_else(|| fail(problem_of(&unknown)))?;
    let bytes = std::fs::read(&decl.path).map_err(|e| fail(format!("cannot read it: {e}")))?;
    let hash = crate::base::hash::fnv1a(&bytes);
    let mut mesh = crate::mesh::read(format, &decl.path, &bytes).map_err(|e| fail(problem_of(&e)))?;
    drop(bytes);
    let warn =
        |warnings: &mut Vec<Diagnostic>, msg: String| warnings.push(Diagnostic::warning(decl.span, msg));
    for note in std::mem::take(&mut mesh.notes) {
        warn(warnings, format!("mesh `{}`: {note}", decl.name));
    }
    if mesh.triangles.is_empty() {
        warn(warnings, format!("mesh `{}` has no triangles; it is never hit", decl.name));
    }
    if !interpolate {
        mesh.normals = Vec::new();
    } else if mesh.normals.is_empty() {
        mesh.normals = smooth_normals(&mesh);
    } else {
        normalize_normals(&mut mesh).map_err(|vertex| {
            fail(format!(
                "it interpolates normals (`in` > 0), but vertex {vertex} of the file has a zero normal"
            ))
        })?;
    }
    Ok((mesh, hash))
}

/// The part of a mesh error after the file's name (the scene's message names it).
fn problem_of(e: &MeshError) -> String {
    match e {
        MeshError::Io { source, .. } => format!("cannot read it: {source}"),
        MeshError::UnknownFormat { .. } => {
            "unknown mesh format: the file name should end in `.obj` (Wavefront OBJ) or `.ply` (Stanford PLY)"
                .to_string()
        }
        MeshError::Obj { source, .. } => source.to_string(),
        MeshError::Ply { source, .. } => source.to_string(),
    }
}

/// Scales the file's normals to unit length; the vertex (counted from 0) of the first
/// zero normal that a triangle uses is an error.
fn normalize_normals(mesh: &mut MeshData) -> Result<(), usize> {
    let mut used = vec![false; mesh.normals.len()];
    for t in &mesh.triangles {
        t.iter().for_each(|&v| used[v as usize] = true);
    }
    for (v, n) in mesh.normals.iter_mut().enumerate() {
        let unit = n.normalize_or_zero();
        if unit == Vec3::ZERO && used[v] {
            return Err(v);
        }
        *n = unit;
    }
    Ok(())
}

/// Vertex normals for a file that gives none: the faces' normals around each vertex,
/// weighted by area (the cross product's length), scaled to unit length. A vertex of
/// degenerate faces only gets a zero normal, and its triangles are shaded flat.
fn smooth_normals(mesh: &MeshData) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; mesh.positions.len()];
    for t in &mesh.triangles {
        let p = t.map(|v| mesh.positions[v as usize]);
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        t.iter().for_each(|&v| normals[v as usize] += n);
    }
    normals.iter_mut().for_each(|n| *n = n.normalize_or_zero());
    normals
}

/// A scene file with its files loaded: everything a render starts from.
#[derive(Debug)]
pub struct LoadedScene {
    /// The parsed file.
    pub file: SceneFile,
    /// The files it names.
    pub assets: Assets,
}

impl LoadedScene {
    /// A parsed scene whose files are loaded now.
    pub fn new(file: SceneFile) -> Result<LoadedScene, SceneError> {
        let assets = Assets::load(&file)?;
        Ok(LoadedScene { file, assets })
    }

    /// The warnings of the scene and of the files it names, each formatted with file,
    /// line, column and caret, in file order.
    pub fn rendered_warnings(&self) -> Vec<String> {
        let mut all: Vec<&Diagnostic> =
            self.file.scene.warnings.iter().chain(&self.assets.warnings).collect();
        all.sort_by_key(|d| d.span.offset);
        all.iter().map(|w| w.render(&self.file.path, &self.file.source)).collect()
    }

    /// The corners of a box around every shape (meshes as read), None for a scene
    /// without shapes: what `rayfile check` prints.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mesh_bounds = |k: u32| self.assets.meshes.get(k as usize).and_then(|m| m.bounds());
        self.file.scene.bounds(&mesh_bounds)
    }
}

/// Reads, parses and validates a scene file and loads the files it names.
pub fn load(path: &Path) -> Result<LoadedScene, SceneError> {
    LoadedScene::new(crate::scene::load(path)?)
}
