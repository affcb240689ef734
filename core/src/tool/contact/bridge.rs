//! Where a surface edge that starts cutting already passes through the tissue at t−1:
//! the crossings that join its pierce points there, so that the cut leaves no bridge
//! ([`start_bridges`], [`bridge_walk`]).

use glam::Vec3;

use crate::collision::{Aabb, Bvh, ExcludedFeatures};
use crate::cut::CutHit;
use crate::mesh::DeformableObject;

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
pub(super) fn start_bridges(
    bvh: &Bvh<Aabb>,
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    a0: Vec3,
    b0: Vec3,
    out: &mut Vec<CutHit>,
) {
    if !(a0.is_finite() && b0.is_finite()) || a0 == b0 {
        return;
    }
    let pierced = pierced_at_start(bvh, obj, a0, b0);
    for w in pierced.windows(2) {
        join_pierce_pair(obj, excluded, (a0, b0), (w[0], w[1]), out);
    }
}

/// The live triangles segment `a0→b0` pierces, as (parameter along it, triangle), in
/// order along it (ties by triangle).
fn pierced_at_start(bvh: &Bvh<Aabb>, obj: &DeformableObject, a0: Vec3, b0: Vec3) -> Vec<(f32, usize)> {
    let (x, tris) = (obj.nodes().positions(), obj.triangles());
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
    pierced
}

/// Joins two consecutive pierce points `(u, triangle)` of segment `a0→b0`: across the
/// edges their triangles share, or by a [`bridge_walk`] when they share none.
fn join_pierce_pair(
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    (a0, b0): (Vec3, Vec3),
    ((us, s), (ur, r)): ((f32, usize), (f32, usize)),
    out: &mut Vec<CutHit>,
) {
    let (x, tris) = (obj.nodes().positions(), obj.triangles());
    let (ns, nr) = (tris.get(s), tris.get(r));
    // The edges the two triangles share: (local edge in `s`, local edge in `r`).
    let shared: Vec<(usize, usize)> = (0..3)
        .filter_map(|k| local_edge(nr, ns[k], ns[(k + 1) % 3]).map(|j| (k, j)))
        .collect();
    if shared.is_empty() {
        let at = |u: f32| a0 + (b0 - a0) * u;
        bridge_walk(obj, excluded, (s, at(us)), (r, at(ur)), out);
        return;
    }
    for (k, j) in shared {
        let (p, q) = (ns[k], ns[(k + 1) % 3]);
        let t = closest_parameter(x[p as usize], x[q as usize], a0, b0);
        if t > 0.0 && t < 1.0 {
            push_crossing_pair(out, (s, k, ns), (r, j, nr), t);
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
pub(super) fn bridge_walk(
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    (s, ps): (usize, Vec3),
    (r, pr): (usize, Vec3),
    out: &mut Vec<CutHit>,
) {
    let Some(plane) = WalkPlane::new(obj, (s, ps), (r, pr)) else {
        return;
    };
    let mut walk = Walk {
        cur: s,
        entry: None,
        progress: 0.0,
        crossings: Vec::new(),
    };
    for _ in 0..BRIDGE_WALK_STEPS {
        if walk.cur == r {
            out.extend(walk.crossings);
            return;
        }
        if walk.advance(&plane, obj, excluded).is_none() {
            return;
        }
    }
}

/// Where a [`bridge_walk`] is: its triangle, the edge it came in by (sorted nodes), how
/// far along `ps→pr` it has come, and the crossings it pushed so far.
struct Walk {
    cur: usize,
    entry: Option<[u32; 2]>,
    progress: f32,
    crossings: Vec<CutHit>,
}

impl Walk {
    /// Crosses into the next triangle along `plane`, pushing the crossing; `None` where
    /// the walk gives up (no exit, turning back, an excluded, boundary or non-manifold
    /// edge).
    fn advance(
        &mut self,
        plane: &WalkPlane,
        obj: &DeformableObject,
        excluded: &ExcludedFeatures,
    ) -> Option<()> {
        let (x, tris) = (obj.nodes().positions(), obj.triangles());
        let cur = self.cur;
        let n = tris.get(cur);
        let (k, t, along) = plane.exit(x, n, self.entry)?;
        if along < self.progress || excluded.mask(cur as u32) & ExcludedFeatures::edge_bit(k) != 0 {
            return None;
        }
        self.progress = along;
        let (next, nn, j) = across(obj, excluded, cur, n, k)?;
        push_crossing_pair(&mut self.crossings, (cur, k, n), (next, j, nn), t);
        let (p, q) = (n[k], n[(k + 1) % 3]);
        self.entry = Some([p.min(q), p.max(q)]);
        self.cur = next;
        Some(())
    }
}

/// The plane a [`bridge_walk`] follows: through `ps`, holding `ps→pr` (`d`) and the mean
/// normal of the two triangles, with unit normal `m`.
struct WalkPlane {
    ps: Vec3,
    d: Vec3,
    m: Vec3,
}

impl WalkPlane {
    /// The plane from `ps` in triangle `s` to `pr` in triangle `r`; `None` when it is
    /// degenerate (the points coincide, or the segment lies along the mean normal).
    fn new(obj: &DeformableObject, (s, ps): (usize, Vec3), (r, pr): (usize, Vec3)) -> Option<Self> {
        let (x, tris) = (obj.nodes().positions(), obj.triangles());
        let normal = |t: usize| {
            let n = tris.get(t).map(|i| x[i as usize]);
            (n[1] - n[0]).cross(n[2] - n[0]).normalize_or_zero()
        };
        let d = pr - ps;
        let m = d.cross(normal(s) + normal(r)).normalize_or_zero();
        if m == Vec3::ZERO || d.length_squared() == 0.0 {
            return None;
        }
        Some(Self { ps, d, m })
    }

    /// The edge the plane leaves triangle `n` by, as (local edge, parameter of the
    /// crossing along it, how far along `ps→pr` the crossing lies): its ends on opposite
    /// sides, not the one it came in by (`entry`), the crossing furthest along `ps→pr`.
    fn exit(&self, x: &[Vec3], n: [u32; 3], entry: Option<[u32; 2]>) -> Option<(usize, f32, f32)> {
        let side = |i: u32| self.m.dot(x[i as usize] - self.ps);
        (0..3)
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
                Some((k, t, self.d.dot(c - self.ps)))
            })
            .max_by(|a, b| a.2.total_cmp(&b.2))
    }
}

/// The live triangle across local edge `k` of triangle `cur` (nodes `n`), its nodes and
/// the same edge's local index in it; `None` at a boundary or non-manifold edge, a dead
/// neighbour, or an edge excluded on the far side.
fn across(
    obj: &DeformableObject,
    excluded: &ExcludedFeatures,
    cur: usize,
    n: [u32; 3],
    k: usize,
) -> Option<(usize, [u32; 3], usize)> {
    let (tris, topo) = (obj.triangles(), obj.topology());
    let (p, q) = (n[k], n[(k + 1) % 3]);
    let e = topo.edge_id(p, q)?;
    let row = topo.edge_elements().row(e);
    let [a, b] = row else { return None };
    let next = if *a as usize == cur { *b } else { *a } as usize;
    if !tris.is_alive(next) {
        return None;
    }
    let nn = tris.get(next);
    let j = local_edge(nn, p, q)?;
    if excluded.mask(next as u32) & ExcludedFeatures::edge_bit(j) != 0 {
        return None;
    }
    Some((next, nn, j))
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
