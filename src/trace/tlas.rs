//! The top level of a closest-hit packet: the 8 lanes through the BVH of objects, each lane
//! entering only the objects its own ray reaches before its own closest hit.
//!
//! `Bvh::intersect_packet` (the generic packet traversal) culls and orders nodes with the
//! packet's frustum and the largest `t_max` of its lanes, and gives an object every lane whose
//! ray hit its box when the box was pushed. Over 1,000 overlapping mesh instances that made
//! camera packets 6× slower than single rays: one lane that has not hit yet keeps every node
//! alive for all lanes, and a lane that has meanwhile hit something closer still enters the
//! farther instances it was pushed with. Here every node entry carries its lanes and their own
//! entry distances:
//! - the frustum (with the largest culling distance of the entry's lanes only) rejects
//!   children for all lanes at once; the surviving children get a per-lane box test against
//!   each lane's own culling distance, and are visited nearest first;
//! - a popped entry keeps only the lanes whose own entry distance is still within their own
//!   culling distance (as a single ray culls its stack), so a lane that hit something closer
//!   never enters a farther object;
//! - an entry down to [`SWITCH_LANES`] lanes continues as single rays, closest child first.
//!
//! Each lane thus meets every object its single ray would, and the hits are the same.

use wide::f32x8;

use crate::accel::build::STACK_SIZE;
use crate::accel::isa::{Counting, Isa, Kernel, Sse2};
use crate::accel::node::{EMPTY, LEAF_BIT, WIDTH, cull_of};
use crate::accel::traverse::{PacketRays, Stack, lane_mask, octant_groups, traverse_with};
use crate::accel::{Bvh, RayPacket};

/// Lanes at or below which a node entry continues as single rays.
pub const SWITCH_LANES: u32 = 2;

/// What a top-level traversal did, for diagnostics ([`super::top_level_counts`]).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct TopLevelCounts {
    /// Box tests of one ray or one frustum against a node's children.
    pub node_tests: u64,
    /// Per-lane box tests of one child against the 8 lanes.
    pub lane_tests: u64,
    /// Object calls (one per object and group of lanes entering it together).
    pub object_calls: u64,
    /// Lanes entering objects, summed over the calls.
    pub lanes_entered: u64,
    /// Single-ray node tests in the BVHs of the mesh instances entered (see
    /// [`super::top_level_counts`]).
    pub blas_nodes: u64,
}

impl std::ops::AddAssign for TopLevelCounts {
    fn add_assign(&mut self, o: Self) {
        self.node_tests += o.node_tests;
        self.lane_tests += o.lane_tests;
        self.object_calls += o.object_calls;
        self.lanes_entered += o.lanes_entered;
        self.blas_nodes += o.blas_nodes;
    }
}

/// Counting or not, chosen at compile time (the uncounted instance costs nothing).
pub(crate) trait Tally {
    fn lane_test(&mut self);
    fn object(&mut self, lanes: u32);
}

impl Tally for () {
    #[inline(always)]
    fn lane_test(&mut self) {}
    #[inline(always)]
    fn object(&mut self, _lanes: u32) {}
}

impl Tally for TopLevelCounts {
    #[inline(always)]
    fn lane_test(&mut self) {
        self.lane_tests += 1;
    }
    #[inline(always)]
    fn object(&mut self, lanes: u32) {
        self.object_calls += 1;
        self.lanes_entered += u64::from(lanes.count_ones());
    }
}

/// Closest-hit packet traversal of `tlas` for the active lanes of `rays`:
/// `object(item, rays, lanes)` tests object `item` for `lanes` and lowers the `t_max` of the
/// lanes it hits (never the origins or directions).
pub(crate) fn closest_packet<F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    object: F,
) {
    #[cfg(target_arch = "x86_64")]
    if tlas.kernel() == Kernel::Avx2 {
        // SAFETY: a BVH's kernel is only ever set to one the CPU supports.
        return unsafe { closest_packet_avx2(tlas, rays, object) };
    }
    closest_packet_with::<Sse2, (), F>(tlas, rays, &mut (), object)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn closest_packet_avx2<F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    object: F,
) {
    closest_packet_with::<crate::accel::isa::Avx2, (), F>(tlas, rays, &mut (), object)
}

/// [`closest_packet`] on the portable kernels, counting what it does.
pub(crate) fn closest_packet_counted<F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    object: F,
) -> TopLevelCounts {
    let mut counts = TopLevelCounts::default();
    Counting::take();
    closest_packet_with::<Counting, _, F>(tlas, rays, &mut counts, object);
    counts.node_tests = Counting::take();
    counts
}

/// The single-ray top-level traversal of lane `l` (closest child first, as
/// [`Bvh::intersect`]), counting what it does.
pub(crate) fn closest_single_counted<F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    l: usize,
    mut object: F,
) -> TopLevelCounts {
    let mut counts = TopLevelCounts::default();
    let (nodes, root) = tlas.tree();
    if root == EMPTY {
        return counts;
    }
    let pr = PacketRays::new(rays, 1 << l, 0);
    Counting::take();
    single_lane::<Counting, _, _>(nodes, root, &pr, l, rays, &mut counts, &mut object);
    counts.node_tests = Counting::take();
    counts
}

/// Lane `l` alone from node `start`, closest child first.
#[inline(always)]
fn single_lane<I: Isa, T: Tally, F: FnMut(u32, &mut RayPacket, u8)>(
    nodes: &[crate::accel::node::Node],
    start: u32,
    pr: &PacketRays,
    l: usize,
    rays: &mut RayPacket,
    tally: &mut T,
    object: &mut F,
) {
    let nr = pr.single(l);
    let mut cull = cull_of(rays.t_max[l]);
    traverse_with::<I, true, _>(nodes, start, &nr, &mut cull, |r, c| {
        tally.object(1 << l);
        object(r & !LEAF_BIT, rays, 1 << l);
        *c = cull_of(rays.t_max[l]);
        false
    });
}

/// The largest of the lanes `m` of `v` (`-inf` for none).
#[inline(always)]
fn max_of(v: f32x8, m: u32) -> f32 {
    let a = v.to_array();
    let mut best = f32::NEG_INFINITY;
    for (l, x) in a.iter().enumerate() {
        if m & (1 << l) != 0 && *x > best {
            best = *x;
        }
    }
    best
}

/// The smallest of the lanes `m` of `v` (`+inf` for none).
#[inline(always)]
fn min_of(v: f32x8, m: u32) -> f32 {
    let a = v.to_array();
    let mut best = f32::INFINITY;
    for (l, x) in a.iter().enumerate() {
        if m & (1 << l) != 0 && *x < best {
            best = *x;
        }
    }
    best
}

#[inline(always)]
fn closest_packet_with<I: Isa, T: Tally, F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    tally: &mut T,
    mut object: F,
) {
    let (nodes, root) = tlas.tree();
    let active = u32::from(rays.active);
    if root == EMPTY || active == 0 {
        return;
    }
    for (group, oct) in octant_groups(rays, active) {
        let pr = PacketRays::new(rays, group, oct);
        let Some(fr) = pr.frustum else {
            // Incoherent lanes: one at a time.
            let mut m = group;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                single_lane::<I, T, F>(nodes, root, &pr, l, rays, tally, &mut object);
            }
            continue;
        };
        // Each lane's culling distance (lanes outside the group: -inf, never inside a box).
        let culls = |rays: &RayPacket| {
            lane_mask(group).select(
                f32x8::from(rays.t_max.map(cull_of)),
                f32x8::splat(f32::NEG_INFINITY),
            )
        };
        let mut cull8 = culls(rays);
        let mut stack: Stack<(u32, u32, f32x8), STACK_SIZE> = Stack::new();
        let mut cur = root;
        let mut lanes = group;
        loop {
            // Descend, nearest child first, with the lanes that reach each child.
            loop {
                if lanes.count_ones() <= SWITCH_LANES {
                    let mut m = lanes;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        single_lane::<I, T, F>(nodes, cur, &pr, l, rays, tally, &mut object);
                    }
                    cull8 = culls(rays);
                    break;
                }
                if cur & LEAF_BIT != 0 {
                    tally.object(lanes);
                    object(cur & !LEAF_BIT, rays, lanes as u8);
                    cull8 = culls(rays);
                    break;
                }
                let node = &nodes[cur as usize];
                let (fm, _) = I::frustum_hit(&fr, node, max_of(cull8, lanes));
                let mut children = [(0f32, 0u32, 0u32, f32x8::ZERO); WIDTH];
                let mut k = 0;
                let mut m = fm;
                while m != 0 {
                    let i = m.trailing_zeros() as usize;
                    m &= m - 1;
                    tally.lane_test();
                    let (hit, tnear) = pr.r8.hit1(node, i, cull8);
                    let hit = hit & lanes;
                    if hit == 0 {
                        continue;
                    }
                    // Insertion by the nearest entry distance of the child's lanes.
                    let e = (min_of(tnear, hit), node.child[i], hit, tnear);
                    let mut j = k;
                    while j > 0 && children[j - 1].0 > e.0 {
                        children[j] = children[j - 1];
                        j -= 1;
                    }
                    children[j] = e;
                    k += 1;
                }
                if k == 0 {
                    break;
                }
                for e in children[1..k].iter().rev() {
                    stack.push((e.1, e.2, e.3));
                }
                cur = children[0].1;
                lanes = children[0].2;
            }
            // Pop, keeping only the lanes whose own entry is still before their own cull.
            let next = loop {
                let Some((r, lm, tnear)) = stack.pop() else {
                    break None;
                };
                let live = lm & tnear.simd_le(cull8).to_bitmask();
                if live != 0 {
                    break Some((r, live));
                }
            };
            let Some((r, live)) = next else {
                break;
            };
            cur = r;
            lanes = live;
        }
    }
}
