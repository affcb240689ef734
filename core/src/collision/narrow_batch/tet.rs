//! The tet path of the batched narrow phase: a tet's four corner codes, the packed mask of
//! the edges that may cross the swept surface, then its edges and faces against the shared
//! edge table, unrolled per local edge and face.

use super::*;

/// Runs `$body` once for each listed value of `$k` (a `usize` constant in each copy), so
/// that the per-edge and per-face steps of [`tet_hits`] are straight-line code whose table
/// lookups fold to constants.
macro_rules! unrolled {
    ($k:ident in [$($n:literal),*] $body:block) => {
        $({
            const $k: usize = $n;
            $body
        })*
    };
}

// The bits `tet_cross_mask` reads: T0's sides at bits 0 and 3, T1's at bits 1 and 4.
const _: () = assert!(code::T0_POS == 1 && code::T0_NEG == 8 && code::T1_POS == 2 && code::T1_NEG == 16);

/// Bit `k` set for each local edge `k` of a tet ([`TET_EDGES`]) that may cross the swept
/// surface, from its corners' [`SweepTest::node_code`]s: the six
/// [`SweepTest::codes_may_cross`] at once, one byte an edge in a `u64`.
#[inline(always)]
pub(crate) fn tet_cross_mask(codes: [u8; 4]) -> u32 {
    let [c0, c1, c2, c3] = codes.map(u64::from);
    // Byte k of `x` and of `y`: the codes of the two ends of TET_EDGES[k].
    let x = (c0 * 0x01_0101) | (c1 * 0x0001_0100_0000) | (c2 << 40);
    let y = c1 | (c2 << 8) | (c3 << 16) | (c2 << 24) | (c3 << 32) | (c3 << 40);
    let both = x & y;
    // Bit 0 of a byte: both ends strictly on one side of T0's plane; bit 1: of T1's.
    let sides = (both | (both >> 3)) & 0x0303_0303_0303;
    let apart = sides & (sides >> 1) & 0x0101_0101_0101;
    // Bit 0 of byte k to bit k.
    let packed = (apart.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u32;
    !packed & 0x3f
}

/// Whether all four corners of a tet, their [`SweepTest::node_code`]s ANDed into `all`,
/// lie strictly on one side of T0's plane and strictly on one side of T1's: exactly when
/// [`tet_cross_mask`] is 0 (every pair of corners, so every edge, is on one side of each
/// plane only when all four are, as no code has both sides of a plane).
#[inline(always)]
pub(crate) fn tet_all_apart(all: u8) -> bool {
    all & (code::T0_POS | code::T0_NEG) != 0 && all & (code::T1_POS | code::T1_NEG) != 0
}

/// [`primitive_hits`] for a tetrahedron, written out per edge and per face: the same hits,
/// bit for bit and in the same order. Each local edge is handled once, in order: its
/// entry, its crossing (when it may cross) and, when the tet's faces are tested, its
/// orientation against the active line.
#[inline(always)]
pub(crate) fn tet_hits(
    prim: Candidate<4>,
    positions: &[Vec3],
    test: &SweepTest,
    scratch: &mut NarrowScratch,
    out: &mut Vec<SweptHit>,
) {
    let Some(codes) = tet_codes(prim.nodes, positions, test, scratch) else {
        return;
    };
    // The early outs of `primitive_hits`: bit `k` of `cross` for an edge that may cross
    // the swept surface (and is not excluded); `faces_apart` for a tet whose faces the
    // active edge surely misses.
    let all = codes[0] & codes[1] & codes[2] & codes[3];
    // Most candidates lie strictly on one side of both swept planes: then no edge may
    // cross (`tet_cross_mask` is 0, see `tet_all_apart`) and the faces are apart (T1's
    // side is one of `codes_apart`'s), read off `all` before the mask is packed.
    if tet_all_apart(all) {
        return;
    }
    let c = prim.nodes.map(|k| positions[k as usize]);
    let cross = tet_cross_mask(codes) & !(prim.mask as u32);
    let faces_apart = SweepTest::codes_apart(all);
    if faces_apart && cross == 0 {
        return;
    }
    let walk = TetWalk {
        prim,
        c,
        cross,
        faces_apart,
    };
    let orient_of = walk.edges(test, scratch, out);
    if faces_apart {
        return;
    }
    walk.push_face_hits(&orient_of, test, out);
}

/// The filter codes of the four corners of a tet with nodes `nodes`, from the node cache
/// cut to the length of `positions` (`begin` made it at least that long): one range
/// check of the four nodes serves both, and a corner's position is read only where its
/// code is not cached yet. `None` for a node out of range.
#[inline(always)]
fn tet_codes(
    nodes: [u32; 4],
    positions: &[Vec3],
    test: &SweepTest,
    scratch: &mut NarrowScratch,
) -> Option<[u8; 4]> {
    let stamp = scratch.node_stamp;
    // A shorter cache would drop the tet's hits silently: a caller's bug, caught in tests.
    debug_assert!(
        scratch.nodes.len() >= positions.len(),
        "node cache of {} for {} positions: `NarrowScratch::begin` not called for this mesh",
        scratch.nodes.len(),
        positions.len()
    );
    let cache = scratch.nodes.get_mut(..positions.len())?;
    let n = nodes.map(|n| n as usize);
    if n[0].max(n[1]).max(n[2].max(n[3])) >= cache.len() {
        return None;
    }
    Some(n.map(|k| cached_code(cache, stamp, k, || positions[k], test)))
}

/// A tet past the early outs of [`tet_hits`]: its corners, the local edges that may cross
/// (`cross`) and whether its faces are surely missed (`faces_apart`).
struct TetWalk {
    prim: Candidate<4>,
    c: [Vec3; 4],
    cross: u32,
    faces_apart: bool,
}

impl TetWalk {
    /// Every local edge in order, straight-line code (see [`unrolled`]): its entry, its
    /// crossing and its orientations; returns, per local edge, the orientation of its local
    /// direction `i→j` and of `j→i` (zero when the faces are apart).
    #[inline(always)]
    fn edges(&self, test: &SweepTest, scratch: &mut NarrowScratch, out: &mut Vec<SweptHit>) -> [[f64; 2]; 6] {
        scratch.reserve(6);
        let mut table = scratch.table();
        let mut tests = 0;
        let mut orient_of = [[0.0f64; 2]; 6];
        unrolled!(K in [0, 1, 2, 3, 4, 5] {
            if let Some(o) = self.edge(K, &mut table, &mut tests, test, out) {
                orient_of[K] = o;
            }
        });
        let new = table.new;
        scratch.unique_edges += new;
        scratch.edge_tests += tests;
        orient_of
    }

    /// Local edge `k` (a constant in each unrolled copy): pushes its crossing when it may
    /// cross (counting an exact test in `tests`), and returns its orientations `[i→j, j→i]`
    /// when the faces are tested.
    #[inline(always)]
    fn edge(
        &self,
        k: usize,
        table: &mut Table<'_>,
        tests: &mut u32,
        test: &SweepTest,
        out: &mut Vec<SweptHit>,
    ) -> Option<[f64; 2]> {
        let (c, nodes) = (&self.c, &self.prim.nodes);
        let [i, j] = TET_EDGES[k];
        let may_cross = self.cross & (1 << k) != 0;
        if !may_cross && self.faces_apart {
            return None;
        }
        let (ni, nj) = (nodes[i], nodes[j]);
        let fwd = ni <= nj;
        let en = table.entry_mut(ni, nj, c[i], c[j]);
        if may_cross {
            if en.state == UNKNOWN {
                *tests += 1;
                // The canonically ordered endpoints (only for the rare exact tests).
                let (cp, cq) = canonical_ends(en, fwd, c[i], c[j]);
                en.cross_exactly(cp, cq, &test.pairs);
            }
            push_edge_hit(out, en, fwd, self.prim.slot, k);
        }
        if self.faces_apart {
            return None;
        }
        if !en.oriented {
            let (cp, cq) = canonical_ends(en, fwd, c[i], c[j]);
            en.set_orient(orient(test.a1, test.b1, d(cp), d(cq)));
        }
        Some(en.orient_along(fwd))
    }

    /// Appends the pierce of each face not excluded, straight-line code (see
    /// [`unrolled`]), from its edges' orientations `orient_of`.
    #[inline(always)]
    fn push_face_hits(&self, orient_of: &[[f64; 2]; 6], test: &SweepTest, out: &mut Vec<SweptHit>) {
        let c = &self.c;
        unrolled!(K in [0, 1, 2, 3] {
            if self.prim.mask & ExcludedFeatures::face_bit(K) == 0 {
                let f = TET_FACES[K];
                let side = |s: usize| {
                    let (j, rev) = TET_FACE_EDGES[K][s];
                    orient_of[j][rev as usize]
                };
                if let Some(w) = line_bary([side(0), side(1), side(2)]) {
                    let face = FaceHit { slot: self.prim.slot, k: K, tri: [c[f[0]], c[f[1]], c[f[2]]], w };
                    face.push(out, test.a1, test.b1);
                }
            }
        });
    }
}
