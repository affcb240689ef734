//! Triangulation of the small planar polygons a re-mesh produces (a triangle's corners
//! with the points inserted on its edges, split along the cut path).
//!
//! Work is done in a 2D frame of the original triangle's rest configuration, so angles
//! are the material ones and the orientation matches the original's winding.

use glam::{Vec2, Vec3};

/// An orthonormal 2D frame in the plane of a rest triangle, counter-clockwise like it.
///
/// Points are mapped from their barycentric coordinates, `b.y · l1 + b.z · l2` with `l1`,
/// `l2` the 2D images of corners 1 and 2 (corner 0 at the origin, corner 1 on the x axis),
/// not from their 3D rest positions: rounding is then relative to the triangle's size,
/// not to the size of its coordinates. A point on an edge stays on that edge up to one
/// rounding of the edge's own 2D vector (exactly, on edge 0: `y = 0`). The 3D route (a
/// position far from the origin, minus the corner) put it ~2e-6 of the edge off: on
/// the patient liver, 100 mm from the origin, enough to put a point just outside its
/// triangle, where it no longer blocked the ear of the whole triangle, and the ear clip
/// left a flat triangle along the edge (docs/cutting.md).
#[derive(Clone, Copy, Debug)]
pub struct TriangleFrame {
    corners: [Vec3; 3],
    l1: Vec2,
    l2: Vec2,
}

impl TriangleFrame {
    /// The frame of rest triangle `x`; `None` when it is degenerate.
    pub fn new(x: [Vec3; 3]) -> Option<Self> {
        let (d1, d2) = (x[1] - x[0], x[2] - x[0]);
        let n = d1.cross(d2);
        let e1 = d1.normalize_or_zero();
        let e2 = n.cross(e1).normalize_or_zero();
        if e1 == Vec3::ZERO || e2 == Vec3::ZERO {
            return None;
        }
        Some(Self {
            corners: x,
            l1: Vec2::new(d1.length(), 0.0),
            l2: Vec2::new(d2.dot(e1), d2.dot(e2)),
        })
    }
    /// Rest position of barycentric point `b`.
    pub fn point(&self, b: Vec3) -> Vec3 {
        self.corners[0] * b.x + self.corners[1] * b.y + self.corners[2] * b.z
    }
    /// 2D coordinates of barycentric point `b`.
    pub fn local(&self, b: Vec3) -> Vec2 {
        self.l1 * b.y + self.l2 * b.z
    }
}

/// Twice the signed area of 2D triangle `abc`.
#[inline]
pub fn cross2(a: Vec2, b: Vec2, c: Vec2) -> f32 {
    (b - a).perp_dot(c - a)
}

/// Smallest interior angle of 2D triangle `abc`, in radians.
pub fn min_angle(a: Vec2, b: Vec2, c: Vec2) -> f32 {
    let ang = |p: Vec2, q: Vec2, r: Vec2| (q - p).angle_to(r - p).abs();
    ang(a, b, c).min(ang(b, c, a)).min(ang(c, a, b))
}

/// Whether `p` lies inside or on 2D triangle `abc` (counter-clockwise), within `tol`.
fn inside_or_on(p: Vec2, a: Vec2, b: Vec2, c: Vec2, tol: f32) -> bool {
    cross2(a, b, p) >= -tol && cross2(b, c, p) >= -tol && cross2(c, a, p) >= -tol
}

/// Ear-clips the simple counter-clockwise polygon `pts` into triangles (indices into
/// `pts`), choosing at each step the ear of best minimum angle; `None` when no valid
/// triangulation with positive areas is found.
pub fn ear_clip(pts: &[Vec2]) -> Option<Vec<[usize; 3]>> {
    let n = pts.len();
    if n < 3 {
        return None;
    }
    let scale = pts
        .iter()
        .map(|p| (*p - pts[0]).length_squared())
        .fold(0.0f32, f32::max);
    // f32 cross products of collinear points carry ~1e-7 relative rounding.
    let area_tol = 1e-6 * scale;
    let mut idx: Vec<usize> = (0..n).collect();
    let mut out = Vec::with_capacity(n - 2);
    while idx.len() > 3 {
        let m = idx.len();
        let mut best: Option<(usize, f32)> = None;
        for i in 0..m {
            let (ip, ic, inx) = (idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]);
            let (a, b, c) = (pts[ip], pts[ic], pts[inx]);
            if cross2(a, b, c) <= area_tol {
                continue;
            }
            let blocked = idx.iter().any(|&j| {
                j != ip
                    && j != ic
                    && j != inx
                    && pts[j] != a
                    && pts[j] != b
                    && pts[j] != c
                    && inside_or_on(pts[j], a, b, c, area_tol)
            });
            if blocked {
                continue;
            }
            let q = min_angle(a, b, c);
            if best.is_none_or(|(_, bq)| q > bq) {
                best = Some((i, q));
            }
        }
        let (i, _) = best?;
        let m = idx.len();
        out.push([idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]]);
        idx.remove(i);
    }
    if cross2(pts[idx[0]], pts[idx[1]], pts[idx[2]]) <= area_tol {
        return None;
    }
    out.push([idx[0], idx[1], idx[2]]);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ear_clip_square_with_edge_points_gives_positive_triangles() {
        let pts = [
            Vec2::new(0.0, 0.0),
            Vec2::new(0.5, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ];
        let t = ear_clip(&pts).unwrap();
        assert_eq!(t.len(), 3);
        let area: f32 = t
            .iter()
            .map(|t| 0.5 * cross2(pts[t[0]], pts[t[1]], pts[t[2]]))
            .sum();
        assert!((area - 1.0).abs() < 1e-6);
        assert!(t.iter().all(|t| cross2(pts[t[0]], pts[t[1]], pts[t[2]]) > 0.0));
    }

    /// Three corners of the bundled liver surface (nodes 55423, 55085, 55128, in mm), about
    /// 100 mm from the origin, and the crack tip a cut left on their first edge.
    const LIVER: [Vec3; 3] = [
        Vec3::new(37.5728, 109.3943, 134.7791),
        Vec3::new(37.3737, 108.5891, 133.2153),
        Vec3::new(37.6353, 108.0685, 134.774),
    ];

    #[test]
    fn points_on_an_edge_stay_on_it_far_from_the_origin() {
        let f = TriangleFrame::new(LIVER).unwrap();
        let c = [Vec3::X, Vec3::Y, Vec3::Z].map(|b| f.local(b));
        let scale = (c[1] - c[0]).length_squared().max((c[2] - c[0]).length_squared());
        for i in 1..1000 {
            let t = i as f32 / 1000.0;
            // Edge 0 is the frame's x axis: exactly on it.
            assert_eq!(f.local(Vec3::new(1.0 - t, t, 0.0)).y, 0.0, "t = {t}");
            // The other two: within rounding of the edge's own 2D vector (the 3D route left
            // points up to 2e-6 · scale off the first edge).
            for (k, b) in [(1, Vec3::new(0.0, 1.0 - t, t)), (2, Vec3::new(t, 0.0, 1.0 - t))] {
                let off = cross2(c[k], c[(k + 1) % 3], f.local(b)).abs();
                assert!(off <= 1e-7 * scale, "edge {k}, t = {t}: {off}");
            }
        }
    }

    #[test]
    fn a_crack_tip_on_an_edge_far_from_the_origin_leaves_no_flat_piece() {
        // The neighbour of a cut triangle, split at the cut's exit point on its first edge
        // (the boundary loop `c0, tip, c1, c2`): two pieces of good shape. (With the frame
        // taken through 3D rest positions the tip fell 3.3e-6 mm outside the edge, the whole
        // triangle was clipped as an ear and a flat piece of 0.0000° was left along it.)
        let f = TriangleFrame::new(LIVER).unwrap();
        let loop_bary = [
            Vec3::X,
            Vec3::new(0.510_304_3, 0.489_695_73, 0.0),
            Vec3::Y,
            Vec3::Z,
        ];
        let pts = loop_bary.map(|b| f.local(b));
        let t = ear_clip(&pts).unwrap();
        assert_eq!(t.len(), 2);
        for t in &t {
            let q = min_angle(pts[t[0]], pts[t[1]], pts[t[2]]).to_degrees();
            assert!(q > 10.0, "piece {t:?}: {q}°");
        }
    }

    #[test]
    fn ear_clip_rejects_collinear_polygon() {
        let pts = [Vec2::ZERO, Vec2::X, Vec2::new(2.0, 0.0)];
        assert!(ear_clip(&pts).is_none());
    }
}
