//! Observables of the gas's fields over the domain's cells (docs/method.md
//! §4): the transverse velocity modes at the domain's wave vectors and the
//! per-cell profiles of density, flow and temperature. Driven by the
//! [`crate::domain::Domain`]: its cells, their centres and its wave vectors.
//!
//! - ω_k⊥ = (L_x/N) Σ_c (P_y,c, P_z,c) e^{−i k·x_c}, x_c the cell centre, so
//!   that an elastic gas has ⟨|ω_k⊥|²⟩ = Λ_x²/N and the paper's Eq. (2.17)
//!   applies (slabs: k = 2πn/L_x along x);
//! - profiles per cell: density n_c/N̄_c, flow u_c = ⟨P_c⟩/⟨n_c⟩, temperature
//!   (2/3)(⟨K_c⟩ − |⟨P_c⟩|²/2⟨n_c⟩)/⟨n_c⟩ from time-averaged sums.

use super::block::BlockSums;
use crate::engine::TrajSample;
use crate::scene::Setup;
use crate::stats::{self, Estimate};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize)]
pub struct ModeResult {
    pub n: u32,
    pub k: f64,
    /// ⟨|ω_k⊥|²⟩, both transverse components.
    pub power: Estimate,
    /// Eq. (2.17) of the paper with first-Sonine η*, ζ*; None if unstable.
    pub theory: Option<f64>,
}

/// One cell's profile values. (`layer` and `x`: the slab's index and centre.)
#[derive(Clone, Debug, Serialize)]
pub struct ProfileRow {
    pub layer: u32,
    pub x: f64,
    pub density: Estimate,
    pub flow: [Estimate; 3],
    pub temperature: Estimate,
    /// A mixture: each species' fraction n_kc/n_c in this cell (empty for one component).
    pub composition: Vec<Estimate>,
}

/// The sampled transverse modes: e^{−i k·x_c} per mode and cell, and the
/// normalisation L_x/N.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Modes {
    /// cos and sin of k·x_c per mode and cell.
    phases: Vec<Vec<(f64, f64)>>,
    /// |k| per mode.
    wave_numbers: Vec<f64>,
    /// L_x/N.
    scale: f64,
}

impl Modes {
    /// The `observe.modes` smallest wave vectors of the setup's domain.
    pub fn new(s: &Setup) -> Self {
        let k = s.domain.wave_vectors(s.observation.modes);
        let phases = (k.iter())
            .map(|k| {
                (0..s.domain.cells())
                    .map(|c| {
                        let x = s.domain.cell_centre(c);
                        let kx = k[0] * x[0] + k[1] * x[1] + k[2] * x[2];
                        (kx.cos(), kx.sin())
                    })
                    .collect()
            })
            .collect();
        let wave_numbers = k.iter().map(|k| (k[0] * k[0] + k[1] * k[1] + k[2] * k[2]).sqrt()).collect();
        Modes { phases, wave_numbers, scale: s.domain.length() / s.physics.particles as f64 }
    }

    /// |ω_k⊥|² of each mode in one trajectory's sample.
    pub fn powers(&self, t: &TrajSample) -> Vec<f64> {
        let scale = self.scale;
        (self.phases.iter())
            .map(|ph| {
                let (mut yr, mut yi, mut zr, mut zi) = (0.0, 0.0, 0.0, 0.0);
                for (ls, (cos, sin)) in t.cells.iter().zip(ph) {
                    // e^{−ikx} = cos − i sin
                    yr += ls.momentum[1] * cos;
                    yi -= ls.momentum[1] * sin;
                    zr += ls.momentum[2] * cos;
                    zi -= ls.momentum[2] * sin;
                }
                scale * scale * (yr * yr + yi * yi + zr * zr + zi * zi)
            })
            .collect()
    }

    /// ⟨|ω_k⊥|²⟩ of each mode with its error, beside the theory: Eq. (2.17)
    /// for an inelastic gas, Λ_x²/N × 2T_h for an elastic one.
    pub fn results(&self, s: &Setup, blocks: &[BlockSums]) -> Vec<ModeResult> {
        let (n, l) = (s.physics.particles as f64, s.domain.length());
        (self.wave_numbers.iter().enumerate())
            .map(|(k, &kn)| ModeResult {
                n: k as u32 + 1,
                k: kn,
                power: stats::jackknife(blocks, |b| b.modes[k] / b.samples),
                // The d − 1 transverse components summed.
                theory: if s.physics.alpha < 1.0 {
                    s.hcs().transverse_mode_power(l, n, kn)
                } else {
                    Some(l * l / n * (s.physics.dimension.real() - 1.0) * s.observation.reference.temperature)
                },
            })
            .collect()
    }
}

/// The per-cell profiles, from the blocks' cell sums.
pub fn profiles(s: &Setup, blocks: &[BlockSums]) -> Vec<ProfileRow> {
    (0..s.domain.cells() as usize)
        .map(|l| {
            let density = stats::jackknife(blocks, |b| b.cells[l].count / b.samples / s.mean_per_cell());
            let flow = [0, 1, 2].map(|c| stats::jackknife(blocks, |b| b.cells[l].momentum[c] / b.cells[l].mass));
            let temperature = stats::jackknife(blocks, |b| {
                let q = &b.cells[l];
                let p = q.momentum;
                let p2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
                s.physics.dimension.temperature_of_mass(q.kinetic, p2, q.mass, q.count)
            });
            let kinds = s.physics.mixture.as_ref().map_or(0, |m| m.len());
            let composition = (0..kinds)
                .map(|k| stats::jackknife(blocks, |b| b.cell_species[l * kinds + k] / b.cells[l].count))
                .collect();
            ProfileRow {
                layer: l as u32,
                x: s.domain.cell_centre(l as u32)[0],
                density,
                flow,
                temperature,
                composition,
            }
        })
        .collect()
}
