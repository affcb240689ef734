//! Cutting tests: strokes on procedural sheets (straight, curved, through vertices, along
//! edges, stopping inside, crossing earlier cuts, layered) and on a crop of the real liver
//! surface, with every invariant checked after every step.

use glam::{Quat, Vec2, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cut::{CutError, CutParameters, Scalpel, SurfaceCutter, check_conforming, components, sweep_hits};
use crate::mesh::nodes::NodeFlags;
use crate::mesh::{DeformableObject, SpringMaterial, SurfaceBuilder};
use crate::scene::procedural::sheet;

const W: f32 = 1.0;

fn sheet_object(n: usize) -> DeformableObject {
    let m = sheet(n, n, W, W);
    SurfaceBuilder::new(m.positions, m.triangles)
        .uv(m.uv.unwrap())
        .density(2.0)
        .build()
        .unwrap()
}

fn layered_sheet(n: usize, h: f32) -> DeformableObject {
    let m = sheet(n, n, W, W);
    SurfaceBuilder::new(m.positions, m.triangles)
        .uv(m.uv.unwrap())
        .layered(h, SpringMaterial::default())
        .build()
        .unwrap()
}

/// What a stroke is checked against after every step.
struct Checks {
    mass: f64,
    area: f64,
    /// Largest allowed distance of a created node from the tool path (rest, xy plane).
    path_tol: f32,
}

fn check_step(obj: &DeformableObject, c: &Checks, path: &dyn Fn(Vec3) -> f32) {
    obj.assert_well_formed();
    check_conforming(obj).unwrap();
    let m = obj.total_mass();
    assert!(((m - c.mass) / c.mass).abs() < 1e-5, "mass {m} vs {}", c.mass);
    let a = obj.rest_measure();
    assert!(((a - c.area) / c.area).abs() < 1e-5, "area {a} vs {}", c.area);
    let r = obj.nodes().rest_positions();
    for (_, t) in obj.triangles().iter() {
        let area =
            crate::mesh::geometry::triangle_area_f64(r[t[0] as usize], r[t[1] as usize], r[t[2] as usize]);
        assert!(area > 0.0, "triangle {t:?} has area {area}");
    }
    // uv is affine in the rest position on the sheet: new nodes must match.
    if let Some(uv) = obj.nodes().uvs() {
        for i in 0..obj.nodes().len() {
            let want = Vec2::new(r[i].x / W, r[i].y / W);
            assert!(
                (uv[i] - want).length() < 1e-5,
                "uv of node {i}: {} vs {want}",
                uv[i]
            );
        }
    }
    for (i, f) in obj.nodes().flags().iter().enumerate() {
        if f.contains(NodeFlags::CUT_CREATED) {
            let d = path(r[i]);
            assert!(d <= c.path_tol, "node {i} at {} is {d} from the path", r[i]);
        }
    }
}

/// Runs a stroke of blade origins (blade vertical, cutting along +x) with checks.
fn run_stroke(
    obj: &mut DeformableObject,
    cutter: &mut SurfaceCutter,
    origins: &[Vec3],
    blade: Scalpel,
    path: &dyn Fn(Vec3) -> f32,
    path_tol: f32,
    finish: bool,
) {
    let c = Checks {
        mass: obj.total_mass(),
        area: obj.rest_measure(),
        path_tol,
    };
    let q = Quat::IDENTITY;
    for w in origins.windows(2) {
        let hits = blade.sweep_hits(obj, blade.active_edge(w[0], q), blade.active_edge(w[1], q));
        let out = cutter.step(obj, &hits, blade.sweep_normal((w[0], q), (w[1], q)));
        assert!(out.failures.is_empty(), "{:?}", out.failures);
        check_step(obj, &c, path);
    }
    if finish {
        let out = cutter.finish(obj);
        assert!(out.failures.is_empty(), "{:?}", out.failures);
        check_step(obj, &c, path);
    }
}

fn line(from: Vec3, to: Vec3, steps: usize) -> Vec<Vec3> {
    (0..=steps)
        .map(|i| from.lerp(to, i as f32 / steps as f32))
        .collect()
}

const BLADE: Scalpel = Scalpel { length: 0.4 };

fn straight_across(obj: &mut DeformableObject, cutter: &mut SurfaceCutter, y: f32, tol: f32) {
    let pts = line(Vec3::new(-0.1, y, 0.2), Vec3::new(1.1, y, 0.2), 90);
    run_stroke(obj, cutter, &pts, BLADE, &|p| (p.y - y).abs(), tol, true);
}

#[test]
fn straight_stroke_across_sheet_splits_it_into_two_components() {
    let mut obj = sheet_object(10);
    assert_eq!(components(&obj), 1);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    straight_across(&mut obj, &mut cutter, 0.537, 1e-4);
    assert_eq!(components(&obj), 2);
    let c = cutter.counters();
    assert!(c.primitives_cut >= 10, "{c:?}");
    assert_eq!(c.skipped_cases(), 0, "{c:?}");
}

#[test]
fn snapping_keeps_the_cut_within_epsilon_of_the_path() {
    for eps in [0.01f32, 0.05, 0.1, 0.3] {
        let mut obj = sheet_object(10);
        let mut cutter = SurfaceCutter::new(CutParameters {
            snap_epsilon: eps,
            ..Default::default()
        });
        // Edge length 0.1 (diagonals 0.14): snapping moves a point at most eps × 0.142.
        straight_across(&mut obj, &mut cutter, 0.5085, eps * 0.1415 + 1e-4);
        assert_eq!(components(&obj), 2, "eps {eps}");
    }
}

#[test]
fn mid_node_cut_stays_on_the_path_and_splits_the_sheet() {
    let mut obj = sheet_object(8);
    let mut cutter = SurfaceCutter::new(CutParameters {
        mid_node: true,
        ..Default::default()
    });
    straight_across(&mut obj, &mut cutter, 0.47, 1e-4);
    assert_eq!(components(&obj), 2);
}

#[test]
fn stroke_stopping_inside_a_triangle_leaves_one_component_and_a_crack_tip() {
    let mut obj = sheet_object(10);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    let y = 0.537;
    let pts = line(Vec3::new(-0.1, y, 0.2), Vec3::new(0.555, y, 0.2), 50);
    run_stroke(
        &mut obj,
        &mut cutter,
        &pts,
        BLADE,
        &|p| (p.y - y).abs(),
        1e-4,
        true,
    );
    assert_eq!(components(&obj), 1);
    let tips = obj
        .nodes()
        .flags()
        .iter()
        .filter(|f| f.contains(NodeFlags::CRACK_TIP))
        .count();
    assert!(tips >= 1);
    // The opening never runs ahead of the tool: no node duplicated beyond x = 0.555.
    let r = obj.nodes().rest_positions();
    for i in obj.nodes().len()..0 {
        let _ = r[i];
    }
    let n = obj.nodes().len();
    let mut at: std::collections::HashMap<[u32; 3], usize> = std::collections::HashMap::new();
    for i in 0..n {
        *at.entry(r[i].to_array().map(f32::to_bits)).or_default() += 1;
    }
    for i in 0..n {
        if at[&r[i].to_array().map(f32::to_bits)] > 1 {
            assert!(r[i].x <= 0.555 + 1e-4, "duplicate at {} ahead of the tool", r[i]);
        }
    }
}

#[test]
fn stab_then_leave_through_an_edge_cuts_from_the_stab_point() {
    let mut obj = sheet_object(10);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    let y = 0.537;
    // Descend into the face at x = 0.43, then move along +x across the sheet's right edge.
    let mut pts = line(Vec3::new(0.43, y, 0.7), Vec3::new(0.43, y, 0.2), 10);
    pts.extend(line(Vec3::new(0.44, y, 0.2), Vec3::new(1.1, y, 0.2), 60));
    run_stroke(
        &mut obj,
        &mut cutter,
        &pts,
        BLADE,
        &|p| (p.y - y).abs(),
        1e-4,
        true,
    );
    assert_eq!(components(&obj), 1);
    assert_eq!(cutter.counters().skipped_cases(), 0, "{:?}", cutter.counters());
}

#[test]
fn curved_strokes_keep_every_invariant() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..3 {
        let amp: f32 = rng.random_range(0.05..0.2);
        let phase: f32 = rng.random_range(0.0..6.0);
        let y0: f32 = rng.random_range(0.35..0.65);
        let f = move |x: f32| y0 + amp * (std::f32::consts::TAU * x + phase).sin();
        let mut obj = sheet_object(12);
        let mut cutter = SurfaceCutter::new(CutParameters::default());
        let pts: Vec<Vec3> = (0..=150)
            .map(|i| {
                let x = -0.1 + 1.2 * i as f32 / 150.0;
                Vec3::new(x, f(x), 0.2)
            })
            .collect();
        // Distance to the polyline of blade samples (the swept surface is piecewise flat).
        let poly: Vec<Vec2> = pts.iter().map(|p| p.truncate()).collect();
        let dist = move |p: Vec3| -> f32 {
            let q = p.truncate();
            poly.windows(2)
                .map(|w| {
                    let d = w[1] - w[0];
                    let s = ((q - w[0]).dot(d) / d.length_squared()).clamp(0.0, 1.0);
                    (q - (w[0] + d * s)).length()
                })
                .fold(f32::MAX, f32::min)
        };
        // Direction-change re-meshes cut straight to the current sample: within the
        // tolerance (0.25 of an edge of 1/12) of the path.
        run_stroke(
            &mut obj,
            &mut cutter,
            &pts,
            BLADE,
            &dist,
            0.25 * 0.118 + 1e-3,
            true,
        );
        assert_eq!(
            components(&obj),
            2,
            "amp {amp} phase {phase} y0 {y0}: {:?}",
            cutter.counters()
        );
    }
}

#[test]
fn strokes_through_vertices_and_along_edges_never_corrupt_the_mesh() {
    // Along the grid line y = 0.5 (edges), then diagonally through grid vertices.
    for (from, to) in [
        (Vec3::new(-0.1, 0.5, 0.2), Vec3::new(1.1, 0.5, 0.2)),
        (Vec3::new(-0.1, 0.1, 0.2), Vec3::new(0.9, 1.1, 0.2)),
        (Vec3::new(0.3, -0.1, 0.2), Vec3::new(0.3, 1.1, 0.2)),
    ] {
        for eps in [0.0, 0.1] {
            let mut obj = sheet_object(10);
            let mut cutter = SurfaceCutter::new(CutParameters {
                snap_epsilon: eps,
                ..Default::default()
            });
            let pts = line(from, to, 97);
            let d = (to - from).truncate().normalize();
            let dist = move |p: Vec3| (p.truncate() - from.truncate()).perp_dot(d).abs();
            run_stroke(
                &mut obj,
                &mut cutter,
                &pts,
                BLADE,
                &dist,
                eps * 0.1415 + 1e-3,
                true,
            );
            assert!(components(&obj) <= 2);
        }
    }
}

#[test]
fn stroke_crossing_an_earlier_cut_splits_the_sheet_into_four() {
    let mut obj = sheet_object(10);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    straight_across(&mut obj, &mut cutter, 0.537, 1e-4);
    assert_eq!(components(&obj), 2);
    let x = 0.463;
    let pts = line(Vec3::new(x, -0.1, 0.2), Vec3::new(x, 1.1, 0.2), 90);
    let path = |p: Vec3| (p.y - 0.537).abs().min((p.x - x).abs());
    run_stroke(&mut obj, &mut cutter, &pts, BLADE, &path, 1e-4, true);
    assert_eq!(components(&obj), 4, "{:?}", cutter.counters());
}

/// The scissors T-junction on the liver: dynamics opened a cut, one lip moved
/// away, and a later stroke crossed only the other lip. The node it put on that lip lay
/// inside the far lip's edge at rest (a T-junction) unless the far lip gets it too.
#[test]
fn a_stroke_crossing_one_lip_of_an_opened_cut_keeps_the_mesh_conforming() {
    let mut obj = sheet_object(10);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    let y = 0.537;
    straight_across(&mut obj, &mut cutter, y, 1e-4);
    assert_eq!(components(&obj), 2);
    // The far side slides away (as dynamics would move it): the stroke below never
    // reaches its lip.
    let rest = obj.nodes().rest_positions().to_vec();
    let far: Vec<bool> = {
        let mut far = vec![false; rest.len()];
        for (_, t) in obj.triangles().iter() {
            if t.iter().map(|&n| rest[n as usize].y).sum::<f32>() / 3.0 > y {
                for n in t {
                    far[n as usize] = true;
                }
            }
        }
        far
    };
    for (i, p) in obj.parts_mut().nodes.positions_mut().iter_mut().enumerate() {
        if far[i] {
            p.y += 0.3;
        }
    }
    let x = 0.43;
    let pts = line(Vec3::new(x, -0.1, 0.2), Vec3::new(x, 0.62, 0.2), 60);
    let path = |p: Vec3| (p.y - y).abs().min((p.x - x).abs());
    run_stroke(&mut obj, &mut cutter, &pts, BLADE, &path, 1e-4, true);
    // The near side is cut from its border to its lip; the far side is untouched.
    assert_eq!(components(&obj), 3, "{:?}", cutter.counters());
}

#[test]
fn stroke_crossing_an_unfinished_cut_keeps_every_invariant() {
    let mut obj = sheet_object(10);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    let y = 0.537;
    let pts = line(Vec3::new(-0.1, y, 0.2), Vec3::new(0.62, y, 0.2), 60);
    let path = |p: Vec3| (p.y - y).abs().min((p.x - 0.463).abs());
    run_stroke(&mut obj, &mut cutter, &pts, BLADE, &path, 1e-4, true);
    let pts = line(Vec3::new(0.463, -0.1, 0.2), Vec3::new(0.463, 1.1, 0.2), 90);
    run_stroke(&mut obj, &mut cutter, &pts, BLADE, &path, 1e-4, true);
    // Left of the vertical cut the slit reaches the border (two pieces); right of it the
    // slit is a dead end (one piece).
    assert_eq!(components(&obj), 3, "{:?}", cutter.counters());
}

#[test]
fn layered_sheet_separates_along_the_cut_and_nowhere_else() {
    let mut obj = layered_sheet(8, 0.05);
    let springs_between = |o: &DeformableObject| {
        let f = o.nodes().flags();
        o.springs()
            .endpoints()
            .iter()
            .filter(|e| {
                f[e[0] as usize].contains(NodeFlags::SECOND_LAYER)
                    != f[e[1] as usize].contains(NodeFlags::SECOND_LAYER)
            })
            .count()
    };
    let before = springs_between(&obj);
    assert_eq!(components(&obj), 1);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    let y = 0.53;
    let pts = line(Vec3::new(-0.1, y, 0.2), Vec3::new(1.1, y, 0.2), 90);
    run_stroke(
        &mut obj,
        &mut cutter,
        &pts,
        BLADE,
        &|p| (p.y - y).abs(),
        1e-4,
        true,
    );
    // Two pieces, each still made of both layers joined by their own springs.
    assert_eq!(components(&obj), 2);
    let after = springs_between(&obj);
    assert!(after > before, "duplicated nodes keep their own vertical springs");
    // Every vertical spring joins nodes on the same side of the cut.
    let r = obj.nodes().rest_positions();
    for e in obj.springs().endpoints() {
        let (a, b) = (r[e[0] as usize], r[e[1] as usize]);
        assert!((a.y - y) * (b.y - y) >= -1e-6, "spring {e:?} crosses the cut");
    }
    // Every node keeps a vertical spring: an original node or a duplicate of one (at a grid
    // position), and every point the cut made on an edge, on each lip (joined to the other
    // layer's point on the partner edge, from the same side: the two pieces above). The
    // blade is vertical, so each such spring runs straight down.
    let (free, straight) = nodes_without_a_vertical_spring(&obj);
    assert!(free.is_empty(), "nodes without a vertical spring: {free:?}");
    assert!(straight, "a spring between the layers runs sideways");
    let on_grid = |p: Vec3| (p.truncate() * 8.0 - (p.truncate() * 8.0).round()).length() < 1e-4;
    let created: Vec<Vec3> = r.iter().copied().filter(|&p| !on_grid(p)).collect();
    assert!(
        created.iter().all(|p| (p.y - y).abs() < 1e-4),
        "a node off the cut"
    );
    // Both lips of both layers: 4 points per grid column crossed.
    assert!(created.len() >= 4 * 8, "{} cut points", created.len());
}

/// The nodes of `obj` with no spring to the other layer, and whether every spring between
/// the layers runs straight down (as a vertical blade cut them at rest).
fn nodes_without_a_vertical_spring(obj: &DeformableObject) -> (Vec<usize>, bool) {
    let f = obj.nodes().flags();
    let r = obj.nodes().rest_positions();
    let other =
        |a: usize, b: usize| f[a].contains(NodeFlags::SECOND_LAYER) != f[b].contains(NodeFlags::SECOND_LAYER);
    let mut has = vec![false; obj.nodes().len()];
    let mut straight = true;
    for e in obj.springs().endpoints() {
        let (a, b) = (e[0] as usize, e[1] as usize);
        if other(a, b) {
            has[a] = true;
            has[b] = true;
            straight &= (r[a] - r[b]).truncate().length() < 1e-4;
        }
    }
    ((0..has.len()).filter(|&i| !has[i]).collect(), straight)
}

#[test]
fn layered_stroke_crossing_an_unfinished_cut_keeps_both_layers_joined_off_the_cut() {
    // The strokes of `stroke_crossing_an_unfinished_cut_keeps_every_invariant` on two layers:
    // the same three pieces, each of both layers.
    let mut obj = layered_sheet(10, 0.05);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    let y = 0.537;
    let pts = line(Vec3::new(-0.1, y, 0.2), Vec3::new(0.62, y, 0.2), 60);
    let path = |p: Vec3| (p.y - y).abs().min((p.x - 0.463).abs());
    run_stroke(&mut obj, &mut cutter, &pts, BLADE, &path, 1e-4, true);
    let at = |o: &DeformableObject, i: usize, x: f32| {
        let r = o.nodes().rest_positions()[i];
        (r.x - x).abs() < 1e-4 && (r.y - y).abs() < 1e-4
    };
    // Every node joined to the other layer, straight down: also the face point where the
    // blade stopped inside a triangle, one per layer, each to the other (until only edge
    // points were linked, these two were not).
    let (free, straight) = nodes_without_a_vertical_spring(&obj);
    assert!(straight);
    assert!(free.is_empty(), "{free:?}");
    let tips: Vec<usize> = (0..obj.nodes().len()).filter(|&i| at(&obj, i, 0.62)).collect();
    assert_eq!(tips.len(), 2, "{tips:?}");
    let joined = |a: usize, b: usize| {
        obj.springs()
            .endpoints()
            .iter()
            .any(|e| (e[0] as usize, e[1] as usize) == (a, b) || (e[1] as usize, e[0] as usize) == (a, b))
    };
    assert!(joined(tips[0], tips[1]), "{tips:?}");
    let pts = line(Vec3::new(0.463, -0.1, 0.2), Vec3::new(0.463, 1.1, 0.2), 90);
    run_stroke(&mut obj, &mut cutter, &pts, BLADE, &path, 1e-4, true);
    assert_eq!(components(&obj), 3, "{:?}", cutter.counters());
    // Not joined: at the crossing, where each layer's point has four copies (one per
    // quadrant), one copy per layer, both in the same quadrant: the spring planned between
    // the layers' crossing points is re-attached at each split in turn, and at the first
    // layer's split for this cut its partner, on the first cut's lip, has an open fan over
    // both sides of this cut, whose mean direction gives the spring to one side only (see
    // docs/cutting.md, "Layered surfaces").
    let (free, straight) = nodes_without_a_vertical_spring(&obj);
    assert!(straight);
    assert_eq!(free.len(), 2, "{free:?}");
    assert!(free.iter().all(|&i| at(&obj, i, 0.463)), "{free:?}");
}

#[test]
fn injected_failure_leaves_the_object_exactly_as_before() {
    let mut obj = sheet_object(6);
    let before = obj.clone();
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    cutter.inject_failure = true;
    let y = 0.51;
    let q = Quat::IDENTITY;
    let pts = line(Vec3::new(-0.1, y, 0.2), Vec3::new(1.1, y, 0.2), 40);
    let mut failures = Vec::new();
    for w in pts.windows(2) {
        let hits = BLADE.sweep_hits(&obj, BLADE.active_edge(w[0], q), BLADE.active_edge(w[1], q));
        failures.extend(cutter.step(&mut obj, &hits, Vec3::ZERO).failures);
    }
    failures.extend(cutter.finish(&mut obj).failures);
    assert!(!failures.is_empty());
    assert!(failures.iter().all(|e| matches!(e, CutError::Injected { .. })));
    assert!(format!("{}", failures[0]).contains("Triangle"), "{}", failures[0]);
    assert_eq!(obj.nodes(), before.nodes());
    assert_eq!(obj.springs(), before.springs());
    assert_eq!(obj.triangles(), before.triangles());
    assert_eq!(obj.epoch(), before.epoch());
}

/// A crop of the real liver surface around a stroke, or `None` when the data is absent.
fn liver_crop() -> Option<DeformableObject> {
    let path = crate::test_data::find("liver_cgal_surface.obj")?;
    let text = std::fs::read_to_string(path).ok()?;
    let mut v = Vec::new();
    let mut f = Vec::new();
    for l in text.lines() {
        let mut it = l.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).filter_map(|s| s.parse().ok()).collect();
                v.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let c: Vec<u32> = it
                    .take(3)
                    .filter_map(|s| s.split('/').next()?.parse::<u32>().ok())
                    .collect();
                f.push([c[0] - 1, c[1] - 1, c[2] - 1]);
            }
            _ => {}
        }
    }
    // Keep the triangles inside a box around the stroke (top and bottom of the organ).
    let lo = Vec3::new(110.0, 95.0, 0.0);
    let hi = Vec3::new(150.0, 125.0, 400.0);
    let inside = |p: Vec3| p.cmpge(lo).all() && p.cmple(hi).all();
    let kept: Vec<[u32; 3]> = f
        .into_iter()
        .filter(|t| t.iter().all(|&i| inside(v[i as usize])))
        .collect();
    let mut map = std::collections::HashMap::new();
    let mut pos = Vec::new();
    let tris: Vec<[u32; 3]> = kept
        .iter()
        .map(|t| {
            t.map(|i| {
                *map.entry(i).or_insert_with(|| {
                    pos.push(v[i as usize]);
                    pos.len() as u32 - 1
                })
            })
        })
        .collect();
    Some(SurfaceBuilder::new(pos, tris).build().unwrap())
}

#[test]
fn stroke_on_the_real_liver_surface_keeps_every_invariant() {
    let Some(mut obj) = liver_crop() else { return };
    let mut cutter = SurfaceCutter::new(CutParameters {
        snap_epsilon: 0.05,
        ..Default::default()
    });
    let blade = Scalpel { length: 200.0 };
    let y = 110.3;
    let pts = line(Vec3::new(112.0, y, 250.0), Vec3::new(148.0, y, 250.0), 60);
    let c = Checks {
        mass: obj.total_mass(),
        area: obj.rest_measure(),
        path_tol: 0.05 * 3.0 + 1e-2,
    };
    let q = Quat::IDENTITY;
    for w in pts.windows(2) {
        let hits = blade.sweep_hits(&obj, blade.active_edge(w[0], q), blade.active_edge(w[1], q));
        let out = cutter.step(&mut obj, &hits, blade.sweep_normal((w[0], q), (w[1], q)));
        assert!(out.failures.is_empty(), "{:?}", out.failures);
        check_step(&obj, &c, &|p| (p.y - y).abs());
    }
    cutter.finish(&mut obj);
    check_step(&obj, &c, &|p| (p.y - y).abs());
    assert!(cutter.counters().primitives_cut >= 20, "{:?}", cutter.counters());
    // No flat triangle along an edge: the uncut crop's worst angle is 16.6°; snapping keeps
    // created triangles well away from degenerate (a rest frame rounded at the size of the
    // coordinates, ~100 mm from the origin here, left pieces of 1e-4° with a node on the
    // opposite edge).
    let worst = min_rest_angle_deg(&obj);
    assert!(worst > 1.0, "worst triangle at rest {worst}°");
}

/// The smallest interior angle at rest of any live triangle, in degrees.
fn min_rest_angle_deg(obj: &DeformableObject) -> f64 {
    let r = obj.nodes().rest_positions();
    obj.triangles()
        .iter()
        .map(|(_, t)| crate::mesh::quality::triangle_quality(t.map(|i| r[i as usize])).min_angle_deg)
        .fold(f64::INFINITY, f64::min)
}

/// Drives a closed wire polygon (`wire(step)`: its nodes at each step, every edge one
/// active edge) through `obj`, checking every invariant after every step. Returns the
/// cutter after `finish`.
fn drive_wire(obj: &mut DeformableObject, steps: usize, wire: &dyn Fn(usize) -> Vec<Vec3>) -> SurfaceCutter {
    let c0 = Checks {
        mass: obj.total_mass(),
        area: obj.rest_measure(),
        path_tol: f32::INFINITY,
    };
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    for i in 0..steps {
        let (w0, w1) = (wire(i), wire(i + 1));
        let n = w0.len();
        let (mut hits, mut normals) = (Vec::new(), Vec::new());
        for k in 0..n {
            let j = (k + 1) % n;
            let h = sweep_hits(obj, (w0[k], w0[j]), (w1[k], w1[j]));
            let nrm = (w1[j] - w1[k]).cross(w1[k] - w0[k]).normalize_or_zero();
            normals.extend(std::iter::repeat_n(nrm, h.len()));
            hits.extend(h);
        }
        let out = cutter.step_multi(obj, &hits, &normals);
        assert!(out.failures.is_empty(), "step {i}: {:?}", out.failures);
        check_step(obj, &c0, &|_| 0.0);
    }
    let out = cutter.finish(obj);
    assert!(out.failures.is_empty(), "finish: {:?}", out.failures);
    check_step(obj, &c0, &|_| 0.0);
    cutter
}

/// A regular `n`-gon of radius `r` about `centre`, its plane tilted by `tilt_deg` about x.
fn polygon(n: usize, centre: Vec3, r: f32, tilt_deg: f32) -> Vec<Vec3> {
    let rot = Quat::from_rotation_x(tilt_deg.to_radians());
    (0..n)
        .map(|k| {
            let a = std::f32::consts::TAU * k as f32 / n as f32;
            centre + rot * Vec3::new(r * a.cos(), r * a.sin(), 0.0)
        })
        .collect()
}

#[test]
fn a_tilted_wire_polygon_pushed_through_a_sheet_cuts_out_a_disc() {
    // A cookie cutter: the crossing point runs along each edge and passes from one edge
    // to the next at the shared wire nodes.
    for tilt in [1.5, 3.0, 10.0] {
        let mut obj = sheet_object(20);
        let z = |i: usize| 0.0613 - 0.12 * i as f32 / 60.0;
        let cutter = drive_wire(&mut obj, 60, &|i| {
            polygon(8, Vec3::new(0.5, 0.5, z(i)), 0.3, tilt)
        });
        assert_eq!(components(&obj), 2, "tilt {tilt}°: {:?}", cutter.counters());
    }
}

#[test]
fn a_tilted_wire_loop_closing_round_a_stalk_cuts_it_off() {
    // The loop cautery without its dynamics: 20 wire edges closing from radius 0.3 to
    // 0.03 round the polyp's stalk (radius 0.15), the loop's plane tilted. Each edge is a
    // chord that crosses the stalk twice; the two crossings of neighbouring edges meet
    // at their shared node.
    let tilt = 3.0;
    let m = crate::tool::polyp(1.0, 0.15, 0.5, 40);
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles).build().unwrap();
    let r = |i: usize| 0.3 - 0.27 * i as f32 / 150.0;
    let cutter = drive_wire(&mut obj, 150, &|i| {
        polygon(20, Vec3::new(0.0, 0.0, 0.261), r(i), tilt)
    });
    assert_eq!(components(&obj), 2, "tilt {tilt}°: {:?}", cutter.counters());
}

/// Reproduced in core: the loop cautery (push first, then cut once an edge's
/// push reaches the breaking force) closing round the polyp's stalk with its plane
/// tilted 3° leaves the polyp attached (22 lone crossings, 2 rejected crack-tip
/// re-meshes at step 173, 16 groups open after `finish`; the wire stalls at radius 0.06).
/// The same loop untilted, or tilted with breaking force 0 (every edge cuts from its
/// first contact, no pushing), and the kinematic wire of
/// `a_tilted_wire_loop_closing_round_a_stalk_cuts_it_off`, all detach it.
#[test]
fn a_tilted_loop_cautery_cuts_off_the_polyp() {
    use crate::collision::{Bvh, ExcludedFeatures};
    use crate::tool::{ContactParameters, LoopCautery, SurfaceCutOutput, Tool, ToolContact, ToolPose};
    let m = crate::tool::polyp(1.0, 0.15, 0.5, 40);
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles)
        .material(SpringMaterial {
            breaking_force: 0.02,
            ..SpringMaterial::default()
        })
        .build()
        .unwrap();
    obj.fix_nodes_where(|x| x.truncate().length() > 0.95);
    let mut bvh = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
    let params = ContactParameters::for_object(&obj);
    let mut cutter = SurfaceCutter::new(CutParameters::default());
    let mut tool = Tool::loop_cautery(LoopCautery::new(0.3));
    let mut contact = ToolContact::new();
    let (mut hits, mut normals) = (Vec::new(), Vec::new());
    for i in 0..=300 {
        let pose = ToolPose {
            position: Vec3::new(0.0, 0.0, 0.261),
            orientation: Quat::from_rotation_x(3f32.to_radians()),
            jaw: 1.0 - i as f32 / 300.0,
        };
        tool.set_pose(pose, 1e-3);
        hits.clear();
        normals.clear();
        contact.step(
            &tool,
            &mut obj,
            &mut bvh,
            &ExcludedFeatures::new(),
            &params,
            SurfaceCutOutput {
                hits: &mut hits,
                normals: &mut normals,
            },
        );
        tool.feel_contacts([&contact]);
        let out = cutter.step_multi(&mut obj, &hits, &normals);
        assert!(out.failures.is_empty(), "step {i}: {:?}", out.failures);
        obj.assert_well_formed();
        bvh = Bvh::build_triangles(obj.nodes().positions(), obj.triangles());
    }
    cutter.finish(&mut obj);
    obj.assert_well_formed();
    check_conforming(&obj).unwrap();
    assert_eq!(
        components(&obj),
        2,
        "{:?}, {} groups open",
        cutter.counters(),
        cutter.state().groups.len()
    );
}
