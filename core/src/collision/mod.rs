//! Collision: exact narrow-phase tests of active edges against primitives.
//!
//! Start at [`edge_vs_swept`] (a primitive edge against the surface an active edge swept
//! between two samples) and [`segment_vs_triangle`] (the active edge against a face).

pub mod narrow;

pub use narrow::{EdgeCrossing, FacePierce, SweptEdge, edge_vs_swept, segment_vs_triangle};

#[cfg(test)]
mod tests;
