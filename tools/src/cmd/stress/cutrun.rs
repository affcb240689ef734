//! The cut mode of `incise stress`: a scripted stroke through a mesh, one
//! [`Simulation::step`] per interaction loop, and the paper's rows.
//!
//! The scene: the mesh with the default spring material, the bottom 10 % of its bounding
//! box (by rest z) fixed (see below for flat meshes), gravity −9.81 along z in mesh units, viscous drag 20/s, and
//! masses scaled up uniformly (never down) so that every node satisfies
//! `25·deg·k·dt² + 2·c·deg·dt ≤ m` (ω·dt ≤ 0.2 for an explicit integrator: the run
//! measures cost, and must not diverge whatever the mesh's units).
//!
//! The generated stroke: the scalpel held upright (identity orientation: blade along −z,
//! cutting along +x) from 2 % of the diagonal above the top of the bounding box, its
//! blade reaching half the box's height down (at least 10 % of the diagonal), moved
//! along x from 2 % of the width before the box to 2 % after it, and from 49.37 % to
//! 52.63 % of the box in y (slightly oblique, so that it never runs along a grid line of
//! a structured mesh). A flat mesh (height under 5 % of the diagonal) is held by its
//! first tenth along x instead of its bottom. Each stroke segment (generated or from `--path`) is split so that the blade's
//! ends move at most `--advance` mean edge lengths per interaction loop.
//!
//! A row "at M primitives cut" is the first interaction loop after which the simulation's
//! running count of primitives re-meshed permanently reached M (row 0 is the first loop).
//! Its columns, against the paper's: loop time (the whole [`Simulation::step`]); object
//! update = the dynamics stage, with the nodes it moved (bit-exact position change, so an
//! integrator that leaves a node where it was does not count it); collision detection =
//! the BVH refit to the moved nodes (also given alone: refit) + the swept BVH queries and
//! the pushes (a volume: its tet BVH and its boundary BVH); collision response = time to cut (records, re-mesh, object
//! update of mass/springs/topology/BVH patch) + the force model; ordering = 0, because
//! no integrator orders nodes in a separate pass (the ordered quasi-static method orders
//! inside its sweep, counted in the object update).

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, anyhow};
use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::{DeformableObject, SpringMaterial};
use incise_core::scene::{Scene, procedural};
use incise_core::sim::scene_file::{LoadedScene, ToolSpec, build_object};
use incise_core::sim::{Pose, Simulation};
use serde::Serialize;

use super::{Args, Kind, cpu_seconds, plot};
use crate::Failure;
use crate::cmd::common::write_json;

/// The paper's milestones; after 100 the rows double (200, 400, …) up to the total.
const MILESTONES: [usize; 6] = [0, 1, 25, 50, 75, 100];

/// One interaction loop, as measured.
#[derive(Clone, Debug, Default, Serialize)]
pub struct LoopSample {
    /// Wall time of the whole loop (ms).
    pub loop_ms: f64,
    /// Dynamics stage (ms).
    pub dynamics_ms: f64,
    /// Collision detection (ms), including the BVH refit.
    pub collision_ms: f64,
    /// The BVH refit part of `collision_ms` (ms).
    pub refit_ms: f64,
    /// Cutting, including the object update after a re-mesh (ms).
    pub cut_ms: f64,
    /// Force model (ms).
    pub force_ms: f64,
    /// Nodes whose position the loop changed.
    pub nodes_updated: usize,
    /// Primitives cut permanently so far.
    pub primitives_cut: usize,
    /// Permanent primitives created so far.
    pub primitives_created: usize,
    /// The tool touched or cut the mesh in this loop.
    pub cutting: bool,
}

/// One row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// The milestone (primitives cut).
    pub milestone: usize,
    /// Index of the interaction loop that reached it.
    pub step: usize,
    /// Primitives cut after that loop.
    pub primitives_cut: usize,
    /// Permanent primitives created after that loop.
    pub primitives_created: usize,
    /// Time of that interaction loop (ms).
    pub loop_ms: f64,
    /// Mean loop time since the previous row (ms).
    pub mean_loop_ms: f64,
    /// Object update: the dynamics stage (ms).
    pub object_update_ms: f64,
    /// Nodes the dynamics moved.
    pub nodes_updated: usize,
    /// Collision detection (ms), including the BVH refit.
    pub collision_detection_ms: f64,
    /// The BVH refit part of `collision_detection_ms` (ms).
    pub refit_ms: f64,
    /// Collision response = time to cut + force model (ms).
    pub collision_response_ms: f64,
    /// Time to cut (ms).
    pub time_to_cut_ms: f64,
    /// Time to order nodes (ms; no integrator has a separate ordering pass).
    pub ordering_ms: f64,
}

/// Loop-time statistics.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// Mean loop (ms).
    pub mean_loop_ms: f64,
    /// Median loop (ms).
    pub median_loop_ms: f64,
    /// 99th percentile (ms).
    pub p99_loop_ms: f64,
    /// Longest loop (ms).
    pub max_loop_ms: f64,
    /// Loops per second over the loops in which the tool touched or cut the mesh.
    pub rate_while_cutting_hz: f64,
    /// Mean of each stage over all loops (ms): dynamics, collision, cut, force.
    pub mean_stage_ms: [f64; 4],
    /// Mean BVH refit per loop (ms; part of the collision stage).
    pub mean_refit_ms: f64,
    /// Median loop time over the loops that re-meshed (ms; 0 when none did).
    pub median_remesh_loop_ms: f64,
}

/// The JSON report.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Mesh file, or `block N`.
    pub mesh: String,
    /// surface / layered / volume.
    pub kind: String,
    /// Tool kind.
    pub tool: String,
    /// Integrator name.
    pub integrator: String,
    /// Threads of the simulation pool.
    pub threads: usize,
    /// Time step (s).
    pub dt: f32,
    /// Counts before the cut.
    pub nodes: usize,
    /// Springs before the cut.
    pub springs: usize,
    /// Live triangles before the cut.
    pub triangles: usize,
    /// Live tets before the cut (0 for surfaces).
    pub tets: usize,
    /// Blade length (mesh units).
    pub blade_length: f32,
    /// Setup times (ms): read, build, simulation (BVH build).
    pub setup_ms: std::collections::BTreeMap<String, f64>,
    /// Interaction loops run.
    pub loops: usize,
    /// Wall time of all the interaction loops (s).
    pub wall_seconds: f64,
    /// CPU time (user + system, all threads) the process used over those loops (s; 10 ms
    /// resolution; NaN where `/proc` is missing): the share of a core the run got.
    pub cpu_seconds: f64,
    /// Re-meshing the records still open after the stroke (ms).
    pub finish_ms: f64,
    /// Primitives cut permanently, in all.
    pub primitives_cut: usize,
    /// Permanent primitives created, in all.
    pub primitives_created: usize,
    /// Nodes created by cuts.
    pub nodes_created: usize,
    /// Records skipped (pattern not handled).
    pub skipped_cases: usize,
    /// Re-meshes whose plan failed validation.
    pub failed_remeshes: usize,
    /// Loop statistics.
    pub summary: Summary,
    /// The paper's rows.
    pub rows: Vec<Row>,
    /// Every loop.
    pub per_loop: Vec<LoopSample>,
}

/// Runs the cut mode.
pub fn run(args: &Args) -> Result<(), Failure> {
    let t = Instant::now();
    let (data, source) = match (&args.mesh, args.block) {
        (Some(p), None) => (read_mesh(p).map_err(Failure::input)?, p.display().to_string()),
        (None, Some(n)) => {
            if !(1..=200).contains(&n) {
                return Err(Failure::input(anyhow!("--block {n} must be in 1..=200")));
            }
            (
                MeshData::Volume(procedural::tet_block(n, 1.0)),
                format!("block {n}"),
            )
        }
        _ => {
            return Err(Failure::input(anyhow!(
                "give --mesh FILE or --block N (or --scaling)"
            )));
        }
    };
    let kind = args.kind.unwrap_or(if data.is_volume() {
        Kind::Volume
    } else {
        Kind::Surface
    });
    match (data.is_volume(), kind) {
        (true, Kind::Surface | Kind::Layered) => {
            return Err(Failure::input(anyhow!(
                "{source}: a tetrahedral mesh cannot be cut as a surface"
            )));
        }
        (false, Kind::Volume) => {
            return Err(Failure::input(anyhow!(
                "{source}: a triangle mesh cannot be cut as a volume"
            )));
        }
        _ => {}
    }
    let integrator: Integrator = args
        .integrator
        .parse()
        .map_err(|e| Failure::input(anyhow!("{e}")))?;
    if !(args.dt.is_finite() && args.dt > 0.0) {
        return Err(Failure::input(anyhow!("--dt {} must be finite and > 0", args.dt)));
    }
    if !(args.advance.is_finite() && args.advance > 0.0 && args.advance <= 10.0) {
        return Err(Failure::input(anyhow!(
            "--advance {} must be in (0, 10]",
            args.advance
        )));
    }
    if args.tool != super::Tool::Scalpel && args.path.is_none() {
        return Err(Failure::input(anyhow!(
            "--tool {} needs --path STROKE.csv with its jaw column (the generated stroke is a scalpel's)",
            args.tool.name()
        )));
    }
    let stroke = match &args.path {
        Some(p) => Some(read_poses(p).map_err(Failure::input)?),
        None => None,
    };
    let mut setup = std::collections::BTreeMap::new();
    setup.insert("read".to_owned(), ms(t));

    let t = Instant::now();
    let kind_name = match kind {
        Kind::Surface => "surface",
        Kind::Layered => "layered",
        Kind::Volume => "volume",
    };
    let material = SpringMaterial::default();
    let mut obj = build_object(data, kind_name, 1.0, material, args.layer_thickness, false)
        .with_context(|| format!("{source}: cannot build a {kind_name} object"))
        .map_err(Failure::input)?;
    scale_masses(&mut obj, material, args.dt);
    let (lo, hi) = bbox(obj.nodes().rest_positions());
    let diag = (hi - lo).length();
    if hi.z - lo.z > 0.05 * diag {
        let floor = lo.z + 0.1 * (hi.z - lo.z);
        obj.fix_nodes_where(|x| x.z <= floor);
    } else {
        // A flat mesh: hold its first tenth along x instead.
        let edge = lo.x + 0.1 * (hi.x - lo.x);
        obj.fix_nodes_where(|x| x.x <= edge);
    }
    let depth = (0.5 * (hi.z - lo.z)).max(0.1 * diag);
    let blade_length = args.blade_length.unwrap_or(depth + 0.02 * diag);
    if !(blade_length.is_finite() && blade_length > 0.0) {
        return Err(Failure::input(anyhow!(
            "--blade-length {blade_length} must be finite and > 0"
        )));
    }
    let mut spec = ToolSpec::new(args.tool.name(), blade_length);
    spec.name = args.tool.name().to_owned();
    let poses = match stroke {
        Some(s) => s,
        None => {
            // Slightly oblique in y, so that the blade does not run along a grid line of
            // a structured mesh (vertex and edge hits re-mesh nothing).
            let (w, z) = (hi.x - lo.x, hi.z + 0.02 * diag);
            let (y0, y1) = (lo.y + 0.4937 * (hi.y - lo.y), lo.y + 0.5263 * (hi.y - lo.y));
            let jaw = spec.jaw_max;
            vec![
                (
                    Pose {
                        position: Vec3::new(lo.x - 0.02 * w, y0, z),
                        orientation: Quat::IDENTITY,
                    },
                    jaw,
                ),
                (
                    Pose {
                        position: Vec3::new(hi.x + 0.02 * w, y1, z),
                        orientation: Quat::IDENTITY,
                    },
                    jaw,
                ),
            ]
        }
    };
    let poses = subdivide(&poses, blade_length, args.advance * mean_edge(&obj));
    let (nodes, springs, triangles) = (obj.nodes().len(), obj.springs().len(), obj.triangles().len());
    let tets = obj.tets().map_or(0, |t| t.len());
    let mut params = IntegratorParameters::with_dt(args.dt);
    params.viscous_drag = 20.0;
    let mut scene = Scene::new(integrator, params);
    scene.set_gravity(Vec3::new(0.0, 0.0, -9.81));
    scene.add_object(obj);
    setup.insert("build".to_owned(), ms(t));

    let t = Instant::now();
    let loaded = LoadedScene {
        scene,
        names: vec!["object".to_owned()],
        tools: vec![spec],
        threads: args.threads,
        needs: Default::default(),
    };
    let mut sim = Simulation::new(loaded, CutParameters::default()).map_err(Failure::input)?;
    setup.insert("simulation".to_owned(), ms(t));

    let bar = progress(args.quiet, poses.len() as u64);
    let (wall0, cpu0) = (Instant::now(), cpu_seconds());
    let mut per_loop = Vec::with_capacity(poses.len());
    let mut before: Vec<Vec3> = Vec::new();
    for (pose, jaw) in &poses {
        sim.set_tool_pose(0, *pose)
            .map_err(|e| Failure::input(anyhow!("stroke pose: {e}")))?;
        sim.set_tool_jaw(0, *jaw)
            .map_err(|e| Failure::input(anyhow!("stroke jaw: {e}")))?;
        let s0 = sim.totals().stage_seconds.clone();
        before.clear();
        before.extend_from_slice(sim.scene().objects()[0].nodes().positions());
        let t = Instant::now();
        sim.step()
            .context("the simulation rejected a step")
            .map_err(Failure::property)?;
        let loop_ms = ms(t);
        let tot = sim.totals();
        let p = sim.scene().objects()[0].nodes().positions();
        let moved =
            p.iter().zip(&before).filter(|(a, b)| a != b).count() + p.len().saturating_sub(before.len());
        let f = sim.force(0).unwrap_or_default();
        per_loop.push(LoopSample {
            loop_ms,
            dynamics_ms: (tot.stage_seconds.dynamics - s0.dynamics) * 1e3,
            collision_ms: (tot.stage_seconds.collision - s0.collision) * 1e3,
            refit_ms: (tot.stage_seconds.refit - s0.refit) * 1e3,
            cut_ms: (tot.stage_seconds.cut - s0.cut) * 1e3,
            force_ms: (tot.stage_seconds.force_model - s0.force_model) * 1e3,
            nodes_updated: moved,
            primitives_cut: tot.primitives_cut,
            primitives_created: tot.primitives_created,
            cutting: f.touching || f.cutting,
        });
        if let Some(b) = &bar {
            b.inc(1);
            b.set_message(format!("{} cut", tot.primitives_cut));
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let wall_seconds = wall0.elapsed().as_secs_f64();
    let cpu_seconds = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    let t = Instant::now();
    sim.finish();
    let finish_ms = ms(t);
    let obj = &sim.scene().objects()[0];
    obj.check_well_formed()
        .context("the cut object is not well formed")
        .map_err(Failure::property)?;

    let tot = sim.totals();
    let report = Report {
        mesh: source,
        kind: kind_name.to_owned(),
        tool: args.tool.name().to_owned(),
        integrator: integrator.name().to_owned(),
        threads: args.threads,
        dt: args.dt,
        nodes,
        springs,
        triangles,
        tets,
        blade_length,
        setup_ms: setup,
        loops: per_loop.len(),
        wall_seconds,
        cpu_seconds,
        finish_ms,
        primitives_cut: tot.primitives_cut,
        primitives_created: tot.primitives_created,
        nodes_created: tot.nodes_created,
        skipped_cases: tot.skipped_cases,
        failed_remeshes: tot.failed_remeshes,
        summary: summary(&per_loop),
        rows: rows(&per_loop),
        per_loop,
    };
    print_table(&report);
    if let Some(j) = &args.json {
        let v = serde_json::to_value(&report).map_err(|e| Failure::input(anyhow!(e)))?;
        write_json(j, &v)?;
    }
    if let Some(png) = &args.plot {
        plot::draw_loops(png, &report)
            .with_context(|| format!("cannot write {}", png.display()))
            .map_err(Failure::input)?;
    }
    Ok(())
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn bbox(p: &[Vec3]) -> (Vec3, Vec3) {
    p.iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

pub(super) fn mean_edge(obj: &DeformableObject) -> f32 {
    let r = obj.nodes().rest_positions();
    let e = obj.topology().edges();
    let sum: f64 = e
        .iter()
        .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length() as f64)
        .sum();
    (sum / e.len().max(1) as f64) as f32
}

/// Scales every mass by one factor (≥ 1) so that each node meets
/// `25·deg·k·dt² + 2·c·deg·dt ≤ m`.
pub(super) fn scale_masses(obj: &mut DeformableObject, material: SpringMaterial, dt: f32) {
    let n = obj.nodes().len();
    let mut deg = vec![0u32; n];
    for e in obj.springs().endpoints() {
        deg[e[0] as usize] += 1;
        deg[e[1] as usize] += 1;
    }
    let (k, c) = (material.stiffness as f64, material.damping as f64);
    let dt = dt as f64;
    let m = obj.nodes().masses();
    let factor = (0..n)
        .filter(|&i| m[i] > 0.0)
        .map(|i| (25.0 * deg[i] as f64 * k * dt * dt + 2.0 * c * deg[i] as f64 * dt) / m[i] as f64)
        .fold(1.0f64, f64::max);
    if factor > 1.0 {
        let scaled: Vec<f32> = m.iter().map(|&x| (x as f64 * factor) as f32).collect();
        obj.nodes_mut().set_masses(&scaled);
    }
}

/// Reads a stroke CSV into poses.
fn read_poses(path: &Path) -> anyhow::Result<Vec<(Pose, f32)>> {
    let samples =
        incise_ipc::stroke::read_stroke(path).with_context(|| format!("stroke {}", path.display()))?;
    if samples.len() < 2 {
        anyhow::bail!("{}: a stroke needs at least two samples", path.display());
    }
    samples
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let q = Quat::from_array(s.orientation);
            let p = Vec3::from_array(s.position);
            if !(p.is_finite() && q.is_finite() && (q.length() - 1.0).abs() <= 1e-3) {
                anyhow::bail!(
                    "{}: sample {i}: not a finite pose with a unit quaternion",
                    path.display()
                );
            }
            if !s.jaw.is_finite() {
                anyhow::bail!("{}: sample {i}: jaw is not finite", path.display());
            }
            Ok((
                Pose {
                    position: p,
                    orientation: q.normalize(),
                },
                s.jaw,
            ))
        })
        .collect()
}

/// Splits each segment so that the blade's ends move at most `step` per pose (position
/// and jaw linear, orientation slerped).
fn subdivide(poses: &[(Pose, f32)], blade: f32, step: f32) -> Vec<(Pose, f32)> {
    let tip = |p: &Pose| p.position + p.orientation * (-Vec3::Z) * blade;
    let mut out = vec![poses[0]];
    for w in poses.windows(2) {
        let ((a, ja), (b, jb)) = (w[0], w[1]);
        let travel = (b.position - a.position)
            .length()
            .max((tip(&b) - tip(&a)).length());
        let n = ((travel / step.max(1e-12)).ceil() as usize).clamp(1, 100_000);
        for k in 1..=n {
            let s = k as f32 / n as f32;
            out.push((
                Pose {
                    position: a.position.lerp(b.position, s),
                    orientation: a.orientation.slerp(b.orientation, s).normalize(),
                },
                ja + (jb - ja) * s,
            ));
        }
    }
    out
}

fn progress(quiet: bool, len: u64) -> Option<indicatif::ProgressBar> {
    if quiet || len < 50 {
        return None;
    }
    let bar = indicatif::ProgressBar::with_draw_target(Some(len), indicatif::ProgressDrawTarget::stderr());
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} loops, {msg} [{elapsed}]")
    {
        bar.set_style(style);
    }
    Some(bar)
}

/// The milestones for a run that cut `total` primitives.
pub fn milestones(total: usize) -> Vec<usize> {
    let mut m: Vec<usize> = MILESTONES.iter().copied().filter(|&x| x <= total).collect();
    let mut x = 200;
    while x <= total {
        m.push(x);
        x *= 2;
    }
    if total > 0 && m.last() != Some(&total) {
        m.push(total);
    }
    m
}

/// The paper's rows from the per-loop samples.
pub fn rows(loops: &[LoopSample]) -> Vec<Row> {
    let total = loops.last().map_or(0, |l| l.primitives_cut);
    let mut out = Vec::new();
    let mut prev = 0usize;
    for m in milestones(total) {
        let Some(i) = loops.iter().position(|l| l.primitives_cut >= m) else {
            continue;
        };
        if out.last().is_some_and(|r: &Row| r.step == i) {
            continue;
        }
        let l = &loops[i];
        let window = &loops[prev.min(i)..=i];
        out.push(Row {
            milestone: m,
            step: i,
            primitives_cut: l.primitives_cut,
            primitives_created: l.primitives_created,
            loop_ms: l.loop_ms,
            mean_loop_ms: window.iter().map(|x| x.loop_ms).sum::<f64>() / window.len() as f64,
            object_update_ms: l.dynamics_ms,
            nodes_updated: l.nodes_updated,
            collision_detection_ms: l.collision_ms,
            refit_ms: l.refit_ms,
            collision_response_ms: l.cut_ms + l.force_ms,
            time_to_cut_ms: l.cut_ms,
            ordering_ms: 0.0,
        });
        prev = i + 1;
    }
    out
}

fn summary(loops: &[LoopSample]) -> Summary {
    if loops.is_empty() {
        return Summary::default();
    }
    let mut t: Vec<f64> = loops.iter().map(|l| l.loop_ms).collect();
    t.sort_by(f64::total_cmp);
    let q = |f: f64| t[((t.len() - 1) as f64 * f).round() as usize];
    let n = loops.len() as f64;
    let cutting: Vec<f64> = loops.iter().filter(|l| l.cutting).map(|l| l.loop_ms).collect();
    let stage = |f: fn(&LoopSample) -> f64| loops.iter().map(f).sum::<f64>() / n;
    Summary {
        mean_loop_ms: t.iter().sum::<f64>() / n,
        median_loop_ms: q(0.5),
        p99_loop_ms: q(0.99),
        max_loop_ms: t[t.len() - 1],
        rate_while_cutting_hz: if cutting.is_empty() {
            0.0
        } else {
            1e3 * cutting.len() as f64 / cutting.iter().sum::<f64>()
        },
        mean_stage_ms: [
            stage(|l| l.dynamics_ms),
            stage(|l| l.collision_ms),
            stage(|l| l.cut_ms),
            stage(|l| l.force_ms),
        ],
        mean_refit_ms: stage(|l| l.refit_ms),
        median_remesh_loop_ms: {
            let mut r: Vec<f64> = loops
                .windows(2)
                .filter(|w| w[1].primitives_cut > w[0].primitives_cut)
                .map(|w| w[1].loop_ms)
                .collect();
            r.sort_by(f64::total_cmp);
            r.get(r.len() / 2).copied().unwrap_or(0.0)
        },
    }
}

fn print_table(r: &Report) {
    println!(
        "incise stress: {} as {}, {}, {}, {} thread(s), dt {} s",
        r.mesh, r.kind, r.tool, r.integrator, r.threads, r.dt
    );
    println!(
        "{} nodes, {} springs, {} triangles, {} tets; {} interaction loops; setup: read {:.1} ms, build {:.1} ms, BVH {:.1} ms",
        r.nodes,
        r.springs,
        r.triangles,
        r.tets,
        r.loops,
        r.setup_ms["read"],
        r.setup_ms["build"],
        r.setup_ms["simulation"]
    );
    println!(
        "{:>6} {:>8} {:>9} {:>9} | {:>10} {:>8} | {:>10} {:>9} | {:>10} {:>10} {:>8}",
        "cut",
        "created",
        "loop ms",
        "mean ms",
        "object ms",
        "nodes",
        "detect ms",
        "refit ms",
        "respond ms",
        "cut ms",
        "order ms"
    );
    for row in &r.rows {
        println!(
            "{:>6} {:>8} {:>9.3} {:>9.3} | {:>10.3} {:>8} | {:>10.4} {:>9.4} | {:>10.3} {:>10.3} {:>8.3}",
            row.primitives_cut,
            row.primitives_created,
            row.loop_ms,
            row.mean_loop_ms,
            row.object_update_ms,
            row.nodes_updated,
            row.collision_detection_ms,
            row.refit_ms,
            row.collision_response_ms,
            row.time_to_cut_ms,
            row.ordering_ms
        );
    }
    let s = &r.summary;
    println!(
        "loops: mean {:.3} ms, median {:.3}, p99 {:.3}, max {:.3}; {:.0} loops/s while cutting; \
         mean per loop: dynamics {:.3} ms, collision {:.4} (refit {:.4}), cut {:.3}, force {:.4}; \
         median loop when re-meshing {:.3} ms",
        s.mean_loop_ms,
        s.median_loop_ms,
        s.p99_loop_ms,
        s.max_loop_ms,
        s.rate_while_cutting_hz,
        s.mean_stage_ms[0],
        s.mean_stage_ms[1],
        s.mean_refit_ms,
        s.mean_stage_ms[2],
        s.mean_stage_ms[3],
        s.median_remesh_loop_ms
    );
    println!(
        "cut {} primitives -> {} created, {} nodes created, {} skipped, {} failed; finish {:.2} ms",
        r.primitives_cut,
        r.primitives_created,
        r.nodes_created,
        r.skipped_cases,
        r.failed_remeshes,
        r.finish_ms
    );
    println!(
        "the loops took {:.2} s wall, {:.2} s CPU ({:.0} % of one core)",
        r.wall_seconds,
        r.cpu_seconds,
        100.0 * r.cpu_seconds / r.wall_seconds
    );
}
