//! Criterion benchmarks: one id per stage and backend (`cpu::collide`,
//! `gpu::bin`, …) on the paper's scene, the effects' stages on their own
//! workloads (`cpu::collide/rough`, `cpu::stream/kick`), and whole steps of
//! the standard workloads (`step/cpu/<workload>`, `step/gpu/<workload>`,
//! rough and white-noise included, see `granwgpu bench`), whose throughput
//! criterion reports in particle-steps per second.
//! GPU ids run only where wgpu finds an adapter (and a workload only where it
//! fits the adapter's limits). `cargo bench` runs them; CI only compiles them.

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use granwgpu::bench::Workload;
use granwgpu::cpu::{self, CollideParams, CpuEngine, Trajectory};
use granwgpu::engine::Engine;
use granwgpu::gpu::{self, GpuBackend, GpuEngine};
use granwgpu::plan::{Plan, Stage, StreamMode};
use std::hint::black_box;

fn cpu_stages(c: &mut Criterion) {
    let s = Workload::Paper1.scene(1, None).resolve().unwrap();
    let plan = Plan::new(&s);
    let mut t = Trajectory::new(&s, 0);
    let n = t.state.particles.len();
    let mut scratch = t.state.particles.same_shape();
    let mut counts = vec![0; cpu::counts_len(s.domain.cells() as usize)];
    let mut layer = vec![0; n];
    let slabs = *s.domain.slabs().unwrap();
    c.bench_function("cpu::stream", |b| {
        b.iter(|| {
            cpu::stream(&mut t.state.particles, StreamMode::MOVE_AND_GROW, black_box(0.0), s.dynamics.gamma, &s.domain)
        })
    });
    // One step's worth of motion, re-binned from the same state each time.
    let mut moved = t.state.particles.clone();
    cpu::stream(&mut moved, StreamMode::MOVE_ONLY, s.dynamics.time_step, 0.0, &s.domain);
    let offsets = t.state.offsets.clone();
    c.bench_function("cpu::bin", |b| {
        b.iter_batched(
            || (moved.clone(), offsets.clone()),
            |(mut p, mut o)| {
                cpu::bin(&mut p, &mut scratch, &mut o, &mut counts, &mut layer, &slabs);
                (p, o)
            },
            BatchSize::SmallInput,
        )
    });
    let mut step = 0u32;
    c.bench_function("cpu::collide", |b| {
        b.iter(|| {
            step += 1;
            let prm = CollideParams::new(&s, step, 0);
            cpu::collide(
                &mut t.state.particles,
                &t.state.offsets,
                &mut t.state.gmax,
                &mut t.state.remainder,
                &prm,
                false,
            )
            .unwrap()
        })
    });
    c.bench_function("cpu::recentre", |b| b.iter(|| cpu::recentre(&mut t.state.particles)));
    // The effects: the rough collide rule and the kicked stream, on the
    // homogeneous workloads that call for them (10⁵ particles).
    let rough = Workload::Rough.scene(1, None).resolve().unwrap();
    let mut tr = Trajectory::new(&rough, 0);
    c.bench_function("cpu::collide/rough", |b| {
        b.iter(|| {
            step += 1;
            let prm = CollideParams::new(&rough, step, 0);
            let w = &mut tr.state;
            cpu::collide(&mut w.particles, &w.offsets, &mut w.gmax, &mut w.remainder, &prm, false).unwrap()
        })
    });
    let kicked = Workload::WhiteNoise.scene(1, None).resolve().unwrap();
    let mut tk = Trajectory::new(&kicked, 0);
    let sd = (kicked.physics.thermostat.unwrap().strength * kicked.dynamics.time_step).sqrt();
    c.bench_function("cpu::stream/kick", |b| {
        b.iter(|| {
            step += 1;
            cpu::kick(
                &mut tk.state.particles,
                &cpu::Kick { seed: kicked.execution.seed, step, traj: 0, block: 0, sd, normals: Default::default() },
            )
        })
    });
    let mut spec = plan.sample;
    spec.cell_sums = true;
    c.bench_function("cpu::sample", |b| b.iter(|| cpu::sample(&t.state.particles, &t.state.offsets, &spec)));
}

fn gpu_stages(c: &mut Criterion) {
    let Ok(adapter) = gpu::pick_adapter(GpuBackend::Any, None, false) else {
        eprintln!("no GPU adapter: gpu::* benchmarks skipped");
        return;
    };
    let s = Workload::Paper1000.scene(0, Some(100)).resolve().unwrap();
    let plan = Plan::new(&s);
    let mut g = GpuEngine::new(&s, &plan, adapter).unwrap();
    let mut step = 0;
    for stage in [Stage::Stream, Stage::Bin, Stage::Collide, Stage::Recentre, Stage::Sample] {
        c.bench_function(&format!("gpu::{}", stage.name()), |b| {
            b.iter(|| {
                step += 1;
                g.run_stage(stage, step, s.dynamics.time_step).unwrap()
            })
        });
    }
}

/// Whole steps: one per iteration on the CPU; on the GPU ten steps and a
/// sample per iteration (the sample's readback waits for the GPU to finish).
fn whole_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group.sample_size(10);
    let adapter = gpu::pick_adapter(GpuBackend::Any, None, false).ok();
    for w in Workload::ALL {
        let s = w.scene(0, None).resolve().unwrap();
        let plan = Plan::new(&s);
        let per_step = s.physics.particles as u64 * s.execution.trajectories as u64;
        let mut e = CpuEngine::<f64>::new(&s, &plan).unwrap();
        group.throughput(Throughput::Elements(per_step));
        group.bench_function(format!("cpu/{}", w.name()), |b| b.iter(|| e.advance(1).unwrap()));
        let Some(a) = adapter.clone() else { continue };
        match GpuEngine::new(&s, &plan, a) {
            Ok(mut g) => {
                group.throughput(Throughput::Elements(10 * per_step));
                group.bench_function(format!("gpu/{}", w.name()), |b| {
                    b.iter(|| {
                        g.advance(10).unwrap();
                        black_box(g.sample().unwrap());
                    })
                });
            }
            Err(err) => eprintln!("step/gpu/{} skipped: {err}", w.name()),
        }
    }
    group.finish();
}

criterion_group!(benches, cpu_stages, gpu_stages, whole_steps);
criterion_main!(benches);
