//! `granwgpu reproduce`: the paper's size sweeps, fits, Table 1 and Figures 1–4.
//!
//! For each α, sizes L_x = r L_c(α) are run in increasing order. Each size is a
//! layered steady-state run plus its homogeneous reference: one cell with the
//! SAME N, Δs, splitting and collision normalisation (SPEC §4). A size is
//!
//! - *unstable* when the k_min transverse mode power grows across the sampling
//!   window ([`crate::observe::Stationarity`]): vortices form; the series
//!   stops there and the size stays out of the fits;
//! - *not stationary* when the energy drifts across the window: it is
//!   reported and kept out of the fits.
//!
//! Equilibration and sampling last several relaxation times τ_E = 1/(2ζ*δL)
//! (SPEC §5), with floors. The reference energies E_h(N) of all sizes are fitted
//! together as E_h(N) = E_∞ + c/N (the finite-N correction of a single cell is
//! O(1/N)); each size's ⟨ε⟩ uses the fit at its own N. (Nσ_E²)_h is the
//! weighted mean of N σ_E² over the references. Each finished size is saved
//! at once, so an interrupted sweep resumes from the finished sizes.

use crate::files::{Seal, write_atomic};
use crate::fit::{self, EnergyFit, FluctuationFit, Point};
use crate::plot::{self, Figure};
use crate::scene::{
    Duration, Dynamics, Geometry, GeometryKind, InitialDistribution, Observe, Run, Scene, Setup, System,
};
use crate::simulation::{Backend, RunOptions, Simulation};
use crate::stats::Estimate;
use crate::theory;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A row of the paper's Table 1: α, L_c theory, L_c(ε), L_c(σ), L_c N_x A_ε, (A_σ N_x L_c)².
pub type PaperRow = (f64, f64, f64, f64, f64, f64);

/// The paper's Table 1.
pub const PAPER_TABLE1: [PaperRow; 5] = [
    (0.95, 7.86, 7.93, 7.91, 2.66, 2.08),
    (0.90, 5.70, 5.71, 5.71, 2.72, 2.78),
    (0.85, 4.77, 4.75, 4.75, 2.82, 2.43),
    (0.80, 4.23, 4.19, 4.19, 2.85, 2.68),
    (0.75, 3.88, 3.82, 3.82, 3.35, 2.88),
];

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Seconds on the CPU: N̄_c = 20, three stable sizes and one beyond L_c (tests).
    Smoke,
    /// α = 0.9 on the CPU in about ten minutes on two cores.
    Quick,
    /// The paper: five α, sizes up to 0.997 L_c, 1000 trajectories (a GPU job).
    Paper,
}

/// Everything that defines a sweep.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SweepSpec {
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
}

impl SweepSpec {
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Smoke => SweepSpec {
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
            },
            Preset::Quick => SweepSpec {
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
            },
            Preset::Paper => SweepSpec {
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
            },
        }
    }

    /// N_x = N̄_c/Δx.
    pub fn nx(&self) -> f64 {
        self.particles_per_cell as f64 / self.layer_width
    }

    /// (equilibrate, sample) time of size r at α. Beyond L_c, τ_E is replaced
    /// by the growth time 1/λ⊥(k_min) of the unstable mode.
    pub fn durations(&self, alpha: f64, r: f64) -> (f64, f64) {
        let lc = theory::critical_length(alpha);
        let tau = match theory::energy_relaxation_time(alpha, r * lc) {
            Some(t) => t,
            None => 1.0 / theory::lambda_perp(alpha, std::f64::consts::TAU / (r * lc)).max(1e-3),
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
            },
            None => Geometry {
                kind: GeometryKind::Layers,
                particles: None,
                layer_width: Some(self.layer_width),
                length: None,
                length_over_lc: Some(r),
                particles_per_cell: Some(self.particles_per_cell),
            },
        };
        Scene {
            version: Some(crate::scene::FORMAT_VERSION),
            name: Some(format!("alpha-{alpha:.3}-r-{r:.3}{}", if homogeneous_n.is_some() { "-reference" } else { "" })),
            description: None,
            system: System { alpha, initial_temperature: 0.5, initial_distribution: InitialDistribution::Maxwellian },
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
                reference_temperature: 0.5,
                reference: None,
            },
        }
    }
}

/// One finished size: the layered run and its reference.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SizeResult {
    pub alpha: f64,
    pub ratio: f64,
    /// Λ_x actually used (a whole number of layers).
    pub length: f64,
    pub particles: u32,
    pub trajectories: u32,
    pub energy_per_particle: Estimate,
    pub sigma_e2: Estimate,
    pub mode1_power: Estimate,
    pub reference_energy_per_particle: Estimate,
    pub reference_n_sigma_e2: Estimate,
    pub stationary: bool,
    pub unstable: bool,
    /// z of the energy drift and ratio of the mode power, second half over first.
    pub energy_drift_z: f64,
    pub mode_growth_ratio: f64,
    pub mode_growth_z: f64,
    pub equilibrate_time: f64,
    pub sample_time: f64,
    pub collisions_per_particle: f64,
    pub particle_steps: f64,
    pub wall_seconds: f64,
    pub backend: String,
    /// (time, ensemble-mean E/N, ensemble-mean |ω_kmin|²) every 10th sample,
    /// equilibration included.
    pub series: Vec<(f64, f64, f64)>,
    /// What this size was run with; a saved size is reused only if it matches.
    pub key: String,
}

/// Per-α analysis of the finished sizes.
#[derive(Clone, Debug, Serialize)]
pub struct AlphaResult {
    pub alpha: f64,
    pub theory_critical_length: f64,
    /// (Nσ_E²)_h from the references.
    pub background: Estimate,
    /// ⟨ε⟩ per size (None for sizes left out).
    pub epsilon: Vec<(f64, Option<Estimate>)>,
    pub energy_fit: Option<EnergyFit>,
    pub fluctuation_fit: Option<FluctuationFit>,
    pub sizes: Vec<SizeResult>,
}

pub struct Options {
    pub backend: Backend,
    pub adapter: Option<String>,
    pub out: PathBuf,
    pub progress: bool,
    pub interrupt: Option<Arc<AtomicBool>>,
}

fn key(spec: &SweepSpec, alpha: f64, r: f64) -> String {
    let (eq, sa) = spec.durations(alpha, r);
    format!(
        "alpha={alpha} r={r} nbar={} dx={} dt={} traj={} seed={} eq={eq:.4} sample={sa:.4} ref={}/{}",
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
    let rs = spec.scene(alpha, r, Some(s.particles as u64)).resolve()?;
    Ok(s.particles as f64 * s.trajectories as f64 * (s.total_steps() + rs.total_steps()) as f64)
}

fn run_one(
    setup: Setup,
    opts: &Options,
) -> anyhow::Result<(crate::simulation::Outcome, Vec<crate::observe::SeriesRow>)> {
    let mut sim = Simulation::with_adapter(setup, opts.backend, opts.adapter.as_deref())?;
    for n in &sim.notes {
        eprintln!("{n}");
    }
    let o = sim.run(&RunOptions { progress: opts.progress, interrupt: opts.interrupt.clone(), checkpoint: None })?;
    Ok((o, sim.series().to_vec()))
}

/// The seal of the size files (`alpha-*/size-*.json`): a granwgpu header
/// line, then the JSON of a [`SizeResult`].
pub const SIZE_SEAL: Seal = Seal { kind: "size-result", format: 1 };

/// Where the result of one size is kept.
pub fn size_path(out: &Path, alpha: f64, r: f64) -> PathBuf {
    alpha_dir(out, alpha).join(format!("size-{r:.3}.json"))
}

/// A finished size made with the settings `key`; `None` if there is none or
/// it was made with other settings (it is then rerun and replaced); an error
/// if the file is damaged.
pub fn load_size(path: &Path, key: &str) -> anyhow::Result<Option<SizeResult>> {
    if !path.exists() {
        return Ok(None);
    }
    let body = SIZE_SEAL.read(path)?;
    let saved: SizeResult = serde_json::from_slice(&body).with_context(|| {
        format!("{} passed its checksum but does not decode: delete it to rerun the size", path.display())
    })?;
    Ok((saved.key == key).then_some(saved))
}

/// Runs (or loads) one size; `None` if interrupted.
pub fn run_size(spec: &SweepSpec, alpha: f64, r: f64, opts: &Options) -> anyhow::Result<Option<SizeResult>> {
    let dir = alpha_dir(&opts.out, alpha);
    std::fs::create_dir_all(&dir)?;
    let path = size_path(&opts.out, alpha, r);
    let k = key(spec, alpha, r);
    if let Some(saved) = load_size(&path, &k)? {
        eprintln!("alpha {alpha}, L_x/L_c = {r}: finished earlier, reusing {}", path.display());
        return Ok(Some(saved));
    }
    let setup = spec.scene(alpha, r, None).resolve()?;
    eprintln!(
        "alpha {alpha}, L_x/L_c = {r}: L_x = {:.2}, N = {}, {} trajectories, equilibrate {:.0} + sample {:.0} time units",
        setup.length,
        setup.particles,
        setup.trajectories,
        setup.equilibrate_steps as f64 * setup.time_step,
        setup.sample_steps as f64 * setup.time_step
    );
    let (o, rows) = run_one(setup.clone(), opts)?;
    if o.interrupted {
        return Ok(None);
    }
    let st = o.results.stationarity.clone().ok_or_else(|| anyhow::anyhow!("too few samples to test stationarity"))?;
    let (unstable, stationary, drift_z) = (st.unstable, st.stationary, st.energy_drift_z);
    let (ratio, growth_z) = (st.mode_growth_ratio.unwrap_or(f64::NAN), st.mode_growth_z.unwrap_or(f64::NAN));
    let series: Vec<(f64, f64, f64)> =
        rows.iter().step_by(10).map(|r| (r.time, r.energy_per_particle.mean, r.mode1_power)).collect();

    let (ro, _) = if unstable {
        // No reference needed for a size that is left out.
        (o.clone(), Vec::new())
    } else {
        let rs = spec.scene(alpha, r, Some(setup.particles as u64)).resolve()?;
        let (ro, rr) = run_one(rs, opts)?;
        if ro.interrupted {
            return Ok(None);
        }
        (ro, rr)
    };
    let obs = |o: &crate::simulation::Outcome, name: &str| -> Estimate {
        o.results.observables.get(name).copied().unwrap_or_default()
    };
    let res = SizeResult {
        alpha,
        ratio: r,
        length: setup.length,
        particles: setup.particles,
        trajectories: setup.trajectories,
        energy_per_particle: obs(&o, "energy_per_particle"),
        sigma_e2: obs(&o, "sigma_e2"),
        mode1_power: o.results.modes.first().map(|m| m.power).unwrap_or_default(),
        reference_energy_per_particle: if unstable { Estimate::default() } else { obs(&ro, "energy_per_particle") },
        reference_n_sigma_e2: if unstable { Estimate::default() } else { obs(&ro, "n_sigma_e2") },
        stationary,
        unstable,
        energy_drift_z: drift_z,
        mode_growth_ratio: ratio,
        mode_growth_z: growth_z,
        equilibrate_time: setup.equilibrate_steps as f64 * setup.time_step,
        sample_time: setup.sample_steps as f64 * setup.time_step,
        collisions_per_particle: o.results.collisions_per_particle,
        particle_steps: o.particle_steps_per_second * o.wall_seconds
            + if unstable { 0.0 } else { ro.particle_steps_per_second * ro.wall_seconds },
        wall_seconds: o.wall_seconds + if unstable { 0.0 } else { ro.wall_seconds },
        backend: o.backend.clone(),
        series,
        key: k,
    };
    SIZE_SEAL.write(&path, serde_json::to_string_pretty(&res)?.as_bytes())?;
    let verdict = if unstable {
        format!("UNSTABLE: the k_min mode power grew x{ratio:.2} across the window ({growth_z:.1} sigma): vortices")
    } else if !stationary {
        format!("NOT STATIONARY: the energy drifts by {drift_z:.1} sigma across the window; left out of the fits")
    } else {
        "stationary".to_string()
    };
    eprintln!("  -> {verdict} ({:.1} s)", res.wall_seconds);
    Ok(Some(res))
}

/// Fits and ε for one α from its finished sizes.
pub fn analyse(spec: &SweepSpec, alpha: f64, sizes: Vec<SizeResult>) -> AlphaResult {
    let nx = spec.nx();
    let lc_th = theory::critical_length(alpha);
    let refs: Vec<&SizeResult> =
        sizes.iter().filter(|s| !s.unstable && s.reference_energy_per_particle.stderr > 0.0).collect();
    // E_h(N) = E∞ + c/N over the references (weighted), or each size's own.
    let x: Vec<f64> = refs.iter().map(|s| 1.0 / s.particles as f64).collect();
    let y: Vec<f64> = refs.iter().map(|s| s.reference_energy_per_particle.mean).collect();
    let e: Vec<f64> = refs.iter().map(|s| s.reference_energy_per_particle.stderr).collect();
    let distinct = {
        let mut v = x.clone();
        v.dedup();
        v.len()
    };
    let eh_fit = (distinct >= 3).then(|| fit::Line::fit(&x, &y, &e)).flatten();
    let eh = |s: &SizeResult| -> Estimate {
        match &eh_fit {
            Some(l) => {
                let u = 1.0 / s.particles as f64;
                Estimate::new(l.a + l.b * u, (l.var_a + u * u * l.var_b + 2.0 * u * l.cov_ab).max(0.0).sqrt())
            }
            None => s.reference_energy_per_particle,
        }
    };
    let bg = {
        let (mut sw, mut swx) = (0.0, 0.0);
        for s in &refs {
            let w = 1.0 / s.reference_n_sigma_e2.stderr.powi(2);
            sw += w;
            swx += w * s.reference_n_sigma_e2.mean;
        }
        if sw > 0.0 { Estimate::new(swx / sw, sw.powf(-0.5)) } else { Estimate::new(f64::NAN, f64::NAN) }
    };
    let mut points = Vec::new();
    let mut eps_list = Vec::new();
    for s in &sizes {
        if s.unstable || !s.stationary {
            eps_list.push((s.length, None));
            continue;
        }
        let h = eh(s);
        let e_l = s.energy_per_particle;
        let eps = e_l.mean / h.mean - 1.0;
        let err = (1.0 + eps) * ((e_l.stderr / e_l.mean).powi(2) + (h.stderr / h.mean).powi(2)).sqrt();
        let eps = Estimate::new(eps, err);
        eps_list.push((s.length, Some(eps)));
        points.push(Point { length: s.length, epsilon: eps, sigma_e2: s.sigma_e2 });
    }
    let energy_fit = fit::energy_fit(&points, nx);
    let lc0 = energy_fit.as_ref().map_or(lc_th, |f| f.critical_length.mean);
    let fluctuation_fit = if bg.mean.is_finite() { fit::fluctuation_fit(&points, nx, bg, lc0) } else { None };
    AlphaResult {
        alpha,
        theory_critical_length: lc_th,
        background: bg,
        epsilon: eps_list,
        energy_fit,
        fluctuation_fit,
        sizes,
    }
}

fn figures(dir: &Path, a: &AlphaResult) -> anyhow::Result<()> {
    let lc_label = format!("theory L_c = {:.2}", a.theory_critical_length);
    let used_e: Vec<f64> = a.energy_fit.as_ref().map(|f| f.used.clone()).unwrap_or_default();
    let mut fig = Figure {
        title: &format!("<eps>^-1 against L_x, alpha = {}", a.alpha),
        x_label: "L_x / l0",
        y_label: "1 / <eps>",
        used: Vec::new(),
        other: Vec::new(),
        line: a.energy_fit.as_ref().map(|f| (f.line.a, f.line.b)),
        marker: Some((a.theory_critical_length, &lc_label)),
    };
    for (l, e) in &a.epsilon {
        if let Some(e) = e
            && e.mean > 0.0
        {
            let p = (*l, 1.0 / e.mean, e.stderr / (e.mean * e.mean));
            if used_e.contains(l) { fig.used.push(p) } else { fig.other.push(p) }
        }
    }
    plot::write(&dir.join("fig-epsilon"), &fig)?;
    if let Some(ff) = &a.fluctuation_fit {
        let stable: Vec<&SizeResult> = a.sizes.iter().filter(|s| !s.unstable && s.stationary).collect();
        let mut fig = Figure {
            title: &format!("psi against L_x, alpha = {}", a.alpha),
            x_label: "L_x / l0",
            y_label: "psi",
            used: Vec::new(),
            other: Vec::new(),
            line: Some((ff.line.a, ff.line.b)),
            marker: Some((a.theory_critical_length, &lc_label)),
        };
        for (s, p) in stable.iter().zip(&ff.psi) {
            if let Some(p) = p {
                let pt = (s.length, p.mean, p.stderr);
                if ff.used.contains(&s.length) { fig.used.push(pt) } else { fig.other.push(pt) }
            }
        }
        plot::write(&dir.join("fig-psi"), &fig)?;
    }
    Ok(())
}

fn fmt(e: Option<Estimate>) -> String {
    match e {
        Some(e) if e.mean.is_finite() => format!("{e}"),
        _ => "—".into(),
    }
}

/// table1.md.
pub fn table_markdown(results: &[AlphaResult]) -> String {
    let mut s = String::from(
        "| α | L_c theory | L_c from ⟨ε⟩ (paper) | L_c from σ_E (paper) | L_c N_x A_ε (paper) | (A_σ N_x L_c)² (paper) |\n|---|---|---|---|---|---|\n",
    );
    for a in results {
        let paper = PAPER_TABLE1.iter().find(|p| (p.0 - a.alpha).abs() < 1e-9);
        let pp = |f: fn(&PaperRow) -> f64| paper.map_or("—".into(), |p| format!("{:.2}", f(p)));
        let ef = a.energy_fit.as_ref();
        let ff = a.fluctuation_fit.as_ref();
        s.push_str(&format!(
            "| {} | {:.2} | {} ({}) | {} ({}) | {} ({}) | {} ({}) |\n",
            a.alpha,
            a.theory_critical_length,
            fmt(ef.map(|f| f.critical_length)),
            pp(|p| p.2),
            fmt(ff.map(|f| f.critical_length)),
            pp(|p| p.3),
            fmt(ef.map(|f| f.lc_nx_a_epsilon)),
            pp(|p| p.4),
            fmt(ff.map(|f| f.a_sigma_nx_lc_squared)),
            pp(|p| p.5),
        ));
    }
    s.push_str("\nTheory predicts 2 for both amplitude columns.\n");
    s
}

/// Particle-steps still to run, and the throughput measured on a few steps of
/// the largest unfinished size (particle-steps per second).
pub fn estimate(spec: &SweepSpec, opts: &Options) -> anyhow::Result<(f64, f64, f64)> {
    let mut todo = 0.0;
    let mut biggest: Option<(f64, f64)> = None;
    for &alpha in &spec.alphas {
        for &r in &spec.ratios {
            let done = load_size(&size_path(&opts.out, alpha, r), &key(spec, alpha, r))?.is_some();
            if !done {
                todo += size_cost(spec, alpha, r)?;
                if biggest.is_none_or(|b| r * theory::critical_length(alpha) > b.1) {
                    biggest = Some((alpha, r * theory::critical_length(alpha)));
                }
            }
        }
    }
    let Some((alpha, l)) = biggest else { return Ok((0.0, 0.0, 1.0)) };
    let mut scene = spec.scene(alpha, l / theory::critical_length(alpha), None);
    scene.run.equilibrate = Duration { steps: Some(0), ..Duration::default() };
    scene.run.sample = Duration { steps: Some(40), ..Duration::default() };
    let mut sim = Simulation::with_adapter(scene.resolve()?, opts.backend, opts.adapter.as_deref())?;
    sim.step(10)?; // warm-up
    let t = std::time::Instant::now();
    sim.step(30)?;
    let s = &sim.setup;
    let rate = s.particles as f64 * s.trajectories as f64 * 30.0 / t.elapsed().as_secs_f64();
    let collisions = todo * theory::collision_frequency(alpha) * spec.time_step / 2.0;
    Ok((todo, collisions, rate))
}

/// The whole sweep. Returns the per-α results of the finished sizes.
pub fn reproduce(spec: &SweepSpec, opts: &Options) -> anyhow::Result<Vec<AlphaResult>> {
    std::fs::create_dir_all(&opts.out).map_err(|e| {
        anyhow::anyhow!("cannot create the output folder {}: {e}; choose another --out", opts.out.display())
    })?;
    write_atomic(&opts.out.join("sweep.json"), serde_json::to_string_pretty(spec)?.as_bytes())?;
    let mut results = Vec::new();
    let mut interrupted = false;
    'alphas: for &alpha in &spec.alphas {
        let mut sizes = Vec::new();
        for &r in &spec.ratios {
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
        write_atomic(&dir.join("analysis.json"), serde_json::to_string_pretty(&a)?.as_bytes())?;
        let mut csv = String::from(
            "ratio,length,particles,trajectories,stationary,unstable,energy_per_particle,energy_stderr,reference_energy,reference_stderr,epsilon,epsilon_stderr,sigma_e2,sigma_e2_stderr,reference_n_sigma_e2,reference_n_sigma_e2_stderr,mode1_power,mode1_stderr,mode_growth_ratio,energy_drift_z,wall_seconds\n",
        );
        for (s, (_, e)) in a.sizes.iter().zip(&a.epsilon) {
            let e = e.unwrap_or(Estimate::new(f64::NAN, f64::NAN));
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                s.ratio,
                s.length,
                s.particles,
                s.trajectories,
                s.stationary,
                s.unstable,
                s.energy_per_particle.mean,
                s.energy_per_particle.stderr,
                s.reference_energy_per_particle.mean,
                s.reference_energy_per_particle.stderr,
                e.mean,
                e.stderr,
                s.sigma_e2.mean,
                s.sigma_e2.stderr,
                s.reference_n_sigma_e2.mean,
                s.reference_n_sigma_e2.stderr,
                s.mode1_power.mean,
                s.mode1_power.stderr,
                s.mode_growth_ratio,
                s.energy_drift_z,
                s.wall_seconds
            ));
        }
        write_atomic(&dir.join("sizes.csv"), csv.as_bytes())?;
        figures(&dir, &a)?;
        for (alpha_fig, eps_name, psi_name) in [(0.9, "figure1", "figure3"), (0.8, "figure2", "figure4")] {
            if (alpha - alpha_fig).abs() < 1e-9 {
                for ext in ["svg", "png"] {
                    let _ = std::fs::copy(
                        dir.join(format!("fig-epsilon.{ext}")),
                        opts.out.join(format!("{eps_name}.{ext}")),
                    );
                    let _ =
                        std::fs::copy(dir.join(format!("fig-psi.{ext}")), opts.out.join(format!("{psi_name}.{ext}")));
                }
            }
        }
        results.push(a);
        if interrupted {
            break 'alphas;
        }
    }
    let table = table_markdown(&results);
    write_atomic(&opts.out.join("table1.md"), table.as_bytes())?;
    let json: Vec<serde_json::Value> = results
        .iter()
        .map(|a| {
            let paper = PAPER_TABLE1.iter().find(|p| (p.0 - a.alpha).abs() < 1e-9);
            serde_json::json!({
                "alpha": a.alpha,
                "theory_critical_length": a.theory_critical_length,
                "critical_length_energy": a.energy_fit.as_ref().map(|f| f.critical_length),
                "critical_length_fluctuations": a.fluctuation_fit.as_ref().map(|f| f.critical_length),
                "lc_nx_a_epsilon": a.energy_fit.as_ref().map(|f| f.lc_nx_a_epsilon),
                "a_sigma_nx_lc_squared": a.fluctuation_fit.as_ref().map(|f| f.a_sigma_nx_lc_squared),
                "background_n_sigma_e2": a.background,
                "paper": paper.map(|p| serde_json::json!({
                    "critical_length_theory": p.1, "critical_length_energy": p.2,
                    "critical_length_fluctuations": p.3, "lc_nx_a_epsilon": p.4, "a_sigma_nx_lc_squared": p.5,
                })),
            })
        })
        .collect();
    write_atomic(&opts.out.join("table1.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    if interrupted {
        eprintln!("interrupted: the table covers the finished sizes; run the same command again to resume");
    }
    Ok(results)
}
