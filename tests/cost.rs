//! Accuracy against cost: the splitting bias of the steady temperature, the
//! 1/√trajectories statistical error, and accuracy targets.
//!
//! On the splitting bias: docs/method.md §3 estimates that Lie splitting lowers the
//! steady temperature by about (1 + 2γΔs)⁻². In this engine both splittings
//! alternate a full flight and a collide stage (the Strang half flights of
//! consecutive steps fuse into one), so their dynamics are statistically the
//! same; they differ in where the state is observed. Lie observes right
//! after the collisions, Strang half a flight later, so ⟨T⟩_Lie ≈
//! ⟨T⟩_Strang e^{−γΔs}: a bias of γΔs (0.3 % at α = 0.8, Δs = 0.01), half
//! the estimate of docs/method.md §3. The Strang observation point is the time-symmetric
//! one, and its temperature is independent of Δs within the errors below.

use granwgpu::simulation::Outcome;
use granwgpu::{Backend, RunOptions, Scene, Simulation};
use std::path::Path;

fn run(text: &str, sets: &[&str]) -> Outcome {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let s = Scene::parse(text, Path::new("cost"), &sets).unwrap().resolve().unwrap();
    Simulation::from_setup(s, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap()
}

const HOMOGENEOUS: &str = "version = 1
[system]
alpha = 0.8
[geometry]
kind = \"homogeneous\"
particles = 2000
[run]
trajectories = 8
seed = 2
equilibrate = { collisions_per_particle = 30 }
sample = { collisions_per_particle = 300 }
";

#[test]
fn lie_splitting_bias_has_its_predicted_size_and_strang_removes_it() {
    let t = |dt: &str, split: &str| {
        let o = run(
            HOMOGENEOUS,
            &[
                &format!("dynamics.time_step={dt}"),
                &format!("dynamics.splitting={split}"),
                "geometry.particles=4000",
                "run.trajectories=16",
                "run.sample.collisions_per_particle=400",
            ],
        );
        o.results.observables["temperature"]
    };
    let gamma = granwgpu::theory::zeta_star(0.8) / 2.0;
    let (lie, strang) = (t("0.02", "lie"), t("0.02", "strang"));
    // Against a small-Δs Strang reference: Lie is off by ≈ γΔs, Strang is not.
    let fine = t("0.005", "strang");
    let err = (strang.stderr.powi(2) + fine.stderr.powi(2)).sqrt();
    let lie_bias = lie.mean - fine.mean;
    let predicted = -gamma * 0.02 * fine.mean;
    eprintln!(
        "Lie bias {lie_bias:.2e} (predicted {predicted:.2e}), Strang bias {:.2e} ± {err:.1e}",
        strang.mean - fine.mean
    );
    assert!((lie_bias - predicted).abs() < 3.0 * err, "Lie bias {lie_bias} vs predicted {predicted} ± {err}");
    assert!((strang.mean - fine.mean).abs() < 3.0 * err, "Strang bias {} ± {err}", strang.mean - fine.mean);
    assert!(predicted.abs() > 4.0 * err, "the test cannot tell the biases apart");
}

#[test]
fn statistical_error_falls_as_one_over_root_trajectories() {
    // A small cell, 16 against 256 trajectories: the error bars should differ
    // by √16 = 4. A jackknife error bar from M trajectories is itself
    // uncertain by 1/√(2(M − 1)), so ln(ratio) = ln 4 ± 0.19: the band below
    // is 3σ wide, and excludes both no fall (1) and 1/M^¼ (2).
    let se = |traj: &str| {
        let sets = [format!("run.trajectories={traj}"), "geometry.particles=500".into()];
        let sets: Vec<&str> =
            sets.iter().map(String::as_str).chain(["run.sample.collisions_per_particle=100"]).collect();
        run(HOMOGENEOUS, &sets).results.observables["a2"].stderr
    };
    let (a, b) = (se("16"), se("256"));
    let r = a / b;
    let sigma = (1.0 / 30.0 + 1.0 / 510.0f64).sqrt();
    eprintln!("stderr(16) / stderr(256) = {r:.2} (expected 4, ln-uncertainty {sigma:.2})");
    assert!((r.ln() - 4f64.ln()).abs() < 3.0 * sigma, "ratio {r}");
}

#[test]
fn accuracy_target_stops_once_met_and_not_long_after() {
    let o = run(
        HOMOGENEOUS,
        &[
            "run.sample.collisions_per_particle=20000",
            "run.target={ observable = \"temperature\", rel_error = 0.0008 }",
        ],
    );
    let t = o.target.as_ref().unwrap();
    assert!(t.met, "{t:?}");
    assert!(t.reached.stderr <= t.goal);
    assert!(t.sample_steps < t.max_sample_steps / 2, "{t:?}");
    // The error falls as 1/√samples: the least sampling that meets the goal
    // is about sample_steps (σ/goal)². One check interval is ≈ 2 % of the cap.
    let minimal = t.sample_steps as f64 * (t.reached.stderr / t.goal).powi(2);
    let check = t.max_sample_steps as f64 / 50.0;
    eprintln!("target met after {} steps, minimal ≈ {minimal:.0}", t.sample_steps);
    assert!((t.sample_steps as f64) <= 1.5 * minimal + check, "{} steps, minimal {minimal:.0}", t.sample_steps);

    // An unreachable target runs to the cap and says so.
    let o = run(HOMOGENEOUS, &["run.target={ observable = \"temperature\", abs_error = 1e-9 }"]);
    let t = o.target.unwrap();
    assert!(!t.met && t.sample_steps == t.max_sample_steps, "{t:?}");
}
