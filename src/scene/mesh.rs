//! Wavefront OBJ meshes: loading with `tobj`, MTL materials mapped onto the lecture's material,
//! and errors that name the file and line.

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use super::components::Material;
use super::texture::{TextureBinding, TextureSlot, TextureStore, Wrap};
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
    /// Per-corner texture coordinates (`vt u v`), where the file has them for every triangle.
    pub uvs: Option<Vec<[Vec2; 3]>>,
    /// Per triangle, an index into `materials` (`u32::MAX`: the file gave none).
    pub triangle_materials: Vec<u32>,
    /// The file's MTL materials mapped onto the lecture's model.
    pub materials: Vec<Material>,
    /// Names of `materials`.
    pub material_names: Vec<String>,
    /// Triangles dropped because they had zero area.
    pub degenerate_skipped: usize,
}

/// The largest OBJ text feny reads (bytes, after decompression): tobj keeps several copies
/// of what it parses, so this bounds the loader's memory to a few GiB.
pub const MAX_MESH_BYTES: u64 = 512 << 20;
/// The largest MTL file feny reads (bytes): materials are a few lines each.
pub const MAX_MTL_BYTES: u64 = 16 << 20;

/// Reads an OBJ file (or `.obj.gz`) with its MTL library, reading its textures into a store
/// of its own (see [`load_obj_with`]).
pub fn load_obj(path: &Path) -> Result<MeshAsset> {
    load_obj_with(path, &mut TextureStore::default())
}

/// Reads an OBJ file (or `.obj.gz`) with its MTL library; the textures its materials name
/// (`map_Ka`, `map_Kd`, `map_Ks`, `map_d`) go into `textures`, each file once.
pub fn load_obj_with(path: &Path, textures: &mut TextureStore) -> Result<MeshAsset> {
    let bytes = crate::error::read_input_file(path, "mesh file", MAX_MESH_BYTES)?;
    let bytes = if path.extension().is_some_and(|e| e == "gz") {
        let mut out = Vec::new();
        // A small .gz can expand to any size: stop one byte past the cap.
        flate2::read::GzDecoder::new(&bytes[..])
            .take(MAX_MESH_BYTES + 1)
            .read_to_end(&mut out)
            .map_err(|e| Error::io(path, "cannot decompress the mesh file", e))?;
        if out.len() as u64 > MAX_MESH_BYTES {
            return Err(Error::File {
                path: path.to_path_buf(),
                message: format!(
                    "the mesh file decompresses to more than the {MAX_MESH_BYTES} bytes feny reads"
                ),
            });
        }
        out
    } else {
        bytes
    };
    let text = crate::error::utf8_text(path, bytes, "mesh file")?;
    parse_obj_with(path, &text, textures)
}

/// Parses OBJ text; `path` locates the MTL files and names the file in errors. Textures go
/// into a store of its own.
pub fn parse_obj(path: &Path, text: &str) -> Result<MeshAsset> {
    parse_obj_with(path, text, &mut TextureStore::default())
}

/// Parses OBJ text, reading the textures its materials name into `textures`.
pub fn parse_obj_with(path: &Path, text: &str, textures: &mut TextureStore) -> Result<MeshAsset> {
    // First our own pass over every line tobj parses, mirroring its rules: tobj reports
    // malformed lines without a line number (and accepts NaN coordinates), so we find those
    // here with their line and column. After this pass tobj cannot fail on the OBJ text.
    check_obj_lines(path, text)?;
    // tobj takes `#` as a comment only at the start of a line; we allow one after the values.
    let stripped;
    let text = if text.contains('#') {
        stripped = strip_value_comments(text);
        stripped.as_str()
    } else {
        text
    };

    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let base = path.parent().unwrap_or(Path::new("."));
    // An MTL file that is missing is not fatal (the scene's default material is used); one
    // that is malformed, too large or not a regular file is, with its location.
    let mtl_error: std::cell::RefCell<Option<Error>> = std::cell::RefCell::new(None);
    // Each MTL library read, with its text and how many materials it gave, in order: their
    // texture names are relative to it, and their errors point into it.
    let libraries: std::cell::RefCell<Vec<(PathBuf, String, usize)>> = Default::default();
    let loaded = tobj::load_obj_buf(&mut text.as_bytes(), &options, |mtl| {
        let file = base.join(mtl);
        if mtl_error.borrow().is_some() || !file.exists() {
            return Err(tobj::LoadError::OpenFileFailed);
        }
        match load_mtl(&file) {
            Ok((mtl_text, result)) => {
                let count = result.as_ref().map_or(0, |(m, _)| m.len());
                libraries.borrow_mut().push((file, mtl_text, count));
                result
            }
            Err(e) => {
                *mtl_error.borrow_mut() = Some(at_mtllib(path, text, &mtl.to_string_lossy(), e));
                Err(tobj::LoadError::MaterialParseError)
            }
        }
    });
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    let (models, materials) = loaded.map_err(|e| Error::File {
        path: path.to_path_buf(),
        message: format!("cannot parse the OBJ file: {e}"),
    })?;
    let materials = materials.unwrap_or_default();

    let mut asset = MeshAsset {
        path: path.to_path_buf(),
        materials: materials.iter().map(mtl_to_material).collect(),
        material_names: materials.iter().map(|m| m.name.clone()).collect(),
        ..Default::default()
    };
    // Texture maps, each relative to the MTL library that names it.
    let libraries = libraries.into_inner();
    let mut library_of = libraries
        .iter()
        .flat_map(|(file, mtl_text, count)| std::iter::repeat_n((file, mtl_text), *count));
    for (material, m) in asset.materials.iter_mut().zip(&materials) {
        let Some((file, mtl_text)) = library_of.next() else {
            break;
        };
        bind_mtl_maps(file, mtl_text, m, material, textures)?;
    }
    let mut normals: Vec<[Vec3; 3]> = Vec::new();
    let mut uvs: Vec<[Vec2; 3]> = Vec::new();
    let mut all_have_normals = true;
    let mut any_has_uvs = false;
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
        let has_uvs =
            !mesh.texcoords.is_empty() && mesh.texcoord_indices.len() == mesh.indices.len();
        any_has_uvs |= has_uvs;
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
            // A triangle without `vt` (or with a non-finite one) reads its textures at (0, 0).
            let uv = |k: usize| {
                let i = has_uvs.then(|| mesh.texcoord_indices[f * 3 + k] as usize * 2);
                i.and_then(|i| {
                    Some(Vec2::new(
                        *mesh.texcoords.get(i)?,
                        *mesh.texcoords.get(i + 1)?,
                    ))
                })
                .filter(|uv| uv.is_finite())
                .unwrap_or(Vec2::ZERO)
            };
            uvs.push([uv(0), uv(1), uv(2)]);
        }
    }
    if all_have_normals && !asset.triangles.is_empty() {
        asset.normals = Some(normals);
    }
    if any_has_uvs && !asset.triangles.is_empty() {
        asset.uvs = Some(uvs);
    }
    Ok(asset)
}

/// Reads the texture maps of one MTL material (`map_Ka`, `map_Kd`, `map_Ks`, `map_d`), names
/// relative to its library `file`, into `textures`, and sets the material's slots. A texture
/// that cannot be read is an error at the MTL line naming it.
fn bind_mtl_maps(
    file: &Path,
    mtl_text: &str,
    m: &tobj::Material,
    material: &mut Material,
    textures: &mut TextureStore,
) -> Result<()> {
    let base = file.parent().unwrap_or(Path::new("."));
    let maps: [(&str, &Option<String>, &mut TextureSlot); 4] = [
        ("map_Ka", &m.ambient_texture, &mut material.ambient_map),
        ("map_Kd", &m.diffuse_texture, &mut material.diffuse_map),
        ("map_Ks", &m.specular_texture, &mut material.specular_map),
        ("map_d", &m.dissolve_texture, &mut material.alpha_map),
    ];
    for (keyword, name, slot) in maps {
        let Some(name) = name.as_deref().map(str::trim).filter(|n| !n.is_empty()) else {
            continue;
        };
        let path = base.join(name);
        let image = textures.image(&path).map_err(|reason| {
            let span = map_line_span(mtl_text, &m.name, keyword, name);
            located(
                file,
                mtl_text,
                span,
                format!("texture `{}`: {reason}", path.display()),
                "this texture",
            )
        })?;
        *slot = textures.bind(TextureBinding {
            image,
            scale: Vec2::ONE,
            offset: Vec2::ZERO,
            wrap: Wrap::Repeat,
            filter: Default::default(),
        });
    }
    Ok(())
}

/// The byte range of the file name on the `keyword name` line of material `material` in an
/// MTL text (the whole text's start if not found).
fn map_line_span(text: &str, material: &str, keyword: &str, name: &str) -> std::ops::Range<usize> {
    let mut offset = 0;
    let mut in_material = false;
    for line in text.split_inclusive('\n') {
        let mut tokens = line.split_whitespace();
        match tokens.next() {
            Some("newmtl") => {
                in_material = line
                    .split_once("newmtl")
                    .is_some_and(|(_, n)| n.trim() == material);
            }
            Some(k) if in_material && k.eq_ignore_ascii_case(keyword) => {
                if let Some(at) = line.find(name) {
                    return offset + at..offset + at + name.len();
                }
            }
            _ => {}
        }
        offset += line.len();
    }
    0..0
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
        ..defaults
    }
}

fn parse_vec3(s: &str) -> Option<Vec3> {
    let v: Vec<f32> = s
        .split_whitespace()
        .filter_map(|t| t.parse().ok())
        .collect();
    (v.len() == 3).then(|| Vec3::new(v[0], v[1], v[2]))
}

/// An MTL library's error without a location of its own (unreadable, too large, not a
/// regular file) located at the OBJ line that names the library; located ones stay as they
/// are (they point into the MTL file).
fn at_mtllib(path: &Path, text: &str, mtl: &str, error: Error) -> Error {
    let message = match &error {
        Error::File { message, .. } => message.clone(),
        Error::Io { action, source, .. } => format!("{action}: {source}"),
        _ => return error,
    };
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim();
        if trimmed.starts_with("mtllib")
            && line.split_once(' ').is_some_and(|(_, m)| m.trim() == mtl)
        {
            let start = offset + (line.len() - line.trim_start().len());
            return Diagnostic::at_bytes(
                path,
                text,
                start..start + trimmed.len(),
                format!("MTL library `{mtl}`: {message}"),
                "named here",
            )
            .into();
        }
        offset += line.len();
    }
    error
}

/// The byte range of `token`, a slice of `line`, which starts at byte `line_start` of the
/// text.
fn token_span(line: &str, line_start: usize, token: &str) -> std::ops::Range<usize> {
    let start = line_start + (token.as_ptr() as usize - line.as_ptr() as usize);
    start..start + token.len()
}

/// A located mesh or MTL error.
fn located(
    path: &Path,
    text: &str,
    at: std::ops::Range<usize>,
    message: String,
    label: &str,
) -> Error {
    Diagnostic::at_bytes(path, text, at, message, label).into()
}

/// The part of an OBJ value line before a `#` comment.
fn before_comment(line: &str) -> &str {
    line.split('#').next().unwrap_or("")
}

/// OBJ text with `#` comments removed from the value lines (`v`, `vt`, `vn`, `f`, `l`), the
/// only lines whose comments tobj would read as values.
fn strip_value_comments(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let first = line.split_whitespace().next();
        if matches!(first, Some("v" | "vt" | "vn" | "f" | "l")) && line.contains('#') {
            out.push_str(before_comment(line));
            out.push('\n');
        } else {
            out.push_str(line);
        }
    }
    out
}

/// Checks every line tobj would reject (or accept wrongly), mirroring its rules, so that each
/// problem is reported with its line and column: `v x y z [w | r g b]` with finite numbers and
/// `w != 0`, `vt u v`, `vn x y z`, face and line corners `v[/vt][/vn]` that name elements defined
/// before the line, faces of at least three corners, vertex colours on all vertices or none,
/// and `usemtl` with a name.
fn check_obj_lines(path: &Path, text: &str) -> Result<()> {
    // Elements defined so far: positions, texture coordinates, normals, coloured vertices.
    let (mut positions, mut texcoords, mut normals) = (0i64, 0i64, 0i64);
    let mut coloured: Option<bool> = None;
    let mut offset = 0usize;
    for line in text.split_inclusive('\n') {
        let line_start = offset;
        offset += line.len();
        let content = before_comment(line);
        let mut tokens = content.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        let span = |token: &str| token_span(line, line_start, token);
        let whole_line = line_start..line_start + content.trim_end().len();
        let number = |token: &str, what: &str| -> Result<f32> {
            match token.parse::<f32>() {
                Ok(x) if x.is_finite() => Ok(x),
                Ok(_) => Err(located(
                    path,
                    text,
                    span(token),
                    format!("{what} `{token}` is not finite"),
                    "NaN or infinite value",
                )),
                Err(_) => Err(located(
                    path,
                    text,
                    span(token),
                    format!("{what} `{token}` is not a number"),
                    "expected a number",
                )),
            }
        };
        let values: Vec<&str> = tokens.collect();
        // `needed` numbers after the keyword, else an error naming the expected form.
        let count = |needed: usize, form: &str, what: &str| -> Result<()> {
            if values.len() < needed {
                return Err(located(
                    path,
                    text,
                    whole_line.clone(),
                    format!("{what} needs {needed} numbers"),
                    &format!("expected `{form}`"),
                ));
            }
            Ok(())
        };
        match keyword {
            "v" => {
                count(3, "v x y z", "a vertex")?;
                let mut xyz = [0.0f32; 3];
                for (c, token) in xyz.iter_mut().zip(&values) {
                    *c = number(token, "vertex coordinate")?;
                }
                let has_colour = match &values[3..] {
                    [] => false,
                    [w] => {
                        let w_value = number(w, "vertex weight")?;
                        if w_value == 0.0 {
                            return Err(located(
                                path,
                                text,
                                span(w),
                                "vertex weight `w` is 0 (the coordinates are divided by it)".into(),
                                "w must not be 0",
                            ));
                        }
                        if xyz.iter().any(|c| !(c / w_value).is_finite()) {
                            return Err(located(
                                path,
                                text,
                                span(w),
                                format!("dividing the coordinates by w = `{w}` overflows"),
                                "too small a weight",
                            ));
                        }
                        false
                    }
                    [r, g, b] => {
                        for c in [r, g, b] {
                            number(c, "vertex colour")?;
                        }
                        true
                    }
                    _ => {
                        return Err(located(
                            path,
                            text,
                            whole_line,
                            format!(
                                "a vertex has 3 coordinates, then a weight or 3 colour values, not {} values",
                                values.len()
                            ),
                            "expected `v x y z`, `v x y z w` or `v x y z r g b`",
                        ));
                    }
                };
                if *coloured.get_or_insert(has_colour) != has_colour {
                    return Err(located(
                        path,
                        text,
                        whole_line,
                        "some vertices have colours and others not".into(),
                        if has_colour {
                            "this vertex has a colour, earlier ones none"
                        } else {
                            "this vertex has no colour, earlier ones do"
                        },
                    ));
                }
                positions += 1;
            }
            "vt" => {
                count(2, "vt u v", "a texture coordinate")?;
                for token in &values[..2] {
                    number(token, "texture coordinate")?;
                }
                texcoords += 1;
            }
            "vn" => {
                count(3, "vn x y z", "a normal")?;
                for token in &values[..3] {
                    number(token, "normal component")?;
                }
                normals += 1;
            }
            "f" | "l" => {
                let (needed, form, what) = if keyword == "f" {
                    (3, "f a b c", "a face needs at least three corners")
                } else {
                    (1, "l a b", "a line needs a vertex")
                };
                if values.len() < needed {
                    return Err(located(
                        path,
                        text,
                        whole_line,
                        what.into(),
                        &format!("expected `{form}`"),
                    ));
                }
                for corner in &values {
                    check_corner(
                        path,
                        text,
                        span(corner),
                        corner,
                        [positions, texcoords, normals],
                    )?;
                }
            }
            "usemtl" => {
                // tobj takes the name after the first space.
                let name = content.split_once(' ').map_or("", |(_, n)| n.trim());
                if name.is_empty() {
                    return Err(located(
                        path,
                        text,
                        whole_line,
                        "`usemtl` needs a material name".into(),
                        "expected `usemtl NAME`",
                    ));
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// Checks one face corner `v`, `v/vt`, `v//vn` or `v/vt/vn` against the counts of positions,
/// texture coordinates and normals defined so far.
fn check_corner(
    path: &Path,
    text: &str,
    at: std::ops::Range<usize>,
    corner: &str,
    defined: [i64; 3],
) -> Result<()> {
    const KINDS: [&str; 3] = ["vertices", "texture coordinates", "normals"];
    let parts: Vec<&str> = corner.split('/').collect();
    if parts.len() > 3 || parts[0].is_empty() {
        return Err(located(
            path,
            text,
            at,
            format!("face corner `{corner}` is not of the form v, v/vt, v//vn or v/vt/vn"),
            "malformed corner",
        ));
    }
    for (k, part) in parts.iter().enumerate() {
        if part.is_empty() {
            continue;
        }
        let valid = match part.parse::<i64>() {
            Ok(i) if i > 0 => i <= defined[k],
            Ok(i) if i < 0 => i.checked_neg().is_some_and(|n| n <= defined[k]),
            _ => false,
        };
        if !valid {
            return Err(Diagnostic::at_bytes(
                path,
                text,
                at,
                format!(
                    "face corner `{corner}` does not name one of the {} {} defined before this line",
                    defined[k], KINDS[k]
                ),
                "index out of range",
            )
            .with_help("OBJ indices start at 1 (negative ones count back from the last element)")
            .into());
        }
    }
    Ok(())
}

/// Reads and parses an MTL file, after checking every line tobj parses (it panics on a colour
/// with fewer than three numbers, and reports other problems without a line).
fn load_mtl(path: &Path) -> Result<(String, tobj::MTLLoadResult)> {
    let bytes = crate::error::read_input_file(path, "MTL file", MAX_MTL_BYTES)?;
    let text = crate::error::utf8_text(path, bytes, "MTL file")?;
    let result = parse_mtl(path, &text)?;
    Ok((text, result))
}

/// Parses MTL text (checked line by line first); `path` names it in errors. The inner result
/// is tobj's, whose errors the OBJ loader treats as "no materials".
pub fn parse_mtl(path: &Path, text: &str) -> Result<tobj::MTLLoadResult> {
    check_mtl_lines(path, text)?;
    Ok(tobj::load_mtl_buf(&mut text.as_bytes()))
}

/// Checks the MTL lines tobj parses, with its rules: `newmtl NAME`; `Ka`/`Kd`/`Ks`/`Ke` with
/// three numbers; `Ns`/`Ni`/`d` with a number; `illum` with a whole number 0–255; texture
/// maps with a file name.
pub fn check_mtl_lines(path: &Path, text: &str) -> Result<()> {
    let mut offset = 0usize;
    for line in text.split_inclusive('\n') {
        let line_start = offset;
        offset += line.len();
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        let values: Vec<&str> = tokens.collect();
        let span = |token: &str| token_span(line, line_start, token);
        let trimmed = line.trim_end();
        let whole_line = line_start..line_start + trimmed.len();
        let missing = |form: &str, what: String| -> Error {
            located(
                path,
                text,
                whole_line.clone(),
                what,
                &format!("expected `{form}`"),
            )
        };
        let number = |token: &str| -> Result<()> {
            match token.parse::<f32>() {
                Ok(x) if x.is_finite() => Ok(()),
                _ => Err(located(
                    path,
                    text,
                    span(token),
                    format!("`{keyword}` value `{token}` is not a finite number"),
                    "expected a number",
                )),
            }
        };
        match keyword {
            "newmtl" if values.is_empty() => {
                return Err(missing(
                    "newmtl NAME",
                    "`newmtl` needs a material name".into(),
                ));
            }
            "Ka" | "Kd" | "Ks" | "Ke" => {
                if values.len() < 3 {
                    return Err(missing(
                        &format!("{keyword} r g b"),
                        format!(
                            "`{keyword}` needs three numbers (r g b), not {}",
                            values.len()
                        ),
                    ));
                }
                values[..3].iter().try_for_each(|v| number(v))?;
            }
            "Ns" | "Ni" | "d" => match values.first() {
                None => {
                    return Err(missing(
                        &format!("{keyword} value"),
                        format!("`{keyword}` needs a number"),
                    ));
                }
                Some(v) => number(v)?,
            },
            "illum" => match values.first() {
                None => return Err(missing("illum N", "`illum` needs a whole number".into())),
                Some(v) if v.parse::<u8>().is_err() => {
                    return Err(located(
                        path,
                        text,
                        span(v),
                        format!("`illum` value `{v}` is not a whole number from 0 to 255"),
                        "expected an illumination model number",
                    ));
                }
                Some(_) => {}
            },
            "map_Ka" | "map_Kd" | "map_Ks" | "map_Bump" | "map_bump" | "map_Ns" | "map_ns"
            | "map_NS" | "bump" | "map_d" => {
                // tobj takes the file name from a fixed byte position after the keyword.
                let rest = trimmed.trim_start().get(keyword.len()..).map(str::trim);
                if rest.is_none_or(str::is_empty) {
                    return Err(missing(
                        &format!("{keyword} FILE"),
                        format!("`{keyword}` needs a texture file name"),
                    ));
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
