//! Watertightness: rays from inside closed meshes aimed exactly at shared vertices and
//! edges never slip through.
#![allow(clippy::needless_range_loop)]

#[path = "accel_common/mod.rs"]
mod common;

use feny::accel::{HitPacket, PACKET_LANES, Ray, RayPacket, TriangleBvh, brute};
use glam::Vec3;

fn check_closed(tris: &[[Vec3; 3]], origins: &[Vec3]) {
    let bvh = TriangleBvh::build(tris);
    let mut targets = Vec::new();
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            targets.push(a);
            for s in [0.5f32, 0.25, 1.0 / 3.0, 0.9] {
                targets.push(a + (b - a) * s);
            }
        }
    }
    let mut misses = 0;
    let mut rays = Vec::new();
    for &o in origins {
        for &p in &targets {
            rays.push(Ray::new(o, p - o));
        }
    }
    for r in &rays {
        let h = bvh.intersect(r);
        if h.is_none() || !bvh.occluded(r) {
            misses += 1;
        }
        assert_eq!(h, brute::intersect(tris, r));
    }
    for chunk in rays.chunks(PACKET_LANES) {
        let mut rp = RayPacket::default();
        for (l, r) in chunk.iter().enumerate() {
            rp.set(l, r);
        }
        let mut hp = HitPacket::default();
        bvh.intersect_packet(&rp, &mut hp);
        for l in 0..chunk.len() {
            if hp.get(l).is_none() {
                misses += 1;
            }
        }
        if bvh.occluded_packet(&rp) != rp.active {
            misses += 1;
        }
    }
    assert_eq!(
        misses,
        0,
        "{} of {} rays slipped through",
        misses,
        rays.len()
    );
}

#[test]
fn icosphere_vertices_and_edges() {
    let tris = common::icosphere(3, 1.0, Vec3::new(0.1, -0.2, 0.3));
    let origins = [
        Vec3::new(0.1, -0.2, 0.3),
        Vec3::new(0.3, 0.1, 0.2),
        Vec3::new(-0.4, -0.5, 0.5),
        Vec3::new(0.1, -0.2, 1.2),
    ];
    check_closed(&tris, &origins);
}

#[test]
fn cube_corners_and_edges() {
    // axis-aligned cube: flat leaf boxes, rays along faces' planes
    let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    let v = [
        c(-1., -1., -1.),
        c(1., -1., -1.),
        c(1., 1., -1.),
        c(-1., 1., -1.),
        c(-1., -1., 1.),
        c(1., -1., 1.),
        c(1., 1., 1.),
        c(-1., 1., 1.),
    ];
    let quads = [
        [0, 3, 2, 1],
        [4, 5, 6, 7],
        [0, 1, 5, 4],
        [3, 7, 6, 2],
        [0, 4, 7, 3],
        [1, 2, 6, 5],
    ];
    let mut tris = Vec::new();
    for q in quads {
        tris.push([v[q[0]], v[q[1]], v[q[2]]]);
        tris.push([v[q[0]], v[q[2]], v[q[3]]]);
    }
    let origins = [
        c(0., 0., 0.),
        c(0.5, 0.25, -0.125),
        c(0., 0., 0.999),
        c(-0.75, 0.5, 0.5),
    ];
    check_closed(&tris, &origins);
    // rays lying in the plane of a face, from inside
    let bvh = TriangleBvh::build(&tris);
    for d in [Vec3::X, Vec3::Y, -Vec3::Z, Vec3::new(1.0, 1.0, 0.0)] {
        let r = Ray::new(c(0., 0., 0.), d);
        assert!(bvh.intersect(&r).is_some());
    }
}
