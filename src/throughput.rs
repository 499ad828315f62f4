//! The throughput benchmark behind `feny bench`: BVH build time and memory, then
//! primary-ray throughput for single rays, 8-ray packets (4x2 pixels) and occlusion,
//! on exactly the rays of the renderer's camera ([`PinholeCamera`], which an Embree harness
//! reproduces): computed in f64 in the written order, rounded once to f32.
//!
//! Tracing runs on a rayon pool of `threads` threads over 16x16 tiles; one untimed
//! warm-up pass, then `repeat` timed passes, the best reported. Ray generation is not
//! timed. `tsum` is summed in f64 in pixel order, so it does not depend on threads.

use std::fmt::Write as _;
use std::time::Instant;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::accel::{BvhStats, HitPacket, Kernel, PACKET_LANES, Ray, RayPacket, TriangleBvh};
use crate::flat::camera::PinholeCamera;
use crate::procfs;
use crate::render::Tiles;

/// A view to benchmark: the renderer's pinhole camera ([`BenchCamera::pinhole`]) at one ray per
/// pixel centre.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchCamera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Eye position.
    pub eye: [f64; 3],
    /// Point looked at.
    pub target: [f64; 3],
    /// Up vector.
    pub up: [f64; 3],
    /// Full vertical field of view in degrees.
    pub vfov_deg: f64,
}

impl BenchCamera {
    /// The renderer's pinhole camera for this view (the same rays, bit for bit).
    pub fn pinhole(&self) -> PinholeCamera {
        PinholeCamera::new(
            DVec3::from_array(self.eye),
            DVec3::from_array(self.target),
            DVec3::from_array(self.up),
            self.vfov_deg,
            self.width,
            self.height,
        )
    }

    /// The ray directions through the pixel centres in pixel order `p = y * width + x`
    /// (row 0 = top), computed in f64 exactly as the Embree harness does and rounded once
    /// to f32.
    pub fn directions(&self) -> Vec<Vec3> {
        let camera = self.pinhole();
        (0..self.height)
            .flat_map(|y| (0..self.width).map(move |x| camera.direction(x, y, 0.5, 0.5)))
            .collect()
    }

    /// The eye rounded to f32 (the origin of every ray).
    pub fn origin(&self) -> Vec3 {
        self.pinhole().origin()
    }
}

/// What a benchmark pass traces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchMode {
    /// Closest hit, one ray at a time.
    #[value(name = "single")]
    Single,
    /// Closest hit, 8-ray packets of 4x2 pixels.
    #[value(name = "packet8")]
    Packet8,
    /// Any hit (occlusion), one ray at a time.
    #[value(name = "occluded1")]
    Occluded1,
    /// Any hit (occlusion), 8-ray packets.
    #[value(name = "occluded8")]
    Occluded8,
}

impl BenchMode {
    /// Every mode, in the order the Embree harness reports them.
    pub const ALL: [BenchMode; 4] = [
        BenchMode::Single,
        BenchMode::Packet8,
        BenchMode::Occluded1,
        BenchMode::Occluded8,
    ];

    /// The mode's name in reports and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BenchMode::Single => "single",
            BenchMode::Packet8 => "packet8",
            BenchMode::Occluded1 => "occluded1",
            BenchMode::Occluded8 => "occluded8",
        }
    }

    /// Whether it finds the closest hit (else any hit).
    pub fn is_closest(self) -> bool {
        matches!(self, BenchMode::Single | BenchMode::Packet8)
    }
}

/// Benchmark settings.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchOptions {
    /// Timed passes per mode (after one warm-up pass); the best is reported.
    pub repeat: usize,
    /// Threads for building and tracing (0 = rayon's default).
    pub threads: usize,
    /// Fresh builds; the fastest is reported.
    pub build_repeat: usize,
    /// Square tile size in pixels.
    pub tile: u32,
    /// Modes to trace, in this order.
    pub modes: Vec<BenchMode>,
    /// Store the precomputed directions tile by tile, in the order they are traced
    /// (`true`, the default), or in pixel order as the Embree harness does (`false`).
    /// Only the memory layout of the untimed ray generation differs.
    pub tile_major_rays: bool,
    /// Traversal kernels (`None`: the CPU's best, [`Kernel::detected`]).
    pub kernel: Option<Kernel>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            repeat: 5,
            threads: 0,
            build_repeat: 3,
            tile: 16,
            modes: BenchMode::ALL.to_vec(),
            tile_major_rays: true,
            kernel: None,
        }
    }
}

/// Figures of one traced mode.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeReport {
    /// Mode name.
    pub name: String,
    /// Rays per second of the best pass, in millions.
    pub mrays_per_s: f64,
    /// Best pass, ms.
    pub ms: f64,
    /// Median pass, ms.
    pub ms_median: f64,
    /// Rays that hit (occluded rays for the `occluded*` modes).
    pub hits: u64,
    /// Sum of hit distances in pixel order (f64); 0 for occlusion modes.
    pub tsum: f64,
    /// Pixels whose result differs from the first closest-hit mode (`t` bits and
    /// triangle for closest-hit modes, hit/miss for occlusion modes).
    pub diff_vs_first: u64,
    /// CPU cores used by other processes during the best pass, when measurable.
    pub others_cores: Option<f64>,
    /// Least CPU time (all our threads) of the timed passes, ms, when measurable.
    pub cpu_ms: Option<f64>,
}

/// Everything a benchmark run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchReport {
    /// Triangles given to the build.
    pub triangles: usize,
    /// Camera used.
    pub camera: BenchCamera,
    /// Threads used.
    pub threads: usize,
    /// Timed passes per mode.
    pub repeat: usize,
    /// Whether the directions were stored tile-major (see [`BenchOptions`]).
    pub tile_major_rays: bool,
    /// Kernels the rays were traced with.
    pub kernel: Kernel,
    /// Fastest build, ms.
    pub build_ms: f64,
    /// Median build, ms.
    pub build_ms_median: f64,
    /// Statistics of the traced BVH.
    pub stats: BvhStats,
    /// Ray generation time (not part of any traced figure), ms.
    pub raygen_ms: f64,
    /// One entry per traced mode.
    pub modes: Vec<ModeReport>,
}

impl BenchReport {
    /// One `key=value` line per figure, in the style of the Embree harness.
    pub fn machine_lines(&self) -> String {
        let mut s = String::new();
        let c = &self.camera;
        let _ = writeln!(
            s,
            "camera width={} height={} eye={},{},{} target={},{},{} up={},{},{} vfov={}",
            c.width,
            c.height,
            c.eye[0],
            c.eye[1],
            c.eye[2],
            c.target[0],
            c.target[1],
            c.target[2],
            c.up[0],
            c.up[1],
            c.up[2],
            c.vfov_deg
        );
        let _ = writeln!(
            s,
            "config tracer=feny threads={} repeat={} triangles={} tile_major_rays={} kernel={}",
            self.threads,
            self.repeat,
            self.triangles,
            self.tile_major_rays,
            self.kernel.name()
        );
        let st = &self.stats;
        let _ = writeln!(
            s,
            "build ms={:.3} ms_median={:.3} Mtris/s={:.3} bytes={} bytes/tri={:.2} nodes={} leaves={} fill={:.3} depth={} sah={:.3}",
            self.build_ms,
            self.build_ms_median,
            self.triangles as f64 / self.build_ms.max(1e-9) / 1e3,
            st.bytes,
            st.bytes_per_triangle,
            st.nodes,
            st.leaves,
            st.leaf_fill,
            st.max_depth,
            st.sah_cost
        );
        let _ = writeln!(
            s,
            "raygen ms={:.3} rays={}",
            self.raygen_ms,
            c.width as u64 * c.height as u64
        );
        for m in &self.modes {
            let _ = writeln!(
                s,
                "{} Mrays/s={:.3} ms={:.3} ms_median={:.3} cpu_ms={} Mrays/cpu-s={} hits={} tsum={:.6} diff_vs_first={} others_cores={}",
                m.name,
                m.mrays_per_s,
                m.ms,
                m.ms_median,
                m.cpu_ms.map_or("na".to_string(), |c| format!("{c:.3}")),
                m.cpu_ms.map_or("na".to_string(), |ms| format!(
                    "{:.3}",
                    c.width as f64 * c.height as f64 / (ms * 1e-3) / 1e6
                )),
                m.hits,
                m.tsum,
                m.diff_vs_first,
                m.others_cores
                    .map_or("na".to_string(), |o| format!("{o:.2}"))
            );
        }
        s
    }

    /// A readable table, including the BVH statistics.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let st = &self.stats;
        let _ = writeln!(
            s,
            "{} triangles, {}x{}, {} threads, best of {} passes",
            self.triangles, self.camera.width, self.camera.height, self.threads, self.repeat
        );
        let _ = writeln!(
            s,
            "build  {:>9.2} ms (median {:.2})  {:.2} Mtris/s",
            self.build_ms,
            self.build_ms_median,
            self.triangles as f64 / self.build_ms.max(1e-9) / 1e3
        );
        let _ = writeln!(
            s,
            "bvh    {} nodes, {} leaves (fill {:.2}), depth {}, SAH {:.2}, {} bytes = {:.1} B/tri",
            st.nodes,
            st.leaves,
            st.leaf_fill,
            st.max_depth,
            st.sah_cost,
            st.bytes,
            st.bytes_per_triangle
        );
        let _ = writeln!(
            s,
            "{:<10} {:>9} {:>9} {:>10} {:>9} {:>20} {:>6} {:>7}",
            "mode", "Mrays/s", "ms", "ms_median", "hits", "tsum", "diff", "others"
        );
        for m in &self.modes {
            let _ = writeln!(
                s,
                "{:<10} {:>9.2} {:>9.2} {:>10.2} {:>9} {:>20.6} {:>6} {:>7}",
                m.name,
                m.mrays_per_s,
                m.ms,
                m.ms_median,
                m.hits,
                m.tsum,
                m.diff_vs_first,
                m.others_cores
                    .map_or("na".to_string(), |o| format!("{o:.2}"))
            );
        }
        s
    }
}

/// Per-pixel result of a pass: `t` (+inf = miss) and triangle (`u32::MAX` = miss),
/// stored tile-major.
struct Frame {
    t: Vec<f32>,
    prim: Vec<u32>,
}

/// `dirs` is tile-major when `tiled` (index `tile * tile_size^2 + local`), else in
/// pixel order.
fn trace_pass(
    bvh: &TriangleBvh,
    org: Vec3,
    dirs: &[Vec3],
    tiled: bool,
    tiles: &Tiles,
    mode: BenchMode,
    frame: &mut Frame,
) {
    let ts = (tiles.size * tiles.size) as usize;
    let w = tiles.width;
    frame
        .t
        .par_chunks_mut(ts)
        .zip(frame.prim.par_chunks_mut(ts))
        .enumerate()
        .with_max_len(1)
        .for_each(|(i, (tt, tp))| {
            let (x0, y0, x1, y1) = tiles.rect(i as u32);
            let local = |x: u32, y: u32| ((y - y0) * tiles.size + (x - x0)) as usize;
            let dir = |x: u32, y: u32| {
                if tiled {
                    dirs[i * ts + local(x, y)]
                } else {
                    dirs[(y * w + x) as usize]
                }
            };
            match mode {
                BenchMode::Single | BenchMode::Occluded1 => {
                    for y in y0..y1 {
                        for x in x0..x1 {
                            let ray = Ray::new(org, dir(x, y));
                            let k = local(x, y);
                            if mode == BenchMode::Single {
                                match bvh.intersect(&ray) {
                                    Some(h) => {
                                        tt[k] = h.t;
                                        tp[k] = h.prim;
                                    }
                                    None => {
                                        tt[k] = f32::INFINITY;
                                        tp[k] = u32::MAX;
                                    }
                                }
                            } else {
                                tp[k] = if bvh.occluded(&ray) { 0 } else { u32::MAX };
                            }
                        }
                    }
                }
                BenchMode::Packet8 | BenchMode::Occluded8 => {
                    // the rays of `Ray::new(org, dir)` in SoA: origin `org`, `(0, +inf)`
                    let blank = RayPacket {
                        origin: org.to_array().map(|c| [c; PACKET_LANES]),
                        ..RayPacket::default()
                    };
                    // one packet for the tile: a whole block rewrites only the directions
                    // (the query reads all lanes as vectors; re-storing the rest lane by
                    // lane would make those loads wait for the stores)
                    let mut rp = blank;
                    let mut y = y0;
                    while y < y1 {
                        let mut x = x0;
                        while x < x1 {
                            // a whole 4x2 block (all but a cut tile's edge): its two rows
                            // of directions are 4 consecutive entries each, written without
                            // a test per lane
                            let whole = x + 4 <= x1 && y + 2 <= y1;
                            if whole {
                                for r in 0..2 {
                                    let at = if tiled {
                                        i * ts + local(x, y + r)
                                    } else {
                                        ((y + r) * w + x) as usize
                                    };
                                    for (c, d) in dirs[at..at + 4].iter().enumerate() {
                                        for a in 0..3 {
                                            rp.dir[a][4 * r as usize + c] = d[a];
                                        }
                                    }
                                }
                                rp.active = 0xff;
                            } else {
                                rp = blank;
                                for l in 0..PACKET_LANES {
                                    let (px, py) = (x + l as u32 % 4, y + l as u32 / 4);
                                    if px < x1 && py < y1 {
                                        rp.set(l, &Ray::new(org, dir(px, py)));
                                    }
                                }
                            }
                            if mode == BenchMode::Packet8 {
                                let mut hp = HitPacket::default();
                                bvh.intersect_packet(&rp, &mut hp);
                                if whole {
                                    for r in 0..2 {
                                        let k = local(x, y + r);
                                        let lanes = 4 * r as usize..4 * r as usize + 4;
                                        tt[k..k + 4].copy_from_slice(&hp.t[lanes.clone()]);
                                        tp[k..k + 4].copy_from_slice(&hp.prim[lanes]);
                                    }
                                } else {
                                    for l in 0..PACKET_LANES {
                                        if rp.active & (1 << l) != 0 {
                                            let k = local(x + l as u32 % 4, y + l as u32 / 4);
                                            tt[k] = hp.t[l];
                                            tp[k] = hp.prim[l];
                                        }
                                    }
                                }
                            } else {
                                let occ = bvh.occluded_packet(&rp);
                                let mark =
                                    |l: usize| if occ & (1 << l) != 0 { 0 } else { u32::MAX };
                                if whole {
                                    for r in 0..2 {
                                        let k = local(x, y + r);
                                        for (c, p) in tp[k..k + 4].iter_mut().enumerate() {
                                            *p = mark(4 * r as usize + c);
                                        }
                                    }
                                } else {
                                    for l in 0..PACKET_LANES {
                                        if rp.active & (1 << l) != 0 {
                                            tp[local(x + l as u32 % 4, y + l as u32 / 4)] = mark(l);
                                        }
                                    }
                                }
                            }
                            x += 4;
                        }
                        y += 2;
                    }
                }
            }
        });
}

/// Builds the BVH over `triangles` and traces the camera's rays in every mode of
/// `options`, on a rayon pool of `options.threads` threads (on the global pool if that
/// pool cannot be created).
pub fn run(triangles: &[[Vec3; 3]], camera: &BenchCamera, options: &BenchOptions) -> BenchReport {
    let mut pb = rayon::ThreadPoolBuilder::new();
    if options.threads > 0 {
        pb = pb.num_threads(options.threads);
    }
    match pb.build() {
        Ok(pool) => {
            let threads = pool.current_num_threads();
            pool.install(|| run_in_pool(triangles, camera, options, threads))
        }
        Err(_) => run_in_pool(triangles, camera, options, rayon::current_num_threads()),
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[v.len() / 2] }
}

fn run_in_pool(
    triangles: &[[Vec3; 3]],
    camera: &BenchCamera,
    options: &BenchOptions,
    threads: usize,
) -> BenchReport {
    let mut builds = Vec::new();
    let mut bvh = TriangleBvh::build(&[]);
    for _ in 0..options.build_repeat.max(1) {
        // the previous tree is freed before the clock starts, as the Embree harness
        // releases its previous scene before timing the next commit
        drop(std::mem::replace(&mut bvh, TriangleBvh::build(&[])));
        let t0 = Instant::now();
        bvh = TriangleBvh::build(triangles);
        builds.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let build_ms = builds.iter().cloned().fold(f64::INFINITY, f64::min);
    let build_ms_median = median(&mut builds);
    if let Some(k) = options.kernel {
        // unsupported kernels are refused by the caller; the detected one stays otherwise
        bvh.set_kernel(k);
    }

    let tile = options.tile.max(2) & !1;
    let tiles = Tiles::new(camera.width, camera.height, tile);
    let ts = (tile * tile) as usize;

    let t0 = Instant::now();
    let mut dirs = camera.directions();
    let org = camera.origin();
    if options.tile_major_rays {
        let mut t = vec![Vec3::ZERO; tiles.count() as usize * ts];
        for i in 0..tiles.count() as usize {
            let (x0, y0, x1, y1) = tiles.rect(i as u32);
            for y in y0..y1 {
                for x in x0..x1 {
                    t[i * ts + ((y - y0) * tile + (x - x0)) as usize] =
                        dirs[(y * camera.width + x) as usize];
                }
            }
        }
        dirs = t;
    }
    let raygen_ms = t0.elapsed().as_secs_f64() * 1e3;
    let n_pixels = camera.width as usize * camera.height as usize;
    let mut first: Option<Frame> = None;
    let mut modes = Vec::new();
    for &mode in &options.modes {
        let mut frame = Frame {
            t: vec![f32::INFINITY; tiles.count() as usize * ts],
            prim: vec![u32::MAX; tiles.count() as usize * ts],
        };
        trace_pass(
            &bvh,
            org,
            &dirs,
            options.tile_major_rays,
            &tiles,
            mode,
            &mut frame,
        ); // warm-up
        let mut times = Vec::new();
        let mut best = (f64::INFINITY, None);
        let mut cpu_ms: Option<f64> = None;
        for _ in 0..options.repeat.max(1) {
            let c0 = procfs::cpu_counters();
            let t0 = Instant::now();
            trace_pass(
                &bvh,
                org,
                &dirs,
                options.tile_major_rays,
                &tiles,
                mode,
                &mut frame,
            );
            let dt = t0.elapsed().as_secs_f64();
            let c1 = procfs::cpu_counters();
            let others = match (c0, c1) {
                (Some((b0, o0)), Some((b1, o1))) => {
                    let own = (o1 - o0) * 1e3;
                    cpu_ms = Some(cpu_ms.map_or(own, |c| c.min(own)));
                    Some((((b1 - b0) - (o1 - o0)) / dt).max(0.0))
                }
                _ => None,
            };
            if dt < best.0 {
                best = (dt, others);
            }
            times.push(dt * 1e3);
        }
        // checksums in pixel order
        let closest = mode.is_closest();
        let mut hits = 0u64;
        let mut tsum = 0f64;
        let mut diff = 0u64;
        for y in 0..camera.height {
            for x in 0..camera.width {
                let ti = ((y / tile) * tiles.across + x / tile) as usize;
                let k = ti * ts + ((y % tile) * tile + x % tile) as usize;
                let hit = frame.prim[k] != u32::MAX;
                if hit {
                    hits += 1;
                    if closest {
                        tsum += frame.t[k] as f64;
                    }
                }
                if let Some(f) = &first {
                    let same = if closest {
                        f.prim[k] == frame.prim[k] && f.t[k].to_bits() == frame.t[k].to_bits()
                    } else {
                        (f.prim[k] != u32::MAX) == hit
                    };
                    if !same {
                        diff += 1;
                    }
                }
            }
        }
        let ms_median = median(&mut times);
        modes.push(ModeReport {
            name: mode.name().to_string(),
            mrays_per_s: n_pixels as f64 / best.0 / 1e6,
            ms: best.0 * 1e3,
            ms_median,
            hits,
            tsum,
            diff_vs_first: diff,
            others_cores: best.1,
            cpu_ms,
        });
        if first.is_none() && closest {
            first = Some(frame);
        }
    }
    BenchReport {
        triangles: triangles.len(),
        camera: camera.clone(),
        threads,
        repeat: options.repeat.max(1),
        tile_major_rays: options.tile_major_rays,
        kernel: bvh.kernel(),
        build_ms,
        build_ms_median,
        stats: bvh.stats(),
        raygen_ms,
        modes,
    }
}
