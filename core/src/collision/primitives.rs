//! The element sets a BVH can be built over (triangles, tetrahedra) and their exact tests
//! against a swept active edge.

use glam::Vec3;

use super::bounds::BoundingVolume;
use super::excluded::{ExcludedFeatures, triangle_flag_mask};
use super::narrow::{SweptEdge, edge_vs_swept, segment_vs_triangle};
use super::query::SweptHit;
use crate::mesh::geometry::{TET_EDGES, TET_FACES, TRI_EDGES};
use crate::mesh::{TetSet, TriangleSet};

/// An element set whose live slots are BVH primitives.
pub trait Primitives: Sync {
    /// Number of slots, alive or dead.
    fn slot_count(&self) -> usize;
    /// Whether slot `i` is a live primitive.
    fn is_alive(&self, i: usize) -> bool;
    /// Bounds of slot `i` (empty if a node index is out of range of `positions`).
    fn bounds<B: BoundingVolume>(&self, i: usize, positions: &[Vec3]) -> B;
    /// Excluded-feature mask of slot `i` (see [`super::excluded`]).
    fn excluded_mask(&self, i: usize, excluded: &ExcludedFeatures) -> u16;
    /// Appends the hits of `sweep` against slot `i`, skipping features in `mask`.
    fn swept_hits(&self, i: usize, positions: &[Vec3], mask: u16, sweep: &SweptEdge, out: &mut Vec<SweptHit>);
}

#[inline]
fn corners<const N: usize>(nodes: [u32; N], positions: &[Vec3]) -> Option<[Vec3; N]> {
    let mut out = [Vec3::ZERO; N];
    for k in 0..N {
        out[k] = *positions.get(nodes[k] as usize)?;
    }
    Some(out)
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
    fn excluded_mask(&self, i: usize, excluded: &ExcludedFeatures) -> u16 {
        excluded.mask(i as u32) | triangle_flag_mask(self.flags(i))
    }
    fn swept_hits(
        &self,
        i: usize,
        positions: &[Vec3],
        mask: u16,
        sweep: &SweptEdge,
        out: &mut Vec<SweptHit>,
    ) {
        let Some(c) = corners(self.raw_nodes()[i], positions) else {
            return;
        };
        let primitive = i as u32;
        for (k, e) in TRI_EDGES.iter().enumerate() {
            if mask & ExcludedFeatures::edge_bit(k) == 0
                && let Some(crossing) = edge_vs_swept(c[e[0]], c[e[1]], sweep)
            {
                out.push(SweptHit::Edge {
                    primitive,
                    local_edge: k as u8,
                    crossing,
                });
            }
        }
        if mask & ExcludedFeatures::face_bit(0) == 0
            && let Some(pierce) = segment_vs_triangle(sweep.a1, sweep.b1, c)
        {
            out.push(SweptHit::Face {
                primitive,
                local_face: 0,
                pierce,
            });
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
    fn excluded_mask(&self, i: usize, excluded: &ExcludedFeatures) -> u16 {
        excluded.mask(i as u32)
    }
    fn swept_hits(
        &self,
        i: usize,
        positions: &[Vec3],
        mask: u16,
        sweep: &SweptEdge,
        out: &mut Vec<SweptHit>,
    ) {
        let Some(c) = corners(self.raw_nodes()[i], positions) else {
            return;
        };
        let primitive = i as u32;
        for (k, e) in TET_EDGES.iter().enumerate() {
            if mask & ExcludedFeatures::edge_bit(k) == 0
                && let Some(crossing) = edge_vs_swept(c[e[0]], c[e[1]], sweep)
            {
                out.push(SweptHit::Edge {
                    primitive,
                    local_edge: k as u8,
                    crossing,
                });
            }
        }
        for (k, f) in TET_FACES.iter().enumerate() {
            if mask & ExcludedFeatures::face_bit(k) == 0
                && let Some(pierce) = segment_vs_triangle(sweep.a1, sweep.b1, [c[f[0]], c[f[1]], c[f[2]]])
            {
                out.push(SweptHit::Face {
                    primitive,
                    local_face: k as u8,
                    pierce,
                });
            }
        }
    }
}
