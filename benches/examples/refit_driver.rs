//! A refit driver for instruction counts (load-independent), the method of
//! docs/bench/history/collision.md: `N` refits of the AABB hierarchy of `tet_block(S)` on the
//! calling thread, one node nudged before each (so no refit is skipped). The steady-state
//! cost of one refit is `(Ir(N = 20) − Ir(N = 10)) / 10`:
//!
//! ```text
//! cargo build --release -p incise-benches --example refit_driver
//! for n in 10 20; do N=$n S=26 valgrind --tool=callgrind --callgrind-out-file=/dev/null \
//!   target/release/examples/refit_driver 2>&1 | grep Collected; done
//! ```

use incise_core::collision::Bvh;
use incise_core::mesh::TetSet;
use incise_core::scene::procedural;

fn var(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let (refits, side) = (var("N", 10), var("S", 26).max(1));
    let m = procedural::tet_block(side, 1.0);
    let tets = TetSet::from_elements(m.tets.clone());
    let mut bvh: Bvh = Bvh::build_tets(&m.positions, &tets);
    let mut p = m.positions.clone();
    let start = std::time::Instant::now();
    for i in 0..refits {
        let k = i % p.len();
        p[k].x += 1e-4;
        bvh.refit(&p, &tets, None);
    }
    let per = start.elapsed() / refits.max(1) as u32;
    eprintln!(
        "{refits} refits of tet_block({side}) ({} tets): {per:?} each",
        m.tets.len()
    );
}
