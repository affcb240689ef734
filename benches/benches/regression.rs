//! The regression suite: a few minutes of criterion benches over every stage of the
//! interaction loop, whose medians are kept in `benches/baseline/regression.json` so that
//! a later change can be compared against them (not run by `.ci/run`).
//!
//! ```text
//! cargo bench -p incise-benches --bench regression -- --warm-up-time 1 --measurement-time 2
//! python3 benches/baseline/baseline.py compare      # ratios against the stored baseline
//! python3 benches/baseline/baseline.py save         # replace the stored baseline
//! ```
//!
//! Stages: a semi-implicit dynamics step on 10k- and 105k-tet blocks (1 and 2 threads), a
//! tet-BVH refit (105k tets), a BVH build and a swept scalpel query on the bundled
//! 112k-triangle liver surface, a whole scripted cut of a 3,200-triangle sheet through
//! `incise_core::sim::Simulation` (collision, cut, dynamics, force model per loop), and
//! a STREAM-style triad, so that a machine that is simply slower (or busier) shows as a
//! slower triad too.

use std::path::PathBuf;
use std::time::Duration;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use glam::{Quat, Vec3};
use incise_benches::triad::Triad;
use incise_core::collision::{Aabb, Bvh, ExcludedFeatures, SweptEdge, SweptQueryWorkspace, swept_hits};
use incise_core::cut::CutParameters;
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::{DeformableObject, SpringMaterial, SurfaceBuilder, VolumeBuilder};
use incise_core::pipeline::Pipeline;
use incise_core::scene::{Scene, procedural};
use incise_core::sim::scene_file::{LoadedScene, ToolSpec};
use incise_core::sim::{Pose, Simulation};

fn block(n: usize) -> DeformableObject {
    let m = procedural::tet_block(n, 1.0);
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

fn block_scene(n: usize) -> Scene {
    let mut s = Scene::new(Integrator::SemiImplicitEuler, IntegratorParameters::with_dt(1e-4));
    s.set_gravity(Vec3::new(0.0, 0.0, -9.81));
    s.add_object(block(n));
    s
}

fn liver() -> DeformableObject {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/liver_cgal_surface.obj");
    let MeshData::Surface(m) = read_mesh(&p).expect("the bundled liver surface") else {
        panic!("the liver is a surface")
    };
    SurfaceBuilder::new(m.positions, m.triangles).build().unwrap()
}

/// A 40×40-quad sheet cut by one oblique scalpel stroke, as `incise stress` scripts it.
fn sheet_simulation() -> (Simulation, Vec<Pose>) {
    let m = procedural::sheet(40, 40, 1.0, 1.0);
    // Density 1000: node masses of about 0.6, so ω·dt ≈ 0.03 at k = 100, dt = 1 ms.
    let mut o = SurfaceBuilder::new(m.positions, m.triangles)
        .density(1000.0)
        .material(SpringMaterial::default())
        .build()
        .unwrap();
    o.fix_nodes_where(|x| x.x <= 0.1);
    let mut params = IntegratorParameters::with_dt(1e-3);
    params.viscous_drag = 20.0;
    let mut scene = Scene::new(Integrator::SemiImplicitEuler, params);
    scene.add_object(o);
    let loaded = LoadedScene {
        scene,
        names: vec!["sheet".into()],
        tools: vec![ToolSpec::new("scalpel", 0.2)],
        threads: 1,
        needs: Default::default(),
    };
    let sim = Simulation::new(loaded, CutParameters::default()).unwrap();
    let steps = 400;
    let poses = (0..=steps)
        .map(|i| {
            let s = i as f32 / steps as f32;
            Pose {
                position: Vec3::new(-0.02 + 1.04 * s, 0.4937 + 0.0326 * s, 0.05),
                orientation: Quat::IDENTITY,
            }
        })
        .collect();
    (sim, poses)
}

fn regression(c: &mut Criterion) {
    let mut g = c.benchmark_group("regression");
    for (n, label) in [(12usize, "10k"), (26, "105k")] {
        for threads in [1usize, 2] {
            let mut scene = block_scene(n);
            let mut pipeline = Pipeline::new(threads).unwrap();
            g.bench_function(format!("dynamics_step_{label}_tets_{threads}t"), |b| {
                b.iter(|| pipeline.step(&mut scene).unwrap())
            });
        }
    }
    {
        let o = block(26);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let tets = o.tets().unwrap();
        let mut bvh: Bvh<Aabb> = Bvh::build_tets(o.nodes().positions(), tets);
        g.bench_function("bvh_refit_105k_tets_1t", |b| {
            b.iter(|| bvh.refit(o.nodes().positions(), tets, Some(&pool)))
        });
    }
    {
        let o = liver();
        g.bench_function("bvh_build_liver_112k_triangles", |b| {
            b.iter(|| Bvh::<Aabb>::build_triangles(o.nodes().positions(), o.triangles()))
        });
        let bvh: Bvh<Aabb> = Bvh::build_triangles(o.nodes().positions(), o.triangles());
        let (lo, hi) = o
            .nodes()
            .positions()
            .iter()
            .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        let (mid, top) = (0.5 * (lo + hi), hi.z + 1.0);
        let depth = 0.5 * (hi.z - lo.z);
        let sweep = SweptEdge::new(
            Vec3::new(mid.x, mid.y, top),
            Vec3::new(mid.x, mid.y, top - depth),
            Vec3::new(mid.x + 1.0, mid.y, top),
            Vec3::new(mid.x + 1.0, mid.y, top - depth),
        );
        let excluded = ExcludedFeatures::new();
        let mut hits = Vec::new();
        g.bench_function("swept_query_liver_cold", |b| {
            b.iter(|| {
                let mut ws = SweptQueryWorkspace::new();
                swept_hits(
                    &bvh,
                    o.nodes().positions(),
                    o.triangles(),
                    &excluded,
                    &sweep,
                    &mut ws,
                    &mut hits,
                );
                hits.len()
            })
        });
    }
    g.bench_function("sim_scripted_cut_sheet_3200_triangles", |b| {
        b.iter_batched(
            sheet_simulation,
            |(mut sim, poses)| {
                for p in poses {
                    sim.set_tool_pose(0, p).unwrap();
                    sim.step().unwrap();
                }
                sim.finish();
                assert!(sim.totals().primitives_cut > 40);
                sim.totals().primitives_created
            },
            BatchSize::LargeInput,
        )
    });
    {
        let mut triad = Triad::new(16 << 20);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        g.bench_function("triad_192MiB_1t", |b| b.iter(|| pool.install(|| triad.run(1.5))));
        std::hint::black_box(triad.first());
    }
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! { name = benches; config = config(); targets = regression }
criterion_main!(benches);
