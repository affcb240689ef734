//! The cut mode of `incise stress`: the arguments turned into
//! [`incise_measure::stress::CutRunOptions`] (the stroke CSV read here), a progress bar,
//! the paper's table on stdout, the JSON report and the plot. What is measured and how:
//! [`incise_measure::stress`].

use std::path::Path;

use anyhow::{Context, anyhow};
use glam::{Quat, Vec3};
use incise_core::sim::Pose;
use incise_measure::stress::{
    CutKind, CutRunError, CutRunOptions, CutRunProgress, CutRunReport, CutTool, MeshSource, StrokePoint,
    cut_run,
};

use super::{Args, Kind, Tool, plot};
use crate::Failure;
use crate::cmd::common::write_json;

/// Runs the cut mode.
pub fn run(args: &Args) -> Result<(), Failure> {
    let options = options(args)?;
    let mut bar = None;
    let mut on_loop = |p: CutRunProgress| show_progress(&mut bar, args.quiet, p);
    let report = cut_run(&options, &mut on_loop).map_err(failure)?;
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

/// The library's options from the arguments (the stroke CSV read here).
fn options(args: &Args) -> Result<CutRunOptions, Failure> {
    let mesh = match (&args.mesh, args.block) {
        (Some(p), None) => MeshSource::File(p.clone()),
        (None, Some(n)) => MeshSource::Block(n),
        _ => {
            return Err(Failure::input(anyhow!(
                "give --mesh FILE or --block N (or --scaling)"
            )));
        }
    };
    let integrator = args
        .integrator
        .parse()
        .map_err(|e| Failure::input(anyhow!("{e}")))?;
    let stroke = match &args.path {
        Some(p) => Some(read_poses(p).map_err(Failure::input)?),
        None => None,
    };
    Ok(CutRunOptions {
        kind: args.kind.map(cut_kind),
        tool: cut_tool(args.tool),
        integrator,
        threads: args.threads,
        stroke,
        dt: args.dt,
        advance: args.advance,
        blade_length: args.blade_length,
        layer_thickness: args.layer_thickness,
        ..CutRunOptions::new(mesh)
    })
}

fn cut_kind(k: Kind) -> CutKind {
    match k {
        Kind::Surface => CutKind::Surface,
        Kind::Layered => CutKind::Layered,
        Kind::Volume => CutKind::Volume,
    }
}

fn cut_tool(t: Tool) -> CutTool {
    match t {
        Tool::Scalpel => CutTool::Scalpel,
        Tool::Scissors => CutTool::Scissors,
        Tool::Loop => CutTool::Loop,
    }
}

/// Exit 1 for a checked property of the run, 2 for bad input.
fn failure(e: CutRunError) -> Failure {
    if e.is_property() {
        Failure::property(e)
    } else {
        Failure::input(e)
    }
}

/// Reads a stroke CSV into poses.
fn read_poses(path: &Path) -> anyhow::Result<Vec<StrokePoint>> {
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
            Ok(StrokePoint {
                pose: Pose {
                    position: p,
                    orientation: q.normalize(),
                },
                jaw: s.jaw,
            })
        })
        .collect()
}

/// The progress bar of a run of 50 loops or more (none with `--quiet`), made at the
/// first loop and cleared after the last.
fn show_progress(bar: &mut Option<indicatif::ProgressBar>, quiet: bool, p: CutRunProgress) {
    if quiet || p.total < 50 {
        return;
    }
    let b = bar.get_or_insert_with(|| new_bar(p.total));
    b.inc(1);
    b.set_message(format!("{} cut", p.primitives_cut));
    if p.done == p.total {
        b.finish_and_clear();
    }
}

fn new_bar(len: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::with_draw_target(Some(len), indicatif::ProgressDrawTarget::stderr());
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} loops, {msg} [{elapsed}]")
    {
        bar.set_style(style);
    }
    bar
}

/// The paper's table and the run's totals, on stdout.
fn print_table(r: &CutRunReport) {
    print_header(r);
    print_rows(r);
    print_totals(r);
}

fn print_header(r: &CutRunReport) {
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
}

fn print_rows(r: &CutRunReport) {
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
}

fn print_totals(r: &CutRunReport) {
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
