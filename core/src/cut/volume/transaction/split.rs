//! Edge and face splits: a new node on an original edge bisects every tet of the edge's
//! ring, a new node on an original face splits the sub-triangle holding it (in both tets
//! sharing it), or snaps onto a sub-triangle edge near it.

use glam::Vec3;

use super::{FACE_NODE_MIN_BARY, Source, TEMP_FLAGS, TetRef, VolumePlan, sorted3};
use crate::cut::volume::record::EdgeSplit;
use crate::mesh::geometry::TET_FACES;

impl VolumePlan<'_> {
    /// The node on original edge `(a, b)` at parameter `t` from `a`: the existing split
    /// node, or a new one with every tet of the edge's ring bisected.
    pub(super) fn split_edge(&mut self, a: u32, b: u32, t: f32) -> u32 {
        let e = if a < b { [a, b] } else { [b, a] };
        if let Some(s) = self.state.splits.get(&e) {
            return s.node;
        }
        let t = t.clamp(self.snap, 1.0 - self.snap);
        let te = if a < b { t } else { 1.0 - t };
        let m = self.new_node(Source::Lerp {
            a: e[0],
            b: e[1],
            t: te,
        });
        self.state.splits.insert(e, EdgeSplit { node: m, t: te });
        self.state.split_of.insert(m, (e, te));
        let ring = self.tets_with_edge(a, b);
        self.split_tets(ring, &e, m);
        m
    }

    /// Replaces each tet of `tets` by one child per node of `ends`, that node replaced by
    /// `m`: temporary pieces of the tet's group (a plain tet becomes one).
    fn split_tets(&mut self, tets: Vec<TetRef>, ends: &[u32], m: u32) {
        for r in tets {
            let n = self.nodes_of(r);
            let group = self.ensure_group(r);
            self.remove(r);
            for &x in ends {
                let child = n.map(|v| if v == x { m } else { v });
                self.insert(child, TEMP_FLAGS, Some(group));
                self.temporary_created += 1;
            }
        }
    }

    /// The node where an active edge pierced local face `k` of group `g`'s original
    /// (`bary` in `TET_FACES[k]` order): the face's node if it has one, else a new node
    /// splitting the sub-triangle holding the point into three, in both tets sharing it.
    /// `None` when no boundary triangle of the group's pieces holds the point, or when it
    /// lies within [`FACE_NODE_MIN_BARY`] of that triangle's edges.
    pub(super) fn split_face(&mut self, g: u32, corners: [u32; 4], k: usize, bary: Vec3) -> Option<u32> {
        let fc = TET_FACES[k].map(|i| corners[i]);
        let key = sorted3(fc);
        if let Some(&n) = self.state.face_nodes.get(&key) {
            return Some(n);
        }
        let target = self.face_target(fc, key, bary)?;
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return None,
        };
        let (tri, w) = self.sub_triangle_at(&corners, k, &pieces, target)?;
        // Too close to an edge of the sub-triangle: snapped onto that edge, or no face node
        // (see FACE_NODE_MIN_BARY).
        if w.min_element() < FACE_NODE_MIN_BARY {
            if !self.snap_face_points {
                return None;
            }
            return self.snap_face_point(corners, key, tri, w);
        }
        // Kept off the sub-triangle's edges, so no split tet is flat.
        let w = w.max(Vec3::splat(1e-4));
        let w = w / w.element_sum();
        let fbs = self.face_bary(&corners, k, key, tri, w)?;
        Some(self.insert_face_node(key, tri, w, fbs))
    }

    /// A new node at `w` in sub-triangle `tri` of the face with sorted corners `key`
    /// (`fbs`: its barycentric coordinates in that order), splitting the sub-triangle in
    /// both tets sharing it.
    fn insert_face_node(&mut self, key: [u32; 3], tri: [u32; 3], w: Vec3, fbs: Vec3) -> u32 {
        let p = self.new_node(Source::Combo {
            n: [tri[0], tri[1], tri[2], tri[0]],
            w: [w[0], w[1], w[2], 0.0],
        });
        self.state.face_nodes.insert(key, p);
        self.state.face_of.insert(p, (key, fbs));
        let sharing: Vec<TetRef> = self
            .tets_with_edge(tri[0], tri[1])
            .into_iter()
            .filter(|&r| self.nodes_of(r).contains(&tri[2]))
            .collect();
        self.split_tets(sharing, &tri, p);
        p
    }

    /// The rest position of the point at `bary` (in `fc` order; clamped at 0 and
    /// normalised) on the face with corners `fc`, sorted `key`; `None` when the weights
    /// sum to nothing.
    fn face_target(&self, fc: [u32; 3], key: [u32; 3], bary: Vec3) -> Option<Vec3> {
        let mut sb = Vec3::ZERO;
        for i in 0..3 {
            let j = key.iter().position(|&v| v == fc[i])?;
            sb[j] = bary[i].max(0.0);
        }
        let sum = sb.element_sum();
        if sum.is_nan() || sum <= 0.0 {
            return None;
        }
        sb /= sum;
        Some((0..3).map(|i| self.rest(key[i]) * sb[i]).sum())
    }

    /// The boundary triangle of `pieces` on local face `k` of the original with
    /// `corners` that holds `target`, with its barycentric coordinates (1e-4 of slack);
    /// the first one in piece and face order.
    fn sub_triangle_at(
        &self,
        corners: &[u32; 4],
        k: usize,
        pieces: &[TetRef],
        target: Vec3,
    ) -> Option<([u32; 3], Vec3)> {
        for &r in pieces {
            let n = self.nodes_of(r);
            for f in TET_FACES {
                let tri = f.map(|i| n[i]);
                if !self.tri_on_face(corners, &tri, k) {
                    continue;
                }
                let [a, b, c] = tri.map(|v| self.rest(v));
                if let Some(w) = triangle_bary(a, b, c, target)
                    && w.min_element() >= -1e-4
                {
                    return Some((tri, w));
                }
            }
        }
        None
    }

    /// The barycentric coordinates, in the sorted face `key` of local face `k`, of the
    /// point at `w` in its sub-triangle `tri`.
    fn face_bary(&self, corners: &[u32; 4], k: usize, key: [u32; 3], tri: [u32; 3], w: Vec3) -> Option<Vec3> {
        let fc = TET_FACES[k].map(|i| corners[i]);
        let mut fb = Vec3::ZERO;
        for i in 0..3 {
            let b = self.state.bary_in(corners, tri[i])?;
            let bf = Vec3::new(b[TET_FACES[k][0]], b[TET_FACES[k][1]], b[TET_FACES[k][2]]);
            fb += bf * w[i];
        }
        // fb is in TET_FACES[k] order; store it in sorted order.
        let mut fbs = Vec3::ZERO;
        for i in 0..3 {
            let j = key.iter().position(|&v| v == fc[i])?;
            fbs[j] = fb[i];
        }
        Some(fbs)
    }

    /// A face point within [`FACE_NODE_MIN_BARY`] of an edge `(u, v)` of the sub-triangle
    /// `tri` holding it (barycentric `w`) on the face with sorted corners `key` of the
    /// original `corners`: near a vertex of `tri` that is not a corner, that node; near an
    /// edge inside the face, a face node on it, with every tet holding the edge bisected
    /// there (both sides of the face), so the cut passes through it with no sliver.
    /// `None` (the fallback: no face node) near a corner or an edge on the face's boundary.
    fn snap_face_point(&mut self, corners: [u32; 4], key: [u32; 3], tri: [u32; 3], w: Vec3) -> Option<u32> {
        const TOL: f32 = 1e-6;
        let i = (0..3).min_by(|&a, &b| w[a].total_cmp(&w[b]))?;
        let (j, l) = ((i + 1) % 3, (i + 2) % 3);
        let (u, v) = (tri[j], tri[l]);
        if w[j].min(w[l]) < FACE_NODE_MIN_BARY {
            let m = if w[j] >= w[l] { u } else { v };
            return (!corners.contains(&m)).then_some(m);
        }
        let (bu, bv) = (self.state.bary_in(&corners, u)?, self.state.bary_in(&corners, v)?);
        if (0..4).filter(|&c| bu[c] > TOL || bv[c] > TOL).count() <= 2 {
            return None;
        }
        let t = w[l] / (w[j] + w[l]);
        let b = bu * (1.0 - t) + bv * t;
        let mut fbs = Vec3::ZERO;
        for (x, &c) in key.iter().enumerate() {
            fbs[x] = b[corners.iter().position(|&q| q == c)?];
        }
        let p = self.new_node(Source::Lerp { a: u, b: v, t });
        self.state.face_nodes.insert(key, p);
        self.state.face_of.insert(p, (key, fbs));
        let ring = self.tets_with_edge(u, v);
        self.split_tets(ring, &[u, v], p);
        self.snapped_face_points += 1;
        Some(p)
    }
}

/// The barycentric coordinates of `target` (projected) in triangle `(a, b, c)`; `None` for
/// a degenerate triangle.
#[inline]
fn triangle_bary(a: Vec3, b: Vec3, c: Vec3, target: Vec3) -> Option<Vec3> {
    let nrm = (b - a).cross(c - a);
    let nn = nrm.length_squared();
    if nn.is_nan() || nn <= 0.0 {
        return None;
    }
    let wa = (b - target).cross(c - target).dot(nrm) / nn;
    let wb = (c - target).cross(a - target).dot(nrm) / nn;
    Some(Vec3::new(wa, wb, 1.0 - wa - wb))
}
