//! First-Sonine kinetic theory of the homogeneous cooling state of smooth
//! inelastic hard spheres in d = 3 (Brey, Dufty, Kim and Santos, PRE 58, 4638
//! (1998)), in the units of the paper: lengths in ℓ0 = 1/(n σ²), velocities in
//! v_h = (2 T_h / m)^{1/2}, times in ℓ0 / v_h (docs/method.md §1, §5).

use serde::Serialize;
use std::f64::consts::PI;

/// √(2π): the elastic collision frequency per particle is 2√(2π) in these units.
pub const SQRT_2PI: f64 = 2.506_628_274_631_000_7;

/// Fourth cumulant of the HCS velocity distribution,
/// a2 = 16 (1 − α)(1 − 2α²) / (81 − 17α + 30 α² (1 − α)).
pub fn a2(alpha: f64) -> f64 {
    16.0 * (1.0 - alpha) * (1.0 - 2.0 * alpha * alpha) / (81.0 - 17.0 * alpha + 30.0 * alpha * alpha * (1.0 - alpha))
}

/// Reduced cooling rate ζ* = ζ ℓ0 / v_h = (2√(2π)/3)(1 − α²)(1 + 3 a2/16).
pub fn zeta_star(alpha: f64) -> f64 {
    (2.0 * SQRT_2PI / 3.0) * (1.0 - alpha * alpha) * (1.0 + 3.0 * a2(alpha) / 16.0)
}

/// Reduced collision frequency per particle, ν* = 2√(2π)(1 − a2/16).
pub fn collision_frequency(alpha: f64) -> f64 {
    2.0 * SQRT_2PI * (1.0 - a2(alpha) / 16.0)
}

/// Shear viscosity relative to the elastic Boltzmann value η0:
/// η/η0 = 1 / (ν_η − ζ̂/2), ν_η = (3 − α)(1 + α)(1 − a2/32)/4,
/// ζ̂ = (5/12)(1 − α²)(1 + 3 a2/16).
pub fn eta_over_eta0(alpha: f64) -> f64 {
    let a2 = a2(alpha);
    let nu_eta = (3.0 - alpha) * (1.0 + alpha) * (1.0 - a2 / 32.0) / 4.0;
    let zeta_hat = (5.0 / 12.0) * (1.0 - alpha * alpha) * (1.0 + 3.0 * a2 / 16.0);
    1.0 / (nu_eta - zeta_hat / 2.0)
}

/// Reduced shear viscosity η* = η/(m n ℓ0 v_h) = (5/(16√(2π))) η/η0.
pub fn eta_star(alpha: f64) -> f64 {
    5.0 / (16.0 * SQRT_2PI) * eta_over_eta0(alpha)
}

/// Critical length of the shear instability, L_c = 2π (2 η*/ζ*)^{1/2} (in ℓ0).
/// Infinite for α = 1 (no instability).
pub fn critical_length(alpha: f64) -> f64 {
    2.0 * PI * (2.0 * eta_star(alpha) / zeta_star(alpha)).sqrt()
}

/// Critical wave number k_c = (ζ*/(2η*))^{1/2}.
pub fn critical_wavenumber(alpha: f64) -> f64 {
    (zeta_star(alpha) / (2.0 * eta_star(alpha))).sqrt()
}

/// Growth rate of the transverse mode k: λ⊥(k) = ζ*/2 − η* k².
pub fn lambda_perp(alpha: f64, k: f64) -> f64 {
    zeta_star(alpha) / 2.0 - eta_star(alpha) * k * k
}

/// Stationary ⟨|ω_k⊥|²⟩ = −Λ_x² η* k² / (N λ⊥(k)), both transverse components
/// summed; `None` where the mode is unstable (λ⊥ ≥ 0).
pub fn transverse_mode_power(alpha: f64, lx: f64, n: f64, k: f64) -> Option<f64> {
    let lam = lambda_perp(alpha, k);
    (lam < 0.0).then(|| -lx * lx * eta_star(alpha) * k * k / (n * lam))
}

/// Critical amplitude of the mean energy, A_ε = 2/(N_x L_c).
pub fn a_epsilon(alpha: f64, nx: f64) -> f64 {
    2.0 / (nx * critical_length(alpha))
}

/// Critical amplitude of the energy fluctuations, A_σ = √2/(N_x L_c).
pub fn a_sigma(alpha: f64, nx: f64) -> f64 {
    2f64.sqrt() / (nx * critical_length(alpha))
}

/// Relaxation time of the energy fluctuations, τ_E = 1/(2 ζ* δL), with
/// δL = (L_c − L_x)/L_c; in time units ℓ0/v_h. `None` at or beyond L_c.
pub fn energy_relaxation_time(alpha: f64, lx: f64) -> Option<f64> {
    let dl = (critical_length(alpha) - lx) / critical_length(alpha);
    (dl > 0.0).then(|| 1.0 / (2.0 * zeta_star(alpha) * dl))
}

/// First-Sonine a2 of the steady state driven by a white-noise thermostat
/// (van Noije & Ernst, Granular Matter 1, 57 (1998), heated case, d = 3):
/// a2 = 16 (1 − α)(1 − 2α²) / (241 − 177α + 30 α² (1 − α)).
/// The free HCS value is [`a2`]; the heating replaces the HCS's ζ-term in
/// the fourth-moment balance by the kick's, which changes the denominator
/// (docs/method.md §9).
pub fn a2_white_noise(alpha: f64) -> f64 {
    16.0 * (1.0 - alpha) * (1.0 - 2.0 * alpha * alpha) / (241.0 - 177.0 * alpha + 30.0 * alpha * alpha * (1.0 - alpha))
}

/// Reduced cooling rate of the white-noise steady state:
/// ζ* = (2√(2π)/3)(1 − α²)(1 + 3 a2_wn/16).
pub fn zeta_star_white_noise(alpha: f64) -> f64 {
    (2.0 * SQRT_2PI / 3.0) * (1.0 - alpha * alpha) * (1.0 + 3.0 * a2_white_noise(alpha) / 16.0)
}

/// Steady temperature of N particles driven by white noise of strength ξ²
/// (each velocity component kicked with variance ξ² Δs per step, then the
/// centre-of-mass velocity removed, which takes 1/N of the kick's energy):
/// heating ξ²(1 − 1/N) = cooling ζ T = ζ* √(2T) T, so
/// T = (ξ² (1 − 1/N) / (√2 ζ*_wn))^{2/3} (docs/method.md §9).
pub fn white_noise_temperature(alpha: f64, strength: f64, particles: f64) -> f64 {
    (strength * (1.0 - 1.0 / particles) / (std::f64::consts::SQRT_2 * zeta_star_white_noise(alpha))).powf(2.0 / 3.0)
}

/// The strength ξ² that makes [`white_noise_temperature`] equal `t`.
pub fn white_noise_strength(alpha: f64, t: f64, particles: f64) -> f64 {
    std::f64::consts::SQRT_2 * zeta_star_white_noise(alpha) * t.powf(1.5) / (1.0 - 1.0 / particles)
}

/// Rough inelastic hard spheres in the Maxwellian approximation
/// (Huthmann & Zippelius, PRE 56, R6275 (1997); Luding, Huthmann, McNamara
/// & Zippelius, PRE 58, 3416 (1998)); derivation in docs/method.md §8.
///
/// A collision changes the relative velocity of the contact points,
/// g_c = g − σ̂ × (u_i + u_j) with u = (σ/2) ω the spin velocity, by
/// σ̂·g_c′ = −α σ̂·g_c and (g_c′)_t = −β (g_c)_t; with κ = 4I/(mσ²) the
/// impulse per unit mass is η_n (g·σ̂) σ̂ + η_t (g_c)_t, η_n = (1 + α)/2,
/// η_t = (1 + β) κ / (2 (1 + κ)). Averaged over Maxwellian velocities and
/// spins at T_tr and T_rot = θ T_tr, the temperatures cool at
///
///   ζ_tr = (4ν/3) (A − B θ),   ζ_rot = (4ν/3) (C − B/θ),
///
/// A = (1 − α²)/4 + η_t (1 − η_t), B = η_t²/κ, C = (η_t/κ)(1 − η_t/κ),
/// ν = 2√(2π) v_T the collision frequency.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Rough {
    pub alpha: f64,
    pub beta: f64,
    pub inertia: f64,
}

impl Rough {
    /// η_t = (1 + β) κ / (2 (1 + κ)).
    pub fn eta_t(&self) -> f64 {
        (1.0 + self.beta) * self.inertia / (2.0 * (1.0 + self.inertia))
    }

    /// (A, B, C) of the cooling rates.
    pub fn coefficients(&self) -> (f64, f64, f64) {
        let (e, k) = (self.eta_t(), self.inertia);
        let a = 0.25 * (1.0 - self.alpha * self.alpha) + e * (1.0 - e);
        (a, e * e / k, (e / k) * (1.0 - e / k))
    }

    /// ζ_tr/v_T at a ratio θ = T_rot/T_tr: (8√(2π)/3)(A − Bθ).
    pub fn zeta_star_tr(&self, theta: f64) -> f64 {
        let (a, b, _) = self.coefficients();
        (8.0 * SQRT_2PI / 3.0) * (a - b * theta)
    }

    /// ζ_rot/v_T (v_T of the translational temperature) at θ: (8√(2π)/3)(C − B/θ).
    pub fn zeta_star_rot(&self, theta: f64) -> f64 {
        let (_, b, c) = self.coefficients();
        (8.0 * SQRT_2PI / 3.0) * (c - b / theta)
    }

    /// T_rot/T_tr of the HCS, where both cool at one rate: ζ_tr = ζ_rot gives
    /// B θ² + (C − A) θ − B = 0, whose positive root is
    /// θ = [A − C + √((A − C)² + 4B²)] / (2B). Infinite for smooth spheres
    /// (β = −1: B = 0, rotation decouples and keeps its energy).
    pub fn temperature_ratio(&self) -> f64 {
        let (a, b, c) = self.coefficients();
        if b == 0.0 {
            return f64::INFINITY;
        }
        let d = a - c;
        // The root written without cancellation for either sign of A − C.
        if d >= 0.0 {
            (d + (d * d + 4.0 * b * b).sqrt()) / (2.0 * b)
        } else {
            2.0 * b / ((d * d + 4.0 * b * b).sqrt() - d)
        }
    }

    /// The HCS's reduced cooling rate ζ* = ζ_tr/v_T at the HCS ratio (≥ 0:
    /// collisions never gain energy; elastic perfectly rough or smooth
    /// spheres give 0, up to round-off).
    pub fn zeta_star(&self) -> f64 {
        self.zeta_star_tr(self.temperature_ratio()).max(0.0)
    }
}

/// Everything `granwgpu theory` prints for one α.
#[derive(Clone, Debug, Serialize)]
pub struct TheoryRow {
    pub alpha: f64,
    pub a2: f64,
    pub zeta_star: f64,
    pub collision_frequency: f64,
    pub eta_star: f64,
    pub critical_length: f64,
    pub critical_wavenumber: f64,
    /// A_ε for the paper's N_x = 2500.
    pub a_epsilon: f64,
    /// A_σ for the paper's N_x = 2500.
    pub a_sigma: f64,
    /// a2 and ζ* of the white-noise steady state ([`a2_white_noise`]).
    pub a2_white_noise: f64,
    pub zeta_star_white_noise: f64,
}

/// The paper's linear particle density N_x = N/L_x = 2500 ℓ0⁻¹ (Δx = 0.04, N̄_c = 100).
pub const PAPER_NX: f64 = 2500.0;

impl TheoryRow {
    pub fn new(alpha: f64) -> Self {
        TheoryRow {
            alpha,
            a2: a2(alpha),
            zeta_star: zeta_star(alpha),
            collision_frequency: collision_frequency(alpha),
            eta_star: eta_star(alpha),
            critical_length: critical_length(alpha),
            critical_wavenumber: critical_wavenumber(alpha),
            a_epsilon: a_epsilon(alpha, PAPER_NX),
            a_sigma: a_sigma(alpha, PAPER_NX),
            a2_white_noise: a2_white_noise(alpha),
            zeta_star_white_noise: zeta_star_white_noise(alpha),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Theory column of the paper's Table 1, to the printed digits.
    #[test]
    fn table1_theory_column() {
        for (alpha, lc) in [(0.95, 7.86), (0.90, 5.70), (0.85, 4.77), (0.80, 4.23), (0.75, 3.88)] {
            let got = (critical_length(alpha) * 100.0).round() / 100.0;
            assert_eq!(got, lc, "alpha = {alpha}: L_c = {}", critical_length(alpha));
        }
    }

    #[test]
    fn elastic_limit() {
        assert_eq!(a2(1.0), 0.0);
        assert_eq!(zeta_star(1.0), 0.0);
        assert!((collision_frequency(1.0) - 2.0 * SQRT_2PI).abs() < 1e-15);
        // η0 in the paper's units: 5/(16 √(2π)).
        assert!((eta_star(1.0) - 5.0 / (16.0 * SQRT_2PI)).abs() < 1e-15);
        assert!(critical_length(1.0).is_infinite());
    }

    #[test]
    fn a2_changes_sign_at_inverse_sqrt2() {
        assert!(a2(0.8) < 0.0);
        assert!(a2(0.5) > 0.0);
        assert!(a2(std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
    }

    #[test]
    fn critical_wavelength_is_where_mode_is_marginal() {
        let a = 0.9;
        let kc = critical_wavenumber(a);
        assert!(lambda_perp(a, kc).abs() < 1e-14);
        assert!((2.0 * PI / kc - critical_length(a)).abs() < 1e-12);
        // docs/method.md §5: τ_E in collisions per particle, √(2π)/(ζ* δL) = 66 at 0.88 L_c.
        let tau = energy_relaxation_time(a, 0.88 * critical_length(a)).unwrap();
        let cpp = tau * 2.0 * SQRT_2PI;
        assert!((cpp - 66.0).abs() < 1.0, "{cpp}");
    }
    /// β = 1 with α = 1 (elastic, perfectly rough) gives equipartition and
    /// no cooling; the HCS ratio makes both rates equal; β → −1 decouples
    /// rotation (ζ_tr → the smooth Maxwellian rate at any θ, ζ_rot → 0).
    #[test]
    fn rough_sphere_limits() {
        let r = Rough { alpha: 1.0, beta: 1.0, inertia: 0.4 };
        assert!((r.temperature_ratio() - 1.0).abs() < 1e-14, "{}", r.temperature_ratio());
        assert!(r.zeta_star().abs() < 1e-14);
        for kappa in [0.1, 0.4, 2.0 / 3.0] {
            let r = Rough { alpha: 1.0, beta: 1.0, inertia: kappa };
            assert!((r.temperature_ratio() - 1.0).abs() < 1e-13);
        }
        for beta in [-0.5, 0.0, 0.5, 1.0] {
            let r = Rough { alpha: 0.9, beta, inertia: 0.4 };
            let th = r.temperature_ratio();
            assert!(th > 0.0 && th.is_finite());
            assert!((r.zeta_star_tr(th) - r.zeta_star_rot(th)).abs() < 1e-13, "beta {beta}");
        }
        let smooth = (2.0 * SQRT_2PI / 3.0) * (1.0 - 0.81);
        for theta in [0.3, 1.0, 3.0] {
            let r = Rough { alpha: 0.9, beta: -1.0 + 1e-9, inertia: 0.4 };
            assert!((r.zeta_star_tr(theta) - smooth).abs() < 1e-8);
            assert!(r.zeta_star_rot(theta).abs() < 1e-8);
        }
        assert!(Rough { alpha: 0.9, beta: -1.0, inertia: 0.4 }.temperature_ratio().is_infinite());
        // Rotation always cools the translation less at α < 1 (energy flows
        // from rotation to translation when T_rot > T_tr and back).
        let r = Rough { alpha: 0.9, beta: 0.0, inertia: 0.4 };
        assert!(r.temperature_ratio() < 1.0);
    }

    #[test]
    fn white_noise_theory() {
        // Elastic: no a2, no cooling; at α = 1/√2 a2 changes sign like the HCS one.
        assert_eq!(a2_white_noise(1.0), 0.0);
        assert!(a2_white_noise(std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
        // The heated a2 is smaller in size than the free one.
        for alpha in [0.3, 0.5, 0.9] {
            assert!(a2_white_noise(alpha).abs() < a2(alpha).abs());
        }
        let t = white_noise_temperature(0.9, white_noise_strength(0.9, 0.5, 2000.0), 2000.0);
        assert!((t - 0.5).abs() < 1e-14);
        // The balance itself: ξ²(1 − 1/N) = ζ* √(2T) T.
        let (xi2, n) = (0.3, 1000.0);
        let t = white_noise_temperature(0.8, xi2, n);
        assert!((xi2 * (1.0 - 1.0 / n) - zeta_star_white_noise(0.8) * (2.0 * t).sqrt() * t).abs() < 1e-14);
    }
}

/// The α of `granwgpu theory` when none is given: the paper's five.
pub const PAPER_ALPHAS: [f64; 5] = [0.95, 0.90, 0.85, 0.80, 0.75];

/// A parameter the theory tables cannot take.
#[derive(Debug, thiserror::Error)]
pub enum TheoryError {
    #[error("--alpha {0}: the coefficient of restitution must lie in (0, 1]")]
    Alpha(f64),
    #[error("--beta {0}: the tangential restitution must lie in [-1, 1]")]
    Beta(f64),
    #[error("--inertia {0}: kappa = 4I/(m sigma^2) lies in (0, 2/3]")]
    Inertia(f64),
    #[error("--strength {0}: must be positive")]
    Strength(f64),
    #[error("--particles {0}: at least 2 particles are needed")]
    Particles(u64),
}

/// One row of the rough-sphere table (Maxwellian approximation,
/// docs/method.md §8).
#[derive(Clone, Debug, Serialize)]
pub struct RoughRow {
    pub alpha: f64,
    pub beta: f64,
    pub inertia: f64,
    pub eta_t: f64,
    pub temperature_ratio: f64,
    pub zeta_star_tr: f64,
}

/// The white-noise steady temperature of N particles (docs/method.md §9).
#[derive(Clone, Debug, Serialize)]
pub struct WhiteNoiseRow {
    pub alpha: f64,
    pub strength: f64,
    pub particles: u64,
    pub temperature: f64,
}

/// What `granwgpu theory` tabulates beyond the smooth gas: rough spheres for
/// each α and β, and the white-noise temperature for each α when a
/// strength is given.
#[derive(Clone, Debug, Serialize)]
pub struct EffectsTable {
    /// The α of the table (the paper's five when none is given).
    pub alphas: Vec<f64>,
    pub inertia: f64,
    pub rough: Vec<RoughRow>,
    pub white_noise: Vec<WhiteNoiseRow>,
}

impl EffectsTable {
    /// Checks every parameter before anything is computed.
    pub fn new(
        alphas: Vec<f64>,
        betas: &[f64],
        inertia: f64,
        strength: Option<f64>,
        particles: u64,
    ) -> Result<EffectsTable, TheoryError> {
        if let Some(a) = alphas.iter().find(|a| !(**a > 0.0 && **a <= 1.0)) {
            return Err(TheoryError::Alpha(*a));
        }
        let alphas = if alphas.is_empty() { PAPER_ALPHAS.to_vec() } else { alphas };
        if particles < 2 {
            return Err(TheoryError::Particles(particles));
        }
        if let Some(b) = betas.iter().find(|b| !(-1.0..=1.0).contains(*b)) {
            return Err(TheoryError::Beta(*b));
        }
        if !(inertia > 0.0 && inertia <= 2.0 / 3.0) {
            return Err(TheoryError::Inertia(inertia));
        }
        if let Some(x) = strength
            && !(x > 0.0 && x.is_finite())
        {
            return Err(TheoryError::Strength(x));
        }
        let rough = (alphas.iter())
            .flat_map(|&alpha| betas.iter().map(move |&beta| (alpha, beta)))
            .map(|(alpha, beta)| {
                let r = Rough { alpha, beta, inertia };
                RoughRow {
                    alpha,
                    beta,
                    inertia,
                    eta_t: r.eta_t(),
                    temperature_ratio: r.temperature_ratio(),
                    zeta_star_tr: r.zeta_star(),
                }
            })
            .collect();
        let white_noise = strength
            .map(|x| {
                (alphas.iter())
                    .map(|&alpha| WhiteNoiseRow {
                        alpha,
                        strength: x,
                        particles,
                        temperature: white_noise_temperature(alpha, x, particles as f64),
                    })
                    .collect()
            })
            .unwrap_or_default();
        Ok(EffectsTable { alphas, inertia, rough, white_noise })
    }
}
