//! Ray-tracing acceleration structures: a bottom-level BVH over triangles
//! ([`TriangleBvh`]) and a generic top-level BVH over boxes ([`Bvh`]).
//!
//! Design (see `docs/benchmarks.md` for the measurements behind it):
//! * build: binned SAH (Wald 2007, "On fast construction of SAH-based bounding volume
//!   hierarchies"), all three axes binned (32/16/8 bins by node size), leaf cost
//!   counted in blocks of 4 triangles (as Embree's `sahBlockSize = 4`), parallel with
//!   `rayon::join` and parallel binning of large nodes;
//! * each wide node takes its binary split's children and opens the largest until it
//!   has 8 (the binary tree is never stored), giving an 8-wide BVH (`node::WIDTH`; 4 also works and
//!   was measured) whose node is 256 B: the six child slab planes in SoA, as two
//!   `wide::f32x4` per plane, plus eight child references;
//! * leaves hold up to 4 triangles, stored pre-gathered in SoA (raw vertices, so no
//!   index indirection at trace time and the same inputs as the brute-force test),
//!   in tree order, 160 B per leaf;
//! * single rays: the child boxes are tested 4 at a time with `f32x4`, near/far planes
//!   fixed at compile time per ray octant, conservative slab test after Ize 2013;
//!   closest child first, entry distances on the stack so popped nodes behind the hit
//!   are culled, far children prefetched; a separate any-hit path (unordered);
//! * 8-ray packets: lanes grouped by octant; a coherent group is traversed with an
//!   interval-arithmetic frustum (one test per node for all lanes), leaf children get a
//!   per-lane box test, leaves with >= 4 lanes of a shared origin use an 8-lane
//!   triangle kernel; few live lanes or incoherent groups continue as single rays;
//! * triangles: the watertight test of Woop, Benthin and Wald, "Watertight Ray/Triangle
//!   Intersection", JCGT 2(1), 2013, with its double-precision fallback on edges.
//!
//! Determinism: every kernel (single ray, packet, brute force) computes a triangle's
//! `t`, `u`, `v` with the same f32 operations in the same order (no FMA anywhere), and
//! among hits with the same `t` the smallest triangle index wins, so the closest hit
//! does not depend on the traversal order.

#![allow(clippy::needless_range_loop)] // index loops over SIMD lanes and axes read clearer here

mod brute_impl;
pub(crate) mod build;
mod bvh;
pub(crate) mod isa;
pub(crate) mod lanes;
pub(crate) mod node;
pub(crate) mod traverse;
mod tri_bvh;
mod triangle;

use glam::Vec3;

pub use bvh::Bvh;
pub use isa::Kernel;
pub use tri_bvh::{TriangleBvh, Visits};
pub use triangle::{intersect_triangle, is_valid_triangle};

/// Decides whether a candidate triangle hit counts, from its triangle index `prim` and
/// barycentrics `u`, `v` (as in [`Hit`]); `true` keeps it. Used by the `*_filtered`
/// queries of [`TriangleBvh`], e.g. for alpha-cutout textures. Every
/// `Fn(u32, f32, f32) -> bool` is one; [`AcceptAll`] keeps every hit at no cost (the
/// unfiltered queries use it).
pub trait HitFilter {
    /// `true` when [`HitFilter::accepts`] is always `true`: the queries then skip computing
    /// its arguments.
    const ACCEPTS_ALL: bool = false;
    /// Whether the hit of triangle `prim` at barycentrics `(u, v)` counts.
    fn accepts(&self, prim: u32, u: f32, v: f32) -> bool;
}

impl<F: Fn(u32, f32, f32) -> bool> HitFilter for F {
    #[inline(always)]
    fn accepts(&self, prim: u32, u: f32, v: f32) -> bool {
        self(prim, u, v)
    }
}

/// The filter that keeps every hit.
#[derive(Clone, Copy, Debug, Default)]
pub struct AcceptAll;

impl HitFilter for AcceptAll {
    const ACCEPTS_ALL: bool = true;
    #[inline(always)]
    fn accepts(&self, _prim: u32, _u: f32, _v: f32) -> bool {
        true
    }
}

/// Brute-force reference loops over all triangles (used by tests).
pub mod brute {
    pub use super::brute_impl::{
        intersect, intersect_boxes, intersect_filtered, occluded, occluded_filtered,
    };
}

/// Number of rays in a [`RayPacket`].
pub const PACKET_LANES: usize = 8;

/// Axis-aligned bounding box. An *empty* box has `min = +inf`, `max = -inf`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Self::empty()
    }
}

impl Aabb {
    /// The empty box (neutral element of [`Aabb::union`]).
    pub const fn empty() -> Self {
        Aabb {
            min: Vec3::splat(f32::INFINITY),
            max: Vec3::splat(f32::NEG_INFINITY),
        }
    }
    /// Box from two corners (not reordered).
    pub const fn new(min: Vec3, max: Vec3) -> Self {
        Aabb { min, max }
    }
    /// Smallest box holding all the points.
    pub fn from_points(points: &[Vec3]) -> Self {
        let mut b = Self::empty();
        for &p in points {
            b.grow(p);
        }
        b
    }
    /// True when the box holds no point (some `min > max`, or a NaN).
    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }
    /// Smallest box holding both.
    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }
    /// Enlarges the box to hold `p`.
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    /// Extent `max - min`.
    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }
    /// Surface area (0 for an empty box).
    pub fn surface_area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let d = self.extent();
        2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
    }
    /// Centre point.
    pub fn centroid(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    /// True when `p` is inside or on the boundary.
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// A ray; hits are searched for `t` in the open interval `(t_min, t_max)`.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    /// Origin.
    pub origin: Vec3,
    /// Direction (need not be unit length; `t` is in units of `dir`).
    pub dir: Vec3,
    /// Lower end of the search interval (exclusive); at least 0. The box tests widen far
    /// distances by a relative margin (Ize 2013), which covers distances at or beyond the
    /// origin only: hits behind it (a negative `t_min`) may be missed.
    pub t_min: f32,
    /// Upper end of the search interval (exclusive).
    pub t_max: f32,
}

impl Ray {
    /// Ray over `(0, +inf)`.
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Ray {
            origin,
            dir,
            t_min: 0.0,
            t_max: f32::INFINITY,
        }
    }
}

/// A closest hit: `prim` is the index of the triangle in the slice given to
/// [`TriangleBvh::build`]; the hit point is `(1-u-v)*v0 + u*v1 + v*v2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// Triangle index.
    pub prim: u32,
    /// Barycentric weight of `v1`.
    pub u: f32,
    /// Barycentric weight of `v2`.
    pub v: f32,
}

/// 8 rays in SoA layout: `origin[axis][lane]`, `dir[axis][lane]`. Only lanes whose bit
/// is set in `active` are traced.
#[derive(Clone, Copy, Debug)]
pub struct RayPacket {
    /// Origins, `[axis][lane]`.
    pub origin: [[f32; PACKET_LANES]; 3],
    /// Directions, `[axis][lane]`.
    pub dir: [[f32; PACKET_LANES]; 3],
    /// Per-lane lower ends of the search interval (exclusive); at least 0, as [`Ray::t_min`].
    pub t_min: [f32; PACKET_LANES],
    /// Per-lane upper ends of the search interval (exclusive).
    pub t_max: [f32; PACKET_LANES],
    /// Bit `l` set = lane `l` is traced.
    pub active: u8,
}

impl Default for RayPacket {
    fn default() -> Self {
        RayPacket {
            origin: [[0.0; PACKET_LANES]; 3],
            dir: [[0.0; PACKET_LANES]; 3],
            t_min: [0.0; PACKET_LANES],
            t_max: [f32::INFINITY; PACKET_LANES],
            active: 0,
        }
    }
}

impl RayPacket {
    /// Writes `ray` into `lane` and marks the lane active.
    pub fn set(&mut self, lane: usize, ray: &Ray) {
        for a in 0..3 {
            self.origin[a][lane] = ray.origin[a];
            self.dir[a][lane] = ray.dir[a];
        }
        self.t_min[lane] = ray.t_min;
        self.t_max[lane] = ray.t_max;
        self.active |= 1 << lane;
    }
    /// The ray in `lane` (whether active or not).
    pub fn get(&self, lane: usize) -> Ray {
        Ray {
            origin: Vec3::new(
                self.origin[0][lane],
                self.origin[1][lane],
                self.origin[2][lane],
            ),
            dir: Vec3::new(self.dir[0][lane], self.dir[1][lane], self.dir[2][lane]),
            t_min: self.t_min[lane],
            t_max: self.t_max[lane],
        }
    }
}

/// Closest hits of a [`RayPacket`], SoA. For an active lane that missed: `t = +inf`,
/// `prim = u32::MAX`, `u = v = 0`. Inactive lanes are left unchanged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HitPacket {
    /// Hit distances.
    pub t: [f32; PACKET_LANES],
    /// Triangle indices, `u32::MAX` = miss.
    pub prim: [u32; PACKET_LANES],
    /// Barycentric weights of `v1`.
    pub u: [f32; PACKET_LANES],
    /// Barycentric weights of `v2`.
    pub v: [f32; PACKET_LANES],
}

impl Default for HitPacket {
    fn default() -> Self {
        HitPacket {
            t: [f32::INFINITY; PACKET_LANES],
            prim: [u32::MAX; PACKET_LANES],
            u: [0.0; PACKET_LANES],
            v: [0.0; PACKET_LANES],
        }
    }
}

impl HitPacket {
    /// The hit of `lane`, `None` on a miss.
    pub fn get(&self, lane: usize) -> Option<Hit> {
        (self.prim[lane] != u32::MAX).then(|| Hit {
            t: self.t[lane],
            prim: self.prim[lane],
            u: self.u[lane],
            v: self.v[lane],
        })
    }
}

/// Figures about a built BVH.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BvhStats {
    /// Primitives given to the build.
    pub primitives: usize,
    /// Primitives actually in the tree (degenerate triangles / empty boxes are left out).
    pub primitives_in_tree: usize,
    /// Interior nodes (8-wide).
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Leaf blocks of 4 triangle slots (TriangleBvh: one per leaf, more in a leaf made
    /// from a bottom node of leaves).
    pub leaf_blocks: usize,
    /// Mean used slots per leaf block (TriangleBvh).
    pub leaf_fill: f64,
    /// Depth in nodes, leaves counted as a level (root = 1; 0 for an empty tree).
    pub max_depth: usize,
    /// SAH cost of the wide tree: sum over nodes of area/root area (traversal cost 1)
    /// plus sum over leaves of blocks*area/root area (intersection cost 1 per block).
    pub sah_cost: f64,
    /// Bytes held by the structure: nodes + leaf blocks (+ item index arrays for `Bvh`).
    /// Vec capacity slack is not counted; the user's triangle slice is not counted.
    pub bytes: usize,
    /// `bytes / primitives`.
    pub bytes_per_triangle: f64,
    /// Wall-clock build time in milliseconds.
    pub build_ms: f64,
}

impl std::fmt::Display for BvhStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "prims={} in_tree={} nodes={} leaves={} blocks={} fill={:.2} depth={} sah={:.2} bytes={} bytes/prim={:.1} build_ms={:.2}",
            self.primitives,
            self.primitives_in_tree,
            self.nodes,
            self.leaves,
            self.leaf_blocks,
            self.leaf_fill,
            self.max_depth,
            self.sah_cost,
            self.bytes,
            self.bytes_per_triangle,
            self.build_ms
        )
    }
}
