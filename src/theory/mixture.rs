//! The homogeneous cooling state of a granular mixture in the Maxwellian
//! approximation (docs/method.md §12; Garzó and Dufty, Phys. Rev. E 59,
//! 5895 (1999), derived there anew in d dimensions).
//!
//! Species k (mass m_k, temperature T_k, Maxwellian) loses energy in
//! collisions with species l (partner density n_l, σ_kl = (σ_k + σ_l)/2,
//! μ_lk = m_l/(m_k + m_l), s = T_k/m_k + T_l/m_l) at the rate
//! dT_k/dt = −ζ_kl T_k with
//!
//!   ζ_kl = 2P_d n_l σ_kl^{d−1} (m_k μ_lk/T_k)(1 + α_kl) √s [2T_k/m_k − μ_lk(1 + α_kl) s],
//!
//! P_d = √2 π^{(d−1)/2}/(d Γ(d/2)) ([`Dimension::cooling_prefactor`]), and
//! collides with it at ν_kl = F_d n_l σ_kl^{d−1} √s, F_d =
//! √2 π^{(d−1)/2}/Γ(d/2) ([`Dimension::collision_frequency`]). One species
//! of unit mass gives ζ = P_d (1 − α²) nσ^{d−1} √(2T), first Sonine at
//! a2 = 0. In the HCS every species cools at the same rate, ζ_k = Σ_l ζ_kl
//! equal for all k: K − 1 equations for the temperature ratios, solved here
//! by Newton's method. The partner density of species k in a gas of N
//! particles is (N_l − δ_kl)/N in units of n, as the DSMC pairs count them
//! (x_l as N grows).

use crate::dimension::Dimension;
use crate::species::Mixture;
use serde::Serialize;

/// The Maxwellian kinetic theory of a mixture.
#[derive(Clone, Debug)]
pub struct MixtureTheory<'a> {
    pub mixture: &'a Mixture,
    pub dimension: Dimension,
    /// (N_l − δ_kl)/N, row-major.
    partners: Vec<f64>,
}

/// The mixture's HCS: temperature ratios and rates.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MixtureHcs {
    /// T_k/T per species, T = Σ x_k T_k.
    pub temperatures: Vec<f64>,
    /// T_0/T_1 (of the first two species).
    pub temperature_ratio: f64,
    /// The common cooling rate ζ/√(2T) (ζ* in the run's units).
    pub zeta_star: f64,
    /// Σ_k x_k ν_k/√(2T): collisions per particle and unit time, as the
    /// engine's `collision_frequency` counts them.
    pub collision_frequency: f64,
    /// ν_k/√(2T) per species.
    pub species_collision_frequency: Vec<f64>,
    /// Whether Newton's method converged (|ζ_k/ζ − 1| < 1e-12).
    pub converged: bool,
}

impl<'a> MixtureTheory<'a> {
    pub fn new(mixture: &'a Mixture, dimension: Dimension) -> Self {
        let (k, n) = (mixture.len(), mixture.particles() as f64);
        let partners = (0..k * k)
            .map(|q| {
                let (a, b) = (q / k, q % k);
                (mixture.species[b].particles as f64 - if a == b { 1.0 } else { 0.0 }) / n
            })
            .collect();
        MixtureTheory { mixture, dimension, partners }
    }

    /// The same species with partner densities x_l (an infinite gas).
    pub fn infinite(mixture: &'a Mixture, dimension: Dimension) -> Self {
        let (k, x) = (mixture.len(), mixture.fractions());
        MixtureTheory { mixture, dimension, partners: (0..k * k).map(|q| x[q % k]).collect() }
    }

    /// The first species infinitely dilute among the others (x_0 → 0 at
    /// their proportions): its collisions with itself vanish, and the
    /// others' with it.
    pub fn tracer(mixture: &'a Mixture, dimension: Dimension) -> Self {
        let (k, x) = (mixture.len(), mixture.fractions());
        let rest = 1.0 - x[0];
        let partners = (0..k * k).map(|q| if q % k == 0 { 0.0 } else { x[q % k] / rest }).collect();
        MixtureTheory { mixture, dimension, partners }
    }

    /// The steady temperatures T_k under the white-noise thermostat of
    /// strength ξ² with equal force variance (each particle's momentum kicked
    /// with variance ξ² per unit time and component), followed by the
    /// removal of the centre-of-mass velocity: the heating of species k is
    /// H_k = ξ²(1/m_k − 2/M + m_k N/M²) per unit time (M = Σ m, N particles;
    /// ξ²/m_k as N grows, ξ²(1 − 1/N) for one unit-mass species), and
    /// ζ_k(T) T_k = H_k for every k. Returns (T_k, whether it converged).
    pub fn white_noise(&self, strength: f64) -> (Vec<f64>, bool) {
        let m = self.mixture;
        let (n, mass) = (m.particles() as f64, m.total_mass());
        let heat: Vec<f64> =
            (m.species.iter()).map(|s| strength * (1.0 / s.mass - 2.0 / mass + s.mass * n / (mass * mass))).collect();
        let residual = |lt: &[f64]| -> Vec<f64> {
            let t: Vec<f64> = lt.iter().map(|x| x.exp()).collect();
            let z = self.cooling_rates(&t);
            (0..t.len()).map(|k| z[k] * t[k] / heat[k] - 1.0).collect()
        };
        let (lt, ok) = newton(residual, vec![0.0; m.len()]);
        (lt.iter().map(|x| x.exp()).collect(), ok)
    }

    /// T_k/T per species (T = Σ x_k T_k) of the steady state a run
    /// compares with: the white-noise balance under a thermostat of this
    /// strength, else the HCS.
    pub fn temperature_ratios(&self, strength: Option<f64>) -> Vec<f64> {
        match strength {
            Some(w) => {
                let temps = self.white_noise(w).0;
                let mixture: f64 = temps.iter().zip(self.mixture.fractions()).map(|(t, x)| t * x).sum();
                temps.iter().map(|t| t / mixture).collect()
            }
            None => self.hcs().temperatures,
        }
    }

    /// The HCS and the tracer limit with the species' constants, as
    /// `granwgpu theory --species --json` prints them.
    pub fn report(&self) -> MixtureReport {
        let h = self.hcs();
        let (m, k) = (self.mixture, self.mixture.len());
        let x = m.fractions();
        MixtureReport {
            dimension: self.dimension.count() as u32,
            species: (0..k)
                .map(|q| SpeciesTheory {
                    name: m.species[q].name.clone(),
                    mass: m.species[q].mass,
                    diameter: m.species[q].diameter,
                    fraction: x[q],
                    temperature_over_mixture: h.temperatures[q],
                    collision_frequency: h.species_collision_frequency[q],
                })
                .collect(),
            restitution: (0..k)
                .flat_map(|a| (a..k).map(move |b| (a, b)))
                .map(|(a, b)| (format!("{}-{}", m.species[a].name, m.species[b].name), m.alpha(a, b)))
                .collect(),
            temperature_ratio: h.temperature_ratio,
            tracer_temperature_ratio: MixtureTheory::tracer(m, self.dimension).hcs().temperature_ratio,
            zeta_star: h.zeta_star,
            collision_frequency: h.collision_frequency,
            converged: h.converged,
        }
    }

    /// ζ_kl at temperatures T (absolute, in the run's units).
    pub fn pair_cooling_rate(&self, k: usize, l: usize, t: &[f64]) -> f64 {
        let (a, b) = (&self.mixture.species[k], &self.mixture.species[l]);
        let alpha = self.mixture.alpha(k, l);
        let sigma = (0.5 * (a.diameter + b.diameter)).powi(self.dimension.count() as i32 - 1);
        let mu = b.mass / (a.mass + b.mass);
        let s = t[k] / a.mass + t[l] / b.mass;
        let n_l = self.partners[k * self.mixture.len() + l];
        2.0 * self.dimension.cooling_prefactor()
            * n_l
            * sigma
            * (a.mass * mu / t[k])
            * (1.0 + alpha)
            * s.sqrt()
            * (2.0 * t[k] / a.mass - mu * (1.0 + alpha) * s)
    }

    /// ζ_k = Σ_l ζ_kl at temperatures T.
    pub fn cooling_rates(&self, t: &[f64]) -> Vec<f64> {
        let k = self.mixture.len();
        (0..k).map(|a| (0..k).map(|b| self.pair_cooling_rate(a, b, t)).sum()).collect()
    }

    /// ν_kl at temperatures T.
    pub fn pair_collision_frequency(&self, k: usize, l: usize, t: &[f64]) -> f64 {
        let (a, b) = (&self.mixture.species[k], &self.mixture.species[l]);
        let sigma = (0.5 * (a.diameter + b.diameter)).powi(self.dimension.count() as i32 - 1);
        let s = t[k] / a.mass + t[l] / b.mass;
        self.dimension.collision_frequency() * self.partners[k * self.mixture.len() + l] * sigma * s.sqrt()
    }

    /// ν_k = Σ_l ν_kl at temperatures T.
    pub fn collision_frequencies(&self, t: &[f64]) -> Vec<f64> {
        let k = self.mixture.len();
        (0..k).map(|a| (0..k).map(|b| self.pair_collision_frequency(a, b, t)).sum()).collect()
    }

    /// The HCS at T = 1/2: ζ_k equal for every k.
    pub fn hcs(&self) -> MixtureHcs {
        let k = self.mixture.len();
        let x = self.mixture.fractions();
        // Unknowns r_q = ln(T_q/T_{K−1}), q < K − 1; T = 1/2.
        let temps = |r: &[f64]| -> Vec<f64> {
            let raw: Vec<f64> = (0..k).map(|q| if q + 1 < k { r[q].exp() } else { 1.0 }).collect();
            let mean: f64 = raw.iter().zip(&x).map(|(t, x)| t * x).sum();
            raw.iter().map(|t| 0.5 * t / mean).collect()
        };
        let residual = |r: &[f64]| -> Vec<f64> {
            let z = self.cooling_rates(&temps(r));
            let scale = z.iter().map(|v| v.abs()).fold(1e-300, f64::max);
            (0..k - 1).map(|q| (z[q] - z[k - 1]) / scale).collect()
        };
        let (r, _) = newton(residual, vec![0.0; k - 1]);
        let t = temps(&r);
        let z = self.cooling_rates(&t);
        let nu = self.collision_frequencies(&t);
        let zeta = z.iter().zip(&x).zip(&t).map(|((z, x), t)| z * x * t).sum::<f64>() / 0.5;
        let converged = z.iter().all(|v| (v - zeta).abs() <= 1e-10 * zeta.abs().max(1e-12));
        MixtureHcs {
            temperatures: t.iter().map(|t| t / 0.5).collect(),
            temperature_ratio: t[0] / t[1],
            zeta_star: zeta,
            collision_frequency: nu.iter().zip(&x).map(|(n, x)| n * x).sum(),
            species_collision_frequency: nu,
            converged,
        }
    }
}

/// One species in [`MixtureReport`].
#[derive(Clone, Debug, Serialize)]
pub struct SpeciesTheory {
    pub name: String,
    pub mass: f64,
    pub diameter: f64,
    pub fraction: f64,
    /// T_k/T in the HCS.
    pub temperature_over_mixture: f64,
    /// ν_k/√(2T).
    pub collision_frequency: f64,
}

/// A mixture's Maxwellian HCS, as `granwgpu theory --species` prints it.
#[derive(Clone, Debug, Serialize)]
pub struct MixtureReport {
    pub dimension: u32,
    pub species: Vec<SpeciesTheory>,
    /// α_kl by pair "k-l".
    pub restitution: std::collections::BTreeMap<String, f64>,
    /// T_0/T_1.
    pub temperature_ratio: f64,
    /// T_0/T_1 with the first species infinitely dilute.
    pub tracer_temperature_ratio: f64,
    pub zeta_star: f64,
    pub collision_frequency: f64,
    pub converged: bool,
}

/// The root of `f` from `x0` by Newton's method with a central-difference
/// Jacobian and a halving line search (steps clamped to ±3); the point
/// reached and whether |f| < 1e-13 there.
fn newton(f: impl Fn(&[f64]) -> Vec<f64>, x0: Vec<f64>) -> (Vec<f64>, bool) {
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let n = x0.len();
    let (mut x, mut fx) = (x0.clone(), f(&x0));
    for _ in 0..200 {
        if norm(&fx) < 1e-14 {
            break;
        }
        let h = 1e-6;
        let mut jac = vec![0.0; n * n];
        for c in 0..n {
            let (mut up, mut down) = (x.clone(), x.clone());
            up[c] += h;
            down[c] -= h;
            let (fu, fd) = (f(&up), f(&down));
            for row in 0..n {
                jac[row * n + c] = (fu[row] - fd[row]) / (2.0 * h);
            }
        }
        let Some(step) = solve(&jac, &fx) else { break };
        let mut lambda = 1.0;
        let mut moved = false;
        while lambda > 1e-6 {
            let trial: Vec<f64> = x.iter().zip(&step).map(|(a, d)| a - lambda * d.clamp(-3.0, 3.0)).collect();
            let ft = f(&trial);
            if norm(&ft) < norm(&fx) {
                (x, fx, moved) = (trial, ft, true);
                break;
            }
            lambda *= 0.5;
        }
        if !moved {
            break;
        }
    }
    let ok = norm(&fx) < 1e-13;
    (x, ok)
}

/// x with A x = b (Gaussian elimination with partial pivoting), None when A
/// is singular.
fn solve(a: &[f64], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut m: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| a[i * n + j]).chain([b[i]]).collect()).collect();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[p][c].abs() < 1e-300 {
            return None;
        }
        m.swap(c, p);
        let pivot = m[c].clone();
        for row in m.iter_mut().skip(c + 1) {
            let f = row[c] / pivot[c];
            for (x, p) in row.iter_mut().zip(&pivot).skip(c) {
                *x -= f * p;
            }
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (m[i][n] - (i + 1..n).map(|j| m[i][j] * x[j]).sum::<f64>()) / m[i][i];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::species::Species;

    fn binary(n: [u32; 2], m: [f64; 2], sigma: [f64; 2], alpha: [f64; 3]) -> Mixture {
        let sp = |k: usize| Species { name: format!("s{k}"), mass: m[k], diameter: sigma[k], particles: n[k] };
        Mixture { species: vec![sp(0), sp(1)], restitution: vec![alpha[0], alpha[1], alpha[1], alpha[2]] }
    }

    /// Two identical species are one gas: equal temperatures and the
    /// one-component ζ* = P_d(1 − α²) (a2 = 0) and ν* = F_d; elastic
    /// particles of any masses share one temperature.
    #[test]
    fn identical_species_are_one_gas_and_elastic_ones_equipartition() {
        for d in [Dimension::Two, Dimension::Three] {
            let m = binary([500, 500], [1.0, 1.0], [1.0, 1.0], [0.8; 3]);
            let h = MixtureTheory::infinite(&m, d).hcs();
            assert!((h.temperature_ratio - 1.0).abs() < 1e-12 && h.converged);
            assert!((h.zeta_star - d.cooling_prefactor() * 0.36).abs() < 1e-12);
            assert!((h.collision_frequency - d.collision_frequency()).abs() < 1e-12);
            let e = binary([100, 900], [5.0, 1.0], [2.0, 1.0], [1.0; 3]);
            let h = MixtureTheory::new(&e, d).hcs();
            assert!((h.temperature_ratio - 1.0).abs() < 1e-12 && h.zeta_star.abs() < 1e-14);
        }
    }

    /// One unit-mass species as two: the one-component Maxwellian balance
    /// ζ(T)T = ξ²(1 − 1/N), i.e. T = (ξ²(1 − 1/N)/(P_d(1 − α²)√2))^{2/3};
    /// a heavy species, which equal force variance heats less (ξ²/m), runs
    /// colder, and each species' heating balances its cooling.
    #[test]
    fn white_noise_temperatures_balance_heating_and_cooling() {
        let d = Dimension::Three;
        let m = binary([600, 400], [1.0, 1.0], [1.0, 1.0], [0.8; 3]);
        let (t, ok) = MixtureTheory::new(&m, d).white_noise(0.3);
        // ζ_k carries the partners (N_l − δ_kl)/N: (1 − 1/N) of the infinite gas's.
        let want = (0.3 / (d.cooling_prefactor() * 0.36 * 2f64.sqrt())).powf(2.0 / 3.0);
        assert!(ok && (t[0] - want).abs() < 1e-10 && (t[1] - want).abs() < 1e-10, "{t:?} against {want}");
        let h = binary([500, 500], [4.0, 1.0], [1.0, 1.0], [0.8; 3]);
        let th = MixtureTheory::new(&h, d);
        let (t, ok) = th.white_noise(0.3);
        let z = th.cooling_rates(&t);
        assert!(ok && t[0] < t[1], "{t:?}");
        let heat0 = 0.3 * (1.0 / 4.0 - 2.0 / 2500.0 + 4.0 * 1000.0 / (2500.0 * 2500.0));
        assert!((z[0] * t[0] - heat0).abs() < 1e-12);
    }

    /// A heavy, large species at α = 0.9 is hotter than its light bath in
    /// the HCS (T_heavy/T_light > 1, as Garzó and Dufty's Fig. 1 shows for
    /// mass ratios above 1), the solution has equal ζ_k, and the ratio of a
    /// tracer tends to that of the infinitely dilute limit (ζ_00 → 0).
    #[test]
    fn heavy_species_run_hotter_and_the_tracer_limit_is_reached() {
        let d = Dimension::Three;
        let m = binary([500, 500], [4.0, 1.0], [1.0, 1.0], [0.9; 3]);
        let th = MixtureTheory::infinite(&m, d);
        let h = th.hcs();
        assert!(h.converged && h.temperature_ratio > 1.05, "{h:?}");
        let z = th.cooling_rates(&h.temperatures.iter().map(|t| 0.5 * t).collect::<Vec<_>>());
        assert!((z[0] - z[1]).abs() < 1e-12 * z[1]);
        let ratio = |x0: f64| {
            let n0 = (x0 * 1e8) as u32;
            MixtureTheory::infinite(&binary([n0, 100_000_000 - n0], [4.0, 1.0], [1.0; 2], [0.9; 3]), d)
                .hcs()
                .temperature_ratio
        };
        // The tracer limit: ζ_01(T_0) = ζ_11 alone.
        let tracer = MixtureTheory::tracer(&m, d).hcs().temperature_ratio;
        assert!((ratio(1e-6) - tracer).abs() < 1e-5 * tracer, "{} against {tracer}", ratio(1e-6));
        assert!((ratio(0.5) - tracer).abs() > 1e-3, "composition matters away from the limit");
    }
}
