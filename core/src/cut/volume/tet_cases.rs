//! The tetrahedron case table: what to do with a tet from the set of its cut edges.
//!
//! A case is a 6-bit edge mask (bit `k` = local edge `k` of
//! [`crate::mesh::geometry::TET_EDGES`] is cut). The table is generated from
//! five canonical masks mapped through the 24 permutations of the tet's vertices; every
//! other mask is a named skip. [`classify`] reads the table.
//!
//! | family | canonical edges | masks |
//! |---|---|---|
//! | [`TetCase::Corner`] (complete: 1 tet + prism) | ab, ac, ad (around a) | 4 |
//! | [`TetCase::Cycle`] (complete: 2 prisms) | ac, ad, bc, bd ({a,b} vs {c,d}) | 3 |
//! | [`PartialKind::OneEdge`] | ab | 6 |
//! | [`PartialKind::TwoEdgesOnFace`] | ab, ac | 12 |
//! | [`PartialKind::ThreeEdgePath`] | ca, ab, bd | 12 |
//! | skips ([`TetSkip`]) | 3 edges of a face, 2 opposite edges, 4 edges not a cycle, 5, 6 | 26 |

use std::sync::OnceLock;

use crate::mesh::geometry::TET_EDGES;

/// The partial families: the cut front ends inside the tet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PartialKind {
    /// One cut edge (the two pierced faces share it).
    OneEdge,
    /// Two cut edges sharing a vertex (hence a face).
    TwoEdgesOnFace,
    /// Three cut edges forming a path.
    ThreeEdgePath,
}

/// Why a tet's pattern has no re-mesh (the tet is left unchanged).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TetSkip {
    /// The three edges of one face (no surface crosses a triangle's three edges once each).
    FaceTriangle,
    /// Two opposite edges and nothing else.
    OppositeEdges,
    /// Four edges that do not form a cycle.
    FourEdgesNotACycle,
    /// Five cut edges.
    FiveEdges,
    /// All six edges.
    SixEdges,
}

/// What to do with one tet, from its cut-edge mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TetCase {
    /// No edge cut: no topological change.
    NoChange,
    /// Complete: the three edges around `apex` are cut; the corner tet separates from the
    /// prism.
    Corner {
        /// Local vertex 0..=3.
        apex: u8,
    },
    /// Complete: a 4-cycle of edges is cut; the prism of vertices `pair` separates from
    /// the prism of the other two.
    Cycle {
        /// The two local vertices on one side (sorted).
        pair: [u8; 2],
    },
    /// The front ends inside the tet: the cut edges are split (the neighbours' rings
    /// re-meshed to contain their nodes), nothing opens.
    Partial(PartialKind),
    /// Not handled; the tet is left alone.
    Skipped(TetSkip),
}

impl TetCase {
    /// Whether the case separates the tet (corner or cycle).
    pub fn is_complete(self) -> bool {
        matches!(self, TetCase::Corner { .. } | TetCase::Cycle { .. })
    }
}

/// The local edge joining local vertices `i` and `j` (`i != j`).
pub fn edge_index(i: usize, j: usize) -> usize {
    let (a, b) = if i < j { (i, j) } else { (j, i) };
    TET_EDGES
        .iter()
        .position(|e| e[0] == a && e[1] == b)
        .expect("distinct local vertices")
}

/// The 24 permutations of the tet's four vertices (`p[i]` is the image of vertex `i`).
pub fn permutations() -> Vec<[usize; 4]> {
    let mut out = Vec::with_capacity(24);
    for a in 0..4 {
        for b in 0..4 {
            for c in 0..4 {
                for d in 0..4 {
                    let p = [a, b, c, d];
                    if (0..4).all(|i| (0..i).all(|j| p[i] != p[j])) {
                        out.push(p);
                    }
                }
            }
        }
    }
    out
}

fn mask_of(edges: &[[usize; 2]], p: [usize; 4]) -> u8 {
    edges
        .iter()
        .fold(0u8, |m, e| m | 1 << edge_index(p[e[0]], p[e[1]]))
}

fn skip_of(mask: u8) -> TetSkip {
    match mask.count_ones() {
        3 => TetSkip::FaceTriangle,
        2 => TetSkip::OppositeEdges,
        4 => TetSkip::FourEdgesNotACycle,
        5 => TetSkip::FiveEdges,
        _ => TetSkip::SixEdges,
    }
}

/// The generated table: entry `mask` is the case of that edge mask.
pub fn table() -> &'static [TetCase; 64] {
    static TABLE: OnceLock<[TetCase; 64]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t: [Option<TetCase>; 64] = [None; 64];
        t[0] = Some(TetCase::NoChange);
        for p in permutations() {
            let corner = mask_of(&[[0, 1], [0, 2], [0, 3]], p);
            t[corner as usize] = Some(TetCase::Corner { apex: p[0] as u8 });
            let cycle = mask_of(&[[0, 2], [0, 3], [1, 2], [1, 3]], p);
            let pair = [p[0].min(p[1]) as u8, p[0].max(p[1]) as u8];
            // {a, b} and {c, d} give the same mask: keep the pair holding vertex 0.
            if pair[0] == 0 || t[cycle as usize].is_none() {
                t[cycle as usize] = Some(TetCase::Cycle { pair });
            }
            t[mask_of(&[[0, 1]], p) as usize] = Some(TetCase::Partial(PartialKind::OneEdge));
            t[mask_of(&[[0, 1], [0, 2]], p) as usize] = Some(TetCase::Partial(PartialKind::TwoEdgesOnFace));
            t[mask_of(&[[2, 0], [0, 1], [1, 3]], p) as usize] =
                Some(TetCase::Partial(PartialKind::ThreeEdgePath));
        }
        let mut out = [TetCase::NoChange; 64];
        for (m, c) in t.iter().enumerate() {
            out[m] = c.unwrap_or(TetCase::Skipped(skip_of(m as u8)));
        }
        out
    })
}

/// The case of a cut-edge mask (bits above 5 are ignored).
pub fn classify(mask: u8) -> TetCase {
    table()[(mask & 63) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn every_edge_mask_is_handled_or_a_named_skip() {
        let mut count: HashMap<&'static str, usize> = HashMap::new();
        for m in 0..64u8 {
            let name = match classify(m) {
                TetCase::NoChange => "none",
                TetCase::Corner { .. } => "corner",
                TetCase::Cycle { .. } => "cycle",
                TetCase::Partial(PartialKind::OneEdge) => "one",
                TetCase::Partial(PartialKind::TwoEdgesOnFace) => "two",
                TetCase::Partial(PartialKind::ThreeEdgePath) => "path",
                TetCase::Skipped(TetSkip::FaceTriangle) => "tri",
                TetCase::Skipped(TetSkip::OppositeEdges) => "opp",
                TetCase::Skipped(TetSkip::FourEdgesNotACycle) => "four",
                TetCase::Skipped(TetSkip::FiveEdges) => "five",
                TetCase::Skipped(TetSkip::SixEdges) => "six",
            };
            *count.entry(name).or_default() += 1;
        }
        let expect = [
            ("none", 1),
            ("corner", 4),
            ("cycle", 3),
            ("one", 6),
            ("two", 12),
            ("path", 12),
            ("tri", 4),
            ("opp", 3),
            ("four", 12),
            ("five", 6),
            ("six", 1),
        ];
        for (k, v) in expect {
            assert_eq!(count.get(k).copied().unwrap_or(0), v, "{k}");
        }
        assert_eq!(permutations().len(), 24);
    }

    #[test]
    fn corner_and_cycle_cases_name_their_vertices() {
        for apex in 0..4 {
            let m = (0..4)
                .filter(|&j| j != apex)
                .fold(0u8, |m, j| m | 1 << edge_index(apex, j));
            assert_eq!(classify(m), TetCase::Corner { apex: apex as u8 });
        }
        // Cut ac, ad, bc, bd: {a, b} against {c, d}.
        let m = [[0, 2], [0, 3], [1, 2], [1, 3]]
            .iter()
            .fold(0u8, |m, e| m | 1 << edge_index(e[0], e[1]));
        assert_eq!(classify(m), TetCase::Cycle { pair: [0, 1] });
        // Opposite edges ab + cd.
        assert_eq!(
            classify(1 << edge_index(0, 1) | 1 << edge_index(2, 3)),
            TetCase::Skipped(TetSkip::OppositeEdges)
        );
    }
}
