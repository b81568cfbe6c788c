//! Feeds arbitrary bytes to the scene parser: no input may make it panic, and every
//! diagnostic it produces must render (file, line, column, caret) without panicking.

#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let file = Path::new("fuzz/scene.ray");
    // Text goes straight to the parser; every input also goes through the byte-level
    // entry point, which checks UTF-8 first and reports where it breaks.
    if let Ok(text) = std::str::from_utf8(data) {
        match rayfile::scene::parse(text, Path::new("fuzz")) {
            Ok(scene) => {
                for w in &scene.warnings {
                    let _ = w.render(file, text);
                }
                let _ = scene.bounds(&|_| None);
                let _ = scene.light_count();
                let _ = scene.settings.samples_per_pixel();
                for m in &scene.materials {
                    let _ = m.max_albedo();
                }
            }
            Err(errors) => {
                assert!(!errors.is_empty(), "a refused scene must say why");
                for e in &errors {
                    let _ = e.render(file, text);
                }
            }
        }
    }
    match rayfile::scene::parse_bytes(file, data.to_vec()) {
        Ok((text, scene)) => {
            for w in &scene.warnings {
                let _ = w.render(file, &text);
            }
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
});
