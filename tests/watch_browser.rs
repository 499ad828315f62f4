//! `feny watch` in a real headless Chromium, driven through chromedriver: the page follows
//! saves, shows and clears the CLI's diagnostic, and relights exactly as `feny relight` sums.
//!
//! Ignored, with the reason, where Chromium or chromedriver is missing (`.ci/run` installs
//! them). The benchmark and the README screenshot are opt-in (`-- --ignored`).

mod common;
mod watch_support;

use std::path::Path;
use std::time::{Duration, Instant};

use common::TempDir;
use feny::film::{self, Film};
use glam::Vec3;
use serde_json::{Value, json};
use watch_support::{Browser, WatchProcess, save};

fn scene_text(color: &str) -> String {
    format!(
        r#"(
    settings: (width: 97, height: 61, samples: 2, encoding: Srgb),
    ambient: (0.05, 0.05, 0.05),
    entities: [
        [Camera(eye: (0, 1, 5), target: (0, 0.5, 0), fov: 40)],
        [Plane(normal: (0, 1, 0), offset: 0), Material(diffuse: (0.5, 0.5, 0.5))],
        [Sphere(radius: 0.8), Transform(translation: (0, 0.8, 0)),
         Material(diffuse: {color}, specular: (0.6, 0.6, 0.6), shininess: 30)],
        [Name("key"), PointLight(position: (2, 4, 3), diffuse: (0.9, 0.9, 0.8))],
        [Name("rim"), DirectionalLight(direction: (1, -1, -1), diffuse: (0.2, 0.3, 0.5))],
    ],
)
"#
    )
}

fn reference_film(path: &Path) -> (Film, feny::scene::Encoding) {
    let scene = feny::watch::load_scene(path).expect("scene loads");
    let meshes = feny::flat::build_meshes(&scene);
    let flat = feny::flat::FlatScene::extract(&scene, &meshes, scene.settings);
    (
        feny::render::render(&flat, &Default::default(), None).0,
        scene.settings.encoding,
    )
}

/// RGB bytes of the canvas (dropping alpha, which must be opaque).
fn rgb(rgba: &[u8]) -> Vec<u8> {
    assert!(rgba.chunks(4).all(|p| p[3] == 255));
    rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect()
}

/// Waits for the page to have drawn a full pass newer than `after`; returns its id.
fn wait_full_paint(browser: &Browser, after: i64) -> i64 {
    browser
        .wait_for(
            "a full pass drawn",
            "const p = window.feny && window.feny.lastPaint;
             return p && p.pass === 'full' && p.id > arguments[0] ? p.id : null;",
            json!([after]),
        )
        .as_i64()
        .expect("id")
}

fn profile(dir: &TempDir) -> std::path::PathBuf {
    let p = dir.path("chromium-profile");
    std::fs::create_dir_all(&p).expect("profile dir");
    p
}

#[test]
#[cfg_attr(
    not(feny_browser),
    ignore = "needs chromium and chromedriver on PATH (.ci/run installs them)"
)]
fn page_follows_saves_shows_errors_and_relights_exactly() {
    let dir = TempDir::new("watch-browser");
    let scene = dir.write("s.ron", &scene_text("(0.8, 0.2, 0.1)"));
    let watch = WatchProcess::start(&scene);
    let browser = Browser::start(profile(&dir), 900, 600);
    browser.goto(&watch.url());

    // The first full pass is the renderer's image, byte for byte.
    let first = wait_full_paint(&browser, 0);
    let (w, h, before) = browser.canvas_rgba();
    // An odd pixel count: the kernels work in steps of four pixels.
    assert_eq!((w, h), (97, 61));
    let (film, encoding) = reference_film(&scene);
    assert_eq!(rgb(&before), film::encode_rgb8(&film.beauty(), encoding));

    // A save changes the displayed image in place (no reload: the page's state survives).
    browser.eval("window.feny.marker = 42;", json!([]));
    save(&scene, &scene_text("(0.1, 0.3, 0.9)"));
    let second = wait_full_paint(&browser, first);
    let (_, _, after) = browser.canvas_rgba();
    assert_ne!(before, after, "the image changed");
    let (film, encoding) = reference_film(&scene);
    assert_eq!(rgb(&after), film::encode_rgb8(&film.beauty(), encoding));
    assert_eq!(browser.eval("return window.feny.marker;", json!([])), 42);

    // A broken save: the overlay shows the CLI's located diagnostic over the last image.
    let broken = scene_text("(0.1, 0.3, 0.9)").replace("shininess: 30", "shinyness: 30");
    save(&scene, &broken);
    let shown = browser.wait_for(
        "the error overlay",
        "const e = document.getElementById('error');
         return e.hidden ? null : [e.innerText, document.getElementById('error-report').textContent];",
        json!([]),
    );
    let line = broken
        .lines()
        .position(|l| l.contains("shinyness"))
        .expect("line")
        + 1;
    let column = broken
        .lines()
        .nth(line - 1)
        .and_then(|l| l.find("shinyness"))
        .expect("col")
        + 1;
    let overlay = shown[0].as_str().expect("text");
    assert!(
        overlay.contains(&format!("s.ron:{line}:{column}")),
        "line:column {line}:{column} in {overlay}"
    );
    assert!(overlay.contains("did you mean `shininess`?"), "{overlay}");
    let cli = std::process::Command::new(env!("CARGO_BIN_EXE_feny"))
        .arg("check")
        .arg(&scene)
        .output()
        .expect("run feny check");
    assert_eq!(shown[1], String::from_utf8_lossy(&cli.stderr).as_ref());
    assert!(String::from_utf8_lossy(&cli.stderr).contains("Help: did you mean `shininess`?"));
    assert_eq!(browser.canvas_rgba().2, after, "the last good image stays");

    // Fixed: the overlay goes away and a new image arrives.
    save(&scene, &scene_text("(0.1, 0.3, 0.9)"));
    browser.wait_for(
        "the overlay to clear",
        "return document.getElementById('error').hidden;",
        json!([]),
    );
    let third = wait_full_paint(&browser, second);

    // Move the first light's slider with the keyboard and recolour the second light: the
    // pixels are the relit sum, encoded as `feny relight` encodes it.
    let slider = browser.find("#intensity-0");
    browser.send_keys(&slider, &"\u{E012}".repeat(35));
    browser.eval(
        "const p = document.getElementById('color-1');
         p.value = '#ff8040'; p.dispatchEvent(new Event('input'));",
        json!([]),
    );
    let factors = browser.eval("return window.feny.factors();", json!([]));
    let factors: Vec<Vec3> = factors
        .as_array()
        .expect("factors")
        .iter()
        .map(|f| {
            let c = |i: usize| f[i].as_f64().expect("factor") as f32;
            Vec3::new(c(0), c(1), c(2))
        })
        .collect();
    assert_eq!(factors[0], Vec3::splat(0.65));
    assert_eq!(factors[1], Vec3::new(1.0, 128.0 / 255.0, 64.0 / 255.0));
    let (_, _, relit) = browser.canvas_rgba();
    let (film, encoding) = reference_film(&scene);
    let expected = film::encode_rgb8(&feny::relight::relit_beauty(&film, &factors), encoding);
    assert_ne!(expected, film::encode_rgb8(&film.beauty(), encoding));
    assert_eq!(rgb(&relit), expected);
    // Chromium has WebAssembly SIMD: that was the kernels' sum; the plain-JS one agrees.
    assert_eq!(browser.eval("return window.feny.useWasm;", json!([])), true);
    browser.eval("window.feny.useWasm = false; draw();", json!([]));
    assert_eq!(rgb(&browser.canvas_rgba().2), expected, "JS path");
    browser.eval("window.feny.useWasm = true; draw();", json!([]));
    assert_eq!(
        browser.eval("return window.feny.lastPaint.id;", json!([])),
        third,
        "relit without a new frame"
    );
    let command = browser.eval(
        "return document.getElementById('relight').textContent;",
        json!([]),
    );
    assert!(
        command
            .as_str()
            .is_some_and(|c| c
                .contains("--light \"key=0.65,0.65,0.65\" --light \"rim=1,0.5019608,0.2509804\"")),
        "{command}"
    );

    // The page's command gives the same bytes through `feny render --aov` and `feny relight`.
    let command = command.as_str().expect("command");
    let aov = dir.path("a.exr");
    let relit_png = dir.path("relit.png");
    let feny = |args: &[&std::ffi::OsStr]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_feny"))
            .args(args)
            .output()
            .expect("run feny");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let png = dir.path("render.png");
    feny(&[
        "render".as_ref(),
        scene.as_os_str(),
        "-q".as_ref(),
        "-o".as_ref(),
        png.as_os_str(),
        "--aov".as_ref(),
        aov.as_os_str(),
    ]);
    // The quoted `NAME=factors` arguments, in order.
    let edits: Vec<&str> = command.split('"').skip(1).step_by(2).collect();
    let mut args = vec!["relight".as_ref(), aov.as_os_str(), "-q".as_ref()];
    for edit in &edits {
        args.push("--light".as_ref());
        args.push(edit.as_ref());
    }
    args.extend(["-o".as_ref(), relit_png.as_os_str()]);
    feny(&args);
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&relit_png).expect("relit png"),
    ));
    let mut reader = decoder.read_info().expect("png header");
    let mut cli_pixels = vec![0; reader.output_buffer_size().expect("size")];
    reader.next_frame(&mut cli_pixels).expect("png pixels");
    assert_eq!(rgb(&relit), cli_pixels, "page == feny relight");

    // A pass from the selector: the key light's diffuse buffer alone.
    browser.eval(
        "const s = document.getElementById('pass'); s.value = '4'; s.dispatchEvent(new Event('change'));",
        json!([]),
    );
    let (_, _, pass) = browser.canvas_rgba();
    assert_eq!(
        rgb(&pass),
        film::encode_rgb8(
            film.slot(feny::slots::light_slot(0, feny::slots::LightTerm::Diffuse)),
            encoding
        )
    );
}

/// The README's screenshot of the page on the showcase scene, with the spot light recoloured.
#[test]
#[ignore = "writes docs/images/watch.png: cargo test --release --test watch_browser -- --ignored readme_screenshot"]
fn readme_screenshot() {
    let dir = TempDir::new("watch-shot");
    let scene = dir.path("showcase.ron");
    std::fs::copy("scenes/showcase.ron", &scene).expect("copy the showcase");
    let watch = WatchProcess::start(&scene);
    let browser = Browser::start(profile(&dir), 1200, 720);
    browser.goto(&watch.url());
    wait_full_paint(&browser, 0);
    browser.eval(
        "const p = document.getElementById('color-2');
         p.value = '#60a0ff'; p.dispatchEvent(new Event('input'));
         const s = document.getElementById('intensity-1');
         s.value = 2.5; s.dispatchEvent(new Event('input'));",
        json!([]),
    );
    std::fs::create_dir_all("docs/images").expect("docs/images");
    std::fs::write("docs/images/watch.png", browser.screenshot()).expect("write the screenshot");
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Save → new pixels in the page, and relighting per slider move, on `scenes/showcase.ron`.
#[test]
#[ignore = "benchmark: cargo test --release --test watch_browser -- --ignored --nocapture bench_watch"]
fn bench_watch_latency_and_relight() {
    let dir = TempDir::new("watch-bench");
    let scene = dir.path("showcase.ron");
    let text = std::fs::read_to_string("scenes/showcase.ron").expect("showcase");
    save(&scene, &text);
    let watch = WatchProcess::start(&scene);
    let browser = Browser::start(profile(&dir), 1300, 800);
    browser.goto(&watch.url());
    let mut last = wait_full_paint(&browser, 0);

    // Save → first pass drawn, measured on the page's clock against the save time.
    let mut latencies = Vec::new();
    let mut server_side = Vec::new();
    for round in 0..12 {
        std::thread::sleep(Duration::from_millis(300));
        let edited = text.replace(
            "radius: 0.7",
            &format!("radius: {}", 0.6 + 0.01 * f64::from(round % 2)),
        );
        let saved_at = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .expect("clock")
            .as_secs_f64()
            * 1e3;
        save(&scene, &edited);
        let paint = browser.wait_for(
            "the first pass",
            "const p = window.feny.lastPaint;
             return p && p.id > arguments[0] ? [p.id, p.at, window.feny.meta.ready_ms] : null;",
            json!([last]),
        );
        last = wait_full_paint(&browser, last);
        if round > 0 {
            latencies.push(paint[1].as_f64().expect("at") - saved_at);
            server_side.push(paint[2].as_f64().expect("ready"));
        }
    }

    // A save while the full pass renders: that pass stops, and the new first pass appears.
    let mut during_full = Vec::new();
    for round in 0..6 {
        std::thread::sleep(Duration::from_millis(300));
        let radius = |k: u32| format!("radius: {}", 0.5 + 0.01 * f64::from(k));
        save(&scene, &text.replace("radius: 0.7", &radius(2 * round)));
        browser.wait_for(
            "the first pass",
            "const p = window.feny.lastPaint; return p && p.id > arguments[0] ? p.id : null;",
            json!([last]),
        );
        // The full pass of that save is now rendering.
        std::thread::sleep(Duration::from_millis(30));
        let seen = browser
            .eval("return window.feny.lastPaint.id;", json!([]))
            .as_i64()
            .expect("id");
        let saved_at = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .expect("clock")
            .as_secs_f64()
            * 1e3;
        save(&scene, &text.replace("radius: 0.7", &radius(2 * round + 1)));
        let paint = browser.wait_for(
            "the next save's first pass",
            "const p = window.feny.lastPaint;
             return p && p.id > arguments[0] && p.pass === 'coarse' ? p.at : null;",
            json!([seen]),
        );
        during_full.push(paint.as_f64().expect("at") - saved_at);
        last = wait_full_paint(&browser, seen);
    }

    // Relighting: one slider step at a time, the page's own time for sum + encode + draw.
    let slider = browser.find("#intensity-0");
    let mut relight = Vec::new();
    let start = Instant::now();
    for _ in 0..30 {
        browser.send_keys(&slider, "\u{E012}");
        relight.push(
            browser
                .eval("return window.feny.lastRelightMs;", json!([]))
                .as_f64()
                .expect("ms"),
        );
    }
    let per_move = start.elapsed().as_secs_f64() * 1e3 / 30.0;
    println!(
        "watch bench (showcase.ron 800×500, first pass 200×125 at 1 spp): save → pixels median {:.1} ms (min {:.1}, max {:.1}); server load+render median {:.1} ms",
        median(latencies.clone()),
        latencies.iter().copied().fold(f64::INFINITY, f64::min),
        latencies.iter().copied().fold(0.0, f64::max),
        median(server_side)
    );
    println!(
        "save during a full pass → new first pass drawn: median {:.1} ms (min {:.1}, max {:.1})",
        median(during_full.clone()),
        during_full.iter().copied().fold(f64::INFINITY, f64::min),
        during_full.iter().copied().fold(0.0, f64::max)
    );
    println!(
        "relight per slider move at 800×500: median {:.2} ms (max {:.2}); WebDriver round trip per move {:.1} ms",
        median(relight.clone()),
        relight.iter().copied().fold(0.0, f64::max),
        per_move
    );
    let _: Value = browser.eval("return 0;", json!([]));
}
