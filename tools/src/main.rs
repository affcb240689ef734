//! `incise`: the command-line tool of the Incise cutting engine.
//!
//! Exit status: 0 success, 1 a checked property does not hold, 2 unreadable input or
//! bad arguments.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;

/// Incise: real-time cutting of deformable tissue models.
#[derive(Debug, Parser)]
#[command(name = "incise", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the built-in default scene as two processes (core + haptic loop).
    Demo(cmd::demo::Args),
    /// Measure each integrator's error, cost, stability and energy drift.
    Tradeoff(cmd::tradeoff::Args),
    /// Load a mesh and report counts, topology and quality.
    Check(cmd::check::Args),
    /// Convert a mesh between formats (by extension).
    Convert(cmd::convert::Args),
    /// Render a mesh to a PNG, headless.
    Render(cmd::render::Args),
    /// Cut a mesh offline with a scripted tool stroke.
    Cut(cmd::cut::Args),
    /// Run the core as its own process, serving tool states from a haptic process.
    Serve(cmd::serve::Args),
    /// Run a scene offline with scripted tools.
    Run(cmd::run::Args),
    /// Re-run a recorded session journal bit for bit and compare the final state hash.
    Replay(cmd::replay::Args),
    /// Stress benchmark: a scripted cut through a large mesh, per-stage timings.
    Stress(cmd::stress::Args),
}

/// An error with the exit status it maps to.
#[derive(Debug)]
pub struct Failure {
    /// 1: a checked property does not hold; 2: bad input or arguments.
    pub code: u8,
    /// What went wrong.
    pub error: anyhow::Error,
}

impl Failure {
    /// Exit 2: unreadable input or bad arguments.
    pub fn input(error: impl Into<anyhow::Error>) -> Self {
        Self {
            code: 2,
            error: error.into(),
        }
    }
    /// Exit 1: a checked property does not hold.
    pub fn property(error: impl Into<anyhow::Error>) -> Self {
        Self {
            code: 1,
            error: error.into(),
        }
    }
}

impl From<anyhow::Error> for Failure {
    fn from(error: anyhow::Error) -> Self {
        Self { code: 2, error }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => cmd::demo::run(a),
        Command::Tradeoff(a) => cmd::tradeoff::run(a),
        Command::Check(a) => cmd::check::run(a),
        Command::Convert(a) => cmd::convert::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Cut(a) => cmd::cut::run(a),
        Command::Serve(a) => cmd::serve::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Stress(a) => cmd::stress::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}
