//! `granwgpu reproduce`: the paper's size sweeps, fits, Table 1 and Figures 1–5.
//!
//! For each α, sizes L_x = r L_c(α), rounded to whole layers (a ratio that
//! rounds to an earlier one's L_x is run once), are run in increasing order. Each size is a
//! layered steady-state run plus its homogeneous reference: one cell with the
//! SAME N, Δs, splitting and collision normalisation (docs/method.md §4). A size is
//!
//! - *unstable* when the k_min transverse mode power grows across the sampling
//!   window ([`crate::observe::Stationarity`]): vortices form; the series
//!   stops there and the size stays out of the fits;
//! - *not stationary* when the energy drifts across the window: it is
//!   reported and kept out of the fits.
//!
//! Equilibration and sampling last several relaxation times τ_E = 1/(2ζ*δL)
//! (docs/method.md §5), with floors. The reference energies E_h(N) of all sizes are fitted
//! together as E_h(N) = E_∞ + c/N (the finite-N correction of a single cell is
//! O(1/N)); each size's ⟨ε⟩ uses the fit at its own N. (Nσ_E²)_h is the
//! weighted mean of N σ_E² over the references. The fits and their
//! bootstrap errors are in [`analysis`]. Each finished size is saved at
//! once, so an interrupted sweep resumes from the finished sizes.

mod analysis;
mod output;
mod paper;
mod size;
pub mod slurm;

pub use crate::fit::Shape as FitShape;
pub use analysis::{AlphaResult, FitChoice, FitCoverage, Measured, SweepFit, Truth, analyse, fit_coverage};
pub use output::table_markdown;
pub use paper::{PAPER_TABLE1, PaperRow, paper_row};
pub use size::{
    Part, SIZE_SEAL, SizeResult, load_size, merge_size, run_shard, run_size, shard_dir, shard_done, size_path,
};

use crate::dimension::Dimension;
use crate::files::write_atomic;
use crate::fit::Shape;
use crate::scene::{Duration, Dynamics, Geometry, GeometryKind, InitialDistribution, Observe, Run, Scene, System};
use crate::simulation::{Backend, Simulation, Watch};
use crate::theory::Hcs;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

crate::named_enum! {
    /// The sweeps `reproduce` knows.
    pub enum Preset {
        /// Seconds on the CPU: N̄_c = 20, three stable sizes and one beyond L_c (tests).
        Smoke => "smoke",
        /// α = 0.9 on the CPU in about five minutes on two cores (250–290 s measured).
        Quick => "quick",
        /// The paper: five α, sizes up to 0.997 L_c, 1000 trajectories (a GPU job).
        Paper => "paper",
    }
}

/// Everything that defines a sweep.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SweepSpec {
    /// Spheres (the paper) or disks: the paper's analysis in d = 2
    /// (`reproduce --dimension 2`). Written to sweep.json only for disks.
    #[serde(default, skip_serializing_if = "Dimension::is_three")]
    pub dimension: Dimension,
    pub alphas: Vec<f64>,
    /// L_x/L_c(α), ascending.
    pub ratios: Vec<f64>,
    pub particles_per_cell: u64,
    pub layer_width: f64,
    pub time_step: f64,
    pub trajectories: u32,
    pub seed: u64,
    /// Equilibration: max(eq_floor, eq_tau τ_E) time units.
    pub eq_tau: f64,
    pub eq_floor: f64,
    /// Sampling: max(sample_floor, sample_tau τ_E) time units.
    pub sample_tau: f64,
    pub sample_floor: f64,
    /// Upper bounds of equilibration and sampling (time units); the paper
    /// stops at about 2000 collisions per particle each (≈ 400).
    pub eq_cap: f64,
    pub sample_cap: f64,
    /// Homogeneous references: equilibration and sampling time.
    pub ref_equilibrate: f64,
    pub ref_sample: f64,
    /// (α, L_c): the critical length τ_E is computed from for that α, where
    /// a measured one is known (the first-Sonine L_c otherwise). Near L_c,
    /// τ_E ∝ 1/δL is set by the true distance from L_c, and at α = 0.8 the
    /// theory's L_c is 1 % above the measured one: at 0.985 of the theory's,
    /// its τ_E is 2.7 times too short.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tau_critical_lengths: Vec<(f64, f64)>,
    /// The fit window: the fits of Table 1 use the stable sizes with
    /// L_x/L_c(theory) ≥ this (docs/method.md §6).
    #[serde(default = "default_fit_from")]
    pub fit_from: f64,
    /// The function of L_x the fits use (docs/method.md §6); the pole unless
    /// `--fit-shape` chose another. Written to sweep.json only then.
    #[serde(default, skip_serializing_if = "Shape::is_pole")]
    pub fit_shape: Shape,
    /// Redraws of the parametric bootstrap that gives the fits' errors.
    #[serde(default = "default_bootstrap_replicates")]
    pub bootstrap_replicates: u32,
}

fn default_fit_from() -> f64 {
    FIT_FROM
}

fn default_bootstrap_replicates() -> u32 {
    BOOTSTRAP_REPLICATES
}

/// The quick and paper presets' fit window (docs/method.md §6).
pub const FIT_FROM: f64 = 0.9;
/// The estimator of Table 1 (docs/reproduce.md, "The estimator"): the pole
/// plus a constant from 0.85 L_c(theory), the paper preset's fits; the
/// quick preset, with four sizes in its window, keeps the pole.
pub const TABLE_FIT_SHAPE: Shape = Shape::PolePlusConstant;
pub const TABLE_FIT_FROM: f64 = 0.85;
/// Bootstrap redraws of every preset.
pub const BOOTSTRAP_REPLICATES: u32 = 1000;

impl SweepSpec {
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Smoke => SweepSpec {
                dimension: Dimension::Three,
                alphas: vec![0.9],
                ratios: vec![0.80, 0.88, 0.94, 1.10],
                particles_per_cell: 20,
                layer_width: 0.04,
                time_step: 0.01,
                trajectories: 8,
                seed: 1,
                eq_tau: 3.0,
                eq_floor: 10.0,
                sample_tau: 8.0,
                sample_floor: 100.0,
                eq_cap: f64::MAX,
                sample_cap: f64::MAX,
                ref_equilibrate: 10.0,
                ref_sample: 400.0,
                tau_critical_lengths: Vec::new(),
                fit_from: 0.8,
                fit_shape: Shape::Pole,
                bootstrap_replicates: BOOTSTRAP_REPLICATES,
            },
            Preset::Quick => SweepSpec {
                dimension: Dimension::Three,
                alphas: vec![0.9],
                ratios: vec![0.80, 0.85, 0.88, 0.91, 0.94, 0.96, 0.98, 1.05],
                particles_per_cell: 100,
                layer_width: 0.04,
                time_step: 0.01,
                trajectories: 8,
                seed: 1,
                eq_tau: 4.0,
                eq_floor: 20.0,
                sample_tau: 10.0,
                sample_floor: 100.0,
                eq_cap: f64::MAX,
                sample_cap: f64::MAX,
                ref_equilibrate: 20.0,
                ref_sample: 400.0,
                tau_critical_lengths: Vec::new(),
                fit_from: FIT_FROM,
                fit_shape: Shape::Pole,
                bootstrap_replicates: BOOTSTRAP_REPLICATES,
            },
            Preset::Paper => SweepSpec {
                dimension: Dimension::Three,
                alphas: vec![0.95, 0.90, 0.85, 0.80, 0.75],
                ratios: vec![
                    0.80, 0.84, 0.88, 0.90, 0.92, 0.94, 0.95, 0.96, 0.97, 0.98, 0.985, 0.99, 0.995, 0.997, 1.01, 1.03,
                ],
                particles_per_cell: 100,
                layer_width: 0.04,
                time_step: 0.01,
                trajectories: 1000,
                seed: 1,
                eq_tau: 4.0,
                eq_floor: 20.0,
                sample_tau: 10.0,
                sample_floor: 100.0,
                eq_cap: 400.0,
                sample_cap: 400.0,
                ref_equilibrate: 20.0,
                ref_sample: 400.0,
                tau_critical_lengths: Vec::new(),
                fit_from: TABLE_FIT_FROM,
                fit_shape: TABLE_FIT_SHAPE,
                bootstrap_replicates: BOOTSTRAP_REPLICATES,
            },
        }
    }

    /// N_x = N̄_c/Δx.
    pub fn nx(&self) -> f64 {
        self.particles_per_cell as f64 / self.layer_width
    }

    /// The first-Sonine HCS of the sweep's particles at α.
    pub fn hcs(&self, alpha: f64) -> Hcs {
        Hcs::new(alpha, self.dimension)
    }

    /// (equilibrate, sample) time of size r at α. Beyond L_c, τ_E is replaced
    /// by the growth time 1/λ⊥(k_min) of the unstable mode.
    pub fn durations(&self, alpha: f64, r: f64) -> (f64, f64) {
        let h = self.hcs(alpha);
        let lc = h.critical_length();
        let tau_lc = self.tau_critical_lengths.iter().find(|(a, _)| *a == alpha).map_or(lc, |(_, l)| *l);
        // τ_E = 1/(2ζ* δL), δL = (L_c − L_x)/L_c (docs/method.md §5).
        let dl = (tau_lc - r * lc) / tau_lc;
        let tau = if dl > 0.0 && r < 1.0 {
            1.0 / (2.0 * h.zeta_star() * dl)
        } else {
            1.0 / h.lambda_perp(std::f64::consts::TAU / (r * lc)).max(1e-3)
        };
        if r >= 1.0 {
            let sample = (self.sample_tau * tau).clamp(self.sample_floor, 20.0 * self.sample_floor);
            return (self.eq_floor, sample.min(self.sample_cap.max(self.sample_floor)));
        }
        (
            (self.eq_tau * tau).max(self.eq_floor).min(self.eq_cap),
            (self.sample_tau * tau).max(self.sample_floor).min(self.sample_cap),
        )
    }

    fn scene(&self, alpha: f64, r: f64, homogeneous_n: Option<u64>) -> Scene {
        let (eq, sample) = match homogeneous_n {
            Some(_) => (self.ref_equilibrate, self.ref_sample),
            None => self.durations(alpha, r),
        };
        let geometry = match homogeneous_n {
            Some(n) => Geometry {
                kind: GeometryKind::Homogeneous,
                particles: Some(n),
                layer_width: None,
                length: None,
                length_over_lc: None,
                particles_per_cell: None,
                cells: None,
                lengths: None,
                lengths_over_lc: None,
            },
            None => Geometry {
                kind: GeometryKind::Layers,
                particles: None,
                layer_width: Some(self.layer_width),
                length: None,
                length_over_lc: Some(r),
                particles_per_cell: Some(self.particles_per_cell),
                cells: None,
                lengths: None,
                lengths_over_lc: None,
            },
        };
        Scene {
            version: Some(crate::scene::FORMAT_VERSION),
            name: Some(format!("alpha-{alpha:.3}-r-{r:.3}{}", if homogeneous_n.is_some() { "-reference" } else { "" })),
            description: None,
            system: System {
                dimension: self.dimension,
                alpha: Some(alpha),
                restitution: None,
                initial_temperature: 0.5,
                initial_distribution: InitialDistribution::Maxwellian,
                roughness: None,
            },
            geometry,
            // The steady representation, Strang splitting, recentre every 10, f64.
            dynamics: Dynamics { time_step: self.time_step, ..Dynamics::default() },
            run: Run {
                trajectories: self.trajectories,
                // Different seeds for the reference: independent noise.
                seed: self.seed + if homogeneous_n.is_some() { 1_000_003 } else { 0 },
                // Each size is saved when done; a sweep resumes per size.
                checkpoint_seconds: 0.0,
                equilibrate: Duration { time: Some(eq), ..Duration::default() },
                sample: Duration { time: Some(sample), ..Duration::default() },
                ..Run::default()
            },
            observe: Observe {
                every: 10,
                moments: false,
                profiles: false,
                modes: if homogeneous_n.is_some() { 0 } else { 1 },
                energy_pdf: true,
                velocity_pdf: false,
                fields_every: 0,
                reference_temperature: 0.5,
                reference: None,
            },
            gpu: Default::default(),
            species: Vec::new(),
        }
    }
}

pub struct Options {
    pub backend: Backend,
    pub adapter: Option<String>,
    pub out: PathBuf,
    /// Told of every sample of every run (e.g. a progress bar).
    pub watch: Option<Arc<dyn Watch>>,
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Shards per run (1: unsharded). Sharded runs merge bitwise to the
    /// unsharded ones, so the size files are the same either way.
    pub shards: u32,
    /// CPU worker threads (0: all cores).
    pub threads: usize,
}

fn key(spec: &SweepSpec, alpha: f64, r: f64) -> String {
    let (eq, sa) = spec.durations(alpha, r);
    // Disks say so; a sphere size keeps the key it always had.
    let disks = if spec.dimension == Dimension::Two { " d=2" } else { "" };
    format!(
        "alpha={alpha} r={r} nbar={} dx={} dt={} traj={} seed={} eq={eq:.4} sample={sa:.4} ref={}/{}{disks}",
        spec.particles_per_cell,
        spec.layer_width,
        spec.time_step,
        spec.trajectories,
        spec.seed,
        spec.ref_equilibrate,
        spec.ref_sample
    )
}

fn alpha_dir(out: &Path, alpha: f64) -> PathBuf {
    out.join(format!("alpha-{alpha:.3}"))
}

/// Particle-steps of one size (layered run plus reference).
pub fn size_cost(spec: &SweepSpec, alpha: f64, r: f64) -> anyhow::Result<f64> {
    let s = spec.scene(alpha, r, None).resolve()?;
    let rs = spec.scene(alpha, r, Some(s.physics.particles as u64)).resolve()?;
    Ok(s.physics.particles as f64 * s.execution.trajectories as f64 * (s.total_steps() + rs.total_steps()) as f64)
}

/// Particle-steps still to run, and the throughput measured on a few steps of
/// the largest unfinished size (particle-steps per second).
pub fn estimate(spec: &SweepSpec, opts: &Options) -> anyhow::Result<(f64, f64, f64)> {
    let mut todo = 0.0;
    let mut biggest: Option<(f64, f64)> = None;
    for &alpha in &spec.alphas {
        for r in spec.sizes(alpha)?.0 {
            let done = load_size(&size_path(&opts.out, alpha, r), &key(spec, alpha, r))?.is_some();
            if !done {
                todo += size_cost(spec, alpha, r)?;
                let l = r * spec.hcs(alpha).critical_length();
                if biggest.is_none_or(|b| l > b.1) {
                    biggest = Some((alpha, l));
                }
            }
        }
    }
    let Some((alpha, l)) = biggest else { return Ok((0.0, 0.0, 1.0)) };
    let mut scene = spec.scene(alpha, l / spec.hcs(alpha).critical_length(), None);
    scene.run.equilibrate = Duration { steps: Some(0), ..Duration::default() };
    scene.run.sample = Duration { steps: Some(40), ..Duration::default() };
    let mut sim = Simulation::with_adapter(scene.resolve()?, opts.backend, opts.adapter.as_deref())?;
    sim.step(10)?; // warm-up
    let t = std::time::Instant::now();
    sim.step(30)?;
    let s = sim.setup();
    let rate = s.physics.particles as f64 * s.execution.trajectories as f64 * 30.0 / t.elapsed().as_secs_f64();
    let collisions = todo * spec.hcs(alpha).collision_frequency() * spec.time_step / 2.0;
    Ok((todo, collisions, rate))
}

/// The sizes still to run and the particle-steps of the largest: what a
/// Slurm array's longest (size, shard) task is made of.
pub fn pending_sizes(spec: &SweepSpec, out: &Path) -> anyhow::Result<(usize, f64)> {
    let (mut n, mut largest) = (0, 0.0f64);
    for &alpha in &spec.alphas {
        for r in spec.sizes(alpha)?.0 {
            if load_size(&size_path(out, alpha, r), &key(spec, alpha, r))?.is_none() {
                n += 1;
                largest = largest.max(size_cost(spec, alpha, r)?);
            }
        }
    }
    Ok((n, largest))
}

/// The GPU traffic model's bytes per particle-step (`bench::bytes_per_particle_step`,
/// the default kernel variants) of the sweep's largest size of its first α:
/// with a device's memory bandwidth, a lower bound on the sweep's time there.
pub fn gpu_bytes_per_particle_step(spec: &SweepSpec) -> anyhow::Result<f64> {
    let (alpha, r) = (spec.alphas[0], *spec.ratios.last().unwrap_or(&1.0));
    let s = spec.scene(alpha, r, None).resolve()?;
    let plan = crate::plan::Plan::new(&s);
    Ok(crate::bench::bytes_per_particle_step(&plan, &s.domain, false, true, 0.0))
}

/// The sweep of a folder, as `reproduce` saved it in `OUT/sweep.json`.
pub fn load_spec(out: &Path) -> anyhow::Result<SweepSpec> {
    let p = out.join("sweep.json");
    let text = std::fs::read_to_string(&p).map_err(|e| {
        anyhow::anyhow!("cannot read {}: {e}; is {} the --out of `granwgpu reproduce`?", p.display(), out.display())
    })?;
    serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{} does not decode: {e}", p.display()))
}

/// A fit window's lower end, L_x/L_c in (0, 1).
pub fn check_fit_from(f: f64) -> anyhow::Result<f64> {
    if !(f > 0.0 && f < 1.0) {
        anyhow::bail!("--fit-from {f}: give L_x/L_c of the smallest size to fit, between 0 and 1 (e.g. 0.9)");
    }
    Ok(f)
}

impl SweepSpec {
    /// Checks a sweep before anything runs (errors name the `reproduce`
    /// option that sets each value): 0 < α < 1, trajectories, sizes
    /// ascending, positive durations, a fit window in (0, 1), τ_E's L_c
    /// only for α of the sweep, and 1 to `trajectories` shards.
    pub fn check(&self, shards: u32) -> anyhow::Result<()> {
        for a in &self.alphas {
            if !(*a > 0.0 && *a < 1.0) {
                anyhow::bail!("--alpha {a}: the clustering instability needs 0 < alpha < 1");
            }
        }
        if let Some((a, _)) = self.tau_critical_lengths.iter().find(|(a, _)| !self.alphas.contains(a)) {
            anyhow::bail!(
                "--tau-critical-length {a}=...: alpha = {a} is not in the sweep ({:?}); give it with --alpha {a}",
                self.alphas
            );
        }
        check_fit_from(self.fit_from)?;
        for (name, v) in [
            ("--equilibrate-tau", self.eq_tau),
            ("--sample-tau", self.sample_tau),
            ("--reference-sample", self.ref_sample),
        ] {
            if !(v.is_finite() && v > 0.0) {
                anyhow::bail!("{name} {v}: must be a positive number");
            }
        }
        if self.trajectories == 0 {
            anyhow::bail!("--trajectories 0: at least one trajectory is needed");
        }
        if self.ratios.windows(2).any(|w| w[0] >= w[1]) || self.ratios.iter().any(|r| r.is_nan() || *r <= 0.0) {
            anyhow::bail!("--sizes: give positive L_x/L_c values in ascending order, e.g. 0.8,0.9,0.95");
        }
        if shards == 0 {
            anyhow::bail!("--shards 0: use 1 (unsharded) or more");
        }
        if shards > self.trajectories {
            anyhow::bail!(
                "--shards {shards}: more shards than the {} trajectories per size would leave some empty; use at most {}",
                self.trajectories,
                self.trajectories
            );
        }
        Ok(())
    }

    /// The ratios of α's sizes, less those that give the same system as an
    /// earlier one, with those dropped. L_x is a whole number of layers, so
    /// near L_c ratios a few thousandths apart round to the same L_x (at
    /// α = 0.8 with Δx = 0.04, 0.97 and 0.975 L_c are both 4.12 ℓ0); such a
    /// size would rerun the same trajectories (the same seed), only longer,
    /// as a second, correlated point of the fits.
    pub fn sizes(&self, alpha: f64) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
        let (mut kept, mut dropped): (Vec<(f64, f64)>, Vec<f64>) = (Vec::new(), Vec::new());
        for &r in &self.ratios {
            let l = self.scene(alpha, r, None).resolve()?.domain.length();
            if kept.iter().any(|(_, l0)| (l0 - l).abs() < 1e-9) {
                dropped.push(r);
            } else {
                kept.push((r, l));
            }
        }
        Ok((kept.into_iter().map(|k| k.0).collect(), dropped))
    }
}

/// Creates the sweep folder and saves the sweep, or checks it against the
/// one saved there.
pub fn save_spec(spec: &SweepSpec, out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)
        .map_err(|e| anyhow::anyhow!("cannot create the output folder {}: {e}; choose another --out", out.display()))?;
    write_atomic(&out.join("sweep.json"), serde_json::to_string_pretty(spec)?.as_bytes())
}

/// One task of a cluster job array: shard `k` of size r, its layered run
/// and its reference. `false` if interrupted (the shards' checkpoints are
/// kept and the next try resumes them).
pub fn sweep_task(
    spec: &SweepSpec,
    alpha: f64,
    r: f64,
    k: crate::scene::Shard,
    opts: &Options,
) -> anyhow::Result<bool> {
    for part in [Part::Layered, Part::Reference] {
        eprintln!("alpha {alpha}, L_x/L_c = {r}, {} run, shard {k}", part.name());
        if run_shard(spec, alpha, r, part, k, opts)?.is_none() {
            return Ok(false);
        }
    }
    Ok(true)
}

/// The merge job of one α: the shards of each size into its size file (up
/// to the first unstable size, as a local sweep stops there), then the α's
/// analysis and figures.
pub fn sweep_merge(spec: &SweepSpec, alpha: f64, out: &Path, shards: u32) -> anyhow::Result<AlphaResult> {
    let mut sizes = Vec::new();
    for r in spec.sizes(alpha)?.0 {
        let s = merge_size(spec, alpha, r, out, shards)?;
        let stop = s.unstable;
        sizes.push(s);
        if stop {
            break;
        }
    }
    let a = analyse(spec, alpha, sizes);
    let dir = alpha_dir(out, alpha);
    std::fs::create_dir_all(&dir)?;
    output::write_alpha(&dir, out, &a)?;
    Ok(a)
}

/// The finished sizes of one α in ratio order, up to the first unstable one
/// or the first missing one.
fn finished_sizes(spec: &SweepSpec, alpha: f64, out: &Path) -> anyhow::Result<Vec<SizeResult>> {
    let mut sizes = Vec::new();
    for r in spec.sizes(alpha)?.0 {
        let Some(s) = load_size(&size_path(out, alpha, r), &key(spec, alpha, r))? else { break };
        let stop = s.unstable;
        sizes.push(s);
        if stop {
            break;
        }
    }
    Ok(sizes)
}

/// The final job: every α's analysis from its size files, Table 1 and the figures.
pub fn sweep_table(spec: &SweepSpec, out: &Path) -> anyhow::Result<Vec<AlphaResult>> {
    let mut results = Vec::new();
    for &alpha in &spec.alphas {
        let sizes = finished_sizes(spec, alpha, out)?;
        let a = analyse(spec, alpha, sizes);
        let dir = alpha_dir(out, alpha);
        std::fs::create_dir_all(&dir)?;
        output::write_alpha(&dir, out, &a)?;
        results.push(a);
    }
    output::write_table1(out, &results)?;
    Ok(results)
}

/// Table 1 of several sweep folders together (one α each, say): each
/// folder's α analysed from its finished sizes, with `choice` (window,
/// shape) in place of the folders' own where given; writes OUT/table1.md,
/// table1.json, amplitudes.{svg,png} and figure5.{svg,png}, in α order.
pub fn sweep_combine(
    dirs: &[PathBuf],
    out: &Path,
    choice: Option<analysis::FitChoice>,
) -> anyhow::Result<Vec<AlphaResult>> {
    let mut results = Vec::new();
    for d in dirs {
        let mut spec = load_spec(d)?;
        if let Some(c) = choice {
            (spec.fit_from, spec.fit_shape) = (c.fit_from, c.shape);
        }
        for &alpha in &spec.alphas {
            if results.iter().any(|a: &AlphaResult| a.alpha == alpha) {
                anyhow::bail!(
                    "alpha = {alpha} is in two of the folders (the second: {}); give each α once",
                    d.display()
                );
            }
            results.push(analyse(&spec, alpha, finished_sizes(&spec, alpha, d)?));
        }
    }
    if results.iter().any(|a| a.dimension != results[0].dimension) {
        anyhow::bail!("the folders mix spheres and disks: combine each dimension on its own");
    }
    results.sort_by(|a, b| b.alpha.total_cmp(&a.alpha));
    std::fs::create_dir_all(out)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}; choose another --out", out.display()))?;
    output::write_table1(out, &results)?;
    Ok(results)
}

/// The fits' bias and coverage for one α of a finished sweep: `sweeps`
/// synthetic sweeps with its sizes and measured errors and, as the truth,
/// the parameters its fits of shape `truth_shape` give, each analysed with
/// the sweep's own fits and `replicates` bootstrap redraws (docs/method.md
/// §6); also written to `alpha-*/fit-coverage.json` (`fit-coverage-truth-SHAPE.json`
/// where the truth's shape is not the fits').
pub fn sweep_fit_coverage(
    spec: &SweepSpec,
    alpha: f64,
    out: &Path,
    sweeps: u32,
    replicates: u32,
    truth_shape: Shape,
) -> anyhow::Result<FitCoverage> {
    let sizes = finished_sizes(spec, alpha, out)?;
    if sizes.is_empty() {
        anyhow::bail!(
            "no finished sizes of alpha = {alpha} in {}: run `granwgpu reproduce --alpha {alpha} --out {}` first",
            out.display(),
            out.display()
        );
    }
    let a = analyse(&SweepSpec { fit_shape: truth_shape, ..spec.clone() }, alpha, sizes);
    let truth = Truth::measured(&a).ok_or_else(|| {
        let flags: Vec<&String> = a.energy_fit.flags.iter().chain(&a.fluctuation_fit.flags).collect();
        anyhow::anyhow!(
            "alpha = {alpha}: the sweep's fits give no parameters to take as the truth of synthetic sweeps ({flags:?}); \
             it needs an energy fit, a fluctuation fit and at least three references"
        )
    })?;
    let m: Vec<Measured> = a.sizes.iter().map(Measured::of).collect();
    let how = analysis::FitChoice { fit_from: spec.fit_from, shape: spec.fit_shape };
    let c = fit_coverage(&m, &truth, a.nx, how, sweeps, replicates, spec.seed);
    let dir = alpha_dir(out, alpha);
    let name = if truth_shape == spec.fit_shape {
        "fit-coverage.json".to_string()
    } else {
        format!("fit-coverage-truth-{}.json", truth_shape.name())
    };
    write_atomic(&dir.join(name), serde_json::to_string_pretty(&c)?.as_bytes())?;
    Ok(c)
}

/// The whole sweep. Returns the per-α results of the finished sizes.
pub fn reproduce(spec: &SweepSpec, opts: &Options) -> anyhow::Result<Vec<AlphaResult>> {
    spec.check(opts.shards)?;
    std::fs::create_dir_all(&opts.out).map_err(|e| {
        anyhow::anyhow!("cannot create the output folder {}: {e}; choose another --out", opts.out.display())
    })?;
    // One local sweep per folder at a time.
    let _folder = crate::run_folder::RunFolder::lock(&opts.out)?;
    save_spec(spec, &opts.out)?;
    let mut results = Vec::new();
    let mut interrupted = false;
    'alphas: for &alpha in &spec.alphas {
        let mut sizes = Vec::new();
        let (ratios, dropped) = spec.sizes(alpha)?;
        for r in dropped {
            eprintln!("alpha {alpha}: L_x/L_c = {r} gives the L_x of a smaller ratio (whole layers); it is run once");
        }
        for r in ratios {
            if opts.interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst)) {
                interrupted = true;
            }
            if interrupted {
                break;
            }
            match run_size(spec, alpha, r, opts)? {
                None => {
                    interrupted = true;
                    break;
                }
                Some(s) => {
                    let stop = s.unstable;
                    sizes.push(s);
                    if stop {
                        eprintln!("alpha {alpha}: vortices at L_x/L_c = {r}; the series stops here");
                        break;
                    }
                }
            }
        }
        let a = analyse(spec, alpha, sizes);
        let dir = alpha_dir(&opts.out, alpha);
        std::fs::create_dir_all(&dir)?;
        output::write_alpha(&dir, &opts.out, &a)?;
        results.push(a);
        if interrupted {
            break 'alphas;
        }
    }
    output::write_table1(&opts.out, &results)?;
    if interrupted {
        eprintln!("interrupted: the table covers the finished sizes; run the same command again to resume");
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disk sweep never reuses a sphere size (its key names d = 2), its
    /// sizes are fractions of the disks' L_c and its scenes are of disks; a
    /// sphere sweep's key and sweep.json are what they were before disks.
    #[test]
    fn disk_sweeps_are_their_own() {
        let spheres = SweepSpec::preset(Preset::Quick);
        let disks = SweepSpec { dimension: Dimension::Two, ..spheres.clone() };
        let (a, r) = (0.9, 0.9);
        assert_ne!(key(&disks, a, r), key(&spheres, a, r));
        assert!(key(&disks, a, r).ends_with(" d=2") && !key(&spheres, a, r).contains(" d="));
        assert!(!serde_json::to_string(&spheres).unwrap().contains("dimension"));
        let back: SweepSpec = serde_json::from_str(&serde_json::to_string(&disks).unwrap()).unwrap();
        assert_eq!(back, disks);
        let s = disks.scene(a, r, None).resolve().unwrap();
        assert_eq!(s.physics.dimension, Dimension::Two);
        let lc = Hcs::new(a, Dimension::Two).critical_length();
        assert!((s.domain.length() / lc - r).abs() < 0.01, "{} against {lc}", s.domain.length());
    }

    /// Ratios that round to the same whole number of layers are one size.
    #[test]
    fn ratios_of_the_same_length_are_run_once() {
        let spec = SweepSpec {
            alphas: vec![0.8],
            ratios: vec![0.96, 0.97, 0.975, 0.98, 0.985],
            ..SweepSpec::preset(Preset::Quick)
        };
        let (kept, dropped) = spec.sizes(0.8).unwrap();
        assert_eq!(kept, vec![0.96, 0.97, 0.98]);
        assert_eq!(dropped, vec![0.975, 0.985]);
        for p in [Preset::Smoke, Preset::Quick] {
            let s = SweepSpec::preset(p);
            assert!(s.sizes(s.alphas[0]).unwrap().1.is_empty(), "{p:?} has sizes of equal length");
        }
    }
}
