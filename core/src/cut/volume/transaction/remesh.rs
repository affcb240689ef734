//! The re-mesh of one record: its cut edges split in the split rule's order, then a cone
//! (partial cases, and originals with face nodes or a centre) or the cut faces of a
//! complete case marked on its pieces; and the effective case of a record whose
//! crossings snap to vertices.

use std::collections::HashSet;

use glam::Vec3;

use super::{PartialOpening, TetRef, VolumePlan, sorted2, sorted3};
use crate::cut::volume::record::VolumeKey;
use crate::cut::volume::tet_cases::{TetCase, edge_index};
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
        let Some((key, corners)) = self.resolve(key) else {
            return false;
        };
        self.last_key = key;
        let mut cut_nodes = Vec::new();
        let mut edge_nodes: [Option<u32>; 6] = [None; 6];
        // Decreasing (max, min) id order: the quad diagonal through the smallest id.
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
        let (key, corners) = self.resolve(key).unwrap_or((key, corners));
        let group = match key {
            VolumeKey::Group(g) => Some(g),
            VolumeKey::Tet(s) => self.transfers.get(&s).copied(),
        };
        let has_face_nodes = TET_FACES.iter().any(|f| {
            self.state
                .face_nodes
                .contains_key(&sorted3(f.map(|i| corners[i])))
        });
        let has_center = group.is_some_and(|g| self.state.centers.contains_key(&g));
        let partial = match case {
            TetCase::Partial(kind) => Some(kind),
            _ => None,
        };
        if partial.is_some() || has_face_nodes || has_center {
            let mut planned = self.cone_loop(corners, partial.is_none(), &edge_nodes, faces);
            let mut n_faces = faces.len();
            let mut by_ends = false;
            if partial.is_some()
                && !ends.is_empty()
                && planned.as_ref().err() == Some(&PartialOpening::NothingToOpen)
            {
                // All of them, else each alone (in face order): the first that spans a
                // path wins; a fallback only when none opens.
                let mut tries: Vec<Vec<(usize, Vec3)>> = vec![faces.iter().chain(ends).copied().collect()];
                if ends.len() > 1 {
                    tries.extend(ends.iter().map(|&e| faces.iter().copied().chain([e]).collect()));
                }
                for all in tries {
                    let with_ends = self.cone_loop(corners, false, &edge_nodes, &all);
                    if with_ends.as_ref().err() == Some(&PartialOpening::NothingToOpen) {
                        continue;
                    }
                    let ok = with_ends.is_ok();
                    if !by_ends || ok {
                        planned = with_ends;
                        n_faces = all.len();
                        by_ends = true;
                    }
                    if ok {
                        break;
                    }
                }
            }
            #[cfg(test)]
            let planned = if self.two_face_points_only && partial.is_some() && (n_faces != 2 || by_ends) {
                Err(PartialOpening::NothingToOpen)
            } else {
                planned
            };
            let outcome = match planned {
                Ok(lp) => {
                    let r = match group {
                        Some(g) => g,
                        None => match key {
                            VolumeKey::Tet(s) => self.ensure_group(TetRef::Slot(s)),
                            VolumeKey::Group(g) => g,
                        },
                    };
                    if self.cone_cut(r, corners, partial.is_none(), lp) {
                        PartialOpening::Opened
                    } else {
                        PartialOpening::FellBack
                    }
                }
                Err(o) => o,
            };
            if let Some(kind) = partial {
                *self
                    .partial_outcomes
                    .entry((kind, n_faces as u8, outcome))
                    .or_default() += 1;
            }
            if by_ends && outcome == PartialOpening::Opened {
                self.end_openings += 1;
            }
            match outcome {
                PartialOpening::Opened => return true,
                PartialOpening::FellBack => self.cone_fallbacks += 1,
                PartialOpening::NothingToOpen => {}
            }
        }
        if !case.is_complete() {
            return true;
        }
        // The original is a group now (at least one of its edges is split), or a plain
        // tet every crossing of which snapped to a vertex: the cut runs along its face.
        let g = match key {
            VolumeKey::Group(g) => g,
            VolumeKey::Tet(s) => match self.transfers.get(&s) {
                Some(&g) => g,
                None => {
                    self.cut_along_face(case, corners, &cut_nodes);
                    return true;
                }
            },
        };
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return true,
        };
        let cut: HashSet<u32> = cut_nodes.iter().copied().collect();
        // Every crossing of a corner snapped to the far ends: the cut runs along the
        // face opposite the apex, whatever the pieces split it into.
        let along = match case {
            TetCase::Corner { apex } => {
                let k = apex as usize;
                TET_FACES[k]
                    .iter()
                    .all(|&i| cut.contains(&corners[i]))
                    .then_some(k)
            }
            _ => None,
        };
        let mut found = false;
        for &r in &pieces {
            let n = self.nodes_of(r);
            for f in TET_FACES {
                let tri = [n[f[0]], n[f[1]], n[f[2]]];
                if let Some(k) = along
                    && tri
                        .iter()
                        .all(|&v| self.state.bary_in(&corners, v).is_some_and(|b| b[k] <= 1e-6))
                {
                    self.state.cut_faces.insert(sorted3(tri));
                    self.candidates.extend(tri);
                    found = true;
                    continue;
                }
                // A face on one of the original's own faces is not part of its cut
                // polygon (it only arises with snapped vertices): marking it would
                // separate two pieces on the same side.
                if tri.iter().all(|v| cut.contains(v)) && !self.on_original_face(&corners, tri) {
                    self.state.cut_faces.insert(sorted3(tri));
                    found = true;
                }
            }
        }
        // The pieces become permanent tets (pieces from earlier steps re-inserted).
        self.make_permanent(&pieces);
        self.groups.insert(g, None);
        if !found {
            // Snapping put the whole cut polygon on one of the original's faces: the cut
            // runs along that face's triangles whose corners are all cut nodes.
            let on: Vec<glam::Vec4> = cut
                .iter()
                .filter_map(|&v| self.state.bary_in(&corners, v))
                .collect();
            let face = (0..4).find(|&k| on.len() == cut.len() && on.iter().all(|b| b[k] <= 1e-6));
            if let Some(k) = face {
                for &r in &pieces {
                    let n = self.nodes_of(r);
                    for f in TET_FACES {
                        let tri = [n[f[0]], n[f[1]], n[f[2]]];
                        let on_k = tri
                            .iter()
                            .all(|&v| self.state.bary_in(&corners, v).is_some_and(|b| b[k] <= 1e-6));
                        if on_k && tri.iter().all(|v| cut.contains(v)) {
                            self.state.cut_faces.insert(sorted3(tri));
                            found = true;
                        }
                    }
                }
            }
        }
        if found {
            self.tets_cut += 1;
        }
        self.tets_created += pieces.len();
        self.candidates.extend(cut_nodes);
        true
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
        let mut on = [false; 4];
        let mut snapped = [false; 6];
        for &(k, t) in edges {
            let [i, j] = TET_EDGES[k];
            if let Some(x) = self.snapped_vertex(corners[i], corners[j], t) {
                on[if x == corners[i] { i } else { j }] = true;
                snapped[k] = true;
            }
        }
        if !on.iter().any(|&b| b) {
            return None;
        }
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
        Some((TetCase::Corner { apex: apex as u8 }, out))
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
