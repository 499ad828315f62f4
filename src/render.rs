//! One frame: tiles in parallel, primary rays in 8-ray packets, shading into term slots.
//!
//! Each 16×16 tile is rendered by one task into its own buffers and copied into the film in tile
//! order, and every pixel's value depends only on its own samples, so the output is
//! byte-identical for any thread count, tile order and packet size.

use std::time::{Duration, Instant};

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::{PACKET_LANES, Ray, RayPacket};
use crate::film::Film;
use crate::flat::FlatScene;
use crate::shade::{self, PathSplit, RayCounts};
use crate::trace::{self, SceneHit};

/// Tile edge in pixels.
pub const TILE: u32 = 16;

/// How to render (not what: that is the scene's settings).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderOptions {
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Trace primary rays in 8-ray packets (false: one ray at a time).
    pub packets: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            threads: 0,
            packets: true,
        }
    }
}

/// What a render did, for the summary line and `--stats`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RenderStats {
    /// Wall time of the render (tracing and shading; not loading or writing).
    pub elapsed: Duration,
    /// Rays by kind.
    pub rays: RayCounts,
    /// Time spent in the primary closest-hit queries, summed over threads.
    pub primary_time: Duration,
    /// Time spent shading (incl. shadow and secondary rays), summed over threads.
    pub shading_time: Duration,
}

/// Sample `k` of `n` in pixel `(x, y)`: the pixel centre for one sample, else a stratified
/// jittered position with a hash of (x, y, k) as the jitter, so it is the same in every run.
#[inline]
pub fn sample_offset(x: u32, y: u32, k: u32, n: u32) -> (f64, f64) {
    if n == 1 {
        return (0.5, 0.5);
    }
    let columns = (f64::from(n)).sqrt().ceil() as u32;
    let rows = n.div_ceil(columns);
    let (cx, cy) = (k % columns, k / columns);
    let h = hash3(x, y, k);
    let jx = f64::from(h & 0xffff) / 65536.0;
    let jy = f64::from(h >> 16) / 65536.0;
    (
        (f64::from(cx) + jx) / f64::from(columns),
        (f64::from(cy) + jy) / f64::from(rows),
    )
}

/// A 32-bit integer hash (lowbias32 by Chris Wellons) of three integers.
#[inline]
fn hash3(x: u32, y: u32, z: u32) -> u32 {
    let mut h =
        x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77) ^ z.wrapping_mul(0xC2B2_AE3D);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^= h >> 16;
    h
}

/// The worker pool for `threads` threads, built once and reused by every later frame (0: the
/// global pool, all cores).
fn thread_pool(threads: usize) -> Option<std::sync::Arc<rayon::ThreadPool>> {
    use std::sync::{Arc, Mutex, OnceLock};
    /// The last pool built, with its thread count.
    type Cached = Option<(usize, Arc<rayon::ThreadPool>)>;
    static POOL: OnceLock<Mutex<Cached>> = OnceLock::new();
    if threads == 0 {
        return None;
    }
    let mut cached = POOL.get_or_init(|| Mutex::new(None)).lock().ok()?;
    if let Some((n, pool)) = cached.as_ref()
        && *n == threads
    {
        return Some(pool.clone());
    }
    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .ok()?,
    );
    *cached = Some((threads, pool.clone()));
    Some(pool)
}

/// One tile's results, pixel-major inside the tile.
struct TileResult {
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    /// `slots` values per pixel.
    terms: Vec<Vec3>,
    split: Vec<PathSplit>,
    first: Vec<shade::FirstHit>,
    normal: Vec<Vec3>,
    albedo: Vec<Vec3>,
    rays: RayCounts,
    primary_time: Duration,
    shading_time: Duration,
}

/// Renders a frame. `progress` is told of each finished tile.
pub fn render(
    scene: &FlatScene,
    options: &RenderOptions,
    progress: Option<&(dyn Fn(u64) + Sync)>,
) -> (Film, RenderStats) {
    let start = Instant::now();
    let (width, height) = (scene.settings.width, scene.settings.height);
    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    let tiles: Vec<(u32, u32)> = (0..tiles_y)
        .flat_map(|ty| (0..tiles_x).map(move |tx| (tx * TILE, ty * TILE)))
        .collect();
    let run = || -> Vec<TileResult> {
        tiles
            .par_iter()
            .map(|&(x0, y0)| {
                let tile = render_tile(scene, options, x0, y0);
                if let Some(p) = progress {
                    p(1);
                }
                tile
            })
            .collect()
    };
    let results = match thread_pool(options.threads) {
        Some(pool) => pool.install(run),
        None => run(),
    };

    let mut film = Film::new(width, height, scene.lights.names.clone());
    let slots = film.slots();
    let pixels = film.pixels();
    let mut stats = RenderStats::default();
    for tile in results {
        for ty in 0..tile.h {
            for tx in 0..tile.w {
                let local = (ty * tile.w + tx) as usize;
                let global = ((tile.y0 + ty) * width + tile.x0 + tx) as usize;
                for s in 0..slots {
                    film.terms[s * pixels + global] = tile.terms[local * slots + s];
                }
                film.reflected[global] = tile.split[local].reflected;
                film.refracted[global] = tile.split[local].refracted;
                film.depth[global] = tile.first[local].depth;
                film.object[global] = tile.first[local].object;
                film.normal[global] = tile.normal[local];
                film.albedo[global] = tile.albedo[local];
            }
        }
        stats.rays.add(&tile.rays);
        stats.primary_time += tile.primary_time;
        stats.shading_time += tile.shading_time;
    }
    stats.elapsed = start.elapsed();
    (film, stats)
}

fn render_tile(scene: &FlatScene, options: &RenderOptions, x0: u32, y0: u32) -> TileResult {
    let (width, height) = (scene.settings.width, scene.settings.height);
    let w = TILE.min(width - x0);
    let h = TILE.min(height - y0);
    let slots = scene.term_slots();
    let n = (w * h) as usize;
    let samples = scene.settings.samples;
    let mut tile = TileResult {
        x0,
        y0,
        w,
        h,
        terms: vec![Vec3::ZERO; n * slots],
        split: vec![PathSplit::default(); n],
        first: vec![shade::FirstHit::default(); n],
        normal: vec![Vec3::ZERO; n],
        albedo: vec![Vec3::ZERO; n],
        rays: RayCounts::default(),
        primary_time: Duration::ZERO,
        shading_time: Duration::ZERO,
    };
    let camera = &scene.camera;
    let origin = camera.origin();
    let mut hits = [None::<SceneHit>; PACKET_LANES];
    let mut rays = [Ray {
        origin,
        dir: Vec3::Z,
        t_min: 0.0,
        t_max: f32::INFINITY,
    }; PACKET_LANES];
    for k in 0..samples {
        // 4×2 pixel blocks: lane l is pixel (bx + l % 4, by + l / 4).
        for by in (0..h).step_by(2) {
            for bx in (0..w).step_by(4) {
                let mut active = 0u8;
                let mut packet = RayPacket {
                    origin: [[origin.x; 8], [origin.y; 8], [origin.z; 8]],
                    dir: [[0.0; 8]; 3],
                    t_min: [0.0; 8],
                    t_max: [f32::INFINITY; 8],
                    active: 0,
                };
                for (l, ray) in rays.iter_mut().enumerate() {
                    let (px, py) = (bx + l as u32 % 4, by + l as u32 / 4);
                    if px >= w || py >= h {
                        continue;
                    }
                    let (gx, gy) = (x0 + px, y0 + py);
                    let (sx, sy) = sample_offset(gx, gy, k, samples);
                    ray.dir = camera.direction(gx, gy, sx, sy);
                    trace::set_lane(&mut packet, l, ray);
                    active |= 1 << l;
                }
                packet.active = active;
                let t0 = Instant::now();
                if options.packets {
                    trace::intersect_packet(scene, &packet, &mut hits);
                } else {
                    for l in 0..PACKET_LANES {
                        hits[l] = if active & (1 << l) != 0 {
                            trace::intersect(scene, &rays[l])
                        } else {
                            None
                        };
                    }
                }
                let t1 = Instant::now();
                tile.primary_time += t1 - t0;
                tile.rays.primary += u64::from(active.count_ones());
                for l in 0..PACKET_LANES {
                    if active & (1 << l) == 0 {
                        continue;
                    }
                    let p = ((by + l as u32 / 4) * w + bx + l as u32 % 4) as usize;
                    let first = shade::shade_sample(
                        scene,
                        &rays[l],
                        hits[l],
                        &mut tile.terms[p * slots..(p + 1) * slots],
                        &mut tile.split[p],
                        &mut tile.rays,
                    );
                    if k == 0 {
                        tile.first[p] = first;
                    }
                    tile.normal[p] += first.normal;
                    tile.albedo[p] += first.albedo;
                }
                tile.shading_time += t1.elapsed();
            }
        }
    }
    if samples > 1 {
        let inv = 1.0 / samples as f32;
        tile.terms.iter_mut().for_each(|v| *v *= inv);
        for s in &mut tile.split {
            s.reflected *= inv;
            s.refracted *= inv;
        }
        tile.normal.iter_mut().for_each(|v| *v *= inv);
        tile.albedo.iter_mut().for_each(|v| *v *= inv);
    }
    tile
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_stratified_and_reproducible() {
        assert_eq!(sample_offset(3, 4, 0, 1), (0.5, 0.5));
        let a: Vec<_> = (0..4).map(|k| sample_offset(10, 20, k, 4)).collect();
        let b: Vec<_> = (0..4).map(|k| sample_offset(10, 20, k, 4)).collect();
        assert_eq!(a, b);
        // One sample per quadrant for 4 samples.
        let mut quadrants: Vec<(bool, bool)> = a.iter().map(|&(x, y)| (x < 0.5, y < 0.5)).collect();
        quadrants.sort();
        quadrants.dedup();
        assert_eq!(quadrants.len(), 4);
        assert!(
            a.iter()
                .all(|&(x, y)| (0.0..1.0).contains(&x) && (0.0..1.0).contains(&y))
        );
    }
}
