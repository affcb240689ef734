//! The tradeoff report: what [`super::run`] measured, shaped as the JSON that
//! `incise tradeoff --json` writes (the field names are the JSON keys).

use serde::Serialize;

/// One integrator at one time step on one problem.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// The integrator's name ([`incise_core::dynamics::Integrator::name`]).
    pub integrator: &'static str,
    /// Time step (s): the problem's duration over `steps`.
    pub dt: f64,
    /// Steps asked for.
    pub steps: u64,
    /// Max position error of a mobile node at the end against the reference (∞ when diverged).
    pub max_error: f64,
    /// Wall time of the stepping loop per node per step done (ns).
    pub cost_ns_per_node_step: f64,
    /// `(E(T) − E_ref(T)) / scale` (NaN when diverged; see the module docs).
    pub energy_drift: f64,
    /// A step was rejected or a node left the problem's region.
    pub diverged: bool,
    /// Why the run diverged, when it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// The stability limit of one explicit integrator on one problem.
#[derive(Clone, Debug, Serialize)]
pub struct StabilityLimit {
    /// The integrator's name.
    pub integrator: &'static str,
    /// Largest stable dt found (an upper bound when `unstable_at_smallest_dt`).
    pub dt_limit: f64,
    /// The method diverged even at the smallest dt tried.
    pub unstable_at_smallest_dt: bool,
}

/// One implicit integrator at a multiple of the largest explicit stability limit.
#[derive(Clone, Debug, Serialize)]
pub struct BeyondLimit {
    /// The integrator's name.
    pub integrator: &'static str,
    /// Time step (s).
    pub dt: f64,
    /// `dt` over the largest explicit stability limit (10 or 100).
    pub times_explicit_limit: f64,
    /// A step was rejected or a node left the problem's region.
    pub diverged: bool,
    /// Max position error at the end against the reference (∞ when diverged).
    pub max_error: f64,
}

/// Everything measured on one reference problem.
#[derive(Clone, Debug, Serialize)]
pub struct ProblemReport {
    /// The problem's name.
    pub name: &'static str,
    /// One sentence saying what the problem is.
    pub description: &'static str,
    /// Nodes of the object.
    pub nodes: usize,
    /// Springs of the object.
    pub springs: usize,
    /// Simulated time (s).
    pub duration_s: f64,
    /// Largest spring stiffness over the smallest.
    pub stiffness_ratio: f64,
    /// Whether the end state is a static equilibrium (where quasi-static methods apply).
    pub equilibrium: bool,
    /// The problem's time step scale `2 / ω` (s).
    pub dt_scale: f64,
    /// Time step of the reference (RK4 in f64) the errors are measured against (s).
    pub reference_dt: f64,
    /// Max position difference between the reference at dt and at dt/2.
    pub reference_uncertainty: f64,
    /// Every integrator at every time step of the sweep.
    pub runs: Vec<RunReport>,
    /// Each explicit integrator's stability limit.
    pub stability_limits: Vec<StabilityLimit>,
    /// Each implicit integrator at 10× and 100× the largest explicit limit.
    pub implicit_beyond_limit: Vec<BeyondLimit>,
}

/// The whole tradeoff report.
#[derive(Clone, Debug, Serialize)]
pub struct TradeoffReport {
    /// Whether the quick configuration ran.
    pub quick: bool,
    /// Threads of the pipeline (always 1: costs are per core).
    pub threads: usize,
    /// One report per reference problem.
    pub problems: Vec<ProblemReport>,
}
