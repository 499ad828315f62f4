//! Every output of a run appears whole and together, or not at all; outputs that are not
//! regular files (standard output, FIFOs, devices, symbolic links) are written through, never
//! renamed over; missing output folders are created. Against the real binary.

mod common;

use std::process::{Command, Stdio};

use common::{TempDir, feny};

const SCENE: &str = r#"(
    settings: (width: 8, height: 6),
    entities: [
        [Camera(eye: (0, 1, 5), target: (0, 0, 0))],
        [Sphere(radius: 1), Material((diffuse: (0.8, 0.1, 0.1)))],
        [Name("lamp"), PointLight(position: (1, 2, 3))],
    ],
)"#;

/// The files in a folder, sorted by name.
fn listing(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("read folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// The PNG bytes of the scene rendered to a regular file.
fn reference_png(dir: &TempDir) -> Vec<u8> {
    let scene = dir.write("s.ron", SCENE);
    let out = dir.path("reference.png");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    let bytes = std::fs::read(&out).expect("read reference");
    std::fs::remove_file(&out).expect("remove reference");
    bytes
}

fn render_to_stdout(dir: &TempDir, output: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_feny"))
        .args([
            "render",
            dir.path("s.ron").to_str().unwrap(),
            "-o",
            output,
            "-q",
        ])
        .stdout(Stdio::piped())
        .output()
        .expect("run feny")
}

#[test]
fn dash_and_dev_stdout_write_the_image_to_standard_output() {
    let dir = TempDir::new("stdout");
    let expected = reference_png(&dir);
    for output in ["-", "/dev/stdout"] {
        let run = render_to_stdout(&dir, output);
        assert!(
            run.status.success(),
            "{output}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert_eq!(run.stdout, expected, "{output}: the PNG bytes on stdout");
    }
    assert_eq!(listing(dir.root()), ["s.ron"], "nothing else is written");
    let r = feny(&[
        "render",
        dir.path("s.ron").to_str().unwrap(),
        "-o",
        "-",
        "--stats",
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert_eq!(
        r.stderr,
        "error: --stats prints to standard output, which `-o -` uses for the image; write the image to a file\n"
    );
}

#[test]
fn a_symbolic_link_stays_a_link_and_its_target_is_replaced() {
    let dir = TempDir::new("symlink");
    let expected = reference_png(&dir);
    std::fs::create_dir(dir.path("real")).expect("mkdir");
    std::fs::write(dir.path("real/target.png"), b"old").expect("write old target");
    std::os::unix::fs::symlink("real/target.png", dir.path("link.png")).expect("symlink");
    let r = feny(&[
        "render",
        dir.path("s.ron").to_str().unwrap(),
        "-o",
        dir.path("link.png").to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    let link = std::fs::symlink_metadata(dir.path("link.png")).expect("link metadata");
    assert!(link.file_type().is_symlink(), "the link is still a link");
    assert_eq!(
        std::fs::read(dir.path("real/target.png")).unwrap(),
        expected
    );
    assert_eq!(
        listing(&dir.path("real")),
        ["target.png"],
        "no temporary left"
    );
}

#[test]
fn a_fifo_is_written_through() {
    let dir = TempDir::new("fifo");
    let expected = reference_png(&dir);
    let fifo = dir.path("pipe.png");
    let made = Command::new("mkfifo").arg(&fifo).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo");
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).expect("read the FIFO"))
    };
    let r = feny(&[
        "render",
        dir.path("s.ron").to_str().unwrap(),
        "-o",
        fifo.to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert_eq!(reader.join().expect("reader thread"), expected);
    let meta = std::fs::symlink_metadata(&fifo).expect("fifo metadata");
    assert!(
        !meta.is_file(),
        "the FIFO was not replaced by a regular file"
    );
    assert_eq!(listing(dir.root()), ["pipe.png", "s.ron"]);
}

#[test]
fn a_device_node_is_written_through() {
    let dir = TempDir::new("device");
    let scene = dir.write("s.ron", SCENE);
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        "/dev/null",
        "--aov",
        "/dev/null.exr",
        "-q",
    ]);
    // `/dev/null.exr` does not exist and nothing may be created under /dev.
    assert_eq!(r.status.code(), Some(1), "{}", r.stderr);
    let r = feny(&["render", scene.to_str().unwrap(), "-o", "/dev/null", "-q"]);
    assert!(r.status.success(), "{}", r.stderr);
    let null = std::fs::symlink_metadata("/dev/null").expect("/dev/null");
    assert!(!null.is_file(), "/dev/null is still a device");
}

#[test]
fn missing_output_folders_are_created() {
    let dir = TempDir::new("folders");
    let scene = dir.write("s.ron", SCENE);
    let image = dir.path("a/b/out.png");
    let terms = dir.path("t/x/terms");
    let aov = dir.path("e/aov.exr");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        image.to_str().unwrap(),
        "--terms",
        terms.to_str().unwrap(),
        "--aov",
        aov.to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert!(image.is_file() && aov.is_file());
    assert!(dir.path("t/x/terms.lamp.diffuse.png").is_file());
    assert_eq!(
        listing(&dir.path("t/x")).len(),
        7 + 3,
        "7 components and 3 terms of one light"
    );
}

#[test]
fn an_output_folder_that_cannot_be_made_is_reported_before_rendering() {
    let dir = TempDir::new("unwritable");
    let scene = dir.write("s.ron", SCENE);
    dir.write("file", "a file where a folder belongs");
    let image = dir.path("file/out.png");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        image.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert_eq!(
        r.stderr,
        format!(
            "error: {}: cannot create the output folder `{}`: `{}` is a file, not a folder\n",
            image.display(),
            dir.path("file").display(),
            dir.path("file").display()
        ),
        "the error alone, before any render summary"
    );
}

#[test]
fn a_failing_term_file_leaves_the_older_outputs_untouched_and_no_temporaries() {
    let dir = TempDir::new("all-or-none");
    // A light name too long for a file name: its term files cannot be created, after the
    // image and the first terms were written.
    let long = "l".repeat(250);
    let scene = dir.write("s.ron", &SCENE.replace("\"lamp\"", &format!("\"{long}\"")));
    let image = dir.path("out.png");
    std::fs::write(&image, b"older image").expect("older image");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        image.to_str().unwrap(),
        "--terms",
        dir.path("terms").to_str().unwrap(),
        "--aov",
        dir.path("out.exr").to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(r.stderr.contains("File name too long"), "{}", r.stderr);
    assert_eq!(
        std::fs::read(&image).unwrap(),
        b"older image",
        "the older image stays"
    );
    assert_eq!(
        listing(dir.root()),
        ["out.png", "s.ron"],
        "no term file, no EXR, no temporary"
    );
}

#[test]
fn a_killed_runs_temporary_is_removed_by_the_next_run() {
    let dir = TempDir::new("stale");
    let scene = dir.write("s.ron", SCENE);
    // Process ids are below 2^22 on Linux: this one belongs to no process.
    dir.write(".out.exr.99999999.tmp", "half an EXR");
    dir.write(".out.png.99999999.tmp", "half a PNG");
    dir.write(".other.png.99999999.tmp", "another target's, left alone");
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        dir.path("out.png").to_str().unwrap(),
        "--aov",
        dir.path("out.exr").to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", r.stderr);
    assert_eq!(
        listing(dir.root()),
        [".other.png.99999999.tmp", "out.exr", "out.png", "s.ron"]
    );
}

#[test]
fn aov_files_are_identical_across_runs_and_need_no_lights() {
    let dir = TempDir::new("exr-bytes");
    let scene = dir.write("s.ron", SCENE);
    let dark = dir.write(
        "dark.ron",
        &SCENE.replace("[Name(\"lamp\"), PointLight(position: (1, 2, 3))],", ""),
    );
    for (name, scene) in [("lit", &scene), ("dark", &dark)] {
        let mut files = Vec::new();
        for run in 0..3 {
            let exr = dir.path(&format!("{name}{run}.exr"));
            let png = dir.path(&format!("{name}{run}.png"));
            let r = feny(&[
                "render",
                scene.to_str().unwrap(),
                "-o",
                png.to_str().unwrap(),
                "--aov",
                exr.to_str().unwrap(),
                "-q",
            ]);
            assert!(r.status.success(), "{name}: {}", r.stderr);
            files.push(std::fs::read(&exr).expect("read EXR"));
        }
        assert!(
            files.iter().all(|f| *f == files[0]),
            "{name}: the EXR bytes differ between runs"
        );
    }
    let aov = feny::film::exr::read_aov(&dir.path("dark0.exr")).expect("read the light-less AOV");
    assert!(aov.film.light_names.is_empty());
    let lit = feny::film::exr::read_aov(&dir.path("lit0.exr")).expect("read the AOV");
    assert_eq!(lit.film.light_names, ["lamp"]);
}

#[test]
fn too_many_threads_is_a_clear_error() {
    let dir = TempDir::new("threads");
    let scene = dir.write("s.ron", SCENE);
    let r = feny(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        dir.path("o.png").to_str().unwrap(),
        "--threads",
        "100000",
    ]);
    assert_eq!(r.status.code(), Some(1));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert_eq!(
        r.stderr,
        format!(
            "error: --threads 100000: at most 256 worker threads (this machine has {cores} cores; 0 uses them all)\n"
        )
    );
    assert_eq!(listing(dir.root()), ["s.ron"]);
}
