//! The spotlight's soft edge: `SpotLight(edge: degrees)` fades the cone from full strength at
//! `half_angle - edge` to zero at `half_angle`, by smoothstep in `cos δ`. A pixel inside the
//! fade against the analytic value, pixels inside and outside against the hard cone, and the
//! default (`edge` absent) bit-identical to `edge: 0`.

mod common;

use feny::slots::{LightTerm, light_slot};
use glam::Vec3;

/// A white floor lit only by a spotlight 4 above it, pointing straight down (no ambient, no
/// specular, no attenuation, no shadows to speak of), seen from above.
fn floor_under_a_spot(edge: Option<f32>) -> String {
    let edge = edge.map_or(String::new(), |e| format!("edge: {e}, "));
    format!(
        r#"(
    entities: [
        [Camera(eye: (0, 10, 0.001), target: (0, 0, 0), fov: 60)],
        [Plane(normal: (0, 1, 0), offset: 0), Material(ambient: (0, 0, 0), diffuse: (1, 1, 1), specular: (0, 0, 0))],
        [SpotLight(position: (0, 4, 0), axis: (0, -1, 0), half_angle: 30, {edge}exponent: 0)],
    ],
    ambient: (0, 0, 0),
    settings: (width: 64, height: 64, mode: Trace, max_depth: 1, background: (0, 0, 0)),
)"#
    )
}

/// The floor point seen through pixel `(x, y)`'s centre, and the light's diffuse there.
fn pixel(scene: &feny::flat::FlatScene, film: &feny::film::Film, x: u32, y: u32) -> (Vec3, f32) {
    let origin = scene.camera.origin();
    let dir = scene.camera.direction(x, y, 0.5, 0.5);
    let point = origin + dir * (-origin.y / dir.y);
    let i = (y * scene.settings.width + x) as usize;
    let diffuse = film.slot(light_slot(0, LightTerm::Diffuse))[i];
    (point, diffuse.x)
}

/// `cos δ` of a floor point: the angle between the spot's axis and the way to the point.
fn cos_delta(point: Vec3) -> f32 {
    let to_point = (point - Vec3::new(0.0, 4.0, 0.0)).normalize();
    -to_point.y
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[test]
fn a_pixel_inside_the_fade_has_the_smoothstep_value() {
    let scene = common::flat_from_str(&floor_under_a_spot(Some(10.0)));
    let film = common::render_film(&scene);
    let (cos_outer, cos_inner) = (30f32.to_radians().cos(), 20f32.to_radians().cos());
    // Every pixel on the middle row, by zone: inside 20°, in the fade, outside 30°.
    let (mut full, mut fading, mut dark) = (0, 0, 0);
    for x in 0..64 {
        let (point, got) = pixel(&scene, &film, x, 32);
        let c = cos_delta(point);
        // Lambert: n·L is cos δ here (the light is straight above the floor's origin).
        let want = if c <= cos_outer {
            dark += 1;
            0.0
        } else if c >= cos_inner {
            full += 1;
            c
        } else {
            fading += 1;
            c * smoothstep(cos_outer, cos_inner, c)
        };
        assert!(
            (got - want).abs() < 2e-5,
            "pixel ({x}, 32), δ = {:.3}°: {got} vs analytic {want}",
            c.acos().to_degrees()
        );
    }
    assert!(
        full > 2 && fading > 2 && dark > 2,
        "{full} full, {fading} fading, {dark} dark"
    );
}

#[test]
fn the_fade_is_strictly_between_the_hard_cone_and_zero() {
    let soft = common::flat_from_str(&floor_under_a_spot(Some(10.0)));
    let hard = common::flat_from_str(&floor_under_a_spot(Some(0.0)));
    let (soft_film, hard_film) = (common::render_film(&soft), common::render_film(&hard));
    let mut in_fade = 0;
    for x in 0..64 {
        let (point, s) = pixel(&soft, &soft_film, x, 32);
        let (_, h) = pixel(&hard, &hard_film, x, 32);
        let degrees = cos_delta(point).acos().to_degrees();
        if !(19.9..=30.1).contains(&degrees) {
            assert_eq!(
                s, h,
                "outside the fade the soft cone is the hard one (δ = {degrees}°)"
            );
        } else if (20.1..29.9).contains(&degrees) {
            assert!(s > 0.0 && s < h, "δ = {degrees}°: {s} not in (0, {h})");
            in_fade += 1;
        }
    }
    assert!(in_fade > 2, "{in_fade} pixels in the fade");
}

#[test]
fn no_edge_is_the_hard_cone_bit_for_bit() {
    let absent = common::render_film(&common::flat_from_str(&floor_under_a_spot(None)));
    let zero = common::render_film(&common::flat_from_str(&floor_under_a_spot(Some(0.0))));
    assert!(absent == zero);
    let scene = common::flat_from_str(&floor_under_a_spot(None));
    let light = &scene.lights.spot[0];
    assert_eq!(light.cos_full.to_bits(), light.cos_half_angle.to_bits());
}

#[test]
fn a_negative_edge_is_a_located_error() {
    let text = floor_under_a_spot(Some(-5.0));
    let Err(e) = feny::scene::load_str(std::path::Path::new("s.ron"), text.clone()) else {
        panic!("a negative edge must be refused");
    };
    let offset = text.find("-5").expect("the edge in the scene");
    assert_eq!(
        format!("{e}"),
        format!(
            "{}: `edge` of the spotlight of entity 3 must be a finite number >= 0, found -5",
            common::location("s.ron", &text, offset)
        )
    );
}
