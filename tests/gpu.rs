//! GPU engine against its CPU twins, on whatever adapter wgpu finds (lavapipe
//! in CI). Each test skips with a printed reason when there is no adapter,
//! unless GRANWGPU_REQUIRE_GPU is set (CI sets it), in which case it fails.
//!
//! Stage by stage, both engines get the same input snapshot (rounded to f32):
//! integer outputs (layer offsets, collision counts) must agree exactly,
//! floating-point ones to f32 round-off. Whole runs must agree within their
//! error bars.

mod common;

use granwgpu::cpu::{self, CollideParams, Particles, Trajectory};
use granwgpu::engine::Engine;
use granwgpu::gpu::{self, BinScatter, GpuBackend, GpuEngine, GpuTuning, PhiloxMultiply};
use granwgpu::plan::{Plan, Stage, StreamMode};
use granwgpu::rng::Normals;
use granwgpu::simulation::Outcome;
use granwgpu::{Backend, Dimension, RunOptions, Scene, Setup, Simulation};
use std::path::Path;

fn adapter() -> Option<wgpu::Adapter> {
    match gpu::pick_adapter(GpuBackend::Any, None, false) {
        Ok(a) => Some(a),
        Err(e) if std::env::var_os("GRANWGPU_REQUIRE_GPU").is_some() => {
            panic!("GRANWGPU_REQUIRE_GPU is set but there is no adapter: {e}")
        }
        Err(e) => {
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}

fn setup(text: &str) -> Setup {
    Scene::parse(text, Path::new("gpu-test"), &[]).unwrap().resolve().unwrap()
}

const LAYERED: &str = "version = 1
[system]
alpha = 0.8
[geometry]
kind = \"layers\"
layer_width = 0.04
length = 1.0
particles_per_cell = 50
[dynamics]
splitting = \"lie\"
[run]
trajectories = 3
seed = 21
";

fn f32_round(p: &mut Particles) {
    for v in [&mut p.x, &mut p.y, &mut p.z, &mut p.vx, &mut p.vy, &mut p.vz, &mut p.sx, &mut p.sy, &mut p.sz] {
        v.iter_mut().for_each(|x| *x = *x as f32 as f64);
    }
}

/// CPU trajectories in an f32-representable state, and a GPU engine loaded with them.
fn twins(s: &Setup, a: wgpu::Adapter) -> (Vec<Trajectory>, GpuEngine) {
    twins_with_gmax(s, a, None)
}

/// The same, with every layer's g_max set to `gmax` if given.
fn twins_with_gmax(s: &Setup, a: wgpu::Adapter, gmax: Option<f64>) -> (Vec<Trajectory>, GpuEngine) {
    twins_tuned(s, a, gmax, GpuTuning::default())
}

/// The same, with given kernel variants.
fn twins_tuned(s: &Setup, a: wgpu::Adapter, gmax: Option<f64>, tuning: GpuTuning) -> (Vec<Trajectory>, GpuEngine) {
    let plan = Plan::new(s);
    let mut trajs: Vec<Trajectory> = (0..s.execution.trajectories).map(|i| Trajectory::new(s, i)).collect();
    for t in &mut trajs {
        f32_round(&mut t.state.particles);
        t.state.gmax.iter_mut().for_each(|g| *g = gmax.unwrap_or(*g) as f32 as f64);
    }
    let mut g = GpuEngine::with_tuning(s, &plan, a, tuning).unwrap();
    g.load(&trajs.iter().map(|t| t.state.clone()).collect::<Vec<_>>()).unwrap();
    (trajs, g)
}

/// Asserts that two device states are the same bit for bit: every
/// particle's position, velocity and spin, the cell offsets, g_max, the
/// remainders and the tallies. A failure names the part and how many
/// entries differ instead of printing the vectors.
fn assert_same_state(a: &gpu::GpuState, b: &gpu::GpuState, what: &str) {
    fn bits(what: &str, name: &str, u: &[f64], v: &[f64]) {
        assert_eq!(u.len(), v.len(), "{what}: {name} of different lengths");
        let differ = u.iter().zip(v).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
        assert_eq!(differ, 0, "{what}: {differ} of {} {name} differ", u.len());
    }
    fn floats(what: &str, name: &str, u: &[Vec<f32>], v: &[Vec<f32>]) {
        let flat = |w: &[Vec<f32>]| w.iter().flatten().map(|x| *x as f64).collect::<Vec<_>>();
        bits(what, name, &flat(u), &flat(v));
    }
    assert_eq!(a.particles.len(), b.particles.len(), "{what}: trajectories");
    for (k, (p, q)) in a.particles.iter().zip(&b.particles).enumerate() {
        let fields = [
            ("x", &p.x, &q.x),
            ("y", &p.y, &q.y),
            ("z", &p.z, &q.z),
            ("vx", &p.vx, &q.vx),
            ("vy", &p.vy, &q.vy),
            ("vz", &p.vz, &q.vz),
            ("sx", &p.sx, &q.sx),
            ("sy", &p.sy, &q.sy),
            ("sz", &p.sz, &q.sz),
        ];
        for (name, u, v) in fields {
            bits(what, &format!("trajectory {k}'s {name}"), u, v);
        }
    }
    assert!(a.offsets == b.offsets, "{what}: cell offsets differ");
    assert!(a.collisions == b.collisions, "{what}: collision counts differ");
    floats(what, "g_max", &a.gmax, &b.gmax);
    floats(what, "remainders", &a.remainder, &b.remainder);
    floats(what, "losses", &a.loss, &b.loss);
    floats(what, "rotational losses", &a.rot_loss, &b.rot_loss);
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn assert_velocities_close(cpu: &Particles, gpu: &Particles, tol: f64, what: &str) {
    for (c, g, name) in [(&cpu.vx, &gpu.vx, "vx"), (&cpu.vy, &gpu.vy, "vy"), (&cpu.vz, &gpu.vz, "vz")] {
        let d = max_diff(c, g);
        assert!(d < tol, "{what}: max |Δ{name}| = {d:e} (tolerance {tol:e})");
    }
}

/// `steps` whole steps on both engines from the same snapshot; their
/// velocities (and spins) agree to f32 round-off. Returns the CPU
/// trajectories and the GPU's particles, for more checks.
fn steps_agree(
    s: &Setup,
    a: wgpu::Adapter,
    tuning: GpuTuning,
    steps: u64,
    what: &str,
) -> (Vec<Trajectory>, Vec<Particles>) {
    let plan = Plan::new(s);
    let (mut trajs, mut g) = twins_tuned(s, a, None, tuning);
    g.advance(steps).unwrap();
    let st = g.state().unwrap();
    for (t, gp) in trajs.iter_mut().zip(&st.particles) {
        for k in 0..steps {
            t.step(&plan, s, k, false).unwrap();
        }
        assert_velocities_close(&t.state.particles, gp, 1e-4, what);
        assert_spins_close(&t.state.particles, gp, 1e-4, what);
    }
    (trajs, st.particles)
}

#[test]
fn stream_matches_cpu() {
    let Some(a) = adapter() else { return };
    let s = setup(LAYERED);
    let (mut trajs, mut g) = twins(&s, a);
    let tau = 0.03;
    g.run_stage(Stage::Stream, 0, tau).unwrap();
    let st = g.state().unwrap();
    for (t, gp) in trajs.iter_mut().zip(&st.particles) {
        cpu::stream(&mut t.state.particles, StreamMode::MOVE_AND_GROW, tau, s.dynamics.gamma, &s.domain);
        assert_velocities_close(&t.state.particles, gp, 1e-6, "stream");
        // Positions agree up to the periodic wrap.
        let d = t
            .state
            .particles
            .x
            .iter()
            .zip(&gp.x)
            .map(|(c, g)| {
                let d = (c - g).abs();
                d.min(s.domain.length() - d)
            })
            .fold(0.0, f64::max);
        assert!(d < 1e-6, "stream: max |Δx| = {d:e}");
    }
}

/// A flight of `tau` on the CPU (in f32) so that binning has work to do,
/// then the GPU's bin stage on that snapshot: the CPU trajectories (still to
/// be binned) and the GPU's state after its bin.
fn gpu_bin_after_flight(s: &Setup, a: wgpu::Adapter, tau: f64, tuning: GpuTuning) -> (Vec<Trajectory>, gpu::GpuState) {
    let (trajs, st, _) = gpu_bin_after_flight_with_jumps(s, a, tau, tuning);
    (trajs, st)
}

/// The same, and each trajectory's multi-cell jumps as the GPU counted them.
fn gpu_bin_after_flight_with_jumps(
    s: &Setup,
    a: wgpu::Adapter,
    tau: f64,
    tuning: GpuTuning,
) -> (Vec<Trajectory>, gpu::GpuState, Vec<u64>) {
    let (mut trajs, _) = twins(s, a.clone());
    for t in &mut trajs {
        cpu::stream(&mut t.state.particles, StreamMode::MOVE_ONLY, tau, 0.0, &s.domain);
        f32_round(&mut t.state.particles);
    }
    let mut g = GpuEngine::with_tuning(s, &Plan::new(s), a, tuning).unwrap();
    g.load(&trajs.iter().map(|t| t.state.clone()).collect::<Vec<_>>()).unwrap();
    g.run_stage(Stage::Bin, 0, 0.0).unwrap();
    let st = g.state().unwrap();
    let jumps = g.sample().unwrap().iter().map(|x| x.counters.multi_layer_crossings).collect();
    (trajs, st, jumps)
}

#[test]
fn bin_matches_cpu_exactly() {
    let Some(a) = adapter() else { return };
    let s = setup(LAYERED);
    // A short flight (a tenth of the particles change layer) and a long one
    // (they land anywhere), through every bin variant, with and without
    // zero-filled workgroup memory; the old layers from a stored index and
    // from the offsets (GRANWGPU_BIN_OLD_CELL), which the multi-layer
    // counts check.
    for tau in [0.05, 3.0] {
        for (bin_scatter, old_cell_from_offsets) in BinScatter::ALL.iter().flat_map(|&b| [(b, false), (b, true)]) {
            for zero_workgroup_memory in [true, false] {
                let tuning =
                    GpuTuning { bin_scatter, zero_workgroup_memory, old_cell_from_offsets, ..GpuTuning::default() };
                let (mut trajs, st, jumps) = gpu_bin_after_flight_with_jumps(&s, a.clone(), tau, tuning);
                for (k, t) in trajs.iter_mut().enumerate() {
                    let n = t.state.particles.len();
                    let mut scratch = t.state.particles.same_shape();
                    let mut counts = vec![0; cpu::counts_len(s.domain.cells() as usize)];
                    let mut layer = vec![0; n];
                    let cpu_jumps = cpu::bin(
                        &mut t.state.particles,
                        &mut scratch,
                        &mut t.state.offsets,
                        &mut counts,
                        &mut layer,
                        s.domain.slabs().unwrap(),
                    );
                    let what = format!("trajectory {k}, flight {tau}, {tuning:?}");
                    assert_eq!(t.state.offsets, st.offsets[k], "layer offsets of {what}");
                    // The old layer from the last bin's offsets: the CPU's multi-layer count.
                    assert_eq!(cpu_jumps, jumps[k], "multi-layer moves of {what}");
                    assert!(tau < 1.0 || cpu_jumps > 100, "{cpu_jumps} multi-layer moves in {what}");
                    // The scatter only moves f32 values: identical order means identical data.
                    let g = &st.particles[k];
                    let wrong = (0..n)
                        .filter(|&i| (t.state.particles.x[i], t.state.particles.vx[i]) != (g.x[i], g.vx[i]))
                        .count();
                    assert_eq!(wrong, 0, "{wrong} of {n} particles out of the CPU order in {what}");
                }
            }
        }
    }
}

/// One collide stage on both engines from the same snapshot; the CPU runs
/// layer by layer so that every layer's tallies can be compared. Returns the
/// collisions and g_max raises counted.
fn collide_parity(a: wgpu::Adapter, gmax: Option<f64>, step: u64, tuning: GpuTuning) -> (u64, u64) {
    collide_parity_of(LAYERED, a, gmax, step, tuning)
}

/// The same for the scene `text`; rough spheres' spins and rotational
/// losses are compared as well.
fn collide_parity_of(text: &str, a: wgpu::Adapter, gmax: Option<f64>, step: u64, tuning: GpuTuning) -> (u64, u64) {
    let s = setup(text);
    let (mut trajs, mut g) = twins_tuned(&s, a, gmax, tuning);
    g.run_stage(Stage::Collide, step, 0.0).unwrap();
    let st = g.state().unwrap();
    let (mut total, mut raises) = (0u64, 0u64);
    for (k, t) in trajs.iter_mut().enumerate() {
        let prm = CollideParams::new(&s, step as u32, k as u32);
        let p = &mut t.state.particles;
        for l in 0..s.domain.cells() as usize {
            let (lo, hi) = (t.state.offsets[l] as usize, t.state.offsets[l + 1] as usize);
            let mut c = granwgpu::state::Counters::default();
            let layer = p.cell(lo, hi);
            let (gm, rem) = (&mut t.state.gmax[l], &mut t.state.remainder[l]);
            match s.physics.dimension {
                Dimension::Three => cpu::collide_cell::<_, 3>(layer, l as u32, gm, rem, &prm, &mut c),
                Dimension::Two => cpu::collide_cell::<_, 2>(layer, l as u32, gm, rem, &prm, &mut c),
            }
            .unwrap();
            assert_eq!(c.collisions, st.collisions[k][l] as u64, "collisions in trajectory {k}, layer {l}");
            assert!((c.loss - st.loss[k][l] as f64).abs() < 1e-5, "loss in trajectory {k}, layer {l}");
            if s.physics.roughness.is_some() {
                let d = (c.rot_loss - st.rot_loss[k][l] as f64).abs();
                assert!(
                    d < 1e-5,
                    "rotational loss in trajectory {k}, layer {l}: {} vs {}",
                    c.rot_loss,
                    st.rot_loss[k][l]
                );
            }
            assert!((t.state.remainder[l] - st.remainder[k][l] as f64).abs() < 1e-4, "remainder, {k}, {l}");
            assert!((t.state.gmax[l] - st.gmax[k][l] as f64).abs() < 1e-5, "g_max, {k}, {l}");
            total += c.collisions;
            raises += c.gmax_raises;
        }
        assert_velocities_close(p, &st.particles[k], 1e-5, "collide");
        assert_spins_close(p, &st.particles[k], 1e-5, "collide");
    }
    (total, raises)
}

fn assert_spins_close(cpu: &Particles, gpu: &Particles, tol: f64, what: &str) {
    assert_eq!(cpu.sx.len(), gpu.sx.len(), "{what}: spins stored on one engine only");
    for (c, g, name) in [(&cpu.sx, &gpu.sx, "sx"), (&cpu.sy, &gpu.sy, "sy"), (&cpu.sz, &gpu.sz, "sz")] {
        let d = max_diff(c, g);
        assert!(d < tol, "{what}: max |Δ{name}| = {d:e} (tolerance {tol:e})");
    }
}

#[test]
fn collide_matches_cpu() {
    let Some(a) = adapter() else { return };
    for zero_workgroup_memory in [true, false] {
        let tuning = GpuTuning { zero_workgroup_memory, ..GpuTuning::default() };
        let (total, _) = collide_parity(a.clone(), None, 7, tuning);
        assert!(total > 20, "too few collisions ({total}) for the comparison to mean anything");
    }
}

/// Fewer particles held in workgroup memory (GRANWGPU_COLLIDE_LOCAL) and
/// several cells per workgroup (GRANWGPU_COLLIDE_CELLS; 25 layers, so the
/// last workgroup has spare cells): cells within the local size and beyond
/// it (updated in storage), smooth and rough, collide as the CPU does,
/// counts exactly. A combination beyond the adapter's workgroup memory is
/// refused by name.
#[test]
fn collide_local_and_cells_variants_match_cpu() {
    let Some(a) = adapter() else { return };
    let crowded = LAYERED.replace("particles_per_cell = 50", "particles_per_cell = 200");
    let rough = rough_layered();
    let limit = a.limits().max_compute_workgroup_storage_size;
    for collide_local in gpu::COLLIDE_LOCAL {
        for collide_cells in gpu::COLLIDE_CELLS {
            let tuning = GpuTuning { collide_local, collide_cells, ..GpuTuning::default() };
            for text in [LAYERED, crowded.as_str(), rough.as_str()] {
                let s = setup(text);
                let bytes =
                    gpu::collide_workgroup_bytes(collide_local, collide_cells, s.physics.roughness.is_some(), false);
                if bytes > limit {
                    let e = GpuEngine::with_tuning(&s, &Plan::new(&s), a.clone(), tuning).err().expect("refused");
                    assert!(e.to_string().contains("GRANWGPU_COLLIDE_CELLS"), "{e}");
                    continue;
                }
                let (total, _) = collide_parity_of(text, a.clone(), Some(1.2), 5, tuning);
                assert!(total > 20, "too few collisions ({total})");
            }
        }
    }
}

/// A g_max far too low: raises, owed collisions and the rescaled candidate
/// count match the CPU exactly in count.
#[test]
fn collide_with_gmax_raises_matches_cpu() {
    let Some(a) = adapter() else { return };
    let (_, raises) = collide_parity(a, Some(1.2), 3, GpuTuning::default());
    assert!(raises > 10, "too few g_max raises ({raises}) to test them");
}

/// A layer whose g_max raise would owe an absurd number of candidates (g_max
/// 10⁻⁹ with a candidate carried over): the CPU twin returns `Diverged`; the
/// GPU stops the layer and poisons it, so its next sample is an error that
/// says the run diverged, never a silently wrong count.
#[test]
fn diverged_layer_is_an_error_on_both_engines() {
    let Some(a) = adapter() else { return };
    let s = setup(LAYERED);
    let (mut trajs, mut g) = twins(&s, a.clone());
    for t in &mut trajs {
        t.state.gmax.iter_mut().for_each(|x| *x = 1e-9);
        t.state.remainder.iter_mut().for_each(|x| *x = 1.5);
    }
    let start: Vec<_> = trajs.iter().map(|t| t.state.clone()).collect();
    g.load(&start).unwrap();
    g.run_stage(Stage::Collide, 0, 0.0).unwrap();
    let e = g.sample().unwrap_err().to_string();
    let prm = CollideParams::new(&s, 0, 0);
    let t = &mut trajs[0];
    let cpu =
        cpu::collide(&mut t.state.particles, &t.state.offsets, &mut t.state.gmax, &mut t.state.remainder, &prm, false);
    let c = cpu.unwrap_err().to_string();
    assert!(c.contains("diverged") && c.contains("trajectory 0, cell 0"), "{c}");
    assert!(e.contains("diverged") && e.contains("trajectory 0, cell 0"), "{e}");
    // Whole steps: the same error whether the next stream and count ran in
    // the diverged collide or not (its poisoned velocity binned as the
    // scatter bins it).
    let three_steps = |tuning: GpuTuning| {
        let (_, mut g) = twins_tuned(&s, a.clone(), None, tuning);
        g.load(&start).unwrap();
        g.advance(3).unwrap();
        g.sample().unwrap_err().to_string()
    };
    let passes = three_steps(GpuTuning::default());
    assert!(passes.contains("diverged"), "{passes}");
    assert_eq!(passes, three_steps(GpuTuning { stream_in_collide: true, ..GpuTuning::default() }));
}

#[test]
fn recentre_and_sample_match_cpu() {
    let Some(a) = adapter() else { return };
    let s = setup(LAYERED);
    let plan = Plan::new(&s);
    let (mut trajs, _) = twins(&s, a.clone());
    for t in &mut trajs {
        t.state.particles.vy.iter_mut().for_each(|v| *v += 0.25);
        f32_round(&mut t.state.particles);
    }
    let mut g = GpuEngine::new(&s, &plan, a).unwrap();
    g.load(&trajs.iter().map(|t| t.state.clone()).collect::<Vec<_>>()).unwrap();
    g.run_stage(Stage::Recentre, 0, 0.0).unwrap();
    let st = g.state().unwrap();
    for (t, gp) in trajs.iter_mut().zip(&st.particles) {
        cpu::recentre(&mut t.state.particles);
        assert_velocities_close(&t.state.particles, gp, 1e-6, "recentre");
        let p: f64 = gp.vy.iter().sum();
        assert!(p.abs() / (gp.len() as f64) < 1e-6, "GPU momentum after recentre: {p:e}");
    }
    let mut spec = plan.sample;
    spec.cell_sums = true;
    let gs = g.sample().unwrap();
    for (t, gsm) in trajs.iter().zip(&gs) {
        let c = cpu::sample(&t.state.particles, &t.state.offsets, &spec);
        let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-300);
        assert!(rel(c.energy, gsm.energy) < 1e-5, "energy {} vs {}", c.energy, gsm.energy);
        assert!(rel(c.c2, gsm.c2) < 1e-5, "c2 {} vs {}", c.c2, gsm.c2);
        assert!(rel(c.c4, gsm.c4) < 1e-5, "c4 {} vs {}", c.c4, gsm.c4);
        for (lc, lg) in c.cells.iter().zip(&gsm.cells) {
            assert_eq!(lc.count, lg.count);
            assert!(rel(lc.kinetic, lg.kinetic) < 1e-5);
            assert!(max_diff(&lc.momentum, &lg.momentum) < 1e-4);
        }
    }
}

/// A few whole steps: the same particles up to f32 round-off, with the
/// default kernels and with the non-default variants.
#[test]
fn a_few_steps_match_cpu() {
    let Some(a) = adapter() else { return };
    let s = setup(LAYERED);
    let variants = [
        GpuTuning::default(),
        GpuTuning { bin_scatter: BinScatter::Sorted, zero_workgroup_memory: false, ..GpuTuning::default() },
        GpuTuning { bin_scatter: BinScatter::Scan, ..GpuTuning::default() },
        GpuTuning { shader_checks: false, ..GpuTuning::default() },
        GpuTuning { fuse_stream: true, ..GpuTuning::default() },
        GpuTuning { collide_cells: 2, collide_local: 128, ..GpuTuning::default() },
        GpuTuning { old_cell_from_offsets: true, fuse_stream: true, ..GpuTuning::default() },
    ];
    for tuning in variants {
        steps_agree(&s, a.clone(), tuning, 4, &format!("four steps, {tuning:?}"));
    }
}

/// The Philox rounds by a 64-bit multiply give the very bits of the 16-bit
/// limbs: ten whole steps of the layered scene (with g_max raises, owed
/// collisions, and rough spheres' spins) are the same particles, bit for
/// bit. An adapter without shader-int64 refuses the variant by name.
#[test]
fn int64_philox_gives_the_same_bits() {
    let Some(a) = adapter() else { return };
    let int64 = GpuTuning { philox: PhiloxMultiply::Int64, ..GpuTuning::default() };
    if !a.features().contains(wgpu::Features::SHADER_INT64) {
        let s = setup(LAYERED);
        let e = GpuEngine::with_tuning(&s, &Plan::new(&s), a, int64).err().expect("refused");
        assert!(e.to_string().contains("shader-int64"), "{e}");
        return;
    }
    for text in [LAYERED.to_string(), rough_layered()] {
        let s = setup(&text);
        let run = |tuning: GpuTuning| {
            let (_, mut g) = twins_tuned(&s, a.clone(), Some(1.5), tuning);
            g.advance(10).unwrap();
            g.state().unwrap()
        };
        let (limbs, wide) = (run(GpuTuning::default()), run(int64));
        assert_same_state(&limbs, &wide, "int64 Philox against the limbs");
        assert!(limbs.collisions.iter().flatten().sum::<u32>() > 100);
    }
}

/// Collide's lanes deciding accept/reject and colliding the disjoint pairs
/// at once (GRANWGPU_COLLIDE_LANES) give the bits of the serial walk: one
/// collide stage with g_max too low (raises, owed collisions) and as it
/// is, and ten whole steps; smooth and rough; cells within the local size
/// and beyond it (serial there), one and two cells per workgroup. The
/// counts match the CPU too.
#[test]
fn collide_lanes_give_the_bits_of_the_serial_walk() {
    let Some(a) = adapter() else { return };
    let crowded = LAYERED.replace("particles_per_cell = 50", "particles_per_cell = 200");
    for text in [LAYERED.to_string(), crowded, rough_layered()] {
        let s = setup(&text);
        for base in [GpuTuning::default(), GpuTuning { collide_local: 128, collide_cells: 2, ..GpuTuning::default() }] {
            let lanes = GpuTuning { collide_lanes: true, ..base };
            for gmax in [Some(1.2), None] {
                let stage = |tuning: GpuTuning| {
                    let (_, mut g) = twins_tuned(&s, a.clone(), gmax, tuning);
                    g.run_stage(Stage::Collide, 7, 0.0).unwrap();
                    g.state().unwrap()
                };
                let (w, l) = (stage(base), stage(lanes));
                assert_same_state(&w, &l, &format!("one collide stage, g_max {gmax:?}, {lanes:?}"));
                assert!(w.collisions.iter().flatten().sum::<u32>() > 20);
            }
            let steps = |tuning: GpuTuning| {
                let (_, mut g) = twins_tuned(&s, a.clone(), None, tuning);
                g.advance(10).unwrap();
                g.state().unwrap()
            };
            assert_same_state(&steps(base), &steps(lanes), &format!("ten steps, {lanes:?}"));
        }
    }
    let lanes = GpuTuning { collide_lanes: true, ..GpuTuning::default() };
    let (_, raises) = collide_parity(a.clone(), Some(1.2), 3, lanes);
    assert!(raises > 10, "too few g_max raises ({raises})");
    let (total, _) = collide_parity_of(&rough_layered(), a, None, 5, lanes);
    assert!(total > 20, "too few collisions ({total})");
}

/// The sample added up per trajectory on the device (GRANWGPU_SAMPLE_REDUCE)
/// gives the default's samples within f32 round-off, and sums as exact as
/// f64 ones: its total momentum is the f64 sum of the device's velocities
/// to 10⁻¹⁰ (the cells' f32 sums are not); the counts are exact. Smooth
/// (Strang: a half stream before the sample), rough, and one cell; a
/// scene with profiles keeps the per-cell sums (the variant does not apply).
#[test]
fn a_sample_reduced_on_the_device_agrees_and_sums_exactly() {
    let Some(a) = adapter() else { return };
    let strang = LAYERED.replace("splitting = \"lie\"", "splitting = \"strang\"");
    let one_cell = "version = 1\n[system]\nalpha = 0.8\n[geometry]\nkind = \"homogeneous\"\nparticles = 3000\n[run]\ntrajectories = 3\nseed = 4\n";
    let reduce = GpuTuning { reduce_sample: true, ..GpuTuning::default() };
    for text in [strang.as_str(), &rough_layered(), one_cell] {
        let s = setup(text);
        let run = |tuning: GpuTuning| {
            let (_, mut g) = twins_tuned(&s, a.clone(), Some(1.5), tuning);
            g.advance(7).unwrap();
            let out = g.sample().unwrap();
            (g.name(), out, g.state().unwrap())
        };
        let ((dn, d, _), (rn, r, state)) = (run(GpuTuning::default()), run(reduce));
        assert!(!dn.contains("reduced") && rn.contains("sample reduced on the device"), "{rn}");
        // Tolerances: 5 × the largest relative differences measured on these
        // three scenes (energy and Σc² 3.7e-8, Σc⁴ 7.6e-8, spins 1.7e-8; the
        // losses and time integrals came out exact: the cells' f32 losses
        // add up exactly in either sum).
        for (j, (x, y)) in d.iter().zip(&r).enumerate() {
            let rel = |p: f64, q: f64| (p - q).abs() / p.abs().max(1e-30);
            assert!(rel(x.energy, y.energy) < 2e-7, "energy {} vs {}", x.energy, y.energy);
            assert!(rel(x.c4, y.c4) < 4e-7 && rel(x.c2, y.c2) < 2e-7);
            assert!(rel(x.counters.loss, y.counters.loss) < 1e-12);
            assert!(rel(x.counters.energy_time, y.counters.energy_time) < 1e-12);
            assert_eq!(
                (x.counters.collisions, x.counters.gmax_raises),
                (y.counters.collisions, y.counters.gmax_raises)
            );
            assert_eq!(x.counters.multi_layer_crossings, y.counters.multi_layer_crossings);
            assert!(x.counters.collisions > 100 && x.counters.gmax_raises > 0, "{:?}", x.counters);
            if s.physics.roughness.is_some() {
                assert!(rel(x.spin.s2, y.spin.s2) < 1e-7 && rel(x.spin.c2s2, y.spin.c2s2) < 1e-7);
                assert!(rel(x.counters.rot_loss, y.counters.rot_loss) < 1e-12);
            }
            let p = &state.particles[j];
            let exact: [f64; 3] = [p.vx.iter().sum(), p.vy.iter().sum(), p.vz.iter().sum()];
            for (c, (got, want)) in y.momentum.iter().zip(exact).enumerate() {
                assert!((got - want).abs() < 1e-10, "reduced P_{c} {got} vs {want}");
            }
        }
        let off = d.iter().zip(&state.particles).any(|(x, p)| (x.momentum[0] - p.vx.iter().sum::<f64>()).abs() > 1e-10);
        assert!(off, "the cells' f32 sums were exact too: the test tells nothing");
    }
    let profiled = setup(&format!("{LAYERED}[observe]\nprofiles = true\n"));
    let (_, g) = twins_tuned(&profiled, a, None, reduce);
    assert!(!g.name().contains("reduced"), "{}", g.name());
}

/// With the sample reduced on the device, a diverged cell is still named:
/// only cell 3 of trajectory 1 gets an absurd candidate count.
#[test]
fn a_diverged_cell_is_named_with_the_sample_reduced() {
    let Some(a) = adapter() else { return };
    let s = setup(LAYERED);
    for tuning in [GpuTuning::default(), GpuTuning { reduce_sample: true, ..GpuTuning::default() }] {
        let (mut trajs, mut g) = twins_tuned(&s, a.clone(), None, tuning);
        (trajs[1].state.gmax[3], trajs[1].state.remainder[3]) = (1e-9, 1.5);
        g.load(&trajs.iter().map(|t| t.state.clone()).collect::<Vec<_>>()).unwrap();
        g.run_stage(Stage::Collide, 0, 0.0).unwrap();
        let e = g.sample().unwrap_err().to_string();
        assert!(e.contains("diverged") && e.contains("trajectory 1, cell 3"), "{tuning:?}: {e}");
    }
}

/// The stream fused into bin (GRANWGPU_FUSE_STREAM) moves and grows the
/// particles with the stream kernel's own code: ten steps, Lie and Strang
/// (whose half streams before a sample stay a stream pass), give the
/// particles, layers and counts of the stream pass bit for bit on lavapipe
/// (a GPU that contracted the flight's multiply-add differently in the two
/// kernels could move a particle across a layer edge: a flip, not a bug).
#[test]
fn fused_stream_gives_the_bits_of_the_stream_pass() {
    let Some(a) = adapter() else { return };
    let strang = LAYERED.replace("splitting = \"lie\"", "splitting = \"strang\"");
    for text in [LAYERED, strang.as_str()] {
        let s = setup(text);
        let run = |tuning: GpuTuning| {
            let (_, mut g) = twins_tuned(&s, a.clone(), None, tuning);
            g.advance(6).unwrap();
            g.sample().unwrap();
            g.advance(4).unwrap();
            g.state().unwrap()
        };
        let (pass, fused) = (run(GpuTuning::default()), run(GpuTuning { fuse_stream: true, ..GpuTuning::default() }));
        assert_same_state(&pass, &fused, "the stream fused into bin against its pass");
        assert!(pass.collisions.iter().flatten().sum::<u32>() > 50);
    }
}

/// GRANWGPU_STREAM_IN_COLLIDE: a step's stream and its bin's count done
/// in the previous step's collide (STREAM_NEXT, then BIN_COUNTED) give the
/// bits of the stream pass and the bin's own count: the particles, offsets
/// and tallies, and every sample (its multi-layer moves, which that collide
/// counts, included). Lie and Strang (the half stream before a sample stays
/// a pass), a recentre inside the intervals, beside the fused stream and
/// the old cells from the offsets (the 64-byte path), a time step long
/// enough for multi-layer moves, cells beyond collide's local memory (done
/// in storage), and a trajectory binned in parts (the counts then in the
/// global cursors themselves).
#[test]
fn stream_and_count_in_collide_give_the_bits_of_the_stream_pass() {
    let Some(a) = adapter() else { return };
    let strang = LAYERED.replace("splitting = \"lie\"", "splitting = \"strang\"");
    let recentred = strang.replace("[dynamics]", "[dynamics]\nrecentre_every = 3");
    let long = LAYERED
        .replace("[dynamics]", "[dynamics]\ntime_step = 0.004")
        .replace("layer_width = 0.04", "layer_width = 0.01")
        .replace("particles_per_cell = 50", "particles_per_cell = 100")
        .replace("trajectories = 3", "trajectories = 6");
    let dense = LAYERED.replace("particles_per_cell = 50", "particles_per_cell = 200");
    let parts = LAYERED
        .replace("particles_per_cell = 50", "particles_per_cell = 1400")
        .replace("trajectories = 3", "trajectories = 1");
    let base = GpuTuning::default();
    let fused = GpuTuning { fuse_stream: true, old_cell_from_offsets: true, ..base };
    let storage = GpuTuning { collide_local: 128, ..base };
    let cases = [
        (LAYERED, base),
        (strang.as_str(), base),
        (recentred.as_str(), fused),
        (long.as_str(), fused),
        (dense.as_str(), storage),
        (parts.as_str(), base),
    ];
    for (text, tuning) in cases {
        let s = setup(text);
        let run = |tuning: GpuTuning| {
            let (_, mut g) = twins_tuned(&s, a.clone(), None, tuning);
            g.advance(6).unwrap();
            let first = g.sample_then_advance(5).unwrap();
            let second = g.sample().unwrap();
            g.advance(4).unwrap();
            let third = g.sample().unwrap();
            let all: Vec<_> = [first, second, third].into_iter().flatten().collect();
            let crossings: u64 = all.iter().map(|x| x.counters.multi_layer_crossings).sum();
            let samples: Vec<String> = all.iter().map(|x| format!("{x:?}")).collect();
            (samples, g.state().unwrap(), g.traffic_paths().unwrap().streamed_in_collide, crossings)
        };
        let (old, new) = (run(tuning), run(GpuTuning { stream_in_collide: true, ..tuning }));
        let what = format!("{} particles per trajectory, {:?}", s.physics.particles, tuning);
        if let Some(k) = (0..old.0.len()).find(|&k| old.0[k] != new.0[k]) {
            panic!("sample {k} (of 3 x trajectories) differs, {what}:\n{}\n{}", old.0[k], new.0[k]);
        }
        assert_same_state(&old.1, &new.1, &format!("the stream and count in collide against their passes, {what}"));
        // Every step but the first of each advance and those after a recentre.
        let r = Plan::new(&s).recentre_every;
        let expected: usize = [(0, 6), (6, 11), (11, 15)]
            .iter()
            .map(|&(a, b)| (a + 1..b).filter(|step| r == 0 || step % r != 0).count())
            .sum();
        assert_eq!((old.2, new.2), (0, expected as u64), "steps streamed in collide, {what}");
        for x in &old.0 {
            assert!(x.contains("collisions: ") && !x.contains("collisions: 0,"), "{what}: {x}");
        }
        if text == long {
            assert!(old.3 >= 10, "{} multi-layer moves, {what}", old.3);
        }
    }
    let s = setup(&parts);
    assert!(gpu::resources::bin_parts(&s).len() > 3, "{} particles in one bin dispatch", s.physics.particles);
}

/// A sample taken with the next interval begun before its numbers are
/// back (`sample_then_advance`, the default) is bitwise the sample taken
/// first and the interval after it (GRANWGPU_OVERLAP_SAMPLE=0): its sums,
/// its tallies and the time integrals of the interval it closes (6 steps
/// here, not the 4 begun), and the state after both; Lie and Strang (a half
/// stream before each sample), smooth and rough.
#[test]
fn a_sample_overlapped_with_the_next_interval_is_bitwise_the_sample_then_the_interval() {
    let Some(a) = adapter() else { return };
    let strang = LAYERED.replace("splitting = \"lie\"", "splitting = \"strang\"");
    for text in [LAYERED.to_string(), strang, rough_layered()] {
        let s = setup(&text);
        let run = |overlap: bool| {
            let tuning = GpuTuning { overlap_sample: overlap, ..GpuTuning::default() };
            let (_, mut g) = twins_tuned(&s, a.clone(), None, tuning);
            g.advance(6).unwrap();
            let first = g.sample_then_advance(4).unwrap();
            let second = g.sample_then_advance(3).unwrap();
            let third = g.sample().unwrap();
            (format!("{first:?}"), format!("{second:?}"), format!("{third:?}"), g.state().unwrap())
        };
        let (o, w) = (run(true), run(false));
        assert_eq!((&o.0, &o.1, &o.2), (&w.0, &w.1, &w.2));
        assert!(o.0.contains("collisions: ") && !o.0.contains("collisions: 0,"), "{}", o.0);
        assert_same_state(&o.3, &w.3, "the state after overlapped samples");
    }
}

/// A GPU run whose samples overlap the next interval: its watch sees every
/// sample's step in order (not the step the engine has reached), and the
/// run advanced a few samples at a time (each call's last sample not
/// overlapped) is bitwise the run done in one go.
#[test]
fn an_overlapped_gpu_run_watched_and_advanced_in_pieces_is_the_run_in_one_go() {
    let Some(a) = adapter() else { return };
    let name = a.get_info().name;
    let text = "version = 1
[system]
alpha = 0.85
[geometry]
kind = \"layers\"
length = 1.2
particles_per_cell = 40
[run]
trajectories = 2
seed = 5
equilibrate = { steps = 100 }
sample = { steps = 400 }
[observe]
every = 20
profiles = true
";
    let log = std::sync::Arc::new(common::Log::default());
    let opts = RunOptions { watch: Some(log.clone()), ..RunOptions::default() };
    let whole = Simulation::with_adapter(setup(text), Backend::Auto, Some(&name)).unwrap().run(&opts).unwrap();
    assert_eq!(log.0.lock().unwrap().0, (1..=25).map(|k| 20 * k).collect::<Vec<u64>>());
    let mut sim = Simulation::with_adapter(setup(text), Backend::Auto, Some(&name)).unwrap();
    assert_eq!(sim.advance(3).unwrap().step, 60);
    while !sim.is_finished() {
        let before = sim.step_count();
        let p = sim.advance(4).unwrap();
        assert_eq!((p.step, sim.step_count()), ((before + 80).min(500), (before + 80).min(500)));
    }
    let json = |r: &granwgpu::observe::Results| serde_json::to_string(r).unwrap();
    assert_eq!(json(&sim.outcome().results), json(&whole.results));
}

/// The layered scene with rough spheres (steady: the stream grows spins).
fn rough_layered() -> String {
    LAYERED.replace("alpha = 0.8\n", "alpha = 0.8\nroughness = { beta = 0.3, inertia = 0.4 }\n")
}

/// The layered scene in real time with the white-noise thermostat.
fn kicked_layered() -> String {
    LAYERED.replace(
        "splitting = \"lie\"\n",
        "splitting = \"lie\"\nrepresentation = \"cooling\"\nthermostat = { kind = \"white-noise\", strength = 0.2 }\n",
    )
}

/// Rough spheres stage by stage: the stream grows the spins with the
/// velocities, the bin stage carries them with their particles, the rough
/// collide stage changes them (and counts the rotational loss) as the CPU
/// twin does, and the sample reduces their moments.
#[test]
fn rough_stages_match_cpu() {
    let Some(a) = adapter() else { return };
    let text = rough_layered();
    let s = setup(&text);
    assert!(s.physics.roughness.is_some());
    // stream
    let (mut trajs, mut g) = twins(&s, a.clone());
    g.run_stage(Stage::Stream, 0, 0.03).unwrap();
    let st = g.state().unwrap();
    for (t, gp) in trajs.iter_mut().zip(&st.particles) {
        cpu::stream(&mut t.state.particles, Plan::new(&s).stream.unwrap(), 0.03, s.dynamics.gamma, &s.domain);
        assert_velocities_close(&t.state.particles, gp, 1e-6, "rough stream");
        assert_spins_close(&t.state.particles, gp, 1e-6, "rough stream");
    }
    // bin, after a flight on the CPU
    let (mut trajs, st) = gpu_bin_after_flight(&s, a.clone(), 0.2, GpuTuning::default());
    for (k, t) in trajs.iter_mut().enumerate() {
        let n = t.state.particles.len();
        let (mut scratch, mut counts, mut layer) =
            (t.state.particles.same_shape(), vec![0; cpu::counts_len(s.domain.cells() as usize)], vec![0; n]);
        let st_off = &mut t.state.offsets;
        cpu::bin(&mut t.state.particles, &mut scratch, st_off, &mut counts, &mut layer, s.domain.slabs().unwrap());
        assert_eq!(t.state.offsets, st.offsets[k]);
        assert_eq!(t.state.particles.sx, st.particles[k].sx, "spins out of order after bin, trajectory {k}");
        assert_eq!(t.state.particles.sz, st.particles[k].sz);
    }
    // collide, with and without g_max raises
    let (total, _) = collide_parity_of(&text, a.clone(), None, 5, GpuTuning::default());
    assert!(total > 20, "{total} collisions");
    let (_, raises) = collide_parity_of(&text, a.clone(), Some(1.2), 2, GpuTuning::default());
    assert!(raises > 10, "{raises} raises");
    // Layers beyond the kernel's spin cache (256): spins updated in storage.
    let big = text.replace("particles_per_cell = 50", "particles_per_cell = 300");
    let (total, _) = collide_parity_of(&big, a.clone(), None, 4, GpuTuning::default());
    assert!(total > 200, "{total} collisions");
    // sample
    let (trajs, mut g) = twins(&s, a.clone());
    let spec = Plan::new(&s).sample;
    for (t, gsm) in trajs.iter().zip(&g.sample().unwrap()) {
        let c = cpu::sample(&t.state.particles, &t.state.offsets, &spec);
        let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-300);
        assert!(rel(c.spin.s2, gsm.spin.s2) < 1e-5, "s2 {} vs {}", c.spin.s2, gsm.spin.s2);
        assert!(rel(c.spin.s4, gsm.spin.s4) < 1e-5, "s4 {} vs {}", c.spin.s4, gsm.spin.s4);
        // The GPU takes c = w (W ≈ 0 after the initial recentre).
        assert!(rel(c.spin.c2s2, gsm.spin.c2s2) < 1e-4, "c2s2 {} vs {}", c.spin.c2s2, gsm.spin.c2s2);
    }
    // and a few whole steps
    steps_agree(&s, a, GpuTuning::default(), 4, "four rough steps");
}

/// The kicked stream: the thermostat's kicks are the CPU mirror's
/// (`Normals::BoxMuller`: same Philox words, Box–Muller in f32 against
/// f64), for a step's stream (block 0) and through a sample's half stream
/// (block 1).
#[test]
fn kicked_stream_matches_cpu() {
    let Some(a) = adapter() else { return };
    let s = setup(&kicked_layered());
    let plan = Plan::new(&s);
    assert!(plan.stream.unwrap().kicks);
    let (mut trajs, mut g) = twins(&s, a.clone());
    let tau = 0.01;
    g.run_stage(Stage::Stream, 9, tau).unwrap();
    let st = g.state().unwrap();
    for (k, (t, gp)) in trajs.iter_mut().zip(&st.particles).enumerate() {
        let p = &mut t.state.particles;
        assert!(cpu_kicked_stream(p, &s, k, tau).abs() > 0.0);
        assert_velocities_close(p, gp, 2e-6, "kicked stream");
    }
    // Whole steps with Strang half kicks and the sample's synchronising one.
    kicked_steps_agree(&kicked_layered(), a, "three kicked steps and a sample");
}

/// The CPU twin of one GPU stream stage of [`kicked_layered`]'s strength
/// (0.2) at step 9 with the kernel's normals (`Normals::BoxMuller`, block 0)
/// for trajectory `traj`; returns the energy the kicks added.
fn cpu_kicked_stream(p: &mut Particles, s: &Setup, traj: usize, tau: f64) -> f64 {
    cpu::stream(p, Plan::new(s).stream.unwrap(), tau, 0.0, &s.domain);
    let normals = Normals::BoxMuller;
    let kick =
        cpu::Kick { seed: s.execution.seed, step: 9, traj: traj as u32, block: 0, sd: (0.2f64 * tau).sqrt(), normals };
    cpu::kick(p, &kick)
}

/// Three whole Strang steps of the scene `text` (Lie in it replaced) with
/// the kicks and a sample on both engines: velocities and the sample's
/// energy agree to f32 round-off.
fn kicked_steps_agree(text: &str, a: wgpu::Adapter, what: &str) {
    let s = setup(&text.replace("splitting = \"lie\"\n", ""));
    let plan = Plan { kick_normals: Normals::BoxMuller, ..Plan::new(&s) };
    let (mut trajs, mut g) = twins(&s, a);
    g.advance(3).unwrap();
    let gs = g.sample().unwrap();
    let st = g.state().unwrap();
    for ((t, gp), gsm) in trajs.iter_mut().zip(&st.particles).zip(&gs) {
        for k in 0..3 {
            t.step(&plan, &s, k, false).unwrap();
        }
        let c = t.sample(&plan, &s, 3);
        assert_velocities_close(&t.state.particles, gp, 1e-4, what);
        assert!((c.energy - gsm.energy).abs() < 1e-4 * c.energy, "{what}: energy {} vs {}", c.energy, gsm.energy);
    }
}

/// Hard disks' kicks (DISKS in the stream pipeline): w_x and w_y get the
/// CPU mirror's two normals and w_z, which disks do not store, stays 0 — a
/// kicked w_z would show in the sample's energy, which agrees with the
/// CPU's; then three whole Strang steps with a sample agree too.
#[test]
fn kicked_disks_match_cpu() {
    let Some(a) = adapter() else { return };
    let text = kicked_layered().replace("alpha = 0.8\n", "alpha = 0.8\ndimension = 2\n");
    let s = setup(&text);
    assert_eq!(s.physics.dimension, Dimension::Two);
    let sample = Plan::new(&s).sample;
    let (mut trajs, mut g) = twins(&s, a.clone());
    let tau = 0.01;
    g.run_stage(Stage::Stream, 9, tau).unwrap();
    let st = g.state().unwrap();
    let gs = g.sample().unwrap();
    for (k, ((t, gp), gsm)) in trajs.iter_mut().zip(&st.particles).zip(&gs).enumerate() {
        let p = &mut t.state.particles;
        assert!(cpu_kicked_stream(p, &s, k, tau) > 0.0 && p.vz.is_empty() && gp.vz.is_empty());
        assert_velocities_close(p, gp, 2e-6, "kicked disk stream");
        let c = cpu::sample(p, &t.state.offsets, &sample);
        assert!((c.energy - gsm.energy).abs() < 1e-5 * c.energy, "energy {} vs {}", c.energy, gsm.energy);
    }
    kicked_steps_agree(&text, a, "three kicked disk steps and a sample");
}

/// A small box (5 × 4 × 3 cells of 0.2): its bin cursors fit workgroup memory.
const BOX: &str = "version = 1
[system]
alpha = 0.8
[geometry]
kind = \"box\"
cells = [5, 4, 3]
lengths = [1.0, 0.8, 0.6]
particles_per_cell = 30
[dynamics]
splitting = \"lie\"
[run]
trajectories = 2
seed = 23
";

/// A box of 16 × 16 × 9 = 2304 cells, more than the bin kernel's
/// workgroup memory holds ([`gpu::MAX_CELLS`]): cursors in global memory.
fn big_box() -> String {
    BOX.replace("cells = [5, 4, 3]", "cells = [16, 16, 9]")
        .replace("lengths = [1.0, 0.8, 0.6]", "lengths = [3.2, 3.2, 1.8]")
        .replace("particles_per_cell = 30", "particles_per_cell = 8")
}

/// The largest periodic distance between the positions of two particle arrays.
fn max_position_diff(c: &Particles, g: &Particles, lengths: [f64; 3]) -> f64 {
    [(&c.x, &g.x, lengths[0]), (&c.y, &g.y, lengths[1]), (&c.z, &g.z, lengths[2])]
        .into_iter()
        .flat_map(|(a, b, l)| {
            assert_eq!(a.len(), b.len(), "position arrays of different lengths");
            a.iter().zip(b).map(move |(x, y)| {
                let d = (x - y).abs();
                d.min(l - d)
            })
        })
        .fold(0.0, f64::max)
}

/// A box stage by stage, in workgroup-memory and global-memory bin cursors:
/// the stream moves x, y and z as the CPU twin does; bin gives the CPU's
/// offsets and order exactly (every scatter variant, a short and a long
/// flight); collide's counts are the CPU's exactly; the sample's cell sums
/// and a few whole steps agree to f32 round-off.
#[test]
fn box_stages_match_cpu() {
    let Some(a) = adapter() else { return };
    for text in [BOX.to_string(), big_box()] {
        let s = setup(&text);
        let grid = *s.domain.grid().unwrap();
        let m = s.domain.cells() as usize;
        assert_eq!(m > gpu::MAX_CELLS as usize, text.contains("[16, 16, 9]"));
        // stream
        let (mut trajs, mut g) = twins(&s, a.clone());
        g.run_stage(Stage::Stream, 0, 0.03).unwrap();
        let st = g.state().unwrap();
        for (t, gp) in trajs.iter_mut().zip(&st.particles) {
            cpu::stream(&mut t.state.particles, StreamMode::MOVE_AND_GROW, 0.03, s.dynamics.gamma, &s.domain);
            assert_velocities_close(&t.state.particles, gp, 1e-6, "box stream");
            let d = max_position_diff(&t.state.particles, gp, grid.length);
            assert!(d < 1e-6, "box stream ({m} cells): max |Δposition| = {d:e}");
        }
        // bin, after a flight on the CPU, through every scatter variant
        for tau in [0.05, 3.0] {
            for (bin_scatter, old_cell_from_offsets) in BinScatter::ALL.iter().flat_map(|&b| [(b, false), (b, true)]) {
                let tuning = GpuTuning { bin_scatter, old_cell_from_offsets, ..GpuTuning::default() };
                let (mut trajs, st, jumps) = gpu_bin_after_flight_with_jumps(&s, a.clone(), tau, tuning);
                for (k, t) in trajs.iter_mut().enumerate() {
                    let n = t.state.particles.len();
                    let (mut scratch, mut counts, mut cell) =
                        (t.state.particles.same_shape(), vec![0; cpu::counts_len(m)], vec![0; n]);
                    let p = &mut t.state.particles;
                    let cpu_jumps =
                        cpu::bin_box(p, &mut scratch, &mut t.state.offsets, &mut counts, &mut cell, &grid, None, false);
                    let what = format!("trajectory {k} of a box of {m} cells, flight {tau}, {tuning:?}");
                    assert_eq!(t.state.offsets, st.offsets[k], "cell offsets of {what}");
                    assert_eq!(cpu_jumps, jumps[k], "multi-cell moves of {what}");
                    let (c, g) = (&t.state.particles, &st.particles[k]);
                    let wrong =
                        (0..n).filter(|&i| (c.x[i], c.y[i], c.z[i], c.vx[i]) != (g.x[i], g.y[i], g.z[i], g.vx[i]));
                    assert_eq!(wrong.count(), 0, "particles out of the CPU order in {what}");
                }
            }
        }
        // collide, with and without g_max raises
        let (total, _) = collide_parity_of(&text, a.clone(), None, 7, GpuTuning::default());
        assert!(total > 30, "{total} collisions in a box of {m} cells");
        // (denser, so that a low g_max still draws candidates)
        let ppc = |t: &str| {
            t.replace("particles_per_cell = 30", "particles_per_cell = 120")
                .replace("particles_per_cell = 8", "particles_per_cell = 32")
        };
        let (_, raises) = collide_parity_of(&ppc(&text), a.clone(), Some(1.0), 3, GpuTuning::default());
        assert!(raises > 10, "{raises} g_max raises in a box of {m} cells");
        // sample: the cell sums the grid observables are made of
        let (trajs, mut g) = twins(&s, a.clone());
        let mut spec = Plan::new(&s).sample;
        spec.cell_sums = true;
        for (t, gsm) in trajs.iter().zip(&g.sample().unwrap()) {
            let c = cpu::sample(&t.state.particles, &t.state.offsets, &spec);
            assert_eq!(c.cells.len(), gsm.cells.len());
            for (lc, lg) in c.cells.iter().zip(&gsm.cells) {
                assert_eq!(lc.count, lg.count);
                assert!((lc.kinetic - lg.kinetic).abs() < 1e-5 * lc.kinetic.max(1.0));
                assert!(max_diff(&lc.momentum, &lg.momentum) < 1e-4);
            }
        }
        // a few whole steps
        let what = format!("four steps in a box of {m} cells");
        let unchecked = GpuTuning { shader_checks: false, ..GpuTuning::default() };
        steps_agree(&s, a.clone(), unchecked, 4, &format!("{what}, shader runtime checks off"));
        let (trajs, gpu) = steps_agree(&s, a.clone(), GpuTuning::default(), 4, &what);
        for (t, gp) in trajs.iter().zip(&gpu) {
            let d = max_position_diff(&t.state.particles, gp, grid.length);
            assert!(d < 1e-5, "four steps in a box of {m} cells: max |Δposition| = {d:e}");
        }
    }
}

/// Rough spheres in a box: spins follow their particles through the
/// global-cursor bin, and a few whole steps agree.
#[test]
fn rough_box_steps_match_cpu() {
    let Some(a) = adapter() else { return };
    let text = big_box().replace("alpha = 0.8\n", "alpha = 0.8\nroughness = { beta = 0.3, inertia = 0.4 }\n");
    steps_agree(&setup(&text), a, GpuTuning::default(), 3, "three rough steps in a box");
}

/// A planar box of hard disks (6 × 5 cells of 0.3, positions x, y).
const DISK_BOX: &str = "version = 1
[system]
dimension = 2
alpha = 0.8
[geometry]
kind = \"box\"
cells = [6, 5]
lengths = [1.8, 1.5]
particles_per_cell = 30
[dynamics]
splitting = \"lie\"
[run]
trajectories = 3
seed = 21
";

/// Hard disks on the GPU (the DISKS collide pipeline; w_z uploaded as 0):
/// in a strip of layers and in a planar box (held one cell deep, z = 0),
/// one collide stage has the CPU's counts exactly and its velocities to
/// f32 round-off, with and without g_max raises and with the lanes; the
/// bin has the CPU's order exactly; a few whole steps agree, positions
/// too; the state read back stores no v_z (and no z in the box).
#[test]
fn disk_stages_match_cpu() {
    let Some(a) = adapter() else { return };
    let strip = LAYERED.replace("alpha = 0.8\n", "alpha = 0.8\ndimension = 2\n");
    for text in [strip, DISK_BOX.to_string()] {
        let s = setup(&text);
        assert_eq!(s.physics.dimension, Dimension::Two);
        let lanes = GpuTuning { collide_lanes: true, ..GpuTuning::default() };
        for tuning in [GpuTuning::default(), lanes] {
            let (total, _) = collide_parity_of(&text, a.clone(), None, 7, tuning);
            assert!(total > 10, "{total} disk collisions: too few to compare");
            // (denser, so that a low g_max still draws candidates)
            let dense = text.replace("particles_per_cell = 50", "particles_per_cell = 200");
            let (_, raises) = collide_parity_of(
                &dense.replace("particles_per_cell = 30", "particles_per_cell = 200"),
                a.clone(),
                Some(0.5),
                3,
                tuning,
            );
            assert!(raises > 10, "{raises} g_max raises among disks");
        }
        if let Some(grid) = s.domain.grid().copied() {
            let (mut trajs, st) = gpu_bin_after_flight(&s, a.clone(), 0.2, GpuTuning::default());
            for (k, t) in trajs.iter_mut().enumerate() {
                let (n, m) = (t.state.particles.len(), s.domain.cells() as usize);
                let (mut scratch, mut counts, mut cell) =
                    (t.state.particles.same_shape(), vec![0; cpu::counts_len(m)], vec![0; n]);
                let p = &mut t.state.particles;
                cpu::bin_box(p, &mut scratch, &mut t.state.offsets, &mut counts, &mut cell, &grid, None, false);
                assert_eq!(t.state.offsets, st.offsets[k], "cell offsets of disk trajectory {k}");
                assert_eq!((&p.x, &p.y, &p.vx), (&st.particles[k].x, &st.particles[k].y, &st.particles[k].vx));
            }
        }
        let (trajs, gpu) = steps_agree(&s, a.clone(), GpuTuning::default(), 4, "four disk steps");
        for (t, gp) in trajs.iter().zip(&gpu) {
            assert!(gp.vz.is_empty() && gp.z.is_empty() && t.state.particles.vz.is_empty());
            if let Some(grid) = s.domain.grid() {
                let d = max_position_diff(&t.state.particles, gp, grid.length);
                assert!(d < 1e-5, "four disk steps in a planar box: max |Δposition| = {d:e}");
            }
        }
    }
}

/// A box whose cells exceed the adapter's workgroups per dimension (one
/// collide workgroup per cell) is refused before any work, naming the fix.
#[test]
fn a_box_beyond_the_dispatch_limit_is_a_clear_error() {
    let Some(a) = adapter() else { return };
    let side = (a.limits().max_compute_workgroups_per_dimension as f64).sqrt().ceil() as u32 + 1;
    let text = BOX
        .replace("cells = [5, 4, 3]", &format!("cells = [{side}, {side}, 1]"))
        .replace("lengths = [1.0, 0.8, 0.6]", &format!("lengths = [{0}, {0}, 0.2]", 0.2 * side as f64))
        .replace("particles_per_cell = 30", "particles_per_cell = 5");
    let s = setup(&text);
    let e = GpuEngine::new(&s, &Plan::new(&s), a).err().unwrap().to_string();
    assert!(e.contains("cells =") && e.contains("workgroups per dimension") && e.contains("geometry.cells"), "{e}");
}

fn run_both(text: &str) -> (Outcome, Outcome) {
    let a = adapter().unwrap();
    let s = setup(text);
    let mut cpu = Simulation::from_setup(s.clone(), Backend::Cpu).unwrap();
    let c = cpu.run(&RunOptions::default()).unwrap();
    let name = a.get_info().name;
    let mut gpu = Simulation::with_adapter(s, Backend::Auto, Some(&name)).unwrap();
    assert!(gpu.notes().is_empty(), "{:?}", gpu.notes());
    let g = gpu.run(&RunOptions::default()).unwrap();
    (c, g)
}

fn agree(c: &Outcome, g: &Outcome, name: &str) {
    let (a, b) = (c.results.observables[name], g.results.observables[name]);
    let z = (a.mean - b.mean).abs() / (a.stderr.powi(2) + b.stderr.powi(2)).sqrt();
    assert!(z < 3.5, "{name}: cpu {a} vs gpu {b} ({z:.1} sigma)");
}

#[test]
fn whole_runs_agree_homogeneous() {
    if adapter().is_none() {
        return;
    }
    // Spheres, then disks.
    for dimension in [3, 2] {
        let (c, g) = run_both(&format!(
            "version = 1
[system]
dimension = {dimension}
alpha = 0.8
[geometry]
kind = \"homogeneous\"
particles = 1000
[run]
trajectories = 8
seed = 4
equilibrate = {{ collisions_per_particle = 20 }}
sample = {{ collisions_per_particle = 100 }}
"
        ));
        for o in ["energy_per_particle", "a2", "zeta_star", "collision_frequency"] {
            agree(&c, &g, o);
        }
        assert!(g.results.max_momentum < 1e-5, "GPU |P|/(N v_T) = {:e}", g.results.max_momentum);
    }
}

#[test]
fn whole_runs_agree_layered() {
    if adapter().is_none() {
        return;
    }
    let (c, g) = run_both(
        "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length = 2.0
particles_per_cell = 40
[run]
trajectories = 4
seed = 6
equilibrate = { collisions_per_particle = 20 }
sample = { collisions_per_particle = 80 }
[observe]
modes = 1
",
    );
    for o in ["energy_per_particle", "a2", "zeta_star", "collision_frequency"] {
        agree(&c, &g, o);
    }
    assert!(g.results.max_momentum < 1e-5, "GPU |P|/(N v_T) = {:e}", g.results.max_momentum);
    let (a, b) = (c.results.modes[0].power, g.results.modes[0].power);
    assert!((a.mean - b.mean).abs() < 3.5 * (a.stderr.powi(2) + b.stderr.powi(2)).sqrt(), "mode: {a} vs {b}");
}

/// A box over whole runs (the box-hcs cube, smaller, and a planar box of
/// disks): the GPU's observables, grid statistics and shear-mode power
/// agree with the CPU's within errors.
#[test]
fn whole_runs_agree_in_a_box() {
    if adapter().is_none() {
        return;
    }
    // A cube of spheres, then a planar box of disks.
    let disks = "dimension = 2\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [6, 6]\nlengths = [1.8, 1.8]\n";
    for geometry in ["alpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [6, 6, 6]\nlengths = [1.2, 1.2, 1.2]\n", disks] {
        let (c, g) = run_both(&format!(
            "version = 1
[system]
{geometry}particles_per_cell = 20
[run]
trajectories = 4
seed = 8
equilibrate = {{ collisions_per_particle = 20 }}
sample = {{ collisions_per_particle = 80 }}
[observe]
modes = 1
"
        ));
        for o in [
            "energy_per_particle",
            "a2",
            "zeta_star",
            "collision_frequency",
            "flow_energy_fraction",
            "density_variance",
        ] {
            agree(&c, &g, o);
        }
        assert!(g.results.max_momentum < 1e-5, "GPU |P|/(N v_T) = {:e}", g.results.max_momentum);
        assert_eq!(c.results.grid_modes.len(), g.results.grid_modes.len());
        for (a, b) in c.results.grid_modes.iter().zip(&g.results.grid_modes) {
            let (x, y) = (a.power, b.power);
            let z = (x.mean - y.mean).abs() / (x.stderr.powi(2) + y.stderr.powi(2)).sqrt();
            assert!(z < 4.0, "{} {}: cpu {x} vs gpu {y} ({z:.1} sigma)", a.mode, a.field);
        }
        assert!(!g.results.grid_modes.is_empty());
    }
}

/// Rough spheres and the thermostat over whole runs: the GPU's
/// observables (with the effects' own) agree with the CPU's within errors.
#[test]
fn whole_runs_agree_with_the_effects() {
    if adapter().is_none() {
        return;
    }
    let base = "version = 1
[system]
alpha = 0.8
[geometry]
kind = \"homogeneous\"
particles = 1000
[run]
trajectories = 8
seed = 4
equilibrate = { collisions_per_particle = 20 }
sample = { collisions_per_particle = 100 }
";
    let rough = base.replace("alpha = 0.8\n", "alpha = 0.8\nroughness = { beta = 0.5 }\n");
    let (c, g) = run_both(&rough);
    for o in ["temperature", "a2", "temperature_ratio", "a2_rot", "spin_velocity_correlation", "zeta_ratio"] {
        agree(&c, &g, o);
    }
    let kicked = format!(
        "{base}[dynamics]\nrepresentation = \"cooling\"\nthermostat = {{ kind = \"white-noise\", strength = 0.3 }}\n"
    );
    let (c, g) = run_both(&kicked);
    for o in ["temperature", "a2", "zeta_star", "collision_frequency"] {
        agree(&c, &g, o);
    }
}

/// A backend with no adapter fails with an error that names the fix; `auto`
/// without a hardware adapter runs on the CPU and says so in one line.
#[test]
fn backend_selection_errors_and_fallback() {
    let s = setup(LAYERED);
    if gpu::adapters(GpuBackend::Metal).is_empty() {
        let err = Simulation::from_setup(s.clone(), Backend::Metal).err().unwrap();
        let typed = err.downcast_ref::<gpu::NoAdapter>().expect("a typed NoAdapter error");
        assert!(err.to_string().contains("no usable GPU adapter on Metal"), "{err}");
        assert_eq!(typed.advice(), "use --backend cpu");
    }
    let err = Simulation::with_adapter(s.clone(), Backend::Vulkan, Some("no-such-card")).err().unwrap().to_string();
    assert!(err.contains("no GPU adapter matches the name \"no-such-card\""), "{err}");
    let sim = Simulation::from_setup(s, Backend::Auto).unwrap();
    let hardware = gpu::pick_adapter(GpuBackend::Any, None, true).is_ok();
    if hardware {
        assert!(sim.notes().is_empty(), "{:?}", sim.notes());
    } else {
        assert_eq!(sim.notes().len(), 1);
        assert!(sim.notes()[0].contains("running on the CPU"), "{:?}", sim.notes());
    }
}

/// Same seed, same GPU run (the kernels are deterministic).
#[test]
fn gpu_runs_are_reproducible() {
    let Some(a) = adapter() else { return };
    let name = a.get_info().name;
    let text = "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length = 1.0
particles_per_cell = 30
[run]
trajectories = 2
equilibrate = { steps = 100 }
sample = { steps = 300 }
[observe]
modes = 1
";
    let once = || {
        let mut sim = Simulation::with_adapter(setup(text), Backend::Auto, Some(&name)).unwrap();
        serde_json::to_string(&sim.run(&RunOptions::default()).unwrap().results).unwrap()
    };
    assert_eq!(once(), once());
}

/// f32 on the GPU against f64 on the CPU over a long run at α = 0.2, and a
/// GPU run interrupted, checkpointed and resumed: all agree within error bars.
#[test]
fn long_gpu_run_and_resume_agree_with_cpu() {
    let Some(a) = adapter() else { return };
    let name = a.get_info().name;
    let text = "version = 1
[system]
alpha = 0.2
[geometry]
kind = \"layers\"
length = 1.0
particles_per_cell = 20
[run]
trajectories = 4
seed = 5
equilibrate = { steps = 2000 }
sample = { steps = 20000 }
[observe]
every = 50
";
    let s = setup(text);
    let c = Simulation::from_setup(s.clone(), Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap();
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("gpu-resume");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Interrupted a third of the way through the sampling window.
    let stop = s.schedule.equilibrate_steps + (s.schedule.sample_steps / 3).next_multiple_of(s.schedule.sample_every);
    let scene = Scene::parse(text, Path::new("gpu-resume"), &[]).unwrap();
    let mut first = Simulation::with_adapter(s, Backend::Auto, Some(&name)).unwrap();
    let opts = RunOptions { checkpoint: Some((dir.clone(), scene)), stop_at_step: Some(stop), ..RunOptions::default() };
    let o1 = first.run(&opts).unwrap();
    assert!(o1.interrupted && o1.steps_done == stop, "stopped at {} of {stop}", o1.steps_done);
    let ck = granwgpu::checkpoint::read(&dir, granwgpu::checkpoint::Which::Latest).unwrap();
    let mut resumed = Simulation::resume(ck, Backend::Auto, Some(&name)).unwrap();
    let g = resumed.run(&RunOptions::default()).unwrap();
    assert_eq!(g.resumed_from_step, stop);
    assert!(!g.interrupted);
    for o in ["temperature", "a2", "zeta_star", "collision_frequency"] {
        agree(&c, &g, o);
    }
    assert!(g.results.max_momentum < 1e-5, "GPU |P|/(N v_T) = {:e}", g.results.max_momentum);
    assert!(g.results.stationarity.as_ref().unwrap().stationary);
}

/// A box on the GPU stopped at a checkpoint and resumed is bitwise the run
/// done in one go (the device state goes through the checkpoint exactly:
/// f32 → f64 → f32), observables and grid modes; a binary mixture's too,
/// its species' results with them (the species indices go through as well).
#[test]
fn a_gpu_box_run_resumed_is_bitwise_the_run_in_one_go() {
    let Some(a) = adapter() else { return };
    let name = a.get_info().name;
    let text = "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"box\"
cells = [4, 4, 4]
lengths = [0.8, 0.8, 0.8]
particles_per_cell = 20
[run]
trajectories = 2
seed = 12
equilibrate = { collisions_per_particle = 5 }
sample = { collisions_per_particle = 30 }
[observe]
modes = 1
";
    let species = "[[species]]\nname = \"a\"\nmass = 3.0\nfraction = 0.4\n[[species]]\nname = \"b\"\nfraction = 0.6\n";
    let mixed = text.replace("[geometry]\n", &format!("{species}[geometry]\n"));
    for (text, tag) in [(text.to_string(), "one"), (mixed, "mixed")] {
        let s = setup(&text);
        let whole =
            Simulation::with_adapter(s.clone(), Backend::Auto, Some(&name)).unwrap().run(&RunOptions::default());
        let whole = whole.unwrap();
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("gpu-box-resume-{tag}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let stop =
            s.schedule.equilibrate_steps + (s.schedule.sample_steps / 2).next_multiple_of(s.schedule.sample_every);
        let scene = Scene::parse(&text, Path::new("gpu-box-resume"), &[]).unwrap();
        let opts =
            RunOptions { checkpoint: Some((dir.clone(), scene)), stop_at_step: Some(stop), ..RunOptions::default() };
        let first = Simulation::with_adapter(s, Backend::Auto, Some(&name)).unwrap().run(&opts).unwrap();
        assert!(first.interrupted && first.steps_done == stop);
        let ck = granwgpu::checkpoint::read(&dir, granwgpu::checkpoint::Which::Latest).unwrap();
        let resumed = Simulation::resume(ck, Backend::Auto, Some(&name)).unwrap().run(&RunOptions::default()).unwrap();
        assert_eq!(resumed.resumed_from_step, stop);
        let (w, r) = (&whole.results, &resumed.results);
        assert!(!w.observables.is_empty());
        for (k, v) in &w.observables {
            assert_eq!(v, &r.observables[k], "{tag}: {k} differs after the resume");
        }
        let power =
            |x: &granwgpu::simulation::Outcome| x.results.grid_modes.iter().map(|m| m.power).collect::<Vec<_>>();
        assert_eq!(power(&whole), power(&resumed));
        assert_eq!(w.species.len(), if tag == "mixed" { 2 } else { 0 });
        for (a, b) in w.species.iter().zip(&r.species) {
            assert_eq!(
                (a.temperature_over_mixture, a.cooling_rate, a.collision_frequency),
                (b.temperature_over_mixture, b.cooling_rate, b.collision_frequency),
                "{tag}: species {} after the resume",
                a.name
            );
        }
    }
}

/// On a CPU Vulkan driver (lavapipe), whose loops end silently after 65 535
/// iterations per invocation, a cell that would loop longer in collide is
/// refused by name rather than run with missing collisions.
#[test]
fn a_cell_beyond_the_cpu_drivers_loop_limit_is_refused() {
    let Some(a) = adapter() else { return };
    if a.get_info().device_type != wgpu::DeviceType::Cpu {
        eprintln!("not a CPU driver: no loop limit to test");
        return;
    }
    let text = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 300000\n[run]\ntrajectories = 1\n";
    let s = setup(text);
    let e = GpuEngine::new(&s, &Plan::new(&s), a.clone()).err().unwrap().to_string();
    assert!(e.contains("CPU Vulkan driver") && e.contains("65535") && e.contains("--backend cpu"), "{e}");
    let ok = setup(&text.replace("300000", "100000"));
    assert!(GpuEngine::new(&ok, &Plan::new(&ok), a).is_ok());
}

/// A scene too large for the adapter's storage bindings gets an error that
/// names the limit and the fix.
#[test]
fn too_large_scene_is_a_clear_error() {
    let Some(a) = adapter() else { return };
    let limit = a.limits().max_storage_buffer_binding_size.min(a.limits().max_buffer_size);
    let traj = (limit / (100 * 16 * 100) + 1).min(65_000);
    let s = setup(&format!(
        "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length = 4.0
particles_per_cell = 100
[run]
trajectories = {traj}
"
    ));
    if (s.physics.particles as u64) * traj * 16 <= limit {
        eprintln!("adapter limit too large to exceed in a test");
        return;
    }
    let err = GpuEngine::new(&s, &Plan::new(&s), a.clone()).err().unwrap().to_string();
    assert!(err.contains("allows") && err.contains("use at most"), "{err}");
    // A box of many cells: its per-cell sample buffer is the largest.
    let per = 60_000 * 48;
    let traj = (limit / per + 1).min(65_000);
    let s = setup(&format!(
        "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [300, 200, 1]\nlengths = [60.0, 40.0, 0.2]\nparticles_per_cell = 2\n[run]\ntrajectories = {traj}\n"
    ));
    let err = GpuEngine::new(&s, &Plan::new(&s), a).err().unwrap().to_string();
    assert!(err.contains("cell samples") && err.contains("use at most"), "{err}");
}

/// `granwgpu bench` on the GPU: the plan's stages each timed by timestamp
/// queries (where the adapter has them), the traffic-model bandwidth, and a
/// busy share of the wall time that is a fraction (scaled from the first
/// submission, so allowed a little over one).
#[test]
fn bench_on_the_gpu_reports_stages_bandwidth_and_busy_share() {
    let Some(a) = adapter() else { return };
    let name = a.get_info().name;
    let timestamps = a.features().contains(wgpu::Features::TIMESTAMP_QUERY);
    let opts = granwgpu::bench::BenchOptions {
        backend: Backend::Auto,
        adapter: Some(name.clone()),
        threads: 1,
        trajectories: Some(2),
        size: Some(20),
        steps: Some(10),
        repeats: 3,
        sample_every: None,
        gpu: Vec::new(),
        roofline: false,
        cells: None,
    };
    let r = granwgpu::bench::run(granwgpu::bench::Workload::Paper1000, &opts).unwrap();
    assert!(r.backend.starts_with(&name), "{} is not {name}", r.backend);
    let names: Vec<_> = r.stages.iter().map(|s| s.stage).collect();
    assert_eq!(names, ["stream", "bin", "collide", "recentre", "sample"]);
    assert!(r.particle_steps_per_second > 0.0 && r.collisions_per_second > 0.0);
    // A GPU run reports the traffic model's bandwidth (the model itself is
    // tested in bench.rs); a CPU run of the same workload does not.
    assert!(r.effective_bandwidth.is_some_and(|b| b > 0.0));
    let cpu = granwgpu::bench::run(
        granwgpu::bench::Workload::Paper1000,
        &granwgpu::bench::BenchOptions { backend: Backend::Cpu, adapter: None, ..opts },
    )
    .unwrap();
    assert!(cpu.effective_bandwidth.is_none() && cpu.device_busy_fraction.is_none());
    if timestamps {
        assert!(r.stages.iter().all(|s| s.seconds_per_step > 0.0), "{:?}", r.stages);
        let busy = r.device_busy_fraction.unwrap();
        assert!(busy > 0.0 && busy < 1.5, "busy share {busy}");
    }
}

/// Trajectories of more than 2¹⁵ particles are binned in several
/// dispatches (counts, scan, scatters; cursors in global memory), with the
/// CPU's offsets and order exactly: a column of 10⁵ particles through every
/// scatter variant (one dispatch of it would also exceed lavapipe's 65 535
/// loop iterations per invocation, which once left a third of the
/// particles unwritten), and a box of 10⁴ cells.
#[test]
fn large_trajectories_bin_exactly_in_parts() {
    let Some(a) = adapter() else { return };
    let column = LAYERED
        .replace("particles_per_cell = 50", "particles_per_cell = 4000")
        .replace("trajectories = 3", "trajectories = 1");
    let boxed = big_box()
        .replace("cells = [16, 16, 9]", "cells = [20, 20, 25]")
        .replace("lengths = [3.2, 3.2, 1.8]", "lengths = [4.0, 4.0, 5.0]")
        .replace("trajectories = 2", "trajectories = 1");
    // Each also with the old cells from the offsets (GRANWGPU_BIN_OLD_CELL),
    // whose counts of multi-cell moves, over parts, are the CPU's.
    let cases: Vec<(&str, BinScatter, bool)> = BinScatter::ALL
        .iter()
        .map(|&b| (column.as_str(), b, false))
        .chain([(column.as_str(), BinScatter::default(), true)])
        .chain([(boxed.as_str(), BinScatter::default(), false), (boxed.as_str(), BinScatter::default(), true)])
        .collect();
    for (text, bin_scatter, old_cell_from_offsets) in cases {
        let s = setup(text);
        let m = s.domain.cells() as usize;
        assert!(gpu::resources::bin_parts(&s).len() > 3, "{} particles in one bin dispatch", s.physics.particles);
        let tuning = GpuTuning { bin_scatter, old_cell_from_offsets, ..GpuTuning::default() };
        let (mut trajs, st, jumps) = gpu_bin_after_flight_with_jumps(&s, a.clone(), 0.05, tuning);
        let t = &mut trajs[0];
        let n = t.state.particles.len();
        let (mut scratch, mut counts, mut cell) =
            (t.state.particles.same_shape(), vec![0; cpu::counts_len(m)], vec![0; n]);
        let p = &mut t.state.particles;
        let cpu_jumps = match s.domain.grid() {
            Some(grid) => {
                cpu::bin_box(p, &mut scratch, &mut t.state.offsets, &mut counts, &mut cell, grid, None, false)
            }
            None => cpu::bin(p, &mut scratch, &mut t.state.offsets, &mut counts, &mut cell, s.domain.slabs().unwrap()),
        };
        let what = format!("{n} particles in {m} cells, {tuning:?}");
        assert_eq!(t.state.offsets, st.offsets[0], "cell offsets of {what}");
        assert_eq!(cpu_jumps, jumps[0], "multi-cell moves of {what}");
        let (c, g) = (&t.state.particles, &st.particles[0]);
        let same =
            |i: usize| (c.x[i], c.vx[i]) == (g.x[i], g.vx[i]) && c.y.get(i) == g.y.get(i) && c.z.get(i) == g.z.get(i);
        assert_eq!((0..n).filter(|&i| !same(i)).count(), 0, "particles out of the CPU order: {what}");
    }
}

/// A scene's `[gpu]` table chooses the kernel variants without any
/// environment variable (the library's and Python's way, `--set gpu.KEY=…`
/// on the command line): the engine names the fused stream it applies, a
/// value the variant does not take is refused by the scene's name for it,
/// and a name that is no variant is refused by the scene. (The environment
/// variables, where set, override the table: `GpuTuning::from_setup`.)
#[test]
fn a_scenes_gpu_table_chooses_the_kernel_variants() {
    let Some(a) = adapter() else { return };
    let text = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlength_over_lc = 0.5\nparticles_per_cell = 20\n";
    let s = setup(&format!("{text}[gpu]\nfuse_stream = true\ncollide_local = 256\n"));
    assert_eq!(s.execution.gpu_variants.get("fuse_stream").map(String::as_str), Some("1"));
    let plan = Plan::new(&s);
    if std::env::var_os("GRANWGPU_FUSE_STREAM").is_none() && std::env::var_os("GRANWGPU_COLLIDE_LOCAL").is_none() {
        let e = GpuEngine::new(&s, &plan, a).unwrap();
        let name = e.adapter();
        assert!(name.contains("stream fused into bin") && name.contains("collide local 256"), "{name}");
    }
    let bad = setup(&format!("{text}[gpu]\ncollide_local = 300\n"));
    let e = GpuTuning::from_setup(&bad).unwrap_err().to_string();
    assert!(e.contains("gpu.collide_local=\"300\"") && e.contains("512 (the default), 256, 128"), "{e}");
    let e = Scene::parse(&format!("{text}[gpu]\nfused = true\n"), Path::new("gpu-test"), &[]).unwrap().resolve();
    assert!(e.unwrap_err().to_string().contains("gpu.fused is not a GPU kernel variant"));
}

/// A layered binary mixture: masses 4 and 1, diameters 1.5 and 1, three
/// restitution coefficients (the heavy species 30 %).
const MIXED_LAYERED: &str = "version = 1
[system]
restitution = { \"a-a\" = 0.9, \"a-b\" = 0.8, \"b-b\" = 0.7 }
[[species]]
name = \"a\"
mass = 4.0
diameter = 1.5
fraction = 0.3
[[species]]
name = \"b\"
fraction = 0.7
[geometry]
kind = \"layers\"
layer_width = 0.04
length = 1.0
particles_per_cell = 50
[dynamics]
splitting = \"lie\"
[run]
trajectories = 3
seed = 21
";

/// The mixture in a small box (5 × 4 × 3 cells), and as disks in a strip.
fn mixed_scenes() -> Vec<String> {
    let geometry = "kind = \"layers\"\nlayer_width = 0.04\nlength = 1.0\n";
    let boxed = "kind = \"box\"\ncells = [5, 4, 3]\nlengths = [1.0, 0.8, 0.6]\n";
    vec![
        MIXED_LAYERED.to_string(),
        MIXED_LAYERED.replace(geometry, boxed),
        MIXED_LAYERED.replace("[system]\n", "[system]\ndimension = 2\n"),
    ]
}

/// A mixture stage by stage (slabs, a box, disks): the stream drifts each
/// species at its own speed; bin carries the species with their particles
/// (the CPU's offsets and order exactly); collide's counts, pair classes
/// and g_max raises are the CPU's exactly, its velocities, losses and
/// species energy changes to f32 round-off; the recentre is mass-weighted;
/// the sample's species sums, mass-weighted cell sums and composition are
/// the CPU's; and four whole steps agree.
#[test]
fn mixture_stages_match_cpu() {
    let Some(a) = adapter() else { return };
    for text in mixed_scenes() {
        let s = setup(&text);
        let x = s.physics.mixture.clone().unwrap();
        let scale = x.inverse_sqrt_masses();
        let lengths = s.domain.grid().map_or([s.domain.length(), 1.0, 1.0], |g| g.length);
        let what = |stage: &str| format!("{stage} of a mixture ({:?}, {:?})", s.physics.dimension, s.domain.grid());
        // stream
        let (mut trajs, mut g) = twins(&s, a.clone());
        g.run_stage(Stage::Stream, 0, 0.03).unwrap();
        let st = g.state().unwrap();
        for (t, gp) in trajs.iter_mut().zip(&st.particles) {
            let p = &mut t.state.particles;
            cpu::stream_species(p, StreamMode::MOVE_AND_GROW, (0.03, s.dynamics.gamma), &s.domain, &scale, false);
            assert_velocities_close(p, gp, 1e-6, &what("stream"));
            let d = max_position_diff(p, gp, lengths);
            assert!(d < 1e-6, "{}: max |Δposition| = {d:e}", what("stream"));
            assert_eq!(p.species, gp.species, "{}: species", what("stream"));
        }
        // bin, after a long flight on the CPU (each species at its speed)
        let (mut trajs, _) = twins(&s, a.clone());
        for t in &mut trajs {
            let p = &mut t.state.particles;
            cpu::stream_species(p, StreamMode::MOVE_ONLY, (1.5, 0.0), &s.domain, &scale, false);
            f32_round(p);
        }
        let mut g = GpuEngine::new(&s, &Plan::new(&s), a.clone()).unwrap();
        g.load(&trajs.iter().map(|t| t.state.clone()).collect::<Vec<_>>()).unwrap();
        g.run_stage(Stage::Bin, 0, 0.0).unwrap();
        let st = g.state().unwrap();
        for (k, t) in trajs.iter_mut().enumerate() {
            let (n, m) = (t.state.particles.len(), s.domain.cells() as usize);
            let (mut scratch, mut counts, mut cell) =
                (t.state.particles.same_shape(), vec![0; cpu::counts_len(m)], vec![0; n]);
            let p = &mut t.state.particles;
            match (s.domain.grid(), s.domain.slabs()) {
                (Some(grid), _) => {
                    cpu::bin_box(p, &mut scratch, &mut t.state.offsets, &mut counts, &mut cell, grid, None, false)
                }
                (None, Some(slabs)) => cpu::bin(p, &mut scratch, &mut t.state.offsets, &mut counts, &mut cell, slabs),
                _ => unreachable!(),
            };
            assert_eq!(t.state.offsets, st.offsets[k], "{}: offsets of trajectory {k}", what("bin"));
            let gp = &st.particles[k];
            assert_eq!((&p.x, &p.vx, &p.species), (&gp.x, &gp.vx, &gp.species), "{}: order", what("bin"));
        }
        // collide, with and without g_max raises (denser, so that a low g_max
        // still draws candidates), and with cells beyond the workgroup's 128
        // particles (collided in storage), two to a workgroup
        let dense = setup(&text.replace("particles_per_cell = 50", "particles_per_cell = 200"));
        let small = GpuTuning { collide_local: 128, collide_cells: 2, ..GpuTuning::default() };
        for (s, gmax, step, tuning) in [
            (&s, None, 7, GpuTuning::default()),
            (&dense, Some(0.5), 3, GpuTuning::default()),
            (&dense, None, 7, small),
        ] {
            let (mut trajs, mut g) = twins_tuned(s, a.clone(), gmax, tuning);
            g.run_stage(Stage::Collide, step, 0.0).unwrap();
            let st = g.state().unwrap();
            let (mut raised, mut total) = (0, 0);
            for (k, t) in trajs.iter_mut().enumerate() {
                let prm = CollideParams::new(s, step as u32, k as u32);
                let w = &mut t.state;
                let c = cpu::collide(&mut w.particles, &w.offsets, &mut w.gmax, &mut w.remainder, &prm, false).unwrap();
                let gpu_total: u64 = st.collisions[k].iter().map(|&c| c as u64).sum();
                assert_eq!(c.collisions, gpu_total, "{}: collisions", what("collide"));
                assert_eq!(c.pair_collisions, st.pair_collisions[k], "{}: pair classes", what("collide"));
                let loss: f64 = st.loss[k].iter().map(|&l| l as f64).sum();
                assert!((c.loss - loss).abs() < 1e-4 * c.loss.max(1.0), "{}: loss", what("collide"));
                for (e, f) in c.species_energy.iter().zip(&st.species_energy[k]) {
                    assert!((e - f).abs() < 1e-4 * c.loss.max(1.0), "{}: species energy {e} vs {f}", what("collide"));
                }
                // Each collision's energy changes add up to its loss.
                let de: f64 = st.species_energy[k].iter().sum();
                assert!((de + loss).abs() < 1e-4 * loss.max(1.0), "{}: ΔE {de} vs loss {loss}", what("collide"));
                assert_velocities_close(&w.particles, &st.particles[k], 1e-5, &what("collide"));
                let gm: Vec<f64> = st.gmax[k].iter().map(|&g| g as f64).collect();
                assert!(max_diff(&w.gmax, &gm) < 1e-5, "{}: g_max", what("collide"));
                raised += c.gmax_raises;
                total += c.collisions;
            }
            assert!(total > 30, "{total} collisions: too few to compare");
            assert!(gmax.is_none() || raised > 5, "{raised} g_max raises in a mixture");
        }
        // recentre (mass-weighted) and sample, with the cells' sums
        let mut plan = Plan::new(&s);
        plan.sample.cell_sums = true;
        let (mut trajs, _) = twins(&s, a.clone());
        for t in &mut trajs {
            t.state.particles.vy.iter_mut().for_each(|v| *v += 0.25);
            f32_round(&mut t.state.particles);
        }
        let mut g = GpuEngine::new(&s, &plan, a.clone()).unwrap();
        g.load(&trajs.iter().map(|t| t.state.clone()).collect::<Vec<_>>()).unwrap();
        g.run_stage(Stage::Recentre, 0, 0.0).unwrap();
        let st = g.state().unwrap();
        for (t, gp) in trajs.iter_mut().zip(&st.particles) {
            t.state.particles.recentre_mixture(&x.sqrt_masses());
            assert_velocities_close(&t.state.particles, gp, 1e-6, &what("recentre"));
        }
        let gs = g.sample().unwrap();
        let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(1e-300);
        for (t, gsm) in trajs.iter().zip(&gs) {
            let c = cpu::sample_species(&t.state.particles, &t.state.offsets, &plan.sample, &x.masses());
            assert_eq!(c.cells.len(), gsm.cells.len());
            assert!(rel(c.energy, gsm.energy) < 1e-5, "energy {} vs {}", c.energy, gsm.energy);
            assert_eq!(c.species.len(), gsm.species.len());
            for (a, b) in c.species.iter().zip(&gsm.species) {
                assert_eq!(a.count, b.count);
                assert!(rel(a.w2, b.w2) < 1e-5 && rel(a.w4, b.w4) < 1e-5, "{a:?} vs {b:?}");
                assert!(max_diff(&a.w, &b.w) < 1e-4, "{a:?} vs {b:?}");
            }
            assert_eq!(c.cell_species, gsm.cell_species, "composition");
            for (lc, lg) in c.cells.iter().zip(&gsm.cells) {
                assert_eq!((lc.count, lc.mass), (lg.count, lg.mass));
                assert!(rel(lc.kinetic, lg.kinetic) < 1e-5);
                assert!(max_diff(&lc.momentum, &lg.momentum) < 1e-4);
            }
            // The mass-weighted momentum is gone.
            let p: f64 = gsm.cells.iter().map(|c| c.momentum[1]).sum();
            assert!(p.abs() < 1e-4, "momentum after the recentre: {p:e}");
        }
        // four whole steps
        let (trajs, gpu) = steps_agree(&s, a.clone(), GpuTuning::default(), 4, &what("four steps"));
        for (t, gp) in trajs.iter().zip(&gpu) {
            assert_eq!(t.state.particles.species, gp.species, "{}: species", what("four steps"));
            assert!(max_position_diff(&t.state.particles, gp, lengths) < 1e-5, "{}", what("four steps"));
        }
    }
}

/// A mixture's kicks: each species' w = √m v gets the momentum kicks scaled
/// by 1/√m_k, as the CPU's `kick_species`.
#[test]
fn mixture_kicks_match_cpu() {
    let Some(a) = adapter() else { return };
    let text = MIXED_LAYERED.replace(
        "splitting = \"lie\"\n",
        "splitting = \"lie\"\nrepresentation = \"cooling\"\nthermostat = { kind = \"white-noise\", strength = 0.2 }\n",
    );
    let s = setup(&text);
    let plan = Plan::new(&s);
    assert!(plan.stream.unwrap().kicks);
    let scale = s.physics.mixture.as_ref().unwrap().inverse_sqrt_masses();
    let (mut trajs, mut g) = twins(&s, a);
    let tau = 0.01;
    g.run_stage(Stage::Stream, 9, tau).unwrap();
    let st = g.state().unwrap();
    for (k, (t, gp)) in trajs.iter_mut().zip(&st.particles).enumerate() {
        let p = &mut t.state.particles;
        cpu::stream_species(p, plan.stream.unwrap(), (tau, 0.0), &s.domain, &scale, false);
        let kick = cpu::Kick {
            seed: s.execution.seed,
            step: 9,
            traj: k as u32,
            block: 0,
            sd: (0.2f64 * tau).sqrt(),
            normals: Normals::BoxMuller,
        };
        assert!(cpu::kick_species(p, &kick, &scale).abs() > 0.0);
        assert_velocities_close(p, gp, 2e-6, "a mixture's kicked stream");
    }
}

/// A mixture over whole runs on both engines: the HCS of a heavy species
/// and a larger light one (the broken equipartition) agrees within errors,
/// species by species.
#[test]
fn whole_runs_agree_for_a_mixture() {
    if adapter().is_none() {
        return;
    }
    let (c, g) = run_both(
        "version = 1
[system]
alpha = 0.8
[[species]]
name = \"heavy\"
mass = 4.0
fraction = 0.5
[[species]]
name = \"light\"
diameter = 1.5
fraction = 0.5
[geometry]
kind = \"homogeneous\"
particles = 1000
[run]
trajectories = 8
seed = 4
equilibrate = { collisions_per_particle = 20 }
sample = { collisions_per_particle = 100 }
",
    );
    for o in ["energy_per_particle", "zeta_star", "collision_frequency", "temperature_ratio"] {
        agree(&c, &g, o);
    }
    for (a, b) in c.results.species.iter().zip(&g.results.species) {
        for (x, y, what) in [
            (a.temperature_over_mixture, b.temperature_over_mixture, "T_k/T"),
            (a.cooling_rate, b.cooling_rate, "zeta_k*"),
            (a.collision_frequency, b.collision_frequency, "nu_k*"),
        ] {
            let z = (x.mean - y.mean).abs() / (x.stderr.powi(2) + y.stderr.powi(2)).sqrt();
            assert!(z < 3.5, "{} {what}: cpu {x} vs gpu {y} ({z:.1} sigma)", a.name);
        }
    }
    // The heavy species runs hotter on the GPU too.
    let r = g.results.observables["temperature_ratio"];
    assert!(r.mean - 1.0 > 5.0 * r.stderr, "GPU T_heavy/T_light = {r}");
    assert!(g.results.max_momentum < 1e-5, "GPU |P|/(N v_T) = {:e}", g.results.max_momentum);
}

/// A sheared homogeneous gas (docs/method.md §13).
const SHEARED: &str = "version = 1
[system]
alpha = 0.8
[geometry]
kind = \"homogeneous\"
particles = 1000
[dynamics]
representation = \"cooling\"
shear = { reduced_rate = 0.512 }
[run]
trajectories = 8
seed = 11
equilibrate = { collisions_per_particle = 20 }
sample = { collisions_per_particle = 100 }
";

/// The shear's stream on the GPU is the CPU's w_x −= aτ w_y (to f32
/// round-off), and the sample's stress and Σc_a⁴ sums are the CPU's.
#[test]
fn shear_stages_match_cpu() {
    let Some(a) = adapter() else { return };
    let s = setup(SHEARED);
    let rate = s.physics.shear.unwrap().rate;
    let (mut trajs, mut g) = twins(&s, a);
    let tau = 0.01;
    g.run_stage(Stage::Stream, 0, tau).unwrap();
    let st = g.state().unwrap();
    let plan = Plan::new(&s);
    for (t, gp) in trajs.iter_mut().zip(&st.particles) {
        let added = cpu::shear(&mut t.state.particles, rate * tau);
        assert!(added.abs() > 0.0);
        assert_velocities_close(&t.state.particles, gp, 1e-6, "sheared stream");
    }
    let gs = g.sample().unwrap();
    for (t, gsm) in trajs.iter().zip(&gs) {
        let c = cpu::sample(&t.state.particles, &t.state.offsets, &plan.sample);
        for (k, (x, y)) in c.stress.iter().zip(&gsm.stress).enumerate() {
            assert!((x - y).abs() < 1e-4 * c.stress[0], "stress {k}: cpu {x} vs gpu {y}");
        }
        assert!(c.stress[3].abs() > 1.0, "Σ c_x c_y = {}: the shear did not show", c.stress[3]);
        for (a, (x, y)) in c.axis4.iter().zip(&gsm.axis4).enumerate() {
            assert!(x > &0.0 && (x - y).abs() < 1e-4 * x, "Σ c⁴ along axis {a}: cpu {x} vs gpu {y}");
        }
    }
}

/// A sheared gas over whole runs: the GPU's a*, η*, stresses, ζ/ν₀ and T
/// agree with the CPU's within errors. (Seed 4 put P*_xx 4.0σ apart; 64
/// trajectories of seed 11 put it 1.1σ apart, 1.29571 ± 0.00065 against
/// 1.29681 ± 0.00075.) The GPU's energy balance is checked on its own: its
/// ζ comes from the interval's even-split rebuild (`gpu::host`), 0.3 %
/// below the CPU's exact tallies at 64 trajectories (0.15522 ± 0.00012
/// against 0.15568 ± 0.00011), which leaves the balance 0.004 high.
/// The velocity marginals (the GPU's from the velocities it reads back)
/// agree bin by bin: χ² per bin of the two densities' difference within
/// what two 8-block jackknife errors allow, and each axis's K and tail
/// share within 3.5σ.
#[test]
fn whole_runs_agree_sheared() {
    if adapter().is_none() {
        return;
    }
    let (c, g) = run_both(&format!("{SHEARED}[observe]\nvelocity_pdf = true\n"));
    for o in
        common::SHEAR_OBSERVABLES.into_iter().chain(["shear_cooling_rate", "cumulant_x", "cumulant_y", "cumulant_z"])
    {
        agree(&c, &g, o);
    }
    let b = g.results.observables["shear_energy_balance"];
    assert!(b.mean.abs() < 4.0 * b.stderr + 6e-3, "GPU balance {b}");
    let (vc, vg) = (c.results.velocity_pdf.unwrap(), g.results.velocity_pdf.unwrap());
    for (mc, mg) in vc.axes.iter().zip(&vg.axes) {
        let z = |a: granwgpu::stats::Estimate, b: granwgpu::stats::Estimate| {
            (a.mean - b.mean).abs() / (a.stderr.powi(2) + b.stderr.powi(2)).sqrt()
        };
        assert!(z(mc.cumulant, mg.cumulant) < 3.5 && z(mc.tail, mg.tail) < 3.5, "{}: {mc:?} vs {mg:?}", mc.axis);
        let (mut chi2, mut dof) = (0.0, 0);
        for (i, (a, b)) in mc.density.iter().zip(&mg.density).enumerate() {
            if mc.counts[i] >= 20.0 && mg.counts[i] >= 20.0 {
                chi2 += (a.mean - b.mean).powi(2) / (a.stderr.powi(2) + b.stderr.powi(2));
                dof += 1;
            }
        }
        // An 8-block jackknife variance has 7 degrees of freedom: a ratio of
        // a difference to it has variance 7/5, and χ² per bin about 1.4.
        let per = chi2 / dof as f64;
        assert!(dof > 40 && per < 1.4 + 5.0 * (2.0 / dof as f64).sqrt(), "{}: chi2/bin {per:.2} over {dof}", mc.axis);
    }
}

const SHEAR: &str = "representation = \"cooling\"\nshear = { reduced_rate = 0.5 }\n";

/// A sheared box of spheres (Lees–Edwards boundaries in y), and one of disks.
fn sheared_boxes() -> [String; 2] {
    let spheres = BOX.replace("[dynamics]\n", &format!("[dynamics]\n{SHEAR}"));
    let disks = DISK_BOX.replace("[dynamics]\n", &format!("[dynamics]\n{SHEAR}"));
    assert!(disks.contains("shear ="), "the disk box has a [dynamics] table");
    [spheres, disks]
}

/// The sheared box's stream on the GPU is the CPU's flight through the
/// Lees–Edwards boundaries (`stream_lees_edwards`, then the velocities'
/// shear), with many particles through the y faces; each cell's stresses
/// are the CPU's; the bin's count of multi-cell moves is the CPU's, both
/// leaving x (moved by the flow and the images' shift) out.
#[test]
fn sheared_box_stages_match_cpu() {
    let Some(a) = adapter() else { return };
    for text in sheared_boxes() {
        let s = setup(&text);
        let grid = *s.domain.grid().unwrap();
        let le = *grid.lees_edwards().expect("a sheared box has Lees–Edwards boundaries");
        let (rate, plan) = (s.physics.shear.unwrap().rate, Plan::new(&s));
        let (tau, step) = (0.3, 5);
        let (mut trajs, mut g) = twins(&s, a.clone());
        g.run_stage(Stage::Stream, step, tau).unwrap();
        let st = g.state().unwrap();
        let mut crossed = 0;
        for (t, gp) in trajs.iter_mut().zip(&st.particles) {
            let p = &mut t.state.particles;
            let ly = grid.length[1];
            crossed += p.y.iter().zip(&p.vy).filter(|(y, v)| !(0.0..ly).contains(&(*y + *v * tau))).count();
            cpu::stream_lees_edwards(p, &le.flight(&grid, tau, plan.stream_end(step, false)), &grid, false);
            cpu::shear(p, rate * tau);
            assert_velocities_close(p, gp, 1e-5, "sheared box stream");
            let d = max_position_diff(p, gp, grid.length);
            assert!(d < 1e-5, "sheared box stream: max |Δposition| = {d:e}");
        }
        assert!(crossed > 100, "{crossed} particles through the y faces");
        // Each cell's stresses about its own mean, as the sample reduces them.
        for (t, gsm) in trajs.iter().zip(&g.sample().unwrap()) {
            let c = cpu::sample(&t.state.particles, &t.state.offsets, &plan.sample);
            assert_eq!((c.cell_stress.len(), gsm.cell_stress.len()), (s.domain.cells() as usize, c.cell_stress.len()));
            for (x, y) in c.cell_stress.iter().zip(&gsm.cell_stress) {
                assert!(max_diff(x, y) < 1e-4 * x[0].max(1.0), "cell stresses: cpu {x:?} vs gpu {y:?}");
            }
        }
        for tau in [0.05, 3.0] {
            let (mut trajs, _, jumps) = gpu_bin_after_flight_with_jumps(&s, a.clone(), tau, GpuTuning::default());
            for (k, t) in trajs.iter_mut().enumerate() {
                let n = t.state.particles.len();
                let m = s.domain.cells() as usize;
                let (mut scratch, mut counts, mut cell) =
                    (t.state.particles.same_shape(), vec![0; cpu::counts_len(m)], vec![0; n]);
                let p = &mut t.state.particles;
                let cpu_jumps =
                    cpu::bin_box(p, &mut scratch, &mut t.state.offsets, &mut counts, &mut cell, &grid, None, false);
                assert_eq!(cpu_jumps, jumps[k], "multi-cell moves of trajectory {k}, flight {tau}");
            }
            // The same flight in the periodic box counts x too.
            let periodic = setup(&text.replace(SHEAR, ""));
            let (_, _, all) = gpu_bin_after_flight_with_jumps(&periodic, a.clone(), tau, GpuTuning::default());
            let (sheared, all) = (jumps.iter().sum::<u64>(), all.iter().sum::<u64>());
            assert!(
                all >= sheared && (tau < 1.0 || (all > sheared && sheared > 0)),
                "flight {tau}: {sheared} sheared vs {all} periodic"
            );
        }
    }
}

/// A sheared box over whole runs: the GPU's a*, η*, stresses, T and
/// density variance agree with the CPU's within errors.
#[test]
fn whole_runs_agree_in_a_sheared_box() {
    if adapter().is_none() {
        return;
    }
    let (c, g) = run_both(
        "version = 1
[system]
alpha = 0.8
[geometry]
kind = \"box\"
cells = [4, 4, 4]
lengths = [0.8, 0.8, 0.8]
particles_per_cell = 20
[dynamics]
representation = \"cooling\"
shear = { reduced_rate = 0.5 }
[run]
trajectories = 4
seed = 8
equilibrate = { collisions_per_particle = 30 }
sample = { collisions_per_particle = 100 }
",
    );
    for o in common::SHEAR_OBSERVABLES.into_iter().chain(["density_variance"]) {
        agree(&c, &g, o);
    }
    assert!(g.results.max_momentum < 1e-5, "GPU |P|/(N v_T) = {:e}", g.results.max_momentum);
}
