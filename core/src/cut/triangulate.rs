//! Triangulation of the small planar polygons a re-mesh produces (a triangle's corners
//! with the points inserted on its edges, split along the cut path).
//!
//! Work is done in a 2D frame of the original triangle's rest configuration, so angles
//! are the material ones and the orientation matches the original's winding.

use glam::{Vec2, Vec3};

/// An orthonormal 2D frame in the plane of a rest triangle, counter-clockwise like it.
#[derive(Clone, Copy, Debug)]
pub struct TriangleFrame {
    corners: [Vec3; 3],
    origin: Vec3,
    e1: Vec3,
    e2: Vec3,
}

impl TriangleFrame {
    /// The frame of rest triangle `x`; `None` when it is degenerate.
    pub fn new(x: [Vec3; 3]) -> Option<Self> {
        let n = (x[1] - x[0]).cross(x[2] - x[0]);
        let e1 = (x[1] - x[0]).normalize_or_zero();
        let e2 = n.cross(e1).normalize_or_zero();
        if e1 == Vec3::ZERO || e2 == Vec3::ZERO {
            return None;
        }
        Some(Self {
            corners: x,
            origin: x[0],
            e1,
            e2,
        })
    }
    /// Rest position of barycentric point `b`.
    pub fn point(&self, b: Vec3) -> Vec3 {
        self.corners[0] * b.x + self.corners[1] * b.y + self.corners[2] * b.z
    }
    /// 2D coordinates of barycentric point `b`.
    pub fn local(&self, b: Vec3) -> Vec2 {
        let d = self.point(b) - self.origin;
        Vec2::new(d.dot(self.e1), d.dot(self.e2))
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
    let area_tol = 1e-9 * scale;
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
        let area: f32 = t.iter().map(|t| 0.5 * cross2(pts[t[0]], pts[t[1]], pts[t[2]])).sum();
        assert!((area - 1.0).abs() < 1e-6);
        assert!(t.iter().all(|t| cross2(pts[t[0]], pts[t[1]], pts[t[2]]) > 0.0));
    }

    #[test]
    fn ear_clip_rejects_collinear_polygon() {
        let pts = [Vec2::ZERO, Vec2::X, Vec2::new(2.0, 0.0)];
        assert!(ear_clip(&pts).is_none());
    }
}
