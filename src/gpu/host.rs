//! What the GPU engine's host computes from the numbers it reads back at a
//! sample: per-trajectory [`TrajSample`]s from the per-cell f32 sums of the
//! `sample` kernel and the tallies of `collide` and `bin`, added up in f64.
//! Pure functions of the read-back data, so they are tested without an
//! adapter.
//!
//! Between samples the device accumulates only the energy lost per cell,
//! not its split over the steps; [`interval_tally`] rebuilds the energy at
//! each collide stage (for ζ*, ν*) assuming an even split, an
//! O((ζ K Δs)²) approximation for K steps between samples, with the same
//! midpoint rule as the CPU engine ([`collide_tally`]). The thermostat's
//! heat is not tallied on the device either: it is what the energy balance
//! of the interval leaves (E_now − E_last + loss), split in proportion to
//! the stream times. Rough spheres' rotational energy is rebuilt likewise.

use super::params::{CellSample, TrajSums};
use crate::engine::{CellSums, STRESS_PAIRS, SpeciesSums, TrajSample, diverged};
use crate::plan::{Plan, collide_tally, rot_tally};
use crate::scene::Setup;
use crate::state::Counters;

/// The buffers read back at a sample, trajectory-major (M entries per
/// trajectory, one for `jumps`; a mixture's sums M K, species-minor).
pub struct Readback<'a> {
    pub sums: &'a [CellSample],
    pub collisions: &'a [u32],
    pub loss: &'a [f32],
    /// Rough spheres' rotational loss (empty for smooth ones).
    pub rot_loss: &'a [f32],
    pub raises: &'a [u32],
    pub jumps: &'a [u32],
    /// A mixture's tallies, M (K K + K) words per trajectory
    /// (`resources::species_tally_words`; empty for one component).
    pub species_tally: &'a [u32],
    /// A sheared gas's Σ w_a w_b per cell, 6 per (trajectory, cell) (empty otherwise).
    pub stress: &'a [f32],
}

/// The time integrals of [`Counters`] over the steps since the last sample,
/// given the energy then, the stream time τ of each step (0 where the plan
/// streams nothing), the total loss of the interval and the thermostat's
/// total heat (0 without one).
pub fn interval_tally(energy: f64, taus: &[f64], total_loss: f64, heat: f64, s: &Setup) -> Counters {
    let mut c = Counters::default();
    if taus.is_empty() {
        return c;
    }
    let per = total_loss / taus.len() as f64;
    let heat_rate = if heat != 0.0 { heat / taus.iter().sum::<f64>() } else { 0.0 };
    let mut e = energy;
    for tau in taus {
        // The stream multiplies the energy by e^{2γτ} (and the kicks add some).
        e *= (2.0 * s.dynamics.gamma * tau).exp();
        if heat_rate != 0.0 {
            e += heat_rate * tau;
        }
        let (after, t) = collide_tally(e, per, s.dynamics.time_step, s.physics.particles, s.physics.dimension);
        c.energy_time += t.energy_time;
        c.energy_speed_time += t.energy_speed_time;
        c.speed_time += t.speed_time;
        e = after;
    }
    c
}

/// Σ E_rot Δs over the interval ([`Counters::rot_energy_time`]), rebuilt
/// like [`interval_tally`] from the rotational energy at the last sample and
/// the interval's rotational loss.
pub fn interval_rot_tally(rot_energy: f64, taus: &[f64], total_rot_loss: f64, s: &Setup) -> f64 {
    let per = total_rot_loss / taus.len().max(1) as f64;
    let (mut e, mut sum) = (rot_energy, 0.0);
    for tau in taus {
        e *= (2.0 * s.dynamics.gamma * tau).exp();
        let (after, t) = rot_tally(e, per, s.dynamics.time_step);
        sum += t;
        e = after;
    }
    sum
}

/// Each trajectory's energies at the last sample, updated to this one's.
pub struct Energies<'a> {
    pub energy: &'a mut [f64],
    /// Rough spheres' rotational energy (ignored for smooth ones).
    pub rot_energy: &'a mut [f64],
}

/// One trajectory's sums at a sample, however the device gave them.
struct Sums {
    /// Energy, momentum, Σ|w|⁴, spins and per-cell sums (where asked for).
    ts: TrajSample,
    loss: f64,
    rot_loss: f64,
    collisions: u64,
    raises: u64,
    jumps: u32,
    /// The first cell whose kinetic energy is not finite, if known.
    bad_cell: Option<usize>,
}

/// One [`TrajSample`] per trajectory at step `step`. `last` holds each
/// trajectory's energies at the last sample and is updated to this one's;
/// `taus` are the stream times since then. A non-finite energy is the
/// divergence error, naming the first cell whose sum is not finite.
pub fn trajectory_samples(
    s: &Setup,
    plan: &Plan,
    step: u64,
    r: &Readback,
    last: Energies,
    taus: &[f64],
) -> anyhow::Result<Vec<TrajSample>> {
    let (m, t) = (s.domain.cells() as usize, s.execution.trajectories as usize);
    let masses = s.physics.mixture.as_ref().map(|x| x.masses());
    let k = masses.as_ref().map_or(1, |x| x.len());
    let sums = (0..t).map(|j| {
        let cells = j * m..(j + 1) * m;
        let layer = &r.sums[j * m * k..(j + 1) * m * k];
        let mut ts = TrajSample::default();
        for ls in layer {
            ts.energy += ls.kinetic as f64;
            for c in 0..3 {
                ts.momentum[c] += ls.momentum[c] as f64;
            }
            ts.c4 += ls.w4 as f64;
            if plan.sample.spins {
                ts.spin.s2 += ls.s2 as f64;
                ts.spin.s4 += ls.s4 as f64;
                ts.spin.c2s2 += ls.w2s2 as f64;
            }
        }
        if !r.stress.is_empty() {
            let k = super::params::STRESS_SUMS as usize;
            let mut raw = [0.0f64; super::params::STRESS_SUMS as usize];
            for cell in r.stress[k * j * m..k * (j + 1) * m].chunks(k) {
                raw.iter_mut().zip(cell).for_each(|(q, x)| *q += *x as f64);
            }
            // About the mean velocity W = P/N: Σ c_a c_b = Σ w_a w_b − P_a P_b/N,
            // Σ c_a⁴ = Σ w_a⁴ − 4W Σ w_a³ + 6W² Σ w_a² − 3N W⁴.
            let (p, n) = (ts.momentum, s.physics.particles as f64);
            for ((q, (a, b)), x) in ts.stress.iter_mut().zip(STRESS_PAIRS).zip(&raw) {
                *q = x - p[a] * p[b] / n;
            }
            for (a, q) in ts.axis4.iter_mut().enumerate() {
                let w = p[a] / n;
                *q = raw[9 + a] - 4.0 * w * raw[6 + a] + 6.0 * w * w * raw[a] - 3.0 * n * w.powi(4);
            }
        }
        if let Some(masses) = &masses {
            mixture_sums(&mut ts, plan, layer, masses);
            let words = super::resources::species_tally_words(k as u64) as usize;
            let tally = &r.species_tally[j * m * words..(j + 1) * m * words];
            (ts.counters.pair_collisions, ts.counters.species_energy) = species_tallies(tally, k);
        } else if plan.sample.cell_sums {
            if !r.stress.is_empty() {
                // Each cell's Σ c_a c_b about its own mean: Σ w_a w_b − P_a P_b/n_c.
                let w = super::params::STRESS_SUMS as usize;
                let sums = r.stress[w * j * m..w * (j + 1) * m].chunks(w).zip(layer);
                ts.cell_stress = sums
                    .map(|(raw, ls)| {
                        let (p, n) = (ls.momentum.map(|x| x as f64), (ls.count as f64).max(1.0));
                        std::array::from_fn(|q| {
                            let (a, b) = STRESS_PAIRS[q];
                            raw[q] as f64 - p[a] * p[b] / n
                        })
                    })
                    .collect();
            }
            ts.cells = layer
                .iter()
                .map(|ls| CellSums {
                    count: ls.count as f64,
                    mass: ls.count as f64,
                    momentum: ls.momentum.map(|x| x as f64),
                    kinetic: ls.kinetic as f64,
                })
                .collect();
        }
        let rot_loss =
            if s.physics.roughness.is_some() { r.rot_loss[cells.clone()].iter().map(|x| *x as f64).sum() } else { 0.0 };
        // Looked for only where the sum is not finite (the divergence error).
        let bad_cell = if ts.energy.is_finite() {
            None
        } else {
            layer.iter().position(|ls| !ls.kinetic.is_finite()).map(|c| c / k)
        };
        Sums {
            bad_cell,
            ts,
            loss: r.loss[cells.clone()].iter().map(|x| *x as f64).sum(),
            rot_loss,
            collisions: r.collisions[cells.clone()].iter().map(|x| *x as u64).sum(),
            raises: r.raises[cells].iter().map(|x| *x as u64).sum(),
            jumps: r.jumps[j],
        }
    });
    finish(s, plan, step, sums, last, taus)
}

/// A mixture's species sums (the cells' sums per species, `layer`: M K
/// of them) and, where the plan samples cells, its cell sums weighted by
/// the masses (Σ m, Σ √m w) and its counts per species.
fn mixture_sums(ts: &mut TrajSample, plan: &Plan, layer: &[CellSample], masses: &[f64]) {
    let k = masses.len();
    if plan.sample.species > 0 {
        ts.species = vec![SpeciesSums::default(); k];
        for (q, ls) in layer.iter().enumerate() {
            let sp = &mut ts.species[q % k];
            sp.count += ls.count as f64;
            (0..3).for_each(|c| sp.w[c] += ls.momentum[c] as f64);
            sp.w2 += 2.0 * ls.kinetic as f64;
            sp.w4 += ls.w4 as f64;
        }
    }
    if plan.sample.cell_sums {
        ts.cell_species = layer.iter().map(|ls| ls.count as f64).collect();
        ts.cells = layer
            .chunks(k)
            .map(|cell| {
                let mut c = CellSums::default();
                for (ls, &mass) in cell.iter().zip(masses) {
                    let n = ls.count as f64;
                    c.count += n;
                    c.mass += mass * n;
                    (0..3).for_each(|a| c.momentum[a] += mass.sqrt() * ls.momentum[a] as f64);
                    c.kinetic += ls.kinetic as f64;
                }
                c
            })
            .collect();
    }
}

/// A trajectory's pair-class collisions (K × K, at k ≤ l) and species
/// energy changes from its cells' tallies (K K counts, then K f32 bits).
pub fn species_tallies(tally: &[u32], k: usize) -> (Vec<u64>, Vec<f64>) {
    let (mut pairs, mut energy) = (vec![0u64; k * k], vec![0.0f64; k]);
    for cell in tally.chunks(k * k + k) {
        pairs.iter_mut().zip(&cell[..k * k]).for_each(|(p, &c)| *p += c as u64);
        energy.iter_mut().zip(&cell[k * k..]).for_each(|(e, &b)| *e += f32::from_bits(b) as f64);
    }
    (pairs, energy)
}

/// Each trajectory's velocity-marginal sums from the particles read back at
/// the sample (`particles`: per trajectory N × (x, w_x, w_y, w_z) in f32),
/// by the function the CPU's sample stage calls.
pub fn add_velocity_pdf(s: &Setup, particles: &[f32], samples: &mut [TrajSample]) {
    let n = s.physics.particles as usize;
    for (ts, p) in samples.iter_mut().zip(particles.chunks_exact(4 * n)) {
        let v = |i: usize| [p[4 * i + 1] as f64, p[4 * i + 2] as f64, p[4 * i + 3] as f64];
        ts.velocity_pdf = crate::velocity_pdf::sample_sums(s.physics.dimension, n, v);
    }
}

/// [`trajectory_samples`] from the per-trajectory sums of the sample
/// kernel's variant `REDUCE` (no per-cell sums: the plan must not ask for
/// them) and the multi-cell jumps.
pub fn reduced_samples(
    s: &Setup,
    plan: &Plan,
    step: u64,
    sums: &[TrajSums],
    jumps: &[u32],
    last: Energies,
    taus: &[f64],
) -> anyhow::Result<Vec<TrajSample>> {
    debug_assert!(!plan.sample.cell_sums);
    let sums = sums.iter().zip(jumps).map(|(r, &jumps)| {
        let f = |k: usize| r.sums[k][0] as f64 + r.sums[k][1] as f64;
        let count = |c: [u32; 2]| c[0] as u64 | (c[1] as u64) << 32;
        let mut ts = TrajSample { energy: f(3), momentum: [f(0), f(1), f(2)], c4: f(4), ..TrajSample::default() };
        if plan.sample.spins {
            (ts.spin.s2, ts.spin.s4, ts.spin.c2s2) = (f(5), f(6), f(7));
        }
        Sums {
            ts,
            loss: f(8),
            rot_loss: if s.physics.roughness.is_some() { f(9) } else { 0.0 },
            collisions: count(r.collisions),
            raises: count(r.raises),
            jumps,
            bad_cell: (r.bad_cell != u32::MAX).then_some(r.bad_cell as usize),
        }
    });
    finish(s, plan, step, sums, last, taus)
}

/// The samples from each trajectory's sums: the divergence check, the
/// moments, the interval's counters and time integrals.
fn finish(
    s: &Setup,
    plan: &Plan,
    step: u64,
    sums: impl Iterator<Item = Sums>,
    last: Energies,
    taus: &[f64],
) -> anyhow::Result<Vec<TrajSample>> {
    let n = s.physics.particles as f64;
    let mut out = Vec::with_capacity(s.execution.trajectories as usize);
    for (j, (mut sum, e_last)) in sums.zip(last.energy.iter_mut()).enumerate() {
        let ts = &mut sum.ts;
        if !ts.energy.is_finite() {
            return Err(diverged(step, s.first_trajectory() as usize + j, sum.bad_cell, ts.energy, " on the GPU"));
        }
        let p2: f64 = ts.momentum.iter().map(|p| p * p).sum();
        if plan.sample.moments {
            // c = w − W with W ≈ 0 (recentred, or conserved at zero):
            // Σc² = 2E − |P|²/N exactly, and Σc⁴ = Σ|w|⁴ up to O(|W|/v_T),
            // where |W|/v_T is of the order of the f32 round-off the
            // recentre stage removes.
            ts.c2 = 2.0 * ts.energy - p2 / n;
        } else {
            ts.c4 = 0.0;
        }
        // The thermostat's heat: what the balance of the interval leaves
        // (the energy was not grown: a thermostat runs in real time).
        // So is the shear's work (real time too).
        let heat = if plan.stream.is_some_and(|m| m.kicks || m.shears) { ts.energy - *e_last + sum.loss } else { 0.0 };
        let time = interval_tally(*e_last, taus, sum.loss, heat, s);
        let mut rot_energy_time = 0.0;
        if let Some(rough) = s.physics.roughness {
            rot_energy_time = interval_rot_tally(last.rot_energy[j], taus, sum.rot_loss, s);
            last.rot_energy[j] = rough.rotational_energy(ts.spin.s2);
        }
        let (pair_collisions, species_energy) =
            (std::mem::take(&mut ts.counters.pair_collisions), std::mem::take(&mut ts.counters.species_energy));
        ts.counters = Counters {
            pair_collisions,
            species_energy,
            collisions: sum.collisions,
            loss: sum.loss,
            rot_loss: sum.rot_loss,
            rot_energy_time,
            gmax_raises: sum.raises,
            multi_layer_crossings: sum.jumps as u64,
            ..time
        };
        *e_last = ts.energy;
        out.push(sum.ts);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use std::path::Path;

    fn setup(extra: &str) -> Setup {
        let text = format!(
            "version = 1\n[system]\nalpha = 0.8\n[geometry]\nkind = \"layers\"\nlayer_width = 0.04\nlength = 0.08\nparticles_per_cell = 3\n[run]\ntrajectories = 2\n{extra}"
        );
        Scene::parse(&text, Path::new("t"), &[]).unwrap().resolve().unwrap()
    }

    /// Three steps with the loss split evenly, written out by hand: the energy
    /// grows by f = e^{2γΔs}, then the collide stage's midpoint is taken.
    #[test]
    fn interval_tally_rebuilds_the_midpoint_energies_of_an_even_split() {
        let s = setup("");
        let taus = [s.dynamics.time_step, s.dynamics.time_step, s.dynamics.time_step];
        let (e0, loss) = (7.0, 0.3);
        let c = interval_tally(e0, &taus, loss, 0.0, &s);
        let f = (2.0 * s.dynamics.gamma * s.dynamics.time_step).exp();
        let mid1 = e0 * f - 0.05;
        let mid2 = (e0 * f - 0.1) * f - 0.05;
        let mid3 = ((e0 * f - 0.1) * f - 0.1) * f - 0.05;
        let dt = s.dynamics.time_step;
        assert!((c.energy_time - (mid1 + mid2 + mid3) * dt).abs() < 1e-14, "{c:?}");
        let vt = |e: f64| (4.0 * e / (3.0 * s.physics.particles as f64)).sqrt();
        assert!((c.speed_time - (vt(mid1) + vt(mid2) + vt(mid3)) * dt).abs() < 1e-14);
        let evt = mid1 * vt(mid1) + mid2 * vt(mid2) + mid3 * vt(mid3);
        assert!((c.energy_speed_time - evt * dt).abs() < 1e-13);
        assert_eq!((c.collisions, c.loss), (0, 0.0));
        // Without loss and growth the integrals are E0 K Δs and v_T K Δs.
        let cooling = setup("[dynamics]\nrepresentation = \"cooling\"\n");
        let c = interval_tally(e0, &taus, 0.0, 0.0, &cooling);
        let vt = (4.0 * e0 / (3.0 * cooling.physics.particles as f64)).sqrt();
        assert!((c.energy_time - 3.0 * e0 * cooling.dynamics.time_step).abs() < 1e-15);
        assert!((c.speed_time - 3.0 * vt * cooling.dynamics.time_step).abs() < 1e-15);
        assert_eq!(interval_tally(e0, &[], loss, 0.0, &s), Counters::default());
    }

    fn sums(kinetic: &[f32]) -> Vec<CellSample> {
        kinetic
            .iter()
            .enumerate()
            .map(|(k, &e)| CellSample {
                momentum: [0.5, -0.25, k as f32],
                kinetic: e,
                w4: 2.0 * e,
                count: 3,
                ..CellSample::default()
            })
            .collect()
    }

    #[test]
    fn samples_add_the_layers_of_each_trajectory_in_f64() {
        let s = setup("[observe]\nprofiles = true\n");
        let plan = Plan::new(&s);
        let (m, t) = (s.domain.cells() as usize, s.execution.trajectories as usize);
        assert_eq!((m, t), (2, 2));
        let sums = sums(&[1.0, 2.0, 3.0, 4.5]);
        let r = Readback {
            sums: &sums,
            collisions: &[1, 2, 3, 4],
            loss: &[0.25, 0.25, 0.5, 0.0],
            rot_loss: &[],
            raises: &[0, 1, 0, 0],
            jumps: &[0, 5],
            species_tally: &[],
            stress: &[],
        };
        let mut energy = vec![3.2, 7.6];
        let last = Energies { energy: &mut energy, rot_energy: &mut [] };
        let out = trajectory_samples(&s, &plan, 10, &r, last, &[s.dynamics.time_step]).unwrap();
        assert_eq!(energy, vec![3.0, 7.5]);
        assert_eq!((out[0].energy, out[1].energy), (3.0, 7.5));
        assert_eq!(out[1].momentum, [1.0, -0.5, 5.0]);
        // Σc² = 2E − |P|²/N.
        let p2 = 1.0 + 0.25 + 25.0;
        assert_eq!(out[1].c2, 2.0 * 7.5 - p2 / s.physics.particles as f64);
        assert_eq!(out[1].c4, 15.0);
        assert_eq!((out[0].counters.collisions, out[1].counters.collisions), (3, 7));
        assert_eq!((out[0].counters.gmax_raises, out[1].counters.multi_layer_crossings), (1, 5));
        assert_eq!(out[0].counters.loss, 0.5);
        assert_eq!(out[0].counters.energy_time, interval_tally(3.2, &[s.dynamics.time_step], 0.5, 0.0, &s).energy_time);
        assert_eq!(out[1].cells.len(), 2);
        assert_eq!(out[1].cells[1].kinetic, 4.5);
    }

    /// The reduced sums: each hi + lo in f64, the counts as 64-bit words,
    /// and the kernel's named cell in the divergence error.
    #[test]
    fn reduced_samples_add_hi_and_lo_and_name_the_bad_cell() {
        let s = setup("");
        let plan = Plan::new(&s);
        let mut a = TrajSums { bad_cell: u32::MAX, collisions: [5, 1], raises: [7, 0], ..TrajSums::default() };
        a.sums[3] = [2.5, 1e-9];
        a.sums[0] = [0.25, -1e-10];
        a.sums[8] = [0.5, 2e-9];
        let mut b = TrajSums { bad_cell: 1, ..TrajSums::default() };
        b.sums[3] = [f32::NAN, 0.0];
        let mut energy = vec![3.0, 3.0];
        let last = Energies { energy: &mut energy, rot_energy: &mut [] };
        let taus = [s.dynamics.time_step];
        let out = reduced_samples(&s, &plan, 9, &[a, a], &[0, 4], last, &taus).unwrap();
        assert_eq!(out[0].energy, 2.5 + 1e-9f32 as f64);
        assert_eq!(out[0].momentum[0], 0.25 + (-1e-10f32) as f64);
        assert_eq!(out[0].counters.collisions, 5 + (1 << 32));
        assert_eq!((out[0].counters.gmax_raises, out[1].counters.multi_layer_crossings), (7, 4));
        assert_eq!(out[0].counters.loss, 0.5 + 2e-9f32 as f64);
        assert_eq!(energy[0], out[0].energy);
        let last = Energies { energy: &mut energy, rot_energy: &mut [] };
        let e = reduced_samples(&s, &plan, 9, &[a, b], &[0, 0], last, &taus).unwrap_err().to_string();
        assert!(e.starts_with("step 9, trajectory 1, cell 1: the kinetic energy is NaN on the GPU"), "{e}");
    }

    #[test]
    fn a_non_finite_layer_is_the_divergence_error() {
        let s = setup("");
        let plan = Plan::new(&s);
        let sums = sums(&[1.0, 2.0, f32::NAN, 4.0]);
        let r = Readback {
            sums: &sums,
            collisions: &[0; 4],
            loss: &[0.0; 4],
            rot_loss: &[],
            raises: &[0; 4],
            jumps: &[0; 2],
            species_tally: &[],
            stress: &[],
        };
        let last = Energies { energy: &mut [1.0, 1.0], rot_energy: &mut [] };
        let e = trajectory_samples(&s, &plan, 42, &r, last, &[]).unwrap_err().to_string();
        assert!(e.starts_with("step 42, trajectory 1, cell 0: the kinetic energy is NaN on the GPU"), "{e}");
    }
}
