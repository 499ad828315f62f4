//! Bottom-level BVH over one triangle mesh.

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use wide::f32x4;

use super::build::{Params, PrimRef, build_wide, prim_refs, with_workers_awake};
use super::isa::{Counting, Isa, Kernel, Vec8, Woop8, dispatch, kernel_accessors};
use super::node::{EMPTY, Frustum, LEAF_BIT, Node, NodeRay, cull_of};
use super::traverse::{
    PacketRays, frustum_with, lane_ray, masked_culls, octant_groups, prefetch_item, prefetch_lines,
    traverse_frustum_with, traverse_packet_with, traverse_with,
};
use super::triangle::{TriBlock, WoopRay, WoopRay4, WoopRay8, is_valid_triangle, woop4};
use super::{Aabb, AcceptAll, BvhStats, Hit, HitFilter, HitPacket, PACKET_LANES, Ray, RayPacket};

/// Bottom-level structure over one triangle mesh: an 8-wide BVH (256-byte nodes) whose
/// leaves are runs of blocks of up to 4 triangles copied in SoA, in tree order (one block,
/// or up to `MAX_LEAF_BLOCKS` where a bottom node of leaves was merged).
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

/// Work done by one query: interior nodes whose child boxes were tested, leaves reached
/// and triangle slots tested (4 per leaf block).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Visits {
    /// Interior nodes tested.
    pub nodes: u64,
    /// Leaves reached.
    pub leaves: u64,
    /// Triangle slots tested.
    pub triangles: u64,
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

/// Tests a leaf block; keeps the smallest `(t, prim)` that `filter` accepts. Returns the
/// new cull distance.
#[inline(always)]
fn leaf_closest<F: HitFilter>(
    b: &TriBlock,
    wr: &WoopRay,
    t_min: f32,
    best: &mut Closest,
    filter: &F,
) -> f32 {
    leaf_closest4(b, &WoopRay4::from(wr), t_min, best, filter)
}

/// [`leaf_closest`] with the ray's constants in the kernel's form (made once per ray).
#[inline(always)]
fn leaf_closest4<F: HitFilter>(
    b: &TriBlock,
    wr: &WoopRay4,
    t_min: f32,
    best: &mut Closest,
    filter: &F,
) -> f32 {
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
                accept(best, ta[l], b.prim[l], va[l], wa[l], da[l], filter);
            }
        }
    }
    cull_of(best.t)
}

/// Any hit in `(t_min, t_max)` in a leaf block that `filter` accepts.
#[inline(always)]
fn leaf_any<F: HitFilter>(b: &TriBlock, wr: &WoopRay, t_min: f32, t_max: f32, filter: &F) -> bool {
    leaf_any4(b, &WoopRay4::from(wr), t_min, t_max, filter)
}

/// [`leaf_any`] with the ray's constants in the kernel's form (made once per ray).
#[inline(always)]
fn leaf_any4<F: HitFilter>(
    b: &TriBlock,
    wr: &WoopRay4,
    t_min: f32,
    t_max: f32,
    filter: &F,
) -> bool {
    let (mask, t, v, w, det) = woop4(wr, b);
    if mask == 0 {
        return false;
    }
    let m = mask & (t.simd_gt(f32x4::splat(t_min)) & t.simd_lt(f32x4::splat(t_max))).to_bitmask();
    if F::ACCEPTS_ALL || m == 0 {
        return m != 0;
    }
    let (va, wa, da) = (v.to_array(), w.to_array(), det.to_array());
    any_accepted(m, |l| {
        filter.accepts(b.prim[l], va[l] / da[l], wa[l] / da[l])
    })
}

/// Whether `accepts(lane)` holds for some lane of the bit mask `m` (in ascending order,
/// stopping at the first).
#[inline(always)]
fn any_accepted(mut m: u32, mut accepts: impl FnMut(usize) -> bool) -> bool {
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        if accepts(l) {
            return true;
        }
    }
    false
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
    fn new<I: Isa>(rays: &RayPacket, active: u32) -> Self {
        PacketWoop {
            w8: WoopRay8::new::<I::V8>(rays, active),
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

/// The value in `o`, made by `make` on first use. Unlike `Option::get_or_insert_with`, never
/// left out of line (which would compile `make` for the baseline target inside the AVX2
/// queries).
#[inline(always)]
fn get_or_make<T>(o: &mut Option<T>, make: impl FnOnce() -> T) -> &mut T {
    match o {
        Some(v) => v,
        None => o.insert(make()),
    }
}

/// Most 4-triangle blocks in one leaf. The SAH makes leaves of one block (leaves of 2 and 4
/// were measured: less memory, but slower packets, see `docs/benchmarks.md`); only a bottom
/// node of leaves merged into one ([`Params::merge_leaves`]) has more.
const MAX_LEAF_BLOCKS: usize = 8;
/// Leaf reference: `LEAF_BIT | (blocks - 1) << BLOCK_COUNT_SHIFT | first block`.
const BLOCK_COUNT_SHIFT: u32 = 27;

/// `(first block, block count)` of a leaf reference.
#[inline(always)]
fn leaf_blocks(r: u32) -> (usize, usize) {
    let first = (r & ((1 << BLOCK_COUNT_SHIFT) - 1)) as usize;
    (first, ((r & !LEAF_BIT) >> BLOCK_COUNT_SHIFT) as usize + 1)
}

/// Keeps the smaller `(t, prim)` (smaller index on equal `t`) if `filter` accepts it
/// (returns whether it did).
/// The filter sees only candidates that would win, so the result is the closest
/// accepted hit whatever the order candidates come in.
#[inline(always)]
fn accept<F: HitFilter>(
    best: &mut Closest,
    t: f32,
    prim: u32,
    v: f32,
    w: f32,
    det: f32,
    filter: &F,
) -> bool {
    let better = if best.prim == u32::MAX {
        t < best.t
    } else {
        t < best.t || (t == best.t && prim < best.prim)
    };
    if better {
        let (u, v) = (v / det, w / det);
        if filter.accepts(prim, u, v) {
            *best = Closest { t, prim, u, v };
            return true;
        }
    }
    false
}

/// Closest-hit state of a packet's 8 lanes, SoA: the 8-lane leaf test reads and writes
/// each field with one vector load and store (lane by lane stores followed by a vector
/// load make the load wait for them).
struct PacketBest {
    t: [f32; PACKET_LANES],
    /// `f32::from_bits(prim)`, so that the lanes move with the f32 selects
    /// (`u32::MAX` = no hit yet).
    prim: [f32; PACKET_LANES],
    /// The barycentrics times `det`: the 8-lane test keeps its hits' undivided edge
    /// functions and the divisions wait for the lanes' final hits (same operands, same bits).
    u: [f32; PACKET_LANES],
    v: [f32; PACKET_LANES],
    /// The divisor of `u` and `v` (1 for a lane set by [`PacketBest::set_lane`]).
    det: [f32; PACKET_LANES],
    /// Lanes with a hit (`prim != u32::MAX`).
    hit: u32,
}

impl PacketBest {
    #[inline(always)]
    fn new(rays: &RayPacket) -> Self {
        PacketBest {
            t: rays.t_max,
            prim: [f32::from_bits(u32::MAX); PACKET_LANES],
            u: [0.0; PACKET_LANES],
            v: [0.0; PACKET_LANES],
            det: [1.0; PACKET_LANES],
            hit: 0,
        }
    }
    /// Lane `l`'s best hit as [`accept`] reads it: `t` and `prim` only (`u` and `v` 0, so
    /// that no division is made for a lane whose hit does not change).
    #[inline(always)]
    fn lane_key(&self, l: usize) -> Closest {
        Closest {
            t: self.t[l],
            prim: self.prim[l].to_bits(),
            u: 0.0,
            v: 0.0,
        }
    }
    /// Lane `l`'s best hit, its barycentrics divided.
    #[inline(always)]
    fn lane(&self, l: usize) -> Closest {
        Closest {
            t: self.t[l],
            prim: self.prim[l].to_bits(),
            u: self.u[l] / self.det[l],
            v: self.v[l] / self.det[l],
        }
    }
    #[inline(always)]
    fn set_lane(&mut self, l: usize, c: &Closest) {
        self.t[l] = c.t;
        self.prim[l] = f32::from_bits(c.prim);
        self.u[l] = c.u;
        self.v[l] = c.v;
        self.det[l] = 1.0;
        if c.prim != u32::MAX {
            self.hit |= 1 << l;
        }
    }
}

/// `a` with the lanes of `bits` from `new` (one vector load and store).
#[inline(always)]
fn set_lanes<V: Vec8>(a: &mut [f32; PACKET_LANES], new: V, bits: u32) {
    *a = new.select(V::load(a), bits).store();
}

/// Runs `slot(j, woop8 of slot j)` over the slots of a block (given by `rel`) among `slots`
/// that some lane hits, in order, until it returns `true`: with [`Isa::PAIRED_WOOP8`] two
/// slots per [`Isa::woop8_pair`] where both are asked for (one 16-lane test with AVX-512; a
/// pair that no lane hits is skipped whole), else one [`Isa::woop8`] per slot. An unused slot
/// (prim `u32::MAX`) has NaN vertices and is never hit: it is not tested apart (a test of
/// `prim` per slot, before: 10 % more simulated mispredictions per Sponza packet, callgrind).
#[inline(always)]
fn woop8_slots<I: Isa, S: FnMut(usize, Woop8<I::V8>) -> bool>(
    w8: &WoopRay8,
    rel: &[f32x4; 9],
    slots: u32,
    mut slot: S,
) {
    if I::PAIRED_WOOP8 {
        for p in 0..2 {
            let asked = (slots >> (2 * p)) & 3;
            if asked != 3 {
                // one slot of the pair or none: the 8-lane test alone
                if asked != 0 {
                    let j = 2 * p + (asked >> 1) as usize;
                    let r = I::woop8(w8, rel, j);
                    if r.0 != 0 && slot(j, r) {
                        return;
                    }
                }
                continue;
            }
            let (ok2, pair) = I::woop8_pair(w8, rel, p);
            if ok2 == 0 {
                continue;
            }
            for (h, &(t, v, w, det)) in pair.iter().enumerate() {
                let ok = (ok2 >> (8 * h)) & 0xff;
                if ok != 0 && slot(2 * p + h, (ok, t, v, w, det)) {
                    return;
                }
            }
        }
    } else {
        for j in 0..4 {
            if slots & (1 << j) == 0 {
                continue;
            }
            let r = I::woop8(w8, rel, j);
            if r.0 != 0 && slot(j, r) {
                return;
            }
        }
    }
}

/// The slots of block `b` whose triangle's box the packet's frustum reaches within the
/// culling distances of `lanes` (all four without a frustum).
#[inline(always)]
fn slots_hit<I: Isa>(
    b: &TriBlock,
    frustum: Option<&Frustum>,
    cull: &[f32; PACKET_LANES],
    lanes: u32,
) -> u32 {
    let Some(fr) = frustum else {
        return 0xf;
    };
    let (lo, hi) = b.boxes();
    fr.hit_boxes4(&lo, &hi, masked_culls::<I>(cull, lanes).1)
}

/// Closest-hit test of a leaf block for the packet lanes `lanes`; returns how many of its
/// slots got the triangle test (for [`TriangleBvh::visits_packet`]; unused where inlined).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn leaf_closest_packet<I: Isa, F: HitFilter>(
    b: &TriBlock,
    pw: &mut PacketWoop,
    rays: &RayPacket,
    lanes: u32,
    best: &mut PacketBest,
    cull: &mut [f32; PACKET_LANES],
    frustum: Option<&Frustum>,
    filter: &F,
) -> u32 {
    match pw.w8 {
        Some(ref w8) if lanes.count_ones() >= WOOP8_LANES => {
            let slots = slots_hit::<I>(b, frustum, cull, lanes);
            if slots == 0 {
                return 0;
            }
            let rel = w8.relative(b);
            let tmin = I::V8::load(&rays.t_min);
            let mut changed = 0u32;
            woop8_slots::<I, _>(
                w8,
                &rel,
                slots,
                #[inline(always)]
                |j, (ok, t, v, w, det)| {
                    let prim = b.prim[j];
                    let bt = I::V8::load(&best.t);
                    let m = ok & lanes & t.gt(tmin) & bt.ge(t);
                    if m == 0 {
                        return false;
                    }
                    if F::ACCEPTS_ALL {
                        // `accept` on all lanes at once: a smaller `t`, or on equal `t` (rare,
                        // lane by lane) a smaller prim than an earlier hit's
                        let mut better = m & t.lt(bt);
                        let mut tie = m & !better & best.hit;
                        while tie != 0 {
                            let l = tie.trailing_zeros() as usize;
                            tie &= tie - 1;
                            if prim < best.prim[l].to_bits() {
                                better |= 1 << l;
                            }
                        }
                        if better == 0 {
                            return false;
                        }
                        // the divisions of `accept` wait for the final hits
                        set_lanes(&mut best.t, t, better);
                        set_lanes(&mut best.prim, I::V8::splat(f32::from_bits(prim)), better);
                        set_lanes(&mut best.u, v, better);
                        set_lanes(&mut best.v, w, better);
                        set_lanes(&mut best.det, det, better);
                        best.hit |= better;
                        changed |= better;
                    } else {
                        let (ta, va, wa, da) = (t.store(), v.store(), w.store(), det.store());
                        let mut m = m;
                        while m != 0 {
                            let l = m.trailing_zeros() as usize;
                            m &= m - 1;
                            let mut c = best.lane_key(l);
                            if accept(&mut c, ta[l], prim, va[l], wa[l], da[l], filter) {
                                best.set_lane(l, &c);
                                changed |= 1 << l;
                            }
                        }
                    }
                    false
                },
            );
            // the other lanes keep `cull[l] == cull_of(best.t[l])`; `cull_of` 8 at once
            if changed != 0 {
                set_lanes(cull, I::V8::load(&best.t).cull_of(), changed);
            }
            slots.count_ones()
        }
        _ => {
            let mut m = lanes;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                let before = best.lane_key(l);
                let mut c = before;
                cull[l] = leaf_closest(b, &pw.lane(rays, l), rays.t_min[l], &mut c, filter);
                // `accept` replaces the whole hit or nothing
                if (c.t.to_bits(), c.prim) != (before.t.to_bits(), before.prim) {
                    best.set_lane(l, &c);
                }
            }
            4
        }
    }
}

/// Any-hit test of a leaf block for the packet lanes `lanes`; returns the lanes hit by a
/// triangle that `filter` accepts.
#[inline(always)]
fn leaf_any_packet<I: Isa, F: HitFilter>(
    b: &TriBlock,
    pw: &mut PacketWoop,
    rays: &RayPacket,
    lanes: u32,
    filter: &F,
) -> u32 {
    let mut hit = 0;
    match pw.w8 {
        Some(ref w8) if lanes.count_ones() >= WOOP8_LANES => {
            let rel = w8.relative(b);
            let tmin = I::V8::load(&rays.t_min);
            let tmax = I::V8::load(&rays.t_max);
            woop8_slots::<I, _>(
                w8,
                &rel,
                0xf,
                #[inline(always)]
                |j, (ok, t, v, w, det)| {
                    let prim = b.prim[j];
                    let found = ok & lanes & !hit & t.gt(tmin) & t.lt(tmax);
                    if F::ACCEPTS_ALL {
                        hit |= found;
                    } else if found != 0 {
                        let (va, wa, da) = (v.store(), w.store(), det.store());
                        let mut m = found;
                        while m != 0 {
                            let l = m.trailing_zeros() as usize;
                            m &= m - 1;
                            if filter.accepts(prim, va[l] / da[l], wa[l] / da[l]) {
                                hit |= 1 << l;
                            }
                        }
                    }
                    hit == lanes
                },
            );
        }
        _ => {
            let mut m = lanes;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                if leaf_any(b, &pw.lane(rays, l), rays.t_min[l], rays.t_max[l], filter) {
                    hit |= 1 << l;
                }
            }
        }
    }
    hit
}

/// Leaf blocks per task of the block fill.
const BLOCK_CHUNK: usize = 1024;
/// How many blocks ahead the block fill fetches the input triangles (random reads).
const PREFETCH_BLOCKS: usize = 8;

impl TriangleBvh {
    /// Builds the BVH (binned SAH, parallel with rayon). Triangles that fail
    /// [`is_valid_triangle`] (zero area in f32, non-finite vertices) are left out and
    /// can never be hit. An empty slice gives a BVH that nothing hits.
    pub fn build(triangles: &[[Vec3; 3]]) -> TriangleBvh {
        with_workers_awake(|| Self::build_awake(triangles))
    }

    /// [`TriangleBvh::build`], run with the pool's workers kept awake.
    fn build_awake(triangles: &[[Vec3; 3]]) -> TriangleBvh {
        let t0 = Instant::now();
        let (mut prims, mut ids) = prim_refs(triangles.len(), |i| {
            let t = &triangles[i];
            is_valid_triangle(t[0], t[1], t[2]).then(|| {
                let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
                PrimRef::new(lo.to_array(), hi.to_array())
            })
        });
        let params = Params {
            merge_leaves: 4 * MAX_LEAF_BLOCKS,
            // 1 merged too little (dragon); 4 and more cost the random soup's packets 4-25 %
            merge_cost: 2.0,
            ..Params::sah(4, 4)
        };
        // build, recording each block's primitive range; the blocks (random reads of the
        // input triangles) are then filled in parallel
        let mut ranges: Vec<(u32, u32)> = Vec::with_capacity(prims.len() / 3 + 1);
        let (nodes, root, tree) = build_wide(&mut prims, &mut ids, &params, |start, leaf_ids| {
            let count = leaf_ids.len() as u32;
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
        let mut blocks: Vec<TriBlock> = Vec::with_capacity(ranges.len());
        blocks.spare_capacity_mut()[..ranges.len()]
            .par_chunks_mut(BLOCK_CHUNK)
            .zip(ranges.par_chunks(BLOCK_CHUNK))
            .for_each(|(out, rs)| {
                for (j, (o, &(s, n))) in out.iter_mut().zip(rs).enumerate() {
                    // the triangles of a block some blocks ahead are fetched meanwhile
                    if let Some(&(s, n)) = rs.get(j + PREFETCH_BLOCKS) {
                        for &id in &ids[s as usize..(s + n) as usize] {
                            prefetch_lines(&triangles[id as usize]);
                        }
                    }
                    let mut tmp = [([Vec3::ZERO; 3], 0u32); 4];
                    for (k, &id) in ids[s as usize..(s + n) as usize].iter().enumerate() {
                        tmp[k] = (triangles[id as usize], id);
                    }
                    o.write(TriBlock::new(&tmp[..n as usize]));
                }
            });
        // SAFETY: the chunks cover the first `ranges.len()` entries, each written once
        unsafe { blocks.set_len(ranges.len()) };
        let bounds = if root == EMPTY {
            Aabb::empty()
        } else {
            nodes[root as usize].bounds()
        };
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        let bytes = nodes.len() * std::mem::size_of::<Node>()
            + blocks.len() * std::mem::size_of::<TriBlock>();
        // every primitive in the tree fills one slot of one block
        let used = prims.len();
        let stats = BvhStats {
            primitives: triangles.len(),
            primitives_in_tree: prims.len(),
            nodes: nodes.len(),
            leaves: tree.leaves,
            leaf_blocks: blocks.len(),
            leaf_fill: if blocks.is_empty() {
                0.0
            } else {
                used as f64 / blocks.len() as f64
            },
            max_depth: tree.max_depth,
            sah_cost: tree.sah,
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

    kernel_accessors!();

    /// Whether `other` holds bit for bit the same tree: root, nodes and leaf blocks (for
    /// determinism checks; the build statistics are not compared).
    pub fn same_tree(&self, other: &TriangleBvh) -> bool {
        let block_bits = |b: &TriBlock| (b.v.map(|v| v.to_array().map(f32::to_bits)), b.prim);
        self.root == other.root
            && self.nodes.len() == other.nodes.len()
            && self.blocks.len() == other.blocks.len()
            && self
                .nodes
                .iter()
                .zip(&other.nodes)
                .all(|(a, b)| a.same_bits(b))
            && (self.blocks.iter().zip(&other.blocks)).all(|(a, b)| block_bits(a) == block_bits(b))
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

    /// Hints the cache to load the (first) block of leaf `r`.
    #[inline(always)]
    fn prefetch_leaf(&self, r: u32) {
        prefetch_item(&self.blocks, leaf_blocks(r).0);
    }

    #[inline(always)]
    fn intersect_with<I: Isa, F: HitFilter>(&self, ray: &Ray, filter: &F) -> Option<Hit> {
        let nr = NodeRay::new(ray.origin, ray.dir, ray.t_min);
        let mut wr = None;
        let mut best = Closest::new(ray.t_max);
        let mut cull = cull_of(ray.t_max);
        traverse_with::<I, true, _>(
            &self.nodes,
            self.root,
            &nr,
            &mut cull,
            #[inline(always)]
            |r, c| {
                let wr = get_or_make(&mut wr, || WoopRay4::new(ray.origin, ray.dir));
                for b in self.leaf(r) {
                    *c = leaf_closest4(b, wr, ray.t_min, &mut best, filter);
                }
                false
            },
        );
        best.hit()
    }

    #[inline(always)]
    fn occluded_with<I: Isa, F: HitFilter>(&self, ray: &Ray, filter: &F) -> bool {
        let nr = NodeRay::new(ray.origin, ray.dir, ray.t_min);
        let mut wr = None;
        let mut cull = cull_of(ray.t_max);
        let mut hit = false;
        traverse_with::<I, false, _>(
            &self.nodes,
            self.root,
            &nr,
            &mut cull,
            #[inline(always)]
            |r, _| {
                let wr = get_or_make(&mut wr, || WoopRay4::new(ray.origin, ray.dir));
                // a plain loop: `Iterator::any` stayed a separate (baseline) function
                for b in self.leaf(r) {
                    if leaf_any4(b, wr, ray.t_min, ray.t_max, filter) {
                        hit = true;
                        break;
                    }
                }
                hit
            },
        );
        hit
    }

    #[inline(always)]
    fn intersect_packet_with<I: Isa, F: HitFilter>(
        &self,
        rays: &RayPacket,
        hits: &mut HitPacket,
        filter: &F,
    ) {
        let active = rays.active as u32;
        if active == 0 {
            return;
        }
        let mut pw: Option<PacketWoop> = None;
        let mut best = PacketBest::new(rays);
        let mut cull: [f32; PACKET_LANES] = std::array::from_fn(|l| cull_of(rays.t_max[l]));
        for (group, o) in octant_groups::<I>(rays, active) {
            let frustum = frustum_with::<I>(rays, group, o);
            // the frustum alone: the leaves' triangle test decides which lanes hit (a per-lane
            // box test of leaf children measured slower); a leaf tests its triangles' boxes
            // against the frustum first (most of a leaf's triangles are missed by the whole
            // packet: Sponza's packets skip 74 % of their triangle tests)
            traverse_frustum_with::<I, false, _, _, _>(
                &self.nodes,
                self.root,
                frustum.as_ref(),
                None,
                &|l| lane_ray(rays, l),
                &|r| self.prefetch_leaf(r),
                group,
                &mut cull,
                #[inline(always)]
                |r, lanes, cull| {
                    let pw = get_or_make(
                        &mut pw,
                        #[inline(always)]
                        || PacketWoop::new::<I>(rays, active),
                    );
                    for b in self.leaf(r) {
                        leaf_closest_packet::<I, F>(
                            b,
                            pw,
                            rays,
                            lanes,
                            &mut best,
                            cull,
                            frustum.as_ref(),
                            filter,
                        );
                    }
                },
            );
        }
        // selects, not branches (whether a lane hit is data, often mispredicted); one pass
        // over all lanes when all are active (camera packets)
        if active == (1 << PACKET_LANES) - 1 {
            // a lane without a hit has prim `u32::MAX` and `u`, `v` still 0
            hits.t = I::V8::load(&best.t)
                .select(I::V8::splat(f32::INFINITY), best.hit)
                .store();
            hits.prim = best.prim.map(f32::to_bits);
            let det = I::V8::load(&best.det);
            hits.u = (I::V8::load(&best.u) / det).store();
            hits.v = (I::V8::load(&best.v) / det).store();
        } else {
            let mut store = |l: usize| {
                let h = best.lane(l);
                let hit = h.prim != u32::MAX;
                hits.t[l] = if hit { h.t } else { f32::INFINITY };
                hits.prim[l] = h.prim;
                hits.u[l] = if hit { h.u } else { 0.0 };
                hits.v[l] = if hit { h.v } else { 0.0 };
            };
            let mut m = active;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                store(l);
            }
        }
    }

    #[inline(always)]
    fn occluded_packet_with<I: Isa, F: HitFilter>(&self, rays: &RayPacket, filter: &F) -> u8 {
        let active = rays.active as u32;
        if active == 0 {
            return 0;
        }
        let mut pw: Option<PacketWoop> = None;
        let mut cull: [f32; PACKET_LANES] = std::array::from_fn(|l| cull_of(rays.t_max[l]));
        let mut result = 0u32;
        for (group, o) in octant_groups::<I>(rays, active) {
            // the frustum alone: the leaves' triangle test decides which lanes hit (a per-lane
            // box test of leaf children measured slower)
            traverse_frustum_with::<I, true, _, _, _>(
                &self.nodes,
                self.root,
                frustum_with::<I>(rays, group, o).as_ref(),
                None,
                &|l| lane_ray(rays, l),
                &|r| self.prefetch_leaf(r),
                group,
                &mut cull,
                #[inline(always)]
                |r, lanes, cull| {
                    let pw = get_or_make(
                        &mut pw,
                        #[inline(always)]
                        || PacketWoop::new::<I>(rays, active),
                    );
                    let mut m = 0;
                    for b in self.leaf(r) {
                        m |= leaf_any_packet::<I, F>(b, pw, rays, lanes & !m, filter);
                        if m == lanes {
                            break;
                        }
                    }
                    result |= m;
                    if m != 0 {
                        // one vector store: the traversal reads `cull` back as a vector
                        // (lane by lane stores would make that load wait for them)
                        *cull = I::V8::splat(f32::NEG_INFINITY)
                            .select(I::V8::load(cull), m)
                            .store();
                    }
                },
            );
        }
        result as u8
    }

    /// Work done by one single-ray query (a diagnostic; same traversal as [`Self::intersect`]
    /// for `any_hit = false`, as [`Self::occluded`] for `true`).
    pub fn visits(&self, ray: &Ray, any_hit: bool) -> Visits {
        let nr = NodeRay::new(ray.origin, ray.dir, ray.t_min);
        let wr = WoopRay::new(ray.origin, ray.dir);
        let mut cull = cull_of(ray.t_max);
        let mut v = Visits::default();
        Counting::take();
        if any_hit {
            traverse_with::<Counting, false, _>(&self.nodes, self.root, &nr, &mut cull, |r, _| {
                v.leaves += 1;
                let blocks = self.leaf(r);
                v.triangles += blocks.len() as u64 * 4;
                blocks
                    .iter()
                    .any(|b| leaf_any(b, &wr, ray.t_min, ray.t_max, &AcceptAll))
            });
        } else {
            let mut best = Closest::new(ray.t_max);
            traverse_with::<Counting, true, _>(&self.nodes, self.root, &nr, &mut cull, |r, c| {
                v.leaves += 1;
                for b in self.leaf(r) {
                    v.triangles += 4;
                    *c = leaf_closest(b, &wr, ray.t_min, &mut best, &AcceptAll);
                }
                false
            });
        }
        v.nodes = Counting::take();
        v
    }

    /// Work done by one packet query (a diagnostic; same traversal as
    /// [`Self::intersect_packet`] for `any_hit = false`, as [`Self::occluded_packet`] for
    /// `true`): node tests, leaf tests, and lanes times triangles tested in them.
    pub fn visits_packet(&self, rays: &RayPacket, any_hit: bool) -> Visits {
        let active = rays.active as u32;
        let mut v = Visits::default();
        Counting::take();
        let mut cull: [f32; PACKET_LANES] = std::array::from_fn(|l| cull_of(rays.t_max[l]));
        let mut pw: Option<PacketWoop> = None;
        let mut best = PacketBest::new(rays);
        for (group, o) in octant_groups::<Counting>(rays, active) {
            let pr = PacketRays::new_with::<Counting>(rays, group, o);
            if any_hit {
                traverse_packet_with::<Counting, false, true, _>(
                    &self.nodes,
                    self.root,
                    &pr,
                    group,
                    &mut cull,
                    |r, lanes, cull| {
                        let pw = get_or_make(&mut pw, || PacketWoop::new::<Counting>(rays, active));
                        v.leaves += 1;
                        let mut m = 0;
                        for b in self.leaf(r) {
                            v.triangles += 4 * u64::from((lanes & !m).count_ones());
                            m |= leaf_any_packet::<Counting, AcceptAll>(
                                b,
                                pw,
                                rays,
                                lanes & !m,
                                &AcceptAll,
                            );
                            if m == lanes {
                                break;
                            }
                        }
                        while m != 0 {
                            let l = m.trailing_zeros() as usize;
                            m &= m - 1;
                            cull[l] = f32::NEG_INFINITY;
                        }
                    },
                );
            } else {
                traverse_packet_with::<Counting, false, false, _>(
                    &self.nodes,
                    self.root,
                    &pr,
                    group,
                    &mut cull,
                    |r, lanes, cull| {
                        let pw = get_or_make(&mut pw, || PacketWoop::new::<Counting>(rays, active));
                        v.leaves += 1;
                        for b in self.leaf(r) {
                            let slots = leaf_closest_packet::<Counting, AcceptAll>(
                                b,
                                pw,
                                rays,
                                lanes,
                                &mut best,
                                cull,
                                pr.frustum.as_ref(),
                                &AcceptAll,
                            );
                            v.triangles += u64::from(slots * lanes.count_ones());
                        }
                    },
                );
            }
        }
        v.nodes = Counting::take();
        v
    }

    /// Closest hit with `t` in `(t_min, t_max)`; among equal `t` the smallest `prim`.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.intersect_filtered(ray, AcceptAll)
    }

    /// True when some triangle is hit with `t` in `(t_min, t_max)`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluded_filtered(ray, AcceptAll)
    }

    /// Closest hits of the active lanes of `rays` (bit-identical to [`Self::intersect`]
    /// per lane). Inactive lanes of `hits` are left unchanged.
    pub fn intersect_packet(&self, rays: &RayPacket, hits: &mut HitPacket) {
        self.intersect_packet_filtered(rays, hits, AcceptAll)
    }

    /// Occlusion of the active lanes: bit `l` set = lane `l` hits something in
    /// `(t_min, t_max)`.
    pub fn occluded_packet(&self, rays: &RayPacket) -> u8 {
        self.occluded_packet_filtered(rays, AcceptAll)
    }

    /// [`Self::intersect`] counting only the triangle hits that `filter` accepts: the
    /// closest hit among them (e.g. an alpha cutout rejects the transparent texels).
    /// The filter is called with `(prim, u, v)` of candidates only (it need not be called
    /// for every triangle the ray crosses); it must be a pure function of its arguments
    /// for the result to be deterministic.
    pub fn intersect_filtered<F: HitFilter>(&self, ray: &Ray, filter: F) -> Option<Hit> {
        dispatch!(self.kernel, I => self.intersect_with::<I, F>(ray, &filter))
    }

    /// [`Self::occluded`] counting only the triangle hits that `filter` accepts.
    pub fn occluded_filtered<F: HitFilter>(&self, ray: &Ray, filter: F) -> bool {
        dispatch!(self.kernel, I => self.occluded_with::<I, F>(ray, &filter))
    }

    /// [`Self::intersect_packet`] counting only the triangle hits that `filter` accepts
    /// (bit-identical to [`Self::intersect_filtered`] per lane).
    pub fn intersect_packet_filtered<F: HitFilter>(
        &self,
        rays: &RayPacket,
        hits: &mut HitPacket,
        filter: F,
    ) {
        dispatch!(self.kernel, I => self.intersect_packet_with::<I, F>(rays, hits, &filter))
    }

    /// [`Self::occluded_packet`] counting only the triangle hits that `filter` accepts.
    pub fn occluded_packet_filtered<F: HitFilter>(&self, rays: &RayPacket, filter: F) -> u8 {
        dispatch!(self.kernel, I => self.occluded_packet_with::<I, F>(rays, &filter))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::isa::Sse2;
    use crate::accel::triangle::intersect_triangle;

    /// A small deterministic generator (xorshift), uniform in `[-1, 1)`.
    struct XorShift(u64);
    impl XorShift {
        fn next(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        }
        fn vec(&mut self) -> Vec3 {
            Vec3::new(self.next(), self.next(), self.next())
        }
    }

    #[test]
    fn the_triangle_box_test_keeps_every_slot_a_lane_hits_and_drops_others() {
        let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
        let (mut kept, mut dropped, mut hits) = (0u32, 0u32, 0u32);
        for _ in 0..4000 {
            // a 4x2 block of camera rays from one origin (the benchmark's packets)
            let origin = rng.vec() * 10.0;
            let centre = rng.vec().normalize_or(Vec3::Z);
            let u = centre.any_orthonormal_vector();
            let v = centre.cross(u);
            let pixel = 1e-3 * (1.0 + rng.next()).max(0.05);
            let mut rays = RayPacket::default();
            for l in 0..PACKET_LANES {
                let (i, j) = ((l % 4) as f32 - 1.5, (l / 4) as f32 - 0.5);
                let dir = centre + u * (i * pixel) + v * (j * pixel);
                rays.set(l, &Ray::new(origin, dir));
            }
            // four triangles near the block's line of sight, of sizes from a pixel's footprint
            // to far beyond it; some lie in an axis plane (a flat box)
            let tris: Vec<([Vec3; 3], u32)> = (0..4)
                .map(|k| {
                    // up to 8 pixel footprints beside the block's centre
                    let dist = 2.0 + 20.0 * (1.0 + rng.next());
                    let side = (u * rng.next() + v * rng.next()) * (8.0 * pixel * dist);
                    let at = origin + centre * dist + side;
                    let size = 10f32.powf(-3.0 + 2.5 * (1.0 + rng.next()));
                    let mut t = [
                        at + rng.vec() * size,
                        at + rng.vec() * size,
                        at + rng.vec() * size,
                    ];
                    if rng.next() < -0.6 {
                        let a = (k % 3) as usize;
                        for p in &mut t {
                            p[a] = at[a];
                        }
                    }
                    (t, k)
                })
                .collect();
            let block = TriBlock::new(&tris);
            let (lo, hi) = block.boxes();
            for (group, oct) in octant_groups::<Sse2>(&rays, 0xff) {
                let Some(fr) = frustum_with::<Sse2>(&rays, group, oct) else {
                    continue;
                };
                let all = fr.hit_boxes4(&lo, &hi, f32::INFINITY);
                for (j, (t, _)) in tris.iter().enumerate() {
                    let mut m = group;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if let Some((th, ..)) = intersect_triangle(&rays.get(l), t[0], t[1], t[2]) {
                            hits += 1;
                            // kept without a cull, and with the lane's own after this hit
                            assert!(all & (1 << j) != 0, "a hit slot dropped: {t:?}");
                            let culled = fr.hit_boxes4(&lo, &hi, cull_of(th));
                            assert!(culled & (1 << j) != 0, "a hit slot culled: {t:?}");
                        }
                    }
                    if all & (1 << j) != 0 {
                        kept += 1;
                    } else {
                        dropped += 1;
                    }
                }
            }
        }
        // the test must both keep the hit triangles and drop a share of the others
        assert!(hits > 1000, "{hits} lane hits");
        assert!(dropped > kept / 4, "kept {kept}, dropped {dropped}");
    }
}
