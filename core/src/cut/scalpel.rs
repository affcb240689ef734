//! Driving cut records from a scalpel's sweep.
//!
//! The scalpel's active edge runs from the tool origin along the tool's −z axis (length
//! [`Scalpel::length`]) and cuts along its +x axis. Between two poses the edge sweeps a
//! quad (`a0 b0 b1 a1`); triangle edges crossing the quad and faces pierced by the edge
//! at the later pose become [`CutHit`]s. This is a brute-force loop over live triangles
//! with an AABB reject over the collision narrow phase (`edge_vs_swept`,
//! `segment_vs_triangle`); a BVH query producing the same hits can replace it.

use glam::{Quat, Vec3};

use crate::collision::{ExcludedFeatures, SweptEdge, swept_hits_brute_force};
use crate::cut::record::CutHit;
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

/// The hits of an active edge swept from `e0 = (a0, b0)` to `e1 = (a1, b1)` against every
/// live triangle: the collision module's exact reference query
/// ([`swept_hits_brute_force`], which skips features flagged excluded), as [`CutHit`]s.
/// A BVH query ([`crate::collision::swept_hits`]) gives the same hits faster.
pub fn sweep_hits(obj: &DeformableObject, e0: (Vec3, Vec3), e1: (Vec3, Vec3)) -> Vec<CutHit> {
    let sweep = SweptEdge::new(e0.0, e0.1, e1.0, e1.1);
    let mut hits = Vec::new();
    swept_hits_brute_force(
        obj.nodes().positions(),
        obj.triangles(),
        &ExcludedFeatures::new(),
        &sweep,
        &mut hits,
    );
    hits.iter().map(CutHit::from).collect()
}
