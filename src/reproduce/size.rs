//! One size of a sweep: the layered steady-state run and its homogeneous
//! reference, saved at once as a sealed size file so that an interrupted
//! sweep resumes from the finished sizes.

use super::{Options, SweepSpec, alpha_dir, key};
use crate::files::Seal;
use crate::observe::{Observable, SeriesRow};
use crate::run_folder::{Ending, FolderRun, ShardStart};
use crate::scene::{Scene, Setup, Shard};
use crate::shard::{self, ShardFile};
use crate::simulation::{Outcome, RunOptions, Simulation};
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
    /// The scaled energy distribution of the layered run and of its reference
    /// (absent in size files of earlier versions).
    #[serde(default)]
    pub energy_pdf: Option<crate::pdf::EnergyPdf>,
    #[serde(default)]
    pub reference_energy_pdf: Option<crate::pdf::EnergyPdf>,
}

/// The two runs of a size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// The layered steady-state run at L_x = r L_c.
    Layered,
    /// Its homogeneous reference with the same N.
    Reference,
}

impl Part {
    pub fn name(self) -> &'static str {
        match self {
            Part::Layered => "layered",
            Part::Reference => "reference",
        }
    }
}

/// The scene of one part of size r.
pub fn part_scene(spec: &SweepSpec, alpha: f64, r: f64, part: Part) -> anyhow::Result<Scene> {
    Ok(match part {
        Part::Layered => spec.scene(alpha, r, None),
        Part::Reference => {
            let layered = spec.scene(alpha, r, None).resolve()?;
            spec.scene(alpha, r, Some(layered.physics.particles as u64))
        }
    })
}

/// The folder of shard `k` of a part of size r.
pub fn shard_dir(out: &Path, alpha: f64, r: f64, part: Part, k: Shard) -> PathBuf {
    alpha_dir(out, alpha)
        .join(format!("size-{r:.3}"))
        .join(part.name())
        .join(format!("shard-{}-of-{}", k.index, k.count))
}

/// Whether shard `k` of both parts of size r is finished, from the front
/// of its shard files (a submission asks this of every shard; the task and
/// the merge read them whole and check them).
pub fn shard_done(spec: &SweepSpec, alpha: f64, r: f64, k: Shard, out: &Path) -> anyhow::Result<bool> {
    for part in [Part::Layered, Part::Reference] {
        let setup = part_scene(spec, alpha, r, part)?.resolve()?.shard(k)?;
        let dir = shard_dir(out, alpha, r, part, k);
        if !shard::path(&dir).exists() || !shard::same_run(&ShardFile::read_head(&dir)?.setup, &setup) {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Runs shard `k` of a part into its folder, or resumes it from its
/// checkpoint, or reuses it when it is finished; `None` if interrupted (its
/// checkpoint is then in the folder).
pub fn run_shard(
    spec: &SweepSpec,
    alpha: f64,
    r: f64,
    part: Part,
    k: Shard,
    opts: &Options,
) -> anyhow::Result<Option<ShardFile>> {
    let mut scene = part_scene(spec, alpha, r, part)?;
    // A cluster task may be stopped at its time limit: checkpoint every 10
    // minutes (it changes no result).
    scene.run.checkpoint_seconds = 600.0;
    scene.run.threads = opts.threads;
    let setup = scene.resolve()?.shard(k)?;
    let dir = shard_dir(&opts.out, alpha, r, part, k);
    let mut run = match FolderRun::shard(&dir, &scene, setup, opts.backend, opts.adapter.as_deref())? {
        ShardStart::Finished(f) => return Ok(Some(*f)),
        ShardStart::Run(run) => run,
    };
    if let Some(step) = run.resumed_from() {
        eprintln!("  {} shard {k}: resuming from step {step}", part.name());
    }
    match run.execute(opts.watch.clone(), opts.interrupt.clone(), None)? {
        Ending::Shard(f, _) => Ok(Some(*f)),
        Ending::Interrupted(_) => Ok(None),
        Ending::Report(_) => anyhow::bail!("{}: a shard ended with a report instead of its shard file", dir.display()),
    }
}

/// The shard folders of a part, all of which must be finished.
fn merge_part(spec: &SweepSpec, alpha: f64, r: f64, part: Part, out: &Path, n: u32) -> anyhow::Result<shard::Merged> {
    let dirs: Vec<PathBuf> = (0..n).map(|k| shard_dir(out, alpha, r, part, Shard { index: k, count: n })).collect();
    let what = || format!("alpha {alpha}, L_x/L_c = {r}, {} run", part.name());
    let m = shard::merge(&dirs, false).with_context(what)?;
    let expected = part_scene(spec, alpha, r, part)?.resolve()?;
    if !shard::same_run(&m.setup, &expected) {
        anyhow::bail!(
            "{}: the shards in {} were run with other settings than this sweep's: delete them to rerun",
            what(),
            dirs[0].display()
        );
    }
    Ok(m)
}

/// One part of a size: run in one go, or shard by shard and merged (bitwise
/// the same). `None` if interrupted.
fn run_part(
    spec: &SweepSpec,
    alpha: f64,
    r: f64,
    part: Part,
    opts: &Options,
) -> anyhow::Result<Option<(Outcome, Vec<SeriesRow>)>> {
    if opts.shards > 1 {
        for k in 0..opts.shards {
            if run_shard(spec, alpha, r, part, Shard { index: k, count: opts.shards }, opts)?.is_none() {
                return Ok(None);
            }
        }
        let m = merge_part(spec, alpha, r, part, &opts.out, opts.shards)?;
        return Ok(Some((m.outcome, m.series)));
    }
    let mut scene = part_scene(spec, alpha, r, part)?;
    scene.run.threads = opts.threads;
    let mut sim = Simulation::with_adapter(scene.resolve()?, opts.backend, opts.adapter.as_deref())?;
    for n in sim.notes() {
        eprintln!("{n}");
    }
    let o =
        sim.run(&RunOptions { watch: opts.watch.clone(), interrupt: opts.interrupt.clone(), ..RunOptions::default() })?;
    Ok((!o.interrupted).then(|| (o, sim.series())))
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
        "alpha {alpha}, L_x/L_c = {r}: L_x = {:.2}, N = {}, {} trajectories{}, equilibrate {:.0} + sample {:.0} time units",
        setup.domain.length(),
        setup.physics.particles,
        setup.execution.trajectories,
        if opts.shards > 1 { format!(" in {} shards", opts.shards) } else { String::new() },
        setup.schedule.equilibrate_steps as f64 * setup.dynamics.time_step,
        setup.schedule.sample_steps as f64 * setup.dynamics.time_step
    );
    let Some((o, rows)) = run_part(spec, alpha, r, Part::Layered, opts)? else { return Ok(None) };
    let unstable = o.results.stationarity.as_ref().is_some_and(|s| s.unstable);
    // No reference is needed for a size that is left out.
    let reference = if unstable {
        None
    } else {
        match run_part(spec, alpha, r, Part::Reference, opts)? {
            Some((ro, _)) => Some(ro),
            None => return Ok(None),
        }
    };
    let res = size_result(&setup, r, (&o, &rows), reference.as_ref(), k)?;
    save_size(&path, &res)?;
    Ok(Some(res))
}

/// Merges the finished shards of size r that a cluster ran into its size
/// file (for the merge job of `reproduce --submit`); the reference is left
/// out, as in [`run_size`], when the layered run is unstable.
pub fn merge_size(spec: &SweepSpec, alpha: f64, r: f64, out: &Path, shards: u32) -> anyhow::Result<SizeResult> {
    let path = size_path(out, alpha, r);
    let k = key(spec, alpha, r);
    if let Some(saved) = load_size(&path, &k)? {
        return Ok(saved);
    }
    let setup = spec.scene(alpha, r, None).resolve()?;
    let m = merge_part(spec, alpha, r, Part::Layered, out, shards)?;
    let unstable = m.outcome.results.stationarity.as_ref().is_some_and(|s| s.unstable);
    let reference =
        if unstable { None } else { Some(merge_part(spec, alpha, r, Part::Reference, out, shards)?.outcome) };
    let res = size_result(&setup, r, (&m.outcome, &m.series), reference.as_ref(), k)?;
    save_size(&path, &res)?;
    Ok(res)
}

/// The size file of a size from its layered run and (if stable) its reference.
fn size_result(
    setup: &Setup,
    r: f64,
    (o, rows): (&Outcome, &[SeriesRow]),
    reference: Option<&Outcome>,
    k: String,
) -> anyhow::Result<SizeResult> {
    let st = o.results.stationarity.clone().ok_or_else(|| anyhow::anyhow!("too few samples to test stationarity"))?;
    let (unstable, stationary, drift_z) = (st.unstable, st.stationary, st.energy_drift_z);
    let (ratio, growth_z) = (st.mode_growth_ratio.unwrap_or(f64::NAN), st.mode_growth_z.unwrap_or(f64::NAN));
    let series: Vec<(f64, f64, f64)> =
        rows.iter().step_by(10).map(|r| (r.time, r.energy_per_particle.mean, r.mode1_power)).collect();
    // A name missing from the results is an error, never 0 ± 0.
    let obs = |o: &Outcome, name: Observable| o.results.get(name);
    let ref_obs = |name: Observable| -> anyhow::Result<Estimate> {
        Ok(reference.map(|ro| obs(ro, name)).transpose()?.unwrap_or_default())
    };
    Ok(SizeResult {
        alpha: setup.physics.alpha,
        ratio: r,
        length: setup.domain.length(),
        particles: setup.physics.particles,
        trajectories: setup.execution.trajectories,
        energy_per_particle: obs(o, Observable::EnergyPerParticle)?,
        sigma_e2: obs(o, Observable::SigmaE2)?,
        mode1_power: o.results.modes.first().map(|m| m.power).unwrap_or_default(),
        reference_energy_per_particle: ref_obs(Observable::EnergyPerParticle)?,
        reference_n_sigma_e2: ref_obs(Observable::NSigmaE2)?,
        stationary,
        unstable,
        energy_drift_z: drift_z,
        mode_growth_ratio: ratio,
        mode_growth_z: growth_z,
        equilibrate_time: setup.schedule.equilibrate_steps as f64 * setup.dynamics.time_step,
        sample_time: setup.schedule.sample_steps as f64 * setup.dynamics.time_step,
        collisions_per_particle: o.results.collisions_per_particle,
        // The reference has the same N and trajectories.
        particle_steps: setup.physics.particles as f64
            * setup.execution.trajectories as f64
            * (o.steps_done + reference.map_or(0, |ro| ro.steps_done)) as f64,
        wall_seconds: o.wall_seconds + reference.map_or(0.0, |ro| ro.wall_seconds),
        backend: o.backend.clone(),
        series,
        key: k,
        energy_pdf: o.results.energy_pdf.clone(),
        reference_energy_pdf: reference.and_then(|ro| ro.results.energy_pdf.clone()),
    })
}

fn save_size(path: &Path, res: &SizeResult) -> anyhow::Result<()> {
    SIZE_SEAL.write(path, serde_json::to_string_pretty(res)?.as_bytes())?;
    let verdict = if res.unstable {
        format!(
            "UNSTABLE: the k_min mode power grew x{:.2} across the window ({:.1} sigma): vortices",
            res.mode_growth_ratio, res.mode_growth_z
        )
    } else if !res.stationary {
        format!(
            "NOT STATIONARY: the energy drifts by {:.1} sigma across the window; left out of the fits",
            res.energy_drift_z
        )
    } else {
        "stationary".to_string()
    };
    eprintln!("  -> alpha {}, L_x/L_c = {}: {verdict} ({:.1} s)", res.alpha, res.ratio, res.wall_seconds);
    Ok(())
}
