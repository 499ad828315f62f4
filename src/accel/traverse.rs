//! Generic traversal loops over the wide nodes, shared by [`super::TriangleBvh`] and
//! [`super::Bvh`]: closest-child-first single-ray traversal with entry distances on the
//! stack (popped entries behind the current hit are culled), and the 8-ray packet
//! traversal (frustum cull per node, per-lane box tests for the surviving children,
//! per-lane entry distances on the stack, switch to single rays when few lanes remain;
//! the "hybrid" scheme of Benthin et al. 2012).

use std::mem::MaybeUninit;

use wide::f32x8;

use super::build::STACK_SIZE;
use super::isa::{ChildLanes, Isa, Span, Sse2, Vec8};
use super::node::{EMPTY, FAR_SCALE, Frustum, LEAF_BIT, Node, NodeRay, NodeRay8, WIDTH, child_key};
use super::{PACKET_LANES, RayPacket};

/// Fixed-capacity traversal stack that costs nothing to create (no zeroing of the
/// whole array per ray). The capacity is guaranteed by the bounded tree depth
/// (see `build::STACK_SIZE`).
///
/// Cache-line aligned so that the query functions holding one realign their stack frame:
/// the 32-byte spills of the per-ray constants are then 32-byte aligned. Unaligned, they sat
/// wherever the caller's stack depth put them, and one straddling a 4 KiB page (a store split
/// across two pages, reloaded at every node) cost occluded1 30-70 % on the teapot at 1 thread.
#[repr(C, align(64))]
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

/// The slots of a traversal stack whose length the loop keeps in a local of its own: inside
/// [`Stack`] the length sat in the same frame object as the slots, so every push reloaded and
/// stored it (the store of an entry might have overwritten it, as far as the compiler knew),
/// a chain through memory on each push and pop. Cache-line aligned as [`Stack`].
#[repr(C, align(64))]
pub(crate) struct Slots<T: Copy, const N: usize>([MaybeUninit<T>; N]);

impl<T: Copy, const N: usize> Slots<T, N> {
    #[inline(always)]
    pub fn new() -> Self {
        Slots([const { MaybeUninit::uninit() }; N])
    }
    #[inline(always)]
    pub fn push(&mut self, len: &mut usize, v: T) {
        debug_assert!(*len < N, "traversal stack overflow");
        if let Some(slot) = self.0.get_mut(*len) {
            *slot = MaybeUninit::new(v);
            *len += 1;
        }
    }
    #[inline(always)]
    pub fn pop(&self, len: &mut usize) -> Option<T> {
        if *len == 0 {
            return None;
        }
        *len -= 1;
        // SAFETY: every slot below `len` was written by `push` (len only grows there).
        Some(unsafe { self.0.get_unchecked(*len).assume_init() })
    }
}

/// Hints the cache to load every cache line `x` can span: one prefetch per 64 bytes from its
/// start and, unless `T` is cache-line aligned, one at its last byte (it may straddle one more
/// line). The offsets are constants of `T`. No-op on other targets.
#[inline(always)]
pub(crate) fn prefetch_lines<T>(x: &T) {
    prefetch_item(std::slice::from_ref(x), 0);
}

/// [`prefetch_lines`] of `items[i]` without a bounds check: the address is computed with
/// wrapping arithmetic, and a prefetch of an address outside `items` (a wrong `i`) only
/// loads a useless line, it never faults.
#[inline(always)]
pub(crate) fn prefetch_item<T>(items: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = items.as_ptr().wrapping_add(i) as *const i8;
        let size = size_of::<T>();
        // SAFETY (both blocks): prefetching never faults, and the addresses are only passed
        // to the prefetch instruction, never dereferenced
        for line in 0..size.div_ceil(64) {
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64 * line)) };
        }
        if align_of::<T>() < 64 && size > 0 {
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(size - 1)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (items, i);
}

/// The slots set in a child mask, lowest first or (`high_first`) highest first: a node's
/// children in either direction along its axis (the build orders the slots along it).
struct SlotOrder {
    m: u32,
    high_first: bool,
}

#[inline(always)]
fn slot_order(mask: u32, high_first: bool) -> SlotOrder {
    SlotOrder {
        m: mask,
        high_first,
    }
}

impl Iterator for SlotOrder {
    type Item = usize;
    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.m == 0 {
            return None;
        }
        // highest first by the leading zeros (one instruction with LZCNT; a reversed mask
        // took a 15-instruction bit reversal per node)
        let b = first_slot(self.m, self.high_first);
        self.m &= !(1 << b);
        Some(b)
    }
}

/// The first slot of a non-empty mask in [`slot_order`].
#[inline(always)]
fn first_slot(mask: u32, high_first: bool) -> usize {
    (if high_first {
        31 - mask.leading_zeros()
    } else {
        mask.trailing_zeros()
    }) as usize
}

/// The slot of `mask` (non-empty) of least `key(slot)`, a [`child_key`] (so ties go to the
/// lower slot).
#[inline(always)]
fn least_key(mask: u32, key: impl Fn(usize) -> u32) -> usize {
    let mut best = u32::MAX;
    let mut m = mask;
    while m != 0 {
        let i = m.trailing_zeros() as usize;
        m &= m - 1;
        best = best.min(key(i));
    }
    (best & 7) as usize
}

/// The slot of `mask` (non-empty) whose stretch inside the frustum, `far - near`, is the
/// longest (the lowest such slot on ties).
#[inline(always)]
fn longest_stretch(mask: u32, near: &[f32; WIDTH], far: &[f32; WIDTH]) -> usize {
    least_key(mask, |i| child_key(near[i] - far[i], i))
}

/// Hints the cache to load interior node `r` (no-op for leaves).
#[inline(always)]
fn prefetch(nodes: &[Node], r: u32) {
    if r & LEAF_BIT == 0 {
        prefetch_item(nodes, r as usize);
    }
}

/// Lanes at or below which a packet continues as single rays. 1 (a lone ray is tighter than
/// the 8-lane frustum) measured fewer instructions than 2 or 3 for occluded8 at 1080p:
/// terrain -2.3 %, soup -2.9 %, bunny -1.3 %, Sponza -0.6 % against 2 (closest-hit packets
/// never drop lanes).
pub(crate) const SWITCH_LANES: u32 = 1;

/// Leaf children at or below which an any-hit packet asks for all of a node's leaf blocks
/// before its frustum test (they are tested right after it), instead of only those the test
/// hits after it. 1 thread, alternated, occluded8: dragon +3–5 %, bunny +3–5 %, terrain
/// +2–3 %, soup, huge, instances +2–3 %, Sponza +1–2 %; prefetching every leaf child's block
/// early lost 1–2 % on Sponza, whose nodes have many leaf children the frustum misses. Since
/// bottom nodes of leaves are merged (leaves of several blocks), 1 measured level with 2 or up
/// to 3 % faster (2 threads, 1080p, two alternated checks: huge −1 to −2 %).
const EARLY_LEAVES: u32 = 1;

/// `per_octant!(octant, loop_fn::<I, L>(args))` or `per_octant!(octant, I::kernel_fn(args))`:
/// calls the copy of the function whose const octant parameter is `octant` (0 to 7).
macro_rules! per_octant {
    ($oct:expr, $f:ident::<$I:ident, $L:ident>($($arg:expr),*)) => {
        match $oct {
            0 => $f::<$I, 0, $L>($($arg),*),
            1 => $f::<$I, 1, $L>($($arg),*),
            2 => $f::<$I, 2, $L>($($arg),*),
            3 => $f::<$I, 3, $L>($($arg),*),
            4 => $f::<$I, 4, $L>($($arg),*),
            5 => $f::<$I, 5, $L>($($arg),*),
            6 => $f::<$I, 6, $L>($($arg),*),
            _ => $f::<$I, 7, $L>($($arg),*),
        }
    };
    // a kernel function whose only const parameter is the octant
    ($oct:expr, $I:ident::$f:ident($($arg:expr),*)) => {
        match $oct {
            0 => $I::$f::<0>($($arg),*),
            1 => $I::$f::<1>($($arg),*),
            2 => $I::$f::<2>($($arg),*),
            3 => $I::$f::<3>($($arg),*),
            4 => $I::$f::<4>($($arg),*),
            5 => $I::$f::<5>($($arg),*),
            6 => $I::$f::<6>($($arg),*),
            _ => $I::$f::<7>($($arg),*),
        }
    };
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
    // one copy of each loop per ray octant (near/far planes known at compile time)
    if ORDERED {
        per_octant!(
            nr.octant,
            traverse_oct::<I, L>(nodes, start, nr, cull, leaf)
        );
    } else {
        per_octant!(
            nr.octant,
            traverse_any_oct::<I, L>(nodes, start, nr, cull, leaf)
        );
    }
}

/// Any-hit single-ray loop: the leaf children of a node are tested at once, in slot order (a
/// hit ends the query without descending: a large occluder high in the tree is found at
/// once). Interior children go back to front along the node's axis (the children's slots are
/// ordered along it), which costs no sort keys and no compare on the node-to-node chain. At
/// the first node (the root, or the node a packet's lane continues from alone) the child of
/// longest stretch of the ray inside goes first, the likeliest to hold a hit, and the others
/// back to front after it: there the choice decides between a wall and an arch (the axis
/// order alone lost 30 % on one Sponza view), while stretch keys at every node cost the
/// mostly-missing rays of the thin and soup meshes 12–20 % (docs/benchmarks.md has the
/// measurements). The stack holds references only: an any-hit query never lowers the culling
/// distance, so nothing is culled on pop.
#[inline(always)]
fn traverse_any_oct<I: Isa, const OCT: u32, L: FnMut(u32, &mut f32) -> bool>(
    nodes: &[Node],
    start: u32,
    nr: &NodeRay,
    cull: &mut f32,
    mut leaf: L,
) {
    let mut stack: Stack<u32, STACK_SIZE> = Stack::new();
    let mut tn = ChildLanes([0f32; WIDTH]);
    let mut keys = ChildLanes([0u32; WIDTH]);
    let mut cur = start;
    loop {
        if cur & LEAF_BIT != 0 {
            if leaf(cur, cull) {
                return;
            }
        } else {
            let node = &nodes[cur as usize];
            let mask = I::node_hit::<OCT>(nr, node, *cull, &mut tn);
            let mut leaves = mask & node.leaf_mask;
            let inner = mask & !node.leaf_mask;
            if leaves != 0 {
                // the interior children load while the leaves are tested
                let mut m = inner;
                while m != 0 {
                    prefetch(nodes, node.child[m.trailing_zeros() as usize]);
                    m &= m - 1;
                }
            }
            while leaves != 0 {
                let i = leaves.trailing_zeros() as usize;
                leaves &= leaves - 1;
                if leaf(node.child[i], cull) {
                    return;
                }
            }
            if cur == start && inner & inner.wrapping_sub(1) != 0 {
                // the root, two or more interior children: longest stretch inside first (the
                // keys asked for only now, as a ray that its leaves stop or that has one way
                // down needs none: the huge-triangle mesh's rays lost 21 % to them)
                I::node_hit_keys::<OCT>(nr, node, *cull, &mut keys);
                let first = least_key(inner, |i| keys[i]);
                let towards_plus = (OCT >> node.axis) & 1 == 0;
                for i in slot_order(inner & !(1 << first), !towards_plus) {
                    stack.push(node.child[i]);
                }
                cur = node.child[first];
                continue;
            }
            if inner != 0 {
                // back to front (a ray towards +axis meets the high slots last); the rest
                // pushed front to back, so that they pop back to front
                let towards_plus = (OCT >> node.axis) & 1 == 0;
                let far = first_slot(inner, towards_plus);
                for i in slot_order(inner & !(1 << far), !towards_plus) {
                    stack.push(node.child[i]);
                }
                cur = node.child[far];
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
    let mut tn = ChildLanes([0f32; WIDTH]);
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
            let mask = I::node_hit::<OCT>(nr, node, *cull, &mut tn);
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
            // three or more: the nearest and the second nearest first (one scan), the others
            // pushed below them so that they pop front to back along the node's axis (slot
            // order) instead of sorted (with three children that is the sorted order)
            let i1 = rest.trailing_zeros() as usize;
            let (mut near, mut second) = if tn[i0] <= tn[i1] { (i0, i1) } else { (i1, i0) };
            let mut m = rest & (rest - 1);
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                if tn[i] < tn[near] {
                    second = near;
                    near = i;
                } else if tn[i] < tn[second] {
                    second = i;
                }
            }
            // pushed back to front (towards +axis the highest slot first)
            let towards_plus = (OCT >> node.axis) & 1 == 0;
            for i in slot_order(mask & !(1 << near) & !(1 << second), towards_plus) {
                prefetch(nodes, node.child[i]);
                stack.push((node.child[i], tn[i]));
            }
            prefetch(nodes, node.child[second]);
            stack.push((node.child[second], tn[second]));
            cur = node.child[near];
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

/// The lanes of a packet grouped by direction octant: yields `(lanes, octant)` with
/// octant bit `a` set for a negative `dir[a]` (sign bit, so `-0.0` is negative).
pub(crate) struct OctantGroups {
    neg: [u32; 3],
    todo: u32,
}

/// Groups the `active` lanes of `rays` by octant (sign bits read with the lanes of `I`).
#[inline(always)]
pub(crate) fn octant_groups<I: Isa>(rays: &RayPacket, active: u32) -> OctantGroups {
    OctantGroups {
        neg: [
            I::V8::load(&rays.dir[0]).sign_bits(),
            I::V8::load(&rays.dir[1]).sign_bits(),
            I::V8::load(&rays.dir[2]).sign_bits(),
        ],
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

/// The three axes' lanes as `V`.
#[inline(always)]
fn load3<V: Vec8>(a: &[[f32; PACKET_LANES]; 3]) -> [V; 3] {
    [V::load(&a[0]), V::load(&a[1]), V::load(&a[2])]
}

/// The three axes' lanes as `wide::f32x8`.
#[inline(always)]
fn wide3<V: Vec8>(v: [V; 3]) -> [f32x8; 3] {
    [v[0].wide(), v[1].wide(), v[2].wide()]
}

/// `v` with the lanes outside `lanes` set to lane `f`'s value (so that reductions run over
/// full vectors; rare: camera packets are full).
#[inline(always)]
fn fill_lanes<V: Vec8>(v: V, lanes: u32, f: usize) -> V {
    let mut a = v.store();
    for l in 0..PACKET_LANES {
        if lanes & (1 << l) == 0 {
            a[l] = a[f];
        }
    }
    V::load(&a)
}

impl PacketRays {
    /// Prepares lanes `lanes` (all of octant `oct`).
    #[inline(always)]
    pub fn new(rays: &RayPacket, lanes: u32, oct: u8) -> Self {
        Self::new_with::<Sse2>(rays, lanes, oct)
    }

    /// [`PacketRays::new`] computed in the lanes of `I` (same operations, same values).
    #[inline(always)]
    pub fn new_with<I: Isa>(rays: &RayPacket, lanes: u32, oct: u8) -> Self {
        let (near, far) = near_far(oct);
        let dir = load3::<I::V8>(&rays.dir);
        let one = I::V8::splat(1.0);
        let inv = [one / dir[0], one / dir[1], one / dir[2]];
        let far_scale = I::V8::splat(FAR_SCALE);
        let inv_far = [inv[0] * far_scale, inv[1] * far_scale, inv[2] * far_scale];
        let r8 = NodeRay8 {
            o: rays.origin.map(f32x8::from),
            inv: wide3(inv),
            inv_far: wide3(inv_far),
            near,
            far,
            tmin: f32x8::from(rays.t_min),
        };
        let o = load3::<I::V8>(&rays.origin);
        PacketRays {
            r8,
            frustum: frustum_of::<I>(rays, lanes, oct, &dir, &o, &inv),
        }
    }
}

/// The near and far plane indices of each axis for octant `oct`.
#[inline(always)]
fn near_far(oct: u8) -> ([usize; 3], [usize; 3]) {
    let mut near = [0; 3];
    let mut far = [0; 3];
    for a in 0..3 {
        let neg = oct & (1 << a) != 0;
        near[a] = if neg { 3 + a } else { a };
        far[a] = if neg { a } else { 3 + a };
    }
    (near, far)
}

/// Lane `l` of `rays` as a single ray ([`NodeRay::new`]).
#[inline(always)]
pub(crate) fn lane_ray(rays: &RayPacket, l: usize) -> NodeRay {
    let g = |v: &[[f32; PACKET_LANES]; 3]| glam::Vec3::new(v[0][l], v[1][l], v[2][l]);
    NodeRay::new(g(&rays.origin), g(&rays.dir), rays.t_min[l])
}

/// The frustum of lanes `lanes` of `rays` (all of octant `oct`), computed in the lanes of
/// `I`; `None` unless they are coherent enough for frustum traversal.
#[inline(always)]
pub(crate) fn frustum_with<I: Isa>(rays: &RayPacket, lanes: u32, oct: u8) -> Option<Frustum> {
    let dir = load3::<I::V8>(&rays.dir);
    let o = load3::<I::V8>(&rays.origin);
    let one = I::V8::splat(1.0);
    let inv = [one / dir[0], one / dir[1], one / dir[2]];
    frustum_of::<I>(rays, lanes, oct, &dir, &o, &inv)
}

/// [`frustum_with`] from the lanes' directions, origins and reciprocal directions, already
/// loaded (shared with [`PacketRays::new_with`], which needs them too).
#[inline(always)]
fn frustum_of<I: Isa>(
    rays: &RayPacket,
    lanes: u32,
    oct: u8,
    dir: &[I::V8; 3],
    o: &[I::V8; 3],
    inv: &[I::V8; 3],
) -> Option<Frustum> {
    // (no closures and no `array::map` on the lanes of `I`: a part left out of line
    // would be compiled for the baseline target)
    let splat = I::V8::splat;
    // The tests run over all 8 lanes and count for `lanes` only: an inactive lane's
    // result is ignored (an earlier form copied the first active lane into the
    // inactive ones, which gives the same outcome).
    let f = lanes.trailing_zeros() as usize;
    let all = |bits: u32| (bits | !lanes) & 0xff == 0xff;
    // coherence: cos^2 of the angle to the first lane, without square roots
    let d0 = [
        splat(rays.dir[0][f]),
        splat(rays.dir[1][f]),
        splat(rays.dir[2][f]),
    ];
    let dot = dir[0] * d0[0] + dir[1] * d0[1] + dir[2] * d0[2];
    let ll = dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2];
    let l0 = d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2];
    let mut good = (dot * dot).ge(ll * l0 * splat(COHERENT_COS2)) & dot.gt(splat(0.0));
    // one origin for all lanes (camera packets): its bounds are the origin itself
    let mut same_origin = 0xff;
    for a in 0..3 {
        good &= o[a].finite() & inv[a].finite() & !inv[a].eq(splat(0.0));
        same_origin &= o[a].eq(splat(rays.origin[a][f]));
    }
    let same_origin = all(same_origin);
    // the reductions run over full vectors: inactive lanes take lane `f`'s values
    let full = lanes == (1 << PACKET_LANES) - 1;
    let tm = I::V8::load(&rays.t_min);
    let tmin = if all(tm.eq(splat(rays.t_min[f]))) {
        rays.t_min[f]
    } else {
        fill_lanes(tm, lanes, f).hmin()
    };
    // (`t_min >= 0`, as `Ray` asks, is what the one-product bounds of `Frustum` need: a
    // packet that breaks it is traced per lane; false for NaN)
    let ok = lanes.count_ones() > SWITCH_LANES && all(good) && tmin >= 0.0;
    if ok {
        let mut o_near = [0.0; 3];
        let mut o_far = [0.0; 3];
        let mut i_near = [0.0; 3];
        let mut i_far = [0.0; 3];
        for a in 0..3 {
            let (omin, omax) = if same_origin {
                let v = rays.origin[a][f];
                (v, v)
            } else {
                let v = if full {
                    o[a]
                } else {
                    fill_lanes(o[a], lanes, f)
                };
                (v.hmin(), v.hmax())
            };
            let neg = oct & (1 << a) != 0;
            o_near[a] = if neg { omin } else { omax };
            o_far[a] = if neg { omax } else { omin };
            let i = if full {
                inv[a]
            } else {
                fill_lanes(inv[a], lanes, f)
            };
            // a negative reciprocal's least magnitude is its maximum
            let (imin, imax) = (i.hmin(), i.hmax());
            i_near[a] = if neg { imax } else { imin };
            i_far[a] = if neg { imin } else { imax };
        }
        Some(Frustum {
            oct,
            o_near,
            o_far,
            i_near,
            i_far,
            tmin,
        })
    } else {
        None
    }
}

/// [`Isa::frustum_hit`] for the frustum's octant chosen at run time (for loops not copied per
/// octant).
#[inline(always)]
pub(crate) fn frustum_hit_of<I: Isa>(fr: &Frustum, n: &Node, cull: f32) -> (u32, [f32; WIDTH]) {
    per_octant!(fr.oct, I::frustum_hit(fr, n, cull))
}

/// [`Isa::frustum_hit_span`] for the frustum's octant chosen at run time.
#[inline(always)]
fn frustum_hit_span_of<I: Isa>(fr: &Frustum, n: &Node, cull: f32) -> (u32, Span) {
    per_octant!(fr.oct, I::frustum_hit_span(fr, n, cull))
}

/// Per-lane single-ray traversal of `lanes` from `start` (the incoherent fall-back), in
/// closest-hit order, or with `ANY_HIT` in the any-hit order of [`traverse_with`].
#[inline(always)]
fn single_lanes<
    I: Isa,
    const ANY_HIT: bool,
    S: Fn(usize) -> NodeRay,
    L: FnMut(u32, u32, &mut [f32; PACKET_LANES]),
>(
    nodes: &[Node],
    start: u32,
    single: &S,
    lanes: u32,
    cull: &mut [f32; PACKET_LANES],
    leaf: &mut L,
) {
    let mut m = lanes;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        let mut c = cull[l];
        let nr = single(l);
        if ANY_HIT {
            lane_traverse::<I, false, L>(nodes, start, &nr, l, &mut c, cull, leaf);
        } else {
            lane_traverse::<I, true, L>(nodes, start, &nr, l, &mut c, cull, leaf);
        }
        cull[l] = c;
    }
}

/// [`single_lanes`] in a function of its own compiled for `I` (see [`Isa::outlined`]): the
/// packet loops that fall back to it keep a small stack frame. One copy per query, shared
/// by its call sites.
#[inline(always)]
fn single_lanes_outlined<
    I: Isa,
    const ANY_HIT: bool,
    S: Fn(usize) -> NodeRay,
    L: FnMut(u32, u32, &mut [f32; PACKET_LANES]),
>(
    nodes: &[Node],
    start: u32,
    single: &S,
    lanes: u32,
    cull: &mut [f32; PACKET_LANES],
    leaf: &mut L,
) {
    I::outlined(
        #[inline(always)]
        || single_lanes::<I, ANY_HIT, S, L>(nodes, start, single, lanes, cull, leaf),
    )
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
fn finished_lanes<I: Isa>(cull: &[f32; PACKET_LANES]) -> u32 {
    I::V8::load(cull).eq(I::V8::splat(f32::NEG_INFINITY))
}

/// The culling distances of `lanes` (the others `-inf`) and their maximum.
#[inline(always)]
pub(crate) fn masked_culls<I: Isa>(cull: &[f32; PACKET_LANES], lanes: u32) -> (I::V8, f32) {
    let c = I::V8::load(cull);
    let c = if lanes == (1 << PACKET_LANES) - 1 {
        c
    } else {
        c.select(I::V8::splat(f32::NEG_INFINITY), lanes)
    };
    (c, c.hmax())
}

/// Inserts child slot `i` into `c[..k]`, kept ascending by `key`: the key's ordered bits with
/// the slot in the low 3 bits, so each step is one integer compare and move (the order only
/// steers the traversal, the results do not depend on it).
#[inline(always)]
fn insert_by_key(c: &mut [u32; WIDTH], k: usize, key: f32, i: usize) {
    let e = child_key(key, i);
    // at most WIDTH - 1 keys are already in (the clamp only drops the bounds checks)
    let mut j = k.min(WIDTH - 1);
    while j > 0 && c[j - 1] > e {
        c[j] = c[j - 1];
        j -= 1;
    }
    c[j] = e;
}

/// Packet traversal of lanes `lanes` from `root` with the kernels `I`. `cull[l]` is lane `l`'s culling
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
///
/// With `LEAVES_FIRST` (any-hit queries) the leaf children of a node are visited before its
/// interior children, the leaves in slot order; the interior children back to front along
/// the node's axis by the frustum's octant, at the root the one of longest stretch inside
/// the frustum first (as single any-hit rays: no sort keys and no sort, the geometry-aware
/// choice where it decides most), and lanes left to finish one by one are traced in the
/// any-hit order of [`traverse_with`].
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
    leaf: L,
) {
    traverse_frustum_with::<I, LEAVES_FIRST, _, _, L>(
        nodes,
        root,
        pr.frustum.as_ref(),
        if LANE_TEST { Some(&pr.r8) } else { None },
        &|l| pr.single(l),
        &|_| {},
        lanes,
        cull,
        leaf,
    )
}

/// [`traverse_packet_with`] from the group's frustum (`None`: trace the lanes one by one),
/// its lanes as single rays (`single(l)`) and, for the per-lane box test of leaf children
/// (`LANE_TEST`), as 8 rays (`r8`; `None`: no lane test). Needs no [`PacketRays`], whose
/// per-lane part costs a copy per packet. `prefetch_leaf(r)` hints the cache to load leaf
/// `r`'s primitives; it is called for every leaf child a frustum test hits, and the interior
/// children pushed are prefetched too (dragon and Sponza packets wait on those loads: their
/// trees are larger than the L2 cache).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn traverse_frustum_with<
    I: Isa,
    const LEAVES_FIRST: bool,
    S: Fn(usize) -> NodeRay,
    P: Fn(u32),
    L: FnMut(u32, u32, &mut [f32; PACKET_LANES]),
>(
    nodes: &[Node],
    root: u32,
    frustum: Option<&Frustum>,
    r8: Option<&NodeRay8>,
    single: &S,
    prefetch_leaf: &P,
    lanes: u32,
    cull: &mut [f32; PACKET_LANES],
    mut leaf: L,
) {
    if root == EMPTY {
        return;
    }
    let Some(fr) = frustum else {
        single_lanes_outlined::<I, LEAVES_FIRST, S, L>(nodes, root, single, lanes, cull, &mut leaf);
        return;
    };
    let mut alive = lanes;
    // culling distances of the live lanes and their maximum: a finished lane of the group is
    // -inf already, so only the lanes outside the group are masked
    let masked = masked_culls::<I>;
    let (mut cull8, mut cmax) = masked(cull, lanes);
    let mut stack: Slots<(u32, f32, u32), STACK_SIZE> = Slots::new();
    let mut sp = 0;
    let mut cur = root;
    let mut cur_lanes = lanes;
    loop {
        // descend
        loop {
            if cur & LEAF_BIT != 0 {
                leaf(cur, cur_lanes & alive, cull);
                // closest hit: a lane's culling distance only shrinks to its hit's, no lane
                // finishes early (the frustum stands for all of them to the end)
                if LEAVES_FIRST {
                    alive &= !finished_lanes::<I>(cull);
                    if alive == 0 {
                        return;
                    }
                }
                (cull8, cmax) = masked(cull, lanes);
                if LEAVES_FIRST && alive.count_ones() <= SWITCH_LANES {
                    // finish the remaining lanes one by one from the pending entries, each
                    // lane only where the entry is not behind its own culling distance (the
                    // frustum's entry distance bounds every lane's from below)
                    while let Some((r, t, lm)) = stack.pop(&mut sp) {
                        let reach = I::V8::load(cull).ge(I::V8::splat(t));
                        let lm = lm & alive & reach;
                        if lm != 0 {
                            single_lanes_outlined::<I, LEAVES_FIRST, S, L>(
                                nodes, r, single, lm, cull, &mut leaf,
                            );
                            alive &= !finished_lanes::<I>(cull);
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
            // any-hit with few leaf children: their triangles are asked for before the
            // frustum test (tested right after it), hit or not
            let early = LEAVES_FIRST && node.leaf_mask.count_ones() <= EARLY_LEAVES;
            if early {
                let mut m = node.leaf_mask;
                while m != 0 {
                    prefetch_leaf(node.child[m.trailing_zeros() as usize]);
                    m &= m - 1;
                }
            }
            // any hit: leaves, then back to front (at the root the longest stretch first)
            if LEAVES_FIRST {
                let at_root = cur == root;
                let (fm, tn, tf) = if at_root {
                    let (fm, (tn, tf)) = frustum_hit_span_of::<I>(fr, node, cmax);
                    (fm, tn, tf)
                } else {
                    let (fm, tn) = frustum_hit_of::<I>(fr, node, cmax);
                    (fm, tn, [0.0; WIDTH])
                };
                // the leaf children hit (those whose lanes' boxes are hit, with `r8`)
                let mut leaves = fm & node.leaf_mask;
                let inner = fm & !node.leaf_mask;
                let mut lms = [alive; WIDTH];
                let mut m = leaves;
                while m != 0 {
                    let i = m.trailing_zeros() as usize;
                    m &= m - 1;
                    if !early {
                        // the leaf's triangles load while the siblings are tested
                        prefetch_leaf(node.child[i]);
                    }
                    if let Some(r8) = r8 {
                        let lm = I::lanes_hit(r8, node, i, cull8.wide()) & alive;
                        if lm == 0 {
                            leaves &= !(1 << i);
                        }
                        lms[i] = lm;
                    }
                }
                if leaves | inner == 0 {
                    break;
                }
                // visited: the leaves in slot order, then the interior children back to front
                // along the node's axis (slots are ordered along it, slot 0 lowest), at the
                // root the one of longest stretch inside the frustum before them; pushed in
                // the reverse of that order, the first one not pushed
                let towards_plus = (u32::from(fr.oct) >> node.axis) & 1 == 0;
                let first = if leaves != 0 {
                    first_slot(leaves, false)
                } else if at_root {
                    longest_stretch(inner, &tn, &tf)
                } else {
                    first_slot(inner, towards_plus)
                };
                for i in slot_order(inner & !(1 << first), !towards_plus) {
                    prefetch(nodes, node.child[i]);
                    stack.push(&mut sp, (node.child[i], tn[i], alive));
                }
                for i in slot_order(leaves & !(1 << first), true) {
                    stack.push(&mut sp, (node.child[i], tn[i], lms[i]));
                }
                cur = node.child[first];
                cur_lanes = lms[first];
                continue;
            }
            // closest hit: children nearest first by the frustum's entry distance
            let (fm, tn) = frustum_hit_of::<I>(fr, node, cmax);
            if fm == 0 {
                break;
            }
            // children sorted by key (see `insert_by_key`)
            let mut c = [0u32; WIDTH];
            let mut lms = [0u32; WIDTH];
            let mut k = 0;
            let mut m = fm;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                let child = node.child[i];
                if child & LEAF_BIT != 0 {
                    // the leaf's triangles load while the siblings are sorted and tested
                    prefetch_leaf(child);
                }
                if let Some(r8) = r8 {
                    lms[i] = if child & LEAF_BIT != 0 {
                        let lm = I::lanes_hit(r8, node, i, cull8.wide()) & alive;
                        if lm == 0 {
                            continue;
                        }
                        lm
                    } else {
                        alive
                    };
                }
                insert_by_key(&mut c, k, tn[i], i);
                k += 1;
            }
            if k == 0 {
                break;
            }
            let lanes_of = |i: usize| if r8.is_some() { lms[i] } else { alive };
            for &e in c[1..k].iter().rev() {
                let i = (e & 7) as usize;
                prefetch(nodes, node.child[i]);
                stack.push(&mut sp, (node.child[i], tn[i], lanes_of(i)));
            }
            let i = (c[0] & 7) as usize;
            cur = node.child[i];
            cur_lanes = lanes_of(i);
        }
        // pop
        loop {
            let Some((r, t, lm)) = stack.pop(&mut sp) else {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn longest_stretch_picks_the_masked_child_of_longest_stretch() {
        // stretches far - near: slot 0 10 (not in the mask), 1 2, 3 5, 6 3
        let mut near = [0.0; WIDTH];
        let mut far = [0.0; WIDTH];
        for (i, (n, f)) in [
            (0, (1.0, 11.0)),
            (1, (4.0, 6.0)),
            (3, (2.0, 7.0)),
            (6, (0.5, 3.5)),
        ] {
            near[i] = n;
            far[i] = f;
        }
        assert_eq!(longest_stretch(0b100_1010, &near, &far), 3);
        assert_eq!(longest_stretch(0b100_0010, &near, &far), 6);
        assert_eq!(longest_stretch(0b000_0010, &near, &far), 1);
        // equal stretches: the lower slot
        near[2] = 1.0;
        far[2] = 9.0;
        near[5] = 3.0;
        far[5] = 11.0;
        assert_eq!(longest_stretch(0b010_0100, &near, &far), 2);
        assert_eq!(longest_stretch(0b110_0101, &near, &far), 0);
    }
}
