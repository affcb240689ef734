//! Stage names, per-stage timers and step counters.

use std::time::Duration;

use thiserror::Error;

/// The stages of one simulation step, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Each tool's latest state and active edges.
    ToolKinematics = 0,
    /// BVH refit and queries, narrow phase.
    Collision = 1,
    /// Push / cut response per tool behaviour.
    Response = 2,
    /// Re-meshing of primitives the tools have left.
    Cut = 3,
    /// Mass, uv, rest lengths, springs, adjacency and BVH after a cut.
    ObjectUpdate = 4,
    /// Force accumulation and integration.
    Dynamics = 5,
    /// Per tool, the local force model for the haptic loop.
    ForceModel = 6,
}

impl Stage {
    /// Number of stages.
    pub const COUNT: usize = 7;
    /// Every stage, in order.
    pub const ALL: [Stage; Stage::COUNT] = [
        Stage::ToolKinematics,
        Stage::Collision,
        Stage::Response,
        Stage::Cut,
        Stage::ObjectUpdate,
        Stage::Dynamics,
        Stage::ForceModel,
    ];
    /// The stage's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Stage::ToolKinematics => "tool kinematics",
            Stage::Collision => "collision",
            Stage::Response => "response",
            Stage::Cut => "cut",
            Stage::ObjectUpdate => "object update",
            Stage::Dynamics => "dynamics",
            Stage::ForceModel => "force model",
        }
    }
}

/// Per-stage durations: of the last step, summed over all steps, and the maximum.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageTimers {
    last: [Duration; Stage::COUNT],
    total: [Duration; Stage::COUNT],
    max: [Duration; Stage::COUNT],
    steps: u64,
}

impl StageTimers {
    pub(crate) fn record(&mut self, d: &[Duration; Stage::COUNT]) {
        for i in 0..Stage::COUNT {
            self.last[i] = d[i];
            self.total[i] += d[i];
            self.max[i] = self.max[i].max(d[i]);
        }
        self.steps += 1;
    }
    /// Duration of `stage` in the last step.
    pub fn last(&self, stage: Stage) -> Duration {
        self.last[stage as usize]
    }
    /// Total duration of `stage` over all steps.
    pub fn total(&self, stage: Stage) -> Duration {
        self.total[stage as usize]
    }
    /// Longest duration of `stage` in one step.
    pub fn max(&self, stage: Stage) -> Duration {
        self.max[stage as usize]
    }
    /// Mean duration of `stage` per step (zero before the first step).
    pub fn mean(&self, stage: Stage) -> Duration {
        if self.steps == 0 {
            Duration::ZERO
        } else {
            self.total[stage as usize] / self.steps as u32
        }
    }
    /// Steps timed (accepted and rejected).
    pub fn steps(&self) -> u64 {
        self.steps
    }
}

/// Counts accumulated over a pipeline's steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepCounters {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (non-finite state or solver failure).
    pub rejected_steps: u64,
    /// Node updates of the dynamics stage.
    pub nodes_updated: u64,
    /// Linear-solver iterations.
    pub solver_iterations: u64,
    /// Cholesky symbolic factorizations computed (over all objects).
    pub symbolic_factorizations: u64,
}

/// Why a [`crate::pipeline::Pipeline`] could not be created.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
pub enum PipelineBuildError {
    /// The rayon pool could not be built.
    #[error("could not build the simulation thread pool: {0}")]
    ThreadPool(String),
}
