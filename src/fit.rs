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
//!
//! The pole is the leading term in δL. [`Shape`] names the other functions
//! of L a fit can use: the linear theory's shear mode whole (the pole times
//! 1 − δL/2 + … for ⟨ε⟩ and 1 + 3δL + … for σ_E², docs/method.md §6), and
//! the pole plus a fitted constant; both reduce to the pole as L → L_c.

use serde::{Deserialize, Serialize};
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

/// The function g(L) of L_x whose amplitude K a fit measures, y = K g(L) (+ C).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    /// The pole alone, g = [N_x (L_c − L)]^{−n}: the leading term in δL.
    #[default]
    Pole,
    /// The linear theory's k_min shear mode whole (docs/method.md §5, §6):
    /// with s = L_c²/(L_c² − L²) and N = N_x L, g = 2(s − 1)/N for n = 1 and
    /// 4(s² − 1)/N² for n = 2, which are the pole times 2L/(L_c + L)
    /// = 1 − δL/2 + O(δL²) and 4(2L_c² − L²)/(L_c + L)² = 1 + 3δL + O(δL²).
    Mode,
    /// The pole plus a constant C fitted beside K and L_c (one degree of
    /// freedom fewer): the first correction of an unknown form.
    PolePlusConstant,
}

impl Shape {
    pub fn is_pole(&self) -> bool {
        *self == Shape::Pole
    }

    /// Parameters of the fit: L_c, K and, for the pole plus a constant, C.
    pub fn parameters(&self) -> usize {
        if *self == Shape::PolePlusConstant { 3 } else { 2 }
    }

    /// g(L) at L_c for a pole of order n (1 or 2).
    pub fn g(&self, order: i32, nx: f64, lc: f64, l: f64) -> f64 {
        match (self, order) {
            (Shape::Pole | Shape::PolePlusConstant, _) => (nx * (lc - l)).powi(-order),
            (Shape::Mode, 1) => 2.0 * l / (nx * (lc * lc - l * l)),
            (Shape::Mode, 2) => 4.0 * (2.0 * lc * lc - l * l) / (nx * (lc * lc - l * l)).powi(2),
            (Shape::Mode, _) => unreachable!("the mode form has orders 1 and 2"),
        }
    }

    /// The name `--fit-shape` takes.
    pub fn name(&self) -> &'static str {
        match self {
            Shape::Pole => "pole",
            Shape::Mode => "mode",
            Shape::PolePlusConstant => "pole-plus-constant",
        }
    }
}

impl std::str::FromStr for Shape {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Shape> {
        [Shape::Pole, Shape::Mode, Shape::PolePlusConstant].into_iter().find(|x| x.name() == s).ok_or_else(|| {
            anyhow::anyhow!(
                "--fit-shape {s}: choose pole (the leading term), mode (the shear mode whole) or pole-plus-constant"
            )
        })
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
    /// No more points than parameters: no degree of freedom is left.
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
            FitFailure::TooFewPoints => "too few sizes in the fit window (a fit needs one more than its parameters)",
            FitFailure::NoPole => "no pole: the best fit has L_c at infinity",
            FitFailure::AtLargestSize => "the best fit puts L_c on the largest size",
            FitFailure::NegativeAmplitude => "the best amplitude is not positive",
        })
    }
}

/// A fitted y = K g(L) + C, g of [`Shape`] (the pole: [N_x (L_c − L)]^{−n}).
#[derive(Clone, Debug, Serialize)]
pub struct PoleFit {
    pub order: i32,
    pub shape: Shape,
    pub critical_length: f64,
    pub amplitude: f64,
    /// C (0 unless the shape is the pole plus a constant).
    pub constant: f64,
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

/// (χ², K, C) at a fixed L_c, in closed form: the model is linear in K (and
/// C). Without a constant K = Σ w y g / Σ w g²; with one, the 2 × 2 normal
/// equations of (K, C).
fn linear_at(
    points: &[(f64, f64, f64)],
    nx: f64,
    order: i32,
    shape: Shape,
    background: &Background,
    lc: f64,
) -> (f64, f64, f64) {
    let (mut syg, mut sgg, mut sg, mut sy, mut sw) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, &(l, v, e)) in points.iter().enumerate() {
        let g = shape.g(order, nx, lc, l);
        let w = 1.0 / (e * e);
        let y = v - background.at(i, lc);
        syg += w * y * g;
        sgg += w * g * g;
        sg += w * g;
        sy += w * y;
        sw += w;
    }
    let (k, c) = if shape == Shape::PolePlusConstant {
        let det = sgg * sw - sg * sg;
        ((sw * syg - sg * sy) / det, (sgg * sy - sg * syg) / det)
    } else {
        (syg / sgg, 0.0)
    };
    let chi2 = points
        .iter()
        .enumerate()
        .map(|(i, &(l, v, e))| ((v - background.at(i, lc) - k * shape.g(order, nx, lc, l) - c) / e).powi(2))
        .sum();
    (chi2, k, c)
}

/// Fits y = K g(L) (+ C) of `shape` to `points` (L, y, σ) after subtracting
/// `background` (module docs).
pub fn pole_fit(
    points: &[(f64, f64, f64)],
    nx: f64,
    order: i32,
    shape: Shape,
    background: &Background,
) -> Result<PoleFit, FitFailure> {
    if points.len() <= shape.parameters() {
        return Err(FitFailure::TooFewPoints);
    }
    let lmax = points.iter().map(|p| p.0).fold(f64::MIN, f64::max);
    let profile = |lc: f64| linear_at(points, nx, order, shape, background, lc);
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
    let (chi2, k, c) = profile(lc);
    if k.is_nan() || k <= 0.0 {
        return Err(FitFailure::NegativeAmplitude);
    }
    let dof = points.len() - shape.parameters();
    let p_value = ChiSquared::new(dof as f64).map_or(f64::NAN, |d| d.sf(chi2));
    Ok(PoleFit { order, shape, critical_length: lc, amplitude: k, constant: c, chi2, dof, p_value })
}

/// The amplitude of y = K g(L) (+ C) at a given L_c (one parameter fewer,
/// so `dof` = points − 1, or − 2 with a constant), e.g. σ_E²'s at the L_c of ⟨ε⟩.
pub fn pole_amplitude_at(
    points: &[(f64, f64, f64)],
    nx: f64,
    order: i32,
    shape: Shape,
    background: &Background,
    lc: f64,
) -> Result<PoleFit, FitFailure> {
    let dof = points.len() as i64 - shape.parameters() as i64 + 1;
    if dof < 1 {
        return Err(FitFailure::TooFewPoints);
    }
    if points.iter().any(|p| p.0 >= lc) {
        return Err(FitFailure::AtLargestSize);
    }
    let (chi2, k, c) = linear_at(points, nx, order, shape, background, lc);
    if k.is_nan() || k <= 0.0 {
        return Err(FitFailure::NegativeAmplitude);
    }
    let dof = dof as usize;
    let p_value = ChiSquared::new(dof as f64).map_or(f64::NAN, |d| d.sf(chi2));
    Ok(PoleFit { order, shape, critical_length: lc, amplitude: k, constant: c, chi2, dof, p_value })
}

impl PoleFit {
    /// The model at L (background not included).
    pub fn value(&self, nx: f64, l: f64) -> f64 {
        self.amplitude * self.shape.g(self.order, nx, self.critical_length, l) + self.constant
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
                let f = pole_fit(&pts, nx, order, Shape::Pole, &per).unwrap();
                assert!((f.critical_length - lc).abs() < 1e-7 * lc, "{f:?}");
                assert!((f.amplitude - k).abs() < 1e-5 * k, "{f:?}");
                assert!(f.chi2 < 1e-10 && f.dof == 3 && f.p_value > 0.999);
                // The paper's form subtracts bg/(N_x L_c): a different model,
                // exact only when the background vanishes.
                let paper = pole_fit(&pts, nx, order, Shape::Pole, &Background::AtCriticalLength(bg / nx)).unwrap();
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
        let f = pole_fit(&pts, nx, 2, Shape::Pole, &Background::None).unwrap();
        assert!((f.critical_length - lc).abs() < 0.03 * lc && (f.amplitude - k).abs() < 0.5 * k, "{f:?}");
        assert!(f.p_value > 0.01);
    }

    /// What a fit cannot say it says as a failure: too few points, no pole
    /// (flat data), a pole with a negative amplitude (falling data).
    #[test]
    fn pole_fit_failures_are_named() {
        let nx = 2500.0;
        let two = [(4.0, 1e-3, 1e-5), (4.1, 2e-3, 1e-5)];
        assert_eq!(pole_fit(&two, nx, 1, Shape::Pole, &Background::None).unwrap_err(), FitFailure::TooFewPoints);
        let flat: Vec<(f64, f64, f64)> = (0..5).map(|i| (4.0 + 0.05 * i as f64, 1e-3, 1e-5)).collect();
        assert_eq!(pole_fit(&flat, nx, 1, Shape::Pole, &Background::None).unwrap_err(), FitFailure::NoPole);
        let falling: Vec<(f64, f64, f64)> =
            (0..5).map(|i| (4.0 + 0.05 * i as f64, 1e-3 * (1.0 - 0.3 * i as f64), 1e-5)).collect();
        let e = pole_fit(&falling, nx, 1, Shape::Pole, &Background::None).unwrap_err();
        assert!(matches!(e, FitFailure::NegativeAmplitude | FitFailure::NoPole), "{e:?}");
    }

    /// The mode form is the pole near L_c, with the corrections the module
    /// docs name: 2L/(L_c + L) = 1 − δL/2 + … and 1 + 3δL + … .
    #[test]
    fn mode_shape_is_the_pole_with_its_first_corrections() {
        let (lc, nx) = (4.2, 2500.0);
        for (order, slope) in [(1, -0.5), (2, 3.0)] {
            for d in [1e-3, 1e-2] {
                let l = lc * (1.0 - d);
                let r = Shape::Mode.g(order, nx, lc, l) / Shape::Pole.g(order, nx, lc, l);
                assert!((r - 1.0 - slope * d).abs() < 3.0 * d * d, "order {order}, δL {d}: ratio {r}");
            }
        }
        // n = 1: 2(s − 1)/N with s = L_c²/(L_c² − L²), N = N_x L (§5's ⟨ε⟩ = 2 · 2(s − 1)/N).
        let l = 3.9;
        let s = lc * lc / (lc * lc - l * l);
        assert!((Shape::Mode.g(1, nx, lc, l) - 2.0 * (s - 1.0) / (nx * l)).abs() < 1e-15);
        assert!((Shape::Mode.g(2, nx, lc, l) - 4.0 * (s * s - 1.0) / (nx * l).powi(2)).abs() < 1e-18);
    }

    /// Exact points of the mode form and of a pole plus a constant give back
    /// their parameters with the shape that made them, with χ² = 0; the
    /// pole alone does not fit them exactly.
    #[test]
    fn other_shapes_recover_exact_points() {
        let (lc, nx): (f64, f64) = (5.7, 2500.0);
        let ratios = [0.88, 0.90, 0.93, 0.95, 0.97, 0.98];
        for (shape, c) in [(Shape::Mode, 0.0), (Shape::PolePlusConstant, -0.1)] {
            for (order, k) in [(1, 2.7), (2, 2.4)] {
                // A constant of a tenth of the farthest point's pole.
                let c = c * k * Shape::Pole.g(order, nx, lc, ratios[0] * lc);
                let pts: Vec<(f64, f64, f64)> = ratios
                    .iter()
                    .map(|r| {
                        let l = r * lc;
                        let y = k * shape.g(order, nx, lc, l) + c;
                        (l, y, 0.01 * y)
                    })
                    .collect();
                let f = pole_fit(&pts, nx, order, shape, &Background::None).unwrap();
                assert!((f.critical_length - lc).abs() < 1e-7 * lc, "{f:?}");
                assert!((f.amplitude - k).abs() < 1e-5 * k, "{f:?}");
                assert!((f.constant - c).abs() < 1e-5 * c.abs().max(1e-12), "{f:?}");
                assert!(f.chi2 < 1e-10 && f.dof == ratios.len() - shape.parameters(), "{f:?}");
                let pole = pole_fit(&pts, nx, order, Shape::Pole, &Background::None).unwrap();
                assert!(pole.chi2 > 1.0, "the pole fits a {shape:?} exactly: {pole:?}");
                let at = pole_amplitude_at(&pts, nx, order, shape, &Background::None, lc).unwrap();
                assert!((at.amplitude - k).abs() < 1e-9 * k && at.dof == f.dof + 1, "{at:?}");
            }
        }
        let three = [(4.0, 1e-3, 1e-5), (4.1, 2e-3, 1e-5), (4.15, 4e-3, 1e-5)];
        let e = pole_fit(&three, nx, 1, Shape::PolePlusConstant, &Background::None).unwrap_err();
        assert_eq!(e, FitFailure::TooFewPoints);
        assert!("pole-plus-constant".parse::<Shape>().unwrap() == Shape::PolePlusConstant);
        assert!("poles".parse::<Shape>().unwrap_err().to_string().contains("--fit-shape poles"));
    }
}
