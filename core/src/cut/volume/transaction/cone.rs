//! The cone re-mesh of an original: the cut loop on its faces (`cone_loop`), then the
//! original re-meshed as a cone from a centre node over its boundary triangulation, so
//! the loop spans cut faces (`cone_cut`).

use std::collections::{BTreeMap, BTreeSet};

use glam::Vec3;

use super::{PartialOpening, Source, TEMP_FLAGS, TetRef, VolumePlan, is_flat, sorted2, sorted3};
use crate::cut::volume::tet_cases::edge_index;
use crate::ids::INVALID;
use crate::mesh::geometry::{TET_FACES, tet_volume_f64};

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
        let mut current = if complete {
            [None; 4]
        } else {
            partial_face_points(edge_nodes, faces)?
        };
        let segs = self.loop_segments(corners, complete, edge_nodes, &mut current)?;
        if segs.is_empty() && !complete {
            return Err(PartialOpening::NothingToOpen);
        }
        let deg = loop_degrees(&segs, complete)?;
        if !complete {
            self.reaches_inside(&corners, &deg, &current)?;
        }
        Ok(ConeLoop { segs, current })
    }

    /// The loop's segments, face by face: a face's two cut edge nodes joined (through
    /// its face node if it has one), or its one cut edge node joined to the point
    /// `current` the blade pierced it at (a placeholder, `CONE_FP + face`). A face
    /// holding the segment between two cut edges drops its point from `current`.
    /// `FellBack` for a face no loop crosses that way. A case analysis per face, kept
    /// whole so the cases read side by side.
    fn loop_segments(
        &self,
        corners: [u32; 4],
        complete: bool,
        edge_nodes: &[Option<u32>; 6],
        current: &mut [Option<Vec3>; 4],
    ) -> Result<Vec<(u32, u32)>, PartialOpening> {
        let mut segs: Vec<(u32, u32)> = Vec::new();
        for k in 0..4 {
            let f = TET_FACES[k];
            let items = face_edge_nodes(edge_nodes, f);
            let old = self.state.face_nodes.get(&sorted3(f.map(|i| corners[i])));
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
                (2, false) => match old.copied() {
                    Some(o) => {
                        segs.push((items[0], o));
                        segs.push((o, items[1]));
                    }
                    None => segs.push((items[0], items[1])),
                },
                _ => return Err(PartialOpening::FellBack),
            }
        }
        Ok(segs)
    }

    /// A partial path must reach inside: the mean of its points `deg` (face points as
    /// recorded in `current`) off the original's faces, else `NothingToOpen` (the points
    /// all lie on one face); `FellBack` for a point not in the original.
    fn reaches_inside(
        &self,
        corners: &[u32; 4],
        deg: &BTreeMap<u32, usize>,
        current: &[Option<Vec3>; 4],
    ) -> Result<(), PartialOpening> {
        let mut sum = glam::Vec4::ZERO;
        for &n in deg.keys() {
            if n >= CONE_FP {
                let k = (n - CONE_FP) as usize;
                let fb = current[k].unwrap_or(Vec3::ZERO);
                for i in 0..3 {
                    sum[TET_FACES[k][i]] += fb[i];
                }
            } else {
                sum += self.state.bary_in(corners, n).ok_or(PartialOpening::FellBack)?;
            }
        }
        if (sum / deg.len() as f32).min_element() < 1e-3 {
            return Err(PartialOpening::NothingToOpen);
        }
        Ok(())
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
        let Some(site) = self.place_face_points(g, corners, complete, lp) else {
            return false;
        };
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return false,
        };
        let Some(cone) = self.plan_cone(&site, &pieces) else {
            return false;
        };
        let c = self.place_centre(&site, &cone.centre);
        self.remove_covered(&pieces, cone.centre.kept());
        self.insert_cone(g, cone, c);
        if complete {
            self.close_cone(g);
        }
        true
    }

    /// The cone site of group `g`: the face nodes of the loop's face points (new ones
    /// split the face and the tet across it) and the loop's segments with their
    /// placeholders resolved; `None` when a face point makes no node.
    fn place_face_points(
        &mut self,
        g: u32,
        corners: [u32; 4],
        complete: bool,
        lp: ConeLoop,
    ) -> Option<ConeSite> {
        let ConeLoop { segs, current } = lp;
        let mut fpn = [INVALID; 4];
        for k in 0..4 {
            if let Some(b) = current[k] {
                fpn[k] = self.split_face(g, corners, k, b)?;
            }
        }
        let res = |x: u32| {
            if x >= CONE_FP {
                fpn[(x - CONE_FP) as usize]
            } else {
                x
            }
        };
        let segs: Vec<(u32, u32)> = segs.into_iter().map(|(u, v)| (res(u), res(v))).collect();
        Some(ConeSite {
            g,
            corners,
            complete,
            fpn,
            segs,
        })
    }

    /// Checks the cone of `site` over the group's `pieces` and works out its tets, centre
    /// and cut edges; `None` when a segment is not a boundary edge, the centre would lie
    /// near a face, or a cone tet would be flat. Changes nothing.
    fn plan_cone(&self, site: &ConeSite, pieces: &[TetRef]) -> Option<ConeTets> {
        let boundary = self.group_boundary(&site.corners, pieces)?;
        let cut_edges = self.loop_cut_edges(&site.corners, &site.segs, &boundary)?;
        let centre = self.cone_centre(site)?;
        let children = self.cone_children(&boundary, &centre)?;
        Some(ConeTets {
            children,
            centre,
            cut_edges,
        })
    }

    /// The group's boundary triangles: faces of its `pieces` on the original's faces;
    /// `None` when a node is not in the original.
    fn group_boundary(&self, corners: &[u32; 4], pieces: &[TetRef]) -> Option<Vec<BoundaryTri>> {
        const TOL: f32 = 1e-6;
        let mut boundary: Vec<BoundaryTri> = Vec::new();
        for &r in pieces {
            let n = self.nodes_of(r);
            for (k, f) in TET_FACES.iter().enumerate() {
                let tri = f.map(|i| n[i]);
                let mut b = [glam::Vec4::ZERO; 3];
                for i in 0..3 {
                    b[i] = self.state.bary_in(corners, tri[i])?;
                }
                if (0..4).any(|v| b.iter().all(|w| w[v] <= TOL)) {
                    boundary.push(BoundaryTri {
                        piece: r,
                        face: k,
                        tri,
                        bary: b,
                    });
                }
            }
        }
        Some(boundary)
    }

    /// The boundary edges the loop's `segs` run along (an edge of the boundary
    /// triangulation, or of copies of its nodes, made where an earlier step opened the
    /// cut); `None` when a segment is none.
    fn loop_cut_edges(
        &self,
        corners: &[u32; 4],
        segs: &[(u32, u32)],
        boundary: &[BoundaryTri],
    ) -> Option<BTreeSet<[u32; 2]>> {
        let close = |a: glam::Vec4, b: glam::Vec4| (a - b).abs().max_element() <= 1e-5;
        let mut cut_edges: BTreeSet<[u32; 2]> = BTreeSet::new();
        for &(u, v) in segs {
            let bu = self.state.bary_in(corners, u)?;
            let bv = self.state.bary_in(corners, v)?;
            let mut any = false;
            for t in boundary {
                let b = &t.bary;
                for (i, j) in [(0, 1), (1, 2), (2, 0)] {
                    if (close(b[i], bu) && close(b[j], bv)) || (close(b[i], bv) && close(b[j], bu)) {
                        cut_edges.insert(sorted2(t.tri[i], t.tri[j]));
                        any = true;
                    }
                }
            }
            if !any {
                return None;
            }
        }
        Some(cut_edges)
    }

    /// The centre: kept from an earlier cone, else on the blade (partial: the mean of
    /// two face nodes) or at the mean of the loop's nodes; `None` when that lies within
    /// 1e-3 (barycentric) of a face.
    fn cone_centre(&self, site: &ConeSite) -> Option<Centre> {
        if let Some(&c) = self.state.centers.get(&site.g) {
            return Some(Centre::Kept {
                node: c,
                rest: self.rest(c),
            });
        }
        let fps: Vec<u32> = site.fpn.iter().copied().filter(|&n| n != INVALID).collect();
        let pts: Vec<u32> = if site.complete || fps.len() < 2 {
            let mut v: Vec<u32> = site.segs.iter().flat_map(|&(u, v)| [u, v]).collect();
            v.sort_unstable();
            v.dedup();
            v
        } else {
            fps
        };
        let mut w = glam::Vec4::ZERO;
        for &p in &pts {
            w += self.state.bary_in(&site.corners, p).unwrap_or(glam::Vec4::ZERO);
        }
        w /= pts.len() as f32;
        if w.min_element() < 1e-3 {
            return None;
        }
        let rest: Vec3 = (0..4).map(|k| self.rest(site.corners[k]) * w[k]).sum();
        Some(Centre::New { rest, bary: w })
    }

    /// Cone tets: each boundary triangle with the centre (`None`) in place of the
    /// piece's opposite vertex (same side of the face, so the same orientation), but
    /// those of pieces already coned from a kept centre; `None` when one would be flat.
    fn cone_children(&self, boundary: &[BoundaryTri], centre: &Centre) -> Option<Vec<[Option<u32>; 4]>> {
        let existing = centre.kept();
        let mut cone: Vec<[Option<u32>; 4]> = Vec::new();
        for t in boundary {
            let n = self.nodes_of(t.piece);
            if existing.is_some_and(|c| n.contains(&c)) {
                continue;
            }
            let mut p = n.map(|v| self.rest(v));
            p[t.face] = centre.rest();
            let vol = tet_volume_f64(p[0], p[1], p[2], p[3]);
            if is_flat(vol, &p, 1e-9) {
                return None;
            }
            let mut child = n.map(Some);
            child[t.face] = None;
            cone.push(child);
        }
        Some(cone)
    }

    /// The centre's node (a new one inside the original for a new centre), recorded as
    /// the group's.
    fn place_centre(&mut self, site: &ConeSite, centre: &Centre) -> u32 {
        let c = match *centre {
            Centre::Kept { node, .. } => node,
            Centre::New { bary, .. } => {
                let c = self.new_node(Source::Combo {
                    n: site.corners,
                    w: bary.to_array(),
                });
                self.state.interior_of.insert(c, bary);
                c
            }
        };
        self.state.centers.insert(site.g, c);
        c
    }

    /// Removes every piece not already a cone of the kept centre `existing` (one wholly
    /// inside has no boundary triangle: the cone covers it too).
    fn remove_covered(&mut self, pieces: &[TetRef], existing: Option<u32>) {
        let gone: Vec<TetRef> = pieces
            .iter()
            .copied()
            .filter(|&r| !existing.is_some_and(|c| self.nodes_of(r).contains(&c)))
            .collect();
        for &r in &gone {
            self.remove(r);
        }
    }

    /// Inserts the cone tets of centre `c` as temporary pieces of group `g`, marks the
    /// cut faces `(c, u, v)` and makes the front's nodes candidates.
    fn insert_cone(&mut self, g: u32, cone: ConeTets, c: u32) {
        for child in cone.children {
            self.insert(child.map(|v| v.unwrap_or(c)), TEMP_FLAGS, Some(g));
            self.temporary_created += 1;
        }
        for e in &cone.cut_edges {
            self.state.cut_faces.insert(sorted3([c, e[0], e[1]]));
            self.candidates.extend(*e);
        }
        self.candidates.insert(c);
    }

    /// A complete case's cone closes the loop: the group's pieces become permanent and
    /// the group dissolves.
    fn close_cone(&mut self, g: u32) {
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => Vec::new(),
        };
        self.make_permanent(&pieces);
        self.groups.insert(g, None);
        self.tets_cut += 1;
        self.tets_created += pieces.len();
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

/// A cone re-mesh under way: group `g` and its original's corners, whether the case is
/// complete, the face node on each local face (`INVALID` where none) and the loop's
/// segments.
struct ConeSite {
    g: u32,
    corners: [u32; 4],
    complete: bool,
    fpn: [u32; 4],
    segs: Vec<(u32, u32)>,
}

/// A boundary triangle of a group: local face `face` of piece `piece`, its nodes and their
/// barycentric coordinates in the original.
struct BoundaryTri {
    piece: TetRef,
    face: usize,
    tri: [u32; 3],
    bary: [glam::Vec4; 3],
}

/// A cone's centre: kept from an earlier cone, or a new node at `bary` in the original.
#[derive(Clone, Copy)]
enum Centre {
    Kept { node: u32, rest: Vec3 },
    New { rest: Vec3, bary: glam::Vec4 },
}

impl Centre {
    /// The rest position.
    fn rest(&self) -> Vec3 {
        match *self {
            Centre::Kept { rest, .. } | Centre::New { rest, .. } => rest,
        }
    }

    /// The kept centre's node.
    fn kept(&self) -> Option<u32> {
        match *self {
            Centre::Kept { node, .. } => Some(node),
            Centre::New { .. } => None,
        }
    }
}

/// A checked cone: its tets (the centre `None`), centre and cut edges.
struct ConeTets {
    children: Vec<[Option<u32>; 4]>,
    centre: Centre,
    cut_edges: BTreeSet<[u32; 2]>,
}

/// The face points of a partial case its loop keeps: `faces`, less those on a face two
/// of whose edges are cut (it holds the segment between them); `FellBack` when more than
/// two remain.
fn partial_face_points(
    edge_nodes: &[Option<u32>; 6],
    faces: &[(usize, Vec3)],
) -> Result<[Option<Vec3>; 4], PartialOpening> {
    let mut current: [Option<Vec3>; 4] = [None; 4];
    for &(k, b) in faces {
        current[k] = Some(b);
    }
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
    Ok(current)
}

/// The distinct nodes on the cut edges of face `f`, in edge order.
fn face_edge_nodes(edge_nodes: &[Option<u32>; 6], f: [usize; 3]) -> Vec<u32> {
    let mut items: Vec<u32> = Vec::new();
    for (i, j) in [(0, 1), (1, 2), (2, 0)] {
        if let Some(n) = edge_nodes[edge_index(f[i], f[j])]
            && !items.contains(&n)
        {
            items.push(n);
        }
    }
    items
}

/// The degree of each node of `segs` when they form one path (partial) or one cycle
/// (`complete`) with every face point an end; `FellBack` otherwise, `NothingToOpen` for a
/// partial path of one segment.
fn loop_degrees(segs: &[(u32, u32)], complete: bool) -> Result<BTreeMap<u32, usize>, PartialOpening> {
    let mut deg: BTreeMap<u32, usize> = BTreeMap::new();
    for &(u, v) in segs {
        *deg.entry(u).or_default() += 1;
        *deg.entry(v).or_default() += 1;
    }
    let ends = deg.values().filter(|&&d| d == 1).count();
    let fp_ok = deg.iter().all(|(&n, &d)| n < CONE_FP || d == 1);
    let shape_ok = if complete { ends == 0 } else { ends == 2 };
    if !fp_ok || !shape_ok || deg.values().any(|&d| d > 2) || !connected(segs) {
        return Err(PartialOpening::FellBack);
    }
    if segs.len() < if complete { 3 } else { 2 } {
        return Err(if complete {
            PartialOpening::FellBack
        } else {
            PartialOpening::NothingToOpen
        });
    }
    Ok(deg)
}
