//! Force accumulation and the semi-implicit step on tet blocks of ~10k, ~100k and ~1M
//! tets, on 1 and 2 threads, beside the naive array-of-structs baseline and a
//! STREAM-style triad measured in the same run. Effective bandwidths are printed as
//! `bandwidth:` lines (bytes from `semi_implicit_step_bytes` over the median time).
//!
//! `cargo bench -p incise-benches --bench dynamics -- --warm-up-time 1 --measurement-time 3`

use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use incise_benches::naive::NaiveSystem;
use incise_benches::semi_implicit_step_bytes;
use incise_benches::triad::Triad;
use incise_core::dynamics::{
    DynamicsWorkspace, ForceAccumulation, ForceModel, Integrator, IntegratorParameters, StepInput,
    accumulate_forces, step_object,
};
use incise_core::mesh::{DeformableObject, VolumeBuilder};
use incise_core::scene::procedural::tet_block;

const GRAVITY: Vec3 = Vec3::new(0.0, 0.0, -9.81);
const DT: f32 = 1e-4;

fn block(n: usize) -> DeformableObject {
    let m = tet_block(n, 1.0);
    let mut o = VolumeBuilder::new(m.positions, m.tets)
        .density(1000.0)
        .build()
        .unwrap();
    o.fix_nodes_where(|p| p.z < 1e-6);
    for (i, p) in o.nodes_mut().positions_mut().iter_mut().enumerate() {
        p.z *= 1.01 + 1e-3 * (i % 5) as f32;
    }
    o
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// Median-ish time of `f` over `iters`, run on `pool` (one hand-over per batch).
fn timed(pool: &rayon::ThreadPool, iters: u64, mut f: impl FnMut() + Send) -> Duration {
    pool.install(|| {
        let t = Instant::now();
        for _ in 0..iters {
            f();
        }
        t.elapsed()
    })
}

fn dynamics(c: &mut Criterion) {
    let pools = [(1usize, pool(1)), (2, pool(2))];
    for n in [12usize, 26, 55] {
        let base = block(n);
        let tets = base.tets().map_or(0, |t| t.len());
        let (nodes, springs) = (base.nodes().len(), base.springs().len());
        let label = format!("{}k_tets", (tets + 500) / 1000);
        println!("block n={n}: {tets} tets, {nodes} nodes, {springs} springs");
        let bytes = semi_implicit_step_bytes(nodes, springs);
        let mut g = c.benchmark_group(format!("dynamics/{label}"));
        g.sample_size(10);
        g.throughput(Throughput::Bytes(bytes as u64));

        for (threads, p) in &pools {
            for method in [ForceAccumulation::NodeGather, ForceAccumulation::SpringScratch] {
                let obj = base.clone();
                let model = ForceModel::new(
                    obj.springs(),
                    obj.topology().node_springs(),
                    obj.nodes().masses(),
                    GRAVITY,
                    0.0,
                );
                let (x, v) = (obj.nodes().positions(), obj.nodes().velocities());
                let mut out = vec![Vec3::ZERO; nodes];
                let mut scratch = Vec::new();
                let id = BenchmarkId::new(format!("forces_{method:?}"), format!("{threads}t"));
                g.bench_function(id, |b| {
                    b.iter_custom(|iters| {
                        timed(p, iters, || {
                            accumulate_forces(
                                &model,
                                method,
                                x,
                                v,
                                &mut out,
                                &mut scratch,
                                p,
                                |_, _, _, _| true,
                            );
                        })
                    })
                });
            }
            for method in [ForceAccumulation::NodeGather, ForceAccumulation::SpringScratch] {
                let mut obj = base.clone();
                let params = IntegratorParameters {
                    dt: DT,
                    force_accumulation: method,
                    ..Default::default()
                };
                let mut ws = DynamicsWorkspace::new();
                let id = BenchmarkId::new(format!("semi_implicit_step_{method:?}"), format!("{threads}t"));
                g.bench_function(id, |b| {
                    b.iter_custom(|iters| {
                        timed(p, iters, || {
                            let input = StepInput {
                                integrator: Integrator::SemiImplicitEuler,
                                parameters: &params,
                                gravity: GRAVITY,
                                contacts: &[],
                                step: 0,
                                object: 0,
                            };
                            step_object(&mut obj, &input, &mut ws, p).unwrap();
                        })
                    })
                });
            }
        }
        let mut naive = NaiveSystem::from_object(&base, GRAVITY);
        g.bench_function(BenchmarkId::new("naive_aos_step", "1t"), |b| {
            b.iter(|| naive.step(DT))
        });
        g.finish();
    }

    // STREAM-style triad: 3 × 16 Mi f32 = 192 MiB, far beyond the caches.
    let mut triad = Triad::new(16 << 20);
    let mut g = c.benchmark_group("triad");
    g.sample_size(10);
    g.throughput(Throughput::Bytes(triad.bytes() as u64));
    for (threads, p) in &pools {
        g.bench_function(BenchmarkId::new("triad_192MiB", format!("{threads}t")), |b| {
            b.iter_custom(|iters| timed(p, iters, || triad.run(1.5)))
        });
    }
    g.finish();
    std::hint::black_box(triad.first());
}

criterion_group!(benches, dynamics);
criterion_main!(benches);
