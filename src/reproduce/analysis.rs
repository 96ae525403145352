//! The per-α analysis of the finished sizes: the reference fit E_h(N), ε of
//! each size, and the paper's fits of ⟨ε⟩⁻¹ and ψ.

use super::SweepSpec;
use super::size::SizeResult;
use crate::fit::{self, EnergyFit, FluctuationFit, Point};
use crate::stats::Estimate;
use crate::theory;
use serde::Serialize;

/// Per-α analysis of the finished sizes.
#[derive(Clone, Debug, Serialize)]
pub struct AlphaResult {
    pub alpha: f64,
    pub theory_critical_length: f64,
    /// (Nσ_E²)_h from the references.
    pub background: Estimate,
    /// ⟨ε⟩ per size (None for sizes left out).
    pub epsilon: Vec<(f64, Option<Estimate>)>,
    pub energy_fit: Option<EnergyFit>,
    pub fluctuation_fit: Option<FluctuationFit>,
    pub sizes: Vec<SizeResult>,
}

/// Fits and ε for one α from its finished sizes.
pub fn analyse(spec: &SweepSpec, alpha: f64, sizes: Vec<SizeResult>) -> AlphaResult {
    let nx = spec.nx();
    let lc_th = theory::critical_length(alpha);
    let refs: Vec<&SizeResult> =
        sizes.iter().filter(|s| !s.unstable && s.reference_energy_per_particle.stderr > 0.0).collect();
    // E_h(N) = E∞ + c/N over the references (weighted), or each size's own.
    let x: Vec<f64> = refs.iter().map(|s| 1.0 / s.particles as f64).collect();
    let y: Vec<f64> = refs.iter().map(|s| s.reference_energy_per_particle.mean).collect();
    let e: Vec<f64> = refs.iter().map(|s| s.reference_energy_per_particle.stderr).collect();
    let distinct = {
        let mut v = x.clone();
        v.dedup();
        v.len()
    };
    let eh_fit = (distinct >= 3).then(|| fit::Line::fit(&x, &y, &e)).flatten();
    let eh = |s: &SizeResult| -> Estimate {
        match &eh_fit {
            Some(l) => {
                let u = 1.0 / s.particles as f64;
                Estimate::new(l.a + l.b * u, (l.var_a + u * u * l.var_b + 2.0 * u * l.cov_ab).max(0.0).sqrt())
            }
            None => s.reference_energy_per_particle,
        }
    };
    let bg = {
        let (mut sw, mut swx) = (0.0, 0.0);
        for s in &refs {
            let w = 1.0 / s.reference_n_sigma_e2.stderr.powi(2);
            sw += w;
            swx += w * s.reference_n_sigma_e2.mean;
        }
        if sw > 0.0 { Estimate::new(swx / sw, sw.powf(-0.5)) } else { Estimate::new(f64::NAN, f64::NAN) }
    };
    let mut points = Vec::new();
    let mut eps_list = Vec::new();
    for s in &sizes {
        if s.unstable || !s.stationary {
            eps_list.push((s.length, None));
            continue;
        }
        let h = eh(s);
        let e_l = s.energy_per_particle;
        let eps = e_l.mean / h.mean - 1.0;
        let err = (1.0 + eps) * ((e_l.stderr / e_l.mean).powi(2) + (h.stderr / h.mean).powi(2)).sqrt();
        let eps = Estimate::new(eps, err);
        eps_list.push((s.length, Some(eps)));
        points.push(Point { length: s.length, epsilon: eps, sigma_e2: s.sigma_e2 });
    }
    let energy_fit = fit::energy_fit(&points, nx);
    let lc0 = energy_fit.as_ref().map_or(lc_th, |f| f.critical_length.mean);
    let fluctuation_fit = if bg.mean.is_finite() { fit::fluctuation_fit(&points, nx, bg, lc0) } else { None };
    AlphaResult {
        alpha,
        theory_critical_length: lc_th,
        background: bg,
        epsilon: eps_list,
        energy_fit,
        fluctuation_fit,
        sizes,
    }
}
