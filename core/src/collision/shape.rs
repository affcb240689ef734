//! The local numbering of a primitive kind as the batched narrow phase reads it: its
//! edges, its faces, and which edge each side of a face runs along.

use super::sweep_test::SweepTest;
use crate::mesh::geometry::{TET_EDGES, TET_FACES};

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
    /// Local edges, as pairs of local corners.
    pub edges: [[usize; 2]; E],
    /// Local faces, as triples of local corners.
    pub faces: [[usize; 3]; F],
    /// Per face, the local edge of each directed side (see [`face_edges`]).
    pub face_edges: [[(usize, bool); 3]; F],
}

impl<const V: usize, const E: usize, const F: usize> Shape<V, E, F> {
    /// The shape with local `edges` and `faces`.
    pub(crate) const fn new(edges: [[usize; 2]; E], faces: [[usize; 3]; F]) -> Self {
        Self {
            edges,
            faces,
            face_edges: face_edges(edges, faces),
        }
    }

    /// Bit `k` set for each local edge `k` whose corners' codes `codes` may cross the
    /// swept surface ([`SweepTest::codes_may_cross`]).
    #[inline(always)]
    pub(super) fn cross_mask(&self, codes: &[u8; V]) -> u32 {
        let mut cross = 0u32;
        for (k, &[i, j]) in self.edges.iter().enumerate() {
            cross |= (SweepTest::codes_may_cross(codes[i], codes[j]) as u32) << k;
        }
        cross
    }
}

/// For each tet face, the local edge of each of its directed sides and whether the side
/// runs against the edge's local direction (see [`face_edges`]).
pub(super) const TET_FACE_EDGES: [[(usize, bool); 3]; 4] = face_edges(TET_EDGES, TET_FACES);
