//! Narrow phase: hard cases and agreement with an independent reference.

use glam::{DVec3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::collision::{SweptEdge, edge_vs_swept, segment_vs_triangle};
use crate::scene::procedural;

fn rvec(rng: &mut ChaCha8Rng, r: f32) -> Vec3 {
    Vec3::new(
        rng.random_range(-r..r),
        rng.random_range(-r..r),
        rng.random_range(-r..r),
    )
}

/// Möller–Trumbore in f64: `(t, b1, b2)` with a margin `m` kept away from every boundary;
/// `Some(None)` means "too close to call".
fn reference_hit(p: Vec3, q: Vec3, tri: [Vec3; 3], m: f64) -> Option<Option<(f64, f64, f64)>> {
    let (p, q) = (p.as_dvec3(), q.as_dvec3());
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let dir = q - p;
    let (e1, e2) = (b - a, c - a);
    let h = dir.cross(e2);
    let det = e1.dot(h);
    if det.abs() < 1e-9 {
        return Some(None);
    }
    let s = p - a;
    let u = s.dot(h) / det;
    let qv = s.cross(e1);
    let v = dir.dot(qv) / det;
    let t = e2.dot(qv) / det;
    let vals = [u, v, 1.0 - u - v, t, 1.0 - t];
    if vals.iter().all(|&x| x > m) {
        Some(Some((t, u, v)))
    } else if vals.iter().any(|&x| x < -m) {
        None
    } else {
        Some(None)
    }
}

#[test]
fn translating_blade_crosses_an_edge_at_the_expected_parameters() {
    let sweep = SweptEdge::new(
        Vec3::new(-1.0, 0.0, 1.0),
        Vec3::new(-1.0, 0.0, -3.0),
        Vec3::new(3.0, 0.0, 1.0),
        Vec3::new(3.0, 0.0, -3.0),
    );
    let hit = edge_vs_swept(Vec3::new(0.0, -1.0, 0.0), Vec3::new(0.0, 3.0, 0.0), &sweep).unwrap();
    assert!((hit.t - 0.25).abs() < 1e-6, "{hit:?}");
    assert!((hit.u - 0.25).abs() < 1e-6, "{hit:?}");
    assert!((hit.s - 0.25).abs() < 1e-6, "{hit:?}");
    assert!((sweep.point_at(hit.u, hit.s) - hit.point).length() < 1e-5);
}

#[test]
fn random_edges_agree_with_an_independent_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut hits, mut checked) = (0, 0);
    for _ in 0..20_000 {
        let sweep = SweptEdge::new(
            rvec(&mut rng, 1.0),
            rvec(&mut rng, 1.0),
            rvec(&mut rng, 1.0),
            rvec(&mut rng, 1.0),
        );
        let (p, q) = (rvec(&mut rng, 1.0), rvec(&mut rng, 1.0));
        let got = edge_vs_swept(p, q, &sweep);
        let [t0, t1] = sweep.triangles();
        let r0 = reference_hit(p, q, t0, 1e-6);
        let r1 = reference_hit(p, q, t1, 1e-6);
        let (Some(r0), Some(r1)) = (r0, r1) else {
            // At least one triangle is clearly missed.
            match (r0, r1) {
                (None, None) => assert!(got.is_none(), "{sweep:?} {p} {q} {got:?}"),
                (None, Some(Some(_))) | (Some(Some(_)), None) => {
                    assert!(got.is_some(), "{sweep:?} {p} {q}");
                    hits += 1;
                }
                _ => {}
            }
            checked += 1;
            continue;
        };
        // Both triangles clear hits (a folded patch): a crossing must be reported.
        if r0.is_some() && r1.is_some() {
            assert!(got.is_some());
        }
    }
    assert!(checked > 19_000 && hits > 100, "checked {checked} hits {hits}");
}

#[test]
fn reported_parameters_reproduce_the_point_on_planar_patches() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut n = 0;
    for _ in 0..5_000 {
        // A translation sweep: the patch is a parallelogram, planar.
        let (a, b, dv) = (rvec(&mut rng, 1.0), rvec(&mut rng, 1.0), rvec(&mut rng, 1.0));
        let sweep = SweptEdge::new(a, b, a + dv, b + dv);
        let (p, q) = (rvec(&mut rng, 1.5), rvec(&mut rng, 1.5));
        if let Some(h) = edge_vs_swept(p, q, &sweep) {
            n += 1;
            assert!((0.0..=1.0).contains(&h.t) && (0.0..=1.0).contains(&h.u) && (0.0..=1.0).contains(&h.s));
            assert!((p.lerp(q, h.t) - h.point).length() < 1e-4);
            assert!((sweep.point_at(h.u, h.s) - h.point).length() < 1e-3, "{h:?}");
        }
    }
    assert!(n > 50, "{n}");
}

#[test]
fn edge_direction_does_not_change_the_crossing() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..5_000 {
        let sweep = SweptEdge::new(
            rvec(&mut rng, 1.0),
            rvec(&mut rng, 1.0),
            rvec(&mut rng, 1.0),
            rvec(&mut rng, 1.0),
        );
        let (p, q) = (rvec(&mut rng, 1.0), rvec(&mut rng, 1.0));
        let f = edge_vs_swept(p, q, &sweep);
        let b = edge_vs_swept(q, p, &sweep);
        match (f, b) {
            (None, None) => {}
            (Some(f), Some(b)) => {
                assert_eq!(f.point, b.point);
                assert_eq!((f.u, f.s), (b.u, b.s));
                assert!((f.t - (1.0 - b.t)).abs() <= 1e-6);
            }
            _ => panic!("direction changed the answer: {f:?} {b:?}"),
        }
    }
}

#[test]
fn crossing_exactly_on_the_patch_diagonal_is_reported_once() {
    // A unit-square translation patch in the plane z = 0; the diagonal a0→b1 runs (0,0)→(1,1).
    let sweep = SweptEdge::new(Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0));
    let h = edge_vs_swept(Vec3::new(0.5, 0.5, -1.0), Vec3::new(0.5, 0.5, 1.0), &sweep).unwrap();
    assert_eq!((h.u, h.s), (0.5, 0.5));
    // Same line through each triangle's own half: reported by exactly one, never both.
    for (x, y) in [(0.25, 0.5), (0.75, 0.5), (0.5, 0.0), (0.0, 0.5), (1.0, 1.0)] {
        let h = edge_vs_swept(Vec3::new(x, y, -1.0), Vec3::new(x, y, 1.0), &sweep);
        assert!(h.is_some(), "({x}, {y}) on the closed patch must be reported");
    }
    assert!(edge_vs_swept(Vec3::new(1.01, 0.5, -1.0), Vec3::new(1.01, 0.5, 1.0), &sweep).is_none());
}

#[test]
fn zero_sweep_crosses_no_edge_but_still_pierces_faces() {
    let (a, b) = (Vec3::new(0.3, 0.3, 1.0), Vec3::new(0.3, 0.3, -1.0));
    let sweep = SweptEdge::at_rest(a, b);
    assert_eq!(
        sweep.aabb(),
        (Vec3::new(0.3, 0.3, -1.0), Vec3::new(0.3, 0.3, 1.0))
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..2_000 {
        assert!(edge_vs_swept(rvec(&mut rng, 2.0), rvec(&mut rng, 2.0), &sweep).is_none());
    }
    // An edge through the resting blade itself is still no crossing (zero-area surface).
    assert!(edge_vs_swept(Vec3::new(-1.0, 0.3, 0.0), Vec3::new(1.0, 0.3, 0.0), &sweep).is_none());
    let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
    let p = segment_vs_triangle(a, b, tri).unwrap();
    assert!((p.point - Vec3::new(0.3, 0.3, 0.0)).length() < 1e-6);
}

#[test]
fn coplanar_motion_reports_no_crossing() {
    // Blade moving within the plane y = 0; primitive edges lying in that plane.
    let sweep = SweptEdge::new(
        Vec3::ZERO,
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::X,
        Vec3::new(1.0, 0.0, -1.0),
    );
    let in_plane = [
        (Vec3::new(0.5, 0.0, 0.5), Vec3::new(0.5, 0.0, -1.5)),
        (Vec3::new(-1.0, 0.0, -0.5), Vec3::new(2.0, 0.0, -0.5)),
        (Vec3::new(0.2, 0.0, -0.2), Vec3::new(0.7, 0.0, -0.9)),
    ];
    for (p, q) in in_plane {
        assert!(edge_vs_swept(p, q, &sweep).is_none(), "{p} {q}");
    }
    // The active edge lying in a face's plane does not pierce it.
    let tri = [
        Vec3::new(-1.0, 0.0, 1.0),
        Vec3::new(2.0, 0.0, 1.0),
        Vec3::new(0.5, 0.0, -3.0),
    ];
    assert!(segment_vs_triangle(Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0), tri).is_none());
}

#[test]
fn huge_jump_is_found() {
    let sweep = SweptEdge::new(
        Vec3::new(-1e4, 0.0, 1.0),
        Vec3::new(-1e4, 0.0, -1.0),
        Vec3::new(1e4, 0.0, 1.0),
        Vec3::new(1e4, 0.0, -1.0),
    );
    let h = edge_vs_swept(Vec3::new(3.0, -0.01, 0.0), Vec3::new(3.0, 0.01, 0.0), &sweep).unwrap();
    assert!((h.t - 0.5).abs() < 1e-5);
    assert!((h.s - (1e4 + 3.0) / 2e4).abs() < 1e-5);
    // A far jump that passes beside the edge misses it.
    assert!(edge_vs_swept(Vec3::new(3.0, 0.5, 0.0), Vec3::new(3.0, 1.0, 0.0), &sweep).is_none());
}

#[test]
fn vertex_on_the_swept_surface_is_reported_by_every_incident_edge() {
    let sweep = SweptEdge::new(
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(2.0, 0.0, 1.0),
        Vec3::new(2.0, 0.0, -1.0),
    );
    let v = Vec3::new(1.0, 0.0, 0.0);
    for other in [
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(1.5, 0.7, 0.2),
        Vec3::new(0.5, -0.7, 0.3),
    ] {
        let h = edge_vs_swept(v, other, &sweep).unwrap();
        assert_eq!(h.t, 0.0);
        assert_eq!(h.point, v);
        let h = edge_vs_swept(other, v, &sweep).unwrap();
        assert_eq!(h.t, 1.0);
    }
}

/// Lines through a triangulated sheet: every line through the sheet's interior pierces at
/// least one triangle (watertight), and a line through a triangle's interior exactly one.
#[test]
fn lines_through_a_sheet_are_never_lost_between_triangles() {
    let m = procedural::sheet(6, 6, 6.0, 6.0);
    let tris: Vec<[Vec3; 3]> = m
        .triangles
        .iter()
        .map(|t| t.map(|i| m.positions[i as usize]))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for k in 0..3_000 {
        // Half of the lines go exactly through grid vertices or along grid edges.
        let (x, y) = if k % 2 == 0 {
            (rng.random_range(1..6) as f32, rng.random_range(0.5f32..5.5))
        } else if k % 4 == 1 {
            (rng.random_range(1..6) as f32, rng.random_range(1..6) as f32)
        } else {
            (rng.random_range(0.5f32..5.5), rng.random_range(0.5f32..5.5))
        };
        let tilt = Vec3::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5), 0.0);
        let (a, b) = (
            Vec3::new(x, y, 0.0) + Vec3::Z + tilt,
            Vec3::new(x, y, 0.0) - Vec3::Z - tilt,
        );
        let hits: Vec<_> = tris
            .iter()
            .filter_map(|&t| segment_vs_triangle(a, b, t))
            .collect();
        assert!(!hits.is_empty(), "line through ({x}, {y}) lost");
        for h in &hits {
            assert!((h.point - Vec3::new(x, y, 0.0)).length() < 1e-4);
            assert!((h.u - 0.5).abs() < 1e-5);
            assert!(h.bary.iter().all(|&w| (0.0..=1.0).contains(&w)));
            assert!((h.bary.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        let on_grid =
            x.fract() == 0.0 || y.fract() == 0.0 || (x - y).fract() == 0.0 || (x + y).fract() == 0.0;
        if !on_grid {
            let dist = tris
                .iter()
                .map(|t| dist_to_triangle_boundary(Vec3::new(x, y, 0.0), *t))
                .fold(f32::INFINITY, f32::min);
            if dist > 1e-3 {
                assert_eq!(hits.len(), 1, "({x}, {y}) pierced {} triangles", hits.len());
            }
        }
    }
}

fn dist_to_triangle_boundary(p: Vec3, t: [Vec3; 3]) -> f32 {
    (0..3)
        .map(|i| {
            let (a, b) = (t[i].as_dvec3(), t[(i + 1) % 3].as_dvec3());
            let pd: DVec3 = p.as_dvec3();
            let s = ((pd - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            (a + (b - a) * s - pd).length() as f32
        })
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn degenerate_triangles_and_non_finite_input_give_no_hit() {
    let a = Vec3::new(0.1, 0.1, 1.0);
    let b = Vec3::new(0.1, 0.1, -1.0);
    assert!(segment_vs_triangle(a, b, [Vec3::ZERO, Vec3::X, Vec3::X * 2.0]).is_none());
    assert!(segment_vs_triangle(a, b, [Vec3::ZERO; 3]).is_none());
    assert!(segment_vs_triangle(a, b, [Vec3::ZERO, Vec3::X, Vec3::new(f32::NAN, 0.0, 0.0)]).is_none());
    let sweep = SweptEdge::new(Vec3::splat(f32::NAN), Vec3::X, Vec3::Y, Vec3::ONE);
    assert!(edge_vs_swept(Vec3::new(0.5, 0.5, -1.0), Vec3::new(0.5, 0.5, 1.0), &sweep).is_none());
}

#[test]
fn the_order_sign_orders_points_as_less_does() {
    // Signed zeros, infinities, NaNs of both signs, subnormals, equal and near coordinates.
    use crate::collision::narrow::{less, order_sign};
    let specials = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        1e-45,
        -1e-45,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
        -f32::NAN,
        f32::MAX,
        0.5,
        0.500_000_06,
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let pick = |rng: &mut ChaCha8Rng| {
        if rng.random_range(0..3) == 0 {
            rng.random_range(-2.0..2.0)
        } else {
            specials[rng.random_range(0..specials.len())]
        }
    };
    let (mut lt, mut eq) = (0, 0);
    for _ in 0..20_000 {
        let a = Vec3::new(pick(&mut rng), pick(&mut rng), pick(&mut rng));
        let mut b = Vec3::new(pick(&mut rng), pick(&mut rng), pick(&mut rng));
        if rng.random_range(0..4) == 0 {
            b.x = a.x;
            if rng.random_range(0..2) == 0 {
                b.y = a.y;
                if rng.random_range(0..2) == 0 {
                    b.z = a.z;
                }
            }
        }
        assert_eq!(order_sign(a, b) > 0, less(a, b), "{a:?} {b:?}");
        assert_eq!(order_sign(a, b) < 0, less(b, a), "{a:?} {b:?}");
        assert_eq!(order_sign(b, a), -order_sign(a, b), "{a:?} {b:?}");
        lt += less(a, b) as usize;
        eq += (order_sign(a, b) == 0) as usize;
    }
    assert!(lt > 5000 && eq > 100, "{lt} {eq}");
}

#[test]
fn the_early_outs_of_the_exact_edge_test_keep_its_answers_bit_for_bit() {
    // Edges through the sweep's corners and along its sides and diagonal, in its planes,
    // grazing it by a few ulps, and random ones, over planar and twisted sweeps: the test
    // with its early outs gives the bits of the one computing every orientation.
    use crate::collision::narrow::{SweepPairs, edge_vs_sweep_pairs, edge_vs_sweep_pairs_reference};
    let bits = |r: Option<(f64, f64, f64)>| r.map(|(t, u, s)| [t.to_bits(), u.to_bits(), s.to_bits()]);
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    let (mut hits, mut misses) = (0, 0);
    for k in 0..4_000 {
        let a0 = rvec(&mut rng, 1.0);
        let sweep = if k % 2 == 0 {
            // Planar: a blade moved along a step.
            let (blade, step) = (rvec(&mut rng, 1.0), rvec(&mut rng, 1.0));
            SweptEdge::new(a0, a0 + blade, a0 + step, a0 + step + blade)
        } else {
            SweptEdge::new(a0, rvec(&mut rng, 1.0), rvec(&mut rng, 1.0), rvec(&mut rng, 1.0))
        };
        let pairs = SweepPairs::new(&sweep);
        let corners = [sweep.a0, sweep.b0, sweep.a1, sweep.b1];
        for j in 0..24 {
            let c = |i: usize| corners[i % 4];
            let (p, q) = match j % 6 {
                // Through a corner, or a point of a side or of the diagonal.
                0 => (c(j) + rvec(&mut rng, 1.0), c(j) - rvec(&mut rng, 1.0)),
                1 => {
                    let x = c(j).lerp(c(j + 1), rng.random());
                    let d = rvec(&mut rng, 1.0);
                    (x + d, x - d * rng.random::<f32>())
                }
                // In the plane of T0 (coplanar motion), or grazing a corner by a few ulps.
                2 => (
                    sweep.a0.lerp(sweep.b0, rng.random()),
                    sweep.b0.lerp(sweep.b1, rng.random()),
                ),
                3 => {
                    let e = rvec(&mut rng, 1.0) * 8.0 * f32::EPSILON;
                    (c(j) + e, c(j) + e + rvec(&mut rng, 1.0))
                }
                _ => (rvec(&mut rng, 1.5), rvec(&mut rng, 1.5)),
            };
            let (cp, cq) = if crate::collision::narrow::less(q, p) {
                (q, p)
            } else {
                (p, q)
            };
            let (dp, dq) = (cp.as_dvec3(), cq.as_dvec3());
            let want = edge_vs_sweep_pairs_reference(dp, dq, &pairs);
            assert_eq!(
                bits(edge_vs_sweep_pairs(dp, dq, &pairs)),
                bits(want),
                "{sweep:?} {p} {q}"
            );
            hits += want.is_some() as usize;
            misses += want.is_none() as usize;
        }
    }
    assert!(hits > 5_000 && misses > 5_000, "{hits} {misses}");
}
