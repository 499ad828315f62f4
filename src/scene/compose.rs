//! Scenes that compose: `include`, `prefabs` and `Repeat`, expanded into plain entities before
//! any entity is spawned.
//!
//! [`compose`] reads the scene file and every file it includes, merges their materials, prefabs
//! and entities, replaces each `Prefab("name")` by the prefab's components (the entity's own
//! components override those of the same kind), and expands each `Repeat(…)` into its copies.
//! Every component keeps the file and byte span it was written at ([`Origin`]), so the spawner's
//! errors point into the right file, with the include chain.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::ops::Range;
use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Deserialize;

use super::components::{Component, Material, MaterialRef, Transform};
use super::file::SceneFile;
use super::validate::{self, Check};
use crate::error::{Diagnostic, Error, Result, line_column, nearest};

/// The most copies one `Repeat` may make.
pub const MAX_COPIES: u64 = 100_000;
/// The most entities a composed scene may have.
pub const MAX_ENTITIES: usize = 1_000_000;
/// The deepest include nesting (a chain longer than this is almost surely a mistake).
pub const MAX_INCLUDE_DEPTH: usize = 32;
/// The deepest prefab nesting.
const MAX_PREFAB_DEPTH: usize = 32;

/// One file of a composed scene.
#[derive(Debug, Clone)]
pub struct Source {
    /// The path, as the scene names it (relative to the including file's folder, joined).
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// Where it is included from, innermost first, as `file:line:column`; empty for the scene.
    pub included_from: Vec<String>,
}

/// Where a component was written: a file of [`Composed::sources`] and a byte span in it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    /// Index into the sources.
    pub source: usize,
    /// Byte span of the component's name.
    pub span: Range<usize>,
}

/// One entity to spawn, with the origin of each of its components.
#[derive(Debug, Clone)]
pub struct Entry {
    /// The components, prefabs and repetition resolved.
    pub components: Vec<Component>,
    /// Where each component was written (same length as `components`).
    pub origins: Vec<Origin>,
}

/// A scene file with its includes merged, prefabs instantiated and repetitions expanded.
#[derive(Debug)]
pub struct Composed {
    /// The scene file's own settings and ambient; `materials` holds every file's materials,
    /// `entities`, `include` and `prefabs` are emptied (see `entities`).
    pub root: SceneFile,
    /// Every entity, in order: each included file's (at its `include`), then the file's own.
    pub entities: Vec<Entry>,
    /// The scene file (index 0) and each included file once.
    pub sources: Vec<Source>,
}

/// `prefabs: { "name": [components…], … }`, in file order.
#[derive(Debug, Clone, Default)]
pub struct Prefabs(pub Vec<(String, Vec<Component>)>);

impl<'de> Deserialize<'de> for Prefabs {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Ordered::<Vec<Component>>::deserialize(d).map(|o| Prefabs(o.0))
    }
}

/// A map that keeps its entries in file order (for prefabs, cycles and ramps).
#[derive(Debug, Clone, PartialEq)]
pub struct Ordered<T>(pub Vec<(String, T)>);

impl<T> Default for Ordered<T> {
    fn default() -> Self {
        Ordered(Vec::new())
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Ordered<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visitor<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Visitor<T> {
            type Value = Ordered<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map in braces, e.g. `{ \"name\": … }`")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut m: A,
            ) -> std::result::Result<Ordered<T>, A::Error> {
                let mut out: Vec<(String, T)> = Vec::new();
                while let Some(key) = m.next_key::<String>()? {
                    if out.iter().any(|(k, _)| *k == key) {
                        return Err(serde::de::Error::custom(format!(
                            "\"{key}\" appears twice in this map"
                        )));
                    }
                    let value = m.next_value::<T>()?;
                    out.push((key, value));
                }
                Ok(Ordered(out))
            }
        }
        d.deserialize_map(Visitor(std::marker::PhantomData))
    }
}

/// A file named by `include`: everything but settings and ambient, which belong to the scene.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct IncludedFile {
    #[serde(default)]
    include: Vec<String>,
    #[serde(default, deserialize_with = "unique_materials")]
    materials: BTreeMap<String, Material>,
    #[serde(default)]
    prefabs: Prefabs,
    #[serde(default)]
    entities: Vec<Vec<Component>>,
}

/// A file's `materials` map, refusing a name written twice (a map would silently keep the
/// last one).
pub(crate) fn unique_materials<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<BTreeMap<String, Material>, D::Error> {
    struct Visitor;
    impl<'de> serde::de::Visitor<'de> for Visitor {
        type Value = BTreeMap<String, Material>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str(
                "a map of material names to materials, `{ \"red\": (diffuse: (0.8, 0.1, 0.1)) }`",
            )
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut m: A,
        ) -> std::result::Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some(name) = m.next_key::<String>()? {
                if out.contains_key(&name) {
                    return Err(serde::de::Error::custom(format!(
                        "the material \"{name}\" is defined twice in this `materials` map"
                    )));
                }
                let material = m.next_value::<Material>()?;
                out.insert(name, material);
            }
            Ok(out)
        }
    }
    d.deserialize_map(Visitor)
}

/// `Repeat(count: 8, step: (translation: (1, 0, 0)))`: this entity, `count` times (or on a
/// grid, or around a circle or spiral), each copy moved by a step and with fields varied.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Repeat {
    /// Number of copies, in a row (copy `k` = 0, 1, …).
    #[serde(default)]
    pub count: Option<u64>,
    /// `(nx, ny, nz)` copies on a grid, x varying fastest.
    #[serde(default)]
    pub grid: Option<(u64, u64, u64)>,
    /// The grid's distance between neighbours along x, y and z.
    #[serde(default)]
    pub spacing: Option<Vec3>,
    /// Added to the Transform per copy: copy `k` gets `k ×` this.
    #[serde(default)]
    pub step: Step,
    /// Copies around a circle (a spiral with `growth: 0`).
    #[serde(default)]
    pub circle: Option<Spiral>,
    /// Copies along a spiral in the xz plane.
    #[serde(default)]
    pub spiral: Option<Spiral>,
    /// `{ "Component.field": [v0, v1, …] }`: copy `k` gets `v[k mod len]`.
    #[serde(default)]
    pub cycle: Ordered<Vec<Value>>,
    /// `{ "Component.field": step }`: copy `k` gets the written value plus `k × step`.
    #[serde(default)]
    pub ramp: Ordered<Value>,
}

/// A per-copy step of the Transform.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// Added to the translation per copy. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::finite_vec3")]
    pub translation: Vec3,
    /// Added to the rotation (degrees) per copy. Default `(0, 0, 0)`.
    #[serde(default, deserialize_with = "validate::finite_vec3")]
    pub rotation: Vec3,
}

/// Positions in the xz plane: copy `k` is at `center + (r cos θ, 0, aspect · r sin θ)` with
/// `r = radius + k · growth` and `θ = start + k · turn` (degrees, from +x toward +z).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spiral {
    /// Centre of the circle or spiral. Default `(0, 0, 0)`.
    #[serde(default)]
    pub center: (f64, f64, f64),
    /// Distance of copy 0 from the centre, >= 0.
    pub radius: f64,
    /// Added to the radius per copy. Default 0 (a circle).
    #[serde(default)]
    pub growth: f64,
    /// Angle of copy 0 in degrees. Default 0.
    #[serde(default)]
    pub start: f64,
    /// Degrees per copy. Default `360 / count` (evenly around).
    #[serde(default)]
    pub turn: Option<f64>,
    /// z radius / x radius (an ellipse), > 0. Default 1.
    #[serde(default = "one")]
    pub aspect: f64,
}

fn one() -> f64 {
    1.0
}

/// A value in a `cycle` or `ramp`: a number (for a number field, one channel, or all three
/// channels of a vector) or a vector `(x, y, z)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// `0.5`.
    Number(f64),
    /// `(0.1, 0.2, 0.3)`.
    Vector([f64; 3]),
}

impl<'de> Deserialize<'de> for Value {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = Value;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or a tuple of three numbers")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> std::result::Result<Value, E> {
                if v.is_finite() {
                    Ok(Value::Number(v))
                } else {
                    Err(E::custom("the value must be finite"))
                }
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> std::result::Result<Value, E> {
                Ok(Value::Number(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> std::result::Result<Value, E> {
                Ok(Value::Number(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut s: A,
            ) -> std::result::Result<Value, A::Error> {
                let mut v = [0.0; 3];
                for (i, c) in v.iter_mut().enumerate() {
                    *c = s
                        .next_element::<f64>()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &"three numbers"))?;
                }
                if s.next_element::<f64>()?.is_some() {
                    return Err(serde::de::Error::invalid_length(4, &"three numbers"));
                }
                if v.iter().any(|c| !c.is_finite()) {
                    return Err(serde::de::Error::custom("the value must be finite"));
                }
                Ok(Value::Vector(v))
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// A field a `cycle` or `ramp` can vary, and the rule its values obey.
#[derive(Clone, Copy)]
enum Rule {
    Number(Check<f32>),
    Vector(Check<Vec3>),
}

/// Every variable field: (component, field, rule).
const FIELDS: &[(&str, &str, Rule)] = &[
    (
        "Transform",
        "translation",
        Rule::Vector(validate::check_finite_vec3),
    ),
    (
        "Transform",
        "rotation",
        Rule::Vector(validate::check_finite_vec3),
    ),
    ("Transform", "scale", Rule::Vector(validate::check_scale)),
    ("Sphere", "radius", Rule::Number(validate::check_positive)),
    ("Cuboid", "size", Rule::Vector(validate::check_scale)),
    ("Plane", "normal", Rule::Vector(validate::check_direction)),
    ("Plane", "offset", Rule::Number(check_finite)),
    (
        "Material",
        "ambient",
        Rule::Vector(validate::check_coefficient),
    ),
    (
        "Material",
        "diffuse",
        Rule::Vector(validate::check_coefficient),
    ),
    (
        "Material",
        "specular",
        Rule::Vector(validate::check_coefficient),
    ),
    (
        "Material",
        "shininess",
        Rule::Number(validate::check_non_negative),
    ),
    ("Material", "emission", Rule::Vector(validate::check_color)),
    (
        "Material",
        "reflectivity",
        Rule::Vector(validate::check_coefficient),
    ),
    (
        "Material",
        "transparency",
        Rule::Vector(validate::check_coefficient),
    ),
    ("Material", "ior", Rule::Number(validate::check_positive)),
    (
        "PointLight",
        "position",
        Rule::Vector(validate::check_finite_vec3),
    ),
    ("PointLight", "diffuse", Rule::Vector(validate::check_color)),
    (
        "PointLight",
        "specular",
        Rule::Vector(validate::check_color),
    ),
    (
        "PointLight",
        "intensity",
        Rule::Number(validate::check_non_negative),
    ),
    (
        "SpotLight",
        "position",
        Rule::Vector(validate::check_finite_vec3),
    ),
    ("SpotLight", "axis", Rule::Vector(validate::check_direction)),
    (
        "SpotLight",
        "half_angle",
        Rule::Number(validate::check_half_angle),
    ),
    ("SpotLight", "diffuse", Rule::Vector(validate::check_color)),
    ("SpotLight", "specular", Rule::Vector(validate::check_color)),
    (
        "SpotLight",
        "intensity",
        Rule::Number(validate::check_non_negative),
    ),
    (
        "DirectionalLight",
        "direction",
        Rule::Vector(validate::check_direction),
    ),
    (
        "DirectionalLight",
        "diffuse",
        Rule::Vector(validate::check_color),
    ),
    (
        "DirectionalLight",
        "specular",
        Rule::Vector(validate::check_color),
    ),
    (
        "DirectionalLight",
        "intensity",
        Rule::Number(validate::check_non_negative),
    ),
];

fn check_finite(v: &f32) -> std::result::Result<(), String> {
    if v.is_finite() {
        Ok(())
    } else {
        Err("expected a finite number".into())
    }
}

/// A mutable field of a component.
enum Slot<'c> {
    Number(&'c mut f32),
    Vector(&'c mut Vec3),
}

/// The field `field` of `c`, if `c` has it (a named Material must be made inline first).
fn slot<'c>(c: &'c mut Component, field: &str) -> Option<Slot<'c>> {
    use Component as C;
    use Slot::{Number as N, Vector as V};
    Some(match (c, field) {
        (C::Transform(t), "translation") => V(&mut t.translation),
        (C::Transform(t), "rotation") => V(&mut t.rotation),
        (C::Transform(t), "scale") => V(&mut t.scale),
        (C::Sphere(s), "radius") => N(&mut s.radius),
        (C::Cuboid(b), "size") => V(&mut b.size),
        (C::Plane(p), "normal") => V(&mut p.normal),
        (C::Plane(p), "offset") => N(&mut p.offset),
        (C::Material(MaterialRef::Inline(m)), f) => match f {
            "ambient" => V(&mut m.ambient),
            "diffuse" => V(&mut m.diffuse),
            "specular" => V(&mut m.specular),
            "shininess" => N(&mut m.shininess),
            "emission" => V(&mut m.emission),
            "reflectivity" => V(&mut m.reflectivity),
            "transparency" => V(&mut m.transparency),
            "ior" => N(&mut m.ior),
            _ => return None,
        },
        (C::PointLight(l), "position") => V(&mut l.position),
        (C::PointLight(l), "diffuse") => V(&mut l.diffuse),
        (C::PointLight(l), "specular") => V(&mut l.specular),
        (C::PointLight(l), "intensity") => N(&mut l.intensity),
        (C::SpotLight(l), "position") => V(&mut l.position),
        (C::SpotLight(l), "axis") => V(&mut l.axis),
        (C::SpotLight(l), "half_angle") => N(&mut l.half_angle),
        (C::SpotLight(l), "diffuse") => V(&mut l.diffuse),
        (C::SpotLight(l), "specular") => V(&mut l.specular),
        (C::SpotLight(l), "intensity") => N(&mut l.intensity),
        (C::DirectionalLight(l), "direction") => V(&mut l.direction),
        (C::DirectionalLight(l), "diffuse") => V(&mut l.diffuse),
        (C::DirectionalLight(l), "specular") => V(&mut l.specular),
        (C::DirectionalLight(l), "intensity") => N(&mut l.intensity),
        _ => return None,
    })
}

/// A parsed `"Component.field"` or `"Component.field.x"` key.
#[derive(Clone, Copy)]
struct Target {
    component: &'static str,
    field: &'static str,
    channel: Option<usize>,
    rule: Rule,
}

/// Reads and composes a scene file's text; `path` names it in errors and anchors includes.
pub fn compose(path: &Path, text: String) -> Result<Composed> {
    let mut root = super::parse(path, &text)?;
    let mut composer = Composer {
        sources: Vec::new(),
        material_origin: HashMap::new(),
        materials: BTreeMap::new(),
        prefabs: HashMap::new(),
        written: Vec::new(),
        visited: HashSet::new(),
    };
    let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    composer.visited.insert(canonical.clone());
    composer.sources.push(Source {
        path: path.to_path_buf(),
        text,
        included_from: Vec::new(),
    });
    let parts = Parts {
        include: std::mem::take(&mut root.include),
        materials: std::mem::take(&mut root.materials),
        prefabs: std::mem::take(&mut root.prefabs),
        entities: std::mem::take(&mut root.entities),
    };
    composer.file(0, parts, &mut vec![canonical])?;

    // Instantiate prefabs, then expand repetitions.
    let mut entities = Vec::new();
    let written = std::mem::take(&mut composer.written);
    for components in &written {
        let expanded = composer.instantiate(components, &mut Vec::new())?;
        composer.repeat(expanded, &mut entities)?;
    }
    root.materials = std::mem::take(&mut composer.materials);
    Ok(Composed {
        root,
        entities,
        sources: composer.sources,
    })
}

/// The parts of a file that compose.
struct Parts {
    include: Vec<String>,
    materials: BTreeMap<String, Material>,
    prefabs: Prefabs,
    entities: Vec<Vec<Component>>,
}

type Located = Vec<(Component, Origin)>;

struct Composer {
    sources: Vec<Source>,
    /// Where each material name was defined (source, span of its quoted key).
    material_origin: HashMap<String, Origin>,
    materials: BTreeMap<String, Material>,
    /// Each prefab: its components and where its name was defined.
    prefabs: HashMap<String, (Located, Origin)>,
    /// Every entity as written, in order.
    written: Vec<Located>,
    /// Canonical paths of the files read so far (each file is included once).
    visited: HashSet<PathBuf>,
}

impl Composer {
    /// A diagnostic at a span of source `source`, with its include chain.
    fn error(
        &self,
        source: usize,
        span: Range<usize>,
        message: impl Into<String>,
        label: &str,
    ) -> Diagnostic {
        let s = &self.sources[source];
        Diagnostic::at_bytes(&s.path, &s.text, span, message, label)
            .with_included_from(s.included_from.clone())
    }

    /// `file:line:column` of a span, for "first defined at" and include chains.
    fn place(&self, origin: &Origin) -> String {
        let s = &self.sources[origin.source];
        let (line, column) = line_column(&s.text, origin.span.start);
        format!("{}:{line}:{column}", s.path.display())
    }

    /// Merges one file (already parsed, at `sources[index]`): its includes first, then its
    /// materials, prefabs and entities. `stack` holds the canonical paths being included.
    fn file(&mut self, index: usize, parts: Parts, stack: &mut Vec<PathBuf>) -> Result<()> {
        // Includes, depth first.
        let include_at = super::field_offset(&self.sources[index].text, 0, "include").unwrap_or(0);
        let mut search_from = include_at;
        for name in &parts.include {
            let text = &self.sources[index].text;
            let quoted = format!("\"{name}\"");
            let span = text
                .get(search_from..)
                .and_then(|rest| rest.find(&quoted))
                .map_or(include_at..include_at + "include".len(), |i| {
                    search_from + i..search_from + i + quoted.len()
                });
            search_from = span.end;
            self.include(index, name, span, stack)?;
        }

        // Materials.
        let (prefab_spans, entity_spans) = component_spans(&self.sources[index].text, &parts);
        for (name, material) in parts.materials {
            let span = self.key_span(index, &name, 0);
            let origin = Origin {
                source: index,
                span: span.clone(),
            };
            if let Some(first) = self.material_origin.get(&name) {
                return Err(self
                    .error(
                        index,
                        span,
                        format!("material \"{name}\" is defined twice"),
                        "second definition",
                    )
                    .with_help(format!(
                        "first defined at {}; rename one of them",
                        self.place(first)
                    ))
                    .into());
            }
            self.material_origin.insert(name.clone(), origin);
            self.materials.insert(name, material);
        }

        // Prefabs and entities, with the span of each component.
        let prefabs_at = super::field_offset(&self.sources[index].text, 0, "prefabs").unwrap_or(0);
        for ((name, components), spans) in parts.prefabs.0.into_iter().zip(prefab_spans) {
            let span = self.key_span(index, &name, prefabs_at);
            if let Some((_, first)) = self.prefabs.get(&name) {
                return Err(self
                    .error(
                        index,
                        span,
                        format!("prefab \"{name}\" is defined twice"),
                        "second definition",
                    )
                    .with_help(format!(
                        "first defined at {}; rename one of them",
                        self.place(first)
                    ))
                    .into());
            }
            let located = located(index, components, spans);
            self.prefabs.insert(
                name,
                (
                    located,
                    Origin {
                        source: index,
                        span,
                    },
                ),
            );
        }
        for (components, spans) in parts.entities.into_iter().zip(entity_spans) {
            self.written.push(located(index, components, spans));
        }
        Ok(())
    }

    /// Reads, parses and merges the file `name` included by `sources[from]` at `span`.
    fn include(
        &mut self,
        from: usize,
        name: &str,
        span: Range<usize>,
        stack: &mut Vec<PathBuf>,
    ) -> Result<()> {
        let base = self.sources[from]
            .path
            .parent()
            .unwrap_or(Path::new("."))
            .to_path_buf();
        let path = base.join(name);
        let canonical = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
        if let Some(at) = stack.iter().position(|p| *p == canonical) {
            let mut chain: Vec<String> =
                stack[at..].iter().map(|p| file_name(p)).collect::<Vec<_>>();
            chain.push(file_name(&canonical));
            return Err(self
                .error(
                    from,
                    span,
                    format!("include cycle: {}", chain.join(" → ")),
                    "includes a file that includes this one",
                )
                .with_help("remove one of the includes; a file cannot include itself, directly or through others")
                .into());
        }
        if stack.len() >= MAX_INCLUDE_DEPTH {
            return Err(self
                .error(
                    from,
                    span,
                    format!("includes nest deeper than {MAX_INCLUDE_DEPTH} files"),
                    "this include",
                )
                .into());
        }
        if !self.visited.insert(canonical.clone()) {
            // Already merged through another include: each file is merged once.
            return Ok(());
        }
        let mut included_from = vec![self.place(&Origin {
            source: from,
            span: span.clone(),
        })];
        included_from.extend(self.sources[from].included_from.iter().cloned());
        let read = if path.exists() {
            crate::error::read_input_file(&path, "included file", super::MAX_SCENE_BYTES)
                .and_then(|bytes| crate::error::utf8_text(&path, bytes, "included file"))
        } else {
            Err(Error::File {
                path: path.clone(),
                message: "no such file".into(),
            })
        };
        let mut text = match read {
            Ok(t) => t,
            Err(Error::Located(d)) => return Err(d.with_included_from(included_from).into()),
            Err(e) => {
                let reason = match e {
                    Error::File { message, .. } => message,
                    other => other.to_string(),
                };
                return Err(self
                    .error(
                        from,
                        span,
                        format!(
                            "cannot read the included file `{}`: {reason}",
                            path.display()
                        ),
                        "this include",
                    )
                    .with_help("the path is relative to the folder of the file that includes it")
                    .into());
            }
        };
        // A byte-order mark is not part of the text.
        if text.starts_with('\u{feff}') {
            text.drain(..'\u{feff}'.len_utf8());
        }
        // Texture maps parsed now are named by this file (its index once pushed below).
        super::texture::set_request_source(self.sources.len());
        let parsed = super::ron_options().from_str::<IncludedFile>(&text);
        let file = match parsed {
            Ok(f) => f,
            Err(e) => {
                let mut d = super::ron_diagnostic(&path, &text, &e);
                if let ron::Error::NoSuchStructField { found, .. } = &e.code
                    && (found == "settings" || found == "ambient")
                {
                    d = d.with_help(format!(
                        "`{found}` belongs to the scene file; an included file holds materials, prefabs and entities"
                    ));
                }
                return Err(d.with_included_from(included_from).into());
            }
        };
        let index = self.sources.len();
        self.sources.push(Source {
            path,
            text,
            included_from,
        });
        stack.push(canonical);
        let parts = Parts {
            include: file.include,
            materials: file.materials,
            prefabs: file.prefabs,
            entities: file.entities,
        };
        self.file(index, parts, stack)?;
        stack.pop();
        Ok(())
    }

    /// The span of the quoted map key `"name"` (followed by `:`) at or after `from`.
    fn key_span(&self, source: usize, name: &str, from: usize) -> Range<usize> {
        let text = &self.sources[source].text;
        let quoted = format!("\"{name}\"");
        text.get(from..)
            .into_iter()
            .flat_map(|rest| rest.match_indices(&quoted))
            .map(|(i, _)| from + i)
            .find(|&i| text[i + quoted.len()..].trim_start().starts_with(':'))
            .map_or(from..from, |i| i..i + quoted.len())
    }

    /// Replaces a `Prefab("name")` by the prefab's components; the entity's own components
    /// replace those of the same kind (any shape replaces a shape, any light a light).
    fn instantiate(&self, components: &Located, stack: &mut Vec<String>) -> Result<Located> {
        let mut prefab: Option<(&str, &Origin)> = None;
        for (c, origin) in components {
            if let Component::Prefab(name) = c {
                if prefab.is_some() {
                    return Err(self
                        .error(
                            origin.source,
                            origin.span.clone(),
                            "an entity can use one Prefab",
                            "second Prefab here",
                        )
                        .with_help("make one prefab that holds both, or use two entities")
                        .into());
                }
                prefab = Some((name, origin));
            }
        }
        let Some((name, origin)) = prefab else {
            return Ok(components.clone());
        };
        let Some((body, _)) = self.prefabs.get(name) else {
            let mut known: Vec<&str> = self.prefabs.keys().map(String::as_str).collect();
            known.sort_unstable();
            let help = match nearest(name, known.iter().copied()) {
                Some(n) => format!("did you mean \"{n}\"?"),
                None if known.is_empty() => {
                    "no prefabs are defined; add `prefabs: { \"name\": [components…] }`".into()
                }
                None => format!("the prefabs are: {}", known.join(", ")),
            };
            return Err(self
                .error(
                    origin.source,
                    origin.span.clone(),
                    format!("unknown prefab \"{name}\""),
                    "not in `prefabs`",
                )
                .with_help(help)
                .into());
        };
        if stack.iter().any(|n| n == name) || stack.len() >= MAX_PREFAB_DEPTH {
            let mut chain = stack.clone();
            chain.push(name.to_owned());
            return Err(self
                .error(
                    origin.source,
                    origin.span.clone(),
                    format!("prefab cycle: {}", chain.join(" → ")),
                    "uses a prefab that uses this one",
                )
                .with_help("a prefab cannot contain itself, directly or through other prefabs")
                .into());
        }
        stack.push(name.to_owned());
        let mut out = self.instantiate(body, stack)?;
        stack.pop();
        for (c, o) in components {
            if matches!(c, Component::Prefab(_)) {
                continue;
            }
            let family = kind(c);
            match out.iter().position(|(b, _)| kind(b) == family) {
                Some(i) => out[i] = (c.clone(), o.clone()),
                None => out.push((c.clone(), o.clone())),
            }
        }
        Ok(out)
    }

    /// Expands an entity's `Repeat` (if any) into its copies and appends them to `out`.
    fn repeat(&self, components: Located, out: &mut Vec<Entry>) -> Result<()> {
        let mut repeat: Option<(Repeat, Origin)> = None;
        let mut rest: Located = Vec::with_capacity(components.len());
        for (c, origin) in components {
            match c {
                Component::Repeat(r) => {
                    if repeat.is_some() {
                        return Err(self
                            .error(
                                origin.source,
                                origin.span,
                                "an entity can have one Repeat",
                                "second Repeat here",
                            )
                            .with_help("repeat on a grid with `grid: (nx, ny, nz)` instead")
                            .into());
                    }
                    repeat = Some((r, origin));
                }
                other => rest.push((other, origin)),
            }
        }
        let Some((repeat, origin)) = repeat else {
            push(out, rest, self, None)?;
            return Ok(());
        };
        let plan = self.plan(&repeat, &origin)?;
        let targets = self.targets(&repeat, &origin)?;
        self.prepare(&mut rest, &targets, &repeat, &origin)?;

        for k in 0..plan.copies {
            let mut copy = rest.clone();
            let kf = k as f64;

            // Vary fields: cycles set, ramps add.
            for ((key, values), target) in repeat.cycle.0.iter().zip(&targets.cycle) {
                let v = values[(k % values.len() as u64) as usize];
                self.set(&mut copy, target, key, v, None, k, &origin)?;
            }
            for ((key, step), target) in repeat.ramp.0.iter().zip(&targets.ramp) {
                self.set(&mut copy, target, key, *step, Some(kf), k, &origin)?;
            }

            // Place the copy: step, grid, spiral.
            let (i, j, l) = plan.grid_position(k);
            let step = decimal3(repeat.step.translation);
            let mut offset = [step.x * kf, step.y * kf, step.z * kf];
            if let Some(s) = plan.spacing.map(decimal3) {
                offset[0] += s.x * i as f64;
                offset[1] += s.y * j as f64;
                offset[2] += s.z * l as f64;
            }
            if let Some(s) = plan.spiral {
                let r = s.radius + kf * s.growth;
                let theta =
                    (s.start + kf * s.turn.unwrap_or(360.0 / plan.copies as f64)).to_radians();
                offset[0] += s.center.0 + r * theta.cos();
                offset[1] += s.center.1;
                offset[2] += s.center.2 + s.aspect * r * theta.sin();
            }
            let turn = decimal3(repeat.step.rotation) * kf;
            if offset != [0.0; 3] || turn != glam::DVec3::ZERO {
                for (c, _) in copy.iter_mut() {
                    if let Component::Transform(t) = c {
                        t.translation =
                            (decimal3(t.translation) + glam::DVec3::from(offset)).as_vec3();
                        t.rotation = (decimal3(t.rotation) + turn).as_vec3();
                    }
                }
            }
            push(out, copy, self, Some(k))?;
        }
        Ok(())
    }

    /// Checks the Repeat's shape (count, grid, spiral) and returns how many copies it makes.
    fn plan(&self, r: &Repeat, origin: &Origin) -> Result<Plan> {
        let text = &self.sources[origin.source].text;
        let field = |name: &str| {
            super::field_offset(text, origin.span.start, name)
                .map_or(origin.span.clone(), |i| i..i + name.len())
        };
        let fail = |span: Range<usize>, message: String, help: &str| -> Error {
            self.error(origin.source, span, message, "here")
                .with_help(help.to_owned())
                .into()
        };
        let copies = match (r.count, r.grid) {
            (Some(_), Some(_)) => {
                return Err(fail(
                    field("grid"),
                    "a Repeat has `count` or `grid`, not both".into(),
                    "`count: N` makes a row of copies, `grid: (nx, ny, nz)` a grid",
                ));
            }
            (None, None) => {
                return Err(fail(
                    origin.span.clone(),
                    "a Repeat needs `count` or `grid`".into(),
                    "add `count: N` (copies in a row) or `grid: (nx, ny, nz)`",
                ));
            }
            (Some(n), None) => (n, field("count")),
            (None, Some((x, y, z))) => (
                x.checked_mul(y)
                    .and_then(|xy| xy.checked_mul(z))
                    .unwrap_or(u64::MAX),
                field("grid"),
            ),
        };
        let (copies, at) = copies;
        if copies == 0 {
            return Err(fail(
                at,
                "a Repeat must make at least one copy".into(),
                "every count must be at least 1",
            ));
        }
        if copies > MAX_COPIES {
            return Err(fail(
                at,
                format!("a Repeat of {copies} copies is too many (at most {MAX_COPIES})"),
                "split it into several entities, or use a mesh for very many small shapes",
            ));
        }
        if r.spacing.is_some() && r.grid.is_none() {
            return Err(fail(
                field("spacing"),
                "`spacing` is the distance between grid neighbours, but this Repeat has no grid"
                    .into(),
                "use `step: (translation: …)` with `count`, or add `grid: (nx, ny, nz)`",
            ));
        }
        let spiral = match (r.circle, r.spiral) {
            (Some(_), Some(_)) => {
                return Err(fail(
                    field("spiral"),
                    "a Repeat follows a `circle` or a `spiral`, not both".into(),
                    "a circle is a spiral with `growth: 0`",
                ));
            }
            (Some(c), None) => {
                if c.growth != 0.0 {
                    return Err(fail(
                        field("growth"),
                        "a circle does not grow".into(),
                        "write `spiral:` for a growing radius",
                    ));
                }
                Some((c, "circle"))
            }
            (None, Some(s)) => Some((s, "spiral")),
            (None, None) => None,
        };
        if let Some((s, word)) = spiral {
            if r.grid.is_some() {
                return Err(fail(
                    field(word),
                    format!("a grid cannot also follow a {word}"),
                    "use `count: N` with a circle or spiral",
                ));
            }
            let ok = [
                s.center.0, s.center.1, s.center.2, s.radius, s.growth, s.start,
            ]
            .iter()
            .chain(s.turn.iter())
            .all(|v| v.is_finite());
            if !ok || s.radius < 0.0 {
                return Err(fail(
                    field("radius"),
                    format!("the {word}'s numbers must be finite and its radius >= 0"),
                    "e.g. `radius: 2`",
                ));
            }
            if !(s.aspect.is_finite() && s.aspect > 0.0) {
                return Err(fail(
                    field("aspect"),
                    format!("the {word}'s aspect must be > 0"),
                    "aspect is the z radius over the x radius; 1 is round",
                ));
            }
        }
        Ok(Plan {
            copies,
            grid: r.grid,
            spacing: r.spacing,
            spiral: spiral.map(|(s, _)| s),
        })
    }

    /// Parses the `cycle` and `ramp` keys, located at the key on error.
    fn targets(&self, r: &Repeat, origin: &Origin) -> Result<Targets> {
        let parse = |key: &str, from: &str| -> Result<Target> {
            let text = &self.sources[origin.source].text;
            let at =
                super::field_offset(text, origin.span.start, from).unwrap_or(origin.span.start);
            let span = self.key_span(origin.source, key, at);
            parse_target(key).map_err(|(message, help)| {
                self.error(origin.source, span, message, "this key")
                    .with_help(help)
                    .into()
            })
        };
        let mut cycle = Vec::new();
        for (key, values) in &r.cycle.0 {
            let t = parse(key, "cycle")?;
            if values.is_empty() {
                let text = &self.sources[origin.source].text;
                let at = super::field_offset(text, origin.span.start, "cycle").unwrap_or(0);
                return Err(self
                    .error(
                        origin.source,
                        self.key_span(origin.source, key, at),
                        format!("the cycle of \"{key}\" is empty"),
                        "no values",
                    )
                    .with_help("list one value or more, e.g. `[0.5, 1]`")
                    .into());
            }
            cycle.push(t);
        }
        let mut ramp = Vec::new();
        for (key, _) in &r.ramp.0 {
            ramp.push(parse(key, "ramp")?);
        }
        Ok(Targets { cycle, ramp })
    }

    /// Gives the entity what the Repeat changes: a Transform if it moves copies, an inline
    /// copy of a named Material if it varies one; errors if a varied component is missing.
    fn prepare(
        &self,
        rest: &mut Located,
        targets: &Targets,
        r: &Repeat,
        origin: &Origin,
    ) -> Result<()> {
        let moves = r.step != Step::default()
            || r.grid.is_some()
            || r.circle.is_some()
            || r.spiral.is_some();
        let varies_transform = targets
            .cycle
            .iter()
            .chain(&targets.ramp)
            .any(|t| t.component == "Transform");
        if (moves || varies_transform)
            && !rest
                .iter()
                .any(|(c, _)| matches!(c, Component::Transform(_)))
        {
            rest.push((Component::Transform(Transform::default()), origin.clone()));
        }
        for t in targets.cycle.iter().chain(&targets.ramp) {
            let Some((c, _)) = rest.iter_mut().find(|(c, _)| kind_word(c) == t.component) else {
                let key = format!("{}.{}", t.component, t.field);
                return Err(self
                    .error(
                        origin.source,
                        origin.span.clone(),
                        format!(
                            "this Repeat varies {key}, but its entity has no {}",
                            t.component
                        ),
                        "here",
                    )
                    .with_help(format!("add a {} to the entity", t.component))
                    .into());
            };
            if let Component::Material(MaterialRef::Named(name)) = c {
                // Each copy gets its own material, starting from the named one.
                let Some(m) = self.materials.get(name.as_str()) else {
                    continue; // the spawner reports the unknown name, located
                };
                *c = Component::Material(MaterialRef::Inline(*m));
            }
        }
        Ok(())
    }

    /// Sets (`times` = None) or ramps (`times` = Some(k)) one target field of a copy.
    #[allow(
        clippy::too_many_arguments,
        reason = "one call per cycle or ramp entry"
    )]
    fn set(
        &self,
        copy: &mut Located,
        t: &Target,
        key: &str,
        value: Value,
        times: Option<f64>,
        k: u64,
        origin: &Origin,
    ) -> Result<()> {
        let text = &self.sources[origin.source].text;
        let section = if times.is_some() { "ramp" } else { "cycle" };
        let at = super::field_offset(text, origin.span.start, section).unwrap_or(0);
        let span = self.key_span(origin.source, key, at);
        let fail = |message: String| -> Error {
            self.error(origin.source, span.clone(), message, "this key")
                .into()
        };
        let Some((c, _)) = copy.iter_mut().find(|(c, _)| kind_word(c) == t.component) else {
            return Ok(()); // checked in `prepare`
        };
        let Some(field) = slot(c, t.field) else {
            return Ok(()); // an unknown named material: the spawner reports it
        };
        let combine = |old: f32, v: f64| -> f32 {
            match times {
                None => v as f32,
                Some(k) => (decimal(old) + k * v) as f32,
            }
        };
        match (field, t.channel, value) {
            (Slot::Number(x), None, Value::Number(v)) => *x = combine(*x, v),
            (Slot::Vector(x), Some(ch), Value::Number(v)) => x[ch] = combine(x[ch], v),
            (Slot::Vector(x), None, Value::Number(v)) => {
                for ch in 0..3 {
                    x[ch] = combine(x[ch], v);
                }
            }
            (Slot::Vector(x), None, Value::Vector(v)) => {
                for ch in 0..3 {
                    x[ch] = combine(x[ch], v[ch]);
                }
            }
            (_, _, Value::Vector(_)) => {
                return Err(fail(format!(
                    "\"{key}\" is one number, but this {section} gives it a tuple"
                )));
            }
            (Slot::Number(_), Some(_), _) => {
                return Err(fail(format!("\"{key}\" has no channels")));
            }
        }
        // The varied value must still obey its field's rule.
        let Some(field) = slot(c, t.field) else {
            return Ok(());
        };
        let problem = match (field, t.rule) {
            (Slot::Number(x), Rule::Number(check)) => check(x).err().map(|m| (m, format!("{x}"))),
            (Slot::Vector(x), Rule::Vector(check)) => check(x)
                .err()
                .map(|m| (m, format!("({}, {}, {})", x.x, x.y, x.z))),
            _ => None,
        };
        if let Some((message, value)) = problem {
            // The rule ends with the value it found, which this message gives already.
            let message = message
                .rsplit_once(", found ")
                .map_or(&*message, |(rule, _)| rule);
            return Err(fail(format!(
                "copy {k} of this Repeat gets {}.{} = {value}, but `{}` {message}",
                t.component, t.field, t.field
            )));
        }
        Ok(())
    }
}

/// How a Repeat lays out its copies.
struct Plan {
    copies: u64,
    grid: Option<(u64, u64, u64)>,
    spacing: Option<Vec3>,
    spiral: Option<Spiral>,
}

impl Plan {
    /// Copy `k`'s (i, j, l) grid position (x fastest); `(k, 0, 0)` without a grid.
    fn grid_position(&self, k: u64) -> (u64, u64, u64) {
        match self.grid {
            Some((nx, ny, _)) => (k % nx, (k / nx) % ny, k / (nx * ny)),
            None => (k, 0, 0),
        }
    }
}

struct Targets {
    cycle: Vec<Target>,
    ramp: Vec<Target>,
}

/// Appends one entity, renaming a repeated Name to `name-k` so light names stay unique.
fn push(out: &mut Vec<Entry>, mut copy: Located, c: &Composer, k: Option<u64>) -> Result<()> {
    if out.len() >= MAX_ENTITIES {
        let origin = copy.first().map_or(
            Origin {
                source: 0,
                span: 0..0,
            },
            |(_, o)| o.clone(),
        );
        return Err(c
            .error(
                origin.source,
                origin.span,
                format!("the scene has more than {MAX_ENTITIES} entities"),
                "here",
            )
            .with_help("use fewer or smaller Repeats, or a mesh for very many small shapes")
            .into());
    }
    if let Some(k) = k {
        for (comp, _) in copy.iter_mut() {
            if let Component::Name(n) = comp {
                *n = format!("{n}-{k}");
            }
        }
    }
    let (components, origins) = copy.into_iter().unzip();
    out.push(Entry {
        components,
        origins,
    });
    Ok(())
}

/// Parses `"Component.field"` or `"Component.field.x"` (x/y/z or r/g/b).
fn parse_target(key: &str) -> std::result::Result<Target, (String, String)> {
    let mut parts = key.split('.');
    let component = parts.next().unwrap_or("");
    let field = parts.next().unwrap_or("");
    let channel = parts.next();
    let extra = parts.next();
    let components: Vec<&str> = {
        let mut v: Vec<&str> = FIELDS.iter().map(|f| f.0).collect();
        v.dedup();
        v
    };
    let Some(&(c, _, _)) = FIELDS.iter().find(|f| f.0 == component) else {
        let help = match nearest(component, components.iter().copied()) {
            Some(n) => format!(
                "did you mean `{n}`? Keys are written \"Component.field\", e.g. \"Material.diffuse\""
            ),
            None => format!(
                "keys are written \"Component.field\"; the components with variable fields are {}",
                components.join(", ")
            ),
        };
        return Err((format!("\"{key}\" names no component that can vary"), help));
    };
    let fields: Vec<&str> = FIELDS.iter().filter(|f| f.0 == c).map(|f| f.1).collect();
    let Some(&(_, f, rule)) = FIELDS.iter().find(|x| x.0 == c && x.1 == field) else {
        let help = match nearest(field, fields.iter().copied()) {
            Some(n) => format!("did you mean \"{c}.{n}\"?"),
            None => format!("a {c} can vary: {}", fields.join(", ")),
        };
        return Err((
            format!("\"{key}\" names no field of {c} that can vary"),
            help,
        ));
    };
    let channel = match (channel, rule) {
        (None, _) => None,
        (Some(ch), Rule::Vector(_)) if extra.is_none() => match ch {
            "x" | "r" => Some(0),
            "y" | "g" => Some(1),
            "z" | "b" => Some(2),
            _ => {
                return Err((
                    format!("\"{key}\": `{ch}` is not a channel"),
                    "the channels are x, y, z (or r, g, b)".into(),
                ));
            }
        },
        _ => {
            return Err((
                format!("\"{key}\" has too many parts"),
                format!(
                    "write \"{c}.{f}\"{}",
                    if matches!(rule, Rule::Vector(_)) {
                        " or add one channel, x, y or z"
                    } else {
                        ""
                    }
                ),
            ));
        }
    };
    Ok(Target {
        component: c,
        field: f,
        channel,
        rule,
    })
}

/// The kind a component overrides in a prefab: any shape replaces a shape, any light a light.
fn kind(c: &Component) -> &'static str {
    match c {
        Component::Sphere(_)
        | Component::Plane(_)
        | Component::Cuboid(_)
        | Component::Triangle(_)
        | Component::Mesh(_) => "shape",
        Component::PointLight(_) | Component::DirectionalLight(_) | Component::SpotLight(_) => {
            "light"
        }
        other => super::component_word(other),
    }
}

/// The word a component is written with.
fn kind_word(c: &Component) -> &'static str {
    super::component_word(c)
}

fn located(source: usize, components: Vec<Component>, spans: Vec<Range<usize>>) -> Located {
    let mut spans = spans.into_iter();
    components
        .into_iter()
        .map(|c| {
            let span = spans.next().unwrap_or(0..0);
            (c, Origin { source, span })
        })
        .collect()
}

/// The span of each component of each prefab and entity of a file, found by counting `Word(`
/// occurrences in file order (the `prefabs` and `entities` sections in the order written).
/// Component spans of each list of components.
type ListSpans = Vec<Vec<Range<usize>>>;

fn component_spans(text: &str, parts: &Parts) -> (ListSpans, ListSpans) {
    let occurrences = super::component_occurrences(text);
    let mut seen: HashMap<&'static str, usize> = HashMap::new();
    let mut next = |word: &'static str| -> Range<usize> {
        let n = seen.entry(word).or_insert(0);
        let at = occurrences.get(word).and_then(|v| v.get(*n)).copied();
        *n += 1;
        at.map_or(0..0, |s| s..s + word.len())
    };
    let prefabs_at = super::field_offset(text, 0, "prefabs");
    let entities_at = super::field_offset(text, 0, "entities");
    let prefabs_first = match (prefabs_at, entities_at) {
        (Some(p), Some(e)) => p < e,
        _ => true,
    };
    let mut spans_of =
        |lists: &mut dyn Iterator<Item = &Vec<Component>>| -> Vec<Vec<Range<usize>>> {
            lists
                .map(|list| {
                    list.iter()
                        .map(|c| next(super::component_word(c)))
                        .collect()
                })
                .collect()
        };
    if prefabs_first {
        let p = spans_of(&mut parts.prefabs.0.iter().map(|(_, l)| l));
        let e = spans_of(&mut parts.entities.iter());
        (p, e)
    } else {
        let e = spans_of(&mut parts.entities.iter());
        let p = spans_of(&mut parts.prefabs.0.iter().map(|(_, l)| l));
        (p, e)
    }
}

/// The decimal a scene author wrote for an `f32`, as an `f64` (its shortest round-trip form):
/// ramps and steps add in decimal, so `0.06 + 0.008` gives the `f32` nearest `0.068`, as if the
/// value had been written out.
fn decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

fn decimal3(v: Vec3) -> glam::DVec3 {
    glam::DVec3::new(decimal(v.x), decimal(v.y), decimal(v.z))
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}
