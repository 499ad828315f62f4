//! Multi-layer OpenEXR output of every buffer of a [`Film`], and a reader of that layout.
//!
//! One single-part, scan-line EXR file, 32-bit float everywhere (lossless ZIP compression), so
//! the values are exactly those the renderer computed. Channels (OpenEXR "layers" are the part
//! of a channel name before its last dot):
//!
//! | channels | content |
//! |---|---|
//! | `R`, `G`, `B` | the image: the sum of every term slot |
//! | `background.R/G/B` | rays that left the scene (incl. via reflections/refractions) |
//! | `emission.R/G/B` | `k_e` |
//! | `ambient.R/G/B` | global ambient `k_a * I_ga` only |
//! | `<light>.ambient.R/G/B` | `f_att · s · k_a * I_la` of one light |
//! | `<light>.diffuse.R/G/B` | `f_att · s · v · k_d * I_ld · max(0, n·L)` |
//! | `<light>.specular.R/G/B` | `f_att · s · v · k_s * I_ls · spec` |
//! | `reflected.R/G/B`, `refracted.R/G/B` | share that arrived through the first reflection / refraction (already inside the terms above; not to be added again) |
//! | `depth.Z` | distance from the eye to the first hit, `+∞` on a miss |
//! | `normal.X/Y/Z` | first-hit shading normal (world space) |
//! | `albedo.R/G/B` | first-hit `k_d` |
//! | `object.id` | 32-bit unsigned entity index in the scene file, `4294967295` on a miss |
//!
//! `background + emission + ambient + Σ_lights (ambient + diffuse + specular) = RGB`.
//!
//! Light names come from the `Name` components, made unique and valid as channel names by
//! [`channel_light_names`]. The header attribute `feny.lights` (a text vector) lists them in
//! the renderer's slot order, and `feny.encoding` records the scene's 8-bit encoding, so
//! `feny relight` can recombine the file exactly as the renderer summed it.

use std::collections::HashSet;
use std::path::Path;

use exr::prelude::{
    AnyChannel, AnyChannels, AttributeValue, Encoding as ExrEncoding, FlatSamples, Image, Layer,
    LayerAttributes, ReadChannels, ReadLayers, Text, WritableImage,
};
use glam::Vec3;

use super::Film;
use super::atomic::OutputSet;
use crate::error::{Error, Result};
use crate::scene::Encoding;
use crate::slots::{self, LightTerm};

/// The three per-light terms, in slot order, as they appear in channel names.
pub const LIGHT_TERMS: [(&str, LightTerm); 3] = [
    ("ambient", LightTerm::Ambient),
    ("diffuse", LightTerm::Diffuse),
    ("specular", LightTerm::Specular),
];

/// Header attribute listing the light names in slot order.
pub const LIGHTS_ATTRIBUTE: &str = "feny.lights";
/// Header attribute naming the 8-bit encoding of the scene (`Direct` or `Srgb`).
pub const ENCODING_ATTRIBUTE: &str = "feny.encoding";

/// The longest light name kept (bytes), so that `<light>.specular.R` fits OpenEXR's 255-byte
/// limit on channel names.
const MAX_LIGHT_NAME: usize = 200;

/// Light names made usable as channel prefixes: an empty name becomes `light<N>` (its slot), a
/// NUL byte becomes `_`, an over-long name is cut at `MAX_LIGHT_NAME` (200) bytes, and a name
/// already taken by an earlier light gets `#2`, `#3`, … appended, so every light has its own
/// channels and `--light NAME=…` always means one light. Dots are kept: channel names are
/// split at their last two dots, so `desk.lamp.diffuse.R` is light `desk.lamp`.
pub fn channel_light_names(names: &[String]) -> Vec<String> {
    let mut taken = HashSet::new();
    let mut out = Vec::with_capacity(names.len());
    for (slot, name) in names.iter().enumerate() {
        let mut base: String = name.replace('\0', "_");
        if base.is_empty() {
            base = format!("light{slot}");
        }
        if base.len() > MAX_LIGHT_NAME {
            let mut cut = MAX_LIGHT_NAME;
            while !base.is_char_boundary(cut) {
                cut -= 1;
            }
            base.truncate(cut);
        }
        let mut unique = base.clone();
        let mut k = 2;
        while !taken.insert(unique.clone()) {
            unique = format!("{base}#{k}");
            k += 1;
        }
        out.push(unique);
    }
    out
}

/// A name as EXR text: its UTF-8 bytes (OpenEXR stores names as byte strings; UTF-8 is what
/// OpenEXR and OpenImageIO expect).
fn text(s: &str) -> Text {
    Text::from_slice_unchecked(s.as_bytes())
}

fn channel(name: &str, values: Vec<f32>) -> AnyChannel<FlatSamples> {
    AnyChannel::new(text(name), FlatSamples::F32(values))
}

/// Three channels `<prefix>.R/G/B` (or `R/G/B` for an empty prefix) of an RGB buffer.
fn rgb_channels(
    out: &mut Vec<AnyChannel<FlatSamples>>,
    prefix: &str,
    pixels: &[Vec3],
    suffixes: [&str; 3],
) {
    for (axis, suffix) in suffixes.iter().enumerate() {
        let name = if prefix.is_empty() {
            (*suffix).to_string()
        } else {
            format!("{prefix}.{suffix}")
        };
        out.push(channel(&name, pixels.iter().map(|p| p[axis]).collect()));
    }
}

const RGB: [&str; 3] = ["R", "G", "B"];
const XYZ: [&str; 3] = ["X", "Y", "Z"];

/// Every channel of the film, unsorted, with the light names used.
fn film_channels(film: &Film) -> (Vec<AnyChannel<FlatSamples>>, Vec<String>) {
    let lights = channel_light_names(&film.light_names);
    let mut channels = Vec::with_capacity(3 * film.slots() + 20);
    rgb_channels(&mut channels, "", &film.beauty(), RGB);
    rgb_channels(
        &mut channels,
        "background",
        film.slot(slots::BACKGROUND),
        RGB,
    );
    rgb_channels(&mut channels, "emission", film.slot(slots::EMISSION), RGB);
    rgb_channels(
        &mut channels,
        "ambient",
        film.slot(slots::GLOBAL_AMBIENT),
        RGB,
    );
    for (l, light) in lights.iter().enumerate() {
        for (term, t) in LIGHT_TERMS {
            rgb_channels(
                &mut channels,
                &format!("{light}.{term}"),
                film.slot(slots::light_slot(l, t)),
                RGB,
            );
        }
    }
    rgb_channels(&mut channels, "reflected", &film.reflected, RGB);
    rgb_channels(&mut channels, "refracted", &film.refracted, RGB);
    channels.push(channel("depth.Z", film.depth.clone()));
    rgb_channels(&mut channels, "normal", &film.normal, XYZ);
    rgb_channels(&mut channels, "albedo", &film.albedo, RGB);
    channels.push(AnyChannel::new(
        text("object.id"),
        FlatSamples::U32(film.object.clone()),
    ));
    (channels, lights)
}

/// The lossless compression of an AOV file (all keep every float bit).
///
/// Measured on the trace showcase at 1920×1080 (53 channels, 2 busy cores): `none` writes
/// 440 MB in about 1 s, `rle` 195 MB in 2.6 s, `zip` 94 MB in 7 s, `piz` 88 MB in 6.5 s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum AovCompression {
    /// No compression: the fastest to write and read, the largest.
    None,
    /// Run-length: fast; only runs of equal values (black or empty buffers) shrink.
    Rle,
    /// Deflate over 16 scan lines (OpenEXR's ZIP): compact and standard; the default.
    #[default]
    Zip,
    /// Wavelet + Huffman (OpenEXR's PIZ): the smallest, slow to read.
    Piz,
}

impl AovCompression {
    fn encoding(self) -> ExrEncoding {
        use exr::prelude::{Blocks, Compression, LineOrder};
        let compression = match self {
            AovCompression::None => Compression::Uncompressed,
            AovCompression::Rle => Compression::RLE,
            AovCompression::Zip => Compression::ZIP16,
            AovCompression::Piz => Compression::PIZ,
        };
        ExrEncoding {
            compression,
            blocks: Blocks::ScanLines,
            line_order: LineOrder::Increasing,
        }
    }
}

/// Writes every buffer of `film` as one multi-layer EXR at `path` with ZIP compression,
/// atomically (temporary file, then rename: `path` is either untouched or complete).
pub fn write_aov(path: &Path, film: &Film, encoding: Encoding) -> Result<()> {
    write_aov_with(path, film, encoding, AovCompression::default())
}

/// [`write_aov`] with a chosen compression.
pub fn write_aov_with(
    path: &Path,
    film: &Film,
    encoding: Encoding,
    compression: AovCompression,
) -> Result<()> {
    let mut outputs = OutputSet::new();
    write_aov_into(&mut outputs, path, film, encoding, compression)?;
    outputs.commit()
}

/// Stages the AOV file of `film` at `path` in `outputs` (it appears with the run's other
/// outputs, at [`OutputSet::commit`]).
pub fn write_aov_into(
    outputs: &mut OutputSet,
    path: &Path,
    film: &Film,
    encoding: Encoding,
    compression: AovCompression,
) -> Result<()> {
    let (channels, lights) = film_channels(film);
    // The two feny attributes go in two different maps: the EXR crate keeps attributes in hash
    // maps and writes each map in its (per-run random) order, so two attributes in one map
    // would make the bytes differ between runs. It writes the layer's map, then the image's.
    let mut attributes = LayerAttributes::default();
    // OpenEXR forbids an empty text vector: a scene without lights has no list (and readers
    // then find no `<light>.diffuse.R` channel either).
    if !lights.is_empty() {
        attributes.other.insert(
            text(LIGHTS_ATTRIBUTE),
            AttributeValue::TextVector(lights.iter().map(|l| text(l)).collect()),
        );
    }
    attributes.software_name = Some(text(concat!("feny ", env!("CARGO_PKG_VERSION"))));
    let layer = Layer::new(
        (film.width as usize, film.height as usize),
        attributes,
        compression.encoding(),
        AnyChannels::sort(channels.into()),
    );
    let mut image = Image::from_layer(layer);
    image.attributes.other.insert(
        text(ENCODING_ATTRIBUTE),
        AttributeValue::Text(text(match encoding {
            Encoding::Direct => "Direct",
            Encoding::Srgb => "Srgb",
        })),
    );
    outputs.write(path, |w| {
        image
            .write()
            .to_buffered(&mut *w)
            .map_err(std::io::Error::other)
    })
}

/// A feny AOV file read back: every buffer as a [`Film`], plus what the header recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct AovFile {
    /// The buffers; `light_names` are the names used in the channels.
    pub film: Film,
    /// The `R, G, B` channels as stored (equal to `film.beauty()` to float rounding).
    pub beauty: Vec<Vec3>,
    /// The scene's 8-bit encoding (`Direct` if the file does not say).
    pub encoding: Encoding,
}

fn not_feny(path: &Path, what: String) -> Error {
    Error::File {
        path: path.to_path_buf(),
        message: format!("not a feny AOV file: {what} (write one with `feny render … --aov`)"),
    }
}

fn read_error(path: &Path, e: exr::error::Error) -> Error {
    match e {
        exr::error::Error::Io(io) => Error::io(path, "cannot read the EXR file", io),
        other => Error::File {
            path: path.to_path_buf(),
            message: format!("cannot read the EXR file: {other}"),
        },
    }
}

/// What the header of an AOV file promises, checked against the file before any pixel is
/// decoded.
struct CheckedHeader {
    light_names: Vec<String>,
}

/// Output bytes per input byte that a compression can reach at most: deflate (ZIP) at most
/// about 1032:1, EXR's RLE 128 bytes from 2, none 1:1. The others (PIZ's Huffman coder with
/// its run-length codes, PXR24's deflate of 24-bit floats, B44, DWA) get a generous 4096:1,
/// which still ties the decoded size to the file's.
fn max_expansion(compression: exr::compression::Compression) -> u64 {
    use exr::compression::Compression as C;
    match compression {
        C::Uncompressed => 1,
        C::RLE => 64,
        C::ZIP1 | C::ZIP16 => 1032,
        _ => 4096,
    }
}

/// Reads and checks the header of an AOV file: a regular file; its light names (the
/// `feny.lights` attribute, else every `<light>.diffuse.R` channel) each with the nine
/// channels of its terms; decoded pixels no larger than the file's compression can expand
/// to; the decoded channels and the film fitting in the memory that is available.
fn check_header(path: &Path, file: impl std::io::Read, file_size: u64) -> Result<CheckedHeader> {
    let meta =
        exr::meta::MetaData::read_from_buffered(file, false).map_err(|e| read_error(path, e))?;
    let header = meta
        .headers
        .first()
        .ok_or_else(|| not_feny(path, "no image part".into()))?;
    let channel_names: HashSet<String> = header
        .channels
        .list
        .iter()
        .map(|c| String::from_utf8_lossy(c.name.as_slice()).into_owned())
        .collect();
    let light_names: Vec<String> = match header.own_attributes.other.get(&text(LIGHTS_ATTRIBUTE)) {
        Some(AttributeValue::TextVector(names)) => names
            .iter()
            .map(|t| String::from_utf8_lossy(t.as_slice()).into_owned())
            .collect(),
        _ => {
            let mut names: Vec<String> = channel_names
                .iter()
                .filter_map(|c| c.strip_suffix(".diffuse.R").map(str::to_string))
                .collect();
            names.sort();
            names
        }
    };
    // Every listed light must have its channels: a header cannot make us allocate term
    // buffers for lights the file does not hold.
    for light in &light_names {
        for (term, _) in LIGHT_TERMS {
            for c in RGB {
                let name = format!("{light}.{term}.{c}");
                if !channel_names.contains(&name) {
                    return Err(not_feny(
                        path,
                        format!(
                            "the header lists {} light(s), but light `{light}` has no channel `{name}`",
                            light_names.len()
                        ),
                    ));
                }
            }
        }
    }
    let (width, height) = (header.layer_size.0 as u64, header.layer_size.1 as u64);
    let pixels = width.saturating_mul(height);
    let decoded: u64 = header
        .channels
        .list
        .iter()
        .map(|c| u64::from(c.sample_type.bytes_per_sample() as u32))
        .sum::<u64>()
        .saturating_mul(pixels);
    if decoded
        > file_size
            .saturating_mul(max_expansion(header.compression))
            .saturating_add(1 << 16)
    {
        return Err(not_feny(
            path,
            format!(
                "its header promises {width} × {height} pixels, {decoded} bytes of channels, but the {file_size}-byte file cannot hold that much with {:?} compression",
                header.compression
            ),
        ));
    }
    // The decoded channels, plus the film built from them (12 bytes per pixel per buffer).
    let buffers = slots::slot_count(light_names.len()) as u64 + 6;
    let needed = decoded.saturating_add(pixels.saturating_mul(12).saturating_mul(buffers));
    if let Some(available) = crate::procfs::available_memory()
        && needed > available
    {
        return Err(not_feny(
            path,
            format!(
                "reading its {width} × {height} pixels needs {needed} bytes of memory, more than the {available} available"
            ),
        ));
    }
    Ok(CheckedHeader { light_names })
}

/// The light names of an AOV file from its header alone (fast: no pixels are read), in slot
/// order: the `feny.lights` attribute, else every `<light>.diffuse.R` channel.
pub fn read_aov_light_names(path: &Path) -> Result<Vec<String>> {
    // The header alone: the file is checked as `read_input_file` would, but not read whole.
    let meta =
        std::fs::metadata(path).map_err(|e| Error::io(path, "cannot read the EXR file", e))?;
    if !meta.is_file() {
        return Err(not_feny(path, "not a regular file".into()));
    }
    let file =
        std::fs::File::open(path).map_err(|e| Error::io(path, "cannot read the EXR file", e))?;
    Ok(check_header(path, std::io::BufReader::new(file), meta.len())?.light_names)
}

/// The largest EXR file `feny relight` reads (bytes).
pub const MAX_EXR_BYTES: u64 = 16 << 30;

/// An EXR file's bytes: a regular file of at most [`MAX_EXR_BYTES`], or an error.
fn read_exr_file(path: &Path) -> Result<Vec<u8>> {
    crate::error::read_input_file(path, "EXR file", MAX_EXR_BYTES)
}

/// Reads an EXR written by [`write_aov`]. Other EXR files are refused with a message naming
/// the first missing channel.
pub fn read_aov(path: &Path) -> Result<AovFile> {
    read_aov_bytes(path, &read_exr_file(path)?)
}

/// [`read_aov`] of a file's bytes; `path` names it in messages.
pub fn read_aov_bytes(path: &Path, bytes: &[u8]) -> Result<AovFile> {
    check_header(path, bytes, bytes.len() as u64)?;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| read_error(path, e))?;
    let layer = &image.layer_data;
    let (width, height) = (layer.size.0, layer.size.1);
    let pixels = width * height;
    let channels: Vec<(String, &FlatSamples)> = layer
        .channel_data
        .list
        .iter()
        .map(|c| {
            (
                String::from_utf8_lossy(c.name.as_slice()).into_owned(),
                &c.sample_data,
            )
        })
        .collect();
    let find = |name: &str| channels.iter().find(|(n, _)| n == name).map(|(_, s)| *s);
    // A channel's values as f32, borrowed when stored as f32 (feny's files), else converted.
    let floats = |name: &str| -> Result<std::borrow::Cow<'_, [f32]>> {
        let samples = find(name).ok_or_else(|| not_feny(path, format!("no channel `{name}`")))?;
        Ok(match samples {
            FlatSamples::F32(v) => std::borrow::Cow::Borrowed(v.as_slice()),
            other => std::borrow::Cow::Owned(other.values_as_f32().collect()),
        })
    };
    let rgb = |prefix: &str, suffixes: [&str; 3]| -> Result<Vec<Vec3>> {
        let name = |s: &str| {
            if prefix.is_empty() {
                s.to_string()
            } else {
                format!("{prefix}.{s}")
            }
        };
        let (x, y, z) = (
            floats(&name(suffixes[0]))?,
            floats(&name(suffixes[1]))?,
            floats(&name(suffixes[2]))?,
        );
        Ok((0..pixels).map(|i| Vec3::new(x[i], y[i], z[i])).collect())
    };

    let other = &layer.attributes.other;
    let light_names: Vec<String> = match other.get(&text(LIGHTS_ATTRIBUTE)) {
        Some(AttributeValue::TextVector(names)) => names
            .iter()
            .map(|t| String::from_utf8_lossy(t.as_slice()).into_owned())
            .collect(),
        _ => {
            // No list (e.g. the file went through another tool): every `<x>.diffuse.R`
            // channel names a light, in channel (alphabetical) order.
            channels
                .iter()
                .filter_map(|(n, _)| n.strip_suffix(".diffuse.R").map(str::to_string))
                .collect()
        }
    };
    let encoding = match other.get(&text(ENCODING_ATTRIBUTE)) {
        Some(AttributeValue::Text(t)) if t.as_slice() == b"Srgb" => Encoding::Srgb,
        _ => Encoding::Direct,
    };
    let (w32, h32) = (
        u32::try_from(width).map_err(|_| not_feny(path, "image too wide".into()))?,
        u32::try_from(height).map_err(|_| not_feny(path, "image too tall".into()))?,
    );
    let mut film = Film::new(w32, h32, light_names.clone());
    let set_slot = |film: &mut Film, slot: usize, values: Vec<Vec3>| {
        film.terms[slot * pixels..(slot + 1) * pixels].copy_from_slice(&values);
    };
    set_slot(&mut film, slots::BACKGROUND, rgb("background", RGB)?);
    set_slot(&mut film, slots::EMISSION, rgb("emission", RGB)?);
    set_slot(&mut film, slots::GLOBAL_AMBIENT, rgb("ambient", RGB)?);
    for (l, light) in light_names.iter().enumerate() {
        for (term, t) in LIGHT_TERMS {
            set_slot(
                &mut film,
                slots::light_slot(l, t),
                rgb(&format!("{light}.{term}"), RGB)?,
            );
        }
    }
    film.reflected = rgb("reflected", RGB)?;
    film.refracted = rgb("refracted", RGB)?;
    film.depth = floats("depth.Z")?.into_owned();
    film.normal = rgb("normal", XYZ)?;
    film.albedo = rgb("albedo", RGB)?;
    film.object = match find("object.id") {
        Some(FlatSamples::U32(ids)) => ids.clone(),
        Some(other) => other.values_as_f32().map(|v| v as u32).collect(),
        None => return Err(not_feny(path, "no channel `object.id`".into())),
    };
    let beauty = rgb("", RGB)?;
    Ok(AovFile {
        film,
        beauty,
        encoding,
    })
}
