//! Granular mixtures (docs/method.md §12): the species of a gas — their
//! masses m_k, diameters σ_k and numbers N_k — and the matrix of normal
//! restitution coefficients α_kl, with the coefficients of the collision
//! rule derived from them here, once, for both the engine and the theory.
//!
//! Units: masses in the unit m, diameters in the unit σ, lengths in
//! ℓ0 = 1/(n σ^{d−1}) with n the total number density, T_h = 1/2
//! (v_h = (2T_h/m)^{1/2} = 1). A one-component gas is one species of mass
//! 1 and diameter 1, and stores no species at all.
//!
//! A mixture's particles store w = √m v (`Particles`): Σw²/2 is then the
//! kinetic energy, so every energy-based stage and observer (T, ε, σ_E, the
//! steady representation's growth, the loss tallies) needs no masses. With
//! σ_kl = (σ_k + σ_l)/2 and g = v_i − v_j, a pair of species (k, l)
//! collides at the rate β₁ σ_kl^{d−1}|g| per unit density, and
//!
//!   v_i′ = v_i − (m_l/(m_k + m_l))(1 + α_kl)(g·σ̂)σ̂,
//!   v_j′ = v_j + (m_k/(m_k + m_l))(1 + α_kl)(g·σ̂)σ̂,
//!
//! which conserves m_k v_i + m_l v_j and loses (μ_kl/2)(1 − α_kl²)(g·σ̂)²,
//! μ_kl = m_k m_l/(m_k + m_l). In w: w_i −= c_kl (g·σ̂)σ̂, w_j += c_lk (g·σ̂)σ̂,
//! c_kl = √m_k m_l (1 + α_kl)/(m_k + m_l) ((1 + α)/2 for equal unit masses).

use crate::dimension::Dimension;
use serde::{Deserialize, Serialize};

/// The most species a mixture may have (the species index is a byte).
pub const MAX_SPECIES: usize = 16;

/// One species of a mixture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Species {
    pub name: String,
    /// m_k in the unit m.
    pub mass: f64,
    /// σ_k in the unit σ.
    pub diameter: f64,
    /// N_k per trajectory.
    pub particles: u32,
}

/// The species of a gas and their restitution matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mixture {
    pub species: Vec<Species>,
    /// α_kl, row-major K × K, symmetric.
    pub restitution: Vec<f64>,
}

/// The collision rule of one pair of species (k, l), as the collide stage
/// reads it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairRule {
    /// σ_kl^{d−1}: the pair's cross-section relative to σ^{d−1}.
    pub weight: f64,
    /// c_kl = √m_k m_l (1 + α_kl)/(m_k + m_l): w_i −= c_kl (g·σ̂)σ̂.
    pub kick_first: f64,
    /// c_lk: w_j += c_lk (g·σ̂)σ̂.
    pub kick_second: f64,
    /// (μ_kl/2)(1 − α_kl²): the energy lost per (g·σ̂)².
    pub loss: f64,
}

impl Mixture {
    /// K, the number of species.
    pub fn len(&self) -> usize {
        self.species.len()
    }

    pub fn is_empty(&self) -> bool {
        self.species.is_empty()
    }

    /// α_kl.
    pub fn alpha(&self, k: usize, l: usize) -> f64 {
        self.restitution[k * self.len() + l]
    }

    /// N = Σ N_k.
    pub fn particles(&self) -> u32 {
        self.species.iter().map(|s| s.particles).sum()
    }

    /// The number fractions x_k = N_k/N.
    pub fn fractions(&self) -> Vec<f64> {
        let n = self.particles() as f64;
        self.species.iter().map(|s| s.particles as f64 / n).collect()
    }

    /// Σ m_k N_k.
    pub fn total_mass(&self) -> f64 {
        self.species.iter().map(|s| s.mass * s.particles as f64).sum()
    }

    /// m_k per species.
    pub fn masses(&self) -> Vec<f64> {
        self.species.iter().map(|s| s.mass).collect()
    }

    /// 1/√m_k per species: v = w/√m.
    pub fn inverse_sqrt_masses(&self) -> Vec<f64> {
        self.species.iter().map(|s| 1.0 / s.mass.sqrt()).collect()
    }

    /// √m_k per species.
    pub fn sqrt_masses(&self) -> Vec<f64> {
        self.species.iter().map(|s| s.mass.sqrt()).collect()
    }

    /// The species index of each of N particles: N_0 of species 0, then N_1
    /// of species 1, and so on (a homogeneous cell's pairs are drawn
    /// uniformly, so the order does not matter).
    pub fn assignment(&self) -> Vec<u8> {
        (self.species.iter().enumerate())
            .flat_map(|(k, s)| std::iter::repeat_n(k as u8, s.particles as usize))
            .collect()
    }

    /// The K × K collision rules in d dimensions (row-major).
    pub fn rules(&self, d: Dimension) -> Vec<PairRule> {
        let k = self.len();
        let mut out = Vec::with_capacity(k * k);
        for a in 0..k {
            for b in 0..k {
                let (sa, sb) = (&self.species[a], &self.species[b]);
                let alpha = self.alpha(a, b);
                let sigma = 0.5 * (sa.diameter + sb.diameter);
                let total = sa.mass + sb.mass;
                out.push(PairRule {
                    weight: sigma.powi(d.count() as i32 - 1),
                    kick_first: sa.mass.sqrt() * sb.mass * (1.0 + alpha) / total,
                    kick_second: sb.mass.sqrt() * sa.mass * (1.0 + alpha) / total,
                    loss: 0.5 * (sa.mass * sb.mass / total) * (1.0 - alpha * alpha),
                });
            }
        }
        out
    }

    /// The largest σ_kl^{d−1}/√m_min: scales a one-component gas's initial
    /// g_max (an underestimate is raised at once; this only saves raises).
    pub fn gmax_scale(&self, d: Dimension) -> f64 {
        let w = self.rules(d).iter().map(|r| r.weight).fold(0.0, f64::max);
        let m = self.species.iter().map(|s| s.mass).fold(f64::INFINITY, f64::min);
        w / m.sqrt()
    }

    /// The species' names, "a, b, c".
    pub fn names(&self) -> String {
        self.species.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binary(m2: f64, s2: f64, alpha: [f64; 3]) -> Mixture {
        Mixture {
            species: vec![
                Species { name: "a".into(), mass: 1.0, diameter: 1.0, particles: 3 },
                Species { name: "b".into(), mass: m2, diameter: s2, particles: 2 },
            ],
            restitution: vec![alpha[0], alpha[1], alpha[1], alpha[2]],
        }
    }

    /// Equal unit masses give the one-component rule's (1 + α)/2 and
    /// (1 − α²)/4; unequal ones conserve momentum, m_k Δv_i = −m_l Δv_j.
    #[test]
    fn pair_rules_reduce_to_one_component_and_conserve_momentum() {
        let r = binary(1.0, 1.0, [0.8, 0.8, 0.8]).rules(Dimension::Three);
        for p in &r {
            assert_eq!((p.weight, p.kick_first, p.kick_second), (1.0, 0.9, 0.9));
            assert!((p.loss - 0.25 * (1.0 - 0.64)).abs() < 1e-16);
        }
        let m = binary(4.0, 2.0, [0.9, 0.7, 0.5]);
        let r = m.rules(Dimension::Two);
        let ab = r[1];
        // Δv_i = −c_ab/√m_a, Δv_j = c_ba/√m_b: m_a Δv_i + m_b Δv_j = 0.
        let (dva, dvb) = (-ab.kick_first / 1.0, ab.kick_second / 2.0);
        assert!((1.0 * dva + 4.0 * dvb).abs() < 1e-15);
        assert!((ab.weight - 1.5).abs() < 1e-15, "sigma_ab^(d-1) = 1.5 for disks");
        assert_eq!(m.assignment(), vec![0, 0, 0, 1, 1]);
        assert!((m.total_mass() - 11.0).abs() < 1e-15);
    }
}
