//! Coverage of the reported error bars: are they the spread a repeated run
//! really shows?
//!
//! One scene is run K times with independent seeds (seed, seed + 1, …; the
//! random numbers of different seeds are independent, docs/method.md §2).
//! For each observable, x_i ± σ_i for i = 1…K:
//!
//! - the ratio r = s_x/σ̄ of the observed spread s_x (standard deviation of
//!   the x_i) to the reported error σ̄ (root mean square of the σ_i). If the
//!   error bars are right, r² is F-distributed with K − 1 and K(B − 1)
//!   degrees of freedom (B the blocks of each run's jackknife: s_x² has K − 1,
//!   each σ_i² about B − 1), which gives its 95 % interval; an error bar is
//!   *calibrated* when the interval contains 1;
//! - the pulls z_i = (x_i − x̄)/σ_i, for the histogram and their variance.
//!   Dividing by a noisy σ_i widens them: with B blocks, calibrated pulls
//!   follow Student's t with B − 1 degrees of freedom, of variance
//!   (B − 1)/(B − 3) (1.4 for 8 trajectories), not 1; the report gives both.

use crate::files::{write_atomic, write_csv};
use crate::plot;
use crate::scene::Scene;
use crate::simulation::{Backend, RunOptions, Simulation};
use crate::stats::{self, Estimate};
use serde::Deserialize;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor};
use std::collections::BTreeMap;
use std::path::Path;

/// The calibration of one observable's error bar over K runs.
#[derive(Clone, Debug, Serialize)]
pub struct Coverage {
    pub observable: String,
    /// Runs that reported a finite error for it.
    pub runs: usize,
    /// Jackknife blocks per run.
    pub blocks: usize,
    /// Mean of the K values and its standard error from their spread.
    pub mean: Estimate,
    /// Root-mean-square reported error σ̄.
    pub reported_error: f64,
    /// Standard deviation s_x of the K values.
    pub observed_error: f64,
    /// s_x/σ̄, and its 95 % interval.
    pub ratio: f64,
    pub ratio_low: f64,
    pub ratio_high: f64,
    /// The interval contains 1.
    pub calibrated: bool,
    /// Σ z²/(K − 1) of the pulls, and what it is for calibrated errors,
    /// (B − 1)/(B − 3) (infinite for B ≤ 3).
    pub pull_variance: f64,
    pub pull_variance_expected: f64,
    /// The pulls z_i.
    pub pulls: Vec<f64>,
}

/// The coverage of one observable from K values x_i ± σ_i (at least 3), each
/// from a jackknife over `blocks` blocks.
pub fn coverage(observable: &str, values: &[Estimate], blocks: usize) -> Option<Coverage> {
    let v: Vec<Estimate> = values.iter().copied().filter(|e| e.mean.is_finite() && e.stderr > 0.0).collect();
    let k = v.len();
    if k < 3 || blocks < 2 {
        return None;
    }
    let xs: Vec<f64> = v.iter().map(|e| e.mean).collect();
    let mean = stats::mean_and_error(&xs);
    let reported = (v.iter().map(|e| e.stderr * e.stderr).sum::<f64>() / k as f64).sqrt();
    let observed = stats::sample_variance(&xs).sqrt();
    let ratio = observed / reported;
    let (d1, d2) = ((k - 1) as f64, (k * (blocks - 1)) as f64);
    // F(d1, d2) quantiles; for d2 beyond 10⁴ (errors all but exact) the
    // limit χ²_{d1}/d1, whose quantiles statrs finds without iterating long.
    let (q_hi, q_lo) = if d2 > 1e4 {
        let chi = ChiSquared::new(d1).ok()?;
        (chi.inverse_cdf(0.975) / d1, chi.inverse_cdf(0.025) / d1)
    } else {
        let f = FisherSnedecor::new(d1, d2).ok()?;
        (f.inverse_cdf(0.975), f.inverse_cdf(0.025))
    };
    let (low, high) = (ratio / q_hi.sqrt(), ratio / q_lo.sqrt());
    let pulls: Vec<f64> = v.iter().map(|e| (e.mean - mean.mean) / e.stderr).collect();
    let nu = (blocks - 1) as f64;
    Some(Coverage {
        observable: observable.to_string(),
        runs: k,
        blocks,
        mean,
        reported_error: reported,
        observed_error: observed,
        ratio,
        ratio_low: low,
        ratio_high: high,
        calibrated: low <= 1.0 && 1.0 <= high,
        pull_variance: pulls.iter().map(|z| z * z).sum::<f64>() / (k - 1) as f64,
        pull_variance_expected: if nu > 2.0 { nu / (nu - 2.0) } else { f64::INFINITY },
        pulls,
    })
}

/// One run of a study: its seed, jackknife blocks and observables.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunValues {
    pub seed: u64,
    pub blocks: usize,
    pub observables: BTreeMap<String, Estimate>,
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

/// Runs the scene once per seed and returns the observables of each run.
pub fn run(study: &Study) -> anyhow::Result<Vec<RunValues>> {
    let base = study.scene.resolve()?;
    let mut out = Vec::new();
    for k in 0..study.seeds {
        let seed = study.first_seed + k;
        let mut setup = base.clone();
        setup.execution.seed = seed;
        if study.progress {
            eprintln!("coverage: seed {seed} ({} of {})", k + 1, study.seeds);
        }
        let mut sim = Simulation::with_adapter(setup, study.backend, study.adapter)?;
        let o = sim.run(&RunOptions::default())?;
        let mut obs = o.results.observables.clone();
        for m in &o.results.modes {
            obs.insert(format!("mode{}_power", m.n), m.power);
        }
        out.push(RunValues { seed, blocks: o.results.blocks, observables: obs });
    }
    Ok(out)
}

/// The coverage of every observable that all runs report with an error.
pub fn analyse(runs: &[RunValues]) -> Vec<Coverage> {
    let Some(first) = runs.first() else { return Vec::new() };
    let blocks = runs.iter().map(|r| r.blocks).min().unwrap_or(0);
    first
        .observables
        .keys()
        .filter_map(|name| {
            let vals: Vec<Estimate> = runs.iter().filter_map(|r| r.observables.get(name).copied()).collect();
            (vals.len() == runs.len()).then(|| coverage(name, &vals, blocks)).flatten()
        })
        .collect()
}

/// The runs saved in the coverage.json files of earlier studies (to merge
/// studies of the same scene with other seeds, or analyse them again).
pub fn load(paths: &[std::path::PathBuf]) -> anyhow::Result<Vec<RunValues>> {
    #[derive(Deserialize)]
    struct Saved {
        runs: Vec<RunValues>,
    }
    let mut runs: Vec<RunValues> = Vec::new();
    for p in paths {
        let text = std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", p.display()))?;
        let saved: Saved = serde_json::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{} is not a granwgpu coverage.json: {e}", p.display()))?;
        for r in saved.runs {
            if runs.iter().any(|q| q.seed == r.seed) {
                anyhow::bail!(
                    "seed {} is in more than one study ({}): the runs would not be independent",
                    r.seed,
                    p.display()
                );
            }
            runs.push(r);
        }
    }
    Ok(runs)
}

/// One observable of two studies of a scene (e.g. f32 against f64): the
/// difference of their means over the runs, with the error from the spread
/// of each study (independent seeds, so no error bar of a single run enters).
#[derive(Clone, Debug, Serialize)]
pub struct Difference {
    pub observable: String,
    pub reference: Estimate,
    pub other: Estimate,
    /// other − reference.
    pub difference: Estimate,
    /// difference / its error.
    pub z: f64,
}

/// `other` − `reference` for every observable both report.
pub fn compare(reference: &[Coverage], other: &[Coverage]) -> Vec<Difference> {
    reference
        .iter()
        .filter_map(|a| {
            let b = other.iter().find(|b| b.observable == a.observable)?;
            let d = Estimate::new(b.mean.mean - a.mean.mean, a.mean.stderr.hypot(b.mean.stderr));
            Some(Difference {
                observable: a.observable.clone(),
                reference: a.mean,
                other: b.mean,
                z: d.mean / d.stderr,
                difference: d,
            })
        })
        .collect()
}

/// The table of [`compare`].
pub fn human_compare(d: &[Difference]) -> String {
    let mut s = String::from(
        "observable                         reference                 other                     other − reference         z\n",
    );
    for x in d {
        s.push_str(&format!(
            "{:34} {:25} {:25} {:25} {:5.1}\n",
            x.observable,
            x.reference.to_string(),
            x.other.to_string(),
            x.difference.to_string(),
            x.z
        ));
    }
    s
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
    pull_variance: f64,
    pull_variance_expected: f64,
}

/// coverage.json (with every run's values), coverage.csv and the pull
/// histogram of all observables against the unit Gaussian (pulls.svg/png).
pub fn write(dir: &Path, runs: &[RunValues], cov: &[Coverage]) -> anyhow::Result<()> {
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
            pull_variance: c.pull_variance,
            pull_variance_expected: c.pull_variance_expected,
        }),
    )?;
    // Scaled by √(K/(K−1)) (x̄ is estimated) and by the Student-t width
    // √((B−3)/(B−1)), so that calibrated errors give a unit Gaussian; with
    // B ≤ 3 blocks the pulls have no finite variance and are left out.
    let pulls: Vec<f64> = cov
        .iter()
        .filter(|c| c.pull_variance_expected.is_finite())
        .flat_map(|c| {
            let s = (c.runs as f64 / (c.runs as f64 - 1.0) / c.pull_variance_expected).sqrt();
            c.pulls.iter().map(move |z| z * s)
        })
        .collect();
    plot::write_histogram(
        &dir.join("pulls"),
        &plot::Histogram {
            title: "scaled pulls z = (x_i − mean)/σ_i of every observable",
            x_label: "z",
            y_label: "probability density",
            values: pulls,
            range: (-4.0, 4.0),
            bins: 16,
            curve: ("unit Gaussian", crate::pdf::gaussian),
        },
    )
}

/// The table printed after a study.
pub fn human(cov: &[Coverage]) -> String {
    let mut s = String::from(
        "observable                         runs  reported err  observed err  observed/reported [95 %]  calibrated  pull var (expected)\n",
    );
    for c in cov {
        s.push_str(&format!(
            "{:34} {:4}  {:12.3e}  {:12.3e}  {:5.2} [{:4.2}, {:4.2}]        {:10}  {:5.2} ({:.2})\n",
            c.observable,
            c.runs,
            c.reported_error,
            c.observed_error,
            c.ratio,
            c.ratio_low,
            c.ratio_high,
            if c.calibrated { "yes" } else { "NO" },
            c.pull_variance,
            c.pull_variance_expected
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
        let right = coverage("x", &vals(1.0), 1_000_000).unwrap();
        assert!(right.calibrated, "{right:?}");
        assert!((right.ratio - 1.0).abs() < 0.25);
        for wrong in [0.5, 2.0] {
            let c = coverage("x", &vals(wrong), 1_000_000).unwrap();
            assert!(!c.calibrated, "errors scaled by {wrong}: {c:?}");
            assert!((c.ratio * wrong - right.ratio).abs() < 1e-12);
        }
        // Errors known exactly (B → ∞): the interval is the χ² one, from the
        // tabulated χ²_63 quantiles 42.950 and 86.830: ratio × [0.852, 1.211].
        assert!((right.ratio_low / right.ratio - (63.0f64 / 86.830).sqrt()).abs() < 1e-3);
        assert!((right.ratio_high / right.ratio - (63.0f64 / 42.950).sqrt()).abs() < 1e-3);
        assert!(coverage("x", &vals(1.0)[..2], 8).is_none());
        // Errors from 8 blocks are noisier: a wider interval.
        let few = coverage("x", &vals(1.0), 8).unwrap();
        assert!(few.ratio_high - few.ratio_low > right.ratio_high - right.ratio_low);
        assert!((few.pull_variance_expected - 7.0 / 5.0).abs() < 1e-12);
    }

    #[test]
    fn compare_takes_the_difference_of_the_means_with_both_spreads() {
        let study = |shift: f64, seed: u64| -> Vec<Coverage> {
            let v: Vec<Estimate> = (0..16).map(|k| Estimate::new(shift + 0.1 * normal(seed, k), 0.1)).collect();
            vec![coverage("x", &v, 8).unwrap()]
        };
        let (a, b) = (study(1.0, 3), study(1.5, 4));
        let d = &compare(&a, &b)[0];
        assert!((d.difference.mean - (b[0].mean.mean - a[0].mean.mean)).abs() < 1e-15);
        assert!((d.difference.stderr - a[0].mean.stderr.hypot(b[0].mean.stderr)).abs() < 1e-15);
        assert!(d.z > 5.0, "a shift of 0.5 at errors 0.1/4 each: z = {}", d.z);
        assert!(compare(&a, &[]).is_empty());
    }
}
