//! Animation: exact interpolation values, located errors for bad tracks, and frame sequences
//! rendered by the real binary: a frame equals the static scene with its values written in,
//! sequences are byte-identical across thread counts, shards partition the range and add up to
//! the unsharded run, and a killed run resumes to the same files.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{TempDir, feny, repo};
use feny::anim::{FrameRange, Interpolation, Track};
use glam::Vec3;

// ---------------------------------------------------------------------------------------------
// Interpolation, exact values.

fn scalar(mode: Interpolation, keys: &[(f32, f32)]) -> Track<f32> {
    Track::new(mode, keys).expect("valid keys")
}

#[test]
fn step_holds_the_earlier_key() {
    let t = scalar(Interpolation::Step, &[(0.0, 1.0), (1.0, 5.0), (2.0, 9.0)]);
    assert_eq!(t.sample(0.0), 1.0);
    assert_eq!(t.sample(0.999), 1.0);
    assert_eq!(t.sample(1.0), 5.0);
    assert_eq!(t.sample(1.5), 5.0);
    assert_eq!(t.sample(2.0), 9.0);
}

#[test]
fn linear_is_exact_at_keys_and_midpoints() {
    let t = scalar(Interpolation::Linear, &[(0.0, 2.0), (2.0, 4.0), (4.0, 0.0)]);
    assert_eq!(t.sample(0.0), 2.0);
    assert_eq!(t.sample(0.5), 2.5);
    assert_eq!(t.sample(1.0), 3.0);
    assert_eq!(t.sample(2.0), 4.0);
    assert_eq!(t.sample(3.0), 2.0);
    assert_eq!(t.sample(4.0), 0.0);
    let v = Track::new(
        Interpolation::Linear,
        &[(0.0, Vec3::ZERO), (1.0, Vec3::new(1.0, -2.0, 4.0))],
    )
    .expect("valid keys");
    assert_eq!(v.sample(0.25), Vec3::new(0.25, -0.5, 1.0));
}

#[test]
fn every_mode_clamps_before_the_first_and_after_the_last_key() {
    for mode in [
        Interpolation::Step,
        Interpolation::Linear,
        Interpolation::Smooth,
    ] {
        let t = scalar(mode, &[(1.0, 3.0), (2.0, 7.0)]);
        assert_eq!(t.sample(-5.0), 3.0, "{mode:?}");
        assert_eq!(t.sample(1.0), 3.0, "{mode:?}");
        assert_eq!(t.sample(2.0), 7.0, "{mode:?}");
        assert_eq!(t.sample(100.0), 7.0, "{mode:?}");
        assert_eq!(t.sample(f32::NAN), 3.0, "{mode:?}");
    }
    let one = scalar(Interpolation::Smooth, &[(1.0, 3.0)]);
    assert_eq!(one.sample(0.0), 3.0);
    assert_eq!(one.sample(9.0), 3.0);
}

#[test]
fn smooth_with_two_keys_is_smoothstep() {
    // 3s² − 2s³: ease in and out, zero slope at both keys.
    let t = scalar(Interpolation::Smooth, &[(0.0, 0.0), (1.0, 1.0)]);
    assert_eq!(t.sample(0.25), 0.156_25);
    assert_eq!(t.sample(0.5), 0.5);
    assert_eq!(t.sample(0.75), 0.843_75);
    // Scaled in time and value: keys (2, 10) and (6, 30); s = 0.25 at t = 3.
    let t = scalar(Interpolation::Smooth, &[(2.0, 10.0), (6.0, 30.0)]);
    assert_eq!(t.sample(3.0), 10.0 + 20.0 * 0.156_25);
}

#[test]
fn smooth_uses_catmull_rom_tangents_at_inner_keys() {
    // Keys 0 → 0, 1 → 1, 2 → 0: the inner tangent is (0 − 0) / 2 = 0, the end ones are 0,
    // so each half is a smoothstep; with 0 → 0, 1 → 1, 2 → 2 the inner tangent is 1.
    let hill = scalar(Interpolation::Smooth, &[(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)]);
    assert_eq!(hill.sample(0.5), 0.5);
    assert_eq!(hill.sample(1.0), 1.0);
    assert_eq!(hill.sample(1.5), 0.5);
    let ramp = scalar(Interpolation::Smooth, &[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]);
    // First segment: h01 = 0.5, h10 = 0.125, h11 = −0.125, m0 = 0, m1 = 1:
    // 0 + 1·0.5 + 0 + 1·(−0.125) = 0.375.
    assert_eq!(ramp.sample(0.5), 0.375);
    assert_eq!(ramp.sample(1.5), 1.625);
}

#[test]
fn slerp_takes_the_shortest_arc_between_orientations() {
    let t = Track::new(
        Interpolation::Slerp,
        &[(0.0, Vec3::ZERO), (1.0, Vec3::new(0.0, 90.0, 0.0))],
    )
    .expect("valid keys");
    let mid = t.sample_rotation(0.5);
    assert!(
        (mid - Vec3::new(0.0, 45.0, 0.0)).abs().max_element() < 1e-4,
        "{mid}"
    );
    let quarter = t.sample_rotation(0.25);
    assert!(
        (quarter - Vec3::new(0.0, 22.5, 0.0)).abs().max_element() < 1e-4,
        "{quarter}"
    );
    // Endpoints and clamping return the keys exactly.
    assert_eq!(t.sample_rotation(-1.0), Vec3::ZERO);
    assert_eq!(t.sample_rotation(1.0), Vec3::new(0.0, 90.0, 0.0));
    assert_eq!(t.sample_rotation(2.0), Vec3::new(0.0, 90.0, 0.0));
    // 0° → 270° about y is the same as 0° → −90°: slerp turns by −45° at the midpoint, while
    // Linear turns the angle by 135°.
    let short = Track::new(
        Interpolation::Slerp,
        &[(0.0, Vec3::ZERO), (1.0, Vec3::new(0.0, 270.0, 0.0))],
    )
    .expect("valid keys");
    let q = feny::anim::track::euler_to_quat(short.sample_rotation(0.5));
    let expected = feny::anim::track::euler_to_quat(Vec3::new(0.0, -45.0, 0.0));
    assert!(q.dot(expected).abs() > 1.0 - 1e-6, "{q} vs {expected}");
    let spin = Track::new(
        Interpolation::Linear,
        &[(0.0, Vec3::ZERO), (1.0, Vec3::new(0.0, 270.0, 0.0))],
    )
    .expect("valid keys");
    assert_eq!(spin.sample_rotation(0.5), Vec3::new(0.0, 135.0, 0.0));
}

#[test]
fn frame_ranges_parse_both_forms() {
    assert_eq!(
        FrameRange::parse("0..=119"),
        Ok(FrameRange { start: 0, end: 120 })
    );
    assert_eq!(
        FrameRange::parse("0..120"),
        Ok(FrameRange { start: 0, end: 120 })
    );
    assert_eq!(FrameRange::parse("7"), Ok(FrameRange { start: 7, end: 8 }));
    for bad in ["5..5", "9..=3", "a..3", "1..-2", "", "0...3"] {
        assert!(FrameRange::parse(bad).is_err(), "{bad} should be rejected");
    }
    assert_eq!(feny::anim::frame_time(12, 24.0), 0.5);
}

// ---------------------------------------------------------------------------------------------
// Located errors.

const BASE: &str = r#"(
    settings: (width: 8, height: 6),
    materials: { "red": (diffuse: (0.8, 0.1, 0.1)) },
    entities: [
        [Camera(eye: (0, 1, 5), target: (0, 0, 0))],
        [Sphere(radius: 1), Material("red"), ANIM],
        [PointLight(position: (1, 2, 3))],
    ],
)"#;

/// Checks an animated `BASE` and returns the error output; it must fail.
fn check_fails(name: &str, anim: &str) -> String {
    let dir = TempDir::new(name);
    let scene = dir.write("s.ron", &BASE.replace("ANIM", anim));
    let run = feny(&["check", &scene.to_string_lossy()]);
    assert!(!run.status.success(), "{name}: expected failure");
    run.stderr
}

/// `s.ron:LINE:COLUMN` of `needle` in `BASE` with `ANIM` replaced.
fn at(anim: &str, needle: &str) -> String {
    let src = BASE.replace("ANIM", anim);
    let offset = src.find(needle).expect("needle in the scene");
    common::location("s.ron", &src, offset)
}

#[test]
fn keys_out_of_order_point_at_the_time() {
    let anim = "Animation(translation: Linear([(0, (0, 0, 0)), (2, (1, 0, 0)), (1.5, (2, 0, 0))]))";
    let err = check_fails("order", anim);
    assert!(
        err.contains("keyframe at 1.5 s is not after the previous one at 2 s"),
        "{err}"
    );
    assert!(err.contains(&at(anim, "1.5")), "{err}");
}

#[test]
fn unknown_targets_suggest_the_nearest_name() {
    let anim = "Animation(translaton: Linear([(0, (0, 0, 0))]))";
    let err = check_fails("target", anim);
    assert!(err.contains("translaton"), "{err}");
    assert!(err.contains("did you mean `translation`?"), "{err}");
    assert!(err.contains(&at(anim, "translaton")), "{err}");
    let anim = "Animation(material: (difuse: Linear([(0, (0, 0, 0))])))";
    let err = check_fails("target2", anim);
    assert!(err.contains("did you mean `diffuse`?"), "{err}");
}

#[test]
fn mismatched_value_types_are_located() {
    // A number where the material's diffuse needs an RGB triple.
    let anim = "Animation(material: (diffuse: Linear([(0, 0.5)])))";
    let err = check_fails("type", anim);
    assert!(
        err.contains("Error: expected a vector `(x, y, z)`")
            && err.contains("the same value on every axis is `(0.5, 0.5, 0.5)`")
            && !err.contains("Vec3"),
        "{err}"
    );
    assert!(err.contains(&at(anim, "0.5")), "{err}");
    // A triple where the intensity is one number.
    let err = check_fails(
        "type2",
        "Animation(light: (intensity: Linear([(0, (1, 1, 1))])))",
    );
    assert!(err.contains("f32") || err.contains("number"), "{err}");
}

#[test]
fn out_of_range_values_and_slerp_misuse_are_located() {
    let anim = "Animation(material: (diffuse: Linear([(0, (0, 0, 0)), (1, (2, 0, 0))])))";
    let err = check_fails("range", anim);
    assert!(
        err.contains("`material.diffuse` of the animation of entity 2 must be a coefficient in [0, 1] (each component a fraction of the light reflected), found (2, 0, 0)"),
        "{err}"
    );
    assert!(err.contains(&at(anim, "(2, 0, 0)")), "{err}");
    let anim = "Animation(scale: Slerp([(0, (1, 1, 1))]))";
    let err = check_fails("slerp", anim);
    assert!(err.contains("Slerp interpolates rotations only"), "{err}");
    assert!(err.contains(&at(anim, "Slerp")), "{err}");
}

#[test]
fn tracks_of_missing_components_are_located() {
    let anim = "Animation(light: (intensity: Linear([(0, 1)])))";
    let err = check_fails("nolight", anim);
    assert!(
        err.contains("animates a light, but its entity has none"),
        "{err}"
    );
    assert!(err.contains(&at(anim, "light:")), "{err}");
    let anim = "Animation(camera: (fov: Linear([(0, 30)])))";
    let err = check_fails("nocamera", anim);
    assert!(err.contains("animates a camera"), "{err}");
}

#[test]
fn light_fields_must_exist_on_the_light_kind() {
    let dir = TempDir::new("lightkind");
    let src = BASE.replace("ANIM", "Name(\"ball\")").replace(
        "[PointLight(position: (1, 2, 3))]",
        "[PointLight(position: (1, 2, 3)), Animation(light: (intensity: Linear([(0, 1)]), axis: Linear([(0, (0, -1, 0))])))]",
    );
    let scene = dir.write("s.ron", &src);
    let run = feny(&["check", &scene.to_string_lossy()]);
    assert!(!run.status.success());
    assert!(
        run.stderr.contains("a PointLight has no `axis` to animate"),
        "{}",
        run.stderr
    );
    let offset = src.find("axis:").expect("axis");
    let line = src[..offset].matches('\n').count() + 1;
    assert!(
        run.stderr.contains(&format!("s.ron:{line}:")),
        "{}",
        run.stderr
    );
}

// ---------------------------------------------------------------------------------------------
// The animation system on the world.

#[test]
fn animating_a_named_material_leaves_its_other_users_alone() {
    let src = r#"(
        materials: { "red": (diffuse: (0.8, 0.1, 0.1)) },
        entities: [
            [Camera(eye: (0, 1, 5), target: (0, 0, 0))],
            [Name("a"), Sphere(radius: 1), Material("red"),
             Animation(material: (diffuse: Linear([(0, (0, 0, 0)), (2, (1, 1, 1))])))],
            [Name("b"), Sphere(radius: 1), Material("red")],
        ],
    )"#;
    let mut scene = feny::scene::load_str("m.ron".as_ref(), src.to_string()).expect("loads");
    feny::anim::animate_scene(&mut scene, 1.0);
    let mut diffuse = BTreeMap::new();
    for (entity, name) in scene
        .world
        .query::<(hecs::Entity, &feny::scene::Name)>()
        .iter()
    {
        let material = feny::scene::material_of(&scene.world, entity).expect("a material");
        diffuse.insert(name.0.clone(), material.diffuse);
    }
    assert_eq!(diffuse["a"], Vec3::splat(0.5));
    assert_eq!(diffuse["b"], Vec3::new(0.8, 0.1, 0.1));
    // The named material itself is untouched: "a" animates a copy of its own.
    let named: Vec<(String, Vec3)> = scene
        .world
        .query::<(&feny::scene::MaterialName, &feny::scene::Material)>()
        .iter()
        .map(|(n, m)| (n.0.clone(), m.diffuse))
        .collect();
    assert_eq!(named, [("red".to_string(), Vec3::new(0.8, 0.1, 0.1))]);
}

#[test]
fn animate_is_a_pure_function_of_time() {
    let path = repo().join("scenes/animation.ron");
    let mut a = feny::scene::load(&path).expect("loads");
    let mut b = feny::scene::load(&path).expect("loads");
    // a visits many times, b jumps straight to 3.25 s.
    for t in [4.0, 0.0, 1.5, 5.0, 2.0] {
        feny::anim::animate_scene(&mut a, t);
    }
    feny::anim::animate_scene(&mut a, 3.25);
    feny::anim::animate_scene(&mut b, 3.25);
    let transforms = |s: &feny::scene::Scene| {
        let mut v: Vec<(u32, feny::scene::Transform)> = s
            .world
            .query::<(&feny::scene::EntityIndex, &feny::scene::Transform)>()
            .iter()
            .map(|(i, t)| (i.0, *t))
            .collect();
        v.sort_by_key(|x| x.0);
        v
    };
    assert_eq!(transforms(&a), transforms(&b));
    let materials = |s: &feny::scene::Scene| {
        let mut v: Vec<(u32, feny::scene::Material)> = s
            .world
            .query::<(&feny::scene::EntityIndex, &feny::scene::Material)>()
            .iter()
            .map(|(i, m)| (i.0, *m))
            .collect();
        v.sort_by_key(|x| x.0);
        v
    };
    assert_eq!(materials(&a), materials(&b));
}

// ---------------------------------------------------------------------------------------------
// Sequences with the real binary.

/// The animated scene of the sequence tests: every kind of track, values exact at t = 0.5 s
/// (frame 12 at 24 fps).
const ANIMATED: &str = r#"(
    settings: (width: 24, height: 16, samples: 2, fps: 24),
    entities: [
        [Camera(eye: (0, 1, 6), target: (0, 0.5, 0), fov: 40),
         Animation(camera: (eye: Linear([(0, (-1, 1, 6)), (1, (1, 1, 6))]), fov: Linear([(0, 30), (1, 50)])))],
        [Plane(normal: (0, 1, 0), offset: 0), Material(diffuse: (0.5, 0.5, 0.5))],
        [Sphere(radius: 0.75), Material(diffuse: (1, 0, 0), specular: (0.5, 0.5, 0.5)),
         Animation(
             translation: Linear([(0, (-1, 0.75, 0)), (1, (1, 0.75, 0))]),
             material: (diffuse: Linear([(0, (1, 0, 0)), (1, (0, 0, 1))])),
         )],
        [Cuboid(size: (1, 1, 1)), Transform(translation: (0, 0.5, -2)),
         Animation(rotation: Slerp([(0, (0, 0, 0)), (1, (0, 90, 0))]), scale: Step([(0, (1, 1, 1)), (0.5, (1.5, 1, 1))]))],
        [PointLight(position: (2, 3, 3)),
         Animation(light: (intensity: Linear([(0, 0), (1, 2)]), position: Linear([(0, (-2, 3, 3)), (1, (2, 3, 3))])))],
        [SpotLight(position: (0, 4, 0), axis: (0, -1, 0), half_angle: 20),
         Animation(light: (half_angle: Linear([(0, 10), (1, 30)]), diffuse: Linear([(0, (0, 0, 0)), (1, (1, 0.5, 0))])))],
    ],
)"#;

/// `ANIMATED` with its values at t = 0.5 s written in (the cube's slerp is 45° about y).
const STATIC_AT_HALF: &str = r#"(
    settings: (width: 24, height: 16, samples: 2, fps: 24),
    entities: [
        [Camera(eye: (0, 1, 6), target: (0, 0.5, 0), fov: 40)],
        [Plane(normal: (0, 1, 0), offset: 0), Material(diffuse: (0.5, 0.5, 0.5))],
        [Sphere(radius: 0.75), Material(diffuse: (0.5, 0, 0.5), specular: (0.5, 0.5, 0.5)),
         Transform(translation: (0, 0.75, 0))],
        [Cuboid(size: (1, 1, 1)), Transform(translation: (0, 0.5, -2), rotation: (ROT), scale: (1.5, 1, 1))],
        [PointLight(position: (0, 3, 3), intensity: 1)],
        [SpotLight(position: (0, 4, 0), axis: (0, -1, 0), half_angle: 20, diffuse: (0.5, 0.25, 0))],
    ],
)"#;

fn ok(run: &common::Run) {
    assert!(run.status.success(), "feny failed: {}", run.stderr);
}

/// Every file of a folder by name, with its bytes.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .expect("read dir")
        .flatten()
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).expect("read file"),
            )
        })
        .collect()
}

#[test]
fn a_frame_equals_the_static_scene_with_the_values_written_in() {
    let dir = TempDir::new("static");
    let animated = dir.write("a.ron", ANIMATED);
    // The slerped rotation as the animation system computes it, written with all its digits.
    let track = Track::new(
        Interpolation::Slerp,
        &[(0.0, Vec3::ZERO), (1.0, Vec3::new(0.0, 90.0, 0.0))],
    )
    .expect("keys");
    let r = track.sample_rotation(0.5);
    let still = dir.write(
        "s.ron",
        &STATIC_AT_HALF.replace("ROT", &format!("{:?}, {:?}, {:?}", r.x, r.y, r.z)),
    );
    std::fs::create_dir(dir.path("seq")).expect("mkdir");
    let pattern = dir.path("seq/f_##.png");
    ok(&feny(&[
        "render",
        &animated.to_string_lossy(),
        "--frames",
        "12",
        "-q",
        "-o",
        &pattern.to_string_lossy(),
    ]));
    let still_png = dir.path("still.png");
    ok(&feny(&[
        "render",
        &still.to_string_lossy(),
        "-q",
        "-o",
        &still_png.to_string_lossy(),
    ]));
    let at_time = dir.path("time.png");
    ok(&feny(&[
        "render",
        &animated.to_string_lossy(),
        "--time",
        "0.5",
        "-q",
        "-o",
        &at_time.to_string_lossy(),
    ]));
    let frame = std::fs::read(dir.path("seq/f_12.png")).expect("frame 12 written");
    let expected = std::fs::read(&still_png).expect("still written");
    assert_eq!(
        frame, expected,
        "frame 12 differs from the static scene at 0.5 s"
    );
    assert_eq!(std::fs::read(&at_time).expect("still"), expected);
    // And it is not trivially equal: frame 0 differs.
    ok(&feny(&[
        "render",
        &animated.to_string_lossy(),
        "--frames",
        "0",
        "-q",
        "-o",
        &pattern.to_string_lossy(),
    ]));
    assert_ne!(
        std::fs::read(dir.path("seq/f_00.png")).expect("frame 0"),
        expected
    );
}

/// Renders `ANIMATED` frames `range` into a new folder `name` with extra args.
fn sequence(dir: &TempDir, name: &str, range: &str, extra: &[&str]) -> BTreeMap<String, Vec<u8>> {
    let scene = dir.path("a.ron");
    if !scene.exists() {
        dir.write("a.ron", ANIMATED);
    }
    let out = dir.path(name);
    std::fs::create_dir_all(&out).expect("mkdir");
    let pattern = out.join("frame_####.png");
    let mut args = vec![
        "render".to_string(),
        scene.to_string_lossy().into_owned(),
        "--frames".into(),
        range.into(),
        "-q".into(),
        "-o".into(),
        pattern.to_string_lossy().into_owned(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&feny(&args));
    files(&out)
}

#[test]
fn sequences_are_identical_for_any_thread_count() {
    let dir = TempDir::new("threads");
    let one = sequence(&dir, "t1", "0..=23", &["--threads", "1"]);
    let two = sequence(&dir, "t2", "0..=23", &["--threads", "2"]);
    assert_eq!(one.len(), 24);
    assert!(one.contains_key("frame_0000.png") && one.contains_key("frame_0023.png"));
    assert_eq!(one, two);
    // The frames do change over time.
    assert_ne!(one["frame_0000.png"], one["frame_0023.png"]);
}

#[test]
fn shards_partition_the_range_and_add_up_to_the_whole() {
    let dir = TempDir::new("shards");
    let whole = sequence(&dir, "all", "3..=22", &[]);
    assert_eq!(whole.len(), 20);
    let mut union = BTreeMap::new();
    for k in 0..3u32 {
        let shard = format!("{k}/3");
        let part = sequence(&dir, &format!("s{k}"), "3..=22", &["--shard", &shard]);
        for name in part.keys() {
            let index: u32 = name["frame_".len()..name.len() - 4].parse().expect("index");
            assert_eq!(index % 3, k, "shard {shard} rendered frame {index}");
        }
        let before = union.len();
        let n = part.len();
        union.extend(part);
        assert_eq!(union.len(), before + n, "shards overlap");
    }
    assert_eq!(union, whole);
    // Shards into one shared folder give the same set as well.
    for k in 0..3u32 {
        sequence(&dir, "shared", "3..=22", &["--shard", &format!("{k}/3")]);
    }
    assert_eq!(files(&dir.path("shared")), whole);
}

#[test]
fn bad_frames_and_shards_are_refused() {
    let dir = TempDir::new("badargs");
    let scene = dir.write("a.ron", ANIMATED);
    let scene = scene.to_string_lossy();
    let out = dir.path("f_###.png");
    let out = out.to_string_lossy();
    for (args, message) in [
        (
            vec!["--frames", "0..4", "--shard", "3/3"],
            "K must be less than N",
        ),
        (
            vec!["--frames", "0..4", "--shard", "0/0"],
            "N must be at least 1",
        ),
        (
            vec!["--frames", "0..4", "--shard", "1-3"],
            "not of the form K/N",
        ),
        (vec!["--frames", "4..4"], "is empty"),
        (vec!["--frames", "x..4"], "is not a frame number"),
    ] {
        let mut all = vec!["render", &*scene, "-o", &*out];
        all.extend(args.iter());
        let run = feny(&all);
        assert!(!run.status.success(), "{args:?} should fail");
        assert!(run.stderr.contains(message), "{args:?}: {}", run.stderr);
    }
    let plain = dir.path("plain.png");
    let run = feny(&[
        "render",
        &scene,
        "--frames",
        "0..4",
        "-o",
        &plain.to_string_lossy(),
    ]);
    assert!(!run.status.success());
    assert!(
        run.stderr.contains("needs an output pattern with #s"),
        "{}",
        run.stderr
    );
    assert!(!plain.exists());
    assert!(
        dir.is_empty_but("a.ron"),
        "no output may appear on bad arguments"
    );
}

#[test]
fn a_killed_sequence_resumes_to_the_same_files() {
    let dir = TempDir::new("resume");
    // Bigger frames than the other tests, so that the run is still going when it is killed.
    let scene = dir.write(
        "a.ron",
        &ANIMATED.replace(
            "width: 24, height: 16, samples: 2",
            "width: 96, height: 64, samples: 9",
        ),
    );
    let scene = scene.to_string_lossy().into_owned();
    let range = "0..=59";
    let run_into = |name: &str, resume: bool| {
        let out = dir.path(name);
        std::fs::create_dir_all(&out).expect("mkdir");
        let pattern = out.join("frame_####.png").to_string_lossy().into_owned();
        let mut args = vec!["render", &scene, "--frames", range, "-q", "-o", &pattern];
        if resume {
            args.push("--resume");
        }
        let run = feny(&args);
        ok(&run);
        run
    };
    run_into("whole", false);
    let whole = files(&dir.path("whole"));
    assert_eq!(whole.len(), 60);

    let out = dir.path("killed");
    std::fs::create_dir_all(&out).expect("mkdir");
    let pattern = out.join("frame_####.png").to_string_lossy().into_owned();
    // Names only, never contents: while the child runs, its temporaries are renamed away
    // between listing the folder and reading a file (reading them made this test flaky).
    let complete = |dir: &Path| {
        std::fs::read_dir(dir)
            .expect("read dir")
            .flatten()
            .filter(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                !name.starts_with('.') && name.ends_with(".png")
            })
            .count()
    };
    // Kill it several times, each time a few frames later and a little later within the
    // frame (so kills land in tracing and in writing), resuming in between.
    let mut interrupted = 0;
    for round in 0..4u64 {
        let before = complete(&out);
        let mut args = vec!["render", &*scene, "--frames", range, "-q", "-o", &*pattern];
        if round > 0 {
            args.push("--resume");
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_feny"))
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn feny");
        let started = Instant::now();
        while complete(&out) < before + 3
            && child.try_wait().expect("poll").is_none()
            && started.elapsed() < Duration::from_secs(60)
        {
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(round * 7));
        if child.try_wait().expect("poll").is_none() {
            interrupted += 1;
        }
        // Killing a process that has already exited is not an error worth failing on.
        let _ = child.kill();
        child.wait().expect("reap");
    }
    // What a kill during a write leaves behind (planted, so the test does not depend on where
    // the kills landed): a stale temporary of the atomic writer.
    std::fs::write(out.join(".frame_0030.png.4000000.tmp"), b"half a png").expect("plant");
    let partial = complete(&out);
    eprintln!("killed {interrupted} of 4 runs while running; {partial} of 60 frames were complete");

    let resumed = run_into("killed", true);
    assert!(resumed.status.success());
    let after = files(&out);
    assert!(
        after.keys().all(|n| !n.ends_with(".tmp")),
        "stale temporaries left: {:?}",
        after.keys().collect::<Vec<_>>()
    );
    assert_eq!(
        after, whole,
        "resumed files differ from an uninterrupted run"
    );
    if interrupted == 4 {
        assert!(partial < 60, "the runs were killed before the end");
    }
    // Resuming a complete sequence renders nothing and changes nothing.
    let again = run_into("killed", true);
    assert!(again.status.success());
    assert_eq!(files(&out), whole);
}

#[test]
fn terms_and_aovs_follow_the_frame_pattern() {
    let dir = TempDir::new("aovs");
    let extra = [
        "--terms",
        &*dir.path("out/t_####").to_string_lossy(),
        "--aov",
        &*dir.path("out/aov_####.exr").to_string_lossy(),
    ]
    .map(str::to_owned);
    let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
    let out = sequence(&dir, "out", "4..=5", &extra);
    for frame in ["0004", "0005"] {
        assert!(out.contains_key(&format!("frame_{frame}.png")), "{out:?}");
        assert!(out.contains_key(&format!("aov_{frame}.exr")));
        assert!(out.contains_key(&format!("t_{frame}.diffuse.png")));
    }
    // Stale temporaries of every output kind are removed on resume; others' files are kept.
    for stale in [
        ".t_0005.diffuse.png.4000001.tmp",
        ".aov_0004.exr.4000002.tmp",
        ".frame_0004.png.4000003.tmp",
    ] {
        std::fs::write(dir.path("out").join(stale), b"partial").expect("plant");
    }
    std::fs::write(dir.path("out/.frame_0009.png.4000004.tmp"), b"not ours").expect("plant");
    let mut resume = extra.clone();
    resume.push("--resume");
    let after = sequence(&dir, "out", "4..=5", &resume);
    let mut expected = out.clone();
    expected.insert(".frame_0009.png.4000004.tmp".into(), b"not ours".to_vec());
    assert_eq!(after, expected);
    let run = feny(&[
        "render",
        &dir.path("a.ron").to_string_lossy(),
        "--frames",
        "0..2",
        "--aov",
        &dir.path("one.exr").to_string_lossy(),
        "-o",
        &dir.path("f_#.png").to_string_lossy(),
    ]);
    assert!(!run.status.success());
    assert!(run.stderr.contains("--aov needs #s"), "{}", run.stderr);
}

#[test]
fn the_preview_is_an_animated_png_of_the_whole_range() {
    let dir = TempDir::new("preview");
    let preview = dir.path("preview.png").to_string_lossy().into_owned();
    // Shard 0 of 2 alone: frames are missing, no preview.
    let run_shard = |k: &str| {
        let scene = dir.path("a.ron");
        if !scene.exists() {
            dir.write("a.ron", ANIMATED);
        }
        std::fs::create_dir_all(dir.path("out")).expect("mkdir");
        feny(&[
            "render",
            &scene.to_string_lossy(),
            "--frames",
            "0..=5",
            "--shard",
            k,
            "--preview",
            &preview,
            "-o",
            &dir.path("out/f_##.png").to_string_lossy(),
        ])
    };
    let first = run_shard("0/2");
    ok(&first);
    assert!(
        first.stderr.contains("preview not written: 3 frame(s)"),
        "{}",
        first.stderr
    );
    assert!(!dir.path("preview.png").exists());
    // The last shard completes the range and writes it: one fcTL chunk per frame.
    ok(&run_shard("1/2"));
    let bytes = std::fs::read(dir.path("preview.png")).expect("preview written");
    let count = |tag: &[u8]| bytes.windows(4).filter(|w| *w == tag).count();
    assert_eq!(count(b"acTL"), 1);
    assert_eq!(count(b"fcTL"), 6);
    let (w, h, _) = feny::film::png_out::read_rgb8(&dir.path("preview.png")).expect("decodes");
    assert_eq!((w, h), (24, 16));
}

#[test]
fn a_camera_animated_onto_its_target_is_an_error_naming_the_frame() {
    let dir = TempDir::new("camera");
    // The eye reaches the target (0, 0.5, 0) at 1 s = frame 24.
    let scene = dir.write(
        "a.ron",
        &ANIMATED.replace(
            "eye: Linear([(0, (-1, 1, 6)), (1, (1, 1, 6))])",
            "eye: Linear([(0, (0, 0.5, 24)), (1, (0, 0.5, 0))])",
        ),
    );
    let out = dir.path("f_##.png");
    let run = feny(&[
        "render",
        &scene.to_string_lossy(),
        "--frames",
        "22..=26",
        "-q",
        "-o",
        &out.to_string_lossy(),
    ]);
    assert!(!run.status.success());
    assert!(
        run.stderr
            .contains("frame 24 (1 s): the animated camera's eye and target coincide"),
        "{}",
        run.stderr
    );
    assert!(dir.path("f_23.png").is_file() && !dir.path("f_24.png").exists());
    let run = feny(&[
        "render",
        &scene.to_string_lossy(),
        "--time",
        "1",
        "-o",
        &dir.path("still.png").to_string_lossy(),
    ]);
    assert!(!run.status.success());
    assert!(
        run.stderr
            .contains("at --time 1: the animated camera's eye"),
        "{}",
        run.stderr
    );
}

#[test]
fn resume_skips_existing_frames_without_touching_them() {
    let dir = TempDir::new("skip");
    let first = sequence(&dir, "out", "0..=5", &[]);
    // Replace frame 2 with a marker: resume must keep it, a plain run must overwrite it.
    let marked = dir.path("out/frame_0002.png");
    std::fs::write(&marked, b"marker").expect("write");
    std::fs::remove_file(dir.path("out/frame_0004.png")).expect("remove");
    let resumed = sequence(&dir, "out", "0..=5", &["--resume"]);
    assert_eq!(resumed["frame_0002.png"], b"marker");
    assert_eq!(resumed["frame_0004.png"], first["frame_0004.png"]);
    let again = sequence(&dir, "out", "0..=5", &[]);
    assert_eq!(again, first);
}

#[test]
fn the_example_scenes_load_and_render_a_frame() {
    let dir = TempDir::new("scenes");
    for (scene, frames) in [("animation.ron", 120usize), ("moving-mesh.ron", 120)] {
        let path = repo().join("scenes").join(scene);
        let loaded = feny::scene::load(&path).expect("example scene loads");
        let range = feny::frames::default_range(&loaded).expect("has a frame range");
        assert_eq!(range.len() as usize, frames, "{scene}");
        let pattern = dir.path("f_####.png");
        ok(&feny(&[
            "render",
            &path.to_string_lossy(),
            "--frames",
            "60",
            "--width",
            "32",
            "--height",
            "20",
            "-q",
            "-o",
            &pattern.to_string_lossy(),
        ]));
        assert!(dir.path("f_0060.png").is_file());
    }
}

// ---------------------------------------------------------------------------------------------
// Properties over random keys.

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// 1–6 keys at strictly increasing times with values in [-100, 100].
    fn keys() -> impl Strategy<Value = Vec<(f32, f32)>> {
        prop::collection::vec((0.01f32..5.0, -100.0f32..100.0), 1..6).prop_map(|steps| {
            let mut t = -1.0;
            steps
                .into_iter()
                .map(|(dt, v)| {
                    t += dt;
                    (t, v)
                })
                .collect()
        })
    }

    proptest! {
        #[test]
        fn every_mode_passes_through_its_keys_and_clamps(keys in keys(), before in 0.0f32..10.0) {
            for mode in [Interpolation::Step, Interpolation::Linear, Interpolation::Smooth] {
                let t = scalar(mode, &keys);
                for &(time, value) in &keys {
                    prop_assert_eq!(t.sample(time), value);
                }
                prop_assert_eq!(t.sample(keys[0].0 - before), keys[0].1);
                prop_assert_eq!(t.sample(keys[keys.len() - 1].0 + before), keys[keys.len() - 1].1);
            }
        }

        #[test]
        fn step_and_linear_stay_between_neighbouring_keys(keys in keys(), s in 0.0f32..1.0) {
            prop_assume!(keys.len() >= 2);
            for i in 0..keys.len() - 1 {
                let (t0, v0) = keys[i];
                let (t1, v1) = keys[i + 1];
                let time = t0 + (t1 - t0) * s;
                let (lo, hi) = (v0.min(v1) - 1e-3, v0.max(v1) + 1e-3);
                for mode in [Interpolation::Step, Interpolation::Linear] {
                    let v = scalar(mode, &keys).sample(time);
                    prop_assert!(v >= lo && v <= hi, "{:?} at {}: {} not in [{}, {}]", mode, time, v, lo, hi);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Incremental extraction: change detection and a refit top-level BVH.

/// Many moving things: a row of spinning boxes (a Repeat whose copies share one Animation), a
/// sphere that flies through them, a mesh instance, a box that turns transparent (opacity
/// changes without motion), a still plane and still boxes, under Whitted tracing with shadows.
const MOVING: &str = r#"(
    settings: (width: 40, height: 24, mode: Trace, max_depth: 3, fps: 8),
    entities: [
        [Camera(eye: (0, 2.5, 7), target: (0, 0.5, 0), fov: 50)],
        [Plane(normal: (0, 1, 0), offset: 0), Material(diffuse: (0.5, 0.5, 0.5), reflectivity: (0.2, 0.2, 0.2))],
        [Cuboid(size: (0.6, 0.6, 0.6)), Transform(translation: (-3, 0.5, -1)), Material(diffuse: (0.2, 0.4, 0.8)),
         Repeat(count: 12, step: (translation: (0.55, 0, 0))),
         Animation(rotation: Linear([(0, (0, 0, 0)), (1, (30, 200, 10))]))],
        [Name("flyer"), Sphere(radius: 0.5), Material(diffuse: (0.9, 0.2, 0.1), specular: (0.5, 0.5, 0.5)),
         Animation(translation: Smooth([(0, (-4, 0.6, 1)), (0.5, (0, 1.5, -1)), (1, (4, 0.4, 0.5))]))],
        [Mesh(file: "meshes/torus.obj"),
         Animation(translation: Linear([(0, (2, 1, 1)), (1, (-2, 1.5, 0))]), scale: Linear([(0, (1, 1, 1)), (1, (0.5, 0.5, 0.5))]))],
        [Cuboid(size: (1, 2, 1)), Transform(translation: (0, 1, -3)),
         Material(diffuse: (0.8, 0.8, 0.2), ior: 1.3),
         Animation(material: (transparency: Step([(0, (0, 0, 0)), (0.5, (0.7, 0.7, 0.7))])))],
        [Sphere(radius: 0.3), Transform(translation: (1.5, 0.3, 2))],
        [Name("sun"), PointLight(position: (3, 6, 4)), Animation(light: (position: Linear([(0, (3, 6, 4)), (1, (-3, 6, 4))])))],
    ],
)"#;

#[test]
fn incremental_extraction_renders_the_same_bytes_as_a_full_rebuild() {
    use feny::film::{Film, FilmSpec};
    use feny::flat::{self, FlatScene, IncrementalExtract};
    let dir = TempDir::new("incremental");
    std::fs::create_dir_all(dir.path("meshes")).expect("mesh folder");
    std::fs::copy(
        repo().join("scenes/meshes/torus.obj"),
        dir.path("meshes/torus.obj"),
    )
    .expect("copy the torus");
    let path = dir.write("moving.ron", MOVING);
    let mut scene = feny::scene::load(&path).expect("loads");
    let settings = scene.settings;
    let meshes = flat::build_meshes(&scene);
    let spec = FilmSpec {
        terms: true,
        split: true,
        aovs: true,
        linear: false,
        rgb8: Some(settings.encoding),
    };
    let render = |flat: &FlatScene| {
        let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
        feny::render::Renderer::new(feny::render::RenderOptions::default())
            .render_into(flat, &spec, &mut film, None);
        film
    };

    let mut incremental = IncrementalExtract::new(&mut scene, &meshes, settings);
    // Frames 0..=9 at 8 fps run past the last key (1 s), where nothing moves any more.
    let mut moved = Vec::new();
    let mut previous_image = None;
    for frame in 0..=9u32 {
        feny::anim::animate_scene(&mut scene, feny::anim::frame_time(frame, settings.fps));
        let stats = incremental.update(&mut scene);
        moved.push(stats.moved);
        let full = FlatScene::extract(&scene, &meshes, settings);
        let fast = incremental.flat();
        assert_eq!(fast.objects, full.objects, "frame {frame}: objects");
        assert_eq!(fast.materials, full.materials, "frame {frame}: materials");
        assert_eq!(fast.lights, full.lights, "frame {frame}: lights");
        assert_eq!(
            fast.tlas.len(),
            full.tlas.len(),
            "frame {frame}: TLAS items"
        );
        let (a, b) = (render(fast), render(&full));
        assert!(
            common::film_bits(&a) == common::film_bits(&b),
            "frame {frame}: a refit TLAS rendered other bytes than a rebuilt one"
        );
        assert_ne!(
            previous_image.as_ref(),
            Some(&a.rgb8),
            "frame {frame} is new"
        );
        previous_image = Some(a.rgb8);
        if frame >= 8 {
            previous_image = None; // past the last key the frames repeat
        }
    }
    // Frame 0 moves the sphere and the torus from their written places (none: the origin) to
    // their first keys, while the boxes' first key is their written rotation; then the 12 boxes,
    // the sphere and the torus move each frame up to the last key (frame 8 = 1 s), and after
    // it nothing does.
    assert_eq!(moved, [2, 14, 14, 14, 14, 14, 14, 14, 14, 0]);
}
