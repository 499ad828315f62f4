//! Test/bench-only helpers: a minimal OBJ reader following the rules of the Embree
//! anchor harness (only `v` and `f`; fan triangulation; negative indices; degenerate
//! triangles kept), mesh generators, and the location of the shared meshes.
#![allow(dead_code)]

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::Vec3;

/// Parses OBJ text into triangles (triangle index = order of emission).
pub fn parse_obj(text: &str) -> Result<Vec<[Vec3; 3]>, String> {
    let mut verts: Vec<Vec3> = Vec::new();
    let mut tris = Vec::new();
    let mut corners: Vec<usize> = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut c = [0f32; 3];
                for x in c.iter_mut() {
                    *x = it
                        .next()
                        .and_then(|s| s.parse().ok())
                        .ok_or_else(|| format!("line {}: bad vertex", ln + 1))?;
                }
                verts.push(Vec3::from(c));
            }
            Some("f") => {
                corners.clear();
                for tok in it {
                    let idx: i64 = tok
                        .split('/')
                        .next()
                        .and_then(|s| s.parse().ok())
                        .ok_or_else(|| format!("line {}: bad face", ln + 1))?;
                    let i = if idx > 0 {
                        idx - 1
                    } else {
                        verts.len() as i64 + idx
                    };
                    if i < 0 || i as usize >= verts.len() {
                        return Err(format!("line {}: index out of range", ln + 1));
                    }
                    corners.push(i as usize);
                }
                for k in 2..corners.len() {
                    tris.push([verts[corners[0]], verts[corners[k - 1]], verts[corners[k]]]);
                }
            }
            _ => {}
        }
    }
    Ok(tris)
}

/// Loads an `.obj` or `.obj.gz` file.
pub fn load_obj(path: &Path) -> Result<Vec<[Vec3; 3]>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let text = if path.extension().is_some_and(|e| e == "gz") {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        s
    } else {
        String::from_utf8(bytes).map_err(|e| format!("{}: {e}", path.display()))?
    };
    parse_obj(&text)
}

/// `CARGO_MANIFEST_DIR/../shared/meshes`, if present.
pub fn shared_meshes() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    p.is_dir().then_some(p)
}

/// Closed icosphere (shared vertices, consistent winding), `sub` subdivisions.
pub fn icosphere(sub: u32, radius: f32, center: Vec3) -> Vec<[Vec3; 3]> {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..sub {
        let mut cache = std::collections::HashMap::new();
        let mut mid = |a: usize, b: usize, v: &mut Vec<Vec3>| {
            let key = (a.min(b), a.max(b));
            *cache.entry(key).or_insert_with(|| {
                v.push(((v[a] + v[b]) * 0.5).normalize());
                v.len() - 1
            })
        };
        let mut nf = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let ab = mid(a, b, &mut v);
            let bc = mid(b, c, &mut v);
            let ca = mid(c, a, &mut v);
            nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    f.iter()
        .map(|t| t.map(|i| v[i] * radius + center))
        .collect()
}

/// The bench camera's rays (one per pixel centre of a `w`×`h` view from `eye` towards `target`)
/// as 8-ray packets of 4×2 pixel blocks, row by row: coherent packets, like the renderer's.
pub fn camera_packets(
    eye: Vec3,
    target: Vec3,
    vfov_deg: f64,
    w: u32,
    h: u32,
) -> Vec<feny::accel::RayPacket> {
    use feny::accel::{PACKET_LANES, Ray, RayPacket};
    let cam = feny::throughput::BenchCamera {
        width: w,
        height: h,
        eye: eye.as_dvec3().to_array(),
        target: target.as_dvec3().to_array(),
        up: [0.0, 1.0, 0.0],
        vfov_deg,
    };
    let dirs = cam.directions();
    let org = cam.origin();
    let mut out = Vec::new();
    for by in (0..h as usize).step_by(2) {
        for bx in (0..w as usize).step_by(4) {
            let mut rp = RayPacket::default();
            for l in 0..PACKET_LANES {
                let (x, y) = (bx + l % 4, by + l / 4);
                rp.set(l, &Ray::new(org, dirs[y * w as usize + x]));
            }
            out.push(rp);
        }
    }
    out
}
