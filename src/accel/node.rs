//! The wide BVH node and its ray/box kernels.
//!
//! Slab test (Kay & Kajiya 1986) made conservative after Ize, "Robust BVH Ray
//! Traversal", JCGT 2(2), 2013: distances are computed as `(plane - org) * inv_dir`
//! and the far distance is enlarged by `1 + 2*gamma(3)` (here `1 + 4*f32::EPSILON`,
//! folded into the far reciprocal `inv_dir * FAR_SCALE` for single rays), so a
//! box containing a hit point is never missed because of rounding. A slab whose
//! distance is NaN (`0 * inf`: ray in the slab's plane, direction component 0) is
//! ignored by the min/max order (SSE `minps`/`maxps` return the second operand for NaN).

use wide::{f32x4, f32x8};

use super::Aabb;

/// Child reference: `EMPTY`, a leaf (`LEAF_BIT | payload`) or an interior node index.
pub(crate) const EMPTY: u32 = u32::MAX;
pub(crate) const LEAF_BIT: u32 = 0x8000_0000;

/// Far-distance scale of Ize 2013 (`1 + 2*gamma(3)` rounded up generously).
pub(crate) const FAR_SCALE: f32 = 1.0 + 4.0 * f32::EPSILON;

/// Relative margin added to the current closest `t` before culling boxes against it,
/// so that a box whose computed entry distance rounds slightly above a triangle's
/// computed `t` (triangle lying on the box face) is still visited. Keeps the result
/// independent of traversal order.
pub(crate) const CULL_MARGIN: f32 = 1.0 / 8192.0;

/// The culling distance for a closest distance `t`.
#[inline(always)]
pub(crate) fn cull_of(t: f32) -> f32 {
    t + t.abs() * CULL_MARGIN
}

/// Re-reads the culling distance of each lane in `lanes` from its ray's `t_max`, after a leaf
/// callback may have shortened it (a hit in an object of the top level).
#[inline(always)]
pub(crate) fn refresh_culls(cull: &mut [f32], t_max: &[f32], lanes: u32) {
    let mut m = lanes;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        cull[l] = cull_of(t_max[l]);
    }
}

/// The bits of `x` as an integer that orders like `x` (for non-NaN `x`): negative values
/// have all bits flipped, the others the sign bit (branch-free).
#[inline(always)]
fn ordered_bits(x: f32) -> u32 {
    let b = x.to_bits();
    b ^ (((b as i32) >> 31) as u32 | 0x8000_0000)
}

/// Sort key of child slot `i` with the float key `key`: its ordered bits with the slot in the
/// low 3 bits, so that ordering children is one integer compare per step and ties are
/// broken by slot (the order only steers a traversal, results do not depend on it).
#[inline(always)]
pub(crate) fn child_key(key: f32, i: usize) -> u32 {
    (ordered_bits(key) & !7) | i as u32
}

/// Children per node.
pub(crate) const WIDTH: usize = 8;
/// `f32x4` groups per plane.
pub(crate) const HALVES: usize = WIDTH / 4;

/// Node: the child boxes in SoA, `planes[k][h]` with `k` in `[min.x, min.y, min.z,
/// max.x, max.y, max.z]` and lane `j` of group `h` = child `4h + j`, then the child
/// references. Unused child slots have an empty box (`+inf` / `-inf`) and `EMPTY`;
/// used slots come first. `WIDTH = 8`: 256 bytes (`WIDTH = 4`: 128 bytes).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct Node {
    pub planes: [[f32x4; HALVES]; 6],
    pub child: [u32; WIDTH],
    /// Axis along which the children are (roughly) ordered, slot 0 lowest.
    pub axis: u32,
    /// Bit `i` set = child `i` is a leaf (any-hit queries test those first).
    pub leaf_mask: u32,
}

impl Node {
    pub fn empty() -> Self {
        let inf = [f32x4::splat(f32::INFINITY); HALVES];
        let ninf = [f32x4::splat(f32::NEG_INFINITY); HALVES];
        Node {
            planes: [inf, inf, inf, ninf, ninf, ninf],
            child: [EMPTY; WIDTH],
            axis: 0,
            leaf_mask: 0,
        }
    }

    #[inline(always)]
    pub fn plane(&self, k: usize, i: usize) -> f32 {
        self.planes[k][i / 4].as_array()[i % 4]
    }

    pub fn set_box(&mut self, i: usize, b: &Aabb) {
        for a in 0..3 {
            self.planes[a][i / 4].as_mut_array()[i % 4] = b.min[a];
            self.planes[3 + a][i / 4].as_mut_array()[i % 4] = b.max[a];
        }
    }

    pub fn child_box(&self, i: usize) -> Aabb {
        let p = |k: usize| self.plane(k, i);
        Aabb::new(
            glam::Vec3::new(p(0), p(1), p(2)),
            glam::Vec3::new(p(3), p(4), p(5)),
        )
    }

    /// Whether both nodes hold the same bits (boxes, references, axis, leaf mask).
    pub fn same_bits(&self, o: &Node) -> bool {
        let bits = |n: &Node| n.planes.map(|p| p.map(|h| h.to_array().map(f32::to_bits)));
        bits(self) == bits(o)
            && self.child == o.child
            && self.axis == o.axis
            && self.leaf_mask == o.leaf_mask
    }

    /// Union of the child boxes.
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::empty();
        for i in 0..WIDTH {
            if self.child[i] != EMPTY {
                b = b.union(&self.child_box(i));
            }
        }
        b
    }
}

/// Entry distances of a node's children, flattened (`[f32; WIDTH]`).
#[inline(always)]
pub(crate) fn flat(t: [f32x4; HALVES]) -> [f32; WIDTH] {
    let mut out = [0f32; WIDTH];
    for h in 0..HALVES {
        out[4 * h..4 * h + 4].copy_from_slice(t[h].as_array());
    }
    out
}

/// A single ray prepared for the box test of a node's children (4 per `f32x4`).
#[derive(Clone, Copy)]
pub(crate) struct NodeRay {
    pub o: [f32x4; 3],
    pub inv: [f32x4; 3],
    /// `inv * FAR_SCALE`: far distances come out already enlarged (Ize 2013).
    pub inv_far: [f32x4; 3],
    pub tmin: f32x4,
    /// Bit `a` set = negative direction on axis `a`.
    pub octant: u32,
}

impl NodeRay {
    #[inline(always)]
    pub fn new(origin: glam::Vec3, dir: glam::Vec3, t_min: f32) -> Self {
        Self::from_inv(
            origin.to_array(),
            [1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z],
            t_min,
        )
    }

    /// From the reciprocal direction `inv = 1 / dir` (per component).
    #[inline(always)]
    pub fn from_inv(origin: [f32; 3], inv: [f32; 3], t_min: f32) -> Self {
        let mut octant = 0;
        for a in 0..3 {
            octant |= (inv[a].is_sign_negative() as u32) << a;
        }
        NodeRay {
            o: origin.map(f32x4::splat),
            inv: inv.map(f32x4::splat),
            inv_far: inv.map(|i| f32x4::splat(i * FAR_SCALE)),
            tmin: f32x4::splat(t_min),
            octant,
        }
    }

    /// Tests the ray against the 4 child boxes over `[t_min, cull]`; the near/far
    /// planes are chosen at compile time for the ray octant `OCT` (must equal
    /// `self.octant`). Returns the hit mask (bit = child) and the entry distances.
    #[inline(always)]
    pub fn hit_oct<const OCT: u32>(&self, n: &Node, cull: f32) -> (u32, [f32x4; HALVES]) {
        let (mask, tnear, _) = self.hit_oct_span::<OCT>(n, cull);
        (mask, tnear)
    }

    /// [`Self::hit_oct`], also returning the exit distances (clamped to `cull`).
    #[inline(always)]
    pub fn hit_oct_span<const OCT: u32>(
        &self,
        n: &Node,
        cull: f32,
    ) -> (u32, [f32x4; HALVES], [f32x4; HALVES]) {
        let near = |a| near_plane(OCT, a);
        let far = |a| far_plane(OCT, a);
        let p = &n.planes;
        let c = f32x4::splat(cull);
        let mut mask = 0;
        let mut out = [f32x4::splat(f32::INFINITY); HALVES];
        let mut out_far = [f32x4::splat(f32::NEG_INFINITY); HALVES];
        for h in 0..HALVES {
            // used slots come first: skip groups that hold no child
            if h > 0 && n.child[4 * h] == EMPTY {
                break;
            }
            let tx0 = (p[near(0)][h] - self.o[0]) * self.inv[0];
            let ty0 = (p[near(1)][h] - self.o[1]) * self.inv[1];
            let tz0 = (p[near(2)][h] - self.o[2]) * self.inv[2];
            let tx1 = (p[far(0)][h] - self.o[0]) * self.inv_far[0];
            let ty1 = (p[far(1)][h] - self.o[1]) * self.inv_far[1];
            let tz1 = (p[far(2)][h] - self.o[2]) * self.inv_far[2];
            let tnear = tx0.fast_max(ty0.fast_max(tz0.fast_max(self.tmin)));
            let tfar = tx1.fast_min(ty1.fast_min(tz1.fast_min(c)));
            mask |= tnear.simd_le(tfar).to_bitmask() << (4 * h);
            out[h] = tnear;
            out_far[h] = tfar;
        }
        (mask, out, out_far)
    }
}

/// Up to 8 rays of one octant prepared for per-lane box tests (`wide::f32x8`).
#[derive(Clone, Copy)]
pub(crate) struct NodeRay8 {
    pub o: [f32x8; 3],
    pub inv: [f32x8; 3],
    /// `inv * FAR_SCALE`.
    pub inv_far: [f32x8; 3],
    pub near: [usize; 3],
    pub far: [usize; 3],
    pub tmin: f32x8,
}

impl NodeRay8 {
    /// Tests the rays against child `i` of `n` over `[t_min, cull]`.
    #[inline(always)]
    pub fn hit1(&self, n: &Node, i: usize, cull: f32x8) -> (u32, f32x8) {
        let p = |k: usize| f32x8::splat(n.plane(k, i));
        let tx0 = (p(self.near[0]) - self.o[0]) * self.inv[0];
        let ty0 = (p(self.near[1]) - self.o[1]) * self.inv[1];
        let tz0 = (p(self.near[2]) - self.o[2]) * self.inv[2];
        let tx1 = (p(self.far[0]) - self.o[0]) * self.inv_far[0];
        let ty1 = (p(self.far[1]) - self.o[1]) * self.inv_far[1];
        let tz1 = (p(self.far[2]) - self.o[2]) * self.inv_far[2];
        let tnear = tx0.fast_max(ty0.fast_max(tz0.fast_max(self.tmin)));
        let tfar = tx1.fast_min(ty1.fast_min(tz1.fast_min(cull)));
        (tnear.simd_le(tfar).to_bitmask(), tnear)
    }
}

/// The index in `Node::planes` of the near plane of axis `a` for rays of octant `oct` (bit
/// `a` set for a negative `dir[a]`); a constant where `oct` is one.
#[inline(always)]
pub(crate) const fn near_plane(oct: u32, a: usize) -> usize {
    if oct & (1 << a) != 0 { 3 + a } else { a }
}

/// The index in `Node::planes` of the far plane of axis `a` for rays of octant `oct`.
#[inline(always)]
pub(crate) const fn far_plane(oct: u32, a: usize) -> usize {
    if oct & (1 << a) != 0 { a } else { 3 + a }
}

/// Interval-arithmetic frustum of a group of rays of one octant (bounds of origins
/// and of reciprocal directions), after the coherent traversal of Embree
/// (Benthin et al. 2012) / Reshetov et al. 2005. Rejects a child box only when every
/// ray's own (rounded) slab test would reject it, since IEEE rounding is monotonic.
///
/// One product per plane: a near plane ahead of the origins (`plane - o_near >= 0`) has its
/// lowest distance at the reciprocal of least magnitude (`i_near`), a far plane ahead its
/// highest at the one of largest magnitude (`i_far`). A plane behind them gives a negative
/// distance either way, below `tmin >= 0` (the traversal makes no frustum otherwise): the
/// near one cannot raise the entry distance, and a far one rejects the box, as the
/// interval's other end would. So masks and entry distances equal the two-product bounds.
#[derive(Clone, Copy)]
pub(crate) struct Frustum {
    /// The rays' octant (bit `a` set for a negative `dir[a]`): the traversal runs the copy
    /// of its loop with this octant's near and far planes known at compile time.
    pub oct: u8,
    // scalars, broadcast by the kernels where they are used (stored as splats, each was
    // broadcast twice per packet and stored twice as large)
    pub o_near: [f32; 3],
    pub o_far: [f32; 3],
    /// Per axis, the lanes' reciprocal direction of least magnitude.
    pub i_near: [f32; 3],
    /// Per axis, the lanes' reciprocal direction of largest magnitude.
    pub i_far: [f32; 3],
    /// At least 0.
    pub tmin: f32,
}

impl Frustum {
    /// Lower bounds of the entry distances and the mask of children that some ray may hit
    /// within `[t_min, cull]`.
    /// `OCT` must equal `self.oct`.
    #[inline(always)]
    pub fn hit<const OCT: u32>(&self, n: &Node, cull: f32) -> (u32, [f32x4; HALVES]) {
        let (mask, tnear, _) = self.hit_span::<OCT>(n, cull);
        (mask, tnear)
    }

    /// [`Self::hit`], also returning upper bounds of the exit distances (clamped to `cull`).
    #[inline(always)]
    pub fn hit_span<const OCT: u32>(
        &self,
        n: &Node,
        cull: f32,
    ) -> (u32, [f32x4; HALVES], [f32x4; HALVES]) {
        debug_assert_eq!(u32::from(self.oct), OCT);
        let p = &n.planes;
        let mut mask = 0;
        let mut out = [f32x4::ZERO; HALVES];
        let mut out_far = [f32x4::ZERO; HALVES];
        for h in 0..HALVES {
            let (n, f) = (near_plane, far_plane);
            let near = [p[n(OCT, 0)][h], p[n(OCT, 1)][h], p[n(OCT, 2)][h]];
            let far = [p[f(OCT, 0)][h], p[f(OCT, 1)][h], p[f(OCT, 2)][h]];
            let (tnear, tfar) = self.span4(&near, &far, cull);
            mask |= tnear.simd_le(tfar).to_bitmask() << (4 * h);
            out[h] = tnear;
            out_far[h] = tfar;
        }
        (mask, out, out_far)
    }

    /// The mask of [`Self::hit`] for four boxes given as their lower and upper corners in SoA
    /// (the boxes of a leaf block's triangles), by the same [`Self::span4`]: a box is rejected
    /// only where each ray's own slab test would reject it.
    #[inline(always)]
    pub fn hit_boxes4(&self, lo: &[f32x4; 3], hi: &[f32x4; 3], cull: f32) -> u32 {
        let mut near = *lo;
        let mut far = *hi;
        for a in 0..3 {
            if self.oct & (1 << a) != 0 {
                (near[a], far[a]) = (hi[a], lo[a]);
            }
        }
        let (tnear, tfar) = self.span4(&near, &far, cull);
        tnear.simd_le(tfar).to_bitmask()
    }

    /// Entry and exit bounds (the exit enlarged by `FAR_SCALE` and clamped to `cull`) of four
    /// boxes given by their near and far planes per axis for the frustum's octant.
    #[inline(always)]
    fn span4(&self, near: &[f32x4; 3], far: &[f32x4; 3], cull: f32) -> (f32x4, f32x4) {
        let mut tnear = f32x4::splat(self.tmin);
        let mut tfar = f32x4::splat(f32::INFINITY);
        for a in 0..3 {
            let xn = near[a] - f32x4::splat(self.o_near[a]);
            let xf = far[a] - f32x4::splat(self.o_far[a]);
            tnear = (xn * f32x4::splat(self.i_near[a])).fast_max(tnear);
            tfar = (xf * f32x4::splat(self.i_far[a])).fast_min(tfar);
        }
        let tfar = (tfar * f32x4::splat(FAR_SCALE)).fast_min(f32x4::splat(cull));
        (tnear, tfar)
    }
}
