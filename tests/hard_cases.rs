//! Hard cases that must stay numerically stable (CPU engine; the GPU versions
//! are in tests/gpu.rs). Each prints what it measured, for the record.

use granwgpu::cpu::CpuEngine;
use granwgpu::domain::Slabs;
use granwgpu::engine::Engine;
use granwgpu::plan::Plan;
use granwgpu::simulation::Outcome;
use granwgpu::{Backend, RunOptions, Scene, Setup, Simulation, theory};
use std::path::Path;

fn setup(text: &str) -> Setup {
    Scene::parse(text, Path::new("hard"), &[]).unwrap().resolve().unwrap()
}

fn run(s: Setup) -> Outcome {
    Simulation::from_setup(s, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap()
}

/// 10⁵ steps at α = 0.5 and 0.2 in layers: energy finite and stationary,
/// momentum at round-off (e^{γs} amplifies it by e^{330} at α = 0.2), a2
/// finite and near first Sonine, no NaN (a NaN would have stopped the run
/// with an error).
#[test]
fn long_steady_runs_at_strong_inelasticity() {
    for alpha in [0.5, 0.2] {
        let s = setup(&format!(
            "version = 1
[system]
alpha = {alpha}
[geometry]
kind = \"layers\"
length = 1.0
particles_per_cell = 20
[run]
trajectories = 2
seed = 3
equilibrate = {{ steps = 5000 }}
sample = {{ steps = 100000 }}
[observe]
every = 100
"
        ));
        // In the steady state the loss balances the injection: over a step
        // the stream multiplies E by e^{2γΔs} and the collide stage removes
        // it again, so ζ (referred to the stage-midpoint energy) is
        // (2/Δs) tanh(γΔs), up to the energy change across the window,
        // (E_0 − E_end)/(2γ T_window ⟨E⟩) per trajectory, whose spread
        // √2 σ_E/(2γ T_window) two trajectories cannot measure: it enters the band.
        let balance = 2.0 / s.dynamics.time_step * (s.dynamics.gamma * s.dynamics.time_step).tanh();
        let (gamma, window, m) =
            (s.dynamics.gamma, s.schedule.sample_steps as f64 * s.dynamics.time_step, s.execution.trajectories as f64);
        let o = run(s);
        let t = o.results.observables["temperature"];
        let zeta = o.results.observables["zeta"];
        let a2 = o.results.observables["a2"];
        let st = o.results.stationarity.as_ref().unwrap();
        eprintln!(
            "alpha {alpha}: T = {t}, a2 = {a2} (Sonine {:.4}), max |P|/(N v_T) = {:.1e}, drift {:.1} sigma",
            theory::a2(alpha),
            o.results.max_momentum,
            st.energy_drift_z
        );
        let sigma_e = o.results.observables["sigma_e2"].mean.sqrt();
        let ends = balance * std::f64::consts::SQRT_2 * sigma_e / (2.0 * gamma * window) / m.sqrt();
        let band = 4.0 * (zeta.stderr.powi(2) + ends.powi(2)).sqrt();
        eprintln!("alpha {alpha}: zeta = {zeta}, balance {balance}, window term {ends:.1e}");
        assert!((zeta.mean - balance).abs() < band, "alpha {alpha}: zeta = {zeta}, balance {balance} ± {band:.1e}");
        assert!(t.mean.is_finite() && t.stderr > 0.0, "alpha {alpha}: T = {t}");
        assert!(st.stationary, "alpha {alpha}: not stationary ({st:?})");
        assert!(o.results.max_momentum < 1e-12, "alpha {alpha}: |P| = {:e}", o.results.max_momentum);
        assert!((a2.mean - theory::a2(alpha)).abs() < 0.05, "alpha {alpha}: a2 = {a2}");
    }
}

/// A size beyond L_c is detected as unstable, not averaged.
#[test]
fn supercritical_size_is_reported_unstable() {
    let s = setup(
        "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length_over_lc = 1.05
particles_per_cell = 20
[run]
trajectories = 4
equilibrate = { time = 20.0 }
sample = { time = 300.0 }
[observe]
modes = 1
moments = false
",
    );
    assert!(s.warnings.iter().any(|w| w.contains("beyond the first-Sonine L_c")), "{:?}", s.warnings);
    let o = run(s);
    let st = o.results.stationarity.unwrap();
    eprintln!("1.05 L_c: mode growth x{:?} ({:?} sigma)", st.mode_growth_ratio, st.mode_growth_z);
    assert!(st.unstable && !st.stationary, "{st:?}");
    assert!(o.results.warnings.iter().any(|w| w.contains("vortices")));
}

/// N̄_c = 2 (many empty layers) and N̄_c = 1000: the collision frequency
/// stays at 2√(2π)(1 − a2/16)(N − 1)/N within 0.5 % (the foundation's
/// tolerance; the measured errors are 0.14 % and 0.005 %).
#[test]
fn extreme_layer_occupancies() {
    for (nbar, length, traj) in [(2, 4.0, 16), (1000, 0.4, 2)] {
        let s = setup(&format!(
            "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length = {length}
particles_per_cell = {nbar}
[run]
trajectories = {traj}
equilibrate = {{ time = 5.0 }}
sample = {{ time = 60.0 }}
"
        ));
        let n = s.physics.particles as f64;
        let o = run(s);
        let nu = o.results.observables["collision_frequency"];
        let th = theory::collision_frequency(0.9) * (n - 1.0) / n;
        eprintln!("N_c = {nbar}: nu* = {nu} (theory {th:.4})");
        assert!((nu.mean / th - 1.0).abs() < 0.005, "N_c = {nbar}: nu* = {nu} vs {th}");
        assert!(o.results.observables["temperature"].mean.is_finite());
    }
}

/// A layered scene of a single layer, in f32 (whose engine converts the
/// initial state, rebuilding the scratch buffers): it runs, and like a
/// homogeneous cell it keeps the collision frequency of theory within 3σ
/// (σ ≈ 0.2 % measured).
/// (It used to panic: the rebuilt layer scratch was empty for one layer.)
#[test]
fn single_layer_scene_runs_in_f32() {
    let s = setup(
        "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
layer_width = 0.04
length = 0.04
particles_per_cell = 500
[dynamics]
precision = \"f32\"
[run]
trajectories = 4
equilibrate = { time = 5.0 }
sample = { time = 40.0 }
",
    );
    assert_eq!(s.domain.cells(), 1);
    let n = s.physics.particles as f64;
    let o = run(s);
    let nu = o.results.observables["collision_frequency"];
    let th = theory::collision_frequency(0.9) * (n - 1.0) / n;
    eprintln!("one layer, f32: nu* = {nu} (theory {th:.4})");
    assert!((nu.mean - th).abs() < 3.0 * nu.stderr, "nu* = {nu} vs {th}");
}

/// A particle fast enough to cross many layers in one step is binned
/// correctly and counted.
#[test]
fn fast_particle_is_binned_and_counted() {
    let s = setup(
        "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length = 1.0
particles_per_cell = 20
[run]
trajectories = 1
equilibrate = { steps = 0 }
sample = { steps = 10 }
",
    );
    let plan = Plan::new(&s);
    let mut e = CpuEngine::<f64>::new(&s, &plan).unwrap();
    e.trajectories[0].state.particles.vx[0] = 60.0; // 0.6 l0 = 15 layers per step
    let c = e.trajectories[0].state.particles.kinetic_energy();
    e.trajectories[0].state.energy = c;
    e.advance(3).unwrap();
    let t = &e.trajectories[0];
    for l in 0..s.domain.cells() as usize {
        for i in t.state.offsets[l] as usize..t.state.offsets[l + 1] as usize {
            assert_eq!(
                Slabs::cell_of(t.state.particles.x[i], s.domain.slabs().unwrap().inv_width(), s.domain.cells())
                    as usize,
                l
            );
        }
    }
    let samples = e.sample().unwrap();
    assert!(samples[0].counters.multi_layer_crossings >= 1, "{:?}", samples[0].counters);
}

/// A g_max far below the real max |g| is raised without losing collisions:
/// in the first 20 steps (while g_max climbs from 0.3) the collision count of
/// an elastic Maxwellian gas matches the analytic rate 2√(2π)(N − 1)/N.
#[test]
fn gmax_raises_keep_the_collision_rate_unbiased() {
    let s = setup(
        "version = 1
[system]
alpha = 1.0
[geometry]
kind = \"homogeneous\"
particles = 2000
[run]
trajectories = 32
seed = 8
equilibrate = { steps = 0 }
sample = { steps = 20 }
",
    );
    let plan = Plan::new(&s);
    let mut e = CpuEngine::<f64>::new(&s, &plan).unwrap();
    for t in &mut e.trajectories {
        t.state.gmax.iter_mut().for_each(|g| *g = 0.3);
    }
    e.advance(20).unwrap();
    let samples = e.sample().unwrap();
    let n = s.physics.particles as f64;
    let coll: f64 = samples.iter().map(|x| x.counters.collisions as f64).sum();
    let raises: u64 = samples.iter().map(|x| x.counters.gmax_raises).sum();
    // Expected N ν t / 2 per trajectory, ν = 2√(2π)(N−1)/N at T = 1/2.
    let expected = s.execution.trajectories as f64 * n * theory::collision_frequency(1.0) * (n - 1.0) / n * 0.2 / 2.0;
    let sigma = expected.sqrt() * 1.5; // Poisson, inflated for pair correlations
    eprintln!("collisions {coll} vs {expected:.0} ± {sigma:.0}, {raises} raises");
    assert!(raises > 32, "g_max was never raised: the test exercises nothing");
    assert!((coll - expected).abs() < 4.0 * sigma, "collisions {coll} vs {expected:.0} ± {sigma:.0}");
}

/// Near L_c the energy relaxes in τ_E = 1/(2ζ*δL) (660 time units at
/// 0.997 L_c for α = 0.9): a scene that equilibrates for less than 3 τ_E is
/// warned when it is resolved, and one that equilibrates long enough is not.
#[test]
fn short_equilibration_near_lc_is_warned() {
    for (r, eq, warned) in [(0.99, 50.0, true), (0.997, 50.0, true), (0.99, 600.0, false), (0.8, 50.0, false)] {
        let s = setup(&format!(
            "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length_over_lc = {r}
particles_per_cell = 20
[run]
equilibrate = {{ time = {eq} }}
sample = {{ time = 1500.0 }}
"
        ));
        let tau = theory::energy_relaxation_time(0.9, s.domain.length()).unwrap();
        assert_eq!(
            s.warnings.iter().any(|w| w.contains("3 tau_E")),
            warned,
            "{r} L_c, {eq} vs tau_E {tau}: {:?}",
            s.warnings
        );
        assert_eq!(eq < 3.0 * tau, warned);
    }
}

/// f32 particle arithmetic (the GPU's precision) against the f64 reference
/// over 10⁵ steps: the same steady state within error bars, stationary (the
/// energy, accumulated in f64 from f32 velocities, does not drift), and
/// momentum at f32 round-off.
#[test]
fn f32_and_f64_agree_over_a_long_run() {
    let text = |precision: &str| {
        format!(
            "version = 1
[system]
alpha = 0.8
[geometry]
kind = \"layers\"
length = 1.0
particles_per_cell = 20
[dynamics]
precision = \"{precision}\"
[run]
trajectories = 8
seed = 12
equilibrate = {{ steps = 2000 }}
sample = {{ steps = 100000 }}
[observe]
every = 100
"
        )
    };
    let a = run(setup(&text("f64")));
    let b = run(setup(&text("f32")));
    assert_eq!(b.backend, "cpu (f32)");
    for name in ["temperature", "a2", "zeta_star", "collision_frequency"] {
        let (x, y) = (a.results.observables[name], b.results.observables[name]);
        let z = (x.mean - y.mean).abs() / (x.stderr.powi(2) + y.stderr.powi(2)).sqrt();
        eprintln!("{name}: f64 {x}, f32 {y} ({z:.1} sigma)");
        assert!(z < 3.5, "{name}: f64 {x} vs f32 {y}");
    }
    assert!(b.results.stationarity.as_ref().unwrap().stationary, "{:?}", b.results.stationarity);
    assert!(b.results.max_momentum < 1e-5, "f32 |P|/(N v_T) = {:e}", b.results.max_momentum);
}
