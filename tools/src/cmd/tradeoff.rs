//! `incise tradeoff`: each integrator's error, cost, stability limit and energy drift
//! on reference problems, against a converged f64 reference.
//!
//! For every problem (`problems.rs`) and integrator, over a sweep of time steps
//! (multiples of the problem's `2/ω` bound): the max node position error at the end
//! time against an f64 RK4 reference at a tiny step (`reference.rs`), the measured cost
//! in ns per node per step (one-thread pipeline, stepping loop only), the energy drift
//! `(E(T) − E_ref(T)) / scale` (scale: `|E_ref(0) − E_ref(T)|`, or `|E_ref(0)|` when
//! the reference conserves energy), and whether the run diverged (a rejected step or a
//! node more than 10 units from where it started). Each explicit method's stability
//! limit is found by bisection on dt (stable = no divergence over the problem's duration,
//! capped at 4000 steps, 2000 with `--quick`), and implicit Euler is run at 10× and
//! 100× the largest of those limits.

mod plot;
mod problems;
mod reference;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use glam::DVec3;
use incise_core::dynamics::{Integrator, IntegratorParameters};
use incise_core::pipeline::Pipeline;
use incise_core::scene::Scene;
use serde::Serialize;

use crate::Failure;
use problems::Problem;
use reference::ReferenceSystem;

/// Arguments of `incise tradeoff`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write a log-log plot of error against cost to FILE (PNG).
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Smaller problems, fewer time steps (seconds in a debug build).
    #[arg(long)]
    quick: bool,
    /// Integrators to compare, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    integrators: Vec<Integrator>,
}

/// One integrator at one time step on one problem.
#[derive(Clone, Debug, Serialize)]
pub struct Run {
    pub integrator: &'static str,
    pub dt: f64,
    pub steps: u64,
    pub max_error: f64,
    pub cost_ns_per_node_step: f64,
    pub energy_drift: f64,
    pub diverged: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

#[derive(Clone, Debug, Serialize)]
struct Limit {
    integrator: &'static str,
    /// Largest stable dt found (an upper bound when `unstable_at_smallest_dt`).
    dt_limit: f64,
    /// The method diverged even at the smallest dt tried.
    unstable_at_smallest_dt: bool,
}

#[derive(Clone, Debug, Serialize)]
struct BeyondLimit {
    integrator: &'static str,
    dt: f64,
    times_explicit_limit: f64,
    diverged: bool,
    max_error: f64,
}

#[derive(Clone, Debug, Serialize)]
struct ProblemReport {
    name: &'static str,
    description: &'static str,
    nodes: usize,
    springs: usize,
    duration_s: f64,
    stiffness_ratio: f64,
    /// Whether the end state is a static equilibrium (where quasi-static methods apply).
    equilibrium: bool,
    dt_scale: f64,
    reference_dt: f64,
    /// Max position difference between the reference at dt and at dt/2.
    reference_uncertainty: f64,
    runs: Vec<Run>,
    stability_limits: Vec<Limit>,
    implicit_beyond_limit: Vec<BeyondLimit>,
}

#[derive(Debug, Serialize)]
struct Report {
    quick: bool,
    threads: usize,
    problems: Vec<ProblemReport>,
}

/// The outcome of one simulated run.
struct Outcome {
    x: Vec<DVec3>,
    v: Vec<DVec3>,
    seconds: f64,
    failure: Option<String>,
    steps_done: u64,
}

fn simulate(p: &Problem, integrator: Integrator, dt: f32, steps: u64, pipeline: &mut Pipeline) -> Outcome {
    let mut scene = Scene::new(
        integrator,
        IntegratorParameters {
            dt,
            viscous_drag: p.drag,
            ..Default::default()
        },
    );
    scene.set_gravity(p.gravity);
    scene.add_object(p.object.clone());
    let x0: Vec<DVec3> = p
        .object
        .nodes()
        .positions()
        .iter()
        .map(|x| x.as_dvec3())
        .collect();
    let (seconds, failure, done) = pipeline.run(|pl| {
        let start = Instant::now();
        let mut failure = None;
        let mut done = 0;
        for _ in 0..steps {
            if let Err(e) = pl.step(&mut scene) {
                failure = Some(e.to_string());
                break;
            }
            done += 1;
        }
        (start.elapsed().as_secs_f64(), failure, done)
    });
    let mut failure = failure;
    let o = &scene.objects()[0];
    let x: Vec<DVec3> = o.nodes().positions().iter().map(|x| x.as_dvec3()).collect();
    if failure.is_none()
        && let Some(i) = (0..x.len()).find(|&i| (x[i] - x0[i]).length() > 10.0)
    {
        failure = Some(format!("node {i} left the problem's region (|dx| > 10)"));
    }
    Outcome {
        v: o.nodes().velocities().iter().map(|v| v.as_dvec3()).collect(),
        x,
        seconds,
        failure,
        steps_done: done,
    }
}

/// Bisection (in log dt) for the largest dt an explicit method survives the problem's
/// duration at (at most `cap` steps, at least `cap / 10`). Returns the limit and
/// whether the method was already unstable at the smallest dt tried (`dt_scale / 16`:
/// the limit is then only an upper bound).
fn stability_limit(p: &Problem, integrator: Integrator, cap: u64, pipeline: &mut Pipeline) -> (f64, bool) {
    let scale = p.dt_scale() as f64;
    let stable = |dt: f64, pl: &mut Pipeline| {
        let steps = ((p.duration / dt).ceil() as u64).clamp(cap / 10, cap);
        simulate(p, integrator, dt as f32, steps, pl).failure.is_none()
    };
    let (mut lo, mut hi) = (scale / 16.0, scale * 64.0);
    if !stable(lo, pipeline) {
        return (lo, true);
    }
    if stable(hi, pipeline) {
        return (hi, false);
    }
    for _ in 0..12 {
        let mid = (lo * hi).sqrt();
        if stable(mid, pipeline) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, false)
}

fn max_error(p: &Problem, r: &ReferenceSystem, x: &[DVec3]) -> f64 {
    (0..x.len())
        .filter(|&i| p.object.nodes().inv_masses()[i] > 0.0)
        .map(|i| (x[i] - r.x[i]).length())
        .fold(0.0, f64::max)
}

fn run_problem(
    p: &Problem,
    integrators: &[Integrator],
    quick: bool,
    pipeline: &mut Pipeline,
) -> ProblemReport {
    let scale = p.dt_scale() as f64;
    let gravity = p.gravity.as_dvec3();
    let reference_dt_factor = if quick { 1.0 / 16.0 } else { 1.0 / 32.0 };
    let ref_steps = (p.duration / (scale * reference_dt_factor)).ceil() as u64;
    let ref_dt = p.duration / ref_steps as f64;
    let initial = ReferenceSystem::new(&p.object, gravity, p.drag as f64);
    let mut reference = initial.clone();
    reference.run(ref_dt, ref_steps);
    let mut finer = initial.clone();
    finer.run(ref_dt / 2.0, ref_steps * 2);
    let uncertainty = (0..finer.x.len())
        .map(|i| (finer.x[i] - reference.x[i]).length())
        .fold(0.0, f64::max);
    let (e0, e_end) = (initial.energy(), finer.energy());
    let e_scale = if (e0 - e_end).abs() > 1e-9 * e0.abs().max(1.0) {
        (e0 - e_end).abs()
    } else {
        e0.abs().max(1e-30)
    };

    let factors: &[f64] = if quick {
        &[0.125, 0.5, 2.0, 16.0]
    } else {
        &[0.125, 0.5, 1.0, 2.0, 4.0, 16.0, 64.0]
    };
    let mut runs = Vec::new();
    for &integrator in integrators {
        for &f in factors {
            let steps = ((p.duration / (scale * f)).round() as u64).max(1);
            let dt = p.duration / steps as f64;
            let o = simulate(p, integrator, dt as f32, steps, pipeline);
            let diverged = o.failure.is_some();
            let nodes = p.object.nodes().len().max(1) as f64;
            runs.push(Run {
                integrator: integrator.name(),
                dt,
                steps,
                max_error: if diverged {
                    f64::INFINITY
                } else {
                    max_error(p, &finer, &o.x)
                },
                cost_ns_per_node_step: o.seconds * 1e9 / (nodes * o.steps_done.max(1) as f64),
                energy_drift: if diverged {
                    f64::NAN
                } else {
                    (finer.energy_at(&o.x, &o.v) - e_end) / e_scale
                },
                diverged,
                failure: o.failure,
            });
        }
    }

    let stab_steps = if quick { 2000 } else { 4000 };
    let stability_limits: Vec<Limit> = integrators
        .iter()
        .filter(|i| i.is_explicit())
        .map(|&i| {
            let (dt_limit, unstable_at_smallest_dt) = stability_limit(p, i, stab_steps, pipeline);
            Limit {
                integrator: i.name(),
                dt_limit,
                unstable_at_smallest_dt,
            }
        })
        .collect();
    let largest = stability_limits.iter().map(|l| l.dt_limit).fold(0.0, f64::max);
    let mut implicit_beyond_limit = Vec::new();
    if largest > 0.0 {
        for &integrator in integrators.iter().filter(|i| i.is_implicit()) {
            for times in [10.0, 100.0] {
                let dt = largest * times;
                let steps = ((p.duration / dt).ceil() as u64).max(10);
                let o = simulate(p, integrator, dt as f32, steps, pipeline);
                let diverged = o.failure.is_some();
                implicit_beyond_limit.push(BeyondLimit {
                    integrator: integrator.name(),
                    dt,
                    times_explicit_limit: times,
                    diverged,
                    max_error: if diverged {
                        f64::INFINITY
                    } else {
                        max_error(p, &finer, &o.x)
                    },
                });
            }
        }
    }
    ProblemReport {
        name: p.name,
        description: p.description,
        nodes: p.object.nodes().len(),
        springs: p.object.springs().len(),
        duration_s: p.duration,
        stiffness_ratio: p.stiffness_ratio,
        equilibrium: p.equilibrium,
        dt_scale: scale,
        reference_dt: ref_dt / 2.0,
        reference_uncertainty: uncertainty,
        runs,
        stability_limits,
        implicit_beyond_limit,
    }
}

fn print_table(r: &ProblemReport) {
    println!(
        "\n## {} ({} nodes, {} springs, T = {} s, stiffness ratio {:.0e}, reference RK4 f64 dt = {:.2e}, uncertainty {:.1e})",
        r.name, r.nodes, r.springs, r.duration_s, r.stiffness_ratio, r.reference_dt, r.reference_uncertainty
    );
    println!(
        "{:<24} {:>10} {:>8} {:>11} {:>12} {:>12} {:>8}",
        "integrator", "dt (s)", "steps", "max error", "ns/node/step", "energy drift", "diverged"
    );
    for run in &r.runs {
        println!(
            "{:<24} {:>10.3e} {:>8} {:>11.3e} {:>12.1} {:>12.3e} {:>8}",
            run.integrator,
            run.dt,
            run.steps,
            run.max_error,
            run.cost_ns_per_node_step,
            run.energy_drift,
            if run.diverged { "yes" } else { "no" }
        );
    }
    for l in &r.stability_limits {
        if l.unstable_at_smallest_dt {
            println!(
                "stability limit of {:<20} dt < {:.3e} s (diverged at every dt tried)",
                l.integrator, l.dt_limit
            );
        } else {
            println!(
                "stability limit of {:<20} dt = {:.3e} s",
                l.integrator, l.dt_limit
            );
        }
    }
    for b in &r.implicit_beyond_limit {
        println!(
            "{:<24} at {:>5}x the largest explicit limit (dt = {:.3e} s): {} (max error {:.3e})",
            b.integrator,
            b.times_explicit_limit,
            b.dt,
            if b.diverged { "DIVERGED" } else { "stable" },
            b.max_error
        );
    }
}

/// Runs `incise tradeoff`.
pub fn run(args: Args) -> Result<(), Failure> {
    let integrators = if args.integrators.is_empty() {
        Integrator::ALL.to_vec()
    } else {
        args.integrators.clone()
    };
    let mut pipeline = Pipeline::new(1).map_err(Failure::input)?;
    let problems = problems::problems(args.quick);
    let mut reports = Vec::new();
    for p in &problems {
        let r = run_problem(p, &integrators, args.quick, &mut pipeline);
        print_table(&r);
        reports.push(r);
    }
    let report = Report {
        quick: args.quick,
        threads: 1,
        problems: reports,
    };
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| Failure::input(anyhow::anyhow!(e)))?;
        std::fs::write(path, text)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::input)?;
    }
    if let Some(path) = &args.plot {
        let runs: Vec<(usize, &Run)> = report
            .problems
            .iter()
            .enumerate()
            .flat_map(|(i, p)| p.runs.iter().map(move |r| (i, r)))
            .collect();
        let names: Vec<&str> = integrators.iter().map(|i| i.name()).collect();
        let pnames: Vec<&str> = report.problems.iter().map(|p| p.name).collect();
        if let Err(e) = plot::draw(path, &runs, &names, &pnames, true) {
            eprintln!("note: plot with text failed ({e}); drawing it without text");
            plot::draw(path, &runs, &names, &pnames, false)
                .with_context(|| format!("writing {}", path.display()))
                .map_err(Failure::input)?;
        }
    }
    Ok(())
}
