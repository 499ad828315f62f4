//! Value checks run while a scene file is parsed.
//!
//! Each rule is one `check_*` function with its message, used in two ways: by the serde
//! `deserialize_with` hooks below (so ron reports a bad value at its own line and column), and
//! by the animation tracks, whose keyframe values obey the same rules.

use glam::Vec3;
use serde::de::{Deserialize, Deserializer, Error};

/// A rule for a value: `Err` holds what the value must be, starting with "must " and ending
/// with the value found (`must be a finite number > 0, found -0.3`); the parser's diagnostic
/// puts the field and its entity in front.
pub type Check<T> = fn(&T) -> Result<(), String>;

/// Deserialises a value and applies `check` to it.
fn checked<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
    check: Check<T>,
) -> Result<T, D::Error> {
    let v = T::deserialize(d)?;
    check(&v).map_err(D::Error::custom)?;
    Ok(v)
}

/// An RGB coefficient with every component in [0, 1] (`k_a`, `k_d`, `k_s`, `k_r`, `k_t`).
pub fn check_coefficient(v: &Vec3) -> Result<(), String> {
    if v.is_finite() && v.min_element() >= 0.0 && v.max_element() <= 1.0 {
        return Ok(());
    }
    Err(format!(
        "must be a coefficient in [0, 1] (each component a fraction of the light reflected), found ({}, {}, {})",
        v.x, v.y, v.z
    ))
}

/// A light or emission colour: finite and non-negative (it may exceed 1).
pub fn check_color(v: &Vec3) -> Result<(), String> {
    if v.is_finite() && v.min_element() >= 0.0 {
        return Ok(());
    }
    Err(format!(
        "must be a colour with finite, non-negative components, found ({}, {}, {})",
        v.x, v.y, v.z
    ))
}

/// A finite point or offset.
pub fn check_finite_vec3(v: &Vec3) -> Result<(), String> {
    if v.is_finite() {
        return Ok(());
    }
    Err(format!(
        "must be a finite vector (no NaN or infinity), found ({}, {}, {})",
        v.x, v.y, v.z
    ))
}

/// A direction: finite and not of zero length (it is normalised later).
pub fn check_direction(v: &Vec3) -> Result<(), String> {
    let l2 = v.length_squared();
    if v.is_finite() && l2 > 0.0 && l2.is_finite() {
        return Ok(());
    }
    Err(format!(
        "must be a finite direction of non-zero length, found ({}, {}, {})",
        v.x, v.y, v.z
    ))
}

/// A scale: finite, every component non-zero.
pub fn check_scale(v: &Vec3) -> Result<(), String> {
    if v.is_finite() && v.x != 0.0 && v.y != 0.0 && v.z != 0.0 {
        return Ok(());
    }
    Err(format!(
        "must be finite with no zero component, found ({}, {}, {})",
        v.x, v.y, v.z
    ))
}

/// Point-light attenuation `(constant, linear, quadratic)`: each finite and >= 0.
pub fn check_attenuation(v: &Vec3) -> Result<(), String> {
    if v.is_finite() && v.min_element() >= 0.0 {
        return Ok(());
    }
    Err(format!(
        "must be finite, non-negative (constant, linear, quadratic) coefficients, found ({}, {}, {})",
        v.x, v.y, v.z
    ))
}

/// A finite number >= 0.
pub fn check_non_negative(v: &f32) -> Result<(), String> {
    if v.is_finite() && *v >= 0.0 {
        return Ok(());
    }
    Err(format!("must be a finite number >= 0, found {v}"))
}

/// A finite number > 0.
pub fn check_positive(v: &f32) -> Result<(), String> {
    if v.is_finite() && *v > 0.0 {
        return Ok(());
    }
    Err(format!("must be a finite number > 0, found {v}"))
}

/// A spotlight's half opening angle in degrees, in (0, 90].
pub fn check_half_angle(v: &f32) -> Result<(), String> {
    if *v > 0.0 && *v <= 90.0 {
        return Ok(());
    }
    Err(format!(
        "must be in (0, 90], the angle in degrees between the spot axis and the cone's mantle, found {v}"
    ))
}

/// A vertical field of view in degrees, in (0, 180).
pub fn check_field_of_view(v: &f32) -> Result<(), String> {
    if *v > 0.0 && *v < 180.0 {
        return Ok(());
    }
    Err(format!(
        "must be in (0, 180), the full vertical field of view in degrees, found {v}"
    ))
}

/// Serde hook for [`check_coefficient`].
pub fn coefficient<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    checked(d, check_coefficient)
}

/// Serde hook for [`check_color`].
pub fn color<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    checked(d, check_color)
}

/// Serde hook for [`check_finite_vec3`].
pub fn finite_vec3<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    checked(d, check_finite_vec3)
}

/// Serde hook for [`check_direction`].
pub fn direction<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    checked(d, check_direction)
}

/// Serde hook for [`check_scale`].
pub fn scale<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    checked(d, check_scale)
}

/// Serde hook for [`check_non_negative`].
pub fn non_negative<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    checked(d, check_non_negative)
}

/// Serde hook for [`check_positive`].
pub fn positive<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    checked(d, check_positive)
}

/// Serde hook for [`check_attenuation`].
pub fn attenuation<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
    checked(d, check_attenuation)
}

/// Serde hook for [`check_half_angle`].
pub fn half_angle<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    checked(d, check_half_angle)
}

/// Serde hook for [`check_field_of_view`].
pub fn field_of_view<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    checked(d, check_field_of_view)
}

/// An index of refraction: finite and > 0.
pub fn index_of_refraction<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    positive(d)
}
