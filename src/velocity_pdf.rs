//! The marginals of the scaled velocity distribution (docs/method.md §13,
//! `observe.velocity_pdf`): per sample and trajectory the histogram of
//! x_a = c_a/√T along each axis a, with c the peculiar velocity about the
//! sample's mean and T = Σ|c|²/(Nd) its own temperature (m = 1), pooled
//! over the sampling window, with jackknife errors over the blocks; beside
//! three curves, each with the measured second moment P_a = ⟨x_a²⟩ (P*_aa
//! of a sheared gas, 1 for an isotropic one):
//!
//! - the Gaussian of variance P_a, φ(x/√P_a)/√P_a;
//! - linear Grad's marginal: f = f_M[1 + (m/2pT)Π_ij c_i c_j] integrated
//!   over the other axes is φ(x)[1 + (P_a − 1)(x² − 1)/2] (norm 1,
//!   variance P_a; its fourth cumulant −(P_a − 1)², so K_a ≤ 0);
//! - the fourth-order Gram–Charlier form with the measured K_a =
//!   ⟨x⁴⟩/(3P_a²) − 1: with u = x/√P_a, φ(u)[1 + (K_a/8)He₄(u)]/√P_a,
//!   He₄ = u⁴ − 6u² + 3 (for an isotropic gas the marginal of the
//!   first-Sonine f_M[1 + a2 S₂], K_a = a2); what a distribution whose
//!   departure ends at its fourth cumulant looks like.
//!
//! What the curves miss beyond |x| ≈ 3 is the overpopulated tail that the
//! measured tail share P(|x_a| > 3) shows against each.

use crate::dimension::Dimension;
use crate::pdf::{Distance, bin_mean, distance, gaussian};
use crate::stats::{self, Estimate};
use serde::{Deserialize, Serialize};

/// Histogram range: x ∈ [−RANGE, RANGE] (a Gaussian's density there is
/// 10⁻⁸ of its peak).
pub const RANGE: f64 = 6.0;
/// Bins per axis (width 0.1).
pub const BINS: usize = 120;
/// Sums per axis before the bins: Σ1, Σx², Σx⁴.
const HEAD: usize = 3;
/// The tail share is P(|x| > TAIL).
pub const TAIL: f64 = 3.0;

/// Sums per sample for a gas of `d` velocity components.
pub fn sums_len(d: Dimension) -> usize {
    axes(d) * (HEAD + BINS)
}

fn axes(d: Dimension) -> usize {
    if d.is_three() { 3 } else { 2 }
}

/// Bin width.
pub fn bin_width() -> f64 {
    2.0 * RANGE / BINS as f64
}

/// Bin centres.
pub fn bin_centres() -> Vec<f64> {
    (0..BINS).map(|i| -RANGE + (i as f64 + 0.5) * bin_width()).collect()
}

/// One sample's sums of the `n` velocities `v(i)` (f64, z = 0 for disks):
/// [Σ1, Σx², Σx⁴, counts per bin] per axis, x = c_a/√T about the sample's
/// mean and temperature. Both engines call this (the GPU's from the
/// velocities it reads back).
pub fn sample_sums(d: Dimension, n: usize, v: impl Fn(usize) -> [f64; 3]) -> Vec<f64> {
    let k = axes(d);
    let mut out = vec![0.0; sums_len(d)];
    if n == 0 {
        return out;
    }
    let (mut sum, mut sum2) = ([0.0; 3], [0.0; 3]);
    for i in 0..n {
        let w = v(i);
        (0..3).for_each(|a| (sum[a], sum2[a]) = (sum[a] + w[a], sum2[a] + w[a] * w[a]));
    }
    let mean = sum.map(|m| m / n as f64);
    // Σ|c|² = Σ|w|² − N|W|².
    let c2: f64 = (0..k).map(|a| sum2[a] - sum[a] * mean[a]).sum();
    let t = c2 / (n * k) as f64;
    if !(t > 0.0 && t.is_finite()) {
        return out;
    }
    let (scale, per_bin) = (1.0 / t.sqrt(), 1.0 / bin_width());
    // Integer counts in four interleaved copies per axis: consecutive
    // particles in one bin (the core's are most) would chain through store
    // forwarding.
    let mut counts = vec![[[0u32; BINS]; 4]; k];
    let (mut x2s, mut x4s) = ([0.0; 3], [0.0; 3]);
    for i in 0..n {
        let w = v(i);
        for a in 0..k {
            let x = (w[a] - mean[a]) * scale;
            let x2 = x * x;
            x2s[a] += x2;
            x4s[a] += x2 * x2;
            // The bin ⌊(x + RANGE)/width⌋ (truncation is the floor at y ≥ 0,
            // and no libm call).
            let y = (x + RANGE) * per_bin;
            if (0.0..BINS as f64).contains(&y) {
                counts[a][i & 3][y as usize] += 1;
            }
        }
    }
    for (a, s) in out.chunks_exact_mut(HEAD + BINS).enumerate() {
        s[..HEAD].copy_from_slice(&[n as f64, x2s[a], x4s[a]]);
        for (j, b) in s[HEAD..].iter_mut().enumerate() {
            *b = counts[a].iter().map(|c| c[j] as f64).sum();
        }
    }
    out
}

/// One axis's marginal, pooled over the sampling window.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Marginal {
    /// "x", "y" or "z".
    pub axis: String,
    /// P_a = ⟨x_a²⟩ (P*_aa of a sheared gas).
    pub variance: Estimate,
    /// K_a = ⟨x⁴⟩/(3P_a²) − 1.
    pub cumulant: Estimate,
    /// The density per bin with its jackknife error, and the counts.
    pub density: Vec<Estimate>,
    pub counts: Vec<f64>,
    /// The curves' bin means: Gaussian of variance P_a, linear Grad's
    /// marginal, the Gram–Charlier form with the measured K_a.
    pub gaussian: Vec<f64>,
    pub grad: Vec<f64>,
    pub gram_charlier: Vec<f64>,
    pub gaussian_distance: Distance,
    pub grad_distance: Distance,
    pub gram_charlier_distance: Distance,
    /// P(|x| > TAIL): measured, and from each curve.
    pub tail: Estimate,
    pub tail_gaussian: f64,
    pub tail_grad: f64,
    pub tail_gram_charlier: f64,
}

/// The marginals of a run: the bin centres and one [`Marginal`] per axis.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct VelocityPdf {
    pub x: Vec<f64>,
    pub axes: Vec<Marginal>,
}

/// Linear Grad's marginal of variance `p`.
pub fn grad(p: f64, x: f64) -> f64 {
    gaussian(x) * (1.0 + 0.5 * (p - 1.0) * (x * x - 1.0))
}

/// The Gram–Charlier marginal of variance `p` and fourth cumulant `k`.
pub fn gram_charlier(p: f64, k: f64, x: f64) -> f64 {
    let u = x / p.sqrt();
    let he4 = u.powi(4) - 6.0 * u * u + 3.0;
    gaussian(u) * (1.0 + 0.125 * k * he4) / p.sqrt()
}

/// P(|x| > TAIL) of a density, by quadrature out to |x| = 12.
fn tail_of(f: impl Fn(f64) -> f64 + Copy) -> f64 {
    2.0 * crate::pdf::simpson(f, TAIL, 12.0, 2000)
}

/// The marginals from the blocks' sums (each [`sums_len`] long, summed
/// over a block's samples). `None` with fewer than two blocks or no counts.
pub fn velocity_pdf(d: Dimension, blocks: &[Vec<f64>]) -> Option<VelocityPdf> {
    if blocks.len() < 2 || blocks.iter().any(|b| b.len() != sums_len(d)) {
        return None;
    }
    let w = bin_width();
    let centres = bin_centres();
    let tail_bins: Vec<usize> = (0..BINS).filter(|&i| centres[i].abs() > TAIL).collect();
    let mut out = Vec::new();
    for (a, name) in ["x", "y", "z"].into_iter().take(axes(d)).enumerate() {
        let o = a * (HEAD + BINS);
        if blocks.iter().map(|b| b[o]).sum::<f64>() <= 0.0 {
            return None;
        }
        let variance = stats::jackknife(blocks, |b| b[o + 1] / b[o]);
        let cumulant = stats::jackknife(blocks, |b| b[o + 2] * b[o] / (3.0 * b[o + 1] * b[o + 1]) - 1.0);
        let density: Vec<Estimate> =
            (0..BINS).map(|i| stats::jackknife(blocks, |b| b[o + HEAD + i] / (b[o] * w))).collect();
        let counts: Vec<f64> = (0..BINS).map(|i| blocks.iter().map(|b| b[o + HEAD + i]).sum()).collect();
        let tail = stats::jackknife(blocks, |b| tail_bins.iter().map(|&i| b[o + HEAD + i]).sum::<f64>() / b[o]);
        let (p, k) = (variance.mean, cumulant.mean);
        let binned = |f: &dyn Fn(f64) -> f64| -> Vec<f64> {
            centres.iter().map(|c| bin_mean(f, c - 0.5 * w, c + 0.5 * w)).collect()
        };
        let gauss = |x: f64| gaussian(x / p.sqrt()) / p.sqrt();
        let (g, gr, gc) = (binned(&gauss), binned(&|x| grad(p, x)), binned(&|x| gram_charlier(p, k, x)));
        out.push(Marginal {
            axis: name.to_string(),
            variance,
            cumulant,
            gaussian_distance: distance(&density, &counts, &g),
            grad_distance: distance(&density, &counts, &gr),
            gram_charlier_distance: distance(&density, &counts, &gc),
            tail,
            tail_gaussian: tail_of(gauss),
            tail_grad: tail_of(|x| grad(p, x)),
            tail_gram_charlier: tail_of(|x| gram_charlier(p, k, x)),
            density,
            counts,
            gaussian: g,
            grad: gr,
            gram_charlier: gc,
        });
    }
    Some(VelocityPdf { x: centres, axes: out })
}

impl VelocityPdf {
    /// The table written as `velocity_pdf.csv`: one row per axis and bin.
    pub fn csv(&self) -> String {
        let mut s = String::from("axis,x,density,stderr,counts,gaussian,grad,gram_charlier\n");
        for m in &self.axes {
            for (i, x) in self.x.iter().enumerate() {
                let d = m.density[i];
                s.push_str(&format!(
                    "{},{x:.2},{:e},{:e},{},{:e},{:e},{:e}\n",
                    m.axis, d.mean, d.stderr, m.counts[i], m.gaussian[i], m.grad[i], m.gram_charlier[i]
                ));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{self, Purpose, Sequence};

    /// ∫ x^k f(x) dx over [−20, 20].
    fn moment(f: impl Fn(f64) -> f64, k: i32) -> f64 {
        crate::pdf::simpson(|x| x.powi(k) * f(x), -20.0, 20.0, 40_000)
    }

    /// Both curves are normalised with variance P; Grad's fourth cumulant is
    /// −(P − 1)² in units of P² (the formula in the module docs), the
    /// Gram–Charlier form's the K it is given.
    #[test]
    fn the_curves_have_the_stated_moments() {
        for p in [0.63, 1.0, 1.67] {
            let g = |x| grad(p, x);
            assert!((moment(g, 0) - 1.0).abs() < 1e-10 && (moment(g, 2) - p).abs() < 1e-10);
            let k = moment(g, 4) / (3.0 * p * p) - 1.0;
            assert!((k + (p - 1.0).powi(2) / (p * p)).abs() < 1e-10, "{p}: {k}");
            let gc = |x| gram_charlier(p, 0.2, x);
            assert!((moment(gc, 0) - 1.0).abs() < 1e-10 && (moment(gc, 2) - p).abs() < 1e-10);
            assert!((moment(gc, 4) / (3.0 * p * p) - 1.2).abs() < 1e-10);
        }
        // The Gaussian's tail beyond 3: erfc(3/√2) = 0.0026998.
        assert!((tail_of(gaussian) - 0.0026998).abs() < 1e-7);
    }

    /// Gaussian velocities (Box–Muller from the run's RNG) give P = 1,
    /// K = 0 and a χ² per bin near 1 against the Gaussian within their
    /// errors; a velocity of the wrong scale would put P far from 1.
    #[test]
    fn gaussian_velocities_give_the_unit_gaussian() {
        let (n, blocks) = (4000, 16);
        let sums: Vec<Vec<f64>> = (0..blocks)
            .map(|b| {
                let mut total = vec![0.0; sums_len(Dimension::Three)];
                for s in 0..4 {
                    // Six normals per particle from its block's words, scaled and shifted.
                    let v: Vec<[f64; 3]> = (0..n as u32)
                        .map(|i| {
                            let w = Sequence::new(7, Purpose::InitVelocity, s, b, i).block(0);
                            let (a, c) = rng::normal_pair(w[0], w[1]);
                            [2.0 * a + 0.3, 2.0 * c + 0.3, 2.0 * rng::normal_pair(w[2], w[3]).0 + 0.3]
                        })
                        .collect();
                    total.iter_mut().zip(sample_sums(Dimension::Three, n, |i| v[i])).for_each(|(t, x)| *t += x);
                }
                total
            })
            .collect();
        let pdf = velocity_pdf(Dimension::Three, &sums).unwrap();
        assert_eq!(pdf.axes.len(), 3);
        for m in &pdf.axes {
            assert!((m.variance.mean - 1.0).abs() < 4.0 * m.variance.stderr + 1e-3, "{:?}", m.variance);
            assert!(m.cumulant.mean.abs() < 4.0 * m.cumulant.stderr, "{:?}", m.cumulant);
            assert!(
                m.gaussian_distance.chi2_per_dof < 1.6 && m.gaussian_distance.dof > 60,
                "{:?}",
                m.gaussian_distance
            );
            assert!((m.tail.mean - m.tail_gaussian).abs() < 4.0 * m.tail.stderr, "{:?} {}", m.tail, m.tail_gaussian);
        }
        // The three axes' P add up to d exactly (each sample's own T).
        let total: f64 = pdf.axes.iter().map(|m| m.variance.mean).sum();
        assert!((total - 3.0).abs() < 1e-12);
        // Disks have two axes.
        let v = |i: usize| [i as f64, -(i as f64), 0.0];
        assert_eq!(sample_sums(Dimension::Two, 10, v).len(), 2 * (HEAD + BINS));
    }
}
