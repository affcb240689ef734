//! Where core's tests find mesh files: the repository's bundled `data/`, then the folder named
//! by `INCISE_LARGE_MESHES` (the large shared meshes, opt-in). A test whose file is in neither
//! skips with a note; no machine path is written into the code.

use std::path::{Path, PathBuf};

/// The environment variable naming the folder of the large shared meshes.
pub(crate) const LARGE_MESHES: &str = "INCISE_LARGE_MESHES";

/// `name` in the bundled `data/` or in `$INCISE_LARGE_MESHES`, or `None` (with a note on
/// stderr) when neither has it.
pub(crate) fn find(name: &str) -> Option<PathBuf> {
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(name);
    if bundled.is_file() {
        return Some(bundled);
    }
    let shared = std::env::var_os(LARGE_MESHES).map(|d| PathBuf::from(d).join(name));
    match shared {
        Some(p) if p.is_file() => Some(p),
        _ => {
            eprintln!("note: {name} is neither in data/ nor in ${LARGE_MESHES}; skipping");
            None
        }
    }
}
