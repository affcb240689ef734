//! A brute-force source of tet hits: the collision module's exact reference query over
//! every live tet (a BVH query, [`crate::collision::swept_hits`] over
//! [`crate::collision::Bvh::build_tets`], gives the same hits faster).

use glam::Vec3;

use crate::collision::node_path::{TetEndPierce, sweep_end_pierces_tets_brute_force};
use crate::collision::{ExcludedFeatures, SweptEdge, SweptHit, swept_hits_brute_force};
use crate::mesh::object::DeformableObject;

/// The hits of an active edge swept from `e0 = (a0, b0)` to `e1 = (a1, b1)` against every
/// live tet of `obj`, skipping `excluded` features (the cutter's
/// [`super::VolumeCutter::excluded`]). Empty for a surface.
pub fn sweep_hits_volume(
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    e0: (Vec3, Vec3),
    e1: (Vec3, Vec3),
) -> Vec<SweptHit> {
    let mut hits = Vec::new();
    if let Some(tets) = obj.tets() {
        let sweep = SweptEdge::new(e0.0, e0.1, e1.0, e1.1);
        swept_hits_brute_force(obj.nodes().positions(), tets, excluded, &sweep, &mut hits);
    }
    hits
}

/// Where the blade's boundary crossed the faces of `obj`'s live tets in the step `e0 → e1`
/// (the end nodes' paths, and `e0` itself when `start_edge`), skipping `excluded` faces:
/// the brute-force form of [`crate::collision::node_path::sweep_end_pierces_tets`], for
/// [`super::VolumeCutter::step_with_ends`]. Empty for a surface.
pub fn sweep_end_pierces_volume(
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    e0: (Vec3, Vec3),
    e1: (Vec3, Vec3),
    start_edge: bool,
) -> Vec<TetEndPierce> {
    let mut out = Vec::new();
    if let Some(tets) = obj.tets() {
        sweep_end_pierces_tets_brute_force(
            obj.nodes().positions(),
            tets,
            excluded,
            e0,
            e1,
            start_edge,
            &mut out,
        );
    }
    out
}
