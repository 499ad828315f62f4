//! Bad input against the real binary: each case gets its exact message with file, line and
//! column, a non-zero exit, and no output file is created or overwritten.

mod common;

use common::{TempDir, feny, location};

const BASE: &str = r#"(
    settings: (width: 8, height: 8),
    materials: { "red": (diffuse: (0.8, 0.1, 0.1)) },
    entities: [
        [Camera(eye: (0, 1, 5), target: (0, 0, 0))],
        [Sphere(radius: 1), Material("red")],
        [PointLight(position: (1, 2, 3))],
    ],
)"#;

/// `s.ron:LINE:COLUMN` of the first occurrence of `needle` in `BASE` with `from` → `to`
/// (columns count characters from 1, as editors do).
fn at(from: &str, to: &str, needle: &str) -> String {
    let src = BASE.replacen(from, to, 1);
    let offset = src.find(needle).expect("needle in the edited scene");
    location("s.ron", &src, offset)
}

/// Renders `BASE` with `from` replaced by `to`, expects failure and returns stderr.
fn fails(name: &str, from: &str, to: &str) -> String {
    assert!(
        BASE.contains(from),
        "test setup: `{from}` not in the base scene"
    );
    let dir = TempDir::new(name);
    let scene = dir.write("s.ron", &BASE.replacen(from, to, 1));
    let out = dir.path("out.png");
    let result = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!result.status.success(), "{name}: should fail");
    assert_eq!(result.status.code(), Some(1), "{name}: exit code");
    assert!(!out.exists(), "{name}: no output file may be created");
    assert!(
        dir.is_empty_but("s.ron"),
        "{name}: no temporary file may be left"
    );
    result.stderr
}

fn assert_has(stderr: &str, parts: &[&str]) {
    for p in parts {
        assert!(stderr.contains(p), "expected `{p}` in:\n{stderr}");
    }
}

#[test]
fn the_base_scene_renders() {
    let dir = TempDir::new("base");
    let scene = dir.write("s.ron", BASE);
    let out = dir.path("out.png");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(out.exists());
}

#[test]
fn ron_syntax_error() {
    let (from, to) = ("(0, 1, 5), target", "(0, 1, 5) target");
    let e = fails("syntax", from, to);
    assert_has(&e, &[&at(from, to, "target"), "Expected", "missing comma"]);
}

#[test]
fn unknown_field_suggests_the_nearest() {
    let e = fails("field", "radius: 1", "radius: 1, radus: 2");
    assert_has(
        &e,
        &[
            "s.ron:6:28",
            "Unexpected field named `radus` in `Sphere`",
            "did you mean `radius`?",
        ],
    );
}

#[test]
fn unknown_component_suggests_the_nearest() {
    let e = fails("component", "Sphere(", "Spere(");
    assert_has(
        &e,
        &[
            "s.ron:6:10",
            "Unexpected variant named `Spere`",
            "did you mean `Sphere`?",
        ],
    );
}

#[test]
fn wrong_type() {
    let e = fails("type", "radius: 1", "radius: \"big\"");
    assert_has(
        &e,
        &[
            &at("radius: 1", "radius: \"big\"", "\"big\""),
            "Expected float",
            "expected a number here",
        ],
    );
}

#[test]
fn unknown_material_name() {
    let e = fails("material", "Material(\"red\")", "Material(\"rde\")");
    assert_has(
        &e,
        &[
            "s.ron:6:38",
            "unknown material \"rde\"",
            "did you mean \"red\"?",
        ],
    );
}

#[test]
fn coefficient_outside_unit_interval() {
    let e = fails("coefficient", "(0.8, 0.1, 0.1)", "(1.8, 0.1, 0.1)");
    assert_has(
        &e,
        &[
            "s.ron:3:35",
            "coefficient (1.8, 0.1, 0.1) is outside [0, 1]",
        ],
    );
}

#[test]
fn negative_attenuation() {
    let e = fails(
        "attenuation",
        "position: (1, 2, 3)",
        "position: (1, 2, 3), attenuation: (1, -1, 0)",
    );
    assert_has(
        &e,
        &[
            "s.ron:7:55",
            "attenuation (1, -1, 0) must have finite, non-negative",
        ],
    );
}

#[test]
fn half_angle_outside_range() {
    for angle in ["120", "0"] {
        let from = "PointLight(position: (1, 2, 3))";
        let to = format!("SpotLight(position: (1, 2, 3), axis: (0, -1, 0), half_angle: {angle})");
        let e = fails("half_angle", from, &to);
        assert_has(
            &e,
            &[
                &at(from, &to, &format!("{angle})]")),
                &format!("half_angle {angle} is outside (0, 90]"),
            ],
        );
    }
}

#[test]
fn zero_length_direction() {
    let e = fails(
        "direction",
        "PointLight(position: (1, 2, 3))",
        "DirectionalLight(direction: (0, 0, 0))",
    );
    assert_has(
        &e,
        &[
            "s.ron:7:38",
            "direction (0, 0, 0) must be finite and of non-zero length",
        ],
    );
}

#[test]
fn nan_value() {
    let e = fails("nan", "radius: 1", "radius: NaN");
    assert_has(&e, &["s.ron:6:25", "NaN must be a finite number > 0"]);
    let e = fails(
        "nan_position",
        "position: (1, 2, 3)",
        "position: (1, NaN, 3)",
    );
    assert_has(&e, &["s.ron:7:31", "is not a finite vector"]);
}

#[test]
fn missing_camera() {
    let e = fails("camera", "[Camera(eye: (0, 1, 5), target: (0, 0, 0))],", "");
    assert_has(
        &e,
        &[
            "s.ron:4:5",
            "the scene has no camera",
            "add an entity such as",
        ],
    );
}

#[test]
fn resolution_too_large_to_allocate() {
    let e = fails(
        "huge",
        "width: 8, height: 8",
        "width: 100000, height: 100000",
    );
    assert_has(
        &e,
        &[
            "s.ron:2:16",
            "resolution 100000 × 100000",
            "too large to allocate",
        ],
    );
    let e = fails("empty", "width: 8", "width: 0");
    assert_has(&e, &["s.ron:2:16", "resolution 0 × 8 is empty"]);
}

#[test]
fn too_large_override_on_the_command_line() {
    let dir = TempDir::new("override");
    let scene = dir.write("s.ron", BASE);
    let out = dir.path("out.png");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--width",
        "70000",
        "--height",
        "70000",
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert_has(&r.stderr, &["too large to allocate", "--width/--height"]);
    assert!(!out.exists());
}

#[test]
fn an_existing_output_is_not_clobbered_by_a_failed_render() {
    let dir = TempDir::new("clobber");
    let scene = dir.write("s.ron", &BASE.replace("radius: 1", "radius: -1"));
    let out = dir.write("out.png", "previous image");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert_has(&r.stderr, &["s.ron:6:25", "-1 must be a finite number > 0"]);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "previous image");
}

#[test]
fn missing_scene_file() {
    let dir = TempDir::new("missing");
    let r = feny(&["check", dir.path("nope.ron").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(1));
    assert_has(&r.stderr, &["nope.ron: cannot read the scene file"]);
}

#[test]
fn a_missing_output_folder_is_created() {
    let dir = TempDir::new("folder");
    let scene = dir.write("s.ron", BASE);
    let out = dir.path("no/such/folder/out.png");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(out.is_file());
}

#[test]
fn second_shape_on_one_entity() {
    let e = fails(
        "two_shapes",
        "[Sphere(radius: 1), ",
        "[Sphere(radius: 1), Cuboid(), ",
    );
    assert_has(&e, &["s.ron:6:29", "already has a shape (Sphere)"]);
}

#[test]
fn bad_mesh_file_is_located() {
    let dir = TempDir::new("mesh");
    dir.write("m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    let scene = dir.write(
        "s.ron",
        &BASE.replace("Sphere(radius: 1)", "Mesh(file: \"m.obj\")"),
    );
    let out = dir.path("out.png");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert_has(
        &r.stderr,
        &[
            "m.obj:4:7",
            "face corner `4` does not name one of the 3 vertices",
        ],
    );
    assert!(!out.exists());
    let scene = dir.write(
        "s2.ron",
        &BASE.replace("Sphere(radius: 1)", "Mesh(file: \"none.obj\")"),
    );
    let r = feny(&["check", scene.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(1));
    assert_has(&r.stderr, &["s2.ron:6:10", "none.obj` not found"]);
}

#[test]
fn two_lights_with_one_name() {
    let from = "[PointLight(position: (1, 2, 3))],";
    let to = "[Name(\"lamp\"), PointLight(position: (1, 2, 3))],\n        [Name(\"lamp\"), DirectionalLight(direction: (0, -1, 0))],";
    let e = fails("light_names", from, to);
    let src = BASE.replacen(from, to, 1);
    let second = src.rfind("Name(\"lamp\")").expect("second name");
    assert_has(
        &e,
        &[
            &location("s.ron", &src, second),
            "a second light is named \"lamp\" (entity 2 is too)",
        ],
    );
}

#[test]
fn material_without_a_shape() {
    let from = "[PointLight(position: (1, 2, 3))],";
    let to = "[PointLight(position: (1, 2, 3))],\n        [Material(\"red\")],";
    let e = fails("material_alone", from, to);
    let src = BASE.replacen(from, to, 1);
    let at = src.rfind("Material(\"red\")").expect("material");
    assert_has(
        &e,
        &[
            &location("s.ron", &src, at),
            "entity 3 has a Material but no shape",
        ],
    );
}

#[test]
fn a_number_where_a_vector_belongs() {
    let (from, to) = ("position: (1, 2, 3)", "position: 2");
    let e = fails("vector", from, to);
    assert_has(
        &e,
        &[
            &at(from, to, "2)]"),
            "Expected opening `(` for struct `Vec3`",
            "vectors and colours are written as tuples",
        ],
    );
}

#[test]
fn a_closed_stdout_stops_feny_quietly() {
    // `feny check s.ron | head -1`: the reader goes away before feny writes. feny must neither
    // panic nor report an error.
    let dir = TempDir::new("pipe");
    let scene = dir.write("s.ron", BASE);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_feny"))
        .args(["check", scene.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run feny");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("feny finishes");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
