//! The BVH builds are deterministic: the same triangles or boxes give bit for bit the same
//! tree (nodes, leaf blocks, root) whatever the number of threads the build runs on, and the
//! same statistics (SAH cost, depth, node and leaf counts). The meshes are large enough for
//! every parallel part of the build to run (parallel binning above 65,536 primitives,
//! separate subtree tasks above 4,096).

mod rng;

use feny::accel::{Aabb, Bvh, BvhStats, Ray, TriangleBvh, brute};
use glam::Vec3;
use rng::Rng;

/// Runs `f` on a rayon pool of `threads` threads.
fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool")
        .install(f)
}

/// 90,000 small random triangles in the unit cube plus a 100×100 heightfield of quads (the
/// two halves of each quad share an edge): clustered and regular parts in one mesh.
fn mixed_mesh(rng: &mut Rng) -> Vec<[Vec3; 3]> {
    let mut tris: Vec<[Vec3; 3]> = (0..90_000)
        .map(|_| {
            let c = rng.point();
            [0; 3].map(|_| c + rng.vec(0.01))
        })
        .collect();
    let h = |i: usize, j: usize| {
        let (x, z) = (i as f32 / 100.0, j as f32 / 100.0);
        Vec3::new(x, 0.1 * (7.0 * x).sin() * (5.0 * z).cos() - 0.2, z)
    };
    for j in 0..100 {
        for i in 0..100 {
            tris.push([h(i, j), h(i + 1, j), h(i + 1, j + 1)]);
            tris.push([h(i, j), h(i + 1, j + 1), h(i, j + 1)]);
        }
    }
    tris
}

/// The statistics without the build time.
fn shape(s: BvhStats) -> BvhStats {
    BvhStats { build_ms: 0.0, ..s }
}

#[test]
fn triangle_bvh_is_the_same_on_1_2_and_3_threads() {
    let mut rng = Rng(0x0bad_5eed_1234_5678);
    let tris = mixed_mesh(&mut rng);
    let one = on_threads(1, || TriangleBvh::build(&tris));
    assert_eq!(one.stats().primitives_in_tree, tris.len());
    assert!(one.stats().nodes > 1000, "{}", one.stats());
    for threads in [2, 3] {
        let other = on_threads(threads, || TriangleBvh::build(&tris));
        assert!(
            one.same_tree(&other),
            "{threads} threads built another tree"
        );
        assert_eq!(
            shape(one.stats()),
            shape(other.stats()),
            "{threads} threads"
        );
    }
    // and the tree finds what brute force finds
    for _ in 0..200 {
        let o = rng.point() * 1.6 - 0.3 + Vec3::Y;
        let ray = Ray::new(o, rng.point() - Vec3::new(0.5, 1.5, 0.5));
        assert_eq!(
            one.intersect(&ray),
            brute::intersect(&tris, &ray),
            "{ray:?}"
        );
    }
}

#[test]
fn box_bvh_is_the_same_on_1_2_and_3_threads() {
    let mut rng = Rng(0x5eed_0000_0000_0042);
    let boxes: Vec<Aabb> = (0..70_000)
        .map(|_| {
            let c = rng.point() * 100.0;
            Aabb::new(c, c + rng.point() + 0.01)
        })
        .collect();
    let one = on_threads(1, || Bvh::build(&boxes));
    assert_eq!(one.stats().primitives_in_tree, boxes.len());
    for threads in [2, 3] {
        let other = on_threads(threads, || Bvh::build(&boxes));
        assert!(
            one.same_tree(&other),
            "{threads} threads built another tree"
        );
        assert_eq!(
            shape(one.stats()),
            shape(other.stats()),
            "{threads} threads"
        );
    }
}

#[test]
fn a_changed_mesh_gives_another_tree() {
    // `same_tree` itself can fail: one moved vertex changes a leaf block
    let mut rng = Rng(0x0bad_5eed_1234_5678);
    let mut tris = mixed_mesh(&mut rng);
    let a = TriangleBvh::build(&tris);
    tris[17][1].x += 1e-3;
    let b = TriangleBvh::build(&tris);
    assert!(!a.same_tree(&b));
}
