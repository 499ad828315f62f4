//! PNG output (8-bit RGB), written atomically, whole or as a stream of rows.

use std::path::Path;

use glam::Vec3;

use super::atomic::OutputSet;
use super::encode_rgb8;
use crate::error::Result;
use crate::scene::Encoding;

/// Writes a linear RGB buffer as an 8-bit PNG, atomically (a one-output [`OutputSet`]).
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
    encoding: Encoding,
) -> Result<()> {
    let mut outputs = OutputSet::new();
    write_png_into(&mut outputs, path, width, height, pixels, encoding)?;
    outputs.commit()
}

/// Size of the PNG's image-data chunks when streaming.
const STREAM_CHUNK: usize = 1 << 18;

/// Writes an 8-bit RGB PNG into any [`Write`](std::io::Write) (such as a temporary file that is
/// renamed into place when complete) row by row, so an image never has to be held whole:
/// `fill` gets a function that takes whole rows (`3 · width` bytes each), top to bottom. Fails
/// if `fill` writes fewer rows than the image has.
pub fn write_rows<W: std::io::Write + Send, T>(
    out: W,
    width: u32,
    height: u32,
    fill: impl FnOnce(&mut (dyn FnMut(&[u8]) -> std::io::Result<()> + Send)) -> std::io::Result<T>,
) -> std::io::Result<T> {
    let mut encoder = png::Encoder::new(out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // fdeflate: several times faster than the default level, for files a few percent larger
    // (the encoder thread otherwise costs 10–15 % of a 1080p render's CPU time).
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
    let mut stream = writer
        .stream_writer_with_size(STREAM_CHUNK)
        .map_err(std::io::Error::other)?;
    let result = fill(&mut |rows: &[u8]| std::io::Write::write_all(&mut stream, rows))?;
    stream.finish().map_err(std::io::Error::other)?;
    writer.finish().map_err(std::io::Error::other)?;
    Ok(result)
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
    write_rgb8_into(outputs, path, width, height, &bytes)
}

/// Stages 8-bit RGB bytes as a PNG at `path` in `outputs`.
pub fn write_rgb8_into(
    outputs: &mut OutputSet,
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[u8],
) -> Result<()> {
    outputs.write(path, |w| write_rows(w, width, height, |rows| rows(rgb)))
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
