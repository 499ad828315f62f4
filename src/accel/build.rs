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

/// Most SAH bins per axis (used for large nodes; small nodes use fewer).
const MAX_BINS: usize = 32;
/// Below this many primitives a subtree is built on one thread.
const PAR_SUBTREE: usize = 4096;
/// Above this many primitives the binning pass itself is split over threads.
const PAR_BINNING: usize = 65536;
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
    /// From corner coordinates.
    pub fn new(lo: [f32; 3], hi: [f32; 3]) -> Self {
        PrimRef {
            lo: f32x4::from([lo[0], lo[1], lo[2], 0.0]),
            hi: f32x4::from([hi[0], hi[1], hi[2], 0.0]),
        }
    }
}

/// Cost model and leaf limits.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Params {
    pub max_leaf: usize,
    /// Leaf cost granularity; a power of two.
    pub block: usize,
    pub trav_cost: f32,
    pub isect_cost: f32,
}

/// Half the surface area, in f64: boxes the scene validator accepts (coordinates up
/// to `f32::MAX`) have extents and areas beyond the f32 range, and an infinite cost
/// would make every split look alike.
#[inline(always)]
pub(crate) fn area(lo: f32x4, hi: f32x4) -> f64 {
    let (l, h) = (lo.to_array(), hi.to_array());
    let d = |a: usize| (h[a] as f64 - l[a] as f64).max(0.0);
    let (dx, dy, dz) = (d(0), d(1), d(2));
    dx * dy + dy * dz + dz * dx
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

/// Per-axis bins (only the first `nb` are used for a node). Each axis has two sets,
/// bins `k` and `MAX_BINS + k`, filled by alternate primitives and then merged:
/// consecutive primitives often fall into the same bin, and with one set each update
/// would wait for the previous one's store.
#[derive(Clone)]
pub(crate) struct Bins {
    lo: [[f32x4; 2 * MAX_BINS]; 3],
    hi: [[f32x4; 2 * MAX_BINS]; 3],
    n: [[u32; 2 * MAX_BINS]; 3],
}

impl Bins {
    fn new() -> Box<Self> {
        Box::new(Bins {
            lo: [[INF4; 2 * MAX_BINS]; 3],
            hi: [[NINF4; 2 * MAX_BINS]; 3],
            n: [[0; 2 * MAX_BINS]; 3],
        })
    }
    fn reset(&mut self, nb: usize) {
        for a in 0..3 {
            for set in [0, MAX_BINS] {
                self.lo[a][set..set + nb].fill(INF4);
                self.hi[a][set..set + nb].fill(NINF4);
                self.n[a][set..set + nb].fill(0);
            }
        }
    }
    /// Adds `p` to bins `k` (per axis) of set `set` (0 or `MAX_BINS`).
    #[inline(always)]
    fn add(&mut self, set: usize, k: [i32; 4], p: &PrimRef) {
        for a in 0..3 {
            let k = set + k[a] as usize;
            self.lo[a][k] = self.lo[a][k].fast_min(p.lo);
            self.hi[a][k] = self.hi[a][k].fast_max(p.hi);
            self.n[a][k] += 1;
        }
    }
    /// Merges the second set into the first (bins `..nb`).
    fn fold(&mut self, nb: usize) {
        for a in 0..3 {
            for k in 0..nb {
                self.lo[a][k] = self.lo[a][k].fast_min(self.lo[a][MAX_BINS + k]);
                self.hi[a][k] = self.hi[a][k].fast_max(self.hi[a][MAX_BINS + k]);
                self.n[a][k] += self.n[a][MAX_BINS + k];
            }
        }
    }
    /// Merges the first sets of two bin arrays.
    fn merge(mut self: Box<Self>, o: Box<Bins>) -> Box<Bins> {
        for a in 0..3 {
            for k in 0..MAX_BINS {
                self.lo[a][k] = self.lo[a][k].fast_min(o.lo[a][k]);
                self.hi[a][k] = self.hi[a][k].fast_max(o.hi[a][k]);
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
    let mut pairs = prims.chunks_exact(2);
    for pair in &mut pairs {
        b.add(0, m.bin(&pair[0]), &pair[0]);
        b.add(MAX_BINS, m.bin(&pair[1]), &pair[1]);
    }
    for p in pairs.remainder() {
        b.add(0, m.bin(p), p);
    }
    b.fold(nb);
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
#[inline(always)]
fn stable_ranks(centres: &[f32x4; SMALL_SWEEP], n: usize) -> [[i32; 4]; SMALL_SWEEP] {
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

/// Exact SAH sweep for small nodes (`n <= SMALL_SWEEP`).
#[inline(never)]
fn sweep_split(prims: &mut [PrimRef], ids: &mut [u32], inf: &Info, p: &Params) -> Split {
    let n = prims.len();
    let shift = p.block.trailing_zeros();
    let blocks_of =
        std::array::from_fn::<f64, { SMALL_SWEEP + 1 }, _>(|k| ((k + p.block - 1) >> shift) as f64);
    let blocks = |k: usize| blocks_of[k];
    let mut orders = [[0u8; SMALL_SWEEP]; 3];
    let mut best = (f64::INFINITY, 0usize, 0usize);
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
    for (a, ord) in orders.iter().enumerate() {
        // Sweep the split positions: right boxes first, then left boxes
        let mut rcost = [0f64; SMALL_SWEEP];
        let (mut lo, mut hi) = (INF4, NINF4);
        for k in (1..n).rev() {
            let pr = &prims[ord[k] as usize];
            lo = lo.fast_min(pr.lo);
            hi = hi.fast_max(pr.hi);
            rcost[k] = area(lo, hi) * blocks(n - k);
        }
        let (mut lo, mut hi) = (INF4, NINF4);
        for k in 1..n {
            let pr = &prims[ord[k - 1] as usize];
            lo = lo.fast_min(pr.lo);
            hi = hi.fast_max(pr.hi);
            let c = area(lo, hi) * blocks(k) + rcost[k];
            if c < best.0 {
                best = (c, a, k);
            }
        }
    }
    let (cost, a, k) = best;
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
        *bins = *par;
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
    let mut best = (f64::INFINITY, 0usize, 0usize);
    for a in 0..3 {
        if scale[a] == 0.0 {
            continue;
        }
        // right-to-left sweep
        let mut rcost = [0.0f64; MAX_BINS];
        let mut rlo = INF4;
        let mut rhi = NINF4;
        let mut rn = 0usize;
        for k in (1..nb).rev() {
            rlo = rlo.fast_min(bins.lo[a][k]);
            rhi = rhi.fast_max(bins.hi[a][k]);
            rn += bins.n[a][k] as usize;
            rcost[k] = area(rlo, rhi) * blocks(rn);
        }
        let mut llo = INF4;
        let mut lhi = NINF4;
        let mut ln = 0usize;
        for k in 1..nb {
            llo = llo.fast_min(bins.lo[a][k - 1]);
            lhi = lhi.fast_max(bins.hi[a][k - 1]);
            ln += bins.n[a][k - 1] as usize;
            if ln == 0 || ln == n {
                continue;
            }
            let c = area(llo, lhi) * blocks(ln) + rcost[k];
            if c < best.0 {
                best = (c, a, k);
            }
        }
    }
    best
}

/// Reorders `prims` / `ids` so that those whose bin on axis `a` is below `k` come first
/// (Hoare: each primitive is classified once and only misplaced pairs are swapped).
/// Returns the count of the left side and the bounds of both sides.
#[inline(never)]
fn partition(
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
    // blocks of `p.block` (a power of two) primitives, without an integer division
    let shift = p.block.trailing_zeros();
    let blocks = |k: usize| ((k + p.block - 1) >> shift) as f64;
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
    let (mid, li, ri) = partition(prims, ids, &m, a, k as i32);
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
}

/// Per-thread scratch of a sequential subtree build: the bins, and a stack of the children
/// being built (each wide node pushes its children and pops them when done).
struct Scratch {
    bins: Box<Bins>,
    cands: Vec<Cand>,
}

/// Builds the subtree of `c` (primitives of `prims`, which starts at global index
/// `offset`) into `piece`, on this thread. Returns its local reference.
fn build_seq(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    offset: usize,
    c: Cand,
    p: &Params,
    scratch: &mut Scratch,
    piece: &mut Piece,
) -> u32 {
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
    let idx = piece.nodes.len();
    piece.nodes.push(wide_node(&scratch.cands[base..]));
    for k in 0..scratch.cands.len() - base {
        let c = scratch.cands[base + k];
        let r = build_seq(prims, ids, offset, c, p, scratch, piece);
        set_child(&mut piece.nodes[idx], k, r);
    }
    scratch.cands.truncate(base);
    idx as u32
}

/// The top of the wide tree, built in parallel: nodes whose children were built by
/// separate tasks, down to pieces built on one thread.
enum Top {
    Node(Box<Node>, Vec<Top>),
    Piece(Piece, u32),
}

/// Builds the subtree of `c` (all of `prims`, which starts at global index `offset`),
/// its children in parallel while they are large.
fn build_par(prims: &mut [PrimRef], ids: &mut [u32], offset: usize, c: Cand, p: &Params) -> Top {
    if c.n < PAR_SUBTREE || c.is_leaf() {
        let mut piece = Piece::default();
        let mut scratch = Scratch {
            bins: Bins::new(),
            cands: Vec::with_capacity(8 * WIDTH),
        };
        let r = build_seq(prims, ids, offset, c, p, &mut scratch, &mut piece);
        return Top::Piece(piece, r);
    }
    // Choose the children, splitting each opened pair on two threads
    let mut ch = Vec::with_capacity(WIDTH);
    wide_children(c, &mut ch, |c, mid, li, ri| {
        let d = c.depth + 1;
        let (pl, pr) = prims[c.start..c.start + c.n].split_at_mut(mid);
        let (il, ir) = ids[c.start..c.start + c.n].split_at_mut(mid);
        let (l, mut r) = rayon::join(
            || Cand::new(pl, il, 0, mid, d, li, p, &mut Bins::new()),
            || Cand::new(pr, ir, 0, c.n - mid, d, ri, p, &mut Bins::new()),
        );
        let l = Cand {
            start: c.start,
            ..l
        };
        r.start = c.start + mid;
        (l, r)
    });
    let node = wide_node(&ch);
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
    let kids = jobs
        .into_par_iter()
        .map(|(pc, ic, start, c)| build_par(pc, ic, start, c, p))
        .collect();
    Top::Node(Box::new(node), kids)
}

/// Appends the tree `t` to `nodes` / `leaves` in depth-first pre-order; returns its
/// reference (leaf references are `LEAF_BIT | index into leaves`).
fn assemble(t: Top, nodes: &mut Vec<Node>, leaves: &mut Vec<(u32, u32)>) -> u32 {
    match t {
        Top::Piece(piece, root) => {
            let (nb, lb) = (nodes.len() as u32, leaves.len() as u32);
            let reloc = |r: u32| {
                if r == EMPTY {
                    EMPTY
                } else if r & LEAF_BIT != 0 {
                    r + lb
                } else {
                    r + nb
                }
            };
            nodes.extend(piece.nodes.into_iter().map(|mut n| {
                n.child = n.child.map(reloc);
                n
            }));
            leaves.extend(piece.leaves);
            reloc(root)
        }
        Top::Node(node, kids) => {
            let idx = nodes.len();
            nodes.push(*node);
            for (k, kid) in kids.into_iter().enumerate() {
                let r = assemble(kid, nodes, leaves);
                set_child(&mut nodes[idx], k, r);
            }
            idx as u32
        }
    }
}

/// Builds the `WIDTH`-wide BVH over `prims` (reordered together with `ids`): binned SAH
/// splits, each wide node taking the children of its binary split and opening the child of
/// largest area until it has `WIDTH` (the binary tree itself is never stored). Nodes are in
/// depth-first pre-order, the same for every thread count. `emit(start, leaf_ids)` is
/// called for every leaf in that order (ascending `start`) with the leaf's primitive ids
/// (`ids[start ..]`) and returns its child reference.
/// Returns the nodes and the root (`EMPTY` for no primitives; otherwise node 0, a single
/// leaf wrapped in a node so that every leaf is reached by a box test).
pub(crate) fn build_wide<F: FnMut(u32, &[u32]) -> u32>(
    prims: &mut [PrimRef],
    ids: &mut [u32],
    p: &Params,
    mut emit: F,
) -> (Vec<Node>, u32) {
    if prims.is_empty() {
        return (Vec::new(), EMPTY);
    }
    // Build the tree with leaf references local to the leaf list
    let inf = info(prims);
    let n = prims.len();
    let root = Cand::new(prims, ids, 0, n, 0, inf, p, &mut Bins::new());
    let (mut nodes, mut leaves) = (Vec::new(), Vec::new());
    if root.is_leaf() {
        let mut node = wide_node(std::slice::from_ref(&root));
        set_child(&mut node, 0, LEAF_BIT);
        nodes.push(node);
        leaves.push((0, n as u32));
    } else {
        let top = build_par(prims, ids, 0, root, p);
        nodes.reserve(top_size_hint(&top));
        assemble(top, &mut nodes, &mut leaves);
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
    (nodes, 0)
}

/// Nodes in a built top.
fn top_size_hint(t: &Top) -> usize {
    match t {
        Top::Piece(piece, _) => piece.nodes.len(),
        Top::Node(_, kids) => 1 + kids.iter().map(top_size_hint).sum::<usize>(),
    }
}

/// Depth, SAH cost and leaf count of a collapsed tree. `leaf_cost(ref)` gives the
/// intersection cost of a leaf (in blocks).
pub(crate) fn tree_stats<F: Fn(u32) -> f64>(
    nodes: &[Node],
    root: u32,
    leaf_cost: F,
) -> (usize, f64, usize) {
    if root == EMPTY {
        return (0, 0.0, 0);
    }
    if root & LEAF_BIT != 0 {
        return (1, leaf_cost(root), 1);
    }
    let box_area = |b: &Aabb| {
        if b.is_empty() {
            return 0.0;
        }
        let lo = f32x4::from([b.min.x, b.min.y, b.min.z, 0.0]);
        let hi = f32x4::from([b.max.x, b.max.y, b.max.z, 0.0]);
        area(lo, hi)
    };
    let root_area = box_area(&nodes[root as usize].bounds()).max(f64::MIN_POSITIVE);
    let mut max_depth = 0;
    let mut sah = 0.0;
    let mut leaves = 0;
    let mut stack = vec![(root, 1usize, root_area)];
    while let Some((r, d, a)) = stack.pop() {
        max_depth = max_depth.max(d);
        sah += a / root_area;
        let n = &nodes[r as usize];
        for k in 0..WIDTH {
            let c = n.child[k];
            if c == EMPTY {
                continue;
            }
            let ca = box_area(&n.child_box(k));
            if c & LEAF_BIT != 0 {
                leaves += 1;
                sah += leaf_cost(c) * ca / root_area;
                max_depth = max_depth.max(d + 1);
            } else {
                stack.push((c, d + 1, ca));
            }
        }
    }
    (max_depth, sah, leaves)
}
