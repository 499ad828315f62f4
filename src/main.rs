//! The `feny` command line: parse arguments, call the library, print errors, set the exit code.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};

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

mod bench_cmd;
mod cli {
    pub mod frames;
    pub mod watch;
}

use feny::error::{Error, Result};
use feny::film::{self, Film};
use feny::flat::{self, FlatScene};
use feny::render::{self, RenderOptions, RenderStats};
use feny::scene::{self, Mode, Scene, Settings};

#[derive(Parser)]
#[command(name = "feny", version, about = "A fast, data-oriented CPU ray tracer", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to a PNG image (and, on request, its term images).
    Render(RenderArgs),
    /// Validate a scene without rendering, and summarise it.
    Check {
        /// The scene file (RON).
        scene: PathBuf,
    },
    /// Recombine a `render --aov` EXR with new light colours, without tracing.
    Relight(RelightArgs),
    /// Measure ray throughput (closest hit, packets, occlusion) on a mesh or a scene's triangles.
    Bench(bench_cmd::BenchArgs),
    /// List the frames of a range whose file does not exist yet (`--missing`).
    Frames(cli::frames::FramesArgs),
    /// Serve a live preview page that re-renders on every save, with passes and relighting.
    Watch(cli::watch::WatchArgs),
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    /// Ray casting: nearest hit, local shading only.
    Cast,
    /// Whitted ray tracing: shadows, reflection, refraction.
    Trace,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// The scene file (RON).
    scene: PathBuf,
    /// The output image (PNG).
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
    /// Also write each term as a PNG: PREFIX.emission.png, PREFIX.diffuse.png, ...,
    /// PREFIX.<light>.<term>.png.
    #[arg(long, value_name = "PREFIX")]
    terms: Option<PathBuf>,
    /// Also write every term buffer and AOV (depth, normal, albedo, object id) as one
    /// multi-layer OpenEXR (channels `<light>.<term>.R/G/B`, …; for `feny relight`).
    #[arg(long, value_name = "OUT.exr")]
    aov: Option<PathBuf>,
    /// Lossless compression of the --aov file: none (fastest, largest), rle, zip, piz.
    #[arg(long, value_name = "KIND", default_value = "zip", value_parser = film::exr::parse_compression)]
    aov_compression: film::exr::AovCompression,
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render_command(&args),
        Command::Check { scene } => check_command(&scene),
        Command::Bench(args) => bench_cmd::run(&args),
        Command::Relight(args) => relight_command(&args),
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

/// The scene's settings with the command line's overrides, checked.
fn settings_with_overrides(scene: &Scene, args: &RenderArgs) -> Result<Settings> {
    let mut s = scene.settings;
    if let Some(w) = args.width {
        s.width = w;
    }
    if let Some(h) = args.height {
        s.height = h;
    }
    if let Some(n) = args.spp {
        if n == 0 {
            return Err(Error::Usage("--spp must be at least 1".into()));
        }
        s.samples = n;
    }
    if let Some(m) = args.mode {
        s.mode = match m {
            ModeArg::Cast => Mode::Cast,
            ModeArg::Trace => Mode::Trace,
        };
    }
    scene::check_resolution(s.width, s.height)
        .map_err(|m| Error::Usage(format!("{m}; lower --width/--height")))?;
    Ok(s)
}

/// The most worker threads `--threads` accepts: far above any machine feny runs on, and low
/// enough that the thread stacks fit in memory (rayon panics when it cannot spawn them).
const MAX_THREADS: usize = 256;

/// Checks the arguments that need no scene.
fn check_render_args(args: &RenderArgs) -> Result<()> {
    if args.threads > MAX_THREADS {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        return Err(Error::Usage(format!(
            "--threads {}: at most {MAX_THREADS} worker threads (this machine has {cores} cores; 0 uses them all)",
            args.threads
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

fn render_command(args: &RenderArgs) -> Result<()> {
    check_render_args(args)?;
    if args.frames.is_some() || args.shard.is_some() || feny::frames::is_pattern(&args.output) {
        return sequence_command(args);
    }
    let started = Instant::now();
    let mut scene = scene::load(&args.scene)?;
    if !args.quiet {
        warn_degenerate(&scene);
    }
    let time = args.time.unwrap_or(0.0);
    if !time.is_finite() {
        return Err(Error::Usage(
            "--time must be a finite number of seconds".into(),
        ));
    }
    feny::anim::animate_scene(&mut scene, time);
    feny::anim::check_camera(&scene.world)
        .map_err(|m| Error::Usage(format!("at --time {time}: {m}")))?;
    let settings = settings_with_overrides(&scene, args)?;
    film::atomic::check_writable(&args.output)?;
    if let Some(prefix) = &args.terms {
        film::atomic::check_writable(&prefix.with_extension("x.png"))?;
    }
    if let Some(aov) = &args.aov {
        film::atomic::check_writable(aov)?;
    }
    feny::shade::set_detailed_timing(args.stats);
    let meshes = flat::build_meshes(&scene);
    let flat = FlatScene::extract(&scene, &meshes, settings);
    let setup = started.elapsed();

    let options = RenderOptions {
        threads: args.threads,
        packets: !args.no_packets,
    };
    // Only what the outputs read is kept for the whole frame; the PNG streams out in bands.
    let spec = film_spec(&settings, args.terms.is_some(), args.aov.is_some(), None);
    check_film_memory(&spec, 1, &settings, flat.lights.names.len(), args)?;
    let tiles = u64::from(settings.width.div_ceil(render::TILE))
        * u64::from(settings.height.div_ceil(render::TILE));
    let bar = progress_bar(args.quiet, tiles);
    let tick = |n: u64| bar.inc(n);
    let mut renderer = render::Renderer::new(options);
    let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
    // Stage every output; they appear together at commit, or (on any error) none does and
    // the older files stay as they were. The image streams into its staged file as it renders.
    let mut outputs = film::atomic::OutputSet::new();
    let mut rendered = None;
    outputs.write(&args.output, |out| {
        let stats = film::png_out::write_rows(out, settings.width, settings.height, |rows| {
            renderer.render_streaming(
                &flat,
                &spec,
                &mut film,
                Some(&tick),
                settings.encoding,
                rows,
            )
        })?;
        rendered = Some(stats);
        Ok(())
    })?;
    let stats = rendered.unwrap_or_default();
    bar.finish_and_clear();

    let write_start = Instant::now();
    if let Some(prefix) = &args.terms {
        write_term_pngs(
            &mut outputs,
            &film,
            prefix,
            settings.encoding,
            settings.mode,
        )?;
    }
    let write_time = write_start.elapsed();
    let aov_start = Instant::now();
    if let Some(aov) = &args.aov {
        film::exr::write_aov_into(
            &mut outputs,
            aov,
            &film,
            settings.encoding,
            args.aov_compression,
        )?;
    }
    outputs.commit()?;
    let aov_time = aov_start.elapsed();
    if !args.quiet {
        print_summary(&args.output, &settings, &stats);
    }
    if args.stats {
        print_stats(&stats, setup, write_time);
        if args.aov.is_some() {
            out!("stats aov_write_ms={:.3}", aov_time.as_secs_f64() * 1e3);
        }
    }
    Ok(())
}

/// `feny render --frames ...`: an animation as a sequence of images.
fn sequence_command(args: &RenderArgs) -> Result<()> {
    use feny::frames::{self, SequenceOptions, Shard};
    if !frames::is_pattern(&args.output) {
        return Err(Error::Usage(format!(
            "rendering frames needs an output pattern with #s for the frame index, e.g. `-o out/frame_####.png` (got `{}`)",
            args.output.display()
        )));
    }
    if let Some(prefix) = &args.terms
        && !frames::is_pattern(prefix)
    {
        return Err(Error::Usage(
            "with frames, --terms PREFIX needs #s for the frame index too, e.g. `--terms out/terms_####`".into(),
        ));
    }
    if let Some(aov) = &args.aov
        && !frames::is_pattern(aov)
    {
        return Err(Error::Usage(
            "with frames, --aov needs #s for the frame index too, e.g. `--aov out/aov_####.exr`"
                .into(),
        ));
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
    let mut scene = scene::load(&args.scene)?;
    if !args.quiet {
        warn_degenerate(&scene);
    }
    let settings = settings_with_overrides(&scene, args)?;
    let range = match &args.frames {
        Some(r) => feny::anim::FrameRange::parse(r).map_err(|m| Error::Usage(format!("--frames: {m}")))?,
        None => frames::default_range(&scene).ok_or_else(|| {
            Error::Usage("the scene has no animation length: give --frames, e.g. `--frames 0..=119`, or set `frames` or `duration` in its settings".into())
        })?,
    };
    feny::anim::check_frame_count(range).map_err(Error::Usage)?;
    // Folders of the other outputs (the image's is checked by the sequence itself): created,
    // or reported now rather than after the first frame.
    if let Some(&first) = frames::shard_frames(range, shard).first() {
        if let Some(prefix) = &args.terms {
            let sample = frames::frame_path(prefix, first).with_extension("x.png");
            film::atomic::check_writable(&sample)?;
        }
        if let Some(aov) = &args.aov {
            film::atomic::check_writable(&frames::frame_path(aov, first))?;
        }
    }
    let spec = film_spec(
        &settings,
        args.terms.is_some(),
        args.aov.is_some(),
        Some(settings.encoding),
    );
    // A film being rendered and one being written.
    check_film_memory(&spec, 2, &settings, scene_light_count(&scene), args)?;
    let options = SequenceOptions {
        film: spec,
        range,
        shard,
        resume: args.resume,
        output: args.output.clone(),
        also: args.terms.iter().chain(&args.aov).cloned().collect(),
        render: RenderOptions {
            threads: args.threads,
            packets: !args.no_packets,
        },
    };
    let planned = frames::shard_frames(range, shard).len() as u64;
    let bar = progress_bar(args.quiet, planned);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} frames [{bar:40}] {pos}/{len}, {per_sec}, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let terms = args.terms.clone();
    let aov = args.aov.clone();
    let aov_compression = args.aov_compression;
    let encoding = settings.encoding;
    let mode = settings.mode;
    let write = |frame: u32, path: &Path, film: &Film| -> Result<()> {
        // Terms and AOVs first, the main image last: its existence marks the frame complete.
        let mut outputs = film::atomic::OutputSet::new();
        if let Some(prefix) = &terms {
            write_term_pngs(
                &mut outputs,
                film,
                &frames::frame_path(prefix, frame),
                encoding,
                mode,
            )?;
        }
        if let Some(aov) = &aov {
            let path = frames::frame_path(aov, frame);
            film::exr::write_aov_into(&mut outputs, &path, film, encoding, aov_compression)?;
        }
        film::png_out::write_rgb8_into(
            &mut outputs,
            path,
            film.width,
            film.height,
            &film.beauty_rgb8(encoding),
        )?;
        outputs.commit()
    };
    let mut sized = false;
    let report =
        frames::render_sequence(&mut scene, settings, &options, write, |t, done, todo| {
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
    if !args.quiet {
        eprintln!(
            "{}
  → {} (frames {range}, shard {}/{})",
            report.summary(&settings),
            args.output.display(),
            shard.index,
            shard.count
        );
    }
    if args.stats {
        out!("{}", report.stats_lines().trim_end());
    }
    if let Some(preview) = &args.preview {
        film::atomic::check_writable(preview)?;
        match frames::write_preview(&args.output, range, settings.fps, 320, preview)? {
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

fn progress_bar(quiet: bool, tiles: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(tiles);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} rendering [{bar:40}] {pos}/{len} tiles, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // Only long renders show the bar (indicatif draws after a short delay anyway).
    bar
}

/// The full-frame buffers the outputs asked for read: `--terms` the term slots (and the path
/// split when tracing: in ray casting nothing is reflected or refracted), `--aov` every buffer.
fn film_spec(
    settings: &Settings,
    terms: bool,
    aov: bool,
    rgb8: Option<scene::Encoding>,
) -> film::FilmSpec {
    film::FilmSpec {
        terms: terms || aov,
        split: aov || (terms && settings.mode == Mode::Trace),
        aovs: aov,
        rgb8,
    }
}

/// The number of lights of a scene (what sizes its term slots).
fn scene_light_count(scene: &Scene) -> usize {
    scene.world.query::<&scene::Light>().iter().count()
}

/// Bytes the system can still give this process (`MemAvailable`), if known.
fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Refuses, before rendering, full-frame buffers (`films` films of `spec`, plus what writing
/// them takes) that would not fit in the available memory, naming the option that asks for them.
fn check_film_memory(
    spec: &film::FilmSpec,
    films: u64,
    settings: &Settings,
    lights: usize,
    args: &RenderArgs,
) -> Result<()> {
    let (w, h) = (settings.width, settings.height);
    let pixels = u64::from(w) * u64::from(h);
    let film_bytes = films * spec.bytes(w, h, lights);
    // Writing: the EXR writer copies every channel once more; a term PNG is summed into one
    // linear buffer and encoded to 8 bits.
    let writing = if args.aov.is_some() {
        spec.bytes(w, h, lights) + 12 * pixels
    } else if args.terms.is_some() {
        15 * pixels
    } else {
        0
    };
    let needed = film_bytes + writing;
    let option = if args.aov.is_some() {
        "--aov"
    } else if args.terms.is_some() {
        "--terms"
    } else {
        "the frame sequence"
    };
    match available_memory() {
        Some(available) if needed > available => Err(Error::Usage(format!(
            "{option} needs {needed} bytes ({:.1} GiB) of full-frame buffers for {w}×{h} pixels with {lights} light{}, but only {available} bytes ({:.1} GiB) are available; lower --width/--height{}",
            needed as f64 / f64::from(1u32 << 30),
            if lights == 1 { "" } else { "s" },
            available as f64 / f64::from(1u32 << 30),
            if option.starts_with("--") {
                format!(" or drop {option}")
            } else {
                String::new()
            }
        ))),
        _ => Ok(()),
    }
}

/// One PNG per summed component and per light term, staged in `outputs`. In ray casting
/// nothing is reflected or refracted and the film keeps no path split: those two images are
/// written black, row by row.
fn write_term_pngs(
    outputs: &mut film::atomic::OutputSet,
    film: &Film,
    prefix: &Path,
    encoding: scene::Encoding,
    mode: Mode,
) -> Result<()> {
    let mut names: Vec<String> = film::COMPONENTS.iter().map(|s| s.to_string()).collect();
    for light in &film.light_names {
        for term in ["ambient", "diffuse", "specular"] {
            names.push(format!("{light}.{term}"));
        }
    }
    let black_row = vec![0u8; 3 * film.width as usize];
    for name in names {
        if matches!(name.as_str(), "reflected" | "refracted") && film.reflected.is_empty() {
            debug_assert_eq!(mode, Mode::Cast, "tracing keeps the path split for --terms");
            let path = PathBuf::from(format!("{}.{name}.png", prefix.display()));
            outputs.write(&path, |w| {
                film::png_out::write_rows(w, film.width, film.height, |rows| {
                    (0..film.height).try_for_each(|_| rows(&black_row))
                })
            })?;
            continue;
        }
        if let Some(pixels) = film.component(&name) {
            // A light name may hold characters a file name cannot.
            let file_name: String = name
                .chars()
                .map(|c| {
                    if matches!(c, '/' | '\\' | '\0') {
                        '_'
                    } else {
                        c
                    }
                })
                .collect();
            let path = PathBuf::from(format!("{}.{file_name}.png", prefix.display()));
            film::png_out::write_png_into(
                outputs,
                &path,
                film.width,
                film.height,
                &pixels,
                encoding,
            )?;
        }
    }
    Ok(())
}

fn print_summary(output: &Path, s: &Settings, stats: &RenderStats) {
    let secs = stats.elapsed.as_secs_f64();
    let rays = stats.rays.primary + stats.rays.shadow + stats.rays.secondary;
    eprintln!(
        "rendered {}×{} at {} spp ({}) in {:.3} s: {} rays ({:.2} Mrays/s) → {}",
        s.width,
        s.height,
        s.samples,
        match s.mode {
            Mode::Cast => "ray casting",
            Mode::Trace => "ray tracing",
        },
        secs,
        rays,
        rays as f64 / secs.max(1e-9) / 1e6,
        output.display()
    );
}

fn print_stats(stats: &RenderStats, setup: std::time::Duration, write: std::time::Duration) {
    let busy = (stats.primary_time + stats.shading_time)
        .as_secs_f64()
        .max(1e-12);
    out!("stats setup_ms={:.3}", setup.as_secs_f64() * 1e3);
    out!("stats render_ms={:.3}", stats.elapsed.as_secs_f64() * 1e3);
    out!("stats write_ms={:.3}", write.as_secs_f64() * 1e3);
    out!(
        "stats primary_rays={} shadow_rays={} secondary_rays={}",
        stats.rays.primary,
        stats.rays.shadow,
        stats.rays.secondary
    );
    out!(
        "stats primary_share={:.3} shading_share={:.3}",
        stats.primary_time.as_secs_f64() / busy,
        stats.shading_time.as_secs_f64() / busy
    );
    // Trace mode: the shading time split into shadow-ray queries, secondary-ray queries and
    // the rest (local shading, including the shading of secondary hits).
    let (shadow, secondary) = (stats.rays.shadow_time, stats.rays.secondary_time);
    let local = stats.shading_time.saturating_sub(shadow + secondary);
    out!(
        "stats shadow_share={:.3} secondary_share={:.3} local_shading_share={:.3}",
        shadow.as_secs_f64() / busy,
        secondary.as_secs_f64() / busy,
        local.as_secs_f64() / busy
    );
}

/// Tells the user which mesh files had zero-area triangles (they are skipped, not rendered).
fn warn_degenerate(scene: &Scene) {
    for m in &scene.meshes {
        if m.degenerate_skipped > 0 {
            eprintln!(
                "warning: {}: skipped {} degenerate (zero-area) triangle{}",
                m.path.display(),
                m.degenerate_skipped,
                if m.degenerate_skipped == 1 { "" } else { "s" }
            );
        }
    }
}

fn check_command(path: &Path) -> Result<()> {
    let scene = scene::load(path)?;
    let world = &scene.world;
    let entities = world.len();
    let mut shapes = std::collections::BTreeMap::<&str, usize>::new();
    for s in world.query::<&scene::Shape>().iter() {
        *shapes.entry(s.kind()).or_default() += 1;
    }
    let mut lights = std::collections::BTreeMap::<&str, usize>::new();
    for l in world.query::<&scene::Light>().iter() {
        *lights.entry(l.kind()).or_default() += 1;
    }
    let list = |m: &std::collections::BTreeMap<&str, usize>| {
        if m.is_empty() {
            "none".to_string()
        } else {
            m.iter()
                .map(|(k, v)| format!("{v} {k}"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    let triangles: usize = scene.meshes.iter().map(|m| m.triangles.len()).sum();
    out!("{}: ok", path.display());
    out!("  entities:  {entities}");
    out!("  shapes:    {}", list(&shapes));
    out!("  lights:    {}", list(&lights));
    out!("  materials: {}", scene.materials.len());
    out!(
        "  meshes:    {} file(s), {triangles} triangles",
        scene.meshes.len()
    );
    let s = &scene.settings;
    out!(
        "  settings:  {}×{}, {} spp, {:?}, {:?} specular, {:?} encoding",
        s.width,
        s.height,
        s.samples,
        s.mode,
        s.specular,
        s.encoding
    );
    let animated = world.query::<&feny::anim::Animation>().iter().count();
    if animated > 0 {
        let range =
            feny::frames::default_range(&scene).map_or("none".to_string(), |r| r.to_string());
        out!(
            "  animation: {animated} animated entities, {} fps, frames {range}",
            s.fps
        );
    }
    // Bottom-level BVHs, as a render builds them (once per mesh file).
    let accels = flat::build_meshes(&scene);
    for (asset, accel) in scene.meshes.iter().zip(&accels) {
        out!("  bvh {}: {}", asset.path.display(), accel.bvh.stats());
    }
    warn_degenerate(&scene);
    Ok(())
}

#[derive(clap::Args)]
struct RelightArgs {
    /// An EXR written by `feny render … --aov`.
    input: PathBuf,
    /// `NAME=R,G,B` multiplies the light's ambient, diffuse and specular colours channel-wise
    /// (`NAME=K`: all channels by K; `NAME=off`: 0). Repeatable; other lights stay as rendered.
    #[arg(long = "light", value_name = "NAME=R,G,B", value_parser = feny::relight::parse_light_edit)]
    lights: Vec<feny::relight::LightEdit>,
    /// The output: a PNG of the relit image, or an .exr with every relit buffer.
    #[arg(short, long)]
    output: PathBuf,
    /// No summary line.
    #[arg(short, long)]
    quiet: bool,
}

fn relight_command(args: &RelightArgs) -> Result<()> {
    let t = feny::relight::relight_file(&args.input, &args.lights, &args.output)?;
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
