//! Stage `stream`: free flight over a time τ (docs/method.md §2, §3).
//!
//! In the steady representation the velocities grow between collisions,
//! dw/ds = γ w, and the flight is integrated exactly:
//!
//!   w ← w e^{γτ},   x ← x + w (e^{γτ} − 1)/γ,
//!
//! followed by the periodic wrap x ∈ [0, L_x). In f32 the growth is applied
//! as w + w(e^{γτ} − 1) ([`Real::grow`]), as in the kernel. In the cooling representation
//! γ = 0 and x ← x + w τ. Only x is kept: the layers are normal to x.

use super::{Particles, Real};
use crate::plan::StreamMode;

/// Advances all particles of one trajectory by τ and returns the factor by
/// which the kinetic energy was multiplied (e^{2γτ}).
pub fn stream<R: Real>(p: &mut Particles<R>, mode: StreamMode, tau: f64, gamma: f64, length: f64) -> f64 {
    let growth64 = (gamma * tau).exp();
    let delta = R::of((gamma * tau).exp_m1());
    // (e^{γτ} − 1)/γ, → τ as γ → 0 (expm1 keeps it accurate for small γτ).
    let drift = R::of(if gamma > 0.0 { (gamma * tau).exp_m1() / gamma } else { tau });
    let (growth, length) = (R::of(growth64), R::of(length));
    match mode {
        StreamMode::GrowOnly => {
            for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
                v.iter_mut().for_each(|w| *w = w.grow(growth, delta));
            }
        }
        StreamMode::MoveOnly => {
            for (x, &w) in p.x.iter_mut().zip(&p.vx) {
                *x = move_x(*x, w, drift, length);
            }
        }
        StreamMode::MoveAndGrow => {
            // One pass over (x, w_x): the move uses w_x before it grows.
            for (x, w) in p.x.iter_mut().zip(&mut p.vx) {
                *x = move_x(*x, *w, drift, length);
                *w = w.grow(growth, delta);
            }
            for v in [&mut p.vy, &mut p.vz] {
                v.iter_mut().for_each(|w| *w = w.grow(growth, delta));
            }
        }
    }
    match mode {
        StreamMode::MoveOnly => 1.0,
        _ => R::energy_growth(growth, delta),
    }
}

/// x + w·drift wrapped into [0, L).
#[inline(always)]
fn move_x<R: Real>(x: R, w: R, drift: R, length: R) -> R {
    let mut y = x + w * drift;
    // Periodic wrap, exact for any displacement, one compare in the usual
    // case |w drift| < L (the same formula as shaders/stream.wgsl).
    if y < R::ZERO || y >= length {
        y = y - (y / length).floor() * length;
        if y >= length || y < R::ZERO {
            y = R::ZERO;
        }
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_flight_matches_integration() {
        let mut p = Particles { x: vec![0.5, 4.9], vx: vec![1.0, 2.0], vy: vec![0.0, -1.0], vz: vec![0.3, 0.0] };
        let (g, tau, l) = (0.3, 0.1, 5.0);
        let f = stream(&mut p, StreamMode::MoveAndGrow, tau, g, l);
        assert!((f - (2.0 * g * tau).exp()).abs() < 1e-15);
        // ∫0^τ w0 e^{γs} ds = w0 (e^{γτ} − 1)/γ
        let d = ((g * tau).exp() - 1.0) / g;
        assert!((p.x[0] - (0.5 + d)).abs() < 1e-14);
        assert!((p.x[1] - (4.9 + 2.0 * d - 5.0)).abs() < 1e-14, "wrapped: {}", p.x[1]);
        assert!((p.vy[1] + (g * tau).exp()).abs() < 1e-15);
    }

    #[test]
    fn wrap_handles_many_periods() {
        let mut p: Particles = Particles { x: vec![0.1], vx: vec![-23.0], vy: vec![0.0], vz: vec![0.0] };
        stream(&mut p, StreamMode::MoveOnly, 1.0, 0.0, 1.0);
        assert!((p.x[0] - 0.1).abs() < 1e-12 && (0.0..1.0).contains(&p.x[0]));
    }

    /// In f32 the growth has no systematic error: 1000 steps at the α = 0.9
    /// steady γ multiply the energy by e^{2000γΔs} within 5 × 10⁻⁶, and the
    /// returned factors agree. (Growing by 1 + δ rounded to f32 was off by
    /// −8 × 10⁻⁵ here: γ too small by 2.5 × 10⁻⁵.)
    #[test]
    fn f32_growth_is_unbiased_over_many_steps() {
        let n = 3000;
        let v = |k: usize| (0..n).map(|i| ((i * 7 + k) % 101) as f32 * 0.01 - 0.5).collect::<Vec<f32>>();
        let mut p: Particles<f32> = Particles { x: vec![0.0; n], vx: v(0), vy: v(1), vz: v(2) };
        let e0 = p.kinetic_energy();
        let (g, tau) = (0.158_319_716_147_514_28, 0.01);
        let mut factor = 1.0;
        for _ in 0..1000 {
            factor *= stream(&mut p, StreamMode::GrowOnly, tau, g, 1.0);
        }
        let want = (2.0 * g * tau * 1000.0).exp();
        let got = p.kinetic_energy() / e0;
        assert!((got / want - 1.0).abs() < 5e-6, "energy grew by {got}, exact {want}");
        assert!((factor / want - 1.0).abs() < 5e-6, "tallied {factor}, exact {want}");
    }
}
