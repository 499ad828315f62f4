//! Stage 6: term buffers → image files.
//!
//! A [`Film`] holds one linear float buffer per term slot (see `shade`), plus the path split
//! (reflected, refracted) and the AOVs (depth, normal, albedo, object id). The beauty image is
//! computed as the sum of the slots, in slot order, at output time, so the image and its terms
//! can never disagree.
//!
//! Which buffers a film holds is decided by the outputs asked for ([`FilmSpec`]): a plain PNG
//! needs none of them (its rows stream to the encoder while the frame renders), `--terms` the
//! term slots, `--aov` every buffer. A buffer that is not asked for is an empty `Vec`.

pub mod atomic;
pub mod exr;
pub mod output;
pub mod png_out;

use glam::Vec3;

use crate::scene::Encoding;
use crate::slots::{self, LightTerm};

/// All buffers of one rendered frame, row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Film {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Light names, by light slot.
    pub light_names: Vec<String>,
    /// Slot-major term buffers: slot `s` is `terms[s * pixels .. (s + 1) * pixels]`.
    pub terms: Vec<Vec3>,
    /// Light that arrived through the first reflection.
    pub reflected: Vec<Vec3>,
    /// Light that arrived through the first refraction.
    pub refracted: Vec<Vec3>,
    /// Distance from the eye to the first hit (first sample; `+∞` on a miss).
    pub depth: Vec<f32>,
    /// First-hit shading normal, averaged over samples.
    pub normal: Vec<Vec3>,
    /// First-hit `k_d`, averaged over samples.
    pub albedo: Vec<Vec3>,
    /// First-hit entity index (first sample; `u32::MAX` on a miss).
    pub object: Vec<u32>,
    /// The beauty image in linear float RGB, the sum of the slots (empty unless a [`FilmSpec`]
    /// asks for it: what a float output format such as EXR reads, without the slots).
    pub linear: Vec<Vec3>,
    /// The beauty image as 8-bit RGB in `rgb8_encoding` (empty unless a [`FilmSpec`] asks for
    /// it; a sequence keeps it so a writer thread can encode the frame while the next renders).
    pub rgb8: Vec<u8>,
    /// The encoding of `rgb8`.
    pub rgb8_encoding: Encoding,
}

/// Which full-frame buffers a render keeps, decided by the outputs asked for. Everything else
/// lives only in tile scratch while a tile is shaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FilmSpec {
    /// Every term slot (background, emission, global ambient, each light's three terms).
    pub terms: bool,
    /// The path split (reflected, refracted).
    pub split: bool,
    /// Depth, normal, albedo and object id.
    pub aovs: bool,
    /// The beauty image as linear float RGB (for `.exr` and `.hdr` output).
    pub linear: bool,
    /// The beauty image as encoded 8-bit RGB.
    pub rgb8: Option<Encoding>,
}

impl FilmSpec {
    /// No full-frame buffer at all: the beauty image only streams out in bands.
    pub const BEAUTY_STREAM: FilmSpec = FilmSpec {
        terms: false,
        split: false,
        aovs: false,
        linear: false,
        rgb8: None,
    };

    /// Every buffer: all term slots, the path split and the AOVs (what `--aov`, relighting and
    /// `feny watch` read).
    pub const fn all_terms() -> FilmSpec {
        FilmSpec {
            terms: true,
            split: true,
            aovs: true,
            linear: false,
            rgb8: None,
        }
    }

    /// Bytes of full-frame buffers per pixel for `lights` lights.
    pub fn bytes_per_pixel(&self, lights: usize) -> u64 {
        let vec3 = std::mem::size_of::<Vec3>() as u64;
        let mut bytes = 0;
        if self.terms {
            bytes += vec3 * slots::slot_count(lights) as u64;
        }
        if self.split {
            bytes += 2 * vec3;
        }
        if self.aovs {
            // depth (f32), normal, albedo, object id (u32)
            bytes += 4 + 2 * vec3 + 4;
        }
        if self.linear {
            bytes += vec3;
        }
        if self.rgb8.is_some() {
            bytes += 3;
        }
        bytes
    }

    /// Bytes of full-frame buffers of a `width`×`height` film with `lights` lights.
    pub fn bytes(&self, width: u32, height: u32, lights: usize) -> u64 {
        u64::from(width) * u64::from(height) * self.bytes_per_pixel(lights)
    }
}

/// The named, summed term images a user asks for (`--terms`), besides the per-light ones.
pub const COMPONENTS: [&str; 7] = [
    "background",
    "emission",
    "ambient",
    "diffuse",
    "specular",
    "reflected",
    "refracted",
];

impl Film {
    /// A black film with every buffer ([`FilmSpec::all_terms`]).
    pub fn new(width: u32, height: u32, light_names: Vec<String>) -> Film {
        Film::with_spec(width, height, light_names, &FilmSpec::all_terms())
    }

    /// A black film with the buffers `spec` asks for (the others empty).
    pub fn with_spec(width: u32, height: u32, light_names: Vec<String>, spec: &FilmSpec) -> Film {
        let pixels = width as usize * height as usize;
        let slots = slots::slot_count(light_names.len());
        let keep = |on: bool| if on { pixels } else { 0 };
        Film {
            width,
            height,
            light_names,
            terms: vec![Vec3::ZERO; keep(spec.terms) * slots],
            reflected: vec![Vec3::ZERO; keep(spec.split)],
            refracted: vec![Vec3::ZERO; keep(spec.split)],
            depth: vec![f32::INFINITY; keep(spec.aovs)],
            normal: vec![Vec3::ZERO; keep(spec.aovs)],
            albedo: vec![Vec3::ZERO; keep(spec.aovs)],
            object: vec![u32::MAX; keep(spec.aovs)],
            linear: vec![Vec3::ZERO; keep(spec.linear)],
            rgb8: vec![0; keep(spec.rgb8.is_some()) * 3],
            rgb8_encoding: spec.rgb8.unwrap_or(Encoding::Direct),
        }
    }

    /// Which buffers this film holds.
    pub fn spec(&self) -> FilmSpec {
        FilmSpec {
            terms: !self.terms.is_empty(),
            split: !self.reflected.is_empty(),
            aovs: !self.depth.is_empty(),
            linear: !self.linear.is_empty(),
            rgb8: (!self.rgb8.is_empty()).then_some(self.rgb8_encoding),
        }
    }

    /// Makes this film fit a frame of `width`×`height` with these lights and `spec`, reusing
    /// its buffers when they already fit (a sequence's frames then allocate nothing).
    pub fn fit(&mut self, width: u32, height: u32, light_names: &[String], spec: &FilmSpec) {
        if self.width != width
            || self.height != height
            || self.light_names.len() != light_names.len()
            || self.spec() != *spec
        {
            *self = Film::with_spec(width, height, light_names.to_vec(), spec);
        } else if self.light_names != light_names {
            self.light_names = light_names.to_vec();
        }
    }

    /// The beauty image as 8-bit RGB: the kept `rgb8` if it is in `encoding`, else encoded from
    /// the sum of the slots.
    pub fn beauty_rgb8(&self, encoding: Encoding) -> std::borrow::Cow<'_, [u8]> {
        if !self.rgb8.is_empty() && self.rgb8_encoding == encoding {
            std::borrow::Cow::Borrowed(&self.rgb8)
        } else {
            std::borrow::Cow::Owned(encode_rgb8(&self.beauty(), encoding))
        }
    }

    /// The beauty image in linear float RGB: the kept `linear` buffer, else the sum of the slots
    /// (the same values: both add the slots in slot order).
    pub fn beauty_linear(&self) -> std::borrow::Cow<'_, [Vec3]> {
        if self.linear.is_empty() {
            std::borrow::Cow::Owned(self.beauty())
        } else {
            std::borrow::Cow::Borrowed(&self.linear)
        }
    }

    /// Pixels per buffer.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Number of term slots.
    pub fn slots(&self) -> usize {
        self.terms.len() / self.pixels().max(1)
    }

    /// One slot's buffer.
    pub fn slot(&self, s: usize) -> &[Vec3] {
        let n = self.pixels();
        &self.terms[s * n..(s + 1) * n]
    }

    /// The image: the sum of every slot, in slot order.
    pub fn beauty(&self) -> Vec<Vec3> {
        self.sum_slots(0..self.slots())
    }

    /// The sum of the given slots, in the given order.
    pub fn sum_slots(&self, slots: impl IntoIterator<Item = usize> + Clone) -> Vec<Vec3> {
        let mut out = vec![Vec3::ZERO; self.pixels()];
        for s in slots {
            for (o, v) in out.iter_mut().zip(self.slot(s)) {
                *o += *v;
            }
        }
        out
    }

    /// A summed component by name (one of [`COMPONENTS`]), or a single light term
    /// `"<light>.<ambient|diffuse|specular>"`.
    pub fn component(&self, name: &str) -> Option<Vec<Vec3>> {
        let lights = 0..self.light_names.len();
        let per_light = |t: LightTerm| lights.clone().map(move |l| slots::light_slot(l, t));
        Some(match name {
            "background" => self.slot(slots::BACKGROUND).to_vec(),
            "emission" => self.slot(slots::EMISSION).to_vec(),
            "ambient" => self.sum_slots(
                std::iter::once(slots::GLOBAL_AMBIENT).chain(per_light(LightTerm::Ambient)),
            ),
            "diffuse" => self.sum_slots(per_light(LightTerm::Diffuse)),
            "specular" => self.sum_slots(per_light(LightTerm::Specular)),
            "reflected" => self.reflected.clone(),
            "refracted" => self.refracted.clone(),
            _ => {
                let (light, term) = name.rsplit_once('.')?;
                let l = self.light_names.iter().position(|n| n == light)?;
                let t = match term {
                    "ambient" => LightTerm::Ambient,
                    "diffuse" => LightTerm::Diffuse,
                    "specular" => LightTerm::Specular,
                    _ => return None,
                };
                self.slot(slots::light_slot(l, t)).to_vec()
            }
        })
    }
}

/// A linear value as an 8-bit channel: `round(clamp(c, 0, 1) · 255)`, after the sRGB curve if
/// asked for.
#[inline]
pub fn encode_channel(c: f32, encoding: Encoding) -> u8 {
    let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
    let c = match encoding {
        Encoding::Direct => c,
        Encoding::Srgb => {
            if c <= 0.003_130_8 {
                12.92 * c
            } else {
                1.055 * c.powf(1.0 / 2.4) - 0.055
            }
        }
    };
    (c * 255.0).round() as u8
}

/// A linear colour as 8-bit RGB (see [`encode_channel`]).
#[inline]
pub fn encode_pixel(p: Vec3, encoding: Encoding) -> [u8; 3] {
    p.to_array().map(|c| encode_channel(c, encoding))
}

/// An RGB buffer as 8-bit RGB bytes.
pub fn encode_rgb8(pixels: &[Vec3], encoding: Encoding) -> Vec<u8> {
    pixels
        .iter()
        .flat_map(|p| p.to_array().map(|c| encode_channel(c, encoding)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direct_encoding_rounds_and_clamps() {
        assert_eq!(encode_channel(0.5, Encoding::Direct), 128);
        assert_eq!(encode_channel(1.7, Encoding::Direct), 255);
        assert_eq!(encode_channel(-0.2, Encoding::Direct), 0);
        assert_eq!(encode_channel(f32::NAN, Encoding::Direct), 0);
        assert_eq!(encode_channel(0.5, Encoding::Srgb), 188);
    }
}
