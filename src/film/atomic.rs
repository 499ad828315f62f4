//! Whole outputs: every file of one run appears complete and together, or not at all.
//!
//! An [`OutputSet`] stages each output of a run (the image, every `--terms` file, the `--aov`
//! EXR) as a temporary file in its target's folder. Only [`OutputSet::commit`], called when
//! every output is written, renames them into place, in the order they were staged. An error,
//! a panic or an early return drops the set, and dropping removes every temporary. A crash or
//! a kill leaves at most hidden temporaries (`.<name>.<pid>.tmp`), which the next run that
//! writes the same target removes once their process is gone. So "the file exists" means "the
//! file is complete" (what `--resume` relies on), and a failed run replaces nothing.
//!
//! Not every path is a file to replace:
//! - `-`, `/dev/stdout` (and `/dev/fd/1`, `/proc/self/fd/1`) write to standard output,
//!   `/dev/stderr` to standard error;
//! - an existing FIFO, socket or device node (or anything else under `/dev` or `/proc`) is
//!   opened and written through, never renamed over;
//! - a symbolic link keeps being a link: the file it points to is replaced.
//!
//! These are written at commit time from memory, so they too receive nothing from a run that
//! fails.

use std::fs::File;
use std::io::{BufWriter, Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Where an output path really goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Destination {
    /// A regular file (existing or not), replaced by renaming a temporary over it. For a
    /// symbolic link this is the file at the end of the link.
    Replace(PathBuf),
    /// The process's standard output.
    Stdout,
    /// The process's standard error.
    Stderr,
    /// A FIFO, device node or other special file: opened for writing and written through.
    Through(PathBuf),
}

/// The most symbolic links followed when resolving an output path (as Linux's `ELOOP`).
const MAX_LINKS: usize = 40;

/// Where `path` goes; see the module documentation.
pub fn destination(path: &Path) -> Result<Destination> {
    // Name the standard streams explicitly: `/dev/stdout` may resolve to a regular file
    // (`feny … -o /dev/stdout > log`), which must be written through, not renamed over.
    match path.to_str() {
        Some("-" | "/dev/stdout" | "/dev/fd/1" | "/proc/self/fd/1") => {
            return Ok(Destination::Stdout);
        }
        Some("/dev/stderr" | "/dev/fd/2" | "/proc/self/fd/2") => return Ok(Destination::Stderr),
        _ => {}
    }
    if path.starts_with("/dev") || path.starts_with("/proc") {
        return Ok(Destination::Through(path.to_path_buf()));
    }
    // Follow symbolic links (a dangling one names the file to create).
    let mut target = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match std::fs::symlink_metadata(&target) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let link = std::fs::read_link(&target)
                    .map_err(|e| Error::io(path, "cannot read the symbolic link", e))?;
                target = match target.parent() {
                    Some(folder) if link.is_relative() => folder.join(link),
                    _ => link,
                };
            }
            Ok(meta) if meta.is_dir() => {
                return Err(Error::File {
                    path: path.to_path_buf(),
                    message: "the output path is a folder; give a file name such as out.png".into(),
                });
            }
            Ok(meta) if !meta.is_file() => return Ok(Destination::Through(target)),
            _ => return Ok(Destination::Replace(target)),
        }
    }
    Err(Error::File {
        path: path.to_path_buf(),
        message: format!("more than {MAX_LINKS} symbolic links to follow; is there a loop?"),
    })
}

/// The temporary name used while `path` is being written (hidden, same folder, with our
/// process id so that a stale one can be told from a live one).
pub fn temporary_path(path: &Path) -> PathBuf {
    temporary_path_of(path, std::process::id())
}

fn temporary_path_of(path: &Path, pid: u32) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{pid}.tmp"))
}

/// The process id in a temporary's name written for `target`, if `name` is one.
fn temporary_pid(name: &str, target: &Path) -> Option<u32> {
    let target_name = target.file_name()?.to_string_lossy();
    let pid = name
        .strip_prefix('.')?
        .strip_prefix(target_name.as_ref())?
        .strip_prefix('.')?
        .strip_suffix(".tmp")?;
    if pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    pid.parse().ok()
}

/// Whether process `pid` may still be running (unknown without `/proc`: then yes, to be safe).
fn process_alive(pid: u32) -> bool {
    let proc_root = Path::new("/proc");
    !proc_root.join("self").exists() || proc_root.join(pid.to_string()).exists()
}

/// Removes the temporaries of `target` that a killed run left (their process is gone).
/// Returns how many were removed.
pub fn remove_stale_temporaries_of(target: &Path) -> usize {
    let folder = folder_of(target);
    let Ok(entries) = std::fs::read_dir(folder) else {
        return 0;
    };
    let ours = std::process::id();
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = temporary_pid(&name.to_string_lossy(), target) else {
            continue;
        };
        if pid != ours && !process_alive(pid) && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// The folder a file is in (`.` for a bare file name).
fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Creates the folder of `target` if it is missing (as Blender does for its outputs).
fn create_folder(original: &Path, target: &Path) -> Result<()> {
    let folder = folder_of(target);
    if folder.is_dir() {
        return Ok(());
    }
    // A file where a folder belongs gets a plain message, not "File exists".
    if let Some(file) = folder.ancestors().find(|a| a.is_file()) {
        return Err(Error::File {
            path: original.to_path_buf(),
            message: format!(
                "cannot create the output folder `{}`: `{}` is a file, not a folder",
                folder.display(),
                file.display()
            ),
        });
    }
    std::fs::create_dir_all(folder).map_err(|e| Error::File {
        path: original.to_path_buf(),
        message: format!(
            "cannot create the output folder `{}`: {e}",
            folder.display()
        ),
    })
}

fn cannot_write(path: &Path, e: std::io::Error) -> Error {
    Error::io(path, "cannot write the output file", e)
}

/// Checks before rendering that `path` can be written: creates its missing folders, and for a
/// file to replace creates and removes its temporary (so a read-only folder or a full inode
/// table is reported now, not after a long render).
pub fn check_writable(path: &Path) -> Result<()> {
    match destination(path)? {
        Destination::Replace(target) => {
            create_folder(path, &target)?;
            let tmp = temporary_path(&target);
            File::create(&tmp).map_err(|e| Error::File {
                path: path.to_path_buf(),
                message: format!(
                    "cannot write into the folder `{}`: {e}",
                    folder_of(&target).display()
                ),
            })?;
            let _ = std::fs::remove_file(&tmp);
            Ok(())
        }
        Destination::Through(target) => {
            let meta = std::fs::metadata(&target).map_err(|e| cannot_write(path, e))?;
            if meta.permissions().readonly() {
                return Err(cannot_write(
                    path,
                    std::io::Error::from(std::io::ErrorKind::PermissionDenied),
                ));
            }
            Ok(())
        }
        Destination::Stdout | Destination::Stderr => Ok(()),
    }
}

/// One output being written: a temporary file beside its target, or, for streams and special
/// files, a buffer in memory. Seekable (the EXR writer seeks back to fill in its offsets).
pub struct StagedFile {
    sink: Sink,
}

enum Sink {
    File(BufWriter<File>),
    Memory(Cursor<Vec<u8>>),
}

impl Write for StagedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.sink {
            Sink::File(f) => f.write(buf),
            Sink::Memory(m) => m.write(buf),
        }
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match &mut self.sink {
            Sink::File(f) => f.write_all(buf),
            Sink::Memory(m) => m.write_all(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.sink {
            Sink::File(f) => f.flush(),
            Sink::Memory(m) => m.flush(),
        }
    }
}

impl Seek for StagedFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        match &mut self.sink {
            Sink::File(f) => f.seek(pos),
            Sink::Memory(m) => m.seek(pos),
        }
    }
}

struct Staged {
    /// The path as the user gave it (for messages).
    path: PathBuf,
    destination: Destination,
    /// The temporary, while it exists.
    temporary: Option<PathBuf>,
    file: StagedFile,
}

/// The outputs of one run, staged until all are written; see the module documentation.
#[derive(Default)]
pub struct OutputSet {
    staged: Vec<Staged>,
}

impl OutputSet {
    /// An empty set.
    pub fn new() -> OutputSet {
        OutputSet::default()
    }

    /// Starts the output `path`: creates its folder if missing, removes stale temporaries of
    /// it, and opens its temporary. Write the file's bytes into the returned writer; they
    /// reach `path` only at [`commit`](OutputSet::commit).
    pub fn stage(&mut self, path: &Path) -> Result<&mut StagedFile> {
        let destination = destination(path)?;
        if let Some(other) = self.staged.iter().find(|s| s.destination == destination) {
            return Err(Error::Usage(format!(
                "two outputs of this run go to the same place: `{}` and `{}`",
                other.path.display(),
                path.display()
            )));
        }
        let (temporary, sink) = match &destination {
            Destination::Replace(target) => {
                create_folder(path, target)?;
                remove_stale_temporaries_of(target);
                let tmp = temporary_path(target);
                let file = File::create(&tmp).map_err(|e| cannot_write(path, e))?;
                (Some(tmp), Sink::File(BufWriter::new(file)))
            }
            _ => (None, Sink::Memory(Cursor::new(Vec::new()))),
        };
        self.staged.push(Staged {
            path: path.to_path_buf(),
            destination,
            temporary,
            file: StagedFile { sink },
        });
        let last = self.staged.len() - 1;
        Ok(&mut self.staged[last].file)
    }

    /// Stages `path` and writes it with `write`; an I/O error names the file.
    pub fn write(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut StagedFile) -> std::io::Result<()>,
    ) -> Result<()> {
        let file = self.stage(path)?;
        write(file).map_err(|e| cannot_write(path, e))
    }

    /// How many outputs are staged.
    pub fn len(&self) -> usize {
        self.staged.len()
    }

    /// Whether nothing is staged.
    pub fn is_empty(&self) -> bool {
        self.staged.is_empty()
    }

    /// Puts every output in place, in the order staged: first every temporary is flushed and
    /// synced (any error there leaves every target untouched), then each is renamed over its
    /// target, and the in-memory ones are written to their streams or special files.
    pub fn commit(mut self) -> Result<()> {
        // Finish every file first: a full disk shows here, before anything is replaced.
        for s in &mut self.staged {
            if let Sink::File(f) = &mut s.file.sink {
                f.flush().map_err(|e| cannot_write(&s.path, e))?;
                f.get_ref()
                    .sync_all()
                    .map_err(|e| cannot_write(&s.path, e))?;
            }
        }
        for s in &mut self.staged {
            let bytes = match &mut s.file.sink {
                Sink::Memory(m) => std::mem::take(m.get_mut()),
                Sink::File(_) => Vec::new(),
            };
            match &s.destination {
                Destination::Replace(target) => {
                    if let Some(tmp) = &s.temporary {
                        std::fs::rename(tmp, target).map_err(|e| cannot_write(&s.path, e))?;
                        s.temporary = None;
                    }
                }
                Destination::Stdout => match write_stream(&mut std::io::stdout().lock(), &bytes) {
                    // The reader went away (`feny render … -o - | head -c 8`): as Unix tools
                    // do, that is not an error of ours.
                    Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                    other => other.map_err(|e| cannot_write(&s.path, e))?,
                },
                Destination::Stderr => write_stream(&mut std::io::stderr().lock(), &bytes)
                    .map_err(|e| cannot_write(&s.path, e))?,
                Destination::Through(target) => {
                    let mut file = std::fs::OpenOptions::new()
                        .write(true)
                        .open(target)
                        .map_err(|e| cannot_write(&s.path, e))?;
                    write_stream(&mut file, &bytes).map_err(|e| cannot_write(&s.path, e))?;
                }
            }
        }
        Ok(())
    }
}

fn write_stream(w: &mut impl Write, bytes: &[u8]) -> std::io::Result<()> {
    w.write_all(bytes)?;
    w.flush()
}

impl Drop for OutputSet {
    /// Removes the temporaries of a set that was not committed (an error or a panic).
    fn drop(&mut self) {
        for s in &mut self.staged {
            if let Some(tmp) = s.temporary.take() {
                let _ = std::fs::remove_file(tmp);
            }
        }
    }
}

/// Writes `path` alone, atomically, with the bytes `write` produces (a one-output set).
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&mut StagedFile) -> std::io::Result<()>,
) -> Result<()> {
    let mut set = OutputSet::new();
    set.write(path, write)?;
    set.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_carry_the_target_and_the_process() {
        let target = Path::new("out/frame_0001.png");
        assert_eq!(
            temporary_path_of(target, 4242),
            PathBuf::from("out/.frame_0001.png.4242.tmp")
        );
        assert_eq!(
            temporary_pid(".frame_0001.png.4242.tmp", target),
            Some(4242)
        );
        assert_eq!(temporary_pid(".frame_0001.png.42x.tmp", target), None);
        assert_eq!(temporary_pid(".frame_0002.png.4242.tmp", target), None);
    }

    #[test]
    fn standard_streams_and_devices_are_not_files_to_replace() {
        assert_eq!(destination(Path::new("-")).ok(), Some(Destination::Stdout));
        assert_eq!(
            destination(Path::new("/dev/stdout")).ok(),
            Some(Destination::Stdout)
        );
        assert_eq!(
            destination(Path::new("/dev/null")).ok(),
            Some(Destination::Through("/dev/null".into()))
        );
    }
}
