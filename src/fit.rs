//! The paper's fits (docs/method.md §5, §6), with errors propagated from the points.
//!
//! - Energy: 1/⟨ε⟩ = b + m Λ_x, weighted by the errors of 1/⟨ε⟩, gives
//!   L_c = −b/m, A_ε = 1/b and L_c N_x A_ε = −N_x/m.
//! - Fluctuations: ψ = [N_x L_c σ_E²/(Nσ_E²)_h − 1]^{−1/2} = p + q L_x gives
//!   L_c = −p/q and (A_σ N_x L_c)² = −(Nσ_E²)_h N_x/(p q). L_c enters ψ, so
//!   the fit is iterated from a starting L_c until L_c stops changing (as the
//!   paper does).
//!
//! Only points in the linear (critical) region belong in a fit: starting from
//! all of them, the point farthest from L_c is dropped while the fit's
//! χ²/dof exceeds [`MAX_CHI2_PER_DOF`] and more than three points remain.

use crate::stats::Estimate;
use serde::Serialize;

/// Largest acceptable reduced χ² of a linear region.
pub const MAX_CHI2_PER_DOF: f64 = 2.0;

/// A weighted straight line y = a + b x.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Line {
    pub a: f64,
    pub b: f64,
    pub var_a: f64,
    pub var_b: f64,
    pub cov_ab: f64,
    pub chi2: f64,
    pub dof: usize,
}

impl Line {
    /// Weighted least squares with weights 1/σ².
    pub fn fit(x: &[f64], y: &[f64], sigma: &[f64]) -> Option<Line> {
        if x.len() < 2 {
            return None;
        }
        let (mut s, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for ((x, y), e) in x.iter().zip(y).zip(sigma) {
            let w = 1.0 / (e * e);
            s += w;
            sx += w * x;
            sy += w * y;
            sxx += w * x * x;
            sxy += w * x * y;
        }
        let d = s * sxx - sx * sx;
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let a = (sxx * sy - sx * sxy) / d;
        let b = (s * sxy - sx * sy) / d;
        let chi2 = x.iter().zip(y).zip(sigma).map(|((x, y), e)| ((y - a - b * x) / e).powi(2)).sum();
        Some(Line { a, b, var_a: sxx / d, var_b: s / d, cov_ab: -sx / d, chi2, dof: x.len() - 2 })
    }

    /// The zero crossing x0 = −a/b with its error.
    pub fn root(&self) -> Estimate {
        let x0 = -self.a / self.b;
        // ∂x0/∂a = −1/b, ∂x0/∂b = a/b².
        let (da, db) = (-1.0 / self.b, self.a / (self.b * self.b));
        let var = da * da * self.var_a + db * db * self.var_b + 2.0 * da * db * self.cov_ab;
        Estimate::new(x0, var.max(0.0).sqrt())
    }

    pub fn chi2_per_dof(&self) -> f64 {
        if self.dof == 0 { 0.0 } else { self.chi2 / self.dof as f64 }
    }
}

/// One size of a sweep, as the fits need it.
#[derive(Clone, Debug, Serialize)]
pub struct Point {
    /// Λ_x = L_x/ℓ0.
    pub length: f64,
    /// ⟨ε⟩_st against the homogeneous reference.
    pub epsilon: Estimate,
    /// σ_E².
    pub sigma_e2: Estimate,
}

/// Result of the energy fit.
#[derive(Clone, Debug, Serialize)]
pub struct EnergyFit {
    pub line: Line,
    pub critical_length: Estimate,
    pub a_epsilon: Estimate,
    /// L_c N_x A_ε = −N_x/m (2 in the theory).
    pub lc_nx_a_epsilon: Estimate,
    /// Lengths of the points used.
    pub used: Vec<f64>,
}

/// Result of the fluctuation fit.
#[derive(Clone, Debug, Serialize)]
pub struct FluctuationFit {
    pub line: Line,
    pub critical_length: Estimate,
    /// (A_σ N_x L_c)² = −(Nσ_E²)_h N_x/(p q) (2 in the theory).
    pub a_sigma_nx_lc_squared: Estimate,
    /// ψ per point at the final L_c (None where σ_E² is below the background).
    pub psi: Vec<Option<Estimate>>,
    pub used: Vec<f64>,
    pub iterations: usize,
}

/// Fits y(x) over the points nearest the critical end, dropping the farthest
/// point while the χ² is poor. `pts` are (x, y, σ) sorted by x ascending.
fn linear_region(pts: &[(f64, f64, f64)]) -> Option<(Line, Vec<f64>)> {
    let mut start = 0;
    loop {
        let sub = &pts[start..];
        let x: Vec<f64> = sub.iter().map(|p| p.0).collect();
        let y: Vec<f64> = sub.iter().map(|p| p.1).collect();
        let e: Vec<f64> = sub.iter().map(|p| p.2).collect();
        let line = Line::fit(&x, &y, &e)?;
        if line.chi2_per_dof() <= MAX_CHI2_PER_DOF || sub.len() <= 3 {
            return Some((line, x));
        }
        start += 1;
    }
}

/// The energy fit of Figures 1–2. Points with ⟨ε⟩ not significantly positive
/// (< 2σ) carry no information on 1/⟨ε⟩ and are left out.
pub fn energy_fit(points: &[Point], nx: f64) -> Option<EnergyFit> {
    let mut pts: Vec<(f64, f64, f64)> = points
        .iter()
        .filter(|p| p.epsilon.mean > 2.0 * p.epsilon.stderr)
        .map(|p| {
            let inv = 1.0 / p.epsilon.mean;
            // σ(1/ε) = σ_ε/ε².
            (p.length, inv, p.epsilon.stderr * inv * inv)
        })
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (line, used) = linear_region(&pts)?;
    let a_eps = Estimate::new(1.0 / line.a, line.var_a.sqrt() / (line.a * line.a));
    let amp = Estimate::new(-nx / line.b, nx * line.var_b.sqrt() / (line.b * line.b));
    Some(EnergyFit { critical_length: line.root(), a_epsilon: a_eps, lc_nx_a_epsilon: amp, line, used })
}

/// ψ and its error at a given L_c; `background` = (Nσ_E²)_h.
pub fn psi(p: &Point, nx: f64, lc: f64, background: Estimate) -> Option<Estimate> {
    let r = nx * lc * p.sigma_e2.mean / background.mean;
    let u = r - 1.0;
    if u.is_nan() || u <= 0.0 {
        return None;
    }
    let val = u.powf(-0.5);
    // dψ/du = −u^{−3/2}/2; du/dσ² = r/σ², du/d(Nσ²)_h = −r/(Nσ²)_h.
    let du = r * ((p.sigma_e2.stderr / p.sigma_e2.mean).powi(2) + (background.stderr / background.mean).powi(2)).sqrt();
    Some(Estimate::new(val, 0.5 * u.powf(-1.5) * du))
}

/// The fluctuation fit of Figures 3–4, iterated on L_c from `lc0`.
pub fn fluctuation_fit(points: &[Point], nx: f64, background: Estimate, lc0: f64) -> Option<FluctuationFit> {
    let mut lc = lc0;
    let mut sorted: Vec<&Point> = points.iter().collect();
    sorted.sort_by(|a, b| a.length.total_cmp(&b.length));
    for it in 1..=100 {
        let pts: Vec<(f64, f64, f64)> =
            sorted.iter().filter_map(|p| psi(p, nx, lc, background).map(|e| (p.length, e.mean, e.stderr))).collect();
        let (line, used) = linear_region(&pts)?;
        let root = line.root();
        let converged = (root.mean - lc).abs() < 1e-9 * lc;
        if !(root.mean.is_finite() && root.mean > 0.0) {
            return None;
        }
        lc = root.mean;
        if converged || it == 100 {
            let pq = line.a * line.b;
            let val = -background.mean * nx / pq;
            // Relative error: (Nσ²)_h and p q (with the p–q covariance).
            let rel_pq2 =
                line.var_a / (line.a * line.a) + line.var_b / (line.b * line.b) + 2.0 * line.cov_ab / (line.a * line.b);
            let rel = ((background.stderr / background.mean).powi(2) + rel_pq2.max(0.0)).sqrt();
            return Some(FluctuationFit {
                line,
                critical_length: root,
                a_sigma_nx_lc_squared: Estimate::new(val, val.abs() * rel),
                psi: sorted.iter().map(|p| psi(p, nx, lc, background)).collect(),
                used,
                iterations: it,
            });
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random normal for synthetic data.
    fn gauss(k: u64) -> f64 {
        let w = crate::rng::Sequence::new(99, crate::rng::Purpose::InitVelocity, 0, 0, k as u32).block(0);
        crate::rng::normal_pair(w[0], w[1]).0
    }

    #[test]
    fn weighted_line_recovers_slope_and_errors() {
        let x: Vec<f64> = (0..5).map(|i| i as f64).collect();
        let y: Vec<f64> = x.iter().map(|x| 2.0 - 0.5 * x).collect();
        let l = Line::fit(&x, &y, &[0.1; 5]).unwrap();
        assert!((l.a - 2.0).abs() < 1e-12 && (l.b + 0.5).abs() < 1e-12);
        assert!((l.root().mean - 4.0).abs() < 1e-12);
        // var(b) = σ²/Σ(x − x̄)² = 0.01/10.
        assert!((l.var_b - 0.001).abs() < 1e-12);
    }

    /// Synthetic sweep with known L_c and A_ε, noise, and a point beyond L_c
    /// (which has ε < 0 in this model and must be left out).
    #[test]
    fn energy_fit_on_synthetic_data() {
        let (lc, nx, amp): (f64, f64, f64) = (5.7, 2500.0, 2.7);
        let a_eps = amp / (nx * lc);
        let mut pts = Vec::new();
        for (k, r) in [0.80, 0.84, 0.88, 0.91, 0.94, 0.96, 0.98, 1.03].iter().enumerate() {
            let l = r * lc;
            let eps = a_eps / ((lc - l) / lc);
            let err = 0.03 * eps.abs();
            pts.push(Point {
                length: l,
                epsilon: Estimate::new(eps + err * gauss(k as u64), err),
                sigma_e2: Estimate::new(1e-4, 1e-6),
            });
        }
        let f = energy_fit(&pts, nx).unwrap();
        assert!(f.used.iter().all(|l| *l < lc), "used a point beyond L_c: {:?}", f.used);
        assert!(f.critical_length.z(lc) < 3.0, "L_c = {} vs {lc}", f.critical_length);
        assert!(f.critical_length.stderr < 0.02 * lc);
        assert!(f.lc_nx_a_epsilon.z(amp) < 3.0, "amplitude {} vs {amp}", f.lc_nx_a_epsilon);
    }

    /// Synthetic σ_E² = (Nσ²)_h/N + A_σ²/δL² with N = N_x L_c exactly (the
    /// paper's approximation), noise, and an unstable point excluded upstream.
    #[test]
    fn fluctuation_fit_on_synthetic_data() {
        let (lc, nx, bg, amp2): (f64, f64, f64, f64) = (5.7, 2500.0, 0.25, 2.8);
        let a_sigma = amp2.sqrt() / (nx * lc);
        let mut pts = Vec::new();
        for (k, r) in [0.90, 0.92, 0.94, 0.96, 0.97, 0.98].iter().enumerate() {
            let l = r * lc;
            let dl = (lc - l) / lc;
            let s2 = bg / (nx * lc) + (a_sigma / dl).powi(2);
            let err = 0.02 * s2;
            pts.push(Point {
                length: l,
                epsilon: Estimate::new(1e-3, 1e-4),
                sigma_e2: Estimate::new(s2 + err * gauss(100 + k as u64), err),
            });
        }
        let f = fluctuation_fit(&pts, nx, Estimate::new(bg, 0.001), 0.9 * lc).unwrap();
        assert!(f.iterations > 1);
        assert!(f.critical_length.z(lc) < 3.0, "L_c = {} vs {lc}", f.critical_length);
        assert!(f.a_sigma_nx_lc_squared.z(amp2) < 3.0, "amplitude {} vs {amp2}", f.a_sigma_nx_lc_squared);
    }
}
