//! Virtual tools: a rigid body with a pose and active primitives (edges) that cut or
//! push, and the contact response that decides between them and produces the force a
//! user feels.
//!
//! Start at [`Tool`]: build one ([`Tool::scalpel`], [`Tool::scissors`],
//! [`Tool::loop_cautery`], or [`Tool::from_mesh`] for a tool mesh with marked active
//! edges), move it with [`Tool::set_pose`] (which also steps a loop's wire), then give
//! its active edges at t−1 and t to a [`ToolContact`] per object: it pushes what it must
//! push, returns the hits to cut for the object's cutter, and keeps each edge's contact
//! force. [`ToolForceModel`] averages the contact forces (as the paper) and adds the
//! contact stiffness K. Frames and conventions are in `docs/tools.md`.

pub mod contact;
pub mod edge;
pub mod force;
pub mod loop_cautery;
pub mod mesh_file;
pub mod model;
pub mod polyp;
pub mod scissors;

pub use crate::cut::Scalpel;
pub use contact::{ContactParameters, ContactStep, EdgeMode, SurfaceCutOutput, ToolContact, VolumeBvhs};
pub use edge::{ActiveEdge, Behaviour, ToolPose, WorldEdge};
pub use force::{ForceParameters, ToolForceModel};
pub use loop_cautery::{LoopCautery, LoopState, WireLoad};
pub use mesh_file::{ToolMeshError, parse_tool_obj, read_tool_mesh};
pub use model::{Tool, ToolKind};
pub use polyp::polyp;
pub use scissors::Scissors;

#[cfg(test)]
mod tests;
