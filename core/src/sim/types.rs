//! The values a [`crate::sim::Simulation`] takes and gives: tool poses, force models,
//! running totals and per-tool statistics.

use glam::{Quat, Vec3};
use serde::Serialize;

use crate::cut::{CutCounters, CutOutcome};
use crate::pipeline::{Stage, StageClock};

/// A tool's pose: origin and orientation (the scalpel's blade runs along −z, cuts along +x).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Tool origin (mesh units).
    pub position: Vec3,
    /// Unit quaternion.
    pub orientation: Quat,
}

/// Why a pose was refused (the tool keeps its previous pose).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// No tool has this id.
    #[error("no tool has id {0}")]
    UnknownTool(u32),
    /// A coordinate or quaternion component is NaN or infinite.
    #[error("tool {0}: pose is not finite")]
    NonFinite(u32),
    /// The quaternion is not of unit length (within 1e-3).
    #[error("tool {0}: orientation has norm {1}, not 1")]
    NotUnit(u32, f32),
}

/// The force a user feels from one tool, as a local linear model `F(x) = F0 + K (x − x0)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ToolForce {
    /// Force at `x0` (N).
    pub f0: [f32; 3],
    /// Stiffness, row-major 3×3 (N per mesh unit).
    pub k: [f32; 9],
    /// Linearisation point: the tool position.
    pub x0: [f32; 3],
    /// The tool touches tissue.
    pub touching: bool,
    /// The tool is cutting.
    pub cutting: bool,
    /// An object the tool touches had a step rejected and is settling on its fallback
    /// integrator: the haptic side fades this tool's force until the flag clears.
    pub unstable: bool,
    /// Largest |F| the model may give anywhere (N): the larger of the scene's largest
    /// breaking force (no contact force exceeds its material's: the tissue cuts first) and
    /// |F0|. The haptic loop clamps `F0 + K (x − x0)` to it, so a stale model extrapolated
    /// along the tool's motion never renders more than the tissue can resist.
    pub max_force: f32,
}

/// Running totals of a simulation, as the reports print them.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SimTotals {
    /// Steps taken.
    pub steps: u64,
    /// Primitives re-meshed permanently.
    pub primitives_cut: usize,
    /// Permanent primitives created.
    pub primitives_created: usize,
    /// Nodes created by cuts.
    pub nodes_created: usize,
    /// Re-meshes skipped (pattern not handled; mesh untouched).
    pub skipped_cases: usize,
    /// Re-meshes whose plan failed validation (mesh untouched).
    pub failed_remeshes: usize,
    /// Poses refused (non-finite, not unit, unknown tool).
    pub rejected_poses: u64,
    /// Objects put on their fallback after a rejected step (each object once).
    pub fallbacks: u64,
    /// Seconds in each stage, summed over steps.
    pub stage_seconds: StageSeconds,
}

impl SimTotals {
    /// Adds what one cutter step did (its counters before and after, and its outcome).
    pub(crate) fn add_cut(&mut self, before: &CutCounters, after: &CutCounters, out: &CutOutcome) {
        self.primitives_cut += after.primitives_cut - before.primitives_cut;
        self.primitives_created += after.primitives_created - before.primitives_created;
        self.nodes_created += after.nodes_created - before.nodes_created;
        self.skipped_cases += after.skipped_cases() - before.skipped_cases();
        self.failed_remeshes += out.failures.len();
    }
}

/// Per-stage time totals (seconds), as the reports print them (from the pipeline's
/// [`Stage`] timers: `collision` includes `refit`, `cut` the object update).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StageSeconds {
    /// Collision detection (swept active edges against primitives, the pushes, and the
    /// BVH refits before them).
    pub collision: f64,
    /// The part of `collision` spent refitting BVHs to the moved nodes before the
    /// queries (every step with dynamics on).
    pub refit: f64,
    /// Cutting: records and re-meshing, including the object update.
    pub cut: f64,
    /// Dynamics (force accumulation and integration).
    pub dynamics: f64,
    /// Force-model evaluation.
    pub force_model: f64,
}

/// What one tool did over a run (per tool, its own).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ToolStats {
    /// Steps with some active edge in contact.
    pub contact_steps: u64,
    /// Steps with some active edge cutting.
    pub cut_steps: u64,
    /// Steps with some active edge pushing (and none cutting).
    pub push_steps: u64,
    /// Hits handed to the cutters.
    pub cut_hits: u64,
    /// Node displacements applied by pushes.
    pub displaced: u64,
    /// Largest magnitude of the force model's F0 (N).
    pub max_force: f32,
    /// Largest change of F0 between two steps (N).
    pub max_force_jump: f32,
}

impl StageSeconds {
    /// Adds one step's stage durations.
    pub(crate) fn add(&mut self, clock: &StageClock) {
        let d = |s: Stage| clock.durations()[s as usize].as_secs_f64();
        self.refit += d(Stage::Refit);
        self.collision += d(Stage::Refit) + d(Stage::Collision);
        self.cut += d(Stage::Cut);
        self.dynamics += d(Stage::Dynamics);
        self.force_model += d(Stage::ForceModel);
    }
}
