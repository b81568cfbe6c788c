//! The source's shape, checked: each layer names only the layers below it, the modules
//! import one another without a circle, and no function grows past 100 lines.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The modules of the lower layers, and the higher modules none of them may name: the
/// scene language, geometry, materials, sampling, the sampler, film, camera, lights
/// and their targets know nothing of how paths are traced, images scheduled or renders
/// run.
const LOWER: &[&str] = &[
    "base", "scene", "mesh", "geometry", "material", "sampling", "sampler", "film", "camera", "light",
    "targets", "guiding",
];
const HIGHER: &[&str] = &[
    "integrator",
    "render",
    "session",
    "checkpoint",
    "passes",
    "merge",
    "world",
    "interrupt",
    "display",
    "denoise",
    "aov",
    "convergence",
    "output",
    "python",
    "plot",
    "race",
];

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()));
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The crate's files, each with its top-level module (`lib` and `main` for the roots).
fn files() -> Vec<(String, PathBuf, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut paths = Vec::new();
    sources(&src, &mut paths);
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(&src).unwrap_or(&p);
            let first = rel.components().next().map(|c| c.as_os_str().to_string_lossy().into_owned());
            let module = first.unwrap_or_default().trim_end_matches(".rs").to_string();
            let text =
                std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()));
            (module, p, text)
        })
        .collect()
}

/// The top-level modules a file names as `crate::name`.
fn named_modules(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in text.match_indices("crate::") {
        // `rayfile_crate::` or similar would not be this crate.
        let before = text[..i].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let name: String = text[i + 7..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    out
}

#[test]
fn lower_layers_name_no_higher_module() {
    let mut offences = Vec::new();
    for (module, path, text) in files() {
        if !LOWER.contains(&module.as_str()) {
            continue;
        }
        for name in named_modules(&text) {
            let higher = HIGHER.contains(&name.as_str());
            // The vocabulary layer names nothing of the crate but itself.
            let outside_base = module == "base" && name != "base";
            if higher || outside_base {
                offences.push(format!("{} names crate::{name}", path.display()));
            }
        }
    }
    assert!(offences.is_empty(), "{}", offences.join("\n"));
}

/// The paths of image decoders a file names (`image::`, `png::`, `exr::`, or the
/// crate's `texture` module), outside comments.
fn named_decoders(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        for name in ["image::", "png::", "exr::", "texture::"] {
            let mut from = 0;
            while let Some(at) = code[from..].find(name) {
                let start = from + at;
                let before = code[..start].chars().next_back();
                let ident = |c: char| c.is_alphanumeric() || c == '_';
                // A crate's path starts here (not `film::image::`); the texture module
                // may be reached through `crate::material::`.
                let tail = if name == "texture::" {
                    before.is_some_and(ident)
                } else {
                    before.is_some_and(|c| ident(c) || c == ':')
                };
                if !tail {
                    found.push(name.trim_end_matches("::").to_string());
                }
                from = start + name.len();
            }
        }
    }
    found
}

#[test]
fn the_scene_language_decodes_no_images() {
    // Textures are loaded while the world is built (`world::Assets`); the scene
    // language only names their files.
    let offences: Vec<String> = files()
        .into_iter()
        .filter(|(module, _, _)| module == "scene")
        .flat_map(|(_, path, text)| {
            named_decoders(&text).into_iter().map(move |d| format!("{} names {d}", path.display()))
        })
        .collect();
    assert!(offences.is_empty(), "{}", offences.join("\n"));
}

#[test]
fn modules_import_one_another_without_a_circle() {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (module, _, text) in files() {
        let edges = graph.entry(module.clone()).or_default();
        edges.extend(named_modules(&text).into_iter().filter(|n| *n != module));
    }
    if let Some(circle) = find_circle(&graph) {
        panic!("modules import one another in a circle: {}", circle.join(" -> "));
    }
}

/// The length in lines of every function of `text` (its name and first line), from its
/// `fn` line to the line of its closing brace. Braces in strings, characters and
/// comments are not counted.
fn function_lengths(text: &str) -> Vec<(usize, String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let code: Vec<String> = lines.iter().map(|l| strip_literals(l)).collect();
    let mut out = Vec::new();
    for (i, line) in code.iter().enumerate() {
        let Some(name) = fn_name(line) else { continue };
        let mut depth = 0i64;
        let mut opened = false;
        for (j, l) in code.iter().enumerate().skip(i) {
            for c in l.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        opened = true;
                    }
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if !opened && l.trim_end().ends_with(';') {
                break; // a declaration without a body
            }
            if opened && depth <= 0 {
                out.push((j - i + 1, name.clone(), i + 1));
                break;
            }
        }
    }
    out
}

/// The name of the function a line starts, if it starts one.
fn fn_name(line: &str) -> Option<String> {
    let mut words = line.split_whitespace().peekable();
    while let Some(w) = words.next() {
        match w {
            "pub" | "pub(crate)" | "pub(super)" | "const" | "unsafe" | "async" | "extern" => continue,
            w if w.starts_with("pub(") => continue,
            "fn" => {
                let name: String =
                    words.next()?.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                return (!name.is_empty()).then_some(name);
            }
            _ => return None,
        }
    }
    None
}

/// The line without its comment and with strings and character literals emptied.
fn strip_literals(line: &str) -> String {
    let mut out = String::new();
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '/' if chars.peek() == Some(&'/') => break,
            '"' => {
                while let Some(d) = chars.next() {
                    match d {
                        '\\' => {
                            chars.next();
                        }
                        '"' => break,
                        _ => {}
                    }
                }
            }
            // A character literal ('{', '\''); a lifetime ('a) has no closing quote
            // within three characters.
            '\'' => {
                let rest: String = chars.clone().take(3).collect();
                if let Some(escaped) = rest.strip_prefix('\\') {
                    if let Some(end) = escaped.find('\'') {
                        (0..end + 2).for_each(|_| {
                            chars.next();
                        });
                    }
                } else if rest.chars().nth(1) == Some('\'') {
                    chars.next();
                    chars.next();
                }
            }
            c => out.push(c),
        }
    }
    out
}

#[test]
fn no_function_is_longer_than_100_lines() {
    let mut long = Vec::new();
    for (_, path, text) in files() {
        for (len, name, line) in function_lengths(&text) {
            if len >= 100 {
                long.push(format!("{}:{line}: {name} has {len} lines", path.display()));
            }
        }
    }
    assert!(long.is_empty(), "{}", long.join("\n"));
}

#[test]
fn the_checks_see_what_they_look_for() {
    // A test of the tests: they must find what they are meant to refuse.
    assert_eq!(
        named_modules("use crate::world::World;\nlet x = crate::render::TILE; rayfile_crate::x"),
        ["render", "world"].map(String::from).into_iter().collect()
    );
    assert_eq!(named_decoders("use image::GenericImageView; // png::Decoder"), ["image"]);
    assert!(named_decoders("let i = crate::film::image::Image::new(); let m = my_texture::X;").is_empty());
    assert_eq!(named_decoders("use crate::material::texture::decode;"), ["texture"]);
    let siblings: BTreeSet<String> = ["a", "b", "c", "e"].map(String::from).into_iter().collect();
    let names = named_siblings("g", "a", "use super::{b, c::D, Shared};\nuse crate::g::e::F;", &siblings);
    assert_eq!(names, ["b", "c", "e", "mod"].map(String::from).into_iter().collect());
    let face = named_siblings("g", "mod", "pub use b::X;\nmod c;\nuse e::Y;\n", &siblings);
    assert_eq!(face, ["e"].map(String::from).into_iter().collect());
    let graph: BTreeMap<String, BTreeSet<String>> =
        [("a", "b"), ("b", "a")].map(|(x, y)| (x.into(), [y.to_string()].into_iter().collect())).into();
    assert!(find_circle(&graph).is_some());
    let long = format!("fn f() {{\n{}}}\n", "    let s = \"}\";\n".repeat(120));
    assert_eq!(function_lengths(&long), vec![(122, "f".to_string(), 1)]);
    assert_eq!(
        function_lengths("pub(crate) fn g(c: char) -> bool {\n    c == '{'\n}\n"),
        vec![(3, "g".into(), 1)]
    );
}

/// The file's code without its test module (`#[cfg(test)]` followed by `mod`), whose
/// helpers may be shared between the tests of sibling files.
fn without_tests(text: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let end = (0..lines.len())
        .find(|&i| {
            lines[i].trim() == "#[cfg(test)]"
                && lines.get(i + 1).is_some_and(|l| l.trim_start().starts_with("mod "))
        })
        .unwrap_or(lines.len());
    lines[..end].iter().map(|l| strip_literals(l)).collect::<Vec<_>>().join("\n")
}

/// The first path segments of the items of a `{...}` group starting at `text[0]`, or
/// the one name at its start.
fn group_names(text: &str) -> Vec<String> {
    let ident = |s: &str| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let Some(inner) = text.strip_prefix('{') else { return vec![ident(text)] };
    let (mut depth, mut item, mut out) = (0, String::new(), Vec::new());
    for c in inner.chars() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => break,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                out.push(ident(item.trim()));
                item.clear();
                continue;
            }
            _ => {}
        }
        if depth == 0 {
            item.push(c);
        }
    }
    out.push(ident(item.trim()));
    out.into_iter().filter(|n| !n.is_empty()).collect()
}

/// The files of folder module `folder` (file stems; `mod` for its `mod.rs`) that a file
/// of it names: through `super::`, `crate::folder::`, and in `mod.rs` by a child's own
/// name. A `mod.rs`'s `pub use` re-exports and `mod` declarations are its face, not
/// something it depends on, and are left out.
fn named_siblings(folder: &str, me: &str, text: &str, siblings: &BTreeSet<String>) -> BTreeSet<String> {
    let code = without_tests(text);
    let resolve = |name: &str| if siblings.contains(name) { name.to_string() } else { "mod".to_string() };
    let mut out = BTreeSet::new();
    let mut prefixes = vec![format!("crate::{folder}::")];
    if me != "mod" {
        prefixes.push("super::".to_string());
    }
    for line in code.lines() {
        let t = line.trim_start();
        if me == "mod" && (t.starts_with("pub use ") || t.starts_with("pub mod ") || t.starts_with("mod ")) {
            continue;
        }
        for prefix in &prefixes {
            for (i, _) in line.match_indices(prefix.as_str()) {
                let before = line[..i].chars().next_back();
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                    continue;
                }
                for name in group_names(&line[i + prefix.len()..]) {
                    out.insert(resolve(&name));
                }
            }
        }
        if me == "mod" {
            for name in siblings {
                let at = format!("{name}::");
                for (i, _) in line.match_indices(at.as_str()) {
                    let before = line[..i].chars().next_back();
                    if !before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                        out.insert(name.clone());
                    }
                }
            }
        }
    }
    out.remove(me);
    out
}

/// A circle in `graph`, if it has one: a depth-first search, in which a node met again
/// while on the current path closes a circle.
fn find_circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        done: &mut BTreeSet<String>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == m) {
            let mut circle = path[at..].to_vec();
            circle.push(m.to_string());
            return Some(circle);
        }
        if done.contains(m) {
            return None;
        }
        path.push(m.to_string());
        for next in graph.get(m).into_iter().flatten() {
            if let Some(c) = visit(next, graph, done, path) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(m.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph.keys().find_map(|m| visit(m, graph, &mut done, &mut Vec::new()))
}

/// Inside each folder module, the files import one another without a circle too.
#[test]
fn files_of_a_module_import_one_another_without_a_circle() {
    let mut folders: BTreeMap<String, Vec<(String, String)>> = BTreeMap::new();
    for (module, path, text) in files() {
        if path.parent().and_then(|p| p.file_name()).is_some_and(|n| n == module.as_str()) {
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            folders.entry(module).or_default().push((stem, text));
        }
    }
    let mut circles = Vec::new();
    for (folder, files) in &folders {
        let siblings: BTreeSet<String> =
            files.iter().map(|(s, _)| s.clone()).filter(|s| s != "mod").collect();
        let graph: BTreeMap<String, BTreeSet<String>> = files
            .iter()
            .map(|(stem, text)| (stem.clone(), named_siblings(folder, stem, text, &siblings)))
            .collect();
        if let Some(c) = find_circle(&graph) {
            circles.push(format!("src/{folder}: {}", c.join(" -> ")));
        }
    }
    assert!(circles.is_empty(), "files import one another in a circle:\n{}", circles.join("\n"));
}
