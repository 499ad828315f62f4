//! The animated PNG preview of a rendered range.

use std::path::Path;

use crate::anim::FrameRange;
use crate::error::{Error, Result};

use super::{frame_path, missing_frames};

/// Writes an animated PNG (APNG, which browsers play) of the range's frames, read back from
/// the files of `pattern`, each shrunk by an integer factor to at most `max_width` pixels
/// wide, played at `fps`. Returns the number of frames, or the frames that are missing
/// (e.g. still being rendered by other shards), in which case nothing is written.
pub fn write_preview(
    pattern: &Path,
    range: FrameRange,
    fps: f32,
    max_width: u32,
    out: &Path,
) -> Result<std::result::Result<usize, Vec<u32>>> {
    let missing = missing_frames(pattern, range);
    if !missing.is_empty() {
        return Ok(Err(missing));
    }
    let mut frames = Vec::with_capacity(range.len() as usize);
    for f in range.start..range.end {
        let path = frame_path(pattern, f);
        let (w, h, rgb) = crate::film::png_out::read_rgb8(&path)
            .map_err(|e| Error::io(&path, "cannot read a frame for the preview", e))?;
        frames.push((w, h, rgb));
    }
    let (w, h) = (frames[0].0, frames[0].1);
    if frames.iter().any(|f| (f.0, f.1) != (w, h)) {
        return Err(Error::Usage(
            "the frames differ in size; render them with the same --width/--height".into(),
        ));
    }
    let factor = w.div_ceil(max_width.max(1)).max(1);
    let (pw, ph) = ((w / factor).max(1), (h / factor).max(1));
    let delay_ms = (1000.0 / f64::from(fps)).round().clamp(1.0, 65535.0) as u16;
    let count = frames.len();
    crate::film::atomic::write_file(out, |file| {
        let mut encoder = png::Encoder::new(file, pw, ph);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder
            .set_animated(count as u32, 0)
            .map_err(std::io::Error::other)?;
        encoder
            .set_frame_delay(delay_ms, 1000)
            .map_err(std::io::Error::other)?;
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        for (_, _, rgb) in &frames {
            let small = shrink(rgb, w, factor, pw, ph);
            writer
                .write_image_data(&small)
                .map_err(std::io::Error::other)?;
        }
        writer.finish().map_err(std::io::Error::other)
    })?;
    Ok(Ok(count))
}

/// Box-filters 8-bit RGB by an integer factor.
fn shrink(rgb: &[u8], width: u32, factor: u32, pw: u32, ph: u32) -> Vec<u8> {
    if factor == 1 {
        return rgb.to_vec();
    }
    let mut out = Vec::with_capacity((pw * ph * 3) as usize);
    let n = factor * factor;
    for y in 0..ph {
        for x in 0..pw {
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..factor {
                    for dx in 0..factor {
                        let i = (((y * factor + dy) * width + x * factor + dx) * 3 + c) as usize;
                        sum += u32::from(rgb[i]);
                    }
                }
                out.push(((sum + n / 2) / n) as u8);
            }
        }
    }
    out
}
