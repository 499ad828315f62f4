//! Closest-hit packet traversal that culls every lane on its own, for packets whose lanes part
//! ways: the top level over many overlapping instances (`trace::tlas`).
//!
//! The frustum traversal of [`super::traverse`] tests one frustum per node and culls with the
//! largest culling distance of the live lanes, and a node pushed for a lane is entered by it
//! even after that lane has hit something closer. Over 1,000 overlapping bunny instances that
//! sends lanes into instances behind their own hits. Here every node entry carries its lanes
//! and their own entry distances:
//! - the frustum (with the largest culling distance of the entry's lanes only) rejects
//!   children for all lanes at once; a surviving child box less than [`FOOTPRINT_RATIO`] times
//!   as wide as the packet's footprint at its entry gets a per-lane box test against each
//!   lane's own culling distance, so it carries only the lanes that reach it (wider boxes
//!   keep the entry's lanes and the frustum's entry distance); children are visited nearest
//!   first;
//! - a popped entry keeps only the lanes whose own entry distance is still within their own
//!   culling distance (as a single ray culls its stack), so a lane that hit something closer
//!   never enters a farther node;
//! - an entry down to [`SWITCH_LANES`] lanes continues as single rays, closest child first.
//!
//! Each lane thus reaches every leaf its single ray would (the box tests are the single ray's,
//! lane for lane), and the closest hits are the same.

use wide::f32x8;

use super::PACKET_LANES;
use super::build::STACK_SIZE;
use super::isa::Isa;
use super::node::{EMPTY, LEAF_BIT, Node, WIDTH};
use super::traverse::{PacketRays, Stack, frustum_hit_of, lane_mask, traverse_with};

/// Lanes at or below which a node entry continues as single rays.
pub(crate) const SWITCH_LANES: u32 = 2;

/// How many times wider than the packet's footprint a child box must be to skip the per-lane
/// box test.
const FOOTPRINT_RATIO: f32 = 4.0;

/// The spread of a group's rays: the largest distance between its unit directions (about the
/// angle between them, so the footprint widens by that much per unit of distance) and the
/// largest extent of its origins.
#[inline(always)]
fn spread_of(pr: &PacketRays, group: u32) -> (f32, f32) {
    let inv = pr.r8.inv.map(|v| v.to_array());
    let o = pr.r8.o.map(|v| v.to_array());
    let unit = |l: usize| {
        let d = [1.0 / inv[0][l], 1.0 / inv[1][l], 1.0 / inv[2][l]];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        d.map(|x| x / n)
    };
    let f = group.trailing_zeros() as usize;
    let d0 = unit(f);
    let (mut angle, mut origins) = (0f32, 0f32);
    let mut m = group;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        let d = unit(l);
        let chord = (0..3).map(|a| (d[a] - d0[a]) * (d[a] - d0[a])).sum::<f32>();
        angle = angle.max(chord.sqrt());
        for a in 0..3 {
            origins = origins.max((o[a][l] - o[a][f]).abs());
        }
    }
    // Lanes on both sides of the first one: twice the largest distance from it.
    (2.0 * angle, 2.0 * origins)
}

/// Counting per-lane box tests or not, chosen at compile time (`()` costs nothing).
pub(crate) trait Tally {
    fn lane_test(&mut self);
}

impl Tally for () {
    #[inline(always)]
    fn lane_test(&mut self) {}
}

impl Tally for u64 {
    #[inline(always)]
    fn lane_test(&mut self) {
        *self += 1;
    }
}

/// Lane `l` alone from node `start`, closest child first.
#[inline(always)]
pub(crate) fn single_lane<I: Isa, L: FnMut(u32, u32, &mut [f32; PACKET_LANES])>(
    nodes: &[Node],
    start: u32,
    pr: &PacketRays,
    l: usize,
    cull: &mut [f32; PACKET_LANES],
    leaf: &mut L,
) {
    let nr = pr.single(l);
    let mut c = cull[l];
    traverse_with::<I, true, _>(nodes, start, &nr, &mut c, |r, c| {
        cull[l] = *c;
        leaf(r, 1 << l, cull);
        *c = cull[l];
        false
    });
    cull[l] = c;
}

/// The largest of the lanes `m` of `v` (`-inf` for none).
#[inline(always)]
fn max_of(v: f32x8, m: u32) -> f32 {
    let mut best = f32::NEG_INFINITY;
    for (l, x) in v.to_array().iter().enumerate() {
        if m & (1 << l) != 0 && *x > best {
            best = *x;
        }
    }
    best
}

/// The smallest of the lanes `m` of `v` (`+inf` for none).
#[inline(always)]
fn min_of(v: f32x8, m: u32) -> f32 {
    let mut best = f32::INFINITY;
    for (l, x) in v.to_array().iter().enumerate() {
        if m & (1 << l) != 0 && *x < best {
            best = *x;
        }
    }
    best
}

/// Closest-hit traversal of the `lanes` of one octant group from `root`, each lane culled on
/// its own (see the module). `cull[l]` is lane `l`'s culling distance; `leaf(ref, lanes, cull)`
/// tests a leaf for `lanes` and lowers their `cull`.
#[inline(always)]
pub(crate) fn traverse_lanes<I: Isa, T: Tally, L: FnMut(u32, u32, &mut [f32; PACKET_LANES])>(
    nodes: &[Node],
    root: u32,
    pr: &PacketRays,
    group: u32,
    cull: &mut [f32; PACKET_LANES],
    tally: &mut T,
    leaf: &mut L,
) {
    if root == EMPTY || group == 0 {
        return;
    }
    let Some(fr) = pr.frustum else {
        // Incoherent lanes: one at a time.
        let mut m = group;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            single_lane::<I, L>(nodes, root, pr, l, cull, leaf);
        }
        return;
    };
    // Lanes outside the group get -inf, which is never inside a box.
    let culls = |cull: &[f32; PACKET_LANES]| {
        lane_mask(group).select(f32x8::from(*cull), f32x8::splat(f32::NEG_INFINITY))
    };
    let mut cull8 = culls(cull);
    let spread = spread_of(pr, group);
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
                    single_lane::<I, L>(nodes, cur, pr, l, cull, leaf);
                }
                cull8 = culls(cull);
                break;
            }
            if cur & LEAF_BIT != 0 {
                leaf(cur, lanes, cull);
                cull8 = culls(cull);
                break;
            }
            let node = &nodes[cur as usize];
            let (fm, tn) = frustum_hit_of::<I>(&fr, node, max_of(cull8, lanes));
            let mut children = [(0f32, 0u32, 0u32, f32x8::ZERO); WIDTH];
            let mut k = 0;
            let mut m = fm;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                // A child box many times wider than the packet's footprint at its entry is
                // reached by all the lanes the frustum lets through: the frustum's entry
                // distance (a lower bound of every lane's) will do. A smaller one (small
                // triangles, a silhouette) gets a box test per lane.
                let extent = (0..3)
                    .map(|a| node.plane(3 + a, i) - node.plane(a, i))
                    .fold(f32::INFINITY, f32::min);
                let footprint = spread.0 * tn[i].max(0.0) + spread.1;
                let e = if extent < FOOTPRINT_RATIO * footprint || extent.is_nan() {
                    tally.lane_test();
                    let (hit, tnear) = pr.r8.hit1(node, i, cull8);
                    let hit = hit & lanes;
                    if hit == 0 {
                        continue;
                    }
                    (min_of(tnear, hit), node.child[i], hit, tnear)
                } else {
                    (tn[i], node.child[i], lanes, f32x8::splat(tn[i]))
                };
                // Insertion by the nearest entry distance among the child's lanes.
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
        // Pop, keeping only the lanes whose own entry is still within their own cull.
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
            return;
        };
        cur = r;
        lanes = live;
    }
}
