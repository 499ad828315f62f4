//! Every traversal kernel this CPU runs (`Kernel::supported()`) gives bit-identical hits, `t`,
//! barycentrics and primitive ids to the portable baseline (`Kernel::Sse2`): single rays,
//! occlusion, 8-ray packets (coherent camera blocks and random ones) and occlusion packets,
//! over generated meshes (sphere, soup, quads heightfield, long thin triangles, a huge
//! triangle over tiny ones, instances) and, when present, the shared real meshes.
#![allow(clippy::needless_range_loop)]

#[path = "accel_common/mod.rs"]
mod common;
mod rng;

use feny::accel::{Aabb, Bvh, HitPacket, Kernel, PACKET_LANES, Ray, RayPacket, TriangleBvh, brute};
use glam::Vec3;
use rng::Rng;

fn soup(rng: &mut Rng, n: usize) -> Vec<[Vec3; 3]> {
    (0..n)
        .map(|_| {
            let c = rng.point();
            [0; 3].map(|_| c + (rng.point() * 2.0 - 1.0) * 0.02)
        })
        .collect()
}

/// A heightfield written as quads `a b c d`, fan-triangulated from the first corner.
fn terrain(n: usize) -> Vec<[Vec3; 3]> {
    let p = |i: usize, j: usize| {
        let (x, z) = (i as f32 / n as f32, j as f32 / n as f32);
        Vec3::new(x, 0.1 * (7.0 * x).sin() * (5.0 * z).cos(), z)
    };
    let mut tris = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let q = [p(i, j), p(i, j + 1), p(i + 1, j + 1), p(i + 1, j)];
            tris.push([q[0], q[1], q[2]]);
            tris.push([q[0], q[2], q[3]]);
        }
    }
    tris
}

fn thin(rng: &mut Rng, n: usize) -> Vec<[Vec3; 3]> {
    (0..n)
        .map(|_| {
            let c = rng.point();
            let d = rng.unit() * rng.range(0.02, 0.3);
            let w = d.cross(rng.unit()).normalize_or_zero() * 1e-3;
            [c - d, c + d, c + w]
        })
        .collect()
}

fn huge_over_tiny(rng: &mut Rng, n: usize) -> Vec<[Vec3; 3]> {
    let mut tris = vec![[
        Vec3::new(-100.0, 0.0, -100.0),
        Vec3::new(100.0, 0.0, -50.0),
        Vec3::new(0.0, 0.0, 100.0),
    ]];
    for _ in 0..n {
        let c = rng.point();
        tris.push([0; 3].map(|_| c + (rng.point() * 2.0 - 1.0) * 0.005));
    }
    tris
}

fn instances() -> Vec<[Vec3; 3]> {
    let ball = common::icosphere(2, 0.4, Vec3::ZERO);
    let mut tris = Vec::new();
    for gz in 0..6 {
        for gx in 0..6 {
            let o = Vec3::new(gx as f32, 0.0, gz as f32);
            tris.extend(ball.iter().map(|t| t.map(|v| v + o)));
        }
    }
    tris
}

/// Rays from around the mesh towards random points of its bounds, plus rays from inside.
fn random_rays(rng: &mut Rng, bounds: Aabb, n: usize) -> Vec<Ray> {
    let (c, e) = (bounds.centroid(), bounds.extent().max(Vec3::splat(1e-3)));
    (0..n)
        .map(|i| {
            let target = bounds.min + rng.point() * e;
            let origin = if i % 4 == 0 {
                bounds.min + rng.point() * e
            } else {
                c + rng.unit() * e.length()
            };
            let mut ray = Ray::new(origin, (target - origin).normalize_or(Vec3::X));
            if i % 3 == 0 {
                ray.t_max = rng.range(0.05, 2.0) * e.length();
            }
            ray
        })
        .collect()
}

/// Camera rays of a 4x2 block layout (coherent packets).
fn camera_packets(bounds: Aabb, w: u32, h: u32) -> Vec<RayPacket> {
    let c = bounds.centroid();
    let eye = c + Vec3::new(0.3, 0.4, 1.6) * bounds.extent().length();
    common::camera_packets(eye, c, 40.0, w, h)
}

/// Compares every supported kernel with the baseline on one mesh. Returns the rays hit.
fn compare(name: &str, tris: &[[Vec3; 3]], rng: &mut Rng) -> usize {
    let base = TriangleBvh::build(tris);
    let mut base = base.clone();
    assert!(base.set_kernel(Kernel::Sse2));
    let rays = random_rays(rng, base.bounds(), 3000);
    let packets = camera_packets(base.bounds(), 64, 48);
    compare_rays(name, &base, &rays, packets, rng)
}

/// [`compare`] on the given rays and packets (to which packets of `rays` with random active
/// masks are added), against `base` on the baseline kernel.
fn compare_rays(
    name: &str,
    base: &TriangleBvh,
    rays: &[Ray],
    mut packets: Vec<RayPacket>,
    rng: &mut Rng,
) -> usize {
    // random (incoherent) packets with random active masks
    for chunk in rays.chunks(PACKET_LANES) {
        let mut rp = RayPacket::default();
        for (l, r) in chunk.iter().enumerate() {
            rp.set(l, r);
        }
        rp.active &= (rng.next() * 255.0) as u8 | 1;
        packets.push(rp);
    }
    let mut hit_count = 0;
    for kernel in Kernel::supported() {
        let mut bvh = base.clone();
        assert!(bvh.set_kernel(kernel));
        assert_eq!(bvh.kernel(), kernel);
        for ray in rays {
            let expected = base.intersect(ray);
            hit_count += expected.is_some() as usize;
            let got = bvh.intersect(ray);
            assert_eq!(
                got.map(|h| (h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits())),
                expected.map(|h| (h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits())),
                "{name}: {} single ray {ray:?}",
                kernel.name()
            );
            assert_eq!(bvh.occluded(ray), base.occluded(ray), "{name}: {ray:?}");
        }
        for rp in &packets {
            let (mut a, mut b) = (HitPacket::default(), HitPacket::default());
            base.intersect_packet(rp, &mut a);
            bvh.intersect_packet(rp, &mut b);
            let bits = |h: &HitPacket| (h.t.map(f32::to_bits), h.prim, h.u.map(f32::to_bits));
            assert_eq!(bits(&b), bits(&a), "{name}: {} packet", kernel.name());
            assert_eq!(bvh.occluded_packet(rp), base.occluded_packet(rp), "{name}");
        }
    }
    hit_count / Kernel::supported().len()
}

/// Triangles 1e10 to 1e21 away from the rays' origin, as large as their distance: beyond about
/// 1e19 the triangle test's edge functions (products of coordinates) overflow to infinity or
/// NaN, and every kernel must find the baseline's hits, and the baseline brute force's. (That
/// each kernel's hit mask drops a NaN edge function, which can pass the sign test, is the unit
/// test `every_kernel_rejects_a_nan_edge_function_in_its_8_ray_test`; here its `t`, NaN, would
/// fail the interval test anyway.)
#[test]
fn every_supported_kernel_equals_the_baseline_where_edge_functions_overflow() {
    let mut rng = Rng(0x0bad_f00d_1234_5678);
    let tris: Vec<[Vec3; 3]> = (0..2000)
        .map(|_| {
            let s = 10f32.powf(rng.range(10.0, 21.0));
            let c = rng.unit() * s;
            [0; 3].map(|_| c + rng.unit() * (0.6 * s))
        })
        .collect();
    let mut base = TriangleBvh::build(&tris);
    assert!(base.set_kernel(Kernel::Sse2));
    let rays: Vec<Ray> = (0..3000)
        .map(|_| Ray::new(rng.unit() * 1e3, rng.unit()))
        .collect();
    // packets of one origin, as camera rays are, and narrow enough (0.1 degrees) for the frustum
    // and the 8-ray triangle test
    let packets = (0..200)
        .map(|_| {
            let mut rp = RayPacket::default();
            let d = rng.unit();
            for l in 0..PACKET_LANES {
                rp.set(
                    l,
                    &Ray::new(Vec3::ZERO, (d + rng.unit() * 0.002).normalize()),
                );
            }
            rp
        })
        .collect();
    // the baseline finds what brute force finds
    for ray in &rays {
        let bits = |h: Option<feny::accel::Hit>| h.map(|h| (h.t.to_bits(), h.prim));
        assert_eq!(
            bits(base.intersect(ray)),
            bits(brute::intersect(&tris, ray)),
            "{ray:?}"
        );
        assert_eq!(base.occluded(ray), brute::occluded(&tris, ray), "{ray:?}");
    }
    // the near triangles are hit; the occlusion queries test far ones too (any order)
    let hits = compare_rays("overflowing edges", &base, &rays, packets, &mut rng);
    assert!(hits > 100, "{hits} of 3000 rays hit");
}

#[test]
fn every_supported_kernel_equals_the_baseline_on_generated_meshes() {
    println!(
        "kernels supported here: {:?}; detected: {:?}",
        Kernel::supported(),
        Kernel::detected()
    );
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let meshes: Vec<(&str, Vec<[Vec3; 3]>)> = vec![
        ("sphere", common::icosphere(4, 1.0, Vec3::ZERO)),
        ("soup", soup(&mut rng, 20_000)),
        ("terrain quads", terrain(60)),
        ("thin", thin(&mut rng, 20_000)),
        ("huge over tiny", huge_over_tiny(&mut rng, 10_000)),
        ("instances", instances()),
    ];
    for (name, tris) in &meshes {
        let hits = compare(name, tris, &mut rng);
        assert!(hits > 100, "{name}: only {hits} of 3000 rays hit");
    }
}

#[test]
#[cfg_attr(
    not(feny_shared_meshes),
    ignore = "needs ../shared/meshes, which is not beside the repository"
)]
fn every_supported_kernel_equals_the_baseline_on_shared_meshes_if_present() {
    let Some(dir) = common::shared_meshes() else {
        println!("NOTICE: ../shared/meshes not found, skipping");
        return;
    };
    let mut rng = Rng(0x0fed_cba9_8765_4321);
    for file in ["bunny.obj", "teapot.obj", "crytek-sponza/sponza.obj"] {
        let path = dir.join(file);
        if !path.exists() {
            println!("NOTICE: {} not found, skipping", path.display());
            continue;
        }
        let tris = common::load_obj(&path).expect("mesh loads");
        let hits = compare(file, &tris, &mut rng);
        assert!(hits > 100, "{file}: only {hits} rays hit");
    }
}

#[test]
fn every_supported_kernel_equals_the_baseline_for_the_box_bvh() {
    let mut rng = Rng(0x5555_aaaa_1234_4321);
    let boxes: Vec<Aabb> = (0..2000)
        .map(|_| {
            let c = rng.point() * 10.0;
            let r = rng.point() * 0.3 + 0.01;
            Aabb::new(c - r, c + r)
        })
        .collect();
    let mut base = Bvh::build(&boxes);
    assert!(base.set_kernel(Kernel::Sse2));
    let rays = random_rays(&mut rng, base.bounds(), 2000);
    // the leaf order seen by a recording callback is part of what must agree
    let visits = |bvh: &Bvh, ray: &Ray| {
        let mut seen = Vec::new();
        let mut r = *ray;
        bvh.intersect(&mut r, |i, r| {
            seen.push(i);
            let hit = i % 7 == 0;
            if hit {
                r.t_max *= 0.9;
            }
            hit
        });
        let mut occ = Vec::new();
        bvh.occluded(ray, |i, _| {
            occ.push(i);
            i % 11 == 0
        });
        (seen, occ)
    };
    let mut total = 0;
    for kernel in Kernel::supported() {
        let mut bvh = base.clone();
        assert!(bvh.set_kernel(kernel));
        for ray in &rays {
            let v = visits(&base, ray);
            total += v.0.len();
            assert_eq!(visits(&bvh, ray), v, "{}: {ray:?}", kernel.name());
        }
        for chunk in rays.chunks(PACKET_LANES) {
            let mut rp = RayPacket::default();
            for (l, r) in chunk.iter().enumerate() {
                rp.set(l, r);
            }
            let record = |bvh: &Bvh| {
                let mut rp = rp;
                let mut calls = Vec::new();
                bvh.intersect_packet(&mut rp, |i, rays, lanes| {
                    calls.push((i, lanes));
                    if i % 5 == 0 {
                        for l in 0..PACKET_LANES {
                            if lanes & (1 << l) != 0 {
                                rays.t_max[l] *= 0.8;
                            }
                        }
                    }
                });
                calls
            };
            assert_eq!(record(&bvh), record(&base), "{} packet", kernel.name());
        }
    }
    assert!(total > 1000, "only {total} leaf visits");
}

#[test]
fn kernel_names_round_trip_and_the_baseline_is_always_supported() {
    for k in Kernel::ALL {
        assert_eq!(Kernel::from_name(k.name()), Some(k));
    }
    assert_eq!(Kernel::from_name("avx512"), Some(Kernel::Avx512));
    assert_eq!(Kernel::from_name("AVX2"), None);
    assert_eq!(Kernel::from_name("neon"), None);
    assert!(Kernel::Sse2.is_supported());
    assert_eq!(Kernel::supported()[0], Kernel::Sse2);
    assert!(Kernel::detected().is_supported());
    assert_eq!(
        Kernel::detected(),
        *Kernel::supported().last().expect("the baseline at least")
    );
}
