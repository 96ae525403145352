//! The one entry point: `Simulation::new(&scene, backend)`, then `step` or `run`.
//!
//! A run equilibrates for `run.equilibrate`, then samples every
//! `observe.every` steps for `run.sample`. The state is sampled at the end of
//! equilibration too, so that the sampling window's counters start there.

use crate::checkpoint::{self, Checkpoint, CheckpointRef};
use crate::cpu::CpuEngine;
use crate::engine::Engine;
use crate::gpu::{self, GpuBackend, GpuEngine};
use crate::observe::{Observer, Phase, Results};
use crate::plan::Plan;
use crate::scene::{Precision, Scene, Setup};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

crate::named_enum! {
    /// Which engine runs the scene.
    pub enum Backend {
        /// The CPU reference engine.
        Cpu => "cpu",
        /// The best GPU adapter, or the CPU when there is none.
        Auto => "auto",
        /// The GPU engine on a Vulkan adapter (lavapipe without a GPU).
        Vulkan => "vulkan",
        /// The GPU engine on OpenGL (ES).
        Gl => "gl",
        /// The GPU engine on Metal.
        Metal => "metal",
        /// The GPU engine on Direct3D 12.
        Dx12 => "dx12",
    }
}

/// How a run reports progress and stops early.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// Show a progress bar on standard error.
    pub progress: bool,
    /// Set (e.g. by Ctrl-C) to stop after the current chunk; what was sampled is kept.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Write checkpoints of this scene into this folder, every
    /// `run.checkpoint_seconds` and when interrupted.
    pub checkpoint: Option<(PathBuf, Scene)>,
    /// Stop as if interrupted (checkpoint, then return) at the first sample
    /// at or after this step: a run split into chunks of known length, e.g.
    /// to fit a batch system's time limit, and deterministic interruptions in
    /// tests.
    pub stop_at_step: Option<u64>,
}

/// Per-stage cost in the run report.
#[derive(Clone, Debug, Serialize)]
pub struct StageCost {
    pub stage: &'static str,
    /// CPU seconds summed over worker threads, or GPU seconds from timestamp
    /// queries (0 where the adapter has none).
    pub seconds: f64,
    pub fraction: f64,
}

/// How an accuracy target ended.
#[derive(Clone, Debug, Serialize)]
pub struct TargetOutcome {
    pub observable: String,
    /// The standard error asked for (absolute).
    pub goal: f64,
    pub reached: crate::stats::Estimate,
    pub met: bool,
    /// Sampling steps taken, of the most `run.sample` allowed.
    pub sample_steps: u64,
    pub max_sample_steps: u64,
}

/// What `run` returns.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    pub backend: String,
    /// CPU worker threads (0 for a GPU run).
    pub threads: usize,
    /// The step this session started from (> 0 when resumed from a checkpoint).
    pub resumed_from_step: u64,
    /// Checkpoints written by this session.
    pub checkpoints_written: u64,
    /// The accuracy target, if the scene set one, and how it ended.
    pub target: Option<TargetOutcome>,
    pub steps_done: u64,
    pub steps_planned: u64,
    pub interrupted: bool,
    pub wall_seconds: f64,
    pub stages: Vec<StageCost>,
    /// N × trajectories × steps / wall time.
    pub particle_steps_per_second: f64,
    pub collisions_per_second: f64,
    /// The shards a merged run was made of ([`crate::shard::merge`]); empty otherwise.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub shards: Vec<ShardOrigin>,
    pub results: Results,
}

/// Where one shard of a merged run came from (in `summary.json`; made by
/// [`crate::shard::merge`]).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ShardOrigin {
    /// "K/N".
    pub shard: String,
    /// First and last trajectory (ensemble indices).
    pub trajectories: [u32; 2],
    pub engine: String,
    pub precision: Precision,
    pub folder: PathBuf,
    pub wall_seconds: f64,
}

pub struct Simulation {
    pub setup: Setup,
    pub plan: Plan,
    engine: Box<dyn Engine>,
    threads: usize,
    observer: Observer,
    /// Messages for the user (e.g. a backend fallback).
    pub notes: Vec<String>,
}

impl Simulation {
    /// Validates the scene and builds the engine.
    pub fn new(scene: &Scene, backend: Backend) -> anyhow::Result<Self> {
        Self::from_setup(scene.resolve()?, backend)
    }

    pub fn from_setup(setup: Setup, backend: Backend) -> anyhow::Result<Self> {
        Self::with_adapter(setup, backend, None)
    }

    /// As [`Simulation::from_setup`], with a GPU adapter picked by name fragment.
    ///
    /// `auto` takes the best hardware adapter and falls back to the CPU engine
    /// (saying so in [`Simulation::notes`]) when there is none; software
    /// rasterisers such as lavapipe are used only when a backend is named
    /// (`--backend vulkan`), since the CPU engine is faster than they are.
    pub fn with_adapter(setup: Setup, backend: Backend, adapter: Option<&str>) -> anyhow::Result<Self> {
        let plan = Plan::new(&setup);
        let (engine, threads, notes) = make_engine(&setup, &plan, backend, adapter)?;
        Ok(Simulation { observer: Observer::new(&setup), setup, plan, engine, threads, notes })
    }

    /// Continues a run from its checkpoint (on any backend).
    pub fn resume(c: Checkpoint, backend: Backend, adapter: Option<&str>) -> anyhow::Result<Self> {
        let mut sim = Self::with_adapter(c.setup, backend, adapter)?;
        sim.engine.restore(c.step, c.trajectories)?;
        sim.observer = c.observer;
        Ok(sim)
    }

    fn write_checkpoint(&self, dir: &std::path::Path, scene: &Scene) -> anyhow::Result<()> {
        checkpoint::write(
            dir,
            &CheckpointRef {
                granwgpu_version: env!("CARGO_PKG_VERSION"),
                scene,
                setup: &self.setup,
                step: self.engine.step_count(),
                trajectories: &self.engine.snapshot()?,
                observer: &self.observer,
            },
        )
    }

    /// Advances all trajectories by `n` steps without sampling.
    pub fn step(&mut self, n: u64) -> anyhow::Result<()> {
        self.engine.advance(n)
    }

    /// The next step at which a sample is due after `step`.
    fn next_sample(&self, step: u64) -> u64 {
        let s = &self.setup;
        let (eq, total, every) = (s.schedule.equilibrate_steps, s.total_steps(), s.schedule.sample_every);
        let candidate =
            if step < eq { ((step / every + 1) * every).min(eq) } else { eq + ((step - eq) / every + 1) * every };
        candidate.min(total)
    }

    /// Runs the scene to the end (or until interrupted) and returns the report.
    pub fn run(&mut self, opts: &RunOptions) -> anyhow::Result<Outcome> {
        let total = self.setup.total_steps();
        let eq = self.setup.schedule.equilibrate_steps;
        let start = Instant::now();
        let bar = opts.progress.then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{msg:12} [{elapsed_precise}] {wide_bar} {pos}/{len} steps (eta {eta})",
                )
                .unwrap(),
            );
            b
        });
        let first = self.engine.step_count();
        // The sample at step 0, unless a checkpoint (even one written at
        // step 0) holds it already.
        if self.observer.times().is_empty() {
            let samples = self.engine.sample()?;
            self.observer.record(0, Phase::Equilibrate, &samples);
        }
        let collisions_before = self.observer.total_collisions();
        let checkpoint_every = self.setup.execution.checkpoint_seconds;
        let mut last_checkpoint = Instant::now();
        let mut checkpoints = 0;
        let mut interrupted = false;
        let mut target = None;
        // Check the target about 50 times over the window, after 20 samples.
        let check_every = (self.setup.schedule.sample_steps / self.setup.schedule.sample_every / 50).max(5);
        let mut step = first;
        while step < total {
            if opts.interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst))
                || opts.stop_at_step.is_some_and(|s| step >= s)
            {
                interrupted = true;
                if let Some((dir, scene)) = &opts.checkpoint {
                    self.write_checkpoint(dir, scene)?;
                    checkpoints += 1;
                }
                break;
            }
            let next = self.next_sample(step);
            self.engine.advance(next - step).map_err(|e| self.with_last_checkpoint(e, &opts.checkpoint))?;
            step = next;
            let samples = self.engine.sample().map_err(|e| self.with_last_checkpoint(e, &opts.checkpoint))?;
            let phase = if step <= eq { Phase::Equilibrate } else { Phase::Sample };
            self.observer.record(step, phase, &samples);
            if let Some(b) = &bar {
                b.set_position(step);
                b.set_message(if step <= eq { "equilibrate" } else { "sample" });
            }
            if let Some(t) = &self.setup.schedule.target
                && step > eq
            {
                let k = (step - eq) / self.setup.schedule.sample_every;
                if k >= 20 && k.is_multiple_of(check_every) || step >= total {
                    let r = self.observer.results();
                    if let Some(e) = r.observables.get(&t.observable).copied() {
                        let goal = t.abs_error.unwrap_or_else(|| t.rel_error.unwrap_or(0.0) * e.mean.abs());
                        let met = e.stderr.is_finite() && e.stderr <= goal;
                        target = Some(TargetOutcome {
                            observable: t.observable.clone(),
                            goal,
                            reached: e,
                            met,
                            sample_steps: step - eq,
                            max_sample_steps: self.setup.schedule.sample_steps,
                        });
                        if met {
                            break;
                        }
                    }
                }
            }
            if let Some((dir, scene)) = &opts.checkpoint
                && checkpoint_every > 0.0
                && step < total
                && last_checkpoint.elapsed().as_secs_f64() >= checkpoint_every
            {
                self.write_checkpoint(dir, scene)?;
                checkpoints += 1;
                last_checkpoint = Instant::now();
            }
        }
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        let wall = start.elapsed().as_secs_f64();
        let results = self.observer.results();
        let stages = (self.engine.stage_times().shares(&self.plan.stages).into_iter())
            .map(|(s, seconds, fraction)| StageCost { stage: s.name(), seconds, fraction })
            .collect();
        let done = step - first;
        let ps = self.setup.physics.particles as f64 * self.setup.execution.trajectories as f64 * done as f64;
        Ok(Outcome {
            backend: self.engine.name(),
            threads: self.threads,
            resumed_from_step: first,
            checkpoints_written: checkpoints,
            target,
            steps_done: step,
            steps_planned: total,
            interrupted,
            wall_seconds: wall,
            stages,
            particle_steps_per_second: ps / wall,
            collisions_per_second: (results.totals.collisions - collisions_before) as f64 / wall,
            shards: Vec::new(),
            results,
        })
    }

    /// An engine error, with where the last checkpoint is (if any).
    fn with_last_checkpoint(&self, e: anyhow::Error, ck: &Option<(PathBuf, Scene)>) -> anyhow::Error {
        match ck {
            Some((dir, _)) if checkpoint::path(dir).exists() => e.context(format!(
                "at step {}; the last checkpoint is {} (continue with `granwgpu run --resume {}`)",
                self.engine.step_count(),
                checkpoint::path(dir).display(),
                dir.display()
            )),
            _ => e.context(format!("at step {} (no checkpoint was written)", self.engine.step_count())),
        }
    }

    /// The time series recorded so far.
    pub fn series(&self) -> Vec<crate::observe::SeriesRow> {
        self.observer.rows()
    }

    /// What has been observed so far: the per-trajectory records that a
    /// shard carries.
    pub fn observer(&self) -> &Observer {
        &self.observer
    }
}

/// The engine for a backend: (engine, CPU threads or 0, notes for the user).
/// See [`Simulation::with_adapter`] for how `auto` chooses.
pub fn make_engine(
    setup: &Setup,
    plan: &Plan,
    backend: Backend,
    adapter: Option<&str>,
) -> anyhow::Result<(Box<dyn Engine>, usize, Vec<String>)> {
    let mut notes = Vec::new();
    let gpu = match backend {
        Backend::Cpu => None,
        Backend::Auto => match gpu::pick_adapter(GpuBackend::Any, adapter, adapter.is_none()) {
            Ok(a) => Some(a),
            Err(e) => {
                notes.push(format!("backend auto: {e}; running on the CPU"));
                None
            }
        },
        Backend::Vulkan => Some(gpu::pick_adapter(GpuBackend::Vulkan, adapter, false)?),
        Backend::Gl => Some(gpu::pick_adapter(GpuBackend::Gl, adapter, false)?),
        Backend::Metal => Some(gpu::pick_adapter(GpuBackend::Metal, adapter, false)?),
        Backend::Dx12 => Some(gpu::pick_adapter(GpuBackend::Dx12, adapter, false)?),
    };
    Ok(match gpu {
        Some(a) => (Box::new(GpuEngine::new(setup, plan, a)?), 0, notes),
        None => match setup.dynamics.precision {
            Precision::F64 => {
                let cpu = CpuEngine::<f64>::new(setup, plan)?;
                let threads = cpu.threads();
                (Box::new(cpu), threads, notes)
            }
            Precision::F32 => {
                let cpu = CpuEngine::<f32>::new(setup, plan)?;
                let threads = cpu.threads();
                (Box::new(cpu), threads, notes)
            }
        },
    })
}
