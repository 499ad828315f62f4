//! AVX2 copies of the builder's passes over the primitives (binning, bounds, partition
//! scan, SAH sweeps). Each gives the results of its baseline twin in `build.rs` bit for
//! bit (the same f32 / f64 operations, in the same order where the order matters), so
//! the tree does not depend on the CPU; it is faster because a box grows by one 8-lane
//! minimum of (`lo`, `-hi`) instead of a minimum and a maximum.

use std::arch::x86_64::*;
use std::sync::OnceLock;

use wide::f32x4;

use super::{Bins, BlocksOf, Info, MAX_BINS, Mapping, PrimRef, Ranks, SMALL_SWEEP};

/// Set by tests to run the baseline passes on an AVX2 machine.
#[cfg(test)]
pub(super) static FORCE_BASELINE: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// Whether the AVX2 passes run (checked once).
#[inline(always)]
pub(super) fn has_avx2() -> bool {
    #[cfg(test)]
    if FORCE_BASELINE.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    static AVX2: OnceLock<bool> = OnceLock::new();
    *AVX2.get_or_init(|| std::arch::is_x86_feature_detected!("avx2"))
}

#[inline(always)]
fn load(v: &f32x4) -> __m128 {
    // SAFETY: reads the 4 lanes of `v`
    unsafe { _mm_loadu_ps(v.as_array().as_ptr()) }
}

#[inline(always)]
fn store(v: __m128) -> f32x4 {
    let mut out = [0f32; 4];
    // SAFETY: writes the 4 lanes of `out`
    unsafe { _mm_storeu_ps(out.as_mut_ptr(), v) };
    f32x4::from(out)
}

/// The mapping's constants, loaded once per pass.
#[derive(Clone, Copy)]
struct Map {
    clo: __m128,
    scale: __m128,
    top: __m128,
}

impl Map {
    fn new(m: &Mapping) -> Map {
        Map {
            clo: load(&m.clo),
            scale: load(&m.scale),
            top: load(&m.top),
        }
    }
}

/// One primitive, ready to be binned or grown into bounds: its box as (`lo`, `-hi`), its
/// centroid (`c`, `-c`) and its bin indices.
#[derive(Clone, Copy)]
struct Prim {
    bounds: __m256,
    centre: __m256,
    bin: __m128i,
}

/// [`Prim`] of `p`: the centroid and bin as in `centre` and `Mapping::bin`.
#[inline]
#[target_feature(enable = "avx2")]
fn prepare(p: &PrimRef, m: &Map) -> Prim {
    let (lo, hi) = (load(&p.lo), load(&p.hi));
    let sign = _mm_set1_ps(-0.0);
    let half = _mm_set1_ps(0.5);
    let c = _mm_add_ps(_mm_mul_ps(lo, half), _mm_mul_ps(hi, half));
    let t = _mm_mul_ps(_mm_sub_ps(c, m.clo), m.scale);
    let bin = _mm_cvttps_epi32(_mm_min_ps(_mm_max_ps(t, _mm_setzero_ps()), m.top));
    Prim {
        bounds: _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(lo), _mm_xor_ps(hi, sign)),
        centre: _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(c), _mm_xor_ps(c, sign)),
        bin,
    }
}

/// Bounds and centroid bounds being grown, as (`lo`, `-hi`).
#[derive(Clone, Copy)]
struct Acc {
    bounds: __m256,
    centre: __m256,
}

impl Acc {
    #[inline]
    #[target_feature(enable = "avx2")]
    fn empty() -> Acc {
        let inf = _mm256_set1_ps(f32::INFINITY);
        Acc {
            bounds: inf,
            centre: inf,
        }
    }
    /// As `Info::grow`: the primitive is the second operand of each minimum.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn grow(&mut self, p: &Prim) {
        self.bounds = _mm256_min_ps(self.bounds, p.bounds);
        self.centre = _mm256_min_ps(self.centre, p.centre);
    }
    #[inline]
    #[target_feature(enable = "avx2")]
    fn info(self) -> Info {
        let sign = _mm_set1_ps(-0.0);
        let (b, c) = (self.bounds, self.centre);
        Info {
            lo: store(_mm256_castps256_ps128(b)),
            hi: store(_mm_xor_ps(_mm256_extractf128_ps::<1>(b), sign)),
            clo: store(_mm256_castps256_ps128(c)),
            chi: store(_mm_xor_ps(_mm256_extractf128_ps::<1>(c), sign)),
        }
    }
}

/// `bin_seq_sse2`: bins `prims` into both sets of `b` (not folded).
#[target_feature(enable = "avx2")]
pub(super) fn bin_seq_avx2(prims: &[PrimRef], m: &Mapping, b: &mut Bins) {
    let m = Map::new(m);
    let mut add = |set: usize, p: &PrimRef| {
        let q = prepare(p, &m);
        let k = [
            _mm_cvtsi128_si32(q.bin),
            _mm_extract_epi32::<1>(q.bin),
            _mm_extract_epi32::<2>(q.bin),
        ];
        for a in 0..3 {
            let k = (set + k[a] as usize) & (2 * MAX_BINS - 1);
            let bin = (&mut b.boxes[a][k]) as *mut _ as *mut f32;
            // SAFETY: `bin` is a 32-byte aligned `BinBox` of 8 f32 lanes (lo, -hi)
            unsafe { _mm256_store_ps(bin, _mm256_min_ps(_mm256_load_ps(bin), q.bounds)) };
            b.n[a][k] += 1;
        }
    };
    let mut pairs = prims.chunks_exact(2);
    for pair in &mut pairs {
        add(0, &pair[0]);
        add(MAX_BINS, &pair[1]);
    }
    for p in pairs.remainder() {
        add(0, p);
    }
}

/// `info_sse2`: bounds and centroid bounds of `prims`.
#[target_feature(enable = "avx2")]
pub(super) fn info_avx2(prims: &[PrimRef]) -> Info {
    // the mapping only feeds the (unused) bin indices
    let m = Map {
        clo: _mm_setzero_ps(),
        scale: _mm_setzero_ps(),
        top: _mm_setzero_ps(),
    };
    let mut acc = Acc::empty();
    for p in prims {
        acc.grow(&prepare(p, &m));
    }
    acc.info()
}

/// `scan_chunk_sse2`, without a data-dependent branch: each primitive grows both sides,
/// the other side by an infinite box (bounds do not depend on the order they are grown
/// in, see `PrimRef::new`), and its position is written whether it counts or not.
#[target_feature(enable = "avx2")]
pub(super) fn scan_chunk_avx2(
    chunk: &[PrimRef],
    m: &Mapping,
    a: usize,
    k: i32,
    in_left: bool,
    out: &mut [u32],
) -> (Info, Info, usize) {
    let m = Map::new(m);
    let kv = _mm_set1_epi32(k);
    let axis = _mm256_set1_epi32(a as i32);
    let inf = _mm256_set1_ps(f32::INFINITY);
    let (mut li, mut ri) = (Acc::empty(), Acc::empty());
    let out = &mut out[..chunk.len()];
    let mut count = 0;
    for (i, p) in chunk.iter().enumerate() {
        let q = prepare(p, &m);
        let below = _mm_cmplt_epi32(q.bin, kv);
        // all lanes set when the primitive goes left (lane `a` of `below`, broadcast)
        let left = _mm256_permutevar8x32_epi32(_mm256_castsi128_si256(below), axis);
        let left = _mm256_castsi256_ps(left);
        li.bounds = _mm256_min_ps(li.bounds, _mm256_blendv_ps(inf, q.bounds, left));
        li.centre = _mm256_min_ps(li.centre, _mm256_blendv_ps(inf, q.centre, left));
        ri.bounds = _mm256_min_ps(ri.bounds, _mm256_blendv_ps(q.bounds, inf, left));
        ri.centre = _mm256_min_ps(ri.centre, _mm256_blendv_ps(q.centre, inf, left));
        let goes_left = (_mm_movemask_ps(_mm_castsi128_ps(below)) >> a) & 1 != 0;
        out[count] = i as u32;
        count += (goes_left != in_left) as usize;
    }
    (li.info(), ri.info(), count)
}

/// `area` of the box (`lo`, `-hi`) `b`, with the same f64 operations in the same order:
/// `h - l` is `-(l + (-h))` exactly (rounding is symmetric), and the sign of a zero
/// difference is lost in the maximum with `+0` as in `area_sse2`.
#[inline]
#[target_feature(enable = "avx2")]
fn area(b: __m256) -> f64 {
    let lo = _mm256_cvtps_pd(_mm256_castps256_ps128(b));
    let nhi = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(b));
    let diff = _mm256_xor_pd(_mm256_add_pd(nhi, lo), _mm256_set1_pd(-0.0));
    // (dx, dy, dz, _), then (dx*dy, dy*dz, dz*dx, _)
    let d = _mm256_max_pd(diff, _mm256_setzero_pd());
    let p = _mm256_mul_pd(d, _mm256_permute4x64_pd::<0b11_00_10_01>(d));
    let xy = _mm256_castpd256_pd128(p);
    let s = _mm_add_sd(xy, _mm_unpackhi_pd(xy, xy));
    _mm_cvtsd_f64(_mm_add_sd(s, _mm256_extractf128_pd::<1>(p)))
}

/// The box (`lo`, `-hi`) of `p`.
#[inline]
#[target_feature(enable = "avx2")]
fn bounds(p: &PrimRef) -> __m256 {
    let hi = _mm_xor_ps(load(&p.hi), _mm_set1_ps(-0.0));
    _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(load(&p.lo)), hi)
}

/// `sweep_costs_sse2`.
#[target_feature(enable = "avx2")]
pub(super) fn sweep_costs_avx2(
    prims: &[PrimRef],
    orders: &[[u8; SMALL_SWEEP]; 3],
    blocks: &BlocksOf,
) -> (f64, usize, usize) {
    let n = prims.len();
    let mut boxes = [_mm256_setzero_ps(); SMALL_SWEEP];
    for (b, p) in boxes.iter_mut().zip(prims) {
        *b = bounds(p);
    }
    let mut best = (f64::INFINITY, 0usize, 0usize);
    let inf = _mm256_set1_ps(f32::INFINITY);
    for (a, ord) in orders.iter().enumerate() {
        let mut rcost = [0f64; SMALL_SWEEP];
        let mut right = inf;
        for k in (1..n).rev() {
            right = _mm256_min_ps(right, boxes[ord[k] as usize & (SMALL_SWEEP - 1)]);
            rcost[k] = area(right) * blocks[n - k];
        }
        let mut left = inf;
        for k in 1..n {
            left = _mm256_min_ps(left, boxes[ord[k - 1] as usize & (SMALL_SWEEP - 1)]);
            let c = area(left) * blocks[k] + rcost[k];
            if c < best.0 {
                best = (c, a, k);
            }
        }
    }
    best
}

/// `best_binned_split_sse2`.
#[target_feature(enable = "avx2")]
pub(super) fn best_binned_split_avx2(
    bins: &Bins,
    nb: usize,
    n: usize,
    scale: &[f32; 4],
    blocks: impl Fn(usize) -> f64,
) -> (f64, usize, usize) {
    let mut best = (f64::INFINITY, 0usize, 0usize);
    let inf = _mm256_set1_ps(f32::INFINITY);
    let bin = |a: usize, k: usize| {
        let b = &bins.boxes[a][k] as *const _ as *const f32;
        // SAFETY: `b` is a 32-byte aligned `BinBox` of 8 f32 lanes (lo, -hi)
        unsafe { _mm256_load_ps(b) }
    };
    for a in 0..3 {
        if scale[a] == 0.0 {
            continue;
        }
        let mut rcost = [0.0f64; MAX_BINS];
        let mut right = inf;
        let mut rn = 0usize;
        for k in (1..nb).rev() {
            right = _mm256_min_ps(right, bin(a, k));
            rn += bins.n[a][k] as usize;
            rcost[k] = area(right) * blocks(rn);
        }
        let mut left = inf;
        let mut ln = 0usize;
        for k in 1..nb {
            left = _mm256_min_ps(left, bin(a, k - 1));
            ln += bins.n[a][k - 1] as usize;
            if ln == 0 || ln == n {
                continue;
            }
            let c = area(left) * blocks(ln) + rcost[k];
            if c < best.0 {
                best = (c, a, k);
            }
        }
    }
    best
}

/// `stable_ranks_sse2`, two primitives `i`, `i + 1` at a time (one per 128-bit half), each
/// comparison counted by subtracting its mask (-1) from an integer count.
#[target_feature(enable = "avx2")]
pub(super) fn stable_ranks_avx2(centres: &[f32x4; SMALL_SWEEP], n: usize) -> Ranks {
    let mut rank = [[0i32; 4]; SMALL_SWEEP];
    let c: [__m128; SMALL_SWEEP] = std::array::from_fn(|i| load(&centres[i]));
    let n = n.min(SMALL_SWEEP);
    let mut i = 0;
    while i + 1 < n {
        let pair = _mm256_set_m128(c[i + 1], c[i]);
        let mut r = _mm256_setzero_si256();
        // j before both: counted when not greater; j after both: when smaller
        for cj in &c[..i] {
            let cj = _mm256_set_m128(*cj, *cj);
            r = _mm256_sub_epi32(
                r,
                _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(cj, pair)),
            );
        }
        for cj in &c[i + 2..n] {
            let cj = _mm256_set_m128(*cj, *cj);
            r = _mm256_sub_epi32(
                r,
                _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LT_OQ>(cj, pair)),
            );
        }
        // each against the other: i is before i + 1
        let first = _mm_castps_si128(_mm_cmplt_ps(c[i + 1], c[i]));
        let second = _mm_castps_si128(_mm_cmple_ps(c[i], c[i + 1]));
        r = _mm256_sub_epi32(r, _mm256_set_m128i(second, first));
        let (lo, hi) = (_mm256_castsi256_si128(r), _mm256_extracti128_si256::<1>(r));
        // SAFETY: each store writes the 4 lanes of one rank
        unsafe {
            _mm_storeu_si128(rank[i].as_mut_ptr() as *mut __m128i, lo);
            _mm_storeu_si128(rank[i + 1].as_mut_ptr() as *mut __m128i, hi);
        }
        i += 2;
    }
    if i < n {
        // the last one, after all others
        let mut r = _mm_setzero_si128();
        for cj in &c[..i] {
            r = _mm_sub_epi32(r, _mm_castps_si128(_mm_cmple_ps(*cj, c[i])));
        }
        // SAFETY: writes the 4 lanes of one rank
        unsafe { _mm_storeu_si128(rank[i].as_mut_ptr() as *mut __m128i, r) };
    }
    rank
}
