//! Generic traversal loops over the wide nodes, shared by [`super::TriangleBvh`] and
//! [`super::Bvh`]: closest-child-first single-ray traversal with entry distances on the
//! stack (popped entries behind the current hit are culled), and the 8-ray packet
//! traversal (frustum cull per node, per-lane box tests for the surviving children,
//! per-lane entry distances on the stack, switch to single rays when few lanes remain;
//! the "hybrid" scheme of Benthin et al. 2012).

use std::mem::MaybeUninit;

use wide::{f32x4, f32x8};

use super::build::STACK_SIZE;
use super::isa::{Isa, Sse2};
use super::node::{EMPTY, FAR_SCALE, Frustum, LEAF_BIT, Node, NodeRay, NodeRay8, WIDTH};
use super::{PACKET_LANES, RayPacket};

/// Fixed-capacity traversal stack that costs nothing to create (no zeroing of the
/// whole array per ray). The capacity is guaranteed by the bounded tree depth
/// (see `build::STACK_SIZE`).
pub(crate) struct Stack<T: Copy, const N: usize> {
    data: [MaybeUninit<T>; N],
    len: usize,
}

impl<T: Copy, const N: usize> Stack<T, N> {
    #[inline(always)]
    pub fn new() -> Self {
        Stack {
            data: [const { MaybeUninit::uninit() }; N],
            len: 0,
        }
    }
    #[inline(always)]
    pub fn push(&mut self, v: T) {
        debug_assert!(self.len < N, "traversal stack overflow");
        if let Some(slot) = self.data.get_mut(self.len) {
            *slot = MaybeUninit::new(v);
            self.len += 1;
        }
    }
    #[inline(always)]
    pub fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: every slot below `len` was written by `push` (len only grows there).
        Some(unsafe { self.data.get_unchecked(self.len).assume_init() })
    }
}

/// Hints the cache to load interior node `r` (no-op for leaves / other targets).
#[inline(always)]
fn prefetch(nodes: &[Node], r: u32) {
    #[cfg(target_arch = "x86_64")]
    if r & LEAF_BIT == 0
        && let Some(n) = nodes.get(r as usize)
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = n as *const Node as *const i8;
        // SAFETY: prefetching never faults; `p` points into `nodes`.
        for line in 0..std::mem::size_of::<Node>() / 64 {
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(64 * line)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (nodes, r);
}

/// Lanes at or below which a packet continues as single rays.
pub(crate) const SWITCH_LANES: u32 = 2;

/// [`traverse_with`] on the portable kernels.
#[inline(always)]
#[allow(dead_code)] // kept for callers outside the dispatched queries
pub(crate) fn traverse<const ORDERED: bool, L: FnMut(u32, &mut f32) -> bool>(
    nodes: &[Node],
    start: u32,
    nr: &NodeRay,
    cull: &mut f32,
    leaf: L,
) {
    traverse_with::<Sse2, ORDERED, L>(nodes, start, nr, cull, leaf)
}

/// Single-ray traversal from `start` with the kernels `I`. `leaf(ref, &mut cull)` tests a
/// leaf, may lower `cull` (the culling distance) and returns `true` to stop the traversal.
#[inline(always)]
pub(crate) fn traverse_with<I: Isa, const ORDERED: bool, L: FnMut(u32, &mut f32) -> bool>(
    nodes: &[Node],
    start: u32,
    nr: &NodeRay,
    cull: &mut f32,
    leaf: L,
) {
    if start == EMPTY {
        return;
    }
    if !ORDERED {
        return traverse_any::<I, L>(nodes, start, nr, cull, leaf);
    }
    // one copy of the loop per ray octant (near/far planes known at compile time)
    match nr.octant {
        0 => traverse_oct::<I, 0, L>(nodes, start, nr, cull, leaf),
        1 => traverse_oct::<I, 1, L>(nodes, start, nr, cull, leaf),
        2 => traverse_oct::<I, 2, L>(nodes, start, nr, cull, leaf),
        3 => traverse_oct::<I, 3, L>(nodes, start, nr, cull, leaf),
        4 => traverse_oct::<I, 4, L>(nodes, start, nr, cull, leaf),
        5 => traverse_oct::<I, 5, L>(nodes, start, nr, cull, leaf),
        6 => traverse_oct::<I, 6, L>(nodes, start, nr, cull, leaf),
        _ => traverse_oct::<I, 7, L>(nodes, start, nr, cull, leaf),
    }
}

#[inline(always)]
fn traverse_any<I: Isa, L: FnMut(u32, &mut f32) -> bool>(
    nodes: &[Node],
    start: u32,
    nr: &NodeRay,
    cull: &mut f32,
    leaf: L,
) {
    match nr.octant {
        0 => traverse_any_oct::<I, 0, L>(nodes, start, nr, cull, leaf),
        1 => traverse_any_oct::<I, 1, L>(nodes, start, nr, cull, leaf),
        2 => traverse_any_oct::<I, 2, L>(nodes, start, nr, cull, leaf),
        3 => traverse_any_oct::<I, 3, L>(nodes, start, nr, cull, leaf),
        4 => traverse_any_oct::<I, 4, L>(nodes, start, nr, cull, leaf),
        5 => traverse_any_oct::<I, 5, L>(nodes, start, nr, cull, leaf),
        6 => traverse_any_oct::<I, 6, L>(nodes, start, nr, cull, leaf),
        _ => traverse_any_oct::<I, 7, L>(nodes, start, nr, cull, leaf),
    }
}

/// Any-hit single-ray loop: the leaf children of a node are tested at once, in slot order (a
/// hit ends the query without descending: a large occluder high in the tree is found at
/// once); the interior ones are visited longest stretch of the ray inside first, as the
/// likeliest to hold a hit (Sponza: 3.5 node visits per ray against 8.1 front to back). The
/// stack holds references only: an any-hit query never lowers the culling distance, so
/// nothing is culled on pop, and the sort keys are integers.
#[inline(always)]
fn traverse_any_oct<I: Isa, const OCT: u32, L: FnMut(u32, &mut f32) -> bool>(
    nodes: &[Node],
    start: u32,
    nr: &NodeRay,
    cull: &mut f32,
    mut leaf: L,
) {
    let mut stack: Stack<u32, STACK_SIZE> = Stack::new();
    let mut cur = start;
    loop {
        if cur & LEAF_BIT != 0 {
            if leaf(cur, cull) {
                return;
            }
        } else {
            let node = &nodes[cur as usize];
            let (mask, (tn, tf)) = I::node_hit_span::<OCT>(nr, node, *cull);
            let mut leaves = mask & node.leaf_mask;
            while leaves != 0 {
                let i = leaves.trailing_zeros() as usize;
                leaves &= leaves - 1;
                if leaf(node.child[i], cull) {
                    return;
                }
            }
            let inner = mask & !node.leaf_mask;
            if inner != 0 {
                if inner & (inner - 1) == 0 {
                    cur = node.child[inner.trailing_zeros() as usize];
                    continue;
                }
                // keys with the slot in the low 3 bits: one integer compare per step
                let mut c = [0u32; WIDTH];
                let mut k = 0;
                let mut m = inner;
                while m != 0 {
                    let i = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let e = (ordered_bits(tn[i] - tf[i]) & !7) | i as u32;
                    let mut j = k;
                    while j > 0 && c[j - 1] > e {
                        c[j] = c[j - 1];
                        j -= 1;
                    }
                    c[j] = e;
                    k += 1;
                }
                for &e in c[1..k].iter().rev() {
                    stack.push(node.child[(e & 7) as usize]);
                }
                cur = node.child[(c[0] & 7) as usize];
                continue;
            }
        }
        match stack.pop() {
            Some(r) => cur = r,
            None => return,
        }
    }
}

#[inline(always)]
fn traverse_oct<I: Isa, const OCT: u32, L: FnMut(u32, &mut f32) -> bool>(
    nodes: &[Node],
    start: u32,
    nr: &NodeRay,
    cull: &mut f32,
    mut leaf: L,
) {
    let mut stack: Stack<(u32, f32), STACK_SIZE> = Stack::new();
    let mut cur = start;
    loop {
        // descend
        loop {
            if cur & LEAF_BIT != 0 {
                if leaf(cur, cull) {
                    return;
                }
                break;
            }
            let node = &nodes[cur as usize];
            let (mask, tn) = I::node_hit::<OCT>(nr, node, *cull);
            if mask == 0 {
                break;
            }
            let i0 = mask.trailing_zeros() as usize;
            let rest = mask & (mask - 1);
            if rest == 0 {
                cur = node.child[i0];
                continue;
            }
            if rest & (rest - 1) == 0 {
                // two hits: push the far one
                let i1 = rest.trailing_zeros() as usize;
                let (near, far) = if tn[i0] <= tn[i1] { (i0, i1) } else { (i1, i0) };
                prefetch(nodes, node.child[far]);
                stack.push((node.child[far], tn[far]));
                cur = node.child[near];
                continue;
            }
            let mut c = [(0f32, 0u32); WIDTH];
            let mut k = 0;
            let mut m = mask;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                // insertion into ascending order
                let e = (tn[i], node.child[i]);
                let mut j = k;
                while j > 0 && c[j - 1].0 > e.0 {
                    c[j] = c[j - 1];
                    j -= 1;
                }
                c[j] = e;
                k += 1;
            }
            for e in c[1..k].iter().rev() {
                prefetch(nodes, e.1);
                stack.push((e.1, e.0));
            }
            cur = c[0].1;
        }
        // pop, culling entries behind the current closest hit
        loop {
            let Some((r, t)) = stack.pop() else { return };
            if t <= *cull {
                cur = r;
                break;
            }
        }
    }
}

/// Per-packet constants of one octant group.
pub(crate) struct PacketRays {
    pub r8: NodeRay8,
    /// `Some` when the group is coherent enough for frustum traversal.
    pub frustum: Option<Frustum>,
}

impl PacketRays {
    /// The single-ray form of lane `l` (same values as `NodeRay::new`).
    #[inline(always)]
    pub fn single(&self, l: usize) -> NodeRay {
        let g = |v: &[f32x8; 3], a: usize| v[a].as_array()[l];
        NodeRay::from_inv(
            [g(&self.r8.o, 0), g(&self.r8.o, 1), g(&self.r8.o, 2)],
            [g(&self.r8.inv, 0), g(&self.r8.inv, 1), g(&self.r8.inv, 2)],
            self.r8.tmin.as_array()[l],
        )
    }
}

/// All-ones lanes for the bits of `m`.
#[inline(always)]
pub(crate) fn lane_mask(m: u32) -> f32x8 {
    f32x8::from(std::array::from_fn::<f32, PACKET_LANES, _>(|l| {
        f32::from_bits(if m & (1 << l) != 0 { u32::MAX } else { 0 })
    }))
}

/// Horizontal minimum (no NaN in the input).
#[inline(always)]
fn hmin(v: f32x8) -> f32 {
    let a = v.to_array();
    let m = f32x4::from([a[0], a[1], a[2], a[3]]).fast_min(f32x4::from([a[4], a[5], a[6], a[7]]));
    reduce4(m, |x, y| x.fast_min(y))
}

/// Horizontal maximum (no NaN in the input).
#[inline(always)]
fn hmax(v: f32x8) -> f32 {
    let a = v.to_array();
    let m = f32x4::from([a[0], a[1], a[2], a[3]]).fast_max(f32x4::from([a[4], a[5], a[6], a[7]]));
    reduce4(m, |x, y| x.fast_max(y))
}

/// `op` over the 4 lanes of `m` in two shuffled steps (SSE shuffles in registers; the
/// array round trip of the portable form cost ~15 instructions per reduction).
#[inline(always)]
fn reduce4(m: f32x4, op: impl Fn(f32x4, f32x4) -> f32x4) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{__m128, _mm_movehl_ps, _mm_shuffle_ps};
        let v: __m128 = m.into();
        // SAFETY: SSE is part of the x86_64 baseline.
        let hi = f32x4::from(unsafe { _mm_movehl_ps(v, v) });
        let m2: __m128 = op(m, hi).into();
        let odd = f32x4::from(unsafe { _mm_shuffle_ps::<0b01>(m2, m2) });
        op(f32x4::from(m2), odd).as_array()[0]
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let a = m.to_array();
        let x = op(f32x4::splat(a[0]), f32x4::splat(a[1]));
        let y = op(f32x4::splat(a[2]), f32x4::splat(a[3]));
        op(x, y).as_array()[0]
    }
}

/// The lanes of a packet grouped by direction octant: yields `(lanes, octant)` with
/// octant bit `a` set for a negative `dir[a]` (sign bit, so `-0.0` is negative).
pub(crate) struct OctantGroups {
    neg: [u32; 3],
    todo: u32,
}

/// Groups the `active` lanes of `rays` by octant.
#[inline(always)]
pub(crate) fn octant_groups(rays: &RayPacket, active: u32) -> OctantGroups {
    OctantGroups {
        neg: rays.dir.map(|d| f32x8::from(d).to_bitmask()),
        todo: active,
    }
}

impl Iterator for OctantGroups {
    type Item = (u32, u8);
    #[inline(always)]
    fn next(&mut self) -> Option<(u32, u8)> {
        if self.todo == 0 {
            return None;
        }
        let f = self.todo.trailing_zeros();
        let mut group = self.todo;
        let mut oct = 0u8;
        for a in 0..3 {
            let bit = (self.neg[a] >> f) & 1;
            oct |= (bit as u8) << a;
            let same = if bit != 0 { self.neg[a] } else { !self.neg[a] };
            group &= same;
        }
        self.todo &= !group;
        Some((group, oct))
    }
}

/// Smallest `cos^2` of the angle between a lane's direction and the first lane's for
/// which a group is traced with the frustum (a 4x2 pixel block of a 1080p camera has
/// `1 - cos^2` around 1e-6).
const COHERENT_COS2: f32 = 0.996;

impl PacketRays {
    /// Prepares lanes `lanes` (all of octant `oct`).
    #[inline(always)]
    pub fn new(rays: &RayPacket, lanes: u32, oct: u8) -> Self {
        let mut near = [0; 3];
        let mut far = [0; 3];
        for a in 0..3 {
            let neg = oct & (1 << a) != 0;
            near[a] = if neg { 3 + a } else { a };
            far[a] = if neg { a } else { 3 + a };
        }
        let one = f32x8::splat(1.0);
        let dir = rays.dir.map(f32x8::from);
        let inv = dir.map(|d| one / d);
        let inv_far = inv.map(|i| i * f32x8::splat(FAR_SCALE));
        let r8 = NodeRay8 {
            o: rays.origin.map(f32x8::from),
            inv,
            inv_far,
            near,
            far,
            tmin: f32x8::from(rays.t_min),
        };
        let mut ok = lanes.count_ones() > SWITCH_LANES;
        // inactive lanes take the values of the first active one, so that the
        // reductions below run over full vectors (nothing to fill in a full packet)
        let f = lanes.trailing_zeros() as usize;
        let full = lanes == (1 << PACKET_LANES) - 1;
        let act = if full { f32x8::ZERO } else { lane_mask(lanes) };
        let fill = |v: f32x8| {
            if full {
                v
            } else {
                act.select(v, f32x8::splat(v.as_array()[f]))
            }
        };
        let d = dir.map(fill);
        // coherence: cos^2 of the angle to the first lane, without square roots
        let d0 = d.map(|v| f32x8::splat(v.as_array()[f]));
        let dot = d[0] * d0[0] + d[1] * d0[1] + d[2] * d0[2];
        let ll = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let l0 = d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2];
        let coherent =
            (dot * dot).simd_ge(ll * l0 * f32x8::splat(COHERENT_COS2)) & dot.simd_gt(f32x8::ZERO);
        let o = r8.o.map(fill);
        let i = inv.map(fill);
        let mut good = coherent;
        // one origin for all lanes (camera packets): its bounds are the origin itself
        let mut same_origin = f32x8::splat(f32::from_bits(u32::MAX));
        for a in 0..3 {
            good = good & o[a].is_finite() & i[a].is_finite() & !i[a].simd_eq(f32x8::ZERO);
            same_origin &= o[a].simd_eq(f32x8::splat(o[a].as_array()[f]));
        }
        let same_origin = same_origin.to_bitmask() == 0xff;
        let tm = fill(r8.tmin);
        let tmin = if tm.simd_eq(f32x8::splat(tm.as_array()[f])).to_bitmask() == 0xff {
            tm.as_array()[f]
        } else {
            hmin(tm)
        };
        ok &= good.to_bitmask() == 0xff && !tmin.is_nan();
        let frustum = ok.then(|| {
            let mut o_near = [f32x4::ZERO; 3];
            let mut o_far = [f32x4::ZERO; 3];
            let mut imin = [f32x4::ZERO; 3];
            let mut imax = [f32x4::ZERO; 3];
            for a in 0..3 {
                let (omin, omax) = if same_origin {
                    let v = o[a].as_array()[f];
                    (v, v)
                } else {
                    (hmin(o[a]), hmax(o[a]))
                };
                let neg = oct & (1 << a) != 0;
                o_near[a] = f32x4::splat(if neg { omin } else { omax });
                o_far[a] = f32x4::splat(if neg { omax } else { omin });
                imin[a] = f32x4::splat(hmin(i[a]));
                imax[a] = f32x4::splat(hmax(i[a]));
            }
            Frustum {
                near,
                far,
                o_near,
                o_far,
                imin,
                imax,
                tmin: f32x4::splat(tmin),
            }
        });
        PacketRays { r8, frustum }
    }
}

/// Per-lane single-ray traversal of `lanes` from `start` (the incoherent fall-back), in
/// closest-hit order, or with `ANY_HIT` in the any-hit order of [`traverse_with`].
#[inline(always)]
fn single_lanes<I: Isa, const ANY_HIT: bool, L: FnMut(u32, u32, &mut [f32; PACKET_LANES])>(
    nodes: &[Node],
    start: u32,
    pr: &PacketRays,
    lanes: u32,
    cull: &mut [f32; PACKET_LANES],
    leaf: &mut L,
) {
    let mut m = lanes;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        let mut c = cull[l];
        let nr = pr.single(l);
        if ANY_HIT {
            lane_traverse::<I, false, L>(nodes, start, &nr, l, &mut c, cull, leaf);
        } else {
            lane_traverse::<I, true, L>(nodes, start, &nr, l, &mut c, cull, leaf);
        }
        cull[l] = c;
    }
}

/// Single-ray traversal of lane `l` for [`single_lanes`] (`c` is the lane's culling distance).
#[inline(always)]
fn lane_traverse<I: Isa, const ORDERED: bool, L: FnMut(u32, u32, &mut [f32; PACKET_LANES])>(
    nodes: &[Node],
    start: u32,
    nr: &NodeRay,
    l: usize,
    c: &mut f32,
    cull: &mut [f32; PACKET_LANES],
    leaf: &mut L,
) {
    traverse_with::<I, ORDERED, _>(
        nodes,
        start,
        nr,
        c,
        #[inline(always)]
        |r, c| {
            let saved = cull[l];
            cull[l] = *c;
            leaf(r, 1 << l, cull);
            *c = cull[l];
            cull[l] = saved;
            *c == f32::NEG_INFINITY
        },
    );
}

/// The lanes whose culling distance is `-inf`: finished (one SIMD compare).
#[inline(always)]
fn finished_lanes(cull: &[f32; PACKET_LANES]) -> u32 {
    f32x8::from(*cull)
        .simd_eq(f32x8::splat(f32::NEG_INFINITY))
        .to_bitmask()
}

/// The bits of `x` as an integer that orders like `x` (for non-NaN `x`): negative values
/// have all bits flipped, the others the sign bit (branch-free).
#[inline(always)]
fn ordered_bits(x: f32) -> u32 {
    let b = x.to_bits();
    b ^ (((b as i32) >> 31) as u32 | 0x8000_0000)
}

/// Packet traversal of lanes `lanes` from `root`. `cull[l]` is lane `l`'s culling
/// distance; a lane is finished when it becomes `-inf`. `leaf(ref, lanes, cull)`
/// tests a leaf for the given lanes and lowers their `cull`. With `LANE_TEST` the
/// lanes passed are exactly those whose ray hits the leaf's box (per-lane 8-wide box
/// test of leaf children, as `Bvh` promises); without it, all live lanes whose
/// frustum reaches the leaf (the triangle test decides; measured slightly faster).
///
/// Coherent groups: interior nodes are culled and ordered with the group's frustum
/// only (one test per node for all lanes). Entries are popped unless their frustum
/// distance exceeds every live lane's `cull`. When at most `SWITCH_LANES` lanes are
/// live the rest of the traversal continues per lane. Incoherent groups are traced
/// per lane.
#[inline(always)]
#[allow(dead_code)] // kept for callers outside the dispatched queries
pub(crate) fn traverse_packet<
    const LANE_TEST: bool,
    L: FnMut(u32, u32, &mut [f32; PACKET_LANES]),
>(
    nodes: &[Node],
    root: u32,
    pr: &PacketRays,
    lanes: u32,
    cull: &mut [f32; PACKET_LANES],
    leaf: L,
) {
    traverse_packet_with::<Sse2, LANE_TEST, false, L>(nodes, root, pr, lanes, cull, leaf)
}

/// [`traverse_packet`] with the kernels `I`; with `LEAVES_FIRST` (any-hit queries) the leaf
/// children of a node are visited before its interior children, those in the order of the
/// longest stretch of the frustum inside them, and lanes left to finish one by one are traced
/// in the any-hit order of [`traverse_with`].
#[inline(always)]
pub(crate) fn traverse_packet_with<
    I: Isa,
    const LANE_TEST: bool,
    const LEAVES_FIRST: bool,
    L: FnMut(u32, u32, &mut [f32; PACKET_LANES]),
>(
    nodes: &[Node],
    root: u32,
    pr: &PacketRays,
    lanes: u32,
    cull: &mut [f32; PACKET_LANES],
    mut leaf: L,
) {
    if root == EMPTY {
        return;
    }
    let Some(fr) = &pr.frustum else {
        single_lanes::<I, LEAVES_FIRST, L>(nodes, root, pr, lanes, cull, &mut leaf);
        return;
    };
    let mut alive = lanes;
    // culling distances of the live lanes and their maximum: a finished lane of the group is
    // -inf already, so only the lanes outside the group are masked
    let group = (lanes != (1 << PACKET_LANES) - 1).then(|| lane_mask(lanes));
    let masked = |cull: &[f32; PACKET_LANES]| {
        let c = f32x8::from(*cull);
        let c = match group {
            Some(g) => g.select(c, f32x8::splat(f32::NEG_INFINITY)),
            None => c,
        };
        (c, hmax(c))
    };
    let (mut cull8, mut cmax) = masked(cull);
    let mut stack: Stack<(u32, f32, u32), STACK_SIZE> = Stack::new();
    let mut cur = root;
    let mut cur_lanes = lanes;
    loop {
        // descend
        loop {
            if cur & LEAF_BIT != 0 {
                leaf(cur, cur_lanes & alive, cull);
                alive &= !finished_lanes(cull);
                if alive == 0 {
                    return;
                }
                (cull8, cmax) = masked(cull);
                if alive.count_ones() <= SWITCH_LANES {
                    // finish the remaining lanes one by one from the pending entries, each
                    // lane only where the entry is not behind its own culling distance (the
                    // frustum's entry distance bounds every lane's from below)
                    while let Some((r, t, lm)) = stack.pop() {
                        let reach = f32x8::from(*cull).simd_ge(f32x8::splat(t)).to_bitmask();
                        let lm = lm & alive & reach;
                        if lm != 0 {
                            single_lanes::<I, LEAVES_FIRST, L>(nodes, r, pr, lm, cull, &mut leaf);
                            alive &= !finished_lanes(cull);
                            if alive == 0 {
                                return;
                            }
                        }
                    }
                    return;
                }
                break;
            }
            let node = &nodes[cur as usize];
            let (fm, (tn, tf)) = if LEAVES_FIRST {
                I::frustum_hit_span(fr, node, cmax)
            } else {
                let (fm, tn) = I::frustum_hit(fr, node, cmax);
                (fm, (tn, [0.0; WIDTH]))
            };
            if fm == 0 {
                break;
            }
            // children sorted by a key whose low 3 bits are the child's slot: one integer
            // compare and move per step (the order only steers the traversal, the results do
            // not depend on it)
            let mut c = [0u32; WIDTH];
            let mut lms = [0u32; WIDTH];
            let mut k = 0;
            let mut m = fm;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                let child = node.child[i];
                if LANE_TEST {
                    lms[i] = if child & LEAF_BIT != 0 {
                        let lm = I::lanes_hit(&pr.r8, node, i, cull8) & alive;
                        if lm == 0 {
                            continue;
                        }
                        lm
                    } else {
                        alive
                    };
                }
                // sort key: the entry distance; with LEAVES_FIRST the leaves, then the longest
                // stretch inside
                let key = if !LEAVES_FIRST {
                    tn[i]
                } else if child & LEAF_BIT != 0 {
                    f32::NEG_INFINITY
                } else {
                    tn[i] - tf[i]
                };
                let e = (ordered_bits(key) & !7) | i as u32;
                let mut j = k;
                while j > 0 && c[j - 1] > e {
                    c[j] = c[j - 1];
                    j -= 1;
                }
                c[j] = e;
                k += 1;
            }
            if k == 0 {
                break;
            }
            let lanes_of = |i: usize| if LANE_TEST { lms[i] } else { alive };
            for &e in c[1..k].iter().rev() {
                let i = (e & 7) as usize;
                stack.push((node.child[i], tn[i], lanes_of(i)));
            }
            let i = (c[0] & 7) as usize;
            cur = node.child[i];
            cur_lanes = lanes_of(i);
        }
        // pop
        loop {
            let Some((r, t, lm)) = stack.pop() else {
                return;
            };
            if t <= cmax && lm & alive != 0 {
                cur = r;
                cur_lanes = lm;
                break;
            }
        }
    }
}
