//! The bounding volume hierarchy: a forest of binary subtrees under a small top tree.
//!
//! Each leaf holds up to [`LEAF_SIZE`] primitives (element slots), so a tree over `n`
//! primitives has `n / 2` to `2n / 3` nodes (leaves hold three on average after a build)
//! instead of `2n`. The hierarchy is split into a top tree
//! whose leaves are subtrees, each with its own node columns, so that the parallel refit
//! hands whole subtrees to threads without sharing a column, and a local
//! insertion stays inside the subtree of the removed leaf.
//!
//! Aspects live in their own files: build (`bvh_build.rs`, binned SAH), refit and the
//! deferred update (`bvh_refit.rs`), insertion (`bvh_insert.rs`), removal
//! (`bvh_remove.rs`), validation (`bvh_validation.rs`), traversal (`query.rs`).
//!
//! # Invariants
//! - Every live primitive slot is held by exactly one leaf, found through `leaf_of`; dead
//!   slots have none (`[INVALID, INVALID]`). A leaf holds 1 to [`LEAF_SIZE`] slots, packed
//!   at the front of its record.
//! - Each node's bounds contain its children's bounds; a leaf's bounds contain its
//!   primitive (after [`Bvh::refit`] or [`Bvh::finish_update`] for the current positions).
//! - A top leaf's bounds contain its subtree's root bounds.
//! - A leaf keeps a copy of its primitive's node ids (so a refit walks the subtree's columns
//!   without gathering from the element set); an element changed in place
//!   (`ElementSet::replace`) must be given to [`Bvh::insert`] again, or
//!   `check_well_formed` reports [`super::BvhError::StaleLeafNodes`].

use super::bounds::{Aabb, BoundingVolume};
use crate::ids::INVALID;

/// Flag of a leaf entry in `children[node][0]`; the low bits hold the payload (leaf record
/// in a subtree, subtree index in the top tree).
pub(crate) const LEAF: u32 = 1 << 31;

/// Most primitives one leaf holds.
pub const LEAF_SIZE: usize = 4;

/// The primitives of one subtree leaf: slots packed at the front (`INVALID` after), and a
/// copy of each one's nodes (padded to 4), read by refits; `[INVALID; 4]` for a slot not
/// yet refitted since its insertion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Leaf {
    pub slots: [u32; LEAF_SIZE],
    pub nodes: [[u32; 4]; LEAF_SIZE],
}

impl Leaf {
    pub const EMPTY: Self = Self {
        slots: [INVALID; LEAF_SIZE],
        nodes: [[INVALID; 4]; LEAF_SIZE],
    };
    /// Number of slots held.
    #[inline]
    pub fn len(&self) -> usize {
        self.slots.iter().take_while(|&&s| s != INVALID).count()
    }
    /// The slots held.
    #[inline]
    pub fn held(&self) -> &[u32] {
        &self.slots[..self.len()]
    }
}

/// Parameters of a [`Bvh`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhParameters {
    /// Rebuild when the SAH cost exceeds this multiple of the cost after the last build
    /// (default 1.5).
    pub rebuild_ratio: f32,
    /// Primitives per subtree aimed at by the build (default 4096); smaller meshes get one.
    pub subtree_size: usize,
}

impl Default for BvhParameters {
    fn default() -> Self {
        Self {
            rebuild_ratio: 1.5,
            subtree_size: 4096,
        }
    }
}

/// One binary tree: node columns indexed by node id.
#[derive(Clone, Debug, Default)]
pub(crate) struct Tree<B> {
    pub bounds: Vec<B>,
    /// `[left, right]`, or `[LEAF | payload, INVALID]` for a leaf.
    pub children: Vec<[u32; 2]>,
    /// `INVALID` for the root and for free nodes.
    pub parents: Vec<u32>,
    /// Leaf records, indexed by a subtree leaf's payload (unused by the top tree).
    pub leaves: Vec<Leaf>,
    /// Free leaf records.
    pub free_leaves: Vec<u32>,
    /// Free node ids, reused by insertions.
    pub free: Vec<u32>,
    /// `INVALID` when the tree is empty.
    pub root: u32,
    /// Nodes in post-order (children before parents); rebuilt when `order_stale`.
    pub post_order: Vec<u32>,
    pub order_stale: bool,
    /// Nodes whose ancestors' bounds must be tightened by `finish_update`.
    pub dirty: Vec<u32>,
    /// The flat refit sweep, rebuilt after any change of structure or leaf contents.
    pub plan: RefitPlan,
}

/// A subtree's refit as two flat sweeps: every leaf's bound from a list of mesh nodes
/// (each node of the leaf once, for bounds that are the bound of their points' union),
/// then the inner nodes in post-order (children before parents), with no branch on a
/// node's kind. A cache of the tree's structure: it takes no part in equality.
///
/// Insertions and removals patch the plan instead of invalidating it: an entry of a freed
/// node is disabled (its node set to `INVALID`), and the nodes whose bounds the sweeps may
/// now get wrong are listed in `touched` (a leaf whose contents changed, the lowest node
/// whose children changed). A refit runs the sweeps, then recomputes each touched leaf
/// from its record and every touched node's path to the root, which gives the bits of a
/// fresh plan (see `Tree::refit_subtree`). The plan is rebuilt once the subtree has been
/// left alone for [`QUIET_REFITS`] refits, or when the patches grow past a share of it.
#[derive(Clone, Debug, Default)]
pub(crate) struct RefitPlan {
    /// Whether the plan was built for the tree (cleared only when a slot it met was not
    /// in the element set yet; insertions and removals patch it).
    pub valid: bool,
    /// Some entry was disabled or some node touched since the plan was built.
    pub patched: bool,
    /// Refits since the last insertion or removal while patched.
    pub quiet: u32,
    /// Nodes to recompute after the sweeps (see the type's description); may repeat.
    pub touched: Vec<u32>,
    /// Per tree node: its entry, `LEAF | k` for `leaf_node[k]`, `i` for `inner[i]`, or
    /// `INVALID` (nodes allocated since the plan was built).
    pub entry_of: Vec<u32>,
    /// Scratch points of a touched leaf.
    pub points_scratch: Vec<u32>,
    /// Length of the positions the plan was built for (out-of-range nodes are left out).
    pub positions_len: usize,
    /// Some primitive was left out for a node out of range: more positions may bring it
    /// in, so a longer positions array needs a new plan (a shorter one always does).
    pub left_out: bool,
    /// Tree node of each leaf.
    pub leaf_node: Vec<u32>,
    /// Where each leaf's points start in `points` (one more entry than leaves).
    pub point_start: Vec<u32>,
    /// Mesh nodes of the leaves (see [`BoundingVolume::from_leaf_points`]).
    pub points: Vec<u32>,
    /// The largest entry of `points` plus 2 (0 when there is none): positions at least this
    /// long have a position after every point, so the leaf sweep may read each with one
    /// unchecked wide load ([`BoundingVolume::from_leaf_points_before_last`]). Set only
    /// where `points` is filled.
    pub wide_len: usize,
    /// Inner nodes in post-order: `[node, left, right]`.
    pub inner: Vec<[u32; 3]>,
    /// One more than the largest node of `inner` and `leaf_node` (0 when none): a column
    /// at least this long holds every node the sweeps read and write, so they may store
    /// and merge without bounds checks ([`BoundingVolume::merge_children_unchecked`]). Set
    /// only where the entries are filled; disabling an entry only lowers what it needs.
    pub node_len: usize,
    /// `[mesh node, leaf index]` for every point of every leaf, sorted (built on demand by
    /// [`Bvh::refit_nodes`]; `by_node_valid` is cleared whenever the plan is rebuilt).
    pub by_node: Vec<[u32; 2]>,
    pub by_node_valid: bool,
}

/// Refits a patched plan waits without insertions or removals before it is rebuilt.
pub(crate) const QUIET_REFITS: u32 = 8;

impl RefitPlan {
    /// `node`'s bounds (a leaf's from its record, an inner node's from its children) and
    /// its ancestors' must be recomputed after the sweeps.
    #[inline]
    pub fn touch(&mut self, node: u32) {
        if self.valid {
            self.touched.push(node);
            self.patched = true;
            self.quiet = 0;
        }
    }

    /// Disables `node`'s entry (it is being freed).
    #[inline]
    fn forget(&mut self, node: u32) {
        let Some(e) = self.entry_of.get_mut(node as usize) else {
            return;
        };
        let e = std::mem::replace(e, INVALID);
        if e == INVALID {
            return;
        }
        if e & LEAF != 0 {
            self.leaf_node[(e & !LEAF) as usize] = INVALID;
        } else {
            self.inner[e as usize][0] = INVALID;
        }
        self.patched = true;
        self.quiet = 0;
    }
}

impl PartialEq for RefitPlan {
    /// A cache: two trees with the same nodes are equal whatever their plans.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl<B: PartialEq> PartialEq for Tree<B> {
    /// The nodes and their records; the post-order and the refit plan are caches of them
    /// (a patched plan keeps an old post-order until it is rebuilt).
    fn eq(&self, o: &Self) -> bool {
        self.bounds == o.bounds
            && self.children == o.children
            && self.parents == o.parents
            && self.leaves == o.leaves
            && self.free_leaves == o.free_leaves
            && self.free == o.free
            && self.root == o.root
            && self.dirty == o.dirty
    }
}

impl<B: BoundingVolume> Tree<B> {
    pub fn empty() -> Self {
        Self {
            bounds: Vec::new(),
            children: Vec::new(),
            parents: Vec::new(),
            leaves: Vec::new(),
            free_leaves: Vec::new(),
            free: Vec::new(),
            root: INVALID,
            post_order: Vec::new(),
            order_stale: false,
            dirty: Vec::new(),
            plan: RefitPlan::default(),
        }
    }

    #[inline]
    pub fn is_leaf(&self, node: u32) -> bool {
        self.children[node as usize][0] & LEAF != 0
    }

    #[inline]
    pub fn payload(&self, node: u32) -> u32 {
        self.children[node as usize][0] & !LEAF
    }

    /// A node id for new contents, reusing a free one.
    pub fn alloc(&mut self, bounds: B, children: [u32; 2], parent: u32) -> u32 {
        if let Some(n) = self.free.pop() {
            let i = n as usize;
            self.bounds[i] = bounds;
            self.children[i] = children;
            self.parents[i] = parent;
            n
        } else {
            self.bounds.push(bounds);
            self.children.push(children);
            self.parents.push(parent);
            (self.bounds.len() - 1) as u32
        }
    }

    /// A subtree leaf node holding `leaf`.
    pub fn alloc_leaf(&mut self, bounds: B, leaf: Leaf, parent: u32) -> u32 {
        let id = if let Some(id) = self.free_leaves.pop() {
            self.leaves[id as usize] = leaf;
            id
        } else {
            self.leaves.push(leaf);
            (self.leaves.len() - 1) as u32
        };
        self.alloc(bounds, [LEAF | id, INVALID], parent)
    }

    /// Frees `node` (and its leaf record when `leaf` and it is a leaf).
    pub fn release(&mut self, node: u32, leaf: bool) {
        self.plan.forget(node);
        let i = node as usize;
        if leaf && self.children[i][0] != INVALID && self.children[i][0] & LEAF != 0 {
            let id = self.children[i][0] & !LEAF;
            self.leaves[id as usize] = Leaf::EMPTY;
            self.free_leaves.push(id);
        }
        self.children[i] = [INVALID, INVALID];
        self.parents[i] = INVALID;
        self.bounds[i] = B::empty();
        self.free.push(node);
    }

    /// Number of live nodes.
    pub fn node_count(&self) -> usize {
        self.bounds.len() - self.free.len()
    }

    /// Recomputes `post_order` if stale.
    pub fn ensure_order(&mut self) {
        if !self.order_stale && self.post_order.len() == self.node_count() {
            return;
        }
        self.post_order.clear();
        if self.root != INVALID {
            // Iterative post-order: push (node, expanded).
            let mut stack = vec![(self.root, false)];
            while let Some((n, expanded)) = stack.pop() {
                if expanded || self.is_leaf(n) {
                    self.post_order.push(n);
                } else {
                    let [l, r] = self.children[n as usize];
                    stack.push((n, true));
                    stack.push((r, false));
                    stack.push((l, false));
                }
            }
        }
        self.order_stale = false;
    }

    /// Replaces child `old` of `parent` by `new` (or the root if `parent` is `INVALID`).
    pub fn replace_child(&mut self, parent: u32, old: u32, new: u32) {
        if parent == INVALID {
            self.root = new;
        } else {
            let c = &mut self.children[parent as usize];
            if c[0] == old {
                c[0] = new;
            } else {
                c[1] = new;
            }
        }
        if new != INVALID {
            self.parents[new as usize] = parent;
        }
    }

    /// SAH cost sum (areas of all nodes), not normalised.
    pub fn area_sum(&self) -> f64 {
        if self.root == INVALID {
            return 0.0;
        }
        let mut sum = 0.0;
        let mut stack = vec![self.root];
        while let Some(n) = stack.pop() {
            sum += self.bounds[n as usize].surface_area() as f64;
            if !self.is_leaf(n) {
                stack.extend_from_slice(&self.children[n as usize]);
            }
        }
        sum
    }
}

/// A bounding volume hierarchy over the live slots of an element set.
///
/// The default bound is [`Aabb`], which measured faster than [`super::Sphere`] for both
/// refit and queries (see BENCHMARKS.md, "Collision").
///
/// # Examples
/// ```
/// use incise_core::collision::Bvh;
/// use incise_core::mesh::TriangleSet;
/// use incise_core::scene::procedural;
/// let m = procedural::sheet(8, 8, 1.0, 1.0);
/// let tris = TriangleSet::from_elements(m.triangles.clone());
/// let bvh: Bvh = Bvh::build_triangles(&m.positions, &tris);
/// bvh.assert_well_formed(&m.positions, &tris);
/// let mut out = Vec::new();
/// bvh.query_aabb(glam::Vec3::splat(-0.01), glam::Vec3::splat(0.01), &mut out);
/// assert!(!out.is_empty());
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh<B: BoundingVolume = Aabb> {
    pub(crate) top: Tree<B>,
    pub(crate) subtrees: Vec<Tree<B>>,
    /// Per primitive slot: `[subtree, node]` of its leaf, or `[INVALID, INVALID]`.
    pub(crate) leaf_of: Vec<[u32; 2]>,
    /// Per subtree: its leaf in the top tree.
    pub(crate) top_leaf: Vec<u32>,
    /// Where the last removal left its sibling: `[subtree, node]` (insertion starts there).
    pub(crate) insert_hint: [u32; 2],
    /// Normalised SAH cost right after the last build.
    pub(crate) built_cost: f64,
    /// Insertions and removals since the last build or quality check.
    pub(crate) mutations: usize,
    pub(crate) params: BvhParameters,
    /// Scratch of [`Self::refit_nodes`]: the leaves holding the moved nodes (kept so a
    /// push's refit allocates nothing once grown).
    pub(crate) refit_leaves: Scratch<u32>,
}

/// Scratch memory kept inside a set: not part of its value (every two are equal), so a
/// derived `PartialEq` compares only the data.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch<T>(pub(crate) Vec<T>);

impl<T> PartialEq for Scratch<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl<B: BoundingVolume> Bvh<B> {
    /// Number of leaves (live primitives held).
    pub fn leaf_count(&self) -> usize {
        self.leaf_of.iter().filter(|l| l[0] != INVALID).count()
    }
    /// Number of subtrees under the top tree.
    pub fn subtree_count(&self) -> usize {
        self.subtrees.len()
    }
    /// Number of live nodes, top tree included.
    pub fn node_count(&self) -> usize {
        self.top.node_count() + self.subtrees.iter().map(Tree::node_count).sum::<usize>()
    }
    /// Whether `slot` has a leaf.
    pub fn contains(&self, slot: u32) -> bool {
        self.leaf_of.get(slot as usize).is_some_and(|l| l[0] != INVALID)
    }
    /// The bounds of the whole hierarchy (empty when it holds nothing).
    pub fn root_bounds(&self) -> B {
        if self.top.root == INVALID {
            B::empty()
        } else {
            self.top.bounds[self.top.root as usize]
        }
    }
    /// The parameters.
    pub fn parameters(&self) -> BvhParameters {
        self.params
    }
    /// Replaces the parameters (they act at the next build / [`Self::finish_update`]).
    pub fn set_parameters(&mut self, params: BvhParameters) {
        self.params = params;
    }
    /// Insertions and removals since the last build or quality check.
    pub fn mutations_since_check(&self) -> usize {
        self.mutations
    }

    /// The SAH cost: the summed surface area of all nodes over the root's area.
    pub fn sah_cost(&self) -> f64 {
        let root = self.root_bounds().surface_area() as f64;
        if root <= 0.0 || !root.is_finite() {
            return 0.0;
        }
        let sum = self.top.area_sum() + self.subtrees.iter().map(Tree::area_sum).sum::<f64>();
        sum / root
    }

    /// The SAH cost against the cost right after the last build (1.0 when unchanged).
    pub fn quality_ratio(&self) -> f64 {
        if self.built_cost > 0.0 {
            self.sah_cost() / self.built_cost
        } else {
            1.0
        }
    }

    /// Approximate heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        let per_node = size_of::<B>() + 8 + 4 + 4;
        let tree = |t: &Tree<B>| {
            t.bounds.capacity() * per_node
                + t.leaves.capacity() * size_of::<Leaf>()
                + (t.plan.leaf_node.capacity() + t.plan.point_start.capacity() + t.plan.points.capacity()) * 4
                + t.plan.inner.capacity() * 12
                + (t.plan.entry_of.capacity() + t.plan.touched.capacity()) * 4
                + (t.free.capacity() + t.free_leaves.capacity() + t.dirty.capacity()) * 4
        };
        tree(&self.top) + self.subtrees.iter().map(tree).sum::<usize>() + self.leaf_of.capacity() * 8
    }
}
