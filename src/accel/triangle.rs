//! Watertight ray/triangle test: Woop, Benthin, Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2(1), 2013 (section 3, with the double-precision fallback of
//! its figure 6 for `U`, `V` or `W` equal to zero).
//!
//! The scalar kernel and the 4-wide (`wide::f32x4`) kernel perform exactly the same
//! IEEE f32 operations in the same order (no fused multiply-add), so they return
//! bit-identical `t`, `u`, `v` for the same ray and triangle.

use glam::Vec3;
use wide::{f32x4, f32x8};

use super::Ray;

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

/// Result of the scalar kernel: `t`, and the barycentric weights of v1 and v2.
#[inline(always)]
pub(crate) fn woop1(
    r: &WoopRay,
    v0: [f32; 3],
    v1: [f32; 3],
    v2: [f32; 3],
) -> Option<(f32, f32, f32)> {
    let [kx, ky, kz] = r.k.map(usize::from);
    let [sx, sy, sz] = r.s;
    let [ox, oy, oz] = r.org;
    let az = v0[kz] - oz;
    let bz = v1[kz] - oz;
    let cz = v2[kz] - oz;
    let ax = (v0[kx] - ox) - sx * az;
    let ay = (v0[ky] - oy) - sy * az;
    let bx = (v1[kx] - ox) - sx * bz;
    let by = (v1[ky] - oy) - sy * bz;
    let cx = (v2[kx] - ox) - sx * cz;
    let cy = (v2[ky] - oy) - sy * cz;
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        (u, v, w) = uvw_f64(ax, ay, bx, by, cx, cy);
    }
    let inside = (u >= 0.0 && v >= 0.0 && w >= 0.0) || (u <= 0.0 && v <= 0.0 && w <= 0.0);
    let det = (u + v) + w;
    if !inside || det == 0.0 {
        return None;
    }
    let tn = (u * (sz * az) + v * (sz * bz)) + w * (sz * cz);
    Some((tn / det, v / det, w / det))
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
}

/// 4-wide kernel (same operations as [`woop1`] lane by lane). Returns the mask of
/// slots hit (sign test passed, `det != 0`), their `t` and the `(v, w, det)` needed
/// for the barycentrics of the accepted one.
#[inline(always)]
pub(crate) fn woop4(r: &WoopRay, b: &TriBlock) -> (u32, f32x4, f32x4, f32x4, f32x4) {
    let [kx, ky, kz] = r.k.map(usize::from);
    let ox = f32x4::splat(r.org[0]);
    let oy = f32x4::splat(r.org[1]);
    let oz = f32x4::splat(r.org[2]);
    let sx = f32x4::splat(r.s[0]);
    let sy = f32x4::splat(r.s[1]);
    let sz = f32x4::splat(r.s[2]);
    let az = b.v[kz] - oz;
    let bz = b.v[3 + kz] - oz;
    let cz = b.v[6 + kz] - oz;
    let ax = (b.v[kx] - ox) - sx * az;
    let ay = (b.v[ky] - oy) - sy * az;
    let bx = (b.v[3 + kx] - ox) - sx * bz;
    let by = (b.v[3 + ky] - oy) - sy * bz;
    let cx = (b.v[6 + kx] - ox) - sx * cz;
    let cy = (b.v[6 + ky] - oy) - sy * cz;
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    let zero = f32x4::ZERO;
    let any_zero = (u.simd_eq(zero) | v.simd_eq(zero) | w.simd_eq(zero)).to_bitmask();
    if any_zero != 0 {
        let (axa, aya, bxa, bya, cxa, cya) = (
            ax.to_array(),
            ay.to_array(),
            bx.to_array(),
            by.to_array(),
            cx.to_array(),
            cy.to_array(),
        );
        let (mut ua, mut va, mut wa) = (u.to_array(), v.to_array(), w.to_array());
        let mut m = any_zero;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            (ua[l], va[l], wa[l]) = uvw_f64(axa[l], aya[l], bxa[l], bya[l], cxa[l], cya[l]);
        }
        u = f32x4::from(ua);
        v = f32x4::from(va);
        w = f32x4::from(wa);
    }
    let pos = u.simd_ge(zero) & v.simd_ge(zero) & w.simd_ge(zero);
    let neg = u.simd_le(zero) & v.simd_le(zero) & w.simd_le(zero);
    let det = (u + v) + w;
    let ok = ((pos | neg) & !det.simd_eq(zero)).to_bitmask();
    if ok == 0 {
        return (0, zero, zero, zero, zero);
    }
    let tn = (u * (sz * az) + v * (sz * bz)) + w * (sz * cz);
    (ok, tn / det, v, w, det)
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
    /// The shear constants are the same divisions as in [`WoopRay::new`], 8 at once.
    #[inline(always)]
    pub fn new(rays: &super::RayPacket, lanes: u32) -> Option<Self> {
        let f = lanes.trailing_zeros() as usize;
        let d = rays.dir.map(f32x8::from);
        let w0 = WoopRay::new(
            Vec3::new(rays.origin[0][f], rays.origin[1][f], rays.origin[2][f]),
            Vec3::new(rays.dir[0][f], rays.dir[1][f], rays.dir[2][f]),
        );
        let k = w0.k.map(usize::from);
        let a = d.map(|v| v.abs());
        let is0 = a[0].simd_ge(a[1]) & a[0].simd_ge(a[2]);
        let is1 = !is0 & a[1].simd_ge(a[2]);
        let is2 = !is0 & !is1;
        let same_k = [is0, is1, is2][k[2]];
        let dz = d[k[2]];
        let neg = dz.simd_lt(f32x8::ZERO);
        let same_sign = if rays.dir[k[2]][f] < 0.0 { neg } else { !neg };
        let mut same_o = same_k & same_sign;
        for ax in 0..3 {
            same_o &= f32x8::from(rays.origin[ax]).simd_eq(f32x8::splat(rays.origin[ax][f]));
        }
        if same_o.to_bitmask() & lanes != lanes {
            return None;
        }
        Some(WoopRay8 {
            org: w0.org,
            k: w0.k,
            sx: d[k[0]] / dz,
            sy: d[k[1]] / dz,
            sz: f32x8::splat(1.0) / dz,
        })
    }

    /// The block's vertices relative to the origin, in the ray's axis order:
    /// `[v0x', v0y', v0z', v1x', ...]` (shared by all lanes and slots of one test).
    #[inline(always)]
    pub fn relative(&self, b: &TriBlock) -> [f32x4; 9] {
        let k = self.k.map(usize::from);
        std::array::from_fn(|c| b.v[3 * (c / 3) + k[c % 3]] - f32x4::splat(self.org[c % 3]))
    }
}

/// 8-lane kernel: slot `j` of a block (given by [`WoopRay8::relative`]) against the 8
/// rays, with exactly the operations of [`woop1`] per lane. Returns the hit mask and
/// `t`, `v`, `w`, `det` per lane.
#[inline(always)]
pub(crate) fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> (u32, f32x8, f32x8, f32x8, f32x8) {
    let s = |c: usize| f32x8::splat(rel[c].as_array()[j]);
    let (az, bz, cz) = (s(2), s(5), s(8));
    let ax = s(0) - r.sx * az;
    let ay = s(1) - r.sy * az;
    let bx = s(3) - r.sx * bz;
    let by = s(4) - r.sy * bz;
    let cx = s(6) - r.sx * cz;
    let cy = s(7) - r.sy * cz;
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    let zero = f32x8::ZERO;
    let any_zero = (u.simd_eq(zero) | v.simd_eq(zero) | w.simd_eq(zero)).to_bitmask();
    if any_zero != 0 {
        let (axa, aya, bxa, bya, cxa, cya) = (
            ax.to_array(),
            ay.to_array(),
            bx.to_array(),
            by.to_array(),
            cx.to_array(),
            cy.to_array(),
        );
        let (mut ua, mut va, mut wa) = (u.to_array(), v.to_array(), w.to_array());
        let mut m = any_zero;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            (ua[l], va[l], wa[l]) = uvw_f64(axa[l], aya[l], bxa[l], bya[l], cxa[l], cya[l]);
        }
        u = f32x8::from(ua);
        v = f32x8::from(va);
        w = f32x8::from(wa);
    }
    let pos = u.simd_ge(zero) & v.simd_ge(zero) & w.simd_ge(zero);
    let neg = u.simd_le(zero) & v.simd_le(zero) & w.simd_le(zero);
    let det = (u + v) + w;
    let ok = ((pos | neg) & !det.simd_eq(zero)).to_bitmask();
    if ok == 0 {
        return (0, zero, zero, zero, zero);
    }
    let tn = (u * (r.sz * az) + v * (r.sz * bz)) + w * (r.sz * cz);
    (ok, tn / det, v, w, det)
}
