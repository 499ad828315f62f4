//! Frame sequences: which frames to render (range, shard, resume), where each goes (output
//! patterns such as `out/frame_####.png`), and the per-frame loop.
//!
//! The scene is parsed and its meshes' BVHs are built once; then, per frame, the animation
//! system writes the frame's values into the world, `FlatScene::extract` flattens it (objects,
//! top-level BVH, lights, camera), the frame is rendered and written atomically. Every frame is
//! a pure function of the scene and its index, so any subset of frames, in any order, on any
//! number of machines, gives the same files as one run of them all.
//!
//! One file per concern: [`shard`] (which frames a process renders), [`pattern`] (where each
//! goes), [`cleanup`] (temporary files of interrupted runs), [`sequence`] (the frame loop),
//! [`report`] (its summary and stats lines), [`preview`] (the animated PNG).

pub mod cleanup;
pub mod pattern;
pub mod preview;
pub mod report;
pub mod sequence;
pub mod shard;

pub use cleanup::remove_stale_temporaries;
pub use pattern::{compact_list, frame_path, is_pattern, missing_frames};
pub use preview::write_preview;
pub use report::SequenceReport;
pub use sequence::{FrameTiming, SequenceOptions, default_range, render_sequence};
pub use shard::{Shard, shard_frames};
