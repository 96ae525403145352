//! granwgpu: Direct Simulation Monte Carlo of dilute granular gases of smooth
//! inelastic hard spheres, in the homogeneous cooling state and near its
//! clustering (shear) instability; a reproduction of Brey and Ruiz-Montero,
//! "Average energy and fluctuations of a granular gas in the threshold of the
//! clustering instability".
//!
//! Entry point: [`Simulation::new`] from a [`Scene`], then
//! [`Simulation::run`]. Physics and units: `docs/method.md` (lengths in
//! ℓ0 = 1/(nσ²), velocities in v_h = (2T_h/m)^{1/2}, m = 1, T_h = 1/2).

pub mod bench;
pub mod checkpoint;
pub mod collision;
pub mod cost;
pub mod coverage;
pub mod cpu;
pub mod domain;
pub mod engine;
pub mod files;
pub mod fit;
pub mod gpu;
pub mod named;
pub mod observable;
pub mod observe;
pub mod pdf;
pub mod plan;
pub mod plot;
pub mod real;
pub mod report;
pub mod reproduce;
pub mod rng;
pub mod run_folder;
pub mod scene;
pub mod shard;
pub mod simulation;
pub mod state;
pub mod stats;
pub mod theory;

pub use scene::{Scene, Setup};
pub use simulation::{Backend, RunOptions, Simulation};
