//! The film spec: a render keeps only the full-frame buffers its outputs read, and every path
//! (streamed rows, kept 8-bit beauty, terms only, every buffer) gives the same bytes, for any
//! thread count, with or without packets, and when a film is reused for the next frame.

mod common;

use common::{TempDir, feny, repo};
use feny::film::{Film, FilmSpec, encode_rgb8};
use feny::flat::FlatScene;
use feny::render::{RenderOptions, Renderer};
use feny::scene::{Encoding, Mode};

fn flat_at(file: &str, mode: Mode, width: u32, height: u32, samples: u32) -> FlatScene {
    let scene = common::load_file(&repo().join("scenes").join(file));
    let mut settings = scene.settings;
    settings.width = width;
    settings.height = height;
    settings.samples = samples;
    settings.mode = mode;
    common::flatten(&scene, settings)
}

/// The beauty rows `render_streaming` hands to the encoder, concatenated.
fn streamed(scene: &FlatScene, options: RenderOptions, encoding: Encoding) -> (Vec<u8>, Film) {
    let mut rows = Vec::new();
    let mut film = Film::with_spec(0, 0, Vec::new(), &FilmSpec::BEAUTY_STREAM);
    Renderer::new(options)
        .render_streaming(
            scene,
            &FilmSpec::BEAUTY_STREAM,
            &mut film,
            None,
            encoding,
            &mut |band: &[u8]| {
                rows.extend_from_slice(band);
                Ok(())
            },
        )
        .expect("collecting rows cannot fail");
    (rows, film)
}

/// Scenes and sizes that cover both modes, partial tiles, several bands (1100 pixels wide is
/// 69 tiles, so a band is 15 rows of tiles) and sample averaging.
const CASES: [(&str, Mode, u32, u32, u32); 4] = [
    ("showcase.ron", Mode::Cast, 1100, 260, 1),
    ("trace-showcase.ron", Mode::Trace, 1100, 250, 1),
    ("trace-showcase.ron", Mode::Trace, 37, 23, 3),
    ("material-study.ron", Mode::Trace, 45, 29, 2),
];

#[test]
fn streamed_rows_equal_the_sum_of_the_terms_for_any_threads_and_packets() {
    for (file, mode, w, h, spp) in CASES {
        let scene = flat_at(file, mode, w, h, spp);
        let (full, _) = feny::render::render(&scene, &RenderOptions::default(), None);
        let variants = [
            (Encoding::Direct, 1, true),
            (Encoding::Direct, 3, true),
            (Encoding::Direct, 2, false),
            (Encoding::Srgb, 2, true),
        ];
        for (encoding, threads, packets) in variants {
            let expected = encode_rgb8(&full.beauty(), encoding);
            assert!(expected.iter().any(|&b| b > 20), "{file}: not black");
            let (rows, film) = streamed(&scene, RenderOptions { threads, packets }, encoding);
            assert!(
                rows == expected,
                "{file} {w}×{h} {encoding:?}: streamed rows differ at {threads} threads, packets {packets}"
            );
            assert!(
                film.terms.is_empty() && film.depth.is_empty() && film.rgb8.is_empty(),
                "a beauty-only render keeps no full-frame buffer"
            );
        }
    }
}

#[test]
fn a_film_keeps_exactly_the_buffers_its_spec_asks_for_with_the_same_values() {
    let scene = flat_at("trace-showcase.ron", Mode::Trace, 61, 35, 2);
    let pixels = 61 * 35;
    let slots = scene.term_slots();
    let (full, _) = feny::render::render(&scene, &RenderOptions::default(), None);
    assert_eq!(full.terms.len(), slots * pixels);
    assert_eq!(full.depth.len(), pixels);
    assert!(full.rgb8.is_empty());

    let terms_only = FilmSpec {
        terms: true,
        split: false,
        aovs: false,
        linear: true,
        rgb8: Some(Encoding::Srgb),
    };
    let mut film = Film::with_spec(0, 0, Vec::new(), &terms_only);
    Renderer::new(RenderOptions::default()).render_into(&scene, &terms_only, &mut film, None);
    assert_eq!(film.spec(), terms_only);
    assert!(
        film.terms == full.terms,
        "terms equal the full film's bit for bit"
    );
    assert!(film.reflected.is_empty() && film.refracted.is_empty());
    assert!(film.depth.is_empty() && film.normal.is_empty());
    assert!(film.albedo.is_empty() && film.object.is_empty());
    assert_eq!(film.light_names, full.light_names);
    assert_eq!(
        film.rgb8,
        encode_rgb8(&full.beauty(), Encoding::Srgb),
        "the kept 8-bit beauty is the encoded sum of the slots"
    );
    assert!(
        bits(&film.linear) == bits(&full.beauty()),
        "the kept linear beauty is the sum of the slots bit for bit"
    );
    assert_eq!(
        *film.beauty_rgb8(Encoding::Direct),
        encode_rgb8(&full.beauty(), Encoding::Direct),
        "another encoding is computed from the terms"
    );
}

/// The bit patterns of a buffer (so that `==` tells bit-identical, NaN and -0 included).
fn bits(v: &[glam::Vec3]) -> Vec<[u32; 3]> {
    v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}

#[test]
fn a_float_output_keeps_the_linear_beauty_and_no_term_slot() {
    // What `-o out.exr` asks for: one linear buffer, equal to the slots' sum of a full film.
    let scene = flat_at("trace-showcase.ron", Mode::Trace, 61, 35, 2);
    let (full, _) = feny::render::render(&scene, &RenderOptions::default(), None);
    let linear_only = FilmSpec {
        linear: true,
        ..FilmSpec::BEAUTY_STREAM
    };
    let mut film = Film::with_spec(0, 0, Vec::new(), &linear_only);
    Renderer::new(RenderOptions::default()).render_into(&scene, &linear_only, &mut film, None);
    assert_eq!(film.spec(), linear_only);
    assert!(film.terms.is_empty() && film.reflected.is_empty() && film.depth.is_empty());
    assert_eq!(film.linear.len(), 61 * 35);
    assert!(bits(&film.beauty_linear()) == bits(&full.beauty()));
    assert_eq!(linear_only.bytes_per_pixel(3), 12);
}

#[test]
fn full_frame_bytes_per_pixel_follow_the_spec() {
    // 3 lights: 12 slots of 12 B, the split 24 B, AOVs 4 + 12 + 12 + 4 B.
    assert_eq!(FilmSpec::all_terms().bytes_per_pixel(3), 144 + 24 + 32);
    assert_eq!(FilmSpec::all_terms().bytes_per_pixel(4), 180 + 24 + 32);
    assert_eq!(FilmSpec::BEAUTY_STREAM.bytes_per_pixel(1000), 0);
    let png_only = FilmSpec {
        rgb8: Some(Encoding::Direct),
        ..FilmSpec::BEAUTY_STREAM
    };
    assert_eq!(png_only.bytes(1920, 1080, 3), 1920 * 1080 * 3);
}

#[test]
fn a_reused_film_keeps_its_buffers_and_equals_a_fresh_render() {
    let first = flat_at("trace-showcase.ron", Mode::Trace, 50, 30, 1);
    let second = flat_at("showcase.ron", Mode::Trace, 50, 30, 1);
    assert_eq!(first.term_slots(), second.term_slots());
    let spec = FilmSpec {
        rgb8: Some(Encoding::Direct),
        ..FilmSpec::all_terms()
    };
    let mut renderer = Renderer::new(RenderOptions::default());
    let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
    renderer.render_into(&first, &spec, &mut film, None);
    let buffers = (film.terms.as_ptr(), film.depth.as_ptr(), film.rgb8.as_ptr());
    renderer.render_into(&second, &spec, &mut film, None);
    assert_eq!(
        (film.terms.as_ptr(), film.depth.as_ptr(), film.rgb8.as_ptr()),
        buffers,
        "the second frame reuses the first frame's buffers"
    );
    let (fresh, _) = feny::render::render(&second, &RenderOptions::default(), None);
    assert!(film.terms == fresh.terms && film.object == fresh.object);
    assert!(film.reflected == fresh.reflected && film.normal == fresh.normal);
    assert_eq!(film.rgb8, encode_rgb8(&fresh.beauty(), Encoding::Direct));
}

#[test]
fn aov_buffers_beyond_available_memory_are_refused_before_rendering() {
    // Film: 3 lights → 200 B per pixel; writing the EXR copies it once more, plus the beauty.
    let pixels: u64 = 16384 * 16384;
    let needed = pixels * 200 + pixels * 200 + pixels * 12;
    let available = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            let line = m
                .lines()
                .find(|l| l.starts_with("MemAvailable:"))?
                .to_owned();
            line.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .map(|kib| kib * 1024);
    if available.is_none_or(|a| a >= needed) {
        eprintln!("skipped: this machine has {available:?} bytes available, enough for {needed}");
        return;
    }
    let dir = TempDir::new("film-memory");
    let out = dir.path("big.png");
    let aov = dir.path("big.exr");
    let r = feny(&[
        "render",
        repo().join("scenes/showcase.ron").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--aov",
        aov.to_str().unwrap(),
        "--width",
        "16384",
        "--height",
        "16384",
        "-q",
    ]);
    assert!(!r.status.success());
    let expected = format!(
        "error: --aov needs {needed} bytes (103.0 GiB) of full-frame buffers for 16384×16384 pixels with 3 lights, but only "
    );
    assert!(r.stderr.starts_with(&expected), "{}", r.stderr);
    assert!(
        r.stderr
            .ends_with(" GiB) are available; lower --width/--height or drop --aov\n"),
        "{}",
        r.stderr
    );
    assert!(!out.exists() && !aov.exists(), "nothing was rendered");
}

#[test]
fn cast_mode_terms_write_black_reflected_and_refracted_images() {
    let dir = TempDir::new("film-cast-terms");
    let out = dir.path("c.png");
    let prefix = dir.path("c");
    let run = |mode: &str| {
        let r = feny(&[
            "render",
            repo().join("scenes/trace-showcase.ron").to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--terms",
            prefix.to_str().unwrap(),
            "--width",
            "40",
            "--height",
            "24",
            "-q",
            "--mode",
            mode,
        ]);
        assert!(r.status.success(), "{}", r.stderr);
        let read = |name: &str| {
            feny::film::png_out::read_rgb8(&dir.path(&format!("c.{name}.png"))).expect(name)
        };
        (read("reflected"), read("diffuse"))
    };
    let ((w, h, reflected), (_, _, diffuse)) = run("cast");
    assert_eq!((w, h), (40, 24));
    assert!(
        reflected.iter().all(|&b| b == 0),
        "nothing is reflected in ray casting"
    );
    assert!(diffuse.iter().any(|&b| b > 0));
    let (traced, _) = run("trace");
    assert!(
        traced.2.iter().any(|&b| b > 0),
        "the mirrors reflect when tracing"
    );
}
