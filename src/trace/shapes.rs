//! Ray–shape intersection for the analytic shapes, in object space.
//!
//! Rays arrive in the object's space with their direction *not* renormalised, so the `t` found
//! here is the same `t` as along the world-space ray and can be compared across objects.
//!
//! Each test exists twice: for one ray, and for 8 rays at once in structure-of-arrays form
//! ([`Rays8`], `wide::f32x8`). The 8-wide tests perform the same IEEE operations in the same
//! order as the single-ray ones (no fused multiply-add, `a < b ? a : b` minima as glam's), so
//! every lane's `t` is bit-identical to the single-ray answer for that lane.

use glam::{Affine3A, Vec3};
use wide::f32x8;

use crate::accel::{PACKET_LANES, Ray, RayPacket};

/// Nearest root of the ray–sphere quadratic in `(t_min, t_max)`.
///
/// `a t² + 2 b t + c = 0` with `a = d·d`, `b = o·d`, `c = o·o − r²`. The discriminant is
/// evaluated as `a (r² − |o − (b/a) d|²)` (Hearn & Baker; pbrt-v4 §6.8.1), which loses far
/// less precision than `b² − ac` when the sphere is small against its distance, and the roots
/// as `q/a` and `c/q`, `q = −(b + sign(b)·√disc)` (Numerical Recipes), avoiding cancellation.
#[inline]
pub fn sphere(ray: &Ray, radius: f32) -> Option<f32> {
    let (o, d) = (ray.origin, ray.dir);
    let a = d.dot(d);
    let b = o.dot(d);
    let c = o.dot(o) - radius * radius;
    let f = o - d * (b / a);
    let disc = a * (radius * radius - f.dot(f));
    if disc < 0.0 || a == 0.0 {
        return None;
    }
    let q = -(b + b.signum() * disc.sqrt());
    let (mut t0, mut t1) = (q / a, c / q);
    if t0 > t1 {
        std::mem::swap(&mut t0, &mut t1);
    }
    if t0 > ray.t_min && t0 < ray.t_max {
        Some(t0)
    } else if t1 > ray.t_min && t1 < ray.t_max {
        Some(t1)
    } else {
        None
    }
}

/// The plane `n·p = offset`.
#[inline]
pub fn plane(ray: &Ray, normal: Vec3, offset: f32) -> Option<f32> {
    let denom = normal.dot(ray.dir);
    if denom == 0.0 {
        return None;
    }
    let t = (offset - normal.dot(ray.origin)) / denom;
    (t > ray.t_min && t < ray.t_max).then_some(t)
}

/// The box `[-half, half]` by the slab method (Kay & Kajiya 1986): the entry `t`, or the exit
/// `t` when the origin is inside.
#[inline]
pub fn cuboid(ray: &Ray, half: Vec3) -> Option<f32> {
    let inv = ray.dir.recip();
    let t0 = (-half - ray.origin) * inv;
    let t1 = (half - ray.origin) * inv;
    let near = t0.min(t1).max_element();
    let far = t0.max(t1).min_element();
    if near > far {
        return None;
    }
    if near > ray.t_min && near < ray.t_max {
        Some(near)
    } else if far > ray.t_min && far < ray.t_max {
        Some(far)
    } else {
        None
    }
}

/// Object-space normal of the box at a surface point: the axis the point is farthest out on,
/// relative to the half size.
#[inline]
pub fn cuboid_normal(p: Vec3, half: Vec3) -> Vec3 {
    let q = (p / half).abs();
    if q.x >= q.y && q.x >= q.z {
        Vec3::new(p.x.signum(), 0.0, 0.0)
    } else if q.y >= q.z {
        Vec3::new(0.0, p.y.signum(), 0.0)
    } else {
        Vec3::new(0.0, 0.0, p.z.signum())
    }
}

/// Up to 8 rays in structure-of-arrays form, `[axis]` of 8 lanes.
#[derive(Debug, Clone, Copy)]
pub struct Rays8 {
    /// Origins, per axis.
    pub origin: [f32x8; 3],
    /// Directions (not renormalised), per axis.
    pub dir: [f32x8; 3],
    /// Per-lane lower ends of the search interval (exclusive).
    pub t_min: f32x8,
    /// Per-lane upper ends of the search interval (exclusive).
    pub t_max: f32x8,
}

impl Rays8 {
    /// The 8 lanes of a packet (active or not: callers mask the answers).
    #[inline]
    pub fn from_packet(p: &RayPacket) -> Rays8 {
        Rays8 {
            origin: p.origin.map(f32x8::from),
            dir: p.dir.map(f32x8::from),
            t_min: f32x8::from(p.t_min),
            t_max: f32x8::from(p.t_max),
        }
    }

    /// The rays moved into an object's space, as `Affine3A::transform_point3` and
    /// `Mat3A::mul_vec3` move one ray: `((x·o.x + y·o.y) + z·o.z) + translation`, per axis.
    #[inline]
    pub fn transformed(&self, m: &Affine3A) -> Rays8 {
        let axes = [m.matrix3.x_axis, m.matrix3.y_axis, m.matrix3.z_axis];
        let apply = |v: &[f32x8; 3], k: usize| {
            f32x8::splat(axes[0][k]) * v[0]
                + f32x8::splat(axes[1][k]) * v[1]
                + f32x8::splat(axes[2][k]) * v[2]
        };
        Rays8 {
            origin: std::array::from_fn(|k| {
                apply(&self.origin, k) + f32x8::splat(m.translation[k])
            }),
            dir: std::array::from_fn(|k| apply(&self.dir, k)),
            ..*self
        }
    }

    /// Lane `l` as a single ray.
    #[inline]
    pub fn lane(&self, l: usize) -> Ray {
        let pick = |v: &f32x8| v.to_array()[l];
        Ray {
            origin: Vec3::new(
                pick(&self.origin[0]),
                pick(&self.origin[1]),
                pick(&self.origin[2]),
            ),
            dir: Vec3::new(pick(&self.dir[0]), pick(&self.dir[1]), pick(&self.dir[2])),
            t_min: pick(&self.t_min),
            t_max: pick(&self.t_max),
        }
    }
}

/// Per-lane hits of an 8-wide test: `t[l]` is meaningful where bit `l` of `mask` is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hits8 {
    /// Hit distances.
    pub t: [f32; PACKET_LANES],
    /// Bit `l` set: lane `l` hit within its interval.
    pub mask: u8,
}

/// `a·b` per lane in glam's order, `(x·x + y·y) + z·z`.
#[inline(always)]
fn dot8(a: &[f32x8; 3], b: &[f32x8; 3]) -> f32x8 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The dot product of a constant vector with 8 vectors, as `Vec3::dot(n, v)`.
#[inline(always)]
fn dot_const8(n: Vec3, v: &[f32x8; 3]) -> f32x8 {
    f32x8::splat(n.x) * v[0] + f32x8::splat(n.y) * v[1] + f32x8::splat(n.z) * v[2]
}

/// glam's `min`: `a < b ? a : b` (so a NaN `a` gives `b`, like the scalar tests).
#[inline(always)]
fn min8(a: f32x8, b: f32x8) -> f32x8 {
    a.simd_lt(b).select(a, b)
}

/// glam's `max`: `a > b ? a : b`.
#[inline(always)]
fn max8(a: f32x8, b: f32x8) -> f32x8 {
    a.simd_gt(b).select(a, b)
}

/// The bit mask of the lanes where `m` is true.
#[inline(always)]
fn bits(m: f32x8) -> u8 {
    m.to_bitmask() as u8
}

/// Of two candidate roots, the nearer one inside `(t_min, t_max)`, else the farther one when
/// it is inside (the `if … else if …` of the single-ray tests).
#[inline(always)]
fn first_inside(rays: &Rays8, near: f32x8, far: f32x8, reject: u8) -> Hits8 {
    let near_in = near.simd_gt(rays.t_min) & near.simd_lt(rays.t_max);
    let far_in = far.simd_gt(rays.t_min) & far.simd_lt(rays.t_max);
    Hits8 {
        t: near_in.select(near, far).to_array(),
        mask: bits(near_in | far_in) & !reject,
    }
}

/// [`sphere`] for 8 rays.
#[inline]
pub fn sphere8(rays: &Rays8, radius: f32) -> Hits8 {
    let (o, d) = (&rays.origin, &rays.dir);
    let zero = f32x8::ZERO;
    let r2 = f32x8::splat(radius * radius);
    let a = dot8(d, d);
    let b = dot8(o, d);
    let c = dot8(o, o) - r2;
    let b_over_a = b / a;
    let f = [
        o[0] - d[0] * b_over_a,
        o[1] - d[1] * b_over_a,
        o[2] - d[2] * b_over_a,
    ];
    let disc = a * (r2 - dot8(&f, &f));
    let reject = bits(disc.simd_lt(zero) | a.simd_eq(zero));
    // `signum` of a non-NaN `b` is 1 with `b`'s sign (a NaN `b` makes `q` NaN either way).
    let sign = b & f32x8::splat(-0.0);
    let q = -(b + (f32x8::ONE | sign) * disc.sqrt());
    let (t0, t1) = (q / a, c / q);
    let swap = t0.simd_gt(t1);
    first_inside(rays, swap.select(t1, t0), swap.select(t0, t1), reject)
}

/// [`plane`] for 8 rays.
#[inline]
pub fn plane8(rays: &Rays8, normal: Vec3, offset: f32) -> Hits8 {
    let denom = dot_const8(normal, &rays.dir);
    let t = (f32x8::splat(offset) - dot_const8(normal, &rays.origin)) / denom;
    let inside = t.simd_gt(rays.t_min) & t.simd_lt(rays.t_max) & denom.simd_ne(f32x8::ZERO);
    Hits8 {
        t: t.to_array(),
        mask: bits(inside),
    }
}

/// [`cuboid`] for 8 rays.
#[inline]
pub fn cuboid8(rays: &Rays8, half: Vec3) -> Hits8 {
    let slab = |k: usize| {
        let inv = f32x8::ONE / rays.dir[k];
        let t0 = (f32x8::splat(-half[k]) - rays.origin[k]) * inv;
        let t1 = (f32x8::splat(half[k]) - rays.origin[k]) * inv;
        (min8(t0, t1), max8(t0, t1))
    };
    let (lo_x, hi_x) = slab(0);
    let (lo_y, hi_y) = slab(1);
    let (lo_z, hi_z) = slab(2);
    // glam's max_element / min_element: max(max(x, y), z).
    let near = max8(max8(lo_x, lo_y), lo_z);
    let far = min8(min8(hi_x, hi_y), hi_z);
    first_inside(rays, near, far, bits(near.simd_gt(far)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: Vec3, d: Vec3) -> Ray {
        Ray {
            origin: o,
            dir: d,
            t_min: 0.0,
            t_max: f32::INFINITY,
        }
    }

    #[test]
    fn sphere_front_and_inside_hits() {
        let r = ray(Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(sphere(&r, 1.0), Some(4.0));
        let inside = ray(Vec3::ZERO, Vec3::X);
        assert_eq!(sphere(&inside, 2.0), Some(2.0));
        let miss = ray(Vec3::new(0.0, 1.5, 5.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(sphere(&miss, 1.0), None);
        // Unnormalised direction: t is in units of the direction's length.
        let long = ray(Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, -2.0));
        assert_eq!(sphere(&long, 1.0), Some(2.0));
    }

    #[test]
    fn plane_and_parallel_ray() {
        let r = ray(Vec3::new(0.0, 2.0, 0.0), Vec3::new(0.0, -1.0, 0.0));
        assert_eq!(plane(&r, Vec3::Y, 0.5), Some(1.5));
        assert_eq!(plane(&ray(Vec3::Y, Vec3::X), Vec3::Y, 0.0), None);
    }

    #[test]
    fn cuboid_entry_exit_and_normal() {
        let r = ray(Vec3::new(3.0, 0.2, 0.1), Vec3::new(-1.0, 0.0, 0.0));
        assert_eq!(cuboid(&r, Vec3::ONE), Some(2.0));
        assert_eq!(cuboid_normal(Vec3::new(1.0, 0.2, 0.1), Vec3::ONE), Vec3::X);
        let inside = ray(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(cuboid(&inside, Vec3::new(1.0, 1.0, 0.5)), Some(0.5));
        // A ray along a face plane (direction component 0) must not produce NaN.
        let grazing = ray(Vec3::new(-3.0, 0.0, 0.0), Vec3::X);
        assert_eq!(cuboid(&grazing, Vec3::ONE), Some(2.0));
    }
}
