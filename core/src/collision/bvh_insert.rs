//! Inserting a primitive into a [`Bvh`] locally: from where the last removal left its leaf
//! (or the removed leaf's sibling), up until the node bounds the new primitive, then down by
//! least enlargement to a leaf, which takes it if it has room, else gets a new sibling leaf.
//! Ancestors grow at once (queries stay correct); tightening is deferred to
//! [`Bvh::finish_update`].

use super::bounds::BoundingVolume;
use super::bvh::{Bvh, LEAF, LEAF_SIZE, Leaf, Tree};
use crate::ids::INVALID;

/// Growth of `node`'s surface area if it had to hold `b`.
#[inline]
fn enlargement<B: BoundingVolume>(t: &Tree<B>, node: u32, b: &B) -> f32 {
    let nb = &t.bounds[node as usize];
    nb.merge(b).surface_area() - nb.surface_area()
}

impl<B: BoundingVolume> Tree<B> {
    /// Inserts a leaf for `slot` with `bounds`, starting from `hint` (a node, or
    /// `INVALID` for the root): returns the node that holds it (a leaf that took it, or a
    /// new one) and the next insertion's hint (`None` when the tree was empty).
    fn insert_slot(&mut self, slot: u32, bounds: &B, hint: u32) -> (u32, Option<u32>) {
        let mut one = Leaf::EMPTY;
        one.slots[0] = slot;
        if self.root == INVALID {
            let leaf = self.alloc_leaf(*bounds, one, INVALID);
            self.root = leaf;
            self.order_stale = true;
            return (leaf, None);
        }
        let n = self.leaf_for(bounds, hint);
        let id = self.payload(n) as usize;
        let len = self.leaves[id].len();
        let (held_by, grow_from, hint) = if len < LEAF_SIZE {
            // Room in the leaf: the slot joins it (its nodes are copied at the next refit).
            self.leaves[id].slots[len] = slot;
            self.leaves[id].nodes[len] = [INVALID; 4];
            self.bounds[n as usize] = self.bounds[n as usize].merge(bounds);
            (n, self.parents[n as usize], n)
        } else {
            let (leaf, inner) = self.add_sibling_leaf(n, one, bounds);
            (leaf, self.parents[inner as usize], inner)
        };
        self.grow_path(grow_from, bounds);
        (held_by, Some(hint))
    }

    /// The leaf a new primitive with `bounds` goes to: from `hint` (or the root when it is
    /// not a live node) up until a node bounds it, then down by least enlargement.
    fn leaf_for(&self, bounds: &B, hint: u32) -> u32 {
        let live = |n: u32| (n as usize) < self.children.len() && self.children[n as usize][0] != INVALID;
        let mut n = if hint != INVALID && live(hint) {
            hint
        } else {
            self.root
        };
        while !self.bounds[n as usize].contains(bounds, 0.0) && self.parents[n as usize] != INVALID {
            n = self.parents[n as usize];
        }
        while !self.is_leaf(n) {
            let [l, r] = self.children[n as usize];
            n = if enlargement(self, l, bounds) <= enlargement(self, r, bounds) {
                l
            } else {
                r
            };
        }
        n
    }

    /// Gives the full leaf `n` a new sibling leaf holding `one` (with `bounds`) under a new
    /// inner node in its place: returns the new leaf and the new inner node.
    fn add_sibling_leaf(&mut self, n: u32, one: Leaf, bounds: &B) -> (u32, u32) {
        let p = self.parents[n as usize];
        let leaf = self.alloc_leaf(*bounds, one, INVALID);
        let inner = self.alloc(self.bounds[n as usize].merge(bounds), [n, leaf], p);
        self.replace_child(p, n, inner);
        self.parents[n as usize] = inner;
        self.parents[leaf as usize] = inner;
        self.order_stale = true;
        (leaf, inner)
    }

    /// Grows the bounds of node `a` and of each of its ancestors to hold `bounds` (nothing
    /// for `INVALID`).
    fn grow_path(&mut self, mut a: u32, bounds: &B) {
        while a != INVALID {
            self.bounds[a as usize] = self.bounds[a as usize].merge(bounds);
            a = self.parents[a as usize];
        }
    }
}

impl<B: BoundingVolume> Bvh<B> {
    /// Inserts a leaf for `slot` with `bounds` (replacing its leaf if it has one). Returns
    /// false, inserting nothing, when `slot` does not fit a leaf id (≥ 2³¹).
    pub fn insert(&mut self, slot: u32, bounds: B) -> bool {
        if slot & LEAF != 0 {
            return false;
        }
        self.remove_if_present(slot);
        if self.leaf_of.len() <= slot as usize {
            self.leaf_of.resize(slot as usize + 1, [INVALID; 2]);
        }
        let s = self.choose_subtree(&bounds);
        let hint = if self.insert_hint[0] == s {
            self.insert_hint[1]
        } else {
            INVALID
        };
        let t = &mut self.subtrees[s as usize];
        let (held_by, next) = t.insert_slot(slot, &bounds, hint);
        if let Some(n) = next {
            self.insert_hint = [s, n];
        }
        // The leaf that took the slot (new or grown): its path holds every node changed.
        t.plan.touch(held_by);
        self.leaf_of[slot as usize] = [s, held_by];
        // Grow the top tree's path to this subtree.
        self.top.grow_path(self.top_leaf[s as usize], &bounds);
        self.mutations += 1;
        true
    }

    fn remove_if_present(&mut self, slot: u32) {
        if self.contains(slot) {
            self.remove(slot);
        }
    }

    /// The subtree for a new leaf: the hint's, else least enlargement down the top tree
    /// (a first subtree is created when there is none).
    fn choose_subtree(&mut self, bounds: &B) -> u32 {
        let h = self.insert_hint[0];
        if h != INVALID && (h as usize) < self.subtrees.len() {
            return h;
        }
        if self.top.root == INVALID {
            self.subtrees.push(Tree::empty());
            let s = (self.subtrees.len() - 1) as u32;
            let node = self.top.alloc(B::empty(), [LEAF | s, INVALID], INVALID);
            self.top.root = node;
            self.top.order_stale = true;
            self.top_leaf.push(node);
            return s;
        }
        let t = &self.top;
        let mut n = t.root;
        while !t.is_leaf(n) {
            let [l, r] = t.children[n as usize];
            n = if enlargement(t, l, bounds) <= enlargement(t, r, bounds) {
                l
            } else {
                r
            };
        }
        t.payload(n)
    }
}
