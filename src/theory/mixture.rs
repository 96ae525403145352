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
//!
//! The first Sonine approximation ([`MixtureTheory::first_sonine`],
//! docs/method.md §12): f_k = f_M,k[1 + a_k S₂(m_k v²/2T_k)], linear in the
//! a_k. With θ = m/2T, the moments of Θ(g·σ̂)(g·σ̂)Δψ (ψ = v², v⁴ of the
//! first particle, Δ its change in a collision with kick κ = μ_lk(1 + α_kl))
//! between the two Maxwellians, and their parts weighted by either S₂,
//! depend on θ_k, θ_l as λ^{−3/2} (ψ = v²) and λ^{−5/2} (v⁴) times a
//! polynomial ratio in u = θ_k/λ and κ, λ = θ_k + θ_l ([`sonine_moments`],
//! derived by writing v₁ = V + (θ_l/λ)g with the centre V and g independent
//! Gaussians, integrating V's moments, σ̂ over the hemisphere and |g|; the
//! algebra done by a computer algebra system, checked here against the
//! one-component first Sonine a2 and ζ* exactly). The HCS conditions: equal
//! ζ_k, and each species' fourth moment decaying at 2ζ, linearised in the a_k.
//! Under the white-noise thermostat ([`MixtureTheory::white_noise_first_sonine`]):
//! ζ_k T_k = H_k, and the collisions' loss of ⟨v⁴⟩_k balancing the kicks'
//! gain 2(d + 2)(H_k/m_k)⟨v²⟩_k (van Noije and Ernst's heated case for one
//! species).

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
        let heat = self.heating(strength);
        let residual = |lt: &[f64]| -> Vec<f64> {
            let t: Vec<f64> = lt.iter().map(|x| x.exp()).collect();
            let z = self.cooling_rates(&t);
            (0..t.len()).map(|k| z[k] * t[k] / heat[k] - 1.0).collect()
        };
        let (lt, ok) = newton(residual, vec![0.0; m.len()]);
        (lt.iter().map(|x| x.exp()).collect(), ok)
    }

    /// Each species' heating H_k = ξ²(1/m_k − 2/M + m_k N/M²) per unit time
    /// under the white-noise thermostat of strength ξ² ([`Self::white_noise`]).
    pub fn heating(&self, strength: f64) -> Vec<f64> {
        let m = self.mixture;
        let (n, mass) = (m.particles() as f64, m.total_mass());
        (m.species.iter()).map(|s| strength * (1.0 / s.mass - 2.0 / mass + s.mass * n / (mass * mass))).collect()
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
            first_sonine: self.first_sonine(),
            white_noise: None,
        }
    }

    /// The white-noise steady state of strength ξ², Maxwellian
    /// ([`Self::white_noise`]) and in the first Sonine approximation.
    pub fn white_noise_report(&self, strength: f64) -> MixtureWhiteNoise {
        let (t, converged) = self.white_noise(strength);
        let mean: f64 = t.iter().zip(self.mixture.fractions()).map(|(t, x)| t * x).sum();
        MixtureWhiteNoise {
            strength,
            particles: u64::from(self.mixture.particles()),
            temperature: mean,
            temperatures: t.iter().map(|t| t / mean).collect(),
            temperature_ratio: t[0] / t[1],
            first_sonine: self.white_noise_sonine_from(strength, &t),
            converged,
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

/// The mixture's HCS in the first Sonine approximation.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MixtureSonine {
    /// T_k/T per species, T = Σ x_k T_k.
    pub temperatures: Vec<f64>,
    /// T_0/T_1.
    pub temperature_ratio: f64,
    /// Each species' kurtosis a2_k = d⟨v⁴⟩_k/((d + 2)⟨v²⟩_k²) − 1.
    pub a2: Vec<f64>,
    /// The common ζ/√(2T).
    pub zeta_star: f64,
    /// Whether Newton's method converged.
    pub converged: bool,
    /// The mixture's steady T = Σ x_k T_k under the white-noise thermostat
    /// (absent for the HCS, whose T only sets the time scale).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub temperature: Option<f64>,
}

/// The collision moments of a particle of species k (θ_k = m_k/2T_k) with
/// one of species l (θ_l) between Maxwellians, per unit partner density
/// and σ_kl^{d−1} (module docs): the v² moment, its S₂-weighted parts for
/// the first and the second particle, then the same of v⁴, with κ =
/// μ_lk(1 + α_kl).
fn sonine_moments(d: Dimension, theta_k: f64, theta_l: f64, kick: f64) -> [f64; 6] {
    let lambda = theta_k + theta_l;
    let (u, k) = (theta_k / lambda, kick);
    let (v, w) = (1.0 - u, std::f64::consts::PI.sqrt() * k);
    let (s32, s52) = (lambda.powf(-1.5), lambda.powf(-2.5));
    let common = k + 2.0 * u - 2.0;
    // The closed forms of d = 3, then of d = 2.
    let f = match d {
        Dimension::Three => [
            2.0 * w * common / (u * v).powf(1.5),
            -w * v.sqrt() * (-3.0 * k + 2.0 * u + 6.0) / (4.0 * u.powf(1.5)),
            -w * u.sqrt() * (-3.0 * k + 2.0 * u - 2.0) / (4.0 * v.powf(1.5)),
            2.0 * w * common * (2.0 * k * k + 4.0 * k * u - 4.0 * k + u * u - 7.0 * u + 6.0)
                / (u.powf(2.5) * v.powf(2.5)),
            w * (30.0 * k.powi(3) + 24.0 * k * k * u - 120.0 * k * k - 9.0 * k * u * u - 69.0 * k * u
                + 210.0 * k
                + 6.0 * u.powi(3)
                + 16.0 * u * u
                + 78.0 * u
                - 180.0)
                / (4.0 * u.powf(2.5) * v.sqrt()),
            w * (30.0 * k.powi(3) + 24.0 * k * k * u - 24.0 * k * k - 9.0 * k * u * u
                + 3.0 * k * u
                + 6.0 * k
                + 6.0 * u.powi(3)
                - 8.0 * u * u
                - 2.0 * u
                + 4.0)
                / (4.0 * u.sqrt() * v.powf(2.5)),
        ],
        Dimension::Two => [
            w * common / (u * v).powf(1.5),
            -w * v.sqrt() * (-3.0 * k + 2.0 * u + 6.0) / (8.0 * u.powf(1.5)),
            -w * u.sqrt() * (-3.0 * k + 2.0 * u - 2.0) / (8.0 * v.powf(1.5)),
            w * common * (2.0 * k * k + 4.0 * k * u - 4.0 * k + u * u - 6.0 * u + 5.0) / (u.powf(2.5) * v.powf(2.5)),
            w * (30.0 * k.powi(3) + 24.0 * k * k * u - 120.0 * k * k - 9.0 * k * u * u - 66.0 * k * u
                + 195.0 * k
                + 6.0 * u.powi(3)
                + 14.0 * u * u
                + 66.0 * u
                - 150.0)
                / (8.0 * u.powf(2.5) * v.sqrt()),
            w * (30.0 * k.powi(3) + 24.0 * k * k * u - 24.0 * k * k - 9.0 * k * u * u
                + 6.0 * k * u
                + 3.0 * k
                + 6.0 * u.powi(3)
                - 10.0 * u * u
                + 2.0 * u
                + 2.0)
                / (8.0 * u.sqrt() * v.powf(2.5)),
        ],
    };
    [f[0] * s32, f[1] * s32, f[2] * s32, f[3] * s52, f[4] * s52, f[5] * s52]
}

impl MixtureTheory<'_> {
    /// The first-Sonine cooling rates ζ_k and coefficients a_k at
    /// temperatures T (absolute): for each species its fourth-moment
    /// condition, linear in the a's, solved for them; None if singular.
    /// The HCS's (`heat` None): the collisions' rate of ⟨v⁴⟩_k equals
    /// −2ζ_k d(d + 2)(T_k/m_k)²(1 + a_k), linearised. Under white noise with
    /// heating H_k: the kicks' 2(d + 2)(H_k/m_k)⟨v²⟩_k balance it, so it
    /// equals −2d(d + 2)(T_k/m_k)² H_k/T_k, whatever the a's.
    fn sonine_rates(&self, t: &[f64], heat: Option<&[f64]>) -> Option<(Vec<f64>, Vec<f64>)> {
        let (m, k, d) = (self.mixture, self.mixture.len(), self.dimension.real());
        let (mut z0, mut z, mut f0, mut f) = (vec![0.0; k], vec![0.0; k * k], vec![0.0; k], vec![0.0; k * k]);
        for a in 0..k {
            let (sa, c) = (&m.species[a], -m.species[a].mass / (d * t[a]));
            for b in 0..k {
                let sb = &m.species[b];
                let weight = self.partners[a * k + b]
                    * (0.5 * (sa.diameter + sb.diameter)).powi(self.dimension.count() as i32 - 1);
                let kick = sb.mass / (sa.mass + sb.mass) * (1.0 + m.alpha(a, b));
                let q = sonine_moments(self.dimension, sa.mass / (2.0 * t[a]), sb.mass / (2.0 * t[b]), kick);
                z0[a] += c * weight * q[0];
                z[a * k + a] += c * weight * q[1];
                z[a * k + b] += c * weight * q[2];
                f0[a] += weight * q[3];
                f[a * k + a] += weight * q[4];
                f[a * k + b] += weight * q[5];
            }
        }
        // HCS: F0 + F a = q (Z0 (1 + a) + Z a), q = −2d(d + 2)(T/m)², to first
        // order; white noise: F0 + F a = q H/T.
        let (mut lhs, mut rhs) = (vec![0.0; k * k], vec![0.0; k]);
        for a in 0..k {
            let q = -2.0 * d * (d + 2.0) * (t[a] / m.species[a].mass).powi(2);
            match heat {
                None => {
                    rhs[a] = q * z0[a] - f0[a];
                    for b in 0..k {
                        lhs[a * k + b] = f[a * k + b] - q * (z[a * k + b] + if a == b { z0[a] } else { 0.0 });
                    }
                }
                Some(h) => {
                    rhs[a] = q * h[a] / t[a] - f0[a];
                    lhs[a * k..(a + 1) * k].copy_from_slice(&f[a * k..(a + 1) * k]);
                }
            }
        }
        let coef = solve(&lhs, &rhs)?;
        let zeta = (0..k).map(|a| z0[a] + (0..k).map(|b| z[a * k + b] * coef[b]).sum::<f64>()).collect();
        Some((zeta, coef))
    }

    /// The HCS in the first Sonine approximation at T = 1/2: the species'
    /// ζ_k equal, each a_k from its fourth moment (module docs).
    pub fn first_sonine(&self) -> MixtureSonine {
        let k = self.mixture.len();
        let x = self.mixture.fractions();
        let temps = |r: &[f64]| -> Vec<f64> {
            let raw: Vec<f64> = (0..k).map(|q| if q + 1 < k { r[q].exp() } else { 1.0 }).collect();
            let mean: f64 = raw.iter().zip(&x).map(|(t, x)| t * x).sum();
            raw.iter().map(|t| 0.5 * t / mean).collect()
        };
        let residual = |r: &[f64]| -> Vec<f64> {
            match self.sonine_rates(&temps(r), None) {
                Some((z, _)) => {
                    let scale = z.iter().map(|v| v.abs()).fold(1e-300, f64::max);
                    (0..k - 1).map(|q| (z[q] - z[k - 1]) / scale).collect()
                }
                None => vec![f64::NAN; k - 1],
            }
        };
        // From the Maxwellian HCS, a few per cent away.
        let start = self.hcs();
        let r0: Vec<f64> = (0..k - 1).map(|q| (start.temperatures[q] / start.temperatures[k - 1]).ln()).collect();
        let (r, ok) = newton(residual, r0);
        let t = temps(&r);
        let (zeta, a2) = self.sonine_rates(&t, None).unwrap_or_else(|| (vec![f64::NAN; k], vec![f64::NAN; k]));
        MixtureSonine {
            temperatures: t.iter().map(|t| t / 0.5).collect(),
            temperature_ratio: t[0] / t[1],
            zeta_star: zeta[k - 1],
            converged: ok && zeta.iter().all(|z| z.is_finite()),
            a2,
            temperature: None,
        }
    }

    /// The white-noise steady state of strength ξ² in the first Sonine
    /// approximation: ζ_k(T, a)T_k = H_k for every k, each a_k from its
    /// fourth-moment balance ([`Self::sonine_rates`]), by Newton's method on
    /// ln T_k from the Maxwellian steady state (converged where every
    /// balance holds to 10⁻⁹). `zeta_star` is the mixture's
    /// Σ_k x_k ζ_k T_k/(T√(2T)), the energy's loss rate as a run measures it.
    pub fn white_noise_first_sonine(&self, strength: f64) -> MixtureSonine {
        self.white_noise_sonine_from(strength, &self.white_noise(strength).0)
    }

    /// [`Self::white_noise_first_sonine`] from the Maxwellian steady
    /// temperatures `start`.
    fn white_noise_sonine_from(&self, strength: f64, start: &[f64]) -> MixtureSonine {
        let k = self.mixture.len();
        let x = self.mixture.fractions();
        let heat = self.heating(strength);
        let residual = |lt: &[f64]| -> Vec<f64> {
            let t: Vec<f64> = lt.iter().map(|v| v.exp()).collect();
            match self.sonine_rates(&t, Some(&heat)) {
                Some((z, _)) => (0..k).map(|q| z[q] * t[q] / heat[q] - 1.0).collect(),
                None => vec![f64::NAN; k],
            }
        };
        let (lt, _) = newton(residual, start.iter().map(|t| t.ln()).collect());
        // Converged where every balance holds to 10⁻⁹ (the closed forms lose
        // digits as 1 − u → m_light/m_heavy: beyond mass ratios of about 10⁴
        // the iteration can stall above that).
        let ok = residual(&lt).iter().all(|r| r.abs() < 1e-9);
        let t: Vec<f64> = lt.iter().map(|v| v.exp()).collect();
        let (zeta, a2) = self.sonine_rates(&t, Some(&heat)).unwrap_or_else(|| (vec![f64::NAN; k], vec![f64::NAN; k]));
        let mean: f64 = t.iter().zip(&x).map(|(t, x)| t * x).sum();
        let loss: f64 = (0..k).map(|q| x[q] * zeta[q] * t[q]).sum();
        MixtureSonine {
            temperatures: t.iter().map(|t| t / mean).collect(),
            temperature_ratio: t[0] / t[1],
            zeta_star: loss / (mean * (2.0 * mean).sqrt()),
            converged: ok && zeta.iter().all(|z| z.is_finite()),
            a2,
            temperature: Some(mean),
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
    /// The HCS in the first Sonine approximation.
    pub first_sonine: MixtureSonine,
    /// The white-noise steady state, when a strength is given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub white_noise: Option<MixtureWhiteNoise>,
}

/// A mixture's steady state under the white-noise thermostat (equal force
/// variance), Maxwellian and in the first Sonine approximation.
#[derive(Clone, Debug, Serialize)]
pub struct MixtureWhiteNoise {
    /// ξ².
    pub strength: f64,
    /// N, which the heating's centre-of-mass terms and the partner
    /// densities (N_l − δ_kl)/N take.
    pub particles: u64,
    /// The Maxwellian steady state: the mixture's T, T_k/T, T_0/T_1.
    pub temperature: f64,
    pub temperatures: Vec<f64>,
    pub temperature_ratio: f64,
    pub converged: bool,
    pub first_sonine: MixtureSonine,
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

    /// The first Sonine approximation of two identical species is the
    /// one-component one (a2 and ζ* = P_d(1 − α²)(1 + 3a2/16), `Hcs`), in
    /// d = 2 and 3 from near elastic to α = 0.2; elastic species of any
    /// masses and sizes are Maxwellian (a_k = 0) at one temperature.
    #[test]
    fn first_sonine_of_identical_species_is_the_one_component_one() {
        for d in [Dimension::Two, Dimension::Three] {
            for alpha in [0.95, 0.7, 0.5, 0.2] {
                let m = binary([500, 500], [1.0, 1.0], [1.0, 1.0], [alpha; 3]);
                let s = MixtureTheory::infinite(&m, d).first_sonine();
                let one = crate::theory::Hcs::new(alpha, d);
                assert!(s.converged && (s.temperature_ratio - 1.0).abs() < 1e-10, "{s:?}");
                for a in &s.a2 {
                    assert!((a - one.a2()).abs() < 1e-12, "{d:?} {alpha}: a2 {a} against {}", one.a2());
                }
                assert!((s.zeta_star - one.zeta_star()).abs() < 1e-12, "{d:?} {alpha}: {s:?}");
            }
            let e = binary([100, 900], [5.0, 1.0], [2.0, 1.0], [1.0; 3]);
            let s = MixtureTheory::new(&e, d).first_sonine();
            assert!((s.temperature_ratio - 1.0).abs() < 1e-10 && s.a2.iter().all(|a| a.abs() < 1e-12), "{s:?}");
        }
    }

    /// The white-noise first Sonine of two identical species is the one
    /// component's (van Noije and Ernst 1998, `Hcs::a2_white_noise`): a2 =
    /// 16(1 − α)(1 − 2α²)/((73 + 56d) − (105 + 24d)α + 30α²(1 − α)), ζ* and
    /// the balance ζ*√2 T^{3/2} = ξ²(1 − 1/N), in d = 2 and
    /// 3 from near elastic to α = 0.2; elastic species have no steady state
    /// (not converged); and for a heavy-light pair each species' heating
    /// balances its first-Sonine cooling, the heavy one colder.
    #[test]
    fn white_noise_first_sonine_of_identical_species_is_the_one_component_one() {
        for d in [Dimension::Two, Dimension::Three] {
            for alpha in [0.95, 0.7, 0.5, 0.2] {
                let m = binary([500, 500], [1.0, 1.0], [1.0, 1.0], [alpha; 3]);
                let s = MixtureTheory::infinite(&m, d).white_noise_first_sonine(0.3);
                let one = crate::theory::Hcs::new(alpha, d);
                let (a2, zeta, t) =
                    (one.a2_white_noise(), one.zeta_star_white_noise(), one.white_noise_temperature(0.3, 1000.0));
                assert!(s.converged && (s.temperature_ratio - 1.0).abs() < 1e-10, "{s:?}");
                for a in &s.a2 {
                    assert!((a - a2).abs() < 1e-12, "{d:?} {alpha}: a2 {a} against {a2}");
                }
                assert!((s.zeta_star - zeta).abs() < 1e-12, "{d:?} {alpha}: {s:?}");
                assert!((s.temperature.unwrap() - t).abs() < 1e-10 * t, "{d:?} {alpha}: {s:?} against T = {t}");
            }
            // Elastic species have no steady state: said, not hidden.
            let e = binary([100, 900], [5.0, 1.0], [2.0, 1.0], [1.0; 3]);
            assert!(!MixtureTheory::new(&e, d).white_noise_first_sonine(0.3).converged);
            let h = binary([500, 500], [4.0, 1.0], [1.0, 1.0], [0.8; 3]);
            let th = MixtureTheory::new(&h, d);
            let s = th.white_noise_first_sonine(0.3);
            let t: Vec<f64> = s.temperatures.iter().map(|r| r * s.temperature.unwrap()).collect();
            let (z, _) = th.sonine_rates(&t, Some(&th.heating(0.3))).unwrap();
            for (k, heat) in th.heating(0.3).iter().enumerate() {
                assert!((z[k] * t[k] - heat).abs() < 1e-12, "{d:?}: species {k}");
            }
            assert!(s.converged && s.temperature_ratio < 1.0, "{s:?}");
        }
    }

    /// The S₂-weighted moments are derivatives of the Maxwellian ones: with
    /// f_M ∝ θ^{d/2}e^{−θv²}, θ∂_θ f_M = (d/2 − θv²)f_M, so
    /// (θ²∂²_θ + 2θ∂_θ)f_M = 2S₂(θv²)f_M, and each weighted moment is half
    /// that operator on the unweighted one, in θ_k for the first particle's
    /// weight and θ_l for the second's (central differences, to 10⁻⁶); and
    /// the v² moment is the Maxwellian ζ_kl's (`pair_cooling_rate`).
    #[test]
    fn sonine_moments_are_derivatives_of_the_maxwellian_ones() {
        for d in [Dimension::Two, Dimension::Three] {
            for (tk, tl, kick) in [(1.25, 2.857, 1.44), (0.8, 0.3, 0.6), (2.0, 2.0, 0.95)] {
                let q = |a: f64, b: f64| sonine_moments(d, a, b, kick);
                let weighted = |m: usize, first: bool| {
                    let h = 1e-4 * if first { tk } else { tl };
                    let at = |e: f64| if first { q(tk + e, tl)[m] } else { q(tk, tl + e)[m] };
                    let th = if first { tk } else { tl };
                    let (d1, d2) = ((at(h) - at(-h)) / (2.0 * h), (at(h) - 2.0 * at(0.0) + at(-h)) / (h * h));
                    0.5 * (th * th * d2 + 2.0 * th * d1)
                };
                let exact = q(tk, tl);
                for (slot, base, first) in [(1, 0, true), (2, 0, false), (4, 3, true), (5, 3, false)] {
                    let want = weighted(base, first);
                    assert!(
                        (exact[slot] - want).abs() < 1e-6 * want.abs().max(exact[base].abs()),
                        "{d:?} {slot}: {} against {want}",
                        exact[slot]
                    );
                }
            }
            // ζ_kl = −(m_k/(d T_k)) n_l σ_kl^{d−1} × the v² moment.
            let m = binary([500, 500], [4.0, 1.0], [2.0, 1.0], [0.7; 3]);
            let th = MixtureTheory::infinite(&m, d);
            let t = [0.6, 0.35];
            let (kick, sigma) = (1.0 / 5.0 * 1.7, 1.5f64.powi(d.count() as i32 - 1));
            let v2 = sonine_moments(d, 4.0 / (2.0 * t[0]), 1.0 / (2.0 * t[1]), kick)[0];
            let zeta = -(4.0 / (d.real() * t[0])) * 0.5 * sigma * v2;
            assert!((zeta - th.pair_cooling_rate(0, 1, &t)).abs() < 1e-12 * zeta.abs(), "{d:?}: {zeta}");
        }
    }

    /// The closed-form Maxwellian v⁴ moment (and v²'s) against a Monte
    /// Carlo of their integrals at unequal masses, temperatures and
    /// restitution (v₁, v₂ Maxwellian, σ̂ uniform on the sphere): within 5
    /// standard errors (about 0.2 % here).
    #[test]
    fn sonine_moments_match_a_monte_carlo_of_their_integrals() {
        use crate::rng::{self, Purpose, Sequence};
        for (d, mk, ml, tk, tl, alpha) in
            [(Dimension::Three, 1.0f64, 4.0f64, 0.4f64, 0.7f64, 0.8f64), (Dimension::Two, 3.0, 1.0, 0.6, 0.3, 0.5)]
        {
            let n = d.count();
            let kick = ml / (mk + ml) * (1.0 + alpha);
            let area = 2.0 * std::f64::consts::PI.powf(n as f64 / 2.0) / statrs::function::gamma::gamma(n as f64 / 2.0);
            let s2 = |c2: f64| 0.5 * c2 * c2 - 0.5 * (n as f64 + 2.0) * c2 + (n * (n + 2)) as f64 / 8.0;
            let draws = 400_000u32;
            let (mut sum, mut sq) = ([0.0f64; 6], [0.0f64; 6]);
            for i in 0..draws {
                // Twelve normals: four each for x₁, x₂ and σ̂ (the first n of each).
                let w = Sequence::new(11, Purpose::InitVelocity, 0, 0, i);
                let normals: Vec<f64> = (0..3)
                    .flat_map(|b| {
                        let q = w.block(b);
                        let ((p, r), (s, t)) = (rng::normal_pair(q[0], q[1]), rng::normal_pair(q[2], q[3]));
                        [p, r, s, t]
                    })
                    .collect();
                let (x1, x2, mut s) = (normals[..n].to_vec(), normals[4..4 + n].to_vec(), normals[8..8 + n].to_vec());
                let norm = s.iter().map(|c| c * c).sum::<f64>().sqrt();
                s.iter_mut().for_each(|c| *c /= norm);
                let v1: Vec<f64> = x1.iter().map(|x| x * (tk / mk).sqrt()).collect();
                let v2: Vec<f64> = x2.iter().map(|x| x * (tl / ml).sqrt()).collect();
                let g = (0..n).map(|c| (v1[c] - v2[c]) * s[c]).sum::<f64>();
                if g <= 0.0 {
                    continue;
                }
                let v1s = (0..n).map(|c| v1[c] * s[c]).sum::<f64>();
                let v1sq = v1.iter().map(|c| c * c).sum::<f64>();
                let dv2 = -2.0 * kick * g * v1s + kick * kick * g * g;
                let dv4 = 2.0 * v1sq * dv2 + dv2 * dv2;
                let (w1, w2) =
                    (s2(0.5 * x1.iter().map(|c| c * c).sum::<f64>()), s2(0.5 * x2.iter().map(|c| c * c).sum::<f64>()));
                let vals = [dv2, dv2 * w1, dv2 * w2, dv4, dv4 * w1, dv4 * w2].map(|v| area * g * v);
                for q in 0..6 {
                    sum[q] += vals[q];
                    sq[q] += vals[q] * vals[q];
                }
            }
            let exact = sonine_moments(d, mk / (2.0 * tk), ml / (2.0 * tl), kick);
            for q in [0, 3] {
                let mean = sum[q] / draws as f64;
                let err = ((sq[q] / draws as f64 - mean * mean) / draws as f64).sqrt();
                assert!(
                    (mean - exact[q]).abs() < 5.0 * err,
                    "{d:?} moment {q}: Monte Carlo {mean} ± {err}, closed form {}",
                    exact[q]
                );
            }
        }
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
