//! Why a dynamics step was rejected.

use thiserror::Error;

/// Why [`crate::dynamics::step_object`] (or a pipeline step) rejected a step. In every
/// case the object's state is what it was before the step.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum DynamicsError {
    /// The step produced a non-finite position or velocity.
    #[error("step {step}: object {object} node {node} got a non-finite {field}; the step was rejected")]
    NonFinite {
        /// Index of the object in its scene.
        object: usize,
        /// The first (lowest-index) offending node.
        node: u32,
        /// The step counter of the scene when it happened.
        step: u64,
        /// `"position"` or `"velocity"` (or `"force"` when detected before integration).
        field: &'static str,
    },
    /// The step moved a node farther than the object's divergence length, or left it fast
    /// enough to move that far in the next step: the state is
    /// still finite but growing without bound (an explicit method past its stability
    /// limit). Checked only where the scene names a fallback (see
    /// `crate::pipeline`), so it is caught while the state before the step is sound.
    #[error(
        "step {step}: object {object} node {node} moves {displacement} per step (more than {limit}): diverging; the step was rejected"
    )]
    Diverged {
        /// Index of the object in its scene.
        object: usize,
        /// The first (lowest-index) offending node.
        node: u32,
        /// The step counter of the scene when it happened.
        step: u64,
        /// How far the node moved in the step, or `|v|·dt` if larger (mesh units).
        displacement: f32,
        /// The object's divergence length (mesh units).
        limit: f32,
    },
    /// A linear solver failed (e.g. the Cholesky factorization found a non-positive pivot).
    #[error("step {step}: object {object}: {solver} failed: {reason}; the step was rejected")]
    SolverFailed {
        /// Index of the object.
        object: usize,
        /// The step counter.
        step: u64,
        /// Which solver.
        solver: &'static str,
        /// What it reported.
        reason: String,
    },
    /// The object's topology was derived for another node count (call
    /// `rebuild_topology` after changing nodes).
    #[error("object {object}: topology has {topology_nodes} nodes but the object has {nodes}")]
    StaleTopology {
        /// Index of the object.
        object: usize,
        /// Nodes the topology was built for.
        topology_nodes: usize,
        /// Nodes the object has.
        nodes: usize,
    },
    /// A parameter is out of its domain.
    #[error("parameter {name} = {value} is out of its domain")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

/// Why an integration kernel rejected its step (the state is left as it was): the first
/// (lowest-index) node whose candidate state is not finite and which field, or, from an
/// implicit solve, the solver's stage and what it reported. [`crate::dynamics::step_object`]
/// turns it into a [`DynamicsError`] naming the object and the step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rejection {
    /// The node (0 for a solver failure, which has none).
    pub node: usize,
    /// `"position"`, `"velocity"`, `"force"`, or the solver stage (`"symbolic"`, `"numeric"`).
    pub field: &'static str,
    /// The solver's message, for a solver failure.
    pub reason: Option<String>,
}

impl Rejection {
    /// A non-finite `field` at `node`.
    pub fn at(node: usize, field: &'static str) -> Self {
        Self {
            node,
            field,
            reason: None,
        }
    }

    /// A failure of the solver's `stage`, with its message.
    pub fn solver(stage: &'static str, reason: String) -> Self {
        Self {
            node: 0,
            field: stage,
            reason: Some(reason),
        }
    }
}
