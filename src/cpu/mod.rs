//! The CPU reference engine: f64 (or f32, `dynamics.precision`), threads
//! over trajectories.
//!
//! Each trajectory is an independent DSMC system of N particles stored as a
//! structure of arrays sorted by cell. A step runs the operations the
//! [`Plan`] hands it ([`Plan::step_ops`]: stage order, stream times under the
//! splitting, recentre cadence), each with its CPU stage function; the energy
//! tallies follow [`collide_tally`]. All random numbers come from
//! [`crate::rng`] keyed by (seed, purpose, step, trajectory, cell or
//! particle), so the result does not depend on the number of threads.

mod bin;
mod collide;
mod recentre;
mod sample;
mod stream;
pub mod traffic;

pub use crate::real::Real;
pub use crate::state::{Counters, Particles, TrajectoryState};
pub use bin::{bin, bin_box, counts_len};
pub use collide::{
    CellVelocities, CollideParams, Diverged, collide, collide_cell, impact_direction, impact_direction_2d,
};
pub use recentre::recentre;
pub use sample::{sample, sample_species};
pub use stream::{Kick, kick, kick_species, shear, stream, stream_lees_edwards, stream_parallel, stream_species};

use crate::domain::Domain;
use crate::engine::{Engine, TrajSample, diverged};
use crate::plan::{Flight, Op, Plan, Stage, StageTimes, StreamMode, collide_tally, rot_tally};
use crate::scene::Setup;
use rayon::prelude::*;
use std::time::Instant;

const GIB: f64 = (1u64 << 30) as f64;

/// The bytes the CPU engine holds for a run: its state and working
/// buffers, as [`Trajectory::bytes`] counts them. (While it starts, each
/// thread also holds an f64 initial state until it is converted, but the
/// scratch copies are not touched before the first bin: a box of 10⁸
/// particles peaked at 9.4 GiB resident against these 9.3 GiB.)
pub fn memory_needed<R: Real>(s: &Setup) -> u64 {
    let (n, m, t) = (s.physics.particles as u64, s.domain.cells() as u64, s.execution.trajectories as u64);
    let real = std::mem::size_of::<R>() as u64;
    let velocities = s.physics.dimension.count();
    let arrays = (s.domain.dimensions() + velocities + if s.physics.roughness.is_some() { 3 } else { 0 }) as u64;
    // A mixture's species index (one byte), in the state and the scratch.
    let kinds = if s.physics.mixture.is_some() { 2 } else { 0 };
    let per_particle = 2 * arrays * real + 4 + kinds;
    let per_cell = 4 * (1 + bin::counts_len(1) as u64) + 2 * real;
    t * (n * per_particle + m * per_cell)
}

/// Whether a step's stream runs inside the bin that follows it: a box
/// whose stream only moves the positions (one component, no growth, kicks
/// or shear, periodic), so that bin's count moves each cell's positions
/// before it finds their cells and the positions are read once, not twice
/// (docs/performance.md, "The CPU engine's traffic"). The same arithmetic,
/// so the same bits; the stage times count the fused pass as bin.
pub fn fuses_stream(s: &Setup, plan: &Plan) -> bool {
    plan.stream == Some(StreamMode::MOVE_ONLY)
        && s.physics.mixture.is_none()
        && s.domain.grid().is_some_and(|g| g.lees_edwards().is_none())
}

/// MemAvailable of /proc/meminfo (None where there is none: the check is
/// then skipped).
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The smallest box whose stages are spread over threads within a
/// trajectory ([`CpuEngine::within`]): below it a step is too short for the
/// hand-offs to pay.
pub const WITHIN_MIN_PARTICLES: u32 = 1 << 16;

/// One trajectory as the CPU engine holds it: the plain state and the
/// engine's working buffers (not saved: rebuilt from the state).
#[derive(Clone, Debug)]
pub struct Trajectory<R: Real = f64> {
    pub state: TrajectoryState<R>,
    scratch: Particles<R>,
    counts: Vec<u32>,
    layer: Vec<u32>,
    times: StageTimes,
}

impl Trajectory<f64> {
    /// Trajectory `index` in its initial state ([`crate::initial::initial_state`]).
    pub fn new(s: &Setup, index: u32) -> Self {
        Trajectory::from_state(crate::initial::initial_state(s, index))
    }
}

impl<R: Real> Trajectory<R> {
    /// A trajectory continuing from `state`, with fresh working buffers (N
    /// long whatever the geometry: a layered scene may have a single cell).
    pub fn from_state(state: TrajectoryState<R>) -> Self {
        let n = state.particles.len();
        Trajectory {
            scratch: state.particles.same_shape(),
            counts: vec![0; counts_len(state.gmax.len())],
            layer: vec![0; n],
            times: StageTimes::default(),
            state,
        }
    }

    /// The bytes of the state and the working buffers (their capacities).
    pub fn bytes(&self) -> u64 {
        let real = std::mem::size_of::<R>();
        let arrays = |p: &Particles<R>| {
            [&p.x, &p.y, &p.z, &p.vx, &p.vy, &p.vz, &p.sx, &p.sy, &p.sz]
                .iter()
                .map(|v| v.capacity() * real)
                .sum::<usize>()
                + p.species.capacity()
        };
        let w = &self.state;
        let words = w.offsets.capacity() + self.counts.capacity() + self.layer.capacity();
        (arrays(&w.particles) + arrays(&self.scratch) + 4 * words + real * (w.gmax.capacity() + w.remainder.capacity()))
            as u64
    }

    /// Runs one operation of the plan (timed as its stage), its work spread
    /// over the current rayon pool where `parallel` (a box's stream, bin
    /// and collide stages; the result is the same).
    #[inline]
    fn run(&mut self, op: Op, plan: &Plan, s: &Setup, step: u64, parallel: bool) -> Result<(), Diverged> {
        let t = Instant::now();
        let w = &mut self.state;
        match op {
            Op::Stream { tau, kick } => Self::stream(w, plan, s, (tau, kick), step, 0, parallel),
            Op::Bin => self.bin(s, None, parallel),
            Op::Collide => {
                let prm = CollideParams::new(s, step as u32, w.index);
                let c = collide(&mut w.particles, &w.offsets, &mut w.gmax, &mut w.remainder, &prm, parallel)?;
                let (after, tally) =
                    collide_tally(w.energy, c.loss, s.dynamics.time_step, s.physics.particles, s.physics.dimension);
                w.energy = after;
                let mut rot_energy_time = 0.0;
                if prm.model.is_rough() {
                    (w.rot_energy, rot_energy_time) = rot_tally(w.rot_energy, c.rot_loss, s.dynamics.time_step);
                }
                w.counters.add(&Counters {
                    collisions: c.collisions,
                    loss: c.loss,
                    rot_loss: c.rot_loss,
                    rot_energy_time,
                    gmax_raises: c.gmax_raises,
                    pair_collisions: c.pair_collisions,
                    species_energy: c.species_energy,
                    ..tally
                });
            }
            Op::Recentre => {
                w.energy -= match &s.physics.mixture {
                    Some(m) => w.particles.recentre_mixture(&m.sqrt_masses()),
                    None => recentre(&mut w.particles),
                }
            }
        }
        self.times.add(op.stage(), t.elapsed());
        Ok(())
    }

    /// The bin stage (with a box's stream over τ fused into it: [`fuses_stream`]).
    fn bin(&mut self, s: &Setup, tau: Option<f64>, parallel: bool) {
        let w = &mut self.state;
        let (p, sc, o, c, l) = (&mut w.particles, &mut self.scratch, &mut w.offsets, &mut self.counts, &mut self.layer);
        let drift = tau.map(|tau| R::of(Flight::new(s.dynamics.gamma, tau).drift));
        w.counters.multi_layer_crossings += match &s.domain {
            Domain::Slabs(slabs) => bin(p, sc, o, c, l, slabs),
            Domain::Box(grid) => bin_box(p, sc, o, c, l, grid, drift, parallel),
            Domain::Single => 0,
        };
    }

    /// The stream stage over τ, with the energy it multiplies (and, with the
    /// thermostat, the kicks worth a heating time `kick` add: keyed by
    /// `step` and `block`, see [`Kick`]).
    #[inline]
    fn stream(
        w: &mut TrajectoryState<R>,
        plan: &Plan,
        s: &Setup,
        (tau, kick): (f64, f64),
        step: u64,
        block: u32,
        parallel: bool,
    ) {
        if let Some(mode) = plan.stream {
            // A sheared box (one component, real time: the scene's resolve sees to it).
            let sheared = s.domain.grid().and_then(|g| Some((g, *g.lees_edwards()?)));
            let f = match (&s.physics.mixture, parallel, sheared) {
                (_, _, Some((grid, le))) => {
                    let flight = le.flight(grid, tau, plan.stream_end(step, block == 1));
                    stream_lees_edwards(&mut w.particles, &flight, grid, parallel);
                    1.0
                }
                (Some(m), _, _) => {
                    let scale = m.inverse_sqrt_masses();
                    stream_species(&mut w.particles, mode, (tau, s.dynamics.gamma), &s.domain, &scale, parallel)
                }
                (None, true, _) if let Some(grid) = s.domain.grid() => {
                    stream_parallel(&mut w.particles, mode, tau, s.dynamics.gamma, grid)
                }
                _ => stream(&mut w.particles, mode, tau, s.dynamics.gamma, &s.domain),
            };
            w.energy *= f;
            w.rot_energy *= f;
            if let (true, Some(sh)) = (mode.shears, s.physics.shear) {
                w.energy += self::shear(&mut w.particles, sh.rate * tau);
            }
            if let (true, Some(th)) = (kick > 0.0, s.physics.thermostat) {
                let k = Kick {
                    seed: s.execution.seed,
                    step: step as u32,
                    traj: w.index,
                    block,
                    sd: th.kick_sd(kick),
                    normals: plan.kick_normals,
                };
                w.energy += match &s.physics.mixture {
                    Some(m) => self::kick_species(&mut w.particles, &k, &m.inverse_sqrt_masses()),
                    None => self::kick(&mut w.particles, &k),
                };
            }
        }
    }

    /// Applies a pending Strang half stream, so the state is at a whole step
    /// (`step` steps done; its kicks are block 1 of that step's counters).
    pub fn synchronise(&mut self, plan: &Plan, s: &Setup, step: u64) {
        if let Some(Op::Stream { tau, kick }) = plan.sync_op(step, &mut self.state.pending_half) {
            let t = Instant::now();
            Self::stream(&mut self.state, plan, s, (tau, kick), step, 1, false);
            self.times.add(Stage::Stream, t.elapsed());
        }
    }

    /// Step number `step` (0-based) of this trajectory: the plan's
    /// operations in order (spread over the rayon pool where `parallel`).
    pub fn step(&mut self, plan: &Plan, s: &Setup, step: u64, parallel: bool) -> Result<(), Diverged> {
        let ops = plan.step_ops(step, &mut self.state.pending_half);
        let mut i = 0;
        while i < ops.len() {
            if let (Op::Stream { tau, kick }, Some(Op::Bin)) = (ops[i], ops.get(i + 1))
                && kick == 0.0
                && fuses_stream(s, plan)
            {
                // Timed as bin, which does both.
                let t = Instant::now();
                self.bin(s, Some(tau), parallel);
                self.times.add(Stage::Bin, t.elapsed());
                i += 2;
                continue;
            }
            self.run(ops[i], plan, s, step, parallel)?;
            i += 1;
        }
        Ok(())
    }

    /// Reduces the state, synchronised after `step` steps, and resets the counters.
    pub fn sample(&mut self, plan: &Plan, s: &Setup, step: u64) -> TrajSample {
        self.synchronise(plan, s, step);
        let t = Instant::now();
        let w = &mut self.state;
        let masses: Vec<f64> = s.physics.mixture.as_ref().map_or_else(Vec::new, |m| m.masses());
        let mut out = sample_species(&w.particles, &w.offsets, &plan.sample, &masses);
        w.energy = out.energy;
        if let Some(r) = s.physics.roughness {
            w.rot_energy = r.rotational_energy(out.spin.s2);
        }
        out.counters = std::mem::take(&mut w.counters);
        self.times.add(Stage::Sample, t.elapsed());
        out
    }
}

/// The CPU engine: all trajectories, advanced in parallel, in precision R.
pub struct CpuEngine<R: Real = f64> {
    pub setup: Setup,
    pub plan: Plan,
    pub trajectories: Vec<Trajectory<R>>,
    pub step: u64,
    pool: rayon::ThreadPool,
    /// Whether the threads work inside each trajectory ([`Self::within`]).
    within: bool,
}

impl<R: Real> CpuEngine<R> {
    /// The initial state is the f64 one (same seed, same numbers), rounded to R.
    /// Refused before any work when its state would not fit in the memory
    /// available ([`memory_needed`]).
    pub fn new(setup: &Setup, plan: &Plan) -> anyhow::Result<Self> {
        if let Some(free) = available_memory() {
            let steady = memory_needed::<R>(setup);
            if steady > free {
                anyhow::bail!(
                    "the run needs about {:.1} GiB ({} trajectories of {} particles at {:.0} bytes each, {}), and this machine has {:.1} GiB available; use fewer trajectories or particles per cell, shards on several machines (run --shard), or dynamics.precision = \"f32\"",
                    steady as f64 / GIB,
                    setup.execution.trajectories,
                    setup.physics.particles,
                    steady as f64 / (setup.execution.trajectories as f64 * setup.physics.particles as f64),
                    R::NAME,
                    free as f64 / GIB
                );
            }
        }
        let pool = rayon::ThreadPoolBuilder::new().num_threads(setup.execution.threads).build()?;
        // Built one by one, so that only one f64 initial state per thread is
        // alive beside the engine's own.
        let first = setup.first_trajectory();
        let trajectories = pool.install(|| {
            (0..setup.execution.trajectories)
                .into_par_iter()
                .map(|j| Trajectory::from_state(crate::initial::initial_state(setup, first + j).convert::<R>()))
                .collect()
        });
        let within = Self::within(setup, pool.current_num_threads());
        Ok(CpuEngine { setup: setup.clone(), plan: plan.clone(), trajectories, step: 0, pool, within })
    }

    /// Threads over trajectories keep every thread busy when there are as
    /// many trajectories as threads. With fewer, a box of at least
    /// [`WITHIN_MIN_PARTICLES`] particles spreads its stream, bin and
    /// collide stages over the threads instead, one trajectory at a time
    /// (the same numbers: the stages' parallel forms give the sequential
    /// results).
    pub fn within(setup: &Setup, threads: usize) -> bool {
        threads > 1
            && (setup.execution.trajectories as usize) < threads
            && setup.domain.grid().is_some()
            && setup.physics.particles >= WITHIN_MIN_PARTICLES
    }

    /// Worker threads in use.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }
}

impl<R: Real> Engine for CpuEngine<R> {
    fn name(&self) -> String {
        if R::NAME == "f64" { "cpu".into() } else { format!("cpu ({})", R::NAME) }
    }

    fn step_count(&self) -> u64 {
        self.step
    }

    fn advance(&mut self, steps: u64) -> anyhow::Result<()> {
        let (plan, s, first) = (&self.plan, &self.setup, self.step);
        let within = self.within;
        self.pool.install(|| {
            if within {
                self.trajectories
                    .iter_mut()
                    .try_for_each(|t| (first..first + steps).try_for_each(|k| t.step(plan, s, k, true)))
            } else {
                self.trajectories
                    .par_iter_mut()
                    .try_for_each(|t| (first..first + steps).try_for_each(|k| t.step(plan, s, k, false)))
            }
        })?;
        self.step += steps;
        Ok(())
    }

    fn sample(&mut self) -> anyhow::Result<Vec<TrajSample>> {
        let (plan, s, step) = (&self.plan, &self.setup, self.step);
        let out: Vec<TrajSample> =
            self.pool.install(|| self.trajectories.par_iter_mut().map(|t| t.sample(plan, s, step)).collect());
        if let Some((j, t)) = out.iter().enumerate().find(|(_, t)| !t.energy.is_finite()) {
            let tr = &self.trajectories[j].state;
            let p = &tr.particles;
            let bad = (0..p.len())
                .find(|&i| !(p.vx[i].f64().is_finite() && p.vy[i].f64().is_finite() && p.vz[i].f64().is_finite()));
            let layer = bad.map(|i| tr.offsets.partition_point(|&o| o as usize <= i) - 1);
            return Err(diverged(self.step, tr.index as usize, layer, t.energy, ""));
        }
        Ok(out)
    }

    fn snapshot(&self) -> anyhow::Result<Vec<TrajectoryState>> {
        Ok(self.trajectories.iter().map(|t| t.state.convert::<f64>()).collect())
    }

    fn restore(&mut self, step: u64, trajectories: Vec<TrajectoryState>) -> anyhow::Result<()> {
        self.trajectories = trajectories.iter().map(|t| Trajectory::from_state(t.convert::<R>())).collect();
        self.step = step;
        Ok(())
    }

    fn memory_bytes(&self) -> u64 {
        self.trajectories.iter().map(Trajectory::bytes).sum()
    }

    fn stage_times(&self) -> StageTimes {
        let mut all = StageTimes::default();
        for t in &self.trajectories {
            all.merge(&t.times);
        }
        all
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// A box whose stream only moves (elastic, real time) streams inside
    /// bin: the same particles, offsets and counters as the stream and bin
    /// run one after the other, in 3D and planar boxes, on one thread and
    /// spread over two; a box whose velocities grow does not fuse.
    #[test]
    fn a_stream_fused_into_bin_is_the_stream_then_bin() {
        let geometry = [
            "cells = [12, 10, 8]\nlengths = [2.4, 2.0, 1.6]\nparticles_per_cell = 20",
            "cells = [30, 20]\nlengths = [6.0, 4.0]\nparticles_per_cell = 20",
        ];
        for (g, parallel) in [(geometry[0], false), (geometry[0], true), (geometry[1], false)] {
            let disks = if g == geometry[1] { "dimension = 2\n" } else { "" };
            let text = format!(
                "version = 1\n[system]\n{disks}alpha = 1.0\n[geometry]\nkind = \"box\"\n{g}\n[dynamics]\nrepresentation = \"cooling\"\ntime_step = 0.05\n"
            );
            let s = Scene::parse(&text, std::path::Path::new("fused"), &[]).unwrap().resolve().unwrap();
            let plan = Plan::new(&s);
            assert!(fuses_stream(&s, &plan));
            let (mut fused, mut apart) = (Trajectory::new(&s, 0), Trajectory::new(&s, 0));
            let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
            pool.install(|| {
                for k in 0..12 {
                    fused.step(&plan, &s, k, parallel).unwrap();
                    for &op in plan.step_ops(k, &mut apart.state.pending_half).iter() {
                        apart.run(op, &plan, &s, k, parallel).unwrap();
                    }
                }
            });
            assert!(fused.state.counters.collisions > 0);
            assert_eq!(fused.state, apart.state, "{g}, parallel {parallel}");
        }
        let steady = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [4, 4, 4]\nlengths = [0.8, 0.8, 0.8]\nparticles_per_cell = 20\n";
        let s = Scene::parse(steady, std::path::Path::new("steady"), &[]).unwrap().resolve().unwrap();
        assert!(!fuses_stream(&s, &Plan::new(&s)));
    }
}
