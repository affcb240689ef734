//! Collision: a bounding volume hierarchy over an object's primitives and the exact
//! queries of tools' active edges against it.
//!
//! Start at [`Bvh`] ([`Bvh::build_triangles`] / [`Bvh::build_tets`], [`Bvh::refit`] after
//! each dynamics step, [`Bvh::remove`] / [`Bvh::insert`] / [`Bvh::finish_update`] around a
//! cut) and [`swept_hits`] (the surface an active edge swept between two samples against
//! the primitives). The narrow phase is [`edge_vs_swept`] and [`segment_vs_triangle`];
//! pushing uses [`closest_contacts`]. Features flagged by the cutting code are skipped
//! through [`ExcludedFeatures`].

pub mod bounds;
pub mod bvh;
mod bvh_build;
mod bvh_insert;
pub mod bvh_refit;
mod bvh_remove;
pub mod bvh_validation;
pub mod excluded;
pub mod narrow;
mod narrow_batch;
pub mod node_path;
pub mod primitives;
pub mod proximity;
pub mod query;
mod shape;
mod sweep_test;

pub use bounds::{Aabb, BoundingVolume, PreparedBox, PreparedTriangle, Sphere};
pub use bvh::{Bvh, BvhParameters};
pub use bvh_refit::BvhUpdate;
pub use bvh_validation::BvhError;
pub use excluded::ExcludedFeatures;
pub use narrow::{EdgeCrossing, FacePierce, SweptEdge, SweptHit, edge_vs_swept, segment_vs_triangle};
pub use narrow_batch::NarrowScratch;
pub use primitives::Primitives;
pub use proximity::{Capsule, Contact, ProximityWorkspace, closest_contacts};
pub use query::{SweptQueryCounters, SweptQueryWorkspace, swept_hits, swept_hits_brute_force};
pub use sweep_test::SweepTest;

#[cfg(test)]
mod tests;
