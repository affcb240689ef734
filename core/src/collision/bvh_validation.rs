//! Executable invariants of a [`Bvh`] (see its `# Invariants`).

use glam::Vec3;

use super::bounds::BoundingVolume;
use super::bvh::{Bvh, LEAF, Leaf, Tree};
use super::primitives::Primitives;
use crate::ids::INVALID;

/// Why a [`Bvh`] is not well formed. `tree` is a subtree index, or `u32::MAX` for the top.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BvhError {
    /// A node was reached twice (a cycle or a shared child).
    #[error("node {node} of tree {tree} is reached twice")]
    NodeReachedTwice { tree: u32, node: u32 },
    /// A child's parent pointer does not name the node that holds it.
    #[error("node {node} of tree {tree} has parent {found}, expected {expected}")]
    ParentMismatch {
        tree: u32,
        node: u32,
        expected: u32,
        found: u32,
    },
    /// A child index is out of range.
    #[error("node {node} of tree {tree} has an out-of-range child {child}")]
    ChildOutOfRange { tree: u32, node: u32, child: u32 },
    /// A node's bounds do not contain a child's bounds.
    #[error("node {node} of tree {tree} does not bound its child {child}")]
    ChildNotBounded { tree: u32, node: u32, child: u32 },
    /// A leaf's bounds do not contain its primitive at the given positions.
    #[error("the leaf of primitive {slot} does not bound it")]
    PrimitiveNotBounded { slot: u32 },
    /// A live primitive has no leaf.
    #[error("live primitive {slot} has no leaf")]
    MissingLeaf { slot: u32 },
    /// A leaf holds a dead or out-of-range slot.
    #[error("a leaf holds primitive {slot}, which is not alive")]
    LeafOfDeadPrimitive { slot: u32 },
    /// `leaf_of` disagrees with the leaf that holds a slot.
    #[error("primitive {slot}: the leaf index disagrees with the tree")]
    LeafIndexMismatch { slot: u32 },
    /// A leaf's copy of its primitive's nodes is stale (the element was changed in place
    /// without [`Bvh::insert`]).
    #[error("the leaf of primitive {slot} holds stale node ids")]
    StaleLeafNodes { slot: u32 },
    /// A leaf holds no primitive, or its slots are not packed at the front.
    #[error("leaf node {node} of tree {tree} is empty or not packed")]
    EmptyLeaf { tree: u32, node: u32 },
    /// Live node count disagrees with the reachable nodes (a leaked node).
    #[error("tree {tree} has {live} live nodes but {reached} reachable")]
    LeakedNodes { tree: u32, live: usize, reached: usize },
}

const TOP: u32 = u32::MAX;

/// Tolerance of the containment checks, relative to the magnitude of the bounds.
fn tolerance<B: BoundingVolume>(b: &B) -> f32 {
    let a = b.to_aabb();
    1e-5 * (a.min.abs().max(a.max.abs()).max_element() + 1.0)
}

impl<B: BoundingVolume> Tree<B> {
    /// Checks structure and bounds; calls `leaf(node, payload)` for every leaf.
    fn check(
        &self,
        tree: u32,
        mut leaf: impl FnMut(u32, u32) -> Result<(), BvhError>,
    ) -> Result<(), BvhError> {
        let mut seen = vec![false; self.children.len()];
        let mut reached = 0;
        if self.root != INVALID {
            self.check_root(tree)?;
            let mut stack = vec![self.root];
            while let Some(n) = stack.pop() {
                if std::mem::replace(&mut seen[n as usize], true) {
                    return Err(BvhError::NodeReachedTwice { tree, node: n });
                }
                reached += 1;
                let [l, r] = self.children[n as usize];
                if l & LEAF != 0 && l != INVALID {
                    leaf(n, l & !LEAF)?;
                    continue;
                }
                for c in [l, r] {
                    self.check_child(tree, n, c)?;
                    stack.push(c);
                }
            }
        }
        if reached != self.node_count() {
            return Err(BvhError::LeakedNodes {
                tree,
                live: self.node_count(),
                reached,
            });
        }
        Ok(())
    }

    /// Checks that the root (not `INVALID`) is in range and has no parent.
    fn check_root(&self, tree: u32) -> Result<(), BvhError> {
        if self.root as usize >= self.children.len() {
            return Err(BvhError::ChildOutOfRange {
                tree,
                node: INVALID,
                child: self.root,
            });
        }
        if self.parents[self.root as usize] != INVALID {
            let found = self.parents[self.root as usize];
            return Err(BvhError::ParentMismatch {
                tree,
                node: self.root,
                expected: INVALID,
                found,
            });
        }
        Ok(())
    }

    /// Checks child `c` of inner node `n`: in range, its parent `n`, bounded by `n`.
    fn check_child(&self, tree: u32, n: u32, c: u32) -> Result<(), BvhError> {
        if c as usize >= self.children.len() {
            return Err(BvhError::ChildOutOfRange {
                tree,
                node: n,
                child: c,
            });
        }
        let found = self.parents[c as usize];
        if found != n {
            return Err(BvhError::ParentMismatch {
                tree,
                node: c,
                expected: n,
                found,
            });
        }
        let (nb, cb) = (&self.bounds[n as usize], &self.bounds[c as usize]);
        if !nb.contains(cb, tolerance(nb)) {
            return Err(BvhError::ChildNotBounded {
                tree,
                node: n,
                child: c,
            });
        }
        Ok(())
    }
}

/// What the leaf checks of [`Bvh::check_well_formed`] read, and the slots they found held.
struct LeafCheck<'a, P> {
    positions: &'a [Vec3],
    prims: &'a P,
    /// Per slot: whether a leaf checked so far holds it.
    held: Vec<bool>,
}

impl<P: Primitives> LeafCheck<'_, P> {
    /// Checks slot `j` of `leaf`, at `at` (`[subtree, node]`, bounds `lb`) against the
    /// primitives and `leaf_of`, and marks it held.
    fn check_slot<B: BoundingVolume>(
        &mut self,
        leaf_of: &[[u32; 2]],
        at: [u32; 2],
        leaf: &Leaf,
        j: usize,
        lb: &B,
    ) -> Result<(), BvhError> {
        let slot = leaf.slots[j];
        let i = slot as usize;
        if !self.prims.is_alive(i) || i >= self.held.len() {
            return Err(BvhError::LeafOfDeadPrimitive { slot });
        }
        if self.held[i] || leaf_of.get(i) != Some(&at) {
            return Err(BvhError::LeafIndexMismatch { slot });
        }
        self.held[i] = true;
        let copy = leaf.nodes[j];
        if copy[0] != INVALID && copy != self.prims.leaf_nodes(i) {
            return Err(BvhError::StaleLeafNodes { slot });
        }
        let pb: B = self.prims.bounds(i, self.positions);
        if !lb.contains(&pb, tolerance(lb)) {
            return Err(BvhError::PrimitiveNotBounded { slot });
        }
        Ok(())
    }
}

impl<B: BoundingVolume> Bvh<B> {
    /// Checks every invariant against the primitives at `positions`: parents bound
    /// children, leaves bound their primitives, and the leaf set equals the live slots.
    pub fn check_well_formed<P: Primitives>(&self, positions: &[Vec3], prims: &P) -> Result<(), BvhError> {
        let mut lc = LeafCheck {
            positions,
            prims,
            held: vec![false; self.leaf_of.len().max(prims.slot_count())],
        };
        for (s, t) in self.subtrees.iter().enumerate() {
            t.check(s as u32, |node, id| {
                self.check_subtree_leaf(s as u32, node, id, &mut lc)
            })?;
        }
        self.top.check(TOP, |node, s| self.check_top_leaf(node, s))?;
        self.check_held(prims, &lc.held)
    }

    /// Checks leaf `node` (record `id`) of subtree `s`: a record in range, packed and not
    /// empty, each slot as [`LeafCheck::check_slot`] checks it.
    fn check_subtree_leaf<P: Primitives>(
        &self,
        s: u32,
        node: u32,
        id: u32,
        lc: &mut LeafCheck<'_, P>,
    ) -> Result<(), BvhError> {
        let t = &self.subtrees[s as usize];
        let Some(leaf) = t.leaves.get(id as usize) else {
            return Err(BvhError::ChildOutOfRange {
                tree: s,
                node,
                child: id,
            });
        };
        if leaf.len() == 0 {
            return Err(BvhError::EmptyLeaf { tree: s, node });
        }
        if leaf.slots[leaf.len()..].iter().any(|&x| x != INVALID) {
            return Err(BvhError::EmptyLeaf { tree: s, node });
        }
        let lb = &t.bounds[node as usize];
        for j in 0..leaf.len() {
            lc.check_slot(&self.leaf_of, [s, node], leaf, j, lb)?;
        }
        Ok(())
    }

    /// Checks top leaf `node` holding subtree `s`: in range, `top_leaf` naming it, and its
    /// bounds containing the subtree's root bounds.
    fn check_top_leaf(&self, node: u32, s: u32) -> Result<(), BvhError> {
        let Some(t) = self.subtrees.get(s as usize) else {
            return Err(BvhError::ChildOutOfRange {
                tree: TOP,
                node,
                child: s,
            });
        };
        if self.top_leaf.get(s as usize) != Some(&node) {
            return Err(BvhError::ParentMismatch {
                tree: TOP,
                node,
                expected: node,
                found: INVALID,
            });
        }
        let lb = &self.top.bounds[node as usize];
        if t.root != INVALID && !lb.contains(&t.bounds[t.root as usize], tolerance(lb)) {
            return Err(BvhError::ChildNotBounded {
                tree: TOP,
                node,
                child: s,
            });
        }
        Ok(())
    }

    /// Checks that every live slot of `prims` and every slot `leaf_of` places is `held`.
    fn check_held<P: Primitives>(&self, prims: &P, held: &[bool]) -> Result<(), BvhError> {
        for i in 0..prims.slot_count() {
            if prims.is_alive(i) && !held[i] {
                return Err(BvhError::MissingLeaf { slot: i as u32 });
            }
        }
        for (i, l) in self.leaf_of.iter().enumerate() {
            if l[0] != INVALID && !held[i] {
                return Err(BvhError::LeafIndexMismatch { slot: i as u32 });
            }
        }
        Ok(())
    }

    /// Panics with the [`BvhError`] if [`Self::check_well_formed`] fails.
    pub fn assert_well_formed<P: Primitives>(&self, positions: &[Vec3], prims: &P) {
        if let Err(e) = self.check_well_formed(positions, prims) {
            panic!("BVH not well formed: {e}");
        }
    }
}
