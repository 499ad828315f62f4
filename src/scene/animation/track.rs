//! Keyframe tracks and their interpolation.
//!
//! A [`Track`] is a list of keys `(time in seconds, value)` in strictly increasing time order
//! and one [`Interpolation`]. [`Track::sample`] is a pure function of the time: before the first
//! key it holds the first value, after the last key the last value (clamping), and between two
//! keys it interpolates. Sampling never accumulates state, so frame `n` of a sequence is the
//! same whether frames `0..n` were rendered before it or not (what `--resume` and `--shard`
//! rely on).

use std::ops::{Add, Mul, Sub};

use glam::{EulerRot, Quat, Vec3};

/// How a track's values between two keys are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Hold the earlier key's value until the next key (no interpolation).
    Step,
    /// Straight line between two keys.
    Linear,
    /// Cubic Hermite curve: Catmull-Rom tangents at inner keys, zero tangents at the first and
    /// the last key (ease in and ease out); with two keys it is `smoothstep`.
    Smooth,
    /// Rotations only: spherical linear interpolation of the keys' orientations, along the
    /// shortest arc (a 360° turn between two keys is no turn; use `Linear` on the angles for
    /// spins).
    Slerp,
}

impl Interpolation {
    /// The names as written in a scene file.
    pub const NAMES: [&'static str; 4] = ["Step", "Linear", "Smooth", "Slerp"];
}

/// One keyframe: a value at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key<T> {
    /// Seconds from the start of the animation (frame `n` is at `n / fps`).
    pub time: f32,
    /// The value at that time.
    pub value: T,
}

/// A keyframed value: at least one key, strictly increasing in time.
#[derive(Debug, Clone, PartialEq)]
pub struct Track<T> {
    /// How values between keys are computed.
    pub interpolation: Interpolation,
    /// The keys, in strictly increasing time order (the parser guarantees it).
    pub keys: Vec<Key<T>>,
}

/// A value that can be keyframed: scalars and 3-vectors.
pub trait Value: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<f32, Output = Self> {}
impl Value for f32 {}
impl Value for Vec3 {}

impl<T: Value> Track<T> {
    /// A track from keys `(time, value)`; `None` if there are none or they are not in strictly
    /// increasing time order.
    pub fn new(interpolation: Interpolation, keys: &[(f32, T)]) -> Option<Track<T>> {
        let ordered = keys.windows(2).all(|w| w[0].0 < w[1].0);
        (!keys.is_empty() && ordered).then(|| Track {
            interpolation,
            keys: keys
                .iter()
                .map(|&(time, value)| Key { time, value })
                .collect(),
        })
    }

    /// The segment `i` (keys `i` and `i + 1`) and the parameter `s` in `[0, 1)` at `time`, or
    /// the index of the key to hold when `time` is outside the keys (clamping).
    fn locate(&self, time: f32) -> Result<(usize, f32), usize> {
        let keys = &self.keys;
        let last = keys.len() - 1;
        if time.is_nan() || time <= keys[0].time {
            return Err(0);
        }
        if time >= keys[last].time {
            return Err(last);
        }
        // The first key after `time`; it is in 1..=last because of the checks above.
        let next = keys.partition_point(|k| k.time <= time);
        let i = next - 1;
        let s = (time - keys[i].time) / (keys[next].time - keys[i].time);
        Ok((i, s))
    }

    /// The value at `time` (seconds). Slerp tracks are sampled as Linear here; rotations go
    /// through [`Track::sample_rotation`].
    pub fn sample(&self, time: f32) -> T {
        let (i, s) = match self.locate(time) {
            Ok(found) => found,
            Err(hold) => return self.keys[hold].value,
        };
        let (k0, k1) = (self.keys[i], self.keys[i + 1]);
        match self.interpolation {
            Interpolation::Step => k0.value,
            Interpolation::Linear | Interpolation::Slerp => k0.value + (k1.value - k0.value) * s,
            Interpolation::Smooth => {
                let h = k1.time - k0.time;
                let (m0, m1) = (self.tangent(i), self.tangent(i + 1));
                let (s2, s3) = (s * s, s * s * s);
                let h01 = 3.0 * s2 - 2.0 * s3;
                let h10 = s3 - 2.0 * s2 + s;
                let h11 = s3 - s2;
                // p0·h00 + p1·h01 with h00 = 1 − h01, written so that it is exact at s = 0.
                k0.value + (k1.value - k0.value) * h01 + m0 * (h * h10) + m1 * (h * h11)
            }
        }
    }

    /// The Catmull-Rom tangent (per second) at key `i`: zero at the first and last key.
    fn tangent(&self, i: usize) -> T {
        let k = &self.keys;
        if i == 0 || i + 1 >= k.len() {
            return k[i].value * 0.0;
        }
        (k[i + 1].value - k[i - 1].value) * (1.0 / (k[i + 1].time - k[i - 1].time))
    }
}

impl Track<Vec3> {
    /// A rotation track's value at `time`, as Euler angles in degrees (x, then y, then z, as
    /// `Transform::rotation`). `Slerp` interpolates orientations; the other modes interpolate
    /// the angles themselves.
    pub fn sample_rotation(&self, time: f32) -> Vec3 {
        if self.interpolation != Interpolation::Slerp {
            return self.sample(time);
        }
        let (i, s) = match self.locate(time) {
            Ok(found) => found,
            Err(hold) => return self.keys[hold].value,
        };
        let q0 = euler_to_quat(self.keys[i].value);
        let q1 = euler_to_quat(self.keys[i + 1].value);
        quat_to_euler(q0.slerp(q1, s))
    }
}

/// Euler angles in degrees (x applied first, then y, then z) as a quaternion, exactly as
/// `Transform::quaternion` computes it.
pub fn euler_to_quat(degrees: Vec3) -> Quat {
    let r = degrees * (std::f32::consts::PI / 180.0);
    Quat::from_euler(EulerRot::ZYX, r.z, r.y, r.x)
}

/// A quaternion as Euler angles in degrees (x applied first, then y, then z).
pub fn quat_to_euler(q: Quat) -> Vec3 {
    let (z, y, x) = q.normalize().to_euler(EulerRot::ZYX);
    Vec3::new(x, y, z) * (180.0 / std::f32::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar(mode: Interpolation, keys: &[(f32, f32)]) -> Track<f32> {
        Track::new(mode, keys).expect("valid keys")
    }

    #[test]
    fn new_rejects_empty_and_unordered_keys() {
        assert!(Track::<f32>::new(Interpolation::Linear, &[]).is_none());
        assert!(Track::new(Interpolation::Linear, &[(1.0, 0.0), (1.0, 1.0)]).is_none());
        assert!(Track::new(Interpolation::Linear, &[(2.0, 0.0), (1.0, 1.0)]).is_none());
    }

    #[test]
    fn locate_finds_segments_at_inner_keys() {
        let t = scalar(
            Interpolation::Linear,
            &[(0.0, 0.0), (1.0, 10.0), (3.0, 30.0)],
        );
        assert_eq!(t.sample(1.0), 10.0);
        assert_eq!(t.sample(2.0), 20.0);
        assert_eq!(t.sample(0.5), 5.0);
    }
}
