//! Granular mixtures (docs/method.md §12) on the CPU engine: equipartition
//! of elastic species, the broken equipartition of the HCS against the
//! Maxwellian theory, a tracer, the hard cases (extreme mass ratios, α
//! near 0) and the backends that refuse mixtures. Tolerances: a multiple
//! of the run's own standard error, plus, where the Maxwellian
//! approximation is the reference, the 1.5 % its temperature ratio is
//! measured to be off by at most over docs/method.md §12's table; seeds fixed.

use granwgpu::simulation::Outcome;
use granwgpu::stats::Estimate;
use granwgpu::{Backend, RunOptions, Scene, Simulation};
use std::path::Path;

fn run(text: &str) -> Outcome {
    let scene = Scene::parse(text, Path::new("test"), &[]).unwrap();
    Simulation::new(&scene, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap()
}

fn obs(o: &Outcome, name: &str) -> Estimate {
    *o.results.observables.get(name).unwrap_or_else(|| panic!("no observable {name}"))
}

/// A binary mixture of N particles: species a (mass, diameter, fraction)
/// and unit species b, restitution α for every pair, in d dimensions.
fn binary(d: u32, alpha: f64, a: (f64, f64, f64), n: u32, extra: &str) -> String {
    format!(
        "version = 1
[system]
dimension = {d}
alpha = {alpha}
[[species]]
name = \"a\"
mass = {}
diameter = {}
fraction = {}
[[species]]
name = \"b\"
fraction = {}
[geometry]
kind = \"homogeneous\"
particles = {n}
{extra}
[run]
trajectories = 8
seed = 5
equilibrate = {{ collisions_per_particle = 30 }}
sample = {{ collisions_per_particle = 200 }}
",
        a.0,
        a.1,
        a.2,
        1.0 - a.2
    )
}

/// Elastic species of unequal masses and sizes share one temperature (T_a/T_b
/// = 1 within 5σ, in 2D and 3D), conserve energy and momentum to round-off.
#[test]
fn elastic_species_equipartition() {
    for d in [2, 3] {
        let o = run(&binary(d, 1.0, (5.0, 2.0, 0.3), 2000, ""));
        let r = obs(&o, "temperature_ratio");
        assert!(r.z(1.0).abs() < 5.0, "d = {d}: T_a/T_b = {r}");
        assert!(r.stderr < 0.01, "d = {d}: too short to test ({r})");
        assert!(o.results.max_momentum < 1e-12, "d = {d}: |P| = {:e}", o.results.max_momentum);
        assert_eq!(o.results.totals.loss, 0.0);
        for s in &o.results.species {
            assert!(
                s.temperature_over_mixture.z(1.0).abs() < 5.0,
                "d = {d}, {}: {}",
                s.name,
                s.temperature_over_mixture
            );
        }
    }
}

/// The HCS of a heavy-light mixture (mass ratio 4, α = 0.9): the heavy
/// species is hotter by more than 5σ, T_a/T_b within 5σ + 1.5 % of the
/// Maxwellian ratio (1.157), and ζ* within 5σ + 1 % of the Maxwellian
/// (which leaves out the a2 correction, 0.3 % here); the first Sonine
/// approximation (1.151) closer, within 5σ + 0.7 % (the most its ratio is
/// off over §12's table), each species' a2 within 5σ + 0.005 of its a2_k.
#[test]
fn heavy_species_are_hotter_in_the_hcs_as_the_maxwellian_theory_says() {
    let o = run(&binary(3, 0.9, (4.0, 1.0, 0.5), 2000, ""));
    let r = obs(&o, "temperature_ratio");
    let want = o.results.theory["temperature_ratio"];
    assert!((want - 1.1566).abs() < 1e-3, "theory {want}");
    assert!(r.mean > 1.0 + 5.0 * r.stderr, "T_a/T_b = {r}");
    assert!((r.mean - want).abs() < 5.0 * r.stderr + 0.015 * want, "T_a/T_b = {r} against {want}");
    let (z, zt) = (obs(&o, "zeta_star"), o.results.theory["zeta_star"]);
    assert!((z.mean - zt).abs() < 5.0 * z.stderr + 0.01 * zt, "zeta* = {z} against the Maxwellian {zt}");
    let sonine = o.results.theory["temperature_ratio_first_sonine"];
    assert!((r.mean - sonine).abs() < 5.0 * r.stderr + 0.007 * sonine, "T_a/T_b = {r} against {sonine}");
    assert!((r.mean - sonine).abs() < (r.mean - want).abs(), "the first Sonine {sonine} closer than {want}");
    for k in &o.results.species {
        let a = k.first_sonine_a2.expect("the HCS has its first Sonine");
        assert!((k.a2.mean - a).abs() < 5.0 * k.a2.stderr + 0.005, "{}: a2 {} against {a}", k.name, k.a2);
    }
}

/// Extreme mass ratios (10³ and 10⁻³) and α near 0 run to the end with
/// finite temperatures and momentum conserved, or are refused by name.
#[test]
fn extreme_mixtures_stay_finite_and_conserve_momentum() {
    for (alpha, mass, representation) in
        [(0.9, 1000.0, "steady"), (0.9, 1e-3, "steady"), (0.05, 4.0, "steady"), (0.05, 100.0, "cooling")]
    {
        let extra = format!("[dynamics]\nrepresentation = \"{representation}\"\ntime_step = 0.002");
        let text = binary(3, alpha, (mass, 1.0, 0.5), 400, &extra)
            .replace("trajectories = 8", "trajectories = 2")
            .replace("collisions_per_particle = 200", "collisions_per_particle = 20");
        let scene = Scene::parse(&text, Path::new("extreme"), &[]).unwrap();
        let o = Simulation::new(&scene, Backend::Cpu).and_then(|mut s| s.run(&RunOptions::default()));
        let o = o.unwrap_or_else(|e| panic!("alpha {alpha}, mass {mass}: {e:#}"));
        for s in &o.results.species {
            assert!(s.temperature_over_mixture.mean.is_finite(), "alpha {alpha}, mass {mass}: {}", s.name);
        }
        assert!(o.results.max_momentum < 1e-10, "alpha {alpha}, mass {mass}: |P| = {:e}", o.results.max_momentum);
    }
}

/// Kicked extremes (mass ratios 10³ and 10⁻³ at α = 0.05, spheres and
/// disks): finite temperatures, |P| at the recentre's level, and the first
/// Sonine either converged with finite values or left out (None), never a
/// stale number.
#[test]
fn extreme_kicked_mixtures_stay_finite() {
    for (d, mass) in [(3, 1000.0), (3, 1e-3), (2, 1000.0)] {
        let extra = "[dynamics]\nrepresentation = \"cooling\"\ntime_step = 0.002\nthermostat = { kind = \"white-noise\", strength = 0.3 }";
        let text = binary(d, 0.05, (mass, 1.0, 0.5), 400, extra)
            .replace("trajectories = 8", "trajectories = 2")
            .replace("collisions_per_particle = 200", "collisions_per_particle = 20");
        let scene = Scene::parse(&text, Path::new("extreme-kicked"), &[]).unwrap();
        let o = Simulation::new(&scene, Backend::Cpu).and_then(|mut s| s.run(&RunOptions::default()));
        let o = o.unwrap_or_else(|e| panic!("d {d}, mass {mass}: {e:#}"));
        for s in &o.results.species {
            assert!(s.temperature.mean.is_finite() && s.temperature.mean > 0.0, "d {d}, mass {mass}: {}", s.name);
            assert!(s.first_sonine_a2.is_none_or(f64::is_finite), "d {d}, mass {mass}: {:?}", s.first_sonine_a2);
        }
        assert!(o.results.max_momentum < 2e-2, "d {d}, mass {mass}: |P| = {:e}", o.results.max_momentum);
    }
}

/// A mixture under the white-noise thermostat (equal force variance): the
/// heavy species, heated 4 times less, runs colder by more than 5σ; the
/// mixture's T within 5σ + 1 % and T_a/T_b within 5σ + 1.5 % of the
/// Maxwellian steady state, whose heating includes the removal of the
/// centre of mass after every kick; the first Sonine approximation's T and
/// T_a/T_b within 5σ + 0.5 % (the most its ratio is off over §12's
/// white-noise table: 0.43 %), each species' a2 within 5σ + 0.005 of its a2_k.
#[test]
fn a_kicked_mixture_settles_where_each_species_heating_balances_its_cooling() {
    let extra = "[dynamics]\nrepresentation = \"cooling\"\nthermostat = { kind = \"white-noise\", strength = 0.3 }";
    let o = run(&binary(3, 0.8, (4.0, 1.0, 0.5), 1000, extra).replace("= 200 }", "= 150 }"));
    let (t, r) = (obs(&o, "temperature"), obs(&o, "temperature_ratio"));
    let (tt, rt) = (o.results.theory["temperature"], o.results.theory["temperature_ratio"]);
    assert!(r.mean < 1.0 - 5.0 * r.stderr, "T_a/T_b = {r}");
    assert!((t.mean - tt).abs() < 5.0 * t.stderr + 0.01 * tt, "T = {t} against {tt}");
    assert!((r.mean - rt).abs() < 5.0 * r.stderr + 0.015 * rt, "T_a/T_b = {r} against {rt}");
    let (ts, rs) = (o.results.theory["temperature_first_sonine"], o.results.theory["temperature_ratio_first_sonine"]);
    assert!((t.mean - ts).abs() < 5.0 * t.stderr + 0.005 * ts, "T = {t} against {ts}");
    assert!((r.mean - rs).abs() < 5.0 * r.stderr + 0.005 * rs, "T_a/T_b = {r} against {rs}");
    for k in &o.results.species {
        let a = k.first_sonine_a2.expect("the white-noise state has its first Sonine");
        assert!((k.a2.mean - a).abs() < 5.0 * k.a2.stderr + 0.005, "{}: a2 {} against {a}", k.name, k.a2);
    }
    // Each species' cooling balances its own heating: ζ_k* differ, as the theory's.
    for s in &o.results.species {
        let (c, want) = (&s.cooling_rate, s.theory_cooling_rate);
        assert!((c.mean - want).abs() < 5.0 * c.stderr + 0.015 * want, "{}: zeta_k* = {c} against {want}", s.name);
    }
    let (za, zb) = (&o.results.species[0].cooling_rate, &o.results.species[1].cooling_rate);
    assert!(zb.mean - za.mean > 5.0 * za.stderr.hypot(zb.stderr), "zeta_a* = {za}, zeta_b* = {zb}");
    // A sample follows the half step of kicks the next recentre removes
    // (one component: 2.4e-3 in scenes/white-noise.toml): |P| of about √N kicks.
    assert!(o.results.max_momentum < 1e-2, "|P| = {:e}", o.results.max_momentum);
}

/// The tallies per species: in the HCS of a heavy-light mixture every
/// species cools at the mixture's rate (ζ_a* = ζ_b* = ζ* within 4σ of their
/// combined errors: the HCS condition, measured from each species' energy
/// change in collisions), each species' collision frequency within 4σ + 1 %
/// of the Maxwellian's, and the partners' counts agree (N_a ν_ab = N_b ν_ba).
#[test]
fn every_species_cools_at_the_mixtures_rate_in_the_hcs() {
    let o = run(&binary(3, 0.8, (4.0, 2.0, 0.3), 2000, ""));
    let z = obs(&o, "zeta_star");
    let sp = &o.results.species;
    let (a, b) = (&sp[0].cooling_rate, &sp[1].cooling_rate);
    assert!((a.mean - b.mean).abs() < 4.0 * a.stderr.hypot(b.stderr), "zeta_a* = {a}, zeta_b* = {b}");
    for s in sp {
        let c = &s.cooling_rate;
        assert!((c.mean - z.mean).abs() < 4.0 * c.stderr.hypot(z.stderr), "{}: {c} against zeta* = {z}", s.name);
        let (nu, want) = (&s.collision_frequency, s.theory_collision_frequency);
        assert!((nu.mean - want).abs() < 4.0 * nu.stderr + 0.01 * want, "{}: nu* = {nu} against {want}", s.name);
        assert!(c.stderr < 0.01 * c.mean, "{}: too short to test ({c})", s.name);
    }
    let (ab, ba) = (&sp[0].partners[1].collision_frequency, &sp[1].partners[0].collision_frequency);
    let (na, nb) = (sp[0].particles as f64, sp[1].particles as f64);
    assert!((na * ab.mean - nb * ba.mean).abs() < 1e-9 * na * ab.mean, "N_a nu_ab = {na} {ab}, N_b nu_ba = {nb} {ba}");
}

/// A heavy-light mixture in layers below L_c (homogeneous on average): each
/// species streams at its own speed and keeps its fraction in every layer
/// (within 4.5σ, 16 layers × 2 species), the momentum Σ m v stays at
/// round-off, and T_a/T_b is the homogeneous cell's Maxwellian within
/// 5σ + 1.5 %.
#[test]
fn a_layered_mixture_stays_mixed_at_the_homogeneous_temperature_ratio() {
    let text = binary(3, 0.9, (4.0, 1.0, 0.3), 4000, "[observe]\nprofiles = true")
        .replace("kind = \"homogeneous\"", "kind = \"layers\"\nlength_over_lc = 0.5\nlayer_width = 0.18");
    let o = run(&text);
    let prof = &o.results.profiles;
    assert_eq!(prof.len(), 16);
    for p in prof {
        for (e, x) in p.composition.iter().zip([0.3, 0.7]) {
            assert!(e.z(x).abs() < 4.5, "layer {}: fraction {e} against {x}", p.layer);
        }
    }
    assert!(o.results.max_momentum < 1e-12, "|P| = {:e}", o.results.max_momentum);
    let (r, want) = (obs(&o, "temperature_ratio"), o.results.theory["temperature_ratio"]);
    assert!((r.mean - want).abs() < 5.0 * r.stderr + 0.015 * want, "T_a/T_b = {r} against {want}");
}

/// Elastic species of mass ratio 5 in a quasi-2D box stay mixed at random:
/// the segregation index is its hypergeometric expectation (N − N̄_c)/(N − 1)
/// within 4σ, the species share one temperature within 5σ.
#[test]
fn elastic_species_in_a_box_are_mixed_at_random() {
    let text = binary(3, 1.0, (5.0, 1.0, 0.5), 4000, "").replace(
        "kind = \"homogeneous\"\nparticles = 4000",
        "kind = \"box\"\ncells = [10, 10, 1]\nlengths = [3.0, 3.0, 0.3]\nparticles_per_cell = 40",
    );
    let o = run(&text);
    let s = obs(&o, "segregation_index");
    let (n, cell) = (4000.0, 40.0);
    let want = (n - cell) / (n - 1.0);
    assert!(s.z(want).abs() < 4.0, "segregation index {s} against {want}");
    assert!(s.stderr < 0.02, "too short to test ({s})");
    let r = obs(&o, "temperature_ratio");
    assert!(r.z(1.0).abs() < 5.0, "T_a/T_b = {r}");
}
