//! The triangle case table: what a cut record means for one triangle.
//!
//! Local numbering: vertices 0, 1, 2 of the (original) triangle; edge `k` joins vertex `k`
//! and `(k + 1) % 3` ([`crate::mesh::geometry::TRI_EDGES`]); an edge point is `t` along
//! its edge from vertex `k`; face points are barycentric in vertex order.
//!
//! | record                              | case                                        |
//! |-------------------------------------|---------------------------------------------|
//! | two boundary points on distinct edges | [`TriangleCase::Complete`] (optional mid node) |
//! | one boundary point and a face point | [`TriangleCase::Partial`] (crack to/from F)  |
//! | the two vertices of one edge        | [`TriangleCase::AlongEdge`] (the edge opens)  |
//! | a face point only, a vertex only    | [`TriangleCase::NoChange`]                   |
//! | anything else                       | [`TriangleCase::Skipped`], counted            |
//!
//! A boundary point is an edge crossing, or a vertex when the crossing lies within ε of
//! it (snapping, Nienhuys); ε = 0 disables snapping.

use glam::Vec3;

use crate::cut::record::{CutRecord, FacePoint};

/// A point of the cut path inside one triangle, in local numbering.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PathPoint {
    /// Local vertex 0..=2 (a crossing snapped to it, or a crack tip the cut continues from).
    Vertex(u8),
    /// A point on local edge `edge`, `t ∈ (0, 1)` from vertex `edge`.
    Edge {
        /// Local edge.
        edge: u8,
        /// Parameter along it.
        t: f32,
    },
}

impl PathPoint {
    /// Whether the point lies on local edge `k` (a vertex lies on its two edges).
    pub fn on_edge(self, k: u8) -> bool {
        match self {
            PathPoint::Vertex(v) => v == k || v == (k + 1) % 3,
            PathPoint::Edge { edge, .. } => edge == k,
        }
    }

    /// Barycentric coordinates of the point.
    pub fn bary(self) -> Vec3 {
        match self {
            PathPoint::Vertex(v) => unit(v as usize),
            PathPoint::Edge { edge, t } => {
                let k = edge as usize;
                let mut b = [0.0; 3];
                b[k] = 1.0 - t;
                b[(k + 1) % 3] = t;
                Vec3::from_array(b)
            }
        }
    }
}

fn unit(k: usize) -> Vec3 {
    let mut b = [0.0; 3];
    b[k] = 1.0;
    Vec3::from_array(b)
}

/// Why a record was left alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SkipReason {
    /// Three or more distinct boundary points (the tool went back and forth).
    TooManyCrossings,
    /// Both boundary points lie on one edge (a cut along an edge, or in and out one side).
    SameEdge,
    /// One edge crossing and no face point.
    LoneCrossing,
    /// The planned re-mesh failed validation (a degenerate piece, a conflict with a
    /// neighbour); the transaction was not applied.
    Rejected,
    /// A tet's cut-edge pattern has no re-mesh (see [`crate::cut::volume::TetSkip`]).
    TetPattern,
}

/// What to do with one triangle, from its record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TriangleCase {
    /// The cut crosses the triangle: the single-vertex side and the two-vertex side
    /// separate along `entry → (mid) → exit`.
    Complete {
        /// Where the cut entered (earlier in time).
        entry: PathPoint,
        /// Where it left.
        exit: PathPoint,
        /// Optional mid node (barycentric), placed where the tool last pierced the face.
        mid: Option<Vec3>,
    },
    /// A crack between a boundary point and the face point `face`, which stays a single
    /// node (a crack tip).
    Partial {
        /// The boundary end of the crack.
        boundary: PathPoint,
        /// The interior end (barycentric).
        face: Vec3,
        /// Whether the cut started at the face point (a stab that left through the
        /// boundary point) rather than ending there.
        stab: bool,
    },
    /// The cut runs along local edge `edge` (both ends snapped to its vertices): the edge
    /// opens, no triangle is re-meshed.
    AlongEdge {
        /// Local edge.
        edge: u8,
    },
    /// No topological change (a face point only, or a vertex only).
    NoChange,
    /// Any other pattern: the triangle is left unchanged and the case counted.
    Skipped(SkipReason),
}

/// Parameters of the case table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaseParameters {
    /// Snapping distance as a fraction of the edge (default 0: no snapping).
    pub snap_epsilon: f32,
    /// Whether a complete cut gets a mid node at the last face point (default false).
    pub mid_node: bool,
}

impl Default for CaseParameters {
    fn default() -> Self {
        Self {
            snap_epsilon: 0.0,
            mid_node: false,
        }
    }
}

/// Edge parameter within which a crossing next to a continued crack tip is that tip.
const TIP_CAPTURE: f32 = 0.05;

/// Smallest barycentric coordinate a face point keeps away from the boundary.
const FACE_MARGIN: f32 = 1e-4;

/// Classifies a record into a case of the table.
pub fn classify(record: &CutRecord, params: &CaseParameters) -> TriangleCase {
    // Crossings numerically at a vertex are at the vertex, whatever ε.
    let eps = params.snap_epsilon.max(FACE_MARGIN);
    // Boundary points with their times, earliest first, vertices deduplicated.
    let mut pts = edge_points(record, eps);
    let (face_first, face_latest) = snap_face_points(record, eps, &mut pts);
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut uniq: Vec<(PathPoint, f64)> = Vec::with_capacity(pts.len());
    for p in pts {
        if !uniq.iter().any(|q| q.0 == p.0) {
            uniq.push(p);
        }
    }
    match uniq.len() {
        0 => TriangleCase::NoChange,
        1 => one_point_case(uniq[0], interior(face_first), interior(face_latest)),
        2 => {
            let mid = if params.mid_node {
                interior(face_latest).map(|f| f.bary)
            } else {
                None
            };
            two_point_case(uniq[0].0, uniq[1].0, mid)
        }
        _ => TriangleCase::Skipped(SkipReason::TooManyCrossings),
    }
}

/// The record's boundary points from its entry vertex and edge crossings, with their
/// times (crossings within `eps` of a vertex are the vertex).
fn edge_points(record: &CutRecord, eps: f32) -> Vec<(PathPoint, f64)> {
    let mut pts: Vec<(PathPoint, f64)> = Vec::with_capacity(4);
    if let Some(v) = record.entry_vertex {
        pts.push((PathPoint::Vertex(v), record.opened - 1.0));
    }
    for (k, e) in record.edges.iter().enumerate() {
        let Some(e) = e else { continue };
        // A crossing right next to the crack tip the cut continues from is that tip.
        if let Some(v) = record.entry_vertex {
            let v = v as usize;
            if (k == v && e.t < TIP_CAPTURE) || ((k + 1) % 3 == v && e.t > 1.0 - TIP_CAPTURE) {
                continue;
            }
        }
        let p = if e.t <= eps {
            PathPoint::Vertex(k as u8)
        } else if e.t >= 1.0 - eps {
            PathPoint::Vertex(((k + 1) % 3) as u8)
        } else {
            PathPoint::Edge {
                edge: k as u8,
                t: e.t,
            }
        };
        pts.push((p, e.time));
    }
    pts
}

/// The record's first and latest face points, those that snap to a vertex (within
/// `eps`) moved to `pts` as vertex points instead.
fn snap_face_points(
    record: &CutRecord,
    eps: f32,
    pts: &mut Vec<(PathPoint, f64)>,
) -> (Option<FacePoint>, Option<FacePoint>) {
    let snap_face = |b: Vec3| -> Option<u8> {
        let a = b.to_array();
        (0..3).find(|&k| a[k] >= 1.0 - eps).map(|k| k as u8)
    };
    let mut face_first = record.first_face;
    let mut face_latest = record.latest_face;
    for f in [&mut face_first, &mut face_latest] {
        if let Some(fp) = *f
            && let Some(v) = snap_face(fp.bary)
        {
            pts.push((PathPoint::Vertex(v), fp.time));
            *f = None;
        }
    }
    (face_first, face_latest)
}

/// A face point kept only if it is inside the triangle by [`FACE_MARGIN`].
fn interior(f: Option<FacePoint>) -> Option<FacePoint> {
    f.filter(|fp| fp.bary.min_element() > FACE_MARGIN)
}

/// The case of one boundary point `b` at time `tb`, with the interior face points `first`
/// and `latest`: a partial cut if a face point came before (a stab) or after it.
fn one_point_case(
    (b, tb): (PathPoint, f64),
    first: Option<FacePoint>,
    latest: Option<FacePoint>,
) -> TriangleCase {
    match (first, latest) {
        (Some(f), _) if f.time < tb => TriangleCase::Partial {
            boundary: b,
            face: f.bary,
            stab: true,
        },
        (_, Some(l)) if l.time > tb => TriangleCase::Partial {
            boundary: b,
            face: l.bary,
            stab: false,
        },
        _ => match b {
            PathPoint::Vertex(_) => TriangleCase::NoChange,
            PathPoint::Edge { .. } => TriangleCase::Skipped(SkipReason::LoneCrossing),
        },
    }
}

/// The case of two boundary points `a` then `b` (`mid`: the mid node's barycentrics, if
/// one is asked for): along an edge, through one side, or complete.
fn two_point_case(a: PathPoint, b: PathPoint, mid: Option<Vec3>) -> TriangleCase {
    if let (PathPoint::Vertex(u), PathPoint::Vertex(v)) = (a, b) {
        // Both ends snapped to the two vertices of one edge: cut along it.
        let edge = if (u + 1) % 3 == v { u } else { v };
        return TriangleCase::AlongEdge { edge };
    }
    // Two edge points on one edge: in and out through the same side. (A vertex and
    // a point on an edge through it is a cut along part of that edge: the complete
    // case handles it, one side being empty.)
    let both_edge = matches!((a, b), (PathPoint::Edge { .. }, PathPoint::Edge { .. }));
    if both_edge && (0..3).any(|k| a.on_edge(k) && b.on_edge(k)) {
        return TriangleCase::Skipped(SkipReason::SameEdge);
    }
    TriangleCase::Complete {
        entry: a,
        exit: b,
        mid,
    }
}
