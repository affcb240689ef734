//! Incise core: deformable tissue models cut by virtual surgical tools.
//!
//! The entry point is [`sim::Simulation`]: a scene in, tool poses in, `step()`, forces
//! and results out (`core/examples/embed.rs` is a whole embedding program).
//!
//! Meshes are structure-of-arrays sets ([`mesh`]); objects are surfaces, layered
//! surfaces or tetrahedral volumes joined by springs. Start at
//! [`mesh::DeformableObject`], build one with [`mesh::SurfaceBuilder`] /
//! [`mesh::VolumeBuilder`] or a generator in [`scene::procedural`]; step it with
//! [`pipeline`]; read and write files with [`io`]; query tools against it with
//! [`collision`].

pub mod collision;
pub mod cut;
pub mod dynamics;
pub mod ids;
pub mod io;
pub mod mesh;
pub mod pipeline;
pub mod scene;
pub mod sim;
pub mod tool;

#[cfg(test)]
mod test_data;

pub use glam;
