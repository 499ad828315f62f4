//! Textures: image files read once each through `image`, and the ways scene and MTL files
//! name them.
//!
//! A material names a texture per coefficient (`ambient_map`, `diffuse_map`, `specular_map`,
//! and `alpha_map` for cut-outs); each map, once resolved, is a [`TextureBinding`]: an image of
//! the scene's [`TextureStore`] (each file read once, keyed by its canonical path) plus the UV
//! scale, offset and wrap mode that material uses it with.
//!
//! `Material` stays `Copy` for the hot path, so a map field holds only an index
//! ([`TextureSlot`]). While a scene file is parsed, each map written in it is recorded (file
//! name, options, which source file) in this thread's list of requests, and its slot is its
//! position in that list; [`resolve_requests`] then loads them in the same order, so slot `i`
//! is binding `i`. MTL maps are bound after them.

use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use glam::Vec2;
use serde::Deserialize;

use crate::error::{Diagnostic, Error, Result};

/// The largest texture file feny reads (bytes).
pub const MAX_TEXTURE_BYTES: u64 = 256 << 20;
/// The largest texture edge feny decodes (texels).
pub const MAX_TEXTURE_EDGE: u32 = 16384;

/// An image decoded to 8-bit RGBA, row 0 at the top (as stored in the file).
#[derive(Debug, Clone, PartialEq)]
pub struct TextureImage {
    /// The file, as resolved.
    pub path: PathBuf,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `width · height` texels, row-major. Values are the file's 8-bit values, undecoded:
    /// how they become coefficients depends on the scene's encoding (see `flat::texture`).
    pub texels: Vec<[u8; 4]>,
    /// Whether some texel has alpha below 128 (the image can cut a surface out).
    pub cuts_out: bool,
    /// Whether some texel has alpha below 255 (an alpha map then reads alpha, else red).
    pub has_alpha: bool,
    /// The mip pyramid, built the first time a scene with trilinear bindings is flattened
    /// (once per encoding; see `flat::texture`).
    pub mips: MipCache,
}

impl TextureImage {
    /// An image of `width · height` texels (row 0 at the top), with its alpha flags.
    pub fn new(path: PathBuf, width: u32, height: u32, texels: Vec<[u8; 4]>) -> TextureImage {
        let cuts_out = texels.iter().any(|t| t[3] < 128);
        let has_alpha = texels.iter().any(|t| t[3] < 255);
        TextureImage {
            path,
            width,
            height,
            texels,
            cuts_out,
            has_alpha,
            mips: MipCache::default(),
        }
    }
}

/// The coarser levels of one image's mip pyramid, as linear coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct MipLevel {
    /// Width in texels (at least 1).
    pub width: u32,
    /// Height in texels (at least 1).
    pub height: u32,
    /// Row-major texels: RGBA coefficients in [0, 1] times 65535, rounded.
    pub texels: Vec<[u16; 4]>,
}

/// An image's mip levels 1, 2, … (level 0 is the image itself), per scene encoding: built once
/// each, shared by every flat scene (and every frame) that uses the image.
#[derive(Debug, Clone, Default)]
pub struct MipCache {
    /// Indexed by encoding: `Direct`, `Srgb`.
    pub by_encoding: [OnceLock<Arc<Vec<MipLevel>>>; 2],
}

impl PartialEq for MipCache {
    /// A cache: always derived from the texels, so it never tells two images apart.
    fn eq(&self, _: &MipCache) -> bool {
        true
    }
}

/// How texture coordinates outside [0, 1] are brought back in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum Wrap {
    /// The image tiles: `u` and `u + 1` read the same texel. Default.
    #[default]
    Repeat,
    /// Coordinates are clamped to the edge texels.
    Clamp,
    /// The image tiles, every other copy flipped, so neighbouring copies meet seamlessly.
    Mirror,
}

/// How a texture is filtered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum Filter {
    /// Bilinear between the four nearest texels where the texture is magnified; where it is
    /// minified (a pixel's footprint covers more than a texel), trilinear in the mip pyramid,
    /// at the level of detail of the ray's footprint. Default.
    #[default]
    Trilinear,
    /// Always bilinear in the full-resolution image (aliases where minified).
    Bilinear,
}

/// A material's use of one image: `uv' = uv · scale + offset`, then `wrap`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextureBinding {
    /// Index into [`TextureStore::images`].
    pub image: u32,
    /// Multiplies the surface's texture coordinates (4 tiles the image 4 times).
    pub scale: Vec2,
    /// Added after scaling.
    pub offset: Vec2,
    /// See [`Wrap`].
    pub wrap: Wrap,
    /// See [`Filter`].
    pub filter: Filter,
}

/// Which binding a material coefficient reads, if any: an index into
/// [`TextureStore::bindings`] (during parsing, into this thread's requests; see the module
/// documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextureSlot(pub u32);

impl TextureSlot {
    /// No texture: the coefficient is the material's constant.
    pub const NONE: TextureSlot = TextureSlot(u32::MAX);

    /// The binding index, if there is a texture.
    pub fn get(self) -> Option<usize> {
        (self != TextureSlot::NONE).then_some(self.0 as usize)
    }
}

impl Default for TextureSlot {
    fn default() -> Self {
        TextureSlot::NONE
    }
}

/// Every texture of a scene: each file once, and each material's use of one.
#[derive(Debug, Clone, Default)]
pub struct TextureStore {
    /// Decoded images, each file once.
    pub images: Vec<Arc<TextureImage>>,
    /// Uses of the images by materials; [`TextureSlot`]s index this.
    pub bindings: Vec<TextureBinding>,
    /// Image index by canonical path.
    by_path: HashMap<PathBuf, u32>,
}

impl TextureStore {
    /// The image at `path`, read and decoded the first time it is asked for. The error is the
    /// reason alone (the caller locates it at the line that names the file).
    pub fn image(&mut self, path: &Path) -> std::result::Result<u32, String> {
        let key = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        if let Some(&i) = self.by_path.get(&key) {
            return Ok(i);
        }
        let image = read_image(path)?;
        let i = self.images.len() as u32;
        self.images.push(Arc::new(image));
        self.by_path.insert(key, i);
        Ok(i)
    }

    /// Adds a binding and returns its slot.
    pub fn bind(&mut self, binding: TextureBinding) -> TextureSlot {
        self.bindings.push(binding);
        TextureSlot((self.bindings.len() - 1) as u32)
    }

    /// The image a slot reads, if any.
    pub fn image_of(&self, slot: TextureSlot) -> Option<&TextureImage> {
        let b = self.bindings.get(slot.get()?)?;
        self.images.get(b.image as usize).map(|i| &**i)
    }
}

/// Reads and decodes an image file to 8-bit RGBA; the error is the reason alone.
pub fn read_image(path: &Path) -> std::result::Result<TextureImage, String> {
    if !path.exists() {
        return Err("no such file".into());
    }
    let bytes = crate::error::read_input_file(path, "texture file", MAX_TEXTURE_BYTES).map_err(
        |e| match e {
            Error::File { message, .. } => message,
            other => other.to_string(),
        },
    )?;
    decode_image(path, &bytes)
}

/// Decodes image bytes (format from the content, else the extension) to 8-bit RGBA.
pub fn decode_image(path: &Path, bytes: &[u8]) -> std::result::Result<TextureImage, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes));
    if let Ok(format) = image::ImageFormat::from_path(path) {
        reader.set_format(format);
    }
    let mut reader = reader
        .with_guessed_format()
        .map_err(|e| format!("cannot read the texture file: {e}"))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_EDGE);
    limits.max_image_height = Some(MAX_TEXTURE_EDGE);
    limits.max_alloc = Some(4 * u64::from(MAX_TEXTURE_EDGE) * u64::from(MAX_TEXTURE_EDGE));
    reader.limits(limits);
    if reader.format().is_none() {
        return Err(
            "not an image feny can read (PNG, JPEG, BMP, TGA, OpenEXR or Radiance HDR)".into(),
        );
    }
    let decoded = reader
        .decode()
        .map_err(|e| format!("cannot decode the texture: {e}"))?;
    let rgba = decoded.to_rgba8();
    let (width, height) = rgba.dimensions();
    if width == 0 || height == 0 {
        return Err("the texture has no texels".into());
    }
    let texels: Vec<[u8; 4]> = rgba.pixels().map(|p| p.0).collect();
    Ok(TextureImage::new(path.to_path_buf(), width, height, texels))
}

/// A map as written in a scene file, before its file is read.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureRequest {
    /// The file name as written (relative to the folder of the file that names it).
    pub file: String,
    /// UV scale. Default `(1, 1)`.
    pub scale: Vec2,
    /// UV offset. Default `(0, 0)`.
    pub offset: Vec2,
    /// Wrap mode. Default `Repeat`.
    pub wrap: Wrap,
    /// Filter. Default `Trilinear`.
    pub filter: Filter,
    /// Which of the scene's source files names it (0: the scene file; see `compose`).
    pub source: usize,
}

thread_local! {
    static REQUESTS: RefCell<Vec<TextureRequest>> = const { RefCell::new(Vec::new()) };
    static SOURCE: Cell<usize> = const { Cell::new(0) };
}

/// Starts a scene load on this thread: no requests yet, parsing the scene file (source 0).
pub fn begin_requests() {
    REQUESTS.with(|r| r.borrow_mut().clear());
    SOURCE.with(|s| s.set(0));
}

/// Maps parsed from now on are named by source file `source` (its index in the scene's
/// sources).
pub fn set_request_source(source: usize) {
    SOURCE.with(|s| s.set(source));
}

/// The maps parsed since [`begin_requests`], in slot order.
pub fn take_requests() -> Vec<TextureRequest> {
    REQUESTS.with(|r| std::mem::take(&mut *r.borrow_mut()))
}

fn record(mut request: TextureRequest) -> TextureSlot {
    request.source = SOURCE.with(Cell::get);
    REQUESTS.with(|r| {
        let mut r = r.borrow_mut();
        r.push(request);
        TextureSlot((r.len() - 1) as u32)
    })
}

/// `Texture(file: "wood.png", scale: (4, 4), offset: (0, 0), wrap: Mirror)` as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TextureFields {
    file: String,
    #[serde(default = "unit_scale", deserialize_with = "uv_scale")]
    scale: Vec2,
    #[serde(default, deserialize_with = "finite_vec2")]
    offset: Vec2,
    #[serde(default)]
    wrap: Wrap,
    #[serde(default)]
    filter: Filter,
}

impl TextureFields {
    /// Records the map as written (its source file is set by [`record`]).
    fn record(self) -> TextureSlot {
        record(TextureRequest {
            file: self.file,
            scale: self.scale,
            offset: self.offset,
            wrap: self.wrap,
            filter: self.filter,
            source: 0,
        })
    }
}

fn unit_scale() -> Vec2 {
    Vec2::ONE
}

fn finite_vec2<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec2, D::Error> {
    let v = Vec2::deserialize(d)?;
    if !v.is_finite() {
        return Err(serde::de::Error::custom(format!(
            "({}, {}) is not a finite vector (NaN or infinity)",
            v.x, v.y
        )));
    }
    Ok(v)
}

fn uv_scale<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec2, D::Error> {
    let v = finite_vec2(d)?;
    if v.x == 0.0 || v.y == 0.0 {
        return Err(serde::de::Error::custom(format!(
            "texture scale ({}, {}) has a zero component: every texel would be the same",
            v.x, v.y
        )));
    }
    Ok(v)
}

/// A map field: `"wood.png"`, or `Texture(file: "wood.png", …)` with options.
impl<'de> Deserialize<'de> for TextureSlot {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = TextureSlot;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a texture file name in quotes, or `Texture(file: \"name.png\", scale: (1, 1), offset: (0, 0), wrap: Repeat, filter: Trilinear)`",
                )
            }
            fn visit_str<E: serde::de::Error>(
                self,
                s: &str,
            ) -> std::result::Result<TextureSlot, E> {
                Ok(record(TextureRequest {
                    file: s.to_owned(),
                    scale: Vec2::ONE,
                    offset: Vec2::ZERO,
                    wrap: Wrap::Repeat,
                    filter: Filter::Trilinear,
                    source: 0,
                }))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                m: A,
            ) -> std::result::Result<TextureSlot, A::Error> {
                let t =
                    TextureFields::deserialize(serde::de::value::MapAccessDeserializer::new(m))?;
                Ok(t.record())
            }
            fn visit_enum<A: serde::de::EnumAccess<'de>>(
                self,
                data: A,
            ) -> std::result::Result<TextureSlot, A::Error> {
                use serde::de::VariantAccess;
                let (name, variant): (String, _) = data.variant()?;
                if name != "Texture" {
                    return Err(serde::de::Error::custom(format!(
                        "expected `Texture(file: \"…\")` or a file name in quotes, found `{name}`"
                    )));
                }
                variant.newtype_variant_seed(TextureSeed)
            }
        }
        struct TextureSeed;
        impl<'de> serde::de::DeserializeSeed<'de> for TextureSeed {
            type Value = TextureSlot;
            fn deserialize<D: serde::Deserializer<'de>>(
                self,
                d: D,
            ) -> std::result::Result<TextureSlot, D::Error> {
                let t = TextureFields::deserialize(d)?;
                Ok(t.record())
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// One source file of a scene, as `resolve_requests` needs it.
pub struct SourceText<'a> {
    /// Its path (relative texture names are resolved from its folder).
    pub path: &'a Path,
    /// Its text (errors point into it).
    pub text: &'a str,
    /// Its include chain, for messages.
    pub included_from: &'a [String],
}

/// Loads the requested maps into `store`, in order (so request `i` becomes binding `i`); a
/// file that is missing or cannot be decoded is an error at the quoted name in the file
/// that names it.
pub fn resolve_requests(
    requests: &[TextureRequest],
    sources: &[SourceText],
    store: &mut TextureStore,
) -> Result<()> {
    // How many times each (source, quoted name) was seen, to point at the right occurrence.
    let mut seen: HashMap<(usize, &str), usize> = HashMap::new();
    for request in requests {
        let Some(source) = sources.get(request.source) else {
            continue;
        };
        let n = seen.entry((request.source, &request.file)).or_insert(0);
        let occurrence = *n;
        *n += 1;
        let base = source.path.parent().unwrap_or(Path::new("."));
        let path = base.join(&request.file);
        let image = match store.image(&path) {
            Ok(i) => i,
            Err(reason) => {
                let quoted = format!("\"{}\"", request.file);
                let span = source
                    .text
                    .match_indices(&quoted)
                    .nth(occurrence)
                    .map_or(0..0, |(i, _)| i..i + quoted.len());
                return Err(Diagnostic::at_bytes(
                    source.path,
                    source.text,
                    span,
                    format!("texture `{}`: {reason}", path.display()),
                    "this texture",
                )
                .with_help("the path is relative to the folder of the file that names it")
                .with_included_from(source.included_from.to_vec())
                .into());
            }
        };
        store.bind(TextureBinding {
            image,
            scale: request.scale,
            offset: request.offset,
            wrap: request.wrap,
            filter: request.filter,
        });
    }
    Ok(())
}
