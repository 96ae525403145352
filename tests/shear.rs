//! Uniform shear flow (docs/method.md §13): the steady state of a sheared
//! gas in one homogeneous cell against linear Grad, its exact energy
//! balance, its approach from two initial temperatures, a run resumed
//! bitwise and hard cases (the GPU's twin runs in `tests/gpu.rs`). The tolerances are the runs'
//! own error bars (4σ), plus, against the theory, the closure's measured
//! error (docs/method.md §13's table: a* 1–11 % above Grad's from α = 0.9
//! to 0.5).

mod common;

use granwgpu::shear::ShearTheory;
use granwgpu::simulation::Outcome;
use granwgpu::{Backend, Dimension, RunOptions, Scene, Simulation};
use std::path::Path;

/// A sheared gas of N spheres (or disks) at α, its rate a* = `reduced` at T0.
fn sheared(alpha: f64, d: u32, reduced: f64, n: u32, extra: &str) -> String {
    format!(
        "version = 1
[system]
dimension = {d}
alpha = {alpha}
{extra}
[geometry]
kind = \"homogeneous\"
particles = {n}
[dynamics]
representation = \"cooling\"
shear = {{ reduced_rate = {reduced} }}
[run]
trajectories = 8
seed = 3
equilibrate = {{ collisions_per_particle = 40 }}
sample = {{ collisions_per_particle = 150 }}
"
    )
}

/// The same gas in a box of 4 × 4 × 4 cells of side 0.2 (20 particles a
/// cell: N = 1280) with Lees–Edwards boundaries in y: small enough that
/// the homogeneous shear flow is stable in it.
fn sheared_box(alpha: f64, reduced: f64, extra: &str) -> String {
    sheared(alpha, 3, reduced, 1280, extra).replace(
        "kind = \"homogeneous\"\nparticles = 1280",
        "kind = \"box\"\ncells = [4, 4, 4]\nlengths = [0.8, 0.8, 0.8]\nparticles_per_cell = 20",
    )
}

fn run(text: &str) -> Outcome {
    run_with_series(text).0
}

/// The outcome and the temperature of each sample (ensemble means).
fn run_with_series(text: &str) -> (Outcome, Vec<f64>) {
    let scene = Scene::parse(text, Path::new("shear"), &[]).unwrap();
    let mut sim = Simulation::new(&scene, Backend::Cpu).unwrap();
    let o = sim.run(&RunOptions::default()).unwrap();
    (o, sim.series().iter().map(|r| r.temperature.mean).collect())
}

fn get(o: &Outcome, name: &str) -> granwgpu::stats::Estimate {
    *o.results.observables.get(name).unwrap_or_else(|| panic!("no observable {name}"))
}

/// The steady USF of spheres at α = 0.9 and disks at α = 0.7: heating and
/// cooling balance within 4σ; a*, η*, P*_xx, P*_yy within 4σ plus the
/// closure's error (4 % and 8 %) of linear Grad's; and what linear Grad
/// misses, P*_zz > P*_yy (the second normal stress difference of the
/// Boltzmann equation) by more than 5σ, and a positive kurtosis.
#[test]
fn the_steady_shear_flow_balances_and_follows_grad() {
    for (alpha, d, slack) in [(0.9, Dimension::Three, 0.04), (0.7, Dimension::Two, 0.08)] {
        let g = ShearTheory::grad(alpha, d);
        let o = run(&sheared(alpha, d.count() as u32, g.reduced_rate, 1000, ""));
        let balance = get(&o, "shear_energy_balance");
        assert!(balance.mean.abs() < 4.0 * balance.stderr + 1e-3, "{d:?} balance {balance}");
        for (name, theory) in [
            ("reduced_shear_rate", g.reduced_rate),
            ("reduced_viscosity", g.viscosity),
            ("pressure_xx", g.pressure_xx),
            ("pressure_yy", g.pressure_yy),
            ("shear_cooling_rate", g.cooling_rate),
        ] {
            let x = get(&o, name);
            assert!(
                (x.mean - theory).abs() < 4.0 * x.stderr + slack * theory.abs(),
                "{d:?} {name}: {x} vs Grad {theory}"
            );
        }
        if d == Dimension::Three {
            let n2 = get(&o, "second_normal_stress_difference");
            assert!(n2.mean < -5.0 * n2.stderr, "P*_yy − P*_zz = {n2}: linear Grad's 0, the Boltzmann gas's < 0");
        }
        let a2 = get(&o, "a2");
        assert!(a2.mean > 5.0 * a2.stderr, "a2 = {a2}");
        // Each velocity marginal is non-Gaussian too, K_a > 0 by more than
        // 3σ (K_x is the smallest: 0.010 ± 0.003 here, 0.0151 ± 0.0016 in
        // the validation run), but less so than the whole, by more than 4σ:
        // the stresses' anisotropy adds to a2.
        let axes: &[&str] = if d == Dimension::Three { &["x", "y", "z"] } else { &["x", "y"] };
        for axis in axes {
            let k = get(&o, &format!("cumulant_{axis}"));
            let gap = (a2.mean - k.mean) / (a2.stderr.powi(2) + k.stderr.powi(2)).sqrt();
            assert!(k.mean > 3.0 * k.stderr && gap > 4.0, "{d:?}: K_{axis} = {k}, a2 = {a2}");
        }
        assert!(o.results.theory.contains_key("reduced_shear_rate"));
    }
}

/// The velocity marginals of the steady USF at α = 0.5
/// (`observe.velocity_pdf`): each axis's ⟨x²⟩ is the run's P*_aa to
/// round-off (the same samples' own T), the histogram holds all but the
/// far tail, and
/// the distribution's departure is measured, not assumed: every axis's
/// tail P(|c_a| > 3√T) exceeds the Gaussian of the same variance by more
/// than 5σ (K_a > 0), the Gram–Charlier form with the measured K_a is
/// closer to the histogram than the Gaussian (χ² per bin at most a third),
/// and linear Grad's marginal is the worst of the three.
#[test]
fn the_sheared_marginals_have_overpopulated_tails() {
    let g = ShearTheory::grad(0.5, Dimension::Three);
    let o = run(&sheared(0.5, 3, g.reduced_rate, 1000, "[observe]\nvelocity_pdf = true"));
    let v = o.results.velocity_pdf.as_ref().expect("the marginals were asked for");
    assert_eq!(v.axes.len(), 3);
    let w = granwgpu::velocity_pdf::bin_width();
    for m in &v.axes {
        let p = get(&o, &format!("pressure_{0}{0}", m.axis));
        assert!((m.variance.mean - p.mean).abs() < 1e-10, "{}: {:?} vs {p}", m.axis, m.variance);
        let norm: f64 = m.density.iter().map(|d| d.mean * w).sum();
        // All but the far tail beyond |x| = 6 (1.3 × 10⁻⁴ of x's here).
        assert!(norm <= 1.0 + 1e-12 && norm > 0.999, "{}: norm {norm}", m.axis);
        assert!(
            m.tail.mean - m.tail_gaussian > 5.0 * m.tail.stderr,
            "{}: tail {} vs {}",
            m.axis,
            m.tail,
            m.tail_gaussian
        );
        let (gauss, grad, gc) =
            (m.gaussian_distance.chi2_per_dof, m.grad_distance.chi2_per_dof, m.gram_charlier_distance.chi2_per_dof);
        assert!(gc < gauss / 3.0 && grad > gauss, "{}: chi2 Gaussian {gauss}, Grad {grad}, Gram-Charlier {gc}", m.axis);
    }
}

/// Lees–Edwards boundaries (docs/method.md §13): in a box too small for
/// the sheared gas's instability the steady state is the homogeneous one
/// (a*, η*, the stresses and T of the same N within 4σ of both runs'
/// errors), its energy balance holds within 4σ, momentum is conserved to
/// round-off, and the peculiar flow carries a small share of the energy
/// (no spurious flow at the sliding faces).
#[test]
fn a_small_lees_edwards_box_is_the_homogeneous_shear() {
    let a = ShearTheory::grad(0.9, Dimension::Three).reduced_rate;
    let (boxed, one) = (run(&sheared_box(0.9, a, "")), run(&sheared(0.9, 3, a, 1280, "")));
    for name in common::SHEAR_OBSERVABLES {
        let (x, y) = (get(&boxed, name), get(&one, name));
        let z = (x.mean - y.mean).abs() / (x.stderr.powi(2) + y.stderr.powi(2)).sqrt();
        assert!(z < 4.0, "{name}: box {x} vs one cell {y} ({z:.1} sigma)");
    }
    let balance = get(&boxed, "shear_energy_balance");
    assert!(balance.mean.abs() < 4.0 * balance.stderr + 1e-3, "box balance {balance}");
    assert!(boxed.results.max_momentum < 1e-10, "|P|/(N v_T) = {:e}", boxed.results.max_momentum);
    // The flow's share of the energy is that of independent particles,
    // 1/N̄_c = 0.05 (measured 0.0499 ± 0.0001), not that of a shear band.
    let flow = get(&boxed, "flow_energy_fraction");
    assert!(flow.mean < 0.05 + 4.0 * flow.stderr + 0.002, "flow energy fraction {flow}");
}

/// The same rate from a gas 4 times colder and one 4 times hotter than its
/// steady state: both settle at the same a* and T (within 4σ of each
/// other), the cold one heated, the hot one cooled.
#[test]
fn two_initial_temperatures_reach_one_steady_state() {
    let g = ShearTheory::grad(0.8, Dimension::Three);
    let rate = 0.5;
    let ts = g.steady_temperature(rate);
    let at = |t0: f64| {
        let text = sheared(0.8, 3, 1.0, 1000, &format!("initial_temperature = {t0}"))
            .replace("shear = { reduced_rate = 1 }", &format!("shear = {{ rate = {rate} }}"))
            .replace("collisions_per_particle = 40", "collisions_per_particle = 80");
        run_with_series(&text)
    };
    let ((cold, cold_t), (hot, hot_t)) = (at(0.25 * ts), at(4.0 * ts));
    for name in ["reduced_shear_rate", "temperature", "pressure_xy"] {
        let (a, b) = (get(&cold, name), get(&hot, name));
        let z = (a.mean - b.mean).abs() / (a.stderr.powi(2) + b.stderr.powi(2)).sqrt();
        assert!(z < 4.0, "{name}: from below {a}, from above {b} ({z:.1} sigma)");
    }
    let (c0, c1) = (cold_t[0], *cold_t.last().unwrap());
    let (h0, h1) = (hot_t[0], *hot_t.last().unwrap());
    assert!(c1 > 2.0 * c0 && h1 < 0.5 * h0, "cold {c0} -> {c1}, hot {h0} -> {h1}");
}

/// The approach itself (docs/method.md §13, `scripts/shear-approach.sh`):
/// from 4 T_s(Grad) at α = 0.9, θ = T/T_s with the run's own T_s (its
/// mean over t = 40–60) at reduced times t ν₀(T_s) = 5, 10, 20 follows linear
/// Grad's moment equations started from the same θ0 within 4σ plus 1 %
/// (the script measured 0.2–0.9 %).
#[test]
fn the_approach_follows_linear_grads_moment_equations() {
    let (alpha, rate) = (0.9, 0.7194);
    let g = ShearTheory::grad(alpha, Dimension::Three);
    let ts_grad = g.steady_temperature(rate);
    let t0 = 4.0 * ts_grad;
    let text = sheared(alpha, 3, 1.0, 2000, &format!("initial_temperature = {t0}"))
        .replace("shear = { reduced_rate = 1 }", &format!("shear = {{ rate = {rate} }}"))
        .replace("trajectories = 8", "trajectories = 16")
        .replace("equilibrate = { collisions_per_particle = 40 }", "equilibrate = { steps = 0 }")
        .replace("sample = { collisions_per_particle = 150 }", "sample = { time = 60 }");
    let scene = Scene::parse(&text, Path::new("shear"), &[]).unwrap();
    let mut sim = Simulation::new(&scene, Backend::Cpu).unwrap();
    sim.run(&RunOptions::default()).unwrap();
    let series = sim.series();
    let late: Vec<f64> = series.iter().filter(|r| r.time >= 40.0).map(|r| r.temperature.mean).collect();
    let ts = late.iter().sum::<f64>() / late.len() as f64;
    let nu = granwgpu::shear::nu0(Dimension::Three, ts);
    let theta0 = series[0].temperature.mean / ts;
    let reduced = [5.0, 10.0, 20.0];
    let grad =
        g.approach(rate, theta0 * ts_grad, &reduced.map(|s| s / granwgpu::shear::nu0(Dimension::Three, ts_grad)));
    for (s, gp) in reduced.iter().zip(&grad) {
        let r = series.iter().min_by(|a, b| (a.time - s / nu).abs().total_cmp(&(b.time - s / nu).abs())).unwrap();
        let (m, e) = (r.temperature.mean / ts, r.temperature.stderr / ts);
        let th = gp.temperature / ts_grad;
        assert!((m - th).abs() < 4.0 * e + 0.01 * th, "t nu0 = {s}: theta {m:.4} ± {e:.4} against Grad's {th:.4}");
    }
    assert!(theta0 > 3.5 && (ts / ts_grad - 0.97).abs() < 0.02, "theta0 {theta0}, T_s/T_s(Grad) {}", ts / ts_grad);
}

/// Strong inelasticity (α = 0.1, a* ≈ 1.1) and a shear far above the
/// steady one (a* = 5 at T0, which heats the gas 190-fold: a time step of
/// 0.002 for its collision time, and 0.01 refused by name): finite
/// results, the steady balance within 4σ, and momentum conserved to
/// round-off.
#[test]
fn strong_inelasticity_and_strong_shear_stay_finite_and_balanced() {
    let strong = sheared(0.9, 3, 5.0, 500, "");
    let e = Scene::parse(&strong, Path::new("strong"), &[]).unwrap().resolve().expect_err("refused").to_string();
    assert!(e.contains("dynamics.time_step = 0.01") && e.contains("use time_step <="), "{e}");
    let weak = ShearTheory::grad(0.1, Dimension::Three).reduced_rate;
    for (alpha, reduced, dt) in [(0.1, weak, 0.01), (0.9, 5.0, 0.002)] {
        let text = sheared(alpha, 3, reduced, 500, "")
            .replace("collisions_per_particle = 40", "collisions_per_particle = 100")
            .replace("[run]", &format!("time_step = {dt}\n[run]"));
        let o = run(&text);
        for (name, e) in &o.results.observables {
            assert!(e.mean.is_finite() && e.stderr.is_finite(), "α = {alpha}: {name} = {e}");
        }
        let balance = get(&o, "shear_energy_balance");
        assert!(balance.mean.abs() < 4.0 * balance.stderr + 2e-3, "α = {alpha}, a*(T0) = {reduced}: balance {balance}");
        assert!(o.results.max_momentum < 1e-10, "α = {alpha}: |P|/(N v_T) = {:e}", o.results.max_momentum);
    }
}

/// A sheared run stopped at a checkpoint and resumed, and the same run in
/// three shards merged, are bitwise the run in one go: in one cell and in
/// a Lees–Edwards box (whose images' offset is the clock's, step by step).
#[test]
fn a_sheared_run_resumed_is_bitwise_the_run_in_one_go() {
    let short = |t: String| t.replace("collisions_per_particle = 150", "collisions_per_particle = 40");
    // The box's run carries the velocity marginals through the checkpoint
    // and the shards' merge.
    let marginals = "[observe]\nvelocity_pdf = true";
    for (text, name) in
        [(short(sheared(0.8, 3, 0.5, 300, "")), "one-cell"), (short(sheared_box(0.8, 0.5, marginals)), "box")]
    {
        resumed_and_merged_bitwise(&text, name);
    }
}

fn resumed_and_merged_bitwise(text: &str, name: &str) {
    let text = text.to_string();
    let scene = Scene::parse(&text, Path::new("shear-resume"), &[]).unwrap();
    let s = scene.resolve().unwrap();
    let whole = Simulation::new(&scene, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap();
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("shear-resume-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let stop = s.schedule.equilibrate_steps + (s.schedule.sample_steps / 2).next_multiple_of(s.schedule.sample_every);
    let opts = RunOptions {
        checkpoint: Some((dir.clone(), scene.clone())),
        stop_at_step: Some(stop),
        ..RunOptions::default()
    };
    let first = Simulation::new(&scene, Backend::Cpu).unwrap().run(&opts).unwrap();
    assert!(first.interrupted && first.steps_done == stop);
    let ck = granwgpu::checkpoint::read(&dir, granwgpu::checkpoint::Which::Latest).unwrap();
    let resumed = Simulation::resume(ck, Backend::Cpu, None).unwrap().run(&RunOptions::default()).unwrap();
    for (k, v) in &whole.results.observables {
        assert_eq!(v, &resumed.results.observables[k], "{name}: {k} differs after the resume");
    }
    assert_eq!(whole.results.velocity_pdf, resumed.results.velocity_pdf, "{name}: the marginals after the resume");
    assert!(whole.results.observables.contains_key("pressure_xy"));
    let dirs: Vec<_> = (0..3).map(|k| dir.join(format!("shard-{k}"))).collect();
    for (k, d) in dirs.iter().enumerate() {
        let setup = s.shard(granwgpu::scene::Shard { index: k as u32, count: 3 }).unwrap();
        let mut sim = Simulation::from_setup(setup, Backend::Cpu).unwrap();
        let o = sim.run(&RunOptions::default()).unwrap();
        granwgpu::shard::ShardFile::new(&scene, sim.setup(), sim.observer(), &o, sim.notes()).write(d).unwrap();
    }
    let merged = granwgpu::merge(&dirs, false).unwrap();
    for (k, v) in &whole.results.observables {
        assert_eq!(v, &merged.outcome.results.observables[k], "{name}: {k} differs in the merge of three shards");
    }
    assert_eq!(whole.results.velocity_pdf, merged.outcome.results.velocity_pdf, "{name}: the marginals merged");
}

/// A sheared box gets Lees–Edwards boundaries at the scene's rate; flat
/// cells that the flow shears apart by more than their width per step
/// (a Δy Δs > Δx) are warned with the time step to use, cubic ones not;
/// layers are refused by name (`tests/scenes/bad/shear-in-layers.toml`).
#[test]
fn a_sheared_box_has_sliding_images_and_warns_of_flat_cells() {
    let flat = |cells: &str| {
        format!(
            "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"box\"
cells = {cells}
lengths = [0.8, 2.5, 0.2]
particles_per_cell = 20
[dynamics]
representation = \"cooling\"
time_step = 0.01
shear = {{ rate = 3.0 }}
"
        )
    };
    let s = Scene::parse(&flat("[16, 1, 1]"), Path::new("flat"), &[]).unwrap().resolve().unwrap();
    let le = s.domain.grid().and_then(|g| g.lees_edwards()).expect("Lees–Edwards boundaries");
    assert_eq!(le.rate, 3.0);
    let w = s.warnings.iter().find(|w| w.contains("shears a cell's particles")).expect("a warning");
    assert!(w.contains("0.075 apart") && w.contains("use time_step <= 0.0067"), "{w}");
    let s = Scene::parse(&flat("[16, 25, 1]"), Path::new("fine"), &[]).unwrap().resolve().unwrap();
    assert!(!s.warnings.iter().any(|w| w.contains("shears a cell's particles")), "{:?}", s.warnings);
    let homogeneous = Scene::parse(&sheared(0.9, 3, 0.36, 100, ""), Path::new("one"), &[]).unwrap();
    assert!(homogeneous.resolve().unwrap().domain.grid().is_none());
}
