//! How much mip-mapping reduces texture aliasing, measured (ignored: it renders for a while and
//! prints a table; run with
//! `cargo test --release --test texture_aliasing -- --ignored --nocapture`).
//!
//! A checker receding to the horizon on a plane, and a checkered sphere seen small, at 1 sample
//! per pixel with `filter: Bilinear` and `filter: Trilinear`, against a reference rendered with
//! 16 × 16 samples per pixel (box-filtered by the film) and `Bilinear`: the RMSE over the
//! textured pixels and per distance band, and the temporal shimmer of a slow camera move (the
//! mean absolute frame-to-frame difference in the far band, next to the reference's own).
//! With `../shared` beside the repository it also times the textured Sponza both ways.

mod common;

use std::path::Path;
use std::time::Instant;

use common::TempDir;
use feny::render::RenderOptions;
use feny::scene::texture::Filter;
use glam::Vec3;

/// The image size of the measurements.
const WIDTH: u32 = 240;
const HEIGHT: u32 = 150;

/// A 64 × 64 checker of 4 × 4-texel squares, black and white.
fn write_checker(path: &Path) {
    let image = image::RgbaImage::from_fn(64, 64, |x, y| {
        let c = if ((x / 4) + (y / 4)) % 2 == 0 { 0 } else { 255 };
        image::Rgba([c, c, c, 255])
    });
    image.save(path).expect("write checker");
}

/// The scene: lit so that the beauty is `k_d` (a head-on directional light of `I_d = 1`, no
/// ambient, no specular), with the checker on `shape`, seen from `eye` toward `target`.
fn scene_text(
    samples: u32,
    filter: &str,
    eye: Vec3,
    target: Vec3,
    shape: &str,
    light: &str,
) -> String {
    format!(
        "(
    settings: (width: {WIDTH}, height: {HEIGHT}, samples: {samples}, background: (0.5, 0.5, 0.5)),
    ambient: (0, 0, 0),
    materials: {{ \"checker\": (ambient: (0, 0, 0), specular: (0, 0, 0),
        diffuse_map: Texture(file: \"checker.png\", scale: (0.5, 0.5), filter: {filter})) }},
    entities: [
        [Camera(eye: ({}, {}, {}), target: ({}, {}, {}), fov: 50)],
        [{shape}, Material(\"checker\")],
        [DirectionalLight(direction: {light}, specular: (0, 0, 0))],
    ],
)",
        eye.x, eye.y, eye.z, target.x, target.y, target.z
    )
}

/// One test scene: the shape, the light, and for each pixel centre its distance to the shape
/// (`None` where it sees the background).
struct Case {
    name: &'static str,
    shape: &'static str,
    light: &'static str,
    eye: Vec3,
    target: Vec3,
    /// Distance bands: upper bounds (the last is infinity).
    bands: &'static [f32],
    distance: fn(Vec3, Vec3) -> Option<f32>,
}

fn plane_distance(origin: Vec3, dir: Vec3) -> Option<f32> {
    (dir.y < 0.0).then(|| -origin.y / dir.y)
}

/// The sphere of radius 1 at (0, 1, 0).
fn sphere_distance(origin: Vec3, dir: Vec3) -> Option<f32> {
    let oc = origin - Vec3::Y;
    let b = oc.dot(dir);
    let disc = b * b - (oc.length_squared() - 1.0);
    (disc >= 0.0).then(|| -b - disc.sqrt())
}

const CASES: &[Case] = &[
    Case {
        name: "plane",
        shape: "Plane()",
        light: "(0, -1, 0)",
        eye: Vec3::new(0.0, 1.0, 4.0),
        target: Vec3::new(0.0, 0.6, 0.0),
        bands: &[3.0, 8.0, 20.0, f32::INFINITY],
        distance: plane_distance,
    },
    Case {
        name: "sphere",
        shape: "Sphere(radius: 1), Transform(translation: (0, 1, 0))",
        light: "(0, 0, -1)",
        eye: Vec3::new(0.0, 1.0, 24.0),
        target: Vec3::new(0.0, 1.0, 0.0),
        bands: &[f32::INFINITY],
        distance: sphere_distance,
    },
];

fn render(dir: &TempDir, case: &Case, samples: u32, filter: &str, eye: Vec3) -> (Vec<Vec3>, f64) {
    let path = dir.write(
        "s.ron",
        &scene_text(
            samples,
            filter,
            eye,
            case.target + (eye - case.eye),
            case.shape,
            case.light,
        ),
    );
    let scene = common::load_file(&path);
    let flat = common::flatten(&scene, scene.settings);
    let start = Instant::now();
    let film = feny::render::render(&flat, &RenderOptions::default(), None).0;
    (film.beauty(), start.elapsed().as_secs_f64())
}

/// Each pixel's band (index into `case.bands`) for the camera at `eye`, or `None` for the
/// background.
fn pixel_bands(case: &Case, eye: Vec3) -> Vec<Option<usize>> {
    let target = case.target + (eye - case.eye);
    let camera = feny::flat::PinholeCamera::new(
        eye.as_dvec3(),
        target.as_dvec3(),
        glam::DVec3::Y,
        50.0,
        WIDTH,
        HEIGHT,
    );
    let mut bands = Vec::new();
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let dir = camera.direction(x, y, 0.5, 0.5);
            let band = (case.distance)(camera.origin(), dir)
                .filter(|d| *d > 0.0)
                .map(|d| {
                    case.bands
                        .iter()
                        .position(|&b| d < b)
                        .unwrap_or(case.bands.len() - 1)
                });
            bands.push(band);
        }
    }
    bands
}

/// RMSE of `image` against `reference` over the pixels of band `band` (all bands: `None`).
fn rmse(
    image: &[Vec3],
    reference: &[Vec3],
    bands: &[Option<usize>],
    band: Option<usize>,
) -> (f64, usize) {
    let mut sum = 0.0;
    let mut n = 0;
    for ((a, b), p) in image.iter().zip(reference).zip(bands) {
        if p.is_some() && (band.is_none() || *p == band) {
            sum += f64::from((*a - *b).length_squared()) / 3.0;
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), n)
}

/// Mean absolute frame-to-frame difference over the pixels of `band` of every frame.
fn shimmer(frames: &[Vec<Vec3>], bands: &[Vec<Option<usize>>], band: usize) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for (k, pair) in frames.windows(2).enumerate() {
        for (p, (a, b)) in pair[0].iter().zip(&pair[1]).enumerate() {
            if bands[k][p] == Some(band) && bands[k + 1][p] == Some(band) {
                sum += f64::from((*a - *b).abs().element_sum()) / 3.0;
                n += 1;
            }
        }
    }
    sum / n.max(1) as f64
}

#[test]
#[ignore = "a measurement that renders for about a minute: run with --ignored --nocapture"]
fn mip_mapping_reduces_aliasing() {
    let dir = TempDir::new("aliasing");
    write_checker(&dir.path("checker.png"));
    println!(
        "texture aliasing, {WIDTH}x{HEIGHT}, 1 spp against 16x16 spp (Bilinear), threads: all"
    );
    for case in CASES {
        let bands = pixel_bands(case, case.eye);
        let (reference, ref_time) = render(&dir, case, 256, "Bilinear", case.eye);
        println!("\n{} (reference {ref_time:.2} s)", case.name);
        let mut header = String::from("| filter | RMSE all |");
        for (i, b) in case.bands.iter().enumerate() {
            let lo = if i == 0 { 0.0 } else { case.bands[i - 1] };
            header += &format!(" RMSE d in [{lo}, {b}) |");
        }
        println!("{header} shimmer far | time |");
        // The camera's slow move: 5 frames, 0.013 units forward each.
        let eyes: Vec<Vec3> = (0..5)
            .map(|k| case.eye - Vec3::new(0.0, 0.0, 0.013 * k as f32))
            .collect();
        let frame_bands: Vec<_> = eyes.iter().map(|&e| pixel_bands(case, e)).collect();
        let far = case.bands.len() - 1;
        for (filter, samples) in [("Bilinear", 1), ("Trilinear", 1), ("reference", 64)] {
            let (image, time) = if filter == "reference" {
                (reference.clone(), ref_time)
            } else {
                render(&dir, case, samples, filter, case.eye)
            };
            let mut row = format!(
                "| {filter} | {:.4} |",
                rmse(&image, &reference, &bands, None).0
            );
            for b in 0..case.bands.len() {
                let (e, n) = rmse(&image, &reference, &bands, Some(b));
                row += &format!(" {e:.4} ({n} px) |");
            }
            let frames: Vec<_> = eyes
                .iter()
                .map(|&e| {
                    let f = if filter == "reference" {
                        "Bilinear"
                    } else {
                        filter
                    };
                    render(&dir, case, samples, f, e).0
                })
                .collect();
            let what = if filter == "reference" {
                " (8x8 spp)"
            } else {
                ""
            };
            println!(
                "{row} {:.4}{what} | {time:.3} s |",
                shimmer(&frames, &frame_bands, far)
            );
        }
    }
    sponza();
}

/// The textured Sponza with every map `Bilinear` and every map `Trilinear`: render time
/// (alternating, median of 3) and the mip levels' memory.
fn sponza() {
    let path = common::repo().join("benches/scenes/sponza-textured.ron");
    if !common::repo()
        .join("../shared/meshes/crytek-sponza/sponza.obj")
        .exists()
    {
        println!("\nsponza: skipped (needs ../shared/meshes beside the repository)");
        return;
    }
    let mut scene = common::load_file(&path);
    let mut flats = Vec::new();
    for filter in [Filter::Bilinear, Filter::Trilinear] {
        for b in &mut scene.textures.bindings {
            b.filter = filter;
        }
        flats.push((filter, common::flatten(&scene, scene.settings)));
    }
    let image_bytes: usize = scene
        .textures
        .images
        .iter()
        .map(|i| i.texels.len() * 4)
        .sum();
    let mut times = [Vec::new(), Vec::new()];
    for _ in 0..3 {
        for (i, (_, flat)) in flats.iter().enumerate() {
            let start = Instant::now();
            let _ = feny::render::render(flat, &RenderOptions::default(), None);
            times[i].push(start.elapsed().as_secs_f64());
        }
    }
    println!(
        "\nsponza-textured.ron {}x{} {} spp, threads: all; images {:.1} MiB",
        scene.settings.width,
        scene.settings.height,
        scene.settings.samples,
        image_bytes as f64 / f64::from(1 << 20)
    );
    for (i, (filter, flat)) in flats.iter().enumerate() {
        times[i].sort_by(f64::total_cmp);
        println!(
            "{filter:?}: median {:.2} s of {:?}; mip levels {:.1} MiB",
            times[i][1],
            times[i],
            flat.textures.mip_bytes() as f64 / f64::from(1 << 20)
        );
    }
}
