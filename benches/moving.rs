//! A sequence of 1,000 moving instances (`benches/scenes/moving-instances.ron`), rendered
//! with the two ways of bringing the flat scene up to date per frame:
//!
//! - `rebuild`: `FlatScene::extract` flattens the whole world and builds a new top-level BVH;
//! - `refit`: `IncrementalExtract::update` re-extracts the entities whose Transform changed
//!   (hecs change detection) and refits the top-level BVH.
//!
//! `cargo bench --bench moving [-- FRAMES ROUNDS]` (default 48 frames, 3 rounds). The two are
//! alternated round by round on a fresh scene each; each figure is the median over the rounds
//! of the per-frame mean. Both renders are checked to be byte-identical.

use std::path::Path;
use std::time::{Duration, Instant};

use feny::film::{Film, FilmSpec};
use feny::flat::{self, FlatScene, IncrementalExtract};
use feny::render::{RenderOptions, Renderer};

/// Per-frame means of one run of the sequence.
#[derive(Clone, Copy)]
struct Run {
    extract: Duration,
    whole: Duration,
}

fn run(path: &Path, frames: u32, incremental: bool, images: &mut Vec<Vec<u8>>) -> Run {
    let mut scene = feny::scene::load(path).expect("the benchmark scene loads");
    let settings = scene.settings;
    let meshes = flat::build_meshes(&scene);
    let spec = FilmSpec {
        rgb8: Some(settings.encoding),
        ..FilmSpec::BEAUTY_STREAM
    };
    let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
    let mut renderer = Renderer::new(RenderOptions::default());
    let mut tracker = incremental.then(|| IncrementalExtract::new(&mut scene, &meshes, settings));
    let (mut extract, mut whole) = (Duration::ZERO, Duration::ZERO);
    for frame in 0..frames {
        let start = Instant::now();
        feny::anim::animate_scene(&mut scene, feny::anim::frame_time(frame, settings.fps));
        let t = Instant::now();
        let rebuilt;
        let flat = match tracker.as_mut() {
            Some(tracker) => {
                tracker.update(&mut scene);
                tracker.flat()
            }
            None => {
                rebuilt = FlatScene::extract(&scene, &meshes, settings);
                &rebuilt
            }
        };
        extract += t.elapsed();
        renderer.render_into(flat, &spec, &mut film, None);
        whole += start.elapsed();
        if incremental {
            assert_eq!(
                film.rgb8, images[frame as usize],
                "frame {frame}: refit and rebuild differ"
            );
        } else if images.len() < frames as usize {
            images.push(film.rgb8.clone());
        }
    }
    Run {
        extract: extract / frames,
        whole: whole / frames,
    }
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() {
    let args: Vec<u32> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let frames = args.first().copied().unwrap_or(48).max(1);
    let rounds = args.get(1).copied().unwrap_or(3).max(1);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/scenes/moving-instances.ron");
    let mut images = Vec::new();
    let (mut rebuild, mut refit) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        rebuild.push(run(&path, frames, false, &mut images));
        refit.push(run(&path, frames, true, &mut images));
    }
    println!(
        "{frames} frames of 1,000 moving instances, {rounds} rounds alternated, median of the per-frame means; threads: all"
    );
    println!("| per frame | extract + TLAS | whole frame | frames/s |");
    println!("|---|---:|---:|---:|");
    for (name, runs) in [("rebuild (before)", &rebuild), ("refit (after)", &refit)] {
        let extract = median(runs.iter().map(|r| r.extract).collect());
        let whole = median(runs.iter().map(|r| r.whole).collect());
        println!(
            "| {name} | {:.3} ms | {:.2} ms | {:.1} |",
            extract.as_secs_f64() * 1e3,
            whole.as_secs_f64() * 1e3,
            1.0 / whole.as_secs_f64()
        );
    }
}
