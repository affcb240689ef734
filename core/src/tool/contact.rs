//! Contact response of one tool against one object: per active edge, cut or push.
//!
//! Each step, every active edge is swept from its pose at t−1 to its pose at t and
//! queried against the object's BVH ([`swept_hits`]). The edge then
//! - **cuts** when its behaviour cuts, the tool allows it (scissors: closing on tissue
//!   between the blades), its motion lies within `allowed_angle` of its cutting
//!   direction, and its contact force has reached the material's `breaking_force` (or it
//!   was already cutting): its hits go to the object's cutter, the nodes it held are let
//!   go, and its contact force is the cutting resistance `breaking_force` against the
//!   motion;
//! - **pushes** otherwise: the nodes of every primitive it hits are displaced along its
//!   motion until they lie `margin` ahead of it (re-queried up to `push_iterations`
//!   times, until it is out of collision); displaced nodes stay held while they are
//!   within `reach` of the edge, and the edge's contact force is the sum of the spring
//!   forces on its held nodes (the reaction of the springs), capped at the breaking
//!   force (the tissue yields there), its stiffness their tangent stiffness.
//!
//! Fixed nodes are never displaced. Volumes go through [`ToolContact::step_volume`]
//! (`contact/volume.rs`): the cut query over the tets, the push over the boundary and
//! the tets an embedded edge sweeps.

use glam::{Mat3, Vec3};

use crate::collision::{Aabb, Bvh, ExcludedFeatures, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits};
use crate::cut::CutHit;
use crate::mesh::DeformableObject;
use crate::tool::model::{Tool, ToolKind, WorldEdge};

mod volume;
use volume::VolumeScratch;

/// Parameters of the contact response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParameters {
    /// Half-angle of the allowed cutting range around the cutting direction (radians);
    /// default 45°.
    pub allowed_angle: f32,
    /// How far ahead of a pushing edge displaced nodes are put (mesh units); default
    /// 0.1 % of the mean edge length ([`Self::for_object`]).
    pub margin: f32,
    /// A held node farther than this from its edge is let go (mesh units); default 75 %
    /// of the mean edge length.
    pub reach: f32,
    /// Re-queries per push until out of collision; default 6.
    pub push_iterations: usize,
}

impl Default for ContactParameters {
    fn default() -> Self {
        Self {
            allowed_angle: std::f32::consts::FRAC_PI_4,
            margin: 1e-3,
            reach: 0.05,
            push_iterations: 6,
        }
    }
}

impl ContactParameters {
    /// Defaults scaled to the mean rest edge length of `obj`.
    pub fn for_object(obj: &DeformableObject) -> Self {
        let r = obj.nodes().rest_positions();
        let e = obj.topology().edges();
        let mean = e
            .iter()
            .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length())
            .sum::<f32>()
            / e.len().max(1) as f32;
        let mean = if mean > 0.0 && mean.is_finite() { mean } else { 1.0 };
        Self {
            margin: 1e-3 * mean,
            reach: 0.75 * mean,
            ..Self::default()
        }
    }
}

/// What an active edge is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EdgeMode {
    /// Not in contact.
    #[default]
    Free,
    /// Pushing (holding displaced nodes).
    Push,
    /// Cutting.
    Cut,
}

#[derive(Clone, Debug, Default)]
struct EdgeState {
    mode: EdgeMode,
    held: Vec<u32>,
    push_dir: Vec3,
    force: Vec3,
    /// Magnitude of the spring reaction before the cap at the breaking force.
    reaction: f32,
    stiffness: Mat3,
    query: SweptQueryWorkspace,
}

/// What one [`ToolContact::step`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ContactStep {
    /// Edges cutting this step.
    pub cutting_edges: usize,
    /// Edges pushing this step.
    pub pushing_edges: usize,
    /// Node displacements applied by pushes.
    pub displaced: usize,
    /// Hits handed to the cutter.
    pub cut_hits: usize,
    /// Push iterations that ended still in collision (a fixed node in the way, or the
    /// iteration cap).
    pub unresolved: usize,
}

/// The contact state of one tool against one object (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct ToolContact {
    edges: Vec<EdgeState>,
    hits: Vec<SweptHit>,
    moved: Vec<u32>,
    volume: VolumeScratch,
    /// Refit the whole BVH at every push iteration (the behaviour before
    /// [`Bvh::refit_nodes`]; kept for the tests that compare the two).
    full_refit: bool,
}

impl ToolContact {
    /// No contact yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A contact that refits the whole BVH at every push iteration, the reference that
    /// the per-node refit must reproduce bit for bit.
    #[cfg(test)]
    pub(crate) fn with_full_refit() -> Self {
        Self {
            full_refit: true,
            ..Self::default()
        }
    }

    /// Mode of active edge `i` after the last step.
    pub fn mode(&self, i: usize) -> EdgeMode {
        self.edges.get(i).map_or(EdgeMode::Free, |e| e.mode)
    }
    /// Nodes held by active edge `i`.
    pub fn held(&self, i: usize) -> &[u32] {
        self.edges.get(i).map_or(&[], |e| &e.held)
    }
    /// Contact force of active edge `i` (what the tissue exerts on it).
    pub fn edge_force(&self, i: usize) -> Vec3 {
        self.edges.get(i).map_or(Vec3::ZERO, |e| e.force)
    }
    /// Contact stiffness of active edge `i` (d force / d edge displacement; zero while
    /// cutting or free).
    pub fn edge_stiffness(&self, i: usize) -> Mat3 {
        self.edges.get(i).map_or(Mat3::ZERO, |e| e.stiffness)
    }

    /// The sum of the contact forces and stiffnesses of the edges in contact, how many
    /// edges are in contact, and whether any cuts (to average over several objects).
    pub fn contact_sum(&self) -> (Vec3, Mat3, usize, bool) {
        let (mut f, mut k, mut n, mut cutting) = (Vec3::ZERO, Mat3::ZERO, 0, false);
        for e in &self.edges {
            if e.mode != EdgeMode::Free {
                n += 1;
                f += e.force;
                k += e.stiffness;
                cutting |= e.mode == EdgeMode::Cut;
            }
        }
        (f, k, n, cutting)
    }

    /// The average of the contact forces of the edges in contact and of their contact
    /// stiffnesses (the paper's single resultant force), and whether any edge cuts;
    /// `None` when no edge touches.
    pub fn averaged(&self) -> Option<(Vec3, Mat3, bool)> {
        let (f, k, n, cutting) = self.contact_sum();
        (n > 0).then(|| (f / n as f32, k * (1.0 / n as f32), cutting))
    }

    /// Lets go of everything (the tool was withdrawn).
    pub fn release(&mut self) {
        for e in &mut self.edges {
            e.mode = EdgeMode::Free;
            e.held.clear();
            e.force = Vec3::ZERO;
            e.reaction = 0.0;
            e.stiffness = Mat3::ZERO;
        }
    }

    /// One step of `tool` (its edges at t−1 and t) against `obj`: pushes, and appends
    /// the hits to cut (with the swept-surface normal of each) to `cut_hits` and
    /// `normals`. `bvh` holds `obj`'s triangles, fitted to `obj`'s current positions
    /// (a refit after anything else moved its nodes), and is refitted after pushes to the
    /// nodes they moved ([`Bvh::refit_nodes`]).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        tool: &Tool,
        obj: &mut DeformableObject,
        bvh: &mut Bvh<Aabb>,
        excluded: &ExcludedFeatures,
        params: &ContactParameters,
        cut_hits: &mut Vec<CutHit>,
        normals: &mut Vec<Vec3>,
    ) -> ContactStep {
        let (prev, cur) = (tool.previous_edges(), tool.current_edges());
        self.edges.resize_with(cur.len(), EdgeState::default);
        let mut out = ContactStep::default();
        let breaking = obj.material().breaking_force;
        let cos_allowed = params.allowed_angle.cos();
        // A loop's wire is one cutting wire: once one edge may cut, every edge does, or
        // the edges still pushing pass through the tissue at the wire nodes (a pushed
        // node behind an edge's earlier position is not pushed) and leave it uncut.
        let together = matches!(tool.kind(), ToolKind::Loop(_))
            && self
                .edges
                .iter()
                .any(|e| e.mode == EdgeMode::Cut || e.reaction >= breaking);
        // The wire closes as a whole (the sum over its edges of their motion along their
        // cutting directions is positive): its edges' own motions are not each within
        // `allowed_angle` of inwards. Under the tissue's load a wire edge drifts
        // sideways, or backs off by a hair, while its neighbours advance (the
        // loop tilted 3°: midpoint motions 2e-5–3e-4 at 50°–130° from inwards); judged
        // alone it would drop back to pushing, and a pushing edge passes through the
        // tissue behind its earlier position uncut (`push_node`), leaving a bridge.
        let closing = together
            && cur
                .iter()
                .zip(prev)
                .map(|(e1, e0)| (e1.midpoint() - e0.midpoint()).dot(e1.cut_direction))
                .sum::<f32>()
                > 0.0;
        for i in 0..cur.len() {
            let (e0, e1) = (prev[i], cur[i]);
            let sweep = SweptEdge::new(e0.a, e0.b, e1.a, e1.b);
            let state = &mut self.edges[i];
            swept_hits(
                bvh,
                obj.nodes().positions(),
                obj.triangles(),
                excluded,
                &sweep,
                &mut state.query,
                &mut self.hits,
            );
            let motion = e1.midpoint() - e0.midpoint();
            let dir = motion.normalize_or_zero();
            let along = dir != Vec3::ZERO && dir.dot(e1.cut_direction) >= cos_allowed;
            // Once a closing loop cuts, each of its edges cuts whichever way the wire's
            // dynamics move it (see `closing`).
            let along = along || (closing && dir != Vec3::ZERO);
            let gate =
                e1.behaviour.cuts() && e1.may_cut && along && cut_gate(tool, i, obj, &self.hits, state);
            let strong = together || state.mode == EdgeMode::Cut || state.reaction >= breaking;
            let paused = state.mode == EdgeMode::Cut && dir == Vec3::ZERO;
            if (gate && strong || paused) && !self.hits.is_empty() {
                let starts = state.mode != EdgeMode::Cut;
                state.mode = EdgeMode::Cut;
                state.held.clear();
                if dir != Vec3::ZERO {
                    state.force = -dir * breaking;
                }
                state.stiffness = Mat3::ZERO;
                let n = sweep_normal(&e0, &e1);
                cut_hits.extend(self.hits.iter().map(CutHit::from));
                normals.extend(std::iter::repeat_n(n, self.hits.len()));
                // Where the cut curve begins or ends inside a face the edge does not
                // pierce at t: its end nodes' paths, and its position at t−1
                // if it starts cutting now.
                let mut ends = Vec::new();
                crate::collision::node_path::sweep_end_pierces(
                    bvh,
                    obj.nodes().positions(),
                    obj.triangles(),
                    crate::collision::node_path::SweepBoundary {
                        e0: (e0.a, e0.b),
                        e1: (e1.a, e1.b),
                        start_edge: starts,
                    },
                    &mut Vec::new(),
                    &mut ends,
                );
                ends.retain(|p| {
                    !self
                        .hits
                        .iter()
                        .any(|h| matches!(h, SweptHit::Face { primitive, .. } if *primitive == p.triangle))
                });
                cut_hits.extend(ends.iter().map(CutHit::from));
                normals.extend(std::iter::repeat_n(Vec3::ZERO, ends.len()));
                if starts {
                    let before = cut_hits.len();
                    start_bridges(bvh, obj, excluded, e0.a, e0.b, cut_hits);
                    normals.extend(std::iter::repeat_n(Vec3::ZERO, cut_hits.len() - before));
                }
                out.cutting_edges += 1;
                out.cut_hits += self.hits.len();
                continue;
            }
            if gate && strong && !state.held.is_empty() {
                // Ready to cut but the held tissue lies just ahead: stop pushing it so
                // the edge reaches it (and cuts it) next step.
                spring_reaction(state, obj);
                state.mode = EdgeMode::Push;
                out.pushing_edges += 1;
                continue;
            }
            if dir != Vec3::ZERO {
                state.push_dir = dir;
            }
            let (displaced, unresolved) = push_edge(
                state,
                &e0,
                &e1,
                obj,
                bvh,
                excluded,
                params,
                &mut self.hits,
                &mut self.moved,
                self.full_refit,
            );
            out.displaced += displaced;
            out.unresolved += unresolved as usize;
            spring_reaction(state, obj);
            state.mode = if state.held.is_empty() {
                EdgeMode::Free
            } else {
                out.pushing_edges += 1;
                EdgeMode::Push
            };
        }
        out
    }
}

/// Where an edge that starts cutting this step already passes through the tissue at t−1
/// (it was pushing and the tissue bulged past it): consecutive pierce points of the edge
/// at t−1 in two triangles that share an edge are joined across that edge, at its point
/// closest to the active edge (an edge crossing at s = 0). Without it the tissue between
/// them stays uncut: the sweep from t−1 on begins at those pierce points (seen with the
/// loop tilted 3° through `incise run`: a bridge at the middle of most wire edges).
/// Consecutive pierce points in triangles that do not share an edge are joined by a walk
/// over the surface between them ([`bridge_walk`]; the loop round the liver's lobe tip:
/// its first cutting edge pierced two triangles 1.4 mm apart at t−1, and the slit kept a
/// bridge there).
fn start_bridges(
    bvh: &Bvh<Aabb>,
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    a0: Vec3,
    b0: Vec3,
    out: &mut Vec<CutHit>,
) {
    let (x, tris) = (obj.nodes().positions(), obj.triangles());
    if !(a0.is_finite() && b0.is_finite()) || a0 == b0 {
        return;
    }
    let mut candidates = Vec::new();
    bvh.query_aabb(a0.min(b0), a0.max(b0), &mut candidates);
    let mut pierced: Vec<(f32, usize)> = candidates
        .iter()
        .map(|&s| s as usize)
        .filter(|&s| tris.is_alive(s))
        .filter_map(|s| {
            let t = tris.get(s).map(|n| x[n as usize]);
            crate::collision::segment_vs_triangle(a0, b0, t).map(|h| (h.u, s))
        })
        .collect();
    pierced.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
    for w in pierced.windows(2) {
        let (s, r) = (w[0].1, w[1].1);
        let (ns, nr) = (tris.get(s), tris.get(r));
        // The edges the two triangles share: (local edge in `s`, local edge in `r`).
        let shared: Vec<(usize, usize)> = (0..3)
            .filter_map(|k| local_edge(nr, ns[k], ns[(k + 1) % 3]).map(|j| (k, j)))
            .collect();
        if shared.is_empty() {
            let at = |u: f32| a0 + (b0 - a0) * u;
            bridge_walk(obj, excluded, (s, at(w[0].0)), (r, at(w[1].0)), out);
            continue;
        }
        for (k, j) in shared {
            let (p, q) = (ns[k], ns[(k + 1) % 3]);
            let t = closest_parameter(x[p as usize], x[q as usize], a0, b0);
            if t > 0.0 && t < 1.0 {
                push_crossing_pair(out, (s, k, ns), (r, j, nr), t);
            }
        }
    }
}

/// The local edge of triangle `tri` joining nodes `p` and `q` (either direction).
fn local_edge(tri: [u32; 3], p: u32, q: u32) -> Option<usize> {
    (0..3).find(|&j| {
        let (u, v) = (tri[j], tri[(j + 1) % 3]);
        (u == p && v == q) || (u == q && v == p)
    })
}

/// Pushes the crossing at parameter `t` of local edge `k` of triangle `s` (nodes `ns`),
/// at s = 0, and the same point on local edge `j` of the triangle `r` across it.
fn push_crossing_pair(
    out: &mut Vec<CutHit>,
    (s, k, ns): (usize, usize, [u32; 3]),
    (r, j, nr): (usize, usize, [u32; 3]),
    t: f32,
) {
    out.push(CutHit::Edge {
        triangle: s,
        local_edge: k as u8,
        t,
        s: 0.0,
    });
    out.push(CutHit::Edge {
        triangle: r,
        local_edge: j as u8,
        t: if nr[j] == ns[k] { t } else { 1.0 - t },
        s: 0.0,
    });
}

/// Most triangles [`bridge_walk`] crosses before it gives up.
const BRIDGE_WALK_STEPS: usize = 16;

/// Joins the point `ps` in triangle `s` to the point `pr` in triangle `r` (not adjacent)
/// across the mesh edges between them: the walk follows the plane through both points that
/// holds the mean normal of the two triangles, from triangle to triangle across the edge
/// that plane leaves each one by, towards `pr`, and pushes a crossing (at s = 0) of every
/// edge it crosses, on both of that edge's triangles. It pushes nothing when it does not
/// reach `r` within [`BRIDGE_WALK_STEPS`] triangles, meets a boundary or non-manifold edge
/// or an excluded one (inside a temporary group), or turns back.
fn bridge_walk(
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    (s, ps): (usize, Vec3),
    (r, pr): (usize, Vec3),
    out: &mut Vec<CutHit>,
) {
    let (x, tris, topo) = (obj.nodes().positions(), obj.triangles(), obj.topology());
    let normal = |t: usize| {
        let n = tris.get(t).map(|i| x[i as usize]);
        (n[1] - n[0]).cross(n[2] - n[0]).normalize_or_zero()
    };
    let d = pr - ps;
    let m = d.cross(normal(s) + normal(r)).normalize_or_zero();
    if m == Vec3::ZERO || d.length_squared() == 0.0 {
        return;
    }
    let side = |i: u32| m.dot(x[i as usize] - ps);
    let mut crossings = Vec::new();
    let (mut cur, mut entry, mut progress) = (s, None::<[u32; 2]>, 0.0f32);
    for _ in 0..BRIDGE_WALK_STEPS {
        if cur == r {
            out.extend(crossings);
            return;
        }
        let n = tris.get(cur);
        // The edge the plane leaves `cur` by: its ends on opposite sides, not the one it
        // came in by, the crossing furthest along `ps→pr`.
        let exit = (0..3)
            .filter_map(|k| {
                let (p, q) = (n[k], n[(k + 1) % 3]);
                if entry.is_some_and(|e| e == [p.min(q), p.max(q)]) {
                    return None;
                }
                let (fp, fq) = (side(p), side(q));
                if (fp >= 0.0) == (fq >= 0.0) {
                    return None;
                }
                let t = (fp / (fp - fq)).clamp(1e-3, 1.0 - 1e-3);
                let c = x[p as usize] + (x[q as usize] - x[p as usize]) * t;
                Some((k, t, d.dot(c - ps)))
            })
            .max_by(|a, b| a.2.total_cmp(&b.2));
        let Some((k, t, along)) = exit else { return };
        if along < progress || excluded.mask(cur as u32) & ExcludedFeatures::edge_bit(k) != 0 {
            return;
        }
        progress = along;
        let (p, q) = (n[k], n[(k + 1) % 3]);
        let Some(e) = topo.edge_id(p, q) else { return };
        let row = topo.edge_elements().row(e);
        let [a, b] = row else { return };
        let next = if *a as usize == cur { *b } else { *a } as usize;
        if !tris.is_alive(next) {
            return;
        }
        let nn = tris.get(next);
        let Some(j) = local_edge(nn, p, q) else { return };
        if excluded.mask(next as u32) & ExcludedFeatures::edge_bit(j) != 0 {
            return;
        }
        push_crossing_pair(&mut crossings, (cur, k, n), (next, j, nn), t);
        entry = Some([p.min(q), p.max(q)]);
        cur = next;
    }
}

/// Parameter along `p→q` of its point closest to the line through `a` and `b` (NaN when
/// they are parallel).
fn closest_parameter(p: Vec3, q: Vec3, a: Vec3, b: Vec3) -> f32 {
    let (d1, d2, r) = (q - p, b - a, p - a);
    let (aa, bb, cc, ee, ff) = (d1.dot(d1), d1.dot(d2), d1.dot(r), d2.dot(d2), d2.dot(r));
    let den = aa * ee - bb * bb;
    if den <= 1e-12 * aa * ee {
        return f32::NAN;
    }
    (bb * ff - cc * ee) / den
}

/// Normal of the surface an edge swept between two instants.
fn sweep_normal(e0: &WorldEdge, e1: &WorldEdge) -> Vec3 {
    ((e0.b - e0.a) + (e1.b - e1.a))
        .cross((e1.a - e0.a) + (e1.b - e0.b))
        .normalize_or_zero()
}

/// Tool-specific condition for cutting: scissors cut only on tissue between the blades
/// (straddling), or once the blades meet (pinching).
fn cut_gate(tool: &Tool, edge: usize, obj: &DeformableObject, hits: &[SweptHit], state: &EdgeState) -> bool {
    let ToolKind::Scissors(s) = tool.kind() else {
        return true;
    };
    let Some(pose) = tool.pose() else { return false };
    if edge != 0 {
        return false;
    }
    if pose.jaw <= s.jaw_meet {
        return true;
    }
    let inv = pose.orientation.inverse();
    let x = obj.nodes().positions();
    let between = |n: u32| s.local_between(inv * (x[n as usize] - pose.position), pose.jaw);
    state.held.iter().any(|&n| between(n))
        || hits.iter().any(|h| {
            obj.triangles()
                .get(h.primitive() as usize)
                .iter()
                .any(|&n| between(n))
        })
}

/// The point of segment `a→b` whose projection along `m` is closest to `x`'s.
fn shadow_point(a: Vec3, b: Vec3, m: Vec3, x: Vec3) -> Vec3 {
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

fn distance_to_segment(a: Vec3, b: Vec3, x: Vec3) -> f32 {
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

/// The push of one edge: re-projects held nodes, displaces the nodes of hit primitives
/// until out of collision, lets go of nodes out of reach. Returns (displacements,
/// still in collision); `moved` ends with every node displaced (once per displacement).
///
/// Before each re-query the BVH is refitted to the nodes displaced since the last refit
/// ([`Bvh::refit_nodes`]): only they moved since the BVH was fitted (the caller's
/// precondition, kept by every earlier push), so the boxes are bit for bit a full
/// refit's and the re-query sees every primitive where it is. `full_refit` refits the
/// whole BVH instead (the reference).
#[allow(clippy::too_many_arguments)]
fn push_edge(
    state: &mut EdgeState,
    e0: &WorldEdge,
    e1: &WorldEdge,
    obj: &mut DeformableObject,
    bvh: &mut Bvh<Aabb>,
    excluded: &ExcludedFeatures,
    params: &ContactParameters,
    hits: &mut Vec<SweptHit>,
    moved: &mut Vec<u32>,
    full_refit: bool,
) -> (usize, bool) {
    let m = state.push_dir;
    let mut displaced = 0;
    moved.clear();
    if m == Vec3::ZERO {
        state.held.clear();
        return (0, !hits.is_empty());
    }
    for &n in &state.held {
        if push_node(obj, n, None, e1, m, params.margin) {
            moved.push(n);
        }
    }
    let sweep = SweptEdge::new(e0.a, e0.b, e1.a, e1.b);
    // `moved[fitted..]` were displaced since the last refit.
    let mut fitted = 0;
    let refit = |bvh: &mut Bvh<Aabb>, obj: &DeformableObject, moved: &[u32], fitted: &mut usize| {
        if full_refit {
            bvh.refit(obj.nodes().positions(), obj.triangles(), None);
        } else {
            bvh.refit_nodes(&moved[*fitted..], obj.nodes().positions(), obj.triangles());
        }
        *fitted = moved.len();
    };
    let mut unresolved = false;
    let mut iter = 0;
    while !hits.is_empty() {
        if iter == params.push_iterations {
            unresolved = true;
            break;
        }
        iter += 1;
        let mut any = false;
        for h in hits.iter() {
            let tri = obj.triangles().get(h.primitive() as usize);
            for n in tri {
                if push_node(obj, n, Some(e0), e1, m, params.margin) {
                    any = true;
                    moved.push(n);
                    if !state.held.contains(&n) {
                        state.held.push(n);
                    }
                }
            }
        }
        if moved.len() > fitted {
            refit(bvh, obj, moved, &mut fitted);
        }
        if !any {
            unresolved = true;
            break;
        }
        swept_hits(
            bvh,
            obj.nodes().positions(),
            obj.triangles(),
            excluded,
            &sweep,
            &mut state.query,
            hits,
        );
    }
    if moved.len() > fitted {
        refit(bvh, obj, moved, &mut fitted);
    }
    displaced += moved.len();
    let x = obj.nodes().positions();
    state.held.retain(|&n| {
        (n as usize) < x.len() && distance_to_segment(e1.a, e1.b, x[n as usize]) <= params.reach
    });
    (displaced, unresolved)
}

/// Sum of the spring forces on the held nodes and their tangent stiffness; the force is
/// capped at the material's breaking force (the tissue yields there: it never transmits
/// more), the uncapped magnitude kept in `state.reaction` for the cut decision.
fn spring_reaction(state: &mut EdgeState, obj: &DeformableObject) {
    let breaking = obj.material().breaking_force;
    let x = obj.nodes().positions();
    let springs = obj.springs();
    let csr = obj.topology().node_springs();
    let (mut f, mut k) = (Vec3::ZERO, Mat3::ZERO);
    for &n in &state.held {
        if n as usize >= csr.rows() {
            continue;
        }
        for &s in csr.row(n as usize) {
            let s = s as usize;
            let [p, q] = springs.endpoints()[s];
            let other = if p == n { q } else { p };
            let d = x[other as usize] - x[n as usize];
            let l = d.length();
            if l <= 1e-12 {
                continue;
            }
            let u = d / l;
            let (kk, l0, law) = (
                springs.stiffnesses()[s],
                springs.rest_lengths()[s],
                springs.laws()[s],
            );
            f += u * law.tension(kk, l0, l - l0);
            k -= Mat3::from_cols(u * u.x, u * u.y, u * u.z) * law.tangent(kk, l0, l - l0);
        }
    }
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

#[cfg(test)]
mod refit_tests;

#[cfg(test)]
mod bridge_tests;
