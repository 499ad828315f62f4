//! Camera rays in 8-wide packets against one ray at a time, on scenes with few and many objects.
//!
//! Command (the README's table): `cargo bench --bench packets -- 3 2`
//! `cargo bench --bench packets [-- ROUNDS THREADS [COUNTS [RATIO…]] [-- SCENE…]]` (default 5
//! rounds, 1 thread; scenes: bunnies-1000 and the moving instances (1,000 and 600 mesh
//! instances), the gallery, the showcase, the trace showcase, and Sponza; a scene whose files
//! are missing, such as those under `../shared/meshes`, is skipped with a message). Two
//! contenders per scene, alternated round by round:
//!
//! - `camera`: only the closest hits of the camera rays, in 4×2 pixel packets
//!   ([`feny::trace::intersect_packet`]) or lane by lane ([`feny::trace::intersect`]); every
//!   hit is checked to be bit-identical;
//! - `render`: the whole frame with packets (camera, shadow and secondary rays) or with
//!   `--no-packets`; the images are checked to be byte-identical.
//!
//! Each figure is the median (and the best) of the rounds. With `COUNTS` 1 a second table gives
//! what the camera rays do at the top level per ray ([`feny::trace::top_level_counts`]): this
//! traversal, the generic packet traversal of `Bvh::intersect_packet`, and single rays. Each
//! further number is a [`feny::trace::PACKET_FOOTPRINT`] ratio to try as one more camera
//! contender ([`feny::trace::set_packet_footprint`]; 0: mesh BVHs one lane at a time, 1000:
//! always as packets).

mod common;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use feny::accel::{PACKET_LANES, Ray, RayPacket};
use feny::film::{Film, FilmSpec};
use feny::flat::{self, FlatScene};
use feny::render::{RenderOptions, Renderer, sample_offset};
use feny::trace::{self, SceneHit, TopLevelCounts};
use rayon::prelude::*;

/// The camera packets of one frame (4×2 pixel blocks per sample, as `render` makes them).
fn camera_packets(scene: &FlatScene) -> Vec<RayPacket> {
    let (width, height) = (scene.settings.width, scene.settings.height);
    let samples = scene.settings.samples;
    let origin = scene.camera.origin();
    let mut packets = Vec::new();
    for k in 0..samples {
        for by in (0..height).step_by(2) {
            for bx in (0..width).step_by(4) {
                let mut packet = RayPacket::default();
                for l in 0..PACKET_LANES {
                    let (x, y) = (bx + l as u32 % 4, by + l as u32 / 4);
                    if x >= width || y >= height {
                        continue;
                    }
                    let (sx, sy) = sample_offset(x, y, k, samples);
                    let ray = Ray {
                        origin,
                        dir: scene.camera.direction(x, y, sx, sy),
                        t_min: 0.0,
                        t_max: f32::INFINITY,
                    };
                    trace::set_lane(&mut packet, l, &ray);
                    packet.active |= 1 << l;
                }
                packets.push(packet);
            }
        }
    }
    packets
}

/// Closest hits of every packet, as packets or lane by lane.
fn trace_all(
    scene: &FlatScene,
    packets: &[RayPacket],
    as_packets: bool,
    hits: &mut [[Option<SceneHit>; PACKET_LANES]],
) {
    packets
        .par_iter()
        .zip(hits.par_iter_mut())
        .with_min_len(256)
        .for_each(|(packet, hits)| {
            if as_packets {
                trace::intersect_packet(scene, packet, hits);
            } else {
                for (l, hit) in hits.iter_mut().enumerate() {
                    *hit = (packet.active & (1 << l) != 0)
                        .then(|| trace::intersect(scene, &trace::lane(packet, l)))
                        .flatten();
                }
            }
        });
}

/// The hits as bits (distance, object, triangle, barycentrics).
fn hit_bits(hits: &[[Option<SceneHit>; PACKET_LANES]]) -> Vec<Option<[u32; 5]>> {
    hits.iter()
        .flatten()
        .map(|h| {
            h.map(|h| {
                [
                    h.t.to_bits(),
                    h.object,
                    h.prim,
                    h.u.to_bits(),
                    h.v.to_bits(),
                ]
            })
        })
        .collect()
}

fn median_best(times: &mut [Duration]) -> (f64, f64) {
    times.sort();
    (
        times[times.len() / 2].as_secs_f64() * 1e3,
        times[0].as_secs_f64() * 1e3,
    )
}

fn main() {
    // `ROUNDS THREADS -- SCENE…`
    let (numbers, scenes) = common::numbers_and_scenes::<usize>();
    let rounds = numbers.first().copied().unwrap_or(5).max(1);
    let threads = numbers.get(1).copied().unwrap_or(1).max(1);
    let with_counts = numbers.get(2).copied().unwrap_or(0) == 1;
    // Footprint ratios, one camera contender each (the first one, the default, also renders).
    let mut ratios: Vec<f32> = vec![trace::PACKET_FOOTPRINT];
    ratios.extend(numbers.iter().skip(3).map(|&n| n as f32));
    let mut count_rows = Vec::new();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scenes: Vec<PathBuf> = if scenes.is_empty() {
        [
            "benches/scenes/bunnies-1000.ron",
            "benches/scenes/moving-instances.ron",
            "scenes/gallery.ron",
            "scenes/showcase.ron",
            "scenes/trace-showcase.ron",
            "benches/scenes/sponza-trace.ron",
        ]
        .iter()
        .map(|s| root.join(s))
        .collect()
    } else {
        scenes.iter().map(PathBuf::from).collect()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");

    println!(
        "<!-- cargo bench --bench packets -- {} -->",
        common::bench_args().join(" ")
    );
    println!("camera packets against single rays: {rounds} rounds, {threads} thread(s)");
    println!(
        "| scene | footprint ratio | camera rays: packets | single rays | ratio | whole render: packets | --no-packets | ratio |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for path in &scenes {
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let scene = match feny::scene::load(path) {
            Ok(scene) => scene,
            Err(e) => {
                println!("| {name} | skipped: {e} |");
                continue;
            }
        };
        let flat = FlatScene::extract(&scene, &flat::build_meshes(&scene), scene.settings);
        let packets = camera_packets(&flat);
        let mut hits = vec![[None; PACKET_LANES]; packets.len()];
        let mut reference = vec![[None; PACKET_LANES]; packets.len()];
        pool.install(|| trace_all(&flat, &packets, false, &mut reference));

        let spec = FilmSpec {
            rgb8: Some(scene.settings.encoding),
            ..FilmSpec::BEAUTY_STREAM
        };
        let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
        let mut renderers =
            [true, false].map(|packets| Renderer::new(RenderOptions { threads, packets }));
        let mut image: Option<Vec<u8>> = None;

        let mut camera = vec![Vec::new(); ratios.len() + 1];
        let mut whole = [Vec::new(), Vec::new()];
        // Alternate the contenders round by round.
        for _ in 0..rounds {
            for (k, times) in camera.iter_mut().enumerate() {
                let as_packets = k < ratios.len();
                if as_packets {
                    trace::set_packet_footprint(ratios[k]);
                }
                let start = Instant::now();
                pool.install(|| trace_all(&flat, &packets, as_packets, &mut hits));
                times.push(start.elapsed());
                assert!(
                    hit_bits(&hits) == hit_bits(&reference),
                    "{name}: packets change the camera hits"
                );
            }
            trace::set_packet_footprint(ratios[0]);
            for (k, renderer) in renderers.iter_mut().enumerate() {
                let start = Instant::now();
                renderer.render_into(&flat, &spec, &mut film, None);
                whole[k].push(start.elapsed());
                match &image {
                    None => image = Some(film.rgb8.clone()),
                    Some(image) => assert!(*image == film.rgb8, "{name}: packets change the image"),
                }
            }
        }
        if with_counts {
            let mut sums = [TopLevelCounts::default(); 3];
            for packet in &packets {
                for (sum, c) in sums.iter_mut().zip(trace::top_level_counts(&flat, packet)) {
                    *sum += c;
                }
            }
            let rays: u64 = packets
                .iter()
                .map(|p| u64::from(p.active.count_ones()))
                .sum();
            let per = |x: u64| x as f64 / rays as f64;
            for (how, c) in ["packets", "generic packets", "single rays"]
                .iter()
                .zip(sums)
            {
                count_rows.push(format!(
                    "| {name} | {how} | {:.2} | {:.2} | {:.3} | {:.2} | {:.1} |",
                    per(c.node_tests),
                    per(c.lane_tests),
                    per(c.object_calls),
                    per(c.lanes_entered),
                    per(c.blas_nodes)
                ));
            }
        }
        let (cs, cs_best) = median_best(&mut camera[ratios.len()]);
        let (wp, wp_best) = median_best(&mut whole[0]);
        let (ws, ws_best) = median_best(&mut whole[1]);
        for (k, &ratio) in ratios.iter().enumerate() {
            let (cp, cp_best) = median_best(&mut camera[k]);
            let render = if k == 0 {
                format!(
                    "{wp:.1} ms ({wp_best:.1}) | {ws:.1} ms ({ws_best:.1}) | {:.2}",
                    wp / ws
                )
            } else {
                "| |".to_string()
            };
            println!(
                "| {name} | {ratio} | {cp:.1} ms ({cp_best:.1}) | {cs:.1} ms ({cs_best:.1}) | {:.2} | {render} |",
                cp / cs
            );
        }
    }
    trace::set_packet_footprint(trace::PACKET_FOOTPRINT);
    if with_counts {
        println!();
        println!(
            "top level per camera ray (node tests: one ray or frustum against a node's children)"
        );
        println!(
            "| scene | traversal | node tests | per-lane child tests | object calls | lanes entering objects | mesh BVH nodes from there |"
        );
        println!("|---|---|---:|---:|---:|---:|---:|");
        for row in &count_rows {
            println!("{row}");
        }
    }
}
