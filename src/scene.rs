//! Scene files: what to simulate.
//!
//! A scene is a versioned TOML file (format version 1). Unknown keys are
//! rejected, every field has a documented default, and [`Scene::resolve`] turns
//! the file into a [`Setup`] of typed, validated values, or into an error that
//! names the field, the value, the allowed range and a fix.
//!
//! ```toml
//! version = 1
//! [system]
//! alpha = 0.9
//! [geometry]
//! kind = "layers"            # or "homogeneous"
//! layer_width = 0.04
//! length_over_lc = 0.9       # or length = 5.12
//! particles_per_cell = 100
//! [dynamics]
//! representation = "steady"  # or "cooling"
//! time_step = 0.01
//! [run]
//! trajectories = 8
//! equilibrate = { collisions_per_particle = 100 }
//! sample = { collisions_per_particle = 400 }
//! [observe]
//! every = 10
//! profiles = true
//! modes = 3
//! ```
//!
//! Units are those of SPEC §1: lengths in ℓ0 = 1/(nσ²), velocities in
//! v_h = (2T_h/m)^{1/2}, times in ℓ0/v_h, m = 1, so T_h = 1/2.

use crate::{rng, theory};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The only scene format version this build reads.
pub const FORMAT_VERSION: u32 = 1;

/// Mean free path λ = 1/(√2 π n σ²) in units of ℓ0.
pub const MEAN_FREE_PATH: f64 = 0.225_079_079_039_276_7;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read scene file {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("scene file {path} is not valid TOML: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("scene: {0}")]
    Format(String),
    #[error("scene: {field} = {value}: {problem}. Fix: {fix}")]
    Invalid { field: &'static str, value: String, problem: String, fix: String },
    #[error("--set {0}: expected KEY=VALUE, e.g. --set run.trajectories=16")]
    BadOverride(String),
}

fn invalid(
    field: &'static str,
    value: impl ToString,
    problem: impl Into<String>,
    fix: impl Into<String>,
) -> SceneError {
    SceneError::Invalid { field, value: value.to_string(), problem: problem.into(), fix: fix.into() }
}

/// The scene file, as written. Field docs state the default and the meaning.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Format version; required, must be 1.
    pub version: Option<u32>,
    /// Free-text name, copied into the report. Default: the file stem.
    #[serde(default)]
    pub name: Option<String>,
    /// Free-text description. Default: none.
    #[serde(default)]
    pub description: Option<String>,
    pub system: System,
    pub geometry: Geometry,
    #[serde(default)]
    pub dynamics: Dynamics,
    #[serde(default)]
    pub run: Run,
    #[serde(default)]
    pub observe: Observe,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct System {
    /// Coefficient of normal restitution α, 0 < α ≤ 1. Required.
    pub alpha: f64,
    /// Temperature of the initial state. Default 0.5 (= T_h, so v_h = 1).
    #[serde(default = "default_half")]
    pub initial_temperature: f64,
    /// Initial velocity distribution: "maxwellian" (default) or "shell" (all
    /// speeds equal, isotropic directions; a2 = −2/5), for relaxation tests.
    #[serde(default)]
    pub initial_distribution: InitialDistribution,
}

fn default_half() -> f64 {
    0.5
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum InitialDistribution {
    #[default]
    Maxwellian,
    Shell,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// "homogeneous" (one cell, no positions) or "layers" (M parallel layers
    /// of width Δx along x, periodic over L_x). Required.
    pub kind: GeometryKind,
    /// Particles per trajectory N. Required for a homogeneous cell; for
    /// layers, give this or `particles_per_cell` (not both): then N̄_c = N/M
    /// need not be whole, which keeps N (hence the physics of the
    /// fluctuations) fixed while Δx is varied.
    pub particles: Option<u64>,
    /// Layers only: layer width Δx in ℓ0. Default 0.04 (the paper's).
    pub layer_width: Option<f64>,
    /// Layers only: L_x in ℓ0; must be a whole number of layers. Give this or
    /// `length_over_lc`.
    pub length: Option<f64>,
    /// Layers only: L_x as a fraction of the first-Sonine L_c(α); rounded to the
    /// nearest whole number of layers (the report gives the L_x actually used).
    pub length_over_lc: Option<f64>,
    /// Layers only: mean particles per layer N̄_c, so N = N̄_c M. Default 100
    /// (the paper's) when `particles` is not given either.
    pub particles_per_cell: Option<u64>,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum GeometryKind {
    Homogeneous,
    Layers,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Dynamics {
    /// "steady" (default): the steady representation of the HCS, velocities
    /// grow as e^{γs} between collisions, γ = ζ0/2 (SPEC §3). "cooling": real
    /// time, the gas cools by Haff's law.
    #[serde(default)]
    pub representation: Representation,
    /// Time step Δs in ℓ0/v_h. Default 0.01. Must be well below the mean free
    /// time ≈ 0.2.
    #[serde(default = "default_dt")]
    pub time_step: f64,
    /// Operator splitting of flight and collisions: "strang" (default; half
    /// flight, collide, half flight, O(Δs²) bias) or "lie" (flight then
    /// collide, O(Δs) bias).
    #[serde(default)]
    pub splitting: Splitting,
    /// Steady only: the injection rate ζ0 = 2γ. Default: first-Sonine ζ*(α),
    /// which makes the steady temperature ≈ T_h = 1/2.
    pub zeta0: Option<f64>,
    /// Steady only: remove each trajectory's centre-of-mass velocity every this
    /// many steps (0 disables it, for tests only). Default 10.
    #[serde(default = "default_recentre")]
    pub recentre_every: u64,
    /// Particle arithmetic of the CPU engine: "f64" (default, the reference)
    /// or "f32" (the GPU's precision). The GPU engine always computes in f32.
    /// Totals are accumulated in f64 either way.
    #[serde(default)]
    pub precision: Precision,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    #[default]
    F64,
}

fn default_dt() -> f64 {
    0.01
}
fn default_recentre() -> u64 {
    10
}

impl Default for Dynamics {
    fn default() -> Self {
        Dynamics {
            representation: Representation::default(),
            time_step: default_dt(),
            splitting: Splitting::default(),
            zeta0: None,
            recentre_every: default_recentre(),
            precision: Precision::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Representation {
    #[default]
    Steady,
    Cooling,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Splitting {
    #[default]
    Strang,
    Lie,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// Independent trajectories. Default 4.
    #[serde(default = "default_trajectories")]
    pub trajectories: u32,
    /// Seed of the counter-based RNG. Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Worker threads for the CPU engine; 0 (default) = all cores. The result
    /// does not depend on it.
    #[serde(default)]
    pub threads: usize,
    /// Wall-clock seconds between checkpoints (`DIR/checkpoint.bin`, written
    /// atomically at a sample time); `granwgpu run --resume DIR` continues
    /// from the last one. 0 disables them. Default 300.
    #[serde(default = "default_checkpoint")]
    pub checkpoint_seconds: f64,
    /// How long to run before averaging. Default 50 collisions per particle.
    #[serde(default = "default_equilibrate")]
    pub equilibrate: Duration,
    /// How long to average. Default 200 collisions per particle.
    #[serde(default = "default_sample")]
    pub sample: Duration,
    /// Accuracy target: sample until the standard error of `observable`
    /// reaches it, `run.sample` being the most it may take. Default: none.
    #[serde(default)]
    pub target: Option<Target>,
}

/// `target = { observable = "epsilon", rel_error = 0.05 }` (or `abs_error`).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// An observable of the report (`epsilon`, `temperature`, `a2`, `zeta_star`, …).
    pub observable: String,
    /// Standard error relative to |mean|.
    pub rel_error: Option<f64>,
    /// Standard error in the observable's own units.
    pub abs_error: Option<f64>,
}

fn default_checkpoint() -> f64 {
    300.0
}
fn default_trajectories() -> u32 {
    4
}
fn default_seed() -> u64 {
    1
}
fn default_equilibrate() -> Duration {
    Duration { collisions_per_particle: Some(50.0), ..Duration::default() }
}
fn default_sample() -> Duration {
    Duration { collisions_per_particle: Some(200.0), ..Duration::default() }
}

impl Default for Run {
    fn default() -> Self {
        Run {
            trajectories: default_trajectories(),
            seed: default_seed(),
            threads: 0,
            checkpoint_seconds: default_checkpoint(),
            equilibrate: default_equilibrate(),
            sample: default_sample(),
            target: None,
        }
    }
}

/// A length of run: exactly one of the three.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Duration {
    /// In time units ℓ0/v_h (of the representation's own clock).
    pub time: Option<f64>,
    /// In expected collisions per particle (2 × collisions / N), converted to
    /// steps with the first-Sonine collision frequency; the report gives the
    /// number actually counted.
    pub collisions_per_particle: Option<f64>,
    /// In steps.
    pub steps: Option<u64>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Observe {
    /// Sampling period in steps. Default 10.
    #[serde(default = "default_every")]
    pub every: u64,
    /// Velocity moments ⟨c²⟩, ⟨c⁴⟩ and a2. Default true.
    #[serde(default = "default_true")]
    pub moments: bool,
    /// Per-layer density, flow velocity and temperature. Layers only. Default false.
    #[serde(default)]
    pub profiles: bool,
    /// Number of transverse Fourier modes ω_k⊥, k = 2πn/L_x, n = 1..modes.
    /// Layers only. Default 0 (none).
    #[serde(default)]
    pub modes: u32,
    /// Reference temperature T_h of ε = E/E_h − 1, E_h = (3/2) N T_h, used when
    /// no `reference` run is given. Default 0.5 (first-Sonine T_h, which
    /// differs from the DSMC one by the Sonine error: use `reference` for ⟨ε⟩).
    #[serde(default = "default_half")]
    pub reference_temperature: f64,
    /// A `summary.json` of a homogeneous run with the same N, α, Δs and
    /// splitting, whose measured temperature becomes T_h (SPEC §4). Relative
    /// paths are taken from the scene file's folder. Default: none.
    pub reference: Option<PathBuf>,
}

fn default_every() -> u64 {
    10
}
fn default_true() -> bool {
    true
}

impl Default for Observe {
    fn default() -> Self {
        Observe {
            every: default_every(),
            moments: true,
            profiles: false,
            modes: 0,
            reference_temperature: default_half(),
            reference: None,
        }
    }
}

/// Everything a run needs, validated and in the engine's terms.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Setup {
    pub name: String,
    pub alpha: f64,
    pub initial_temperature: f64,
    pub initial_distribution: InitialDistribution,
    /// Particles per trajectory N.
    pub particles: u32,
    /// Number of layers M: 1 for the homogeneous cell (no positions at all);
    /// a layered scene may also have a single layer ([`Setup::is_layered`]).
    pub layers: u32,
    /// Layer width Δx (= L_x; 0 for the homogeneous cell).
    pub layer_width: f64,
    /// L_x (0 for the homogeneous cell).
    pub length: f64,
    /// N̄_c = N/M, the constant of the NTC normalisation.
    pub mean_per_cell: f64,
    /// The initial g_max of every layer ([`initial_gmax`] of T0).
    pub initial_gmax: f64,
    pub representation: Representation,
    pub time_step: f64,
    pub splitting: Splitting,
    pub precision: Precision,
    /// γ = ζ0/2 (0 in the cooling representation).
    pub gamma: f64,
    /// Steps between centre-of-mass removals (0 = never).
    pub recentre_every: u64,
    pub trajectories: u32,
    pub seed: u64,
    pub threads: usize,
    pub checkpoint_seconds: f64,
    pub equilibrate_steps: u64,
    pub sample_steps: u64,
    pub target: Option<Target>,
    pub sample_every: u64,
    pub moments: bool,
    pub profiles: bool,
    pub modes: u32,
    /// T_h of the ε reference and its standard error (0 for theory).
    pub reference_temperature: f64,
    pub reference_temperature_stderr: f64,
    /// Where T_h came from: "theory", "scene" or a path.
    pub reference_source: String,
    /// Non-fatal remarks the run report repeats.
    pub warnings: Vec<String>,
}

impl Setup {
    pub fn is_layered(&self) -> bool {
        self.layers > 1 || self.length > 0.0
    }
    pub fn total_steps(&self) -> u64 {
        self.equilibrate_steps + self.sample_steps
    }
}

impl Scene {
    /// Reads a scene file and applies `--set key=value` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
        let mut scene = Scene::parse(&text, path, overrides)?;
        if scene.name.is_none() {
            scene.name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        if let Some(r) = &scene.observe.reference
            && r.is_relative()
            && let Some(dir) = path.parent()
        {
            scene.observe.reference = Some(dir.join(r));
        }
        Ok(scene)
    }

    /// Parses scene text (`origin` only names it in errors).
    pub fn parse(text: &str, origin: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| SceneError::Syntax {
            path: origin.to_path_buf(),
            message: format!("\n{}", e.to_string().trim_end()),
        })?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        match table.get("version") {
            None => {
                return Err(SceneError::Format(
                    "missing `version`: add `version = 1` at the top of the scene file".into(),
                ));
            }
            Some(toml::Value::Integer(v)) if *v == FORMAT_VERSION as i64 => {}
            Some(v) => {
                return Err(SceneError::Format(format!(
                    "version = {v}: this build reads scene format version {FORMAT_VERSION} only"
                )));
            }
        }
        toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| SceneError::Format(e.to_string().trim().replace('\n', " ")))
    }

    /// Validates the scene and computes the run's [`Setup`].
    pub fn resolve(&self) -> Result<Setup, SceneError> {
        let mut warnings = Vec::new();
        let alpha = self.system.alpha;
        if !(alpha > 0.0 && alpha <= 1.0) {
            return Err(invalid(
                "system.alpha",
                alpha,
                "the coefficient of restitution must lie in (0, 1]",
                "choose 0 < alpha <= 1 (1 is elastic)",
            ));
        }
        let t0 = self.system.initial_temperature;
        if !(t0 > 0.0 && t0.is_finite()) {
            return Err(invalid(
                "system.initial_temperature",
                t0,
                "must be a positive finite number",
                "use 0.5 (the HCS temperature T_h in these units)",
            ));
        }

        // Geometry.
        let g = &self.geometry;
        let (particles, layers, layer_width, length) = match g.kind {
            GeometryKind::Homogeneous => {
                for (set, name) in [
                    (g.layer_width.is_some(), "geometry.layer_width"),
                    (g.length.is_some(), "geometry.length"),
                    (g.length_over_lc.is_some(), "geometry.length_over_lc"),
                    (g.particles_per_cell.is_some(), "geometry.particles_per_cell"),
                ] {
                    if set {
                        return Err(SceneError::Format(format!(
                            "{name} is for kind = \"layers\"; a homogeneous cell takes `particles` only"
                        )));
                    }
                }
                let n = g.particles.ok_or_else(|| {
                    SceneError::Format(
                        "geometry.particles is required for kind = \"homogeneous\" (e.g. particles = 10000)".into(),
                    )
                })?;
                check_particles("geometry.particles", n)?;
                (n, 1u64, 0.0, 0.0)
            }
            GeometryKind::Layers => {
                if g.particles.is_some() && g.particles_per_cell.is_some() {
                    return Err(SceneError::Format(
                        "give geometry.particles (N) or geometry.particles_per_cell (N̄_c), not both".into(),
                    ));
                }
                let dx = g.layer_width.unwrap_or(0.04);
                if !(dx > 0.0 && dx.is_finite()) {
                    return Err(invalid("geometry.layer_width", dx, "must be positive", "use 0.04 (the paper's)"));
                }
                if dx > MEAN_FREE_PATH {
                    warnings.push(format!(
                        "geometry.layer_width = {dx} exceeds the mean free path {MEAN_FREE_PATH:.4}: DSMC cells should be smaller"
                    ));
                }
                let m = match (g.length, g.length_over_lc) {
                    (Some(_), Some(_)) | (None, None) => {
                        return Err(SceneError::Format(
                            "give exactly one of geometry.length and geometry.length_over_lc".into(),
                        ));
                    }
                    (Some(l), None) => {
                        if !(l > 0.0 && l.is_finite()) {
                            return Err(invalid("geometry.length", l, "must be positive", "e.g. length = 5.12"));
                        }
                        let m = (l / dx).round();
                        if m < 1.0 || ((m * dx - l) / l).abs() > 1e-9 {
                            let near = (l / dx).round().max(1.0) * dx;
                            return Err(invalid(
                                "geometry.length",
                                l,
                                format!("L_x must be a whole number of layers of width {dx}"),
                                format!("use length = {near} or set length_over_lc"),
                            ));
                        }
                        m
                    }
                    (None, Some(r)) => {
                        if alpha >= 1.0 {
                            return Err(invalid(
                                "geometry.length_over_lc",
                                r,
                                "an elastic gas (alpha = 1) has no critical length",
                                "give geometry.length instead",
                            ));
                        }
                        if !(r > 0.0 && r.is_finite()) {
                            return Err(invalid("geometry.length_over_lc", r, "must be positive", "e.g. 0.9"));
                        }
                        (r * theory::critical_length(alpha) / dx).round().max(1.0)
                    }
                };
                let (n, nbar, field) = match g.particles {
                    Some(n) => (n, n as f64 / m, "geometry.particles"),
                    None => {
                        let nbar = g.particles_per_cell.unwrap_or(100);
                        (nbar * m as u64, nbar as f64, "geometry.particles_per_cell")
                    }
                };
                if nbar < 2.0 {
                    return Err(invalid(
                        field,
                        if g.particles.is_some() { n } else { nbar as u64 },
                        format!(
                            "a DSMC cell needs at least 2 particles on average to have collision pairs (N/M = {nbar})"
                        ),
                        "use 20 or more per layer (the paper uses 100)",
                    ));
                }
                if nbar < 10.0 {
                    warnings.push(format!("{nbar} particles per layer is small: DSMC correlations grow as 1/N̄_c"));
                }
                check_particles(field, n)?;
                (n, m as u64, dx, m * dx)
            }
        };
        let mean_per_cell = particles as f64 / layers as f64;

        // Dynamics.
        let d = &self.dynamics;
        let dt = d.time_step;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(invalid("dynamics.time_step", dt, "must be positive", "use 0.01"));
        }
        // Collisions per particle per step at the initial temperature.
        let nu0 = theory::collision_frequency(alpha) * (2.0 * t0).sqrt();
        let per_step = nu0 * dt;
        if per_step > 0.3 {
            return Err(invalid(
                "dynamics.time_step",
                dt,
                format!(
                    "each particle would collide {per_step:.2} times per step; DSMC needs a small fraction (the mean free time is {:.3})",
                    1.0 / nu0
                ),
                format!("use time_step <= {:.3} (0.01 is the usual choice)", 0.1 / nu0),
            ));
        }
        if per_step > 0.15 {
            warnings.push(format!(
                "dynamics.time_step = {dt}: {per_step:.2} collisions per particle per step, large for DSMC"
            ));
        }
        if g.kind == GeometryKind::Layers {
            // Fraction of particles with |v_x| Δs > Δx for a Maxwellian at T0:
            // erfc(Δx / (Δs √(2T0))).
            let frac = erfc(layer_width / (dt * (2.0 * t0).sqrt()));
            if frac > 1e-3 {
                return Err(invalid(
                    "dynamics.time_step",
                    dt,
                    format!(
                        "a fraction {frac:.1e} of the particles would cross more than one layer per step (layer_width = {layer_width})"
                    ),
                    // erfc(3.5) = 7.4e-7: below the warning's 1e-6 as well.
                    format!("use time_step <= {:.4} or wider layers", layer_width / (3.5 * (2.0 * t0).sqrt())),
                ));
            }
            if frac > 1e-6 {
                warnings.push(format!("a fraction {frac:.1e} of the particles crosses more than one layer per step"));
            }
        }
        let gamma = match d.representation {
            Representation::Steady => {
                let z0 = d.zeta0.unwrap_or_else(|| theory::zeta_star(alpha));
                if !(z0 >= 0.0 && z0.is_finite()) {
                    return Err(invalid("dynamics.zeta0", z0, "must be >= 0", "leave it out to use ζ*(α)"));
                }
                if alpha == 1.0 && z0 > 0.0 {
                    return Err(invalid(
                        "dynamics.zeta0",
                        z0,
                        "an elastic gas does not cool, so injected energy would grow without bound",
                        "use zeta0 = 0 or leave it out for alpha = 1",
                    ));
                }
                z0 / 2.0
            }
            Representation::Cooling => {
                if d.zeta0.is_some() {
                    return Err(SceneError::Format(
                        "dynamics.zeta0 is for representation = \"steady\"; a cooling run has no injection".into(),
                    ));
                }
                0.0
            }
        };

        check_candidate_budget(particles, layers, g.kind == GeometryKind::Layers, dt, t0, gamma, alpha)?;

        // Run.
        let r = &self.run;
        if !(r.checkpoint_seconds >= 0.0 && r.checkpoint_seconds.is_finite()) {
            return Err(invalid(
                "run.checkpoint_seconds",
                r.checkpoint_seconds,
                "must be a finite number of seconds >= 0",
                "use 300, or 0 to disable checkpoints",
            ));
        }
        if r.trajectories == 0 {
            return Err(invalid("run.trajectories", 0, "at least one trajectory is needed", "use 1 or more"));
        }
        let equilibrate_steps = self.duration_steps("run.equilibrate", &r.equilibrate, dt, t0, gamma, alpha)?;
        let sample_steps = self.duration_steps("run.sample", &r.sample, dt, t0, gamma, alpha)?;
        if sample_steps == 0 {
            return Err(invalid("run.sample", "0 steps", "nothing would be sampled", "sample for at least one step"));
        }

        if let Some(t) = &r.target {
            const KNOWN: [&str; 9] = [
                "epsilon",
                "temperature",
                "energy_per_particle",
                "sigma_e2",
                "n_sigma_e2",
                "a2",
                "zeta_star",
                "zeta",
                "collision_frequency",
            ];
            if !KNOWN.contains(&t.observable.as_str()) {
                return Err(invalid(
                    "run.target.observable",
                    &t.observable,
                    format!("not an observable a target can follow (one of {})", KNOWN.join(", ")),
                    "e.g. target = { observable = \"epsilon\", rel_error = 0.05 }",
                ));
            }
            match (t.rel_error, t.abs_error) {
                (Some(e), None) | (None, Some(e)) if e > 0.0 && e.is_finite() => {}
                _ => {
                    return Err(SceneError::Format(
                        "run.target: give exactly one of rel_error and abs_error, positive (e.g. rel_error = 0.05)"
                            .into(),
                    ));
                }
            }
            if d.representation == Representation::Steady
                && d.splitting == Splitting::Lie
                && matches!(t.observable.as_str(), "temperature" | "energy_per_particle")
                && let Some(rel) = t.rel_error
            {
                let bias = 1.0 - (-(gamma * dt)).exp();
                if rel < bias {
                    warnings.push(format!(
                        "run.target: rel_error = {rel} is below the Lie splitting's known bias of the steady {} (1 − e^(−γΔs) = {bias:.1e}): use splitting = \"strang\" or a smaller time_step",
                        t.observable
                    ));
                }
            }
        }

        // Observe.
        let o = &self.observe;
        if o.every == 0 {
            return Err(invalid("observe.every", 0, "the sampling period is in steps and must be >= 1", "use 10"));
        }
        if sample_steps < o.every {
            warnings.push(format!(
                "run.sample is {sample_steps} steps, shorter than observe.every = {}: one sample at the end",
                o.every
            ));
        }
        if g.kind == GeometryKind::Homogeneous && (o.profiles || o.modes > 0) {
            return Err(SceneError::Format(
                "observe.profiles and observe.modes need geometry.kind = \"layers\"; a homogeneous cell has no positions"
                    .into(),
            ));
        }
        if o.modes as u64 > layers / 2 {
            return Err(invalid(
                "observe.modes",
                o.modes,
                format!("only {} modes are resolved by {layers} layers", layers / 2),
                format!("use modes <= {}", layers / 2),
            ));
        }
        let (reference_temperature, reference_temperature_stderr, reference_source) = match &o.reference {
            Some(p) => {
                let (t, e) = read_reference(p, particles, alpha, dt, d.splitting)?;
                (t, e, p.display().to_string())
            }
            None => {
                let t = o.reference_temperature;
                if !(t > 0.0 && t.is_finite()) {
                    return Err(invalid("observe.reference_temperature", t, "must be positive", "use 0.5"));
                }
                (t, 0.0, if t == 0.5 { "theory".into() } else { "scene".into() })
            }
        };
        if g.kind == GeometryKind::Layers && d.representation == Representation::Steady && alpha < 1.0 {
            let lc = theory::critical_length(alpha);
            match theory::energy_relaxation_time(alpha, length) {
                None => warnings.push(format!(
                    "L_x = {length:.3} is beyond the first-Sonine L_c = {lc:.3}: expect velocity vortices (the run reports them)"
                )),
                Some(tau) => {
                    let eq = equilibrate_steps as f64 * dt;
                    if eq < 3.0 * tau {
                        warnings.push(format!(
                            "equilibration lasts {eq:.1} time units, under 3 tau_E = {:.1} (tau_E = 1/(2 zeta* dL) at L_x/L_c = {:.3}): near L_c the energy relaxes slowly; equilibrate longer or the run may not be stationary",
                            3.0 * tau,
                            length / lc
                        ));
                    }
                }
            }
        }
        if d.representation == Representation::Steady && d.recentre_every == 0 {
            warnings
                .push("dynamics.recentre_every = 0: the total momentum is amplified by e^{γs} without bound".into());
        }

        Ok(Setup {
            name: self.name.clone().unwrap_or_else(|| "scene".into()),
            alpha,
            initial_temperature: t0,
            initial_distribution: self.system.initial_distribution,
            particles: particles as u32,
            layers: layers as u32,
            layer_width,
            length,
            mean_per_cell,
            initial_gmax: initial_gmax(t0),
            representation: d.representation,
            time_step: dt,
            splitting: d.splitting,
            precision: d.precision,
            gamma,
            recentre_every: if d.representation == Representation::Steady { d.recentre_every } else { 0 },
            trajectories: r.trajectories,
            seed: r.seed,
            threads: r.threads,
            checkpoint_seconds: r.checkpoint_seconds,
            equilibrate_steps,
            sample_steps,
            target: r.target.clone(),
            sample_every: o.every,
            moments: o.moments,
            profiles: o.profiles,
            modes: o.modes,
            reference_temperature,
            reference_temperature_stderr,
            reference_source,
            warnings,
        })
    }

    fn duration_steps(
        &self,
        field: &'static str,
        d: &Duration,
        dt: f64,
        t0: f64,
        gamma: f64,
        alpha: f64,
    ) -> Result<u64, SceneError> {
        let given = [d.time.is_some(), d.collisions_per_particle.is_some(), d.steps.is_some()];
        if given.iter().filter(|g| **g).count() != 1 {
            return Err(SceneError::Format(format!(
                "{field}: give exactly one of time, collisions_per_particle, steps (e.g. {field} = {{ collisions_per_particle = 100 }})"
            )));
        }
        if let Some(s) = d.steps {
            return Ok(s);
        }
        let (value, time) = if let Some(t) = d.time {
            (t, t)
        } else {
            let c = d.collisions_per_particle.unwrap();
            (c, time_for_collisions(c, alpha, t0, gamma))
        };
        if !(value >= 0.0 && value.is_finite()) {
            return Err(invalid(field, value, "a duration must be a finite number >= 0", "use e.g. 100"));
        }
        let steps = (time / dt).ceil();
        if steps > 1e12 {
            return Err(invalid(field, value, "more than 10^12 steps", "shorten the run or raise time_step"));
        }
        Ok(steps as u64)
    }
}

/// Time for `c` collisions per particle (first-Sonine rates). Steady: the
/// temperature sits at T_st ≈ T0 only once equilibrated; we use ν*(α)·√(2·T_st)
/// with T_st = (ζ0/ζ*)²/2. Cooling: Haff's law gives
/// c(t) = (2ν0/ζ0) ln(1 + ζ0 t/2), so t = (2/ζ0)(e^{c ζ0/(2ν0)} − 1).
pub fn time_for_collisions(c: f64, alpha: f64, t0: f64, gamma: f64) -> f64 {
    let nu_star = theory::collision_frequency(alpha);
    if gamma > 0.0 {
        let t_st = (2.0 * gamma / theory::zeta_star(alpha)).powi(2) / 2.0;
        return c / (nu_star * (2.0 * t_st).sqrt());
    }
    let v0 = (2.0 * t0).sqrt();
    let nu0 = nu_star * v0;
    let zeta0 = theory::zeta_star(alpha) * v0;
    if zeta0 == 0.0 { c / nu0 } else { (2.0 / zeta0) * ((c * zeta0 / (2.0 * nu0)).exp() - 1.0) }
}

/// Initial |g|_max of a layer: 5 √(4T). Each component of g = v_i − v_j has
/// variance 2T, so this is 5√2 ≈ 7.1 standard deviations of one component,
/// or 2.9 times the root-mean-square |g| = √(6T); the engines raise the
/// running bound from there when a larger |g| is seen.
pub fn initial_gmax(temperature: f64) -> f64 {
    5.0 * (2.0 * 2.0 * temperature).sqrt()
}

/// Margin of the candidate budget for g_max raises above its initial value.
const CANDIDATE_MARGIN: f64 = 2.0;

/// The NTC candidates of one layer in one step, N_c (N_c − 1) π g_max Δs /
/// (2 N̄_c), must stay below [`rng::MAX_CANDIDATES`] (the random-number
/// blocks of its sequences); a layer beyond it stops the run as diverged.
/// Checked for the fullest layer (N̄_c + 5√N̄_c of a Poisson occupancy; all N
/// in the homogeneous cell) at the larger of T0 and the steady temperature,
/// with a margin of [`CANDIDATE_MARGIN`] for g_max raises.
fn check_candidate_budget(
    particles: u64,
    layers: u64,
    layered: bool,
    dt: f64,
    t0: f64,
    gamma: f64,
    alpha: f64,
) -> Result<(), SceneError> {
    let mean = particles as f64 / layers as f64;
    let fullest = if layered { (mean + 5.0 * mean.sqrt()).min(particles as f64) } else { mean };
    // The steady temperature scales as (ζ0/ζ*)² around T_h = 1/2.
    let t_steady = if gamma > 0.0 { 0.5 * (2.0 * gamma / theory::zeta_star(alpha)).powi(2) } else { 0.0 };
    let gmax = initial_gmax(t0.max(t_steady));
    let expected = fullest * (fullest - 1.0) * gmax * std::f64::consts::PI * dt / (2.0 * mean);
    let budget = rng::MAX_CANDIDATES as f64 / CANDIDATE_MARGIN;
    if expected > budget {
        let per_layer =
            if layered { "particles per layer (geometry.particles_per_cell)" } else { "geometry.particles" };
        return Err(invalid(
            "dynamics.time_step",
            dt,
            format!(
                "the fullest layer ({fullest:.0} particles) would draw about {expected:.2e} collision candidates per step; the random-number budget allows {} per layer and step ({budget:.2e} with the margin for g_max raises)",
                rng::MAX_CANDIDATES
            ),
            format!(
                "use time_step <= {:.2e}, fewer {per_layer}, or layers (geometry.kind = \"layers\") to split the cell",
                dt * budget / expected
            ),
        ));
    }
    Ok(())
}

fn check_particles(field: &'static str, n: u64) -> Result<(), SceneError> {
    if n < 2 {
        return Err(invalid(field, n, "at least 2 particles are needed for a collision", "use 1000 or more"));
    }
    if n > 50_000_000 {
        return Err(invalid(
            field,
            n,
            "more than 5 × 10^7 particles per trajectory",
            "use fewer particles and more trajectories",
        ));
    }
    Ok(())
}

/// Reads T_h from a homogeneous run's `summary.json` and checks that it is a
/// valid reference (SPEC §4: same N, α, Δs and splitting).
fn read_reference(path: &Path, n: u64, alpha: f64, dt: f64, split: Splitting) -> Result<(f64, f64), SceneError> {
    let bad = |problem: String| {
        invalid(
            "observe.reference",
            path.display(),
            problem,
            "run the homogeneous reference scene with the same N, alpha, time_step and splitting first",
        )
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it ({e})")))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(format!("not a summary.json ({e})")))?;
    let setup = &v["setup"];
    if setup["layers"].as_u64() != Some(1) {
        return Err(bad("the reference must be a homogeneous run".into()));
    }
    if setup["particles"].as_u64() != Some(n) {
        return Err(bad(format!(
            "the reference has N = {}, this scene N = {n}; the 1/N terms of the collision rate differ",
            setup["particles"]
        )));
    }
    if setup["alpha"].as_f64() != Some(alpha) || setup["time_step"].as_f64() != Some(dt) {
        return Err(bad("alpha or time_step differ from this scene".into()));
    }
    let split_name = serde_json::to_value(split).unwrap();
    if setup["splitting"] != split_name {
        return Err(bad("the splitting differs from this scene".into()));
    }
    let t = &v["results"]["observables"]["temperature"];
    match (t["mean"].as_f64(), t["stderr"].as_f64()) {
        (Some(m), Some(e)) if m > 0.0 => Ok((m, e)),
        _ => Err(bad("it has no measured temperature".into())),
    }
}

/// Applies one `--set a.b.c=value` to the raw table. The value is read as a
/// TOML value (`0.9`, `true`, `"lie"`, `{ steps = 10 }`), or as a bare string
/// when it is not one (`--set dynamics.splitting=lie`).
pub fn apply_override(table: &mut toml::Table, o: &str) -> Result<(), SceneError> {
    let (key, raw) = o.split_once('=').ok_or_else(|| SceneError::BadOverride(o.into()))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(SceneError::BadOverride(o.into()));
    }
    let value = match format!("v = {}", raw.trim()).parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(raw.trim().to_string()),
    };
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap();
    let mut cur = table;
    for p in parts {
        let entry = cur.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(SceneError::Format(format!("--set {key}: `{p}` is not a table")));
            }
        };
    }
    cur.insert(last.to_string(), value);
    Ok(())
}

/// Complementary error function (Numerical Recipes' erfcc, |rel. err| < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Setup, SceneError> {
        Scene::parse(s, Path::new("test.toml"), &[])?.resolve()
    }

    #[test]
    fn length_over_lc_rounds_to_layers() {
        let s =
            parse("version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlength_over_lc = 0.9\n").unwrap();
        let m = (0.9 * theory::critical_length(0.9) / 0.04).round();
        assert_eq!(s.layers as f64, m);
        assert_eq!(s.particles as f64, 100.0 * m);
        assert!((s.length - m * 0.04).abs() < 1e-12);
        assert_eq!(s.mean_per_cell, 100.0);
    }

    #[test]
    fn override_sets_nested_values() {
        let over = vec!["run.trajectories=16".to_string(), "dynamics.splitting=lie".to_string()];
        let sc = Scene::parse(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n",
            Path::new("t"),
            &over,
        )
        .unwrap();
        assert_eq!(sc.run.trajectories, 16);
        assert_eq!(sc.dynamics.splitting, Splitting::Lie);
    }

    #[test]
    fn haff_collision_time_inverts() {
        // c(t) = (2ν0/ζ0) ln(1 + ζ0 t / 2)
        let t = time_for_collisions(50.0, 0.9, 0.5, 0.0);
        let nu0 = theory::collision_frequency(0.9);
        let z0 = theory::zeta_star(0.9);
        let c = 2.0 * nu0 / z0 * (1.0 + z0 * t / 2.0).ln();
        assert!((c - 50.0).abs() < 1e-9);
    }

    #[test]
    fn erfc_values() {
        assert!((erfc(0.0) - 1.0).abs() < 1e-7);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-7);
        assert!((erfc(3.0) - 2.209_05e-5).abs() / 2.209e-5 < 1e-4);
    }
}
