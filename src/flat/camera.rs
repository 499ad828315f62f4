//! The pinhole camera of `spec/camera-and-bench-rays.md`, exactly.

use glam::{DVec3, Vec3};

/// A pinhole camera's frame, precomputed in double precision.
///
/// Directions are computed in f64 in the spec's order and rounded once to f32, so feny's
/// primary rays are bit-identical to those of the Embree reference harness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// The eye, in f64 as given.
    pub eye: DVec3,
    /// `normalize(target − eye)`.
    pub forward: DVec3,
    /// `normalize(cross(forward, up))`.
    pub right: DVec3,
    /// `cross(right, forward)`.
    pub true_up: DVec3,
    /// `tan(vfov / 2)`.
    pub tan_half_fov: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

fn normalize(v: DVec3) -> DVec3 {
    let l = (v.x * v.x + v.y * v.y + v.z * v.z).sqrt();
    DVec3::new(v.x / l, v.y / l, v.z / l)
}

fn cross(a: DVec3, b: DVec3) -> DVec3 {
    DVec3::new(
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    )
}

impl PinholeCamera {
    /// A camera at `eye` looking at `target`; `vfov_deg` is the full vertical field of view.
    pub fn new(
        eye: DVec3,
        target: DVec3,
        up: DVec3,
        vfov_deg: f64,
        width: u32,
        height: u32,
    ) -> Self {
        let forward = normalize(target - eye);
        let right = normalize(cross(forward, up));
        let true_up = cross(right, forward);
        PinholeCamera {
            eye,
            forward,
            right,
            true_up,
            tan_half_fov: (vfov_deg * std::f64::consts::PI / 180.0 / 2.0).tan(),
            width,
            height,
        }
    }

    /// The unit direction through pixel `(x, y)` (`y = 0` the top row) at sample offset
    /// `(sx, sy)` in `[0, 1)²`; `(0.5, 0.5)` is the pixel centre.
    #[inline]
    pub fn direction(&self, x: u32, y: u32, sx: f64, sy: f64) -> Vec3 {
        let w = f64::from(self.width);
        let h = f64::from(self.height);
        let nx = (2.0 * (f64::from(x) + sx) / w - 1.0) * self.tan_half_fov * (w / h);
        let ny = (1.0 - 2.0 * (f64::from(y) + sy) / h) * self.tan_half_fov;
        let d = normalize((self.forward + nx * self.right) + ny * self.true_up);
        Vec3::new(d.x as f32, d.y as f32, d.z as f32)
    }

    /// The ray origin (the eye, rounded to f32).
    #[inline]
    pub fn origin(&self) -> Vec3 {
        self.eye.as_vec3()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_ray_looks_at_target_and_right_is_plus_x() {
        let c = PinholeCamera::new(DVec3::new(0., 0., 3.), DVec3::ZERO, DVec3::Y, 24.0, 4, 2);
        // Between the two middle pixels of the middle rows: exactly forward.
        assert_eq!(c.direction(2, 1, 0.0, 0.0), Vec3::new(0.0, 0.0, -1.0));
        let left = c.direction(0, 0, 0.5, 0.5);
        assert!(
            left.x < 0.0 && left.y > 0.0,
            "top-left pixel looks left and up: {left}"
        );
        assert!((left.length() - 1.0).abs() < 1e-6);
    }
}
