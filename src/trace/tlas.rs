//! The top level of a closest-hit packet: the 8 lanes through the BVH of objects, each lane
//! entering only the objects its own ray reaches before its own closest hit, nearest first
//! (the per-lane culled traversal of `accel::lanes`).
//!
//! `Bvh::intersect_packet` (the generic frustum traversal) culls with the largest `t_max` of
//! the live lanes and gives an object every lane whose ray hit its box when the box was pushed,
//! so a lane that has meanwhile hit something closer still enters farther objects. On 1,000
//! overlapping bunny instances the object calls were about the same either way (counted with
//! [`super::top_level_counts`]); the per-lane form does fewer box tests than 8 single rays.

use crate::accel::isa::{Counting, Isa, dispatch};
use crate::accel::lanes::{Tally, single_lane, traverse_lanes};
use crate::accel::node::{EMPTY, LEAF_BIT, cull_of, refresh_culls};
use crate::accel::traverse::{PacketRays, octant_groups};
use crate::accel::{Bvh, PACKET_LANES, RayPacket};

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

/// Closest-hit packet traversal of `tlas` for the active lanes of `rays`:
/// `object(item, rays, lanes)` tests object `item` for `lanes` and lowers the `t_max` of the
/// lanes it hits (never the origins or directions).
pub(crate) fn closest_packet<F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    object: F,
) {
    dispatch!(tlas.kernel(), I => closest_packet_with::<I, (), F>(tlas, rays, &mut (), object));
}

/// [`closest_packet`] on the portable kernels, counting what it does.
pub(crate) fn closest_packet_counted<F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    mut object: F,
) -> TopLevelCounts {
    let mut lane_tests = 0u64;
    let (mut calls, mut entered) = (0, 0);
    Counting::take();
    closest_packet_with::<Counting, _, _>(tlas, rays, &mut lane_tests, |item, rays, lanes| {
        calls += 1;
        entered += u64::from(lanes.count_ones());
        object(item, rays, lanes);
    });
    TopLevelCounts {
        node_tests: Counting::take(),
        lane_tests,
        object_calls: calls,
        lanes_entered: entered,
        blas_nodes: 0,
    }
}

/// The single-ray top-level traversal of lane `l` (closest child first, as
/// [`Bvh::intersect`]), counting what it does.
pub(crate) fn closest_single_counted<F: FnMut(u32, &mut RayPacket, u8)>(
    tlas: &Bvh,
    rays: &mut RayPacket,
    l: usize,
    mut object: F,
) -> TopLevelCounts {
    let (nodes, root) = tlas.tree();
    let (mut calls, mut entered) = (0, 0);
    if root != EMPTY {
        let pr = PacketRays::new(rays, 1 << l, 0);
        let mut cull: [f32; PACKET_LANES] = rays.t_max.map(cull_of);
        Counting::take();
        single_lane::<Counting, _>(nodes, root, &pr, l, &mut cull, &mut |r, lanes, cull| {
            calls += 1;
            entered += u64::from(lanes.count_ones());
            object(r & !LEAF_BIT, rays, lanes as u8);
            cull[l] = cull_of(rays.t_max[l]);
        });
    }
    TopLevelCounts {
        node_tests: Counting::take(),
        object_calls: calls,
        lanes_entered: entered,
        ..TopLevelCounts::default()
    }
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
    let mut cull: [f32; PACKET_LANES] = rays.t_max.map(cull_of);
    for (group, oct) in octant_groups::<I>(rays, active) {
        let pr = PacketRays::new_with::<I>(rays, group, oct);
        traverse_lanes::<I, T, _>(
            nodes,
            root,
            &pr,
            group,
            &mut cull,
            tally,
            &mut |r, lanes, cull| {
                object(r & !LEAF_BIT, rays, lanes as u8);
                refresh_culls(cull, &rays.t_max, lanes);
            },
        );
    }
}
