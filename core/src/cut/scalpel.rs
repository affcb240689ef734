//! Driving cut records from a scalpel's sweep.
//!
//! The scalpel's active edge runs from the tool origin along the tool's −z axis (length
//! [`Scalpel::length`]) and cuts along its +x axis. Between two poses the edge sweeps a
//! quad (`a0 b0 b1 a1`); triangle edges crossing the quad and faces pierced by the edge
//! at the later pose become [`CutHit`]s. This is a brute-force loop over live triangles
//! with an AABB reject over the collision narrow phase (`edge_vs_swept`,
//! `segment_vs_triangle`); a BVH query producing the same hits can replace it.

use glam::{Quat, Vec3};

use crate::collision::narrow::{SweptEdge, edge_vs_swept, segment_vs_triangle};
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
    let sweep = SweptEdge::new(a0, b0, a1, b1);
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
            if let Some(c) = edge_vs_swept(p[e[0]], p[e[1]], &sweep) {
                let (t, s) = (c.t, c.s);
                out.push(CutHit::Edge {
                    triangle: slot,
                    local_edge: k as u8,
                    t,
                    s,
                });
            }
        }
        if let Some(f) = segment_vs_triangle(a1, b1, p) {
            out.push(CutHit::Face {
                triangle: slot,
                bary: f.bary,
            });
        }
    }
    out
}
