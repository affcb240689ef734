//! The loop: [`Simulation`], the core's entry point for an embedding simulator, the CLI,
//! `incise serve`, the benches and the tests alike. A scene in (built in code, or from a
//! TOML scene file by [`scene_file::load_scene`]), tool poses and jaws in,
//! [`Simulation::step`], force models, contact state, stage times and results out.
//!
//! One step runs the stages of DESIGN.md, each timed by the pipeline
//! ([`crate::pipeline::Stage`]):
//!
//! | stage | what | where |
//! |---|---|---|
//! | tool motion | each [`crate::tool::Tool`] moves to its latest pose and jaw; a loop steps its wire | `step.rs` → `tool/` |
//! | refit | the BVHs follow the nodes dynamics moved | `step.rs` → `collision/bvh_refit.rs` |
//! | collision | swept queries per active edge, push or cut per edge ([`crate::tool::ToolContact`]) | `step.rs` → `tool/contact*.rs`, `collision/` |
//! | cut | re-mesh what the tools have left ([`crate::cut::ObjectCutter`], one per object for every tool), patch the BVHs | `step.rs` → `cut/` |
//! | dynamics | forces and integration, a rejected object re-run on its fallback | `pipeline/` → `dynamics/` |
//! | force model | per tool, the average of its contact forces and K | `step.rs` → `tool/force.rs` |
//!
//! Every kind of object is cut and pushed. A surface or layered surface has one BVH over
//! its triangles (cut and push queries) and a [`crate::cut::SurfaceCutter`]; a volume
//! has a BVH over its tets (the cut query, skipping the volume cutter's excluded
//! features; an edge embedded in the tissue also pushes the tet edges it sweeps), a
//! second BVH over its boundary triangles (the push query; rebuilt when a cut changes
//! the boundary) and a [`crate::cut::VolumeCutter`]. Tools come from the scene's
//! `[[tools]]` ([`build_tool`]); see `docs/tools.md`.
//!
//! A step whose dynamics is rejected (a non-finite velocity past an explicit method's
//! stability limit, say) is rolled back and re-run on the scene's
//! [`crate::dynamics::Fallback`]; the object stays on it, its tools' force models carry
//! [`ToolForce::unstable`] while it settles, and [`Simulation::take_fallback_events`]
//! says when it happened. Files: `simulation.rs` (the type, its parts and accessors),
//! `step.rs` (the stages), `types.rs` (poses, forces, totals), `hash.rs` (the state hash
//! `incise replay` compares), `scene_file.rs` (TOML scenes).

pub mod hash;
pub mod scene_file;
mod simulation;
mod step;
mod types;

pub use scene_file::{
    LoadedScene, Needs, SceneBuildError, SceneLoadError, ToolSpec, build_object, load_scene,
};
pub use simulation::{Simulation, SimulationBuildError, build_tool};
pub use step::SimulationStepError;
pub use types::{Pose, PoseError, SimTotals, StageSeconds, ToolForce, ToolStats};
