//! Each integrator's error, cost, stability limit and energy drift on reference problems,
//! against a converged f64 reference: the measurement behind `incise tradeoff`. Start at
//! [`run`].
//!
//! For every problem ([`problems()`]) and integrator, over a sweep of time steps
//! (multiples of the problem's `2/ω` bound): the max node position error at the end
//! time against an f64 RK4 reference at a tiny step, the measured cost in ns per node
//! per step (one-thread pipeline, stepping loop only), the energy drift
//! `(E(T) − E_ref(T)) / scale` (scale: `|E_ref(0) − E_ref(T)|`, or `|E_ref(0)|` when
//! the reference conserves energy), and whether the run diverged (a rejected step or a
//! node more than 10 units from where it started). Each explicit method's stability
//! limit is found by bisection on dt (stable = no divergence over the problem's duration,
//! capped at 4000 steps, 2000 with `quick`), and implicit Euler is run at 10× and
//! 100× the largest of those limits.
//!
//! Files: `problems.rs` (the reference problems), `reference.rs` (the converged f64
//! reference), `simulate.rs` (one run, the bisection, the error), `stages.rs` (the options
//! and each problem's stages), `report.rs` (the report, shaped as the JSON).

mod problems;
mod reference;
mod report;
mod simulate;
mod stages;

pub use problems::{Problem, problems};
pub use report::{BeyondLimit, ProblemReport, RunReport, StabilityLimit, TradeoffReport};
pub use stages::{TradeoffOptions, TradeoffRunError, run};
