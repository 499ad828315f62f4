//! The fuzz targets, shared by the mutation fuzzer (`benches/fuzz.rs`) and the corpus replay
//! (`tests/fuzz_corpus.rs`): each feeds one input to a loader in-process. A target may return
//! an error for bad input; it must never panic.
#![allow(dead_code)]

use std::path::Path;

/// The loaders under test, by name (also the corpus folder names).
pub const TARGETS: [&str; 4] = ["ron", "obj", "mtl", "exr"];

/// Runs one input through a target; `Err` is the input's error message (fine), a panic is a
/// crash.
pub fn run(target: &str, input: &[u8]) -> Result<(), String> {
    match target {
        "ron" => scene(input),
        "obj" => obj(input),
        "mtl" => mtl(input),
        "exr" => exr(input),
        other => panic!("unknown fuzz target `{other}`"),
    }
}

/// A scene file's text → world → flat scene (which builds the BVHs).
fn scene(input: &[u8]) -> Result<(), String> {
    let path = Path::new("fuzz.ron");
    let text =
        feny::error::utf8_text(path, input.to_vec(), "scene file").map_err(|e| e.report())?;
    let mut scene = feny::scene::load_str(path, text).map_err(|e| e.report())?;
    // Keep the flattened scene small whatever the input asks for: the loader is under test,
    // not the film allocation.
    let mut settings = scene.settings;
    settings.width = settings.width.min(4);
    settings.height = settings.height.min(4);
    feny::anim::animate_scene(&mut scene, 0.0);
    let meshes = feny::flat::build_meshes(&scene);
    let _ = feny::flat::FlatScene::extract(&scene, &meshes, settings);
    Ok(())
}

/// OBJ text (with no MTL files) → mesh → its BVH.
fn obj(input: &[u8]) -> Result<(), String> {
    let path = Path::new("/nonexistent-fuzz-folder/fuzz.obj");
    let text = feny::error::utf8_text(path, input.to_vec(), "mesh file").map_err(|e| e.report())?;
    let mesh = feny::scene::mesh::parse_obj(path, &text).map_err(|e| e.report())?;
    if !mesh.triangles.is_empty() {
        let _ = feny::accel::TriangleBvh::build(&mesh.triangles);
    }
    Ok(())
}

/// MTL text → materials.
fn mtl(input: &[u8]) -> Result<(), String> {
    let path = Path::new("fuzz.mtl");
    let text = feny::error::utf8_text(path, input.to_vec(), "MTL file").map_err(|e| e.report())?;
    feny::scene::mesh::parse_mtl(path, &text)
        .map_err(|e| e.report())?
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// EXR bytes → AOV file, as `feny relight` reads it.
fn exr(input: &[u8]) -> Result<(), String> {
    feny::film::exr::read_aov_bytes(Path::new("fuzz.exr"), input).map_err(|e| e.report())?;
    Ok(())
}
