//! Stage `recentre`: remove the centre-of-mass velocity of one trajectory
//! (docs/method.md §3).
//!
//! Collisions conserve the total momentum P exactly, but in the steady
//! representation the flight multiplies it by e^{γΔs} each step, so round-off
//! momentum grows exponentially. The exact HCS has P = 0: subtract W = P/N from
//! every velocity. The kinetic energy drops by |P|²/(2N).

use super::{Particles, Real};
use crate::dimension::Dimension;

/// Removes the centre-of-mass velocity; returns the kinetic energy removed.
pub fn recentre<R: Real>(p: &mut Particles<R>) -> f64 {
    match p.velocity_dimension() {
        Dimension::Three => recentre_in::<R, 3>(p),
        Dimension::Two => recentre_in::<R, 2>(p),
    }
}

/// [`recentre`] for D velocity components (compiled per D: spheres run the
/// loop they always did).
fn recentre_in<R: Real, const D: usize>(p: &mut Particles<R>) -> f64 {
    let n = p.vx.len();
    let nz = if D == 3 { n } else { 0 };
    let (vx, vy, vz) = (&mut p.vx[..n], &mut p.vy[..n], &mut p.vz[..nz]);
    // The three sums in one pass: three independent chains of additions,
    // each in particle order (the bits of three separate sums, a third of
    // their latency-bound time).
    let mut sum = [-0.0f64; 3];
    for i in 0..n {
        sum[0] += vx[i].f64();
        sum[1] += vy[i].f64();
        if D == 3 {
            sum[2] += vz[i].f64();
        }
    }
    let mut removed = 0.0;
    // Disks: vz is empty, its sum −0 and nothing is subtracted.
    for (v, s) in [vx, vy, vz].into_iter().zip(sum) {
        let w = s / n as f64;
        let wr = R::of(w);
        v.iter_mut().for_each(|x| *x -= wr);
        removed += 0.5 * n as f64 * w * w;
    }
    removed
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
