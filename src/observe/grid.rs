//! Observables of the clustering instability in a box (docs/method.md §10),
//! from each sample's cell sums (count n_c, momentum P_c of cell c, centre
//! x_c; N̄_c = N/M the mean occupancy of the M cells):
//!
//! - mode powers at the wave vectors k = 2πn/L_a ê_a of every axis a the
//!   grid resolves (n_a > 1 cells; n = 1..`observe.modes`, at most n_a/2):
//!   the density (heat) mode S_ρ(k) = |Σ_c n_c e^{−ik·x_c}|²/N and the
//!   velocity modes S_b(k) = |Σ_c P_b,c e^{−ik·x_c}|²/N for the d momentum
//!   components b = x, y (, z) (b = a longitudinal, the other d − 1
//!   transverse: the shear modes; disks have no z component). An
//!   elastic gas of independent particles has ⟨S_ρ⟩ = 1 and ⟨S_b⟩ = T;
//! - the flow's share of the kinetic energy, Σ_c |P_c|²/(2 M_c) / E;
//! - the enstrophy ½⟨|∇ × u|²⟩ over the cells, u_c = P_c/M_c, by central
//!   differences on the periodic grid (an axis of one or two cells
//!   contributes no derivative);
//! - the variance of the cell density, ⟨(n_c/N̄_c − 1)²⟩ over the cells, and
//!   the largest cluster: the share of the cells in the largest set of
//!   face-connected (periodic) cells with n_c > 2 N̄_c;
//! - a mixture (docs/method.md §12; P_c = Σ m v and u_c = P_c/M_c, M_c the
//!   cell's mass): the first species' segregation index [`segregation`] and
//!   its fraction in the dense cells (n_c > 2 N̄_c).
//!
//! Each is a time average over the sampling window with its jackknife error
//! (the block sums), and the mode powers are kept per sample for their growth
//! rates: the slope of ln S against time, fitted per trajectory, mean and
//! error over the trajectories (a lone trajectory: the fit's own error).

use super::block::BlockSums;
use crate::domain::BoxGrid;
use crate::engine::TrajSample;
use crate::scene::{Representation, Setup};
use crate::stats::{self, Estimate};
use serde::{Deserialize, Serialize};

/// What a mode power is of: the density, or one component of the momentum
/// (the first 1 + d: disks have no `uz`).
pub const FIELDS: [&str; 4] = ["density", "ux", "uy", "uz"];

/// One sampled wave vector: 2πn/L_a along axis a.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridMode {
    /// 0, 1, 2 for x, y, z.
    pub axis: usize,
    pub n: u32,
    pub k: f64,
}

impl GridMode {
    /// "x1", "y2", …: the axis and the harmonic.
    pub fn name(&self) -> String {
        format!("{}{}", ["x", "y", "z"][self.axis], self.n)
    }

    /// What the power of field f (index into [`FIELDS`]) of this mode is:
    /// "density", "longitudinal" or "transverse".
    pub fn kind(&self, f: usize) -> &'static str {
        match f {
            0 => "density",
            f if f - 1 == self.axis => "longitudinal",
            _ => "transverse",
        }
    }
}

/// The cell sums of the ensemble's first trajectory at one sample
/// (`observe.fields_every`; written out by [`crate::snapshot`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldSnapshot {
    pub step: u64,
    pub time: f64,
    pub cells: Vec<crate::engine::CellSums>,
    /// A mixture's particles of each species per cell (cells × K; empty for one component).
    pub species: Vec<f64>,
    /// A sheared box's Σ c_a c_b per cell about the cell's mean (empty otherwise).
    #[serde(default)]
    pub stress: Vec<[f64; 6]>,
}

/// One trajectory's grid observables at one sample.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GridPoint {
    /// Per mode, the 1 + d powers of [`FIELDS`].
    pub powers: Vec<f64>,
    pub flow_fraction: f64,
    pub enstrophy: f64,
    pub density_variance: f64,
    pub largest_cluster: f64,
    /// A mixture: the first species' segregation index ([`segregation`]).
    pub segregation: f64,
    /// A mixture: the first species' particles, and all particles, in the dense cells.
    pub dense_first_species: f64,
    pub dense_particles: f64,
}

/// A mode power's time average and growth rate, beside the theory.
#[derive(Clone, Debug, Serialize)]
pub struct GridModeResult {
    /// "x1" …
    pub mode: String,
    pub axis: usize,
    pub n: u32,
    pub k: f64,
    /// "density", "ux", "uy", "uz".
    pub field: &'static str,
    /// "density", "longitudinal", "transverse".
    pub kind: &'static str,
    /// ⟨S⟩ over the sampling window.
    pub power: Estimate,
    /// Linear fluctuating hydrodynamics where it is derived (docs/method.md
    /// §10): a stable shear mode's T_h/(1 − (k_c/k)²) in the steady
    /// representation, T (or 1 for the density) in an elastic gas.
    pub theory_power: Option<f64>,
    /// d ln S/ds over the sampling window.
    pub growth_rate: Estimate,
    /// An unstable shear mode's 2λ⊥(k) = ζ*(1 − (k/k_c)²) in the steady
    /// representation (a stable mode's power is stationary).
    pub theory_growth_rate: Option<f64>,
}

/// The sampled modes of a box and what the cluster statistics need.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Grid {
    grid: Option<BoxGrid>,
    pub modes: Vec<GridMode>,
    /// 1 + d: the powers per mode (density and the d momentum components).
    pub fields: usize,
    /// cos and sin of k·x_c per mode and cell.
    phases: Vec<Vec<(f64, f64)>>,
}

impl Grid {
    /// The grid observables of a box (none for other domains).
    pub fn new(s: &Setup) -> Self {
        let Some(g) = s.domain.grid().copied() else { return Grid::default() };
        let modes: Vec<GridMode> = (0..3)
            .filter(|&a| g.cells[a] > 1)
            .flat_map(|a| {
                (1..=s.observation.modes.min(g.cells[a] / 2)).map(move |n| GridMode {
                    axis: a,
                    n,
                    k: std::f64::consts::TAU * n as f64 / g.length[a],
                })
            })
            .collect();
        let phases = modes
            .iter()
            .map(|m| {
                (0..g.count())
                    .map(|c| {
                        let x = s.domain.cell_centre(c)[m.axis];
                        ((m.k * x).cos(), (m.k * x).sin())
                    })
                    .collect()
            })
            .collect();
        Grid { grid: Some(g), modes, fields: 1 + s.physics.dimension.count(), phases }
    }

    /// The names of the powers per mode ([`FIELDS`] up to 1 + d).
    pub fn field_names(&self) -> &'static [&'static str] {
        &FIELDS[..self.fields]
    }

    /// Whether there is a grid to observe (the domain is a box).
    pub fn is_on(&self) -> bool {
        self.grid.is_some()
    }

    /// One trajectory's sample reduced to its grid observables.
    pub fn point(&self, t: &TrajSample, energy: f64) -> GridPoint {
        let Some(g) = &self.grid else { return GridPoint::default() };
        let cells = &t.cells;
        let m = cells.len();
        let n: f64 = cells.iter().map(|c| c.count).sum();
        let mean = n / m as f64;
        let f = self.fields;
        let mut powers = Vec::with_capacity(f * self.modes.len());
        for ph in &self.phases {
            let mut re = [0.0; 4];
            let mut im = [0.0; 4];
            for (c, &(cos, sin)) in cells.iter().zip(ph) {
                let f = [c.count, c.momentum[0], c.momentum[1], c.momentum[2]];
                for q in 0..4 {
                    re[q] += f[q] * cos;
                    im[q] -= f[q] * sin;
                }
            }
            powers.extend((0..f).map(|q| (re[q] * re[q] + im[q] * im[q]) / n));
        }
        let flow = flow(cells);
        let flow_energy: f64 =
            cells.iter().zip(&flow).map(|(c, u)| 0.5 * c.mass * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2])).sum();
        let density_variance = cells.iter().map(|c| (c.count / mean - 1.0).powi(2)).sum::<f64>() / m as f64;
        let dense: Vec<bool> = cells.iter().map(|c| c.count > 2.0 * mean).collect();
        let mut point = GridPoint {
            powers,
            flow_fraction: flow_energy / energy,
            enstrophy: enstrophy(g, &flow),
            density_variance,
            largest_cluster: largest_cluster(g, &dense) as f64 / m as f64,
            ..GridPoint::default()
        };
        if !t.cell_species.is_empty() {
            let k = t.cell_species.len() / m;
            let first: Vec<f64> = t.cell_species.iter().step_by(k).copied().collect();
            point.segregation = segregation(cells, &first);
            for ((c, n0), d) in cells.iter().zip(&first).zip(&dense) {
                if *d {
                    point.dense_first_species += n0;
                    point.dense_particles += c.count;
                }
            }
        }
        point
    }

    /// Adds a sample's point to a block's sums.
    pub fn add(b: &mut BlockSums, p: &GridPoint) {
        for (q, x) in b.modes.iter_mut().zip(&p.powers) {
            *q += x;
        }
        b.flow_fraction += p.flow_fraction;
        b.enstrophy += p.enstrophy;
        b.density_variance += p.density_variance;
        b.largest_cluster += p.largest_cluster;
        b.segregation += p.segregation;
        b.dense_first_species += p.dense_first_species;
        b.dense_particles += p.dense_particles;
    }

    /// The modes' averages and growth rates. `series` holds, per
    /// trajectory, its (time, point) pairs in the sampling window.
    pub fn results(&self, s: &Setup, blocks: &[BlockSums], series: &[Vec<(f64, &GridPoint)>]) -> Vec<GridModeResult> {
        let alpha = s.physics.alpha;
        let t_h = s.observation.reference.temperature;
        let steady = s.dynamics.representation == Representation::Steady;
        let mut out = Vec::new();
        for (i, m) in self.modes.iter().enumerate() {
            for (f, &field) in self.field_names().iter().enumerate() {
                let q = self.fields * i + f;
                let kind = m.kind(f);
                let (theory_power, theory_growth_rate) = if alpha >= 1.0 {
                    (Some(if f == 0 { 1.0 } else { t_h }), None)
                } else if steady && kind == "transverse" {
                    let h = s.hcs();
                    let kc = h.critical_wavenumber();
                    // A stable mode's power is stationary (its fitted rate
                    // 0): the rate is the theory's only for a growing mode.
                    let rate = h.zeta_star() * (1.0 - (m.k / kc).powi(2));
                    if m.k > kc { (Some(t_h / (1.0 - (kc / m.k).powi(2))), None) } else { (None, Some(rate)) }
                } else {
                    (None, None)
                };
                out.push(GridModeResult {
                    mode: m.name(),
                    axis: m.axis,
                    n: m.n,
                    k: m.k,
                    field,
                    kind,
                    power: stats::jackknife(blocks, |b| b.modes[q] / b.samples),
                    theory_power,
                    growth_rate: growth_rate(series, q),
                    theory_growth_rate,
                });
            }
        }
        out
    }
}

/// d ln S/ds of power q: fitted per trajectory (unweighted least squares
/// of ln S on s); mean and error over the trajectories, or a lone
/// trajectory's slope with the fit's error.
fn growth_rate(series: &[Vec<(f64, &GridPoint)>], q: usize) -> Estimate {
    let fits: Vec<(f64, f64)> = series
        .iter()
        .filter_map(|points| {
            let xy: Vec<(f64, f64)> =
                points.iter().filter(|(_, p)| p.powers[q] > 0.0).map(|(t, p)| (*t, p.powers[q].ln())).collect();
            slope(&xy)
        })
        .collect();
    match fits.len() {
        0 => Estimate::new(f64::NAN, f64::NAN),
        1 => Estimate::new(fits[0].0, fits[0].1),
        _ => stats::mean_and_error(&fits.iter().map(|f| f.0).collect::<Vec<_>>()),
    }
}

/// Least-squares slope of y on x and its standard error (None for fewer
/// than three points or no spread in x).
fn slope(xy: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = xy.len() as f64;
    if xy.len() < 3 {
        return None;
    }
    let (mx, my) = (xy.iter().map(|p| p.0).sum::<f64>() / n, xy.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx;
    let rss: f64 = xy.iter().map(|p| (p.1 - my - b * (p.0 - mx)).powi(2)).sum();
    Some((b, (rss / (n - 2.0) / sxx).sqrt()))
}

/// The cell (i, j, k) + d along axis a, periodically.
fn neighbour(g: &BoxGrid, c: [u32; 3], a: usize, forward: bool) -> usize {
    let mut d = c;
    let n = g.cells[a];
    d[a] = if forward { (c[a] + 1) % n } else { (c[a] + n - 1) % n };
    (d[0] + g.cells[0] * (d[1] + g.cells[1] * d[2])) as usize
}

/// ∇ × u per cell, central differences on the periodic grid; an axis of
/// fewer than three cells has no derivative.
pub fn vorticity(g: &BoxGrid, u: &[[f64; 3]]) -> Vec<[f64; 3]> {
    (0..u.len())
        .map(|c| {
            let at = g.coordinates(c as u32);
            // d[a][b] = ∂_a u_b.
            let mut d = [[0.0; 3]; 3];
            for (a, da) in d.iter_mut().enumerate() {
                if g.cells[a] < 3 {
                    continue;
                }
                let (p, q) = (neighbour(g, at, a, true), neighbour(g, at, a, false));
                for b in 0..3 {
                    da[b] = (u[p][b] - u[q][b]) / (2.0 * g.width[a]);
                }
            }
            [d[1][2] - d[2][1], d[2][0] - d[0][2], d[0][1] - d[1][0]]
        })
        .collect()
}

/// A species' segregation index over the cells: S = ⟨(n_0c − x_0 n_c)²/(x_0(1 −
/// x_0) n_c)⟩ over the occupied cells, x_0 its fraction of the whole box
/// (`first`: its particles per cell). Placed at random among the particles,
/// n_0c given n_c is hypergeometric and E[S] = ⟨(N − n_c)/(N − 1)⟩ ≈ 1 − 1/M
/// (docs/method.md §12); a species gathering in some cells raises it.
pub fn segregation(cells: &[crate::engine::CellSums], first: &[f64]) -> f64 {
    let n: f64 = cells.iter().map(|c| c.count).sum();
    let x = first.iter().sum::<f64>() / n;
    let (mut s, mut occupied) = (0.0, 0.0);
    for (c, n0) in cells.iter().zip(first) {
        if c.count > 0.0 {
            s += (n0 - x * c.count).powi(2) / (x * (1.0 - x) * c.count);
            occupied += 1.0;
        }
    }
    s / occupied
}

/// The flow u_c = P_c/M_c of each cell (0 in an empty one).
pub fn flow(cells: &[crate::engine::CellSums]) -> Vec<[f64; 3]> {
    cells.iter().map(|c| c.flow()).collect()
}

/// ½⟨|∇ × u|²⟩ over the cells ([`vorticity`]).
fn enstrophy(g: &BoxGrid, u: &[[f64; 3]]) -> f64 {
    let w = vorticity(g, u);
    0.5 * w.iter().map(|w| w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sum::<f64>() / u.len() as f64
}

/// The size of the largest face-connected (periodic) set of cells marked
/// `dense`.
fn largest_cluster(g: &BoxGrid, dense: &[bool]) -> usize {
    let mut seen = vec![false; dense.len()];
    let mut best = 0;
    let mut stack = Vec::new();
    for start in 0..dense.len() {
        if !dense[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut size = 0;
        while let Some(c) = stack.pop() {
            size += 1;
            let at = g.coordinates(c as u32);
            for a in 0..3 {
                for forward in [true, false] {
                    let d = neighbour(g, at, a, forward);
                    if dense[d] && !seen[d] {
                        seen[d] = true;
                        stack.push(d);
                    }
                }
            }
        }
        best = best.max(size);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::CellSums;

    /// The segregation index: 0 for cells that each hold the box's
    /// composition, n_c for species in cells of their own, and a mixture
    /// cell's flow and temperature mass-weighted.
    #[test]
    fn segregation_index_of_even_and_separated_species() {
        let cell = |count: f64| CellSums { count, mass: count, ..CellSums::default() };
        let cells = [cell(10.0), cell(10.0), cell(0.0)];
        assert_eq!(segregation(&cells, &[5.0, 5.0, 0.0]), 0.0);
        // (10 − 5)²/(0.25 · 10) = 10 in each occupied cell; the empty one is left out.
        assert_eq!(segregation(&cells, &[10.0, 0.0, 0.0]), 10.0);
        // Two particles, masses 4 and 1, velocities 1 and −1 along x:
        // u = (4 − 1)/5, T = (2/3)(4/2 + 1/2 − 9/10)/2.
        let c = CellSums { count: 2.0, mass: 5.0, momentum: [3.0, 0.0, 0.0], kinetic: 2.5 };
        assert_eq!(c.flow(), [0.6, 0.0, 0.0]);
        assert!((c.temperature(crate::dimension::Dimension::Three) - (2.0 / 3.0) * 1.6 / 2.0).abs() < 1e-15);
    }

    /// A shear flow u_y = sin(2πx/L) has ω_z = ∂_x u_y, whose central
    /// difference is (sin kΔ/Δ) cos kx; a uniform flow has none.
    #[test]
    fn enstrophy_of_a_shear_and_of_a_uniform_flow() {
        let g = BoxGrid::new([8, 8, 1], [8.0, 8.0, 1.0]);
        // u_y = sin(2πx/L): ω_z = ∂_x u_y; central differences give
        // (2π/L) cos(2πx/L) sin(2πΔ/L)/(2πΔ/L).
        let u: Vec<[f64; 3]> = (0..64)
            .map(|c| {
                let x = (c % 8) as f64 + 0.5;
                [0.0, (std::f64::consts::TAU * x / 8.0).sin(), 0.0]
            })
            .collect();
        let k = std::f64::consts::TAU / 8.0;
        let want = 0.5 * 0.5 * k.sin().powi(2); // ½ ⟨cos²⟩ (sin kΔ/Δ)², Δ = 1
        assert!((enstrophy(&g, &u) - want).abs() < 1e-12, "{} vs {want}", enstrophy(&g, &u));
        assert_eq!(enstrophy(&g, &vec![[1.0, 2.0, 3.0]; 64]), 0.0);
    }

    /// Clusters connect through faces and across the periodic boundary,
    /// not through edges.
    #[test]
    fn clusters_connect_through_faces_and_periodically() {
        let g = BoxGrid::new([4, 4, 1], [4.0, 4.0, 1.0]);
        let mut dense = vec![false; 16];
        // (0,0) and (3,0) are periodic neighbours, (3,1) touches (3,0);
        // (1,2) is alone.
        for (i, j) in [(0, 0), (3, 0), (3, 1), (1, 2)] {
            dense[i + 4 * j] = true;
        }
        assert_eq!(largest_cluster(&g, &dense), 3);
        assert_eq!(largest_cluster(&g, &[false; 16]), 0);
        assert_eq!(largest_cluster(&g, &[true; 16]), 16);
    }

    #[test]
    fn slope_recovers_a_line_and_its_error_vanishes_without_noise() {
        let xy: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, 2.0 - 0.3 * i as f64)).collect();
        let (b, e) = slope(&xy).unwrap();
        assert!((b + 0.3).abs() < 1e-12 && e < 1e-12);
        assert!(slope(&xy[..2]).is_none());
    }
}
