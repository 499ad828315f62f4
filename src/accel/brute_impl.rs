//! Brute-force references: every triangle (or item) is tested, in index order.

use glam::Vec3;

use super::triangle::{WoopRay, is_valid_triangle, woop1};
use super::{AcceptAll, Hit, HitFilter, Ray};

/// Closest hit over all triangles with `t` in `(t_min, t_max)`, the smallest index
/// among equal `t`; the same arithmetic as the BVHs, so bit-identical results.
pub fn intersect(tris: &[[Vec3; 3]], ray: &Ray) -> Option<Hit> {
    intersect_filtered(tris, ray, AcceptAll)
}

/// [`intersect`] over the hits that `filter` accepts (the filter is asked about every
/// hit in the interval, in index order).
pub fn intersect_filtered<F: HitFilter>(tris: &[[Vec3; 3]], ray: &Ray, filter: F) -> Option<Hit> {
    let wr = WoopRay::new(ray.origin, ray.dir);
    let mut best: Option<Hit> = None;
    for (i, t) in tris.iter().enumerate() {
        if !is_valid_triangle(t[0], t[1], t[2]) {
            continue;
        }
        if let Some((th, u, v)) = woop1(&wr, t[0].to_array(), t[1].to_array(), t[2].to_array()) {
            let t_max = best.map_or(ray.t_max, |b| b.t);
            // ascending index order: a later triangle wins only with a strictly smaller t
            if th > ray.t_min && th < t_max && filter.accepts(i as u32, u, v) {
                best = Some(Hit {
                    t: th,
                    prim: i as u32,
                    u,
                    v,
                });
            }
        }
    }
    best
}

/// True when some triangle is hit with `t` in `(t_min, t_max)`.
pub fn occluded(tris: &[[Vec3; 3]], ray: &Ray) -> bool {
    occluded_filtered(tris, ray, AcceptAll)
}

/// [`occluded`] over the hits that `filter` accepts.
pub fn occluded_filtered<F: HitFilter>(tris: &[[Vec3; 3]], ray: &Ray, filter: F) -> bool {
    let wr = WoopRay::new(ray.origin, ray.dir);
    tris.iter().enumerate().any(|(i, t)| {
        is_valid_triangle(t[0], t[1], t[2])
            && woop1(&wr, t[0].to_array(), t[1].to_array(), t[2].to_array()).is_some_and(
                |(th, u, v)| th > ray.t_min && th < ray.t_max && filter.accepts(i as u32, u, v),
            )
    })
}

/// Brute-force counterpart of [`super::Bvh::intersect`]: calls `leaf(item, ray)` for
/// every item `0..count` in order; returns `true` if any call returned `true`.
pub fn intersect_boxes<F: FnMut(u32, &mut Ray) -> bool>(
    count: usize,
    ray: &mut Ray,
    mut leaf: F,
) -> bool {
    let mut hit = false;
    for i in 0..count {
        hit |= leaf(i as u32, ray);
    }
    hit
}
