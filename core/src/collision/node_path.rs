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
use crate::collision::narrow::segment_vs_triangle;
use crate::mesh::TriangleSet;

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

/// Appends to `out` where the node paths `a0→a1` and `b0→b1` pierce the live triangles of
/// `bvh` (time: the parameter along the path), and, when `start_edge`, where the segment
/// `a0→b0` (the active edge at t−1, time 0) does. `candidates` is scratch.
#[allow(clippy::too_many_arguments)]
pub fn sweep_end_pierces(
    bvh: &Bvh<Aabb>,
    positions: &[Vec3],
    tris: &TriangleSet,
    (a0, b0): (Vec3, Vec3),
    (a1, b1): (Vec3, Vec3),
    start_edge: bool,
    candidates: &mut Vec<u32>,
    out: &mut Vec<SweepEndPierce>,
) {
    let mut segments = vec![(a0, a1, true), (b0, b1, true)];
    if start_edge {
        segments.push((a0, b0, false));
    }
    for (p, q, path) in segments {
        if !(p.is_finite() && q.is_finite()) || p == q {
            continue;
        }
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
