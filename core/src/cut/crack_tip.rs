//! Crack tips: the temporary re-mesh of a neighbour so that it contains the node where a
//! cut left a triangle.
//!
//! When a re-mesh leaves a triangle through an interior edge, the exit point stays one
//! node (the crack tip) and the triangle across that edge is split into pieces that
//! contain it: a [`TempGroup`]. Pieces are flagged [`ElementFlags::TEMPORARY`], their
//! edges that are not on the original's boundary `EXCLUDED_BASE << k` (not tested for
//! intersection). Hits on pieces are mapped back to the original triangle's local
//! numbering, so when the tool passes through, the original is re-meshed from its own
//! record, with the existing tip as its entry point (which is then duplicated).
//!
//! A group stores only its pieces with the barycentric coordinates of their corners in
//! the original: its corners and tips are read back from the live pieces, so node
//! duplications by neighbouring re-meshes (which relabel pieces in place) keep it valid.

use glam::Vec3;

use std::collections::{BTreeMap, HashMap};

use glam::Vec2;

use crate::cut::planner::{Planner, PolyVert, boundary_loop, excluded_flags, on_edges, resolve, sorted2};
use crate::cut::record::{CutHit, RecordKey};
use crate::cut::transaction::{CutError, NewSource, PlannedGroup};
use crate::cut::triangulate::{TriangleFrame, ear_clip};
use crate::mesh::elements::{ElementFlags, TriangleSet};
use crate::mesh::nodes::NodeFlags;

/// One piece of a temporarily re-meshed original triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// Triangle slot of the piece.
    pub slot: usize,
    /// Barycentric coordinates (in the original) of the piece's three corners.
    pub bary: [Vec3; 3],
    /// For each local edge of the piece, the original edge it lies on (`None`: internal,
    /// excluded from intersection tests).
    pub on_edge: [Option<u8>; 3],
}

/// A point on an original edge of a group, held by an existing node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tip {
    /// Original local edge.
    pub edge: u8,
    /// Parameter along it.
    pub t: f32,
    /// The node.
    pub node: u32,
}

/// An original triangle temporarily re-meshed around one or more crack tips.
#[derive(Clone, Debug, PartialEq)]
pub struct TempGroup {
    /// The pieces.
    pub pieces: Vec<Piece>,
    /// Flags of the original triangle (kept for its permanent re-mesh).
    pub original_flags: ElementFlags,
}

/// Which original edge a barycentric point lies on strictly inside, if any.
pub fn edge_of_bary(b: Vec3) -> Option<(u8, f32)> {
    let a = b.to_array();
    let tol = 1e-6;
    for k in 0..3 {
        let opp = (k + 2) % 3;
        if a[opp].abs() <= tol && a[k] > tol && a[(k + 1) % 3] > tol {
            return Some((k as u8, a[(k + 1) % 3]));
        }
    }
    None
}

impl TempGroup {
    /// The original's corner nodes, read from the live pieces.
    pub fn corners(&self, tris: &TriangleSet) -> Option<[u32; 3]> {
        let mut c = [u32::MAX; 3];
        for p in &self.pieces {
            let n = tris.get(p.slot);
            for (v, b) in p.bary.iter().enumerate() {
                for k in 0..3 {
                    if b.to_array()[k] > 1.0 - 1e-6 {
                        c[k] = n[v];
                    }
                }
            }
        }
        c.iter().all(|&n| n != u32::MAX).then_some(c)
    }

    /// The tips on the original's edges, read from the live pieces, sorted by edge and t.
    pub fn tips(&self, tris: &TriangleSet) -> Vec<Tip> {
        let mut out: Vec<Tip> = Vec::new();
        for p in &self.pieces {
            let n = tris.get(p.slot);
            for (v, b) in p.bary.iter().enumerate() {
                if let Some((edge, t)) = edge_of_bary(*b)
                    && !out.iter().any(|q| q.node == n[v])
                {
                    out.push(Tip { edge, t, node: n[v] });
                }
            }
        }
        out.sort_by(|a, b| (a.edge, a.t).partial_cmp(&(b.edge, b.t)).unwrap());
        out
    }

    /// The piece in `slot`, if it belongs to this group.
    pub fn piece(&self, slot: usize) -> Option<&Piece> {
        self.pieces.iter().find(|p| p.slot == slot)
    }
}

/// A hit on a piece, mapped to the original's local numbering: `None` for hits on
/// internal (excluded) edges.
pub fn map_piece_hit(piece: &Piece, hit: &CutHit) -> Option<MappedHit> {
    match *hit {
        CutHit::Edge { local_edge, t, s, .. } => {
            let k = local_edge as usize;
            let j = piece.on_edge[k]?;
            let b = piece.bary[k].lerp(piece.bary[(k + 1) % 3], t);
            Some(MappedHit::Edge {
                edge: j,
                t: b.to_array()[(j as usize + 1) % 3],
                s,
            })
        }
        CutHit::Face { bary, .. } => {
            let b = piece.bary[0] * bary[0] + piece.bary[1] * bary[1] + piece.bary[2] * bary[2];
            Some(MappedHit::Face(b))
        }
        CutHit::FaceAt { bary, s, .. } => {
            let b = piece.bary[0] * bary[0] + piece.bary[1] * bary[1] + piece.bary[2] * bary[2];
            Some(MappedHit::FaceAt { bary: b, s })
        }
    }
}

/// A hit in the original triangle's local numbering.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MappedHit {
    /// Edge crossing.
    Edge {
        /// Original local edge.
        edge: u8,
        /// Parameter along it.
        t: f32,
        /// Time within the step.
        s: f32,
    },
    /// Face point (barycentric in the original).
    Face(Vec3),
    /// Face point where the sweep began or ended, at time `s` of the step.
    FaceAt {
        /// Barycentric in the original.
        bary: Vec3,
        /// Time within the step.
        s: f32,
    },
}

/// Nodes by rest position (its bit pattern), to find an opened cut's other lip: that
/// lip's nodes are copies of this lip's (`NewSource::Copy`, the same rest position bit
/// for bit) or the same node. Kept by the cutter and brought up to date before each
/// re-mesh; nodes are only ever appended and material coordinates never change, so
/// each update indexes only the nodes added since the last one.
#[derive(Clone, Debug, Default)]
pub struct RestIndex {
    covered: usize,
    nodes: HashMap<[u32; 3], Vec<u32>>,
}

impl RestIndex {
    /// Indexes the nodes of `rest` not indexed yet (all of them if `rest` is shorter
    /// than what is indexed: another object).
    pub(crate) fn update(&mut self, rest: &[Vec3]) {
        if rest.len() < self.covered {
            *self = Self::default();
        }
        for (i, r) in rest.iter().enumerate().skip(self.covered) {
            self.nodes
                .entry(r.to_array().map(f32::to_bits))
                .or_default()
                .push(i as u32);
        }
        self.covered = rest.len();
    }

    /// The nodes at rest position `r`, ascending.
    pub(crate) fn at(&self, r: Vec3) -> &[u32] {
        self.nodes
            .get(&r.to_array().map(f32::to_bits))
            .map_or(&[], Vec::as_slice)
    }
}

/// The other lip of an opened cut at boundary edge `a–b`: a live triangle (not removed
/// by the plan) with a boundary edge `a'–b'` whose ends coincide with `a` and `b` at rest
/// (copies of them, or `a` or `b` itself where the cut ends at a crack tip), returned as
/// (slot, `a'`, `b'`). The candidates for `a'` come from the cutter's [`RestIndex`]
/// (local: the copies of `a`), not from a scan of every node.
fn twin_lip(pl: &Planner<'_>, a: u32, b: u32) -> Option<(usize, u32, u32)> {
    let obj = pl.obj;
    let n = obj.nodes().len() as u32;
    if a >= n || b >= n {
        return None;
    }
    let rest = obj.nodes().rest_positions();
    let (ra, rb) = (rest[a as usize], rest[b as usize]);
    let tol2 = 1e-10 * (ra - rb).length_squared();
    let at = |x: u32, r: Vec3| (rest[x as usize] - r).length_squared() <= tol2;
    let topo = obj.topology();
    for c in pl.state.rest_index.at(ra).iter().copied().filter(|&c| c < n) {
        for s in pl.current_fan(c) {
            if pl.is_removed(s) {
                continue;
            }
            let t = obj.triangles().get(s);
            for k in 0..3 {
                let (x, y) = (t[k], t[(k + 1) % 3]);
                let (eu, ev) = if x == c && at(y, rb) {
                    (x, y)
                } else if y == c && at(x, rb) {
                    (y, x)
                } else {
                    continue;
                };
                if sorted2(eu, ev) == sorted2(a, b) {
                    continue;
                }
                let boundary = topo
                    .edge_id(eu, ev)
                    .is_some_and(|id| topo.edge_elements().row(id).len() == 1);
                if boundary {
                    return Some((s, eu, ev));
                }
            }
        }
    }
    None
}

/// Plans the temporary re-mesh of the triangles across the new edge points of a re-mesh.
pub(crate) fn plan_neighbours(
    pl: &mut Planner<'_>,
    key: RecordKey,
    _corners: &[u32; 3],
    lp: &[PolyVert],
    new_points: &[Tip],
) -> Result<(), CutError> {
    let topo = pl.obj.topology();
    let tris = pl.obj.triangles();
    // neighbour key → tips to add (in the neighbour's numbering).
    let mut work: BTreeMap<RecordKey, Vec<Tip>> = BTreeMap::new();
    let m = lp.len();
    for np in new_points {
        let i = lp.iter().position(|v| v.node == np.node).unwrap();
        let (u, v) = (lp[(i + m - 1) % m], lp[(i + 1) % m]);
        let k = np.edge as usize;
        let (tu, tv) = (u.bary.to_array()[(k + 1) % 3], v.bary.to_array()[(k + 1) % 3]);
        let f = (np.t - tu) / (tv - tu);
        if pl.cut_edges.remove(&sorted2(u.node, v.node)) {
            pl.plan.cut_remove.push(sorted2(u.node, v.node));
            pl.add_cut_edge(u.node, np.node);
            pl.add_cut_edge(np.node, v.node);
        }
        let Some(eid) = topo.edge_id(u.node, v.node) else {
            return Err(CutError::Topology {
                key,
                why: "an edge of the primitive is missing from the topology",
            });
        };
        let others: Vec<usize> = topo
            .edge_elements()
            .row(eid)
            .iter()
            .map(|&s| s as usize)
            .filter(|s| !pl.is_removed(*s))
            .collect();
        // The triangle across, its edge (`eu` at `u`, `ev` at `v`) and the node the new
        // point is there.
        let (s, eu, ev, node) = match others.as_slice() {
            [] => {
                // A boundary edge. If it is one lip of an opened cut, the other lip lies
                // on it at rest: that lip gets a copy of the point too (its own node, the
                // cut stays open), or the point would hang inside the other lip's edge
                // (a T-junction). Dynamics move the lips apart, so a tool may cross one
                // and not the other.
                let Some((s, eu, ev)) = twin_lip(pl, u.node, v.node) else {
                    continue;
                };
                let c = pl.new_node(NewSource::Copy(np.node), NodeFlags::CUT_CREATED);
                if pl.cut_edges.remove(&sorted2(eu, ev)) {
                    pl.plan.cut_remove.push(sorted2(eu, ev));
                    pl.add_cut_edge(eu, c);
                    pl.add_cut_edge(c, ev);
                }
                (s, eu, ev, c)
            }
            [s] => (*s, u.node, v.node, np.node),
            _ => {
                return Err(CutError::Topology {
                    key,
                    why: "a cut edge is shared by more than two triangles",
                });
            }
        };
        let nk = pl.state.key_of_slot(s);
        let nodes = tris.get(s);
        let tip = match nk {
            RecordKey::Triangle(_) => {
                let j = (0..3)
                    .find(|&j| sorted2(nodes[j], nodes[(j + 1) % 3]) == sorted2(eu, ev))
                    .unwrap();
                let t = if nodes[j] == eu { f } else { 1.0 - f };
                Tip {
                    edge: j as u8,
                    t,
                    node,
                }
            }
            RecordKey::Group(g) => {
                let piece = pl.state.groups[&g].piece(s).copied().ok_or(CutError::Topology {
                    key,
                    why: "a piece is not in its group",
                })?;
                let lu = nodes.iter().position(|&x| x == eu).unwrap();
                let lv = nodes.iter().position(|&x| x == ev).unwrap();
                let b = piece.bary[lu].lerp(piece.bary[lv], f);
                let (edge, t) = edge_of_bary(b).ok_or(CutError::Topology {
                    key,
                    why: "a neighbour's edge is internal to its group",
                })?;
                Tip { edge, t, node }
            }
        };
        work.entry(nk).or_default().push(tip);
    }
    for (nk, new_tips) in work {
        let orig = resolve(pl.obj, pl.state, nk)?;
        let mut tips = orig.tips.clone();
        tips.extend(new_tips);
        let rest = pl.obj.nodes().rest_positions();
        let frame = TriangleFrame::new(orig.corners.map(|c| rest[c as usize])).ok_or(CutError::Topology {
            key,
            why: "a neighbour is degenerate at rest",
        })?;
        let lp = boundary_loop(orig.corners, &tips);
        let pts: Vec<Vec2> = lp.iter().map(|v| frame.local(v.bary)).collect();
        let local = ear_clip(&pts).ok_or(CutError::Triangulation {
            key,
            what: "neighbour around a crack tip",
        })?;
        let mut group = PlannedGroup {
            replaces: match nk {
                RecordKey::Group(g) => Some(g),
                RecordKey::Triangle(_) => None,
            },
            from_slot: match nk {
                RecordKey::Triangle(s) => Some(s),
                RecordKey::Group(_) => None,
            },
            pieces: Vec::new(),
            original_flags: orig.flags,
        };
        pl.plan.removed.extend(orig.removed.iter().copied());
        for t in local {
            let b = [lp[t[0]].bary, lp[t[1]].bary, lp[t[2]].bary];
            let on = on_edges(b);
            let flags = excluded_flags(on) | (orig.flags & ElementFlags::CUT_SURFACE);
            pl.plan
                .inserted
                .push(([lp[t[0]].node, lp[t[1]].node, lp[t[2]].node], flags));
            pl.plan.temporary_created += 1;
            group.pieces.push((pl.plan.inserted.len() - 1, b, on));
        }
        pl.plan.groups.push(group);
    }
    Ok(())
}
