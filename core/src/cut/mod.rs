//! Cutting surfaces and layered surfaces: cut records per primitive in contact, the
//! triangle case table, crack tips, and the object update as one transaction.
//!
//! Start at [`SurfaceCutter`]: feed it each step's [`CutHit`]s (from
//! [`Scalpel::sweep_hits`] or a BVH query) and it re-meshes every primitive the tool has
//! left. [`check_conforming`] and [`components`] are the invariants tests call after
//! every step. See `docs/cutting.md` for the cases, the crack tip and the object update.

pub mod check;
pub mod crack_tip;
pub mod cutter;
pub mod mass;
mod neighbours;
mod node_grid;
mod plan_types;
mod planner;
pub mod record;
pub mod scalpel;
mod springs;
pub mod transaction;
pub mod triangle_cases;
pub mod triangulate;
pub mod volume;
mod workspace;

pub use check::{ConformityError, check_conforming, components};
pub use crack_tip::{Piece, TempGroup, Tip};
pub use cutter::{CutCounters, CutOutcome, CutParameters, SurfaceCutter};
pub use record::{CutHit, CutRecord, RecordKey};
pub use scalpel::{Scalpel, sweep_hits};
pub use transaction::{CutError, CutState, RemeshOutcome};
pub use triangle_cases::{CaseParameters, PathPoint, SkipReason, TriangleCase, classify};
pub use volume::{ObjectCutter, VolumeCutter, check_conforming_volume, volume_components};

#[cfg(test)]
mod tests;
