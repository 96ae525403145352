//! The scaled distribution of the total energy (docs/method.md §4): the
//! histogram of y = (E − ⟨E⟩)/σ_E over the sampling window, pooled over
//! times and trajectories, with jackknife errors over the blocks; its
//! skewness and excess kurtosis; and its distance from the Gaussian and from
//! the generalised Gumbel form of Bramwell, Holdsworth and Pinton (BHP),
//!
//!   Π(y) = K exp{a [x − eˣ]},  x = b (y − s),  a = π/2,
//!
//! whose constants follow from normalisation, zero mean and unit variance
//! ([`Bhp::new`]): with u = a eˣ, x = ln u − ln a and u is Gamma(a, 1)
//! distributed, so ⟨x⟩ = ψ(a) − ln a and Var x = ψ′(a) (digamma, trigamma);
//! unit variance of y = s + x/b gives b = √ψ′(a), zero mean
//! s = (ln a − ψ(a))/b, and ∫ exp{a(x − eˣ)} dx = Γ(a)/aᵃ gives
//! K = b aᵃ/Γ(a). This Π has its long (exponential) tail at negative y;
//! [`Bhp::mirrored`] is Π(−y), for a variable skewed the other way.

use crate::stats::{self, Estimate};
use serde::{Deserialize, Serialize};

/// Histogram range: y ∈ [−PDF_RANGE, PDF_RANGE]. A Gaussian is 10⁻⁴ of its
/// peak at |y| = 4.3, the BHP's exponential tail at y ≈ −5.9.
pub const PDF_RANGE: f64 = 8.0;
/// Bins of the histogram (width 0.2).
pub const PDF_BINS: usize = 80;
/// Bins enter the distances only with at least this many samples.
pub const MIN_COUNT: f64 = 20.0;

/// ln Γ(x) (x > 0), from statrs.
fn ln_gamma(x: f64) -> f64 {
    statrs::function::gamma::ln_gamma(x)
}

/// ψ(x) (digamma), from statrs.
fn digamma(x: f64) -> f64 {
    statrs::function::gamma::digamma(x)
}

/// ψ′(x) (trigamma), x > 0: the recurrence ψ′(x) = ψ′(x + 1) + 1/x² up to
/// x ≥ 10, then the asymptotic series 1/x + 1/2x² + Σ B₂ₖ/x^{2k+1}.
pub fn trigamma(mut x: f64) -> f64 {
    let mut acc = 0.0;
    while x < 10.0 {
        acc += 1.0 / (x * x);
        x += 1.0;
    }
    let x2 = 1.0 / (x * x);
    // Bernoulli numbers B2, B4, B6, B8, B10: 1/6, −1/30, 1/42, −1/30, 5/66.
    let series = x2 * (1.0 / 6.0 + x2 * (-1.0 / 30.0 + x2 * (1.0 / 42.0 + x2 * (-1.0 / 30.0 + x2 * 5.0 / 66.0))));
    acc + 1.0 / x + 0.5 * x2 + series / x
}

/// The BHP curve with its constants derived from a = π/2 (module docs).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Bhp {
    pub a: f64,
    pub b: f64,
    pub s: f64,
    pub k: f64,
    /// Π(−y) instead of Π(y).
    pub mirrored: bool,
}

impl Bhp {
    pub fn new() -> Self {
        let a = std::f64::consts::FRAC_PI_2;
        let b = trigamma(a).sqrt();
        let s = (a.ln() - digamma(a)) / b;
        let k = b * (a * a.ln() - ln_gamma(a)).exp();
        Bhp { a, b, s, k, mirrored: false }
    }

    pub fn mirrored() -> Self {
        Bhp { mirrored: true, ..Bhp::new() }
    }

    pub fn density(&self, y: f64) -> f64 {
        let y = if self.mirrored { -y } else { y };
        let x = self.b * (y - self.s);
        self.k * (self.a * (x - x.exp())).exp()
    }

    /// Skewness of Π: that of ln u, u ~ Gamma(a), is ψ″(a)/ψ′(a)^{3/2} < 0;
    /// ψ″ by a central difference of ψ′.
    pub fn skewness(&self) -> f64 {
        let h = 1e-4;
        let psi2 = (trigamma(self.a + h) - trigamma(self.a - h)) / (2.0 * h);
        let g = psi2 / trigamma(self.a).powf(1.5);
        if self.mirrored { -g } else { g }
    }

    /// Excess kurtosis of Π (the same mirrored or not): that of ln u is
    /// ψ‴(a)/ψ′(a)²; ψ‴ by a second central difference of ψ′.
    pub fn excess_kurtosis(&self) -> f64 {
        let h = 1e-3;
        let psi3 = (trigamma(self.a + h) - 2.0 * trigamma(self.a) + trigamma(self.a - h)) / (h * h);
        psi3 / trigamma(self.a).powi(2)
    }
}

impl Default for Bhp {
    fn default() -> Self {
        Bhp::new()
    }
}

/// The standard normal density.
pub fn gaussian(y: f64) -> f64 {
    (-0.5 * y * y).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// ∫ f over [lo, hi] by Simpson's rule on `n` (even) intervals.
pub fn simpson(f: impl Fn(f64) -> f64, lo: f64, hi: f64, n: usize) -> f64 {
    let h = (hi - lo) / n as f64;
    let mut s = f(lo) + f(hi);
    for i in 1..n {
        s += f(lo + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

/// The mean of `f` over [lo, hi]: a curve's value for a histogram bin.
pub fn bin_mean(f: impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
    simpson(f, lo, hi, 8) / (hi - lo)
}

/// χ² of a measured density against a curve over the bins with enough samples.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Distance {
    /// χ² per bin used (no parameter is fitted: mean, variance and
    /// normalisation fix every constant).
    pub chi2_per_dof: f64,
    pub dof: usize,
}

/// The scaled energy distribution of a run.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct EnergyPdf {
    /// ⟨e⟩ and σ of e = E/N over the pooled samples: y = (e − ⟨e⟩)/σ.
    pub mean: f64,
    pub sigma: f64,
    pub samples: f64,
    /// Bin centres and the density in each bin, with its jackknife error.
    pub y: Vec<f64>,
    pub density: Vec<Estimate>,
    /// Samples per bin.
    pub counts: Vec<f64>,
    pub skewness: Estimate,
    pub excess_kurtosis: Estimate,
    pub gaussian: Distance,
    pub bhp: Distance,
    /// BHP reflected, Π(−y).
    pub bhp_mirrored: Distance,
}

/// Bin width of the histogram.
pub fn bin_width() -> f64 {
    2.0 * PDF_RANGE / PDF_BINS as f64
}

/// Bin centres.
pub fn bin_centres() -> Vec<f64> {
    (0..PDF_BINS).map(|i| -PDF_RANGE + (i as f64 + 0.5) * bin_width()).collect()
}

/// The curve's mean over each bin.
pub fn binned(f: impl Fn(f64) -> f64 + Copy) -> Vec<f64> {
    let w = bin_width();
    bin_centres().iter().map(|c| bin_mean(f, c - 0.5 * w, c + 0.5 * w)).collect()
}

pub fn distance(density: &[Estimate], counts: &[f64], model: &[f64]) -> Distance {
    let mut chi2 = 0.0;
    let mut dof = 0;
    for ((d, c), m) in density.iter().zip(counts).zip(model) {
        if *c >= MIN_COUNT && d.stderr > 0.0 && d.stderr.is_finite() {
            chi2 += ((d.mean - m) / d.stderr).powi(2);
            dof += 1;
        }
    }
    Distance { chi2_per_dof: if dof > 0 { chi2 / dof as f64 } else { f64::NAN }, dof }
}

/// The distribution of the values of `blocks` (each an independent block of
/// samples: a trajectory's window, or a batch of a lone trajectory's).
/// `None` with fewer than two blocks or no spread.
pub fn energy_pdf(blocks: &[Vec<f64>]) -> Option<EnergyPdf> {
    let n: f64 = blocks.iter().map(|b| b.len() as f64).sum();
    if blocks.len() < 2 || n < 2.0 {
        return None;
    }
    let mean = blocks.iter().flatten().sum::<f64>() / n;
    let var = blocks.iter().flatten().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let sigma = var.sqrt();
    if !(sigma > 0.0 && sigma.is_finite()) {
        return None;
    }
    let w = bin_width();
    // Per block: [samples, Σy, Σy², Σy³, Σy⁴, counts per bin...].
    let sums: Vec<Vec<f64>> = blocks
        .iter()
        .map(|b| {
            let mut s = vec![0.0; 5 + PDF_BINS];
            for e in b {
                let y = (e - mean) / sigma;
                s[0] += 1.0;
                s[1] += y;
                s[2] += y * y;
                s[3] += y * y * y;
                s[4] += y * y * y * y;
                let bin = ((y + PDF_RANGE) / w).floor();
                if bin >= 0.0 && bin < PDF_BINS as f64 {
                    s[5 + bin as usize] += 1.0;
                }
            }
            s
        })
        .collect();
    let central = |s: &Vec<f64>| {
        let m1 = s[1] / s[0];
        let (r2, r3, r4) = (s[2] / s[0], s[3] / s[0], s[4] / s[0]);
        let m2 = r2 - m1 * m1;
        let m3 = r3 - 3.0 * m1 * r2 + 2.0 * m1.powi(3);
        let m4 = r4 - 4.0 * m1 * r3 + 6.0 * m1 * m1 * r2 - 3.0 * m1.powi(4);
        (m2, m3, m4)
    };
    let skewness = stats::jackknife(&sums, |s| {
        let (m2, m3, _) = central(s);
        m3 / m2.powf(1.5)
    });
    let excess_kurtosis = stats::jackknife(&sums, |s| {
        let (m2, _, m4) = central(s);
        m4 / (m2 * m2) - 3.0
    });
    let density: Vec<Estimate> = (0..PDF_BINS).map(|i| stats::jackknife(&sums, |s| s[5 + i] / (s[0] * w))).collect();
    let counts: Vec<f64> = (0..PDF_BINS).map(|i| sums.iter().map(|s| s[5 + i]).sum()).collect();
    let (bhp, mirrored) = (Bhp::new(), Bhp::mirrored());
    Some(EnergyPdf {
        mean,
        sigma,
        samples: n,
        y: bin_centres(),
        gaussian: distance(&density, &counts, &binned(gaussian)),
        bhp: distance(&density, &counts, &binned(|y| bhp.density(y))),
        bhp_mirrored: distance(&density, &counts, &binned(|y| mirrored.density(y))),
        density,
        counts,
        skewness,
        excess_kurtosis,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{self, Purpose, Sequence};

    /// ∫ y^k f(y) dy over [−30, 30].
    fn moment(f: impl Fn(f64) -> f64, k: i32) -> f64 {
        simpson(|y| y.powi(k) * f(y), -30.0, 30.0, 60_000)
    }

    #[test]
    fn trigamma_against_known_values() {
        // ψ′(1) = π²/6, ψ′(1/2) = π²/2, ψ′(2) = π²/6 − 1.
        let pi2 = std::f64::consts::PI.powi(2);
        assert!((trigamma(1.0) - pi2 / 6.0).abs() < 1e-12);
        assert!((trigamma(0.5) - pi2 / 2.0).abs() < 1e-12);
        assert!((trigamma(2.0) - (pi2 / 6.0 - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn bhp_is_normalised_centred_and_of_unit_variance() {
        let p = Bhp::new();
        let f = |y| p.density(y);
        assert!((moment(f, 0) - 1.0).abs() < 1e-9, "norm {}", moment(f, 0));
        assert!(moment(f, 1).abs() < 1e-9, "mean {}", moment(f, 1));
        assert!((moment(f, 2) - 1.0).abs() < 1e-9, "variance {}", moment(f, 2));
        let skew = moment(f, 3);
        assert!((skew - p.skewness()).abs() < 1e-6, "{skew} vs {}", p.skewness());
        let kurt = moment(f, 4) - 3.0;
        assert!((kurt - p.excess_kurtosis()).abs() < 1e-5, "{kurt} vs {}", p.excess_kurtosis());
        // Bramwell, Holdsworth & Pinton's published constants, to their digits.
        assert!((p.b - 0.938).abs() < 5e-4 && (p.s - 0.374).abs() < 5e-4 && (p.k - 2.14).abs() < 5e-3, "{p:?}");
        assert!((moment(|y| Bhp::mirrored().density(y), 3) + skew).abs() < 1e-9);
        assert!((moment(gaussian, 0) - 1.0).abs() < 1e-12);
    }

    /// `blocks` × `per_block` samples from the inverse CDF of `f`, tabulated.
    fn draw(f: impl Fn(f64) -> f64, blocks: u32, per_block: u32) -> Vec<Vec<f64>> {
        let (lo, hi, n) = (-12.0, 12.0, 24_000);
        let h = (hi - lo) / n as f64;
        let mut cdf = vec![0.0; n + 1];
        for i in 0..n {
            let y = lo + (i as f64 + 0.5) * h;
            cdf[i + 1] = cdf[i] + f(y) * h;
        }
        let total = cdf[n];
        (0..blocks)
            .map(|b| {
                (0..per_block)
                    .map(|i| {
                        let u = rng::u01(Sequence::new(7, Purpose::InitVelocity, 0, b, i).block(0)[0]) * total;
                        let k = cdf.partition_point(|c| *c < u).clamp(1, n);
                        let frac = (u - cdf[k - 1]) / (cdf[k] - cdf[k - 1]).max(1e-300);
                        // An affine map: y = 1.5 + 0.01 y' (e = E/N values).
                        1.5 + 0.01 * (lo + (k as f64 - 1.0 + frac) * h)
                    })
                    .collect()
            })
            .collect()
    }

    /// χ²/dof of a correct model is 1 within a few √(2/dof); the wrong one
    /// is far out of that band.
    fn band(d: &Distance) -> f64 {
        1.0 + 5.0 * (2.0 / d.dof as f64).sqrt()
    }

    #[test]
    fn gaussian_samples_are_gaussian_and_not_bhp() {
        let pdf = energy_pdf(&draw(gaussian, 40, 5000)).unwrap();
        assert!(pdf.gaussian.chi2_per_dof < band(&pdf.gaussian), "{:?}", pdf.gaussian);
        assert!(pdf.bhp.chi2_per_dof > 10.0 * band(&pdf.bhp), "{:?}", pdf.bhp);
        assert!(pdf.skewness.mean.abs() < 4.0 * pdf.skewness.stderr, "{}", pdf.skewness);
        assert!(pdf.excess_kurtosis.mean.abs() < 4.0 * pdf.excess_kurtosis.stderr, "{}", pdf.excess_kurtosis);
        assert!(pdf.gaussian.dof > 30);
    }

    #[test]
    fn bhp_samples_are_bhp_and_not_gaussian() {
        let p = Bhp::new();
        let pdf = energy_pdf(&draw(|y| p.density(y), 40, 5000)).unwrap();
        assert!(pdf.bhp.chi2_per_dof < band(&pdf.bhp), "{:?}", pdf.bhp);
        assert!(pdf.gaussian.chi2_per_dof > 10.0 * band(&pdf.gaussian), "{:?}", pdf.gaussian);
        assert!(pdf.bhp_mirrored.chi2_per_dof > 10.0 * band(&pdf.bhp_mirrored));
        let z = (pdf.skewness.mean - p.skewness()) / pdf.skewness.stderr;
        assert!(z.abs() < 4.0, "skewness {} vs {}", pdf.skewness, p.skewness());
        assert!(pdf.skewness.mean < -0.5);
    }
}
