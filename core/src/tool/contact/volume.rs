//! Contact response against a tetrahedral volume: the cut query runs over the tets, the
//! push over the boundary triangles and, for an edge inside the tissue, over the tets.
//!
//! Per active edge and step, [`ToolContact::step_volume`] sweeps the edge against the
//! tet BVH (skipping the volume cutter's excluded features). Tet hits decide contact the
//! way triangle hits do for a surface: an edge allowed to cut (direction, breaking force,
//! the tool's own gate) with tet hits hands them to the volume cutter; any other edge
//! pushes the boundary triangles it sweeps (`obj.triangles()` holds a volume's boundary)
//! with the surface's push ([`super::push_edge`]), then the tet edges its sweep crosses
//! (the hits the cutter would get): an edge embedded in the tissue (it has cut in, or was
//! pushed in) meets no boundary as it moves sideways, and would otherwise pass through
//! the tets without cutting and without force. Each crossed tet edge is translated along
//! the motion until its crossing lies `margin` ahead of the edge, re-queried until out
//! of collision; the moved nodes ahead of the edge are held. Its contact force and
//! stiffness are the spring reaction on the nodes it holds, capped at the breaking force
//! as for a surface. A boundary triangle edge is a tet edge, so an edge that touches the
//! boundary always has tet hits.
//!
//! A push that cannot get the edge out of collision (a fixed node in the way) while the
//! edge may cut and its reaction has reached the breaking force cuts in the same step
//! what it is still in collision with: the edge has swept those tet edges, and no later
//! sweep would cross them again (their crossings would be lost, and the cut would leave
//! a bridge of uncut tets at the entry). And from the step an edge turns from pushing to
//! cutting until it has moved `reach` further, its tet query sweeps from where the push
//! began, so that the tet edges it crossed while pushing, and the pushed nodes that slip
//! back behind it as they relax, are cut too.

use glam::{Mat3, Vec3};

use super::{
    ContactParameters, ContactStep, EdgeMode, EdgeState, ToolContact, distance_to_segment, push_edge,
    shadow_point, spring_reaction,
};
use crate::collision::node_path::{SweepBoundary, TetEndPierce, sweep_end_pierces_tets};
use crate::collision::{Aabb, Bvh, ExcludedFeatures, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits};
use crate::mesh::DeformableObject;
use crate::mesh::geometry::TET_EDGES;
use crate::tool::model::{Tool, ToolKind, WorldEdge};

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

    /// The push of edge `i` inside the tissue: the tet edges its sweep crosses (the
    /// cutter's hits, skipping `excluded`) are moved along the push direction until
    /// their crossing lies `margin` ahead of the edge at t (both ends translated by the
    /// same distance, the largest any crossed edge asks of a node), re-queried up to
    /// `push_iterations` times until out of collision. Fixed nodes stay. The moved nodes
    /// ahead of the edge and within `reach` of it are held. Returns (displacements,
    /// still in collision); `moved` ends with every node displaced. Both BVHs are
    /// refitted to the moved nodes before each re-query and at the end.
    #[allow(clippy::too_many_arguments)]
    fn push_embedded(
        &mut self,
        i: usize,
        state: &mut EdgeState,
        (e0, e1): (&WorldEdge, &WorldEdge),
        obj: &mut DeformableObject,
        (boundary, tets): (&mut Bvh<Aabb>, &mut Bvh<Aabb>),
        excluded: &ExcludedFeatures,
        params: &ContactParameters,
        moved: &mut Vec<u32>,
        full_refit: bool,
    ) -> (usize, bool) {
        moved.clear();
        let m = state.push_dir;
        if m == Vec3::ZERO || obj.tets().is_none() {
            return (0, false);
        }
        let sweep = SweptEdge::new(e0.a, e0.b, e1.a, e1.b);
        let behind_start = |x: Vec3| (x - shadow_point(e0.a, e0.b, m, x)).dot(m) < -params.margin;
        let mut unresolved = false;
        for iter in 0..=params.push_iterations {
            // The first pass takes the step's own hits (found before any push moved a
            // node: each is an edge the blade would pass); a re-query also finds the
            // edges of the tets the blade sits in, stretched from a node left behind
            // its start to a node pushed ahead: those it does not pass.
            if iter > 0 {
                self.query(i, tets, obj, excluded, &sweep);
            }
            let Some(set) = obj.tets() else { break };
            let x = obj.nodes().positions();
            self.shift.clear();
            for h in &self.hits {
                let SweptHit::Edge {
                    primitive,
                    local_edge,
                    crossing,
                } = *h
                else {
                    continue;
                };
                let t = set.get(primitive as usize);
                let [a, b] = TET_EDGES[local_edge as usize].map(|k| t[k]);
                let (pa, pb) = (x[a as usize], x[b as usize]);
                if iter > 0 && (behind_start(pa) || behind_start(pb)) {
                    continue;
                }
                let c = pa.lerp(pb, crossing.t);
                let d = (shadow_point(e1.a, e1.b, m, c) - c).dot(m) + params.margin;
                if d.is_nan() || d <= 0.0 {
                    continue;
                }
                self.shift.push((a, d));
                self.shift.push((b, d));
            }
            if self.shift.is_empty() {
                break;
            }
            if iter == params.push_iterations {
                unresolved = true;
                break;
            }
            // The largest shift per node.
            self.shift
                .sort_unstable_by(|p, q| p.0.cmp(&q.0).then(q.1.total_cmp(&p.1)));
            self.shift.dedup_by_key(|s| s.0);
            let fitted = moved.len();
            for &(n, d) in &self.shift {
                if obj.nodes().inv_masses()[n as usize] == 0.0 {
                    continue;
                }
                let to = obj.nodes().positions()[n as usize] + m * d;
                // A tool at absurd (finite) coordinates must not push a node to inf/NaN.
                if to.is_finite() {
                    obj.nodes_mut().positions_mut()[n as usize] = to;
                    moved.push(n);
                }
            }
            if moved.len() == fitted {
                unresolved = true;
                break;
            }
            refit_moved(obj, (boundary, tets), &moved[fitted..], full_refit);
        }
        let x = obj.nodes().positions();
        for &n in moved.iter() {
            let p = x[n as usize];
            let ahead = (p - shadow_point(e1.a, e1.b, m, p)).dot(m) >= 0.0;
            if ahead && distance_to_segment(e1.a, e1.b, p) <= params.reach && !state.held.contains(&n) {
                state.held.push(n);
            }
        }
        (moved.len(), unresolved)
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
    /// [`crate::cut::VolumeCutter`]). `boundary` holds `obj`'s boundary triangles and
    /// `tets` its tets, both fitted to `obj`'s current positions; both are refitted after
    /// pushes to the nodes they moved ([`Bvh::refit_nodes`]). `tet_excluded` is the volume
    /// cutter's [`crate::cut::VolumeCutter::excluded`]. Nothing happens for a surface.
    ///
    /// From the step an edge turns from pushing to cutting until it has moved
    /// `params.reach` further, its tet query sweeps from where the push began: the tet
    /// edges it crossed while pushing were not cut then, and the pushed nodes, let go,
    /// may slip back behind it. A pushing edge inside the tissue pushes the tet edges
    /// it sweeps (see the module docs), so it never passes a tet unresisted.
    #[allow(clippy::too_many_arguments)]
    pub fn step_volume(
        &mut self,
        tool: &Tool,
        obj: &mut DeformableObject,
        boundary: &mut Bvh<Aabb>,
        tets: &mut Bvh<Aabb>,
        tet_excluded: &ExcludedFeatures,
        params: &ContactParameters,
        cut_hits: &mut Vec<SweptHit>,
    ) -> ContactStep {
        let (prev, cur) = (tool.previous_edges(), tool.current_edges());
        let n = cur.len();
        self.edges.resize_with(n, EdgeState::default);
        let v = &mut self.volume;
        v.queries.resize_with(n, SweptQueryWorkspace::default);
        v.push_from.resize(n, None);
        v.catch_up_to.resize(n, 0.0);
        let mut out = ContactStep::default();
        self.volume.ends.clear();
        if obj.tets().is_none() {
            return out;
        }
        let breaking = obj.material().breaking_force;
        let cos_allowed = params.allowed_angle.cos();
        for i in 0..n {
            let (e0, e1) = (prev[i], cur[i]);
            let sweep = SweptEdge::new(e0.a, e0.b, e1.a, e1.b);
            self.volume.query(i, tets, obj, tet_excluded, &sweep);
            let state = &mut self.edges[i];
            let motion = e1.midpoint() - e0.midpoint();
            let dir = motion.normalize_or_zero();
            let along = dir != Vec3::ZERO && dir.dot(e1.cut_direction) >= cos_allowed;
            let gate = e1.behaviour.cuts()
                && e1.may_cut
                && along
                && volume_cut_gate(tool, i, obj, &self.volume.hits, state);
            let strong = state.mode == EdgeMode::Cut || state.reaction >= breaking;
            let paused = state.mode == EdgeMode::Cut && dir == Vec3::ZERO;
            if (gate && strong || paused) && !self.volume.hits.is_empty() {
                let starts = state.mode != EdgeMode::Cut;
                let mut from = (e0.a, e0.b);
                if let Some(long) = self.volume.catch_up_sweep(i, state.mode, &e1, params.reach) {
                    self.volume.query(i, tets, obj, tet_excluded, &long);
                    from = (long.a0, long.b0);
                }
                // Where the sweep's boundary (its end nodes' paths, and its start when
                // the edge starts cutting) crosses tet faces: the cutter's end points.
                if let Some(tet_set) = obj.tets() {
                    let v = &mut self.volume;
                    sweep_end_pierces_tets(
                        tets,
                        obj.nodes().positions(),
                        tet_set,
                        tet_excluded,
                        SweepBoundary {
                            e0: from,
                            e1: (e1.a, e1.b),
                            start_edge: starts,
                        },
                        &mut v.candidates,
                        &mut v.ends,
                    );
                }
                enter_cut(state, dir, breaking, &self.volume.hits, cut_hits, &mut out);
                continue;
            }
            if gate && strong && !state.held.is_empty() {
                // Ready to cut but the held boundary lies just ahead: stop pushing it so
                // the edge enters the tets (and cuts them) next step.
                spring_reaction(state, obj);
                state.mode = EdgeMode::Push;
                out.pushing_edges += 1;
                continue;
            }
            if dir != Vec3::ZERO {
                state.push_dir = dir;
            }
            swept_hits(
                boundary,
                obj.nodes().positions(),
                obj.triangles(),
                &self.volume.none,
                &sweep,
                &mut state.query,
                &mut self.hits,
            );
            let (displaced, unresolved) = push_edge(
                state,
                &e0,
                &e1,
                obj,
                boundary,
                &self.volume.none,
                params,
                &mut self.hits,
                &mut self.moved,
                self.full_refit,
            );
            out.displaced += displaced;
            out.unresolved += unresolved as usize;
            if displaced > 0
                && let Some(tet_set) = obj.tets()
            {
                // Only the pushed nodes moved since the tets were fitted (the boundary's
                // nodes are tet nodes): the same boxes as a full refit.
                if self.full_refit {
                    tets.refit(obj.nodes().positions(), tet_set, None);
                } else {
                    tets.refit_nodes(&self.moved, obj.nodes().positions(), tet_set);
                }
            }
            // An edge embedded in the tissue meets no boundary: push the tet edges its
            // sweep crosses (the hits the cutter would get) out of the sweep.
            let (embedded, stuck) = self.volume.push_embedded(
                i,
                state,
                (&e0, &e1),
                obj,
                (boundary, tets),
                tet_excluded,
                params,
                &mut self.moved,
                self.full_refit,
            );
            out.displaced += embedded;
            out.unresolved += (stuck && !unresolved) as usize;
            let (displaced, unresolved) = (displaced + embedded, unresolved || stuck);
            spring_reaction(state, obj);
            if displaced > 0 || !state.held.is_empty() {
                self.volume.push_from[i].get_or_insert(e0);
            }
            if unresolved && gate && state.reaction >= breaking {
                // Stuck on what it cannot push (a fixed node), hard enough to cut: cut
                // what it is still in collision with now (no later sweep crosses it
                // again), and catch up next step on what the push left just ahead.
                if let Some(long) = self.volume.catch_up_sweep(i, EdgeMode::Push, &e1, params.reach) {
                    self.volume.query(i, tets, obj, tet_excluded, &long);
                }
                if !self.volume.hits.is_empty() {
                    enter_cut(state, dir, breaking, &self.volume.hits, cut_hits, &mut out);
                    continue;
                }
            }
            state.mode = if state.held.is_empty() {
                self.volume.push_from[i] = None;
                EdgeMode::Free
            } else {
                out.pushing_edges += 1;
                EdgeMode::Push
            };
        }
        out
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

/// The edge cuts: lets go of what it held; its contact force is the breaking force
/// against its motion (kept while it pauses); its hits go to the cutter.
fn enter_cut(
    state: &mut EdgeState,
    dir: Vec3,
    breaking: f32,
    hits: &[SweptHit],
    cut_hits: &mut Vec<SweptHit>,
    out: &mut ContactStep,
) {
    state.mode = EdgeMode::Cut;
    state.held.clear();
    if dir != Vec3::ZERO {
        state.force = -dir * breaking;
    }
    state.stiffness = Mat3::ZERO;
    cut_hits.extend_from_slice(hits);
    out.cutting_edges += 1;
    out.cut_hits += hits.len();
}

/// [`super::cut_gate`] for tet hits: scissors cut only tissue between the blades (a held
/// node or a node of a hit tet), or once the blades meet; other tools always may.
fn volume_cut_gate(
    tool: &Tool,
    edge: usize,
    obj: &DeformableObject,
    hits: &[SweptHit],
    state: &EdgeState,
) -> bool {
    let ToolKind::Scissors(s) = tool.kind() else {
        return true;
    };
    let Some(pose) = tool.pose() else { return false };
    if edge != 0 {
        return false;
    }
    if pose.jaw <= s.jaw_meet {
        return true;
    }
    let Some(tets) = obj.tets() else { return false };
    let inv = pose.orientation.inverse();
    let x = obj.nodes().positions();
    let between = |n: u32| s.local_between(inv * (x[n as usize] - pose.position), pose.jaw);
    state.held.iter().any(|&n| between(n))
        || hits
            .iter()
            .any(|h| tets.get(h.primitive() as usize).iter().any(|&n| between(n)))
}

#[cfg(test)]
mod tests {
    use glam::{Quat, Vec3};

    use super::*;
    use crate::cut::volume::{VolumeCutter, check_conforming_volume, volume_components};
    use crate::cut::{CutOutcome, CutParameters};
    use crate::mesh::{SpringMaterial, VolumeBuilder};
    use crate::scene::procedural::tet_block;
    use crate::tool::{ToolContact, ToolPose};

    fn block(breaking_force: f32) -> DeformableObject {
        let m = tet_block(5, 1.0);
        VolumeBuilder::new(m.positions, m.tets)
            .material(SpringMaterial {
                breaking_force,
                ..SpringMaterial::default()
            })
            .build()
            .unwrap()
    }

    fn patch(bvh: &mut Bvh<Aabb>, boundary: &mut Bvh<Aabb>, obj: &DeformableObject, out: &CutOutcome) {
        if out.removed_tets.is_empty() && out.inserted_tets.is_empty() {
            return;
        }
        *bvh = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
        *boundary = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
    }

    /// Plays a scalpel (blade from z = 1.3 down to z = −0.3) from `from` to `to` in
    /// `steps` steps; returns (steps that pushed, steps that cut, displaced, cutter).
    fn play(
        obj: &mut DeformableObject,
        from: Vec3,
        to: Vec3,
        steps: usize,
    ) -> (usize, usize, usize, VolumeCutter) {
        let mut tool = Tool::scalpel(1.6);
        let mut contact = ToolContact::new();
        let mut cutter = VolumeCutter::new(CutParameters::default());
        let mut bvh = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
        let mut boundary = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
        let params = ContactParameters::for_object(obj);
        let (mut pushed, mut cut, mut displaced) = (0, 0, 0);
        let mut hits = Vec::new();
        for i in 0..=steps {
            let pose = ToolPose {
                position: from.lerp(to, i as f32 / steps as f32),
                orientation: Quat::IDENTITY,
                jaw: 0.0,
            };
            tool.set_pose(pose, 1e-3);
            hits.clear();
            let s = contact.step_volume(
                &tool,
                obj,
                &mut boundary,
                &mut bvh,
                cutter.excluded(),
                &params,
                &mut hits,
            );
            pushed += (s.pushing_edges > 0) as usize;
            cut += (s.cutting_edges > 0) as usize;
            displaced += s.displaced;
            assert_eq!(s.cut_hits, hits.len());
            let out = cutter.step(obj, &hits, Vec3::ZERO);
            patch(&mut bvh, &mut boundary, obj, &out);
        }
        let out = cutter.finish(obj);
        patch(&mut bvh, &mut boundary, obj, &out);
        (pushed, cut, displaced, cutter)
    }

    #[test]
    fn a_scalpel_along_its_cutting_direction_cuts_a_block_in_two() {
        let mut obj = block(0.0);
        let (m0, v0) = (obj.total_mass(), obj.rest_measure());
        let (_, cut, _, cutter) = play(
            &mut obj,
            Vec3::new(-0.1, 0.53, 1.3),
            Vec3::new(1.1, 0.53, 1.3),
            60,
        );
        assert!(cut > 10, "cut steps {cut}");
        assert!(cutter.counters().primitives_cut > 0);
        obj.assert_well_formed();
        check_conforming_volume(&obj).unwrap();
        assert_eq!(volume_components(&obj), 2);
        assert!(((obj.total_mass() - m0) / m0).abs() < 1e-5);
        assert!(((obj.rest_measure() - v0) / v0).abs() < 1e-5);
    }

    #[test]
    fn a_sideways_scalpel_pushes_the_boundary_and_cuts_nothing() {
        let mut obj = block(0.0);
        // Cutting direction +x, moved along +y into the y = 0 face.
        let (pushed, cut, displaced, cutter) = play(
            &mut obj,
            Vec3::new(0.47, -0.2, 1.3),
            Vec3::new(0.47, 0.15, 1.3),
            30,
        );
        assert_eq!(cut, 0);
        assert_eq!(cutter.counters().primitives_cut, 0);
        assert!(
            pushed > 5 && displaced > 0,
            "pushed {pushed}, displaced {displaced}"
        );
        obj.assert_well_formed();
        // Pushed along the motion only: moved nodes went +y, x and z stayed (to rounding).
        let p = obj.nodes().positions();
        let r = obj.nodes().rest_positions();
        let moved: Vec<usize> = (0..p.len()).filter(|&i| p[i] != r[i]).collect();
        assert!(!moved.is_empty());
        for &i in &moved {
            assert!(
                p[i].y > r[i].y && (p[i].x - r[i].x).abs() < 1e-5 && (p[i].z - r[i].z).abs() < 1e-5,
                "node {i}: {} from {}",
                p[i],
                r[i]
            );
        }
    }

    #[test]
    fn below_the_breaking_force_the_blade_pushes_first_then_cuts() {
        let mut obj = block(0.5);
        let (pushed, cut, displaced, _) = play(
            &mut obj,
            Vec3::new(-0.1, 0.53, 1.3),
            Vec3::new(1.1, 0.53, 1.3),
            60,
        );
        assert!(pushed > 0 && displaced > 0, "pushed {pushed}");
        assert!(cut > 0, "cut {cut}");
        obj.assert_well_formed();
        check_conforming_volume(&obj).unwrap();
    }

    /// A scalpel against a block, stepped pose by pose, as the simulation does without
    /// dynamics (the BVHs rebuilt after every re-mesh).
    struct Run {
        obj: DeformableObject,
        tool: Tool,
        contact: ToolContact,
        cutter: VolumeCutter,
        tets: Bvh<Aabb>,
        boundary: Bvh<Aabb>,
        params: ContactParameters,
    }

    impl Run {
        fn new(obj: DeformableObject) -> Self {
            let tets = Bvh::build_tets(obj.nodes().positions(), obj.tets().unwrap());
            let boundary = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
            Self {
                params: ContactParameters::for_object(&obj),
                obj,
                tool: Tool::scalpel(1.6),
                contact: ToolContact::new(),
                cutter: VolumeCutter::new(CutParameters::default()),
                tets,
                boundary,
            }
        }

        fn step(&mut self, position: Vec3, orientation: Quat) -> ContactStep {
            let pose = ToolPose {
                position,
                orientation,
                jaw: 0.0,
            };
            self.tool.set_pose(pose, 1e-3);
            let mut hits = Vec::new();
            let s = self.contact.step_volume(
                &self.tool,
                &mut self.obj,
                &mut self.boundary,
                &mut self.tets,
                self.cutter.excluded(),
                &self.params,
                &mut hits,
            );
            assert_eq!(s.cut_hits, hits.len());
            let out = self.cutter.step(&mut self.obj, &hits, Vec3::ZERO);
            patch(&mut self.tets, &mut self.boundary, &self.obj, &out);
            s
        }

        /// Moves the blade (tip at z = −0.3, through the whole block) from `from` to `to`.
        fn stroke(&mut self, from: Vec3, to: Vec3, steps: usize, orientation: Quat) -> Vec<ContactStep> {
            (1..=steps)
                .map(|i| self.step(from.lerp(to, i as f32 / steps as f32), orientation))
                .collect()
        }

        fn finish(&mut self) {
            let out = self.cutter.finish(&mut self.obj);
            patch(&mut self.tets, &mut self.boundary, &self.obj, &out);
        }
    }

    const BREAKING: f32 = 0.5;
    const ENTRY: Vec3 = Vec3::new(-0.1, 0.53, 1.3);
    const INSIDE: Vec3 = Vec3::new(0.47, 0.53, 1.3);

    /// A block cut along +x from outside to its middle: the blade is embedded.
    fn embedded() -> Run {
        let mut run = Run::new(block(BREAKING));
        let steps = run.stroke(ENTRY, INSIDE, 30, Quat::IDENTITY);
        assert!(steps.iter().any(|s| s.cutting_edges > 0), "the blade cuts in");
        assert_eq!(run.contact.mode(0), EdgeMode::Cut);
        run
    }

    #[test]
    fn an_embedded_scalpel_moved_sideways_pushes_the_tets_ahead_and_cuts_nothing() {
        // The reference: withdrawn right after cutting in.
        let mut reference = embedded();
        reference.finish();
        let cut_in = reference.cutter.counters().primitives_cut;

        let mut run = embedded();
        let (m0, v0) = (run.obj.total_mass(), run.obj.rest_measure());
        let before = run.obj.nodes().positions().to_vec();
        // Sideways (+y) by one and a half tet edges; the cutting direction stays +x.
        let to = INSIDE + Vec3::new(0.0, 0.3, 0.0);
        let steps = run.stroke(INSIDE, to, 30, Quat::IDENTITY);
        for (i, s) in steps.iter().enumerate() {
            assert_eq!((s.cutting_edges, s.cut_hits), (0, 0), "step {i} cuts");
        }
        let pushing = steps.iter().filter(|s| s.pushing_edges > 0).count();
        assert!(pushing >= 25, "pushing steps {pushing}");
        // The force opposes the motion, never above the breaking force.
        let f = run.contact.edge_force(0);
        assert!(f.y < 0.0 && f.length() <= BREAKING * (1.0 + 1e-5), "force {f}");
        assert!(f.y.abs() > 0.5 * f.length(), "force {f}");
        // The tissue ahead went along: every node the blade now touches or passed was
        // moved +y (and x, z stayed).
        let p = run.obj.nodes().positions();
        let ahead = (0..before.len())
            .filter(|&n| p[n] != before[n])
            .inspect(|&n| {
                let d = p[n] - before[n];
                assert!(
                    d.y > 0.0 && d.x.abs() < 1e-5 && d.z.abs() < 1e-5,
                    "node {n} moved {d}"
                );
            })
            .count();
        assert!(ahead > 10, "moved nodes {ahead}");
        // Nothing was passed: every node that lay in the blade's path (rest y between
        // the start and the end, within a grid spacing of its plane) is now ahead of it.
        let r = run.obj.nodes().rest_positions();
        let in_path: Vec<usize> = (0..before.len())
            .filter(|&n| (r[n].x - INSIDE.x).abs() < 0.15 && r[n].y > INSIDE.y && r[n].y < to.y)
            .collect();
        assert!(in_path.len() >= 10, "{}", in_path.len());
        for &n in &in_path {
            assert!(p[n].y > to.y, "node {n} at {} passed (rest {})", p[n], r[n]);
        }
        let inverted = run
            .obj
            .tets()
            .unwrap()
            .iter()
            .filter(|(_, t)| {
                let [a, b, c, d] = t.map(|n| p[n as usize]);
                (b - a).dot((c - a).cross(d - a)) <= 0.0
            })
            .count();
        // Without dynamics between the steps the tets the blade compresses ahead of it
        // flatten: 50 of 995 end inverted here (none before the sideways stroke).
        assert!(
            inverted * 10 < run.obj.tets().unwrap().len(),
            "{inverted} inverted"
        );
        // Withdrawn: only what the blade had cut into is re-meshed.
        run.finish();
        assert_eq!(run.cutter.counters().primitives_cut, cut_in);
        run.obj.assert_well_formed();
        check_conforming_volume(&run.obj).unwrap();
        assert!(((run.obj.total_mass() - m0) / m0).abs() < 1e-5);
        assert!(((run.obj.rest_measure() - v0) / v0).abs() < 1e-5);
    }

    #[test]
    fn an_embedded_scalpel_moved_along_its_cutting_direction_still_cuts() {
        let mut reference = embedded();
        reference.finish();
        let cut_in = reference.cutter.counters().primitives_cut;
        let mut run = embedded();
        let m0 = run.obj.total_mass();
        // The same sideways stroke with the blade turned about its own axis (the edge
        // does not move) so that it cuts along +y.
        let turned = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let to = INSIDE + Vec3::new(0.0, 0.3, 0.0);
        let steps = run.stroke(INSIDE, to, 30, turned);
        let cutting = steps.iter().filter(|s| s.cutting_edges > 0).count();
        assert!(cutting >= 25, "cutting steps {cutting}");
        assert!(steps.iter().all(|s| s.displaced == 0));
        run.finish();
        assert!(run.cutter.counters().primitives_cut > cut_in);
        run.obj.assert_well_formed();
        check_conforming_volume(&run.obj).unwrap();
        assert!(((run.obj.total_mass() - m0) / m0).abs() < 1e-5);
    }
}
