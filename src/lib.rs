//! granwgpu: Direct Simulation Monte Carlo of dilute granular gases of
//! inelastic hard spheres (smooth or rough, freely cooling, in the steady
//! representation or driven by a white-noise thermostat), in the
//! homogeneous cooling state and near its clustering (shear) instability,
//! on a CPU reference engine and a WGSL engine through wgpu.
//!
//! Entry point: a [`Scene`] (TOML), [`Scene::resolve`] into a [`Setup`],
//! then [`Simulation::new`] and [`Simulation::run`] (to the end) or
//! [`Simulation::advance`] (sample by sample); a run in an output folder,
//! with checkpoints, resume and shards, is a [`run_folder::FolderRun`].
//! Physics and units: `docs/method.md` (lengths in ℓ0 = 1/(nσ²), velocities
//! in v_h = (2T_h/m)^{1/2}, m = 1, T_h = 1/2).
//!
//! # The surface
//! The modules below the line `internals` are public for the parity tests,
//! the benchmarks and the command line's studies only: they are hidden from
//! the documentation and carry no stability promise.

// ---- The surface: what the command line, Python and users program against.
pub mod collision;
pub mod dimension;
pub mod domain;
pub mod observable;
pub mod observe;
pub mod run_folder;
pub mod scene;
pub mod shear;
pub mod simulation;
pub mod snapshot;
pub mod species;
pub mod theory;

pub use dimension::Dimension;
pub use observable::Observable;
pub use observe::Results;
pub use scene::{Scene, SceneError, Setup};
pub use shard::merge;
pub use simulation::{Backend, Outcome, Progress, RunOptions, Simulation, Watch};

// ---- The studies the command line runs (and Python may): sweeps, costs,
// coverage, benchmarks, and the files they read and write.
pub mod bench;
pub mod checkpoint;
pub mod cost;
pub mod coverage;
pub mod report;
pub mod reproduce;
pub mod shard;
pub mod stats;

// ---- Internals: public only for the tests, benchmarks and the binary.
#[doc(hidden)]
pub mod cpu;
#[doc(hidden)]
pub mod engine;
#[doc(hidden)]
pub mod files;
#[doc(hidden)]
pub mod gpu;
#[doc(hidden)]
pub mod initial;
#[doc(hidden)]
pub mod named;
#[doc(hidden)]
pub mod pdf;
#[doc(hidden)]
pub mod plan;
#[doc(hidden)]
pub mod rng;
#[doc(hidden)]
pub mod state;
#[doc(hidden)]
pub mod velocity_pdf;

// ---- Private to the crate.
mod fit;
mod plot;
mod real;

pub use real::Real;

/// An error as the command line prints it (after `error: `) and the Python
/// package raises it: its chain, then the advice of a typed error that has
/// one (a folder in use, no GPU adapter).
pub fn error_message(e: &anyhow::Error) -> String {
    let advice = e.chain().find_map(|c| {
        if let Some(f) = c.downcast_ref::<run_folder::FolderError>() {
            Some(f.advice())
        } else {
            c.downcast_ref::<gpu::NoAdapter>().map(|a| a.advice().to_string())
        }
    });
    match advice {
        Some(a) => format!("{e:#}: {a}"),
        None => format!("{e:#}"),
    }
}
