//! Validation: physics of the CPU reference engine against first-Sonine
//! theory (docs/method.md §5). Determinism is in determinism.rs,
//! the command line in cli.rs.
//!
//! Run with `cargo test --release`: each test simulates a few 10⁶–10⁷
//! collisions. Tolerances are the requirement of the foundation issue or a
//! multiple of the run's own standard error, whichever the test names; seeds
//! are fixed, so every test is deterministic.

use granwgpu::observe::Phase;
use granwgpu::simulation::Outcome;
use granwgpu::stats::Estimate;
use granwgpu::{Backend, RunOptions, Scene, Simulation, theory};
use std::path::Path;

fn scene(text: &str) -> Scene {
    Scene::parse(text, Path::new("test"), &[]).unwrap()
}

fn run(text: &str) -> (Simulation, Outcome) {
    let mut sim = Simulation::new(&scene(text), Backend::Cpu).unwrap();
    let o = sim.run(&RunOptions::default()).unwrap();
    (sim, o)
}

fn obs(o: &Outcome, name: &str) -> Estimate {
    *o.results.observables.get(name).unwrap_or_else(|| panic!("no observable {name}"))
}

fn homogeneous_steady(alpha: f64, n: u32, cpp: f64) -> String {
    format!(
        "version = 1
[system]
alpha = {alpha}
[geometry]
kind = \"homogeneous\"
particles = {n}
[dynamics]
time_step = 0.005
[run]
trajectories = 8
seed = 11
equilibrate = {{ collisions_per_particle = 30 }}
sample = {{ collisions_per_particle = {cpp} }}
"
    )
}

/// α = 1 relaxes a shell distribution (a2 = −2/5) to a Maxwellian (a2 = 0).
#[test]
fn elastic_gas_relaxes_to_maxwellian() {
    let (sim, o) = run("version = 1
[system]
alpha = 1.0
initial_distribution = \"shell\"
[geometry]
kind = \"homogeneous\"
particles = 2000
[run]
trajectories = 8
seed = 5
equilibrate = { collisions_per_particle = 20 }
sample = { collisions_per_particle = 200 }
");
    let first = &sim.series()[0];
    assert!((first.a2 + 0.4).abs() < 0.01, "initial a2 = {}", first.a2);
    let a2 = obs(&o, "a2");
    assert!(a2.z(0.0) < 3.0, "a2 = {a2}");
    assert!(a2.stderr < 2e-3, "a2 error bar too wide to test anything: {a2}");
    // Elastic collisions conserve the energy exactly (no injection: zeta0 = 0).
    let e = obs(&o, "energy_per_particle");
    assert!((e.mean - first.energy_per_particle.mean).abs() < 1e-10, "{e}");
}

/// Cooling representation: T(t) follows Haff's law, and ζ* from its slope
/// agrees with the first-Sonine value within 0.5 % at α = 0.9.
#[test]
fn cooling_follows_haff_law() {
    let (_, o) = run("version = 1
[system]
alpha = 0.9
[geometry]
kind = \"homogeneous\"
particles = 4000
[dynamics]
representation = \"cooling\"
time_step = 0.005
[run]
trajectories = 8
seed = 3
equilibrate = { collisions_per_particle = 10 }
sample = { collisions_per_particle = 100 }
[observe]
every = 20
");
    let h = o.results.haff.as_ref().unwrap();
    let zs = theory::zeta_star(0.9);
    assert!(h.zeta_star.stderr < 0.002 * zs, "{}", h.zeta_star);
    assert!((h.zeta_star.mean / zs - 1.0).abs() < 0.005, "Haff zeta* = {} vs {zs}", h.zeta_star);
    // The energy-loss estimate agrees too, and the law holds along the run.
    let z = obs(&o, "zeta_star");
    assert!((z.mean / zs - 1.0).abs() < 0.005, "zeta* = {z} vs {zs}");
    assert!(h.max_relative_deviation < 0.01, "{}", h.max_relative_deviation);
}

/// Steady representation at α = 0.8: the temperature is stationary, the
/// loss balances the injection (ζ = 2γ), ζ* matches first Sonine within
/// 0.5 %, a2 within 0.005, and the collision frequency within 0.5 %.
#[test]
fn steady_state_at_alpha_08() {
    let alpha = 0.8;
    let n = 4000;
    let (sim, o) = run(&homogeneous_steady(alpha, n, 500.0));
    let gamma = sim.setup().dynamics.gamma;
    let zeta = obs(&o, "zeta");
    assert!(zeta.z(2.0 * gamma) < 3.0, "zeta = {zeta}, 2 gamma = {}", 2.0 * gamma);
    // Stationarity: the two halves of the sampling window agree.
    let series = sim.series();
    let rows: Vec<_> = series.iter().filter(|r| r.phase == Phase::Sample).collect();
    let half = rows.len() / 2;
    let mean = |r: &[&granwgpu::observe::SeriesRow]| r.iter().map(|x| x.temperature.mean).sum::<f64>() / r.len() as f64;
    let (t1, t2) = (mean(&rows[..half]), mean(&rows[half..]));
    let t = obs(&o, "temperature");
    assert!((t1 - t2).abs() < 4.0 * t.stderr * 2f64.sqrt(), "T drifts: {t1} -> {t2} ({t})");
    let zs = theory::zeta_star(alpha);
    let z = obs(&o, "zeta_star");
    assert!((z.mean / zs - 1.0).abs() < 0.005, "zeta* = {z} vs {zs}");
    let a2 = obs(&o, "a2");
    assert!(a2.stderr < 1e-3, "{a2}");
    assert!((a2.mean - theory::a2(alpha)).abs() < 0.005, "a2 = {a2} vs {}", theory::a2(alpha));
    // ν* = 2√(2π)(1 − a2/16), times (N − 1)/N for one cell of N particles.
    let nu = obs(&o, "collision_frequency");
    let nu_th = theory::collision_frequency(alpha) * (n as f64 - 1.0) / n as f64;
    assert!((nu.mean / nu_th - 1.0).abs() < 0.005, "nu* = {nu} vs {nu_th}");
}

/// The same at α = 0.9 (a2 and ν*; ζ* is tested at 0.8 and by Haff's law).
#[test]
fn steady_state_at_alpha_09() {
    let alpha = 0.9;
    let n = 4000;
    let (_, o) = run(&homogeneous_steady(alpha, n, 500.0));
    let a2 = obs(&o, "a2");
    assert!((a2.mean - theory::a2(alpha)).abs() < 0.005, "a2 = {a2}");
    let nu = obs(&o, "collision_frequency");
    let nu_th = theory::collision_frequency(alpha) * (n as f64 - 1.0) / n as f64;
    assert!((nu.mean / nu_th - 1.0).abs() < 0.005, "nu* = {nu} vs {nu_th}");
    let zs = theory::zeta_star(alpha);
    let z = obs(&o, "zeta_star");
    assert!((z.mean / zs - 1.0).abs() < 0.005, "zeta* = {z} vs {zs}");
}

/// The total momentum stays at round-off over a long steady run (e^{γs}
/// amplifies it by e^{146} over these 400 time units at α = 0.75), and without the
/// recentre stage it does not: the test can fail.
#[test]
fn momentum_stays_at_round_off() {
    let text = |recentre: u32, time: f64| {
        format!(
            "version = 1
[system]
alpha = 0.75
[geometry]
kind = \"layers\"
layer_width = 0.1
length = 1.0
particles_per_cell = 20
[dynamics]
time_step = 0.02
recentre_every = {recentre}
[run]
trajectories = 2
equilibrate = {{ steps = 0 }}
sample = {{ time = {time} }}
[observe]
every = 100
"
        )
    };
    let (_, o) = run(&text(10, 400.0));
    assert!(o.results.max_momentum < 1e-13, "|P|/(N v_T) = {:e}", o.results.max_momentum);
    // e^{0.365 × 100} ≈ 10^{16}: round-off momentum becomes of order one.
    let (_, o) = run(&text(0, 100.0));
    assert!(o.results.max_momentum > 1e-3, "without recentre |P| = {:e}", o.results.max_momentum);
}

/// The homogeneous steady state's total energy is Gaussian within errors
/// (N = 2000: the skewness of a sum of N kinetic energies, ≈ 2/√(3N/2) =
/// 0.04, is below what 16 trajectories resolve), the BHP form is not; and a
/// scene that does not ask for the distribution gets none.
#[test]
fn homogeneous_energy_is_gaussian() {
    let text = homogeneous_steady(0.9, 2000, 600.0).replace("trajectories = 8", "trajectories = 16");
    let (_, plain) = run(&text);
    assert!(plain.results.energy_pdf.is_none());
    let (_, o) = run(&format!("{text}[observe]\nenergy_pdf = true\n"));
    let pdf = o.results.energy_pdf.expect("energy_pdf was asked for");
    eprintln!(
        "samples {}, skewness {}, kurtosis {}, chi2/dof gauss {:?}, bhp {:?}",
        pdf.samples, pdf.skewness, pdf.excess_kurtosis, pdf.gaussian, pdf.bhp
    );
    let band = |d: &granwgpu::pdf::Distance| 1.0 + 5.0 * (2.0 / d.dof as f64).sqrt();
    assert!(pdf.gaussian.dof >= 20, "{:?}", pdf.gaussian);
    assert!(pdf.gaussian.chi2_per_dof < band(&pdf.gaussian), "{:?}", pdf.gaussian);
    assert!(pdf.bhp.chi2_per_dof > band(&pdf.bhp), "{:?}", pdf.bhp);
    assert!(pdf.skewness.mean.abs() < 4.0 * pdf.skewness.stderr + 0.04, "{}", pdf.skewness);
    assert!(pdf.excess_kurtosis.mean.abs() < 4.0 * pdf.excess_kurtosis.stderr, "{}", pdf.excess_kurtosis);
}

fn rough(alpha: f64, beta: f64, extra: &str) -> String {
    format!(
        "version = 1
[system]
alpha = {alpha}
roughness = {{ beta = {beta}, inertia = 0.4{extra} }}
[geometry]
kind = \"homogeneous\"
particles = 2000
[run]
trajectories = 8
seed = 12
equilibrate = {{ collisions_per_particle = 40 }}
sample = {{ collisions_per_particle = 150 }}
"
    )
}

/// Elastic, perfectly rough spheres exchange energy between translation and
/// rotation without losing any: from T_rot = T_tr/5 they relax to
/// equipartition, the exact equilibrium, with Maxwellian velocities and
/// spins (a2 = a2_rot = 0, no correlation), each within 4 of its errors.
#[test]
fn elastic_rough_spheres_relax_to_equipartition() {
    let (_, o) = run(&rough(1.0, 1.0, ", initial_rotational_temperature = 0.1"));
    let ratio = obs(&o, "temperature_ratio");
    assert!((ratio.mean - 1.0).abs() < 4.0 * ratio.stderr, "T_rot/T_tr = {ratio}");
    for (name, want) in [("a2", 0.0), ("a2_rot", 0.0), ("spin_velocity_correlation", 0.0)] {
        let e = obs(&o, name);
        assert!((e.mean - want).abs() < 4.0 * e.stderr, "{name} = {e}");
    }
    // Energy flows between translation and rotation, and none is lost.
    let t = &o.results.totals;
    assert!(t.rot_loss.abs() > 1e3 * (t.loss + t.rot_loss).abs(), "lost {} + {}", t.loss, t.rot_loss);
    assert!((t.loss + t.rot_loss).abs() < 1e-9 * t.energy_time, "lost {} + {}", t.loss, t.rot_loss);
}

/// The HCS of rough spheres in the steady representation (α = 0.9, β = 0):
/// both temperatures cool at one rate (ζ_rot/ζ_tr = 1 within 4 errors, an
/// identity of a steady state), T_rot/T_tr deviates from the Maxwellian
/// theory by the measured (docs/effects.md) −4.62 ± 0.07 % (a run 9 times longer)
/// within 4 of the two runs' combined errors, and the rotational
/// distribution is clearly non-Maxwellian (a2_rot > 10 errors).
#[test]
fn rough_hcs_against_the_maxwellian_theory() {
    let (sim, o) = run(&rough(0.9, 0.0, ""));
    let th = sim.setup().rough().unwrap().temperature_ratio();
    let ratio = obs(&o, "temperature_ratio");
    let (measured, measured_err) = (-0.0462, 0.0007);
    let (dev, dev_err) = (ratio.mean / th - 1.0, ratio.stderr / th);
    let band = 4.0 * (dev_err.powi(2) + measured_err * measured_err).sqrt();
    assert!((dev - measured).abs() < band, "T_rot/T_tr = {ratio}: {dev:+.4} from theory {th}, measured {measured}");
    let z = obs(&o, "zeta_ratio");
    assert!((z.mean - 1.0).abs() < 4.0 * z.stderr, "zeta_rot/zeta_tr = {z}");
    let a2r = obs(&o, "a2_rot");
    assert!(a2r.mean > 10.0 * a2r.stderr, "a2_rot = {a2r}");
    assert_eq!(o.results.theory["temperature_ratio"], th);
}

/// β = −1 (smooth) is today's engine bit for bit: no spins, no new stage,
/// the same numbers.
#[test]
fn smooth_roughness_is_the_smooth_engine_bitwise() {
    let base = homogeneous_steady(0.9, 500, 30.0);
    let (s1, a) = run(&base);
    let (s2, b) = run(&base.replace("alpha = 0.9\n", "alpha = 0.9\nroughness = { beta = -1.0 }\n"));
    assert!(s2.setup().physics.roughness.is_none());
    assert_eq!(
        serde_json::to_string(&a.results).unwrap(),
        serde_json::to_string(&b.results).unwrap(),
        "beta = -1 changed the results"
    );
    assert_eq!(s1.plan().stages, s2.plan().stages);
}

/// The white-noise steady state (α = 0.5): the temperature balances the
/// heating ξ²(1 − 1/N) against ζ*_wn √(2T) T, and a2 takes the van
/// Noije–Ernst heated value, within 4 of the run's errors, and differs from
/// the free HCS value (twice as large) by far more than that. (The
/// first-Sonine a2 is itself off by 0.6–1.0 × 10⁻³ at α = 0.5–0.9, 2.6–4.8
/// errors of a run 8 times longer: measured in docs/effects.md; this run's 4σ
/// band, about 2.4 × 10⁻³, is its own error bar, not widened for that.)
#[test]
fn white_noise_steady_state() {
    white_noise_steady_state_kicked_every(1);
}

/// The same with the kicks every 5 steps (5 Δs = 0.05, each with five
/// steps' variance): their splitting error is not resolved at this length
/// (docs/effects.md measures it: at 10 steps a2 moves by −6 × 10⁻⁴), so the
/// same 4σ bands hold.
#[test]
fn white_noise_steady_state_with_kicks_every_five_steps() {
    white_noise_steady_state_kicked_every(5);
}

/// One cell of 2000 particles of dimension `d` at α, kicked with strength
/// ξ² every `k` steps, 8 trajectories of 400 collisions per particle.
fn kicked_cell(d: u32, alpha: f64, strength: f64, k: u64) -> String {
    format!(
        "version = 1
[system]
dimension = {d}
alpha = {alpha}
[geometry]
kind = \"homogeneous\"
particles = 2000
[dynamics]
representation = \"cooling\"
thermostat = {{ kind = \"white-noise\", strength = {strength}, kick_every = {k} }}
[run]
trajectories = 8
seed = 13
equilibrate = {{ collisions_per_particle = 40 }}
sample = {{ collisions_per_particle = 400 }}
"
    )
}

fn white_noise_steady_state_kicked_every(k: u64) {
    let alpha = 0.5;
    let n = 2000.0;
    let strength = theory::white_noise_strength(alpha, 0.5, n);
    let (s, o) = run(&kicked_cell(3, alpha, strength, k));
    let t = obs(&o, "temperature");
    let t_th = theory::white_noise_temperature(alpha, strength, n);
    assert!((t_th - 0.5).abs() < 1e-12);
    assert!((t.mean - t_th).abs() < 4.0 * t.stderr, "T = {t}, theory {t_th}");
    let a2 = obs(&o, "a2");
    let (wn, hcs) = (theory::a2_white_noise(alpha), theory::a2(alpha));
    assert!((a2.mean - wn).abs() < 4.0 * a2.stderr, "a2 = {a2}, white-noise theory {wn}");
    assert!((a2.mean - hcs).abs() > 4.0 * a2.stderr, "a2 = {a2} cannot tell the HCS value {hcs}");
    assert!(o.results.stationarity.as_ref().unwrap().stationary);
    assert_eq!(s.plan().kick_every, k);
}

/// Hard disks under the white-noise thermostat (α = 0.5, ξ² for T = 1/2 by
/// the d = 2 theory): T within 4σ of the balance, a2 of the d = 2 heated
/// first Sonine (0.0356) within 4σ + 0.001 (scripts/disks-white-noise-study.sh
/// measures the truncation at 0.0005–0.0009 at α = 0.5) and far from the
/// disks' HCS value (0.0829), momentum at the recentre's round-off.
#[test]
fn white_noise_steady_state_of_disks() {
    let (alpha, n) = (0.5, 2000.0);
    let hcs = theory::Hcs::new(alpha, granwgpu::Dimension::Two);
    let strength = hcs.white_noise_strength(0.5, n);
    let (_, o) = run(&kicked_cell(2, alpha, strength, 1));
    let (t, a2) = (obs(&o, "temperature"), obs(&o, "a2"));
    assert!((hcs.white_noise_temperature(strength, n) - 0.5).abs() < 1e-12);
    assert!((t.mean - 0.5).abs() < 4.0 * t.stderr, "T = {t}");
    let wn = hcs.a2_white_noise();
    assert!((a2.mean - wn).abs() < 4.0 * a2.stderr + 1e-3, "a2 = {a2}, white-noise theory {wn}");
    assert!((a2.mean - hcs.a2()).abs() > 10.0 * a2.stderr, "a2 = {a2} cannot tell the HCS value {}", hcs.a2());
    assert_eq!(o.results.theory["a2"], wn);
    assert!(o.results.max_momentum < 1e-2, "|P| = {:e}", o.results.max_momentum);
}
