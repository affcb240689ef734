//! Proximity/penetration contacts: analytic cases and agreement with brute force.

use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::collision::proximity::{closest_point_on_triangle, segment_triangle_contact};
use crate::collision::{Bvh, Capsule, Contact, ProximityWorkspace, Sphere, closest_contacts};
use crate::mesh::TriangleSet;
use crate::scene::procedural;

#[test]
fn tool_above_a_sheet_touches_with_depth_radius_minus_height() {
    let s = procedural::sheet(10, 10, 1.0, 1.0);
    let tris = TriangleSet::from_elements(s.triangles.clone());
    let bvh: Bvh = Bvh::build_triangles(&s.positions, &tris);
    let (mut ws, mut out) = (ProximityWorkspace::new(), Vec::new());
    // A horizontal tool 0.02 above the sheet, radius 0.05.
    let (a, b) = (Vec3::new(0.33, 0.41, 0.02), Vec3::new(0.47, 0.43, 0.02));
    closest_contacts(
        Capsule { a, b, radius: 0.05 },
        &s.positions,
        &tris,
        &bvh,
        &mut ws,
        &mut out,
    );
    assert!(!out.is_empty());
    let deepest = out.iter().map(|c| c.depth).fold(f32::MIN, f32::max);
    assert!((deepest - 0.03).abs() < 1e-5, "{deepest}");
    for c in &out {
        assert!((c.normal - Vec3::Z).length() < 1e-6);
        assert!(c.depth <= 0.03 + 1e-5 && c.depth >= 0.0);
        let t = tris.get(c.triangle as usize).map(|i| s.positions[i as usize]);
        let p = t[0] * c.bary[0] + t[1] * c.bary[1] + t[2] * c.bary[2];
        assert!((p - c.point).length() < 1e-5);
    }
    // Pierced: depth = radius + how deep the lower end is.
    closest_contacts(
        Capsule {
            a: Vec3::new(0.55, 0.55, 0.1),
            b: Vec3::new(0.55, 0.55, -0.2),
            radius: 0.05,
        },
        &s.positions,
        &tris,
        &bvh,
        &mut ws,
        &mut out,
    );
    let deepest = out.iter().map(|c| c.depth).fold(f32::MIN, f32::max);
    assert!((deepest - 0.25).abs() < 1e-5, "{deepest}");
    // Far away: nothing.
    closest_contacts(
        Capsule {
            a: Vec3::new(0.5, 0.5, 0.2),
            b: Vec3::new(0.6, 0.5, 0.2),
            radius: 0.05,
        },
        &s.positions,
        &tris,
        &bvh,
        &mut ws,
        &mut out,
    );
    assert!(out.is_empty());
}

#[test]
fn contacts_equal_brute_force_on_an_ellipsoid() {
    let e = procedural::ellipsoid(Vec3::new(1.0, 0.8, 0.6), 3);
    let tris = TriangleSet::from_elements(e.triangles.clone());
    let bvh: Bvh<Sphere> = Bvh::build_triangles(&e.positions, &tris);
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let (mut ws, mut out) = (ProximityWorkspace::new(), Vec::new());
    let mut touched = 0;
    for _ in 0..300 {
        let a = Vec3::new(
            rng.random_range(-1.2..1.2),
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.8..0.8),
        );
        let b = a + Vec3::new(
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
        );
        let r = rng.random_range(0.01..0.1);
        closest_contacts(
            Capsule { a, b, radius: r },
            &e.positions,
            &tris,
            &bvh,
            &mut ws,
            &mut out,
        );
        let mut want: Vec<Contact> = tris
            .iter()
            .filter_map(|(i, t)| {
                segment_triangle_contact(a, b, r, &t.map(|k| e.positions[k as usize]), i as u32)
            })
            .collect();
        let mut got = out.clone();
        got.sort_by_key(|c| c.triangle);
        want.sort_by_key(|c| c.triangle);
        assert_eq!(got, want);
        touched += usize::from(!got.is_empty());
        for c in &got {
            assert!(c.depth.is_finite() && c.depth >= 0.0 && c.normal.is_normalized());
        }
    }
    assert!(touched > 20, "{touched}");
}

#[test]
fn closest_point_on_triangle_agrees_with_dense_sampling() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    for k in 0..300 {
        let mut v = || {
            Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        };
        let tri = if k % 10 == 0 {
            let a = v();
            let b = v();
            [a, b, a.lerp(b, 0.3)]
        } else {
            [v(), v(), v()]
        };
        let p = v() * 2.0;
        let (q, bary) = closest_point_on_triangle(p, &tri);
        let recon = tri[0] * bary[0] + tri[1] * bary[1] + tri[2] * bary[2];
        assert!((recon - q).length() < 1e-4);
        let n = 60;
        let mut best = f32::INFINITY;
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, w) = (i as f32 / n as f32, j as f32 / n as f32);
                let s = tri[0] * (1.0 - u - w) + tri[1] * u + tri[2] * w;
                best = best.min(s.distance(p));
            }
        }
        assert!(q.distance(p) <= best + 1e-4, "{} > {best}", q.distance(p));
        assert!(q.distance(p) >= best - 0.05);
    }
}
