//! The output folder of a run: what may start in it, who owns it, and the
//! run's life cycle in it ([`FolderRun`]: new, resumed from the latest or
//! the previous checkpoint, a shard; ended by a report or a shard file, or
//! interrupted with a checkpoint to resume from). The CLI and `reproduce`
//! both run through it.
//!
//! Finished results are never overwritten: a new run refuses a folder that
//! holds a report, a finished shard or an unfinished run's checkpoint (that
//! one is continued with `--resume`). A folder belongs to one process at a
//! time: [`RunFolder`] holds an exclusive advisory lock (flock) on
//! `OUT/.granwgpu.lock` for as long as it lives. The kernel drops the lock
//! when the process ends, however it ends (kill -9 included), so a lock left
//! behind never blocks a resume; the file keeps the owner's pid for the
//! message a second process gets.

use crate::checkpoint::{self, Which};
use crate::report;
use crate::scene::{Scene, Setup, Shard};
use crate::shard::{self, ShardFile};
use crate::simulation::{Backend, Outcome, RunOptions, Simulation, Watch};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The lock file's name inside an output folder.
pub const LOCK_FILE: &str = ".granwgpu.lock";

/// Why a folder cannot be used. The messages say what is wrong in the
/// library's terms; the command line adds which option fixes it
/// ([`FolderError::advice`]).
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    #[error("{} is in use by another granwgpu process (pid {pid})", .path.display())]
    Busy { path: PathBuf, pid: String },
    #[error("{} holds an unfinished run (checkpoint.bin)", .path.display())]
    Unfinished { path: PathBuf },
    #[error("{} already holds a finished shard", .path.display())]
    FinishedShard { path: PathBuf },
    #[error("{} already holds the results of a run", .path.display())]
    FinishedRun { path: PathBuf },
    #[error("cannot use the output folder {}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
}

impl FolderError {
    /// What a user of the command line does about it.
    pub fn advice(&self) -> String {
        match self {
            FolderError::Busy { .. } => "wait for it to end, or choose another --out".into(),
            FolderError::Unfinished { path } => {
                format!("continue it with `granwgpu run --resume {}`, or choose another --out", path.display())
            }
            FolderError::FinishedShard { .. } | FolderError::FinishedRun { .. } => {
                "choose another --out, or remove them".into()
            }
            FolderError::Io { .. } => "choose another --out".into(),
        }
    }
}

/// An output folder this process owns while the value lives.
#[derive(Debug)]
pub struct RunFolder {
    path: PathBuf,
    _lock: File,
}

impl RunFolder {
    /// The folder of a new run: created if missing, locked, then refused if
    /// it holds a run's results, a finished shard or a checkpoint; checked
    /// writable now rather than after hours.
    pub fn new_run(path: &Path) -> Result<RunFolder, FolderError> {
        let io = |source| FolderError::Io { path: path.to_path_buf(), source };
        std::fs::create_dir_all(path).map_err(io)?;
        let folder = RunFolder::lock(path)?;
        if crate::checkpoint::path(path).exists() || crate::checkpoint::previous_path(path).exists() {
            return Err(FolderError::Unfinished { path: path.to_path_buf() });
        }
        if crate::shard::path(path).exists() {
            return Err(FolderError::FinishedShard { path: path.to_path_buf() });
        }
        if path.join("summary.json").exists() {
            return Err(FolderError::FinishedRun { path: path.to_path_buf() });
        }
        let probe = path.join(".granwgpu-write-test");
        std::fs::write(&probe, b"").map_err(io)?;
        let _ = std::fs::remove_file(&probe);
        Ok(folder)
    }

    /// The folder of an interrupted run, locked for `--resume` (the
    /// checkpoint itself is read and checked by `checkpoint::read`).
    pub fn resume(path: &Path) -> Result<RunFolder, FolderError> {
        RunFolder::lock(path)
    }

    /// Takes the folder's lock, or says who holds it.
    pub fn lock(path: &Path) -> Result<RunFolder, FolderError> {
        let io = |source| FolderError::Io { path: path.to_path_buf(), source };
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path.join(LOCK_FILE))
            .map_err(io)?;
        match f.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut pid = String::new();
                let _ = f.read_to_string(&mut pid);
                let pid = if pid.trim().is_empty() { "unknown".to_string() } else { pid.trim().to_string() };
                return Err(FolderError::Busy { path: path.to_path_buf(), pid });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        f.set_len(0).map_err(io)?;
        f.seek(SeekFrom::Start(0)).map_err(io)?;
        write!(f, "{}", std::process::id()).map_err(io)?;
        f.flush().map_err(io)?;
        Ok(RunFolder { path: path.to_path_buf(), _lock: f })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// How a run in a folder starts.
pub enum Start {
    /// A new run of a scene (or of one shard of it) in `out`, by default
    /// `out/NAME` (`out/NAME-shard-K-of-N` for a shard).
    New { scene: Box<Scene>, shard: Option<Shard>, out: Option<PathBuf> },
    /// An interrupted run continued from its folder's latest or previous checkpoint.
    Resume { dir: PathBuf, which: Which },
}

/// How a run in its folder ended.
pub enum Ending {
    /// Finished: the report is written and the checkpoints removed.
    Report(Outcome),
    /// A finished shard: `shard.bin` is written and the checkpoints removed.
    Shard(Box<ShardFile>, Outcome),
    /// Stopped early: a checkpoint is in the folder (and, unless the run is
    /// a shard, the report of what was sampled).
    Interrupted(Outcome),
}

/// What a shard's folder holds when a sweep comes to it.
pub enum ShardStart {
    /// The shard is finished already (with the same settings).
    Finished(Box<ShardFile>),
    /// It is to run: fresh, or resumed from its checkpoint.
    Run(Box<FolderRun>),
}

/// A simulation and the output folder it owns (locked while this lives).
pub struct FolderRun {
    folder: RunFolder,
    scene: Scene,
    sim: Simulation,
    resumed_from: Option<u64>,
}

impl FolderRun {
    /// Starts a new run or resumes one (see [`Start`]).
    pub fn start(start: Start, backend: Backend, adapter: Option<&str>) -> anyhow::Result<FolderRun> {
        match start {
            Start::New { scene, shard, out } => {
                let mut setup = scene.resolve()?;
                let default_out = match shard {
                    Some(k) => {
                        setup = setup.shard(k)?;
                        format!("{}-shard-{}-of-{}", setup.name, k.index, k.count)
                    }
                    None => setup.name.clone(),
                };
                let out = out.unwrap_or_else(|| PathBuf::from("out").join(default_out));
                let folder = RunFolder::new_run(&out)?;
                let sim = Simulation::with_adapter(setup, backend, adapter)?;
                Ok(FolderRun { folder, scene: *scene, sim, resumed_from: None })
            }
            Start::Resume { dir, which } => {
                // A missing folder is the checkpoint reader's error to report.
                if !dir.is_dir() {
                    checkpoint::read(&dir, which)?;
                }
                let folder = RunFolder::resume(&dir)?;
                let c = checkpoint::read(&dir, which)?;
                let (scene, step) = (c.scene.clone(), c.step);
                let sim = Simulation::resume(c, backend, adapter)?;
                Ok(FolderRun { folder, scene, sim, resumed_from: Some(step) })
            }
        }
    }

    /// Shard `setup` of `scene` in its folder `dir` (a sweep's): reused when
    /// it is finished with the same settings, resumed from a checkpoint of
    /// the same run, else started afresh (a checkpoint of other settings is
    /// removed).
    pub fn shard(
        dir: &Path,
        scene: &Scene,
        setup: Setup,
        backend: Backend,
        adapter: Option<&str>,
    ) -> anyhow::Result<ShardStart> {
        std::fs::create_dir_all(dir).map_err(|source| FolderError::Io { path: dir.to_path_buf(), source })?;
        let folder = RunFolder::lock(dir)?;
        if shard::path(dir).exists() {
            let f = ShardFile::read(dir)?;
            if shard::same_run(&f.setup, &setup) {
                return Ok(ShardStart::Finished(Box::new(f)));
            }
        }
        let c = match checkpoint::path(dir).exists() {
            true => Some(checkpoint::read(dir, Which::Latest)?),
            false => None,
        };
        let (sim, resumed_from) = match c {
            Some(c) if shard::same_run(&c.setup, &setup) => {
                let step = c.step;
                (Simulation::resume(c, backend, adapter)?, Some(step))
            }
            _ => {
                checkpoint::remove(dir)?;
                (Simulation::with_adapter(setup, backend, adapter)?, None)
            }
        };
        Ok(ShardStart::Run(Box::new(FolderRun { folder, scene: scene.clone(), sim, resumed_from })))
    }

    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The output folder.
    pub fn out(&self) -> &Path {
        self.folder.path()
    }

    /// The step a resumed run continues from.
    pub fn resumed_from(&self) -> Option<u64> {
        self.resumed_from
    }

    /// One line saying what runs: the scene, steps, trajectories (and which
    /// of the ensemble's for a shard), particles.
    pub fn describe(&self, backend: Backend) -> String {
        let s = self.sim.setup();
        let part = match s.execution.shard {
            Some(k) => {
                let [first, last] = s.trajectory_span();
                format!(" (shard {k}: trajectories {first}-{last} of {})", s.execution.ensemble_trajectories)
            }
            None => String::new(),
        };
        format!(
            "running {} on {}: {} steps ({} to equilibrate) x {} trajectories{part} x {} particles",
            s.name,
            backend,
            s.total_steps(),
            s.schedule.equilibrate_steps,
            s.execution.trajectories,
            s.physics.particles
        )
    }

    /// Runs to the end, checkpointing into the folder, and ends it: a
    /// finished run writes its report (a shard its shard file) and removes
    /// its checkpoints; an interrupted one keeps a checkpoint (and, unless a
    /// shard, writes the report of what was sampled).
    pub fn execute(
        &mut self,
        watch: Option<Arc<dyn Watch>>,
        interrupt: Option<Arc<AtomicBool>>,
        stop_at_step: Option<u64>,
    ) -> anyhow::Result<Ending> {
        let out = self.folder.path().to_path_buf();
        let opts = RunOptions { watch, interrupt, checkpoint: Some((out.clone(), self.scene.clone())), stop_at_step };
        let outcome = self.sim.run(&opts)?;
        let sim = &self.sim;
        if sim.setup().execution.shard.is_some() {
            // A shard writes no report of its own: its records are merged.
            if outcome.interrupted {
                return Ok(Ending::Interrupted(outcome));
            }
            let f = ShardFile::new(&self.scene, sim.setup(), sim.observer(), &outcome, sim.notes());
            f.write(&out)?;
            checkpoint::remove(&out)?;
            return Ok(Ending::Shard(Box::new(f), outcome));
        }
        let grid = sim.observer().grid_rows();
        report::write(&out, &self.scene, sim.setup(), &outcome, &sim.series(), grid.as_ref(), sim.notes())?;
        if outcome.interrupted {
            return Ok(Ending::Interrupted(outcome));
        }
        // Finished: the checkpoints are no longer needed.
        checkpoint::remove(&out)?;
        Ok(Ending::Report(outcome))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_owner_is_refused_until_the_first_lets_go() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let first = RunFolder::new_run(&out).unwrap();
        let e = RunFolder::new_run(&out).unwrap_err().to_string();
        assert!(e.contains("in use by another granwgpu process") && e.contains(&std::process::id().to_string()), "{e}");
        assert!(matches!(RunFolder::resume(&out), Err(FolderError::Busy { .. })));
        drop(first);
        let _again = RunFolder::new_run(&out).unwrap();
    }

    #[test]
    fn finished_results_are_not_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("summary.json"), "{}").unwrap();
        assert!(matches!(RunFolder::new_run(dir.path()), Err(FolderError::FinishedRun { .. })));
    }
}
