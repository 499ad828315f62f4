//! Every scene in `scenes/` through the real binary and the library: it checks, it renders,
//! the output bytes do not depend on the thread count or on packets vs single rays, and the
//! term buffers add up to the image.

mod common;

use common::{TempDir, feny, repo};
use glam::Vec3;

fn scene_files() -> Vec<std::path::PathBuf> {
    let files = common::scene_files();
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
        let film = common::render_film(&common::flatten(&scene, settings));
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

fn render_text(src: &str, dir: &TempDir) -> feny::film::Film {
    // Written to a file so mesh paths resolve next to it.
    let scene = common::load_file(&dir.write("edge.ron", src));
    common::render_film(&common::flatten(&scene, scene.settings))
}

#[test]
fn a_scene_with_only_a_camera_renders_its_background() {
    let dir = TempDir::new("empty");
    let film = render_text(
        r#"(settings: (width: 9, height: 5, background: (0.1, 0.2, 0.3)),
            entities: [[Camera()]])"#,
        &dir,
    );
    assert!(film.beauty().iter().all(|p| *p == Vec3::new(0.1, 0.2, 0.3)));
    assert!(film.depth.iter().all(|d| d.is_infinite()));
}

#[test]
fn degenerate_and_single_triangle_meshes_render_without_nan() {
    let dir = TempDir::new("degenerate");
    // Every face of `flat.obj` has zero area; `one.obj` is a single triangle.
    dir.write("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n");
    dir.write("one.obj", "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n");
    let film = render_text(
        r#"(settings: (width: 16, height: 12, mode: Trace),
            entities: [
                [Camera(eye: (0, 0, 4), target: (0, 0, 0))],
                [Mesh(file: "flat.obj")],
                [Mesh(file: "one.obj"), Material(reflectivity: (0.5, 0.5, 0.5))],
                [PointLight(position: (0, 0, 3))],
            ])"#,
        &dir,
    );
    let beauty = film.beauty();
    assert!(
        beauty.iter().all(|p| p.is_finite()),
        "no NaN or infinity in the image"
    );
    let hits = film.depth.iter().filter(|d| d.is_finite()).count();
    assert!(
        hits > 10 && hits < 16 * 12,
        "the single triangle covers part of the image: {hits}"
    );
    // Camera rays along the axes (direction components exactly 0) hit the triangle's centre.
    let centre = film.depth[6 * 16 + 8];
    assert!((centre - 4.0).abs() < 0.01, "depth at the centre {centre}");
}

#[test]
fn degenerate_triangles_are_skipped_with_a_warning() {
    let dir = TempDir::new("warn");
    dir.write("m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 2\n");
    let scene = dir.write(
        "s.ron",
        r#"(settings: (width: 4, height: 4), entities: [[Camera()], [Mesh(file: "m.obj")]])"#,
    );
    let out = dir.path("o.png");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("m.obj: skipped 1 degenerate (zero-area) triangle"),
        "{}",
        r.stderr
    );
}
