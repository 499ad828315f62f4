//! Packets give the answers of single rays: shadow packets from a light (any hit) and camera
//! packets (closest hit), on the gallery-like scene of many objects (the top level traversed as
//! a packet, the spheres, boxes and planes tested 8 lanes at a time), and the images with and
//! without packets are byte-identical in ray tracing.

mod common;
mod rng;

use feny::accel::{Ray, RayPacket};
use feny::film::{Film, FilmSpec};
use feny::flat::FlatScene;
use feny::render::{RenderOptions, Renderer};
use feny::trace;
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
    for (threads, packets) in [(1, true), (2, true), (3, false)] {
        let (film, counts) = render(threads, packets);
        assert!(
            film == reference,
            "{threads} threads, packets {packets}: the buffers differ"
        );
        assert_eq!(
            (counts.primary, counts.shadow, counts.secondary),
            (rays.primary, rays.shadow, rays.secondary)
        );
    }
}
