//! Driving cut records from a scalpel's sweep.
//!
//! The scalpel's active edge runs from the tool origin along the tool's −z axis (length
//! [`Scalpel::length`]) and cuts along its +x axis. Between two poses the edge sweeps a
//! quad (`a0 b0 b1 a1`); triangle edges crossing the quad and faces pierced by the edge
//! at the later pose become [`CutHit`]s. This is a brute-force loop over live triangles
//! with an AABB reject; a BVH query producing the same hits can replace it.

use glam::{Quat, Vec3};

use crate::cut::record::CutHit;
use crate::mesh::elements::ElementFlags;
use crate::mesh::geometry::TRI_EDGES;
use crate::mesh::object::DeformableObject;

/// A scalpel: one active edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scalpel {
    /// Length of the blade (mesh units).
    pub length: f32,
}

/// Segment `p→q` against triangle `abc`: `(t along the segment, barycentric)`.
pub fn segment_triangle(p: Vec3, q: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Option<(f32, [f32; 3])> {
    let d = q - p;
    let e1 = b - a;
    let e2 = c - a;
    let h = d.cross(e2);
    let det = e1.dot(h);
    let scale = e1.length() * e2.length() * d.length();
    if det.abs() <= 1e-9 * scale || scale == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let s = p - a;
    let u = s.dot(h) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = s.cross(e1);
    let v = d.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    if !(0.0..=1.0).contains(&t) {
        return None;
    }
    Some((t, [1.0 - u - v, u, v]))
}

impl Scalpel {
    /// The active edge `(origin, origin − length·z)` at a pose.
    pub fn active_edge(&self, origin: Vec3, rotation: Quat) -> (Vec3, Vec3) {
        (origin, origin + rotation * (-Vec3::Z) * self.length)
    }

    /// Normal of the surface swept between two poses (the blade direction × the motion).
    pub fn sweep_normal(&self, from: (Vec3, Quat), to: (Vec3, Quat)) -> Vec3 {
        let (a0, b0) = self.active_edge(from.0, from.1);
        let (a1, b1) = self.active_edge(to.0, to.1);
        let n = (b0 - a0 + b1 - a1).cross((a1 - a0) + (b1 - b0));
        n.normalize_or_zero()
    }

    /// The hits of the edge swept from `e0` to `e1` against every live triangle.
    pub fn sweep_hits(&self, obj: &DeformableObject, e0: (Vec3, Vec3), e1: (Vec3, Vec3)) -> Vec<CutHit> {
        sweep_hits(obj, e0, e1)
    }
}

/// The hits of an active edge swept from `e0 = (a0, b0)` to `e1 = (a1, b1)`.
pub fn sweep_hits(obj: &DeformableObject, e0: (Vec3, Vec3), e1: (Vec3, Vec3)) -> Vec<CutHit> {
    let (a0, b0) = e0;
    let (a1, b1) = e1;
    let lo = a0.min(b0).min(a1).min(b1);
    let hi = a0.max(b0).max(a1).max(b1);
    let x = obj.nodes().positions();
    let tris = obj.triangles();
    let mut out = Vec::new();
    for (slot, t) in tris.iter() {
        let p = t.map(|i| x[i as usize]);
        let tlo = p[0].min(p[1]).min(p[2]);
        let thi = p[0].max(p[1]).max(p[2]);
        if tlo.cmpgt(hi).any() || thi.cmplt(lo).any() {
            continue;
        }
        let flags = tris.flags(slot);
        for (k, e) in TRI_EDGES.iter().enumerate() {
            if flags.0 & (ElementFlags::EXCLUDED_BASE << k) != 0 {
                continue;
            }
            let (p0, p1) = (p[e[0]], p[e[1]]);
            // The swept quad as two triangles: (a0, b0, b1) and (a0, b1, a1); s is time.
            let hit = segment_triangle(p0, p1, a0, b0, b1)
                .map(|(t, w)| (t, w[2]))
                .or_else(|| segment_triangle(p0, p1, a0, b1, a1).map(|(t, w)| (t, w[1] + w[2])));
            if let Some((t, s)) = hit {
                out.push(CutHit::Edge {
                    triangle: slot,
                    local_edge: k as u8,
                    t,
                    s,
                });
            }
        }
        if let Some((_, w)) = segment_triangle(a1, b1, p[0], p[1], p[2]) {
            out.push(CutHit::Face {
                triangle: slot,
                bary: w,
            });
        }
    }
    out
}
