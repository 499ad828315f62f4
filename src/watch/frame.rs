//! One preview pass: the renderer's term buffers, packed for the page.
//!
//! [`render_pass`] is the only place the watch loop calls the renderer, so a change of the
//! renderer's API is a change here alone.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use glam::Vec3;

use crate::film::{self, Film, FilmSpec};
use crate::flat::{self, FlatScene};
use crate::render::{RenderOptions, RenderStats, Renderer};
use crate::scene::{Encoding, Mode, Scene, Settings};
use crate::slots;

/// Which pass of the progressive loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    /// A quarter of the resolution (each side), one sample per pixel.
    Coarse,
    /// The scene's own resolution and samples.
    Full,
}

impl Pass {
    /// The name the page shows.
    pub fn name(self) -> &'static str {
        match self {
            Pass::Coarse => "coarse",
            Pass::Full => "full",
        }
    }

    /// The settings this pass renders with.
    pub fn settings(self, scene: &Settings) -> Settings {
        match self {
            Pass::Full => *scene,
            Pass::Coarse => Settings {
                width: scene.width.div_ceil(4),
                height: scene.height.div_ceil(4),
                samples: 1,
                ..*scene
            },
        }
    }
}

/// The three colours of a light as the scene gives them (intensity applied), for the page's
/// "paste back into the scene" values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightInfo {
    /// `I_la`.
    pub ambient: Vec3,
    /// `I_ld`.
    pub diffuse: Vec3,
    /// `I_ls`.
    pub specular: Vec3,
    /// `PointLight`, `DirectionalLight` or `SpotLight`.
    pub kind: &'static str,
}

/// A rendered pass, ready to be served.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Which pass.
    pub pass: Pass,
    /// Rendered width in pixels.
    pub width: u32,
    /// Rendered height in pixels.
    pub height: u32,
    /// The scene's full width (the page shows every pass at this size).
    pub full_width: u32,
    /// The scene's full height.
    pub full_height: u32,
    /// Samples per pixel of this pass.
    pub samples: u32,
    /// Cast or trace.
    pub mode: Mode,
    /// The scene's 8-bit encoding.
    pub encoding: Encoding,
    /// Light names, by light slot.
    pub light_names: Vec<String>,
    /// Light colours, by light slot.
    pub lights: Vec<LightInfo>,
    /// Every term slot, then reflected, then refracted: `pixels · 3` little-endian f32 each,
    /// RGB interleaved, rows top to bottom.
    pub buffers: Arc<Vec<u8>>,
    /// What the render did.
    pub stats: RenderStats,
}

impl Frame {
    /// Number of term slots (the buffers hold two more: reflected, refracted).
    pub fn slots(&self) -> usize {
        slots::slot_count(self.light_names.len())
    }
}

/// Renders one pass of `scene` (already animated to its still time): the single call into the
/// renderer. Returns `None` if `cancel` is set before the pass finishes (the renderer then
/// skips the tiles it has not started).
pub fn render_pass(
    scene: &Scene,
    pass: Pass,
    threads: usize,
    cancel: &Arc<AtomicBool>,
) -> Option<Frame> {
    if cancel.load(Ordering::SeqCst) {
        return None;
    }
    // Flatten the scene at the pass's resolution and samples
    let settings = pass.settings(&scene.settings);
    let meshes = flat::build_meshes(scene);
    let flat = FlatScene::extract(scene, &meshes, settings);

    // Render every term slot, stopping early if a newer save cancels the pass
    let options = RenderOptions {
        threads,
        packets: true,
    };
    // Every term slot and the path split; the page has no use for the AOVs.
    let spec = FilmSpec {
        aovs: false,
        ..FilmSpec::all_terms()
    };
    let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
    let stats = Renderer::new(options)
        .with_cancel(cancel.clone())
        .render_into(&flat, &spec, &mut film, None);
    if cancel.load(Ordering::SeqCst) {
        return None;
    }

    // Pack the buffers and the lights' colours for the page
    let lights = light_infos(&flat);
    Some(pack(pass, &scene.settings, settings, lights, &film, stats))
}

/// Every light's colours by slot.
fn light_infos(flat: &FlatScene) -> Vec<LightInfo> {
    let l = &flat.lights;
    let mut out = vec![
        LightInfo {
            ambient: Vec3::ZERO,
            diffuse: Vec3::ZERO,
            specular: Vec3::ZERO,
            kind: "PointLight",
        };
        l.len()
    ];
    let mut put = |slot: u32, c: crate::scene::LightColors, kind| {
        if let Some(o) = out.get_mut(slot as usize) {
            *o = LightInfo {
                ambient: c.ambient,
                diffuse: c.diffuse,
                specular: c.specular,
                kind,
            };
        }
    };
    l.point
        .iter()
        .for_each(|p| put(p.slot, p.colors, "PointLight"));
    l.directional
        .iter()
        .for_each(|d| put(d.slot, d.colors, "DirectionalLight"));
    l.spot
        .iter()
        .for_each(|s| put(s.slot, s.colors, "SpotLight"));
    out
}

fn pack(
    pass: Pass,
    full: &Settings,
    settings: Settings,
    lights: Vec<LightInfo>,
    film: &Film,
    stats: RenderStats,
) -> Frame {
    // Lay out every term slot, then the reflected and refracted split, as little-endian f32
    let pixels = film.pixels();
    let slots = film.slots();
    let mut bytes = Vec::with_capacity((slots + 2) * pixels * 12);
    let mut push = |buffer: &[Vec3]| {
        for v in buffer {
            for c in v.to_array() {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
    };
    for s in 0..slots {
        push(film.slot(s));
    }
    push(&film.reflected);
    push(&film.refracted);
    Frame {
        pass,
        width: film.width,
        height: film.height,
        full_width: full.width,
        full_height: full.height,
        samples: settings.samples,
        mode: settings.mode,
        encoding: settings.encoding,
        light_names: film.light_names.clone(),
        lights,
        buffers: Arc::new(bytes),
        stats,
    }
}

/// For `k` in `1..=255`, the smallest non-negative f32 that [`film::encode_channel`] maps to
/// `k` or more (index 0 holds 0). The page encodes with this table, so its bytes are those
/// of `feny render` and `feny relight` exactly, whatever its browser's `pow`.
pub fn encoding_thresholds(encoding: Encoding) -> Vec<f32> {
    let one = 1.0f32.to_bits();
    let mut out = vec![0.0f32; 256];
    for (k, slot) in out.iter_mut().enumerate().skip(1) {
        // Non-negative floats are ordered like their bit patterns: binary search the bits.
        let (mut lo, mut hi) = (0u32, one);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if usize::from(film::encode_channel(f32::from_bits(mid), encoding)) >= k {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        *slot = f32::from_bits(lo);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"(
        entities: [
            [Camera(eye: (0, 0, 4), target: (0, 0, 0), fov: 40)],
            [Sphere(radius: 1), Material(diffuse: (0.9, 0.2, 0.1))],
            [PointLight(position: (2, 3, 4))],
        ],
        settings: (width: 40, height: 30),
    )"#;

    #[test]
    fn thresholds_reproduce_encode_channel() {
        for encoding in [Encoding::Direct, Encoding::Srgb] {
            let t = encoding_thresholds(encoding);
            let by_table = |c: f32| t.iter().skip(1).filter(|&&x| c >= x).count() as u8;
            for i in 0..=20_000u32 {
                let c = i as f32 / 20_000.0;
                assert_eq!(by_table(c), film::encode_channel(c, encoding), "{c}");
            }
            assert!(t[1] > 0.0);
            assert_eq!(film::encode_channel(t[255], encoding), 255);
            let below = f32::from_bits(t[128].to_bits() - 1);
            assert_eq!(film::encode_channel(below, encoding), 127);
        }
    }

    #[test]
    fn a_pass_holds_the_renderers_buffers_unless_cancelled() {
        let scene = crate::scene::load_str("t.ron".as_ref(), SMALL.to_string()).expect("scene");
        let cancelled = Arc::new(AtomicBool::new(true));
        assert!(render_pass(&scene, Pass::Full, 2, &cancelled).is_none());
        let go = Arc::new(AtomicBool::new(false));
        let frame = render_pass(&scene, Pass::Full, 2, &go).expect("frame");
        let meshes = flat::build_meshes(&scene);
        let flat = FlatScene::extract(&scene, &meshes, scene.settings);
        let (film, _) = crate::render::render(&flat, &RenderOptions::default(), None);
        let mut expected = Vec::new();
        let buffers = (0..film.slots()).flat_map(|s| film.slot(s));
        for v in buffers.chain(&film.reflected).chain(&film.refracted) {
            v.to_array()
                .iter()
                .for_each(|c| expected.extend(c.to_le_bytes()));
        }
        assert_eq!(frame.buffers[..], expected[..]);
        assert_eq!(frame.slots(), 6);
        assert_eq!(frame.lights[0].diffuse, Vec3::ONE);
    }

    #[test]
    fn a_cancelled_renderer_starts_no_tile() {
        let scene = crate::scene::load_str("t.ron".as_ref(), SMALL.to_string()).expect("scene");
        let meshes = flat::build_meshes(&scene);
        let flat = FlatScene::extract(&scene, &meshes, scene.settings);
        let spec = FilmSpec::all_terms();
        let mut film = Film::with_spec(0, 0, Vec::new(), &spec);
        let stats = Renderer::new(RenderOptions::default())
            .with_cancel(Arc::new(AtomicBool::new(true)))
            .render_into(&flat, &spec, &mut film, None);
        assert_eq!(stats.rays.primary, 0);
        assert!(film.terms.iter().all(|v| *v == Vec3::ZERO));
    }

    #[test]
    fn coarse_pass_is_a_quarter_at_one_sample() {
        let s = Settings {
            width: 801,
            height: 500,
            samples: 4,
            ..Settings::default()
        };
        let c = Pass::Coarse.settings(&s);
        assert_eq!((c.width, c.height, c.samples), (201, 125, 1));
        assert_eq!(Pass::Full.settings(&s), s);
    }
}
