//! Texture lookups at render time: texture coordinates of a hit, bilinear filtering with the
//! binding's wrap mode, texel values to coefficients, and cut-outs.
//!
//! **Texel values to `k`.** A texel's 8-bit value `t` becomes a coefficient the way the scene's
//! `encoding` turns coefficients back into 8 bits, so that a fully lit texture shows its own
//! values: with `Direct`, `k = t / 255`; with `Srgb`, `k` is the sRGB decoding of `t / 255`.
//! Filtering happens after decoding (on coefficients, which are linear). Alpha is always
//! `t / 255`.
//!
//! **Texture coordinates** (before the binding's `scale` and `offset`; `v` points up the image):
//! - mesh: the OBJ file's `vt` per corner, interpolated;
//! - triangle: `a` → (0, 0), `b` → (1, 0), `c` → (0, 1);
//! - sphere: `u = 0.5 + atan2(x, z) / 2π` (the image's middle faces +z), `v = 0.5 + asin(y / r) / π`;
//! - plane: object-space position on two axes in the plane, one texture tile per scene unit: for
//!   the normal `(0, 1, 0)`, `u = x`, `v = −z`;
//! - cuboid: each face shows the whole image, upright seen from outside (top and bottom faces:
//!   `u` along x).
//!
//! **Mip-mapping.** A `Trilinear` binding (the default) reads a minified texture from its mip
//! pyramid (2 × 2 box levels, built once per image and encoding, on decoded values), at the
//! level of detail of the ray's footprint: a ray cone (Akenine-Möller et al. 2019, "Texture
//! Level of Detail Strategies for Real-Time Ray Tracing") whose width is the pixel spread angle
//! times the distance travelled, divided by the cosine at the surface, measured in texels with
//! the surface's texture-coordinate density there. Where the footprint is at most one texel
//! (magnification), the lookup is the exact bilinear one of the image itself. Cut-outs always
//! read the image itself: a coarser alpha would make thin leaves vanish.

use std::sync::Arc;

use glam::{Vec2, Vec3, Vec4};

use super::{FlatScene, Object, ObjectShape};
use crate::scene::texture::{
    Filter, MipLevel, TextureBinding, TextureImage, TextureSlot, TextureStore, Wrap,
};
use crate::scene::{Encoding, Material};

/// Alpha below this cuts a surface out.
pub const CUTOUT_ALPHA: f32 = 0.5;

/// Levels of detail up to this read the full-resolution image alone: a footprint of one texel
/// give or take rounding is not minified.
pub const MAGNIFIED_LOD: f32 = 1.0 / 256.0;

/// The textures of a flat scene, with the decoding of its encoding.
#[derive(Debug, Clone)]
pub struct FlatTextures {
    images: Vec<Arc<TextureImage>>,
    /// Per image: its mip levels 1, 2, … for this encoding, where a trilinear binding uses it.
    mips: Vec<Option<Arc<Vec<MipLevel>>>>,
    bindings: Vec<TextureBinding>,
    /// 8-bit texel value → coefficient.
    decode: [f32; 256],
}

/// The footprint of a ray cone where it hits a surface, as texture lookups need it: `log2` of
/// its width in texture-coordinate units (before a binding's `scale`). Minus infinity is a
/// point: the exact bilinear lookup.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// `log2(width · uv units per world unit)`.
    pub log2_uv_width: f32,
}

impl Footprint {
    /// No width: every lookup reads the full-resolution image.
    pub const POINT: Footprint = Footprint {
        log2_uv_width: f32::NEG_INFINITY,
    };
}

impl Default for FlatTextures {
    fn default() -> Self {
        FlatTextures::new(&TextureStore::default(), Encoding::Direct)
    }
}

/// The sRGB transfer curve, inverted: encoded value in [0, 1] → linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl FlatTextures {
    /// The scene's textures, decoded for `encoding`.
    pub fn new(store: &TextureStore, encoding: Encoding) -> FlatTextures {
        let mut decode = [0.0; 256];
        for (t, d) in decode.iter_mut().enumerate() {
            let c = t as f32 / 255.0;
            *d = match encoding {
                Encoding::Direct => c,
                Encoding::Srgb => srgb_to_linear(c),
            };
        }
        // The mip levels of every image a trilinear binding reads, built once per encoding.
        let which = usize::from(encoding == Encoding::Srgb);
        let mips = store
            .images
            .iter()
            .enumerate()
            .map(|(i, image)| {
                let trilinear = store
                    .bindings
                    .iter()
                    .any(|b| b.image as usize == i && b.filter == Filter::Trilinear);
                trilinear.then(|| {
                    Arc::clone(
                        image.mips.by_encoding[which]
                            .get_or_init(|| Arc::new(build_mips(image, &decode))),
                    )
                })
            })
            .collect();
        FlatTextures {
            images: store.images.clone(),
            mips,
            bindings: store.bindings.clone(),
            decode,
        }
    }

    /// Bytes held by the mip levels (beyond the images themselves).
    pub fn mip_bytes(&self) -> usize {
        self.mips
            .iter()
            .flatten()
            .flat_map(|levels| levels.iter())
            .map(|l| l.texels.len() * std::mem::size_of::<[u16; 4]>())
            .sum()
    }

    /// Whether no material has a texture.
    pub fn is_empty(&self) -> bool {
        self.bindings.is_empty()
    }

    /// The bilinearly filtered value of a slot at `uv`: RGB as coefficients, alpha in [0, 1].
    /// `None` when the slot has no texture.
    pub fn sample(&self, slot: TextureSlot, uv: Vec2) -> Option<Vec4> {
        let binding = self.bindings.get(slot.get()?)?;
        let image = self.images.get(binding.image as usize)?;
        Some(self.bilinear(image, binding, uv, true))
    }

    /// The filtered value of a slot at `uv` for a ray footprint: bilinear in the image where
    /// the footprint is at most a texel (or the binding is `Bilinear`), else trilinear between
    /// the two mip levels around the footprint's level of detail. `None` without a texture.
    pub fn sample_footprint(
        &self,
        slot: TextureSlot,
        uv: Vec2,
        footprint: Footprint,
    ) -> Option<Vec4> {
        let binding = self.bindings.get(slot.get()?)?;
        let image = self.images.get(binding.image as usize)?;
        let level0 = || self.bilinear(image, binding, uv, true);
        let Some(mips) = self
            .mips
            .get(binding.image as usize)
            .and_then(Option::as_ref)
        else {
            return Some(level0());
        };
        if binding.filter == Filter::Bilinear {
            return Some(level0());
        }
        // Level of detail: log2 of the texels the footprint spans (geometric mean of the axes).
        let texels_per_uv =
            (image.width as f32 * binding.scale.x) * (image.height as f32 * binding.scale.y);
        let lod = footprint.log2_uv_width + 0.5 * texels_per_uv.abs().log2();
        // Magnification, a footprint within rounding of one texel (and NaN): the exact
        // bilinear lookup.
        if lod.is_nan() || lod <= MAGNIFIED_LOD {
            return Some(level0());
        }
        let lod = lod.min(mips.len() as f32);
        let coarse = lod.floor();
        let blend = lod - coarse;
        let level = |k: usize| -> Vec4 {
            match k.checked_sub(1) {
                None => level0(),
                Some(i) => {
                    let l = &mips[i];
                    bilinear_in(l.width, l.height, binding, uv, |t: usize| {
                        Vec4::from_array(l.texels[t].map(f32::from)) / 65535.0
                    })
                }
            }
        };
        let k = coarse as usize;
        let a = level(k);
        Some(if blend > 0.0 {
            a.lerp(level(k + 1), blend)
        } else {
            a
        })
    }

    /// Bilinear filtering of `image` as `b` uses it; `decode`: RGB through the encoding's
    /// decoding (coefficients), else raw `t / 255` (masks).
    fn bilinear(&self, image: &TextureImage, b: &TextureBinding, uv: Vec2, decode: bool) -> Vec4 {
        bilinear_in(image.width, image.height, b, uv, |i: usize| {
            let t = image.texels[i];
            if decode {
                Vec4::new(
                    self.decode[t[0] as usize],
                    self.decode[t[1] as usize],
                    self.decode[t[2] as usize],
                    f32::from(t[3]) / 255.0,
                )
            } else {
                Vec4::from_array(t.map(f32::from)) / 255.0
            }
        })
    }

    /// The material at a point with texture coordinates `uv`: each mapped coefficient replaced
    /// by its texture's value there (the full-resolution image: no footprint).
    pub fn apply(&self, material: &Material, uv: Vec2) -> Material {
        self.apply_footprint(material, uv, Footprint::POINT)
    }

    /// [`apply`](Self::apply) for a ray footprint: minified maps read their mip levels.
    pub fn apply_footprint(&self, material: &Material, uv: Vec2, footprint: Footprint) -> Material {
        let mut m = *material;
        if let Some(t) = self.sample_footprint(material.ambient_map, uv, footprint) {
            m.ambient = t.truncate();
        }
        if let Some(t) = self.sample_footprint(material.diffuse_map, uv, footprint) {
            m.diffuse = t.truncate();
        }
        if let Some(t) = self.sample_footprint(material.specular_map, uv, footprint) {
            m.specular = t.truncate();
        }
        m
    }

    /// Whether `material` is cut out at `uv`: its alpha map's alpha (the red channel of an
    /// image without alpha) or, without an alpha map, its diffuse map's alpha is below
    /// [`CUTOUT_ALPHA`].
    pub fn cut_out(&self, material: &Material, uv: Vec2) -> bool {
        let coverage = if let Some(slot) = material.alpha_map.get() {
            let Some(b) = self.bindings.get(slot) else {
                return false;
            };
            let image = &self.images[b.image as usize];
            // A mask is not a colour: its values are read undecoded.
            let t = self.bilinear(image, b, uv, false);
            if image.has_alpha { t.w } else { t.x }
        } else {
            match self.sample(material.diffuse_map, uv) {
                Some(t) => t.w,
                None => return false,
            }
        };
        coverage < CUTOUT_ALPHA
    }

    /// Whether `material` has a map that can cut it out.
    pub fn may_cut_out(&self, material: &Material) -> bool {
        material.alpha_map.get().is_some()
            || material
                .diffuse_map
                .get()
                .and_then(|s| self.bindings.get(s))
                .is_some_and(|b| self.images[b.image as usize].cuts_out)
    }
}

/// The material index of a hit on `object` (a mesh's triangle material unless the entity
/// overrides it; the default material for none).
fn material_index(scene: &FlatScene, object: &Object, prim: u32) -> usize {
    let mut m = object.material;
    if m == u32::MAX
        && let ObjectShape::Mesh { mesh } = object.shape
    {
        m = scene.meshes[mesh as usize]
            .triangle_materials
            .get(prim as usize)
            .copied()
            .unwrap_or(u32::MAX);
    }
    if m == u32::MAX {
        scene.materials.len() - 1
    } else {
        m as usize
    }
}

/// Texture coordinates of a hit: triangle `prim` at barycentrics `(u, v)` for meshes and
/// triangles, else from the object-space point `local`.
pub fn surface_uv(
    scene: &FlatScene,
    object: &Object,
    prim: u32,
    u: f32,
    v: f32,
    local: Vec3,
) -> Vec2 {
    match object.shape {
        ObjectShape::Mesh { mesh } => scene.meshes[mesh as usize]
            .uvs
            .as_ref()
            .and_then(|uvs| uvs.get(prim as usize))
            .map_or(Vec2::ZERO, |corners| mesh_uv(corners, u, v)),
        ref shape => shape_uv(shape, local, Vec2::new(u, v)),
    }
}

/// The hit filter of a cut-out mesh or triangle: whether the hit of triangle `prim` at `(u, v)`
/// counts (`false` where the material is cut out). Pure in its arguments, as the BVH needs.
pub fn keeps_hit(scene: &FlatScene, object: &Object, prim: u32, u: f32, v: f32) -> bool {
    let material = &scene.materials[material_index(scene, object, prim)];
    let uv = surface_uv(scene, object, prim, u, v, Vec3::ZERO);
    !scene.textures.cut_out(material, uv)
}

/// Bilinear filtering of a `width × height` level as `b` uses it, `texel(row-major index)`
/// giving its values.
#[inline]
fn bilinear_in(
    width: u32,
    height: u32,
    b: &TextureBinding,
    uv: Vec2,
    texel: impl Fn(usize) -> Vec4,
) -> Vec4 {
    let uv = uv * b.scale + b.offset;
    // Texel centres sit at half-integers; v = 1 is the image's top row.
    let x = uv.x * width as f32 - 0.5;
    let y = (1.0 - uv.y) * height as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let at = |xi: f32, yi: f32| -> Vec4 {
        let i = wrap(xi, width, b.wrap);
        let j = wrap(yi, height, b.wrap);
        texel(j * width as usize + i)
    };
    let top = at(x0, y0).lerp(at(x0 + 1.0, y0), fx);
    let bottom = at(x0, y0 + 1.0).lerp(at(x0 + 1.0, y0 + 1.0), fx);
    top.lerp(bottom, fy)
}

/// The mip levels 1, 2, … of `image` (values through `decode`, alpha `t / 255`), down to
/// 1 × 1. Each level halves each edge (rounding down, at least 1) and each of its texels is the
/// box average of the finer texels it covers: a 2 × 2 box for even edges, fractional weights
/// for odd ones (so a non-power-of-two image keeps its mean). Wrap modes need no special
/// case: the boxes lie inside the image.
pub fn build_mips(image: &TextureImage, decode: &[f32; 256]) -> Vec<MipLevel> {
    let level0 = |i: usize| {
        let t = image.texels[i];
        [
            decode[t[0] as usize],
            decode[t[1] as usize],
            decode[t[2] as usize],
            f32::from(t[3]) / 255.0,
        ]
    };
    let mut levels: Vec<MipLevel> = Vec::new();
    let (mut w, mut h) = (image.width as usize, image.height as usize);
    while w > 1 || h > 1 {
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let texels = match levels.last() {
            None => downsample(w, h, nw, nh, level0),
            Some(finer) => downsample(w, h, nw, nh, |i| {
                finer.texels[i].map(|c| f32::from(c) / 65535.0)
            }),
        };
        levels.push(MipLevel {
            width: nw as u32,
            height: nh as u32,
            texels,
        });
        (w, h) = (nw, nh);
    }
    levels
}

/// For each of `m` coarse texels along an edge of `n` fine texels, the fine texels it covers
/// and their weights (summing to 1): a box `n / m` fine texels wide.
fn box_taps(n: usize, m: usize) -> Vec<Vec<(usize, f32)>> {
    let ratio = n as f64 / m as f64;
    (0..m)
        .map(|i| {
            let (a, b) = (i as f64 * ratio, (i + 1) as f64 * ratio);
            (a.floor() as usize..(b.ceil() as usize).min(n))
                .filter_map(|j| {
                    let cover = b.min(j as f64 + 1.0) - a.max(j as f64);
                    (cover > 0.0).then_some((j, (cover / ratio) as f32))
                })
                .collect()
        })
        .collect()
}

/// One mip step: a `w × h` level (texel `i` row-major from `fine`) box-filtered to `nw × nh`,
/// quantised to 16 bits.
fn downsample(
    w: usize,
    h: usize,
    nw: usize,
    nh: usize,
    fine: impl Fn(usize) -> [f32; 4],
) -> Vec<[u16; 4]> {
    let (xs, ys) = (box_taps(w, nw), box_taps(h, nh));
    let mut out = Vec::with_capacity(nw * nh);
    for row in &ys {
        for column in &xs {
            let mut sum = [0.0f32; 4];
            for &(j, wy) in row {
                for &(i, wx) in column {
                    let t = fine(j * w + i);
                    for c in 0..4 {
                        sum[c] += wx * wy * t[c];
                    }
                }
            }
            out.push(sum.map(|c| (c.clamp(0.0, 1.0) * 65535.0).round() as u16));
        }
    }
    out
}

/// The footprint at a hit on `object` (triangle `prim` of a mesh, object-space point `local`)
/// of a ray cone `width` world units wide there, measured along the surface: its width in
/// texture coordinates, from the mapping's density at that point.
pub fn footprint(
    scene: &FlatScene,
    object: &Object,
    prim: u32,
    local: Vec3,
    width: f32,
) -> Footprint {
    // Texture-coordinate units per object-space unit (geometric mean of the two directions).
    let uv_per_unit = match object.shape {
        ObjectShape::Sphere { radius } => {
            // u spans the circumference of the latitude circle, v half a great circle.
            let cos_latitude = (1.0 - (local.y / radius).powi(2)).max(1e-6).sqrt();
            let du = 1.0 / (std::f32::consts::TAU * radius * cos_latitude);
            let dv = 1.0 / (std::f32::consts::PI * radius);
            (du * dv).sqrt()
        }
        ObjectShape::Plane { .. } => 1.0,
        ObjectShape::Cuboid { half } => {
            // The face's two axes each span one texture width.
            let q = (local / half).abs();
            let (a, b) = if q.x >= q.y && q.x >= q.z {
                (half.z, half.y)
            } else if q.y >= q.z {
                (half.x, half.z)
            } else {
                (half.x, half.y)
            };
            1.0 / (4.0 * a * b).sqrt()
        }
        ObjectShape::Triangle { corners: [a, b, c] } => {
            // (0, 0), (1, 0), (0, 1): half a unit of texture area.
            (1.0 / (b - a).cross(c - a).length()).sqrt()
        }
        ObjectShape::Mesh { mesh } => {
            let m = &scene.meshes[mesh as usize];
            match (
                m.uvs.as_ref().and_then(|uvs| uvs.get(prim as usize)),
                m.triangles.get(prim as usize),
            ) {
                (Some(uv), Some(p)) => {
                    let uv_area = (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
                    let area = (p[1] - p[0]).cross(p[2] - p[0]).length();
                    (uv_area / area).sqrt()
                }
                _ => 0.0,
            }
        }
    };
    // Object units per world unit: the transform's mean scale.
    let scale = if object.identity {
        1.0
    } else {
        object.to_world.matrix3.determinant().abs().cbrt()
    };
    Footprint {
        log2_uv_width: (width * uv_per_unit / scale).log2(),
    }
}

/// A texel index from a (floor'd) texel coordinate, by wrap mode.
fn wrap(i: f32, size: u32, mode: Wrap) -> usize {
    let n = size as f32;
    let i = match mode {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::Clamp => i.clamp(0.0, n - 1.0),
        Wrap::Mirror => {
            let period = i.rem_euclid(2.0 * n);
            if period < n {
                period
            } else {
                2.0 * n - 1.0 - period
            }
        }
    };
    // Huge coordinates lose their fraction in f32; the clamp keeps the index in range.
    (i as usize).min(size as usize - 1)
}

/// Texture coordinates of an analytic shape at an object-space point; `barycentric` is the
/// hit's `(u, v)` for triangles. Meshes use [`mesh_uv`].
pub fn shape_uv(shape: &ObjectShape, local: Vec3, barycentric: Vec2) -> Vec2 {
    match *shape {
        ObjectShape::Sphere { radius } => {
            let u = 0.5 + local.x.atan2(local.z) / std::f32::consts::TAU;
            let v = 0.5 + (local.y / radius).clamp(-1.0, 1.0).asin() / std::f32::consts::PI;
            Vec2::new(u, v)
        }
        ObjectShape::Plane { normal, .. } => {
            let (s, t) = plane_axes(normal);
            Vec2::new(local.dot(s), local.dot(t))
        }
        ObjectShape::Cuboid { half } => cuboid_uv(local, half),
        ObjectShape::Triangle { .. } => barycentric,
        ObjectShape::Mesh { .. } => Vec2::ZERO,
    }
}

/// The two in-plane axes `(s, t)` of a plane with unit `normal`: for `(0, 1, 0)` they are
/// `(1, 0, 0)` and `(0, 0, −1)`.
pub fn plane_axes(normal: Vec3) -> (Vec3, Vec3) {
    let s = if normal.y.abs() < 0.999 {
        Vec3::Y.cross(normal).normalize()
    } else {
        Vec3::X
    };
    let t = normal.cross(s);
    (s, t)
}

fn cuboid_uv(p: Vec3, half: Vec3) -> Vec2 {
    let q = (p / half).abs();
    // (u, v) in [-1, 1] on the face, upright seen from outside (top and bottom: u along x,
    // v toward −z on the top, +z on the bottom).
    let (u, v) = if q.x >= q.y && q.x >= q.z {
        (-p.x.signum() * p.z / half.z, p.y / half.y)
    } else if q.y >= q.z {
        (p.x / half.x, -p.y.signum() * p.z / half.z)
    } else {
        (p.z.signum() * p.x / half.x, p.y / half.y)
    };
    Vec2::new(0.5 + 0.5 * u, 0.5 + 0.5 * v)
}

/// Texture coordinates on a mesh triangle from its corners' `vt`.
pub fn mesh_uv(corners: &[Vec2; 3], u: f32, v: f32) -> Vec2 {
    (1.0 - u - v) * corners[0] + u * corners[1] + v * corners[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store_2x2(texels: [[u8; 4]; 4], wrap_mode: Wrap) -> (TextureStore, TextureSlot) {
        let mut store = TextureStore::default();
        store.images.push(Arc::new(TextureImage::new(
            "t.png".into(),
            2,
            2,
            texels.to_vec(),
        )));
        let slot = store.bind(TextureBinding {
            image: 0,
            scale: Vec2::ONE,
            offset: Vec2::ZERO,
            wrap: wrap_mode,
            filter: Filter::Trilinear,
        });
        (store, slot)
    }

    #[test]
    fn texel_centres_read_their_texel_and_midpoints_average() {
        let (store, slot) = store_2x2(
            [
                [0, 0, 0, 255],
                [255, 0, 0, 255],
                [0, 255, 0, 255],
                [0, 0, 255, 255],
            ],
            Wrap::Clamp,
        );
        let t = FlatTextures::new(&store, Encoding::Direct);
        // Top-left texel centre is (0.25, 0.75) in uv (v points up).
        assert_eq!(
            t.sample(slot, Vec2::new(0.25, 0.75)),
            Some(Vec4::new(0., 0., 0., 1.))
        );
        assert_eq!(
            t.sample(slot, Vec2::new(0.75, 0.75)),
            Some(Vec4::new(1., 0., 0., 1.))
        );
        assert_eq!(
            t.sample(slot, Vec2::new(0.25, 0.25)),
            Some(Vec4::new(0., 1., 0., 1.))
        );
        assert_eq!(
            t.sample(slot, Vec2::new(0.5, 0.5)),
            Some(Vec4::new(0.25, 0.25, 0.25, 1.))
        );
    }

    /// `store_2x2` for any size, with `filter`.
    fn store_image(
        width: u32,
        height: u32,
        texels: Vec<[u8; 4]>,
        filter: Filter,
    ) -> (TextureStore, TextureSlot) {
        let mut store = TextureStore::default();
        store.images.push(Arc::new(TextureImage::new(
            "t.png".into(),
            width,
            height,
            texels,
        )));
        let slot = store.bind(TextureBinding {
            image: 0,
            scale: Vec2::ONE,
            offset: Vec2::ZERO,
            wrap: Wrap::Repeat,
            filter,
        });
        (store, slot)
    }

    /// A footprint `texels` texels of a `size`-texel-wide image wide.
    fn texels_wide(texels: f32, size: u32) -> Footprint {
        Footprint {
            log2_uv_width: (texels / size as f32).log2(),
        }
    }

    #[test]
    fn a_2x2_level_is_the_exact_mean_of_its_texels() {
        // Channel sums divisible by 4, so each mean · 65535 (= mean of t · 257) is an integer.
        let texels = vec![
            [0, 10, 255, 255],
            [255, 20, 255, 0],
            [1, 30, 255, 255],
            [0, 40, 3, 10],
        ];
        let (store, _) = store_image(2, 2, texels.clone(), Filter::Trilinear);
        let direct = FlatTextures::new(&store, Encoding::Direct);
        let levels = build_mips(&store.images[0], &direct.decode);
        assert_eq!(levels.len(), 1);
        assert_eq!((levels[0].width, levels[0].height), (1, 1));
        let mean = |c: usize| texels.iter().map(|t| u32::from(t[c]) * 257).sum::<u32>() / 4;
        assert_eq!(
            levels[0].texels,
            vec![[mean(0), mean(1), mean(2), mean(3)].map(|m| m as u16)]
        );
        assert_eq!(levels[0].texels, vec![[16448, 6425, 49344, 33410]]);
    }

    #[test]
    fn srgb_levels_average_decoded_values() {
        let texels = vec![
            [0, 0, 0, 255],
            [255, 255, 255, 255],
            [0, 0, 0, 255],
            [255; 4],
        ];
        let (store, _) = store_image(2, 2, texels, Filter::Trilinear);
        let srgb = FlatTextures::new(&store, Encoding::Srgb);
        let levels = build_mips(&store.images[0], &srgb.decode);
        // Half black, half white: linear 0.5 (not the sRGB code 128 decoded, 0.216).
        assert_eq!(levels[0].texels, vec![[32768, 32768, 32768, 65535]]);
    }

    #[test]
    fn odd_sizes_keep_the_mean() {
        // 3 × 1 → 1 × 1: each texel weighs a third.
        let texels = vec![[0, 0, 0, 255], [255, 0, 0, 255], [0, 255, 0, 255]];
        let (store, _) = store_image(3, 1, texels, Filter::Trilinear);
        let t = FlatTextures::new(&store, Encoding::Direct);
        let levels = build_mips(&store.images[0], &t.decode);
        assert_eq!(levels.len(), 1);
        assert_eq!(levels[0].texels, vec![[21845, 21845, 0, 65535]]);
        // 5 × 4 → 2 × 2 → 1 × 1, a ramp in red: the last level is the image's mean.
        let texels: Vec<[u8; 4]> = (0..20).map(|i| [i * 12, 0, 0, 255]).collect();
        let mean = texels.iter().map(|t| f64::from(t[0]) / 255.0).sum::<f64>() / 20.0;
        let (store, _) = store_image(5, 4, texels, Filter::Trilinear);
        let levels = build_mips(&store.images[0], &t.decode);
        let sizes: Vec<_> = levels.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(sizes, [(2, 2), (1, 1)]);
        let last = f64::from(levels[1].texels[0][0]) / 65535.0;
        assert!((last - mean).abs() < 1.5 / 65535.0, "{last} vs {mean}");
    }

    #[test]
    fn a_constant_texture_reads_the_same_at_every_level() {
        let (store, slot) = store_image(16, 8, vec![[77, 128, 250, 255]; 128], Filter::Trilinear);
        let t = FlatTextures::new(&store, Encoding::Direct);
        let point = Vec4::new(77.0, 128.0, 250.0, 255.0) / 255.0;
        let image = t.sample(slot, Vec2::new(0.3, 0.6)).unwrap();
        assert!((image - point).abs().max_element() <= 1e-7, "{image}");
        // Every level holds the texel's own 16-bit value (t · 257 / 65535 = t / 255); reads
        // differ from it only by the rounding of `lerp`'s `a·(1 − s) + a·s`.
        let mips = t.mips[0].clone().unwrap();
        assert_eq!(mips.len(), 4);
        for level in mips.iter() {
            assert!(
                level
                    .texels
                    .iter()
                    .all(|&c| c == [77 * 257, 128 * 257, 250 * 257, 65535])
            );
        }
        for lod in [0.5f32, 1.0, 1.7, 2.0, 3.0, 3.5, 4.0, 9.0] {
            let footprint = texels_wide(lod.exp2(), 16);
            let k = t
                .sample_footprint(slot, Vec2::new(0.3, 0.6), footprint)
                .unwrap();
            assert!(
                (k - point).abs().max_element() <= 1e-7,
                "lod {lod}: {k} vs {point}"
            );
        }
    }

    #[test]
    fn the_level_of_detail_is_log2_of_the_texels_a_footprint_spans() {
        // A 1-texel checker in red, a scramble in green: level 0, 1 and 2 all differ.
        let texels: Vec<[u8; 4]> = (0..64u32)
            .map(|i| {
                let (x, y) = (i % 8, i / 8);
                [
                    if (x + y) % 2 == 0 { 0 } else { 255 },
                    ((x * 5 + y * 3) % 8 * 36) as u8,
                    0,
                    255,
                ]
            })
            .collect();
        let (store, slot) = store_image(8, 8, texels, Filter::Trilinear);
        let t = FlatTextures::new(&store, Encoding::Direct);
        let mips = t.mips[0].clone().unwrap();
        let binding = store.bindings[0];
        let level = |k: usize, uv: Vec2| {
            let l = &mips[k - 1];
            bilinear_in(l.width, l.height, &binding, uv, |i| {
                Vec4::from_array(l.texels[i].map(f32::from)) / 65535.0
            })
        };
        let uv = Vec2::new(0.3, 0.55);
        let at = |texels: f32| {
            t.sample_footprint(slot, uv, texels_wide(texels, 8))
                .unwrap()
        };
        // One texel or less: the image itself.
        assert_eq!(at(1.0), t.sample(slot, uv).unwrap());
        assert_eq!(at(0.25), t.sample(slot, uv).unwrap());
        assert_eq!(
            t.sample_footprint(slot, uv, Footprint::POINT),
            t.sample(slot, uv)
        );
        // Exactly 2 texels: level 1; 4: level 2; 3: between them, by log2(3) − 1.
        assert_eq!(at(2.0), level(1, uv));
        assert_eq!(at(4.0), level(2, uv));
        let blend = 3f32.log2() - 1.0;
        assert!(
            (at(3.0) - level(1, uv).lerp(level(2, uv), blend))
                .abs()
                .max_element()
                < 1e-6
        );
        assert_ne!(at(2.0), at(1.0));
        assert_ne!(at(4.0), at(2.0));
        // Level 1 of a 1-texel checker: red is its mean everywhere.
        assert!((at(2.0).x - 0.5).abs() < 1e-4);
        // Beyond the last level: the 1 × 1 mean.
        assert_eq!(at(64.0), level(3, uv));
        // `Bilinear` never reads the levels.
        let (store, slot) = store_image(8, 8, store.images[0].texels.clone(), Filter::Bilinear);
        let b = FlatTextures::new(&store, Encoding::Direct);
        assert_eq!(
            b.sample_footprint(slot, uv, texels_wide(4.0, 8)),
            b.sample(slot, uv)
        );
        assert_eq!(b.mip_bytes(), 0);
    }

    #[test]
    fn srgb_scenes_decode_texels() {
        let (store, slot) = store_2x2([[188, 188, 188, 255]; 4], Wrap::Repeat);
        let t = FlatTextures::new(&store, Encoding::Srgb);
        let k = t.sample(slot, Vec2::splat(0.3)).unwrap();
        assert!((k.x - srgb_to_linear(188.0 / 255.0)).abs() < 1e-6);
        // (that the output encoding gives the texel back is checked in tests/textures.rs)
    }

    #[test]
    fn wrap_modes() {
        assert_eq!(wrap(-1.0, 4, Wrap::Repeat), 3);
        assert_eq!(wrap(5.0, 4, Wrap::Repeat), 1);
        assert_eq!(wrap(-1.0, 4, Wrap::Clamp), 0);
        assert_eq!(wrap(9.0, 4, Wrap::Clamp), 3);
        assert_eq!(wrap(4.0, 4, Wrap::Mirror), 3);
        assert_eq!(wrap(5.0, 4, Wrap::Mirror), 2);
        assert_eq!(wrap(-1.0, 4, Wrap::Mirror), 0);
        assert_eq!(wrap(-2.0, 4, Wrap::Mirror), 1);
        assert_eq!(wrap(1e30, 4, Wrap::Clamp), 3);
    }

    #[test]
    fn shape_mappings() {
        let sphere = ObjectShape::Sphere { radius: 2.0 };
        let front = shape_uv(&sphere, Vec3::new(0.0, 0.0, 2.0), Vec2::ZERO);
        assert!((front - Vec2::new(0.5, 0.5)).length() < 1e-6);
        let top = shape_uv(&sphere, Vec3::new(0.0, 2.0, 0.0), Vec2::ZERO);
        assert!((top.y - 1.0).abs() < 1e-6);
        let plane = ObjectShape::Plane {
            normal: Vec3::Y,
            offset: 0.0,
        };
        assert_eq!(
            shape_uv(&plane, Vec3::new(2.0, 0.0, -3.0), Vec2::ZERO),
            Vec2::new(2.0, 3.0)
        );
        let cuboid = ObjectShape::Cuboid {
            half: Vec3::new(1.0, 2.0, 1.0),
        };
        // Front face (+z): the top-right corner seen from +z is uv (1, 1).
        let c = shape_uv(&cuboid, Vec3::new(1.0, 2.0, 1.0 + 1e-3), Vec2::ZERO);
        assert!((c - Vec2::new(1.0, 1.0)).length() < 1e-3, "{c}");
        // Right face (+x): seen from +x, −z is to the right.
        let c = shape_uv(&cuboid, Vec3::new(1.0 + 1e-3, 0.0, -1.0), Vec2::ZERO);
        assert!((c - Vec2::new(1.0, 0.5)).length() < 1e-3, "{c}");
    }
}
