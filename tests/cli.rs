//! The command line: subcommands, their outputs and their errors.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granwgpu"))
}

/// `granwgpu theory` prints the theory column of Table 1.
#[test]
fn theory_command_reproduces_table1() {
    let out = bin().arg("theory").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for lc in ["7.86", "5.70", "4.77", "4.23", "3.88"] {
        assert!(text.contains(&format!(" {lc} ")), "missing {lc} in\n{text}");
    }
    let out = bin().args(["theory", "--alpha", "0.9", "--json"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v[0]["critical_length"].as_f64().unwrap() - 5.70).abs() < 0.005);
}

/// `granwgpu theory --beta … --strength …` adds the rough-sphere ratio and
/// the white-noise temperature (one JSON document with --json); a β out of
/// range is an error before anything is printed.
#[test]
fn theory_command_gives_the_effects() {
    let out = bin().args(["theory", "--alpha", "0.9", "--beta", "0", "--beta", "1", "--strength", "0.15848"]).output();
    let text = String::from_utf8(out.unwrap().stdout).unwrap();
    assert!(text.contains("0.573792") && text.contains("1.123124"), "{text}");
    assert!(text.contains("T = 0.499997"), "{text}");
    let out = bin().args(["theory", "--alpha", "0.9", "--beta", "-0.5", "--json"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["rough"][0]["temperature_ratio"].as_f64().unwrap() - 0.342627).abs() < 1e-6);
    assert!((v["smooth"][0]["a2_white_noise"].as_f64().unwrap() + 0.011791).abs() < 1e-6);
    let out = bin().args(["theory", "--beta", "2"]).output().unwrap();
    assert!(!out.status.success() && out.stdout.is_empty());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--beta 2: the tangential restitution must lie in [-1, 1]"));
}

/// `granwgpu theory --box` gives a box's critical lengths, its k_min modes'
/// rates (the sheet at 1.5 L_c: shear unstable, heat marginal) and, for a
/// stable box, the shear modes' ⟨ε⟩; bad boxes are errors.
#[test]
fn theory_command_describes_a_box() {
    let out =
        bin().args(["theory", "--alpha", "0.9", "--box", "8.54,8.54,0.2", "--cells", "42,42,1"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("L_h (heat) = 8.5712") && text.contains("shear mode(s) unstable"), "{text}");
    assert!(text.contains("k_min along x") && text.contains("k_min along y") && !text.contains("along z"), "{text}");
    let args =
        ["theory", "--alpha", "0.9", "--box", "5.1,5.1,5.1", "--cells", "26,26,26", "--particles", "87880", "--json"];
    let out = bin().args(args).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let b = &v[0];
    assert_eq!(b["axes"].as_array().unwrap().len(), 3);
    assert!(b["axes"][0]["shear_power_rate"].as_f64().unwrap() < 0.0);
    assert!(b["epsilon_critical"].as_f64().unwrap() > 0.0);
    assert!(b["epsilon"].as_f64().unwrap() > b["epsilon_critical"].as_f64().unwrap());
    assert!(b["epsilon_lattice"].as_f64().unwrap() > b["epsilon"].as_f64().unwrap());
    for (bad, says) in [
        (&["--box", "1,2"][..], "three lengths"),
        (&["--box", "1,-2,3"][..], "side y"),
        (&["--box", "1,1,1", "--alpha", "1"][..], "inelastic"),
    ] {
        let out = bin().arg("theory").args(bad).output().unwrap();
        assert!(!out.status.success());
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(says),
            "{bad:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// `granwgpu theory --species … --strength XI2` adds the mixture's
/// white-noise steady state, Maxwellian and first Sonine (the heavy
/// species colder); a strength that is not positive, or an elastic mixture
/// (no steady state), is an error that says so.
#[test]
fn theory_command_gives_a_mixtures_white_noise_state() {
    let sp = ["theory", "--species", "heavy:4:1:0.5", "--species", "light:1:1:0.5", "--alpha", "0.8"];
    let out = bin().args(sp).args(["--strength", "0.3", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let w = &v["white_noise"];
    assert_eq!(w["particles"].as_u64(), Some(2000));
    let (r, rs) = (w["temperature_ratio"].as_f64().unwrap(), w["first_sonine"]["temperature_ratio"].as_f64().unwrap());
    assert!(r < 1.0 && rs < r && (r - rs).abs() < 0.01, "{w}");
    assert!(w["first_sonine"]["temperature"].as_f64().unwrap() > 0.0 && w["converged"].as_bool().unwrap());
    let text = String::from_utf8(bin().args(sp).args(["--strength", "0.3"]).output().unwrap().stdout).unwrap();
    assert!(text.contains("white-noise steady state") && text.contains("first Sonine: T = "), "{text}");
    for (bad, says) in [(&["--strength=-1"][..], "positive"), (&["--strength", "0.3", "--alpha", "1"][..], "elastic")] {
        let mut args: Vec<&str> = sp.to_vec();
        if bad.contains(&"--alpha") {
            args.truncate(args.len() - 2);
        }
        let out = bin().args(&args).args(bad).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{bad:?}: {err}");
    }
}

/// `granwgpu bench --json-out FILE` prints the human summary and writes the
/// same results as JSON; `--repeats 0` is an error that says why.
#[test]
fn bench_command_writes_json_and_rejects_zero_repeats() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench-json-out");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bench.json");
    let _ = std::fs::remove_file(&file);
    let args = ["bench", "--backend", "cpu", "--workload", "homogeneous", "--size", "400", "--steps", "10"];
    let out = bin().args(args).args(["--repeats", "2", "--json-out"]).arg(&file).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("particle-steps/s") && text.contains("collide"), "{text}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(v[0]["workload"], "homogeneous");
    assert_eq!(v[0]["particles"], 400);
    assert_eq!(v[0]["particle_steps_per_second_all"].as_array().unwrap().len(), 2);
    let out = bin().args(args).args(["--repeats", "0"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--repeats 0"));
}

/// `run --stop-at-step N` stops at the first sample at or after N with
/// status 130 and a checkpoint; `--resume` then finishes with the results of
/// the run done in one go.
#[test]
fn stop_at_step_then_resume_equals_the_whole_run() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-stop-at-step");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlength = 1.0\nparticles_per_cell = 40\n[run]\ntrajectories = 2\nequilibrate = { steps = 100 }\nsample = { steps = 600 }\n",
    )
    .unwrap();
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    let st = bin().args(["run", "--quiet", "--out"]).arg(&whole).arg(&scene).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let st = bin().args(["run", "--quiet", "--stop-at-step", "305", "--out"]).arg(&parts).arg(&scene).output().unwrap();
    assert_eq!(st.status.code(), Some(130), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(parts.join("checkpoint.bin").exists());
    let st = bin().args(["run", "--quiet", "--resume"]).arg(&parts).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (read(&whole), read(&parts));
    assert_eq!(b["resumed_from_step"], 310);
    assert_eq!(a["results"], b["results"]);
}

/// The shipped scenes of the effects run with the README's run command
/// (shortened), and their printed summaries give the theory beside the
/// measurement; the stage list shows the thermostat's stream stage and no
/// other new work.
#[test]
fn shipped_effect_scenes_run() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("effect-scenes");
    let _ = std::fs::remove_dir_all(&dir);
    let short =
        ["--set", "run.equilibrate.collisions_per_particle=5", "--set", "run.sample.collisions_per_particle=10"];
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (scene, expect) in [("rough-hcs", "temperature_ratio"), ("white-noise", "temperature ")] {
        let out = bin()
            .args(["run", "--quiet", "--out"])
            .arg(dir.join(scene))
            .arg(root.join(format!("scenes/{scene}.toml")))
            .args(short)
            .output()
            .unwrap();
        assert!(out.status.success(), "{scene}: {}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let line = text.lines().find(|l| l.trim_start().starts_with(expect)).unwrap_or_else(|| panic!("{text}"));
        assert!(line.contains("(theory "), "{scene}: {line}");
        let stages: Vec<&str> = text.lines().filter_map(|l| l.trim_start().strip_prefix("stage ")).collect();
        let names: Vec<&str> = stages.iter().map(|l| l.split_whitespace().next().unwrap()).collect();
        // (A freely cooling cell would run collide and sample only.)
        assert_eq!(names, ["stream", "collide", "recentre", "sample"], "{scene}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(scene).join("summary.json")).unwrap()).unwrap();
        assert!(summary["results"]["theory"].is_object(), "{scene}");
        // Rough spheres' T_rot/T_tr over time; nothing of the sort for smooth ones.
        let rotation = dir.join(scene).join("rotation.csv");
        assert_eq!(rotation.exists(), scene == "rough-hcs", "{scene}");
        if scene == "rough-hcs" {
            let text = std::fs::read_to_string(rotation).unwrap();
            assert!(text.starts_with("step,time,phase,collisions_per_particle,temperature_ratio,"), "{text}");
            let first: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
            // The run starts at equipartition.
            assert!((first[4].parse::<f64>().unwrap() - 1.0).abs() < 0.05, "{first:?}");
        }
    }
}

/// Library errors say what is wrong; the command line adds the option that
/// fixes it: a backend without an adapter, and a folder holding results.
#[test]
fn the_command_line_adds_its_advice_to_library_errors() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/homogeneous.toml");
    // Linux has no Metal: the typed NoAdapter error, with the CLI's advice.
    let out = bin().arg("run").arg(&scene).args(["--backend", "metal", "--quiet", "--out"]).arg(dir.path()).output();
    let err = String::from_utf8(out.unwrap().stderr).unwrap();
    assert!(err.contains("no usable GPU adapter on Metal") && err.ends_with(": use --backend cpu\n"), "{err}");
    std::fs::write(dir.path().join("summary.json"), "{}").unwrap();
    let out = bin().arg("run").arg(&scene).args(["--quiet", "--out"]).arg(dir.path()).output().unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("already holds the results of a run: choose another --out"), "{err}");
}

/// `reproduce --estimate-only` states the cost on this machine, on a Slurm
/// array of `--shards N` per size (its tasks and longest task), and a GPU's bound from the traffic
/// model, marked as a prediction; it runs nothing.
#[test]
fn the_paper_preset_states_its_cost_three_ways() {
    let dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args(["reproduce", "--preset", "paper", "--alpha", "0.9", "--estimate-only", "--shards", "4", "--out"])
        .arg(dir.path().join("p"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stderr).unwrap();
    assert!(text.contains("estimated cost:") && text.contains("particle-steps/s on cpu"), "{text}");
    assert!(text.contains("on one GPU (a prediction, not a measurement)") && text.contains("bytes per particle-step"));
    // The paper's 16 ratios at α = 0.9 are 14 whole-layer sizes.
    assert!(text.contains("on a Slurm array (--shards 4): 14 sizes × 4 shards = 56 tasks, the longest"), "{text}");
    assert!(!dir.path().join("p").join("alpha-0.900").exists(), "an estimate runs no size");
}
