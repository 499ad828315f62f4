//! The term-slot layout: how a sample's colour is split into terms that add up to the image.
//!
//! Slots are background, emission, global ambient, then for each light its ambient, diffuse
//! and specular. A slot includes whatever reaches the eye through reflections and refractions
//! (ray-tracing mode), so each light's three slots carry its whole contribution, which is what
//! makes exact relighting possible. `shade` fills the slots; `flat` sizes them, `film` stores
//! them, `relight` and `watch` recombine them: all read the layout from here.

/// Slot of rays that hit nothing.
pub const BACKGROUND: usize = 0;
/// Slot of `k_e`.
pub const EMISSION: usize = 1;
/// Slot of `k_a * I_ga`.
pub const GLOBAL_AMBIENT: usize = 2;
/// Slots before the per-light ones.
pub const FIXED_SLOTS: usize = 3;

/// Which of a light's three terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LightTerm {
    /// `k_a * I_la` (attenuated).
    Ambient = 0,
    /// `k_d * I_ld · max(0, n·L)`.
    Diffuse = 1,
    /// `k_s * I_ls · spec`.
    Specular = 2,
}

/// The slot of light `light`'s `term`.
#[inline]
pub const fn light_slot(light: usize, term: LightTerm) -> usize {
    FIXED_SLOTS + 3 * light + term as usize
}

/// The number of slots for `lights` lights.
pub const fn slot_count(lights: usize) -> usize {
    FIXED_SLOTS + 3 * lights
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_slots_follow_the_fixed_ones_and_fill_the_count() {
        assert_eq!(light_slot(0, LightTerm::Ambient), FIXED_SLOTS);
        assert_eq!(light_slot(1, LightTerm::Specular), FIXED_SLOTS + 5);
        assert_eq!(slot_count(2), light_slot(1, LightTerm::Specular) + 1);
        assert_eq!(slot_count(0), 3);
    }
}
