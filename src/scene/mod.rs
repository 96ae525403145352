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
//! Units are those of docs/method.md §1: lengths in ℓ0 = 1/(nσ²), velocities in
//! v_h = (2T_h/m)^{1/2}, times in ℓ0/v_h, m = 1, so T_h = 1/2.

mod mixture;
pub use mixture::{mixture_of, mixture_theory};
mod reference;
mod resolve;
mod setup;

pub use resolve::{collisions_in, initial_gmax, time_for_collisions};
use serde::{Deserialize, Serialize};
pub use setup::{Execution, Observation, Physics, ReferenceTemperature, Schedule, Setup, Shard, TimeStepping};
use std::path::{Path, PathBuf};

/// The only scene format version this build reads.
pub const FORMAT_VERSION: u32 = 1;

/// Mean free path λ = 1/(√2 π n σ²) in units of ℓ0.
pub const MEAN_FREE_PATH: f64 = crate::theory::MEAN_FREE_PATH;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// (The OS error is part of the message, not a source, so that it is
    /// printed once.)
    #[error("cannot read scene file {path}: {error}; check the path (the shipped scenes are in scenes/)")]
    Io { path: PathBuf, error: std::io::Error },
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
    /// `[gpu]`: the GPU engine's kernel variants by name ([`GPU_VARIANTS`],
    /// docs/gpu.md), e.g. `fuse_stream = true`, `collide_local = 256`,
    /// `bin_scatter = "scan"`; they change its speed, not its particles. Each
    /// one's environment variable, where set, overrides it. Default: none.
    /// (Always written: checkpoints and shards store the scene by bincode,
    /// which reads every field.)
    #[serde(default)]
    pub gpu: std::collections::BTreeMap<String, GpuValue>,
    /// `[[species]]`: a mixture's species (docs/method.md §12), at least two.
    /// Default: none, a one-component gas of unit mass and diameter, which
    /// stores no species.
    #[serde(default)]
    pub species: Vec<SpeciesSpec>,
}

/// One `[[species]]` table of a mixture.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SpeciesSpec {
    /// The name the restitution table and the report use (letters, digits
    /// and `_`). Required.
    pub name: String,
    /// m_k in the unit mass m. Default 1.
    #[serde(default = "default_one")]
    pub mass: f64,
    /// σ_k in the unit diameter σ (ℓ0 = 1/(nσ^{d−1}), n the total density). Default 1.
    #[serde(default = "default_one")]
    pub diameter: f64,
    /// The number fraction x_k = N_k/N (fractions sum to 1). Give this or
    /// `particles` (the same choice for every species).
    #[serde(default)]
    pub fraction: Option<f64>,
    /// N_k per trajectory (then N = Σ N_k, and geometry.particles may be left out).
    #[serde(default)]
    pub particles: Option<u64>,
}

fn default_one() -> f64 {
    1.0
}

/// A `[gpu]` value as text: TOML's `true`/`false` read as "1"/"0", a
/// whole number as its digits, a word as itself; written back as text.
/// Binary formats (checkpoints, shards) carry it as a string.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct GpuValue(pub String);

impl<'de> Deserialize<'de> for GpuValue {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Text;
        impl serde::de::Visitor<'_> for Text {
            type Value = GpuValue;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("true or false, a whole number or a word (e.g. fuse_stream = true, collide_local = 256, bin_scatter = \"scan\")")
            }
            fn visit_bool<E>(self, b: bool) -> Result<GpuValue, E> {
                Ok(GpuValue((if b { "1" } else { "0" }).into()))
            }
            fn visit_i64<E>(self, i: i64) -> Result<GpuValue, E> {
                Ok(GpuValue(i.to_string()))
            }
            fn visit_u64<E>(self, i: u64) -> Result<GpuValue, E> {
                Ok(GpuValue(i.to_string()))
            }
            fn visit_str<E>(self, s: &str) -> Result<GpuValue, E> {
                Ok(GpuValue(s.into()))
            }
        }
        if d.is_human_readable() { d.deserialize_any(Text) } else { d.deserialize_string(Text) }
    }
}

/// The GPU engine's kernel variants a scene's `[gpu]` may choose
/// (`gpu::tuning` reads them; its module docs say what each does): each
/// one's environment variable is `GRANWGPU_` and the key in capitals.
pub const GPU_VARIANTS: [&str; 12] = [
    "bin_scatter",
    "zero_workgroup_memory",
    "shader_checks",
    "philox",
    "fuse_stream",
    "stream_in_collide",
    "collide_local",
    "collide_cells",
    "bin_old_cell",
    "collide_lanes",
    "sample_reduce",
    "overlap_sample",
];

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct System {
    /// The dimension d: 3 (hard spheres, the default) or 2 (hard disks;
    /// docs/method.md §11).
    #[serde(default)]
    pub dimension: crate::dimension::Dimension,
    /// Coefficient of normal restitution α, 0 < α ≤ 1: of every pair.
    /// Required, unless a mixture gives `restitution` instead.
    #[serde(default)]
    pub alpha: Option<f64>,
    /// A mixture's restitution matrix by pair of species names,
    /// `restitution = { "a-a" = 0.9, "a-b" = 0.85, "b-b" = 0.8 }`: every
    /// pair once (either order), each in (0, 1]. Give this or `alpha`.
    #[serde(default)]
    pub restitution: Option<std::collections::BTreeMap<String, f64>>,
    /// Temperature of the initial state. Default 0.5 (= T_h, so v_h = 1).
    #[serde(default = "default_half")]
    pub initial_temperature: f64,
    /// Initial velocity distribution: "maxwellian" (default) or "shell" (all
    /// speeds equal, isotropic directions; a2 = −2/5), for relaxation tests.
    #[serde(default)]
    pub initial_distribution: InitialDistribution,
    /// Rough spheres: `roughness = { beta = 0.0, inertia = 0.4 }`
    /// (docs/method.md §8). Default: none, smooth spheres (as does β = −1),
    /// which store no angular velocities and run today's collision rule.
    #[serde(default)]
    pub roughness: Option<Roughness>,
}

/// Rough inelastic hard spheres: a collision reverses the tangential
/// relative velocity of the contact points by β as α does the normal one,
/// and couples translation to rotation.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Roughness {
    /// Tangential restitution β ∈ [−1, 1]: −1 smooth (the tangential
    /// contact velocity is kept), 0 it is stopped, 1 perfectly rough (it is
    /// reversed). Required.
    pub beta: f64,
    /// Reduced moment of inertia κ = 4I/(mσ²) ∈ (0, 2/3]: 2/5 (default) for
    /// uniform spheres, 2/3 for thin shells.
    #[serde(default = "default_inertia")]
    pub inertia: f64,
    /// Temperature T_rot = κ⟨s²⟩/3 of the initial spins (Maxwellian).
    /// Default: `system.initial_temperature` (equipartition).
    #[serde(default)]
    pub initial_rotational_temperature: Option<f64>,
}

fn default_inertia() -> f64 {
    0.4
}

impl Roughness {
    /// Its kinetic theory with restitution α ([`crate::theory::Rough`]).
    pub fn theory(&self, alpha: f64) -> crate::theory::Rough {
        crate::theory::Rough { alpha, beta: self.beta, inertia: self.inertia }
    }

    /// The rotational energy κ Σs²/2 of spins whose Σs² is `spin_square`
    /// (s = σω/2; docs/method.md §8).
    pub fn rotational_energy(&self, spin_square: f64) -> f64 {
        0.5 * self.inertia * spin_square
    }
}

/// `dynamics.thermostat = { kind = "white-noise", strength = 0.2 }`
/// (docs/method.md §9).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Thermostat {
    /// "white-noise": every step each velocity component gets an independent
    /// Gaussian kick, then the centre-of-mass velocity is removed. Required.
    pub kind: ThermostatKind,
    /// ξ²: the kicks have variance ξ² Δs per component and step, so the gas
    /// is heated at dT/dt = ξ² (1 − 1/N) whatever Δs is, in v_h²/(ℓ0/v_h).
    /// Required; `granwgpu theory` gives the steady temperature it makes.
    pub strength: f64,
    /// Kick every this many steps, with the variance of that many (the kicks'
    /// own Strang splitting on a step K times as long: a cheaper thermostat
    /// whose splitting error docs/effects.md measures). Samples then fall on
    /// multiples of it: `observe.every` must be one, and the equilibration
    /// and sampling are rounded up to whole multiples. Default 1.
    #[serde(default = "default_kick_every")]
    pub kick_every: u64,
}

fn default_kick_every() -> u64 {
    1
}

impl Thermostat {
    /// √(ξ² τ): the standard deviation of each velocity component's kick in
    /// a stream over τ (both engines take it from here).
    pub fn kick_sd(&self, tau: f64) -> f64 {
        (self.strength * tau).sqrt()
    }
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ThermostatKind {
    WhiteNoise,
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
    /// "homogeneous" (one cell, no positions), "layers" (M parallel layers
    /// of width Δx along x, periodic over L_x) or "box" (n_x × n_y × n_z
    /// cells, periodic in x, y and z). Required.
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
    /// Layers and boxes: mean particles per cell N̄_c, so N = N̄_c M. Default
    /// 100 (the paper's) when `particles` is not given either.
    pub particles_per_cell: Option<u64>,
    /// Box only: the cells per axis, each 1 or more: (n_x, n_y, n_z) for
    /// spheres (n_y = n_z = 1 is a column of slabs, n_z = 1 a quasi-2D
    /// sheet), (n_x, n_y) for disks (a planar box). Required for a box.
    #[serde(default)]
    pub cells: Option<Vec<u32>>,
    /// Box only: the sides in ℓ0, one per axis of `cells`. Give this or
    /// `lengths_over_lc`.
    #[serde(default)]
    pub lengths: Option<Vec<f64>>,
    /// Box only: the sides as fractions of the first-Sonine L_c(α).
    #[serde(default)]
    pub lengths_over_lc: Option<Vec<f64>>,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum GeometryKind {
    Homogeneous,
    Layers,
    /// A periodic box of n_x × n_y × n_z cells (CPU engine).
    Box,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Dynamics {
    /// "steady" (default): the steady representation of the HCS, velocities
    /// grow as e^{γs} between collisions, γ = ζ0/2 (docs/method.md §3). "cooling": real
    /// time, the gas cools by Haff's law.
    #[serde(default)]
    pub representation: Representation,
    /// Time step Δs in ℓ0/v_h. Default 0.01. Must be well below the mean free
    /// time ≈ 0.2.
    #[serde(default = "default_dt")]
    pub time_step: f64,
    /// Operator splitting of the stream (free flight) and collide stages:
    /// "strang" (default; half stream, collide, half stream, O(Δs²) bias) or
    /// "lie" (stream then collide, O(Δs) bias).
    #[serde(default)]
    pub splitting: Splitting,
    /// Steady only: the injection rate ζ0 = 2γ. Default: first-Sonine ζ*(α),
    /// which makes the steady temperature ≈ T_h = 1/2.
    pub zeta0: Option<f64>,
    /// Steady only: remove each trajectory's centre-of-mass velocity every this
    /// many steps (0 disables it, for tests only). Default 10.
    #[serde(default = "default_recentre")]
    pub recentre_every: u64,
    /// A stochastic thermostat that keeps a driven steady state in real time
    /// (representation = "cooling" only). Default: none, a freely cooling
    /// gas (or the steady representation's growth).
    #[serde(default)]
    pub thermostat: Option<Thermostat>,
    /// Uniform shear flow u_x = a y (docs/method.md §13; real time, one
    /// homogeneous cell or a box with Lees–Edwards boundaries in y):
    /// `{ rate = a }` in v_h/ℓ0, or
    /// `{ reduced_rate = a* }` for a = a* ν₀(T0) at the initial
    /// temperature. Default: none.
    #[serde(default)]
    pub shear: Option<ShearScene>,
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
            thermostat: None,
            shear: None,
            precision: Precision::default(),
        }
    }
}

/// `dynamics.shear`: the shear rate, given as a or as a* at T0 (one of them).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShearScene {
    /// a in v_h/ℓ0.
    pub rate: Option<f64>,
    /// a* = a/ν₀(T0).
    pub reduced_rate: Option<f64>,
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
    /// steps with the first-Sonine collision frequency (for a cooling gas by
    /// Haff's law, a sampling window counted from the end of the
    /// equilibration); the report gives the number actually counted.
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
    /// The scaled distribution of the total energy, y = (E − ⟨E⟩)/σ_E, its
    /// skewness and kurtosis and its distance from the Gaussian and the BHP
    /// form ([`crate::pdf`]); steady runs only. Default false.
    #[serde(default)]
    pub energy_pdf: bool,
    /// The marginals of the scaled velocity distribution, c_a/√T per axis,
    /// beside the Gaussian, linear Grad's marginal and the Gram–Charlier
    /// form ([`crate::velocity_pdf`]); one-component gases. Default false.
    #[serde(default)]
    pub velocity_pdf: bool,
    /// A box: keep the first trajectory's cell fields every this many
    /// samples (equilibration included, from the first), and write them as
    /// VTK image data with density and vorticity maps and a GIF
    /// (docs/running.md). Default 0 (none).
    #[serde(default)]
    pub fields_every: u64,
    /// Reference temperature T_h of ε = E/E_h − 1, E_h = (3/2) N T_h, used when
    /// no `reference` run is given. Default 0.5 (first-Sonine T_h, which
    /// differs from the DSMC one by the Sonine error: use `reference` for ⟨ε⟩).
    #[serde(default = "default_half")]
    pub reference_temperature: f64,
    /// A `summary.json` of a homogeneous run with the same N, α, Δs and
    /// splitting, whose measured temperature becomes T_h (docs/method.md §4). Relative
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
            energy_pdf: false,
            velocity_pdf: false,
            fields_every: 0,
            reference_temperature: default_half(),
            reference: None,
        }
    }
}

impl Scene {
    /// Reads a scene file and applies `--set key=value` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|error| SceneError::Io { path: path.to_path_buf(), error })?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A scene's `[gpu]` table survives what checkpoints and shards do to a
    /// scene (bincode, which reads every field and no self-description) and
    /// a TOML round trip; TOML's booleans and numbers become the variants'
    /// text.
    #[test]
    fn gpu_table_survives_binary_and_toml_round_trips() {
        let text = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n[gpu]\nfuse_stream = true\ncollide_local = 256\nbin_scatter = \"scan\"\n";
        let scene = Scene::parse(text, Path::new("t"), &[]).unwrap();
        let want: Vec<(&str, &str)> = vec![("bin_scatter", "scan"), ("collide_local", "256"), ("fuse_stream", "1")];
        let got = |s: &Scene| s.gpu.iter().map(|(k, v)| (k.clone(), v.0.clone())).collect::<Vec<_>>();
        let as_owned: Vec<(String, String)> = want.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        assert_eq!(got(&scene), as_owned);
        let back: Scene = bincode::deserialize(&bincode::serialize(&scene).unwrap()).unwrap();
        assert_eq!(got(&back), as_owned);
        let again = Scene::parse(&toml::to_string(&scene).unwrap(), Path::new("t"), &[]).unwrap();
        assert_eq!(got(&again), as_owned);
        let setup = scene.resolve().unwrap();
        let back: Setup = bincode::deserialize(&bincode::serialize(&setup).unwrap()).unwrap();
        assert_eq!(back.execution.gpu_variants, setup.execution.gpu_variants);
        assert_eq!(setup.execution.gpu_variants["fuse_stream"], "1");
    }
    use crate::theory;

    fn parse(s: &str) -> Result<Setup, SceneError> {
        Scene::parse(s, Path::new("test.toml"), &[])?.resolve()
    }

    #[test]
    fn length_over_lc_rounds_to_layers() {
        let s =
            parse("version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlength_over_lc = 0.9\n").unwrap();
        let m = (0.9 * theory::critical_length(0.9) / 0.04).round();
        assert_eq!(s.domain.cells() as f64, m);
        assert_eq!(s.physics.particles as f64, 100.0 * m);
        assert!((s.domain.length() - m * 0.04).abs() < 1e-12);
        assert_eq!(s.mean_per_cell(), 100.0);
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

    /// A cooling run's sampling window of c collisions per particle starts
    /// where the equilibration ends: it has c collisions by Haff's law, not
    /// the c of a gas still at T0.
    #[test]
    fn cooling_sample_counts_from_the_end_of_equilibration() {
        let s = Scene::parse(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"homogeneous\"\nparticles = 100\n[dynamics]\nrepresentation = \"cooling\"\n[run]\nequilibrate = { collisions_per_particle = 50 }\nsample = { collisions_per_particle = 100 }\n",
            Path::new("t"),
            &[],
        )
        .unwrap()
        .resolve()
        .unwrap();
        let (nu, z) = (theory::collision_frequency(0.9), theory::zeta_star(0.9));
        let at = |steps: u64| collisions_in(steps as f64 * s.dynamics.time_step, nu, z, 0.5);
        assert!((at(s.schedule.equilibrate_steps) - 50.0).abs() < 0.01);
        assert!((at(s.total_steps()) - 150.0).abs() < 0.01, "{}", at(s.total_steps()));
    }

    #[test]
    fn haff_collision_time_inverts() {
        // c(t) = (2ν0/ζ0) ln(1 + ζ0 t / 2)
        let t = time_for_collisions(50.0, theory::collision_frequency(0.9), theory::zeta_star(0.9), 0.5, 0.0);
        let nu0 = theory::collision_frequency(0.9);
        let z0 = theory::zeta_star(0.9);
        let c = 2.0 * nu0 / z0 * (1.0 + z0 * t / 2.0).ln();
        assert!((c - 50.0).abs() < 1e-9);
    }
}
