//! The GPU engine: the DSMC step as WGSL compute kernels through wgpu, with
//! many independent trajectories in every dispatch.
//!
//! The CPU engine ([`crate::cpu`]) is the reference. Each kernel in
//! `shaders/` computes what its CPU twin computes and draws the same Philox
//! numbers, in f32; where the loop shape differs it says so in its header
//! (bin scatters in chunks, collide applies candidates from one invocation,
//! sample's moments assume a centre-of-mass velocity W ≈ 0).
//! Both engines run the same operations in the same order: those of
//! [`Plan::step_ops`] and [`Plan::sync_op`]. The GPU holds the particles of
//! all trajectories (trajectory-major, one `vec4<f32>` (x, w) per particle,
//! and a box's (y, z) as a `vec2<f32>` beside it), the cell offsets, g_max
//! and candidate remainders, and per-cell tallies (collisions, energy lost,
//! g_max raises); a mixture's species index per particle, its species
//! table and its per-cell pair-class and species-energy tallies beside
//! them (docs/gpu.md). The host computes the stream
//! factors e^{γτ} − 1 of every step, writes them once per submission, and reads
//! back only when a sample is due: per-cell f32 sums that it adds up in f64
//! ([`host`], pure functions of the read-back data).

mod adapter;
pub mod host;
pub mod params;
mod readback;
pub mod resources;
pub mod shaders;
pub mod tuning;

use crate::dimension::Dimension;
use crate::domain::Domain;
use crate::engine::{Engine, TrafficPaths, TrajSample};
use crate::plan::{Flight, Op, Plan, Stage, StageTimes, StepOps};
use crate::rng::Normals;
use crate::scene::Setup;
use crate::state::{Counters, TrajectoryState};
pub use adapter::{GpuBackend, NoAdapter, adapters, describe_adapters, pick_adapter};
use params::{
    BIN_COUNT, BIN_COUNTED, BinPart, NEXT_GROW, NEXT_MOVE, RunParams, STREAM_FUSED, STREAM_GROW, STREAM_KICK,
    STREAM_MOVE, STREAM_NEXT, STREAM_SHEAR, STREAM_WORKGROUP, StepParams,
};
pub use readback::GpuState;
use readback::Timestamps;
use resources::{Buffers, SLOT, STEPS_PER_SUBMIT, sample_reads};
pub use shaders::collide_workgroup_bytes;
use std::sync::{Arc, Mutex};
pub use tuning::{BinScatter, COLLIDE_CELLS, COLLIDE_LOCAL, GpuTuning, PhiloxMultiply};

/// Largest number of cells whose bin cursors fit the bin kernel's
/// workgroup memory; more cells keep them in global memory.
pub const MAX_CELLS: u32 = 2048;
/// Cells per trajectory the GPU engine refuses from: the bin kernel's
/// sorted variant keys a particle by (cell << 8 | index) in 32 bits.
pub const MAX_GRID_CELLS: u32 = (1 << 24) - 1;

pub struct GpuEngine {
    setup: Setup,
    plan: Plan,
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    pipelines: Vec<(Stage, wgpu::ComputePipeline)>,
    /// Bind groups per stage and per parity of the current particle buffer.
    groups: Vec<(Stage, [wgpu::BindGroup; 2])>,
    buf: Buffers,
    cur: usize,
    step: u64,
    pending_half: bool,
    /// The dispatches of the bin stage ([`resources::bin_parts`]).
    bin_parts: Vec<BinPart>,
    /// Per trajectory: energy at the last sample.
    energy: Vec<f64>,
    /// Per trajectory: rotational energy at the last sample (rough spheres).
    rot_energy: Vec<f64>,
    /// Stream times τ applied before each collide stage since the last sample (0 where none).
    interval_taus: Vec<f64>,
    times: StageTimes,
    timestamps: Option<Timestamps>,
    /// The staging buffer of a sample's read-back (its sums and tallies),
    /// made once, and what a sample copies into it ([`sample_reads`]).
    sample_staging: wgpu::Buffer,
    sample_reads: Vec<(resources::Res, u64)>,
    error: Arc<Mutex<Option<String>>>,
    tuning: GpuTuning,
    /// The passes whose timestamps the last advance left to read (at
    /// queries 0, 1, …), each with the scale from its submission to the
    /// whole advance: read with the next sample's wait.
    pending_stamps: Vec<(Stage, f64)>,
    /// The variant `fuse_stream`, where it applies: slabs of smooth spheres
    /// (a box's y and z and the spins are the stream kernel's alone).
    fuse_stream: bool,
    /// The variant `stream_in_collide`, where it applies ([`streams_in_collide`]).
    stream_in_collide: bool,
    /// The variant `reduce_sample`, where it applies ([`reduces_sample`]).
    reduce_sample: bool,
    /// Steps whose stream and bin count ran in the previous step's collide.
    streamed_in_collide: u64,
}

/// Whether the engine with these variants adds up each trajectory's sample
/// on the device ([`GpuTuning::reduce_sample`]): only where the plan needs
/// no per-cell sums (no profiles, modes or grid observables).
pub fn reduces_sample(tuning: &GpuTuning, plan: &Plan) -> bool {
    tuning.reduce_sample && !plan.sample.cell_sums && plan.sample.species == 0 && !plan.sample.stress
}

/// Whether the engine with these variants runs the stream inside bin
/// ([`GpuTuning::fuse_stream`]): only on slabs of smooth spheres (a box's
/// y and z and the spins are the stream kernel's alone), and there on the
/// steps without kicks.
pub fn fuses_stream(tuning: &GpuTuning, setup: &Setup) -> bool {
    tuning.fuse_stream && flight_outside_stream(setup)
}

/// Whether another kernel may apply a scene's flight (`flown` of
/// `shaders/shared/flight.wgsl`): on slabs of smooth spheres of one
/// component only, since a box's y and z, the spins and a mixture's
/// per-species drifts are the stream kernel's alone.
fn flight_outside_stream(setup: &Setup) -> bool {
    matches!(setup.domain, Domain::Slabs(_)) && setup.physics.roughness.is_none() && setup.physics.mixture.is_none()
}

/// Whether the engine with these variants may run a step's stream, and
/// its bin's count, in the previous step's collide
/// ([`GpuTuning::stream_in_collide`]): on slabs of smooth spheres, as the
/// fused stream; there on the steps that follow another step of the same
/// submission with no recentre between and stream without kicks.
pub fn streams_in_collide(tuning: &GpuTuning, setup: &Setup) -> bool {
    tuning.stream_in_collide && flight_outside_stream(setup)
}

/// Loop iterations a CPU Vulkan driver (lavapipe) allows one shader
/// invocation in all: it ends every loop after 65 535, silently.
pub const CPU_DRIVER_LOOP_LIMIT: f64 = 65_535.0;
/// The driver's loop iterations per collision candidate of the collide
/// kernel, measured on lavapipe (LLVM 15): one homogeneous cell of
/// 3 × 10⁵ particles (≈ 3.3 × 10⁴ candidates per step) lost collisions,
/// one of 2.5 × 10⁵ (≈ 2.8 × 10⁴) did not.
pub const CPU_DRIVER_ITERATIONS_PER_CANDIDATE: f64 = 2.0;

/// Refuses, on a CPU Vulkan driver, a scene whose collide kernel would
/// loop more often than [`CPU_DRIVER_LOOP_LIMIT`] in one invocation:
/// invocation 0 of a cell's workgroup applies every NTC candidate, about
/// N_c (N_c − 1) g_max π Δs / (2 N̄_c) per step for the fullest cell (its
/// occupancy + 5√ of it), at [`CPU_DRIVER_ITERATIONS_PER_CANDIDATE`] each,
/// with a margin of 1.25 for g_max raises. (The bin stage is split into
/// dispatches that stay far below the limit; recentre loops N/256 times
/// per invocation.)
fn check_cpu_driver_loops(setup: &Setup, trajs: &[TrajectoryState], name: &str) -> anyhow::Result<()> {
    let factor = setup.candidate_factor();
    let mut worst = (0.0f64, 0.0f64);
    for t in trajs.iter().take(1) {
        for (c, g) in t.gmax.iter().enumerate() {
            let n = (t.offsets[c + 1] - t.offsets[c]) as f64;
            let full = (n + 5.0 * n.sqrt()).min(setup.physics.particles as f64);
            let e = 1.25 * CPU_DRIVER_ITERATIONS_PER_CANDIDATE * full * (full - 1.0).max(0.0) * g * factor;
            if e > worst.0 {
                worst = (e, full);
            }
        }
    }
    let recentre = setup.physics.particles as f64 / 256.0;
    if worst.0 > CPU_DRIVER_LOOP_LIMIT || recentre > CPU_DRIVER_LOOP_LIMIT {
        anyhow::bail!(
            "{name} is a CPU Vulkan driver, which ends each shader invocation's loops after {CPU_DRIVER_LOOP_LIMIT} iterations in all; {}: use --backend cpu (or, on a real GPU, this scene as it is), a smaller dynamics.time_step, or more cells",
            if worst.0 > CPU_DRIVER_LOOP_LIMIT {
                format!(
                    "a cell of up to {:.0} particles would loop about {:.0} times per step over its collision candidates",
                    worst.1, worst.0
                )
            } else {
                format!(
                    "{} particles per trajectory are {recentre:.0} iterations of the recentre stage",
                    setup.physics.particles
                )
            }
        );
    }
    Ok(())
}

impl GpuEngine {
    /// Builds the engine on an adapter and uploads the initial state, which
    /// is the CPU engine's (same seed, same numbers), rounded to f32; the
    /// kernel variants are the scene's and the environment's ([`GpuTuning::from_setup`]).
    pub fn new(setup: &Setup, plan: &Plan, adapter: wgpu::Adapter) -> anyhow::Result<Self> {
        Self::with_tuning(setup, plan, adapter, GpuTuning::from_setup(setup)?)
    }

    /// The same with given kernel variants.
    pub fn with_tuning(setup: &Setup, plan: &Plan, adapter: wgpu::Adapter, tuning: GpuTuning) -> anyhow::Result<Self> {
        let mixed = setup.physics.mixture.is_some();
        // The lanes decide only a one-component gas's collisions.
        let tuning = GpuTuning { collide_lanes: tuning.collide_lanes && !mixed, ..tuning };
        let info = adapter.get_info();
        let lim = adapter.limits();
        let (n, m, t) =
            (setup.physics.particles as u64, setup.domain.cells() as u64, setup.execution.trajectories as u64);
        let name = &info.name;
        let max_wg = lim.max_compute_workgroups_per_dimension as u64;
        for (what, v) in [
            ("trajectories", t),
            ("cells", m),
            ("particles per trajectory / STREAM_WORKGROUP", n.div_ceil(STREAM_WORKGROUP as u64)),
        ] {
            if v > max_wg {
                anyhow::bail!(
                    "{what} = {v} exceeds the adapter's {max_wg} workgroups per dimension ({name}): {}",
                    if what == "cells" {
                        "use fewer, larger cells (geometry.cells), or --backend cpu"
                    } else {
                        "split the run into several with fewer trajectories, or use --backend cpu"
                    }
                );
            }
        }
        if m >= MAX_GRID_CELLS as u64 {
            anyhow::bail!(
                "{m} cells exceed the GPU bin kernel's limit of {MAX_GRID_CELLS}: use fewer, larger cells or --backend cpu"
            );
        }
        let storage_needed = resources::storage_bindings_needed();
        if lim.max_storage_buffers_per_shader_stage < storage_needed {
            anyhow::bail!(
                "{name} allows {} storage buffers per shader stage; the bin kernel binds {storage_needed}: use --backend cpu",
                lim.max_storage_buffers_per_shader_stage
            );
        }
        let limit = lim.max_storage_buffer_binding_size.min(lim.max_buffer_size);
        let (what, per_trajectory) = Buffers::largest_per_trajectory(setup);
        if per_trajectory * t > limit {
            anyhow::bail!(
                "the {what} of {t} trajectories ({n} particles in {m} cells each) need a {} MiB buffer; {name} allows {} MiB per storage binding: use at most {} trajectories per run",
                (per_trajectory * t) >> 20,
                limit >> 20,
                (limit / per_trajectory).max(1)
            );
        }
        let timestamps_ok = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let int64 = tuning.philox == PhiloxMultiply::Int64;
        if int64 && !adapter.features().contains(wgpu::Features::SHADER_INT64) {
            anyhow::bail!(
                "GRANWGPU_PHILOX=int64 needs the shader-int64 feature, which {name} lacks (`granwgpu devices` lists the features): unset GRANWGPU_PHILOX"
            );
        }
        let wg_bytes = shaders::collide_workgroup_bytes(
            tuning.collide_local,
            tuning.collide_cells,
            setup.physics.roughness.is_some(),
            mixed,
        );
        if wg_bytes > lim.max_compute_workgroup_storage_size {
            anyhow::bail!(
                "GRANWGPU_COLLIDE_CELLS={} with GRANWGPU_COLLIDE_LOCAL={} needs {wg_bytes} bytes of workgroup memory; {name} allows {}: use fewer cells or GRANWGPU_COLLIDE_LOCAL=128",
                tuning.collide_cells,
                tuning.collide_local,
                lim.max_compute_workgroup_storage_size
            );
        }
        let mut required_features = wgpu::Features::empty();
        if timestamps_ok {
            required_features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        if int64 {
            required_features |= wgpu::Features::SHADER_INT64;
        }
        let mut required_limits = wgpu::Limits::downlevel_defaults().using_resolution(lim.clone());
        required_limits.max_storage_buffer_binding_size = lim.max_storage_buffer_binding_size;
        required_limits.max_buffer_size = lim.max_buffer_size;
        required_limits.max_storage_buffers_per_shader_stage = lim.max_storage_buffers_per_shader_stage.min(16);
        required_limits.max_compute_workgroup_storage_size = lim.max_compute_workgroup_storage_size;
        required_limits.max_compute_invocations_per_workgroup = 256;
        required_limits.max_compute_workgroup_size_x = 256;
        required_limits.max_compute_workgroups_per_dimension = lim.max_compute_workgroups_per_dimension;
        required_limits.max_dynamic_uniform_buffers_per_pipeline_layout = 2;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("granwgpu"),
            required_features,
            required_limits,
            ..Default::default()
        }))
        .map_err(|e| anyhow::anyhow!("cannot open a device on {name}: {e}"))?;
        let error = Arc::new(Mutex::new(None::<String>));
        {
            let e = error.clone();
            device.on_uncaptured_error(Arc::new(move |err: wgpu::Error| {
                let mut slot = e.lock().unwrap();
                if slot.is_none() {
                    *slot = Some(err.to_string());
                }
            }));
            let e = error.clone();
            device.set_device_lost_callback(move |reason, msg| {
                let mut slot = e.lock().unwrap();
                if slot.is_none() {
                    *slot = Some(format!("device lost ({reason:?}): {msg}"));
                }
            });
        }

        // Initial state: the shared one, in f32.
        let trajs = crate::initial::initial_states(setup);
        if info.device_type == wgpu::DeviceType::Cpu {
            check_cpu_driver_loops(setup, &trajs, name)?;
        }

        let model = setup.collision_model();
        let rough = model.kernel_coefficients();
        let grid = setup.domain.grid();
        let run = RunParams {
            n: setup.physics.particles,
            m: setup.domain.cells(),
            trajectories: setup.execution.trajectories,
            seed_lo: setup.execution.seed as u32,
            seed_hi: (setup.execution.seed >> 32) as u32,
            alpha: model.alpha() as f32,
            inv_dx: match setup.domain {
                Domain::Slabs(d) => (1.0 / d.width) as f32,
                Domain::Box(b) => b.inv_width::<f32>()[0],
                Domain::Single => 0.0,
            },
            length: setup.domain.length() as f32,
            candidate_factor: setup.candidate_factor() as f32,
            first_trajectory: setup.first_trajectory(),
            eta_t: rough[0],
            spin: rough[1],
            inertia: rough[2],
            // A planar box (disks) is held as the box one cell deep, z = 0.
            dims: if grid.is_some() { 3 } else { setup.domain.dimensions() as u32 },
            nx: grid.map_or(setup.domain.cells(), |b| b.cells[0]),
            ny: grid.map_or(1, |b| b.cells[1]),
            nz: grid.map_or(1, |b| b.cells[2]),
            length_y: grid.map_or(0.0, |b| b.length[1] as f32),
            length_z: grid.map_or(0.0, |b| b.length[2] as f32),
            inv_dy: grid.map_or(0.0, |b| b.inv_width::<f32>()[1]),
            inv_dz: grid.map_or(0.0, |b| b.inv_width::<f32>()[2]),
            one: 1.0,
            species: setup.physics.mixture.as_ref().map_or(0, |x| x.len() as u32),
            _pad: 0,
        };
        let stream_in_collide = streams_in_collide(&tuning, setup);
        let buf = Buffers::new(&device, setup, !tuning.old_cell_from_offsets, stream_in_collide);
        queue.write_buffer(&buf.run, 0, bytemuck::bytes_of(&run));
        if let Some(x) = &setup.physics.mixture {
            queue.write_buffer(&buf.species_table, 0, bytemuck::cast_slice(&species_table(x, setup.physics.dimension)));
        }
        let parts = resources::bin_parts(setup);
        let mut slots = vec![0u8; parts.len() * SLOT as usize];
        for (k, part) in parts.iter().enumerate() {
            let at = k * SLOT as usize;
            slots[at..at + size_of::<BinPart>()].copy_from_slice(bytemuck::bytes_of(part));
        }
        queue.write_buffer(&buf.bin_parts, 0, &slots);

        let global = if Buffers::global_cursors(setup) { 1.0 } else { 0.0 };
        // A mixture's pipelines carry the species; one component's compile them out.
        let mix = ("MIXED", if mixed { 1.0 } else { 0.0 });
        let bin_constants = [
            ("SCATTER", tuning.bin_scatter.constant()),
            ("GLOBAL_CURSORS", global),
            ("OLD_FROM_OFFSETS", if tuning.old_cell_from_offsets { 1.0 } else { 0.0 }),
            ("LEES_EDWARDS", if setup.domain.grid().is_some_and(|g| g.lees_edwards().is_some()) { 1.0 } else { 0.0 }),
            mix,
        ];
        let disks = ("DISKS", if setup.physics.dimension == Dimension::Two { 1.0 } else { 0.0 });
        // Smooth spheres get the collide pipeline without the spin code and cache.
        let collide_constants = [
            ("ROUGH", if setup.physics.roughness.is_some() { 1.0 } else { 0.0 }),
            ("MAX_LOCAL", tuning.collide_local as f64),
            ("CELLS", tuning.collide_cells as f64),
            ("LANES", if tuning.collide_lanes { 1.0 } else { 0.0 }),
            disks,
            mix,
        ];
        let reduce_sample = reduces_sample(&tuning, plan);
        let shear = ("SHEAR", if plan.sample.stress { 1.0 } else { 0.0 });
        let sample_constants = [("REDUCE", if reduce_sample { 1.0 } else { 0.0 }), mix, shear];
        let mixed_constants = [mix];
        let stream_constants = [mix, disks];
        let mut pipelines = Vec::new();
        let mut groups = Vec::new();
        for stage in Stage::ALL {
            let label = format!("granwgpu.{}", stage.name());
            let desc = wgpu::ShaderModuleDescriptor {
                label: Some(&label),
                source: wgpu::ShaderSource::Wgsl(shaders::source(stage, tuning.philox).into()),
            };
            let module = if tuning.shader_checks {
                device.create_shader_module(desc)
            } else {
                // SAFETY: the kernels index only within their buffers, every
                // loop is bounded and every divisor is at least 1 (see
                // `tuning`); the parity tests hold this variant to the CPU.
                unsafe { device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
            };
            let bgl = resources::layout(&device, stage);
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(&label),
                bind_group_layouts: &[Some(&bgl)],
                immediate_size: 0,
            });
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&label),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(stage.name()),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: match stage {
                        Stage::Bin => &bin_constants,
                        Stage::Collide => &collide_constants,
                        Stage::Sample => &sample_constants,
                        Stage::Stream => &stream_constants,
                        Stage::Recentre => &mixed_constants,
                    },
                    zero_initialize_workgroup_memory: tuning.zero_workgroup_memory,
                },
                cache: None,
            });
            let make = |cur| resources::bind_group(&device, &bgl, stage, &buf, cur);
            groups.push((stage, [make(0), make(1)]));
            pipelines.push((stage, pipeline));
        }
        let timestamps = timestamps_ok.then(|| Timestamps::new(&device, &queue));
        let sample_reads = sample_reads(setup, reduce_sample);
        let sample_staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("granwgpu.sample.readback"),
            size: sample_reads.iter().map(|r| r.1.next_multiple_of(8)).sum::<u64>().max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut eng = GpuEngine {
            setup: setup.clone(),
            // The kernel's kicks are Box–Muller (shaders/shared/rng.wgsl).
            plan: Plan { kick_normals: Normals::BoxMuller, ..plan.clone() },
            device,
            queue,
            info,
            pipelines,
            groups,
            buf,
            cur: 0,
            step: 0,
            pending_half: false,
            bin_parts: parts,
            energy: Vec::new(),
            rot_energy: Vec::new(),
            interval_taus: Vec::new(),
            times: StageTimes::default(),
            timestamps,
            sample_staging,
            sample_reads,
            error,
            tuning,
            pending_stamps: Vec::new(),
            fuse_stream: fuses_stream(&tuning, setup),
            stream_in_collide,
            reduce_sample,
            streamed_in_collide: 0,
        };
        eng.load(&trajs)?;
        Ok(eng)
    }

    /// Adapter name and backend, and the kernel variants where they are not the defaults.
    pub fn adapter(&self) -> String {
        let base = format!("{} ({:?})", self.info.name, self.info.backend);
        // The fused streams and the reduced sample are named only where they apply.
        let applied = GpuTuning {
            fuse_stream: self.fuse_stream,
            stream_in_collide: self.stream_in_collide,
            reduce_sample: self.reduce_sample,
            ..self.tuning
        };
        match applied.describe() {
            Some(t) => format!("{base} [{t}]"),
            None => base,
        }
    }

    fn check(&self) -> anyhow::Result<()> {
        if let Some(e) = self.error.lock().unwrap().take() {
            anyhow::bail!("GPU error on {} at step {}: {e}", self.info.name, self.step);
        }
        Ok(())
    }

    /// Uploads trajectory states (rounded to f32) and zeroes the tallies.
    pub fn load(&mut self, trajs: &[TrajectoryState]) -> anyhow::Result<()> {
        let s = &self.setup;
        let (n, m) = (s.physics.particles as usize, s.domain.cells() as usize);
        let mut p = Vec::with_capacity(trajs.len() * n * 4);
        let mut spins = Vec::new();
        let mut yz = Vec::new();
        let mut layers = Vec::with_capacity(trajs.len() * n);
        let mut offsets = Vec::with_capacity(trajs.len() * (m + 1));
        let (mut gmax, mut rem) = (Vec::new(), Vec::new());
        for t in trajs {
            let q = &t.particles;
            // (x, w) per particle; x = 0 where the domain stores no positions,
            // w_z = 0 for disks (which store no v_z: a vec3 would take the
            // vec4's 16 bytes in a WGSL array anyway).
            for i in 0..n {
                let x = q.x.get(i).map_or(0.0, |x| *x as f32);
                let vz = q.vz.get(i).map_or(0.0, |v| *v as f32);
                p.extend_from_slice(&[x, q.vx[i] as f32, q.vy[i] as f32, vz]);
            }
            if s.physics.roughness.is_some() {
                for i in 0..n {
                    spins.extend_from_slice(&[q.sx[i] as f32, q.sy[i] as f32, q.sz[i] as f32, 0.0]);
                }
            }
            if s.domain.grid().is_some() {
                // z = 0 in a planar box.
                for i in 0..n {
                    yz.extend_from_slice(&[q.y[i] as f32, q.z.get(i).map_or(0.0, |z| *z as f32)]);
                }
            }
            for l in 0..m {
                layers.extend(std::iter::repeat_n(l as u32, (t.offsets[l + 1] - t.offsets[l]) as usize));
            }
            offsets.extend_from_slice(&t.offsets);
            gmax.extend(t.gmax.iter().map(|g| *g as f32));
            rem.extend(t.remainder.iter().map(|r| *r as f32));
        }
        self.queue.write_buffer(&self.buf.particles[self.cur], 0, bytemuck::cast_slice(&p));
        if !spins.is_empty() {
            self.queue.write_buffer(&self.buf.spins[self.cur], 0, bytemuck::cast_slice(&spins));
        }
        if !yz.is_empty() {
            self.queue.write_buffer(&self.buf.yz[self.cur], 0, bytemuck::cast_slice(&yz));
        }
        if !self.tuning.old_cell_from_offsets {
            self.queue.write_buffer(&self.buf.cell_index, 0, bytemuck::cast_slice(&layers));
        }
        if s.physics.mixture.is_some() {
            let kinds: Vec<u32> = trajs.iter().flat_map(|t| t.particles.species.iter().map(|&k| k as u32)).collect();
            self.queue.write_buffer(&self.buf.kinds[self.cur], 0, bytemuck::cast_slice(&kinds));
        }
        self.queue.write_buffer(&self.buf.offsets, 0, bytemuck::cast_slice(&offsets));
        self.queue.write_buffer(&self.buf.gmax, 0, bytemuck::cast_slice(&gmax));
        self.queue.write_buffer(&self.buf.remainder, 0, bytemuck::cast_slice(&rem));
        let mut enc = self.device.create_command_encoder(&Default::default());
        for b in self.buf.tallies(self.setup.physics.mixture.is_some()) {
            enc.clear_buffer(b, 0, None);
        }
        self.queue.submit([enc.finish()]);
        self.energy = trajs.iter().map(|t| t.particles.kinetic_energy()).collect();
        let kappa = s.physics.roughness.map_or(0.0, |r| r.inertia);
        self.rot_energy = trajs.iter().map(|t| 0.5 * kappa * t.particles.spin_square()).collect();
        self.check()
    }

    fn pipeline(&self, s: Stage) -> &wgpu::ComputePipeline {
        &self.pipelines.iter().find(|(x, _)| *x == s).unwrap().1
    }
    fn group(&self, s: Stage) -> &wgpu::BindGroup {
        &self.groups.iter().find(|(x, _)| *x == s).unwrap().1[self.cur]
    }

    /// The stream's parameters over τ at `step`, with kicks worth a heating
    /// time `kick` (none if 0); `kick_block` as in [`crate::cpu::Kick`].
    fn stream_params(&self, step: u64, (tau, kick): (f64, f64), kick_block: u32) -> StepParams {
        let flight = Flight::new(self.setup.dynamics.gamma, tau);
        let end = self.plan.stream_end(step, kick_block == 1);
        let flags = self.plan.stream.map_or(0, |m| {
            (if m.moves { STREAM_MOVE } else { 0 })
                | (if m.grows { STREAM_GROW } else { 0 })
                | (if m.kicks && kick > 0.0 { STREAM_KICK } else { 0 })
                | (if m.shears { STREAM_SHEAR } else { 0 })
        });
        StepParams {
            step: step as u32,
            growth_m1: flight.growth_m1 as f32,
            drift: flight.drift as f32,
            flags,
            kick_sd: self.setup.physics.thermostat.map_or(0.0, |t| t.kick_sd(kick) as f32),
            kick_block,
            next_growth_m1: 0.0,
            next_drift: 0.0,
            strain: self.setup.physics.shear.map_or(0.0, |sh| (sh.rate * tau) as f32),
            shift: self.setup.domain.grid().and_then(|g| Some(g.lees_edwards()?.shift(g, end))).unwrap_or(0.0) as f32,
            _pad: [0; 2],
        }
    }

    /// Encodes one stage as its own compute pass (with timestamps at `ts`),
    /// for a step whose parameters (at `slot`) have `flags`: a collide
    /// with STREAM_NEXT gets the next bin's counts cleared before it, a bin
    /// with BIN_COUNTED no count parts.
    fn encode(&mut self, enc: &mut wgpu::CommandEncoder, stage: Stage, slot: usize, flags: u32, ts: Option<u32>) {
        let s = &self.setup;
        let (n, m, t) = (s.physics.particles, s.domain.cells(), s.execution.trajectories);
        let tw = match (&self.timestamps, ts) {
            (Some(q), Some(i)) => Some(wgpu::ComputePassTimestampWrites {
                query_set: &q.set,
                beginning_of_pass_write_index: Some(i),
                end_of_pass_write_index: Some(i + 1),
            }),
            _ => None,
        };
        let label = format!("granwgpu.{}", stage.name());
        if stage == Stage::Collide && flags & STREAM_NEXT != 0 {
            enc.clear_buffer(&self.buf.cursors, 0, None);
        }
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(&label), timestamp_writes: tw });
            pass.set_pipeline(self.pipeline(stage));
            let dynamic = [(slot as u64 * SLOT) as u32];
            let offs: &[u32] = if matches!(stage, Stage::Stream | Stage::Collide) { &dynamic } else { &[] };
            match stage {
                Stage::Stream => {
                    pass.set_bind_group(0, self.group(stage), offs);
                    pass.dispatch_workgroups(n.div_ceil(STREAM_WORKGROUP), t, 1)
                }
                Stage::Bin => {
                    // Its parts in order, each a dispatch with its own part
                    // slot (binding 12), all with the step's slot (binding 1).
                    for (k, part) in self.bin_parts.iter().enumerate() {
                        if flags & BIN_COUNTED != 0 && part.phase == BIN_COUNT {
                            continue;
                        }
                        pass.set_bind_group(0, self.group(stage), &[dynamic[0], (k as u64 * SLOT) as u32]);
                        pass.dispatch_workgroups(t, 1, 1);
                    }
                }
                Stage::Recentre => {
                    pass.set_bind_group(0, self.group(stage), offs);
                    pass.dispatch_workgroups(t, 1, 1)
                }
                Stage::Collide => {
                    pass.set_bind_group(0, self.group(stage), offs);
                    pass.dispatch_workgroups(m.div_ceil(self.tuning.collide_cells), t, 1)
                }
                Stage::Sample => {
                    pass.set_bind_group(0, self.group(stage), offs);
                    pass.dispatch_workgroups(if self.reduce_sample { 1 } else { m }, t, 1)
                }
            }
        }
        if stage == Stage::Bin {
            self.cur = 1 - self.cur;
        }
    }

    /// Runs one stage alone on the device (for stage-by-stage parity tests):
    /// `step` keys the RNG, `tau` is the stream time of `stream` (whose
    /// kicks, if any, are those of a step worth τ: block 0).
    pub fn run_stage(&mut self, stage: Stage, step: u64, tau: f64) -> anyhow::Result<()> {
        let p = self.stream_params(step, (tau, tau), 0);
        self.queue.write_buffer(&self.buf.step, 0, bytemuck::bytes_of(&p));
        let mut enc = self.device.create_command_encoder(&Default::default());
        self.encode(&mut enc, stage, 0, p.flags, None);
        self.queue.submit([enc.finish()]);
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| anyhow::anyhow!("GPU poll failed: {e}"))?;
        self.check()
    }

    /// Encodes and submits a sample: the synchronising half stream if the
    /// plan has one, the sample pass, the copy of its sums and the tallies
    /// to the staging buffer, the tallies' clear and the timestamps' resolve.
    fn submit_sample(&mut self) -> PendingSample {
        let mut enc = self.device.create_command_encoder(&Default::default());
        // The advance's pending passes first, then this submission's (after
        // them in the query set), all read after the sample's one wait.
        let mut timed = std::mem::take(&mut self.pending_stamps);
        let has_stamps = self.timestamps.is_some();
        let mut ts = |stage: Stage| {
            timed.push((stage, 1.0));
            has_stamps.then(|| 2 * (timed.len() as u32 - 1))
        };
        let sync = self.plan.sync_op(self.step, &mut self.pending_half);
        let (t_sync, t_sample) = (sync.and_then(|op| ts(op.stage())), ts(Stage::Sample));
        if let Some(Op::Stream { tau, kick }) = sync {
            let p = self.stream_params(self.step, (tau, kick), 1);
            self.queue.write_buffer(&self.buf.step, 0, bytemuck::bytes_of(&p));
            self.encode(&mut enc, Stage::Stream, 0, p.flags, t_sync);
        }
        self.encode(&mut enc, Stage::Sample, 0, 0, t_sample);
        let mut at = 0;
        for &(res, bytes) in &self.sample_reads {
            enc.copy_buffer_to_buffer(self.buf.get(res, self.cur), 0, &self.sample_staging, at, bytes);
            at += bytes.next_multiple_of(8);
        }
        for b in self.buf.tallies(self.setup.physics.mixture.is_some()) {
            enc.clear_buffer(b, 0, None);
        }
        let stamps = self.resolve_timestamps(&mut enc, timed.len()).map(|r| r.1);
        let index = self.queue.submit([enc.finish()]);
        PendingSample {
            index,
            step: self.step,
            staged: at,
            stamps,
            timed,
            taus: std::mem::take(&mut self.interval_taus),
        }
    }

    /// Waits for a submitted sample (only for its submission: later ones
    /// may still run) and turns its numbers into per-trajectory samples.
    fn finish_sample(&mut self, p: PendingSample) -> anyhow::Result<Vec<TrajSample>> {
        let mut bufs = vec![(&self.sample_staging, p.staged.max(16))];
        if let (Some(q), Some(bytes)) = (&self.timestamps, p.stamps) {
            bufs.push((q.read_buffer(), bytes));
        }
        let mapped = self.map_words_after(&bufs, Some(p.index))?;
        let parts = readback::split_parts(&mapped[0], self.sample_reads.iter().map(|r| r.1));
        if let Some(ticks) = mapped.get(1) {
            self.add_timestamps(&p.timed, ticks);
        }
        let last = host::Energies { energy: &mut self.energy, rot_energy: &mut self.rot_energy };
        let mut samples = if self.reduce_sample {
            let sums: &[params::TrajSums] = bytemuck::cast_slice(&parts[0]);
            host::reduced_samples(&self.setup, &self.plan, p.step, sums, &parts[1], last, &p.taus)?
        } else {
            cell_samples(&self.setup, &self.plan, &parts, p.step, last, &p.taus)?
        };
        if self.plan.sample.velocity_pdf {
            let particles: &[f32] = bytemuck::cast_slice(parts.last().map_or(&[][..], |p| &p[..]));
            host::add_velocity_pdf(&self.setup, particles, &mut samples);
        }
        Ok(samples)
    }
}

/// The samples from the per-cell sums and tallies of `parts` (the sample
/// reads without the kernel's reduction; the particles, when read, last).
fn cell_samples(
    setup: &Setup,
    plan: &Plan,
    parts: &[Vec<u32>],
    step: u64,
    last: host::Energies,
    taus: &[f64],
) -> anyhow::Result<Vec<TrajSample>> {
    let (m, t) = (setup.domain.cells() as u64, setup.execution.trajectories as u64);
    let tm = t * m;
    let parts = &parts[..parts.len() - plan.sample.velocity_pdf as usize];
    let (loss, rot_loss) = bytemuck::cast_slice::<u32, f32>(&parts[2]).split_at(tm as usize);
    let r = host::Readback {
        sums: bytemuck::cast_slice(&parts[0]),
        collisions: &parts[1],
        loss,
        rot_loss,
        raises: &parts[3],
        jumps: &parts[4],
        species_tally: parts.get(5).filter(|_| setup.physics.mixture.is_some()).map_or(&[], |p| &p[..]),
        stress: match (setup.physics.shear, parts.last()) {
            (Some(_), Some(p)) => bytemuck::cast_slice(p),
            _ => &[],
        },
    };
    host::trajectory_samples(setup, plan, step, &r, last, taus)
}

/// A mixture's species table as the kernels read it
/// ([`params::RunParams::species`]): K (1/√m_k, √m_k, m_k, 0), then the
/// K × K pair rules (σ_kl^{d−1}, c_kl, c_lk, (μ_kl/2)(1 − α_kl²)), in f32.
pub fn species_table(x: &crate::species::Mixture, d: Dimension) -> Vec<[f32; 4]> {
    let species = x.species.iter().map(|s| [(1.0 / s.mass.sqrt()) as f32, s.mass.sqrt() as f32, s.mass as f32, 0.0]);
    let rules = x.rules(d).into_iter().map(|r| [r.weight, r.kick_first, r.kick_second, r.loss].map(|v| v as f32));
    species.chain(rules).collect()
}

/// Whether a step's operations begin with a stream right before bin.
fn streams_then_bins(ops: &[Op]) -> bool {
    matches!(ops, [Op::Stream { .. }, Op::Bin, ..])
}

/// The variant `stream_in_collide` on the steps of one submission: where a
/// step's last operation is its collide and the next step begins with a
/// stream (without kicks) and its bin, that collide applies the stream's
/// flight and counts the bin's cells (STREAM_NEXT with the next step's
/// flight), and the next step's bin takes those counts (BIN_COUNTED, its
/// stream neither a pass nor fused). Returns the steps so streamed.
fn stream_in_collide(ops: &[StepOps], params: &mut [StepParams]) -> u64 {
    let mut streamed = 0;
    for j in 1..ops.len() {
        let next = params[j];
        if !(matches!(ops[j - 1].last(), Some(Op::Collide))
            && streams_then_bins(&ops[j])
            && next.flags & STREAM_KICK == 0)
        {
            continue;
        }
        let p = &mut params[j - 1];
        p.flags |= STREAM_NEXT;
        if next.flags & STREAM_MOVE != 0 {
            p.flags |= NEXT_MOVE;
        }
        if next.flags & STREAM_GROW != 0 {
            p.flags |= NEXT_GROW;
        }
        (p.next_drift, p.next_growth_m1) = (next.drift, next.growth_m1);
        params[j].flags = (next.flags & !STREAM_FUSED) | BIN_COUNTED;
        streamed += 1;
    }
    streamed
}

/// A sample submitted to the device and not yet read back.
struct PendingSample {
    index: wgpu::SubmissionIndex,
    step: u64,
    /// Bytes of the staging buffer it fills.
    staged: u64,
    /// Bytes of resolved timestamps it copies to the read buffer, if any.
    stamps: Option<u64>,
    /// The passes those timestamps time, in query order, with their scales.
    timed: Vec<(Stage, f64)>,
    /// The stream times of the interval it closes.
    taus: Vec<f64>,
}

impl Engine for GpuEngine {
    fn name(&self) -> String {
        self.adapter()
    }

    fn step_count(&self) -> u64 {
        self.step
    }

    fn advance(&mut self, steps: u64) -> anyhow::Result<()> {
        if !self.pending_stamps.is_empty() {
            // Two advances without a sample between: the first one's now.
            self.read_pending_timestamps()?;
        }
        let mut done = 0u64;
        while done < steps {
            let k = ((steps - done) as usize).min(STEPS_PER_SUBMIT);
            // The plan's operations of each step; one parameter slot per step.
            let mut params = Vec::with_capacity(k);
            let mut all_ops = Vec::with_capacity(k);
            for j in 0..k {
                let global = self.step + done + j as u64;
                let ops = self.plan.step_ops(global, &mut self.pending_half);
                let times = ops
                    .iter()
                    .find_map(|op| if let Op::Stream { tau, kick } = op { Some((*tau, *kick)) } else { None });
                let (tau, kick) = times.unwrap_or((0.0, 0.0));
                let mut p = self.stream_params(global, (tau, kick), 0);
                // The fused variant: a stream right before bin, without kicks, runs inside bin.
                if self.fuse_stream && p.flags & STREAM_KICK == 0 && streams_then_bins(&ops) {
                    p.flags |= STREAM_FUSED;
                }
                self.interval_taus.push(tau);
                params.push(p);
                all_ops.push(ops);
            }
            if self.stream_in_collide {
                self.streamed_in_collide += stream_in_collide(&all_ops, &mut params);
            }
            let mut slots = vec![0u8; k * SLOT as usize];
            for (j, p) in params.iter().enumerate() {
                let at = j * SLOT as usize;
                slots[at..at + size_of::<StepParams>()].copy_from_slice(bytemuck::bytes_of(p));
            }
            self.queue.write_buffer(&self.buf.step, 0, &slots);
            let mut enc = self.device.create_command_encoder(&Default::default());
            let mut timed = Vec::new();
            for (j, ops) in all_ops.iter().enumerate() {
                let flags = params[j].flags;
                let elsewhere = flags & (STREAM_FUSED | BIN_COUNTED) != 0;
                for op in ops.iter().filter(|op| !(elsewhere && matches!(op, Op::Stream { .. }))) {
                    let ts = (self.timestamps.is_some() && done == 0).then(|| 2 * timed.len() as u32);
                    if ts.is_some() {
                        timed.push(op.stage());
                    }
                    self.encode(&mut enc, op.stage(), j, flags, ts);
                }
            }
            self.queue.submit([enc.finish()]);
            if !timed.is_empty() {
                // Timestamps of the first submission of each advance, scaled
                // to all its steps; read with the next sample's wait.
                let scale = steps as f64 / k as f64;
                self.pending_stamps = timed.into_iter().map(|s| (s, scale)).collect();
            }
            done += k as u64;
        }
        self.step += steps;
        self.check()
    }

    fn sample(&mut self) -> anyhow::Result<Vec<TrajSample>> {
        let pending = self.submit_sample();
        self.finish_sample(pending)
    }

    /// The sample's submission first, then the interval's, then the wait
    /// for the sample alone: the device runs the next interval's steps while
    /// the host reads and adds up this sample (the same commands in the same
    /// order as `sample` then `advance`, so the same numbers).
    fn sample_then_advance(&mut self, steps: u64) -> anyhow::Result<Vec<TrajSample>> {
        if !self.tuning.overlap_sample {
            let out = self.sample()?;
            self.advance(steps)?;
            return Ok(out);
        }
        let pending = self.submit_sample();
        self.advance(steps)?;
        self.finish_sample(pending)
    }

    fn stage_times(&self) -> StageTimes {
        self.times
    }

    fn snapshot(&self) -> anyhow::Result<Vec<TrajectoryState>> {
        let st = self.state()?;
        Ok((0..self.setup.execution.trajectories as usize)
            .map(|j| TrajectoryState {
                index: self.setup.first_trajectory() + j as u32,
                particles: st.particles[j].clone(),
                offsets: st.offsets[j].clone(),
                gmax: st.gmax[j].iter().map(|g| *g as f64).collect(),
                remainder: st.remainder[j].iter().map(|r| *r as f64).collect(),
                energy: self.energy[j],
                rot_energy: self.rot_energy[j],
                pending_half: false,
                counters: Counters::default(),
            })
            .collect())
    }

    fn memory_bytes(&self) -> u64 {
        self.buf.bytes()
    }

    fn traffic_paths(&self) -> Option<TrafficPaths> {
        Some(TrafficPaths {
            fused_stream: self.fuse_stream,
            stored_index: !self.tuning.old_cell_from_offsets,
            streamed_in_collide: self.streamed_in_collide,
        })
    }

    fn restore(&mut self, step: u64, trajectories: Vec<TrajectoryState>) -> anyhow::Result<()> {
        let energy: Vec<f64> = trajectories.iter().map(|t| t.energy).collect();
        let rot_energy: Vec<f64> = trajectories.iter().map(|t| t.rot_energy).collect();
        self.load(&trajectories)?;
        (self.energy, self.rot_energy) = (energy, rot_energy);
        self.step = step;
        self.pending_half = false;
        self.interval_taus.clear();
        Ok(())
    }
}
