//! Replays the fuzz regression corpus (`tests/fuzz-corpus/<target>/`): every input that once
//! crashed a loader, or that the hostile-input sweep found, must now load or fail
//! with an error, never panic. Fast: a few dozen small inputs.

mod fuzz_targets;

use std::path::PathBuf;

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz-corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("corpus entry").path())
        .collect();
    files.sort();
    files
}

/// Runs every corpus input of `target`; returns how many loaded without error.
fn replay(target: &str) -> usize {
    let files = corpus(target);
    assert!(!files.is_empty(), "the {target} corpus is empty");
    let mut loaded = 0;
    for file in files {
        let input = std::fs::read(&file).expect("read corpus input");
        match std::panic::catch_unwind(|| fuzz_targets::run(target, &input)) {
            Ok(Ok(())) => loaded += 1,
            Ok(Err(message)) => assert!(!message.is_empty(), "{}: empty error", file.display()),
            Err(_) => panic!("{}: the {target} loader panicked", file.display()),
        }
    }
    loaded
}

#[test]
fn scene_corpus_never_panics() {
    // The byte-order mark and the huge sphere and cuboid load (and build their BVHs).
    assert_eq!(replay("ron"), 3);
}

#[test]
fn obj_corpus_never_panics() {
    // The 3.3e38 vertex and the comments after values load.
    assert_eq!(replay("obj"), 2);
}

#[test]
fn mtl_corpus_never_panics() {
    assert_eq!(replay("mtl"), 1);
}

#[test]
fn exr_corpus_never_panics() {
    assert_eq!(replay("exr"), 1);
}
