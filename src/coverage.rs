//! Coverage of the reported error bars: are they the spread a repeated run
//! really shows?
//!
//! One scene is run K times with independent seeds (seed, seed + 1, …; the
//! random numbers of different seeds are independent, docs/method.md §2).
//! For each observable with a finite error, x_i ± σ_i for i = 1…K, the
//! pulls z_i = (x_i − x̄)/σ_i have, if every σ_i is the true standard
//! deviation of x_i and the runs are independent, the variance
//! E[Σ z_i²/(K − 1)] = 1 (exactly for equal σ_i, to O(spread of σ/K) else).
//! Its estimate s_z² = Σ z_i²/(K − 1) is χ²_{K−1}/(K − 1) distributed, which
//! gives the 95 % interval of the ratio r = observed/reported error = s_z:
//! [s_z √((K−1)/χ²_{0.975}), s_z √((K−1)/χ²_{0.025})]. An error bar is
//! *calibrated* when that interval contains 1.

use crate::files::{write_atomic, write_csv};
use crate::plot;
use crate::scene::Scene;
use crate::simulation::{Backend, RunOptions, Simulation};
use crate::stats::{self, Estimate};
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use std::collections::BTreeMap;
use std::path::Path;

/// The calibration of one observable's error bar over K runs.
#[derive(Clone, Debug, Serialize)]
pub struct Coverage {
    pub observable: String,
    /// Runs that reported a finite error for it.
    pub runs: usize,
    /// Mean of the K values and its standard error from their spread.
    pub mean: Estimate,
    /// Root-mean-square reported error.
    pub reported_error: f64,
    /// Standard deviation of the K values.
    pub observed_error: f64,
    /// s_z = √(Σ z²/(K − 1)): observed over reported error.
    pub ratio: f64,
    /// 95 % interval of the ratio.
    pub ratio_low: f64,
    pub ratio_high: f64,
    /// The interval contains 1.
    pub calibrated: bool,
    /// The pulls z_i.
    pub pulls: Vec<f64>,
}

/// The coverage of each observable from K values x_i ± σ_i (at least 3).
pub fn coverage(observable: &str, values: &[Estimate]) -> Option<Coverage> {
    let v: Vec<Estimate> = values.iter().copied().filter(|e| e.mean.is_finite() && e.stderr > 0.0).collect();
    let k = v.len();
    if k < 3 {
        return None;
    }
    let xs: Vec<f64> = v.iter().map(|e| e.mean).collect();
    let mean = stats::mean_and_error(&xs);
    let pulls: Vec<f64> = v.iter().map(|e| (e.mean - mean.mean) / e.stderr).collect();
    let dof = (k - 1) as f64;
    let s2 = pulls.iter().map(|z| z * z).sum::<f64>() / dof;
    let chi = ChiSquared::new(dof).ok()?;
    let (lo, hi) = ((dof / chi.inverse_cdf(0.975)).sqrt(), (dof / chi.inverse_cdf(0.025)).sqrt());
    let ratio = s2.sqrt();
    Some(Coverage {
        observable: observable.to_string(),
        runs: k,
        mean,
        reported_error: (v.iter().map(|e| e.stderr * e.stderr).sum::<f64>() / k as f64).sqrt(),
        observed_error: stats::sample_variance(&xs).sqrt(),
        ratio,
        ratio_low: ratio * lo,
        ratio_high: ratio * hi,
        calibrated: ratio * lo <= 1.0 && 1.0 <= ratio * hi,
        pulls,
    })
}

/// What a study asks for.
pub struct Study<'a> {
    pub scene: &'a Scene,
    pub seeds: u64,
    pub first_seed: u64,
    pub backend: Backend,
    pub adapter: Option<&'a str>,
    pub progress: bool,
}

/// The values of every observable of one run per seed.
pub type Runs = Vec<BTreeMap<String, Estimate>>;

/// Runs the scene once per seed and returns the observables of each run.
pub fn run(study: &Study) -> anyhow::Result<Runs> {
    let mut out = Vec::new();
    for k in 0..study.seeds {
        let seed = study.first_seed + k;
        let mut setup = study.scene.resolve()?;
        setup.seed = seed;
        if study.progress {
            eprintln!("coverage: seed {seed} ({} of {})", k + 1, study.seeds);
        }
        let mut sim = Simulation::with_adapter(setup, study.backend, study.adapter)?;
        let o = sim.run(&RunOptions::default())?;
        let mut obs = o.results.observables.clone();
        for m in &o.results.modes {
            obs.insert(format!("mode{}_power", m.n), m.power);
        }
        out.push(obs);
    }
    Ok(out)
}

/// The coverage of every observable that all runs report with an error.
pub fn analyse(runs: &Runs) -> Vec<Coverage> {
    let Some(first) = runs.first() else { return Vec::new() };
    first
        .keys()
        .filter_map(|name| {
            let vals: Vec<Estimate> = runs.iter().filter_map(|r| r.get(name).copied()).collect();
            (vals.len() == runs.len()).then(|| coverage(name, &vals)).flatten()
        })
        .collect()
}

#[derive(Serialize)]
struct CoverageRow<'a> {
    observable: &'a str,
    runs: usize,
    mean: f64,
    mean_stderr: f64,
    reported_error: f64,
    observed_error: f64,
    ratio: f64,
    ratio_low: f64,
    ratio_high: f64,
    calibrated: bool,
}

/// coverage.json (with every run's values), coverage.csv and the pull
/// histogram of all observables against the unit Gaussian (pulls.svg/png).
pub fn write(dir: &Path, runs: &Runs, cov: &[Coverage]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::json!({ "runs": runs, "coverage": cov });
    write_atomic(&dir.join("coverage.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    write_csv(
        &dir.join("coverage.csv"),
        cov.iter().map(|c| CoverageRow {
            observable: &c.observable,
            runs: c.runs,
            mean: c.mean.mean,
            mean_stderr: c.mean.stderr,
            reported_error: c.reported_error,
            observed_error: c.observed_error,
            ratio: c.ratio,
            ratio_low: c.ratio_low,
            ratio_high: c.ratio_high,
            calibrated: c.calibrated,
        }),
    )?;
    // Pulls of the mean-subtracted values are scaled by √(K/(K−1)) so that
    // calibrated errors give a unit Gaussian.
    let pulls: Vec<f64> = cov
        .iter()
        .flat_map(|c| {
            let s = (c.runs as f64 / (c.runs as f64 - 1.0)).sqrt();
            c.pulls.iter().map(move |z| z * s)
        })
        .collect();
    plot::write_histogram(
        &dir.join("pulls"),
        &plot::Histogram {
            title: "pulls z = (x_i − x̄)/σ_i of every observable",
            x_label: "z",
            y_label: "probability density",
            values: pulls,
            range: (-4.0, 4.0),
            bins: 16,
            curve: ("unit Gaussian", |z: f64| (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()),
        },
    )
}

/// The table printed after a study.
pub fn human(cov: &[Coverage]) -> String {
    let mut s = String::from(
        "observable                         runs  reported err  observed err  ratio [95 % interval]   calibrated\n",
    );
    for c in cov {
        s.push_str(&format!(
            "{:34} {:4}  {:12.3e}  {:12.3e}  {:5.2} [{:4.2}, {:4.2}]      {}\n",
            c.observable,
            c.runs,
            c.reported_error,
            c.observed_error,
            c.ratio,
            c.ratio_low,
            c.ratio_high,
            if c.calibrated { "yes" } else { "NO" }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{self, Purpose, Sequence};

    fn normal(seed: u64, k: u32) -> f64 {
        let w = Sequence::new(seed, Purpose::InitVelocity, 0, 0, k).block(0);
        rng::normal_pair(w[0], w[1]).0
    }

    /// Values with their true errors are calibrated; the same values with
    /// errors halved or doubled are not (K = 64, fixed seeds).
    #[test]
    fn coverage_detects_errors_off_by_a_factor_of_two() {
        let vals = |scale: f64| -> Vec<Estimate> {
            (0..64).map(|k| Estimate::new(3.0 + 0.1 * normal(11, k), 0.1 * scale)).collect()
        };
        let right = coverage("x", &vals(1.0)).unwrap();
        assert!(right.calibrated, "{right:?}");
        assert!((right.ratio - 1.0).abs() < 0.25);
        for wrong in [0.5, 2.0] {
            let c = coverage("x", &vals(wrong)).unwrap();
            assert!(!c.calibrated, "errors scaled by {wrong}: {c:?}");
            assert!((c.ratio * wrong - right.ratio).abs() < 1e-12);
        }
        // The 95 % interval for K = 64 from the tabulated χ²_63 quantiles
        // 42.950 and 86.830: ratio × [0.852, 1.211].
        assert!((right.ratio_low / right.ratio - (63.0f64 / 86.830).sqrt()).abs() < 1e-4);
        assert!((right.ratio_high / right.ratio - (63.0f64 / 42.950).sqrt()).abs() < 1e-4);
        assert!(coverage("x", &vals(1.0)[..2]).is_none());
    }
}
