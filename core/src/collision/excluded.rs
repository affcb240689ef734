//! Local features (edges, faces) excluded from intersection tests.
//!
//! The cutting code flags the temporary features around a crack tip so that the swept
//! query does not report them. Two sources are merged:
//! - a triangle's [`ElementFlags`]: bit `EXCLUDED_BASE << k` excludes its local edge `k`;
//! - an [`ExcludedFeatures`] map, for what 8 flag bits cannot hold: a tet's 6 edges and
//!   4 faces, and a triangle's face. Only flagged elements have an entry ("model only what
//!   a scene requires"), so an uncut scene holds an empty map.
//!
//! # Mask layout (`u16`)
//! Bit `k` (0..=5) excludes local edge `k` (`TRI_EDGES` / `TET_EDGES` numbering); bit
//! `8 + k` (k = 0..=3) excludes local face `k` (`TET_FACES` numbering; face 0 for a triangle).

use std::collections::HashMap;

use crate::mesh::ElementFlags;

/// Excluded features per element slot; elements without an entry exclude nothing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ExcludedFeatures {
    masks: HashMap<u32, u16>,
}

impl ExcludedFeatures {
    /// Mask bit excluding local edge `k`.
    pub const fn edge_bit(k: usize) -> u16 {
        1 << k
    }
    /// Mask bit excluding local face `k`.
    pub const fn face_bit(k: usize) -> u16 {
        1 << (8 + k)
    }

    /// An empty map (nothing excluded).
    pub fn new() -> Self {
        Self::default()
    }
    /// Number of elements with an entry.
    pub fn len(&self) -> usize {
        self.masks.len()
    }
    /// Whether nothing is excluded.
    pub fn is_empty(&self) -> bool {
        self.masks.is_empty()
    }
    /// The mask of `slot` (0 when it has no entry).
    #[inline]
    pub fn mask(&self, slot: u32) -> u16 {
        if self.masks.is_empty() {
            0
        } else {
            self.masks.get(&slot).copied().unwrap_or(0)
        }
    }
    /// Replaces the mask of `slot`; a zero mask removes the entry.
    pub fn set(&mut self, slot: u32, mask: u16) {
        if mask == 0 {
            self.masks.remove(&slot);
        } else {
            self.masks.insert(slot, mask);
        }
    }
    /// Excludes local edge `k` of `slot`.
    pub fn exclude_edge(&mut self, slot: u32, k: usize) {
        *self.masks.entry(slot).or_insert(0) |= Self::edge_bit(k);
    }
    /// Excludes local face `k` of `slot`.
    pub fn exclude_face(&mut self, slot: u32, k: usize) {
        *self.masks.entry(slot).or_insert(0) |= Self::face_bit(k);
    }
    /// Removes the entry of `slot` (e.g. when the element is removed or re-meshed).
    pub fn clear_slot(&mut self, slot: u32) {
        self.masks.remove(&slot);
    }
    /// Removes every entry.
    pub fn clear(&mut self) {
        self.masks.clear();
    }
}

/// The edge bits of a mask taken from a triangle's flags (`EXCLUDED_BASE << k` → bit `k`).
#[inline]
pub fn triangle_flag_mask(flags: ElementFlags) -> u16 {
    ((flags.bits() / ElementFlags::EXCLUDED_BASE) & 0b111) as u16
}
