//! Helpers shared by the integration tests (each test file that uses them
//! declares `mod common;`).

use granwgpu::{Progress, Watch};
use std::sync::Mutex;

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
