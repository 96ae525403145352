//! The per-α analysis of the finished sizes (docs/method.md §6): the
//! reference fit E_h(N), ε of each size, the background (Nσ_E²)_h, the pole
//! fits of ⟨ε⟩ and of σ_E² over the sizes of the fit window, and their errors
//! from a parametric bootstrap through this whole procedure.
//!
//! The window (L_x ≥ `fit_from` L_c of the theory, stable and stationary
//! sizes only) is fixed before anything is fitted, so the points a fit uses
//! cannot flip with its parameters. The bootstrap redraws every measured
//! number of every size (energies, σ_E², the references' energies and Nσ_E²)
//! from a normal distribution with its measured error and repeats the whole
//! analysis: the shared E_h(N) fit and background, and so their
//! correlations across sizes, are inside it. The spread of the replicates is
//! the error of L_c and of the amplitudes; failures of replicate fits are
//! counted and flag the fit. Every fit uses the sweep's [`Shape`] (the pole
//! unless `--fit-shape` says otherwise).

use super::SweepSpec;
use super::size::SizeResult;
use crate::dimension::Dimension;
use crate::fit::{self, Background, FitFailure, PoleFit, Shape};
use crate::rng::{Purpose, Sequence, normal_pair};
use crate::stats::Estimate;
use serde::Serialize;

/// Replicates whose fit fails, above which a fit is flagged unstable.
pub const MAX_FAILED_FRACTION: f64 = 0.05;
/// A fit whose χ² has a smaller p-value is flagged poor.
pub const MIN_P_VALUE: f64 = 0.01;

/// What the analysis reads of one finished size.
#[derive(Clone, Debug)]
pub struct Measured {
    pub ratio: f64,
    pub length: f64,
    pub particles: f64,
    /// Stable and stationary: its ⟨ε⟩ and σ_E² mean something.
    pub usable: bool,
    /// Its reference enters E_h(N) and (Nσ_E²)_h.
    pub reference: bool,
    pub energy: Estimate,
    pub sigma_e2: Estimate,
    pub reference_energy: Estimate,
    pub reference_n_sigma_e2: Estimate,
}

impl Measured {
    pub fn of(s: &SizeResult) -> Measured {
        Measured {
            ratio: s.ratio,
            length: s.length,
            particles: s.particles as f64,
            usable: !s.unstable && s.stationary,
            reference: !s.unstable && s.reference_energy_per_particle.stderr > 0.0,
            energy: s.energy_per_particle,
            sigma_e2: s.sigma_e2,
            reference_energy: s.reference_energy_per_particle,
            reference_n_sigma_e2: s.reference_n_sigma_e2,
        }
    }
}

/// The weighted line E_h = E∞ + c/N through the references' energies, when
/// they have at least `distinct` different N.
fn reference_line(refs: &[&Measured], distinct: usize) -> Option<fit::Line> {
    let x: Vec<f64> = refs.iter().map(|s| 1.0 / s.particles).collect();
    let y: Vec<f64> = refs.iter().map(|s| s.reference_energy.mean).collect();
    let e: Vec<f64> = refs.iter().map(|s| s.reference_energy.stderr).collect();
    let mut v = x.clone();
    v.dedup();
    (v.len() >= distinct).then(|| fit::Line::fit(&x, &y, &e)).flatten()
}

/// The point estimates of one set of measurements.
struct Core {
    background: Estimate,
    epsilon: Vec<Option<Estimate>>,
    energy: Result<PoleFit, FitFailure>,
    fluctuations: Result<PoleFit, FitFailure>,
    fluctuations_paper: Result<PoleFit, FitFailure>,
    /// σ_E²'s amplitude at the L_c of the energy fit.
    fluctuations_common: Result<PoleFit, FitFailure>,
}

/// How the fits are made: the window's lower end and the shape.
#[derive(Clone, Copy, Debug)]
pub struct FitChoice {
    pub fit_from: f64,
    pub shape: Shape,
}

/// The analysis of `m` without errors of the fits: E_h(N), ε, (Nσ_E²)_h and
/// the fits of `how.shape` over the sizes with ratio ≥ `how.fit_from`.
fn core(m: &[Measured], nx: f64, how: FitChoice) -> Core {
    let (fit_from, shape) = (how.fit_from, how.shape);
    let refs: Vec<&Measured> = m.iter().filter(|s| s.reference).collect();
    // E_h(N) = E∞ + c/N over the references (weighted), or each size's own.
    let eh_fit = reference_line(&refs, 3);
    let eh = |s: &Measured| -> Estimate {
        match &eh_fit {
            Some(l) => {
                let u = 1.0 / s.particles;
                Estimate::new(l.a + l.b * u, (l.var_a + u * u * l.var_b + 2.0 * u * l.cov_ab).max(0.0).sqrt())
            }
            None => s.reference_energy,
        }
    };
    let background = {
        let (mut sw, mut swx) = (0.0, 0.0);
        for s in &refs {
            let w = 1.0 / s.reference_n_sigma_e2.stderr.powi(2);
            sw += w;
            swx += w * s.reference_n_sigma_e2.mean;
        }
        if sw > 0.0 { Estimate::new(swx / sw, sw.powf(-0.5)) } else { Estimate::new(f64::NAN, f64::NAN) }
    };
    let epsilon: Vec<Option<Estimate>> = m
        .iter()
        .map(|s| {
            s.usable.then(|| {
                let h = eh(s);
                let eps = s.energy.mean / h.mean - 1.0;
                let err =
                    (1.0 + eps) * ((s.energy.stderr / s.energy.mean).powi(2) + (h.stderr / h.mean).powi(2)).sqrt();
                Estimate::new(eps, err)
            })
        })
        .collect();
    let window: Vec<usize> = (0..m.len()).filter(|&i| m[i].usable && m[i].ratio >= fit_from).collect();
    let energy_points: Vec<(f64, f64, f64)> =
        window.iter().filter_map(|&i| epsilon[i].map(|e| (m[i].length, e.mean, e.stderr))).collect();
    let energy = fit::pole_fit(&energy_points, nx, 1, shape, &Background::None);
    let sigma_points: Vec<(f64, f64, f64)> =
        window.iter().map(|&i| (m[i].length, m[i].sigma_e2.mean, m[i].sigma_e2.stderr)).collect();
    let (fluctuations, fluctuations_paper, fluctuations_common) = if background.mean.is_finite() {
        let own = Background::PerPoint(window.iter().map(|&i| background.mean / m[i].particles).collect());
        let common = match &energy {
            Ok(e) => fit::pole_amplitude_at(&sigma_points, nx, 2, shape, &own, e.critical_length),
            Err(e) => Err(*e),
        };
        (
            fit::pole_fit(&sigma_points, nx, 2, shape, &own),
            fit::pole_fit(&sigma_points, nx, 2, shape, &Background::AtCriticalLength(background.mean / nx)),
            common,
        )
    } else {
        (Err(FitFailure::TooFewPoints), Err(FitFailure::TooFewPoints), Err(FitFailure::TooFewPoints))
    };
    Core { background, epsilon, energy, fluctuations, fluctuations_paper, fluctuations_common }
}

/// Mean, standard deviation and the 16th, 50th and 84th percentiles.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Spread {
    pub mean: f64,
    pub std: f64,
    pub p16: f64,
    pub p50: f64,
    pub p84: f64,
}

impl Spread {
    fn of(mut v: Vec<f64>) -> Spread {
        if v.is_empty() {
            return Spread { mean: f64::NAN, std: f64::NAN, p16: f64::NAN, p50: f64::NAN, p84: f64::NAN };
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        Spread {
            mean: crate::stats::mean(&v),
            std: crate::stats::sample_variance(&v).sqrt(),
            p16: q(0.16),
            p50: q(0.5),
            p84: q(0.84),
        }
    }
}

/// The bootstrap of one fit.
#[derive(Clone, Debug, Serialize)]
pub struct Bootstrap {
    pub replicates: u32,
    /// Replicates whose fit failed, by reason.
    pub failed: Vec<(FitFailure, u32)>,
    pub critical_length: Spread,
    pub amplitude: Spread,
}

impl Bootstrap {
    pub fn failed_fraction(&self) -> f64 {
        self.failed.iter().map(|f| f.1).sum::<u32>() as f64 / self.replicates.max(1) as f64
    }
}

/// One of the sweep's fits: the sizes it used, its result or why there is
/// none, the bootstrap and the flags a reader must see.
#[derive(Clone, Debug, Serialize)]
pub struct SweepFit {
    /// L_x/L_c(theory) of the sizes in the fit window.
    pub ratios: Vec<f64>,
    /// Their L_x.
    pub lengths: Vec<f64>,
    /// The fit to the measured points.
    pub fit: Option<PoleFit>,
    pub failure: Option<FitFailure>,
    /// L_c: the fit's value ± the bootstrap's standard deviation.
    pub critical_length: Option<Estimate>,
    /// The amplitude (L_c N_x A_ε or (A_σ N_x L_c)²), likewise.
    pub amplitude: Option<Estimate>,
    pub bootstrap: Option<Bootstrap>,
    /// Why the result should not be trusted (empty: nothing known).
    pub flags: Vec<String>,
}

impl SweepFit {
    fn new(ratios: Vec<f64>, lengths: Vec<f64>, fit: Result<PoleFit, FitFailure>, boot: Bootstrap) -> SweepFit {
        let mut flags = Vec::new();
        let (fit, failure) = match fit {
            Ok(f) => (Some(f), None),
            Err(e) => {
                flags.push(format!("no fit: {e}"));
                (None, Some(e))
            }
        };
        let failed = boot.failed_fraction();
        if fit.is_some() && failed > MAX_FAILED_FRACTION {
            let why: Vec<String> = boot.failed.iter().map(|(f, n)| format!("{n} {f}")).collect();
            flags.push(format!(
                "unstable: {:.0} % of {} bootstrap fits fail ({})",
                100.0 * failed,
                boot.replicates,
                why.join("; ")
            ));
        }
        if let Some(f) = &fit
            && f.p_value < MIN_P_VALUE
        {
            flags.push(format!(
                "poor fit: chi2/dof = {:.2} over {} sizes (p = {:.1e})",
                f.chi2 / f.dof as f64,
                ratios.len(),
                f.p_value
            ));
        }
        SweepFit {
            critical_length: fit.as_ref().map(|f| Estimate::new(f.critical_length, boot.critical_length.std)),
            amplitude: fit.as_ref().map(|f| Estimate::new(f.amplitude, boot.amplitude.std)),
            ratios,
            lengths,
            fit,
            failure,
            bootstrap: Some(boot),
            flags,
        }
    }

    pub fn flagged(&self) -> bool {
        !self.flags.is_empty()
    }
}

/// Per-α analysis of the finished sizes.
#[derive(Clone, Debug, Serialize)]
pub struct AlphaResult {
    /// Spheres or disks.
    pub dimension: Dimension,
    pub alpha: f64,
    pub theory_critical_length: f64,
    /// N_x = N̄_c/Δx, particles per unit length.
    pub nx: f64,
    /// The fit window: sizes with L_x/L_c(theory) ≥ this.
    pub fit_from: f64,
    /// The function of L_x the fits use.
    pub fit_shape: Shape,
    /// (Nσ_E²)_h from the references.
    pub background: Estimate,
    /// ⟨ε⟩ per size (None for sizes left out).
    pub epsilon: Vec<(f64, Option<Estimate>)>,
    /// ⟨ε⟩ = K/[N_x (L_c − L_x)], K = L_c N_x A_ε.
    pub energy_fit: SweepFit,
    /// σ_E² − (Nσ_E²)_h/N = K/[N_x (L_c − L_x)]², K = (A_σ N_x L_c)², each
    /// size's own N in the background.
    pub fluctuation_fit: SweepFit,
    /// The same with the paper's N ≈ N_x L_c in the background.
    pub fluctuation_fit_paper: SweepFit,
    /// σ_E²'s amplitude at the L_c of the energy fit (one L_c for both, as
    /// in the theory; its χ² tests that they share it).
    pub fluctuation_fit_common: SweepFit,
    /// ψ = [N_x L_c (σ_E² − (Nσ_E²)_h/N)/(Nσ_E²)_h]^(−1/2) per size at the
    /// fitted L_c (None where σ_E² is not above the background).
    pub psi: Vec<(f64, Option<Estimate>)>,
    pub sizes: Vec<SizeResult>,
}

/// `m` with every measured mean redrawn from N(mean, stderr²), keyed by
/// (seed, replicate, sweep, size).
fn redraw(m: &[Measured], seed: u64, replicate: u32, sweep: u32) -> Vec<Measured> {
    m.iter()
        .enumerate()
        .map(|(i, s)| {
            let q = Sequence::new(seed, Purpose::Bootstrap, replicate, sweep, i as u32);
            let (a, b) = (q.block(0), q.block(1));
            let (z0, z1) = normal_pair(a[0], a[1]);
            let (z2, z3) = normal_pair(b[0], b[1]);
            let d = |e: Estimate, z: f64| Estimate::new(e.mean + z * e.stderr, e.stderr);
            Measured {
                energy: d(s.energy, z0),
                sigma_e2: d(s.sigma_e2, z1),
                reference_energy: d(s.reference_energy, z2),
                reference_n_sigma_e2: d(s.reference_n_sigma_e2, z3),
                ..s.clone()
            }
        })
        .collect()
}

/// The four fits of `m` with their bootstrap (`replicates` redraws; sweep
/// index `sweep` in the counter, 0 for real data).
struct Analysed {
    core: Core,
    energy: SweepFit,
    fluctuations: SweepFit,
    fluctuations_paper: SweepFit,
    fluctuations_common: SweepFit,
}

fn analyse_measured(m: &[Measured], nx: f64, how: FitChoice, replicates: u32, seed: u64, sweep: u32) -> Analysed {
    let fit_from = how.fit_from;
    let core0 = core(m, nx, how);
    type Pick = fn(&Core) -> &Result<PoleFit, FitFailure>;
    let picks: [Pick; 4] = [|c| &c.energy, |c| &c.fluctuations, |c| &c.fluctuations_paper, |c| &c.fluctuations_common];
    // Per fit: the replicates' L_c and amplitudes, and their failures.
    type Replicates = (Vec<f64>, Vec<f64>, Vec<(FitFailure, u32)>);
    let mut samples: [Replicates; 4] = Default::default();
    for r in 0..replicates {
        let c = core(&redraw(m, seed, r + 1, sweep), nx, how);
        for (k, pick) in picks.iter().enumerate() {
            match pick(&c) {
                Ok(f) => {
                    samples[k].0.push(f.critical_length);
                    samples[k].1.push(f.amplitude);
                }
                Err(e) => match samples[k].2.iter_mut().find(|x| x.0 == *e) {
                    Some(x) => x.1 += 1,
                    None => samples[k].2.push((*e, 1)),
                },
            }
        }
    }
    let window: Vec<&Measured> = m.iter().filter(|s| s.usable && s.ratio >= fit_from).collect();
    let ratios: Vec<f64> = window.iter().map(|s| s.ratio).collect();
    let lengths: Vec<f64> = window.iter().map(|s| s.length).collect();
    let [e, f, p, c] = samples.map(|(lc, amp, failed)| Bootstrap {
        replicates,
        failed,
        critical_length: Spread::of(lc),
        amplitude: Spread::of(amp),
    });
    let fit = |k: usize, b: Bootstrap| SweepFit::new(ratios.clone(), lengths.clone(), picks[k](&core0).clone(), b);
    Analysed {
        energy: fit(0, e),
        fluctuations: fit(1, f),
        fluctuations_paper: fit(2, p),
        fluctuations_common: fit(3, c),
        core: core0,
    }
}

/// ψ of every size at the fitted L_c (for Figures 3–4).
fn psi(m: &[Measured], nx: f64, background: Estimate, fit: &SweepFit) -> Vec<(f64, Option<Estimate>)> {
    let lc = fit.fit.as_ref().map_or(f64::NAN, |f| f.critical_length);
    m.iter()
        .map(|s| {
            let p = (s.usable && lc.is_finite()).then_some(()).and_then(|_| {
                let u = nx * lc * (s.sigma_e2.mean - background.mean / s.particles) / background.mean;
                (u > 0.0).then(|| {
                    // dψ/du = −u^{−3/2}/2, σ_u = N_x L_c σ(σ_E²)/(Nσ_E²)_h.
                    let du = nx * lc * s.sigma_e2.stderr / background.mean;
                    Estimate::new(u.powf(-0.5), 0.5 * u.powf(-1.5) * du)
                })
            });
            (s.length, p)
        })
        .collect()
}

/// Fits and ε for one α from its finished sizes.
pub fn analyse(spec: &SweepSpec, alpha: f64, sizes: Vec<SizeResult>) -> AlphaResult {
    let nx = spec.nx();
    let m: Vec<Measured> = sizes.iter().map(Measured::of).collect();
    let how = FitChoice { fit_from: spec.fit_from, shape: spec.fit_shape };
    let a = analyse_measured(&m, nx, how, spec.bootstrap_replicates, spec.seed, 0);
    AlphaResult {
        dimension: spec.dimension,
        alpha,
        theory_critical_length: spec.hcs(alpha).critical_length(),
        nx,
        fit_from: spec.fit_from,
        fit_shape: spec.fit_shape,
        background: a.core.background,
        epsilon: m.iter().zip(&a.core.epsilon).map(|(s, e)| (s.length, *e)).collect(),
        psi: psi(&m, nx, a.core.background, &a.fluctuations),
        energy_fit: a.energy,
        fluctuation_fit: a.fluctuations,
        fluctuation_fit_paper: a.fluctuations_paper,
        fluctuation_fit_common: a.fluctuations_common,
        sizes,
    }
}

/// The true parameters of synthetic sweeps.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Truth {
    pub critical_length: f64,
    /// L_c N_x A_ε.
    pub energy_amplitude: f64,
    /// (A_σ N_x L_c)².
    pub fluctuation_amplitude: f64,
    /// (Nσ_E²)_h.
    pub background: f64,
    /// E_h(N) = e_inf + e_n/N per particle.
    pub e_inf: f64,
    pub e_n: f64,
    /// The function of L the truth is (the pole, the mode form, or a pole
    /// plus the constants below).
    pub shape: Shape,
    pub energy_constant: f64,
    pub fluctuation_constant: f64,
}

impl Truth {
    /// The true value of fit `f`'s L_c (`lc`) or amplitude (0: the energy
    /// fit; 1–3: the fluctuation fits).
    fn of(&self, f: usize, lc: bool) -> f64 {
        match (lc, f) {
            (true, _) => self.critical_length,
            (false, 0) => self.energy_amplitude,
            (false, _) => self.fluctuation_amplitude,
        }
    }

    /// The parameters a finished α measured, as the truth of its synthetic
    /// sweeps: L_c and L_c N_x A_ε from the energy fit, (A_σ N_x L_c)² from
    /// the fluctuation fit (and their shape and constants), the background
    /// and E_h(N) from the references.
    pub fn measured(a: &AlphaResult) -> Option<Truth> {
        let m: Vec<Measured> = a.sizes.iter().map(Measured::of).collect();
        let refs: Vec<&Measured> = m.iter().filter(|s| s.reference).collect();
        let line = reference_line(&refs, 2)?;
        Some(Truth {
            critical_length: a.energy_fit.fit.as_ref()?.critical_length,
            energy_amplitude: a.energy_fit.fit.as_ref()?.amplitude,
            fluctuation_amplitude: a.fluctuation_fit.fit.as_ref()?.amplitude,
            background: a.background.mean,
            e_inf: line.a,
            e_n: line.b,
            shape: a.fit_shape,
            energy_constant: a.energy_fit.fit.as_ref()?.constant,
            fluctuation_constant: a.fluctuation_fit.fit.as_ref()?.constant,
        })
    }
}

/// A synthetic sweep: the sizes, particle counts, flags and errors of
/// `template` (σ_E²'s relative error kept), its means from `truth` plus
/// noise of those errors; sweep `k` (≥ 1) of `seed`.
pub fn synthetic(template: &[Measured], truth: &Truth, nx: f64, seed: u64, k: u32) -> Vec<Measured> {
    let t = truth;
    let exact: Vec<Measured> = template
        .iter()
        .map(|s| {
            let eh = t.e_inf + t.e_n / s.particles;
            let (lc, l) = (t.critical_length, s.length);
            let eps = t.energy_amplitude * t.shape.g(1, nx, lc, l) + t.energy_constant;
            let s2 =
                t.background / s.particles + t.fluctuation_amplitude * t.shape.g(2, nx, lc, l) + t.fluctuation_constant;
            Measured {
                // A size at or beyond the true L_c has no value here.
                usable: s.usable && l < lc,
                energy: Estimate::new(eh * (1.0 + eps), s.energy.stderr),
                sigma_e2: Estimate::new(s2, s2 * s.sigma_e2.stderr / s.sigma_e2.mean),
                reference_energy: Estimate::new(eh, s.reference_energy.stderr),
                reference_n_sigma_e2: Estimate::new(t.background, s.reference_n_sigma_e2.stderr),
                ..s.clone()
            }
        })
        .collect();
    // Replicate 0 of sweep k is the sweep's own noise; its bootstrap uses 1….
    redraw(&exact, seed, 0, k)
}

/// Bias and coverage of one fitted quantity over synthetic sweeps.
#[derive(Clone, Debug, Serialize)]
pub struct QuantityCoverage {
    pub name: &'static str,
    pub truth: f64,
    /// Sweeps whose fit gave a value.
    pub fitted: u32,
    pub mean_estimate: f64,
    /// (mean − truth)/truth.
    pub relative_bias: f64,
    /// (mean − truth)/(standard deviation of the estimates).
    pub bias_over_spread: f64,
    /// Standard deviation of the estimates over the sweeps.
    pub spread: f64,
    /// Root mean square of the bootstrap errors.
    pub rms_error: f64,
    /// √⟨((x − truth)/σ)²⟩: 1 for errors that are right.
    pub rms_pull: f64,
    /// Fractions of sweeps with |x − truth| < σ and < 2σ (0.683, 0.954).
    pub within_one: f64,
    pub within_two: f64,
}

/// The fits' bias and coverage on synthetic sweeps.
#[derive(Clone, Debug, Serialize)]
pub struct FitCoverage {
    pub sweeps: u32,
    pub replicates: u32,
    pub truth: Truth,
    /// The window and shape of the fits studied (the truth's shape may differ).
    pub fit_from: f64,
    pub fit_shape: Shape,
    /// Bootstrap errors multiplied by this before the pulls are taken (1:
    /// as the analysis reports them; the tests use 0.5 and 2).
    pub error_scale: f64,
    pub quantities: Vec<QuantityCoverage>,
    /// Per quantity, the sweeps' (value, bootstrap error).
    #[serde(skip)]
    samples: Vec<Vec<Estimate>>,
}

/// The quantities a coverage study follows: (name, fit, L_c or amplitude).
const COVERED: [(&str, usize, bool); 7] = [
    ("critical_length_energy", 0, true),
    ("lc_nx_a_epsilon", 0, false),
    ("critical_length_fluctuations", 1, true),
    ("a_sigma_nx_lc_squared", 1, false),
    ("critical_length_fluctuations_paper_form", 2, true),
    ("a_sigma_nx_lc_squared_paper_form", 2, false),
    ("a_sigma_nx_lc_squared_at_energy_lc", 3, false),
];

impl FitCoverage {
    /// Errors cover: the rms pull of every quantity of the exact form within
    /// [0.8, 1.25] and its 1σ coverage within [0.55, 0.80] (the paper's form
    /// is followed for its bias, not held to this).
    pub fn covers(&self) -> bool {
        self.quantities
            .iter()
            .filter(|q| !q.name.ends_with("paper_form"))
            .all(|q| (0.8..=1.25).contains(&q.rms_pull) && (0.55..=0.80).contains(&q.within_one))
    }

    /// The same study with every bootstrap error multiplied by `scale`.
    pub fn with_error_scale(&self, scale: f64) -> FitCoverage {
        let truths: Vec<f64> = self.quantities.iter().map(|q| q.truth).collect();
        let mut c = FitCoverage {
            error_scale: scale,
            quantities: Vec::new(),
            samples: self
                .samples
                .iter()
                .map(|v| v.iter().map(|e| Estimate::new(e.mean, e.stderr * scale)).collect())
                .collect(),
            ..*self
        };
        c.quantities =
            COVERED.iter().zip(&c.samples).zip(truths).map(|((q, v), t)| QuantityCoverage::of(q.0, t, v)).collect();
        c
    }
}

impl QuantityCoverage {
    fn of(name: &'static str, truth: f64, v: &[Estimate]) -> QuantityCoverage {
        let n = v.len().max(1) as f64;
        let xs: Vec<f64> = v.iter().map(|e| e.mean).collect();
        let mean = crate::stats::mean(&xs);
        let spread = crate::stats::sample_variance(&xs).sqrt();
        let pulls: Vec<f64> = v.iter().map(|e| (e.mean - truth) / e.stderr).collect();
        QuantityCoverage {
            name,
            truth,
            fitted: v.len() as u32,
            mean_estimate: mean,
            relative_bias: (mean - truth) / truth,
            bias_over_spread: (mean - truth) / spread,
            spread,
            rms_error: (v.iter().map(|e| e.stderr * e.stderr).sum::<f64>() / n).sqrt(),
            rms_pull: (pulls.iter().map(|p| p * p).sum::<f64>() / n).sqrt(),
            within_one: pulls.iter().filter(|p| p.abs() < 1.0).count() as f64 / n,
            within_two: pulls.iter().filter(|p| p.abs() < 2.0).count() as f64 / n,
        }
    }
}

/// `sweeps` synthetic sweeps like `template` with parameters `truth`, each
/// analysed with the fits `how` and `replicates` bootstrap redraws.
pub fn fit_coverage(
    template: &[Measured],
    truth: &Truth,
    nx: f64,
    how: FitChoice,
    sweeps: u32,
    replicates: u32,
    seed: u64,
) -> FitCoverage {
    let mut samples: Vec<Vec<Estimate>> = vec![Vec::new(); COVERED.len()];
    for k in 1..=sweeps {
        let m = synthetic(template, truth, nx, seed, k);
        let a = analyse_measured(&m, nx, how, replicates, seed, k);
        let fits = [&a.energy, &a.fluctuations, &a.fluctuations_paper, &a.fluctuations_common];
        for (j, &(_, f, lc)) in COVERED.iter().enumerate() {
            let x = if lc { fits[f].critical_length } else { fits[f].amplitude };
            if let Some(x) = x
                && x.stderr > 0.0
            {
                samples[j].push(x);
            }
        }
    }
    let quantities = COVERED
        .iter()
        .zip(&samples)
        .map(|(&(name, f, lc), v)| QuantityCoverage::of(name, truth.of(f, lc), v))
        .collect();
    FitCoverage {
        sweeps,
        replicates,
        truth: *truth,
        fit_from: how.fit_from,
        fit_shape: how.shape,
        error_scale: 1.0,
        quantities,
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The α = 0.8 sweep of docs/reproduce.md (64 trajectories): its sizes
    /// and, per size, the errors it measured (energy per particle, the
    /// relative error of σ_E², the reference's energy; (Nσ_E²)_h ± 0.0137).
    fn template(truth: &Truth, nx: f64) -> Vec<Measured> {
        let lc_theory = crate::theory::critical_length(0.8);
        [
            (0.80, 1.8e-4, 0.032, 1.6e-4),
            (0.88, 1.5e-4, 0.031, 1.5e-4),
            (0.91, 1.7e-4, 0.034, 1.5e-4),
            (0.94, 1.7e-4, 0.038, 1.4e-4),
            (0.96, 4.1e-4, 0.078, 1.6e-4),
            (0.97, 4.8e-4, 0.065, 1.5e-4),
            (0.985, 6.0e-4, 0.040, 1.5e-4),
        ]
        .iter()
        .map(|&(r, e_err, s_rel, ref_err)| {
            let length = (r * lc_theory / 0.04f64).round() * 0.04;
            let particles = (nx * length).round();
            let d = nx * (truth.critical_length - length);
            let s2 = truth.background / particles + truth.fluctuation_amplitude / (d * d);
            Measured {
                ratio: r,
                length,
                particles,
                usable: true,
                reference: true,
                energy: Estimate::new(0.75, e_err),
                sigma_e2: Estimate::new(s2, s_rel * s2),
                reference_energy: Estimate::new(0.75, ref_err),
                reference_n_sigma_e2: Estimate::new(truth.background, 0.0137),
            }
        })
        .collect()
    }

    const TRUTH: Truth = Truth {
        critical_length: 4.19,
        energy_amplitude: 2.85,
        fluctuation_amplitude: 2.68,
        background: 0.41,
        e_inf: 0.7504,
        e_n: 0.0,
        shape: Shape::Pole,
        energy_constant: 0.0,
        fluctuation_constant: 0.0,
    };

    const POLE_FROM_0_9: FitChoice = FitChoice { fit_from: 0.9, shape: Shape::Pole };

    /// 300 synthetic sweeps with 200 redraws each: an rms pull is then known
    /// to about 1/√(2 · 300) = 4 %, so `covers`' band [0.8, 1.25] is five
    /// such errors wide on either side, and errors off by 2 (pulls of 0.5 or
    /// 2) fall far outside it. The bias bound, 0.2 of the spread, is 3.5
    /// times the 1/√300 precision of a mean over the sweeps.
    #[test]
    fn bootstrap_errors_cover_on_synthetic_sweeps() {
        let nx = 2500.0;
        let m = template(&TRUTH, nx);
        let c = fit_coverage(&m, &TRUTH, nx, POLE_FROM_0_9, 300, 200, 7);
        for q in &c.quantities {
            eprintln!("{q:?}");
        }
        assert!(c.covers(), "the bootstrap errors do not cover");
        // The check can fail: errors off by 2 either way are caught.
        assert!(!c.with_error_scale(2.0).covers(), "errors twice too large pass");
        assert!(!c.with_error_scale(0.5).covers(), "errors half too small pass");
        // Bias: under a fifth of the spread for the exact form.
        for q in c.quantities.iter().filter(|q| !q.name.ends_with("paper_form")) {
            assert!(q.bias_over_spread.abs() < 0.2, "{q:?}");
            assert_eq!(q.fitted, 300, "{q:?}");
        }
    }

    /// The estimator Table 1 uses (docs/reproduce.md): on sweeps whose truth
    /// is a pole plus the constants the α = 0.8 data fit (ε: −5.3 × 10⁻⁴,
    /// σ_E²: −3.7 × 10⁻⁶), the pole plus a constant is unbiased and its
    /// errors cover (errors off by 2 caught, as above); the pole alone on the
    /// same sweeps is not: its L_c N_x A_ε sits more than one spread low
    /// (the study measured 2.6), and its errors do not cover.
    #[test]
    fn pole_plus_constant_covers_where_the_pole_is_biased() {
        let nx = 2500.0;
        let truth =
            Truth { shape: Shape::PolePlusConstant, energy_constant: -5.3e-4, fluctuation_constant: -3.7e-6, ..TRUTH };
        let m = template(&truth, nx);
        let how = FitChoice { fit_from: 0.85, shape: Shape::PolePlusConstant };
        let c = fit_coverage(&m, &truth, nx, how, 300, 200, 7);
        for q in &c.quantities {
            eprintln!("{q:?}");
        }
        assert!(c.covers(), "the pole plus a constant's errors do not cover");
        assert!(!c.with_error_scale(2.0).covers() && !c.with_error_scale(0.5).covers());
        for q in c.quantities.iter().filter(|q| !q.name.ends_with("paper_form")) {
            assert!(q.bias_over_spread.abs() < 0.2 && q.fitted == 300, "{q:?}");
        }
        let pole = fit_coverage(&m, &truth, nx, FitChoice { shape: Shape::Pole, ..how }, 300, 200, 7);
        let k = pole.quantities.iter().find(|q| q.name == "lc_nx_a_epsilon").unwrap();
        assert!(k.bias_over_spread < -1.0, "{k:?}");
        assert!(!pole.covers(), "the pole's errors cover a truth it does not describe");
    }

    /// A fit that cannot be made says why, in its flags, and gives no value;
    /// a bootstrap whose redraws often fail flags the fit it keeps.
    #[test]
    fn failed_and_unstable_fits_are_flagged() {
        let nx = 2500.0;
        let m = synthetic(&template(&TRUTH, nx), &TRUTH, nx, 3, 1);
        // Window from 0.98: two sizes, no fit.
        let a = analyse_measured(&m, nx, FitChoice { fit_from: 0.98, ..POLE_FROM_0_9 }, 50, 3, 0);
        assert!(a.energy.critical_length.is_none() && a.energy.failure == Some(FitFailure::TooFewPoints));
        assert!(a.energy.flags[0].contains("too few sizes"), "{:?}", a.energy.flags);
        // σ_E² at the background alone: no pole to find.
        let flat: Vec<Measured> = m
            .iter()
            .map(|s| Measured {
                sigma_e2: Estimate::new(TRUTH.background / s.particles, 0.035 * TRUTH.background / s.particles),
                ..s.clone()
            })
            .collect();
        let a = analyse_measured(&flat, nx, POLE_FROM_0_9, 200, 3, 0);
        let f = &a.fluctuations;
        assert!(f.flagged(), "{f:?}");
        assert!(
            f.critical_length.is_none() || f.flags.iter().any(|x| x.starts_with("unstable")),
            "a fit of pure background passed unflagged: {f:?}"
        );
        // The sweep itself is not flagged.
        let a = analyse_measured(&m, nx, POLE_FROM_0_9, 200, 3, 0);
        assert!(!a.energy.flagged() && !a.fluctuations.flagged(), "{:?} {:?}", a.energy.flags, a.fluctuations.flags);
        assert_eq!(a.energy.ratios, vec![0.91, 0.94, 0.96, 0.97, 0.985]);
    }
}
