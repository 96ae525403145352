//! First-Sonine kinetic theory of the homogeneous cooling state of smooth
//! inelastic hard spheres (d = 3: Brey, Dufty, Kim and Santos, PRE 58, 4638
//! (1998)) and hard disks (d = 2: the same expansion in d dimensions, van
//! Noije and Ernst, Granular Matter 1, 57 (1998); Garzó and Dufty, PRE 59,
//! 5895 (1999); Brey and Cubero, in Granular Gases, LNP 564 (2001)), in the
//! units of the paper: lengths in ℓ0 = 1/(n σ^{d−1}), velocities in
//! v_h = (2 T_h / m)^{1/2}, times in ℓ0 / v_h (docs/method.md §1, §5, §11).
//!
//! [`Hcs`] holds the formulas for either dimension; the free functions of α
//! are its values for spheres, which the sphere scenes have always used.

mod mixture;

pub use mixture::{MixtureHcs, MixtureReport, MixtureSonine, MixtureTheory, MixtureWhiteNoise, SpeciesTheory};

use crate::dimension::Dimension;
use serde::Serialize;
use std::f64::consts::PI;

/// √(2π): the elastic collision frequency per particle is 2√(2π) in these units.
pub const SQRT_2PI: f64 = crate::dimension::SQRT_2PI;

/// The first-Sonine HCS of smooth particles of restitution α in d dimensions.
/// Each formula is written in d; the d-dependent constants come from
/// [`Dimension`], and for d = 3 every value is bitwise the sphere formula
/// the engines always used (a test keeps it so).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hcs {
    pub alpha: f64,
    pub dimension: Dimension,
}

impl Hcs {
    pub fn new(alpha: f64, dimension: Dimension) -> Hcs {
        Hcs { alpha, dimension }
    }

    /// Hard spheres.
    pub fn spheres(alpha: f64) -> Hcs {
        Hcs::new(alpha, Dimension::Three)
    }

    fn d(&self) -> f64 {
        self.dimension.real()
    }

    /// Fourth cumulant of the HCS velocity distribution (van Noije and Ernst),
    /// a2 = 16 (1 − α)(1 − 2α²) / (9 + 24d − (41 − 8d)α + 30 α² (1 − α)):
    /// 81 − 17α + … for spheres, 57 − 25α + … for disks.
    pub fn a2(&self) -> f64 {
        let (alpha, d) = (self.alpha, self.d());
        16.0 * (1.0 - alpha) * (1.0 - 2.0 * alpha * alpha)
            / ((9.0 + 24.0 * d) - (41.0 - 8.0 * d) * alpha + 30.0 * alpha * alpha * (1.0 - alpha))
    }

    /// Reduced cooling rate ζ* = ζ ℓ0 / v_h = (√2 π^{(d−1)/2}/(dΓ(d/2)))
    /// (1 − α²)(1 + 3 a2/16): (2√(2π)/3)(…) for spheres, (√(2π)/2)(…) for disks.
    pub fn zeta_star(&self) -> f64 {
        let alpha = self.alpha;
        self.dimension.cooling_prefactor() * (1.0 - alpha * alpha) * (1.0 + 3.0 * self.a2() / 16.0)
    }

    /// Reduced collision frequency per particle, ν* = (√2 π^{(d−1)/2}/Γ(d/2))
    /// (1 − a2/16): 2√(2π)(…) for spheres, √(2π)(…) for disks.
    pub fn collision_frequency(&self) -> f64 {
        self.dimension.collision_frequency() * (1.0 - self.a2() / 16.0)
    }

    /// Fourth cumulant of the steady state under the white-noise thermostat
    /// (van Noije and Ernst, heated case): the kicks replace the HCS's
    /// ζ-term in the fourth-moment balance, a2 = 16(1 − α)(1 − 2α²) /
    /// ((73 + 56d) − (105 + 24d)α + 30α²(1 − α)): 241 − 177α + … for
    /// spheres, 185 − 153α + … for disks (docs/method.md §9).
    pub fn a2_white_noise(&self) -> f64 {
        let (alpha, d) = (self.alpha, self.d());
        16.0 * (1.0 - alpha) * (1.0 - 2.0 * alpha * alpha)
            / ((73.0 + 56.0 * d) - (105.0 + 24.0 * d) * alpha + 30.0 * alpha * alpha * (1.0 - alpha))
    }

    /// ζ* of the white-noise steady state: the cooling prefactor times
    /// (1 − α²)(1 + 3a2_wn/16).
    pub fn zeta_star_white_noise(&self) -> f64 {
        let alpha = self.alpha;
        self.dimension.cooling_prefactor() * (1.0 - alpha * alpha) * (1.0 + 3.0 * self.a2_white_noise() / 16.0)
    }

    /// Steady temperature of N particles driven by white noise of strength
    /// ξ² (each velocity component kicked with variance ξ²Δs per step, then
    /// the centre-of-mass velocity removed, which takes 1/N of the kicks'
    /// energy): dT/dt = ξ²(1 − 1/N) in any d balances ζT = ζ*√(2T)T, so
    /// T = (ξ²(1 − 1/N)/(√2 ζ*_wn))^{2/3} (docs/method.md §9).
    pub fn white_noise_temperature(&self, strength: f64, particles: f64) -> f64 {
        (strength * (1.0 - 1.0 / particles) / (std::f64::consts::SQRT_2 * self.zeta_star_white_noise())).powf(2.0 / 3.0)
    }

    /// The strength ξ² that makes [`Self::white_noise_temperature`] equal `t`.
    pub fn white_noise_strength(&self, t: f64, particles: f64) -> f64 {
        std::f64::consts::SQRT_2 * self.zeta_star_white_noise() * t.powf(1.5) / (1.0 - 1.0 / particles)
    }

    /// ζ in the units of the elastic ν0 = p/η0 that the transport theory
    /// uses: ζ̂ = ((d + 2)/(4d))(1 − α²)(1 + 3a2/16) (5/12 for spheres).
    fn zeta_hat(&self) -> f64 {
        let (alpha, d) = (self.alpha, self.d());
        ((d + 2.0) / (4.0 * d)) * (1.0 - alpha * alpha) * (1.0 + 3.0 * self.a2() / 16.0)
    }

    /// Shear viscosity relative to the elastic value η0: η/η0 = 1/(ν_η − ζ̂/2),
    /// ν_η = ((2d + 3 − 3α)/(4d))(1 + α)(1 − a2/32) ((3 − α)(1 + α)(…)/4 for spheres).
    pub fn eta_over_eta0(&self) -> f64 {
        let (alpha, d) = (self.alpha, self.d());
        let nu_eta = ((2.0 * d + 3.0) / d - (3.0 / d) * alpha) * (1.0 + alpha) * (1.0 - self.a2() / 32.0) / 4.0;
        1.0 / (nu_eta - self.zeta_hat() / 2.0)
    }

    /// Reduced shear viscosity η* = η/(m n ℓ0 v_h) = (η0/(m n ℓ0 v_h)) η/η0.
    pub fn eta_star(&self) -> f64 {
        self.dimension.eta0() * self.eta_over_eta0()
    }

    /// Critical length of the shear instability, L_c = 2π (2 η*/ζ*)^{1/2} (in ℓ0):
    /// the transverse velocity's λ⊥(k) = ζ*/2 − η* k² is the same in any d.
    /// Infinite for α = 1 (no instability).
    pub fn critical_length(&self) -> f64 {
        2.0 * PI * (2.0 * self.eta_star() / self.zeta_star()).sqrt()
    }

    /// Critical wave number k_c = (ζ*/(2η*))^{1/2}.
    pub fn critical_wavenumber(&self) -> f64 {
        (self.zeta_star() / (2.0 * self.eta_star())).sqrt()
    }

    /// Growth rate of the transverse mode k: λ⊥(k) = ζ*/2 − η* k².
    pub fn lambda_perp(&self, k: f64) -> f64 {
        self.zeta_star() / 2.0 - self.eta_star() * k * k
    }

    /// Relaxation time of the energy fluctuations, τ_E = 1/(2 ζ* δL), with
    /// δL = (L_c − L_x)/L_c; in time units ℓ0/v_h. `None` at or beyond L_c.
    pub fn energy_relaxation_time(&self, lx: f64) -> Option<f64> {
        let lc = self.critical_length();
        let dl = (lc - lx) / lc;
        (dl > 0.0).then(|| 1.0 / (2.0 * self.zeta_star() * dl))
    }

    /// ν_κ in units of ν0: ((1 + α)/d)[(d − 1)/2 + 3(d + 8)(1 − α)/16
    /// + (4 + 5d − 3(4 − d)α) a2/512] (spheres: ((1 + α)/3)[1 + 33(1 − α)/16 + (19 − 3α) a2/512]).
    fn nu_kappa(&self) -> f64 {
        let (alpha, d) = (self.alpha, self.d());
        (1.0 + alpha) / d
            * ((d - 1.0) / 2.0
                + 3.0 * (d + 8.0) * (1.0 - alpha) / 16.0
                + ((4.0 + 5.0 * d) - 3.0 * (4.0 - d) * alpha) * self.a2() / 512.0)
    }

    /// Reduced thermal conductivity κ* = κ/(n ℓ0 v_h):
    /// κ/κ0 = ((d − 1)/d)(1 + 2a2)/(ν_κ − 2ζ̂), κ0 = (d(d + 2)/(2(d − 1))) η0.
    pub fn kappa_star(&self) -> f64 {
        let d = self.d();
        self.dimension.kappa0() * ((d - 1.0) / d) * (1.0 + 2.0 * self.a2()) / (self.nu_kappa() - 2.0 * self.zeta_hat())
    }

    /// Reduced coefficient of the heat flux along the density gradient
    /// (q = −κ∇T − μ∇n), μ* = μ/(T ℓ0 v_h):
    /// μn/(Tκ0) = 2ζ̂ (κ/κ0 + (d − 1)a2/(2dζ̂)) / (2ν_κ − 3ζ̂). Zero for elastic particles.
    pub fn mu_star(&self) -> f64 {
        let (zh, d) = (self.zeta_hat(), self.d());
        if zh == 0.0 {
            return 0.0;
        }
        let k0 = self.dimension.kappa0();
        let k = self.kappa_star() / k0;
        k0 * 2.0 * zh * (k + (d - 1.0) * self.a2() / (2.0 * d * zh)) / (2.0 * self.nu_kappa() - 3.0 * zh)
    }

    /// Stationary ⟨|ω_k⊥|²⟩ = −((d − 1)/2) Λ_x² η* k² / (N λ⊥(k)), the d − 1
    /// transverse components summed; `None` where the mode is unstable (λ⊥ ≥ 0).
    pub fn transverse_mode_power(&self, lx: f64, n: f64, k: f64) -> Option<f64> {
        let lam = self.lambda_perp(k);
        let components = (self.d() - 1.0) / 2.0;
        (lam < 0.0).then(|| components * (-lx * lx * self.eta_star() * k * k / (n * lam)))
    }

    /// Critical amplitude of the mean energy, A_ε = 3(d − 1)/(d N_x L_c)
    /// (2/(N_x L_c) for spheres, 3/(2 N_x L_c) for disks; docs/method.md §10, §11).
    pub fn a_epsilon(&self, nx: f64) -> f64 {
        let d = self.d();
        (3.0 * (d - 1.0) / d) / (nx * self.critical_length())
    }

    /// Critical amplitude of the energy fluctuations, A_σ = (9(d − 1)/d²)^{1/2}/(N_x L_c)
    /// (√2/(N_x L_c) for spheres, (3/2)/(N_x L_c) for disks).
    pub fn a_sigma(&self, nx: f64) -> f64 {
        let d = self.d();
        (9.0 * (d - 1.0) / (d * d)).sqrt() / (nx * self.critical_length())
    }

    /// The linearised hydrodynamics of the HCS for the longitudinal fields of
    /// wave number k, in the steady representation (docs/method.md §10): the
    /// density ρ_k, the temperature θ_k and the longitudinal velocity (written
    /// i v_k, which makes the matrix real) evolve as d(ρ, θ, v)/ds = M (ρ, θ, v),
    ///
    ///   M = [[0, 0, k],
    ///        [−(ζ* + (2/d)μ*k²), −(ζ*/2 + (2/d)κ*k²), (2/d)k],
    ///        [−k/2, −k/2, ζ*/2 − (2(d − 1)/d)η*k²]].
    pub fn longitudinal_matrix(&self, k: f64) -> [[f64; 3]; 3] {
        let (z, e, kap, mu) = (self.zeta_star(), self.eta_star(), self.kappa_star(), self.mu_star());
        let (k2, d) = (k * k, self.d());
        let (two_d, visc) = (2.0 / d, 2.0 * (d - 1.0) / d);
        [
            [0.0, 0.0, k],
            [-(z + two_d * mu * k2), -(z / 2.0 + two_d * kap * k2), two_d * k],
            [-k / 2.0, -k / 2.0, z / 2.0 - visc * e * k2],
        ]
    }

    /// The amplitude growth rate of the fastest longitudinal mode (the
    /// largest real part among the eigenvalues of [`Hcs::longitudinal_matrix`]).
    pub fn longitudinal_growth(&self, k: f64) -> f64 {
        largest_real_part(self.longitudinal_matrix(k))
    }

    /// Critical wave number of the heat mode: det M(k) = (k²/2)[ζ*/2 − (2/d)(κ* − μ*)k²]
    /// vanishes at k_h² = dζ*/(4(κ* − μ*)).
    pub fn heat_critical_wavenumber(&self) -> f64 {
        (self.d() * self.zeta_star() / (4.0 * (self.kappa_star() - self.mu_star()))).sqrt()
    }

    /// L_h = 2π/k_h: a box longer than this along an axis has an unstable heat
    /// (clustering) mode along it. Infinite for α = 1.
    pub fn heat_critical_length(&self) -> f64 {
        2.0 * PI / self.heat_critical_wavenumber()
    }
}

/// a2 of spheres ([`Hcs::a2`]).
pub fn a2(alpha: f64) -> f64 {
    Hcs::spheres(alpha).a2()
}

/// ζ* of spheres ([`Hcs::zeta_star`]).
pub fn zeta_star(alpha: f64) -> f64 {
    Hcs::spheres(alpha).zeta_star()
}

/// ν* of spheres ([`Hcs::collision_frequency`]).
pub fn collision_frequency(alpha: f64) -> f64 {
    Hcs::spheres(alpha).collision_frequency()
}

/// η/η0 of spheres ([`Hcs::eta_over_eta0`]).
pub fn eta_over_eta0(alpha: f64) -> f64 {
    Hcs::spheres(alpha).eta_over_eta0()
}

/// η* of spheres ([`Hcs::eta_star`]).
pub fn eta_star(alpha: f64) -> f64 {
    Hcs::spheres(alpha).eta_star()
}

/// L_c of spheres ([`Hcs::critical_length`]).
pub fn critical_length(alpha: f64) -> f64 {
    Hcs::spheres(alpha).critical_length()
}

/// k_c of spheres ([`Hcs::critical_wavenumber`]).
pub fn critical_wavenumber(alpha: f64) -> f64 {
    Hcs::spheres(alpha).critical_wavenumber()
}

/// λ⊥(k) of spheres ([`Hcs::lambda_perp`]).
pub fn lambda_perp(alpha: f64, k: f64) -> f64 {
    Hcs::spheres(alpha).lambda_perp(k)
}

/// The transverse mode power of spheres ([`Hcs::transverse_mode_power`]).
pub fn transverse_mode_power(alpha: f64, lx: f64, n: f64, k: f64) -> Option<f64> {
    Hcs::spheres(alpha).transverse_mode_power(lx, n, k)
}

/// A_ε = 2/(N_x L_c) of spheres ([`Hcs::a_epsilon`]).
pub fn a_epsilon(alpha: f64, nx: f64) -> f64 {
    Hcs::spheres(alpha).a_epsilon(nx)
}

/// A_σ = √2/(N_x L_c) of spheres ([`Hcs::a_sigma`]).
pub fn a_sigma(alpha: f64, nx: f64) -> f64 {
    Hcs::spheres(alpha).a_sigma(nx)
}

/// τ_E of spheres ([`Hcs::energy_relaxation_time`]).
pub fn energy_relaxation_time(alpha: f64, lx: f64) -> Option<f64> {
    Hcs::spheres(alpha).energy_relaxation_time(lx)
}

/// [`Hcs::a2_white_noise`] of spheres.
pub fn a2_white_noise(alpha: f64) -> f64 {
    Hcs::spheres(alpha).a2_white_noise()
}

/// [`Hcs::zeta_star_white_noise`] of spheres.
pub fn zeta_star_white_noise(alpha: f64) -> f64 {
    Hcs::spheres(alpha).zeta_star_white_noise()
}

/// [`Hcs::white_noise_temperature`] of spheres.
pub fn white_noise_temperature(alpha: f64, strength: f64, particles: f64) -> f64 {
    Hcs::spheres(alpha).white_noise_temperature(strength, particles)
}

/// [`Hcs::white_noise_strength`] of spheres.
pub fn white_noise_strength(alpha: f64, t: f64, particles: f64) -> f64 {
    Hcs::spheres(alpha).white_noise_strength(t, particles)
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

/// κ* of spheres ([`Hcs::kappa_star`]).
pub fn kappa_star(alpha: f64) -> f64 {
    Hcs::spheres(alpha).kappa_star()
}

/// μ* of spheres ([`Hcs::mu_star`]).
pub fn mu_star(alpha: f64) -> f64 {
    Hcs::spheres(alpha).mu_star()
}

/// The longitudinal matrix of spheres ([`Hcs::longitudinal_matrix`]).
pub fn longitudinal_matrix(alpha: f64, k: f64) -> [[f64; 3]; 3] {
    Hcs::spheres(alpha).longitudinal_matrix(k)
}

/// The largest real part among the eigenvalues of [`longitudinal_matrix`]:
/// the amplitude growth rate of the fastest longitudinal mode (the heat
/// mode, positive for k < k_h).
pub fn longitudinal_growth(alpha: f64, k: f64) -> f64 {
    Hcs::spheres(alpha).longitudinal_growth(k)
}

/// The largest real part among the eigenvalues of a real 3 × 3 matrix.
fn largest_real_part(m: [[f64; 3]; 3]) -> f64 {
    // λ³ − tr λ² + c λ − det = 0.
    let tr = m[0][0] + m[1][1] + m[2][2];
    let c = m[0][0] * m[1][1] - m[0][1] * m[1][0] + m[0][0] * m[2][2] - m[0][2] * m[2][0] + m[1][1] * m[2][2]
        - m[1][2] * m[2][1];
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let p = |l: f64| ((l - tr) * l + c) * l - det;
    // A real root by bisection on a bracket that holds every root (Cauchy's bound).
    let bound = 1.0 + tr.abs().max(c.abs()).max(det.abs());
    let (mut lo, mut hi) = (-bound, bound);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (p(lo) < 0.0) == (p(mid) < 0.0) { lo = mid } else { hi = mid }
    }
    let r = 0.5 * (lo + hi);
    // The other two: λ² − (tr − r) λ + det/r… from the deflated quadratic
    // λ² + b λ + q with b = r − tr, q = c + r b.
    let b = r - tr;
    let q = c + r * b;
    let disc = b * b - 4.0 * q;
    let other = if disc >= 0.0 { (-b + disc.sqrt()) / 2.0 } else { -b / 2.0 };
    r.max(other)
}

/// k_h of spheres ([`Hcs::heat_critical_wavenumber`]).
pub fn heat_critical_wavenumber(alpha: f64) -> f64 {
    Hcs::spheres(alpha).heat_critical_wavenumber()
}

/// L_h of spheres ([`Hcs::heat_critical_length`]).
pub fn heat_critical_length(alpha: f64) -> f64 {
    Hcs::spheres(alpha).heat_critical_length()
}

impl BoxTheory {
    /// `granwgpu theory --box` (and the Python package's `theory.box`): one
    /// row per α (default: the paper's five) for the box of `lengths` in
    /// `cells` (default: cells of about 0.2) with `particles` (default 20
    /// per cell): three sides for spheres, two (a planar box) for disks;
    /// every argument checked, the error naming the option.
    pub fn table(
        alphas: &[f64],
        lengths: &[f64],
        cells: &[u32],
        particles: Option<u64>,
        dimension: Dimension,
    ) -> anyhow::Result<Vec<BoxTheory>> {
        let axes = dimension.count();
        if lengths.len() != axes || !(cells.is_empty() || cells.len() == axes) {
            if axes == 2 {
                anyhow::bail!(
                    "--box takes two lengths L_x,L_y and --cells two counts n_x,n_y for disks (--dimension 2: a planar box, e.g. --box 16,16 --cells 64,64)"
                );
            }
            anyhow::bail!(
                "--box takes three lengths L_x,L_y,L_z and --cells three counts n_x,n_y,n_z (e.g. --box 8.5,8.5,0.2 --cells 40,40,1; two of each with --dimension 2)"
            );
        }
        if let Some(a) = lengths.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
            anyhow::bail!(
                "--box: side {} is {}; give {axes} positive lengths (in l0)",
                "xyz".as_bytes()[a] as char,
                lengths[a]
            );
        }
        let c: Vec<u32> = if cells.is_empty() {
            lengths.iter().map(|x| (x / 0.2).ceil().max(1.0) as u32).collect()
        } else {
            cells.to_vec()
        };
        if c.contains(&0) {
            anyhow::bail!("--cells: every axis needs at least one cell");
        }
        let n = particles.map_or(20.0 * c.iter().map(|&x| x as f64).product::<f64>(), |p| p as f64);
        let alphas = if alphas.is_empty() { PAPER_ALPHAS.to_vec() } else { alphas.to_vec() };
        if let Some(a) = alphas.iter().find(|a| !(**a > 0.0 && **a < 1.0)) {
            anyhow::bail!("--alpha {a}: a box's instabilities need an inelastic gas, 0 < alpha < 1");
        }
        // A planar box is held with one cell of unit depth in z (domain.rs).
        let (l, c) = if axes == 2 {
            ([lengths[0], lengths[1], 1.0], [c[0], c[1], 1])
        } else {
            ([lengths[0], lengths[1], lengths[2]], [c[0], c[1], c[2]])
        };
        Ok(alphas.iter().map(|&a| BoxTheory::new_in(Hcs::new(a, dimension), l, c, n)).collect())
    }
}

/// What linear fluctuating hydrodynamics predicts for a periodic box of
/// sides `lengths` in `cells` cells with N particles (docs/method.md §10).
#[derive(Clone, Debug, Serialize)]
pub struct BoxTheory {
    pub alpha: f64,
    pub dimension: Dimension,
    /// (L_x, L_y, L_z); L_z = 1 for a planar box of disks (n_z = 1).
    pub lengths: [f64; 3],
    pub cells: [u32; 3],
    pub particles: f64,
    pub critical_length: f64,
    pub heat_critical_length: f64,
    /// The smallest wave vector of each axis the grid resolves.
    pub axes: Vec<AxisTheory>,
    /// Shear modes below k_c: the box is unstable, the predictions below are None.
    pub unstable_shear_modes: u32,
    /// The pole: ⟨ε⟩ = (6/(dN)) Σ_c (S_c/T_h − 1) (2/N for spheres) over
    /// the complex shear modes c (a pair ±k and one of the d − 1
    /// polarisations ⊥ k) of the k_min of each axis,
    /// S_c/T_h = 1/(1 − (k_c/k)²): the paper's 2/(NδL) for the column.
    pub epsilon_critical: Option<f64>,
    /// Their excess variance of ε, (6/(dN))² Σ_c [(S_c/T_h)² − 1].
    pub sigma2_critical: Option<f64>,
    /// The same sums over every shear mode of the box's lattice with
    /// kλ ≤ 1 (beyond it the hydrodynamic form does not hold; the modes
    /// above the cut, which the grid still resolves, add to a measured ⟨ε⟩).
    pub epsilon: Option<f64>,
    pub sigma2: Option<f64>,
    /// The same sums over every mode the grid resolves (|m_a| ≤ n_a/2),
    /// the hydrodynamic form taken beyond its validity: what a cube's
    /// measured ⟨ε⟩ came close to (docs/method.md §10).
    pub epsilon_lattice: Option<f64>,
    pub sigma2_lattice: Option<f64>,
}

/// The mean free path λ = 1/(√2 π n σ²) = 1/(√2 π) ℓ0 (the scene's checks
/// and the hydrodynamic cut of [`BoxTheory`]).
pub const MEAN_FREE_PATH: f64 = crate::dimension::SPHERES_MEAN_FREE_PATH;

/// One axis's k_min = 2π/L_a.
#[derive(Clone, Debug, Serialize)]
pub struct AxisTheory {
    pub axis: usize,
    pub k: f64,
    pub length_over_lc: f64,
    pub length_over_lh: f64,
    /// The shear power's growth rate ζ*(1 − (k/k_c)²) (negative: decays).
    pub shear_power_rate: f64,
    /// The heat mode power's growth rate 2 max Re λ(k) of [`longitudinal_matrix`].
    pub heat_power_rate: f64,
}

impl BoxTheory {
    /// A box of spheres.
    pub fn new(alpha: f64, lengths: [f64; 3], cells: [u32; 3], particles: f64) -> Self {
        Self::new_in(Hcs::spheres(alpha), lengths, cells, particles)
    }

    /// A box in d dimensions (a planar box of disks: n_z = 1, L_z = 1, as
    /// the domain holds it): d − 1 shear polarisations per wave vector, and
    /// ⟨ε⟩ = (6/(dN)) Σ_c (S_c/T_h − 1) (docs/method.md §11).
    pub fn new_in(hcs: Hcs, lengths: [f64; 3], cells: [u32; 3], particles: f64) -> Self {
        let (alpha, d) = (hcs.alpha, hcs.dimension);
        let kc = hcs.critical_wavenumber();
        let axes = (0..3)
            .filter(|&a| cells[a] > 1)
            .map(|a| {
                let k = 2.0 * PI / lengths[a];
                AxisTheory {
                    axis: a,
                    k,
                    length_over_lc: lengths[a] / hcs.critical_length(),
                    length_over_lh: lengths[a] / hcs.heat_critical_length(),
                    shear_power_rate: hcs.zeta_star() * (1.0 - (k / kc).powi(2)),
                    heat_power_rate: 2.0 * hcs.longitudinal_growth(k),
                }
            })
            .collect();
        let (polarisations, lambda) = ((d.count() - 1) as f64, d.mean_free_path());
        // The lattice's half space: m ≠ 0, the first nonzero m_a positive;
        // |m_a| ≤ n_a/2 (the grid's resolution), m_a = 0 on an axis of one cell.
        let range = |a: usize| -> std::ops::RangeInclusive<i64> {
            let h = (cells[a] / 2) as i64;
            if cells[a] > 1 { -h..=h } else { 0..=0 }
        };
        let (mut eps, mut var, mut unstable) = (0.0, 0.0, 0u32);
        let (mut eps_c, mut var_c, mut eps_l, mut var_l) = (0.0, 0.0, 0.0, 0.0);
        for mx in range(0) {
            for my in range(1) {
                for mz in range(2) {
                    let m = [mx, my, mz];
                    let first = m.iter().find(|&&v| v != 0);
                    if first.is_none_or(|&v| v < 0) {
                        continue;
                    }
                    let k2: f64 = (0..3).map(|a| (2.0 * PI * m[a] as f64 / lengths[a]).powi(2)).sum();
                    let r = kc * kc / k2;
                    if r >= 1.0 {
                        unstable += 2;
                        continue;
                    }
                    let s = 1.0 / (1.0 - r);
                    // The d − 1 transverse polarisations.
                    if m.iter().map(|v| v.abs()).sum::<i64>() == 1 {
                        eps_c += polarisations * (s - 1.0);
                        var_c += polarisations * (s * s - 1.0);
                    }
                    if k2 * lambda * lambda <= 1.0 {
                        eps += polarisations * (s - 1.0);
                        var += polarisations * (s * s - 1.0);
                    }
                    eps_l += polarisations * (s - 1.0);
                    var_l += polarisations * (s * s - 1.0);
                }
            }
        }
        let ok = unstable == 0 && alpha < 1.0;
        // 6/d: 2 for spheres (exactly), 3 for disks.
        let (e, v) = (6.0 / d.count() as f64, 36.0 / (d.count() * d.count()) as f64);
        BoxTheory {
            alpha,
            dimension: d,
            lengths,
            cells,
            particles,
            critical_length: hcs.critical_length(),
            heat_critical_length: hcs.heat_critical_length(),
            axes,
            unstable_shear_modes: unstable,
            epsilon_critical: ok.then(|| e * eps_c / particles),
            sigma2_critical: ok.then(|| v * var_c / (particles * particles)),
            epsilon: ok.then(|| e * eps / particles),
            sigma2: ok.then(|| v * var / (particles * particles)),
            epsilon_lattice: ok.then(|| e * eps_l / particles),
            sigma2_lattice: ok.then(|| v * var_l / (particles * particles)),
        }
    }
}

/// Everything `granwgpu theory` prints for one α and dimension (the same
/// keys for both; a value not derived for disks is null).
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
    /// a2 and ζ* of the white-noise steady state ([`Hcs::a2_white_noise`]).
    pub a2_white_noise: Option<f64>,
    pub zeta_star_white_noise: Option<f64>,
}

/// The paper's linear particle density N_x = N/L_x = 2500 ℓ0⁻¹ (Δx = 0.04, N̄_c = 100).
pub const PAPER_NX: f64 = 2500.0;

impl TheoryRow {
    pub fn new(alpha: f64, dimension: Dimension) -> Self {
        let h = Hcs::new(alpha, dimension);
        TheoryRow {
            alpha,
            a2: h.a2(),
            zeta_star: h.zeta_star(),
            collision_frequency: h.collision_frequency(),
            eta_star: h.eta_star(),
            critical_length: h.critical_length(),
            critical_wavenumber: h.critical_wavenumber(),
            a_epsilon: h.a_epsilon(PAPER_NX),
            a_sigma: h.a_sigma(PAPER_NX),
            a2_white_noise: Some(h.a2_white_noise()),
            zeta_star_white_noise: Some(h.zeta_star_white_noise()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The d = 3 values of [`Hcs`] are bitwise those of the sphere formulas
    /// as they were written before the dimension existed (copied here), so
    /// no sphere scene's durations, sizes or theory columns move.
    #[test]
    fn sphere_values_are_bitwise_the_sphere_formulas() {
        let old_a2 = |a: f64| 16.0 * (1.0 - a) * (1.0 - 2.0 * a * a) / (81.0 - 17.0 * a + 30.0 * a * a * (1.0 - a));
        let old_zeta = |a: f64| (2.0 * SQRT_2PI / 3.0) * (1.0 - a * a) * (1.0 + 3.0 * old_a2(a) / 16.0);
        let old_eta = |a: f64| {
            let a2 = old_a2(a);
            let nu_eta = (3.0 - a) * (1.0 + a) * (1.0 - a2 / 32.0) / 4.0;
            let zeta_hat = (5.0 / 12.0) * (1.0 - a * a) * (1.0 + 3.0 * a2 / 16.0);
            5.0 / (16.0 * SQRT_2PI) * (1.0 / (nu_eta - zeta_hat / 2.0))
        };
        let k0 = 3.75 * 5.0 / (16.0 * SQRT_2PI);
        let old_nu_kappa =
            |a: f64| (1.0 + a) / 3.0 * (1.0 + 33.0 * (1.0 - a) / 16.0 + (19.0 - 3.0 * a) * old_a2(a) / 512.0);
        let old_zh = |a: f64| (5.0 / 12.0) * (1.0 - a * a) * (1.0 + 3.0 * old_a2(a) / 16.0);
        let old_kappa = |a: f64| k0 * (2.0 / 3.0) * (1.0 + 2.0 * old_a2(a)) / (old_nu_kappa(a) - 2.0 * old_zh(a));
        let old_mu = |a: f64| {
            let zh = old_zh(a);
            k0 * 2.0 * zh * (old_kappa(a) / k0 + old_a2(a) / (3.0 * zh)) / (2.0 * old_nu_kappa(a) - 3.0 * zh)
        };
        for i in 1..200 {
            let a = i as f64 / 200.0;
            let h = Hcs::spheres(a);
            assert_eq!(h.a2().to_bits(), old_a2(a).to_bits(), "a2 at {a}");
            assert_eq!(h.zeta_star().to_bits(), old_zeta(a).to_bits(), "zeta* at {a}");
            assert_eq!(h.collision_frequency().to_bits(), (2.0 * SQRT_2PI * (1.0 - old_a2(a) / 16.0)).to_bits());
            assert_eq!(h.eta_star().to_bits(), old_eta(a).to_bits(), "eta* at {a}");
            let lc = 2.0 * PI * (2.0 * old_eta(a) / old_zeta(a)).sqrt();
            assert_eq!(h.critical_length().to_bits(), lc.to_bits(), "L_c at {a}");
            assert_eq!(h.kappa_star().to_bits(), old_kappa(a).to_bits(), "kappa* at {a}");
            assert_eq!(h.mu_star().to_bits(), old_mu(a).to_bits(), "mu* at {a}");
            let wn = 16.0 * (1.0 - a) * (1.0 - 2.0 * a * a) / (241.0 - 177.0 * a + 30.0 * a * a * (1.0 - a));
            let wn_zeta = (2.0 * SQRT_2PI / 3.0) * (1.0 - a * a) * (1.0 + 3.0 * wn / 16.0);
            assert_eq!(h.a2_white_noise().to_bits(), wn.to_bits(), "a2_wn at {a}");
            assert_eq!(h.zeta_star_white_noise().to_bits(), wn_zeta.to_bits(), "zeta*_wn at {a}");
            let t = (0.3 * (1.0 - 1.0 / 2000.0) / (std::f64::consts::SQRT_2 * wn_zeta)).powf(2.0 / 3.0);
            assert_eq!(h.white_noise_temperature(0.3, 2000.0).to_bits(), t.to_bits(), "T_wn at {a}");
        }
    }

    /// Hard disks: the published d = 2 forms (a2's denominator
    /// 57 − 25α + 30α²(1 − α); ζ* = (√(2π)/2)(1 − α²)(1 + 3a2/16);
    /// η0 = (1/(2σ))√(mT/π)), the elastic limits (a2 = 0, ν* = √(2π),
    /// η* = η0, κ* = 2η0 (κ0 = 4η0 times (d − 1)/d), μ* = 0), and the
    /// instability's L_c finite and falling as α falls.
    #[test]
    fn disk_values_follow_the_two_dimensional_forms() {
        for a in [0.5, 0.7, 0.8, 0.9, 0.95] {
            let h = Hcs::new(a, Dimension::Two);
            let a2 = 16.0 * (1.0 - a) * (1.0 - 2.0 * a * a) / (57.0 - 25.0 * a + 30.0 * a * a * (1.0 - a));
            assert!((h.a2() - a2).abs() < 1e-15);
            let z = SQRT_2PI / 2.0 * (1.0 - a * a) * (1.0 + 3.0 * a2 / 16.0);
            assert!((h.zeta_star() - z).abs() < 1e-15);
            assert!(h.critical_length().is_finite() && h.critical_length() > 0.0);
        }
        let e = Hcs::new(1.0, Dimension::Two);
        assert_eq!((e.a2(), e.zeta_star(), e.mu_star()), (0.0, 0.0, 0.0));
        assert_eq!(e.collision_frequency(), SQRT_2PI);
        assert!((e.eta_star() - 1.0 / (2.0 * SQRT_2PI)).abs() < 1e-15);
        assert!((e.kappa_star() - 2.0 / SQRT_2PI).abs() < 1e-15);
        let lc = |a: f64| Hcs::new(a, Dimension::Two).critical_length();
        assert!(lc(0.5) < lc(0.8) && lc(0.8) < lc(0.95));
    }

    /// The heat mode: elastic values, the determinant's root is where the
    /// fastest longitudinal mode is marginal, it grows below k_h and decays
    /// above; at k → 0 the longitudinal velocity grows at ζ*/2 (as the shear
    /// modes do). The heat mode goes unstable at a longer length than the
    /// shear mode (L_h ≈ 1.5 L_c at α = 0.9).
    #[test]
    fn heat_mode_is_marginal_at_its_critical_wavenumber() {
        let e0 = 5.0 / (16.0 * SQRT_2PI);
        assert!((kappa_star(1.0) - 3.75 * e0).abs() < 1e-15 && mu_star(1.0) == 0.0);
        for a in [0.95, 0.9, 0.8] {
            let kh = heat_critical_wavenumber(a);
            assert!(longitudinal_growth(a, kh).abs() < 1e-9, "alpha {a}: {}", longitudinal_growth(a, kh));
            assert!(longitudinal_growth(a, 0.9 * kh) > 0.0 && longitudinal_growth(a, 1.1 * kh) < 0.0);
            assert!((longitudinal_growth(a, 1e-6) - zeta_star(a) / 2.0).abs() < 1e-9);
            assert!(heat_critical_length(a) > critical_length(a));
        }
        let r = heat_critical_length(0.9) / critical_length(0.9);
        assert!((1.4..1.6).contains(&r), "L_h/L_c = {r}");
    }

    /// The box prediction of a column one cell across reduces, near L_c, to
    /// the paper's poles: ⟨ε⟩ → 2/(N δL) and the variance → 2/(N δL)²; a
    /// cube of the same side has three times the critical modes (and more
    /// of the others below the cut).
    #[test]
    fn box_theory_of_a_column_has_the_papers_poles() {
        let (a, n) = (0.9, 20_000.0);
        let lc = critical_length(a);
        let l = 0.999 * lc;
        let dl = (lc - l) / lc;
        let column = BoxTheory::new(a, [l, 1.0, 1.0], [64, 1, 1], n);
        let (eps, var) = (column.epsilon_critical.unwrap(), column.sigma2_critical.unwrap());
        assert!((eps * n * dl / 2.0 - 1.0).abs() < 0.01, "eps N dL = {}", eps * n * dl);
        assert!((var * (n * dl).powi(2) / 2.0 - 1.0).abs() < 0.01, "var (N dL)^2 = {}", var * (n * dl).powi(2));
        assert!(column.epsilon.unwrap() > eps && column.epsilon.unwrap() < 1.01 * eps, "the pole dominates");
        let cube = BoxTheory::new(a, [l; 3], [16; 3], n);
        assert!((cube.epsilon_critical.unwrap() / eps - 3.0).abs() < 1e-12);
        let ratio = cube.epsilon.unwrap() / column.epsilon.unwrap();
        assert!((3.0..3.2).contains(&ratio), "cube/column = {ratio}");
        assert!(cube.epsilon_lattice.unwrap() >= cube.epsilon.unwrap());
        assert!((MEAN_FREE_PATH - 1.0 / (2f64.sqrt() * PI)).abs() < 1e-15);
        let beyond = BoxTheory::new(a, [1.01 * lc, 1.0, 1.0], [64, 1, 1], n);
        assert_eq!((beyond.unstable_shear_modes, beyond.epsilon), (2, None));
        assert!(beyond.axes[0].shear_power_rate > 0.0 && column.axes[0].shear_power_rate < 0.0);
    }

    /// A planar column of disks near their L_c: one polarisation, and
    /// ⟨ε⟩ = (6/(dN)) Σ_c: ⟨ε⟩ N δL → 3/2 and var (N δL)² → 9/4, the
    /// d = 2 A_ε and A_σ of §11; a square has twice the column's pole.
    #[test]
    fn box_theory_of_a_disk_column_has_the_two_dimensional_poles() {
        let (hcs, n) = (Hcs::new(0.9, Dimension::Two), 20_000.0);
        let lc = hcs.critical_length();
        let l = 0.999 * lc;
        let dl = (lc - l) / lc;
        let column = BoxTheory::new_in(hcs, [l, 1.0, 1.0], [64, 1, 1], n);
        let (eps, var) = (column.epsilon_critical.unwrap(), column.sigma2_critical.unwrap());
        assert!((eps * n * dl / 1.5 - 1.0).abs() < 0.01, "eps N dL = {}", eps * n * dl);
        assert!((var * (n * dl).powi(2) / 2.25 - 1.0).abs() < 0.01, "var (N dL)^2 = {}", var * (n * dl).powi(2));
        let square = BoxTheory::new_in(hcs, [l, l, 1.0], [64, 64, 1], n);
        assert!((square.epsilon_critical.unwrap() / eps - 2.0).abs() < 1e-12);
        assert_eq!(square.axes.len(), 2);
        let t = BoxTheory::table(&[0.9], &[l, l], &[64, 64], Some(20_000), Dimension::Two).unwrap();
        assert_eq!(t[0].epsilon_critical, square.epsilon_critical);
        assert!(BoxTheory::table(&[0.9], &[l, l, 1.0], &[], None, Dimension::Two).is_err());
        assert!(BoxTheory::table(&[0.9], &[l, l], &[], None, Dimension::Three).is_err());
    }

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
        // Disks: 185 − 153α + 30α²(1 − α) below, the d = 2 prefactor √(2π)/2,
        // and the same balance.
        for alpha in [0.3, 0.5, 0.9] {
            let h = Hcs::new(alpha, Dimension::Two);
            let want = 16.0 * (1.0 - alpha) * (1.0 - 2.0 * alpha * alpha)
                / (185.0 - 153.0 * alpha + 30.0 * alpha * alpha * (1.0 - alpha));
            assert!((h.a2_white_noise() - want).abs() < 1e-15 && h.a2_white_noise().abs() < h.a2().abs());
            let zeta = (SQRT_2PI / 2.0) * (1.0 - alpha * alpha) * (1.0 + 3.0 * want / 16.0);
            assert!((h.zeta_star_white_noise() - zeta).abs() < 1e-15);
            let t = h.white_noise_temperature(xi2, n);
            assert!((xi2 * (1.0 - 1.0 / n) - zeta * (2.0 * t).sqrt() * t).abs() < 1e-14);
            assert!((h.white_noise_temperature(h.white_noise_strength(0.5, n), n) - 0.5).abs() < 1e-14);
        }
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
    #[error("--dimension 2 with {0}: hard disks have no rough theory yet; leave out --beta, or use --dimension 3")]
    DisksEffect(&'static str),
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
    /// Spheres or disks.
    pub dimension: Dimension,
    /// The α of the table (the paper's five when none is given).
    pub alphas: Vec<f64>,
    pub inertia: f64,
    pub rough: Vec<RoughRow>,
    pub white_noise: Vec<WhiteNoiseRow>,
}

impl EffectsTable {
    /// What `granwgpu theory --json` prints (and the Python package reads):
    /// the smooth rows of every α, alone, or with `effects` an object
    /// {"smooth", "rough", "white_noise"}, pretty-printed.
    pub fn json(&self, effects: bool) -> serde_json::Result<String> {
        let smooth: Vec<TheoryRow> = self.alphas.iter().map(|a| TheoryRow::new(*a, self.dimension)).collect();
        if effects {
            let all = serde_json::json!({"smooth": smooth, "rough": self.rough, "white_noise": self.white_noise});
            serde_json::to_string_pretty(&all)
        } else {
            serde_json::to_string_pretty(&smooth)
        }
    }

    /// Checks every parameter before anything is computed.
    pub fn new(
        dimension: Dimension,
        alphas: Vec<f64>,
        betas: &[f64],
        inertia: f64,
        strength: Option<f64>,
        particles: u64,
    ) -> Result<EffectsTable, TheoryError> {
        if dimension == Dimension::Two && !betas.is_empty() {
            return Err(TheoryError::DisksEffect("--beta"));
        }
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
                        temperature: Hcs::new(alpha, dimension).white_noise_temperature(x, particles as f64),
                    })
                    .collect()
            })
            .unwrap_or_default();
        Ok(EffectsTable { dimension, alphas, inertia, rough, white_noise })
    }
}
