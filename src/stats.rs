//! Estimators with standard errors.
//!
//! Every observable is a function f of pooled sums S = Σ_b S_b over blocks b.
//! A block is one independent trajectory, or (for a single trajectory) one
//! batch of consecutive samples. The delete-one jackknife
//!
//!   var f = (B − 1)/B Σ_b (f(S − S_b) − f̄)²
//!
//! gives the standard error of ratios and variances (ε, σ_E², a2, ζ*) without
//! linearising them by hand.

use serde::{Deserialize, Serialize};

/// A mean with its standard error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub mean: f64,
    pub stderr: f64,
}

impl Estimate {
    pub fn new(mean: f64, stderr: f64) -> Self {
        Estimate { mean, stderr }
    }
    /// |self − x| in units of the standard error.
    pub fn z(&self, x: f64) -> f64 {
        (self.mean - x).abs() / self.stderr
    }
}

impl std::fmt::Display for Estimate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.stderr > 0.0 && self.stderr.is_finite() {
            // Two significant digits of the error.
            let digits = (2 - self.stderr.log10().floor() as i32 - 1).clamp(0, 12) as usize;
            write!(f, "{:.*} ± {:.*}", digits, self.mean, digits, self.stderr)
        } else {
            write!(f, "{:.6}", self.mean)
        }
    }
}

/// Arithmetic mean of `v` (NaN when empty).
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Unbiased sample variance of `v` (NaN for fewer than two values).
pub fn sample_variance(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)
}

/// Mean of independent values with its standard error √(s²/n).
pub fn mean_and_error(v: &[f64]) -> Estimate {
    Estimate::new(mean(v), (sample_variance(v) / v.len() as f64).sqrt())
}

/// Sums that blocks are made of: added up over blocks, and the sum of all
/// but one recovered by a difference (what the jackknife needs).
pub trait Sums: Clone {
    /// self += other, element by element.
    fn add(&mut self, other: &Self);
    /// self = a − b, element by element (without allocating where the shape fits).
    fn set_difference(&mut self, a: &Self, b: &Self);
    /// The same shape with every sum zero.
    fn zeroed(&self) -> Self {
        let mut z = self.clone();
        z.set_difference(self, self);
        z
    }
}

impl Sums for Vec<f64> {
    fn add(&mut self, other: &Self) {
        for (t, x) in self.iter_mut().zip(other) {
            *t += x;
        }
    }
    fn set_difference(&mut self, a: &Self, b: &Self) {
        for ((l, t), x) in self.iter_mut().zip(a).zip(b) {
            *l = t - x;
        }
    }
    fn zeroed(&self) -> Self {
        vec![0.0; self.len()]
    }
}

/// Delete-one jackknife of `f` over the blocks' sums (all of one shape):
/// f of the total, with the error √((n−1)/n Σ (f₋ᵢ − f̄₋)²) from the n
/// totals that leave one block out.
pub fn jackknife<B: Sums>(blocks: &[B], f: impl Fn(&B) -> f64) -> Estimate {
    let Some(first) = blocks.first() else { return Estimate::new(f64::NAN, f64::NAN) };
    let mut total = first.zeroed();
    for b in blocks {
        total.add(b);
    }
    let full = f(&total);
    let nb = blocks.len();
    if nb < 2 {
        return Estimate::new(full, f64::NAN);
    }
    let mut loo = total.clone();
    let mut vals = Vec::with_capacity(nb);
    for b in blocks {
        loo.set_difference(&total, b);
        vals.push(f(&loo));
    }
    let mean = vals.iter().sum::<f64>() / nb as f64;
    let var = (nb as f64 - 1.0) / nb as f64 * vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    Estimate::new(full, var.sqrt())
}

/// Integrated autocorrelation time (in samples) of series that are
/// independent realisations of one stationary process, from their pooled
/// autocovariance with Sokal's automatic window (stop at lag W ≥ 6 τ).
/// Returns τ_int = 1 + 2 Σ_{t≥1} ρ(t), the factor by which correlations
/// inflate the variance of a mean (1 for uncorrelated samples).
pub fn integrated_autocorrelation(series: &[&[f64]]) -> Option<f64> {
    let n = series.iter().map(|s| s.len()).min()?;
    if n < 8 {
        return None;
    }
    let total: usize = series.iter().map(|s| s.len()).sum();
    let mean = series.iter().flat_map(|s| s.iter()).sum::<f64>() / total as f64;
    let cov = |lag: usize| -> f64 {
        let mut acc = 0.0;
        let mut cnt = 0usize;
        for s in series {
            for i in 0..s.len() - lag {
                acc += (s[i] - mean) * (s[i + lag] - mean);
            }
            cnt += s.len() - lag;
        }
        acc / cnt as f64
    };
    let c0 = cov(0);
    if c0 <= 0.0 {
        return Some(1.0);
    }
    let mut tau = 1.0;
    for lag in 1..n / 2 {
        tau += 2.0 * cov(lag) / c0;
        if lag as f64 >= 6.0 * tau.max(0.5) {
            return Some(tau.max(1.0));
        }
    }
    // The window never closed: the series is too short for its correlations.
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jackknife_of_mean_is_standard_error() {
        // Blocks of (sum, count): f = sum/count. For equal counts the jackknife
        // error equals sd/√B.
        let xs = [1.0, 2.0, 4.0, 7.0, 11.0];
        let blocks: Vec<Vec<f64>> = xs.iter().map(|x| vec![*x, 1.0]).collect();
        let e = jackknife(&blocks, |s| s[0] / s[1]);
        let m = xs.iter().sum::<f64>() / 5.0;
        let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 4.0).sqrt();
        assert!((e.mean - m).abs() < 1e-12);
        assert!((e.stderr - sd / 5f64.sqrt()).abs() < 1e-12);
        // The plain estimator of independent values gives the same.
        let d = mean_and_error(&xs);
        assert!((d.mean - m).abs() < 1e-12 && (d.stderr - sd / 5f64.sqrt()).abs() < 1e-12);
        assert!(sample_variance(&[3.0]).is_nan());
    }

    #[test]
    fn autocorrelation_of_ar1() {
        // AR(1) with φ = 0.8: τ_int = (1 + φ)/(1 − φ) = 9.
        let phi = 0.8;
        let mut series = Vec::new();
        let mut state = 12345u64;
        for _ in 0..20 {
            let mut x = 0.0;
            let mut s = Vec::new();
            for _ in 0..5000 {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                x = phi * x + u;
                s.push(x);
            }
            series.push(s);
        }
        let refs: Vec<&[f64]> = series.iter().map(|s| s.as_slice()).collect();
        let tau = integrated_autocorrelation(&refs).unwrap();
        assert!((tau - 9.0).abs() < 1.0, "tau = {tau}");
    }
}
