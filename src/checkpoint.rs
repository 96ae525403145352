//! Checkpoints: the complete state of a run at a sample time, so that
//! `granwgpu run --resume DIR` continues it. On the CPU a resumed run is
//! bitwise identical to one done in one go (the RNG is keyed by step, and the
//! observers' sums are restored exactly); on the GPU it is statistically
//! identical (the state is read back in f32, as it is held).
//!
//! The file is `DIR/checkpoint.bin`: a sealed file ([`crate::files`]: header
//! with kind, format version, length and CRC-32, then the bincode body),
//! written atomically. The checkpoint it replaces is kept as
//! `DIR/checkpoint.prev.bin`, so that a damaged latest checkpoint still
//! leaves one to resume from (`--previous`). A checkpoint is read in full and
//! checked before anything is restored: a damaged file, a file of another
//! format, or a state that the engines could not continue from (non-finite
//! velocities, particles outside the box or out of layer order, sizes that do
//! not match the scene) is an error that names the file; nothing in the
//! folder is changed by a failed read.

use crate::files::Seal;
use crate::observe::Observer;
use crate::scene::{Scene, Setup};
use crate::state::TrajectoryState;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The seal of checkpoint files; the format is bumped whenever the layout
/// changes, and other formats are refused.
pub const SEAL: Seal = Seal { kind: "checkpoint", format: 15 };

#[derive(Serialize, Deserialize)]
pub struct Checkpoint {
    pub granwgpu_version: String,
    pub scene: Scene,
    pub setup: Setup,
    pub step: u64,
    pub trajectories: Vec<TrajectoryState>,
    pub observer: Observer,
}

/// The same layout as [`Checkpoint`], borrowed, for writing without copies.
#[derive(Serialize)]
pub struct CheckpointRef<'a> {
    pub granwgpu_version: &'a str,
    pub scene: &'a Scene,
    pub setup: &'a Setup,
    pub step: u64,
    pub trajectories: &'a [TrajectoryState],
    pub observer: &'a Observer,
}

/// Which checkpoint of a folder to read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    Latest,
    /// The one the latest replaced.
    Previous,
}

/// The latest checkpoint of a run folder.
pub fn path(dir: &Path) -> PathBuf {
    dir.join("checkpoint.bin")
}

/// The checkpoint the latest one replaced.
pub fn previous_path(dir: &Path) -> PathBuf {
    dir.join("checkpoint.prev.bin")
}

/// Writes a checkpoint, keeping the one it replaces as the previous one.
pub fn write(dir: &Path, c: &CheckpointRef) -> anyhow::Result<()> {
    let bytes = bincode::serialize(c).context("cannot encode the checkpoint")?;
    let (latest, previous) = (path(dir), previous_path(dir));
    if latest.exists() {
        std::fs::rename(&latest, &previous)
            .with_context(|| format!("cannot keep {} as {}", latest.display(), previous.display()))?;
    }
    SEAL.write(&latest, &bytes)
}

/// Removes the checkpoints of a finished run.
pub fn remove(dir: &Path) -> anyhow::Result<()> {
    for p in [path(dir), previous_path(dir)] {
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("cannot remove {}", p.display()))?;
        }
    }
    Ok(())
}

/// Reads and checks a checkpoint of `dir`.
pub fn read(dir: &Path, which: Which) -> anyhow::Result<Checkpoint> {
    let p = match which {
        Which::Latest => path(dir),
        Which::Previous => previous_path(dir),
    };
    if !p.exists() {
        let hint = match which {
            Which::Latest if previous_path(dir).exists() => format!(
                "; {} exists (the last write was interrupted): resume from it with --previous",
                previous_path(dir).display()
            ),
            Which::Latest => " (is it the --out of an earlier run?)".into(),
            Which::Previous => ": this folder keeps no previous checkpoint; resume with the latest, or rerun".into(),
        };
        anyhow::bail!("no checkpoint to resume: {} does not exist{hint}", p.display());
    }
    let body = SEAL.read(&p)?;
    let c: Checkpoint = bincode::deserialize(&body).with_context(|| {
        format!("{} passed its checksum but does not decode: it was written by another granwgpu build", p.display())
    })?;
    c.validate().map_err(|e| anyhow::anyhow!("{} holds a state that cannot be resumed: {e}", p.display()))?;
    Ok(c)
}

impl Checkpoint {
    /// Every trajectory is present, in order, and is a state the engines can continue.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.setup;
        if self.trajectories.len() != s.execution.trajectories as usize {
            return Err(format!(
                "{} trajectories, the scene has {}",
                self.trajectories.len(),
                s.execution.trajectories
            ));
        }
        if self.step > s.total_steps() {
            return Err(format!("step {} is past the run's {} steps", self.step, s.total_steps()));
        }
        for (k, t) in self.trajectories.iter().enumerate() {
            let want = s.first_trajectory() as usize + k;
            if t.index as usize != want {
                return Err(format!("trajectory {want} is stored as trajectory {}", t.index));
            }
            t.validate(s).map_err(|e| format!("trajectory {want}: {e}"))?;
        }
        Ok(())
    }
}
