//! Determinism: a run is a pure function of its scene. The same seed gives
//! bitwise the same results whatever the number of threads, another seed
//! gives others, and trajectory i evolves identically wherever it runs (alone,
//! or among others), which is what lets runs be split and merged.

use granwgpu::cpu::CpuEngine;
use granwgpu::engine::Engine;
use granwgpu::plan::Plan;
use granwgpu::{Backend, RunOptions, Scene, Simulation};
use std::path::Path;

fn scene(text: &str) -> Scene {
    Scene::parse(text, Path::new("test"), &[]).unwrap()
}

/// Same seed, same result (bitwise); the thread count does not matter; a
/// different seed gives a different result.
#[test]
fn deterministic_and_thread_independent() {
    let base = "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length = 1.0
particles_per_cell = 50
[run]
trajectories = 5
seed = 9
equilibrate = { steps = 50 }
sample = { steps = 200 }
[observe]
profiles = true
modes = 2
";
    let final_state = |threads: usize, seed: u64| {
        let mut s = scene(base);
        s.run.threads = threads;
        s.run.seed = seed;
        let mut sim = Simulation::new(&s, Backend::Cpu).unwrap();
        let o = sim.run(&RunOptions::default()).unwrap();
        serde_json::to_string(&o.results).unwrap()
    };
    let a = final_state(1, 9);
    assert_eq!(a, final_state(1, 9));
    assert_eq!(a, final_state(2, 9));
    assert_eq!(a, final_state(3, 9));
    assert_ne!(a, final_state(2, 10));
}

/// Trajectory 0 of a batch of three and the same trajectory run alone go
/// through the same states, bit for bit: the random numbers are keyed by
/// trajectory, not drawn from a shared stream.
#[test]
fn a_trajectory_is_the_same_alone_and_in_a_batch() {
    let text = |trajectories: u32| {
        format!(
            "version = 1
[system]
alpha = 0.85
[geometry]
kind = \"layers\"
length = 2.0
particles_per_cell = 50
[run]
trajectories = {trajectories}
seed = 4
threads = 2
"
        )
    };
    let engine = |t: u32| {
        let s = scene(&text(t)).resolve().unwrap();
        let mut e = CpuEngine::<f64>::new(&s, &Plan::new(&s)).unwrap();
        e.advance(300).unwrap();
        (e.sample().unwrap(), e.snapshot().unwrap())
    };
    let (alone, alone_state) = engine(1);
    let (batch, batch_state) = engine(3);
    assert_eq!(alone_state[0], batch_state[0]);
    assert_eq!(serde_json::to_string(&alone[0]).unwrap(), serde_json::to_string(&batch[0]).unwrap());
    assert_ne!(batch_state[0].particles, batch_state[1].particles);
}
