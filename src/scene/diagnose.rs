//! ron's parse errors as messages for the scene's author.
//!
//! ron speaks of Rust types (`struct Vec3`, `enum Component`); a scene author wrote vectors,
//! components and fields. [`ron_diagnostic`] rewrites each error in the author's words, names
//! the field and entity of a value that breaks its rule (with [`super::locate`]), suggests the
//! feny word for a misspelt one or for a POV-Ray or Blender habit, and points at what is wrong.

use std::path::Path;

use super::locate;
use crate::error::{Diagnostic, nearest};

/// Words from other renderers (POV-Ray, Blender) and their feny field, per component:
/// `(components, words, feny field, note)`. Words are compared lowercase without `_`, `-` or
/// blanks, so `Base Color`, `base_color` and `BaseColor` are one word. A note-only entry (empty
/// field) explains a word that has no single counterpart.
const FOREIGN_FIELDS: &[(&[&str], &[&str], &str, &str)] = &[
    (&["Transform"], &["rotate", "rot"], "rotation", ""),
    (
        &["Transform"],
        &["translate", "position", "location", "offset", "move"],
        "translation",
        "",
    ),
    (&["Transform"], &["size", "scaling"], "scale", ""),
    (
        &["Camera"],
        &["location", "position", "from", "origin", "pos"],
        "eye",
        "",
    ),
    (
        &["Camera"],
        &["lookat", "at", "to", "center", "focus", "pointat"],
        "target",
        "",
    ),
    (&["Camera"], &["sky", "upvector"], "up", ""),
    (
        &["Camera"],
        &["angle", "fieldofview", "fovy", "lens"],
        "fov",
        " (feny's `fov` is the full vertical angle in degrees)",
    ),
    (
        &["PointLight", "SpotLight"],
        &["location", "pos", "origin", "from"],
        "position",
        "",
    ),
    (
        &["PointLight", "SpotLight", "DirectionalLight"],
        &["color", "colour", "rgb", "lightcolor"],
        "diffuse",
        " (a light's colour is its `diffuse` intensity, and `specular` for highlights)",
    ),
    (
        &["PointLight", "SpotLight", "DirectionalLight"],
        &["power", "strength", "energy", "brightness"],
        "intensity",
        "",
    ),
    (
        &["PointLight", "SpotLight"],
        &["falloff", "fade", "fadedistance", "fadepower"],
        "attenuation",
        "",
    ),
    (
        &["SpotLight"],
        &["angle", "radius", "spotsize", "coneangle", "spotangle"],
        "half_angle",
        " (the angle in degrees between the axis and the cone's edge)",
    ),
    (
        &["SpotLight"],
        &["pointat", "direction", "dir"],
        "axis",
        " (a direction from the light, not a point)",
    ),
    (
        &["SpotLight"],
        &["tightness", "blend", "spotblend"],
        "exponent",
        "",
    ),
    (
        &["DirectionalLight"],
        &["dir", "pointat", "axis"],
        "direction",
        "",
    ),
    (
        &["Material"],
        &[
            "color",
            "colour",
            "pigment",
            "basecolor",
            "albedo",
            "diffusecolor",
            "rgb",
        ],
        "diffuse",
        "",
    ),
    (
        &["Material"],
        &["emit", "emissive", "emissioncolor", "emissionstrength"],
        "emission",
        "",
    ),
    (
        &["Material"],
        &[
            "roughness",
            "phongsize",
            "glossiness",
            "specularexponent",
            "ns",
        ],
        "shininess",
        " (feny uses a Phong exponent: a smooth surface has a high `shininess`)",
    ),
    (
        &["Material"],
        &["phong", "specularcolor", "ks"],
        "specular",
        "",
    ),
    (
        &["Material"],
        &["metallic", "reflection", "mirror", "reflect"],
        "reflectivity",
        "",
    ),
    (
        &["Material"],
        &["transmission", "transmit", "filter", "alpha", "opacity"],
        "transparency",
        "",
    ),
    (
        &["Material"],
        &["finish"],
        "",
        "POV-Ray's `finish` settings are Material fields here: `ambient`, `diffuse`, `specular`, `shininess`, `reflectivity`",
    ),
    (
        &["Settings"],
        &["spp", "samplesperpixel", "antialias", "aa"],
        "samples",
        "",
    ),
    (
        &["Settings"],
        &["backgroundcolor", "bg", "sky", "world"],
        "background",
        "",
    ),
    (
        &["Settings"],
        &["maxtracelevel", "depth", "bounces", "maxbounces"],
        "max_depth",
        "",
    ),
    (&["Settings"], &["framerate", "framespersecond"], "fps", ""),
    (
        &["Settings"],
        &["resolution", "size"],
        "width",
        " and `height`",
    ),
];

/// Components named as other renderers name them: `(words, feny component, note)`.
const FOREIGN_COMPONENTS: &[(&[&str], &str, &str)] = &[
    (
        &["lightsource", "light", "pointlight", "lamp", "point"],
        "PointLight",
        "",
    ),
    (
        &["sun", "sunlight", "distantlight", "parallel"],
        "DirectionalLight",
        "",
    ),
    (&["spotlight", "spot", "spotlamp"], "SpotLight", ""),
    (&["box", "cube"], "Cuboid", ""),
    (&["ball", "uvsphere", "icosphere"], "Sphere", ""),
    (&["mesh2", "obj", "object", "model"], "Mesh", ""),
    (
        &[
            "pigment",
            "texture",
            "finish",
            "color",
            "colour",
            "shader",
            "bsdf",
            "principledbsdf",
        ],
        "Material",
        " (write the surface as `Material(diffuse: (r, g, b), …)`)",
    ),
    (
        &["rotate", "translate", "scale", "matrix"],
        "Transform",
        " (e.g. `Transform(rotation: (0, 45, 0), scale: (2, 2, 2))`)",
    ),
];

/// `Base Color` → `basecolor`.
fn folded(word: &str) -> String {
    word.chars()
        .filter(|c| !matches!(c, '_' | '-' | ' '))
        .flat_map(char::to_lowercase)
        .collect()
}

/// The help for a field feny does not know: a foreign word's counterpart, else the nearest
/// spelling.
fn field_help(outer: Option<&str>, found: &str, expected: &[&str]) -> Option<String> {
    let word = folded(found);
    let placement = [
        "rotate",
        "rotation",
        "translate",
        "translation",
        "scale",
        "position",
    ];
    let placed = ["Sphere", "Plane", "Cuboid", "Triangle", "Mesh"];
    if outer.is_some_and(|o| placed.contains(&o)) && placement.contains(&word.as_str()) {
        return Some(
            "an entity is moved, turned and sized by its own `Transform(translation: …, rotation: …, scale: …)`"
                .into(),
        );
    }
    for (components, words, field, note) in FOREIGN_FIELDS {
        if !outer.is_some_and(|o| components.contains(&o)) || !words.contains(&word.as_str()) {
            continue;
        }
        if field.is_empty() {
            return Some((*note).to_owned());
        }
        if expected.contains(field) {
            return Some(format!("did you mean `{field}`?{note}"));
        }
    }
    nearest(found, expected.iter().copied()).map(|n| format!("did you mean `{n}`?"))
}

/// The help for a component feny does not know (see [`field_help`]).
fn component_help(found: &str, expected: &[&str]) -> Option<String> {
    let word = folded(found);
    for (words, component, note) in FOREIGN_COMPONENTS {
        if words.contains(&word.as_str()) && expected.contains(component) {
            return Some(format!("did you mean `{component}`?{note}"));
        }
    }
    nearest(found, expected.iter().copied()).map(|n| format!("did you mean `{n}`?"))
}

/// A Rust type ron names, as the scene author knows it.
fn type_phrase(name: &str) -> String {
    match name {
        "Vec3" => "a vector".into(),
        "SceneFile" => "the scene file".into(),
        "IncludedFile" => "the included file".into(),
        "Settings" => "`settings`".into(),
        "LightTracks" => "the light's tracks".into(),
        "MaterialTracks" => "the material's tracks".into(),
        "CameraTracks" => "the camera's tracks".into(),
        "Step" | "Spiral" => format!("the {} of a Repeat", name.to_ascii_lowercase()),
        "Component" => "components".into(),
        "SpecularModel" => "specular models".into(),
        "Encoding" => "encodings".into(),
        "Mode" => "modes".into(),
        "Track" | "Interpolation" => "interpolations".into(),
        other => format!("`{other}`"),
    }
}

/// "expected `radius`", "expected one of `a`, `b` or `c`".
fn one_of(expected: &[&str]) -> String {
    match expected {
        [] => "nothing is expected here".into(),
        [one] => format!("expected `{one}`"),
        [init @ .., last] => format!(
            "expected one of {} or `{last}`",
            init.iter()
                .map(|w| format!("`{w}`"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A sentence that names no Rust type: ron's own words for the errors that do not mention
/// one, rewritten ones for those that do.
fn message(code: &ron::Error) -> String {
    use ron::Error as E;
    match code {
        E::ExpectedNamedStructLike("Vec3") => "expected a vector `(x, y, z)`".into(),
        E::ExpectedNamedStructLike(name @ ("SceneFile" | "IncludedFile")) => format!(
            "expected {}: one parenthesised list of sections such as `(entities: [...])`",
            type_phrase(name)
        ),
        E::ExpectedNamedStructLike(name) => {
            format!("expected `(` and the fields of {}", type_phrase(name))
        }
        E::ExpectedDifferentStructName { expected, found } => format!(
            "expected {}, found the name `{found}`",
            type_phrase(expected)
        ),
        E::ExpectedStructName(name) => format!("expected {} here", type_phrase(name)),
        E::NoSuchStructField {
            expected,
            found,
            outer,
        } => format!(
            "unknown field `{found}`{}, {}",
            outer
                .as_deref()
                .map_or_else(String::new, |o| format!(" in {}", type_phrase(o))),
            one_of(expected)
        ),
        E::NoSuchEnumVariant {
            expected,
            found,
            outer,
        } => {
            let kind = match outer.as_deref() {
                Some("Component") => "component",
                Some("SpecularModel") => "specular model",
                Some("Encoding") => "encoding",
                Some("Mode") => "mode",
                Some("Track" | "Interpolation") => "interpolation",
                _ => "name",
            };
            format!("unknown {kind} `{found}`, {}", one_of(expected))
        }
        E::MissingStructField { field, outer } => format!(
            "missing field `{field}`{}",
            outer
                .as_deref()
                .map_or_else(String::new, |o| format!(" in {}", type_phrase(o)))
        ),
        E::DuplicateStructField { field, outer } => format!(
            "the field `{field}` is given twice{}",
            outer
                .as_deref()
                .map_or_else(String::new, |o| format!(" in {}", type_phrase(o)))
        ),
        E::InvalidValueForType { expected, found } => {
            format!("expected {}, found {found}", without_type_names(expected))
        }
        E::ExpectedDifferentLength { expected, found } => format!(
            "expected {}, found {found} value{}",
            without_type_names(expected),
            if *found == 1 { "" } else { "s" }
        ),
        E::Message(text) => without_type_names(text),
        E::UnclosedBlockComment => "this block comment is never closed".into(),
        other => other.to_string(),
    }
}

/// serde's `struct Vec3` and `enum Component` in a sentence, in the author's words.
fn without_type_names(text: &str) -> String {
    let mut out = text.to_owned();
    for (rust, author) in [
        ("struct Vec3", "a vector `(x, y, z)`"),
        ("struct `Vec3`", "a vector `(x, y, z)`"),
        ("a sequence of 3 f32 values", "a vector `(x, y, z)`"),
        ("enum Component", "a component"),
        ("f32", "number"),
        ("u32", "whole number"),
    ] {
        out = out.replace(rust, author);
    }
    out
}

/// A ron parse error as a located diagnostic in the author's words, with a "did you mean".
pub fn ron_diagnostic(path: &Path, source: &str, e: &ron::error::SpannedError) -> Diagnostic {
    use ron::Error as E;
    // An unclosed block comment: ron stops at the end of the file; the author needs the `/*`.
    if matches!(e.code, E::UnclosedBlockComment)
        && let Some(open) = locate::unclosed_block_comment(source)
    {
        return Diagnostic::at_bytes(
            path,
            source,
            open..open + 2,
            message(&e.code),
            "opened here",
        )
        .with_help(
            "close it with `*/`; block comments nest, so each `/*` inside it needs its own `*/`",
        );
    }

    // Locate the error: ron's span may start at the blank before the value, and a bad tuple
    // value (e.g. a vector) is reported at its closing parenthesis; point at the whole value.
    let start = (e.span.start.line, e.span.start.col);
    let end = (e.span.end.line, e.span.end.col);
    let mut d = Diagnostic::at_position(path, source, start, end, message(&e.code), "");
    let mut span = d.span.clone();
    let skipped = source[span.clone()].len() - source[span.clone()].trim_start().len();
    if let Some(first) = source[span.start + skipped..].chars().next()
        && skipped > 0
        && !first.is_whitespace()
    {
        let value = span.start + skipped;
        span = value..span.end.max(value + first.len_utf8());
    }
    if source[span.start..].starts_with(')')
        && let Some(open) = locate::matching_open_paren(source, span.start)
    {
        span = open..span.start + 1;
    }
    // The value written there: a whole number token (ron may underline its first character).
    let found = &source[span.start..];
    let token = found
        .char_indices()
        .find(|(_, c)| !(c.is_alphanumeric() || matches!(c, '+' | '-' | '.' | '_')))
        .map_or(found.len(), |(i, _)| i);
    let found = if token > 0 {
        &found[..token]
    } else {
        &source[span.clone()]
    };

    // Label, help, and for a value that breaks its rule, the field and entity it belongs to.
    let (label, help): (&str, Option<String>) = match &e.code {
        E::NoSuchStructField {
            expected,
            found,
            outer,
        } => (
            "unknown field",
            field_help(outer.as_deref(), found, expected),
        ),
        E::NoSuchEnumVariant {
            expected,
            found,
            outer,
        } if outer.as_deref() == Some("Component") => {
            ("unknown component", component_help(found, expected))
        }
        E::NoSuchEnumVariant {
            expected, found, ..
        } => (
            "unknown name",
            nearest(found, expected.iter().copied()).map(|n| format!("did you mean `{n}`?")),
        ),
        E::MissingStructField { field, .. } => ("incomplete", Some(format!("add `{field}: ...`"))),
        E::ExpectedDifferentLength { .. } => ("wrong number of values", None),
        E::Message(rule) if rule.starts_with("must ") => {
            // The checks in `validate` say what the value must be; the text says whose it is.
            if let Some(subject) = locate::value_context(source, span.start).subject() {
                d.message = format!("{subject} {rule}");
            } else {
                d.message = format!("this value {rule}");
            }
            ("invalid value", None)
        }
        E::Message(_) => ("invalid value", None),
        E::ExpectedFloat => ("expected a number here", None),
        E::ExpectedInteger => (
            "expected a whole number here",
            Some("this field takes an integer, e.g. `8`, not `8.5`".into()),
        ),
        E::ExpectedBoolean => ("expected `true` or `false`", None),
        E::ExpectedNamedStructLike("Vec3") => (
            "expected a vector here",
            Some(match found.parse::<f32>() {
                Ok(_) => format!(
                    "a vector has three components, one per axis: the same value on every axis is `({found}, {found}, {found})`"
                ),
                Err(_) => "vectors and colours are written as three numbers in parentheses, e.g. `(0, 1, 0)`".into(),
            }),
        ),
        E::ExpectedStructLike | E::ExpectedNamedStructLike(_) => (
            "expected `(` here",
            Some("this value is written in parentheses, e.g. `(radius: 1)` or `(0, 1, 0)`".into()),
        ),
        E::ExpectedString => (
            "expected a quoted string",
            Some("names and file paths are written in double quotes".into()),
        ),
        E::ExpectedMapColon => match locate::identifier_before(source, span.start) {
            // `scale 5`, as POV-Ray writes it.
            Some(field) => {
                d.message = format!("expected `:` after the field name `{field}`");
                let value = if found.parse::<f32>().is_ok() && field == "scale" {
                    format!("({found}, {found}, {found})")
                } else {
                    found.to_owned()
                };
                (
                    "expected `:` before this value",
                    Some(format!(
                        "fields are written `name: value`, e.g. `{field}: {value}`"
                    )),
                )
            }
            None => ("expected `:` here", None),
        },
        E::Eof => (
            "the file ends here",
            Some("a parenthesis or bracket opened earlier is not closed".into()),
        ),
        _ => (
            "here",
            Some("check the line before for a missing comma, parenthesis or bracket".into()),
        ),
    };
    d = Diagnostic::at_bytes(path, source, span, d.message, label);
    if let Some(h) = help {
        d = d.with_help(h);
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_foreign_word_suggests_a_field_its_component_has() {
        use crate::scene::{Camera, DirectionalLight, Material, PointLight, SpotLight, Transform};
        // The fields of each component, as serde lists them in its errors.
        let fields = |component: &str| -> Vec<&'static str> {
            let text = format!("{component}(no_such_field: 0)");
            let options = super::super::ron_options();
            let code = match component {
                "Transform" => options.from_str::<Transform>(&text).map(|_| ()),
                "Camera" => options.from_str::<Camera>(&text).map(|_| ()),
                "PointLight" => options.from_str::<PointLight>(&text).map(|_| ()),
                "SpotLight" => options.from_str::<SpotLight>(&text).map(|_| ()),
                "DirectionalLight" => options.from_str::<DirectionalLight>(&text).map(|_| ()),
                "Material" => options.from_str::<Material>(&text).map(|_| ()),
                "Settings" => options
                    .from_str::<crate::scene::Settings>("(no_such_field: 0)")
                    .map(|_| ()),
                other => panic!("no field list for {other}"),
            };
            match code {
                Err(ron::error::SpannedError {
                    code: ron::Error::NoSuchStructField { expected, .. },
                    ..
                }) => expected.to_vec(),
                other => panic!("{component}: {other:?}"),
            }
        };
        for (components, _, field, _) in FOREIGN_FIELDS {
            for c in *components {
                if !field.is_empty() {
                    assert!(fields(c).contains(field), "{c} has no `{field}`");
                }
            }
        }
    }

    #[test]
    fn foreign_words_are_folded_before_lookup() {
        let expected = ["ambient", "diffuse", "shininess", "emission"];
        assert_eq!(
            field_help(Some("Material"), "Base Color", &expected).as_deref(),
            Some("did you mean `diffuse`?")
        );
        assert_eq!(
            field_help(Some("Material"), "Emission", &expected).as_deref(),
            Some("did you mean `emission`?")
        );
        assert_eq!(field_help(Some("Camera"), "radius", &expected), None);
        assert_eq!(
            component_help("light_source", &["PointLight", "Sphere"]).as_deref(),
            Some("did you mean `PointLight`?")
        );
    }
}
