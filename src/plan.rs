//! The DSMC step as a pipeline of named stages, and the plan of which stages a
//! scene needs.
//!
//! One name per stage, used for the CPU function (`cpu::stream`, …), the timer
//! in the run report, and (with the GPU engine) the WGSL file and GPU label.
//! The [`Plan`] is built once from the [`Setup`]; nothing decides per step
//! whether a stage is needed.

use crate::scene::{Representation, Setup, Splitting};
use serde::Serialize;
use std::time::Duration;

/// A stage of the DSMC step (SPEC §2).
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

/// What the stream stage does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Flight {
    /// Homogeneous steady state: velocities grow, there are no positions.
    GrowOnly,
    /// Layers in the cooling representation: positions move, velocities do not grow.
    MoveOnly,
    /// Layers in the steady representation: both.
    MoveAndGrow,
}

/// What the sample stage reduces.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SampleSpec {
    /// Peculiar-velocity moments Σc², Σc⁴.
    pub moments: bool,
    /// Per-layer sums (count, momentum, kinetic energy): needed for profiles
    /// and for the transverse modes.
    pub layer_sums: bool,
}

/// The stages a scene needs and their parameters.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    /// Stages executed every step, in order (Sample and Recentre run on their own period).
    pub stages: Vec<Stage>,
    /// `None` when no stage moves or grows anything (homogeneous cooling).
    pub flight: Option<Flight>,
    pub splitting: Splitting,
    pub recentre_every: u64,
    pub sample: SampleSpec,
}

impl Plan {
    pub fn new(s: &Setup) -> Plan {
        let layered = s.is_layered();
        let steady = s.representation == Representation::Steady && s.gamma > 0.0;
        let flight = match (layered, steady) {
            (false, false) => None,
            (false, true) => Some(Flight::GrowOnly),
            (true, false) => Some(Flight::MoveOnly),
            (true, true) => Some(Flight::MoveAndGrow),
        };
        let mut stages = Vec::new();
        if flight.is_some() {
            stages.push(Stage::Stream);
        }
        if layered {
            stages.push(Stage::Bin);
        }
        stages.push(Stage::Collide);
        // Momentum is amplified only by the velocity growth (γ > 0).
        let recentre_every = if steady { s.recentre_every } else { 0 };
        if recentre_every > 0 {
            stages.push(Stage::Recentre);
        }
        stages.push(Stage::Sample);
        Plan {
            stages,
            flight,
            splitting: s.splitting,
            recentre_every,
            sample: SampleSpec { moments: s.moments, layer_sums: s.profiles || s.modes > 0 },
        }
    }

    pub fn runs(&self, stage: Stage) -> bool {
        self.stages.contains(&stage)
    }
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
        assert_eq!(p.flight, Some(Flight::GrowOnly));
        assert!(!p.sample.layer_sums);
    }

    #[test]
    fn homogeneous_cooling_is_collisions_only() {
        let p = plan(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n[dynamics]\nrepresentation = \"cooling\"\n",
        );
        assert_eq!(p.stages, vec![Stage::Collide, Stage::Sample]);
        assert_eq!(p.flight, None);
    }

    #[test]
    fn layered_steady_runs_everything() {
        let p = plan(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlength_over_lc = 0.5\n[observe]\nmodes = 1\n",
        );
        assert_eq!(p.stages, Stage::ALL.to_vec());
        assert_eq!(p.flight, Some(Flight::MoveAndGrow));
        assert!(p.sample.layer_sums);
    }
}
