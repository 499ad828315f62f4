//! `docs/scene-format.md` must name every field and variant the scene loader accepts.
//!
//! The field lists are not written down here: they are read from the types' own serde
//! `Deserialize` implementations by a deserializer that records the `fields` and `variants`
//! serde passes to it, so a field added to a component without documentation fails this test.

use std::cell::RefCell;

use feny::scene::{
    Camera, Cuboid, DirectionalLight, Material, Mesh, Plane, PointLight, SceneFile, Settings,
    Sphere, SpotLight, Transform, Triangle,
};
use serde::Deserialize;
use serde::de::{self, Visitor};

thread_local! {
    static SEEN: RefCell<Vec<&'static str>> = const { RefCell::new(Vec::new()) };
}

/// A deserializer that fails at once, after noting the names serde asked for.
struct Recorder;

#[derive(Debug)]
struct Stop;
impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("stop")
    }
}
impl std::error::Error for Stop {}
impl de::Error for Stop {
    fn custom<T: std::fmt::Display>(_: T) -> Self {
        Stop
    }
}

impl<'de> de::Deserializer<'de> for Recorder {
    type Error = Stop;
    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Stop> {
        Err(Stop)
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Stop> {
        SEEN.with(|s| s.borrow_mut().extend_from_slice(fields));
        Err(Stop)
    }
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _: &'static str,
        variants: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Stop> {
        SEEN.with(|s| s.borrow_mut().extend_from_slice(variants));
        Err(Stop)
    }
    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map identifier ignored_any
    }
}

fn names_of<T: for<'de> Deserialize<'de>>() -> Vec<&'static str> {
    SEEN.with(|s| s.borrow_mut().clear());
    let _ = T::deserialize(Recorder);
    SEEN.with(|s| s.borrow().clone())
}

#[test]
fn every_field_and_variant_is_documented() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/scene-format.md"))
        .expect("docs/scene-format.md exists");
    let groups: Vec<(&str, Vec<&str>)> = vec![
        ("scene file", names_of::<SceneFile>()),
        ("Settings", names_of::<Settings>()),
        ("Transform", names_of::<Transform>()),
        ("Sphere", names_of::<Sphere>()),
        ("Plane", names_of::<Plane>()),
        ("Cuboid", names_of::<Cuboid>()),
        ("Triangle", names_of::<Triangle>()),
        ("Mesh", names_of::<Mesh>()),
        ("Material", names_of::<Material>()),
        ("PointLight", names_of::<PointLight>()),
        ("DirectionalLight", names_of::<DirectionalLight>()),
        ("SpotLight", names_of::<SpotLight>()),
        ("Camera", names_of::<Camera>()),
        ("Repeat", names_of::<feny::scene::compose::Repeat>()),
        ("Repeat step", names_of::<feny::scene::compose::Step>()),
        ("Spiral", names_of::<feny::scene::compose::Spiral>()),
        ("components", names_of::<feny::scene::Component>()),
        ("specular models", names_of::<feny::scene::SpecularModel>()),
        ("encodings", names_of::<feny::scene::Encoding>()),
        ("modes", names_of::<feny::scene::Mode>()),
    ];
    let mut missing = Vec::new();
    for (group, names) in &groups {
        assert!(!names.is_empty(), "{group}: recorder saw no names");
        for name in names {
            if !doc.contains(&format!("`{name}")) {
                missing.push(format!("{group}.{name}"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "undocumented in docs/scene-format.md: {missing:?}"
    );
}
