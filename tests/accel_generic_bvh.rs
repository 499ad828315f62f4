//! The generic box BVH against brute force over spheres, packets, occlusion, refit.
#![allow(clippy::needless_range_loop)]

use feny::accel::{Aabb, Bvh, PACKET_LANES, Ray, RayPacket, brute};
use glam::Vec3;
use proptest::prelude::*;

#[derive(Clone, Copy, Debug)]
struct Sphere {
    c: Vec3,
    r: f32,
}

impl Sphere {
    fn aabb(&self) -> Aabb {
        if self.r <= 0.0 {
            Aabb::empty()
        } else {
            Aabb::new(self.c - Vec3::splat(self.r), self.c + Vec3::splat(self.r))
        }
    }
    fn hit(&self, ray: &Ray) -> Option<f32> {
        let oc = ray.origin - self.c;
        let a = ray.dir.dot(ray.dir);
        let b = oc.dot(ray.dir);
        let c = oc.dot(oc) - self.r * self.r;
        let disc = b * b - a * c;
        if disc < 0.0 {
            return None;
        }
        let s = disc.sqrt();
        [(-b - s) / a, (-b + s) / a]
            .into_iter()
            .find(|&t| t > ray.t_min && t < ray.t_max)
    }
}

/// Leaf closure: closest sphere, ties to the smaller index.
fn closest(spheres: &[Sphere], hit: &mut Option<(f32, u32)>) -> impl FnMut(u32, &mut Ray) -> bool {
    move |i, ray| {
        let s = &spheres[i as usize];
        if s.r <= 0.0 {
            return false;
        }
        match s.hit(&Ray {
            t_max: f32::INFINITY,
            ..*ray
        }) {
            Some(t) if t < ray.t_max || (t == ray.t_max && hit.is_some_and(|h| i < h.1)) => {
                ray.t_max = t;
                *hit = Some((t, i));
                true
            }
            _ => false,
        }
    }
}

fn brute_closest(spheres: &[Sphere], ray: &Ray) -> Option<(f32, u32)> {
    let mut r = *ray;
    let mut hit = None;
    brute::intersect_boxes(spheres.len(), &mut r, closest(spheres, &mut hit));
    hit
}

fn bvh_closest(bvh: &Bvh, spheres: &[Sphere], ray: &Ray) -> Option<(f32, u32)> {
    let mut r = *ray;
    let mut hit = None;
    let any = bvh.intersect(&mut r, closest(spheres, &mut hit));
    assert_eq!(any, hit.is_some());
    hit
}

fn check(spheres: &[Sphere], rays: &[Ray]) -> Result<(), TestCaseError> {
    let boxes: Vec<Aabb> = spheres.iter().map(Sphere::aabb).collect();
    let bvh = Bvh::build(&boxes);
    prop_assert_eq!(bvh.len(), spheres.len());
    for r in rays {
        let b = brute_closest(spheres, r);
        prop_assert_eq!(bvh_closest(&bvh, spheres, r), b);
        let occ = bvh.occluded(r, |i, ray| {
            let s = &spheres[i as usize];
            s.r > 0.0 && s.hit(ray).is_some()
        });
        prop_assert_eq!(occ, b.is_some());
    }
    for chunk in rays.chunks(PACKET_LANES) {
        let mut rp = RayPacket::default();
        for (l, r) in chunk.iter().enumerate() {
            rp.set(l, r);
        }
        let mut ids = [u32::MAX; PACKET_LANES];
        let start = rp;
        bvh.intersect_packet(&mut rp, |i, rays, lanes| {
            let s = &spheres[i as usize];
            if s.r <= 0.0 {
                return;
            }
            for l in 0..PACKET_LANES {
                if lanes & (1 << l) == 0 {
                    continue;
                }
                let mut r = rays.get(l);
                r.t_max = f32::INFINITY;
                if let Some(t) = s.hit(&r)
                    && (t < rays.t_max[l]
                        || (t == rays.t_max[l] && ids[l] != u32::MAX && i < ids[l]))
                {
                    rays.t_max[l] = t;
                    ids[l] = i;
                }
            }
        });
        for (l, r) in chunk.iter().enumerate() {
            let b = brute_closest(spheres, r);
            let got = (ids[l] != u32::MAX).then(|| (rp.t_max[l], ids[l]));
            prop_assert_eq!(got, b, "lane {}", l);
            prop_assert_eq!(start.t_min[l], rp.t_min[l]);
        }
    }
    Ok(())
}

fn sphere() -> impl Strategy<Value = Sphere> {
    (
        -2.0f32..2.0,
        -2.0f32..2.0,
        -2.0f32..2.0,
        prop_oneof![8 => 0.01f32..0.5, 1 => Just(-1.0f32)],
    )
        .prop_map(|(x, y, z, r)| Sphere {
            c: Vec3::new(x, y, z),
            r,
        })
}

fn ray() -> impl Strategy<Value = Ray> {
    (
        (-3.0f32..3.0, -3.0f32..3.0, -3.0f32..3.0),
        (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0),
        prop::bool::ANY,
    )
        .prop_map(|(o, d, axis)| {
            let o = Vec3::from(o);
            let mut d = Vec3::from(d);
            if axis {
                d = Vec3::new(0.0, 0.0, if d.z < 0.0 { -1.0 } else { 1.0 });
            }
            if d.length() < 1e-3 {
                d = Vec3::X;
            }
            // aim roughly at the centre half of the time
            Ray::new(o, d)
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 100, ..ProptestConfig::default() })]
    #[test]
    fn bvh_over_spheres_matches_brute_force(
        spheres in prop::collection::vec(sphere(), 0..300),
        rays in prop::collection::vec(ray(), 1..40),
    ) {
        check(&spheres, &rays)?;
    }

    #[test]
    fn refit_then_trace_equals_rebuild(
        spheres in prop::collection::vec(sphere(), 1..200),
        moves in prop::collection::vec((-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0), 200),
        rays in prop::collection::vec(ray(), 1..40),
    ) {
        let boxes: Vec<Aabb> = spheres.iter().map(Sphere::aabb).collect();
        let mut bvh = Bvh::build(&boxes);
        let moved: Vec<Sphere> = spheres.iter().zip(&moves).map(|(s, m)| Sphere { c: s.c + Vec3::from(*m), r: s.r }).collect();
        let mboxes: Vec<Aabb> = moved.iter().map(Sphere::aabb).collect();
        bvh.refit(&mboxes);
        let rebuilt = Bvh::build(&mboxes);
        let mut union = Aabb::empty();
        for b in &mboxes { union = union.union(b); }
        prop_assert_eq!(bvh.bounds(), union);
        for r in &rays {
            let a = bvh_closest(&bvh, &moved, r);
            prop_assert_eq!(a, bvh_closest(&rebuilt, &moved, r));
            prop_assert_eq!(a, brute_closest(&moved, r));
        }
    }
}

#[test]
fn empty_bvh() {
    let bvh = Bvh::build(&[]);
    let mut r = Ray::new(Vec3::ZERO, Vec3::X);
    assert!(!bvh.intersect(&mut r, |_, _| true));
    assert!(!bvh.occluded(&r, |_, _| true));
    let bvh = Bvh::build(&[Aabb::empty(), Aabb::empty()]);
    assert!(!bvh.intersect(&mut r, |_, _| true));
    assert!(bvh.bounds().is_empty());
}
