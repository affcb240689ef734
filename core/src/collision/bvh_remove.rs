//! Removing a primitive from its leaf in a [`Bvh`]; the bounds are tightened later by
//! [`Bvh::finish_update`] (until then they stay conservative, so queries stay correct).

use super::bounds::BoundingVolume;
use super::bvh::Bvh;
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
        // Take the slot out of the leaf record, keeping the held slots packed.
        let id = t.payload(leaf) as usize;
        let rec = &mut t.leaves[id];
        let n = rec.len();
        if let Some(j) = rec.held().iter().position(|&x| x == slot) {
            rec.slots[j] = rec.slots[n - 1];
            rec.nodes[j] = rec.nodes[n - 1];
            rec.slots[n - 1] = INVALID;
            rec.nodes[n - 1] = [INVALID; 4];
        }
        if rec.len() > 0 {
            // The leaf's bounds stay conservative until the next refit.
            t.plan.touch(leaf);
            self.insert_hint = [s, leaf];
            return true;
        }
        let parent = t.parents[leaf as usize];
        if parent == INVALID {
            t.release(leaf, true);
            t.root = INVALID;
            self.insert_hint = [s, INVALID];
        } else {
            let [l, r] = t.children[parent as usize];
            let sibling = if l == leaf { r } else { l };
            let grand = t.parents[parent as usize];
            t.replace_child(grand, parent, sibling);
            t.release(leaf, true);
            t.release(parent, false);
            if grand != INVALID {
                t.dirty.push(grand);
            }
            // The lowest node whose children changed (the sibling, when it became the root).
            t.plan.touch(if grand != INVALID { grand } else { sibling });
            self.insert_hint = [s, sibling];
        }
        t.order_stale = true;
        self.top.order_stale = true;
        true
    }
}
