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

use glam::{DVec3, Vec3};

use super::excluded::ExcludedFeatures;
use super::narrow::{
    EdgeCrossing, FacePierce, SweepPairs, SweptHit, d, edge_vs_sweep_pairs, line_bary, order_sign, orient,
    segment_plane,
};
use super::shape::{Shape, TET_FACE_EDGES};
use super::sweep_test::{SweepTest, code};
use crate::mesh::geometry::{TET_EDGES, TET_FACES};

mod tet;
pub(crate) use tet::tet_hits;

/// Crossing state of an entry: not computed yet.
const UNKNOWN: u8 = 0;
/// Crossing state of an entry: computed, no crossing.
const MISS: u8 = 1;
/// Crossing state of an entry: computed, crossing in `crossing` / `t_back`.
const HIT: u8 = 2;

/// One slot of the table: the probed key, and the values of its edge (one 64-byte slot,
/// so that a probe and the values it finds cost one bounds check).
#[derive(Clone, Copy, Debug, Default)]
struct Slot {
    /// `(min node << 32) | max node`.
    key: u64,
    /// The query that wrote this slot (slots of older queries count as empty).
    stamp: u32,
    /// The edge's values.
    entry: EdgeEntry,
}

/// One unique edge of a query (the values of a table slot). Its two directions are the
/// *forward* one (from its lower node id to its higher one) and the *backward* one; each
/// value a primitive reads is kept for both, already as that direction needs it (the
/// canonical value, or its mirror when the direction runs against the canonical order of
/// the endpoints' positions), so that a primitive only picks one by comparing node ids.
#[derive(Clone, Copy, Debug)]
struct EdgeEntry {
    state: u8,
    /// Whether `orient` is computed (only once some primitive tests its faces).
    oriented: bool,
    /// The position of the higher node orders before the lower one's ([`order_sign`]):
    /// the canonical order runs backward.
    back_canonical: bool,
    /// The position of the lower node orders before the higher one's: the canonical
    /// order runs forward. (Neither for equal positions: then no value is mirrored.)
    fwd_canonical: bool,
    /// The crossing with `t` along the forward direction.
    crossing: EdgeCrossing,
    /// `t` along the backward direction.
    t_back: f32,
    /// `orient(a1, b1, P, Q)` on the canonically ordered endpoints `P, Q`, as the
    /// forward and the backward direction see it (negated when it runs against `P→Q`).
    orient: [f64; 2],
}

impl EdgeEntry {
    const EMPTY: Self = Self {
        state: UNKNOWN,
        oriented: false,
        back_canonical: false,
        fwd_canonical: false,
        crossing: EdgeCrossing {
            t: 0.0,
            u: 0.0,
            s: 0.0,
            point: Vec3::ZERO,
        },
        t_back: 0.0,
        orient: [0.0; 2],
    };
}

impl EdgeEntry {
    /// Records the exact crossing test's answer on the canonically ordered endpoints
    /// `cp, cq` (`t` mirrored for the direction that runs against them).
    #[inline]
    fn set_crossing(&mut self, hit: Option<(f64, f64, f64)>, cp: Vec3, cq: Vec3) {
        match hit {
            Some((t, u, s)) => {
                self.state = HIT;
                let mirror = |m: bool| if m { 1.0 - t } else { t } as f32;
                self.crossing = EdgeCrossing {
                    t: mirror(self.back_canonical),
                    u: u as f32,
                    s: s as f32,
                    point: d(cp).lerp(d(cq), t).as_vec3(),
                };
                self.t_back = mirror(self.fwd_canonical);
            }
            None => self.state = MISS,
        }
    }

    /// [`Self::set_crossing`] of the exact test against `pairs` (out of line: the tet
    /// path's hot per-edge code keeps its registers).
    #[inline(never)]
    fn cross_exactly(&mut self, cp: Vec3, cq: Vec3, pairs: &SweepPairs) {
        self.set_crossing(edge_vs_sweep_pairs(d(cp), d(cq), pairs), cp, cq);
    }

    /// The face orientations as a local edge sees them, `[i→j, j→i]`: forward first when
    /// the edge runs forward (`fwd`).
    #[inline(always)]
    fn orient_along(&self, fwd: bool) -> [f64; 2] {
        if fwd {
            self.orient
        } else {
            [self.orient[1], self.orient[0]]
        }
    }

    /// Records the canonical face orientation `o` for both directions.
    #[inline]
    fn set_orient(&mut self, o: f64) {
        self.orient = [
            if self.back_canonical { -o } else { o },
            if self.fwd_canonical { -o } else { o },
        ];
        self.oriented = true;
    }
}

impl Default for EdgeEntry {
    fn default() -> Self {
        Self::EMPTY
    }
}

/// Bits of a [`NarrowScratch::nodes`] word below the query stamp (the node's code).
const CODE_BITS: u32 = 8;

/// Scratch of the batched narrow phase, held by [`super::SweptQueryWorkspace`]: the
/// per-query edge table and the per-node filter codes. It only grows (the node cache to
/// the mesh's node count, 4 bytes a node), so steady-state queries do not allocate.
#[derive(Clone, Debug, Default)]
pub struct NarrowScratch {
    /// The table.
    slots: Vec<Slot>,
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
        if self.slots.len() < want {
            self.slots = vec![Slot::default(); want];
            self.stamp = 0;
        }
        self.shift = 64 - self.slots.len().trailing_zeros();
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.slots.iter_mut().for_each(|e| e.stamp = 0);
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
        cached_code(&mut self.nodes, self.node_stamp, n, || p, test)
    }

    /// Makes room for `more` new edges at a load of at most one half (so a probe always
    /// ends): doubles the table and re-inserts this query's entries when needed. Call
    /// between primitives only (it moves entries).
    #[inline]
    pub(crate) fn reserve(&mut self, more: usize) {
        if 2 * (self.unique_edges as usize + more) > self.slots.len() {
            self.grow(self.unique_edges as usize + more);
        }
    }

    #[cold]
    fn grow(&mut self, need: usize) {
        let len = (4 * need).next_power_of_two().max(2 * self.slots.len());
        let old = std::mem::replace(&mut self.slots, vec![Slot::default(); len]);
        self.shift = 64 - len.trailing_zeros();
        let mask = len - 1;
        for k in old.into_iter().filter(|k| k.stamp == self.stamp) {
            let mut i = (k.key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize;
            while self.slots[i].stamp == self.stamp {
                i = (i + 1) & mask;
            }
            self.slots[i] = k;
        }
    }

    /// The table for the probes of one primitive (call after [`Self::reserve`]); add its
    /// `new` to `unique_edges` when done.
    #[inline(always)]
    fn table(&mut self) -> Table<'_> {
        // `begin` made the table at least 64 slots long.
        assert!(!self.slots.is_empty());
        Table {
            mask: self.slots.len() - 1,
            slots: &mut self.slots,
            stamp: self.stamp,
            shift: self.shift,
            new: 0,
        }
    }
}

/// [`NarrowScratch`]'s table as one primitive probes it: its length, stamp and shift copied
/// into locals, so that they stay in registers across the primitive's edges (a store to a
/// slot does not make them reload).
struct Table<'a> {
    slots: &'a mut [Slot],
    mask: usize,
    stamp: u32,
    shift: u32,
    /// Edges this primitive met first.
    new: u32,
}

impl Table<'_> {
    /// The entry of edge `(n0, n1)` with node positions `p0, p1`, created (crossing and
    /// face orientation unknown, the canonical order of its endpoints set) if this query
    /// has not met it.
    #[inline(always)]
    fn entry_mut(&mut self, n0: u32, n1: u32, p0: Vec3, p1: Vec3) -> &mut EdgeEntry {
        let i = self.entry(n0, n1, p0, p1);
        &mut self.slots[i].entry
    }

    /// [`Self::entry_mut`]'s index in the table.
    #[inline(always)]
    fn entry(&mut self, n0: u32, n1: u32, p0: Vec3, p1: Vec3) -> usize {
        let key = ((n0.min(n1) as u64) << 32) | n0.max(n1) as u64;
        let mut i = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize & self.mask;
        loop {
            let e = &mut self.slots[i];
            if e.stamp != self.stamp {
                // The order of the forward direction's endpoints (lower node id first):
                // `order_sign` is antisymmetric, so the other call order is its negation.
                let order = if n0 <= n1 {
                    order_sign(p0, p1)
                } else {
                    -order_sign(p0, p1)
                };
                // Only the fields read before they are computed are written: the values
                // (`crossing`, `t_back`, `orient`) keep an older query's bits, read only
                // once `state` / `oriented` say they are this query's.
                e.key = key;
                e.stamp = self.stamp;
                e.entry.state = UNKNOWN;
                e.entry.oriented = false;
                e.entry.back_canonical = order < 0;
                e.entry.fwd_canonical = order > 0;
                self.new += 1;
                return i;
            }
            if e.key == key {
                return i;
            }
            i = (i + 1) & self.mask;
        }
    }
}

/// [`NarrowScratch::node_code`] on its node cache `cache` (`nodes`, or a prefix of it) at
/// this query's stamp `stamp`, the node's position `p()` read only when not cached.
#[inline(always)]
fn cached_code(cache: &mut [u32], stamp: u32, n: usize, p: impl FnOnce() -> Vec3, test: &SweepTest) -> u8 {
    let word = &mut cache[n];
    if *word >> CODE_BITS == stamp {
        return *word as u8;
    }
    let code = test.node_code(p());
    *word = (stamp << CODE_BITS) | code as u32;
    code
}

/// One candidate primitive of a query as the batched narrow phase tests it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Candidate<const V: usize> {
    /// Element slot.
    pub slot: u32,
    /// Its mesh nodes.
    pub nodes: [u32; V],
    /// Its excluded-feature mask (see [`ExcludedFeatures`]).
    pub mask: u16,
}

/// Appends the hits of `test` against the primitive `prim` (as the per-primitive path
/// would), skipping the features in its mask. `scratch` must have begun this query with
/// [`NarrowScratch::begin`] over `positions.len()` nodes.
///
/// The edges' values come from the table in the direction each local edge runs (forward
/// when its first node id is the lower one, see [`EdgeEntry`]), so nothing is ordered or
/// mirrored per primitive.
#[inline(always)]
pub(crate) fn primitive_hits<const V: usize, const E: usize, const F: usize>(
    shape: &Shape<V, E, F>,
    prim: Candidate<V>,
    positions: &[Vec3],
    test: &SweepTest,
    scratch: &mut NarrowScratch,
    out: &mut Vec<SweptHit>,
) {
    let Some((c, codes, all)) = corner_codes(prim.nodes, positions, test, scratch) else {
        return;
    };
    // Early outs on the swept triangles' planes (conservative, with the prefilter's margin):
    // an edge with both ends strictly on one side of T0's or of T1's plane cannot cross (bit
    // `cross` clear); a primitive strictly on one side of T1's plane cannot meet the active
    // edge a1→b1, which lies in it. The active edge's faces are tested only near it: a
    // primitive apart from T1's plane, from a plane through the active line, or beyond an
    // end of the active edge is skipped.
    let cross = shape.cross_mask(&codes) & !(prim.mask as u32) & ((1 << E) - 1);
    let faces_apart = SweepTest::codes_apart(all);
    if faces_apart && cross == 0 {
        return;
    }
    // Every edge's entry when faces are tested, else only those that may cross.
    let need = if faces_apart { cross } else { (1 << E) - 1 };
    let walk = PrimitiveWalk::new(shape, prim, c, need, scratch);
    walk.push_edge_hits(cross, test, scratch, out);
    if faces_apart {
        return;
    }
    let orient_of = walk.orientations(test, scratch);
    walk.push_face_hits(&orient_of, test, out);
}

/// The corners of a primitive with nodes `nodes` and their filter codes (each node's
/// computed once per query), with the codes ANDed; `None` for a node out of range.
#[inline(always)]
fn corner_codes<const V: usize>(
    nodes: [u32; V],
    positions: &[Vec3],
    test: &SweepTest,
    scratch: &mut NarrowScratch,
) -> Option<([Vec3; V], [u8; V], u8)> {
    let mut c = [Vec3::ZERO; V];
    let mut codes = [0u8; V];
    let mut all = u8::MAX;
    for k in 0..V {
        let n = nodes[k] as usize;
        let &p = positions.get(n)?;
        c[k] = p;
        codes[k] = scratch.node_code(n, p, test);
        all &= codes[k];
    }
    Some((c, codes, all))
}

/// A primitive past the early outs of [`primitive_hits`]: its corners and, per local edge,
/// whether it runs forward (from its lower node id) and its table entry.
struct PrimitiveWalk<'a, const V: usize, const E: usize, const F: usize> {
    shape: &'a Shape<V, E, F>,
    prim: Candidate<V>,
    c: [Vec3; V],
    fwd: [bool; E],
    /// Entry index in the table of each edge in `need` (0 for the others).
    entry: [usize; E],
}

impl<'a, const V: usize, const E: usize, const F: usize> PrimitiveWalk<'a, V, E, F> {
    /// Looks up (or creates) the entries of the local edges in `need` for the primitive
    /// `prim` with corners `c`, and counts the edges it met first.
    #[inline(always)]
    fn new(
        shape: &'a Shape<V, E, F>,
        prim: Candidate<V>,
        c: [Vec3; V],
        need: u32,
        scratch: &mut NarrowScratch,
    ) -> Self {
        scratch.reserve(E);
        let nodes = prim.nodes;
        let mut fwd = [false; E];
        let mut entry = [0usize; E];
        let mut table = scratch.table();
        for (k, &[i, j]) in shape.edges.iter().enumerate() {
            fwd[k] = nodes[i] <= nodes[j];
            if need & (1 << k) != 0 {
                entry[k] = table.entry(nodes[i], nodes[j], c[i], c[j]);
            }
        }
        let new = table.new;
        scratch.unique_edges += new;
        Self {
            shape,
            prim,
            c,
            fwd,
            entry,
        }
    }

    /// The canonically ordered endpoints of local edge `k` (its entry `en`'s order).
    /// (`i→j` runs against it when it runs forward and the canonical order backward, or
    /// the other way round: one choice.)
    #[inline(always)]
    fn canonical(&self, en: &EdgeEntry, k: usize) -> (Vec3, Vec3) {
        let [i, j] = self.shape.edges[k];
        canonical_ends(en, self.fwd[k], self.c[i], self.c[j])
    }

    /// Appends the crossing of each local edge in `cross`, testing each unique edge once.
    #[inline(always)]
    fn push_edge_hits(
        &self,
        cross: u32,
        test: &SweepTest,
        scratch: &mut NarrowScratch,
        out: &mut Vec<SweptHit>,
    ) {
        for k in 0..E {
            if cross & (1 << k) == 0 {
                continue;
            }
            let en = &mut scratch.slots[self.entry[k]].entry;
            if en.state == UNKNOWN {
                let (cp, cq) = self.canonical(en, k);
                scratch.edge_tests += 1;
                en.set_crossing(edge_vs_sweep_pairs(d(cp), d(cq), &test.pairs), cp, cq);
            }
            push_edge_hit(out, en, self.fwd[k], self.prim.slot, k);
        }
    }

    /// The face orientation of each edge in both directions, computed once per query
    /// (every edge has an entry here).
    #[inline(always)]
    fn orientations(&self, test: &SweepTest, scratch: &mut NarrowScratch) -> [[f64; 2]; E] {
        let mut orient_of = [[0.0f64; 2]; E];
        for k in 0..E {
            let en = &mut scratch.slots[self.entry[k]].entry;
            if !en.oriented {
                let (cp, cq) = self.canonical(en, k);
                en.set_orient(orient(test.a1, test.b1, d(cp), d(cq)));
            }
            orient_of[k] = en.orient;
        }
        orient_of
    }

    /// Appends the pierce of each face not excluded, from its edges' orientations
    /// `orient_of`.
    #[inline(always)]
    fn push_face_hits(&self, orient_of: &[[f64; 2]; E], test: &SweepTest, out: &mut Vec<SweptHit>) {
        let (c, nodes) = (&self.c, &self.prim.nodes);
        for (k, f) in self.shape.faces.iter().enumerate() {
            if self.prim.mask & ExcludedFeatures::face_bit(k) != 0 {
                continue;
            }
            // Orientation of directed side (x, y) on edge j: the value of its direction.
            let side = |s: usize, x: usize, y: usize| {
                let (j, _) = self.shape.face_edges[k][s];
                orient_of[j][(nodes[x] > nodes[y]) as usize]
            };
            let w = [side(0, f[1], f[2]), side(1, f[2], f[0]), side(2, f[0], f[1])];
            let Some(w) = line_bary(w) else {
                continue;
            };
            let face = FaceHit {
                slot: self.prim.slot,
                k,
                tri: [c[f[0]], c[f[1]], c[f[2]]],
                w,
            };
            face.push(out, test.a1, test.b1);
        }
    }
}

/// The canonically ordered endpoints of a local edge `i→j` with ends `ci, cj`, running
/// forward when `fwd` (its entry `en`'s order). (`i→j` runs against them when it runs
/// forward and the canonical order backward, or the other way round: one choice.)
#[inline(always)]
fn canonical_ends(en: &EdgeEntry, fwd: bool, ci: Vec3, cj: Vec3) -> (Vec3, Vec3) {
    if fwd == en.back_canonical {
        (cj, ci)
    } else {
        (ci, cj)
    }
}

/// Appends the crossing entry `en` holds for local edge `k` of primitive `slot`, if it
/// is a hit (its `t` along the edge's direction: forward when `fwd`).
#[inline(always)]
fn push_edge_hit(out: &mut Vec<SweptHit>, en: &EdgeEntry, fwd: bool, slot: u32, k: usize) {
    if en.state == HIT {
        let mut crossing = en.crossing;
        if !fwd {
            crossing.t = en.t_back;
        }
        out.push(SweptHit::Edge {
            primitive: slot,
            local_edge: k as u8,
            crossing,
        });
    }
}

/// A face the active line passes through: face `k` of primitive `slot`, corners `tri`,
/// the line through it at barycentrics `w`.
struct FaceHit {
    slot: u32,
    k: usize,
    tri: [Vec3; 3],
    w: [f64; 3],
}

impl FaceHit {
    /// Appends the hit of the active edge `a1→b1` on the face when the edge meets its
    /// plane: the face record both narrow paths push.
    #[inline(always)]
    fn push(&self, out: &mut Vec<SweptHit>, a1: DVec3, b1: DVec3) {
        let (dt, w) = (self.tri.map(d), self.w);
        if let Some(u) = segment_plane(a1, b1, dt) {
            out.push(SweptHit::Face {
                primitive: self.slot,
                local_face: self.k as u8,
                pierce: FacePierce {
                    u: u as f32,
                    bary: [w[0] as f32, w[1] as f32, w[2] as f32],
                    point: (dt[0] * w[0] + dt[1] * w[1] + dt[2] * w[2]).as_vec3(),
                },
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::tet::{tet_all_apart, tet_cross_mask};
    use super::{CODE_BITS, NarrowScratch};
    use crate::collision::{SweepTest, SweptEdge};
    use crate::mesh::geometry::TET_EDGES;

    #[test]
    fn the_packed_cross_mask_gives_each_edges_codes_may_cross_and_the_early_out_its_zero() {
        // Every combination of the four plane bits at the four corners, each with random
        // other bits, then random codes.
        let per_edge = |c: [u8; 4]| {
            (0..6).fold(0, |m, k| {
                let [i, j] = TET_EDGES[k];
                m | (SweepTest::codes_may_cross(c[i], c[j]) as u32) << k
            })
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let plane_bits = [0u8, 1, 2, 8, 16, 3, 9, 10, 17, 18, 24, 25, 26, 19, 11, 27];
        let mut seen = [0usize; 64];
        let mut both_ways = [0usize; 2];
        // Then corners sharing a side of each plane, one corner's plane bits often redrawn.
        let valid = [0u8, 1, 2, 8, 16, 3, 10, 17, 24];
        for n in 0..65_536u32 + 100_000 + 20_000 {
            let c = if n < 65_536 {
                [0, 1, 2, 3].map(|k| plane_bits[(n >> (4 * k)) as usize & 15] | (rng.random::<u8>() & 0xe4))
            } else if n < 165_536 {
                rng.random::<[u8; 4]>()
            } else {
                let common = [3u8, 10, 17, 24][rng.random_range(0..4)];
                let mut c = [0; 4].map(|_: u8| common | (rng.random::<u8>() & 0xe4));
                if rng.random::<bool>() {
                    let k = rng.random_range(0..4);
                    c[k] = valid[rng.random_range(0..valid.len())] | (c[k] & 0xe4);
                }
                c
            };
            let want = per_edge(c);
            assert_eq!(tet_cross_mask(c), want, "codes {c:?}");
            // A node code never has both sides of a plane: there the early out agrees.
            if c.iter().all(|&x| x & 9 != 9 && x & 18 != 18) {
                let apart = tet_all_apart(c[0] & c[1] & c[2] & c[3]);
                assert_eq!(apart, want == 0, "codes {c:?}");
                both_ways[apart as usize] += 1;
            }
            seen[want as usize] += 1;
        }
        assert!(both_ways.iter().all(|&n| n > 1000), "{both_ways:?}");
        assert!(seen.iter().filter(|&&n| n > 0).count() > 30, "{seen:?}");
    }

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
