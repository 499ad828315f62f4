//! TriangleBvh against brute force: random soups (proptest), packets vs single rays,
//! occlusion vs closest hit, degenerate input.
#![allow(clippy::needless_range_loop)]

#[path = "accel_common/mod.rs"]
mod common;

use feny::accel::{
    HitPacket, PACKET_LANES, Ray, RayPacket, TriangleBvh, brute, intersect_triangle,
};
use glam::Vec3;
use proptest::prelude::*;

fn same(a: Option<feny::accel::Hit>, b: Option<feny::accel::Hit>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => {
            a.t.to_bits() == b.t.to_bits()
                && a.prim == b.prim
                && a.u.to_bits() == b.u.to_bits()
                && a.v.to_bits() == b.v.to_bits()
        }
        _ => false,
    }
}

/// Checks every query of `bvh` against brute force for `rays`, single and in packets
/// with the given active masks.
fn check(tris: &[[Vec3; 3]], rays: &[Ray], masks: &[u8]) -> Result<(), TestCaseError> {
    let bvh = TriangleBvh::build(tris);
    prop_assert_eq!(bvh.triangle_count(), tris.len());
    for r in rays {
        let b = brute::intersect(tris, r);
        let s = bvh.intersect(r);
        prop_assert!(same(s, b), "ray {:?}: bvh {:?} brute {:?}", r, s, b);
        prop_assert_eq!(bvh.occluded(r), b.is_some(), "occluded, ray {:?}", r);
        prop_assert_eq!(brute::occluded(tris, r), b.is_some());
        if let Some(h) = b {
            prop_assert!(h.t > r.t_min && h.t < r.t_max);
        }
    }
    for (ci, chunk) in rays.chunks(PACKET_LANES).enumerate() {
        let mut rp = RayPacket::default();
        for (l, r) in chunk.iter().enumerate() {
            rp.set(l, r);
        }
        rp.active &= masks.get(ci).copied().unwrap_or(0xff);
        let sentinel = HitPacket {
            t: [-7.0; PACKET_LANES],
            prim: [12345; PACKET_LANES],
            u: [-1.0; PACKET_LANES],
            v: [-1.0; PACKET_LANES],
        };
        let mut hp = sentinel;
        bvh.intersect_packet(&rp, &mut hp);
        let occ = bvh.occluded_packet(&rp);
        prop_assert_eq!(occ & !rp.active, 0);
        for l in 0..PACKET_LANES {
            if rp.active & (1 << l) == 0 {
                prop_assert_eq!(hp.t[l].to_bits(), sentinel.t[l].to_bits());
                prop_assert_eq!(hp.prim[l], sentinel.prim[l]);
                continue;
            }
            let s = bvh.intersect(&rp.get(l));
            prop_assert!(
                same(hp.get(l), s),
                "lane {}: packet {:?} single {:?}",
                l,
                hp.get(l),
                s
            );
            if s.is_none() {
                prop_assert_eq!(hp.prim[l], u32::MAX);
                prop_assert_eq!(hp.t[l], f32::INFINITY);
            }
            prop_assert_eq!(occ & (1 << l) != 0, s.is_some());
        }
    }
    Ok(())
}

fn coord() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => -1.0f32..1.0,
        // grid values: shared vertices/edges, axis-aligned faces, exact ties
        2 => (-4i32..=4).prop_map(|i| i as f32 * 0.25),
    ]
}

fn point() -> impl Strategy<Value = Vec3> {
    (coord(), coord(), coord()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn triangle() -> impl Strategy<Value = [Vec3; 3]> {
    prop_oneof![
        6 => (point(), point(), point()).prop_map(|(a, b, c)| [a, b, c]),
        // small triangles
        3 => (point(), point(), point(), 0.001f32..0.3).prop_map(|(a, b, c, s)| [a, a + (b - a) * s, a + (c - a) * s]),
        // tiny triangles
        1 => (point(), point(), point()).prop_map(|(a, b, c)| [a, a + b * 1e-5, a + c * 1e-5]),
        // degenerate: repeated vertex, collinear, NaN, infinite
        1 => (point(), point()).prop_map(|(a, b)| [a, a, b]),
        1 => (point(), point()).prop_map(|(a, b)| [a, b, a + (b - a) * 2.0]),
        1 => (point(), point()).prop_map(|(a, b)| [a, b, Vec3::new(f32::NAN, 0.0, 0.0)]),
        1 => (point(), point()).prop_map(|(a, b)| [a, b, Vec3::new(0.0, f32::INFINITY, 0.0)]),
        // axis-aligned triangle on the grid (flat leaf boxes)
        2 => ((-4i32..=4), point(), point(), 0usize..3).prop_map(|(k, b, c, axis)| {
            let mut t = [Vec3::ZERO, b, c];
            t[0] = b.lerp(c, 0.3) + Vec3::splat(0.2);
            for p in t.iter_mut() {
                p[axis] = k as f32 * 0.25;
            }
            t
        }),
    ]
}

fn direction() -> impl Strategy<Value = Vec3> {
    prop_oneof![
        4 => point().prop_filter("nonzero", |d| d.length() > 1e-3),
        // axis-parallel (exact zeros, incl. -0.0)
        2 => (0usize..3, prop::bool::ANY, prop::bool::ANY).prop_map(|(a, neg, negzero)| {
            let z = if negzero { -0.0 } else { 0.0 };
            let mut d = Vec3::splat(z);
            d[a] = if neg { -1.0 } else { 1.0 };
            d
        }),
        // in a coordinate plane
        1 => (point(), 0usize..3).prop_map(|(mut d, a)| { d[a] = 0.0; if d == Vec3::ZERO { d.x = 1.0 } d }),
    ]
}

fn ray() -> impl Strategy<Value = Ray> {
    (
        point().prop_map(|p| p * 1.5),
        prop_oneof![direction().prop_map(Some), point().prop_map(|_| None)],
        point(),
        prop_oneof![4 => Just(f32::INFINITY), 1 => 0.1f32..3.0],
        prop_oneof![4 => Just(0.0f32), 1 => 0.0f32..0.5],
    )
        .prop_map(|(o, d, target, t_max, t_min)| {
            // either a random direction or aimed at a point (many hits)
            let dir = d.unwrap_or_else(|| {
                let d = target - o;
                if d.length() > 1e-3 { d } else { Vec3::X }
            });
            Ray {
                origin: o,
                dir,
                t_min,
                t_max,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn bvh_matches_brute_force(
        tris in prop::collection::vec(triangle(), 0..120),
        rays in prop::collection::vec(ray(), 1..48),
        masks in prop::collection::vec(any::<u8>(), 6),
    ) {
        check(&tris, &rays, &masks)?;
    }

    #[test]
    fn rays_aimed_at_vertices_and_edges(
        tris in prop::collection::vec(triangle(), 1..80),
        picks in prop::collection::vec((0usize..1000, 0usize..3, 0.0f32..1.0, point()), 1..40),
    ) {
        let rays: Vec<Ray> = picks.iter().map(|&(i, k, s, o)| {
            let t = tris[i % tris.len()];
            let target = if s < 0.3 { t[k] } else { t[k].lerp(t[(k + 1) % 3], s) };
            let o = o * 2.0;
            let d = target - o;
            Ray::new(o, if d.length() > 1e-3 { d } else { Vec3::Y })
        }).collect();
        check(&tris, &rays, &[0xff, 0xf0, 0x0f, 0x33, 0xcc])?;
    }
}

proptest! {
    // proptest's generation of 1000-triangle soups is slow: fewer cases
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    #[test]
    fn large_soup_matches_brute_force(
        tris in prop::collection::vec(triangle(), 500..1500),
        rays in prop::collection::vec(ray(), 1..32),
    ) {
        check(&tris, &rays, &[0xff, 0x5a, 0x81, 0x7f])?;
    }
}

#[test]
fn empty_and_degenerate_meshes() {
    let r = Ray::new(Vec3::new(0.0, 0.0, -5.0), Vec3::Z);
    for tris in [
        vec![],
        vec![[Vec3::ZERO; 3]],
        vec![[Vec3::ZERO, Vec3::X, Vec3::X * 2.0]; 7],
        vec![[Vec3::NAN, Vec3::X, Vec3::Y]; 5],
    ] {
        let bvh = TriangleBvh::build(&tris);
        assert!(bvh.intersect(&r).is_none());
        assert!(!bvh.occluded(&r));
        let mut rp = RayPacket::default();
        rp.set(0, &r);
        rp.set(5, &r);
        let mut hp = HitPacket::default();
        bvh.intersect_packet(&rp, &mut hp);
        assert_eq!(hp.prim, [u32::MAX; 8]);
        assert_eq!(bvh.occluded_packet(&rp), 0);
        assert!(bvh.bounds().is_empty());
    }
}

#[test]
fn identical_triangles_tie_on_smallest_index() {
    // 5000 copies of one triangle plus its mirrored copy: same t everywhere
    let t = [
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let mut tris = vec![[Vec3::ZERO; 3]; 3];
    for i in 0..5000 {
        tris.push(if i % 2 == 0 { t } else { [t[2], t[0], t[1]] });
    }
    let bvh = TriangleBvh::build(&tris);
    let r = Ray::new(Vec3::new(0.1, 0.0, -2.0), Vec3::Z);
    let h = bvh.intersect(&r).expect("hit");
    assert_eq!(h.prim, 3);
    assert!(same(Some(h), brute::intersect(&tris, &r)));
    assert!(bvh.stats().max_depth < 80, "{}", bvh.stats());
}

#[test]
fn barycentrics_and_public_triangle_test() {
    let (v0, v1, v2) = (
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 1.0, 1.0),
    );
    let r = Ray::new(Vec3::new(0.25, 0.5, 0.0), Vec3::Z);
    let (t, u, v) = intersect_triangle(&r, v0, v1, v2).expect("hit");
    assert_eq!(t, 1.0);
    assert!((u - 0.25).abs() < 1e-6 && (v - 0.5).abs() < 1e-6);
    let bvh = TriangleBvh::build(&[[v0, v1, v2]]);
    let h = bvh.intersect(&r).expect("hit");
    assert_eq!((h.t, h.u, h.v, h.prim), (t, u, v, 0));
    let p = (1.0 - u - v) * v0 + u * v1 + v * v2;
    assert!((p - r.origin - r.dir * t).length() < 1e-6);
    // back side, no culling
    let rb = Ray::new(Vec3::new(0.25, 0.5, 2.0), -Vec3::Z);
    assert_eq!(intersect_triangle(&rb, v0, v1, v2).map(|h| h.0), Some(1.0));
    // interval is open
    assert!(intersect_triangle(&Ray { t_max: 1.0, ..r }, v0, v1, v2).is_none());
    assert!(intersect_triangle(&Ray { t_min: 1.0, ..r }, v0, v1, v2).is_none());
    assert!(intersect_triangle(&r, v0, v0, v2).is_none());
}

#[test]
fn camera_packets_match_single_and_brute() {
    use feny::throughput::BenchCamera;
    let mut tris = common::icosphere(2, 1.0, Vec3::ZERO);
    tris.extend(common::icosphere(1, 0.4, Vec3::new(0.9, 0.5, 0.5)));
    let (eye, target) = (Vec3::new(0.3, 0.2, 3.5), Vec3::ZERO);
    let cam = BenchCamera {
        width: 64,
        height: 48,
        eye: eye.as_dvec3().to_array(),
        target: [0.0, 0.0, 0.0],
        up: [0.0, 1.0, 0.0],
        vfov_deg: 40.0,
    };
    let masks: Vec<u8> = (0..64 * 48 / 8)
        .map(|i| if i % 5 == 0 { 0b1011_0110 } else { 0xff })
        .collect();
    // 8 pixels of a row per packet: too spread for the frustum, the lanes are traced one by one
    let rows: Vec<Ray> = cam
        .directions()
        .iter()
        .map(|&d| Ray::new(cam.origin(), d))
        .collect();
    check(&tris, &rows, &masks).expect("camera rays in rows");
    // 4x2 pixel blocks, as the renderer packs them: the frustum and the 8-lane triangle test
    let blocks: Vec<Ray> = common::camera_packets(eye, target, 40.0, 64, 48)
        .iter()
        .flat_map(|rp| (0..PACKET_LANES).map(|l| rp.get(l)))
        .collect();
    check(&tris, &blocks, &masks).expect("camera rays in 4x2 blocks");
}

#[test]
fn visits_count_the_work_of_one_query() {
    use feny::accel::Visits;
    // one triangle: a single-leaf tree wrapped in one node
    let one = [[Vec3::ZERO, Vec3::X, Vec3::Y]];
    let bvh = TriangleBvh::build(&one);
    let hit = Ray::new(Vec3::new(0.2, 0.2, 1.0), Vec3::NEG_Z);
    let miss = Ray::new(Vec3::new(5.0, 5.0, 1.0), Vec3::NEG_Z);
    let leaf = Visits {
        nodes: 1,
        leaves: 1,
        triangles: 4,
    };
    assert_eq!(bvh.visits(&hit, false), leaf);
    assert_eq!(bvh.visits(&hit, true), leaf);
    let none = Visits {
        nodes: 1,
        leaves: 0,
        triangles: 0,
    };
    assert_eq!(bvh.visits(&miss, false), none);
    // a row of 64 triangles along z seen end-on: the closest hit may stop early but visits
    // at least one leaf; the any-hit query never visits more leaves than the closest one here
    let row: Vec<[Vec3; 3]> = (0..64)
        .map(|i| {
            let z = -(i as f32);
            [
                Vec3::new(-1.0, -1.0, z),
                Vec3::new(1.0, -1.0, z),
                Vec3::new(0.0, 1.0, z),
            ]
        })
        .collect();
    let bvh = TriangleBvh::build(&row);
    let ray = Ray::new(Vec3::new(0.0, 0.0, 10.0), Vec3::NEG_Z);
    let (closest, any) = (bvh.visits(&ray, false), bvh.visits(&ray, true));
    assert!(closest.leaves >= 1 && any.leaves >= 1);
    assert!(any.leaves <= closest.leaves, "{any:?} vs {closest:?}");
    assert!(closest.nodes >= bvh.stats().max_depth as u64 - 1);
    // 4 slots per block, one block or more per leaf
    assert_eq!(closest.triangles % 4, 0);
    assert!(closest.triangles >= 4 * closest.leaves, "{closest:?}");
}

#[test]
fn a_bottom_node_of_overlapping_leaves_is_merged_into_one_leaf() {
    // 8 sites far apart, each of 16 triangles: the root takes the 8 sites, and each site
    // splits into 4 leaves of 4 triangles
    let sites = |offset: &dyn Fn(usize) -> Vec3| {
        let mut tris = Vec::new();
        for c in 0..8 {
            let base = Vec3::new((c % 4) as f32 * 100.0, (c / 4) as f32 * 100.0, 0.0);
            for k in 0..16 {
                let o = base + offset(k);
                tris.push([
                    o,
                    o + Vec3::new(0.4, 0.0, 0.0),
                    o + Vec3::new(0.0, 0.4, 0.0),
                ]);
            }
        }
        tris
    };
    // stacked (one footprint, 0.01 apart): every ray into a site enters all 4 leaf boxes,
    // so each site becomes one leaf of 4 blocks instead of a node
    let stacked = sites(&|k| Vec3::new(0.0, 0.0, k as f32 * 0.01));
    let bvh = TriangleBvh::build(&stacked);
    let s = bvh.stats();
    assert_eq!((s.nodes, s.leaves, s.leaf_blocks), (1, 8, 32), "{s:?}");
    // a ray down through a triangle's centre hits its site's top triangle, a ray up through
    // it the bottom one
    for (i, t) in stacked.iter().enumerate() {
        let p = (t[0] + t[1] + t[2]) / 3.0;
        let down = bvh.intersect(&Ray::new(p + Vec3::Z, Vec3::NEG_Z));
        assert_eq!(down.map(|h| h.prim), Some((i | 15) as u32), "triangle {i}");
        let up = bvh.intersect(&Ray::new(p - Vec3::Z, Vec3::Z));
        assert_eq!(up.map(|h| h.prim), Some((i & !15) as u32), "triangle {i}");
    }
    // side by side (0.5 apart along x): a ray enters one leaf box of the four, so the
    // sites stay nodes of 4 leaves
    let row = sites(&|k| Vec3::new(k as f32 * 0.5, 0.0, 0.0));
    let s = TriangleBvh::build(&row).stats();
    assert_eq!((s.nodes, s.leaves, s.leaf_blocks), (9, 32, 32), "{s:?}");
}
