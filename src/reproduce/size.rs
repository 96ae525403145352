//! One size of a sweep: the layered steady-state run and its homogeneous
//! reference, saved at once as a sealed size file so that an interrupted
//! sweep resumes from the finished sizes.

use super::{Options, SweepSpec, alpha_dir, key};
use crate::files::Seal;
use crate::scene::Setup;
use crate::simulation::{RunOptions, Simulation};
use crate::stats::Estimate;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One finished size: the layered run and its reference.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SizeResult {
    pub alpha: f64,
    pub ratio: f64,
    /// Λ_x actually used (a whole number of layers).
    pub length: f64,
    pub particles: u32,
    pub trajectories: u32,
    pub energy_per_particle: Estimate,
    pub sigma_e2: Estimate,
    pub mode1_power: Estimate,
    pub reference_energy_per_particle: Estimate,
    pub reference_n_sigma_e2: Estimate,
    pub stationary: bool,
    pub unstable: bool,
    /// z of the energy drift and ratio of the mode power, second half over first.
    pub energy_drift_z: f64,
    pub mode_growth_ratio: f64,
    pub mode_growth_z: f64,
    pub equilibrate_time: f64,
    pub sample_time: f64,
    pub collisions_per_particle: f64,
    pub particle_steps: f64,
    pub wall_seconds: f64,
    pub backend: String,
    /// (time, ensemble-mean E/N, ensemble-mean |ω_kmin|²) every 10th sample,
    /// equilibration included.
    pub series: Vec<(f64, f64, f64)>,
    /// What this size was run with; a saved size is reused only if it matches.
    pub key: String,
}

fn run_one(
    setup: Setup,
    opts: &Options,
) -> anyhow::Result<(crate::simulation::Outcome, Vec<crate::observe::SeriesRow>)> {
    let mut sim = Simulation::with_adapter(setup, opts.backend, opts.adapter.as_deref())?;
    for n in &sim.notes {
        eprintln!("{n}");
    }
    let o =
        sim.run(&RunOptions { progress: opts.progress, interrupt: opts.interrupt.clone(), ..RunOptions::default() })?;
    Ok((o, sim.series().to_vec()))
}

/// The seal of the size files (`alpha-*/size-*.json`): a granwgpu header
/// line, then the JSON of a [`SizeResult`].
pub const SIZE_SEAL: Seal = Seal { kind: "size-result", format: 1 };

/// Where the result of one size is kept.
pub fn size_path(out: &Path, alpha: f64, r: f64) -> PathBuf {
    alpha_dir(out, alpha).join(format!("size-{r:.3}.json"))
}

/// A finished size made with the settings `key`; `None` if there is none or
/// it was made with other settings (it is then rerun and replaced); an error
/// if the file is damaged.
pub fn load_size(path: &Path, key: &str) -> anyhow::Result<Option<SizeResult>> {
    if !path.exists() {
        return Ok(None);
    }
    let body = SIZE_SEAL.read(path)?;
    let saved: SizeResult = serde_json::from_slice(&body).with_context(|| {
        format!("{} passed its checksum but does not decode: delete it to rerun the size", path.display())
    })?;
    Ok((saved.key == key).then_some(saved))
}

/// Runs (or loads) one size; `None` if interrupted.
pub fn run_size(spec: &SweepSpec, alpha: f64, r: f64, opts: &Options) -> anyhow::Result<Option<SizeResult>> {
    let dir = alpha_dir(&opts.out, alpha);
    std::fs::create_dir_all(&dir)?;
    let path = size_path(&opts.out, alpha, r);
    let k = key(spec, alpha, r);
    if let Some(saved) = load_size(&path, &k)? {
        eprintln!("alpha {alpha}, L_x/L_c = {r}: finished earlier, reusing {}", path.display());
        return Ok(Some(saved));
    }
    let setup = spec.scene(alpha, r, None).resolve()?;
    eprintln!(
        "alpha {alpha}, L_x/L_c = {r}: L_x = {:.2}, N = {}, {} trajectories, equilibrate {:.0} + sample {:.0} time units",
        setup.length,
        setup.particles,
        setup.trajectories,
        setup.equilibrate_steps as f64 * setup.time_step,
        setup.sample_steps as f64 * setup.time_step
    );
    let (o, rows) = run_one(setup.clone(), opts)?;
    if o.interrupted {
        return Ok(None);
    }
    let st = o.results.stationarity.clone().ok_or_else(|| anyhow::anyhow!("too few samples to test stationarity"))?;
    let (unstable, stationary, drift_z) = (st.unstable, st.stationary, st.energy_drift_z);
    let (ratio, growth_z) = (st.mode_growth_ratio.unwrap_or(f64::NAN), st.mode_growth_z.unwrap_or(f64::NAN));
    let series: Vec<(f64, f64, f64)> =
        rows.iter().step_by(10).map(|r| (r.time, r.energy_per_particle.mean, r.mode1_power)).collect();

    let (ro, _) = if unstable {
        // No reference needed for a size that is left out.
        (o.clone(), Vec::new())
    } else {
        let rs = spec.scene(alpha, r, Some(setup.particles as u64)).resolve()?;
        let (ro, rr) = run_one(rs, opts)?;
        if ro.interrupted {
            return Ok(None);
        }
        (ro, rr)
    };
    let obs = |o: &crate::simulation::Outcome, name: &str| -> Estimate {
        o.results.observables.get(name).copied().unwrap_or_default()
    };
    let res = SizeResult {
        alpha,
        ratio: r,
        length: setup.length,
        particles: setup.particles,
        trajectories: setup.trajectories,
        energy_per_particle: obs(&o, "energy_per_particle"),
        sigma_e2: obs(&o, "sigma_e2"),
        mode1_power: o.results.modes.first().map(|m| m.power).unwrap_or_default(),
        reference_energy_per_particle: if unstable { Estimate::default() } else { obs(&ro, "energy_per_particle") },
        reference_n_sigma_e2: if unstable { Estimate::default() } else { obs(&ro, "n_sigma_e2") },
        stationary,
        unstable,
        energy_drift_z: drift_z,
        mode_growth_ratio: ratio,
        mode_growth_z: growth_z,
        equilibrate_time: setup.equilibrate_steps as f64 * setup.time_step,
        sample_time: setup.sample_steps as f64 * setup.time_step,
        collisions_per_particle: o.results.collisions_per_particle,
        particle_steps: o.particle_steps_per_second * o.wall_seconds
            + if unstable { 0.0 } else { ro.particle_steps_per_second * ro.wall_seconds },
        wall_seconds: o.wall_seconds + if unstable { 0.0 } else { ro.wall_seconds },
        backend: o.backend.clone(),
        series,
        key: k,
    };
    SIZE_SEAL.write(&path, serde_json::to_string_pretty(&res)?.as_bytes())?;
    let verdict = if unstable {
        format!("UNSTABLE: the k_min mode power grew x{ratio:.2} across the window ({growth_z:.1} sigma): vortices")
    } else if !stationary {
        format!("NOT STATIONARY: the energy drifts by {drift_z:.1} sigma across the window; left out of the fits")
    } else {
        "stationary".to_string()
    };
    eprintln!("  -> {verdict} ({:.1} s)", res.wall_seconds);
    Ok(Some(res))
}
