//! The scenes behind the pictures of `docs/scene-format.md`: every scene in `docs/scenes/`
//! checks and renders, and each picture the page shows exists, is small, and is made by a
//! scene (or a command-line variant of one) listed in [`PICTURES`].
//!
//! To regenerate the textures in `docs/scenes/textures/` and every picture in `docs/images/`
//! that these scenes make:
//!
//! ```text
//! cargo test --release --test docs_scenes -- --ignored regenerate_docs_pictures
//! ```

mod common;

use std::path::{Path, PathBuf};

use common::{feny, repo};

/// Each picture: the scene in `docs/scenes/`, the picture in `docs/images/`, and the extra
/// `feny render` arguments that make it.
const PICTURES: &[(&str, &str, &[&str])] = &[
    ("intro.ron", "intro.png", &[]),
    ("shapes.ron", "shapes.png", &[]),
    ("materials.ron", "materials.png", &[]),
    ("textures.ron", "textures.png", &[]),
    ("uv-mappings.ron", "uv-mappings.png", &[]),
    ("wrap-modes.ron", "wrap-modes.png", &[]),
    ("mip-maps.ron", "mip-maps.png", &[]),
    ("cutouts.ron", "cutouts.png", &[]),
    ("spot-edge.ron", "spot-edge.png", &[]),
    ("includes.ron", "includes.png", &[]),
    ("prefabs.ron", "prefabs.png", &[]),
    ("repeat.ron", "repeat.png", &[]),
    (
        "overrides.ron",
        "overrides-direct.png",
        &["--encoding", "direct"],
    ),
    (
        "overrides.ron",
        "overrides-srgb.png",
        &["--encoding", "srgb"],
    ),
    (
        "overrides.ron",
        "overrides-exposure-1.png",
        &["--encoding", "srgb", "--exposure=-1"],
    ),
];

/// The largest picture kept in the repository (bytes).
const MAX_PICTURE_BYTES: u64 = 100 << 10;

fn docs_scenes() -> PathBuf {
    repo().join("docs/scenes")
}

/// Every `*.ron` directly in `docs/scenes/` (not the included libraries), sorted.
fn scene_files() -> Vec<PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(docs_scenes())
        .expect("docs/scenes/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_docs_scene_checks_and_renders() {
    let files = scene_files();
    assert!(files.len() >= 12, "one scene per feature: {files:?}");
    for path in files {
        let s = path.to_str().expect("utf-8 path");
        let check = feny(&["check", s]);
        assert!(check.status.success(), "{s}: {}", check.stderr);
        assert!(check.stdout.contains(": ok"), "{s}: {}", check.stdout);
        let scene = common::load_file(&path);
        let mut settings = scene.settings;
        settings.width = 24;
        settings.height = 15;
        settings.samples = 1;
        let film = common::render_film(&common::flatten(&scene, settings));
        let beauty = film.beauty();
        assert_eq!(beauty.len(), 24 * 15);
        // Every picture shows something: not one flat colour.
        assert!(
            beauty
                .iter()
                .any(|c| (*c - beauty[0]).abs().max_element() > 0.05),
            "{s}: the render is one flat colour"
        );
    }
}

#[test]
fn every_docs_scene_makes_a_picture_the_page_shows() {
    let page = std::fs::read_to_string(repo().join("docs/scene-format.md")).expect("page");
    for path in scene_files() {
        let name = path.file_name().and_then(|n| n.to_str()).expect("name");
        assert!(
            PICTURES.iter().any(|(scene, _, _)| *scene == name),
            "docs/scenes/{name} makes no picture: add it to PICTURES"
        );
        assert!(
            page.contains(&format!("scenes/{name}")),
            "docs/scene-format.md does not name docs/scenes/{name}"
        );
    }
    for (scene, picture, _) in PICTURES {
        assert!(docs_scenes().join(scene).is_file(), "docs/scenes/{scene}");
        assert!(
            page.contains(&format!("(images/{picture})")),
            "docs/scene-format.md does not show images/{picture}"
        );
        let file = repo().join("docs/images").join(picture);
        let bytes = std::fs::metadata(&file)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
            .len();
        assert!(
            bytes <= MAX_PICTURE_BYTES,
            "{picture}: {bytes} bytes, more than {MAX_PICTURE_BYTES}"
        );
    }
}

/// The textures the scenes use, drawn texel by texel (so they are reproducible).
fn write_textures(dir: &Path) {
    std::fs::create_dir_all(dir).expect("create docs/scenes/textures");
    let save = |name: &str, size: u32, f: &dyn Fn(u32, u32) -> [u8; 4]| {
        let image = image::RgbaImage::from_fn(size, size, |x, y| image::Rgba(f(x, y)));
        image.save(dir.join(name)).expect("write texture");
    };
    let lerp = |a: f32, b: f32, t: f32| (a + (b - a) * t).round().clamp(0.0, 255.0) as u8;
    // A UV test card: red grows with u, green with v (v = 1 is the top row), on an 8 × 8
    // checker, with a white corner marker at uv (0, 1) so flips show.
    save("uv-grid.png", 64, &|x, y| {
        let (u, v) = ((x as f32 + 0.5) / 64.0, 1.0 - (y as f32 + 0.5) / 64.0);
        let dark = ((x / 8) + (y / 8)) % 2 == 0;
        let k = if dark { 0.55 } else { 1.0 };
        if x < 12 && y < 12 {
            return [255, 255, 255, 255];
        }
        [
            lerp(20.0, 255.0 * k, u),
            lerp(20.0, 230.0 * k, v),
            lerp(60.0, 120.0 * k, 0.5),
            255,
        ]
    });
    // Wood: rings around a centre off the image, with a little grain.
    save("wood.png", 64, &|x, y| {
        let (dx, dy) = (x as f32 - 10.0, y as f32 * 0.35 - 40.0);
        let r = (dx * dx + dy * dy).sqrt() + 2.0 * ((y as f32) * 0.7).sin();
        let ring = 0.5 + 0.5 * (r * 0.9).sin();
        [
            lerp(150.0, 95.0, ring),
            lerp(100.0, 58.0, ring),
            lerp(55.0, 30.0, ring),
            255,
        ]
    });
    // Tiles: 4 × 4 tiles with grout; the gloss map is bright on tiles, dark on the grout.
    let grout = |x: u32, y: u32| x % 16 < 2 || y % 16 < 2;
    save("tiles.png", 64, &|x, y| {
        if grout(x, y) {
            [90, 88, 84, 255]
        } else if ((x / 16) + (y / 16)) % 2 == 0 {
            [200, 190, 170, 255]
        } else {
            [60, 90, 130, 255]
        }
    });
    save("tiles-gloss.png", 64, &|x, y| {
        if grout(x, y) {
            [10, 10, 10, 255]
        } else {
            [220, 220, 220, 255]
        }
    });
    // A leaf: an RGBA image, opaque inside a pointed ellipse with a vein, transparent outside.
    save("leaf.png", 64, &|x, y| {
        let (u, v) = ((x as f32 + 0.5) / 32.0 - 1.0, (y as f32 + 0.5) / 32.0 - 1.0);
        let width = 0.55 * (1.0 - v * v).max(0.0);
        if u.abs() > width {
            return [0, 0, 0, 0];
        }
        if u.abs() < 0.04 {
            return [170, 200, 90, 255];
        }
        let t = u.abs() / width.max(1e-3);
        [
            lerp(40.0, 70.0, t),
            lerp(120.0, 160.0, t),
            lerp(30.0, 40.0, t),
            255,
        ]
    });
    // A black and white checker of 8 × 8-texel squares, for the mip-mapping picture.
    save("checker.png", 64, &|x, y| {
        let c = if ((x / 8) + (y / 8)) % 2 == 0 {
            20
        } else {
            235
        };
        [c, c, c, 255]
    });
    // A fence mask without alpha (its red channel cuts out): a diagonal lattice.
    save("fence-mask.png", 64, &|x, y| {
        let on = (x + y) % 16 < 4 || (x + 64 - y) % 16 < 4;
        let c = if on { 255 } else { 0 };
        [c, c, c, 255]
    });
}

#[test]
#[ignore = "writes docs/scenes/textures and docs/images: run by hand to regenerate the pictures"]
fn regenerate_docs_pictures() {
    write_textures(&docs_scenes().join("textures"));
    for (scene, picture, extra) in PICTURES {
        let scene = docs_scenes().join(scene);
        let out = repo().join("docs/images").join(picture);
        let mut args = vec![
            "render",
            scene.to_str().expect("utf-8 path"),
            "-o",
            out.to_str().expect("utf-8 path"),
            "--quiet",
        ];
        args.extend_from_slice(extra);
        let run = feny(&args);
        assert!(run.status.success(), "{picture}: {}", run.stderr);
    }
}
