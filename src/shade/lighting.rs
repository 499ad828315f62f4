//! The lecture's lighting equation (`spec/lighting.md`), one function per light type.
//!
//! For light `l` at a surface point with unit normal `n` (facing the viewer) and unit view
//! vector `V`:
//!
//! ```text
//! f_att,l · s_l · [ k_a * I_la  +  v_l · ( k_d * I_ld · max(0, n·L_l)  +  k_s * I_ls · spec_l ) ]
//! ```
//!
//! Each function returns the three bracketed terms separately (already multiplied by
//! `f_att · s` and, for diffuse and specular, by the visibility `v_l`), because feny keeps every
//! term in its own buffer.

use glam::Vec3;
use wide::f32x8;

use crate::flat::lights::{DirectionalLight, PointLight, SpotLight};
use crate::scene::{LightColors, Material, SpecularModel};

/// One light's contribution at a point, split by term.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LightTerms {
    /// `f_att · s · k_a * I_la`.
    pub ambient: Vec3,
    /// `f_att · s · v · k_d * I_ld · max(0, n·L)`.
    pub diffuse: Vec3,
    /// `f_att · s · v · k_s * I_ls · spec`.
    pub specular: Vec3,
}

impl LightTerms {
    /// Whether visibility changes these terms: only diffuse and specular are shadowed, so
    /// where both are zero (n·L ≤ 0, outside a spot cone, k_d and k_s zero) no shadow ray is
    /// needed.
    #[inline]
    pub fn needs_visibility(&self) -> bool {
        self.diffuse != Vec3::ZERO || self.specular != Vec3::ZERO
    }
}

/// The geometry of a shaded point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Position.
    pub position: Vec3,
    /// Unit shading normal, flipped to face the incoming ray.
    pub normal: Vec3,
    /// Unit vector toward the ray's origin.
    pub to_viewer: Vec3,
}

/// Point-light attenuation `f_att = min(1 / (c0 + c1·d + c2·d²), 1)`; a zero denominator
/// gives 1 (the limit of the min).
#[inline]
pub fn attenuation(coefficients: Vec3, distance: f32) -> f32 {
    let denominator =
        coefficients.x + coefficients.y * distance + coefficients.z * distance * distance;
    if denominator <= 0.0 {
        1.0
    } else {
        (1.0 / denominator).min(1.0)
    }
}

/// Spotlight factor `s = cos^r δ` if `δ < β`, else 0, where `cos δ = a · (−L)`; with a soft
/// edge (`cos_full > cos_half_angle`, the cosine of `β − edge`) times
/// [`smoothstep`]`(cos β, cos(β − edge), cos δ)` between the two cones. The hard cone
/// (`cos_full == cos_half_angle`) never reaches the smoothstep, so it stays bit-exact.
#[inline]
pub fn spot_factor(
    axis: Vec3,
    to_light: Vec3,
    cos_half_angle: f32,
    cos_full: f32,
    exponent: u32,
) -> f32 {
    spot_cone(axis.dot(-to_light), cos_half_angle, cos_full, exponent)
}

/// The cone factor of [`spot_factor`] for a known `cos δ`.
#[inline]
fn spot_cone(cos_delta: f32, cos_half_angle: f32, cos_full: f32, exponent: u32) -> f32 {
    if cos_delta > cos_half_angle {
        // powi(0) is 1, so r = 0 is constant intensity inside the cone.
        let s = cos_delta.powi(exponent as i32);
        if cos_delta < cos_full {
            s * smoothstep(cos_half_angle, cos_full, cos_delta)
        } else {
            s
        }
    } else {
        0.0
    }
}

/// `t²(3 − 2t)` with `t = (x − e0)/(e1 − e0)` clamped to [0, 1] (GLSL's smoothstep).
#[inline]
pub fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// `spec_l`: Phong `max(0, R·V)^shininess`, `R = 2(n·L)n − L`, or Blinn–Phong
/// `max(0, n·H)^shininess`, `H = normalize(L + V)`; 0 whenever `n·L ≤ 0`; `0^0 = 1`.
#[inline]
pub fn specular_factor(
    model: SpecularModel,
    surface: &SurfacePoint,
    to_light: Vec3,
    shininess: f32,
) -> f32 {
    let n_dot_l = surface.normal.dot(to_light);
    if n_dot_l <= 0.0 {
        return 0.0;
    }
    let cosine = match model {
        SpecularModel::Phong => {
            let reflected = 2.0 * n_dot_l * surface.normal - to_light;
            reflected.dot(surface.to_viewer)
        }
        SpecularModel::BlinnPhong => {
            let half = (to_light + surface.to_viewer).normalize_or_zero();
            surface.normal.dot(half)
        }
    };
    cosine.max(0.0).powf(shininess)
}

/// The bracket of the equation for a light of `colors` seen along unit `to_light`, scaled by
/// `factor = f_att · s`; `visible` is `v_l` (false: only the ambient part remains).
#[inline]
fn light_terms(
    colors: &LightColors,
    material: &Material,
    surface: &SurfacePoint,
    to_light: Vec3,
    factor: f32,
    visible: bool,
    model: SpecularModel,
) -> LightTerms {
    let ambient = factor * material.ambient * colors.ambient;
    if !visible || factor == 0.0 {
        return LightTerms {
            ambient,
            ..Default::default()
        };
    }
    let n_dot_l = surface.normal.dot(to_light).max(0.0);
    // A zero coefficient gives exactly zero (every factor is finite), so its power is skipped.
    let specular = if material.specular == Vec3::ZERO || colors.specular == Vec3::ZERO {
        Vec3::ZERO
    } else {
        let spec = specular_factor(model, surface, to_light, material.shininess);
        factor * spec * material.specular * colors.specular
    };
    LightTerms {
        ambient,
        diffuse: factor * n_dot_l * material.diffuse * colors.diffuse,
        specular,
    }
}

/// Unit vector and distance from `p` to `light`.
#[inline]
pub fn toward(p: Vec3, light: Vec3) -> (Vec3, f32) {
    let d = light - p;
    let distance = d.length();
    (d / distance, distance)
}

/// A point light's terms; `visible` from the shadow ray (always true in ray casting).
pub fn point(
    light: &PointLight,
    material: &Material,
    surface: &SurfacePoint,
    model: SpecularModel,
    visible: bool,
) -> LightTerms {
    let (to_light, distance) = toward(surface.position, light.position);
    if !distance.is_finite() || distance == 0.0 {
        return LightTerms::default();
    }
    let factor = attenuation(light.attenuation, distance);
    light_terms(
        &light.colors,
        material,
        surface,
        to_light,
        factor,
        visible,
        model,
    )
}

/// A directional light's terms (no attenuation).
pub fn directional(
    light: &DirectionalLight,
    material: &Material,
    surface: &SurfacePoint,
    model: SpecularModel,
    visible: bool,
) -> LightTerms {
    light_terms(
        &light.colors,
        material,
        surface,
        light.to_light,
        1.0,
        visible,
        model,
    )
}

/// A spotlight's terms: attenuated like a point light, times the cone factor (which also
/// removes its ambient part outside the cone, as in OpenGL).
pub fn spot(
    light: &SpotLight,
    material: &Material,
    surface: &SurfacePoint,
    model: SpecularModel,
    visible: bool,
) -> LightTerms {
    let (to_light, distance) = toward(surface.position, light.position);
    if !distance.is_finite() || distance == 0.0 {
        return LightTerms::default();
    }
    let factor = attenuation(light.attenuation, distance)
        * spot_factor(
            light.axis,
            to_light,
            light.cos_half_angle,
            light.cos_full,
            light.exponent,
        );
    light_terms(
        &light.colors,
        material,
        surface,
        to_light,
        factor,
        visible,
        model,
    )
}

/// Up to 8 shaded points in structure-of-arrays form: geometry and the per-hit material
/// coefficients (`k_a`, `k_d`, `k_s`, shininess), so that a coefficient may vary per hit
/// (textures) without a material per lane.
#[derive(Debug, Clone, Copy, Default)]
pub struct SurfacePoints8 {
    /// Positions, `[axis][lane]`.
    pub position: [[f32; 8]; 3],
    /// Unit shading normals facing the viewer, `[axis][lane]`.
    pub normal: [[f32; 8]; 3],
    /// Unit vectors toward the ray origins, `[axis][lane]`.
    pub to_viewer: [[f32; 8]; 3],
    /// `k_a` per hit, `[channel][lane]`.
    pub ambient: [[f32; 8]; 3],
    /// `k_d` per hit, `[channel][lane]`.
    pub diffuse: [[f32; 8]; 3],
    /// `k_s` per hit, `[channel][lane]`.
    pub specular: [[f32; 8]; 3],
    /// Shininess per hit.
    pub shininess: [f32; 8],
}

impl SurfacePoints8 {
    /// Writes lane `l`: a point and the coefficients shading uses there.
    #[inline]
    pub fn set(&mut self, l: usize, point: &SurfacePoint, material: &Material) {
        fn put(v: &mut [[f32; 8]; 3], l: usize, x: Vec3) {
            for (k, axis) in v.iter_mut().enumerate() {
                axis[l] = x[k];
            }
        }
        put(&mut self.position, l, point.position);
        put(&mut self.normal, l, point.normal);
        put(&mut self.to_viewer, l, point.to_viewer);
        put(&mut self.ambient, l, material.ambient);
        put(&mut self.diffuse, l, material.diffuse);
        put(&mut self.specular, l, material.specular);
        self.shininess[l] = material.shininess;
    }
}

/// One light's terms at 8 points, per channel.
#[derive(Debug, Clone, Copy)]
pub struct LightTerms8 {
    /// `f_att · s · k_a * I_la`.
    pub ambient: [f32x8; 3],
    /// `f_att · s · k_d * I_ld · max(0, n·L)`.
    pub diffuse: [f32x8; 3],
    /// `f_att · s · k_s * I_ls · spec`.
    pub specular: [f32x8; 3],
}

impl LightTerms8 {
    /// The terms of lane `l`.
    #[inline]
    pub fn lane(&self, l: usize) -> LightTerms {
        let pick =
            |v: &[f32x8; 3]| Vec3::new(v[0].to_array()[l], v[1].to_array()[l], v[2].to_array()[l]);
        LightTerms {
            ambient: pick(&self.ambient),
            diffuse: pick(&self.diffuse),
            specular: pick(&self.specular),
        }
    }
}

/// Three rows of 8 lanes as SIMD vectors.
#[inline(always)]
fn load(v: &[[f32; 8]; 3]) -> [f32x8; 3] {
    v.map(f32x8::from)
}

/// `a·b` per lane in glam's order, `(x·x + y·y) + z·z`.
#[inline(always)]
fn dot8(a: &[f32x8; 3], b: &[f32x8; 3]) -> f32x8 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `Vec3::normalize_or_zero` per lane: `v · (1/|v|)` where that reciprocal is finite and
/// positive, else zero.
#[inline(always)]
fn normalize_or_zero8(v: &[f32x8; 3]) -> [f32x8; 3] {
    let rcp = f32x8::ONE / dot8(v, v).sqrt();
    let ok = rcp.simd_lt(f32x8::splat(f32::INFINITY)) & rcp.simd_gt(f32x8::ZERO);
    v.map(|c| ok.select(c * rcp, f32x8::ZERO))
}

/// `f32::max(x, 0)` per lane (a NaN gives 0, as `f32::max` does).
#[inline(always)]
fn max0(x: f32x8) -> f32x8 {
    x.simd_gt(f32x8::ZERO).select(x, f32x8::ZERO)
}

/// `scale * k * light` per channel, as `f32 * Vec3 * Vec3` computes it.
#[inline(always)]
fn scaled(scale: f32x8, k: &[f32x8; 3], light: Vec3) -> [f32x8; 3] {
    std::array::from_fn(|c| scale * k[c] * f32x8::splat(light[c]))
}

/// [`light_terms`] (always visible) at 8 points, lane for lane the same operations; lanes in
/// `void` get all-zero terms (a light at the point itself).
#[inline]
#[allow(
    clippy::too_many_arguments,
    reason = "the scalar function's inputs, in SoA form"
)]
fn light_terms8(
    colors: &LightColors,
    s: &SurfacePoints8,
    to_light: &[f32x8; 3],
    factor: f32x8,
    void: f32x8,
    model: SpecularModel,
) -> LightTerms8 {
    let zero = f32x8::ZERO;
    let (normal, to_viewer) = (load(&s.normal), load(&s.to_viewer));
    let unlit = void | factor.simd_eq(zero);
    let ambient = scaled(factor, &load(&s.ambient), colors.ambient).map(|c| void.select(zero, c));
    let n_dot_l_raw = dot8(&normal, to_light);
    let n_dot_l = max0(n_dot_l_raw);
    let diffuse =
        scaled(factor * n_dot_l, &load(&s.diffuse), colors.diffuse).map(|c| unlit.select(zero, c));
    // `spec_l`: the cosine in SoA, its power lane by lane (`powf` has no bit-exact SIMD twin).
    let cosine = match model {
        SpecularModel::Phong => {
            let twice = f32x8::splat(2.0) * n_dot_l_raw;
            let reflected: [f32x8; 3] = std::array::from_fn(|k| twice * normal[k] - to_light[k]);
            dot8(&reflected, &to_viewer)
        }
        SpecularModel::BlinnPhong => {
            let half = normalize_or_zero8(&std::array::from_fn(|k| to_light[k] + to_viewer[k]));
            dot8(&normal, &half)
        }
    };
    let lit = n_dot_l_raw.simd_gt(zero).to_bitmask();
    let light_dark = colors.specular == Vec3::ZERO;
    let (cosine, ks) = (cosine.to_array(), &s.specular);
    let mut spec = [0.0f32; 8];
    let mut dark = [0.0f32; 8];
    for l in 0..8 {
        if light_dark || (ks[0][l] == 0.0 && ks[1][l] == 0.0 && ks[2][l] == 0.0) {
            dark[l] = f32::from_bits(u32::MAX);
        } else if lit & (1 << l) != 0 {
            spec[l] = cosine[l].max(0.0).powf(s.shininess[l]);
        }
    }
    // Lanes whose k_s or I_ls is zero get exactly zero, as the scalar code skips them.
    let no_specular = unlit | f32x8::from(dark);
    let specular = scaled(
        factor * f32x8::from(spec),
        &load(&s.specular),
        colors.specular,
    )
    .map(|c| no_specular.select(zero, c));
    LightTerms8 {
        ambient,
        diffuse,
        specular,
    }
}

/// Unit vectors and distances from 8 points to `light`, and the lanes where the distance is
/// zero or not finite (the scalar functions give those all-zero terms).
#[inline(always)]
fn toward8(p: &[f32x8; 3], light: Vec3) -> ([f32x8; 3], f32x8, f32x8) {
    let d: [f32x8; 3] = std::array::from_fn(|k| f32x8::splat(light[k]) - p[k]);
    let distance = dot8(&d, &d).sqrt();
    let finite = distance.simd_lt(f32x8::splat(f32::INFINITY)) & distance.simd_ne(f32x8::ZERO);
    (d.map(|c| c / distance), distance, !finite)
}

/// [`attenuation`] per lane.
#[inline(always)]
fn attenuation8(c: Vec3, distance: f32x8) -> f32x8 {
    let denominator =
        f32x8::splat(c.x) + f32x8::splat(c.y) * distance + f32x8::splat(c.z) * distance * distance;
    let inverse = f32x8::ONE / denominator;
    let clamped = inverse.simd_lt(f32x8::ONE).select(inverse, f32x8::ONE);
    denominator.simd_le(f32x8::ZERO).select(f32x8::ONE, clamped)
}

/// [`point`] (visible) at 8 points.
pub fn point8(light: &PointLight, s: &SurfacePoints8, model: SpecularModel) -> LightTerms8 {
    let (to_light, distance, void) = toward8(&load(&s.position), light.position);
    let factor = attenuation8(light.attenuation, distance);
    light_terms8(&light.colors, s, &to_light, factor, void, model)
}

/// [`directional`] (visible) at 8 points.
pub fn directional8(
    light: &DirectionalLight,
    s: &SurfacePoints8,
    model: SpecularModel,
) -> LightTerms8 {
    let to_light = light.to_light.to_array().map(f32x8::splat);
    light_terms8(&light.colors, s, &to_light, f32x8::ONE, f32x8::ZERO, model)
}

/// [`spot`] (visible) at 8 points; the cone's power lane by lane (`powi`, as the scalar code).
pub fn spot8(light: &SpotLight, s: &SurfacePoints8, model: SpecularModel) -> LightTerms8 {
    let (to_light, distance, void) = toward8(&load(&s.position), light.position);
    let a = light.axis;
    let cos_delta = (f32x8::splat(a.x) * -to_light[0]
        + f32x8::splat(a.y) * -to_light[1]
        + f32x8::splat(a.z) * -to_light[2])
        .to_array();
    let cone =
        cos_delta.map(|c| spot_cone(c, light.cos_half_angle, light.cos_full, light.exponent));
    let factor = attenuation8(light.attenuation, distance) * f32x8::from(cone);
    light_terms8(&light.colors, s, &to_light, factor, void, model)
}

#[cfg(test)]
#[allow(
    clippy::excessive_precision,
    reason = "the spec's worked values, digit for digit"
)]
mod tests {
    //! The worked values of `spec/lighting.md`.
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 2e-6
    }

    fn worked_material() -> Material {
        Material {
            ambient: Vec3::splat(0.2),
            diffuse: Vec3::new(0.8, 0.4, 0.2),
            specular: Vec3::splat(0.5),
            shininess: 16.0,
            ..Material::default()
        }
    }

    fn worked_surface() -> SurfacePoint {
        SurfacePoint {
            position: Vec3::ZERO,
            normal: Vec3::Y,
            to_viewer: Vec3::new(0.0, 1.0, 2.0).normalize(),
        }
    }

    fn worked_light() -> PointLight {
        PointLight {
            position: Vec3::new(1.0, 2.0, 0.0),
            colors: LightColors {
                ambient: Vec3::splat(0.1),
                diffuse: Vec3::ONE,
                specular: Vec3::ONE,
            },
            attenuation: Vec3::new(1.0, 0.1, 0.05),
            slot: 0,
        }
    }

    fn total(t: LightTerms, global: Vec3, m: &Material) -> Vec3 {
        m.emission + m.ambient * global + t.ambient + t.diffuse + t.specular
    }

    #[test]
    fn worked_intermediate_values() {
        let (l, d) = toward(Vec3::ZERO, worked_light().position);
        assert!(close(d, 2.236_068));
        assert!(close(
            attenuation(Vec3::new(1.0, 0.1, 0.05), d),
            0.678_607_1
        ));
        assert!(close(Vec3::Y.dot(l), 0.894_427_2));
        let s = worked_surface();
        let r = 2.0 * s.normal.dot(l) * s.normal - l;
        assert!(close(r.dot(s.to_viewer), 0.4));
        let h = (l + s.to_viewer).normalize();
        assert!(close(s.normal.dot(h), 0.801_783_7));
        assert!(close(
            specular_factor(SpecularModel::BlinnPhong, &s, l, 16.0),
            0.029_168_6
        ));
    }

    #[test]
    fn worked_phong_and_blinn_colors() {
        let m = worked_material();
        let phong = point(
            &worked_light(),
            &m,
            &worked_surface(),
            SpecularModel::Phong,
            true,
        );
        let c = total(phong, Vec3::splat(0.1), &m);
        for (got, want) in c
            .to_array()
            .iter()
            .zip([0.519_144_0, 0.276_358_1, 0.154_965_2])
        {
            assert!(close(*got, want), "Phong {c} vs {want}");
        }
        let blinn = point(
            &worked_light(),
            &m,
            &worked_surface(),
            SpecularModel::BlinnPhong,
            true,
        );
        let c = total(blinn, Vec3::splat(0.1), &m);
        for (got, want) in c
            .to_array()
            .iter()
            .zip([0.529_040_9, 0.286_255_0, 0.164_862_1])
        {
            assert!(close(*got, want), "Blinn {c} vs {want}");
        }
    }

    #[test]
    fn worked_spot_factors() {
        let axis = Vec3::NEG_Y;
        let cos_beta = 30f32.to_radians().cos();
        let light = Vec3::new(0.0, 4.0, 0.0);
        let s_at = |x: f32| {
            let (l, _) = toward(Vec3::new(x, 0.0, 0.0), light);
            spot_factor(axis, l, cos_beta, cos_beta, 8)
        };
        assert_eq!(s_at(0.0), 1.0);
        assert!(close(s_at(1.0), 0.784_664_9));
        assert_eq!(s_at(3.0), 0.0);
        // r = 0: constant inside the cone.
        let (l, _) = toward(Vec3::new(1.0, 0.0, 0.0), light);
        assert_eq!(spot_factor(axis, l, cos_beta, cos_beta, 0), 1.0);
    }

    #[test]
    fn light_below_the_surface_gives_no_diffuse_or_specular() {
        let mut light = worked_light();
        light.position = Vec3::new(1.0, -2.0, 0.0);
        let t = point(
            &light,
            &worked_material(),
            &worked_surface(),
            SpecularModel::Phong,
            true,
        );
        assert_eq!(t.diffuse, Vec3::ZERO);
        assert_eq!(t.specular, Vec3::ZERO);
        assert!(t.ambient.x > 0.0, "ambient does not depend on n·L");
    }

    #[test]
    fn attenuation_clamps_at_one_and_handles_zero_denominator() {
        assert_eq!(attenuation(Vec3::new(0.5, 0.0, 0.0), 0.3), 1.0);
        assert_eq!(attenuation(Vec3::ZERO, 3.0), 1.0);
        assert!(close(attenuation(Vec3::new(0.0, 0.0, 1.0), 2.0), 0.25));
    }

    #[test]
    fn shadowed_light_keeps_only_ambient() {
        let m = worked_material();
        let lit = point(
            &worked_light(),
            &m,
            &worked_surface(),
            SpecularModel::Phong,
            true,
        );
        let dark = point(
            &worked_light(),
            &m,
            &worked_surface(),
            SpecularModel::Phong,
            false,
        );
        assert_eq!(dark.ambient, lit.ambient);
        assert_eq!(dark.diffuse, Vec3::ZERO);
        assert_eq!(dark.specular, Vec3::ZERO);
    }

    #[test]
    fn zero_shininess_gives_full_specular_when_lit() {
        let s = worked_surface();
        let (l, _) = toward(Vec3::ZERO, worked_light().position);
        assert_eq!(specular_factor(SpecularModel::Phong, &s, l, 0.0), 1.0);
    }
}
