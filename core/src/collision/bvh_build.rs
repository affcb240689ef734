//! Building a [`Bvh`]: top-down binned SAH (16 bins on the longest centroid axis), up to
//! [`LEAF_SIZE`] primitives per leaf, subtrees built in parallel.

use glam::Vec3;
use rayon::prelude::*;

use super::bounds::{Aabb, BoundingVolume};
use super::bvh::{Bvh, BvhParameters, LEAF, LEAF_SIZE, Leaf, Tree};
use super::primitives::Primitives;
use crate::ids::INVALID;
use crate::mesh::{TetSet, TriangleSet};

const BINS: usize = 16;
/// Beyond this depth splits fall back to the median, which bounds the depth.
const MAX_SAH_DEPTH: usize = 40;

/// A primitive as the builder sees it: its box, centroid and slot.
#[derive(Clone, Copy, Debug)]
struct PrimRef {
    aabb: Aabb,
    centroid: Vec3,
    slot: u32,
}

impl<B: BoundingVolume> Bvh<B> {
    /// Builds over the live triangles of `tris` with default parameters.
    pub fn build_triangles(positions: &[Vec3], tris: &TriangleSet) -> Self {
        Self::build(positions, tris, BvhParameters::default())
    }

    /// Builds over the live tetrahedra of `tets` with default parameters.
    pub fn build_tets(positions: &[Vec3], tets: &TetSet) -> Self {
        Self::build(positions, tets, BvhParameters::default())
    }

    /// Builds over the live slots of `prims` (on the current rayon pool).
    pub fn build<P: Primitives>(positions: &[Vec3], prims: &P, params: BvhParameters) -> Self {
        let mut refs = prim_refs(positions, prims);
        let mut top = Tree::empty();
        let mut sizes = Vec::new();
        if !refs.is_empty() {
            top.root = split_top(
                &mut top,
                &mut refs,
                INVALID,
                params.subtree_size.max(1),
                &mut sizes,
                0,
            );
        }
        let subtrees: Vec<Tree<B>> = split_ranges(&mut refs, &sizes)
            .into_par_iter()
            .map(|c| build_subtree(c, prims, positions))
            .collect();
        let mut bvh = Self {
            top,
            subtrees,
            leaf_of: vec![[INVALID; 2]; prims.slot_count()],
            top_leaf: Vec::new(),
            insert_hint: [INVALID; 2],
            built_cost: 0.0,
            mutations: 0,
            params,
            refit_leaves: Default::default(),
        };
        bvh.index_leaves();
        bvh.refit_top();
        bvh.built_cost = bvh.sah_cost();
        bvh
    }

    /// Rebuilds from scratch over the live slots of `prims`, keeping the parameters.
    pub fn rebuild<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) {
        *self = Self::build(positions, prims, self.params);
    }

    /// Fills `leaf_of` from the subtrees' leaves.
    fn index_leaves(&mut self) {
        self.top_leaf = vec![INVALID; self.subtrees.len()];
        for (n, c) in self.top.children.iter().enumerate() {
            if c[0] != INVALID && c[0] & LEAF != 0 {
                self.top_leaf[(c[0] & !LEAF) as usize] = n as u32;
            }
        }
        for (s, tree) in self.subtrees.iter().enumerate() {
            for (n, c) in tree.children.iter().enumerate() {
                if c[0] != INVALID && c[0] & LEAF != 0 {
                    for &slot in tree.leaves[(c[0] & !LEAF) as usize].held() {
                        self.leaf_of[slot as usize] = [s as u32, n as u32];
                    }
                }
            }
        }
    }
}

/// The builder's view of every live slot of `prims` at `positions`, in slot order.
fn prim_refs<P: Primitives>(positions: &[Vec3], prims: &P) -> Vec<PrimRef> {
    (0..prims.slot_count())
        .into_par_iter()
        .filter(|&i| prims.is_alive(i))
        .map(|i| {
            let aabb: Aabb = prims.bounds(i, positions);
            let centroid = if aabb.is_empty() {
                Vec3::ZERO
            } else {
                aabb.center()
            };
            PrimRef {
                aabb,
                centroid,
                slot: i as u32,
            }
        })
        .collect()
}

/// Hands each subtree its own contiguous range of `refs`, of the lengths `sizes`.
fn split_ranges<'a>(refs: &'a mut [PrimRef], sizes: &[usize]) -> Vec<&'a mut [PrimRef]> {
    let mut chunks = Vec::with_capacity(sizes.len());
    let mut rest: &mut [PrimRef] = refs;
    for &n in sizes {
        let (head, tail) = rest.split_at_mut(n);
        chunks.push(head);
        rest = tail;
    }
    chunks
}

/// Splits `refs` into subtree-sized ranges, building the top tree; returns its node.
fn split_top<B: BoundingVolume>(
    top: &mut Tree<B>,
    refs: &mut [PrimRef],
    parent: u32,
    subtree_size: usize,
    sizes: &mut Vec<usize>,
    depth: usize,
) -> u32 {
    if refs.len() <= subtree_size {
        let node = top.alloc(B::empty(), [LEAF | sizes.len() as u32, INVALID], parent);
        sizes.push(refs.len());
        return node;
    }
    let node = top.alloc(B::empty(), [INVALID; 2], parent);
    let mid = split(refs, depth);
    let (l, r) = refs.split_at_mut(mid);
    let left = split_top(top, l, node, subtree_size, sizes, depth + 1);
    let right = split_top(top, r, node, subtree_size, sizes, depth + 1);
    top.children[node as usize] = [left, right];
    node
}

/// Builds one subtree over `refs` with its bounds.
fn build_subtree<B: BoundingVolume, P: Primitives>(
    refs: &mut [PrimRef],
    prims: &P,
    positions: &[Vec3],
) -> Tree<B> {
    let mut tree = Tree::empty();
    let n = 2 * refs.len().div_ceil(LEAF_SIZE) + 1;
    tree.bounds.reserve(n);
    tree.children.reserve(n);
    tree.parents.reserve(n);
    tree.leaves.reserve(n / 2 + 1);
    if !refs.is_empty() {
        tree.root = build_node(&mut tree, refs, prims, positions, 0);
    }
    tree.order_stale = true;
    tree.ensure_order();
    tree
}

/// Builds the subtree over `refs`, children allocated before their parent (post-order),
/// so a fresh subtree's refit walks its columns front to back.
fn build_node<B: BoundingVolume, P: Primitives>(
    tree: &mut Tree<B>,
    refs: &mut [PrimRef],
    prims: &P,
    positions: &[Vec3],
    depth: usize,
) -> u32 {
    if refs.len() <= LEAF_SIZE {
        let mut leaf = Leaf::EMPTY;
        let mut bounds = B::empty();
        for (j, r) in refs.iter().enumerate() {
            let slot = r.slot as usize;
            leaf.slots[j] = r.slot;
            leaf.nodes[j] = prims.leaf_nodes(slot);
            bounds = bounds.merge(&prims.bounds(slot, positions));
        }
        return tree.alloc_leaf(bounds, leaf, INVALID);
    }
    let mid = split(refs, depth);
    let (l, r) = refs.split_at_mut(mid);
    let left = build_node(tree, l, prims, positions, depth + 1);
    let right = build_node(tree, r, prims, positions, depth + 1);
    let bounds = tree.bounds[left as usize].merge(&tree.bounds[right as usize]);
    let node = tree.alloc(bounds, [left, right], INVALID);
    tree.parents[left as usize] = node;
    tree.parents[right as usize] = node;
    node
}

/// Partitions `refs` (at least 2) by the best binned SAH plane; returns the split index,
/// strictly inside `1..len`.
fn split(refs: &mut [PrimRef], depth: usize) -> usize {
    let n = refs.len();
    let (cb, axis) = centroid_bounds(refs);
    let ext = cb.max - cb.min;
    let (lo, width) = (cb.min[axis], ext[axis]);
    if width <= 0.0 || !width.is_finite() || depth > MAX_SAH_DEPTH || n <= 2 {
        return median_split(refs, axis);
    }
    let bins = Binning {
        axis,
        lo,
        scale: BINS as f32 / width,
    };
    let (counts, boxes) = bins.fill(refs);
    let Some(best) = best_plane(&counts, &boxes, n) else {
        return median_split(refs, axis);
    };
    // In-place partition: bins 0..=best to the left.
    let mut mid = 0;
    for i in 0..n {
        if bins.bin_of(refs[i].centroid) <= best {
            refs.swap(i, mid);
            mid += 1;
        }
    }
    if mid == 0 || mid == n {
        median_split(refs, axis)
    } else {
        mid
    }
}

/// The bounds of the centroids of `refs` and their longest axis (x before y before z).
fn centroid_bounds(refs: &[PrimRef]) -> (Aabb, usize) {
    let mut cb = Aabb::empty();
    for r in refs.iter() {
        cb.grow(r.centroid);
    }
    let ext = cb.max - cb.min;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    (cb, axis)
}

/// The [`BINS`] bins along `axis`, from `lo`, `scale` bins a unit.
struct Binning {
    axis: usize,
    lo: f32,
    scale: f32,
}

impl Binning {
    /// The bin of centroid `c`.
    #[inline]
    fn bin_of(&self, c: Vec3) -> usize {
        (((c[self.axis] - self.lo) * self.scale) as usize).min(BINS - 1)
    }

    /// Per bin: the number of `refs` whose centroid falls in it, and the merge of their boxes.
    fn fill(&self, refs: &[PrimRef]) -> ([usize; BINS], [Aabb; BINS]) {
        let mut counts = [0usize; BINS];
        let mut boxes = [Aabb::empty(); BINS];
        for r in refs.iter() {
            let b = self.bin_of(r.centroid);
            counts[b] += 1;
            boxes[b] = boxes[b].merge(&r.aabb);
        }
        (counts, boxes)
    }
}

/// The last bin left of the cheapest SAH plane over `n` primitives binned as `counts` /
/// `boxes` (the first of equal costs), or `None` when no plane has primitives on both
/// sides.
fn best_plane(counts: &[usize; BINS], boxes: &[Aabb; BINS], n: usize) -> Option<usize> {
    // Right-to-left sweep of areas, then the left-to-right sweep picks the best plane.
    let mut right_area = [0.0f32; BINS];
    let mut acc = Aabb::empty();
    for b in (1..BINS).rev() {
        acc = acc.merge(&boxes[b]);
        right_area[b] = acc.surface_area();
    }
    let (mut best, mut best_cost) = (None, f32::INFINITY);
    let (mut left, mut left_n) = (Aabb::empty(), 0usize);
    for b in 0..BINS - 1 {
        left = left.merge(&boxes[b]);
        left_n += counts[b];
        let right_n = n - left_n;
        if left_n == 0 || right_n == 0 {
            continue;
        }
        let cost = left.surface_area() * left_n as f32 + right_area[b + 1] * right_n as f32;
        if cost < best_cost {
            best_cost = cost;
            best = Some(b);
        }
    }
    best
}

/// Partitions `refs` at its median centroid along `axis`; returns the split index.
fn median_split(refs: &mut [PrimRef], axis: usize) -> usize {
    let mid = refs.len() / 2;
    refs.select_nth_unstable_by(mid, |a, b| a.centroid[axis].total_cmp(&b.centroid[axis]));
    mid
}
