//! Term buffers and the multi-layer EXR: every light's buffers carry its whole contribution
//! (reflections included) on every scene of `scenes/`, the EXR holds every buffer bit for bit
//! under the documented channel names, names are made unambiguous, and writes are atomic.

mod common;

use std::path::Path;

use common::{TempDir, feny};
use feny::film::{Film, exr as aov};
use feny::flat::FlatScene;
use feny::scene::Mode;
use feny::slots::{self, LightTerm};
use glam::Vec3;

fn flat_from(path: &Path, mode: Mode, width: u32, height: u32) -> FlatScene {
    let scene = common::load_file(path);
    let mut settings = scene.settings;
    settings.width = width;
    settings.height = height;
    settings.samples = 1;
    settings.mode = mode;
    common::flatten(&scene, settings)
}

fn flat_str(source: &str) -> FlatScene {
    common::flat_from_str(source)
}

fn render(scene: &FlatScene) -> Film {
    common::render_film(scene)
}

/// Multiplies light `slot`'s three colours by `m` (channel-wise).
fn scale_light(scene: &mut FlatScene, slot: usize, m: Vec3) {
    let scale = |c: &mut feny::scene::LightColors| {
        c.ambient *= m;
        c.diffuse *= m;
        c.specular *= m;
    };
    let lights = &mut scene.lights;
    for l in &mut lights.point {
        if l.slot as usize == slot {
            scale(&mut l.colors);
        }
    }
    for l in &mut lights.directional {
        if l.slot as usize == slot {
            scale(&mut l.colors);
        }
    }
    for l in &mut lights.spot {
        if l.slot as usize == slot {
            scale(&mut l.colors);
        }
    }
}

fn assert_images_close(a: &[Vec3], b: &[Vec3], tolerance: f32, what: &str) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (*x - *y).abs().max_element() <= tolerance * (1.0 + y.abs().max_element()),
            "{what}: pixel {i}: {x} != {y}"
        );
    }
}

fn scene_files() -> Vec<std::path::PathBuf> {
    let files = common::scene_files();
    assert!(files.len() >= 2, "{files:?}");
    files
}

/// On every scene, in both modes: rendering with only light `l` switched on gives exactly the
/// fixed slots plus light `l`'s three slots of the full render, and with every light off just
/// the fixed slots. So each light's buffers hold its whole contribution (through reflections
/// and refractions too), and background + emission + global ambient + Σ lights = the image.
#[test]
fn every_light_buffer_is_that_lights_whole_contribution_on_every_scene() {
    for path in scene_files() {
        for mode in [Mode::Cast, Mode::Trace] {
            let what = format!("{} ({mode:?})", path.display());
            let full_scene = flat_from(&path, mode, 64, 48);
            let full = render(&full_scene);
            let lights = full.light_names.len();
            let fixed = [slots::BACKGROUND, slots::EMISSION, slots::GLOBAL_AMBIENT];
            let terms = |l: usize| {
                [LightTerm::Ambient, LightTerm::Diffuse, LightTerm::Specular]
                    .map(|t| slots::light_slot(l, t))
            };
            // All lights off.
            let mut dark_scene = flat_from(&path, mode, 64, 48);
            (0..lights).for_each(|l| scale_light(&mut dark_scene, l, Vec3::ZERO));
            let dark = render(&dark_scene);
            assert_images_close(
                &dark.beauty(),
                &full.sum_slots(fixed),
                1e-6,
                &format!("{what}: lights off"),
            );
            // One light at a time.
            for l in 0..lights {
                let mut alone = flat_from(&path, mode, 64, 48);
                (0..lights)
                    .filter(|&k| k != l)
                    .for_each(|k| scale_light(&mut alone, k, Vec3::ZERO));
                let image = render(&alone).beauty();
                let expected = full.sum_slots(fixed.into_iter().chain(terms(l)));
                assert_images_close(
                    &image,
                    &expected,
                    1e-5,
                    &format!("{what}: only light {}", full.light_names[l]),
                );
            }
            // The beauty is the sum of the fixed and the light slots, and it is not black.
            let mut sum = full.sum_slots(fixed);
            for l in 0..lights {
                for (s, v) in sum.iter_mut().zip(full.sum_slots(terms(l))) {
                    *s += v;
                }
            }
            assert_images_close(&full.beauty(), &sum, 1e-6, &what);
            assert!(
                full.beauty().iter().any(|p| p.max_element() > 0.05),
                "{what} renders black"
            );
        }
    }
}

const TWO_LIGHTS: &str = r#"(
    settings: (width: 24, height: 16, mode: Trace, background: (0.1, 0.1, 0.2)),
    entities: [
        [Camera(eye: (0, 1, 5), target: (0, 0.5, 0))],
        [Plane(normal: (0, 1, 0), offset: 0), Material(diffuse: (0.6, 0.6, 0.6))],
        [Sphere(radius: 0.7), Transform(translation: (0, 0.7, 0)), Material(specular: (0.5, 0.5, 0.5), reflectivity: (0.3, 0.3, 0.3))],
        [Name("sun"), DirectionalLight(direction: (-1, -2, -1), ambient: (0.05, 0.05, 0.05))],
        [Name("lamp"), PointLight(position: (2, 3, 2), diffuse: (0.5, 0.3, 0.2))],
    ],
)"#;

#[test]
fn exr_round_trip_is_bit_exact_with_the_documented_channels() {
    let dir = TempDir::new("aov-roundtrip");
    let film = render(&flat_str(TWO_LIGHTS));
    let path = dir.path("out.exr");
    aov::write_aov(&path, &film, feny::scene::Encoding::Srgb).expect("write");
    assert!(dir.is_empty_but("out.exr"), "no temporary file is left");

    let read = aov::read_aov(&path).expect("read");
    assert_eq!(read.film, film, "every buffer bit for bit");
    assert_eq!(read.beauty, film.beauty());
    assert_eq!(read.encoding, feny::scene::Encoding::Srgb);

    // The channel names, read with the exr crate directly.
    let image = exr::prelude::read_all_flat_layers_from_file(&path).expect("exr crate reads it");
    assert_eq!(image.layer_data.len(), 1, "one part");
    let layer = &image.layer_data[0];
    assert_eq!((layer.size.0, layer.size.1), (24, 16));
    let mut names: Vec<String> = layer
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    names.sort();
    let mut expected: Vec<String> = ["R", "G", "B", "depth.Z", "object.id"]
        .map(String::from)
        .to_vec();
    for (prefix, axes) in [
        ("background", "RGB"),
        ("emission", "RGB"),
        ("ambient", "RGB"),
        ("sun.ambient", "RGB"),
        ("sun.diffuse", "RGB"),
        ("sun.specular", "RGB"),
        ("lamp.ambient", "RGB"),
        ("lamp.diffuse", "RGB"),
        ("lamp.specular", "RGB"),
        ("reflected", "RGB"),
        ("refracted", "RGB"),
        ("normal", "XYZ"),
        ("albedo", "RGB"),
    ] {
        expected.extend(axes.chars().map(|a| format!("{prefix}.{a}")));
    }
    expected.sort();
    assert_eq!(names, expected);
    // object.id is a 32-bit unsigned channel; depth is a float with +inf on misses.
    let id = layer
        .channel_data
        .list
        .iter()
        .find(|c| c.name.to_string() == "object.id")
        .expect("object.id");
    assert!(matches!(id.sample_data, exr::prelude::FlatSamples::U32(_)));
    assert!(film.object.contains(&2) && film.object.contains(&u32::MAX));
    assert!(film.depth.iter().any(|d| d.is_infinite()));
    // A sphere pixel reflects: the split is stored and lies inside the light terms.
    assert!(film.reflected.iter().any(|r| r.max_element() > 0.0));
}

#[test]
fn dotted_and_missing_light_names_become_unique_channels() {
    // The writer never emits two lights with one channel prefix, even for films not made by
    // the scene loader (which already rejects duplicate light names).
    let names = aov::channel_light_names(&[
        "lamp".into(),
        "lamp".into(),
        "desk.lamp".into(),
        String::new(),
        "lamp#2".into(),
        "a\0b".into(),
    ]);
    assert_eq!(
        names,
        ["lamp", "lamp#2", "desk.lamp", "light3", "lamp#2#2", "a_b"]
    );

    let source = r#"(
        settings: (width: 8, height: 6),
        entities: [
            [Camera(eye: (0, 0, 5), target: (0, 0, 0))],
            [Sphere(radius: 1)],
            [Name("lamp"), PointLight(position: (2, 2, 2))],
            [PointLight(position: (-2, 2, 2), diffuse: (0.2, 0.2, 0.2))],
            [Name("desk.lamp"), DirectionalLight(direction: (0, 0, -1))],
        ],
    )"#;
    let dir = TempDir::new("aov-names");
    let film = render(&flat_str(source));
    let path = dir.path("names.exr");
    aov::write_aov(&path, &film, feny::scene::Encoding::Direct).expect("write");
    let read = aov::read_aov(&path).expect("read");
    assert_eq!(read.film.light_names, ["lamp", "light1", "desk.lamp"]);
    assert_eq!(
        aov::read_aov_light_names(&path).expect("header"),
        ["lamp", "light1", "desk.lamp"]
    );
    // Same buffers, in the same slots.
    assert_eq!(read.film.terms, film.terms);
    let image = exr::prelude::read_all_flat_layers_from_file(&path).expect("read");
    let has = |n: &str| {
        image.layer_data[0]
            .channel_data
            .list
            .iter()
            .any(|c| c.name.to_string() == n)
    };
    assert!(has("light1.diffuse.R") && has("desk.lamp.specular.B") && has("lamp.ambient.G"));
}

#[test]
fn aov_writes_are_atomic_and_errors_leave_no_file() {
    let dir = TempDir::new("aov-atomic");
    let film = render(&flat_str(TWO_LIGHTS));
    // The target is a folder: the rename fails, the folder survives, no temporary file stays.
    std::fs::create_dir(dir.path("taken.exr")).expect("mkdir");
    assert!(aov::write_aov(&dir.path("taken.exr"), &film, Default::default()).is_err());
    assert!(dir.path("taken.exr").is_dir());
    assert!(dir.is_empty_but("taken.exr"));

    // Through the binary: an --aov folder that cannot be created (a file is in the way) is
    // reported before rendering, and neither the PNG nor the EXR appears.
    let scene = dir.write("s.ron", TWO_LIGHTS);
    dir.write("missing", "a file where the folder would go");
    let png = dir.path("out.png");
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--aov",
        dir.path("missing/out.exr").to_str().unwrap(),
        "-q",
    ]);
    assert!(!run.status.success());
    assert!(
        run.stderr.contains("is a file, not a folder"),
        "{}",
        run.stderr
    );
    assert!(!png.exists());

    // An existing EXR is replaced only by a complete new one.
    let exr_path = dir.path("out.exr");
    std::fs::write(&exr_path, b"old").expect("write");
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--aov",
        exr_path.to_str().unwrap(),
        "-q",
    ]);
    assert!(run.status.success(), "{}", run.stderr);
    let read = aov::read_aov(&exr_path).expect("a complete EXR");
    assert_eq!(read.film, film);
    // The PNG is the 8-bit encoding of the EXR's RGB.
    let (_, _, bytes) = feny::film::png_out::read_rgb8(&png).expect("png");
    assert_eq!(
        bytes,
        feny::film::encode_rgb8(&read.beauty, feny::scene::Encoding::Direct)
    );

    // Reading something that is not a feny AOV file is a clear error.
    let err = aov::read_aov(&scene).expect_err("not an EXR");
    assert!(
        err.report().contains("cannot read the EXR file"),
        "{}",
        err.report()
    );
}
