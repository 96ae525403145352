//! `granwgpu reproduce --submit slurm|print`: the sweep as Slurm jobs.
//!
//! Per α, one job array whose tasks are the (size, shard) pairs not finished
//! yet; each task runs shard K of N of the size's layered run and of its
//! homogeneous reference (`granwgpu sweep task`). One merge job per α
//! (`--dependency=afterok:` on its array) merges the shards bitwise into the
//! size files and analyses the α (`granwgpu sweep merge`); a final job
//! (`afterok` on every merge) writes Table 1 and the figures (`granwgpu
//! sweep table`). Everything is written under `OUT/slurm/`: the batch
//! scripts, the task lists, and `submit.sh`, which submits the chain with
//! `sbatch --parsable`. `--submit slurm` runs `submit.sh`; `--submit print`
//! only writes it, for clusters with their own wrappers.
//!
//! Resubmitting after a failure runs only what is missing: finished shards
//! and sizes are left out of the task lists (and a task whose shard is
//! finished returns at once). Each task's output goes to
//! `OUT/alpha-*/logs/size-R-shard-K-of-N.log`.

use super::{Options, SweepSpec, size_cost, size_path};
use crate::scene::Shard;
use crate::simulation::Backend;
use anyhow::Context;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

crate::named_enum! {
    /// What `reproduce --submit` does with the batch scripts.
    pub enum Submit {
        /// Write the scripts and submit them with sbatch.
        Slurm => "slurm",
        /// Only write them (OUT/slurm/submit.sh submits them).
        Print => "print",
    }
}

/// Per-task resources and the scheduler's options.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    pub submit: Submit,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// CPUs per task (default: 1 for a GPU backend's host thread plus one,
    /// 4 for the CPU engine).
    pub cpus_per_task: Option<u32>,
    /// Time limit per task; default: the cost estimate at the measured rate
    /// times `time_margin`, at least 10 minutes.
    pub time_limit: Option<String>,
    pub time_margin: f64,
    /// More `#SBATCH` options, verbatim (e.g. `--qos=long`).
    pub extra: Vec<String>,
}

/// Slurm's D-HH:MM:SS.
fn slurm_time(seconds: f64) -> String {
    let s = seconds.ceil().max(60.0) as u64;
    format!("{}-{:02}:{:02}:{:02}", s / 86400, s / 3600 % 24, s / 60 % 60, s % 60)
}

fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

fn header(name: &str, log: &Path, time: &str, cpus: u32, gpu: bool, o: &SlurmOptions) -> String {
    let mut s = format!(
        "#!/bin/bash\n#SBATCH --job-name={name}\n#SBATCH --output={}\n#SBATCH --time={time}\n#SBATCH --cpus-per-task={cpus}\n#SBATCH --ntasks=1\n",
        log.display()
    );
    if gpu {
        s.push_str("#SBATCH --gres=gpu:1\n");
    }
    if let Some(p) = &o.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    if let Some(a) = &o.account {
        let _ = writeln!(s, "#SBATCH --account={a}");
    }
    for e in &o.extra {
        let _ = writeln!(s, "#SBATCH {e}");
    }
    s.push_str("set -euo pipefail\n");
    s
}

/// What was written (and submitted).
pub struct Submission {
    pub dir: PathBuf,
    /// Tasks per α.
    pub tasks: Vec<(f64, usize)>,
    /// "NAME ID" of each job sbatch accepted, the table job last (empty for `print`).
    pub jobs: Vec<String>,
}

/// Writes the batch scripts of the unfinished part of the sweep and, for
/// `Submit::Slurm`, submits them. `rate` is the measured particle-steps per
/// second of one task (for the time limits).
pub fn submit(spec: &SweepSpec, opts: &Options, slurm: &SlurmOptions, rate: f64) -> anyhow::Result<Submission> {
    let out = std::path::absolute(&opts.out)?;
    let dir = out.join("slurm");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let exe = std::env::current_exe().context("cannot find the granwgpu executable")?;
    let n = opts.shards.max(1);
    let gpu = !matches!(opts.backend, Backend::Cpu);
    let cpus = slurm.cpus_per_task.unwrap_or(if gpu { 2 } else { 4 });
    let mut engine = format!("--backend {}", opts.backend);
    if let Some(a) = &opts.adapter {
        engine += &format!(" --adapter '{}'", a.replace('\'', r"'\''"));
    }
    let mut chain = String::from(
        "#!/bin/bash\n# Submits the sweep: per alpha a job array of (size, shard) tasks, then its merge;\n# then Table 1 and the figures. Written by granwgpu reproduce --submit.\nset -euo pipefail\ncd \"$(dirname \"$0\")\"\nmerges=()\n",
    );
    let mut tasks = Vec::new();
    for (ai, &alpha) in spec.alphas.iter().enumerate() {
        let tag = format!("alpha-{alpha:.3}");
        let logs = super::alpha_dir(&out, alpha).join("logs");
        std::fs::create_dir_all(&logs)?;
        let mut list = String::new();
        let mut longest: f64 = 0.0;
        let mut count = 0;
        for r in spec.sizes(alpha)?.0 {
            if super::load_size(&size_path(&out, alpha, r), &super::key(spec, alpha, r))?.is_some() {
                continue;
            }
            let mut pending = false;
            for k in 0..n {
                if super::shard_done(spec, alpha, r, Shard { index: k, count: n }, &out)? {
                    continue;
                }
                let _ = writeln!(list, "{r} {k}");
                count += 1;
                pending = true;
            }
            if pending {
                longest = longest.max(size_cost(spec, alpha, r)? / n as f64 / rate);
            }
        }
        tasks.push((alpha, count));
        let time = slurm.time_limit.clone().unwrap_or_else(|| slurm_time((longest * slurm.time_margin).max(600.0)));
        let list_path = dir.join(format!("{tag}.tasks"));
        crate::files::write_atomic(&list_path, list.as_bytes())?;
        let array = dir.join(format!("{tag}-tasks.sh"));
        let mut s =
            header(&format!("granwgpu-{tag}"), &dir.join(format!("{tag}-task-%a.out")), &time, cpus, gpu, slurm);
        let _ = write!(
            s,
            "read -r size shard < <(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {list})\nexec >{logs}/\"size-$size-shard-$shard-of-{n}.log\" 2>&1\nexec {exe} sweep task {out} --alpha {alpha} --size \"$size\" --shard \"$shard/{n}\" {engine} --threads \"${{SLURM_CPUS_PER_TASK:-0}}\"\n",
            list = quote(&list_path),
            logs = quote(&logs),
            exe = quote(&exe),
            out = quote(&out),
        );
        crate::files::write_atomic(&array, s.as_bytes())?;
        let merge = dir.join(format!("{tag}-merge.sh"));
        let mut s = header(&format!("granwgpu-{tag}-merge"), &logs.join("merge.log"), "0-01:00:00", 1, false, slurm);
        let _ = writeln!(s, "exec {} sweep merge {} --alpha {alpha} --shards {n}", quote(&exe), quote(&out));
        crate::files::write_atomic(&merge, s.as_bytes())?;
        let _ = write!(chain, "# alpha = {alpha}: {count} tasks\ndep{ai}=\n");
        if count > 0 {
            let _ = writeln!(
                chain,
                "array{ai}=$(sbatch --parsable --array=0-{} {})\necho \"job {tag}-tasks ${{array{ai}%%;*}}\"\ndep{ai}=\"--dependency=afterok:${{array{ai}%%;*}}\"",
                count - 1,
                quote(&array)
            );
        }
        let _ = writeln!(
            chain,
            "merge{ai}=$(sbatch --parsable $dep{ai} {})\necho \"job {tag}-merge ${{merge{ai}%%;*}}\"\nmerges+=(\"${{merge{ai}%%;*}}\")",
            quote(&merge)
        );
    }
    let table = dir.join("table.sh");
    let mut s = header("granwgpu-table", &dir.join("table.log"), "0-01:00:00", 1, false, slurm);
    let _ = writeln!(s, "exec {} sweep table {}", quote(&exe), quote(&out));
    crate::files::write_atomic(&table, s.as_bytes())?;
    let _ = writeln!(
        chain,
        "deps=$(IFS=:; echo \"${{merges[*]}}\")\ntable=$(sbatch --parsable --dependency=afterok:$deps {})\necho \"job table ${{table%%;*}}\"",
        quote(&table)
    );
    let submit_sh = dir.join("submit.sh");
    crate::files::write_atomic(&submit_sh, chain.as_bytes())?;
    let mut jobs = Vec::new();
    if slurm.submit == Submit::Slurm {
        let o = std::process::Command::new("bash")
            .arg(&submit_sh)
            .output()
            .with_context(|| format!("cannot run {}: is bash installed?", submit_sh.display()))?;
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        if !o.status.success() {
            let err = String::from_utf8_lossy(&o.stderr);
            let hint = if err.contains("sbatch: command not found") || err.contains("sbatch: not found") {
                "sbatch is not on PATH: run this on a Slurm login node, or use --submit print and submit OUT/slurm/submit.sh there"
            } else {
                "see sbatch's message above; fix the options (--partition, --account, --time-limit) and submit again"
            };
            anyhow::bail!("submitting {} failed:\n{text}{err}{hint}", submit_sh.display());
        }
        // Lines "job NAME ID", the table job last.
        jobs = text.lines().filter_map(|l| l.strip_prefix("job ")).map(|l| l.to_string()).collect();
    }
    Ok(Submission { dir, tasks, jobs })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> SlurmOptions {
        SlurmOptions {
            submit: Submit::Print,
            partition: Some("gpu".into()),
            account: Some("phys42".into()),
            cpus_per_task: None,
            time_limit: None,
            time_margin: 3.0,
            extra: vec!["--qos=long".into()],
        }
    }

    #[test]
    fn time_limits_in_slurm_format() {
        assert_eq!(slurm_time(5.0), "0-00:01:00");
        assert_eq!(slurm_time(3661.2), "0-01:01:02");
        assert_eq!(slurm_time(2.0 * 86400.0 + 59.0), "2-00:00:59");
    }

    #[test]
    fn headers_carry_the_resources_asked_for() {
        let h = header("job", Path::new("/o/x-%a.out"), "0-01:00:00", 2, true, &opts());
        for line in [
            "#SBATCH --job-name=job",
            "#SBATCH --output=/o/x-%a.out",
            "#SBATCH --time=0-01:00:00",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --gres=gpu:1",
            "#SBATCH --partition=gpu",
            "#SBATCH --account=phys42",
            "#SBATCH --qos=long",
        ] {
            assert!(h.lines().any(|l| l == line), "{line} in {h}");
        }
        let cpu = header("job", Path::new("/o"), "0-01:00:00", 4, false, &opts());
        assert!(!cpu.contains("--gres"), "{cpu}");
    }

    #[test]
    fn paths_are_quoted_for_the_shell() {
        assert_eq!(quote(Path::new("/a b/it's")), r"'/a b/it'\''s'");
    }
}
