//! `incise replay JOURNAL [--threads N] [--scene FILE] [--json FILE] [--out MESH]`: re-runs
//! a recorded session (see `incise_tools::journal` for the format) bit for bit and compares
//! the final state hash with the recorded one.
//!
//! Exit status: 0 the hashes agree; 1 they differ (or a checkpoint differed); 2 the journal
//! or its scene cannot be read, or the scene changed since the recording.

use std::path::PathBuf;

use anyhow::{Context, anyhow};
use incise_core::io::write_object;
use incise_core::sim::Simulation;
use incise_tools::journal::{Journal, ReplayOptions, ReplayReport, replay};

use crate::Failure;
use crate::cmd::common::write_json;

/// Arguments of `incise replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The session journal.
    pub journal: PathBuf,
    /// Threads of the simulation pool (default: as recorded).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Use this scene file instead of the recorded path (its hash must match).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Write the replay report here (JSON).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the first object's final mesh here (format by extension).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `incise replay`.
pub fn run(args: Args) -> Result<(), Failure> {
    let journal = Journal::read(&args.journal).map_err(Failure::input)?;
    if let Some(t) = &journal.torn {
        eprintln!(
            "incise replay: the last line ({}, {} bytes) is torn (the session crashed mid-write): {}",
            t.line, t.bytes, t.error
        );
    }
    let options = ReplayOptions {
        threads: args.threads,
        scene: args.scene.clone(),
    };
    let (sim, report) = replay(&journal, &options).map_err(Failure::input)?;
    write_outputs(&args, &sim, &report)?;
    print_report(&report);
    if report.matches {
        Ok(())
    } else {
        Err(Failure::property(anyhow!(
            "the replay does not reproduce the recorded session"
        )))
    }
}

/// Writes the first object's final mesh (`--out`) and the report (`--json`).
fn write_outputs(args: &Args, sim: &Simulation, report: &ReplayReport) -> Result<(), Failure> {
    if let Some(p) = &args.out {
        let obj = sim
            .scene()
            .objects()
            .first()
            .ok_or_else(|| Failure::input(anyhow!("the scene has no object")))?;
        write_object(p, obj)
            .with_context(|| format!("cannot write {}", p.display()))
            .map_err(Failure::input)?;
    }
    if let Some(p) = &args.json {
        let v = serde_json::to_value(report).map_err(|e| Failure::input(anyhow!(e)))?;
        write_json(p, &v)?;
    }
    Ok(())
}

/// Prints what the replay found.
fn print_report(report: &ReplayReport) {
    println!(
        "incise replay: {} steps, {} poses ({} refused), {} marks checked, {} threads{}",
        report.steps,
        report.poses,
        report.poses_refused,
        report.marks_checked,
        report.threads,
        if report.complete {
            ""
        } else {
            " (no end record: replayed up to the last mark)"
        }
    );
    println!(
        "  recorded hash {}, replayed hash {}: {}",
        report.recorded_hash.as_deref().unwrap_or("(none)"),
        report.replayed_hash,
        if report.matches { "identical" } else { "DIFFERENT" }
    );
    if let Some(s) = report.first_divergence {
        println!("  first divergence at the mark of step {s}");
    }
}
