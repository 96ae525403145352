//! Stage `recentre`: remove the centre-of-mass velocity of one trajectory
//! (docs/method.md §3).
//!
//! Collisions conserve the total momentum P exactly, but in the steady
//! representation the flight multiplies it by e^{γΔs} each step, so round-off
//! momentum grows exponentially. The exact HCS has P = 0: subtract W = P/N from
//! every velocity. The kinetic energy drops by |P|²/(2N).

use super::{Particles, Real};

/// Removes the centre-of-mass velocity; returns the kinetic energy removed
/// ([`Particles::recentre`]: the one formula, which the initial state
/// applies too).
pub fn recentre<R: Real>(p: &mut Particles<R>) -> f64 {
    p.recentre()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_momentum_and_reports_energy() {
        let mut p: Particles = Particles {
            x: vec![0.0; 3],
            vx: vec![1.0, 2.0, 3.0],
            vy: vec![0.0; 3],
            vz: vec![-1.0, 0.0, 0.0],
            ..Default::default()
        };
        let e0: f64 = 0.5 * (1.0 + 4.0 + 9.0 + 1.0);
        let removed = recentre(&mut p);
        let e1: f64 = 0.5 * (p.vx.iter().map(|x| x * x).sum::<f64>() + p.vz.iter().map(|x| x * x).sum::<f64>());
        assert!(p.vx.iter().sum::<f64>().abs() < 1e-15);
        assert!(p.vz.iter().sum::<f64>().abs() < 1e-15);
        assert!((e0 - e1 - removed).abs() < 1e-14);
    }
}
