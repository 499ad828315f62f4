//! Generic BVH over boxes, for the top level of a scene.

use std::time::Instant;

use super::build::{Params, PrimRef, build_wide};
use super::isa::{Isa, Kernel, dispatch, kernel_accessors};
use super::node::{EMPTY, LEAF_BIT, Node, NodeRay, WIDTH, cull_of, refresh_culls};
use super::traverse::{PacketRays, octant_groups, traverse_packet_with, traverse_with};
use super::{Aabb, BvhStats, PACKET_LANES, Ray, RayPacket};

/// Generic 8-wide BVH over items given by their boxes (one item per leaf, so every
/// item is box-tested before its `leaf` callback runs).
///
/// Items whose box is empty or contains a NaN at build time are left out of the tree
/// and never reported; [`Bvh::refit`] cannot bring them back (rebuild instead).
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    root: u32,
    items: usize,
    stats: BvhStats,
    kernel: Kernel,
}

impl Bvh {
    /// Binned SAH build over `boxes` (item `i` = `boxes[i]`).
    pub fn build(boxes: &[Aabb]) -> Bvh {
        let t0 = Instant::now();
        let mut prims = Vec::with_capacity(boxes.len());
        let mut ids = Vec::with_capacity(boxes.len());
        for (i, b) in boxes.iter().enumerate() {
            if !b.is_empty() && b.min.is_finite() && b.max.is_finite() {
                prims.push(PrimRef::new(b.min.to_array(), b.max.to_array()));
                ids.push(i as u32);
            }
        }
        let params = Params::sah(1, 1);
        let (nodes, root, tree) = build_wide(&mut prims, &mut ids, &params, |_, leaf_ids| {
            LEAF_BIT | leaf_ids[0]
        });
        let bytes = nodes.len() * std::mem::size_of::<Node>();
        let stats = BvhStats {
            primitives: boxes.len(),
            primitives_in_tree: prims.len(),
            nodes: nodes.len(),
            leaves: tree.leaves,
            leaf_blocks: 0,
            leaf_fill: 0.0,
            max_depth: tree.max_depth,
            sah_cost: tree.sah,
            bytes,
            bytes_per_triangle: bytes as f64 / boxes.len().max(1) as f64,
            build_ms: t0.elapsed().as_secs_f64() * 1e3,
        };
        Bvh {
            nodes,
            root,
            items: boxes.len(),
            stats,
            kernel: Kernel::detected(),
        }
    }

    kernel_accessors!();

    /// The nodes and the root reference, for traversals written outside `accel` (the
    /// packet top level of `trace::tlas`).
    pub(crate) fn tree(&self) -> (&[Node], u32) {
        (&self.nodes, self.root)
    }

    /// Updates the node boxes for moved items (same item count and order as the
    /// build; a `boxes` slice of another length leaves the tree unchanged).
    /// The tree topology is kept, so its quality degrades with large motions.
    pub fn refit(&mut self, boxes: &[Aabb]) {
        if boxes.len() != self.items {
            return;
        }
        // nodes are in depth-first pre-order: children have larger indices
        for i in (0..self.nodes.len()).rev() {
            for k in 0..WIDTH {
                let c = self.nodes[i].child[k];
                if c == EMPTY {
                    continue;
                }
                let b = if c & LEAF_BIT != 0 {
                    boxes[(c & !LEAF_BIT) as usize]
                } else {
                    self.nodes[c as usize].bounds()
                };
                self.nodes[i].set_box(k, &b);
            }
        }
    }

    /// Whether `other` holds bit for bit the same tree (for determinism checks; the build
    /// statistics are not compared).
    pub fn same_tree(&self, other: &Bvh) -> bool {
        self.root == other.root
            && self.nodes.len() == other.nodes.len()
            && self
                .nodes
                .iter()
                .zip(&other.nodes)
                .all(|(a, b)| a.same_bits(b))
    }

    /// Number of items given to the build.
    pub fn len(&self) -> usize {
        self.items
    }

    /// True when built over no items.
    pub fn is_empty(&self) -> bool {
        self.items == 0
    }

    /// Union of the boxes in the tree.
    pub fn bounds(&self) -> Aabb {
        if self.root == EMPTY {
            Aabb::empty()
        } else {
            self.nodes[self.root as usize].bounds()
        }
    }

    /// Build statistics (`bytes_per_triangle` is bytes per item here).
    pub fn stats(&self) -> BvhStats {
        self.stats
    }

    /// Closest-hit traversal: `leaf(item, ray)` tests the item, shrinks `ray.t_max` on
    /// a hit and returns `true` if it hit. Boxes are culled against `ray.t_max`
    /// (nearest boxes first). Returns `true` if any leaf call returned `true`.
    pub fn intersect<F: FnMut(u32, &mut Ray) -> bool>(&self, ray: &mut Ray, leaf: F) -> bool {
        dispatch!(self.kernel, I => self.intersect_with::<I, F>(ray, leaf))
    }

    #[inline(always)]
    fn intersect_with<I: Isa, F: FnMut(u32, &mut Ray) -> bool>(
        &self,
        ray: &mut Ray,
        mut leaf: F,
    ) -> bool {
        let nr = NodeRay::new(ray.origin, ray.dir, ray.t_min);
        let mut cull = cull_of(ray.t_max);
        let mut hit = false;
        traverse_with::<I, true, _>(&self.nodes, self.root, &nr, &mut cull, |r, c| {
            if leaf(r & !LEAF_BIT, ray) {
                hit = true;
                *c = cull_of(ray.t_max);
            }
            false
        });
        hit
    }

    /// Any-hit traversal: stops at the first `leaf(item, ray)` returning `true`.
    pub fn occluded<F: FnMut(u32, &Ray) -> bool>(&self, ray: &Ray, leaf: F) -> bool {
        dispatch!(self.kernel, I => self.occluded_with::<I, F>(ray, leaf))
    }

    #[inline(always)]
    fn occluded_with<I: Isa, F: FnMut(u32, &Ray) -> bool>(&self, ray: &Ray, mut leaf: F) -> bool {
        let nr = NodeRay::new(ray.origin, ray.dir, ray.t_min);
        let mut cull = cull_of(ray.t_max);
        let mut hit = false;
        traverse_with::<I, false, _>(&self.nodes, self.root, &nr, &mut cull, |r, _| {
            hit = leaf(r & !LEAF_BIT, ray);
            hit
        });
        hit
    }

    /// Packet closest-hit traversal of the active lanes: `leaf(item, rays, lanes)` is
    /// called with the lanes whose rays hit the item's box (within their current
    /// `t_max`) and shrinks `rays.t_max` of the lanes it hits. The origins and
    /// directions must not be changed by `leaf`.
    pub fn intersect_packet<F: FnMut(u32, &mut RayPacket, u8)>(
        &self,
        rays: &mut RayPacket,
        leaf: F,
    ) {
        dispatch!(self.kernel, I => self.intersect_packet_with::<I, F>(rays, leaf))
    }

    #[inline(always)]
    fn intersect_packet_with<I: Isa, F: FnMut(u32, &mut RayPacket, u8)>(
        &self,
        rays: &mut RayPacket,
        mut leaf: F,
    ) {
        let active = rays.active as u32;
        if active == 0 {
            return;
        }
        let mut cull: [f32; PACKET_LANES] = std::array::from_fn(|l| cull_of(rays.t_max[l]));
        for (group, o) in octant_groups::<I>(rays, active) {
            let pr = PacketRays::new_with::<I>(rays, group, o);
            traverse_packet_with::<I, true, false, _>(
                &self.nodes,
                self.root,
                &pr,
                group,
                &mut cull,
                |r, lanes, cull| {
                    leaf(r & !LEAF_BIT, rays, lanes as u8);
                    refresh_culls(cull, &rays.t_max, lanes);
                },
            );
        }
    }
}
