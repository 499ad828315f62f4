//! Reflected and refracted rays in packets or one at a time, on mirror and glass scenes.
//!
//! `cargo bench --bench secondary [-- ROUNDS THREADS LANES… [-- SCENE…]]` (default 7 rounds,
//! 1 thread, `9 4`, the trace showcase and the gallery at their own settings). `LANES` is
//! [`feny::shade::set_secondary_packet_lanes`]: the least number of lanes wanting a secondary
//! ray for which they are traced as a packet (9: never, the single-ray path). The contenders
//! are alternated round by round; each figure is the median (and the best) of the rounds'
//! render times. Every contender's image is checked to be byte-identical to the first's.

mod common;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use feny::film::{Film, FilmSpec};
use feny::flat::{self, FlatScene};
use feny::render::{RenderOptions, Renderer};

fn main() {
    // `ROUNDS THREADS LANES… -- SCENE…`
    let (numbers, scenes) = common::numbers_and_scenes::<u32>();
    let rounds = numbers.first().copied().unwrap_or(7).max(1);
    let threads = numbers.get(1).copied().unwrap_or(1) as usize;
    let mut lanes: Vec<u32> = numbers.iter().skip(2).copied().collect();
    if lanes.is_empty() {
        lanes = vec![9, 4];
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scenes: Vec<PathBuf> = if scenes.is_empty() {
        ["scenes/trace-showcase.ron", "scenes/gallery.ron"]
            .iter()
            .map(|s| root.join(s))
            .collect()
    } else {
        scenes.iter().map(PathBuf::from).collect()
    };

    println!("secondary rays in packets: {rounds} rounds, {threads} thread(s), render time");
    println!("| scene | lanes for a packet | median | best | secondary rays (in packets) |");
    println!("|---|---:|---:|---:|---:|");
    for path in &scenes {
        let scene = feny::scene::load(path).expect("the benchmark scene loads");
        let flat = FlatScene::extract(&scene, &flat::build_meshes(&scene), scene.settings);
        let spec = FilmSpec {
            rgb8: Some(scene.settings.encoding),
            ..FilmSpec::BEAUTY_STREAM
        };
        let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
        let mut renderer = Renderer::new(RenderOptions {
            threads,
            packets: true,
        });
        let mut times = vec![Vec::<Duration>::new(); lanes.len()];
        let mut rays = vec![(0, 0); lanes.len()];
        let mut reference: Option<Vec<u8>> = None;
        // Alternate the contenders round by round.
        for _ in 0..rounds {
            for (k, &n) in lanes.iter().enumerate() {
                feny::shade::set_secondary_packet_lanes(n);
                let start = Instant::now();
                let stats = renderer.render_into(&flat, &spec, &mut film, None);
                times[k].push(start.elapsed());
                rays[k] = (stats.rays.secondary, stats.rays.secondary_in_packets);
                match &reference {
                    None => reference = Some(film.rgb8.clone()),
                    Some(image) => assert!(
                        *image == film.rgb8,
                        "{}: lanes {n} changes the image",
                        path.display()
                    ),
                }
            }
        }
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        for (k, &n) in lanes.iter().enumerate() {
            let t = &mut times[k];
            t.sort();
            println!(
                "| {name} | {} | {:.1} ms | {:.1} ms | {} ({}) |",
                if n > 8 {
                    "never (single rays)".to_string()
                } else {
                    format!("≥ {n}")
                },
                t[t.len() / 2].as_secs_f64() * 1e3,
                t[0].as_secs_f64() * 1e3,
                rays[k].0,
                rays[k].1
            );
        }
    }
    feny::shade::set_secondary_packet_lanes(feny::shade::SECONDARY_PACKET_LANES);
}
