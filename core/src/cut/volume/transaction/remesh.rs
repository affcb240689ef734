//! The re-mesh of one record: its cut edges split in the split rule's order, then a cone
//! (partial cases, and originals with face nodes or a centre) or the cut faces of a
//! complete case marked on its pieces; and the effective case of a record whose
//! crossings snap to vertices.

use std::collections::HashSet;

use glam::Vec3;

use super::cone::ConeLoop;
use super::{PartialOpening, TetRef, VolumePlan, sorted2, sorted3};
use crate::cut::volume::record::VolumeKey;
use crate::cut::volume::tet_cases::{PartialKind, TetCase, edge_index};
use crate::mesh::geometry::{TET_EDGES, TET_FACES};

impl VolumePlan<'_> {
    /// Plans the re-mesh of one record: its cut edges split; for a complete case the
    /// cut faces are marked, the original becomes permanent and its cut nodes are
    /// candidates for duplication. `false` when the original no longer exists. (The cutter
    /// calls [`Self::remesh_with_ends`]; the case tests call this.)
    #[cfg(test)]
    pub(crate) fn remesh(&mut self, key: VolumeKey, case: TetCase, edges: &[(usize, f32)]) -> bool {
        self.remesh_with_faces(key, case, edges, &[])
    }

    /// [`Self::remesh`] with the points where the active edge last pierced the
    /// original's faces (local face, barycentric in `TET_FACES` order). A partial case
    /// with two of them, or any case of an original already holding face nodes or a
    /// cone centre, is re-meshed as a cone (see [`Self::cone_cut`]): the face points
    /// become nodes on their faces and the cut opens up to the blade.
    #[cfg(test)]
    pub(crate) fn remesh_with_faces(
        &mut self,
        key: VolumeKey,
        case: TetCase,
        edges: &[(usize, f32)],
        faces: &[(usize, Vec3)],
    ) -> bool {
        self.remesh_with_ends(key, case, edges, faces, &[])
    }

    /// Plans the re-mesh of one record as `remesh` does (its cut edges split; for a
    /// complete case the cut faces marked, the original permanent, its cut nodes candidates
    /// for duplication; `false` when the original no longer exists), given the points where
    /// the active edge last pierced the original's faces (`faces`: local face, barycentric
    /// in `TET_FACES` order; a partial case with two of them, or any case of an original
    /// already holding face nodes or a cone centre, is re-meshed as a cone, see
    /// [`Self::cone_cut`]) and the points where the blade's boundary (its end nodes' paths,
    /// or its position at t−1 when it started cutting) crossed faces that hold no point in
    /// `faces` (`TetRecord::ends`). A partial case whose `faces` span nothing inside the
    /// original (all its points on one face) is coned with them added: the cut surface
    /// there is the swept quad clipped to the tet, bounded by the blade end's path, so
    /// those points close the front inside.
    pub(crate) fn remesh_with_ends(
        &mut self,
        key: VolumeKey,
        case: TetCase,
        edges: &[(usize, f32)],
        faces: &[(usize, Vec3)],
        ends: &[(usize, Vec3)],
    ) -> bool {
        let Some(o) = self.split_original(key, edges) else {
            return false;
        };
        let partial = match case {
            TetCase::Partial(kind) => Some(kind),
            _ => None,
        };
        if self.needs_cone(&o, partial.is_some()) && self.remesh_cone(&o, partial, faces, ends) {
            return true;
        }
        if case.is_complete() {
            self.close_complete(o, case);
        }
        true
    }

    /// Resolves the original of record `key` and splits its cut `edges`; `None` when the
    /// original no longer exists.
    fn split_original(&mut self, key: VolumeKey, edges: &[(usize, f32)]) -> Option<Remeshing> {
        let (key, corners) = self.resolve(key)?;
        self.last_key = key;
        let (cut_nodes, edge_nodes) = self.split_cut_edges(corners, edges);
        let (key, corners) = self.resolve(key).unwrap_or((key, corners));
        let group = match key {
            VolumeKey::Group(g) => Some(g),
            VolumeKey::Tet(s) => self.transfers.get(&s).copied(),
        };
        Some(Remeshing {
            key,
            corners,
            group,
            cut_nodes,
            edge_nodes,
        })
    }

    /// Splits the cut `edges` of the original with `corners` (or snaps them to a vertex)
    /// in decreasing `(max, min)` id order, so the quad diagonal runs through the smallest
    /// id; the nodes on them in that order, and per local edge.
    fn split_cut_edges(&mut self, corners: [u32; 4], edges: &[(usize, f32)]) -> (Vec<u32>, [Option<u32>; 6]) {
        let mut cut_nodes = Vec::new();
        let mut edge_nodes: [Option<u32>; 6] = [None; 6];
        let mut order: Vec<(usize, f32)> = edges.to_vec();
        let ekey = |k: usize| {
            let (a, b) = (corners[TET_EDGES[k][0]], corners[TET_EDGES[k][1]]);
            (a.max(b), a.min(b))
        };
        order.sort_by_key(|x| std::cmp::Reverse(ekey(x.0)));
        for &(k, t) in &order {
            let (a, b) = (corners[TET_EDGES[k][0]], corners[TET_EDGES[k][1]]);
            let node = match self.snapped_vertex(a, b, t) {
                Some(v) => v,
                None => self.split_edge(a, b, t),
            };
            cut_nodes.push(node);
            edge_nodes[k] = Some(node);
        }
        (cut_nodes, edge_nodes)
    }

    /// Whether `o` is re-meshed as a cone: a `partial` case, or an original already
    /// holding face nodes or a cone centre.
    fn needs_cone(&self, o: &Remeshing, partial: bool) -> bool {
        let has_face_nodes = TET_FACES.iter().any(|f| {
            self.state
                .face_nodes
                .contains_key(&sorted3(f.map(|i| o.corners[i])))
        });
        let has_center = o.group.is_some_and(|g| self.state.centers.contains_key(&g));
        partial || has_face_nodes || has_center
    }

    /// Tries the cone re-mesh of `o` (`partial`: its case's family, `None` for a complete
    /// case) and counts its outcome; `true` when the cut opened.
    fn remesh_cone(
        &mut self,
        o: &Remeshing,
        partial: Option<PartialKind>,
        faces: &[(usize, Vec3)],
        ends: &[(usize, Vec3)],
    ) -> bool {
        let choice = self.choose_cone_loop(o, partial.is_some(), faces, ends);
        #[cfg(test)]
        let choice = self.two_face_points_rule(choice, partial.is_some());
        let outcome = match choice.planned {
            Ok(lp) => self.open_cone(o, partial.is_none(), lp),
            Err(o) => o,
        };
        self.count_cone_outcome(partial, choice.n_faces, choice.by_ends, outcome);
        outcome == PartialOpening::Opened
    }

    /// Counts a cone re-mesh's `outcome` (by family for a `partial` case, with the number
    /// of face points it was planned through), an opening by the blade's ends and a
    /// fallback.
    fn count_cone_outcome(
        &mut self,
        partial: Option<PartialKind>,
        n_faces: usize,
        by_ends: bool,
        outcome: PartialOpening,
    ) {
        if let Some(kind) = partial {
            *self
                .partial_outcomes
                .entry((kind, n_faces as u8, outcome))
                .or_default() += 1;
        }
        if by_ends && outcome == PartialOpening::Opened {
            self.end_openings += 1;
        }
        if outcome == PartialOpening::FellBack {
            self.cone_fallbacks += 1;
        }
    }

    /// The cone loop of `o` through the face points `faces`. When those of a `partial`
    /// case span nothing inside, it is planned again with the blade boundary's points
    /// `ends` added (all of them, else each alone, in face order): the first that spans
    /// a path wins; a fallback only when none opens.
    fn choose_cone_loop(
        &self,
        o: &Remeshing,
        partial: bool,
        faces: &[(usize, Vec3)],
        ends: &[(usize, Vec3)],
    ) -> LoopChoice {
        let first = LoopChoice {
            planned: self.cone_loop(o.corners, !partial, &o.edge_nodes, faces),
            n_faces: faces.len(),
            by_ends: false,
        };
        if !partial || ends.is_empty() || first.planned.as_ref().err() != Some(&PartialOpening::NothingToOpen)
        {
            return first;
        }
        self.retry_with_ends(o, faces, ends).unwrap_or(first)
    }

    /// The cone loop of a partial `o` through `faces` with the blade boundary's points
    /// `ends` (see [`end_tries`]): the first that spans a path, else the first that spans
    /// anything (a fallback); `None` when none does.
    fn retry_with_ends(
        &self,
        o: &Remeshing,
        faces: &[(usize, Vec3)],
        ends: &[(usize, Vec3)],
    ) -> Option<LoopChoice> {
        let mut best: Option<LoopChoice> = None;
        for all in end_tries(faces, ends) {
            let planned = self.cone_loop(o.corners, false, &o.edge_nodes, &all);
            if planned.as_ref().err() == Some(&PartialOpening::NothingToOpen) {
                continue;
            }
            let ok = planned.is_ok();
            if best.is_none() || ok {
                best = Some(LoopChoice {
                    planned,
                    n_faces: all.len(),
                    by_ends: true,
                });
            }
            if ok {
                break;
            }
        }
        best
    }

    /// Test hook: with `two_face_points_only`, a partial case cones only through exactly
    /// two face points of the blade's last position (the rule before).
    #[cfg(test)]
    fn two_face_points_rule(&self, mut choice: LoopChoice, partial: bool) -> LoopChoice {
        if self.two_face_points_only && partial && (choice.n_faces != 2 || choice.by_ends) {
            choice.planned = Err(PartialOpening::NothingToOpen);
        }
        choice
    }

    /// Cones `o` along the planned loop `lp` (its group made first for a plain tet).
    fn open_cone(&mut self, o: &Remeshing, complete: bool, lp: ConeLoop) -> PartialOpening {
        let r = match o.group {
            Some(g) => g,
            None => match o.key {
                VolumeKey::Tet(s) => self.ensure_group(TetRef::Slot(s)),
                VolumeKey::Group(g) => g,
            },
        };
        if self.cone_cut(r, o.corners, complete, lp) {
            PartialOpening::Opened
        } else {
            PartialOpening::FellBack
        }
    }

    /// Closes a complete case: its cut faces marked on the pieces of `o`, which become
    /// permanent, and its cut nodes candidates for duplication.
    fn close_complete(&mut self, o: Remeshing, case: TetCase) {
        // The original is a group now (at least one of its edges is split), or a plain
        // tet every crossing of which snapped to a vertex: the cut runs along its face.
        let g = match o.key {
            VolumeKey::Group(g) => g,
            VolumeKey::Tet(s) => match self.transfers.get(&s) {
                Some(&g) => g,
                None => return self.cut_along_face(case, o.corners, &o.cut_nodes),
            },
        };
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return,
        };
        let cut: HashSet<u32> = o.cut_nodes.iter().copied().collect();
        let along = snapped_far_face(case, &o.corners, &cut);
        let mut found = self.mark_cut_faces(&pieces, &o.corners, &cut, along);
        // The pieces become permanent tets (pieces from earlier steps re-inserted).
        self.make_permanent(&pieces);
        self.groups.insert(g, None);
        if !found {
            found = self.mark_snapped_face(&pieces, &o.corners, &cut);
        }
        if found {
            self.tets_cut += 1;
        }
        self.tets_created += pieces.len();
        self.candidates.extend(o.cut_nodes);
    }

    /// Marks the cut faces of a complete case on its `pieces`: those on the far face
    /// `along` (see [`snapped_far_face`]), their nodes made candidates, and those whose
    /// nodes are all `cut` nodes. Whether any was marked.
    fn mark_cut_faces(
        &mut self,
        pieces: &[TetRef],
        corners: &[u32; 4],
        cut: &HashSet<u32>,
        along: Option<usize>,
    ) -> bool {
        let mut found = false;
        for &r in pieces {
            let n = self.nodes_of(r);
            for f in TET_FACES {
                let tri = [n[f[0]], n[f[1]], n[f[2]]];
                if along.is_some_and(|k| self.tri_on_face(corners, &tri, k)) {
                    self.state.cut_faces.insert(sorted3(tri));
                    self.candidates.extend(tri);
                    found = true;
                    continue;
                }
                // A face on one of the original's own faces is not part of its cut
                // polygon (it only arises with snapped vertices): marking it would
                // separate two pieces on the same side.
                if tri.iter().all(|v| cut.contains(v)) && !self.on_original_face(corners, tri) {
                    self.state.cut_faces.insert(sorted3(tri));
                    found = true;
                }
            }
        }
        found
    }

    /// Snapping put the whole cut polygon on one of the original's faces: marks the
    /// triangles of `pieces` on that face whose corners are all `cut` nodes. Whether any
    /// was marked.
    fn mark_snapped_face(&mut self, pieces: &[TetRef], corners: &[u32; 4], cut: &HashSet<u32>) -> bool {
        let on: Vec<glam::Vec4> = cut
            .iter()
            .filter_map(|&v| self.state.bary_in(corners, v))
            .collect();
        let face = (0..4).find(|&k| on.len() == cut.len() && on.iter().all(|b| b[k] <= 1e-6));
        let Some(k) = face else {
            return false;
        };
        let mut found = false;
        for &r in pieces {
            let n = self.nodes_of(r);
            for f in TET_FACES {
                let tri = [n[f[0]], n[f[1]], n[f[2]]];
                if self.tri_on_face(corners, &tri, k) && tri.iter().all(|v| cut.contains(v)) {
                    self.state.cut_faces.insert(sorted3(tri));
                    found = true;
                }
            }
        }
        found
    }

    /// The effective case of a record some of whose crossings snap to vertices (the
    /// stroke runs through vertices, along edges or within faces: a crossing exactly at a
    /// vertex is reported on every edge there). Vertices a crossing snaps to lie on the
    /// cut; the other crossings must join the remaining vertices, which then fall on two
    /// sides: no side split (the tet touches the cut: [`TetCase::NoChange`]), or one
    /// vertex against the rest, a corner whose edges to on-cut vertices are snapped to
    /// them (three on the cut: the cut runs along the face opposite it). `None` when no
    /// crossing snaps or the pattern is not of this form (the table decides).
    pub(crate) fn canonical(
        &self,
        key: VolumeKey,
        edges: &[(usize, f32)],
    ) -> Option<(TetCase, Vec<(usize, f32)>)> {
        let (_, corners) = self.resolve(key)?;
        let (on, snapped) = self.snapped_corners(&corners, edges);
        if !on.iter().any(|&b| b) {
            return None;
        }
        let rest = unsnapped_crossings(edges, &on, &snapped)?;
        let off: Vec<usize> = (0..4).filter(|&v| !on[v]).collect();
        let apex = match (off.len(), rest.len()) {
            (1, 0) => off[0],
            (2 | 3, 0) => return Some((TetCase::NoChange, Vec::new())),
            (2, 1) => off[0],
            (3, 2) => {
                let (e, f) = (TET_EDGES[rest[0].0], TET_EDGES[rest[1].0]);
                *e.iter().find(|v| f.contains(v))?
            }
            _ => return None,
        };
        let out = self.corner_crossings(&corners, apex, &on, &rest)?;
        Some((TetCase::Corner { apex: apex as u8 }, out))
    }

    /// The local corners some crossing of `edges` snaps to, and the local edges whose
    /// crossing snaps.
    fn snapped_corners(&self, corners: &[u32; 4], edges: &[(usize, f32)]) -> ([bool; 4], [bool; 6]) {
        let mut on = [false; 4];
        let mut snapped = [false; 6];
        for &(k, t) in edges {
            let [i, j] = TET_EDGES[k];
            if let Some(x) = self.snapped_vertex(corners[i], corners[j], t) {
                on[if x == corners[i] { i } else { j }] = true;
                snapped[k] = true;
            }
        }
        (on, snapped)
    }

    /// The crossings of the corner at local `apex` whose far corners `on` the cut are
    /// snapped to: at that far end, else the crossing in `rest` on that edge. `None` when
    /// an edge to an on-cut corner is split already or a crossing is missing.
    fn corner_crossings(
        &self,
        corners: &[u32; 4],
        apex: usize,
        on: &[bool; 4],
        rest: &[(usize, f32)],
    ) -> Option<Vec<(usize, f32)>> {
        let mut out = Vec::with_capacity(3);
        for v in (0..4).filter(|&v| v != apex) {
            let k = edge_index(apex, v);
            if on[v] {
                // Exactly at the vertex; never an edge split already (it would not snap).
                if self
                    .state
                    .splits
                    .contains_key(&sorted2(corners[apex], corners[v]))
                {
                    return None;
                }
                out.push((k, if TET_EDGES[k][0] == v { 0.0 } else { 1.0 }));
            } else {
                out.push(*rest.iter().find(|e| e.0 == k)?);
            }
        }
        Some(out)
    }

    /// The vertex a crossing at `t` from `a` on original edge `(a, b)` snaps to: none
    /// when snapping is off or the edge is split already, `a` within ε of it, `b`
    /// within ε of it. A function of the crossing only, so every tet of the edge's ring
    /// decides the same.
    fn snapped_vertex(&self, a: u32, b: u32, t: f32) -> Option<u32> {
        if !self.snap_to_vertex || self.state.splits.contains_key(&sorted2(a, b)) {
            return None;
        }
        if t <= self.snap {
            Some(a)
        } else if t >= 1.0 - self.snap {
            Some(b)
        } else {
            None
        }
    }

    /// Whether the triangle `tri` (corners or nodes on split edges of the original with
    /// `corners`) lies on one of the original's faces.
    fn on_original_face(&self, corners: &[u32; 4], tri: [u32; 3]) -> bool {
        const TOL: f32 = 1e-6;
        let Some(b) = tri
            .iter()
            .map(|&n| self.state.bary_in(corners, n))
            .collect::<Option<Vec<_>>>()
        else {
            return false;
        };
        (0..4).any(|k| b.iter().all(|w| w[k] <= TOL))
    }

    /// Whether every node of `tri` lies on local face `k` of the original with `corners`.
    #[inline]
    pub(super) fn tri_on_face(&self, corners: &[u32; 4], tri: &[u32; 3], k: usize) -> bool {
        tri.iter()
            .all(|&v| self.state.bary_in(corners, v).is_some_and(|b| b[k] <= 1e-6))
    }

    /// A corner case none of whose cut edges was split: every crossing snapped. When
    /// they snapped to the three far ends, the cut runs along the face opposite the apex
    /// (it separates the apex's side); otherwise (the cut passes through the apex or an
    /// edge only) nothing opens here.
    fn cut_along_face(&mut self, case: TetCase, corners: [u32; 4], cut_nodes: &[u32]) {
        let TetCase::Corner { apex } = case else {
            return;
        };
        let f = TET_FACES[apex as usize];
        let tri = [corners[f[0]], corners[f[1]], corners[f[2]]];
        debug_assert!(!tri.contains(&corners[apex as usize]));
        if tri.iter().all(|v| cut_nodes.contains(v)) {
            self.state.cut_faces.insert(sorted3(tri));
            self.tets_cut += 1;
            self.candidates.extend(tri);
        }
    }
}

/// An original under re-mesh, resolved after its cut edges were split: its record key,
/// corners and group, and the nodes on its cut edges.
struct Remeshing {
    key: VolumeKey,
    corners: [u32; 4],
    group: Option<u32>,
    /// The nodes on the cut edges, in split order.
    cut_nodes: Vec<u32>,
    /// The node on each local edge (`TET_EDGES`); `None` on an uncut one.
    edge_nodes: [Option<u32>; 6],
}

/// The cone loop a re-mesh goes on with, with the number of face points it was planned
/// through and whether the blade boundary's points were among them.
struct LoopChoice {
    planned: Result<ConeLoop, PartialOpening>,
    n_faces: usize,
    by_ends: bool,
}

/// The face point sets a partial cone is planned again with: `faces` with all of `ends`,
/// then (when there are several) with each of `ends` alone.
fn end_tries(faces: &[(usize, Vec3)], ends: &[(usize, Vec3)]) -> Vec<Vec<(usize, Vec3)>> {
    let mut tries: Vec<Vec<(usize, Vec3)>> = vec![faces.iter().chain(ends).copied().collect()];
    if ends.len() > 1 {
        tries.extend(ends.iter().map(|&e| faces.iter().copied().chain([e]).collect()));
    }
    tries
}

/// The far face of a corner case whose three far corners are all `cut` nodes (every
/// crossing snapped to the far ends): the cut runs along it, whatever the pieces split it
/// into.
fn snapped_far_face(case: TetCase, corners: &[u32; 4], cut: &HashSet<u32>) -> Option<usize> {
    let TetCase::Corner { apex } = case else {
        return None;
    };
    let k = apex as usize;
    TET_FACES[k]
        .iter()
        .all(|&i| cut.contains(&corners[i]))
        .then_some(k)
}

/// The crossings of `edges` that do not snap; `None` when one of them lies on an edge at
/// a corner `on` the cut.
fn unsnapped_crossings(
    edges: &[(usize, f32)],
    on: &[bool; 4],
    snapped: &[bool; 6],
) -> Option<Vec<(usize, f32)>> {
    let mut rest: Vec<(usize, f32)> = Vec::new();
    for &(k, t) in edges {
        let [i, j] = TET_EDGES[k];
        if snapped[k] {
            continue;
        }
        if on[i] || on[j] {
            return None;
        }
        rest.push((k, t));
    }
    Some(rest)
}
