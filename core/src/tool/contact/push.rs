//! The push of one edge against a surface (a surface object, or a volume's boundary):
//! nodes displaced along the motion until they lie `margin` ahead of the edge, held while
//! within `reach`, and the spring reaction of the held nodes (the edge's contact force).

use glam::{Mat3, Vec3};

use super::{ContactParameters, EdgeMotion, EdgeState};
use crate::collision::{Aabb, Bvh, ExcludedFeatures, SweptHit, swept_hits};
use crate::mesh::DeformableObject;
use crate::tool::edge::WorldEdge;

/// Scratch of the pushes of one tool against one object, shared by its edges: the hits
/// being pushed out of the sweep, the nodes moved (once per displacement), and how many
/// of those the BVH has been refitted to.
#[derive(Clone, Debug, Default)]
pub(super) struct PushWorkspace {
    /// The hits of the sweep (a surface's probe, then each re-query).
    pub(super) hits: Vec<SweptHit>,
    /// Every node displaced by the current push, once per displacement.
    pub(super) moved: Vec<u32>,
    /// `moved[fitted..]` were displaced since the last refit.
    fitted: usize,
    /// Refit the whole BVH at every push iteration (the behaviour before
    /// [`Bvh::refit_nodes`]; kept for the tests that compare the two).
    pub(super) full_refit: bool,
}

impl PushWorkspace {
    /// The push of one edge: re-projects held nodes, displaces the nodes of hit primitives
    /// (`self.hits`, the sweep's) until out of collision, lets go of nodes out of reach.
    /// Returns (displacements, still in collision); `moved` ends with every node displaced
    /// (once per displacement).
    ///
    /// Before each re-query the BVH is refitted to the nodes displaced since the last refit
    /// ([`Bvh::refit_nodes`]): only they moved since the BVH was fitted (the caller's
    /// precondition, kept by every earlier push), so the boxes are bit for bit a full
    /// refit's and the re-query sees every primitive where it is. `full_refit` refits the
    /// whole BVH instead (the reference).
    pub(super) fn push_edge(
        &mut self,
        state: &mut EdgeState,
        m: &EdgeMotion,
        obj: &mut DeformableObject,
        (bvh, excluded): (&mut Bvh<Aabb>, &ExcludedFeatures),
        params: &ContactParameters,
    ) -> (usize, bool) {
        let dir = state.push_dir;
        self.moved.clear();
        if dir == Vec3::ZERO {
            state.held.clear();
            return (0, !self.hits.is_empty());
        }
        for &n in &state.held {
            if push_node(obj, n, None, &m.e1, dir, params.margin) {
                self.moved.push(n);
            }
        }
        self.fitted = 0;
        let unresolved = self.push_out_of_collision(state, m, obj, (&mut *bvh, excluded), params);
        if self.moved.len() > self.fitted {
            self.refit(bvh, obj);
        }
        let_go_out_of_reach(state, obj, &m.e1, params.reach);
        (self.moved.len(), unresolved)
    }

    /// Displaces the nodes of the hit primitives and re-queries, up to `push_iterations`
    /// times, until the sweep hits nothing; returns whether it is still in collision
    /// (the iteration cap, or nothing could move).
    fn push_out_of_collision(
        &mut self,
        state: &mut EdgeState,
        m: &EdgeMotion,
        obj: &mut DeformableObject,
        (bvh, excluded): (&mut Bvh<Aabb>, &ExcludedFeatures),
        params: &ContactParameters,
    ) -> bool {
        let mut iter = 0;
        while !self.hits.is_empty() {
            if iter == params.push_iterations {
                return true;
            }
            iter += 1;
            let any = self.push_hit_nodes(state, m, obj, params.margin);
            if self.moved.len() > self.fitted {
                self.refit(bvh, obj);
            }
            if !any {
                return true;
            }
            requery(state, m, obj, (&*bvh, excluded), &mut self.hits);
        }
        false
    }

    /// Pushes the nodes of every hit triangle ahead of the edge, holding each one moved;
    /// returns whether any moved.
    fn push_hit_nodes(
        &mut self,
        state: &mut EdgeState,
        m: &EdgeMotion,
        obj: &mut DeformableObject,
        margin: f32,
    ) -> bool {
        let dir = state.push_dir;
        let mut any = false;
        for h in self.hits.iter() {
            let tri = obj.triangles().get(h.primitive() as usize);
            for n in tri {
                if push_node(obj, n, Some(&m.e0), &m.e1, dir, margin) {
                    any = true;
                    self.moved.push(n);
                    if !state.held.contains(&n) {
                        state.held.push(n);
                    }
                }
            }
        }
        any
    }

    /// Refits `bvh` to the nodes moved since the last refit (or whole, under
    /// `full_refit`).
    fn refit(&mut self, bvh: &mut Bvh<Aabb>, obj: &DeformableObject) {
        if self.full_refit {
            bvh.refit(obj.nodes().positions(), obj.triangles(), None);
        } else {
            bvh.refit_nodes(
                &self.moved[self.fitted..],
                obj.nodes().positions(),
                obj.triangles(),
            );
        }
        self.fitted = self.moved.len();
    }
}

/// The hits of `m`'s sweep against `obj`'s triangles, into `hits`.
#[inline]
fn requery(
    state: &mut EdgeState,
    m: &EdgeMotion,
    obj: &DeformableObject,
    (bvh, excluded): (&Bvh<Aabb>, &ExcludedFeatures),
    hits: &mut Vec<SweptHit>,
) {
    swept_hits(
        bvh,
        obj.nodes().positions(),
        obj.triangles(),
        excluded,
        &m.sweep,
        &mut state.query,
        hits,
    );
}

/// Lets go of the held nodes farther than `reach` from edge `e1` (and of any that no
/// longer exists).
fn let_go_out_of_reach(state: &mut EdgeState, obj: &DeformableObject, e1: &WorldEdge, reach: f32) {
    let x = obj.nodes().positions();
    state
        .held
        .retain(|&n| (n as usize) < x.len() && distance_to_segment(e1.a, e1.b, x[n as usize]) <= reach);
}

/// The point of segment `a→b` whose projection along `m` is closest to `x`'s.
pub(super) fn shadow_point(a: Vec3, b: Vec3, m: Vec3, x: Vec3) -> Vec3 {
    let flat = |p: Vec3| p - m * p.dot(m);
    let (fa, fb, fx) = (flat(a), flat(b), flat(x));
    let d = fb - fa;
    let l2 = d.length_squared();
    if l2 < 1e-12 * (a - b).length_squared().max(1e-30) {
        // The edge moves along itself: its leading end.
        return if (b - a).dot(m) > 0.0 { b } else { a };
    }
    let u = ((fx - fa).dot(d) / l2).clamp(0.0, 1.0);
    a.lerp(b, u)
}

/// Distance from `x` to segment `a→b`.
pub(super) fn distance_to_segment(a: Vec3, b: Vec3, x: Vec3) -> f32 {
    let d = b - a;
    let u = ((x - a).dot(d) / d.length_squared().max(1e-30)).clamp(0.0, 1.0);
    (a + d * u).distance(x)
}

/// Displaces node `n` so that it lies `margin` ahead of edge `e` along `m`, unless it
/// lies behind the edge's earlier position `from` (the edge never swept over it: it is
/// tissue the edge is embedded in, not tissue in its way); returns whether it moved.
fn push_node(
    obj: &mut DeformableObject,
    n: u32,
    from: Option<&WorldEdge>,
    e: &WorldEdge,
    m: Vec3,
    margin: f32,
) -> bool {
    if obj.nodes().inv_masses()[n as usize] == 0.0 {
        return false;
    }
    let x = obj.nodes().positions()[n as usize];
    if let Some(f) = from
        && (x - shadow_point(f.a, f.b, m, x)).dot(m) < -margin
    {
        return false;
    }
    let c = shadow_point(e.a, e.b, m, x);
    let behind = (c - x).dot(m) + margin;
    if behind <= 0.0 {
        return false;
    }
    let to = x + m * behind;
    // A tool at absurd (finite) coordinates must not push a node to inf/NaN.
    if !to.is_finite() {
        return false;
    }
    obj.nodes_mut().positions_mut()[n as usize] = to;
    true
}

/// Sum of the spring forces on the held nodes and their tangent stiffness; the force is
/// capped at the material's breaking force (the tissue yields there: it never transmits
/// more), the uncapped magnitude kept in `state.reaction` for the cut decision.
pub(super) fn spring_reaction(state: &mut EdgeState, obj: &DeformableObject) {
    let breaking = obj.material().breaking_force;
    let (f, k) = held_spring_sum(&state.held, obj);
    state.reaction = f.length();
    // Yielding tissue: the force and its stiffness scale down together, so the haptic
    // model F0 + K·dx does not predict more than the cap right away.
    let scale = if state.reaction > breaking && state.reaction > 0.0 {
        breaking / state.reaction
    } else {
        1.0
    };
    state.force = f * scale;
    state.stiffness = k * scale;
}

/// The sum over the `held` nodes' springs of their pull on the held node, and of their
/// tangent stiffness (negated, d force / d node displacement).
fn held_spring_sum(held: &[u32], obj: &DeformableObject) -> (Vec3, Mat3) {
    let csr = obj.topology().node_springs();
    let (mut f, mut k) = (Vec3::ZERO, Mat3::ZERO);
    for &n in held {
        if n as usize >= csr.rows() {
            continue;
        }
        for &s in csr.row(n as usize) {
            if let Some((fs, ks)) = spring_pull(obj, n, s as usize) {
                f += fs;
                k -= ks;
            }
        }
    }
    (f, k)
}

/// Spring `s`'s pull on its end `n` and its tangent stiffness along the spring (`None`
/// for a spring of zero length).
#[inline]
fn spring_pull(obj: &DeformableObject, n: u32, s: usize) -> Option<(Vec3, Mat3)> {
    let (x, springs) = (obj.nodes().positions(), obj.springs());
    let [p, q] = springs.endpoints()[s];
    let other = if p == n { q } else { p };
    let d = x[other as usize] - x[n as usize];
    let l = d.length();
    if l <= 1e-12 {
        return None;
    }
    let u = d / l;
    let (kk, l0, law) = (
        springs.stiffnesses()[s],
        springs.rest_lengths()[s],
        springs.laws()[s],
    );
    let f = u * law.tension(kk, l0, l - l0);
    Some((
        f,
        Mat3::from_cols(u * u.x, u * u.y, u * u.z) * law.tangent(kk, l0, l - l0),
    ))
}
