//! Where a swept active edge begins or ends inside a triangle without the active edge at
//! t piercing it: the paths of its two end nodes (the swept quad's sides, from t−1 to t)
//! and, for an edge that starts cutting this step, the active edge at t−1.
//!
//! [`crate::collision::swept_hits`] reports the crossings of primitive edges and the faces
//! the active edge pierces at t. The cut curve a swept edge leaves on a surface can also
//! end where an end node's path pierces a triangle (the neighbouring edge of a wire does
//! not cut) or begin where the edge pierced a triangle at t−1 (it was pushing then); the
//! cutter needs those points as face points, or the triangle holds a lone crossing.

use glam::Vec3;

use crate::collision::bounds::Aabb;
use crate::collision::bvh::Bvh;
use crate::collision::excluded::ExcludedFeatures;
use crate::collision::narrow::{FacePierce, SweptHit, segment_vs_triangle};
use crate::mesh::geometry::TET_FACES;
use crate::mesh::{TetSet, TriangleSet};

/// A triangle a sweep begins or ends in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepEndPierce {
    /// Triangle slot.
    pub triangle: u32,
    /// Barycentric coordinates of the point (sum 1).
    pub bary: [f32; 3],
    /// Time within the step (0 at t−1, 1 at t).
    pub s: f32,
}

/// The boundary of one step's sweep of an active edge: the edge at t−1 (`e0`, as
/// `(a0, b0)`), at t (`e1`, as `(a1, b1)`), and whether the edge starts cutting this step
/// (`start_edge`: then the edge at t−1 is part of the boundary too).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepBoundary {
    /// The active edge at t−1, `(a0, b0)`.
    pub e0: (Vec3, Vec3),
    /// The active edge at t, `(a1, b1)`.
    pub e1: (Vec3, Vec3),
    /// Whether the edge starts cutting this step.
    pub start_edge: bool,
}

impl SweepBoundary {
    /// The segments the boundary adds, `(p, q, path)`: the two end paths `a0→a1` and
    /// `b0→b1` (`path`), then, when `start_edge`, the edge at t−1 `a0→b0`; non-finite and
    /// zero-length ones dropped.
    fn segments(&self) -> Vec<(Vec3, Vec3, bool)> {
        let ((a0, b0), (a1, b1)) = (self.e0, self.e1);
        let mut segments = vec![(a0, a1, true), (b0, b1, true)];
        if self.start_edge {
            segments.push((a0, b0, false));
        }
        segments.retain(|&(p, q, _)| p.is_finite() && q.is_finite() && p != q);
        segments
    }
}

/// Appends to `out` where the node paths `a0→a1` and `b0→b1` of `ends` pierce the live
/// triangles of `bvh` (time: the parameter along the path), and, when `ends.start_edge`,
/// where the segment `a0→b0` (the active edge at t−1, time 0) does. `candidates` is
/// scratch.
pub fn sweep_end_pierces(
    bvh: &Bvh<Aabb>,
    positions: &[Vec3],
    tris: &TriangleSet,
    ends: SweepBoundary,
    candidates: &mut Vec<u32>,
    out: &mut Vec<SweepEndPierce>,
) {
    for (p, q, path) in ends.segments() {
        bvh.query_aabb(p.min(q), p.max(q), candidates);
        for &slot in candidates.iter() {
            if !tris.is_alive(slot as usize) {
                continue;
            }
            let t = tris.get(slot as usize).map(|n| positions[n as usize]);
            if let Some(h) = segment_vs_triangle(p, q, t) {
                out.push(SweepEndPierce {
                    triangle: slot,
                    bary: h.bary,
                    s: if path { h.u } else { 0.0 },
                });
            }
        }
    }
}

/// A tet face a sweep begins or ends in (the volume form of [`SweepEndPierce`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TetEndPierce {
    /// Tet slot.
    pub tet: u32,
    /// Local face ([`crate::mesh::geometry::TET_FACES`] numbering).
    pub local_face: u8,
    /// Barycentric coordinates of the point in the face's local corner order (sum 1).
    pub bary: [f32; 3],
    /// Time within the step (0 at t−1, 1 at t).
    pub s: f32,
}

impl TetEndPierce {
    /// As a face hit of the swept query (`pierce.u` holds the time), so the cutter maps it
    /// like an active-edge pierce.
    pub fn as_face_hit(&self, point: Vec3) -> SweptHit {
        SweptHit::Face {
            primitive: self.tet,
            local_face: self.local_face,
            pierce: FacePierce {
                u: self.s,
                bary: self.bary,
                point,
            },
        }
    }
}

/// The volume form of [`sweep_end_pierces`]: appends to `out` where the node paths
/// `a0→a1` and `b0→b1` of `ends` (and, when `ends.start_edge`, the active edge at t−1
/// `a0→b0`, time 0) cross the faces of the live tets of `bvh` (built over `tets`),
/// skipping `excluded` faces. A face shared by two tets is one crossing: each face is
/// tested with its corners in increasing node id order, so both tets get bitwise the same
/// point (each in its own local order). `candidates` is scratch.
pub fn sweep_end_pierces_tets(
    bvh: &Bvh<Aabb>,
    positions: &[Vec3],
    tets: &TetSet,
    excluded: &ExcludedFeatures,
    ends: SweepBoundary,
    candidates: &mut Vec<u32>,
    out: &mut Vec<TetEndPierce>,
) {
    for (p, q, path) in ends.segments() {
        bvh.query_aabb(p.min(q), p.max(q), candidates);
        candidates.sort_unstable();
        for &slot in candidates.iter() {
            tet_faces_vs_segment(positions, tets, excluded, slot, (p, q, path), out);
        }
    }
}

/// [`sweep_end_pierces_tets`] over every live tet (the brute-force reference).
pub fn sweep_end_pierces_tets_brute_force(
    positions: &[Vec3],
    tets: &TetSet,
    excluded: &ExcludedFeatures,
    e0: (Vec3, Vec3),
    e1: (Vec3, Vec3),
    start_edge: bool,
    out: &mut Vec<TetEndPierce>,
) {
    let ends = SweepBoundary { e0, e1, start_edge };
    for seg in ends.segments() {
        for slot in 0..tets.slot_count() as u32 {
            tet_faces_vs_segment(positions, tets, excluded, slot, seg, out);
        }
    }
}

/// Appends the crossings of the segment `(p, q)` (`path`: time along it, else 0) with the
/// faces of tet `slot`, when it is alive, skipping its `excluded` faces.
fn tet_faces_vs_segment(
    positions: &[Vec3],
    tets: &TetSet,
    excluded: &ExcludedFeatures,
    slot: u32,
    (p, q, path): (Vec3, Vec3, bool),
    out: &mut Vec<TetEndPierce>,
) {
    if !tets.is_alive(slot as usize) {
        return;
    }
    let nodes = tets.get(slot as usize);
    let mask = excluded.mask(slot);
    for (k, f) in TET_FACES.iter().enumerate() {
        if mask & ExcludedFeatures::face_bit(k) != 0 {
            continue;
        }
        if let Some((bary, u)) = face_vs_segment(positions, nodes, *f, (p, q)) {
            out.push(TetEndPierce {
                tet: slot,
                local_face: k as u8,
                bary,
                s: if path { u } else { 0.0 },
            });
        }
    }
}

/// The pierce of the segment `(p, q)` through the tet face with local corners `f` of a
/// tet with nodes `nodes`, tested with its corners in increasing id order (the same
/// arithmetic from both tets sharing it): barycentrics in the face's local order, and the
/// parameter along the segment.
#[inline]
fn face_vs_segment(
    positions: &[Vec3],
    nodes: [u32; 4],
    f: [usize; 3],
    (p, q): (Vec3, Vec3),
) -> Option<([f32; 3], f32)> {
    let mut order = [0usize, 1, 2];
    order.sort_by_key(|&i| nodes[f[i]]);
    let tri = order.map(|i| positions[nodes[f[i]] as usize]);
    let h = segment_vs_triangle(p, q, tri)?;
    let mut bary = [0.0; 3];
    for (j, &i) in order.iter().enumerate() {
        bary[i] = h.bary[j];
    }
    Some((bary, h.u))
}
