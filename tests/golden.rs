//! Golden hashes: small images of every integrator on every test scene, rendered by the
//! command line with every traversal variant this machine runs, must hash to the values
//! in `tests/data/golden.txt`. That file was made on one machine and is checked on every
//! other, so it holds the promise that the bits do not depend on the processor (any
//! x86-64 with SSE2, AVX2 or AVX-512), the kernel variant or the thread count.
//!
//! A change that alters images on purpose rewrites the file in the same commit and says
//! why: `RAYFILE_BLESS=1 cargo test --release --test golden` writes it anew (from the
//! baseline variant, after checking that every variant agrees).

use rayfile::base::hash::fnv1a;
use rayfile::geometry::Isa;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The scenes (of the test data) and the integrators each is rendered with.
const SCENES: [&str; 6] = [
    "cornell.ray",
    "cornell-spheres.ray",
    "cornell-mesh.ray",
    "objects.ray",
    "textured.ray",
    "glossy-glass.ray",
];
const INTEGRATORS: [&str; 4] = ["regular", "backward", "backandreg", "bidirectional"];

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// The FNV-1a hash of the PFM image that `rayfile render` writes for `scene` with
/// `integrator`, kernel variant `isa` and `threads` threads (40 x 30 pixels, one sample
/// per stratification cell, depth 5).
fn render_hash(scene: &str, integrator: &str, isa: &str, threads: u32, dir: &Path) -> u64 {
    let out = dir.join(format!("{scene}-{integrator}-{isa}-{threads}.pfm"));
    let status = Command::new(env!("CARGO_BIN_EXE_rayfile"))
        .args(["render", &data(scene).to_string_lossy(), "-o", &out.to_string_lossy()])
        .args(["--resolution", "40x30", "--samples", "1", "--max-depth", "5", "--quiet"])
        .args(["--integrator", integrator, "--threads", &threads.to_string(), "--seed", "7"])
        .env("RAYFILE_ISA", isa)
        .status()
        .unwrap_or_else(|e| panic!("cannot run rayfile: {e}"));
    assert!(status.success(), "{scene} {integrator} {isa}: rayfile failed");
    let bytes = std::fs::read(&out).unwrap_or_else(|e| panic!("cannot read {}: {e}", out.display()));
    fnv1a(&bytes)
}

fn golden_file() -> PathBuf {
    data("golden.txt")
}

/// The hashes of the file: (scene, integrator) to hash.
fn read_golden() -> BTreeMap<(String, String), u64> {
    let text =
        std::fs::read_to_string(golden_file()).unwrap_or_else(|e| panic!("cannot read golden.txt: {e}"));
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(w.len(), 3, "golden.txt: bad line {l:?}");
            let hash = u64::from_str_radix(w[2], 16).unwrap_or_else(|e| panic!("golden.txt: {l:?}: {e}"));
            ((w[0].to_string(), w[1].to_string()), hash)
        })
        .collect()
}

#[test]
fn images_hash_to_the_golden_values_on_every_kernel_variant() {
    let dir = std::env::temp_dir().join(format!("rayfile-golden-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let isas: Vec<&str> = Isa::available().into_iter().map(Isa::name).collect();
    let bless = std::env::var_os("RAYFILE_BLESS").is_some();
    let golden = if bless { BTreeMap::new() } else { read_golden() };
    let mut made = BTreeMap::new();
    let mut wrong = Vec::new();
    for scene in SCENES {
        for integrator in INTEGRATORS {
            // The baseline on one thread; the vector variants on two.
            let hashes: Vec<(&str, u64)> = isas
                .iter()
                .map(|&isa| {
                    (isa, render_hash(scene, integrator, isa, if isa == "baseline" { 1 } else { 2 }, &dir))
                })
                .collect();
            let first = hashes[0].1;
            for &(isa, h) in &hashes {
                assert_eq!(h, first, "{scene} {integrator}: variant {isa} differs from the baseline");
            }
            let key = (scene.to_string(), integrator.to_string());
            if !bless {
                match golden.get(&key) {
                    Some(&want) if want == first => {}
                    Some(&want) => {
                        wrong.push(format!("{scene} {integrator}: {first:016x}, golden {want:016x}"))
                    }
                    None => wrong.push(format!("{scene} {integrator}: not in golden.txt")),
                }
            }
            made.insert(key, first);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    if bless {
        let mut text = String::from(
            "# FNV-1a hashes of the PFM images of tests/golden.rs (scene, integrator, hash).\n\
             # Rewritten by RAYFILE_BLESS=1 cargo test --release --test golden.\n",
        );
        for ((scene, integrator), h) in &made {
            text.push_str(&format!("{scene} {integrator} {h:016x}\n"));
        }
        std::fs::write(golden_file(), text).expect("write golden.txt");
        return;
    }
    assert!(wrong.is_empty(), "images changed (variants: {isas:?}):\n{}", wrong.join("\n"));
    assert_eq!(made.len(), golden.len(), "golden.txt names scenes or integrators the test does not render");
}
