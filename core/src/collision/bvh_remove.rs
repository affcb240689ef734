//! Removing a primitive from its leaf in a [`Bvh`]; the bounds are tightened later by
//! [`Bvh::finish_update`] (until then they stay conservative, so queries stay correct).

use super::bounds::BoundingVolume;
use super::bvh::{Bvh, Leaf, Tree};
use crate::ids::INVALID;

impl<B: BoundingVolume> Bvh<B> {
    /// Removes `slot` from its leaf; a leaf left empty is removed and its sibling takes its
    /// parent's place. Returns false when `slot` has no leaf. The place is remembered as the
    /// next insertion's start (the leaf itself while it still holds primitives).
    pub fn remove(&mut self, slot: u32) -> bool {
        let Some(&[s, leaf]) = self.leaf_of.get(slot as usize) else {
            return false;
        };
        if s == INVALID {
            return false;
        }
        self.leaf_of[slot as usize] = [INVALID; 2];
        let t = &mut self.subtrees[s as usize];
        self.mutations += 1;
        let id = t.payload(leaf) as usize;
        let rec = &mut t.leaves[id];
        rec.take_out(slot);
        if rec.len() > 0 {
            // The leaf's bounds stay conservative until the next refit.
            t.plan.touch(leaf);
            self.insert_hint = [s, leaf];
            return true;
        }
        let hint = t.unlink_empty_leaf(leaf);
        self.insert_hint = [s, hint];
        t.order_stale = true;
        self.top.order_stale = true;
        true
    }
}

impl Leaf {
    /// Takes `slot` out of the record (if held), keeping the held slots packed.
    fn take_out(&mut self, slot: u32) {
        let n = self.len();
        if let Some(j) = self.held().iter().position(|&x| x == slot) {
            self.slots[j] = self.slots[n - 1];
            self.nodes[j] = self.nodes[n - 1];
            self.slots[n - 1] = INVALID;
            self.nodes[n - 1] = [INVALID; 4];
        }
    }
}

impl<B: BoundingVolume> Tree<B> {
    /// Removes the emptied leaf `leaf`; its sibling takes its parent's place. Returns the
    /// next insertion's start: the sibling, or `INVALID` when the leaf was the root.
    fn unlink_empty_leaf(&mut self, leaf: u32) -> u32 {
        let parent = self.parents[leaf as usize];
        if parent == INVALID {
            self.release(leaf, true);
            self.root = INVALID;
            return INVALID;
        }
        let [l, r] = self.children[parent as usize];
        let sibling = if l == leaf { r } else { l };
        let grand = self.parents[parent as usize];
        self.replace_child(grand, parent, sibling);
        self.release(leaf, true);
        self.release(parent, false);
        if grand != INVALID {
            self.dirty.push(grand);
        }
        // The lowest node whose children changed (the sibling, when it became the root).
        self.plan.touch(if grand != INVALID { grand } else { sibling });
        sibling
    }
}
