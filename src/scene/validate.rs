//! Value checks run while a scene file is parsed.
//!
//! Each function is a serde `deserialize_with` hook: it reads the value, checks it, and raises a
//! custom error that ron reports at the value's own line and column. Checking here (rather than
//! after loading) is what lets every bad number point at itself in the file.

use glam::Vec3;
use serde::de::{Deserialize, Deserializer, Error};

fn finite3(v: Vec3) -> bool {
    v.is_finite()
}

/// An RGB coefficient with every component in [0, 1] (`k_a`, `k_d`, `k_s`, `k_r`, `k_t`).
pub fn coefficient<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    let v = Vec3::deserialize(d)?;
    if !finite3(v) || v.min_element() < 0.0 || v.max_element() > 1.0 {
        return Err(D::Error::custom(format!(
            "coefficient ({}, {}, {}) is outside [0, 1]: material coefficients are fractions of the light reflected, each component between 0 and 1",
            v.x, v.y, v.z
        )));
    }
    Ok(v)
}

/// A light or emission colour: finite and non-negative (it may exceed 1).
pub fn color<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    let v = Vec3::deserialize(d)?;
    if !finite3(v) || v.min_element() < 0.0 {
        return Err(D::Error::custom(format!(
            "colour ({}, {}, {}) must be finite and non-negative",
            v.x, v.y, v.z
        )));
    }
    Ok(v)
}

/// A finite point or offset.
pub fn finite_vec3<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    let v = Vec3::deserialize(d)?;
    if !finite3(v) {
        return Err(D::Error::custom(format!(
            "({}, {}, {}) is not a finite vector (NaN or infinity)",
            v.x, v.y, v.z
        )));
    }
    Ok(v)
}

/// A direction: finite and not of zero length (it is normalised later).
pub fn direction<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    let v = Vec3::deserialize(d)?;
    if !finite3(v) || v.length_squared() == 0.0 || !v.length_squared().is_finite() {
        return Err(D::Error::custom(format!(
            "direction ({}, {}, {}) must be finite and of non-zero length",
            v.x, v.y, v.z
        )));
    }
    Ok(v)
}

/// A scale: finite, every component non-zero.
pub fn scale<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    let v = Vec3::deserialize(d)?;
    if !finite3(v) || v.x == 0.0 || v.y == 0.0 || v.z == 0.0 {
        return Err(D::Error::custom(format!(
            "scale ({}, {}, {}) must be finite with no zero component",
            v.x, v.y, v.z
        )));
    }
    Ok(v)
}

/// A finite number >= 0.
pub fn non_negative<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    let v = f32::deserialize(d)?;
    if !v.is_finite() || v < 0.0 {
        return Err(D::Error::custom(format!(
            "{v} must be a finite number >= 0"
        )));
    }
    Ok(v)
}

/// A finite number > 0.
pub fn positive<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    let v = f32::deserialize(d)?;
    if !v.is_finite() || v <= 0.0 {
        return Err(D::Error::custom(format!("{v} must be a finite number > 0")));
    }
    Ok(v)
}

/// Point-light attenuation `(constant, linear, quadratic)`: each finite and >= 0.
pub fn attenuation<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    let v = Vec3::deserialize(d)?;
    if !finite3(v) || v.min_element() < 0.0 {
        return Err(D::Error::custom(format!(
            "attenuation ({}, {}, {}) must have finite, non-negative (constant, linear, quadratic) coefficients",
            v.x, v.y, v.z
        )));
    }
    Ok(v)
}

/// A spotlight's half opening angle in degrees, in (0, 90].
pub fn half_angle<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    let v = f32::deserialize(d)?;
    if !(v > 0.0 && v <= 90.0) {
        return Err(D::Error::custom(format!(
            "half_angle {v} is outside (0, 90]: it is the angle in degrees between the spot axis and the cone's mantle"
        )));
    }
    Ok(v)
}

/// A vertical field of view in degrees, in (0, 180).
pub fn field_of_view<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    let v = f32::deserialize(d)?;
    if !(v > 0.0 && v < 180.0) {
        return Err(D::Error::custom(format!(
            "fov {v} is outside (0, 180): it is the full vertical field of view in degrees"
        )));
    }
    Ok(v)
}

/// An index of refraction: finite and > 0.
pub fn index_of_refraction<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    positive(d)
}
