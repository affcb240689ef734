//! Removing a primitive's leaf from a [`Bvh`]; the bounds are tightened later by
//! [`Bvh::finish_update`] (until then they stay conservative, so queries stay correct).

use super::bounds::BoundingVolume;
use super::bvh::Bvh;
use crate::ids::INVALID;

impl<B: BoundingVolume> Bvh<B> {
    /// Removes the leaf of `slot`: its sibling takes its parent's place. Returns false when
    /// `slot` has no leaf. The sibling's place is remembered as the next insertion's start.
    pub fn remove(&mut self, slot: u32) -> bool {
        let Some(&[s, leaf]) = self.leaf_of.get(slot as usize) else {
            return false;
        };
        if s == INVALID {
            return false;
        }
        self.leaf_of[slot as usize] = [INVALID; 2];
        let t = &mut self.subtrees[s as usize];
        let parent = t.parents[leaf as usize];
        if parent == INVALID {
            t.release(leaf);
            t.root = INVALID;
            self.insert_hint = [s, INVALID];
        } else {
            let [l, r] = t.children[parent as usize];
            let sibling = if l == leaf { r } else { l };
            let grand = t.parents[parent as usize];
            t.replace_child(grand, parent, sibling);
            t.release(leaf);
            t.release(parent);
            if grand != INVALID {
                t.dirty.push(grand);
            }
            self.insert_hint = [s, sibling];
        }
        t.order_stale = true;
        self.top.order_stale = true;
        self.mutations += 1;
        true
    }
}
