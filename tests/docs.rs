//! The README is a front door that stays true: short, its code map naming
//! every module of the tree, and every document it links present.

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn readme() -> String {
    std::fs::read_to_string(root().join("README.md")).unwrap()
}

#[test]
fn readme_is_short() {
    let n = readme().lines().count();
    assert!(n <= 300, "README.md has {n} lines; detail belongs in docs/");
}

#[test]
fn code_map_names_every_module() {
    let text = readme();
    let map = &text[text.find("## How the code is organised").expect("no code map")..];
    let mut missing = Vec::new();
    for e in std::fs::read_dir(root().join("src")).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let entry = if p.is_dir() { format!("`{name}/") } else { format!("`{name}`") };
        if name != "lib.rs" && !map.contains(&entry) && !map.contains(&format!("{entry}`")) {
            missing.push(name);
        }
    }
    assert!(missing.is_empty(), "the README's code map does not name {missing:?}");
}

#[test]
fn linked_documents_exist() {
    let text = readme();
    for part in text.split("](").skip(1) {
        let target = &part[..part.find(')').unwrap()];
        if target.starts_with("http") {
            continue;
        }
        assert!(root().join(target).exists(), "README links {target}, which does not exist");
    }
}
