//! The scaling mode of `incise stress`: how the cost of each stage grows with the mesh.
//!
//! For each block size N of `--sizes` (`tet_block(N, 1.0)`: 6 N³ tets), built with
//! density 1000 and the default spring material, masses scaled by the cut mode's rule,
//! its bottom face fixed and every node stretched 1–1.5 % along z (so springs carry
//! force), and for each thread count of `--thread-counts`, on a fresh [`Pipeline`] with
//! that many threads:
//!
//! - **dynamics**: one [`Pipeline::step`] (force accumulation and the integrator);
//! - **BVH refit**: [`Bvh::refit`] of a tet BVH on the pipeline's pool (the refit a
//!   volume cut needs every step);
//! - **swept query**: [`swept_hits`] of a scalpel standing through the mesh (blade from
//!   10 % of the height above its bounding box to 10 % below, at the middle in y), from a
//!   quarter of the box along x, advancing one mean edge length per step along x (less
//!   when that would leave the box before the last step), with the warm-start workspace a
//!   simulation keeps.
//!
//! `--mesh FILE` (a tet mesh) measures that mesh instead of the blocks, its bottom tenth
//! (by z) fixed.
//!
//! Each is timed over `--steps` steps after two warm-up steps; the table gives medians.
//! Memory per tet: the bytes of the object's columns and topology
//! ([`DeformableObject::heap_bytes`]) and of the BVH, and the growth of VmRSS while the
//! block was built. Bandwidth: the bytes a semi-implicit step must move at least (the
//! same lower bound as `incise_benches::semi_implicit_step_bytes`: 84 B per node, 28 B
//! per spring) over the median dynamics time, beside a STREAM-style triad
//! `a = b + s·c` over three `--triad-len` f32 arrays run on the same pool in the same run
//! (best of 5).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use glam::Vec3;
use incise_core::collision::{Aabb, Bvh, ExcludedFeatures, SweptEdge, SweptQueryWorkspace, swept_hits};
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::{DeformableObject, SpringMaterial, VolumeBuilder};
use incise_core::pipeline::{Pipeline, Stage};
use incise_core::scene::{Scene, procedural};
use rayon::prelude::*;
use serde::Serialize;

use super::{Args, cpu_seconds, plot, rss};
use crate::Failure;
use crate::cmd::common::write_json;

/// One block size at one thread count.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingRow {
    /// `block N` or the mesh file.
    pub mesh: String,
    /// Cubes per side (0 for a mesh file).
    pub n: usize,
    /// Tets.
    pub tets: usize,
    /// Nodes.
    pub nodes: usize,
    /// Springs.
    pub springs: usize,
    /// Threads of the pool.
    pub threads: usize,
    /// Median dynamics step (ms).
    pub dynamics_ms: f64,
    /// Median BVH refit (ms).
    pub refit_ms: f64,
    /// Median swept query (ms).
    pub query_ms: f64,
    /// Tets the query hit, median.
    pub query_hits: usize,
    /// dynamics + refit + query (ms).
    pub step_ms: f64,
    /// Steps per second that sum allows.
    pub rate_hz: f64,
    /// Object columns and topology, bytes per tet.
    pub object_bytes_per_tet: f64,
    /// BVH, bytes per tet.
    pub bvh_bytes_per_tet: f64,
    /// VmRSS growth while the block was built (object + BVH), bytes per tet.
    pub rss_bytes_per_tet: f64,
    /// VmHWM after this size (bytes).
    pub vm_hwm_bytes: u64,
    /// Bytes a semi-implicit step must move at least.
    pub step_bytes: usize,
    /// `step_bytes` over the median dynamics time (GiB/s).
    pub dynamics_gib_s: f64,
    /// The triad on the same pool in the same run (GiB/s).
    pub triad_gib_s: f64,
    /// `dynamics_gib_s / triad_gib_s`.
    pub fraction_of_triad: f64,
    /// CPU seconds over wall seconds of the timed steps (all threads; 10 ms resolution):
    /// how many cores the row got on a shared machine.
    pub cores_used: f64,
}

/// The JSON report of the scaling mode.
#[derive(Clone, Debug, Serialize)]
pub struct ScalingReport {
    /// Integrator.
    pub integrator: String,
    /// Time step (s).
    pub dt: f32,
    /// Timed steps per row.
    pub steps: usize,
    /// Thread counts.
    pub thread_counts: Vec<usize>,
    /// Triad array length (f32 entries).
    pub triad_len: usize,
    /// Rows, by size then threads.
    pub rows: Vec<ScalingRow>,
}

/// Bytes a semi-implicit step must move at least (as `incise_benches`).
pub fn step_bytes(nodes: usize, springs: usize) -> usize {
    nodes * (72 + 12) + springs * 28
}

fn median(v: &mut [Duration]) -> f64 {
    v.sort_unstable();
    v.get(v.len() / 2).map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

fn block(n: usize, dt: f32) -> DeformableObject {
    let m = procedural::tet_block(n, 1.0);
    let material = SpringMaterial::default();
    let mut o = VolumeBuilder::new(m.positions, m.tets)
        .density(1000.0)
        .material(material)
        .build()
        .expect("a generated block is well formed");
    super::cutrun::scale_masses(&mut o, material, dt);
    o.fix_nodes_where(|p| p.z < 1e-6);
    stretch(&mut o);
    o
}

/// A volume mesh from a file, set up as a block is (its bottom tenth by z fixed).
fn file_object(path: &Path, dt: f32) -> Result<DeformableObject, Failure> {
    let data = read_mesh(path).map_err(Failure::input)?;
    let MeshData::Volume(m) = data else {
        return Err(Failure::input(anyhow!(
            "{}: --scaling --mesh needs a tetrahedral mesh",
            path.display()
        )));
    };
    let material = SpringMaterial::default();
    let mut o = VolumeBuilder::new(m.positions, m.tets)
        .density(1000.0)
        .material(material)
        .build()
        .with_context(|| format!("{}: not a valid volume", path.display()))
        .map_err(Failure::input)?;
    super::cutrun::scale_masses(&mut o, material, dt);
    let r = o.nodes().rest_positions();
    let (lo, hi) = r
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.z), b.max(p.z)));
    let floor = lo + 0.1 * (hi - lo);
    o.fix_nodes_where(|p| p.z <= floor);
    stretch(&mut o);
    Ok(o)
}

/// Stretches every node 1–1.5 % along z about the lowest rest z, so springs carry force.
fn stretch(o: &mut DeformableObject) {
    let z0 = o
        .nodes()
        .rest_positions()
        .iter()
        .fold(f32::MAX, |a, p| a.min(p.z));
    for (i, p) in o.nodes_mut().positions_mut().iter_mut().enumerate() {
        p.z = z0 + (p.z - z0) * (1.01 + 1e-3 * (i % 5) as f32);
    }
}

/// Best-of-5 triad bandwidth (GiB/s) over three `len`-entry f32 arrays on `pool`.
fn triad(pool: &rayon::ThreadPool, len: usize) -> f64 {
    let mut a = vec![0.0f32; len];
    let b: Vec<f32> = (0..len).map(|i| i as f32).collect();
    let c: Vec<f32> = (0..len).map(|i| (i % 7) as f32).collect();
    let mut best = f64::MAX;
    for k in 0..6 {
        let s = 1.5 + k as f32;
        let t = Instant::now();
        pool.install(|| {
            a.par_chunks_mut(1 << 16).enumerate().for_each(|(j, chunk)| {
                let (o, l) = (j << 16, chunk.len());
                for ((x, &y), &z) in chunk.iter_mut().zip(&b[o..o + l]).zip(&c[o..o + l]) {
                    *x = y + s * z;
                }
            })
        });
        if k > 0 {
            best = best.min(t.elapsed().as_secs_f64());
        }
    }
    std::hint::black_box(a[len / 2]);
    (3 * 4 * len) as f64 / best / (1u64 << 30) as f64
}

/// Runs the scaling mode.
pub fn run(args: &Args) -> Result<(), Failure> {
    let integrator: Integrator = args
        .integrator
        .parse()
        .map_err(|e| Failure::input(anyhow!("{e}")))?;
    if args.sizes.is_empty() || args.sizes.iter().any(|&n| !(1..=120).contains(&n)) {
        return Err(Failure::input(anyhow!("--sizes: each N must be in 1..=120")));
    }
    if args.thread_counts.is_empty() || args.thread_counts.iter().any(|&t| !(1..=256).contains(&t)) {
        return Err(Failure::input(anyhow!(
            "--thread-counts: each must be in 1..=256"
        )));
    }
    if !(1..=100_000).contains(&args.steps) {
        return Err(Failure::input(anyhow!(
            "--steps {} must be in 1..=100000",
            args.steps
        )));
    }
    if !(1 << 16..=1 << 30).contains(&args.triad_len) {
        return Err(Failure::input(anyhow!(
            "--triad-len {} must be in 2^16..=2^30",
            args.triad_len
        )));
    }
    if !(args.dt.is_finite() && args.dt > 0.0) {
        return Err(Failure::input(anyhow!("--dt {} must be finite and > 0", args.dt)));
    }
    let mut rows = Vec::new();
    println!(
        "incise stress --scaling: {}, dt {} s, median of {} steps",
        integrator.name(),
        args.dt,
        args.steps
    );
    println!(
        "{:>9} {:>8} {:>9} {:>3} | {:>9} {:>8} {:>8} {:>9} {:>8} | {:>6} {:>5} {:>6} | {:>7} {:>7} {:>5} | {:>5}",
        "tets",
        "nodes",
        "springs",
        "thr",
        "dyn ms",
        "refit ms",
        "query ms",
        "step ms",
        "rate Hz",
        "obj B",
        "bvh B",
        "rss B",
        "dyn GiB",
        "triad",
        "%",
        "cores"
    );
    let sources: Vec<(usize, Option<&Path>)> = match &args.mesh {
        Some(p) => vec![(0, Some(p.as_path()))],
        None => args.sizes.iter().map(|&n| (n, None)).collect(),
    };
    for (n, file) in sources {
        let r0 = rss().map_or(0, |r| r.0);
        let obj = match file {
            Some(p) => file_object(p, args.dt)?,
            None => block(n, args.dt),
        };
        let label = file.map_or_else(|| format!("block {n}"), |p| p.display().to_string());
        let mut bvh: Bvh<Aabb> = Bvh::build_tets(obj.nodes().positions(), obj.tets().expect("a volume"));
        let r1 = rss().map_or(0, |r| r.0);
        let (lo, hi) = obj
            .nodes()
            .rest_positions()
            .iter()
            .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        // One mean edge per step, but never so far that the blade leaves the box before
        // the last step (it starts a quarter of the way along x).
        let advance = super::cutrun::mean_edge(&obj).min(0.5 * (hi.x - lo.x) / (args.steps + 2) as f32);
        let tets = obj.tets().map_or(0, |t| t.len());
        let (nodes, springs) = (obj.nodes().len(), obj.springs().len());
        let object_bytes = obj.heap_bytes();
        let bvh_bytes = bvh.heap_bytes();
        let mut params = IntegratorParameters::with_dt(args.dt);
        params.viscous_drag = 20.0;
        let mut scene = Scene::new(integrator, params);
        scene.set_gravity(Vec3::new(0.0, 0.0, -9.81));
        scene.add_object(obj);
        for &threads in &args.thread_counts {
            let mut pipeline = Pipeline::new(threads)
                .context("cannot start the thread pool")
                .map_err(Failure::input)?;
            let (mut dyn_t, mut refit_t, mut query_t, mut hits_n) = (vec![], vec![], vec![], vec![]);
            let mut ws = SweptQueryWorkspace::new();
            let mut hits = Vec::new();
            let excluded = ExcludedFeatures::new();
            let (mut wall, mut cpu) = (Duration::ZERO, 0.0);
            for s in 0..args.steps + 2 {
                if s == 2 {
                    wall = Duration::ZERO;
                    cpu = -cpu_seconds().unwrap_or(f64::NAN);
                }
                let ts = Instant::now();
                let rep = pipeline
                    .step(&mut scene)
                    .context("the dynamics rejected a step")
                    .map_err(Failure::property)?;
                let obj = &scene.objects()[0];
                let tets_set = obj.tets().expect("a volume");
                let t = Instant::now();
                bvh.refit(obj.nodes().positions(), tets_set, Some(pipeline.pool()));
                let refit = t.elapsed();
                let x0 = (lo.x + 0.25 * (hi.x - lo.x) + s as f32 * advance).min(hi.x);
                let x1 = x0 + advance;
                let (y, dz) = (0.5 * (lo.y + hi.y), 0.1 * (hi.z - lo.z));
                let (top, bottom) = (hi.z + dz, lo.z - dz);
                let sweep = SweptEdge::new(
                    Vec3::new(x0, y, top),
                    Vec3::new(x0, y, bottom),
                    Vec3::new(x1, y, top),
                    Vec3::new(x1, y, bottom),
                );
                let t = Instant::now();
                swept_hits(
                    &bvh,
                    obj.nodes().positions(),
                    tets_set,
                    &excluded,
                    &sweep,
                    &mut ws,
                    &mut hits,
                );
                let query = t.elapsed();
                wall += ts.elapsed();
                if s >= 2 {
                    dyn_t.push(rep.stage_durations[Stage::Dynamics as usize]);
                    refit_t.push(refit);
                    query_t.push(query);
                    hits_n.push(hits.len());
                }
            }
            cpu += cpu_seconds().unwrap_or(f64::NAN);
            hits_n.sort_unstable();
            let dynamics_ms = median(&mut dyn_t);
            let refit_ms = median(&mut refit_t);
            let query_ms = median(&mut query_t);
            let step_ms = dynamics_ms + refit_ms + query_ms;
            let sb = step_bytes(nodes, springs);
            let dyn_gib = sb as f64 / (dynamics_ms * 1e-3) / (1u64 << 30) as f64;
            let triad_gib = triad(pipeline.pool(), args.triad_len);
            let row = ScalingRow {
                mesh: label.clone(),
                n,
                tets,
                nodes,
                springs,
                threads,
                dynamics_ms,
                refit_ms,
                query_ms,
                query_hits: hits_n[hits_n.len() / 2],
                step_ms,
                rate_hz: 1e3 / step_ms,
                object_bytes_per_tet: object_bytes as f64 / tets as f64,
                bvh_bytes_per_tet: bvh_bytes as f64 / tets as f64,
                rss_bytes_per_tet: r1.saturating_sub(r0) as f64 / tets as f64,
                vm_hwm_bytes: rss().map_or(0, |r| r.1),
                step_bytes: sb,
                dynamics_gib_s: dyn_gib,
                triad_gib_s: triad_gib,
                fraction_of_triad: dyn_gib / triad_gib,
                cores_used: cpu / wall.as_secs_f64(),
            };
            println!(
                "{:>9} {:>8} {:>9} {:>3} | {:>9.3} {:>8.3} {:>8.4} {:>9.3} {:>8.1} | {:>6.0} {:>5.0} {:>6.0} | {:>7.2} {:>7.2} {:>4.0}% | {:>5.2}",
                row.tets,
                row.nodes,
                row.springs,
                row.threads,
                row.dynamics_ms,
                row.refit_ms,
                row.query_ms,
                row.step_ms,
                row.rate_hz,
                row.object_bytes_per_tet,
                row.bvh_bytes_per_tet,
                row.rss_bytes_per_tet,
                row.dynamics_gib_s,
                row.triad_gib_s,
                100.0 * row.fraction_of_triad,
                row.cores_used
            );
            rows.push(row);
        }
    }
    let report = ScalingReport {
        integrator: integrator.name().to_owned(),
        dt: args.dt,
        steps: args.steps,
        thread_counts: args.thread_counts.clone(),
        triad_len: args.triad_len,
        rows,
    };
    if let Some(j) = &args.json {
        let v = serde_json::to_value(&report).map_err(|e| Failure::input(anyhow!(e)))?;
        write_json(j, &v)?;
    }
    if let Some(png) = &args.plot {
        plot::draw_scaling(png, &report)
            .with_context(|| format!("cannot write {}", png.display()))
            .map_err(Failure::input)?;
    }
    Ok(())
}
