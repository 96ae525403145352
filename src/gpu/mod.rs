//! The GPU engine: the DSMC step as WGSL compute kernels through wgpu, with
//! many independent trajectories in every dispatch.
//!
//! The CPU engine ([`crate::cpu`]) is the reference. Each kernel in
//! `shaders/` computes what its CPU twin computes and draws the same Philox
//! numbers, in f32; where the loop shape differs it says so in its header
//! (bin scatters in chunks, collide applies candidates from one invocation,
//! sample's moments assume a centre-of-mass velocity W ≈ 0).
//! Both engines run the same operations in the same order: those of
//! [`Plan::step_ops`] and [`Plan::sync_op`]. The GPU holds the particles of all trajectories
//! (trajectory-major, one `vec4<f32>` (x, w) per particle), the layer
//! offsets, g_max and candidate remainders, and per-layer tallies
//! (collisions, energy lost, g_max raises). The host computes the stream
//! factors e^{γτ} of every step, writes them once per submission, and reads
//! back only when a sample is due: per-layer f32 sums that it adds up in f64
//! ([`host`], pure functions of the read-back data).

pub mod host;
pub mod params;
pub mod shaders;
pub mod tuning;

use crate::engine::{Engine, TrajSample};
use crate::plan::{Op, Plan, Stage, StageTimes, StreamMode};
use crate::scene::Setup;
use crate::state::{Counters, Particles, TrajectoryState};
use params::{LayerSample, RunParams, STREAM_GROW, STREAM_MOVE, STREAM_WORKGROUP, StepParams};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};
use std::time::Duration;
pub use tuning::{BinScatter, GpuTuning};

/// Steps encoded per submission (slots of the step-parameter buffer).
pub const STEPS_PER_SUBMIT: usize = 64;
const SLOT: u64 = 256;
/// Largest number of layers the bin kernel handles (its workgroup memory).
pub const MAX_LAYERS: u32 = 2048;

/// Which wgpu backend(s) to look for adapters on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuBackend {
    /// `WGPU_BACKEND` if set, else every backend.
    Any,
    Vulkan,
    Gl,
    Metal,
    Dx12,
}

impl GpuBackend {
    fn backends(self) -> wgpu::Backends {
        match self {
            GpuBackend::Any => wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all()),
            GpuBackend::Vulkan => wgpu::Backends::VULKAN,
            GpuBackend::Gl => wgpu::Backends::GL,
            GpuBackend::Metal => wgpu::Backends::METAL,
            GpuBackend::Dx12 => wgpu::Backends::DX12,
        }
    }
}

fn instance(b: GpuBackend) -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = b.backends();
    wgpu::Instance::new(desc)
}

/// All adapters on the chosen backend(s).
pub fn adapters(b: GpuBackend) -> Vec<wgpu::Adapter> {
    pollster::block_on(instance(b).enumerate_adapters(b.backends()))
}

fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// Picks an adapter: by (case-insensitive) name fragment if given, else the
/// most capable kind (discrete, integrated, virtual, other, software).
/// `hardware_only` skips software rasterisers such as lavapipe.
pub fn pick_adapter(b: GpuBackend, name: Option<&str>, hardware_only: bool) -> anyhow::Result<wgpu::Adapter> {
    let all = adapters(b);
    let names: Vec<String> =
        all.iter().map(|a| format!("{} ({:?})", a.get_info().name, a.get_info().backend)).collect();
    let mut cands: Vec<wgpu::Adapter> = all
        .into_iter()
        .filter(|a| name.is_none_or(|n| a.get_info().name.to_lowercase().contains(&n.to_lowercase())))
        .filter(|a| !hardware_only || a.get_info().device_type != wgpu::DeviceType::Cpu)
        .collect();
    cands.sort_by_key(|a| rank(a.get_info().device_type));
    cands.into_iter().next().ok_or_else(|| {
        let seen = if names.is_empty() { "none".to_string() } else { names.join(", ") };
        match name {
            Some(n) => anyhow::anyhow!("no GPU adapter matches --adapter {n:?} on {b:?} (adapters found: {seen})"),
            None => anyhow::anyhow!(
                "no usable GPU adapter on {b:?} (adapters found: {seen}); install a driver (on Linux without a GPU: `apt-get install mesa-vulkan-drivers libvulkan1` for lavapipe) or use --backend cpu"
            ),
        }
    })
}

/// One line per adapter with the limits that bound a scene.
pub fn describe_adapters(b: GpuBackend) -> Vec<String> {
    adapters(b)
        .iter()
        .map(|a| {
            let i = a.get_info();
            let l = a.limits();
            format!(
                "{} | {:?} | {:?} | driver {} {} | max storage binding {} MiB, max buffer {} MiB, max workgroups/dim {}, workgroup memory {} KiB{}",
                i.name,
                i.backend,
                i.device_type,
                i.driver,
                i.driver_info,
                l.max_storage_buffer_binding_size >> 20,
                l.max_buffer_size >> 20,
                l.max_compute_workgroups_per_dimension,
                l.max_compute_workgroup_storage_size >> 10,
                if a.features().contains(wgpu::Features::TIMESTAMP_QUERY) { ", timestamps" } else { "" }
            )
        })
        .collect()
}

/// Everything on the device that a test may want to compare with the CPU.
#[derive(Clone, Debug)]
pub struct GpuState {
    pub particles: Vec<Particles>,
    pub offsets: Vec<Vec<u32>>,
    pub gmax: Vec<Vec<f32>>,
    pub remainder: Vec<Vec<f32>>,
    pub collisions: Vec<Vec<u32>>,
    pub loss: Vec<Vec<f32>>,
}

struct Buffers {
    run: wgpu::Buffer,
    step: wgpu::Buffer,
    particles: [wgpu::Buffer; 2],
    offsets: wgpu::Buffer,
    layers: wgpu::Buffer,
    jumps: wgpu::Buffer,
    gmax: wgpu::Buffer,
    remainder: wgpu::Buffer,
    collisions: wgpu::Buffer,
    loss: wgpu::Buffer,
    raises: wgpu::Buffer,
    samples: wgpu::Buffer,
}

struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    read: wgpu::Buffer,
    period_ns: f64,
}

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
    /// Per trajectory: energy at the last sample.
    energy: Vec<f64>,
    /// StreamMode times τ applied before each collide stage since the last sample.
    interval_taus: Vec<f64>,
    times: StageTimes,
    timestamps: Option<Timestamps>,
    error: Arc<Mutex<Option<String>>>,
    tuning: GpuTuning,
}

fn storage(device: &wgpu::Device, label: &str, size: u64, extra: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC | extra,
        mapped_at_creation: false,
    })
}

#[derive(Clone, Copy)]
enum Bind {
    Uniform,
    UniformDynamic,
    Read,
    ReadWrite,
}

fn layout_entries(stage: Stage) -> Vec<(u32, Bind)> {
    use Bind::*;
    match stage {
        Stage::Stream => vec![(0, Uniform), (1, UniformDynamic), (2, ReadWrite)],
        Stage::Bin => vec![(0, Uniform), (2, Read), (3, ReadWrite), (4, ReadWrite), (5, ReadWrite), (6, ReadWrite)],
        Stage::Collide => vec![
            (0, Uniform),
            (1, UniformDynamic),
            (2, ReadWrite),
            (3, Read),
            (4, ReadWrite),
            (5, ReadWrite),
            (6, ReadWrite),
            (7, ReadWrite),
            (8, ReadWrite),
        ],
        Stage::Recentre => vec![(0, Uniform), (2, ReadWrite)],
        Stage::Sample => vec![(0, Uniform), (2, Read), (3, Read), (4, ReadWrite)],
    }
}

impl GpuEngine {
    /// Builds the engine on an adapter and uploads the initial state, which
    /// is the CPU engine's (same seed, same numbers), rounded to f32; the
    /// kernel variants are the environment's ([`GpuTuning::from_env`]).
    pub fn new(setup: &Setup, plan: &Plan, adapter: wgpu::Adapter) -> anyhow::Result<Self> {
        Self::with_tuning(setup, plan, adapter, GpuTuning::from_env()?)
    }

    /// The same with given kernel variants.
    pub fn with_tuning(setup: &Setup, plan: &Plan, adapter: wgpu::Adapter, tuning: GpuTuning) -> anyhow::Result<Self> {
        let info = adapter.get_info();
        let lim = adapter.limits();
        let (n, m, t) = (setup.particles as u64, setup.layers as u64, setup.trajectories as u64);
        let name = &info.name;
        let max_wg = lim.max_compute_workgroups_per_dimension as u64;
        for (what, v) in [
            ("trajectories", t),
            ("layers", m),
            ("particles per trajectory / STREAM_WORKGROUP", n.div_ceil(STREAM_WORKGROUP as u64)),
        ] {
            if v > max_wg {
                anyhow::bail!(
                    "{what} = {v} exceeds the adapter's {max_wg} workgroups per dimension ({name}): split the run into several with fewer trajectories, or use --backend cpu"
                );
            }
        }
        if m > MAX_LAYERS as u64 {
            anyhow::bail!(
                "{m} layers exceed the GPU bin kernel's limit of {MAX_LAYERS}: use wider layers or --backend cpu"
            );
        }
        let particle_bytes = t * n * 16;
        let limit = lim.max_storage_buffer_binding_size.min(lim.max_buffer_size);
        if particle_bytes > limit {
            anyhow::bail!(
                "the particles of {t} trajectories x {n} need a {} MiB buffer; {name} allows {} MiB per storage binding: use at most {} trajectories per run",
                particle_bytes >> 20,
                limit >> 20,
                (limit / (n * 16)).max(1)
            );
        }
        let timestamps_ok = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut required_limits = wgpu::Limits::downlevel_defaults().using_resolution(lim.clone());
        required_limits.max_storage_buffer_binding_size = lim.max_storage_buffer_binding_size;
        required_limits.max_buffer_size = lim.max_buffer_size;
        required_limits.max_storage_buffers_per_shader_stage = lim.max_storage_buffers_per_shader_stage.min(16);
        required_limits.max_compute_workgroup_storage_size = lim.max_compute_workgroup_storage_size;
        required_limits.max_compute_invocations_per_workgroup = 256;
        required_limits.max_compute_workgroup_size_x = 256;
        required_limits.max_compute_workgroups_per_dimension = lim.max_compute_workgroups_per_dimension;
        required_limits.max_dynamic_uniform_buffers_per_pipeline_layout = 1;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("granwgpu"),
            required_features: if timestamps_ok { wgpu::Features::TIMESTAMP_QUERY } else { wgpu::Features::empty() },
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

        // Initial state: the CPU engine's, in f32.
        let trajs: Vec<TrajectoryState> =
            (0..setup.trajectories).into_par_iter().map(|i| crate::cpu::initial_state(setup, i)).collect();
        let energy = trajs.iter().map(|t| t.particles.kinetic_energy()).collect();

        let run = RunParams {
            n: setup.particles,
            m: setup.layers,
            trajectories: setup.trajectories,
            seed_lo: setup.seed as u32,
            seed_hi: (setup.seed >> 32) as u32,
            alpha: setup.alpha as f32,
            inv_dx: if setup.layer_width > 0.0 { (1.0 / setup.layer_width) as f32 } else { 0.0 },
            length: setup.length as f32,
            candidate_factor: (std::f64::consts::PI * setup.time_step / (2.0 * setup.mean_per_cell)) as f32,
            _pad: [0; 3],
        };
        let uniform = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let tm = t * m;
        let buf = Buffers {
            run: uniform("granwgpu.run", std::mem::size_of::<RunParams>() as u64),
            step: uniform("granwgpu.step", SLOT * STEPS_PER_SUBMIT as u64),
            particles: [
                storage(&device, "granwgpu.particles.0", particle_bytes, wgpu::BufferUsages::empty()),
                storage(&device, "granwgpu.particles.1", particle_bytes, wgpu::BufferUsages::empty()),
            ],
            offsets: storage(&device, "granwgpu.offsets", t * (m + 1) * 4, wgpu::BufferUsages::empty()),
            layers: storage(&device, "granwgpu.layers", t * n * 4, wgpu::BufferUsages::empty()),
            jumps: storage(&device, "granwgpu.jumps", t * 4, wgpu::BufferUsages::empty()),
            gmax: storage(&device, "granwgpu.gmax", tm * 4, wgpu::BufferUsages::empty()),
            remainder: storage(&device, "granwgpu.remainder", tm * 4, wgpu::BufferUsages::empty()),
            collisions: storage(&device, "granwgpu.collisions", tm * 4, wgpu::BufferUsages::empty()),
            loss: storage(&device, "granwgpu.loss", tm * 4, wgpu::BufferUsages::empty()),
            raises: storage(&device, "granwgpu.raises", tm * 4, wgpu::BufferUsages::empty()),
            samples: storage(&device, "granwgpu.samples", tm * 32, wgpu::BufferUsages::empty()),
        };
        queue.write_buffer(&buf.run, 0, bytemuck::bytes_of(&run));

        let bin_constants = [("SCATTER", tuning.bin_scatter.constant())];
        let mut pipelines = Vec::new();
        let mut groups = Vec::new();
        for stage in Stage::ALL {
            let label = format!("granwgpu.{}", stage.name());
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(&label),
                source: wgpu::ShaderSource::Wgsl(shaders::source(stage).into()),
            });
            let entries: Vec<wgpu::BindGroupLayoutEntry> = layout_entries(stage)
                .into_iter()
                .map(|(binding, kind)| wgpu::BindGroupLayoutEntry {
                    binding,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: match kind {
                        Bind::Uniform | Bind::UniformDynamic => wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: matches!(kind, Bind::UniformDynamic),
                            min_binding_size: None,
                        },
                        Bind::Read | Bind::ReadWrite => wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Storage { read_only: matches!(kind, Bind::Read) },
                            has_dynamic_offset: false,
                            min_binding_size: None,
                        },
                    },
                    count: None,
                })
                .collect();
            let bgl = device
                .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(&label), entries: &entries });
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
                    constants: if stage == Stage::Bin { &bin_constants } else { &[] },
                    zero_initialize_workgroup_memory: tuning.zero_workgroup_memory,
                },
                cache: None,
            });
            let make = |cur: usize| {
                let other = 1 - cur;
                let res = |binding: u32| -> wgpu::BindingResource<'_> {
                    let b = match (stage, binding) {
                        (_, 0) => &buf.run,
                        (_, 1) => {
                            return wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                buffer: &buf.step,
                                offset: 0,
                                size: std::num::NonZeroU64::new(std::mem::size_of::<StepParams>() as u64),
                            });
                        }
                        (_, 2) => &buf.particles[cur],
                        (Stage::Bin, 3) => &buf.particles[other],
                        (Stage::Bin, 4) => &buf.offsets,
                        (Stage::Bin, 5) => &buf.layers,
                        (Stage::Bin, 6) => &buf.jumps,
                        (_, 3) => &buf.offsets,
                        (Stage::Collide, 4) => &buf.gmax,
                        (Stage::Collide, 5) => &buf.remainder,
                        (Stage::Collide, 6) => &buf.collisions,
                        (Stage::Collide, 7) => &buf.loss,
                        (Stage::Collide, 8) => &buf.raises,
                        (Stage::Sample, 4) => &buf.samples,
                        _ => unreachable!("no binding {binding} in {}", stage.name()),
                    };
                    b.as_entire_binding()
                };
                let entries: Vec<wgpu::BindGroupEntry> = layout_entries(stage)
                    .into_iter()
                    .map(|(binding, _)| wgpu::BindGroupEntry { binding, resource: res(binding) })
                    .collect();
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some(&label),
                    layout: &bgl,
                    entries: &entries,
                })
            };
            groups.push((stage, [make(0), make(1)]));
            pipelines.push((stage, pipeline));
        }
        let timestamps = timestamps_ok.then(|| {
            let count = 2 * (4 * STEPS_PER_SUBMIT as u32);
            Timestamps {
                set: device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("granwgpu.timestamps"),
                    ty: wgpu::QueryType::Timestamp,
                    count,
                }),
                resolve: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("granwgpu.timestamps.resolve"),
                    size: count as u64 * 8,
                    usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                }),
                read: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("granwgpu.timestamps.read"),
                    size: count as u64 * 8,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                period_ns: queue.get_timestamp_period() as f64,
            }
        });
        let mut eng = GpuEngine {
            setup: setup.clone(),
            plan: plan.clone(),
            device,
            queue,
            info,
            pipelines,
            groups,
            buf,
            cur: 0,
            step: 0,
            pending_half: false,
            energy,
            interval_taus: Vec::new(),
            times: StageTimes::default(),
            timestamps,
            error,
            tuning,
        };
        eng.load(&trajs)?;
        Ok(eng)
    }

    /// Adapter name and backend, and the kernel variants where they are not the defaults.
    pub fn adapter(&self) -> String {
        let base = format!("{} ({:?})", self.info.name, self.info.backend);
        match self.tuning.describe() {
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
        let (n, m) = (s.particles as usize, s.layers as usize);
        let mut p = Vec::with_capacity(trajs.len() * n * 4);
        let mut layers = Vec::with_capacity(trajs.len() * n);
        let mut offsets = Vec::with_capacity(trajs.len() * (m + 1));
        let (mut gmax, mut rem) = (Vec::new(), Vec::new());
        for t in trajs {
            let q = &t.particles;
            for i in 0..n {
                p.extend_from_slice(&[q.x[i] as f32, q.vx[i] as f32, q.vy[i] as f32, q.vz[i] as f32]);
            }
            for l in 0..m {
                layers.extend(std::iter::repeat_n(l as u32, (t.offsets[l + 1] - t.offsets[l]) as usize));
            }
            offsets.extend_from_slice(&t.offsets);
            gmax.extend(t.gmax.iter().map(|g| *g as f32));
            rem.extend(t.remainder.iter().map(|r| *r as f32));
        }
        self.queue.write_buffer(&self.buf.particles[self.cur], 0, bytemuck::cast_slice(&p));
        self.queue.write_buffer(&self.buf.layers, 0, bytemuck::cast_slice(&layers));
        self.queue.write_buffer(&self.buf.offsets, 0, bytemuck::cast_slice(&offsets));
        self.queue.write_buffer(&self.buf.gmax, 0, bytemuck::cast_slice(&gmax));
        self.queue.write_buffer(&self.buf.remainder, 0, bytemuck::cast_slice(&rem));
        let mut enc = self.device.create_command_encoder(&Default::default());
        for b in [&self.buf.collisions, &self.buf.loss, &self.buf.raises, &self.buf.jumps] {
            enc.clear_buffer(b, 0, None);
        }
        self.queue.submit([enc.finish()]);
        self.energy = trajs.iter().map(|t| t.particles.kinetic_energy()).collect();
        self.check()
    }

    fn pipeline(&self, s: Stage) -> &wgpu::ComputePipeline {
        &self.pipelines.iter().find(|(x, _)| *x == s).unwrap().1
    }
    fn group(&self, s: Stage) -> &wgpu::BindGroup {
        &self.groups.iter().find(|(x, _)| *x == s).unwrap().1[self.cur]
    }

    fn stream_params(&self, step: u64, tau: f64) -> StepParams {
        let g = self.setup.gamma;
        let flags = match self.plan.stream {
            None => 0,
            Some(StreamMode::GrowOnly) => STREAM_GROW,
            Some(StreamMode::MoveOnly) => STREAM_MOVE,
            Some(StreamMode::MoveAndGrow) => STREAM_MOVE | STREAM_GROW,
        };
        StepParams {
            step: step as u32,
            growth: (g * tau).exp() as f32,
            drift: if g > 0.0 { ((g * tau).exp_m1() / g) as f32 } else { tau as f32 },
            flags,
        }
    }

    /// Encodes one stage as its own compute pass (with timestamps at `ts`).
    fn encode(&mut self, enc: &mut wgpu::CommandEncoder, stage: Stage, slot: usize, ts: Option<u32>) {
        let s = &self.setup;
        let (n, m, t) = (s.particles, s.layers, s.trajectories);
        let tw = match (&self.timestamps, ts) {
            (Some(q), Some(i)) => Some(wgpu::ComputePassTimestampWrites {
                query_set: &q.set,
                beginning_of_pass_write_index: Some(i),
                end_of_pass_write_index: Some(i + 1),
            }),
            _ => None,
        };
        let label = format!("granwgpu.{}", stage.name());
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(&label), timestamp_writes: tw });
            pass.set_pipeline(self.pipeline(stage));
            let dynamic = [(slot as u64 * SLOT) as u32];
            let offs: &[u32] = if matches!(stage, Stage::Stream | Stage::Collide) { &dynamic } else { &[] };
            pass.set_bind_group(0, self.group(stage), offs);
            match stage {
                Stage::Stream => pass.dispatch_workgroups(n.div_ceil(STREAM_WORKGROUP), t, 1),
                Stage::Bin | Stage::Recentre => pass.dispatch_workgroups(t, 1, 1),
                Stage::Collide | Stage::Sample => pass.dispatch_workgroups(m, t, 1),
            }
        }
        if stage == Stage::Bin {
            self.cur = 1 - self.cur;
        }
    }

    /// Runs one stage alone on the device (for stage-by-stage parity tests):
    /// `step` keys the RNG, `tau` is the stream time of `stream`.
    pub fn run_stage(&mut self, stage: Stage, step: u64, tau: f64) -> anyhow::Result<()> {
        let p = self.stream_params(step, tau);
        self.queue.write_buffer(&self.buf.step, 0, bytemuck::bytes_of(&p));
        let mut enc = self.device.create_command_encoder(&Default::default());
        self.encode(&mut enc, stage, 0, None);
        self.queue.submit([enc.finish()]);
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| anyhow::anyhow!("GPU poll failed: {e}"))?;
        self.check()
    }

    /// Copies several buffers into one staging buffer and maps it once (one
    /// synchronisation for all of them); returns their contents in order as
    /// 32-bit words (every buffer here holds 4-byte values).
    fn read_many(&self, srcs: &[(&wgpu::Buffer, u64)]) -> anyhow::Result<Vec<Vec<u32>>> {
        // Copy offsets must be multiples of 4; every size here is.
        let total: u64 = srcs.iter().map(|(_, b)| b.next_multiple_of(8)).sum();
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("granwgpu.readback"),
            size: total.max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        let mut at = 0;
        for (src, bytes) in srcs {
            enc.copy_buffer_to_buffer(src, 0, &staging, at, *bytes);
            at += bytes.next_multiple_of(8);
        }
        self.queue.submit([enc.finish()]);
        let all: Vec<u32> = self.map_and_read(&staging, total.max(16))?;
        let mut at = 0usize;
        Ok(srcs
            .iter()
            .map(|(_, bytes)| {
                let part = all[at..at + *bytes as usize / 4].to_vec();
                at += bytes.next_multiple_of(8) as usize / 4;
                part
            })
            .collect())
    }

    fn map_and_read<T: bytemuck::Pod>(&self, staging: &wgpu::Buffer, bytes: u64) -> anyhow::Result<Vec<T>> {
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, 0..bytes, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| anyhow::anyhow!("GPU poll failed: {e}"))?;
        self.check()?;
        rx.recv()?.map_err(|e| anyhow::anyhow!("cannot map a readback buffer: {e}"))?;
        let out = {
            let view = staging.get_mapped_range(0..bytes).map_err(|e| anyhow::anyhow!("{e}"))?;
            bytemuck::cast_slice(&view[..]).to_vec()
        };
        staging.unmap();
        Ok(out)
    }

    /// The device state, converted for comparison with the CPU (one readback).
    pub fn state(&self) -> anyhow::Result<GpuState> {
        let s = &self.setup;
        let (n, m, t) = (s.particles as usize, s.layers as usize, s.trajectories as usize);
        let tm = (t * m * 4) as u64;
        let mut parts = self
            .read_many(&[
                (&self.buf.particles[self.cur], (t * n * 16) as u64),
                (&self.buf.offsets, (t * (m + 1) * 4) as u64),
                (&self.buf.gmax, tm),
                (&self.buf.remainder, tm),
                (&self.buf.collisions, tm),
                (&self.buf.loss, tm),
            ])?
            .into_iter();
        let mut next = || parts.next().unwrap();
        fn split<T: bytemuck::Pod>(words: Vec<u32>, k: usize) -> Vec<Vec<T>> {
            bytemuck::cast_slice::<u32, T>(&words).chunks(k).map(|c| c.to_vec()).collect()
        }
        let particles = split::<f32>(next(), n * 4)
            .into_iter()
            .map(|c| {
                let comp = |k: usize| c.iter().skip(k).step_by(4).map(|v| *v as f64).collect();
                Particles { x: comp(0), vx: comp(1), vy: comp(2), vz: comp(3) }
            })
            .collect();
        Ok(GpuState {
            particles,
            offsets: split(next(), m + 1),
            gmax: split(next(), m),
            remainder: split(next(), m),
            collisions: split(next(), m),
            loss: split(next(), m),
        })
    }

    fn read_timestamps(&mut self, passes: &[Stage]) -> anyhow::Result<()> {
        let Some(q) = &self.timestamps else { return Ok(()) };
        let count = 2 * passes.len() as u32;
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.resolve_query_set(&q.set, 0..count, &q.resolve, 0);
        enc.copy_buffer_to_buffer(&q.resolve, 0, &q.read, 0, count as u64 * 8);
        self.queue.submit([enc.finish()]);
        let ticks: Vec<u64> = self.map_and_read(&q.read, count as u64 * 8)?;
        let period = q.period_ns;
        for (k, stage) in passes.iter().enumerate() {
            let dt = ticks[2 * k + 1].saturating_sub(ticks[2 * k]) as f64 * period;
            self.times.add(*stage, Duration::from_nanos(dt as u64));
        }
        Ok(())
    }
}

impl Engine for GpuEngine {
    fn name(&self) -> String {
        self.adapter()
    }

    fn step_count(&self) -> u64 {
        self.step
    }

    fn advance(&mut self, steps: u64) -> anyhow::Result<()> {
        let mut done = 0u64;
        while done < steps {
            let k = ((steps - done) as usize).min(STEPS_PER_SUBMIT);
            // The plan's operations of each step; one parameter slot per step.
            let mut slots = vec![0u8; k * SLOT as usize];
            let mut all_ops = Vec::with_capacity(k);
            for j in 0..k {
                let global = self.step + done + j as u64;
                let ops = self.plan.step_ops(global, &mut self.pending_half);
                let tau = ops.iter().find_map(|op| if let Op::Stream { tau } = op { Some(*tau) } else { None });
                let tau = tau.unwrap_or(0.0);
                let p = self.stream_params(global, tau);
                slots[j * SLOT as usize..j * SLOT as usize + 16].copy_from_slice(bytemuck::bytes_of(&p));
                self.interval_taus.push(tau);
                all_ops.push(ops);
            }
            self.queue.write_buffer(&self.buf.step, 0, &slots);
            let mut enc = self.device.create_command_encoder(&Default::default());
            let mut timed = Vec::new();
            for (j, ops) in all_ops.iter().enumerate() {
                for op in ops.iter() {
                    let ts = (self.timestamps.is_some() && done == 0).then(|| 2 * timed.len() as u32);
                    if ts.is_some() {
                        timed.push(op.stage());
                    }
                    self.encode(&mut enc, op.stage(), j, ts);
                }
            }
            self.queue.submit([enc.finish()]);
            if !timed.is_empty() {
                // Timestamps of the first submission of each advance, scaled
                // to all its steps below.
                let before = self.times;
                self.read_timestamps(&timed)?;
                let scale = steps as f64 / k as f64;
                for s in Stage::ALL {
                    let d = self.times.get(s) - before.get(s);
                    self.times.0[s.index()] = before.get(s) + d.mul_f64(scale);
                }
            }
            done += k as u64;
        }
        self.step += steps;
        self.check()
    }

    fn sample(&mut self) -> anyhow::Result<Vec<TrajSample>> {
        let (m, t) = (self.setup.layers as u64, self.setup.trajectories as u64);
        let mut enc = self.device.create_command_encoder(&Default::default());
        let mut timed = Vec::new();
        let mut ts = |stage: Stage| {
            timed.push(stage);
            self.timestamps.is_some().then(|| 2 * (timed.len() as u32 - 1))
        };
        let sync = self.plan.sync_op(&mut self.pending_half);
        let (t_sync, t_sample) = (sync.and_then(|op| ts(op.stage())), ts(Stage::Sample));
        if let Some(Op::Stream { tau }) = sync {
            let p = self.stream_params(self.step, tau);
            self.queue.write_buffer(&self.buf.step, 0, bytemuck::bytes_of(&p));
            self.encode(&mut enc, Stage::Stream, 0, t_sync);
        }
        self.encode(&mut enc, Stage::Sample, 0, t_sample);
        self.queue.submit([enc.finish()]);
        let tm = t * m;
        let parts = self.read_many(&[
            (&self.buf.samples, tm * std::mem::size_of::<LayerSample>() as u64),
            (&self.buf.collisions, tm * 4),
            (&self.buf.loss, tm * 4),
            (&self.buf.raises, tm * 4),
            (&self.buf.jumps, t * 4),
        ])?;
        let mut enc = self.device.create_command_encoder(&Default::default());
        for b in [&self.buf.collisions, &self.buf.loss, &self.buf.raises, &self.buf.jumps] {
            enc.clear_buffer(b, 0, None);
        }
        self.queue.submit([enc.finish()]);
        self.read_timestamps(&timed)?;
        let r = host::Readback {
            sums: bytemuck::cast_slice(&parts[0]),
            collisions: &parts[1],
            loss: bytemuck::cast_slice(&parts[2]),
            raises: &parts[3],
            jumps: &parts[4],
        };
        let out =
            host::trajectory_samples(&self.setup, &self.plan, self.step, &r, &mut self.energy, &self.interval_taus)?;
        self.interval_taus.clear();
        Ok(out)
    }

    fn stage_times(&self) -> StageTimes {
        self.times
    }

    fn snapshot(&self) -> anyhow::Result<Vec<TrajectoryState>> {
        let st = self.state()?;
        Ok((0..self.setup.trajectories as usize)
            .map(|j| TrajectoryState {
                index: j as u32,
                particles: st.particles[j].clone(),
                offsets: st.offsets[j].clone(),
                gmax: st.gmax[j].iter().map(|g| *g as f64).collect(),
                remainder: st.remainder[j].iter().map(|r| *r as f64).collect(),
                energy: self.energy[j],
                pending_half: false,
                counters: Counters::default(),
            })
            .collect())
    }

    fn restore(&mut self, step: u64, trajectories: Vec<TrajectoryState>) -> anyhow::Result<()> {
        let energy: Vec<f64> = trajectories.iter().map(|t| t.energy).collect();
        self.load(&trajectories)?;
        self.energy = energy;
        self.step = step;
        self.pending_half = false;
        self.interval_taus.clear();
        Ok(())
    }
}
