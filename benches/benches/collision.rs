//! Collision benches: BVH build, refit (1 and 2 threads), and one swept-edge query far
//! from contact, near contact and during a cut, for AABB and sphere bounds, on tet blocks
//! (105k and ~1M tets) and the real liver meshes in `/work/shared/data` (skipped when
//! absent). A brute-force query (every primitive tested) is the naive baseline; the cut
//! query also runs cold (workspace cleared: no warm start) to measure what the warm start buys.
//!
//! `cargo bench -p incise-benches --bench collision -j2 -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::Vec3;
use incise_core::collision::{
    Aabb, BoundingVolume, Bvh, BvhParameters, ExcludedFeatures, Primitives, Sphere, SweptEdge,
    SweptQueryWorkspace, swept_hits, swept_hits_brute_force,
};
use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::{TetSet, TriangleSet};
use incise_core::scene::procedural;

const DATA: &str = "/work/shared/data";

/// Reads a mesh from the shared data folder (`None`, with a note, when absent).
fn load(name: &str) -> Option<MeshData> {
    let path = Path::new(DATA).join(name);
    if !path.is_file() {
        eprintln!("note: {} absent, skipping", path.display());
        return None;
    }
    read_mesh(&path)
        .map_err(|e| eprintln!("note: {name} unreadable: {e}"))
        .ok()
}

/// Three sweeps of a blade of 10 % of the object's diagonal: far (outside the bounds),
/// near (just off the surface at the bounds' top, not touching), and during a cut
/// (through the middle, one step of about an element's size).
fn sweeps(p: &[Vec3], elements: usize) -> [(&'static str, SweptEdge); 3] {
    let lo = p.iter().fold(Vec3::INFINITY, |a, &x| a.min(x));
    let hi = p.iter().fold(Vec3::NEG_INFINITY, |a, &x| a.max(x));
    let (c, ext) = ((lo + hi) * 0.5, hi - lo);
    let blade = Vec3::Z * ext.length() * 0.1;
    let h = ext.length() / (elements as f32).cbrt(); // about an element's size
    let step = Vec3::new(h, 0.3 * h, 0.0);
    let far = Vec3::new(c.x, c.y, hi.z + ext.z * 0.5);
    let near = Vec3::new(c.x, c.y, hi.z + blade.z + 0.05 * h);
    let cut = c + blade * 0.5;
    let s = |a: Vec3| SweptEdge::new(a, a - blade, a + step, a + step - blade);
    [("far", s(far)), ("near", s(near)), ("cut", s(cut))]
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
}

fn pools() -> [(usize, rayon::ThreadPool); 2] {
    let make = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
    [(1, make(1)), (2, make(2))]
}

fn bench_mesh<P: Primitives>(c: &mut Criterion, name: &str, p: &[Vec3], prims: &P, n: usize, brute: bool) {
    bench_bound::<Aabb, P>(c, name, p, prims, n, brute);
    bench_bound::<Sphere, P>(c, name, p, prims, n, false);
}

fn bench_bound<B: BoundingVolume, P: Primitives>(
    c: &mut Criterion,
    name: &str,
    p: &[Vec3],
    prims: &P,
    n: usize,
    brute: bool,
) {
    let mut g = c.benchmark_group(format!("collision/{name}/{}", B::NAME));
    g.bench_function("build", |b| {
        b.iter(|| black_box(Bvh::<B>::build(p, prims, BvhParameters::default())))
    });
    let mut bvh = Bvh::<B>::build(p, prims, BvhParameters::default());
    for (threads, pool) in pools() {
        g.bench_function(BenchmarkId::new("refit_threads", threads), |b| {
            b.iter(|| bvh.refit(black_box(p), prims, Some(&pool)))
        });
    }
    if B::NAME == "aabb" {
        // Naive lower bound of a refit: every primitive's box into a flat column, no tree.
        let mut flat = vec![Aabb::empty(); prims.slot_count()];
        g.bench_function("leaf_boxes_only_threads/1", |b| {
            b.iter(|| {
                for (i, x) in flat.iter_mut().enumerate() {
                    *x = prims.bounds(i, black_box(p));
                }
            })
        });
    }
    let ex = ExcludedFeatures::new();
    for (kind, sweep) in sweeps(p, n) {
        let (mut ws, mut out) = (SweptQueryWorkspace::new(), Vec::new());
        swept_hits(&bvh, p, prims, &ex, &sweep, &mut ws, &mut out);
        let c = ws.counters;
        eprintln!(
            "{name}/{}/{kind}: {} hits, {} candidates, {} nodes visited, {} unique edges, {} exact edge tests",
            B::NAME,
            out.len(),
            c.candidates,
            c.nodes_visited,
            c.unique_edges,
            c.edge_tests
        );
        g.bench_function(BenchmarkId::new("query", kind), |b| {
            b.iter(|| swept_hits(&bvh, p, prims, &ex, black_box(&sweep), &mut ws, &mut out))
        });
        if kind == "cut" {
            // The same query without the warm start (nothing hit last time).
            g.bench_function(BenchmarkId::new("query_cold", kind), |b| {
                b.iter(|| {
                    ws.clear();
                    swept_hits(&bvh, p, prims, &ex, black_box(&sweep), &mut ws, &mut out)
                })
            });
        }
        if brute && kind == "cut" {
            g.bench_function("query_brute_force", |b| {
                b.iter(|| swept_hits_brute_force(p, prims, &ex, black_box(&sweep), &mut out))
            });
        }
    }
    g.finish();
}

fn collision(c: &mut Criterion) {
    let m = procedural::tet_block(26, 1.0);
    let tets = TetSet::from_elements(m.tets);
    bench_mesh(c, "tet_block_26", &m.positions, &tets, tets.len(), true);
    if let Some(MeshData::Surface(m)) = load("liver_cgal_surface.obj") {
        let tris = TriangleSet::from_elements(m.triangles);
        bench_mesh(c, "liver_surface", &m.positions, &tris, tris.len(), true);
    }
    if let Some(MeshData::Volume(m)) = load("liver_tet_500k.node") {
        let tets = TetSet::from_elements(m.tets);
        bench_mesh(c, "liver_tet_500k", &m.positions, &tets, tets.len(), false);
    }
    let m = procedural::tet_block(55, 1.0);
    let tets = TetSet::from_elements(m.tets);
    bench_mesh(c, "tet_block_55", &m.positions, &tets, tets.len(), true);
}

criterion_group! { name = benches; config = config(); targets = collision }
criterion_main!(benches);
