//! What the pipeline does with an object whose dynamics step was rejected: the object is
//! already back at its state before the step (every integrator is atomic), so the step is
//! re-run on a stable fallback that the scene names, and the object stays on it.

use crate::dynamics::{DynamicsError, Fallback};

/// One object put on its fallback: which, at which step, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct FallbackEvent {
    /// Index of the object in its scene.
    pub object: usize,
    /// The scene's step counter of the rejected step (re-run on the fallback).
    pub step: u64,
    /// Why the step was rejected.
    pub reason: DynamicsError,
    /// The fallback the object runs on from now.
    pub fallback: Fallback,
}

/// Where an object stands with its fallback.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct FallbackState {
    /// The object runs on the fallback (it never goes back: the same instability would
    /// come back on the next step whether the tool moves or not).
    pub(crate) active: bool,
    /// Accepted fallback steps since the object went on it.
    pub(crate) steps_on: u64,
    /// How far a node may move in one step before the step counts as diverging (mesh
    /// units; 0 until the first checked step measures the object).
    pub(crate) divergence_length: f32,
}

/// Simulated seconds an object must run on its fallback without a rejection before it
/// counts as stable again (the haptic side fades its tools' forces until then).
pub const SETTLE_SECONDS: f64 = 0.1;

impl FallbackState {
    /// Whether the object is still settling on its fallback (`settle` steps).
    pub(crate) fn settling(&self, settle: u64) -> bool {
        self.active && self.steps_on < settle
    }
}
