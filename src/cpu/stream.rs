//! Stage `stream`: free flight over a time τ (docs/method.md §2, §3).
//!
//! In the steady representation the velocities grow between collisions,
//! dw/ds = γ w, and the flight is integrated exactly:
//!
//!   w ← w e^{γτ},   x ← x + w (e^{γτ} − 1)/γ,
//!
//! followed by the periodic wrap x ∈ [0, L_x). In the cooling representation
//! γ = 0 and x ← x + w τ. Only x is kept: the layers are normal to x.

use super::{Particles, Real};
use crate::plan::StreamMode;

/// Advances all particles of one trajectory by τ and returns the factor by
/// which the kinetic energy was multiplied (e^{2γτ}).
pub fn stream<R: Real>(p: &mut Particles<R>, mode: StreamMode, tau: f64, gamma: f64, length: f64) -> f64 {
    let growth64 = (gamma * tau).exp();
    // (e^{γτ} − 1)/γ, → τ as γ → 0 (expm1 keeps it accurate for small γτ).
    let drift = R::of(if gamma > 0.0 { (gamma * tau).exp_m1() / gamma } else { tau });
    let (growth, length) = (R::of(growth64), R::of(length));
    match mode {
        StreamMode::GrowOnly => {
            for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
                v.iter_mut().for_each(|w| *w *= growth);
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
                *w *= growth;
            }
            for v in [&mut p.vy, &mut p.vz] {
                v.iter_mut().for_each(|w| *w *= growth);
            }
        }
    }
    match mode {
        StreamMode::MoveOnly => 1.0,
        _ => growth.f64() * growth.f64(),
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
}
