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
    let cos_delta = axis.dot(-to_light);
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
