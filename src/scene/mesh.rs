//! Wavefront OBJ meshes: loading with `tobj`, MTL materials mapped onto the lecture's material,
//! and errors that name the file and line.

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::Vec3;

use super::components::Material;
use crate::error::{Diagnostic, Error, Result};

/// A loaded triangle mesh in its own (object) space, shared by every entity that uses the file.
#[derive(Debug, Clone, Default)]
pub struct MeshAsset {
    /// The file it came from.
    pub path: PathBuf,
    /// Triangles, corners in the file's winding order (degenerate ones already dropped).
    pub triangles: Vec<[Vec3; 3]>,
    /// Per-corner vertex normals (unit length), where the file has them for every triangle.
    pub normals: Option<Vec<[Vec3; 3]>>,
    /// Per triangle, an index into `materials` (`u32::MAX`: the file gave none).
    pub triangle_materials: Vec<u32>,
    /// The file's MTL materials mapped onto the lecture's model.
    pub materials: Vec<Material>,
    /// Names of `materials`.
    pub material_names: Vec<String>,
    /// Triangles dropped because they had zero area.
    pub degenerate_skipped: usize,
}

/// Reads an OBJ file (or `.obj.gz`) with its MTL library.
pub fn load_obj(path: &Path) -> Result<MeshAsset> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, "cannot read the mesh file", e))?;
    let text = if path.extension().is_some_and(|e| e == "gz") {
        let mut out = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut out)
            .map_err(|e| Error::io(path, "cannot decompress the mesh file", e))?;
        out
    } else {
        String::from_utf8(bytes).map_err(|_| Error::File {
            path: path.to_path_buf(),
            message: "the mesh file is not UTF-8 text: is it really a Wavefront OBJ file?".into(),
        })?
    };
    parse_obj(path, &text)
}

/// Parses OBJ text; `path` locates the MTL files and names the file in errors.
pub fn parse_obj(path: &Path, text: &str) -> Result<MeshAsset> {
    // First our own pass over `v` and `f` lines: tobj reports malformed lines without a line
    // number, and accepts NaN coordinates, so we find those here with their line.
    check_obj_lines(path, text)?;

    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let base = path.parent().unwrap_or(Path::new("."));
    let (models, materials) = tobj::load_obj_buf(&mut text.as_bytes(), &options, |mtl| {
        tobj::load_mtl(base.join(mtl))
    })
    .map_err(|e| Error::File {
        path: path.to_path_buf(),
        message: format!("cannot parse the OBJ file: {e}"),
    })?;
    // A missing or broken MTL file is not fatal: the scene's default material is used.
    let materials = materials.unwrap_or_default();

    let mut asset = MeshAsset {
        path: path.to_path_buf(),
        materials: materials.iter().map(mtl_to_material).collect(),
        material_names: materials.iter().map(|m| m.name.clone()).collect(),
        ..Default::default()
    };
    let mut normals: Vec<[Vec3; 3]> = Vec::new();
    let mut all_have_normals = true;
    for model in &models {
        let mesh = &model.mesh;
        let position = |i: u32| {
            let i = i as usize * 3;
            Vec3::new(
                mesh.positions[i],
                mesh.positions[i + 1],
                mesh.positions[i + 2],
            )
        };
        let has_normals =
            !mesh.normals.is_empty() && mesh.normal_indices.len() == mesh.indices.len();
        all_have_normals &= has_normals;
        let material = mesh
            .material_id
            .filter(|&m| m < asset.materials.len())
            .map_or(u32::MAX, |m| m as u32);
        for (f, corner) in mesh.indices.chunks_exact(3).enumerate() {
            let tri = [
                position(corner[0]),
                position(corner[1]),
                position(corner[2]),
            ];
            if (tri[1] - tri[0]).cross(tri[2] - tri[0]).length_squared() == 0.0 {
                asset.degenerate_skipped += 1;
                continue;
            }
            asset.triangles.push(tri);
            asset.triangle_materials.push(material);
            if has_normals {
                let n = |k: usize| {
                    let i = mesh.normal_indices[f * 3 + k] as usize * 3;
                    Vec3::new(mesh.normals[i], mesh.normals[i + 1], mesh.normals[i + 2])
                        .normalize_or_zero()
                };
                normals.push([n(0), n(1), n(2)]);
            }
        }
    }
    if all_have_normals && !asset.triangles.is_empty() {
        asset.normals = Some(normals);
    }
    Ok(asset)
}

/// The lecture's material from an MTL entry: Ka, Kd, Ks, Ns, Ke, d/Tr, Ni.
fn mtl_to_material(m: &tobj::Material) -> Material {
    let rgb = |c: Option<[f32; 3]>, default: Vec3| {
        c.map_or(default, |c| Vec3::from(c).clamp(Vec3::ZERO, Vec3::ONE))
    };
    let defaults = Material::default();
    let emission = m
        .emissive
        .map(Vec3::from)
        .or_else(|| m.unknown_param.get("Ke").and_then(|s| parse_vec3(s)))
        .unwrap_or(Vec3::ZERO)
        .max(Vec3::ZERO);
    // `d` is opacity; `Tr` (some exporters) is transparency.
    let transparency = m
        .dissolve
        .map(|d| 1.0 - d)
        .or_else(|| {
            m.unknown_param
                .get("Tr")
                .and_then(|s| s.trim().parse().ok())
        })
        .unwrap_or(0.0)
        .clamp(0.0, 1.0);
    Material {
        ambient: rgb(m.ambient, defaults.ambient),
        diffuse: rgb(m.diffuse, defaults.diffuse),
        specular: rgb(m.specular, defaults.specular),
        shininess: m
            .shininess
            .filter(|s| s.is_finite())
            .map_or(defaults.shininess, |s| s.max(0.0)),
        emission,
        reflectivity: Vec3::ZERO,
        transparency: Vec3::splat(transparency),
        ior: m
            .optical_density
            .filter(|n| n.is_finite() && *n > 0.0)
            .unwrap_or(defaults.ior),
    }
}

fn parse_vec3(s: &str) -> Option<Vec3> {
    let v: Vec<f32> = s
        .split_whitespace()
        .filter_map(|t| t.parse().ok())
        .collect();
    (v.len() == 3).then(|| Vec3::new(v[0], v[1], v[2]))
}

/// Checks every `v` and `f` line: numbers parse, coordinates are finite, face indices refer to
/// vertices that exist. Errors carry the line and the offending token.
fn check_obj_lines(path: &Path, text: &str) -> Result<()> {
    let mut vertices: i64 = 0;
    let mut offset = 0usize;
    for line in text.split_inclusive('\n') {
        let line_start = offset;
        offset += line.len();
        let content = line.split('#').next().unwrap_or("");
        let mut tokens = content.split_whitespace();
        let token_span = |token: &str| {
            // Tokens are slices of `line`, so their address gives their byte offset.
            let start = line_start + (token.as_ptr() as usize - line.as_ptr() as usize);
            start..start + token.len()
        };
        match tokens.next() {
            Some("v") => {
                let coords: Vec<&str> = tokens.take(3).collect();
                if coords.len() < 3 {
                    let at = line_start..line_start + content.trim_end().len();
                    return Err(Diagnostic::at_bytes(
                        path,
                        text,
                        at,
                        "a vertex needs three coordinates",
                        "expected `v x y z`",
                    )
                    .into());
                }
                for c in coords {
                    match c.parse::<f32>() {
                        Ok(x) if x.is_finite() => {}
                        Ok(_) => {
                            return Err(Diagnostic::at_bytes(
                                path,
                                text,
                                token_span(c),
                                format!("vertex coordinate `{c}` is not finite"),
                                "NaN or infinite coordinate",
                            )
                            .into());
                        }
                        Err(_) => {
                            return Err(Diagnostic::at_bytes(
                                path,
                                text,
                                token_span(c),
                                format!("vertex coordinate `{c}` is not a number"),
                                "expected a number",
                            )
                            .into());
                        }
                    }
                }
                vertices += 1;
            }
            Some("f") => {
                let corners: Vec<&str> = tokens.collect();
                if corners.len() < 3 {
                    let at = line_start..line_start + content.trim_end().len();
                    return Err(Diagnostic::at_bytes(
                        path,
                        text,
                        at,
                        "a face needs at least three corners",
                        "expected `f a b c`",
                    )
                    .into());
                }
                for c in corners {
                    let index = c.split('/').next().unwrap_or("");
                    let valid = match index.parse::<i64>() {
                        Ok(i) if i > 0 => i <= vertices,
                        Ok(i) if i < 0 => -i <= vertices,
                        _ => false,
                    };
                    if !valid {
                        return Err(Diagnostic::at_bytes(
                            path,
                            text,
                            token_span(c),
                            format!(
                                "face corner `{c}` does not name one of the {vertices} vertices defined before this line"
                            ),
                            "vertex index out of range",
                        )
                        .with_help("OBJ indices start at 1 (negative ones count back from the last vertex)")
                        .into());
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quad_is_fan_triangulated_and_degenerates_are_skipped() {
        let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\nf 1 1 2\n";
        let m = parse_obj(Path::new("q.obj"), obj).expect("valid OBJ");
        assert_eq!(m.triangles.len(), 2);
        assert_eq!(m.degenerate_skipped, 1);
        assert_eq!(
            m.triangles[1],
            [Vec3::ZERO, Vec3::new(1., 1., 0.), Vec3::new(0., 1., 0.)]
        );
    }

    #[test]
    fn index_out_of_range_names_line_and_column() {
        let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 7\n";
        let Err(Error::Located(d)) = parse_obj(Path::new("bad.obj"), obj) else {
            panic!("expected a located error");
        };
        assert_eq!((d.line, d.column), (4, 7));
        assert!(
            d.message
                .contains("`7` does not name one of the 3 vertices"),
            "{}",
            d.message
        );
    }

    #[test]
    fn nan_vertex_is_an_error_with_its_line() {
        let obj = "v 0 0 0\nv nan 0 0\n";
        let Err(Error::Located(d)) = parse_obj(Path::new("nan.obj"), obj) else {
            panic!("expected a located error");
        };
        assert_eq!((d.line, d.column), (2, 3));
    }

    #[test]
    fn malformed_number_is_an_error() {
        let obj = "v 0 0 zero\n";
        let Err(Error::Located(d)) = parse_obj(Path::new("m.obj"), obj) else {
            panic!("expected a located error");
        };
        assert_eq!((d.line, d.column), (1, 7));
        assert!(d.message.contains("`zero` is not a number"));
    }
}
