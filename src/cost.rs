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
//!
//! Convergence: a knob h whose systematic error has a known order p,
//!
//!   O(h) ≈ O₀ + c h^p,   p = 2 for Δs with Strang splitting and for Δx
//!   (DSMC's cell-size error), p = 1 for Δs with Lie splitting,
//!   p = −1 for N̄_c (correlations ∝ 1/N̄_c),
//!
//! is fitted by weighted least squares in x = h^p over its values; O₀ is the
//! converged value, c the bias per unit of h^p, and with a tolerance τ the
//! cheapest value keeping |c| h^p ≤ τ is reported (central c, and the
//! conservative |c| + 2σ_c). Identical runs (a knob value equal to the
//! scene's own) are run once.

use crate::fit::Line;
use crate::scene::{Scene, Setup, Splitting};
use crate::simulation::{Backend, Outcome, RunOptions, Simulation};
use crate::stats::Estimate;

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// What the biases are measured against.
pub enum Reference {
    /// The scene's theory (`observe::theory_references`): first-Sonine a2,
    /// ζ*, ν* and T_h = 1/2 for a smooth undriven gas, the rough-sphere or
    /// white-noise values for a scene with one of those effects.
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

/// The scene with `sets` applied, resolved.
fn setup_with(scene: &Scene, sets: &[String]) -> anyhow::Result<Setup> {
    Ok(Scene::parse(&toml::to_string(scene)?, Path::new("cost"), sets)?.resolve()?)
}

fn theory_values(s: &Setup) -> BTreeMap<String, Estimate> {
    crate::observe::theory_references(s).into_iter().map(|(k, v)| (k, Estimate::new(v, 0.0))).collect()
}

/// Runs `s`; returns the outcome and its particle-steps.
fn run_one(s: Setup, backend: Backend, adapter: Option<&str>) -> anyhow::Result<(Outcome, f64)> {
    let ps = s.physics.particles as f64 * s.execution.trajectories as f64;
    let mut sim = Simulation::with_adapter(s, backend, adapter)?;
    let o = sim.run(&RunOptions::default())?;
    let steps = o.steps_done as f64;
    Ok((o, ps * steps))
}

/// One `--vary KEY=V1,V2,…`: the scene key and its values.
pub fn parse_vary(v: &str) -> anyhow::Result<(String, Vec<String>)> {
    let (k, vals) = v
        .split_once('=')
        .filter(|(k, vals)| !k.trim().is_empty() && !vals.trim().is_empty())
        .ok_or_else(|| anyhow::anyhow!("--vary {v}: expected KEY=V1,V2,... e.g. dynamics.time_step=0.02,0.01"))?;
    Ok((k.trim().to_string(), vals.split(',').map(|x| x.trim().to_string()).collect()))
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
            Some(run_one(setup_with(scene, sets)?, backend, adapter)?.0.results.observables)
        }
    };
    let mut rows = Vec::new();
    // Resolved setup (its Debug form) → its run: a value equal to the scene's own runs once.
    let mut done: BTreeMap<String, (Outcome, f64)> = BTreeMap::new();
    for (key, values) in vary {
        for v in values {
            let set = format!("{key}={v}");
            eprintln!("{set}");
            let run = setup_with(scene, std::slice::from_ref(&set)).and_then(|s| {
                let k = format!("{s:?}");
                if let Some(x) = done.get(&k) {
                    eprintln!("  the same run as an earlier value: reused");
                    return Ok((s, x.clone()));
                }
                let x = run_one(s.clone(), backend, adapter)?;
                done.insert(k, x.clone());
                Ok((s, x))
            });
            let (setup, (o, ps)) = match run {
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
            let refs = reference_obs.clone().unwrap_or_else(|| theory_values(&setup));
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

/// Order p of a knob's systematic error, O(h) ≈ O₀ + c h^p (module docs);
/// None for knobs without one (trajectories, sampling length, precision).
pub fn error_order(key: &str, splitting: Splitting) -> Option<f64> {
    match key {
        "dynamics.time_step" => Some(match splitting {
            Splitting::Strang => 2.0,
            Splitting::Lie => 1.0,
        }),
        "geometry.layer_width" => Some(2.0),
        "geometry.particles_per_cell" => Some(-1.0),
        _ => None,
    }
}

/// The accuracy asked of one observable: |bias| ≤ `abs`, or ≤ `rel` × |O₀|.
#[derive(Clone, Copy, Debug, Serialize)]
pub enum Tolerance {
    Abs(f64),
    Rel(f64),
}

impl std::str::FromStr for Tolerance {
    type Err = String;
    /// `5%` (relative) or `1e-4` (absolute).
    fn from_str(t: &str) -> Result<Self, String> {
        let t = t.trim();
        let (num, rel) = t.strip_suffix('%').map_or((t, false), |n| (n, true));
        match num.trim().parse::<f64>() {
            Ok(v) if v > 0.0 && v.is_finite() => Ok(if rel { Tolerance::Rel(v / 100.0) } else { Tolerance::Abs(v) }),
            _ => Err(format!("{t}: expected a positive number, or a percentage like 5%")),
        }
    }
}

/// The fit O(h) = O₀ + c h^p of one knob and observable.
#[derive(Clone, Debug, Serialize)]
pub struct Convergence {
    pub knob: String,
    pub observable: String,
    pub order: f64,
    /// O₀: the value extrapolated to no bias (h → 0, or h → ∞ when p < 0).
    pub converged: Estimate,
    /// c: the bias per unit of h^p.
    pub coefficient: Estimate,
    pub chi2_per_dof: Option<f64>,
    pub points: usize,
    /// The bias allowed (absolute; from `tolerance`).
    pub allowed_bias: Option<f64>,
    /// The cheapest h with |c| h^p ≤ allowed (largest h for p > 0, smallest
    /// for p < 0); None when c is zero.
    pub cheapest: Option<f64>,
    /// The same with |c| + 2σ_c: the cheapest h that stays within the
    /// tolerance unless c is more than 2σ above its estimate.
    pub cheapest_2sigma: Option<f64>,
}

/// Fits every knob of `rows` that has an error order (at least two values).
pub fn convergence(
    rows: &[CostRow],
    observable: &str,
    splitting: Splitting,
    tolerance: Option<Tolerance>,
) -> Vec<Convergence> {
    let mut knobs: Vec<&str> = rows.iter().map(|r| r.knob.as_str()).collect();
    knobs.dedup();
    let mut out = Vec::new();
    for knob in knobs {
        let Some(p) = error_order(knob, splitting) else { continue };
        let (mut x, mut y, mut e) = (Vec::new(), Vec::new(), Vec::new());
        for r in rows.iter().filter(|r| r.knob == knob && r.error.is_none()) {
            if let (Ok(h), Some(o)) = (r.value.parse::<f64>(), r.observables.get(observable))
                && h > 0.0
                && o.stderr > 0.0
            {
                x.push(h.powf(p));
                y.push(o.mean);
                e.push(o.stderr);
            }
        }
        let Some(line) = Line::fit(&x, &y, &e) else { continue };
        let converged = Estimate::new(line.a, line.var_a.sqrt());
        let coefficient = Estimate::new(line.b, line.var_b.sqrt());
        let allowed = tolerance.map(|t| match t {
            Tolerance::Abs(a) => a,
            Tolerance::Rel(r) => r * converged.mean.abs(),
        });
        // |c| h^p ≤ allowed ⇔ h^p ≤ allowed/|c|.
        let cheapest = |c: f64| allowed.filter(|_| c > 0.0).map(|a| (a / c).powf(1.0 / p));
        out.push(Convergence {
            knob: knob.to_string(),
            observable: observable.to_string(),
            order: p,
            converged,
            coefficient,
            chi2_per_dof: (line.dof > 0).then(|| line.chi2 / line.dof as f64),
            points: x.len(),
            allowed_bias: allowed,
            cheapest: cheapest(coefficient.mean.abs()),
            cheapest_2sigma: cheapest(coefficient.mean.abs() + 2.0 * coefficient.stderr),
        });
    }
    out
}

/// The printed convergence fits.
pub fn human_convergence(fits: &[Convergence]) -> String {
    let mut s = String::new();
    for f in fits {
        s.push_str(&format!(
            "{} = {} + c h^{}: c = {} ({} points, chi2/dof {})",
            f.observable,
            f.converged,
            f.order,
            f.coefficient,
            f.points,
            f.chi2_per_dof.map_or("—".into(), |c| format!("{c:.2}"))
        ));
        s.push_str(&format!("   [h = {}]\n", f.knob));
        if let Some(a) = f.allowed_bias {
            let side = if f.order > 0.0 { "at most" } else { "at least" };
            let v = |h: Option<f64>| h.map_or("any".into(), |h| format!("{h:.4}"));
            s.push_str(&format!(
                "  |bias| <= {a:.3e}: {} {side} {} (central c), {} (c + 2 sigma)\n",
                f.knob,
                v(f.cheapest),
                v(f.cheapest_2sigma)
            ));
        }
    }
    s
}

/// cost.csv, cost.json and the error-against-time plot of `observable`.
pub fn write(dir: &Path, rows: &[CostRow], fits: &[Convergence], observable: &str) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    crate::files::write_atomic(&dir.join("convergence.json"), serde_json::to_string_pretty(fits)?.as_bytes())?;
    crate::files::write_atomic(&dir.join("cost.json"), serde_json::to_string_pretty(rows)?.as_bytes())?;
    let names: Vec<String> =
        rows.iter().find(|r| r.error.is_none()).map(|r| r.observables.keys().cloned().collect()).unwrap_or_default();
    let mut header: Vec<String> =
        ["knob", "value", "wall_seconds", "collisions", "particle_steps"].map(String::from).to_vec();
    for n in &names {
        header.extend([n.clone(), format!("{n}_stderr"), format!("{n}_bias"), format!("{n}_bias_error")]);
    }
    let records: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut rec = vec![
                r.knob.clone(),
                r.value.to_string(),
                r.wall_seconds.to_string(),
                r.collisions.to_string(),
                r.particle_steps.to_string(),
            ];
            for n in &names {
                let e = r.observables.get(n).copied().unwrap_or_default();
                let b = r.bias.get(n).map_or((f64::NAN, f64::NAN), |b| (b.mean, b.stderr));
                rec.extend([e.mean, e.stderr, b.0, b.1].map(|x| x.to_string()));
            }
            rec
        })
        .collect();
    crate::files::write_csv_records(&dir.join("cost.csv"), &header, &records)?;
    plot(&dir.join("cost"), rows, observable)?;
    Ok(())
}

/// Total error √(bias² + σ²) of `observable` against wall time, log-log.
fn total_error(r: &CostRow, observable: &str) -> Option<(f64, f64)> {
    let e = r.observables.get(observable)?;
    let b = r.bias.get(observable).map_or(0.0, |b| b.mean);
    Some((r.wall_seconds, (b * b + e.stderr * e.stderr).sqrt()))
}

fn plot(stem: &Path, rows: &[CostRow], observable: &str) -> anyhow::Result<()> {
    let mut knobs: Vec<&str> = rows.iter().map(|r| r.knob.as_str()).collect();
    knobs.dedup();
    let series = knobs
        .iter()
        .map(|k| {
            let pts = rows.iter().filter(|r| r.knob == *k).filter_map(|r| total_error(r, observable));
            (k.to_string(), pts.filter(|p| p.0 > 0.0 && p.1 > 0.0).collect())
        })
        .collect();
    let title = format!("error of {observable} against cost");
    crate::plot::write_curves(
        stem,
        &crate::plot::Curves { title: &title, x_label: "wall time (s)", y_label: "sqrt(bias^2 + stderr^2)", series },
    )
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

#[cfg(test)]
mod tests {
    use super::*;

    use crate::theory;

    fn shipped(name: &str) -> Setup {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name);
        Scene::load(&path, &[]).unwrap().resolve().unwrap()
    }

    /// `cost --reference theory` measures each scene against its own theory:
    /// the white-noise a2 and T for a driven gas, the rough-sphere ratio for
    /// rough spheres, never the free smooth HCS values.
    #[test]
    fn theory_reference_follows_the_scene_effects() {
        let wn = shipped("white-noise.toml");
        let t = theory_values(&wn);
        assert_eq!(t["a2"].mean, theory::a2_white_noise(wn.physics.alpha));
        assert_ne!(t["a2"].mean, theory::a2(wn.physics.alpha));
        assert!(t.contains_key("temperature") && !t.contains_key("zeta_star"), "{t:?}");
        let rough = shipped("rough-hcs.toml");
        let t = theory_values(&rough);
        assert_eq!(t["temperature_ratio"].mean, rough.rough().unwrap().temperature_ratio());
        assert!(!t.contains_key("a2") && !t.contains_key("zeta_star"), "{t:?}");
        let smooth = shipped("homogeneous.toml");
        assert_eq!(theory_values(&smooth)["a2"].mean, theory::a2(smooth.physics.alpha));
    }

    fn row(knob: &str, h: f64, mean: f64) -> CostRow {
        CostRow {
            knob: knob.into(),
            value: h.to_string(),
            wall_seconds: 1.0,
            collisions: 1,
            particle_steps: 1.0,
            observables: [("epsilon".to_string(), Estimate::new(mean, 0.01))].into(),
            bias: BTreeMap::new(),
            error: None,
        }
    }

    #[test]
    fn convergence_fit_recovers_the_order_and_the_cheapest_value() {
        // ε(Δx) = 1 + 3 Δx² exactly; Δs with Lie: ε = 2 − 0.5 Δs; N̄_c: 1 + 4/N̄_c.
        let mut rows: Vec<CostRow> =
            [0.05, 0.1, 0.2, 0.4].iter().map(|&h| row("geometry.layer_width", h, 1.0 + 3.0 * h * h)).collect();
        rows.extend([0.01, 0.02, 0.04].iter().map(|&h| row("dynamics.time_step", h, 2.0 - 0.5 * h)));
        rows.extend([10.0, 40.0, 160.0].iter().map(|&h| row("geometry.particles_per_cell", h, 1.0 + 4.0 / h)));
        rows.push(row("run.trajectories", 8.0, 1.0));
        let fits = convergence(&rows, "epsilon", Splitting::Lie, Some(Tolerance::Abs(0.03)));
        assert_eq!(fits.len(), 3, "trajectories has no error order");
        let dx = &fits[0];
        assert_eq!((dx.order, dx.points), (2.0, 4));
        assert!((dx.converged.mean - 1.0).abs() < 1e-12 && (dx.coefficient.mean - 3.0).abs() < 1e-10);
        // 3 h² = 0.03 at h = 0.1; the 2σ bound is stricter.
        assert!((dx.cheapest.unwrap() - 0.1).abs() < 1e-9);
        assert!(dx.cheapest_2sigma.unwrap() < 0.1);
        let ds = &fits[1];
        assert_eq!(ds.order, 1.0);
        assert!((ds.coefficient.mean + 0.5).abs() < 1e-10 && (ds.cheapest.unwrap() - 0.06).abs() < 1e-9);
        let nc = &fits[2];
        // 4/N̄_c ≤ 0.03 needs N̄_c ≥ 133.3.
        assert_eq!(nc.order, -1.0);
        assert!((nc.cheapest.unwrap() - 400.0 / 3.0).abs() < 1e-6);
        assert!(nc.cheapest_2sigma.unwrap() > nc.cheapest.unwrap());
        assert!(matches!("5%".parse(), Ok(Tolerance::Rel(r)) if (r - 0.05f64).abs() < 1e-15));
        assert!(matches!(" 1e-4 ".parse(), Ok(Tolerance::Abs(a)) if a == 1e-4));
        assert!("-3%".parse::<Tolerance>().is_err() && "five".parse::<Tolerance>().is_err());
        let (k, v) = parse_vary("dynamics.time_step = 0.02, 0.01").unwrap();
        assert_eq!((k.as_str(), v), ("dynamics.time_step", vec!["0.02".to_string(), "0.01".into()]));
        assert!(parse_vary("dynamics.time_step").unwrap_err().to_string().contains("KEY=V1,V2"));
        assert!(parse_vary("=0.1").is_err());
        // Relative: 5 % of O₀ = 1 is 0.05.
        let rel = convergence(&rows, "epsilon", Splitting::Strang, Some(Tolerance::Rel(0.05)));
        assert!((rel[0].allowed_bias.unwrap() - 0.05).abs() < 1e-12);
        assert_eq!(rel[1].order, 2.0, "Strang's Δs error is second order");
    }
}
