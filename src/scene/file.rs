//! The top level of a scene file: settings, global ambient, named materials, entities.

use std::collections::BTreeMap;

use glam::Vec3;
use serde::Deserialize;

use super::components::{Component, Material};
use super::validate;

/// A whole scene file, as written.
///
/// ```ron
/// (
///     settings: (width: 640, height: 480),
///     ambient: (0.1, 0.1, 0.1),
///     materials: { "red": (diffuse: (0.8, 0.1, 0.1)) },
///     entities: [
///         [Camera(eye: (0, 1, 5), target: (0, 0.5, 0))],
///         [Sphere(radius: 1), Transform(translation: (0, 1, 0)), Material("red")],
///         [PointLight(position: (2, 4, 3))],
///     ],
/// )
/// ```
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Render settings. Defaults: see [`Settings`].
    #[serde(default)]
    pub settings: Settings,
    /// `I_ga`: the global ambient light, RGB >= 0. Default `(0.1, 0.1, 0.1)`.
    #[serde(
        default = "default_global_ambient",
        deserialize_with = "validate::color"
    )]
    pub ambient: Vec3,
    /// Materials by name, used as `Material("name")`; each name once. Default none.
    #[serde(default, deserialize_with = "crate::scene::compose::unique_materials")]
    pub materials: BTreeMap<String, Material>,
    /// Other files whose materials, prefabs and entities this scene uses, each path relative
    /// to this file's folder. Default none.
    #[serde(default)]
    pub include: Vec<String>,
    /// Named lists of components, used in an entity as `Prefab("name")`. Default none.
    #[serde(default)]
    pub prefabs: super::compose::Prefabs,
    /// Entities, each a list of components.
    pub entities: Vec<Vec<Component>>,
}

fn default_global_ambient() -> Vec3 {
    Vec3::splat(0.1)
}

/// Which specular formula to use (the lecture gives none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum SpecularModel {
    /// `max(0, R·V)^shininess`, `R = 2(n·L)n − L`.
    #[default]
    Phong,
    /// `max(0, n·H)^shininess`, `H = normalize(L + V)`.
    BlinnPhong,
}

/// How linear values become 8-bit output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum Encoding {
    /// `round(clamp(C, 0, 1) · 255)`, as fixed-function OpenGL writes its values.
    #[default]
    Direct,
    /// The sRGB transfer curve, then 8 bits.
    Srgb,
}

/// The lecture's two algorithms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum Mode {
    /// Nearest hit per primary ray, shaded locally: no shadows, no secondary rays.
    #[default]
    Cast,
    /// Whitted ray tracing: shadow rays, mirror reflection, refraction, up to `max_depth`.
    Trace,
}

/// Render settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Image width in pixels, >= 1. Default 640.
    #[serde(default = "default_width")]
    pub width: u32,
    /// Image height in pixels, >= 1. Default 480.
    #[serde(default = "default_height")]
    pub height: u32,
    /// Samples per pixel, >= 1, stratified with deterministic jitter; 1 = the pixel centre.
    /// Default 1.
    #[serde(default = "default_samples")]
    pub samples: u32,
    /// Colour of rays that hit nothing, RGB >= 0. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::color")]
    pub background: Vec3,
    /// `Phong` or `BlinnPhong`. Default `Phong`.
    #[serde(default)]
    pub specular: SpecularModel,
    /// `Direct` or `Srgb` 8-bit encoding. Default `Direct`.
    #[serde(default)]
    pub encoding: Encoding,
    /// `Cast` or `Trace`. Default `Cast`.
    #[serde(default)]
    pub mode: Mode,
    /// Exposure in stops: every radiance reaching the film (each term buffer, hence the image)
    /// is multiplied by `2^exposure`, in [-32, 32]. Default 0 (unchanged, bit for bit).
    #[serde(default, deserialize_with = "exposure_stops")]
    pub exposure: f32,
    /// Trace mode: the deepest reflection/refraction bounce. Default 5.
    #[serde(default = "default_max_depth")]
    pub max_depth: u32,
    /// Animation: frames per second, > 0; frame `n` is at time `n / fps` seconds. Default 24.
    #[serde(default = "default_fps", deserialize_with = "validate::positive")]
    pub fps: f32,
    /// Animation: the frames a sequence renders when `--frames` is not given, e.g.
    /// `"0..=119"` or `"0..120"`. Default: none (then `duration`).
    #[serde(default, deserialize_with = "crate::scene::animation::frame_range")]
    pub frames: Option<crate::scene::animation::FrameRange>,
    /// Animation: the length in seconds, > 0; the default frame range is then
    /// `0..round(duration · fps)`. Default: none (then the last keyframe's time).
    #[serde(default, deserialize_with = "positive_option")]
    pub duration: Option<f32>,
}

fn default_fps() -> f32 {
    24.0
}

/// The largest exposure (either way), in stops: `2^32` keeps every product finite.
pub const MAX_EXPOSURE: f32 = 32.0;

/// Whether `stops` is an exposure feny accepts; the error says why not.
pub fn check_exposure(stops: f32) -> Result<(), String> {
    if stops.is_finite() && stops.abs() <= MAX_EXPOSURE {
        Ok(())
    } else {
        Err(format!(
            "exposure {stops} is outside [-{MAX_EXPOSURE}, {MAX_EXPOSURE}] stops"
        ))
    }
}

impl Settings {
    /// The factor the exposure multiplies radiance by: `2^exposure` (exactly 1 for 0).
    pub fn exposure_scale(&self) -> f32 {
        self.exposure.exp2()
    }
}

fn exposure_stops<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    let stops = f32::deserialize(d)?;
    check_exposure(stops).map_err(serde::de::Error::custom)?;
    Ok(stops)
}

fn positive_option<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f32>, D::Error> {
    validate::positive(d).map(Some)
}

fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}
fn default_samples() -> u32 {
    1
}
fn default_max_depth() -> u32 {
    5
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            width: default_width(),
            height: default_height(),
            samples: default_samples(),
            background: Vec3::ZERO,
            specular: SpecularModel::default(),
            encoding: Encoding::default(),
            mode: Mode::default(),
            exposure: 0.0,
            max_depth: default_max_depth(),
            fps: default_fps(),
            frames: None,
            duration: None,
        }
    }
}
