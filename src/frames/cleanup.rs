//! Temporary files that an interrupted run left behind.

use std::path::{Path, PathBuf};

use super::frame_path;

/// Removes temporary files that an interrupted run left for the given frames' outputs (the
/// atomic writer's `.<name>.<pid>.tmp` beside each output, or `.<prefix>.<rest>.<pid>.tmp`
/// for a `--terms` prefix pattern; a live process of another shard never writes these
/// frames). Returns how many were removed.
pub fn remove_stale_temporaries(pattern: &Path, frames: &[u32]) -> usize {
    let folder = match pattern.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(p) => p.to_path_buf(),
        None => PathBuf::from("."),
    };
    let wanted: Vec<String> = frames
        .iter()
        .filter_map(|&f| {
            frame_path(pattern, f)
                .file_name()
                .map(|n| format!(".{}.", n.to_string_lossy()))
        })
        .collect();
    let ours = format!(".{}.tmp", std::process::id());
    let Ok(entries) = std::fs::read_dir(&folder) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(stem) = name.strip_suffix(".tmp") else {
            continue;
        };
        // `.frame_0007.png.12345` → `.frame_0007.png.` and a pid.
        let Some(dot) = stem.rfind('.') else { continue };
        let (prefix, pid) = (&stem[..=dot], &stem[dot + 1..]);
        if name.ends_with(&ours) || pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if wanted.iter().any(|w| prefix.starts_with(w.as_str()))
            && std::fs::remove_file(entry.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}
