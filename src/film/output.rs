//! The rendered image's file format, picked by the output's extension, and its writers
//! (through `image`, except PNG, which streams through `png_out` so a frame is never held).

use std::io::{Seek, Write};
use std::path::Path;

use glam::Vec3;
use image::ImageEncoder;

use crate::error::{Error, Result};

/// A format `-o` can write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// 8-bit RGB PNG, streamed row by row while the frame renders.
    Png,
    /// 8-bit baseline JPEG at quality [`JPEG_QUALITY`].
    Jpeg,
    /// 8-bit RGB BMP.
    Bmp,
    /// 8-bit RGB TGA (uncompressed).
    Tga,
    /// OpenEXR, linear 32-bit float RGB beauty (not clamped, no transfer curve).
    Exr,
    /// Radiance HDR (RGBE), linear float RGB beauty.
    Hdr,
}

/// The JPEG quality feny writes (1–100).
pub const JPEG_QUALITY: u8 = 92;

/// The extensions `-o` accepts, as listed in the error for any other.
pub const SUPPORTED: &str =
    ".png, .jpg or .jpeg, .bmp, .tga (8-bit, in the scene's encoding); .exr, .hdr (linear float)";

impl ImageFormat {
    /// The format of an output path, from its extension (case-insensitive). A path without an
    /// extension (`-`, `/dev/stdout`, a FIFO) is PNG; an unknown extension is an error listing
    /// the supported ones.
    pub fn from_path(path: &Path) -> Result<ImageFormat> {
        let Some(extension) = path.extension() else {
            return Ok(ImageFormat::Png);
        };
        let lower = extension.to_string_lossy().to_ascii_lowercase();
        Ok(match lower.as_str() {
            "png" => ImageFormat::Png,
            "jpg" | "jpeg" => ImageFormat::Jpeg,
            "bmp" => ImageFormat::Bmp,
            "tga" => ImageFormat::Tga,
            "exr" => ImageFormat::Exr,
            "hdr" => ImageFormat::Hdr,
            _ => {
                return Err(Error::Usage(format!(
                    "-o {}: feny cannot write `.{}` images; the supported extensions are {SUPPORTED}",
                    path.display(),
                    extension.to_string_lossy()
                )));
            }
        })
    }

    /// Whether the format holds linear float values (else 8-bit encoded ones).
    pub fn is_float(self) -> bool {
        matches!(self, ImageFormat::Exr | ImageFormat::Hdr)
    }

    /// Full-frame bytes the writer holds besides the film, per pixel: the encoded 8-bit frame
    /// (PNG streams and holds none), or the float bytes plus the encoder's copy (the float
    /// beauty itself is a film buffer, [`super::FilmSpec::linear`]).
    pub fn buffer_bytes_per_pixel(self) -> u64 {
        match self {
            ImageFormat::Png => 0,
            ImageFormat::Jpeg | ImageFormat::Bmp | ImageFormat::Tga => 3 + 3,
            ImageFormat::Exr | ImageFormat::Hdr => 12 + 16,
        }
    }
}

/// Writes a whole 8-bit RGB frame (`3 · width · height` bytes, row 0 at the top) in `format`,
/// which must be an 8-bit one other than PNG's stream (PNG is accepted too, written whole).
pub fn write_rgb8<W: Write + Seek + Send>(
    out: &mut W,
    format: ImageFormat,
    width: u32,
    height: u32,
    rgb: &[u8],
) -> std::io::Result<()> {
    let color = image::ExtendedColorType::Rgb8;
    let result = match format {
        ImageFormat::Png => {
            return super::png_out::write_rows(out, width, height, |rows| rows(rgb));
        }
        ImageFormat::Jpeg => image::codecs::jpeg::JpegEncoder::new_with_quality(out, JPEG_QUALITY)
            .write_image(rgb, width, height, color),
        ImageFormat::Bmp => {
            image::codecs::bmp::BmpEncoder::new(out).write_image(rgb, width, height, color)
        }
        ImageFormat::Tga => {
            image::codecs::tga::TgaEncoder::new(out).write_image(rgb, width, height, color)
        }
        ImageFormat::Exr | ImageFormat::Hdr => {
            let linear: Vec<Vec3> = rgb
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0].into(), p[1].into(), p[2].into()) / 255.0)
                .collect();
            return write_linear(out, format, width, height, &linear);
        }
    };
    result.map_err(std::io::Error::other)
}

/// Writes a linear RGB frame in a float `format` (values as they are: not clamped, no curve).
/// An 8-bit format gets the values encoded directly (`round(clamp(c, 0, 1) · 255)`).
pub fn write_linear<W: Write + Seek + Send>(
    out: &mut W,
    format: ImageFormat,
    width: u32,
    height: u32,
    pixels: &[Vec3],
) -> std::io::Result<()> {
    if !format.is_float() {
        let rgb = super::encode_rgb8(pixels, crate::scene::Encoding::Direct);
        return write_rgb8(out, format, width, height, &rgb);
    }
    // NaN never reaches a file: it would poison every filter that reads the image.
    let finite = |c: f32| if c.is_nan() { 0.0 } else { c };
    let color = image::ExtendedColorType::Rgb32F;
    let result = match format {
        ImageFormat::Exr => {
            let bytes: Vec<u8> = pixels
                .iter()
                .flat_map(|p| p.to_array())
                .flat_map(|c| finite(c).to_ne_bytes())
                .collect();
            image::codecs::openexr::OpenExrEncoder::new(out)
                .write_image(&bytes, width, height, color)
        }
        _ => {
            // Radiance RGBE holds no negative values.
            let rgb: Vec<image::Rgb<f32>> = pixels
                .iter()
                .map(|p| image::Rgb(p.to_array().map(|c| finite(c).max(0.0))))
                .collect();
            image::codecs::hdr::HdrEncoder::new(out).encode(&rgb, width as usize, height as usize)
        }
    };
    result.map_err(std::io::Error::other)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extensions_pick_formats_case_insensitively() {
        let f = |p: &str| ImageFormat::from_path(Path::new(p)).ok();
        assert_eq!(f("a.png"), Some(ImageFormat::Png));
        assert_eq!(f("a.PNG"), Some(ImageFormat::Png));
        assert_eq!(f("a.jpg"), Some(ImageFormat::Jpeg));
        assert_eq!(f("a.JPEG"), Some(ImageFormat::Jpeg));
        assert_eq!(f("a.exr"), Some(ImageFormat::Exr));
        assert_eq!(f("a.hdr"), Some(ImageFormat::Hdr));
        assert_eq!(f("a.bmp"), Some(ImageFormat::Bmp));
        assert_eq!(f("a.tga"), Some(ImageFormat::Tga));
        assert_eq!(f("-"), Some(ImageFormat::Png));
    }

    #[test]
    fn unknown_extension_lists_the_supported_ones() {
        let Err(e) = ImageFormat::from_path(Path::new("out/a.webp")) else {
            panic!("webp is not supported");
        };
        assert_eq!(
            e.to_string(),
            "-o out/a.webp: feny cannot write `.webp` images; the supported extensions are \
             .png, .jpg or .jpeg, .bmp, .tga (8-bit, in the scene's encoding); .exr, .hdr (linear float)"
        );
    }
}
