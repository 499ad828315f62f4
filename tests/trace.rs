//! Ray-tracing mode, per pixel, against values computed by hand from `spec/lighting.md`:
//! shadows keep only the ambient part, no acne and no leaking at contact points, mirror
//! reflection, Snell refraction, total internal reflection, `max_depth`, background on escape.

mod common;

use feny::accel::Ray;
use feny::flat::FlatScene;
use feny::shade::{self, FirstHit, PathSplit, RayCounts};
use feny::slots::{self, LightTerm};
use glam::{DVec3, Vec3};

fn flat_scene(source: &str) -> FlatScene {
    common::flat_from_str(source)
}

/// The term slots (and path split) of one camera ray from `origin` along `dir`.
struct Shaded {
    slots: Vec<Vec3>,
    split: PathSplit,
    first: FirstHit,
    counts: RayCounts,
}

impl Shaded {
    fn light(&self, l: usize, t: LightTerm) -> Vec3 {
        self.slots[slots::light_slot(l, t)]
    }
    fn total(&self) -> Vec3 {
        self.slots.iter().copied().sum()
    }
}

fn shade_ray(scene: &FlatScene, origin: Vec3, dir: Vec3) -> Shaded {
    let ray = Ray {
        origin,
        dir,
        t_min: 0.0,
        t_max: f32::INFINITY,
    };
    let hit = feny::trace::intersect(scene, &ray);
    let mut slots = vec![Vec3::ZERO; scene.term_slots()];
    let mut split = PathSplit::default();
    let mut counts = RayCounts::default();
    let first = shade::shade_sample(scene, &ray, hit, &mut slots, &mut split, &mut counts);
    Shaded {
        slots,
        split,
        first,
        counts,
    }
}

fn assert_close(a: Vec3, b: Vec3, tolerance: f32, what: &str) {
    assert!(
        (a - b).abs().max_element() <= tolerance * (1.0 + b.abs().max_element()),
        "{what}: {a} != {b}"
    );
}

/// `f_att = min(1 / (c0 + c1·d + c2·d²), 1)`.
fn f_att(c: Vec3, d: f32) -> f32 {
    (1.0 / (c.x + c.y * d + c.z * d * d)).min(1.0)
}

// A unit sphere resting on the floor at the origin, a point light up and to the side.
const CONTACT: &str = r#"(
    settings: (mode: Trace, width: 64, height: 48),
    ambient: (0.1, 0.1, 0.1),
    entities: [
        [Camera(eye: (0, 3, 9), target: (0, 0.5, 0), fov: 50)],
        [Plane(normal: (0, 1, 0), offset: 0), Material(ambient: (0.2, 0.3, 0.4), diffuse: (0.8, 0.6, 0.4), specular: (0.3, 0.3, 0.3), shininess: 10)],
        [Sphere(radius: 1), Transform(translation: (0, 1, 0)), Material(diffuse: (0.7, 0.2, 0.2), specular: (0.5, 0.5, 0.5), shininess: 20)],
        [Name("lamp"), PointLight(position: (3, 5, 1), ambient: (0.3, 0.2, 0.1), diffuse: (1, 0.9, 0.8), specular: (1, 1, 1), attenuation: (1, 0.05, 0.01))],
    ],
)"#;

#[test]
fn shadowed_floor_point_gets_exactly_its_ambient_terms() {
    let scene = flat_scene(CONTACT);
    // A floor point straight behind the sphere as seen from the light: (−1.5, 0, −0.5).
    let light = Vec3::new(3.0, 5.0, 1.0);
    let p = Vec3::new(-1.5, 0.0, -0.5);
    let eye = Vec3::new(-1.5, 4.0, 3.0);
    let s = shade_ray(&scene, eye, p - eye);
    assert!((s.first.depth - (p - eye).length()).abs() < 1e-4);
    let k_a = Vec3::new(0.2, 0.3, 0.4);
    let d = (light - p).length();
    let expected_ambient = f_att(Vec3::new(1.0, 0.05, 0.01), d) * k_a * Vec3::new(0.3, 0.2, 0.1);
    assert_close(
        s.light(0, LightTerm::Ambient),
        expected_ambient,
        1e-6,
        "light ambient",
    );
    assert_eq!(s.light(0, LightTerm::Diffuse), Vec3::ZERO);
    assert_eq!(s.light(0, LightTerm::Specular), Vec3::ZERO);
    assert_close(
        s.slots[slots::GLOBAL_AMBIENT],
        k_a * 0.1,
        1e-7,
        "global ambient",
    );
    assert_close(
        s.total(),
        expected_ambient + k_a * 0.1,
        1e-6,
        "whole pixel = the ambient terms",
    );
    assert_eq!(s.counts.shadow, 1);

    // The same point in ray-casting mode is lit: n·L > 0, no shadow rays.
    let cast = flat_scene(&CONTACT.replace("mode: Trace", "mode: Cast"));
    let c = shade_ray(&cast, eye, p - eye);
    let n_dot_l = (light - p).normalize().y;
    let expected_diffuse = f_att(Vec3::new(1.0, 0.05, 0.01), d)
        * n_dot_l
        * Vec3::new(0.8, 0.6, 0.4)
        * Vec3::new(1.0, 0.9, 0.8);
    assert_close(
        c.light(0, LightTerm::Diffuse),
        expected_diffuse,
        1e-5,
        "cast-mode diffuse",
    );
    assert_eq!(c.counts.shadow, 0);
}

/// Whether the segment from `p` to `light` passes through the unit sphere at (0, 1, 0), and
/// by how much (f64 ground truth): the segment's closest approach minus the radius.
fn clearance(p: DVec3, light: DVec3) -> f64 {
    let c = DVec3::new(0.0, 1.0, 0.0);
    let d = light - p;
    let t = ((c - p).dot(d) / d.dot(d)).clamp(0.0, 1.0);
    (p + t * d - c).length() - 1.0
}

#[test]
fn no_acne_and_no_leaking_at_the_contact_point() {
    let scene = flat_scene(CONTACT);
    let cast = flat_scene(&CONTACT.replace("mode: Trace", "mode: Cast"));
    let light = DVec3::new(3.0, 5.0, 1.0);
    let mut lit = 0;
    let mut shadowed = 0;
    // Floor points on a polar grid around the contact point, from 1e-4 to 6 units away, seen
    // from a grazing and a steep eye: each must be lit exactly as in ray casting when the
    // segment to the light clears the sphere, and get no diffuse/specular when it is blocked.
    for eye in [Vec3::new(0.3, 0.25, 8.0), Vec3::new(0.5, 6.0, 2.0)] {
        for ring in 0..40 {
            let r = 1e-4 * 10f64.powf(f64::from(ring) / 39.0 * 4.8);
            for k in 0..24 {
                let a = f64::from(k) * std::f64::consts::TAU / 24.0;
                let p = DVec3::new(r * a.cos(), 0.0, r * a.sin());
                let pf = p.as_vec3();
                // Scaled so the hit is at an inexact t and its coordinates carry rounding error.
                let dir = (pf - eye) * 0.731_6;
                let hit = feny::trace::intersect(
                    &scene,
                    &Ray {
                        origin: eye,
                        dir,
                        t_min: 0.0,
                        t_max: f32::INFINITY,
                    },
                );
                // Only where the eye sees the floor point itself (not the sphere in front).
                if hit.map(|h| scene.objects[h.object as usize].id) != Some(1) {
                    continue;
                }
                let margin = clearance(p, light);
                let t = shade_ray(&scene, eye, dir);
                if margin > 1e-3 {
                    let c = shade_ray(&cast, eye, dir);
                    assert_eq!(
                        t.slots, c.slots,
                        "acne at floor point {p} (clearance {margin})"
                    );
                    lit += 1;
                } else if margin < -1e-3 {
                    assert_eq!(t.light(0, LightTerm::Diffuse), Vec3::ZERO, "leak at {p}");
                    assert_eq!(t.light(0, LightTerm::Specular), Vec3::ZERO, "leak at {p}");
                    assert!(t.light(0, LightTerm::Ambient).min_element() > 0.0);
                    shadowed += 1;
                }
            }
        }
    }
    assert!(
        lit > 200 && shadowed > 200,
        "lit {lit}, shadowed {shadowed}"
    );
}

#[test]
fn lit_side_of_the_sphere_has_no_self_shadowing() {
    let scene = flat_scene(CONTACT);
    let cast = flat_scene(&CONTACT.replace("mode: Trace", "mode: Cast"));
    let light = Vec3::new(3.0, 5.0, 1.0);
    let centre = Vec3::new(0.0, 1.0, 0.0);
    let eye = Vec3::new(4.0, 3.0, 6.0);
    let mut checked = 0;
    for i in 0..60 {
        for j in 0..60 {
            // Sphere points seen from the eye, lit (n·L > 0.02).
            let theta = std::f32::consts::PI * (i as f32 + 0.5) / 60.0;
            let phi = std::f32::consts::TAU * (j as f32 + 0.5) / 60.0;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            let p = centre + n;
            if n.dot((eye - p).normalize()) < 0.05 || n.dot((light - p).normalize()) < 0.02 {
                continue;
            }
            let t = shade_ray(&scene, eye, (p - eye) * 0.731_6);
            let c = shade_ray(&cast, eye, (p - eye) * 0.731_6);
            assert_eq!(t.slots, c.slots, "self-shadowing at {p}");
            checked += 1;
        }
    }
    assert!(checked > 500, "{checked}");
}

#[test]
fn acne_free_far_from_the_origin_on_a_tilted_floor() {
    // The contact scene tilted 17° about z and moved 5000 units away, so no coordinate is
    // exact and the offsets must scale with the hit's error bound.
    let rotation = glam::Quat::from_rotation_z(17f32.to_radians());
    let shift = Vec3::new(5000.0, 37.3, -5000.0);
    let place = |local: Vec3| shift + rotation * local;
    let tuple = |v: Vec3| format!("({}, {}, {})", v.x, v.y, v.z);
    let far = CONTACT
        .replace(
            "offset: 0)",
            &format!(
                "offset: 0), Transform(translation: {}, rotation: (0, 0, 17))",
                tuple(shift)
            ),
        )
        .replace(
            "translation: (0, 1, 0)",
            &format!("translation: {}", tuple(place(Vec3::Y))),
        )
        .replace(
            "position: (3, 5, 1)",
            &format!("position: {}", tuple(place(Vec3::new(3.0, 5.0, 1.0)))),
        );
    let scene = flat_scene(&far);
    let cast = flat_scene(&far.replace("mode: Trace", "mode: Cast"));
    let eye = place(Vec3::new(0.5, 2.0, 9.0));
    let light = DVec3::new(3.0, 5.0, 1.0);
    let mut lit = 0;
    for x in -20..=20 {
        for z in -20..=20 {
            let local = DVec3::new(f64::from(x) * 0.25, 0.0, f64::from(z) * 0.25);
            if clearance(local, light) < 0.05 {
                continue;
            }
            let p = place(local.as_vec3());
            let t = shade_ray(&scene, eye, (p - eye) * 0.731_6);
            if t.first.object != 1 {
                continue;
            }
            let c = shade_ray(&cast, eye, (p - eye) * 0.731_6);
            assert!(
                t.light(0, LightTerm::Diffuse).min_element() > 0.0,
                "acne at {p}"
            );
            assert_eq!(t.slots, c.slots, "acne at {p}");
            lit += 1;
        }
    }
    assert!(lit > 800, "{lit}");
}

// A black mirror (the plane z = −2) facing a lit red sphere, the eye off to the side.
const MIRROR: &str = r#"(
    settings: (mode: Trace, background: (0.1, 0.2, 0.3)),
    ambient: (0.05, 0.05, 0.05),
    entities: [
        [Camera(eye: (3, 0.5, 6), target: (0, 0, -2))],
        [Plane(normal: (0, 0, 1), offset: -2), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), reflectivity: (0.9, 0.6, 0.3))],
        [Sphere(radius: 1), Transform(translation: (-1, 0, 0)), Material(ambient: (0.3, 0.1, 0.1), diffuse: (0.8, 0.2, 0.1), specular: (0.6, 0.6, 0.6), shininess: 12)],
        [Name("key"), PointLight(position: (0.5, 2, -1.5), ambient: (0.2, 0.2, 0.2), specular: (0.7, 0.8, 0.9), attenuation: (1, 0.02, 0.01))],
        [Name("sun"), DirectionalLight(direction: (-0.3, -1, -0.5), diffuse: (0.3, 0.3, 0.4))],
    ],
)"#;

#[test]
fn mirror_pixel_is_reflectivity_times_the_directly_seen_colour() {
    let scene = flat_scene(MIRROR);
    let k_r = Vec3::new(0.9, 0.6, 0.3);
    // Without the mirror, in ray casting (no shadows here: nothing stands between the sphere's
    // lit side and the lights), seen from the eye mirrored in z = −2.
    let direct = flat_scene(
        &MIRROR
            .replace("[Plane(normal: (0, 0, 1), offset: -2), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), reflectivity: (0.9, 0.6, 0.3))],", "")
            .replace("mode: Trace", "mode: Cast"),
    );
    let eye = Vec3::new(3.0, 0.5, 6.0);
    let mirrored_eye = Vec3::new(eye.x, eye.y, -4.0 - eye.z);
    let mut checked = 0;
    let mut lit = 0;
    for i in -8..=8 {
        for j in -8..=8 {
            // The mirror point P; the mirrored eye's ray through P meets the sphere at Q.
            let p = Vec3::new(i as f32 * 0.1, j as f32 * 0.1, -2.0);
            let seen = shade_ray(&direct, mirrored_eye, p - mirrored_eye);
            // Away from the silhouette, where Q moves fast with the ray's last bits.
            let d = (p - mirrored_eye).normalize();
            if seen.first.object != 1 || seen.first.normal.dot(-d) < 0.3 {
                continue;
            }
            // And away from the key light's terminator, where n·L is small and so relatively
            // sensitive to the last bits of Q.
            let q = mirrored_eye + seen.first.depth * d;
            let n_dot_l = seen
                .first
                .normal
                .dot((Vec3::new(0.5, 2.0, -1.5) - q).normalize());
            if n_dot_l.abs() < 0.15 {
                continue;
            }
            let traced = shade_ray(&scene, eye, p - eye);
            assert_eq!(traced.first.object, 1, "the eye sees the mirror at {p}");
            // Every slot: reflected slot = k_r · directly computed slot (the mirror is black).
            // Tolerance 1e-3 relative: the reflected ray starts off the mirror by the hit's
            // error bound (~1e-4 units here), which moves Q by about as much.
            for s in 0..scene.term_slots() {
                assert_close(
                    traced.slots[s],
                    k_r * seen.slots[s],
                    1e-3,
                    &format!("slot {s} at {p}"),
                );
            }
            assert_close(
                traced.split.reflected,
                k_r * seen.total(),
                1e-3,
                "split.reflected",
            );
            assert_eq!(traced.split.refracted, Vec3::ZERO);
            if traced.light(0, LightTerm::Diffuse).x > 0.05 {
                lit += 1;
            }
            checked += 1;
        }
    }
    assert!(checked > 40 && lit > 20, "checked {checked}, lit {lit}");

    // A mirror ray that escapes returns k_r · background, in the background slot.
    let escaped = shade_ray(&scene, eye, Vec3::new(2.5, 2.0, -2.0) - eye);
    assert_eq!(escaped.first.object, 1);
    assert_close(
        escaped.slots[slots::BACKGROUND],
        k_r * Vec3::new(0.1, 0.2, 0.3),
        1e-7,
        "escaped reflection",
    );
    assert_close(
        escaped.total(),
        k_r * Vec3::new(0.1, 0.2, 0.3),
        1e-7,
        "total",
    );

    // Ray casting ignores reflectivity: the black mirror stays black.
    let cast = flat_scene(&MIRROR.replace("mode: Trace", "mode: Cast"));
    let c = shade_ray(&cast, eye, Vec3::new(0.1, 0.2, -2.0) - eye);
    assert_eq!(c.total(), Vec3::ZERO);
    assert_eq!(c.counts.secondary, 0);
}

// A glass slab 1 unit thick (z in [−1, 0]), an emissive target where Snell's law says a
// 45° ray comes out, nothing else lit.
fn slab_scene(ior: f32, target: Vec3) -> String {
    format!(
        r#"(
    settings: (mode: Trace, background: (0, 0, 0)),
    ambient: (0, 0, 0),
    entities: [
        [Camera(eye: (0, 0, 5), target: (0, 0, 0))],
        [Cuboid(size: (40, 40, 1)), Transform(translation: (0, 0, -0.5)), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), transparency: (0.9, 0.8, 0.7), ior: {ior})],
        [Sphere(radius: 0.05), Transform(translation: ({}, {}, {})), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), emission: (0.3, 0.6, 0.9))],
    ],
)"#,
        target.x, target.y, target.z
    )
}

#[test]
fn glass_slab_refracts_by_snells_law() {
    // Incidence 45° in the xz plane at the slab's front face (0, 0, 0).
    let dir = Vec3::new(1.0, 0.0, -1.0).normalize();
    let ior = 1.5f32;
    let sin_t = (45f32).to_radians().sin() / ior;
    let inside = Vec3::new(sin_t, 0.0, -(1.0 - sin_t * sin_t).sqrt());
    let exit = inside * (1.0 / -inside.z); // where the ray leaves the back face z = −1
    let target = exit + 2.0 * dir; // the exit ray is parallel to the incoming one
    let origin = -3.0 * dir;
    let k_t = Vec3::new(0.9, 0.8, 0.7);
    let s = shade_ray(&flat_scene(&slab_scene(ior, target)), origin, dir);
    // Two interfaces, each weighted by k_t, then the target's emission.
    let expected = k_t * k_t * Vec3::new(0.3, 0.6, 0.9);
    assert_close(
        s.slots[slots::EMISSION],
        expected,
        1e-6,
        "refracted emission",
    );
    assert_close(s.split.refracted, expected, 1e-6, "split.refracted");
    assert_eq!(s.split.reflected, Vec3::ZERO);
    assert_eq!(s.counts.secondary, 2);
    // Without bending (ior 1) the ray passes 0.33 units from the target and misses it.
    let straight = shade_ray(&flat_scene(&slab_scene(1.0, target)), origin, dir);
    assert_eq!(straight.total(), Vec3::ZERO);
    // A target on the unbent line is missed by the ior 1.5 ray.
    let unbent = shade_ray(&flat_scene(&slab_scene(ior, 5.0 * dir)), origin, dir);
    assert_eq!(unbent.total(), Vec3::ZERO);
}

#[test]
fn glass_sphere_passes_the_central_ray_straight_through() {
    let source = r#"(
        settings: (mode: Trace, background: (0, 0, 0)),
        ambient: (0, 0, 0),
        entities: [
            [Camera(eye: (0, 0, 5), target: (0, 0, 0))],
            [Sphere(radius: 1), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), transparency: (0.5, 0.5, 0.5), ior: 1.33)],
            [Plane(normal: (0, 0, 1), offset: -3), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), emission: (0.2, 0.4, 0.8))],
        ],
    )"#;
    let s = shade_ray(&flat_scene(source), Vec3::new(0.0, 0.0, 5.0), -Vec3::Z);
    assert_close(
        s.slots[slots::EMISSION],
        0.25 * Vec3::new(0.2, 0.4, 0.8),
        1e-6,
        "k_t² · emission",
    );
}

// A wide glass box around the origin, emissive so every hit adds k_e; max_depth 1.
const TIR: &str = r#"(
    settings: (mode: Trace, max_depth: 1, background: (0.5, 0.5, 0.5)),
    ambient: (0, 0, 0),
    entities: [
        [Camera(eye: (0, 0, 50), target: (0, 0, 0))],
        [Cuboid(size: (20, 2, 20)), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), emission: (0.1, 0.2, 0.3), reflectivity: (0.1, 0.1, 0.1), transparency: (0.7, 0.6, 0.5), ior: 1.5)],
    ],
)"#;

#[test]
fn total_internal_reflection_goes_into_the_reflection() {
    let scene = flat_scene(TIR);
    let e = Vec3::new(0.1, 0.2, 0.3);
    let (k_r, k_t) = (Vec3::splat(0.1), Vec3::new(0.7, 0.6, 0.5));
    // From inside, 60° from the top face's normal: beyond the critical angle asin(1/1.5) = 41.8°.
    let steep = Vec3::new(60f32.to_radians().sin(), 60f32.to_radians().cos(), 0.0);
    let s = shade_ray(&scene, Vec3::ZERO, steep);
    // Top face: k_e; the reflection (weight k_r + k_t) meets the bottom face: k_e again.
    assert_close(
        s.slots[slots::EMISSION],
        e + (k_r + k_t) * e,
        1e-6,
        "TIR emission",
    );
    assert_close(s.split.reflected, (k_r + k_t) * e, 1e-6, "TIR split");
    assert_eq!(s.split.refracted, Vec3::ZERO);
    assert_eq!(s.slots[slots::BACKGROUND], Vec3::ZERO);
    assert_eq!(s.counts.secondary, 1);

    // 30° from the normal: refraction leaves the box (background), reflection weight k_r.
    let shallow = Vec3::new(30f32.to_radians().sin(), 30f32.to_radians().cos(), 0.0);
    let s = shade_ray(&scene, Vec3::ZERO, shallow);
    assert_close(s.slots[slots::EMISSION], e + k_r * e, 1e-6, "emission");
    assert_close(
        s.slots[slots::BACKGROUND],
        k_t * 0.5,
        1e-6,
        "refracted background",
    );
    assert_close(s.split.refracted, k_t * 0.5, 1e-6, "split.refracted");
    assert_eq!(s.counts.secondary, 2);
}

#[test]
fn max_depth_limits_the_bounces_between_two_mirrors() {
    // Two emissive mirrors y = 0 and y = 1 facing each other: each bounce adds r^k · k_e.
    for depth in [0u32, 1, 3, 7] {
        let source = format!(
            r#"(
            settings: (mode: Trace, max_depth: {depth}),
            ambient: (0, 0, 0),
            entities: [
                [Camera(eye: (0, 0.5, 5), target: (0, 0, 0))],
                [Plane(normal: (0, 1, 0), offset: 0), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), emission: (0.1, 0.1, 0.1), reflectivity: (0.5, 0.5, 0.5))],
                [Plane(normal: (0, 1, 0), offset: 1), Material(ambient: (0, 0, 0), diffuse: (0, 0, 0), emission: (0.1, 0.1, 0.1), reflectivity: (0.5, 0.5, 0.5))],
            ],
        )"#
        );
        let s = shade_ray(
            &flat_scene(&source),
            Vec3::new(0.0, 0.5, 0.0),
            Vec3::new(1.0, -1.0, 0.3),
        );
        let expected: f32 = (0..=depth).map(|k| 0.1 * 0.5f32.powi(k as i32)).sum();
        assert_close(
            s.slots[slots::EMISSION],
            Vec3::splat(expected),
            1e-6,
            &format!("max_depth {depth}"),
        );
        assert_eq!(s.counts.secondary, u64::from(depth));
    }
}
