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
    EdgeCrossing, FacePierce, d, edge_vs_sweep_pairs, line_bary, order_key, orient, segment_plane,
};
use super::primitives::SweepTest;
use super::query::SweptHit;

/// Crossing state of an entry: not computed yet.
const UNKNOWN: u8 = 0;
/// Crossing state of an entry: computed, no crossing.
const MISS: u8 = 1;
/// Crossing state of an entry: computed, crossing in `t, u, s, point`.
const HIT: u8 = 2;

/// The probed part of a table slot (kept apart from its [`EdgeEntry`] so that a probe
/// reads 16 bytes a slot).
#[derive(Clone, Copy, Debug, Default)]
struct EdgeKey {
    /// `(min node << 32) | max node`.
    key: u64,
    /// The query that wrote this slot (slots of older queries count as empty).
    stamp: u32,
}

/// One unique edge of a query (the values of a table slot).
#[derive(Clone, Copy, Debug, Default)]
struct EdgeEntry {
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

/// Bits of a [`NarrowScratch::nodes`] word below the query stamp (the node's code).
const CODE_BITS: u32 = 8;

/// Scratch of the batched narrow phase, held by [`super::SweptQueryWorkspace`]: the
/// per-query edge table and the per-node filter codes. It only grows (the node cache to
/// the mesh's node count, 4 bytes a node), so steady-state queries do not allocate.
#[derive(Clone, Debug, Default)]
pub struct NarrowScratch {
    /// The table's probed keys; `entries[i]` holds the values of `keys[i]`.
    keys: Vec<EdgeKey>,
    entries: Vec<EdgeEntry>,
    stamp: u32,
    shift: u32,
    /// Per mesh node: `(query stamp << CODE_BITS) | SweepTest::node_code` of the query that
    /// last computed it (an older stamp counts as not computed).
    nodes: Vec<u32>,
    /// This query's stamp of `nodes` (below `1 << (32 − CODE_BITS)`).
    node_stamp: u32,
    /// Unique edges met by the last query.
    pub(crate) unique_edges: u32,
    /// Exact edge-vs-sweep tests run by the last query.
    pub(crate) edge_tests: u32,
}

impl NarrowScratch {
    /// Starts a query expected to meet about `expected` unique edges (the table starts at
    /// twice that and grows between primitives when needed, see [`Self::reserve`]) over a
    /// mesh of `node_count` nodes.
    pub(crate) fn begin(&mut self, expected: usize, node_count: usize) {
        self.begin_nodes(node_count);
        let want = (2 * expected).max(64).next_power_of_two();
        if self.keys.len() < want {
            self.keys = vec![EdgeKey::default(); want];
            self.entries = vec![EdgeEntry::default(); want];
            self.stamp = 0;
        }
        self.shift = 64 - self.keys.len().trailing_zeros();
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.keys.iter_mut().for_each(|e| e.stamp = 0);
            self.stamp = 1;
        }
        self.unique_edges = 0;
        self.edge_tests = 0;
    }

    /// Starts the node-code cache of a query over a mesh of `node_count` nodes (the cache
    /// grows to it, never shrinks; codes of earlier queries go stale with the stamp).
    fn begin_nodes(&mut self, node_count: usize) {
        if self.nodes.len() < node_count {
            self.nodes.resize(node_count, 0);
        }
        self.node_stamp += 1;
        if self.node_stamp >= 1 << (32 - CODE_BITS) {
            self.nodes.iter_mut().for_each(|n| *n = 0);
            self.node_stamp = 1;
        }
    }

    /// [`SweepTest::node_code`] of mesh node `n` at `p` (its position), computed once per
    /// query. Call after [`Self::begin`] with at least `n + 1` nodes.
    #[inline(always)]
    fn node_code(&mut self, n: usize, p: Vec3, test: &SweepTest) -> u8 {
        let word = &mut self.nodes[n];
        if *word >> CODE_BITS == self.node_stamp {
            return *word as u8;
        }
        let code = test.node_code(p);
        *word = (self.node_stamp << CODE_BITS) | code as u32;
        code
    }

    /// Makes room for `more` new edges at a load of at most one half (so a probe always
    /// ends): doubles the table and re-inserts this query's entries when needed. Call
    /// between primitives only (it moves entries).
    #[inline]
    pub(crate) fn reserve(&mut self, more: usize) {
        if 2 * (self.unique_edges as usize + more) > self.keys.len() {
            self.grow(self.unique_edges as usize + more);
        }
    }

    #[cold]
    fn grow(&mut self, need: usize) {
        let len = (4 * need).next_power_of_two().max(2 * self.keys.len());
        let old_keys = std::mem::replace(&mut self.keys, vec![EdgeKey::default(); len]);
        let old = std::mem::replace(&mut self.entries, vec![EdgeEntry::default(); len]);
        self.shift = 64 - len.trailing_zeros();
        let mask = len - 1;
        for (k, e) in old_keys
            .into_iter()
            .zip(old)
            .filter(|(k, _)| k.stamp == self.stamp)
        {
            let mut i = (k.key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize;
            while self.keys[i].stamp == self.stamp {
                i = (i + 1) & mask;
            }
            self.keys[i] = k;
            self.entries[i] = e;
        }
    }

    /// The entry of edge `(n0, n1)`, created (crossing and face orientation unknown) if
    /// this query has not met it.
    #[inline]
    fn entry(&mut self, n0: u32, n1: u32) -> usize {
        let key = ((n0.min(n1) as u64) << 32) | n0.max(n1) as u64;
        let mask = self.keys.len() - 1;
        let mut i = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize;
        loop {
            let e = &mut self.keys[i];
            if e.stamp != self.stamp {
                *e = EdgeKey {
                    key,
                    stamp: self.stamp,
                };
                self.entries[i] = EdgeEntry::default();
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
/// per-primitive path would), skipping the features in `mask`. `scratch` must have begun
/// this query with [`NarrowScratch::begin`] over `positions.len()` nodes.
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
    // The corners and their filter codes (each node's computed once per query).
    let mut c = [Vec3::ZERO; V];
    let mut codes = [0u8; V];
    for k in 0..V {
        let n = nodes[k] as usize;
        match positions.get(n) {
            Some(&p) => {
                c[k] = p;
                codes[k] = scratch.node_code(n, p, test);
            }
            None => return,
        }
    }
    let (a1, b1) = (test.a1, test.b1);
    // Early outs on the swept triangles' planes (conservative, with the prefilter's margin):
    // an edge with both ends strictly on one side of both planes cannot cross; a primitive
    // strictly on one side of T1's plane cannot meet the active edge a1→b1, which lies in it.
    let mut may_cross = [false; E];
    for (k, e) in shape.edges.iter().enumerate() {
        may_cross[k] =
            mask & ExcludedFeatures::edge_bit(k) == 0 && SweepTest::codes_may_cross(codes[e[0]], codes[e[1]]);
    }
    // The active edge's faces are tested only near it: a primitive apart from T1's plane,
    // from a plane through the active line, or beyond an end of the active edge is skipped.
    let faces_apart = SweepTest::codes_apart(codes.iter().fold(u8::MAX, |all, &x| all & x));
    if faces_apart && !may_cross.iter().any(|&m| m) {
        return;
    }
    scratch.reserve(E);
    // Per local edge: the order of its endpoints (`lt`: q < p, `gt`: p < q) and its table
    // entry.
    let keys = c.map(order_key);
    let mut lt = [false; E];
    let mut gt = [false; E];
    for k in 0..E {
        let [i, j] = shape.edges[k];
        lt[k] = keys[j] < keys[i];
        gt[k] = keys[i] < keys[j];
    }
    let mut entry = [0usize; E];
    for (k, e) in shape.edges.iter().enumerate() {
        if faces_apart && !may_cross[k] {
            continue;
        }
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

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::{CODE_BITS, NarrowScratch};
    use crate::collision::{SweepTest, SweptEdge};

    #[test]
    fn node_codes_are_recomputed_for_each_query_through_the_stamp_wrap() {
        // Two sweeps that put the same points on different sides: a code cached by one
        // query must never be returned to the next, also when the stamp wraps around.
        let up = SweepTest::new(&SweptEdge::new(
            Vec3::X,
            -Vec3::X,
            Vec3::X + Vec3::Y,
            Vec3::Y - Vec3::X,
        ));
        let down = SweepTest::new(&SweptEdge::new(
            Vec3::X,
            -Vec3::X,
            Vec3::X - Vec3::Y,
            -Vec3::Y - Vec3::X,
        ));
        let points = [
            Vec3::new(0.1, 0.5, 2.0),
            Vec3::new(-0.3, 0.2, -1.0),
            Vec3::new(0.0, 0.9, 0.5),
        ];
        assert!(points.iter().any(|&p| up.node_code(p) != down.node_code(p)));
        let mut s = NarrowScratch::default();
        s.begin(0, points.len());
        s.node_stamp = (1 << (32 - CODE_BITS)) - 3;
        for k in 0..6 {
            s.begin(0, points.len());
            let test = if k % 2 == 0 { &up } else { &down };
            for _ in 0..2 {
                for (n, &p) in points.iter().enumerate() {
                    assert_eq!(s.node_code(n, p, test), test.node_code(p), "query {k}, node {n}");
                }
            }
        }
        assert!(s.node_stamp < 8, "the stamp wrapped: {}", s.node_stamp);
    }
}
