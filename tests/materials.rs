//! Materials as components: a named material is one material entity that the shapes naming it
//! share (one flat entry), an inline one is the shape's own component, and a material edited
//! in the world is re-extracted alone by `IncrementalExtract`.

mod common;

use common::{flatten, load_text};
use feny::flat::{FlatScene, IncrementalExtract};
use feny::scene::{EntityIndex, Material, MaterialName, Name, SharedMaterial};
use glam::Vec3;

/// Two shapes share "red", one has its own material, one has none; "blue" is unused.
const SHARED: &str = r#"(
    materials: {
        "red": (diffuse: (0.8, 0.1, 0.1)),
        "blue": (diffuse: (0.1, 0.1, 0.8)),
    },
    entities: [
        [Camera(eye: (0, 1, 6), target: (0, 0, 0))],
        [Name("a"), Sphere(radius: 0.5), Transform(translation: (-1, 0, 0)), Material("red")],
        [Name("b"), Cuboid(), Transform(translation: (1, 0, 0)), Material("red")],
        [Name("c"), Sphere(radius: 0.3), Material(diffuse: (0.1, 0.8, 0.1))],
        [Name("d"), Sphere(radius: 0.2), Transform(translation: (0, 1, 0))],
        [PointLight(position: (0, 4, 4))],
    ],
)"#;

/// The entity named `name`.
fn entity(scene: &feny::scene::Scene, name: &str) -> hecs::Entity {
    scene
        .world
        .query::<(hecs::Entity, &Name)>()
        .iter()
        .find(|(_, n)| n.0 == name)
        .map(|(e, _)| e)
        .unwrap_or_else(|| panic!("no entity named {name}"))
}

/// The flat material index of the object of the entity at file position `index`.
fn material_index(flat: &FlatScene, index: u32) -> u32 {
    let object = flat.objects.iter().find(|o| o.id == index);
    object.map(|o| o.material).expect("an object")
}

#[test]
fn a_named_material_is_one_entity_shared_by_reference() {
    let scene = load_text(SHARED);
    // One material entity per named material, in the world beside the file's entities.
    let mut named: Vec<(String, Vec3)> = scene
        .world
        .query::<(&MaterialName, &Material)>()
        .without::<&EntityIndex>()
        .iter()
        .map(|(n, m)| (n.0.clone(), m.diffuse))
        .collect();
    named.sort_by(|x, y| x.0.cmp(&y.0));
    assert_eq!(
        named,
        [
            ("blue".to_string(), Vec3::new(0.1, 0.1, 0.8)),
            ("red".to_string(), Vec3::new(0.8, 0.1, 0.1)),
        ]
    );
    // "a" and "b" point at the same entity; "c" has its own Material and no reference.
    let shared = |name: &str| {
        let e = entity(&scene, name);
        scene.world.get::<&SharedMaterial>(e).ok().map(|s| s.0)
    };
    assert!(shared("a").is_some());
    assert_eq!(shared("a"), shared("b"));
    assert_eq!(shared("c"), None);
    assert!(scene.world.get::<&Material>(entity(&scene, "c")).is_ok());
    assert!(scene.world.get::<&Material>(entity(&scene, "a")).is_err());

    // The flat array holds each named material once, by name, then the shapes' own, then the
    // default: [blue, red, c's, default].
    let flat = flatten(&scene, scene.settings);
    let diffuse: Vec<Vec3> = flat.materials.iter().map(|m| m.diffuse).collect();
    assert_eq!(
        diffuse,
        [
            Vec3::new(0.1, 0.1, 0.8),
            Vec3::new(0.8, 0.1, 0.1),
            Vec3::new(0.1, 0.8, 0.1),
            Material::default().diffuse,
        ]
    );
    assert_eq!(material_index(&flat, 1), 1, "a uses red");
    assert_eq!(material_index(&flat, 2), 1, "b uses red");
    assert_eq!(material_index(&flat, 3), 2, "c uses its own");
    assert_eq!(material_index(&flat, 4), 3, "d uses the default");
}

#[test]
fn a_mesh_files_materials_follow_the_named_ones_and_an_override_replaces_them() {
    let dir = common::TempDir::new("mesh-materials");
    dir.write(
        "m.mtl",
        "newmtl glass\nKd 0.4 0.5 0.6\nd 0.25\nnewmtl clay\nKd 0.7 0.3 0.2\n",
    );
    dir.write(
        "m.obj",
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n\
         usemtl clay\nf 1 2 3\nusemtl glass\nf 2 4 3\n",
    );
    let path = dir.write(
        "s.ron",
        r#"(
            materials: { "red": (diffuse: (0.8, 0.1, 0.1)) },
            entities: [
                [Camera(eye: (0, 1, 6), target: (0, 0, 0))],
                [Sphere(), Material(diffuse: (0, 1, 0))],
                [Mesh(file: "m.obj")],
                [Mesh(file: "m.obj"), Material("red")],
            ],
        )"#,
    );
    let scene = common::load_file(&path);
    let flat = flatten(&scene, scene.settings);
    // [red, glass, clay (the MTL file's, in its order), the sphere's own, default]
    let diffuse: Vec<Vec3> = flat.materials.iter().map(|m| m.diffuse).collect();
    assert_eq!(
        diffuse,
        [
            Vec3::new(0.8, 0.1, 0.1),
            Vec3::new(0.4, 0.5, 0.6),
            Vec3::new(0.7, 0.3, 0.2),
            Vec3::new(0.0, 1.0, 0.0),
            Material::default().diffuse,
        ]
    );
    // Per triangle: clay, glass, as global indices.
    assert_eq!(flat.meshes[0].triangle_materials, [2, 1]);
    assert!(!flat.meshes[0].opaque, "glass is transparent");
    // The plain instance uses the file's materials; the other is all red, and opaque.
    assert_eq!(material_index(&flat, 2), u32::MAX);
    assert!(
        !flat
            .objects
            .iter()
            .find(|o| o.id == 2)
            .expect("mesh")
            .opaque
    );
    assert_eq!(material_index(&flat, 3), 0);
    assert!(
        flat.objects
            .iter()
            .find(|o| o.id == 3)
            .expect("mesh")
            .opaque
    );
}

#[test]
fn editing_a_shared_material_re_extracts_it_alone_and_every_user_sees_it() {
    let mut scene = load_text(SHARED);
    let meshes = feny::flat::build_meshes(&scene);
    let settings = scene.settings;
    let mut incremental = IncrementalExtract::new(&mut scene, &meshes, settings);
    assert!(incremental.flat().objects.iter().all(|o| o.opaque));

    // Nothing changed: nothing is re-extracted.
    let stats = incremental.update(&mut scene);
    assert_eq!((stats.moved, stats.materials, stats.rebuilt), (0, 0, false));

    // Make "red" transparent, as an editor or a relighting tool would, on its entity.
    let red = scene
        .world
        .query::<(hecs::Entity, &MaterialName)>()
        .iter()
        .find(|(_, n)| n.0 == "red")
        .map(|(e, _)| e)
        .expect("red");
    scene
        .world
        .get::<&mut Material>(red)
        .expect("a material")
        .transparency = Vec3::splat(0.5);
    let stats = incremental.update(&mut scene);
    assert_eq!((stats.moved, stats.materials, stats.rebuilt), (0, 1, false));
    let full = FlatScene::extract(&scene, &meshes, settings);
    let fast = incremental.flat();
    assert_eq!(fast.materials, full.materials);
    assert_eq!(fast.objects, full.objects);
    // Both users of red stopped blocking shadow rays; the others did not.
    let opaque: Vec<(u32, bool)> = fast.objects.iter().map(|o| (o.id, o.opaque)).collect();
    assert_eq!(opaque, [(1, false), (2, false), (3, true), (4, true)]);
}

#[test]
fn an_animated_material_is_re_extracted_each_frame_without_moving_anything() {
    let src = r#"(
        settings: (width: 16, height: 12, fps: 4),
        materials: { "red": (diffuse: (0.8, 0.1, 0.1)) },
        entities: [
            [Camera(eye: (0, 1, 6), target: (0, 0, 0))],
            [Name("fading"), Sphere(radius: 0.5), Material("red"),
             Animation(material: (diffuse: Linear([(0, (0.8, 0.1, 0.1)), (1, (0.1, 0.1, 0.8))])))],
            [Name("still"), Cuboid(), Transform(translation: (1.5, 0, 0)), Material("red")],
            [PointLight(position: (0, 4, 4))],
        ],
    )"#;
    let mut scene = load_text(src);
    let meshes = feny::flat::build_meshes(&scene);
    let settings = scene.settings;
    let mut incremental = IncrementalExtract::new(&mut scene, &meshes, settings);
    for frame in 1..=4u32 {
        feny::anim::animate_scene(&mut scene, feny::anim::frame_time(frame, settings.fps));
        let stats = incremental.update(&mut scene);
        assert_eq!(
            (stats.moved, stats.materials, stats.rebuilt),
            (0, 1, false),
            "frame {frame}"
        );
        let full = FlatScene::extract(&scene, &meshes, settings);
        assert_eq!(
            incremental.flat().materials,
            full.materials,
            "frame {frame}"
        );
        assert_eq!(incremental.flat().objects, full.objects, "frame {frame}");
    }
    // At 1 s the animated copy is blue; the shared "red" (and "still") kept red.
    let flat = incremental.flat();
    let of = |index: u32| flat.materials[material_index(flat, index) as usize].diffuse;
    assert_eq!(of(1), Vec3::new(0.1, 0.1, 0.8));
    assert_eq!(of(2), Vec3::new(0.8, 0.1, 0.1));
}
