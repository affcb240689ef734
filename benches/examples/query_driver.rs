//! A swept-query driver for instruction counts (load-independent), the method of
//! docs/bench/history/collision.md: the bench's cut query (`benches/benches/collision.rs`: the
//! same mesh, AABB hierarchy and sweep) run once, then `N` more warm queries in
//! `query_loop` (each starting from the last one's hits; `COLD=1` clears the workspace
//! before each). It prints a hash of the `Debug` text of the hit list, which a change
//! that keeps the results must keep. `MESH` is `tet_block(S)` by default, or a volume mesh
//! file (e.g. `/work/shared/data/liver_tet_500k.node`):
//!
//! ```text
//! cargo build --release -p incise-benches --example query_driver
//! S=26 N=500 valgrind --tool=callgrind --toggle-collect='*query_loop*' \
//!   --callgrind-out-file=/dev/null target/release/examples/query_driver 2>&1 | grep Collected
//! ```
//!
//! Instructions per query: the collected count over `N`.
//!
//! `BLADE` and `STEP` (factors, 1 by default) scale the sweep's blade length and step, e.g.
//! to sweep the liver over the blocks' area in element units (`BLADE=0.383 STEP=0.612`,
//! BENCHMARKS.md, "Collision").
//!
//! `ONLY_HITS=1` then removes every primitive the first query did not hit and rebuilds the
//! hierarchy over the rest (the sweep stays the full mesh's): the queries that follow test
//! only primitives that are hit, which gives the narrow phase's share of a query — its floor
//! with a perfect traversal. (The hash then differs: the hits come in the new leaf order.)

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::hint::black_box;

use glam::Vec3;
use incise_core::collision::{
    Bvh, BvhParameters, ExcludedFeatures, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits,
};
use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::TetSet;
use incise_core::scene::procedural;

fn var(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn fvar(name: &str, default: f32) -> f32 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// The bench's cut sweep (`sweeps` in `benches/benches/collision.rs`), its blade length and
/// its step scaled by `blade_scale` and `step_scale` (1 and 1: the bench's).
fn cut_sweep(p: &[Vec3], elements: usize, blade_scale: f32, step_scale: f32) -> SweptEdge {
    let lo = p.iter().fold(Vec3::INFINITY, |a, &x| a.min(x));
    let hi = p.iter().fold(Vec3::NEG_INFINITY, |a, &x| a.max(x));
    let (c, ext) = ((lo + hi) * 0.5, hi - lo);
    let blade = Vec3::Z * ext.length() * 0.1 * blade_scale;
    let h = ext.length() / (elements as f32).cbrt() * step_scale;
    let step = Vec3::new(h, 0.3 * h, 0.0);
    let a = c + blade * 0.5;
    SweptEdge::new(a, a - blade, a + step, a + step - blade)
}

/// What every query reads: the hierarchy, the mesh, the excluded features and the sweep.
struct Query<'a> {
    bvh: &'a Bvh,
    positions: &'a [Vec3],
    tets: &'a TetSet,
    ex: &'a ExcludedFeatures,
    sweep: &'a SweptEdge,
}

/// `n` queries of `q` (warm, or cold when `cold`).
#[inline(never)]
fn query_loop(n: usize, cold: bool, q: &Query<'_>, ws: &mut SweptQueryWorkspace, out: &mut Vec<SweptHit>) {
    for _ in 0..n {
        if cold {
            ws.clear();
        }
        swept_hits(q.bvh, q.positions, q.tets, q.ex, black_box(q.sweep), ws, out);
    }
}

fn main() {
    let (queries, side, cold) = (var("N", 500), var("S", 26).max(1), var("COLD", 0) != 0);
    let (name, positions, elements) = match std::env::var("MESH") {
        Ok(path) => match read_mesh(std::path::Path::new(&path)) {
            Ok(MeshData::Volume(m)) => (path, m.positions, m.tets),
            Ok(_) => return eprintln!("{path}: not a volume mesh"),
            Err(e) => return eprintln!("{path}: {e}"),
        },
        Err(_) => {
            let m = procedural::tet_block(side, 1.0);
            (format!("tet_block({side})"), m.positions, m.tets)
        }
    };
    let mut tets = TetSet::from_elements(elements);
    let mut bvh: Bvh = Bvh::build(&positions, &tets, BvhParameters::default());
    let sweep = cut_sweep(&positions, tets.len(), fvar("BLADE", 1.0), fvar("STEP", 1.0));
    let ex = ExcludedFeatures::new();
    let (mut ws, mut out) = (SweptQueryWorkspace::new(), Vec::new());
    swept_hits(&bvh, &positions, &tets, &ex, &sweep, &mut ws, &mut out);
    if var("ONLY_HITS", 0) != 0 {
        let hit: std::collections::HashSet<u32> = ws.last_hit().iter().copied().collect();
        for s in 0..tets.slot_count() {
            if !hit.contains(&(s as u32)) {
                tets.remove(s);
            }
        }
        bvh = Bvh::build(&positions, &tets, BvhParameters::default());
        ws = SweptQueryWorkspace::new();
        swept_hits(&bvh, &positions, &tets, &ex, &sweep, &mut ws, &mut out);
        eprintln!("only the {} hit primitives kept", hit.len());
    }
    let first = format!("{out:?}");
    let start = std::time::Instant::now();
    let q = Query {
        bvh: &bvh,
        positions: &positions,
        tets: &tets,
        ex: &ex,
        sweep: &sweep,
    };
    query_loop(queries, cold, &q, &mut ws, &mut out);
    let per = start.elapsed() / queries.max(1) as u32;
    let text = format!("{out:?}");
    assert_eq!(text, first, "the warm queries changed the hits");
    let mut h = DefaultHasher::new();
    text.hash(&mut h);
    let c = ws.counters;
    eprintln!(
        "{name}: {} tets, {queries} {} queries, {per:?} each; {} hits, {} candidates, {} nodes, \
         {} unique edges, {} edge tests; hits hash {:016x}",
        tets.len(),
        if cold { "cold" } else { "warm" },
        out.len(),
        c.candidates,
        c.nodes_visited,
        c.unique_edges,
        c.edge_tests,
        h.finish()
    );
}
