//! Snapshots of a box's cell fields (`observe.fields_every`) and what a
//! person looks at: the fields as VTK image data (`.vti`, which ParaView and
//! VisIt open), maps of the density and of the vorticity on the slice
//! z-index 0 (PNG and SVG), an animated GIF of the density slice, and the
//! grid modes' powers against time beside the theory's growth lines.
//!
//! The fields of a snapshot, per cell c (N̄_c = N/M): the density n_c/N̄_c,
//! the flow u_c = P_c/M_c (M_c = Σ m, n_c for unit masses), the temperature
//! (2/d)(K_c − |P_c|²/2M_c)/n_c and the vorticity ∇ × u
//! ([`crate::observe::vorticity`]); for a mixture also the first species'
//! fraction n_0c/n_c (its mean in an empty cell), as a map `composition_<step>`;
//! for a sheared box also the local stresses P_ab/p_c = Σ c_a c_b/(n_c T_c)
//! (c about the cell's mean, 0 in an empty cell), the VTK tensor `pressure`,
//! and maps of the flow u_x (relative to a y) and of P_xy/p_c,
//! `flow_x_<step>`, `shear_stress_<step>`.

use crate::dimension::Dimension;
use crate::domain::BoxGrid;
use crate::engine::CellSums;
pub use crate::observe::FieldSnapshot;
use crate::observe::{self, GridModeResult, GridSeries};
use anyhow::Context;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The fields of one snapshot, cell by cell in the grid's order (x fastest).
#[derive(Clone, Debug, PartialEq)]
pub struct CellFields {
    pub density: Vec<f64>,
    pub flow: Vec<[f64; 3]>,
    pub temperature: Vec<f64>,
    pub vorticity: Vec<[f64; 3]>,
    /// A mixture: the first species' fraction per cell (empty for one component).
    pub composition: Vec<f64>,
    /// A sheared box: P_ab/p_c per cell (xx, yy, zz, xy, xz, yz; empty otherwise).
    pub pressure: Vec<[f64; 6]>,
}

impl CellFields {
    /// The fields of particles of dimension `d` from their cell sums.
    pub fn new(grid: &BoxGrid, cells: &[CellSums], d: Dimension) -> Self {
        let n: f64 = cells.iter().map(|c| c.count).sum();
        let mean = n / cells.len() as f64;
        let flow = observe::flow(cells);
        let temperature = cells.iter().map(|c| c.temperature(d)).collect();
        CellFields {
            density: cells.iter().map(|c| c.count / mean).collect(),
            vorticity: observe::vorticity(grid, &flow),
            flow,
            temperature,
            composition: Vec::new(),
            pressure: Vec::new(),
        }
    }

    /// These fields with a sheared box's local stresses P_ab/p_c =
    /// Σ c_a c_b/(n_c T_c), from each cell's Σ c_a c_b (none otherwise).
    pub fn with_stress(mut self, cells: &[CellSums], stress: &[[f64; 6]]) -> Self {
        self.pressure = cells
            .iter()
            .zip(stress)
            .zip(&self.temperature)
            .map(|((c, q), t)| {
                let p = c.count * t;
                if p > 0.0 { q.map(|x| x / p) } else { [0.0; 6] }
            })
            .collect();
        self
    }

    /// These fields with the first species' fraction per cell, from a
    /// mixture's particles per species and cell (cells × K; none for one component).
    pub fn with_composition(mut self, cells: &[CellSums], species: &[f64]) -> Self {
        if species.is_empty() {
            return self;
        }
        let k = species.len() / cells.len();
        let first: Vec<f64> = species.iter().step_by(k).copied().collect();
        let mean = first.iter().sum::<f64>() / cells.iter().map(|c| c.count).sum::<f64>();
        self.composition =
            cells.iter().zip(&first).map(|(c, n0)| if c.count > 0.0 { n0 / c.count } else { mean }).collect();
        self
    }
}

/// The VTK XML image data of `fields` on `grid`: one cell of the image per
/// cell of the grid (CellData), origin 0, spacing the cell sides.
pub fn vti(grid: &BoxGrid, f: &CellFields) -> String {
    let [nx, ny, nz] = grid.cells;
    let [dx, dy, dz] = grid.width;
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0"?>"#);
    let _ = writeln!(s, r#"<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">"#);
    let _ = writeln!(s, r#"  <ImageData WholeExtent="0 {nx} 0 {ny} 0 {nz}" Origin="0 0 0" Spacing="{dx} {dy} {dz}">"#);
    let _ = writeln!(s, r#"    <Piece Extent="0 {nx} 0 {ny} 0 {nz}">"#);
    let _ = writeln!(s, r#"      <CellData Scalars="density" Vectors="flow">"#);
    let scalar = |s: &mut String, name: &str, v: &[f64]| {
        let _ = writeln!(s, r#"        <DataArray type="Float64" Name="{name}" format="ascii">"#);
        for x in v {
            let _ = write!(s, "{x:e} ");
        }
        let _ = writeln!(s, "\n        </DataArray>");
    };
    let vector = |s: &mut String, name: &str, v: &[[f64; 3]]| {
        let _ =
            writeln!(s, r#"        <DataArray type="Float64" Name="{name}" NumberOfComponents="3" format="ascii">"#);
        for x in v {
            let _ = write!(s, "{:e} {:e} {:e} ", x[0], x[1], x[2]);
        }
        let _ = writeln!(s, "\n        </DataArray>");
    };
    scalar(&mut s, "density", &f.density);
    vector(&mut s, "flow", &f.flow);
    scalar(&mut s, "temperature", &f.temperature);
    vector(&mut s, "vorticity", &f.vorticity);
    if !f.composition.is_empty() {
        scalar(&mut s, "composition", &f.composition);
    }
    if !f.pressure.is_empty() {
        // The symmetric tensor's nine components, row by row.
        let _ =
            writeln!(s, r#"        <DataArray type="Float64" Name="pressure" NumberOfComponents="9" format="ascii">"#);
        for [xx, yy, zz, xy, xz, yz] in &f.pressure {
            let _ = write!(s, "{xx:e} {xy:e} {xz:e} {xy:e} {yy:e} {yz:e} {xz:e} {yz:e} {zz:e} ");
        }
        let _ = writeln!(s, "\n        </DataArray>");
    }
    let _ = writeln!(s, "      </CellData>\n    </Piece>\n  </ImageData>\n</VTKFile>");
    s
}

/// A blue–white–red colour for t in [−1, 1] (white at 0).
fn diverging(t: f64) -> RGBColor {
    let t = t.clamp(-1.0, 1.0);
    let w = |x: f64| (255.0 * (1.0 - x)) as u8;
    if t >= 0.0 { RGBColor(255, w(t), w(t)) } else { RGBColor(w(-t), w(-t), 255) }
}

/// Draws one scalar of the slice z-index 0 (colour scale ±`scale` about
/// `centre`), with its title.
fn draw_map<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    grid: &BoxGrid,
    values: &[f64],
    centre: f64,
    scale: f64,
    title: &str,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e| anyhow::anyhow!("cannot draw {title}: {e:?}");
    root.fill(&WHITE).map_err(err)?;
    let [nx, ny, _] = grid.cells;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..grid.length[0], 0.0..grid.length[1])
        .map_err(err)?;
    chart.configure_mesh().disable_mesh().x_desc("x").y_desc("y").draw().map_err(err)?;
    let [dx, dy, _] = grid.width;
    chart
        .draw_series((0..ny).flat_map(|j| {
            (0..nx).map(move |i| {
                let v = values[(i + nx * j) as usize];
                let (x, y) = (i as f64 * dx, j as f64 * dy);
                Rectangle::new([(x, y), (x + dx, y + dy)], diverging((v - centre) / scale).filled())
            })
        }))
        .map_err(err)?;
    Ok(())
}

/// The largest |v − centre| (at least `floor`): a colour scale that shows
/// each map's own structure.
fn spread(values: &[f64], centre: f64, floor: f64) -> f64 {
    values.iter().fold(floor, |m, v| m.max((v - centre).abs()))
}

/// Writes `stem.png` and `stem.svg` of one map.
fn write_map(stem: &Path, grid: &BoxGrid, values: &[f64], centre: f64, title: &str) -> anyhow::Result<()> {
    let scale = spread(values, centre, 1e-12);
    let size = (640, 640);
    let png = stem.with_extension("png");
    draw_map(&BitMapBackend::new(&png, size).into_drawing_area(), grid, values, centre, scale, title)?;
    let svg = stem.with_extension("svg");
    draw_map(&SVGBackend::new(&svg, size).into_drawing_area(), grid, values, centre, scale, title)
}

/// The slice z-index 0 of a per-cell array.
fn slice(grid: &BoxGrid, v: &[f64]) -> Vec<f64> {
    v[..(grid.cells[0] * grid.cells[1]) as usize].to_vec()
}

/// Writes, into `dir`, each snapshot's `fields_<step>.vti`, its density and
/// vorticity (ω_z) maps `density_<step>`, `vorticity_<step>` (.png, .svg),
/// and `density.gif`, the density slice over the run (one frame per
/// snapshot, on one colour scale).
pub fn write(dir: &Path, grid: &BoxGrid, d: Dimension, snapshots: &[FieldSnapshot]) -> anyhow::Result<()> {
    if snapshots.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let fields: Vec<CellFields> = snapshots
        .iter()
        .map(|s| {
            CellFields::new(grid, &s.cells, d).with_composition(&s.cells, &s.species).with_stress(&s.cells, &s.stress)
        })
        .collect();
    for (s, f) in snapshots.iter().zip(&fields) {
        crate::files::write_atomic(&dir.join(format!("fields_{:08}.vti", s.step)), vti(grid, f).as_bytes())?;
        let t = s.time;
        write_map(
            &dir.join(format!("density_{:08}", s.step)),
            grid,
            &slice(grid, &f.density),
            1.0,
            &format!("density n/N_c, t = {t:.1}"),
        )?;
        let wz: Vec<f64> = f.vorticity.iter().map(|w| w[2]).collect();
        write_map(
            &dir.join(format!("vorticity_{:08}", s.step)),
            grid,
            &slice(grid, &wz),
            0.0,
            &format!("vorticity w_z, t = {t:.1}"),
        )?;
        if !f.pressure.is_empty() {
            let ux: Vec<f64> = f.flow.iter().map(|u| u[0]).collect();
            write_map(
                &dir.join(format!("flow_x_{:08}", s.step)),
                grid,
                &slice(grid, &ux),
                0.0,
                &format!("flow u_x - a y, t = {t:.1}"),
            )?;
            let pxy: Vec<f64> = f.pressure.iter().map(|p| p[3]).collect();
            let mean = pxy.iter().sum::<f64>() / pxy.len() as f64;
            write_map(
                &dir.join(format!("shear_stress_{:08}", s.step)),
                grid,
                &slice(grid, &pxy),
                mean,
                &format!("P_xy/p (mean {mean:.3}), t = {t:.1}"),
            )?;
        }
        if !f.composition.is_empty() {
            let n: f64 = s.cells.iter().map(|c| c.count).sum();
            let k = s.species.len() / s.cells.len();
            let mean = s.species.iter().step_by(k).sum::<f64>() / n;
            write_map(
                &dir.join(format!("composition_{:08}", s.step)),
                grid,
                &slice(grid, &f.composition),
                mean,
                &format!("first species' fraction (mean {mean:.3}), t = {t:.1}"),
            )?;
        }
    }
    let scale = fields.iter().fold(1e-12, |m, f| spread(&slice(grid, &f.density), 1.0, m));
    let gif = dir.join("density.gif");
    let root = BitMapBackend::gif(&gif, (480, 480), 200)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e:?}", gif.display()))?
        .into_drawing_area();
    for (s, f) in snapshots.iter().zip(&fields) {
        draw_map(&root, grid, &slice(grid, &f.density), 1.0, scale, &format!("density, t = {:.1}", s.time))?;
        root.present().map_err(|e| anyhow::anyhow!("cannot write {}: {e:?}", gif.display()))?;
    }
    Ok(())
}

/// `modes.png` and `modes.svg`: ln S of the shear modes (the transverse
/// powers) of each axis's first harmonic against time, from grid.csv's
/// ensemble means, with the theory's growth line through each mode's value
/// at the start of the sampling window where the theory gives a rate.
pub fn write_mode_figure(stem: &Path, table: &GridSeries, modes: &[GridModeResult]) -> anyhow::Result<()> {
    let col = |name: &str| table.header.iter().position(|h| h == name);
    let Some(t_col) = col("time") else { return Ok(()) };
    let times: Vec<f64> = table.rows.iter().map(|r| r[t_col].parse().unwrap_or(f64::NAN)).collect();
    let start = table.rows.iter().position(|r| r[2] == "sample").unwrap_or(0);
    let mut series = Vec::new();
    for m in modes.iter().filter(|m| m.kind == "transverse" && m.n == 1) {
        let Some(c) = col(&format!("{}_{}", m.mode, m.field)) else { continue };
        let ys: Vec<(f64, f64)> = (table.rows.iter().zip(&times))
            .filter_map(|(r, &t)| r[c].parse::<f64>().ok().filter(|v| *v > 0.0).map(|v| (t, v.ln())))
            .collect();
        series.push((format!("{} {}", m.mode, m.field), ys, m.theory_growth_rate));
    }
    if series.is_empty() {
        return Ok(());
    }
    let fig = ModeFigure { series, start, t0: times[0], t1: *times.last().unwrap_or(&1.0) };
    fig.draw(SVGBackend::new(&stem.with_extension("svg"), (800, 600)).into_drawing_area())?;
    fig.draw(BitMapBackend::new(&stem.with_extension("png"), (800, 600)).into_drawing_area())
}

/// One curve of [`write_mode_figure`]: the mode's name, its (s, ln S) and
/// the theory's rate.
type ModeCurve = (String, Vec<(f64, f64)>, Option<f64>);

/// The curves of [`write_mode_figure`], the first sample of the window and
/// the time range.
struct ModeFigure {
    series: Vec<ModeCurve>,
    start: usize,
    t0: f64,
    t1: f64,
}

impl ModeFigure {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e| anyhow::anyhow!("cannot draw the mode figure: {e:?}");
        let (t0, t1) = (self.t0, self.t1.max(self.t0 + 1e-9));
        let (lo, hi) = (self.series.iter().flat_map(|s| s.1.iter().map(|p| p.1)))
            .fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("shear mode powers (ln S) and linear theory (dashed)", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(t0..t1, (lo - 0.5)..(hi + 0.5))
            .map_err(err)?;
        chart.configure_mesh().x_desc("time s").y_desc("ln S").draw().map_err(err)?;
        for (i, (name, ys, rate)) in self.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(ys.iter().copied(), color.stroke_width(2)))
                .map_err(err)?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
            if let (Some(r), Some(&(ts, y0))) = (rate, ys.get(self.start)) {
                let line = [(ts, y0), (t1, y0 + r * (t1 - ts))];
                chart.draw_series(DashedLineSeries::new(line, 6, 4, color.stroke_width(1))).map_err(err)?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Density, flow and temperature from cell sums; vorticity of a
    /// uniform flow is zero.
    #[test]
    fn fields_from_cell_sums() {
        let g = BoxGrid::new([2, 1, 1], [2.0, 1.0, 1.0]);
        let cells = vec![
            CellSums { count: 3.0, mass: 3.0, momentum: [3.0, 0.0, 0.0], kinetic: 3.0 },
            CellSums { count: 1.0, mass: 1.0, momentum: [1.0, 0.0, 0.0], kinetic: 0.5 + 1.5 * 0.2 },
        ];
        let f = CellFields::new(&g, &cells, Dimension::Three);
        assert_eq!(f.density, vec![1.5, 0.5]);
        assert_eq!(f.flow, vec![[1.0, 0.0, 0.0]; 2]);
        assert!((f.temperature[0] - 2.0 / 3.0 * (3.0 - 1.5) / 3.0).abs() < 1e-15);
        assert!((f.temperature[1] - 0.2).abs() < 1e-15);
        assert_eq!(f.vorticity, vec![[0.0; 3]; 2]);
        assert!(f.pressure.is_empty() && !vti(&g, &f).contains("pressure"));
        // A sheared box's local stresses: Σ c_a c_b/(n_c T_c), trace d; the
        // VTK tensor row by row.
        let stress = [[1.0, 0.5, 1.5, -0.4, 0.0, 0.0], [0.3, 0.2, 0.1, 0.05, 0.0, 0.0]];
        let f = f.with_stress(&cells, &stress);
        let trace = |p: &[f64; 6]| p[0] + p[1] + p[2];
        assert!((trace(&f.pressure[0]) - 3.0).abs() < 1e-12 && (trace(&f.pressure[1]) - 3.0).abs() < 1e-12);
        assert!((f.pressure[0][3] + 0.4 / 1.0).abs() < 1e-12, "{:?}", f.pressure[0]);
        let xml = vti(&g, &f);
        assert!(xml.contains(r#"Name="pressure" NumberOfComponents="9""#) && xml.contains("-4e-1 0e0 -4e-1 "));
    }
}
