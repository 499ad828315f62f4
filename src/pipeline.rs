//! The render pipeline as a library call: a loaded scene and a [`RenderRequest`] in, the
//! image (and, on request, its term PNGs and AOV EXR) written, stats out. `feny render` is a
//! thin layer over [`render_still`] and [`render_frames`]; a program can call them the same way.
//!
//! ```no_run
//! use feny::pipeline::{self, RenderRequest};
//! let mut scene = feny::scene::load("scene.ron".as_ref())?;
//! let request = RenderRequest::new("out/image.png".into());
//! let report = pipeline::render_still(&mut scene, &request, None)?;
//! eprintln!("{}", pipeline::summary_line(&request.output, &report.settings, &report.stats));
//! # Ok::<(), feny::Error>(())
//! ```

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::anim::{self, FrameRange};
use crate::error::{Error, Result};
use crate::film::{self, Film, FilmSpec, exr::AovCompression};
use crate::flat::{self, FlatScene};
use crate::frames::{self, SequenceOptions, SequenceReport, Shard};
use crate::render::{self, RenderOptions, RenderStats};
use crate::scene::{self, Encoding, Mode, Scene, Settings};

/// Values that replace the scene's settings for one render (`None`: the scene's).
#[derive(Clone, Copy, Debug, Default)]
pub struct Overrides {
    /// Image width in pixels.
    pub width: Option<u32>,
    /// Image height in pixels.
    pub height: Option<u32>,
    /// Samples per pixel (at least 1).
    pub samples: Option<u32>,
    /// Ray casting or ray tracing.
    pub mode: Option<Mode>,
    /// The 8-bit output encoding.
    pub encoding: Option<Encoding>,
    /// Exposure in stops (see [`Settings::exposure`]).
    pub exposure: Option<f32>,
}

/// What to render and where to write it.
#[derive(Clone, Debug)]
pub struct RenderRequest {
    /// The image (PNG; `-` for standard output). For a sequence, a pattern with `#`s.
    pub output: PathBuf,
    /// Settings that replace the scene's.
    pub overrides: Overrides,
    /// Also write each term as `PREFIX.<term>.png` (see [`term_png_path`]).
    pub terms: Option<PathBuf>,
    /// Also write every term buffer and AOV as one multi-layer EXR.
    pub aov: Option<PathBuf>,
    /// The lossless compression of the AOV file.
    pub aov_compression: AovCompression,
    /// Threads and packets.
    pub render: RenderOptions,
    /// Time shading's parts separately (for [`stats_lines`]; costs a little).
    pub detailed_timing: bool,
    /// The time in seconds a still of an animated scene shows.
    pub time: f32,
}

impl RenderRequest {
    /// A request for `output` with the scene's settings and no extra outputs.
    pub fn new(output: PathBuf) -> RenderRequest {
        RenderRequest {
            output,
            overrides: Overrides::default(),
            terms: None,
            aov: None,
            aov_compression: AovCompression::Zip,
            render: RenderOptions::default(),
            detailed_timing: false,
            time: 0.0,
        }
    }
}

/// What [`render_still`] did, and how long its parts took.
#[derive(Clone, Debug)]
pub struct StillReport {
    /// The settings rendered with (the scene's, with the overrides).
    pub settings: Settings,
    /// The renderer's counts and times.
    pub stats: RenderStats,
    /// Animating, building and extracting the flat scene (from the call, not from loading).
    pub setup: Duration,
    /// Encoding the term PNGs.
    pub term_write: Duration,
    /// Encoding the AOV EXR and committing every output.
    pub aov_write: Duration,
}

/// The scene's settings with the overrides, checked.
pub fn settings_with_overrides(scene: &Scene, overrides: &Overrides) -> Result<Settings> {
    let mut s = scene.settings;
    if let Some(w) = overrides.width {
        s.width = w;
    }
    if let Some(h) = overrides.height {
        s.height = h;
    }
    if let Some(n) = overrides.samples {
        if n == 0 {
            return Err(Error::Usage("--spp must be at least 1".into()));
        }
        s.samples = n;
    }
    if let Some(m) = overrides.mode {
        s.mode = m;
    }
    if let Some(e) = overrides.encoding {
        s.encoding = e;
    }
    if let Some(stops) = overrides.exposure {
        scene::file::check_exposure(stops).map_err(|m| Error::Usage(format!("--exposure: {m}")))?;
        s.exposure = stops;
    }
    scene::check_resolution(s.width, s.height)
        .map_err(|m| Error::Usage(format!("{m}; lower --width/--height")))?;
    Ok(s)
}

/// Renders one image of `scene` at `request.time` and writes every requested output. All
/// outputs appear together at the end, or (on any error) none does and older files stay.
/// `tick` is called with the number of tiles finished, for a progress bar.
pub fn render_still(
    scene: &mut Scene,
    request: &RenderRequest,
    tick: Option<&(dyn Fn(u64) + Sync)>,
) -> Result<StillReport> {
    // Pose the scene at the requested time and check the outputs can be written
    let started = Instant::now();
    let time = request.time;
    if !time.is_finite() {
        return Err(Error::Usage(
            "--time must be a finite number of seconds".into(),
        ));
    }
    anim::animate_scene(scene, time);
    anim::check_camera(&scene.world).map_err(|m| Error::Usage(format!("at --time {time}: {m}")))?;
    let settings = settings_with_overrides(scene, &request.overrides)?;
    let format = film::output::ImageFormat::from_path(&request.output)?;
    film::atomic::check_writable(&request.output)?;
    if let Some(prefix) = &request.terms {
        film::atomic::check_writable(&prefix.with_extension("x.png"))?;
    }
    if let Some(aov) = &request.aov {
        film::atomic::check_writable(aov)?;
    }

    // Build the flat scene
    crate::shade::set_detailed_timing(request.detailed_timing);
    let meshes = flat::build_meshes(scene);
    let flat = FlatScene::extract(scene, &meshes, settings);
    let setup = started.elapsed();

    // Size the film: only what the outputs read is kept for the whole frame
    // (a float format reads the linear beauty, kept as one buffer, not as the term slots)
    let mut spec = film_spec(
        &settings,
        request.terms.is_some(),
        request.aov.is_some(),
        None,
    );
    spec.linear |= format.is_float();
    check_film_memory(&spec, 1, &settings, flat.lights.names.len(), request)?;
    let mut renderer = render::Renderer::new(request.render);
    let mut film = Film::with_spec(0, 0, Vec::new(), &spec);

    // Render, streaming a PNG into its staged file band by band (other formats are written
    // whole: the encoded rows are kept for an 8-bit one, the film's beauty read for a float one)
    let mut outputs = film::atomic::OutputSet::new();
    let mut rendered = None;
    outputs.write(&request.output, |out| {
        let (width, height) = (settings.width, settings.height);
        let stats = if format == film::output::ImageFormat::Png {
            film::png_out::write_rows(out, width, height, |rows| {
                renderer.render_streaming(&flat, &spec, &mut film, tick, settings.encoding, rows)
            })?
        } else {
            let mut rgb = Vec::new();
            let keep_rows = !format.is_float();
            let mut sink = |rows: &[u8]| {
                if keep_rows {
                    rgb.extend_from_slice(rows);
                }
                Ok(())
            };
            let stats = renderer.render_streaming(
                &flat,
                &spec,
                &mut film,
                tick,
                settings.encoding,
                &mut sink,
            )?;
            if keep_rows {
                film::output::write_rgb8(out, format, width, height, &rgb)?;
            } else {
                film::output::write_linear(out, format, width, height, &film.beauty_linear())?;
            }
            stats
        };
        rendered = Some(stats);
        Ok(())
    })?;
    let stats = rendered.unwrap_or_default();

    // Stage the term images and the AOV file, then commit every output together
    let write_start = Instant::now();
    if let Some(prefix) = &request.terms {
        write_term_pngs(
            &mut outputs,
            &film,
            prefix,
            settings.encoding,
            settings.mode,
        )?;
    }
    let term_write = write_start.elapsed();
    let aov_start = Instant::now();
    if let Some(aov) = &request.aov {
        film::exr::write_aov_into(
            &mut outputs,
            aov,
            &film,
            settings.encoding,
            request.aov_compression,
        )?;
    }
    outputs.commit()?;
    Ok(StillReport {
        settings,
        stats,
        setup,
        term_write,
        aov_write: aov_start.elapsed(),
    })
}

/// Which frames [`render_frames`] renders, and what it writes after them.
#[derive(Clone, Debug)]
pub struct FramesRequest {
    /// The frames (`None`: the scene's `frames`, `duration` or last keyframe).
    pub range: Option<FrameRange>,
    /// The share of the frames this process renders.
    pub shard: Shard,
    /// Skip frames whose image already exists.
    pub resume: bool,
}

/// What [`render_frames`] did.
#[derive(Debug)]
pub struct FramesReport {
    /// The settings rendered with.
    pub settings: Settings,
    /// The range rendered (from the request or the scene).
    pub range: FrameRange,
    /// Per-frame timings, skipped frames, cleanup.
    pub sequence: SequenceReport,
}

/// Progress of a sequence: the frame just written, frames done, frames to do.
pub type FrameProgress<'a> = &'a mut dyn FnMut(&frames::FrameTiming, usize, usize);

/// Renders an animation as a sequence of images: `request.output` (and `terms`, `aov`) are
/// patterns whose `#`s become the zero-padded frame index.
pub fn render_frames(
    scene: &mut Scene,
    request: &RenderRequest,
    sequence: &FramesRequest,
    progress: FrameProgress,
) -> Result<FramesReport> {
    // Check the patterns and the range
    if !frames::is_pattern(&request.output) {
        return Err(Error::Usage(format!(
            "rendering frames needs an output pattern with #s for the frame index, e.g. `-o out/frame_####.png` (got `{}`)",
            request.output.display()
        )));
    }
    if let Some(prefix) = &request.terms
        && !frames::is_pattern(prefix)
    {
        return Err(Error::Usage(
            "with frames, --terms PREFIX needs #s for the frame index too, e.g. `--terms out/terms_####`".into(),
        ));
    }
    if let Some(aov) = &request.aov
        && !frames::is_pattern(aov)
    {
        return Err(Error::Usage(
            "with frames, --aov needs #s for the frame index too, e.g. `--aov out/aov_####.exr`"
                .into(),
        ));
    }
    let settings = settings_with_overrides(scene, &request.overrides)?;
    let range = match sequence.range {
        Some(r) => r,
        None => frames::default_range(scene).ok_or_else(|| {
            Error::Usage("the scene has no animation length: give --frames, e.g. `--frames 0..=119`, or set `frames` or `duration` in its settings".into())
        })?,
    };
    anim::check_frame_count(range).map_err(Error::Usage)?;

    // Check the other outputs' folders now rather than after the first frame (the image's is
    // checked by the sequence itself)
    let shard = sequence.shard;
    if let Some(&first) = frames::shard_frames(range, shard).first() {
        if let Some(prefix) = &request.terms {
            let sample = frames::frame_path(prefix, first).with_extension("x.png");
            film::atomic::check_writable(&sample)?;
        }
        if let Some(aov) = &request.aov {
            film::atomic::check_writable(&frames::frame_path(aov, first))?;
        }
    }

    // Size the films: one being rendered and one being written
    let spec = film_spec(
        &settings,
        request.terms.is_some(),
        request.aov.is_some(),
        Some(settings.encoding),
    );
    let lights = scene::light_counts(&scene.world)
        .iter()
        .map(|(_, n)| n)
        .sum();
    check_film_memory(&spec, 2, &settings, lights, request)?;
    let options = SequenceOptions {
        film: spec,
        range,
        shard,
        resume: sequence.resume,
        output: request.output.clone(),
        also: request.terms.iter().chain(&request.aov).cloned().collect(),
        render: request.render,
    };

    // Render the frames; each frame's outputs appear together, the main image last
    let (encoding, mode) = (settings.encoding, settings.mode);
    let write = |frame: u32, path: &Path, film: &Film| -> Result<()> {
        // Terms and AOVs first, the main image last: its existence marks the frame complete.
        let mut outputs = film::atomic::OutputSet::new();
        if let Some(prefix) = &request.terms {
            let prefix = frames::frame_path(prefix, frame);
            write_term_pngs(&mut outputs, film, &prefix, encoding, mode)?;
        }
        if let Some(aov) = &request.aov {
            let path = frames::frame_path(aov, frame);
            let compression = request.aov_compression;
            film::exr::write_aov_into(&mut outputs, &path, film, encoding, compression)?;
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
    let report = frames::render_sequence(scene, settings, &options, write, progress)?;
    Ok(FramesReport {
        settings,
        range,
        sequence: report,
    })
}

/// The full-frame buffers the outputs read: `terms` the term slots (and the path split when
/// tracing: in ray casting nothing is reflected or refracted), `aov` every buffer.
pub fn film_spec(settings: &Settings, terms: bool, aov: bool, rgb8: Option<Encoding>) -> FilmSpec {
    FilmSpec {
        terms: terms || aov,
        split: aov || (terms && settings.mode == Mode::Trace),
        aovs: aov,
        linear: false,
        rgb8,
    }
}

/// Refuses, before rendering, full-frame buffers (`films` films of `spec`, plus what writing
/// them takes) that would not fit in the available memory, naming the option that asks for them.
fn check_film_memory(
    spec: &FilmSpec,
    films: u64,
    settings: &Settings,
    lights: usize,
    request: &RenderRequest,
) -> Result<()> {
    let (w, h) = (settings.width, settings.height);
    let pixels = u64::from(w) * u64::from(h);
    let film_bytes = films * spec.bytes(w, h, lights);
    // Writing: the EXR writer copies every channel once more; a term PNG is summed into one
    // linear buffer and encoded to 8 bits.
    // A whole (non-PNG) image is held while it is encoded.
    let image = film::output::ImageFormat::from_path(&request.output)
        .map_or(0, |f| f.buffer_bytes_per_pixel() * pixels);
    let writing = image
        + if request.aov.is_some() {
            spec.bytes(w, h, lights) + 12 * pixels
        } else if request.terms.is_some() {
            15 * pixels
        } else {
            0
        };
    let needed = film_bytes + writing;
    let option = if request.aov.is_some() {
        "--aov"
    } else if request.terms.is_some() {
        "--terms"
    } else if image > 0 {
        "writing a whole (non-PNG) image"
    } else {
        "the frame sequence"
    };
    match crate::procfs::available_memory() {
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

/// The names of the term images of a film: the summed components, then each light's terms
/// (`<light>.ambient`, `<light>.diffuse`, `<light>.specular`).
pub fn term_names(film: &Film) -> Vec<String> {
    let mut names: Vec<String> = film::COMPONENTS.iter().map(|s| s.to_string()).collect();
    for light in &film.light_names {
        for term in ["ambient", "diffuse", "specular"] {
            names.push(format!("{light}.{term}"));
        }
    }
    names
}

/// The file of term `name` under `prefix`: `PREFIX.<name>.png`, with the characters a file
/// name cannot hold (a light may be named `a/b`) replaced by `_`.
pub fn term_png_path(prefix: &Path, name: &str) -> PathBuf {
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
    PathBuf::from(format!("{}.{file_name}.png", prefix.display()))
}

/// One PNG per summed component and per light term, staged in `outputs`. In ray casting
/// nothing is reflected or refracted and the film keeps no path split: those two images are
/// written black, row by row.
pub fn write_term_pngs(
    outputs: &mut film::atomic::OutputSet,
    film: &Film,
    prefix: &Path,
    encoding: Encoding,
    mode: Mode,
) -> Result<()> {
    let black_row = vec![0u8; 3 * film.width as usize];
    for name in term_names(film) {
        let path = term_png_path(prefix, &name);
        if matches!(name.as_str(), "reflected" | "refracted") && film.reflected.is_empty() {
            debug_assert_eq!(mode, Mode::Cast, "tracing keeps the path split for --terms");
            outputs.write(&path, |w| {
                film::png_out::write_rows(w, film.width, film.height, |rows| {
                    (0..film.height).try_for_each(|_| rows(&black_row))
                })
            })?;
            continue;
        }
        if let Some(pixels) = film.component(&name) {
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

/// One line for a person: size, samples, mode, time, rays and throughput, output.
pub fn summary_line(output: &Path, s: &Settings, stats: &RenderStats) -> String {
    let secs = stats.elapsed.as_secs_f64();
    let rays = stats.rays.primary + stats.rays.shadow + stats.rays.secondary;
    format!(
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
    )
}

/// Machine-readable `stats key=value …` lines (one per line, each ending in a newline): where
/// the time went and how many rays of each kind were traced.
pub fn stats_lines(stats: &RenderStats, setup: Duration, write: Duration) -> String {
    let busy = (stats.primary_time + stats.shading_time)
        .as_secs_f64()
        .max(1e-12);
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let share = |d: Duration| d.as_secs_f64() / busy;
    // Trace mode: the shading time split into shadow-ray queries, secondary-ray queries and
    // the rest (local shading, including the shading of secondary hits).
    let (shadow, secondary) = (stats.rays.shadow_time, stats.rays.secondary_time);
    let local = stats.shading_time.saturating_sub(shadow + secondary);
    format!(
        "stats setup_ms={:.3}\n\
         stats render_ms={:.3}\n\
         stats write_ms={:.3}\n\
         stats primary_rays={} shadow_rays={} secondary_rays={}\n\
         stats secondary_in_packets={}\n\
         stats primary_share={:.3} shading_share={:.3}\n\
         stats shadow_share={:.3} secondary_share={:.3} local_shading_share={:.3}\n",
        ms(setup),
        ms(stats.elapsed),
        ms(write),
        stats.rays.primary,
        stats.rays.shadow,
        stats.rays.secondary,
        stats.rays.secondary_in_packets,
        share(stats.primary_time),
        share(stats.shading_time),
        share(shadow),
        share(secondary),
        share(local)
    )
}

/// One warning per mesh file that had zero-area triangles (they are skipped, not rendered).
pub fn degenerate_warnings(scene: &Scene) -> Vec<String> {
    scene
        .meshes
        .iter()
        .filter(|m| m.degenerate_skipped > 0)
        .map(|m| {
            format!(
                "warning: {}: skipped {} degenerate (zero-area) triangle{}",
                m.path.display(),
                m.degenerate_skipped,
                if m.degenerate_skipped == 1 { "" } else { "s" }
            )
        })
        .collect()
}

/// `feny check`'s warnings about materials whose reflectivity or transparency the scene's mode
/// ignores: ray casting (`Cast`) shades the first hit only. Named materials by name, inline
/// ones by their entity, MTL materials by name and file; in that order.
pub fn mode_warnings(scene: &Scene) -> Vec<String> {
    if scene.settings.mode != Mode::Cast {
        return Vec::new();
    }
    let ignored = |m: &scene::Material| {
        let mut parts = Vec::new();
        if m.reflectivity != glam::Vec3::ZERO {
            parts.push("reflectivity");
        }
        if m.transparency != glam::Vec3::ZERO {
            parts.push("transparency");
        }
        (!parts.is_empty()).then(|| parts.join(" and "))
    };
    let warning = |what: String, parts: String| {
        format!(
            "warning: {what} has {parts}, which ray casting ignores (the scene's mode is Cast); set `mode: Trace` in its settings or render with --mode trace"
        )
    };
    let world = &scene.world;
    let mut named: Vec<(String, String)> = world
        .query::<(&scene::Material, &scene::MaterialName)>()
        .iter()
        .filter_map(|(m, n)| Some((n.0.clone(), ignored(m)?)))
        .collect();
    named.sort();
    let mut inline: Vec<(u32, String)> = world
        .query::<(&scene::Material, &scene::EntityIndex)>()
        .without::<&scene::MaterialName>()
        .iter()
        .filter_map(|(m, i)| Some((i.0, ignored(m)?)))
        .collect();
    inline.sort();
    let mut out: Vec<String> = named
        .into_iter()
        .map(|(name, parts)| warning(format!("material \"{name}\""), parts))
        .collect();
    out.extend(
        inline
            .into_iter()
            .map(|(i, parts)| warning(format!("the material of entity {i}"), parts)),
    );
    for mesh in &scene.meshes {
        for (m, name) in mesh.materials.iter().zip(&mesh.material_names) {
            if let Some(parts) = ignored(m) {
                let what = format!("material \"{name}\" of {}", mesh.path.display());
                out.push(warning(what, parts));
            }
        }
    }
    out
}

/// `feny check`'s summary of a loaded scene: counts of entities, shapes, lights, materials
/// and triangles, the settings, the animation, and each mesh's BVH (built as a render builds
/// it). Lines end in newlines.
pub fn scene_summary(path: &Path, scene: &Scene) -> String {
    use std::collections::BTreeMap;
    use std::fmt::Write as _;
    // Count shapes and lights by kind
    let world = &scene.world;
    let by_kind = |counts: &[(&'static str, usize)]| -> BTreeMap<&'static str, usize> {
        counts.iter().copied().filter(|&(_, n)| n > 0).collect()
    };
    let shapes = by_kind(&scene::shape_counts(world));
    let lights = by_kind(&scene::light_counts(world));
    let list = |m: &BTreeMap<&str, usize>| {
        if m.is_empty() {
            "none".to_string()
        } else {
            m.iter()
                .map(|(k, v)| format!("{v} {k}"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    };

    // Write the summary lines
    let triangles: usize = scene.meshes.iter().map(|m| m.triangles.len()).sum();
    let mut out = String::new();
    let _ = writeln!(out, "{}: ok", path.display());
    let entities = world.query::<&scene::EntityIndex>().iter().count();
    let _ = writeln!(out, "  entities:  {entities}");
    let _ = writeln!(out, "  shapes:    {}", list(&shapes));
    let _ = writeln!(out, "  lights:    {}", list(&lights));
    // Materials: the named ones and the shapes' own (each a `Material`), and the MTL ones.
    let materials = world.query::<&scene::Material>().iter().count()
        + scene
            .meshes
            .iter()
            .map(|m| m.materials.len())
            .sum::<usize>();
    let _ = writeln!(out, "  materials: {materials}");
    let _ = writeln!(
        out,
        "  meshes:    {} file(s), {triangles} triangles",
        scene.meshes.len()
    );
    let s = &scene.settings;
    let _ = writeln!(
        out,
        "  settings:  {}×{}, {} spp, {:?}, {:?} specular, {:?} encoding",
        s.width, s.height, s.samples, s.mode, s.specular, s.encoding
    );
    let animated = world.query::<&anim::Animation>().iter().count();
    if animated > 0 {
        let range = frames::default_range(scene).map_or("none".to_string(), |r| r.to_string());
        let _ = writeln!(
            out,
            "  animation: {animated} animated entities, {} fps, frames {range}",
            s.fps
        );
    }
    // Bottom-level BVHs, as a render builds them (once per mesh file).
    let accels = flat::build_meshes(scene);
    for (asset, accel) in scene.meshes.iter().zip(&accels) {
        let _ = writeln!(out, "  bvh {}: {}", asset.path.display(), accel.bvh.stats());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn term_paths_replace_separators_in_light_names() {
        let prefix = Path::new("out/t");
        assert_eq!(
            term_png_path(prefix, "key/fill.diffuse"),
            PathBuf::from("out/t.key_fill.diffuse.png")
        );
        assert_eq!(
            term_png_path(prefix, "a\\b"),
            PathBuf::from("out/t.a_b.png")
        );
        assert_eq!(
            term_png_path(prefix, "emission"),
            PathBuf::from("out/t.emission.png")
        );
    }

    #[test]
    fn stats_lines_report_shares_of_busy_time() {
        let mut stats = RenderStats {
            primary_time: Duration::from_millis(250),
            shading_time: Duration::from_millis(750),
            ..Default::default()
        };
        stats.rays.primary = 7;
        stats.rays.secondary = 5;
        stats.rays.secondary_in_packets = 3;
        let lines = stats_lines(&stats, Duration::from_millis(2), Duration::ZERO);
        assert!(lines.contains("stats setup_ms=2.000\n"), "{lines}");
        assert!(
            lines.contains("stats primary_rays=7 shadow_rays=0 secondary_rays=5\n"),
            "{lines}"
        );
        assert!(lines.contains("stats secondary_in_packets=3\n"), "{lines}");
        assert!(
            lines.contains("stats primary_share=0.250 shading_share=0.750\n"),
            "{lines}"
        );
        assert!(lines.contains("local_shading_share=0.750\n"), "{lines}");
        assert_eq!(lines.lines().count(), 7);
    }
}
