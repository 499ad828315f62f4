//! Authoring fixes: `--encoding` and `--exposure` on `feny render`, `feny check`'s warning
//! about reflection and refraction in `Cast` mode, `Material()` with every field at its
//! default, and a material name written twice in one `materials` map.

mod common;

use std::path::Path;

use common::{TempDir, feny};

const SCENE: &str = r#"(
    settings: (width: 12, height: 8),
    entities: [
        [Camera(eye: (0, 0, 4), target: (0, 0, 0))],
        [Sphere(radius: 1), Material(diffuse: (0.6, 0.3, 0.2), specular: (1, 1, 1), shininess: 8)],
        [PointLight(position: (2, 2, 4))],
    ],
)"#;

fn render(dir: &TempDir, scene: &str, out: &str, extra: &[&str]) -> std::path::PathBuf {
    let scene = dir.write("s.ron", scene);
    let out = dir.path(out);
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "-q",
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let run = feny(&args);
    assert!(run.status.success(), "{}", run.stderr);
    out
}

#[test]
fn encoding_on_the_command_line_is_the_scene_setting() {
    let dir = TempDir::new("encoding-override");
    let srgb_scene = SCENE.replace("height: 8", "height: 8, encoding: Srgb");
    let from_file = std::fs::read(render(&dir, &srgb_scene, "file.png", &[])).unwrap();
    let from_flag =
        std::fs::read(render(&dir, SCENE, "flag.png", &["--encoding", "srgb"])).unwrap();
    let direct = std::fs::read(render(
        &dir,
        &srgb_scene,
        "direct.png",
        &["--encoding", "direct"],
    ))
    .unwrap();
    assert_eq!(from_flag, from_file);
    assert_ne!(direct, from_file, "the encodings differ on this scene");
    assert_eq!(
        direct,
        std::fs::read(render(&dir, SCENE, "plain.png", &[])).unwrap()
    );
}

fn exr(path: &Path) -> Vec<f32> {
    image::open(path).expect("EXR").to_rgb32f().into_raw()
}

#[test]
fn exposure_multiplies_radiance_by_two_to_the_stops() {
    let dir = TempDir::new("exposure");
    let plain = exr(&render(&dir, SCENE, "plain.exr", &[]));
    let brighter = exr(&render(&dir, SCENE, "up.exr", &["--exposure", "1"]));
    let darker = exr(&render(&dir, SCENE, "down.exr", &["--exposure=-2"]));
    assert!(plain.iter().any(|&c| c > 0.0));
    for ((p, b), d) in plain.iter().zip(&brighter).zip(&darker) {
        assert_eq!(*b, p * 2.0);
        assert_eq!(*d, p * 0.25);
    }
    // The file setting is the same, and 0 changes nothing.
    let in_file = SCENE.replace("height: 8", "height: 8, exposure: 1");
    assert_eq!(exr(&render(&dir, &in_file, "file.exr", &[])), brighter);
    assert_eq!(
        exr(&render(&dir, SCENE, "zero.exr", &["--exposure", "0"])),
        plain
    );
}

#[test]
fn an_exposure_out_of_range_is_refused() {
    let dir = TempDir::new("exposure-range");
    let scene = dir.write("s.ron", SCENE);
    let out = dir.path("a.png");
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--exposure",
        "40",
    ]);
    assert_eq!(run.status.code(), Some(1));
    assert_eq!(
        run.stderr,
        "error: --exposure: exposure 40 is outside [-32, 32] stops\n"
    );
    let (message, _) = error_of(&SCENE.replace("height: 8", "height: 8, exposure: inf"));
    assert!(
        message.contains("exposure inf is outside [-32, 32] stops"),
        "{message}"
    );
}

#[test]
fn check_warns_about_reflection_and_refraction_in_cast_mode() {
    let dir = TempDir::new("check-cast-warning");
    let src = r#"(
    materials: {
        "glass": (transparency: (0.9, 0.9, 0.9)),
        "matte": (diffuse: (0.5, 0.5, 0.5)),
    },
    entities: [
        [Camera()],
        [Sphere(), Material("glass")],
        [Sphere(), Material("matte")],
        [Sphere(), Material(reflectivity: (0.5, 0.5, 0.5), transparency: (0.1, 0.1, 0.1))],
    ],
)"#;
    let scene = dir.write("s.ron", src);
    let run = feny(&["check", scene.to_str().unwrap()]);
    assert!(run.status.success(), "{}", run.stderr);
    let hint = "which ray casting ignores (the scene's mode is Cast); set `mode: Trace` in its settings or render with --mode trace";
    assert_eq!(
        run.stderr,
        format!(
            "warning: material \"glass\" has transparency, {hint}\n\
             warning: the material of entity 3 has reflectivity and transparency, {hint}\n"
        )
    );
    // In Trace mode the same scene has nothing to warn about.
    let traced = dir.write(
        "t.ron",
        &src.replace(
            "(\n    materials",
            "(\n    settings: (mode: Trace),\n    materials",
        ),
    );
    let run = feny(&["check", traced.to_str().unwrap()]);
    assert!(run.status.success(), "{}", run.stderr);
    assert_eq!(run.stderr, "");
}

fn error_of(src: &str) -> (String, String) {
    match feny::scene::load_str(Path::new("test.ron"), src.to_string()) {
        Ok(_) => panic!("scene should fail:\n{src}"),
        Err(e) => (e.to_string(), e.report()),
    }
}

#[test]
fn empty_material_parentheses_give_the_default_material() {
    let scene = common::load_text(
        r#"(entities: [[Camera()], [Sphere(), Material()], [Sphere(), Material(diffuse: (1, 0, 0))]])"#,
    );
    let materials: Vec<feny::scene::Material> = scene
        .world
        .query::<&feny::scene::Material>()
        .iter()
        .copied()
        .collect();
    assert_eq!(materials.len(), 2);
    assert!(materials.contains(&feny::scene::Material::default()));
}

#[test]
fn a_material_name_written_twice_in_one_map_is_a_located_error() {
    let src = "(\n    materials: {\n        \"red\": (diffuse: (1, 0, 0)),\n        \"blue\": (diffuse: (0, 0, 1)),\n        \"red\": (diffuse: (0, 1, 0)),\n    },\n    entities: [[Camera()]],\n)";
    let (message, _) = error_of(src);
    assert_eq!(
        message,
        "test.ron:5:10: the material \"red\" is defined twice in this `materials` map"
    );
}
