//! The measurements of the Incise cutting engine, as a library: what `incise stress` and
//! `incise tradeoff` (the front ends in `incise-tools`) print and write as JSON, so that
//! other front ends (a Python package, a notebook, a bench) can run the same code.
//!
//! - [`tradeoff`]: each integrator's error, cost, stability limit and energy drift on
//!   three reference problems, against a converged f64 reference. Start at
//!   [`tradeoff::run`].
//! - [`stress`]: a scripted cut through a large mesh with per-stage timings of every
//!   interaction loop ([`stress::cut_run`]), and how the cost of each stage grows with the
//!   mesh ([`stress::scaling`]).
//!
//! Every entry point takes an options struct and a callback for progress, and returns a
//! report that serializes (serde) to the JSON the CLI writes; the CLI keeps the argument
//! parsing, the progress bars, the tables, the plots and the files.

mod process;
pub mod stress;
pub mod tradeoff;
