//! The dimension d of the particles: hard spheres (d = 3) or hard disks
//! (d = 2), and every constant of the method and the theory that depends on
//! it, in this one place (docs/method.md §11).
//!
//! Units (docs/method.md §1): lengths in ℓ0 = 1/(n σ^{d−1}), velocities in
//! v_h = (2T_h/m)^{1/2}, m = 1. With these,
//! - temperature T = m⟨V²⟩/d, kinetic energy E = (d/2) N T;
//! - the Maxwellian's fourth moment ⟨c⁴⟩ = d(d + 2)/4 (c = V/v_T), so
//!   a2 = (d/(d + 2)) ⟨c⁴⟩/⟨c²⟩² − 1;
//! - the collision cross-section per unit |g|: the hemisphere integral
//!   β₁ = ∫ dσ̂ Θ(ĝ·σ̂)(ĝ·σ̂) σ^{d−1} = π^{(d−1)/2}/Γ((d+1)/2) σ^{d−1}, π σ² for
//!   spheres and 2σ for disks (two disks touch when the impact parameter
//!   lies in (−σ, σ));
//! - the elastic collision frequency per particle of a Maxwellian,
//!   ν = n σ^{d−1} β₁ ⟨|g|⟩ = √2 π^{(d−1)/2}/Γ(d/2) n σ^{d−1} v_T: 2√(2π)
//!   (spheres) and √(2π) (disks) in units of v_T/ℓ0;
//! - the elastic Chapman–Enskog viscosity η0 = ((d + 2)Γ(d/2)/(8π^{(d−1)/2}))
//!   √(mT)/σ^{d−1}: 5/(16√(2π)) and 1/(2√(2π)) in units of m n ℓ0 v_T.

use serde::{Deserialize, Serialize};

/// √(2π).
pub const SQRT_2PI: f64 = 2.506_628_274_631_000_7;

/// The mean free path of spheres, 1/(√2 π) ℓ0 ([`Dimension::mean_free_path`]).
pub const SPHERES_MEAN_FREE_PATH: f64 = 0.225_079_079_039_276_7;

/// Hard disks or hard spheres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "u32", into = "u32")]
pub enum Dimension {
    /// Hard disks.
    Two,
    /// Hard spheres (the default).
    #[default]
    Three,
}

impl TryFrom<u32> for Dimension {
    type Error = String;
    fn try_from(d: u32) -> Result<Self, String> {
        match d {
            2 => Ok(Dimension::Two),
            3 => Ok(Dimension::Three),
            _ => Err(format!("dimension {d}: give 2 (hard disks) or 3 (hard spheres)")),
        }
    }
}

impl From<Dimension> for u32 {
    fn from(d: Dimension) -> u32 {
        d.count() as u32
    }
}

impl std::fmt::Display for Dimension {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.count())
    }
}

impl Dimension {
    /// d, as a count of velocity components.
    pub const fn count(self) -> usize {
        match self {
            Dimension::Two => 2,
            Dimension::Three => 3,
        }
    }

    /// Spheres (serde's test for leaving the default out).
    pub fn is_three(&self) -> bool {
        *self == Dimension::Three
    }

    /// d as a real number.
    pub fn real(self) -> f64 {
        self.count() as f64
    }

    /// What the particles are called.
    pub fn particles_name(self) -> &'static str {
        match self {
            Dimension::Two => "hard disks",
            Dimension::Three => "hard spheres",
        }
    }

    /// T = (2/d)(E − |P|²/2N)/N: the temperature of N particles of kinetic
    /// energy E and total momentum P (squared: `p2`), relative to their
    /// centre of mass.
    #[inline]
    pub fn temperature(self, energy: f64, p2: f64, n: f64) -> f64 {
        self.temperature_of_mass(energy, p2, n, n)
    }

    /// T = (2/d)(E − |P|²/2M)/N for N particles of total mass M (a
    /// mixture: E = Σ m v²/2, P = Σ m v; M = N for unit masses).
    #[inline]
    pub fn temperature_of_mass(self, energy: f64, p2: f64, mass: f64, n: f64) -> f64 {
        (2.0 / self.real()) * (energy - p2 / (2.0 * mass)) / n
    }

    /// E/(N T) = d/2 for a gas at rest.
    pub fn energy_per_temperature(self) -> f64 {
        0.5 * self.real()
    }

    /// d/(d + 2): a2 = this × ⟨c⁴⟩/⟨c²⟩² − 1 (3/5 for spheres, 1/2 for disks).
    pub fn kurtosis_normalisation(self) -> f64 {
        self.real() / (self.real() + 2.0)
    }

    /// The thermal speed v_T = √(2T) of N particles of kinetic energy E
    /// (at rest as a whole): √(4E/(dN)).
    #[inline]
    pub fn thermal_speed(self, energy: f64, n: f64) -> f64 {
        (4.0 * energy / (self.real() * n)).sqrt()
    }

    /// The mean free path λ = 1/(√2 β₁ n σ^{d−1}) in ℓ0: 1/(√2 π) ≈ 0.2251 for
    /// spheres, 1/(2√2) ≈ 0.3536 for disks.
    pub fn mean_free_path(self) -> f64 {
        match self {
            Dimension::Two => 1.0 / (2.0 * std::f64::consts::SQRT_2),
            Dimension::Three => SPHERES_MEAN_FREE_PATH,
        }
    }

    /// β₁ = π (spheres) or 2 (disks): the collision cross-section per unit
    /// σ^{d−1}, so that a pair in a cell of volume V collides at the rate
    /// β₁ σ^{d−1} |g|/V; the NTC candidate factor is β₁ Δs/(2 N̄_c).
    pub fn cross_section(self) -> f64 {
        match self {
            Dimension::Two => 2.0,
            Dimension::Three => std::f64::consts::PI,
        }
    }

    /// The elastic collision frequency per particle in units of v_T/ℓ0:
    /// √2 π^{(d−1)/2}/Γ(d/2) (2√(2π) for spheres, √(2π) for disks).
    pub fn collision_frequency(self) -> f64 {
        match self {
            Dimension::Two => SQRT_2PI,
            Dimension::Three => 2.0 * SQRT_2PI,
        }
    }

    /// ζ*/((1 − α²)(1 + 3a2/16)) = √2 π^{(d−1)/2}/(d Γ(d/2)): the cooling
    /// rate's prefactor, the collision frequency × 1/d (2√(2π)/3 for
    /// spheres, √(2π)/2 for disks).
    pub fn cooling_prefactor(self) -> f64 {
        match self {
            Dimension::Two => SQRT_2PI / 2.0,
            Dimension::Three => 2.0 * SQRT_2PI / 3.0,
        }
    }

    /// η0/(m n ℓ0 v_h): the elastic Chapman–Enskog viscosity in the run's
    /// units (5/(16√(2π)) for spheres, 1/(2√(2π)) for disks).
    pub fn eta0(self) -> f64 {
        match self {
            Dimension::Two => 1.0 / (2.0 * SQRT_2PI),
            Dimension::Three => 5.0 / (16.0 * SQRT_2PI),
        }
    }

    /// κ0/(n ℓ0 v_h): the elastic thermal conductivity in the run's units,
    /// κ0 = (d(d + 2)/(2(d − 1))) η0/m (k_B = 1): (15/4) η0 for spheres, 4 η0 for disks.
    pub fn kappa0(self) -> f64 {
        match self {
            Dimension::Two => 4.0 / (2.0 * SQRT_2PI),
            Dimension::Three => 3.75 * 5.0 / (16.0 * SQRT_2PI),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Γ(x) for the half-integers and integers the formulas need.
    fn gamma(x: f64) -> f64 {
        libm::tgamma(x)
    }

    /// Each constant against its closed form in d.
    #[test]
    fn constants_follow_their_formulas() {
        let pi = std::f64::consts::PI;
        for d in [Dimension::Two, Dimension::Three] {
            let x = d.real();
            let close = |a: f64, b: f64| (a - b).abs() < 1e-14 * b.abs();
            assert!(close(d.cross_section(), pi.powf((x - 1.0) / 2.0) / gamma((x + 1.0) / 2.0)));
            assert!(close(d.collision_frequency(), 2f64.sqrt() * pi.powf((x - 1.0) / 2.0) / gamma(x / 2.0)));
            assert!(close(d.cooling_prefactor(), d.collision_frequency() / x));
            assert!(close(d.eta0(), (x + 2.0) * gamma(x / 2.0) / (8.0 * pi.powf((x - 1.0) / 2.0)) / 2f64.sqrt()));
            assert!(close(d.kurtosis_normalisation(), x / (x + 2.0)));
            assert!(close(d.kappa0(), x * (x + 2.0) / (2.0 * (x - 1.0)) * d.eta0()));
            assert!(close(d.mean_free_path(), 1.0 / (2f64.sqrt() * d.cross_section())));
        }
        // The d = 3 constants are the literals the engines always used.
        let s = Dimension::Three;
        assert_eq!((s.kurtosis_normalisation(), s.energy_per_temperature(), 2.0 / s.real()), (0.6, 1.5, 2.0 / 3.0));
    }

    #[test]
    fn only_two_and_three_are_dimensions() {
        assert_eq!(Dimension::try_from(2), Ok(Dimension::Two));
        assert!(Dimension::try_from(4).unwrap_err().contains("give 2 (hard disks) or 3"));
        assert_eq!(u32::from(Dimension::default()), 3);
    }
}
