//! Relighting from the EXR equals rendering with the changed lights (reflections and
//! refractions included), and bad requests fail clearly without writing anything.

mod common;

use std::path::Path;

use common::{TempDir, feny, repo};
use feny::film::exr as aov;
use feny::flat::FlatScene;
use feny::relight::{self, LightEdit};
use feny::render::{self, RenderOptions};
use glam::Vec3;

fn showcase(width: u32, height: u32) -> FlatScene {
    let scene = common::load_file(&repo().join("scenes/trace-showcase.ron"));
    let mut settings = scene.settings;
    (settings.width, settings.height, settings.samples) = (width, height, 1);
    common::flatten(&scene, settings)
}

fn scale_light(scene: &mut FlatScene, name: &str, m: Vec3) {
    let slot = scene
        .lights
        .names
        .iter()
        .position(|n| n == name)
        .unwrap_or_else(|| panic!("no light {name}")) as u32;
    let scale = |c: &mut feny::scene::LightColors| {
        c.ambient *= m;
        c.diffuse *= m;
        c.specular *= m;
    };
    let l = &mut scene.lights;
    l.point
        .iter_mut()
        .filter(|p| p.slot == slot)
        .for_each(|p| scale(&mut p.colors));
    l.directional
        .iter_mut()
        .filter(|p| p.slot == slot)
        .for_each(|p| scale(&mut p.colors));
    l.spot
        .iter_mut()
        .filter(|p| p.slot == slot)
        .for_each(|p| scale(&mut p.colors));
}

fn edit(name: &str, scale: Vec3) -> LightEdit {
    LightEdit {
        name: name.into(),
        scale,
    }
}

#[test]
fn relighting_the_exr_equals_rendering_with_the_changed_lights() {
    let dir = TempDir::new("relight-exact");
    let scene = showcase(96, 54);
    assert_eq!(scene.lights.names, ["key", "spot", "sky"]);
    let (film, _) = render::render(&scene, &RenderOptions::default(), None);
    let path = dir.path("frame.exr");
    aov::write_aov(&path, &film, scene.settings.encoding).expect("write");
    let file = aov::read_aov(&path).expect("read");

    let changes = [
        vec![
            edit("spot", Vec3::new(0.2, 0.2, 1.0)),
            edit("key", Vec3::ZERO),
        ],
        vec![edit("sky", Vec3::splat(3.0))],
        vec![
            edit("key", Vec3::new(1.0, 0.5, 0.25)),
            edit("spot", Vec3::ZERO),
            edit("sky", Vec3::ZERO),
        ],
    ];
    for edits in changes {
        let factors = relight::factors(&file.film, &edits).expect("known lights");
        let relit = relight::relit_beauty(&file.film, &factors);
        let mut changed = showcase(96, 54);
        for e in &edits {
            scale_light(&mut changed, &e.name, e.scale);
        }
        let (expected, _) = render::render(&changed, &RenderOptions::default(), None);
        let expected = expected.beauty();
        let mut differs = 0;
        for (i, (a, b)) in relit.iter().zip(&expected).enumerate() {
            assert!(
                (*a - *b).abs().max_element() <= 1e-5,
                "{edits:?}: pixel {i}: relit {a} != rendered {b}"
            );
            if (*a - film.beauty()[i]).abs().max_element() > 1e-3 {
                differs += 1;
            }
        }
        assert!(
            differs > 1000,
            "{edits:?} changes the image ({differs} pixels)"
        );

        // The in-place form gives the same image.
        let mut copy = file.film.clone();
        relight::apply(&mut copy, &factors);
        assert_eq!(copy.beauty(), relit);
    }
    // Unchanged factors reproduce the stored image.
    let same = relight::relit_beauty(&file.film, &[Vec3::ONE; 3]);
    assert_eq!(same, file.film.beauty());
}

#[test]
fn parses_light_requests() {
    let p = |s: &str| relight::parse_light_edit(s);
    assert_eq!(
        p("sun=0.2,0.2,1.0"),
        Ok(edit("sun", Vec3::new(0.2, 0.2, 1.0)))
    );
    assert_eq!(p("lamp=off"), Ok(edit("lamp", Vec3::ZERO)));
    assert_eq!(p("lamp=ON"), Ok(edit("lamp", Vec3::ONE)));
    assert_eq!(p("key=0.5"), Ok(edit("key", Vec3::splat(0.5))));
    assert_eq!(p("a=b=2"), Ok(edit("a=b", Vec3::splat(2.0))));
    assert_eq!(
        p("desk.lamp = 1, 2, 3".replace(' ', "").as_str()),
        Ok(edit("desk.lamp", Vec3::new(1.0, 2.0, 3.0)))
    );
    for bad in [
        "sun",
        "=1",
        "sun=1,2",
        "sun=-1",
        "sun=x",
        "sun=inf",
        "sun=1,2,3,4",
    ] {
        let e = p(bad).expect_err(bad);
        assert!(e.contains(&format!("`{bad}`")), "{bad}: {e}");
    }
}

#[test]
fn unknown_or_repeated_lights_are_errors_listing_the_known_names() {
    let dir = TempDir::new("relight-errors");
    let exr = dir.path("frame.exr");
    let png = dir.path("frame.png");
    let scene = repo().join("scenes/trace-showcase.ron");
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--aov",
        exr.to_str().unwrap(),
        "--width",
        "48",
        "--height",
        "27",
        "--spp",
        "1",
        "-q",
    ]);
    assert!(run.status.success(), "{}", run.stderr);
    let out = dir.path("relit.png");
    let run = feny(&[
        "relight",
        exr.to_str().unwrap(),
        "--light",
        "spto=1,0,0",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert!(
        run.stderr.contains(
            "unknown light `spto` (did you mean `spot`?); the file's lights are: `key`, `spot`, `sky`"
        ),
        "{}",
        run.stderr
    );
    assert!(!out.exists());

    let run = feny(&[
        "relight",
        exr.to_str().unwrap(),
        "--light",
        "sky=1",
        "--light",
        "sky=off",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert!(
        run.stderr.contains("light `sky` is given more than once"),
        "{}",
        run.stderr
    );
    assert!(!out.exists());

    // A bad value is refused by the argument parser.
    let run = feny(&[
        "relight",
        exr.to_str().unwrap(),
        "--light",
        "sky=1,2",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert!(
        run.stderr.contains("give one factor or three"),
        "{}",
        run.stderr
    );
    // A missing input, an unsupported output type.
    let run = feny(&["relight", "nope.exr", "-o", out.to_str().unwrap()]);
    assert!(!run.status.success());
    assert!(run.stderr.contains("nope.exr"), "{}", run.stderr);
    let run = feny(&["relight", exr.to_str().unwrap(), "-o", "out.jpg"]);
    assert!(!run.status.success());
    assert!(run.stderr.contains(".png"), "{}", run.stderr);
    assert!(!out.exists() && !Path::new("out.jpg").exists());
}

#[test]
fn relight_command_writes_the_relit_png_and_exr() {
    let dir = TempDir::new("relight-cli");
    let exr = dir.path("frame.exr");
    let png = dir.path("frame.png");
    let scene = repo().join("scenes/trace-showcase.ron");
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--aov",
        exr.to_str().unwrap(),
        "--width",
        "48",
        "--height",
        "27",
        "-q",
    ]);
    assert!(run.status.success(), "{}", run.stderr);
    let file = aov::read_aov(&exr).expect("read");
    let factors = [Vec3::ZERO, Vec3::new(0.2, 0.2, 1.0), Vec3::ONE];
    let expected = relight::relit_beauty(&file.film, &factors);

    let out = dir.path("relit.png");
    let run = feny(&[
        "relight",
        exr.to_str().unwrap(),
        "--light",
        "spot=0.2,0.2,1.0",
        "--light",
        "key=off",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", run.stderr);
    assert!(run.stderr.contains("relit 2 light(s)"), "{}", run.stderr);
    let (w, h, bytes) = feny::film::png_out::read_rgb8(&out).expect("png");
    assert_eq!((w, h), (48, 27));
    assert_eq!(bytes, feny::film::encode_rgb8(&expected, file.encoding));
    let (_, _, original) = feny::film::png_out::read_rgb8(&png).expect("png");
    assert_ne!(bytes, original);

    // To an EXR: every light buffer relit, the AOVs unchanged.
    let out_exr = dir.path("relit.exr");
    let run = feny(&[
        "relight",
        exr.to_str().unwrap(),
        "--light",
        "spot=0.2,0.2,1.0",
        "--light",
        "key=off",
        "-o",
        out_exr.to_str().unwrap(),
        "-q",
    ]);
    assert!(run.status.success(), "{}", run.stderr);
    let relit = aov::read_aov(&out_exr).expect("read");
    assert_eq!(relit.film.beauty(), expected);
    assert_eq!(relit.beauty, expected);
    assert_eq!(relit.film.depth, file.film.depth);
}
