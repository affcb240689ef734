//! Tet cut records and the cutter state that outlives one re-mesh: temporary groups
//! (originals re-meshed around crack-front nodes), split edges, and cut faces not yet
//! opened.

use std::collections::{HashMap, HashSet};

use glam::{Vec3, Vec4};

use crate::collision::{ExcludedFeatures, SweptHit};
use crate::cut::record::{EdgeCrossing, FacePoint};
use crate::mesh::geometry::{TET_EDGES, TET_FACES};

/// What a tet record is kept for: a live plain tet, or a temporary group (an original
/// tet re-meshed around crack-front nodes) whose pieces map their hits back to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum VolumeKey {
    /// A plain live tet slot.
    Tet(usize),
    /// A temporary group id.
    Group(u32),
}

/// The cut record of one original tet in contact (local numbering of its corners).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TetRecord {
    /// Latest crossing of each local edge (`TET_EDGES`).
    pub edges: [Option<EdgeCrossing>; 6],
    /// Latest pierce point of each local face (`TET_FACES`; barycentric in the face).
    pub faces: [Option<FacePoint>; 4],
    /// Latest point where the blade's boundary crossed each local face without the active
    /// edge at t piercing it: an end node's path from t−1 to t (the swept quad's sides),
    /// or the active edge at t−1 of an edge that started cutting in that step
    /// ([`crate::collision::node_path::sweep_end_pierces_tets`]). The cut's boundary
    /// inside the tet runs through these points, so they are face points of the crack
    /// front; unlike `faces` they do not keep the record open.
    pub ends: [Option<FacePoint>; 4],
    /// Whether an active edge touched the tet during the current step.
    pub touched: bool,
    /// Global time the record was opened (orders re-meshes within a step).
    pub opened: f64,
}

impl TetRecord {
    /// A fresh record opened at `opened`.
    pub fn new(opened: f64) -> Self {
        Self {
            opened,
            ..Default::default()
        }
    }
    /// The cut-edge mask (bit `k` = local edge `k` crossed).
    pub fn mask(&self) -> u8 {
        self.edges
            .iter()
            .enumerate()
            .filter(|(_, e)| e.is_some())
            .fold(0, |m, (k, _)| m | 1 << k)
    }

    /// The crossed local edges with their crossing parameters, in edge order.
    pub(crate) fn crossings(&self) -> Vec<(usize, f32)> {
        self.edges
            .iter()
            .enumerate()
            .filter_map(|(k, e)| e.map(|e| (k, e.t)))
            .collect()
    }

    /// The latest face points only (the blade's last position in the tet), in face
    /// order.
    pub(crate) fn latest_faces(&self) -> Vec<(usize, Vec3)> {
        let latest = self
            .faces
            .iter()
            .flatten()
            .map(|f| f.time)
            .fold(f64::MIN, f64::max);
        self.faces
            .iter()
            .enumerate()
            .filter_map(|(k, f)| f.filter(|f| f.time >= latest).map(|f| (k, f.bary)))
            .collect()
    }

    /// Where the blade's boundary crossed faces holding no point of `faces`, in face
    /// order.
    pub(crate) fn free_ends(&self, faces: &[(usize, Vec3)]) -> Vec<(usize, Vec3)> {
        self.ends
            .iter()
            .enumerate()
            .filter(|&(k, e)| e.is_some() && !faces.iter().any(|f| f.0 == k))
            .filter_map(|(k, e)| e.map(|e| (k, e.bary)))
            .collect()
    }
}

/// An original tet re-meshed temporarily: its corners (positively oriented) and pieces.
#[derive(Clone, Debug, PartialEq)]
pub struct TetGroup {
    /// Corner nodes of the original.
    pub corners: [u32; 4],
    /// Live piece slots.
    pub pieces: Vec<usize>,
}

/// A split original edge: the node on it and its parameter from the smaller node id.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeSplit {
    /// The node.
    pub node: u32,
    /// Parameter from `edge[0]` (the smaller id) towards `edge[1]`.
    pub t: f32,
}

/// State of a volume cutter that outlives one re-mesh. Cloned at the start of a
/// transaction and swapped in when it applies, so a rejected plan leaves it as it was.
#[derive(Clone, Debug, Default)]
pub struct VolumeCutState {
    /// Temporary groups by id.
    pub groups: HashMap<u32, TetGroup>,
    /// Piece slot → group id.
    pub piece_group: HashMap<usize, u32>,
    /// Split original edges (sorted node pair) → the node on them.
    pub splits: HashMap<[u32; 2], EdgeSplit>,
    /// Node on a split edge → (sorted edge, parameter from `edge[0]`); copies included.
    pub split_of: HashMap<u32, ([u32; 2], f32)>,
    /// Cut faces (sorted node triples), both sides once opened.
    pub cut_faces: HashSet<[u32; 3]>,
    /// Internal features of pieces, excluded from the swept query.
    pub excluded: ExcludedFeatures,
    /// Next group id.
    pub next_group: u32,
    /// Split original faces (sorted node triple) → the face node on them (where an
    /// active edge pierced the face of a partial tet).
    pub face_nodes: HashMap<[u32; 3], u32>,
    /// Node on a split face → (sorted face, barycentric in that order); copies included.
    pub face_of: HashMap<u32, ([u32; 3], Vec3)>,
    /// Group id → its cone centre: the interior node a partial (or re-cut) original is
    /// coned from, on the crack front.
    pub centers: HashMap<u32, u32>,
    /// Cone centre node → barycentric coordinates in its group's corners (in their order).
    pub interior_of: HashMap<u32, Vec4>,
}

/// A hit mapped to an original tet's local numbering.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum MappedTetHit {
    Edge { edge: u8, t: f32, s: f32 },
    Face { face: u8, bary: Vec3 },
}

impl VolumeCutState {
    /// The record key of the original a tet slot belongs to.
    pub fn key_of_slot(&self, slot: usize) -> VolumeKey {
        match self.piece_group.get(&slot) {
            Some(&g) => VolumeKey::Group(g),
            None => VolumeKey::Tet(slot),
        }
    }

    /// Barycentric coordinates of `node` in the original with `corners` (a corner, a
    /// node on one of its split edges or faces, or its cone centre).
    pub fn bary_in(&self, corners: &[u32; 4], node: u32) -> Option<Vec4> {
        if let Some(i) = corners.iter().position(|&c| c == node) {
            let mut b = [0.0; 4];
            b[i] = 1.0;
            return Some(Vec4::from_array(b));
        }
        if let Some(&(f, w)) = self.face_of.get(&node) {
            let mut b = [0.0; 4];
            for k in 0..3 {
                b[corners.iter().position(|&c| c == f[k])?] = w[k];
            }
            return Some(Vec4::from_array(b));
        }
        if let Some(&b) = self.interior_of.get(&node) {
            return Some(b);
        }
        let &(e, t) = self.split_of.get(&node)?;
        let i = corners.iter().position(|&c| c == e[0])?;
        let j = corners.iter().position(|&c| c == e[1])?;
        let mut b = [0.0; 4];
        b[i] = 1.0 - t;
        b[j] = t;
        Some(Vec4::from_array(b))
    }

    /// Maps a hit on piece `nodes` of the original `corners` to the original's numbering;
    /// `None` for hits on internal features.
    pub(crate) fn map_hit(
        &self,
        corners: &[u32; 4],
        nodes: &[u32; 4],
        hit: &SweptHit,
    ) -> Option<MappedTetHit> {
        match *hit {
            SweptHit::Edge {
                local_edge, crossing, ..
            } => self.map_edge_hit(corners, nodes, local_edge, crossing.t, crossing.s),
            SweptHit::Face {
                local_face, pierce, ..
            } => self.map_face_hit(corners, nodes, local_face, pierce.bary),
        }
    }

    /// An edge crossing at `t` along local edge `local_edge` of piece `nodes` (swept at
    /// `s`) mapped to the original edge it lies on; `None` for an internal edge.
    fn map_edge_hit(
        &self,
        corners: &[u32; 4],
        nodes: &[u32; 4],
        local_edge: u8,
        t: f32,
        s: f32,
    ) -> Option<MappedTetHit> {
        const TOL: f32 = 1e-6;
        let e = TET_EDGES[local_edge as usize];
        let bu = self.bary_in(corners, nodes[e[0]])?;
        let bw = self.bary_in(corners, nodes[e[1]])?;
        let support: Vec<usize> = (0..4).filter(|&k| bu[k] > TOL || bw[k] > TOL).collect();
        if support.len() != 2 {
            return None;
        }
        let b = bu * (1.0 - t) + bw * t;
        let (i, j) = (support[0], support[1]);
        let edge = super::tet_cases::edge_index(i, j) as u8;
        Some(MappedTetHit::Edge { edge, t: b[j], s })
    }

    /// A pierce at `bary` of local face `local_face` of piece `nodes` mapped to the
    /// original face it lies on; `None` for an internal face.
    fn map_face_hit(
        &self,
        corners: &[u32; 4],
        nodes: &[u32; 4],
        local_face: u8,
        bary: [f32; 3],
    ) -> Option<MappedTetHit> {
        const TOL: f32 = 1e-6;
        let f = TET_FACES[local_face as usize];
        let mut bs = [Vec4::ZERO; 3];
        for k in 0..3 {
            bs[k] = self.bary_in(corners, nodes[f[k]])?;
        }
        let opp = (0..4).find(|&v| bs.iter().all(|b| b[v] <= TOL))?;
        let b = bs[0] * bary[0] + bs[1] * bary[1] + bs[2] * bary[2];
        let of = TET_FACES[opp];
        Some(MappedTetHit::Face {
            face: opp as u8,
            bary: Vec3::new(b[of[0]], b[of[1]], b[of[2]]),
        })
    }

    /// Excluded-feature mask of a piece: its edges not on an original edge and faces
    /// not on an original face.
    pub(crate) fn piece_mask(&self, corners: &[u32; 4], nodes: &[u32; 4]) -> u16 {
        const TOL: f32 = 1e-6;
        let Some(b) = (0..4)
            .map(|k| self.bary_in(corners, nodes[k]))
            .collect::<Option<Vec<Vec4>>>()
        else {
            return 0;
        };
        let mut mask = 0u16;
        for (k, e) in TET_EDGES.iter().enumerate() {
            let n = (0..4).filter(|&v| b[e[0]][v] > TOL || b[e[1]][v] > TOL).count();
            if n > 2 {
                mask |= ExcludedFeatures::edge_bit(k);
            }
        }
        for (k, f) in TET_FACES.iter().enumerate() {
            if !(0..4).any(|v| f.iter().all(|&i| b[i][v] <= TOL)) {
                mask |= ExcludedFeatures::face_bit(k);
            }
        }
        mask
    }
}

/// Records where the blade's boundary crossed a face (mapped; time `t0 + s`) as an end
/// point of `rec` (see [`TetRecord::ends`]).
pub(crate) fn add_end(rec: &mut TetRecord, hit: MappedTetHit, t0: f64, s: f32) {
    if let MappedTetHit::Face { face, bary } = hit {
        rec.ends[face as usize] = Some(FacePoint {
            bary,
            time: t0 + s as f64,
        });
    }
}

/// Records a mapped hit at global step start `t0`.
pub(crate) fn add_hit(rec: &mut TetRecord, hit: MappedTetHit, t0: f64) {
    match hit {
        MappedTetHit::Edge { edge, t, s } => {
            rec.edges[edge as usize] = Some(EdgeCrossing {
                t,
                time: t0 + s as f64,
            });
        }
        MappedTetHit::Face { face, bary } => {
            rec.faces[face as usize] = Some(FacePoint { bary, time: t0 + 1.0 });
        }
    }
    rec.touched = true;
}
