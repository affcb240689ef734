//! `incise stress`: the paper's per-stage timing tables (its Tables 6–11) on large meshes,
//! and how the cost of each stage grows with the mesh.
//!
//! Two modes:
//!
//! - **cut** (default): `incise stress --mesh FILE [--kind surface|layered|volume]
//!   [--tool scalpel|scissors|loop] [--integrator NAME] [--threads N] [--path STROKE.csv]
//!   [--json FILE] [--plot FILE.png]` (or `--block N` for a generated tet block) drives a
//!   scripted cut through the mesh with [`incise_core::sim::Simulation`] (one interaction
//!   loop = tools → collision → cut → dynamics → force model) and prints, like the paper,
//!   rows at 0, 1, 25, 50, 75, 100, 200, 400, … primitives cut: primitives created, time
//!   of that interaction loop and its split into object update (with nodes updated),
//!   collision detection, collision response, time to cut and ordering work. The stroke is
//!   generated from the mesh's bounding box unless `--path` is given.
//! - **scaling** (`--scaling`): generated tet blocks (10k to 2M tets by default), 1 and 2
//!   threads: time per step of dynamics and collision, memory per tet, and the effective
//!   bandwidth of the dynamics step beside a STREAM-style triad in the same run (see
//!   [`incise_measure::stress::scaling`]).
//!
//! The measuring code is [`incise_measure::stress`]; this front end keeps the arguments,
//! the progress bar, the tables, the plots and the JSON files. The JSON keys are
//! documented in `docs/bench/stress.md`.

mod cutrun;
mod plot;
mod scaling;

use std::path::PathBuf;

use anyhow::anyhow;

use crate::Failure;

/// What the mesh is cut as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// A single surface.
    Surface,
    /// A surface and an inner copy, joined by springs.
    Layered,
    /// A tetrahedral volume.
    Volume,
}

/// The cutting tool.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Tool {
    /// One active edge.
    Scalpel,
    /// Two blades closing.
    Scissors,
    /// A wire of several active edges.
    Loop,
}

/// Arguments of `incise stress`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Mesh to cut (any format `incise check` reads).
    #[arg(long, conflicts_with = "block")]
    pub mesh: Option<PathBuf>,
    /// Cut a generated tet block of N×N×N cubes (6 tets each) instead of a file.
    #[arg(long)]
    pub block: Option<usize>,
    /// Cut the mesh as a surface, a layered surface or a volume (default: from the mesh).
    #[arg(long, value_enum)]
    pub kind: Option<Kind>,
    /// Tool.
    #[arg(long, value_enum, default_value_t = Tool::Scalpel)]
    pub tool: Tool,
    /// Integrator (any name `incise tradeoff` lists).
    #[arg(long, default_value = "semi_implicit_euler")]
    pub integrator: String,
    /// Threads of the simulation's pool.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Stroke CSV (`t,px,py,pz,qx,qy,qz,qw,jaw`); default: generated from the bounding box.
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// Time step (s).
    #[arg(long, default_value_t = 1e-3)]
    pub dt: f32,
    /// How far the blade moves per interaction loop, as a fraction of the mean edge length.
    #[arg(long, default_value_t = 0.33)]
    pub advance: f32,
    /// Blade length (scissors: each blade; loop: the open loop's radius); default from the
    /// bounding box (see the cut mode's docs).
    #[arg(long)]
    pub blade_length: Option<f32>,
    /// Layer thickness of `--kind layered` (default: 2 % of the bounding-box diagonal).
    #[arg(long)]
    pub layer_thickness: Option<f32>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a plot of the per-stage times here (PNG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Scaling mode: tet blocks of `--sizes`, threads `--thread-counts`.
    #[arg(long)]
    pub scaling: bool,
    /// Scaling: block sizes N (6 N³ tets).
    #[arg(long, value_delimiter = ',', default_values_t = [12usize, 26, 40, 55, 70])]
    pub sizes: Vec<usize>,
    /// Scaling: thread counts.
    #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2])]
    pub thread_counts: Vec<usize>,
    /// Scaling: timed steps per block and thread count.
    #[arg(long, default_value_t = 10)]
    pub steps: usize,
    /// Scaling: length of each STREAM-style triad array (f32 entries).
    #[arg(long, default_value_t = 16 << 20)]
    pub triad_len: usize,
}

/// Runs `incise stress`.
pub fn run(args: Args) -> Result<(), Failure> {
    if !(1..=256).contains(&args.threads) {
        return Err(Failure::input(anyhow!(
            "--threads {} must be in 1..=256",
            args.threads
        )));
    }
    if args.scaling {
        return scaling::run(&args);
    }
    cutrun::run(&args)
}
