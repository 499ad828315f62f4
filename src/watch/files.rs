//! Which files a scene uses, and a watcher that reports a save to any of them.
//!
//! Editors often save by writing a new file and renaming it over the old one, which ends a
//! watch on the file itself; so the watcher watches each file's directory and filters the
//! events by name.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use notify::{EventKind, RecursiveMode, Watcher};

use crate::error::{Error, Result};
use crate::scene::Scene;

/// The scene file, the files it includes, its mesh files and the MTL files those name.
pub fn used_files(scene_path: &Path, scene: Option<&Scene>) -> Vec<PathBuf> {
    let mut files = vec![scene_path.to_path_buf()];
    // `sources` starts with the scene file itself, already listed.
    files.extend(scene.iter().flat_map(|s| s.sources.iter().skip(1).cloned()));
    for mesh in scene.map_or(&[][..], |s| &s.meshes[..]) {
        files.push(mesh.path.clone());
        files.extend(mtl_files(&mesh.path));
    }
    files
}

/// The MTL libraries an OBJ file names (`mtllib a.mtl b.mtl`), relative to its directory as
/// the loader reads them.
fn mtl_files(obj: &Path) -> Vec<PathBuf> {
    // A compressed mesh is not scanned: its MTL names are inside the archive.
    let Ok(text) = std::fs::read_to_string(obj) else {
        return Vec::new();
    };
    let base = obj.parent().unwrap_or(Path::new("."));
    text.lines()
        .filter_map(|l| l.trim_start().strip_prefix("mtllib"))
        .flat_map(|rest| rest.split_whitespace().map(|n| base.join(n)))
        .collect()
}

/// A file's identity for matching events: its canonical directory plus its name (the file
/// itself may be missing for a moment while an editor replaces it).
fn key(path: &Path) -> Option<(PathBuf, PathBuf)> {
    let name = path.file_name()?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let dir = dir.canonicalize().ok()?;
    Some((dir.join(name), dir))
}

/// Watches a set of files, calling back on any change to one of them.
pub struct FileWatcher {
    watcher: Mutex<notify::RecommendedWatcher>,
    watched_dirs: Mutex<BTreeSet<PathBuf>>,
    files: Arc<Mutex<BTreeSet<PathBuf>>>,
}

impl FileWatcher {
    /// A watcher that calls `on_change` (from its own thread) after each event on a file of
    /// the current set.
    pub fn new(on_change: impl Fn() + Send + 'static) -> Result<FileWatcher> {
        let files: Arc<Mutex<BTreeSet<PathBuf>>> = Arc::default();
        let watched = files.clone();
        let watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
            let Ok(event) = event else { return };
            // A write in place ends with a close; reacting to its first data event would load
            // a half-written file.
            use notify::event::{AccessKind, AccessMode, ModifyKind};
            let relevant = match event.kind {
                EventKind::Access(AccessKind::Close(AccessMode::Write)) => true,
                EventKind::Access(_) | EventKind::Modify(ModifyKind::Data(_)) => false,
                _ => true,
            };
            if !relevant {
                return;
            }
            let hit = watched
                .lock()
                .is_ok_and(|set| event.paths.iter().any(|p| set.contains(p)));
            if hit {
                on_change();
            }
        })
        .map_err(|e| Error::Usage(format!("cannot watch files: {e}")))?;
        Ok(FileWatcher {
            watcher: Mutex::new(watcher),
            watched_dirs: Mutex::default(),
            files,
        })
    }

    /// Replaces the set of watched files.
    pub fn set_files(&self, paths: &[PathBuf]) {
        let keys: Vec<_> = paths.iter().filter_map(|p| key(p)).collect();
        if let (Ok(mut watcher), Ok(mut dirs)) = (self.watcher.lock(), self.watched_dirs.lock()) {
            for (_, dir) in &keys {
                if !dirs.contains(dir) && watcher.watch(dir, RecursiveMode::NonRecursive).is_ok() {
                    dirs.insert(dir.clone());
                }
            }
        }
        if let Ok(mut files) = self.files.lock() {
            *files = keys.into_iter().map(|(file, _)| file).collect();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn included_files_are_watched() {
        let dir = std::env::temp_dir().join(format!("feny-watch-includes-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("lib")).expect("mkdir");
        let lib = dir.join("lib/materials.ron");
        std::fs::write(
            &lib,
            r#"(materials: { "red": (diffuse: (0.8, 0.1, 0.1)) })"#,
        )
        .expect("write lib");
        let scene_path = dir.join("scene.ron");
        std::fs::write(
            &scene_path,
            r#"(include: ["lib/materials.ron"], entities: [[Camera()], [Sphere(), Material("red")]])"#,
        )
        .expect("write scene");
        let scene = crate::scene::load(&scene_path).expect("the scene loads");
        let used = used_files(&scene_path, Some(&scene));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(used.len(), 2, "{used:?}");
        assert_eq!(used[0], scene_path);
        assert!(used[1].ends_with("lib/materials.ron"), "{used:?}");
    }
}
