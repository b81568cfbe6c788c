//! Renders whatever scene the parser accepts, small and quickly, with every integrator:
//! no scene may make the world's construction (shapes, hierarchy, lights, camera) or a
//! render panic, and every render must end with an image of the asked size.
//!
//! Texture files are not read: scenes get no decoded textures, as if every texture
//! were absent, which the renderer must survive too.

#![no_main]

use libfuzzer_sys::fuzz_target;
use rayfile::scene::{DepositorySettings, IntegratorKind, SceneFile};
use rayfile::world::{Assets, LoadedScene};
use rayfile::session::{RenderOptions, render};
use std::path::{Path, PathBuf};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(mut scene) = rayfile::scene::parse(text, Path::new("fuzz")) else { return };
    // Keep the work small: the scene's own sample counts and depository sizes would only
    // measure the machine's speed and memory.
    scene.settings.strata_x = scene.settings.strata_x.min(2);
    scene.settings.strata_y = scene.settings.strata_y.min(2);
    let file = SceneFile { path: PathBuf::from("fuzz.ray"), source: text.to_string(), scene };
    let mut loaded = LoadedScene { file, assets: Assets::default() };
    let depositories = DepositorySettings { width: 4, height: 4, rays_per_light: 64 };
    for integrator in IntegratorKind::ALL {
        loaded.file.scene.settings.integrator = integrator;
        loaded.file.scene.settings.depositories = Some(depositories);
        let opts = RenderOptions {
            samples_per_cell: Some(1),
            resolution: Some((6, 4)),
            max_depth: Some(4),
            threads: Some(1),
            ..RenderOptions::default()
        };
        if let Ok((image, _)) = render(&loaded, &opts) {
            assert_eq!((image.width, image.height), (6, 4));
        }
    }
});
