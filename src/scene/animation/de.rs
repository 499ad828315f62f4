//! Reading tracks from RON, with every check done while parsing so that ron locates the error
//! at the offending key: a time that is not after the previous key's is reported at the time,
//! a value out of range at the value, `Slerp` on a non-rotation at the interpolation's name.

use std::fmt;
use std::marker::PhantomData;

use glam::Vec3;
use serde::de::{
    self, Deserialize, DeserializeSeed, Deserializer, EnumAccess, SeqAccess, VariantAccess,
};

use super::track::{Interpolation, Key, Track};
// Keyframe values obey the same rules, with the same messages, as the scene's static values.
use crate::scene::validate::{self as v, Check};

struct TrackSeed<T> {
    check: Check<T>,
    rotation: bool,
    _value: PhantomData<T>,
}

impl<'de, T: Deserialize<'de> + Copy> DeserializeSeed<'de> for TrackSeed<T> {
    type Value = Track<T>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Track<T>, D::Error> {
        d.deserialize_enum("Track", &Interpolation::NAMES, self)
    }
}

impl<'de, T: Deserialize<'de> + Copy> de::Visitor<'de> for TrackSeed<T> {
    type Value = Track<T>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a track such as `Linear([(0, a), (2, b)])`: Step, Linear, Smooth or Slerp, then (seconds, value) keys")
    }
    fn visit_enum<A: EnumAccess<'de>>(self, data: A) -> Result<Track<T>, A::Error> {
        let (interpolation, variant) = data.variant::<InterpolationName>()?;
        let interpolation = interpolation.0;
        if interpolation == Interpolation::Slerp && !self.rotation {
            return Err(de::Error::custom(
                "Slerp interpolates rotations only; use Step, Linear or Smooth here",
            ));
        }
        let keys = variant.newtype_variant_seed(KeysSeed {
            check: self.check,
            _value: PhantomData,
        })?;
        Ok(Track {
            interpolation,
            keys,
        })
    }
}

/// The interpolation's name, read as an identifier (the enum variant of a track).
struct InterpolationName(Interpolation);

impl<'de> Deserialize<'de> for InterpolationName {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl de::Visitor<'_> for V {
            type Value = InterpolationName;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an interpolation: Step, Linear, Smooth or Slerp")
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<InterpolationName, E> {
                Ok(InterpolationName(match s {
                    "Step" => Interpolation::Step,
                    "Linear" => Interpolation::Linear,
                    "Smooth" => Interpolation::Smooth,
                    "Slerp" => Interpolation::Slerp,
                    _ => return Err(E::unknown_variant(s, &Interpolation::NAMES)),
                }))
            }
        }
        d.deserialize_identifier(V)
    }
}

struct KeysSeed<T> {
    check: Check<T>,
    _value: PhantomData<T>,
}

impl<'de, T: Deserialize<'de> + Copy> DeserializeSeed<'de> for KeysSeed<T> {
    type Value = Vec<Key<T>>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Vec<Key<T>>, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de, T: Deserialize<'de> + Copy> de::Visitor<'de> for KeysSeed<T> {
    type Value = Vec<Key<T>>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a list of keys `[(seconds, value), ...]`")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<Key<T>>, A::Error> {
        let mut keys: Vec<Key<T>> = Vec::new();
        while let Some(key) = seq.next_element_seed(KeySeed {
            check: self.check,
            previous: keys.last().map(|k| k.time),
            _value: PhantomData,
        })? {
            keys.push(key);
        }
        if keys.is_empty() {
            return Err(de::Error::custom(
                "a track needs at least one key `(seconds, value)`",
            ));
        }
        Ok(keys)
    }
}

struct KeySeed<T> {
    check: Check<T>,
    previous: Option<f32>,
    _value: PhantomData<T>,
}

impl<'de, T: Deserialize<'de> + Copy> DeserializeSeed<'de> for KeySeed<T> {
    type Value = Key<T>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Key<T>, D::Error> {
        d.deserialize_tuple(2, self)
    }
}

impl<'de, T: Deserialize<'de> + Copy> de::Visitor<'de> for KeySeed<T> {
    type Value = Key<T>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a key `(seconds, value)`")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Key<T>, A::Error> {
        // Each element is checked inside its own deserialisation, before ron moves past it, so
        // an error is located at the offending time or value.
        let previous = self.previous;
        let time: f32 = seq
            .next_element_seed(Checked::<f32>(
                &move |time: &f32| {
                    if !time.is_finite() {
                        return Err(format!("key time {time} must be a finite number of seconds"));
                    }
                    match previous {
                        Some(p) if *time <= p => Err(format!(
                            "keyframe at {time} s is not after the previous one at {p} s: keys must be in strictly increasing time order"
                        )),
                        _ => Ok(()),
                    }
                },
                PhantomData,
            ))?
            .ok_or_else(|| de::Error::invalid_length(0, &self))?;
        let check = self.check;
        let value: T = seq
            .next_element_seed(Checked::<T>(&move |v: &T| check(v), PhantomData))?
            .ok_or_else(|| de::Error::invalid_length(1, &self))?;
        Ok(Key { time, value })
    }
}

/// Deserialises a `T` and checks it before returning, so that ron locates a failed check at
/// the value itself.
struct Checked<'c, T>(&'c dyn Fn(&T) -> Result<(), String>, PhantomData<T>);

impl<'de, T: Deserialize<'de>> DeserializeSeed<'de> for Checked<'_, T> {
    type Value = T;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<T, D::Error> {
        let v = T::deserialize(d)?;
        (self.0)(&v).map_err(de::Error::custom)?;
        Ok(v)
    }
}

fn track<'de, D: Deserializer<'de>, T: Deserialize<'de> + Copy>(
    d: D,
    check: Check<T>,
    rotation: bool,
) -> Result<Option<Track<T>>, D::Error> {
    TrackSeed {
        check,
        rotation,
        _value: PhantomData,
    }
    .deserialize(d)
    .map(Some)
}

/// A track of finite points or offsets.
pub fn points<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<Vec3>>, D::Error> {
    track(d, v::check_finite_vec3, false)
}

/// A rotation track (Euler degrees); allows `Slerp`.
pub fn rotations<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<Vec3>>, D::Error> {
    track(d, v::check_finite_vec3, true)
}

/// A track of scales: finite, no zero component.
pub fn scales<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<Vec3>>, D::Error> {
    track(d, v::check_scale, false)
}

/// A track of directions: finite, non-zero length.
pub fn directions<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<Vec3>>, D::Error> {
    track(d, v::check_direction, false)
}

/// A track of light or emission colours: finite, >= 0.
pub fn colors<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<Vec3>>, D::Error> {
    track(d, v::check_color, false)
}

/// A track of material coefficients: each component in [0, 1].
pub fn coefficients<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<Vec3>>, D::Error> {
    track(d, v::check_coefficient, false)
}

/// A track of attenuation coefficients: finite, >= 0.
pub fn attenuations<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<Vec3>>, D::Error> {
    track(d, v::check_attenuation, false)
}

/// A track of finite numbers >= 0.
pub fn non_negative<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<f32>>, D::Error> {
    track(d, v::check_non_negative, false)
}

/// A track of finite numbers > 0.
pub fn positive<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<f32>>, D::Error> {
    track(d, v::check_positive, false)
}

/// A track of spot half angles in degrees, in (0, 90].
pub fn half_angles<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<f32>>, D::Error> {
    track(d, v::check_half_angle, false)
}

/// A track of vertical fields of view in degrees, in (0, 180).
pub fn fovs<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Track<f32>>, D::Error> {
    track(d, v::check_field_of_view, false)
}
