//! Reproducible random test values (xorshift64*), shared by the packet and SIMD tests.

#![allow(dead_code, reason = "each test file uses a different part")]

use glam::Vec3;

/// xorshift64*: reproducible test values.
pub struct Rng(pub u64);

impl Rng {
    /// A value in [0, 1).
    pub fn next(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32 / (1u64 << 24) as f32
    }

    /// A value in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }

    /// A vector in the cube [-r, r)³.
    pub fn vec(&mut self, r: f32) -> Vec3 {
        Vec3::new(self.range(-r, r), self.range(-r, r), self.range(-r, r))
    }

    /// A colour in [0, 1)³.
    pub fn color(&mut self) -> Vec3 {
        Vec3::new(self.next(), self.next(), self.next())
    }

    /// An integer in 0..n.
    pub fn pick(&mut self, n: u32) -> u32 {
        ((self.next() * n as f32) as u32).min(n - 1)
    }

    /// A point in the unit cube [0, 1)³.
    pub fn point(&mut self) -> Vec3 {
        Vec3::new(self.next(), self.next(), self.next())
    }

    /// A unit vector, uniform over directions (rejection sampling in the unit ball).
    pub fn unit(&mut self) -> Vec3 {
        loop {
            let v = self.point() * 2.0 - 1.0;
            let l = v.length();
            if l > 0.1 && l <= 1.0 {
                return v / l;
            }
        }
    }
}
