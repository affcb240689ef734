//! The paper's per-stage timing tables (its Tables 6–11) on large meshes, and how the cost
//! of each stage grows with the mesh: the measurements behind `incise stress`. The JSON
//! keys (the reports' field names) are documented in `docs/bench/stress.md`.
//!
//! # The cut run ([`cut_run`])
//!
//! A scripted stroke through a mesh, one [`Simulation::step`] per interaction loop
//! (tools → collision → cut → dynamics → force model), and the paper's rows.
//!
//! The scene: the mesh with the default spring material, the bottom 10 % of its bounding
//! box (by rest z) fixed (see below for flat meshes), gravity −9.81 along z in mesh units,
//! viscous drag 20/s, and masses scaled up uniformly (never down) so that every node
//! satisfies `25·deg·k·dt² + 2·c·deg·dt ≤ m` (ω·dt ≤ 0.2 for an explicit integrator: the
//! run measures cost, and must not diverge whatever the mesh's units).
//!
//! The generated stroke: the scalpel held upright (identity orientation: blade along −z,
//! cutting along +x) from 2 % of the diagonal above the top of the bounding box, its
//! blade reaching half the box's height down (at least 10 % of the diagonal), moved
//! along x from 2 % of the width before the box to 2 % after it, and from 49.37 % to
//! 52.63 % of the box in y (slightly oblique, so that it never runs along a grid line of
//! a structured mesh). A flat mesh (height under 5 % of the diagonal) is held by its
//! first tenth along x instead of its bottom. Each stroke segment (generated or given) is
//! split so that the blade's ends move at most `advance` mean edge lengths per
//! interaction loop.
//!
//! A row "at M primitives cut" is the first interaction loop after which the simulation's
//! running count of primitives re-meshed permanently reached M (row 0 is the first loop;
//! see [`milestones`]). Its columns, against the paper's: loop time (the whole
//! [`Simulation::step`]); object update = the dynamics stage, with the nodes it moved
//! (bit-exact position change, so an integrator that leaves a node where it was does not
//! count it); collision detection = the BVH refit to the moved nodes (also given alone:
//! refit) + the swept BVH queries and the pushes (a volume: its tet BVH and its boundary
//! BVH); collision response = time to cut (records, re-mesh, object update of
//! mass/springs/topology/BVH patch) + the force model; ordering = 0, because no
//! integrator orders nodes in a separate pass (the ordered quasi-static method orders
//! inside its sweep, counted in the object update).
//!
//! # The scaling run ([`scaling`])
//!
//! For each block size N of [`ScalingOptions::sizes`] (`tet_block(N, 1.0)`: 6 N³ tets),
//! built with density 1000 and the default spring material, masses scaled by the cut
//! run's rule, its bottom face fixed and every node stretched 1–1.5 % along z (so springs
//! carry force), and for each thread count, on a fresh [`Pipeline`] with that many
//! threads:
//!
//! - **dynamics**: one [`Pipeline::step`] (force accumulation and the integrator);
//! - **BVH refit**: [`Bvh::refit`] of a tet BVH on the pipeline's pool (the refit a
//!   volume cut needs every step);
//! - **swept query**: [`swept_hits`] of a scalpel standing through the mesh (blade from
//!   10 % of the height above its bounding box to 10 % below, at the middle in y), from a
//!   quarter of the box along x, advancing one mean edge length per step along x (less
//!   when that would leave the box before the last step), with the warm-start workspace a
//!   simulation keeps.
//!
//! [`ScalingOptions::mesh`] (a tet mesh) measures that mesh instead of the blocks, its
//! bottom tenth (by z) fixed.
//!
//! Each is timed over [`ScalingOptions::steps`] steps after two warm-up steps; the rows
//! give medians. Memory per tet: the bytes of the object's columns and topology
//! ([`DeformableObject::heap_bytes`]) and of the BVH, and the growth of VmRSS while the
//! block was built. Bandwidth: the bytes a semi-implicit step must move at least
//! ([`step_bytes`], the same lower bound as `incise_benches::semi_implicit_step_bytes`)
//! over the median dynamics time, beside a STREAM-style [`triad`] `a = b + s·c` over
//! three [`ScalingOptions::triad_len`] f32 arrays run on the same pool in the same run
//! (best of 5).
//!
//! Files: `cut_options.rs`, `cut_scene.rs`, `cut_stages.rs`, `cut_report.rs` (the cut run's
//! options and errors, scene and stroke, stages, report); `scaling_run.rs`,
//! `scaling_setup.rs` (the scaling run, and its meshes, byte count and triad).
//!
//! [`Simulation::step`]: incise_core::sim::Simulation::step
//! [`Pipeline`]: incise_core::pipeline::Pipeline
//! [`Pipeline::step`]: incise_core::pipeline::Pipeline::step
//! [`Bvh::refit`]: incise_core::collision::Bvh::refit
//! [`swept_hits`]: incise_core::collision::swept_hits
//! [`DeformableObject::heap_bytes`]: incise_core::mesh::DeformableObject::heap_bytes

mod cut_options;
mod cut_report;
mod cut_scene;
mod cut_stages;
mod scaling_options;
mod scaling_run;
mod scaling_setup;

pub use cut_options::{
    CutKind, CutRunError, CutRunOptions, CutRunProgress, CutTool, MAX_BLOCK, MAX_THREADS, MeshSource,
    StrokePoint,
};
pub use cut_report::{CutRunReport, LoopSample, LoopSummary, MilestoneRow, milestones, rows, summary};
pub use cut_stages::cut_run;
pub use scaling_options::{MAX_SCALING_BLOCK, ScalingOptions, ScalingRunError};
pub use scaling_run::{ScalingReport, ScalingRow, scaling};
pub use scaling_setup::{step_bytes, triad};
