//! `feny check`: validate a scene without rendering, and summarise it.

use std::path::PathBuf;

use feny::error::Result;
use feny::pipeline;

/// Arguments of `feny check`.
#[derive(clap::Args)]
pub struct CheckArgs {
    /// The scene file (RON).
    scene: PathBuf,
}

/// Prints the summary on standard output and the mesh warnings on standard error.
pub fn run(args: &CheckArgs) -> Result<()> {
    let scene = feny::scene::load(&args.scene)?;
    out!(
        "{}",
        pipeline::scene_summary(&args.scene, &scene).trim_end()
    );
    for warning in pipeline::mode_warnings(&scene) {
        eprintln!("{warning}");
    }
    for warning in pipeline::degenerate_warnings(&scene) {
        eprintln!("{warning}");
    }
    Ok(())
}
