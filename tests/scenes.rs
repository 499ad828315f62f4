//! Every scene in `scenes/` through the real binary and the library: it checks, it renders,
//! the output bytes do not depend on the thread count or on packets vs single rays, and the
//! term buffers add up to the image.

mod common;

use common::{TempDir, feny, repo};
use feny::flat::{FlatScene, build_meshes};
use feny::render::{RenderOptions, render};
use glam::Vec3;

fn scene_files() -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(repo().join("scenes"))
        .expect("scenes/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 5,
        "showcase, one per light type, material study"
    );
    files
}

#[test]
fn every_scene_checks_and_renders_identically_with_any_thread_count_and_packet_mode() {
    let dir = TempDir::new("scenes");
    for scene in scene_files() {
        let s = scene.to_str().unwrap();
        let check = feny(&["check", s]);
        assert!(check.status.success(), "{s}: {}", check.stderr);
        assert!(check.stdout.contains(": ok"), "{}", check.stdout);

        let mut outputs = Vec::new();
        for (i, extra) in [
            &["--threads", "1"][..],
            &["--threads", "2"],
            &["--threads", "3", "--no-packets"],
        ]
        .iter()
        .enumerate()
        {
            let out = dir.path(&format!("out{i}.png"));
            let mut args = vec![
                "render",
                s,
                "-o",
                out.to_str().unwrap(),
                "--width",
                "61",
                "--height",
                "37",
                "--spp",
                "2",
                "--quiet",
            ];
            args.extend_from_slice(extra);
            let r = feny(&args);
            assert!(r.status.success(), "{s} {extra:?}: {}", r.stderr);
            outputs.push(std::fs::read(&out).expect("output written"));
        }
        assert!(outputs[0].len() > 100, "{s}: a real PNG");
        assert!(
            outputs.windows(2).all(|w| w[0] == w[1]),
            "{s}: bytes differ between runs"
        );
    }
}

#[test]
fn term_components_add_up_to_the_image_on_every_scene() {
    for path in scene_files() {
        let scene = feny::scene::load(&path).expect("scene loads");
        let mut settings = scene.settings;
        settings.width = 40;
        settings.height = 30;
        settings.samples = 1;
        let meshes = build_meshes(&scene);
        let flat = FlatScene::extract(&scene, &meshes, settings);
        let (film, _) = render(&flat, &RenderOptions::default(), None);
        let beauty = film.beauty();
        let parts: Vec<Vec<Vec3>> = ["background", "emission", "ambient", "diffuse", "specular"]
            .iter()
            .map(|c| film.component(c).expect("component"))
            .collect();
        for (p, b) in beauty.iter().enumerate() {
            let sum: Vec3 = parts.iter().map(|part| part[p]).sum();
            assert!(
                (sum - *b).abs().max_element() <= 1e-5 * b.max_element().max(1.0),
                "{}: pixel {p}: terms {sum} vs image {b}",
                path.display()
            );
        }
        assert!(
            beauty.iter().any(|b| b.max_element() > 0.05),
            "{}: the image is not black",
            path.display()
        );
    }
}

#[test]
fn term_images_are_written_on_request() {
    let dir = TempDir::new("terms");
    let out = dir.path("img.png");
    let prefix = dir.path("img");
    let r = feny(&[
        "render",
        repo().join("scenes/showcase.ron").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--terms",
        prefix.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "20",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    for name in [
        "emission",
        "ambient",
        "diffuse",
        "specular",
        "key.diffuse",
        "sun.specular",
        "spot.ambient",
    ] {
        let p = dir.path(&format!("img.{name}.png"));
        let (w, h, rgb) = feny::film::png_out::read_rgb8(&p).expect("term PNG readable");
        assert_eq!((w, h, rgb.len()), (32, 20, 32 * 20 * 3), "{name}");
    }
}

#[test]
fn summary_line_reports_time_rays_and_throughput() {
    let dir = TempDir::new("summary");
    let out = dir.path("s.png");
    let r = feny(&[
        "render",
        repo().join("scenes/point-light.ron").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--width",
        "20",
        "--height",
        "10",
        "--spp",
        "1",
    ]);
    assert!(r.status.success());
    assert!(
        r.stderr.contains("rendered 20×10 at 1 spp (ray casting)")
            && r.stderr.contains(" 200 rays (")
            && r.stderr.contains("Mrays/s"),
        "{}",
        r.stderr
    );
}
