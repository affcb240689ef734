//! Refitting a [`Bvh`] to moved nodes (parallel, bottom-up) and the deferred update that
//! ends a cut (tighten the touched paths, rebuild when the SAH cost degraded).

use glam::Vec3;
use rayon::prelude::*;

use super::bounds::BoundingVolume;
use super::bvh::{Bvh, Tree};
use super::bvh::{LEAF, LEAF_SIZE, Leaf};
use super::primitives::{Primitives, bounds_of_nodes};
use crate::ids::INVALID;

/// What [`Bvh::finish_update`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhUpdate {
    /// Whether the hierarchy was rebuilt from scratch.
    pub rebuilt: bool,
    /// SAH cost against the cost after the last build, measured before any rebuild
    /// (`None` when the quality was not measured this time).
    pub quality_ratio: Option<f64>,
}

/// The bounds of a leaf's primitives at `positions`, taking the copy of the nodes of slots
/// inserted since the last refit.
#[inline]
fn leaf_bounds<B: BoundingVolume, P: Primitives>(leaf: &mut Leaf, positions: &[Vec3], prims: &P) -> B {
    let mut b = B::empty();
    for j in 0..LEAF_SIZE {
        let slot = leaf.slots[j];
        if slot == INVALID {
            break;
        }
        if leaf.nodes[j][0] == INVALID {
            if slot as usize >= prims.slot_count() {
                continue;
            }
            leaf.nodes[j] = prims.leaf_nodes(slot as usize);
        }
        b = b.merge(&bounds_of_nodes(leaf.nodes[j], positions));
    }
    b
}

impl<B: BoundingVolume> Tree<B> {
    /// Recomputes every bound bottom-up: leaves from the primitives, nodes from children.
    fn refit_subtree<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) {
        self.ensure_order();
        let Tree {
            bounds,
            children,
            leaves,
            post_order,
            dirty,
            ..
        } = self;
        for &n in post_order.iter() {
            let n = n as usize;
            let [l, r] = children[n];
            bounds[n] = if l & LEAF != 0 {
                leaf_bounds(&mut leaves[(l & !LEAF) as usize], positions, prims)
            } else {
                bounds[l as usize].merge(&bounds[r as usize])
            };
        }
        dirty.clear();
    }

    /// Recomputes the bounds of the ancestors of every dirty node.
    fn tighten_dirty(&mut self) {
        let dirty = std::mem::take(&mut self.dirty);
        for &d in &dirty {
            let mut n = d;
            while n != INVALID && (n as usize) < self.children.len() {
                if !self.is_leaf(n) {
                    let [l, r] = self.children[n as usize];
                    if l == INVALID || r == INVALID {
                        break; // freed since it was marked
                    }
                    self.bounds[n as usize] = self.bounds[l as usize].merge(&self.bounds[r as usize]);
                }
                n = self.parents[n as usize];
            }
        }
        self.dirty = dirty;
        self.dirty.clear();
    }
}

impl<B: BoundingVolume> Bvh<B> {
    /// Refits every bound to `positions` (the primitives' nodes moved, the topology did
    /// not): subtrees in parallel on `pool`, or on the calling thread when `pool` is `None`;
    /// the bits are the same either way.
    pub fn refit<P: Primitives>(&mut self, positions: &[Vec3], prims: &P, pool: Option<&rayon::ThreadPool>) {
        match pool {
            Some(pool) if self.subtrees.len() > 1 => pool.install(|| {
                self.subtrees
                    .par_iter_mut()
                    .for_each(|t| t.refit_subtree(positions, prims));
            }),
            _ => self
                .subtrees
                .iter_mut()
                .for_each(|t| t.refit_subtree(positions, prims)),
        }
        self.refit_top();
    }

    /// Recomputes the top tree's bounds from the subtrees' roots.
    pub(crate) fn refit_top(&mut self) {
        let Self { top, subtrees, .. } = self;
        top.ensure_order();
        for &n in top.post_order.iter() {
            let [l, r] = top.children[n as usize];
            top.bounds[n as usize] = if l & super::bvh::LEAF != 0 {
                let t = &subtrees[(l & !super::bvh::LEAF) as usize];
                if t.root == INVALID {
                    B::empty()
                } else {
                    t.bounds[t.root as usize]
                }
            } else {
                top.bounds[l as usize].merge(&top.bounds[r as usize])
            };
        }
        top.dirty.clear();
    }

    /// Ends a batch of [`Self::remove`] / [`Self::insert`] calls (the end of a cut): tightens
    /// the bounds along the touched paths, and, when enough mutations accumulated since the
    /// last check (`max(32, leaves / 64)`), measures the SAH cost and rebuilds if it exceeds
    /// `rebuild_ratio` × the cost after the last build.
    pub fn finish_update<P: Primitives>(&mut self, positions: &[Vec3], prims: &P) -> BvhUpdate {
        for t in &mut self.subtrees {
            t.tighten_dirty();
        }
        self.refit_top();
        let interval = (self.leaf_count() / 64).max(32);
        if self.mutations < interval {
            return BvhUpdate {
                rebuilt: false,
                quality_ratio: None,
            };
        }
        let ratio = self.quality_ratio();
        let rebuilt = ratio > self.params.rebuild_ratio as f64 || !ratio.is_finite();
        if rebuilt {
            self.rebuild(positions, prims);
        } else {
            // Measure again only after another interval of mutations.
            self.mutations = 0;
        }
        BvhUpdate {
            rebuilt,
            quality_ratio: Some(ratio),
        }
    }
}
