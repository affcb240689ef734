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

use std::collections::HashMap;

use glam::Vec3;

use crate::cut::record::CutHit;
use crate::mesh::elements::{ElementFlags, TriangleSet};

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
