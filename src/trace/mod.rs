//! Stage 4: rays and hits over the flat scene.
//!
//! Closest-hit and any-hit queries, for single rays and for 8-ray packets (structure of arrays
//! with an active mask), over the top-level BVH of objects, each object's bottom-level BVH
//! (meshes) or analytic test, and the infinite planes. Packets and single rays return identical
//! hits: both run the same per-lane arithmetic.

pub mod shapes;
pub mod tlas;

use std::sync::atomic::{AtomicU32, Ordering};

use glam::Vec3;
use wide::f32x8;

use crate::accel::{HitPacket, PACKET_LANES, Ray, RayPacket, intersect_triangle};
use crate::flat::texture::keeps_hit;
use crate::flat::{FlatScene, MeshAccel, Object, ObjectShape};
use shapes::{Hits8, Rays8};
pub use tlas::TopLevelCounts;

/// The nearest hit of a ray in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneHit {
    /// Distance along the ray, in units of the ray direction's length.
    pub t: f32,
    /// Index into `FlatScene::objects`.
    pub object: u32,
    /// Triangle index within a mesh (0 for analytic shapes).
    pub prim: u32,
    /// Barycentric u (triangles).
    pub u: f32,
    /// Barycentric v (triangles).
    pub v: f32,
}

/// Lane `l` of a packet as a single ray.
#[inline]
pub fn lane(p: &RayPacket, l: usize) -> Ray {
    Ray {
        origin: Vec3::new(p.origin[0][l], p.origin[1][l], p.origin[2][l]),
        dir: Vec3::new(p.dir[0][l], p.dir[1][l], p.dir[2][l]),
        t_min: p.t_min[l],
        t_max: p.t_max[l],
    }
}

/// Writes a single ray into lane `l` of a packet (the active mask is not changed).
#[inline]
pub fn set_lane(p: &mut RayPacket, l: usize, r: &Ray) {
    for axis in 0..3 {
        p.origin[axis][l] = r.origin[axis];
        p.dir[axis][l] = r.dir[axis];
    }
    p.t_min[l] = r.t_min;
    p.t_max[l] = r.t_max;
}

/// A ray moved into an object's space (direction not renormalised, so `t` carries over).
#[inline]
fn to_object(object: &Object, ray: &Ray) -> Ray {
    if object.identity {
        return *ray;
    }
    Ray {
        origin: object.to_object.transform_point3(ray.origin),
        dir: object.to_object.matrix3.mul_vec3(ray.dir),
        ..*ray
    }
}

/// Closest hit of `ray` with one object, within `(t_min, t_max)`.
#[inline]
pub fn intersect_object(scene: &FlatScene, index: u32, ray: &Ray) -> Option<SceneHit> {
    let object = &scene.objects[index as usize];
    let local = to_object(object, ray);
    let analytic = |t: Option<f32>| {
        t.map(|t| SceneHit {
            t,
            object: index,
            prim: 0,
            u: 0.0,
            v: 0.0,
        })
    };
    match object.shape {
        ObjectShape::Sphere { radius } => analytic(shapes::sphere(&local, radius)),
        ObjectShape::Plane { normal, offset } => analytic(shapes::plane(&local, normal, offset)),
        ObjectShape::Cuboid { half } => analytic(shapes::cuboid(&local, half)),
        ObjectShape::Triangle { corners } => {
            intersect_triangle(&local, corners[0], corners[1], corners[2])
                .filter(|&(_, u, v)| !object.cuts_out || keeps_hit(scene, object, 0, u, v))
                .map(|(t, u, v)| SceneHit {
                    t,
                    object: index,
                    prim: 0,
                    u,
                    v,
                })
        }
        ObjectShape::Mesh { mesh } => {
            let bvh = &scene.meshes[mesh as usize].bvh;
            let found = if object.cuts_out {
                bvh.intersect_filtered(&local, |p, u, v| keeps_hit(scene, object, p, u, v))
            } else {
                bvh.intersect(&local)
            };
            found.map(|h| SceneHit {
                t: h.t,
                object: index,
                prim: h.prim,
                u: h.u,
                v: h.v,
            })
        }
    }
}

/// Any hit of `ray` with one object that blocks shadows.
#[inline]
fn occludes(scene: &FlatScene, index: u32, ray: &Ray) -> bool {
    let object = &scene.objects[index as usize];
    if !object.opaque {
        return false;
    }
    match object.shape {
        ObjectShape::Mesh { mesh } if object.cuts_out => scene.meshes[mesh as usize]
            .bvh
            .occluded_filtered(&to_object(object, ray), |p, u, v| {
                keeps_hit(scene, object, p, u, v)
            }),
        ObjectShape::Mesh { mesh } => scene.meshes[mesh as usize]
            .bvh
            .occluded(&to_object(object, ray)),
        _ => intersect_object(scene, index, ray).is_some(),
    }
}

/// The 8-wide test of an analytic object (sphere, plane, box) against world-space rays, in the
/// object's space; `None` for triangles and meshes, which are tested otherwise.
#[inline]
fn analytic_packet(object: &Object, world: &Rays8) -> Option<Hits8> {
    let local;
    let rays = if object.identity {
        world
    } else {
        local = world.transformed(&object.to_object);
        &local
    };
    match object.shape {
        ObjectShape::Sphere { radius } => Some(shapes::sphere8(rays, radius)),
        ObjectShape::Plane { normal, offset } => Some(shapes::plane8(rays, normal, offset)),
        ObjectShape::Cuboid { half } => Some(shapes::cuboid8(rays, half)),
        ObjectShape::Triangle { .. } | ObjectShape::Mesh { .. } => None,
    }
}

/// Closest hits of the `lanes` of `packet` with one object (not a mesh traced as a packet),
/// shrinking `t_max` and recording the hit of every lane that hits. `origins` holds the
/// packet's origins and directions in SoA form.
#[allow(
    clippy::needless_range_loop,
    reason = "a lane indexes several SoA arrays at once"
)]
#[inline]
fn intersect_lanes(
    scene: &FlatScene,
    index: u32,
    origins: &Rays8,
    packet: &mut RayPacket,
    lanes: u8,
    hits: &mut [Option<SceneHit>; 8],
) {
    let object = &scene.objects[index as usize];
    let world = Rays8 {
        t_max: f32x8::from(packet.t_max),
        ..*origins
    };
    if let Some(found) = analytic_packet(object, &world) {
        let mut m = found.mask & lanes;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            packet.t_max[l] = found.t[l];
            hits[l] = Some(SceneHit {
                t: found.t[l],
                object: index,
                prim: 0,
                u: 0.0,
                v: 0.0,
            });
        }
        return;
    }
    for l in 0..PACKET_LANES {
        if lanes & (1 << l) != 0
            && let Some(hit) = intersect_object(scene, index, &lane(packet, l))
        {
            packet.t_max[l] = hit.t;
            hits[l] = Some(hit);
        }
    }
}

/// Which of the `lanes` of `packet` one object blocks (any hit; lanes outside `lanes` are 0).
#[inline]
fn occludes_lanes(
    scene: &FlatScene,
    index: u32,
    origins: &Rays8,
    packet: &RayPacket,
    lanes: u8,
) -> u8 {
    let object = &scene.objects[index as usize];
    if !object.opaque || lanes == 0 {
        return 0;
    }
    let world = Rays8 {
        t_max: f32x8::from(packet.t_max),
        ..*origins
    };
    if let Some(found) = analytic_packet(object, &world) {
        return found.mask & lanes;
    }
    let mut blocked = 0;
    for l in 0..PACKET_LANES {
        if lanes & (1 << l) != 0 && occludes(scene, index, &lane(packet, l)) {
            blocked |= 1 << l;
        }
    }
    blocked
}

/// The closest hit of a ray in the scene.
pub fn intersect(scene: &FlatScene, ray: &Ray) -> Option<SceneHit> {
    let mut best: Option<SceneHit> = None;
    let mut r = *ray;
    scene
        .tlas
        .intersect(&mut r, |item, r| match intersect_object(scene, item, r) {
            Some(hit) => {
                r.t_max = hit.t;
                best = Some(hit);
                true
            }
            None => false,
        });
    for index in scene.first_plane..scene.objects.len() {
        if let Some(hit) = intersect_object(scene, index as u32, &r) {
            r.t_max = hit.t;
            best = Some(hit);
        }
    }
    best
}

/// Whether anything opaque lies on the ray within `(t_min, t_max)` (shadow rays).
pub fn occluded(scene: &FlatScene, ray: &Ray) -> bool {
    (scene.first_plane..scene.objects.len()).any(|i| occludes(scene, i as u32, ray))
        || scene.tlas.occluded(ray, |item, r| occludes(scene, item, r))
}

/// Which of up to 8 rays (lanes set in `rays.active`) something opaque blocks within their
/// `(t_min, t_max)`: per lane the same answer as [`occluded`] (an any-hit answer does not
/// depend on the order objects are tested in). Built for shadow packets that share an origin.
pub fn occluded_packet(scene: &FlatScene, rays: &RayPacket) -> u8 {
    let origins = Rays8::from_packet(rays);
    let mut blocked = 0u8;
    for index in scene.first_plane..scene.objects.len() {
        blocked |= occludes_lanes(scene, index as u32, &origins, rays, rays.active & !blocked);
    }
    let mut packet = *rays;
    packet.active &= !blocked;
    if packet.active == 0 {
        return blocked;
    }
    // A blocked lane's t_max drops below every box, so the traversal stops visiting for it.
    const DONE: f32 = -1.0;
    scene
        .tlas
        .intersect_packet(&mut packet, |item, packet, lanes| {
            let found = occludes_lanes(scene, item, &origins, packet, lanes & !blocked);
            blocked |= found;
            let mut m = found;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                packet.t_max[l] = DONE;
            }
        });
    blocked
}

/// At most this many active lanes reaching a mesh instance trace it as single rays.
pub const SINGLE_RAY_THRESHOLD: u32 = 2;

/// How many of a mesh's typical triangles (`MeshAccel::triangle_size`) a packet's footprint
/// may span where it enters the mesh for the lanes to go through its BVH as one frustum packet;
/// wider packets go through it one lane at a time. A packet over a few large triangles shares
/// its traversal; one over many small ones (1,000 bunnies at 1280×720 span about 11 triangles
/// per 4×2 pixels) parts ways at every leaf, where single rays are faster.
pub const PACKET_FOOTPRINT: f32 = 4.0;

static FOOTPRINT_BITS: AtomicU32 = AtomicU32::new(PACKET_FOOTPRINT.to_bits());

/// Sets the [`PACKET_FOOTPRINT`] ratio process-wide (0: mesh BVHs always one lane at a time;
/// infinity: always as a packet), for benchmarks; the hits do not depend on it.
pub fn set_packet_footprint(ratio: f32) {
    FOOTPRINT_BITS.store(ratio.to_bits(), Ordering::Relaxed);
}

/// How a packet widens: the largest chord between its active lanes' unit directions and the
/// first one's (about the angle between them, so the footprint widens by about that much per
/// unit of distance), and the largest distance of an origin from the first one's (world space).
#[derive(Clone, Copy)]
struct Spread {
    angle: f32,
    origins: f32,
}

impl Spread {
    fn of(rays: &RayPacket) -> Spread {
        let f = rays.active.trailing_zeros() as usize;
        let at = |v: &[[f32; 8]; 3], l: usize| Vec3::new(v[0][l], v[1][l], v[2][l]);
        let (o0, d0) = (at(&rays.origin, f), at(&rays.dir, f).normalize_or_zero());
        let mut spread = Spread {
            angle: 0.0,
            origins: 0.0,
        };
        for l in 0..PACKET_LANES {
            if rays.active & (1 << l) != 0 {
                let d = at(&rays.dir, l).normalize_or_zero();
                spread.angle = spread.angle.max((d - d0).length());
                spread.origins = spread.origins.max((at(&rays.origin, l) - o0).length());
            }
        }
        spread
    }
}

/// Whether a packet spreading as `spread` is narrow enough where it reaches the instance
/// `object` of `mesh` to go through the mesh's BVH as one packet: its footprint at the nearest
/// point of the instance's bounding sphere spans at most [`PACKET_FOOTPRINT`] of the mesh's
/// typical triangles (world space; the instance's largest scale stands for its scale).
#[inline]
fn narrow_at(rays: &RayPacket, spread: Spread, object: &Object, mesh: &MeshAccel) -> bool {
    let f = rays.active.trailing_zeros() as usize;
    let origin = Vec3::new(rays.origin[0][f], rays.origin[1][f], rays.origin[2][f]);
    let bounds = mesh.bvh.bounds();
    let m = object.to_world.matrix3;
    let scale = m
        .x_axis
        .length_squared()
        .max(m.y_axis.length_squared())
        .max(m.z_axis.length_squared())
        .sqrt();
    let center = object
        .to_world
        .transform_point3((bounds.min + bounds.max) * 0.5);
    let radius = (bounds.max - bounds.min).length() * 0.5 * scale;
    let distance = ((center - origin).length() - radius).max(0.0);
    let footprint = spread.angle * distance + spread.origins;
    let ratio = f32::from_bits(FOOTPRINT_BITS.load(Ordering::Relaxed));
    footprint <= ratio * mesh.triangle_size * scale
}

/// Closest hits of the `lanes` of `packet` with object `item` of the top level, shrinking
/// `t_max` and recording the hit of every lane that hits: a mesh instance reached by more than
/// [`SINGLE_RAY_THRESHOLD`] lanes whose footprint there spans at most [`PACKET_FOOTPRINT`] of
/// its triangles is traced through its BVH as a packet, in object space; anything else goes
/// through [`intersect_lanes`].
#[allow(
    clippy::needless_range_loop,
    reason = "a lane indexes several SoA arrays at once"
)]
#[inline]
fn enter_object(
    scene: &FlatScene,
    item: u32,
    origins: &Rays8,
    packet: &mut RayPacket,
    lanes: u8,
    spread: &mut Option<Spread>,
    hits: &mut [Option<SceneHit>; 8],
) {
    let object = &scene.objects[item as usize];
    // A packet pays off only when enough of its lanes reach the object (Embree's hybrid
    // traversal switches to single rays below a threshold the same way).
    let ObjectShape::Mesh { mesh } = object.shape else {
        return intersect_lanes(scene, item, origins, packet, lanes, hits);
    };
    if lanes.count_ones() <= SINGLE_RAY_THRESHOLD {
        return intersect_lanes(scene, item, origins, packet, lanes, hits);
    }
    // Lanes that part ways over small triangles go one at a time.
    let accel = &scene.meshes[mesh as usize];
    let spread = *spread.get_or_insert_with(|| Spread::of(packet));
    if !narrow_at(packet, spread, object, accel) {
        return intersect_lanes(scene, item, origins, packet, lanes, hits);
    }
    // The lanes in object space.
    let mut local = *packet;
    local.active = lanes;
    if !object.identity {
        for l in 0..PACKET_LANES {
            if lanes & (1 << l) != 0 {
                let r = to_object(object, &lane(packet, l));
                set_lane(&mut local, l, &r);
            }
        }
    }
    let bvh = &accel.bvh;
    let mut found = HitPacket::default();
    if object.cuts_out {
        bvh.intersect_packet_filtered(&local, &mut found, |p, u, v| {
            keeps_hit(scene, object, p, u, v)
        });
    } else {
        bvh.intersect_packet(&local, &mut found);
    }
    for l in 0..PACKET_LANES {
        if lanes & (1 << l) != 0 && found.prim[l] != u32::MAX && found.t[l] < packet.t_max[l] {
            packet.t_max[l] = found.t[l];
            hits[l] = Some(SceneHit {
                t: found.t[l],
                object: item,
                prim: found.prim[l],
                u: found.u[l],
                v: found.v[l],
            });
        }
    }
}

/// Closest hits of up to 8 rays (lanes set in `rays.active`); `hits[l]` is `None` for misses
/// and inactive lanes. Identical to calling [`intersect`] per lane.
///
/// The top level is traversed as a packet ([`tlas`]: each lane enters only the objects its own
/// ray reaches before its own closest hit, nearest first); the lanes reaching an analytic
/// object are tested 8 at a time ([`shapes::sphere8`] and its siblings), those reaching a mesh
/// instance go through its BVH as a packet when more than [`SINGLE_RAY_THRESHOLD`] do and the
/// packet is narrow against the mesh's triangles ([`PACKET_FOOTPRINT`]), else one at a time.
pub fn intersect_packet(scene: &FlatScene, rays: &RayPacket, hits: &mut [Option<SceneHit>; 8]) {
    *hits = [None; 8];
    let origins = Rays8::from_packet(rays);
    let mut packet = *rays;
    let mut spread = None;
    tlas::closest_packet(&scene.tlas, &mut packet, |item, packet, lanes| {
        enter_object(scene, item, &origins, packet, lanes, &mut spread, hits);
    });
    let lanes = packet.active;
    for index in scene.first_plane..scene.objects.len() {
        intersect_lanes(scene, index as u32, &origins, &mut packet, lanes, hits);
    }
}

/// [`intersect_packet`] lane by lane: [`intersect`] for each active lane (`--no-packets`).
pub fn intersect_each(scene: &FlatScene, rays: &RayPacket, hits: &mut [Option<SceneHit>; 8]) {
    for (l, hit) in hits.iter_mut().enumerate() {
        *hit = if rays.active & (1 << l) != 0 {
            intersect(scene, &lane(rays, l))
        } else {
            None
        };
    }
}

/// What the closest-hit query of one packet does at the top level, for diagnostics
/// (`benches/packets.rs`): with [`intersect_packet`]'s traversal, with the generic packet
/// traversal of [`crate::accel::Bvh::intersect_packet`] (only the object calls are counted),
/// and as 8 single rays. `blas_nodes` sums the single-ray BVH node tests of every lane entering
/// a mesh instance, from where it enters (what the lanes' distances left to do there).
pub fn top_level_counts(scene: &FlatScene, rays: &RayPacket) -> [TopLevelCounts; 3] {
    let origins = Rays8::from_packet(rays);
    let mut counts = [TopLevelCounts::default(); 3];
    let blas_nodes = |packet: &RayPacket, item: u32, lanes: u8| {
        let object = &scene.objects[item as usize];
        let ObjectShape::Mesh { mesh } = object.shape else {
            return 0;
        };
        (0..PACKET_LANES)
            .filter(|l| lanes & (1 << l) != 0)
            .map(|l| {
                let local = to_object(object, &lane(packet, l));
                scene.meshes[mesh as usize].bvh.visits(&local, false).nodes
            })
            .sum::<u64>()
    };
    // This module's packet traversal.
    let (mut hits, mut blas) = ([None; 8], 0);
    let mut packet = *rays;
    counts[0] = tlas::closest_packet_counted(&scene.tlas, &mut packet, |item, packet, lanes| {
        blas += blas_nodes(packet, item, lanes);
        enter_object(scene, item, &origins, packet, lanes, &mut None, &mut hits);
    });
    counts[0].blas_nodes = blas;
    // The generic packet traversal.
    let (mut hits, mut blas, mut calls, mut entered) = ([None; 8], 0, 0, 0);
    let mut packet = *rays;
    scene
        .tlas
        .intersect_packet(&mut packet, |item, packet, lanes| {
            calls += 1;
            entered += u64::from(lanes.count_ones());
            blas += blas_nodes(packet, item, lanes);
            enter_object(scene, item, &origins, packet, lanes, &mut None, &mut hits);
        });
    counts[1] = TopLevelCounts {
        object_calls: calls,
        lanes_entered: entered,
        blas_nodes: blas,
        ..TopLevelCounts::default()
    };
    // Single rays, closest child first.
    for l in 0..PACKET_LANES {
        if rays.active & (1 << l) == 0 {
            continue;
        }
        let (mut hits, mut blas) = ([None; 8], 0);
        let mut packet = *rays;
        let mut c =
            tlas::closest_single_counted(&scene.tlas, &mut packet, l, |item, packet, lanes| {
                blas += blas_nodes(packet, item, lanes);
                intersect_lanes(scene, item, &origins, packet, lanes, &mut hits);
            });
        c.blas_nodes = blas;
        counts[2] += c;
    }
    counts
}
