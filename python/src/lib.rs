//! `granwgpu._granwgpu`: the library's scenes, runs, simulations, merges,
//! adapters and theory for the Python package `granwgpu` (python/granwgpu),
//! which wraps them in Python types (`Results`, numpy arrays). Nothing here
//! computes physics of its own: every call is the Rust library's, so a run
//! from Python is the command line's run.
//!
//! Long calls release the GIL; a run checks for Ctrl-C (Python's pending
//! signals) after every sample and stops between chunks, keeping what was
//! sampled, as the command line does. Errors arrive as exceptions with the
//! command line's message: `ValueError` for a bad scene, `RuntimeError`
//! otherwise (no GPU adapter, a folder in use, a diverged run); a Rust
//! panic becomes pyo3's `PanicException`.

use granwgpu::checkpoint::{self, Which};
use granwgpu::run_folder::{FolderRun, RunFolder, Start};
use granwgpu::{Backend, Progress, SceneError, Watch, report};
use numpy::IntoPyArray;
use numpy::ndarray::Array3;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The exception of a library error: `ValueError` when a scene is at
/// fault, else `RuntimeError`; the message is the command line's.
fn py_err(e: anyhow::Error) -> PyErr {
    let message = granwgpu::error_message(&e);
    if e.chain().any(|c| c.downcast_ref::<SceneError>().is_some()) {
        PyValueError::new_err(message)
    } else {
        PyRuntimeError::new_err(message)
    }
}

fn backend(name: &str) -> PyResult<Backend> {
    name.parse::<Backend>().map_err(PyValueError::new_err)
}

/// A scene: its TOML and the `set` overrides applied to it, in order.
#[pyclass(module = "granwgpu._granwgpu", name = "Scene", from_py_object)]
#[derive(Clone)]
struct PyScene {
    /// The file it was loaded from, or None for text.
    path: Option<PathBuf>,
    text: String,
    overrides: Vec<String>,
    scene: granwgpu::Scene,
}

impl PyScene {
    fn build(path: Option<PathBuf>, text: String, overrides: Vec<String>) -> PyResult<PyScene> {
        let scene = match &path {
            Some(p) => granwgpu::Scene::load(p, &overrides),
            None => granwgpu::Scene::parse(&text, Path::new("<text>"), &overrides),
        }
        .map_err(|e| py_err(e.into()))?;
        Ok(PyScene { path, text, overrides, scene })
    }
}

#[pymethods]
impl PyScene {
    /// Reads a scene file (TOML, `version = 1`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyScene> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| PyValueError::new_err(format!("cannot read the scene {}: {e}", path.display())))?;
        PyScene::build(Some(path), text, Vec::new())
    }

    /// Parses scene text.
    #[staticmethod]
    fn from_toml(text: String) -> PyResult<PyScene> {
        PyScene::build(None, text, Vec::new())
    }

    /// Sets a dotted key to a TOML value written as text (`"0.9"`,
    /// `"\"lie\""`, `"{ steps = 10 }"`): the command line's `--set key=value`.
    fn set_toml(&mut self, key: &str, value: &str) -> PyResult<()> {
        let mut overrides = self.overrides.clone();
        overrides.push(format!("{key}={value}"));
        *self = PyScene::build(self.path.clone(), self.text.clone(), overrides)?;
        Ok(())
    }

    /// The scene with its overrides applied, as TOML.
    fn to_toml(&self) -> PyResult<String> {
        toml::to_string(&self.scene).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Resolves and validates the scene; returns its warnings. A scene
    /// that cannot run raises `ValueError`.
    fn check(&self) -> PyResult<Vec<String>> {
        let setup = self.scene.resolve().map_err(|e| py_err(e.into()))?;
        Ok(setup.warnings.clone())
    }

    /// The setup the scene resolves to, as JSON.
    fn setup_json(&self) -> PyResult<String> {
        let setup = self.scene.resolve().map_err(|e| py_err(e.into()))?;
        serde_json::to_string(&setup).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    #[getter]
    fn name(&self) -> Option<String> {
        self.scene.name.clone()
    }

    #[getter]
    fn overrides(&self) -> Vec<String> {
        self.overrides.clone()
    }

    fn __repr__(&self) -> String {
        let from = self.path.as_ref().map_or("<text>".to_string(), |p| p.display().to_string());
        format!("Scene({from}, overrides={:?})", self.overrides)
    }
}

/// Told of every sample: checks Python's pending signals (Ctrl-C sets the
/// run's interrupt flag) and prints progress to standard error every few
/// seconds.
struct PyWatch {
    interrupt: Arc<AtomicBool>,
    progress: bool,
    last: Mutex<Instant>,
}

impl Watch for PyWatch {
    fn sampled(&self, p: &Progress) {
        if Python::attach(|py| py.check_signals()).is_err() {
            self.interrupt.store(true, Ordering::Relaxed);
        }
        let mut last = self.last.lock().unwrap();
        if self.progress && last.elapsed() > Duration::from_secs(2) {
            *last = Instant::now();
            eprint!(
                "\rgranwgpu: step {} of {} ({:.0} %)   ",
                p.step,
                p.total,
                100.0 * p.step as f64 / p.total.max(1) as f64
            );
        }
    }

    fn finished(&self) {
        if self.progress {
            eprintln!();
        }
    }
}

/// Runs `scene` to its end in the run folder `out` (created; the command
/// line's `run --out`), on `backend` (and the adapter whose name contains
/// `adapter`). Returns whether Ctrl-C interrupted it (the folder then holds
/// the report of what was sampled and a checkpoint to resume from).
#[pyfunction]
#[pyo3(signature = (scene, out, backend = "cpu", adapter = None, progress = true))]
fn run_folder(
    py: Python<'_>,
    scene: &PyScene,
    out: PathBuf,
    backend: &str,
    adapter: Option<String>,
    progress: bool,
) -> PyResult<bool> {
    let b = self::backend(backend)?;
    let start = Start::New { scene: Box::new(scene.scene.clone()), shard: None, out: Some(out) };
    let interrupt = Arc::new(AtomicBool::new(false));
    let watch: Arc<dyn Watch> =
        Arc::new(PyWatch { interrupt: interrupt.clone(), progress, last: Mutex::new(Instant::now()) });
    let ending = py.detach(move || -> anyhow::Result<bool> {
        let mut run = FolderRun::start(start, b, adapter.as_deref())?;
        let ending = run.execute(Some(watch), Some(interrupt), None)?;
        Ok(matches!(ending, granwgpu::run_folder::Ending::Interrupted(_)))
    });
    ending.map_err(py_err)
}

/// Merges finished shard folders into the run folder `out` (bitwise the
/// unsharded run): the command line's `merge`.
#[pyfunction]
fn merge(py: Python<'_>, out: PathBuf, shards: Vec<PathBuf>) -> PyResult<()> {
    py.detach(move || -> anyhow::Result<()> {
        let _folder = RunFolder::new_run(&out)?;
        let m = granwgpu::shard::merge(&shards, false)?;
        report::write(&out, &m.scene, &m.setup, &m.outcome, &m.series, m.grid.as_ref(), &m.notes)
    })
    .map_err(py_err)
}

/// The GPU adapters wgpu finds, one line each (as `granwgpu devices`).
#[pyfunction]
fn devices(py: Python<'_>) -> Vec<String> {
    py.detach(|| granwgpu::gpu::describe_adapters(granwgpu::gpu::GpuBackend::Any))
}

/// `granwgpu theory --json`: the first-Sonine table of each α, and with
/// `betas` or `strength` the rough-sphere and white-noise values too.
#[pyfunction]
#[pyo3(signature = (alphas, betas = Vec::new(), inertia = 0.4, strength = None, particles = 2000, dimension = 3))]
fn theory_json(
    alphas: Vec<f64>,
    betas: Vec<f64>,
    inertia: f64,
    strength: Option<f64>,
    particles: u64,
    dimension: u32,
) -> PyResult<String> {
    let effects = !betas.is_empty() || strength.is_some();
    let d = granwgpu::Dimension::try_from(dimension).map_err(PyValueError::new_err)?;
    let table = granwgpu::theory::EffectsTable::new(d, alphas, &betas, inertia, strength, particles)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    table.json(effects).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// `granwgpu theory --box … --json`: a periodic box's critical lengths, its
/// smallest modes' growth rates and the shear modes' ⟨ε⟩, per α.
#[pyfunction]
#[pyo3(signature = (alphas, lengths, cells = Vec::new(), particles = None, dimension = 3))]
fn theory_box_json(
    alphas: Vec<f64>,
    lengths: Vec<f64>,
    cells: Vec<u32>,
    particles: Option<u64>,
    dimension: u32,
) -> PyResult<String> {
    let d = granwgpu::Dimension::try_from(dimension).map_err(PyValueError::new_err)?;
    let rows = granwgpu::theory::BoxTheory::table(&alphas, &lengths, &cells, particles, d)
        .map_err(|e| PyValueError::new_err(granwgpu::error_message(&e)))?;
    serde_json::to_string_pretty(&rows).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// `granwgpu theory --species … [--strength XI2 --particles N] --json`: a
/// mixture's HCS (and white-noise steady state), from (name, mass,
/// diameter, fraction) per species and α (every pair) or the restitution
/// table by pair "k-l".
#[pyfunction]
#[pyo3(signature = (species, alpha = None, restitution = None, dimension = 3, strength = None, particles = 2000))]
fn theory_mixture_json(
    species: Vec<(String, f64, f64, f64)>,
    alpha: Option<f64>,
    restitution: Option<std::collections::BTreeMap<String, f64>>,
    dimension: u32,
    strength: Option<f64>,
    particles: u64,
) -> PyResult<String> {
    let d = granwgpu::Dimension::try_from(dimension).map_err(PyValueError::new_err)?;
    let specs: Vec<granwgpu::scene::SpeciesSpec> = species
        .into_iter()
        .map(|(name, mass, diameter, fraction)| granwgpu::scene::SpeciesSpec {
            name,
            mass,
            diameter,
            fraction: Some(fraction),
            particles: None,
        })
        .collect();
    let r = granwgpu::scene::mixture_theory(&specs, alpha, restitution.as_ref(), d, strength.map(|s| (s, particles)))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    serde_json::to_string_pretty(&r).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// `granwgpu theory --shear --json`: the steady uniform shear flow at α by
/// linear Grad and the BGK-type model (docs/method.md §13).
#[pyfunction]
#[pyo3(signature = (alpha, dimension = 3))]
fn theory_shear_json(alpha: f64, dimension: u32) -> PyResult<String> {
    let d = granwgpu::Dimension::try_from(dimension).map_err(PyValueError::new_err)?;
    if !(alpha > 0.0 && alpha <= 1.0) {
        return Err(PyValueError::new_err(format!(
            "alpha = {alpha}: the coefficient of restitution must lie in (0, 1]"
        )));
    }
    let rows = [granwgpu::shear::ShearTheory::grad(alpha, d), granwgpu::shear::ShearTheory::bgk(alpha, d)];
    serde_json::to_string_pretty(&rows).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// `granwgpu theory --shear --rate A --json`: linear Grad's approach to the
/// steady shear flow from an isotropic Maxwellian at `temperature`, at `times`.
#[pyfunction]
#[pyo3(signature = (alpha, rate, temperature, times, dimension = 3))]
fn theory_shear_approach_json(
    alpha: f64,
    rate: f64,
    temperature: f64,
    times: Vec<f64>,
    dimension: u32,
) -> PyResult<String> {
    let d = granwgpu::Dimension::try_from(dimension).map_err(PyValueError::new_err)?;
    let path = granwgpu::shear::grad_approach(alpha, d, rate, temperature, &times).map_err(PyValueError::new_err)?;
    serde_json::to_string_pretty(&path).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// A scene on an engine, advanced sample by sample.
#[pyclass(module = "granwgpu._granwgpu", name = "Simulation", unsendable)]
struct PySimulation {
    sim: granwgpu::Simulation,
    scene: granwgpu::Scene,
}

impl PySimulation {
    /// Runs `f` on the simulation with the GIL released.
    fn detached<T: Send>(
        &mut self,
        py: Python<'_>,
        f: impl FnOnce(&mut granwgpu::Simulation) -> anyhow::Result<T> + Send,
    ) -> PyResult<T> {
        let sim = &mut self.sim;
        py.detach(move || f(sim)).map_err(py_err)
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (scene, backend = "cpu", adapter = None))]
    fn new(py: Python<'_>, scene: &PyScene, backend: &str, adapter: Option<String>) -> PyResult<PySimulation> {
        let b = self::backend(backend)?;
        let s = scene.scene.clone();
        let sim = py
            .detach(move || -> anyhow::Result<granwgpu::Simulation> {
                let setup = s.resolve()?;
                granwgpu::Simulation::with_adapter(setup, b, adapter.as_deref())
            })
            .map_err(py_err)?;
        Ok(PySimulation { sim, scene: scene.scene.clone() })
    }

    /// Continues the run saved in the checkpoint folder `dir`.
    #[staticmethod]
    #[pyo3(signature = (dir, backend = "cpu", adapter = None))]
    fn resume(py: Python<'_>, dir: PathBuf, backend: &str, adapter: Option<String>) -> PyResult<PySimulation> {
        let b = self::backend(backend)?;
        let (sim, scene) = py
            .detach(move || -> anyhow::Result<(granwgpu::Simulation, granwgpu::Scene)> {
                let c = checkpoint::read(&dir, Which::Latest)?;
                let scene = c.scene.clone();
                Ok((granwgpu::Simulation::resume(c, b, adapter.as_deref())?, scene))
            })
            .map_err(py_err)?;
        Ok(PySimulation { sim, scene })
    }

    /// Advances by `samples` samples (fewer at the end of the run) in one
    /// library call on a worker thread (so that a GPU run begins each next
    /// interval before it reads a sample), while this thread checks for
    /// Ctrl-C every 50 ms: then the call stops at the next sample and
    /// raises `KeyboardInterrupt`, the samples so far kept.
    #[pyo3(signature = (samples = 1))]
    fn advance(&mut self, py: Python<'_>, samples: u64) -> PyResult<()> {
        let stop = AtomicBool::new(false);
        let finished = (Mutex::new(false), Condvar::new());
        let sim = &mut self.sim;
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                let r = sim.advance_until(samples, &stop);
                *finished.0.lock().unwrap_or_else(|e| e.into_inner()) = true;
                finished.1.notify_all();
                r
            });
            // Whether the worker has finished, waiting up to 50 ms for it.
            let wait = || {
                let done = finished.0.lock().unwrap_or_else(|e| e.into_inner());
                let timeout = Duration::from_millis(50);
                *finished.1.wait_timeout_while(done, timeout, |d| !*d).unwrap_or_else(|e| e.into_inner()).0
            };
            let mut interrupt = None;
            // (A worker that panicked never says so: is_finished sees it.)
            while !py.detach(wait) && !worker.is_finished() {
                if interrupt.is_none()
                    && let Err(e) = py.check_signals()
                {
                    stop.store(true, Ordering::SeqCst);
                    interrupt = Some(e);
                }
            }
            // A panic goes on here, where pyo3 makes it a PanicException.
            let r = worker.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
            r.map_err(py_err)?;
            interrupt.map_or(Ok(()), Err)
        })
    }

    /// Whether the run has reached its end.
    #[getter]
    fn finished(&self) -> bool {
        self.sim.is_finished()
    }

    /// Steps done.
    #[getter]
    fn step(&self) -> u64 {
        self.sim.step_count()
    }

    /// The latest sample's ensemble values, as a dict (None before the first).
    fn latest<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = self.sim.latest() else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("step", r.step)?;
        d.set_item("time", r.time)?;
        let phase = if r.phase == granwgpu::observe::Phase::Sample { "sample" } else { "equilibrate" };
        d.set_item("phase", phase)?;
        d.set_item("collisions_per_particle", r.collisions_per_particle)?;
        for (k, e) in
            [("energy_per_particle", r.energy_per_particle), ("temperature", r.temperature), ("epsilon", r.epsilon)]
        {
            d.set_item(k, (e.mean, e.stderr))?;
        }
        d.set_item("a2", r.a2)?;
        d.set_item("mode1_power", r.mode1_power)?;
        d.set_item("max_momentum", r.max_momentum)?;
        Ok(Some(d))
    }

    /// Copies of the particles: "velocities" (trajectories, N, 3),
    /// "positions" (trajectories, N, d) where the domain stores d > 0
    /// components, "spins" (trajectories, N, 3) for rough spheres.
    fn particles<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let all = self.detached(py, |s| s.particles())?;
        let n = all.first().map_or(0, |p| p.len());
        let stack = |cols: &dyn Fn(&granwgpu::state::Particles) -> Vec<&Vec<f64>>| -> Option<Array3<f64>> {
            let k = cols(&all[0]).len();
            if k == 0 || cols(&all[0])[0].is_empty() {
                return None;
            }
            let mut a = Array3::<f64>::zeros((all.len(), n, k));
            for (t, p) in all.iter().enumerate() {
                for (c, v) in cols(p).into_iter().enumerate() {
                    for (i, x) in v.iter().enumerate() {
                        a[[t, i, c]] = *x;
                    }
                }
            }
            Some(a)
        };
        let d = PyDict::new(py);
        if all.is_empty() {
            return Ok(d);
        }
        // d components: disks store no v_z.
        let velocities = stack(&|p| [&p.vx, &p.vy, &p.vz].into_iter().filter(|v| !v.is_empty()).collect());
        let positions = stack(&|p| [&p.x, &p.y, &p.z].into_iter().filter(|v| !v.is_empty()).collect());
        let spins = stack(&|p| vec![&p.sx, &p.sy, &p.sz]);
        for (k, a) in [("velocities", velocities), ("positions", positions), ("spins", spins)] {
            if let Some(a) = a {
                d.set_item(k, a.into_pyarray(py))?;
            }
        }
        // A mixture: each particle's species index (into Setup's species).
        if !all[0].species.is_empty() {
            let mut a = numpy::ndarray::Array2::<u8>::zeros((all.len(), n));
            for (t, p) in all.iter().enumerate() {
                for (i, k) in p.species.iter().enumerate() {
                    a[[t, i]] = *k;
                }
            }
            d.set_item("species", a.into_pyarray(py))?;
        }
        Ok(d)
    }

    /// Writes a checkpoint into the folder `dir` (created), to continue with
    /// `Simulation.resume(dir)`.
    fn checkpoint(&mut self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let scene = self.scene.clone();
        self.detached(py, move |s| {
            std::fs::create_dir_all(&dir)?;
            s.checkpoint(&dir, &scene)
        })
    }

    /// Writes the report of what was sampled so far into the folder `dir`
    /// (summary.json and the CSV files, as a run folder holds them).
    fn write_report(&mut self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let scene = self.scene.clone();
        self.detached(py, move |s| {
            let outcome = s.outcome();
            let grid = s.observer().grid_rows();
            report::write(&dir, &scene, s.setup(), &outcome, &s.series(), grid.as_ref(), s.notes())
        })
    }
}

#[pymodule]
fn _granwgpu(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScene>()?;
    m.add_class::<PySimulation>()?;
    m.add_function(wrap_pyfunction!(run_folder, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_function(wrap_pyfunction!(theory_json, m)?)?;
    m.add_function(wrap_pyfunction!(theory_box_json, m)?)?;
    m.add_function(wrap_pyfunction!(theory_mixture_json, m)?)?;
    m.add_function(wrap_pyfunction!(theory_shear_json, m)?)?;
    m.add_function(wrap_pyfunction!(theory_shear_approach_json, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
