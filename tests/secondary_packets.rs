//! Reflected and refracted rays traced in packets give the bits of one ray at a time: every
//! term slot, the reflected/refracted split and the AOVs are compared bit for bit, and the ray
//! counts, on mirror and glass scenes at several depths (total internal reflection in a glass
//! block, mirrors facing each other, rays leaving the scene) and on every scene in `scenes/`
//! forced into ray tracing.

mod common;

use feny::film::{Film, FilmSpec};
use feny::flat::FlatScene;
use feny::render::{RenderOptions, Renderer};
use feny::scene::Mode;
use feny::shade::RayCounts;

/// Mirrors and glass: a mirror ball, a glass ball, a glass block of high index (total
/// internal reflection inside it), two mirror walls facing each other (paths that use the
/// whole depth), a floor, and open sky above (reflected rays that leave the scene).
fn mirrors_and_glass(max_depth: u32, samples: u32) -> FlatScene {
    common::flat_from_str(&format!(
        r#"(
    settings: (width: 72, height: 40, samples: {samples}, mode: Trace, max_depth: {max_depth},
        background: (0.2, 0.3, 0.5)),
    ambient: (0.05, 0.05, 0.06),
    entities: [
        [Camera(eye: (0.4, 2.2, 7.5), target: (0, 0.9, 0), fov: 55)],
        [Plane(normal: (0, 1, 0), offset: 0), Material(diffuse: (0.6, 0.58, 0.5), specular: (0.2, 0.2, 0.2), shininess: 10)],
        [Sphere(radius: 1), Transform(translation: (-1.4, 1, 0)), Material(diffuse: (0.03, 0.03, 0.03), specular: (0.8, 0.8, 0.8), shininess: 200, reflectivity: (0.9, 0.85, 0.8))],
        [Sphere(radius: 0.8), Transform(translation: (1.3, 0.8, 0.9)), Material(diffuse: (0.02, 0.02, 0.02), specular: (0.9, 0.9, 0.9), shininess: 300, reflectivity: (0.1, 0.1, 0.1), transparency: (0.9, 0.92, 0.95), ior: 1.5)],
        [Cuboid(size: (1.1, 1.1, 1.1)), Transform(translation: (0.1, 0.75, 2.4), rotation: (35, 40, 10)), Material(diffuse: (0.02, 0.02, 0.02), reflectivity: (0.05, 0.05, 0.05), transparency: (0.85, 0.9, 0.8), ior: 2.4)],
        [Cuboid(size: (0.2, 3, 9)), Transform(translation: (-3.6, 1.5, 0)), Material(diffuse: (0.1, 0.1, 0.1), reflectivity: (0.8, 0.8, 0.8))],
        [Cuboid(size: (0.2, 3, 9)), Transform(translation: (3.6, 1.5, 0)), Material(diffuse: (0.1, 0.1, 0.1), reflectivity: (0.7, 0.75, 0.8))],
        [Sphere(radius: 0.45), Transform(translation: (0.3, 0.45, -1.5)), Material(diffuse: (0.8, 0.2, 0.1), specular: (0.5, 0.5, 0.5), shininess: 40)],
        [PointLight(position: (-3, 5, 4), attenuation: (1, 0.01, 0.005))],
        [SpotLight(position: (2.5, 6, 3), axis: (-0.25, -1, -0.45), half_angle: 28, exponent: 5)],
        [DirectionalLight(direction: (0.6, -1.5, -0.8), diffuse: (0.2, 0.2, 0.3))],
    ],
)"#
    ))
}

/// Renders `scene` with every buffer kept.
fn render(scene: &FlatScene, threads: usize, packets: bool) -> (Film, RayCounts) {
    let spec = FilmSpec::all_terms();
    let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
    let stats = Renderer::new(RenderOptions { threads, packets })
        .render_into(scene, &spec, &mut film, None);
    (film, stats.rays)
}

/// The first buffer element whose bits differ, as `(buffer, index)`.
fn first_difference(a: &Film, b: &Film) -> Option<(&'static str, usize)> {
    let vec3 = |x: &[glam::Vec3], y: &[glam::Vec3]| -> Option<usize> {
        if x.len() != y.len() {
            return Some(usize::MAX);
        }
        let bits = |v: &glam::Vec3| v.to_array().map(f32::to_bits);
        x.iter().zip(y).position(|(p, q)| bits(p) != bits(q))
    };
    let depth = (a.depth.len() != b.depth.len())
        .then_some(usize::MAX)
        .or_else(|| (a.depth.iter().zip(&b.depth)).position(|(p, q)| p.to_bits() != q.to_bits()));
    let object = (a.object != b.object).then_some(0);
    [
        ("terms", vec3(&a.terms, &b.terms)),
        ("reflected", vec3(&a.reflected, &b.reflected)),
        ("refracted", vec3(&a.refracted, &b.refracted)),
        ("normal", vec3(&a.normal, &b.normal)),
        ("albedo", vec3(&a.albedo, &b.albedo)),
        ("depth", depth),
        ("object", object),
    ]
    .into_iter()
    .find_map(|(name, at)| at.map(|i| (name, i)))
}

/// Renders with secondary packets (1 and 2 threads) and one ray at a time (1 thread) and
/// asserts the same bits and counts; returns the counts of the packet render.
fn assert_packets_change_nothing(scene: &FlatScene, what: &str) -> RayCounts {
    let (reference, single) = render(scene, 1, false);
    assert_eq!(single.secondary_in_packets, 0, "{what}: no packets asked");
    let mut packed = RayCounts::default();
    for threads in [1, 2] {
        let (film, counts) = render(scene, threads, true);
        assert_eq!(
            first_difference(&film, &reference),
            None,
            "{what}, {threads} threads: packets change the buffers"
        );
        assert_eq!(
            (counts.primary, counts.shadow, counts.secondary),
            (single.primary, single.shadow, single.secondary),
            "{what}, {threads} threads: ray counts"
        );
        packed = counts;
    }
    packed
}

#[test]
fn mirrors_and_glass_give_the_same_bits_with_secondary_packets_at_every_depth() {
    for (max_depth, samples) in [(1, 1), (2, 1), (5, 2), (12, 1)] {
        let scene = mirrors_and_glass(max_depth, samples);
        let what = format!("depth {max_depth}, {samples} spp");
        let counts = assert_packets_change_nothing(&scene, &what);
        // The mirrors and the glass cover much of the image, so most secondary rays are
        // traced in packets; the rest (edges, scattered lanes) one at a time.
        assert!(
            counts.secondary_in_packets * 2 > counts.secondary,
            "{what}: {counts:?}"
        );
        assert!(
            counts.secondary_in_packets < counts.secondary,
            "{what}: some lanes fall back to single rays: {counts:?}"
        );
    }
}

#[test]
fn reflected_rays_that_leave_the_scene_bring_the_background_through_packets() {
    let scene = mirrors_and_glass(3, 1);
    let (film, counts) = render(&scene, 1, true);
    assert!(counts.secondary_in_packets > 0, "{counts:?}");
    // Pixels whose camera ray hit something but which still see the background: it came
    // through a mirror or glass, and is then in the reflected or refracted split too.
    let background = film.slot(feny::slots::BACKGROUND);
    let through = (0..film.pixels())
        .filter(|&p| film.depth[p].is_finite() && background[p] != glam::Vec3::ZERO)
        .collect::<Vec<_>>();
    assert!(through.len() > 100, "{} pixels", through.len());
    for &p in &through {
        assert!(
            film.reflected[p] != glam::Vec3::ZERO || film.refracted[p] != glam::Vec3::ZERO,
            "pixel {p}"
        );
    }
}

#[test]
fn every_scene_in_scenes_traced_gives_the_same_bits_with_secondary_packets() {
    let mut traced = 0;
    for path in common::scene_files() {
        let scene = common::load_file(&path);
        let mut settings = scene.settings;
        settings.width = 64;
        settings.height = 36;
        settings.samples = settings.samples.min(2);
        settings.mode = Mode::Trace;
        let flat = common::flatten(&scene, settings);
        let counts = assert_packets_change_nothing(&flat, &path.display().to_string());
        traced += u64::from(counts.secondary_in_packets > 0);
    }
    assert!(traced >= 2, "{traced} scenes traced secondary packets");
}
