//! `feny bench`: ray throughput on a mesh or a scene's triangles, in the Embree harness's terms.

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3};

use feny::accel::{Kernel, PACKET_LANES, Ray, RayPacket, TriangleBvh, Visits};
use feny::error::{Error, Result};
use feny::scene;
use feny::throughput::{self, BenchCamera, BenchMode, BenchOptions};

/// Arguments of `feny bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// An OBJ mesh (`.obj` or `.obj.gz`) or a scene (`.ron`: its meshes and triangles, placed by
    /// their transforms, seen from its camera).
    pub input: PathBuf,
    /// Image width: one ray per pixel centre.
    #[arg(long, default_value_t = 1920)]
    pub width: u32,
    /// Image height.
    #[arg(long, default_value_t = 1080)]
    pub height: u32,
    /// Eye position `x,y,z` (default: the scene's camera, or framing the mesh from +z).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<DVec3>,
    /// Point looked at `x,y,z` (default: the scene's target, or the mesh's centre).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub target: Option<DVec3>,
    /// Up vector `x,y,z` (default `0,1,0`).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub up: Option<DVec3>,
    /// Full vertical field of view in degrees (default: the scene's, or 30).
    #[arg(long)]
    pub vfov: Option<f64>,
    /// Timed passes per mode after a warm-up pass; the best is reported.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// BVH builds; the fastest is reported.
    #[arg(long, default_value_t = 3)]
    pub build_repeat: usize,
    /// Threads (default: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Comma-separated modes, traced in the order given.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_values = ["single", "packet8", "occluded1", "occluded8"]
    )]
    pub modes: Vec<BenchMode>,
    /// Keep the precomputed (untimed) ray directions in pixel order, as the Embree harness does,
    /// instead of tile by tile in trace order. Same rays; only their memory layout differs.
    #[arg(long)]
    pub pixel_order_rays: bool,
    /// Traversal kernels: `sse2`, `avx2` or `avx512` (default: the best this CPU runs). Every
    /// kernel gives the same hits; this is for measuring them.
    #[arg(long)]
    pub kernel: Option<String>,
    /// Also count, over the frame's rays, the nodes, leaves and triangles one closest-hit
    /// and one any-hit query visit (a single-ray diagnostic, untimed).
    #[arg(long)]
    pub visits: bool,
}

/// Mean visits per ray of closest-hit (`single`) and any-hit (`occluded1`) queries, and per
/// packet of the packet queries (`packet8`, `occluded8`).
fn visit_lines(triangles: &[[Vec3; 3]], camera: &throughput::BenchCamera) -> String {
    use rayon::prelude::*;
    let bvh = TriangleBvh::build(triangles);
    let dirs = camera.directions();
    let org = camera.origin();
    let mut s = String::new();
    for (mode, any_hit) in [("single", false), ("occluded1", true)] {
        let total = dirs
            .par_iter()
            .map(|&d| bvh.visits(&Ray::new(org, d), any_hit))
            .reduce(Visits::default, add_visits);
        let n = dirs.len().max(1) as f64;
        s += &format!(
            "visits mode={mode} nodes/ray={:.2} leaves/ray={:.2} tris/ray={:.2}\n",
            total.nodes as f64 / n,
            total.leaves as f64 / n,
            total.triangles as f64 / n
        );
    }
    // the same for 8-ray packets of 4x2 pixels, as the packet modes trace them
    let (w, h) = (camera.width as usize, camera.height as usize);
    let blocks: Vec<(usize, usize)> = (0..h)
        .step_by(2)
        .flat_map(|y| (0..w).step_by(4).map(move |x| (x, y)))
        .collect();
    for (mode, any_hit) in [("packet8", false), ("occluded8", true)] {
        let total = blocks
            .par_iter()
            .map(|&(bx, by)| {
                let mut rp = RayPacket::default();
                for l in 0..PACKET_LANES {
                    let (x, y) = (bx + l % 4, by + l / 4);
                    if x < w && y < h {
                        rp.set(l, &Ray::new(org, dirs[y * w + x]));
                    }
                }
                bvh.visits_packet(&rp, any_hit)
            })
            .reduce(Visits::default, add_visits);
        let n = blocks.len().max(1) as f64;
        s += &format!(
            "visits mode={mode} nodes/packet={:.2} leaves/packet={:.2} lane-tris/packet={:.2}\n",
            total.nodes as f64 / n,
            total.leaves as f64 / n,
            total.triangles as f64 / n
        );
    }
    s
}

fn add_visits(a: Visits, b: Visits) -> Visits {
    Visits {
        nodes: a.nodes + b.nodes,
        leaves: a.leaves + b.leaves,
        triangles: a.triangles + b.triangles,
    }
}

fn kernel_names(kernels: &[Kernel]) -> String {
    kernels
        .iter()
        .map(|k| k.name())
        .collect::<Vec<_>>()
        .join(", ")
}

fn parse_vec3(s: &str) -> std::result::Result<DVec3, String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| format!("`{s}` is not three numbers like `0,1,2`"))?;
    match parts[..] {
        [x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => Ok(DVec3::new(x, y, z)),
        _ => Err(format!("`{s}` is not three finite numbers like `0,1,2`")),
    }
}

/// Runs the benchmark and prints its machine-readable lines and table.
pub fn run(args: &BenchArgs) -> Result<()> {
    let is_scene = args.input.extension().is_some_and(|e| e == "ron");
    let (triangles, scene_camera) = if is_scene {
        scene_triangles(&args.input)?
    } else {
        (scene::mesh::load_obj(&args.input)?.triangles, None)
    };
    if triangles.is_empty() {
        return Err(Error::File {
            path: args.input.clone(),
            message: "there are no triangles to trace".into(),
        });
    }
    scene::check_resolution(args.width, args.height).map_err(Error::Usage)?;
    let camera = bench_camera(args, &triangles, scene_camera);
    if (
        camera.target[0] - camera.eye[0],
        camera.target[1] - camera.eye[1],
        camera.target[2] - camera.eye[2],
    ) == (0.0, 0.0, 0.0)
    {
        return Err(Error::Usage("--eye and --target are the same point".into()));
    }
    let kernel = match &args.kernel {
        None => None,
        Some(name) => match Kernel::from_name(name) {
            Some(k) if k.is_supported() => Some(k),
            Some(k) => {
                return Err(Error::Usage(format!(
                    "--kernel {}: this CPU cannot run it (supported: {})",
                    k.name(),
                    kernel_names(&Kernel::supported())
                )));
            }
            None => {
                return Err(Error::Usage(format!(
                    "--kernel `{name}`: expected one of {}",
                    kernel_names(&Kernel::ALL)
                )));
            }
        },
    };
    let options = BenchOptions {
        kernel,
        repeat: args.repeat.max(1),
        threads: args.threads,
        build_repeat: args.build_repeat.max(1),
        modes: args.modes.clone(),
        tile_major_rays: !args.pixel_order_rays,
        ..BenchOptions::default()
    };
    let report = throughput::run(&triangles, &camera, &options);
    out!(
        "mesh file={} triangles={}",
        args.input.display(),
        triangles.len()
    );
    out!("{}", report.machine_lines());
    out!("{}", report.table().trim_end());
    if args.visits {
        out!("{}", visit_lines(&triangles, &camera).trim_end());
    }
    Ok(())
}

/// The eye/target/up/vfov to use: command line, else the scene's camera, else a view of the
/// mesh's bounding box from +z that fits it in the frame.
fn bench_camera(
    args: &BenchArgs,
    triangles: &[[Vec3; 3]],
    scene_camera: Option<CameraTuple>,
) -> BenchCamera {
    let (eye, target, up, vfov) = scene_camera.unwrap_or_else(|| {
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for t in triangles {
            for p in t {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        let centre = ((lo + hi) * 0.5).as_dvec3();
        let radius = f64::from((hi - lo).length() * 0.5).max(1e-6);
        let vfov = args.vfov.unwrap_or(30.0);
        let distance = radius / (vfov.to_radians() * 0.5).sin();
        (
            centre + DVec3::new(0.0, 0.0, distance),
            centre,
            DVec3::Y,
            vfov,
        )
    });
    let eye = args.eye.unwrap_or(eye);
    let target = args.target.unwrap_or(target);
    let up = args.up.unwrap_or(up);
    BenchCamera {
        width: args.width,
        height: args.height,
        eye: eye.to_array(),
        target: target.to_array(),
        up: up.to_array(),
        vfov_deg: args.vfov.unwrap_or(vfov),
    }
}

/// A camera as (eye, target, up, vfov in degrees).
type CameraTuple = (DVec3, DVec3, DVec3, f64);

/// World-space triangles of a scene's meshes and `Triangle` shapes, and its camera. Analytic
/// shapes (spheres, planes, boxes) are not triangles and are left out of the benchmark.
fn scene_triangles(path: &Path) -> Result<(Vec<[Vec3; 3]>, Option<CameraTuple>)> {
    let scene = scene::load(path)?;
    let mut triangles = Vec::new();
    // Place each Triangle and each Mesh instance in the world, in file order.
    let place = |t: Option<&scene::Transform>, corners: &[[Vec3; 3]]| -> Vec<[Vec3; 3]> {
        let m = t.map_or(glam::Affine3A::IDENTITY, |t| t.matrix());
        corners
            .iter()
            .map(|c| c.map(|p| m.transform_point3(p)))
            .collect()
    };
    let mut placed: Vec<(u32, Vec<[Vec3; 3]>)> = Vec::new();
    for (i, t, transform) in scene
        .world
        .query::<(
            &scene::EntityIndex,
            &scene::Triangle,
            Option<&scene::Transform>,
        )>()
        .iter()
    {
        placed.push((i.0, place(transform, &[[t.a, t.b, t.c]])));
    }
    for (i, id, transform) in scene
        .world
        .query::<(
            &scene::EntityIndex,
            &scene::MeshId,
            Option<&scene::Transform>,
        )>()
        .with::<&scene::Mesh>()
        .iter()
    {
        placed.push((
            i.0,
            place(transform, &scene.meshes[id.0 as usize].triangles),
        ));
    }
    placed.sort_by_key(|p| p.0);
    triangles.extend(placed.into_iter().flat_map(|(_, t)| t));
    let c = feny::flat::world_camera(&scene);
    let camera = Some((
        c.eye.as_dvec3(),
        c.target.as_dvec3(),
        c.up.as_dvec3(),
        f64::from(c.fov),
    ));
    Ok((triangles, camera))
}
