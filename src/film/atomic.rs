//! Atomic file output: write to a temporary file beside the target, then rename.
//!
//! A crash, a kill or an error at any moment leaves either the old file or the complete new
//! one, never a half-written file; so "the file exists" means "the file is complete" (what
//! `--resume` relies on).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The temporary name used while `path` is being written (hidden, same folder).
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `path` atomically with the bytes `write` produces.
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = temporary_path(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        write(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()?;
        drop(w);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, "cannot write the output file", e));
    }
    Ok(())
}

/// Checks before rendering that `path` can be written (its folder exists), so a long render
/// does not end in an error that could have been reported at once.
pub fn check_writable(path: &Path) -> Result<()> {
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return Err(Error::File {
            path: path.to_path_buf(),
            message: format!(
                "cannot write the output: the folder `{}` does not exist",
                parent.display()
            ),
        });
    }
    if path.is_dir() {
        return Err(Error::File {
            path: path.to_path_buf(),
            message: "the output path is a folder; give a file name such as out.png".into(),
        });
    }
    Ok(())
}
