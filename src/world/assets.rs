//! The files a scene names, read and decoded: what building its world needs besides
//! the scene itself.

use crate::material::texture::Texture;
use crate::scene::{Diagnostic, SceneError, SceneFile};
use std::path::Path;
use std::sync::Arc;

/// The decoded files of a scene.
#[derive(Clone, Debug, Default)]
pub struct Assets {
    /// Textures, indexed like the scene's `#texture` declarations (shared with every
    /// world built from them rather than copied).
    pub textures: Arc<[Texture]>,
}

impl Assets {
    /// Reads and decodes every file `file` names; each one that fails is an error at
    /// the command that names it.
    pub fn load(file: &SceneFile) -> Result<Assets, SceneError> {
        let mut textures = Vec::with_capacity(file.scene.textures.len());
        let mut errors = Vec::new();
        for t in &file.scene.textures {
            match Texture::load(&t.path) {
                Ok(tex) => textures.push(tex),
                Err(e) => errors.push(Diagnostic::error(
                    t.span,
                    format!("cannot load texture `{}` (resolved to `{}`): {e}", t.name, t.path.display()),
                )),
            }
        }
        if !errors.is_empty() {
            return Err(file.error(errors));
        }
        Ok(Assets { textures: textures.into() })
    }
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
}

/// Reads, parses and validates a scene file and loads the files it names.
pub fn load(path: &Path) -> Result<LoadedScene, SceneError> {
    LoadedScene::new(crate::scene::load(path)?)
}
