//! Contact response against a tetrahedral volume: the cut query runs over the tets, the
//! push over the boundary triangles and, for an edge inside the tissue, over the tets.
//!
//! Per active edge and step, [`ToolContact::step_volume`] sweeps the edge against the
//! tet BVH (skipping the volume cutter's excluded features). Tet hits decide contact the
//! way triangle hits do for a surface (the same state machine, `machine.rs`): an edge
//! allowed to cut (direction, breaking force, the tool's own gate) with tet hits hands
//! them to the volume cutter; any other edge pushes the boundary triangles it sweeps
//! (`obj.triangles()` holds a volume's boundary) with the surface's push
//! (`push.rs`), then the tet edges its sweep crosses (the hits the cutter would get): an
//! edge embedded in the tissue (it has cut in, or was pushed in) meets no boundary as it
//! moves sideways, and would otherwise pass through the tets without cutting and without
//! force. Each crossed tet edge is translated along the motion until its crossing lies
//! `margin` ahead of the edge, re-queried until out of collision; the moved nodes ahead
//! of the edge are held. Its contact force and stiffness are the spring reaction on the
//! nodes it holds, capped at the breaking force as for a surface. A boundary triangle
//! edge is a tet edge, so an edge that touches the boundary always has tet hits.
//!
//! A push that cannot get the edge out of collision (a fixed node in the way) while the
//! edge may cut and its reaction has reached the breaking force cuts in the same step
//! what it is still in collision with: the edge has swept those tet edges, and no later
//! sweep would cross them again (their crossings would be lost, and the cut would leave
//! a bridge of uncut tets at the entry). And from the step an edge turns from pushing to
//! cutting until it has moved `reach` further, its tet query sweeps from where the push
//! began, so that the tet edges it crossed while pushing, and the pushed nodes that slip
//! back behind it as they relax, are cut too. A loop's wire does not cut as one here:
//! each of its edges decides alone.

use glam::Vec3;

use super::machine::{ContactGeometry, ContactMachine};
use super::push::{PushWorkspace, distance_to_segment, shadow_point};
use super::{ContactParameters, ContactStep, EdgeMode, EdgeMotion, EdgeState, ToolContact};
use crate::collision::node_path::{SweepBoundary, TetEndPierce, sweep_end_pierces_tets};
use crate::collision::{Aabb, Bvh, ExcludedFeatures, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits};
use crate::mesh::geometry::TET_EDGES;
use crate::mesh::{DeformableObject, TetSet};
use crate::tool::edge::WorldEdge;
use crate::tool::model::Tool;

/// The two BVHs of a volume, both fitted to its current positions: its boundary
/// triangles (`obj.triangles()`) and its tets.
#[derive(Debug)]
pub struct VolumeBvhs<'a> {
    /// The boundary triangles' BVH.
    pub boundary: &'a mut Bvh<Aabb>,
    /// The tets' BVH.
    pub tets: &'a mut Bvh<Aabb>,
}

/// Scratch of the tet queries: one workspace per active edge, the hits, and where each
/// edge's push began (for the catch-up sweep when it turns to cutting).
#[derive(Clone, Debug, Default)]
pub(super) struct VolumeScratch {
    queries: Vec<SweptQueryWorkspace>,
    hits: Vec<SweptHit>,
    none: ExcludedFeatures,
    /// The edge at the start of its current push (none while free, and once caught up).
    push_from: Vec<Option<WorldEdge>>,
    /// Distance from `push_from` (midpoints) up to which cutting steps sweep from there.
    catch_up_to: Vec<f32>,
    /// Per node to displace by an embedded push, how far along the motion.
    shift: Vec<(u32, f32)>,
    /// Where the cutting edges' boundaries crossed tet faces this step (see
    /// [`ToolContact::volume_end_pierces`]), and query scratch.
    ends: Vec<TetEndPierce>,
    candidates: Vec<u32>,
}

impl VolumeScratch {
    /// Sizes the per-edge columns for `n` active edges and forgets the last step's ends.
    fn start_step(&mut self, n: usize) {
        self.queries.resize_with(n, SweptQueryWorkspace::default);
        self.push_from.resize(n, None);
        self.catch_up_to.resize(n, 0.0);
        self.ends.clear();
    }

    /// The tet hits of edge `i` swept by `sweep`.
    fn query(
        &mut self,
        i: usize,
        tets: &Bvh<Aabb>,
        obj: &DeformableObject,
        excluded: &ExcludedFeatures,
        sweep: &SweptEdge,
    ) {
        match obj.tets() {
            Some(set) => swept_hits(
                tets,
                obj.nodes().positions(),
                set,
                excluded,
                sweep,
                &mut self.queries[i],
                &mut self.hits,
            ),
            None => self.hits.clear(),
        }
    }

    /// Edge `i` cuts this step, ending at `e1`, after being in `mode_before`: the sweep
    /// to re-query from where its push began, while it is catching up. It catches up
    /// from the step it turns from pushing to cutting until it has moved `reach` past
    /// that point: the nodes it pushed, let go, relax over several steps and may slip
    /// back behind it meanwhile (no step's own sweep would cross their edges then).
    fn catch_up_sweep(
        &mut self,
        i: usize,
        mode_before: EdgeMode,
        e1: &WorldEdge,
        reach: f32,
    ) -> Option<SweptEdge> {
        let from = self.push_from[i]?;
        let d = (e1.midpoint() - from.midpoint()).length();
        if mode_before == EdgeMode::Push {
            self.catch_up_to[i] = d + reach;
        }
        if d > self.catch_up_to[i] {
            self.push_from[i] = None;
            return None;
        }
        Some(SweptEdge::new(from.a, from.b, e1.a, e1.b))
    }
}

impl ToolContact {
    /// Where the boundaries of the edges that cut in the last [`Self::step_volume`]
    /// crossed tet faces (their end nodes' paths, and their start for an edge that began
    /// cutting), for [`crate::cut::VolumeCutter::step_with_ends`].
    pub fn volume_end_pierces(&self) -> &[TetEndPierce] {
        &self.volume.ends
    }

    /// One step of `tool` (its edges at t−1 and t) against the volume `obj`: pushes its
    /// boundary, and appends the tet hits to cut to `cut_hits` (for the object's
    /// [`crate::cut::VolumeCutter`]). `bvhs` are `obj`'s boundary and tet BVHs, both
    /// fitted to `obj`'s current positions; both are refitted after pushes to the nodes
    /// they moved ([`Bvh::refit_nodes`]). `tet_excluded` is the volume cutter's
    /// [`crate::cut::VolumeCutter::excluded`]. Nothing happens for a surface.
    ///
    /// From the step an edge turns from pushing to cutting until it has moved
    /// `params.reach` further, its tet query sweeps from where the push began: the tet
    /// edges it crossed while pushing were not cut then, and the pushed nodes, let go,
    /// may slip back behind it. A pushing edge inside the tissue pushes the tet edges
    /// it sweeps (see the module docs), so it never passes a tet unresisted.
    pub fn step_volume(
        &mut self,
        tool: &Tool,
        obj: &mut DeformableObject,
        bvhs: VolumeBvhs<'_>,
        tet_excluded: &ExcludedFeatures,
        params: &ContactParameters,
        cut_hits: &mut Vec<SweptHit>,
    ) -> ContactStep {
        let n = tool.current_edges().len();
        self.edges.resize_with(n, EdgeState::default);
        self.volume.start_step(n);
        if obj.tets().is_none() {
            return ContactStep::default();
        }
        let mut volume = VolumeContact {
            bvhs,
            tet_excluded,
            params,
            scratch: &mut self.volume,
            push: &mut self.push,
            cut_hits,
        };
        ContactMachine::new::<VolumeContact<'_>>(tool, obj, params, &self.edges).step(
            &mut self.edges,
            obj,
            &mut volume,
        )
    }
}

/// The volume side of the [`ContactMachine`]: tet hits decide and are cut; the boundary
/// triangles and, inside the tissue, the tet edges are pushed.
struct VolumeContact<'a> {
    bvhs: VolumeBvhs<'a>,
    tet_excluded: &'a ExcludedFeatures,
    params: &'a ContactParameters,
    scratch: &'a mut VolumeScratch,
    push: &'a mut PushWorkspace,
    cut_hits: &'a mut Vec<SweptHit>,
}

impl ContactGeometry for VolumeContact<'_> {
    const WIRE_CUTS_TOGETHER: bool = false;

    fn probe(&mut self, obj: &DeformableObject, _state: &mut EdgeState, m: &EdgeMotion) {
        self.scratch
            .query(m.i, self.bvhs.tets, obj, self.tet_excluded, &m.sweep);
    }

    fn in_contact(&self) -> bool {
        !self.scratch.hits.is_empty()
    }

    fn any_hit_node(&self, obj: &DeformableObject, f: impl Fn(u32) -> bool) -> bool {
        obj.tets().is_some_and(|tets| {
            self.scratch
                .hits
                .iter()
                .any(|h| tets.get(h.primitive() as usize).iter().any(|&n| f(n)))
        })
    }

    fn hand_to_cutter(&mut self, obj: &DeformableObject, m: &EdgeMotion, mode_before: EdgeMode) -> usize {
        let starts = mode_before != EdgeMode::Cut;
        let mut from = (m.e0.a, m.e0.b);
        if let Some(long) = self
            .scratch
            .catch_up_sweep(m.i, mode_before, &m.e1, self.params.reach)
        {
            self.scratch
                .query(m.i, self.bvhs.tets, obj, self.tet_excluded, &long);
            from = (long.a0, long.b0);
        }
        // Where the sweep's boundary (its end nodes' paths, and its start when the edge
        // starts cutting) crosses tet faces: the cutter's end points.
        if let Some(tet_set) = obj.tets() {
            let v = &mut *self.scratch;
            sweep_end_pierces_tets(
                self.bvhs.tets,
                obj.nodes().positions(),
                tet_set,
                self.tet_excluded,
                SweepBoundary {
                    e0: from,
                    e1: (m.e1.a, m.e1.b),
                    start_edge: starts,
                },
                &mut v.candidates,
                &mut v.ends,
            );
        }
        self.cut_hits.extend_from_slice(&self.scratch.hits);
        self.scratch.hits.len()
    }

    fn push(
        &mut self,
        obj: &mut DeformableObject,
        state: &mut EdgeState,
        m: &EdgeMotion,
        out: &mut ContactStep,
    ) -> bool {
        let (displaced, unresolved) = self.push_boundary(obj, state, m);
        out.displaced += displaced;
        out.unresolved += unresolved as usize;
        // An edge embedded in the tissue meets no boundary: push the tet edges its
        // sweep crosses (the hits the cutter would get) out of the sweep.
        let (embedded, stuck) = self.push_embedded(obj, state, m);
        out.displaced += embedded;
        out.unresolved += (stuck && !unresolved) as usize;
        if displaced + embedded > 0 || !state.held.is_empty() {
            self.scratch.push_from[m.i].get_or_insert(m.e0);
        }
        unresolved || stuck
    }

    fn cut_stuck(&mut self, obj: &DeformableObject, m: &EdgeMotion) -> Option<usize> {
        // Stuck on what it cannot push (a fixed node), hard enough to cut: cut what it is
        // still in collision with now (no later sweep crosses it again), and catch up
        // next step on what the push left just ahead.
        if let Some(long) = self
            .scratch
            .catch_up_sweep(m.i, EdgeMode::Push, &m.e1, self.params.reach)
        {
            self.scratch
                .query(m.i, self.bvhs.tets, obj, self.tet_excluded, &long);
        }
        if self.scratch.hits.is_empty() {
            return None;
        }
        self.cut_hits.extend_from_slice(&self.scratch.hits);
        Some(self.scratch.hits.len())
    }

    fn released(&mut self, edge: usize) {
        self.scratch.push_from[edge] = None;
    }
}

impl VolumeContact<'_> {
    /// The surface's push against the boundary triangles the edge sweeps (no feature
    /// excluded), then the tets refitted to the nodes it moved; returns (displacements,
    /// still in collision).
    fn push_boundary(
        &mut self,
        obj: &mut DeformableObject,
        state: &mut EdgeState,
        m: &EdgeMotion,
    ) -> (usize, bool) {
        swept_hits(
            self.bvhs.boundary,
            obj.nodes().positions(),
            obj.triangles(),
            &self.scratch.none,
            &m.sweep,
            &mut state.query,
            &mut self.push.hits,
        );
        let (displaced, unresolved) = self.push.push_edge(
            state,
            m,
            obj,
            (&mut *self.bvhs.boundary, &self.scratch.none),
            self.params,
        );
        if displaced > 0 {
            self.refit_tets_to_moved(obj);
        }
        (displaced, unresolved)
    }

    /// Refits the tet BVH to the nodes the boundary push moved (or whole, under
    /// `full_refit`).
    fn refit_tets_to_moved(&mut self, obj: &DeformableObject) {
        let Some(tet_set) = obj.tets() else { return };
        // Only the pushed nodes moved since the tets were fitted (the boundary's nodes
        // are tet nodes): the same boxes as a full refit.
        if self.push.full_refit {
            self.bvhs.tets.refit(obj.nodes().positions(), tet_set, None);
        } else {
            self.bvhs
                .tets
                .refit_nodes(&self.push.moved, obj.nodes().positions(), tet_set);
        }
    }

    /// The push of the edge inside the tissue: the tet edges its sweep crosses (the
    /// cutter's hits, skipping the cutter's excluded features) are moved along the push
    /// direction until their crossing lies `margin` ahead of the edge at t (both ends
    /// translated by the same distance, the largest any crossed edge asks of a node),
    /// re-queried up to `push_iterations` times until out of collision. Fixed nodes stay.
    /// The moved nodes ahead of the edge and within `reach` of it are held. Returns
    /// (displacements, still in collision); `moved` ends with every node displaced. Both
    /// BVHs are refitted to the moved nodes before each re-query and at the end.
    fn push_embedded(
        &mut self,
        obj: &mut DeformableObject,
        state: &mut EdgeState,
        m: &EdgeMotion,
    ) -> (usize, bool) {
        self.push.moved.clear();
        let dir = state.push_dir;
        if dir == Vec3::ZERO || obj.tets().is_none() {
            return (0, false);
        }
        let shape = EmbeddedPush {
            e0: m.e0,
            e1: m.e1,
            dir,
            margin: self.params.margin,
        };
        let unresolved = self.push_out_of_tets(obj, m, &shape);
        self.hold_ahead(obj, state, &shape);
        (self.push.moved.len(), unresolved)
    }

    /// Shifts the crossed tet edges ahead of the edge and re-queries, up to
    /// `push_iterations` times, until none is crossed; returns whether it is still in
    /// collision (the iteration cap, or nothing could move).
    fn push_out_of_tets(&mut self, obj: &mut DeformableObject, m: &EdgeMotion, shape: &EmbeddedPush) -> bool {
        for iter in 0..=self.params.push_iterations {
            // The first pass takes the step's own hits (found before any push moved a
            // node: each is an edge the blade would pass); a re-query also finds the
            // edges of the tets the blade sits in, stretched from a node left behind
            // its start to a node pushed ahead: those it does not pass.
            if iter > 0 {
                self.scratch
                    .query(m.i, self.bvhs.tets, obj, self.tet_excluded, &m.sweep);
            }
            if !self.collect_shifts(obj, shape, iter > 0) {
                return false;
            }
            if iter == self.params.push_iterations || !self.apply_shifts(obj, shape.dir) {
                return true;
            }
        }
        false
    }

    /// Fills `shift` with the displacement each crossed tet edge asks of its two ends
    /// (after a re-query, `requeried`, skipping edges with an end behind the edge's
    /// start); returns whether there is any.
    fn collect_shifts(&mut self, obj: &DeformableObject, shape: &EmbeddedPush, requeried: bool) -> bool {
        let Some(set) = obj.tets() else { return false };
        let x = obj.nodes().positions();
        self.scratch.shift.clear();
        for h in &self.scratch.hits {
            if let Some(([a, b], d)) = shape.edge_shift(h, set, x, requeried) {
                self.scratch.shift.push((a, d));
                self.scratch.shift.push((b, d));
            }
        }
        !self.scratch.shift.is_empty()
    }

    /// Moves each node in `shift` by its largest shift along `dir` (fixed nodes stay, and
    /// nothing goes non-finite), and refits both BVHs to the nodes moved; returns whether
    /// any moved.
    fn apply_shifts(&mut self, obj: &mut DeformableObject, dir: Vec3) -> bool {
        // The largest shift per node.
        self.scratch
            .shift
            .sort_unstable_by(|p, q| p.0.cmp(&q.0).then(q.1.total_cmp(&p.1)));
        self.scratch.shift.dedup_by_key(|s| s.0);
        let moved = &mut self.push.moved;
        let fitted = moved.len();
        for &(n, d) in &self.scratch.shift {
            if obj.nodes().inv_masses()[n as usize] == 0.0 {
                continue;
            }
            let to = obj.nodes().positions()[n as usize] + dir * d;
            // A tool at absurd (finite) coordinates must not push a node to inf/NaN.
            if to.is_finite() {
                obj.nodes_mut().positions_mut()[n as usize] = to;
                moved.push(n);
            }
        }
        if moved.len() == fitted {
            return false;
        }
        let bvhs = (&mut *self.bvhs.boundary, &mut *self.bvhs.tets);
        refit_moved(obj, bvhs, &moved[fitted..], self.push.full_refit);
        true
    }

    /// Holds the moved nodes ahead of the edge at t and within `reach` of it.
    fn hold_ahead(&self, obj: &DeformableObject, state: &mut EdgeState, shape: &EmbeddedPush) {
        let (x, e1) = (obj.nodes().positions(), &shape.e1);
        for &n in self.push.moved.iter() {
            let p = x[n as usize];
            let ahead = (p - shadow_point(e1.a, e1.b, shape.dir, p)).dot(shape.dir) >= 0.0;
            if ahead && distance_to_segment(e1.a, e1.b, p) <= self.params.reach && !state.held.contains(&n) {
                state.held.push(n);
            }
        }
    }
}

/// The geometry of one embedded push: the edge at t−1 and t, the push direction and
/// the margin ahead of the edge.
#[derive(Clone, Copy, Debug)]
struct EmbeddedPush {
    e0: WorldEdge,
    e1: WorldEdge,
    dir: Vec3,
    margin: f32,
}

impl EmbeddedPush {
    /// Whether `x` lies behind the edge's start (more than `margin`).
    #[inline]
    fn behind_start(&self, x: Vec3) -> bool {
        (x - shadow_point(self.e0.a, self.e0.b, self.dir, x)).dot(self.dir) < -self.margin
    }

    /// The ends of the tet edge hit `h` crosses and how far both must move along the
    /// push so that the crossing lies `margin` ahead of the edge at t; `None` for a face
    /// hit, an edge already ahead, or (`requeried`) one with an end behind the start.
    #[inline]
    fn edge_shift(&self, h: &SweptHit, set: &TetSet, x: &[Vec3], requeried: bool) -> Option<([u32; 2], f32)> {
        let SweptHit::Edge {
            primitive,
            local_edge,
            crossing,
        } = *h
        else {
            return None;
        };
        let t = set.get(primitive as usize);
        let [a, b] = TET_EDGES[local_edge as usize].map(|k| t[k]);
        let (pa, pb) = (x[a as usize], x[b as usize]);
        if requeried && (self.behind_start(pa) || self.behind_start(pb)) {
            return None;
        }
        let c = pa.lerp(pb, crossing.t);
        let d = (shadow_point(self.e1.a, self.e1.b, self.dir, c) - c).dot(self.dir) + self.margin;
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        Some(([a, b], d))
    }
}

/// Refits both BVHs of a volume after only `nodes` moved (every node of a boundary
/// triangle is a tet node), or whole under `full_refit` (the reference).
fn refit_moved(
    obj: &DeformableObject,
    (boundary, tets): (&mut Bvh<Aabb>, &mut Bvh<Aabb>),
    nodes: &[u32],
    full_refit: bool,
) {
    let Some(set) = obj.tets() else { return };
    let x = obj.nodes().positions();
    if full_refit {
        tets.refit(x, set, None);
        boundary.refit(x, obj.triangles(), None);
    } else {
        tets.refit_nodes(nodes, x, set);
        boundary.refit_nodes(nodes, x, obj.triangles());
    }
}

#[cfg(test)]
#[path = "volume_tests.rs"]
mod tests;
