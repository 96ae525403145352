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
}
