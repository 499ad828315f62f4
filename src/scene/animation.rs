//! Keyframed animation as a scene file declares it: the [`Animation`] component, its
//! [`Track`]s, and frame ranges ([`FrameRange`]). The `anim` system that applies the tracks
//! each frame is downstream, in `crate::anim`.
//!
//! ```ron
//! [Name("ball"), Sphere(radius: 0.5), Material("red"),
//!  Animation(
//!      translation: Smooth([(0, (-2, 0.5, 0)), (2, (2, 0.5, 0))]),
//!      rotation: Slerp([(0, (0, 0, 0)), (2, (0, 90, 0))]),
//!      material: (diffuse: Linear([(0, (0.8, 0.1, 0.1)), (2, (0.1, 0.1, 0.8))])),
//!  )]
//! ```

mod de;
pub mod track;

use glam::Vec3;
use serde::Deserialize;

pub use track::{Interpolation, Key, Track};

/// Declares a struct of optional tracks with each field written once: its doc, its value
/// type, and the deserializer that checks its keys (a function of `de`); and `last_keys`,
/// the time of each track's last key.
macro_rules! tracks {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$field_meta:meta])* $field:ident: $value:ty = $check:tt, )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Default, PartialEq, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            $(
                $(#[$field_meta])*
                #[serde(default, deserialize_with = $check)]
                pub $field: Option<Track<$value>>,
            )*
        }

        impl $name {
            /// The time of each track's last key (0 for a property without a track).
            pub fn last_keys(&self) -> impl Iterator<Item = f32> + '_ {
                [$(last_key(&self.$field)),*].into_iter()
            }
        }
    };
}

/// The time of a track's last key (0 without a track).
fn last_key<T>(track: &Option<Track<T>>) -> f32 {
    track
        .as_ref()
        .and_then(|t| t.keys.last())
        .map_or(0.0, |k| k.time)
}

/// `Animation(translation: Linear([(0, (0, 0, 0)), (2, (0, 1, 0))]), ...)`: keyframed
/// properties of the entity it is on. Every field is optional; a property without a track keeps
/// the value written in its component.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Animation {
    /// `Transform::translation`, scene units.
    #[serde(default, deserialize_with = "de::points")]
    pub translation: Option<Track<Vec3>>,
    /// `Transform::rotation`, Euler degrees (x, then y, then z). `Slerp` takes the shortest
    /// arc between orientations; `Linear`/`Smooth` interpolate the angles (for spins).
    #[serde(default, deserialize_with = "de::rotations")]
    pub rotation: Option<Track<Vec3>>,
    /// `Transform::scale`, no zero component.
    #[serde(default, deserialize_with = "de::scales")]
    pub scale: Option<Track<Vec3>>,
    /// Tracks of the entity's light.
    #[serde(default)]
    pub light: Option<LightTracks>,
    /// Tracks of the entity's material (the entity gets its own copy of a named material).
    #[serde(default)]
    pub material: Option<MaterialTracks>,
    /// Tracks of the entity's camera.
    #[serde(default)]
    pub camera: Option<CameraTracks>,
}

tracks! {
    /// `light: (diffuse: Linear([...]), intensity: Smooth([...]))`: tracks of a light's fields.
    pub struct LightTracks {
        /// Point and spot lights: `position`.
        position: Vec3 = "de::points",
        /// Directional lights: `direction`, non-zero.
        direction: Vec3 = "de::directions",
        /// Spot lights: `axis`, non-zero.
        axis: Vec3 = "de::directions",
        /// Spot lights: `half_angle`, degrees in (0, 90].
        half_angle: f32 = "de::half_angles",
        /// `ambient` RGB >= 0.
        ambient: Vec3 = "de::colors",
        /// `diffuse` RGB >= 0.
        diffuse: Vec3 = "de::colors",
        /// `specular` RGB >= 0.
        specular: Vec3 = "de::colors",
        /// `intensity` >= 0.
        intensity: f32 = "de::non_negative",
        /// Point and spot lights: `attenuation` `(c0, c1, c2)`, each >= 0.
        attenuation: Vec3 = "de::attenuations",
    }
}

tracks! {
    /// `material: (diffuse: Linear([...]), shininess: Smooth([...]))`: tracks of material fields.
    pub struct MaterialTracks {
        /// `ambient` (`k_a`), RGB in [0, 1].
        ambient: Vec3 = "de::coefficients",
        /// `diffuse` (`k_d`), RGB in [0, 1].
        diffuse: Vec3 = "de::coefficients",
        /// `specular` (`k_s`), RGB in [0, 1].
        specular: Vec3 = "de::coefficients",
        /// `shininess` >= 0.
        shininess: f32 = "de::non_negative",
        /// `emission` (`k_e`), RGB >= 0.
        emission: Vec3 = "de::colors",
        /// `reflectivity` (`k_r`), RGB in [0, 1].
        reflectivity: Vec3 = "de::coefficients",
        /// `transparency` (`k_t`), RGB in [0, 1].
        transparency: Vec3 = "de::coefficients",
        /// `ior` > 0.
        ior: f32 = "de::positive",
    }
}

tracks! {
    /// `camera: (eye: Smooth([...]), fov: Linear([...]))`: tracks of the camera's fields.
    pub struct CameraTracks {
        /// `eye`.
        eye: Vec3 = "de::points",
        /// `target`.
        target: Vec3 = "de::points",
        /// `up`, non-zero.
        up: Vec3 = "de::directions",
        /// `fov`, degrees in (0, 180).
        fov: f32 = "de::fovs",
    }
}

impl Animation {
    /// Whether it animates the Transform.
    pub fn moves(&self) -> bool {
        self.translation.is_some() || self.rotation.is_some() || self.scale.is_some()
    }

    /// The time of the last key of any track (0 if none): a default animation length.
    pub fn end_time(&self) -> f32 {
        let transform = [
            last_key(&self.translation),
            last_key(&self.rotation),
            last_key(&self.scale),
        ];
        let light = self.light.iter().flat_map(LightTracks::last_keys);
        let material = self.material.iter().flat_map(MaterialTracks::last_keys);
        let camera = self.camera.iter().flat_map(CameraTracks::last_keys);
        transform
            .into_iter()
            .chain(light)
            .chain(material)
            .chain(camera)
            .fold(0.0, f32::max)
    }
}

/// A half-open range of frame indices `start..end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame.
    pub start: u32,
    /// One past the last frame.
    pub end: u32,
}

/// The most frames one range may hold: 11½ hours at 24 fps. It bounds the frame list a run
/// builds (a range of 4 billion frames would take 17 GB) and is far above any animation.
pub const MAX_FRAMES: u32 = 1_000_000;

/// Checks that a range holds at most [`MAX_FRAMES`] frames.
pub fn check_frame_count(range: FrameRange) -> Result<(), String> {
    if range.len() > MAX_FRAMES {
        return Err(format!(
            "frame range `{range}` has {} frames, more than the {MAX_FRAMES} one run renders; split it into several ranges",
            range.len()
        ));
    }
    Ok(())
}

impl FrameRange {
    /// Parses `A..B` (B excluded), `A..=B` (B included) or a single frame `N`, of at most
    /// [`MAX_FRAMES`] frames, below frame 4294967295 (so that its end is a frame number too).
    pub fn parse(text: &str) -> Result<FrameRange, String> {
        let t = text.trim();
        let number = |s: &str, what: &str| -> Result<u32, String> {
            s.trim().parse::<u32>().map_err(|_| {
                format!("frame range `{text}`: the {what} `{}` is not a frame number (a whole number >= 0)", s.trim())
            })
        };
        let range = if let Some((a, b)) = t.split_once("..=") {
            let (start, last) = (number(a, "start")?, number(b, "end")?);
            if last < start {
                return Err(format!(
                    "frame range `{text}` is empty: its end {last} is before its start {start}"
                ));
            }
            let end = last.checked_add(1).ok_or_else(|| {
                format!(
                    "frame range `{text}`: the end is too large (the last frame number is {})",
                    u32::MAX - 1
                )
            })?;
            FrameRange { start, end }
        } else if let Some((a, b)) = t.split_once("..") {
            let (start, end) = (number(a, "start")?, number(b, "end")?);
            if end <= start {
                return Err(format!(
                    "frame range `{text}` is empty: `A..B` excludes B; did you mean `{start}..={end}`?"
                ));
            }
            FrameRange { start, end }
        } else {
            let n = number(t, "frame")?;
            let end = n.checked_add(1).ok_or_else(|| {
                format!(
                    "frame `{text}` is too large: the last frame number is {}",
                    u32::MAX - 1
                )
            })?;
            FrameRange { start: n, end }
        };
        check_frame_count(range)?;
        Ok(range)
    }

    /// The number of frames.
    pub fn len(&self) -> u32 {
        self.end - self.start
    }

    /// Whether it has no frames.
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }
}

impl std::fmt::Display for FrameRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}..{}", self.start, self.end)
    }
}

/// `deserialize_with` for a frame range written as a string, e.g. `frames: "0..=119"`.
pub fn frame_range<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<FrameRange>, D::Error> {
    let s = String::deserialize(d)?;
    FrameRange::parse(&s)
        .map(Some)
        .map_err(serde::de::Error::custom)
}

/// The time in seconds of frame `frame` at `fps` frames per second.
pub fn frame_time(frame: u32, fps: f32) -> f32 {
    (f64::from(frame) / f64::from(fps)) as f32
}
