//! Stage 2: `hecs::World` → flat, cache-friendly render data.
//!
//! [`build_meshes`] builds one bottom-level BVH per mesh file (once per scene, reused by every
//! frame of an animation); [`FlatScene::extract`] is the system that queries the world and lays
//! out objects, a top-level BVH over them, one light array per light type, the materials and the
//! camera. It queries each shape and light kind's component on its own, and lays the materials
//! out in one array (`MaterialTable`): a shared material is one entry for all its users. After
//! it, nothing touches the world: the hot path reads only these arrays.

pub mod camera;
pub mod lights;
pub mod texture;

use std::collections::HashMap;
use std::sync::Arc;

use glam::{Affine3A, Mat3A, Vec2, Vec3};

use crate::accel::{Aabb, Bvh, TriangleBvh};
use crate::scene::{
    Camera, Cuboid, DirectionalLight, EntityIndex, Material, MaterialName, Mesh, MeshAsset, MeshId,
    Name, Plane, PointLight, Scene, Settings, SharedMaterial, Sphere, SpotLight, Transform,
    Triangle,
};
pub use camera::PinholeCamera;
pub use lights::Lights;

/// A mesh ready for tracing: its BVH plus what shading needs per triangle.
pub struct MeshAccel {
    /// Bottom-level BVH over the mesh's triangles (object space).
    pub bvh: TriangleBvh,
    /// The triangles, indexed by `Hit::prim`, for face normals.
    pub triangles: Vec<[Vec3; 3]>,
    /// Per-corner normals, for smooth shading, if the file had them.
    pub normals: Option<Vec<[Vec3; 3]>>,
    /// Per triangle, an index into the scene's materials (`u32::MAX`: none in the file).
    pub triangle_materials: Vec<u32>,
    /// Whether every material of the mesh is opaque (it then blocks shadow rays).
    pub opaque: bool,
    /// Per-corner texture coordinates, if the file had them.
    pub uvs: Option<Vec<[Vec2; 3]>>,
    /// Whether some triangle's material has a map that can cut it out (its hits are then
    /// filtered, see `flat::texture`).
    pub cuts_out: bool,
    /// The edge of an equilateral triangle of the mesh's mean triangle area (object space):
    /// how fine the mesh is against a packet's footprint (see `trace::PACKET_FOOTPRINT`).
    pub triangle_size: f32,
}

/// Builds the bottom-level structure of each mesh (in parallel inside the BVH builder).
pub fn build_meshes(scene: &Scene) -> Vec<Arc<MeshAccel>> {
    // The mesh files' materials sit in the flat material array as `MaterialTable` lays it out.
    let table = MaterialTable::new(scene);
    // (which maps can cut out does not depend on the encoding)
    let textures = texture::FlatTextures::new(&scene.textures, scene.settings.encoding);
    scene
        .meshes
        .iter()
        .zip(&table.mesh_bases)
        .map(|(asset, &base)| Arc::new(mesh_accel(asset, base, &table.materials, &textures)))
        .collect()
}

/// The flat material array of a scene, and which entity's material is where in it.
///
/// The layout is a pure function of the world's structure (which entities have which material
/// components), not of the materials' values, so an animation frame keeps every index: the
/// scene's named materials by name, then each mesh file's MTL materials by `MeshId`, then
/// each shape entity's own (inline) material in file order, then the default material.
/// A named material is one entry however many shapes share it.
struct MaterialTable {
    /// The materials, the default one last.
    materials: Vec<Material>,
    /// The index of the `Material` of each entity that has one (material entities and shape
    /// entities with their own).
    slots: EntitySlots,
    /// For each mesh file, the index of its first MTL material.
    mesh_bases: Vec<u32>,
}

impl MaterialTable {
    fn new(scene: &Scene) -> MaterialTable {
        let world = &scene.world;
        let mut materials = Vec::new();
        let mut slots = EntitySlots::default();
        let mut add = |materials: &mut Vec<Material>, entity: Option<hecs::Entity>, m: Material| {
            if let Some(e) = entity {
                slots.insert(e, materials.len() as u32);
            }
            materials.push(m);
        };

        // The named materials, by name.
        let mut named: Vec<(String, hecs::Entity, Material)> = world
            .query::<(hecs::Entity, &MaterialName, &Material)>()
            .iter()
            .map(|(e, n, m)| (n.0.clone(), e, *m))
            .collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        for (_, entity, m) in named {
            add(&mut materials, Some(entity), m);
        }

        // Each mesh file's own materials.
        let mut mesh_bases = Vec::with_capacity(scene.meshes.len());
        for asset in &scene.meshes {
            mesh_bases.push(materials.len() as u32);
            for &m in &asset.materials {
                add(&mut materials, None, m);
            }
        }

        // Each shape entity's own material, in file order; then the default.
        let mut own: Vec<(u32, hecs::Entity, Material)> = world
            .query::<(hecs::Entity, &EntityIndex, &Material)>()
            .iter()
            .map(|(e, i, m)| (i.0, e, *m))
            .collect();
        own.sort_by_key(|o| o.0);
        for (_, entity, m) in own {
            add(&mut materials, Some(entity), m);
        }
        add(&mut materials, None, Material::default());
        MaterialTable {
            materials,
            slots,
            mesh_bases,
        }
    }
}

fn mesh_accel(
    asset: &MeshAsset,
    material_base: u32,
    materials: &[Material],
    textures: &texture::FlatTextures,
) -> MeshAccel {
    let triangle_materials: Vec<u32> = asset
        .triangle_materials
        .iter()
        .map(|&m| {
            if m == u32::MAX {
                u32::MAX
            } else {
                m + material_base
            }
        })
        .collect();
    let opaque = triangle_materials
        .iter()
        .all(|&m| m == u32::MAX || materials[m as usize].transparency == Vec3::ZERO);
    let cuts_out = asset.uvs.is_some()
        && triangle_materials
            .iter()
            .any(|&m| m != u32::MAX && textures.may_cut_out(&materials[m as usize]));
    let area: f64 = asset
        .triangles
        .iter()
        .map(|[a, b, c]| f64::from((*b - *a).cross(*c - *a).length()) * 0.5)
        .sum();
    let mean_area = area / asset.triangles.len().max(1) as f64;
    // An equilateral triangle of side s has area s² √3 / 4.
    let triangle_size = (mean_area * 4.0 / 3f64.sqrt()).sqrt() as f32;
    MeshAccel {
        triangle_size,
        uvs: asset.uvs.clone(),
        cuts_out,
        bvh: TriangleBvh::build(&asset.triangles),
        triangles: asset.triangles.clone(),
        normals: asset.normals.clone(),
        triangle_materials,
        opaque,
    }
}

/// The geometry of an object, in its own space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectShape {
    /// Sphere at the origin.
    Sphere {
        /// Radius.
        radius: f32,
    },
    /// The plane `normal · p = offset` (unit normal).
    Plane {
        /// Unit normal.
        normal: Vec3,
        /// Offset along the normal.
        offset: f32,
    },
    /// Box `[-half, half]`.
    Cuboid {
        /// Half edge lengths.
        half: Vec3,
    },
    /// One triangle.
    Triangle {
        /// Corners.
        corners: [Vec3; 3],
    },
    /// An instance of `FlatScene::meshes[mesh]`.
    Mesh {
        /// Index into `FlatScene::meshes`.
        mesh: u32,
    },
}

/// One renderable object: a shape placed in the world with a material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    /// The shape in object space.
    pub shape: ObjectShape,
    /// Object → world.
    pub to_world: Affine3A,
    /// World → object (rays are intersected in object space; `t` is unchanged because the
    /// direction is not renormalised).
    pub to_object: Affine3A,
    /// Transforms object-space normals to world space (inverse transpose).
    pub normal_to_world: Mat3A,
    /// Material index (`u32::MAX` for meshes without an override: per-triangle materials).
    pub material: u32,
    /// The entity's position in the scene file (the object-id AOV).
    pub id: u32,
    /// Whether `to_world` is the identity (rays need no transform).
    pub identity: bool,
    /// Whether it blocks shadow rays (opaque material).
    pub opaque: bool,
    /// Whether its hits pass through a cut-out map (meshes and triangles; see `flat::texture`).
    pub cuts_out: bool,
}

/// Everything a frame needs, flat.
pub struct FlatScene {
    /// Render settings (after command-line overrides).
    pub settings: Settings,
    /// The camera.
    pub camera: PinholeCamera,
    /// `I_ga`.
    pub global_ambient: Vec3,
    /// All materials; index `materials.len() - 1` is the default material.
    pub materials: Vec<Material>,
    /// All objects: the bounded ones first (indexed by the top-level BVH), then the infinite
    /// planes from `first_plane` on (tested for every ray).
    pub objects: Vec<Object>,
    /// Index of the first plane in `objects`.
    pub first_plane: usize,
    /// Top-level BVH over `objects[..first_plane]`.
    pub tlas: Bvh,
    /// Bottom-level structures, shared between frames and instances.
    pub meshes: Vec<Arc<MeshAccel>>,
    /// Lights, one array per type.
    pub lights: Lights,
    /// The materials' textures, decoded for the settings' encoding.
    pub textures: texture::FlatTextures,
}

impl FlatScene {
    /// The system that flattens the world. `meshes` comes from [`build_meshes`] on the same
    /// scene; `settings` may differ from the file's (command-line overrides).
    pub fn extract(scene: &Scene, meshes: &[Arc<MeshAccel>], settings: Settings) -> FlatScene {
        extract_with_entities(scene, meshes, settings).flat
    }

    /// The number of term slots: background, emission, global ambient, then per light its
    /// ambient, diffuse and specular.
    pub fn term_slots(&self) -> usize {
        crate::slots::slot_count(self.lights.len())
    }
}

/// A `u32` per entity, indexed by `Entity::id` (hecs keeps ids dense): a full extraction
/// looks up every shape's material, and this is cheaper than hashing for thousands of them.
#[derive(Debug, Clone, Default)]
struct EntitySlots(Vec<u32>);

impl EntitySlots {
    fn insert(&mut self, entity: hecs::Entity, slot: u32) {
        let i = entity.id() as usize;
        if self.0.len() <= i {
            self.0.resize(i + 1, u32::MAX);
        }
        self.0[i] = slot;
    }

    fn get(&self, entity: hecs::Entity) -> Option<u32> {
        let slot = self.0.get(entity.id() as usize).copied()?;
        (slot != u32::MAX).then_some(slot)
    }
}

/// A flat scene with what [`IncrementalExtract`] needs to find its parts' entities again.
struct Extracted {
    flat: FlatScene,
    /// The entity of each object, in the order of `flat.objects`.
    entities: Vec<hecs::Entity>,
    /// The index in `flat.materials` of each entity's own `Material`.
    material_slots: EntitySlots,
}

/// [`FlatScene::extract`], also returning the entities of the objects and materials.
fn extract_with_entities(
    scene: &Scene,
    meshes: &[Arc<MeshAccel>],
    settings: Settings,
) -> Extracted {
    let world = &scene.world;

    // Lay out the materials: each named one once, however many shapes share it.
    let MaterialTable {
        materials, slots, ..
    } = MaterialTable::new(scene);

    // Flatten each shape entity into an object, kind by kind, then put them in file order so
    // that ids and output never depend on archetype order.
    let inputs = ObjectInputs {
        materials: &materials,
        material_slots: &slots,
        meshes,
    };
    let mut shapes: Vec<(u32, hecs::Entity, Object)> = Vec::new();
    shapes.extend(flatten_kind::<Sphere>(world, &inputs));
    shapes.extend(flatten_kind::<Plane>(world, &inputs));
    shapes.extend(flatten_kind::<Cuboid>(world, &inputs));
    shapes.extend(flatten_kind::<Triangle>(world, &inputs));
    shapes.extend(flatten_kind::<Mesh>(world, &inputs));
    shapes.sort_by_key(|(i, _, _)| *i);

    // Mark the objects whose hits a cut-out map filters.
    let textures = texture::FlatTextures::new(&scene.textures, settings.encoding);
    for (_, _, object) in &mut shapes {
        object.cuts_out = cuts_out(object, &materials, meshes, &textures);
    }

    // Put the bounded objects first (the top-level BVH indexes them), the infinite planes after.
    let (planes, bounded): (Vec<_>, Vec<_>) = shapes
        .into_iter()
        .partition(|(_, _, o)| matches!(o.shape, ObjectShape::Plane { .. }));
    let first_plane = bounded.len();
    let (entities, objects): (Vec<hecs::Entity>, Vec<Object>) = bounded
        .into_iter()
        .chain(planes)
        .map(|(_, e, o)| (e, o))
        .unzip();

    // Build the top-level BVH over the bounded objects' world boxes.
    let boxes: Vec<Aabb> = objects[..first_plane]
        .iter()
        .map(|o| world_bounds(o, meshes))
        .collect();
    let tlas = Bvh::build(&boxes);

    let flat = FlatScene {
        camera: extract_camera(scene, &settings),
        lights: extract_lights(world),
        settings,
        global_ambient: scene.global_ambient,
        materials,
        objects,
        first_plane,
        tlas,
        meshes: meshes.to_vec(),
        textures,
    };
    Extracted {
        flat,
        entities,
        material_slots: slots,
    }
}

/// A shape component: what it becomes in object space.
trait ShapeKind: hecs::Component {
    /// The object-space shape; `mesh` is the entity's `MeshId` (meshes only).
    fn object_shape(&self, mesh: Option<&MeshId>) -> ObjectShape;
}

impl ShapeKind for Sphere {
    fn object_shape(&self, _: Option<&MeshId>) -> ObjectShape {
        ObjectShape::Sphere {
            radius: self.radius,
        }
    }
}

impl ShapeKind for Plane {
    fn object_shape(&self, _: Option<&MeshId>) -> ObjectShape {
        ObjectShape::Plane {
            normal: self.normal / self.normal.length(),
            offset: self.offset,
        }
    }
}

impl ShapeKind for Cuboid {
    fn object_shape(&self, _: Option<&MeshId>) -> ObjectShape {
        ObjectShape::Cuboid {
            half: self.size * 0.5,
        }
    }
}

impl ShapeKind for Triangle {
    fn object_shape(&self, _: Option<&MeshId>) -> ObjectShape {
        ObjectShape::Triangle {
            corners: [self.a, self.b, self.c],
        }
    }
}

impl ShapeKind for Mesh {
    fn object_shape(&self, mesh: Option<&MeshId>) -> ObjectShape {
        ObjectShape::Mesh {
            mesh: mesh.map_or(0, |m| m.0),
        }
    }
}

/// The components a shape entity of kind `K` is flattened from.
type ShapeQuery<'a, K> = (
    &'a EntityIndex,
    &'a K,
    Option<&'a Transform>,
    Option<&'a SharedMaterial>,
    Option<&'a MeshId>,
);

/// What flattening a shape entity reads besides its components.
struct ObjectInputs<'a> {
    /// The flat materials, the default one last.
    materials: &'a [Material],
    /// The index in `materials` of each entity's own `Material`.
    material_slots: &'a EntitySlots,
    meshes: &'a [Arc<MeshAccel>],
}

/// Every entity with a `K` shape, as (file position, entity, object placed in the world).
fn flatten_kind<K: ShapeKind>(
    world: &hecs::World,
    inputs: &ObjectInputs,
) -> Vec<(u32, hecs::Entity, Object)> {
    world
        .query::<(hecs::Entity, ShapeQuery<K>)>()
        .iter()
        .map(|(entity, parts)| (parts.0.0, entity, flatten_object(entity, parts, inputs)))
        .collect()
}

/// The shape entity `entity` of kind `K` as an object placed in the world, if it is one.
fn flatten_one<K: ShapeKind>(
    world: &hecs::World,
    entity: hecs::Entity,
    inputs: &ObjectInputs,
) -> Option<Object> {
    let mut query = world.query_one::<ShapeQuery<K>>(entity);
    let parts = query.get().ok()?;
    Some(flatten_object(entity, parts, inputs))
}

/// One shape entity as an object placed in the world.
fn flatten_object<K: ShapeKind>(
    entity: hecs::Entity,
    (index, shape, transform, shared, mesh): ShapeQuery<K>,
    inputs: &ObjectInputs,
) -> Object {
    let to_world = transform.map_or(Affine3A::IDENTITY, Transform::matrix);
    let shape = shape.object_shape(mesh);
    // Its own material, else the one it shares, else the mesh's own (per triangle) or the
    // default.
    let slots = inputs.material_slots;
    let material = match (
        slots
            .get(entity)
            .or_else(|| shared.and_then(|s| slots.get(s.0))),
        &shape,
    ) {
        (Some(m), _) => m,
        (None, ObjectShape::Mesh { .. }) => u32::MAX,
        (None, _) => (inputs.materials.len() - 1) as u32,
    };
    let mut object = Object {
        shape,
        to_world,
        to_object: to_world.inverse(),
        normal_to_world: to_world.matrix3.inverse().transpose(),
        material,
        id: index.0,
        identity: to_world == Affine3A::IDENTITY,
        opaque: true,
        cuts_out: false,
    };
    object.opaque = is_opaque(&object, inputs.materials, inputs.meshes);
    object
}

/// Whether an object's hits go through the cut-out filter: its material has a map that can cut
/// it out, and the shape has texture coordinates (a mesh without `vt` has none).
fn cuts_out(
    object: &Object,
    materials: &[Material],
    meshes: &[Arc<MeshAccel>],
    textures: &texture::FlatTextures,
) -> bool {
    match (object.material, &object.shape) {
        (u32::MAX, ObjectShape::Mesh { mesh }) => meshes[*mesh as usize].cuts_out,
        (m, ObjectShape::Mesh { mesh }) => {
            meshes[*mesh as usize].uvs.is_some() && textures.may_cut_out(&materials[m as usize])
        }
        (m, ObjectShape::Triangle { .. }) => textures.may_cut_out(&materials[m as usize]),
        _ => false,
    }
}

/// Whether an object blocks shadow rays: its material is opaque (a mesh without an override:
/// every material of the mesh is).
fn is_opaque(object: &Object, materials: &[Material], meshes: &[Arc<MeshAccel>]) -> bool {
    match (object.material, &object.shape) {
        (u32::MAX, ObjectShape::Mesh { mesh }) => meshes[*mesh as usize].opaque,
        (m, _) => materials[m as usize].transparency == Vec3::ZERO,
    }
}

/// A [`FlatScene`] kept up to date across the frames of an animation: each
/// [`update`](IncrementalExtract::update) re-extracts only the objects whose `Transform`
/// changed and the materials whose `Material` changed (hecs change detection), and refits the
/// top-level BVH over the moved objects' new boxes, instead of flattening the whole world and
/// rebuilding the tree.
///
/// The objects, lights, camera and materials are exactly those [`FlatScene::extract`] gives.
/// The top-level tree is not: a refit tree keeps the leaves of the tree it was built as under
/// its inner nodes, and visits them in another order. The closest hit does not depend on that
/// order, except when two objects are hit at exactly the same distance (coincident surfaces),
/// where the first visited wins in both; `tests/animation.rs` renders sequences both ways and
/// compares every byte. The tree's quality degrades when objects travel far from where it was
/// built, so it is rebuilt when its root has grown past [`IncrementalExtract::REBUILD_GROWTH`]
/// times its built surface area.
pub struct IncrementalExtract {
    flat: FlatScene,
    /// The entity of each object of `flat.objects`, and the object of each entity.
    entities: Vec<hecs::Entity>,
    slots: HashMap<hecs::Entity, usize>,
    /// The index in `flat.materials` of each entity's own `Material`.
    material_slots: EntitySlots,
    /// World boxes of the bounded objects, as the top-level BVH was last fitted to.
    boxes: Vec<Aabb>,
    transforms: hecs::ChangeTracker<Transform>,
    materials: hecs::ChangeTracker<Material>,
    /// The surface area of the tree's root when it was built.
    built_area: f32,
}

/// What one [`IncrementalExtract::update`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UpdateStats {
    /// Objects re-extracted because their Transform changed.
    pub moved: usize,
    /// Materials copied again because their `Material` changed.
    pub materials: usize,
    /// Whether the top-level BVH was refitted.
    pub refitted: bool,
    /// Whether it was rebuilt (the world's structure changed, or refitting had degraded it).
    pub rebuilt: bool,
}

impl IncrementalExtract {
    /// How much the top-level tree's root may grow in surface area, relative to the tree as
    /// built, before a refit becomes a rebuild.
    pub const REBUILD_GROWTH: f32 = 2.0;

    /// Flattens the world as it is now, and starts watching its Transforms and Materials.
    pub fn new(scene: &mut Scene, meshes: &[Arc<MeshAccel>], settings: Settings) -> Self {
        let extracted = extract_with_entities(scene, meshes, settings);
        let mut transforms = hecs::ChangeTracker::new();
        let mut materials = hecs::ChangeTracker::new();
        // The first look sees every component as added: that is the state just flattened.
        drop(transforms.track(&mut scene.world));
        drop(materials.track(&mut scene.world));
        let mut extract = IncrementalExtract {
            flat: extracted.flat,
            entities: Vec::new(),
            slots: HashMap::new(),
            material_slots: EntitySlots::default(),
            boxes: Vec::new(),
            transforms,
            materials,
            built_area: 0.0,
        };
        extract.index(extracted.entities, extracted.material_slots);
        extract
    }

    /// After a full extraction: the entity lookups, the boxes and the tree's built size.
    fn index(&mut self, entities: Vec<hecs::Entity>, material_slots: EntitySlots) {
        self.slots = entities.iter().enumerate().map(|(i, &e)| (e, i)).collect();
        self.entities = entities;
        self.material_slots = material_slots;
        let meshes = &self.flat.meshes;
        self.boxes = self.flat.objects[..self.flat.first_plane]
            .iter()
            .map(|o| world_bounds(o, meshes))
            .collect();
        self.built_area = surface_area(&self.flat.tlas.bounds());
    }

    /// The scene as last extracted.
    pub fn flat(&self) -> &FlatScene {
        &self.flat
    }

    /// Brings the flat scene up to date with the world (after the animation system ran); see
    /// [`flat`](Self::flat).
    pub fn update(&mut self, scene: &mut Scene) -> UpdateStats {
        let mut stats = UpdateStats::default();

        // Find the entities whose Transform or Material changed; one added or removed changes
        // the world's structure (and the material layout), which a full extraction handles.
        let mut changes = self.transforms.track(&mut scene.world);
        let mut structural = changes.added().len() > 0;
        let moved: Vec<hecs::Entity> = changes.changed().map(|(e, _, _)| e).collect();
        structural |= changes.removed().len() > 0;
        drop(changes);
        let mut changes = self.materials.track(&mut scene.world);
        structural |= changes.added().len() > 0;
        let edited: Vec<(hecs::Entity, Material)> =
            changes.changed().map(|(e, _, m)| (e, *m)).collect();
        structural |= changes.removed().len() > 0;
        drop(changes);
        if structural {
            let meshes = self.flat.meshes.clone();
            let extracted = extract_with_entities(scene, &meshes, self.flat.settings);
            self.flat = extracted.flat;
            self.index(extracted.entities, extracted.material_slots);
            stats.rebuilt = true;
            return stats;
        }

        // Copy the materials that changed; the objects that use one may have changed opacity
        // (or cut-out maps).
        let flat = &mut self.flat;
        let mut changed_slots = Vec::with_capacity(edited.len());
        for (entity, material) in edited {
            if let Some(slot) = self.material_slots.get(entity) {
                flat.materials[slot as usize] = material;
                changed_slots.push(slot);
            }
        }
        stats.materials = changed_slots.len();
        if !changed_slots.is_empty() {
            for object in &mut flat.objects {
                if changed_slots.contains(&object.material) {
                    object.opaque = is_opaque(object, &flat.materials, &flat.meshes);
                    object.cuts_out =
                        cuts_out(object, &flat.materials, &flat.meshes, &flat.textures);
                }
            }
        }

        // Re-extract the objects that moved, and their world boxes.
        let inputs = ObjectInputs {
            materials: &flat.materials,
            material_slots: &self.material_slots,
            meshes: &flat.meshes,
        };
        for entity in moved {
            let Some(&slot) = self.slots.get(&entity) else {
                continue; // a light or the camera: extracted below
            };
            // The kind cannot change between frames: query the one the object was made from.
            let world = &scene.world;
            let refreshed = match flat.objects[slot].shape {
                ObjectShape::Sphere { .. } => flatten_one::<Sphere>(world, entity, &inputs),
                ObjectShape::Plane { .. } => flatten_one::<Plane>(world, entity, &inputs),
                ObjectShape::Cuboid { .. } => flatten_one::<Cuboid>(world, entity, &inputs),
                ObjectShape::Triangle { .. } => flatten_one::<Triangle>(world, entity, &inputs),
                ObjectShape::Mesh { .. } => flatten_one::<Mesh>(world, entity, &inputs),
            };
            let Some(mut object) = refreshed else {
                continue;
            };
            object.cuts_out = cuts_out(&object, &flat.materials, &flat.meshes, &flat.textures);
            flat.objects[slot] = object;
            if slot < flat.first_plane {
                self.boxes[slot] = world_bounds(&flat.objects[slot], &flat.meshes);
                stats.refitted = true;
            }
            stats.moved += 1;
        }

        // Refit the top-level BVH over the new boxes, or rebuild it if refitting has let it
        // grow too loose.
        if stats.refitted {
            flat.tlas.refit(&self.boxes);
            if surface_area(&flat.tlas.bounds()) > Self::REBUILD_GROWTH * self.built_area {
                flat.tlas = Bvh::build(&self.boxes);
                self.built_area = surface_area(&flat.tlas.bounds());
                stats.rebuilt = true;
            }
        }

        // The camera and the lights are a handful of entities: extract them again.
        flat.camera = extract_camera(scene, &flat.settings);
        flat.lights = extract_lights(&scene.world);
        stats
    }
}

/// Surface area of a box (0 for an empty one).
fn surface_area(b: &Aabb) -> f32 {
    let d = (b.max - b.min).max(Vec3::ZERO);
    2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
}

/// World-space bounds of a bounded object.
pub fn world_bounds(o: &Object, meshes: &[Arc<MeshAccel>]) -> Aabb {
    let local = match o.shape {
        ObjectShape::Sphere { radius } => Aabb {
            min: Vec3::splat(-radius),
            max: Vec3::splat(radius),
        },
        ObjectShape::Cuboid { half } => Aabb {
            min: -half,
            max: half,
        },
        ObjectShape::Triangle { corners } => {
            let mut b = Aabb::empty();
            corners.iter().for_each(|&c| b.grow(c));
            b
        }
        ObjectShape::Mesh { mesh } => meshes[mesh as usize].bvh.bounds(),
        ObjectShape::Plane { .. } => Aabb {
            min: Vec3::NEG_INFINITY,
            max: Vec3::INFINITY,
        },
    };
    if !(local.min.cmple(local.max).all()) {
        return local; // empty (e.g. an empty mesh)
    }
    // Transform the 8 corners.
    let mut out = Aabb::empty();
    for i in 0..8 {
        let corner = Vec3::new(
            if i & 1 == 0 { local.min.x } else { local.max.x },
            if i & 2 == 0 { local.min.y } else { local.max.y },
            if i & 4 == 0 { local.min.z } else { local.max.z },
        );
        out.grow(o.to_world.transform_point3(corner));
    }
    out
}

/// The scene's camera in world space: its eye, target and up moved by the entity's Transform.
/// (A loaded scene always has exactly one camera; the defaults are never used for one.)
pub fn world_camera(scene: &Scene) -> Camera {
    let mut camera = Camera {
        eye: Vec3::new(0.0, 0.0, 5.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov: 45.0,
    };
    for (c, t) in scene.world.query::<(&Camera, Option<&Transform>)>().iter() {
        camera = *c;
        if let Some(t) = t {
            let m = t.matrix();
            camera.eye = m.transform_point3(c.eye);
            camera.target = m.transform_point3(c.target);
            camera.up = m.transform_vector3(c.up);
        }
    }
    camera
}

fn extract_camera(scene: &Scene, settings: &Settings) -> PinholeCamera {
    let camera = world_camera(scene);
    PinholeCamera::new(
        camera.eye.as_dvec3(),
        camera.target.as_dvec3(),
        camera.up.as_dvec3(),
        f64::from(camera.fov),
        settings.width,
        settings.height,
    )
}

/// The lights, one array per kind, each light's slot its rank in file order.
fn extract_lights(world: &hecs::World) -> Lights {
    // Number the lights of every kind in file order: that order gives each its slot and name.
    fn names_of<K: hecs::Component>(world: &hecs::World) -> Vec<(u32, Option<String>)> {
        let mut query = world.query::<(&EntityIndex, Option<&Name>)>().with::<&K>();
        let found = query.iter();
        found.map(|(i, n)| (i.0, n.map(|n| n.0.clone()))).collect()
    }
    let mut named = names_of::<PointLight>(world);
    named.extend(names_of::<DirectionalLight>(world));
    named.extend(names_of::<SpotLight>(world));
    named.sort_by_key(|n| n.0);
    let slot_of = |index: &EntityIndex| named.partition_point(|n| n.0 < index.0) as u32;
    let place = |t: Option<&Transform>| t.map_or(Affine3A::IDENTITY, Transform::matrix);

    // Flatten each kind into its own array, in slot order.
    let mut lights = Lights::default();
    for (index, p, t) in world
        .query::<(&EntityIndex, &PointLight, Option<&Transform>)>()
        .iter()
    {
        lights.point.push(lights::PointLight {
            position: place(t).transform_point3(p.position),
            colors: p.colors(),
            attenuation: p.attenuation,
            slot: slot_of(index),
        });
    }
    for (index, d, t) in world
        .query::<(&EntityIndex, &DirectionalLight, Option<&Transform>)>()
        .iter()
    {
        lights.directional.push(lights::DirectionalLight {
            to_light: -place(t).transform_vector3(d.direction).normalize(),
            colors: d.colors(),
            slot: slot_of(index),
        });
    }
    for (index, s, t) in world
        .query::<(&EntityIndex, &SpotLight, Option<&Transform>)>()
        .iter()
    {
        let m = place(t);
        lights.spot.push(lights::SpotLight {
            position: m.transform_point3(s.position),
            axis: m.transform_vector3(s.axis).normalize(),
            cos_half_angle: s.half_angle.to_radians().cos(),
            cos_full: if s.edge > 0.0 {
                (s.half_angle - s.edge.min(s.half_angle)).to_radians().cos()
            } else {
                s.half_angle.to_radians().cos()
            },
            exponent: s.exponent,
            colors: s.colors(),
            attenuation: s.attenuation,
            slot: slot_of(index),
        });
    }
    lights.point.sort_by_key(|l| l.slot);
    lights.directional.sort_by_key(|l| l.slot);
    lights.spot.sort_by_key(|l| l.slot);
    lights.names = named
        .into_iter()
        .enumerate()
        .map(|(slot, (_, name))| name.unwrap_or_else(|| format!("light{slot}")))
        .collect();
    lights
}
