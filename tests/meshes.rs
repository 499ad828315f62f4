//! OBJ meshes in scenes: loaded once and instanced, MTL materials mapped onto the lecture's
//! model, smooth normals, and the same pixels as the same triangles written as `Triangle`s.

mod common;

use common::{TempDir, repo};
use feny::flat::{FlatScene, build_meshes};
use glam::Vec3;

fn render_scene(scene: &feny::scene::Scene) -> feny::film::Film {
    common::render_film(&common::flatten(scene, scene.settings))
}

#[test]
fn a_mesh_file_used_by_several_entities_is_loaded_once() {
    let scene = feny::scene::load(&repo().join("scenes/meshes.ron")).expect("loads");
    assert_eq!(scene.meshes.len(), 1, "one asset for three instances");
    assert_eq!(
        scene.meshes[0].triangles.len(),
        968,
        "Suzanne: 500 faces fan-split"
    );
    let meshes = build_meshes(&scene);
    let flat = FlatScene::extract(&scene, &meshes, scene.settings);
    let instances = flat
        .objects
        .iter()
        .filter(|o| matches!(o.shape, feny::flat::ObjectShape::Mesh { mesh: 0 }))
        .count();
    assert_eq!(instances, 3);
}

#[test]
fn mtl_materials_map_onto_the_lecture_model() {
    let dir = TempDir::new("mtl");
    dir.write(
        "m.mtl",
        "newmtl shiny\nKa 0.1 0.2 0.3\nKd 0.4 0.5 0.6\nKs 0.7 0.8 0.9\nNs 77\nKe 2 0 0\nd 0.25\nNi 1.33\n",
    );
    let obj = dir.write(
        "m.obj",
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl shiny\nf 1 2 3\n",
    );
    let asset = feny::scene::mesh::load_obj(&obj).expect("loads");
    assert_eq!(asset.material_names, ["shiny"]);
    let m = asset.materials[0];
    assert_eq!(m.ambient, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(m.diffuse, Vec3::new(0.4, 0.5, 0.6));
    assert_eq!(m.specular, Vec3::new(0.7, 0.8, 0.9));
    assert_eq!(m.shininess, 77.0);
    assert_eq!(m.emission, Vec3::new(2.0, 0.0, 0.0));
    assert_eq!(m.transparency, Vec3::splat(0.75), "d is opacity");
    assert_eq!(m.ior, 1.33);
    assert_eq!(asset.triangle_materials, [0]);
}

#[test]
fn vertex_normals_are_interpolated_unless_smooth_is_off() {
    let dir = TempDir::new("normals");
    dir.write(
        "n.obj",
        "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nvn -1 0 1\nvn 1 0 1\nvn 0 0 1\nf 1//1 2//2 3//3\n",
    );
    let scene_src = |smooth: bool| {
        format!(
            r#"(settings: (width: 1, height: 1), entities: [
                [Camera(eye: (0.5, -0.5, 3), target: (0.5, -0.5, 0), fov: 20)],
                [Mesh(file: "n.obj", smooth: {smooth})],
            ])"#
        )
    };
    let load = |smooth| {
        let path = dir.write("s.ron", &scene_src(smooth));
        feny::scene::load(&path).expect("loads")
    };
    // The ray hits (0.5, -0.5, 0): barycentrics (0.125, 0.625, 0.25), so the interpolated normal
    // is 0.125·(-1,0,1)/√2 + 0.625·(1,0,1)/√2 + 0.25·(0,0,1), normalised.
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let want =
        (0.125 * Vec3::new(-s, 0.0, s) + 0.625 * Vec3::new(s, 0.0, s) + 0.25 * Vec3::Z).normalize();
    let smooth = render_scene(&load(true));
    let flat = render_scene(&load(false));
    assert_eq!(flat.normal[0], Vec3::Z, "face normal");
    assert!(
        (smooth.normal[0] - want).abs().max_element() < 1e-5,
        "smooth normal {} vs {want}",
        smooth.normal[0]
    );
}

#[test]
fn a_mesh_renders_like_the_same_triangles_written_as_triangle_entities() {
    let dir = TempDir::new("mesh_vs_triangles");
    dir.write(
        "quad.obj",
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n",
    );
    let common = r#"settings: (width: 24, height: 16),
        entities: [
            [Camera(eye: (0.3, 0.2, 3), target: (0, 0, 0), fov: 50)],
            [PointLight(position: (1, 2, 3), specular: (1, 1, 1))],
            MESH
        ]"#;
    let material = "Material(diffuse: (0.6, 0.5, 0.4), specular: (0.5, 0.5, 0.5), shininess: 20)";
    let as_mesh = common.replace("MESH", &format!("[Mesh(file: \"quad.obj\"), {material}],"));
    let as_triangles = common.replace(
        "MESH",
        &format!(
            "[Triangle(a: (-1, -1, 0), b: (1, -1, 0), c: (1, 1, 0)), {material}],
             [Triangle(a: (-1, -1, 0), b: (1, 1, 0), c: (-1, 1, 0)), {material}],"
        ),
    );
    let a = feny::scene::load(&dir.write("a.ron", &format!("({as_mesh})"))).expect("mesh scene");
    let b =
        feny::scene::load(&dir.write("b.ron", &format!("({as_triangles})"))).expect("triangles");
    let (fa, fb) = (render_scene(&a), render_scene(&b));
    let (ia, ib) = (fa.beauty(), fb.beauty());
    let hits = fa.depth.iter().filter(|d| d.is_finite()).count();
    assert!(hits > 100, "the quad fills most of the image ({hits} hits)");
    for (p, (x, y)) in ia.iter().zip(&ib).enumerate() {
        assert!(
            (*x - *y).abs().max_element() < 1e-6,
            "pixel {p}: mesh {x} vs triangles {y}"
        );
    }
}
