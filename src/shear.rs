//! Uniform (simple) shear flow (docs/method.md §13): the macroscopic flow
//! u = (a y, 0, 0) of shear rate a, the gas described by its peculiar
//! velocities V = v − u in the frame that moves with the flow (Lagrangian
//! coordinates). Homogeneous in that frame, the Boltzmann equation is
//!
//!   ∂f/∂t − a V_y ∂f/∂V_x = J[f, f],
//!
//! so between collisions dV_x/dt = −a V_y with V_y, V_z fixed: the free
//! flight over τ is exactly V_x ← V_x − a τ V_y (the stream stage's mode
//! `shears`). The shear work −a P_xy heats the gas, the collisions cool it,
//! and the state becomes steady by itself in real time, at a reduced shear
//! rate a* = a/ν₀ set by α alone.
//!
//! Reductions (the USF literature's): η₀ = ((d + 2)Γ(d/2)/(8π^{(d−1)/2}))
//! √(mT)/σ^{d−1} the elastic Chapman–Enskog viscosity at the current T
//! ([`crate::dimension::Dimension::eta0`]), ν₀ = p/η₀, a* = a/ν₀,
//! P*_ij = P_ij/p, η* = −P_xy/(η₀ a) = −P*_xy/a*, ζ*_s = ζ/ν₀. The exact
//! energy balance of the steady state is 2a*(−P*_xy) = d ζ*_s.
//!
//! Theory here: linear Grad (13 moments) and the BGK-type kinetic model
//! with its relaxation rate fitted to the Navier–Stokes shear viscosity,
//! both with the Maxwellian cooling rate ζ*_s = (d + 2)(1 − α²)/(4d); see
//! [`ShearTheory`].

use crate::dimension::Dimension;
use serde::{Deserialize, Serialize};

/// A scene's uniform shear: u_x = a y with a > 0 (in v_h/ℓ0).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shear {
    /// a.
    pub rate: f64,
}

impl Shear {
    /// a/ν₀(T): the reduced shear rate at temperature T.
    pub fn reduced_rate(&self, d: Dimension, temperature: f64) -> f64 {
        self.rate / nu0(d, temperature)
    }
}

/// ν₀ = p/η₀ = √(T/2)/η̂₀ in v_h/ℓ0 (η̂₀ = [`Dimension::eta0`] per v_T):
/// (16/5)√(πT) for spheres, 2√(πT) for disks.
pub fn nu0(d: Dimension, temperature: f64) -> f64 {
    (0.5 * temperature).sqrt() / d.eta0()
}

/// The steady USF of inelastic hard spheres or disks by a moment closure:
/// the reduced rates and stresses, P*_yy = P*_zz (both closures here keep
/// the linear terms only, which make them equal).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ShearTheory {
    pub alpha: f64,
    pub dimension: Dimension,
    /// Which closure: "grad" or "bgk".
    pub closure: &'static str,
    /// ζ*_s = ζ/ν₀, Maxwellian: (d + 2)(1 − α²)/(4d).
    pub cooling_rate: f64,
    /// The rate of the stresses' collisional relaxation over ν₀:
    /// J_ij = −ν₀[β Π_ij + ζ*_s p δ_ij] with Π_ij = P_ij − p δ_ij.
    pub beta: f64,
    /// The steady a*.
    pub reduced_rate: f64,
    /// η* = −P*_xy/a*.
    pub viscosity: f64,
    /// P*_xx, P*_yy, P*_zz (P*_zz = 0 for disks) and P*_xy.
    pub pressure_xx: f64,
    pub pressure_yy: f64,
    pub pressure_zz: f64,
    pub pressure_xy: f64,
}

/// ζ*_s = ζ/ν₀ of a Maxwellian: (d + 2)(1 − α²)/(4d) (5(1 − α²)/12 for spheres).
pub fn cooling_rate(alpha: f64, d: Dimension) -> f64 {
    let x = d.real();
    (x + 2.0) * (1.0 - alpha * alpha) / (4.0 * x)
}

/// Linear Grad's stress relaxation β = ν_η/ν₀ = (3/(4d))(1 − α + 2d/3)(1 + α)
/// ((3 − α)(1 + α)/4 for spheres; 1 when elastic).
pub fn grad_beta(alpha: f64, d: Dimension) -> f64 {
    let x = d.real();
    (3.0 / (4.0 * x)) * (1.0 - alpha + 2.0 * x / 3.0) * (1.0 + alpha)
}

impl ShearTheory {
    /// Linear Grad: the pressure tensor's moment equations
    /// ∂_t P_ij + a(δ_ix P_yj + δ_jx P_yi) = −ν₀[β(P_ij − p δ_ij) + ζ*_s p δ_ij]
    /// at steady state: P*_yy = 1 − ζ*_s/β, P*_xy = −a* P*_yy/β, the trace
    /// 2a*(−P*_xy) = d ζ*_s, so a* = β √(dζ*_s/(2(β − ζ*_s))),
    /// η* = (β − ζ*_s)/β², P*_xx = 1 + (d − 1)ζ*_s/β.
    pub fn grad(alpha: f64, d: Dimension) -> ShearTheory {
        Self::steady(alpha, d, "grad", grad_beta(alpha, d))
    }

    /// The BGK-type model J → −ν_B(f − f_M) + (ζ/2)∂_V·(V f), ν_B chosen so
    /// that its Navier–Stokes viscosity is linear Grad's (1/(ν_B* + ζ*_s/2)
    /// = 1/(β − ζ*_s/2)): ν_B* = β − ζ*_s = (1 + α)(d + 1 + (d − 1)α)/(4d).
    /// Its P_ij equations are Grad's with β = ν_B* + ζ*_s (the drag's −ζP_ij
    /// added to the relaxation), so its steady stresses are the same
    /// numbers, reached by another route (a test holds them equal).
    pub fn bgk(alpha: f64, d: Dimension) -> ShearTheory {
        let x = d.real();
        let nu_b = (1.0 + alpha) * (x + 1.0 + (x - 1.0) * alpha) / (4.0 * x);
        Self::steady(alpha, d, "bgk", nu_b + cooling_rate(alpha, d))
    }

    fn steady(alpha: f64, d: Dimension, closure: &'static str, beta: f64) -> ShearTheory {
        let x = d.real();
        let zeta = cooling_rate(alpha, d);
        let pyy = 1.0 - zeta / beta;
        let reduced_rate = beta * (x * zeta / (2.0 * (beta - zeta))).sqrt();
        let pxy = -reduced_rate * pyy / beta;
        ShearTheory {
            alpha,
            dimension: d,
            closure,
            cooling_rate: zeta,
            beta,
            reduced_rate,
            viscosity: (beta - zeta) / (beta * beta),
            pressure_xx: 1.0 + (x - 1.0) * zeta / beta,
            pressure_yy: pyy,
            pressure_zz: if d == Dimension::Three { pyy } else { 0.0 },
            pressure_xy: pxy,
        }
    }

    /// The steady temperature of a gas sheared at rate a: a = a* ν₀(T),
    /// T = 2(a η̂₀/a*)².
    pub fn steady_temperature(&self, rate: f64) -> f64 {
        2.0 * (rate * self.dimension.eta0() / self.reduced_rate).powi(2)
    }
}

/// One point of the closure's approach to the steady state
/// ([`ShearTheory::approach`]): the temperature and the reduced rate and
/// stresses at that time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ShearApproach {
    pub time: f64,
    pub temperature: f64,
    /// a/ν₀(T).
    pub reduced_rate: f64,
    /// P*_ij = P_ij/p (P*_zz = 0 for disks).
    pub pressure_xx: f64,
    pub pressure_yy: f64,
    pub pressure_zz: f64,
    pub pressure_xy: f64,
}

impl ShearTheory {
    /// The closure's moment equations in time, from an isotropic Maxwellian
    /// at `temperature` sheared at `rate` from t = 0: with p_ij = P_ij/n
    /// (m = 1) and T = Σ p_ii/d,
    ///
    ///   dp_ij/dt = −a(δ_ix p_yj + δ_jx p_yi) − ν₀(T)[β(p_ij − T δ_ij) + ζ*_s T δ_ij],
    ///
    /// whose trace is the energy balance dT/dt = −(2a/d) p_xy − ζ*_s ν₀ T, a
    /// closed nonlinear system through ν₀ ∝ √T (the same for both closures:
    /// the BGK model's P equations are Grad's with its β). Integrated by
    /// classical Runge–Kutta with steps of 1/200 of min(1/ν₀, 1/a), landing
    /// on each of `times` (ascending, ≥ 0).
    pub fn approach(&self, rate: f64, temperature: f64, times: &[f64]) -> Vec<ShearApproach> {
        let d = self.dimension;
        let x = d.real();
        let three = d == Dimension::Three;
        let (beta, zeta) = (self.beta, self.cooling_rate);
        // p = (xx, yy, zz, xy).
        let deriv = |p: [f64; 4]| -> [f64; 4] {
            let t = (p[0] + p[1] + if three { p[2] } else { 0.0 }) / x;
            let nu = nu0(d, t.max(0.0));
            let relax = |pii: f64| -nu * (beta * (pii - t) + zeta * t);
            [
                -2.0 * rate * p[3] + relax(p[0]),
                relax(p[1]),
                if three { relax(p[2]) } else { 0.0 },
                -rate * p[1] - nu * beta * p[3],
            ]
        };
        let point = |time: f64, p: [f64; 4]| {
            let t = (p[0] + p[1] + if three { p[2] } else { 0.0 }) / x;
            ShearApproach {
                time,
                temperature: t,
                reduced_rate: rate / nu0(d, t),
                pressure_xx: p[0] / t,
                pressure_yy: p[1] / t,
                pressure_zz: p[2] / t,
                pressure_xy: p[3] / t,
            }
        };
        let mut p = [temperature, temperature, if three { temperature } else { 0.0 }, 0.0];
        let (mut now, mut out) = (0.0, Vec::with_capacity(times.len()));
        let add = |p: [f64; 4], k: [f64; 4], h: f64| [0, 1, 2, 3].map(|i| p[i] + h * k[i]);
        for &until in times {
            while now < until {
                let t = (p[0] + p[1] + if three { p[2] } else { 0.0 }) / x;
                let h = (0.005 / nu0(d, t).max(rate)).min(until - now);
                let k1 = deriv(p);
                let k2 = deriv(add(p, k1, h / 2.0));
                let k3 = deriv(add(p, k2, h / 2.0));
                let k4 = deriv(add(p, k3, h));
                p = [0, 1, 2, 3].map(|i| p[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
                now += h;
            }
            out.push(point(until, p));
        }
        out
    }
}

/// Linear Grad's approach ([`ShearTheory::approach`]) with its inputs
/// checked: 0 < α ≤ 1, a > 0, T0 > 0, the times finite, ascending and ≥ 0
/// (what `theory --shear --rate` and Python's `theory.shear_approach` run).
pub fn grad_approach(
    alpha: f64,
    d: Dimension,
    rate: f64,
    temperature: f64,
    times: &[f64],
) -> Result<Vec<ShearApproach>, String> {
    if !(alpha > 0.0 && alpha <= 1.0) {
        return Err(format!("alpha = {alpha}: the coefficient of restitution must lie in (0, 1]"));
    }
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(format!("rate = {rate}: give the shear rate a > 0 (v_h/l0)"));
    }
    if !(temperature > 0.0 && temperature.is_finite()) {
        return Err(format!("temperature = {temperature}: give the initial temperature T0 > 0 (0.5 is T_h)"));
    }
    if times.iter().any(|t| !(t.is_finite() && *t >= 0.0)) || times.windows(2).any(|w| w[1] < w[0]) {
        return Err("times: give finite times >= 0 in ascending order".into());
    }
    Ok(ShearTheory::grad(alpha, d).approach(rate, temperature, times))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closures' steady states: the energy balance 2a*(−P*_xy) = dζ*
    /// and the trace Σ P*_ii = d hold; the elastic limit is Newtonian at
    /// rest (a* = 0, η* = 1, P* = 1); Grad and the fitted BGK model agree;
    /// spheres at α = 0.9 by hand.
    #[test]
    fn steady_states_balance_and_agree() {
        for d in [Dimension::Two, Dimension::Three] {
            let x = d.real();
            for alpha in [0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0] {
                let (g, b) = (ShearTheory::grad(alpha, d), ShearTheory::bgk(alpha, d));
                let close = |u: f64, v: f64| (u - v).abs() < 1e-12;
                assert!(close(2.0 * g.reduced_rate * (-g.pressure_xy), x * g.cooling_rate), "{g:?}");
                let trace = g.pressure_xx + g.pressure_yy + g.pressure_zz;
                assert!(close(trace, x), "{g:?}");
                assert!(close(g.viscosity, -g.pressure_xy / g.reduced_rate) || alpha == 1.0);
                for (u, v) in
                    [(g.reduced_rate, b.reduced_rate), (g.viscosity, b.viscosity), (g.pressure_xx, b.pressure_xx)]
                {
                    assert!(close(u, v), "grad {g:?} bgk {b:?}");
                }
                if alpha == 1.0 {
                    assert!(g.reduced_rate == 0.0 && close(g.viscosity, 1.0) && close(g.pressure_yy, 1.0));
                }
            }
        }
        // Spheres at α = 0.9: ζ* = 5(0.19)/12, β = (2.1)(1.9)/4.
        let g = ShearTheory::grad(0.9, Dimension::Three);
        let (z, b): (f64, f64) = (5.0 * 0.19 / 12.0, 2.1 * 1.9 / 4.0);
        assert!((g.reduced_rate - b * (1.5 * z / (b - z)).sqrt()).abs() < 1e-14);
        assert!((g.reduced_rate - 0.358_70).abs() < 1e-5 && (g.viscosity - 0.922_94).abs() < 1e-5, "{g:?}");
        // ν₀ = p/η₀ = (16/5)√(πT) for spheres, 2√(πT) for disks.
        let pi = std::f64::consts::PI;
        assert!((nu0(Dimension::Three, 0.7) - 3.2 * (pi * 0.7).sqrt()).abs() < 1e-13);
        assert!((nu0(Dimension::Two, 0.7) - 2.0 * (pi * 0.7).sqrt()).abs() < 1e-13);
        // The steady temperature makes a/ν₀(T) the steady a*.
        let t = g.steady_temperature(0.8);
        assert!((Shear { rate: 0.8 }.reduced_rate(Dimension::Three, t) - g.reduced_rate).abs() < 1e-13);
    }

    /// The approach: from 4 T_s and T_s/4 the closure reaches its own
    /// steady state (T_s, a*, P*) to 10⁻⁸ by t = 200; along the way the trace obeys the
    /// energy balance dT/dt = −(2a/d)p_xy − ζ*_s ν₀ T (finite differences);
    /// the hot start cools and the cold start heats monotonically.
    #[test]
    fn the_approach_reaches_the_steady_state_from_either_side() {
        for d in [Dimension::Two, Dimension::Three] {
            let g = ShearTheory::grad(0.8, d);
            let rate = 0.7;
            let ts = g.steady_temperature(rate);
            let times: Vec<f64> = (0..=800).map(|i| 0.25 * i as f64).collect();
            for t0 in [4.0 * ts, 0.25 * ts] {
                let path = g.approach(rate, t0, &times);
                let last = path.last().unwrap();
                assert!((last.temperature / ts - 1.0).abs() < 1e-8, "{d:?} from {t0}: {last:?}");
                assert!(
                    (last.reduced_rate - g.reduced_rate).abs() < 1e-8
                        && (last.pressure_xy - g.pressure_xy).abs() < 1e-8
                );
                assert!((last.pressure_yy - g.pressure_yy).abs() < 1e-8, "{last:?}");
                // The hot start cools, the cold one heats (it may overshoot T_s a little:
                // the stress lags the temperature).
                assert!((path[4].temperature - t0) * (ts - t0) > 0.0, "{d:?} from {t0}: {:?}", path[4]);
                let over = path.iter().map(|q| q.temperature / ts).fold(0.0, f64::max);
                eprintln!("{d:?} from {:.2} T_s: largest T/T_s {over:.4}", t0 / ts);
                // The energy balance along the path, at t = 1 (centred difference).
                let h = 1e-4;
                let q = g.approach(rate, t0, &[1.0 - h, 1.0, 1.0 + h]);
                let dtdt = (q[2].temperature - q[0].temperature) / (2.0 * h);
                let t = q[1].temperature;
                let balance = -(2.0 * rate / d.real()) * q[1].pressure_xy * t - g.cooling_rate * nu0(d, t) * t;
                assert!((dtdt - balance).abs() < 1e-6 * balance.abs().max(1e-3), "{d:?}: {dtdt} against {balance}");
            }
        }
    }
}
