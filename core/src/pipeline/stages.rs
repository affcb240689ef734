//! Stage names, per-stage timers and step counters.

use std::time::{Duration, Instant};

use thiserror::Error;

/// The stages of one simulation step, in the order they run. [`crate::sim::Simulation::step`]
/// runs all of them; [`crate::pipeline::Pipeline::step`] (dynamics alone) times only
/// [`Stage::Dynamics`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Each tool moves to its latest pose and jaw (a loop steps its wire).
    ToolMotion = 0,
    /// BVH refits to the nodes dynamics moved (only where a tool can reach).
    Refit = 1,
    /// Swept queries and narrow phase per active edge, and the push / cut response.
    Collision = 2,
    /// Re-meshing of the primitives the tools have left, the object update (mass, uv,
    /// rest lengths, springs, adjacency) and the BVH patches.
    Cut = 3,
    /// Force accumulation and integration (with a rejected object's fallback).
    Dynamics = 4,
    /// Per tool, the local force model for the haptic loop.
    ForceModel = 5,
}

impl Stage {
    /// Number of stages.
    pub const COUNT: usize = 6;
    /// Every stage, in order.
    pub const ALL: [Stage; Stage::COUNT] = [
        Stage::ToolMotion,
        Stage::Refit,
        Stage::Collision,
        Stage::Cut,
        Stage::Dynamics,
        Stage::ForceModel,
    ];
    /// The stage's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Stage::ToolMotion => "tool motion",
            Stage::Refit => "refit",
            Stage::Collision => "collision",
            Stage::Cut => "cut",
            Stage::Dynamics => "dynamics",
            Stage::ForceModel => "force model",
        }
    }
}

/// A stopwatch over one step's stages: each [`Self::lap`] adds the time since the
/// previous lap to a stage (a stage run once per object accumulates).
#[derive(Clone, Copy, Debug)]
pub struct StageClock {
    last: Instant,
    durations: [Duration; Stage::COUNT],
}

impl StageClock {
    /// A clock started now.
    pub fn start() -> Self {
        Self {
            last: Instant::now(),
            durations: [Duration::ZERO; Stage::COUNT],
        }
    }
    /// Adds the time since the previous lap (or the start) to `stage`.
    pub fn lap(&mut self, stage: Stage) {
        let now = Instant::now();
        self.durations[stage as usize] += now - self.last;
        self.last = now;
    }
    /// The durations so far, indexed by [`Stage`].
    pub fn durations(&self) -> &[Duration; Stage::COUNT] {
        &self.durations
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
    /// Objects put on their fallback after a rejected step (each object once).
    pub fallbacks: u64,
}

/// Why a [`crate::pipeline::Pipeline`] could not be created.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
pub enum PipelineBuildError {
    /// The rayon pool could not be built.
    #[error("could not build the simulation thread pool: {0}")]
    ThreadPool(String),
}
