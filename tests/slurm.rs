//! `reproduce --submit slurm` through a real Slurm: a one-node cluster
//! started by `scripts/slurm-local.sh` (CI installs Slurm and munge). The
//! sharded sweep (2 sizes × 2 shards) goes through sbatch, job arrays and
//! afterok dependencies, and its Table 1 and size files must equal those
//! of the same sweep run here unsharded.
//!
//! Skipped, with a message, only where no Slurm can be started (no packages,
//! not root); GRANWGPU_REQUIRE_SLURM=1 (CI) makes that a failure.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granwgpu"))
}

fn slurm_conf() -> PathBuf {
    let dir =
        std::env::var_os("GRANWGPU_SLURM_DIR").map_or_else(|| PathBuf::from("/tmp/granwgpu-slurm"), PathBuf::from);
    dir.join("slurm.conf")
}

/// Starts the one-node cluster (idempotent); false if it cannot be started here.
fn start_slurm() -> bool {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-local.sh");
    let out = Command::new("bash").arg(&script).arg("start").output();
    let why = match out {
        Ok(o) if o.status.success() => return true,
        Ok(o) => format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)),
        Err(e) => format!("cannot run {}: {e}", script.display()),
    };
    if std::env::var_os("GRANWGPU_REQUIRE_SLURM").is_some() {
        panic!("GRANWGPU_REQUIRE_SLURM is set but no Slurm could be started: {why}");
    }
    eprintln!("skipping the Slurm test: no Slurm could be started here: {why}");
    false
}

/// The job's pending reason while it is queued or running; None once it is gone.
fn squeue_reason(job: &str) -> Option<String> {
    let o =
        Command::new("squeue").env("SLURM_CONF", slurm_conf()).args(["-h", "-j", job, "-o", "%r"]).output().unwrap();
    // squeue fails for a job that is gone (finished and purged).
    let text = String::from_utf8_lossy(&o.stdout).trim().to_string();
    (o.status.success() && !text.is_empty()).then_some(text)
}

/// Size files without what depends on the machine (wall time).
fn sizes(dir: &Path) -> Vec<serde_json::Value> {
    let mut v = Vec::new();
    for r in ["0.800", "0.880"] {
        let text = std::fs::read_to_string(dir.join(format!("alpha-0.900/size-{r}.json"))).unwrap();
        let mut j: serde_json::Value = serde_json::from_str(text.split_once('\n').unwrap().1).unwrap();
        j.as_object_mut().unwrap().remove("wall_seconds");
        v.push(j);
    }
    v
}

#[test]
fn sharded_sweep_through_slurm_equals_the_local_unsharded_sweep() {
    if !start_slurm() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let sweep = ["reproduce", "--preset", "smoke", "--sizes", "0.8,0.88", "--trajectories", "4", "--quiet"];
    let (cluster, local) = (root.path().join("cluster"), root.path().join("local"));
    let o = bin()
        .env("SLURM_CONF", slurm_conf())
        .args(sweep)
        .args(["--shards", "2", "--submit", "slurm", "--cpus-per-task", "1", "--out"])
        .arg(&cluster)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("alpha 0.9: 4 (size, shard) tasks to run"), "{text}");
    let table_job = text
        .lines()
        .find_map(|l| l.strip_prefix("submitted table "))
        .unwrap_or_else(|| panic!("no table job in: {text}"))
        .trim()
        .to_string();

    // Meanwhile, the same sweep here, unsharded.
    let o = bin().args(sweep).arg("--out").arg(&local).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let start = Instant::now();
    while let Some(reason) = squeue_reason(&table_job) {
        let logs = cluster.join("alpha-0.900/logs");
        assert!(
            !reason.contains("DependencyNeverSatisfied"),
            "a task or the merge failed; logs in {}: {:?}",
            logs.display(),
            std::fs::read_dir(&logs).unwrap().map(|e| e.unwrap().path()).collect::<Vec<_>>()
        );
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the Slurm jobs did not finish in 5 minutes; logs in {}",
            logs.display()
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let table = cluster.join("table1.json");
    assert!(
        table.exists(),
        "the table job ended without table1.json; merge log: {}; table log: {}",
        std::fs::read_to_string(cluster.join("alpha-0.900/logs/merge.log")).unwrap_or_default(),
        std::fs::read_to_string(cluster.join("slurm/table.log")).unwrap_or_default()
    );
    assert_eq!(std::fs::read(&table).unwrap(), std::fs::read(local.join("table1.json")).unwrap());
    assert_eq!(sizes(&cluster), sizes(&local));
    // Task output is named by size and shard.
    for name in ["size-0.8-shard-0-of-2.log", "size-0.88-shard-1-of-2.log"] {
        assert!(cluster.join("alpha-0.900/logs").join(name).exists(), "{name}");
    }

    // A resubmission finds nothing left to run.
    let o = bin().args(sweep).args(["--shards", "2", "--submit", "print", "--out"]).arg(&cluster).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("alpha 0.9: 0 (size, shard) tasks"), "{text}");
}
