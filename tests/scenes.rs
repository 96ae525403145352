//! Scene files: every good scene resolves (and the small ones run), every bad
//! scene fails with the message written in its `# expect:` line.

use granwgpu::{Backend, RunOptions, Scene, Simulation};
use std::path::{Path, PathBuf};

fn files(dir: &str) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no scenes in {}", root.display());
    v
}

fn load_and_resolve(p: &Path) -> anyhow::Result<granwgpu::Setup> {
    Ok(Scene::load(p, &[])?.resolve()?)
}

#[test]
fn bad_scenes_fail_with_their_expected_message() {
    let mut failures = Vec::new();
    for p in files("tests/scenes/bad") {
        let text = std::fs::read_to_string(&p).unwrap();
        let expect = text
            .lines()
            .find_map(|l| l.strip_prefix("# expect:"))
            .unwrap_or_else(|| panic!("{} has no `# expect:` line", p.display()))
            .trim();
        match load_and_resolve(&p) {
            Ok(_) => failures.push(format!("{}: accepted, expected error `{expect}`", p.display())),
            Err(e) => {
                let msg = format!("{e:#}");
                if !msg.contains(expect) {
                    failures.push(format!("{}:\n  expected `{expect}`\n  got      `{msg}`", p.display()));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Every shipped and good scene resolves, and survives a round trip through
/// TOML unchanged (`cost` re-parses a scene it has serialised): the
/// resolved setup of the re-read scene is the original's.
#[test]
fn shipped_and_good_scenes_round_trip() {
    for p in files("scenes").into_iter().chain(files("tests/scenes/good")) {
        let scene = Scene::load(&p, &[]).unwrap_or_else(|e| panic!("{}: {e:#}", p.display()));
        let s = scene.resolve().unwrap_or_else(|e| panic!("{}: {e:#}", p.display()));
        let text = toml::to_string(&scene).unwrap();
        let again = Scene::parse(&text, &p, &[]).unwrap_or_else(|e| panic!("{} re-read: {e:#}\n{text}", p.display()));
        assert_eq!(format!("{:?}", again.resolve().unwrap()), format!("{s:?}"), "{}", p.display());
    }
}

/// The paper's scene is the paper's geometry: N_x = N̄_c/Δx = 2500 ℓ0⁻¹,
/// L_x a whole number of 0.04 ℓ0 layers within one layer of 0.9 L_c(0.9).
#[test]
fn paper_scene_has_the_paper_geometry() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper-layers.toml");
    let s = load_and_resolve(&p).unwrap();
    let lc = granwgpu::theory::critical_length(0.9);
    let slabs = s.domain.slabs().expect("the paper's scene is layered");
    assert!((slabs.width - 0.04).abs() < 1e-12);
    assert!((slabs.length - slabs.cells as f64 * slabs.width).abs() < 1e-9);
    assert!((slabs.length - 0.9 * lc).abs() <= 0.5 * slabs.width + 1e-9, "L_x = {} vs {}", slabs.length, 0.9 * lc);
    assert_eq!(s.physics.particles, 100 * s.domain.cells(), "N = N̄_c M");
}

#[test]
fn good_test_scenes_run() {
    for p in files("tests/scenes/good") {
        let scene = Scene::load(&p, &[]).unwrap();
        let mut sim = Simulation::new(&scene, Backend::Cpu).unwrap();
        let o = sim.run(&RunOptions::default()).unwrap();
        assert!(!o.interrupted);
        assert_eq!(o.steps_done, sim.setup().total_steps());
        assert!(o.results.samples > 0, "{}", p.display());
    }
}

#[test]
fn set_overrides_reach_the_setup() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/homogeneous.toml");
    let over = ["run.trajectories=3".to_string(), "system.alpha=0.7".into(), "dynamics.splitting=lie".into()];
    let s = Scene::load(&p, &over).unwrap().resolve().unwrap();
    assert_eq!(s.execution.trajectories, 3);
    assert_eq!(s.physics.alpha, 0.7);
    assert_eq!(s.dynamics.splitting, granwgpu::scene::Splitting::Lie);
    let err = Scene::load(&p, &["system.alpha".to_string()]).unwrap_err().to_string();
    assert!(err.contains("expected KEY=VALUE"), "{err}");
}

/// `observe.reference`: a homogeneous run's summary.json gives T_h of ε to a
/// layered scene with the same N, α, Δs and splitting, and is refused when N
/// differs.
#[test]
fn reference_run_summary_gives_the_reference_temperature() {
    let dir = std::env::temp_dir().join(format!("granwgpu-reference-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let hom = "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"homogeneous\"
particles = 400
[run]
trajectories = 2
threads = 1
sample = { collisions_per_particle = 20 }
";
    let scene = Scene::parse(hom, Path::new("reference"), &[]).unwrap();
    let mut sim = Simulation::new(&scene, Backend::Cpu).unwrap();
    let o = sim.run(&RunOptions::default()).unwrap();
    granwgpu::report::write(&dir, &scene, sim.setup(), &o, &sim.series(), None, sim.notes()).unwrap();
    let measured = o.results.observables["temperature"];
    let summary = dir.join("summary.json");
    let layers = |n: u32| {
        format!(
            "version = 1
[system]
alpha = 0.9
[geometry]
kind = \"layers\"
length = 1.0
particles = {n}
[observe]
reference = \"{}\"
",
            summary.display()
        )
    };
    let s = Scene::parse(&layers(400), Path::new("layers"), &[]).unwrap().resolve().unwrap();
    assert_eq!(s.observation.reference.temperature, measured.mean);
    assert_eq!(s.observation.reference.stderr, measured.stderr);
    let err = Scene::parse(&layers(500), Path::new("layers"), &[]).unwrap().resolve().unwrap_err().to_string();
    assert!(err.contains("the reference has N = 400"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A missing scene file names the path and the OS error once, with a hint.
#[test]
fn missing_scene_file_is_reported_once() {
    let e = anyhow::Error::from(Scene::load(Path::new("no/such/scene.toml"), &[]).unwrap_err());
    let msg = format!("{e:#}");
    assert!(msg.starts_with("cannot read scene file no/such/scene.toml"), "{msg}");
    assert_eq!(msg.matches("os error").count(), 1, "{msg}");
    assert!(msg.contains("scenes/"), "{msg}");
}
