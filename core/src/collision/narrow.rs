//! Narrow phase: exact tests of one primitive feature against an active edge.
//!
//! Two tests, both computed in f64 from signed volumes (Plücker-style line tests), so a
//! line passing exactly through an edge shared by two triangles is never lost between them:
//! - [`edge_vs_swept`]: a primitive edge `p→q` against the surface swept by an active edge
//!   between two samples (the bilinear patch `a0, b0, b1, a1`).
//! - [`segment_vs_triangle`]: the active edge `a→b` at time t against a primitive face.
//!
//! # The swept surface
//! The patch `P(u, s) = (1−s)·((1−u)·a0 + u·b0) + s·((1−u)·a1 + u·b1)` is split into the two
//! triangles `T0 = (a0, b0, b1)` (the half `s ≤ u` of the parameter square) and
//! `T1 = (a0, b1, a1)` (the half `s > u`). Each triangle is the image of its half of the
//! parameter square under the affine map through its three corners, so the reported `u, s`
//! are exact patch parameters for a planar patch and the triangles' affine parameters
//! otherwise (both agree on the patch boundary and on the diagonal `u = s`).
//!
//! # Hard cases (documented outcomes)
//! - **Through a vertex / along an edge of the patch**: the outer boundary of the patch is
//!   closed (a hit exactly on it is reported). The diagonal is half-open: a hit exactly on
//!   it belongs to `T0` only, so it is reported once.
//! - **Direction independence**: `edge_vs_swept(p, q, ..)` and `edge_vs_swept(q, p, ..)`
//!   compute on the same canonical (lexicographically ordered) endpoints, so every primitive
//!   sharing an edge sees the same crossing, bit for bit (`t` mirrored to `1 − t`).
//! - **Primitive vertex on the surface**: the primitive edge's parameter interval is closed,
//!   so a crossing at `t = 0` or `t = 1` is reported by every edge incident to that vertex
//!   (the cutting code snaps it to the vertex).
//! - **Coplanar motion**: a primitive edge lying in the plane of a swept triangle is reported
//!   as no crossing (its endpoints have zero signed volume); the active edge at t still
//!   pierces the faces it passes through.
//! - **Zero sweep** (tool at rest): the patch degenerates to a segment with zero area, so no
//!   edge crossings; [`segment_vs_triangle`] still reports pierced faces.
//! - **Huge jumps**: no iteration and no tolerance, so the cost and the answer do not depend
//!   on the length of the sweep.
//! - Faces are closed: an active edge passing exactly through a primitive edge or vertex
//!   pierces every face containing it (each reports it; barycentrics exactly 0 there).

use glam::{DVec3, Vec3};

/// An active edge's motion between two samples: segment a0–b0 at t−1, a1–b1 at t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweptEdge {
    /// Start of the edge at t−1.
    pub a0: Vec3,
    /// End of the edge at t−1.
    pub b0: Vec3,
    /// Start of the edge at t.
    pub a1: Vec3,
    /// End of the edge at t.
    pub b1: Vec3,
}

impl SweptEdge {
    /// The sweep of an edge `a→b` that did not move (a zero sweep).
    pub fn at_rest(a: Vec3, b: Vec3) -> Self {
        Self {
            a0: a,
            b0: b,
            a1: a,
            b1: b,
        }
    }

    /// The sweep from segment `a0–b0` to `a1–b1`.
    pub fn new(a0: Vec3, b0: Vec3, a1: Vec3, b1: Vec3) -> Self {
        Self { a0, b0, a1, b1 }
    }

    /// Axis-aligned bounds `(min, max)` of the swept surface.
    pub fn aabb(&self) -> (Vec3, Vec3) {
        let min = self.a0.min(self.b0).min(self.a1.min(self.b1));
        let max = self.a0.max(self.b0).max(self.a1.max(self.b1));
        (min, max)
    }

    /// The patch point at parameters `(u, s)` (bilinear interpolation).
    pub fn point_at(&self, u: f32, s: f32) -> Vec3 {
        let p0 = self.a0.lerp(self.b0, u);
        let p1 = self.a1.lerp(self.b1, u);
        p0.lerp(p1, s)
    }

    /// The two triangles the patch is split into: `(a0, b0, b1)` and `(a0, b1, a1)`.
    pub fn triangles(&self) -> [[Vec3; 3]; 2] {
        [[self.a0, self.b0, self.b1], [self.a0, self.b1, self.a1]]
    }

    /// Whether every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.a0.is_finite() && self.b0.is_finite() && self.a1.is_finite() && self.b1.is_finite()
    }
}

/// Where a primitive edge p→q crossed the swept surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeCrossing {
    /// Parameter along p→q, in `[0, 1]`.
    pub t: f32,
    /// Parameter along the active edge a→b, in `[0, 1]`.
    pub u: f32,
    /// Time within the sample, 0 at t−1, 1 at t.
    pub s: f32,
    /// The crossing point on the primitive edge, `p + t·(q − p)`.
    pub point: Vec3,
}

/// Where the active edge a→b (at time t) pierced triangle (x, y, z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FacePierce {
    /// Parameter along a→b, in `[0, 1]`.
    pub u: f32,
    /// Barycentric coordinates of the point in the triangle (sum 1, each in `[0, 1]`).
    pub bary: [f32; 3],
    /// The pierce point, `Σ bary[i]·tri[i]`.
    pub point: Vec3,
}

/// A hit of one active edge's sweep against a primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SweptHit {
    /// A primitive edge crossed the swept surface. `local_edge` uses TRI_EDGES / TET_EDGES numbering.
    Edge {
        /// Element slot.
        primitive: u32,
        /// Local edge id.
        local_edge: u8,
        /// Where it crossed.
        crossing: EdgeCrossing,
    },
    /// The active edge at t pierced a primitive face (TET_FACES numbering; 0 for a triangle).
    Face {
        /// Element slot.
        primitive: u32,
        /// Local face id.
        local_face: u8,
        /// Where it pierced.
        pierce: FacePierce,
    },
}

impl SweptHit {
    /// The element slot hit.
    pub fn primitive(&self) -> u32 {
        match self {
            Self::Edge { primitive, .. } | Self::Face { primitive, .. } => *primitive,
        }
    }
}

#[inline]
pub(crate) fn d(v: Vec3) -> DVec3 {
    v.as_dvec3()
}

/// Total order on points (lexicographic on x, y, z with `f32::total_cmp`).
#[inline]
pub(crate) fn less(a: Vec3, b: Vec3) -> bool {
    a.x.total_cmp(&b.x)
        .then(a.y.total_cmp(&b.y))
        .then(a.z.total_cmp(&b.z))
        .is_lt()
}

/// The order of `b` against `a` under [`less`], as a sign: negative when `less(b, a)`,
/// positive when `less(a, b)`, zero when neither. Each coordinate is mapped as
/// `f32::total_cmp` maps it (to a signed integer of the same order), and the three
/// comparisons are weighted 4, 2, 1: the first one that differs outweighs the others.
#[inline]
pub(crate) fn order_sign(a: Vec3, b: Vec3) -> i32 {
    let k = |f: f32| {
        let b = f.to_bits() as i32;
        b ^ ((((b >> 31) as u32) >> 1) as i32)
    };
    let c = |x: f32, y: f32| (k(y) > k(x)) as i32 - (k(y) < k(x)) as i32;
    4 * c(a.x, b.x) + 2 * c(a.y, b.y) + c(a.z, b.z)
}

/// Signed volume `((x − p) × (y − p)) · (q − p)`: the side of line p→q that edge x→y passes.
#[inline]
pub(crate) fn orient(p: DVec3, q: DVec3, x: DVec3, y: DVec3) -> f64 {
    (x - p).cross(y - p).dot(q - p)
}

/// [`orient`] computed on the canonically ordered pair, so that swapping `x` and `y` negates
/// the value exactly (neighbouring triangles see their shared edge with opposite signs).
#[inline]
fn edge_orient(p: DVec3, q: DVec3, x: Vec3, y: Vec3) -> f64 {
    if less(y, x) {
        -orient(p, q, d(y), d(x))
    } else {
        orient(p, q, d(x), d(y))
    }
}

/// Whether the three values share a sign; zeros match either sign, not all may be zero.
#[inline]
fn same_sign(w: [f64; 3]) -> bool {
    let pos = w.iter().any(|&x| x > 0.0);
    let neg = w.iter().any(|&x| x < 0.0);
    pos != neg
}

/// Whether `a` and `b` have strictly opposite signs (then no three weights holding both
/// share a sign: [`line_bary`] is `None`).
#[inline]
fn opposite(a: f64, b: f64) -> bool {
    (a > 0.0 && b < 0.0) || (a < 0.0 && b > 0.0)
}

/// Line p→q against triangle (x, y, z) given its three edge orientations
/// `[w_x, w_y, w_z]` (`w_x` from the edge opposite x): the barycentrics, if inside.
#[inline]
pub(crate) fn line_bary(w: [f64; 3]) -> Option<[f64; 3]> {
    if !same_sign(w) {
        return None;
    }
    let sum = w[0] + w[1] + w[2];
    if sum == 0.0 || !sum.is_finite() {
        return None;
    }
    Some([w[0] / sum, w[1] / sum, w[2] / sum])
}

/// Parameter where segment p→q crosses the plane of (x, y, z), if it does (closed at both
/// ends; `None` when the segment lies in the plane or the triangle is degenerate).
#[inline]
pub(crate) fn segment_plane(p: DVec3, q: DVec3, tri: [DVec3; 3]) -> Option<f64> {
    segment_plane_normal(p, q, tri[0], (tri[1] - tri[0]).cross(tri[2] - tri[0]))
}

/// [`segment_plane`] against the plane through `a` with normal `n = (b − a) × (c − a)`
/// of a triangle `(a, b, c)`: each end's side is the signed volume `n · (x − a)`.
#[inline]
fn segment_plane_normal(p: DVec3, q: DVec3, a: DVec3, n: DVec3) -> Option<f64> {
    let vp = n.dot(p - a);
    let vq = n.dot(q - a);
    if (vp > 0.0 && vq > 0.0) || (vp < 0.0 && vq < 0.0) || (vp == 0.0 && vq == 0.0) {
        return None;
    }
    let t = vp / (vp - vq);
    t.is_finite().then_some(t.clamp(0.0, 1.0))
}

/// Where the primitive edge `p→q` crosses the surface swept by `sweep` (see the module docs
/// for the patch split and the documented hard cases).
///
/// # Examples
/// ```
/// use incise_core::collision::{SweptEdge, edge_vs_swept};
/// use incise_core::glam::Vec3;
/// // A vertical blade edge moving along +x through a horizontal edge along y.
/// let sweep = SweptEdge::new(
///     Vec3::new(-1.0, 0.0, 1.0), Vec3::new(-1.0, 0.0, -1.0),
///     Vec3::new(1.0, 0.0, 1.0), Vec3::new(1.0, 0.0, -1.0),
/// );
/// let hit = edge_vs_swept(Vec3::new(0.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0), &sweep).unwrap();
/// assert!((hit.t - 0.5).abs() < 1e-6 && (hit.u - 0.5).abs() < 1e-6 && (hit.s - 0.5).abs() < 1e-6);
/// ```
pub fn edge_vs_swept(p: Vec3, q: Vec3, sweep: &SweptEdge) -> Option<EdgeCrossing> {
    let swapped = less(q, p);
    let (cp, cq) = if swapped { (q, p) } else { (p, q) };
    let (t, u, s) = edge_vs_swept_canonical(cp, cq, sweep)?;
    let point = d(cp).lerp(d(cq), t).as_vec3();
    let t = if swapped { 1.0 - t } else { t };
    Some(EdgeCrossing {
        t: t as f32,
        u: u as f32,
        s: s as f32,
        point,
    })
}

/// The sweep's five quad edges (four sides and the diagonal) in f64, each as its
/// canonically ordered endpoint pair and the sign that restores its direction, and the two
/// triangles of the split: what [`edge_vs_swept`] computes per call, prepared once per query.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SweepPairs {
    /// `(a0,b0), (b0,b1), (b1,a0), (b1,a1), (a1,a0)`: `(first, second, sign)`.
    pairs: [(DVec3, DVec3, f64); 5],
    t0: [DVec3; 3],
    t1: [DVec3; 3],
    /// `(t[1] − t[0]) × (t[2] − t[0])` of `t0` and `t1` (the normals [`segment_plane`] would compute).
    n0: DVec3,
    n1: DVec3,
}

impl SweepPairs {
    pub(crate) fn new(sw: &SweptEdge) -> Self {
        let pair = |x: Vec3, y: Vec3| {
            if less(y, x) {
                (d(y), d(x), -1.0)
            } else {
                (d(x), d(y), 1.0)
            }
        };
        let t0 = [d(sw.a0), d(sw.b0), d(sw.b1)];
        let t1 = [d(sw.a0), d(sw.b1), d(sw.a1)];
        let normal = |t: [DVec3; 3]| (t[1] - t[0]).cross(t[2] - t[0]);
        Self {
            pairs: [
                pair(sw.a0, sw.b0),
                pair(sw.b0, sw.b1),
                pair(sw.b1, sw.a0),
                pair(sw.b1, sw.a1),
                pair(sw.a1, sw.a0),
            ],
            t0,
            t1,
            n0: normal(t0),
            n1: normal(t1),
        }
    }

    /// [`edge_orient`] of quad edge `k`, bit for bit (a sign of −1 negates exactly).
    #[inline]
    fn orient(&self, k: usize, p: DVec3, q: DVec3) -> f64 {
        let (x, y, sign) = self.pairs[k];
        sign * orient(p, q, x, y)
    }
}

/// [`edge_vs_swept`] on canonically ordered endpoints: `(t, u, s)` in f64.
fn edge_vs_swept_canonical(p: Vec3, q: Vec3, sw: &SweptEdge) -> Option<(f64, f64, f64)> {
    edge_vs_sweep_pairs(d(p), d(q), &SweepPairs::new(sw))
}

/// [`edge_vs_swept_canonical`] against a prepared sweep.
#[inline]
pub(crate) fn edge_vs_sweep_pairs(dp: DVec3, dq: DVec3, sw: &SweepPairs) -> Option<(f64, f64, f64)> {
    // The five edges of the split quad; the diagonal's orientation is shared exactly.
    // T1's two other edges are only computed when T0 is missed.
    let e_a0b0 = sw.orient(0, dp, dq);
    let e_b1a0 = sw.orient(2, dp, dq);
    // T0 = (a0, b0, b1): weights of a0, b0, b1 come from the opposite edges.
    // The diagonal is half-open: a zero diagonal weight belongs to T0 only.
    // Two weights of strictly opposite signs fail `line_bary` whatever the third: it is
    // computed only when it can matter (the same answers, one orientation fewer).
    if !opposite(e_a0b0, e_b1a0)
        && let Some(w) = line_bary([sw.orient(1, dp, dq), e_b1a0, e_a0b0])
        && let Some(t) = segment_plane_normal(dp, dq, sw.t0[0], sw.n0)
    {
        // (u, s) of a0, b0, b1 = (0, 0), (1, 0), (1, 1).
        return Some((t, (w[1] + w[2]).clamp(0.0, 1.0), w[2].clamp(0.0, 1.0)));
    }
    // T1 = (a0, b1, a1): the diagonal b1→a0 seen from T1 is a0→b1, value −e_b1a0.
    if e_b1a0 == 0.0 {
        return None; // on the diagonal: owned by T0
    }
    let e_b1a1 = sw.orient(3, dp, dq);
    if opposite(e_b1a1, -e_b1a0) {
        return None;
    }
    let w = [e_b1a1, sw.orient(4, dp, dq), -e_b1a0];
    let w = line_bary(w)?;
    let t = segment_plane_normal(dp, dq, sw.t1[0], sw.n1)?;
    // (u, s) of a0, b1, a1 = (0, 0), (1, 1), (0, 1).
    Some((t, w[1].clamp(0.0, 1.0), (w[1] + w[2]).clamp(0.0, 1.0)))
}

/// [`edge_vs_sweep_pairs`] computing every orientation it may need, as it was written
/// before the early outs on two opposite weights (its reference: the same answers).
#[cfg(test)]
pub(crate) fn edge_vs_sweep_pairs_reference(
    dp: DVec3,
    dq: DVec3,
    sw: &SweepPairs,
) -> Option<(f64, f64, f64)> {
    let e_a0b0 = sw.orient(0, dp, dq);
    let e_b0b1 = sw.orient(1, dp, dq);
    let e_b1a0 = sw.orient(2, dp, dq);
    if let Some(w) = line_bary([e_b0b1, e_b1a0, e_a0b0])
        && let Some(t) = segment_plane_normal(dp, dq, sw.t0[0], sw.n0)
    {
        return Some((t, (w[1] + w[2]).clamp(0.0, 1.0), w[2].clamp(0.0, 1.0)));
    }
    if e_b1a0 == 0.0 {
        return None;
    }
    let w = [sw.orient(3, dp, dq), sw.orient(4, dp, dq), -e_b1a0];
    let w = line_bary(w)?;
    let t = segment_plane_normal(dp, dq, sw.t1[0], sw.n1)?;
    Some((t, w[1].clamp(0.0, 1.0), (w[1] + w[2]).clamp(0.0, 1.0)))
}

/// Where the active edge `a→b` (at time t) pierces triangle `tri` (closed: its edges and
/// vertices count as inside). `None` when it misses, lies in the triangle's plane, or the
/// triangle is degenerate.
///
/// # Examples
/// ```
/// use incise_core::collision::segment_vs_triangle;
/// use incise_core::glam::Vec3;
/// let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
/// let hit = segment_vs_triangle(Vec3::new(0.25, 0.25, 1.0), Vec3::new(0.25, 0.25, -1.0), tri).unwrap();
/// assert!((hit.u - 0.5).abs() < 1e-6);
/// assert!((hit.bary[0] - 0.5).abs() < 1e-6 && (hit.bary[1] - 0.25).abs() < 1e-6);
/// ```
pub fn segment_vs_triangle(a: Vec3, b: Vec3, tri: [Vec3; 3]) -> Option<FacePierce> {
    let (da, db) = (d(a), d(b));
    let w = [
        edge_orient(da, db, tri[1], tri[2]),
        edge_orient(da, db, tri[2], tri[0]),
        edge_orient(da, db, tri[0], tri[1]),
    ];
    let w = line_bary(w)?;
    let dt = [d(tri[0]), d(tri[1]), d(tri[2])];
    let u = segment_plane(da, db, dt)?;
    let point = (dt[0] * w[0] + dt[1] * w[1] + dt[2] * w[2]).as_vec3();
    Some(FacePierce {
        u: u as f32,
        bary: [w[0] as f32, w[1] as f32, w[2] as f32],
        point,
    })
}

/// The closest point of triangle `tri` to `p` and its barycentric coordinates
/// (degenerate triangles are handled as their longest edge).
pub fn closest_point_on_triangle(p: Vec3, tri: &[Vec3; 3]) -> (Vec3, [f32; 3]) {
    let [a, b, c] = *tri;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        if v.is_finite() {
            return (a + ab * v, [1.0 - v, v, 0.0]);
        }
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        if w.is_finite() {
            return (a + ac * w, [1.0 - w, 0.0, w]);
        }
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        if w.is_finite() {
            return (b + (c - b) * w, [0.0, 1.0 - w, w]);
        }
    }
    let denom = va + vb + vc;
    let (v, w) = (vb / denom, vc / denom);
    if denom > 0.0 && v.is_finite() && w.is_finite() {
        return (a + ab * v + ac * w, [1.0 - v - w, v, w]);
    }
    closest_on_edges(p, tri)
}

/// Fallback for degenerate triangles: the closest point over the three edges.
fn closest_on_edges(p: Vec3, tri: &[Vec3; 3]) -> (Vec3, [f32; 3]) {
    let mut best = (tri[0], [1.0, 0.0, 0.0]);
    let mut best_d = f32::INFINITY;
    for k in 0..3 {
        let (a, b) = (tri[k], tri[(k + 1) % 3]);
        let ab = b - a;
        let l2 = ab.length_squared();
        let t = if l2 > 0.0 {
            ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = a + ab * t;
        let d = q.distance_squared(p);
        if d < best_d {
            best_d = d;
            let mut bary = [0.0; 3];
            bary[k] = 1.0 - t;
            bary[(k + 1) % 3] = t;
            best = (q, bary);
        }
    }
    best
}
