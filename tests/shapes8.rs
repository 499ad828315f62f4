//! The 8-wide analytic shape tests (`trace::shapes::{sphere8, plane8, cuboid8}`) against the
//! single-ray ones, lane by lane, bit for bit, on random rays: hits from outside, origins
//! inside, misses, grazing rays (tangent to the sphere, along a box face), rays parallel to a
//! plane, zero direction components, unnormalised directions and cut-off intervals. Also the
//! SoA move into object space against glam's `transform_point3` / `mul_vec3`.

mod rng;

use feny::accel::{Ray, RayPacket};
use feny::trace::shapes::{self, Hits8, Rays8};
use glam::{Affine3A, Quat, Vec3};
use rng::Rng;

/// A random search interval: mostly `(0, ∞)`, sometimes cut off on either side.
fn interval(rng: &mut Rng) -> (f32, f32) {
    match rng.pick(4) {
        0 => (rng.range(0.0, 3.0), f32::INFINITY),
        1 => (0.0, rng.range(0.1, 6.0)),
        _ => (0.0, f32::INFINITY),
    }
}

/// Zeroes some direction components (axis-aligned rays), and sometimes scales the direction.
fn shaped_direction(rng: &mut Rng, mut d: Vec3) -> Vec3 {
    for k in 0..3 {
        if rng.pick(6) == 0 {
            d[k] = 0.0;
        }
    }
    if rng.pick(3) == 0 {
        d *= rng.range(0.2, 4.0);
    }
    d
}

fn packet_of(rays: &[Ray; 8]) -> Rays8 {
    let mut packet = RayPacket::default();
    for (l, r) in rays.iter().enumerate() {
        packet.set(l, r);
    }
    Rays8::from_packet(&packet)
}

/// Compares an 8-wide answer with the single-ray one lane by lane; returns (hits, misses).
fn compare(
    what: &str,
    round: usize,
    rays: &[Ray; 8],
    wide: Hits8,
    single: impl Fn(&Ray) -> Option<f32>,
) -> (usize, usize) {
    let (mut hits, mut misses) = (0, 0);
    for (l, ray) in rays.iter().enumerate() {
        let expected = single(ray);
        let got = (wide.mask & (1 << l) != 0).then_some(wide.t[l]);
        assert_eq!(
            got.map(f32::to_bits),
            expected.map(f32::to_bits),
            "{what}, round {round}, lane {l}: {ray:?}: 8-wide {got:?}, single {expected:?}"
        );
        if expected.is_some() {
            hits += 1;
        } else {
            misses += 1;
        }
    }
    (hits, misses)
}

#[test]
fn sphere8_matches_the_single_ray_sphere_bit_for_bit() {
    let mut rng = Rng(0x1234_5678_9ABC_DEF1);
    let (mut hits, mut misses) = (0, 0);
    for round in 0..4000 {
        let radius = rng.range(0.05, 2.0);
        let rays: [Ray; 8] = std::array::from_fn(|_| {
            let (t_min, t_max) = interval(&mut rng);
            let (origin, dir) = match rng.pick(4) {
                // From outside toward a point near the sphere (hits and near misses).
                0 => {
                    let origin = rng.vec(6.0);
                    let aim = rng.vec(radius * 1.3);
                    (origin, aim - origin)
                }
                // From inside.
                1 => (rng.vec(radius * 0.5), rng.vec(1.0)),
                // Grazing: along a tangent through a point of the surface.
                2 => {
                    let p = rng.vec(1.0).normalize_or(Vec3::X) * radius;
                    let tangent = p.any_orthonormal_vector();
                    (p - tangent * rng.range(1.0, 5.0), tangent)
                }
                // Anything.
                _ => (rng.vec(8.0), rng.vec(1.0)),
            };
            Ray {
                origin,
                dir: shaped_direction(&mut rng, dir),
                t_min,
                t_max,
            }
        });
        let (h, m) = compare(
            "sphere",
            round,
            &rays,
            shapes::sphere8(&packet_of(&rays), radius),
            |r| shapes::sphere(r, radius),
        );
        hits += h;
        misses += m;
    }
    assert!(hits > 4000 && misses > 4000, "{hits} hits, {misses} misses");
}

#[test]
fn plane8_matches_the_single_ray_plane_bit_for_bit() {
    let mut rng = Rng(0x0F0E_0D0C_0B0A_0908);
    let (mut hits, mut misses) = (0, 0);
    for round in 0..4000 {
        let normal = match rng.pick(3) {
            0 => Vec3::Y,
            1 => Vec3::new(0.0, 0.0, -1.0),
            _ => rng.vec(1.0).normalize_or(Vec3::X),
        };
        let offset = rng.range(-3.0, 3.0);
        let rays: [Ray; 8] = std::array::from_fn(|_| {
            let (t_min, t_max) = interval(&mut rng);
            let origin = rng.vec(5.0);
            let mut dir = rng.vec(1.0);
            if rng.pick(5) == 0 {
                // Parallel to the plane: n·d is exactly 0 for the axis normals.
                dir = normal.any_orthonormal_vector();
            }
            Ray {
                origin,
                dir: shaped_direction(&mut rng, dir),
                t_min,
                t_max,
            }
        });
        let (h, m) = compare(
            "plane",
            round,
            &rays,
            shapes::plane8(&packet_of(&rays), normal, offset),
            |r| shapes::plane(r, normal, offset),
        );
        hits += h;
        misses += m;
    }
    assert!(hits > 4000 && misses > 4000, "{hits} hits, {misses} misses");
}

#[test]
fn cuboid8_matches_the_single_ray_cuboid_bit_for_bit() {
    let mut rng = Rng(0xDEAD_BEEF_0BAD_F00D);
    let (mut hits, mut misses) = (0, 0);
    for round in 0..4000 {
        let half = Vec3::new(
            rng.range(0.1, 2.0),
            rng.range(0.1, 2.0),
            rng.range(0.1, 2.0),
        );
        let rays: [Ray; 8] = std::array::from_fn(|_| {
            let (t_min, t_max) = interval(&mut rng);
            let (origin, dir) = match rng.pick(4) {
                0 => {
                    let origin = rng.vec(6.0);
                    (origin, rng.vec(1.0) * half * 1.3 - origin)
                }
                1 => (rng.vec(1.0) * half * 0.9, rng.vec(1.0)),
                // Along a face plane: the origin lies exactly on the slab's boundary and the
                // direction has no component across it (0 · ∞ = NaN in the slab test).
                2 => {
                    let k = rng.pick(3) as usize;
                    let mut origin = rng.vec(5.0);
                    origin[k] = if rng.pick(2) == 0 { half[k] } else { -half[k] };
                    let mut dir = -origin + rng.vec(0.5);
                    dir[k] = 0.0;
                    (origin, dir)
                }
                _ => (rng.vec(8.0), rng.vec(1.0)),
            };
            Ray {
                origin,
                dir: shaped_direction(&mut rng, dir),
                t_min,
                t_max,
            }
        });
        let (h, m) = compare(
            "cuboid",
            round,
            &rays,
            shapes::cuboid8(&packet_of(&rays), half),
            |r| shapes::cuboid(r, half),
        );
        hits += h;
        misses += m;
    }
    assert!(hits > 4000 && misses > 4000, "{hits} hits, {misses} misses");
}

#[test]
fn rays8_move_into_object_space_like_glam() {
    let mut rng = Rng(0x5555_AAAA_3333_CCCC);
    for round in 0..500 {
        let to_world = Affine3A::from_scale_rotation_translation(
            Vec3::new(
                rng.range(0.2, 3.0),
                rng.range(0.2, 3.0),
                rng.range(0.2, 3.0),
            ),
            Quat::from_euler(
                glam::EulerRot::XYZ,
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            ),
            rng.vec(10.0),
        );
        let m = to_world.inverse();
        let rays: [Ray; 8] = std::array::from_fn(|_| Ray::new(rng.vec(10.0), rng.vec(1.0)));
        let local = packet_of(&rays).transformed(&m);
        for (l, ray) in rays.iter().enumerate() {
            let got = local.lane(l);
            let origin = m.transform_point3(ray.origin);
            let dir = m.matrix3.mul_vec3(ray.dir);
            for k in 0..3 {
                assert_eq!(
                    (got.origin[k].to_bits(), got.dir[k].to_bits()),
                    (origin[k].to_bits(), dir[k].to_bits()),
                    "round {round} lane {l} axis {k}"
                );
            }
        }
    }
}
