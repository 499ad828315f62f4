//! One frame: tiles in parallel, primary rays in 8-ray packets, shading into term slots.
//!
//! Each 16×16 tile is rendered by one task into its thread's scratch buffers, then written
//! straight into the film buffers that were asked for ([`FilmSpec`]) and into the band of 8-bit
//! rows streaming to the PNG encoder. Every pixel's value depends only on its own samples, so
//! the output is byte-identical for any thread count, tile order and packet size.

use std::time::{Duration, Instant};

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::{PACKET_LANES, Ray, RayPacket};
use std::sync::Mutex;

use crate::film::{Film, FilmSpec, encode_pixel};
use crate::flat::FlatScene;
use crate::scene::Encoding;
use crate::shade::{self, PathSplit, RayCounts};
use crate::trace::{self, SceneHit};

/// Tile edge in pixels.
pub const TILE: u32 = 16;

/// An image cut into square tiles, numbered row by row: the units of parallel work (the
/// renderer's, with [`TILE`]; `feny bench` traces in the same tiles).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tiles {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Tile edge in pixels.
    pub size: u32,
    /// Tiles per row.
    pub across: u32,
    /// Rows of tiles.
    pub down: u32,
}

impl Tiles {
    /// The tiles of a `width`×`height` image with edge `size` (at least 1); the last column
    /// and row may be partial.
    pub fn new(width: u32, height: u32, size: u32) -> Tiles {
        let size = size.max(1);
        Tiles {
            width,
            height,
            size,
            across: width.div_ceil(size),
            down: height.div_ceil(size),
        }
    }

    /// The number of tiles.
    pub fn count(&self) -> u32 {
        self.across * self.down
    }

    /// The top-left pixel of tile `tile`.
    pub fn origin(&self, tile: u32) -> (u32, u32) {
        (
            (tile % self.across) * self.size,
            (tile / self.across) * self.size,
        )
    }

    /// The pixels of tile `tile` as `(x0, y0, x1, y1)`, `x1` and `y1` excluded.
    pub fn rect(&self, tile: u32) -> (u32, u32, u32, u32) {
        let (x0, y0) = self.origin(tile);
        (
            x0,
            y0,
            (x0 + self.size).min(self.width),
            (y0 + self.size).min(self.height),
        )
    }
}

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
    /// Time spent in the primary closest-hit queries, summed over threads (zero unless
    /// [`shade::set_detailed_timing`] is on).
    pub primary_time: Duration,
    /// Time spent shading (incl. shadow and secondary rays), summed over threads (zero unless
    /// detailed timing is on).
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

/// Tiles in flight between two hand-overs of streamed rows to the encoder (rounded up to whole
/// rows of tiles): enough that the band barrier costs little, few enough that the bands stay
/// small (a 16384-pixel-wide image streams one row of tiles at a time, 786 KB).
const BAND_TILES: u32 = 1024;

/// Band buffers: one being filled, one queued, one being encoded.
const BAND_BUFFERS: usize = 3;

/// A tile's working buffers, pixel-major inside the tile; one per worker thread, reused for
/// every tile and frame (cleared, never reallocated once large enough).
#[derive(Default)]
struct TileScratch {
    /// `slots` values per pixel: the per-light terms are always accumulated per component.
    terms: Vec<Vec3>,
    split: Vec<PathSplit>,
    first: Vec<shade::FirstHit>,
    normal: Vec<Vec3>,
    albedo: Vec<Vec3>,
    /// The camera hits of the packet being shaded.
    packet: shade::PacketShading,
    /// The packets of reflected and refracted rays below them.
    secondary: shade::SecondaryPackets,
    /// What this thread's tiles did in the current frame.
    stats: RenderStats,
}

impl TileScratch {
    /// Clears the buffers for a tile of `pixels` pixels and `slots` slots.
    fn reset(&mut self, pixels: usize, slots: usize) {
        fn refill<T: Clone>(v: &mut Vec<T>, len: usize, value: T) {
            v.clear();
            v.resize(len, value);
        }
        refill(&mut self.terms, pixels * slots, Vec3::ZERO);
        refill(&mut self.split, pixels, PathSplit::default());
        refill(&mut self.first, pixels, shade::FirstHit::default());
        refill(&mut self.normal, pixels, Vec3::ZERO);
        refill(&mut self.albedo, pixels, Vec3::ZERO);
    }
}

/// A buffer that the tile tasks of one frame write into at once. Tiles partition the image and
/// each writes only its own pixels, so no element is written by two threads, and nothing reads
/// the buffer until every task has finished (the `'a` borrow of the buffer ends after that).
struct Disjoint<'a, T> {
    ptr: *mut T,
    len: usize,
    _buffer: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: the tasks write disjoint elements (see the type's comment); `T` values are only moved
// in, never shared.
unsafe impl<T: Send> Sync for Disjoint<'_, T> {}
// SAFETY: as above.
unsafe impl<T: Send> Send for Disjoint<'_, T> {}

impl<'a, T: Copy> Disjoint<'a, T> {
    fn new(buffer: &'a mut [T]) -> Self {
        Disjoint {
            ptr: buffer.as_mut_ptr(),
            len: buffer.len(),
            _buffer: std::marker::PhantomData,
        }
    }

    fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Writes element `i`; the caller's tile owns it (bounds are checked).
    #[inline]
    fn write(&self, i: usize, value: T) {
        assert!(i < self.len, "pixel {i} outside a buffer of {}", self.len);
        // SAFETY: in bounds (checked above); only the tile owning element `i` writes it, and
        // no one reads the buffer while tiles are being written.
        unsafe { self.ptr.add(i).write(value) }
    }
}

/// Where finished tiles go: the film's kept buffers, and the band of 8-bit rows being streamed.
struct Targets<'a> {
    width: u32,
    pixels: usize,
    terms: Disjoint<'a, Vec3>,
    reflected: Disjoint<'a, Vec3>,
    refracted: Disjoint<'a, Vec3>,
    depth: Disjoint<'a, f32>,
    normal: Disjoint<'a, Vec3>,
    albedo: Disjoint<'a, Vec3>,
    object: Disjoint<'a, u32>,
    linear: Disjoint<'a, Vec3>,
    rgb8: Disjoint<'a, u8>,
    rgb8_encoding: Encoding,
}

/// The band of rows `y0..` being filled for the encoder.
struct Band<'a> {
    y0: u32,
    rgb8: Disjoint<'a, u8>,
    encoding: Encoding,
}

/// Takes finished 8-bit rows of the image, top to bottom (a PNG stream writer).
pub type RowSink<'a> = &'a mut (dyn FnMut(&[u8]) -> std::io::Result<()> + Send);

/// Renders frames, keeping its per-thread tile scratch and band buffers from frame to frame.
pub struct Renderer {
    options: RenderOptions,
    scratch: Vec<Mutex<TileScratch>>,
    bands: Vec<Vec<u8>>,
    /// Once set, tiles not yet started are skipped (the frame is then incomplete).
    cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl Renderer {
    /// A renderer with no buffers yet (the first frame allocates them).
    pub fn new(options: RenderOptions) -> Renderer {
        Renderer {
            options,
            scratch: Vec::new(),
            bands: Vec::new(),
            cancel: None,
        }
    }

    /// Stops each frame early once `flag` is set: tiles already started finish, the others are
    /// skipped, and the film is left incomplete (for `feny watch`, which drops a stale frame).
    #[must_use]
    pub fn with_cancel(mut self, flag: std::sync::Arc<std::sync::atomic::AtomicBool>) -> Renderer {
        self.cancel = Some(flag);
        self
    }

    /// Renders a frame into `film`, which is first made to fit the frame and `spec` (its
    /// buffers are reused when they already do). `progress` is told of each finished tile.
    pub fn render_into(
        &mut self,
        scene: &FlatScene,
        spec: &FilmSpec,
        film: &mut Film,
        progress: Option<&(dyn Fn(u64) + Sync)>,
    ) -> RenderStats {
        let (stats, _) = self.render_frame(scene, spec, film, progress, None);
        stats
    }

    /// Renders a frame like [`Renderer::render_into`], and streams the beauty image's 8-bit
    /// rows (`encoding`), top to bottom, in bands, to `rows` as they are finished. `rows` runs
    /// on a thread of its own, so encoding overlaps tracing. Stops at the first error of `rows`.
    pub fn render_streaming(
        &mut self,
        scene: &FlatScene,
        spec: &FilmSpec,
        film: &mut Film,
        progress: Option<&(dyn Fn(u64) + Sync)>,
        encoding: Encoding,
        rows: RowSink,
    ) -> std::io::Result<RenderStats> {
        let (stats, result) =
            self.render_frame(scene, spec, film, progress, Some((encoding, rows)));
        result.map(|()| stats)
    }

    fn render_frame(
        &mut self,
        scene: &FlatScene,
        spec: &FilmSpec,
        film: &mut Film,
        progress: Option<&(dyn Fn(u64) + Sync)>,
        stream: Option<(Encoding, RowSink)>,
    ) -> (RenderStats, std::io::Result<()>) {
        let start = Instant::now();
        let (width, height) = (scene.settings.width, scene.settings.height);
        film.fit(width, height, &scene.lights.names, spec);
        let tiles = Tiles::new(width, height, TILE);
        let (tiles_x, tiles_y) = (tiles.across, tiles.down);
        let pool = thread_pool(self.options.threads);
        let run = |f: &(dyn Fn() + Sync)| match &pool {
            Some(pool) => pool.install(f),
            None => f(),
        };

        // One scratch per worker thread.
        let threads = pool
            .as_ref()
            .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
        while self.scratch.len() < threads.max(1) {
            self.scratch.push(Mutex::new(TileScratch::default()));
        }
        for s in &mut self.scratch {
            if let Ok(s) = s.get_mut() {
                s.stats = RenderStats::default();
            }
        }

        let targets = Targets {
            width,
            pixels: film.pixels(),
            terms: Disjoint::new(&mut film.terms),
            reflected: Disjoint::new(&mut film.reflected),
            refracted: Disjoint::new(&mut film.refracted),
            depth: Disjoint::new(&mut film.depth),
            normal: Disjoint::new(&mut film.normal),
            albedo: Disjoint::new(&mut film.albedo),
            object: Disjoint::new(&mut film.object),
            linear: Disjoint::new(&mut film.linear),
            rgb8: Disjoint::new(&mut film.rgb8),
            rgb8_encoding: film.rgb8_encoding,
        };
        let scene_options = &self.options;
        let scratch = &self.scratch;
        let cancel = self.cancel.as_deref();
        // Renders the tiles of tile rows `rows` into the targets (and `band`).
        let render_rows = |rows: std::ops::Range<u32>, band: Option<&Band>| {
            run(&|| {
                (rows.start * tiles_x..rows.end * tiles_x)
                    .into_par_iter()
                    .for_each(|tile| {
                        if cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed)) {
                            return;
                        }
                        let (x0, y0) = tiles.origin(tile);
                        let slot = rayon::current_thread_index().unwrap_or(0) % scratch.len();
                        // Uncontended: one scratch per worker thread.
                        let Ok(mut s) = scratch[slot].lock() else {
                            return;
                        };
                        render_tile(scene, scene_options, x0, y0, &mut s);
                        store_tile(scene, &mut s, x0, y0, &targets, band);
                        drop(s);
                        if let Some(p) = progress {
                            p(1);
                        }
                    });
            });
        };

        let result = match stream {
            None => {
                render_rows(0..tiles_y, None);
                Ok(())
            }
            Some((encoding, sink)) => {
                // Stream bands of tile rows to an encoder thread, recycling the band buffers.
                let band_tile_rows = BAND_TILES.div_ceil(tiles_x).clamp(1, tiles_y.max(1));
                let band_bytes = (band_tile_rows * TILE * width * 3) as usize;
                let mut free = std::mem::take(&mut self.bands);
                free.resize_with(BAND_BUFFERS, Vec::new);
                for b in &mut free {
                    b.resize(band_bytes, 0);
                }
                let result = std::thread::scope(|scope| {
                    let (full_tx, full_rx) = std::sync::mpsc::sync_channel::<(Vec<u8>, usize)>(1);
                    let (free_tx, free_rx) = std::sync::mpsc::channel::<Vec<u8>>();
                    let encoder = scope.spawn(move || -> std::io::Result<()> {
                        for (band, len) in full_rx {
                            let written = sink(&band[..len]);
                            let _ = free_tx.send(band);
                            written?;
                        }
                        Ok(())
                    });
                    for first_row in (0..tiles_y).step_by(band_tile_rows as usize) {
                        let rows = first_row..(first_row + band_tile_rows).min(tiles_y);
                        let Some(mut buffer) = free.pop().or_else(|| free_rx.recv().ok()) else {
                            break; // the encoder failed; its error is returned below
                        };
                        let y0 = rows.start * TILE;
                        let len =
                            ((rows.end * TILE).min(height) - y0) as usize * width as usize * 3;
                        {
                            let band = Band {
                                y0,
                                rgb8: Disjoint::new(&mut buffer[..len]),
                                encoding,
                            };
                            render_rows(rows, Some(&band));
                        }
                        if full_tx.send((buffer, len)).is_err() {
                            break;
                        }
                    }
                    drop(full_tx);
                    let result = encoder.join().unwrap_or_else(|_| {
                        Err(std::io::Error::other("the image encoder thread panicked"))
                    });
                    free.extend(free_rx.try_iter());
                    result
                });
                self.bands = free;
                result
            }
        };

        let mut stats = RenderStats::default();
        for s in &mut self.scratch {
            if let Ok(s) = s.get_mut() {
                stats.rays.add(&s.stats.rays);
                stats.primary_time += s.stats.primary_time;
                stats.shading_time += s.stats.shading_time;
            }
        }
        stats.elapsed = start.elapsed();
        (stats, result)
    }
}

/// Renders a frame into a new film with every buffer ([`FilmSpec::all_terms`]).
pub fn render(
    scene: &FlatScene,
    options: &RenderOptions,
    progress: Option<&(dyn Fn(u64) + Sync)>,
) -> (Film, RenderStats) {
    let spec = FilmSpec::all_terms();
    let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
    let stats = Renderer::new(*options).render_into(scene, &spec, &mut film, progress);
    (film, stats)
}

/// A finished tile: averages the samples, sums the beauty from the slots in slot order (as
/// [`Film::beauty`] does, so every path gives the same bytes), and writes what the targets keep.
fn store_tile(
    scene: &FlatScene,
    tile: &mut TileScratch,
    x0: u32,
    y0: u32,
    targets: &Targets,
    band: Option<&Band>,
) {
    let (width, height) = (scene.settings.width, scene.settings.height);
    let w = TILE.min(width - x0);
    let h = TILE.min(height - y0);
    let slots = scene.term_slots();
    let samples = scene.settings.samples;
    // Radiance is averaged over the samples and scaled by the exposure (both exactly 1 by
    // default, when nothing is multiplied).
    let radiance = if samples > 1 {
        1.0 / samples as f32 * scene.settings.exposure_scale()
    } else {
        scene.settings.exposure_scale()
    };
    if radiance != 1.0 {
        tile.terms.iter_mut().for_each(|v| *v *= radiance);
        for s in &mut tile.split {
            s.reflected *= radiance;
            s.refracted *= radiance;
        }
    }
    if samples > 1 {
        let inv = 1.0 / samples as f32;
        tile.normal.iter_mut().for_each(|v| *v *= inv);
        tile.albedo.iter_mut().for_each(|v| *v *= inv);
    }
    let pixels = targets.pixels;
    let keep_terms = !targets.terms.is_empty();
    let keep_split = !targets.reflected.is_empty();
    let keep_aovs = !targets.depth.is_empty();
    let keep_linear = !targets.linear.is_empty();
    let keep_rgb8 = !targets.rgb8.is_empty();
    for ty in 0..h {
        for tx in 0..w {
            let local = (ty * w + tx) as usize;
            let (gx, gy) = (x0 + tx, y0 + ty);
            let global = (gy * targets.width + gx) as usize;
            let terms = &tile.terms[local * slots..(local + 1) * slots];
            if keep_terms {
                for (s, &v) in terms.iter().enumerate() {
                    targets.terms.write(s * pixels + global, v);
                }
            }
            if keep_split {
                targets.reflected.write(global, tile.split[local].reflected);
                targets.refracted.write(global, tile.split[local].refracted);
            }
            if keep_aovs {
                targets.depth.write(global, tile.first[local].depth);
                targets.object.write(global, tile.first[local].object);
                targets.normal.write(global, tile.normal[local]);
                targets.albedo.write(global, tile.albedo[local]);
            }
            if !keep_linear && !keep_rgb8 && band.is_none() {
                continue;
            }
            let mut beauty = Vec3::ZERO;
            for &v in terms {
                beauty += v;
            }
            if keep_linear {
                targets.linear.write(global, beauty);
            }
            if keep_rgb8 {
                let rgb = encode_pixel(beauty, targets.rgb8_encoding);
                for (c, &byte) in rgb.iter().enumerate() {
                    targets.rgb8.write(global * 3 + c, byte);
                }
            }
            if let Some(band) = band {
                let rgb = encode_pixel(beauty, band.encoding);
                let row = ((gy - band.y0) * targets.width + gx) as usize;
                for (c, &byte) in rgb.iter().enumerate() {
                    band.rgb8.write(row * 3 + c, byte);
                }
            }
        }
    }
}

/// Renders one tile into `tile`: camera packets of 4×2 pixels per sample, their closest hits,
/// then their shading into the tile's term slots and AOV sums.
fn render_tile(
    scene: &FlatScene,
    options: &RenderOptions,
    x0: u32,
    y0: u32,
    tile: &mut TileScratch,
) {
    let (width, height) = (scene.settings.width, scene.settings.height);
    let w = TILE.min(width - x0);
    let h = TILE.min(height - y0);
    let slots = scene.term_slots();
    let n = (w * h) as usize;
    let samples = scene.settings.samples;
    tile.reset(n, slots);
    // Reading the clock around every packet costs a few percent: only for `--stats`.
    let timing = shade::detailed_timing();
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
                // Generate the block's camera rays.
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
                // Find their closest hits.
                let t0 = timing.then(Instant::now);
                if options.packets {
                    trace::intersect_packet(scene, &packet, &mut hits);
                } else {
                    trace::intersect_each(scene, &packet, &mut hits);
                }
                let t1 = timing.then(Instant::now);
                if let (Some(t0), Some(t1)) = (t0, t1) {
                    tile.stats.primary_time += t1 - t0;
                }
                tile.stats.rays.primary += u64::from(active.count_ones());
                // Shade the hits: light terms and shadow packets for all lanes, then each lane's
                // slots, secondary rays and AOVs.
                shade::prepare_packet(
                    scene,
                    &rays,
                    &hits,
                    active,
                    options.packets,
                    &mut tile.packet,
                    &mut tile.stats.rays,
                );
                let pixel = |l: usize| ((by + l as u32 / 4) * w + bx + l as u32 % 4) as usize;
                let mut first = [shade::FirstHit::default(); PACKET_LANES];
                if options.packets {
                    let mut targets = shade::PacketTargets {
                        terms: &mut tile.terms,
                        split: &mut tile.split,
                        slots,
                        pixel: std::array::from_fn(pixel),
                    };
                    first = shade::shade_packet(
                        scene,
                        &tile.packet,
                        active,
                        &mut targets,
                        &mut tile.secondary,
                        &mut tile.stats.rays,
                    );
                } else {
                    for (l, first) in first.iter_mut().enumerate() {
                        if active & (1 << l) != 0 {
                            let p = pixel(l);
                            *first = shade::shade_prepared(
                                scene,
                                &tile.packet,
                                l,
                                &mut tile.terms[p * slots..(p + 1) * slots],
                                &mut tile.split[p],
                                &mut tile.stats.rays,
                            );
                        }
                    }
                }
                for (l, first) in first.iter().enumerate() {
                    if active & (1 << l) == 0 {
                        continue;
                    }
                    let p = pixel(l);
                    if k == 0 {
                        tile.first[p] = *first;
                    }
                    tile.normal[p] += first.normal;
                    tile.albedo[p] += first.albedo;
                }
                if let Some(t1) = t1 {
                    tile.stats.shading_time += t1.elapsed();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_image_row_by_row_with_partial_edges() {
        let tiles = Tiles::new(40, 20, 16);
        assert_eq!((tiles.across, tiles.down, tiles.count()), (3, 2, 6));
        assert_eq!(tiles.rect(0), (0, 0, 16, 16));
        assert_eq!(tiles.rect(2), (32, 0, 40, 16));
        assert_eq!(tiles.rect(4), (16, 16, 32, 20));
        let area: u32 = (0..tiles.count())
            .map(|t| {
                let (x0, y0, x1, y1) = tiles.rect(t);
                (x1 - x0) * (y1 - y0)
            })
            .sum();
        assert_eq!(area, 40 * 20);
    }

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
