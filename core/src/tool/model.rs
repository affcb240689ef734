//! The tool model: a kind, a render mesh, a pose, and its active edges at t−1 and t
//! (the edge and pose types are in `edge.rs`).

use glam::Vec3;

use crate::cut::Scalpel;
use crate::mesh::SurfaceMesh;
use crate::tool::edge::{ActiveEdge, Behaviour, ToolPose, WorldEdge};
use crate::tool::loop_cautery::{LoopCautery, LoopState, WireLoad};
use crate::tool::scissors::Scissors;

/// The built-in kinds of tool, and tools read from a mesh file.
#[derive(Clone, Debug, PartialEq)]
pub enum ToolKind {
    /// One active edge from the origin along −z, cutting along +x.
    Scalpel(Scalpel),
    /// Two blades about a pivot, opening by the jaw angle (see [`Scissors`]).
    Scissors(Scissors),
    /// A wire loop of N edges with its own dynamics (see [`LoopCautery`]).
    Loop(LoopCautery),
    /// Fixed active edges read from a tool mesh.
    Mesh(Vec<ActiveEdge>),
}

/// A rigid tool: kind, render mesh, pose, and its active edges at t−1 and t.
#[derive(Clone, Debug)]
pub struct Tool {
    kind: ToolKind,
    render_mesh: Option<SurfaceMesh>,
    pose: Option<ToolPose>,
    previous_jaw: f32,
    wire: Option<LoopState>,
    load: WireLoad,
    previous: Vec<WorldEdge>,
    current: Vec<WorldEdge>,
}

impl Tool {
    /// A tool of `kind` with no pose yet.
    pub fn new(kind: ToolKind) -> Self {
        Self {
            kind,
            render_mesh: None,
            pose: None,
            previous_jaw: 0.0,
            wire: None,
            load: WireLoad::default(),
            previous: Vec::new(),
            current: Vec::new(),
        }
    }

    /// A scalpel with a blade of `length`.
    pub fn scalpel(length: f32) -> Self {
        Self::new(ToolKind::Scalpel(Scalpel { length }))
    }

    /// Scissors with the given blades.
    pub fn scissors(s: Scissors) -> Self {
        Self::new(ToolKind::Scissors(s))
    }

    /// A loop cautery with the given wire.
    pub fn loop_cautery(l: LoopCautery) -> Self {
        Self::new(ToolKind::Loop(l))
    }

    /// A tool whose active edges come from a tool mesh ([`crate::tool::read_tool_mesh`]).
    pub fn from_mesh(mesh: SurfaceMesh, edges: Vec<ActiveEdge>) -> Self {
        let mut t = Self::new(ToolKind::Mesh(edges));
        t.render_mesh = Some(mesh);
        t
    }

    /// Attaches a render mesh (tool frame).
    pub fn with_render_mesh(mut self, mesh: SurfaceMesh) -> Self {
        self.render_mesh = Some(mesh);
        self
    }

    /// The kind.
    pub fn kind(&self) -> &ToolKind {
        &self.kind
    }
    /// The render mesh in the tool frame, if any.
    pub fn render_mesh(&self) -> Option<&SurfaceMesh> {
        self.render_mesh.as_ref()
    }
    /// The current pose (none before the first [`Self::set_pose`]).
    pub fn pose(&self) -> Option<ToolPose> {
        self.pose
    }
    /// The wire state of a loop.
    pub fn wire(&self) -> Option<&LoopState> {
        self.wire.as_ref()
    }
    /// Active edges at the previous pose (same length and order as [`Self::current_edges`]).
    pub fn previous_edges(&self) -> &[WorldEdge] {
        &self.previous
    }
    /// Active edges at the current pose.
    pub fn current_edges(&self) -> &[WorldEdge] {
        &self.current
    }

    /// Forgets the previous pose: the next pose starts a new sweep.
    pub fn reacquire(&mut self) {
        self.pose = None;
        self.previous.clear();
        self.current.clear();
        self.wire = None;
        self.load = WireLoad::default();
    }

    /// A loop's wire load, cleared to zero per active edge and measured at the wire as
    /// it is now, for [`Self::feel_contacts`] (`contact.rs`) to sum the contacts into;
    /// `None` for a rigid tool.
    pub(crate) fn reset_wire_load(&mut self) -> Option<&mut WireLoad> {
        let wire = self.wire.as_ref()?;
        let n = self.current.len();
        let load = &mut self.load;
        load.forces.clear();
        load.forces.resize(n, Vec3::ZERO);
        load.stiffnesses.clear();
        load.stiffnesses.resize(n, glam::Mat3::ZERO);
        load.at.clone_from(&wire.positions);
        Some(load)
    }

    /// The tissue load the wire will feel at its next step.
    pub fn wire_load(&self) -> &WireLoad {
        &self.load
    }

    /// Moves the tool to `pose` over `dt` seconds: the edges at the old pose become the
    /// previous edges, a loop's wire takes its dynamics steps, and the new edges are
    /// computed. The first pose gives previous = current (no sweep).
    pub fn set_pose(&mut self, pose: ToolPose, dt: f32) {
        let first = self.pose.is_none();
        let prev_jaw = self.pose.map_or(pose.jaw, |p| p.jaw);
        self.previous_jaw = prev_jaw;
        std::mem::swap(&mut self.previous, &mut self.current);
        self.current.clear();
        self.push_current_edges(&pose, prev_jaw, dt);
        if first || self.previous.len() != self.current.len() {
            self.previous.clone_from(&self.current);
        }
        self.pose = Some(pose);
    }

    /// Appends the active edges at `pose` to `current` (a loop's wire first takes its
    /// dynamics steps over `dt` under the load it felt).
    fn push_current_edges(&mut self, pose: &ToolPose, prev_jaw: f32, dt: f32) {
        match &self.kind {
            ToolKind::Scalpel(s) => self.current.push(scalpel_edge(s, pose)),
            ToolKind::Scissors(s) => s.world_edges(pose, prev_jaw, &mut self.current),
            ToolKind::Loop(l) => {
                let wire = self.wire.get_or_insert_with(|| l.initial_state(pose));
                l.step_wire_loaded(wire, pose, dt, &self.load);
                self.load = WireLoad::default();
                l.world_edges(wire, pose, &mut self.current);
            }
            ToolKind::Mesh(edges) => {
                for e in edges {
                    self.current.push(mesh_edge(e, pose));
                }
            }
        }
    }

    /// Jaw change of the last [`Self::set_pose`] (negative while closing).
    pub fn jaw_rate(&self) -> f32 {
        self.pose.map_or(0.0, |p| p.jaw - self.previous_jaw)
    }
}

/// A scalpel's blade at `pose`: cutting along the tool's +x.
fn scalpel_edge(s: &Scalpel, pose: &ToolPose) -> WorldEdge {
    let (a, b) = s.active_edge(pose.position, pose.orientation);
    WorldEdge {
        a,
        b,
        behaviour: Behaviour::Cut,
        cut_direction: pose.orientation * Vec3::X,
        may_cut: true,
    }
}

/// A tool mesh's active edge `e` at `pose`.
fn mesh_edge(e: &ActiveEdge, pose: &ToolPose) -> WorldEdge {
    WorldEdge {
        a: pose.to_world(e.a),
        b: pose.to_world(e.b),
        behaviour: e.behaviour,
        cut_direction: (pose.orientation * e.cut_direction).normalize_or_zero(),
        may_cut: true,
    }
}
