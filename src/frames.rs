//! Frame sequences: which frames to render (range, shard, resume), where each goes (output
//! patterns such as `out/frame_####.png`), and the per-frame loop.
//!
//! The scene is parsed and its meshes' BVHs are built once; then, per frame, the animation
//! system writes the frame's values into the world, `flat::IncrementalExtract` re-extracts
//! what moved (objects, a refit of the top-level BVH, lights, camera), the frame is rendered and written atomically. Every frame is
//! a pure function of the scene and its index, so any subset of frames, in any order, on any
//! number of machines, gives the same files as one run of them all.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::anim::{self, FrameRange};
use crate::error::{Error, Result};
use crate::film::{Film, FilmSpec};
use crate::flat;
use crate::render::{self, RenderOptions, RenderStats};
use crate::scene::{Scene, Settings};

/// `--shard K/N`: this process renders the frames whose index `i` has `i % N == K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// `K`, in `0..N`.
    pub index: u32,
    /// `N`, >= 1.
    pub count: u32,
}

impl Shard {
    /// The whole range in one process (`0/1`).
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `K/N` with `0 <= K < N`.
    pub fn parse(text: &str) -> std::result::Result<Shard, String> {
        let (k, n) = text.split_once('/').ok_or_else(|| {
            format!("--shard `{text}` is not of the form K/N (e.g. 0/4: the first of 4 shards)")
        })?;
        let number = |s: &str, what: &str| {
            s.trim().parse::<u32>().map_err(|_| {
                format!(
                    "--shard `{text}`: {what} `{}` is not a whole number >= 0",
                    s.trim()
                )
            })
        };
        let (index, count) = (number(k, "K")?, number(n, "N")?);
        if count == 0 {
            return Err(format!(
                "--shard `{text}`: N must be at least 1 (it is the number of shards)"
            ));
        }
        if index >= count {
            return Err(format!(
                "--shard `{text}`: K must be less than N (shards are numbered 0 to {}); with Slurm, pass $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT for an array `--array=0-{}`",
                count - 1,
                count - 1
            ));
        }
        Ok(Shard { index, count })
    }

    /// `--shard auto` (or `auto/N`): the shard of this task of a Slurm job array
    /// (`SLURM_ARRAY_TASK_ID` among `SLURM_ARRAY_TASK_MIN`, `_MAX`, `_STEP`, `_COUNT`) or of a
    /// Kubernetes indexed job (`JOB_COMPLETION_INDEX`, with `N` its completions). `env` looks
    /// up an environment variable. A layout in which some shard has no task (an array such as
    /// `--array=1,3,8`, or a task outside the array's step) is refused: its frames would never
    /// be rendered.
    pub fn from_env(
        spec: &str,
        env: impl Fn(&str) -> Option<String>,
    ) -> std::result::Result<Shard, String> {
        let count_given = match spec.strip_prefix("auto") {
            Some("") => None,
            Some(rest) => match rest.strip_prefix('/').map(|n| n.trim().parse::<u32>()) {
                Some(Ok(n)) if n >= 1 => Some(n),
                _ => {
                    return Err(format!(
                        "--shard `{spec}`: expected `auto` or `auto/N` with N >= 1"
                    ));
                }
            },
            None => return Err(format!("--shard `{spec}` is not `auto`")),
        };
        let number =
            |name: &str| -> std::result::Result<Option<u32>, String> {
                match env(name) {
                    None => Ok(None),
                    Some(v) => v.trim().parse::<u32>().map(Some).map_err(|_| {
                        format!("--shard auto: {name}=`{v}` is not a whole number >= 0")
                    }),
                }
            };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let max = number("SLURM_ARRAY_TASK_MAX")?;
            let count = number("SLURM_ARRAY_TASK_COUNT")?;
            let (Some(max), Some(count)) = (max, count) else {
                return Err("--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_MAX or SLURM_ARRAY_TASK_COUNT is not; give --shard K/N".into());
            };
            // The tasks are min, min + step, …, max: one per shard, when there are exactly
            // `count` of them (an array like `1,3,8` has gaps the shards cannot express).
            let tasks = (max
                .checked_sub(min)
                .ok_or("--shard auto: SLURM_ARRAY_TASK_MAX is below SLURM_ARRAY_TASK_MIN")?
                / step)
                + 1;
            if tasks != count || (max - min) % step != 0 {
                return Err(format!(
                    "--shard auto: the job array (tasks {min} to {max}, step {step}, {count} tasks) is not evenly spaced, so some frames would belong to no task; submit an array like `--array=0-{}` or `--array={min}-{max}:{step}` with every step present",
                    count.saturating_sub(1)
                ));
            }
            if id < min || id > max || (id - min) % step != 0 {
                return Err(format!(
                    "--shard auto: task {id} is not one of the array's tasks {min}, {}, …, {max}",
                    min + step
                ));
            }
            if let Some(n) = count_given
                && n != count
            {
                return Err(format!(
                    "--shard auto/{n}: the job array has {count} tasks, not {n}"
                ));
            }
            return Ok(Shard {
                index: (id - min) / step,
                count,
            });
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let Some(count) = count_given else {
                return Err("--shard auto: in an indexed job (JOB_COMPLETION_INDEX is set), give the job's completions as `--shard auto/N`".into());
            };
            if index >= count {
                return Err(format!(
                    "--shard auto/{count}: JOB_COMPLETION_INDEX={index} is not below {count}; N must be the job's completions"
                ));
            }
            return Ok(Shard { index, count });
        }
        Err("--shard auto: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set; run it as a task of a Slurm job array or an indexed job, or give --shard K/N".into())
    }

    /// Whether frame `frame` belongs to this shard.
    pub fn owns(&self, frame: u32) -> bool {
        frame % self.count == self.index
    }
}

/// The frames of `range` that `shard` renders, in increasing order.
pub fn shard_frames(range: FrameRange, shard: Shard) -> Vec<u32> {
    (range.start..range.end)
        .filter(|&f| shard.owns(f))
        .collect()
}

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

/// Removes temporary files that an interrupted run left for the given frames' outputs (the
/// atomic writer's `.<name>.<pid>.tmp` beside each output, or `.<prefix>.<rest>.<pid>.tmp`
/// for a `--terms` prefix pattern; a live process of another shard never writes these
/// frames). Returns how many were removed.
pub fn remove_stale_temporaries(pattern: &Path, frames: &[u32]) -> usize {
    let folder = match pattern.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(p) => p.to_path_buf(),
        None => PathBuf::from("."),
    };
    let wanted: Vec<String> = frames
        .iter()
        .filter_map(|&f| {
            frame_path(pattern, f)
                .file_name()
                .map(|n| format!(".{}.", n.to_string_lossy()))
        })
        .collect();
    let ours = format!(".{}.tmp", std::process::id());
    let Ok(entries) = std::fs::read_dir(&folder) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(stem) = name.strip_suffix(".tmp") else {
            continue;
        };
        // `.frame_0007.png.12345` → `.frame_0007.png.` and a pid.
        let Some(dot) = stem.rfind('.') else { continue };
        let (prefix, pid) = (&stem[..=dot], &stem[dot + 1..]);
        if name.ends_with(&ours) || pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if wanted.iter().any(|w| prefix.starts_with(w.as_str()))
            && std::fs::remove_file(entry.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// What a sequence render should do.
#[derive(Debug, Clone)]
pub struct SequenceOptions {
    /// The frames.
    pub range: FrameRange,
    /// Which of them this process renders.
    pub shard: Shard,
    /// Skip frames whose output file exists.
    pub resume: bool,
    /// Output pattern (with `#`s).
    pub output: PathBuf,
    /// Patterns of the frames' other outputs (`--terms` prefix, `--aov`): `resume` removes
    /// their stale temporaries too.
    pub also: Vec<PathBuf>,
    /// How to render each frame.
    pub render: RenderOptions,
    /// The buffers the writer reads (kept for the whole frame, reused from frame to frame).
    pub film: FilmSpec,
}

/// Where one frame's time went.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameTiming {
    /// The frame index.
    pub frame: u32,
    /// The animation system (tracks → world).
    pub animate: Duration,
    /// Extraction (`flat::IncrementalExtract`): objects, top-level BVH, lights, camera.
    pub extract: Duration,
    /// Tracing and shading.
    pub render: Duration,
    /// Encoding and writing the files.
    pub write: Duration,
    /// Rays traced.
    pub rays: u64,
}

impl FrameTiming {
    /// The per-frame setup (animate + extract).
    pub fn setup(&self) -> Duration {
        self.animate + self.extract
    }

    /// Everything.
    pub fn total(&self) -> Duration {
        self.animate + self.extract + self.render + self.write
    }
}

/// What a sequence render did.
#[derive(Debug, Clone, Default)]
pub struct SequenceReport {
    /// Frames of this shard in the range.
    pub planned: usize,
    /// Frames skipped because their file existed (`--resume`).
    pub skipped: Vec<u32>,
    /// Stale temporary files removed (`--resume`).
    pub stale_removed: usize,
    /// Loading-once cost: building the mesh BVHs.
    pub mesh_build: Duration,
    /// One entry per rendered frame, in order.
    pub frames: Vec<FrameTiming>,
    /// Wall time of the loop.
    pub elapsed: Duration,
}

impl SequenceReport {
    /// A multi-line human summary: frame rate, and the per-frame split of setup, trace, write.
    pub fn summary(&self, settings: &Settings) -> String {
        let n = self.frames.len();
        let mut out = format!(
            "rendered {n} of {} frames ({} skipped as complete) at {}×{}, {} spp in {:.3} s: {:.2} frames/s",
            self.planned,
            self.skipped.len(),
            settings.width,
            settings.height,
            settings.samples,
            self.elapsed.as_secs_f64(),
            n as f64 / self.elapsed.as_secs_f64().max(1e-9)
        );
        if self.stale_removed > 0 {
            out += &format!("\nremoved {} stale temporary file(s)", self.stale_removed);
        }
        if n == 0 {
            return out;
        }
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let stat = |f: &dyn Fn(&FrameTiming) -> Duration| {
            let mut v: Vec<f64> = self.frames.iter().map(|t| ms(f(t))).collect();
            v.sort_by(f64::total_cmp);
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            format!(
                "mean {mean:8.3}  min {:8.3}  median {:8.3}  max {:8.3}",
                v[0],
                v[v.len() / 2],
                v[v.len() - 1]
            )
        };
        out += &format!("\n  mesh BVHs (once): {:8.3} ms", ms(self.mesh_build));
        out += &format!("\n  per frame, ms    setup   {}", stat(&|t| t.setup()));
        out += &format!("\n                   animate {}", stat(&|t| t.animate));
        out += &format!("\n                   extract {}", stat(&|t| t.extract));
        out += &format!("\n                   trace   {}", stat(&|t| t.render));
        out += &format!(
            "\n                   write   {}  (on a writer thread, overlapping the next trace)",
            stat(&|t| t.write)
        );
        out += &format!("\n                   total   {}", stat(&|t| t.total()));
        out
    }

    /// Machine-readable lines, one per frame, then totals (`stats key=value ...`).
    pub fn stats_lines(&self) -> String {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let mut out = String::new();
        for t in &self.frames {
            out += &format!(
                "stats frame={} animate_ms={:.3} extract_ms={:.3} render_ms={:.3} write_ms={:.3} rays={}\n",
                t.frame,
                ms(t.animate),
                ms(t.extract),
                ms(t.render),
                ms(t.write),
                t.rays
            );
        }
        let sum = |f: &dyn Fn(&FrameTiming) -> Duration| -> f64 {
            self.frames.iter().map(|t| ms(f(t))).sum()
        };
        out += &format!(
            "stats frames={} skipped={} elapsed_ms={:.3} mesh_build_ms={:.3} setup_ms_total={:.3} render_ms_total={:.3} write_ms_total={:.3} fps={:.3}\n",
            self.frames.len(),
            self.skipped.len(),
            ms(self.elapsed),
            ms(self.mesh_build),
            sum(&|t| t.setup()),
            sum(&|t| t.render),
            sum(&|t| t.write),
            self.frames.len() as f64 / self.elapsed.as_secs_f64().max(1e-9)
        );
        out
    }
}

/// The frame range of a scene when `--frames` is not given: `settings.frames`, else
/// `0..round(duration · fps)`, else up to and including the frame of the last keyframe.
pub fn default_range(scene: &Scene) -> Option<FrameRange> {
    let s = &scene.settings;
    if let Some(r) = s.frames {
        return Some(r);
    }
    if let Some(d) = s.duration {
        // At most `MAX_FRAMES` (the scene loader refuses longer durations).
        let end = (f64::from(d) * f64::from(s.fps))
            .round()
            .clamp(1.0, f64::from(anim::MAX_FRAMES)) as u32;
        return Some(FrameRange { start: 0, end });
    }
    let last = scene
        .world
        .query::<&anim::Animation>()
        .iter()
        .map(|a| a.end_time())
        .fold(0.0f32, f32::max);
    if last > 0.0 {
        let end = (f64::from(last) * f64::from(s.fps))
            .ceil()
            .min(f64::from(u32::MAX - 1)) as u32
            + 1;
        return Some(FrameRange { start: 0, end });
    }
    None
}

/// Renders the frames of `options` that this shard owns (skipping existing files with
/// `resume`), calling `write(frame, path, film)` to write each. `write` must write `path`
/// last and atomically (then "it exists" means "the frame is complete"). It runs on a writer
/// thread, one frame behind the renderer, so encoding and syncing a frame to disk overlaps
/// tracing the next. `progress` is called after each frame is rendered with the number of
/// frames done and to do.
pub fn render_sequence(
    scene: &mut Scene,
    settings: Settings,
    options: &SequenceOptions,
    mut write: impl FnMut(u32, &Path, &Film) -> Result<()> + Send,
    mut progress: impl FnMut(&FrameTiming, usize, usize),
) -> Result<SequenceReport> {
    let started = Instant::now();
    let mut report = SequenceReport::default();
    let frames = shard_frames(options.range, options.shard);
    report.planned = frames.len();
    if options.resume {
        report.stale_removed = std::iter::once(&options.output)
            .chain(&options.also)
            .map(|p| remove_stale_temporaries(p, &frames))
            .sum();
    }
    let todo: Vec<u32> = frames
        .into_iter()
        .filter(|&f| {
            let exists = options.resume && frame_path(&options.output, f).is_file();
            if exists {
                report.skipped.push(f);
            }
            !exists
        })
        .collect();
    if let Some(&first) = todo.first() {
        crate::film::atomic::check_writable(&frame_path(&options.output, first))?;
    }
    if settings.fps <= 0.0 || !settings.fps.is_finite() {
        return Err(Error::Usage("fps must be a finite number > 0".into()));
    }

    let t = Instant::now();
    let meshes = flat::build_meshes(scene);
    report.mesh_build = t.elapsed();

    // Two films: one being rendered, one being written. The writer hands each film back when
    // it is done, and the renderer keeps its tile scratch, so frames after the first allocate
    // no frame buffers.
    let (sender, receiver) = std::sync::mpsc::sync_channel::<(u32, Film)>(0);
    let (give_back, given_back) = std::sync::mpsc::channel::<Film>();
    let output = &options.output;
    let mut renderer = render::Renderer::new(options.render);
    let mut films_made = 0;
    let (rendered, written) = std::thread::scope(|scope| {
        let writer = scope.spawn(move || -> Result<Vec<Duration>> {
            let mut times = Vec::new();
            for (frame, film) in receiver {
                let t = Instant::now();
                write(frame, &frame_path(output, frame), &film)?;
                times.push(t.elapsed());
                let _ = give_back.send(film);
            }
            Ok(times)
        });
        let mut rendered = Vec::with_capacity(todo.len());
        let mut failed = None;
        // The first frame flattens the world; the others re-extract what moved.
        let mut extractor: Option<flat::IncrementalExtract> = None;
        for (done, &frame) in todo.iter().enumerate() {
            let mut timing = FrameTiming {
                frame,
                ..FrameTiming::default()
            };
            let t = Instant::now();
            let time = anim::frame_time(frame, settings.fps);
            anim::animate_scene(scene, time);
            timing.animate = t.elapsed();
            if let Err(message) = anim::check_camera(&scene.world) {
                failed = Some(Error::Usage(format!(
                    "frame {frame} ({time} s): {message}; change the camera's keys"
                )));
                break;
            }

            let t = Instant::now();
            match extractor.as_mut() {
                Some(e) => _ = e.update(scene),
                None => extractor = Some(flat::IncrementalExtract::new(scene, &meshes, settings)),
            }
            let Some(flat) = extractor.as_ref().map(flat::IncrementalExtract::flat) else {
                break;
            };
            timing.extract = t.elapsed();

            let mut film = match given_back.try_recv() {
                Ok(film) => film,
                Err(_) if films_made < 2 => {
                    films_made += 1;
                    Film::with_spec(0, 0, Vec::new(), &options.film)
                }
                Err(_) => match given_back.recv() {
                    Ok(film) => film,
                    Err(_) => break, // the writer failed; its error is reported below
                },
            };
            let stats: RenderStats = renderer.render_into(flat, &options.film, &mut film, None);
            timing.render = stats.elapsed;
            timing.rays = stats.rays.primary + stats.rays.shadow + stats.rays.secondary;
            rendered.push(timing);
            progress(&timing, done + 1, todo.len());
            if sender.send((frame, film)).is_err() {
                break; // the writer failed; its error is reported below
            }
        }
        drop(sender);
        let written = writer
            .join()
            .unwrap_or_else(|_| Err(Error::Usage("the frame writer thread panicked".into())));
        match failed {
            Some(e) => (rendered, Err(e)),
            None => (rendered, written),
        }
    });
    let written = written?;
    report.frames = rendered
        .into_iter()
        .zip(written)
        .map(|(mut t, w)| {
            t.write = w;
            t
        })
        .collect();
    report.elapsed = started.elapsed();
    Ok(report)
}

/// Writes an animated PNG (APNG, which browsers play) of the range's frames, read back from
/// the files of `pattern`, each shrunk by an integer factor to at most `max_width` pixels
/// wide, played at `fps`. Returns the number of frames, or the frames that are missing
/// (e.g. still being rendered by other shards), in which case nothing is written.
pub fn write_preview(
    pattern: &Path,
    range: FrameRange,
    fps: f32,
    max_width: u32,
    out: &Path,
) -> Result<std::result::Result<usize, Vec<u32>>> {
    let missing = missing_frames(pattern, range);
    if !missing.is_empty() {
        return Ok(Err(missing));
    }
    let mut frames = Vec::with_capacity(range.len() as usize);
    for f in range.start..range.end {
        let path = frame_path(pattern, f);
        let (w, h, rgb) = crate::film::png_out::read_rgb8(&path)
            .map_err(|e| Error::io(&path, "cannot read a frame for the preview", e))?;
        frames.push((w, h, rgb));
    }
    let (w, h) = (frames[0].0, frames[0].1);
    if frames.iter().any(|f| (f.0, f.1) != (w, h)) {
        return Err(Error::Usage(
            "the frames differ in size; render them with the same --width/--height".into(),
        ));
    }
    let factor = w.div_ceil(max_width.max(1)).max(1);
    let (pw, ph) = ((w / factor).max(1), (h / factor).max(1));
    let delay_ms = (1000.0 / f64::from(fps)).round().clamp(1.0, 65535.0) as u16;
    let count = frames.len();
    crate::film::atomic::write_file(out, |file| {
        let mut encoder = png::Encoder::new(file, pw, ph);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder
            .set_animated(count as u32, 0)
            .map_err(std::io::Error::other)?;
        encoder
            .set_frame_delay(delay_ms, 1000)
            .map_err(std::io::Error::other)?;
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        for (_, _, rgb) in &frames {
            let small = shrink(rgb, w, factor, pw, ph);
            writer
                .write_image_data(&small)
                .map_err(std::io::Error::other)?;
        }
        writer.finish().map_err(std::io::Error::other)
    })?;
    Ok(Ok(count))
}

/// Box-filters 8-bit RGB by an integer factor.
fn shrink(rgb: &[u8], width: u32, factor: u32, pw: u32, ph: u32) -> Vec<u8> {
    if factor == 1 {
        return rgb.to_vec();
    }
    let mut out = Vec::with_capacity((pw * ph * 3) as usize);
    let n = factor * factor;
    for y in 0..ph {
        for x in 0..pw {
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..factor {
                    for dx in 0..factor {
                        let i = (((y * factor + dy) * width + x * factor + dx) * 3 + c) as usize;
                        sum += u32::from(rgb[i]);
                    }
                }
                out.push(((sum + n / 2) / n) as u8);
            }
        }
    }
    out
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
    fn shard_auto_follows_slurm_arrays_and_refuses_gaps() {
        let slurm = |vars: &'static [(&'static str, &'static str)]| {
            move |name: &str| {
                vars.iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, v)| v.to_string())
            }
        };
        // `--array=0-7:2`: tasks 0, 2, 4, 6 are shards 0..4 of 4.
        let stepped = |id| {
            let vars: &'static [(&str, &str)] = match id {
                "4" => &[
                    ("SLURM_ARRAY_TASK_ID", "4"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                    ("SLURM_ARRAY_TASK_MAX", "6"),
                    ("SLURM_ARRAY_TASK_STEP", "2"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                ],
                _ => &[
                    ("SLURM_ARRAY_TASK_ID", "3"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                    ("SLURM_ARRAY_TASK_MAX", "6"),
                    ("SLURM_ARRAY_TASK_STEP", "2"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                ],
            };
            slurm(vars)
        };
        assert_eq!(
            Shard::from_env("auto", stepped("4")),
            Ok(Shard { index: 2, count: 4 })
        );
        assert!(Shard::from_env("auto", stepped("3")).is_err());
        // `--array=1-4`: task 4 is the last of 4 shards.
        let one_based = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::from_env("auto", one_based),
            Ok(Shard { index: 3, count: 4 })
        );
        // `--array=1,3,8`: 3 tasks spread over 1..8 leave shards without a task.
        let gaps = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "8"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert!(
            Shard::from_env("auto", gaps)
                .unwrap_err()
                .contains("not evenly spaced")
        );
        let indexed = slurm(&[("JOB_COMPLETION_INDEX", "5")]);
        assert_eq!(
            Shard::from_env("auto/8", indexed),
            Ok(Shard { index: 5, count: 8 })
        );
        assert!(Shard::from_env("auto", slurm(&[("JOB_COMPLETION_INDEX", "5")])).is_err());
        assert!(Shard::from_env("auto", slurm(&[])).is_err());
    }

    #[test]
    fn missing_frames_are_listed_as_runs() {
        assert_eq!(compact_list(&[3, 4, 5, 9, 11, 12]), "3-5,9,11-12");
        assert_eq!(compact_list(&[]), "");
    }

    #[test]
    fn shards_parse_and_reject_bad_input() {
        assert_eq!(Shard::parse("1/3"), Ok(Shard { index: 1, count: 3 }));
        assert!(Shard::parse("3/3").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert!(Shard::parse("1").is_err());
        assert!(Shard::parse("a/2").is_err());
        assert!(Shard::parse("-1/2").is_err());
    }
}
