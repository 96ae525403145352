//! The CPU engine's memory traffic: bytes per particle-step of each stage
//! (docs/performance.md, "The CPU engine's traffic").
//!
//! A model of the arrays each stage's passes read and write, with R the
//! bytes of a real (8 for f64), P the position components stored (0 for one
//! cell, 1 for slabs, 2 or 3 for a box), V the velocity components (3, or 2
//! for disks), S the spins (3 for rough spheres), K a mixture's species
//! byte, and a store to a line the pass has not read costing a read too
//! (write-allocate):
//!
//! - stream: each moving position read and written with its velocity read,
//!   3RP; growing velocities and spins read and written, 2R(V + S); the
//!   thermostat's kicks 2RV on the steps that kick (one in `kick_every`);
//!   the shear's V_x −= aτV_y 3R; a mixture's species read, K.
//! - bin: the count reads the positions and writes each particle's cell
//!   (RP + 8), the destinations read and write it (8), and the arrays are
//!   permuted: their values read and scattered (3R per array of P + V + S),
//!   the destinations read once per pass (4 each: one pass per array for
//!   slabs, one per kind — positions, velocities, spins — for a box), and
//!   the species (4 + 3).
//! - collide: the velocities (and spins) read, and written back where a
//!   line holds a particle that collided: a fraction f = 1 − (1 − 2c)^{64/R}
//!   of the lines, c the collisions per particle-step; the spins read on
//!   those lines only; the species read.
//! - recentre: the velocities read (the sum) and written, 2RV per
//!   `recentre_every` steps.
//!
//! A box whose stream only moves runs it inside bin's count
//! ([`super::fuses_stream`]): the stream's 3RP are then bin's, whose count
//! no longer reads the positions again (bin 3RP + 16 + …, no stream).
//!
//! The model counts what the passes move, not where it comes from: a
//! trajectory whose arrays fit in the last-level cache (the column, the
//! paper's layers) moves it between the cache and the core, and only
//! states larger than the cache go to memory. [`probe_bandwidth`] measures
//! what a stream-like pass reaches on this machine, the roofline the stages
//! are set against.

use crate::plan::{Plan, Stage};
use crate::scene::Setup;

/// Modelled bytes per particle-step of each stage that runs.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Traffic {
    pub stages: Vec<(Stage, f64)>,
}

impl Traffic {
    /// The step's bytes per particle-step.
    pub fn total(&self) -> f64 {
        self.stages.iter().map(|(_, b)| b).sum()
    }

    /// The bytes of one stage (0 when it does not run).
    pub fn of(&self, stage: Stage) -> f64 {
        self.stages.iter().find(|(s, _)| *s == stage).map_or(0.0, |(_, b)| *b)
    }
}

/// The traffic model for this scene's step in reals of `real` bytes, at
/// `collisions` per particle-step (the measured rate).
pub fn model(s: &Setup, plan: &Plan, real: usize, collisions: f64) -> Traffic {
    let r = real as f64;
    let p = s.domain.dimensions() as f64;
    let v = s.physics.dimension.count() as f64;
    let spins = if s.physics.roughness.is_some() { 3.0 } else { 0.0 };
    let k = if s.physics.mixture.is_some() { 1.0 } else { 0.0 };
    let mut stages = Vec::new();
    let fused = super::fuses_stream(s, plan);
    if let (true, Some(m), false) = (plan.runs(Stage::Stream), plan.stream, fused) {
        let mut b = 0.0;
        if m.moves {
            b += 3.0 * r * p;
        }
        if m.grows {
            b += 2.0 * r * (v + spins);
        }
        if m.kicks {
            b += 2.0 * r * v / plan.kick_every.max(1) as f64;
        }
        if m.shears || s.domain.grid().is_some_and(|g| g.lees_edwards().is_some()) {
            b += 3.0 * r;
        }
        stages.push((Stage::Stream, b + k));
    }
    if plan.runs(Stage::Bin) {
        let arrays = p + v + spins;
        let count = if fused { 3.0 * r * p } else { r * p };
        // A box permutes a kind at a time, slabs an array at a time.
        let passes =
            if s.domain.grid().is_some() { [p, v, spins].iter().filter(|&&c| c > 0.0).count() as f64 } else { arrays };
        stages.push((Stage::Bin, count + 16.0 + 4.0 * passes + 3.0 * r * arrays + 7.0 * k));
    }
    if plan.runs(Stage::Collide) {
        let f = 1.0 - (1.0 - (2.0 * collisions).min(1.0)).powf(64.0 / r);
        stages.push((Stage::Collide, r * (v + spins * f) + r * (v + spins) * f + k));
    }
    if plan.recentre_every > 0 {
        stages.push((Stage::Recentre, 2.0 * r * v / plan.recentre_every as f64 + k));
    }
    Traffic { stages }
}

/// The size of the last-level cache (Linux's sysfs), if known.
pub fn last_level_cache() -> Option<u64> {
    let dir = std::path::Path::new("/sys/devices/system/cpu/cpu0/cache");
    let mut best = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let read = |f: &str| std::fs::read_to_string(e.path().join(f)).ok();
        let (Some(level), Some(size)) = (read("level"), read("size")) else { continue };
        let (level, size) = (level.trim().parse::<u32>().ok(), size.trim());
        let bytes = match size.strip_suffix('K') {
            Some(kb) => kb.parse::<u64>().ok().map(|k| k << 10),
            None => size.strip_suffix('M').and_then(|mb| mb.parse::<u64>().ok()).map(|m| m << 20),
        };
        if let (Some(l), Some(b)) = (level, bytes)
            && best.is_none_or(|(bl, _)| l > bl)
        {
            best = Some((l, b));
        }
    }
    best.map(|(_, b)| b)
}

/// The bandwidth a stream-like pass reaches here (bytes/s) on the current
/// rayon pool: three axes of 10⁶ f64 moved by x ← x + v·dt with a wrap, as
/// `scripts/stream-bandwidth.c` does (72 MB a pass: each x read and written,
/// each v read); the median of 15 passes after 3 warm-up ones.
pub fn probe_bandwidth() -> f64 {
    use rayon::prelude::*;
    const N: usize = 1_000_000;
    const CHUNK: usize = 1 << 14;
    let mut x: Vec<Vec<f64>> = (0..3).map(|_| (0..N).map(|i| i as f64 * 1e-6).collect()).collect();
    let v: Vec<Vec<f64>> = (0..3).map(|_| vec![1e-3; N]).collect();
    let mut times = Vec::new();
    for pass in 0..18 {
        let t = std::time::Instant::now();
        for (xa, va) in x.iter_mut().zip(&v) {
            xa.par_chunks_mut(CHUNK).zip(va.par_chunks(CHUNK)).for_each(|(x, v)| {
                for (x, v) in x.iter_mut().zip(v) {
                    let y = *x + v * 0.01;
                    *x = if y >= 2.0 { y - 2.0 } else { y };
                }
            });
        }
        if pass >= 3 {
            times.push(t.elapsed().as_secs_f64());
        }
    }
    std::hint::black_box(&x);
    times.sort_by(f64::total_cmp);
    72e6 / times[times.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::Workload;

    fn traffic(w: Workload, collisions: f64) -> Traffic {
        let s = w.scene(1, None).resolve().unwrap();
        model(&s, &Plan::new(&s), 8, collisions)
    }

    /// The model's counts, by hand: the SPARTA box (3 positions, 3
    /// velocities: its stream in bin, 72 + 16 + 2 × 4 + 6 × 24 = 240; with
    /// its velocities growing, stream 72 + 48 and bin 24 + 16 + 152), the column (one
    /// position: stream 24, bin 8 + 16 + 4 × 28 = 136), one homogeneous cell
    /// (velocities growing, recentred: no bin), and collide's write-back
    /// from none (no collisions) to every line.
    #[test]
    fn the_model_counts_each_stages_arrays() {
        let b = traffic(Workload::Box3d, 0.0);
        assert_eq!((b.of(Stage::Stream), b.of(Stage::Bin), b.of(Stage::Collide)), (0.0, 240.0, 24.0));
        let mut grows = Workload::Box3d.scene(1, None);
        grows.system.alpha = Some(0.9);
        let g = grows.resolve().unwrap();
        let t = model(&g, &Plan::new(&g), 8, 0.0);
        assert_eq!((t.of(Stage::Stream), t.of(Stage::Bin)), (120.0, 192.0));
        let c = traffic(Workload::Column, 1.0);
        assert_eq!((c.of(Stage::Stream), c.of(Stage::Bin), c.of(Stage::Collide)), (24.0, 136.0, 48.0));
        let h = traffic(Workload::Homogeneous, 0.05);
        let plan = Plan::new(&Workload::Homogeneous.scene(1, None).resolve().unwrap());
        assert_eq!(h.of(Stage::Bin), 0.0);
        assert_eq!(h.of(Stage::Stream), 48.0);
        assert_eq!(h.of(Stage::Recentre), 48.0 / plan.recentre_every as f64);
        let f = 1.0 - 0.9f64.powi(8);
        assert!((h.of(Stage::Collide) - 24.0 * (1.0 + f)).abs() < 1e-12);
        // Rough spheres: spins grow in the stream and are read where pairs collided.
        let r = traffic(Workload::Rough, 0.05);
        assert_eq!(r.of(Stage::Stream), 96.0);
        assert!((r.of(Stage::Collide) - (24.0 + 24.0 * f + 48.0 * f)).abs() < 1e-12);
        assert!((b.total() - 264.0).abs() < 1e-12);
    }

    #[test]
    fn the_probe_measures_a_finite_bandwidth() {
        let bw = probe_bandwidth();
        assert!(bw.is_finite() && bw > 1e8, "{bw}");
        assert!(last_level_cache().is_none_or(|c| c >= 1 << 16));
    }
}
