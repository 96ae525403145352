//! Checkpoints: the complete state of a run at a sample time, so that
//! `granwgpu run --resume DIR` continues it. On the CPU a resumed run is
//! bitwise identical to one done in one go (the RNG is keyed by step, and the
//! observers' sums are restored exactly); on the GPU it is statistically
//! identical (the state is read back in f32, as it is held).
//!
//! The file is `DIR/checkpoint.bin` (bincode), written to a temporary name
//! and renamed, so a crash while writing leaves the previous checkpoint.

use crate::cpu::Trajectory;
use crate::observe::Observer;
use crate::report::write_atomic;
use crate::scene::{Scene, Setup};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Bumped whenever the layout changes; older files are refused.
pub const FORMAT: u32 = 1;

#[derive(Serialize, Deserialize)]
pub struct Checkpoint {
    pub format: u32,
    pub granwgpu_version: String,
    pub scene: Scene,
    pub setup: Setup,
    pub step: u64,
    pub trajectories: Vec<Trajectory>,
    pub observer: Observer,
}

pub fn path(dir: &Path) -> PathBuf {
    dir.join("checkpoint.bin")
}

/// The same layout as [`Checkpoint`], borrowed, for writing without copies.
#[derive(Serialize)]
pub struct CheckpointRef<'a> {
    pub format: u32,
    pub granwgpu_version: &'a str,
    pub scene: &'a Scene,
    pub setup: &'a Setup,
    pub step: u64,
    pub trajectories: &'a [Trajectory],
    pub observer: &'a Observer,
}

pub fn write(dir: &Path, c: &CheckpointRef) -> anyhow::Result<()> {
    let bytes = bincode::serialize(c).context("cannot encode the checkpoint")?;
    write_atomic(&path(dir), &bytes)
}

pub fn read(dir: &Path) -> anyhow::Result<Checkpoint> {
    let p = path(dir);
    let bytes = std::fs::read(&p).with_context(|| {
        format!(
            "cannot read {}: no checkpoint to resume in {} (is it the --out of an earlier run?)",
            p.display(),
            dir.display()
        )
    })?;
    let c: Checkpoint = bincode::deserialize(&bytes)
        .with_context(|| format!("{} is not a granwgpu checkpoint of this version (or is damaged)", p.display()))?;
    if c.format != FORMAT {
        anyhow::bail!("{} has checkpoint format {}, this build reads {FORMAT}", p.display(), c.format);
    }
    Ok(c)
}
