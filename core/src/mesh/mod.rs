//! Deformable objects: node, spring and element sets (structure of arrays), derived
//! topology, builders with validation, and elementary geometry.
//!
//! Start at [`DeformableObject`]; build one with [`SurfaceBuilder`] or [`VolumeBuilder`]
//! (or the generators in [`crate::scene::procedural`]).

pub mod builder;
pub mod elements;
pub mod geometry;
pub mod nodes;
pub mod object;
pub mod plain;
pub mod quality;
pub mod springs;
pub mod topology;
pub mod union_find;

pub use builder::{MeshBuildError, SurfaceBuilder, VolumeBuilder, vertex_normals};
pub use elements::{ElementFlags, ElementSet, TetSet, TriangleSet};
pub use nodes::{NodeFlags, NodeInit, NodeSet};
pub use object::{DeformableObject, LayerInfo, ObjectKind, ObjectPartsMut, WellFormedError, nodal_measures};
pub use plain::{SurfaceMesh, VolumeMesh};
pub use springs::{SpringLaw, SpringMaterial, SpringSet};
pub use topology::{Csr, RowSet, Topology, TopologyError};

#[cfg(test)]
mod tests;
