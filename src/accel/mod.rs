//! Stage 3 placeholder: brute-force queries behind the BVH API (replaced by the real BVH).
#![allow(missing_docs)]
use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}
impl Aabb {
    pub fn empty() -> Aabb {
        Aabb {
            min: Vec3::INFINITY,
            max: Vec3::NEG_INFINITY,
        }
    }
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    fn hit(&self, ray: &Ray) -> bool {
        let inv = ray.dir.recip();
        let t0 = (self.min - ray.origin) * inv;
        let t1 = (self.max - ray.origin) * inv;
        let tn = t0.min(t1).max_element().max(ray.t_min);
        let tf = t0.max(t1).min_element().min(ray.t_max);
        tn <= tf
    }
}
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_min: f32,
    pub t_max: f32,
}
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub u: f32,
    pub v: f32,
}
pub const PACKET_LANES: usize = 8;
#[derive(Clone, Copy, Debug, Default)]
pub struct RayPacket {
    pub origin: [[f32; 8]; 3],
    pub dir: [[f32; 8]; 3],
    pub t_min: [f32; 8],
    pub t_max: [f32; 8],
    pub active: u8,
}
impl RayPacket {
    pub fn ray(&self, l: usize) -> Ray {
        Ray {
            origin: Vec3::new(self.origin[0][l], self.origin[1][l], self.origin[2][l]),
            dir: Vec3::new(self.dir[0][l], self.dir[1][l], self.dir[2][l]),
            t_min: self.t_min[l],
            t_max: self.t_max[l],
        }
    }
}
#[derive(Clone, Copy, Debug)]
pub struct HitPacket {
    pub t: [f32; 8],
    pub prim: [u32; 8],
    pub u: [f32; 8],
    pub v: [f32; 8],
}
impl Default for HitPacket {
    fn default() -> Self {
        HitPacket {
            t: [f32::INFINITY; 8],
            prim: [u32::MAX; 8],
            u: [0.0; 8],
            v: [0.0; 8],
        }
    }
}
pub fn intersect_triangle(ray: &Ray, v0: Vec3, v1: Vec3, v2: Vec3) -> Option<(f32, f32, f32)> {
    let e1 = v1 - v0;
    let e2 = v2 - v0;
    let p = ray.dir.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - v0;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > ray.t_min && t < ray.t_max).then_some((t, u, v))
}
pub mod brute {
    use super::*;
    pub fn intersect(tris: &[[Vec3; 3]], ray: &Ray) -> Option<Hit> {
        let mut r = *ray;
        let mut best = None;
        for (i, t) in tris.iter().enumerate() {
            if let Some((t, u, v)) = intersect_triangle(&r, t[0], t[1], t[2]) {
                r.t_max = t;
                best = Some(Hit {
                    t,
                    prim: i as u32,
                    u,
                    v,
                });
            }
        }
        best
    }
    pub fn occluded(tris: &[[Vec3; 3]], ray: &Ray) -> bool {
        intersect(tris, ray).is_some()
    }
}
#[derive(Debug, Clone, Default)]
pub struct BvhStats {
    pub nodes: usize,
}
impl std::fmt::Display for BvhStats {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "nodes={}", self.nodes)
    }
}
pub struct TriangleBvh {
    tris: Vec<[Vec3; 3]>,
}
impl TriangleBvh {
    pub fn build(triangles: &[[Vec3; 3]]) -> TriangleBvh {
        TriangleBvh {
            tris: triangles.to_vec(),
        }
    }
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        brute::intersect(&self.tris, ray)
    }
    pub fn occluded(&self, ray: &Ray) -> bool {
        brute::occluded(&self.tris, ray)
    }
    pub fn intersect_packet(&self, rays: &RayPacket, hits: &mut HitPacket) {
        for l in 0..8 {
            if rays.active & (1 << l) != 0 {
                if let Some(h) = self.intersect(&rays.ray(l)) {
                    hits.t[l] = h.t;
                    hits.prim[l] = h.prim;
                    hits.u[l] = h.u;
                    hits.v[l] = h.v;
                }
            }
        }
    }
    pub fn occluded_packet(&self, rays: &RayPacket) -> u8 {
        let mut m = 0;
        for l in 0..8 {
            if rays.active & (1 << l) != 0 && self.occluded(&rays.ray(l)) {
                m |= 1 << l;
            }
        }
        m
    }
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::empty();
        for t in &self.tris {
            for p in t {
                b.grow(*p);
            }
        }
        b
    }
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }
    pub fn stats(&self) -> BvhStats {
        BvhStats::default()
    }
}
pub struct Bvh {
    boxes: Vec<Aabb>,
}
impl Bvh {
    pub fn build(boxes: &[Aabb]) -> Bvh {
        Bvh {
            boxes: boxes.to_vec(),
        }
    }
    pub fn refit(&mut self, boxes: &[Aabb]) {
        self.boxes = boxes.to_vec();
    }
    pub fn intersect<F: FnMut(u32, &mut Ray) -> bool>(&self, ray: &mut Ray, mut leaf: F) -> bool {
        let mut any = false;
        for (i, b) in self.boxes.iter().enumerate() {
            if b.hit(ray) {
                any |= leaf(i as u32, ray);
            }
        }
        any
    }
    pub fn occluded<F: FnMut(u32, &Ray) -> bool>(&self, ray: &Ray, mut leaf: F) -> bool {
        self.boxes
            .iter()
            .enumerate()
            .any(|(i, b)| b.hit(ray) && leaf(i as u32, ray))
    }
    pub fn intersect_packet<F: FnMut(u32, &mut RayPacket, u8)>(
        &self,
        rays: &mut RayPacket,
        mut leaf: F,
    ) {
        for (i, b) in self.boxes.iter().enumerate() {
            let mut m = 0u8;
            for l in 0..8 {
                if rays.active & (1 << l) != 0 && b.hit(&rays.ray(l)) {
                    m |= 1 << l;
                }
            }
            if m != 0 {
                leaf(i as u32, rays, m);
            }
        }
    }
}
