//! Mass redistribution after a re-mesh.
//!
//! The old total mass of the affected nodes (every node of a removed, inserted or
//! relabelled triangle) is spread over the affected nodes, new ones included, in
//! proportion to their new rest-configuration mixed Voronoi area. Unaffected triangles
//! contribute the same area before and after, and the changed triangles cover the same
//! area, so for a uniform density every node keeps `density × area`; the total is
//! conserved to rounding for any density.

use glam::Vec3;

use crate::mesh::geometry::mixed_voronoi_areas;

/// The mixed Voronoi area of node `p` over the rest triangles `fan` (each containing `p`).
pub fn voronoi_area(p: u32, fan: &[[u32; 3]], rest: impl Fn(u32) -> Vec3) -> f64 {
    let mut a = 0.0;
    for t in fan {
        let w = mixed_voronoi_areas(rest(t[0]), rest(t[1]), rest(t[2]));
        for k in 0..3 {
            if t[k] == p {
                a += w[k];
            }
        }
    }
    a
}

/// New masses for `areas` sharing `total` in proportion; `None` when the areas sum to
/// zero or are not finite.
pub fn redistribute(total: f64, areas: &[f64]) -> Option<Vec<f32>> {
    let sum: f64 = areas.iter().sum();
    if !(sum > 0.0 && sum.is_finite() && total.is_finite()) {
        return None;
    }
    Some(areas.iter().map(|&a| (total * a / sum) as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn redistribute_conserves_total() {
        let m = redistribute(3.0, &[1.0, 2.0, 3.0]).unwrap();
        let s: f64 = m.iter().map(|&x| x as f64).sum();
        assert!((s - 3.0).abs() < 1e-6);
        assert!(redistribute(1.0, &[0.0, 0.0]).is_none());
    }
}
