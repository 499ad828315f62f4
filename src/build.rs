//! Sets `cfg(feny_browser)` when Chromium and chromedriver are on PATH, so the `feny watch`
//! browser tests run there and are reported as ignored, with the reason, elsewhere; and
//! `cfg(feny_shared_meshes)` when the project guide's real meshes are beside the repository,
//! for the tests that compare with their reference figures; `cfg(feny_shared_povray)` likewise
//! for the hand-expanded POV-Ray twin of `scenes/gallery.ron`.

fn main() {
    println!("cargo::rustc-check-cfg=cfg(feny_browser)");
    println!("cargo::rustc-check-cfg=cfg(feny_shared_meshes)");
    println!("cargo::rerun-if-changed=../shared/meshes");
    if std::path::Path::new("../shared/meshes").is_dir() {
        println!("cargo::rustc-cfg=feny_shared_meshes");
    }
    println!("cargo::rustc-check-cfg=cfg(feny_shared_povray)");
    println!("cargo::rerun-if-changed=../shared/anchors/povray/gallery.ron");
    if std::path::Path::new("../shared/anchors/povray/gallery.ron").is_file() {
        println!("cargo::rustc-cfg=feny_shared_povray");
    }
    println!("cargo::rerun-if-changed=src/build.rs");
    println!("cargo::rerun-if-env-changed=PATH");
    let paths: Vec<_> = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect())
        .unwrap_or_default();
    // Installing a browser changes its directory, which reruns this script.
    for dir in paths.iter().filter(|d| d.is_dir()) {
        println!("cargo::rerun-if-changed={}", dir.display());
    }
    let found = |name: &str| paths.iter().any(|d| d.join(name).is_file());
    if found("chromium") && found("chromedriver") {
        println!("cargo::rustc-cfg=feny_browser");
    }
}
