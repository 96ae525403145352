//! `granwgpu cost`: what each accuracy knob costs.
//!
//! A scene is run once per value of each knob (`--vary KEY=v1,v2,…`, any
//! scene field); every run reports its wall time and collisions, each
//! observable with its standard error (the statistical error), and its bias
//! against a reference (the systematic error): first-Sonine theory, or a
//! converged run of the same scene with `--reference-set` overrides. The
//! table goes to `cost.csv` / `cost.json`, and a log-log plot of the total
//! error √(bias² + σ²) of one observable against wall time, one curve per
//! knob, to `cost.svg` / `cost.png`.

use crate::scene::Scene;
use crate::simulation::{Backend, RunOptions, Simulation};
use crate::stats::Estimate;
use crate::theory;
use plotters::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// What the biases are measured against.
pub enum Reference {
    /// First-Sonine values of a2, ζ*, ν* and T_h = 1/2.
    Theory,
    /// The scene run with these `--set` overrides (a converged run).
    Run(Vec<String>),
}

#[derive(Clone, Debug, Serialize)]
pub struct CostRow {
    pub knob: String,
    pub value: String,
    pub wall_seconds: f64,
    pub collisions: u64,
    pub particle_steps: f64,
    /// Observable → mean ± standard error (statistical).
    pub observables: BTreeMap<String, Estimate>,
    /// Observable → (value − reference) ± combined error (systematic).
    pub bias: BTreeMap<String, Estimate>,
    /// Why this value did not run (the scene rejected it), if it did not.
    pub error: Option<String>,
}

fn theory_values(scene: &Scene, extra: &[String]) -> anyhow::Result<BTreeMap<String, Estimate>> {
    let s = Scene::parse(&toml::to_string(scene)?, Path::new("reference"), extra)?.resolve()?;
    let n = s.particles as f64;
    let mut m = BTreeMap::new();
    m.insert("a2".into(), Estimate::new(theory::a2(s.alpha), 0.0));
    m.insert("zeta_star".into(), Estimate::new(theory::zeta_star(s.alpha), 0.0));
    m.insert("collision_frequency".into(), Estimate::new(theory::collision_frequency(s.alpha) * (n - 1.0) / n, 0.0));
    m.insert("temperature".into(), Estimate::new(0.5, 0.0));
    Ok(m)
}

fn run_one(
    scene: &Scene,
    sets: &[String],
    backend: Backend,
    adapter: Option<&str>,
) -> anyhow::Result<(crate::simulation::Outcome, f64)> {
    let s = Scene::parse(&toml::to_string(scene)?, Path::new("cost"), sets)?.resolve()?;
    let ps = s.particles as f64 * s.trajectories as f64;
    let mut sim = Simulation::with_adapter(s, backend, adapter)?;
    let o = sim.run(&RunOptions::default())?;
    let steps = o.steps_done as f64;
    Ok((o, ps * steps))
}

/// Runs every knob value; `vary` holds (key, values).
pub fn sweep(
    scene: &Scene,
    vary: &[(String, Vec<String>)],
    reference: &Reference,
    backend: Backend,
    adapter: Option<&str>,
) -> anyhow::Result<Vec<CostRow>> {
    let reference_obs = match reference {
        Reference::Theory => None,
        Reference::Run(sets) => {
            eprintln!("reference run with {}", sets.join(" "));
            Some(run_one(scene, sets, backend, adapter)?.0.results.observables)
        }
    };
    let mut rows = Vec::new();
    for (key, values) in vary {
        for v in values {
            let set = format!("{key}={v}");
            eprintln!("{set}");
            let (o, ps) = match run_one(scene, std::slice::from_ref(&set), backend, adapter) {
                Ok(x) => x,
                Err(e) => {
                    eprintln!("  skipped: {e:#}");
                    rows.push(CostRow {
                        knob: key.clone(),
                        value: v.clone(),
                        wall_seconds: f64::NAN,
                        collisions: 0,
                        particle_steps: 0.0,
                        observables: BTreeMap::new(),
                        bias: BTreeMap::new(),
                        error: Some(format!("{e:#}")),
                    });
                    continue;
                }
            };
            let refs = match &reference_obs {
                Some(r) => r.clone(),
                None => theory_values(scene, std::slice::from_ref(&set))?,
            };
            let bias = o
                .results
                .observables
                .iter()
                .filter_map(|(name, e)| {
                    refs.get(name).map(|r| {
                        (name.clone(), Estimate::new(e.mean - r.mean, (e.stderr.powi(2) + r.stderr.powi(2)).sqrt()))
                    })
                })
                .collect();
            rows.push(CostRow {
                knob: key.clone(),
                value: v.clone(),
                wall_seconds: o.wall_seconds,
                collisions: o.results.totals.collisions,
                particle_steps: ps,
                observables: o.results.observables.clone(),
                bias,
                error: None,
            });
        }
    }
    Ok(rows)
}

/// cost.csv, cost.json and the error-against-time plot of `observable`.
pub fn write(dir: &Path, rows: &[CostRow], observable: &str) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    crate::report::write_atomic(&dir.join("cost.json"), serde_json::to_string_pretty(rows)?.as_bytes())?;
    let names: Vec<String> =
        rows.iter().find(|r| r.error.is_none()).map(|r| r.observables.keys().cloned().collect()).unwrap_or_default();
    let mut csv = String::from("knob,value,wall_seconds,collisions,particle_steps");
    for n in &names {
        csv.push_str(&format!(",{n},{n}_stderr,{n}_bias,{n}_bias_error"));
    }
    csv.push('\n');
    for r in rows {
        csv.push_str(&format!("{},{},{},{},{}", r.knob, r.value, r.wall_seconds, r.collisions, r.particle_steps));
        for n in &names {
            let e = r.observables.get(n).copied().unwrap_or_default();
            let b = r.bias.get(n).map_or((f64::NAN, f64::NAN), |b| (b.mean, b.stderr));
            csv.push_str(&format!(",{},{},{},{}", e.mean, e.stderr, b.0, b.1));
        }
        csv.push('\n');
    }
    crate::report::write_atomic(&dir.join("cost.csv"), csv.as_bytes())?;
    plot(&dir.join("cost.svg"), rows, observable, false)?;
    plot(&dir.join("cost.png"), rows, observable, true)?;
    Ok(())
}

/// Total error √(bias² + σ²) of `observable` against wall time, log-log.
fn total_error(r: &CostRow, observable: &str) -> Option<(f64, f64)> {
    let e = r.observables.get(observable)?;
    let b = r.bias.get(observable).map_or(0.0, |b| b.mean);
    Some((r.wall_seconds, (b * b + e.stderr * e.stderr).sqrt()))
}

fn plot(path: &Path, rows: &[CostRow], observable: &str, png: bool) -> anyhow::Result<()> {
    let pts: Vec<(f64, f64)> = rows.iter().filter_map(|r| total_error(r, observable)).filter(|p| p.1 > 0.0).collect();
    if pts.is_empty() {
        return Ok(());
    }
    let (x0, x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let title = format!("error of {observable} against cost");
    macro_rules! draw {
        ($root:expr) => {{
            let root = $root.into_drawing_area();
            let e = |e: String| anyhow::anyhow!("plot {}: {e}", path.display());
            root.fill(&WHITE).map_err(|x| e(format!("{x:?}")))?;
            let mut chart = ChartBuilder::on(&root)
                .caption(&title, ("sans-serif", 22))
                .margin(15)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d((x0 * 0.8..x1 * 1.25).log_scale(), (y0 * 0.8..y1 * 1.25).log_scale())
                .map_err(|x| e(format!("{x:?}")))?;
            chart
                .configure_mesh()
                .x_desc("wall time (s)")
                .y_desc("sqrt(bias^2 + stderr^2)")
                .draw()
                .map_err(|x| e(format!("{x:?}")))?;
            let mut knobs: Vec<&str> = rows.iter().map(|r| r.knob.as_str()).collect();
            knobs.dedup();
            for (i, k) in knobs.iter().enumerate() {
                let color = Palette99::pick(i).to_rgba();
                let series: Vec<(f64, f64)> =
                    rows.iter().filter(|r| r.knob == *k).filter_map(|r| total_error(r, observable)).collect();
                chart
                    .draw_series(LineSeries::new(series.clone(), color.stroke_width(2)))
                    .map_err(|x| e(format!("{x:?}")))?
                    .label(*k)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
                chart
                    .draw_series(series.iter().map(|p| Circle::new(*p, 4, color.filled())))
                    .map_err(|x| e(format!("{x:?}")))?;
            }
            chart
                .configure_series_labels()
                .border_style(BLACK)
                .background_style(WHITE.mix(0.9))
                .draw()
                .map_err(|x| e(format!("{x:?}")))?;
            root.present().map_err(|x| e(format!("{x:?}")))?;
        }};
    }
    if png {
        draw!(BitMapBackend::new(path, (800, 600)));
    } else {
        draw!(SVGBackend::new(path, (800, 600)));
    }
    Ok(())
}

/// The printed table of one observable.
pub fn human(rows: &[CostRow], observable: &str) -> String {
    let mut s = format!(
        "{:28} {:>10} {:>9} {:>12}   {:28} {:28}\n",
        "knob = value", "wall (s)", "coll/1e6", "part-steps", observable, "bias (systematic)"
    );
    for r in rows {
        if let Some(err) = &r.error {
            s.push_str(&format!("{:28} skipped: {err}\n", format!("{} = {}", r.knob, r.value)));
            continue;
        }
        let e = r.observables.get(observable).map_or("—".into(), |e| e.to_string());
        let b = r.bias.get(observable).map_or("—".into(), |b| b.to_string());
        s.push_str(&format!(
            "{:28} {:>10.2} {:>9.2} {:>12.3e}   {:28} {:28}\n",
            format!("{} = {}", r.knob, r.value),
            r.wall_seconds,
            r.collisions as f64 / 1e6,
            r.particle_steps,
            e,
            b
        ));
    }
    s
}
