//! Stage 5: hits → shading terms.
//!
//! Every sample's colour is kept split into *term slots*: background, emission, global ambient,
//! then for each light its ambient, diffuse and specular. A slot includes whatever reaches the
//! eye through reflections and refractions (ray-tracing mode), so the slots add up to the image
//! and each light's three slots carry its whole contribution, which is what makes exact
//! relighting possible.

pub mod lighting;

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::{Duration, Instant};

use glam::Vec3;

use crate::accel::{Ray, RayPacket};
use crate::flat::{FlatScene, ObjectShape};
use crate::scene::{Material, Mode};
use crate::slots::{BACKGROUND, EMISSION, GLOBAL_AMBIENT, LightTerm, light_slot};
use crate::trace::{self, SceneHit};
use lighting::SurfacePoint;

/// A sample's auxiliary values at the first hit (AOVs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstHit {
    /// Distance from the eye to the first hit (`+∞` on a miss).
    pub depth: f32,
    /// World-space shading normal facing the viewer (zero on a miss).
    pub normal: Vec3,
    /// `k_d` of the first hit (zero on a miss).
    pub albedo: Vec3,
    /// The entity index of the first hit (`u32::MAX` on a miss).
    pub object: u32,
}

impl Default for FirstHit {
    fn default() -> Self {
        FirstHit {
            depth: f32::INFINITY,
            normal: Vec3::ZERO,
            albedo: Vec3::ZERO,
            object: u32::MAX,
        }
    }
}

/// Where a sample's light came from, besides its term split: the share that reached the eye
/// through the first reflection, and through the first refraction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathSplit {
    /// Arrived via a mirror reflection at the first hit.
    pub reflected: Vec3,
    /// Arrived via a refraction at the first hit.
    pub refracted: Vec3,
}

/// Shading statistics of one tile or frame (for `--stats`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RayCounts {
    /// Camera rays.
    pub primary: u64,
    /// Shadow rays.
    pub shadow: u64,
    /// Reflected and refracted rays.
    pub secondary: u64,
    /// Of the `secondary` rays, those traced in packets.
    pub secondary_in_packets: u64,
    /// Time in shadow-ray (any-hit) queries, summed over threads; zero unless
    /// [`set_detailed_timing`] is on.
    pub shadow_time: Duration,
    /// Time in secondary-ray closest-hit queries (not the shading of what they hit), summed
    /// over threads; zero unless [`set_detailed_timing`] is on.
    pub secondary_time: Duration,
}

impl RayCounts {
    /// Adds another count.
    pub fn add(&mut self, o: &RayCounts) {
        self.primary += o.primary;
        self.shadow += o.shadow;
        self.secondary += o.secondary;
        self.secondary_in_packets += o.secondary_in_packets;
        self.shadow_time += o.shadow_time;
        self.secondary_time += o.secondary_time;
    }
}

/// Whether shadow and secondary queries are timed one by one (for `--stats`).
static DETAILED_TIMING: AtomicBool = AtomicBool::new(false);

/// Turns per-query timing of shadow and secondary rays on or off (process-wide; off by
/// default, because reading the clock around every query costs a few percent).
pub fn set_detailed_timing(on: bool) {
    DETAILED_TIMING.store(on, Ordering::Relaxed);
}

/// Whether per-query timing is on (see [`set_detailed_timing`]).
#[inline]
pub fn detailed_timing() -> bool {
    DETAILED_TIMING.load(Ordering::Relaxed)
}

/// Runs `f`, adding its wall time to `total` when detailed timing is on.
#[inline]
fn timed<T>(total: &mut Duration, f: impl FnOnce() -> T) -> T {
    if DETAILED_TIMING.load(Ordering::Relaxed) {
        let start = Instant::now();
        let result = f();
        *total += start.elapsed();
        result
    } else {
        f()
    }
}

/// Everything a shaded point needs: geometry and material.
#[derive(Debug, Clone, Copy)]
pub struct Surface {
    /// Position, normal (facing the ray), view vector.
    pub point: SurfacePoint,
    /// Geometric normal facing the ray (for ray offsets).
    pub geometric_normal: Vec3,
    /// Whether the ray arrived on the front (outward) side of the surface, i.e. it is entering
    /// a closed object rather than leaving it (selects `η = 1/ior` or `ior` for Snell's law).
    pub entering: bool,
    /// The material.
    pub material: Material,
    /// Conservative absolute error bound of `point.position`, per axis.
    pub error: Vec3,
}

/// Reconstructs the surface at a hit from the flat scene.
pub fn surface_at(scene: &FlatScene, ray: &Ray, hit: &SceneHit) -> Surface {
    let object = &scene.objects[hit.object as usize];
    let position = ray.origin + hit.t * ray.dir;
    let local = if object.identity {
        position
    } else {
        object.to_object.transform_point3(position)
    };
    let mut material_index = object.material;
    let (geometric, shading) = match object.shape {
        ObjectShape::Sphere { .. } => (local, local),
        ObjectShape::Plane { normal, .. } => (normal, normal),
        ObjectShape::Cuboid { half } => {
            let n = trace::shapes::cuboid_normal(local, half);
            (n, n)
        }
        ObjectShape::Triangle { corners } => {
            let n = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
            (n, n)
        }
        ObjectShape::Mesh { mesh } => {
            let m = &scene.meshes[mesh as usize];
            let tri = m.triangles[hit.prim as usize];
            let face = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
            if material_index == u32::MAX {
                material_index = m.triangle_materials[hit.prim as usize];
            }
            let smooth = m.normals.as_ref().map_or(face, |normals| {
                let n = normals[hit.prim as usize];
                let s = (1.0 - hit.u - hit.v) * n[0] + hit.u * n[1] + hit.v * n[2];
                if s.length_squared() > 0.0 { s } else { face }
            });
            (face, smooth)
        }
    };
    if material_index == u32::MAX {
        material_index = (scene.materials.len() - 1) as u32;
    }
    let to_world = |n: Vec3| {
        let n = if object.identity {
            n
        } else {
            object.normal_to_world * n
        };
        n.normalize_or_zero()
    };
    let mut geometric_normal = to_world(geometric);
    let mut normal = to_world(shading);
    let to_viewer = (-ray.dir).normalize_or_zero();
    // Two-sided surfaces: face the normals toward the incoming ray.
    let entering = geometric_normal.dot(to_viewer) >= 0.0;
    if !entering {
        geometric_normal = -geometric_normal;
    }
    if normal.dot(geometric_normal) < 0.0 {
        normal = -normal;
    }
    // The hit point's rounding error: a few ulps of its magnitude and of the distance travelled
    // (pbrt-v4 §6.8 bounds intersection error the same way, as γ_n·|p|). Offsetting secondary
    // rays by this along the normal avoids self-intersection without a scene-scale epsilon.
    let error =
        (position.abs() + (hit.t * ray.dir).abs() + ray.origin.abs()) * (32.0 * f32::EPSILON);
    Surface {
        point: SurfacePoint {
            position,
            normal,
            to_viewer,
        },
        geometric_normal,
        entering,
        material: textured(
            scene,
            object,
            hit,
            local,
            material_index,
            ray,
            geometric_normal.dot(to_viewer),
        ),
        error,
    }
}

/// The hit's material, with its texture maps (if any) looked up at the hit, filtered for the
/// footprint of the ray there (see `flat::texture`): a ray cone with the pixel spread angle per
/// sample, as wide as that angle times the distance from the eye to the ray's origin plus along
/// the ray (so it keeps widening after a mirror or through glass), spread over the surface by
/// `cos`, the cosine between the surface normal and the ray. Its width is the square root of
/// its area there (the mean of the footprint ellipse's axes); for a camera ray the solid angle
/// of its pixel is `γ² (d·forward)³`, so a wall facing the camera gets exactly one pixel's width.
#[allow(
    clippy::too_many_arguments,
    reason = "the pieces of the hit that surface_at has already computed"
)]
#[inline]
fn textured(
    scene: &FlatScene,
    object: &crate::flat::Object,
    hit: &SceneHit,
    local: Vec3,
    material_index: u32,
    ray: &Ray,
    cos: f32,
) -> Material {
    let material = &scene.materials[material_index as usize];
    if scene.textures.is_empty() {
        return *material;
    }
    let uv = crate::flat::texture::surface_uv(scene, object, hit.prim, hit.u, hit.v, local);
    let camera = &scene.camera;
    let spread = (2.0 * camera.tan_half_fov / f64::from(camera.height)) as f32
        / (scene.settings.samples.max(1) as f32).sqrt();
    let eye = camera.origin();
    let length = ray.dir.length();
    let (travelled, off_axis) = if ray.origin == eye {
        let along = ray.dir.dot(camera.forward.as_vec3()) / length;
        (hit.t * length, along * along * along)
    } else {
        ((ray.origin - eye).length() + hit.t * length, 1.0)
    };
    let width = spread * travelled * (off_axis / cos.abs().max(1e-8)).sqrt();
    let footprint = crate::flat::texture::footprint(scene, object, hit.prim, local, width);
    scene.textures.apply_footprint(material, uv, footprint)
}

/// A point moved off the surface by its error bound, to the side of `direction`.
#[inline]
pub fn offset_origin(surface: &Surface, direction: Vec3) -> Vec3 {
    let n = surface.geometric_normal;
    let distance = surface.error.dot(n.abs()) * 2.0 + f32::MIN_POSITIVE;
    let offset = n * distance;
    if direction.dot(n) >= 0.0 {
        surface.point.position + offset
    } else {
        surface.point.position - offset
    }
}

/// Adds `weight · value` to a slot, and to the path split bucket of the current path.
struct Accumulator<'a> {
    slots: &'a mut [Vec3],
    split: &'a mut PathSplit,
    counts: &'a mut RayCounts,
}

/// Which first-bounce branch a contribution belongs to.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Branch {
    Direct,
    Reflected,
    Refracted,
}

impl Accumulator<'_> {
    #[inline]
    fn add(&mut self, slot: usize, branch: Branch, value: Vec3) {
        self.slots[slot] += value;
        match branch {
            Branch::Direct => {}
            Branch::Reflected => self.split.reflected += value,
            Branch::Refracted => self.split.refracted += value,
        }
    }
}

/// The AOVs of a camera sample's first hit.
fn first_hit(scene: &FlatScene, ray: &Ray, hit: &SceneHit, surface: &Surface) -> FirstHit {
    FirstHit {
        depth: hit.t * ray.dir.length(),
        normal: surface.point.normal,
        albedo: surface.material.diffuse,
        object: scene.objects[hit.object as usize].id,
    }
}

/// Shades one camera sample whose first hit (if any) is already known, adding its terms to
/// `slots` (length [`slot_count`](crate::slots::slot_count)) and returning its AOVs.
pub fn shade_sample(
    scene: &FlatScene,
    ray: &Ray,
    hit: Option<SceneHit>,
    slots: &mut [Vec3],
    split: &mut PathSplit,
    counts: &mut RayCounts,
) -> FirstHit {
    let mut acc = Accumulator {
        slots,
        split,
        counts,
    };
    let Some(hit) = hit else {
        acc.add(BACKGROUND, Branch::Direct, scene.settings.background);
        return FirstHit::default();
    };
    let surface = surface_at(scene, ray, &hit);
    let first = first_hit(scene, ray, &hit, &surface);
    shade_surface(scene, &surface, Vec3::ONE, 0, Branch::Direct, &mut acc);
    first
}

/// The camera hits of one packet, prepared for shading: each lane's surface and every light's
/// terms there, with visibility applied. The shadow rays toward each point and spot light are
/// traced as one packet from the light (a shared origin); per lane, the answers are the same
/// as one ray at a time, so the image does not depend on packets. Reused from packet to packet.
#[derive(Default)]
pub struct PacketShading {
    rays: [Option<(Ray, SceneHit)>; 8],
    surfaces: [Option<Surface>; 8],
    /// The lanes' points and per-hit coefficients (`k_a`, `k_d`, `k_s`, shininess), in SoA
    /// form for the 8-wide light loop; filled from each hit's `Surface::material`.
    pub points: lighting::SurfacePoints8,
    /// Lane-major: the terms of light `i` (point, then directional, then spot lights) in lane
    /// `l` are at `l * lights + i`.
    terms: Vec<lighting::LightTerms>,
    lights: usize,
}

/// Prepares the shading of a packet's camera hits (lanes in `active`); `packets` traces the
/// shadow rays of point and spot lights as packets (false: one ray at a time, same answers).
#[allow(
    clippy::needless_range_loop,
    reason = "a lane indexes several per-lane arrays at once"
)]
pub fn prepare_packet(
    scene: &FlatScene,
    rays: &[Ray; 8],
    hits: &[Option<SceneHit>; 8],
    active: u8,
    packets: bool,
    prep: &mut PacketShading,
    counts: &mut RayCounts,
) {
    let lights = &scene.lights;
    let n = lights.point.len() + lights.directional.len() + lights.spot.len();
    let model = scene.settings.specular;
    let tracing = scene.settings.mode == Mode::Trace;
    prep.lights = n;
    prep.terms.clear();
    prep.terms.resize(8 * n, lighting::LightTerms::default());
    let shadow = ShadowCounter::default();
    // Reconstruct each lane's surface, and gather the points and coefficients in SoA form.
    let mut lit = 0u8;
    for l in 0..8 {
        prep.surfaces[l] = None;
        prep.rays[l] = None;
        let Some(hit) = hits[l].filter(|_| active & (1 << l) != 0) else {
            continue;
        };
        prep.rays[l] = Some((rays[l], hit));
        let surface = surface_at(scene, &rays[l], &hit);
        prep.points.set(l, &surface.point, &surface.material);
        prep.surfaces[l] = Some(surface);
        lit |= 1 << l;
    }
    // Every light's unshadowed terms at the 8 points at once (the same operations as the
    // single-point functions, so the same bits); directional shadow rays one by one.
    let store = |i: usize, terms: &lighting::LightTerms8, prep: &mut PacketShading| {
        for l in 0..8 {
            if lit & (1 << l) != 0 {
                prep.terms[l * n + i] = terms.lane(l);
            }
        }
    };
    let mut i = 0;
    for light in &lights.point {
        let terms = lighting::point8(light, &prep.points, model);
        store(i, &terms, prep);
        i += 1;
    }
    for light in &lights.directional {
        let terms = lighting::directional8(light, &prep.points, model);
        store(i, &terms, prep);
        if tracing {
            for l in 0..8 {
                let t = &mut prep.terms[l * n + i];
                if lit & (1 << l) != 0
                    && t.needs_visibility()
                    && let Some(surface) = &prep.surfaces[l]
                    && !visible_direction(scene, surface, light.to_light, &shadow)
                {
                    t.diffuse = Vec3::ZERO;
                    t.specular = Vec3::ZERO;
                }
            }
        }
        i += 1;
    }
    for light in &lights.spot {
        let terms = lighting::spot8(light, &prep.points, model);
        store(i, &terms, prep);
        i += 1;
    }
    if tracing {
        // Point and spot lights: one shadow packet per light, from the light.
        let positions = lights.point.iter().map(|l| l.position).enumerate().chain(
            lights
                .spot
                .iter()
                .map(|l| l.position)
                .enumerate()
                .map(|(k, p)| (lights.point.len() + lights.directional.len() + k, p)),
        );
        for (i, position) in positions {
            let mut rays = [Ray {
                origin: position,
                dir: Vec3::Z,
                t_min: SHADOW_T_MIN,
                t_max: 1.0,
            }; 8];
            let mut want = 0u8;
            for l in 0..8 {
                if let Some(surface) = &prep.surfaces[l]
                    && prep.terms[l * n + i].needs_visibility()
                {
                    rays[l] = shadow_ray_from(surface, position);
                    want |= 1 << l;
                }
            }
            if want == 0 {
                continue;
            }
            let blocked = if packets {
                shadow
                    .rays
                    .set(shadow.rays.get() + u64::from(want.count_ones()));
                let mut time = shadow.time.get();
                let blocked = timed(&mut time, || {
                    let mut packet = RayPacket {
                        origin: [[position.x; 8], [position.y; 8], [position.z; 8]],
                        dir: [[0.0; 8]; 3],
                        t_min: [SHADOW_T_MIN; 8],
                        t_max: [1.0; 8],
                        active: want,
                    };
                    for (l, ray) in rays.iter().enumerate() {
                        trace::set_lane(&mut packet, l, ray);
                    }
                    trace::occluded_packet(scene, &packet)
                });
                shadow.time.set(time);
                blocked
            } else {
                let mut blocked = 0u8;
                for (l, ray) in rays.iter().enumerate() {
                    if want & (1 << l) != 0 && shadow.query(scene, ray) {
                        blocked |= 1 << l;
                    }
                }
                blocked
            };
            for l in 0..8 {
                if blocked & (1 << l) != 0 {
                    let t = &mut prep.terms[l * n + i];
                    t.diffuse = Vec3::ZERO;
                    t.specular = Vec3::ZERO;
                }
            }
        }
    }
    counts.shadow += shadow.rays.get();
    counts.shadow_time += shadow.time.get();
}

/// Shades lane `lane` of a prepared packet (a miss if the lane had no hit) like
/// [`shade_sample`] (the same terms, in the same order), adding its terms to `slots` and
/// returning its AOVs. Its reflected and refracted rays are traced one at a time.
pub fn shade_prepared(
    scene: &FlatScene,
    prep: &PacketShading,
    lane: usize,
    slots: &mut [Vec3],
    split: &mut PathSplit,
    counts: &mut RayCounts,
) -> FirstHit {
    let mut acc = Accumulator {
        slots,
        split,
        counts,
    };
    let first = add_prepared(scene, prep, lane, Vec3::ONE, Branch::Direct, &mut acc);
    if let Some(surface) = prep.surfaces[lane].as_ref() {
        follow_secondary(scene, surface, Vec3::ONE, 0, Branch::Direct, &mut acc);
    }
    first
}

/// Adds the local terms of lane `lane` of a prepared packet, weighted (the background on a
/// miss), and returns the lane's AOVs (the defaults on a miss).
fn add_prepared(
    scene: &FlatScene,
    prep: &PacketShading,
    lane: usize,
    weight: Vec3,
    branch: Branch,
    acc: &mut Accumulator,
) -> FirstHit {
    let (Some((ray, hit)), Some(surface)) = (prep.rays[lane], prep.surfaces[lane].as_ref()) else {
        acc.add(BACKGROUND, branch, weight * scene.settings.background);
        return FirstHit::default();
    };
    let first = first_hit(scene, &ray, &hit, surface);
    add_surface_terms(scene, &surface.material, branch, weight, acc);
    let n = prep.lights;
    let terms = &prep.terms[lane * n..(lane + 1) * n];
    let lights = &scene.lights;
    let slots = (lights.point.iter().map(|l| l.slot))
        .chain(lights.directional.iter().map(|l| l.slot))
        .chain(lights.spot.iter().map(|l| l.slot));
    for (slot, t) in slots.zip(terms) {
        add_light(acc, slot, branch, weight, t);
    }
    first
}

/// The pixels the lanes of a packet shade: the tile's term slots (`slots` per pixel) and path
/// splits, and each lane's pixel in them.
pub struct PacketTargets<'a> {
    /// The tile's term slots, pixel-major.
    pub terms: &'a mut [Vec3],
    /// The tile's path splits.
    pub split: &'a mut [PathSplit],
    /// Slots per pixel.
    pub slots: usize,
    /// The pixel of each lane (meaningful for the active lanes).
    pub pixel: [usize; 8],
}

impl PacketTargets<'_> {
    /// The accumulator of lane `lane`'s pixel.
    #[inline]
    fn lane<'b>(&'b mut self, lane: usize, counts: &'b mut RayCounts) -> Accumulator<'b> {
        let p = self.pixel[lane];
        Accumulator {
            slots: &mut self.terms[p * self.slots..(p + 1) * self.slots],
            split: &mut self.split[p],
            counts,
        }
    }
}

/// Fewer lanes than this wanting a reflected (or a refracted) ray at the same bounce trace
/// those rays one at a time; at least this many trace them as one packet.
pub const SECONDARY_PACKET_LANES: u32 = 2;

/// The least number of lanes traced as a secondary packet (see [`SECONDARY_PACKET_LANES`]).
static SECONDARY_LANES: AtomicU32 = AtomicU32::new(SECONDARY_PACKET_LANES);

/// Sets the least number of lanes wanting a reflected (or refracted) ray for which they are
/// traced as one packet (process-wide, for benchmarks; default [`SECONDARY_PACKET_LANES`];
/// 9 or more: never). The image does not depend on it.
pub fn set_secondary_packet_lanes(lanes: u32) {
    SECONDARY_LANES.store(lanes, Ordering::Relaxed);
}

/// The packets of secondary rays below the camera hits, one prepared packet per bounce depth;
/// reused from packet to packet.
#[derive(Default)]
pub struct SecondaryPackets {
    levels: Vec<PacketShading>,
}

/// Shades the active lanes of a prepared camera packet into their pixels like
/// [`shade_prepared`] lane by lane (the same terms added to the same slots in the same order),
/// but traces the reflected and refracted rays as packets where at least
/// [`SECONDARY_PACKET_LANES`] lanes spawn one, shading their hits 8 at a time with shadow
/// packets, down to the scene's depth. Returns the lanes' AOVs.
pub fn shade_packet(
    scene: &FlatScene,
    prep: &PacketShading,
    active: u8,
    targets: &mut PacketTargets,
    deeper: &mut SecondaryPackets,
    counts: &mut RayCounts,
) -> [FirstHit; 8] {
    let mut first = [FirstHit::default(); 8];
    for (l, first) in first.iter_mut().enumerate() {
        if active & (1 << l) != 0 {
            let mut acc = targets.lane(l, counts);
            *first = add_prepared(scene, prep, l, Vec3::ONE, Branch::Direct, &mut acc);
        }
    }
    let levels = scene.settings.max_depth as usize;
    if scene.settings.mode == Mode::Trace && levels > 0 {
        if deeper.levels.len() < levels {
            deeper.levels.resize_with(levels, PacketShading::default);
        }
        let paths = [(Vec3::ONE, Branch::Direct); 8];
        follow_packet(
            scene,
            prep,
            &paths,
            0,
            targets,
            &mut deeper.levels[..levels],
            counts,
        );
    }
    first
}

/// One bounce of secondary rays for the lanes of a prepared packet at depth `depth`, each
/// lane's path weight and first-bounce branch in `paths`: for every lane the refracted ray's
/// whole subtree, then the reflected ray's, as [`follow_secondary`] does for one lane. `below`
/// holds one prepared packet per remaining bounce.
#[allow(
    clippy::too_many_arguments,
    reason = "the recursion carries the packet, its paths, the targets and the scratch"
)]
#[allow(
    clippy::needless_range_loop,
    reason = "a lane indexes several per-lane arrays at once"
)]
fn follow_packet(
    scene: &FlatScene,
    prep: &PacketShading,
    paths: &[(Vec3, Branch); 8],
    depth: u32,
    targets: &mut PacketTargets,
    below: &mut [PacketShading],
    counts: &mut RayCounts,
) {
    let Some((next, rest)) = below.split_first_mut() else {
        return;
    };
    // Compute each lane's refracted and reflected rays and their path weights.
    let mut refracted = [None::<WeightedRay>; 8];
    let mut reflected = [None::<WeightedRay>; 8];
    for l in 0..8 {
        if let Some(surface) = prep.surfaces[l].as_ref() {
            let (refract, reflect) = secondary_rays(surface, paths[l].0);
            refracted[l] = refract;
            reflected[l] = reflect;
        }
    }
    let child_branch = |l: usize, b: Branch| if depth == 0 { b } else { paths[l].1 };
    // Refraction first, then reflection, as in the single-ray recursion.
    for (spawned, branch) in [
        (&refracted, Branch::Refracted),
        (&reflected, Branch::Reflected),
    ] {
        let lanes = (0..8)
            .filter(|&l| spawned[l].is_some())
            .fold(0u8, |m, l| m | 1 << l);
        if lanes == 0 {
            continue;
        }
        if lanes.count_ones() < SECONDARY_LANES.load(Ordering::Relaxed) {
            // Too few to share a packet: one ray (and its whole subtree) at a time.
            for l in 0..8 {
                if let Some((ray, weight)) = spawned[l] {
                    let mut acc = targets.lane(l, counts);
                    radiance(
                        scene,
                        &ray,
                        weight,
                        depth + 1,
                        child_branch(l, branch),
                        &mut acc,
                    );
                }
            }
            continue;
        }
        // Trace the lanes' rays as one packet and prepare their hits' shading.
        let mut rays = [Ray {
            origin: Vec3::ZERO,
            dir: Vec3::Z,
            t_min: 0.0,
            t_max: f32::INFINITY,
        }; 8];
        let mut packet = RayPacket::default();
        let mut child_paths = [(Vec3::ZERO, Branch::Direct); 8];
        for l in 0..8 {
            if let Some((ray, weight)) = spawned[l] {
                rays[l] = ray;
                trace::set_lane(&mut packet, l, &ray);
                child_paths[l] = (weight, child_branch(l, branch));
            }
        }
        packet.active = lanes;
        counts.secondary += u64::from(lanes.count_ones());
        counts.secondary_in_packets += u64::from(lanes.count_ones());
        let mut hits = [None; 8];
        timed(&mut counts.secondary_time, || {
            trace::intersect_packet(scene, &packet, &mut hits)
        });
        prepare_packet(scene, &rays, &hits, lanes, true, next, counts);
        // Each lane's local terms at its hit (the background on a miss), then the next bounce.
        for l in 0..8 {
            if lanes & (1 << l) != 0 {
                let (weight, branch) = child_paths[l];
                let mut acc = targets.lane(l, counts);
                add_prepared(scene, next, l, weight, branch, &mut acc);
            }
        }
        if depth + 1 < scene.settings.max_depth {
            follow_packet(scene, next, &child_paths, depth + 1, targets, rest, counts);
        }
    }
}

/// Follows a secondary ray: shades what it hits (or the background) with `weight`.
fn radiance(
    scene: &FlatScene,
    ray: &Ray,
    weight: Vec3,
    depth: u32,
    branch: Branch,
    acc: &mut Accumulator,
) {
    acc.counts.secondary += 1;
    let found = timed(&mut acc.counts.secondary_time, || {
        trace::intersect(scene, ray)
    });
    match found {
        None => acc.add(BACKGROUND, branch, weight * scene.settings.background),
        Some(hit) => {
            let surface = surface_at(scene, ray, &hit);
            shade_surface(scene, &surface, weight, depth, branch, acc);
        }
    }
}

/// The local equation at a surface, then (ray-tracing mode) Whitted's reflection and refraction.
fn shade_surface(
    scene: &FlatScene,
    surface: &Surface,
    weight: Vec3,
    depth: u32,
    branch: Branch,
    acc: &mut Accumulator,
) {
    let m = &surface.material;
    let model = scene.settings.specular;
    let tracing = scene.settings.mode == Mode::Trace;
    add_surface_terms(scene, m, branch, weight, acc);

    // v_l: in ray-tracing mode a shadow ray toward each light, but only where the light adds
    // diffuse or specular at all (n·L > 0, inside a spot cone, k_d or k_s non-zero): elsewhere
    // the light's terms are its ambient part whatever the ray finds, so the result is the same
    // and the ray is saved. A shadowed light keeps only `f_att · s · k_a * I_la`.
    let p = &surface.point;
    let lights = &scene.lights;
    let emit = |slot: u32,
                mut terms: lighting::LightTerms,
                visible: &dyn Fn() -> bool,
                acc: &mut Accumulator| {
        if tracing && terms.needs_visibility() && !visible() {
            terms.diffuse = Vec3::ZERO;
            terms.specular = Vec3::ZERO;
        }
        add_light(acc, slot, branch, weight, &terms);
    };
    let shadow = ShadowCounter::default();
    for light in &lights.point {
        let terms = lighting::point(light, m, p, model, true);
        emit(
            light.slot,
            terms,
            &|| visible_point(scene, surface, light.position, &shadow),
            acc,
        );
    }
    for light in &lights.directional {
        let terms = lighting::directional(light, m, p, model, true);
        emit(
            light.slot,
            terms,
            &|| visible_direction(scene, surface, light.to_light, &shadow),
            acc,
        );
    }
    for light in &lights.spot {
        let terms = lighting::spot(light, m, p, model, true);
        emit(
            light.slot,
            terms,
            &|| visible_point(scene, surface, light.position, &shadow),
            acc,
        );
    }
    acc.counts.shadow += shadow.rays.get();
    acc.counts.shadow_time += shadow.time.get();
    follow_secondary(scene, surface, weight, depth, branch, acc);
}

/// Adds one light's three terms (weighted) to its slots.
#[inline]
fn add_light(
    acc: &mut Accumulator,
    slot: u32,
    branch: Branch,
    weight: Vec3,
    terms: &lighting::LightTerms,
) {
    let l = slot as usize;
    acc.add(
        light_slot(l, LightTerm::Ambient),
        branch,
        weight * terms.ambient,
    );
    acc.add(
        light_slot(l, LightTerm::Diffuse),
        branch,
        weight * terms.diffuse,
    );
    acc.add(
        light_slot(l, LightTerm::Specular),
        branch,
        weight * terms.specular,
    );
}

/// Emission and global ambient of a surface: the terms before the lights'.
#[inline]
fn add_surface_terms(
    scene: &FlatScene,
    m: &Material,
    branch: Branch,
    weight: Vec3,
    acc: &mut Accumulator,
) {
    acc.add(EMISSION, branch, weight * m.emission);
    acc.add(
        GLOBAL_AMBIENT,
        branch,
        weight * m.ambient * scene.global_ambient,
    );
}

/// Ray-tracing mode, below the depth limit: Whitted's reflection and refraction.
fn follow_secondary(
    scene: &FlatScene,
    surface: &Surface,
    weight: Vec3,
    depth: u32,
    branch: Branch,
    acc: &mut Accumulator,
) {
    if scene.settings.mode != Mode::Trace || depth >= scene.settings.max_depth {
        return;
    }
    // Whitted: C += k_r * C(reflected) + k_t * C(refracted).
    let first_branch = |b: Branch| if depth == 0 { b } else { branch };
    let (refracted, reflected) = secondary_rays(surface, weight);
    if let Some((ray, weight)) = refracted {
        radiance(
            scene,
            &ray,
            weight,
            depth + 1,
            first_branch(Branch::Refracted),
            acc,
        );
    }
    if let Some((ray, weight)) = reflected {
        radiance(
            scene,
            &ray,
            weight,
            depth + 1,
            first_branch(Branch::Reflected),
            acc,
        );
    }
}

/// A secondary ray and the weight of its path.
type WeightedRay = (Ray, Vec3);

/// The refracted and the reflected ray leaving a surface reached with path weight `weight`,
/// each with its own path weight (`weight · k_t`, `weight · k_r`; total internal reflection
/// moves `k_t` into the reflection); `None` where the material spawns no such ray.
#[inline]
fn secondary_rays(surface: &Surface, weight: Vec3) -> (Option<WeightedRay>, Option<WeightedRay>) {
    let m = &surface.material;
    let p = &surface.point;
    let incoming = -p.to_viewer;
    let n = p.normal;
    let reflect_dir = incoming - 2.0 * incoming.dot(n) * n;
    let mut reflect_weight = m.reflectivity;
    let mut refracted = None;
    if m.transparency != Vec3::ZERO {
        // Snell's law with η = ior inside, 1 outside; `entering` says which side we are on.
        let eta = if surface.entering { 1.0 / m.ior } else { m.ior };
        let cos_i = -incoming.dot(n);
        let sin2_t = eta * eta * (1.0 - cos_i * cos_i).max(0.0);
        if sin2_t > 1.0 {
            // Total internal reflection: the refracted share goes into the reflection.
            reflect_weight += m.transparency;
        } else {
            let cos_t = (1.0 - sin2_t).sqrt();
            let dir = (eta * incoming + (eta * cos_i - cos_t) * n).normalize_or_zero();
            let ray = Ray {
                origin: offset_origin(surface, dir),
                dir,
                t_min: 0.0,
                t_max: f32::INFINITY,
            };
            refracted = Some((ray, weight * m.transparency));
        }
    }
    let reflected = (reflect_weight != Vec3::ZERO).then(|| {
        let dir = reflect_dir.normalize_or_zero();
        let ray = Ray {
            origin: offset_origin(surface, dir),
            dir,
            t_min: 0.0,
            t_max: f32::INFINITY,
        };
        (ray, weight * reflect_weight)
    });
    (refracted, reflected)
}

/// Shadow-ray count and time of one shading point (interior mutability, so the visibility
/// closures can share it while the accumulator is borrowed).
#[derive(Default)]
struct ShadowCounter {
    rays: std::cell::Cell<u64>,
    time: std::cell::Cell<Duration>,
}

impl ShadowCounter {
    /// Counts and (when detailed timing is on) times one any-hit query.
    #[inline]
    fn query(&self, scene: &FlatScene, ray: &Ray) -> bool {
        self.rays.set(self.rays.get() + 1);
        let mut time = self.time.get();
        let blocked = timed(&mut time, || trace::occluded(scene, ray));
        self.time.set(time);
        blocked
    }
}

/// Shadow segments toward point and spot lights start at the light and end at the surface
/// point (moved off the surface toward the light), so the segments toward the 8 points of a
/// packet share their origin and traverse the scene together.
const SHADOW_T_MIN: f32 = 1e-4;

/// The shadow segment from a light at `position` to the surface: `t` in `(SHADOW_T_MIN, 1)`,
/// which leaves out the light's immediate surroundings and the surface itself.
#[inline]
fn shadow_ray_from(surface: &Surface, position: Vec3) -> Ray {
    let end = offset_origin(surface, position - surface.point.position);
    Ray {
        origin: position,
        dir: end - position,
        t_min: SHADOW_T_MIN,
        t_max: 1.0,
    }
}

/// Whether nothing opaque lies between the surface and a light at `position` (`v_l` of a
/// point or spot light).
fn visible_point(
    scene: &FlatScene,
    surface: &Surface,
    position: Vec3,
    shadow: &ShadowCounter,
) -> bool {
    !shadow.query(scene, &shadow_ray_from(surface, position))
}

/// Whether nothing opaque lies in the direction of a directional light (`v_l`: any hit).
fn visible_direction(
    scene: &FlatScene,
    surface: &Surface,
    to_light: Vec3,
    shadow: &ShadowCounter,
) -> bool {
    let ray = Ray {
        origin: offset_origin(surface, to_light),
        dir: to_light,
        t_min: 0.0,
        t_max: f32::INFINITY,
    };
    !shadow.query(scene, &ray)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A glass surface at the origin, normal `+y`, seen along `incoming`, from outside
    /// (`entering`) or from inside.
    fn glass(incoming: Vec3, entering: bool) -> Surface {
        Surface {
            point: SurfacePoint {
                position: Vec3::ZERO,
                normal: Vec3::Y,
                to_viewer: -incoming.normalize(),
            },
            geometric_normal: Vec3::Y,
            entering,
            material: Material {
                reflectivity: Vec3::splat(0.25),
                transparency: Vec3::splat(0.5),
                ior: 1.5,
                ..Material::default()
            },
            error: Vec3::ZERO,
        }
    }

    #[test]
    fn a_steep_ray_inside_glass_is_totally_reflected_with_both_weights() {
        // 60° from the normal, beyond the critical angle asin(1/1.5) ≈ 41.8°.
        let incoming = Vec3::new(60f32.to_radians().sin(), -60f32.to_radians().cos(), 0.0);
        let (refracted, reflected) = secondary_rays(&glass(incoming, false), Vec3::splat(2.0));
        assert!(refracted.is_none());
        let (ray, weight) = reflected.expect("a reflected ray");
        assert_eq!(weight, Vec3::splat(2.0 * 0.75));
        assert!((ray.dir - Vec3::new(incoming.x, -incoming.y, 0.0)).length() < 1e-6);
        // From outside, the same angle refracts (Snell: sin θ_t = sin 60° / 1.5).
        let (refracted, reflected) = secondary_rays(&glass(incoming, true), Vec3::ONE);
        let (ray, weight) = refracted.expect("a refracted ray");
        assert_eq!(weight, Vec3::splat(0.5));
        assert!((ray.dir.x - 60f32.to_radians().sin() / 1.5).abs() < 1e-6);
        assert!(ray.dir.y < 0.0);
        assert_eq!(reflected.map(|(_, w)| w), Some(Vec3::splat(0.25)));
    }
}
