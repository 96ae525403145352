//! The paper's Table 1 (Brey and Ruiz-Montero), to print beside ours.

use serde::Serialize;

/// A row of the paper's Table 1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PaperRow {
    pub alpha: f64,
    /// L_c of first-Sonine theory.
    pub critical_length_theory: f64,
    /// L_c from the fit of ⟨ε⟩⁻¹.
    pub critical_length_energy: f64,
    /// L_c from the fit of ψ.
    pub critical_length_fluctuations: f64,
    /// L_c N_x A_ε (theory: 2).
    pub lc_nx_a_epsilon: f64,
    /// (A_σ N_x L_c)² (theory: 2).
    pub a_sigma_nx_lc_squared: f64,
}

const fn row(alpha: f64, th: f64, le: f64, lf: f64, ae: f64, asig: f64) -> PaperRow {
    PaperRow {
        alpha,
        critical_length_theory: th,
        critical_length_energy: le,
        critical_length_fluctuations: lf,
        lc_nx_a_epsilon: ae,
        a_sigma_nx_lc_squared: asig,
    }
}

/// The paper's Table 1.
pub const PAPER_TABLE1: [PaperRow; 5] = [
    row(0.95, 7.86, 7.93, 7.91, 2.66, 2.08),
    row(0.90, 5.70, 5.71, 5.71, 2.72, 2.78),
    row(0.85, 4.77, 4.75, 4.75, 2.82, 2.43),
    row(0.80, 4.23, 4.19, 4.19, 2.85, 2.68),
    row(0.75, 3.88, 3.82, 3.82, 3.35, 2.88),
];

/// The paper's row for α, if it has one.
pub fn paper_row(alpha: f64) -> Option<&'static PaperRow> {
    PAPER_TABLE1.iter().find(|p| (p.alpha - alpha).abs() < 1e-9)
}
