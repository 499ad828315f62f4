//! Bottom-level BVH over one triangle mesh.

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use wide::{f32x4, f32x8};

use super::build::{Params, PrimRef, build_binary, collapse, tree_stats};
use super::isa::{Isa, Kernel, Sse2};
use super::node::{EMPTY, LEAF_BIT, Node, NodeRay, cull_of};
use super::traverse::{PacketRays, octant_groups, traverse_packet_with, traverse_with};
use super::triangle::{TriBlock, WoopRay, WoopRay8, is_valid_triangle, woop4};
use super::{Aabb, BvhStats, Hit, HitPacket, PACKET_LANES, Ray, RayPacket};

/// Bottom-level structure over one triangle mesh: an 8-wide BVH (256-byte nodes) whose
/// leaves are blocks of up to 4 triangles copied in SoA, in tree order.
///
/// Memory: `nodes * 256 + leaf_blocks * 160` bytes (see [`BvhStats::bytes`]); the
/// triangle slice given to [`TriangleBvh::build`] is not kept.
#[derive(Clone, Debug)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    blocks: Vec<TriBlock>,
    root: u32,
    bounds: Aabb,
    tri_count: usize,
    stats: BvhStats,
    kernel: Kernel,
}

/// Closest-hit state of one ray.
#[derive(Clone, Copy, Debug)]
struct Closest {
    t: f32,
    prim: u32,
    u: f32,
    v: f32,
}

impl Closest {
    fn new(t_max: f32) -> Self {
        Closest {
            t: t_max,
            prim: u32::MAX,
            u: 0.0,
            v: 0.0,
        }
    }
    fn hit(&self) -> Option<Hit> {
        (self.prim != u32::MAX).then_some(Hit {
            t: self.t,
            prim: self.prim,
            u: self.u,
            v: self.v,
        })
    }
}

/// Tests a leaf block; keeps the smallest `(t, prim)`. Returns the new cull distance.
#[inline(always)]
fn leaf_closest(b: &TriBlock, wr: &WoopRay, t_min: f32, best: &mut Closest) -> f32 {
    let (mask, t, v, w, det) = woop4(wr, b);
    if mask != 0 {
        let m =
            mask & (t.simd_gt(f32x4::splat(t_min)) & t.simd_le(f32x4::splat(best.t))).to_bitmask();
        if m != 0 {
            let (ta, va, wa, da) = (t.to_array(), v.to_array(), w.to_array(), det.to_array());
            let mut m = m;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                accept(best, ta[l], b.prim[l], va[l], wa[l], da[l]);
            }
        }
    }
    cull_of(best.t)
}

/// Any hit in `(t_min, t_max)` in a leaf block.
#[inline(always)]
fn leaf_any(b: &TriBlock, wr: &WoopRay, t_min: f32, t_max: f32) -> bool {
    let (mask, t, _, _, _) = woop4(wr, b);
    mask != 0
        && (mask & (t.simd_gt(f32x4::splat(t_min)) & t.simd_lt(f32x4::splat(t_max))).to_bitmask())
            != 0
}

/// Woop constants of a packet's lanes: the shared-origin 8-lane form when the lanes
/// allow it, else per lane, each made at the lane's first leaf (most primary rays of
/// a typical frame never reach one). SoA so that creating it costs a few stores.
struct PacketWoop {
    w8: Option<WoopRay8>,
    have: u32,
    org: [[f32; 3]; PACKET_LANES],
    s: [[f32; 3]; PACKET_LANES],
    k: [[u8; 3]; PACKET_LANES],
}

/// Lanes from which on a leaf is tested with the 8-lane kernel.
const WOOP8_LANES: u32 = 4;

impl PacketWoop {
    #[inline(always)]
    fn new(rays: &RayPacket, active: u32) -> Self {
        PacketWoop {
            w8: WoopRay8::new(rays, active),
            have: 0,
            org: [[0.0; 3]; PACKET_LANES],
            s: [[0.0; 3]; PACKET_LANES],
            k: [[0; 3]; PACKET_LANES],
        }
    }
    #[inline(always)]
    fn lane(&mut self, rays: &RayPacket, l: usize) -> WoopRay {
        if self.have & (1 << l) == 0 {
            self.have |= 1 << l;
            let w = WoopRay::new(
                Vec3::new(rays.origin[0][l], rays.origin[1][l], rays.origin[2][l]),
                Vec3::new(rays.dir[0][l], rays.dir[1][l], rays.dir[2][l]),
            );
            self.org[l] = w.org;
            self.s[l] = w.s;
            self.k[l] = w.k;
            return w;
        }
        WoopRay {
            org: self.org[l],
            s: self.s[l],
            k: self.k[l],
        }
    }
}

/// Most 4-triangle blocks in one leaf (2 and 4 were measured: less memory, but
/// slower packets, see RESULTS-feny.md).
const MAX_LEAF_BLOCKS: usize = 1;
/// Leaf reference: `LEAF_BIT | (blocks - 1) << BLOCK_COUNT_SHIFT | first block`.
const BLOCK_COUNT_SHIFT: u32 = 27;

/// `(first block, block count)` of a leaf reference.
#[inline(always)]
fn leaf_blocks(r: u32) -> (usize, usize) {
    let first = (r & ((1 << BLOCK_COUNT_SHIFT) - 1)) as usize;
    let n = ((r & !LEAF_BIT) >> BLOCK_COUNT_SHIFT) as usize + 1;
    (first, n)
}

/// Keeps the smaller `(t, prim)` (smaller index on equal `t`).
#[inline(always)]
fn accept(best: &mut Closest, t: f32, prim: u32, v: f32, w: f32, det: f32) {
    let better = if best.prim == u32::MAX {
        t < best.t
    } else {
        t < best.t || (t == best.t && prim < best.prim)
    };
    if better {
        *best = Closest {
            t,
            prim,
            u: v / det,
            v: w / det,
        };
    }
}

/// Closest-hit test of a leaf block for the packet lanes `lanes`.
#[inline(always)]
fn leaf_closest_packet<I: Isa>(
    b: &TriBlock,
    pw: &mut PacketWoop,
    rays: &RayPacket,
    lanes: u32,
    best: &mut [Closest; PACKET_LANES],
    cull: &mut [f32; PACKET_LANES],
) {
    match pw.w8 {
        Some(ref w8) if lanes.count_ones() >= WOOP8_LANES => {
            let rel = w8.relative(b);
            let best_t = f32x8::from(std::array::from_fn::<f32, PACKET_LANES, _>(|l| best[l].t));
            let tmin = f32x8::from(rays.t_min);
            for j in 0..4 {
                let prim = b.prim[j];
                if prim == u32::MAX {
                    break;
                }
                let (ok, t, v, w, det) = I::woop8(w8, &rel, j);
                if ok == 0 {
                    continue;
                }
                let mut m = ok & lanes & (t.simd_gt(tmin) & t.simd_le(best_t)).to_bitmask();
                if m == 0 {
                    continue;
                }
                let (ta, va, wa, da) = (t.to_array(), v.to_array(), w.to_array(), det.to_array());
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    accept(&mut best[l], ta[l], prim, va[l], wa[l], da[l]);
                }
            }
            let mut m = lanes;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                cull[l] = cull_of(best[l].t);
            }
        }
        _ => {
            let mut m = lanes;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                cull[l] = leaf_closest(b, &pw.lane(rays, l), rays.t_min[l], &mut best[l]);
            }
        }
    }
}

/// Any-hit test of a leaf block for the packet lanes `lanes`; returns the lanes hit.
#[inline(always)]
fn leaf_any_packet<I: Isa>(b: &TriBlock, pw: &mut PacketWoop, rays: &RayPacket, lanes: u32) -> u32 {
    let mut hit = 0;
    match pw.w8 {
        Some(ref w8) if lanes.count_ones() >= WOOP8_LANES => {
            let rel = w8.relative(b);
            let tmin = f32x8::from(rays.t_min);
            let tmax = f32x8::from(rays.t_max);
            for j in 0..4 {
                if b.prim[j] == u32::MAX {
                    break;
                }
                let (ok, t, _, _, _) = I::woop8(w8, &rel, j);
                hit |= ok & lanes & (t.simd_gt(tmin) & t.simd_lt(tmax)).to_bitmask();
                if hit == lanes {
                    break;
                }
            }
        }
        _ => {
            let mut m = lanes;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                if leaf_any(b, &pw.lane(rays, l), rays.t_min[l], rays.t_max[l]) {
                    hit |= 1 << l;
                }
            }
        }
    }
    hit
}

impl TriangleBvh {
    /// Builds the BVH (binned SAH, parallel with rayon). Triangles that fail
    /// [`is_valid_triangle`] (zero area in f32, non-finite vertices) are left out and
    /// can never be hit. An empty slice gives a BVH that nothing hits.
    pub fn build(triangles: &[[Vec3; 3]]) -> TriangleBvh {
        let t0 = Instant::now();
        let (mut prims, mut ids): (Vec<PrimRef>, Vec<u32>) = triangles
            .par_iter()
            .enumerate()
            .with_min_len(4096)
            .filter_map(|(i, t)| {
                is_valid_triangle(t[0], t[1], t[2]).then(|| {
                    let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
                    (PrimRef::new(lo.to_array(), hi.to_array()), i as u32)
                })
            })
            .unzip();
        let params = Params {
            max_leaf: 4 * MAX_LEAF_BLOCKS,
            block: 4,
            trav_cost: 1.0,
            isect_cost: 1.0,
        };
        let bin = build_binary(&mut prims, &mut ids, &params);
        // collapse first, recording each block's primitive range; the blocks (random
        // reads of the input triangles) are then filled in parallel
        let mut ranges: Vec<(u32, u32)> = Vec::with_capacity(prims.len() / 3 + 1);
        let (nodes, root) = collapse(&bin, |start, count| {
            let first = ranges.len() as u32;
            let mut s = start;
            while s < start + count {
                let n = (start + count - s).min(4);
                ranges.push((s, n));
                s += n;
            }
            let nb = count.div_ceil(4);
            LEAF_BIT | ((nb - 1) << BLOCK_COUNT_SHIFT) | first
        });
        let blocks: Vec<TriBlock> = ranges
            .par_iter()
            .with_min_len(1024)
            .map(|&(s, n)| {
                let mut tmp = [([Vec3::ZERO; 3], 0u32); 4];
                for (k, &id) in ids[s as usize..(s + n) as usize].iter().enumerate() {
                    tmp[k] = (triangles[id as usize], id);
                }
                TriBlock::new(&tmp[..n as usize])
            })
            .collect();
        let bounds = if root == EMPTY {
            Aabb::empty()
        } else {
            nodes[root as usize].bounds()
        };
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        let (max_depth, sah_cost, leaves) = tree_stats(&nodes, root, |r| leaf_blocks(r).1 as f64);
        let bytes = nodes.len() * std::mem::size_of::<Node>()
            + blocks.len() * std::mem::size_of::<TriBlock>();
        let used: usize = blocks
            .iter()
            .map(|b| b.prim.iter().filter(|&&p| p != u32::MAX).count())
            .sum();
        let stats = BvhStats {
            primitives: triangles.len(),
            primitives_in_tree: prims.len(),
            nodes: nodes.len(),
            leaves,
            leaf_blocks: blocks.len(),
            leaf_fill: if blocks.is_empty() {
                0.0
            } else {
                used as f64 / blocks.len() as f64
            },
            max_depth,
            sah_cost,
            bytes,
            bytes_per_triangle: bytes as f64 / triangles.len().max(1) as f64,
            build_ms,
        };
        TriangleBvh {
            nodes,
            blocks,
            root,
            bounds,
            tri_count: triangles.len(),
            stats,
            kernel: Kernel::detected(),
        }
    }

    /// The kernels the queries run on ([`Kernel::detected`] after the build).
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Runs the queries on `kernel` (every kernel gives bit-identical results). Returns
    /// `false` and keeps the current one when this CPU cannot run `kernel`.
    pub fn set_kernel(&mut self, kernel: Kernel) -> bool {
        let ok = kernel.is_supported();
        if ok {
            self.kernel = kernel;
        }
        ok
    }

    /// Bounds of the triangles in the tree.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Number of triangles given to the build (including degenerate ones).
    pub fn triangle_count(&self) -> usize {
        self.tri_count
    }

    /// Build statistics.
    pub fn stats(&self) -> BvhStats {
        self.stats
    }

    /// The blocks of leaf `r`.
    #[inline(always)]
    fn leaf(&self, r: u32) -> &[TriBlock] {
        let (first, n) = leaf_blocks(r);
        self.blocks.get(first..first + n).unwrap_or(&[])
    }

    #[inline(always)]
    fn intersect_with<I: Isa>(&self, ray: &Ray) -> Option<Hit> {
        let nr = NodeRay::new(ray.origin, ray.dir, ray.t_min);
        let mut wr = None;
        let mut best = Closest::new(ray.t_max);
        let mut cull = cull_of(ray.t_max);
        traverse_with::<I, true, _>(&self.nodes, self.root, &nr, &mut cull, |r, c| {
            let wr = wr.get_or_insert_with(|| WoopRay::new(ray.origin, ray.dir));
            for b in self.leaf(r) {
                *c = leaf_closest(b, wr, ray.t_min, &mut best);
            }
            false
        });
        best.hit()
    }

    #[inline(always)]
    fn occluded_with<I: Isa>(&self, ray: &Ray) -> bool {
        let nr = NodeRay::new(ray.origin, ray.dir, ray.t_min);
        let mut wr = None;
        let mut cull = cull_of(ray.t_max);
        let mut hit = false;
        traverse_with::<I, false, _>(&self.nodes, self.root, &nr, &mut cull, |r, _| {
            let wr = wr.get_or_insert_with(|| WoopRay::new(ray.origin, ray.dir));
            hit = self
                .leaf(r)
                .iter()
                .any(|b| leaf_any(b, wr, ray.t_min, ray.t_max));
            hit
        });
        hit
    }

    #[inline(always)]
    fn intersect_packet_with<I: Isa>(&self, rays: &RayPacket, hits: &mut HitPacket) {
        let active = rays.active as u32;
        if active == 0 {
            return;
        }
        let mut pw: Option<PacketWoop> = None;
        let mut best: [Closest; PACKET_LANES] =
            std::array::from_fn(|l| Closest::new(rays.t_max[l]));
        let mut cull: [f32; PACKET_LANES] = std::array::from_fn(|l| cull_of(rays.t_max[l]));
        for (group, o) in octant_groups(rays, active) {
            let pr = PacketRays::new(rays, group, o);
            traverse_packet_with::<I, false, _>(
                &self.nodes,
                self.root,
                &pr,
                group,
                &mut cull,
                |r, lanes, cull| {
                    let pw = pw.get_or_insert_with(|| PacketWoop::new(rays, active));
                    for b in self.leaf(r) {
                        leaf_closest_packet::<I>(b, pw, rays, lanes, &mut best, cull);
                    }
                },
            );
        }
        let mut m = active;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            let h = &best[l];
            if h.prim == u32::MAX {
                hits.t[l] = f32::INFINITY;
                hits.prim[l] = u32::MAX;
                hits.u[l] = 0.0;
                hits.v[l] = 0.0;
            } else {
                hits.t[l] = h.t;
                hits.prim[l] = h.prim;
                hits.u[l] = h.u;
                hits.v[l] = h.v;
            }
        }
    }

    #[inline(always)]
    fn occluded_packet_with<I: Isa>(&self, rays: &RayPacket) -> u8 {
        let active = rays.active as u32;
        if active == 0 {
            return 0;
        }
        let mut pw: Option<PacketWoop> = None;
        let mut cull: [f32; PACKET_LANES] = std::array::from_fn(|l| cull_of(rays.t_max[l]));
        let mut result = 0u32;
        for (group, o) in octant_groups(rays, active) {
            let pr = PacketRays::new(rays, group, o);
            traverse_packet_with::<I, false, _>(
                &self.nodes,
                self.root,
                &pr,
                group,
                &mut cull,
                |r, lanes, cull| {
                    let pw = pw.get_or_insert_with(|| PacketWoop::new(rays, active));
                    let mut m = 0;
                    for b in self.leaf(r) {
                        m |= leaf_any_packet::<I>(b, pw, rays, lanes & !m);
                        if m == lanes {
                            break;
                        }
                    }
                    result |= m;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        cull[l] = f32::NEG_INFINITY;
                    }
                },
            );
        }
        result as u8
    }

    /// Closest hit with `t` in `(t_min, t_max)`; among equal `t` the smallest `prim`.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        #[cfg(target_arch = "x86_64")]
        if self.kernel == Kernel::Avx2 {
            // SAFETY: `kernel` is only ever set to a kernel the CPU supports.
            return unsafe { self.intersect_avx2(ray) };
        }
        self.intersect_with::<Sse2>(ray)
    }

    /// True when some triangle is hit with `t` in `(t_min, t_max)`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.kernel == Kernel::Avx2 {
            // SAFETY: as in `intersect`.
            return unsafe { self.occluded_avx2(ray) };
        }
        self.occluded_with::<Sse2>(ray)
    }

    /// Closest hits of the active lanes of `rays` (bit-identical to [`Self::intersect`]
    /// per lane). Inactive lanes of `hits` are left unchanged.
    pub fn intersect_packet(&self, rays: &RayPacket, hits: &mut HitPacket) {
        #[cfg(target_arch = "x86_64")]
        if self.kernel == Kernel::Avx2 {
            // SAFETY: as in `intersect`.
            return unsafe { self.intersect_packet_avx2(rays, hits) };
        }
        self.intersect_packet_with::<Sse2>(rays, hits)
    }

    /// Occlusion of the active lanes: bit `l` set = lane `l` hits something in
    /// `(t_min, t_max)`.
    pub fn occluded_packet(&self, rays: &RayPacket) -> u8 {
        #[cfg(target_arch = "x86_64")]
        if self.kernel == Kernel::Avx2 {
            // SAFETY: as in `intersect`.
            return unsafe { self.occluded_packet_avx2(rays) };
        }
        self.occluded_packet_with::<Sse2>(rays)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn intersect_avx2(&self, ray: &Ray) -> Option<Hit> {
        self.intersect_with::<super::isa::Avx2>(ray)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn occluded_avx2(&self, ray: &Ray) -> bool {
        self.occluded_with::<super::isa::Avx2>(ray)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn intersect_packet_avx2(&self, rays: &RayPacket, hits: &mut HitPacket) {
        self.intersect_packet_with::<super::isa::Avx2>(rays, hits)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn occluded_packet_avx2(&self, rays: &RayPacket) -> u8 {
        self.occluded_packet_with::<super::isa::Avx2>(rays)
    }
}
