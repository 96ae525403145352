//! Observables (docs/method.md §4) accumulated from the engine's samples, with standard
//! errors.
//!
//! During equilibration only the time series is kept. During sampling every
//! sample adds its sums to a block: one block per trajectory when there are
//! several (they are independent), or one of [`SINGLE_TRAJECTORY_BATCHES`]
//! consecutive batches of a lone trajectory (batch means; the correlation time
//! is measured and the report warns when a batch is not much longer). Every
//! observable is a function of the pooled block sums and gets its error by the
//! jackknife ([`crate::stats::jackknife`]).
//!
//! Definitions (m = 1, e = E/N per particle, W = P/N):
//! - temperature T = (2/3)(E − |P|²/2N)/N;
//! - ε = ⟨E⟩/E_h − 1, E_h = (3/2) N T_h;
//! - σ_E² = ⟨(E − ⟨E⟩)²⟩/⟨E⟩² over times and trajectories (docs/method.md §4: ⟨E⟩², not ⟨E⟩);
//! - a2 = (3/5)⟨c⁴⟩/⟨c²⟩² − 1 from ensemble-averaged moments;
//! - ζ* = Σ loss / Σ E v_T Δs, ν* = 2 Σ collisions / (N Σ v_T Δs) (see [`Counters`]);
//! - the transverse modes ω_k⊥ and the per-cell profiles: [`fields`];
//! - rough spheres (spins s, docs/method.md §8): T_rot = κ Σs²/(3N),
//!   T_rot/T_tr averaged over samples, a2_rot = (3/5)⟨s⁴⟩/⟨s²⟩² − 1, the
//!   correlation ⟨c²s²⟩/(⟨c²⟩⟨s²⟩) − 1, the rotational cooling rate
//!   ζ_rot = Σ rot_loss / Σ E_rot Δs and its ratio to the translational
//!   ζ_tr = Σ loss / Σ E Δs (1 in the HCS);
//! - a mixture (docs/method.md §12; E of the stored w = √m v is Σ m v²/2):
//!   T = (2/d)(E − |P|²/2M)/N with P = Σ m v, M = Σ m; per species
//!   T_k = Σ m (v − V)²/(d N_k), a2_k from its ⟨w⁴⟩/⟨w²⟩², and the
//!   temperature ratio T_0/T_1 as the ratio of their sums over the samples;
//!   from the tallies ζ_k* = −Σ ΔE_k/(r_k Σ E v_T Δs), r_k = x_k Σ T_k/Σ T,
//!   and ν_kl* = (1 + δ_kl) C_kl/(N_k Σ v_T Δs); in layers each species'
//!   fraction per layer, in a box the segregation statistics ([`grid`]).
//!
//! A stationary state (the steady representation, or a thermostat) gets the
//! energy observables; a freely cooling gas gets its moments in units of
//! each sample's own temperature and Haff's law.

mod block;
mod fields;
mod grid;

pub use block::BlockSums;
pub use fields::{ModeResult, Modes, ProfileRow};
pub use grid::{FIELDS, FieldSnapshot, Grid, GridMode, GridModeResult, GridPoint, flow, vorticity};

use crate::dimension::Dimension;
use crate::engine::TrajSample;
use crate::fit::Line;
pub use crate::observable::Observable;
use crate::scene::Setup;
use crate::state::Counters;
use crate::stats::{self, Estimate};
use crate::theory;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Batches of a single trajectory's sampling window.
pub const SINGLE_TRAJECTORY_BATCHES: usize = 20;

/// One trajectory's sums over one half of the sampling window, for the
/// stationarity test.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Half {
    samples: f64,
    /// Σ e.
    energy: f64,
    /// Σ |ω_kmin⊥|².
    mode1: f64,
}

/// One trajectory at one sample time, reduced to what the time series is
/// made of.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// e = E/N and T.
    pub energy: f64,
    pub temperature: f64,
    /// Σc²/N and Σc⁴/N (0 when moments are not sampled).
    pub c2: f64,
    pub c4: f64,
    /// |ω_kmin⊥|² (0 when modes are not sampled).
    pub mode1: f64,
    /// |P|/(N v_T).
    pub momentum: f64,
    /// Collisions since the previous sample.
    pub collisions: u64,
}

/// Everything the observer keeps of one trajectory: its points, its
/// blocks, the halves of its window and its counters. Trajectories are
/// independent and every result is computed from these records taken in
/// trajectory order, so the records of a run's shards, put side by side,
/// give exactly (bitwise) the results of the run done in one go
/// ([`Observer::merge`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRecord {
    /// The trajectory's ensemble index.
    pub index: u32,
    /// One per sample, equilibration included.
    pub points: Vec<Point>,
    /// Its block (or, for a lone trajectory, its batches) of the sampling window.
    pub blocks: Vec<BlockSums>,
    halves: [Half; 2],
    /// Its counters summed over the run.
    pub totals: Counters,
    /// Rough spheres: T_rot/T_tr at each sample, beside `points` (empty for
    /// smooth ones, which store nothing more).
    pub temperature_ratios: Vec<f64>,
    /// A box: its grid observables at each sample, beside `points` (empty
    /// for other domains).
    pub grid: Vec<GridPoint>,
}

/// Which part of the run a sample belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    Equilibrate,
    Sample,
}

/// One row of the time series: ensemble statistics at one sample time.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SeriesRow {
    pub step: u64,
    pub time: f64,
    pub phase: Phase,
    /// Measured collisions per particle since the start, ensemble mean.
    pub collisions_per_particle: f64,
    pub energy_per_particle: Estimate,
    pub temperature: Estimate,
    pub epsilon: Estimate,
    /// Pooled over the trajectories of this sample (NaN if not sampled).
    pub a2: f64,
    /// ⟨|ω_k⊥|²⟩ at k_min (NaN if modes are not sampled).
    pub mode1_power: f64,
    /// Largest |P|/(N v_T) over the trajectories.
    pub max_momentum: f64,
    /// Rough spheres: T_rot/T_tr over the trajectories (NaN for smooth ones).
    pub temperature_ratio: Estimate,
}

/// A box's grid time series, as grid.csv holds it (its columns depend on
/// the modes sampled), and its field snapshots.
#[derive(Clone, Debug, PartialEq)]
pub struct GridSeries {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
    pub snapshots: Vec<FieldSnapshot>,
}

/// Haff's law fit of a cooling run: T(t)^{-1/2} = T(0)^{-1/2} (1 + ζ(0) t/2),
/// whose slope is ζ*/√2 in the paper's units.
#[derive(Clone, Debug, Serialize)]
pub struct HaffFit {
    /// ζ* from the slope, mean and error over trajectories.
    pub zeta_star: Estimate,
    /// Largest |T − T_Haff|/T_Haff of the ensemble mean over the sampled window.
    pub max_relative_deviation: f64,
}

impl Results {
    /// The estimate of observable `o`, or an error if this run did not
    /// sample it (listing those it did).
    pub fn get(&self, o: Observable) -> Result<Estimate, UnknownObservable> {
        self.observables.get(o.name()).copied().ok_or_else(|| UnknownObservable::NotSampled {
            name: o.name().to_string(),
            known: self.observables.keys().cloned().collect::<Vec<_>>().join(", "),
        })
    }

    /// The observable called `name`: an error if no observable has that
    /// name (listing the names there are) or this run did not sample it.
    pub fn observable(&self, name: &str) -> Result<Estimate, UnknownObservable> {
        let o = name
            .parse::<Observable>()
            .map_err(|_| UnknownObservable::Misspelt { name: name.to_string(), known: Observable::NAMES.join(", ") })?;
        self.get(o)
    }
}

/// An observable asked of results that do not have it.
#[derive(Debug, thiserror::Error)]
pub enum UnknownObservable {
    #[error("no observable is called {name:?} (misspelt?); the observables are: {known}")]
    Misspelt { name: String, known: String },
    #[error("no observable {name:?} in these results (the scene does not sample it); they have: {known}")]
    NotSampled { name: String, known: String },
}

/// Everything a finished (or interrupted) run reports.
#[derive(Clone, Debug, Serialize)]
pub struct Results {
    pub samples: u64,
    pub observables: BTreeMap<String, Estimate>,
    pub modes: Vec<ModeResult>,
    /// A mixture: each species' temperature and a2 beside the Maxwellian HCS.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub species: Vec<SpeciesResult>,
    /// A box: the powers and growth rates of its grid modes.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub grid_modes: Vec<GridModeResult>,
    #[serde(skip)]
    pub profiles: Vec<ProfileRow>,
    pub haff: Option<HaffFit>,
    /// Integrated autocorrelation time of E, in samples (None if it could not
    /// be measured from the series).
    pub energy_correlation_samples: Option<f64>,
    /// The same in time units.
    pub energy_correlation_time: Option<f64>,
    /// First-Sonine τ_E = 1/(2ζ*δL) of a layered steady run below L_c.
    pub energy_relaxation_time_theory: Option<f64>,
    /// How the errors were obtained.
    pub error_method: String,
    /// The independent blocks of the jackknife (trajectories, or batches of
    /// a lone trajectory): an error bar has about blocks − 1 degrees of freedom.
    pub blocks: usize,
    /// Largest |P|/(N v_T) seen in any trajectory at any sample.
    pub max_momentum: f64,
    /// Measured collisions per particle over the whole run (ensemble mean).
    pub collisions_per_particle: f64,
    pub totals: Counters,
    /// Whether the sampling window looks stationary and free of vortices.
    pub stationarity: Option<Stationarity>,
    /// The scaled energy distribution, when the scene asks for it (`observe.energy_pdf`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy_pdf: Option<crate::pdf::EnergyPdf>,
    /// The velocity marginals, when the scene asks for them (`observe.velocity_pdf`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_pdf: Option<crate::velocity_pdf::VelocityPdf>,
    /// The theory's values of observables of the effects a scene calls for
    /// ([`Observer::theory`]): rough spheres' T_rot/T_tr and ζ_rot/ζ_tr,
    /// the white-noise temperature and a2.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub theory: BTreeMap<String, f64>,
    pub warnings: Vec<String>,
}

/// Growth of the k_min mode power across the window (second half over first)
/// that, at more than [`DRIFT_Z`] standard errors, marks vortices.
pub const GROWTH_RATIO: f64 = 1.5;
/// Significance (in standard errors) of a drift between the window's halves.
pub const DRIFT_Z: f64 = 4.0;

/// Halves of the sampling window compared. With several trajectories the
/// differences are paired per trajectory (independent), with one the halves'
/// batch means are compared.
#[derive(Clone, Debug, Serialize)]
pub struct Stationarity {
    /// (second-half mean − first-half mean)/error of E/N.
    pub energy_drift_z: f64,
    /// Second-half over first-half mean of ⟨|ω_kmin|²⟩ (None without modes).
    pub mode_growth_ratio: Option<f64>,
    pub mode_growth_z: Option<f64>,
    /// The k_min mode grows: vortices (L_x beyond L_c). Not a steady state.
    pub unstable: bool,
    /// No significant drift and no vortices.
    pub stationary: bool,
}

/// (mean of b − a, z) for paired (a_j, b_j) or, when `paired` is false,
/// independent samples a and b.
fn half_difference(a: &[f64], b: &[f64], paired: bool) -> (f64, f64) {
    let d = stats::mean(b) - stats::mean(a);
    let se = if paired {
        let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
        stats::mean_and_error(&diff).stderr
    } else {
        (stats::sample_variance(a) / a.len() as f64 + stats::sample_variance(b) / b.len() as f64).sqrt()
    };
    (d, d / se.max(1e-300))
}

/// Accumulates samples into per-trajectory records ([`TrajectoryRecord`]),
/// from which the time series and the results are computed. Serialisable,
/// so that a checkpoint resumes the averages exactly and a shard carries them.
#[derive(Clone, Serialize, Deserialize)]
pub struct Observer {
    s: Setup,
    cooling: bool,
    batches: usize,
    expected_samples: u64,
    sample_index: u64,
    /// The step and phase of each sample so far.
    times: Vec<(u64, Phase)>,
    /// One per trajectory of this run, in ensemble order.
    records: Vec<TrajectoryRecord>,
    /// The sampled transverse modes of the domain.
    modes: Modes,
    /// A box's grid observables.
    grid: Grid,
    /// The first trajectory's cell sums every `observe.fields_every` samples
    /// (kept by the observer that has trajectory 0).
    snapshots: Vec<FieldSnapshot>,
}

impl Observer {
    pub fn new(s: &Setup) -> Self {
        // Batch means for a lone trajectory; decided by the ensemble, so that
        // a shard's blocks are those of the whole run.
        let batches = if s.execution.ensemble_trajectories == 1 { SINGLE_TRAJECTORY_BATCHES } else { 1 };
        let grid = Grid::new(s);
        let kinds = s.physics.mixture.as_ref().map_or(0, |m| m.len());
        let block = BlockSums {
            blocks: 1.0,
            modes: vec![0.0; if grid.is_on() { grid.fields * grid.modes.len() } else { s.observation.modes as usize }],
            cells: if s.observation.profiles {
                vec![crate::engine::CellSums::default(); s.domain.cells() as usize]
            } else {
                Vec::new()
            },
            species: vec![0.0; 3 * kinds],
            pair_collisions: vec![0.0; kinds * kinds],
            species_energy: vec![0.0; kinds],
            cell_species: vec![0.0; if s.observation.profiles { kinds * s.domain.cells() as usize } else { 0 }],
            velocity_pdf: vec![
                0.0;
                if s.observation.velocity_pdf {
                    crate::velocity_pdf::sums_len(s.physics.dimension)
                } else {
                    0
                }
            ],
            ..BlockSums::default()
        };
        let records = (0..s.execution.trajectories)
            .map(|j| TrajectoryRecord {
                index: s.first_trajectory() + j,
                points: Vec::new(),
                blocks: vec![block.clone(); batches],
                halves: [Half::default(); 2],
                totals: Counters::default(),
                temperature_ratios: Vec::new(),
                grid: Vec::new(),
            })
            .collect();
        Observer {
            s: s.clone(),
            cooling: !s.is_stationary(),
            batches,
            expected_samples: (s.schedule.sample_steps / s.schedule.sample_every).max(1),
            sample_index: 0,
            times: Vec::new(),
            records,
            modes: if grid.is_on() { Modes::default() } else { Modes::new(s) },
            grid,
            snapshots: Vec::new(),
        }
    }

    /// The run this observer describes.
    pub fn setup(&self) -> &Setup {
        &self.s
    }

    /// The per-trajectory records, in ensemble order.
    pub fn records(&self) -> &[TrajectoryRecord] {
        &self.records
    }

    /// The step and phase of every sample so far.
    pub fn times(&self) -> &[(u64, Phase)] {
        &self.times
    }

    /// The observer of a whole ensemble from the observers of its shards,
    /// given in ensemble order, which must follow each other without gap
    /// from trajectory 0 to the last (the caller checks and names the
    /// shards; this checks again) and share their samples.
    pub fn merge(ensemble: &Setup, parts: Vec<Observer>) -> Result<Observer, String> {
        let mut all = Observer::new(ensemble);
        let Some(first) = parts.first() else { return Err("no shards to merge".into()) };
        let first_snapshots = first.snapshots.clone();
        all.times = first.times.clone();
        all.sample_index = first.sample_index;
        let mut records = Vec::with_capacity(ensemble.execution.trajectories as usize);
        for p in parts {
            if p.times != all.times || p.sample_index != all.sample_index {
                return Err(format!(
                    "the shard of trajectories from {} has {} samples, the first shard {}",
                    p.s.first_trajectory(),
                    p.times.len(),
                    all.times.len()
                ));
            }
            records.extend(p.records);
        }
        for (k, r) in records.iter().enumerate() {
            if r.index as usize != k {
                return Err(format!("trajectory {k} is missing (found trajectory {} in its place)", r.index));
            }
        }
        if records.len() != ensemble.execution.trajectories as usize {
            return Err(format!(
                "{} trajectories, the ensemble has {}",
                records.len(),
                ensemble.execution.trajectories
            ));
        }
        all.records = records;
        all.snapshots = first_snapshots;
        Ok(all)
    }

    /// Records one sample of every trajectory, taken at `step`.
    pub fn record(&mut self, step: u64, phase: Phase, samples: &[TrajSample]) {
        assert_eq!(samples.len(), self.records.len(), "one sample per trajectory");
        let every = self.s.observation.fields_every;
        if every > 0 && (self.times.len() as u64).is_multiple_of(every) && self.records[0].index == 0 {
            self.snapshots.push(FieldSnapshot {
                step,
                time: step as f64 * self.s.dynamics.time_step,
                cells: samples[0].cells.clone(),
                species: samples[0].cell_species.clone(),
                stress: samples[0].cell_stress.clone(),
            });
        }
        let s = &self.s;
        let n = s.physics.particles as f64;
        let batch =
            ((self.sample_index as usize * self.batches) / self.expected_samples as usize).min(self.batches - 1);
        let half = ((2 * self.sample_index) / self.expected_samples).min(1) as usize;
        for (rec, t) in self.records.iter_mut().zip(samples) {
            let e = t.energy / n;
            let mix = s.physics.mixture.as_ref().map(|m| mixture_sample(m, s.physics.dimension, t));
            // |P|² of one component, or a mixture's (Σ m v)² N/M (so that
            // the temperature's |P|²/2N is |P|²/2M).
            let p2 = match &mix {
                Some(m) => m.p2 * n / m.mass,
                None => t.momentum.iter().map(|p| p * p).sum::<f64>(),
            };
            let temp = s.physics.dimension.temperature(t.energy, p2, n);
            let vt = (2.0 * temp).sqrt();
            let grid = self.grid.is_on().then(|| self.grid.point(t, t.energy));
            let modes = if s.observation.modes > 0 && grid.is_none() { self.modes.powers(t) } else { Vec::new() };
            // In a box, the k_min mode is the first grid mode's shear power
            // (both transverse components).
            let mode1 = match &grid {
                Some(g) if !g.powers.is_empty() => {
                    let a = self.grid.modes[0].axis;
                    (1..4).filter(|&f| f != a + 1).map(|f| g.powers[f]).sum()
                }
                _ => modes.first().copied().unwrap_or(0.0),
            };
            rec.points.push(Point {
                energy: e,
                temperature: temp,
                c2: t.c2 / n,
                c4: t.c4 / n,
                mode1,
                momentum: p2.sqrt() / (n * vt),
                collisions: t.counters.collisions,
            });
            rec.totals.add(&t.counters);
            // Rough spheres: T_rot = κ⟨s²⟩/3.
            let t_rot = s.physics.roughness.map(|r| r.inertia * t.spin.s2 / (3.0 * n));
            if let Some(t_rot) = t_rot {
                rec.temperature_ratios.push(t_rot / temp);
            }
            if phase == Phase::Sample {
                let h = &mut rec.halves[half];
                h.samples += 1.0;
                h.energy += e;
                h.mode1 += mode1;
                let b = &mut rec.blocks[batch];
                b.samples += 1.0;
                b.energy += e;
                b.energy2 += e * e;
                // A cooling gas is not stationary: its moments are pooled in
                // units of the sample's own thermal speed v_T² = 2T.
                let scale = if self.cooling { 1.0 / (2.0 * temp) } else { 1.0 };
                b.c2 += t.c2 / n * scale;
                b.c4 += t.c4 / n * scale * scale;
                b.temperature += temp;
                if let Some(sh) = s.physics.shear {
                    // P*_ab = ⟨c_a c_b⟩/T (m = 1) and a* = a/ν₀(T), sample by sample.
                    let p = |k: usize| t.stress[k] / (n * temp);
                    (b.pressure_xx, b.pressure_yy) = (b.pressure_xx + p(0), b.pressure_yy + p(1));
                    (b.pressure_zz, b.pressure_xy) = (b.pressure_zz + p(2), b.pressure_xy + p(3));
                    b.reduced_shear_rate += sh.reduced_rate(s.physics.dimension, temp);
                    // K_a = ⟨c_a⁴⟩/(3⟨c_a²⟩²) − 1, sample by sample.
                    let k = |a: usize| t.axis4[a] * n / (3.0 * t.stress[a] * t.stress[a]) - 1.0;
                    (b.cumulant_x, b.cumulant_y) = (b.cumulant_x + k(0), b.cumulant_y + k(1));
                    if s.physics.dimension == Dimension::Three {
                        b.cumulant_z += k(2);
                    }
                }
                if let Some(m) = &mix {
                    for (q, k) in b.species.chunks_exact_mut(3).zip(&m.species) {
                        // A cooling gas's moments in units of the species' own 2T_k.
                        let u = if self.cooling { 1.0 / (2.0 * k[0]) } else { 1.0 };
                        q[0] += k[0];
                        q[1] += k[1] * u;
                        q[2] += k[2] * u * u;
                    }
                    for (q, c) in b.pair_collisions.iter_mut().zip(&t.counters.pair_collisions) {
                        *q += *c as f64;
                    }
                    for (q, e) in b.species_energy.iter_mut().zip(&t.counters.species_energy) {
                        *q += e;
                    }
                }
                let c = &t.counters;
                b.loss += c.loss;
                b.energy_time += c.energy_time;
                b.energy_speed_time += c.energy_speed_time;
                b.collisions += c.collisions as f64;
                b.speed_time += c.speed_time;
                for (q, m) in b.modes.iter_mut().zip(&modes) {
                    *q += m;
                }
                b.add_cells(&t.cells);
                for (q, c) in b.cell_species.iter_mut().zip(&t.cell_species) {
                    *q += c;
                }
                for (q, c) in b.velocity_pdf.iter_mut().zip(&t.velocity_pdf) {
                    *q += c;
                }
                if let Some(g) = &grid {
                    Grid::add(b, g);
                }
                if let (Some(r), Some(t_rot)) = (s.physics.roughness, t_rot) {
                    // A cooling run's spin moments in units of T_rot/κ.
                    let rs = if self.cooling { r.inertia / t_rot } else { 1.0 };
                    b.rot_temperature += t_rot;
                    b.temperature_ratio += t_rot / temp;
                    b.s2 += t.spin.s2 / n * rs;
                    b.s4 += t.spin.s4 / n * rs * rs;
                    b.c2s2 += t.spin.c2s2 / n * rs * scale;
                    b.rot_loss += c.rot_loss;
                    b.rot_energy_time += c.rot_energy_time;
                }
            }
            if let Some(g) = grid {
                rec.grid.push(g);
            }
        }
        self.times.push((step, phase));
        if phase == Phase::Sample {
            self.sample_index += 1;
        }
    }

    /// The time series: ensemble statistics at each sample time, summed over
    /// the trajectories in ensemble order.
    pub fn rows(&self) -> Vec<SeriesRow> {
        let n = self.s.physics.particles as f64;
        let e_h = self.s.physics.dimension.energy_per_temperature() * self.s.observation.reference.temperature;
        let kurtosis = self.s.physics.dimension.kurtosis_normalisation();
        let nt = self.records.len() as f64;
        let spread = |s: f64, s2: f64| -> Estimate {
            let m = s / nt;
            let var = if nt > 1.0 { (s2 / nt - m * m).max(0.0) * nt / (nt - 1.0) } else { f64::NAN };
            Estimate::new(m, (var / nt).sqrt())
        };
        let mut cumulative = vec![0u64; self.records.len()];
        let mut rows = Vec::with_capacity(self.times.len());
        for (k, &(step, phase)) in self.times.iter().enumerate() {
            let (mut se, mut se2, mut st, mut st2, mut c2, mut c4, mut w1, mut pmax) =
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0f64);
            for (r, c) in self.records.iter().zip(cumulative.iter_mut()) {
                let p = &r.points[k];
                pmax = pmax.max(p.momentum);
                se += p.energy;
                se2 += p.energy * p.energy;
                st += p.temperature;
                st2 += p.temperature * p.temperature;
                c2 += p.c2;
                c4 += p.c4;
                w1 += p.mode1;
                *c += p.collisions;
            }
            let energy = spread(se, se2);
            let cpp = 2.0 * cumulative.iter().sum::<u64>() as f64 / (n * nt);
            let ratio = if self.s.physics.roughness.is_some() {
                let (s1, s2) = self.records.iter().fold((0.0, 0.0), |(a, b), r| {
                    let x = r.temperature_ratios[k];
                    (a + x, b + x * x)
                });
                spread(s1, s2)
            } else {
                Estimate::new(f64::NAN, f64::NAN)
            };
            rows.push(SeriesRow {
                step,
                time: step as f64 * self.s.dynamics.time_step,
                phase,
                collisions_per_particle: cpp,
                energy_per_particle: energy,
                temperature: spread(st, st2),
                epsilon: Estimate::new(energy.mean / e_h - 1.0, energy.stderr / e_h),
                a2: if self.s.observation.moments { kurtosis * c4 * nt / (c2 * c2) - 1.0 } else { f64::NAN },
                mode1_power: if self.s.observation.modes > 0 { w1 / nt } else { f64::NAN },
                max_momentum: pmax,
                temperature_ratio: ratio,
            });
        }
        rows
    }

    /// A box's grid time series (grid.csv): a header and, per sample, the
    /// ensemble means of the cluster statistics and of every mode power.
    /// None for other domains.
    pub fn grid_rows(&self) -> Option<GridSeries> {
        if !self.grid.is_on() {
            return None;
        }
        let mut header: Vec<String> =
            ["step", "time", "phase", "flow_fraction", "enstrophy", "density_variance", "largest_cluster"]
                .map(String::from)
                .to_vec();
        for m in &self.grid.modes {
            header.extend(self.grid.field_names().iter().map(|f| format!("{}_{f}", m.name())));
        }
        let nt = self.records.len() as f64;
        let rows = (self.times.iter().enumerate())
            .map(|(k, &(step, phase))| {
                let mean = |f: &dyn Fn(&GridPoint) -> f64| self.records.iter().map(|r| f(&r.grid[k])).sum::<f64>() / nt;
                let mut row = vec![
                    step.to_string(),
                    (step as f64 * self.s.dynamics.time_step).to_string(),
                    format!("{phase:?}").to_lowercase(),
                ];
                row.extend(
                    [
                        mean(&|g| g.flow_fraction),
                        mean(&|g| g.enstrophy),
                        mean(&|g| g.density_variance),
                        mean(&|g| g.largest_cluster),
                    ]
                    .map(|x| x.to_string()),
                );
                row.extend((0..self.grid.fields * self.grid.modes.len()).map(|q| mean(&|g| g.powers[q]).to_string()));
                row
            })
            .collect();
        Some(GridSeries { header, rows, snapshots: self.snapshots.clone() })
    }

    /// A trajectory's points in the sampling window, with their steps.
    fn window<'a>(&'a self, r: &'a TrajectoryRecord) -> impl Iterator<Item = (u64, &'a Point)> + 'a {
        (self.times.iter().zip(&r.points)).filter(|(t, _)| t.1 == Phase::Sample).map(|(t, p)| (t.0, p))
    }

    /// The counters of all trajectories, summed in ensemble order.
    fn totals(&self) -> Counters {
        let mut all = Counters::default();
        for r in &self.records {
            all.add(&r.totals);
        }
        all
    }

    /// Largest |P|/(N v_T) of any trajectory at any sample.
    fn max_momentum(&self) -> f64 {
        self.records.iter().flat_map(|r| &r.points).fold(0.0, |m, p| m.max(p.momentum))
    }

    fn tau_theory(&self) -> Option<f64> {
        let s = &self.s;
        (s.domain.has_positions() && !self.cooling && s.physics.alpha < 1.0)
            .then(|| s.hcs().energy_relaxation_time(s.domain.length()))
            .flatten()
    }

    /// Collisions counted so far (all trajectories).
    pub fn total_collisions(&self) -> u64 {
        self.records.iter().map(|r| r.totals.collisions).sum()
    }

    /// The steady-state results from the samples recorded so far.
    pub fn results(&self) -> Results {
        let s = &self.s;
        let n = s.physics.particles as f64;
        let mut warnings = Vec::new();
        let blocks: Vec<BlockSums> =
            self.records.iter().flat_map(|r| &r.blocks).filter(|b| b.samples > 0.0).cloned().collect();
        let totals = self.totals();
        let max_momentum = self.max_momentum();
        let mut obs = BTreeMap::new();
        let mut put = |name: Observable, e: Estimate| {
            obs.insert(name.name().to_string(), e);
        };
        let samples = blocks.iter().map(|b| b.samples).sum::<f64>() as u64;
        // The temperature series carries the energy's correlations (T = 2E/3N
        // up to the round-off momentum); 64 trajectories are plenty for τ.
        let t_series: Vec<Vec<f64>> =
            self.records.iter().take(64).map(|r| self.window(r).map(|(_, p)| p.temperature).collect()).collect();
        let t_refs: Vec<&[f64]> = t_series.iter().map(|v| v.as_slice()).collect();
        let tau = stats::integrated_autocorrelation(&t_refs);
        let ensemble = s.execution.ensemble_trajectories > 1;
        if blocks.is_empty() {
            let first = (s.schedule.equilibrate_steps + s.schedule.sample_every).min(s.total_steps());
            warnings.push(format!(
                "nothing sampled yet: the sampling window starts after step {} and its first sample comes at step {first}; run (or resume) past it for results",
                s.schedule.equilibrate_steps
            ));
        } else if blocks.len() < 5 && ensemble {
            warnings.push(format!(
                "only {} trajectories: their spread makes a poor error bar (the error of the error is about 1/sqrt(2(n-1)) = {:.0} %); use 8 or more",
                blocks.len(),
                100.0 / (2.0 * (blocks.len() as f64 - 1.0).max(1.0)).sqrt()
            ));
        }
        let error_method = if ensemble {
            format!("jackknife over {} independent trajectories", blocks.len())
        } else {
            let per_batch = samples as f64 / blocks.len().max(1) as f64;
            match tau {
                Some(t) if per_batch < 5.0 * t => warnings.push(format!(
                    "one trajectory: batches of {per_batch:.0} samples are shorter than 5 correlation times ({t:.1} samples); error bars are underestimated: sample longer or use more trajectories"
                )),
                None => warnings.push(
                    "one trajectory: the energy correlation time could not be measured (series too short); error bars are unreliable".into(),
                ),
                _ => {}
            }
            format!("jackknife over {} batches of one trajectory (batch means)", blocks.len())
        };
        if blocks.is_empty() {
            return Results {
                samples: 0,
                observables: obs,
                modes: Vec::new(),
                species: Vec::new(),
                grid_modes: Vec::new(),
                profiles: Vec::new(),
                haff: None,
                energy_correlation_samples: tau,
                energy_correlation_time: None,
                energy_relaxation_time_theory: self.tau_theory(),
                error_method,
                blocks: 0,
                max_momentum,
                collisions_per_particle: 0.0,
                totals,
                stationarity: None,
                energy_pdf: None,
                velocity_pdf: None,
                theory: self.theory(),
                warnings,
            };
        }

        // Energy averages need a stationary state: not for a cooling run.
        if !self.cooling {
            self.put_energy_observables(&blocks, &mut put);
        }
        if s.observation.moments {
            if !self.cooling {
                put(Observable::C2, stats::jackknife(&blocks, |b| b.c2 / b.samples));
            }
            let kurtosis = s.physics.dimension.kurtosis_normalisation();
            put(Observable::A2, stats::jackknife(&blocks, |b| kurtosis * b.c4 * b.samples / (b.c2 * b.c2) - 1.0));
        }

        if !self.cooling {
            // Steady state: collisional loss balances the injection, ζ = 2γ.
            put(Observable::Zeta, stats::jackknife(&blocks, |b| b.loss / b.energy_time));
        }
        put(Observable::ZetaStar, stats::jackknife(&blocks, |b| b.loss / b.energy_speed_time));
        if s.physics.roughness.is_some() {
            self.put_rough_observables(&blocks, &mut put);
        }
        if s.physics.mixture.is_some() {
            put(Observable::TemperatureRatio, stats::jackknife(&blocks, |b| b.species[0] / b.species[3]));
        }
        put(Observable::CollisionFrequency, stats::jackknife(&blocks, |b| 2.0 * b.collisions / (n * b.speed_time)));
        if s.physics.shear.is_some() {
            put_shear_observables(s.physics.dimension, &blocks, &mut put);
        }
        let per_traj = s.execution.trajectories as f64;
        // Collisions per particle and trajectory: the mean per block times
        // the blocks per trajectory. (The jackknife of the plain sum over
        // blocks underestimated its error by (B − 1)/B: the sum without a
        // block is smaller, not just different.)
        let per_block = blocks.len() as f64 / per_traj;
        put(
            Observable::CollisionsPerParticleSampled,
            stats::jackknife(&blocks, |b| 2.0 * b.collisions / (n * b.blocks) * per_block),
        );

        let species = s.physics.mixture.as_ref().map_or_else(Vec::new, |m| species_results(s, m, &blocks));
        let modes = if self.grid.is_on() { Vec::new() } else { self.modes.results(s, &blocks) };
        let profiles = if s.observation.profiles { fields::profiles(s, &blocks) } else { Vec::new() };
        let grid_modes = if self.grid.is_on() {
            put(Observable::FlowEnergyFraction, stats::jackknife(&blocks, |b| b.flow_fraction / b.samples));
            put(Observable::Enstrophy, stats::jackknife(&blocks, |b| b.enstrophy / b.samples));
            put(Observable::DensityVariance, stats::jackknife(&blocks, |b| b.density_variance / b.samples));
            put(Observable::LargestCluster, stats::jackknife(&blocks, |b| b.largest_cluster / b.samples));
            if let Some(m) = &s.physics.mixture {
                put(Observable::SegregationIndex, stats::jackknife(&blocks, |b| b.segregation / b.samples));
                // Only where every block saw a dense cell (the ratio is undefined otherwise).
                if blocks.iter().all(|b| b.dense_particles > 0.0) {
                    let x0 = m.fractions()[0];
                    put(
                        Observable::ClusterComposition,
                        stats::jackknife(&blocks, |b| b.dense_first_species / b.dense_particles / x0),
                    );
                }
            }
            let dt = s.dynamics.time_step;
            let series: Vec<Vec<(f64, &GridPoint)>> = (self.records.iter())
                .map(|r| {
                    (self.times.iter().zip(&r.grid))
                        .filter(|(t, _)| t.1 == Phase::Sample)
                        .map(|(t, g)| (t.0 as f64 * dt, g))
                        .collect()
                })
                .collect();
            self.grid.results(s, &blocks, &series)
        } else {
            Vec::new()
        };

        let haff = self
            .cooling
            .then(|| {
                let series: Vec<Vec<(f64, f64)>> = (self.records.iter())
                    .map(|r| self.window(r).map(|(k, p)| (k as f64 * s.dynamics.time_step, p.temperature)).collect())
                    .collect();
                haff_fit(&series)
            })
            .flatten();
        if let Some(h) = &haff {
            put(Observable::HaffZetaStar, h.zeta_star);
        }
        if totals.gmax_raises > 0 {
            warnings.push(format!(
                "{} candidate pairs exceeded their layer's running g_max (raised; each such pair is accepted with probability 1)",
                totals.gmax_raises
            ));
        }
        if totals.multi_layer_crossings > 0 {
            warnings.push(format!(
                "{} particle moves crossed more than one layer in one step (binned correctly; lower time_step if this is not rare)",
                totals.multi_layer_crossings
            ));
        }
        let stationarity = (!self.cooling).then(|| self.stationarity()).flatten();
        // Only when asked: the histogram is the one piece of work it costs
        // (E is reduced at every sample anyway).
        let energy_pdf = (s.observation.energy_pdf && !self.cooling).then(|| self.energy_pdf()).flatten();
        let velocity_pdf = s.observation.velocity_pdf.then(|| {
            let sums: Vec<Vec<f64>> = blocks.iter().map(|b| b.velocity_pdf.clone()).collect();
            crate::velocity_pdf::velocity_pdf(s.physics.dimension, &sums)
        });
        if let Some(st) = &stationarity {
            if st.unstable {
                warnings.push(format!(
                    "the k_min transverse mode grows x{:.2} across the sampling window ({:.1} sigma): velocity vortices (L_x beyond L_c); this is not a steady state and its averages mean nothing",
                    st.mode_growth_ratio.unwrap_or(f64::NAN),
                    st.mode_growth_z.unwrap_or(f64::NAN)
                ));
            } else if !st.stationary {
                warnings.push(format!(
                    "the energy drifts between the halves of the sampling window ({:.1} sigma): not stationary; equilibrate longer (several tau_E = 1/(2 zeta* dL))",
                    st.energy_drift_z
                ));
            }
        }
        Results {
            samples,
            observables: obs,
            modes,
            species,
            grid_modes,
            profiles,
            haff,
            stationarity,
            energy_correlation_samples: tau,
            energy_correlation_time: tau.map(|t| t * (self.s.schedule.sample_every as f64) * self.s.dynamics.time_step),
            energy_relaxation_time_theory: self.tau_theory(),
            error_method,
            blocks: blocks.len(),
            max_momentum,
            collisions_per_particle: 2.0 * totals.collisions as f64 / (n * per_traj),
            totals,
            energy_pdf,
            velocity_pdf: velocity_pdf.flatten(),
            theory: self.theory(),
            warnings,
        }
    }

    /// Rough spheres: T_rot, T_rot/T_tr, a2_rot, the spin–velocity
    /// correlation, ζ_rot and ζ_rot/ζ_tr.
    fn put_rough_observables(&self, blocks: &[BlockSums], put: &mut impl FnMut(Observable, Estimate)) {
        if !self.cooling {
            put(Observable::RotationalTemperature, stats::jackknife(blocks, |b| b.rot_temperature / b.samples));
        }
        put(Observable::TemperatureRatio, stats::jackknife(blocks, |b| b.temperature_ratio / b.samples));
        put(Observable::A2Rot, stats::jackknife(blocks, |b| 0.6 * b.s4 * b.samples / (b.s2 * b.s2) - 1.0));
        if self.s.observation.moments {
            put(
                Observable::SpinVelocityCorrelation,
                stats::jackknife(blocks, |b| b.c2s2 * b.samples / (b.c2 * b.s2) - 1.0),
            );
        }
        put(Observable::ZetaRot, stats::jackknife(blocks, |b| b.rot_loss / b.rot_energy_time));
        put(
            Observable::ZetaRatio,
            stats::jackknife(blocks, |b| (b.rot_loss / b.rot_energy_time) / (b.loss / b.energy_time)),
        );
    }

    /// The theory's values of the effects' observables: for rough spheres
    /// the Maxwellian T_rot/T_tr of the HCS and ζ_rot/ζ_tr = 1 (free or
    /// steady cooling only); for the white-noise thermostat (smooth spheres)
    /// the steady temperature and the first-Sonine a2.
    pub fn theory(&self) -> BTreeMap<String, f64> {
        effect_theory(&self.s)
    }

    /// The energies per particle of the sampling window in independent
    /// blocks (each trajectory's, or the batches of a lone one) and their
    /// scaled distribution.
    fn energy_pdf(&self) -> Option<crate::pdf::EnergyPdf> {
        let window = |r: &TrajectoryRecord| -> Vec<f64> { self.window(r).map(|(_, p)| p.energy).collect() };
        let blocks: Vec<Vec<f64>> = if self.s.execution.ensemble_trajectories > 1 {
            self.records.iter().map(window).collect()
        } else {
            let all = window(self.records.first()?);
            let per = all.len().div_ceil(SINGLE_TRAJECTORY_BATCHES).max(1);
            all.chunks(per).map(|c| c.to_vec()).collect()
        };
        crate::pdf::energy_pdf(&blocks)
    }

    /// Compares the two halves of the sampling window.
    fn stationarity(&self) -> Option<Stationarity> {
        let (e1, e2, m1, m2, paired): (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, bool) = if self
            .s
            .execution
            .ensemble_trajectories
            > 1
        {
            let ok: Vec<&[Half; 2]> =
                self.records.iter().map(|r| &r.halves).filter(|h| h[0].samples > 0.0 && h[1].samples > 0.0).collect();
            let e = |k: usize| ok.iter().map(|h| h[k].energy / h[k].samples).collect::<Vec<f64>>();
            let m = |k: usize| ok.iter().map(|h| h[k].mode1 / h[k].samples).collect::<Vec<f64>>();
            (e(0), e(1), m(0), m(1), true)
        } else {
            let b: Vec<&BlockSums> = self.records.iter().flat_map(|r| &r.blocks).filter(|b| b.samples > 0.0).collect();
            let h = b.len() / 2;
            let energy = |b: &BlockSums| b.energy;
            let mode1 = |b: &BlockSums| if self.s.observation.modes > 0 { b.modes[0] } else { b.energy };
            let f = |r: &[&BlockSums], x: &dyn Fn(&BlockSums) -> f64| {
                r.iter().map(|b| x(b) / b.samples).collect::<Vec<f64>>()
            };
            (f(&b[..h], &energy), f(&b[h..], &energy), f(&b[..h], &mode1), f(&b[h..], &mode1), false)
        };
        if e1.len() < 2 || e2.len() < 2 {
            return None;
        }
        let (_, ez) = half_difference(&e1, &e2, paired);
        let (ratio, mz) = if self.s.observation.modes > 0 {
            let (_, z) = half_difference(&m1, &m2, paired);
            (Some(stats::mean(&m2) / stats::mean(&m1)), Some(z))
        } else {
            (None, None)
        };
        let unstable = ratio.is_some_and(|r| r > GROWTH_RATIO) && mz.is_some_and(|z| z > DRIFT_Z);
        Some(Stationarity {
            energy_drift_z: ez,
            mode_growth_ratio: ratio,
            mode_growth_z: mz,
            unstable,
            stationary: !unstable && ez.abs() < DRIFT_Z,
        })
    }

    /// ⟨e⟩, T, ε (with the reference's error), σ_E² and N σ_E².
    fn put_energy_observables(&self, blocks: &[BlockSums], put: &mut impl FnMut(Observable, Estimate)) {
        let s = &self.s;
        let n = s.physics.particles as f64;
        let e = stats::jackknife(blocks, |b| b.energy / b.samples);
        put(Observable::EnergyPerParticle, e);
        put(Observable::Temperature, stats::jackknife(blocks, |b| b.temperature / b.samples));
        let th = s.observation.reference.temperature;
        let e_h = s.physics.dimension.energy_per_temperature() * th;
        let eps = e.mean / e_h - 1.0;
        let eps_err = ((e.stderr / e_h).powi(2) + ((1.0 + eps) * s.observation.reference.stderr / th).powi(2)).sqrt();
        put(Observable::Epsilon, Estimate::new(eps, eps_err));
        let sigma = stats::jackknife(blocks, |b| {
            let m = b.energy / b.samples;
            (b.energy2 / b.samples - m * m) / (m * m)
        });
        put(Observable::SigmaE2, sigma);
        put(Observable::NSigmaE2, Estimate::new(n * sigma.mean, n * sigma.stderr));
    }
}

/// A sheared gas's observables (docs/method.md §13) from the block sums:
/// a*, the stresses P*_ab and their differences, η* = −P*_xy/a*, ζ/ν₀ =
/// 2η̂₀ Σloss/Σ E v_T Δs (ν₀ = v_T/(2η̂₀)) and the energy balance
/// 2a*(−P*_xy)/(dζ/ν₀) − 1.
fn put_shear_observables(d: Dimension, blocks: &[BlockSums], put: &mut impl FnMut(Observable, Estimate)) {
    let mean = |f: fn(&BlockSums) -> f64| stats::jackknife(blocks, move |b| f(b) / b.samples);
    put(Observable::ReducedShearRate, mean(|b| b.reduced_shear_rate));
    put(Observable::PressureXx, mean(|b| b.pressure_xx));
    put(Observable::PressureYy, mean(|b| b.pressure_yy));
    put(Observable::PressureXy, mean(|b| b.pressure_xy));
    put(Observable::NormalStressDifference, mean(|b| b.pressure_xx - b.pressure_yy));
    if d == Dimension::Three {
        put(Observable::PressureZz, mean(|b| b.pressure_zz));
        put(Observable::SecondNormalStressDifference, mean(|b| b.pressure_yy - b.pressure_zz));
        put(Observable::CumulantZ, mean(|b| b.cumulant_z));
    }
    put(Observable::CumulantX, mean(|b| b.cumulant_x));
    put(Observable::CumulantY, mean(|b| b.cumulant_y));
    put(Observable::ReducedViscosity, stats::jackknife(blocks, |b| -b.pressure_xy / b.reduced_shear_rate));
    let eta = d.eta0();
    put(Observable::ShearCoolingRate, stats::jackknife(blocks, |b| 2.0 * eta * b.loss / b.energy_speed_time));
    put(
        Observable::ShearEnergyBalance,
        stats::jackknife(blocks, |b| {
            let heating = 2.0 * (b.reduced_shear_rate / b.samples) * (-b.pressure_xy / b.samples);
            heating / (d.real() * 2.0 * eta * b.loss / b.energy_speed_time) - 1.0
        }),
    );
}

/// Fits T^{-1/2} linearly in t per trajectory over the sampling window.
fn haff_fit(series: &[Vec<(f64, f64)>]) -> Option<HaffFit> {
    let slopes: Vec<f64> = series
        .iter()
        .filter(|v| v.len() >= 3)
        .map(|v| {
            let x: Vec<f64> = v.iter().map(|p| p.0).collect();
            let y: Vec<f64> = v.iter().map(|p| p.1.powf(-0.5)).collect();
            Line::fit(&x, &y, &vec![1.0; x.len()]).map_or(f64::NAN, |l| l.b)
        })
        .collect();
    if slopes.is_empty() {
        return None;
    }
    let Estimate { mean: m, stderr: se } = stats::mean_and_error(&slopes);
    // Ensemble-mean T(t) against the Haff law fitted to it.
    let len = series.iter().map(|v| v.len()).min()?;
    let nt = series.len() as f64;
    let t: Vec<f64> = (0..len).map(|i| series[0][i].0).collect();
    let mean_t: Vec<f64> = (0..len).map(|i| series.iter().map(|v| v[i].1).sum::<f64>() / nt).collect();
    let y: Vec<f64> = mean_t.iter().map(|v| v.powf(-0.5)).collect();
    // The relative error of T is about the same at every time, so that of
    // y = T^{-1/2} grows as y: weighted so, the law is fitted to the whole
    // window, not to its noisy cold end (which, unweighted, tilts the line
    // and puts a spurious deviation of several per cent at the start).
    let sigma: Vec<f64> = y.clone();
    let Line { a, b, .. } = Line::fit(&t, &y, &sigma)?;
    let dev = t
        .iter()
        .zip(&mean_t)
        .map(|(ti, ti_t)| {
            let haff = (a + b * ti).powi(-2);
            ((ti_t - haff) / haff).abs()
        })
        .fold(0.0, f64::max);
    Some(HaffFit {
        zeta_star: Estimate::new(m * std::f64::consts::SQRT_2, se * std::f64::consts::SQRT_2),
        max_relative_deviation: dev,
    })
}

/// One species of a mixture in the results.
#[derive(Clone, Debug, Serialize)]
pub struct SpeciesResult {
    pub name: String,
    pub mass: f64,
    pub diameter: f64,
    pub particles: u32,
    /// T_k (stationary states; NaN in a cooling run).
    pub temperature: Estimate,
    /// T_k/T, T the mixture's.
    pub temperature_over_mixture: Estimate,
    /// a2_k = (d/(d + 2))⟨v⁴⟩_k/⟨v²⟩_k² − 1.
    pub a2: Estimate,
    /// T_k/T of the Maxwellian theory (docs/method.md §12): the HCS, or
    /// the white-noise steady state.
    pub theory_temperature_over_mixture: f64,
    /// T_k/T and a2_k of the first Sonine approximation of the HCS, or of
    /// the white-noise steady state (docs/method.md §12; None where its
    /// iteration did not converge, and in summaries written before).
    pub first_sonine_temperature_over_mixture: Option<f64>,
    pub first_sonine_a2: Option<f64>,
    /// ζ_k* = ζ_k/√(2T), from the species' energy change in collisions:
    /// −Σ ΔE_k / (r_k Σ E v_T Δs), r_k = x_k Σ T_k/Σ T its share of E
    /// (equal for every species in the HCS).
    pub cooling_rate: Estimate,
    /// ζ_k* of the Maxwellian theory at its T_k.
    pub theory_cooling_rate: f64,
    /// ν_k* = ν_k/√(2T): collisions per particle of this species and unit time.
    pub collision_frequency: Estimate,
    pub theory_collision_frequency: f64,
    /// ν_kl* with each partner species l, in the scene's order.
    pub partners: Vec<PartnerResult>,
}

/// Species k's collisions with partner species l.
#[derive(Clone, Debug, Serialize)]
pub struct PartnerResult {
    pub name: String,
    /// ν_kl* = ν_kl/√(2T): collisions per particle of k with particles of l.
    pub collision_frequency: Estimate,
    pub theory_collision_frequency: f64,
}

/// A mixture's sample reduced: per species (T_k, ⟨w²⟩_k, ⟨w⁴⟩_k), the
/// physical |P|² = |Σ m v|² and the total mass.
struct MixtureSample {
    species: Vec<[f64; 3]>,
    p2: f64,
    mass: f64,
}

/// With the stored w = √m v: P = Σ_k √m_k Σ w, V = P/M, and
/// T_k = Σ (w − √m_k V)²/(d N_k) (the peculiar velocities about the mixture's
/// centre of mass).
fn mixture_sample(m: &crate::species::Mixture, d: crate::dimension::Dimension, t: &TrajSample) -> MixtureSample {
    let root = m.sqrt_masses();
    let mass = m.total_mass();
    let mut p = [0.0; 3];
    for (q, r) in t.species.iter().zip(&root) {
        (0..3).for_each(|c| p[c] += r * q.w[c]);
    }
    let v = p.map(|x| x / mass);
    let species = (t.species.iter().zip(&root))
        .map(|(q, r)| {
            let vw: f64 = (0..3).map(|c| v[c] * q.w[c]).sum();
            let v2: f64 = v.iter().map(|x| x * x).sum();
            let peculiar = q.w2 - 2.0 * r * vw + q.count * r * r * v2;
            [peculiar / (d.real() * q.count), q.w2 / q.count, q.w4 / q.count]
        })
        .collect();
    MixtureSample { species, p2: p.iter().map(|x| x * x).sum(), mass }
}

/// Each species' T_k, T_k/T and a2_k from the blocks, by the jackknife.
fn species_results(s: &Setup, m: &crate::species::Mixture, blocks: &[BlockSums]) -> Vec<SpeciesResult> {
    let d = s.physics.dimension;
    let th = theory::MixtureTheory::new(m, d);
    let theory = th.temperature_ratios(s.physics.thermostat.map(|w| w.strength));
    let kurtosis = d.kurtosis_normalisation();
    let cooling = !s.is_stationary();
    // The rates at T = 1/2 are the reduced ones (v_T = 1).
    let t_half: Vec<f64> = theory.iter().map(|t| 0.5 * t).collect();
    let zeta = th.cooling_rates(&t_half);
    let sonine = match s.physics.thermostat {
        Some(w) => th.white_noise_first_sonine(w.strength),
        None => th.first_sonine(),
    };
    let (kinds, x) = (m.len(), m.fractions());
    // ν_kl* = C_kl (1 + δ_kl) / (N_k Σ v_T Δs).
    let nu = |b: &BlockSums, k: usize, l: usize| {
        let both = if k == l { 2.0 } else { 1.0 };
        both * b.pair_collisions[k.min(l) * kinds + k.max(l)] / (m.species[k].particles as f64 * b.speed_time)
    };
    (m.species.iter().enumerate())
        .map(|(k, sp)| SpeciesResult {
            name: sp.name.clone(),
            mass: sp.mass,
            diameter: sp.diameter,
            particles: sp.particles,
            temperature: if cooling {
                Estimate::new(f64::NAN, f64::NAN)
            } else {
                stats::jackknife(blocks, |b| b.species[3 * k] / b.samples)
            },
            temperature_over_mixture: stats::jackknife(blocks, |b| b.species[3 * k] / b.temperature),
            a2: stats::jackknife(blocks, |b| {
                kurtosis * b.species[3 * k + 2] * b.samples / (b.species[3 * k + 1] * b.species[3 * k + 1]) - 1.0
            }),
            theory_temperature_over_mixture: theory[k],
            first_sonine_temperature_over_mixture: sonine.converged.then(|| sonine.temperatures[k]),
            first_sonine_a2: sonine.converged.then(|| sonine.a2[k]),
            cooling_rate: stats::jackknife(blocks, |b| {
                -b.species_energy[k] * b.temperature / (x[k] * b.species[3 * k] * b.energy_speed_time)
            }),
            theory_cooling_rate: zeta[k],
            collision_frequency: stats::jackknife(blocks, |b| (0..kinds).map(|l| nu(b, k, l)).sum()),
            theory_collision_frequency: th.collision_frequencies(&t_half)[k],
            partners: (m.species.iter().enumerate())
                .map(|(l, p)| PartnerResult {
                    name: p.name.clone(),
                    collision_frequency: stats::jackknife(blocks, |b| nu(b, k, l)),
                    theory_collision_frequency: th.pair_collision_frequency(k, l, &t_half),
                })
                .collect(),
        })
        .collect()
}

/// The theory the effects of a scene are compared with (docs/method.md §8,
/// §9): rough spheres' Maxwellian T_rot/T_tr and ζ_rot/ζ_tr = 1; the
/// white-noise steady T and a2. Empty for a smooth undriven gas (its
/// first-Sonine values are in [`theory_references`]) and for a rough,
/// driven one (no theory here).
pub fn effect_theory(s: &Setup) -> BTreeMap<String, f64> {
    if let Some(sh) = s.physics.shear {
        return shear_theory(s.physics.alpha, s.physics.dimension, sh.rate);
    }
    let mut t = BTreeMap::new();
    if let Some(m) = &s.physics.mixture {
        let th = theory::MixtureTheory::new(m, s.physics.dimension);
        if let Some(w) = s.physics.thermostat {
            // The white-noise steady state (equal force variance), and in
            // the first Sonine approximation (§12).
            let temps = th.white_noise(w.strength).0;
            let mixture: f64 = temps.iter().zip(m.fractions()).map(|(t, x)| t * x).sum();
            t.insert(Observable::TemperatureRatio.name().into(), temps[0] / temps[1]);
            t.insert(Observable::Temperature.name().into(), mixture);
            let f = th.white_noise_first_sonine(w.strength);
            if f.converged {
                t.insert(format!("{}_first_sonine", Observable::TemperatureRatio.name()), f.temperature_ratio);
                t.insert(format!("{}_first_sonine", Observable::Temperature.name()), f.temperature.unwrap_or(f64::NAN));
                t.insert(format!("{}_first_sonine", Observable::ZetaStar.name()), f.zeta_star);
            }
            return t;
        }
        let h = th.hcs();
        t.insert(Observable::TemperatureRatio.name().into(), h.temperature_ratio);
        t.insert(Observable::ZetaStar.name().into(), h.zeta_star);
        // The first Sonine approximation beside the Maxwellian (§12).
        let f = th.first_sonine();
        if f.converged {
            t.insert(format!("{}_first_sonine", Observable::TemperatureRatio.name()), f.temperature_ratio);
            t.insert(format!("{}_first_sonine", Observable::ZetaStar.name()), f.zeta_star);
        }
        t.insert(Observable::CollisionFrequency.name().into(), h.collision_frequency);
        return t;
    }
    match (s.rough(), s.physics.thermostat) {
        (Some(r), None) => {
            t.insert(Observable::TemperatureRatio.name().into(), r.temperature_ratio());
            t.insert(Observable::ZetaRatio.name().into(), 1.0);
        }
        (None, Some(th)) => {
            let hcs = theory::Hcs::new(s.physics.alpha, s.physics.dimension);
            t.insert("temperature".into(), hcs.white_noise_temperature(th.strength, s.physics.particles as f64));
            t.insert(Observable::A2.name().into(), hcs.a2_white_noise());
        }
        _ => {}
    }
    t
}

/// A sheared gas's linear-Grad values (docs/method.md §13): a*, η*, the
/// stresses, ζ/ν₀, the balance 0 and the steady temperature.
fn shear_theory(alpha: f64, d: Dimension, rate: f64) -> BTreeMap<String, f64> {
    let g = crate::shear::ShearTheory::grad(alpha, d);
    let mut t = vec![
        (Observable::ReducedShearRate, g.reduced_rate),
        (Observable::ReducedViscosity, g.viscosity),
        (Observable::PressureXx, g.pressure_xx),
        (Observable::PressureYy, g.pressure_yy),
        (Observable::PressureXy, g.pressure_xy),
        (Observable::NormalStressDifference, g.pressure_xx - g.pressure_yy),
        (Observable::ShearCoolingRate, g.cooling_rate),
        (Observable::ShearEnergyBalance, 0.0),
        (Observable::Temperature, g.steady_temperature(rate)),
    ];
    if d == Dimension::Three {
        t.extend([(Observable::PressureZz, g.pressure_zz), (Observable::SecondNormalStressDifference, 0.0)]);
    }
    t.into_iter().map(|(o, v)| (o.name().to_string(), v)).collect()
}

/// Every theory value a scene's observables can be compared with: those of
/// its effects ([`effect_theory`]) or, for a smooth undriven gas, the
/// first-Sonine a2, ζ*, ν* (times (N − 1)/N, the pairs of N particles) and
/// T_h = 1/2 (docs/method.md §5). A rough or driven gas gets none of the
/// smooth HCS values: they are not its theory.
pub fn theory_references(s: &Setup) -> BTreeMap<String, f64> {
    if s.rough().is_some() || s.physics.thermostat.is_some() || s.physics.shear.is_some() {
        return effect_theory(s);
    }
    if s.physics.mixture.is_some() {
        let mut t = effect_theory(s);
        t.insert(Observable::Temperature.name().into(), 0.5);
        return t;
    }
    let (n, hcs) = (s.physics.particles as f64, s.hcs());
    [
        (Observable::A2, hcs.a2()),
        (Observable::ZetaStar, hcs.zeta_star()),
        (Observable::CollisionFrequency, hcs.collision_frequency() * (n - 1.0) / n),
        (Observable::Temperature, 0.5),
    ]
    .into_iter()
    .map(|(o, v)| (o.name().to_string(), v))
    .collect()
}
