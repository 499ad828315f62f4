//! # feny
//!
//! A fast, data-oriented CPU ray tracer for the classical empirical lighting model: global
//! ambient plus, per light, ambient, diffuse and specular terms; point, directional and spot
//! lights; ray casting and Whitted ray tracing.
//!
//! Data flows one way, and the modules are declared in that order; each imports only from
//! modules above it:
//!
//! ```text
//! scene file ──scene──▶ hecs::World ──flat──▶ FlatScene (BVHs, light arrays, camera)
//!   ──trace──▶ hits ──shade──▶ term slots ──render──▶ Film ──film──▶ PNG / EXR files
//! ```
//!
//! An animation runs the same stages per frame after `anim::animate` has written the frame's
//! keyframed values into the world; `frames` drives that loop (range, shard, resume), parsing
//! the scene and building the mesh BVHs once for all frames.
//!
//! ```
//! let source = r#"(
//!     entities: [
//!         [Camera(eye: (0, 0, 4), target: (0, 0, 0), fov: 40)],
//!         [Sphere(radius: 1), Material(diffuse: (0.9, 0.2, 0.1))],
//!         [PointLight(position: (2, 3, 4))],
//!     ],
//!     settings: (width: 32, height: 24),
//! )"#;
//! let scene = feny::scene::load_str("inline.ron".as_ref(), source.to_string()).unwrap();
//! let meshes = feny::flat::build_meshes(&scene);
//! let flat = feny::flat::FlatScene::extract(&scene, &meshes, scene.settings);
//! let (film, _stats) = feny::render::render(&flat, &Default::default(), None);
//! let centre = film.beauty()[(12 * 32 + 16) as usize];
//! assert!(centre.x > centre.y, "a red sphere lit from the front: {centre}");
//! ```
//!
//! One known exception to the order: `scene` names `anim::Animation`, the component that holds
//! keyframe tracks, because a scene file declares them; the `anim` system that applies them each
//! frame is downstream of `scene`.
#![warn(missing_docs)]

pub mod error;
pub mod accel;
pub mod scene;
pub mod anim;
pub mod flat;
pub mod trace;
pub mod shade;
pub mod render;
pub mod film;
pub mod relight;
pub mod frames;
pub mod pipeline;
pub mod throughput;
pub mod watch;

pub use error::{Error, Result};
