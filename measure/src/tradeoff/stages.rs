//! The tradeoff measurement: its options, its error, and each problem's stages in order
//! (the converged reference, the sweep of time steps, the stability limits, implicit Euler
//! beyond them).

use incise_core::dynamics::Integrator;
use incise_core::pipeline::{Pipeline, PipelineBuildError};
use thiserror::Error;

use super::problems::{Problem, problems};
use super::reference::ReferenceSystem;
use super::report::{BeyondLimit, ProblemReport, RunReport, StabilityLimit, TradeoffReport};
use super::simulate::{max_error, simulate, stability_limit};

/// What [`run`] measures.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TradeoffOptions {
    /// Smaller problems, fewer time steps (default `false`; seconds in a debug build).
    pub quick: bool,
    /// Integrators to compare, in report order (default: [`Integrator::ALL`]).
    pub integrators: Vec<Integrator>,
}

impl Default for TradeoffOptions {
    fn default() -> Self {
        Self {
            quick: false,
            integrators: Integrator::ALL.to_vec(),
        }
    }
}

/// Why [`run`] could not measure.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
pub enum TradeoffRunError {
    /// The one-thread pipeline every run steps on could not be started.
    #[error("{0}")]
    Pipeline(PipelineBuildError),
}

/// Measures every integrator of `options` on each reference problem, calling `on_problem`
/// with each problem's report as soon as it is done (to print it), and returns them all.
///
/// All runs step on one one-thread [`Pipeline`], so costs are per core.
///
/// # Examples
///
/// One integrator on the quick problems:
///
/// ```
/// use incise_core::dynamics::Integrator;
/// use incise_measure::tradeoff::{self, TradeoffOptions};
///
/// let options = TradeoffOptions {
///     quick: true,
///     integrators: vec![Integrator::SemiImplicitEuler],
/// };
/// let mut names = Vec::new();
/// let report = tradeoff::run(&options, &mut |p| names.push(p.name))?;
/// assert_eq!(names, ["hanging_sheet", "oscillating_block", "stiff_sheet"]);
/// let sheet = &report.problems[0];
/// assert!(sheet.runs.iter().any(|r| !r.diverged && r.max_error < 0.1));
/// assert_eq!(sheet.stability_limits.len(), 1);
/// # Ok::<(), tradeoff::TradeoffRunError>(())
/// ```
pub fn run(
    options: &TradeoffOptions,
    on_problem: &mut dyn FnMut(&ProblemReport),
) -> Result<TradeoffReport, TradeoffRunError> {
    let mut pipeline = Pipeline::new(1).map_err(TradeoffRunError::Pipeline)?;
    let mut reports = Vec::new();
    for p in &problems(options.quick) {
        let r = run_problem(p, &options.integrators, options.quick, &mut pipeline);
        on_problem(&r);
        reports.push(r);
    }
    Ok(TradeoffReport {
        quick: options.quick,
        threads: 1,
        problems: reports,
    })
}

/// The converged reference of one problem, and the scale its energy drift is measured in.
struct Converged {
    /// The reference stepped at half the reference step (errors are measured against it).
    finer: ReferenceSystem,
    /// The reference step (s).
    dt: f64,
    /// Max position difference between the reference at `dt` and at `dt / 2`.
    uncertainty: f64,
    /// Energy of `finer` at the end.
    energy_end: f64,
    /// `|E(0) − E(T)|` of the reference, or `|E(0)|` when it conserves energy.
    energy_scale: f64,
}

fn converged(p: &Problem, quick: bool) -> Converged {
    let scale = p.dt_scale() as f64;
    let reference_dt_factor = if quick { 1.0 / 16.0 } else { 1.0 / 32.0 };
    let ref_steps = (p.duration / (scale * reference_dt_factor)).ceil() as u64;
    let ref_dt = p.duration / ref_steps as f64;
    let initial = ReferenceSystem::new(&p.object, p.gravity.as_dvec3(), p.drag as f64);
    let mut reference = initial.clone();
    reference.run(ref_dt, ref_steps);
    let mut finer = initial.clone();
    finer.run(ref_dt / 2.0, ref_steps * 2);
    let uncertainty = (0..finer.x.len())
        .map(|i| (finer.x[i] - reference.x[i]).length())
        .fold(0.0, f64::max);
    let (e0, e_end) = (initial.energy(), finer.energy());
    let energy_scale = if (e0 - e_end).abs() > 1e-9 * e0.abs().max(1.0) {
        (e0 - e_end).abs()
    } else {
        e0.abs().max(1e-30)
    };
    Converged {
        finer,
        dt: ref_dt,
        uncertainty,
        energy_end: e_end,
        energy_scale,
    }
}

/// Every integrator at each multiple of the problem's dt scale.
fn sweep(
    p: &Problem,
    integrators: &[Integrator],
    quick: bool,
    reference: &Converged,
    pipeline: &mut Pipeline,
) -> Vec<RunReport> {
    let scale = p.dt_scale() as f64;
    let factors: &[f64] = if quick {
        &[0.125, 0.5, 2.0, 16.0]
    } else {
        &[0.125, 0.5, 1.0, 2.0, 4.0, 16.0, 64.0]
    };
    let mut runs = Vec::new();
    for &integrator in integrators {
        for &f in factors {
            let steps = ((p.duration / (scale * f)).round() as u64).max(1);
            runs.push(measure_run(p, integrator, steps, reference, pipeline));
        }
    }
    runs
}

/// One integrator over the problem's duration in `steps` equal steps.
fn measure_run(
    p: &Problem,
    integrator: Integrator,
    steps: u64,
    reference: &Converged,
    pipeline: &mut Pipeline,
) -> RunReport {
    let dt = p.duration / steps as f64;
    let o = simulate(p, integrator, dt as f32, steps, pipeline);
    let diverged = o.failure.is_some();
    let nodes = p.object.nodes().len().max(1) as f64;
    RunReport {
        integrator: integrator.name(),
        dt,
        steps,
        max_error: if diverged {
            f64::INFINITY
        } else {
            max_error(p, &reference.finer, &o.x)
        },
        cost_ns_per_node_step: o.seconds * 1e9 / (nodes * o.steps_done.max(1) as f64),
        energy_drift: if diverged {
            f64::NAN
        } else {
            (reference.finer.energy_at(&o.x, &o.v) - reference.energy_end) / reference.energy_scale
        },
        diverged,
        failure: o.failure,
    }
}

/// The stability limit of each explicit integrator of `integrators`.
fn stability_limits(
    p: &Problem,
    integrators: &[Integrator],
    quick: bool,
    pipeline: &mut Pipeline,
) -> Vec<StabilityLimit> {
    let cap = if quick { 2000 } else { 4000 };
    integrators
        .iter()
        .filter(|i| i.is_explicit())
        .map(|&i| {
            let (dt_limit, unstable_at_smallest_dt) = stability_limit(p, i, cap, pipeline);
            StabilityLimit {
                integrator: i.name(),
                dt_limit,
                unstable_at_smallest_dt,
            }
        })
        .collect()
}

/// Each implicit integrator of `integrators` at 10× and 100× `largest`, the largest
/// explicit stability limit (none when no explicit integrator ran).
fn beyond_limit(
    p: &Problem,
    integrators: &[Integrator],
    largest: f64,
    reference: &Converged,
    pipeline: &mut Pipeline,
) -> Vec<BeyondLimit> {
    let mut out = Vec::new();
    if largest > 0.0 {
        for &integrator in integrators.iter().filter(|i| i.is_implicit()) {
            for times in [10.0, 100.0] {
                let dt = largest * times;
                let steps = ((p.duration / dt).ceil() as u64).max(10);
                let o = simulate(p, integrator, dt as f32, steps, pipeline);
                let diverged = o.failure.is_some();
                out.push(BeyondLimit {
                    integrator: integrator.name(),
                    dt,
                    times_explicit_limit: times,
                    diverged,
                    max_error: if diverged {
                        f64::INFINITY
                    } else {
                        max_error(p, &reference.finer, &o.x)
                    },
                });
            }
        }
    }
    out
}

/// Everything measured on one problem, stage by stage.
fn run_problem(
    p: &Problem,
    integrators: &[Integrator],
    quick: bool,
    pipeline: &mut Pipeline,
) -> ProblemReport {
    let reference = converged(p, quick);
    let runs = sweep(p, integrators, quick, &reference, pipeline);
    let stability_limits = stability_limits(p, integrators, quick, pipeline);
    let largest = stability_limits.iter().map(|l| l.dt_limit).fold(0.0, f64::max);
    let implicit_beyond_limit = beyond_limit(p, integrators, largest, &reference, pipeline);
    ProblemReport {
        name: p.name,
        description: p.description,
        nodes: p.object.nodes().len(),
        springs: p.object.springs().len(),
        duration_s: p.duration,
        stiffness_ratio: p.stiffness_ratio,
        equilibrium: p.equilibrium,
        dt_scale: p.dt_scale() as f64,
        reference_dt: reference.dt / 2.0,
        reference_uncertainty: reference.uncertainty,
        runs,
        stability_limits,
        implicit_beyond_limit,
    }
}
