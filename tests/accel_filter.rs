//! Hit filters (`TriangleBvh::*_filtered`): a filter that rejects about half of the
//! candidate hits gives, on every kernel this CPU runs, exactly the hits of brute force
//! with the same filter — closest hit and any hit, single rays and 8-ray packets (coherent
//! camera blocks and incoherent random ones).
#![allow(clippy::needless_range_loop)]

#[path = "accel_common/mod.rs"]
mod common;
mod rng;

use feny::accel::{Aabb, Hit, HitPacket, Kernel, PACKET_LANES, Ray, RayPacket, TriangleBvh, brute};
use glam::Vec3;
use rng::Rng;

/// Six bumpy layers of quads (fan-triangulated) one behind the other, so that a rejected
/// hit usually uncovers one further back, plus a soup of small triangles among them.
fn layers_and_soup(rng: &mut Rng) -> Vec<[Vec3; 3]> {
    let n = 12;
    let mut tris = Vec::new();
    for layer in 0..6 {
        let z0 = layer as f32 * 0.15;
        let p = |i: usize, j: usize| {
            let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
            Vec3::new(x, y, z0 + 0.03 * (9.0 * x).sin() * (7.0 * y).cos())
        };
        for j in 0..n {
            for i in 0..n {
                let q = [p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)];
                tris.push([q[0], q[1], q[2]]);
                tris.push([q[0], q[2], q[3]]);
            }
        }
    }
    for _ in 0..600 {
        let c = rng.point();
        tris.push([0; 3].map(|_| c + (rng.point() * 2.0 - 1.0) * 0.04));
    }
    tris
}

/// Rejects the odd triangles.
fn odd_triangles_cut(prim: u32, _u: f32, _v: f32) -> bool {
    prim.is_multiple_of(2)
}

/// An alpha cutout in barycentric space: an 8 x 8 checkerboard of transparent cells.
fn checker_cut(_prim: u32, u: f32, v: f32) -> bool {
    ((u * 8.0).floor() as i32 + (v * 8.0).floor() as i32) % 2 == 0
}

fn bits(h: Option<Hit>) -> Option<(u32, u32, u32, u32)> {
    h.map(|h| (h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits()))
}

/// Rays from in front of the layers, from inside them and from behind, some with a short
/// `t_max`.
fn random_rays(rng: &mut Rng, bounds: Aabb, n: usize) -> Vec<Ray> {
    let e = bounds.extent();
    (0..n)
        .map(|i| {
            let target = bounds.min + rng.point() * e;
            let origin = match i % 3 {
                0 => bounds.min + rng.point() * e,
                1 => bounds.min + rng.point() * e - Vec3::Z * 2.0,
                _ => bounds.min + rng.point() * e + Vec3::Z * 2.0,
            };
            let mut ray = Ray::new(origin, (target - origin).normalize_or(Vec3::Z));
            if i % 5 == 0 {
                ray.t_max = 0.5 + rng.next();
            }
            ray
        })
        .collect()
}

/// Camera rays of 4x2 pixel blocks looking through the layers (coherent packets).
fn camera_packets(bounds: Aabb, w: u32, h: u32) -> Vec<RayPacket> {
    let c = bounds.centroid();
    common::camera_packets(c - Vec3::new(0.1, 0.2, 2.5), c, 30.0, w, h)
}

/// Checks every query with `filter` against brute force on every kernel. Returns how many
/// rays' closest hit the filter changed (so the caller can require that it did something).
fn check_filter(name: &str, filter: fn(u32, f32, f32) -> bool) -> usize {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let tris = layers_and_soup(&mut rng);
    let base = TriangleBvh::build(&tris);
    let rays = random_rays(&mut rng, base.bounds(), 1500);
    let mut packets = camera_packets(base.bounds(), 48, 32);
    for chunk in rays.chunks(PACKET_LANES) {
        let mut rp = RayPacket::default();
        for (l, r) in chunk.iter().enumerate() {
            rp.set(l, r);
        }
        rp.active &= (rng.next() * 255.0) as u8 | 1;
        packets.push(rp);
    }

    // Brute-force references, once
    let single_ref: Vec<Option<Hit>> = rays
        .iter()
        .map(|r| brute::intersect_filtered(&tris, r, filter))
        .collect();
    let packet_ref: Vec<[Option<Hit>; PACKET_LANES]> = packets
        .iter()
        .map(|rp| std::array::from_fn(|l| brute::intersect_filtered(&tris, &rp.get(l), filter)))
        .collect();
    let mut changed = 0;
    for (r, expected) in rays.iter().zip(&single_ref) {
        assert_eq!(
            brute::occluded_filtered(&tris, r, filter),
            expected.is_some(),
            "{name}: brute occlusion {r:?}"
        );
        if let Some(h) = expected {
            assert!(
                filter(h.prim, h.u, h.v),
                "{name}: brute kept a rejected hit"
            );
        }
        changed += (bits(*expected) != bits(brute::intersect(&tris, r))) as usize;
    }

    for kernel in Kernel::supported() {
        let mut bvh = base.clone();
        assert!(bvh.set_kernel(kernel));
        let k = kernel.name();
        // Single rays
        for (r, expected) in rays.iter().zip(&single_ref) {
            assert_eq!(
                bits(bvh.intersect_filtered(r, filter)),
                bits(*expected),
                "{name} {k}: closest hit of {r:?}"
            );
            assert_eq!(
                bvh.occluded_filtered(r, filter),
                expected.is_some(),
                "{name} {k}: occlusion of {r:?}"
            );
        }
        // Packets
        for (rp, expected) in packets.iter().zip(&packet_ref) {
            let mut hp = HitPacket::default();
            bvh.intersect_packet_filtered(rp, &mut hp, filter);
            let occ = bvh.occluded_packet_filtered(rp, filter);
            assert_eq!(occ & !rp.active, 0, "{name} {k}: inactive lanes reported");
            for l in 0..PACKET_LANES {
                if rp.active & (1 << l) == 0 {
                    continue;
                }
                assert_eq!(
                    bits(hp.get(l)),
                    bits(expected[l]),
                    "{name} {k}: packet lane {l} of {:?}",
                    rp.get(l)
                );
                assert_eq!(
                    occ & (1 << l) != 0,
                    expected[l].is_some(),
                    "{name} {k}: occlusion packet lane {l} of {:?}",
                    rp.get(l)
                );
            }
        }
    }
    changed
}

#[test]
fn filter_rejecting_odd_triangles_equals_brute_force_on_every_kernel() {
    let changed = check_filter("odd triangles", odd_triangles_cut);
    // about half the first hits are odd triangles: the filter must have changed many
    assert!(
        changed > 300,
        "the filter changed only {changed} of 1500 rays"
    );
}

#[test]
fn checkerboard_alpha_cutout_equals_brute_force_on_every_kernel() {
    let changed = check_filter("checkerboard", checker_cut);
    assert!(
        changed > 300,
        "the filter changed only {changed} of 1500 rays"
    );
}

#[test]
fn accept_all_filter_equals_the_unfiltered_queries() {
    let mut rng = Rng(7);
    let tris = layers_and_soup(&mut rng);
    let bvh = TriangleBvh::build(&tris);
    for r in random_rays(&mut rng, bvh.bounds(), 500) {
        assert_eq!(
            bits(bvh.intersect_filtered(&r, |_, _, _| true)),
            bits(bvh.intersect(&r))
        );
        assert_eq!(
            bvh.occluded_filtered(&r, feny::accel::AcceptAll),
            bvh.occluded(&r)
        );
        // rejecting everything: nothing is hit
        assert_eq!(bvh.intersect_filtered(&r, |_, _, _| false), None);
        assert!(!bvh.occluded_filtered(&r, |_, _, _| false));
    }
}
