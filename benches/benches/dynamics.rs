//! Force accumulation and the semi-implicit step on tet blocks of ~10k, ~100k and ~1M
//! tets, on 1 and 2 threads, beside the naive array-of-structs baseline and a
//! STREAM-style triad measured in the same run. Effective bandwidths are printed as
//! `bandwidth:` lines (bytes from `semi_implicit_step_bytes` over the median time).
//!
//! `cargo bench -p incise-benches --bench dynamics -- --warm-up-time 1 --measurement-time 3`

use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group};
use glam::Vec3;
use incise_benches::naive::NaiveSystem;
use incise_benches::semi_implicit_step_bytes;
use incise_benches::triad::Triad;
use incise_core::dynamics::{
    DynamicsWorkspace, ForceAccumulation, ForceModel, ForceRun, ForceScratch, Integrator,
    IntegratorParameters, SignedIncidence, SpringWindow, StepInput, accumulate_forces, signed_incidence,
    step_object,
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

        let mut signed = SignedIncidence::new();
        assert!(signed_incidence(
            base.topology().node_springs(),
            base.springs().endpoints(),
            &mut signed
        ));
        let window = SpringWindow::new(base.springs().endpoints(), nodes).expect("sorted springs");
        println!(
            "block n={n}: spring window ring {} entries ({} KiB per task)",
            window.ring_len(),
            window.ring_len() * 16 / 1024
        );
        for (threads, p) in &pools {
            // (label, method, signed incidence, runtime-dispatched SIMD, windowed pass)
            let variants = [
                (
                    "forces_NodeGather",
                    ForceAccumulation::NodeGather,
                    false,
                    true,
                    false,
                ),
                (
                    "forces_SpringScratch_unsigned",
                    ForceAccumulation::SpringScratch,
                    false,
                    true,
                    false,
                ),
                (
                    "forces_SpringScratch_scalar",
                    ForceAccumulation::SpringScratch,
                    true,
                    false,
                    false,
                ),
                (
                    "forces_SpringScratch",
                    ForceAccumulation::SpringScratch,
                    true,
                    true,
                    false,
                ),
                (
                    "forces_SpringWindow",
                    ForceAccumulation::SpringScratch,
                    true,
                    true,
                    true,
                ),
            ];
            for (name, method, use_signed, simd, windowed) in variants {
                let obj = base.clone();
                let mut model = ForceModel::new(
                    obj.springs(),
                    obj.topology().node_springs(),
                    obj.nodes().masses(),
                    GRAVITY,
                    0.0,
                )
                .with_simd(simd);
                if use_signed {
                    model = model.with_signed_incidence(&signed);
                }
                if windowed {
                    model = model.with_spring_window(&window);
                }
                let (x, v) = (obj.nodes().positions(), obj.nodes().velocities());
                let mut out = vec![Vec3::ZERO; nodes];
                let mut scratch = ForceScratch::new();
                let id = BenchmarkId::new(name, format!("{threads}t"));
                g.bench_function(id, |b| {
                    b.iter_custom(|iters| {
                        timed(p, iters, || {
                            accumulate_forces(
                                &model,
                                ForceRun { method, pool: p },
                                x,
                                v,
                                &mut out,
                                &mut scratch,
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
                // The default step, then, for the spring-scratch method, with the
                // windowed pass on.
                let policies: &[(&str, bool)] = match method {
                    ForceAccumulation::SpringScratch => &[("", false), ("_window_on", true)],
                    _ => &[("", false)],
                };
                for &(suffix, policy) in policies {
                    let mut ws = DynamicsWorkspace::new().with_spring_window(policy);
                    let id = BenchmarkId::new(
                        format!("semi_implicit_step_{method:?}{suffix}"),
                        format!("{threads}t"),
                    );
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

/// `INCISE_DYN_COUNT=n:variant:steps` runs `steps` calls of one variant on
/// `block(n)` on one thread and exits, for instruction counts that are stable under
/// load: `valgrind --tool=callgrind --toggle-collect='*run_counted*' <bench binary>`.
/// Variants: `naive`, `step_NodeGather`, `step_SpringScratch` (window off),
/// `step_SpringWindow` (window on), and `forces_<label>`
/// for the force variants above.
fn count_mode(spec: &str) {
    let parts: Vec<&str> = spec.split(':').collect();
    let [n, variant, steps] = parts[..] else {
        panic!("INCISE_DYN_COUNT wants n:variant:steps, got {spec}");
    };
    let (n, steps): (usize, u64) = (n.parse().unwrap(), steps.parse().unwrap());
    let base = block(n);
    let p = pool(1);
    let mut signed = SignedIncidence::new();
    signed_incidence(
        base.topology().node_springs(),
        base.springs().endpoints(),
        &mut signed,
    );
    let window = SpringWindow::new(base.springs().endpoints(), base.nodes().len()).expect("sorted springs");
    let mut obj = base.clone();
    let mut ws = DynamicsWorkspace::new();
    let mut naive = NaiveSystem::from_object(&base, GRAVITY);
    let mut out = vec![Vec3::ZERO; base.nodes().len()];
    let mut scratch = ForceScratch::new();
    let model = ForceModel::new(
        base.springs(),
        base.topology().node_springs(),
        base.nodes().masses(),
        GRAVITY,
        0.0,
    );
    let mut run = || match variant {
        "naive" => naive.step(DT),
        "step_NodeGather" | "step_SpringScratch" | "step_SpringWindow" => {
            let params = IntegratorParameters {
                dt: DT,
                force_accumulation: if variant == "step_NodeGather" {
                    ForceAccumulation::NodeGather
                } else {
                    ForceAccumulation::SpringScratch
                },
                ..Default::default()
            };
            let input = StepInput {
                integrator: Integrator::SemiImplicitEuler,
                parameters: &params,
                gravity: GRAVITY,
                contacts: &[],
                step: 0,
                object: 0,
            };
            let policy = variant == "step_SpringWindow";
            if variant != "step_NodeGather" {
                ws = std::mem::take(&mut ws).with_spring_window(policy);
            }
            step_object(&mut obj, &input, &mut ws, &p).unwrap();
        }
        _ => {
            let (method, model) = match variant {
                "forces_NodeGather" => (ForceAccumulation::NodeGather, model),
                "forces_SpringScratch_unsigned" => (ForceAccumulation::SpringScratch, model),
                "forces_SpringScratch_scalar" => (
                    ForceAccumulation::SpringScratch,
                    model.with_signed_incidence(&signed).with_simd(false),
                ),
                "forces_SpringScratch" => (
                    ForceAccumulation::SpringScratch,
                    model.with_signed_incidence(&signed),
                ),
                "forces_SpringWindow" => (
                    ForceAccumulation::SpringScratch,
                    model.with_signed_incidence(&signed).with_spring_window(&window),
                ),
                other => panic!("unknown variant {other}"),
            };
            let (x, v) = (base.nodes().positions(), base.nodes().velocities());
            accumulate_forces(
                &model,
                ForceRun { method, pool: &p },
                x,
                v,
                &mut out,
                &mut scratch,
                |_, _, _, _| true,
            );
        }
    };
    run();
    run_counted(steps, &mut run);
    std::hint::black_box(&out);
}

#[inline(never)]
fn run_counted(steps: u64, run: &mut dyn FnMut()) {
    for _ in 0..steps {
        run();
    }
}

criterion_group!(benches, dynamics);

fn main() {
    if let Ok(spec) = std::env::var("INCISE_DYN_COUNT") {
        count_mode(&spec);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
