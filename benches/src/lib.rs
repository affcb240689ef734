//! Support code for the benches: the naive baselines they compare against.

pub mod naive;
pub mod triad;

/// Bytes one semi-implicit step must move at least, for `nodes` nodes and `springs`
/// springs of the structure-of-arrays layout: per node position, velocity and force
/// read and written (3 × 24 B), mass, inverse mass and the CSR offset (12 B); per
/// spring endpoints, rest length, stiffness, damping (20 B) and its two CSR entries
/// (8 B). Neighbour positions re-read through the gather are not counted (cache hits
/// in the best case), so this is a lower bound.
pub fn semi_implicit_step_bytes(nodes: usize, springs: usize) -> usize {
    nodes * (72 + 12) + springs * 28
}
