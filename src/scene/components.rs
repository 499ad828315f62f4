//! The scene's components: what a scene file says, and what the `hecs::World` holds.
//!
//! One type per component, deserialised straight from RON (`deny_unknown_fields` everywhere,
//! so a typo is an error, never silently ignored) and spawned unchanged into the world. Each
//! shape kind (`Sphere`, `Plane`, `Cuboid`, `Triangle`, `Mesh`) and each light kind
//! (`PointLight`, `DirectionalLight`, `SpotLight`) is its own component, so a system queries
//! exactly the kinds it handles (`world.query::<(&Sphere, Option<&Transform>)>()`). Every field is documented with its unit and default; `docs/scene-format.md` is the
//! user's reference and `tests/reference.rs` checks that it names every field listed here.

use glam::{Affine3A, EulerRot, Quat, Vec3};
use serde::Deserialize;

use super::texture::TextureSlot;
use super::validate;

fn one() -> f32 {
    1.0
}
fn white() -> Vec3 {
    Vec3::ONE
}
fn unit_scale() -> Vec3 {
    Vec3::ONE
}
fn up() -> Vec3 {
    Vec3::Y
}

/// `Name("sun")`: names an entity, for messages, term-buffer channels and relighting.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Name(pub String);

/// `Transform(translation: (0, 1, 0), rotation: (0, 45, 0), scale: (1, 1, 1))`.
///
/// Places a shape (or a light, or the camera's frame) in the world. Applied as scale, then
/// rotation (degrees about x, then y, then z), then translation.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transform {
    /// World-space offset. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::finite_vec3")]
    pub translation: Vec3,
    /// Euler angles in degrees, applied about x, then y, then z. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::finite_vec3")]
    pub rotation: Vec3,
    /// Per-axis scale, no zero component. Default `(1, 1, 1)`.
    #[serde(default = "unit_scale", deserialize_with = "validate::scale")]
    pub scale: Vec3,
}

impl Default for Transform {
    fn default() -> Self {
        Transform {
            translation: Vec3::ZERO,
            rotation: Vec3::ZERO,
            scale: Vec3::ONE,
        }
    }
}

impl Transform {
    /// The rotation as a quaternion (x first, then y, then z).
    pub fn quaternion(&self) -> Quat {
        let r = self.rotation * (std::f32::consts::PI / 180.0);
        // EulerRot::ZYX with (z, y, x) means R = Rz · Ry · Rx: x is applied first.
        Quat::from_euler(EulerRot::ZYX, r.z, r.y, r.x)
    }

    /// Object-to-world matrix.
    pub fn matrix(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(self.scale, self.quaternion(), self.translation)
    }
}

/// `Sphere(radius: 1)`: a sphere centred on the entity's origin.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sphere {
    /// Radius in scene units, > 0. Default 1.
    #[serde(default = "one", deserialize_with = "validate::positive")]
    pub radius: f32,
}

/// `Plane(normal: (0, 1, 0), offset: 0)`: the infinite plane `normal · p = offset`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plane {
    /// Normal, any non-zero length. Default `(0, 1, 0)`.
    #[serde(default = "up", deserialize_with = "validate::direction")]
    pub normal: Vec3,
    /// Signed distance from the origin along the unit normal. Default 0.
    #[serde(default)]
    pub offset: f32,
}

/// `Cuboid(size: (1, 2, 1))`: a box centred on the entity's origin (rotate it with the Transform).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cuboid {
    /// Full edge lengths, each > 0. Default `(1, 1, 1)`.
    #[serde(default = "unit_scale", deserialize_with = "validate::scale")]
    pub size: Vec3,
}

/// `Triangle(a: (0, 0, 0), b: (1, 0, 0), c: (0, 1, 0))`: one two-sided triangle.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Triangle {
    /// First corner.
    #[serde(deserialize_with = "validate::finite_vec3")]
    pub a: Vec3,
    /// Second corner.
    #[serde(deserialize_with = "validate::finite_vec3")]
    pub b: Vec3,
    /// Third corner.
    #[serde(deserialize_with = "validate::finite_vec3")]
    pub c: Vec3,
}

/// `Mesh(file: "bunny.obj")`: a Wavefront OBJ file, path relative to the scene file.
///
/// Its MTL materials are used unless the entity has a `Material`, which overrides them all.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mesh {
    /// Path of the OBJ file, relative to the scene file.
    pub file: String,
    /// Interpolate the file's vertex normals where it has them. Default true.
    #[serde(default = "yes")]
    pub smooth: bool,
}

/// The shape kinds, as written in a scene file: an entity has at most one of these components.
pub const SHAPE_KINDS: [&str; 5] = ["Sphere", "Plane", "Cuboid", "Triangle", "Mesh"];

/// The light kinds, as written in a scene file: an entity has at most one of these components.
pub const LIGHT_KINDS: [&str; 3] = ["PointLight", "DirectionalLight", "SpotLight"];

/// The kind of shape an entity has (`"Sphere"`, …), if it has one.
pub fn shape_kind(entity: hecs::EntityRef<'_>) -> Option<&'static str> {
    let kinds = [
        entity.has::<Sphere>(),
        entity.has::<Plane>(),
        entity.has::<Cuboid>(),
        entity.has::<Triangle>(),
        entity.has::<Mesh>(),
    ];
    SHAPE_KINDS
        .into_iter()
        .zip(kinds)
        .find_map(|(k, has)| has.then_some(k))
}

/// The kind of light an entity has (`"PointLight"`, …), if it has one.
pub fn light_kind(entity: hecs::EntityRef<'_>) -> Option<&'static str> {
    let kinds = [
        entity.has::<PointLight>(),
        entity.has::<DirectionalLight>(),
        entity.has::<SpotLight>(),
    ];
    LIGHT_KINDS
        .into_iter()
        .zip(kinds)
        .find_map(|(k, has)| has.then_some(k))
}

fn yes() -> bool {
    true
}

/// A surface in the lecture's empirical model, plus Whitted's ray-tracing weights.
///
/// `Material(diffuse: (0.8, 0.1, 0.1), shininess: 64)` inline, or `Material("red")` naming an
/// entry of the scene's `materials`. In the world it is a component of a shape entity (inline)
/// or of a material entity (named, with a [`MaterialName`]; shapes point at it with
/// [`SharedMaterial`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// `k_a`: fraction of ambient light reflected, RGB in [0, 1]. Default `(0.2, 0.2, 0.2)`.
    #[serde(
        default = "default_ambient",
        deserialize_with = "validate::coefficient"
    )]
    pub ambient: Vec3,
    /// `k_d`: fraction of diffuse light reflected, RGB in [0, 1]. Default `(0.8, 0.8, 0.8)`.
    #[serde(
        default = "default_diffuse",
        deserialize_with = "validate::coefficient"
    )]
    pub diffuse: Vec3,
    /// `k_s`: fraction of specular light reflected, RGB in [0, 1]. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::coefficient")]
    pub specular: Vec3,
    /// Specular exponent, >= 0 (`0^0 = 1`). Default 32.
    #[serde(
        default = "default_shininess",
        deserialize_with = "validate::non_negative"
    )]
    pub shininess: f32,
    /// `k_e`: light the surface emits, RGB >= 0. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::color")]
    pub emission: Vec3,
    /// `k_r`: weight of the mirror reflection (ray-tracing mode), RGB in [0, 1]. Default 0.
    #[serde(default, deserialize_with = "validate::coefficient")]
    pub reflectivity: Vec3,
    /// `k_t`: weight of the refracted ray (ray-tracing mode), RGB in [0, 1]. Default 0.
    #[serde(default, deserialize_with = "validate::coefficient")]
    pub transparency: Vec3,
    /// Index of refraction `η` of the inside, > 0. Default 1.5.
    #[serde(
        default = "default_ior",
        deserialize_with = "validate::index_of_refraction"
    )]
    pub ior: f32,
    /// A texture giving `k_a` per point (it replaces `ambient` there): `"file.png"` or
    /// `Texture(file: "file.png", scale: (1, 1), offset: (0, 0), wrap: Repeat)`. Default none.
    #[serde(default)]
    pub ambient_map: TextureSlot,
    /// A texture giving `k_d` per point (it replaces `diffuse` there; its alpha, if any,
    /// cuts the surface out). Default none.
    #[serde(default)]
    pub diffuse_map: TextureSlot,
    /// A texture giving `k_s` per point (it replaces `specular` there). Default none.
    #[serde(default)]
    pub specular_map: TextureSlot,
    /// A texture whose alpha (or, for an opaque image, red channel) below 0.5 cuts the surface
    /// out: rays of every kind pass there. Default none.
    #[serde(default)]
    pub alpha_map: TextureSlot,
}

fn default_ambient() -> Vec3 {
    Vec3::splat(0.2)
}
fn default_diffuse() -> Vec3 {
    Vec3::splat(0.8)
}
fn default_shininess() -> f32 {
    32.0
}
fn default_ior() -> f32 {
    1.5
}

impl Default for Material {
    fn default() -> Self {
        Material {
            ambient: default_ambient(),
            diffuse: default_diffuse(),
            specular: Vec3::ZERO,
            shininess: default_shininess(),
            emission: Vec3::ZERO,
            reflectivity: Vec3::ZERO,
            transparency: Vec3::ZERO,
            ior: default_ior(),
            ambient_map: TextureSlot::NONE,
            diffuse_map: TextureSlot::NONE,
            specular_map: TextureSlot::NONE,
            alpha_map: TextureSlot::NONE,
        }
    }
}

/// A material component as written: a name from the scene's `materials`, or inline.
#[derive(Debug, Clone, PartialEq)]
pub enum MaterialRef {
    /// `Material("red")`.
    Named(String),
    /// `Material(diffuse: (1, 0, 0))`.
    Inline(Material),
}

impl<'de> Deserialize<'de> for MaterialRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = MaterialRef;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a material name in quotes, or material fields such as `diffuse: (0.8, 0.2, 0.2)`")
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<MaterialRef, E> {
                Ok(MaterialRef::Named(s.to_owned()))
            }
            /// `Material()`: every field at its default.
            fn visit_unit<E: serde::de::Error>(self) -> Result<MaterialRef, E> {
                Ok(MaterialRef::Inline(Material::default()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                m: A,
            ) -> Result<MaterialRef, A::Error> {
                Material::deserialize(serde::de::value::MapAccessDeserializer::new(m))
                    .map(MaterialRef::Inline)
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// `Material("red")` on a shape, resolved (a world component): the shape uses the material
/// entity of the scene's `materials` entry, shared by every shape that names it. A shape with
/// an inline material has a [`Material`] component of its own instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SharedMaterial(pub hecs::Entity);

/// The name of a material entity: its key in the scene's `materials` (a world component; the
/// entity also has the [`Material`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaterialName(pub String);

/// The three RGB intensities every light emits, as the lecture has them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightColors {
    /// `I_la`.
    pub ambient: Vec3,
    /// `I_ld`.
    pub diffuse: Vec3,
    /// `I_ls`.
    pub specular: Vec3,
}

/// `PointLight(position: (1, 4, 2), attenuation: (1, 0.1, 0.02))`: a light at a finite
/// position, the same in every direction, attenuated with distance.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointLight {
    /// Position (moved by the entity's Transform, if any).
    #[serde(deserialize_with = "validate::finite_vec3")]
    pub position: Vec3,
    /// `I_la`, RGB >= 0. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::color")]
    pub ambient: Vec3,
    /// `I_ld`, RGB >= 0. Default `(1, 1, 1)`.
    #[serde(default = "white", deserialize_with = "validate::color")]
    pub diffuse: Vec3,
    /// `I_ls`, RGB >= 0. Default `(1, 1, 1)`.
    #[serde(default = "white", deserialize_with = "validate::color")]
    pub specular: Vec3,
    /// Scales all three colours, >= 0. Default 1.
    #[serde(default = "one", deserialize_with = "validate::non_negative")]
    pub intensity: f32,
    /// `(c0, c1, c2)` of `f_att = min(1 / (c0 + c1·d + c2·d²), 1)`, each >= 0. Default `(1, 0, 0)`.
    #[serde(default = "no_attenuation", deserialize_with = "validate::attenuation")]
    pub attenuation: Vec3,
}

/// `DirectionalLight(direction: (-1, -2, -1))`: a light infinitely far away; parallel rays, no
/// attenuation (sunlight).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirectionalLight {
    /// The direction the light travels (from the light toward the scene), non-zero.
    #[serde(deserialize_with = "validate::direction")]
    pub direction: Vec3,
    /// `I_la`, RGB >= 0. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::color")]
    pub ambient: Vec3,
    /// `I_ld`, RGB >= 0. Default `(1, 1, 1)`.
    #[serde(default = "white", deserialize_with = "validate::color")]
    pub diffuse: Vec3,
    /// `I_ls`, RGB >= 0. Default `(1, 1, 1)`.
    #[serde(default = "white", deserialize_with = "validate::color")]
    pub specular: Vec3,
    /// Scales all three colours, >= 0. Default 1.
    #[serde(default = "one", deserialize_with = "validate::non_negative")]
    pub intensity: f32,
}

/// `SpotLight(position: (0, 4, 0), axis: (0, -1, 0), half_angle: 30, exponent: 8)`: a point
/// light restricted to a cone (the lecture's reflector).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpotLight {
    /// Position (moved by the entity's Transform, if any).
    #[serde(deserialize_with = "validate::finite_vec3")]
    pub position: Vec3,
    /// The cone's axis `a`, pointing away from the light, non-zero.
    #[serde(deserialize_with = "validate::direction")]
    pub axis: Vec3,
    /// `β`: half opening angle in degrees, in (0, 90].
    #[serde(deserialize_with = "validate::half_angle")]
    pub half_angle: f32,
    /// `r` of the `cos^r δ` falloff, an integer >= 0; 0 is constant inside the cone. Default 0.
    #[serde(default)]
    pub exponent: u32,
    /// Soft edge in degrees, >= 0: the cone fades out between `half_angle - edge` and
    /// `half_angle` (smoothstep in `cos δ`). Default 0, the hard cone.
    #[serde(default, deserialize_with = "validate::non_negative")]
    pub edge: f32,
    /// `I_la`, RGB >= 0. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::color")]
    pub ambient: Vec3,
    /// `I_ld`, RGB >= 0. Default `(1, 1, 1)`.
    #[serde(default = "white", deserialize_with = "validate::color")]
    pub diffuse: Vec3,
    /// `I_ls`, RGB >= 0. Default `(1, 1, 1)`.
    #[serde(default = "white", deserialize_with = "validate::color")]
    pub specular: Vec3,
    /// Scales all three colours, >= 0. Default 1.
    #[serde(default = "one", deserialize_with = "validate::non_negative")]
    pub intensity: f32,
    /// `(c0, c1, c2)` as for a point light. Default `(1, 0, 0)`.
    #[serde(default = "no_attenuation", deserialize_with = "validate::attenuation")]
    pub attenuation: Vec3,
}

fn no_attenuation() -> Vec3 {
    Vec3::new(1.0, 0.0, 0.0)
}

/// `colors()` for each light kind: the three colours with `intensity` applied.
macro_rules! light_colors {
    ($($kind:ident),*) => {$(
        impl $kind {
            /// The light's three colours with `intensity` applied.
            pub fn colors(&self) -> LightColors {
                LightColors {
                    ambient: self.ambient * self.intensity,
                    diffuse: self.diffuse * self.intensity,
                    specular: self.specular * self.intensity,
                }
            }

            /// The three colours and the intensity, for systems that change them in place.
            pub fn colors_mut(&mut self) -> (&mut Vec3, &mut Vec3, &mut Vec3, &mut f32) {
                (&mut self.ambient, &mut self.diffuse, &mut self.specular, &mut self.intensity)
            }
        }
    )*};
}
light_colors!(PointLight, DirectionalLight, SpotLight);

/// `Camera(eye: (0, 1, 5), target: (0, 0, 0), up: (0, 1, 0), fov: 45)`: a pinhole camera.
///
/// With a Transform on the same entity, eye, target and up are moved by it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Where the eye is. Default `(0, 0, 5)`.
    #[serde(default = "default_eye", deserialize_with = "validate::finite_vec3")]
    pub eye: Vec3,
    /// The point looked at. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::finite_vec3")]
    pub target: Vec3,
    /// Which way is up. Default `(0, 1, 0)`.
    #[serde(default = "up", deserialize_with = "validate::direction")]
    pub up: Vec3,
    /// Full vertical field of view in degrees, in (0, 180). Default 45.
    #[serde(default = "default_fov", deserialize_with = "validate::field_of_view")]
    pub fov: f32,
}

fn default_eye() -> Vec3 {
    Vec3::new(0.0, 0.0, 5.0)
}
fn default_fov() -> f32 {
    45.0
}

/// One entry of an entity's component list in a scene file.
#[derive(Debug, Clone, Deserialize)]
#[allow(
    clippy::large_enum_variant,
    reason = "parsed once per entity, then moved into the world"
)]
#[serde(deny_unknown_fields)]
pub enum Component {
    /// See [`Name`].
    Name(String),
    /// See [`Transform`].
    Transform(Transform),
    /// See [`Sphere`].
    Sphere(Sphere),
    /// See [`Plane`].
    Plane(Plane),
    /// See [`Cuboid`].
    Cuboid(Cuboid),
    /// See [`Triangle`].
    Triangle(Triangle),
    /// See [`Mesh`].
    Mesh(Mesh),
    /// See [`MaterialRef`].
    Material(MaterialRef),
    /// See [`PointLight`].
    PointLight(PointLight),
    /// See [`DirectionalLight`].
    DirectionalLight(DirectionalLight),
    /// See [`SpotLight`].
    SpotLight(SpotLight),
    /// See [`Camera`].
    Camera(Camera),
    /// See [`crate::scene::animation::Animation`]: keyframed tracks of the entity's other components.
    Animation(crate::scene::animation::Animation),
    /// `Prefab("name")`: the components of the scene's prefab `name` (see `scene::compose`).
    Prefab(String),
    /// See [`super::compose::Repeat`]: copies of the entity.
    Repeat(super::compose::Repeat),
}
