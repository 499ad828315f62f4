//! `feny frames --missing`: which frames of a range have no file yet (for resubmitting the
//! frames that a cluster run lost).

use std::path::PathBuf;

use feny::error::{Error, Result};

#[derive(clap::Args)]
pub struct FramesArgs {
    /// The output pattern the frames were rendered to, e.g. `out/frame_####.png`.
    pub pattern: PathBuf,
    /// The frames to look for, e.g. `0..=119`.
    #[arg(long, value_name = "RANGE")]
    pub frames: String,
    /// List the frames whose file does not exist (the only listing so far; required).
    #[arg(long, required = true)]
    pub missing: bool,
    /// Print one compact line of runs, e.g. `3-5,9`, as `sbatch --array=` takes it, instead of
    /// one frame per line.
    #[arg(long)]
    pub compact: bool,
}

/// Prints the missing frames on standard output (nothing when all exist) and a count on
/// standard error.
pub fn run(args: &FramesArgs) -> Result<()> {
    if !feny::frames::is_pattern(&args.pattern) {
        return Err(Error::Usage(format!(
            "`{}` is not a frame pattern: give the output pattern with #s, e.g. `out/frame_####.png`",
            args.pattern.display()
        )));
    }
    let range = feny::anim::FrameRange::parse(&args.frames)
        .map_err(|m| Error::Usage(format!("--frames: {m}")))?;
    let missing = feny::frames::missing_frames(&args.pattern, range);
    if args.compact {
        if !missing.is_empty() {
            out!("{}", feny::frames::compact_list(&missing));
        }
    } else {
        for f in &missing {
            out!("{f}");
        }
    }
    eprintln!(
        "{} of {} frames of {range} missing for {}",
        missing.len(),
        range.len(),
        args.pattern.display()
    );
    Ok(())
}
