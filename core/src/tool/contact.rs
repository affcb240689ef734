//! Contact response of one tool against one object: per active edge, cut or push.
//!
//! Each step, every active edge is swept from its pose at t−1 to its pose at t and
//! queried against the object's BVH ([`swept_hits`]). The edge then
//! - **cuts** when its behaviour cuts, the tool allows it (scissors: closing on tissue
//!   between the blades), its motion lies within `allowed_angle` of its cutting
//!   direction, and its contact force has reached the material's `breaking_force` (or it
//!   was already cutting): its hits go to the object's cutter, the nodes it held are let
//!   go, and its contact force is the cutting resistance `breaking_force` against the
//!   motion;
//! - **pushes** otherwise: the nodes of every primitive it hits are displaced along its
//!   motion until they lie `margin` ahead of it (re-queried up to `push_iterations`
//!   times, until it is out of collision); displaced nodes stay held while they are
//!   within `reach` of the edge, and the edge's contact force is the sum of the spring
//!   forces on its held nodes (the reaction of the springs), capped at the breaking
//!   force (the tissue yields there), its stiffness their tangent stiffness.
//!
//! Fixed nodes are never displaced. Volumes go through [`ToolContact::step_volume`]
//! (`contact/volume.rs`): the cut query over the tets, the push over the boundary and
//! the tets an embedded edge sweeps.

use glam::{Mat3, Vec3};

use crate::collision::{Aabb, Bvh, ExcludedFeatures, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits};
use crate::cut::CutHit;
use crate::mesh::DeformableObject;
use crate::tool::edge::WorldEdge;
use crate::tool::model::Tool;

mod bridge;
mod machine;
mod push;
mod volume;
use bridge::start_bridges;
use machine::{ContactGeometry, ContactMachine};
use push::PushWorkspace;
pub use volume::VolumeBvhs;
use volume::VolumeScratch;

/// Parameters of the contact response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParameters {
    /// Half-angle of the allowed cutting range around the cutting direction (radians);
    /// default 45°.
    pub allowed_angle: f32,
    /// How far ahead of a pushing edge displaced nodes are put (mesh units); default
    /// 0.1 % of the mean edge length ([`Self::for_object`]).
    pub margin: f32,
    /// A held node farther than this from its edge is let go (mesh units); default 75 %
    /// of the mean edge length.
    pub reach: f32,
    /// Re-queries per push until out of collision; default 6.
    pub push_iterations: usize,
}

impl Default for ContactParameters {
    fn default() -> Self {
        Self {
            allowed_angle: std::f32::consts::FRAC_PI_4,
            margin: 1e-3,
            reach: 0.05,
            push_iterations: 6,
        }
    }
}

impl ContactParameters {
    /// Defaults scaled to the mean rest edge length of `obj`.
    pub fn for_object(obj: &DeformableObject) -> Self {
        let r = obj.nodes().rest_positions();
        let e = obj.topology().edges();
        let mean = e
            .iter()
            .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length())
            .sum::<f32>()
            / e.len().max(1) as f32;
        let mean = if mean > 0.0 && mean.is_finite() { mean } else { 1.0 };
        Self {
            margin: 1e-3 * mean,
            reach: 0.75 * mean,
            ..Self::default()
        }
    }
}

/// What an active edge is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EdgeMode {
    /// Not in contact.
    #[default]
    Free,
    /// Pushing (holding displaced nodes).
    Push,
    /// Cutting.
    Cut,
}

/// The contact state of one active edge (the state of the [`ContactMachine`]).
#[derive(Clone, Debug, Default)]
struct EdgeState {
    /// What it did in the last step.
    mode: EdgeMode,
    /// The nodes it holds (pushed, and within `reach`).
    held: Vec<u32>,
    /// The direction it pushes along: its last nonzero direction of motion.
    push_dir: Vec3,
    /// What the tissue exerts on it.
    force: Vec3,
    /// Magnitude of the spring reaction before the cap at the breaking force.
    reaction: f32,
    /// d `force` / d edge displacement.
    stiffness: Mat3,
    /// Query scratch of its sweeps against the triangles.
    query: SweptQueryWorkspace,
}

/// One active edge's motion over a step: the edge at t−1 and at t, its sweep, and the
/// unit direction of its midpoint's motion (zero when it did not move).
#[derive(Clone, Copy, Debug)]
struct EdgeMotion {
    /// Index of the active edge.
    i: usize,
    /// The edge at t−1.
    e0: WorldEdge,
    /// The edge at t.
    e1: WorldEdge,
    /// Its sweep from t−1 to t.
    sweep: SweptEdge,
    /// Unit direction of its midpoint's motion.
    dir: Vec3,
}

impl EdgeMotion {
    /// Edge `i`'s motion from `e0` to `e1`.
    #[inline]
    fn new(i: usize, e0: WorldEdge, e1: WorldEdge) -> Self {
        let motion = e1.midpoint() - e0.midpoint();
        Self {
            i,
            e0,
            e1,
            sweep: SweptEdge::new(e0.a, e0.b, e1.a, e1.b),
            dir: motion.normalize_or_zero(),
        }
    }

    /// Whether the edge moved.
    #[inline]
    fn moves(&self) -> bool {
        self.dir != Vec3::ZERO
    }
}

/// What one [`ToolContact::step`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ContactStep {
    /// Edges cutting this step.
    pub cutting_edges: usize,
    /// Edges pushing this step.
    pub pushing_edges: usize,
    /// Node displacements applied by pushes.
    pub displaced: usize,
    /// Hits handed to the cutter.
    pub cut_hits: usize,
    /// Push iterations that ended still in collision (a fixed node in the way, or the
    /// iteration cap).
    pub unresolved: usize,
}

/// The contact state of one tool against one object (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct ToolContact {
    /// Per active edge, its state.
    edges: Vec<EdgeState>,
    /// Scratch of the pushes.
    push: PushWorkspace,
    /// Scratch of the tet queries.
    volume: VolumeScratch,
}

impl ToolContact {
    /// No contact yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A contact that refits the whole BVH at every push iteration, the reference that
    /// the per-node refit must reproduce bit for bit.
    #[cfg(test)]
    pub(crate) fn with_full_refit() -> Self {
        let mut contact = Self::default();
        contact.push.full_refit = true;
        contact
    }

    /// Mode of active edge `i` after the last step.
    pub fn mode(&self, i: usize) -> EdgeMode {
        self.edges.get(i).map_or(EdgeMode::Free, |e| e.mode)
    }
    /// Nodes held by active edge `i`.
    pub fn held(&self, i: usize) -> &[u32] {
        self.edges.get(i).map_or(&[], |e| &e.held)
    }
    /// Contact force of active edge `i` (what the tissue exerts on it).
    pub fn edge_force(&self, i: usize) -> Vec3 {
        self.edges.get(i).map_or(Vec3::ZERO, |e| e.force)
    }
    /// Contact stiffness of active edge `i` (d force / d edge displacement; zero while
    /// cutting or free).
    pub fn edge_stiffness(&self, i: usize) -> Mat3 {
        self.edges.get(i).map_or(Mat3::ZERO, |e| e.stiffness)
    }

    /// The sum of the contact forces and stiffnesses of the edges in contact, how many
    /// edges are in contact, and whether any cuts (to average over several objects).
    pub fn contact_sum(&self) -> (Vec3, Mat3, usize, bool) {
        let (mut f, mut k, mut n, mut cutting) = (Vec3::ZERO, Mat3::ZERO, 0, false);
        for e in &self.edges {
            if e.mode != EdgeMode::Free {
                n += 1;
                f += e.force;
                k += e.stiffness;
                cutting |= e.mode == EdgeMode::Cut;
            }
        }
        (f, k, n, cutting)
    }

    /// The average of the contact forces of the edges in contact and of their contact
    /// stiffnesses (the paper's single resultant force), and whether any edge cuts;
    /// `None` when no edge touches.
    pub fn averaged(&self) -> Option<(Vec3, Mat3, bool)> {
        let (f, k, n, cutting) = self.contact_sum();
        (n > 0).then(|| (f / n as f32, k * (1.0 / n as f32), cutting))
    }

    /// Lets go of everything (the tool was withdrawn).
    pub fn release(&mut self) {
        for e in &mut self.edges {
            e.mode = EdgeMode::Free;
            e.held.clear();
            e.force = Vec3::ZERO;
            e.reaction = 0.0;
            e.stiffness = Mat3::ZERO;
        }
    }

    /// One step of `tool` (its edges at t−1 and t) against `obj`: pushes, and appends
    /// the hits to cut (with the swept-surface normal of each) to `cut`. `bvh` holds
    /// `obj`'s triangles, fitted to `obj`'s current positions (a refit after anything
    /// else moved its nodes), and is refitted after pushes to the nodes they moved
    /// ([`Bvh::refit_nodes`]). Each edge pushes or cuts as the module docs say.
    pub fn step(
        &mut self,
        tool: &Tool,
        obj: &mut DeformableObject,
        bvh: &mut Bvh<Aabb>,
        excluded: &ExcludedFeatures,
        params: &ContactParameters,
        cut: SurfaceCutOutput<'_>,
    ) -> ContactStep {
        self.edges
            .resize_with(tool.current_edges().len(), EdgeState::default);
        let mut surface = SurfaceContact {
            bvh,
            excluded,
            params,
            push: &mut self.push,
            cut,
        };
        ContactMachine::new::<SurfaceContact<'_>>(tool, obj, params, &self.edges).step(
            &mut self.edges,
            obj,
            &mut surface,
        )
    }
}

/// Where a surface contact step hands its cut: the hits for the object's cutter and, per
/// hit, the normal of the surface the edge swept (zero for the end and bridge points);
/// parallel columns, appended to.
#[derive(Debug)]
pub struct SurfaceCutOutput<'a> {
    /// The hits to cut.
    pub hits: &'a mut Vec<CutHit>,
    /// The swept-surface normal of each hit.
    pub normals: &'a mut Vec<Vec3>,
}

/// The surface side of the [`ContactMachine`]: the object's triangles are what the
/// edges touch, push and cut.
struct SurfaceContact<'a> {
    bvh: &'a mut Bvh<Aabb>,
    excluded: &'a ExcludedFeatures,
    params: &'a ContactParameters,
    push: &'a mut PushWorkspace,
    cut: SurfaceCutOutput<'a>,
}

impl ContactGeometry for SurfaceContact<'_> {
    const WIRE_CUTS_TOGETHER: bool = true;

    fn probe(&mut self, obj: &DeformableObject, state: &mut EdgeState, m: &EdgeMotion) {
        swept_hits(
            self.bvh,
            obj.nodes().positions(),
            obj.triangles(),
            self.excluded,
            &m.sweep,
            &mut state.query,
            &mut self.push.hits,
        );
    }

    fn in_contact(&self) -> bool {
        !self.push.hits.is_empty()
    }

    fn any_hit_node(&self, obj: &DeformableObject, f: impl Fn(u32) -> bool) -> bool {
        self.push
            .hits
            .iter()
            .any(|h| obj.triangles().get(h.primitive() as usize).iter().any(|&n| f(n)))
    }

    fn hand_to_cutter(&mut self, obj: &DeformableObject, m: &EdgeMotion, mode_before: EdgeMode) -> usize {
        let starts = mode_before != EdgeMode::Cut;
        let hits = &self.push.hits;
        let n = sweep_normal(&m.e0, &m.e1);
        self.cut.hits.extend(hits.iter().map(CutHit::from));
        self.cut.normals.extend(std::iter::repeat_n(n, hits.len()));
        self.hand_end_pierces(obj, m, starts);
        if starts {
            let before = self.cut.hits.len();
            start_bridges(self.bvh, obj, self.excluded, m.e0.a, m.e0.b, self.cut.hits);
            self.cut
                .normals
                .extend(std::iter::repeat_n(Vec3::ZERO, self.cut.hits.len() - before));
        }
        self.push.hits.len()
    }

    fn push(
        &mut self,
        obj: &mut DeformableObject,
        state: &mut EdgeState,
        m: &EdgeMotion,
        out: &mut ContactStep,
    ) -> bool {
        let (displaced, unresolved) =
            self.push
                .push_edge(state, m, obj, (&mut *self.bvh, self.excluded), self.params);
        out.displaced += displaced;
        out.unresolved += unresolved as usize;
        unresolved
    }

    fn cut_stuck(&mut self, _obj: &DeformableObject, _m: &EdgeMotion) -> Option<usize> {
        None
    }

    fn released(&mut self, _edge: usize) {}
}

impl SurfaceContact<'_> {
    /// Where the cut curve begins or ends inside a face the edge does not pierce at t:
    /// its end nodes' paths, and its position at t−1 if it starts cutting now (`starts`).
    fn hand_end_pierces(&mut self, obj: &DeformableObject, m: &EdgeMotion, starts: bool) {
        let mut ends = Vec::new();
        crate::collision::node_path::sweep_end_pierces(
            self.bvh,
            obj.nodes().positions(),
            obj.triangles(),
            crate::collision::node_path::SweepBoundary {
                e0: (m.e0.a, m.e0.b),
                e1: (m.e1.a, m.e1.b),
                start_edge: starts,
            },
            &mut Vec::new(),
            &mut ends,
        );
        let hits = &self.push.hits;
        ends.retain(|p| {
            !hits
                .iter()
                .any(|h| matches!(h, SweptHit::Face { primitive, .. } if *primitive == p.triangle))
        });
        self.cut.hits.extend(ends.iter().map(CutHit::from));
        self.cut
            .normals
            .extend(std::iter::repeat_n(Vec3::ZERO, ends.len()));
    }
}

/// Normal of the surface an edge swept between two instants.
fn sweep_normal(e0: &WorldEdge, e1: &WorldEdge) -> Vec3 {
    ((e0.b - e0.a) + (e1.b - e1.a))
        .cross((e1.a - e0.a) + (e1.b - e0.b))
        .normalize_or_zero()
}

impl Tool {
    /// The tissue pushes back on a loop's wire: sums what the tissue exerts on each
    /// active edge over `contacts` (this tool's contact with each object, after the
    /// step), which the wire feels in its next [`Self::set_pose`]. Rigid tools ignore it
    /// (their pose is imposed).
    pub fn feel_contacts<'a>(&mut self, contacts: impl IntoIterator<Item = &'a ToolContact>) {
        let Some(load) = self.reset_wire_load() else {
            return;
        };
        let n = load.forces.len();
        for c in contacts {
            for i in 0..n {
                if c.mode(i) != EdgeMode::Free {
                    load.forces[i] += c.edge_force(i);
                    load.stiffnesses[i] += c.edge_stiffness(i);
                }
            }
        }
    }
}

#[cfg(test)]
mod refit_tests;

#[cfg(test)]
mod bridge_tests;
