//! The run report: `summary.json`, time series and profiles as CSV, and the
//! short human summary. Files are written to a temporary name and renamed, so
//! a failed write never leaves a half file in place of a finished result.

use crate::files::write_csv_records;
use crate::files::{write_atomic, write_csv};
use crate::observe::{GridSeries, Phase, SeriesRow};
use crate::scene::{Scene, Setup};
use crate::simulation::Outcome;
use anyhow::Context;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

#[derive(Serialize)]
struct Summary<'a> {
    granwgpu_version: &'static str,
    scene: &'a Scene,
    setup: &'a Setup,
    seed: u64,
    #[serde(flatten)]
    outcome: &'a Outcome,
    notes: &'a [String],
}

/// One row of timeseries.csv: the ensemble at one sample time.
#[derive(Serialize)]
struct TimeRow {
    step: u64,
    time: f64,
    phase: Phase,
    collisions_per_particle: f64,
    energy_per_particle: f64,
    energy_stderr: f64,
    temperature: f64,
    temperature_stderr: f64,
    epsilon: f64,
    epsilon_stderr: f64,
    a2: f64,
    mode1_power: f64,
    max_momentum: f64,
}

/// One row of rotation.csv (rough spheres): T_rot/T_tr of the ensemble at
/// one sample time.
#[derive(Serialize)]
struct RotationRow {
    step: u64,
    time: f64,
    phase: Phase,
    collisions_per_particle: f64,
    temperature_ratio: f64,
    temperature_ratio_stderr: f64,
}

/// One row of profiles.csv: one layer's time-averaged density, flow and temperature.
#[derive(Serialize)]
struct ProfileCsvRow {
    layer: u32,
    x: f64,
    density: f64,
    density_stderr: f64,
    ux: f64,
    ux_stderr: f64,
    uy: f64,
    uy_stderr: f64,
    uz: f64,
    uz_stderr: f64,
    temperature: f64,
    temperature_stderr: f64,
}

/// Writes summary.json, timeseries.csv, (if sampled) profiles.csv, (for
/// rough spheres) rotation.csv, (if asked) velocity_pdf.csv and, for a
/// box, grid.csv, the mode figure modes.png/svg and the field snapshots in
/// fields/ ([`crate::snapshot`]).
pub fn write(
    dir: &Path,
    scene: &Scene,
    setup: &Setup,
    outcome: &Outcome,
    series: &[SeriesRow],
    grid: Option<&GridSeries>,
    notes: &[String],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the output folder {}: choose another --out", dir.display()))?;
    let summary = Summary {
        granwgpu_version: env!("CARGO_PKG_VERSION"),
        scene,
        setup,
        seed: setup.execution.seed,
        outcome,
        notes,
    };
    write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;

    let rows = series.iter().map(|r| TimeRow {
        step: r.step,
        time: r.time,
        phase: r.phase,
        collisions_per_particle: r.collisions_per_particle,
        energy_per_particle: r.energy_per_particle.mean,
        energy_stderr: r.energy_per_particle.stderr,
        temperature: r.temperature.mean,
        temperature_stderr: r.temperature.stderr,
        epsilon: r.epsilon.mean,
        epsilon_stderr: r.epsilon.stderr,
        a2: r.a2,
        mode1_power: r.mode1_power,
        max_momentum: r.max_momentum,
    });
    write_csv(&dir.join("timeseries.csv"), rows)?;
    if setup.physics.roughness.is_some() {
        let rows = series.iter().map(|r| RotationRow {
            step: r.step,
            time: r.time,
            phase: r.phase,
            collisions_per_particle: r.collisions_per_particle,
            temperature_ratio: r.temperature_ratio.mean,
            temperature_ratio_stderr: r.temperature_ratio.stderr,
        });
        write_csv(&dir.join("rotation.csv"), rows)?;
    }

    let prof = &outcome.results.profiles;
    if !prof.is_empty() {
        let rows = prof.iter().map(|p| ProfileCsvRow {
            layer: p.layer,
            x: p.x,
            density: p.density.mean,
            density_stderr: p.density.stderr,
            ux: p.flow[0].mean,
            ux_stderr: p.flow[0].stderr,
            uy: p.flow[1].mean,
            uy_stderr: p.flow[1].stderr,
            uz: p.flow[2].mean,
            uz_stderr: p.flow[2].stderr,
            temperature: p.temperature.mean,
            temperature_stderr: p.temperature.stderr,
        });
        write_csv(&dir.join("profiles.csv"), rows)?;
    }
    if let (Some(m), Some(first)) = (&setup.physics.mixture, prof.first())
        && !first.composition.is_empty()
    {
        // A mixture's composition profile: each species' fraction per layer.
        let mut header = vec!["layer".to_string(), "x".to_string()];
        for s in &m.species {
            header.extend([format!("x_{}", s.name), format!("x_{}_stderr", s.name)]);
        }
        let rows: Vec<Vec<String>> = (prof.iter())
            .map(|p| {
                let mut r = vec![p.layer.to_string(), p.x.to_string()];
                for e in &p.composition {
                    r.extend([e.mean.to_string(), e.stderr.to_string()]);
                }
                r
            })
            .collect();
        write_csv_records(&dir.join("composition.csv"), &header, &rows)?;
    }
    if let Some(v) = &outcome.results.velocity_pdf {
        write_atomic(&dir.join("velocity_pdf.csv"), v.csv().as_bytes())?;
    }
    if let (Some(g), Some(b)) = (grid, setup.domain.grid()) {
        write_csv_records(&dir.join("grid.csv"), &g.header, &g.rows)?;
        crate::snapshot::write_mode_figure(&dir.join("modes"), g, &outcome.results.grid_modes)?;
        crate::snapshot::write(&dir.join("fields"), b, setup.physics.dimension, &g.snapshots)?;
    }
    Ok(())
}

/// The short human summary printed after a run.
pub fn human(setup: &Setup, o: &Outcome) -> String {
    let mut s = String::new();
    let r = &o.results;
    let _ = writeln!(
        s,
        "{}: alpha = {}, N = {} x {} trajectories, {}, dt = {}, {:?} {:?}",
        setup.name,
        setup.physics.alpha,
        setup.physics.particles,
        setup.execution.trajectories,
        setup.domain.describe(),
        setup.dynamics.time_step,
        setup.dynamics.representation,
        setup.dynamics.splitting
    );
    if let Some(r) = setup.physics.roughness {
        let _ = writeln!(s, "rough spheres: beta = {}, kappa = {}", r.beta, r.inertia);
    }
    if let Some(m) = &setup.physics.mixture {
        let k = m.len();
        let pairs: Vec<String> = (0..k)
            .flat_map(|a| (a..k).map(move |b| (a, b)))
            .map(|(a, b)| format!("{}-{} {}", m.species[a].name, m.species[b].name, m.alpha(a, b)))
            .collect();
        let _ = writeln!(s, "mixture of {} (alpha shown: the smallest): {}", m.names(), pairs.join(", "));
    }
    if let Some(t) = setup.physics.thermostat {
        let _ = writeln!(s, "white-noise thermostat: strength xi^2 = {}", t.strength);
    }
    if o.interrupted {
        let _ = writeln!(
            s,
            "INTERRUPTED at step {} of {}: the results below cover the samples taken so far",
            o.steps_done, o.steps_planned
        );
    }
    let _ = writeln!(
        s,
        "{} samples, {:.1} collisions per particle, errors: {}",
        r.samples, r.collisions_per_particle, r.error_method
    );
    for (name, e) in &r.observables {
        let pull = |t: f64| (e.mean - t) / e.stderr.max(1e-300);
        let th = r.theory.get(name).map_or(String::new(), |t| format!("  (theory {t:.5}: {:+.1} sigma)", pull(*t)));
        // A mixture's first Sonine value beside the Maxwellian one (§12).
        let sonine = (r.theory.get(&format!("{name}_first_sonine")))
            .map_or(String::new(), |t| format!("  (first Sonine {t:.5}: {:+.1} sigma)", pull(*t)));
        let _ = writeln!(s, "  {name:32} {e}{th}{sonine}");
    }
    if !r.species.is_empty() {
        let _ = writeln!(
            s,
            "  species (T_k/T of the mixture's T; theory: the Maxwellian HCS or white-noise steady state):"
        );
    }
    for k in &r.species {
        let sonine = match (k.first_sonine_temperature_over_mixture, k.first_sonine_a2) {
            (Some(t), Some(a)) => format!(" (first Sonine: T_k/T {t:.5}, a2 {a:.4})"),
            _ => String::new(),
        };
        let _ = writeln!(
            s,
            "    {:10} m = {:<6} sigma = {:<5} N = {:<7} T_k/T = {} (theory {:.5}), a2 = {}{sonine}",
            k.name,
            k.mass,
            k.diameter,
            k.particles,
            k.temperature_over_mixture,
            k.theory_temperature_over_mixture,
            k.a2
        );
        let partners: Vec<String> = (k.partners.iter())
            .map(|p| format!("{} {} ({:.4})", p.name, p.collision_frequency, p.theory_collision_frequency))
            .collect();
        let _ = writeln!(
            s,
            "               zeta_k* = {} (theory {:.5}), nu_k* = {} (theory {:.5}); with {}",
            k.cooling_rate,
            k.theory_cooling_rate,
            k.collision_frequency,
            k.theory_collision_frequency,
            partners.join(", ")
        );
    }
    for m in &r.modes {
        let th = m.theory.map_or("unstable".to_string(), |t| format!("{t:.4e}"));
        let _ = writeln!(s, "  mode n={} k={:.4}: <|w_k|^2> = {}  (theory {th})", m.n, m.k, m.power);
    }
    if !r.grid_modes.is_empty() {
        let _ = writeln!(s, "  grid modes (S = |sum_c f_c e^(-ik.x_c)|^2 / N; rates d ln S/ds):");
    }
    for m in &r.grid_modes {
        let th = m.theory_power.map_or(String::new(), |t| format!(" (theory {t:.4})"));
        let rate = m.theory_growth_rate.map_or(String::new(), |t| format!(" (theory {t:+.4})"));
        let _ = writeln!(
            s,
            "    {:3} k={:.4} {:7} {:12}: S = {}{th}, rate {}{rate}",
            m.mode, m.k, m.field, m.kind, m.power, m.growth_rate
        );
    }
    if let Some(v) = &r.velocity_pdf {
        let _ = writeln!(
            s,
            "  velocity marginals (c_a/sqrt(T); chi2/bin against: Gaussian, linear Grad, Gram-Charlier; P(|x| > 3)):"
        );
        for m in &v.axes {
            let _ = writeln!(
                s,
                "    {}: <x^2> = {}, K = {}, chi2 {:.2} / {:.2} / {:.2}, tail {} (Gaussian {:.5}, Grad {:.5}, Gram-Charlier {:.5})",
                m.axis,
                m.variance,
                m.cumulant,
                m.gaussian_distance.chi2_per_dof,
                m.grad_distance.chi2_per_dof,
                m.gram_charlier_distance.chi2_per_dof,
                m.tail,
                m.tail_gaussian,
                m.tail_grad,
                m.tail_gram_charlier
            );
        }
    }
    if let Some(h) = &r.haff {
        let _ = writeln!(s, "  Haff's law: max relative deviation {:.2e}", h.max_relative_deviation);
    }
    if let Some(t) = &o.target {
        let _ = writeln!(
            s,
            "  target: {} standard error {:.3e} {} (reached {}) after {} of at most {} sampling steps",
            t.observable,
            t.goal,
            if t.met { "MET" } else { "NOT met" },
            t.reached,
            t.sample_steps,
            t.max_sample_steps
        );
    }
    let _ = writeln!(s, "  max |P|/(N v_T)                  {:.2e}", r.max_momentum);
    if let Some(t) = r.energy_correlation_time {
        let th = r.energy_relaxation_time_theory.map_or(String::new(), |x| format!(" (theory tau_E = {x:.1})"));
        let _ = writeln!(s, "  energy correlation time          {t:.1} time units{th}");
    }
    if let Some(st) = &r.stationarity {
        let _ = writeln!(
            s,
            "  stationarity: energy drift {:.1} sigma{}{}",
            st.energy_drift_z,
            st.mode_growth_ratio.map_or(String::new(), |g| format!(", k_min mode x{g:.2}")),
            if st.unstable {
                " -> UNSTABLE (vortices)"
            } else if st.stationary {
                " -> stationary"
            } else {
                " -> NOT stationary"
            }
        );
    }
    // A GPU run has no CPU worker threads (threads = 0).
    let threads = if o.threads > 0 { format!(" on {} thread(s)", o.threads) } else { String::new() };
    let _ = writeln!(
        s,
        "{}{threads}: {:.2} s wall, {:.3e} particle-steps/s, {:.3e} collisions/s",
        o.backend, o.wall_seconds, o.particle_steps_per_second, o.collisions_per_second
    );
    for c in &o.stages {
        let _ = writeln!(s, "  stage {:9} {:8.3} s  {:5.1} %", c.stage, c.seconds, 100.0 * c.fraction);
    }
    for w in setup.warnings.iter().chain(&r.warnings) {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}
