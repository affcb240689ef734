//! The push/cut state machine of an active edge, one for surfaces and volumes: the
//! states and transitions are [`ContactMachine`]'s, the geometry (what a sweep hits, how
//! a push moves nodes, what a cut hands on) a [`ContactGeometry`].

use glam::Mat3;

use super::push::spring_reaction;
use super::{ContactParameters, ContactStep, EdgeMode, EdgeMotion, EdgeState};
use crate::mesh::DeformableObject;
use crate::tool::model::{Tool, ToolKind};

/// What the [`ContactMachine`] runs against: a surface's triangles (`contact.rs`) or a
/// volume's tets and boundary (`volume.rs`). Per edge and step the machine calls
/// [`Self::probe`] first, then exactly one of [`Self::hand_to_cutter`] or [`Self::push`]
/// (or neither, standing off), and after a push maybe [`Self::cut_stuck`] or
/// [`Self::released`].
pub(super) trait ContactGeometry {
    /// Whether a loop's wire cuts as one (surface: yes; volume: no, each of its edges
    /// decides alone). See [`ContactMachine`].
    const WIRE_CUTS_TOGETHER: bool;

    /// Finds what `m`'s sweep hits (the hits the decision reads and a cut hands on).
    fn probe(&mut self, obj: &DeformableObject, state: &mut EdgeState, m: &EdgeMotion);

    /// Whether the last probe (or re-query) hit anything.
    fn in_contact(&self) -> bool;

    /// Whether any node of a primitive the last probe hit satisfies `f`.
    fn any_hit_node(&self, obj: &DeformableObject, f: impl Fn(u32) -> bool) -> bool;

    /// Hands the edge's hits to the cutter (the edge was in `mode_before`); returns how
    /// many sweep hits it handed (the step's `cut_hits`).
    fn hand_to_cutter(&mut self, obj: &DeformableObject, m: &EdgeMotion, mode_before: EdgeMode) -> usize;

    /// Pushes what the edge hits along `state.push_dir`, holding the nodes it moved and
    /// letting go of those out of reach, and counts the displacements and the
    /// unresolved pushes into `out`; returns whether it is still in collision.
    fn push(
        &mut self,
        obj: &mut DeformableObject,
        state: &mut EdgeState,
        m: &EdgeMotion,
        out: &mut ContactStep,
    ) -> bool;

    /// A push stuck in collision while the edge may cut and its reaction has reached the
    /// breaking force: hands what it is still in collision with to the cutter and returns
    /// how many hits (`None`: the edge keeps pushing). A volume cuts them (no later sweep
    /// would cross those tet edges again); a surface never does (the faces it is stuck
    /// on are in its way again next step).
    fn cut_stuck(&mut self, obj: &DeformableObject, m: &EdgeMotion) -> Option<usize>;

    /// Edge `edge` was let go of everything after a push (it turns free).
    fn released(&mut self, edge: usize);
}

/// The contact state machine of a tool's active edges against one object, the same for
/// a surface and a volume; the geometry is a [`ContactGeometry`].
///
/// # States ([`EdgeMode`], kept per edge in its [`EdgeState`])
/// - `Free`: not in contact, holds nothing, no force.
/// - `Push`: holds displaced nodes; its force is their spring reaction capped at the
///   breaking force (the uncapped magnitude kept in `reaction`), its stiffness their
///   tangent stiffness, scaled down with the force.
/// - `Cut`: its hits go to the cutter; holds nothing; its force is the breaking force
///   against its motion (kept while it pauses), its stiffness zero.
///
/// # Inputs of one step, from the state before it
/// - *in contact*: the probe hit something.
/// - *gate*: the edge may cut: its behaviour cuts, the tool allows it (`may_cut`; the
///   scissors cut only tissue between the blades, or once they meet), and it moves
///   within `allowed_angle` of its cutting direction, or, on a closing wire, at all.
/// - *strong*: it was cutting, or its reaction reached the breaking force, or (a loop's
///   wire, where [`ContactGeometry::WIRE_CUTS_TOGETHER`]) any edge of the wire was
///   cutting or had reached it.
/// - *paused*: it was cutting and did not move.
///
/// # Transitions (the first that applies)
/// 1. (*gate* ∧ *strong* ∨ *paused*) ∧ *in contact* → `Cut`: the hits go to the cutter.
/// 2. *gate* ∧ *strong* ∧ it holds nodes → `Push` without pushing (stand-off): the held
///    tissue lies just ahead, and the edge reaches it and cuts it next step.
/// 3. Otherwise it pushes, then: still in collision ∧ *gate* ∧ reaction ≥ breaking
///    force ∧ the geometry cuts when stuck ([`ContactGeometry::cut_stuck`]: volumes) →
///    `Cut`; it holds nodes → `Push`; else → `Free`.
///
/// A loop's wire is one cutting wire (where the geometry says so): once one edge may
/// cut, every edge does, or the edges still pushing pass through the tissue at the wire
/// nodes (a pushed node behind an edge's earlier position is not pushed) and leave it
/// uncut. And once it cuts and closes as a whole (the sum over its edges of their motion
/// along their cutting directions is positive), each edge cuts whichever way the
/// wire's dynamics move it: under the tissue's load a wire edge drifts sideways, or
/// backs off by a hair, while its neighbours advance (the loop tilted 3°: midpoint
/// motions 2e-5–3e-4 at 50°–130° from inwards); judged alone it would drop back to
/// pushing, and a pushing edge passes through the tissue behind its earlier position
/// uncut, leaving a bridge.
pub(super) struct ContactMachine<'a> {
    tool: &'a Tool,
    /// The object's breaking force.
    breaking: f32,
    /// Cosine of `allowed_angle`.
    cos_allowed: f32,
    /// A loop's wire cuts as one this step.
    together: bool,
    /// ... and closes as a whole: its edges cut whichever way they move.
    closing: bool,
}

/// The first transition that applies to an edge this step, before any push.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Transition {
    /// Hand the hits to the cutter (→ `Cut`).
    Cut,
    /// Ready to cut with held tissue just ahead: stop pushing it (→ `Push`).
    StandOff,
    /// Push what it hits (→ `Push`, `Free`, or `Cut` when stuck).
    Push,
}

/// The inputs of the transitions that depend on the edge (see [`ContactMachine`]).
#[derive(Clone, Copy, Debug)]
struct Readiness {
    gate: bool,
    strong: bool,
    paused: bool,
}

impl Transition {
    /// The transition function.
    #[inline]
    fn decide(r: Readiness, in_contact: bool, holds: bool) -> Self {
        if (r.gate && r.strong || r.paused) && in_contact {
            Transition::Cut
        } else if r.gate && r.strong && holds {
            Transition::StandOff
        } else {
            Transition::Push
        }
    }
}

impl<'a> ContactMachine<'a> {
    /// The machine for one step of `tool` against `obj`, its edges in `edges` (resized
    /// to the tool's active edges) as the last step left them.
    pub(super) fn new<G: ContactGeometry>(
        tool: &'a Tool,
        obj: &DeformableObject,
        params: &ContactParameters,
        edges: &[EdgeState],
    ) -> Self {
        let breaking = obj.material().breaking_force;
        let together = G::WIRE_CUTS_TOGETHER
            && matches!(tool.kind(), ToolKind::Loop(_))
            && edges
                .iter()
                .any(|e| e.mode == EdgeMode::Cut || e.reaction >= breaking);
        let closing = together && wire_closes(tool);
        Self {
            tool,
            breaking,
            cos_allowed: params.allowed_angle.cos(),
            together,
            closing,
        }
    }

    /// Steps every active edge, in order; returns what they did.
    pub(super) fn step<G: ContactGeometry>(
        &self,
        edges: &mut [EdgeState],
        obj: &mut DeformableObject,
        geometry: &mut G,
    ) -> ContactStep {
        let (prev, cur) = (self.tool.previous_edges(), self.tool.current_edges());
        let mut out = ContactStep::default();
        for i in 0..cur.len() {
            let m = EdgeMotion::new(i, prev[i], cur[i]);
            self.step_edge(&mut edges[i], obj, geometry, &m, &mut out);
        }
        out
    }

    /// One edge's step: probe, decide, and cut, stand off or push.
    fn step_edge<G: ContactGeometry>(
        &self,
        state: &mut EdgeState,
        obj: &mut DeformableObject,
        geometry: &mut G,
        m: &EdgeMotion,
        out: &mut ContactStep,
    ) {
        geometry.probe(obj, state, m);
        let r = self.readiness(state, obj, geometry, m);
        match Transition::decide(r, geometry.in_contact(), !state.held.is_empty()) {
            Transition::Cut => {
                let n = geometry.hand_to_cutter(obj, m, state.mode);
                self.enter_cut(state, m, n, out);
            }
            Transition::StandOff => {
                spring_reaction(state, obj);
                state.mode = EdgeMode::Push;
                out.pushing_edges += 1;
            }
            Transition::Push => self.push(state, obj, geometry, m, r.gate, out),
        }
    }

    /// The edge-dependent inputs of the transitions.
    fn readiness<G: ContactGeometry>(
        &self,
        state: &EdgeState,
        obj: &DeformableObject,
        geometry: &G,
        m: &EdgeMotion,
    ) -> Readiness {
        let e1 = &m.e1;
        let along = m.moves() && m.dir.dot(e1.cut_direction) >= self.cos_allowed;
        let along = along || (self.closing && m.moves());
        let gate = e1.behaviour.cuts() && e1.may_cut && along && self.tool_gate(m.i, obj, state, geometry);
        Readiness {
            gate,
            strong: self.together || state.mode == EdgeMode::Cut || state.reaction >= self.breaking,
            paused: state.mode == EdgeMode::Cut && !m.moves(),
        }
    }

    /// Tool-specific condition for cutting: scissors cut only on tissue between the
    /// blades (a held node or a node of a hit primitive: straddling), or once the blades
    /// meet (pinching); other tools always may.
    fn tool_gate<G: ContactGeometry>(
        &self,
        edge: usize,
        obj: &DeformableObject,
        state: &EdgeState,
        geometry: &G,
    ) -> bool {
        let ToolKind::Scissors(s) = self.tool.kind() else {
            return true;
        };
        let Some(pose) = self.tool.pose() else {
            return false;
        };
        if edge != 0 {
            return false;
        }
        if pose.jaw <= s.jaw_meet {
            return true;
        }
        let inv = pose.orientation.inverse();
        let x = obj.nodes().positions();
        let between = |n: u32| s.local_between(inv * (x[n as usize] - pose.position), pose.jaw);
        state.held.iter().any(|&n| between(n)) || geometry.any_hit_node(obj, between)
    }

    /// The edge pushes (transition 3), then cuts if stuck, else holds or turns free.
    fn push<G: ContactGeometry>(
        &self,
        state: &mut EdgeState,
        obj: &mut DeformableObject,
        geometry: &mut G,
        m: &EdgeMotion,
        gate: bool,
        out: &mut ContactStep,
    ) {
        if m.moves() {
            state.push_dir = m.dir;
        }
        let unresolved = geometry.push(obj, state, m, out);
        spring_reaction(state, obj);
        if unresolved
            && gate
            && state.reaction >= self.breaking
            && let Some(n) = geometry.cut_stuck(obj, m)
        {
            self.enter_cut(state, m, n, out);
            return;
        }
        state.mode = if state.held.is_empty() {
            geometry.released(m.i);
            EdgeMode::Free
        } else {
            out.pushing_edges += 1;
            EdgeMode::Push
        };
    }

    /// The edge cuts, having handed `hits` hits to the cutter: it lets go of what it
    /// held; its contact force is the breaking force against its motion (kept while it
    /// pauses), its stiffness zero.
    fn enter_cut(&self, state: &mut EdgeState, m: &EdgeMotion, hits: usize, out: &mut ContactStep) {
        state.mode = EdgeMode::Cut;
        state.held.clear();
        if m.moves() {
            state.force = -m.dir * self.breaking;
        }
        state.stiffness = Mat3::ZERO;
        out.cutting_edges += 1;
        out.cut_hits += hits;
    }
}

/// Whether a tool's wire closes as a whole this step: the sum over its edges of their
/// midpoint motion along their cutting directions is positive.
fn wire_closes(tool: &Tool) -> bool {
    let (prev, cur) = (tool.previous_edges(), tool.current_edges());
    cur.iter()
        .zip(prev)
        .map(|(e1, e0)| (e1.midpoint() - e0.midpoint()).dot(e1.cut_direction))
        .sum::<f32>()
        > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(gate: bool, strong: bool, paused: bool) -> Readiness {
        Readiness { gate, strong, paused }
    }

    #[test]
    fn an_edge_cuts_only_what_it_touches_when_ready_or_paused_in_a_cut() {
        assert_eq!(
            Transition::decide(r(true, true, false), true, true),
            Transition::Cut
        );
        assert_eq!(
            Transition::decide(r(false, false, true), true, false),
            Transition::Cut
        );
        assert_eq!(
            Transition::decide(r(true, false, false), true, true),
            Transition::Push
        );
        assert_eq!(
            Transition::decide(r(false, true, false), true, false),
            Transition::Push
        );
    }

    #[test]
    fn a_ready_edge_out_of_contact_stands_off_while_it_holds_nodes() {
        assert_eq!(
            Transition::decide(r(true, true, false), false, true),
            Transition::StandOff
        );
        assert_eq!(
            Transition::decide(r(true, true, false), false, false),
            Transition::Push
        );
        assert_eq!(
            Transition::decide(r(false, false, true), false, true),
            Transition::Push
        );
    }
}
