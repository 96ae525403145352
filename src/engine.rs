//! The boundary between the driver ([`crate::simulation`]) and an engine that
//! advances a batch of independent trajectories.
//!
//! An engine owns the particles of all trajectories, advances them in lock
//! step, and on request returns one [`TrajSample`] per trajectory. Everything
//! the observers need between samples (collisions, energy lost, time
//! integrals of the energy) is accumulated by the engine in [`Counters`], so
//! that nothing has to be read back every step.

use crate::plan::StageTimes;
use crate::state::{Counters, TrajectoryState};
use serde::{Deserialize, Serialize};

/// Sums over one cell's particles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CellSums {
    pub count: f64,
    /// Σ m: the count for one component.
    pub mass: f64,
    /// Σ m v (three components): Σ w for one component, Σ √m w for a mixture.
    pub momentum: [f64; 3],
    /// Σ w²/2 = Σ m v²/2.
    pub kinetic: f64,
}

impl CellSums {
    /// The flow velocity u = Σ m v/Σ m (0 in an empty cell).
    pub fn flow(&self) -> [f64; 3] {
        if self.count > 0.0 { self.momentum.map(|p| p / self.mass) } else { [0.0; 3] }
    }
    /// T = (2/d)(E − |P|²/2M)/N relative to the cell's flow (0 in an empty cell).
    pub fn temperature(&self, d: crate::dimension::Dimension) -> f64 {
        if self.count > 0.0 {
            let p2: f64 = self.momentum.iter().map(|p| p * p).sum();
            d.temperature_of_mass(self.kinetic, p2, self.mass, self.count)
        } else {
            0.0
        }
    }
}

/// Sums over the spins s = (σ/2)ω of rough spheres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SpinSums {
    /// Σ s².
    pub s2: f64,
    /// Σ s⁴.
    pub s4: f64,
    /// Σ c² s² (c = w − W), when moments are sampled.
    pub c2s2: f64,
}

/// Sums over one species' particles of a mixture (in the stored w = √m v).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SpeciesSums {
    pub count: f64,
    /// Σ w (three components).
    pub w: [f64; 3],
    /// Σ w².
    pub w2: f64,
    /// Σ w⁴.
    pub w4: f64,
}

/// One trajectory at one sample time.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TrajSample {
    /// Total kinetic energy E = Σ w²/2 (m = 1), accumulated in f64.
    pub energy: f64,
    /// Total momentum Σ w.
    pub momentum: [f64; 3],
    /// Σ c² and Σ c⁴ with c = w − W (W the centre-of-mass velocity); zero if
    /// moments are not sampled.
    pub c2: f64,
    pub c4: f64,
    /// Per-cell sums when profiles or modes are sampled, else empty.
    pub cells: Vec<CellSums>,
    /// A mixture's particles of each species per cell (cells × K, row-major)
    /// when the cells are sampled, else empty.
    pub cell_species: Vec<f64>,
    /// Spin sums of rough spheres (zero for smooth ones).
    pub spin: SpinSums,
    /// A mixture's sums per species (empty for one component); `energy`,
    /// `momentum`, `c2` and `c4` are then of the stored w = √m v.
    pub species: Vec<SpeciesSums>,
    /// A sheared gas's kinetic stresses Σ c_a c_b (c = w − W): xx, yy, zz,
    /// xy, xz, yz (zero unless sampled).
    #[serde(default)]
    pub stress: [f64; 6],
    /// A sheared gas's Σ c_a⁴ per axis (x, y, z; zero unless sampled): the
    /// marginals' kurtosis.
    #[serde(default)]
    pub axis4: [f64; 3],
    /// A sheared box's kinetic stresses per cell, Σ c_a c_b about the
    /// cell's own mean velocity (xx, yy, zz, xy, xz, yz; empty unless the
    /// stresses and the cells are sampled).
    #[serde(default)]
    pub cell_stress: Vec<[f64; 6]>,
    /// The velocity marginals' sums of this sample when asked
    /// ([`crate::velocity_pdf::sample_sums`]; else empty).
    #[serde(default)]
    pub velocity_pdf: Vec<f64>,
    /// Tallies since the previous sample.
    pub counters: Counters,
}

/// The components of the stress sums ([`TrajSample::stress`]), in their
/// order: xx, yy, zz, xy, xz, yz.
pub const STRESS_PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

/// The error of a trajectory whose energy is no longer finite, as both
/// engines report it; `cell` is the first cell found with a non-finite
/// value, `on` says where (e.g. " on the GPU").
pub fn diverged(step: u64, trajectory: usize, cell: Option<usize>, energy: f64, on: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "step {step}, trajectory {trajectory}, cell {}: the kinetic energy is {energy}{on} (NaN or Inf); the run diverged: use a smaller dynamics.time_step, or check system.alpha",
        cell.map_or("?".into(), |l| l.to_string()),
    )
}

/// An engine advancing a batch of trajectories.
pub trait Engine: Send {
    /// "cpu", or the GPU adapter's name.
    fn name(&self) -> String;
    /// Steps done so far.
    fn step_count(&self) -> u64;
    /// Advances every trajectory by `steps` steps.
    fn advance(&mut self, steps: u64) -> anyhow::Result<()>;
    /// Reduces the current state, one entry per trajectory, and resets the counters.
    fn sample(&mut self) -> anyhow::Result<Vec<TrajSample>>;
    /// [`Engine::sample`], then [`Engine::advance`] by `steps`: the same
    /// numbers, but an engine may start the steps before the sample's are
    /// back (the GPU engine does), so that its device does not wait on the
    /// host between intervals.
    fn sample_then_advance(&mut self, steps: u64) -> anyhow::Result<Vec<TrajSample>> {
        let out = self.sample()?;
        self.advance(steps)?;
        Ok(out)
    }
    /// Time per stage so far.
    fn stage_times(&self) -> StageTimes;
    /// The state of every trajectory, right after a sample (for checkpoints).
    fn snapshot(&self) -> anyhow::Result<Vec<TrajectoryState>>;
    /// Replaces the state with a snapshot taken at step `step`.
    fn restore(&mut self, step: u64, trajectories: Vec<TrajectoryState>) -> anyhow::Result<()>;
    /// Bytes the engine holds for the run's state and working buffers (host
    /// memory on the CPU, device buffers on a GPU).
    fn memory_bytes(&self) -> u64;
    /// The passes a GPU engine's steps took, for the traffic model of
    /// `bench` (`bench::bytes_per_particle_step`); `None` for the CPU.
    fn traffic_paths(&self) -> Option<TrafficPaths> {
        None
    }
}

/// Which passes a GPU engine's steps take where its kernel variants
/// change the device-memory traffic (`gpu::tuning`), as applied to its scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TrafficPaths {
    /// The stream fused into bin on the steps without kicks.
    pub fused_stream: bool,
    /// Bin stores each particle's cell index (not the old cell from the offsets).
    pub stored_index: bool,
    /// Steps so far whose stream and bin count ran in the previous step's collide.
    pub streamed_in_collide: u64,
}
