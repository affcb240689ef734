//! Proximity and penetration of a tool segment (a capsule of radius `r`) against an
//! object's surface triangles, for pushing.
//!
//! Each triangle within the capsule gives one [`Contact`]: the closest surface point, the
//! triangle's outward unit normal (counter-clockwise winding) and a depth to push:
//! - the segment passes beside the face at distance `d`: depth `r − d` on its outer side
//!   (`n·(tool − point) ≥ 0`), `r + d` behind it (the tool is inside the object);
//! - the segment pierces the face: depth `r` plus how far its deeper end lies behind it.

use glam::Vec3;

use super::bounds::BoundingVolume;
use super::bvh::Bvh;
pub use super::narrow::closest_point_on_triangle;
use super::narrow::segment_vs_triangle;
use crate::mesh::TriangleSet;

/// A contact of a tool segment with a surface triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Triangle slot.
    pub triangle: u32,
    /// Closest point on the triangle.
    pub point: Vec3,
    /// Outward unit normal of the triangle.
    pub normal: Vec3,
    /// How far to push the surface along `−normal` (positive: in contact).
    pub depth: f32,
    /// Barycentric coordinates of `point` in the triangle.
    pub bary: [f32; 3],
    /// Parameter of the closest tool point along a→b.
    pub tool_u: f32,
}

/// A tool segment `a → b` swept into a capsule of `radius` (the shape that pushes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capsule {
    /// One end of the segment.
    pub a: Vec3,
    /// The other end.
    pub b: Vec3,
    /// Radius around the segment.
    pub radius: f32,
}

/// Scratch of [`closest_contacts`]: traversal stack and candidate list.
#[derive(Clone, Debug, Default)]
pub struct ProximityWorkspace {
    stack: Vec<[u32; 2]>,
    candidates: Vec<u32>,
}

impl ProximityWorkspace {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Closest points of segments `p1–q1` and `p2–q2`: parameters `(s, t)` (Ericson 5.1.9).
pub fn closest_segment_segment(p1: Vec3, q1: Vec3, p2: Vec3, q2: Vec3) -> (f32, f32) {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.length_squared(), d2.length_squared(), d2.dot(r));
    const EPS: f32 = 1e-20;
    if a <= EPS && e <= EPS {
        return (0.0, 0.0);
    }
    if a <= EPS {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(r);
    if e <= EPS {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(d2);
    let denom = a * e - b * b;
    let mut s = if denom > 0.0 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// The contact of segment `a→b` (radius `radius`) with triangle `tri`, if within reach.
pub fn segment_triangle_contact(
    a: Vec3,
    b: Vec3,
    radius: f32,
    tri: &[Vec3; 3],
    triangle: u32,
) -> Option<Contact> {
    let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
    let normal = n.try_normalize()?;
    if let Some(p) = segment_vs_triangle(a, b, *tri) {
        let behind = |e: Vec3| (-normal.dot(e - p.point)).max(0.0);
        return Some(Contact {
            triangle,
            point: p.point,
            normal,
            depth: radius + behind(a).max(behind(b)),
            bary: p.bary,
            tool_u: p.u,
        });
    }
    closest_pair(a, b, tri)?.contact(radius, normal, triangle)
}

/// The closest pair of a tool segment and a triangle it does not pierce.
#[derive(Clone, Copy, Debug)]
struct ClosestPair {
    /// Squared distance between the two points.
    dist2: f32,
    /// The point on the triangle.
    point: Vec3,
    /// Its barycentric coordinates.
    bary: [f32; 3],
    /// The parameter of the tool point along the segment.
    tool_u: f32,
    /// The point on the segment.
    tool: Vec3,
}

impl ClosestPair {
    /// The contact of a tool of radius `radius` at this pair with triangle `triangle`
    /// (unit normal `normal`), if within reach: deeper when the tool point lies behind.
    fn contact(&self, radius: f32, normal: Vec3, triangle: u32) -> Option<Contact> {
        let d = self.dist2.sqrt();
        if d > radius || d.is_nan() {
            return None;
        }
        let depth = if normal.dot(self.tool - self.point) >= 0.0 {
            radius - d
        } else {
            radius + d
        };
        Some(Contact {
            triangle,
            point: self.point,
            normal,
            depth,
            bary: self.bary,
            tool_u: self.tool_u,
        })
    }
}

/// The closest pair of segment `a→b` and triangle `tri`: an endpoint against the face,
/// or the segment against an edge (the first of equal distances; always found, the
/// `Option` only starts empty).
fn closest_pair(a: Vec3, b: Vec3, tri: &[Vec3; 3]) -> Option<ClosestPair> {
    let mut best: Option<ClosestPair> = None;
    let mut consider = |tool: Vec3, tool_u: f32, point: Vec3, bary: [f32; 3]| {
        let dist2 = tool.distance_squared(point);
        if best.is_none_or(|b| dist2 < b.dist2) {
            best = Some(ClosestPair {
                dist2,
                point,
                bary,
                tool_u,
                tool,
            });
        }
    };
    for (tool, u) in [(a, 0.0), (b, 1.0)] {
        let (q, bary) = closest_point_on_triangle(tool, tri);
        consider(tool, u, q, bary);
    }
    for k in 0..3 {
        let (e0, e1) = (tri[k], tri[(k + 1) % 3]);
        let (s, t) = closest_segment_segment(a, b, e0, e1);
        let mut bary = [0.0; 3];
        bary[k] = 1.0 - t;
        bary[(k + 1) % 3] = t;
        consider(a.lerp(b, s), s, e0.lerp(e1, t), bary);
    }
    best
}

/// Replaces `out` by the contacts of `capsule` with the live surface triangles of `tris`
/// held by `bvh` (one per triangle within reach).
pub fn closest_contacts<B: BoundingVolume>(
    capsule: Capsule,
    positions: &[Vec3],
    tris: &TriangleSet,
    bvh: &Bvh<B>,
    ws: &mut ProximityWorkspace,
    out: &mut Vec<Contact>,
) {
    out.clear();
    let Capsule { a, b, radius } = capsule;
    let radius = radius.max(0.0);
    if !(a.is_finite() && b.is_finite() && radius.is_finite()) {
        return;
    }
    let (min, max) = (a.min(b) - radius, a.max(b) + radius);
    bvh.query_aabb_with(min, max, &mut ws.stack, &mut ws.candidates);
    for &slot in &ws.candidates {
        let i = slot as usize;
        if !tris.is_alive(i) {
            continue;
        }
        let nodes = tris.get(i);
        let Some(tri) = corners(nodes, positions) else {
            continue;
        };
        if let Some(c) = segment_triangle_contact(a, b, radius, &tri, slot) {
            out.push(c);
        }
    }
}

fn corners(nodes: [u32; 3], positions: &[Vec3]) -> Option<[Vec3; 3]> {
    Some([
        *positions.get(nodes[0] as usize)?,
        *positions.get(nodes[1] as usize)?,
        *positions.get(nodes[2] as usize)?,
    ])
}
