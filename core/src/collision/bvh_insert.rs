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
        let mut one = Leaf::EMPTY;
        one.slots[0] = slot;
        let held_by = if t.root == INVALID {
            let leaf = t.alloc_leaf(bounds, one, INVALID);
            t.root = leaf;
            t.order_stale = true;
            leaf
        } else {
            let live = |n: u32| (n as usize) < t.children.len() && t.children[n as usize][0] != INVALID;
            let mut n = if hint != INVALID && live(hint) {
                hint
            } else {
                t.root
            };
            while !t.bounds[n as usize].contains(&bounds, 0.0) && t.parents[n as usize] != INVALID {
                n = t.parents[n as usize];
            }
            while !t.is_leaf(n) {
                let [l, r] = t.children[n as usize];
                n = if enlargement(t, l, &bounds) <= enlargement(t, r, &bounds) {
                    l
                } else {
                    r
                };
            }
            let id = t.payload(n) as usize;
            let len = t.leaves[id].len();
            let (held_by, grow_from) = if len < LEAF_SIZE {
                // Room in the leaf: the slot joins it (its nodes are copied at the next refit).
                t.leaves[id].slots[len] = slot;
                t.leaves[id].nodes[len] = [INVALID; 4];
                t.bounds[n as usize] = t.bounds[n as usize].merge(&bounds);
                self.insert_hint = [s, n];
                (n, t.parents[n as usize])
            } else {
                let p = t.parents[n as usize];
                let leaf = t.alloc_leaf(bounds, one, INVALID);
                let inner = t.alloc(t.bounds[n as usize].merge(&bounds), [n, leaf], p);
                t.replace_child(p, n, inner);
                t.parents[n as usize] = inner;
                t.parents[leaf as usize] = inner;
                t.order_stale = true;
                self.insert_hint = [s, inner];
                (leaf, p)
            };
            let mut a = grow_from;
            while a != INVALID {
                t.bounds[a as usize] = t.bounds[a as usize].merge(&bounds);
                a = t.parents[a as usize];
            }
            held_by
        };
        // The leaf that took the slot (new or grown): its path holds every node changed.
        t.plan.touch(held_by);
        self.leaf_of[slot as usize] = [s, held_by];
        // Grow the top tree's path to this subtree.
        let mut a = self.top_leaf[s as usize];
        while a != INVALID {
            self.top.bounds[a as usize] = self.top.bounds[a as usize].merge(&bounds);
            a = self.top.parents[a as usize];
        }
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
