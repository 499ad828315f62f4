//! The animated PNG preview of a rendered range: each frame read back and shrunk with the
//! `image` crate, then written as one APNG.

use std::path::Path;

use image::RgbImage;

use crate::anim::FrameRange;
use crate::error::{Error, Result};

use super::{frame_path, missing_frames};

/// Writes an animated PNG (APNG, which browsers play) of the range's frames, read back from
/// the files of `pattern`, each shrunk by an integer factor (averaging blocks of pixels) to at
/// most `max_width` pixels wide, played at `fps`. Returns the number of frames, or the frames
/// that are missing (e.g. still being rendered by other shards), in which case nothing is
/// written. Only the shrunk frames are kept in memory.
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

    // Read and shrink each frame; all must have the first one's size
    let mut first_size = None;
    let mut frames = Vec::with_capacity(range.len() as usize);
    for f in range.start..range.end {
        let path = frame_path(pattern, f);
        let image = image::open(&path)
            .map_err(|e| {
                let e = std::io::Error::other(e);
                Error::io(&path, "cannot read a frame for the preview", e)
            })?
            .into_rgb8();
        let size = image.dimensions();
        if *first_size.get_or_insert(size) != size {
            return Err(Error::Usage(
                "the frames differ in size; render them with the same --width/--height".into(),
            ));
        }
        frames.push(shrink(&image, max_width));
    }
    let Some(first) = frames.first() else {
        return Ok(Ok(0));
    };
    let (pw, ph) = first.dimensions();

    // Write them as one APNG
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
        for small in &frames {
            writer
                .write_image_data(small.as_raw())
                .map_err(std::io::Error::other)?;
        }
        writer.finish().map_err(std::io::Error::other)
    })?;
    Ok(Ok(count))
}

/// The image shrunk by the smallest integer factor that makes it at most `max_width` wide,
/// each output pixel the mean of its block.
fn shrink(image: &RgbImage, max_width: u32) -> RgbImage {
    let (w, h) = image.dimensions();
    let factor = w.div_ceil(max_width.max(1)).max(1);
    if factor == 1 {
        return image.clone();
    }
    image::imageops::thumbnail(image, (w / factor).max(1), (h / factor).max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shrinking_averages_blocks_by_an_integer_factor() {
        // 4×2 pixels: a black and a white 2×2 block side by side, shrunk to 2 wide.
        let image = RgbImage::from_fn(4, 2, |x, _| {
            if x < 2 {
                image::Rgb([0, 0, 0])
            } else {
                image::Rgb([255, 255, 255])
            }
        });
        let small = shrink(&image, 2);
        assert_eq!(small.dimensions(), (2, 1));
        assert_eq!(small.get_pixel(0, 0).0, [0, 0, 0]);
        assert_eq!(small.get_pixel(1, 0).0, [255, 255, 255]);
        // A checkerboard averages to mid grey; a narrow enough image is kept as it is.
        let checker = RgbImage::from_fn(2, 2, |x, y| image::Rgb([((x + y) % 2 * 255) as u8; 3]));
        let grey = shrink(&checker, 1).get_pixel(0, 0).0[0];
        assert!((127..=128).contains(&grey), "{grey}");
        assert_eq!(shrink(&checker, 2), checker);
    }
}
