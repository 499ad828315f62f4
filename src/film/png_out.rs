//! PNG output (8-bit RGB), written atomically.

use std::path::Path;

use glam::Vec3;

use super::atomic::{self, OutputSet};
use super::encode_rgb8;
use crate::error::Result;
use crate::scene::Encoding;

/// Writes a linear RGB buffer as an 8-bit PNG.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
    encoding: Encoding,
) -> Result<()> {
    let bytes = encode_rgb8(pixels, encoding);
    write_rgb8(path, width, height, &bytes)
}

/// Writes 8-bit RGB bytes as a PNG.
pub fn write_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    atomic::write_file(path, |w| encode_rgb8_png(w, width, height, rgb))
}

/// Stages a linear RGB buffer as an 8-bit PNG at `path` in `outputs` (it appears with the
/// run's other outputs, at [`OutputSet::commit`]).
pub fn write_png_into(
    outputs: &mut OutputSet,
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
    encoding: Encoding,
) -> Result<()> {
    let bytes = encode_rgb8(pixels, encoding);
    outputs.write(path, |w| encode_rgb8_png(w, width, height, &bytes))
}

/// Encodes 8-bit RGB bytes as a PNG into `w`.
fn encode_rgb8_png(
    w: impl std::io::Write,
    width: u32,
    height: u32,
    rgb: &[u8],
) -> std::io::Result<()> {
    let mut encoder = png::Encoder::new(w, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
    writer
        .write_image_data(rgb)
        .map_err(std::io::Error::other)?;
    writer.finish().map_err(std::io::Error::other)
}

/// Reads an 8-bit RGB(A) PNG back (for tests and tools): `(width, height, rgb bytes)`.
pub fn read_rgb8(path: &Path) -> std::io::Result<(u32, u32, Vec<u8>)> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path)?));
    let mut reader = decoder.read_info().map_err(std::io::Error::other)?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader.next_frame(&mut buf).map_err(std::io::Error::other)?;
    buf.truncate(info.buffer_size());
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        other => {
            return Err(std::io::Error::other(format!(
                "unsupported PNG colour type {other:?}"
            )));
        }
    };
    Ok((info.width, info.height, rgb))
}
