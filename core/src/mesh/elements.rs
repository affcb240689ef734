//! Element sets (triangles, tetrahedra) with free slots.
//!
//! Removing an element frees its slot (it stays in the columns, marked dead); a later
//! insertion reuses the most recently freed slot. Ids of live elements therefore never
//! change when others are removed, which keeps BVH leaves and cut records valid across a
//! re-mesh.
//!
//! Slots held across steps need no generation: the BVH and the cut records are updated
//! by the same transaction that frees or reuses a slot, and a swept query's warm start
//! (the slots an active edge hit last, `SweptQueryWorkspace`) only orders the candidates,
//! each of which is tested again, so a reused slot there costs one test and changes no hit.

bitflags::bitflags! {
    /// Per-element flag bits (`contains`, `set`, `|` and the rest from `bitflags`).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
    #[repr(transparent)]
    pub struct ElementFlags: u8 {
        /// The element was created by a cut.
        const CUT_CREATED = 1;
        /// The element is a temporary re-mesh around a crack tip.
        const TEMPORARY = 2;
        /// Local feature 0 (edge or face) excluded from intersection tests.
        const EXCLUDED_0 = 4;
        /// Local feature 1 excluded.
        const EXCLUDED_1 = 8;
        /// Local feature 2 excluded.
        const EXCLUDED_2 = 16;
        /// The element lies on a cut surface (a boundary face created by a cut).
        const CUT_SURFACE = 128;
    }
}

impl ElementFlags {
    /// No flag set.
    pub const NONE: Self = Self::empty();
    /// Local features 0..=2 flagged as excluded from intersection tests: bits 2.. hold one
    /// bit per local feature (`EXCLUDED_BASE << k`).
    pub const EXCLUDED_BASE: u8 = 4;
    /// The excluded-feature flag of local feature `k` (0..=2).
    #[inline]
    pub const fn excluded(k: usize) -> Self {
        Self::from_bits_retain(Self::EXCLUDED_BASE << k)
    }
}

/// A set of `N`-node elements with free slots; `N = 3` triangles, `N = 4` tetrahedra.
///
/// # Invariants
/// All columns have `capacity_slots()` entries; `free` lists exactly the dead slots.
#[derive(Clone, Debug, PartialEq)]
pub struct ElementSet<const N: usize> {
    nodes: Vec<[u32; N]>,
    alive: Vec<bool>,
    flags: Vec<ElementFlags>,
    free: Vec<u32>,
}

impl<const N: usize> Default for ElementSet<N> {
    fn default() -> Self {
        Self {
            nodes: Vec::new(),
            alive: Vec::new(),
            flags: Vec::new(),
            free: Vec::new(),
        }
    }
}

/// Triangles, `[u32; 3]` counter-clockwise seen from outside.
pub type TriangleSet = ElementSet<3>;
/// Tetrahedra, `[u32; 4]` positively oriented: `((b-a)×(c-a))·(d-a) > 0`.
pub type TetSet = ElementSet<4>;

impl<const N: usize> ElementSet<N> {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A set holding `elements`, all alive, slots `0..len`.
    pub fn from_elements(elements: Vec<[u32; N]>) -> Self {
        let n = elements.len();
        Self {
            nodes: elements,
            alive: vec![true; n],
            flags: vec![ElementFlags::NONE; n],
            free: Vec::new(),
        }
    }

    /// Number of slots, alive or dead (the range of valid indices).
    #[inline]
    pub fn slot_count(&self) -> usize {
        self.nodes.len()
    }
    /// Number of live elements.
    #[inline]
    pub fn len(&self) -> usize {
        self.nodes.len() - self.free.len()
    }
    /// Whether there is no live element.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Whether slot `i` holds a live element.
    #[inline]
    pub fn is_alive(&self, i: usize) -> bool {
        self.alive.get(i).copied().unwrap_or(false)
    }
    /// The nodes of slot `i` (dead slots keep their last nodes).
    #[inline]
    pub fn get(&self, i: usize) -> [u32; N] {
        self.nodes[i]
    }
    /// All slots' nodes, dead ones included: check [`Self::is_alive`].
    #[inline]
    pub fn raw_nodes(&self) -> &[[u32; N]] {
        &self.nodes
    }
    /// Flags of slot `i`.
    #[inline]
    pub fn flags(&self, i: usize) -> ElementFlags {
        self.flags[i]
    }
    /// Sets the flags of slot `i`.
    #[inline]
    pub fn set_flags(&mut self, i: usize, flags: ElementFlags) {
        self.flags[i] = flags;
    }

    /// Iterates over `(slot, nodes)` of the live elements, in slot order.
    pub fn iter(&self) -> impl Iterator<Item = (usize, [u32; N])> + Clone + '_ {
        self.nodes
            .iter()
            .enumerate()
            .filter(|(i, _)| self.alive[*i])
            .map(|(i, n)| (i, *n))
    }

    /// The live elements compacted into a vector, in slot order.
    pub fn to_vec(&self) -> Vec<[u32; N]> {
        self.iter().map(|(_, n)| n).collect()
    }

    /// Inserts an element, reusing the most recently freed slot; returns its slot.
    pub fn insert(&mut self, nodes: [u32; N], flags: ElementFlags) -> usize {
        if let Some(slot) = self.free.pop() {
            let i = slot as usize;
            self.nodes[i] = nodes;
            self.alive[i] = true;
            self.flags[i] = flags;
            i
        } else {
            self.nodes.push(nodes);
            self.alive.push(true);
            self.flags.push(flags);
            self.nodes.len() - 1
        }
    }

    /// Removes the live element in slot `i`; returns false if it was not alive.
    pub fn remove(&mut self, i: usize) -> bool {
        if !self.is_alive(i) {
            return false;
        }
        self.alive[i] = false;
        self.free.push(i as u32);
        true
    }

    /// Replaces the nodes of live slot `i` in place (same slot).
    pub fn replace(&mut self, i: usize, nodes: [u32; N]) {
        debug_assert!(self.is_alive(i));
        self.nodes[i] = nodes;
    }

    /// Approximate heap bytes held by the columns.
    pub fn heap_bytes(&self) -> usize {
        self.nodes.capacity() * (4 * N + 6) + self.free.capacity() * 4
    }
}
