//! Packets give the answers of single rays: shadow packets from a light (any hit) and camera
//! packets (closest hit), on the gallery-like scene of many objects (the top level traversed as
//! a packet, the spheres, boxes and planes tested 8 lanes at a time) and on a scene of many
//! overlapping mesh instances (the per-lane culled top level and mesh BVHs), down to rays that
//! graze silhouettes; and the images with and without packets are bit-identical in ray tracing.

mod common;
mod rng;

use feny::accel::{Ray, RayPacket};
use feny::film::{Film, FilmSpec};
use feny::flat::{FlatScene, ObjectShape};
use feny::render::{RenderOptions, Renderer};
use feny::trace::{self, SceneHit};
use glam::Vec3;
use rng::Rng;

/// A floor, a back wall, a grid of 36 spheres (some scaled, every fifth a mirror), 12 boxes
/// (some rotated), two point lights, a spotlight and a directional light.
fn gallery_like() -> FlatScene {
    let mut entities = String::new();
    for i in 0..36 {
        let (x, z) = ((i % 6) as f32 * 1.3 - 3.2, (i / 6) as f32 * 1.3 - 1.0);
        let r = 0.3 + 0.05 * (i % 4) as f32;
        let scale = if i % 7 == 0 {
            ", scale: (1, 1.6, 1)"
        } else {
            ""
        };
        let mirror = if i % 5 == 0 {
            "reflectivity: (0.7, 0.7, 0.7), "
        } else {
            ""
        };
        entities += &format!(
            "[Sphere(radius: {r}), Transform(translation: ({x}, {r}, {z}){scale}), Material({mirror}diffuse: (0.6, 0.5, 0.4), specular: (0.5, 0.5, 0.5), shininess: 30)],\n"
        );
    }
    for i in 0..12 {
        let (x, z) = ((i % 4) as f32 * 2.0 - 3.0, (i / 4) as f32 * 2.2 + 6.0);
        entities += &format!(
            "[Cuboid(size: (0.8, {h}, 0.8)), Transform(translation: ({x}, {y}, {z}), rotation: (0, {a}, 0)), Material(diffuse: (0.3, 0.6, 0.7))],\n",
            h = 0.5 + 0.2 * (i % 3) as f32,
            y = 0.25 + 0.1 * (i % 3) as f32,
            a = 15 * i,
        );
    }
    let source = format!(
        r#"(
    entities: [
        [Camera(eye: (2, 7, -16), target: (0, 1.2, 2), fov: 50)],
        [Plane(normal: (0, 1, 0), offset: 0), Material(diffuse: (0.7, 0.7, 0.6), specular: (0.2, 0.2, 0.2), shininess: 8)],
        [Plane(normal: (0, 0, -1), offset: -12), Material(diffuse: (0.5, 0.55, 0.65))],
        {entities}
        [PointLight(position: (-6, 9, -6))],
        [PointLight(position: (7, 6, -3))],
        [SpotLight(position: (0, 12, 4), axis: (0, -12, -2), half_angle: 30, exponent: 4)],
        [DirectionalLight(direction: (1, -4, 3))],
    ],
    settings: (width: 96, height: 54, mode: Trace, max_depth: 5),
)"#
    );
    common::flat_from_str(&source)
}

/// A hit as bits (distance, object, triangle, barycentrics), `None` for a miss.
fn hit_bits(hit: Option<SceneHit>) -> Option<(u32, u32, u32, u32, u32)> {
    hit.map(|h| {
        (
            h.t.to_bits(),
            h.object,
            h.prim,
            h.u.to_bits(),
            h.v.to_bits(),
        )
    })
}

/// 48 Suzanne instances on an overlapping grid (each 2.7 wide, 1.1 apart, turned 23° more than
/// the last, every third a mirror), 12 tori crossing them (rotated, glass), a floor and two
/// lights; the camera looks down at them with sky above, so packets hit, miss, and part ways at
/// silhouettes.
fn many_instances(mode: &str) -> FlatScene {
    let source = format!(
        r#"(
    entities: [
        [Camera(eye: (1, 4.5, 11), target: (1.5, 0.8, 2), fov: 55)],
        [Plane(normal: (0, 1, 0), offset: -0.9), Material(diffuse: (0.6, 0.6, 0.5))],
        [Mesh(file: "meshes/suzanne.obj"), Transform(translation: (-2.5, 0, -1), scale: (0.8, 0.8, 0.8)),
         Material(diffuse: (0.7, 0.4, 0.3), specular: (0.4, 0.4, 0.4), shininess: 20),
         Repeat(grid: (8, 1, 6), spacing: (1.1, 0, 1.3), step: (rotation: (0, 23, 0)),
                cycle: {{ "Material.reflectivity": [(0.5, 0.5, 0.5), (0, 0, 0), (0, 0, 0)] }})],
        [Mesh(file: "meshes/torus.obj"), Transform(translation: (-2, 0.4, 0), scale: (0.7, 0.7, 0.7)),
         Material(diffuse: (0.2, 0.5, 0.7), transparency: (0.6, 0.6, 0.6), ior: 1.4),
         Repeat(count: 12, step: (translation: (0.6, 0.08, 0.5), rotation: (29, 41, 0)))],
        [PointLight(position: (-4, 8, 6))],
        [DirectionalLight(direction: (1, -3, -2))],
    ],
    settings: (width: 120, height: 68, mode: {mode}, max_depth: 4),
)"#
    );
    // Named inside `scenes/`, so that `meshes/…` resolves there.
    let path = common::repo().join("scenes/many-instances-test.ron");
    let scene = feny::scene::load_str(&path, source)
        .unwrap_or_else(|e| panic!("scene should load:\n{}", e.report()));
    let flat = common::flatten(&scene, scene.settings);
    let instances = flat.objects[..flat.first_plane]
        .iter()
        .filter(|o| matches!(o.shape, ObjectShape::Mesh { .. }))
        .count();
    assert_eq!(instances, 60, "48 Suzannes and 12 tori");
    flat
}

/// A camera ray through pixel `(x, y)` at sub-pixel offset `(sx, sy)`.
fn camera_ray(scene: &FlatScene, x: u32, y: u32, sx: f64, sy: f64) -> Ray {
    Ray {
        origin: scene.camera.origin(),
        dir: scene.camera.direction(x, y, sx, sy),
        t_min: 0.0,
        t_max: f32::INFINITY,
    }
}

/// The packet of `rays` (lanes `active`).
fn packet_of(rays: &[Ray; 8], active: u8) -> RayPacket {
    let mut packet = RayPacket {
        active,
        ..RayPacket::default()
    };
    for (l, ray) in rays.iter().enumerate() {
        trace::set_lane(&mut packet, l, ray);
    }
    packet
}

/// Checks that every active lane of the packet hits exactly what its single ray hits; returns
/// the single-ray hits.
fn check_packet(
    scene: &FlatScene,
    rays: &[Ray; 8],
    active: u8,
    what: &str,
) -> [Option<SceneHit>; 8] {
    let mut hits = [None; 8];
    trace::intersect_packet(scene, &packet_of(rays, active), &mut hits);
    let mut singles = [None; 8];
    for l in 0..8 {
        if active & (1 << l) != 0 {
            singles[l] = trace::intersect(scene, &rays[l]);
        }
        assert_eq!(hit_bits(hits[l]), hit_bits(singles[l]), "{what}, lane {l}");
    }
    singles
}

#[test]
fn camera_packets_hit_what_single_rays_hit_among_many_mesh_instances() {
    let scene = many_instances("Cast");
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let (mut hit, mut missed, mut parted) = (0, 0, 0);
    for by in (0..68).step_by(2) {
        for bx in (0..120).step_by(4) {
            // 4×2 pixels at a random sub-pixel position, some lanes off.
            let (sx, sy) = (f64::from(rng.next()), f64::from(rng.next()));
            let rays: [Ray; 8] = std::array::from_fn(|l| {
                camera_ray(&scene, bx + l as u32 % 4, by + l as u32 / 4, sx, sy)
            });
            let active = if rng.next() < 0.25 {
                (rng.next() * 255.0) as u8 | 1
            } else {
                0xff
            };
            let singles = check_packet(&scene, &rays, active, &format!("pixels ({bx}, {by})"));
            let objects: Vec<_> = singles.iter().map(|h| h.map(|h| h.object)).collect();
            hit += singles.iter().filter(|h| h.is_some()).count();
            missed += (0..8)
                .filter(|&l| active & (1 << l) != 0 && singles[l].is_none())
                .count();
            parted += usize::from(objects.iter().any(|o| *o != objects[0]));
        }
    }
    // Hits, misses and packets whose lanes part ways all occur often.
    assert!(hit > 120 * 68 / 3, "{hit} hits");
    assert!(missed > 120 * 68 / 20, "{missed} misses");
    assert!(parted > 100, "{parted} packets part ways");
}

#[test]
fn packets_grazing_silhouettes_hit_what_single_rays_hit() {
    let scene = many_instances("Cast");
    let origin = scene.camera.origin();
    let mut grazing = 0;
    // Neighbouring pixels whose rays hit different things (an instance and the sky, or two
    // instances) have a silhouette between them: bisect to it, then trace 8 rays spread a few
    // ulps of direction around it.
    for y in (0..68).step_by(2) {
        for x in 0..119 {
            let (a, b) = (
                camera_ray(&scene, x, y, 0.5, 0.5),
                camera_ray(&scene, x + 1, y, 0.5, 0.5),
            );
            let key = |dir: Vec3| {
                let ray = Ray { dir, ..a };
                trace::intersect(&scene, &ray).map(|h| h.object)
            };
            let (mut lo, mut hi) = (a.dir, b.dir);
            let far = key(hi);
            if key(lo) == far {
                continue;
            }
            for _ in 0..30 {
                let mid = (lo + hi) * 0.5;
                if key(mid) == far {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let step = (b.dir - a.dir) * 1e-7;
            let rays: [Ray; 8] = std::array::from_fn(|l| Ray {
                origin,
                dir: lo + step * (l as f32 - 3.5),
                t_min: 0.0,
                t_max: f32::INFINITY,
            });
            let singles = check_packet(&scene, &rays, 0xff, &format!("silhouette at ({x}, {y})"));
            let objects: Vec<_> = singles.iter().map(|h| h.map(|h| h.object)).collect();
            grazing += usize::from(objects.iter().any(|o| *o != objects[0]));
        }
    }
    assert!(grazing > 50, "{grazing} packets straddle a silhouette");
}

#[test]
fn incoherent_packets_among_many_mesh_instances_hit_what_single_rays_hit() {
    let scene = many_instances("Cast");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut hit = 0;
    for round in 0..400 {
        // From points among the instances, in all directions (no shared frustum), or from one
        // point in a narrow cone (a coherent secondary packet).
        let shared = Vec3::new(
            rng.range(-3.0, 6.0),
            rng.range(-0.5, 2.0),
            rng.range(-2.0, 6.0),
        );
        let axis = rng.vec(1.0);
        let rays: [Ray; 8] = std::array::from_fn(|_| {
            let (origin, dir) = if round % 2 == 0 {
                (
                    Vec3::new(
                        rng.range(-3.0, 6.0),
                        rng.range(-0.5, 2.0),
                        rng.range(-2.0, 6.0),
                    ),
                    rng.vec(1.0),
                )
            } else {
                (shared, axis + rng.vec(0.02))
            };
            Ray {
                origin,
                dir,
                t_min: 1e-4,
                t_max: f32::INFINITY,
            }
        });
        let singles = check_packet(&scene, &rays, 0xff, &format!("round {round}"));
        hit += singles.iter().filter(|h| h.is_some()).count();
    }
    assert!(
        hit > 400 * 8 / 4 && hit < 400 * 8,
        "{hit} of {} rays hit",
        400 * 8
    );
}

#[test]
fn traced_many_instance_images_are_bit_identical_with_and_without_packets() {
    let scene = many_instances("Trace");
    let spec = FilmSpec::all_terms();
    let render = |threads, packets| {
        let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
        let stats = Renderer::new(RenderOptions { threads, packets })
            .render_into(&scene, &spec, &mut film, None);
        (common::film_bits(&film), stats.rays)
    };
    let (reference, rays) = render(1, false);
    assert!(rays.shadow > 0 && rays.secondary > 0, "{rays:?}");
    for (threads, packets) in [(1, true), (2, true), (2, false)] {
        let (film, counts) = render(threads, packets);
        assert!(
            film == reference,
            "{threads} threads, packets {packets}: the buffers differ"
        );
        assert_eq!(
            (counts.primary, counts.shadow, counts.secondary),
            (rays.primary, rays.shadow, rays.secondary)
        );
        if packets {
            assert!(counts.secondary_in_packets > 0, "{counts:?}");
        }
    }
}

#[test]
fn shadow_packets_from_a_light_block_the_lanes_single_rays_do() {
    let scene = gallery_like();
    assert!(scene.first_plane > 16, "many objects");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let lights = [Vec3::new(-6.0, 9.0, -6.0), Vec3::new(0.0, 12.0, 4.0)];
    let (mut blocked_lanes, mut lanes) = (0, 0);
    for round in 0..400 {
        let origin = lights[round % 2];
        let active = (rng.next() * 255.0) as u8 | 1;
        let mut packet = RayPacket {
            origin: [[origin.x; 8], [origin.y; 8], [origin.z; 8]],
            dir: [[0.0; 8]; 3],
            t_min: [1e-4; 8],
            t_max: [1.0; 8],
            active,
        };
        let mut rays = [None; 8];
        for (l, slot) in rays.iter_mut().enumerate() {
            // Points on the floor and among the objects.
            let end = Vec3::new(
                rng.range(-5.0, 5.0),
                rng.range(0.0, 1.5),
                rng.range(-2.0, 11.0),
            );
            let ray = Ray {
                origin,
                dir: end - origin,
                t_min: 1e-4,
                t_max: 1.0,
            };
            trace::set_lane(&mut packet, l, &ray);
            *slot = Some(ray);
        }
        let mask = trace::occluded_packet(&scene, &packet);
        for (l, ray) in rays.iter().enumerate() {
            let Some(ray) = ray else { continue };
            if active & (1 << l) == 0 {
                assert_eq!(mask & (1 << l), 0, "inactive lanes are never blocked");
                continue;
            }
            lanes += 1;
            let single = trace::occluded(&scene, ray);
            blocked_lanes += usize::from(single);
            assert_eq!(mask & (1 << l) != 0, single, "round {round} lane {l}");
        }
    }
    // Both answers occur often enough for the comparison to mean something.
    assert!(
        blocked_lanes > lanes / 20 && blocked_lanes < lanes * 19 / 20,
        "{blocked_lanes} of {lanes}"
    );
}

#[test]
fn camera_packets_hit_what_single_rays_hit_among_many_objects() {
    let scene = gallery_like();
    let origin = scene.camera.origin();
    let mut hits = [None; 8];
    let mut found = 0;
    for by in (0..54).step_by(2) {
        for bx in (0..96).step_by(4) {
            let mut packet = RayPacket {
                origin: [[origin.x; 8], [origin.y; 8], [origin.z; 8]],
                dir: [[0.0; 8]; 3],
                t_min: [0.0; 8],
                t_max: [f32::INFINITY; 8],
                active: 0xff,
            };
            let mut rays = Vec::new();
            for l in 0..8u32 {
                let ray = Ray {
                    origin,
                    dir: scene.camera.direction(bx + l % 4, by + l / 4, 0.5, 0.5),
                    t_min: 0.0,
                    t_max: f32::INFINITY,
                };
                trace::set_lane(&mut packet, l as usize, &ray);
                rays.push(ray);
            }
            trace::intersect_packet(&scene, &packet, &mut hits);
            for (l, ray) in rays.iter().enumerate() {
                assert_eq!(hits[l], trace::intersect(&scene, ray), "pixel ({bx}+{l})");
                found += usize::from(hits[l].is_some());
            }
        }
    }
    assert!(found > 96 * 54 / 2, "most rays hit something: {found}");
}

#[test]
fn traced_images_are_identical_with_and_without_packets_at_any_thread_count() {
    let scene = gallery_like();
    let spec = FilmSpec::all_terms();
    let render = |threads, packets| {
        let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
        let stats = Renderer::new(RenderOptions { threads, packets })
            .render_into(&scene, &spec, &mut film, None);
        (film, stats.rays)
    };
    let (reference, rays) = render(1, false);
    assert!(rays.shadow > 0 && rays.secondary > 0, "{rays:?}");
    assert!(!common::film_bits(&reference).is_empty());
    for (threads, packets) in [(1, true), (2, true), (3, false)] {
        let (film, counts) = render(threads, packets);
        assert!(
            common::film_bits(&film) == common::film_bits(&reference),
            "{threads} threads, packets {packets}: the buffers differ"
        );
        assert_eq!(
            (counts.primary, counts.shadow, counts.secondary),
            (rays.primary, rays.shadow, rays.secondary)
        );
    }
}
