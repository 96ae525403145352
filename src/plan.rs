//! The DSMC step as a pipeline of named stages, and the plan of which stages a
//! scene needs: the one definition of the step that both engines iterate.
//!
//! One name per stage, used for the CPU function (`cpu::stream`, …), the timer
//! in the run report, and (with the GPU engine) the WGSL file, the GPU label
//! and the benchmark id. The [`Plan`] is built once from the [`Setup`]; it owns
//! the stage order, the stream times of each step under the operator
//! splitting ([`Plan::step_ops`], [`Plan::sync_op`]), the recentre cadence, and
//! the rule by which the energy of each collide stage enters the tallies
//! ([`collide_tally`]). The engines only execute what it hands them.
//!
//! Splitting (docs/method.md §2):
//! - Lie: stream(Δs), bin, collide.
//! - Strang: stream(Δs/2), bin, collide, stream(Δs/2). The second half stream
//!   of a step and the first half of the next are fused into one stream(Δs),
//!   so the two splittings cost the same and differ in where the state is
//!   observed: a pending half stream is applied before a sample
//!   ([`Plan::sync_op`]).
//!
//! The thermostat's kicks ride on the stream stage with their own clock:
//! with `kick_every` = K they come at the streams of steps 0, K, 2K, …,
//! each worth K of that stream's time (Strang: K Δs/2 first and before a
//! sample, K Δs between), so the kicks are the same splitting on a K times
//! longer step. Samples fall on multiples of K (the scene's resolve sees to
//! it), where the kicks are whole.

use crate::dimension::Dimension;
use crate::rng::Normals;
use crate::scene::{Representation, Setup, Splitting};
use crate::state::Counters;
use serde::Serialize;
use std::time::Duration;

/// A stage of the DSMC step (docs/method.md §2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Free flight: x ← x + w (e^{γΔs} − 1)/γ, w ← w e^{γΔs}, periodic wrap.
    Stream,
    /// Layer index floor(x/Δx), count, scan, stable scatter.
    Bin,
    /// No-time-counter collisions in every layer.
    Collide,
    /// Removal of each trajectory's centre-of-mass velocity.
    Recentre,
    /// The reductions the scene samples.
    Sample,
}

impl Stage {
    pub const ALL: [Stage; 5] = [Stage::Stream, Stage::Bin, Stage::Collide, Stage::Recentre, Stage::Sample];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Stream => "stream",
            Stage::Bin => "bin",
            Stage::Collide => "collide",
            Stage::Recentre => "recentre",
            Stage::Sample => "sample",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// What the stream stage does (at least one of these).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct StreamMode {
    /// Positions move (layers).
    pub moves: bool,
    /// Velocities (and spins) grow by e^{γτ} (the steady representation).
    pub grows: bool,
    /// The white-noise thermostat kicks the velocities.
    pub kicks: bool,
    /// Uniform shear in the flow's frame: V_x −= a τ V_y (docs/method.md §13).
    pub shears: bool,
}

impl StreamMode {
    /// Homogeneous steady state: velocities grow, there are no positions.
    pub const GROW_ONLY: StreamMode = StreamMode { moves: false, grows: true, kicks: false, shears: false };
    /// Layers in the cooling representation: positions move, velocities do not grow.
    pub const MOVE_ONLY: StreamMode = StreamMode { moves: true, grows: false, kicks: false, shears: false };
    /// Layers in the steady representation: both.
    pub const MOVE_AND_GROW: StreamMode = StreamMode { moves: true, grows: true, kicks: false, shears: false };
}

/// The free flight over τ in the steady representation's growth rate γ
/// (docs/method.md §2; γ = 0 in the cooling representation):
/// w ← w e^{γτ}, x ← x + w (e^{γτ} − 1)/γ. Both engines take their
/// coefficients from here.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flight {
    /// e^{γτ}.
    pub growth: f64,
    /// e^{γτ} − 1 (by expm1: accurate for small γτ).
    pub growth_m1: f64,
    /// (e^{γτ} − 1)/γ, → τ as γ → 0.
    pub drift: f64,
}

impl Flight {
    pub fn new(gamma: f64, tau: f64) -> Flight {
        let growth_m1 = (gamma * tau).exp_m1();
        Flight { growth: (gamma * tau).exp(), growth_m1, drift: if gamma > 0.0 { growth_m1 / gamma } else { tau } }
    }
}

/// What the sample stage reduces.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SampleSpec {
    /// Peculiar-velocity moments Σc², Σc⁴.
    pub moments: bool,
    /// Per-cell sums (count, momentum, kinetic energy): needed for profiles,
    /// for the transverse modes and for a box's grid observables.
    pub cell_sums: bool,
    /// Spin moments Σs², Σs⁴, Σc²s² (rough spheres).
    pub spins: bool,
    /// A mixture's species K: per-species sums (0 for one component).
    pub species: usize,
    /// The kinetic stresses Σ c_a c_b (a sheared gas).
    pub stress: bool,
    /// The velocity marginals' histograms ([`crate::velocity_pdf`]).
    pub velocity_pdf: bool,
}

/// The stages a scene needs and their parameters.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    /// Stages executed every step, in order (Sample and Recentre run on their own period).
    pub stages: Vec<Stage>,
    /// `None` when no stage moves or grows anything (homogeneous cooling).
    pub stream: Option<StreamMode>,
    pub splitting: Splitting,
    /// Δs.
    pub time_step: f64,
    /// Recentre after every this many steps (0: never).
    pub recentre_every: u64,
    /// The kicks come at the streams of steps that are multiples of this
    /// (1 without a thermostat).
    pub kick_every: u64,
    /// How the thermostat's kicks draw their normals: the ziggurat on the
    /// CPU, Box–Muller in the GPU kernel (the GPU engine's plan says so).
    pub kick_normals: Normals,
    pub sample: SampleSpec,
}

/// One stage of one step, with what it needs to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Op {
    /// Free flight over τ, and the thermostat's kicks worth a heating time
    /// `kick` (variance ξ² kick per component; 0: none this step).
    Stream {
        tau: f64,
        kick: f64,
    },
    Bin,
    Collide,
    Recentre,
}

impl Op {
    pub fn stage(self) -> Stage {
        match self {
            Op::Stream { .. } => Stage::Stream,
            Op::Bin => Stage::Bin,
            Op::Collide => Stage::Collide,
            Op::Recentre => Stage::Recentre,
        }
    }
}

/// The operations of one step, in stage order (at most one per stage).
#[derive(Clone, Copy, Debug)]
pub struct StepOps {
    ops: [Op; 4],
    len: usize,
}

impl std::ops::Deref for StepOps {
    type Target = [Op];
    fn deref(&self) -> &[Op] {
        &self.ops[..self.len]
    }
}

impl Plan {
    pub fn new(s: &Setup) -> Plan {
        let layered = s.domain.has_positions();
        let steady = s.dynamics.representation == Representation::Steady && s.dynamics.gamma > 0.0;
        let kicks = s.physics.thermostat.is_some();
        let shears = s.physics.shear.is_some();
        let mode = StreamMode { moves: layered, grows: steady, kicks, shears };
        let stream = (layered || steady || kicks || shears).then_some(mode);
        let mut stages = Vec::new();
        if stream.is_some() {
            stages.push(Stage::Stream);
        }
        if layered {
            stages.push(Stage::Bin);
        }
        stages.push(Stage::Collide);
        // Momentum is amplified only by the velocity growth (γ > 0); the
        // kicks add some every step.
        let recentre_every = if steady || kicks { s.dynamics.recentre_every } else { 0 };
        if recentre_every > 0 {
            stages.push(Stage::Recentre);
        }
        stages.push(Stage::Sample);
        Plan {
            stages,
            stream,
            splitting: s.dynamics.splitting,
            time_step: s.dynamics.time_step,
            recentre_every,
            kick_every: s.physics.thermostat.map_or(1, |t| t.kick_every),
            kick_normals: Normals::Ziggurat,
            sample: SampleSpec {
                moments: s.observation.moments,
                // A box's grid observables come from its cell sums.
                cell_sums: s.observation.profiles || s.observation.modes > 0 || s.domain.grid().is_some(),
                spins: s.physics.roughness.is_some(),
                species: s.physics.mixture.as_ref().map_or(0, |m| m.len()),
                stress: shears,
                velocity_pdf: s.observation.velocity_pdf,
            },
        }
    }

    pub fn runs(&self, stage: Stage) -> bool {
        self.stages.contains(&stage)
    }

    /// The operations of step number `step` (0-based) for a trajectory whose
    /// Strang half stream is `pending_half` (updated for after the step).
    #[inline]
    pub fn step_ops(&self, step: u64, pending_half: &mut bool) -> StepOps {
        let dt = self.time_step;
        let mut out = StepOps { ops: [Op::Collide; 4], len: 0 };
        for &stage in &self.stages {
            let op = match stage {
                Stage::Stream => {
                    let tau = match (self.splitting, *pending_half) {
                        (Splitting::Lie, _) | (Splitting::Strang, true) => dt,
                        (Splitting::Strang, false) => 0.5 * dt,
                    };
                    Op::Stream { tau, kick: self.kick_time(step, tau) }
                }
                Stage::Bin => Op::Bin,
                Stage::Collide => Op::Collide,
                Stage::Recentre if (step + 1).is_multiple_of(self.recentre_every) => Op::Recentre,
                Stage::Recentre | Stage::Sample => continue,
            };
            out.ops[out.len] = op;
            out.len += 1;
        }
        *pending_half = self.splitting == Splitting::Strang;
        out
    }

    /// What must run before a sample after `step` steps so that the state
    /// is at a whole step: the pending Strang half stream, if any (and it is
    /// no longer pending), with the pending half of the kicks where `step`
    /// is on their clock (off it, as only a benchmark's samples may be, the
    /// kicks stay owed).
    pub fn sync_op(&self, step: u64, pending_half: &mut bool) -> Option<Op> {
        let tau = 0.5 * self.time_step;
        let op =
            (*pending_half && self.runs(Stage::Stream)).then(|| Op::Stream { tau, kick: self.kick_time(step, tau) });
        *pending_half = false;
        op
    }

    /// The time at which a stream of step `step` (0-based) ends: (step + 1)Δs
    /// with Lie, (step + ½)Δs with Strang (its half or its fused whole
    /// streams end mid-step); a sample's `sync` half stream after `step`
    /// steps ends at step Δs. The clock of the Lees–Edwards images.
    pub fn stream_end(&self, step: u64, sync: bool) -> f64 {
        let dt = self.time_step;
        match (sync, self.splitting) {
            (true, _) => step as f64 * dt,
            (false, Splitting::Lie) => (step + 1) as f64 * dt,
            (false, Splitting::Strang) => (step as f64 + 0.5) * dt,
        }
    }

    /// The heating time of the kicks in a stream over τ at `step`: K τ on
    /// the kick clock's steps, 0 between them and without a thermostat.
    #[inline]
    fn kick_time(&self, step: u64, tau: f64) -> f64 {
        match self.stream {
            Some(m) if m.kicks && step.is_multiple_of(self.kick_every) => self.kick_every as f64 * tau,
            _ => 0.0,
        }
    }
}

/// The tallies of one collide stage that lost `loss` of an energy `energy`
/// (N particles of dimension d, time step Δs): the energy after it, and the time integrals
/// of [`Counters`] (the other fields zero). The rates are referred to the
/// energy at the stage's midpoint, E − loss/2: the gas cools by ζΔs during the
/// stage, and the energy before it would bias ζ* and ν* by O(ζΔs).
#[inline]
pub fn collide_tally(energy: f64, loss: f64, dt: f64, particles: u32, d: Dimension) -> (f64, Counters) {
    let e = energy - 0.5 * loss;
    let vt = d.thermal_speed(e, particles as f64);
    (
        energy - loss,
        Counters { energy_time: e * dt, energy_speed_time: e * vt * dt, speed_time: vt * dt, ..Counters::default() },
    )
}

/// The same for the rotational energy of rough spheres: the energy after
/// the stage and Σ E_rot Δs at its midpoint ([`Counters::rot_energy_time`]).
#[inline]
pub fn rot_tally(rot_energy: f64, rot_loss: f64, dt: f64) -> (f64, f64) {
    (rot_energy - rot_loss, (rot_energy - 0.5 * rot_loss) * dt)
}

/// Time spent per stage (summed over worker threads on the CPU).
#[derive(Clone, Copy, Debug, Default)]
pub struct StageTimes(pub [Duration; 5]);

impl StageTimes {
    pub fn add(&mut self, stage: Stage, d: Duration) {
        self.0[stage.index()] += d;
    }
    pub fn get(&self, stage: Stage) -> Duration {
        self.0[stage.index()]
    }
    pub fn merge(&mut self, other: &StageTimes) {
        for (a, b) in self.0.iter_mut().zip(other.0.iter()) {
            *a += *b;
        }
    }
    /// The time spent since `earlier` (a reading of the same clock).
    pub fn since(&self, earlier: &StageTimes) -> StageTimes {
        StageTimes(std::array::from_fn(|k| self.0[k].saturating_sub(earlier.0[k])))
    }
    /// Seconds summed over all stages.
    pub fn total_seconds(&self) -> f64 {
        self.0.iter().map(|d| d.as_secs_f64()).sum()
    }
    /// (stage, seconds, share of the total) for each of `stages`, in order.
    pub fn shares(&self, stages: &[Stage]) -> Vec<(Stage, f64, f64)> {
        let total = self.total_seconds().max(1e-300);
        stages.iter().map(|s| (*s, self.get(*s).as_secs_f64(), self.get(*s).as_secs_f64() / total)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use std::path::Path;

    fn plan(s: &str) -> Plan {
        Plan::new(&Scene::parse(s, Path::new("t"), &[]).unwrap().resolve().unwrap())
    }

    #[test]
    fn stage_times_since_and_shares() {
        let ms = Duration::from_millis;
        let mut a = StageTimes::default();
        a.add(Stage::Bin, ms(10));
        let mut b = a;
        b.add(Stage::Bin, ms(30));
        b.add(Stage::Collide, ms(10));
        let d = b.since(&a);
        assert_eq!((d.get(Stage::Bin), d.get(Stage::Collide)), (ms(30), ms(10)));
        let sh = d.shares(&[Stage::Collide, Stage::Bin]);
        assert_eq!(sh.iter().map(|x| x.0).collect::<Vec<_>>(), [Stage::Collide, Stage::Bin]);
        assert!((sh[0].2 - 0.25).abs() < 1e-12 && (sh[1].1 - 0.03).abs() < 1e-12);
    }

    #[test]
    fn homogeneous_steady_has_no_positions_or_binning() {
        let p = plan("version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n");
        assert_eq!(p.stages, vec![Stage::Stream, Stage::Collide, Stage::Recentre, Stage::Sample]);
        assert_eq!(p.stream, Some(StreamMode::GROW_ONLY));
        assert!(!p.sample.cell_sums);
    }

    #[test]
    fn homogeneous_cooling_is_collisions_only() {
        let p = plan(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n[dynamics]\nrepresentation = \"cooling\"\n",
        );
        assert_eq!(p.stages, vec![Stage::Collide, Stage::Sample]);
        assert_eq!(p.stream, None);
    }

    /// Strang: a half stream first, then whole ones (the fused halves), and
    /// the pending half before a sample; Lie: whole streams, nothing pending.
    /// Recentre comes after collide every `recentre_every` steps.
    #[test]
    fn step_ops_own_the_stream_times_and_the_recentre_cadence() {
        let base = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlength_over_lc = 0.5\n[dynamics]\ntime_step = 0.01\nrecentre_every = 3\n";
        let p = plan(base);
        let mut pending = false;
        let first = p.step_ops(0, &mut pending);
        assert_eq!(&first[..], &[Op::Stream { tau: 0.005, kick: 0.0 }, Op::Bin, Op::Collide]);
        assert!(pending);
        assert_eq!(&p.step_ops(1, &mut pending)[..], &[Op::Stream { tau: 0.01, kick: 0.0 }, Op::Bin, Op::Collide]);
        assert_eq!(
            &p.step_ops(2, &mut pending)[..],
            &[Op::Stream { tau: 0.01, kick: 0.0 }, Op::Bin, Op::Collide, Op::Recentre]
        );
        assert_eq!(p.sync_op(3, &mut pending), Some(Op::Stream { tau: 0.005, kick: 0.0 }));
        assert!(!pending && p.sync_op(3, &mut pending).is_none());
        // The streams end at (k + ½)Δs, the sync at 3Δs: each ends where the next begins.
        let ends = [p.stream_end(0, false), p.stream_end(2, false), p.stream_end(3, true)];
        assert!(ends.iter().zip([0.005, 0.025, 0.03]).all(|(e, w)| (e - w).abs() < 1e-15), "{ends:?}");

        let lie = plan(&format!("{base}splitting = \"lie\"\n"));
        let mut pending = false;
        assert_eq!(
            &lie.step_ops(5, &mut pending)[..],
            &[Op::Stream { tau: 0.01, kick: 0.0 }, Op::Bin, Op::Collide, Op::Recentre]
        );
        assert!(!pending && lie.sync_op(6, &mut pending).is_none());
        assert!((lie.stream_end(5, false) - 0.06).abs() < 1e-15);

        // Nothing streams in homogeneous cooling: Strang leaves nothing to sync.
        let cool = plan(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n[dynamics]\nrepresentation = \"cooling\"\n",
        );
        let mut pending = false;
        assert_eq!(&cool.step_ops(0, &mut pending)[..], &[Op::Collide]);
        assert!(cool.sync_op(1, &mut pending).is_none());
    }

    /// Kicks every 3 steps: at the streams of steps 0, 3, 6, … worth 3 of
    /// that stream's time (Strang: half first and before a sample), none
    /// between; the recentre follows on the same clock. At a sample on the
    /// clock the heating time given is exactly the time run.
    #[test]
    fn kicks_keep_their_own_clock() {
        let cool = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n[dynamics]\nrepresentation = \"cooling\"\ntime_step = 0.01\nthermostat = { kind = \"white-noise\", strength = 0.2, kick_every = 3 }\n[observe]\nevery = 6\n";
        for (splitting, first) in [("strang", 0.015), ("lie", 0.03)] {
            let p = plan(&cool.replace("time_step", &format!("splitting = \"{splitting}\"\ntime_step")));
            assert_eq!((p.kick_every, p.recentre_every), (3, 3));
            let mut pending = false;
            let mut heated = 0.0;
            for step in 0..6u64 {
                let ops = p.step_ops(step, &mut pending);
                let Op::Stream { kick, .. } = ops[0] else { panic!("{ops:?}") };
                let want = match step {
                    0 => first,
                    3 => 0.03,
                    _ => 0.0,
                };
                assert!((kick - want).abs() < 1e-15, "{splitting}, step {step}: kick {kick}, want {want}");
                assert_eq!(ops.contains(&Op::Recentre), step % 3 == 2);
                heated += kick;
            }
            if let Some(Op::Stream { kick, .. }) = p.sync_op(6, &mut pending) {
                heated += kick;
            }
            assert!((heated - 0.06).abs() < 1e-15, "{splitting}: heated for {heated} in 0.06");
        }
    }

    #[test]
    fn collide_tally_uses_the_midpoint_energy() {
        let (after, c) = collide_tally(10.0, 2.0, 0.01, 5, Dimension::Three);
        assert_eq!(after, 8.0);
        let vt = (4.0 * 9.0 / 15.0f64).sqrt();
        assert_eq!((c.energy_time, c.speed_time, c.energy_speed_time), (0.09, vt * 0.01, 9.0 * vt * 0.01));
        assert_eq!((c.collisions, c.loss), (0, 0.0));
    }

    #[test]
    fn layered_steady_runs_everything() {
        let p = plan(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlength_over_lc = 0.5\n[observe]\nmodes = 1\n",
        );
        assert_eq!(p.stages, Stage::ALL.to_vec());
        assert_eq!(p.stream, Some(StreamMode::MOVE_AND_GROW));
        assert!(p.sample.cell_sums);
    }

    /// The effects add work only when called for: a thermostat makes the
    /// homogeneous cooling cell stream (kicks only) and recentre every step;
    /// roughness makes the sample reduce spins.
    #[test]
    fn effects_add_their_stages_only_when_called_for() {
        let cool = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n[dynamics]\nrepresentation = \"cooling\"\n";
        let p = plan(&format!("{cool}thermostat = {{ kind = \"white-noise\", strength = 0.2 }}\n"));
        assert_eq!(p.stages, vec![Stage::Stream, Stage::Collide, Stage::Recentre, Stage::Sample]);
        assert_eq!(p.stream, Some(StreamMode { moves: false, grows: false, kicks: true, shears: false }));
        assert_eq!(p.recentre_every, 1);
        assert!(!p.sample.spins);
        let rough = cool.replace("alpha = 0.9\n", "alpha = 0.9\nroughness = { beta = 0.5 }\n");
        let p = plan(&rough);
        assert_eq!(p.stages, vec![Stage::Collide, Stage::Sample]);
        assert!(p.sample.spins);
        // β = −1 is smooth: nothing changes.
        let p = plan(&cool.replace("alpha = 0.9\n", "alpha = 0.9\nroughness = { beta = -1.0 }\n"));
        assert!(!p.sample.spins);
    }
}
