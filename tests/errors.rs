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
            "unknown field `radus` in `Sphere`, expected `radius`",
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
            "unknown component `Spere`, expected one of `Name`, `Transform`, `Sphere`,",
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
            "`diffuse` of material \"red\" must be a coefficient in [0, 1] (each component a fraction of the light reflected), found (1.8, 0.1, 0.1)",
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
            "`attenuation` of the point light of entity 3 must be finite, non-negative (constant, linear, quadratic) coefficients, found (1, -1, 0)",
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
                &format!(
                    "`half_angle` of the spotlight of entity 3 must be in (0, 90], the angle in degrees between the spot axis and the cone's mantle, found {angle}"
                ),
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
            "`direction` of the directional light of entity 3 must be a finite direction of non-zero length, found (0, 0, 0)",
        ],
    );
}

#[test]
fn nan_value() {
    let e = fails("nan", "radius: 1", "radius: NaN");
    assert_has(
        &e,
        &[
            "s.ron:6:25",
            "`radius` of the sphere of entity 2 must be a finite number > 0, found NaN",
        ],
    );
    let e = fails(
        "nan_position",
        "position: (1, 2, 3)",
        "position: (1, NaN, 3)",
    );
    assert_has(
        &e,
        &[
            "s.ron:7:31",
            "`position` of the point light of entity 3 must be a finite vector (no NaN or infinity), found (1, NaN, 3)",
        ],
    );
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
    assert_has(
        &r.stderr,
        &[
            "s.ron:6:25",
            "`radius` of the sphere of entity 2 must be a finite number > 0, found -1",
        ],
    );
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
            "a second light is named \"lamp\" (entity 3 is too)",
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
            "entity 4 has a Material but no shape",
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
            "Error: expected a vector `(x, y, z)`",
            "Help: a vector has three components, one per axis: the same value on every axis is `(2, 2, 2)`",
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

/// The `Error:` line and the `Help:` line of a report (without the frame), or "".
fn error_and_help(stderr: &str) -> (String, String) {
    let error = stderr
        .lines()
        .find_map(|l| l.strip_prefix("Error: "))
        .unwrap_or("")
        .to_owned();
    let help = stderr
        .lines()
        .find_map(|l| l.split_once("Help: ").map(|(_, h)| h))
        .unwrap_or("")
        .to_owned();
    (error, help)
}

#[test]
fn a_bad_value_names_its_field_and_its_entity() {
    // Named: the entity is called by its Name.
    let (from, to) = (
        "[Sphere(radius: 1)",
        "[Name(\"ball\"), Sphere(radius: -0.3)",
    );
    let e = fails("named_value", from, to);
    assert_has(&e, &[&at(from, to, "-0.3")]);
    assert_eq!(
        error_and_help(&e).0,
        "`radius` of sphere \"ball\" must be a finite number > 0, found -0.3"
    );
    // Unnamed: by its 1-based position; a Transform is something the entity has.
    let (from, to) = (
        "[Sphere(radius: 1)",
        "[Sphere(), Transform(scale: (1, 0, 1))",
    );
    let e = fails("unnamed_value", from, to);
    assert_has(&e, &[&at(from, to, "(1, 0, 1)")]);
    assert_eq!(
        error_and_help(&e).0,
        "`scale` of the transform of entity 2 must be finite with no zero component, found (1, 0, 1)"
    );
    // Settings and the scene's own fields.
    let e = fails(
        "setting",
        "width: 8, height: 8",
        "width: 8, height: 8, fps: 0",
    );
    assert_eq!(
        error_and_help(&e).0,
        "setting `fps` must be a finite number > 0, found 0"
    );
}

#[test]
fn a_second_component_names_the_entity_by_name_and_position() {
    let (from, to) = (
        "[Sphere(radius: 1), Material(\"red\")]",
        "[Name(\"ball\"), Sphere(radius: 1), Transform(), Transform()]",
    );
    let e = fails("second_transform", from, to);
    let src = BASE.replacen(from, to, 1);
    let second = src.rfind("Transform()").expect("second transform");
    assert_has(&e, &[&location("s.ron", &src, second)]);
    assert_eq!(
        error_and_help(&e),
        (
            "entity 2 (\"ball\") has a second Transform".into(),
            "an entity has at most one of each; make another entity".into()
        )
    );
}

#[test]
fn messages_name_no_rust_type() {
    let cases = [
        ("eye: (0, 1, 5)", "eye: 5", "expected a vector `(x, y, z)`"),
        (
            "eye: (0, 1, 5)",
            "eye: (0, 1)",
            "expected a vector `(x, y, z)`, found 2 values",
        ),
        (
            "settings: (width: 8, height: 8)",
            "settings: 8",
            "expected `(` and the fields of `settings`",
        ),
        (
            "position: (1, 2, 3))",
            "position: (1, 2, 3)), Animation(light: 1)",
            "expected `(` and the fields of the light's tracks",
        ),
        (
            "position: (1, 2, 3))",
            "position: (1, 2, 3)), Animation(light: (dim: 1))",
            "unknown field `dim` in the light's tracks, expected one of `position`, `direction`, `axis`, `half_angle`, `ambient`, `diffuse`, `specular`, `intensity` or `attenuation`",
        ),
        (
            "settings: (",
            "settings: (mode: Trace, specular: Blin, ",
            "unknown specular model `Blin`, expected one of `Phong` or `BlinnPhong`",
        ),
        (
            "PointLight(position: (1, 2, 3))",
            "PointLight()",
            "missing field `position` in `PointLight`",
        ),
    ];
    for (from, to, message) in cases {
        let e = fails("type_names", from, to);
        assert_eq!(error_and_help(&e).0, message, "{to}");
        for rust in [
            "Vec3",
            "Settings",
            "Tracks",
            "SpecularModel",
            "struct",
            "enum",
        ] {
            assert!(!e.contains(rust), "`{rust}` in:\n{e}");
        }
    }
}

#[test]
fn words_from_other_renderers_get_the_feny_word() {
    let cases = [
        // (from, to, the foreign word, help)
        (
            "Material(\"red\")",
            "Transform(rotate: (0, 45, 0))",
            "rotate",
            "did you mean `rotation`?",
        ),
        (
            "Material(\"red\")",
            "Material(color: (1, 0, 0))",
            "color",
            "did you mean `diffuse`?",
        ),
        (
            "Material(\"red\")",
            "Material(pigment: (1, 0, 0))",
            "pigment",
            "did you mean `diffuse`?",
        ),
        (
            "Material(\"red\")",
            "Material(base_color: (1, 0, 0))",
            "base_color",
            "did you mean `diffuse`?",
        ),
        (
            "Material(\"red\")",
            "Material(Emission: (1, 0, 0))",
            "Emission",
            "did you mean `emission`?",
        ),
        (
            "Material(\"red\")",
            "Material(Roughness: 0.5)",
            "Roughness",
            "did you mean `shininess`? (feny uses a Phong exponent: a smooth surface has a high `shininess`)",
        ),
        (
            "Material(\"red\")",
            "Material(finish: 1)",
            "finish",
            "POV-Ray's `finish` settings are Material fields here: `ambient`, `diffuse`, `specular`, `shininess`, `reflectivity`",
        ),
        (
            "Sphere(radius: 1)",
            "Sphere(radius: 1, rotate: (0, 1, 0))",
            "rotate",
            "an entity is moved, turned and sized by its own `Transform(translation: …, rotation: …, scale: …)`",
        ),
        (
            "eye: (0, 1, 5)",
            "location: (0, 1, 5)",
            "location",
            "did you mean `eye`?",
        ),
        (
            "target: (0, 0, 0)",
            "look_at: (0, 0, 0)",
            "look_at",
            "did you mean `target`?",
        ),
        (
            "target: (0, 0, 0)",
            "target: (0, 0, 0), angle: 30",
            "angle",
            "did you mean `fov`? (feny's `fov` is the full vertical angle in degrees)",
        ),
        (
            "position: (1, 2, 3)",
            "location: (1, 2, 3)",
            "location",
            "did you mean `position`?",
        ),
        (
            "position: (1, 2, 3)",
            "position: (1, 2, 3), colour: (1, 1, 1)",
            "colour",
            "did you mean `diffuse`? (a light's colour is its `diffuse` intensity, and `specular` for highlights)",
        ),
        (
            "PointLight(position: (1, 2, 3))",
            "light_source(position: (1, 2, 3))",
            "light_source",
            "did you mean `PointLight`?",
        ),
        (
            "PointLight(position: (1, 2, 3))",
            "SpotLight(position: (1, 2, 3), axis: (0, -1, 0), angle: 20)",
            "angle",
            "did you mean `half_angle`? (the angle in degrees between the axis and the cone's edge)",
        ),
        (
            "Material(\"red\")",
            "pigment(diffuse: (1, 0, 0))",
            "pigment",
            "did you mean `Material`? (write the surface as `Material(diffuse: (r, g, b), …)`)",
        ),
    ];
    for (from, to, word, help) in cases {
        let e = fails("foreign", from, to);
        assert_has(&e, &[&at(from, to, word)]);
        assert_eq!(error_and_help(&e).1, help, "{to}:\n{e}");
    }
}

#[test]
fn a_pov_ray_scale_without_a_colon_is_explained() {
    let (from, to) = ("Material(\"red\")", "Transform(scale 5)");
    let e = fails("scale_5", from, to);
    assert_has(&e, &[&at(from, to, "5)]")]);
    assert_eq!(
        error_and_help(&e),
        (
            "expected `:` after the field name `scale`".into(),
            "fields are written `name: value`, e.g. `scale: (5, 5, 5)`".into()
        )
    );
}

#[test]
fn an_unclosed_block_comment_is_reported_where_it_opens() {
    let (from, to) = (
        "[PointLight(position: (1, 2, 3))],",
        "[PointLight(position: (1, 2, 3))], /* a light /* and a nested */ note\n",
    );
    let e = fails("unclosed", from, to);
    assert_has(&e, &[&at(from, to, "/* a light")]);
    assert_eq!(
        error_and_help(&e),
        (
            "this block comment is never closed".into(),
            "close it with `*/`; block comments nest, so each `/*` inside it needs its own `*/`"
                .into()
        )
    );
}
