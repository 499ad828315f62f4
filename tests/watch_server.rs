//! `feny watch` without a browser: what the server serves (and refuses), the frames' buffers,
//! saves, broken scenes and watched mesh files, through the real binary.

mod common;
mod watch_support;

use common::TempDir;
use feny::film::Film;
use serde_json::Value;
use watch_support::{Events, WatchProcess, get, request, save};

/// A small scene with two lights; `{color}` is the sphere's diffuse colour.
fn scene_text(color: &str) -> String {
    format!(
        r#"(
    settings: (width: 64, height: 40, samples: 2),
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

/// The full render of `path` as `feny render` makes it.
fn reference_film(path: &std::path::Path) -> Film {
    let scene = feny::watch::load_scene(path).expect("scene loads");
    let meshes = feny::flat::build_meshes(&scene);
    let flat = feny::flat::FlatScene::extract(&scene, &meshes, scene.settings);
    feny::render::render(&flat, &Default::default(), None).0
}

fn film_bytes(film: &Film) -> Vec<u8> {
    let slots = (0..film.slots()).flat_map(|s| film.slot(s).iter());
    slots
        .chain(&film.reflected)
        .chain(&film.refracted)
        .flat_map(|v| v.to_array())
        .flat_map(f32::to_le_bytes)
        .collect()
}

fn is_full(state: &Value) -> bool {
    state["frame"]["pass"] == "full"
}

#[test]
fn serves_the_page_events_and_frames_and_nothing_else() {
    let dir = TempDir::new("watch-routes");
    let scene = dir.write("s.ron", &scene_text("(0.8, 0.2, 0.1)"));
    // A file next to the scene that must stay out of reach.
    dir.write("secret.txt", "secret");
    let watch = WatchProcess::start(&scene);
    let page = get(watch.addr, "/");
    assert_eq!(page.status, 200);
    assert!(String::from_utf8_lossy(&page.body).contains("<title>feny watch</title>"));
    let secret = scene.with_file_name("secret.txt");
    let absolute = format!("/{}", secret.display());
    for target in [
        "/../Cargo.toml",
        "/..%2fCargo.toml",
        "/%2e%2e/Cargo.toml",
        "/%2E%2E/%2E%2E/etc/passwd",
        "/frame/../s.ron",
        "/frame/..%2f..%2fsecret.txt",
        "/secret.txt",
        "/s.ron",
        "//etc/passwd",
        "/etc/passwd",
        absolute.as_str(),
        "/events/../secret.txt",
        "/frame/999999",
    ] {
        let r = get(watch.addr, target);
        assert_eq!(r.status, 404, "{target}");
        assert!(
            !String::from_utf8_lossy(&r.body).contains("secret"),
            "{target}"
        );
    }
    assert_eq!(
        request(watch.addr, "POST", "/", &watch.addr.to_string(), b"").status,
        405
    );
    // A page of another site that resolves its own name to 127.0.0.1 is refused.
    assert_eq!(
        request(watch.addr, "GET", "/", "attacker.example:80", b"").status,
        403
    );
}

#[test]
fn frames_carry_the_term_buffers_and_follow_saves_and_errors() {
    let dir = TempDir::new("watch-saves");
    let scene = dir.write("s.ron", &scene_text("(0.8, 0.2, 0.1)"));
    let watch = WatchProcess::start(&scene);
    let mut events = Events::open(watch.addr);

    // The first full frame holds exactly the renderer's buffers.
    let first = events.until("a full frame", is_full);
    let frame = &first["frame"];
    assert_eq!(
        (frame["width"].as_u64(), frame["height"].as_u64()),
        (Some(64), Some(40))
    );
    assert_eq!(frame["slots"], 3 + 3 * 2);
    assert_eq!(frame["lights"][0]["name"], "key");
    let id = frame["id"].as_u64().expect("id");
    let body = get(watch.addr, &format!("/frame/{id}")).body;
    assert_eq!(body, film_bytes(&reference_film(&scene)));

    // A save: first the coarse pass (a quarter per side, 1 spp), then the full one. The
    // stream sends the latest state, so on a busy machine the full frame can replace the
    // coarse one before it is sent; the frame ids still show that both passes ran.
    save(&scene, &scene_text("(0.1, 0.3, 0.9)"));
    let after_save = events.until("a frame of the save", |s| {
        s["frame"]["id"].as_u64().is_some_and(|n| n > id)
    });
    let second = if after_save["frame"]["pass"] == "coarse" {
        assert_eq!(after_save["frame"]["width"], 16);
        assert_eq!(after_save["frame"]["height"], 10);
        assert_eq!(after_save["frame"]["samples"], 1);
        events.until("a new full frame", is_full)
    } else {
        eprintln!("note: the coarse frame was replaced by the full one before it was sent");
        after_save
    };
    assert!(is_full(&second), "{second}");
    let second_id = second["frame"]["id"].as_u64().expect("id");
    assert!(
        second_id >= id + 2,
        "a coarse pass before the full one: {id} -> {second_id}"
    );
    let body = get(watch.addr, &format!("/frame/{second_id}")).body;
    assert_eq!(body, film_bytes(&reference_film(&scene)));
    // Only the current frame is served.
    assert_eq!(get(watch.addr, &format!("/frame/{id}")).status, 404);

    // A broken save: the CLI's diagnostic, located, with the last good frame kept.
    let broken = scene_text("(0.1, 0.3, 0.9)").replace("radius: 0.8", "radius: -0.8");
    save(&scene, &broken);
    let failed = events.until("an error", |s| !s["error"].is_null());
    let cli = std::process::Command::new(env!("CARGO_BIN_EXE_feny"))
        .arg("check")
        .arg(&scene)
        .output()
        .expect("run feny check");
    let cli_report = String::from_utf8_lossy(&cli.stderr);
    assert_eq!(failed["error"]["report"], cli_report.as_ref());
    let line = broken
        .lines()
        .position(|l| l.contains("radius: -0.8"))
        .expect("line")
        + 1;
    assert_eq!(failed["error"]["line"], line);
    let column = broken
        .lines()
        .nth(line - 1)
        .and_then(|l| l.find("-0.8"))
        .expect("col")
        + 1;
    assert_eq!(failed["error"]["column"], column);
    assert!(
        failed["error"]["headline"]
            .as_str()
            .is_some_and(|h| h.contains(&format!("s.ron:{line}:{column}"))),
        "{failed}"
    );
    assert_eq!(failed["frame"]["id"], second_id);

    // The next good save clears it.
    save(&scene, &scene_text("(0.9, 0.9, 0.1)"));
    let fixed = events.until("a cleared error", |s| s["error"].is_null());
    assert!(fixed["frame"]["id"].as_u64() > Some(second_id));
}

#[test]
fn a_saved_mtl_file_re_renders() {
    let dir = TempDir::new("watch-mesh");
    dir.write(
        "tri.obj",
        "mtllib tri.mtl\nv -1 0 0\nv 1 0 0\nv 0 1.5 0\nusemtl paint\nf 1 2 3\n",
    );
    let mtl = dir.write("tri.mtl", "newmtl paint\nKd 0.9 0.1 0.1\n");
    let scene = dir.write(
        "m.ron",
        r#"(
    settings: (width: 32, height: 24),
    entities: [
        [Camera(eye: (0, 0.7, 4), target: (0, 0.7, 0), fov: 40)],
        [Mesh(file: "tri.obj")],
        [PointLight(position: (0, 1, 4))],
    ],
)
"#,
    );
    let watch = WatchProcess::start(&scene);
    let mut events = Events::open(watch.addr);
    let first = events.until("a full frame", is_full)["frame"]["id"]
        .as_u64()
        .expect("id");
    let before = get(watch.addr, &format!("/frame/{first}")).body;
    save(&mtl, "newmtl paint\nKd 0.1 0.9 0.1\n");
    let second = events.until("a frame after the MTL save", |s| {
        is_full(s) && s["frame"]["id"].as_u64() > Some(first)
    })["frame"]["id"]
        .as_u64()
        .expect("id");
    let after = get(watch.addr, &format!("/frame/{second}")).body;
    assert_eq!(after, film_bytes(&reference_film(&scene)));
    assert_ne!(before, after);
}

#[test]
fn a_broken_mesh_file_is_watched_until_it_is_fixed() {
    let dir = TempDir::new("watch-broken-mesh");
    let good = "v -1 0 0\nv 1 0 0\nv 0 1.5 0\nf 1 2 3\n";
    let mesh = dir.write("tri.obj", good);
    let scene = dir.write(
        "m.ron",
        r#"(
    settings: (width: 32, height: 24),
    entities: [
        [Camera(eye: (0, 0.7, 4), target: (0, 0.7, 0), fov: 40)],
        [Mesh(file: "tri.obj")],
        [PointLight(position: (0, 1, 4))],
    ],
)
"#,
    );
    let watch = WatchProcess::start(&scene);
    let mut events = Events::open(watch.addr);
    events.until("a full frame", is_full);
    save(&mesh, "v -1 0 0\nv 1 0 nope\nf 1 2 3\n");
    let failed = events.until("an error", |s| !s["error"].is_null());
    assert!(
        failed["error"]["headline"]
            .as_str()
            .is_some_and(|h| h.contains("tri.obj:2:")),
        "{failed}"
    );
    // Fixing the mesh alone (the scene file is untouched) brings the image back.
    save(&mesh, good);
    events.until("the error cleared", |s| s["error"].is_null() && is_full(s));
}
