//! The batched narrow phase of one swept query: all candidate primitives of a traversal
//! tested together, sharing the work their common edges need.
//!
//! A mesh edge is shared by several primitives (about 5 tets, 2 triangles). Per query, each
//! unique edge (keyed by its `(min, max)` node pair) gets one entry in a small open-addressing
//! table ([`NarrowScratch`], reused across queries: no allocation once warm):
//! - its orientation against the active line at t, computed once (when a primitive near the
//!   active edge first tests its faces) and shared by every face
//!   holding the edge (a face's three edge orientations are the face test's barycentrics);
//! - its crossing of the swept surface, computed at most once, only when some primitive
//!   needs it (the plane prefilter of [`SweepTest`] let it through).
//!
//! Every value is computed with the same f64 expressions as [`super::edge_vs_swept`] and
//! [`super::segment_vs_triangle`] on the same canonically ordered endpoints, so the hits are
//! bit for bit those of the per-primitive path ([`super::Primitives::swept_hits`], what
//! [`super::swept_hits_brute_force`] runs), in the same order, each reported per primitive.

use glam::Vec3;

use super::excluded::ExcludedFeatures;
use super::narrow::{
    EdgeCrossing, FacePierce, d, edge_vs_sweep_pairs, less, line_bary, orient, segment_plane,
};
use super::primitives::SweepTest;
use super::query::SweptHit;

/// Crossing state of an entry: not computed yet.
const UNKNOWN: u8 = 0;
/// Crossing state of an entry: computed, no crossing.
const MISS: u8 = 1;
/// Crossing state of an entry: computed, crossing in `t, u, s, point`.
const HIT: u8 = 2;

/// One unique edge of a query.
#[derive(Clone, Copy, Debug, Default)]
struct EdgeEntry {
    key: u64,
    /// The query that wrote this entry (entries of older queries count as empty).
    stamp: u32,
    state: u8,
    /// Whether `face_orient` is computed (only once some primitive tests its faces).
    oriented: bool,
    /// `orient(a1, b1, P, Q)` on the canonically ordered endpoints `P, Q`.
    face_orient: f64,
    /// Crossing parameter along `P→Q` (f64, as [`super::edge_vs_swept`] mirrors it).
    t: f64,
    u: f32,
    s: f32,
    point: Vec3,
}

/// Scratch of the batched narrow phase, held by [`super::SweptQueryWorkspace`]: the
/// per-query edge table. It only grows, so steady-state queries do not allocate.
#[derive(Clone, Debug, Default)]
pub struct NarrowScratch {
    entries: Vec<EdgeEntry>,
    stamp: u32,
    shift: u32,
    /// Unique edges met by the last query.
    pub(crate) unique_edges: u32,
    /// Exact edge-vs-sweep tests run by the last query.
    pub(crate) edge_tests: u32,
}

impl NarrowScratch {
    /// Starts a query expected to meet about `expected` unique edges (the table starts at
    /// twice that and grows between primitives when needed, see [`Self::reserve`]).
    pub(crate) fn begin(&mut self, expected: usize) {
        let want = (2 * expected).max(64).next_power_of_two();
        if self.entries.len() < want {
            self.entries = vec![EdgeEntry::default(); want];
            self.stamp = 0;
        }
        self.shift = 64 - self.entries.len().trailing_zeros();
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.entries.iter_mut().for_each(|e| e.stamp = 0);
            self.stamp = 1;
        }
        self.unique_edges = 0;
        self.edge_tests = 0;
    }

    /// Makes room for `more` new edges at a load of at most one half (so a probe always
    /// ends): doubles the table and re-inserts this query's entries when needed. Call
    /// between primitives only (it moves entries).
    #[inline]
    pub(crate) fn reserve(&mut self, more: usize) {
        if 2 * (self.unique_edges as usize + more) > self.entries.len() {
            self.grow(self.unique_edges as usize + more);
        }
    }

    #[cold]
    fn grow(&mut self, need: usize) {
        let len = (4 * need).next_power_of_two().max(2 * self.entries.len());
        let old = std::mem::replace(&mut self.entries, vec![EdgeEntry::default(); len]);
        self.shift = 64 - len.trailing_zeros();
        let mask = len - 1;
        for e in old.into_iter().filter(|e| e.stamp == self.stamp) {
            let mut i = (e.key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize;
            while self.entries[i].stamp == self.stamp {
                i = (i + 1) & mask;
            }
            self.entries[i] = e;
        }
    }

    /// The entry of edge `(n0, n1)`, created (crossing and face orientation unknown) if
    /// this query has not met it.
    #[inline]
    fn entry(&mut self, n0: u32, n1: u32) -> usize {
        let key = ((n0.min(n1) as u64) << 32) | n0.max(n1) as u64;
        let mask = self.entries.len() - 1;
        let mut i = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize;
        loop {
            let e = &mut self.entries[i];
            if e.stamp != self.stamp {
                *e = EdgeEntry {
                    key,
                    stamp: self.stamp,
                    state: UNKNOWN,
                    ..EdgeEntry::default()
                };
                self.unique_edges += 1;
                return i;
            }
            if e.key == key {
                return i;
            }
            i = (i + 1) & mask;
        }
    }
}

/// For each face, the local edge of each of its directed sides `(f1,f2), (f2,f0), (f0,f1)`
/// and whether the side runs against the edge's local direction.
const fn face_edges<const E: usize, const F: usize>(
    edges: [[usize; 2]; E],
    faces: [[usize; 3]; F],
) -> [[(usize, bool); 3]; F] {
    let mut out = [[(0, false); 3]; F];
    let mut f = 0;
    while f < F {
        let v = faces[f];
        let sides = [[v[1], v[2]], [v[2], v[0]], [v[0], v[1]]];
        let mut s = 0;
        while s < 3 {
            let mut k = 0;
            while k < E {
                let e = edges[k];
                if e[0] == sides[s][0] && e[1] == sides[s][1] {
                    out[f][s] = (k, false);
                } else if e[0] == sides[s][1] && e[1] == sides[s][0] {
                    out[f][s] = (k, true);
                }
                k += 1;
            }
            s += 1;
        }
        f += 1;
    }
    out
}

/// A primitive kind as the batched narrow phase sees it.
pub(crate) struct Shape<const V: usize, const E: usize, const F: usize> {
    pub edges: [[usize; 2]; E],
    pub faces: [[usize; 3]; F],
    face_edges: [[(usize, bool); 3]; F],
}

impl<const V: usize, const E: usize, const F: usize> Shape<V, E, F> {
    pub(crate) const fn new(edges: [[usize; 2]; E], faces: [[usize; 3]; F]) -> Self {
        Self {
            edges,
            faces,
            face_edges: face_edges(edges, faces),
        }
    }
}

/// Appends the hits of `test` against the primitive `slot` with nodes `nodes` (as the
/// per-primitive path would), skipping the features in `mask`.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn primitive_hits<const V: usize, const E: usize, const F: usize>(
    shape: &Shape<V, E, F>,
    slot: u32,
    nodes: [u32; V],
    positions: &[Vec3],
    mask: u16,
    test: &SweepTest,
    scratch: &mut NarrowScratch,
    out: &mut Vec<SweptHit>,
) {
    let mut c = [Vec3::ZERO; V];
    for k in 0..V {
        match positions.get(nodes[k] as usize) {
            Some(&p) => c[k] = p,
            None => return,
        }
    }
    scratch.reserve(E);
    let (a1, b1) = (test.a1, test.b1);
    let sides = c.map(|x| test.sides_fast(x));
    // Early outs on the swept triangles' planes (conservative, with the prefilter's margin):
    // an edge with both ends strictly on one side of both planes cannot cross; a primitive
    // strictly on one side of T1's plane cannot meet the active edge a1→b1, which lies in it.
    let mut may_cross = [false; E];
    for (k, e) in shape.edges.iter().enumerate() {
        may_cross[k] =
            mask & ExcludedFeatures::edge_bit(k) == 0 && SweepTest::edge_may_cross(sides[e[0]], sides[e[1]]);
    }
    // The active edge's faces are tested only near it: a primitive apart from T1's plane,
    // from a plane through the active line, or beyond an end of the active edge is skipped.
    let s1 = sides[0][1];
    let faces_apart = (s1 != 0 && sides.iter().all(|x| x[1] == s1)) || test.misses_active_edge(&c);
    if faces_apart && !may_cross.iter().any(|&m| m) {
        return;
    }
    // Per local edge: its table entry and the order of its endpoints (`lt`: q < p, `gt`: p < q).
    let mut entry = [0usize; E];
    let mut lt = [false; E];
    let mut gt = [false; E];
    for (k, e) in shape.edges.iter().enumerate() {
        if faces_apart && !may_cross[k] {
            continue;
        }
        let (p, q) = (c[e[0]], c[e[1]]);
        lt[k] = less(q, p);
        gt[k] = less(p, q);
        entry[k] = scratch.entry(nodes[e[0]], nodes[e[1]]);
    }
    for (k, e) in shape.edges.iter().enumerate() {
        if !may_cross[k] {
            continue;
        }
        let i = entry[k];
        if scratch.entries[i].state == UNKNOWN {
            let (p, q) = (c[e[0]], c[e[1]]);
            let (cp, cq) = if lt[k] { (q, p) } else { (p, q) };
            scratch.edge_tests += 1;
            let en = &mut scratch.entries[i];
            match edge_vs_sweep_pairs(d(cp), d(cq), &test.pairs) {
                Some((t, u, s)) => {
                    en.state = HIT;
                    en.t = t;
                    en.u = u as f32;
                    en.s = s as f32;
                    en.point = d(cp).lerp(d(cq), t).as_vec3();
                }
                None => en.state = MISS,
            }
        }
        let en = &scratch.entries[i];
        if en.state == HIT {
            let t = if lt[k] { 1.0 - en.t } else { en.t };
            out.push(SweptHit::Edge {
                primitive: slot,
                local_edge: k as u8,
                crossing: EdgeCrossing {
                    t: t as f32,
                    u: en.u,
                    s: en.s,
                    point: en.point,
                },
            });
        }
    }
    if faces_apart {
        return;
    }
    // The face orientation of each edge, computed once per query (every edge has an entry here).
    for (k, e) in shape.edges.iter().enumerate() {
        let en = &mut scratch.entries[entry[k]];
        if !en.oriented {
            let (p, q) = (c[e[0]], c[e[1]]);
            let (cp, cq) = if lt[k] { (q, p) } else { (p, q) };
            en.face_orient = orient(a1, b1, d(cp), d(cq));
            en.oriented = true;
        }
    }
    for (k, f) in shape.faces.iter().enumerate() {
        if mask & ExcludedFeatures::face_bit(k) != 0 {
            continue;
        }
        // Orientation of directed side (x, y) of edge j: the canonical value, negated when
        // y < x (`lt` along the edge's direction, `gt` against it).
        let side = |s: usize| {
            let (j, rev) = shape.face_edges[k][s];
            let o = scratch.entries[entry[j]].face_orient;
            let flip = if rev { gt[j] } else { lt[j] };
            if flip { -o } else { o }
        };
        let w = [side(0), side(1), side(2)];
        let Some(w) = line_bary(w) else {
            continue;
        };
        let dt = [d(c[f[0]]), d(c[f[1]]), d(c[f[2]])];
        let Some(u) = segment_plane(a1, b1, dt) else {
            continue;
        };
        out.push(SweptHit::Face {
            primitive: slot,
            local_face: k as u8,
            pierce: FacePierce {
                u: u as f32,
                bary: [w[0] as f32, w[1] as f32, w[2] as f32],
                point: (dt[0] * w[0] + dt[1] * w[1] + dt[2] * w[2]).as_vec3(),
            },
        });
    }
}
