//! A mutation fuzzer on the stable toolchain (no nightly, no libFuzzer): byte flips, random
//! bytes, inserts, deletions, dictionary tokens, chunk copies and splices of seed inputs, each
//! run in-process under `catch_unwind`. Crashing inputs are saved under
//! `target/fuzz-crashes/<target>/`, to be added to `tests/fuzz-corpus/<target>/` once fixed.
//!
//! ```text
//! cargo bench --bench fuzz -- TARGET EXECS [SEED]     # TARGET: ron, obj, mtl, exr or all
//! ```
//!
//! Seeds: the corpus in `tests/fuzz-corpus/<target>/`, the repository's scenes and meshes, and
//! (for `exr`) AOV files rendered at start-up. Deterministic for a given SEED.

#[path = "../tests/fuzz_targets/mod.rs"]
mod targets;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A small, fast, deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Tokens that matter to each format, inserted whole.
fn dictionary(target: &str) -> Vec<&'static [u8]> {
    let common: [&[u8]; 14] = [
        b"0",
        b"-1",
        b"1e38",
        b"3.3e38",
        b"1e19",
        b"nan",
        b"inf",
        b"-0",
        b"4294967295",
        b"\xc3\xa9",
        b"\xc2\xbd",
        b"\xef\xbb\xbf",
        b"\n",
        b"\0",
    ];
    let specific: &[&[u8]] = match target {
        "ron" => &[
            b"(",
            b")",
            b"[",
            b"]",
            b":",
            b",",
            b"\"",
            b"Sphere(radius: ",
            b"Cuboid(size: (",
            b"Mesh(file: \"",
            b"Camera()",
            b"PointLight()",
            b"SpotLight(half_angle: ",
            b"Material(",
            b"Transform(scale: (",
            b"Animation(translation: Linear([(0, (",
            b"settings: (width: ",
            b"frames: \"0..=",
            b"duration: 1e30",
            b"fps: ",
            b"Name(\"",
            b"entities: [",
            b"materials: {",
            b"// ",
            b"/*",
        ],
        "obj" => &[
            b"v ",
            b"vt ",
            b"vn ",
            b"f ",
            b"l ",
            b"o ",
            b"g ",
            b"usemtl ",
            b"mtllib ",
            b"/",
            b"//",
            b"#",
            b" 1 2 3",
            b"f 1 2 3\n",
            b"v 0 0 0\n",
        ],
        "mtl" => &[
            b"newmtl ",
            b"Ka ",
            b"Kd ",
            b"Ks ",
            b"Ke ",
            b"Ns ",
            b"Ni ",
            b"d ",
            b"Tr ",
            b"illum ",
            b"map_Kd ",
            b"map_Bump ",
            b"bump ",
            b"map_d ",
            b" 1 1 1",
        ],
        _ => &[
            b"feny.lights",
            b"stringvector",
            b"channels",
            b"chlist",
            b"compression",
            b"dataWindow",
            b"box2i",
            b"\xff\xff\xff\x7f",
            b"\0\0\0\0",
            b"\x01\0\0\0",
            b"\x76\x2f\x31\x01",
        ],
    };
    common
        .iter()
        .copied()
        .chain(specific.iter().copied())
        .collect()
}

/// The seed inputs of a target.
fn seeds(target: &str, root: &Path) -> Vec<Vec<u8>> {
    let mut files: Vec<PathBuf> = Vec::new();
    let mut add_dir = |dir: PathBuf, ext: &str| {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let p = e.path();
                if ext.is_empty() || p.extension().is_some_and(|x| x == ext) {
                    files.push(p);
                }
            }
        }
    };
    add_dir(root.join("tests/fuzz-corpus").join(target), "");
    match target {
        "ron" => add_dir(root.join("scenes"), "ron"),
        "obj" => add_dir(root.join("scenes/meshes"), "obj"),
        "mtl" => add_dir(root.join("scenes/meshes"), "mtl"),
        _ => {}
    }
    files.sort();
    let mut out: Vec<Vec<u8>> = files
        .iter()
        .filter_map(|p| std::fs::read(p).ok())
        .filter(|b| b.len() < 1 << 20)
        .collect();
    if target == "exr" {
        out.extend(rendered_aovs());
    }
    if out.is_empty() {
        out.push(Vec::new());
    }
    out
}

/// Small AOV files (lights, no lights; ZIP, RLE, none, PIZ) for the EXR target.
fn rendered_aovs() -> Vec<Vec<u8>> {
    use feny::film::exr::{AovCompression, write_aov_with};
    let dir = std::env::temp_dir().join(format!("feny-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let mut out = Vec::new();
    for (lights, compression) in [
        (vec!["lamp".to_string()], AovCompression::Zip),
        (vec![], AovCompression::Rle),
        (vec!["a".into(), "b".into()], AovCompression::None),
        (vec!["key".into()], AovCompression::Piz),
    ] {
        let mut film = feny::film::Film::new(5, 3, lights);
        for (i, v) in film.terms.iter_mut().enumerate() {
            *v = glam::Vec3::splat(i as f32 * 0.01);
        }
        let path = dir.join("seed.exr");
        if write_aov_with(&path, &film, Default::default(), compression).is_ok()
            && let Ok(bytes) = std::fs::read(&path)
        {
            out.push(bytes);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    out
}

/// One mutation of `input` (1 to 4 edits).
fn mutate(
    rng: &mut Rng,
    input: &[u8],
    pool: &[Vec<u8>],
    dict: &[&[u8]],
    max_len: usize,
) -> Vec<u8> {
    let mut data = input.to_vec();
    for _ in 0..=rng.below(4) {
        let len = data.len();
        match rng.below(8) {
            0 if len > 0 => {
                let i = rng.below(len);
                data[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                data[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(len + 1);
                data.insert(i, rng.next() as u8);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let n = (1 + rng.below(16)).min(len - i);
                data.drain(i..i + n);
            }
            4 | 5 => {
                let token = dict[rng.below(dict.len())];
                let i = rng.below(len + 1);
                data.splice(i..i, token.iter().copied());
            }
            6 if len > 0 => {
                // Copy a chunk of the input elsewhere in it.
                let (a, n) = (rng.below(len), 1 + rng.below(32));
                let chunk: Vec<u8> = data[a..(a + n).min(len)].to_vec();
                let at = rng.below(len + 1);
                data.splice(at..at, chunk);
            }
            _ => {
                // Splice: our head, another input's tail.
                let other = &pool[rng.below(pool.len())];
                let cut = rng.below(len + 1);
                let from = rng.below(other.len() + 1);
                data.truncate(cut);
                data.extend_from_slice(&other[from..]);
            }
        }
    }
    data.truncate(max_len);
    data
}

/// A stable name for a crashing input.
fn fingerprint(data: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn fuzz(target: &str, execs: u64, seed: u64, root: &Path) -> (u64, usize) {
    let dict = dictionary(target);
    // Meshes are cut short: parsing and building the BVH of a 60 KB mesh per input would make
    // the OBJ target 20 times slower without reaching new code.
    let max_len = if target == "obj" { 8 << 10 } else { 1 << 20 };
    let mut pool = seeds(target, root);
    let initial = pool.len();
    let mut rng = Rng(seed.max(1) ^ (target.len() as u64).wrapping_mul(0x9e37_79b9));
    let crash_dir = root.join("target/fuzz-crashes").join(target);
    let mut crashes = std::collections::BTreeSet::new();
    let (mut accepted, mut slowest) = (0u64, Duration::ZERO);
    let started = Instant::now();
    for n in 0..execs {
        let parent = &pool[rng.below(pool.len())];
        let input = mutate(&mut rng, parent, &pool, &dict, max_len);
        let t = Instant::now();
        let result = std::panic::catch_unwind(|| targets::run(target, &input));
        let took = t.elapsed();
        if took > slowest {
            slowest = took;
            // The slowest input so far, to look at (a slow input may be an allocation bomb).
            let _ = std::fs::create_dir_all(&crash_dir);
            let _ = std::fs::write(crash_dir.join("slowest"), &input);
        }
        match result {
            Ok(Ok(())) => {
                accepted += 1;
                // Inputs that load are kept as parents: crude feedback toward deeper code.
                if pool.len() < initial + 512 {
                    pool.push(input);
                }
            }
            Ok(Err(_)) => {}
            Err(_) => {
                let name = fingerprint(&input);
                if crashes.insert(name.clone()) {
                    let _ = std::fs::create_dir_all(&crash_dir);
                    let _ = std::fs::write(crash_dir.join(&name), &input);
                    eprintln!(
                        "{target}: crash #{} after {n} execs → {}",
                        crashes.len(),
                        crash_dir.join(&name).display()
                    );
                }
            }
        }
        if (n + 1) % 200_000 == 0 {
            eprintln!(
                "{target}: {} execs, {:.0}/s, {} crashes, {accepted} accepted",
                n + 1,
                (n + 1) as f64 / started.elapsed().as_secs_f64(),
                crashes.len()
            );
        }
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "fuzz target={target} execs={execs} crashes={} accepted={accepted} seeds={initial} seconds={secs:.1} execs_per_s={:.0} slowest_ms={:.1}",
        crashes.len(),
        execs as f64 / secs.max(1e-9),
        slowest.as_secs_f64() * 1e3
    );
    (execs, crashes.len())
}

fn main() {
    // `cargo bench` passes `--bench`; everything else is ours.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let target = args.first().map_or("all", String::as_str).to_string();
    let execs: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    // Panics are the findings: report them as crashes, not as noise on stderr.
    std::panic::set_hook(Box::new(|_| {}));
    let chosen: Vec<&str> = if target == "all" {
        targets::TARGETS.to_vec()
    } else if targets::TARGETS.contains(&target.as_str()) {
        vec![target.as_str()]
    } else {
        eprintln!(
            "unknown target `{target}`; one of {:?} or all",
            targets::TARGETS
        );
        std::process::exit(2);
    };
    let mut total_crashes = 0;
    for t in chosen {
        total_crashes += fuzz(t, execs, seed, &root).1;
    }
    if total_crashes > 0 {
        std::process::exit(1);
    }
}
