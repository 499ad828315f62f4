//! Output patterns such as `out/frame_####.png`: which file holds a frame, and which frames
//! have no file yet.

use std::path::{Path, PathBuf};

use crate::anim::FrameRange;

/// The frames of `range` whose file of `pattern` does not exist (a frame is complete when its
/// file exists: files are written whole or not at all).
pub fn missing_frames(pattern: &Path, range: FrameRange) -> Vec<u32> {
    (range.start..range.end)
        .filter(|&f| !frame_path(pattern, f).is_file())
        .collect()
}

/// Frame numbers as a compact list of runs, e.g. `3-5,9`, as Slurm's `--array` takes it.
pub fn compact_list(frames: &[u32]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < frames.len() {
        let mut j = i;
        while j + 1 < frames.len() && frames[j + 1] == frames[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            frames[i].to_string()
        } else {
            format!("{}-{}", frames[i], frames[j])
        });
        i = j + 1;
    }
    out.join(",")
}

/// Whether an output path is a frame pattern (its file name has a run of `#`).
pub fn is_pattern(path: &Path) -> bool {
    path.file_name()
        .is_some_and(|n| n.to_string_lossy().contains('#'))
}

/// The output path of frame `frame`: the last run of `#` in the file name becomes the index,
/// zero-padded to the run's length (`frame_####.png`, 7 → `frame_0007.png`; longer indices
/// keep all their digits).
pub fn frame_path(pattern: &Path, frame: u32) -> PathBuf {
    let Some(name) = pattern
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
    else {
        return pattern.to_path_buf();
    };
    let Some(end) = name.rfind('#') else {
        return pattern.to_path_buf();
    };
    let start = name[..end].trim_end_matches('#').len();
    let width = end + 1 - start;
    let new = format!("{}{frame:0width$}{}", &name[..start], &name[end + 1..]);
    pattern.with_file_name(new)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_pad_to_the_run_of_hashes() {
        let p = Path::new("out/frame_####.png");
        assert_eq!(frame_path(p, 7), PathBuf::from("out/frame_0007.png"));
        assert_eq!(frame_path(p, 12345), PathBuf::from("out/frame_12345.png"));
        assert_eq!(
            frame_path(Path::new("a#b##.png"), 3),
            PathBuf::from("a#b03.png")
        );
        assert!(is_pattern(p));
        assert!(!is_pattern(Path::new("out#/frame.png")));
    }

    #[test]
    fn missing_frames_are_listed_as_runs() {
        assert_eq!(compact_list(&[3, 4, 5, 9, 11, 12]), "3-5,9,11-12");
        assert_eq!(compact_list(&[]), "");
    }
}
