//! Includes, prefabs and repetition: exact entities and values, located errors for each misuse,
//! and `scenes/gallery.ron` (25 lines) against its hand-expanded twin.

mod common;

use std::path::Path;

use common::{TempDir, feny, load_file, load_text, location, repo};
use feny::scene::{
    Camera, Cuboid, DirectionalLight, EntityIndex, Mesh, Name, Plane, PointLight, Scene, Sphere,
    SpotLight, Transform, Triangle,
};
use glam::Vec3;

/// An entity's shape component, whichever kind it is.
#[derive(Debug, Clone, PartialEq)]
enum Shape {
    Sphere(Sphere),
    Plane(Plane),
    Cuboid(Cuboid),
    Triangle(Triangle),
    Mesh(Mesh),
}

/// An entity's light component, whichever kind it is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Light {
    Point(PointLight),
    Directional(DirectionalLight),
    Spot(SpotLight),
}

/// Each entity in file order: (name, shape, transform, material, light).
type Row = (
    Option<String>,
    Option<Shape>,
    Option<Transform>,
    Option<feny::scene::Material>,
    Option<Light>,
);

fn rows(scene: &Scene) -> Vec<Row> {
    let mut out: Vec<(u32, Row)> = Vec::new();
    for entity in scene.world.iter() {
        let (Some(index), false) = (entity.get::<&EntityIndex>(), entity.has::<Camera>()) else {
            continue;
        };
        let shape = None
            .or_else(|| entity.get::<&Sphere>().map(|s| Shape::Sphere(*s)))
            .or_else(|| entity.get::<&Plane>().map(|s| Shape::Plane(*s)))
            .or_else(|| entity.get::<&Cuboid>().map(|s| Shape::Cuboid(*s)))
            .or_else(|| entity.get::<&Triangle>().map(|s| Shape::Triangle(*s)))
            .or_else(|| entity.get::<&Mesh>().map(|s| Shape::Mesh((*s).clone())));
        let light = None
            .or_else(|| entity.get::<&PointLight>().map(|l| Light::Point(*l)))
            .or_else(|| {
                entity
                    .get::<&DirectionalLight>()
                    .map(|l| Light::Directional(*l))
            })
            .or_else(|| entity.get::<&SpotLight>().map(|l| Light::Spot(*l)));
        let row = (
            entity.get::<&Name>().map(|n| n.0.clone()),
            shape,
            entity.get::<&Transform>().map(|t| *t),
            feny::scene::material_of(&scene.world, entity.entity()),
            light,
        );
        out.push((index.0, row));
    }
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

const CAMERA: &str = "[Camera(eye: (0, 1, 5), target: (0, 0, 0))]";

/// A scene with a camera and the given top-level text and entities.
fn scene(top: &str, entities: &str) -> String {
    format!("(\n{top}\nentities: [\n{CAMERA},\n{entities}\n],\n)\n")
}

/// The error a scene text gives, as (display line, rendered report).
fn error_of(src: &str) -> (String, String) {
    match feny::scene::load_str(Path::new("test.ron"), src.to_string()) {
        Ok(_) => panic!("scene should fail:\n{src}"),
        Err(e) => (e.to_string(), e.report()),
    }
}

// --- the gallery -------------------------------------------------------------------------

fn hand_expanded() -> Option<std::path::PathBuf> {
    let p = repo().join("../shared/anchors/povray/gallery.ron");
    p.is_file().then_some(p)
}

#[test]
fn gallery_is_at_most_25_lines_and_has_the_twins_entities() {
    let text = std::fs::read_to_string(repo().join("scenes/gallery.ron")).expect("gallery");
    assert!(text.lines().count() <= 25, "{} lines", text.lines().count());
    let scene = load_file(&repo().join("scenes/gallery.ron"));
    let rows = rows(&scene);
    let count = |f: &dyn Fn(&Row) -> bool| rows.iter().filter(|r| f(r)).count();
    assert_eq!(rows.len(), 62);
    assert_eq!(count(&|r| matches!(r.1, Some(Shape::Sphere(_)))), 40);
    assert_eq!(count(&|r| matches!(r.1, Some(Shape::Cuboid(_)))), 16);
    assert_eq!(count(&|r| matches!(r.1, Some(Shape::Plane(_)))), 2);
    assert_eq!(count(&|r| r.4.is_some()), 4);
    // Every fifth sphere is a mirror.
    let mirrors: Vec<usize> = rows
        .iter()
        .filter(|r| matches!(r.1, Some(Shape::Sphere(_))))
        .enumerate()
        .filter(|(_, r)| r.3.is_some_and(|m| m.reflectivity == Vec3::splat(0.7)))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(mirrors, [0, 5, 10, 15, 20, 25, 30, 35]);
}

/// The hand-expanded file writes 5 significant digits; the spiral is computed exactly, so
/// positions agree to that precision and every other value exactly.
#[test]
#[cfg_attr(
    not(feny_shared_povray),
    ignore = "needs ../shared/anchors/povray/gallery.ron, which is not beside the repository"
)]
fn gallery_matches_the_hand_expanded_twin_value_for_value() {
    let Some(twin) = hand_expanded() else {
        eprintln!("SKIPPED: the hand-expanded gallery twin is not present in this checkout");
        return;
    };
    let ours = rows(&load_file(&repo().join("scenes/gallery.ron")));
    let theirs = rows(&load_file(&twin));
    assert_eq!(ours.len(), theirs.len());
    for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        assert_eq!(a.0, b.0, "entity {i}: name");
        assert_eq!(a.1, b.1, "entity {i}: shape");
        assert_eq!(a.3, b.3, "entity {i}: material");
        assert_eq!(a.4, b.4, "entity {i}: light");
        match (a.2, b.2) {
            (Some(x), Some(y)) => {
                assert_eq!(x.rotation, y.rotation, "entity {i}");
                assert_eq!(x.scale, y.scale, "entity {i}");
                let d = (x.translation - y.translation).abs();
                // 5 significant digits: half a unit in the 5th digit of the larger coordinate.
                let tol = 0.5e-4 * x.translation.abs().max_element().max(1.0);
                assert!(
                    d.max_element() <= tol,
                    "entity {i}: {} vs {}",
                    x.translation,
                    y.translation
                );
            }
            (x, y) => assert_eq!(x, y, "entity {i}: transform"),
        }
    }
}

/// Renders `path` at a small size and returns the 8-bit image.
fn small_render(path: &Path, width: u32, height: u32) -> Vec<u8> {
    let scene = load_file(path);
    let mut settings = scene.settings;
    settings.width = width;
    settings.height = height;
    let film = common::render_film(&common::flatten(&scene, settings));
    film.beauty_rgb8(settings.encoding).into_owned()
}

#[test]
#[cfg_attr(
    not(feny_shared_povray),
    ignore = "needs ../shared/anchors/povray/gallery.ron, which is not beside the repository"
)]
fn gallery_renders_the_same_image_as_the_hand_expanded_twin() {
    let Some(twin) = hand_expanded() else {
        eprintln!("SKIPPED: the hand-expanded gallery twin is not present in this checkout");
        return;
    };
    let (w, h) = (192, 108);
    let ours = small_render(&repo().join("scenes/gallery.ron"), w, h);
    let theirs = small_render(&twin, w, h);
    let differing: Vec<(usize, u8, u8)> = ours
        .iter()
        .zip(&theirs)
        .enumerate()
        .filter(|(_, (a, b))| a != b)
        .map(|(i, (a, b))| (i, *a, *b))
        .collect();
    // The twin rounds positions to 5 digits: sphere edges move by < 1e-4 units, which shifts
    // some 8-bit values by one level (35 of 62208 channels when this was written), no more.
    let worst = differing
        .iter()
        .map(|(_, a, b)| a.abs_diff(*b))
        .max()
        .unwrap_or(0);
    assert!(
        worst <= 1,
        "a channel differs by {worst} levels: {differing:?}"
    );
    assert!(
        differing.len() * 1000 <= ours.len(),
        "{} of {} channels differ",
        differing.len(),
        ours.len()
    );
}

/// Positions of the first, a middle and the last sphere and of two boxes, copied from the
/// hand-expanded twin (so this check needs no other checkout).
#[test]
fn gallery_matches_committed_values_from_the_twin() {
    let rows = rows(&load_file(&repo().join("scenes/gallery.ron")));
    let at = |i: usize| rows[i].2.expect("transform").translation;
    let close = |a: Vec3, b: Vec3| (a - b).abs().max_element() <= 0.5e-4 * b.abs().max_element();
    // rows: floor, wall, 40 spheres, 16 boxes, 4 lights.
    for (i, twin) in [
        (2, Vec3::new(-1.2, 0.35, 2.0)),
        (3, Vec3::new(-1.168, 0.475, 2.5729)),
        (12, Vec3::new(-2.0551, 0.35, 0.36315)),
        (15, Vec3::new(-2.2071, 0.4125, 4.0795)),
        (41, Vec3::new(6.7112, 0.5375, 5.2267)),
    ] {
        assert!(close(at(i), twin), "row {i}: {} vs {twin}", at(i));
    }
    assert_eq!(at(42), Vec3::new(7.5, 0.25, 9.0));
    assert_eq!(at(57), Vec3::new(-7.5, 1.15, 9.0));
    let m = rows[57].3.expect("material");
    assert_eq!(m.ambient, Vec3::new(0.18, 0.1, 0.07));
    assert_eq!(m.diffuse, Vec3::new(0.675, 0.375, 0.2625));
    assert_eq!(
        rows[57].1,
        Some(Shape::Cuboid(feny::scene::Cuboid {
            size: Vec3::new(0.8, 2.3, 0.8)
        }))
    );
    let m = rows[41].3.expect("material");
    assert_eq!(m.diffuse, Vec3::new(0.595, 0.525, 0.39667));
    assert_eq!(m.ambient, Vec3::new(0.17, 0.15, 0.11333));
}

// --- includes ----------------------------------------------------------------------------

#[test]
fn include_merges_materials_prefabs_and_entities_relative_to_the_including_file() {
    let dir = TempDir::new("include-merge");
    std::fs::create_dir_all(dir.path("lib/more")).expect("mkdir");
    dir.write(
        "lib/more/colors.ron",
        "(materials: { \"gold\": (diffuse: (0.9, 0.7, 0.2)) })",
    );
    dir.write(
        "lib/shapes.ron",
        "(\n  include: [\"more/colors.ron\"],\n  prefabs: { \"ball\": [Sphere(radius: 0.5), Material(\"gold\")] },\n  entities: [[Name(\"lamp\"), PointLight(position: (0, 5, 0))]],\n)",
    );
    let main = dir.write(
        "scene.ron",
        &scene(
            "include: [\"lib/shapes.ron\"],",
            "[Prefab(\"ball\"), Transform(translation: (1, 0, 0))],",
        ),
    );
    let scene = load_file(&main);
    assert_eq!(
        scene.sources,
        [
            main.clone(),
            dir.path("lib/shapes.ron"),
            dir.path("lib/more/colors.ron")
        ]
    );
    let rows = rows(&scene);
    assert_eq!(rows.len(), 2);
    // The included file's entity comes first (at the include), then the scene's own.
    assert_eq!(rows[0].0.as_deref(), Some("lamp"));
    assert!(matches!(rows[0].4, Some(Light::Point(l)) if l.position == Vec3::new(0.0, 5.0, 0.0)));
    assert_eq!(
        rows[1].1,
        Some(Shape::Sphere(feny::scene::Sphere { radius: 0.5 }))
    );
    assert_eq!(rows[1].2.expect("transform").translation, Vec3::X);
    assert_eq!(
        rows[1].3.expect("material").diffuse,
        Vec3::new(0.9, 0.7, 0.2)
    );
}

#[test]
fn a_file_included_twice_is_merged_once() {
    let dir = TempDir::new("include-once");
    dir.write("m.ron", "(materials: { \"red\": (diffuse: (1, 0, 0)) })");
    dir.write("a.ron", "(include: [\"m.ron\"])");
    dir.write("b.ron", "(include: [\"m.ron\"])");
    let main = dir.write(
        "s.ron",
        &scene(
            "include: [\"a.ron\", \"b.ron\"],",
            "[Sphere(), Material(\"red\")],",
        ),
    );
    let scene = load_file(&main);
    assert_eq!(scene.sources.len(), 4);
    assert_eq!(rows(&scene).len(), 1);
}

#[test]
fn include_cycle_is_a_located_error_with_the_include_chain() {
    let dir = TempDir::new("include-cycle");
    let a = "(\n  include: [\"b.ron\"],\n)";
    let b = "(\n    include: [\"a.ron\"],\n)";
    dir.write("a.ron", a);
    dir.write("b.ron", b);
    let main_src = scene("include: [\"a.ron\"],", "");
    let main = dir.write("scene.ron", &main_src);
    let run = feny(&["check", main.to_str().expect("utf-8 path")]);
    assert!(!run.status.success());
    let d = dir.root().display();
    let b_at = location(&format!("{d}/b.ron"), b, b.find("\"a.ron\"").expect("in b"));
    let a_at = location(&format!("{d}/a.ron"), a, a.find("\"b.ron\"").expect("in a"));
    let main_at = location(
        &format!("{d}/scene.ron"),
        &main_src,
        main_src.find("\"a.ron\"").expect("in scene"),
    );
    assert_eq!(b_at, format!("{d}/b.ron:2:15"));
    assert!(
        run.stderr.contains("include cycle: a.ron → b.ron → a.ron"),
        "{}",
        run.stderr
    );
    let chain = format!("{b_at}, included from {a_at}, included from {main_at}");
    assert!(run.stderr.contains(&chain), "{}", run.stderr);
    // The library error names the same place.
    let err = feny::scene::load(&main).err().expect("fails");
    assert_eq!(
        err.to_string(),
        format!("{chain}: include cycle: a.ron → b.ron → a.ron")
    );
}

#[test]
fn an_error_inside_an_included_file_is_reported_in_that_file() {
    let dir = TempDir::new("include-error");
    let lib = "(\n  materials: {\n    \"red\": (diffuse: (1.5, 0, 0)),\n  },\n)";
    dir.write("lib.ron", lib);
    let main_src = scene("include: [\"lib.ron\"],", "");
    let main = dir.write("scene.ron", &main_src);
    let err = feny::scene::load(&main).err().expect("fails");
    let d = dir.root().display();
    let text = err.to_string();
    let lib_at = location(
        &format!("{d}/lib.ron"),
        lib,
        lib.find("(1.5").expect("in lib"),
    );
    assert_eq!(lib_at, format!("{d}/lib.ron:3:22"));
    assert!(
        text.starts_with(&format!(
            "{lib_at}, included from {d}/scene.ron:2:11: `diffuse` of material \"red\" must be a coefficient in [0, 1] (each component a fraction of the light reflected), found (1.5, 0, 0)"
        )),
        "{text}"
    );
    // The rendered report shows the included file's line and the chain.
    let report = err.report();
    assert!(
        report.contains("\"red\": (diffuse: (1.5, 0, 0)),"),
        "{report}"
    );
    assert!(
        report.contains(&format!("included from {d}/scene.ron:2:11")),
        "{report}"
    );
}

#[test]
fn an_included_file_cannot_set_settings_and_a_missing_one_is_located() {
    let dir = TempDir::new("include-misuse");
    dir.write("lib.ron", "(settings: (width: 10))");
    let main_src = scene("include: [\"lib.ron\", \"nope.ron\"],", "");
    let main = dir.write("scene.ron", &main_src);
    let err = feny::scene::load(&main).err().expect("fails");
    let text = err.to_string();
    assert!(text.contains("/lib.ron:1:2, included from "), "{text}");
    assert!(
        err.report()
            .contains("`settings` belongs to the scene file"),
        "{}",
        err.report()
    );

    dir.write("lib.ron", "()");
    let err = feny::scene::load(&main).err().expect("fails");
    let text = err.to_string();
    let d = dir.root().display();
    assert!(
        text.starts_with(&format!(
            "{d}/scene.ron:2:22: cannot read the included file `{d}/nope.ron`"
        )),
        "{text}"
    );
}

#[test]
fn a_name_defined_in_two_files_is_a_located_error() {
    let dir = TempDir::new("include-duplicate");
    let lib = "(\n  materials: { \"red\": (diffuse: (1, 0, 0)) },\n)";
    dir.write("lib.ron", lib);
    let main_src = scene(
        "include: [\"lib.ron\"],\nmaterials: { \"red\": (diffuse: (0.9, 0, 0)) },",
        "",
    );
    let main = dir.write("scene.ron", &main_src);
    let err = feny::scene::load(&main).err().expect("fails");
    let d = dir.root().display();
    assert_eq!(
        err.to_string(),
        format!("{d}/scene.ron:3:14: material \"red\" is defined twice")
    );
    assert!(
        err.report()
            .contains(&format!("first defined at {d}/lib.ron:2:16")),
        "{}",
        err.report()
    );
}

// --- prefabs -----------------------------------------------------------------------------

#[test]
fn a_prefab_instance_overrides_and_adds_components() {
    let src = scene(
        "materials: { \"red\": (diffuse: (1, 0, 0)) },\nprefabs: {\n  \"post\": [Cuboid(size: (0.2, 2, 0.2)), Transform(translation: (0, 1, 0)), Material(\"red\")],\n  \"lamp\": [Prefab(\"post\"), Name(\"lamp\")],\n},",
        "[Prefab(\"post\")],\n[Prefab(\"post\"), Transform(translation: (3, 1, 0)), Material(diffuse: (0, 0, 1))],\n[Prefab(\"lamp\"), Sphere(radius: 0.3)],",
    );
    let rows = rows(&load_text(&src));
    assert_eq!(rows.len(), 3);
    let post = Some(Shape::Cuboid(feny::scene::Cuboid {
        size: Vec3::new(0.2, 2.0, 0.2),
    }));
    assert_eq!(rows[0].1, post);
    assert_eq!(rows[0].2.expect("t").translation, Vec3::Y);
    assert_eq!(rows[0].3.expect("m").diffuse, Vec3::X);
    // Overridden Transform and Material, the shape kept.
    assert_eq!(rows[1].1, post);
    assert_eq!(rows[1].2.expect("t").translation, Vec3::new(3.0, 1.0, 0.0));
    assert_eq!(rows[1].3.expect("m").diffuse, Vec3::Z);
    // A prefab built on a prefab; the instance's shape replaces the post's.
    assert_eq!(rows[2].0.as_deref(), Some("lamp"));
    assert_eq!(
        rows[2].1,
        Some(Shape::Sphere(feny::scene::Sphere { radius: 0.3 }))
    );
    assert_eq!(rows[2].2.expect("t").translation, Vec3::Y);
}

#[test]
fn an_unknown_prefab_is_located_with_a_suggestion() {
    let src = scene(
        "prefabs: { \"table\": [Cuboid()] },",
        "[Transform(), Prefab(\"tabel\")],",
    );
    let (line, report) = error_of(&src);
    let at = location(
        "test.ron",
        &src,
        src.find("Prefab(\"tabel").expect("in src"),
    );
    assert_eq!(line, format!("{at}: unknown prefab \"tabel\""));
    assert!(report.contains("did you mean \"table\"?"), "{report}");
}

#[test]
fn a_prefab_cycle_is_located() {
    let src = scene(
        "prefabs: {\n  \"a\": [Prefab(\"b\")],\n  \"b\": [Sphere(), Prefab(\"a\")],\n},",
        "[Prefab(\"a\")],",
    );
    let (line, _) = error_of(&src);
    let at = location(
        "test.ron",
        &src,
        src.find("Prefab(\"a\")]").expect("in src"),
    );
    assert_eq!(line, format!("{at}: prefab cycle: a → b → a"));
}

#[test]
fn an_error_in_a_prefab_component_points_at_the_prefab() {
    let src = scene(
        "prefabs: { \"two\": [Sphere(), Cuboid()] },",
        "[Prefab(\"two\")],",
    );
    let (line, _) = error_of(&src);
    let at = location("test.ron", &src, src.find("Cuboid").expect("in src"));
    assert_eq!(
        line,
        format!("{at}: entity 2 already has a shape (Sphere); a Cuboid cannot be added")
    );
}

// --- repetition --------------------------------------------------------------------------

#[test]
fn a_grid_places_copies_x_fastest_with_per_copy_steps_cycles_and_ramps() {
    let src = scene(
        "",
        "[Name(\"leg\"), Cuboid(size: (0.1, 1, 0.1)), Transform(translation: (0, 0.5, 0)), Material(diffuse: (0.5, 0.5, 0.5)),\n Repeat(grid: (2, 1, 3), spacing: (1.5, 0, 1), step: (rotation: (0, 10, 0)),\n   cycle: { \"Material.diffuse.r\": [0.1, 0.9] }, ramp: { \"Material.shininess\": 2 })],",
    );
    let rows = rows(&load_text(&src));
    assert_eq!(rows.len(), 6);
    let expected = [
        (0.0, 0.0),
        (1.5, 0.0),
        (0.0, 1.0),
        (1.5, 1.0),
        (0.0, 2.0),
        (1.5, 2.0),
    ];
    for (k, (row, (x, z))) in rows.iter().zip(expected).enumerate() {
        let t = row.2.expect("transform");
        assert_eq!(t.translation, Vec3::new(x, 0.5, z), "copy {k}");
        assert_eq!(t.rotation, Vec3::new(0.0, 10.0 * k as f32, 0.0), "copy {k}");
        let m = row.3.expect("material");
        assert_eq!(
            m.diffuse,
            Vec3::new([0.1, 0.9][k % 2], 0.5, 0.5),
            "copy {k}"
        );
        assert_eq!(m.shininess, 32.0 + 2.0 * k as f32, "copy {k}");
        assert_eq!(row.0.as_deref(), Some(format!("leg-{k}").as_str()));
    }
}

#[test]
fn a_circle_spaces_copies_evenly_and_a_named_material_is_copied_per_copy() {
    let src = scene(
        "materials: { \"steel\": (diffuse: (0.5, 0.5, 0.5)) },",
        "[Sphere(radius: 0.2), Material(\"steel\"), Repeat(count: 4, circle: (center: (0, 1, 0), radius: 2), ramp: { \"Material.diffuse.b\": 0.1 })],\n[Sphere(), Material(\"steel\")],",
    );
    let rows = rows(&load_text(&src));
    assert_eq!(rows.len(), 5);
    let expected = [
        Vec3::new(2.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 2.0),
        Vec3::new(-2.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, -2.0),
    ];
    for (k, want) in expected.iter().enumerate() {
        let got = rows[k].2.expect("transform").translation;
        assert!((got - *want).abs().max_element() < 1e-6, "copy {k}: {got}");
        assert_eq!(
            rows[k].3.expect("material").diffuse,
            Vec3::new(0.5, 0.5, [0.5, 0.6, 0.7, 0.8][k])
        );
    }
    // The named material itself is untouched.
    assert_eq!(rows[4].3.expect("material").diffuse, Vec3::splat(0.5));
}

#[test]
fn bad_counts_are_located_errors() {
    for (repeat, message) in [
        ("Repeat(count: 0)", "a Repeat must make at least one copy"),
        (
            "Repeat(grid: (1000, 1000, 1000))",
            "a Repeat of 1000000000 copies is too many (at most 100000)",
        ),
        (
            "Repeat(grid: (4294967296, 4294967296, 2))",
            "a Repeat of 18446744073709551615 copies is too many (at most 100000)",
        ),
    ] {
        let src = scene("", &format!("[Sphere(), {repeat}],"));
        let dir = TempDir::new("bad-count");
        let path = dir.write("s.ron", &src);
        let run = feny(&["check", path.to_str().expect("utf-8")]);
        assert!(!run.status.success());
        let word = if repeat.contains("grid") {
            "grid"
        } else {
            "count"
        };
        let at = location(
            &path.display().to_string(),
            &src,
            src.find(word).expect("in src"),
        );
        assert!(
            run.stderr.contains(&at) && run.stderr.contains(message),
            "{repeat}: {}",
            run.stderr
        );
    }
}

#[test]
fn repeat_misuse_is_located_at_the_offending_key() {
    let cases = [
        (
            "[Sphere(), Repeat(count: 2, cycle: { \"Sphere.radios\": [1, 2] })]",
            "\"Sphere.radios\"",
            "\"Sphere.radios\" names no field of Sphere that can vary",
        ),
        (
            "[Sphere(), Repeat(count: 3, ramp: { \"Sphere.radius\": -0.5 })]",
            "\"Sphere.radius\"",
            "copy 2 of this Repeat gets Sphere.radius = 0, but `radius` must be a finite number > 0",
        ),
        (
            "[Sphere(), Repeat(count: 2, cycle: { \"Material.diffuse\": [1] })]",
            "Repeat",
            "this Repeat varies Material.diffuse, but its entity has no Material",
        ),
        (
            "[Sphere(), Material(shininess: 1), Repeat(count: 2, cycle: { \"Material.diffuse\": [0.5, 2] })]",
            "\"Material.diffuse\"",
            "copy 1 of this Repeat gets Material.diffuse = (2, 2, 2), but `diffuse` must be a coefficient in [0, 1] (each component a fraction of the light reflected)",
        ),
        (
            "[Sphere(), Repeat(count: 2, spacing: (1, 0, 0))]",
            "spacing",
            "`spacing` is the distance between grid neighbours, but this Repeat has no grid",
        ),
        (
            "[Sphere(), Repeat()]",
            "Repeat",
            "a Repeat needs `count` or `grid`",
        ),
    ];
    for (entity, at, message) in cases {
        let src = scene("", &format!("{entity},"));
        let (line, _) = error_of(&src);
        let loc = location("test.ron", &src, src.find(at).expect("in src"));
        assert!(
            line.starts_with(&format!("{loc}: {message}")),
            "{entity}:\n{line}"
        );
    }
}

// --- kind components ---------------------------------------------------------------------

#[test]
fn each_shape_and_light_kind_is_its_own_component() {
    let src = scene(
        "",
        "[Sphere()], [Cuboid()], [Name(\"big\"), Sphere(radius: 2)],\n\
         [Name(\"spot\"), SpotLight(position: (0, 4, 0), axis: (0, -1, 0), half_angle: 30)],\n\
         [PointLight(position: (1, 2, 3))]",
    );
    let scene = load_text(&src);
    // A plain query selects one kind, and only it.
    let mut radii: Vec<f32> = scene
        .world
        .query::<&Sphere>()
        .iter()
        .map(|s| s.radius)
        .collect();
    radii.sort_by(f32::total_cmp);
    assert_eq!(radii, [1.0, 2.0]);
    let spots: Vec<String> = scene
        .world
        .query::<(&SpotLight, &Name)>()
        .iter()
        .map(|(_, n)| n.0.clone())
        .collect();
    assert_eq!(spots, ["spot"]);
    assert_eq!(
        feny::scene::shape_counts(&scene.world),
        [
            ("Sphere", 2),
            ("Plane", 0),
            ("Cuboid", 1),
            ("Triangle", 0),
            ("Mesh", 0)
        ]
    );
    assert_eq!(
        feny::scene::light_counts(&scene.world),
        [("PointLight", 1), ("DirectionalLight", 0), ("SpotLight", 1)]
    );
    // The flat lights keep file order across kinds: the spot is slot 0, the point light 1.
    let flat = common::flat_from_str(&src);
    assert_eq!(flat.lights.names, ["spot", "light1"]);
    assert_eq!(flat.lights.spot[0].slot, 0);
    assert_eq!(flat.lights.point[0].slot, 1);
}
