//! Mip-mapping: the level of detail of a camera ray's footprint, packets against single rays,
//! and how much it reduces aliasing, with a threshold from the measurement.
//!
//! The measurement itself is ignored (it renders for a while and prints a table; run with
//! `cargo test --release --test texture_aliasing -- --ignored --nocapture`):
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

/// The image size of the full measurement.
const MEASURE_SIZE: (u32, u32) = (240, 150);

/// The camera's slow move of the shimmer measure: 5 frames, this far forward each.
const STEP: f32 = 0.013;

/// A 64 × 64 checker of 4 × 4-texel squares, black and white.
fn write_checker(path: &Path) {
    let image = image::RgbaImage::from_fn(64, 64, |x, y| {
        let c = if ((x / 4) + (y / 4)) % 2 == 0 { 0 } else { 255 };
        image::Rgba([c, c, c, 255])
    });
    image.save(path).expect("write checker");
}

/// The scene: lit so that the beauty is `k_d` (a head-on directional light of `I_d = 1`, no
/// ambient, no specular), with the checker on `case.shape`, seen from `eye`.
fn scene_text(case: &Case, size: (u32, u32), samples: u32, filter: &str, eye: Vec3) -> String {
    let target = case.target + (eye - case.eye);
    format!(
        "(
    settings: (width: {}, height: {}, samples: {samples}, background: (0.5, 0.5, 0.5)),
    ambient: (0, 0, 0),
    materials: {{ \"checker\": (ambient: (0, 0, 0), specular: (0, 0, 0),
        diffuse_map: Texture(file: \"checker.png\", scale: (0.5, 0.5), filter: {filter})) }},
    entities: [
        [Camera(eye: ({}, {}, {}), target: ({}, {}, {}), fov: 50)],
        [{}, Material(\"checker\")],
        [DirectionalLight(direction: {}, specular: (0, 0, 0))],
    ],
)",
        size.0, size.1, eye.x, eye.y, eye.z, target.x, target.y, target.z, case.shape, case.light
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

const PLANE: Case = Case {
    name: "plane",
    shape: "Plane()",
    light: "(0, -1, 0)",
    eye: Vec3::new(0.0, 1.0, 4.0),
    target: Vec3::new(0.0, 0.6, 0.0),
    bands: &[3.0, 8.0, 20.0, f32::INFINITY],
    distance: plane_distance,
};

const SPHERE: Case = Case {
    name: "sphere",
    shape: "Sphere(radius: 1), Transform(translation: (0, 1, 0))",
    light: "(0, 0, -1)",
    eye: Vec3::new(0.0, 1.0, 24.0),
    target: Vec3::new(0.0, 1.0, 0.0),
    bands: &[f32::INFINITY],
    distance: sphere_distance,
};

/// Renders `case` (the checker in `dir`) with the camera moved to `eye`: the beauty and the
/// render's wall time.
fn render(
    dir: &TempDir,
    case: &Case,
    size: (u32, u32),
    samples: u32,
    filter: &str,
    eye: Vec3,
) -> (Vec<Vec3>, f64) {
    let path = dir.write("s.ron", &scene_text(case, size, samples, filter, eye));
    let scene = common::load_file(&path);
    let flat = common::flatten(&scene, scene.settings);
    let start = Instant::now();
    let film = feny::render::render(&flat, &RenderOptions::default(), None).0;
    (film.beauty(), start.elapsed().as_secs_f64())
}

/// Each pixel's band (index into `case.bands`) for the camera at `eye`, or `None` for the
/// background.
fn pixel_bands(case: &Case, size: (u32, u32), eye: Vec3) -> Vec<Option<usize>> {
    let target = case.target + (eye - case.eye);
    let camera = feny::flat::PinholeCamera::new(
        eye.as_dvec3(),
        target.as_dvec3(),
        glam::DVec3::Y,
        50.0,
        size.0,
        size.1,
    );
    let mut bands = Vec::new();
    for y in 0..size.1 {
        for x in 0..size.0 {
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

/// RMSE of `image` against `reference` over the pixels of band `band` (all bands: `None`),
/// and how many pixels that is.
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

/// The aliasing figures of one filter (or of the reference) on one case.
struct Figures {
    /// RMSE against the reference over every textured pixel.
    rmse_all: f64,
    /// RMSE per band, with the band's pixel count.
    rmse_bands: Vec<(f64, usize)>,
    /// The far band's mean frame-to-frame change over the camera move.
    shimmer_far: f64,
    /// Wall time of the first frame.
    time: f64,
}

/// Measures `case` at `size`: 1 sample per pixel with `Bilinear` and `Trilinear` against a
/// `Bilinear` reference of `reference_samples` samples per pixel (the film's box filter
/// averages them), and the reference's own shimmer at `shimmer_samples`.
fn measure(
    case: &Case,
    size: (u32, u32),
    reference_samples: u32,
    shimmer_samples: u32,
) -> [Figures; 3] {
    let dir = TempDir::new(&format!("aliasing-{}-{}", case.name, size.0));
    write_checker(&dir.path("checker.png"));
    let bands = pixel_bands(case, size, case.eye);
    let (reference, reference_time) =
        render(&dir, case, size, reference_samples, "Bilinear", case.eye);
    let eyes: Vec<Vec3> = (0..5)
        .map(|k| case.eye - Vec3::new(0.0, 0.0, STEP * k as f32))
        .collect();
    let frame_bands: Vec<_> = eyes.iter().map(|&e| pixel_bands(case, size, e)).collect();
    let far = case.bands.len() - 1;
    let figures = |filter: &str, samples: u32, image: &[Vec3], time: f64| {
        let frames: Vec<_> = eyes
            .iter()
            .map(|&e| render(&dir, case, size, samples, filter, e).0)
            .collect();
        Figures {
            rmse_all: rmse(image, &reference, &bands, None).0,
            rmse_bands: (0..case.bands.len())
                .map(|b| rmse(image, &reference, &bands, Some(b)))
                .collect(),
            shimmer_far: shimmer(&frames, &frame_bands, far),
            time,
        }
    };
    let (bilinear, bilinear_time) = render(&dir, case, size, 1, "Bilinear", case.eye);
    let (trilinear, trilinear_time) = render(&dir, case, size, 1, "Trilinear", case.eye);
    [
        figures("Bilinear", 1, &bilinear, bilinear_time),
        figures("Trilinear", 1, &trilinear, trilinear_time),
        figures("Bilinear", shimmer_samples, &reference, reference_time),
    ]
}

/// A 16 × 16 checker of single texels, black and white.
fn write_texel_checker(path: &Path) {
    let image = image::RgbaImage::from_fn(16, 16, |x, y| {
        let c = if (x + y) % 2 == 0 { 0 } else { 255 };
        image::Rgba([c, c, c, 255])
    });
    image.save(path).expect("write checker");
}

/// The beauty of a wall `Plane(normal: (0, 0, 1))` 2 units in front of a 32 × 32 camera with a
/// 90° field of view, under a head-on light (so the beauty is `k_d`), textured with the
/// 1-texel checker at `filter`.
fn wall(filter: &str) -> Vec<Vec3> {
    let dir = TempDir::new(&format!("wall-{filter}"));
    write_texel_checker(&dir.path("checker.png"));
    let path = dir.write(
        "s.ron",
        &format!(
            "(
    settings: (width: 32, height: 32, samples: 1),
    ambient: (0, 0, 0),
    materials: {{ \"checker\": (ambient: (0, 0, 0), specular: (0, 0, 0),
        diffuse_map: Texture(file: \"checker.png\", offset: (0.03125, 0.03125), filter: {filter})) }},
    entities: [
        [Camera(eye: (0, 0, 2), target: (0, 0, 0), fov: 90)],
        [Plane(normal: (0, 0, 1)), Material(\"checker\")],
        [DirectionalLight(direction: (0, 0, -1), specular: (0, 0, 0))],
    ],
)"
        ),
    );
    let scene = common::load_file(&path);
    common::render_film(&common::flatten(&scene, scene.settings)).beauty()
}

#[test]
fn a_checker_at_two_texels_per_pixel_reads_level_one() {
    // A pixel is 2 · tan 45° / 32 · 2 = 1/8 unit wide on the wall (at every pixel: the cone's
    // width grows with the distance as the cosine shrinks it), and the image has 16 texels per
    // unit: 2 texels per pixel, so level 1, where the 1-texel checker is its mean everywhere.
    let trilinear = wall("Trilinear");
    assert_eq!(trilinear.len(), 32 * 32);
    for (i, k) in trilinear.iter().enumerate() {
        assert!(
            (*k - Vec3::splat(0.5)).abs().max_element() < 1e-3,
            "pixel {i}: {k}"
        );
    }
    // The half-texel offset puts every pixel centre on a texel centre, two texels from the
    // next: all of one colour, so the full-resolution image aliases the checker to black or
    // white.
    let bilinear = wall("Bilinear");
    let first = bilinear[0].x;
    assert!((first - 0.5).abs() > 0.5 - 1e-3, "{first}");
    for (i, k) in bilinear.iter().enumerate() {
        assert!(
            (*k - Vec3::splat(first)).abs().max_element() < 1e-3,
            "pixel {i}: {k}"
        );
    }
}

#[test]
fn packets_single_rays_and_thread_counts_read_the_same_levels() {
    let dir = TempDir::new("packets");
    write_checker(&dir.path("checker.png"));
    // Minified textures seen directly, in a mirror and through glass, at 2 samples per pixel.
    let path = dir.write(
        "s.ron",
        "(
    settings: (width: 64, height: 40, samples: 2, mode: Trace, background: (0.5, 0.5, 0.5)),
    materials: {
        \"floor\": (diffuse_map: Texture(file: \"checker.png\", scale: (0.5, 0.5))),
        \"ball\": (diffuse_map: Texture(file: \"checker.png\", scale: (4, 2))),
        \"mirror\": (diffuse: (0.05, 0.05, 0.05), reflectivity: (0.9, 0.9, 0.9)),
        \"glass\": (diffuse: (0, 0, 0), ambient: (0, 0, 0), transparency: (0.9, 0.9, 0.9), ior: 1.5),
    },
    entities: [
        [Camera(eye: (0, 1, 6), target: (0, 0.6, 0), fov: 50)],
        [Plane(), Material(\"floor\")],
        [Sphere(radius: 0.3), Transform(translation: (-1, 0.3, 1)), Material(\"ball\")],
        [Sphere(radius: 0.6), Transform(translation: (0.3, 0.6, 0)), Material(\"mirror\")],
        [Sphere(radius: 0.5), Transform(translation: (1.6, 0.5, 1)), Material(\"glass\")],
        [PointLight(position: (-3, 5, 4))],
    ],
)",
    );
    let mut scene = common::load_file(&path);
    let flat = common::flatten(&scene, scene.settings);
    let beauty = |threads: usize, packets: bool| {
        let options = RenderOptions { threads, packets };
        feny::render::render(&flat, &options, None).0.beauty()
    };
    let packets = beauty(1, true);
    assert!(
        packets == beauty(1, false),
        "packets differ from single rays"
    );
    assert!(packets == beauty(2, true), "2 threads differ from 1");
    // The mip levels are read: all-Bilinear maps give another image.
    for b in &mut scene.textures.bindings {
        b.filter = Filter::Bilinear;
    }
    let flat = common::flatten(&scene, scene.settings);
    let plain = feny::render::render(&flat, &RenderOptions::default(), None).0;
    assert!(plain.beauty() != packets, "Trilinear renders as Bilinear");
}

/// The size and reference of the aliasing test: a quarter of the measurement's pixels, 8 × 8
/// samples per pixel for the reference.
const TEST_SIZE: (u32, u32) = (120, 75);

#[test]
fn trilinear_cuts_the_receding_checkers_error_and_shimmer() {
    let [bilinear, trilinear, reference] = measure(&PLANE, TEST_SIZE, 64, 16);
    let far = PLANE.bands.len() - 1;
    let row = |name: &str, f: &Figures| {
        println!(
            "{name}: RMSE {:.4}, far {:.4}, shimmer far {:.4}",
            f.rmse_all, f.rmse_bands[far].0, f.shimmer_far
        )
    };
    row("Bilinear", &bilinear);
    row("Trilinear", &trilinear);
    row("reference (4x4 spp shimmer)", &reference);
    // Measured (120 × 75, 8 × 8 spp reference): RMSE 0.288 → 0.105, far band 0.363 → 0.050,
    // far shimmer 0.133 → 0.000 (the reference's own, at 4 × 4 spp: 0.033). The thresholds
    // leave room for other scenes' rounding, not for aliasing coming back.
    assert!(
        trilinear.rmse_all < 0.6 * bilinear.rmse_all,
        "RMSE {} vs {}",
        trilinear.rmse_all,
        bilinear.rmse_all
    );
    assert!(bilinear.rmse_bands[far].0 > 0.3 && trilinear.rmse_bands[far].0 < 0.1);
    assert!(
        trilinear.shimmer_far < 0.25 * bilinear.shimmer_far,
        "shimmer {} vs {}",
        trilinear.shimmer_far,
        bilinear.shimmer_far
    );
    // No band gets worse (the nearest is partly magnified, where both read the image itself).
    for (b, (t, n)) in trilinear.rmse_bands.iter().enumerate() {
        assert!(
            *t <= bilinear.rmse_bands[b].0,
            "band {b} ({n} px): {t} vs {:?}",
            bilinear.rmse_bands[b]
        );
    }
}

#[test]
#[ignore = "a measurement that renders for about a minute: run with --ignored --nocapture"]
fn mip_mapping_reduces_aliasing() {
    let (w, h) = MEASURE_SIZE;
    println!("texture aliasing, {w}x{h}, 1 spp against 16x16 spp (Bilinear), threads: all");
    for case in [&PLANE, &SPHERE] {
        let figures = measure(case, MEASURE_SIZE, 256, 64);
        println!("\n{} (reference {:.2} s)", case.name, figures[2].time);
        let mut header = String::from("| filter | RMSE all |");
        for (i, b) in case.bands.iter().enumerate() {
            let lo = if i == 0 { 0.0 } else { case.bands[i - 1] };
            header += &format!(" RMSE d in [{lo}, {b}) |");
        }
        println!("{header} shimmer far | time |");
        for (name, f) in ["Bilinear", "Trilinear", "reference"].iter().zip(&figures) {
            let mut row = format!("| {name} | {:.4} |", f.rmse_all);
            for (e, n) in &f.rmse_bands {
                row += &format!(" {e:.4} ({n} px) |");
            }
            let what = if *name == "reference" {
                " (8x8 spp)"
            } else {
                ""
            };
            println!("{row} {:.4}{what} | {:.3} s |", f.shimmer_far, f.time);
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
