//! The library surface a caller (the command line, Python, a notebook)
//! drives: a simulation advanced sample by sample is the same run as one
//! run to the end, a `Watch` sees every sample, and a run in a folder has
//! its life cycle in the library.

use granwgpu::run_folder::{Ending, FolderRun, Start};
mod common;

use common::Log;
use granwgpu::{Backend, RunOptions, Scene, Simulation};
use std::path::Path;
use std::sync::Arc;

const SCENE: &str = "version = 1
[system]
alpha = 0.85
[geometry]
kind = \"layers\"
length = 1.2
particles_per_cell = 40
[run]
trajectories = 3
seed = 5
equilibrate = { steps = 200 }
sample = { steps = 1000 }
[observe]
every = 20
profiles = true
modes = 2
";

fn scene() -> Scene {
    Scene::parse(SCENE, Path::new("api"), &[]).unwrap()
}

#[test]
fn advancing_sample_by_sample_is_the_same_run() {
    let sc = scene();
    let log = Arc::new(Log::default());
    let whole = Simulation::new(&sc, Backend::Cpu)
        .unwrap()
        .run(&RunOptions { watch: Some(log.clone()), ..RunOptions::default() });
    let whole = whole.unwrap();
    let (steps, finished) = log.0.lock().unwrap().clone();
    // One call per sample after the one at step 0: (200 + 1000)/20 = 60.
    assert_eq!(steps, (1..=60).map(|k| 20 * k).collect::<Vec<u64>>());
    assert!(finished);

    let mut sim = Simulation::new(&sc, Backend::Cpu).unwrap();
    assert!(sim.latest().is_none() && !sim.is_finished());
    let p = sim.advance(3).unwrap();
    assert_eq!((p.step, p.total), (60, 1200));
    assert_eq!(sim.latest().unwrap().step, 60);
    let particles = sim.particles().unwrap();
    assert_eq!(particles.len(), 3);
    assert_eq!((particles[0].vx.len(), particles[0].x.len()), (1200, 1200));
    while !sim.is_finished() {
        sim.advance(7).unwrap();
    }
    // Past the end, advance does nothing.
    assert_eq!(sim.advance(5).unwrap().step, 1200);
    let o = sim.outcome();
    assert_eq!(serde_json::to_string(&o.results).unwrap(), serde_json::to_string(&whole.results).unwrap());
    assert_eq!(o.steps_done, whole.steps_done);
}

/// `advance_until` stops at the first sample after its flag is set (by
/// another thread), the engine at that sample's step; set before the call,
/// nothing is advanced, and the run goes on to the same results.
#[test]
fn advance_until_stops_at_a_sample_when_told() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let sc = scene();
    let mut sim = Simulation::new(&sc, Backend::Cpu).unwrap();
    sim.advance(2).unwrap();
    let stop = AtomicBool::new(true);
    assert_eq!(sim.advance_until(5, &stop).unwrap().step, 40);
    while !sim.is_finished() {
        sim.advance(9).unwrap();
    }
    let whole = Simulation::new(&sc, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap();
    assert_eq!(serde_json::to_string(&sim.outcome().results).unwrap(), serde_json::to_string(&whole.results).unwrap());

    // A long run (about 10 s), told to stop after 50 ms.
    let long = Scene::parse(
        &SCENE.replace("sample = { steps = 1000 }", "sample = { steps = 1000000 }"),
        Path::new("api"),
        &[],
    );
    let mut sim = Simulation::new(&long.unwrap(), Backend::Cpu).unwrap();
    stop.store(false, Ordering::SeqCst);
    let p = std::thread::scope(|scope| {
        scope.spawn(|| {
            std::thread::sleep(std::time::Duration::from_millis(50));
            stop.store(true, Ordering::SeqCst);
        });
        sim.advance_until(u64::MAX, &stop).unwrap()
    });
    assert!(p.step > 0 && p.step < p.total / 10, "stopped at step {} of {}", p.step, p.total);
    assert_eq!((sim.latest().unwrap().step, p.step % 20), (p.step, 0));
}

#[test]
fn a_folder_run_writes_its_report_and_keeps_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let start = Start::New { scene: Box::new(scene()), shard: None, out: Some(out.clone()) };
    let mut run = FolderRun::start(start, Backend::Cpu, None).unwrap();
    assert!(run.describe(Backend::Cpu).contains("1200 steps (200 to equilibrate) x 3 trajectories"));
    let Ending::Report(o) = run.execute(None, None, None).unwrap() else {
        panic!("a finished run ends with its report")
    };
    assert!(!o.interrupted && out.join("summary.json").exists());
    assert!(!granwgpu::checkpoint::path(&out).exists(), "a finished run removes its checkpoints");
    drop(run);
    // The folder is not reused for a new run.
    let again = Start::New { scene: Box::new(scene()), shard: None, out: Some(out.clone()) };
    let e = FolderRun::start(again, Backend::Cpu, None).err().unwrap();
    let f = e.downcast_ref::<granwgpu::run_folder::FolderError>().expect("a typed folder error");
    assert!(matches!(f, granwgpu::run_folder::FolderError::FinishedRun { .. }), "{e}");
}
