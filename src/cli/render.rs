//! `feny render`: the command-line side of [`feny::pipeline`] (arguments, progress bars,
//! summary lines).

use std::path::PathBuf;

use clap::ValueEnum;

use feny::anim::FrameRange;
use feny::error::{Error, Result};
use feny::film::{self, exr::AovCompression};
use feny::frames::{self, Shard};
use feny::pipeline::{self, FramesRequest, Overrides, RenderRequest};
use feny::render::{self, RenderOptions};
use feny::scene::{self, Encoding, Mode, Scene};

#[derive(Clone, Copy, ValueEnum)]
enum EncodingArg {
    /// 8-bit values are round(clamp(C, 0, 1) · 255).
    Direct,
    /// The sRGB transfer curve first (textures are sRGB-decoded).
    Srgb,
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    /// Ray casting: nearest hit, local shading only.
    Cast,
    /// Whitted ray tracing: shadows, reflection, refraction.
    Trace,
}

/// Arguments of `feny render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// The scene file (RON).
    scene: PathBuf,
    /// The output image; its extension picks the format: .png (8-bit, streamed), .jpg/.jpeg,
    /// .bmp, .tga (8-bit), .exr, .hdr (linear float beauty).
    #[arg(short, long)]
    output: PathBuf,
    /// Image width in pixels (overrides the scene's settings).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides the scene's settings).
    #[arg(long)]
    height: Option<u32>,
    /// Samples per pixel (overrides the scene's settings).
    #[arg(long)]
    spp: Option<u32>,
    /// Worker threads (default: all cores). The output is identical for any count.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Ray casting or ray tracing (overrides the scene's settings).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// The 8-bit output encoding, and how texels become coefficients (overrides the scene's
    /// settings).
    #[arg(long, value_enum, ignore_case = true)]
    encoding: Option<EncodingArg>,
    /// Exposure in stops: radiance is multiplied by 2^STOPS before it is written, in every
    /// output (overrides the scene's settings; e.g. `--exposure 1` doubles, `-1` halves).
    #[arg(long, value_name = "STOPS", allow_negative_numbers = true)]
    exposure: Option<f32>,
    /// Also write each term as a PNG: PREFIX.emission.png, PREFIX.diffuse.png, ...,
    /// PREFIX.<light>.<term>.png.
    #[arg(long, value_name = "PREFIX")]
    terms: Option<PathBuf>,
    /// Also write every term buffer and AOV (depth, normal, albedo, object id) as one
    /// multi-layer OpenEXR (channels `<light>.<term>.R/G/B`, …; for `feny relight`).
    #[arg(long, value_name = "OUT.exr")]
    aov: Option<PathBuf>,
    /// Lossless compression of the --aov file: none (fastest, largest), rle, zip, piz.
    #[arg(long, value_name = "KIND", value_enum, default_value_t = AovCompression::Zip, ignore_case = true)]
    aov_compression: AovCompression,
    /// Trace primary rays one at a time instead of in 8-ray packets (same output).
    #[arg(long)]
    no_packets: bool,
    /// Print where the time went and how many rays of each kind were traced.
    #[arg(long)]
    stats: bool,
    /// No progress bar and no summary line.
    #[arg(short, long)]
    quiet: bool,
    /// Render an animation's frames, e.g. `0..=119` or `0..120`; the output (and --terms)
    /// must then contain `#`s, replaced by the zero-padded frame index (`frame_####.png`).
    /// Default with a `#` output: the scene's `frames`, `duration` or last keyframe.
    #[arg(long, value_name = "RANGE")]
    frames: Option<String>,
    /// Skip frames whose output file already exists (complete: files are written atomically).
    #[arg(long)]
    resume: bool,
    /// Render only frames with `index % N == K` (K in 0..N), e.g. `--shard 0/4`. `auto` takes
    /// K and N from a Slurm job array (`SLURM_ARRAY_TASK_ID`, `_MIN`, `_MAX`, `_STEP`,
    /// `_COUNT`), refusing arrays that would leave frames unowned; `auto/N` from an indexed
    /// job's `JOB_COMPLETION_INDEX` with N completions.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// After the frames, write an animated PNG preview of the whole range (at most 320 pixels
    /// wide), once every frame of it exists (with shards: after the last one finishes).
    #[arg(long, value_name = "OUT.png")]
    preview: Option<PathBuf>,
    /// Render a still of an animated scene at this time in seconds (default 0).
    #[arg(long, value_name = "SECONDS")]
    time: Option<f32>,
}

impl RenderArgs {
    /// The library's request for these arguments.
    fn request(&self) -> RenderRequest {
        RenderRequest {
            output: self.output.clone(),
            overrides: Overrides {
                width: self.width,
                height: self.height,
                samples: self.spp,
                mode: self.mode.map(|m| match m {
                    ModeArg::Cast => Mode::Cast,
                    ModeArg::Trace => Mode::Trace,
                }),
                encoding: self.encoding.map(|e| match e {
                    EncodingArg::Direct => Encoding::Direct,
                    EncodingArg::Srgb => Encoding::Srgb,
                }),
                exposure: self.exposure,
            },
            terms: self.terms.clone(),
            aov: self.aov.clone(),
            aov_compression: self.aov_compression,
            render: RenderOptions {
                threads: self.threads,
                packets: !self.no_packets,
            },
            detailed_timing: self.stats,
            time: self.time.unwrap_or(0.0),
        }
    }
}

/// The most worker threads `--threads` accepts: far above any machine feny runs on, and low
/// enough that the thread stacks fit in memory (rayon panics when it cannot spawn them).
const MAX_THREADS: usize = 256;

/// Checks the arguments that need no scene.
fn check_args(args: &RenderArgs) -> Result<()> {
    if args.threads > MAX_THREADS {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        return Err(Error::Usage(format!(
            "--threads {}: at most {MAX_THREADS} worker threads (this machine has {cores} cores; 0 uses them all)",
            args.threads
        )));
    }
    let format = film::output::ImageFormat::from_path(&args.output)?;
    let sequence =
        args.frames.is_some() || args.shard.is_some() || feny::frames::is_pattern(&args.output);
    if sequence && format != film::output::ImageFormat::Png {
        return Err(Error::Usage(format!(
            "-o {}: a frame sequence is written as PNG frames; use a `.png` pattern such as `-o out/frame_####.png`",
            args.output.display()
        )));
    }
    let to_stdout = film::atomic::destination(&args.output)? == film::atomic::Destination::Stdout;
    if to_stdout && args.stats {
        return Err(Error::Usage(
            "--stats prints to standard output, which `-o -` uses for the image; write the image to a file"
                .into(),
        ));
    }
    Ok(())
}

/// Loads the scene and tells the user which mesh files had zero-area triangles.
fn load_scene(args: &RenderArgs) -> Result<Scene> {
    let scene = scene::load(&args.scene)?;
    if !args.quiet {
        for warning in pipeline::degenerate_warnings(&scene) {
            eprintln!("{warning}");
        }
    }
    Ok(scene)
}

/// Runs `feny render`: a still, or a frame sequence when asked for frames or given a pattern.
pub fn run(args: &RenderArgs) -> Result<()> {
    check_args(args)?;
    if args.frames.is_some() || args.shard.is_some() || frames::is_pattern(&args.output) {
        return run_frames(args);
    }
    let mut scene = load_scene(args)?;
    let request = args.request();

    // Render with a progress bar over the tiles
    let settings = pipeline::settings_with_overrides(&scene, &request.overrides)?;
    let tiles = u64::from(settings.width.div_ceil(render::TILE))
        * u64::from(settings.height.div_ceil(render::TILE));
    let bar = progress_bar(args.quiet, tiles);
    let tick = |n: u64| bar.inc(n);
    let report = pipeline::render_still(&mut scene, &request, Some(&tick))?;
    bar.finish_and_clear();

    // Report
    if !args.quiet {
        eprintln!(
            "{}",
            pipeline::summary_line(&args.output, &report.settings, &report.stats)
        );
    }
    if args.stats {
        let lines = pipeline::stats_lines(&report.stats, report.setup, report.term_write);
        out!("{}", lines.trim_end());
        if args.aov.is_some() {
            out!(
                "stats aov_write_ms={:.3}",
                report.aov_write.as_secs_f64() * 1e3
            );
        }
    }
    Ok(())
}

/// `feny render --frames ...`: an animation as a sequence of images.
fn run_frames(args: &RenderArgs) -> Result<()> {
    // Parse what the library takes parsed
    if !frames::is_pattern(&args.output) {
        return Err(Error::Usage(format!(
            "rendering frames needs an output pattern with #s for the frame index, e.g. `-o out/frame_####.png` (got `{}`)",
            args.output.display()
        )));
    }
    if args.time.is_some() {
        return Err(Error::Usage(
            "--time renders a still; with frames, each frame's time is its index / fps".into(),
        ));
    }
    let shard = match &args.shard {
        Some(s) if s.starts_with("auto") => {
            Shard::from_env(s, |name| std::env::var(name).ok()).map_err(Error::Usage)?
        }
        Some(s) => Shard::parse(s).map_err(Error::Usage)?,
        None => Shard::ALL,
    };
    let range = match &args.frames {
        Some(r) => Some(FrameRange::parse(r).map_err(|m| Error::Usage(format!("--frames: {m}")))?),
        None => None,
    };
    let mut scene = load_scene(args)?;
    let request = args.request();
    let sequence = FramesRequest {
        range,
        shard,
        resume: args.resume,
    };

    // Render with a progress bar over the frames
    let bar = progress_bar(args.quiet, 0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} frames [{bar:40}] {pos}/{len}, {per_sec}, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut sized = false;
    let report = pipeline::render_frames(&mut scene, &request, &sequence, &mut |t, done, todo| {
        if !sized {
            bar.set_length(todo as u64);
            sized = true;
        }
        bar.set_position(done as u64);
        bar.set_message(format!(
            "frame {} in {:.0} ms",
            t.frame,
            t.total().as_secs_f64() * 1e3
        ));
    })?;
    bar.finish_and_clear();

    // Report, then write the preview once every frame exists
    let range = report.range;
    if !args.quiet {
        eprintln!(
            "{}
  → {} (frames {range}, shard {}/{})",
            report.sequence.summary(&report.settings),
            args.output.display(),
            shard.index,
            shard.count
        );
    }
    if args.stats {
        out!("{}", report.sequence.stats_lines().trim_end());
    }
    if let Some(preview) = &args.preview {
        film::atomic::check_writable(preview)?;
        let fps = report.settings.fps;
        match frames::write_preview(&args.output, range, fps, 320, preview)? {
            Ok(n) if !args.quiet => eprintln!("preview: {n} frames → {}", preview.display()),
            Ok(_) => {}
            Err(missing) => eprintln!(
                "preview not written: {} frame(s) of {range} do not exist yet (first: {}); other shards may still be rendering",
                missing.len(),
                missing[0]
            ),
        }
    }
    Ok(())
}

fn progress_bar(quiet: bool, length: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(length);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} rendering [{bar:40}] {pos}/{len} tiles, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}
