//! Real meshes of `../shared/meshes`: hits and tsum on the Embree anchor cameras
//! (1920x1080) agree with Embree's figures (`shared/anchors/embree/RESULTS.md`).
//! Skipped, with a notice, when the folder is absent.
#![allow(clippy::needless_range_loop)]

#[path = "accel_common/mod.rs"]
mod common;

use feny::accel::{HitPacket, Ray, RayPacket, TriangleBvh};
use feny::throughput::BenchCamera;
use rayon::prelude::*;

struct Case {
    file: &'static str,
    eye: [f64; 3],
    target: [f64; 3],
    vfov: f64,
    hits: u64,
    tsum: f64,
}

fn run_case(c: &Case) {
    let Some(dir) = common::shared_meshes() else {
        println!("NOTICE: ../shared/meshes not found, skipping {}", c.file);
        return;
    };
    let path = dir.join(c.file);
    if !path.exists() {
        println!("NOTICE: {} not found, skipping", path.display());
        return;
    }
    let tris = common::load_obj(&path).expect("mesh loads");
    let bvh = TriangleBvh::build(&tris);
    let cam = BenchCamera {
        width: 1920,
        height: 1080,
        eye: c.eye,
        target: c.target,
        up: [0.0, 1.0, 0.0],
        vfov_deg: c.vfov,
    };
    let dirs = cam.directions();
    let org = cam.origin();
    let (w, h) = (cam.width as usize, cam.height as usize);
    // packets of 4x2 pixels, one row pair per task; t per pixel (inf = miss)
    let rows: Vec<Vec<f32>> = (0..h / 2)
        .into_par_iter()
        .map(|by| {
            let mut out = vec![f32::INFINITY; 2 * w];
            for bx in (0..w).step_by(4) {
                let mut rp = RayPacket::default();
                for l in 0..8 {
                    let (x, y) = (bx + l % 4, 2 * by + l / 4);
                    rp.set(l, &Ray::new(org, dirs[y * w + x]));
                }
                let mut hp = HitPacket::default();
                bvh.intersect_packet(&rp, &mut hp);
                let occ = if by % 4 == 0 {
                    bvh.occluded_packet(&rp)
                } else {
                    0
                };
                for l in 0..8 {
                    out[(l / 4) * w + bx + l % 4] = hp.t[l];
                    if by % 4 == 0 {
                        assert_eq!(occ & (1 << l) != 0, hp.prim[l] != u32::MAX);
                    }
                    // single rays on a subset must agree bit for bit
                    if by % 8 == 0 {
                        let s = bvh.intersect(&rp.get(l));
                        assert_eq!(s, hp.get(l), "pixel {} {}", bx + l % 4, 2 * by + l / 4);
                    }
                }
            }
            out
        })
        .collect();
    let mut hits = 0u64;
    let mut tsum = 0f64;
    for row in &rows {
        for &t in row {
            if t.is_finite() {
                hits += 1;
                tsum += t as f64;
            }
        }
    }
    let dh = (hits as f64 - c.hits as f64).abs() / c.hits as f64;
    let dt = (tsum - c.tsum).abs() / c.tsum;
    println!(
        "{}: hits {} (Embree {}), tsum {:.6} (Embree {:.6}), rel {:.2e} {:.2e}",
        c.file, hits, c.hits, tsum, c.tsum, dh, dt
    );
    assert!(dh <= 1e-4, "hits {hits} vs {}", c.hits);
    assert!(dt <= 1e-5, "tsum {tsum} vs {}", c.tsum);
}

#[test]
#[cfg_attr(
    not(feny_shared_meshes),
    ignore = "needs ../shared/meshes, which is not beside the repository"
)]
fn bunny() {
    run_case(&Case {
        file: "bunny.obj",
        eye: [-0.017, 0.135, 0.36],
        target: [-0.017, 0.105, 0.0],
        vfov: 30.0,
        hits: 513258,
        tsum: 168808.246400,
    });
}

#[test]
#[cfg_attr(
    not(feny_shared_meshes),
    ignore = "needs ../shared/meshes, which is not beside the repository"
)]
fn teapot() {
    run_case(&Case {
        file: "teapot.obj",
        eye: [3.3, 3.9, 7.2],
        target: [0.2, 1.35, 0.0],
        vfov: 40.0,
        hits: 405341,
        tsum: 2889614.749146,
    });
}

#[test]
#[cfg_attr(
    not(feny_shared_meshes),
    ignore = "needs ../shared/meshes, which is not beside the repository"
)]
fn sponza() {
    run_case(&Case {
        file: "crytek-sponza/sponza.obj",
        eye: [-1250.0, 200.0, 40.0],
        target: [1000.0, 420.0, 40.0],
        vfov: 60.0,
        hits: 2073540,
        tsum: 1273982199.592407,
    });
}

#[test]
#[cfg_attr(
    not(feny_shared_meshes),
    ignore = "needs ../shared/meshes, which is not beside the repository"
)]
fn dragon() {
    run_case(&Case {
        file: "dragon.obj.gz",
        eye: [-0.006, 0.16, 0.40],
        target: [-0.006, 0.125, 0.0],
        vfov: 30.0,
        hits: 444923,
        tsum: 178835.496206,
    });
}
