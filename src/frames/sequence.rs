//! The frame loop: animate, extract, render each frame, and write it on a writer thread.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::anim::{self, FrameRange};
use crate::error::{Error, Result};
use crate::film::{Film, FilmSpec};
use crate::flat::{self, FlatScene};
use crate::render::{self, RenderOptions, RenderStats};
use crate::scene::{Scene, Settings};

use super::{SequenceReport, Shard, frame_path, remove_stale_temporaries, shard_frames};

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
    /// `FlatScene::extract`: objects, top-level BVH, lights, camera.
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
    // Choose this shard's frames; with `resume`, drop the complete ones and stale temporaries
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

    // Build the meshes' BVHs once for every frame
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
        // Start the writer thread, one frame behind the renderer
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
        for (done, &frame) in todo.iter().enumerate() {
            let mut timing = FrameTiming {
                frame,
                ..FrameTiming::default()
            };
            // Pose the world at the frame's time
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

            // Flatten it: objects, top-level BVH, lights, camera
            let t = Instant::now();
            let flat = FlatScene::extract(scene, &meshes, settings);
            timing.extract = t.elapsed();

            // Render into a film the writer has handed back (or one of two new ones)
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
            let stats: RenderStats = renderer.render_into(&flat, &options.film, &mut film, None);
            timing.render = stats.elapsed;
            timing.rays = stats.rays.primary + stats.rays.shadow + stats.rays.secondary;
            rendered.push(timing);
            // Report, and hand the film to the writer
            progress(&timing, done + 1, todo.len());
            if sender.send((frame, film)).is_err() {
                break; // the writer failed; its error is reported below
            }
        }
        // Wait for the writer; a frame's error comes before the writer's
        drop(sender);
        let written = writer
            .join()
            .unwrap_or_else(|_| Err(Error::Usage("the frame writer thread panicked".into())));
        match failed {
            Some(e) => (rendered, Err(e)),
            None => (rendered, written),
        }
    });
    // Pair each frame's render timing with its write time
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
