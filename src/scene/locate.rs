//! Finding things in a scene file's text, for error locations and messages.
//!
//! ron reports where it stopped, not what the user was writing; serde's checks know the value,
//! not the field. This module is a small RON lexer (strings, nested block comments, line
//! comments, brackets) that answers the questions errors ask: where a component or field is
//! written, whether a block comment is left open, and what a byte offset is inside — which
//! field of which component of which entity ([`value_context`]).

use std::collections::HashMap;

/// One lexical token of RON that matters for locating: comments and blanks are skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Token<'a> {
    /// An identifier (`Sphere`, `radius`).
    Ident(&'a str),
    /// A string literal's contents, without the quotes or unescaping.
    Str(&'a str),
    /// `(`, `[` or `{`.
    Open(u8),
    /// `)`, `]` or `}`.
    Close,
    /// `:`.
    Colon,
    /// `,`.
    Comma,
    /// Anything else (numbers, signs, stray characters).
    Other,
}

/// The tokens of `source` with their start offsets, and the offset of a block comment that is
/// never closed (ron's block comments nest, so this is the outermost open `/*`).
fn tokens(source: &str) -> (Vec<(usize, Token<'_>)>, Option<usize>) {
    let bytes = source.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let start = i;
        match bytes[i] {
            b'"' => {
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    i += if bytes[i] == b'\\' { 2 } else { 1 };
                }
                let end = i.min(bytes.len());
                i += 1;
                out.push((start, Token::Str(source.get(start + 1..end).unwrap_or(""))));
            }
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'*') => {
                let mut depth = 0usize;
                while i < bytes.len() {
                    if bytes[i..].starts_with(b"/*") {
                        depth += 1;
                        i += 2;
                    } else if bytes[i..].starts_with(b"*/") {
                        depth -= 1;
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        i += 1;
                    }
                }
                if depth > 0 {
                    return (out, Some(start));
                }
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                    i += 1;
                }
                out.push((start, Token::Ident(&source[start..i])));
            }
            b'(' | b'[' | b'{' => {
                i += 1;
                out.push((start, Token::Open(bytes[start])));
            }
            b')' | b']' | b'}' => {
                i += 1;
                out.push((start, Token::Close));
            }
            b':' => {
                i += 1;
                out.push((start, Token::Colon));
            }
            b',' => {
                i += 1;
                out.push((start, Token::Comma));
            }
            c if c.is_ascii_whitespace() => i += 1,
            _ => {
                // Step over a whole character, so offsets stay on char boundaries.
                i += source[i..].chars().next().map_or(1, char::len_utf8);
                out.push((start, Token::Other));
            }
        }
    }
    (out, None)
}

/// Byte offset of the `/*` that opens a block comment never closed, if there is one.
pub fn unclosed_block_comment(source: &str) -> Option<usize> {
    tokens(source).1
}

/// Byte offsets of every identifier directly followed by `(`, outside strings and comments.
pub fn component_occurrences(source: &str) -> HashMap<&str, Vec<usize>> {
    let (tokens, _) = tokens(source);
    let mut out: HashMap<&str, Vec<usize>> = HashMap::new();
    for pair in tokens.windows(2) {
        if let [(at, Token::Ident(word)), (_, Token::Open(b'('))] = pair {
            out.entry(word).or_default().push(*at);
        }
    }
    out
}

/// Offset of the first field `word:` (a whole identifier followed by a colon) at or after
/// byte `from`.
pub fn field_offset(source: &str, from: usize, word: &str) -> Option<usize> {
    let rest = source.get(from..)?;
    rest.match_indices(word).map(|(i, _)| from + i).find(|&i| {
        let before = source[..i].chars().next_back();
        let after = source[i + word.len()..].trim_start();
        !before.is_some_and(|c| c.is_alphanumeric() || c == '_') && after.starts_with(':')
    })
}

/// Offset of `word` as a whole identifier, outside strings (first occurrence).
pub fn find_word(source: &str, word: &str) -> Option<usize> {
    source.match_indices(word).map(|(i, _)| i).find(|&i| {
        let before = source[..i].chars().next_back();
        let after = source[i + word.len()..].chars().next();
        !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
            && !after.is_some_and(|c| c.is_alphanumeric() || c == '_')
    })
}

/// The `(` that the `)` at byte `close` closes (ignoring strings and comments is not needed
/// for the numeric tuples this is used on).
pub fn matching_open_paren(source: &str, close: usize) -> Option<usize> {
    let mut depth = 0usize;
    for (i, c) in source[..=close].char_indices().rev() {
        match c {
            ')' => depth += 1,
            '(' => {
                depth -= 1;
                if depth == 0 {
                    return Some(i);
                }
            }
            _ => {}
        }
    }
    None
}

/// The identifier just before byte `at` (blanks skipped), if any: `scale` in `scale 5`.
pub fn identifier_before(source: &str, at: usize) -> Option<&str> {
    let before = source.get(..at)?.trim_end();
    let start = before
        .char_indices()
        .rev()
        .take_while(|(_, c)| c.is_ascii_alphanumeric() || *c == '_')
        .last()
        .map(|(i, _)| i)?;
    Some(&before[start..]).filter(|w| w.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_'))
}

/// What a value at some offset of a scene file belongs to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Owner {
    /// The `n`-th entity (1-based) of the file's `entities`, with its `Name` if it has one.
    Entity {
        /// 1-based position in the file's `entities` list.
        number: usize,
        /// Its `Name("…")`, if it has one.
        name: Option<String>,
    },
    /// An entry of the `materials` map.
    Material(String),
    /// An entry of the `prefabs` map.
    Prefab(String),
    /// The `settings`.
    Settings,
    /// A top-level field of the file (`ambient`).
    File,
}

/// Where a value is: the owner, the component it is in (for entities and prefabs) and the path
/// of field names from that component (or owner) down to the value, e.g. `["light",
/// "intensity"]` inside an `Animation`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ValueContext {
    /// What the value belongs to; `None` if the offset is outside every known section.
    pub owner: Option<Owner>,
    /// The component's word (`Sphere`, `PointLight`), if the value is inside one.
    pub component: Option<String>,
    /// Field names from the outside in.
    pub fields: Vec<String>,
}

/// An open bracket on the way to the offset.
struct Frame<'a> {
    /// The bracket.
    bracket: u8,
    /// The identifier written right before it (`Sphere` of `Sphere(`).
    name: Option<&'a str>,
    /// Where it opens.
    open: usize,
    /// The last `key:` (identifier or string) seen at this depth since the last comma.
    key: Option<&'a str>,
    /// How many commas were seen at this depth: the index of the current element.
    element: usize,
}

/// What the value at byte `offset` of `source` is part of (see [`ValueContext`]).
pub fn value_context(source: &str, offset: usize) -> ValueContext {
    // Walk the tokens before the offset, keeping the stack of open brackets.
    let (tokens, _) = tokens(source);
    let mut stack: Vec<Frame<'_>> = Vec::new();
    let mut previous: Option<Token<'_>> = None;
    for &(at, token) in tokens.iter().take_while(|(at, _)| *at < offset) {
        match token {
            Token::Open(bracket) => stack.push(Frame {
                bracket,
                name: match previous {
                    Some(Token::Ident(word)) => Some(word),
                    _ => None,
                },
                open: at,
                key: None,
                element: 0,
            }),
            Token::Close => {
                stack.pop();
            }
            Token::Comma => {
                if let Some(top) = stack.last_mut() {
                    top.element += 1;
                    top.key = None;
                }
            }
            Token::Colon => {
                if let (Some(top), Some(Token::Ident(key) | Token::Str(key))) =
                    (stack.last_mut(), previous)
                {
                    top.key = Some(key);
                }
            }
            _ => {}
        }
        previous = Some(token);
    }

    // The file's top-level section (stack[0] is the file's own parentheses), then the owner
    // and the component inside it.
    let mut context = ValueContext {
        owner: None,
        component: None,
        fields: Vec::new(),
    };
    let Some(section) = stack.first().and_then(|f| f.key) else {
        return context;
    };
    // Index of the first frame below the owner: its fields (or its component) start there.
    let (owner, inner) = match (section, stack.get(1)) {
        ("entities", Some(list)) if list.bracket == b'[' => match stack.get(2) {
            Some(entity) => (
                Owner::Entity {
                    number: list.element + 1,
                    name: entity_name(&tokens, entity.open),
                },
                3,
            ),
            None => return context,
        },
        ("materials", Some(map)) => match map.key {
            Some(name) => (Owner::Material(name.to_owned()), 2),
            None => return context,
        },
        ("prefabs", Some(map)) => match (map.key, stack.get(2)) {
            (Some(name), Some(_)) => (Owner::Prefab(name.to_owned()), 3),
            _ => return context,
        },
        ("settings", Some(_)) => (Owner::Settings, 1),
        (_, _) => {
            context.owner = Some(Owner::File);
            context.fields.push(section.to_owned());
            return context;
        }
    };
    if matches!(owner, Owner::Entity { .. } | Owner::Prefab(_)) {
        context.component = stack.get(inner).and_then(|f| f.name).map(str::to_owned);
    }
    context.owner = Some(owner);
    context.fields = stack
        .iter()
        .skip(inner)
        .filter_map(|f| f.key)
        .map(str::to_owned)
        .collect();
    context
}

/// The `Name("…")` among the components of the entity whose `[` is at `open`.
fn entity_name(tokens: &[(usize, Token<'_>)], open: usize) -> Option<String> {
    let first = tokens.iter().position(|(at, _)| *at == open)? + 1;
    let mut depth = 0usize;
    for (i, (_, token)) in tokens.iter().enumerate().skip(first) {
        match token {
            Token::Open(_) => depth += 1,
            Token::Close if depth == 0 => return None,
            Token::Close => depth -= 1,
            Token::Ident("Name") if depth == 0 => {
                if let (Some((_, Token::Open(b'('))), Some((_, Token::Str(name)))) =
                    (tokens.get(i + 1), tokens.get(i + 2))
                {
                    return Some(name.replace("\\\"", "\"").replace("\\\\", "\\"));
                }
            }
            _ => {}
        }
    }
    None
}

/// `PointLight` → `point light`: a component's word as it reads in a sentence.
pub fn component_phrase(word: &str) -> String {
    match word {
        "SpotLight" => return "spotlight".into(),
        "Cuboid" | "Sphere" | "Plane" | "Triangle" | "Mesh" | "Camera" | "Material"
        | "Transform" | "Animation" | "Repeat" | "Name" | "Prefab" => {
            return word.to_ascii_lowercase();
        }
        _ => {}
    }
    let mut out = String::new();
    for c in word.chars() {
        if c.is_ascii_uppercase() && !out.is_empty() {
            out.push(' ');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}

impl ValueContext {
    /// The value's subject in a sentence: "`radius` of sphere \"ball\"", "`radius` of the
    /// sphere of entity 2", "`diffuse` of material \"red\"", "setting `fps`"; `None` when the
    /// offset is in no known place.
    pub fn subject(&self) -> Option<String> {
        let field = (!self.fields.is_empty()).then(|| format!("`{}`", self.fields.join(".")));
        let component = self.component.as_deref().map(component_phrase);
        let subject = match (self.owner.as_ref()?, component) {
            // A shape, light or camera is what its entity is: "sphere \"ball\"".
            (Owner::Entity { name: Some(n), .. }, Some(c))
                if is_kind(self.component.as_deref()) =>
            {
                format!("{c} \"{n}\"")
            }
            (Owner::Entity { name: Some(n), .. }, Some(c)) => format!("the {c} of \"{n}\""),
            (Owner::Entity { number, .. }, Some(c)) => format!("the {c} of entity {number}"),
            (
                Owner::Entity {
                    name: Some(n),
                    number,
                },
                None,
            ) => format!("entity {number} (\"{n}\")"),
            (Owner::Entity { number, .. }, None) => format!("entity {number}"),
            (Owner::Prefab(p), Some(c)) => format!("the {c} of prefab \"{p}\""),
            (Owner::Prefab(p), None) => format!("prefab \"{p}\""),
            (Owner::Material(m), _) => format!("material \"{m}\""),
            (Owner::Settings, _) => return field.map(|f| format!("setting {f}")),
            (Owner::File, _) => return field.map(|f| format!("the scene's {f}")),
        };
        Some(match field {
            Some(f) => format!("{f} of {subject}"),
            None => subject,
        })
    }
}

/// Whether a component word is what its entity is (a shape, a light, the camera), rather than
/// something it has (a transform, a material).
fn is_kind(word: Option<&str>) -> bool {
    matches!(
        word,
        Some(
            "Sphere"
                | "Plane"
                | "Cuboid"
                | "Triangle"
                | "Mesh"
                | "PointLight"
                | "DirectionalLight"
                | "SpotLight"
                | "Camera"
        )
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENE: &str = r#"(
    settings: (width: 8, fps: -1),
    ambient: (0.1, 0.1, 0.1),
    materials: { "red": (diffuse: (2, 0, 0)) },
    prefabs: { "ball": [Sphere(radius: 0)] },
    entities: [
        [Camera(eye: (0, 1, 5))], /* a (nested /* comment */) */
        [Sphere(radius: -0.3), Name("ball \"big\"")],
        [Name("lamp"), Animation(light: (intensity: Linear([(0, -1)])))],
    ],
)"#;

    fn context_of(needle: &str) -> ValueContext {
        value_context(SCENE, SCENE.find(needle).expect("needle"))
    }

    #[test]
    fn a_value_in_an_entity_names_its_field_component_and_entity() {
        let c = context_of("-0.3");
        assert_eq!(
            c.owner,
            Some(Owner::Entity {
                number: 2,
                name: Some("ball \"big\"".into())
            })
        );
        assert_eq!(c.component.as_deref(), Some("Sphere"));
        assert_eq!(c.fields, ["radius"]);
        let c = context_of("(0, 1, 5)");
        assert_eq!(
            c.subject().as_deref(),
            Some("`eye` of the camera of entity 1")
        );
        assert_eq!(
            context_of("-1)]").subject().as_deref(),
            Some("`light.intensity` of the animation of \"lamp\"")
        );
    }

    #[test]
    fn values_outside_entities_name_their_section() {
        assert_eq!(
            context_of("(2, 0, 0)").subject().as_deref(),
            Some("`diffuse` of material \"red\"")
        );
        assert_eq!(
            context_of("0)]").subject().as_deref(),
            Some("`radius` of the sphere of prefab \"ball\"")
        );
        assert_eq!(
            context_of("-1),").subject().as_deref(),
            Some("setting `fps`")
        );
        assert_eq!(
            context_of("(0.1,").subject().as_deref(),
            Some("the scene's `ambient`")
        );
    }

    #[test]
    fn an_unclosed_comment_is_found_where_it_opens() {
        assert_eq!(unclosed_block_comment(SCENE), None);
        let text = "(\n /* one /* two */\n entities: [],\n)";
        assert_eq!(unclosed_block_comment(text), Some(3));
        assert_eq!(unclosed_block_comment("(\"/*\")"), None);
    }

    #[test]
    fn components_are_found_outside_strings_and_comments() {
        let found = component_occurrences(SCENE);
        assert_eq!(found["Sphere"].len(), 2);
        assert!(!found.contains_key("nested"));
        assert_eq!(identifier_before("(scale 5)", 7), Some("scale"));
        assert_eq!(identifier_before("(1 5)", 3), None);
    }

    #[test]
    fn phrases_read_as_words() {
        assert_eq!(component_phrase("PointLight"), "point light");
        assert_eq!(component_phrase("DirectionalLight"), "directional light");
        assert_eq!(component_phrase("SpotLight"), "spotlight");
    }
}
