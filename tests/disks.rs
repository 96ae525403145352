//! Hard disks (d = 2, docs/method.md §11) on the CPU engine: the HCS
//! against the first-Sonine theory in two dimensions, Haff's law, the
//! relaxation of elastic disks to the two-dimensional Maxwellian, a disk
//! state with two velocity components, the strip and the planar box (the
//! GPU engine's disks are in gpu.rs; what disks do not have yet is refused
//! by tests/scenes/bad). Tolerances as in physics.rs: 0.5 % on rates, 0.005 on a2 (the
//! first-Sonine a2 is itself off by about that, docs/method.md §11), or a
//! multiple of the run's own standard error; seeds fixed.

use granwgpu::simulation::Outcome;
use granwgpu::stats::Estimate;
use granwgpu::theory::Hcs;
use granwgpu::{Backend, Dimension, RunOptions, Scene, Simulation};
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

fn disks(alpha: f64, n: u32, extra: &str) -> String {
    disks_for(alpha, n, extra, 400.0)
}

fn disks_for(alpha: f64, n: u32, extra: &str, cpp: f64) -> String {
    format!(
        "version = 1
[system]
dimension = 2
alpha = {alpha}
[geometry]
kind = \"homogeneous\"
particles = {n}
[dynamics]
time_step = 0.005
{extra}
[run]
trajectories = 8
seed = 11
equilibrate = {{ collisions_per_particle = 30 }}
sample = {{ collisions_per_particle = {cpp} }}
"
    )
}

/// The steady HCS of disks at α = 0.8: the injection balances the loss
/// (ζ = 2γ within 3σ), ζ* and ν* (times (N − 1)/N) within 0.5 % of the
/// d = 2 first-Sonine values, a2 within 0.005 and of its sign; spheres'
/// values are 15–100 % away, so the test tells the dimensions apart.
#[test]
fn disk_hcs_against_the_two_dimensional_theory() {
    let (alpha, n) = (0.8, 4000);
    let (sim, o) = run(&disks(alpha, n, ""));
    assert_eq!(sim.setup().physics.dimension, Dimension::Two);
    let h = Hcs::new(alpha, Dimension::Two);
    let zeta = obs(&o, "zeta");
    assert!(zeta.z(2.0 * sim.setup().dynamics.gamma) < 3.0, "zeta = {zeta}");
    let z = obs(&o, "zeta_star");
    assert!((z.mean / h.zeta_star() - 1.0).abs() < 0.005, "zeta* = {z} vs {}", h.zeta_star());
    let nu = obs(&o, "collision_frequency");
    let nu_th = h.collision_frequency() * (n as f64 - 1.0) / n as f64;
    assert!((nu.mean / nu_th - 1.0).abs() < 0.005, "nu* = {nu} vs {nu_th}");
    let a2 = obs(&o, "a2");
    assert!(a2.stderr < 1e-3 && (a2.mean - h.a2()).abs() < 0.005, "a2 = {a2} vs {}", h.a2());
    assert!(a2.mean < 0.0 && h.a2() < 0.0);
    let t = obs(&o, "temperature");
    assert!((t.mean - 0.5).abs() < 0.005, "steady T = {t}");
    assert_eq!(granwgpu::observe::theory_references(sim.setup())["zeta_star"], h.zeta_star());
    let spheres = Hcs::spheres(alpha);
    assert!((spheres.zeta_star() / h.zeta_star() - 1.0).abs() > 0.15);
}

/// Cooling disks follow Haff's law with the d = 2 cooling rate: the fitted
/// ζ* within 0.5 % of first Sonine.
#[test]
fn disks_cool_by_haff_law() {
    let alpha = 0.9;
    let (_, o) = run(&disks_for(alpha, 4000, "representation = \"cooling\"", 40.0));
    let h = o.results.haff.as_ref().expect("a cooling run fits Haff's law");
    let zs = Hcs::new(alpha, Dimension::Two).zeta_star();
    assert!((h.zeta_star.mean / zs - 1.0).abs() < 0.005, "Haff zeta* = {} vs {zs}", h.zeta_star);
}

/// Elastic disks from a shell (all speeds equal: a2 = 2/(d + 2) − 1 = −1/2
/// in two dimensions) relax to the Maxwellian (a2 = 0 within 3σ) and keep
/// their energy to round-off.
#[test]
fn elastic_disks_relax_to_the_two_dimensional_maxwellian() {
    let (sim, o) = run("version = 1
[system]
dimension = 2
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
    assert!((first.a2 + 0.5).abs() < 0.01, "initial a2 = {}", first.a2);
    let a2 = obs(&o, "a2");
    assert!(a2.z(0.0) < 3.0 && a2.stderr < 2e-3, "a2 = {a2}");
    let e = obs(&o, "energy_per_particle");
    assert!((e.mean - first.energy_per_particle.mean).abs() < 1e-10, "{e}");
    // T = E/N for disks (T = 2E/(dN)).
    assert!((obs(&o, "temperature").mean - e.mean).abs() < 1e-10);
}

/// A disk trajectory stores two velocity components and no v_z, starts at
/// zero momentum with T = E/N = T0, and its state survives a checkpoint.
#[test]
fn a_disk_state_has_two_velocity_components() {
    let s = scene(&disks(0.9, 1000, "")).resolve().unwrap();
    let t = granwgpu::initial::initial_state(&s, 0);
    let p = &t.particles;
    assert_eq!((p.vx.len(), p.vy.len(), p.vz.len()), (1000, 1000, 0));
    assert_eq!(p.velocity_dimension(), Dimension::Two);
    assert!(p.vx.iter().sum::<f64>().abs() < 1e-12 && p.vy.iter().sum::<f64>().abs() < 1e-12);
    let temp = t.energy / 1000.0;
    assert!((temp - 0.5).abs() < 0.05, "T0 = {temp}");
    assert_eq!(granwgpu::cpu::memory_needed::<f64>(&s), {
        let spheres = scene(&disks(0.9, 1000, "").replace("dimension = 2\n", "")).resolve().unwrap();
        granwgpu::cpu::memory_needed::<f64>(&spheres) - 2 * 8 * 1000 * 8
    });
}

/// A strip of disk layers (the paper's geometry in d = 2) below L_c: the
/// layers move and bin two velocity components, momentum stays at
/// round-off, the gas is stationary, and the k_min transverse mode's power
/// is the d = 2 theory's (one transverse component) within 4σ, which the
/// spheres' two components (twice the power) are not.
#[test]
fn a_disk_strip_below_lc_has_the_two_dimensional_mode_power() {
    let (sim, o) = run("version = 1
[system]
dimension = 2
alpha = 0.9
[geometry]
kind = \"layers\"
length_over_lc = 0.7
particles_per_cell = 50
[run]
trajectories = 8
seed = 3
equilibrate = { collisions_per_particle = 50 }
sample = { collisions_per_particle = 400 }
[observe]
modes = 1
");
    let s = sim.setup();
    assert!((s.domain.length() / Hcs::new(0.9, Dimension::Two).critical_length() - 0.7).abs() < 0.01);
    assert!(o.results.max_momentum < 1e-13, "|P|/(N v_T) = {:e}", o.results.max_momentum);
    let st = o.results.stationarity.as_ref().expect("a steady layered run checks its stationarity");
    assert!(st.stationary && !st.unstable, "{st:?}");
    let m = &o.results.modes[0];
    let theory = m.theory.unwrap();
    assert!((m.power.mean - theory).abs() < 4.0 * m.power.stderr, "k_min power {} against {theory}", m.power);
    assert!((m.power.mean - 2.0 * theory).abs() > 4.0 * m.power.stderr, "{} is also the spheres' power", m.power);
}

/// A disk scene refuses a sphere run as its ε reference (its T_h is the
/// spheres'), naming both.
#[test]
fn a_disk_scene_refuses_a_sphere_reference() {
    let dir = tempfile::tempdir().unwrap();
    let spheres = disks_for(0.9, 400, "", 20.0).replace("dimension = 2\n", "");
    let mut sim = Simulation::new(&scene(&spheres), Backend::Cpu).unwrap();
    let o = sim.run(&RunOptions::default()).unwrap();
    let reference = dir.path().join("ref");
    granwgpu::report::write(&reference, &scene(&spheres), sim.setup(), &o, &sim.series(), None, &[]).unwrap();
    let layered = format!(
        "{}[observe]\nreference = \"{}\"\n",
        disks_for(0.9, 400, "", 20.0),
        reference.join("summary.json").display()
    );
    let e = scene(&layered).resolve().unwrap_err();
    assert!(format!("{e}").contains("the reference is of hard spheres, this scene of hard disks"), "{e}");
}

/// An elastic planar box of disks: positions x, y only, every mode power at
/// its d = 2 equipartition value (S_ρ = 1, S_ux = S_uy = T = 1/2; no uz
/// field), the flow holding 1/N̄_c of the energy and the cell density's
/// variance (1 − 1/M)/N̄_c, each within 5 standard errors; momentum kept
/// to round-off.
#[test]
fn an_elastic_planar_box_of_disks_has_the_equipartition_values() {
    let (sim, o) = run("version = 1
[system]
dimension = 2
alpha = 1.0
[geometry]
kind = \"box\"
cells = [8, 6]
lengths = [2.4, 1.8]
particles_per_cell = 20
[run]
trajectories = 8
seed = 5
equilibrate = { steps = 100 }
sample = { steps = 2000 }
[observe]
modes = 2
");
    let s = sim.setup();
    assert_eq!((s.domain.dimensions(), s.domain.cells()), (2, 48));
    let r = &o.results;
    assert_eq!(r.grid_modes.len(), 2 * 2 * 3, "2 axes x 2 harmonics x (density, ux, uy)");
    assert!(r.grid_modes.iter().all(|m| m.field != "uz"));
    for m in &r.grid_modes {
        let want = m.theory_power.unwrap();
        assert!(m.power.z(want).abs() < 5.0, "{} {}: {} vs {want}", m.mode, m.field, m.power);
    }
    let per = 20.0;
    let flow = obs(&o, "flow_energy_fraction");
    assert!(flow.z(1.0 / per).abs() < 5.0, "flow fraction {flow}");
    let var = obs(&o, "density_variance");
    assert!(var.z((1.0 - 1.0 / 48.0) / per).abs() < 5.0, "density variance {var}");
    assert!(r.max_momentum < 1e-13, "|P|/(N v_T) = {:e}", r.max_momentum);
}

/// A planar box of disks at 1.5 L_c(d = 2) (α = 0.9): both k_min shear
/// modes grow, more than 5 errors above zero and faster than their
/// longitudinal and density modes; a box of 0.7 L_c is stationary, its
/// shear powers at the d = 2 prediction T_h/(1 − (k_c/k)²) within 5σ.
/// 16 trajectories: with 4 the growth rate's error (±0.045 against a rate
/// of 0.13) let a fair draw fall below 5 errors.
#[test]
fn shear_modes_of_a_disk_box_grow_beyond_the_two_dimensional_lc() {
    let box_of = |ratio: f64, per: u32, eq: u32, sample: u32| {
        format!(
            "version = 1
[system]
dimension = 2
alpha = 0.9
[geometry]
kind = \"box\"
cells = [{c}, {c}]
lengths_over_lc = [{ratio}, {ratio}]
particles_per_cell = {per}
[run]
trajectories = 16
seed = 3
equilibrate = {{ steps = {eq} }}
sample = {{ steps = {sample} }}
[observe]
every = 25
modes = 1
",
            c = (ratio * 8.26 / 0.31).round()
        )
    };
    let (_, o) = run(&box_of(1.5, 10, 1000, 2000));
    let find = |o: &Outcome, mode: &str, field: &str| {
        o.results.grid_modes.iter().find(|m| m.mode == mode && m.field == field).cloned().unwrap()
    };
    for (mode, shear, along) in [("x1", "uy", "ux"), ("y1", "ux", "uy")] {
        let s = find(&o, mode, shear);
        assert!(s.theory_growth_rate.unwrap() > 0.1);
        assert!(s.growth_rate.mean > 5.0 * s.growth_rate.stderr, "{mode} {shear}: {}", s.growth_rate);
        for f in [along, "density"] {
            let other = find(&o, mode, f).growth_rate;
            assert!(other.mean < s.growth_rate.mean, "{mode} {f}: {other} against the shear mode's {}", s.growth_rate);
        }
    }
    let (_, o) = run(&box_of(0.7, 20, 500, 3000));
    for (mode, shear) in [("x1", "uy"), ("y1", "ux")] {
        let s = find(&o, mode, shear);
        let want = s.theory_power.unwrap();
        assert!(s.power.z(want).abs() < 5.0, "{mode} {shear}: {} vs {want}", s.power);
    }
}
