//! Stage 1: scene file → `hecs::World`.
//!
//! [`load`] reads a RON scene, checks every value as it parses (so errors point at the value),
//! spawns one material entity per named material, loads each mesh file once, and spawns one
//! entity per entry of `entities`: each component as written (a shape or light kind is its
//! own component), a named material as a [`SharedMaterial`] reference to its entity. Nothing downstream of this module parses text; the world is written only here
//! and by the `anim` system.

pub mod animation;
pub mod components;
pub mod compose;
mod diagnose;
pub mod file;
pub(crate) mod locate;
pub mod mesh;
pub mod texture;
pub(crate) mod validate;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec3;

pub use components::*;
pub use file::{Encoding, Mode, SceneFile, Settings, SpecularModel};
pub use mesh::MeshAsset;

use crate::error::{Diagnostic, Error, Result, nearest};
pub(crate) use diagnose::ron_diagnostic;
pub(crate) use locate::{component_occurrences, field_offset, find_word};

/// The position of an entity in the file's `entities` list (a world component), used as its
/// object id and to keep output independent of archetype order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct EntityIndex(pub u32);

/// Which loaded mesh a `Mesh` entity uses (a world component): an index into `Scene::meshes`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshId(pub u32);

/// How many entities have each shape kind, in [`SHAPE_KINDS`] order.
pub fn shape_counts(world: &hecs::World) -> [(&'static str, usize); 5] {
    let count = |n: usize, k: usize| (SHAPE_KINDS[k], n);
    [
        count(world.query::<&Sphere>().iter().count(), 0),
        count(world.query::<&Plane>().iter().count(), 1),
        count(world.query::<&Cuboid>().iter().count(), 2),
        count(world.query::<&Triangle>().iter().count(), 3),
        count(world.query::<&Mesh>().iter().count(), 4),
    ]
}

/// How many entities have each light kind, in [`LIGHT_KINDS`] order.
pub fn light_counts(world: &hecs::World) -> [(&'static str, usize); 3] {
    let count = |n: usize, k: usize| (LIGHT_KINDS[k], n);
    [
        count(world.query::<&PointLight>().iter().count(), 0),
        count(world.query::<&DirectionalLight>().iter().count(), 1),
        count(world.query::<&SpotLight>().iter().count(), 2),
    ]
}

/// The material a shape entity uses: its own `Material`, or the material entity its
/// [`SharedMaterial`] points at (`None`: the default, or a mesh's MTL materials).
pub fn material_of(world: &hecs::World, entity: hecs::Entity) -> Option<Material> {
    if let Ok(own) = world.get::<&Material>(entity) {
        return Some(*own);
    }
    let shared = *world.get::<&SharedMaterial>(entity).ok()?;
    world.get::<&Material>(shared.0).ok().map(|m| *m)
}

/// A loaded scene: the world plus what is shared between its entities.
pub struct Scene {
    /// The scene file.
    pub path: PathBuf,
    /// Its text (kept for diagnostics).
    pub source: String,
    /// Render settings.
    pub settings: Settings,
    /// `I_ga`.
    pub global_ambient: Vec3,
    /// Each mesh file once, shared by the entities that use it.
    pub meshes: Vec<MeshAsset>,
    /// The entities.
    pub world: hecs::World,
    /// Every scene file the scene was read from: the scene file, then each included file.
    pub sources: Vec<PathBuf>,
    /// Every texture the materials use, each file read once.
    pub textures: texture::TextureStore,
}

/// The largest scene file feny reads (bytes): scene files describe, meshes hold geometry.
pub const MAX_SCENE_BYTES: u64 = 64 << 20;

/// Reads and loads a scene file.
pub fn load(path: &Path) -> Result<Scene> {
    let bytes = crate::error::read_input_file(path, "scene file", MAX_SCENE_BYTES)?;
    let source = crate::error::utf8_text(path, bytes, "scene file")?;
    load_str(path, source)
}

/// The RON options every scene file is read with: `Some` may be implied, and a component's
/// fields need no second pair of parentheses (`Sphere(radius: 1)`).
pub fn ron_options() -> ron::Options {
    use ron::extensions::Extensions;
    ron::Options::default()
        .with_default_extension(Extensions::IMPLICIT_SOME | Extensions::UNWRAP_VARIANT_NEWTYPES)
}

/// Parses a scene file's text into its serde form, with located errors.
pub fn parse(path: &Path, source: &str) -> Result<SceneFile> {
    ron_options()
        .from_str::<SceneFile>(source)
        .map_err(|e| ron_diagnostic(path, source, &e).into())
}

/// Loads a scene from text; `path` names it in errors and anchors relative mesh paths.
pub fn load_str(path: &Path, mut source: String) -> Result<Scene> {
    // A byte-order mark (some Windows editors write one) is not part of the text.
    if source.starts_with('\u{feff}') {
        source.drain(..'\u{feff}'.len_utf8());
    }
    // Parse the file and its includes; expand prefabs and repetitions into plain entities.
    // The texture maps the materials name are recorded while parsing (see `texture`).
    texture::begin_requests();
    let composed = compose::compose(path, source)?;

    // Load the maps the scene's own materials name first, so a material's slot is its binding.
    let mut textures = texture::TextureStore::default();
    let texture_sources: Vec<texture::SourceText> = composed
        .sources
        .iter()
        .map(|s| texture::SourceText {
            path: &s.path,
            text: &s.text,
            included_from: &s.included_from,
        })
        .collect();
    texture::resolve_requests(&texture::take_requests(), &texture_sources, &mut textures)?;

    // Spawn one material entity per named material, in name order, for shapes to share.
    let file = &composed.root;
    let mut world = hecs::World::new();
    let named_materials = file
        .materials
        .iter()
        .map(|(name, m)| {
            let entity = world.spawn((*m, MaterialName(name.clone())));
            (name.clone(), entity, *m)
        })
        .collect();

    // Spawn one entity per entry, resolving material names and loading each mesh once.
    let mut spawner = Spawner::new(&composed.sources, named_materials);
    spawner.textures = textures;
    for (index, entry) in composed.entities.iter().enumerate() {
        let mut entity = spawner.entity(index, entry)?;
        world.spawn(entity.build());
    }
    let Spawner {
        cameras,
        meshes,
        textures,
        ..
    } = spawner;
    // Check what only the whole scene can show: a camera, and settings that can be rendered.
    let sources = composed.sources.iter().map(|s| s.path.clone()).collect();
    let source = composed
        .sources
        .into_iter()
        .next()
        .map_or_else(String::new, |s| s.text);
    let file = composed.root;
    if cameras == 0 {
        let at = find_word(&source, "entities").map_or(0..0, |s| s..s + "entities".len());
        return Err(Diagnostic::at_bytes(
            path,
            &source,
            at,
            "the scene has no camera",
            "no entity in this list has a Camera",
        )
        .with_help("add an entity such as `[Camera(eye: (0, 1, 5), target: (0, 0, 0), fov: 45)]`")
        .into());
    }
    check_settings(path, &source, &file.settings)?;
    Ok(Scene {
        path: path.to_path_buf(),
        settings: file.settings,
        global_ambient: file.ambient,
        meshes,
        world,
        source,
        sources,
        textures,
    })
}

/// Turns file entries into entity builders, resolving names and loading meshes once each.
struct Spawner<'a> {
    /// Every file of the scene; `path`, `source` and `chain` are those of the component at hand.
    sources: &'a [compose::Source],
    path: &'a Path,
    source: &'a str,
    chain: &'a [String],
    /// The scene's named materials in name order: name, material entity, value.
    named_materials: Vec<(String, hecs::Entity, Material)>,
    meshes: Vec<MeshAsset>,
    mesh_ids: HashMap<PathBuf, u32>,
    cameras: usize,
    /// Light names seen so far, with the entity that has each ("entity 3").
    light_names: HashMap<String, String>,
    /// Textures of the scene's materials and of its meshes' MTL files.
    textures: texture::TextureStore,
}

impl<'a> Spawner<'a> {
    fn new(
        sources: &'a [compose::Source],
        named_materials: Vec<(String, hecs::Entity, Material)>,
    ) -> Spawner<'a> {
        Spawner {
            sources,
            path: &sources[0].path,
            source: &sources[0].text,
            chain: &sources[0].included_from,
            named_materials,
            meshes: Vec::new(),
            mesh_ids: HashMap::new(),
            cameras: 0,
            light_names: HashMap::new(),
            textures: texture::TextureStore::default(),
        }
    }

    /// Makes `sources[source]` the file that errors point into.
    fn at(&mut self, source: usize) {
        if let Some(s) = self.sources.get(source) {
            self.path = &s.path;
            self.source = &s.text;
            self.chain = &s.included_from;
        }
    }

    fn error(&self, span: std::ops::Range<usize>, message: String, label: &str) -> Diagnostic {
        Diagnostic::at_bytes(self.path, self.source, span, message, label)
            .with_included_from(self.chain.to_vec())
    }

    /// "entity 3" or "entity 3 (\"ball\")": the entity whose component is at `at` of the
    /// current file, by its 1-based position in that file's `entities` (its copy number does not
    /// count: an error is the same in every copy) and its `Name`.
    fn entity_label(&self, at: usize, index: usize, name: Option<&str>) -> String {
        let number = match locate::value_context(self.source, at).owner {
            Some(locate::Owner::Entity { number, .. }) => number,
            _ => index + 1,
        };
        match name {
            Some(n) => format!("entity {number} (\"{n}\")"),
            None => format!("entity {number}"),
        }
    }

    fn entity(&mut self, index: usize, entry: &compose::Entry) -> Result<hecs::EntityBuilder> {
        // Its name first, so that every message about the entity can give it.
        let entity_name = entry.components.iter().find_map(|c| match c {
            Component::Name(n) => Some(n.as_str()),
            _ => None,
        });
        // Add each component, refusing a second one of a kind.
        let mut b = hecs::EntityBuilder::new();
        b.add(EntityIndex(index as u32));
        let mut shape: Option<&'static str> = None;
        let mut light: Option<&'static str> = None;
        let mut has_camera = false;
        let mut has_material = false;
        // A named material, added once the Animation is known (an animated one is copied).
        let mut shared: Option<(hecs::Entity, Material)> = None;
        let mut has_transform = false;
        let mut has_name = false;
        let mut name: Option<(String, std::ops::Range<usize>, usize)> = None;
        let mut material_span = (0..0, 0);
        let mut animation: Option<(
            &crate::scene::animation::Animation,
            std::ops::Range<usize>,
            usize,
        )> = None;
        for (component, origin) in entry.components.iter().zip(&entry.origins) {
            let word = component_word(component);
            self.at(origin.source);
            let span = origin.span.clone();
            let duplicate = |seen: bool, what: &str| -> Result<()> {
                if seen {
                    return Err(self
                        .error(
                            span.clone(),
                            format!(
                                "{} has a second {what}",
                                self.entity_label(span.start, index, entity_name)
                            ),
                            "second one here",
                        )
                        .with_help("an entity has at most one of each; make another entity")
                        .into());
                }
                Ok(())
            };
            match component {
                Component::Name(n) => {
                    duplicate(has_name, "Name")?;
                    has_name = true;
                    name = Some((n.clone(), span.clone(), origin.source));
                    b.add(Name(n.clone()));
                }
                Component::Transform(t) => {
                    duplicate(has_transform, "Transform")?;
                    has_transform = true;
                    b.add(*t);
                }
                Component::Sphere(_)
                | Component::Plane(_)
                | Component::Cuboid(_)
                | Component::Triangle(_)
                | Component::Mesh(_) => {
                    if let Some(first) = shape {
                        let label = self.entity_label(span.start, index, entity_name);
                        return Err(self
                            .error(
                                span,
                                format!(
                                    "{label} already has a shape ({first}); a {word} cannot be added"
                                ),
                                "second shape here",
                            )
                            .with_help("give each shape its own entity")
                            .into());
                    }
                    shape = Some(word);
                    // Each kind is its own component, so systems query the kinds they handle.
                    match component {
                        Component::Sphere(s) => b.add(*s),
                        Component::Plane(p) => b.add(*p),
                        Component::Cuboid(c) => b.add(*c),
                        Component::Triangle(t) => b.add(*t),
                        Component::Mesh(m) => {
                            let id = self.mesh(m, span.clone())?;
                            b.add(MeshId(id)).add(m.clone())
                        }
                        _ => unreachable!("matched shape components above"),
                    };
                }
                Component::Material(m) => {
                    duplicate(has_material, "Material")?;
                    has_material = true;
                    material_span = (span.clone(), origin.source);
                    match m {
                        MaterialRef::Inline(m) => {
                            b.add(*m);
                        }
                        MaterialRef::Named(name) => shared = Some(self.named_material(name)?),
                    }
                }
                Component::PointLight(_)
                | Component::DirectionalLight(_)
                | Component::SpotLight(_) => {
                    if let Some(first) = light {
                        let label = self.entity_label(span.start, index, entity_name);
                        return Err(self
                            .error(
                                span,
                                format!("{label} already has a light ({first})"),
                                "second light here",
                            )
                            .with_help("give each light its own entity")
                            .into());
                    }
                    light = Some(word);
                    match component {
                        Component::PointLight(l) => b.add(*l),
                        Component::DirectionalLight(l) => b.add(*l),
                        Component::SpotLight(l) => b.add(*l),
                        _ => unreachable!("matched light components above"),
                    };
                }
                Component::Camera(c) => {
                    duplicate(has_camera, "Camera")?;
                    has_camera = true;
                    self.cameras += 1;
                    if self.cameras > 1 {
                        return Err(self
                            .error(span, "the scene has a second camera".into(), "second camera here")
                            .with_help("a scene renders through exactly one camera; remove or comment out the others")
                            .into());
                    }
                    if (c.target - c.eye).length_squared() == 0.0 {
                        return Err(self
                            .error(
                                span,
                                "the camera's eye and target are the same point".into(),
                                "here",
                            )
                            .with_help("move `target` to the point the camera looks at")
                            .into());
                    }
                    if (c.target - c.eye).cross(c.up).length_squared() == 0.0 {
                        return Err(self
                            .error(
                                span,
                                "the camera's `up` is parallel to its view direction".into(),
                                "here",
                            )
                            .with_help("use an `up` that is not along eye → target, e.g. (0, 1, 0)")
                            .into());
                    }
                    b.add(*c);
                }
                Component::Animation(a) => {
                    duplicate(animation.is_some(), "Animation")?;
                    animation = Some((a, span.clone(), origin.source));
                }
                Component::Prefab(_) | Component::Repeat(_) => {
                    // `compose` has replaced these; one left over is a bug, not the user's.
                    return Err(self
                        .error(
                            span,
                            format!("internal error: an unexpanded {word}"),
                            "here",
                        )
                        .into());
                }
            }
        }
        // Check the entity as a whole: what its Animation animates, unique light names, no
        // Material without a shape.
        if let Some((a, span, source)) = &animation {
            self.at(*source);
            self.animation(&mut b, a, span.clone(), has_material)?;
        }
        if let Some((entity, value)) = shared {
            let animated = animation
                .as_ref()
                .is_some_and(|(a, ..)| a.material.is_some());
            if animated {
                // Its own copy, so that animating it leaves the other users of the material be.
                b.add(value);
            } else {
                b.add(SharedMaterial(entity));
            }
        }
        if let (Some(_), Some((n, span, source))) = (light, &name) {
            self.at(*source);
            // Light names select term buffers, EXR channels and `feny relight --light NAME`, so
            // they must be unique.
            let label = self.entity_label(span.start, index, None);
            if let Some(first) = self.light_names.insert(n.clone(), label) {
                return Err(self
                    .error(
                        span.clone(),
                        format!("a second light is named \"{n}\" ({first} is too)"),
                        "second light of this name",
                    )
                    .with_help("light names pick the light's term images and relighting channels: give each light its own name")
                    .into());
            }
        }
        if has_material && shape.is_none() {
            let (span, source) = material_span.clone();
            self.at(source);
            let label = self.entity_label(span.start, index, entity_name);
            return Err(self
                .error(span, format!("{label} has a Material but no shape"), "here")
                .with_help("add a Sphere, Plane, Cuboid, Triangle or Mesh to the entity")
                .into());
        }
        Ok(b)
    }

    /// Checks that an entity's Animation animates only components the entity has (located at
    /// the offending field), and adds a Transform for transform tracks.
    fn animation(
        &mut self,
        b: &mut hecs::EntityBuilder,
        a: &crate::scene::animation::Animation,
        span: std::ops::Range<usize>,
        has_material: bool,
    ) -> Result<()> {
        let source = self.source;
        let field = |from: usize, word: &str| -> std::ops::Range<usize> {
            field_offset(source, from, word).map_or(span.clone(), |i| i..i + word.len())
        };
        let missing = |at: std::ops::Range<usize>, what: &str, help: &str| -> Error {
            self.error(
                at,
                format!("this Animation animates a {what}, but its entity has none"),
                "nothing to animate",
            )
            .with_help(help.to_owned())
            .into()
        };
        b.add(a.clone());
        if a.moves() && !b.has::<Transform>() {
            b.add(Transform::default());
        }
        if let Some(tracks) = &a.light {
            let at = field(span.start, "light");
            let (point, directional, spot) = (
                b.has::<PointLight>(),
                b.has::<DirectionalLight>(),
                b.has::<SpotLight>(),
            );
            let kind = match (point, directional, spot) {
                (true, _, _) => "PointLight",
                (_, true, _) => "DirectionalLight",
                (_, _, true) => "SpotLight",
                _ => {
                    return Err(missing(
                        at,
                        "light",
                        "put the Animation on the light's entity, or add a PointLight, DirectionalLight or SpotLight",
                    ));
                }
            };
            let present: [(&str, bool, bool); 5] = [
                // (field, animated, the light has it)
                ("position", tracks.position.is_some(), !directional),
                ("direction", tracks.direction.is_some(), directional),
                ("axis", tracks.axis.is_some(), spot),
                ("half_angle", tracks.half_angle.is_some(), spot),
                ("attenuation", tracks.attenuation.is_some(), !directional),
            ];
            for (name, animated, has) in present {
                if animated && !has {
                    let fields = if directional {
                        "a DirectionalLight has direction, ambient, diffuse, specular and intensity"
                    } else if point {
                        "a PointLight has position, attenuation, ambient, diffuse, specular and intensity"
                    } else {
                        "a SpotLight has position, axis, half_angle, attenuation, ambient, diffuse, specular and intensity"
                    };
                    return Err(self
                        .error(
                            field(at.start, name),
                            format!("a {kind} has no `{name}` to animate"),
                            "not a field of this light",
                        )
                        .with_help(fields)
                        .into());
                }
            }
        }
        if a.camera.is_some() && !b.has::<Camera>() {
            return Err(missing(
                field(span.start, "camera"),
                "camera",
                "put the Animation on the camera's entity",
            ));
        }
        if a.material.is_some() && !has_material {
            return Err(missing(
                field(span.start, "material"),
                "material",
                "add a Material to the entity (a mesh's own MTL materials cannot be animated)",
            ));
        }
        Ok(())
    }

    /// The material entity of the scene's `materials` entry `name`, and its value.
    fn named_material(&self, name: &str) -> Result<(hecs::Entity, Material)> {
        if let Some((_, entity, value)) = self.named_materials.iter().find(|(n, ..)| n == name) {
            return Ok((*entity, *value));
        }
        let quoted = format!("\"{name}\"");
        let at = self
            .source
            .match_indices(&quoted)
            .map(|(i, _)| i)
            .find(|&i| self.source[..i].trim_end().ends_with("Material("))
            .map_or(0..0, |i| i..i + quoted.len());
        let known: Vec<&str> = self
            .named_materials
            .iter()
            .map(|(n, ..)| n.as_str())
            .collect();
        let help = match nearest(name, known.iter().copied()) {
            Some(n) => format!("did you mean \"{n}\"?"),
            None if known.is_empty() => "the scene's `materials` map is empty; define it there, or write the material inline".into(),
            None => format!("the scene's materials are: {}", known.join(", ")),
        };
        Err(self
            .error(
                at,
                format!("unknown material \"{name}\""),
                "not in the scene's `materials`",
            )
            .with_help(help)
            .into())
    }

    fn mesh(&mut self, m: &Mesh, span: std::ops::Range<usize>) -> Result<u32> {
        let base = self.path.parent().unwrap_or(Path::new("."));
        let file = base.join(&m.file);
        let key = std::fs::canonicalize(&file).unwrap_or_else(|_| file.clone());
        if let Some(&id) = self.mesh_ids.get(&key) {
            return Ok(id);
        }
        if !file.is_file() {
            return Err(self
                .error(
                    span,
                    format!("mesh file `{}` not found", file.display()),
                    "this mesh",
                )
                .with_help("the path is relative to the scene file's folder")
                .into());
        }
        let mut asset = mesh::load_obj_with(&file, &mut self.textures)?;
        if !m.smooth {
            asset.normals = None;
        }
        let id = self.meshes.len() as u32;
        self.meshes.push(asset);
        self.mesh_ids.insert(key, id);
        Ok(id)
    }
}

/// The word a component is written with in a scene file.
fn component_word(c: &Component) -> &'static str {
    match c {
        Component::Name(_) => "Name",
        Component::Transform(_) => "Transform",
        Component::Sphere(_) => "Sphere",
        Component::Plane(_) => "Plane",
        Component::Cuboid(_) => "Cuboid",
        Component::Triangle(_) => "Triangle",
        Component::Mesh(_) => "Mesh",
        Component::Material(_) => "Material",
        Component::PointLight(_) => "PointLight",
        Component::DirectionalLight(_) => "DirectionalLight",
        Component::SpotLight(_) => "SpotLight",
        Component::Camera(_) => "Camera",
        Component::Animation(_) => "Animation",
        Component::Prefab(_) => "Prefab",
        Component::Repeat(_) => "Repeat",
    }
}

/// The largest image feny will allocate term buffers for, in pixels (16k × 16k).
pub const MAX_PIXELS: u64 = 16384 * 16384;

/// Checks width, height and samples; `source` locates the offending setting.
fn check_settings(path: &Path, source: &str, s: &Settings) -> Result<()> {
    let at = |key: &str| find_word(source, key).map_or(0..0, |i| i..i + key.len());
    if let Err(message) = check_resolution(s.width, s.height) {
        let key = if s.width == 0 || (s.height != 0 && s.width >= s.height) {
            "width"
        } else {
            "height"
        };
        return Err(
            Diagnostic::at_bytes(path, source, at(key), message, "this setting")
                .with_help("lower width and height (at most 16384 × 16384 pixels)")
                .into(),
        );
    }
    if let Some(duration) = s.duration {
        let frames = f64::from(duration) * f64::from(s.fps);
        if frames.round() > f64::from(crate::scene::animation::MAX_FRAMES) {
            return Err(Diagnostic::at_bytes(
                path,
                source,
                at("duration"),
                format!(
                    "a duration of {duration:?} s at {:?} fps is more than the {} frames one run renders",
                    s.fps,
                    crate::scene::animation::MAX_FRAMES
                ),
                "this setting",
            )
            .with_help("shorten the duration, or give `frames`")
            .into());
        }
    }
    if s.samples == 0 {
        return Err(Diagnostic::at_bytes(
            path,
            source,
            at("samples"),
            "samples must be at least 1",
            "here",
        )
        .into());
    }
    Ok(())
}

/// Whether an image of `width × height` can be rendered (non-zero, and term buffers that fit).
pub fn check_resolution(width: u32, height: u32) -> std::result::Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!(
            "resolution {width} × {height} is empty: width and height must be at least 1"
        ));
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_PIXELS {
        return Err(format!(
            "resolution {width} × {height} ({pixels} pixels) is too large to allocate: each term buffer would need {:.1} GiB",
            pixels as f64 * 12.0 / (1u64 << 30) as f64
        ));
    }
    Ok(())
}
