//! Checkpoints and interruptions lose nothing: an interrupted (Ctrl-C) or
//! killed run resumed from its last checkpoint gives, on the CPU, results
//! bitwise identical to the run done in one go; finished results are never
//! overwritten.

use granwgpu::{Backend, RunOptions, Scene, Simulation, checkpoint};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const SCENE: &str = "version = 1
[system]
alpha = 0.85
[geometry]
kind = \"layers\"
length = 2.0
particles_per_cell = 50
[run]
trajectories = 3
seed = 17
checkpoint_seconds = 0.2
equilibrate = { steps = 500 }
sample = { steps = 12000 }
[observe]
profiles = true
modes = 2
";

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn results_json(o: &granwgpu::simulation::Outcome) -> String {
    serde_json::to_string(&o.results).unwrap()
}

/// Interrupt (as Ctrl-C does) somewhere in the middle, resume: bitwise equal.
#[test]
fn interrupted_and_resumed_run_is_bitwise_identical() {
    let scene = Scene::parse(SCENE, Path::new("ck"), &[]).unwrap();
    let mut whole = Simulation::new(&scene, Backend::Cpu).unwrap();
    let reference = results_json(&whole.run(&RunOptions::default()).unwrap());

    let dir = tmp("checkpoint-interrupt");
    std::fs::create_dir_all(&dir).unwrap();
    // As Ctrl-C does: the flag is raised while the run goes on.
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let stopper = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        f.store(true, Ordering::SeqCst);
    });
    let mut first = Simulation::new(&scene, Backend::Cpu).unwrap();
    let opts =
        RunOptions { interrupt: Some(flag), checkpoint: Some((dir.clone(), scene.clone())), ..RunOptions::default() };
    let o = first.run(&opts).unwrap();
    stopper.join().unwrap();
    assert!(o.interrupted, "the run finished before the interruption: make it longer");
    assert!(o.checkpoints_written >= 1);

    let c = checkpoint::read(&dir, checkpoint::Which::Latest).unwrap();
    let at = c.step;
    assert!(at > 0 && at < c.setup.total_steps());
    let mut resumed = Simulation::resume(c, Backend::Cpu, None).unwrap();
    let o2 = resumed.run(&RunOptions::default()).unwrap();
    assert_eq!(o2.resumed_from_step, at);
    assert!(!o2.interrupted);
    assert_eq!(results_json(&o2), reference, "resumed from step {at}: results differ");
}

/// The effects' state survives a checkpoint: rough spheres kicked by the
/// thermostat (spins, rotational energy, the kicks' keys and clock, every
/// step and every 5), stopped mid-run and resumed, give the results of the
/// run done in one go, bit for bit.
#[test]
fn rough_kicked_run_resumes_bitwise() {
    for k in [1, 5] {
        let text = SCENE.replace("alpha = 0.85\n", "alpha = 0.85\nroughness = { beta = 0.2 }\n").replace(
            "[run]\n",
            &format!(
                "[dynamics]\nrepresentation = \"cooling\"\nthermostat = {{ kind = \"white-noise\", strength = 0.2, kick_every = {k} }}\n[run]\n"
            ),
        );
        let text = text.replace("sample = { steps = 12000 }", "sample = { steps = 1500 }");
        let scene = Scene::parse(&text, Path::new("ck-effects"), &[]).unwrap();
        let reference =
            results_json(&Simulation::new(&scene, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap());
        let dir = tmp(&format!("checkpoint-effects-{k}"));
        std::fs::create_dir_all(&dir).unwrap();
        let mut first = Simulation::new(&scene, Backend::Cpu).unwrap();
        assert_eq!(first.plan().kick_every, k);
        let stop = 1200;
        let opts = RunOptions {
            checkpoint: Some((dir.clone(), scene.clone())),
            stop_at_step: Some(stop),
            ..RunOptions::default()
        };
        assert!(first.run(&opts).unwrap().interrupted);
        let c = checkpoint::read(&dir, checkpoint::Which::Latest).unwrap();
        assert_eq!(c.step, stop);
        assert!(c.trajectories[0].particles.is_rough() && c.trajectories[0].rot_energy > 0.0);
        let o = Simulation::resume(c, Backend::Cpu, None).unwrap().run(&RunOptions::default()).unwrap();
        assert_eq!(results_json(&o), reference, "kicks every {k}: resumed from step {stop}: results differ");
        assert!(o.results.observables.contains_key("temperature_ratio"));
    }
}

/// Runs `scene` in one go, then stopped at `stop` and resumed from its
/// checkpoint in `name`: asserts the results are the same bit for bit, and
/// hands the checkpoint to `check` first.
fn resumes_bitwise(scene: &Scene, name: &str, stop: u64, check: impl Fn(&checkpoint::Checkpoint)) {
    let reference = results_json(&Simulation::new(scene, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap());
    let dir = tmp(name);
    std::fs::create_dir_all(&dir).unwrap();
    let opts = RunOptions {
        checkpoint: Some((dir.clone(), scene.clone())),
        stop_at_step: Some(stop),
        ..RunOptions::default()
    };
    assert!(Simulation::new(scene, Backend::Cpu).unwrap().run(&opts).unwrap().interrupted);
    let c = checkpoint::read(&dir, checkpoint::Which::Latest).unwrap();
    assert_eq!(c.step, stop);
    check(&c);
    let o = Simulation::resume(c, Backend::Cpu, None).unwrap().run(&RunOptions::default()).unwrap();
    assert_eq!(results_json(&o), reference, "{name}: resumed from step {stop}: results differ");
}

/// A strip of disks (two velocity components, no v_z) stopped mid-run and
/// resumed from its checkpoint gives the results of the run done in one go,
/// bit for bit, and its checkpoint holds disks.
#[test]
fn a_disk_run_resumes_bitwise() {
    let text = SCENE.replace("alpha = 0.85\n", "alpha = 0.85\ndimension = 2\n");
    let text = text.replace("sample = { steps = 12000 }", "sample = { steps = 1500 }");
    let scene = Scene::parse(&text, Path::new("ck-disks"), &[]).unwrap();
    resumes_bitwise(&scene, "checkpoint-disks", 900, |c| {
        assert_eq!(c.trajectories[0].particles.velocity_dimension(), granwgpu::Dimension::Two);
        assert!(c.trajectories[0].particles.vz.is_empty());
    });
}

/// The same for a planar box of disks: positions x, y only in the
/// checkpoint, the grid's sums restored, the resumed run bitwise.
#[test]
fn a_planar_disk_box_resumes_bitwise() {
    let text = "version = 1
[system]
dimension = 2
alpha = 0.8
[geometry]
kind = \"box\"
cells = [10, 8]
lengths = [3.0, 2.4]
particles_per_cell = 10
[run]
trajectories = 3
seed = 9
equilibrate = { steps = 200 }
sample = { steps = 800 }
[observe]
every = 20
modes = 2
";
    let scene = Scene::parse(text, Path::new("ck-disk-box"), &[]).unwrap();
    resumes_bitwise(&scene, "checkpoint-disk-box", 500, |c| {
        let p = &c.trajectories[0].particles;
        assert_eq!((p.x.len(), p.y.len(), p.z.len(), p.vz.len()), (800, 800, 0, 0));
    });
}

/// A run stopped before its first sample says that nothing has been sampled
/// and when the first sample comes, not that its few trajectories make a poor
/// error bar.
#[test]
fn a_run_stopped_before_its_first_sample_says_so() {
    let scene = Scene::parse(SCENE, Path::new("ck-no-sample"), &[]).unwrap();
    let opts = RunOptions { stop_at_step: Some(1), ..RunOptions::default() };
    let o = Simulation::new(&scene, Backend::Cpu).unwrap().run(&opts).unwrap();
    assert!(o.interrupted && o.results.samples == 0);
    let w = o.results.warnings.join("\n");
    assert!(w.contains("nothing sampled yet") && w.contains("first sample comes at step 510"), "{w}");
    assert!(!w.contains("trajectories: their spread"), "{w}");
}

/// An observable asked by a misspelt name is an error that names it and the
/// ones there are, not 0 ± 0.
#[test]
fn a_misspelt_observable_is_an_error() {
    let scene = Scene::parse(SCENE, Path::new("ck-names"), &["run.sample={ steps = 200 }".into()]).unwrap();
    let o = Simulation::new(&scene, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap();
    assert!(o.results.observable("sigma_e2").unwrap().mean > 0.0);
    let e = o.results.observable("sigma_e").unwrap_err().to_string();
    assert!(e.contains("\"sigma_e\"") && e.contains("sigma_e2") && e.contains("misspelt"), "{e}");
    // A real name this steady run does not sample (the Haff fit of free cooling).
    let e = o.results.observable("haff_zeta_star").unwrap_err().to_string();
    assert!(e.contains("does not sample it") && e.contains("epsilon"), "{e}");
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granwgpu"))
}

/// Kill -9 the process once it has checkpointed; `--resume` finishes the run
/// with the same results as an uninterrupted one.
#[test]
fn killed_process_resumes_from_its_last_checkpoint() {
    let dir = tmp("checkpoint-kill");
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let (a, b) = (dir.join("whole"), dir.join("killed"));
    let st = bin().args(["run", "--quiet", "--out"]).arg(&a).arg(&scene).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));

    let mut child = bin().args(["run", "--quiet", "--out"]).arg(&b).arg(&scene).spawn().unwrap();
    let t = Instant::now();
    while !checkpoint::path(&b).exists() {
        assert!(t.elapsed() < Duration::from_secs(60), "no checkpoint written");
        if child.try_wait().unwrap().is_some() {
            panic!("the run ended before it could be killed: make it longer");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(150));
    // While it runs, the folder is its own: a second run there is refused
    // at once, with the owner's pid.
    let second = bin().args(["run", "--quiet", "--out"]).arg(&b).arg(&scene).output().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success() && err.contains("in use by another granwgpu process"), "{err}");
    assert!(err.contains(&format!("pid {}", child.id())), "{err}");
    child.kill().unwrap();
    let _ = child.wait();
    assert!(!b.join("summary.json").exists() || checkpoint::path(&b).exists());
    // The killed process left its lock file, which blocks nothing.
    assert!(b.join(granwgpu::run_folder::LOCK_FILE).exists());

    // A new run may not start over the unfinished one.
    let refused = bin().args(["run", "--quiet", "--out"]).arg(&b).arg(&scene).output().unwrap();
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("--resume"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );

    let st = bin().args(["run", "--quiet", "--resume"]).arg(&b).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(!checkpoint::path(&b).exists(), "the checkpoint of a finished run is removed");
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let (ra, rb) = (read(&a), read(&b));
    assert!(rb["resumed_from_step"].as_u64().unwrap() > 0);
    assert_eq!(ra["results"], rb["results"]);

    // Finished results are never overwritten by a new run.
    let refused = bin().args(["run", "--quiet", "--out"]).arg(&a).arg(&scene).output().unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("already holds the results"));
}

#[test]
fn resume_without_checkpoint_is_a_clear_error() {
    let dir = tmp("checkpoint-none");
    let out = bin().args(["run", "--resume"]).arg(&dir).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no checkpoint to resume"), "{err}");
}

/// A run folder with a latest and a previous checkpoint (the run
/// checkpoints at every sample and is stopped at step 2000).
fn interrupted_folder(name: &str) -> (PathBuf, PathBuf) {
    let dir = tmp(name);
    std::fs::create_dir_all(&dir).unwrap();
    let text = SCENE.replace("checkpoint_seconds = 0.2", "checkpoint_seconds = 0.000001");
    let scene_path = dir.join("scene.toml");
    std::fs::write(&scene_path, &text).unwrap();
    let scene = Scene::parse(&text, Path::new("ck"), &[]).unwrap();
    let mut sim = Simulation::new(&scene, Backend::Cpu).unwrap();
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let opts = RunOptions { checkpoint: Some((run.clone(), scene)), stop_at_step: Some(2000), ..RunOptions::default() };
    let o = sim.run(&opts).unwrap();
    assert!(o.interrupted && o.checkpoints_written >= 2, "{} checkpoints", o.checkpoints_written);
    assert!(checkpoint::previous_path(&run).exists());
    (run, scene_path)
}

/// Every file of a folder with its contents, to show that nothing changed
/// (but the lock file, which holds the pid of whoever last owned it).
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap())
        })
        .filter(|(name, _)| name != granwgpu::run_folder::LOCK_FILE)
        .collect();
    v.sort();
    v
}

fn resume_fails(dir: &Path, expect: &[&str]) {
    let before = contents(dir);
    let out = bin().args(["run", "--quiet", "--resume"]).arg(dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "resumed from a bad checkpoint: {err}");
    for e in expect {
        assert!(err.contains(e), "expected {e:?} in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(contents(dir), before, "a failed resume changed the folder");
}

/// A flipped byte, a truncated file, a file of another format version and a
/// state that cannot be continued are each a clear error that changes
/// nothing; `--previous` then resumes from the checkpoint kept before, and
/// the result equals the uninterrupted run's.
#[test]
fn damaged_checkpoints_are_refused_and_the_previous_one_resumes() {
    let (dir, scene_path) = interrupted_folder("checkpoint-damage");
    let path = checkpoint::path(&dir);
    let good = std::fs::read(&path).unwrap();

    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x01;
    std::fs::write(&path, &flipped).unwrap();
    resume_fails(&dir, &["checkpoint.bin is damaged", "does not match its checksum", "--previous"]);

    std::fs::write(&path, &good[..good.len() * 2 / 3]).unwrap();
    resume_fails(&dir, &["is damaged: truncated"]);
    std::fs::write(&path, &good[..7]).unwrap();
    resume_fails(&dir, &["not a granwgpu checkpoint file"]);

    let header_end = good.iter().position(|&b| b == b'\n').unwrap();
    let header = String::from_utf8(good[..header_end].to_vec()).unwrap();
    let other = header.replace(&format!("format={}", checkpoint::SEAL.format), "format=1");
    std::fs::write(&path, [other.as_bytes(), &good[header_end..]].concat()).unwrap();
    let expect = format!("checkpoint format 1; this build reads format {}", checkpoint::SEAL.format);
    resume_fails(&dir, &[&expect]);

    // A well-sealed checkpoint whose state is broken.
    std::fs::write(&path, &good).unwrap();
    let mut c = checkpoint::read(&dir, checkpoint::Which::Latest).unwrap();
    c.trajectories[1].particles.vy[5] = f64::NAN;
    let bad = checkpoint::CheckpointRef {
        granwgpu_version: &c.granwgpu_version,
        scene: &c.scene,
        setup: &c.setup,
        step: c.step,
        trajectories: &c.trajectories,
        observer: &c.observer,
    };
    std::fs::remove_file(&path).unwrap();
    let prev = std::fs::read(checkpoint::previous_path(&dir)).unwrap();
    checkpoint::write(&dir, &bad).unwrap();
    std::fs::write(checkpoint::previous_path(&dir), &prev).unwrap();
    resume_fails(&dir, &["cannot be resumed", "trajectory 1: particle 5 has a non-finite velocity"]);

    // The previous checkpoint is intact: resume from it, finish, compare.
    let st = bin().args(["run", "--quiet", "--previous", "--resume"]).arg(&dir).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(!checkpoint::path(&dir).exists() && !checkpoint::previous_path(&dir).exists());
    let whole = dir.parent().unwrap().join("whole");
    let st = bin().args(["run", "--quiet", "--out"]).arg(&whole).arg(&scene_path).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    assert_eq!(read(&dir)["results"], read(&whole)["results"]);
}

/// A binary mixture (species indices and w = √m v in the state, per-species
/// sums in the blocks) stopped mid-run and resumed gives the results of the
/// run done in one go, bit for bit.
#[test]
fn a_mixture_resumes_bitwise() {
    let text = "version = 1
[system]
restitution = { \"a-a\" = 0.9, \"a-b\" = 0.8, \"b-b\" = 0.7 }
[[species]]
name = \"a\"
mass = 3.0
diameter = 1.5
fraction = 0.3
[[species]]
name = \"b\"
fraction = 0.7
[geometry]
kind = \"homogeneous\"
particles = 600
[run]
trajectories = 3
seed = 4
equilibrate = { steps = 300 }
sample = { steps = 900 }
";
    let scene = Scene::parse(text, Path::new("ck-mixture"), &[]).unwrap();
    resumes_bitwise(&scene, "checkpoint-mixture", 700, |c| {
        let p = &c.trajectories[0].particles;
        assert_eq!(p.species.len(), 600);
        assert_eq!(p.species.iter().filter(|&&k| k == 0).count(), 180);
    });
}
