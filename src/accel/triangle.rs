//! Watertight ray/triangle test: Woop, Benthin, Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2(1), 2013 (section 3, with the double-precision fallback of
//! its figure 6 for `U`, `V` or `W` equal to zero).
//!
//! One kernel, [`woop_lanes`], generic over the lane type ([`Lanes`]: scalar, `wide::f32x4`,
//! `wide::f32x8`, AVX2), performs the same IEEE f32 operations in the same order (no fused
//! multiply-add) for every lane count, so all paths return bit-identical `t`, `u`, `v` for
//! the same ray and triangle.

use std::ops::{Add, BitAnd, BitOr, Div, IndexMut, Mul, Sub};

use glam::Vec3;
use wide::{f32x4, f32x8};

use super::Ray;
use super::isa::Vec8;

/// Per-ray constants of the watertight test: the axis permutation (`kz` = the
/// largest |direction| component) and the shear constants.
#[derive(Clone, Copy, Debug)]
pub(crate) struct WoopRay {
    /// The origin permuted: `[org[kx], org[ky], org[kz]]`.
    pub org: [f32; 3],
    /// `[kx, ky, kz]`.
    pub k: [u8; 3],
    /// `[Sx, Sy, Sz]`.
    pub s: [f32; 3],
}

impl WoopRay {
    #[inline(always)]
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        let a = dir.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = if kz == 2 { 0 } else { kz + 1 };
        let mut ky = if kx == 2 { 0 } else { kx + 1 };
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let dz = dir[kz];
        WoopRay {
            org: [origin[kx], origin[ky], origin[kz]],
            k: [kx as u8, ky as u8, kz as u8],
            s: [dir[kx] / dz, dir[ky] / dz, 1.0 / dz],
        }
    }
}

/// The axis permutation `k` as indices. They are below 3 already; the `min` tells the
/// compiler so, which removes the bounds checks of the nine permuted vertex loads of every
/// leaf test.
#[inline(always)]
pub(crate) fn axes(k: [u8; 3]) -> [usize; 3] {
    k.map(|a| usize::from(a).min(2))
}

impl WoopRay {
    /// [`axes`] of this ray.
    #[inline(always)]
    pub fn axes(&self) -> [usize; 3] {
        axes(self.k)
    }
}

/// Recomputes the three edge functions in double precision (paper, fig. 6).
#[inline(never)]
#[cold]
pub(crate) fn uvw_f64(ax: f32, ay: f32, bx: f32, by: f32, cx: f32, cy: f32) -> (f32, f32, f32) {
    let (ax, ay, bx, by, cx, cy) = (
        ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
    );
    (
        (cx * by - cy * bx) as f32,
        (ax * cy - ay * cx) as f32,
        (bx * ay - by * ax) as f32,
    )
}

/// [`uvw_f64`] for the lanes of `m`: `xy = [ax, ay, bx, by, cx, cy]`, `uvw` overwritten.
/// Out of line (rarely taken), so that the 8-lane kernels around it stay small enough to
/// be inlined into the packet loops.
#[inline(never)]
#[cold]
fn uvw_f64_lanes<A: IndexMut<usize, Output = f32>>(mut m: u32, xy: &[A; 6], uvw: &mut [A; 3]) {
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        let [ax, ay, bx, by, cx, cy] = xy;
        (uvw[0][l], uvw[1][l], uvw[2][l]) = uvw_f64(ax[l], ay[l], bx[l], by[l], cx[l], cy[l]);
    }
}

/// SIMD lanes (or one scalar lane) that the watertight test runs on: `f32`, `wide::f32x4`,
/// `wide::f32x8` and the AVX2 kernels' `__m256`. Every implementation does plain IEEE f32
/// lane operations (no FMA), so all give the same bits per lane.
pub(crate) trait Lanes:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// One value per lane.
    type Array: Copy + IndexMut<usize, Output = f32>;
    /// A per-lane truth value (`bool` for one lane, all-ones lanes for SIMD).
    type Mask: Copy + BitAnd<Output = Self::Mask> + BitOr<Output = Self::Mask>;
    fn zero() -> Self;
    fn to_lanes(self) -> Self::Array;
    fn from_lanes(a: Self::Array) -> Self;
    fn eq(self, o: Self) -> Self::Mask;
    fn ge(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    /// Lane minimum and maximum (a NaN operand gives either operand: the test rejects NaN
    /// lanes by their `det`).
    fn min(self, o: Self) -> Self;
    fn max(self, o: Self) -> Self;
    /// `a & !b`.
    fn and_not(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// Bit `l` set = lane `l` true.
    fn bits(m: Self::Mask) -> u32;
}

impl Lanes for f32 {
    type Array = [f32; 1];
    type Mask = bool;
    #[inline(always)]
    fn zero() -> Self {
        0.0
    }
    #[inline(always)]
    fn to_lanes(self) -> [f32; 1] {
        [self]
    }
    #[inline(always)]
    fn from_lanes(a: [f32; 1]) -> Self {
        a[0]
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        f32::min(self, o)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        f32::max(self, o)
    }
    #[inline(always)]
    fn and_not(a: bool, b: bool) -> bool {
        a & !b
    }
    #[inline(always)]
    fn bits(m: bool) -> u32 {
        m as u32
    }
}

/// [`Lanes`] for a `wide` vector type.
macro_rules! wide_lanes {
    ($t:ty, $n:literal) => {
        impl Lanes for $t {
            type Array = [f32; $n];
            type Mask = $t;
            #[inline(always)]
            fn zero() -> Self {
                <$t>::ZERO
            }
            #[inline(always)]
            fn to_lanes(self) -> [f32; $n] {
                self.to_array()
            }
            #[inline(always)]
            fn from_lanes(a: [f32; $n]) -> Self {
                <$t>::from(a)
            }
            #[inline(always)]
            fn eq(self, o: Self) -> Self {
                self.simd_eq(o)
            }
            #[inline(always)]
            fn ge(self, o: Self) -> Self {
                self.simd_ge(o)
            }
            #[inline(always)]
            fn le(self, o: Self) -> Self {
                self.simd_le(o)
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                self.fast_min(o)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                self.fast_max(o)
            }
            #[inline(always)]
            fn and_not(a: Self, b: Self) -> Self {
                a & !b
            }
            #[inline(always)]
            fn bits(m: Self) -> u32 {
                m.to_bitmask()
            }
        }
    };
}
wide_lanes!(f32x4, 4);
wide_lanes!(f32x8, 8);

/// The watertight test, one ray/triangle pair per lane, on the triangle's vertices
/// translated to the ray origin and permuted to the ray's axes
/// (`rel = [ax, ay, az, bx, by, bz, cx, cy, cz]`) and the ray's shear constants.
/// Returns the mask of lanes hit (sign test passed, `det` neither 0 nor NaN), `t` per lane, and
/// `v`, `w`, `det` for the barycentrics `(v / det, w / det)` of the hit that is kept. The single kernel behind [`woop1`],
/// [`woop4`], [`woop8`] and the AVX2 8-lane test.
#[inline(always)]
pub(crate) fn woop_lanes<L: Lanes>(rel: &[L; 9], sx: L, sy: L, sz: L) -> (u32, L, L, L, L) {
    // Shear the vertices so that the ray runs along +z
    let (az, bz, cz) = (rel[2], rel[5], rel[8]);
    let ax = rel[0] - sx * az;
    let ay = rel[1] - sy * az;
    let bx = rel[3] - sx * bz;
    let by = rel[4] - sy * bz;
    let cx = rel[6] - sx * cz;
    let cy = rel[7] - sy * cz;

    // Scaled barycentrics: the 2D edge functions
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;

    // A lane with an edge function below zero and one above fails the sign test whatever the
    // double-precision recomputation below makes of the zero ones (it only changes exact
    // zeros): most slots of a leaf are missed, so they stop here. The signs agree when the
    // least edge function is at least 0 or the greatest at most 0 (two compares instead of
    // six); a NaN edge function may pass, and its lane's `det` is NaN, which
    // [`woop_finish`] rejects.
    let zero = L::zero();
    let maybe = u.min(v).min(w).ge(zero) | u.max(v).max(w).le(zero);
    if L::bits(maybe) == 0 {
        return (0, zero, zero, zero, zero);
    }

    // Recompute edges that came out exactly zero in double precision (paper, fig. 6)
    let any_zero = L::bits(u.eq(zero) | v.eq(zero) | w.eq(zero));
    if any_zero == 0 {
        return woop_finish(u, v, w, maybe, az, bz, cz, sz);
    }
    {
        let xy = [ax, ay, bx, by, cx, cy].map(L::to_lanes);
        let mut uvw = [u, v, w].map(L::to_lanes);
        uvw_f64_lanes(any_zero, &xy, &mut uvw);
        [u, v, w] = uvw.map(L::from_lanes);
    }

    // Inside when all three edge functions share a sign
    let pos = u.ge(zero) & v.ge(zero) & w.ge(zero);
    let neg = u.le(zero) & v.le(zero) & w.le(zero);
    woop_finish(u, v, w, pos | neg, az, bz, cz, sz)
}

/// The end of [`woop_lanes`] from the final edge functions and the lanes inside: drops the
/// parallel ones (`det == 0`) and those with a NaN edge function (`det` NaN), then the hit
/// distance from the interpolated sheared z.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn woop_finish<L: Lanes>(
    u: L,
    v: L,
    w: L,
    inside: L::Mask,
    az: L,
    bz: L,
    cz: L,
    sz: L,
) -> (u32, L, L, L, L) {
    let zero = L::zero();
    let det = (u + v) + w;
    let ok = L::bits(L::and_not(inside & det.eq(det), det.eq(zero)));
    if ok == 0 {
        return (0, zero, zero, zero, zero);
    }
    let tn = (u * (sz * az) + v * (sz * bz)) + w * (sz * cz);
    (ok, tn / det, v, w, det)
}

/// Result of the scalar kernel: `t`, and the barycentric weights of v1 and v2.
#[inline(always)]
pub(crate) fn woop1(
    r: &WoopRay,
    v0: [f32; 3],
    v1: [f32; 3],
    v2: [f32; 3],
) -> Option<(f32, f32, f32)> {
    let [kx, ky, kz] = r.axes();
    let [ox, oy, oz] = r.org;
    let rel = [
        v0[kx] - ox,
        v0[ky] - oy,
        v0[kz] - oz,
        v1[kx] - ox,
        v1[ky] - oy,
        v1[kz] - oz,
        v2[kx] - ox,
        v2[ky] - oy,
        v2[kz] - oz,
    ];
    let [sx, sy, sz] = r.s;
    let (ok, t, v, w, det) = woop_lanes::<f32>(&rel, sx, sy, sz);
    (ok != 0).then(|| (t, v / det, w / det))
}

/// Four triangles in SoA: `v[3*i + axis]` holds coordinate `axis` of vertex `i` of the
/// four triangles; `prim` their indices. Unused slots have NaN vertices (never hit)
/// and `prim = u32::MAX`. 160 bytes.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub(crate) struct TriBlock {
    pub v: [f32x4; 9],
    pub prim: [u32; 4],
}

impl TriBlock {
    pub fn new(tris: &[([Vec3; 3], u32)]) -> Self {
        let mut v = [[f32::NAN; 4]; 9];
        let mut prim = [u32::MAX; 4];
        for (lane, (t, id)) in tris.iter().take(4).enumerate() {
            for (i, p) in t.iter().enumerate() {
                for a in 0..3 {
                    v[3 * i + a][lane] = p[a];
                }
            }
            prim[lane] = *id;
        }
        TriBlock {
            v: v.map(f32x4::from),
            prim,
        }
    }

    /// The boxes of the four triangles, lower and upper corners per axis (an unused slot's
    /// are NaN, which the frustum test ignores: its triangle test rejects it).
    #[inline(always)]
    pub fn boxes(&self) -> ([f32x4; 3], [f32x4; 3]) {
        // (no closures: a part left out of line would be compiled for the baseline target)
        let v = &self.v;
        (
            [
                v[0].fast_min(v[3]).fast_min(v[6]),
                v[1].fast_min(v[4]).fast_min(v[7]),
                v[2].fast_min(v[5]).fast_min(v[8]),
            ],
            [
                v[0].fast_max(v[3]).fast_max(v[6]),
                v[1].fast_max(v[4]).fast_max(v[7]),
                v[2].fast_max(v[5]).fast_max(v[8]),
            ],
        )
    }
}

/// A [`WoopRay`] as the 4-slot kernel [`woop4`] reads it: the origin and shear constants
/// splat over 4 lanes and the axes as indices. Made once per ray, so that a leaf test does
/// no broadcasts or index clamps of its own (~20 of its ~115 instructions before).
#[derive(Clone, Copy, Debug)]
pub(crate) struct WoopRay4 {
    pub org: [f32x4; 3],
    pub s: [f32x4; 3],
    /// [`axes`] of the ray (each below 3).
    pub k: [usize; 3],
}

impl From<&WoopRay> for WoopRay4 {
    #[inline(always)]
    fn from(r: &WoopRay) -> Self {
        WoopRay4 {
            org: r.org.map(f32x4::splat),
            s: r.s.map(f32x4::splat),
            k: r.axes(),
        }
    }
}

impl WoopRay4 {
    #[inline(always)]
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Self::from(&WoopRay::new(origin, dir))
    }
}

/// 4-wide kernel: the ray against the 4 slots of a block, [`woop_lanes`] on `f32x4`.
/// Returns the mask of slots hit, their `t` and the `(v, w, det)` needed for the
/// barycentrics of the accepted one.
#[inline(always)]
pub(crate) fn woop4(r: &WoopRay4, b: &TriBlock) -> (u32, f32x4, f32x4, f32x4, f32x4) {
    // (the `min` tells the compiler the axes are below 3: no bounds checks on the loads)
    let k = r.k.map(|a| a.min(2));
    let rel = std::array::from_fn(|c| b.v[3 * (c / 3) + k[c % 3]] - r.org[c % 3]);
    let [sx, sy, sz] = r.s;
    woop_lanes(&rel, sx, sy, sz)
}

/// True for a triangle that can be hit: all coordinates finite and a non-zero
/// cross product of two edges in f32. Invalid (degenerate) triangles are left out
/// of [`super::TriangleBvh`] and skipped by [`super::brute`].
#[inline]
pub fn is_valid_triangle(v0: Vec3, v1: Vec3, v2: Vec3) -> bool {
    if !(v0.is_finite() && v1.is_finite() && v2.is_finite()) {
        return false;
    }
    let n = (v1 - v0).cross(v2 - v0);
    n.is_finite() && n != Vec3::ZERO
}

/// Watertight ray/triangle test (Woop, Benthin, Wald 2013), both sides, no culling.
/// Returns `(t, u, v)` with `t` in `(ray.t_min, ray.t_max)` and the hit point
/// `(1-u-v)*v0 + u*v1 + v*v2`; `None` on a miss or for an invalid triangle
/// (see [`is_valid_triangle`]). Bit-identical to what the BVHs compute.
pub fn intersect_triangle(ray: &Ray, v0: Vec3, v1: Vec3, v2: Vec3) -> Option<(f32, f32, f32)> {
    if !is_valid_triangle(v0, v1, v2) {
        return None;
    }
    let r = WoopRay::new(ray.origin, ray.dir);
    let (t, u, v) = woop1(&r, v0.to_array(), v1.to_array(), v2.to_array())?;
    (t > ray.t_min && t < ray.t_max).then_some((t, u, v))
}

/// Woop constants of up to 8 rays that share their origin and axis permutation
/// (e.g. camera rays of a pixel block), for the 8-lane kernel [`woop8`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct WoopRay8 {
    /// The common origin, permuted.
    pub org: [f32; 3],
    pub k: [u8; 3],
    pub sx: f32x8,
    pub sy: f32x8,
    pub sz: f32x8,
}

impl WoopRay8 {
    /// For the lanes `lanes` of `rays`; `None` unless they share their origin and the
    /// axis permutation of [`WoopRay::new`] (same `kz`, same sign of `dir[kz]`).
    /// The shear constants are the same divisions as in [`WoopRay::new`], 8 at once in
    /// the lanes `V`.
    #[inline(always)]
    pub fn new<V: Vec8>(rays: &super::RayPacket, lanes: u32) -> Option<Self> {
        let f = lanes.trailing_zeros() as usize;
        // (no closures and no `array::map` on the lanes `V`: a part left out of line would
        // be compiled for the baseline target)
        let d = [
            V::load(&rays.dir[0]),
            V::load(&rays.dir[1]),
            V::load(&rays.dir[2]),
        ];
        let w0 = WoopRay::new(
            Vec3::new(rays.origin[0][f], rays.origin[1][f], rays.origin[2][f]),
            Vec3::new(rays.dir[0][f], rays.dir[1][f], rays.dir[2][f]),
        );
        let k = w0.k.map(usize::from);
        let a = [d[0].abs(), d[1].abs(), d[2].abs()];
        let is0 = a[0].ge(a[1]) & a[0].ge(a[2]);
        let is1 = !is0 & a[1].ge(a[2]);
        let is2 = !is0 & !is1;
        let same_k = [is0, is1, is2][k[2]];
        let dz = d[k[2]];
        let neg = dz.lt(V::splat(0.0));
        let same_sign = if rays.dir[k[2]][f] < 0.0 { neg } else { !neg };
        let mut same_o = same_k & same_sign;
        for ax in 0..3 {
            same_o &= V::load(&rays.origin[ax]).eq(V::splat(rays.origin[ax][f]));
        }
        if same_o & lanes != lanes {
            return None;
        }
        Some(WoopRay8 {
            org: w0.org,
            k: w0.k,
            sx: (d[k[0]] / dz).wide(),
            sy: (d[k[1]] / dz).wide(),
            sz: (V::splat(1.0) / dz).wide(),
        })
    }

    /// The block's vertices relative to the origin, in the ray's axis order:
    /// `[v0x', v0y', v0z', v1x', ...]` (shared by all lanes and slots of one test).
    #[inline(always)]
    pub fn relative(&self, b: &TriBlock) -> [f32x4; 9] {
        let k = axes(self.k);
        std::array::from_fn(|c| b.v[3 * (c / 3) + k[c % 3]] - f32x4::splat(self.org[c % 3]))
    }
}

/// 8-lane kernel: slot `j` of a block (given by [`WoopRay8::relative`]) against the 8
/// rays, [`woop_lanes`] on `f32x8`. Returns the hit mask and `t`, `v`, `w`, `det` per lane.
#[inline(always)]
pub(crate) fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> (u32, f32x8, f32x8, f32x8, f32x8) {
    let rel = std::array::from_fn(|c| f32x8::splat(rel[c].as_array()[j]));
    woop_lanes(&rel, r.sx, r.sy, r.sz)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Edge functions `u > 0`, `v` NaN (`inf * 0`), `w = +inf` in lane 0: their least and greatest
    /// pass the sign test, so only `det` (NaN) can reject the lane. Lane 1 is a plain hit at
    /// `t = 2`, lanes 2 and 3 plain misses (edge functions of both signs).
    pub(crate) fn lanes_with_a_nan_edge() -> [[f32; 4]; 9] {
        // rows ax, ay, az, bx, by, bz, cx, cy, cz; columns the lanes. With sx = sy = 0 the
        // shear is the identity: u = cx*by - cy*bx, v = ax*cy - ay*cx, w = bx*ay - by*ax
        [
            [f32::INFINITY, -1.0, 1.0, 3.0],
            [0.0, -1.0, 1.0, 3.0],
            [1.0, 2.0, 2.0, 2.0],
            [1.0, 1.0, 2.0, -1.0],
            [-1.0, -1.0, 1.0, 1.0],
            [1.0, 2.0, 2.0, 2.0],
            [-1.0, 0.0, 1.0, -2.0],
            [0.0, 1.0, 2.0, 1.0],
            [1.0, 2.0, 2.0, 2.0],
        ]
    }

    #[test]
    fn a_nan_edge_function_is_never_a_hit_in_any_lane_width() {
        let rel = lanes_with_a_nan_edge();
        // the scalar kernel, lane by lane
        let scalar: Vec<(u32, f32)> = (0..4)
            .map(|l| {
                let r: [f32; 9] = std::array::from_fn(|c| rel[c][l]);
                let (ok, t, ..) = woop_lanes::<f32>(&r, 0.0, 0.0, 1.0);
                (ok, if ok != 0 { t } else { 0.0 })
            })
            .collect();
        // lane 0: u = cx*by - cy*bx = (-1)(-1) - 0 > 0, v = inf * 0 - ... = NaN, w = +inf
        assert_eq!(scalar[0], (0, 0.0));
        assert_eq!(scalar[1], (1, 2.0));
        assert_eq!(scalar[2].0, 0);
        assert_eq!(scalar[3].0, 0);
        // 4 and 8 lanes give the same mask and t
        let r4: [f32x4; 9] = rel.map(f32x4::from);
        let (m4, t4, ..) = woop_lanes(&r4, f32x4::ZERO, f32x4::ZERO, f32x4::ONE);
        assert_eq!(m4, 0b0010);
        assert_eq!(t4.to_array()[1], 2.0);
        let r8: [f32x8; 9] =
            rel.map(|c| f32x8::from([c[0], c[1], c[2], c[3], c[0], c[1], c[2], c[3]]));
        let (m8, t8, ..) = woop_lanes(&r8, f32x8::ZERO, f32x8::ZERO, f32x8::ONE);
        assert_eq!(m8, 0b0010_0010);
        assert_eq!(t8.to_array()[5], 2.0);
    }
}
