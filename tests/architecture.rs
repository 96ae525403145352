//! The module graph has no circles: a top-level module of `src/` that uses
//! another (a `crate::name` path in code, comments and unit tests left out)
//! is never used back, directly or through others; and the GPU engine takes
//! from the CPU engine only what both engines share on purpose.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// What `gpu/` may name in `crate::cpu`: nothing (the initial state both
/// engines start from lives in `initial.rs`).
const GPU_USES_OF_CPU: &[&str] = &[];

/// Code of a source file without its comments and its `#[cfg(test)]` tail.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.split("#[cfg(test)]").next().unwrap();
    text.lines().map(|l| l.split("//").next().unwrap()).collect::<Vec<_>>().join("\n")
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The identifiers that follow `crate::` in `text`, with what follows them.
fn crate_paths(text: &str) -> Vec<(String, String)> {
    text.match_indices("crate::")
        .map(|(i, _)| {
            let rest = &text[i + 7..];
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            let after = rest[name.len()..].chars().take(80).collect();
            (name, after)
        })
        .collect()
}

fn graph() -> (BTreeMap<String, BTreeSet<String>>, Vec<String>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut deps: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut gpu_cpu = Vec::new();
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let top = rel.iter().next().unwrap().to_string_lossy().trim_end_matches(".rs").to_string();
        if top == "lib" || top == "main" {
            continue;
        }
        let c = code(&f);
        let entry = deps.entry(top.clone()).or_default();
        for (name, after) in crate_paths(&c) {
            // Macros exported at the crate root are not modules.
            if name != top && name != "named_enum" {
                entry.insert(name.clone());
            }
            if top == "gpu" && name == "cpu" {
                gpu_cpu.push(after);
            }
        }
    }
    (deps, gpu_cpu)
}

/// A path from `from` back to `to`, if there is one.
fn path(
    deps: &BTreeMap<String, BTreeSet<String>>,
    from: &str,
    to: &str,
    seen: &mut BTreeSet<String>,
) -> Option<Vec<String>> {
    for d in deps.get(from).into_iter().flatten() {
        if d == to {
            return Some(vec![d.clone()]);
        }
        if seen.insert(d.clone())
            && let Some(mut p) = path(deps, d, to, seen)
        {
            p.insert(0, d.clone());
            return Some(p);
        }
    }
    None
}

#[test]
fn top_level_modules_have_no_circles() {
    let (deps, _) = graph();
    assert!(deps.len() > 10, "found only {:?}", deps.keys());
    let mut circles = Vec::new();
    for (m, ds) in &deps {
        for d in ds {
            if let Some(back) = path(&deps, d, m, &mut BTreeSet::new()) {
                circles.push(format!("{m} -> {d} -> {}", back.join(" -> ")));
            }
        }
    }
    assert!(circles.is_empty(), "module circles:\n{}", circles.join("\n"));
}

#[test]
fn the_gpu_engine_takes_nothing_from_the_cpu_engine() {
    let (_, uses) = graph();
    for after in uses {
        let item = after.trim_start_matches("::");
        assert!(
            GPU_USES_OF_CPU.iter().any(|ok| item.starts_with(ok)),
            "gpu/ uses crate::cpu{after}: share it through a module both engines use instead"
        );
    }
}
