//! Helpers shared by the integration tests: temporary folders and running the real binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh folder under the system temp dir, removed on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    /// A new empty folder named after the test.
    pub fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!(
            "feny-test-{}-{name}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    /// A path inside the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// Writes a file and returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).expect("write test file");
        p
    }

    /// Whether the folder holds nothing but `keep`.
    pub fn is_empty_but(&self, keep: &str) -> bool {
        std::fs::read_dir(&self.0)
            .expect("read temp dir")
            .all(|e| e.map(|e| e.file_name() == keep).unwrap_or(false))
    }

    /// The folder.
    pub fn root(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// What a run of the binary did.
pub struct Run {
    pub status: std::process::ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

/// Runs the real `feny` binary.
pub fn feny(args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_feny"))
        .args(args)
        .output()
        .expect("run feny");
    Run {
        status: out.status,
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `FILE:LINE:COLUMN` of the byte `offset` in `src`, as feny prints it (1-based; columns count
/// characters).
pub fn location(file: &str, src: &str, offset: usize) -> String {
    let line = src[..offset].matches('\n').count() + 1;
    let column = src[..offset]
        .rsplit('\n')
        .next()
        .unwrap_or("")
        .chars()
        .count()
        + 1;
    format!("{file}:{line}:{column}")
}

/// A scene from text (named `test.ron` in messages); panics with the diagnostic on bad input.
pub fn load_text(src: &str) -> feny::scene::Scene {
    feny::scene::load_str(Path::new("test.ron"), src.to_string())
        .unwrap_or_else(|e| panic!("scene should load:\n{}", e.report()))
}

/// A scene file; panics with the diagnostic on bad input.
pub fn load_file(path: &Path) -> feny::scene::Scene {
    feny::scene::load(path).unwrap_or_else(|e| panic!("scene should load:\n{}", e.report()))
}

/// The flat scene a render of `scene` with `settings` traces (mesh BVHs built here).
pub fn flatten(
    scene: &feny::scene::Scene,
    settings: feny::scene::Settings,
) -> feny::flat::FlatScene {
    let meshes = feny::flat::build_meshes(scene);
    feny::flat::FlatScene::extract(scene, &meshes, settings)
}

/// The flat scene of scene text, with its own settings.
pub fn flat_from_str(src: &str) -> feny::flat::FlatScene {
    let scene = load_text(src);
    flatten(&scene, scene.settings)
}

/// Renders a flat scene with the default options.
pub fn render_film(scene: &feny::flat::FlatScene) -> feny::film::Film {
    feny::render::render(scene, &feny::render::RenderOptions::default(), None).0
}

/// Every `*.ron` in `scenes/`, sorted.
pub fn scene_files() -> Vec<PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(repo().join("scenes"))
        .expect("scenes/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    files
}

/// Every buffer of a film as bits, so that a comparison is of bytes (a NaN equals itself,
/// `-0.0` differs from `0.0`), not of float values.
pub fn film_bits(film: &feny::film::Film) -> Vec<u32> {
    let vectors = [
        &film.terms,
        &film.reflected,
        &film.refracted,
        &film.normal,
        &film.albedo,
        &film.linear,
    ];
    let mut bits: Vec<u32> = vectors
        .iter()
        .flat_map(|buffer| buffer.iter().flat_map(|v| v.to_array().map(f32::to_bits)))
        .collect();
    bits.extend(film.depth.iter().map(|d| d.to_bits()));
    bits.extend(&film.object);
    bits.extend(film.rgb8.iter().map(|&b| u32::from(b)));
    bits
}
