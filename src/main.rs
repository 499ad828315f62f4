//! The `feny` command line: parse arguments, call the command's module under `cli/`, print
//! errors, set the exit code. Each command is a thin layer over the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Writes a line to standard output. When the reader has gone away (`feny check s.ron | head -1`)
/// feny stops quietly, as Unix tools do, instead of panicking on the broken pipe.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($arg)*)
            && e.kind() == std::io::ErrorKind::BrokenPipe
        {
            std::process::exit(0);
        }
    }};
}

mod cli {
    pub mod bench;
    pub mod check;
    pub mod frames;
    pub mod relight;
    pub mod render;
    pub mod watch;
}

#[derive(Parser)]
#[command(name = "feny", version, about = "A fast, data-oriented CPU ray tracer", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to a PNG image (and, on request, its term images).
    Render(cli::render::RenderArgs),
    /// Validate a scene without rendering, and summarise it.
    Check(cli::check::CheckArgs),
    /// Recombine a `render --aov` EXR with new light colours, without tracing.
    Relight(cli::relight::RelightArgs),
    /// Measure ray throughput (closest hit, packets, occlusion) on a mesh or a scene's triangles.
    Bench(cli::bench::BenchArgs),
    /// List the frames of a range whose file does not exist yet (`--missing`).
    Frames(cli::frames::FramesArgs),
    /// Serve a live preview page that re-renders on every save, with passes and relighting.
    Watch(cli::watch::WatchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => cli::render::run(&args),
        Command::Check(args) => cli::check::run(&args),
        Command::Relight(args) => cli::relight::run(&args),
        Command::Bench(args) => cli::bench::run(&args),
        Command::Frames(args) => cli::frames::run(&args),
        Command::Watch(args) => cli::watch::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprint!("{}", e.report());
            ExitCode::FAILURE
        }
    }
}
