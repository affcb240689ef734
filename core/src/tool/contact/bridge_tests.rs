//! [`bridge_walk`] on a flat sheet: the crossings it pushes lie on the line between the
//! two points, pair up on both triangles of each edge, and cover every mesh edge that
//! line crosses; nothing is pushed past an excluded edge or out of reach.

use glam::{Vec2, Vec3};

use super::bridge::bridge_walk;
use super::*;
use crate::mesh::SurfaceBuilder;
use crate::scene::procedural;

fn sheet() -> DeformableObject {
    let m = procedural::sheet(12, 12, 1.0, 1.0);
    SurfaceBuilder::new(m.positions, m.triangles).build().unwrap()
}

/// The live triangle holding `p` (xy).
fn holding(obj: &DeformableObject, p: Vec3) -> usize {
    let (x, tris) = (obj.nodes().positions(), obj.triangles());
    (0..tris.len())
        .find(|&t| {
            let [a, b, c] = tris.get(t).map(|i| x[i as usize].truncate());
            let q = p.truncate();
            let cross = |u: Vec2, v: Vec2| u.perp_dot(v);
            let s = [cross(b - a, q - a), cross(c - b, q - b), cross(a - c, q - c)];
            s.iter().all(|&v| v > 0.0) || s.iter().all(|&v| v < 0.0)
        })
        .unwrap()
}

fn point(obj: &DeformableObject, h: &CutHit) -> Vec3 {
    let CutHit::Edge {
        triangle,
        local_edge,
        t,
        ..
    } = *h
    else {
        panic!("not an edge crossing: {h:?}")
    };
    let n = obj.triangles().get(triangle);
    let x = obj.nodes().positions();
    let (p, q) = (
        x[n[local_edge as usize] as usize],
        x[n[(local_edge as usize + 1) % 3] as usize],
    );
    p + (q - p) * t
}

#[test]
fn the_walk_crosses_every_edge_between_the_two_points_on_both_sides() {
    let obj = sheet();
    let (ps, pr) = (Vec3::new(0.11, 0.53, 0.0), Vec3::new(0.62, 0.53, 0.0));
    let (s, r) = (holding(&obj, ps), holding(&obj, pr));
    let mut out = Vec::new();
    bridge_walk(&obj, &ExcludedFeatures::new(), (s, ps), (r, pr), &mut out);
    // Brute force: the unique mesh edges crossing y = 0.53 between the two points.
    let x = obj.nodes().positions();
    let expected = obj
        .topology()
        .edges()
        .iter()
        .filter(|e| {
            let (p, q) = (x[e[0] as usize], x[e[1] as usize]);
            if (p.y - 0.53) * (q.y - 0.53) >= 0.0 {
                return false;
            }
            let c = p + (q - p) * ((0.53 - p.y) / (q.y - p.y));
            c.x > ps.x && c.x < pr.x
        })
        .count();
    assert!(expected >= 6, "{expected}");
    assert_eq!(out.len(), 2 * expected, "{out:?}");
    for pair in out.chunks(2) {
        let (a, b) = (point(&obj, &pair[0]), point(&obj, &pair[1]));
        assert!(a.distance(b) < 1e-6, "{a} vs {b}");
        assert!((a.y - 0.53).abs() < 1e-5 && a.x > ps.x && a.x < pr.x, "{a}");
    }
    // In order from `ps` to `pr`.
    let xs: Vec<f32> = out.iter().step_by(2).map(|h| point(&obj, h).x).collect();
    assert!(xs.windows(2).all(|w| w[0] < w[1]), "{xs:?}");
}

#[test]
fn the_walk_pushes_nothing_past_an_excluded_edge_or_out_of_reach() {
    let obj = sheet();
    let (ps, pr) = (Vec3::new(0.11, 0.53, 0.0), Vec3::new(0.62, 0.53, 0.0));
    let (s, r) = (holding(&obj, ps), holding(&obj, pr));
    let mut clear = Vec::new();
    bridge_walk(&obj, &ExcludedFeatures::new(), (s, ps), (r, pr), &mut clear);
    let CutHit::Edge {
        triangle, local_edge, ..
    } = clear[4]
    else {
        unreachable!()
    };
    let mut excluded = ExcludedFeatures::new();
    excluded.exclude_edge(triangle as u32, local_edge as usize);
    let mut out = Vec::new();
    bridge_walk(&obj, &excluded, (s, ps), (r, pr), &mut out);
    assert!(out.is_empty(), "{out:?}");
    // Corner to corner of a 12 × 12 sheet: more than BRIDGE_WALK_STEPS triangles.
    let (pa, pb) = (Vec3::new(0.02, 0.03, 0.0), Vec3::new(0.97, 0.98, 0.0));
    bridge_walk(
        &obj,
        &ExcludedFeatures::new(),
        (holding(&obj, pa), pa),
        (holding(&obj, pb), pb),
        &mut out,
    );
    assert!(out.is_empty(), "{out:?}");
}
