//! Hostile input against the real binary: each reproducer of the hostile-input sweep (issue 10)
//! ends in a clean, located error with a non-zero exit, never a panic, a hang or a flood.

mod common;

use std::process::Command;

use common::{TempDir, feny};

/// A scene that renders: camera, one mesh, one light.
const MESH_SCENE: &str = r#"(
    settings: (width: 8, height: 6),
    entities: [
        [Camera(eye: (0, 0, 5), target: (0, 0, 0))],
        [Mesh(file: "m.obj")],
        [PointLight(position: (1, 2, 3))],
    ],
)"#;

const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

/// `feny check` of a scene file with these bytes; returns the run.
fn check_bytes(dir: &TempDir, bytes: &[u8]) -> common::Run {
    let scene = dir.path("s.ron");
    std::fs::write(&scene, bytes).expect("write scene");
    feny(&["check", scene.to_str().unwrap()])
}

/// Asserts a failed run (exit 1, no panic) whose stderr has every part.
fn assert_fails_with(run: &common::Run, parts: &[&str]) {
    assert_eq!(
        run.status.code(),
        Some(1),
        "exit code; stderr:\n{}",
        run.stderr
    );
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    for p in parts {
        assert!(run.stderr.contains(p), "expected `{p}` in:\n{}", run.stderr);
    }
}

#[test]
fn non_ascii_text_at_a_ron_error_is_located_not_a_panic() {
    let dir = TempDir::new("non-ascii");
    let r = check_bytes(&dir, "(settings: (width: é))".as_bytes());
    assert_fails_with(
        &r,
        &[
            "Error: Expected integer",
            "s.ron:1:20 ]",
            "(settings: (width: é))",
        ],
    );
    let r = check_bytes(&dir, "(entities: [[Camera(fov: ½)]])".as_bytes());
    assert_fails_with(
        &r,
        &[
            "Error: Expected float",
            "s.ron:1:26 ]",
            "expected a number here",
        ],
    );
}

#[test]
fn a_byte_order_mark_is_skipped() {
    let dir = TempDir::new("bom");
    let r = check_bytes(
        &dir,
        "\u{feff}(entities: [[Camera()], [Sphere()]])".as_bytes(),
    );
    assert!(r.status.success(), "{}", r.stderr);
    let r = check_bytes(
        &dir,
        "\u{feff}(entities: [[Camera()], [Sphere(radius: -1)]])".as_bytes(),
    );
    // Columns count from after the mark, as editors show them.
    assert_fails_with(&r, &["s.ron:1:41 ]"]);
}

#[test]
fn a_file_of_nul_bytes_prints_a_short_excerpt() {
    let dir = TempDir::new("nul");
    let r = check_bytes(&dir, &vec![0u8; 16 << 20]);
    assert_fails_with(
        &r,
        &[
            "Error: expected the scene file: one parenthesised list of sections such as `(entities: [...])`",
            "s.ron:1:1 ]",
            "…",
        ],
    );
    assert!(r.stderr.len() < 2000, "{} bytes of stderr", r.stderr.len());
}

#[test]
fn a_scene_that_is_not_utf8_is_located() {
    let dir = TempDir::new("utf8");
    let r = check_bytes(&dir, b"(entities: [[Camera()]], // caf\xe9\n)");
    assert_fails_with(
        &r,
        &[
            "Error: the scene file is not UTF-8 text: byte 0xe9 at offset 31",
            "s.ron:1:32 ]",
            "Help: save the file as UTF-8",
        ],
    );
}

#[test]
fn only_regular_scene_files_are_read() {
    let r = feny(&["check", "/dev/zero"]);
    assert_eq!(r.status.code(), Some(1));
    assert_eq!(
        r.stderr,
        "error: /dev/zero: the scene file is not a regular file (a folder, device or FIFO cannot be read as one)\n"
    );
    let dir = TempDir::new("fifo-scene");
    let fifo = dir.path("s.ron");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success())
    );
    // Returns at once instead of waiting for a writer.
    let r = feny(&["check", fifo.to_str().unwrap()]);
    assert_fails_with(&r, &["the scene file is not a regular file"]);
}

/// `feny check` of `MESH_SCENE` with `m.obj` (and `m.mtl` if given).
fn check_mesh(dir: &TempDir, obj: &str, mtl: Option<&str>) -> common::Run {
    let scene = dir.write("s.ron", MESH_SCENE);
    dir.write("m.obj", obj);
    if let Some(mtl) = mtl {
        dir.write("m.mtl", mtl);
    }
    feny(&["check", scene.to_str().unwrap()])
}

#[test]
fn an_mtl_colour_with_one_number_is_located_not_a_panic() {
    let dir = TempDir::new("mtl-kd");
    let obj = format!("mtllib m.mtl\n{TRIANGLE}usemtl m\nf 1 2 3\n");
    let r = check_mesh(&dir, &obj, Some("newmtl m\nKd 1.0\n"));
    assert_fails_with(
        &r,
        &[
            "Error: `Kd` needs three numbers (r g b), not 1",
            "m.mtl:2:1 ]",
            "expected `Kd r g b`",
        ],
    );
    let r = check_mesh(&dir, &obj, Some("newmtl m\nNs\n"));
    assert_fails_with(&r, &["Error: `Ns` needs a number", "m.mtl:2:1 ]"]);
    let r = check_mesh(&dir, &obj, Some("newmtl m\nillum 300\n"));
    assert_fails_with(
        &r,
        &[
            "Error: `illum` value `300` is not a whole number from 0 to 255",
            "m.mtl:2:7 ]",
        ],
    );
    let r = check_mesh(&dir, &obj, Some("newmtl m\nmap_Kd   \n"));
    assert_fails_with(
        &r,
        &["Error: `map_Kd` needs a texture file name", "m.mtl:2:1 ]"],
    );
    let r = check_mesh(&dir, &obj, Some("newmtl m\nKd 1 1 1\nKs 1 x 1\n"));
    assert_fails_with(
        &r,
        &[
            "Error: `Ks` value `x` is not a finite number",
            "m.mtl:3:6 ]",
        ],
    );
    let r = check_mesh(&dir, &obj, Some("newmtl\n"));
    assert_fails_with(
        &r,
        &["Error: `newmtl` needs a material name", "m.mtl:1:1 ]"],
    );
    // A valid library loads; a missing one is not fatal.
    let r = check_mesh(&dir, &obj, Some("newmtl m\nKd 1 0.5 0\n"));
    assert!(r.status.success(), "{}", r.stderr);
    let r = check_mesh(&dir, &format!("mtllib gone.mtl\n{TRIANGLE}f 1 2 3\n"), None);
    assert!(r.status.success(), "{}", r.stderr);
}

#[test]
fn an_mtl_library_that_never_ends_is_refused() {
    let dir = TempDir::new("mtl-unbounded");
    let r = check_mesh(
        &dir,
        &format!("mtllib /dev/zero\n{TRIANGLE}f 1 2 3\n"),
        None,
    );
    assert_fails_with(
        &r,
        &[
            "Error: MTL library `/dev/zero`: the MTL file is not a regular file",
            "m.obj:1:1 ]",
        ],
    );
    let fifo = dir.path("fifo.mtl");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success())
    );
    let r = check_mesh(&dir, &format!("mtllib fifo.mtl\n{TRIANGLE}f 1 2 3\n"), None);
    assert_fails_with(
        &r,
        &[
            "Error: MTL library `fifo.mtl`: the MTL file is not a regular file",
            "m.obj:1:1 ]",
        ],
    );
}

#[test]
fn every_obj_error_tobj_would_report_is_located() {
    let dir = TempDir::new("obj-errors");
    let cases: [(&str, &[&str]); 9] = [
        (
            "v 0 0 0\nusemtl\n",
            &["Error: `usemtl` needs a material name", "m.obj:2:1 ]"],
        ),
        (
            "v 0 0 0 0\n",
            &[
                "Error: vertex weight `w` is 0 (the coordinates are divided by it)",
                "m.obj:1:9 ]",
            ],
        ),
        (
            "v 0 0 0 1 1\n",
            &[
                "Error: a vertex has 3 coordinates, then a weight or 3 colour values, not 5 values",
                "m.obj:1:1 ]",
            ],
        ),
        (
            "vt 0\n",
            &["Error: a texture coordinate needs 2 numbers", "m.obj:1:1 ]"],
        ),
        (
            "vn 0 0 zero\n",
            &[
                "Error: normal component `zero` is not a number",
                "m.obj:1:8 ]",
            ],
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2 3\n",
            &[
                "Error: face corner `1/1` does not name one of the 0 texture coordinates defined before this line",
                "m.obj:4:3 ]",
            ],
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//9 2 3\n",
            &[
                "Error: face corner `1//9` does not name one of the 0 normals defined before this line",
                "m.obj:4:3 ]",
            ],
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/1/1/1 3\n",
            &[
                "Error: face corner `2/1/1/1` is not of the form v, v/vt, v//vn or v/vt/vn",
                "m.obj:4:5 ]",
            ],
        ),
        (
            "v 0 0 0 1 1 1\nv 1 0 0\n",
            &[
                "Error: some vertices have colours and others not",
                "m.obj:2:1 ]",
            ],
        ),
    ];
    for (obj, parts) in cases {
        let r = check_mesh(&dir, obj, None);
        assert_fails_with(&r, parts);
    }
    // Comments after the values are allowed (tobj alone would read them as values).
    let r = check_mesh(&dir, "v 0 0 0 # a\nv 1 0 0\nv 0 1 0\nf 1 2 3 # tri\n", None);
    assert!(r.status.success(), "{}", r.stderr);
}

/// `feny render` of an animated scene into `dir/out/frame_####.png` with extra arguments.
fn render_frames(
    dir: &TempDir,
    scene_settings: &str,
    extra: &[&str],
    envs: &[(&str, &str)],
) -> common::Run {
    let scene = dir.write(
        "anim.ron",
        &format!(
            r#"(
    settings: (width: 4, height: 3{scene_settings}),
    entities: [
        [Camera(eye: (0, 0, 5), target: (0, 0, 0))],
        [Sphere(), Animation(translation: Linear([(0, (0, 0, 0)), (1, (1, 0, 0))]))],
        [PointLight(position: (1, 2, 3))],
    ],
)"#
        ),
    );
    let pattern = dir.path("out/frame_####.png");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "-o",
        pattern.to_str().unwrap(),
        "-q",
    ];
    args.extend_from_slice(extra);
    let out = Command::new(env!("CARGO_BIN_EXE_feny"))
        .args(&args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .envs(envs.iter().copied())
        .output()
        .expect("run feny");
    common::Run {
        status: out.status,
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

#[test]
fn frame_counts_are_limited_before_allocating() {
    let dir = TempDir::new("frame-limits");
    let r = render_frames(&dir, "", &["--frames", "0..4294967295"], &[]);
    assert_fails_with(&r, &[]);
    assert_eq!(
        r.stderr,
        "error: --frames: frame range `0..4294967295` has 4294967295 frames, more than the 1000000 one run renders; split it into several ranges\n"
    );
    let r = render_frames(&dir, "", &["--frames", "4294967295"], &[]);
    assert_eq!(
        r.stderr,
        "error: --frames: frame `4294967295` is too large: the last frame number is 4294967294\n"
    );
    let r = render_frames(&dir, ", duration: 1e30", &[], &[]);
    assert_fails_with(
        &r,
        &[
            "Error: a duration of 1e30 s at 24.0 fps is more than the 1000000 frames one run renders",
            "anim.ron:2:37 ]",
        ],
    );
    assert!(!dir.path("out").exists(), "nothing is written");
}

#[test]
fn missing_output_folders_of_frame_patterns_are_created() {
    let dir = TempDir::new("frame-folders");
    let r = render_frames(
        &dir,
        "",
        &[
            "--frames",
            "0..2",
            "--aov",
            dir.path("aov/a_##.exr").to_str().unwrap(),
        ],
        &[],
    );
    assert!(r.status.success(), "{}", r.stderr);
    assert!(dir.path("out/frame_0001.png").is_file());
    assert!(dir.path("aov/a_01.exr").is_file());
}

#[test]
fn shard_auto_reads_the_slurm_array_and_refuses_unowned_frames() {
    let dir = TempDir::new("shard-auto");
    // `sbatch --array=0-7:2`: task 2 is shard 1 of 4 → frames 1 and 5 of 0..8.
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_MIN", "0"),
        ("SLURM_ARRAY_TASK_MAX", "6"),
        ("SLURM_ARRAY_TASK_STEP", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ];
    let r = render_frames(&dir, "", &["--frames", "0..8", "--shard", "auto"], &slurm);
    assert!(r.status.success(), "{}", r.stderr);
    let mut written: Vec<String> = std::fs::read_dir(dir.path("out"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    assert_eq!(written, ["frame_0001.png", "frame_0005.png"]);

    // `feny frames --missing` lists the other shards' frames.
    let pattern = dir.path("out/frame_####.png");
    let r = feny(&[
        "frames",
        "--missing",
        "--frames",
        "0..8",
        pattern.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert_eq!(r.stdout, "0\n2\n3\n4\n6\n7\n");
    assert_eq!(
        r.stderr,
        format!("6 of 8 frames of 0..8 missing for {}\n", pattern.display())
    );
    let r = feny(&[
        "frames",
        "--missing",
        "--compact",
        "--frames",
        "0..8",
        pattern.to_str().unwrap(),
    ]);
    assert_eq!(r.stdout, "0,2-4,6-7\n");

    // `--array=1,3,8` has 3 tasks over 1..8: frames would belong to no task.
    let gaps = [
        ("SLURM_ARRAY_TASK_ID", "3"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_MAX", "8"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    let r = render_frames(&dir, "", &["--frames", "0..8", "--shard", "auto"], &gaps);
    assert_eq!(
        r.stderr,
        "error: --shard auto: the job array (tasks 1 to 8, step 1, 3 tasks) is not evenly spaced, so some frames would belong to no task; submit an array like `--array=0-2` or `--array=1-8:1` with every step present\n"
    );
    let r = render_frames(&dir, "", &["--frames", "0..8", "--shard", "auto"], &[]);
    assert_fails_with(
        &r,
        &["--shard auto: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set"],
    );
}

#[test]
fn crafted_exr_headers_are_refused_before_allocating() {
    let corpus = common::repo().join("tests/fuzz-corpus/exr");
    let dir = TempDir::new("crafted-exr");
    let out = dir.path("relit.png");
    let huge = corpus.join("huge-data-window.exr");
    let r = feny(&[
        "relight",
        huge.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        r.stderr,
        format!(
            "error: {}: not a feny AOV file: its header promises 100000 × 100000 pixels, 1400000000000 bytes of channels, but the 1888-byte file cannot hold that much with ZIP16 compression (write one with `feny render … --aov`)\n",
            huge.display()
        )
    );
    let many = corpus.join("many-light-names.exr");
    let r = feny(&[
        "relight",
        many.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        r.stderr,
        format!(
            "error: {}: not a feny AOV file: the header lists 100000 light(s), but light `l000` has no channel `l000.ambient.R` (write one with `feny render … --aov`)\n",
            many.display()
        )
    );
    let r = feny(&["relight", "/dev/zero", "-o", out.to_str().unwrap()]);
    assert_eq!(
        r.stderr,
        "error: /dev/zero: not a feny AOV file: not a regular file (write one with `feny render … --aov`)\n"
    );
    assert!(!out.exists());
}
