//! The dependency drawing of ARCHITECTURE.md ("Layers"), checked against the code.
//!
//! Crates: `cargo metadata --no-deps` lists each workspace crate's dependencies; every arrow
//! between Incise crates must be one the drawing has (normal and build dependencies; a
//! dev-dependency only serves that crate's own tests and benches).
//!
//! Core's modules: every `crate::<module>` path in core's non-test code (`use` lines and
//! paths written inline; comments and `#[cfg(test)]` code left out) must be an arrow of the
//! drawing, and the arrows must form no circle. The test fails naming the file and line of
//! each arrow the drawing does not have, so a new arrow is either removed or drawn.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The crate arrows of the drawing: crate → the Incise crates it may depend on.
const CRATES: &[(&str, &[&str])] = &[
    ("incise-core", &[]),
    ("incise-ipc", &[]),
    ("incise-haptic-loop", &["incise-ipc"]),
    ("incise-measure", &["incise-core"]),
    ("incise-tools", &["incise-core", "incise-ipc", "incise-measure"]),
    (
        "incise-benches",
        &["incise-core", "incise-ipc", "incise-haptic-loop"],
    ),
    ("incise-system-tests", &["incise-core", "incise-ipc"]),
];

/// The module arrows of core: module → the modules it may use (lowest layer first).
const MODULES: &[(&str, &[&str])] = &[
    ("ids", &[]),
    ("mesh", &["ids"]),
    ("io", &["mesh"]),
    ("collision", &["ids", "mesh"]),
    ("dynamics", &["mesh"]),
    ("cut", &["ids", "mesh", "collision"]),
    ("scene", &["mesh", "dynamics"]),
    ("pipeline", &["mesh", "dynamics", "scene"]),
    ("tool", &["mesh", "collision", "cut", "scene"]),
    (
        "sim",
        &[
            "ids",
            "mesh",
            "io",
            "collision",
            "dynamics",
            "cut",
            "scene",
            "pipeline",
            "tool",
        ],
    ),
];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn crate_dependencies_follow_the_drawing() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["metadata", "--no-deps", "--format-version", "1", "--offline"])
        .current_dir(workspace())
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let allowed: BTreeMap<&str, &[&str]> = CRATES.iter().copied().collect();
    let mut seen = BTreeSet::new();
    let mut wrong = Vec::new();
    for p in meta["packages"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let Some(ok) = allowed.get(name) else {
            wrong.push(format!("{name}: a workspace crate the drawing does not have"));
            continue;
        };
        seen.insert(name);
        for d in p["dependencies"].as_array().unwrap() {
            let dep = d["name"].as_str().unwrap();
            let dev = d["kind"].as_str() == Some("dev");
            if dep.starts_with("incise-") && !dev && !ok.contains(&dep) {
                wrong.push(format!("{name} → {dep}"));
            }
        }
    }
    assert!(wrong.is_empty(), "crate arrows not in the drawing: {wrong:#?}");
    assert_eq!(
        seen.len(),
        CRATES.len(),
        "crates of the drawing missing: {seen:?}"
    );
}

/// One `crate::<module>` use: the using module, the used one, and where.
struct Arrow {
    from: String,
    to: String,
    at: String,
}

/// Whether a file under `core/src` holds only test code.
fn is_test_file(rel: &Path) -> bool {
    let name = rel.file_name().unwrap().to_str().unwrap();
    rel.components().any(|c| c.as_os_str() == "tests")
        || name == "tests.rs"
        || name.ends_with("_tests.rs")
        || name == "test_data.rs"
}

/// The non-test code of a source file: up to the first item under `#[cfg(test)]` at the
/// file's top level (where this code base keeps its unit tests), line comments removed.
fn code_lines(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.starts_with("#[cfg(test)]") || line.starts_with("#[cfg(all(test") {
            // A `mod x;` under it names a test file (skipped by name); a block ends the code.
            let next = text.lines().nth(i + 1).unwrap_or("");
            if next.trim_end().ends_with(';') {
                continue;
            }
            break;
        }
        let code = line.split("//").next().unwrap_or("");
        out.push((i + 1, code.to_string()));
    }
    out
}

fn module_arrows() -> Vec<Arrow> {
    let root = workspace().join("core/src");
    let mut files = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    files.sort();
    let mut arrows = Vec::new();
    for p in files {
        let rel = p.strip_prefix(&root).unwrap().to_path_buf();
        let first = rel.components().next().unwrap().as_os_str().to_str().unwrap();
        let from = first.trim_end_matches(".rs").to_string();
        if from == "lib" || is_test_file(&rel) {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        for (line, code) in code_lines(&text) {
            let mut rest = code.as_str();
            while let Some(i) = rest.find("crate::") {
                rest = &rest[i + "crate::".len()..];
                let to: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                    .collect();
                if !to.is_empty() && to != from {
                    arrows.push(Arrow {
                        from: from.clone(),
                        to,
                        at: format!("core/src/{}:{line}", rel.display()),
                    });
                }
            }
        }
    }
    arrows
}

#[test]
fn core_modules_use_only_what_the_drawing_allows_and_form_no_circle() {
    let allowed: BTreeMap<&str, &[&str]> = MODULES.iter().copied().collect();
    let arrows = module_arrows();
    assert!(arrows.len() > 50, "the scan found only {} arrows", arrows.len());
    let wrong: Vec<String> = arrows
        .iter()
        .filter(|a| {
            !allowed
                .get(a.from.as_str())
                .is_some_and(|ok| ok.contains(&a.to.as_str()))
        })
        .map(|a| format!("{} → {} at {}", a.from, a.to, a.at))
        .collect();
    assert!(wrong.is_empty(), "module arrows not in the drawing: {wrong:#?}");
    // The drawing itself is a line of layers: each module may use only modules listed
    // before it, so no set of its arrows closes a circle.
    for (i, (m, uses)) in MODULES.iter().enumerate() {
        for u in *uses {
            let j = MODULES.iter().position(|(n, _)| n == u);
            assert!(j.is_some_and(|j| j < i), "{m} uses {u}, which is not below it");
        }
    }
    // Named rules of ARCHITECTURE.md, kept explicit so the table cannot quietly drop them.
    for (from, to) in [("collision", "cut"), ("io", "dynamics"), ("mesh", "scene")] {
        assert!(
            !arrows.iter().any(|a| a.from == from && a.to == to),
            "{from} must not use {to}"
        );
    }
}
