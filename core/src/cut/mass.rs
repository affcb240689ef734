//! Mass redistribution after a re-mesh.
//!
//! The old total mass of the affected nodes (every node of a removed, inserted or
//! relabelled triangle) is spread over the affected nodes, new ones included, in
//! proportion to their new rest-configuration mixed Voronoi area. Unaffected triangles
//! contribute the same area before and after, and the changed triangles cover the same
//! area, so for a uniform density every node keeps `density × area` — except a node of a
//! sliver, raised to a floor ([`MIN_MASS_SHARE`] of the re-mesh's mean share and
//! [`MIN_NODE_MASS_FRACTION`] of the object's mean node mass) so that explicit integrators
//! keep their stable step; the total is conserved to rounding for any density.

use glam::Vec3;

use crate::cut::plan_types::CutError;
use crate::cut::record::RecordKey;
use crate::cut::workspace::PlanWorkspace;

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

/// Smallest share of a node in a redistribution, as a fraction of the mean share of the
/// affected nodes: 0.1.
///
/// A sliver left by a cut gives a node almost no Voronoi area, hence almost no mass, and
/// an explicit integrator's stable step shrinks with `sqrt(m / k)`: one such node makes a
/// whole simulation diverge. Raising such shares to this floor (and renormalising, so
/// the total is still conserved exactly) moves a negligible amount of mass between
/// neighbours and keeps the stable step of the mesh. Nodes above the floor keep shares
/// proportional to their areas.
pub const MIN_MASS_SHARE: f64 = 0.1;

/// New masses for `areas` sharing `total` in proportion (each share at least
/// [`MIN_MASS_SHARE`] of the mean); `None` when the areas sum to zero or are not finite.
pub fn redistribute(total: f64, areas: &[f64]) -> Option<Vec<f32>> {
    redistribute_with_floor(total, areas, 0.0)
}

/// Smallest node mass a surface re-mesh aims at, as a fraction of the object's mean node
/// mass (at its first re-mesh): 0.1.
///
/// [`MIN_MASS_SHARE`] is relative to the nodes of one re-mesh, so a cascade of cuts
/// through ever smaller cut-created triangles still drives masses down: the loop round the
/// liver's lobe tip (`data/scenes/liver_loop.toml` with semi-implicit Euler) made nodes of
/// 4·10⁻⁸ kg (the mean is 1.5·10⁻⁴) joined by springs of rest length 2·10⁻⁵ mm, and the
/// explicit step diverged at step 339. With this floor (an absolute one, the same for every
/// re-mesh of the object) that run completes its 1,501 steps (tested in
/// `tools/tests/system/patient_tools.rs`). Total mass stays conserved exactly; a floored node takes
/// mass from its neighbours in the same re-mesh.
pub const MIN_NODE_MASS_FRACTION: f64 = 0.1;

/// [`redistribute`] with every share also raised to at least `floor` (a mass) where the
/// total allows it (at most half the mean share), renormalised so the total is conserved.
pub fn redistribute_with_floor(total: f64, areas: &[f64], floor: f64) -> Option<Vec<f32>> {
    let sum: f64 = areas.iter().sum();
    if !(sum > 0.0 && sum.is_finite() && total.is_finite()) {
        return None;
    }
    let n = areas.len() as f64;
    // The absolute floor in area units (none for a non-positive total).
    let floor_mass = floor.min(0.5 * total / n).max(0.0);
    let floor_area = if total > 0.0 {
        floor_mass * sum / total
    } else {
        0.0
    };
    let floor_area = floor_area.max(MIN_MASS_SHARE * sum / n);
    let shares: Vec<f64> = areas.iter().map(|&a| a.max(floor_area)).collect();
    let ssum: f64 = shares.iter().sum();
    Some(shares.iter().map(|&a| (total * a / ssum) as f32).collect())
}

/// Plans the new masses of every node a re-mesh touches.
pub(crate) fn plan_masses(pl: &mut PlanWorkspace<'_>, key: RecordKey) -> Result<(), CutError> {
    let obj = pl.obj;
    let affected = affected_nodes(pl);
    if affected.is_empty() {
        return Ok(());
    }
    let base = pl.plan.base;
    let total: f64 = affected
        .iter()
        .filter(|&&n| n < base)
        .map(|&n| obj.nodes().masses()[n as usize] as f64)
        .sum();
    let areas: Vec<f64> = affected
        .iter()
        .map(|&n| {
            let fan: Vec<[u32; 3]> = pl.post_fan(n).iter().map(|&t| pl.nodes_of(t)).collect();
            voronoi_area(n, &fan, |i| pl.rest(i))
        })
        .collect();
    let floor = pl.state.mass_floor.unwrap_or(0.0);
    let m = redistribute_with_floor(total, &areas, floor).ok_or(CutError::Mass { key })?;
    pl.plan.masses = affected.into_iter().zip(m).collect();
    Ok(())
}

/// Every node of a triangle the plan removes, relabels (before and after) or inserts,
/// ascending.
fn affected_nodes(pl: &PlanWorkspace<'_>) -> Vec<u32> {
    let tris = pl.obj.triangles();
    let mut affected: Vec<u32> = Vec::new();
    let push = |n: u32, v: &mut Vec<u32>| {
        if !v.contains(&n) {
            v.push(n);
        }
    };
    for &s in &pl.plan.removed {
        for n in tris.get(s) {
            push(n, &mut affected);
        }
    }
    for (&s, t) in &pl.plan.modified {
        for n in tris.get(s).into_iter().chain(*t) {
            push(n, &mut affected);
        }
    }
    for (t, _) in &pl.plan.inserted {
        for &n in t {
            push(n, &mut affected);
        }
    }
    affected.sort_unstable();
    affected
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_absolute_floor_lifts_a_sliver_node_and_conserves_the_total() {
        let areas = [1.0, 1.0, 1e-6, 1.0];
        let plain = redistribute(3.0, &areas).unwrap();
        let floored = redistribute_with_floor(3.0, &areas, 0.3).unwrap();
        // Relative floor only: 0.1 of the mean share, ~0.074 after renormalising.
        assert!(plain[2] < 0.08, "{plain:?}");
        assert!(floored[2] > 0.25, "{floored:?}");
        for m in [&plain, &floored] {
            let s: f64 = m.iter().map(|&x| x as f64).sum();
            assert!((s - 3.0).abs() < 1e-6, "{s}");
        }
        // A floor the total cannot give every node is held to half the mean share.
        let tiny = redistribute_with_floor(0.4, &areas, 10.0).unwrap();
        assert!(tiny[2] < 0.06 && tiny[2] > 0.04, "{tiny:?}");
        assert!(redistribute_with_floor(1.0, &[0.0, 0.0], 0.1).is_none());
    }

    #[test]
    fn redistribute_conserves_total() {
        let m = redistribute(3.0, &[1.0, 2.0, 3.0]).unwrap();
        let s: f64 = m.iter().map(|&x| x as f64).sum();
        assert!((s - 3.0).abs() < 1e-6);
        assert!(redistribute(1.0, &[0.0, 0.0]).is_none());
    }
}
