//! Boxes and triangles whose extents or surface areas exceed the f32 range (values the scene
//! validator accepts): the BVH build must finish with a bounded depth, the trees must find
//! what brute force finds, and `feny check` / `feny render` must exit cleanly on such scenes.
//! (Before the fix every split cost was infinite, a node got an empty child and the build
//! recursed until the stack overflowed: SIGABRT.)

mod common;
mod rng;

use common::{TempDir, feny};
use feny::accel::{Aabb, Bvh, Ray, TriangleBvh, brute};
use glam::Vec3;
use rng::Rng;

/// Runs `feny check` and `feny render` on `scene` (in a fresh folder with `files`) and
/// asserts both exit with status 0 and the image is written.
fn check_and_render(name: &str, scene: &str, files: &[(&str, &str)]) {
    let dir = TempDir::new(name);
    for (file, text) in files {
        dir.write(file, text);
    }
    let scene_path = dir.write("scene.ron", scene);
    let scene_arg = scene_path.to_string_lossy().into_owned();
    let check = feny(&["check", &scene_arg]);
    assert!(
        check.status.success(),
        "check {name}: {:?}\n{}",
        check.status,
        check.stderr
    );
    let out = dir.path("out.png");
    let out_arg = out.to_string_lossy().into_owned();
    let render = feny(&[
        "render",
        &scene_arg,
        "-o",
        &out_arg,
        "--width",
        "32",
        "--height",
        "24",
        "--threads",
        "2",
    ]);
    assert!(
        render.status.success(),
        "render {name}: {:?}\n{}",
        render.status,
        render.stderr
    );
    let png = std::fs::read(&out).expect("the image is written");
    assert_eq!(&png[1..4], b"PNG", "render {name} wrote a PNG");
}

#[test]
fn binary_renders_a_sphere_of_radius_1e19() {
    check_and_render(
        "sphere-1e19",
        "(entities: [[Camera()], [Sphere(radius: 1e19)], [Sphere()]])",
        &[],
    );
}

#[test]
fn binary_renders_a_cuboid_of_size_1e30() {
    check_and_render(
        "cuboid-1e30",
        "(entities: [[Camera()], [Cuboid(size: (1e30, 1e30, 1e30))], [Sphere()]])",
        &[],
    );
}

/// Two valid long thin triangles reaching 3.3e38 along x and along z (their union's area
/// is beyond f32), one ordinary triangle, and one whose vertices are all near 3.3e38.
const HUGE_OBJ: &str = "v 0 0 0\nv 3.3e38 0 0\nv 3.3e38 1e-30 0\nv 0 0 3.3e38\nv 0 1e-30 3.3e38\n\
v 1 0 0\nv 0 1 0\nv 3.3e38 0 0\nv 0 3.3e38 1\nv 0 0 3.3e38\n\
f 1 2 3\nf 1 4 5\nf 1 6 7\nf 8 9 10\n";

#[test]
fn binary_renders_an_obj_vertex_at_3_3e38() {
    check_and_render(
        "obj-3.3e38",
        "(entities: [[Camera()], [Mesh(file: \"huge.obj\")], [Sphere()], [Sphere(radius: 1e19)]])",
        &[("huge.obj", HUGE_OBJ)],
    );
}

/// Boxes whose pairwise unions have infinite f32 area, mixed with ordinary ones.
fn huge_boxes(rng: &mut Rng, count: usize) -> Vec<Aabb> {
    (0..count)
        .map(|i| {
            let c = rng.point() * 4.0 - 2.0;
            let r = match i % 4 {
                0 => 1e19,
                1 => 3.0e38,
                _ => 0.05 + 0.1 * rng.next(),
            };
            Aabb::new(c - Vec3::splat(r), c + Vec3::splat(r))
        })
        .collect()
}

#[test]
fn box_bvh_over_huge_boxes_reports_every_box_a_ray_crosses() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for count in [2, 3, 17, 300, 5000] {
        let boxes = huge_boxes(&mut rng, count);
        let bvh = Bvh::build(&boxes);
        let stats = bvh.stats();
        assert_eq!(stats.primitives_in_tree, count);
        // binary depth <= 40 SAH levels + log2(n) median levels, collapsed 8-wide
        assert!(stats.max_depth <= 40 + 14, "depth {}", stats.max_depth);
        for _ in 0..64 {
            let ray = Ray::new(Vec3::ZERO, rng.unit());
            let mut seen = Vec::new();
            bvh.occluded(&ray, |i, _| {
                seen.push(i);
                false
            });
            seen.sort_unstable();
            // every box here contains the origin or is crossed by some rays: compare with
            // the slab test done in f64
            let expected: Vec<u32> = (0..count as u32)
                .filter(|&i| slab_hit_f64(&boxes[i as usize], &ray))
                .collect();
            for i in &expected {
                assert!(seen.binary_search(i).is_ok(), "box {i} of {count} missed");
            }
        }
    }
}

/// Whether the ray meets the box for some `t > 0`, in f64.
fn slab_hit_f64(b: &Aabb, ray: &Ray) -> bool {
    let (mut t0, mut t1) = (0f64, f64::INFINITY);
    for a in 0..3 {
        let inv = 1.0 / ray.dir[a] as f64;
        let (n, f) = (
            (b.min[a] as f64 - ray.origin[a] as f64) * inv,
            (b.max[a] as f64 - ray.origin[a] as f64) * inv,
        );
        let (n, f) = if n <= f { (n, f) } else { (f, n) };
        t0 = t0.max(n);
        t1 = t1.min(f);
    }
    // strictly inside: rays grazing a face may go either way in f32
    t0 < t1 * (1.0 - 1e-5)
}

#[test]
fn triangle_bvh_over_huge_triangles_equals_brute_force() {
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let mut tris: Vec<[Vec3; 3]> = Vec::new();
    for i in 0..4000 {
        let c = rng.point() * 2.0 - 1.0;
        let tri = match i % 8 {
            // long thin triangles along each axis, out to 3.3e38
            0 => [
                c,
                c + Vec3::new(3.3e38, 0.0, 0.0),
                c + Vec3::new(3.3e38, 0.1, 0.0),
            ],
            1 => [
                c,
                c + Vec3::new(0.0, 0.0, -3.3e38),
                c + Vec3::new(0.1, 0.0, -3.3e38),
            ],
            2 => [
                c,
                c + Vec3::new(0.0, 1e19, 0.0),
                c + Vec3::new(0.0, 1e19, 1e19),
            ],
            _ => [c, c + rng.unit() * 0.05, c + rng.unit() * 0.05],
        };
        tris.push(tri);
    }
    let bvh = TriangleBvh::build(&tris);
    let stats = bvh.stats();
    assert!(
        stats.primitives_in_tree > tris.len() / 2,
        "in tree {}",
        stats.primitives_in_tree
    );
    assert!(stats.max_depth <= 40 + 14, "depth {}", stats.max_depth);
    let mut hits = 0;
    for _ in 0..2000 {
        let o = rng.point() * 4.0 - 2.0;
        let ray = Ray::new(o, rng.unit());
        let expected = brute::intersect(&tris, &ray);
        hits += expected.is_some() as usize;
        assert_eq!(bvh.intersect(&ray), expected, "ray {ray:?}");
        assert_eq!(bvh.occluded(&ray), expected.is_some(), "ray {ray:?}");
    }
    assert!(
        hits > 100,
        "only {hits} rays hit: the test would not test much"
    );
}

#[test]
fn build_of_many_identical_huge_boxes_finishes() {
    // every centroid equal and every area beyond f32: only median splits are possible
    let boxes = vec![Aabb::new(Vec3::splat(-3.0e38), Vec3::splat(3.0e38)); 20_000];
    let bvh = Bvh::build(&boxes);
    assert_eq!(bvh.stats().primitives_in_tree, boxes.len());
    assert!(bvh.stats().max_depth <= 40 + 16);
    let ray = Ray::new(Vec3::ZERO, Vec3::X);
    let mut n = 0;
    bvh.occluded(&ray, |_, _| {
        n += 1;
        false
    });
    assert_eq!(n, boxes.len());
}
