//! The sweep fits of Table 1 (docs/method.md §6), and the weighted line
//! they and other modules use.
//!
//! Near L_c the theory (§5) gives ⟨ε⟩ = A_ε/δL and
//! σ_E² − (Nσ_E²)_h/N = A_σ²/δL², δL = (L_c − L_x)/L_c. Both are a pole of
//! order n at L_c,
//!
//!   y(L) = K [N_x (L_c − L)]^{−n},
//!
//! with n = 1, y = ⟨ε⟩, K = L_c N_x A_ε, and n = 2, y = σ_E² − (Nσ_E²)_h/N,
//! K = (A_σ N_x L_c)² (2 for both in the theory). [`pole_fit`] fits L_c and
//! K by weighted least squares: at a fixed L_c the model is linear in K, so K
//! and the χ² follow in closed form, and the χ² is profiled in L_c, a
//! one-dimensional minimisation over L_c above the largest size. There is no
//! fixed-point iteration that could cycle; a minimum that runs off to
//! L_c → ∞ (the data show no pole), onto the largest size, or to K ≤ 0 is a
//! [`FitFailure`], never a result.

use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};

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
}

/// What is subtracted from each point before the pole is fitted.
#[derive(Clone, Debug)]
pub enum Background {
    /// Nothing (the energy fit).
    None,
    /// (Nσ_E²)_h/N for each point's own N (the exact form).
    PerPoint(Vec<f64>),
    /// (Nσ_E²)_h/(N_x L_c) for every point: the paper's approximation
    /// N ≈ N_x L_c inside ψ; the value is (Nσ_E²)_h/N_x.
    AtCriticalLength(f64),
}

impl Background {
    fn at(&self, i: usize, lc: f64) -> f64 {
        match self {
            Background::None => 0.0,
            Background::PerPoint(b) => b[i],
            Background::AtCriticalLength(b) => b / lc,
        }
    }
}

/// Why a pole fit gave no result.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitFailure {
    /// Fewer than three points: two parameters leave no degree of freedom.
    TooFewPoints,
    /// The χ² falls all the way to L_c → ∞: the points show no pole.
    NoPole,
    /// The χ² falls onto the largest size: the pole sits on a point.
    AtLargestSize,
    /// The best amplitude is not positive.
    NegativeAmplitude,
}

impl std::fmt::Display for FitFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FitFailure::TooFewPoints => "fewer than 3 sizes in the fit window",
            FitFailure::NoPole => "no pole: the best fit has L_c at infinity",
            FitFailure::AtLargestSize => "the best fit puts L_c on the largest size",
            FitFailure::NegativeAmplitude => "the best amplitude is not positive",
        })
    }
}

/// A fitted pole y = K [N_x (L_c − L)]^{−n}.
#[derive(Clone, Debug, Serialize)]
pub struct PoleFit {
    pub order: i32,
    pub critical_length: f64,
    pub amplitude: f64,
    pub chi2: f64,
    pub dof: usize,
    /// P(χ² ≥ chi2) for `dof` degrees of freedom.
    pub p_value: f64,
}

/// The smallest and largest L_c − L_max the profile searches, in units of
/// L_max, and its grid.
const SEARCH_FROM: f64 = 1e-5;
const SEARCH_TO: f64 = 20.0;
const SEARCH_GRID: usize = 300;

/// Fits y = K [N_x (L_c − L)]^{−n} to `points` (L, y, σ) after subtracting
/// `background` (module docs).
pub fn pole_fit(
    points: &[(f64, f64, f64)],
    nx: f64,
    order: i32,
    background: &Background,
) -> Result<PoleFit, FitFailure> {
    if points.len() < 3 {
        return Err(FitFailure::TooFewPoints);
    }
    let lmax = points.iter().map(|p| p.0).fold(f64::MIN, f64::max);
    // (χ², K) at L_c: K = Σ w y g / Σ w g², g = [N_x (L_c − L)]^{−n}.
    let profile = |lc: f64| -> (f64, f64) {
        let (mut syg, mut sgg) = (0.0, 0.0);
        for (i, &(l, v, e)) in points.iter().enumerate() {
            let g = (nx * (lc - l)).powi(-order);
            let w = 1.0 / (e * e);
            syg += w * (v - background.at(i, lc)) * g;
            sgg += w * g * g;
        }
        let k = syg / sgg;
        let chi2 = points
            .iter()
            .enumerate()
            .map(|(i, &(l, v, e))| ((v - background.at(i, lc) - k * (nx * (lc - l)).powi(-order)) / e).powi(2))
            .sum();
        (chi2, k)
    };
    let t_at = |j: usize| lmax * SEARCH_FROM * (SEARCH_TO / SEARCH_FROM).powf(j as f64 / (SEARCH_GRID - 1) as f64);
    let chi2_at = |t: f64| profile(lmax + t).0;
    let best = (0..SEARCH_GRID).map(|j| (j, chi2_at(t_at(j)))).min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    if best == SEARCH_GRID - 1 {
        return Err(FitFailure::NoPole);
    }
    if best == 0 {
        return Err(FitFailure::AtLargestSize);
    }
    // Golden section on ln t within the grid cell on either side.
    let (mut lo, mut hi) = (t_at(best - 1).ln(), t_at(best + 1).ln());
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x1, mut x2) = (hi - r * (hi - lo), lo + r * (hi - lo));
    let (mut f1, mut f2) = (chi2_at(x1.exp()), chi2_at(x2.exp()));
    while hi - lo > 1e-12 {
        if f1 < f2 {
            hi = x2;
            (x2, f2) = (x1, f1);
            x1 = hi - r * (hi - lo);
            f1 = chi2_at(x1.exp());
        } else {
            lo = x1;
            (x1, f1) = (x2, f2);
            x2 = lo + r * (hi - lo);
            f2 = chi2_at(x2.exp());
        }
    }
    let lc = lmax + (0.5 * (lo + hi)).exp();
    let (chi2, k) = profile(lc);
    if k.is_nan() || k <= 0.0 {
        return Err(FitFailure::NegativeAmplitude);
    }
    let dof = points.len() - 2;
    let p_value = ChiSquared::new(dof as f64).map_or(f64::NAN, |d| d.sf(chi2));
    Ok(PoleFit { order, critical_length: lc, amplitude: k, chi2, dof, p_value })
}

/// The amplitude of the pole y = K [N_x (L_c − L)]^{−n} at a given L_c (one
/// parameter, so `dof` = points − 1), e.g. σ_E²'s at the L_c of ⟨ε⟩.
pub fn pole_amplitude_at(
    points: &[(f64, f64, f64)],
    nx: f64,
    order: i32,
    background: &Background,
    lc: f64,
) -> Result<PoleFit, FitFailure> {
    if points.len() < 2 {
        return Err(FitFailure::TooFewPoints);
    }
    if points.iter().any(|p| p.0 >= lc) {
        return Err(FitFailure::AtLargestSize);
    }
    let (mut syg, mut sgg) = (0.0, 0.0);
    for (i, &(l, v, e)) in points.iter().enumerate() {
        let g = (nx * (lc - l)).powi(-order);
        syg += (v - background.at(i, lc)) * g / (e * e);
        sgg += g * g / (e * e);
    }
    let k = syg / sgg;
    if k.is_nan() || k <= 0.0 {
        return Err(FitFailure::NegativeAmplitude);
    }
    let chi2: f64 = points
        .iter()
        .enumerate()
        .map(|(i, &(l, v, e))| ((v - background.at(i, lc) - k * (nx * (lc - l)).powi(-order)) / e).powi(2))
        .sum();
    let dof = points.len() - 1;
    let p_value = ChiSquared::new(dof as f64).map_or(f64::NAN, |d| d.sf(chi2));
    Ok(PoleFit { order, critical_length: lc, amplitude: k, chi2, dof, p_value })
}

impl PoleFit {
    /// The model at L (background not included).
    pub fn value(&self, nx: f64, l: f64) -> f64 {
        self.amplitude * (nx * (self.critical_length - l)).powi(-self.order)
    }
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
        // var(b) = σ²/Σ(x − x̄)² = 0.01/10.
        assert!((l.var_b - 0.001).abs() < 1e-12);
    }

    /// Exact points of either order give back L_c and K to round-off, with
    /// χ² = 0; with the paper's background the same.
    #[test]
    fn pole_fit_recovers_exact_poles() {
        let (lc, nx): (f64, f64) = (5.7, 2500.0);
        for (order, k) in [(1, 2.7), (2, 2.4)] {
            for bg in [0.0, 0.3] {
                let pts: Vec<(f64, f64, f64)> = [0.90, 0.93, 0.95, 0.97, 0.98]
                    .iter()
                    .map(|r| {
                        let l = r * lc;
                        let y = k * (nx * (lc - l)).powi(-order);
                        (l, y + bg / (nx * l), 0.03 * y)
                    })
                    .collect();
                let per = Background::PerPoint(pts.iter().map(|p| bg / (nx * p.0)).collect());
                let f = pole_fit(&pts, nx, order, &per).unwrap();
                assert!((f.critical_length - lc).abs() < 1e-7 * lc, "{f:?}");
                assert!((f.amplitude - k).abs() < 1e-5 * k, "{f:?}");
                assert!(f.chi2 < 1e-10 && f.dof == 3 && f.p_value > 0.999);
                // The paper's form subtracts bg/(N_x L_c): a different model,
                // exact only when the background vanishes.
                let paper = pole_fit(&pts, nx, order, &Background::AtCriticalLength(bg / nx)).unwrap();
                if bg == 0.0 {
                    assert!((paper.critical_length - lc).abs() < 1e-7 * lc);
                } else if order == 2 {
                    assert!(paper.chi2 > 1.0, "the paper's form fits a per-size background exactly: {paper:?}");
                }
            }
        }
    }

    /// Noisy points: L_c and K within 3 of the errors the χ² curvature
    /// implies (checked crudely: 3 % of L_c, 50 % of K at these errors).
    #[test]
    fn pole_fit_on_noisy_points() {
        let (lc, nx, k): (f64, f64, f64) = (4.2, 2500.0, 2.8);
        let pts: Vec<(f64, f64, f64)> = [0.90, 0.92, 0.94, 0.96, 0.97, 0.98]
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let l = r * lc;
                let y = k * (nx * (lc - l)).powi(-2);
                (l, y * (1.0 + 0.05 * gauss(i as u64)), 0.05 * y)
            })
            .collect();
        let f = pole_fit(&pts, nx, 2, &Background::None).unwrap();
        assert!((f.critical_length - lc).abs() < 0.03 * lc && (f.amplitude - k).abs() < 0.5 * k, "{f:?}");
        assert!(f.p_value > 0.01);
    }

    /// What a fit cannot say it says as a failure: too few points, no pole
    /// (flat data), a pole with a negative amplitude (falling data).
    #[test]
    fn pole_fit_failures_are_named() {
        let nx = 2500.0;
        let two = [(4.0, 1e-3, 1e-5), (4.1, 2e-3, 1e-5)];
        assert_eq!(pole_fit(&two, nx, 1, &Background::None).unwrap_err(), FitFailure::TooFewPoints);
        let flat: Vec<(f64, f64, f64)> = (0..5).map(|i| (4.0 + 0.05 * i as f64, 1e-3, 1e-5)).collect();
        assert_eq!(pole_fit(&flat, nx, 1, &Background::None).unwrap_err(), FitFailure::NoPole);
        let falling: Vec<(f64, f64, f64)> =
            (0..5).map(|i| (4.0 + 0.05 * i as f64, 1e-3 * (1.0 - 0.3 * i as f64), 1e-5)).collect();
        let e = pole_fit(&falling, nx, 1, &Background::None).unwrap_err();
        assert!(matches!(e, FitFailure::NegativeAmplitude | FitFailure::NoPole), "{e:?}");
    }
}
