//! Textures end to end: texel values become coefficients as the scene's encoding says (a
//! `Direct` scene reads `t / 255`, an `Srgb` scene the sRGB decoding of it, so a fully lit
//! texture shows its own 8-bit values in both), bilinear filtering between texel centres, alpha
//! cut-outs for primary, shadow and secondary rays, located load errors, and each file read once.

mod common;

use std::path::{Path, PathBuf};

use common::TempDir;
use feny::film::Film;
use feny::flat::FlatScene;
use feny::flat::texture::srgb_to_linear;
use feny::render::RenderOptions;
use feny::scene::Encoding;
use glam::Vec3;

/// The 2×2 texture's texels, row 0 at the top of the image: top-left, top-right, bottom-left,
/// bottom-right.
const TEXELS: [[u8; 4]; 4] = [
    [10, 100, 200, 255],
    [255, 0, 64, 255],
    [0, 128, 255, 255],
    [77, 33, 1, 255],
];

fn write_png(path: &Path, width: u32, height: u32, texels: &[[u8; 4]]) {
    let raw: Vec<u8> = texels.iter().flatten().copied().collect();
    image::RgbaImage::from_raw(width, height, raw)
        .expect("texel count")
        .save(path)
        .expect("write texture");
}

/// A unit quad `[-1, 1]²` at z = 0 facing +z, `vt` (0, 0) at the bottom-left corner and (1, 1)
/// at the top-right, with material `quad` from `quad.mtl`.
const QUAD_OBJ: &str = "mtllib quad.mtl
v -1 -1 0
v 1 -1 0
v 1 1 0
v -1 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
usemtl quad
f 1/1 2/2 3/3
f 1/1 3/3 4/4
";

/// A camera at z = 1 with a 90° field of view sees exactly the quad: with `size`² pixels,
/// pixel (x, y) looks at uv `((x + ½) / size, 1 − (y + ½) / size)`. One directional light
/// straight down −z with `I_d = 1`, no ambient, no specular: the beauty is `k_d` exactly.
fn quad_scene(size: u32, encoding: &str, shape: &str) -> String {
    format!(
        "(
    settings: (width: {size}, height: {size}, encoding: {encoding}),
    ambient: (0, 0, 0),
    entities: [
        [Camera(eye: (0, 0, 1), target: (0, 0, 0), fov: 90)],
        [{shape}],
        [DirectionalLight(direction: (0, 0, -1), ambient: (0, 0, 0), diffuse: (1, 1, 1), specular: (0, 0, 0))],
    ],
)"
    )
}

fn quad_files(dir: &TempDir) {
    write_png(&dir.path("checker.png"), 2, 2, &TEXELS);
    dir.write("quad.obj", QUAD_OBJ);
    dir.write(
        "quad.mtl",
        "newmtl quad\nKd 0.5 0.5 0.5\nKs 0 0 0\nmap_Kd checker.png\n",
    );
}

fn flat(path: &Path) -> FlatScene {
    let scene = common::load_file(path);
    common::flatten(&scene, scene.settings)
}

fn render(scene: &FlatScene, packets: bool) -> Film {
    let options = RenderOptions {
        threads: 1,
        packets,
    };
    feny::render::render(scene, &options, None).0
}

/// The coefficient a texel value stands for in `encoding`.
fn decoded(t: u8, encoding: Encoding) -> f32 {
    let c = f32::from(t) / 255.0;
    match encoding {
        Encoding::Direct => c,
        Encoding::Srgb => srgb_to_linear(c),
    }
}

fn texel_k(texel: [u8; 4], encoding: Encoding) -> Vec3 {
    Vec3::new(
        decoded(texel[0], encoding),
        decoded(texel[1], encoding),
        decoded(texel[2], encoding),
    )
}

fn assert_close(got: Vec3, want: Vec3, what: &str) {
    assert!(
        (got - want).abs().max_element() < 1e-5,
        "{what}: {got} != {want}"
    );
}

#[test]
fn a_2x2_texture_on_a_quad_gives_each_pixel_its_texel_in_both_encodings() {
    for (name, encoding) in [("Direct", Encoding::Direct), ("Srgb", Encoding::Srgb)] {
        let dir = TempDir::new(&format!("quad-2x2-{name}"));
        quad_files(&dir);
        let scene = dir.write(
            "s.ron",
            &quad_scene(2, name, r#"Mesh(file: "quad.obj", smooth: false)"#),
        );
        let flat = flat(&scene);
        let film = render(&flat, true);
        let beauty = film.beauty();
        for (pixel, &texel) in TEXELS.iter().enumerate() {
            let k = texel_k(texel, encoding);
            assert_close(
                film.albedo[pixel],
                k,
                &format!("{name}: k_d of pixel {pixel}"),
            );
            assert_close(
                beauty[pixel],
                k,
                &format!("{name}: beauty of pixel {pixel}"),
            );
            // The output encoding turns the coefficient back into the texel's own value.
            let encoded = feny::film::encode_pixel(beauty[pixel], encoding);
            assert_eq!(
                encoded,
                [texel[0], texel[1], texel[2]],
                "{name}: pixel {pixel}"
            );
        }
        // Single rays shade the same bits as packets.
        assert_eq!(
            render(&flat, false).beauty(),
            beauty,
            "{name}: packets vs rays"
        );
    }
}

#[test]
fn between_texel_centres_the_filter_is_bilinear_and_clamp_holds_the_edge() {
    // 4×4 pixels: pixel centres at u = 1/8, 3/8, 5/8, 7/8, texel centres at 1/4 and 3/4. With
    // Clamp, the outer pixels read their edge texel alone; the inner ones weigh the two
    // nearest texels ¾ : ¼ along each axis.
    let dir = TempDir::new("quad-bilinear");
    write_png(&dir.path("checker.png"), 2, 2, &TEXELS);
    let plane = r#"Plane(normal: (0, 0, 1)), Material(specular: (0, 0, 0), diffuse_map: Texture(file: "checker.png", scale: (0.5, 0.5), offset: (0.5, 0.5), wrap: Clamp))"#;
    let scene = dir.write("s.ron", &quad_scene(4, "Direct", plane));
    let film = render(&flat(&scene), true);
    let k: Vec<Vec3> = TEXELS
        .iter()
        .map(|&t| texel_k(t, Encoding::Direct))
        .collect();
    // Weight of the left (top) texel for pixel column (row) i.
    let near = [1.0, 0.75, 0.25, 0.0];
    for y in 0..4 {
        for x in 0..4 {
            let (wx, wy) = (near[x], near[y]);
            let top = k[0] * wx + k[1] * (1.0 - wx);
            let bottom = k[2] * wx + k[3] * (1.0 - wx);
            let want = top * wy + bottom * (1.0 - wy);
            assert_close(film.albedo[y * 4 + x], want, &format!("pixel ({x}, {y})"));
        }
    }
}

#[test]
fn repeat_and_mirror_wrap_the_plane_mapping() {
    // The plane's mapping is one tile per scene unit (u = x, v = y for the normal +z); with
    // scale 1 the quad [-1, 1]² shows the image 2 × 2 times. Pixel centres of a 4×4 render sit
    // on texel centres, so each pixel is one texel exactly.
    let dir = TempDir::new("quad-wrap");
    write_png(&dir.path("checker.png"), 2, 2, &TEXELS);
    let k: Vec<Vec3> = TEXELS
        .iter()
        .map(|&t| texel_k(t, Encoding::Direct))
        .collect();
    for (wrap, columns) in [("Repeat", [0, 1, 0, 1]), ("Mirror", [1, 0, 0, 1])] {
        let plane = format!(
            r#"Plane(normal: (0, 0, 1)), Material(specular: (0, 0, 0), diffuse_map: Texture(file: "checker.png", wrap: {wrap}))"#
        );
        let scene = dir.write("s.ron", &quad_scene(4, "Direct", &plane));
        let film = render(&flat(&scene), true);
        // Rows look at y = ¾, ¼, −¼, −¾ (v = y, the image's top row at v = 1): rows 0 and 2
        // read the top texel row when the image repeats; Mirror flips the tiles left of and
        // below the origin.
        let rows = if wrap == "Repeat" {
            [0, 1, 0, 1]
        } else {
            [0, 1, 1, 0]
        };
        for y in 0..4 {
            for x in 0..4 {
                let want = k[rows[y] * 2 + columns[x]];
                assert_close(film.albedo[y * 4 + x], want, &format!("{wrap}: ({x}, {y})"));
            }
        }
    }
}

/// A floor at z = 0 lit by a light straight down −z, under a card at z = 1 (the unit quad
/// scaled to `[-card, card]²`) whose top-left texel is transparent: alpha 0 in an RGBA
/// `map_Kd`, no `map_d`; its other texels are 200. The camera at height `camera_z` looks down
/// −z with a 90° view, 2×2 pixels: pixel (x, y) looks toward texel (x, y) of the card.
fn cutout_scene(dir: &TempDir, camera_z: f32, card: f32, floor: &str, settings: &str) -> PathBuf {
    let mut texels = [[200, 200, 200, 255]; 4];
    texels[0] = [0, 0, 0, 0];
    write_png(&dir.path("card.png"), 2, 2, &texels);
    dir.write("quad.obj", QUAD_OBJ);
    dir.write(
        "quad.mtl",
        "newmtl quad\nKd 0.8 0.8 0.8\nKs 0 0 0\nmap_Kd card.png\n",
    );
    dir.write(
        "s.ron",
        &format!(
            "(
    settings: (width: 2, height: 2{settings}),
    ambient: (0, 0, 0),
    entities: [
        [Camera(eye: (0, 0, {camera_z}), target: (0, 0, -10), fov: 90)],
        [Mesh(file: \"quad.obj\", smooth: false), Transform(translation: (0, 0, 1), scale: ({card}, {card}, 1))],
        [Plane(normal: (0, 0, 1)), Material({floor})],
        [DirectionalLight(direction: (0, 0, -1), ambient: (0, 0, 0), diffuse: (1, 1, 1), specular: (0, 0, 0))],
    ],
)"
        ),
    )
}

const WHITE_FLOOR: &str = "ambient: (0, 0, 0), diffuse: (1, 1, 1), specular: (0, 0, 0)";

#[test]
fn cut_out_texels_let_shadow_rays_through() {
    // Shadows need `Trace`. The camera between card and floor sees the floor at (±¼, ±¼):
    // straight under the card's texel centres. The card shadows the floor there, except under its cut-out texel.
    let dir = TempDir::new("cutout-shadow");
    let scene = cutout_scene(&dir, 0.5, 0.5, WHITE_FLOOR, ", mode: Trace");
    for packets in [true, false] {
        let beauty = render(&flat(&scene), packets).beauty();
        assert_eq!(beauty[0], Vec3::ONE, "lit through the cut-out texel");
        for (pixel, b) in beauty.iter().enumerate().skip(1) {
            assert_eq!(*b, Vec3::ZERO, "pixel {pixel} lies in the card's shadow");
        }
    }
}

#[test]
fn cut_out_texels_let_primary_rays_through() {
    // The camera half a unit above the card meets it at its texel centres; through the
    // cut-out texel it sees the floor, lit (that floor point lies beyond the card's shadow).
    let dir = TempDir::new("cutout-primary");
    let scene = cutout_scene(&dir, 1.5, 0.5, WHITE_FLOOR, "");
    for packets in [true, false] {
        let film = render(&flat(&scene), packets);
        let beauty = film.beauty();
        assert_eq!(
            beauty[0],
            Vec3::ONE,
            "the lit floor through the cut-out texel"
        );
        assert_eq!(film.object[0], 2, "pixel 0 hits the floor");
        let card = Vec3::splat(decoded(200, Encoding::Direct));
        for (pixel, b) in beauty.iter().enumerate().skip(1) {
            assert_close(*b, card, &format!("pixel {pixel} sees the card"));
            assert_eq!(film.object[pixel], 1, "pixel {pixel} hits the card");
        }
    }
}

#[test]
fn cut_out_texels_let_secondary_rays_through() {
    // A mirror floor under the camera: the reflected rays climb to the card's underside (unlit:
    // it faces away from the light) at its texel centres, and through the cut-out texel reach
    // the background.
    let dir = TempDir::new("cutout-secondary");
    let mirror =
        "ambient: (0, 0, 0), diffuse: (0, 0, 0), specular: (0, 0, 0), reflectivity: (1, 1, 1)";
    let sky = ", mode: Trace, background: (0.25, 0.5, 0.75)";
    let scene = cutout_scene(&dir, 0.5, 1.5, mirror, sky);
    for packets in [true, false] {
        let beauty = render(&flat(&scene), packets).beauty();
        assert_close(
            beauty[0],
            Vec3::new(0.25, 0.5, 0.75),
            "the sky through the cut-out",
        );
        for (pixel, b) in beauty.iter().enumerate().skip(1) {
            assert_eq!(
                *b,
                Vec3::ZERO,
                "pixel {pixel} reflects the card's dark underside"
            );
        }
    }
}

fn load_error(path: &Path) -> (String, String) {
    match feny::scene::load(path) {
        Ok(_) => panic!("{} should fail to load", path.display()),
        Err(e) => (e.to_string(), e.report()),
    }
}

#[test]
fn a_missing_texture_is_an_error_at_the_ron_line_naming_it() {
    let dir = TempDir::new("texture-missing-ron");
    write_png(&dir.path("checker.png"), 2, 2, &TEXELS);
    let scene = dir.write(
        "s.ron",
        &quad_scene(
            2,
            "Direct",
            "Sphere(), Material(diffuse_map: \"checker.png\",\n            specular_map: \"gone.png\")",
        ),
    );
    let (message, report) = load_error(&scene);
    assert_eq!(
        message,
        format!(
            "{}:7:27: texture `{}`: no such file",
            scene.display(),
            dir.path("gone.png").display()
        )
    );
    assert!(
        report.contains("Help: the path is relative to the folder of the file that names it"),
        "{report}"
    );
}

#[test]
fn a_broken_texture_is_an_error_at_the_mtl_line_naming_it() {
    let dir = TempDir::new("texture-broken-mtl");
    dir.write("quad.obj", QUAD_OBJ);
    dir.write(
        "quad.mtl",
        "newmtl quad\nKd 0.5 0.5 0.5\n  map_Kd  broken.png\n",
    );
    dir.write("broken.png", "this is not a PNG file");
    let scene = dir.write(
        "s.ron",
        &quad_scene(2, "Direct", r#"Mesh(file: "quad.obj")"#),
    );
    let (message, _) = load_error(&scene);
    assert_eq!(
        message,
        format!(
            "{}:3:11: texture `{}`: cannot decode the texture: Format error decoding Png: Invalid PNG signature.",
            dir.path("quad.mtl").display(),
            dir.path("broken.png").display()
        )
    );
}

#[test]
fn a_texture_used_by_several_materials_is_read_once() {
    let dir = TempDir::new("texture-once");
    quad_files(&dir);
    std::fs::create_dir(dir.path("sub")).unwrap();
    let scene = dir.write(
        "s.ron",
        r#"(
    materials: {
        "a": (diffuse_map: "checker.png"),
        "b": (ambient_map: "./checker.png", specular_map: Texture(file: "sub/../checker.png", scale: (2, 2))),
    },
    entities: [
        [Camera(eye: (0, 0, 1), target: (0, 0, 0))],
        [Sphere(), Material("a")],
        [Sphere(), Material("b"), Transform(translation: (3, 0, 0))],
        [Mesh(file: "quad.obj")],
    ],
)"#,
    );
    let scene = common::load_file(&scene);
    assert_eq!(scene.textures.images.len(), 1, "one image");
    // Three uses in the scene file, one in the MTL file, each with its own scale.
    assert_eq!(scene.textures.bindings.len(), 4);
    assert!(scene.textures.bindings.iter().all(|b| b.image == 0));
    assert_eq!(scene.textures.bindings[2].scale, glam::Vec2::splat(2.0));
}
