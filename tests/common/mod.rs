//! Helpers shared by the integration tests (each test file that uses them
//! declares `mod common;`, and uses some of them).
#![allow(dead_code)]

use granwgpu::{Progress, Watch};
use std::sync::Mutex;

/// A sheared gas's observables that two runs of one steady state share
/// (docs/method.md §13): a*, η*, the stresses and T.
pub const SHEAR_OBSERVABLES: [&str; 7] = [
    "reduced_shear_rate",
    "reduced_viscosity",
    "pressure_xx",
    "pressure_yy",
    "pressure_zz",
    "pressure_xy",
    "temperature",
];

/// A watch that records the step of every sample it is told of, and
/// whether it was told that the run returned.
#[derive(Default)]
pub struct Log(pub Mutex<(Vec<u64>, bool)>);

impl Watch for Log {
    fn sampled(&self, p: &Progress) {
        self.0.lock().unwrap().0.push(p.step);
    }
    fn finished(&self) {
        self.0.lock().unwrap().1 = true;
    }
}
