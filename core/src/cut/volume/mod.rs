//! Cutting tetrahedral volumes: tet cut records, the generated case table, the split
//! rule (edge bisection in global id order), the crack front (temporary groups around
//! split edges), and the object update as one transaction per step.
//!
//! Start at [`VolumeCutter`] (or [`ObjectCutter`], one per object whatever its kind):
//! feed it each step's swept hits (from [`sweep_hits_volume`] or a BVH query over the
//! tets, passing [`VolumeCutter::excluded`]) and it re-meshes every tet the tool has
//! left. [`check_conforming_volume`] and [`volume_components`] are the invariants tests
//! call after every step. See the "Volumes" section of `docs/cutting.md`.

pub mod check;
pub mod cutter;
pub mod hits;
pub mod record;
pub mod tet_cases;
pub mod transaction;

pub use check::{
    CreatedTetQuality, VolumeConformityError, check_conforming_volume, created_tet_quality, volume_components,
};
pub use cutter::{ObjectCutter, VolumeCutter};
pub use hits::{sweep_end_pierces_volume, sweep_hits_volume};
pub use record::{EdgeSplit, TetGroup, TetRecord, VolumeCutState, VolumeKey};
pub use tet_cases::{PartialKind, TetCase, TetSkip, classify};
pub use transaction::{MIN_T, PartialOpening, VolumeCutError, VolumeRemeshOutcome};

#[cfg(test)]
mod patch_tests;
#[cfg(test)]
mod tests;
