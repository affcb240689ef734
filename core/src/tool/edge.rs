//! Active edges and poses: what an active primitive does, where it is in the tool frame
//! and in the world, and the tool pose that maps one to the other. Every tool file
//! (the model, the built-in kinds, the mesh reader, the contact) builds on these.

use glam::{Quat, Vec3};

/// What an active primitive does to tissue it meets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Behaviour {
    /// Cuts when moved along its cutting direction with enough force; pushes otherwise.
    Cut,
    /// Only pushes (a blunt edge, the stabilising blade of a pair).
    Push,
    /// Reserved: holds the nodes it touches (handled as [`Behaviour::Push`] for now).
    Grasp,
    /// Reserved: cuts and coagulates (handled as [`Behaviour::Cut`] for now).
    Cauterize,
}

impl Behaviour {
    /// Whether this behaviour may cut.
    pub fn cuts(self) -> bool {
        matches!(self, Behaviour::Cut | Behaviour::Cauterize)
    }
}

/// An active edge in the tool frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveEdge {
    /// First end (tool frame).
    pub a: Vec3,
    /// Second end (tool frame).
    pub b: Vec3,
    /// What it does.
    pub behaviour: Behaviour,
    /// Unit cutting direction (tool frame; zero for a push-only edge).
    pub cut_direction: Vec3,
}

/// An active edge in the world at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldEdge {
    /// First end.
    pub a: Vec3,
    /// Second end.
    pub b: Vec3,
    /// What it does.
    pub behaviour: Behaviour,
    /// Unit cutting direction (zero for a push-only edge).
    pub cut_direction: Vec3,
    /// Whether the tool's own state allows cutting this step (scissors: closing).
    pub may_cut: bool,
}

impl WorldEdge {
    /// Midpoint of the edge.
    pub fn midpoint(&self) -> Vec3 {
        0.5 * (self.a + self.b)
    }
}

/// A tool pose: origin, orientation and jaw (radians; scissors and loop).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolPose {
    /// Tool origin (mesh units).
    pub position: Vec3,
    /// Unit quaternion.
    pub orientation: Quat,
    /// Jaw angle in radians (scissors: opening angle; loop: opening, 0 = tight).
    pub jaw: f32,
}

impl Default for ToolPose {
    fn default() -> Self {
        Self {
            position: Vec3::ZERO,
            orientation: Quat::IDENTITY,
            jaw: 0.0,
        }
    }
}

impl ToolPose {
    /// Maps a tool-frame point to the world.
    pub fn to_world(&self, p: Vec3) -> Vec3 {
        self.position + self.orientation * p
    }
}
