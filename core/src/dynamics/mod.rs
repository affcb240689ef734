//! Mass-spring dynamics: force accumulation and every integrator.
//!
//! Start at [`step_object`], which advances one [`crate::mesh::DeformableObject`] by one
//! step of an [`Integrator`] with its [`IntegratorParameters`], using a caller-owned
//! rayon pool and a [`DynamicsWorkspace`] kept across steps (hot paths do not
//! allocate). Forces are gathered per node over the node→spring CSR
//! ([`accumulate_forces`]), so any thread count gives the same bits. A step that would
//! produce a non-finite state is rejected and reported as [`DynamicsError::NonFinite`]
//! naming the node and the step; the state is left as it was.
//!
//! Files: `integrator.rs` (the enum and parameters), `forces.rs` (accumulation and
//! energy), `explicit.rs` (Euler, symplectic Euler, RK2, RK4), `quasi_static.rs`
//! (Jacobi and ordered relaxation), `implicit.rs` (backward Euler by CG and sparse
//! Cholesky), `step.rs` (dispatch), `workspace.rs` (scratch).

pub mod error;
pub mod explicit;
pub mod fallback;
pub mod forces;
pub mod implicit;
pub mod integrator;
pub mod quasi_static;
pub mod step;
pub mod workspace;

pub use error::{DynamicsError, Rejection};
pub use fallback::{Fallback, FallbackParseError, MAX_SUBSTEPS};
pub use forces::{
    ForceModel, ForceRun, ForceScratch, SignedIncidence, SpringWindow, State, accumulate_forces,
    signed_incidence, spring_energy, total_energy,
};
pub use implicit::{ImplicitWorkspace, SolveReport};
pub use integrator::{ForceAccumulation, Integrator, IntegratorParameters, IntegratorParseError};
pub use step::{ObjectStepReport, StepInput, step_object};
pub use workspace::DynamicsWorkspace;

#[cfg(test)]
mod tests;
