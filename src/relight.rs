//! Exact relighting of a rendered frame from its per-light term buffers, without tracing.
//!
//! The image is linear in every light's three colours: with `I_la, I_ld, I_ls` of light `l`
//! scaled channel-wise by `m_l`, every one of its terms, at every bounce, is scaled by `m_l`
//! (the shadow rays, reflections and refractions do not depend on the light's colour), so
//!
//! ```text
//! C' = background + emission + ambient + Σ_l m_l * (A_l + D_l + S_l)
//! ```
//!
//! where `A_l, D_l, S_l` are light `l`'s ambient, diffuse and specular buffers (which already
//! carry what reaches the eye through reflections and refractions). This is exactly the image
//! a new render with the scaled colours would give, to float rounding.
//!
//! What it cannot express: moving or turning a light, changing a spot cone or attenuation, a
//! material, the geometry or the camera. Those change visibility and geometry terms; they need
//! a new render.

use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result, nearest};
use crate::film::{self, Film};
use crate::slots::{self, LightTerm};

/// One `--light NAME=…` request: multiply the light's ambient, diffuse and specular colours,
/// channel by channel, by `scale`.
#[derive(Debug, Clone, PartialEq)]
pub struct LightEdit {
    /// The light's name as in the AOV file's channels.
    pub name: String,
    /// Per-channel factor applied to all three of the light's colours (`off`: zero).
    pub scale: Vec3,
}

/// Parses `NAME=R,G,B` (three factors), `NAME=K` (one factor for all channels), `NAME=off`
/// or `NAME=on` (factor 0 or 1). The name is everything before the last `=`, so a name may
/// itself contain `=`. Factors must be finite and non-negative.
pub fn parse_light_edit(s: &str) -> std::result::Result<LightEdit, String> {
    let (name, value) = s.rsplit_once('=').ok_or_else(|| {
        format!("`{s}`: expected NAME=R,G,B (factors), NAME=K, NAME=off or NAME=on")
    })?;
    if name.is_empty() {
        return Err(format!("`{s}`: the light name before `=` is empty"));
    }
    let value = value.trim();
    let scale = match value.to_ascii_lowercase().as_str() {
        "off" => Vec3::ZERO,
        "on" => Vec3::ONE,
        _ => {
            let factors: Vec<f32> = value
                .split(',')
                .map(|f| {
                    f.trim()
                        .parse::<f32>()
                        .map_err(|_| format!("`{s}`: `{}` is not a number", f.trim()))
                })
                .collect::<std::result::Result<_, _>>()?;
            if let Some(bad) = factors.iter().find(|f| !f.is_finite() || **f < 0.0) {
                return Err(format!("`{s}`: factors must be finite and >= 0, not {bad}"));
            }
            match factors[..] {
                [k] => Vec3::splat(k),
                [r, g, b] => Vec3::new(r, g, b),
                _ => {
                    return Err(format!(
                        "`{s}`: give one factor or three (R,G,B), not {}",
                        factors.len()
                    ));
                }
            }
        }
    };
    Ok(LightEdit {
        name: name.to_string(),
        scale,
    })
}

/// The per-light factor `m_l` for every light of `film`, from the edits (1 for lights not
/// mentioned). Unknown or repeated names are errors that list the file's lights.
pub fn factors(film: &Film, edits: &[LightEdit]) -> Result<Vec<Vec3>> {
    factors_for(&film.light_names, edits)
}

/// [`factors`] for lights named `names` (in slot order).
pub fn factors_for(names: &[String], edits: &[LightEdit]) -> Result<Vec<Vec3>> {
    // Every light keeps its terms unless an edit names it
    let mut factors = vec![Vec3::ONE; names.len()];
    let mut seen = vec![false; names.len()];
    let known = || {
        if names.is_empty() {
            "the file has no lights".to_string()
        } else {
            format!(
                "the file's lights are: {}",
                names
                    .iter()
                    .map(|n| format!("`{n}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    };
    // Match each edit to its light: an unknown or repeated name is an error, with the names
    for edit in edits {
        let Some(l) = names.iter().position(|n| *n == edit.name) else {
            let hint = nearest(&edit.name, names.iter().map(String::as_str))
                .map(|n| format!(" (did you mean `{n}`?)"))
                .unwrap_or_default();
            return Err(Error::Usage(format!(
                "unknown light `{}`{hint}; {}",
                edit.name,
                known()
            )));
        };
        if seen[l] {
            return Err(Error::Usage(format!(
                "light `{}` is given more than once",
                edit.name
            )));
        }
        seen[l] = true;
        factors[l] = edit.scale;
    }
    Ok(factors)
}

/// Scales every light's three term buffers in place: the film's slots, and so its image, then
/// hold the relit frame exactly. The reflected/refracted split does not record which light its
/// parts came from, so it is left as rendered.
pub fn apply(film: &mut Film, factors: &[Vec3]) {
    let pixels = film.pixels();
    for (l, &m) in factors.iter().enumerate() {
        if m == Vec3::ONE {
            continue;
        }
        for t in [LightTerm::Ambient, LightTerm::Diffuse, LightTerm::Specular] {
            let s = slots::light_slot(l, t);
            for v in &mut film.terms[s * pixels..(s + 1) * pixels] {
                *v *= m;
            }
        }
    }
}

/// The relit image: `background + emission + ambient + Σ_l m_l * (A_l + D_l + S_l)`, summed in
/// the renderer's slot order (so unit factors give back `film.beauty()` bit for bit). Rows of
/// pixels are summed in parallel.
pub fn relit_beauty(film: &Film, factors: &[Vec3]) -> Vec<Vec3> {
    use rayon::prelude::*;
    let pixels = film.pixels();
    let slots = film.slots();
    // Per slot, its factor: 1 for the fixed slots, m_l for light l's three.
    let scale: Vec<Vec3> = (0..slots)
        .map(|s| {
            if s < slots::FIXED_SLOTS {
                Vec3::ONE
            } else {
                factors[(s - slots::FIXED_SLOTS) / 3]
            }
        })
        .collect();
    // Sum the slots band by band (16 rows), each in slot order
    let mut out = vec![Vec3::ZERO; pixels];
    let chunk = (film.width as usize).max(1) * 16;
    out.par_chunks_mut(chunk).enumerate().for_each(|(c, rows)| {
        let first = c * chunk;
        for (s, &m) in scale.iter().enumerate() {
            let slot = &film.terms[s * pixels + first..s * pixels + first + rows.len()];
            if s < slots::FIXED_SLOTS {
                rows.iter_mut().zip(slot).for_each(|(o, v)| *o += *v);
            } else {
                rows.iter_mut().zip(slot).for_each(|(o, v)| *o += m * *v);
            }
        }
    });
    out
}

/// Where `feny relight`'s time went.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RelightTimes {
    /// Reading and decompressing the EXR.
    pub read: std::time::Duration,
    /// Recombining the buffers (the relighting proper).
    pub combine: std::time::Duration,
    /// Encoding and writing the output.
    pub write: std::time::Duration,
}

/// `feny relight`: reads `input` (a `--aov` EXR), applies `edits`, writes `output`: a PNG of
/// the relit image (the scene's encoding), or, for a `.exr` name, the whole relit AOV file.
/// Nothing is written if any edit is invalid.
pub fn relight_file(input: &Path, edits: &[LightEdit], output: &Path) -> Result<RelightTimes> {
    use std::time::Instant;
    // Check the output name and the edits before reading the whole file
    let kind = output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(kind.as_deref(), Some("png" | "exr")) {
        return Err(Error::Usage(format!(
            "-o {}: the output must be a .png (the relit image) or an .exr (all relit buffers)",
            output.display()
        )));
    }
    film::atomic::check_writable(output)?;
    // The names first, from the header alone, so a typo fails at once.
    factors_for(&film::exr::read_aov_light_names(input)?, edits)?;
    // Read the buffers
    let start = Instant::now();
    let mut aov = film::exr::read_aov(input)?;
    let mut times = RelightTimes {
        read: start.elapsed(),
        ..Default::default()
    };
    // Relight and write: every buffer back to an EXR, or the relit image to a PNG
    let factors = factors(&aov.film, edits)?;
    let start = Instant::now();
    if kind.as_deref() == Some("exr") {
        apply(&mut aov.film, &factors);
        times.combine = start.elapsed();
        let start = Instant::now();
        film::exr::write_aov(output, &aov.film, aov.encoding)?;
        times.write = start.elapsed();
    } else {
        let image = relit_beauty(&aov.film, &factors);
        times.combine = start.elapsed();
        let start = Instant::now();
        film::png_out::write_png(
            output,
            aov.film.width,
            aov.film.height,
            &image,
            aov.encoding,
        )?;
        times.write = start.elapsed();
    }
    Ok(times)
}
