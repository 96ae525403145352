//! The `granwgpu` command line: clap only; the work is in the library.

use anyhow::Context;
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};
use granwgpu::bench::Workload;
use granwgpu::observe::Phase;
use granwgpu::reproduce::slurm::{SlurmOptions, Submit};
use granwgpu::reproduce::{Preset, SweepSpec};
use granwgpu::run_folder::{Ending, FolderRun, RunFolder, Start};
use granwgpu::simulation::{Progress, Watch};
use granwgpu::theory::{EffectsTable, TheoryRow};
use granwgpu::{Backend, Scene, report};
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(name = "granwgpu", version, about = "DSMC of dilute granular gases near the clustering instability")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Which engine runs the work.
#[derive(clap::Args)]
struct EngineArgs {
    #[arg(long, default_value = "cpu", value_parser = choice::<Backend>(Backend::NAMES, Backend::HELP))]
    backend: Backend,
    /// Pick the GPU adapter whose name contains this (see `granwgpu devices`).
    #[arg(long)]
    adapter: Option<String>,
}

/// Handing a sweep to Slurm.
#[derive(clap::Args)]
struct SlurmArgs {
    /// Write the batch scripts (OUT/slurm/) and submit them with sbatch
    /// (`slurm`), or only write them (`print`); see docs/cluster.md.
    #[arg(long, value_parser = choice::<Submit>(Submit::NAMES, Submit::HELP))]
    submit: Option<Submit>,
    /// Slurm partition of every job.
    #[arg(long, requires = "submit")]
    partition: Option<String>,
    /// Slurm account of every job.
    #[arg(long, requires = "submit")]
    account: Option<String>,
    /// CPUs per array task (default: 4 on the CPU backend, 2 with a GPU).
    #[arg(long, requires = "submit")]
    cpus_per_task: Option<u32>,
    /// Time limit per array task, in Slurm's format (default: the cost
    /// estimate times --time-margin, at least 10 minutes).
    #[arg(long, requires = "submit")]
    time_limit: Option<String>,
    /// Safety factor on the estimated task time.
    #[arg(long, default_value_t = 3.0, requires = "submit")]
    time_margin: f64,
    /// Another #SBATCH option for every job, verbatim (repeatable), e.g. --sbatch-arg=--qos=long.
    #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true, requires = "submit")]
    sbatch_arg: Vec<String>,
}

#[derive(Subcommand)]
enum SweepStep {
    /// One array task: shard K/N of one size, its layered run and its reference.
    Task {
        out: PathBuf,
        #[arg(long)]
        alpha: f64,
        /// L_x/L_c of the size.
        #[arg(long)]
        size: f64,
        #[arg(long, value_name = "K/N")]
        shard: granwgpu::scene::Shard,
        #[command(flatten)]
        engine: EngineArgs,
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Merge the shards of every size of one α and analyse it.
    Merge {
        out: PathBuf,
        #[arg(long)]
        alpha: f64,
        #[arg(long, value_name = "N")]
        shards: u32,
    },
    /// Table 1 and the figures from the finished sizes.
    Table {
        out: PathBuf,
        /// Refit with this fit window (L_x/L_c(theory) of the smallest
        /// size fitted), saved in OUT/sweep.json.
        #[arg(long, value_name = "RATIO")]
        fit_from: Option<f64>,
        /// Refit with this function of L_x (pole, mode, pole-plus-constant),
        /// saved in OUT/sweep.json.
        #[arg(long, value_name = "SHAPE")]
        fit_shape: Option<granwgpu::reproduce::FitShape>,
    },
    /// Table 1 of several sweep folders together (e.g. one per α): writes
    /// OUT/table1.md, table1.json, amplitudes.{svg,png} and figure5.{svg,png}.
    Combine {
        /// The sweep folders (each a `reproduce --out`).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Fit every folder from this window instead of its own.
        #[arg(long, value_name = "RATIO")]
        fit_from: Option<f64>,
        /// Fit every folder with this shape instead of its own (needs --fit-from).
        #[arg(long, value_name = "SHAPE", requires = "fit_from")]
        fit_shape: Option<granwgpu::reproduce::FitShape>,
    },
    /// Bias and coverage of the Table 1 fits on synthetic sweeps with the
    /// finished sweep's sizes, measured errors and fitted parameters
    /// (writes alpha-*/fit-coverage.json).
    FitCoverage {
        out: PathBuf,
        /// The α to study; default: every α of the sweep.
        #[arg(long = "alpha")]
        alpha: Vec<f64>,
        /// Synthetic sweeps.
        #[arg(long, default_value_t = 200)]
        sweeps: u32,
        /// Bootstrap redraws per synthetic sweep.
        #[arg(long, default_value_t = 200)]
        replicates: u32,
        /// The function of L_x the synthetic sweeps are made from, fitted to
        /// the sweep with this shape (default: the sweep's own fit shape,
        /// which is the one studied).
        #[arg(long, value_name = "SHAPE")]
        truth_shape: Option<granwgpu::reproduce::FitShape>,
    },
}

#[derive(Subcommand)]
enum Command {
    /// First-Sonine theory: a2, ζ*, η*, L_c, k_c, A_ε, A_σ (docs/method.md §5);
    /// the white-noise a2 and ζ* (§9); with --beta, rough spheres' T_rot/T_tr
    /// and ζ*_tr (§8); with --strength, the white-noise temperature.
    Theory {
        /// Coefficient(s) of restitution; default: the paper's five.
        #[arg(long = "alpha")]
        alpha: Vec<f64>,
        /// 3: hard spheres; 2: hard disks (lengths in 1/(n sigma)).
        #[arg(long, default_value = "3", value_parser = parse_dimension)]
        dimension: granwgpu::Dimension,
        /// Tangential restitution(s) β of rough spheres, in [-1, 1].
        #[arg(long = "beta", allow_negative_numbers = true)]
        beta: Vec<f64>,
        /// Rough spheres' κ = 4I/(mσ²).
        #[arg(long, default_value_t = 0.4)]
        inertia: f64,
        /// White-noise strength ξ²: print the steady temperature it makes
        /// (with --species, the mixture's steady state).
        #[arg(long)]
        strength: Option<f64>,
        /// Particles N for the white-noise temperature (its 1/N correction;
        /// default 2000) and for a box's ⟨ε⟩ (default 20 per cell).
        #[arg(long)]
        particles: Option<u64>,
        /// A periodic box L_x,L_y,L_z: its shear and heat critical lengths,
        /// its smallest modes' growth rates and the shear modes' ⟨ε⟩ and
        /// variance (docs/method.md §10).
        #[arg(long = "box", value_name = "LX,LY,LZ", value_delimiter = ',')]
        box_lengths: Vec<f64>,
        /// The box's cells n_x,n_y,n_z (default: cells of about 0.2, under
        /// the mean free path; an axis of one cell resolves no mode).
        #[arg(long, value_name = "NX,NY,NZ", value_delimiter = ',', requires = "box_lengths")]
        cells: Vec<u32>,
        /// A mixture's species NAME:MASS:DIAMETER:FRACTION, one per flag (two
        /// or more): the HCS's temperature ratios, cooling rate and tracer
        /// limit, Maxwellian and first Sonine (docs/method.md §12), with
        /// --alpha (one, every pair) or --restitution; with --strength, also
        /// the white-noise steady state of --particles N (default 2000).
        #[arg(long = "species", value_name = "NAME:MASS:DIAMETER:FRACTION")]
        species: Vec<String>,
        /// A mixture's α of one pair, K-L=ALPHA (every pair once).
        #[arg(long = "restitution", value_name = "K-L=ALPHA", requires = "species")]
        restitution: Vec<String>,
        /// Uniform shear flow's steady state by linear Grad and the BGK-type
        /// model: a*, η*, P*_ii, P*_xy, ζ/ν₀ (docs/method.md §13).
        #[arg(long)]
        shear: bool,
        /// With --shear: linear Grad's approach to the steady state of a gas
        /// sheared at this rate a (v_h/ℓ₀) from an isotropic Maxwellian at
        /// --from-temperature, printed at --points times up to --until.
        #[arg(long, value_name = "A", requires = "shear")]
        rate: Option<f64>,
        #[arg(long, value_name = "T0", default_value_t = 0.5, requires = "rate")]
        from_temperature: f64,
        #[arg(long, value_name = "TIME", default_value_t = 100.0, requires = "rate")]
        until: f64,
        #[arg(long, value_name = "N", default_value_t = 40, requires = "rate")]
        points: u32,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Run a scene and write DIR/summary.json, DIR/timeseries.csv (and profiles.csv).
    Run {
        /// The scene file (TOML); not with --resume.
        #[arg(required_unless_present = "resume", conflicts_with = "resume")]
        scene: Option<PathBuf>,
        /// Continue the run whose checkpoint is in DIR (its --out), writing the results there.
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
        /// With --resume: continue from the checkpoint the latest one replaced
        /// (checkpoint.prev.bin), e.g. when the latest is damaged.
        #[arg(long, requires = "resume")]
        previous: bool,
        #[command(flatten)]
        engine: EngineArgs,
        /// Output folder; default: out/<scene name>.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scene field, e.g. --set run.trajectories=16 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Override run.seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override run.threads (0 = all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Stop, checkpoint and exit (status 130, like an interruption) at the
        /// first sample at or after step N; continue later with --resume.
        #[arg(long, value_name = "N")]
        stop_at_step: Option<u64>,
        /// Run only shard K of N of the scene's trajectories (0 <= K < N) and
        /// write a shard folder (shard.bin) for `granwgpu merge`; default
        /// --out: out/<scene name>-shard-K-of-N.
        #[arg(long, value_name = "K/N", conflicts_with = "resume")]
        shard: Option<granwgpu::scene::Shard>,
    },
    /// Merge the shard folders of one run (`run --shard K/N`) into OUT: the
    /// same summary.json, CSVs and report as the run done in one go.
    Merge {
        /// Output folder of the merged run.
        out: PathBuf,
        /// The shard folders, one per shard, in any order.
        #[arg(required = true, num_args = 1..)]
        shards: Vec<PathBuf>,
        /// Merge shards run on different engines or precisions (different
        /// runs: the summary lists where each trajectory came from).
        #[arg(long)]
        allow_mixed: bool,
    },
    /// List the GPU adapters wgpu finds (honours WGPU_BACKEND) with their limits.
    Devices,
    /// What accuracy costs: run SCENE for each value of each knob and report time, observables and bias.
    Cost {
        scene: PathBuf,
        /// KEY=v1,v2,... (repeatable), e.g. --vary dynamics.time_step=0.02,0.01,0.005
        #[arg(long = "vary", value_name = "KEY=V1,V2,...", required = true)]
        vary: Vec<String>,
        /// Bias against first-Sonine `theory`, or a converged `run` (see --reference-set).
        #[arg(long, default_value = "theory")]
        reference: String,
        /// Overrides of the converged reference run, e.g. --reference-set dynamics.time_step=0.0025
        #[arg(long = "reference-set", value_name = "KEY=VALUE")]
        reference_set: Vec<String>,
        /// Observable(s) of the convergence fits (repeatable); the first is the
        /// one of the printed table and the plot.
        #[arg(long, default_value = "a2")]
        observable: Vec<String>,
        /// Bias allowed in the observable, relative (`5%`) or absolute (`1e-4`):
        /// reports the cheapest value of each knob that keeps within it.
        #[arg(long)]
        tolerance: Option<granwgpu::cost::Tolerance>,
        /// Override scene fields of every run.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[command(flatten)]
        engine: EngineArgs,
        /// Output folder; default: out/cost-<scene name>.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Are the error bars right? Run SCENE once per seed and compare the spread
    /// of the results with the errors they report (coverage.csv, pulls.png).
    Coverage {
        /// The scene (not with --merge).
        #[arg(required_unless_present = "merge")]
        scene: Option<PathBuf>,
        /// Analyse the runs of earlier studies (their coverage.json) together
        /// instead of running: studies of one scene with different seeds.
        #[arg(long, value_name = "COVERAGE_JSON", num_args = 1.., conflicts_with = "scene")]
        merge: Vec<PathBuf>,
        /// Also print, per observable, the difference of this study's mean
        /// from that of the study in these coverage.json files (e.g. f32
        /// against f64), with its error from both studies' spreads.
        #[arg(long, value_name = "COVERAGE_JSON", num_args = 1..)]
        against: Vec<PathBuf>,
        /// Independent runs (seeds first-seed, first-seed + 1, …).
        #[arg(long, default_value_t = 16)]
        seeds: u64,
        #[arg(long, default_value_t = 1)]
        first_seed: u64,
        /// Override scene fields of every run.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[command(flatten)]
        engine: EngineArgs,
        /// Output folder; default: out/coverage-<scene name>.
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
    },
    /// Throughput of the standard workloads: particle-steps/s, collisions/s, time per stage.
    Bench {
        #[command(flatten)]
        engine: EngineArgs,
        /// Workload(s); default: all.
        #[arg(long, value_parser = choice::<Workload>(Workload::NAMES, Workload::HELP))]
        workload: Vec<Workload>,
        /// CPU worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Override the workload's number of trajectories.
        #[arg(long)]
        trajectories: Option<u32>,
        /// Override N (homogeneous) or the particles per layer (layered workloads).
        #[arg(long)]
        size: Option<u64>,
        /// Steps per repetition; default: about 3·10⁷ particle-steps.
        #[arg(long)]
        steps: Option<u64>,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Sample every K steps within a repetition, as runs do (`observe.every`,
        /// 10 in the shipped scenes); default: once per repetition.
        #[arg(long, value_name = "K")]
        sample_every: Option<u64>,
        /// A GPU kernel variant, KEY=VALUE (repeatable): the workload scene's
        /// `[gpu]` table, e.g. --gpu fuse_stream=1 --gpu collide_local=256
        /// (docs/gpu.md; an environment variable GRANWGPU_KEY overrides it).
        #[arg(long = "gpu", value_name = "KEY=VALUE", value_parser = parse_key_value)]
        gpu: Vec<(String, String)>,
        /// CPU: also measure this machine's stream bandwidth (a pass like the
        /// stream stage's) and give each stage's modelled traffic as a share of it.
        #[arg(long)]
        roofline: bool,
        /// Override the cells, each of the workload's size (N scales at the
        /// same particles per cell): layers, e.g. --cells 1000, or a box's
        /// per axis, e.g. --cells 40,40,50.
        #[arg(long, value_delimiter = ',')]
        cells: Option<Vec<u32>>,
        /// Print JSON instead of the human summary.
        #[arg(long)]
        json: bool,
        /// Also write the results as JSON to this file (the human summary still prints).
        #[arg(long)]
        json_out: Option<PathBuf>,
    },
    /// Reproduce the paper: size sweeps, fits, Table 1 and Figures 1–4.
    Reproduce {
        #[arg(long, default_value = "quick", value_parser = choice::<Preset>(Preset::NAMES, Preset::HELP))]
        preset: Preset,
        /// 3: hard spheres (the paper); 2: the paper's analysis for hard
        /// disks (a strip of layers; docs/method.md §11).
        #[arg(long, default_value = "3", value_parser = parse_dimension)]
        dimension: granwgpu::Dimension,
        /// Restitution coefficient(s); default: the preset's.
        #[arg(long = "alpha")]
        alpha: Vec<f64>,
        #[command(flatten)]
        engine: EngineArgs,
        /// Output folder; default: out/reproduce-<preset>. Finished sizes there are reused.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Trajectories per size; default: the preset's.
        #[arg(long)]
        trajectories: Option<u32>,
        /// Sizes as L_x/L_c, comma separated (ascending); default: the preset's.
        #[arg(long, value_delimiter = ',')]
        sizes: Vec<f64>,
        #[arg(long)]
        seed: Option<u64>,
        /// ALPHA=L_C: compute the relaxation time τ_E, and so each size's
        /// equilibration and sampling, from this measured critical length
        /// (repeatable; default: the first-Sonine L_c). The sizes stay
        /// multiples of the theory's L_c.
        #[arg(long = "tau-critical-length", value_name = "ALPHA=L_C", value_parser = parse_alpha_length)]
        tau_critical_length: Vec<(f64, f64)>,
        /// Equilibrate each size for this many τ_E (default: the preset's; 4 for quick and paper).
        #[arg(long, value_name = "TAUS")]
        equilibrate_tau: Option<f64>,
        /// Sample each size for this many τ_E (default: the preset's; 10 for quick and paper).
        #[arg(long, value_name = "TAUS")]
        sample_tau: Option<f64>,
        /// Sampling time of each size's homogeneous reference, in ℓ₀/v_h
        /// (default: the preset's; 400 for every preset).
        #[arg(long, value_name = "TIME")]
        reference_sample: Option<f64>,
        /// The fit window: Table 1's fits use the stable sizes with
        /// L_x/L_c(theory) ≥ this (default: 0.9; smoke 0.8).
        #[arg(long, value_name = "RATIO")]
        fit_from: Option<f64>,
        /// The function of L_x Table 1's fits use: pole (the leading term,
        /// the default), mode (the linear theory's shear mode whole) or
        /// pole-plus-constant (docs/method.md §6).
        #[arg(long, value_name = "SHAPE")]
        fit_shape: Option<granwgpu::reproduce::FitShape>,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
        /// Print the estimated cost and stop.
        #[arg(long)]
        estimate_only: bool,
        /// Split each size's trajectories (and its reference's) into N shards,
        /// merged bitwise into the same results; without --submit they run
        /// here one after another.
        #[arg(long, default_value_t = 1, value_name = "N")]
        shards: u32,
        /// CPU worker threads per run (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        #[command(flatten)]
        slurm: SlurmArgs,
    },
    /// The steps of a sweep that `reproduce --submit` hands to a cluster
    /// (they read the sweep from OUT/sweep.json).
    Sweep {
        #[command(subcommand)]
        step: SweepStep,
    },
}

/// The command line's advice for a library error that has one.
/// `ALPHA=L_C`, both positive.
fn parse_alpha_length(text: &str) -> Result<(f64, f64), String> {
    let bad = || format!("expected ALPHA=L_C with 0 < ALPHA <= 1 and L_C > 0 (e.g. 0.8=4.19), got {text:?}");
    let (a, l) = text.split_once('=').ok_or_else(bad)?;
    let (a, l): (f64, f64) = (a.trim().parse().map_err(|_| bad())?, l.trim().parse().map_err(|_| bad())?);
    if !(a > 0.0 && a <= 1.0 && l > 0.0 && l.is_finite()) {
        return Err(bad());
    }
    Ok((a, l))
}

/// A clap parser for one of the library's named enums ([`granwgpu::named`]):
/// the names with their help in `--help`, parsed by `FromStr`.
fn choice<T>(names: &'static [&'static str], help: &'static [&'static str]) -> impl TypedValueParser<Value = T>
where
    T: FromStr<Err = String> + Clone + Send + Sync + 'static,
{
    let values = names.iter().zip(help).map(|(n, h)| PossibleValue::new(*n).help(h.trim()));
    PossibleValuesParser::new(values).try_map(|s| s.parse::<T>())
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("error: {}", granwgpu::error_message(&e));
        std::process::exit(1);
    }
}

fn real_main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Theory {
            alpha,
            dimension,
            beta,
            inertia,
            strength,
            particles,
            box_lengths,
            cells,
            species,
            restitution,
            shear,
            rate,
            from_temperature,
            until,
            points,
            json,
        } => {
            if let Some(rate) = rate {
                return shear_approach(&alpha, dimension, rate, from_temperature, (until, points), json);
            }
            if shear {
                return shear_theory(&alpha, dimension, json);
            }
            if !species.is_empty() {
                let white_noise = strength.map(|s| (s, particles.unwrap_or(2000)));
                return mixture_theory(&species, &alpha, &restitution, dimension, white_noise, json);
            }
            if !box_lengths.is_empty() {
                return box_theory(&alpha, &box_lengths, &cells, particles, dimension, json);
            }
            let table = EffectsTable::new(dimension, alpha, &beta, inertia, strength, particles.unwrap_or(2000))?;
            let effects = !beta.is_empty() || strength.is_some();
            if json {
                // One JSON document: the smooth table alone, or an object with the effects too.
                println!("{}", table.json(effects)?);
                return Ok(());
            }
            theory(&table.alphas, table.dimension);
            if effects {
                effects_theory(&table);
            }
            Ok(())
        }
        Command::Sweep { step } => sweep(step),
        Command::Reproduce {
            preset,
            dimension,
            alpha,
            engine,
            out,
            trajectories,
            sizes,
            seed,
            tau_critical_length,
            equilibrate_tau,
            sample_tau,
            reference_sample,
            fit_from,
            fit_shape,
            quiet,
            estimate_only,
            shards,
            threads,
            slurm,
        } => {
            let mut spec = SweepSpec::preset(preset);
            spec.dimension = dimension;
            if !alpha.is_empty() {
                spec.alphas = alpha;
            }
            if let Some(t) = trajectories {
                spec.trajectories = t;
            }
            if !sizes.is_empty() {
                spec.ratios = sizes;
            }
            if let Some(s) = seed {
                spec.seed = s;
            }
            spec.tau_critical_lengths = tau_critical_length;
            if let Some(f) = fit_from {
                spec.fit_from = f;
            }
            if let Some(s) = fit_shape {
                spec.fit_shape = s;
            }
            for (given, field) in [
                (equilibrate_tau, &mut spec.eq_tau),
                (sample_tau, &mut spec.sample_tau),
                (reference_sample, &mut spec.ref_sample),
            ] {
                if let Some(v) = given {
                    *field = v;
                }
            }
            let out = out.unwrap_or_else(|| PathBuf::from(format!("out/reproduce-{preset:?}").to_lowercase()));
            let run = Reproduce { engine, out, quiet, estimate_only, shards, threads, slurm };
            reproduce(spec, run)
        }
        Command::Bench {
            engine,
            workload,
            threads,
            trajectories,
            size,
            steps,
            repeats,
            sample_every,
            gpu,
            roofline,
            cells,
            json,
            json_out,
        } => {
            let list = if workload.is_empty() { granwgpu::bench::Workload::ALL.to_vec() } else { workload };
            if repeats == 0 {
                anyhow::bail!("--repeats 0: at least one repetition is needed");
            }
            let EngineArgs { backend, adapter } = engine;
            if sample_every == Some(0) {
                anyhow::bail!("--sample-every 0: give a number of steps of 1 or more");
            }
            let opts = granwgpu::bench::BenchOptions {
                backend,
                adapter,
                threads,
                trajectories,
                size,
                steps,
                repeats,
                sample_every,
                gpu,
                roofline,
                cells,
            };
            let mut all = Vec::new();
            for w in list {
                let r = granwgpu::bench::run(w, &opts)?;
                if !json {
                    print!("{}", granwgpu::bench::human(&r));
                }
                all.push(r);
            }
            let text = serde_json::to_string_pretty(&all)?;
            if json {
                println!("{text}");
            }
            if let Some(path) = json_out {
                granwgpu::files::write_atomic(&path, (text + "\n").as_bytes())?;
            }
            Ok(())
        }
        Command::Cost { scene, vary, reference, reference_set, observable, tolerance, set, engine, out } => {
            let sc = Scene::load(&scene, &set)?;
            let setup = sc.resolve()?;
            let knobs = vary.iter().map(|v| granwgpu::cost::parse_vary(v)).collect::<anyhow::Result<Vec<_>>>()?;
            let reference = match reference.as_str() {
                "theory" => granwgpu::cost::Reference::Theory,
                "run" => {
                    if reference_set.is_empty() {
                        anyhow::bail!(
                            "--reference run needs --reference-set KEY=VALUE (what makes the reference converged)"
                        );
                    }
                    granwgpu::cost::Reference::Run(reference_set)
                }
                other => anyhow::bail!("--reference {other}: use `theory` or `run`"),
            };
            let out = out.unwrap_or_else(|| {
                PathBuf::from("out").join(format!("cost-{}", sc.name.clone().unwrap_or_else(|| "scene".into())))
            });
            let rows = granwgpu::cost::sweep(&sc, &knobs, &reference, engine.backend, engine.adapter.as_deref())?;
            let fits: Vec<_> = observable
                .iter()
                .flat_map(|o| granwgpu::cost::convergence(&rows, o, setup.dynamics.splitting, tolerance))
                .collect();
            granwgpu::cost::write(&out, &rows, &fits, &observable[0])?;
            print!("{}", granwgpu::cost::human(&rows, &observable[0]));
            print!("{}", granwgpu::cost::human_convergence(&fits));
            println!("wrote {}", out.join("cost.csv").display());
            Ok(())
        }
        Command::Coverage { scene, merge, against, seeds, first_seed, set, engine, out, quiet } => {
            let (runs, name) = match scene {
                Some(scene) => {
                    if seeds < 3 {
                        anyhow::bail!(
                            "--seeds {seeds}: a coverage study needs at least 3 runs (16 or more to say much)"
                        );
                    }
                    let sc = Scene::load(&scene, &set)?;
                    let study = granwgpu::coverage::Study {
                        scene: &sc,
                        seeds,
                        first_seed,
                        backend: engine.backend,
                        adapter: engine.adapter.as_deref(),
                        progress: !quiet,
                    };
                    (granwgpu::coverage::run(&study)?, sc.name.clone().unwrap_or_else(|| "scene".into()))
                }
                None => (granwgpu::coverage::load(&merge)?, "merged".to_string()),
            };
            let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("coverage-{name}")));
            let cov = granwgpu::coverage::analyse(&runs);
            granwgpu::coverage::write(&out, &runs, &cov)?;
            print!("{}", granwgpu::coverage::human(&cov));
            if !against.is_empty() {
                let reference = granwgpu::coverage::analyse(&granwgpu::coverage::load(&against)?);
                let d = granwgpu::coverage::compare(&reference, &cov);
                granwgpu::files::write_atomic(
                    &out.join("difference.json"),
                    serde_json::to_string_pretty(&d)?.as_bytes(),
                )?;
                print!("{}", granwgpu::coverage::human_compare(&d));
            }
            println!("wrote {}", out.join("coverage.csv").display());
            Ok(())
        }
        Command::Devices => {
            let list = granwgpu::gpu::describe_adapters(granwgpu::gpu::GpuBackend::Any);
            if list.is_empty() {
                println!(
                    "no GPU adapters found (install a driver, or mesa-vulkan-drivers for lavapipe); --backend cpu always works"
                );
            }
            for l in list {
                println!("{l}");
            }
            Ok(())
        }
        Command::Merge { out, shards, allow_mixed } => {
            let _folder = RunFolder::new_run(&out)?;
            let t = std::time::Instant::now();
            let m = granwgpu::shard::merge(&shards, allow_mixed)?;
            report::write(&out, &m.scene, &m.setup, &m.outcome, &m.series, m.grid.as_ref(), &m.notes)?;
            print!("{}", report::human(&m.setup, &m.outcome));
            println!(
                "merged {} shards in {:.2} s; wrote {}",
                shards.len(),
                t.elapsed().as_secs_f64(),
                out.join("summary.json").display()
            );
            Ok(())
        }
        Command::Run { scene, resume, previous, engine, out, mut set, seed, threads, quiet, stop_at_step, shard } => {
            if let Some(s) = seed {
                set.push(format!("run.seed={s}"));
            }
            if let Some(t) = threads {
                set.push(format!("run.threads={t}"));
            }
            let start = match (scene, resume) {
                (_, Some(dir)) => {
                    if !set.is_empty() || out.is_some() {
                        anyhow::bail!(
                            "--resume continues a run as it was: --set, --seed, --threads and --out do not apply"
                        );
                    }
                    let which = if previous {
                        granwgpu::checkpoint::Which::Previous
                    } else {
                        granwgpu::checkpoint::Which::Latest
                    };
                    Start::Resume { dir, which }
                }
                (Some(path), None) => Start::New { scene: Box::new(Scene::load(&path, &set)?), shard, out },
                (None, None) => unreachable!("clap requires SCENE or --resume"),
            };
            run(start, engine, quiet, stop_at_step)
        }
    }
}

/// `theory --box`: per α, the box's critical lengths, its smallest modes'
/// growth rates and the shear modes' ⟨ε⟩ and variance.
fn box_theory(
    alphas: &[f64],
    lengths: &[f64],
    cells: &[u32],
    particles: Option<u64>,
    dimension: granwgpu::Dimension,
    json: bool,
) -> anyhow::Result<()> {
    let rows = granwgpu::theory::BoxTheory::table(alphas, lengths, cells, particles, dimension)?;
    let (l, c, n) = (rows[0].lengths, rows[0].cells, rows[0].particles);
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    if dimension == granwgpu::Dimension::Two {
        println!(
            "planar box of disks {} x {} in {} x {} cells, N = {n}; linear hydrodynamics, steady representation (docs/method.md §10, §11)",
            l[0], l[1], c[0], c[1]
        );
    } else {
        println!(
            "box {} x {} x {} in {} x {} x {} cells, N = {n}; linear hydrodynamics, steady representation (docs/method.md §10)",
            l[0], l[1], l[2], c[0], c[1], c[2]
        );
    }
    println!("power growth rates: shear zeta*(1 - (k/k_c)^2), heat 2 max Re lambda(k); negative: the mode decays");
    for r in &rows {
        let pred = match (r.epsilon_critical, r.sigma2_critical, r.epsilon, r.epsilon_lattice) {
            (Some(ec), Some(vc), Some(e), Some(el)) => format!(
                "shear modes: <eps> = {ec:.4e}, var(eps) = {vc:.4e} at k_min; <eps> = {e:.4e} with every mode of k lambda <= 1, {el:.4e} with every mode the grid resolves"
            ),
            _ => format!("{} shear mode(s) unstable: no stationary state", r.unstable_shear_modes),
        };
        println!(
            "alpha = {}: L_c (shear) = {:.4}, L_h (heat) = {:.4}; {pred}",
            r.alpha, r.critical_length, r.heat_critical_length
        );
        for a in &r.axes {
            println!(
                "  k_min along {}: k = {:.4}, L/L_c = {:.3}, L/L_h = {:.3}, shear rate {:+.4}, heat rate {:+.4}",
                ["x", "y", "z"][a.axis],
                a.k,
                a.length_over_lc,
                a.length_over_lh,
                a.shear_power_rate,
                a.heat_power_rate
            );
        }
    }
    Ok(())
}

/// `theory --species`: a mixture's Maxwellian HCS (infinite gas).
fn mixture_theory(
    species: &[String],
    alpha: &[f64],
    restitution: &[String],
    dimension: granwgpu::Dimension,
    white_noise: Option<(f64, u64)>,
    json: bool,
) -> anyhow::Result<()> {
    let specs = species.iter().map(|t| parse_species(t)).collect::<anyhow::Result<Vec<_>>>()?;
    let table = restitution
        .iter()
        .map(|t| {
            let (k, v) =
                t.split_once('=').ok_or_else(|| anyhow::anyhow!("--restitution {t}: give K-L=ALPHA, e.g. a-b=0.8"))?;
            let v: f64 = v.trim().parse().map_err(|_| anyhow::anyhow!("--restitution {t}: {v} is not a number"))?;
            Ok((k.trim().to_string(), v))
        })
        .collect::<anyhow::Result<std::collections::BTreeMap<_, _>>>()?;
    let a = match (alpha, table.is_empty()) {
        ([a], true) => Some(*a),
        ([], false) => None,
        ([], true) => anyhow::bail!("--species: give --alpha A (every pair) or --restitution K-L=ALPHA for each pair"),
        _ => anyhow::bail!("--species: give one --alpha (every pair) or --restitution, not both"),
    };
    let r = granwgpu::scene::mixture_theory(&specs, a, (!table.is_empty()).then_some(&table), dimension, white_noise)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    let names: Vec<&str> = r.species.iter().map(|k| k.name.as_str()).collect();
    println!("mixture of {}, Maxwellian approximation (docs/method.md §12), d = {}", names.join(", "), r.dimension);
    println!("{:>10} {:>8} {:>8} {:>8} {:>10} {:>8}", "species", "mass", "sigma", "x", "T_k/T", "nu_k*");
    for k in &r.species {
        println!(
            "{:>10} {:>8} {:>8} {:>8.4} {:>10.6} {:>8.4}",
            k.name, k.mass, k.diameter, k.fraction, k.temperature_over_mixture, k.collision_frequency
        );
    }
    let pairs: Vec<String> = r.restitution.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!("restitution: {}", pairs.join(", "));
    println!(
        "T_{0}/T_{1} = {2:.6} (tracer limit x_{0} -> 0: {3:.6}); zeta* = {4:.6}, nu* = {5:.6}{6}",
        r.species[0].name,
        r.species[1].name,
        r.temperature_ratio,
        r.tracer_temperature_ratio,
        r.zeta_star,
        r.collision_frequency,
        if r.converged { "" } else { " (NOT converged)" }
    );
    let f = &r.first_sonine;
    let rows: Vec<String> = (r.species.iter().zip(&f.temperatures).zip(&f.a2))
        .map(|((k, t), a)| format!("{} T_k/T {t:.6}, a2 {a:.5}", k.name))
        .collect();
    println!(
        "first Sonine: T_{}/T_{} = {:.6}; zeta* = {:.6}; {}{}",
        r.species[0].name,
        r.species[1].name,
        f.temperature_ratio,
        f.zeta_star,
        rows.join("; "),
        if f.converged { "" } else { " (NOT converged)" }
    );
    if let Some(w) = &r.white_noise {
        let (f, names) = (&w.first_sonine, (&r.species[0].name, &r.species[1].name));
        println!("white-noise steady state (equal force variance), strength {}, N = {}:", w.strength, w.particles);
        println!(
            "  Maxwellian: T = {:.6}, T_{}/T_{} = {:.6}{}",
            w.temperature,
            names.0,
            names.1,
            w.temperature_ratio,
            if w.converged { "" } else { " (NOT converged)" }
        );
        let rows: Vec<String> = (r.species.iter().zip(&f.temperatures).zip(&f.a2))
            .map(|((k, t), a)| format!("{} T_k/T {t:.6}, a2 {a:.5}", k.name))
            .collect();
        println!(
            "  first Sonine: T = {:.6}, T_{}/T_{} = {:.6}; zeta* = {:.6}; {}{}",
            f.temperature.unwrap_or(f64::NAN),
            names.0,
            names.1,
            f.temperature_ratio,
            f.zeta_star,
            rows.join("; "),
            if f.converged { "" } else { " (NOT converged)" }
        );
    }
    Ok(())
}

/// `--species NAME:MASS:DIAMETER:FRACTION`.
fn parse_species(text: &str) -> anyhow::Result<granwgpu::scene::SpeciesSpec> {
    let parts: Vec<&str> = text.split(':').collect();
    let bad = || anyhow::anyhow!("--species {text}: give NAME:MASS:DIAMETER:FRACTION, e.g. heavy:4:1:0.5");
    let [name, mass, diameter, fraction] = parts[..] else { return Err(bad()) };
    let num = |v: &str| v.trim().parse::<f64>().map_err(|_| bad());
    Ok(granwgpu::scene::SpeciesSpec {
        name: name.trim().to_string(),
        mass: num(mass)?,
        diameter: num(diameter)?,
        fraction: Some(num(fraction)?),
        particles: None,
    })
}

/// The effects' theory table (rough spheres for each α and β, the
/// white-noise steady temperature), as text or JSON.
fn effects_theory(t: &EffectsTable) {
    if !t.rough.is_empty() {
        println!("rough spheres, Maxwellian approximation (docs/method.md §8), kappa = {}", t.inertia);
        println!("{:>6} {:>6} {:>9} {:>12} {:>10}", "alpha", "beta", "eta_t", "T_rot/T_tr", "zeta*_tr");
        for r in &t.rough {
            println!(
                "{:>6} {:>6} {:>9.6} {:>12.6} {:>10.6}",
                r.alpha, r.beta, r.eta_t, r.temperature_ratio, r.zeta_star_tr
            );
        }
    }
    if let Some(w) = t.white_noise.first() {
        println!("white-noise steady temperature (docs/method.md §9), strength {}, N = {}", w.strength, w.particles);
        for w in &t.white_noise {
            println!("  alpha = {}: T = {:.6}", w.alpha, w.temperature);
        }
    }
}

/// `--gpu KEY=VALUE`.
fn parse_key_value(text: &str) -> Result<(String, String), String> {
    let (k, v) = text.split_once('=').ok_or_else(|| format!("{text}: give KEY=VALUE, e.g. fuse_stream=1"))?;
    Ok((k.trim().to_string(), v.trim().to_string()))
}

/// `--dimension`: 2 or 3.
fn parse_dimension(text: &str) -> Result<granwgpu::Dimension, String> {
    text.trim().parse::<u32>().map_err(|_| format!("{text}: give 2 or 3")).and_then(granwgpu::Dimension::try_from)
}

fn theory(alphas: &[f64], dimension: granwgpu::Dimension) {
    let rows: Vec<TheoryRow> = alphas.iter().map(|a| TheoryRow::new(*a, dimension)).collect();
    let (what, unit) = match dimension {
        granwgpu::Dimension::Two => ("hard disks", "1/(n sigma)"),
        granwgpu::Dimension::Three => ("hard spheres", "1/(n sigma^2)"),
    };
    println!("first-Sonine theory of {what}, units l0 = {unit}, v_h = (2 T_h/m)^(1/2); A_eps, A_sigma for N_x = 2500");
    let opt = |x: Option<f64>, w: usize| x.map_or(format!("{:>w$}", "-"), |v| format!("{v:>w$.6}"));
    println!(
        "{:>6} {:>10} {:>9} {:>9} {:>9} {:>7} {:>7} {:>10} {:>10} {:>10} {:>9}",
        "alpha", "a2", "zeta*", "nu*", "eta*", "L_c", "k_c", "A_eps", "A_sigma", "a2_wn", "zeta*_wn"
    );
    for r in rows {
        println!(
            "{:>6} {:>10.6} {:>9.6} {:>9.6} {:>9.6} {:>7.2} {:>7.4} {:>10.3e} {:>10.3e} {} {}",
            r.alpha,
            r.a2,
            r.zeta_star,
            r.collision_frequency,
            r.eta_star,
            r.critical_length,
            r.critical_wavenumber,
            r.a_epsilon,
            r.a_sigma,
            opt(r.a2_white_noise, 10),
            opt(r.zeta_star_white_noise, 9)
        );
    }
    println!("a2_wn, zeta*_wn: the white-noise thermostat's steady state (docs/method.md §9)");
}

/// `theory --shear`: the steady uniform shear flow by both closures, per α
/// (default 0.95, 0.9, 0.8, 0.7, 0.5).
fn shear_theory(alphas: &[f64], dimension: granwgpu::Dimension, json: bool) -> anyhow::Result<()> {
    let alphas = if alphas.is_empty() { vec![0.95, 0.9, 0.8, 0.7, 0.5] } else { alphas.to_vec() };
    if let Some(a) = alphas.iter().find(|a| !(**a > 0.0 && **a <= 1.0)) {
        anyhow::bail!("--alpha {a}: the coefficient of restitution must lie in (0, 1]");
    }
    let rows: Vec<granwgpu::shear::ShearTheory> = alphas
        .iter()
        .flat_map(|&a| {
            [granwgpu::shear::ShearTheory::grad(a, dimension), granwgpu::shear::ShearTheory::bgk(a, dimension)]
        })
        .collect();
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "steady uniform shear flow (docs/method.md §13), d = {}: a* = a/nu0, nu0 = p/eta0, P* = P/p",
        dimension.count()
    );
    println!(
        "{:>6} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "alpha", "closure", "a*", "eta*", "P*_xx", "P*_yy", "P*_zz", "P*_xy", "zeta/nu0"
    );
    for r in rows {
        println!(
            "{:>6} {:>7} {:>9.5} {:>9.5} {:>9.5} {:>9.5} {:>9.5} {:>9.5} {:>9.5}",
            r.alpha,
            r.closure,
            r.reduced_rate,
            r.viscosity,
            r.pressure_xx,
            r.pressure_yy,
            r.pressure_zz,
            r.pressure_xy,
            r.cooling_rate
        );
    }
    println!("linear Grad and the viscosity-fitted BGK-type model give the same second moments (docs/method.md §13)");
    Ok(())
}

/// `theory --shear --rate A`: linear Grad's approach to the steady state.
fn shear_approach(
    alphas: &[f64],
    dimension: granwgpu::Dimension,
    rate: f64,
    t0: f64,
    (until, points): (f64, u32),
    json: bool,
) -> anyhow::Result<()> {
    let [alpha] = alphas else { anyhow::bail!("--rate: give one --alpha for the approach to the steady state") };
    if !(until > 0.0 && until.is_finite()) {
        anyhow::bail!("--until {until}: give a time > 0 (l0/v_h)");
    }
    if points == 0 || points > 1_000_000 {
        anyhow::bail!("--points {points}: give 1 to 10^6 times to print");
    }
    let times: Vec<f64> = (0..=points).map(|i| until * i as f64 / points as f64).collect();
    let path = granwgpu::shear::grad_approach(*alpha, dimension, rate, t0, &times).map_err(anyhow::Error::msg)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&path)?);
        return Ok(());
    }
    let g = granwgpu::shear::ShearTheory::grad(*alpha, dimension);
    println!(
        "linear Grad's approach to steady shear (docs/method.md §13): alpha = {alpha}, a = {rate}, T0 = {t0}; steady T = {:.6}, a* = {:.5}",
        g.steady_temperature(rate),
        g.reduced_rate
    );
    println!("{:>9} {:>11} {:>9} {:>9} {:>9} {:>9}", "time", "T", "a*", "P*_xx", "P*_yy", "P*_xy");
    for p in path {
        println!(
            "{:>9.3} {:>11.6} {:>9.5} {:>9.5} {:>9.5} {:>9.5}",
            p.time, p.temperature, p.reduced_rate, p.pressure_xx, p.pressure_yy, p.pressure_xy
        );
    }
    Ok(())
}

/// The CLI's progress bar: drawn on standard error from the library's
/// [`Watch`] calls (the library draws nothing).
struct Bar {
    bar: std::sync::Mutex<Option<indicatif::ProgressBar>>,
}

impl Bar {
    fn shared() -> Arc<dyn Watch> {
        Arc::new(Bar { bar: std::sync::Mutex::new(None) })
    }
}

impl Watch for Bar {
    fn sampled(&self, p: &Progress) {
        let Ok(mut bar) = self.bar.lock() else { return };
        let b = bar.get_or_insert_with(|| {
            let b = indicatif::ProgressBar::new(p.total);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{msg:12} [{elapsed_precise}] {wide_bar} {pos}/{len} steps (eta {eta})",
            ) {
                b.set_style(style);
            }
            b
        });
        b.set_length(p.total);
        b.set_position(p.step);
        b.set_message(match p.phase {
            Phase::Equilibrate => "equilibrate",
            Phase::Sample => "sample",
        });
    }
    fn finished(&self) {
        if let Ok(mut bar) = self.bar.lock()
            && let Some(b) = bar.take()
        {
            b.finish_and_clear();
        }
    }
}

fn run(start: Start, engine: EngineArgs, quiet: bool, stop_at_step: Option<u64>) -> anyhow::Result<()> {
    let EngineArgs { backend, adapter } = engine;
    // The folder stays locked while `run` lives.
    let mut run = FolderRun::start(start, backend, adapter.as_deref())?;
    let sim = run.simulation();
    if let Some(step) = run.resumed_from() {
        eprintln!("resuming {} from step {step} of {}", sim.setup().name, sim.setup().total_steps());
    }
    for n in sim.notes() {
        eprintln!("{n}");
    }
    for w in &sim.setup().warnings {
        eprintln!("warning: {w}");
    }
    eprintln!("{}", run.describe(backend));
    let out = run.out().to_path_buf();
    let watch = (!quiet).then(Bar::shared);
    let ending = run.execute(watch, Some(interrupt_flag()?), stop_at_step)?;
    let sim = run.simulation();
    match ending {
        Ending::Shard(..) => println!("wrote shard {}", granwgpu::shard::path(&out).display()),
        Ending::Interrupted(o) if sim.setup().execution.shard.is_some() => {
            println!(
                "shard interrupted at step {}; continue with: granwgpu run --resume {}",
                o.steps_done,
                out.display()
            );
            std::process::exit(130);
        }
        Ending::Report(o) | Ending::Interrupted(o) => {
            print!("{}", report::human(sim.setup(), &o));
            println!("wrote {}", out.join("summary.json").display());
            if o.interrupted {
                println!("continue with: granwgpu run --resume {}", out.display());
                std::process::exit(130);
            }
        }
    }
    Ok(())
}

fn sweep(step: SweepStep) -> anyhow::Result<()> {
    match step {
        SweepStep::Task { out, alpha, size, shard, engine, threads } => {
            let spec = granwgpu::reproduce::load_spec(&out)?;
            let opts = granwgpu::reproduce::Options {
                backend: engine.backend,
                adapter: engine.adapter,
                out: out.clone(),
                watch: None,
                interrupt: Some(interrupt_flag()?),
                shards: shard.count,
                threads,
            };
            if !granwgpu::reproduce::sweep_task(&spec, alpha, size, shard, &opts)? {
                eprintln!("interrupted: the shard's checkpoint is kept; resubmitting resumes it");
                std::process::exit(130);
            }
            Ok(())
        }
        SweepStep::Merge { out, alpha, shards } => {
            let spec = granwgpu::reproduce::load_spec(&out)?;
            let a = granwgpu::reproduce::sweep_merge(&spec, alpha, &out, shards)?;
            println!("alpha {alpha}: merged {} sizes", a.sizes.len());
            Ok(())
        }
        SweepStep::Table { out, fit_from, fit_shape } => {
            let mut spec = granwgpu::reproduce::load_spec(&out)?;
            if let Some(f) = fit_from {
                spec.fit_from = granwgpu::reproduce::check_fit_from(f)?;
            }
            if let Some(s) = fit_shape {
                spec.fit_shape = s;
            }
            if fit_from.is_some() || fit_shape.is_some() {
                granwgpu::reproduce::save_spec(&spec, &out)?;
            }
            let results = granwgpu::reproduce::sweep_table(&spec, &out)?;
            print!("{}", granwgpu::reproduce::table_markdown(&results));
            println!("wrote {}", out.join("table1.md").display());
            Ok(())
        }
        SweepStep::Combine { dirs, out, fit_from, fit_shape } => {
            let choice = match fit_from {
                Some(f) => Some(granwgpu::reproduce::FitChoice {
                    fit_from: granwgpu::reproduce::check_fit_from(f)?,
                    shape: fit_shape.unwrap_or_default(),
                }),
                None => None,
            };
            let results = granwgpu::reproduce::sweep_combine(&dirs, &out, choice)?;
            print!("{}", granwgpu::reproduce::table_markdown(&results));
            println!("wrote {}", out.join("table1.md").display());
            Ok(())
        }
        SweepStep::FitCoverage { out, alpha, sweeps, replicates, truth_shape } => {
            let spec = granwgpu::reproduce::load_spec(&out)?;
            if sweeps < 20 || replicates < 20 {
                anyhow::bail!("--sweeps {sweeps} --replicates {replicates}: use at least 20 of each for a coverage");
            }
            let alphas = if alpha.is_empty() { spec.alphas.clone() } else { alpha };
            for a in alphas {
                if !spec.alphas.contains(&a) {
                    anyhow::bail!("--alpha {a}: the sweep in {} has alpha {:?}", out.display(), spec.alphas);
                }
                let truth = truth_shape.unwrap_or(spec.fit_shape);
                let c = granwgpu::reproduce::sweep_fit_coverage(&spec, a, &out, sweeps, replicates, truth)?;
                println!(
                    "alpha {a}: {sweeps} synthetic sweeps of the {} form, {replicates} bootstrap redraws each, \
                     fitted with the {} form from {} L_c(theory)",
                    truth.name(),
                    spec.fit_shape.name(),
                    spec.fit_from
                );
                println!(
                    "| quantity | truth | mean | bias/spread | spread | rms error | rms pull | within 1σ | within 2σ |"
                );
                println!("|---|---|---|---|---|---|---|---|---|");
                for q in &c.quantities {
                    println!(
                        "| {} | {:.4} | {:.4} | {:+.2} | {:.4} | {:.4} | {:.2} | {:.2} | {:.2} |",
                        q.name,
                        q.truth,
                        q.mean_estimate,
                        q.bias_over_spread,
                        q.spread,
                        q.rms_error,
                        q.rms_pull,
                        q.within_one,
                        q.within_two
                    );
                }
                println!("errors {}", if c.covers() { "cover" } else { "DO NOT cover" });
            }
            Ok(())
        }
    }
}

fn interrupt_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    ctrlc::set_handler(move || {
        if f.swap(true, Ordering::SeqCst) {
            eprintln!("second Ctrl-C: exiting without writing results");
            std::process::exit(130);
        }
        eprintln!("Ctrl-C: stopping after the current chunk and writing what was finished");
    })
    .context("cannot install the Ctrl-C handler")?;
    Ok(flag)
}

/// How `reproduce` runs its sweep.
struct Reproduce {
    engine: EngineArgs,
    out: PathBuf,
    quiet: bool,
    estimate_only: bool,
    shards: u32,
    threads: usize,
    slurm: SlurmArgs,
}

fn reproduce(spec: SweepSpec, how: Reproduce) -> anyhow::Result<()> {
    let Reproduce { engine, out, quiet, estimate_only, shards, threads, slurm } = how;
    let EngineArgs { backend, adapter } = engine;
    spec.check(shards)?;
    let opts = granwgpu::reproduce::Options {
        backend,
        adapter,
        out: out.clone(),
        watch: (!quiet).then(Bar::shared),
        interrupt: Some(interrupt_flag()?),
        shards,
        threads,
    };
    let (ps, coll, rate) = match granwgpu::reproduce::estimate(&spec, &opts) {
        Ok(e) => e,
        // A login node may have no GPU: the time limit can still be given.
        Err(e) if slurm.submit.is_some() && slurm.time_limit.is_some() => {
            eprintln!("cannot measure the throughput here ({e:#}); using --time-limit");
            (f64::NAN, f64::NAN, f64::NAN)
        }
        Err(e) if slurm.submit.is_some() => {
            return Err(e.context(
                "cannot measure the throughput here for the tasks' time limit: give --time-limit (e.g. 0-04:00:00)",
            ));
        }
        Err(e) => return Err(e),
    };
    if rate.is_finite() {
        let minutes = ps / rate / 60.0;
        let hours = if minutes > 120.0 { format!(" ({:.0} h)", minutes / 60.0) } else { String::new() };
        eprintln!(
            "estimated cost: {ps:.2e} particle-steps ({coll:.2e} collisions), about {minutes:.1} min{hours} at the measured {rate:.2e} particle-steps/s on {backend}"
        );
    }
    if ps.is_finite() {
        // A bound, not a rate: no device has run the engine yet (docs/performance.md).
        let bytes = granwgpu::reproduce::gpu_bytes_per_particle_step(&spec)?;
        eprintln!(
            "on one GPU (a prediction, not a measurement): the traffic model's {bytes:.0} bytes per particle-step at the 3.0 TB/s an H100 copies device to device give at least {:.1} h (the memory roofline; what fraction of it the engine reaches is for a device to measure)",
            ps * bytes / 3.0e12 / 3600.0
        );
    }
    if rate.is_finite() && ps > 0.0 {
        // A Slurm array: one (size, shard) task per node, the sweep as long
        // as its longest task or its share of the total, whichever is more.
        let (sizes, largest) = granwgpu::reproduce::pending_sizes(&spec, &out)?;
        let s = if shards > 1 { shards } else { 64.min(spec.trajectories) };
        let tasks = sizes * s as usize;
        let hours = |x: f64| x / rate / 3600.0;
        eprintln!(
            "on a Slurm array (--shards {s}): {sizes} sizes × {s} shards = {tasks} tasks, the longest {:.1} h on a machine like this one; on {tasks} such nodes about {:.1} h, on 16 about {:.1} h",
            hours(largest / s as f64),
            hours(largest / s as f64),
            hours((ps / 16.0).max(largest / s as f64))
        );
    }
    if estimate_only {
        return Ok(());
    }
    if let Some(submit) = slurm.submit {
        granwgpu::reproduce::save_spec(&spec, &out)?;
        let so = SlurmOptions {
            submit,
            partition: slurm.partition,
            account: slurm.account,
            cpus_per_task: slurm.cpus_per_task,
            time_limit: slurm.time_limit,
            time_margin: slurm.time_margin,
            extra: slurm.sbatch_arg,
        };
        let plan = granwgpu::reproduce::slurm::submit(&spec, &opts, &so, rate)?;
        for (alpha, n) in &plan.tasks {
            println!("alpha {alpha}: {n} (size, shard) tasks to run");
        }
        for j in &plan.jobs {
            println!("submitted {j}");
        }
        match submit {
            Submit::Slurm => println!("submitted; Table 1 will be in {}", out.join("table1.md").display()),
            Submit::Print => {
                println!("wrote the batch scripts; submit them with: bash {}", plan.dir.join("submit.sh").display())
            }
        }
        return Ok(());
    }
    let t = std::time::Instant::now();
    let results = granwgpu::reproduce::reproduce(&spec, &opts)?;
    print!("{}", granwgpu::reproduce::table_markdown(&results));
    println!("wall time {:.1} s; wrote {}", t.elapsed().as_secs_f64(), out.join("table1.md").display());
    // An interrupted sweep exits as an interrupted run does.
    if opts.interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst)) {
        std::process::exit(130);
    }
    Ok(())
}
