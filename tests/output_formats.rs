//! `-o` picks the image format from its extension: each format, written by the real binary,
//! is read back (through `image`'s readers and the OpenEXR reader) and compared with the
//! streamed PNG of the same render.

mod common;

use common::{TempDir, feny};

/// A small scene with values inside (0, 1) and some above 1 (the bright highlight), in the
/// direct encoding.
const SCENE: &str = r#"(
    settings: (width: 24, height: 16),
    entities: [
        [Camera(eye: (0, 0, 4), target: (0, 0, 0))],
        [Sphere(radius: 1), Material(diffuse: (0.7, 0.3, 0.2), specular: (1, 1, 1), shininess: 8)],
        [PointLight(position: (2, 2, 4), diffuse: (1.5, 1.5, 1.5))],
    ],
)"#;

fn render(dir: &TempDir, name: &str) -> std::path::PathBuf {
    let scene = dir.write("s.ron", SCENE);
    let out = dir.path(name);
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-q",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "render {name}: {}", run.stderr);
    out
}

fn rgb8(path: &std::path::Path) -> image::RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("image reads {}: {e}", path.display()))
        .to_rgb8()
}

#[test]
fn lossless_8_bit_formats_hold_the_png_bytes() {
    let dir = TempDir::new("lossless-formats");
    let png = rgb8(&render(&dir, "a.png"));
    assert_eq!(png.dimensions(), (24, 16));
    // The image is not flat: a comparison with it means something.
    assert!(png.pixels().any(|p| p.0 != png.get_pixel(0, 0).0));
    for name in ["a.bmp", "a.tga", "a.PNG"] {
        let other = rgb8(&render(&dir, name));
        assert_eq!(other.dimensions(), png.dimensions(), "{name}");
        assert_eq!(
            other.as_raw(),
            png.as_raw(),
            "{name}: same bytes as the PNG"
        );
    }
}

#[test]
fn jpeg_is_a_jpeg_close_to_the_png() {
    let dir = TempDir::new("jpeg-format");
    let png = rgb8(&render(&dir, "a.png"));
    for name in ["a.jpg", "a.jpeg"] {
        let path = render(&dir, name);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..3], &[0xFF, 0xD8, 0xFF], "{name}: JPEG magic");
        let jpeg = rgb8(&path);
        assert_eq!(jpeg.dimensions(), png.dimensions());
        let mean_error: f64 = jpeg
            .as_raw()
            .iter()
            .zip(png.as_raw())
            .map(|(&a, &b)| f64::from(a.abs_diff(b)))
            .sum::<f64>()
            / png.as_raw().len() as f64;
        assert!(mean_error < 6.0, "{name}: mean error {mean_error}");
    }
}

#[test]
fn exr_holds_the_linear_beauty_that_encodes_to_the_png() {
    let dir = TempDir::new("exr-format");
    let png = rgb8(&render(&dir, "a.png"));
    let path = render(&dir, "a.exr");
    // Through the OpenEXR reader.
    let image = exr::prelude::read_first_rgba_layer_from_file(
        &path,
        |resolution, _| vec![[0f32; 3]; resolution.width() * resolution.height()],
        |pixels, position, (r, g, b, _a): (f32, f32, f32, f32)| {
            pixels[position.y() * 24 + position.x()] = [r, g, b];
        },
    )
    .expect("the exr crate reads it");
    let size = image.layer_data.size;
    assert_eq!((size.width(), size.height()), (24, 16));
    let linear = &image.layer_data.channel_data.pixels;
    // Float values, not clamped: the highlight is brighter than 1.
    assert!(linear.iter().flatten().any(|&c| c > 1.0));
    for (i, (value, bytes)) in linear.iter().zip(png.as_raw().chunks_exact(3)).enumerate() {
        for c in 0..3 {
            let encoded = feny::film::encode_channel(value[c], feny::scene::Encoding::Direct);
            assert_eq!(encoded, bytes[c], "pixel {i} channel {c}: {}", value[c]);
        }
    }
    // Through `image`'s reader: the same floats.
    let through_image = image::open(&path).expect("image reads it").to_rgb32f();
    for (a, b) in through_image.pixels().zip(linear) {
        assert_eq!(a.0, *b);
    }
}

#[test]
fn hdr_holds_linear_values_within_rgbe_precision() {
    let dir = TempDir::new("hdr-format");
    let exr = image::open(render(&dir, "a.exr")).unwrap().to_rgb32f();
    let hdr = image::open(render(&dir, "a.hdr"))
        .expect("image reads the Radiance file")
        .to_rgb32f();
    assert_eq!(hdr.dimensions(), exr.dimensions());
    for (a, b) in hdr.pixels().zip(exr.pixels()) {
        for c in 0..3 {
            // RGBE keeps 8 bits of mantissa per pixel's largest channel.
            let largest = b.0.iter().fold(0f32, |m, &x| m.max(x));
            assert!(
                (a.0[c] - b.0[c]).abs() <= largest / 128.0 + 1e-6,
                "{:?} vs {:?}",
                a.0,
                b.0
            );
        }
    }
}

#[test]
fn an_unknown_extension_is_refused_before_rendering() {
    let dir = TempDir::new("unknown-format");
    let scene = dir.write("s.ron", SCENE);
    let out = dir.path("a.webp");
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(1));
    assert_eq!(
        run.stderr,
        format!(
            "error: -o {}: feny cannot write `.webp` images; the supported extensions are \
             .png, .jpg or .jpeg, .bmp, .tga (8-bit, in the scene's encoding); .exr, .hdr (linear float)\n",
            out.display()
        )
    );
    assert!(dir.is_empty_but("s.ron"), "nothing written");
}

#[test]
fn a_frame_sequence_must_be_png() {
    let dir = TempDir::new("sequence-format");
    let scene = dir.write("s.ron", SCENE);
    let out = dir.path("f_##.jpg");
    let run = feny(&[
        "render",
        scene.to_str().unwrap(),
        "--frames",
        "0..2",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(1));
    assert!(
        run.stderr
            .contains("a frame sequence is written as PNG frames"),
        "{}",
        run.stderr
    );
}
