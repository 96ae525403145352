//! Validation of the error bars themselves: samples from a process with a
//! known autocorrelation, fed through the observers exactly as an engine's
//! samples are, must get error bars whose spread over independent replicas
//! matches what they report (granwgpu::coverage), for a lone trajectory
//! (batch means) and for several (the jackknife over trajectories). The
//! estimator that ignores the autocorrelation fails the same check, so the
//! check can tell an error bar off by a factor of 2 or more.

use granwgpu::coverage::coverage;
use granwgpu::engine::TrajSample;
use granwgpu::observe::{Observer, Phase};
use granwgpu::rng::{self, Purpose, Sequence};
use granwgpu::stats::Estimate;
use granwgpu::{Scene, Setup};
use std::path::Path;

const N: f64 = 1000.0;
/// AR(1) correlation per sample: τ_int = (1 + ρ)/(1 − ρ) = 19 samples.
const RHO: f64 = 0.9;
const SAMPLES: u64 = 4000;

fn setup(trajectories: u32) -> Setup {
    let text = format!(
        "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"homogeneous\"
particles = {N}
[run]
trajectories = {trajectories}
equilibrate = {{ steps = 0 }}
sample = {{ steps = {SAMPLES} }}
[observe]
every = 1
moments = false
"
    );
    Scene::parse(&text, Path::new("errors"), &[]).unwrap().resolve().unwrap()
}

/// Unit-variance AR(1) series x_t = ρ x_{t−1} + √(1 − ρ²) ξ_t, stationary from t = 0.
fn ar1(seed: u64, trajectory: u32) -> Vec<f64> {
    let mut x = 0.0;
    (0..=SAMPLES as u32)
        .map(|t| {
            let w = Sequence::new(seed, Purpose::InitVelocity, t, trajectory, 0).block(0);
            let xi = rng::normal_pair(w[0], w[1]).0;
            x = if t == 0 { xi } else { RHO * x + (1.0 - RHO * RHO).sqrt() * xi };
            x
        })
        .collect()
}

/// The energy per particle e_t = 0.75 + 0.01 x_t of each trajectory, through
/// an Observer; returns its energy_per_particle estimate and the naive one
/// that treats all samples as independent.
fn observe(trajectories: u32, seed: u64) -> (Estimate, Estimate, usize) {
    let s = setup(trajectories);
    let mut obs = Observer::new(&s);
    let series: Vec<Vec<f64>> = (0..trajectories).map(|j| ar1(seed, j)).collect();
    let e = |j: usize, t: usize| 0.75 + 0.01 * series[j][t];
    let sample = |t: usize| -> Vec<TrajSample> {
        (0..trajectories as usize).map(|j| TrajSample { energy: N * e(j, t), ..TrajSample::default() }).collect()
    };
    obs.record(0, Phase::Equilibrate, &sample(0));
    for t in 1..=SAMPLES {
        obs.record(t, Phase::Sample, &sample(t as usize));
    }
    let r = obs.results();
    let est = r.observables["energy_per_particle"];
    let all: Vec<f64> = (0..trajectories as usize)
        .flat_map(|j| (1..=SAMPLES as usize).map(move |t| (j, t)))
        .map(|(j, t)| e(j, t))
        .collect();
    (est, granwgpu::stats::mean_and_error(&all), r.blocks)
}

fn check(trajectories: u32) {
    let runs: Vec<(Estimate, Estimate, usize)> = (0..48).map(|r| observe(trajectories, 100 + r)).collect();
    let blocks = runs[0].2;
    assert_eq!(blocks, if trajectories == 1 { 20 } else { trajectories as usize });
    let shipped: Vec<Estimate> = runs.iter().map(|r| r.0).collect();
    let naive: Vec<Estimate> = runs.iter().map(|r| r.1).collect();
    let c = coverage("energy_per_particle", &shipped, blocks).unwrap();
    eprintln!(
        "{trajectories} trajectories: ratio {:.2} [{:.2}, {:.2}], reported {:.2e}",
        c.ratio, c.ratio_low, c.ratio_high, c.reported_error
    );
    assert!(c.calibrated, "{trajectories} trajectories: the shipped error bar is off: {c:?}");
    // The exact standard error of the mean of n AR(1) samples, to O(1/n):
    // σ √(τ_int / n), with τ_int = (1 + ρ)/(1 − ρ).
    let exact = 0.01 * ((1.0 + RHO) / (1.0 - RHO) / (SAMPLES as f64 * trajectories as f64)).sqrt();
    assert!((c.reported_error / exact - 1.0).abs() < 0.25, "reported {:.3e}, exact {exact:.3e}", c.reported_error);
    let n = coverage("naive", &naive, SAMPLES as usize * trajectories as usize).unwrap();
    assert!(!n.calibrated && n.ratio > 2.0, "the naive error passed: {n:?}");
}

/// A lone trajectory: the jackknife over 20 batch means of 200 samples
/// (10 τ_int each).
#[test]
fn batch_means_of_a_lone_trajectory_are_calibrated() {
    check(1);
}

/// Several trajectories: the jackknife over trajectories.
#[test]
fn jackknife_over_trajectories_is_calibrated() {
    check(8);
}

/// The sampled collisions per particle and trajectory is a mean over
/// trajectories: its error is their standard error s/√T exactly (the
/// jackknife of the plain sum reported (T − 1)/T of it, 12 % too small for
/// T = 8, which 128 seeds of the homogeneous scene showed: 1.20 [1.06, 1.38]).
#[test]
fn collisions_per_particle_error_is_the_standard_error_over_trajectories() {
    let t = 8u32;
    let s = setup(t);
    let mut obs = Observer::new(&s);
    let coll = |j: u32| 1000 + 37 * j as u64 + (j as u64 * j as u64) % 11;
    let sample = |with: bool| -> Vec<TrajSample> {
        (0..t)
            .map(|j| {
                let mut ts = TrajSample { energy: N * 0.75, ..TrajSample::default() };
                if with {
                    ts.counters.collisions = coll(j);
                }
                ts
            })
            .collect()
    };
    obs.record(0, Phase::Equilibrate, &sample(false));
    obs.record(1, Phase::Sample, &sample(true));
    let e = obs.results().observables["collisions_per_particle_sampled"];
    let per: Vec<f64> = (0..t).map(|j| 2.0 * coll(j) as f64 / N).collect();
    let want = granwgpu::stats::mean_and_error(&per);
    assert!((e.mean - want.mean).abs() < 1e-12 && (e.stderr / want.stderr - 1.0).abs() < 1e-12, "{e} vs {want}");
}
