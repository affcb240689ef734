//! Helpers shared by the integration tests of `incise-tools`: the real binaries, the
//! repository root, and scratch directories.
//!
//! Scratch directories live under cargo's per-target temporary directory
//! (`target/tmp`, `CARGO_TARGET_TMPDIR`), not the system `/tmp`, and each is tagged
//! with the test process id; creating one removes those left by test processes that
//! are no longer running, so repeated runs do not pile up output.

use std::path::{Path, PathBuf};
use std::process::Command;

mod wait;
pub use wait::*;

/// The `incise` binary of this build.
pub fn incise() -> Command {
    Command::new(env!("CARGO_BIN_EXE_incise"))
}

/// `incise-haptic-loop`, built next to `incise` when the whole workspace's tests are built.
pub fn haptic_loop() -> Command {
    let exe = Path::new(env!("CARGO_BIN_EXE_incise")).with_file_name("incise-haptic-loop");
    assert!(
        exe.is_file(),
        "{} is missing: build the workspace's tests (cargo nextest run --workspace) so it is built",
        exe.display()
    );
    Command::new(exe)
}

/// The repository root (bundled meshes under `data/`).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tools/ has a parent")
        .to_path_buf()
}

/// Parses a JSON file, naming it when it cannot be read.
pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A fresh, empty directory for `tag` in this test process.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR"));
    sweep_stale(root);
    let d = root.join(format!("p{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

/// A file `name` in the directory of `group`, shared by the tests of one file (the
/// directory is created once per process, not emptied).
pub fn scratch_file(group: &str, name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let d = root.join(format!("p{}-{group}", std::process::id()));
    if !d.is_dir() {
        sweep_stale(root);
        std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    }
    d.join(name)
}

/// Removes the scratch directories of test processes that have exited.
fn sweep_stale(root: &Path) {
    // Liveness is read from /proc; elsewhere nothing is swept.
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(root) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix('p'))
            .and_then(|n| n.split_once('-'))
            .and_then(|(pid, _)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}
