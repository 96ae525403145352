//! Figures, as SVG and PNG (plotters): data points with error bars and a
//! fitted curve ([`Figure`]), and log-log curves ([`Curves`]).

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Tick labels and axis titles large enough to read when an 800 × 600
/// figure is printed a column wide (about 8.5 cm).
const TICK_FONT: (&str, u32) = ("sans-serif", 16);
const AXIS_FONT: (&str, u32) = ("sans-serif", 19);
const LEGEND_FONT: (&str, u32) = ("sans-serif", 15);

/// Colours of the measured series: Okabe and Ito's palette, told apart by
/// colour-blind readers and in grey print (plotters' default has a yellow).
fn series_color(i: usize) -> RGBAColor {
    const OKABE_ITO: [(u8, u8, u8); 7] =
        [(0, 114, 178), (0, 158, 115), (213, 94, 0), (204, 121, 167), (230, 159, 0), (86, 180, 233), (0, 0, 0)];
    let (r, g, b) = OKABE_ITO[i % OKABE_ITO.len()];
    RGBColor(r, g, b).to_rgba()
}

/// One figure: points used by the fit, points left out, and the fitted curve.
pub struct Figure<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// (x, y, σ_y) of the points in the fit.
    pub used: Vec<(f64, f64, f64)>,
    /// (x, y, σ_y) of the points outside the fit (drawn hollow).
    pub other: Vec<(f64, f64, f64)>,
    /// The fit's curve as a polyline (two points for a straight line), with its legend text.
    pub curve: Option<(Vec<(f64, f64)>, &'a str)>,
    /// A vertical marker (e.g. the theory L_c) with its legend text.
    pub marker: Option<(f64, &'a str)>,
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, f: &Figure) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot {}: {e:?}", f.title);
    root.fill(&WHITE).map_err(err)?;
    let all: Vec<&(f64, f64, f64)> = f.used.iter().chain(&f.other).collect();
    let mut xs: Vec<f64> = all.iter().map(|p| p.0).collect();
    if let Some((x, _)) = f.marker {
        xs.push(x);
    }
    let (mut x0, mut x1) = xs.iter().fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
    if let Some((c, _)) = &f.curve {
        x1 = c.iter().fold(x1, |m, p| m.max(p.0));
    }
    let pad = 0.05 * (x1 - x0).max(1e-6);
    x0 -= pad;
    x1 += pad;
    let mut ys: Vec<f64> = all.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2]).collect();
    if let Some((c, _)) = &f.curve {
        ys.extend(c.iter().map(|p| p.1).filter(|y| y.is_finite()));
    }
    ys.push(0.0);
    let (mut y0, mut y1) = ys.iter().fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(*y), b.max(*y)));
    let ypad = 0.05 * (y1 - y0).max(1e-12);
    y0 -= ypad;
    y1 += ypad;
    let mut chart = ChartBuilder::on(&root)
        .caption(f.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(f.x_label)
        .y_desc(f.y_label)
        .label_style(TICK_FONT)
        .axis_desc_style(AXIS_FONT)
        .draw()
        .map_err(err)?;
    if let Some((c, label)) = &f.curve {
        chart
            .draw_series(LineSeries::new(c.iter().copied().filter(|p| p.1.is_finite()), RED.stroke_width(2)))
            .map_err(err)?
            .label(*label)
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED.stroke_width(2)));
    }
    if let Some((x, label)) = f.marker {
        chart
            .draw_series(LineSeries::new([(x, y0), (x, y1)], BLACK.mix(0.6).stroke_width(2)))
            .map_err(err)?
            .label(label)
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.6).stroke_width(2)));
    }
    for (pts, filled) in [(&f.used, true), (&f.other, false)] {
        chart
            .draw_series(
                pts.iter().map(|(x, y, e)| ErrorBar::new_vertical(*x, y - e, *y, y + e, BLUE.stroke_width(1), 8)),
            )
            .map_err(err)?;
        let style = if filled { BLUE.filled() } else { BLUE.stroke_width(1) };
        let s = chart.draw_series(pts.iter().map(|(x, y, _)| Circle::new((*x, *y), 4, style))).map_err(err)?;
        if !pts.is_empty() {
            s.label(if filled { "DSMC (in fit)" } else { "DSMC (not in fit)" })
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, style));
        }
    }
    // Both of the paper's quantities fall towards L_c: the upper right is
    // where the data are not.
    legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The legend box of every figure, at `position`.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(LEGEND_FONT)
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()
}

/// Writes `stem.svg` and `stem.png`.
pub fn write(stem: &Path, f: &Figure) -> anyhow::Result<()> {
    write_svg_png(stem, f)
}

/// A log-log figure of named curves of positive (x, y) points.
pub struct Curves<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

fn draw_curves<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Curves) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot {}: {e:?}", c.title);
    let pts: Vec<&(f64, f64)> = c.series.iter().flat_map(|s| &s.1).collect();
    let (x0, x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(c.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d((x0 * 0.8..x1 * 1.25).log_scale(), (y0 * 0.8..y1 * 1.25).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(c.x_label)
        .y_desc(c.y_label)
        .label_style(TICK_FONT)
        .axis_desc_style(AXIS_FONT)
        .draw()
        .map_err(err)?;
    for (i, (name, series)) in c.series.iter().enumerate() {
        let color = series_color(i);
        chart
            .draw_series(LineSeries::new(series.clone(), color.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
        chart.draw_series(series.iter().map(|p| Circle::new(*p, 4, color.filled()))).map_err(err)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png` of `c`; nothing when it has no points.
pub fn write_curves(stem: &Path, c: &Curves) -> anyhow::Result<()> {
    if c.series.iter().all(|s| s.1.is_empty()) {
        return Ok(());
    }
    write_svg_png(stem, c)
}

/// A histogram of values as a probability density, with a reference curve.
pub struct Histogram<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub values: Vec<f64>,
    /// The range binned (values outside it are counted in no bin but in the
    /// normalisation, so the density stays comparable with the curve).
    pub range: (f64, f64),
    pub bins: usize,
    /// The reference density, with its legend.
    pub curve: (&'a str, fn(f64) -> f64),
}

fn draw_histogram<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, h: &Histogram) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot {}: {e:?}", h.title);
    let (a, b) = h.range;
    let width = (b - a) / h.bins as f64;
    let mut counts = vec![0usize; h.bins];
    for v in &h.values {
        if (a..b).contains(v) {
            counts[((v - a) / width) as usize] += 1;
        }
    }
    let n = h.values.len().max(1) as f64;
    let density: Vec<f64> = counts.iter().map(|c| *c as f64 / (n * width)).collect();
    let top = density.iter().copied().fold((h.curve.1)(0.0), f64::max) * 1.15;
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(h.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(a..b, 0.0..top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(h.x_label)
        .y_desc(h.y_label)
        .label_style(TICK_FONT)
        .axis_desc_style(AXIS_FONT)
        .draw()
        .map_err(err)?;
    let label = format!("{} values", h.values.len());
    chart
        .draw_series(density.iter().enumerate().map(|(k, d)| {
            let x = a + k as f64 * width;
            Rectangle::new([(x, 0.0), (x + width, *d)], BLUE.mix(0.4).filled())
        }))
        .map_err(err)?
        .label(label)
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLUE.mix(0.4).filled()));
    let curve: Vec<(f64, f64)> =
        (0..=200).map(|k| a + (b - a) * k as f64 / 200.0).map(|x| (x, (h.curve.1)(x))).collect();
    chart
        .draw_series(LineSeries::new(curve, RED.stroke_width(2)))
        .map_err(err)?
        .label(h.curve.0)
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED.stroke_width(2)));
    legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png` of a histogram.
pub fn write_histogram(stem: &Path, h: &Histogram) -> anyhow::Result<()> {
    write_svg_png(stem, h)
}

/// (x, y, σ_y).
pub type PointWithError = (f64, f64, f64);

/// Probability densities on a logarithmic axis: measured series with error
/// bars and reference curves.
pub struct Densities<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Each measured series; densities at or below `floor` are left out.
    pub measured: Vec<(String, Vec<PointWithError>)>,
    /// (name, (x, density)) of each curve.
    pub curves: Vec<(String, Vec<(f64, f64)>)>,
    /// Densities below this are not drawn.
    pub floor: f64,
}

fn draw_densities<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, d: &Densities) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot {}: {e:?}", d.title);
    let pts: Vec<(f64, f64)> =
        d.measured.iter().flat_map(|s| s.1.iter().map(|p| (p.0, p.1))).filter(|p| p.1 > d.floor).collect();
    let (x0, x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let y1 = pts.iter().fold(0.0f64, |a, p| a.max(p.1));
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(d.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(x0 - 0.5..x1 + 0.5, (d.floor..y1 * 2.0).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(d.x_label)
        .y_desc(d.y_label)
        .label_style(TICK_FONT)
        .axis_desc_style(AXIS_FONT)
        .draw()
        .map_err(err)?;
    for (i, (name, c)) in d.curves.iter().enumerate() {
        let color = [BLACK.to_rgba(), RGBColor(170, 0, 0).to_rgba(), RGBColor(120, 120, 120).to_rgba()][i % 3];
        let line: Vec<(f64, f64)> =
            c.iter().copied().filter(|p| p.1 > d.floor && p.0 >= x0 - 0.5 && p.0 <= x1 + 0.5).collect();
        let style = color.stroke_width(2);
        chart
            .draw_series(LineSeries::new(line, style))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
    }
    for (i, (name, s)) in d.measured.iter().enumerate() {
        let color = series_color(i);
        let shown: Vec<(f64, f64, f64)> = s.iter().copied().filter(|p| p.1 > d.floor).collect();
        chart
            .draw_series(shown.iter().map(|p| {
                let lo = (p.1 - p.2).max(d.floor);
                ErrorBar::new_vertical(p.0, lo, p.1, p.1 + p.2, color.stroke_width(1), 4)
            }))
            .map_err(err)?;
        chart
            .draw_series(shown.iter().map(|p| Circle::new((p.0, p.1), 3, color.filled())))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
    }
    legend(&mut chart, SeriesLabelPosition::LowerMiddle).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png` of `d`; nothing when it has no points.
pub fn write_densities(stem: &Path, d: &Densities) -> anyhow::Result<()> {
    if d.measured.iter().all(|s| s.1.iter().all(|p| p.1 <= d.floor)) {
        return Ok(());
    }
    write_svg_png(stem, d)
}

/// Named series of points with error bars against a linear x axis, and
/// labelled horizontal reference lines (e.g. a distribution's moments
/// against the values of candidate forms).
pub struct Points<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: Vec<(String, Vec<PointWithError>)>,
    /// (label, y) of each reference line.
    pub lines: Vec<(String, f64)>,
}

fn draw_points<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, p: &Points) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot {}: {e:?}", p.title);
    let pts: Vec<&PointWithError> = p.series.iter().flat_map(|s| &s.1).collect();
    let (mut x0, mut x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), q| (a.min(q.0), b.max(q.0)));
    let pad = 0.06 * (x1 - x0).max(1e-3);
    (x0, x1) = (x0 - pad, x1 + pad);
    let ys = pts.iter().flat_map(|q| [q.1 - q.2, q.1 + q.2]).chain(p.lines.iter().map(|l| l.1));
    let (mut y0, mut y1) = ys.fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
    let ypad = 0.08 * (y1 - y0).max(1e-6);
    // Room above the data for the legend.
    (y0, y1) = (y0 - ypad, y1 + 4.0 * ypad);
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(p.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label)
        .y_desc(p.y_label)
        .label_style(TICK_FONT)
        .axis_desc_style(AXIS_FONT)
        .draw()
        .map_err(err)?;
    for (i, (label, y)) in p.lines.iter().enumerate() {
        let style = [BLACK.to_rgba(), RGBColor(170, 0, 0).to_rgba(), RGBColor(120, 120, 120).to_rgba()][i % 3];
        let style = style.stroke_width(if i < 3 { 2 } else { 1 });
        chart
            .draw_series(DashedLineSeries::new([(x0, *y), (x1, *y)], 8, 5, style))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
    }
    let series = p.series.len() as f64;
    for (i, (name, s)) in p.series.iter().enumerate() {
        let color = series_color(i);
        // Series sharing their x are set side by side, a little apart.
        let dodge = (i as f64 - 0.5 * (series - 1.0)) * 0.006 * (x1 - x0);
        let s: Vec<PointWithError> = s.iter().map(|q| (q.0 + dodge, q.1, q.2)).collect();
        chart
            .draw_series(
                s.iter().map(|q| ErrorBar::new_vertical(q.0, q.1 - q.2, q.1, q.1 + q.2, color.stroke_width(1), 6)),
            )
            .map_err(err)?;
        chart
            .draw_series(s.iter().map(|q| Circle::new((q.0, q.1), 4, color.filled())))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
    }
    // The legend in the upper corner whose side's points reach less high.
    let top = |keep: &dyn Fn(f64) -> bool| pts.iter().filter(|q| keep(q.0)).map(|q| q.1 + q.2).fold(f64::MIN, f64::max);
    let (left, right) = (top(&|x| x < x0 + 0.45 * (x1 - x0)), top(&|x| x > x1 - 0.45 * (x1 - x0)));
    let corner = if right < left { SeriesLabelPosition::UpperRight } else { SeriesLabelPosition::UpperLeft };
    legend(&mut chart, corner).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png` of `p`; nothing when it has no points.
pub fn write_points(stem: &Path, p: &Points) -> anyhow::Result<()> {
    if p.series.iter().all(|s| s.1.is_empty()) {
        return Ok(());
    }
    write_svg_png(stem, p)
}

/// A figure that draws itself on any plotters backend.
trait Draw {
    fn draw_on<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static;
}

/// Writes `stem.svg` and `stem.png` of `fig`, 800 × 600.
fn write_svg_png(stem: &Path, fig: &impl Draw) -> anyhow::Result<()> {
    let svg = stem.with_extension("svg");
    fig.draw_on(SVGBackend::new(&svg, (800, 600)).into_drawing_area())?;
    let png = stem.with_extension("png");
    fig.draw_on(BitMapBackend::new(&png, (800, 600)).into_drawing_area())
}

/// Each figure type draws itself with its `draw_*` function.
macro_rules! impl_draw {
    ($($t:ident => $f:ident),* $(,)?) => {$(
        impl Draw for $t<'_> {
            fn draw_on<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> anyhow::Result<()>
            where
                DB::ErrorType: 'static,
            {
                $f(root, self)
            }
        }
    )*};
}

impl_draw!(Figure => draw, Curves => draw_curves, Histogram => draw_histogram, Points => draw_points, Densities => draw_densities);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_write_svg_and_png_and_nothing_when_empty() {
        let dir = std::env::temp_dir().join(format!("granwgpu-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let stem = dir.join("c");
        let empty = Curves { title: "t", x_label: "x", y_label: "y", series: vec![("a".into(), vec![])] };
        write_curves(&stem, &empty).unwrap();
        assert!(!stem.with_extension("svg").exists());
        let c = Curves { series: vec![("a".into(), vec![(0.1, 1e-3), (1.0, 2e-4)])], ..empty };
        write_curves(&stem, &c).unwrap();
        for ext in ["svg", "png"] {
            assert!(std::fs::metadata(stem.with_extension(ext)).unwrap().len() > 100, "{ext}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
