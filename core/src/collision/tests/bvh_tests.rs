//! BVH and swept queries against brute force: builds, refits, removal/insertion sequences.

use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::data::{load_obj, load_tetgen};
use crate::collision::{
    Aabb, BoundingVolume, Bvh, BvhParameters, ExcludedFeatures, Primitives, Sphere, SweptEdge, SweptHit,
    SweptQueryWorkspace, swept_hits, swept_hits_brute_force,
};
use crate::mesh::{ElementFlags, TetSet, TriangleSet};
use crate::scene::procedural;

fn rvec(rng: &mut ChaCha8Rng, lo: Vec3, hi: Vec3) -> Vec3 {
    let t = Vec3::new(rng.random::<f32>(), rng.random::<f32>(), rng.random::<f32>());
    lo + (hi - lo) * t
}

/// Sort key making hit lists comparable as sets.
fn key(h: &SweptHit) -> (u32, u8, u8) {
    match h {
        SweptHit::Edge {
            primitive,
            local_edge,
            ..
        } => (*primitive, 0, *local_edge),
        SweptHit::Face {
            primitive,
            local_face,
            ..
        } => (*primitive, 1, *local_face),
    }
}

fn sorted(mut v: Vec<SweptHit>) -> Vec<SweptHit> {
    v.sort_by_key(key);
    v
}

/// A random sweep around the box `[lo, hi]`: short moves, near misses and far jumps.
fn random_sweep(rng: &mut ChaCha8Rng, lo: Vec3, hi: Vec3, k: usize) -> SweptEdge {
    let ext = (hi - lo).max(Vec3::splat((hi - lo).max_element() * 0.1));
    let a0 = rvec(rng, lo - ext * 0.1, hi + ext * 0.1);
    let len = ext.length() * rng.random_range(0.02f32..0.3);
    let dir = rvec(rng, -Vec3::ONE, Vec3::ONE).normalize_or(Vec3::Z);
    let b0 = a0 + dir * len;
    let step = match k % 4 {
        0 => Vec3::ZERO,                         // at rest
        1 => rvec(rng, -ext * 0.02, ext * 0.02), // a small step
        2 => rvec(rng, -ext, ext),               // a far jump
        _ => rvec(rng, -ext * 0.2, ext * 0.2),
    };
    let twist = if k.is_multiple_of(3) {
        rvec(rng, -ext * 0.02, ext * 0.02)
    } else {
        Vec3::ZERO
    };
    SweptEdge::new(a0, b0, a0 + step, b0 + step + twist)
}

/// Runs `n` random sweeps: the BVH's hits equal brute force's, as sets and bit for bit.
fn check_against_brute_force<B: BoundingVolume, P: Primitives>(
    bvh: &Bvh<B>,
    positions: &[Vec3],
    prims: &P,
    excluded: &ExcludedFeatures,
    seed: u64,
    n: usize,
) -> usize {
    let lo = positions.iter().fold(Vec3::INFINITY, |a, &p| a.min(p));
    let hi = positions.iter().fold(Vec3::NEG_INFINITY, |a, &p| a.max(p));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut ws, mut got, mut want) = (SweptQueryWorkspace::new(), Vec::new(), Vec::new());
    let mut total = 0;
    let mut sweep = random_sweep(&mut rng, lo, hi, 0);
    for k in 0..n {
        // Every other query continues from the last pose (so the warm start is exercised).
        sweep = if k % 2 == 1 {
            let d = (hi - lo) * 0.01;
            let step = rvec(&mut rng, -d, d);
            SweptEdge::new(sweep.a1, sweep.b1, sweep.a1 + step, sweep.b1 + step)
        } else {
            random_sweep(&mut rng, lo, hi, k / 2)
        };
        swept_hits(bvh, positions, prims, excluded, &sweep, &mut ws, &mut got);
        swept_hits_brute_force(positions, prims, excluded, &sweep, &mut want);
        total += want.len();
        let (g, w) = (sorted(got.clone()), sorted(want.clone()));
        assert!(
            g == w,
            "sweep {k} {sweep:?}: bvh {} hits, brute force {}",
            g.len(),
            w.len()
        );
    }
    total
}

fn tri_set(m: &procedural::SurfaceMesh) -> TriangleSet {
    TriangleSet::from_elements(m.triangles.clone())
}

#[test]
fn sheet_and_ellipsoid_queries_equal_brute_force() {
    let m = procedural::sheet(20, 14, 2.0, 1.4);
    let tris = tri_set(&m);
    let bvh: Bvh = Bvh::build_triangles(&m.positions, &tris);
    bvh.assert_well_formed(&m.positions, &tris);
    let hits = check_against_brute_force(&bvh, &m.positions, &tris, &ExcludedFeatures::new(), 1, 400);
    assert!(hits > 200, "{hits}");
    let e = procedural::ellipsoid(Vec3::new(1.0, 0.7, 0.5), 3);
    let etris = tri_set(&e);
    let bvh: Bvh<Sphere> = Bvh::build_triangles(&e.positions, &etris);
    bvh.assert_well_formed(&e.positions, &etris);
    let hits = check_against_brute_force(&bvh, &e.positions, &etris, &ExcludedFeatures::new(), 2, 400);
    assert!(hits > 200, "{hits}");
}

#[test]
fn random_triangle_soup_queries_equal_brute_force_for_both_bounds() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let positions: Vec<Vec3> = (0..600).map(|_| rvec(&mut rng, Vec3::ZERO, Vec3::ONE)).collect();
    let tris: Vec<[u32; 3]> = (0..400)
        .map(|_| {
            let a = rng.random_range(0..600u32);
            let near = |rng: &mut ChaCha8Rng| (a as i64 + rng.random_range(-20i64..20)).clamp(0, 599) as u32;
            [a, near(&mut rng), near(&mut rng)]
        })
        .collect();
    let set = TriangleSet::from_elements(tris);
    let a: Bvh<Aabb> = Bvh::build(
        &positions,
        &set,
        BvhParameters {
            subtree_size: 64,
            ..Default::default()
        },
    );
    let s: Bvh<Sphere> = Bvh::build(
        &positions,
        &set,
        BvhParameters {
            subtree_size: 64,
            ..Default::default()
        },
    );
    a.assert_well_formed(&positions, &set);
    s.assert_well_formed(&positions, &set);
    assert!(a.subtree_count() > 1);
    check_against_brute_force(&a, &positions, &set, &ExcludedFeatures::new(), 3, 300);
    check_against_brute_force(&s, &positions, &set, &ExcludedFeatures::new(), 3, 300);
}

#[test]
fn tet_block_queries_equal_brute_force_after_deformation_and_refit() {
    let m = procedural::tet_block(6, 1.0);
    let tets = TetSet::from_elements(m.tets.clone());
    let params = BvhParameters {
        subtree_size: 128,
        ..Default::default()
    };
    let mut bvh: Bvh = Bvh::build(&m.positions, &tets, params);
    bvh.assert_well_formed(&m.positions, &tets);
    check_against_brute_force(&bvh, &m.positions, &tets, &ExcludedFeatures::new(), 4, 150);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut p = m.positions.clone();
    for round in 0..3 {
        for x in p.iter_mut() {
            *x += Vec3::new((x.y * 3.0).sin(), (x.z * 2.0).cos(), x.x * x.y) * 0.05
                + rvec(&mut rng, -Vec3::splat(0.01), Vec3::splat(0.01));
        }
        let mut serial = bvh.clone();
        serial.refit(&p, &tets, None);
        bvh.refit(&p, &tets, Some(&pool));
        assert!(
            serial == bvh,
            "1 and 2 threads must give the same hierarchy, bit for bit"
        );
        bvh.assert_well_formed(&p, &tets);
        check_against_brute_force(&bvh, &p, &tets, &ExcludedFeatures::new(), 10 + round, 100);
    }
}

#[test]
fn random_removal_and_insertion_keep_the_hierarchy_well_formed_and_exact() {
    let m = procedural::tet_block(5, 1.0);
    let mut tets = TetSet::from_elements(m.tets.clone());
    let p = m.positions.clone();
    let params = BvhParameters {
        subtree_size: 100,
        rebuild_ratio: 1e9,
    };
    let mut bvh: Bvh = Bvh::build(&p, &tets, params);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for cut in 0..12 {
        // One "cut": remove a few neighbouring tets, insert replacements under the same nodes.
        let centre = rng.random_range(0..tets.slot_count());
        for k in 0..rng.random_range(1..6usize) {
            let slot = (centre + k * 7) % tets.slot_count();
            if tets.remove(slot) {
                assert!(bvh.remove(slot as u32));
                bvh.assert_well_formed(&p, &tets);
            }
        }
        for _ in 0..rng.random_range(1..9usize) {
            let nodes = m.tets[rng.random_range(0..m.tets.len())];
            let slot = tets.insert(nodes, ElementFlags::CUT_CREATED);
            assert!(bvh.insert(slot as u32, tets.bounds(slot, &p)));
            bvh.assert_well_formed(&p, &tets);
        }
        let up = bvh.finish_update(&p, &tets);
        assert!(!up.rebuilt);
        bvh.assert_well_formed(&p, &tets);
        if cut % 3 == 0 {
            // A refit takes the inserted leaves' node copies; the result stays exact.
            bvh.refit(&p, &tets, None);
            bvh.assert_well_formed(&p, &tets);
        }
        check_against_brute_force(&bvh, &p, &tets, &ExcludedFeatures::new(), 100 + cut, 30);
    }
    assert!(!bvh.remove(u32::MAX) && !bvh.remove(1 << 30));
    assert!(!bvh.insert(u32::MAX, Aabb::empty()));
}

#[test]
fn emptying_and_refilling_a_hierarchy_works() {
    let m = procedural::sheet(3, 3, 1.0, 1.0);
    let mut tris = tri_set(&m);
    let mut bvh: Bvh = Bvh::build_triangles(&m.positions, &tris);
    for slot in 0..tris.slot_count() {
        tris.remove(slot);
        bvh.remove(slot as u32);
        bvh.assert_well_formed(&m.positions, &tris);
    }
    bvh.finish_update(&m.positions, &tris);
    assert_eq!(bvh.leaf_count(), 0);
    for t in &m.triangles {
        let slot = tris.insert(*t, ElementFlags::NONE);
        bvh.insert(slot as u32, tris.bounds(slot, &m.positions));
        bvh.assert_well_formed(&m.positions, &tris);
    }
    bvh.finish_update(&m.positions, &tris);
    check_against_brute_force(&bvh, &m.positions, &tris, &ExcludedFeatures::new(), 9, 100);
    // An empty set builds an empty hierarchy that answers nothing.
    let empty: Bvh = Bvh::build_triangles(&[], &TriangleSet::new());
    let mut out = vec![1];
    empty.query_aabb(Vec3::splat(-1e9), Vec3::splat(1e9), &mut out);
    assert!(out.is_empty());
}

#[test]
fn degraded_quality_triggers_a_rebuild() {
    let m = procedural::tet_block(6, 1.0);
    let mut tets = TetSet::from_elements(m.tets.clone());
    let mut bvh: Bvh = Bvh::build(
        &m.positions,
        &tets,
        BvhParameters {
            rebuild_ratio: 1.05,
            subtree_size: 256,
        },
    );
    let built = bvh.sah_cost();
    // Re-insert many tets with the insertion hint pointing far away from them.
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut rebuilt = false;
    for _ in 0..20 {
        for _ in 0..40 {
            let slot = rng.random_range(0..tets.slot_count());
            if tets.remove(slot) {
                bvh.remove(slot as u32);
                let far = (slot + tets.slot_count() / 2) % tets.slot_count();
                let s = tets.insert(m.tets[slot], ElementFlags::NONE);
                if tets.is_alive(far) {
                    bvh.remove(far as u32);
                    bvh.insert(far as u32, tets.bounds(far, &m.positions));
                }
                bvh.insert(s as u32, tets.bounds(s, &m.positions));
            }
        }
        let up = bvh.finish_update(&m.positions, &tets);
        bvh.assert_well_formed(&m.positions, &tets);
        if up.rebuilt {
            rebuilt = true;
            assert!(up.quality_ratio.unwrap() > 1.05);
            assert!((bvh.sah_cost() - built).abs() / built < 0.2);
        }
    }
    assert!(rebuilt, "quality {}", bvh.quality_ratio());
}

#[test]
fn excluded_features_are_never_reported() {
    let m = procedural::tet_block(4, 1.0);
    let tets = TetSet::from_elements(m.tets.clone());
    let bvh: Bvh = Bvh::build_tets(&m.positions, &tets);
    let mut ex = ExcludedFeatures::new();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for _ in 0..120 {
        let slot = rng.random_range(0..tets.slot_count()) as u32;
        if rng.random_range(0..2) == 0 {
            ex.exclude_edge(slot, rng.random_range(0..6));
        } else {
            ex.exclude_face(slot, rng.random_range(0..4));
        }
    }
    check_against_brute_force(&bvh, &m.positions, &tets, &ex, 14, 200);
    // A blade sweeping through the whole block reports no excluded feature.
    let sweep = SweptEdge::new(
        Vec3::new(-0.1, 0.5, 1.1),
        Vec3::new(-0.1, 0.5, -0.1),
        Vec3::new(1.1, 0.45, 1.1),
        Vec3::new(1.1, 0.45, -0.1),
    );
    let (mut ws, mut out) = (SweptQueryWorkspace::new(), Vec::new());
    swept_hits(&bvh, &m.positions, &tets, &ex, &sweep, &mut ws, &mut out);
    assert!(out.len() > 100);
    for h in &out {
        let mask = ex.mask(h.primitive());
        match h {
            SweptHit::Edge { local_edge, .. } => {
                assert_eq!(mask & ExcludedFeatures::edge_bit(*local_edge as usize), 0)
            }
            SweptHit::Face { local_face, .. } => {
                assert_eq!(mask & ExcludedFeatures::face_bit(*local_face as usize), 0)
            }
        }
    }
    // Triangle edges flagged in ElementFlags are excluded too.
    let s = procedural::sheet(4, 4, 1.0, 1.0);
    let mut tris = tri_set(&s);
    for i in 0..tris.slot_count() {
        tris.set_flags(i, ElementFlags::excluded(i % 3));
    }
    let bvh: Bvh = Bvh::build_triangles(&s.positions, &tris);
    let sweep = SweptEdge::new(
        Vec3::new(-0.1, 0.37, 0.5),
        Vec3::new(-0.1, 0.37, -0.5),
        Vec3::new(1.1, 0.41, 0.5),
        Vec3::new(1.1, 0.41, -0.5),
    );
    swept_hits(
        &bvh,
        &s.positions,
        &tris,
        &ExcludedFeatures::new(),
        &sweep,
        &mut ws,
        &mut out,
    );
    assert!(!out.is_empty());
    for h in &out {
        if let SweptHit::Edge {
            primitive,
            local_edge,
            ..
        } = h
        {
            assert_ne!(*local_edge as u32, primitive % 3);
        }
    }
}

#[test]
fn shared_edges_are_reported_once_per_primitive() {
    let s = procedural::sheet(6, 6, 1.0, 1.0);
    let tris = tri_set(&s);
    let bvh: Bvh = Bvh::build_triangles(&s.positions, &tris);
    // A vertical blade crossing the sheet along y = 0.52 (no vertex hit).
    let sweep = SweptEdge::new(
        Vec3::new(-0.1, 0.52, 0.5),
        Vec3::new(-0.1, 0.52, -0.5),
        Vec3::new(1.1, 0.52, 0.5),
        Vec3::new(1.1, 0.52, -0.5),
    );
    let (mut ws, mut out) = (SweptQueryWorkspace::new(), Vec::new());
    swept_hits(
        &bvh,
        &s.positions,
        &tris,
        &ExcludedFeatures::new(),
        &sweep,
        &mut ws,
        &mut out,
    );
    let mut by_edge = std::collections::HashMap::new();
    for h in &out {
        if let SweptHit::Edge {
            primitive,
            local_edge,
            crossing,
        } = h
        {
            let t = tris.get(*primitive as usize);
            let e = crate::mesh::geometry::TRI_EDGES[*local_edge as usize];
            let (a, b) = (t[e[0]].min(t[e[1]]), t[e[0]].max(t[e[1]]));
            by_edge
                .entry((a, b))
                .or_insert_with(Vec::new)
                .push(crossing.point);
        }
    }
    assert!(by_edge.len() > 6);
    for (edge, points) in &by_edge {
        let interior = s.positions[edge.0 as usize].x > 0.0 || s.positions[edge.1 as usize].x > 0.0;
        assert!(points.len() <= 2, "{edge:?}");
        // Both triangles sharing an edge see the same crossing point, bit for bit.
        assert!(
            points.windows(2).all(|w| w[0] == w[1]),
            "{edge:?} {points:?} {interior}"
        );
    }
}

#[test]
fn far_jumps_visit_only_primitives_near_the_swept_surface() {
    let s = procedural::sheet(100, 100, 1.0, 1.0);
    let tris = tri_set(&s);
    let bvh: Bvh = Bvh::build_triangles(&s.positions, &tris);
    // A vertical blade jumping diagonally across the whole sheet in one sample.
    let sweep = SweptEdge::new(
        Vec3::new(0.0, 0.0, 0.1),
        Vec3::new(0.0, 0.0, -0.1),
        Vec3::new(1.0, 1.0, 0.1),
        Vec3::new(1.0, 1.0, -0.1),
    );
    let (mut ws, mut out, mut want) = (SweptQueryWorkspace::new(), Vec::new(), Vec::new());
    swept_hits(
        &bvh,
        &s.positions,
        &tris,
        &ExcludedFeatures::new(),
        &sweep,
        &mut ws,
        &mut out,
    );
    swept_hits_brute_force(&s.positions, &tris, &ExcludedFeatures::new(), &sweep, &mut want);
    assert_eq!(sorted(out.clone()), sorted(want));
    let n = tris.len() as u32;
    assert!(
        ws.counters.candidates < n / 20,
        "{} of {n} tested",
        ws.counters.candidates
    );
    assert!(
        ws.counters.nodes_visited < 2 * n / 20,
        "{} nodes visited",
        ws.counters.nodes_visited
    );
    // The same query again starts from the primitives hit, tests the same primitives (the
    // hit ones first, then their leaf mates the traversal reaches), and finds the same set.
    let first = sorted(out.clone());
    let tested = ws.counters.candidates + ws.counters.warm_tested;
    let hit_primitives = ws.last_hit().len() as u32;
    swept_hits(
        &bvh,
        &s.positions,
        &tris,
        &ExcludedFeatures::new(),
        &sweep,
        &mut ws,
        &mut out,
    );
    assert_eq!(ws.counters.warm_tested, hit_primitives);
    assert_eq!(ws.counters.candidates + ws.counters.warm_tested, tested);
    assert_eq!(sorted(out), first);
}

#[test]
fn bad_input_does_not_panic() {
    let s = procedural::sheet(4, 4, 1.0, 1.0);
    let tris = tri_set(&s);
    let mut bvh: Bvh = Bvh::build_triangles(&s.positions, &tris);
    // Too few positions: leaves get empty bounds, queries return nothing for them.
    bvh.refit(&s.positions[..3], &tris, None);
    assert!(bvh.check_well_formed(&s.positions, &tris).is_err());
    let (mut ws, mut out) = (SweptQueryWorkspace::new(), Vec::new());
    let nan = SweptEdge::new(Vec3::NAN, Vec3::ONE, Vec3::ZERO, Vec3::ONE);
    swept_hits(
        &bvh,
        &s.positions[..3],
        &tris,
        &ExcludedFeatures::new(),
        &nan,
        &mut ws,
        &mut out,
    );
    assert!(out.is_empty());
    let mut p = s.positions.clone();
    p[4] = Vec3::NAN;
    bvh.refit(&p, &tris, None);
    let sweep = SweptEdge::new(
        Vec3::new(-0.1, 0.5, 0.5),
        Vec3::new(-0.1, 0.5, -0.5),
        Vec3::new(1.1, 0.5, 0.5),
        Vec3::new(1.1, 0.5, -0.5),
    );
    swept_hits(
        &bvh,
        &p,
        &tris,
        &ExcludedFeatures::new(),
        &sweep,
        &mut ws,
        &mut out,
    );
    // Removing a slot the BVH never held is refused.
    assert!(!bvh.remove(10_000));
}

#[test]
fn real_liver_meshes_queries_equal_brute_force() {
    let Some((p, tets)) = load_tetgen("liver_tet_25k") else {
        return;
    };
    let tets = TetSet::from_elements(tets);
    let bvh: Bvh = Bvh::build_tets(&p, &tets);
    bvh.assert_well_formed(&p, &tets);
    let hits = check_against_brute_force(&bvh, &p, &tets, &ExcludedFeatures::new(), 30, 12);
    assert!(hits > 0);
    if let Some((sp, st)) = load_obj("liver_cgal_surface.obj") {
        let tris = TriangleSet::from_elements(st);
        let bvh: Bvh<Sphere> = Bvh::build_triangles(&sp, &tris);
        bvh.assert_well_formed(&sp, &tris);
        check_against_brute_force(&bvh, &sp, &tris, &ExcludedFeatures::new(), 31, 10);
    }
}

/// Every feature tested with the bare narrow functions, no prefilter, no BVH.
fn unfiltered_hits(p: &[Vec3], tets: &TetSet, sweep: &SweptEdge) -> Vec<SweptHit> {
    use crate::collision::{edge_vs_swept, segment_vs_triangle};
    use crate::mesh::geometry::{TET_EDGES, TET_FACES};
    let mut out = Vec::new();
    for (i, t) in tets.iter() {
        let c = t.map(|k| p[k as usize]);
        for (k, e) in TET_EDGES.iter().enumerate() {
            if let Some(crossing) = edge_vs_swept(c[e[0]], c[e[1]], sweep) {
                out.push(SweptHit::Edge {
                    primitive: i as u32,
                    local_edge: k as u8,
                    crossing,
                });
            }
        }
        for (k, f) in TET_FACES.iter().enumerate() {
            if let Some(pierce) = segment_vs_triangle(sweep.a1, sweep.b1, [c[f[0]], c[f[1]], c[f[2]]]) {
                out.push(SweptHit::Face {
                    primitive: i as u32,
                    local_face: k as u8,
                    pierce,
                });
            }
        }
    }
    out
}

#[test]
fn the_prefilter_never_drops_an_exact_hit() {
    let m = procedural::tet_block(5, 1.0);
    let tets = TetSet::from_elements(m.tets.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    let mut want = Vec::new();
    for k in 0..120 {
        let sweep = if k % 3 == 0 {
            // Grid-aligned blades: through nodes, along edges and faces of the tets.
            let x = rng.random_range(0..=5) as f32 / 5.0;
            let y = rng.random_range(0..=5) as f32 / 5.0;
            let dy = rng.random_range(0..=2) as f32 / 5.0;
            SweptEdge::new(
                Vec3::new(x, y, 1.2),
                Vec3::new(x, y, -0.2),
                Vec3::new(x, y + dy, 1.2),
                Vec3::new(x, y + dy, -0.2),
            )
        } else {
            random_sweep(&mut rng, Vec3::ZERO, Vec3::ONE, k)
        };
        swept_hits_brute_force(&m.positions, &tets, &ExcludedFeatures::new(), &sweep, &mut want);
        assert!(
            sorted(want.clone()) == sorted(unfiltered_hits(&m.positions, &tets, &sweep)),
            "sweep {k}"
        );
    }
}

#[test]
fn an_element_replaced_in_place_is_reported_until_reinserted() {
    let m = procedural::tet_block(3, 1.0);
    let mut tets = TetSet::from_elements(m.tets.clone());
    let mut bvh: Bvh = Bvh::build_tets(&m.positions, &tets);
    tets.replace(5, m.tets[40]);
    assert_eq!(
        bvh.check_well_formed(&m.positions, &tets),
        Err(crate::collision::BvhError::StaleLeafNodes { slot: 5 })
    );
    bvh.insert(5, tets.bounds(5, &m.positions));
    bvh.finish_update(&m.positions, &tets);
    bvh.refit(&m.positions, &tets, None);
    bvh.assert_well_formed(&m.positions, &tets);
    check_against_brute_force(&bvh, &m.positions, &tets, &ExcludedFeatures::new(), 50, 40);
}

/// Grid-aligned sweeps over the unit block (through nodes, along edges, in face planes) and
/// random ones, as in `the_prefilter_never_drops_an_exact_hit`.
/// [`block_sweep`] over `tet_block(5)`, with the active edge at t shortened to a random
/// part of itself every fourth sweep (its ends then lie inside the block: the end caps).
fn capped_block_sweep(rng: &mut ChaCha8Rng, k: usize) -> SweptEdge {
    let mut sweep = block_sweep(rng, k, 5);
    if k % 4 == 1 {
        let (a, b) = (sweep.a1, sweep.b1);
        sweep.a1 = a.lerp(b, rng.random_range(0.0..0.5));
        sweep.b1 = a.lerp(b, rng.random_range(0.5..1.0));
    }
    sweep
}

fn block_sweep(rng: &mut ChaCha8Rng, k: usize, cells: usize) -> SweptEdge {
    let g = cells as f32;
    if k.is_multiple_of(3) {
        let x = rng.random_range(0..=cells) as f32 / g;
        let y = rng.random_range(0..=cells) as f32 / g;
        let dy = rng.random_range(0..=2) as f32 / g;
        let dx = if k.is_multiple_of(2) {
            0.0
        } else {
            rng.random_range(0..=1) as f32 / g
        };
        SweptEdge::new(
            Vec3::new(x, y, 1.2),
            Vec3::new(x, y, -0.2),
            Vec3::new(x + dx, y + dy, 1.2),
            Vec3::new(x + dx, y + dy, -0.2),
        )
    } else {
        random_sweep(rng, Vec3::ZERO, Vec3::ONE, k)
    }
}

#[test]
fn batched_narrow_phase_equals_the_per_primitive_path_with_duplicated_nodes_and_exclusions() {
    // Every other tet gets its own copies of its nodes at the same positions (as a cut
    // leaves them), so edges with equal endpoints have different node pairs; some tets
    // exclude features of edges their neighbours share.
    let m = procedural::tet_block(4, 1.0);
    let mut positions = m.positions.clone();
    let mut elements = m.tets.clone();
    for (i, t) in elements.iter_mut().enumerate() {
        if i % 2 == 1 {
            for n in t.iter_mut() {
                positions.push(positions[*n as usize]);
                *n = (positions.len() - 1) as u32;
            }
        }
    }
    let tets = TetSet::from_elements(elements);
    let bvh: Bvh = Bvh::build_tets(&positions, &tets);
    bvh.assert_well_formed(&positions, &tets);
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut ex = ExcludedFeatures::new();
    for _ in 0..60 {
        let slot = rng.random_range(0..tets.slot_count()) as u32;
        ex.exclude_edge(slot, rng.random_range(0..6));
    }
    let none = ExcludedFeatures::new();
    let (mut ws, mut got, mut want) = (SweptQueryWorkspace::new(), Vec::new(), Vec::new());
    let mut hits = 0;
    for k in 0..150 {
        let sweep = block_sweep(&mut rng, k, 4);
        for excluded in [&none, &ex] {
            swept_hits(&bvh, &positions, &tets, excluded, &sweep, &mut ws, &mut got);
            swept_hits_brute_force(&positions, &tets, excluded, &sweep, &mut want);
            assert!(sorted(got.clone()) == sorted(want.clone()), "sweep {k}");
        }
        swept_hits(&bvh, &positions, &tets, &none, &sweep, &mut ws, &mut got);
        assert!(
            sorted(got.clone()) == sorted(unfiltered_hits(&positions, &tets, &sweep)),
            "sweep {k}: the batched early outs dropped an exact hit"
        );
        hits += got.len();
    }
    assert!(hits > 1000, "{hits}");
    // Shared edges are tested once: fewer exact tests than edge features tested.
    let sweep = SweptEdge::new(
        Vec3::new(-0.1, 0.5, 1.1),
        Vec3::new(-0.1, 0.5, -0.1),
        Vec3::new(1.1, 0.45, 1.1),
        Vec3::new(1.1, 0.45, -0.1),
    );
    let plain = TetSet::from_elements(m.tets.clone());
    let bvh: Bvh = Bvh::build_tets(&m.positions, &plain);
    swept_hits(&bvh, &m.positions, &plain, &none, &sweep, &mut ws, &mut got);
    let edge_hits = got.iter().filter(|h| matches!(h, SweptHit::Edge { .. })).count() as u32;
    assert!(
        ws.counters.edge_tests > 0 && ws.counters.edge_tests * 2 < edge_hits,
        "{:?}",
        ws.counters
    );
}

#[test]
fn the_active_edge_filter_skips_only_tets_whose_faces_the_active_edge_cannot_pierce() {
    // Grid-aligned sweeps (the active edge through nodes, along edges, in face planes) and
    // random ones, plus short active edges ending inside the block (the end caps): whenever
    // the filter says the active edge misses a tet, the unfiltered exact test pierces none
    // of its faces; and it does skip tets, pierced ones being found beside them.
    use crate::collision::{SweepTest, segment_vs_triangle};
    use crate::mesh::geometry::TET_FACES;
    let m = procedural::tet_block(5, 1.0);
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let (mut skipped, mut pierced, mut kept) = (0, 0, 0);
    for k in 0..240 {
        let sweep = capped_block_sweep(&mut rng, k);
        let test = SweepTest::new(&sweep);
        for t in &m.tets {
            let c = t.map(|n| m.positions[n as usize]);
            let hit = TET_FACES
                .iter()
                .any(|f| segment_vs_triangle(sweep.a1, sweep.b1, [c[f[0]], c[f[1]], c[f[2]]]).is_some());
            if test.misses_active_edge(&c) {
                assert!(!hit, "sweep {k} {sweep:?}: tet {t:?} skipped but pierced");
                skipped += 1;
            } else if hit {
                pierced += 1;
            } else {
                kept += 1;
            }
        }
    }
    assert!(
        skipped > 4 * (pierced + kept) && pierced > 1000,
        "{skipped} {pierced} {kept}"
    );
}

#[test]
fn the_node_codes_give_the_per_point_filters_decisions() {
    // The batched narrow phase decides from each node's one-byte code (computed once per
    // query): whether an edge may cross the swept surface and whether a tet keeps apart from
    // the active edge must be exactly the decisions of the per-point filters, on grid-aligned
    // sweeps (nodes on the planes, inside the margins) and random ones.
    use crate::collision::SweepTest;
    use crate::mesh::geometry::TET_EDGES;
    let m = procedural::tet_block(5, 1.0);
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let (mut crossing, mut apart, mut tets) = (0, 0, 0);
    for k in 0..120 {
        let sweep = capped_block_sweep(&mut rng, k);
        let test = SweepTest::new(&sweep);
        for t in &m.tets {
            let c = t.map(|n| m.positions[n as usize]);
            let sides = c.map(|x| test.sides_fast(x));
            let codes = c.map(|x| test.node_code(x));
            for e in TET_EDGES {
                let want = SweepTest::edge_may_cross(sides[e[0]], sides[e[1]]);
                assert_eq!(
                    SweepTest::codes_may_cross(codes[e[0]], codes[e[1]]),
                    want,
                    "sweep {k}: {t:?}"
                );
                crossing += want as usize;
            }
            let s1 = sides[0][1];
            let want = (s1 != 0 && sides.iter().all(|x| x[1] == s1)) || test.misses_active_edge(&c);
            let all = codes.iter().fold(u8::MAX, |a, &x| a & x);
            assert_eq!(SweepTest::codes_apart(all), want, "sweep {k}: {t:?}");
            apart += want as usize;
            tets += 1;
        }
    }
    // Both answers occur often.
    assert!(
        crossing > 1000 && crossing < 6 * tets - 1000,
        "{crossing} of {}",
        6 * tets
    );
    assert!(apart > 1000 && apart < tets - 1000, "{apart} of {tets}");
}

#[test]
fn the_prepared_box_test_answers_as_intersects_aabb() {
    // Boxes and query boxes from a few special values (signed zeros, infinities, NaNs of
    // both signs) and near ones, so that every lane compares equal, less, greater and
    // unordered: the two-load test of a prepared box answers as the six comparisons.
    use crate::collision::PreparedBox;
    let specials = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        0.5,
        0.500_000_06,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
        -f32::NAN,
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(53);
    let pick = |rng: &mut ChaCha8Rng| {
        if rng.random_range(0..4) == 0 {
            rng.random_range(-1.0..1.0)
        } else {
            specials[rng.random_range(0..specials.len())]
        }
    };
    let v = |rng: &mut ChaCha8Rng| Vec3::new(pick(rng), pick(rng), pick(rng));
    // Mostly ordered corners (else few boxes overlap).
    let corners = |rng: &mut ChaCha8Rng| {
        let (a, b) = (v(rng), v(rng));
        if rng.random_range(0..4) == 0 {
            (a, b)
        } else {
            (a.min(b), a.max(b))
        }
    };
    let (mut yes, mut no) = (0, 0);
    for _ in 0..200_000 {
        let (lo, hi) = corners(&mut rng);
        let b = Aabb::new(lo, hi);
        let (min, max) = corners(&mut rng);
        let want = b.intersects_aabb(min, max);
        assert_eq!(
            b.intersects_box(&PreparedBox::new(min, max)),
            want,
            "{b:?} {min} {max}"
        );
        let s = Sphere {
            center: b.min,
            radius: b.max.x,
        };
        assert_eq!(
            s.intersects_box(&PreparedBox::new(min, max)),
            s.intersects_aabb(min, max)
        );
        yes += want as usize;
        no += !want as usize;
    }
    assert!(yes > 2_000 && no > 2_000, "{yes} {no}");
}

#[test]
fn the_lane_wise_prepared_triangle_test_answers_as_the_scalar_one() {
    // Random boxes against random and degenerate triangles (points, segments, huge and
    // tiny), many of them straddling the triangle's plane within the slack, and boxes
    // with infinite or NaN corners.
    use crate::collision::PreparedTriangle;
    let mut rng = ChaCha8Rng::seed_from_u64(59);
    let (mut yes, mut no) = (0, 0);
    for k in 0..100_000 {
        let s = [1e-3f32, 1.0, 1e3][k % 3];
        let a = rvec(&mut rng, Vec3::splat(-s), Vec3::splat(s));
        let mut tri = [
            a,
            rvec(&mut rng, Vec3::splat(-s), Vec3::splat(s)),
            rvec(&mut rng, Vec3::splat(-s), Vec3::splat(s)),
        ];
        match k % 7 {
            0 => tri[2] = tri[1],
            1 => tri = [a; 3],
            2 => tri[2] = tri[0].lerp(tri[1], 0.5),
            _ => {}
        }
        let t = PreparedTriangle::new(tri);
        // A box around a point of the triangle's plane (near it), of random extents.
        let p = tri[0].lerp(tri[1], rng.random()).lerp(tri[2], rng.random())
            + rvec(&mut rng, Vec3::splat(-1.0), Vec3::ONE) * s * [0.0, 1e-6, 1e-2, 1.0][k % 4];
        let e = rvec(&mut rng, Vec3::ZERO, Vec3::splat(s)) * [1e-7, 1e-3, 1.0][k % 3];
        let mut b = Aabb::new(p - e, p + e);
        match k % 53 {
            0 => b.max.x = f32::INFINITY,
            1 => b.min.y = f32::NEG_INFINITY,
            2 => b.min.z = f32::NAN,
            3 => b.max.y = f32::NAN,
            _ => {}
        }
        let want = b.intersects_prepared_reference(&t);
        assert_eq!(b.intersects_prepared(&t), want, "{b:?} {tri:?}");
        yes += want as usize;
        no += !want as usize;
    }
    assert!(yes > 10_000 && no > 10_000, "{yes} {no}");
}

#[test]
fn the_lane_wise_node_code_gives_the_bits_of_the_plane_by_plane_one() {
    // `node_code` tests four planes side by side; each lane must give the bits of the
    // scalar tests: on grid nodes (on the planes, inside the margins) under grid-aligned
    // and random sweeps, on points just off the sweep's corners (at the margins' edges), and
    // on non-finite points.
    use crate::collision::SweepTest;
    let m = procedural::tet_block(5, 1.0);
    let mut rng = ChaCha8Rng::seed_from_u64(47);
    let mut seen = [0usize; 8];
    for k in 0..200 {
        let sweep = capped_block_sweep(&mut rng, k);
        let test = SweepTest::new(&sweep);
        let corners = [sweep.a0, sweep.b0, sweep.a1, sweep.b1];
        let mut points = m.positions.clone();
        for c in corners {
            for _ in 0..8 {
                let e = rng.random_range(-20.0f32..20.0) * f32::EPSILON;
                points.push(c + rvec(&mut rng, Vec3::splat(-1.0), Vec3::ONE) * e);
            }
        }
        points.extend([
            Vec3::NAN,
            Vec3::INFINITY,
            Vec3::NEG_INFINITY,
            Vec3::new(0.5, f32::NAN, 0.5),
        ]);
        for x in points {
            let code = test.node_code(x);
            assert_eq!(
                code,
                test.node_code_reference(x),
                "sweep {k} {sweep:?}: point {x}"
            );
            for (b, n) in seen.iter_mut().enumerate() {
                *n += (code >> b & 1) as usize;
            }
        }
    }
    // Every bit is set somewhere, and cleared somewhere.
    assert!(seen.iter().all(|&n| n > 100 && n < 200 * 220 - 100), "{seen:?}");
}

#[test]
fn batched_narrow_phase_equals_the_per_primitive_path_on_grid_aligned_sheet_sweeps() {
    let s = procedural::sheet(5, 5, 1.0, 1.0);
    let tris = tri_set(&s);
    let bvh: Bvh = Bvh::build_triangles(&s.positions, &tris);
    let mut rng = ChaCha8Rng::seed_from_u64(78);
    let (mut ws, mut got, mut want) = (SweptQueryWorkspace::new(), Vec::new(), Vec::new());
    let mut hits = 0;
    for k in 0..150 {
        // The sheet lies in z = 0: lift the blade so it ends in the sheet's plane sometimes.
        let mut sweep = block_sweep(&mut rng, k, 5);
        if k % 5 == 0 {
            sweep.b0.z = 0.0;
            sweep.b1.z = 0.0;
        }
        swept_hits(
            &bvh,
            &s.positions,
            &tris,
            &ExcludedFeatures::new(),
            &sweep,
            &mut ws,
            &mut got,
        );
        swept_hits_brute_force(&s.positions, &tris, &ExcludedFeatures::new(), &sweep, &mut want);
        assert!(sorted(got.clone()) == sorted(want.clone()), "sweep {k} {sweep:?}");
        hits += got.len();
    }
    assert!(hits > 200, "{hits}");
}

/// Every node's bounds recomputed from scratch, bottom-up, from the primitives (the
/// reference the flat refit sweep must reproduce exactly).
fn reference_bounds<B: BoundingVolume, P: Primitives>(bvh: &Bvh<B>, p: &[Vec3], prims: &P) -> Vec<Vec<B>> {
    use crate::collision::bvh::LEAF;
    bvh.subtrees
        .iter()
        .map(|t| {
            fn rec<B: BoundingVolume, P: Primitives>(
                t: &crate::collision::bvh::Tree<B>,
                n: u32,
                p: &[Vec3],
                prims: &P,
                out: &mut Vec<B>,
            ) -> B {
                let [l, r] = t.children[n as usize];
                let b = if l & LEAF != 0 {
                    t.leaves[(l & !LEAF) as usize]
                        .held()
                        .iter()
                        .fold(B::empty(), |b, &s| b.merge(&prims.bounds(s as usize, p)))
                } else {
                    rec(t, l, p, prims, out).merge(&rec(t, r, p, prims, out))
                };
                out[n as usize] = b;
                b
            }
            let mut out = t.bounds.clone();
            if t.root != crate::ids::INVALID {
                rec(t, t.root, p, prims, &mut out);
            }
            out
        })
        .collect()
}

#[test]
fn the_flat_refit_equals_a_recursive_refit_after_mutations_for_both_bounds() {
    fn run<B: BoundingVolume>() {
        let m = procedural::tet_block(5, 1.0);
        let mut tets = TetSet::from_elements(m.tets.clone());
        let mut p = m.positions.clone();
        let params = BvhParameters {
            subtree_size: 64,
            rebuild_ratio: 1e9,
        };
        let mut bvh: Bvh<B> = Bvh::build(&p, &tets, params);
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for round in 0..8 {
            for x in p.iter_mut() {
                *x += rvec(&mut rng, Vec3::splat(-0.05), Vec3::splat(0.05));
            }
            for _ in 0..rng.random_range(0..5usize) {
                let slot = rng.random_range(0..tets.slot_count());
                if tets.remove(slot) {
                    assert!(bvh.remove(slot as u32));
                }
            }
            for _ in 0..rng.random_range(0..5usize) {
                let nodes = m.tets[rng.random_range(0..m.tets.len())];
                let slot = tets.insert(nodes, ElementFlags::CUT_CREATED);
                assert!(bvh.insert(slot as u32, tets.bounds(slot, &p)));
            }
            bvh.finish_update(&p, &tets);
            let mut serial = bvh.clone();
            serial.refit(&p, &tets, None);
            bvh.refit(&p, &tets, Some(&pool));
            bvh.assert_well_formed(&p, &tets);
            let want = reference_bounds(&bvh, &p, &tets);
            for (s, t) in bvh.subtrees.iter().enumerate() {
                // Exactly the recursive bounds (up to the sign of zero: compare as values),
                // and the same bits on 1 and 2 threads.
                assert_eq!(t.bounds, want[s], "{} round {round} subtree {s}", B::NAME);
                assert_eq!(
                    format!("{:?}", t.bounds),
                    format!("{:?}", serial.subtrees[s].bounds),
                    "{} round {round}",
                    B::NAME
                );
            }
        }
    }
    run::<Aabb>();
    run::<Sphere>();
}

#[test]
fn a_slot_given_to_the_bvh_before_the_element_set_is_bounded_once_it_exists() {
    let m = procedural::tet_block(2, 1.0);
    let mut tets = TetSet::from_elements(m.tets.clone());
    let p = m.positions.clone();
    let mut bvh: Bvh = Bvh::build_tets(&p, &tets);
    let next = tets.slot_count() as u32;
    let nodes = m.tets[0];
    // The BVH hears of the slot first; a refit in between must not forget it.
    let b = Aabb::from_points(&nodes.map(|i| p[i as usize]));
    assert!(bvh.insert(next, b));
    bvh.refit(&p, &tets, None);
    let slot = tets.insert(nodes, ElementFlags::CUT_CREATED);
    assert_eq!(slot as u32, next);
    bvh.refit(&p, &tets, None);
    bvh.assert_well_formed(&p, &tets);
    let mut moved = p.clone();
    for x in moved.iter_mut() {
        *x *= 1.5;
    }
    bvh.refit(&moved, &tets, None);
    bvh.assert_well_formed(&moved, &tets);
}

#[test]
fn refit_nodes_gives_the_bits_of_a_full_refit_after_moves_and_mutations_for_both_bounds() {
    fn run<B: BoundingVolume>() {
        let m = procedural::tet_block(5, 1.0);
        let mut tets = TetSet::from_elements(m.tets.clone());
        let mut p = m.positions.clone();
        let params = BvhParameters {
            subtree_size: 64,
            rebuild_ratio: 1e9,
        };
        let mut full: Bvh<B> = Bvh::build(&p, &tets, params);
        full.refit(&p, &tets, None);
        let mut part = full.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let mut rounds_with_moves = 0;
        for round in 0..40 {
            // A few nodes move (some twice), as in a push.
            let mut moved = Vec::new();
            for _ in 0..rng.random_range(0..12usize) {
                let n = rng.random_range(0..p.len());
                p[n] += rvec(&mut rng, Vec3::splat(-0.2), Vec3::splat(0.2));
                moved.push(n as u32);
                if rng.random_range(0..4u32) == 0 {
                    moved.push(n as u32);
                }
            }
            rounds_with_moves += !moved.is_empty() as usize;
            // Now and then a cut's mutations, then its update.
            if round % 7 == 3 {
                for _ in 0..3 {
                    let slot = rng.random_range(0..tets.slot_count());
                    if tets.remove(slot) {
                        assert!(full.remove(slot as u32));
                        assert!(part.remove(slot as u32));
                    }
                }
                let nodes = m.tets[rng.random_range(0..m.tets.len())];
                let slot = tets.insert(nodes, ElementFlags::CUT_CREATED);
                assert!(full.insert(slot as u32, tets.bounds(slot, &p)));
                assert!(part.insert(slot as u32, tets.bounds(slot, &p)));
                full.finish_update(&p, &tets);
                part.finish_update(&p, &tets);
            }
            full.refit(&p, &tets, None);
            part.refit_nodes(&moved, &p, &tets);
            part.assert_well_formed(&p, &tets);
            for (s, (a, b)) in part.subtrees.iter().zip(&full.subtrees).enumerate() {
                assert_eq!(
                    format!("{:?}", a.bounds),
                    format!("{:?}", b.bounds),
                    "{} round {round} subtree {s}",
                    B::NAME
                );
            }
            assert_eq!(
                format!("{:?}", part.top.bounds),
                format!("{:?}", full.top.bounds),
                "{} round {round}",
                B::NAME
            );
            assert!(part == full, "{} round {round}", B::NAME);
        }
        assert!(rounds_with_moves > 30);
        // The partial refit really is partial: a moved node far from a subtree leaves it.
        assert!(part.subtree_count() > 4);
    }
    run::<Aabb>();
    run::<Sphere>();
}

#[test]
fn the_refit_plan_survives_appended_nodes_and_takes_in_a_primitive_they_bring_in_range() {
    let m = procedural::tet_block(3, 1.0);
    let mut tets = TetSet::from_elements(m.tets.clone());
    let mut p = m.positions.clone();
    let mut bvh: Bvh = Bvh::build_tets(&p, &tets);
    bvh.refit(&p, &tets, None);
    // Nodes appended (as a cut does), the old ones moved: the kept plan gives exactly the
    // bounds of a recursive refit.
    p.extend([Vec3::splat(9.0), Vec3::splat(-9.0)]);
    for x in p.iter_mut().take(m.positions.len()) {
        *x *= 1.25;
    }
    bvh.refit(&p, &tets, None);
    bvh.assert_well_formed(&p, &tets);
    let want = reference_bounds(&bvh, &p, &tets);
    for (s, t) in bvh.subtrees.iter().enumerate() {
        assert_eq!(t.bounds, want[s], "subtree {s}");
    }
    // A tet on a node past the end bounds nothing until the node exists; then it counts.
    let far = p.len() as u32;
    let slot = tets.insert([0, 1, 3, far], ElementFlags::CUT_CREATED);
    assert!(bvh.insert(slot as u32, Aabb::empty()));
    bvh.finish_update(&p, &tets);
    bvh.refit(&p, &tets, None);
    p.push(Vec3::new(50.0, 0.0, 0.0));
    bvh.refit(&p, &tets, None);
    let root = bvh.root_bounds();
    assert!(root.max.x >= 50.0, "the new node is bounded: {root:?}");
    let want = reference_bounds(&bvh, &p, &tets);
    for (s, t) in bvh.subtrees.iter().enumerate() {
        assert_eq!(t.bounds, want[s], "subtree {s} after the node came in range");
    }
}

#[test]
fn replace_leaves_equals_removing_and_inserting_by_hand_and_answers_as_a_fresh_build() {
    let m = procedural::tet_block(5, 1.0);
    let mut tets = TetSet::from_elements(m.tets.clone());
    let mut p = m.positions.clone();
    let params = BvhParameters {
        subtree_size: 100,
        rebuild_ratio: 1.5,
    };
    let mut bvh: Bvh = Bvh::build(&p, &tets, params);
    let mut by_hand = bvh.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(404);
    let mut rebuilt = 0;
    for cut in 0..30 {
        // A re-mesh: some tets removed, some inserted (into freed slots or appended), the
        // slots named with repeats and in any order, plus a slot no set holds.
        let mut named = Vec::new();
        for _ in 0..rng.random_range(0..8usize) {
            let slot = rng.random_range(0..tets.slot_count());
            if tets.remove(slot) {
                named.push(slot);
            }
        }
        for _ in 0..rng.random_range(0..8usize) {
            let nodes = m.tets[rng.random_range(0..m.tets.len())];
            named.push(tets.insert(nodes, ElementFlags::CUT_CREATED));
        }
        if let Some(&s) = named.first() {
            named.push(s);
        }
        named.push(tets.slot_count() + 5);
        named.reverse();
        let up = bvh.replace_leaves(named.iter().copied(), &p, &tets);
        // The same by hand (the five copies this replaced).
        let mut slots = named.clone();
        slots.sort_unstable();
        slots.dedup();
        for &s in &slots {
            by_hand.remove(s as u32);
        }
        for &s in &slots {
            if tets.is_alive(s) {
                by_hand.insert(s as u32, tets.bounds(s, &p));
            }
        }
        let want = by_hand.finish_update(&p, &tets);
        assert_eq!(up, want, "cut {cut}");
        assert!(bvh == by_hand, "cut {cut}");
        rebuilt += up.rebuilt as usize;
        bvh.assert_well_formed(&p, &tets);
        // The dynamics step between two cuts.
        for x in p.iter_mut() {
            *x += rvec(&mut rng, Vec3::splat(-0.01), Vec3::splat(0.01));
        }
        bvh.refit(&p, &tets, None);
        by_hand.refit(&p, &tets, None);
        bvh.assert_well_formed(&p, &tets);
        // Every query answers as a fresh build over the same tets does (and brute force).
        let fresh: Bvh = Bvh::build(&p, &tets, params);
        assert_eq!(bvh.leaf_count(), fresh.leaf_count());
        let (mut ws, mut a, mut b) = (SweptQueryWorkspace::new(), Vec::new(), Vec::new());
        let (lo, hi) = (Vec3::splat(-0.1), Vec3::splat(1.1));
        for k in 0..20 {
            let sweep = random_sweep(&mut rng, lo, hi, k);
            let ex = ExcludedFeatures::new();
            swept_hits(&bvh, &p, &tets, &ex, &sweep, &mut ws, &mut a);
            swept_hits(&fresh, &p, &tets, &ex, &sweep, &mut ws, &mut b);
            assert_eq!(sorted(a.clone()), sorted(b.clone()), "cut {cut} sweep {k}");
        }
        if cut % 10 == 0 {
            check_against_brute_force(&bvh, &p, &tets, &ExcludedFeatures::new(), 500 + cut, 20);
        }
    }
    assert!(rebuilt <= 30);
    // No slots: nothing done, nothing measured.
    let before = bvh.clone();
    let up = bvh.replace_leaves(std::iter::empty(), &p, &tets);
    assert!(!up.rebuilt && up.quality_ratio.is_none());
    assert!(bvh == before);
}

#[test]
fn a_patched_refit_plan_gives_the_bits_of_a_fresh_plan_through_cuts_and_quiet_spells() {
    fn run<B: BoundingVolume>() {
        let m = procedural::tet_block(6, 1.0);
        let mut tets = TetSet::from_elements(m.tets.clone());
        let mut p = m.positions.clone();
        let params = BvhParameters {
            subtree_size: 256,
            rebuild_ratio: 1e9,
        };
        let mut bvh: Bvh<B> = Bvh::build(&p, &tets, params);
        bvh.refit(&p, &tets, None);
        let mut rng = ChaCha8Rng::seed_from_u64(4711);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let (mut patched_refits, mut rebuilt_plans) = (0, 0);
        for round in 0..60 {
            // A cut step now and then (removals emptying leaves, insertions splitting them,
            // nodes appended), then 0 to 3 dynamics steps; long quiet spells sometimes.
            if round % 13 < 9 {
                let centre = rng.random_range(0..tets.slot_count());
                let mut named = Vec::new();
                for k in 0..rng.random_range(0..10usize) {
                    let slot = (centre + k * 5) % tets.slot_count();
                    if tets.remove(slot) {
                        named.push(slot);
                    }
                }
                if round % 4 == 1 {
                    p.push(p[rng.random_range(0..p.len())] + Vec3::splat(0.01));
                }
                for _ in 0..rng.random_range(0..10usize) {
                    let mut nodes = m.tets[rng.random_range(0..m.tets.len())];
                    if round % 4 == 1 {
                        nodes[3] = (p.len() - 1) as u32;
                    }
                    named.push(tets.insert(nodes, ElementFlags::CUT_CREATED));
                }
                bvh.replace_leaves(named, &p, &tets);
            }
            for _ in 0..rng.random_range(0..4usize) {
                for x in p.iter_mut() {
                    *x += rvec(&mut rng, Vec3::splat(-0.02), Vec3::splat(0.02));
                }
                let was_patched = bvh.subtrees.iter().filter(|t| t.plan.patched).count();
                let mut fresh = bvh.clone();
                for t in &mut fresh.subtrees {
                    t.plan.valid = false; // the clone rebuilds every plan
                }
                fresh.refit(&p, &tets, None);
                if round % 2 == 0 {
                    bvh.refit(&p, &tets, Some(&pool));
                } else {
                    bvh.refit(&p, &tets, None);
                }
                let still = bvh.subtrees.iter().filter(|t| t.plan.patched).count();
                patched_refits += still;
                rebuilt_plans += was_patched - still.min(was_patched);
                bvh.assert_well_formed(&p, &tets);
                let want = reference_bounds(&bvh, &p, &tets);
                for (s, t) in bvh.subtrees.iter().enumerate() {
                    let live: Vec<_> = (0..t.bounds.len())
                        .filter(|&n| t.children[n][0] != u32::MAX)
                        .collect();
                    let got: Vec<_> = live.iter().map(|&n| t.bounds[n]).collect();
                    let w: Vec<_> = live.iter().map(|&n| want[s][n]).collect();
                    let f: Vec<_> = live.iter().map(|&n| fresh.subtrees[s].bounds[n]).collect();
                    assert_eq!(got, w, "{} round {round} subtree {s}", B::NAME);
                    assert_eq!(format!("{got:?}"), format!("{f:?}"), "{} round {round}", B::NAME);
                }
                assert_eq!(format!("{:?}", bvh.top.bounds), format!("{:?}", fresh.top.bounds));
            }
        }
        // Both paths ran: refits over patched plans, and plans rebuilt after quiet spells.
        assert!(patched_refits > 20, "{patched_refits}");
        assert!(rebuilt_plans > 2, "{rebuilt_plans}");
        check_against_brute_force(&bvh, &p, &tets, &ExcludedFeatures::new(), 4711, 40);
    }
    run::<Aabb>();
    run::<Sphere>();
}

/// The six floats of a box as bits (NaN payloads and signed zeros told apart).
fn aabb_bits(b: &Aabb) -> Vec<u32> {
    [b.min.to_array(), b.max.to_array()]
        .concat()
        .iter()
        .map(|x| x.to_bits())
        .collect()
}

#[test]
fn the_refit_merge_on_raw_floats_gives_the_bits_of_merge() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let special = [
        f32::NAN,
        -f32::NAN,
        0.0,
        -0.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        1e-40,
        -3.5,
    ];
    let coord = |rng: &mut ChaCha8Rng| {
        if rng.random_range(0..4) == 0 {
            special[rng.random_range(0..special.len())]
        } else {
            rng.random_range(-10.0f32..10.0)
        }
    };
    let mut checked = 0;
    for _ in 0..5000 {
        let mut v = || Vec3::new(coord(&mut rng), coord(&mut rng), coord(&mut rng));
        let (a, b) = (Aabb::new(v(), v()), Aabb::new(v(), v()));
        // The checked merge and the unchecked one of the refit's inner sweep.
        for unchecked in [false, true] {
            let mut column = [Aabb::empty(), a, b, Aabb::empty()];
            for (n, l, r) in [(0, 1, 2), (3, 2, 1), (1, 1, 2)] {
                let want = column[l].merge(&column[r]);
                if unchecked {
                    // SAFETY: every index is below the column's length, 4.
                    #[allow(unsafe_code)]
                    unsafe {
                        Aabb::merge_children_unchecked(&mut column, n, l, r)
                    };
                } else {
                    Aabb::merge_children(&mut column, n, l, r);
                }
                assert_eq!(
                    aabb_bits(&column[n]),
                    aabb_bits(&want),
                    "merge of {l} and {r} into {n} (unchecked: {unchecked})"
                );
                checked += 1;
            }
            // The other entries are untouched by a merge into `n`.
            assert_eq!(aabb_bits(&column[2]), aabb_bits(&b));
        }
    }
    assert_eq!(checked, 30000);
}

#[test]
fn leaf_boxes_from_wide_loads_equal_the_boxes_of_the_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let positions: Vec<Vec3> = (0..50)
        .map(|_| rvec(&mut rng, Vec3::splat(-5.0), Vec3::splat(5.0)))
        .collect();
    for k in 1..12 {
        // Every draw holds the last position, whose 16-byte load would run past the end.
        let mut points: Vec<u32> = (0..k).map(|_| rng.random_range(0..50)).collect();
        points.push(49);
        let gathered: Vec<Vec3> = points.iter().map(|&i| positions[i as usize]).collect();
        let want = Aabb::from_points(&gathered);
        assert_eq!(
            aabb_bits(&Aabb::from_leaf_points(&points, &positions)),
            aabb_bits(&want),
            "{points:?}"
        );
    }
    // A point out of range gives a box that bounds nothing finite (NaN corners).
    let b = Aabb::from_leaf_points(&[3, 50], &positions);
    assert!(b.min.is_nan() && b.max.is_nan(), "{b:?}");
}

#[test]
fn unchecked_wide_leaf_boxes_equal_the_checked_boxes_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let mut positions: Vec<Vec3> = (0..64)
        .map(|_| rvec(&mut rng, Vec3::splat(-5.0), Vec3::splat(5.0)))
        .collect();
    // Values where min/max depend on the order of the operands: NaNs, signed zeros.
    positions[3] = Vec3::new(f32::NAN, 0.0, -0.0);
    positions[7] = Vec3::new(-0.0, f32::NAN, 0.0);
    positions[11] = Vec3::new(f32::INFINITY, f32::NEG_INFINITY, f32::MIN_POSITIVE / 4.0);
    let mut checked = 0;
    for k in 0..14 {
        for _ in 0..50 {
            // Every point before the last position (the precondition of the unchecked path).
            let points: Vec<u32> = (0..k).map(|_| rng.random_range(0..63)).collect();
            #[allow(unsafe_code)]
            // SAFETY: every point is at most 62 < positions.len() - 1.
            let wide = unsafe { Aabb::from_leaf_points_before_last(&points, &positions) };
            assert_eq!(
                aabb_bits(&wide),
                aabb_bits(&Aabb::from_leaf_points(&points, &positions)),
                "{points:?}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 700);
}

#[test]
fn a_refit_over_many_subtrees_gives_every_leaf_the_box_of_its_nodes_on_both_leaf_paths() {
    // Only the subtree holding the last node takes the checked leaf path; the others read
    // every point with an unchecked wide load. Both must give each leaf the exact box of
    // its primitives' nodes, through deformations and after nodes are appended.
    let m = procedural::tet_block(6, 1.0);
    let tets = TetSet::from_elements(m.tets.clone());
    let params = BvhParameters {
        subtree_size: 64,
        ..Default::default()
    };
    let mut bvh: Bvh<Aabb> = Bvh::build(&m.positions, &tets, params);
    assert!(bvh.subtree_count() > 4);
    let mut rng = ChaCha8Rng::seed_from_u64(44);
    let mut positions = m.positions.clone();
    for round in 0..4 {
        for p in positions.iter_mut() {
            *p += rvec(&mut rng, Vec3::splat(-0.2), Vec3::splat(0.2));
        }
        if round == 2 {
            // Appended nodes (as a cut appends them): now every subtree has a position
            // after its points, so all take the wide path.
            positions.extend((0..5).map(|_| rvec(&mut rng, Vec3::ZERO, Vec3::ONE)));
        }
        bvh.refit(&positions, &tets, None);
        let np = positions.len();
        let wide = bvh.subtrees.iter().filter(|t| np >= t.plan.wide_len).count();
        if round < 2 {
            assert_eq!(wide, bvh.subtree_count() - 1, "round {round}");
        } else {
            assert_eq!(wide, bvh.subtree_count(), "round {round}");
        }
        let mut leaves = 0;
        for t in &bvh.subtrees {
            for n in 0..t.children.len() as u32 {
                if t.children[n as usize][0] == crate::ids::INVALID || !t.is_leaf(n) {
                    continue;
                }
                let leaf = &t.leaves[t.payload(n) as usize];
                let nodes: Vec<Vec3> = leaf
                    .held()
                    .iter()
                    .flat_map(|&s| tets.get(s as usize).map(|k| positions[k as usize]))
                    .collect();
                assert_eq!(
                    aabb_bits(&t.bounds[n as usize]),
                    aabb_bits(&Aabb::from_points(&nodes)),
                    "round {round}, leaf {n}"
                );
                leaves += 1;
            }
        }
        assert!(leaves * 4 >= tets.len(), "{leaves} leaves");
        bvh.assert_well_formed(&positions, &tets);
    }
}

#[test]
fn the_avx_and_the_baseline_wide_sweeps_give_the_same_bits() {
    // The refit dispatches to an AVX build of its unchecked sweeps where the CPU has AVX;
    // both must give every box the bits of the other (and of the checked sweep's merges).
    let m = procedural::tet_block(7, 1.0);
    let tets = TetSet::from_elements(m.tets.clone());
    let params = BvhParameters {
        subtree_size: 64,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(45);
    let mut positions = m.positions.clone();
    for p in positions.iter_mut() {
        *p += rvec(&mut rng, Vec3::splat(-0.3), Vec3::splat(0.3));
    }
    // Some coordinates whose min/max depend on the operands' order.
    positions[5].x = -0.0;
    positions[9].y = f32::NAN;
    positions.push(Vec3::ZERO); // every subtree has a position after its points
    let mut bvh: Bvh<Aabb> = Bvh::build(&positions, &tets, params);
    bvh.refit(&positions, &tets, None);
    let mut swept = 0;
    for t in &bvh.subtrees {
        assert!(positions.len() >= t.plan.wide_len && t.plan.node_len <= t.bounds.len());
        let mut base = vec![Aabb::empty(); t.bounds.len()];
        // SAFETY: the condition asserted above.
        #[allow(unsafe_code)]
        unsafe {
            crate::collision::bvh_refit::wide_sweeps(&t.plan, &mut base, &positions)
        };
        for n in 0..t.bounds.len() {
            if t.children[n][0] != crate::ids::INVALID {
                assert_eq!(aabb_bits(&base[n]), aabb_bits(&t.bounds[n]), "node {n}");
            }
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            let mut avx = vec![Aabb::empty(); t.bounds.len()];
            // SAFETY: as above, and AVX was detected.
            #[allow(unsafe_code)]
            unsafe {
                crate::collision::bvh_refit::wide_sweeps_avx(&t.plan, &mut avx, &positions)
            };
            assert_eq!(
                avx.iter().map(aabb_bits).collect::<Vec<_>>(),
                base.iter().map(aabb_bits).collect::<Vec<_>>()
            );
        }
        swept += 1;
    }
    assert!(swept > 4, "{swept} subtrees");
}

#[test]
fn a_streamed_refit_gives_the_bits_of_one_in_place_and_stream_copy_copies_every_bit() {
    // Streamed: each subtree swept into a per-thread scratch column and copied out with
    // non-temporal stores; in place: swept into the column. The same bits, through
    // deformations, on 1 and 2 threads (every subtree streamed), and after a removal (the
    // patched subtree is swept in place, the others still streamed).
    let m = procedural::tet_block(7, 1.0);
    let tets = TetSet::from_elements(m.tets.clone());
    let params = BvhParameters {
        subtree_size: 64,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(46);
    let mut positions = m.positions.clone();
    positions.push(Vec3::ZERO);
    let mut a: Bvh<Aabb> = Bvh::build(&positions, &tets, params);
    let mut b = a.clone();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for round in 0..4 {
        for p in positions.iter_mut() {
            *p += rvec(&mut rng, Vec3::splat(-0.2), Vec3::splat(0.2));
        }
        positions[3 + round].z = -0.0;
        let pool = (round % 2 == 1).then_some(&pool);
        if round == 3 {
            // A removal patches its subtree's plan: that one is not streamed.
            assert!(a.remove(17) && b.remove(17));
        }
        let streamed = a.refit_streaming(&positions, &tets, pool, true);
        let want = a.subtree_count() - usize::from(round == 3);
        assert_eq!(streamed, want, "round {round}");
        assert_eq!(b.refit_streaming(&positions, &tets, pool, false), 0);
        for (ta, tb) in a.subtrees.iter().zip(&b.subtrees) {
            assert_eq!(
                ta.bounds.iter().map(aabb_bits).collect::<Vec<_>>(),
                tb.bounds.iter().map(aabb_bits).collect::<Vec<_>>(),
                "round {round}"
            );
        }
        if round < 3 {
            a.assert_well_formed(&positions, &tets);
        }
    }
    // Every length and every alignment of the destination's start.
    let src: Vec<Aabb> = (0..40)
        .map(|_| {
            let (p, q) = (
                rvec(&mut rng, Vec3::ZERO, Vec3::ONE),
                rvec(&mut rng, Vec3::ZERO, Vec3::ONE),
            );
            Aabb::new(p.min(q), p.max(q))
        })
        .collect();
    let mut copies = 0;
    for start in 0..4 {
        for len in 0..30 {
            let mut dst = vec![Aabb::empty(); 40];
            Aabb::stream_copy(&src[start..start + len], &mut dst[start..start + len]);
            for (i, d) in dst.iter().enumerate() {
                let want = if (start..start + len).contains(&i) {
                    src[i]
                } else {
                    Aabb::empty()
                };
                assert_eq!(
                    aabb_bits(d),
                    aabb_bits(&want),
                    "start {start}, len {len}, entry {i}"
                );
            }
            copies += 1;
        }
    }
    assert_eq!(copies, 120);
}
