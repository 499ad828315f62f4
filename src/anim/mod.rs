//! Stage 1½: keyframed animation of the world.
//!
//! An entity's [`Animation`] component holds one [`Track`] per animated property, keyed in
//! seconds. [`animate`] is the per-frame system: it samples every track at the frame's time and
//! writes the values into the entity's `Transform`, `Light`, `Camera` and (its own copy of) its
//! `Material`. Then `FlatScene::extract` flattens the world as for a still image; mesh BVHs
//! (built once by `flat::build_meshes`) are shared by every frame.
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

use crate::scene::{Camera, Light, Material, MaterialId, Scene, Transform};
pub use track::{Interpolation, Key, Track};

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

/// `light: (diffuse: Linear([...]), intensity: Smooth([...]))`: tracks of a light's fields.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightTracks {
    /// Point and spot lights: `position`.
    #[serde(default, deserialize_with = "de::points")]
    pub position: Option<Track<Vec3>>,
    /// Directional lights: `direction`, non-zero.
    #[serde(default, deserialize_with = "de::directions")]
    pub direction: Option<Track<Vec3>>,
    /// Spot lights: `axis`, non-zero.
    #[serde(default, deserialize_with = "de::directions")]
    pub axis: Option<Track<Vec3>>,
    /// Spot lights: `half_angle`, degrees in (0, 90].
    #[serde(default, deserialize_with = "de::half_angles")]
    pub half_angle: Option<Track<f32>>,
    /// `ambient` RGB >= 0.
    #[serde(default, deserialize_with = "de::colors")]
    pub ambient: Option<Track<Vec3>>,
    /// `diffuse` RGB >= 0.
    #[serde(default, deserialize_with = "de::colors")]
    pub diffuse: Option<Track<Vec3>>,
    /// `specular` RGB >= 0.
    #[serde(default, deserialize_with = "de::colors")]
    pub specular: Option<Track<Vec3>>,
    /// `intensity` >= 0.
    #[serde(default, deserialize_with = "de::non_negative")]
    pub intensity: Option<Track<f32>>,
    /// Point and spot lights: `attenuation` `(c0, c1, c2)`, each >= 0.
    #[serde(default, deserialize_with = "de::attenuations")]
    pub attenuation: Option<Track<Vec3>>,
}

/// `material: (diffuse: Linear([...]), shininess: Smooth([...]))`: tracks of material fields.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialTracks {
    /// `ambient` (`k_a`), RGB in [0, 1].
    #[serde(default, deserialize_with = "de::coefficients")]
    pub ambient: Option<Track<Vec3>>,
    /// `diffuse` (`k_d`), RGB in [0, 1].
    #[serde(default, deserialize_with = "de::coefficients")]
    pub diffuse: Option<Track<Vec3>>,
    /// `specular` (`k_s`), RGB in [0, 1].
    #[serde(default, deserialize_with = "de::coefficients")]
    pub specular: Option<Track<Vec3>>,
    /// `shininess` >= 0.
    #[serde(default, deserialize_with = "de::non_negative")]
    pub shininess: Option<Track<f32>>,
    /// `emission` (`k_e`), RGB >= 0.
    #[serde(default, deserialize_with = "de::colors")]
    pub emission: Option<Track<Vec3>>,
    /// `reflectivity` (`k_r`), RGB in [0, 1].
    #[serde(default, deserialize_with = "de::coefficients")]
    pub reflectivity: Option<Track<Vec3>>,
    /// `transparency` (`k_t`), RGB in [0, 1].
    #[serde(default, deserialize_with = "de::coefficients")]
    pub transparency: Option<Track<Vec3>>,
    /// `ior` > 0.
    #[serde(default, deserialize_with = "de::positive")]
    pub ior: Option<Track<f32>>,
}

/// `camera: (eye: Smooth([...]), fov: Linear([...]))`: tracks of the camera's fields.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraTracks {
    /// `eye`.
    #[serde(default, deserialize_with = "de::points")]
    pub eye: Option<Track<Vec3>>,
    /// `target`.
    #[serde(default, deserialize_with = "de::points")]
    pub target: Option<Track<Vec3>>,
    /// `up`, non-zero.
    #[serde(default, deserialize_with = "de::directions")]
    pub up: Option<Track<Vec3>>,
    /// `fov`, degrees in (0, 180).
    #[serde(default, deserialize_with = "de::fovs")]
    pub fov: Option<Track<f32>>,
}

impl Animation {
    /// Whether it animates the Transform.
    pub fn moves(&self) -> bool {
        self.translation.is_some() || self.rotation.is_some() || self.scale.is_some()
    }

    /// The time of the last key of any track (0 if none): a default animation length.
    pub fn end_time(&self) -> f32 {
        fn last<T>(t: &Option<Track<T>>) -> f32 {
            t.as_ref()
                .and_then(|t| t.keys.last())
                .map_or(0.0, |k| k.time)
        }
        let mut ends = vec![
            last(&self.translation),
            last(&self.rotation),
            last(&self.scale),
        ];
        if let Some(l) = &self.light {
            ends.extend([last(&l.position), last(&l.direction), last(&l.axis)]);
            ends.extend([last(&l.ambient), last(&l.diffuse), last(&l.specular)]);
            ends.extend([
                last(&l.attenuation),
                last(&l.half_angle),
                last(&l.intensity),
            ]);
        }
        if let Some(m) = &self.material {
            ends.extend([last(&m.ambient), last(&m.diffuse), last(&m.specular)]);
            ends.extend([
                last(&m.emission),
                last(&m.reflectivity),
                last(&m.transparency),
            ]);
            ends.extend([last(&m.shininess), last(&m.ior)]);
        }
        if let Some(c) = &self.camera {
            ends.extend([last(&c.eye), last(&c.target), last(&c.up), last(&c.fov)]);
        }
        ends.into_iter().fold(0.0, f32::max)
    }
}

fn set<T: track::Value>(slot: &mut T, track: &Option<Track<T>>, time: f32) {
    if let Some(track) = track {
        *slot = track.sample(time);
    }
}

/// The per-frame system: writes every animated property's value at `time` (seconds) into the
/// world's components, and animated materials into `materials` (each animated entity has its
/// own material, see `scene::load`). Properties without a track are left alone, so applying it
/// twice, or for frames in any order, gives the same world as applying it once.
pub fn animate(world: &mut hecs::World, materials: &mut [Material], time: f32) {
    for (anim, transform, light, camera, material) in world.query_mut::<(
        &Animation,
        Option<&mut Transform>,
        Option<&mut Light>,
        Option<&mut Camera>,
        Option<&MaterialId>,
    )>() {
        if let Some(t) = transform {
            set(&mut t.translation, &anim.translation, time);
            if let Some(r) = &anim.rotation {
                t.rotation = r.sample_rotation(time);
            }
            set(&mut t.scale, &anim.scale, time);
        }
        if let (Some(tracks), Some(light)) = (&anim.light, light) {
            animate_light(tracks, light, time);
        }
        if let (Some(tracks), Some(c)) = (&anim.camera, camera) {
            set(&mut c.eye, &tracks.eye, time);
            set(&mut c.target, &tracks.target, time);
            set(&mut c.up, &tracks.up, time);
            set(&mut c.fov, &tracks.fov, time);
            c.fov = c.fov.clamp(1e-3, 179.999);
        }
        if let (Some(tracks), Some(id)) = (&anim.material, material)
            && let Some(m) = materials.get_mut(id.0 as usize)
        {
            let unit = |v: Vec3| v.clamp(Vec3::ZERO, Vec3::ONE);
            set(&mut m.ambient, &tracks.ambient, time);
            set(&mut m.diffuse, &tracks.diffuse, time);
            set(&mut m.specular, &tracks.specular, time);
            set(&mut m.shininess, &tracks.shininess, time);
            set(&mut m.emission, &tracks.emission, time);
            set(&mut m.reflectivity, &tracks.reflectivity, time);
            set(&mut m.transparency, &tracks.transparency, time);
            set(&mut m.ior, &tracks.ior, time);
            // Smooth curves may overshoot between keys: keep values in their valid ranges.
            m.ambient = unit(m.ambient);
            m.diffuse = unit(m.diffuse);
            m.specular = unit(m.specular);
            m.reflectivity = unit(m.reflectivity);
            m.transparency = unit(m.transparency);
            m.emission = m.emission.max(Vec3::ZERO);
            m.shininess = m.shininess.max(0.0);
            m.ior = m.ior.max(1e-3);
        }
    }
}

fn animate_light(tracks: &LightTracks, light: &mut Light, time: f32) {
    let colors = |a: &mut Vec3, d: &mut Vec3, s: &mut Vec3, k: &mut f32| {
        set(a, &tracks.ambient, time);
        set(d, &tracks.diffuse, time);
        set(s, &tracks.specular, time);
        set(k, &tracks.intensity, time);
        *a = a.max(Vec3::ZERO);
        *d = d.max(Vec3::ZERO);
        *s = s.max(Vec3::ZERO);
        *k = k.max(0.0);
    };
    match light {
        Light::Point(l) => {
            colors(
                &mut l.ambient,
                &mut l.diffuse,
                &mut l.specular,
                &mut l.intensity,
            );
            set(&mut l.position, &tracks.position, time);
            set(&mut l.attenuation, &tracks.attenuation, time);
            l.attenuation = l.attenuation.max(Vec3::ZERO);
        }
        Light::Directional(l) => {
            colors(
                &mut l.ambient,
                &mut l.diffuse,
                &mut l.specular,
                &mut l.intensity,
            );
            set(&mut l.direction, &tracks.direction, time);
        }
        Light::Spot(l) => {
            colors(
                &mut l.ambient,
                &mut l.diffuse,
                &mut l.specular,
                &mut l.intensity,
            );
            set(&mut l.position, &tracks.position, time);
            set(&mut l.axis, &tracks.axis, time);
            set(&mut l.half_angle, &tracks.half_angle, time);
            set(&mut l.attenuation, &tracks.attenuation, time);
            l.half_angle = l.half_angle.clamp(1e-3, 90.0);
            l.attenuation = l.attenuation.max(Vec3::ZERO);
        }
    }
}

/// Whether the world's camera, after animation, still defines a view: its eye and target
/// differ and `up` is not along the view direction. `Err` says what is wrong.
pub fn check_camera(world: &hecs::World) -> Result<(), String> {
    for camera in world.query::<&Camera>().iter() {
        let view = camera.target - camera.eye;
        if view.length_squared() == 0.0 || !view.is_finite() {
            return Err(format!(
                "the animated camera's eye and target coincide at {}",
                camera.eye
            ));
        }
        if view.cross(camera.up).length_squared() == 0.0 {
            return Err(format!(
                "the animated camera's up {} is parallel to its view direction {view}",
                camera.up
            ));
        }
    }
    Ok(())
}

/// [`animate`] on a loaded scene.
pub fn animate_scene(scene: &mut Scene, time: f32) {
    animate(&mut scene.world, &mut scene.materials, time);
}

/// Whether any entity of the world has an [`Animation`].
pub fn is_animated(world: &hecs::World) -> bool {
    world.query::<&Animation>().iter().next().is_some()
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
