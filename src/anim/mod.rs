//! Stage 1½: keyframed animation of the world.
//!
//! An entity's [`Animation`] component (declared with the scene, in
//! [`crate::scene::animation`]) holds one [`Track`] per animated property, keyed in
//! seconds. [`animate`] is the per-frame system: it samples every track at the frame's time and
//! writes the values into the entity's `Transform`, light (`PointLight`, `DirectionalLight` or
//! `SpotLight`), `Camera` and (its own copy of) its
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

use glam::Vec3;

pub use crate::scene::animation::{
    Animation, CameraTracks, FrameRange, Interpolation, Key, LightTracks, MAX_FRAMES,
    MaterialTracks, Track, check_frame_count, frame_range, frame_time, track,
};
use crate::scene::{Camera, DirectionalLight, Material, PointLight, Scene, SpotLight, Transform};

fn set<T: track::Value>(slot: &mut T, track: &Option<Track<T>>, time: f32) {
    if let Some(track) = track {
        *slot = track.sample(time);
    }
}

/// The per-frame system: writes every animated property's value at `time` (seconds) into the
/// world's components (an entity with material tracks has a `Material` of its own, see
/// `scene::load`). Properties without a track are left alone, so applying it twice, or for
/// frames in any order, gives the same world as applying it once.
pub fn animate(world: &mut hecs::World, time: f32) {
    for (anim, transform, (point, directional, spot), camera, material) in world.query_mut::<(
        &Animation,
        Option<&mut Transform>,
        (
            Option<&mut PointLight>,
            Option<&mut DirectionalLight>,
            Option<&mut SpotLight>,
        ),
        Option<&mut Camera>,
        Option<&mut Material>,
    )>() {
        // Place it
        if let Some(t) = transform {
            set(&mut t.translation, &anim.translation, time);
            if let Some(r) = &anim.rotation {
                t.rotation = r.sample_rotation(time);
            }
            set(&mut t.scale, &anim.scale, time);
        }
        // Its light, whichever kind it is
        if let Some(tracks) = &anim.light {
            if let Some(l) = point {
                animate_point_light(tracks, l, time);
            }
            if let Some(l) = directional {
                animate_directional_light(tracks, l, time);
            }
            if let Some(l) = spot {
                animate_spot_light(tracks, l, time);
            }
        }
        // Its camera, keeping the field of view renderable
        if let (Some(tracks), Some(c)) = (&anim.camera, camera) {
            set(&mut c.eye, &tracks.eye, time);
            set(&mut c.target, &tracks.target, time);
            set(&mut c.up, &tracks.up, time);
            set(&mut c.fov, &tracks.fov, time);
            c.fov = c.fov.clamp(1e-3, 179.999);
        }
        // Its own material
        if let (Some(tracks), Some(m)) = (&anim.material, material) {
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

/// The tracks every light kind has: its three colours and intensity, kept non-negative.
fn animate_colors(
    tracks: &LightTracks,
    (ambient, diffuse, specular, intensity): (&mut Vec3, &mut Vec3, &mut Vec3, &mut f32),
    time: f32,
) {
    set(ambient, &tracks.ambient, time);
    set(diffuse, &tracks.diffuse, time);
    set(specular, &tracks.specular, time);
    set(intensity, &tracks.intensity, time);
    *ambient = ambient.max(Vec3::ZERO);
    *diffuse = diffuse.max(Vec3::ZERO);
    *specular = specular.max(Vec3::ZERO);
    *intensity = intensity.max(0.0);
}

fn animate_point_light(tracks: &LightTracks, l: &mut PointLight, time: f32) {
    animate_colors(tracks, l.colors_mut(), time);
    set(&mut l.position, &tracks.position, time);
    set(&mut l.attenuation, &tracks.attenuation, time);
    l.attenuation = l.attenuation.max(Vec3::ZERO);
}

fn animate_directional_light(tracks: &LightTracks, l: &mut DirectionalLight, time: f32) {
    animate_colors(tracks, l.colors_mut(), time);
    set(&mut l.direction, &tracks.direction, time);
}

fn animate_spot_light(tracks: &LightTracks, l: &mut SpotLight, time: f32) {
    animate_colors(tracks, l.colors_mut(), time);
    set(&mut l.position, &tracks.position, time);
    set(&mut l.axis, &tracks.axis, time);
    set(&mut l.half_angle, &tracks.half_angle, time);
    set(&mut l.attenuation, &tracks.attenuation, time);
    l.half_angle = l.half_angle.clamp(1e-3, 90.0);
    l.attenuation = l.attenuation.max(Vec3::ZERO);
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
    animate(&mut scene.world, time);
}

/// Whether any entity of the world has an [`Animation`].
pub fn is_animated(world: &hecs::World) -> bool {
    world.query::<&Animation>().iter().next().is_some()
}
