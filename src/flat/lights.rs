//! Lights flattened into one array per type, each with its term-buffer slot.

use glam::Vec3;

use crate::scene::LightColors;

/// A point light ready for shading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLight {
    /// World-space position.
    pub position: Vec3,
    /// Ambient, diffuse, specular intensities (intensity applied).
    pub colors: LightColors,
    /// `(c0, c1, c2)`.
    pub attenuation: Vec3,
    /// Index of the light in [`Lights::names`] (and of its term buffers).
    pub slot: u32,
}

/// A directional light ready for shading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionalLight {
    /// Unit vector from the scene toward the light (the negated light direction).
    pub to_light: Vec3,
    /// Ambient, diffuse, specular intensities.
    pub colors: LightColors,
    /// Index of the light in [`Lights::names`].
    pub slot: u32,
}

/// A spotlight ready for shading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpotLight {
    /// World-space position.
    pub position: Vec3,
    /// Unit cone axis `a`, pointing away from the light.
    pub axis: Vec3,
    /// `cos β`: a point is lit when `cos δ > cos β` (that is, `δ < β`).
    pub cos_half_angle: f32,
    /// `cos(β − edge)` (`edge` clamped to `β`): inside this the cone is at full strength; it
    /// equals `cos_half_angle` for the hard cone.
    pub cos_full: f32,
    /// `r` of `cos^r δ`.
    pub exponent: u32,
    /// Ambient, diffuse, specular intensities.
    pub colors: LightColors,
    /// `(c0, c1, c2)`.
    pub attenuation: Vec3,
    /// Index of the light in [`Lights::names`].
    pub slot: u32,
}

/// All lights of a frame, one flat array per type.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lights {
    /// Point lights.
    pub point: Vec<PointLight>,
    /// Directional lights.
    pub directional: Vec<DirectionalLight>,
    /// Spotlights.
    pub spot: Vec<SpotLight>,
    /// Every light's name by slot, in file order (`Name` component, else `light<N>`).
    pub names: Vec<String>,
}

impl Lights {
    /// How many lights there are (of every type).
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether there is no light at all.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}
