//! What a sweep writes: per α the analysis, sizes.csv and figures; for the
//! sweep Table 1 (Markdown and JSON) and Figures 1–4.

use super::analysis::AlphaResult;
use super::analysis::SweepFit;
use super::paper::{PaperRow, paper_row};
use super::size::SizeResult;
use crate::dimension::Dimension;
use crate::files::{write_atomic, write_csv};
use crate::fit::{PoleFit, Shape as FitShape};
use crate::plot::{self, Figure};
use crate::stats::Estimate;
use serde::Serialize;
use std::path::Path;

/// The figures of one α: ⟨ε⟩⁻¹ and ψ against L_x, each with the curve its
/// fit implies (for the pole straight lines: 1/⟨ε⟩ = N_x (L_c − L)/K;
/// ψ = (L_c − L)[N_x (Nσ_E²)_h/(L_c K)]^{1/2}).
fn figures(dir: &Path, a: &AlphaResult) -> anyhow::Result<()> {
    let nx = a.nx;
    let lc_label = format!("first-Sonine L_c = {:.2} ℓ₀", a.theory_critical_length);
    // The fit's legend gives the L_c it measures (the curve's zero).
    let fit_label = |f: &SweepFit| match f.critical_length {
        Some(lc) => format!("{} fit: L_c = {:.3} ± {:.3} ℓ₀", a.fit_shape.name(), lc.mean, lc.stderr),
        None => String::new(),
    };
    // The model from the smallest size to L_c (a straight line for the pole).
    let l0 = a.sizes.iter().map(|s| s.length).fold(f64::MAX, f64::min);
    let curve = |f: &PoleFit, y: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
        let n = if a.fit_shape == FitShape::Pole { 1 } else { 60 };
        let lc = f.critical_length;
        let mut c: Vec<(f64, f64)> = (0..n).map(|i| l0 + (lc - l0) * i as f64 / n as f64).map(|l| (l, y(l))).collect();
        c.push((lc, 0.0));
        c
    };
    let e_label = fit_label(&a.energy_fit);
    let mut fig = Figure {
        title: &format!("⟨ε⟩⁻¹ against L_x, α = {}", a.alpha),
        x_label: "L_x / ℓ₀",
        y_label: "1/⟨ε⟩",
        used: Vec::new(),
        other: Vec::new(),
        curve: a.energy_fit.fit.as_ref().map(|f| (curve(f, &|l| 1.0 / f.value(nx, l)), e_label.as_str())),
        marker: Some((a.theory_critical_length, &lc_label)),
    };
    for (l, e) in &a.epsilon {
        if let Some(e) = e
            && e.mean > 0.0
        {
            let p = (*l, 1.0 / e.mean, e.stderr / (e.mean * e.mean));
            if a.energy_fit.lengths.contains(l) { fig.used.push(p) } else { fig.other.push(p) }
        }
    }
    plot::write(&dir.join("fig-epsilon"), &fig)?;
    if let Some(f) = &a.fluctuation_fit.fit {
        let psi_label = fit_label(&a.fluctuation_fit);
        let bg = a.background.mean;
        let psi = |l: f64| (nx * f.critical_length * f.value(nx, l) / bg).powf(-0.5);
        let mut fig = Figure {
            title: &format!("ψ against L_x, α = {}", a.alpha),
            x_label: "L_x / ℓ₀",
            y_label: "ψ = [N_x L_c (σ_E² − (Nσ_E²)_h/N)/(Nσ_E²)_h]^(−1/2)",
            used: Vec::new(),
            other: Vec::new(),
            curve: Some((curve(f, &psi), psi_label.as_str())),
            marker: Some((a.theory_critical_length, &lc_label)),
        };
        for (l, p) in &a.psi {
            if let Some(p) = p {
                let pt = (*l, p.mean, p.stderr);
                if a.fluctuation_fit.lengths.contains(l) { fig.used.push(pt) } else { fig.other.push(pt) }
            }
        }
        plot::write(&dir.join("fig-psi"), &fig)?;
    }
    Ok(())
}

fn fmt(e: Option<Estimate>) -> String {
    match e {
        Some(e) if e.mean.is_finite() => format!("{e}"),
        _ => "—".into(),
    }
}

/// A fitted column's cell: value ± bootstrap error (paper) [sizes, the
/// fit's χ² p-value, flag].
fn cell(value: Option<Estimate>, paper: String, f: &SweepFit) -> String {
    let flag = if f.flagged() { "; ⚠ flagged" } else { "" };
    let p = f.fit.as_ref().map_or(String::new(), |x| format!(", p {:.2}", x.p_value));
    format!("{} ({paper}) [{} sizes{p}{flag}]", fmt(value), f.ratios.len())
}

/// The paper's row for this result: the paper is about spheres.
fn paper_of(a: &AlphaResult) -> Option<&'static PaperRow> {
    if a.dimension == Dimension::Three { paper_row(a.alpha) } else { None }
}

/// table1.md: per α the fitted columns with the paper's value in
/// parentheses and, in brackets, the number of sizes each fit used, its χ²
/// p-value and a mark where it is flagged; the flags are spelled out below
/// the table.
pub fn table_markdown(results: &[AlphaResult]) -> String {
    let mut s = String::from(
        "| α | L_c theory | L_c from ⟨ε⟩ (paper) | L_c from σ_E (paper) | L_c N_x A_ε (paper) | (A_σ N_x L_c)² (paper) |\n|---|---|---|---|---|---|\n",
    );
    let (mut notes, mut checks) = (Vec::new(), Vec::new());
    for a in results {
        let paper = paper_of(a);
        let pp = |f: fn(&PaperRow) -> f64| paper.map_or("—".into(), |p| format!("{:.2}", f(p)));
        let (ef, ff) = (&a.energy_fit, &a.fluctuation_fit);
        s.push_str(&format!(
            "| {} | {:.2} | {} | {} | {} | {} |\n",
            a.alpha,
            a.theory_critical_length,
            cell(ef.critical_length, pp(|p| p.critical_length_energy), ef),
            cell(ff.critical_length, pp(|p| p.critical_length_fluctuations), ff),
            cell(ef.amplitude, pp(|p| p.lc_nx_a_epsilon), ef),
            cell(ff.amplitude, pp(|p| p.a_sigma_nx_lc_squared), ff),
        ));
        for (name, f) in [("energy fit", ef), ("fluctuation fit", ff)] {
            for flag in &f.flags {
                notes.push(format!("- α = {}, {name}: {flag}", a.alpha));
            }
        }
        let (fc, fp) = (&a.fluctuation_fit_common, &a.fluctuation_fit_paper);
        let p = |f: &SweepFit| f.fit.as_ref().map_or("—".into(), |x| format!("{:.2}", x.p_value));
        checks.push(format!(
            "- α = {}: (A_σ N_x L_c)² at the L_c of ⟨ε⟩ {} (χ² p = {}); with the paper's N ≈ N_x L_c in the background {}, L_c {}",
            a.alpha,
            fmt(fc.amplitude),
            p(fc),
            fmt(fp.amplitude),
            fmt(fp.critical_length)
        ));
    }
    let predicts = match results.first().map(|a| a.dimension) {
        Some(Dimension::Two) => {
            "The theory of hard disks (docs/method.md §11) predicts 1.5 for L_c N_x A_ε and 2.25 for (A_σ N_x L_c)²; the paper's values are for spheres and are not shown."
        }
        _ => "Theory predicts 2 for both amplitude columns.",
    };
    let shape = match results.first().map(|a| a.fit_shape) {
        Some(FitShape::Mode) => {
            " The fitted function is the linear theory's shear mode whole (fit shape mode, docs/method.md §6)."
        }
        Some(FitShape::PolePlusConstant) => {
            " The fitted function is the pole plus a constant (fit shape pole-plus-constant)."
        }
        _ => "",
    };
    s.push_str(&format!(
        "\nErrors: standard deviation of a parametric bootstrap through the whole analysis. \
         Fits use the stable sizes with L_x/L_c(theory) ≥ the fit window (analysis.json: fit_from).{shape} \
         {predicts}\n"
    ));
    s.push_str("\nCross-checks:\n");
    for c in checks {
        s.push_str(&c);
        s.push('\n');
    }
    if !notes.is_empty() {
        s.push_str("\nFlagged fits:\n");
        for n in notes {
            s.push_str(&n);
            s.push('\n');
        }
    }
    s
}

/// One row of `alpha-*/sizes.csv`.
#[derive(Serialize)]
struct SizeRow {
    ratio: f64,
    length: f64,
    particles: u32,
    trajectories: u32,
    stationary: bool,
    unstable: bool,
    energy_per_particle: f64,
    energy_stderr: f64,
    reference_energy: f64,
    reference_stderr: f64,
    epsilon: f64,
    epsilon_stderr: f64,
    sigma_e2: f64,
    sigma_e2_stderr: f64,
    reference_n_sigma_e2: f64,
    reference_n_sigma_e2_stderr: f64,
    mode1_power: f64,
    mode1_stderr: f64,
    mode_growth_ratio: f64,
    energy_drift_z: f64,
    wall_seconds: f64,
}

/// The outputs of one α in `dir`: analysis.json, sizes.csv, the figures, and
/// (for α = 0.9 and 0.8) their copies as the paper's Figures 1–4 in `out`.
pub fn write_alpha(dir: &Path, out: &Path, a: &AlphaResult) -> anyhow::Result<()> {
    write_atomic(&dir.join("analysis.json"), serde_json::to_string_pretty(a)?.as_bytes())?;
    let rows = a.sizes.iter().zip(&a.epsilon).map(|(s, (_, e))| {
        let e = e.unwrap_or(Estimate::new(f64::NAN, f64::NAN));
        SizeRow {
            ratio: s.ratio,
            length: s.length,
            particles: s.particles,
            trajectories: s.trajectories,
            stationary: s.stationary,
            unstable: s.unstable,
            energy_per_particle: s.energy_per_particle.mean,
            energy_stderr: s.energy_per_particle.stderr,
            reference_energy: s.reference_energy_per_particle.mean,
            reference_stderr: s.reference_energy_per_particle.stderr,
            epsilon: e.mean,
            epsilon_stderr: e.stderr,
            sigma_e2: s.sigma_e2.mean,
            sigma_e2_stderr: s.sigma_e2.stderr,
            reference_n_sigma_e2: s.reference_n_sigma_e2.mean,
            reference_n_sigma_e2_stderr: s.reference_n_sigma_e2.stderr,
            mode1_power: s.mode1_power.mean,
            mode1_stderr: s.mode1_power.stderr,
            mode_growth_ratio: s.mode_growth_ratio,
            energy_drift_z: s.energy_drift_z,
            wall_seconds: s.wall_seconds,
        }
    });
    write_csv(&dir.join("sizes.csv"), rows)?;
    write_energy_pdf(dir, a)?;
    let near: Vec<(String, &crate::pdf::EnergyPdf)> = stable_pdfs(a)
        .iter()
        .rev()
        .take(3)
        .rev()
        .map(|(s, p)| (format!("L_x/L_c = {:.3}", s.ratio), *p))
        .chain(
            a.sizes
                .iter()
                .rev()
                .find(|s| !s.unstable)
                .and_then(|s| s.reference_energy_pdf.as_ref())
                .map(|p| ("homogeneous reference".to_string(), p)),
        )
        .collect();
    figure5(&dir.join("figure5"), &format!("Scaled energy distribution near L_c, α = {}", a.alpha), &near)?;
    figure5_moments(&dir.join("figure5-moments"), a)?;
    figures(dir, a)?;
    for (alpha_fig, eps_name, psi_name) in [(0.9, "figure1", "figure3"), (0.8, "figure2", "figure4")] {
        if (a.alpha - alpha_fig).abs() < 1e-9 {
            for ext in ["svg", "png"] {
                for (from, to) in [("fig-epsilon", eps_name), ("fig-psi", psi_name)] {
                    // A figure without its fit (too few sizes) is not drawn.
                    if !dir.join(format!("{from}.{ext}")).exists() {
                        continue;
                    }
                    std::fs::copy(dir.join(format!("{from}.{ext}")), out.join(format!("{to}.{ext}")))
                        .map_err(|e| anyhow::anyhow!("cannot copy {from}.{ext} to {to}.{ext}: {e}"))?;
                }
            }
        }
    }
    Ok(())
}

/// The stable sizes' scaled energy distributions, nearest L_c last.
fn stable_pdfs(a: &AlphaResult) -> Vec<(&SizeResult, &crate::pdf::EnergyPdf)> {
    a.sizes
        .iter()
        .filter(|s| !s.unstable && s.stationary)
        .filter_map(|s| s.energy_pdf.as_ref().map(|p| (s, p)))
        .collect()
}

/// `energy-pdf.csv`: per bin y, the BHP and Gaussian curves (bin means),
/// the density and error of every stable size (`r<L_x/L_c>`) and of the
/// reference of the size nearest L_c; `energy-moments.csv`: skewness,
/// excess kurtosis and the χ²/dof distances per size.
fn write_energy_pdf(dir: &Path, a: &AlphaResult) -> anyhow::Result<()> {
    use crate::pdf;
    let sizes = stable_pdfs(a);
    let Some((near, _)) = sizes.last() else { return Ok(()) };
    let mut header = vec!["y".to_string(), "bhp".into(), "gaussian".into()];
    let mut columns: Vec<Vec<f64>> =
        vec![pdf::bin_centres(), pdf::binned(|y| pdf::Bhp::new().density(y)), pdf::binned(pdf::gaussian)];
    let mut add = |name: String, p: &pdf::EnergyPdf| {
        header.push(name.clone());
        header.push(format!("{name}_stderr"));
        columns.push(p.density.iter().map(|d| d.mean).collect());
        columns.push(p.density.iter().map(|d| d.stderr).collect());
    };
    for (s, p) in &sizes {
        add(format!("r{:.3}", s.ratio), p);
    }
    if let Some(p) = &near.reference_energy_pdf {
        add(format!("reference_r{:.3}", near.ratio), p);
    }
    let rows: Vec<Vec<String>> =
        (0..pdf::PDF_BINS).map(|i| columns.iter().map(|c| format!("{}", c[i])).collect()).collect();
    crate::files::write_csv_records(&dir.join("energy-pdf.csv"), &header, &rows)?;
    let mut rows = Vec::new();
    for (s, p, which) in sizes
        .iter()
        .map(|(s, p)| (*s, *p, "layered"))
        .chain(near.reference_energy_pdf.as_ref().map(|p| (*near, p, "reference")))
    {
        rows.push(vec![
            which.to_string(),
            format!("{}", s.ratio),
            format!("{}", s.length),
            format!("{}", p.samples),
            format!("{}", p.skewness.mean),
            format!("{}", p.skewness.stderr),
            format!("{}", p.excess_kurtosis.mean),
            format!("{}", p.excess_kurtosis.stderr),
            format!("{}", p.gaussian.chi2_per_dof),
            format!("{}", p.bhp.chi2_per_dof),
            format!("{}", p.bhp_mirrored.chi2_per_dof),
            format!("{}", p.gaussian.dof),
        ]);
    }
    let header: Vec<String> = [
        "run",
        "ratio",
        "length",
        "samples",
        "skewness",
        "skewness_stderr",
        "excess_kurtosis",
        "excess_kurtosis_stderr",
        "chi2_gaussian",
        "chi2_bhp",
        "chi2_bhp_mirrored",
        "bins",
    ]
    .map(String::from)
    .to_vec();
    crate::files::write_csv_records(&dir.join("energy-moments.csv"), &header, &rows)
}

/// The panel of Figure 5: skewness and excess kurtosis of the stable sizes'
/// scaled energy distributions against L_x/L_c, beside the Gaussian's (0)
/// and the BHP form's (skewness ∓0.89, excess kurtosis 1.18).
fn figure5_moments(stem: &Path, a: &AlphaResult) -> anyhow::Result<()> {
    use crate::pdf::Bhp;
    let sizes = stable_pdfs(a);
    let series = |f: fn(&crate::pdf::EnergyPdf) -> Estimate| -> Vec<plot::PointWithError> {
        sizes.iter().map(|(s, p)| (s.ratio, f(p).mean, f(p).stderr)).collect()
    };
    let bhp = Bhp::new();
    let fig = plot::Points {
        title: &format!("Shape of the scaled energy distribution, α = {}", a.alpha),
        x_label: "L_x/L_c",
        y_label: "skewness, excess kurtosis",
        series: vec![
            ("skewness".to_string(), series(|p| p.skewness)),
            ("excess kurtosis".to_string(), series(|p| p.excess_kurtosis)),
        ],
        lines: vec![
            (format!("BHP skewness −{:.2}", -bhp.skewness()), bhp.skewness()),
            (format!("mirrored BHP skewness +{:.2}", -bhp.skewness()), -bhp.skewness()),
            ("Gaussian: 0".to_string(), 0.0),
            (format!("BHP excess kurtosis {:.2}", bhp.excess_kurtosis()), bhp.excess_kurtosis()),
        ],
    };
    plot::write_points(stem, &fig)
}

/// Figure 5 of `sizes`: the scaled energy distributions (as (label, pdf)),
/// with the BHP curve, its mirror image and the Gaussian, on a logarithmic axis.
fn figure5(stem: &Path, title: &str, sizes: &[(String, &crate::pdf::EnergyPdf)]) -> anyhow::Result<()> {
    use crate::pdf;
    let fine: Vec<f64> = (0..=400).map(|i| -pdf::PDF_RANGE + i as f64 * 2.0 * pdf::PDF_RANGE / 400.0).collect();
    let bhp = pdf::Bhp::new();
    let fig = plot::Densities {
        title,
        x_label: "y = (E − ⟨E⟩)/σ_E",
        y_label: "P(y)",
        measured: sizes
            .iter()
            .map(|(name, p)| (name.clone(), p.y.iter().zip(&p.density).map(|(y, d)| (*y, d.mean, d.stderr)).collect()))
            .collect(),
        curves: vec![
            ("BHP, a = π/2".to_string(), fine.iter().map(|y| (*y, bhp.density(*y))).collect()),
            ("BHP mirrored, y → −y".to_string(), fine.iter().map(|y| (*y, bhp.density(-*y))).collect()),
            ("Gaussian".to_string(), fine.iter().map(|y| (*y, pdf::gaussian(*y))).collect()),
        ],
        floor: 1e-5,
    };
    plot::write_densities(stem, &fig)
}

/// One fitted column of table1.json: the value, the sizes its fit used
/// and its flags.
#[derive(Serialize)]
struct Column {
    value: Option<Estimate>,
    /// L_x/L_c(theory) of the sizes the fit used.
    sizes: Vec<f64>,
    flagged: bool,
    flags: Vec<String>,
}

impl Column {
    fn of(value: Option<Estimate>, f: &SweepFit) -> Column {
        Column { value, sizes: f.ratios.clone(), flagged: f.flagged(), flags: f.flags.clone() }
    }
}

/// One row of table1.json: our fits beside the paper's.
#[derive(Serialize)]
struct Table1Row<'a> {
    alpha: f64,
    theory_critical_length: f64,
    fit_from: f64,
    fit_shape: FitShape,
    critical_length_energy: Column,
    critical_length_fluctuations: Column,
    lc_nx_a_epsilon: Column,
    a_sigma_nx_lc_squared: Column,
    /// (A_σ N_x L_c)² and L_c with the paper's N ≈ N_x L_c in the background.
    a_sigma_nx_lc_squared_paper_form: Column,
    critical_length_fluctuations_paper_form: Column,
    /// (A_σ N_x L_c)² at the L_c of the energy fit.
    a_sigma_nx_lc_squared_at_energy_lc: Column,
    background_n_sigma_e2: Estimate,
    /// The scaled energy distribution of the stable size nearest L_c: its
    /// L_x/L_c, skewness, and χ²/dof against BHP and the Gaussian.
    pdf_nearest_ratio: Option<f64>,
    pdf_skewness: Option<Estimate>,
    pdf_chi2_bhp: Option<f64>,
    pdf_chi2_bhp_mirrored: Option<f64>,
    pdf_chi2_gaussian: Option<f64>,
    paper: Option<&'a PaperRow>,
}

/// table1.md and table1.json in `out`, and the combined Figure 5: the
/// stable size nearest L_c of every α.
pub fn write_table1(out: &Path, results: &[AlphaResult]) -> anyhow::Result<()> {
    let near: Vec<(String, &crate::pdf::EnergyPdf)> = results
        .iter()
        .filter_map(|a| stable_pdfs(a).last().map(|(s, p)| (format!("α = {}, L_x/L_c = {:.3}", a.alpha, s.ratio), *p)))
        .collect();
    figure5(&out.join("figure5"), "Scaled energy distribution, the size nearest L_c", &near)?;
    write_atomic(&out.join("table1.md"), table_markdown(results).as_bytes())?;
    let rows: Vec<Table1Row> = results
        .iter()
        .map(|a| {
            let (ef, ff, fp) = (&a.energy_fit, &a.fluctuation_fit, &a.fluctuation_fit_paper);
            let near = stable_pdfs(a).last().copied();
            Table1Row {
                alpha: a.alpha,
                theory_critical_length: a.theory_critical_length,
                fit_from: a.fit_from,
                fit_shape: a.fit_shape,
                critical_length_energy: Column::of(ef.critical_length, ef),
                critical_length_fluctuations: Column::of(ff.critical_length, ff),
                lc_nx_a_epsilon: Column::of(ef.amplitude, ef),
                a_sigma_nx_lc_squared: Column::of(ff.amplitude, ff),
                a_sigma_nx_lc_squared_paper_form: Column::of(fp.amplitude, fp),
                critical_length_fluctuations_paper_form: Column::of(fp.critical_length, fp),
                a_sigma_nx_lc_squared_at_energy_lc: Column::of(
                    a.fluctuation_fit_common.amplitude,
                    &a.fluctuation_fit_common,
                ),
                background_n_sigma_e2: a.background,
                pdf_nearest_ratio: near.map(|(s, _)| s.ratio),
                pdf_skewness: near.map(|(_, p)| p.skewness),
                pdf_chi2_bhp: near.map(|(_, p)| p.bhp.chi2_per_dof),
                pdf_chi2_bhp_mirrored: near.map(|(_, p)| p.bhp_mirrored.chi2_per_dof),
                pdf_chi2_gaussian: near.map(|(_, p)| p.gaussian.chi2_per_dof),
                paper: paper_of(a),
            }
        })
        .collect();
    amplitudes(&out.join("amplitudes"), results)?;
    write_atomic(&out.join("table1.json"), serde_json::to_string_pretty(&rows)?.as_bytes())
}

/// Both amplitude columns against α: ours with their errors, the paper's
/// (spheres only) and the theory's values, 2 and 2 (disks: 3/2 and 9/4).
fn amplitudes(stem: &Path, results: &[AlphaResult]) -> anyhow::Result<()> {
    let ours = |f: fn(&AlphaResult) -> &SweepFit| -> Vec<plot::PointWithError> {
        results.iter().filter_map(|a| f(a).amplitude.map(|e| (a.alpha, e.mean, e.stderr))).collect()
    };
    let paper = |f: fn(&PaperRow) -> f64| -> Vec<plot::PointWithError> {
        results.iter().filter_map(|a| paper_of(a).map(|p| (a.alpha, f(p), 0.0))).collect()
    };
    let shape = results.first().map_or("pole", |a| a.fit_shape.name());
    let mut series = vec![
        (format!("L_c N_x A_ε, ours ({shape} fit)"), ours(|a| &a.energy_fit)),
        (format!("(A_σ N_x L_c)², ours ({shape} fit)"), ours(|a| &a.fluctuation_fit)),
    ];
    let lines = match results.first().map(|a| a.dimension) {
        Some(Dimension::Two) => {
            vec![("theory, L_c N_x A_ε: 3/2".into(), 1.5), ("theory, (A_σ N_x L_c)²: 9/4".into(), 2.25)]
        }
        _ => {
            series.push(("L_c N_x A_ε, paper".into(), paper(|p| p.lc_nx_a_epsilon)));
            series.push(("(A_σ N_x L_c)², paper".into(), paper(|p| p.a_sigma_nx_lc_squared)));
            vec![("theory: 2 (both)".into(), 2.0)]
        }
    };
    plot::write_points(
        stem,
        &plot::Points { title: "Table 1's amplitudes against α", x_label: "α", y_label: "amplitude", series, lines },
    )
}
