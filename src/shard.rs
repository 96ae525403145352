//! Shards of one run, and their exact merge.
//!
//! The trajectories of an ensemble are independent, and trajectory i draws
//! its random numbers from Philox keys that hold i (docs/method.md §3), so it
//! is the same trajectory whichever run advances it. `granwgpu run SCENE
//! --shard K/N` advances trajectories ⌊KM/N⌋ … ⌊(K+1)M/N⌋ − 1 of the scene's M
//! ([`crate::scene::Shard`]) and writes a *shard folder*:
//!
//! - `shard.bin`, sealed ([`crate::files`]: kind, format, length, CRC-32):
//!   the scene, the shard's setup, the build, the engine, the stage times and
//!   the observer's per-trajectory records ([`crate::observe::TrajectoryRecord`]:
//!   each trajectory's sums over its blocks, its time-series points and its
//!   counters: sums, not means);
//! - `shard.json`: the same identity for people (no results).
//!
//! A shard that is interrupted leaves a checkpoint like any run and is
//! continued with `granwgpu run --resume DIR`.
//!
//! `granwgpu merge OUT SHARD_DIR...` ([`merge`]) reads every shard, checks
//! that they belong to one run (same scene, seed and build; same engine and
//! precision unless `--allow-mixed`), that they cover every trajectory once,
//! and puts their records side by side in ensemble order. Every result and
//! the time series are computed from the records in that order, so the merge
//! is *bitwise* the run done in one go, on the same engine. It writes the
//! same `summary.json`, CSVs and report as an unsharded run, with the shards'
//! origins in the summary.
//!
//! Cost: reading is linear in the shard files, whose size is
//! O(M × samples) (one [`crate::observe::Point`] per trajectory and sample,
//! plus one block per trajectory); the merge holds them all once and computes
//! the results in O(M × samples) time; the number of shards adds only a file
//! open and a header check each.

use crate::files::{Seal, write_atomic};
use crate::observe::{Observer, SeriesRow};
use crate::plan::Stage;
use crate::scene::{Precision, Scene, Setup, Shard};
pub use crate::simulation::ShardOrigin;
use crate::simulation::{Outcome, StageCost};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The seal of `shard.bin`.
pub const SEAL: Seal = Seal { kind: "shard", format: 12 };

/// The shard file of a shard folder.
pub fn path(dir: &Path) -> PathBuf {
    dir.join("shard.bin")
}

/// A finished shard: what `shard.bin` holds.
#[derive(Clone, Serialize, Deserialize)]
pub struct ShardFile {
    /// The crate version that ran it: shards are merged only with shards of
    /// the same version.
    pub granwgpu_version: String,
    pub scene: Scene,
    /// The shard's setup ([`Setup::shard`]).
    pub setup: Setup,
    /// The engine that ran it ("cpu", "cpu (f32)" or the GPU adapter).
    pub engine: String,
    pub threads: usize,
    /// Seconds per stage.
    pub stages: Vec<(String, f64)>,
    pub steps: u64,
    pub wall_seconds: f64,
    pub checkpoints_written: u64,
    pub notes: Vec<String>,
    /// The per-trajectory records of its trajectories.
    pub observer: Observer,
}

/// The shard's identity, for people (`shard.json`).
#[derive(Serialize)]
struct Identity<'a> {
    granwgpu_version: &'a str,
    scene: &'a str,
    seed: u64,
    ensemble_trajectories: u32,
    steps: u64,
    #[serde(flatten)]
    origin: ShardOrigin,
}

/// The first fields of a [`ShardFile`], in its order: bincode reads them
/// from the front of the body without the rest ([`ShardFile::read_head`]).
#[derive(Deserialize)]
pub struct ShardHead {
    pub granwgpu_version: String,
    pub scene: Scene,
    pub setup: Setup,
}

impl ShardFile {
    /// The shard of a finished (not interrupted) run of a sharded setup.
    pub fn new(scene: &Scene, setup: &Setup, observer: &Observer, o: &Outcome, notes: &[String]) -> Self {
        ShardFile {
            granwgpu_version: env!("CARGO_PKG_VERSION").into(),
            scene: scene.clone(),
            setup: setup.clone(),
            engine: o.backend.clone(),
            threads: o.threads,
            stages: o.stages.iter().map(|s| (s.stage.to_string(), s.seconds)).collect(),
            steps: o.steps_done,
            wall_seconds: o.wall_seconds,
            checkpoints_written: o.checkpoints_written,
            notes: notes.to_vec(),
            observer: observer.clone(),
        }
    }

    pub fn shard(&self) -> Shard {
        self.setup.execution.shard.expect("a shard file holds a shard's setup")
    }

    fn origin(&self, folder: &Path) -> ShardOrigin {
        let s = &self.setup;
        ShardOrigin {
            shard: self.shard().to_string(),
            trajectories: s.trajectory_span(),
            engine: self.engine.clone(),
            precision: s.dynamics.precision,
            folder: folder.to_path_buf(),
            wall_seconds: self.wall_seconds,
        }
    }

    /// Writes `shard.bin` and `shard.json` into `dir`.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let s = &self.setup;
        let id = Identity {
            granwgpu_version: &self.granwgpu_version,
            scene: &s.name,
            seed: s.execution.seed,
            ensemble_trajectories: s.execution.ensemble_trajectories,
            steps: self.steps,
            origin: self.origin(dir),
        };
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create the shard folder {}", dir.display()))?;
        let body = bincode::serialize(self).context("cannot encode the shard")?;
        SEAL.write(&path(dir), &body)?;
        write_atomic(&dir.join("shard.json"), serde_json::to_string_pretty(&id)?.as_bytes())
    }

    /// The version, scene and setup of the shard in `dir`, read from the
    /// front of `shard.bin` without reading (or checking) the rest: enough to
    /// tell whether a finished shard is there, not that it is intact
    /// ([`ShardFile::read`] checks that, as `merge` does).
    pub fn read_head(dir: &Path) -> anyhow::Result<ShardHead> {
        let p = path(dir);
        let mut r = SEAL.open_body(&p)?;
        bincode::deserialize_from(&mut r).with_context(|| {
            format!("{} does not decode: it was written by another granwgpu build, or is damaged", p.display())
        })
    }

    /// Reads and checks the shard of folder `dir`.
    pub fn read(dir: &Path) -> anyhow::Result<ShardFile> {
        let p = path(dir);
        if !p.exists() {
            if crate::checkpoint::path(dir).exists() {
                anyhow::bail!(
                    "{} is an unfinished shard (it holds a checkpoint, no shard.bin): finish it with `granwgpu run --resume {}`",
                    dir.display(),
                    dir.display()
                );
            }
            anyhow::bail!(
                "{} holds no shard (no shard.bin): give the --out folders of `granwgpu run SCENE --shard K/N` runs",
                dir.display()
            );
        }
        let body = SEAL.read(&p)?;
        let f: ShardFile = bincode::deserialize(&body).with_context(|| {
            format!("{} passed its checksum but does not decode: it was written by another granwgpu build", p.display())
        })?;
        let s = &f.setup;
        let Some(shard) = s.execution.shard else {
            anyhow::bail!("{} holds a run that is not a shard", p.display());
        };
        if f.steps != s.total_steps() {
            anyhow::bail!("{} is damaged: it stopped at step {} of {}", p.display(), f.steps, s.total_steps());
        }
        if shard.range(s.execution.ensemble_trajectories) != (s.first_trajectory(), s.execution.trajectories)
            || f.observer.records().len() != s.execution.trajectories as usize
            || (f.observer.records().iter().enumerate()).any(|(k, r)| r.index != s.first_trajectory() + k as u32)
        {
            anyhow::bail!(
                "{} is damaged: its trajectories are not those of shard {shard} of {}",
                p.display(),
                s.execution.ensemble_trajectories
            );
        }
        Ok(f)
    }
}

/// A merged run: what the report of an unsharded run is written from.
pub struct Merged {
    pub scene: Scene,
    pub setup: Setup,
    pub outcome: Outcome,
    pub series: Vec<SeriesRow>,
    /// A box's grid time series.
    pub grid: Option<crate::observe::GridSeries>,
    pub notes: Vec<String>,
}

/// The fields of a setup that must agree between the shards of one run:
/// everything but the shard itself, the threads, checkpointing, the
/// precision (checked with the engine) and the name.
fn comparable(s: &Setup) -> serde_json::Map<String, serde_json::Value> {
    let mut e = s.ensemble();
    (e.execution.threads, e.execution.checkpoint_seconds, e.dynamics.precision) = (0, 0.0, Precision::F64);
    let mut m = serde_json::Map::new();
    flatten("", serde_json::to_value(&e).unwrap_or_default(), &mut m);
    m.remove("name");
    m
}

/// The leaves of a JSON value under dotted keys (`execution.seed`), so that a
/// difference names the field.
fn flatten(prefix: &str, v: serde_json::Value, out: &mut serde_json::Map<String, serde_json::Value>) {
    match v {
        serde_json::Value::Object(m) if !m.is_empty() => {
            for (k, v) in m {
                let key = if prefix.is_empty() { k } else { format!("{prefix}.{k}") };
                flatten(&key, v, out);
            }
        }
        leaf => {
            out.insert(prefix.to_string(), leaf);
        }
    }
}

/// Whether two setups are shards (or runs) of the same run: equal but for
/// threads, checkpointing and the shard; the same precision.
pub fn same_run(a: &Setup, b: &Setup) -> bool {
    comparable(a) == comparable(b)
        && a.dynamics.precision == b.dynamics.precision
        && a.execution.shard == b.execution.shard
}

/// Merges shard folders into the run they are the parts of. `allow_mixed`
/// lets shards of different engines or precisions be merged (they are
/// different runs: the summary then lists which trajectories came from
/// where, as it always does).
pub fn merge(dirs: &[PathBuf], allow_mixed: bool) -> anyhow::Result<Merged> {
    if dirs.is_empty() {
        anyhow::bail!("no shard folders given: `granwgpu merge OUT SHARD_DIR...`");
    }
    let mut shards: Vec<(PathBuf, ShardFile)> = Vec::with_capacity(dirs.len());
    for d in dirs {
        shards.push((d.clone(), ShardFile::read(d)?));
    }
    let (d0, f0) = &shards[0];
    let (n, m) = (f0.shard().count, f0.setup.execution.ensemble_trajectories);
    let reference = comparable(&f0.setup);
    for (d, f) in &shards[1..] {
        if f.granwgpu_version != f0.granwgpu_version {
            anyhow::bail!(
                "{} was made by granwgpu {}, {} by granwgpu {}: shards are merged only when one version made them all; rerun the older shards",
                d.display(),
                f.granwgpu_version,
                d0.display(),
                f0.granwgpu_version
            );
        }
        if f.shard().count != n || f.setup.execution.ensemble_trajectories != m {
            anyhow::bail!(
                "{} is shard {} of {} trajectories, {} shard {} of {m}: they are not shards of one split",
                d.display(),
                f.shard(),
                f.setup.execution.ensemble_trajectories,
                d0.display(),
                f0.shard()
            );
        }
        let other = comparable(&f.setup);
        if let Some((key, v)) = reference.iter().find(|(k, v)| other.get(*k) != Some(v)) {
            anyhow::bail!(
                "{} is a shard of another run: its setup has {key} = {}, that of {} has {key} = {v}; merge only shards of one scene and seed",
                d.display(),
                other.get(key).map_or("nothing".into(), |x| x.to_string()),
                d0.display()
            );
        }
        if !allow_mixed && (f.engine != f0.engine || f.setup.dynamics.precision != f0.setup.dynamics.precision) {
            anyhow::bail!(
                "{} ran on {} ({:?}), {} on {} ({:?}): shards of different engines or precisions are different runs; merge them anyway with --allow-mixed (the summary says which trajectories came from where)",
                d.display(),
                f.engine,
                f.setup.dynamics.precision,
                d0.display(),
                f0.engine,
                f0.setup.dynamics.precision
            );
        }
    }
    // Every shard K of N exactly once.
    let mut by_index: Vec<Option<usize>> = vec![None; n as usize];
    for (i, (d, f)) in shards.iter().enumerate() {
        let k = f.shard().index as usize;
        if let Some(j) = by_index[k] {
            anyhow::bail!(
                "shard {} is given twice: {} and {}; give each shard once",
                f.shard(),
                shards[j].0.display(),
                d.display()
            );
        }
        by_index[k] = Some(i);
    }
    let missing: Vec<String> = (0..n)
        .filter(|k| by_index[*k as usize].is_none())
        .map(|k| {
            let (first, count) = Shard { index: k, count: n }.range(m);
            format!("{k}/{n} (trajectories {first}-{})", first + count - 1)
        })
        .collect();
    if !missing.is_empty() {
        anyhow::bail!(
            "shard(s) {} missing: run them with `granwgpu run SCENE --shard K/N` and give their folders too",
            missing.join(", ")
        );
    }
    let order: Vec<usize> = by_index.into_iter().map(|i| i.expect("checked above")).collect();
    let origins: Vec<ShardOrigin> = order.iter().map(|&i| shards[i].1.origin(&shards[i].0)).collect();
    let ensemble = shards[order[0]].1.setup.ensemble();
    let scene = shards[order[0]].1.scene.clone();
    let mut stage_seconds = vec![0.0; Stage::ALL.len()];
    let (mut wall, mut checkpoints, mut threads) = (0.0, 0, 0);
    let mut notes = Vec::new();
    let mut engines: Vec<String> = Vec::new();
    let mut parts = Vec::with_capacity(order.len());
    let steps = f0.steps;
    let mut slots: Vec<Option<ShardFile>> = shards.into_iter().map(|(_, f)| Some(f)).collect();
    for i in order {
        let f = slots[i].take().expect("each shard once");
        for (name, sec) in &f.stages {
            if let Some(st) = Stage::ALL.iter().find(|s| s.name() == name) {
                stage_seconds[st.index()] += sec;
            }
        }
        wall += f.wall_seconds;
        checkpoints += f.checkpoints_written;
        threads = threads.max(f.threads);
        for note in f.notes {
            if !notes.contains(&note) {
                notes.push(note);
            }
        }
        if !engines.contains(&f.engine) {
            engines.push(f.engine.clone());
        }
        parts.push(f.observer);
    }
    let observer =
        Observer::merge(&ensemble, parts).map_err(|e| anyhow::anyhow!("the shards do not fit together: {e}"))?;
    let results = observer.results();
    let series = observer.rows();
    let grid = observer.grid_rows();
    let plan = crate::plan::Plan::new(&ensemble);
    let total: f64 = stage_seconds.iter().sum::<f64>().max(1e-300);
    let stages = plan
        .stages
        .iter()
        .map(|s| StageCost {
            stage: s.name(),
            seconds: stage_seconds[s.index()],
            fraction: stage_seconds[s.index()] / total,
        })
        .collect();
    notes.insert(
        0,
        format!(
            "merged from {n} shards of {m} trajectories; wall_seconds is the shards' total (their time on one machine)"
        ),
    );
    let ps = ensemble.physics.particles as f64 * m as f64 * steps as f64;
    let outcome = Outcome {
        backend: engines.join(" + "),
        threads,
        resumed_from_step: 0,
        checkpoints_written: checkpoints,
        target: None,
        steps_done: steps,
        steps_planned: ensemble.total_steps(),
        interrupted: false,
        wall_seconds: wall,
        stages,
        particle_steps_per_second: ps / wall.max(1e-300),
        collisions_per_second: results.totals.collisions as f64 / wall.max(1e-300),
        shards: origins,
        results,
    };
    Ok(Merged { scene, setup: ensemble, outcome, series, grid, notes })
}
