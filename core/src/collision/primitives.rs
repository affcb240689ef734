//! The element sets a BVH can be built over (triangles, tetrahedra) and their exact tests
//! against a swept active edge.

use glam::Vec3;

use super::bounds::BoundingVolume;
use super::excluded::{ExcludedFeatures, triangle_flag_mask};
use super::narrow::{SweptHit, edge_vs_swept, segment_vs_triangle};
use super::narrow_batch::{Candidate, NarrowScratch, primitive_hits, tet_hits};
use super::shape::Shape;
use super::sweep_test::MARGIN;
pub use super::sweep_test::SweepTest;
use crate::mesh::geometry::{TET_EDGES, TET_FACES, TRI_EDGES};
use crate::mesh::{TetSet, TriangleSet};

/// Whether the active edge a→b may pierce face `f` (false only when both ends lie
/// strictly on one side of its plane, beyond the margin).
#[inline]
fn face_may_pierce(a: Vec3, b: Vec3, f: [Vec3; 3]) -> bool {
    let (e1, e2) = (f[1] - f[0], f[2] - f[0]);
    let n = e1.cross(e2);
    let s = MARGIN * e1.length() * e2.length();
    let (ra, rb) = (a - f[0], b - f[0]);
    let (da, db) = (n.dot(ra), n.dot(rb));
    let (ma, mb) = (
        s * ra.length() + f32::MIN_POSITIVE,
        s * rb.length() + f32::MIN_POSITIVE,
    );
    !((da > ma && db > mb) || (da < -ma && db < -mb))
}
/// An element set whose live slots are BVH primitives.
pub trait Primitives: Sync {
    /// Number of slots, alive or dead.
    fn slot_count(&self) -> usize;
    /// Whether slot `i` is a live primitive.
    fn is_alive(&self, i: usize) -> bool;
    /// Bounds of slot `i` (empty if a node index is out of range of `positions`).
    fn bounds<B: BoundingVolume>(&self, i: usize, positions: &[Vec3]) -> B;
    /// The nodes of slot `i` padded to four (a triangle repeats its last node), the copy
    /// a BVH leaf keeps so that refits read its primitive without touching the element set.
    fn leaf_nodes(&self, i: usize) -> [u32; 4];
    /// Excluded-feature mask of slot `i` (see [`super::excluded`]).
    fn excluded_mask(&self, i: usize, excluded: &ExcludedFeatures) -> u16;
    /// Appends the hits of `sweep` against slot `i`, skipping features in `mask`.
    fn swept_hits(&self, i: usize, positions: &[Vec3], mask: u16, test: &SweepTest, out: &mut Vec<SweptHit>);
    /// Appends the hits of `test` against each of `slots` in order, with each slot's
    /// excluded mask: the same hits, bit for bit and in the same order, as
    /// [`Self::swept_hits`] on each slot. Implementations share the work of common edges
    /// through `scratch` (the default just loops).
    fn swept_hits_many(
        &self,
        slots: &[u32],
        positions: &[Vec3],
        excluded: &ExcludedFeatures,
        test: &SweepTest,
        scratch: &mut NarrowScratch,
        out: &mut Vec<SweptHit>,
    ) {
        scratch.begin(0, 0);
        for &s in slots {
            let i = s as usize;
            self.swept_hits(i, positions, self.excluded_mask(i, excluded), test, out);
        }
    }
}

const TRI_SHAPE: Shape<3, 3, 1> = Shape::new(TRI_EDGES, [[0, 1, 2]]);

#[inline]
fn corners<const N: usize>(nodes: [u32; N], positions: &[Vec3]) -> Option<[Vec3; N]> {
    let mut out = [Vec3::ZERO; N];
    for k in 0..N {
        out[k] = *positions.get(nodes[k] as usize)?;
    }
    Some(out)
}

/// Appends the crossing of each local edge `edges` of primitive `primitive` (corners `c`)
/// with the swept surface, skipping the edges in `mask` and those the prefilter rules out.
#[inline]
fn push_edge_crossings<const V: usize, const E: usize>(
    primitive: u32,
    c: &[Vec3; V],
    edges: &[[usize; 2]; E],
    mask: u16,
    test: &SweepTest,
    out: &mut Vec<SweptHit>,
) {
    let sides = c.map(|x| test.sides(x));
    for (k, e) in edges.iter().enumerate() {
        if mask & ExcludedFeatures::edge_bit(k) == 0
            && SweepTest::edge_may_cross(sides[e[0]], sides[e[1]])
            && let Some(crossing) = edge_vs_swept(c[e[0]], c[e[1]], &test.sweep)
        {
            out.push(SweptHit::Edge {
                primitive,
                local_edge: k as u8,
                crossing,
            });
        }
    }
}

/// Appends the pierce of local face `k` (corners `tri`) of primitive `primitive` by the
/// active edge at t, unless `mask` excludes it or the prefilter rules it out.
#[inline]
fn push_face_pierce(
    primitive: u32,
    k: usize,
    tri: [Vec3; 3],
    mask: u16,
    test: &SweepTest,
    out: &mut Vec<SweptHit>,
) {
    let sweep = &test.sweep;
    if mask & ExcludedFeatures::face_bit(k) == 0
        && face_may_pierce(sweep.a1, sweep.b1, tri)
        && let Some(pierce) = segment_vs_triangle(sweep.a1, sweep.b1, tri)
    {
        out.push(SweptHit::Face {
            primitive,
            local_face: k as u8,
            pierce,
        });
    }
}

impl Primitives for TriangleSet {
    fn slot_count(&self) -> usize {
        TriangleSet::slot_count(self)
    }
    fn is_alive(&self, i: usize) -> bool {
        TriangleSet::is_alive(self, i)
    }
    #[inline]
    fn bounds<B: BoundingVolume>(&self, i: usize, positions: &[Vec3]) -> B {
        corners(self.raw_nodes()[i], positions).map_or(B::empty(), |c| B::from_points(&c))
    }
    fn leaf_nodes(&self, i: usize) -> [u32; 4] {
        let [a, b, c] = self.raw_nodes()[i];
        [a, b, c, c]
    }
    fn excluded_mask(&self, i: usize, excluded: &ExcludedFeatures) -> u16 {
        excluded.mask(i as u32) | triangle_flag_mask(self.flags(i))
    }
    fn swept_hits(&self, i: usize, positions: &[Vec3], mask: u16, test: &SweepTest, out: &mut Vec<SweptHit>) {
        let Some(c) = corners(self.raw_nodes()[i], positions) else {
            return;
        };
        let primitive = i as u32;
        push_edge_crossings(primitive, &c, &TRI_EDGES, mask, test, out);
        push_face_pierce(primitive, 0, c, mask, test, out);
    }
    fn swept_hits_many(
        &self,
        slots: &[u32],
        positions: &[Vec3],
        excluded: &ExcludedFeatures,
        test: &SweepTest,
        scratch: &mut NarrowScratch,
        out: &mut Vec<SweptHit>,
    ) {
        scratch.begin(slots.len(), positions.len());
        let nodes = self.raw_nodes();
        for &s in slots {
            let i = s as usize;
            let prim = Candidate {
                slot: s,
                nodes: nodes[i],
                mask: self.excluded_mask(i, excluded),
            };
            primitive_hits(&TRI_SHAPE, prim, positions, test, scratch, out);
        }
    }
}

impl Primitives for TetSet {
    fn slot_count(&self) -> usize {
        TetSet::slot_count(self)
    }
    fn is_alive(&self, i: usize) -> bool {
        TetSet::is_alive(self, i)
    }
    #[inline]
    fn bounds<B: BoundingVolume>(&self, i: usize, positions: &[Vec3]) -> B {
        corners(self.raw_nodes()[i], positions).map_or(B::empty(), |c| B::from_points(&c))
    }
    fn leaf_nodes(&self, i: usize) -> [u32; 4] {
        self.raw_nodes()[i]
    }
    fn excluded_mask(&self, i: usize, excluded: &ExcludedFeatures) -> u16 {
        excluded.mask(i as u32)
    }
    fn swept_hits(&self, i: usize, positions: &[Vec3], mask: u16, test: &SweepTest, out: &mut Vec<SweptHit>) {
        let Some(c) = corners(self.raw_nodes()[i], positions) else {
            return;
        };
        let primitive = i as u32;
        push_edge_crossings(primitive, &c, &TET_EDGES, mask, test, out);
        for (k, f) in TET_FACES.iter().enumerate() {
            push_face_pierce(primitive, k, [c[f[0]], c[f[1]], c[f[2]]], mask, test, out);
        }
    }
    fn swept_hits_many(
        &self,
        slots: &[u32],
        positions: &[Vec3],
        excluded: &ExcludedFeatures,
        test: &SweepTest,
        scratch: &mut NarrowScratch,
        out: &mut Vec<SweptHit>,
    ) {
        scratch.begin(slots.len(), positions.len());
        let nodes = self.raw_nodes();
        let plain = excluded.is_empty();
        for &s in slots {
            let i = s as usize;
            let prim = Candidate {
                slot: s,
                nodes: nodes[i],
                mask: if plain { 0 } else { excluded.mask(s) },
            };
            tet_hits(prim, positions, test, scratch, out);
        }
    }
}
