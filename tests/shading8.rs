//! The 8-wide light loop (`shade::lighting::{point8, directional8, spot8}`) against the
//! single-point functions, lane by lane, bit for bit: random points, normals facing toward and
//! away from the light, per-lane materials (zero and non-zero `k_s`, shininess 0, 1, 40 and
//! 2000), point lights with every mix of `c0, c1, c2` (including an all-zero denominator and a
//! lane exactly at the light), spotlights with hard and soft edges and exponents 0 to 12,
//! directional lights, both specular models.

mod rng;

use feny::flat::lights::{DirectionalLight, PointLight, SpotLight};
use feny::scene::{LightColors, Material, SpecularModel};
use feny::shade::lighting::{self, LightTerms, LightTerms8, SurfacePoint, SurfacePoints8};
use glam::Vec3;
use rng::Rng;

fn colors(rng: &mut Rng) -> LightColors {
    LightColors {
        ambient: rng.color() * 0.3,
        diffuse: rng.color(),
        specular: if rng.pick(5) == 0 {
            Vec3::ZERO
        } else {
            rng.color()
        },
    }
}

fn material(rng: &mut Rng) -> Material {
    Material {
        ambient: rng.color(),
        diffuse: rng.color(),
        specular: if rng.pick(4) == 0 {
            Vec3::ZERO
        } else {
            rng.color()
        },
        shininess: [0.0, 1.0, 40.0, 2000.0, rng.range(0.0, 100.0)][rng.pick(5) as usize],
        ..Material::default()
    }
}

/// 8 random points and materials around the origin, one of them sometimes at `at`.
fn points(rng: &mut Rng, at: Vec3) -> ([SurfacePoint; 8], [Material; 8], SurfacePoints8) {
    let mut soa = SurfacePoints8::default();
    let mut ps = [SurfacePoint {
        position: Vec3::ZERO,
        normal: Vec3::Y,
        to_viewer: Vec3::Y,
    }; 8];
    let mut ms = [Material::default(); 8];
    for l in 0..8 {
        let position = if rng.pick(16) == 0 { at } else { rng.vec(4.0) };
        ps[l] = SurfacePoint {
            position,
            normal: rng.vec(1.0).normalize_or(Vec3::Y),
            to_viewer: rng.vec(1.0).normalize_or(Vec3::Z),
        };
        ms[l] = material(rng);
        soa.set(l, &ps[l], &ms[l]);
    }
    (ps, ms, soa)
}

fn same(a: &LightTerms, b: &LightTerms) -> bool {
    let bits =
        |t: &LightTerms| [t.ambient, t.diffuse, t.specular].map(|v| v.to_array().map(f32::to_bits));
    bits(a) == bits(b)
}

/// Compares all lanes; returns how many lanes had diffuse and specular light.
fn compare(
    what: &str,
    round: usize,
    wide: &LightTerms8,
    single: impl Fn(usize) -> LightTerms,
) -> (usize, usize) {
    let (mut diffuse, mut specular) = (0, 0);
    for l in 0..8 {
        let (got, want) = (wide.lane(l), single(l));
        assert!(
            same(&got, &want),
            "{what}, round {round}, lane {l}: 8-wide {got:?}, single {want:?}"
        );
        diffuse += usize::from(want.diffuse != Vec3::ZERO);
        specular += usize::from(want.specular != Vec3::ZERO);
    }
    (diffuse, specular)
}

const MODELS: [SpecularModel; 2] = [SpecularModel::Phong, SpecularModel::BlinnPhong];

#[test]
fn point_lights_8_wide_match_the_single_point_terms() {
    let mut rng = Rng(0x0123_4567_89AB_CDEF);
    let (mut diffuse, mut specular) = (0, 0);
    for round in 0..3000 {
        let c = |rng: &mut Rng| {
            if rng.pick(3) == 0 {
                0.0
            } else {
                rng.range(0.0, 0.5)
            }
        };
        let light = PointLight {
            position: rng.vec(6.0),
            colors: colors(&mut rng),
            attenuation: Vec3::new(c(&mut rng), c(&mut rng), c(&mut rng)),
            slot: 0,
        };
        let (ps, ms, soa) = points(&mut rng, light.position);
        let model = MODELS[round % 2];
        let (d, s) = compare(
            "point",
            round,
            &lighting::point8(&light, &soa, model),
            |l| lighting::point(&light, &ms[l], &ps[l], model, true),
        );
        diffuse += d;
        specular += s;
    }
    assert!(diffuse > 3000 && specular > 3000, "{diffuse} / {specular}");
}

#[test]
fn directional_lights_8_wide_match_the_single_point_terms() {
    let mut rng = Rng(0xFEDC_BA98_7654_3210);
    let (mut diffuse, mut specular) = (0, 0);
    for round in 0..3000 {
        let light = DirectionalLight {
            to_light: rng.vec(1.0).normalize_or(Vec3::Y),
            colors: colors(&mut rng),
            slot: 0,
        };
        let (ps, ms, soa) = points(&mut rng, Vec3::ZERO);
        let model = MODELS[round % 2];
        let (d, s) = compare(
            "directional",
            round,
            &lighting::directional8(&light, &soa, model),
            |l| lighting::directional(&light, &ms[l], &ps[l], model, true),
        );
        diffuse += d;
        specular += s;
    }
    assert!(diffuse > 3000 && specular > 3000, "{diffuse} / {specular}");
}

#[test]
fn spotlights_8_wide_match_the_single_point_terms() {
    let mut rng = Rng(0x1111_2222_3333_4444);
    let (mut diffuse, mut specular) = (0, 0);
    for round in 0..3000 {
        let half_angle = rng.range(5.0, 90.0);
        let edge = if rng.pick(2) == 0 {
            0.0
        } else {
            rng.range(0.0, half_angle * 1.2)
        };
        let position = rng.vec(2.0) + Vec3::new(0.0, 5.0, 0.0);
        let light = SpotLight {
            position,
            axis: (rng.vec(1.0) - position).normalize_or(Vec3::NEG_Y),
            cos_half_angle: half_angle.to_radians().cos(),
            cos_full: (half_angle - edge.min(half_angle)).to_radians().cos(),
            exponent: rng.pick(13),
            colors: colors(&mut rng),
            attenuation: Vec3::new(1.0, rng.range(0.0, 0.2), rng.range(0.0, 0.05)),
            slot: 0,
        };
        let (ps, ms, soa) = points(&mut rng, light.position);
        let model = MODELS[round % 2];
        let (d, s) = compare("spot", round, &lighting::spot8(&light, &soa, model), |l| {
            lighting::spot(&light, &ms[l], &ps[l], model, true)
        });
        diffuse += d;
        specular += s;
    }
    assert!(diffuse > 2000 && specular > 2000, "{diffuse} / {specular}");
}
