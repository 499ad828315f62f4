//! What a sequence render did, as a summary for people and `stats` lines for programs.

use std::time::Duration;

use crate::scene::Settings;

use super::FrameTiming;

/// What a sequence render did.
#[derive(Debug, Clone, Default)]
pub struct SequenceReport {
    /// Frames of this shard in the range.
    pub planned: usize,
    /// Frames skipped because their file existed (`--resume`).
    pub skipped: Vec<u32>,
    /// Stale temporary files removed (`--resume`).
    pub stale_removed: usize,
    /// Loading-once cost: building the mesh BVHs.
    pub mesh_build: Duration,
    /// One entry per rendered frame, in order.
    pub frames: Vec<FrameTiming>,
    /// Wall time of the loop.
    pub elapsed: Duration,
}

impl SequenceReport {
    /// A multi-line human summary: frame rate, and the per-frame split of setup, trace, write.
    pub fn summary(&self, settings: &Settings) -> String {
        let n = self.frames.len();
        let mut out = format!(
            "rendered {n} of {} frames ({} skipped as complete) at {}×{}, {} spp in {:.3} s: {:.2} frames/s",
            self.planned,
            self.skipped.len(),
            settings.width,
            settings.height,
            settings.samples,
            self.elapsed.as_secs_f64(),
            n as f64 / self.elapsed.as_secs_f64().max(1e-9)
        );
        if self.stale_removed > 0 {
            out += &format!("\nremoved {} stale temporary file(s)", self.stale_removed);
        }
        if n == 0 {
            return out;
        }
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let stat = |f: &dyn Fn(&FrameTiming) -> Duration| {
            let mut v: Vec<f64> = self.frames.iter().map(|t| ms(f(t))).collect();
            v.sort_by(f64::total_cmp);
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            format!(
                "mean {mean:8.3}  min {:8.3}  median {:8.3}  max {:8.3}",
                v[0],
                v[v.len() / 2],
                v[v.len() - 1]
            )
        };
        out += &format!("\n  mesh BVHs (once): {:8.3} ms", ms(self.mesh_build));
        out += &format!("\n  per frame, ms    setup   {}", stat(&|t| t.setup()));
        out += &format!("\n                   animate {}", stat(&|t| t.animate));
        out += &format!("\n                   extract {}", stat(&|t| t.extract));
        out += &format!("\n                   trace   {}", stat(&|t| t.render));
        out += &format!(
            "\n                   write   {}  (on a writer thread, overlapping the next trace)",
            stat(&|t| t.write)
        );
        out += &format!("\n                   total   {}", stat(&|t| t.total()));
        out
    }

    /// Machine-readable lines, one per frame, then totals (`stats key=value ...`).
    pub fn stats_lines(&self) -> String {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let mut out = String::new();
        for t in &self.frames {
            out += &format!(
                "stats frame={} animate_ms={:.3} extract_ms={:.3} render_ms={:.3} write_ms={:.3} rays={}\n",
                t.frame,
                ms(t.animate),
                ms(t.extract),
                ms(t.render),
                ms(t.write),
                t.rays
            );
        }
        let sum = |f: &dyn Fn(&FrameTiming) -> Duration| -> f64 {
            self.frames.iter().map(|t| ms(f(t))).sum()
        };
        out += &format!(
            "stats frames={} skipped={} elapsed_ms={:.3} mesh_build_ms={:.3} setup_ms_total={:.3} render_ms_total={:.3} write_ms_total={:.3} fps={:.3}\n",
            self.frames.len(),
            self.skipped.len(),
            ms(self.elapsed),
            ms(self.mesh_build),
            sum(&|t| t.setup()),
            sum(&|t| t.render),
            sum(&|t| t.write),
            self.frames.len() as f64 / self.elapsed.as_secs_f64().max(1e-9)
        );
        out
    }
}
