//! Keeps `lib.rs`'s statement true: data flows one way, and each module imports only from
//! modules declared above it in `lib.rs`. The order is declared once, by the `pub mod` lines
//! of `src/lib.rs`; this test reads every `crate::` path in the library's sources (comments
//! aside; strings included, since `#[serde(with = "crate::…")]` is a dependency too) and fails
//! on a path into a module declared below the file's own.

use std::path::{Path, PathBuf};

/// The library's modules in the order `src/lib.rs` declares them.
fn declared_order(lib_rs: &str) -> Vec<String> {
    lib_rs
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .filter_map(|rest| rest.strip_suffix(';'))
        .map(str::to_string)
        .collect()
}

/// The top-level modules that `source` names through `crate::` (`crate::a::…`,
/// `crate::{a, b::c}`), outside comments, with their 1-based line numbers.
fn crate_paths(source: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (number, line) in source.lines().enumerate() {
        let code = match line.find("//") {
            // A `//` inside a string (a URL) is rare in this code base; a comment after code
            // that names `crate::` would only add a false alarm, never hide an import.
            Some(i) if !line[..i].contains('"') => &line[..i],
            _ => line,
        };
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            // `feny_crate::x` or `my_crate::x` are not the crate root.
            let before = rest[..i].chars().next_back();
            rest = &rest[i + "crate::".len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue;
            }
            if let Some(group) = rest.strip_prefix('{') {
                // Each item of a group: the first segment is the module.
                let group = group.split('}').next().unwrap_or("");
                for item in group.split(',') {
                    let name = first_segment(item.trim());
                    if !name.is_empty() {
                        found.push((number + 1, name));
                    }
                }
            } else {
                let name = first_segment(rest);
                if !name.is_empty() {
                    found.push((number + 1, name));
                }
            }
        }
    }
    found
}

/// The leading identifier of a path (`scene::Light` → `scene`).
fn first_segment(path: &str) -> String {
    path.chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

/// The imports of module `module`'s source that go upward or sideways into a module
/// declared at or below it in `order` (its own paths are fine), as located messages.
fn upward_imports(file: &str, module: &str, source: &str, order: &[String]) -> Vec<String> {
    let Some(own) = order.iter().position(|m| m == module) else {
        return vec![format!(
            "{file}: module `{module}` is not declared in lib.rs"
        )];
    };
    crate_paths(source)
        .into_iter()
        .filter_map(|(line, target)| {
            let at = order.iter().position(|m| *m == target)?;
            (at > own).then(|| {
                format!(
                    "{file}:{line}: `{module}` imports `crate::{target}`, which lib.rs declares below it"
                )
            })
        })
        .collect()
}

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn every_library_import_points_upstream() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib_rs = std::fs::read_to_string(src.join("lib.rs")).expect("src/lib.rs is readable");
    let order = declared_order(&lib_rs);
    assert!(
        order.len() >= 10,
        "lib.rs declares the modules with `pub mod`: {order:?}"
    );
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut problems = Vec::new();
    let mut checked = 0;
    for path in &files {
        let relative = path.strip_prefix(&src).expect("under src/");
        // The binary (`main.rs`, `cli/`) sits above the library and names it as `feny::`;
        // `build.rs` is the build script.
        let first = relative.components().next().expect("a file name");
        let first = first.as_os_str().to_string_lossy();
        if matches!(first.as_ref(), "main.rs" | "cli" | "build.rs" | "lib.rs") {
            continue;
        }
        let module = first.trim_end_matches(".rs");
        let source = std::fs::read_to_string(path).expect("a source file is readable");
        let file = format!("src/{}", relative.display());
        problems.extend(upward_imports(&file, module, &source, &order));
        checked += 1;
    }
    assert!(checked >= 30, "found only {checked} library files");
    assert!(
        problems.is_empty(),
        "upward imports:\n{}",
        problems.join("\n")
    );
}

fn order(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

#[test]
fn the_checker_catches_a_planted_upward_import() {
    let order = order(&["error", "scene", "flat", "shade", "render"]);
    let source = "//! Flat scenes.\n\
                  use crate::scene::Light;\n\
                  use crate::{error::Result, render::Renderer};\n\
                  // crate::shade::x in a comment is no import\n\
                  fn f() -> usize { crate::shade::slot_count(1) }\n";
    assert_eq!(
        upward_imports("src/flat/mod.rs", "flat", source, &order),
        vec![
            "src/flat/mod.rs:3: `flat` imports `crate::render`, which lib.rs declares below it",
            "src/flat/mod.rs:5: `flat` imports `crate::shade`, which lib.rs declares below it",
        ]
    );
    // The same lines from the module below are fine.
    assert!(upward_imports("src/render.rs", "render", source, &order).is_empty());
}

#[test]
fn the_checker_reads_serde_paths_and_skips_lookalikes() {
    let order = order(&["scene", "anim"]);
    let source = "#[serde(deserialize_with = \"crate::anim::frame_range\")]\n\
                  let x = my_crate::anim::y;\n";
    assert_eq!(
        upward_imports("src/scene/file.rs", "scene", source, &order),
        vec!["src/scene/file.rs:1: `scene` imports `crate::anim`, which lib.rs declares below it"]
    );
    assert_eq!(
        upward_imports("src/new.rs", "new", "", &order),
        vec!["src/new.rs: module `new` is not declared in lib.rs"]
    );
}

#[test]
fn the_order_is_read_from_pub_mod_lines() {
    let lib = "//! docs\n#![warn(missing_docs)]\n\npub mod error;\npub mod scene;\nmod private;\npub use error::Error;\n";
    assert_eq!(declared_order(lib), vec!["error", "scene"]);
}
