//! Criterion benchmarks: build, single rays, packets and occlusion on a generated
//! icosphere, and on the Stanford bunny when `../shared/meshes` is present.

#[path = "../tests/accel_common/mod.rs"]
mod common;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use feny::accel::{HitPacket, Ray, RayPacket, TriangleBvh};
use feny::throughput::BenchCamera;
use glam::Vec3;
use std::hint::black_box;

const W: u32 = 256;
const H: u32 = 144;

fn rays(cam: &BenchCamera) -> (Vec<Ray>, Vec<RayPacket>) {
    let dirs = cam.directions();
    let org = cam.origin();
    let single: Vec<Ray> = dirs.iter().map(|&d| Ray::new(org, d)).collect();
    let mut packets = Vec::new();
    for by in (0..H as usize).step_by(2) {
        for bx in (0..W as usize).step_by(4) {
            let mut rp = RayPacket::default();
            for l in 0..8 {
                rp.set(l, &single[(by + l / 4) * W as usize + bx + l % 4]);
            }
            packets.push(rp);
        }
    }
    (single, packets)
}

fn bench_mesh(c: &mut Criterion, name: &str, tris: &[[Vec3; 3]], cam: &BenchCamera) {
    let mut g = c.benchmark_group(name);
    g.sample_size(10);
    g.throughput(Throughput::Elements(tris.len() as u64));
    g.bench_function("build", |b| b.iter(|| TriangleBvh::build(black_box(tris))));
    let bvh = TriangleBvh::build(tris);
    let (single, packets) = rays(cam);
    g.throughput(Throughput::Elements(single.len() as u64));
    g.bench_function("single", |b| {
        b.iter(|| single.iter().filter(|r| bvh.intersect(r).is_some()).count())
    });
    g.bench_function("packet8", |b| {
        b.iter(|| {
            let mut n = 0;
            for p in &packets {
                let mut h = HitPacket::default();
                bvh.intersect_packet(p, &mut h);
                n += h.prim.iter().filter(|&&p| p != u32::MAX).count();
            }
            n
        })
    });
    g.bench_function("occluded1", |b| {
        b.iter(|| single.iter().filter(|r| bvh.occluded(r)).count())
    });
    g.bench_function("occluded8", |b| {
        b.iter(|| {
            packets
                .iter()
                .map(|p| bvh.occluded_packet(p).count_ones())
                .sum::<u32>()
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let sphere = common::icosphere(6, 1.0, Vec3::ZERO);
    let cam = BenchCamera {
        width: W,
        height: H,
        eye: [0.0, 0.0, 3.0],
        target: [0.0; 3],
        up: [0.0, 1.0, 0.0],
        vfov_deg: 45.0,
    };
    bench_mesh(c, "icosphere6", &sphere, &cam);
    if let Some(dir) = common::shared_meshes()
        && let Ok(bunny) = common::load_obj(&dir.join("bunny.obj"))
    {
        let cam = BenchCamera {
            width: W,
            height: H,
            eye: [-0.017, 0.135, 0.36],
            target: [-0.017, 0.105, 0.0],
            up: [0.0, 1.0, 0.0],
            vfov_deg: 30.0,
        };
        bench_mesh(c, "bunny", &bunny, &cam);
    } else {
        println!("NOTICE: ../shared/meshes/bunny.obj not found, bunny benchmarks skipped");
    }
}

criterion_group!(accel, benches);
criterion_main!(accel);
