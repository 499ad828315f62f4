//! # feny
//!
//! A fast, data-oriented CPU ray tracer for the classical empirical lighting model: global
//! ambient plus, per light, ambient, diffuse and specular terms; point, directional and spot
//! lights; ray casting and Whitted ray tracing.
//!
//! Data flows one way, and the modules are declared in that order; each imports only from
//! modules above it (`tests/imports.rs` reads every `crate::` path and keeps it so):
//!
//! ```text
//! scene file ──scene──▶ hecs::World ──flat──▶ FlatScene (BVHs, light arrays, camera)
//!   ──trace──▶ hits ──shade──▶ term slots ──render──▶ Film ──film──▶ PNG / EXR files
//! ```
//!
//! Two modules hold shared definitions rather than a stage: `slots`, the term-slot layout that
//! `flat` sizes, `shade` fills and `film`, `relight` and `watch` read; and `film`, the `Film`
//! type that `render` fills (declared before `render` for that reason). After the stages come
//! `frames` (animation sequences), `pipeline` (a still or a sequence as one library call, the
//! layer under `feny render`), `throughput` (`feny bench`) and `watch` (the live preview).
//!
//! The world holds one component per shape kind (`scene::Sphere`, `Plane`, `Cuboid`,
//! `Triangle`, `Mesh`) and per light kind (`PointLight`, `DirectionalLight`, `SpotLight`), so
//! each system queries the kinds it handles; materials are components too: a shape's own
//! `Material`, or a `SharedMaterial` pointing at the material entity of a named one.
//!
//! An animation runs the same stages per frame after `anim::animate` has written the frame's
//! keyframed values (declared in the scene file, as `scene::animation`) into the world;
//! `frames` drives that loop (range, shard, resume), parsing the scene and building the mesh
//! BVHs once for all frames.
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
#![warn(missing_docs)]

pub mod error;
pub mod procfs;
pub mod slots;
pub mod accel;
pub mod scene;
pub mod anim;
pub mod flat;
pub mod trace;
pub mod shade;
pub mod film;
pub mod render;
pub mod relight;
pub mod frames;
pub mod pipeline;
pub mod throughput;
pub mod watch;

pub use error::{Error, Result};
