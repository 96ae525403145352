//! Sharded runs: a run split into shards and merged is bitwise the run done
//! in one go (CPU, and the GPU on lavapipe); a missing, duplicated, foreign,
//! damaged, unfinished or mixed shard is refused by name.

use granwgpu::scene::{Precision, Shard};
use granwgpu::shard::{self, ShardFile};
use granwgpu::{Backend, RunOptions, Scene, Setup, Simulation};
use std::path::{Path, PathBuf};
use std::process::Command;

const LAYERED: &str = "version = 1
[system]
alpha = 0.85
[geometry]
kind = \"layers\"
layer_width = 0.05
length = 0.5
particles_per_cell = 40
[run]
trajectories = 7
seed = 5
equilibrate = { steps = 40 }
sample = { steps = 120 }
[observe]
every = 10
moments = true
profiles = true
modes = 2
";

fn scene(text: &str, set: &[&str]) -> Scene {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scene::parse(text, Path::new("shard-test"), &set).unwrap()
}

/// (summary results as JSON, time series as JSON) of a finished run.
fn fingerprint(o: &granwgpu::simulation::Outcome, series: &[granwgpu::observe::SeriesRow]) -> (String, String) {
    (serde_json::to_string(&o.results).unwrap(), serde_json::to_string(series).unwrap())
}

/// Runs shard k of n of `sc` on `backend` into `dir`.
fn run_shard(sc: &Scene, k: u32, n: u32, backend: Backend, dir: &Path) {
    let setup = sc.resolve().unwrap().shard(Shard { index: k, count: n }).unwrap();
    let mut sim = Simulation::from_setup(setup, backend).unwrap();
    let o = sim.run(&RunOptions::default()).unwrap();
    assert!(!o.interrupted);
    ShardFile::new(sc, sim.setup(), sim.observer(), &o, sim.notes()).write(dir).unwrap();
}

fn shard_dirs(root: &Path, n: u32) -> Vec<PathBuf> {
    (0..n).map(|k| root.join(format!("s{k}"))).collect()
}

fn sharded_equals_whole(sc: &Scene, backend: Backend, n: u32) {
    let mut whole = Simulation::new(sc, backend).unwrap();
    let o = whole.run(&RunOptions::default()).unwrap();
    let expected = fingerprint(&o, &whole.series());

    let root = tempfile::tempdir().unwrap();
    let dirs = shard_dirs(root.path(), n);
    for (k, d) in dirs.iter().enumerate() {
        run_shard(sc, k as u32, n, backend, d);
    }
    // Any order of the folders.
    let mut given = dirs.clone();
    given.reverse();
    let m = shard::merge(&given, false).unwrap();
    assert_eq!(fingerprint(&m.outcome, &m.series), expected, "{n} shards on {backend}");
    assert_eq!(serde_json::to_value(&m.setup).unwrap(), serde_json::to_value(whole.setup().ensemble()).unwrap());
    assert_eq!(m.outcome.shards.len(), n as usize);
    assert_eq!(m.outcome.shards[n as usize - 1].trajectories[1], sc.run.trajectories - 1);
}

#[test]
fn cpu_shards_merged_are_the_whole_run_bitwise() {
    let sc = scene(LAYERED, &[]);
    for n in [2, 3, 7] {
        sharded_equals_whole(&sc, Backend::Cpu, n);
    }
    // The cooling representation (series of T, Haff fit) and f32.
    let cooling = scene(
        LAYERED,
        &["dynamics.representation=cooling", "dynamics.precision=f32", "observe.profiles=false", "observe.modes=0"],
    );
    sharded_equals_whole(&cooling, Backend::Cpu, 3);
    // Hard disks: two velocity components, their own collision rule; and in
    // a planar box (positions x, y; the grid's 1 + d mode powers).
    sharded_equals_whole(&scene(LAYERED, &["system.dimension=2"]), Backend::Cpu, 3);
    let disk_box = LAYERED
        .replace("alpha = 0.85\n", "alpha = 0.85\ndimension = 2\n")
        .replace(
            "kind = \"layers\"\nlayer_width = 0.05\nlength = 0.5\nparticles_per_cell = 40",
            "kind = \"box\"\ncells = [6, 4]\nlengths = [1.8, 1.2]\nparticles_per_cell = 10",
        )
        .replace("profiles = true\n", "fields_every = 4\n");
    sharded_equals_whole(&scene(&disk_box, &[]), Backend::Cpu, 3);
    // Both effects: rough spheres (their records carry T_rot/T_tr) kicked
    // by the thermostat (whose random numbers are keyed by the ensemble index).
    let effects = scene(
        LAYERED,
        &[
            "system.roughness={ beta = 0.3 }",
            "dynamics.representation=cooling",
            "dynamics.thermostat={ kind = \"white-noise\", strength = 0.3 }",
        ],
    );
    sharded_equals_whole(&effects, Backend::Cpu, 3);
}

#[test]
fn gpu_shards_merged_are_the_whole_gpu_run_bitwise() {
    if granwgpu::gpu::pick_adapter(granwgpu::gpu::GpuBackend::Vulkan, None, false).is_err() {
        if std::env::var_os("GRANWGPU_REQUIRE_GPU").is_some() {
            panic!("GRANWGPU_REQUIRE_GPU is set but there is no Vulkan adapter");
        }
        eprintln!("skipping: no Vulkan adapter (install mesa-vulkan-drivers for lavapipe)");
        return;
    }
    let sc = scene(LAYERED, &["run.trajectories=4", "run.sample.steps=60"]);
    sharded_equals_whole(&sc, Backend::Vulkan, 2);
}

fn err(dirs: &[PathBuf], mixed: bool) -> String {
    match shard::merge(dirs, mixed) {
        Ok(_) => panic!("merge of {dirs:?} succeeded"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn bad_shard_sets_are_refused_by_name() {
    let short = ["run.sample.steps=40", "run.trajectories=4"];
    let sc = scene(LAYERED, &short);
    let root = tempfile::tempdir().unwrap();
    let dirs = shard_dirs(root.path(), 3);
    for (k, d) in dirs.iter().enumerate() {
        run_shard(&sc, k as u32, 3, Backend::Cpu, d);
    }
    // The front of a shard file alone gives its setup (what a submission
    // checks of every shard).
    let head = ShardFile::read_head(&dirs[1]).unwrap();
    assert!(shard::same_run(&head.setup, &ShardFile::read(&dirs[1]).unwrap().setup));
    assert_eq!(head.setup.trajectory_span(), [1, 1]);
    // Missing: names the shard and its trajectories.
    let e = err(&dirs[..2], false);
    assert!(e.contains("shard(s) 2/3 (trajectories 2-3) missing"), "{e}");
    // Duplicated.
    let e = err(&[dirs[0].clone(), dirs[1].clone(), dirs[1].clone(), dirs[2].clone()], false);
    assert!(e.contains("shard 1/3 is given twice"), "{e}");
    // Foreign: another seed.
    let other = root.path().join("other");
    run_shard(&scene(LAYERED, &[short[0], short[1], "run.seed=6"]), 2, 3, Backend::Cpu, &other);
    let e = err(&[dirs[0].clone(), dirs[1].clone(), other.clone()], false);
    assert!(e.contains("is a shard of another run: its setup has execution.seed = 6") && e.contains("other"), "{e}");
    // Another split of the same run.
    let half = root.path().join("half");
    run_shard(&sc, 1, 2, Backend::Cpu, &half);
    let e = err(&[dirs[0].clone(), half], false);
    assert!(e.contains("not shards of one split"), "{e}");
    // Damaged: one flipped byte in the body.
    let damaged = root.path().join("damaged");
    std::fs::create_dir_all(&damaged).unwrap();
    let mut bytes = std::fs::read(shard::path(&dirs[2])).unwrap();
    let i = bytes.len() - 100;
    bytes[i] ^= 1;
    std::fs::write(shard::path(&damaged), bytes).unwrap();
    let e = err(&[dirs[0].clone(), dirs[1].clone(), damaged], false);
    assert!(e.contains("damaged"), "{e}");
    // Not a shard folder at all.
    let e = err(&[root.path().join("nothing")], false);
    assert!(e.contains("holds no shard"), "{e}");
    // Another build: refused, naming both versions.
    let mut f = ShardFile::read(&dirs[2]).unwrap();
    f.granwgpu_version = "0.0.1".into();
    let old = root.path().join("old");
    std::fs::create_dir_all(&old).unwrap();
    f.write(&old).unwrap();
    let e = err(&[dirs[0].clone(), dirs[1].clone(), old], false);
    assert!(e.contains("granwgpu 0.0.1") && e.contains("one version"), "{e}");
}

#[test]
fn mixed_precisions_need_allow_mixed_and_are_listed() {
    let short = ["run.sample.steps=40", "run.trajectories=4"];
    let sc = scene(LAYERED, &short);
    let sc32 = scene(LAYERED, &[short[0], short[1], "dynamics.precision=f32"]);
    let root = tempfile::tempdir().unwrap();
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    run_shard(&sc, 0, 2, Backend::Cpu, &a);
    run_shard(&sc32, 1, 2, Backend::Cpu, &b);
    let e = err(&[a.clone(), b.clone()], false);
    assert!(e.contains("--allow-mixed") && e.contains("cpu (f32)"), "{e}");
    let m = shard::merge(&[a, b], true).unwrap();
    let origins = &m.outcome.shards;
    assert_eq!((origins[0].precision, origins[1].precision), (Precision::F64, Precision::F32));
    assert_eq!((origins[0].trajectories, origins[1].trajectories), ([0, 1], [2, 3]));
    assert_eq!(m.outcome.backend, "cpu + cpu (f32)");
}

#[test]
fn impossible_shards_are_errors() {
    let s: Setup = scene(LAYERED, &[]).resolve().unwrap();
    let e = s.shard(Shard { index: 0, count: 8 }).unwrap_err().to_string();
    assert!(e.contains("use at most 7 shards"), "{e}");
    let one = scene(LAYERED, &["run.trajectories=1"]).resolve().unwrap();
    let e = one.shard(Shard { index: 0, count: 1 }).unwrap_err().to_string();
    assert!(e.contains("cannot be split"), "{e}");
    let target = scene(LAYERED, &["run.target.observable=\"energy_per_particle\"", "run.target.rel_error=0.01"]);
    let e = target.resolve().unwrap().shard(Shard { index: 0, count: 2 }).unwrap_err().to_string();
    assert!(e.contains("run.target"), "{e}");
    for bad in ["3", "2/2", "a/b", "1/0", "-1/2"] {
        assert!(bad.parse::<Shard>().unwrap_err().contains("0 <= K < N"), "{bad}");
    }
    // The ranges cover 0..M once, in order, for any split.
    for m in 2..40u32 {
        for n in 1..=m {
            let mut next = 0;
            for k in 0..n {
                let (first, count) = Shard { index: k, count: n }.range(m);
                assert_eq!(first, next);
                assert!(count >= 1);
                next = first + count;
            }
            assert_eq!(next, m);
        }
    }
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granwgpu"))
}

/// Through the command line: a shard stopped part way is refused by merge
/// until resumed; then the merge equals the unsharded run.
#[test]
fn cli_interrupted_shard_resumes_and_merges() {
    let root = tempfile::tempdir().unwrap();
    let path = root.path().join("scene.toml");
    std::fs::write(&path, LAYERED.replace("trajectories = 7", "trajectories = 4")).unwrap();
    let run = |args: &[&str]| bin().args(args).output().unwrap();
    let p = |x: &Path| x.to_str().unwrap().to_string();
    let whole = root.path().join("whole");
    assert!(run(&["run", &p(&path), "--quiet", "--out", &p(&whole)]).status.success());
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    assert!(run(&["run", &p(&path), "--quiet", "--shard", "0/2", "--out", &p(&a)]).status.success());
    let o = run(&["run", &p(&path), "--quiet", "--shard", "1/2", "--out", &p(&b), "--stop-at-step", "80"]);
    assert_eq!(o.status.code(), Some(130), "{}", String::from_utf8_lossy(&o.stderr));
    let merged = root.path().join("merged");
    let o = run(&["merge", &p(&merged), &p(&a), &p(&b)]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("unfinished shard") && e.contains("--resume"), "{e}");
    assert!(run(&["run", "--resume", &p(&b), "--quiet"]).status.success());
    let o = run(&["merge", &p(&merged), &p(&a), &p(&b)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    assert_eq!(read(&whole)["results"], read(&merged)["results"]);
    for f in ["timeseries.csv", "profiles.csv"] {
        assert_eq!(std::fs::read(whole.join(f)).unwrap(), std::fs::read(merged.join(f)).unwrap(), "{f}");
    }
    assert_eq!(read(&merged)["shards"][1]["trajectories"], serde_json::json!([2, 3]));
}
