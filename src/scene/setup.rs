//! [`Setup`]: a scene resolved into the engines' terms, in typed parts —
//! the physics (what the particles are, how they collide and are driven),
//! the domain (where they are), the dynamics (how a step advances time), the
//! schedule (how many steps, when to sample), the observation (what to
//! measure) and the execution (which trajectories, on how many threads).
//! Every part is validated by [`super::Scene::resolve`]; the parameters both
//! engines need are derived from it here and in [`crate::collision`], once.

use super::{InitialDistribution, Precision, Representation, Roughness, Splitting, Target, Thermostat};
use crate::collision::CollisionModel;
use crate::dimension::Dimension;
use crate::domain::Domain;
use serde::{Deserialize, Serialize};

/// Everything a run needs, validated and in the engine's terms.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Setup {
    pub name: String,
    pub physics: Physics,
    pub domain: Domain,
    pub dynamics: TimeStepping,
    pub schedule: Schedule,
    pub observation: Observation,
    pub execution: Execution,
    /// Non-fatal remarks the run report repeats.
    pub warnings: Vec<String>,
}

/// What the particles are: N smooth or rough inelastic hard spheres (or
/// smooth hard disks), their
/// initial state and the thermostat that drives them, if any.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Physics {
    /// Hard spheres (d = 3) or hard disks (d = 2). (Absent from summary.json
    /// files written before disks existed: spheres.)
    #[serde(default)]
    pub dimension: Dimension,
    /// The normal coefficient of restitution α ∈ (0, 1].
    pub alpha: f64,
    /// Rough spheres (None: smooth, also for β = −1): angular velocities
    /// are stored and the rough collision rule runs only when this is set.
    pub roughness: Option<Roughness>,
    /// A mixture's species and restitution matrix (docs/method.md §12);
    /// None for a one-component gas of unit mass and diameter, which stores
    /// no species.
    pub mixture: Option<crate::species::Mixture>,
    /// The white-noise thermostat (cooling representation only).
    pub thermostat: Option<Thermostat>,
    /// Uniform shear flow (docs/method.md §13; real time, homogeneous).
    pub shear: Option<crate::shear::Shear>,
    /// Particles per trajectory N.
    pub particles: u32,
    /// T0.
    pub initial_temperature: f64,
    pub initial_distribution: InitialDistribution,
}

/// How a step advances time.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TimeStepping {
    pub representation: Representation,
    /// Δs.
    pub time_step: f64,
    pub splitting: Splitting,
    pub precision: Precision,
    /// γ = ζ0/2 (0 in the cooling representation).
    pub gamma: f64,
    /// Steps between centre-of-mass removals (0 = never; 1 with a thermostat).
    pub recentre_every: u64,
}

/// How long the run is and when it samples.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Schedule {
    pub equilibrate_steps: u64,
    /// The sampling window (the most it runs when there is a target).
    pub sample_steps: u64,
    /// An accuracy target that may stop the sampling early.
    pub target: Option<Target>,
    /// Steps between samples.
    pub sample_every: u64,
}

/// What the observers measure.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Observation {
    /// Peculiar-velocity moments (a2, σ_E²'s companions).
    pub moments: bool,
    /// Per-cell density, flow and temperature profiles.
    pub profiles: bool,
    /// The number of transverse modes sampled.
    pub modes: u32,
    pub energy_pdf: bool,
    /// The velocity marginals' histograms. (Absent from summary.json files
    /// written before it existed.)
    #[serde(default)]
    pub velocity_pdf: bool,
    /// A box: snapshots of the first trajectory's cell fields every this
    /// many samples (0: none). (Absent from summary.json files written
    /// before it existed, which `observe.reference` still reads.)
    #[serde(default)]
    pub fields_every: u64,
    /// T_h of the ε reference.
    pub reference: ReferenceTemperature,
}

/// The homogeneous temperature T_h that ε = E/(N T_h) − 3/2 refers to.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReferenceTemperature {
    pub temperature: f64,
    /// Its standard error (0 for theory).
    pub stderr: f64,
    /// Where it came from: "theory", "scene" or a path.
    pub source: String,
}

/// Which trajectories this run advances, with which random numbers, on how
/// many threads.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Execution {
    /// Trajectories this run advances: all of the ensemble's, or one shard's.
    pub trajectories: u32,
    /// The ensemble's trajectories M (`run.trajectories`); equal to
    /// `trajectories` unless this run is a shard.
    pub ensemble_trajectories: u32,
    /// The shard this run is, if it is one ([`Setup::shard`]).
    pub shard: Option<Shard>,
    pub seed: u64,
    pub threads: usize,
    pub checkpoint_seconds: f64,
    /// The GPU kernel variants the scene chose (`[gpu]`), as text
    /// (`gpu::GpuTuning::from_setup` reads and checks them). Empty: none.
    #[serde(default)]
    pub gpu_variants: std::collections::BTreeMap<String, String>,
}

/// Shard K of N of an ensemble of M trajectories: trajectories
/// ⌊K M/N⌋ … ⌊(K+1) M/N⌋ − 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// (first trajectory, trajectories) of this shard of an ensemble of `m`.
    pub fn range(&self, m: u32) -> (u32, u32) {
        let edge = |k: u32| (k as u64 * m as u64 / self.count as u64) as u32;
        (edge(self.index), edge(self.index + 1) - edge(self.index))
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// "K/N", 0 ≤ K < N.
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || format!("--shard {text}: give K/N with 0 <= K < N, e.g. --shard 0/4 for the first of four shards");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (k.trim().parse::<u32>().map_err(|_| bad())?, n.trim().parse::<u32>().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Setup {
    /// This setup restricted to one shard of its ensemble. A lone trajectory
    /// cannot be split (its error bars come from batches of its own
    /// window), nor can a run with an accuracy target (it stops on the
    /// ensemble's error), nor more shards than trajectories.
    pub fn shard(&self, shard: Shard) -> anyhow::Result<Setup> {
        let m = self.execution.ensemble_trajectories;
        if self.execution.shard.is_some() {
            anyhow::bail!("{} is already a shard; shard the whole scene", self.name);
        }
        if m < 2 {
            anyhow::bail!(
                "--shard {shard}: the scene has one trajectory, whose error bars come from batches of its own run; it cannot be split: set run.trajectories to 2 or more, or run it unsharded"
            );
        }
        if shard.count > m {
            anyhow::bail!(
                "--shard {shard}: {} shards of {m} trajectories would leave some empty: use at most {m} shards",
                shard.count
            );
        }
        if self.schedule.target.is_some() {
            anyhow::bail!(
                "--shard {shard}: run.target stops the run when the ensemble's error bar is small enough, which no shard can see: remove the target (fix run.sample) or run unsharded"
            );
        }
        let (_, count) = shard.range(m);
        let execution = Execution { trajectories: count, shard: Some(shard), ..self.execution.clone() };
        Ok(Setup { execution, ..self.clone() })
    }

    /// The whole ensemble this setup is a part of (itself when not a shard).
    pub fn ensemble(&self) -> Setup {
        let execution =
            Execution { trajectories: self.execution.ensemble_trajectories, shard: None, ..self.execution.clone() };
        Setup { execution, ..self.clone() }
    }

    /// The ensemble index of this run's first trajectory (0 unless a shard):
    /// trajectory j here is trajectory `first_trajectory() + j` of the
    /// ensemble, with that trajectory's random numbers.
    pub fn first_trajectory(&self) -> u32 {
        let e = &self.execution;
        e.shard.map_or(0, |k| k.range(e.ensemble_trajectories).0)
    }

    /// The ensemble indices of this run's first and last trajectories.
    pub fn trajectory_span(&self) -> [u32; 2] {
        let first = self.first_trajectory();
        [first, first + self.execution.trajectories - 1]
    }

    /// N̄_c = N/M, the mean number of particles in a cell: the constant of the
    /// NTC normalisation.
    pub fn mean_per_cell(&self) -> f64 {
        self.physics.particles as f64 / self.domain.cells() as f64
    }

    /// The NTC candidate factor β₁ Δs/(2 N̄_c) (β₁ = π for spheres, 2 for
    /// disks: [`Dimension::cross_section`]): a cell of N_c particles draws
    /// N_c (N_c − 1) g_max times this many candidate pairs per step
    /// (docs/method.md §2, §11). Both engines take it from here.
    pub fn candidate_factor(&self) -> f64 {
        self.physics.dimension.cross_section() * self.dynamics.time_step / (2.0 * self.mean_per_cell())
    }

    /// The first-Sonine HCS of these particles (smooth, unforced).
    pub fn hcs(&self) -> crate::theory::Hcs {
        crate::theory::Hcs::new(self.physics.alpha, self.physics.dimension)
    }

    /// Σ m_k N_k: N for a one-component gas of unit mass.
    pub fn total_mass(&self) -> f64 {
        self.physics.mixture.as_ref().map_or(self.physics.particles as f64, |m| m.total_mass())
    }

    /// How the particles collide: rough where the spheres are (β > −1).
    pub fn collision_model(&self) -> CollisionModel {
        CollisionModel::new(self.physics.alpha, self.rough().as_ref())
    }

    /// A stationary state: the steady representation, a thermostat or a shear.
    pub fn is_stationary(&self) -> bool {
        self.dynamics.representation == Representation::Steady
            || self.physics.thermostat.is_some()
            || self.physics.shear.is_some()
    }

    /// The kinetic theory of the rough spheres, if they are rough.
    pub fn rough(&self) -> Option<crate::theory::Rough> {
        self.physics.roughness.map(|r| r.theory(self.physics.alpha))
    }

    pub fn total_steps(&self) -> u64 {
        self.schedule.equilibrate_steps + self.schedule.sample_steps
    }
}
