//! Per-pixel analytic checks of every term and light type, through the whole pipeline
//! (RON text → world → flat scene → packets → shading → film).
//!
//! Each scene renders a 1×1 image: its one ray goes through the pixel centre, straight along
//! the camera's forward axis, so it hits the camera target. The expected values are the worked
//! values of `spec/lighting.md`, or are computed here from the equation written out by hand.
#![allow(
    clippy::excessive_precision,
    reason = "the spec's worked values, digit for digit"
)]

mod common;

use feny::film::Film;
use feny::slots::{self, LightTerm};
use glam::Vec3;

fn render_src(src: &str) -> Film {
    common::render_film(&common::flat_from_str(src))
}

fn assert_close(got: Vec3, want: Vec3, tolerance: f32, what: &str) {
    assert!(
        (got - want).abs().max_element() <= tolerance,
        "{what}: got {got}, want {want}"
    );
}

/// The worked example: plane y = 0, eye (0,1,2) looking at the origin.
fn worked_scene(light: &str, specular: &str, camera_target: &str) -> String {
    format!(
        r#"(
        settings: (width: 1, height: 1, specular: {specular}),
        ambient: (0.1, 0.1, 0.1),
        entities: [
            [Camera(eye: (0, 1, 2), target: {camera_target}, fov: 30)],
            [Plane(normal: (0, 1, 0)), Material(ambient: (0.2, 0.2, 0.2), diffuse: (0.8, 0.4, 0.2),
                specular: (0.5, 0.5, 0.5), shininess: 16)],
            [Name("lamp"), {light}],
        ],
    )"#
    )
}

const WORKED_POINT: &str = "PointLight(position: (1, 2, 0), ambient: (0.1, 0.1, 0.1), \
     diffuse: (1, 1, 1), specular: (1, 1, 1), attenuation: (1, 0.1, 0.05))";

#[test]
fn worked_point_light_phong_pixel() {
    let film = render_src(&worked_scene(WORKED_POINT, "Phong", "(0, 0, 0)"));
    assert_close(
        film.beauty()[0],
        Vec3::new(0.519_144_0, 0.276_358_1, 0.154_965_2),
        2e-6,
        "Phong C",
    );
}

#[test]
fn worked_point_light_blinn_phong_pixel() {
    let film = render_src(&worked_scene(WORKED_POINT, "BlinnPhong", "(0, 0, 0)"));
    assert_close(
        film.beauty()[0],
        Vec3::new(0.529_040_9, 0.286_255_0, 0.164_862_1),
        2e-6,
        "Blinn-Phong C",
    );
}

#[test]
fn worked_example_terms_land_in_their_own_buffers() {
    let film = render_src(&worked_scene(WORKED_POINT, "Phong", "(0, 0, 0)"));
    let f_att = 1.0 / (1.0 + 0.1 * 5f32.sqrt() + 0.05 * 5.0);
    let n_dot_l = 2.0 / 5f32.sqrt();
    let slot = |s: usize| film.slot(s)[0];
    assert_close(slot(slots::EMISSION), Vec3::ZERO, 0.0, "emission");
    assert_close(slot(slots::BACKGROUND), Vec3::ZERO, 0.0, "background");
    assert_close(
        slot(slots::GLOBAL_AMBIENT),
        Vec3::splat(0.02),
        1e-7,
        "global ambient",
    );
    assert_close(
        slot(slots::light_slot(0, LightTerm::Ambient)),
        Vec3::splat(0.02 * f_att),
        1e-6,
        "light ambient (attenuated, as OpenGL)",
    );
    assert_close(
        slot(slots::light_slot(0, LightTerm::Diffuse)),
        f_att * n_dot_l * Vec3::new(0.8, 0.4, 0.2),
        1e-6,
        "diffuse",
    );
    assert_close(
        slot(slots::light_slot(0, LightTerm::Specular)),
        Vec3::splat(f_att * 0.5 * 0.4f32.powi(16)),
        1e-6,
        "Phong specular: (R·V)^16 with R·V = 0.4",
    );
    // The named, summed components are what `--terms` writes.
    let sum: Vec3 = ["background", "emission", "ambient", "diffuse", "specular"]
        .iter()
        .map(|c| film.component(c).expect("known component")[0])
        .sum();
    assert_close(
        sum,
        film.beauty()[0],
        1e-6,
        "components add up to the image",
    );
}

/// Spotlight at (0,4,0), axis down, β = 30°, r = 8, seen at three points of the plane.
fn spot_at(target_x: f32, exponent: u32) -> Film {
    let spot = format!(
        "SpotLight(position: (0, 4, 0), axis: (0, -1, 0), half_angle: 30, exponent: {exponent}, \
         ambient: (0.1, 0.1, 0.1), diffuse: (1, 1, 1), specular: (0, 0, 0), attenuation: (1, 0, 0))"
    );
    render_src(&worked_scene(
        &spot,
        "Phong",
        &format!("({target_x}, 0, 0)"),
    ))
}

#[test]
fn spotlight_cone_factor_at_the_worked_points() {
    let diffuse = |f: &Film| f.slot(slots::light_slot(0, LightTerm::Diffuse))[0];
    let ambient = |f: &Film| f.slot(slots::light_slot(0, LightTerm::Ambient))[0];
    let kd = Vec3::new(0.8, 0.4, 0.2);
    // δ = 0: s = 1, n·L = 1.
    let centre = spot_at(0.0, 8);
    assert_close(diffuse(&centre), kd, 2e-6, "spot on axis");
    // δ = 14.036°: s = 0.7846649, n·L = cos δ = 4/√17.
    let off_axis = spot_at(1.0, 8);
    let cos_delta = 4.0 / 17f32.sqrt();
    assert_close(
        diffuse(&off_axis),
        0.784_664_9 * cos_delta * kd,
        3e-6,
        "spot off axis",
    );
    assert_close(
        ambient(&off_axis),
        0.784_664_9 * Vec3::splat(0.02),
        1e-6,
        "spot ambient",
    );
    // δ = 36.87° ≥ β: nothing, its ambient part neither (as OpenGL).
    let outside = spot_at(3.0, 8);
    assert_eq!(diffuse(&outside), Vec3::ZERO);
    assert_eq!(ambient(&outside), Vec3::ZERO);
    // r = 0: constant inside the cone.
    let flat = spot_at(1.0, 0);
    assert_close(diffuse(&flat), cos_delta * kd, 2e-6, "r = 0");
}

#[test]
fn directional_light_has_no_attenuation_and_ignores_position() {
    let light = "DirectionalLight(direction: (0, -1, -1), ambient: (0.5, 0.5, 0.5), \
                 diffuse: (1, 0.5, 0.25), specular: (0, 0, 0))";
    let film = render_src(&worked_scene(light, "Phong", "(0, 0, 0)"));
    let n_dot_l = 1.0 / 2f32.sqrt();
    assert_close(
        film.slot(slots::light_slot(0, LightTerm::Diffuse))[0],
        n_dot_l * Vec3::new(0.8, 0.2, 0.05),
        1e-6,
        "directional diffuse",
    );
    assert_close(
        film.slot(slots::light_slot(0, LightTerm::Ambient))[0],
        Vec3::splat(0.1),
        1e-7,
        "directional ambient, unattenuated",
    );
}

#[test]
fn light_behind_the_surface_gives_ambient_only() {
    // The plane is two-sided: seen from above, its normal faces up, and a light below it gives
    // n·L < 0: no diffuse and no specular, but its ambient part still counts.
    let light =
        "PointLight(position: (1, -2, 0), ambient: (0.1, 0.1, 0.1), attenuation: (1, 0, 0))";
    let film = render_src(&worked_scene(light, "Phong", "(0, 0, 0)"));
    assert_eq!(
        film.slot(slots::light_slot(0, LightTerm::Diffuse))[0],
        Vec3::ZERO
    );
    assert_eq!(
        film.slot(slots::light_slot(0, LightTerm::Specular))[0],
        Vec3::ZERO
    );
    assert_close(
        film.slot(slots::light_slot(0, LightTerm::Ambient))[0],
        Vec3::splat(0.02),
        1e-7,
        "ambient",
    );
}

#[test]
fn attenuation_is_clamped_at_one() {
    // c0 = 0.25 gives 1/(c0 + ...) = 4 at d ≈ 0: clamped to 1, so the light is at full strength.
    let light = "PointLight(position: (0, 0.5, 0), diffuse: (1, 1, 1), specular: (0, 0, 0), \
                 attenuation: (0.25, 0, 0))";
    let film = render_src(&worked_scene(light, "Phong", "(0, 0, 0)"));
    assert_close(
        film.slot(slots::light_slot(0, LightTerm::Diffuse))[0],
        Vec3::new(0.8, 0.4, 0.2),
        1e-6,
        "clamped attenuation",
    );
}

#[test]
fn emission_and_background_are_their_own_terms() {
    let src = r#"(
        settings: (width: 2, height: 1, background: (0.25, 0.5, 0.75)),
        ambient: (0, 0, 0),
        entities: [
            [Camera(eye: (0, 0, 5), target: (0, 0, 0), fov: 10)],
            [Sphere(radius: 0.1), Transform(translation: (-0.44, 0, 0)),
             Material(emission: (0.3, 0.2, 0.1), ambient: (0, 0, 0), diffuse: (0, 0, 0))],
        ],
    )"#;
    let film = render_src(src);
    // Left pixel sees the emitter, right pixel the background.
    assert_eq!(film.slot(slots::EMISSION)[0], Vec3::new(0.3, 0.2, 0.1));
    assert_eq!(film.slot(slots::BACKGROUND)[0], Vec3::ZERO);
    assert_eq!(film.slot(slots::BACKGROUND)[1], Vec3::new(0.25, 0.5, 0.75));
    assert_eq!(film.beauty()[1], Vec3::new(0.25, 0.5, 0.75));
    assert_eq!(film.object[0], 1, "the sphere is entity 1");
    assert_eq!(film.object[1], u32::MAX);
}

#[test]
fn transformed_shapes_are_hit_where_they_are_placed() {
    // A unit cuboid scaled to 2 × 0.5 × 2 and lifted to y = 1: the ray from above hits its top
    // face at y = 1.25, normal +y.
    let src = r#"(
        settings: (width: 1, height: 1),
        entities: [
            [Camera(eye: (0, 5, 0.001), target: (0, 0, 0), fov: 10)],
            [Cuboid(size: (1, 1, 1)), Transform(translation: (0, 1, 0), scale: (2, 0.5, 2), rotation: (0, 45, 0))],
        ],
    )"#;
    let film = render_src(src);
    assert!(
        (film.depth[0] - 3.75).abs() < 1e-4,
        "depth {}",
        film.depth[0]
    );
    assert_close(film.normal[0], Vec3::Y, 1e-5, "top face normal");
}
