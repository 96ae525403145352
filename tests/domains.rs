//! The spatial domains: a box one cell across is the column of slabs (the
//! same cells, the same random numbers: bitwise the same observables), a
//! full box runs with positions in three dimensions, and its bad input is
//! refused by name.

use granwgpu::{Backend, RunOptions, Scene, Simulation};
use std::path::Path;

const COMMON: &str = "[run]
trajectories = 3
seed = 11
equilibrate = { steps = 300 }
sample = { steps = 1500 }
";

fn run(geometry: &str) -> granwgpu::Outcome {
    let text = format!("version = 1\n[system]\nalpha = 0.9\n[geometry]\n{geometry}\n{COMMON}");
    let scene = Scene::parse(&text, Path::new("domains"), &[]).unwrap();
    Simulation::new(&scene, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap()
}

#[test]
fn a_box_one_cell_across_is_the_column_of_slabs() {
    let slabs = run("kind = \"layers\"\nlayer_width = 0.25\nlength = 2.0\nparticles_per_cell = 40");
    let column = run("kind = \"box\"\ncells = [8, 1, 1]\nlengths = [2.0, 0.7, 0.3]\nparticles_per_cell = 40");
    assert!(slabs.results.observables.contains_key("sigma_e2"));
    // The box adds its grid observables to the slabs' own.
    let mut common = column.results.observables.clone();
    common.retain(|k, _| slabs.results.observables.contains_key(k));
    assert_eq!(common.len() + 4, column.results.observables.len());
    assert_eq!(serde_json::to_string(&slabs.results.observables).unwrap(), serde_json::to_string(&common).unwrap());
}

/// A 4 × 4 × 2 box keeps its particles inside, bins them into its 32 cells,
/// and its steady temperature is that of one homogeneous cell of the same N
/// (side 0.8, below L_c: no gradients), within 5 combined standard errors.
#[test]
fn a_full_box_runs_in_three_dimensions() {
    let scene = Scene::parse(
        &format!(
            "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [4, 4, 2]\nlengths = [0.8, 0.8, 0.4]\nparticles_per_cell = 30\n{COMMON}"
        ),
        Path::new("box"),
        &[],
    )
    .unwrap();
    let mut sim = Simulation::new(&scene, Backend::Cpu).unwrap();
    assert_eq!(sim.setup().domain.cells(), 32);
    let o = sim.run(&RunOptions::default()).unwrap();
    let p = &sim.particles().unwrap()[0];
    assert_eq!((p.x.len(), p.y.len(), p.z.len()), (960, 960, 960));
    assert!(p.y.iter().all(|y| (0.0..0.8).contains(y)) && p.z.iter().all(|z| (0.0..0.4).contains(z)));
    assert!(p.y.iter().any(|y| *y > 0.4), "particles spread over y");
    let t = o.results.observables["temperature"];
    let h = run("kind = \"homogeneous\"\nparticles = 960").results.observables["temperature"];
    let band = 5.0 * (t.stderr.powi(2) + h.stderr.powi(2)).sqrt();
    assert!((t.mean - h.mean).abs() < band, "box T = {t:?}, one cell {h:?}, band {band}");
}

#[test]
fn bad_boxes_are_refused_by_name() {
    let err = |g: &str| {
        let text = format!("version = 1\n[system]\nalpha = 0.9\n[geometry]\n{g}\n");
        Scene::parse(&text, Path::new("bad"), &[]).unwrap().resolve().unwrap_err().to_string()
    };
    assert!(err("kind = \"box\"\nlengths = [1.0, 1.0, 1.0]").contains("geometry.cells is required"));
    assert!(err("kind = \"box\"\ncells = [4, 0, 1]\nlengths = [1.0, 1.0, 1.0]").contains("geometry.cells"));
    assert!(err("kind = \"box\"\ncells = [4, 4, 1]").contains("exactly one of geometry.lengths"));
    assert!(
        err("kind = \"box\"\ncells = [4, 4, 1]\nlengths = [1.0, -1.0, 1.0]").contains("every side must be positive")
    );
    assert!(
        err("kind = \"box\"\ncells = [4, 4, 1]\nlengths = [1.0, 1.0, 1.0]\nparticles = 20")
            .contains("at least 2 particles")
    );
    let both =
        "kind = \"box\"\ncells = [4, 4, 1]\nlengths = [1.0, 1.0, 1.0]\nparticles = 2000\nparticles_per_cell = 100";
    assert!(err(both).contains("not both"));
    assert!(err("kind = \"layers\"\nlength = 1.0\ncells = [4, 4, 1]").contains("geometry.cells is for kind = \"box\""));
    let e = err("kind = \"box\"\ncells = [4, 4, 1]\nlengths = [1.0, 1.0, 1.0]\n[observe]\nprofiles = true");
    assert!(e.contains("observe.profiles is not sampled in a box"), "{e}");
}

fn box_scene_text() -> String {
    format!(
        "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [4, 3, 2]\nlengths = [0.8, 0.6, 0.4]\nparticles_per_cell = 20\n{COMMON}checkpoint_seconds = 0\n[observe]\nmodes = 1\nfields_every = 40\n"
    )
}

fn box_scene() -> Scene {
    Scene::parse(&box_scene_text(), Path::new("box"), &[]).unwrap()
}

/// A box run stopped at a checkpoint and resumed, and one run in three
/// shards and merged, give bitwise the run done in one go: its observables,
/// its grid modes, its grid time series and its field snapshots; one
/// component and a mixture (whose species results are compared too).
#[test]
fn box_runs_resume_and_merge_exactly() {
    let mixture =
        "[[species]]\nname = \"a\"\nmass = 3.0\nfraction = 0.4\n[[species]]\nname = \"b\"\nfraction = 0.6\n[geometry]";
    let mixed = box_scene_text().replace("[geometry]", mixture);
    resume_and_merge(&box_scene());
    resume_and_merge(&Scene::parse(&mixed, Path::new("box"), &[]).unwrap());
}

fn resume_and_merge(sc: &Scene) {
    use granwgpu::scene::Shard;
    use granwgpu::shard::ShardFile;
    let sc = sc.clone();
    let mut one = Simulation::new(&sc, Backend::Cpu).unwrap();
    let whole = one.run(&RunOptions::default()).unwrap();
    let grid = one.observer().grid_rows().unwrap();
    assert_eq!(grid.snapshots.len(), 5, "samples 0, 40, .., 160 of 181");
    let want = serde_json::to_string(&(&whole.results.observables, &whole.results.grid_modes, &whole.results.species))
        .unwrap();
    assert!(want.contains("flow_energy_fraction") && want.contains("\"x1\""));

    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("ck");
    std::fs::create_dir_all(&ck).unwrap();
    let mut first = Simulation::new(&sc, Backend::Cpu).unwrap();
    let stop =
        RunOptions { checkpoint: Some((ck.clone(), sc.clone())), stop_at_step: Some(700), ..RunOptions::default() };
    assert!(first.run(&stop).unwrap().interrupted);
    let c = granwgpu::checkpoint::read(&ck, granwgpu::checkpoint::Which::Latest).unwrap();
    let mut again = Simulation::resume(c, Backend::Cpu, None).unwrap();
    let resumed = again.run(&RunOptions::default()).unwrap();
    let got =
        serde_json::to_string(&(&resumed.results.observables, &resumed.results.grid_modes, &resumed.results.species))
            .unwrap();
    assert_eq!(got, want, "resumed");
    assert!(again.observer().grid_rows().unwrap() == grid, "resumed grid series");

    let dirs: Vec<_> = (0..3).map(|k| dir.path().join(format!("s{k}"))).collect();
    for (k, d) in dirs.iter().enumerate() {
        let setup = sc.resolve().unwrap().shard(Shard { index: k as u32, count: 3 }).unwrap();
        let mut sim = Simulation::from_setup(setup, Backend::Cpu).unwrap();
        let o = sim.run(&RunOptions::default()).unwrap();
        ShardFile::new(&sc, sim.setup(), sim.observer(), &o, sim.notes()).write(d).unwrap();
    }
    let m = granwgpu::merge(&dirs, false).unwrap();
    let got = serde_json::to_string(&(
        &m.outcome.results.observables,
        &m.outcome.results.grid_modes,
        &m.outcome.results.species,
    ))
    .unwrap();
    assert_eq!(got, want, "merged");
    assert!(m.grid.unwrap() == grid, "merged grid series");
}

/// A big box with fewer trajectories than threads spreads its stream, bin
/// and collide stages over the threads (2048 cells: two collide tiles); the
/// observables and the final particles are bitwise those of one thread.
/// Smooth and rough spheres and a mixture in the steady representation
/// (velocities growing), and an elastic gas in real time (the stream only moves).
#[test]
fn threads_within_a_box_give_the_one_thread_result() {
    use granwgpu::cpu::{CpuEngine, WITHIN_MIN_PARTICLES};
    let cases = [
        ("alpha = 0.8\n", ""),
        ("alpha = 0.8\n[system.roughness]\nbeta = 0.0\ninertia = 0.4\n", ""),
        ("alpha = 1.0\n", "[dynamics]\nrepresentation = \"cooling\"\n"),
        // A mixture: each species streams at its own speed, its index binned along.
        (
            "alpha = 0.8\n[[species]]\nname = \"a\"\nmass = 4.0\nfraction = 0.3\n[[species]]\nname = \"b\"\nfraction = 0.7\n",
            "",
        ),
    ];
    for (system, dynamics) in cases {
        let text = |threads: usize| {
            format!(
                "version = 1\n[system]\n{system}[geometry]\nkind = \"box\"\ncells = [16, 16, 8]\nlengths = [3.2, 3.2, 1.6]\nparticles_per_cell = 40\n{dynamics}[run]\ntrajectories = 1\nthreads = {threads}\nseed = 4\nequilibrate = {{ steps = 20 }}\nsample = {{ steps = 60 }}\n[observe]\nevery = 10\n"
            )
        };
        let go = |threads: usize| {
            let scene = Scene::parse(&text(threads), Path::new("big-box"), &[]).unwrap();
            let mut sim = Simulation::new(&scene, Backend::Cpu).unwrap();
            let s = sim.setup().clone();
            assert!(s.physics.particles >= WITHIN_MIN_PARTICLES);
            assert_eq!(CpuEngine::<f64>::within(&s, threads), threads > 1);
            let o = sim.run(&RunOptions::default()).unwrap();
            (serde_json::to_string(&o.results.observables).unwrap(), sim.particles().unwrap())
        };
        let (one, p1) = go(1);
        let (two, p2) = go(2);
        assert_eq!(one, two, "observables, {system}{dynamics}");
        assert!(p1 == p2, "particles differ");
    }
}

/// The CPU engine holds what its memory estimate says (to the last cell
/// offset), and a box that would not fit in this machine's memory is
/// refused before any work, with the memory it needs and the fixes.
#[test]
fn a_box_too_big_for_memory_is_refused_before_any_work() {
    use granwgpu::cpu::{CpuEngine, memory_needed};
    use granwgpu::engine::Engine;
    let mixture =
        "[[species]]\nname = \"a\"\nmass = 2.0\nfraction = 0.5\n[[species]]\nname = \"b\"\nfraction = 0.5\n[geometry]";
    let mixed = box_scene_text().replace("[geometry]", mixture);
    for scene in [box_scene(), Scene::parse(&mixed, Path::new("box"), &[]).unwrap()] {
        let setup = scene.resolve().unwrap();
        let engine = CpuEngine::<f64>::new(&setup, &granwgpu::plan::Plan::new(&setup)).unwrap();
        let steady = memory_needed::<f64>(&setup);
        assert!(engine.memory_bytes().abs_diff(steady) <= 4 * setup.execution.trajectories as u64);
    }
    let huge = "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [400, 400, 250]\nlengths = [80.0, 80.0, 50.0]\nparticles_per_cell = 100\n[run]\ntrajectories = 1\n";
    let started = std::time::Instant::now();
    let e =
        Simulation::new(&Scene::parse(huge, Path::new("huge"), &[]).unwrap(), Backend::Cpu).err().unwrap().to_string();
    assert!(e.contains("GiB") && e.contains("this machine has") && e.contains("run --shard"), "{e}");
    assert!(started.elapsed().as_secs_f64() < 5.0, "refused only after {:?}", started.elapsed());
}
