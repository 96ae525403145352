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

/// The setup fields a reference needs: (cells, N, α, Δs, splitting).
#[derive(Deserialize)]
#[serde(untagged)]
enum ReferenceSetup {
    /// The typed setup (its physics, domain and dynamics).
    Typed { physics: RefPhysics, domain: crate::domain::Domain, dynamics: RefDynamics },
    /// A summary.json written before the setup was typed (flat fields).
    Flat { layers: u32, particles: u64, alpha: f64, time_step: f64, splitting: Splitting },
}

#[derive(Deserialize)]
struct RefPhysics {
    /// Absent before disks existed: spheres.
    #[serde(default)]
    dimension: crate::dimension::Dimension,
    particles: u64,
    alpha: f64,
}

#[derive(Deserialize)]
struct RefDynamics {
    time_step: f64,
    splitting: Splitting,
}

impl ReferenceSetup {
    fn fields(&self) -> (u32, u64, f64, f64, Splitting) {
        match self {
            ReferenceSetup::Typed { physics: p, domain, dynamics: d } => {
                (domain.cells(), p.particles, p.alpha, d.time_step, d.splitting)
            }
            ReferenceSetup::Flat { layers, particles, alpha, time_step, splitting } => {
                (*layers, *particles, *alpha, *time_step, *splitting)
            }
        }
    }

    /// Spheres or disks (the flat layout predates disks: spheres).
    fn dimension(&self) -> crate::dimension::Dimension {
        match self {
            ReferenceSetup::Typed { physics, .. } => physics.dimension,
            ReferenceSetup::Flat { .. } => crate::dimension::Dimension::Three,
        }
    }
}

#[derive(Deserialize)]
struct ReferenceResults {
    observables: BTreeMap<String, Estimate>,
}

/// T_h and its standard error from the run at `path`, checked against the
/// scene's dimension, N, α, Δs and splitting.
pub(super) fn read(
    path: &Path,
    d: crate::dimension::Dimension,
    n: u64,
    alpha: f64,
    dt: f64,
    split: Splitting,
) -> Result<(f64, f64), SceneError> {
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
    let (layers, particles, ref_alpha, time_step, splitting) = v.setup.fields();
    if layers != 1 {
        return Err(bad(format!("the reference must be a homogeneous run (it has {layers} layers)")));
    }
    if v.setup.dimension() != d {
        return Err(bad(format!(
            "the reference is of {}, this scene of {}",
            v.setup.dimension().particles_name(),
            d.particles_name()
        )));
    }
    if particles != n {
        return Err(bad(format!(
            "the reference has N = {particles}, this scene N = {n}; the 1/N terms of the collision rate differ"
        )));
    }
    if ref_alpha != alpha || time_step != dt {
        return Err(bad(format!(
            "alpha = {ref_alpha} and time_step = {time_step} there, {alpha} and {dt} here; they must be equal"
        )));
    }
    if splitting != split {
        return Err(bad(format!("its splitting is {splitting:?}, this scene's {split:?}")));
    }
    match v.results.observables.get("temperature") {
        Some(t) if t.mean > 0.0 && t.mean.is_finite() => Ok((t.mean, t.stderr)),
        _ => Err(bad("it has no measured temperature".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both layouts of summary.json are read: the typed setup, and the flat
    /// one of runs made before it (their results are as good).
    #[test]
    fn typed_and_flat_summaries_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let results = r#""results": {"observables": {"temperature": {"mean": 0.49, "stderr": 0.001}}}"#;
        let typed = format!(
            r#"{{"setup": {{"physics": {{"particles": 400, "alpha": 0.9}}, "domain": "single", "dynamics": {{"time_step": 0.01, "splitting": "strang"}}}}, {results}}}"#
        );
        let flat = format!(
            r#"{{"setup": {{"layers": 1, "particles": 400, "alpha": 0.9, "time_step": 0.01, "splitting": "strang"}}, {results}}}"#
        );
        for (name, text) in [("typed", typed), ("flat", flat)] {
            let p = dir.path().join(format!("{name}.json"));
            std::fs::write(&p, text).unwrap();
            let spheres = crate::dimension::Dimension::Three;
            assert_eq!(read(&p, spheres, 400, 0.9, 0.01, Splitting::Strang).unwrap(), (0.49, 0.001), "{name}");
            let e = read(&p, spheres, 500, 0.9, 0.01, Splitting::Strang).unwrap_err().to_string();
            assert!(e.contains("N = 400"), "{name}: {e}");
            // Both layouts predate disks: they are spheres.
            let e = read(&p, crate::dimension::Dimension::Two, 400, 0.9, 0.01, Splitting::Strang).unwrap_err();
            assert!(e.to_string().contains("the reference is of hard spheres"), "{name}: {e}");
        }
    }
}
