//! `incise tradeoff`: each integrator's error, cost, stability limit and energy drift
//! on reference problems, against a converged f64 reference.
//!
//! The measurement is [`incise_measure::tradeoff`] (its module docs say what is measured
//! and how); this front end parses the arguments, prints one table per problem as it is
//! done, and writes the JSON report and the plot.

mod plot;

use std::path::{Path, PathBuf};

use anyhow::Context;
use incise_core::dynamics::Integrator;
use incise_measure::tradeoff::{self, ProblemReport, RunReport, TradeoffOptions, TradeoffReport};

use crate::Failure;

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

/// One problem's table, on stdout.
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
    print_limits(r);
}

/// The stability limits of the explicit integrators, and how the implicit ones fare
/// beyond them.
fn print_limits(r: &ProblemReport) {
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
    let options = TradeoffOptions {
        quick: args.quick,
        integrators: if args.integrators.is_empty() {
            Integrator::ALL.to_vec()
        } else {
            args.integrators.clone()
        },
    };
    let report = tradeoff::run(&options, &mut print_table).map_err(Failure::input)?;
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| Failure::input(anyhow::anyhow!(e)))?;
        std::fs::write(path, text)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::input)?;
    }
    if let Some(path) = &args.plot {
        write_plot(path, &report, &options)?;
    }
    Ok(())
}

/// The error-against-cost plot of every run, drawn without text where fonts are missing.
fn write_plot(path: &Path, report: &TradeoffReport, options: &TradeoffOptions) -> Result<(), Failure> {
    let runs: Vec<(usize, &RunReport)> = report
        .problems
        .iter()
        .enumerate()
        .flat_map(|(i, p)| p.runs.iter().map(move |r| (i, r)))
        .collect();
    let names: Vec<&str> = options.integrators.iter().map(|i| i.name()).collect();
    let pnames: Vec<&str> = report.problems.iter().map(|p| p.name).collect();
    if let Err(e) = plot::draw(path, &runs, &names, &pnames, true) {
        eprintln!("note: plot with text failed ({e}); drawing it without text");
        plot::draw(path, &runs, &names, &pnames, false)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::input)?;
    }
    Ok(())
}
