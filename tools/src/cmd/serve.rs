//! `incise serve SCENE.toml [--session NAME] [--threads N] [--duration S] [--json FILE]`:
//! the core as its own process. It subscribes to tool states from `incise-haptic-loop`,
//! steps the scene as fast as it allows (never ahead of the wall clock), publishes a force
//! model per tool (`--lockstep`: one step per tool-state sequence), and survives the haptic process dying and reconnecting (a tool without
//! fresh state is frozen, not dragged).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use incise_core::cut::CutParameters;
use incise_core::sim::Simulation;
use incise_core::sim::scene_file::load_scene;
use incise_ipc::CoreEndpoint;
use incise_tools::serve_loop::{ServeOptions, ServeReport, serve_journaled};

use crate::Failure;
use crate::cmd::common::{cut_parameters, open_journal, write_json, write_outputs};

/// Arguments of `incise serve`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Session name shared with the haptic process.
    #[arg(long, default_value = "incise")]
    pub session: String,
    /// Threads of the simulation pool (default: the scene's `threads`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Stop once the scripted stroke of every tool has ended.
    #[arg(long)]
    pub exit_when_stroke_ends: bool,
    /// Write the resulting meshes, a render and report.json here on exit.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Snapping distance of cut points to vertices, fraction of the edge (default 0).
    #[arg(long, default_value_t = 0.0)]
    pub epsilon: f32,
    /// Print progress every second.
    #[arg(long)]
    pub progress: bool,
    /// Write the session journal here (replay it with `incise replay`).
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Step once per new tool-state sequence instead of by the wall clock; pair with
    /// `incise-haptic-loop --lockstep` (reproducible two-process runs).
    #[arg(long)]
    pub lockstep: bool,
}

/// Runs `incise serve`.
pub fn run(args: Args) -> Result<(), Failure> {
    let (mut sim, threads, cut) = load(&args)?;
    let mut journal = open_journal(
        args.journal.as_deref(),
        &args.scene,
        &sim,
        cut,
        threads,
        &args.session,
    )?;
    let mut endpoint = CoreEndpoint::open(&args.session)
        .with_context(|| format!("opening session {:?}", args.session))
        .map_err(Failure::input)?;
    let stop = stop_on_signal()?;
    eprintln!(
        "incise serve: session {:?}, {} object(s), tools {:?}, waiting for incise-haptic-loop",
        args.session,
        sim.scene().objects().len(),
        sim.tool_ids()
    );
    let options = ServeOptions {
        duration: args.duration.map(Duration::from_secs_f64),
        exit_when_stroke_ends: args.exit_when_stroke_ends,
        progress_every: args.progress.then_some(Duration::from_secs(1)),
        lockstep: args.lockstep,
        ..Default::default()
    };
    let report = serve_journaled(
        &mut sim,
        &mut endpoint,
        &options,
        &|| stop.load(Ordering::SeqCst),
        journal.as_mut(),
    )?;
    write_report(&args, &sim, &report)?;
    print_summary(&sim, &report);
    Ok(())
}

/// Loads the scene (`--threads` overriding its threads) after checking the arguments;
/// returns the simulation, its threads and its cut parameters.
fn load(args: &Args) -> Result<(Simulation, usize, CutParameters), Failure> {
    let mut loaded = load_scene(&args.scene).map_err(Failure::input)?;
    if let Some(t) = args.threads {
        if !(1..=256).contains(&t) {
            return Err(Failure::input(anyhow::anyhow!(
                "--threads {t} must be in 1..=256"
            )));
        }
        loaded.threads = t;
    }
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(Failure::input(anyhow::anyhow!(
            "--duration {d} must be finite and > 0"
        )));
    }
    let threads = loaded.threads;
    let cut = cut_parameters(args.epsilon)?;
    let sim = Simulation::new(loaded, cut).map_err(Failure::input)?;
    Ok((sim, threads, cut))
}

/// A flag that SIGINT or SIGTERM sets.
fn stop_on_signal() -> Result<Arc<AtomicBool>, Failure> {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
            .context("installing the signal handler")?;
    }
    Ok(stop)
}

/// Writes the report (and with `--out` the meshes and a render).
fn write_report(args: &Args, sim: &Simulation, report: &ServeReport) -> Result<(), Failure> {
    let json = serde_json::json!({
        "serve": report,
        "totals": sim.totals(),
        "state_hash": incise_tools::journal::hex(sim.state_hash()),
    });
    if let Some(dir) = &args.out {
        write_outputs(dir, sim, &json)?;
    }
    if let Some(p) = &args.json {
        write_json(p, &json)?;
    }
    Ok(())
}

/// Prints the one-line summary of the session.
fn print_summary(sim: &Simulation, report: &ServeReport) {
    eprintln!(
        "incise serve: {} ({:.1} s, {:.0} steps/s, {} tool states, {} rejected, {} cut, {} created)",
        report.stop_reason,
        report.wall_seconds,
        report.sim_rate_hz,
        report.tool_states_received,
        report.tool_states_rejected,
        sim.totals().primitives_cut,
        sim.totals().primitives_created
    );
}
