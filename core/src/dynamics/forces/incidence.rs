//! The node→spring incidence split by end, for the scratch gather.

use super::*;

/// The node→spring incidence split by end, for the scratch gather: for every node
/// row of the CSR, first the springs the node is the first endpoint of, then those it
/// is the second endpoint of, each part in CSR order. Built by [`signed_incidence`];
/// [`crate::dynamics::step_object`] caches one per topology epoch.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SignedIncidence {
    /// Spring ids, row by row (the CSR's offsets), split as above.
    pub(super) springs: Vec<u32>,
    /// Per row, the index in `springs` where its second-endpoint part starts.
    pub(super) split: Vec<u32>,
    /// One more than the largest entry of `springs` (0 when empty): the fused step
    /// indexes the force column with the entries unchecked where this is at most the
    /// column's length.
    pub(super) bound: usize,
}

impl SignedIncidence {
    /// Empty (fill it with [`signed_incidence`]).
    pub fn new() -> Self {
        Self::default()
    }

    /// Spring ids, row by row: the springs of row `i` (at the CSR's offsets) that node
    /// `i` is the first endpoint of, then those it is the second endpoint of.
    pub fn springs(&self) -> &[u32] {
        &self.springs
    }

    /// Per row, the index in [`Self::springs`] where its second-endpoint part starts.
    pub fn split(&self) -> &[u32] {
        &self.split
    }
}

/// Fills `out` with the signed incidence of `node_springs` (see [`SignedIncidence`]).
/// Returns false (and leaves `out` empty) when the CSR does not fit in 32-bit indices
/// or an entry of the CSR is not a spring incident to its row's node.
pub fn signed_incidence(node_springs: &Csr, endpoints: &[[u32; 2]], out: &mut SignedIncidence) -> bool {
    let SignedIncidence {
        springs,
        split,
        bound,
    } = out;
    springs.clear();
    split.clear();
    *bound = 0;
    if node_springs.items().len() > u32::MAX as usize {
        return false;
    }
    springs.reserve(node_springs.items().len());
    split.reserve(node_springs.rows());
    let mut second = Vec::new();
    for i in 0..node_springs.rows() {
        let iu = i as u32;
        second.clear();
        for &s in node_springs.row(i) {
            match endpoints.get(s as usize) {
                Some(&[a, _]) if a == iu => springs.push(s),
                Some(&[_, b]) if b == iu => second.push(s),
                _ => {
                    springs.clear();
                    split.clear();
                    return false;
                }
            }
        }
        split.push(springs.len() as u32);
        springs.extend_from_slice(&second);
    }
    *bound = springs.iter().max().map_or(0, |&s| s as usize + 1);
    true
}
