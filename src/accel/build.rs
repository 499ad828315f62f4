//! Binned SAH builder (Wald, "On fast Construction of SAH-based Bounding Volume
//! Hierarchies", IRT 2007): centroids binned on all three axes, the split with the
//! lowest surface-area cost kept, leaf cost counted in blocks of `block` primitives
//! (Embree's `sahBlockSize`). Subtrees with many primitives are built in parallel
//! (`rayon`), and binning of large nodes runs on `rayon` chunks. Each `WIDTH`-wide node
//! takes the two children of its binary split and repeatedly opens the child of largest
//! area; the binary tree is never stored. Large subtrees are built by separate tasks into
//! their own node vectors, assembled in depth-first order at the end, so the tree does not
//! depend on the thread count.

use rayon::prelude::*;
use wide::f32x4;

use super::Aabb;
use super::node::{EMPTY, LEAF_BIT, Node, WIDTH};

#[cfg(target_arch = "x86_64")]
mod simd;

/// Most SAH bins per axis (used for large nodes; small nodes use fewer).
const MAX_BINS: usize = 32;
/// Below this many primitives a subtree is built on one thread.
const PAR_SUBTREE: usize = 4096;
/// From this many primitives on, the bounds and binning passes of a node are split over
/// threads (in chunks of `PAR_BINNING / 4`; their results do not depend on the chunks).
const PAR_BINNING: usize = 8192;
/// From this many primitives on, a node is partitioned on threads.
const PAR_PARTITION: usize = 2 * PAR_BINNING;
/// Beyond this binary depth, splits fall back to the object median, which bounds the
/// tree depth by `MAX_SAH_DEPTH + log2(n)` (keeps the traversal stacks fixed-size).
const MAX_SAH_DEPTH: u32 = 40;
/// Traversal stack entries: enough for a tree of depth `MAX_SAH_DEPTH + 32`
/// (`WIDTH - 1` pushes per level + 1).
pub(crate) const STACK_SIZE: usize = (WIDTH - 1) * (MAX_SAH_DEPTH as usize + 32) + 8;

/// Bins per axis for a node of `n` primitives.
#[inline(always)]
fn bins_for(n: usize) -> usize {
    if n >= 1024 {
        32
    } else if n >= 48 {
        16
    } else {
        8
    }
}

/// Bounds of one primitive (`x, y, z, 0`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PrimRef {
    pub lo: f32x4,
    pub hi: f32x4,
}

impl PrimRef {
    /// From corner coordinates. Zeros are made positive (`-0 + 0 = +0`): without `-0`,
    /// minima and maxima never tie between different bits, so the bounds of a set do not
    /// depend on the order it is visited in (the partition grows them in scan order).
    pub fn new(lo: [f32; 3], hi: [f32; 3]) -> Self {
        PrimRef {
            lo: f32x4::from([lo[0], lo[1], lo[2], 0.0]) + f32x4::ZERO,
            hi: f32x4::from([hi[0], hi[1], hi[2], 0.0]) + f32x4::ZERO,
        }
    }
}

/// Primitives per task of [`prim_refs`].
const PRIM_CHUNK: usize = 4096;

/// The references `make(i)` of the primitives `0..n` that have one, and their indices, in
/// ascending order (what a sequential `filter_map` gives): written in place by parallel
/// chunks, then closed up, so that no per-chunk vectors are concatenated.
pub(crate) fn prim_refs(
    n: usize,
    make: impl Fn(usize) -> Option<PrimRef> + Sync,
) -> (Vec<PrimRef>, Vec<u32>) {
    let mut prims: Vec<PrimRef> = Vec::with_capacity(n);
    let mut ids: Vec<u32> = Vec::with_capacity(n);
    // Each chunk writes its primitives with a reference to its own start
    let counts: Vec<usize> = (
        prims.spare_capacity_mut()[..n].par_chunks_mut(PRIM_CHUNK),
        ids.spare_capacity_mut()[..n].par_chunks_mut(PRIM_CHUNK),
    )
        .into_par_iter()
        .enumerate()
        .map(|(c, (pc, ic))| {
            let mut k = 0;
            for i in c * PRIM_CHUNK..c * PRIM_CHUNK + pc.len() {
                if let Some(p) = make(i) {
                    pc[k].write(p);
                    ic[k].write(i as u32);
                    k += 1;
                }
            }
            k
        })
        .collect();
    // Close up the gaps left by primitives without a reference
    let mut len = 0;
    for (c, &k) in counts.iter().enumerate() {
        let from = c * PRIM_CHUNK;
        if from != len {
            prims.spare_capacity_mut().copy_within(from..from + k, len);
            ids.spare_capacity_mut().copy_within(from..from + k, len);
        }
        len += k;
    }
    // SAFETY: the first `len` entries of both vectors were written: chunk `c` wrote its
    // first `counts[c]` entries, and those were moved, in order, to `len` onwards
    unsafe {
        prims.set_len(len);
        ids.set_len(len);
    }
    (prims, ids)
}

/// Cost model and leaf limits.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Params {
    pub max_leaf: usize,
    /// A node (below the root) whose children are all leaves, with at most this many
    /// primitives in all, is made one leaf (0: never) where the SAH, pricing its visit at
    /// `merge_cost` block tests, says the leaf costs no more. The binary SAH splits every
    /// node of more than `max_leaf` primitives, but at the bottom of a wide tree no parent
    /// slot takes those splits, and such a node costs a visit, 256 bytes and a dependent load.
    pub merge_leaves: usize,
    /// A node's visit in block tests, for `merge_leaves`.
    pub merge_cost: f64,
    /// Leaf cost granularity; a power of two.
    pub block: usize,
    pub trav_cost: f32,
    pub isect_cost: f32,
}

impl Params {
    /// The leaf cost factor of `n` primitives: its blocks of `block` (a power of two, so a
    /// shift and no integer division).
    #[inline(always)]
    pub fn blocks(&self, n: usize) -> f64 {
        ((n + self.block - 1) >> self.block.trailing_zeros()) as f64
    }

    /// Leaves of at most `max_leaf` primitives costed in blocks of `block`, a traversal step
    /// and a block test priced alike, no bottom nodes merged.
    pub const fn sah(max_leaf: usize, block: usize) -> Params {
        Params {
            max_leaf,
            merge_leaves: 0,
            merge_cost: 0.0,
            block,
            trav_cost: 1.0,
            isect_cost: 1.0,
        }
    }
}

/// Half the surface area, in f64: boxes the scene validator accepts (coordinates up
/// to `f32::MAX`) have extents and areas beyond the f32 range, and an infinite cost
/// would make every split look alike. (An empty box has area 0.)
#[inline(always)]
pub(crate) fn area(lo: f32x4, hi: f32x4) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        area_sse2(lo, hi)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        area_scalar(lo, hi)
    }
}

/// [`area`] in scalar code.
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline(always)]
fn area_scalar(lo: f32x4, hi: f32x4) -> f64 {
    let (l, h) = (lo.to_array(), hi.to_array());
    let d = |a: usize| (h[a] as f64 - l[a] as f64).max(0.0);
    let (dx, dy, dz) = (d(0), d(1), d(2));
    dx * dy + dy * dz + dz * dx
}

/// [`area`] with the same f64 operations in the same order as [`area_scalar`] (so the
/// same result), two lanes at a time: it runs for every candidate split.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn area_sse2(lo: f32x4, hi: f32x4) -> f64 {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86_64 baseline; each load reads the 4 lanes of a vector
    unsafe {
        let (lo, hi) = (
            _mm_loadu_ps(lo.as_array().as_ptr()),
            _mm_loadu_ps(hi.as_array().as_ptr()),
        );
        // (dx, dy) and (dz, 0), each max(h - l, 0) in f64
        let zero = _mm_setzero_pd();
        let dxy = _mm_max_pd(_mm_sub_pd(_mm_cvtps_pd(hi), _mm_cvtps_pd(lo)), zero);
        let (hz, lz) = (_mm_movehl_ps(hi, hi), _mm_movehl_ps(lo, lo));
        let dz = _mm_max_sd(_mm_sub_sd(_mm_cvtps_pd(hz), _mm_cvtps_pd(lz)), zero);
        // (dx*dy, dy*dz), then their sum plus dz*dx
        let dyz = _mm_unpacklo_pd(_mm_unpackhi_pd(dxy, dxy), dz);
        let p = _mm_mul_pd(dxy, dyz);
        let s = _mm_add_sd(p, _mm_unpackhi_pd(p, p));
        _mm_cvtsd_f64(_mm_add_sd(s, _mm_mul_sd(dz, dxy)))
    }
}

/// Centroid of a primitive, halved on both corners so that it cannot overflow.
#[inline(always)]
fn centre(p: &PrimRef) -> f32x4 {
    p.lo * f32x4::splat(0.5) + p.hi * f32x4::splat(0.5)
}

const INF4: f32x4 = f32x4::splat(f32::INFINITY);
const NINF4: f32x4 = f32x4::splat(f32::NEG_INFINITY);

/// Bounds and centroid bounds (see [`centre`]) of a set of primitives.
#[derive(Clone, Copy)]
struct Info {
    lo: f32x4,
    hi: f32x4,
    clo: f32x4,
    chi: f32x4,
}

impl Info {
    const EMPTY: Info = Info {
        lo: INF4,
        hi: NINF4,
        clo: INF4,
        chi: NINF4,
    };
    #[inline(always)]
    fn grow(&mut self, p: &PrimRef) {
        let c = centre(p);
        self.lo = self.lo.fast_min(p.lo);
        self.hi = self.hi.fast_max(p.hi);
        self.clo = self.clo.fast_min(c);
        self.chi = self.chi.fast_max(c);
    }
    fn merge(self, o: Info) -> Info {
        Info {
            lo: self.lo.fast_min(o.lo),
            hi: self.hi.fast_max(o.hi),
            clo: self.clo.fast_min(o.clo),
            chi: self.chi.fast_max(o.chi),
        }
    }
}

fn info_seq(prims: &[PrimRef]) -> Info {
    #[cfg(target_arch = "x86_64")]
    if simd::has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { simd::info_avx2(prims) };
    }
    info_sse2(prims)
}

/// [`info_seq`] in baseline code.
fn info_sse2(prims: &[PrimRef]) -> Info {
    let mut i = Info::EMPTY;
    for p in prims {
        i.grow(p);
    }
    i
}

fn info(prims: &[PrimRef]) -> Info {
    if prims.len() >= PAR_BINNING {
        prims
            .par_chunks(PAR_BINNING / 4)
            .map(info_seq)
            .reduce(|| Info::EMPTY, Info::merge)
    } else {
        info_seq(prims)
    }
}

/// Bounds of a bin as `lo` and `-hi`, so that growing it is one minimum over both (one
/// 8-lane instruction with AVX). `-min(-a, -b)` is `max(a, b)` bit for bit: both return
/// their second operand on ties.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct BinBox {
    lo: f32x4,
    nhi: f32x4,
}

impl BinBox {
    const EMPTY: BinBox = BinBox {
        lo: INF4,
        nhi: INF4,
    };
    #[inline(always)]
    fn grow(&mut self, lo: f32x4, nhi: f32x4) {
        self.lo = self.lo.fast_min(lo);
        self.nhi = self.nhi.fast_min(nhi);
    }
}

/// `-v`, exactly (sign flip, also of zeros).
#[inline(always)]
fn neg(v: f32x4) -> f32x4 {
    v ^ f32x4::splat(-0.0)
}

/// Per-axis bins (only the first `nb` are used for a node). Each axis has two sets,
/// bins `k` and `MAX_BINS + k`, filled by alternate primitives and then merged:
/// consecutive primitives often fall into the same bin, and with one set each update
/// would wait for the previous one's store.
#[derive(Clone)]
pub(crate) struct Bins {
    boxes: [[BinBox; 2 * MAX_BINS]; 3],
    n: [[u32; 2 * MAX_BINS]; 3],
    /// Positions of misplaced primitives, for [`partition`] (kept to reuse its memory).
    misplaced: Vec<u32>,
}

impl Bins {
    fn new() -> Box<Self> {
        Box::new(Bins {
            boxes: [[BinBox::EMPTY; 2 * MAX_BINS]; 3],
            n: [[0; 2 * MAX_BINS]; 3],
            misplaced: Vec::new(),
        })
    }
    fn reset(&mut self, nb: usize) {
        for a in 0..3 {
            for set in [0, MAX_BINS] {
                self.boxes[a][set..set + nb].fill(BinBox::EMPTY);
                self.n[a][set..set + nb].fill(0);
            }
        }
    }
    /// Adds the box `lo`, `-nhi` to bins `k` (per axis) of set `set` (0 or `MAX_BINS`).
    #[inline(always)]
    fn add(&mut self, set: usize, k: [i32; 4], lo: f32x4, nhi: f32x4) {
        for a in 0..3 {
            // bin indices are clamped to `..nb`: the mask only drops the bounds check
            let k = (set + k[a] as usize) & (2 * MAX_BINS - 1);
            self.boxes[a][k].grow(lo, nhi);
            self.n[a][k] += 1;
        }
    }
    /// Merges the second set into the first (bins `..nb`).
    fn fold(&mut self, nb: usize) {
        for a in 0..3 {
            for k in 0..nb {
                let o = self.boxes[a][MAX_BINS + k];
                self.boxes[a][k].grow(o.lo, o.nhi);
                self.n[a][k] += self.n[a][MAX_BINS + k];
            }
        }
    }
    /// Merges the first sets of two bin arrays.
    fn merge(mut self: Box<Self>, o: Box<Bins>) -> Box<Bins> {
        for a in 0..3 {
            for k in 0..MAX_BINS {
                self.boxes[a][k].grow(o.boxes[a][k].lo, o.boxes[a][k].nhi);
                self.n[a][k] += o.n[a][k];
            }
        }
        self
    }
}

/// Bin mapping of the centroids.
#[derive(Clone, Copy)]
struct Mapping {
    clo: f32x4,
    scale: f32x4,
    top: f32x4,
}

impl Mapping {
    fn new(i: &Info, nb: usize) -> Self {
        // extents in f64 (they may exceed f32::MAX); the scale is kept finite, so that
        // `(c - clo) * scale` is never NaN (an overflowing difference clamps to the top bin)
        let (lo, hi) = (i.clo.to_array(), i.chi.to_array());
        let s = |a: usize| {
            let e = hi[a] as f64 - lo[a] as f64;
            if e > 0.0 {
                ((nb as f64 * (1.0 - 1e-6) / e) as f32).min(f32::MAX)
            } else {
                0.0
            }
        };
        Mapping {
            clo: i.clo,
            scale: f32x4::from([s(0), s(1), s(2), 0.0]),
            top: f32x4::splat((nb - 1) as f32),
        }
    }
    /// Bin index per axis (lane 3 unused).
    #[inline(always)]
    fn bin(&self, p: &PrimRef) -> [i32; 4] {
        ((centre(p) - self.clo) * self.scale)
            .fast_max(f32x4::ZERO)
            .fast_min(self.top)
            .fast_trunc_int()
            .to_array()
    }
}

/// Bins `prims` into the first `nb` bins of (reset) `b`.
fn bin_seq(prims: &[PrimRef], m: &Mapping, nb: usize, b: &mut Bins) {
    #[cfg(target_arch = "x86_64")]
    if simd::has_avx2() {
        // SAFETY: the CPU has AVX2
        unsafe { simd::bin_seq_avx2(prims, m, b) };
        b.fold(nb);
        return;
    }
    bin_seq_sse2(prims, m, b);
    b.fold(nb);
}

/// [`bin_seq`] without its fold, in baseline code.
fn bin_seq_sse2(prims: &[PrimRef], m: &Mapping, b: &mut Bins) {
    let mut pairs = prims.chunks_exact(2);
    for pair in &mut pairs {
        b.add(0, m.bin(&pair[0]), pair[0].lo, neg(pair[0].hi));
        b.add(MAX_BINS, m.bin(&pair[1]), pair[1].lo, neg(pair[1].hi));
    }
    for p in pairs.remainder() {
        b.add(0, m.bin(p), p.lo, neg(p.hi));
    }
}

/// Outcome of [`split`].
#[derive(Clone, Copy)]
enum Split {
    Leaf,
    /// `..mid` go left; bounds of both sides.
    Inner(usize, Info, Info),
}

fn median_split(prims: &[PrimRef], p: &Params) -> Split {
    let n = prims.len();
    if n <= p.max_leaf {
        return Split::Leaf;
    }
    let mid = n / 2;
    Split::Inner(mid, info_seq(&prims[..mid]), info_seq(&prims[mid..]))
}

/// Nodes of at most this many primitives are split by a full SAH sweep over the
/// primitives sorted by centroid (exact, and it keeps leaves full: block costs favour
/// splits at multiples of 4).
const SMALL_SWEEP: usize = 16;

/// Position of each primitive in its stable ascending order of centroids, per axis (lane
/// `a` = axis `a`; the index breaks ties), from all pairwise comparisons: no data-dependent
/// branch, unlike a sort. Centroids are finite (the builder takes finite boxes only).
fn stable_ranks(centres: &[f32x4; SMALL_SWEEP], n: usize) -> Ranks {
    #[cfg(target_arch = "x86_64")]
    if simd::has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { simd::stable_ranks_avx2(centres, n) };
    }
    stable_ranks_sse2(centres, n)
}

/// Rank of each primitive per axis (lane), as from [`stable_ranks`].
type Ranks = [[i32; 4]; SMALL_SWEEP];

/// [`stable_ranks`] in baseline code.
#[inline(always)]
fn stable_ranks_sse2(centres: &[f32x4; SMALL_SWEEP], n: usize) -> Ranks {
    let one = f32x4::splat(1.0);
    let mut rank = [[0i32; 4]; SMALL_SWEEP];
    for i in 0..n {
        let ci = centres[i];
        let mut r = f32x4::ZERO;
        // j comes before i when its centroid is smaller, or equal with a smaller index
        for cj in &centres[..i] {
            r += cj.simd_le(ci) & one;
        }
        for cj in &centres[i + 1..n] {
            r += cj.simd_lt(ci) & one;
        }
        rank[i] = r.round_int().to_array();
    }
    rank
}

/// Leaf cost factor (blocks) of `k` primitives, for `k <= SMALL_SWEEP`.
type BlocksOf = [f64; SMALL_SWEEP + 1];

/// The split of lowest SAH cost of `prims` over the orders `orders` (per axis): `(cost,
/// axis, k)`, the first `k` of the order going left.
fn sweep_costs(
    prims: &[PrimRef],
    orders: &[[u8; SMALL_SWEEP]; 3],
    blocks: &BlocksOf,
) -> (f64, usize, usize) {
    #[cfg(target_arch = "x86_64")]
    if simd::has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { simd::sweep_costs_avx2(prims, orders, blocks) };
    }
    sweep_costs_sse2(prims, orders, blocks)
}

/// [`sweep_costs`] in baseline code.
fn sweep_costs_sse2(
    prims: &[PrimRef],
    orders: &[[u8; SMALL_SWEEP]; 3],
    blocks: &BlocksOf,
) -> (f64, usize, usize) {
    let n = prims.len();
    let mut best = (f64::INFINITY, 0usize, 0usize);
    for (a, ord) in orders.iter().enumerate() {
        // Sweep the split positions: right boxes first, then left boxes
        let mut rcost = [0f64; SMALL_SWEEP];
        let (mut lo, mut hi) = (INF4, NINF4);
        for k in (1..n).rev() {
            let pr = &prims[ord[k] as usize];
            lo = lo.fast_min(pr.lo);
            hi = hi.fast_max(pr.hi);
            rcost[k] = area(lo, hi) * blocks[n - k];
        }
        let (mut lo, mut hi) = (INF4, NINF4);
        for k in 1..n {
            let pr = &prims[ord[k - 1] as usize];
            lo = lo.fast_min(pr.lo);
            hi = hi.fast_max(pr.hi);
            let c = area(lo, hi) * blocks[k] + rcost[k];
            if c < best.0 {
                best = (c, a, k);
            }
        }
    }
    best
}

/// Exact SAH sweep for small nodes (`n <= SMALL_SWEEP`).
#[inline(never)]
fn sweep_split(prims: &mut [PrimRef], ids: &mut [u32], inf: &Info, p: &Params) -> Split {
    let n = prims.len();
    // A leaf that costs no more than a traversal step is cheaper than any split (a split
    // costs the step plus its non-negative intersection costs): no sweep needed
    let leaf = p.blocks(n) * p.isect_cost as f64;
    if n <= p.max_leaf && leaf <= p.trav_cost as f64 {
        return Split::Leaf;
    }
    let blocks_of: BlocksOf = std::array::from_fn(|k| p.blocks(k));
    let blocks = |k: usize| blocks_of[k];
    let mut orders = [[0u8; SMALL_SWEEP]; 3];
    // Order the primitives by centroid along each axis (stable)
    let mut centres = [f32x4::ZERO; SMALL_SWEEP];
    for (c, pr) in centres.iter_mut().zip(prims.iter()) {
        *c = centre(pr);
    }
    let ranks = stable_ranks(&centres, n);
    for (i, r) in ranks[..n].iter().enumerate() {
        for a in 0..3 {
            orders[a][r[a] as usize & (SMALL_SWEEP - 1)] = i as u8;
        }
    }
    let (cost, a, k) = sweep_costs(prims, &orders, &blocks_of);
    if n <= p.max_leaf {
        let parea = area(inf.lo, inf.hi);
        let sah = if parea > 0.0 {
            p.trav_cost as f64 + p.isect_cost as f64 * cost / parea
        } else {
            f64::INFINITY
        };
        if blocks(n) * p.isect_cost as f64 <= sah {
            return Split::Leaf;
        }
    }
    // no usable split (NaN costs cannot occur for finite boxes, but an empty side
    // must never be returned: it would become a node without children)
    if !(cost.is_finite() && 0 < k && k < n) {
        return median_split(prims, p);
    }
    let mut tp = [prims[0]; SMALL_SWEEP];
    let mut ti = [0u32; SMALL_SWEEP];
    for (i, &o) in orders[a][..n].iter().enumerate() {
        tp[i] = prims[o as usize];
        ti[i] = ids[o as usize];
    }
    prims.copy_from_slice(&tp[..n]);
    ids.copy_from_slice(&ti[..n]);
    Split::Inner(k, info_seq(&prims[..k]), info_seq(&prims[k..]))
}

/// Fills the first `nb` bins of `bins` with `prims` (over rayon chunks when large).
#[inline(never)]
fn bin_node(prims: &[PrimRef], m: &Mapping, nb: usize, bins: &mut Bins) {
    if prims.len() >= PAR_BINNING {
        let par = prims
            .par_chunks(PAR_BINNING / 4)
            .map(|c| {
                let mut b = Bins::new();
                bin_seq(c, m, nb, &mut b);
                b
            })
            .reduce(Bins::new, Bins::merge);
        (bins.boxes, bins.n) = (par.boxes, par.n);
    } else {
        bins.reset(nb);
        bin_seq(prims, m, nb, bins);
    }
}

/// The binned split of lowest SAH cost over the axes of non-zero `scale`: `(cost, axis,
/// bin)`, the left side taking bins `..bin`; infinite cost when no split has both sides.
#[inline(never)]
fn best_binned_split(
    bins: &Bins,
    nb: usize,
    n: usize,
    scale: &[f32; 4],
    blocks: impl Fn(usize) -> f64,
) -> (f64, usize, usize) {
    #[cfg(target_arch = "x86_64")]
    if simd::has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { simd::best_binned_split_avx2(bins, nb, n, scale, blocks) };
    }
    best_binned_split_sse2(bins, nb, n, scale, blocks)
}

/// [`best_binned_split`] in baseline code.
fn best_binned_split_sse2(
    bins: &Bins,
    nb: usize,
    n: usize,
    scale: &[f32; 4],
    blocks: impl Fn(usize) -> f64,
) -> (f64, usize, usize) {
    let mut best = (f64::INFINITY, 0usize, 0usize);
    for a in 0..3 {
        if scale[a] == 0.0 {
            continue;
        }
        // right-to-left sweep
        let mut rcost = [0.0f64; MAX_BINS];
        let mut right = BinBox::EMPTY;
        let mut rn = 0usize;
        for k in (1..nb).rev() {
            right.grow(bins.boxes[a][k].lo, bins.boxes[a][k].nhi);
            rn += bins.n[a][k] as usize;
            rcost[k] = area(right.lo, neg(right.nhi)) * blocks(rn);
        }
        let mut left = BinBox::EMPTY;
        let mut ln = 0usize;
        for k in 1..nb {
            left.grow(bins.boxes[a][k - 1].lo, bins.boxes[a][k - 1].nhi);
            ln += bins.n[a][k - 1] as usize;
            if ln == 0 || ln == n {
                continue;
            }
            let c = area(left.lo, neg(left.nhi)) * blocks(ln) + rcost[k];
            if c < best.0 {
                best = (c, a, k);
            }
        }
    }
    best
}

/// Reorders `prims` / `ids` so that those whose bin on axis `a` is below `k` come first,
/// given the size `left` of the left side (from the bin counts); the result is that of
/// Hoare's loop ([`partition_hoare`]), which swaps the `j`-th right-goer before `left`
/// (ascending) with the `j`-th left-goer from `left` on (descending). Both sides are
/// scanned without a data-dependent branch (Hoare's loop mispredicts about every other
/// primitive), then the misplaced pairs are exchanged. Returns `left` and the bounds of
/// both sides.
#[inline(never)]
fn partition(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    m: &Mapping,
    (a, k): (usize, i32),
    left: usize,
    misplaced: &mut Vec<u32>,
) -> (usize, Info, Info) {
    let n = prims.len();
    if misplaced.len() < n {
        misplaced.resize(n, 0);
    }
    let (out_a, out_b) = misplaced[..n].split_at_mut(left);
    let (la, ra, count_a) = scan_chunk(&prims[..left], m, a, k, true, out_a);
    let (lb, rb, count_b) = scan_chunk(&prims[left..], m, a, k, false, out_b);
    if count_a != count_b {
        // (the bin counts are those of the same classification: cannot happen)
        return partition_hoare(prims, ids, m, a, k);
    }
    for (&i, &j) in out_a[..count_a].iter().zip(out_b[..count_b].iter().rev()) {
        let (i, j) = (i as usize, left + j as usize);
        prims.swap(i, j);
        ids.swap(i, j);
    }
    (left, la.merge(lb), ra.merge(rb))
}

/// Hoare's partition (each primitive is classified once and only misplaced pairs are
/// swapped): what [`partition`] computes, when the size of the left side is not known.
fn partition_hoare(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    m: &Mapping,
    a: usize,
    k: i32,
) -> (usize, Info, Info) {
    let goes_left = |pr: &PrimRef| m.bin(pr)[a] < k;
    let (mut li, mut ri) = (Info::EMPTY, Info::EMPTY);
    let mut i = 0;
    let mut j = prims.len();
    loop {
        while i < j && goes_left(&prims[i]) {
            li.grow(&prims[i]);
            i += 1;
        }
        while i < j && !goes_left(&prims[j - 1]) {
            ri.grow(&prims[j - 1]);
            j -= 1;
        }
        if i >= j {
            break;
        }
        // prims[i] goes right and prims[j - 1] goes left
        prims.swap(i, j - 1);
        ids.swap(i, j - 1);
        li.grow(&prims[i]);
        ri.grow(&prims[j - 1]);
        i += 1;
        j -= 1;
    }
    (i, li, ri)
}

/// Bounds of the left- and right-goers of `chunk` (on axis `a`, bins below `k` go left),
/// and the positions of those not on side `in_left`, ascending, written to the start of
/// `out` (at least as long as `chunk`); with their count.
fn scan_chunk(
    chunk: &[PrimRef],
    m: &Mapping,
    a: usize,
    k: i32,
    in_left: bool,
    out: &mut [u32],
) -> (Info, Info, usize) {
    #[cfg(target_arch = "x86_64")]
    if simd::has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { simd::scan_chunk_avx2(chunk, m, a, k, in_left, out) };
    }
    scan_chunk_sse2(chunk, m, a, k, in_left, out)
}

/// [`scan_chunk`] in baseline code.
fn scan_chunk_sse2(
    chunk: &[PrimRef],
    m: &Mapping,
    a: usize,
    k: i32,
    in_left: bool,
    out: &mut [u32],
) -> (Info, Info, usize) {
    let (mut li, mut ri) = (Info::EMPTY, Info::EMPTY);
    let mut count = 0;
    for (i, pr) in chunk.iter().enumerate() {
        let l = m.bin(pr)[a] < k;
        if l {
            li.grow(pr);
        } else {
            ri.grow(pr);
        }
        out[count] = i as u32;
        count += (l != in_left) as usize;
    }
    (li, ri, count)
}

/// Primitives per task of the parallel partition: fixed, so that the result does not
/// depend on the thread count.
const PAR_CHUNK: usize = PAR_BINNING / 4;

/// The primitives and ids of a node, for tasks that each exchange their own pairs of
/// positions.
struct Shared(*mut PrimRef, *mut u32);

// SAFETY: the tasks holding it touch disjoint positions (see `partition_par`)
unsafe impl Sync for Shared {}

impl Shared {
    /// Exchanges positions `i` and `j` of both arrays.
    ///
    /// # Safety
    /// `i` and `j` are in bounds, and no other thread accesses them meanwhile.
    #[inline(always)]
    unsafe fn swap(&self, i: usize, j: usize) {
        // SAFETY: as the caller promises
        unsafe {
            std::ptr::swap(self.0.add(i), self.0.add(j));
            std::ptr::swap(self.1.add(i), self.1.add(j));
        }
    }
}

/// [`partition`] over rayon chunks, with the same result, given the size `left` of the
/// left side (from the bin counts). Hoare's loop swaps the `j`-th right-goer before `left`
/// (in ascending order) with the `j`-th left-goer from `left` on (in descending order): the
/// chunks find those misplaced primitives in parallel, then the pairs are exchanged in
/// parallel. `None` if the counts disagree with `left` (then nothing was moved).
fn partition_par(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    m: &Mapping,
    a: usize,
    k: i32,
    left: usize,
) -> Option<(usize, Info, Info)> {
    // Classify each chunk of both sides: bounds of its left- and right-goers, and the
    // (chunk-local) positions of its misplaced primitives, ascending
    let (pa, pb) = prims.split_at(left);
    let scan = |chunk: &[PrimRef], in_left: bool| {
        let mut out = vec![0; chunk.len()];
        let (li, ri, count) = scan_chunk(chunk, m, a, k, in_left, &mut out);
        out.truncate(count);
        (li, ri, out)
    };
    let (sa, sb): (Vec<_>, Vec<_>) = rayon::join(
        || pa.par_chunks(PAR_CHUNK).map(|c| scan(c, true)).collect(),
        || pb.par_chunks(PAR_CHUNK).map(|c| scan(c, false)).collect(),
    );
    let (mut li, mut ri) = (Info::EMPTY, Info::EMPTY);
    for (l, r, _) in sa.iter().chain(&sb) {
        li = li.merge(*l);
        ri = ri.merge(*r);
    }
    // Global positions of the misplaced primitives: ascending on the left side,
    // descending on the right side (the j-th of each are exchanged)
    let global = |s: &[(Info, Info, Vec<u32>)], base: usize| -> Vec<usize> {
        let mut out = Vec::with_capacity(s.iter().map(|c| c.2.len()).sum());
        for (c, (_, _, pos)) in s.iter().enumerate() {
            out.extend(pos.iter().map(|&i| base + c * PAR_CHUNK + i as usize));
        }
        out
    };
    let from_left = global(&sa, 0);
    let mut from_right = global(&sb, left);
    if from_left.len() != from_right.len() {
        return None;
    }
    from_right.reverse();
    // Exchange the pairs, in parallel: each position is in one pair only
    let at = Shared(prims.as_mut_ptr(), ids.as_mut_ptr());
    from_left
        .par_chunks(PAR_CHUNK)
        .zip(from_right.par_chunks(PAR_CHUNK))
        .for_each(|(l, r)| {
            for (&i, &j) in l.iter().zip(r) {
                // SAFETY: `i` and `j` are distinct positions in `prims` / `ids` (`i` before
                // `left`, `j` from it on), and no other pair holds either
                unsafe { at.swap(i, j) };
            }
        });
    Some((left, li, ri))
}

/// Decides how to treat a node and reorders its primitives for a split.
fn split(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    inf: &Info,
    depth: u32,
    p: &Params,
    bins: &mut Bins,
) -> Split {
    let n = prims.len();
    if n <= 1 {
        return Split::Leaf;
    }
    let blocks = |k: usize| p.blocks(k);
    if depth >= MAX_SAH_DEPTH {
        return median_split(prims, p);
    }
    if n <= SMALL_SWEEP {
        return sweep_split(prims, ids, inf, p);
    }
    // Bin the centroids
    let nb = bins_for(n);
    let m = Mapping::new(inf, nb);
    let scale = m.scale.to_array();
    if scale[0] == 0.0 && scale[1] == 0.0 && scale[2] == 0.0 {
        return median_split(prims, p);
    }
    bin_node(prims, &m, nb, bins);
    // Choose the split of lowest cost, or a leaf when that is cheaper
    let best = best_binned_split(bins, nb, n, &scale, blocks);
    if !best.0.is_finite() {
        return median_split(prims, p);
    }
    if n <= p.max_leaf {
        let parea = area(inf.lo, inf.hi);
        let leaf = blocks(n) * p.isect_cost as f64;
        let sah = if parea > 0.0 {
            p.trav_cost as f64 + p.isect_cost as f64 * best.0 / parea
        } else {
            f64::INFINITY
        };
        if leaf <= sah {
            return Split::Leaf;
        }
    }
    // Partition the primitives
    let (_, a, k) = best;
    let left = bins.n[a][..k].iter().map(|&c| c as usize).sum();
    let par = if n >= PAR_PARTITION {
        partition_par(prims, ids, &m, a, k as i32, left)
    } else {
        None
    };
    let (mid, li, ri) =
        par.unwrap_or_else(|| partition(prims, ids, &m, (a, k as i32), left, &mut bins.misplaced));
    if mid == 0 || mid == n {
        median_split(prims, p)
    } else {
        Split::Inner(mid, li, ri)
    }
}

/// A binary node of the SAH tree whose split is decided: primitives `start .. start + n`
/// of the slice being built, their bounds, binary depth and split.
#[derive(Clone, Copy)]
struct Cand {
    start: usize,
    n: usize,
    depth: u32,
    inf: Info,
    split: Split,
}

impl Cand {
    /// Splits primitives `start .. start + n` of `prims` / `ids` (reordering them).
    #[allow(clippy::too_many_arguments)]
    fn new(
        prims: &mut [PrimRef],
        ids: &mut [u32],
        start: usize,
        n: usize,
        depth: u32,
        inf: Info,
        p: &Params,
        bins: &mut Bins,
    ) -> Cand {
        let r = start..start + n;
        let split = split(&mut prims[r.clone()], &mut ids[r], &inf, depth, p, bins);
        Cand {
            start,
            n,
            depth,
            inf,
            split,
        }
    }

    fn is_leaf(&self) -> bool {
        matches!(self.split, Split::Leaf)
    }

    fn aabb(&self) -> Aabb {
        let (l, h) = (self.inf.lo.to_array(), self.inf.hi.to_array());
        Aabb::new(
            glam::Vec3::new(l[0], l[1], l[2]),
            glam::Vec3::new(h[0], h[1], h[2]),
        )
    }
}

/// The children of a wide node: from the binary split of `root`, the interior child of
/// largest surface area is replaced by its two children until there are `WIDTH` (or only
/// leaves), keeping the children in tree order. They are appended to `out` (a scratch
/// stack reused by the whole subtree, so no node allocates). `split_pair` decides the
/// splits of two new children (on disjoint ranges, so it may run them in parallel).
fn wide_children(
    root: Cand,
    out: &mut Vec<Cand>,
    mut split_pair: impl FnMut(&Cand, usize, Info, Info) -> (Cand, Cand),
) {
    let base = out.len();
    // surface areas of the children, in the same order (negative for leaves)
    let mut areas = [0f64; WIDTH];
    let area_of = |c: &Cand| {
        if c.is_leaf() {
            -1.0
        } else {
            area(c.inf.lo, c.inf.hi)
        }
    };
    areas[0] = area_of(&root);
    out.push(root);
    for len in 1..WIDTH {
        // Find the interior child with the largest surface area
        let mut best = None;
        let mut best_area = -1.0;
        for (k, &a) in areas[..len].iter().enumerate() {
            if a > best_area {
                best_area = a;
                best = Some(k);
            }
        }
        let Some(k) = best else { break };
        // Replace it by its two children, in place
        let Split::Inner(mid, li, ri) = out[base + k].split else {
            unreachable!("only interior children are opened")
        };
        let (l, r) = split_pair(&out[base + k], mid, li, ri);
        areas.copy_within(k + 1..len, k + 2);
        (areas[k], areas[k + 1]) = (area_of(&l), area_of(&r));
        out[base + k] = l;
        out.insert(base + k + 1, r);
    }
}

/// A wide node over `ch` (boxes, axis; child references left `EMPTY`).
fn wide_node(ch: &[Cand]) -> Node {
    let mut node = Node::empty();
    // the axis along which the children's centres spread most: slots are roughly
    // sorted along it (tree order), which the any-hit traversal uses
    let (mut clo, mut chi) = (INF4, NINF4);
    for (k, c) in ch.iter().enumerate() {
        clo = clo.fast_min(c.inf.lo + c.inf.hi);
        chi = chi.fast_max(c.inf.lo + c.inf.hi);
        node.set_box(k, &c.aabb());
    }
    let ext = (chi - clo).to_array();
    node.axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    };
    node
}

/// The blocks of one leaf over `c`, whose children in a wide node would be `ch`, if it should
/// be that leaf (see [`Params::merge_leaves`]): all of `ch` are leaves, `c` has at most
/// `merge_leaves` primitives, and the leaf's blocks cost no more than the node's visit
/// (`merge_cost`) plus its children's blocks, each weighted by its area over the node's.
fn merged_blocks(c: &Cand, ch: &[Cand], p: &Params) -> Option<f64> {
    if c.n > p.merge_leaves || !ch.iter().all(Cand::is_leaf) {
        return None;
    }
    let a = area(c.inf.lo, c.inf.hi).max(f64::MIN_POSITIVE);
    let node: f64 = ch
        .iter()
        .map(|k| area(k.inf.lo, k.inf.hi) / a * p.blocks(k.n))
        .sum();
    let blocks = p.blocks(c.n);
    (blocks <= p.merge_cost + node).then_some(blocks)
}

/// Sets child `k` of `node` to the reference `r`.
fn set_child(node: &mut Node, k: usize, r: u32) {
    node.child[k] = r;
    if r & LEAF_BIT != 0 {
        node.leaf_mask |= 1 << k;
    }
}

/// Part of the wide tree built by one task: nodes in depth-first pre-order and leaves
/// (global primitive ranges) in the same order; child references are local to the piece
/// (`LEAF_BIT | leaf index`, or a node index).
#[derive(Default)]
struct Piece {
    nodes: Vec<Node>,
    leaves: Vec<(u32, u32)>,
    stats: TreeStats,
}

/// Depth (the root at 1, each leaf one below its node), SAH cost (each node's and each
/// leaf's surface area over the root's, a leaf's times its cost in blocks) and leaf count
/// of a (part of a) wide tree, taken while it is built: each node adds the terms of its
/// children. (A pass over the finished nodes for them took 1-2.5 ms of a 2-thread build.)
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct TreeStats {
    pub max_depth: usize,
    pub sah: f64,
    pub leaves: usize,
}

impl TreeStats {
    /// Adds the terms of the children `ch` of a node at depth `depth` (the root is at 1):
    /// each child's area over the root's `root_area`, times its leaf cost (blocks of
    /// `p.block` primitives) for a leaf.
    fn add_children(&mut self, ch: &[Cand], depth: usize, root_area: f64, p: &Params) {
        for c in ch {
            let ca = area(c.inf.lo, c.inf.hi);
            if c.is_leaf() {
                self.sah += p.blocks(c.n) * ca / root_area;
                self.leaves += 1;
            } else {
                self.sah += ca / root_area;
            }
        }
        if !ch.is_empty() {
            self.max_depth = self.max_depth.max(depth + 1);
        }
    }
    fn merge(&mut self, o: &TreeStats) {
        self.max_depth = self.max_depth.max(o.max_depth);
        self.sah += o.sah;
        self.leaves += o.leaves;
    }
}

/// What every task of one build reads: the cost model and the root's surface area (the
/// SAH terms are relative to it).
struct Ctx<'a> {
    p: &'a Params,
    root_area: f64,
}

/// Per-thread scratch of a sequential subtree build: the bins, and a stack of the children
/// being built (each wide node pushes its children and pops them when done).
struct Scratch {
    bins: Box<Bins>,
    cands: Vec<Cand>,
}

/// Builds the subtree of `c` (primitives of `prims`, which starts at global index
/// `offset`) into `piece`, on this thread. Returns its local reference.
#[allow(clippy::too_many_arguments)]
fn build_seq(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    offset: usize,
    c: Cand,
    depth: usize,
    cx: &Ctx,
    scratch: &mut Scratch,
    piece: &mut Piece,
) -> u32 {
    let p = cx.p;
    if c.is_leaf() {
        piece.leaves.push(((offset + c.start) as u32, c.n as u32));
        return LEAF_BIT | (piece.leaves.len() - 1) as u32;
    }
    // Choose the children, then build them in tree order
    let base = scratch.cands.len();
    let bins = &mut scratch.bins;
    wide_children(c, &mut scratch.cands, |c, mid, li, ri| {
        let d = c.depth + 1;
        let l = Cand::new(prims, ids, c.start, mid, d, li, p, bins);
        let r = Cand::new(prims, ids, c.start + mid, c.n - mid, d, ri, p, bins);
        (l, r)
    });
    // A node whose children are all leaves, with few primitives in all, becomes one leaf of
    // their blocks where that costs no more (not at the root, which is always a node): one
    // node visit less on every path through it
    if depth > 1
        && let Some(blocks) = merged_blocks(&c, &scratch.cands[base..], p)
    {
        scratch.cands.truncate(base);
        // the parent counted it as a node: its SAH term becomes a leaf's
        piece.stats.sah += (blocks - 1.0) * area(c.inf.lo, c.inf.hi) / cx.root_area;
        piece.stats.leaves += 1;
        piece.leaves.push(((offset + c.start) as u32, c.n as u32));
        return LEAF_BIT | (piece.leaves.len() - 1) as u32;
    }
    let idx = piece.nodes.len();
    piece.nodes.push(wide_node(&scratch.cands[base..]));
    piece
        .stats
        .add_children(&scratch.cands[base..], depth, cx.root_area, p);
    for k in 0..scratch.cands.len() - base {
        let c = scratch.cands[base + k];
        let r = build_seq(prims, ids, offset, c, depth + 1, cx, scratch, piece);
        set_child(&mut piece.nodes[idx], k, r);
    }
    scratch.cands.truncate(base);
    idx as u32
}

thread_local! {
    /// The scratch of this thread's last subtree build, kept for the next one (so that
    /// the many small subtrees at the bottom of the parallel top do not each allocate
    /// and clear their bins and grow their partition buffer).
    static SCRATCH: std::cell::Cell<Option<Box<Scratch>>> = const { std::cell::Cell::new(None) };
}

/// Runs `f` with this thread's scratch (a new one if it is in use further up the stack).
fn with_scratch<R>(f: impl FnOnce(&mut Scratch) -> R) -> R {
    let mut s = SCRATCH.take().unwrap_or_else(|| {
        Box::new(Scratch {
            bins: Bins::new(),
            cands: Vec::with_capacity(8 * WIDTH),
        })
    });
    let r = f(&mut s);
    SCRATCH.set(Some(s));
    r
}

/// The top of the wide tree, built in parallel: nodes whose children were built by
/// separate tasks, down to pieces built on one thread.
enum Top {
    Node(Box<Node>, TreeStats, Vec<Top>),
    Piece(Piece, u32),
}

/// Builds the subtree of `c` (all of `prims`, which starts at global index `offset`),
/// its children in parallel while they are large.
fn build_par(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    offset: usize,
    c: Cand,
    depth: usize,
    cx: &Ctx,
) -> Top {
    let p = cx.p;
    if c.n < PAR_SUBTREE || c.is_leaf() {
        // room for the usual tree (about n / 12 nodes and n / 4 leaves), so that the
        // vectors seldom grow
        let mut piece = Piece {
            nodes: Vec::with_capacity(c.n / 8 + 1),
            leaves: Vec::with_capacity(c.n / 2 + 1),
            stats: TreeStats::default(),
        };
        let r = with_scratch(|s| build_seq(prims, ids, offset, c, depth, cx, s, &mut piece));
        return Top::Piece(piece, r);
    }
    // Choose the children, splitting each opened pair on two threads
    let mut ch = Vec::with_capacity(WIDTH);
    wide_children(c, &mut ch, |c, mid, li, ri| {
        let d = c.depth + 1;
        let (pl, pr) = prims[c.start..c.start + c.n].split_at_mut(mid);
        let (il, ir) = ids[c.start..c.start + c.n].split_at_mut(mid);
        let (l, mut r) = rayon::join(
            || with_scratch(|s| Cand::new(pl, il, 0, mid, d, li, p, &mut s.bins)),
            || with_scratch(|s| Cand::new(pr, ir, 0, c.n - mid, d, ri, p, &mut s.bins)),
        );
        let l = Cand {
            start: c.start,
            ..l
        };
        r.start = c.start + mid;
        (l, r)
    });
    let node = wide_node(&ch);
    let mut stats = TreeStats::default();
    stats.add_children(&ch, depth, cx.root_area, p);
    // Hand each child its own (disjoint, consecutive) range and build them in parallel
    let mut jobs = Vec::with_capacity(ch.len());
    let (mut prims, mut ids) = (prims, ids);
    let mut at = 0;
    for c in ch {
        let (pc, prest) = std::mem::take(&mut prims).split_at_mut(c.n);
        let (ic, irest) = std::mem::take(&mut ids).split_at_mut(c.n);
        (prims, ids) = (prest, irest);
        let start = offset + at;
        at += c.n;
        jobs.push((pc, ic, start, Cand { start: 0, ..c }));
    }
    // one task per child, each free to be stolen: rayon would otherwise hand out the
    // children in runs of two, and the two threads end unevenly loaded
    let kids = jobs
        .into_par_iter()
        .with_max_len(1)
        .map(|(pc, ic, start, c)| build_par(pc, ic, start, c, depth + 1, cx))
        .collect();
    Top::Node(Box::new(node), stats, kids)
}

/// A part of the final node array: a node of the top or a piece (with the offsets of its
/// nodes and leaves).
enum Part {
    Node(Box<Node>),
    Piece(Vec<Node>, u32, u32),
}

/// Reference `r` of a piece whose nodes and leaves start at `nb` / `lb`.
#[inline(always)]
fn relocate(r: u32, nb: u32, lb: u32) -> u32 {
    if r == EMPTY {
        EMPTY
    } else if r & LEAF_BIT != 0 {
        r + lb
    } else {
        r + nb
    }
}

/// Lists the parts of `t` in depth-first pre-order, appending the leaves to `leaves` and
/// adding the statistics to `stats`; `nodes` counts the nodes placed so far. Returns the
/// reference of `t`.
fn place(
    t: Top,
    parts: &mut Vec<Part>,
    nodes: &mut usize,
    leaves: &mut Vec<(u32, u32)>,
    stats: &mut TreeStats,
) -> u32 {
    match t {
        Top::Piece(piece, root) => {
            stats.merge(&piece.stats);
            let (nb, lb) = (*nodes as u32, leaves.len() as u32);
            *nodes += piece.nodes.len();
            leaves.extend(piece.leaves);
            parts.push(Part::Piece(piece.nodes, nb, lb));
            relocate(root, nb, lb)
        }
        Top::Node(node, node_stats, kids) => {
            stats.merge(&node_stats);
            let (at, idx) = (parts.len(), *nodes);
            parts.push(Part::Node(node));
            *nodes += 1;
            for (k, kid) in kids.into_iter().enumerate() {
                let r = place(kid, parts, nodes, leaves, stats);
                if let Part::Node(node) = &mut parts[at] {
                    set_child(node, k, r);
                }
            }
            idx as u32
        }
    }
}

/// The tree `t` as one node array in depth-first pre-order, and its leaves (references
/// `LEAF_BIT | index into leaves`); the pieces are copied in parallel. `stats` are those
/// of the root (its own term and children), to which the rest are added.
fn assemble(t: Top, mut stats: TreeStats) -> (Vec<Node>, Vec<(u32, u32)>, TreeStats) {
    // Place the parts, then copy each into its own range of the array
    let (mut parts, mut count, mut leaves) = (Vec::new(), 0, Vec::new());
    place(t, &mut parts, &mut count, &mut leaves, &mut stats);
    let mut nodes: Vec<Node> = Vec::with_capacity(count);
    let mut rest = &mut nodes.spare_capacity_mut()[..count];
    let mut jobs = Vec::with_capacity(parts.len());
    for part in parts {
        let len = match &part {
            Part::Node(_) => 1,
            Part::Piece(nodes, _, _) => nodes.len(),
        };
        let (out, tail) = std::mem::take(&mut rest).split_at_mut(len);
        rest = tail;
        jobs.push((out, part));
    }
    jobs.into_par_iter().for_each(|(out, part)| match part {
        Part::Node(node) => {
            out[0].write(*node);
        }
        Part::Piece(piece, nb, lb) => {
            for (o, mut node) in out.iter_mut().zip(piece) {
                node.child = node.child.map(|r| relocate(r, nb, lb));
                o.write(node);
            }
        }
    });
    // SAFETY: the parts' ranges cover `..count` (their lengths add up to `count`), and
    // every job wrote each entry of its range
    unsafe { nodes.set_len(count) };
    (nodes, leaves, stats)
}

/// Runs `f` (a build) while one other worker of the pool stays awake, looking for its
/// tasks. A rayon worker that finds nothing in some 30 rounds of looking goes to sleep,
/// and the build has such gaps (the sequential partition of the root, the leaf
/// emission); waking it again on the next `join` cost 16-70 µs before the other half
/// started (teapot, 2 threads), on each of the first joins of the top node. The result
/// is that of `f()`.
pub(crate) fn with_workers_awake<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    use std::sync::atomic::{AtomicBool, Ordering};
    if rayon::current_num_threads() < 2 {
        return f();
    }
    let done = AtomicBool::new(false);
    let (r, ()) = rayon::join(
        || {
            let r = f();
            done.store(true, Ordering::Release);
            r
        },
        // Not stolen, this runs after `f` on the same thread and returns at once;
        // stolen, it runs the build's tasks as they appear until `f` is done, and
        // between them yields the core to other processes without sleeping (on a
        // loaded machine a worker that only spun would spend the time slices the
        // build needs)
        || {
            while !done.load(Ordering::Acquire) {
                if rayon::yield_now() != Some(rayon::Yield::Executed) {
                    std::thread::yield_now();
                }
            }
        },
    );
    r
}

/// Builds the `WIDTH`-wide BVH over `prims` (reordered together with `ids`): binned SAH
/// splits, each wide node taking the children of its binary split and opening the child of
/// largest area until it has `WIDTH` (the binary tree itself is never stored). Nodes are in
/// depth-first pre-order, the same for every thread count. `emit(start, leaf_ids)` is
/// called for every leaf in that order (ascending `start`) with the leaf's primitive ids
/// (`ids[start ..]`) and returns its child reference.
/// Returns the nodes, the root (`EMPTY` for no primitives; otherwise node 0, a single
/// leaf wrapped in a node so that every leaf is reached by a box test) and the tree's
/// statistics (a leaf's cost is its blocks of `p.block` primitives).
pub(crate) fn build_wide<F: FnMut(u32, &[u32]) -> u32>(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    p: &Params,
    mut emit: F,
) -> (Vec<Node>, u32, TreeStats) {
    if prims.is_empty() {
        return (Vec::new(), EMPTY, TreeStats::default());
    }
    // Build the tree with leaf references local to the leaf list
    let inf = info(prims);
    let n = prims.len();
    let root = with_scratch(|s| Cand::new(prims, ids, 0, n, 0, inf, p, &mut s.bins));
    // the root node's own SAH term (its area over itself), at depth 1
    let cx = Ctx {
        p,
        root_area: area(root.inf.lo, root.inf.hi).max(f64::MIN_POSITIVE),
    };
    let mut stats = TreeStats {
        max_depth: 1,
        sah: 1.0,
        leaves: 0,
    };
    let (mut nodes, mut leaves) = (Vec::new(), Vec::new());
    if root.is_leaf() {
        let mut node = wide_node(std::slice::from_ref(&root));
        set_child(&mut node, 0, LEAF_BIT);
        nodes.push(node);
        leaves.push((0, n as u32));
        stats.add_children(std::slice::from_ref(&root), 1, cx.root_area, p);
    } else {
        (nodes, leaves, stats) = assemble(build_par(prims, ids, 0, root, 1, &cx), stats);
    }
    // Replace the leaf indices by the caller's references
    let refs: Vec<u32> = leaves
        .iter()
        .map(|&(s, c)| emit(s, &ids[s as usize..(s + c) as usize]))
        .collect();
    nodes.par_iter_mut().with_min_len(1024).for_each(|node| {
        for c in node.child.iter_mut() {
            if *c != EMPTY && *c & LEAF_BIT != 0 {
                *c = refs[(*c & !LEAF_BIT) as usize];
            }
        }
    });
    (nodes, 0, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Boxes of random size at random places (xorshift), with their ids.
    fn random_prims(n: usize) -> (Vec<PrimRef>, Vec<u32>) {
        let mut s = 0x9e37_79b9_u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1 << 24) as f32
        };
        let prims = (0..n)
            .map(|_| {
                let lo = [rnd(), rnd(), rnd()];
                let size = 0.05 * rnd();
                PrimRef::new(lo, lo.map(|x| x + size))
            })
            .collect();
        (prims, (0..n as u32).collect())
    }

    fn bits(p: &[PrimRef]) -> Vec<[u32; 8]> {
        p.iter()
            .map(|p| {
                let (l, h) = (p.lo.to_array(), p.hi.to_array());
                std::array::from_fn(|i| if i < 4 { l[i] } else { h[i - 4] }.to_bits())
            })
            .collect()
    }

    fn info_bits(i: &Info) -> [[u32; 4]; 4] {
        [i.lo, i.hi, i.clo, i.chi].map(|v| v.to_array().map(f32::to_bits))
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn sse2_area_is_the_scalar_area_bit_for_bit() {
        let (prims, _) = random_prims(10_000);
        let mut boxes: Vec<(f32x4, f32x4)> = prims.iter().map(|p| (p.lo, p.hi)).collect();
        let big = f32::MAX;
        let corner = |x: f32, y: f32, z: f32| f32x4::from([x, y, z, 0.0]);
        boxes.extend([
            (corner(-big, -big, -big), corner(big, big, big)),
            (corner(-1e30, 0.0, 0.0), corner(1e30, 1e-30, 3.0)),
            (corner(1.0, 2.0, 3.0), corner(1.0, 2.0, 3.0)),
            (INF4, NINF4),
            (corner(0.0, 0.0, 0.0), corner(-1.0, 2.0, 2.0)),
        ]);
        for (lo, hi) in boxes {
            let (v, s) = (area_sse2(lo, hi), area_scalar(lo, hi));
            assert_eq!(v.to_bits(), s.to_bits(), "{lo:?} {hi:?}: {v} {s}");
        }
        assert_eq!(
            area_sse2(corner(0.0, 0.0, 0.0), corner(1.0, 2.0, 3.0)),
            11.0
        );
        assert_eq!(area_sse2(INF4, NINF4), 0.0);
    }

    fn bins_bits(b: &Bins) -> Vec<(u32, [u32; 8])> {
        let mut out = Vec::new();
        for a in 0..3 {
            for k in 0..2 * MAX_BINS {
                let (l, h) = (b.boxes[a][k].lo.to_array(), b.boxes[a][k].nhi.to_array());
                let lanes = std::array::from_fn(|i| if i < 4 { l[i] } else { h[i - 4] }.to_bits());
                out.push((b.n[a][k], lanes));
            }
        }
        out
    }

    /// Random boxes plus boxes with signed zeros, where minima and maxima tie between
    /// `+0` and `-0` (which one a pass keeps depends on its operand order).
    fn prims_with_signed_zeros(n: usize) -> (Vec<PrimRef>, Vec<u32>) {
        let (mut prims, _) = random_prims(n);
        for i in (0..n).step_by(7) {
            prims[i] = if i % 2 == 0 {
                PrimRef::new([-0.0, 0.0, -0.0], [0.0, -0.0, 0.5])
            } else {
                PrimRef::new([0.0, -0.0, 0.0], [-0.0, 0.0, 0.25])
            };
        }
        (prims, (0..n as u32).collect())
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_passes_are_the_baseline_passes_bit_for_bit() {
        if !simd::has_avx2() {
            return;
        }
        let (prims, ids) = prims_with_signed_zeros(5003);
        // SAFETY (all `simd` calls): the CPU has AVX2
        let inf = info_sse2(&prims);
        assert_eq!(
            info_bits(&inf),
            info_bits(&unsafe { simd::info_avx2(&prims) })
        );
        // the corners' zeros are all +0, whatever the input's sign
        assert_eq!(inf.lo.to_array()[0].to_bits(), 0);
        assert_eq!(prims[7].hi.to_array()[0].to_bits(), 0);
        for nb in [8, 16, 32] {
            let m = Mapping::new(&inf, nb);
            let (mut base, mut avx) = (Bins::new(), Bins::new());
            bin_seq_sse2(&prims, &m, &mut base);
            unsafe { simd::bin_seq_avx2(&prims, &m, &mut avx) };
            assert_eq!(bins_bits(&base), bins_bits(&avx), "{nb} bins");
            let binned: u32 = base.n[0].iter().sum();
            assert_eq!(binned as usize, prims.len());
            for (a, k) in [(0, nb / 2), (1, nb / 3), (2, 1)] {
                let k = k as i32;
                let (mut bp, mut bi) = (prims.clone(), ids.clone());
                let (bmid, bl, br) = partition_hoare(&mut bp, &mut bi, &m, a, k);
                let left = prims.iter().filter(|p| m.bin(p)[a] < k).count();
                let (mut vp, mut vi) = (prims.clone(), ids.clone());
                let mut scratch = Vec::new();
                let (vmid, vl, vr) = partition(&mut vp, &mut vi, &m, (a, k), left, &mut scratch);
                assert!(0 < bmid && bmid < prims.len(), "axis {a} bin {k}: {bmid}");
                assert_eq!(bmid, vmid);
                assert_eq!((bits(&bp), &bi), (bits(&vp), &vi));
                assert_eq!(
                    (info_bits(&bl), info_bits(&br)),
                    (info_bits(&vl), info_bits(&vr))
                );
                for block in [1, 4] {
                    let blocks = |k: usize| k.div_ceil(block) as f64;
                    let scale = m.scale.to_array();
                    let want = best_binned_split_sse2(&base, nb, prims.len(), &scale, blocks);
                    let got = unsafe {
                        simd::best_binned_split_avx2(&base, nb, prims.len(), &scale, blocks)
                    };
                    assert!(want.0.is_finite() && want.2 > 0);
                    assert_eq!(
                        (want.0.to_bits(), want.1, want.2),
                        (got.0.to_bits(), got.1, got.2)
                    );
                }
                for in_left in [false, true] {
                    let (mut bm, mut vm) = (vec![0; prims.len()], vec![0; prims.len()]);
                    let (bl, br, bc) = scan_chunk_sse2(&prims, &m, a, k, in_left, &mut bm);
                    let (vl, vr, vc) =
                        unsafe { simd::scan_chunk_avx2(&prims, &m, a, k, in_left, &mut vm) };
                    let want = if in_left { prims.len() - left } else { left };
                    assert_eq!((bc, vc), (want, want));
                    assert_eq!(bm[..bc], vm[..vc]);
                    assert_eq!(
                        (info_bits(&bl), info_bits(&br)),
                        (info_bits(&vl), info_bits(&vr))
                    );
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_small_node_sweep_is_the_baseline_sweep_bit_for_bit() {
        if !simd::has_avx2() {
            return;
        }
        let (prims, _) = prims_with_signed_zeros(3000);
        let mut at = 0;
        for n in (2..=SMALL_SWEEP).cycle().take(400) {
            let node = &prims[at..at + n];
            at = (at + n) % (prims.len() - SMALL_SWEEP);
            let mut centres = [f32x4::ZERO; SMALL_SWEEP];
            for (c, p) in centres.iter_mut().zip(node) {
                *c = centre(p);
            }
            let ranks = stable_ranks_sse2(&centres, n);
            // SAFETY: the CPU has AVX2
            assert_eq!(
                ranks,
                unsafe { simd::stable_ranks_avx2(&centres, n) },
                "{n}"
            );
            for a in 0..3 {
                // a permutation of 0..n per axis
                let mut seen: Vec<i32> = ranks[..n].iter().map(|r| r[a]).collect();
                seen.sort();
                assert_eq!(seen, (0..n as i32).collect::<Vec<_>>(), "{n}");
            }
            let mut orders = [[0u8; SMALL_SWEEP]; 3];
            for (i, r) in ranks[..n].iter().enumerate() {
                for a in 0..3 {
                    orders[a][r[a] as usize] = i as u8;
                }
            }
            for block in [1, 4] {
                let blocks: BlocksOf = std::array::from_fn(|k| k.div_ceil(block) as f64);
                let want = sweep_costs_sse2(node, &orders, &blocks);
                // SAFETY: the CPU has AVX2
                let got = unsafe { simd::sweep_costs_avx2(node, &orders, &blocks) };
                assert!(want.0.is_finite() && 0 < want.2 && want.2 < n, "{want:?}");
                assert_eq!(
                    (want.0.to_bits(), want.1, want.2),
                    (got.0.to_bits(), got.1, got.2)
                );
            }
        }
    }

    /// The depth, SAH cost and leaf count added up during the build equal those of a walk
    /// over the finished nodes from the root, for a leaf-only tree and parallel ones.
    #[test]
    fn the_build_statistics_are_those_of_a_walk_from_the_root() {
        for n in [1, 3, 40, 3 * PAR_PARTITION] {
            let (mut prims, mut ids) = random_prims(n);
            let params = Params::sah(16, 4);
            let (nodes, root, stats) = build_wide(&mut prims, &mut ids, &params, |_, leaf| {
                LEAF_BIT | leaf.len() as u32
            });
            // a leaf's cost: its blocks of 4
            let cost = |r: u32| (r & !LEAF_BIT).div_ceil(4) as f64;
            let box_area = |b: &Aabb| {
                let lo = f32x4::from([b.min.x, b.min.y, b.min.z, 0.0]);
                let hi = f32x4::from([b.max.x, b.max.y, b.max.z, 0.0]);
                area(lo, hi)
            };
            let root_area = box_area(&nodes[root as usize].bounds());
            let (mut depth, mut sah, mut leaves) = (0, 0.0, 0);
            let mut stack = vec![(root, 1usize, root_area)];
            while let Some((r, d, a)) = stack.pop() {
                depth = depth.max(d);
                sah += a / root_area;
                let node = &nodes[r as usize];
                for k in 0..WIDTH {
                    let c = node.child[k];
                    if c == EMPTY {
                        continue;
                    }
                    let ca = box_area(&node.child_box(k));
                    depth = depth.max(d + 1);
                    if c & LEAF_BIT != 0 {
                        leaves += 1;
                        sah += cost(c) * ca / root_area;
                    } else {
                        stack.push((c, d + 1, ca));
                    }
                }
            }
            if n > 1000 {
                assert!(
                    nodes.len() > 1000 && depth > 3,
                    "{} nodes, depth {depth}",
                    nodes.len()
                );
            }
            assert_eq!((stats.max_depth, stats.leaves), (depth, leaves), "n = {n}");
            assert!(
                (stats.sah - sah).abs() <= 1e-12 * sah,
                "n = {n}: {} against {sah}",
                stats.sah
            );
        }
    }

    /// The same tree, bit for bit, from the AVX2 passes and from the baseline passes (so
    /// it does not depend on the CPU), with the parallel binning and partition in use.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_tree_does_not_depend_on_the_simd_passes() {
        use std::sync::atomic::Ordering::Relaxed;
        let (prims, ids) = prims_with_signed_zeros(3 * PAR_PARTITION);
        let params = Params::sah(4, 4);
        let build = || {
            let (mut p, mut i) = (prims.clone(), ids.clone());
            let mut leaves = Vec::new();
            let (nodes, root, _) = build_wide(&mut p, &mut i, &params, |start, leaf| {
                leaves.push((start, leaf.to_vec()));
                LEAF_BIT | (leaves.len() - 1) as u32
            });
            (format!("{nodes:?}"), nodes.len(), root, bits(&p), i, leaves)
        };
        let fast = build();
        simd::FORCE_BASELINE.store(true, Relaxed);
        let base = build();
        simd::FORCE_BASELINE.store(false, Relaxed);
        assert!(fast.1 > prims.len() / 32, "{} nodes", fast.1);
        assert_eq!(fast, base);
    }

    #[test]
    fn a_reused_scratch_gives_the_tree_of_a_fresh_one() {
        let params = Params::sah(4, 4);
        let build = |prims: &[PrimRef], ids: &[u32]| {
            let (mut p, mut i) = (prims.to_vec(), ids.to_vec());
            let mut leaves = Vec::new();
            let (nodes, root, _) = build_wide(&mut p, &mut i, &params, |start, leaf| {
                leaves.push((start, leaf.to_vec()));
                LEAF_BIT | (leaves.len() - 1) as u32
            });
            (format!("{nodes:?}"), nodes.len(), root, bits(&p), i, leaves)
        };
        let (big, big_ids) = prims_with_signed_zeros(3 * PAR_PARTITION);
        let (small, small_ids) = random_prims(3000);
        // a new one-thread pool has a new thread: its first build starts from new scratch
        let pool = || {
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .expect("a one-thread pool")
        };
        let fresh = pool().install(|| build(&big, &big_ids));
        let reused = pool().install(|| {
            let small_tree = build(&small, &small_ids);
            assert!(small_tree.1 > 3000 / 32, "{} nodes", small_tree.1);
            build(&big, &big_ids)
        });
        assert!(fresh.1 > big.len() / 32, "{} nodes", fresh.1);
        assert_eq!(fresh, reused);
    }

    #[test]
    fn prim_refs_are_those_of_a_sequential_filter_map() {
        let (prims, _) = random_prims(3 * PRIM_CHUNK + 77);
        // none in chunk 1, every third elsewhere, the last one
        let keep = |i: usize| {
            !(PRIM_CHUNK..2 * PRIM_CHUNK).contains(&i)
                && (i.is_multiple_of(3) || i == prims.len() - 1)
        };
        let make = |i: usize| keep(i).then_some(prims[i]);
        let (got, ids) = prim_refs(prims.len(), make);
        let want: Vec<usize> = (0..prims.len()).filter(|&i| keep(i)).collect();
        assert_eq!(ids, want.iter().map(|&i| i as u32).collect::<Vec<_>>());
        let want_prims: Vec<PrimRef> = want.iter().map(|&i| prims[i]).collect();
        assert_eq!(bits(&got), bits(&want_prims));
        assert_eq!(prim_refs(prims.len(), |_| None).0.len(), 0);
        let (all, all_ids) = prim_refs(prims.len(), |i| Some(prims[i]));
        assert_eq!((bits(&all), all_ids.len()), (bits(&prims), prims.len()));
    }

    #[test]
    fn parallel_partition_moves_every_primitive_where_the_sequential_one_does() {
        let (prims, ids) = random_prims(3 * PAR_CHUNK + 123);
        let m = Mapping::new(&info_seq(&prims), MAX_BINS);
        for (a, k) in [(0, 12), (1, 16), (2, 20)] {
            let left = prims.iter().filter(|p| m.bin(p)[a] < k).count();
            assert!(PAR_CHUNK < left && left < prims.len() - PAR_CHUNK, "{left}");
            let (mut sp, mut si) = (prims.clone(), ids.clone());
            let (mid, li, ri) = partition_hoare(&mut sp, &mut si, &m, a, k);
            let (mut pp, mut pi) = (prims.clone(), ids.clone());
            let par = partition_par(&mut pp, &mut pi, &m, a, k, left);
            let (pmid, pli, pri) = par.expect("the left count is right");
            assert_eq!((mid, pmid), (left, left));
            assert_eq!(si, pi, "axis {a}, bin {k}");
            assert_eq!(bits(&sp), bits(&pp));
            assert_eq!(info_bits(&li), info_bits(&pli));
            assert_eq!(info_bits(&ri), info_bits(&pri));
            // a wrong left count is refused before anything moves
            let (mut wp, mut wi) = (prims.clone(), ids.clone());
            assert!(partition_par(&mut wp, &mut wi, &m, a, k, left + 1).is_none());
            assert_eq!((bits(&wp), wi), (bits(&prims), ids.clone()));
        }
    }

    #[test]
    fn a_build_with_workers_kept_awake_returns_its_result_on_any_pool() {
        // parallel work inside, on pools of one to three threads, alone and nested in
        // itself: the spinning worker must neither change the result nor wait forever
        let work = || {
            (0..100_000u64)
                .into_par_iter()
                .map(|i| i * i % 7)
                .sum::<u64>()
        };
        let expected: u64 = (0..100_000u64).map(|i| i * i % 7).sum();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a thread pool");
            assert_eq!(pool.install(|| with_workers_awake(work)), expected);
            let nested = pool.install(|| with_workers_awake(|| with_workers_awake(work) + 1));
            assert_eq!(nested, expected + 1, "{threads} threads");
        }
        assert_eq!(with_workers_awake(work), expected);
    }
}
