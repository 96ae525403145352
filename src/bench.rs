//! `granwgpu bench`: throughput of the standard workloads on a backend.
//!
//! Each workload is built, warmed up, then timed over several repetitions of
//! a fixed number of steps (each ending with a sample, which also
//! synchronises the GPU); the report gives the median particle-steps per
//! second, collisions per second, the time per stage and, on a GPU, the
//! effective memory bandwidth of a simple traffic model against the card's
//! peak where it is known, and the share of the wall time the stages keep the
//! device busy (the stage times come from the timestamped first submission of
//! each `advance`, scaled to its steps, so the share is an estimate).

use crate::dimension::Dimension;
use crate::domain::Domain;
use crate::engine::Engine;
use crate::plan::{Plan, Stage};
use crate::scene::{
    Duration, Dynamics, Geometry, GeometryKind, InitialDistribution, Observe, Representation, Roughness, Run, Scene,
    Setup, System, Thermostat, ThermostatKind,
};
use crate::simulation::{Backend, make_engine};
use crate::theory;
use serde::Serialize;
use std::time::Instant;

crate::named_enum! {
    /// The benchmark workloads.
    pub enum Workload {
        /// Homogeneous steady state, α = 0.9, one cell of 10⁵ particles.
        Homogeneous => "homogeneous",
        /// The paper's scene (α = 0.9, L_x = 0.9 L_c, Δx = 0.04, N̄_c = 100), one trajectory.
        Paper1 => "paper1",
        /// The same with 1000 trajectories.
        Paper1000 => "paper1000",
        /// Elastic column for the SPARTA comparison: 140 layers of 100, Δs = 0.1 mean free times.
        Column => "column",
        /// The column's twin for hard disks (d = 2): 140 layers of 100, each 0.44 mean free
        /// paths wide as the column's are, Δs = 0.1 mean free times of elastic disks.
        DisksColumn => "disks-column",
        /// The homogeneous workload with rough spheres (β = 0, κ = 2/5): spins, the rough collide rule.
        Rough => "rough",
        /// The homogeneous workload in real time, driven by the white-noise thermostat (T = 1/2).
        WhiteNoise => "white-noise",
        /// The same with the kicks every 5 steps (`kick_every = 5`, their splitting error unresolved:
        /// docs/effects.md).
        WhiteNoiseK5 => "white-noise-k5",
        /// Elastic periodic box for the SPARTA comparison: 20 × 20 × 25 cubic cells of side λ/2, 100
        /// per cell (10⁶ particles), Δs = 0.1 mean free times (SPARTA's `run.sh box3d`).
        Box3d => "box3d",
        /// The box's twin for hard disks: a planar box of 100 × 100 square cells of side λ/2
        /// (the disks' λ), 100 per cell (10⁶ disks), Δs = 0.1 mean free times of elastic disks.
        DisksBox => "disks-box",
        /// The homogeneous workload as a binary mixture: 5 × 10⁴ particles of mass 4 and
        /// 5 × 10⁴ of mass 1 (equal diameters, α = 0.9) in one cell.
        Mixture => "mixture",
        /// The column as a binary mixture: half of mass 4, half of mass 1 (equal diameters,
        /// elastic), each species streaming at its own speed.
        MixtureColumn => "mixture-column",
        /// The homogeneous workload sheared in real time (uniform shear flow at linear Grad's
        /// steady a*, α = 0.9): the shear's flight and the stress sums (docs/method.md §13).
        Shear => "shear",
        /// The box3d box (10⁶ particles in 20 × 20 × 25 cells of λ/2, the same Δs) inelastic
        /// (α = 0.9) and sheared at linear Grad's steady a* through its Lees–Edwards
        /// boundaries: the sheared flight and the stress sums against box3d's step.
        ShearBox => "shear-box",
    }
}

impl Workload {
    /// Disks or spheres.
    pub fn dimension(self) -> Dimension {
        if matches!(self, Workload::DisksColumn | Workload::DisksBox) { Dimension::Two } else { Dimension::Three }
    }

    /// The scene of the workload (with `trajectories` overriding its own count).
    pub fn scene(self, threads: usize, trajectories: Option<u32>) -> Scene {
        self.scene_sized(threads, trajectories, None)
    }

    /// The same, with `size` overriding N (homogeneous) or N̄_c (layers).
    pub fn scene_sized(self, threads: usize, trajectories: Option<u32>, size: Option<u64>) -> Scene {
        let disks_scale = if self.dimension() == Dimension::Two { std::f64::consts::FRAC_PI_2 } else { 1.0 };
        let (alpha, geometry, dt, traj) = match self {
            Workload::Homogeneous
            | Workload::Rough
            | Workload::WhiteNoise
            | Workload::WhiteNoiseK5
            | Workload::Mixture
            | Workload::Shear => (
                0.9,
                Geometry {
                    kind: GeometryKind::Homogeneous,
                    particles: Some(100_000),
                    layer_width: None,
                    length: None,
                    length_over_lc: None,
                    particles_per_cell: None,
                    cells: None,
                    lengths: None,
                    lengths_over_lc: None,
                },
                0.01,
                1,
            ),
            Workload::Paper1 | Workload::Paper1000 => (
                0.9,
                Geometry {
                    kind: GeometryKind::Layers,
                    particles: None,
                    layer_width: Some(0.04),
                    length: None,
                    length_over_lc: Some(0.9),
                    particles_per_cell: Some(100),
                    cells: None,
                    lengths: None,
                    lengths_over_lc: None,
                },
                0.01,
                if self == Workload::Paper1 { 1 } else { 1000 },
            ),
            Workload::Column | Workload::DisksColumn | Workload::MixtureColumn => (
                1.0,
                Geometry {
                    kind: GeometryKind::Layers,
                    particles: None,
                    // The same layers in mean free paths: λ = 1/(√2 π) ℓ0 for
                    // spheres, 1/(2√2) ℓ0 for disks, π/2 times longer.
                    layer_width: Some(0.1 * disks_scale),
                    length: Some(14.0 * disks_scale),
                    length_over_lc: None,
                    particles_per_cell: Some(100),
                    cells: None,
                    lengths: None,
                    lengths_over_lc: None,
                },
                // 0.1 mean free times of an elastic gas at T_h: 0.1/(2√(2π))
                // (spheres), 0.1/√(2π) (disks).
                0.1 / theory::Hcs::new(1.0, self.dimension()).collision_frequency(),
                1,
            ),
            Workload::Box3d | Workload::DisksBox | Workload::ShearBox => {
                let hcs = theory::Hcs::new(1.0, self.dimension());
                let cells = if self == Workload::DisksBox { vec![100, 100] } else { vec![20, 20, 25] };
                let side = 0.5 * hcs.dimension.mean_free_path();
                (
                    if self == Workload::ShearBox { 0.9 } else { 1.0 },
                    Geometry {
                        kind: GeometryKind::Box,
                        particles: None,
                        layer_width: None,
                        length: None,
                        length_over_lc: None,
                        particles_per_cell: Some(100),
                        lengths: Some(cells.iter().map(|&n| n as f64 * side).collect()),
                        cells: Some(cells),
                        lengths_over_lc: None,
                    },
                    0.1 / hcs.collision_frequency(),
                    1,
                )
            }
        };
        let mut geometry = geometry;
        if let Some(n) = size {
            match geometry.kind {
                GeometryKind::Homogeneous => geometry.particles = Some(n),
                GeometryKind::Layers | GeometryKind::Box => geometry.particles_per_cell = Some(n),
            }
        }
        let roughness = (self == Workload::Rough).then_some(Roughness {
            beta: 0.0,
            inertia: 0.4,
            initial_rotational_temperature: None,
        });
        let n = geometry.particles.unwrap_or(1) as f64;
        let dynamics = match self {
            Workload::WhiteNoise | Workload::WhiteNoiseK5 => Dynamics {
                time_step: dt,
                representation: Representation::Cooling,
                thermostat: Some(Thermostat {
                    kind: ThermostatKind::WhiteNoise,
                    strength: theory::white_noise_strength(alpha, 0.5, n),
                    kick_every: if self == Workload::WhiteNoiseK5 { 5 } else { 1 },
                }),
                ..Dynamics::default()
            },
            Workload::Shear | Workload::ShearBox => Dynamics {
                time_step: dt,
                representation: Representation::Cooling,
                shear: Some(crate::scene::ShearScene {
                    rate: None,
                    reduced_rate: Some(crate::shear::ShearTheory::grad(alpha, Dimension::Three).reduced_rate),
                }),
                ..Dynamics::default()
            },
            _ => Dynamics { time_step: dt, ..Dynamics::default() },
        };
        Scene {
            version: Some(crate::scene::FORMAT_VERSION),
            name: Some(self.name().into()),
            description: None,
            system: System {
                dimension: self.dimension(),
                alpha: Some(alpha),
                restitution: None,
                initial_temperature: 0.5,
                initial_distribution: InitialDistribution::Maxwellian,
                roughness,
            },
            geometry,
            dynamics,
            run: Run {
                trajectories: trajectories.unwrap_or(traj),
                threads,
                checkpoint_seconds: 0.0,
                equilibrate: Duration { steps: Some(0), ..Duration::default() },
                sample: Duration { steps: Some(1), ..Duration::default() },
                ..Run::default()
            },
            observe: Observe { moments: false, ..Observe::default() },
            gpu: Default::default(),
            species: if matches!(self, Workload::Mixture | Workload::MixtureColumn) {
                let half = |name: &str, mass: f64| crate::scene::SpeciesSpec {
                    name: name.into(),
                    mass,
                    diameter: 1.0,
                    fraction: Some(0.5),
                    particles: None,
                };
                vec![half("heavy", 4.0), half("light", 1.0)]
            } else {
                Vec::new()
            },
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct StageShare {
    pub stage: &'static str,
    /// Seconds per step (CPU: summed over threads; GPU: timestamp queries).
    pub seconds_per_step: f64,
    pub fraction: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    pub workload: &'static str,
    pub backend: String,
    pub threads: usize,
    pub particles: u32,
    pub trajectories: u32,
    pub steps_per_repeat: u64,
    /// Steps between the samples of a repetition.
    pub sample_every: u64,
    pub repeats: usize,
    /// Median over repeats.
    pub particle_steps_per_second: f64,
    pub collisions_per_second: f64,
    /// All repeats, for the spread.
    pub particle_steps_per_second_all: Vec<f64>,
    pub stages: Vec<StageShare>,
    /// GPU: bytes per particle-step in the traffic model times the rate.
    pub effective_bandwidth: Option<f64>,
    pub peak_bandwidth: Option<f64>,
    /// GPU: the stages' timestamped time over the wall time of the timed
    /// repeats; the rest is the host's share (encoding, submission, the
    /// sample's readback) and the gaps between passes.
    pub device_busy_fraction: Option<f64>,
    /// The engine's state and working buffers per particle (all trajectories).
    pub bytes_per_particle: f64,
    /// CPU: the traffic model's bytes and the bandwidths they imply.
    pub cpu_traffic: Option<CpuTraffic>,
}

/// The CPU engine's traffic ([`crate::cpu::traffic`]) at the measured rate.
#[derive(Clone, Debug, Serialize)]
pub struct CpuTraffic {
    /// Modelled bytes per particle-step, by stage.
    pub bytes: Vec<(&'static str, f64)>,
    /// Each stage's bytes over its share of the step's time (bytes/s).
    pub bandwidth: Vec<(&'static str, f64)>,
    /// The step's bytes times the rate (bytes/s).
    pub effective_bandwidth: f64,
    /// The bytes stepped at once: a trajectory per busy thread, or the
    /// one whose stages are spread over the threads (without a bin stage,
    /// less the scratch copy it would permute into).
    pub working_set: u64,
    pub last_level_cache: Option<u64>,
    /// With `roofline`: a stream-like pass's bandwidth on the same threads
    /// ([`crate::cpu::traffic::probe_bandwidth`]), measured after the repeats.
    pub probe_bandwidth: Option<f64>,
}

/// Modelled device-memory traffic per particle-step of a layered step:
/// stream reads and writes a vec4 (32 B), bin reads it twice and writes it
/// once with a layer index each way (56 B; 48 without the stored index,
/// `stored_index` false: the old layer then comes from the cached offsets),
/// collide reads and writes the
/// layer's velocities (32 B); recentre (32 B) every `recentre_every` steps.
/// Rough spheres add their spin vec4 to a growing stream (32 B) and to bin
/// (32 B); collide touches only the spins of the pairs that collide (a few
/// per cent of the particles per step), not counted. The thermostat's kicks
/// are arithmetic on the stream's own read and write.
/// With the stream fused into bin (`gpu::fuses_stream`), the stream pass
/// is left only on the steps that kick (one in `kick_every` with a
/// thermostat, none without): bin reads what it read anyway.
/// A fraction `in_collide` of the steps whose stream and bin count ran in
/// the previous step's collide (`GRANWGPU_STREAM_IN_COLLIDE`, smooth slabs
/// only) have neither a stream pass nor the count's read (16 B, and the
/// stored index's 4): that collide writes back the flown particles it
/// wrote anyway, and its counts are a few words per cell.
/// A box adds its (y, z) `vec2`: read and written by stream (16 B), read
/// twice and written once by bin (24 B); with more cells than the bin
/// kernel's workgroup memory holds, bin's cursors are in global memory: an
/// atomic add per particle in the count and a load and store in the
/// scatter (16 B).
pub fn bytes_per_particle_step(
    plan: &Plan,
    domain: &Domain,
    fused_stream: bool,
    stored_index: bool,
    in_collide: f64,
) -> f64 {
    let mut b = 0.0;
    if plan.runs(Stage::Bin) {
        let stream_pass = if fused_stream { 0.0 } else { 32.0 };
        let count = if stored_index { 20.0 } else { 16.0 };
        b -= in_collide * (stream_pass + count);
    }
    let spins = plan.sample.spins;
    let in_box = domain.grid().is_some();
    if plan.runs(Stage::Stream) {
        let kicks = plan.stream.is_some_and(|m| m.kicks);
        let passes = match (fused_stream && plan.runs(Stage::Bin), kicks) {
            (false, _) => 1.0,
            (true, true) => 1.0 / plan.kick_every as f64,
            (true, false) => 0.0,
        };
        b += 32.0 * passes;
        if spins && plan.stream.is_some_and(|m| m.grows) {
            b += 32.0;
        }
        if in_box && plan.stream.is_some_and(|m| m.moves) {
            b += 16.0;
        }
    }
    if plan.runs(Stage::Bin) {
        b += if spins { 88.0 } else { 56.0 };
        if !stored_index {
            b -= 8.0;
        }
        if in_box {
            b += 24.0;
        }
        if domain.cells() > crate::gpu::MAX_CELLS {
            b += 16.0;
        }
    }
    b += 32.0;
    if plan.recentre_every > 0 {
        b += 32.0 / plan.recentre_every as f64;
    }
    b
}

/// Peak memory bandwidth of a few well-known cards (bytes/s), by name.
pub fn known_peak_bandwidth(name: &str) -> Option<f64> {
    let n = name.to_lowercase();
    [("h200", 4.8e12), ("h100", 3.35e12), ("a100", 2.0e12), ("l40", 0.864e12), ("rtx 4090", 1.008e12)]
        .iter()
        .find(|(k, _)| n.contains(k))
        .map(|(_, v)| *v)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// How to run a workload.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub backend: Backend,
    pub adapter: Option<String>,
    /// CPU worker threads (0 = all cores).
    pub threads: usize,
    /// Override the workload's trajectories.
    pub trajectories: Option<u32>,
    /// Override N (homogeneous) or N̄_c (layers).
    pub size: Option<u64>,
    /// Steps per repetition (default: about 3·10⁷ particle-steps).
    pub steps: Option<u64>,
    pub repeats: usize,
    /// Sample every this many steps within a repetition, as a run does
    /// (`observe.every`); None: once, at its end.
    pub sample_every: Option<u64>,
    /// GPU kernel variants for the workload's scene (its `[gpu]` table:
    /// `scene::GPU_VARIANTS`), as (key, value).
    pub gpu: Vec<(String, String)>,
    /// CPU: also measure the machine's stream bandwidth, the roofline.
    pub roofline: bool,
    /// Override the cells (layers: their number; a box: per axis), each
    /// of the workload's size: N scales at the same N̄_c.
    pub cells: Option<Vec<u32>>,
}

/// The workload's scene with these cells of its own size ([`BenchOptions::cells`]).
fn with_cells(scene: &mut Scene, cells: &[u32]) -> anyhow::Result<()> {
    let g = &mut scene.geometry;
    if cells.contains(&0) {
        anyhow::bail!("--cells {cells:?}: every axis needs at least one cell");
    }
    match g.kind {
        GeometryKind::Homogeneous => {
            anyhow::bail!("--cells: this workload is one homogeneous cell; give its N with --size")
        }
        GeometryKind::Layers => {
            let (&[layers], Some(width)) = (cells, g.layer_width) else {
                anyhow::bail!("--cells {cells:?}: a layered workload takes one number, its layers")
            };
            (g.length, g.length_over_lc) = (Some(layers as f64 * width), None);
        }
        GeometryKind::Box => {
            let (Some(old), Some(lengths)) = (&g.cells, &g.lengths) else {
                unreachable!("the box workloads give both")
            };
            if old.len() != cells.len() {
                anyhow::bail!("--cells {cells:?}: this box has {} axes: give {} numbers", old.len(), old.len());
            }
            let sides: Vec<f64> = lengths.iter().zip(old).map(|(l, &n)| l / n as f64).collect();
            g.lengths = Some(cells.iter().zip(&sides).map(|(&n, s)| n as f64 * s).collect());
            g.cells = Some(cells.to_vec());
        }
    }
    Ok(())
}

/// Times one workload.
pub fn run(w: Workload, o: &BenchOptions) -> anyhow::Result<BenchResult> {
    let (steps, repeats) = (o.steps, o.repeats);
    let mut scene = w.scene_sized(o.threads, o.trajectories, o.size);
    if let Some(cells) = &o.cells {
        with_cells(&mut scene, cells)?;
    }
    scene.gpu = o.gpu.iter().map(|(k, v)| (k.clone(), crate::scene::GpuValue(v.clone()))).collect();
    let setup: Setup = scene.resolve()?;
    let plan = Plan::new(&setup);
    let (mut engine, threads, notes) = make_engine(&setup, &plan, o.backend, o.adapter.as_deref())?;
    for n in notes {
        eprintln!("{n}");
    }
    let ps_per_step = setup.physics.particles as f64 * setup.execution.trajectories as f64;
    // About 0.3 s of work per repeat at 10⁸ particle-steps/s, at least 10 steps.
    let k = steps.unwrap_or(((3e7 / ps_per_step) as u64).clamp(10, 2000));
    engine.advance(k.div_ceil(2).max(5))?; // warm-up
    engine.sample()?;
    let in_collide = |e: &dyn Engine| e.traffic_paths().map_or(0, |t| t.streamed_in_collide);
    let (t0, in_collide0) = (engine.stage_times(), in_collide(engine.as_ref()));
    let mut rates = Vec::new();
    let mut coll_rates = Vec::new();
    let mut wall = 0.0;
    let every = o.sample_every.unwrap_or(k).clamp(1, k);
    for _ in 0..repeats {
        let t = Instant::now();
        // Each sample but the last with the next interval begun, as a run takes them.
        let collisions = |s: Vec<crate::engine::TrajSample>| s.iter().map(|x| x.counters.collisions).sum::<u64>();
        let (mut done, mut coll) = (every, 0u64);
        engine.advance(every)?;
        while done < k {
            let n = every.min(k - done);
            coll += collisions(engine.sample_then_advance(n)?);
            done += n;
        }
        coll += collisions(engine.sample()?);
        let dt = t.elapsed().as_secs_f64();
        wall += dt;
        rates.push(ps_per_step * k as f64 / dt);
        coll_rates.push(coll as f64 / dt);
    }
    let times = engine.stage_times().since(&t0);
    let total_steps = (k * repeats as u64) as f64;
    let busy = times.total_seconds();
    let stages = times
        .shares(&plan.stages)
        .into_iter()
        .map(|(s, sec, fraction)| StageShare { stage: s.name(), seconds_per_step: sec / total_steps, fraction })
        .collect();
    let name = engine.name();
    let rate = median(&rates);
    let is_gpu = name != "cpu";
    Ok(BenchResult {
        workload: w.name(),
        backend: name.clone(),
        threads,
        particles: setup.physics.particles,
        trajectories: setup.execution.trajectories,
        steps_per_repeat: k,
        sample_every: every,
        repeats,
        particle_steps_per_second: rate,
        collisions_per_second: median(&coll_rates),
        particle_steps_per_second_all: rates,
        stages,
        effective_bandwidth: engine.traffic_paths().map(|t| {
            let share = (t.streamed_in_collide - in_collide0) as f64 / total_steps;
            rate * bytes_per_particle_step(&plan, &setup.domain, t.fused_stream, t.stored_index, share)
        }),
        peak_bandwidth: if is_gpu { known_peak_bandwidth(&name) } else { None },
        device_busy_fraction: (is_gpu && busy > 0.0).then(|| busy / wall),
        bytes_per_particle: engine.memory_bytes() as f64 / ps_per_step,
        cpu_traffic: (!is_gpu).then(|| {
            let collisions = median(&coll_rates) / rate;
            let real = if setup.dynamics.precision == crate::scene::Precision::F32 { 4 } else { 8 };
            let model = crate::cpu::traffic::model(&setup, &plan, real, collisions);
            let shares = times.shares(&plan.stages);
            let bandwidth = model
                .stages
                .iter()
                .filter_map(|&(st, b)| {
                    let f = shares.iter().find(|(s, _, _)| *s == st)?.2;
                    (f > 0.0).then(|| (st.name(), b * rate / f))
                })
                .collect();
            let t = setup.execution.trajectories as u64;
            let at_once = if crate::cpu::CpuEngine::<f64>::within(&setup, threads) { 1 } else { t.min(threads as u64) };
            let probe = o.roofline.then(|| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.max(1)).build();
                pool.map_or(f64::NAN, |p| p.install(crate::cpu::traffic::probe_bandwidth))
            });
            CpuTraffic {
                bytes: model.stages.iter().map(|&(s, b)| (s.name(), b)).collect(),
                bandwidth,
                effective_bandwidth: model.total() * rate,
                // Without a bin the scratch copy (half the bytes) is never touched.
                working_set: engine.memory_bytes() / t.max(1) * at_once / if plan.runs(Stage::Bin) { 1 } else { 2 },
                last_level_cache: crate::cpu::traffic::last_level_cache(),
                probe_bandwidth: probe,
            }
        }),
    })
}

/// One line per result, then the per-stage split.
pub fn human(r: &BenchResult) -> String {
    let threads = if r.threads > 0 { format!(" ({} thread(s))", r.threads) } else { String::new() };
    let mut s = format!(
        "{:12} {}{}: N = {} x {} trajectories, {:.3e} particle-steps/s, {:.3e} collisions/s (median of {} x {} steps{})\n",
        r.workload,
        r.backend,
        threads,
        r.particles,
        r.trajectories,
        r.particle_steps_per_second,
        r.collisions_per_second,
        r.repeats,
        r.steps_per_repeat,
        if r.sample_every < r.steps_per_repeat {
            format!(", a sample every {}", r.sample_every)
        } else {
            String::new()
        }
    );
    for st in &r.stages {
        s.push_str(&format!("    {:9} {:10.3e} s/step {:5.1} %\n", st.stage, st.seconds_per_step, 100.0 * st.fraction));
    }
    s.push_str(&format!("    memory {:.1} bytes per particle (state and working buffers)\n", r.bytes_per_particle));
    if let Some(bw) = r.effective_bandwidth {
        let peak = r
            .peak_bandwidth
            .map_or("peak unknown".to_string(), |p| format!("{:.1} % of the {:.0} GB/s peak", 100.0 * bw / p, p / 1e9));
        s.push_str(&format!("    effective bandwidth {:.1} GB/s ({peak})\n", bw / 1e9));
    }
    if let Some(t) = &r.cpu_traffic {
        let list = |v: &[(&str, f64)], scale: f64, digits: usize| {
            v.iter().map(|(s, b)| format!("{s} {:.*}", digits, b * scale)).collect::<Vec<_>>().join(", ")
        };
        let total: f64 = t.bytes.iter().map(|(_, b)| b).sum();
        s.push_str(&format!(
            "    traffic model {total:.0} B per particle-step ({}): {:.1} GB/s; per stage {} GB/s\n",
            list(&t.bytes, 1.0, 0),
            t.effective_bandwidth / 1e9,
            list(&t.bandwidth, 1e-9, 1)
        ));
        let cache = t.last_level_cache.map_or(String::new(), |c| {
            let place = if t.working_set <= c { "fits in it: cache traffic" } else { "from memory" };
            format!(" against a {:.0} MiB last-level cache ({place})", c as f64 / (1u64 << 20) as f64)
        });
        s.push_str(&format!("    working set {:.1} MB{cache}\n", t.working_set as f64 / 1e6));
        if let Some(p) = t.probe_bandwidth {
            let of = t.bandwidth.iter().map(|(s, b)| format!("{s} {:.0} %", 100.0 * b / p)).collect::<Vec<_>>();
            let cached = t.last_level_cache.is_some_and(|c| t.working_set <= c);
            let note =
                if cached { " (from memory; this working set is cached, so a share can pass 100 %)" } else { "" };
            s.push_str(&format!("    stream-pass probe {:.1} GB/s{note}: {}\n", p / 1e9, of.join(", ")));
        }
    }
    if let Some(f) = r.device_busy_fraction {
        s.push_str(&format!(
            "    stages busy {:.0} % of the wall time (the rest: host encoding and submission, readbacks, gaps)\n",
            100.0 * f
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(backend: Backend) -> BenchOptions {
        BenchOptions {
            backend,
            adapter: None,
            threads: 1,
            trajectories: Some(2),
            size: Some(20),
            steps: Some(10),
            repeats: 3,
            sample_every: None,
            gpu: Vec::new(),
            roofline: false,
            cells: None,
        }
    }

    /// The report of a small layered run: the stages the plan runs, in its
    /// order, with shares that add up to one; rates from every repeat, the
    /// median among them; no GPU-only fields on the CPU.
    /// `--cells` scales N at the workload's cell size and N̄_c; a cell count
    /// that does not fit the workload is refused by name.
    #[test]
    fn bench_cells_scale_the_workloads_domain() {
        let o = |cells: &[u32]| BenchOptions { cells: Some(cells.to_vec()), ..small(Backend::Cpu) };
        let b = run(Workload::Box3d, &BenchOptions { size: Some(4), ..o(&[4, 5, 6]) }).unwrap();
        assert_eq!(b.particles, 4 * 4 * 5 * 6);
        let c = run(Workload::Column, &o(&[30])).unwrap();
        assert_eq!(c.particles, 30 * 20);
        for (w, cells, says) in [
            (Workload::Box3d, &[4, 5][..], "3 axes"),
            (Workload::Column, &[3, 3][..], "one number"),
            (Workload::Homogeneous, &[3][..], "--size"),
            (Workload::DisksBox, &[0, 3][..], "at least one cell"),
        ] {
            let e = run(w, &o(cells)).err().unwrap().to_string();
            assert!(e.contains(says), "{e}");
        }
    }

    #[test]
    fn bench_reports_the_plans_stages_and_the_median_rate() {
        let r = run(Workload::Paper1000, &small(Backend::Cpu)).unwrap();
        let names: Vec<_> = r.stages.iter().map(|s| s.stage).collect();
        assert_eq!(names, ["stream", "bin", "collide", "recentre", "sample"]);
        let total: f64 = r.stages.iter().map(|s| s.fraction).sum();
        assert!((total - 1.0).abs() < 1e-9, "fractions add to {total}");
        assert!(r.stages.iter().all(|s| s.seconds_per_step >= 0.0));
        assert_eq!((r.trajectories, r.repeats, r.steps_per_repeat), (2, 3, 10));
        assert_eq!(r.particle_steps_per_second_all.len(), 3);
        let mut all = r.particle_steps_per_second_all.clone();
        all.sort_by(|a, b| a.total_cmp(b));
        assert_eq!(r.particle_steps_per_second, all[1]);
        assert!(r.collisions_per_second > 0.0);
        assert!(r.effective_bandwidth.is_none() && r.device_busy_fraction.is_none());
        let t = r.cpu_traffic.as_ref().unwrap();
        assert!(t.probe_bandwidth.is_none() && t.working_set > 0);
        let names: Vec<_> = t.bytes.iter().map(|(s, _)| *s).collect();
        assert_eq!(names, ["stream", "bin", "collide", "recentre"]);
        let total: f64 = t.bytes.iter().map(|(_, b)| b).sum();
        assert!((t.effective_bandwidth / r.particle_steps_per_second - total).abs() < 1e-6 * total);
        // Layers in the steady representation: x moves, the velocities grow.
        assert_eq!(t.bytes[0].1, 72.0);

        // A homogeneous cell has no positions, so no bin.
        let h = run(Workload::Homogeneous, &BenchOptions { size: Some(500), ..small(Backend::Cpu) }).unwrap();
        assert!(h.stages.iter().all(|s| s.stage != "bin"), "{:?}", h.stages);
        assert_eq!(r.sample_every, 10);
        // The mixture workload is two species of half the particles each.
        let m = Workload::Mixture.scene_sized(1, Some(1), Some(500)).resolve().unwrap();
        let counts: Vec<u32> = m.physics.mixture.as_ref().unwrap().species.iter().map(|k| k.particles).collect();
        assert_eq!(counts, [250, 250]);
        assert!(
            run(Workload::Mixture, &BenchOptions { size: Some(500), ..small(Backend::Cpu) })
                .unwrap()
                .collisions_per_second
                > 0.0
        );

        // Sampled as a run samples: four samples per repetition of 10 steps
        // (3 + 3 + 3 + 1).
        let every = run(Workload::Paper1000, &BenchOptions { sample_every: Some(3), ..small(Backend::Cpu) }).unwrap();
        assert_eq!((every.sample_every, every.steps_per_repeat), (3, 10));
        assert!(every.collisions_per_second > 0.0 && every.particle_steps_per_second > 0.0);
    }

    #[test]
    fn traffic_model_counts_the_stages_that_run() {
        let setup = |w: Workload| w.scene_sized(1, Some(1), Some(20)).resolve().unwrap();
        let p = setup(Workload::Paper1);
        let layered = bytes_per_particle_step(&Plan::new(&p), &p.domain, false, true, 0.0);
        let every = Plan::new(&p).recentre_every as f64;
        assert_eq!(layered, 32.0 + 56.0 + 32.0 + 32.0 / every);
        // The stream fused into bin: its pass gone; the old layers from the offsets: no index.
        assert_eq!(bytes_per_particle_step(&Plan::new(&p), &p.domain, true, true, 0.0), layered - 32.0);
        assert_eq!(bytes_per_particle_step(&Plan::new(&p), &p.domain, true, false, 0.0), layered - 40.0);
        // Every step's stream and count in the previous collide: 64 B and recentre's share.
        let recentre = 32.0 / every;
        let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-12, "{a} against {b}");
        close(bytes_per_particle_step(&Plan::new(&p), &p.domain, true, false, 1.0), 64.0 + recentre);
        // With the stored index the scatter still writes it (4 B).
        close(bytes_per_particle_step(&Plan::new(&p), &p.domain, false, true, 1.0), 68.0 + recentre);
        // Nine steps in ten (a sample every 10 steps, the recentre on the last).
        close(bytes_per_particle_step(&Plan::new(&p), &p.domain, true, false, 0.9), 64.0 + 1.6 + recentre);
        let h = setup(Workload::Homogeneous);
        let hb = bytes_per_particle_step(&Plan::new(&h), &h.domain, false, true, 0.0);
        assert!(hb < layered - 50.0);
        // Rough spheres' spins are grown in the stream stage.
        let r = setup(Workload::Rough);
        assert_eq!(bytes_per_particle_step(&Plan::new(&r), &r.domain, false, true, 0.0), hb + 32.0);
        // A box moves and sorts (y, z) too; 10⁴ cells keep bin's cursors in global memory.
        let b = Workload::Box3d.scene_sized(1, None, None).resolve().unwrap();
        assert!(b.domain.cells() > crate::gpu::MAX_CELLS);
        let bp = Plan::new(&b);
        let recentre = if bp.recentre_every > 0 { 32.0 / bp.recentre_every as f64 } else { 0.0 };
        assert_eq!(
            bytes_per_particle_step(&bp, &b.domain, false, true, 0.0),
            (32.0 + 16.0) + (56.0 + 24.0 + 16.0) + 32.0 + recentre
        );
        assert_eq!(known_peak_bandwidth("NVIDIA H100 80GB HBM3"), Some(3.35e12));
        assert_eq!(known_peak_bandwidth("llvmpipe (LLVM 15.0.6, 256 bits)"), None);
    }
}
