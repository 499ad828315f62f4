//! Ray–shape intersection for the analytic shapes, in object space.
//!
//! Rays arrive in the object's space with their direction *not* renormalised, so the `t` found
//! here is the same `t` as along the world-space ray and can be compared across objects.

use glam::Vec3;

use crate::accel::Ray;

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
