//! The boundary between the driver ([`crate::simulation`]) and an engine that
//! advances a batch of independent trajectories.
//!
//! An engine owns the particles of all trajectories, advances them in lock
//! step, and on request returns one [`TrajSample`] per trajectory. Everything
//! the observers need between samples (collisions, energy lost, time
//! integrals of the energy) is accumulated by the engine in [`Counters`], so
//! that nothing has to be read back every step.

use crate::cpu::Trajectory;
use crate::plan::StageTimes;
use serde::{Deserialize, Serialize};

/// Per-trajectory tallies since the previous sample.
///
/// With E the kinetic energy at the midpoint of each step's collide stage
/// (E_before − loss/2: the gas cools during the stage, and referring the rates
/// to the energy before it biases them by O(ζΔs)), T = 2E/(3N) and v_T = √(2T):
/// - cooling rate ζ = Σ loss / Σ E Δs,
/// - reduced cooling rate ζ* = ζ/v_T = Σ loss / Σ E v_T Δs,
/// - reduced collision frequency ν* = 2 Σ collisions / (N Σ v_T Δs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Accepted collisions.
    pub collisions: u64,
    /// Kinetic energy lost in collisions, Σ (1 − α²)(g·σ̂)²/4.
    pub loss: f64,
    /// Σ E Δs over the steps.
    pub energy_time: f64,
    /// Σ E v_T Δs.
    pub energy_speed_time: f64,
    /// Σ v_T Δs.
    pub speed_time: f64,
    /// Candidates whose |g| exceeded the layer's running g_max (which was raised).
    pub gmax_raises: u64,
    /// Particles that moved by more than one layer in one step.
    pub multi_layer_crossings: u64,
}

impl Counters {
    pub fn add(&mut self, o: &Counters) {
        self.collisions += o.collisions;
        self.loss += o.loss;
        self.energy_time += o.energy_time;
        self.energy_speed_time += o.energy_speed_time;
        self.speed_time += o.speed_time;
        self.gmax_raises += o.gmax_raises;
        self.multi_layer_crossings += o.multi_layer_crossings;
    }
}

/// Sums over one layer's particles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LayerSums {
    pub count: f64,
    /// Σ w (three components).
    pub momentum: [f64; 3],
    /// Σ w²/2.
    pub kinetic: f64,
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
    /// Per-layer sums when profiles or modes are sampled, else empty.
    pub layers: Vec<LayerSums>,
    /// Tallies since the previous sample.
    pub counters: Counters,
}

/// An engine advancing a batch of trajectories.
pub trait Engine {
    /// "cpu", or the GPU adapter's name.
    fn name(&self) -> String;
    /// Steps done so far.
    fn step_count(&self) -> u64;
    /// Advances every trajectory by `steps` steps.
    fn advance(&mut self, steps: u64) -> anyhow::Result<()>;
    /// Reduces the current state, one entry per trajectory, and resets the counters.
    fn sample(&mut self) -> anyhow::Result<Vec<TrajSample>>;
    /// Time per stage so far.
    fn stage_times(&self) -> StageTimes;
    /// The state of every trajectory, right after a sample (for checkpoints).
    fn snapshot(&self) -> anyhow::Result<Vec<Trajectory>>;
    /// Replaces the state with a snapshot taken at step `step`.
    fn restore(&mut self, step: u64, trajectories: Vec<Trajectory>) -> anyhow::Result<()>;
}
