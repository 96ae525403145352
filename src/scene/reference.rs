//! Reading the homogeneous reference of ε from another run's `summary.json`
//! (`observe.reference`), typed: only the fields it needs, each checked.
//! A valid reference is a homogeneous run (a single layer) with the same N,
//! α, Δs and splitting as the scene, since the 1/N terms of the collision
//! rate and the splitting bias of the steady temperature are as large as the
//! ε being measured (docs/method.md §4).

use super::{SceneError, Splitting, invalid};
use crate::stats::Estimate;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Deserialize)]
struct Summary {
    setup: ReferenceSetup,
    results: ReferenceResults,
}

#[derive(Deserialize)]
struct ReferenceSetup {
    layers: u32,
    particles: u64,
    alpha: f64,
    time_step: f64,
    splitting: Splitting,
}

#[derive(Deserialize)]
struct ReferenceResults {
    observables: BTreeMap<String, Estimate>,
}

/// T_h and its standard error from the run at `path`, checked against the
/// scene's N, α, Δs and splitting.
pub(super) fn read(path: &Path, n: u64, alpha: f64, dt: f64, split: Splitting) -> Result<(f64, f64), SceneError> {
    let bad = |problem: String| {
        invalid(
            "observe.reference",
            path.display(),
            problem,
            "run the homogeneous reference scene with the same N, alpha, time_step and splitting first",
        )
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it ({e})")))?;
    let v: Summary = serde_json::from_str(&text).map_err(|e| bad(format!("not a granwgpu summary.json ({e})")))?;
    let s = &v.setup;
    if s.layers != 1 {
        return Err(bad(format!("the reference must be a homogeneous run (it has {} layers)", s.layers)));
    }
    if s.particles != n {
        return Err(bad(format!(
            "the reference has N = {}, this scene N = {n}; the 1/N terms of the collision rate differ",
            s.particles
        )));
    }
    if s.alpha != alpha || s.time_step != dt {
        return Err(bad(format!(
            "alpha = {} and time_step = {} there, {alpha} and {dt} here; they must be equal",
            s.alpha, s.time_step
        )));
    }
    if s.splitting != split {
        return Err(bad(format!("its splitting is {:?}, this scene's {split:?}", s.splitting)));
    }
    match v.results.observables.get("temperature") {
        Some(t) if t.mean > 0.0 && t.mean.is_finite() => Ok((t.mean, t.stderr)),
        _ => Err(bad("it has no measured temperature".into())),
    }
}
