//! `feny relight`: recombine a `render --aov` EXR with new light colours, without tracing.

use std::path::PathBuf;

use feny::error::Result;
use feny::relight::{self, LightEdit};

/// Arguments of `feny relight`.
#[derive(clap::Args)]
pub struct RelightArgs {
    /// An EXR written by `feny render … --aov`.
    input: PathBuf,
    /// `NAME=R,G,B` multiplies the light's ambient, diffuse and specular colours channel-wise
    /// (`NAME=K`: all channels by K; `NAME=off`: 0). Repeatable; other lights stay as rendered.
    #[arg(long = "light", value_name = "NAME=R,G,B", value_parser = relight::parse_light_edit)]
    lights: Vec<LightEdit>,
    /// The output: a PNG of the relit image, or an .exr with every relit buffer.
    #[arg(short, long)]
    output: PathBuf,
    /// No summary line.
    #[arg(short, long)]
    quiet: bool,
}

/// Relights and prints a summary line on standard error.
pub fn run(args: &RelightArgs) -> Result<()> {
    let t = relight::relight_file(&args.input, &args.lights, &args.output)?;
    if !args.quiet {
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        eprintln!(
            "relit {} light(s) in {:.1} ms (read {:.1} ms, write {:.1} ms) → {}",
            args.lights.len(),
            ms(t.combine),
            ms(t.read),
            ms(t.write),
            args.output.display()
        );
    }
    Ok(())
}
