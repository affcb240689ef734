//! The cone re-mesh of an original: the cut loop on its faces (`cone_loop`), then the
//! original re-meshed as a cone from a centre node over its boundary triangulation, so
//! the loop spans cut faces (`cone_cut`).

use std::collections::{BTreeMap, BTreeSet};

use glam::Vec3;

use super::{PartialOpening, Source, TEMP_FLAGS, TetRef, VolumePlan, sorted2, sorted3};
use crate::cut::volume::tet_cases::edge_index;
use crate::ids::INVALID;
use crate::mesh::geometry::{TET_EDGES, TET_FACES, tet_volume_f64};

impl VolumePlan<'_> {
    /// The cut loop of an original on its faces, before any change: the segments (cut
    /// edge nodes joined along each face, through an existing face node, or to the
    /// point where the active edge pierced the face), with the pierced faces. A complete
    /// case must give one cycle; a partial one a single path, whose ends are face points
    /// or edge nodes whose other face the cut leaves at an unrecorded point (the path of
    /// the blade's end inside the tet). `NothingToOpen` when a partial path spans no
    /// triangle inside the original (all its points on one face), `FellBack` when the
    /// segments are not one path or cycle.
    pub(super) fn cone_loop(
        &self,
        corners: [u32; 4],
        complete: bool,
        edge_nodes: &[Option<u32>; 6],
        faces: &[(usize, Vec3)],
    ) -> Result<ConeLoop, PartialOpening> {
        let mut current: [Option<Vec3>; 4] = [None; 4];
        if !complete {
            for &(k, b) in faces {
                current[k] = Some(b);
            }
            // A face whose two edges are cut holds the segment between them (its point is
            // dropped below): it does not count.
            for (k, f) in TET_FACES.iter().enumerate() {
                let cut = [(0, 1), (1, 2), (2, 0)]
                    .iter()
                    .filter(|&&(i, j)| edge_nodes[edge_index(f[i], f[j])].is_some())
                    .count();
                if cut == 2 {
                    current[k] = None;
                }
            }
            if current.iter().flatten().count() > 2 {
                return Err(PartialOpening::FellBack);
            }
        }
        // The loop's segments, face by face.
        let mut segs: Vec<(u32, u32)> = Vec::new();
        for k in 0..4 {
            let f = TET_FACES[k];
            let mut items: Vec<u32> = Vec::new();
            for (i, j) in [(0, 1), (1, 2), (2, 0)] {
                if let Some(n) = edge_nodes[edge_index(f[i], f[j])]
                    && !items.contains(&n)
                {
                    items.push(n);
                }
            }
            let old = self
                .state
                .face_nodes
                .get(&sorted3(f.map(|i| corners[i])))
                .copied();
            // A face whose two edges are cut holds the segment between them; a point
            // the blade pierced it at (an earlier position) is not a front there.
            if items.len() == 2 {
                current[k] = None;
            }
            match (items.len(), current[k].is_some()) {
                (0, false) => {}
                (1, false) if corners.contains(&items[0]) => {}
                // The cut leaves the tet through this face at a point not recorded.
                (1, false) if !complete => {}
                (1, true) => segs.push((items[0], CONE_FP + k as u32)),
                (2, false) => match old {
                    Some(o) => {
                        segs.push((items[0], o));
                        segs.push((o, items[1]));
                    }
                    None => segs.push((items[0], items[1])),
                },
                _ => return Err(PartialOpening::FellBack),
            }
        }
        if segs.is_empty() && !complete {
            return Err(PartialOpening::NothingToOpen);
        }
        // One path (partial) or one cycle (complete): degrees and connectivity.
        let mut deg: BTreeMap<u32, usize> = BTreeMap::new();
        for &(u, v) in &segs {
            *deg.entry(u).or_default() += 1;
            *deg.entry(v).or_default() += 1;
        }
        let ends = deg.values().filter(|&&d| d == 1).count();
        let fp_ok = deg.iter().all(|(&n, &d)| n < CONE_FP || d == 1);
        let shape_ok = if complete { ends == 0 } else { ends == 2 };
        if !fp_ok || !shape_ok || deg.values().any(|&d| d > 2) || !connected(&segs) {
            return Err(PartialOpening::FellBack);
        }
        if segs.len() < if complete { 3 } else { 2 } {
            return Err(if complete {
                PartialOpening::FellBack
            } else {
                PartialOpening::NothingToOpen
            });
        }
        // A partial path must reach inside: the mean of its points (face points as
        // recorded) off the original's faces, or the points all lie on one face.
        if !complete {
            let mut sum = glam::Vec4::ZERO;
            for &n in deg.keys() {
                if n >= CONE_FP {
                    let k = (n - CONE_FP) as usize;
                    let fb = current[k].unwrap_or(Vec3::ZERO);
                    for i in 0..3 {
                        sum[TET_FACES[k][i]] += fb[i];
                    }
                } else {
                    sum += self.state.bary_in(&corners, n).ok_or(PartialOpening::FellBack)?;
                }
            }
            if (sum / deg.len() as f32).min_element() < 1e-3 {
                return Err(PartialOpening::NothingToOpen);
            }
        }
        Ok(ConeLoop { segs, current })
    }

    /// Re-meshes the original of group `g` as a cone from a centre node over its
    /// boundary triangulation, so the cut loop `lp` on its faces (see [`Self::cone_loop`])
    /// spans cut faces `(centre, u, v)`. A partial case (the blade still in the tet, or
    /// its end's path through it) puts the centre on the blade between its two pierce
    /// points, or at the mean of the path's points when the blade pierced one face or
    /// none: the face points become nodes on their faces (the neighbour across each
    /// re-meshed to contain it), the crack front runs from one end of the path through
    /// the centre to the other, and the cut opens up to it. A complete case (an original
    /// coned or with face nodes before) closes the loop and dissolves the group. `false`
    /// (nothing opened; splits, and face nodes made, kept) when a segment is not an edge
    /// of the group's boundary triangulation, or a cone tet would be flat.
    pub(super) fn cone_cut(&mut self, g: u32, corners: [u32; 4], complete: bool, lp: ConeLoop) -> bool {
        const FP: u32 = CONE_FP;
        let ConeLoop { segs, current } = lp;
        // Face nodes (new ones split the face and the tet across it).
        let mut fpn = [INVALID; 4];
        for k in 0..4 {
            if let Some(b) = current[k] {
                match self.split_face(g, corners, k, b) {
                    Some(n) => fpn[k] = n,
                    None => return false,
                }
            }
        }
        let res = |x: u32| if x >= FP { fpn[(x - FP) as usize] } else { x };
        let segs: Vec<(u32, u32)> = segs.into_iter().map(|(u, v)| (res(u), res(v))).collect();
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return false,
        };
        // The group's boundary triangles (faces of pieces on the original's faces).
        const TOL: f32 = 1e-6;
        let mut boundary: Vec<(TetRef, usize, [u32; 3], [glam::Vec4; 3])> = Vec::new();
        for &r in &pieces {
            let n = self.nodes_of(r);
            for (k, f) in TET_FACES.iter().enumerate() {
                let tri = f.map(|i| n[i]);
                let mut b = [glam::Vec4::ZERO; 3];
                for i in 0..3 {
                    match self.state.bary_in(&corners, tri[i]) {
                        Some(x) => b[i] = x,
                        None => return false,
                    }
                }
                if (0..4).any(|v| b.iter().all(|w| w[v] <= TOL)) {
                    boundary.push((r, k, tri, b));
                }
            }
        }
        // Each segment must be an edge of the boundary triangulation (or of copies of
        // its nodes, made where an earlier step opened the cut).
        let close = |a: glam::Vec4, b: glam::Vec4| (a - b).abs().max_element() <= 1e-5;
        let mut cut_edges: BTreeSet<[u32; 2]> = BTreeSet::new();
        for &(u, v) in &segs {
            let (Some(bu), Some(bv)) = (self.state.bary_in(&corners, u), self.state.bary_in(&corners, v))
            else {
                return false;
            };
            let mut any = false;
            for (_, _, tri, b) in &boundary {
                for (i, j) in [(0, 1), (1, 2), (2, 0)] {
                    if (close(b[i], bu) && close(b[j], bv)) || (close(b[i], bv) && close(b[j], bu)) {
                        cut_edges.insert(sorted2(tri[i], tri[j]));
                        any = true;
                    }
                }
            }
            if !any {
                return false;
            }
        }
        // The centre: kept from an earlier cone, else on the blade (partial) or at the
        // loop's mean (complete).
        let existing = self.state.centers.get(&g).copied();
        let (center_rest, center_bary) = match existing {
            Some(c) => (self.rest(c), None),
            None => {
                let fps: Vec<u32> = fpn.iter().copied().filter(|&n| n != INVALID).collect();
                let pts: Vec<u32> = if complete || fps.len() < 2 {
                    let mut v: Vec<u32> = segs.iter().flat_map(|&(u, v)| [u, v]).collect();
                    v.sort_unstable();
                    v.dedup();
                    v
                } else {
                    fps
                };
                let mut w = glam::Vec4::ZERO;
                for &p in &pts {
                    w += self.state.bary_in(&corners, p).unwrap_or(glam::Vec4::ZERO);
                }
                w /= pts.len() as f32;
                if w.min_element() < 1e-3 {
                    return false;
                }
                let rest: Vec3 = (0..4).map(|k| self.rest(corners[k]) * w[k]).sum();
                (rest, Some(w))
            }
        };
        // Cone tets: each boundary triangle with the centre in place of the piece's
        // opposite vertex (same side of the face, so the same orientation).
        let mut cone: Vec<(TetRef, [Option<u32>; 4])> = Vec::new();
        for &(r, k, _, _) in &boundary {
            let n = self.nodes_of(r);
            if existing.is_some_and(|c| n.contains(&c)) {
                continue;
            }
            let mut p = n.map(|v| self.rest(v));
            p[k] = center_rest;
            let vol = tet_volume_f64(p[0], p[1], p[2], p[3]);
            let l = TET_EDGES
                .iter()
                .map(|e| (p[e[0]] - p[e[1]]).length() as f64)
                .fold(0.0, f64::max);
            if vol.is_nan() || vol <= 1e-9 * l * l * l {
                return false;
            }
            let mut child = n.map(Some);
            child[k] = None;
            cone.push((r, child));
        }
        let c = match (existing, center_bary) {
            (Some(c), _) => c,
            (None, Some(w)) => {
                let c = self.new_node(Source::Combo {
                    n: corners,
                    w: w.to_array(),
                });
                self.state.interior_of.insert(c, w);
                c
            }
            (None, None) => return false,
        };
        self.state.centers.insert(g, c);
        // Every piece not already a cone of the centre goes (one wholly inside has no
        // boundary triangle: the cone covers it too).
        let gone: Vec<TetRef> = pieces
            .iter()
            .copied()
            .filter(|&r| !existing.is_some_and(|c| self.nodes_of(r).contains(&c)))
            .collect();
        for &r in &gone {
            self.remove(r);
        }
        for (_, child) in cone {
            self.insert(child.map(|v| v.unwrap_or(c)), TEMP_FLAGS, Some(g));
            self.temporary_created += 1;
        }
        for e in &cut_edges {
            self.state.cut_faces.insert(sorted3([c, e[0], e[1]]));
            self.candidates.extend(*e);
        }
        self.candidates.insert(c);
        if complete {
            let pieces = match self.groups.get(&g) {
                Some(Some((_, p))) => p.clone(),
                _ => Vec::new(),
            };
            self.make_permanent(&pieces);
            self.groups.insert(g, None);
            self.tets_cut += 1;
            self.tets_created += pieces.len();
        }
        true
    }
}

/// Placeholder ids of face points in a planned cone loop: `CONE_FP + local face`.
const CONE_FP: u32 = u32::MAX - 8;

/// A cone loop planned by `VolumePlan::cone_loop`: segments (face points as
/// placeholders) and the face points kept, per local face.
pub(super) struct ConeLoop {
    segs: Vec<(u32, u32)>,
    current: [Option<Vec3>; 4],
}

/// Whether the segments form one connected graph.
fn connected(segs: &[(u32, u32)]) -> bool {
    let Some(&(start, _)) = segs.first() else {
        return true;
    };
    let mut seen: BTreeSet<u32> = BTreeSet::from([start]);
    let mut grew = true;
    while grew {
        grew = false;
        for &(u, v) in segs {
            if seen.contains(&u) != seen.contains(&v) {
                seen.insert(u);
                seen.insert(v);
                grew = true;
            }
        }
    }
    segs.iter().all(|(u, _)| seen.contains(u))
}
