//! The scaling mode of `incise stress`: the arguments turned into
//! [`incise_measure::stress::ScalingOptions`], the table on stdout (a row as each is
//! measured), the JSON report and the plot. What is measured and how:
//! [`incise_measure::stress`].

use anyhow::{Context, anyhow};
use incise_core::dynamics::Integrator;
use incise_measure::stress::{ScalingOptions, ScalingRow, ScalingRunError, scaling};

use super::{Args, plot};
use crate::Failure;
use crate::cmd::common::write_json;

/// Runs the scaling mode.
pub fn run(args: &Args) -> Result<(), Failure> {
    let integrator: Integrator = args
        .integrator
        .parse()
        .map_err(|e| Failure::input(anyhow!("{e}")))?;
    let options = ScalingOptions {
        mesh: args.mesh.clone(),
        sizes: args.sizes.clone(),
        thread_counts: args.thread_counts.clone(),
        steps: args.steps,
        triad_len: args.triad_len,
        integrator,
        dt: args.dt,
    };
    options.check().map_err(failure)?;
    print_header(&options);
    let report = scaling(&options, &mut print_row).map_err(failure)?;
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

/// Exit 1 for a rejected step, 2 for bad input.
fn failure(e: ScalingRunError) -> Failure {
    if e.is_property() {
        Failure::property(e)
    } else {
        Failure::input(e)
    }
}

fn print_header(o: &ScalingOptions) {
    println!(
        "incise stress --scaling: {}, dt {} s, median of {} steps",
        o.integrator.name(),
        o.dt,
        o.steps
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
}

fn print_row(row: &ScalingRow) {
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
}
