//! Volume cutting tests: every step keeps the object well formed, conforming, with its
//! volume and mass, all tets positive, and the cut surface on the swept surface.

use glam::Vec3;
use proptest::prelude::*;

use super::*;
use crate::cut::CutParameters;
use crate::mesh::geometry::tet_volume_f64;
use crate::mesh::{DeformableObject, ElementFlags, VolumeBuilder};
use crate::scene::procedural::tet_block;

fn block(n: usize) -> DeformableObject {
    let m = tet_block(n, 1.0);
    VolumeBuilder::new(m.positions, m.tets)
        .density(3.0)
        .build()
        .unwrap()
}

/// Signed distance of a point to the swept surface, for the "cut surface on the swept
/// surface" check.
type Surface<'a> = &'a dyn Fn(Vec3) -> f32;

fn check_step(obj: &DeformableObject, volume0: f64, mass0: f64, surface: Surface<'_>, tol: f32) {
    obj.assert_well_formed();
    check_conforming_volume(obj).unwrap();
    let v = obj.rest_measure();
    assert!((v - volume0).abs() <= 1e-5 * volume0, "volume {v} vs {volume0}");
    let m = obj.total_mass();
    assert!((m - mass0).abs() <= 1e-5 * mass0, "mass {m} vs {mass0}");
    let r = obj.nodes().rest_positions();
    for (_, t) in obj.tets().unwrap().iter() {
        let p = t.map(|i| r[i as usize]);
        assert!(tet_volume_f64(p[0], p[1], p[2], p[3]) > 0.0);
    }
    for (s, t) in obj.triangles().iter() {
        if obj.triangles().flags(s).contains(ElementFlags::CUT_SURFACE) {
            for &i in &t {
                let d = surface(r[i as usize]);
                assert!(d.abs() <= tol, "cut node {i} is {d} off the swept surface");
            }
        }
    }
}

/// Sweeps a blade (`edge(x)` at stroke parameter x) over `xs`, checking after every step.
fn sweep(
    obj: &mut DeformableObject,
    cutter: &mut VolumeCutter,
    edge: &dyn Fn(f32) -> (Vec3, Vec3),
    xs: &[f32],
    surface: Surface<'_>,
    tol: f32,
    check_every: usize,
) {
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    for (i, w) in xs.windows(2).enumerate() {
        let hits = sweep_hits_volume(obj, cutter.excluded(), edge(w[0]), edge(w[1]));
        let ends = sweep_end_pierces_volume(obj, cutter.excluded(), edge(w[0]), edge(w[1]), i == 0);
        let out = cutter.step_with_ends(obj, &hits, &ends, Vec3::ZERO);
        assert!(cutter.last_error().is_none(), "{:?}", cutter.last_error());
        assert_eq!(out.removed_tets.is_empty(), out.inserted_tets.is_empty());
        if i % check_every == 0 {
            check_step(obj, v0, m0, surface, tol);
        }
    }
}

fn range(from: f32, to: f32, steps: usize) -> Vec<f32> {
    (0..=steps)
        .map(|i| from + (to - from) * i as f32 / steps as f32)
        .collect()
}

#[test]
fn planar_stroke_through_a_block_cuts_it_into_two_components() {
    let mut obj = block(5);
    let mut c = VolumeCutter::new(CutParameters::default());
    let y = 0.47;
    let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, -0.3));
    let plane = move |p: Vec3| p.y - y;
    sweep(&mut obj, &mut c, &edge, &range(-0.1, 1.1, 30), &plane, 1e-4, 1);
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    c.finish(&mut obj);
    check_step(&obj, v0, m0, &plane, 1e-4);
    assert_eq!(volume_components(&obj), 2);
    let k = c.counters();
    assert!(k.primitives_cut > 0 && k.nodes_duplicated > 0);
    assert!(k.primitives_created >= 4 * k.primitives_cut);
    // Both halves: every node on one side of the plane (cut nodes on it).
    let r = obj.nodes().rest_positions();
    for (_, t) in obj.tets().unwrap().iter() {
        let s: Vec<f32> = t.iter().map(|&i| plane(r[i as usize])).collect();
        assert!(s.iter().all(|&d| d >= -1e-4) || s.iter().all(|&d| d <= 1e-4));
    }
    // The cut surface shows in the boundary: both sides, the block's cross-section.
    let area: f64 = obj
        .triangles()
        .iter()
        .filter(|(s, _)| obj.triangles().flags(*s).contains(ElementFlags::CUT_SURFACE))
        .map(|(_, t)| {
            let p = t.map(|i| r[i as usize]);
            crate::mesh::geometry::triangle_area_f64(p[0], p[1], p[2])
        })
        .sum();
    assert!((area - 2.0).abs() < 1e-3, "cut area {area}");
}

#[test]
fn partial_stroke_ending_inside_keeps_one_component_and_a_conforming_front() {
    let mut obj = block(5);
    let mut c = VolumeCutter::new(CutParameters::default());
    let y = 0.53;
    // Through the top only (blade from z = 1.3 to 0.55) and stopping at x = 0.6.
    let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, 0.55));
    let plane = move |p: Vec3| p.y - y;
    sweep(&mut obj, &mut c, &edge, &range(-0.1, 0.6, 20), &plane, 1e-4, 1);
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    c.finish(&mut obj);
    check_step(&obj, v0, m0, &plane, 1e-4);
    assert_eq!(volume_components(&obj), 1);
    assert!(
        c.counters().nodes_duplicated > 0,
        "the cut opened behind the tool"
    );
    // The front: some cut nodes stay single (flagged crack tip), temporary pieces remain.
    let tips = obj
        .nodes()
        .flags()
        .iter()
        .filter(|f| f.contains(crate::mesh::NodeFlags::CRACK_TIP))
        .count();
    assert!(tips > 0);
    let temp = obj
        .tets()
        .unwrap()
        .iter()
        .filter(|(s, _)| obj.tets().unwrap().flags(*s).contains(ElementFlags::TEMPORARY))
        .count();
    assert!(temp > 0);
    assert!(
        !c.excluded().is_empty(),
        "internal features of pieces are excluded"
    );
}

#[test]
fn the_front_moves_on_when_the_stroke_resumes() {
    let mut obj = block(5);
    let mut c = VolumeCutter::new(CutParameters::default());
    let y = 0.53;
    let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, -0.3));
    let plane = move |p: Vec3| p.y - y;
    sweep(&mut obj, &mut c, &edge, &range(-0.1, 0.5, 12), &plane, 1e-4, 1);
    assert_eq!(volume_components(&obj), 1);
    sweep(&mut obj, &mut c, &edge, &range(0.5, 1.1, 12), &plane, 1e-4, 1);
    c.finish(&mut obj);
    assert_eq!(volume_components(&obj), 2);
}

#[test]
fn tets_sharing_a_face_split_it_by_the_same_diagonal() {
    // Two tets sharing face (1, 2, 3); cutting edges 1-2 and 1-3 leaves a quad on it.
    let p = vec![
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.3, 0.3, 1.0),
    ];
    let mut obj = VolumeBuilder::new(p, vec![[0, 1, 3, 2], [4, 1, 2, 3]])
        .fix_orientation(true)
        .build()
        .unwrap();
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    let mut plan = transaction::VolumePlan::new(&obj, &VolumeCutState::default(), 0.0, true);
    // Partial re-mesh of tet 0: its edges (1,2) and (1,3) split.
    let corners = obj.tets().unwrap().get(0);
    let e = |a: u32, b: u32| {
        let i = corners.iter().position(|&c| c == a).unwrap();
        let j = corners.iter().position(|&c| c == b).unwrap();
        tet_cases::edge_index(i, j)
    };
    assert!(plan.remesh(
        VolumeKey::Tet(0),
        TetCase::Partial(PartialKind::TwoEdgesOnFace),
        &[(e(1, 2), 0.5), (e(1, 3), 0.5)]
    ));
    let (state, _) = plan.finish().unwrap().apply(&mut obj, false);
    check_step(&obj, v0, m0, &|_| 0.0, f32::MAX);
    // The quad (m12, 2, 3, m13) is split by the diagonal through its smallest id: 2.
    let m12 = state.splits[&[1, 2]].node;
    let m13 = state.splits[&[1, 3]].node;
    let faces: Vec<[u32; 3]> = obj
        .tets()
        .unwrap()
        .iter()
        .flat_map(|(_, t)| {
            crate::mesh::geometry::TET_FACES.map(|f| transaction::sorted3([t[f[0]], t[f[1]], t[f[2]]]))
        })
        .collect();
    let count = |f: [u32; 3]| faces.iter().filter(|&&g| g == transaction::sorted3(f)).count();
    assert_eq!(count([2, m13, m12]), 2, "diagonal 2-m13 shared by both tets");
    assert_eq!(count([2, 3, m13]), 2);
    assert_eq!(count([3, m12, m13]), 0, "the other diagonal is never used");
    assert_eq!(obj.tets().unwrap().len(), 6);
}

#[test]
fn corner_and_cycle_cases_give_a_tet_and_a_prism_or_two_prisms() {
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    for (case, edges, tets) in [
        (TetCase::Corner { apex: 0 }, vec![0usize, 1, 2], 4usize),
        (TetCase::Cycle { pair: [0, 1] }, vec![1, 2, 3, 4], 6),
    ] {
        let mut obj = VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 3]]).build().unwrap();
        let (v0, m0) = (obj.rest_measure(), obj.total_mass());
        let mut plan = transaction::VolumePlan::new(&obj, &VolumeCutState::default(), 0.0, true);
        let e: Vec<(usize, f32)> = edges.iter().map(|&k| (k, 0.4)).collect();
        assert!(plan.remesh(VolumeKey::Tet(0), case, &e));
        let (state, o) = plan.finish().unwrap().apply(&mut obj, false);
        check_step(&obj, v0, m0, &|_| 0.0, f32::MAX);
        assert_eq!(obj.tets().unwrap().len(), tets, "{case:?}");
        assert_eq!(o.tets_created, tets);
        assert_eq!(volume_components(&obj), 2, "{case:?}");
        assert_eq!(state.cut_faces.len() % 2, 0);
        assert!(state.groups.is_empty());
    }
}

#[test]
fn injected_failure_leaves_the_object_exactly_as_before() {
    let mut obj = block(4);
    let mut c = VolumeCutter::new(CutParameters::default());
    let y = 0.47;
    let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, -0.3));
    let xs = range(-0.1, 0.5, 10);
    for w in xs.windows(2) {
        let hits = sweep_hits_volume(&obj, c.excluded(), edge(w[0]), edge(w[1]));
        c.step(&mut obj, &hits, Vec3::ZERO);
    }
    let before = obj.clone();
    let state_groups = c.state().groups.clone();
    c.inject_failure = true;
    let hits = sweep_hits_volume(&obj, c.excluded(), edge(0.5), edge(0.6));
    c.step(&mut obj, &hits, Vec3::ZERO);
    c.finish(&mut obj);
    assert_eq!(c.last_error(), Some(&VolumeCutError::Injected));
    assert_eq!(obj.nodes().positions(), before.nodes().positions());
    assert_eq!(obj.nodes().masses(), before.nodes().masses());
    assert_eq!(obj.tets().unwrap().to_vec(), before.tets().unwrap().to_vec());
    assert_eq!(obj.springs().endpoints(), before.springs().endpoints());
    assert_eq!(obj.epoch(), before.epoch());
    assert_eq!(c.state().groups, state_groups);
    assert!(c.counters().skipped[&crate::cut::SkipReason::Rejected] > 0);
}

#[test]
fn crossing_cuts_keep_every_invariant_and_give_four_pieces() {
    let mut obj = block(4);
    let mut c = VolumeCutter::new(CutParameters::default());
    let e1 = |x: f32| (Vec3::new(x, 0.47, 1.3), Vec3::new(x, 0.47, -0.3));
    sweep(
        &mut obj,
        &mut c,
        &e1,
        &range(-0.1, 1.1, 24),
        &|p| p.y - 0.47,
        1e-4,
        4,
    );
    c.finish(&mut obj);
    let e2 = |y: f32| (Vec3::new(0.53, y, 1.3), Vec3::new(0.53, y, -0.3));
    let surf = |p: Vec3| (p.y - 0.47).abs().min((p.x - 0.53).abs());
    sweep(&mut obj, &mut c, &e2, &range(-0.1, 1.1, 24), &surf, 1e-4, 4);
    c.finish(&mut obj);
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    check_step(&obj, v0, m0, &surf, 1e-4);
    assert_eq!(volume_components(&obj), 4);
}

/// The faces of `faces` distinct in the rest configuration `r` (an opened cut face is
/// held by both sides, once per copy of its nodes).
fn distinct_rest_faces(faces: &std::collections::HashSet<[u32; 3]>, r: &[Vec3]) -> Vec<[[u32; 3]; 3]> {
    let mut geo: Vec<[[u32; 3]; 3]> = faces
        .iter()
        .map(|f| {
            let mut g = f.map(|i| r[i as usize].to_array().map(f32::to_bits));
            g.sort_unstable();
            g
        })
        .collect();
    geo.sort_unstable();
    geo.dedup();
    geo
}

/// A tilted, curved stroke `y(x) = y0 + tilt (x − ½) + bend (x − ½)²` with its blade's
/// lower end at `depth`, from x = −0.1 to `stop` through `block(4)`, every invariant
/// checked every third step and after `finish`; returns the cutter and the components.
fn curved_block_stroke(y0: f32, tilt: f32, bend: f32, depth: f32, stop: f32) -> (VolumeCutter, usize) {
    let mut obj = block(4);
    // Strokes through vertices need snapping: without it a crossing 1e-3 off a vertex
    // leaves a sliver flat enough to read as a hanging node.
    let mut c = VolumeCutter::new(CutParameters {
        snap_epsilon: 0.02,
        ..Default::default()
    });
    let y = move |x: f32| y0 + tilt * (x - 0.5) + bend * (x - 0.5) * (x - 0.5);
    let edge = move |x: f32| (Vec3::new(x, y(x), 1.3), Vec3::new(x, y(x), depth));
    // Sub-steps are short, so the sweep is within a small distance of y(x).
    let surface = move |p: Vec3| p.y - y(p.x);
    let tol = 0.02 + bend.abs() * 0.01 + 0.02 * 0.45;
    sweep(&mut obj, &mut c, &edge, &range(-0.1, stop, 30), &surface, tol, 3);
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    c.finish(&mut obj);
    check_step(&obj, v0, m0, &surface, tol);
    let comps = volume_components(&obj);
    (c, comps)
}

/// The input a random draw of `seeded_strokes_keep_every_invariant` found: a curved,
/// tilted stroke through the grid face y = 0.25 whose blade ends inside and which leaves
/// the block. A sliver whose four nodes all lie on the cut used to get four cut faces and
/// float free at x = 0.58 (2 components); it stays attached to one side now.
#[test]
fn a_sliver_with_all_four_nodes_on_the_cut_stays_attached() {
    let (c, comps) = curved_block_stroke(0.25, 0.06416344, 0.3756283, 0.5693795, 1.1);
    assert_eq!(comps, 1);
    assert!(c.counters().primitives_cut > 0 && c.counters().nodes_duplicated > 0);
}

proptest! {
    // Seeded (the same cases every run, as the issue asks, so CI cannot turn red on a
    // draw): a random draw found one failing input (docs/cutting.md, known limits).
    #![proptest_config(ProptestConfig {
        cases: 12,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x1_2c15e),
        ..ProptestConfig::default()
    })]

    /// Tilted and curved strokes, through vertices, along edges and within faces (the
    /// grid values 0.25, 0.5 hit them exactly): every invariant after every step.
    #[test]
    fn seeded_strokes_keep_every_invariant(
        y0 in prop_oneof![Just(0.25f32), Just(0.5f32), 0.1f32..0.9],
        tilt in -0.3f32..0.3,
        bend in prop_oneof![Just(0.0f32), -0.5f32..0.5],
        depth in prop_oneof![Just(-0.3f32), 0.2f32..0.8],
        stop in prop_oneof![Just(1.1f32), 0.3f32..0.9],
    ) {
        let (_, comps) = curved_block_stroke(y0, tilt, bend, depth, stop);
        prop_assert!(comps == 1 || comps == 2);
        if stop < 1.0 || depth > 0.0 {
            prop_assert_eq!(comps, 1);
        }
    }
}

/// The bundled 25,789-tet liver, or `None` when absent.
fn liver(name: &str) -> Option<DeformableObject> {
    let path = crate::test_data::find(name)?;
    let crate::io::MeshData::Volume(m) = crate::io::read_mesh(&path).ok()? else {
        return None;
    };
    Some(
        VolumeBuilder::new(m.positions, m.tets)
            .fix_orientation(true)
            .build()
            .unwrap(),
    )
}

/// A deep vertical cut across the liver (blade from z = 230 down to z = 110 along
/// y = 110.3), checked every `every` steps.
fn deep_liver_cut(obj: &mut DeformableObject, steps: usize, every: usize) -> VolumeCutter {
    let mut c = VolumeCutter::new(CutParameters::default());
    let y = 110.3;
    let edge = |x: f32| (Vec3::new(x, y, 230.0), Vec3::new(x, y, 110.0));
    let plane = move |p: Vec3| p.y - y;
    sweep(
        obj,
        &mut c,
        &edge,
        &range(20.0, 250.0, steps),
        &plane,
        1e-2,
        every,
    );
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    c.finish(obj);
    check_step(obj, v0, m0, &plane, 1e-2);
    c
}

#[test]
fn deep_cut_into_the_bundled_liver_keeps_every_invariant() {
    let Some(mut obj) = liver("liver_tet_25k.msh") else {
        return;
    };
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    let c = deep_liver_cut(&mut obj, 200, 25);
    assert!(c.counters().primitives_cut >= 100, "{:?}", c.counters());
    let q = created_tet_quality(&obj);
    // 0.484° measured (the mesh's own worst is 9.14°); 0.0156° when a face node could
    // sit 1e-4 off a sub-triangle's edge (FACE_NODE_MIN_BARY).
    assert!(
        q.min_dihedral_deg > 0.25,
        "created tets min dihedral {}°",
        q.min_dihedral_deg
    );
    assert!((obj.rest_measure() - v0).abs() <= 1e-5 * v0);
    assert!((obj.total_mass() - m0).abs() <= 1e-5 * m0);
}

/// The 445,677-tet liver of the shared data: opt-in (`INCISE_LARGE_MESHES=/path/to/data`),
/// skipped when the file is not there.
#[test]
fn deep_cut_into_the_445k_liver_keeps_every_invariant() {
    let Some(mut obj) = liver("liver_tet_500k.msh") else {
        return;
    };
    let c = deep_liver_cut(&mut obj, 400, 100);
    assert!(c.counters().primitives_cut >= 1000, "{:?}", c.counters());
}

#[test]
fn object_cutter_picks_the_cutter_of_the_object_kind_and_cuts_a_block() {
    let m = crate::scene::procedural::sheet(3, 3, 1.0, 1.0);
    let sheet = crate::mesh::SurfaceBuilder::new(m.positions, m.triangles)
        .build()
        .unwrap();
    assert!(matches!(
        ObjectCutter::for_object(&sheet, CutParameters::default()),
        ObjectCutter::Surface(_)
    ));
    let mut obj = block(3);
    let mut c = ObjectCutter::for_object(&obj, CutParameters::default());
    assert!(matches!(c, ObjectCutter::Volume(_)));
    let edge = |x: f32| (Vec3::new(x, 0.47, 1.3), Vec3::new(x, 0.47, -0.3));
    for w in range(-0.1, 1.1, 20).windows(2) {
        let hits = sweep_hits_volume(&obj, c.excluded(), edge(w[0]), edge(w[1]));
        c.step(&mut obj, &hits, Vec3::Y);
    }
    c.finish(&mut obj);
    check_conforming_volume(&obj).unwrap();
    assert_eq!(volume_components(&obj), 2);
    assert!(c.counters().primitives_cut > 0);
}

/// A planar cut 0.024 edge lengths off a layer of vertices: with ε = 0.05 the crossings
/// near the layer snap to it (no new node there), the block still falls in two, every
/// step keeps every invariant, the cut stays within ε of the plane, and the created tets
/// are better than with the crossings only clamped ε away from the vertices.
#[test]
fn snapping_to_vertices_keeps_the_cut_within_epsilon_and_improves_the_created_tets() {
    let y = 0.503;
    let eps = 0.05;
    let plane = move |p: Vec3| p.y - y;
    let run = |clamp_only: bool| {
        let mut obj = block(8);
        let mut c = VolumeCutter::new(CutParameters {
            snap_epsilon: eps,
            ..Default::default()
        });
        c.set_clamp_only(clamp_only);
        let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, -0.3));
        // Edges are at most 0.125·√3 long: a snap moves the cut at most ε × that.
        sweep(
            &mut obj,
            &mut c,
            &edge,
            &range(-0.1, 1.1, 30),
            &plane,
            eps * 0.22,
            2,
        );
        let (v0, m0) = (obj.rest_measure(), obj.total_mass());
        c.finish(&mut obj);
        check_step(&obj, v0, m0, &plane, eps * 0.22);
        assert_eq!(volume_components(&obj), 2, "clamp only: {clamp_only}");
        (created_tet_quality(&obj), c.counters().nodes_created)
    };
    let (snapped, snapped_nodes) = run(false);
    let (clamped, clamped_nodes) = run(true);
    assert!(
        snapped_nodes < clamped_nodes,
        "{snapped_nodes} vs {clamped_nodes}"
    );
    assert!(
        snapped.min_dihedral_deg > clamped.min_dihedral_deg,
        "{snapped:?} vs {clamped:?}"
    );
}

/// Area of the boundary triangles flagged cut surface (both sides), and the largest x
/// of their nodes (how far the opening reaches along a stroke in +x).
fn opened_cut(obj: &DeformableObject) -> (f64, f32) {
    let r = obj.nodes().rest_positions();
    let mut area = 0.0;
    let mut deepest = f32::MIN;
    for (s, t) in obj.triangles().iter() {
        if obj.triangles().flags(s).contains(ElementFlags::CUT_SURFACE) {
            let p = t.map(|i| r[i as usize]);
            area += crate::mesh::geometry::triangle_area_f64(p[0], p[1], p[2]);
            deepest = deepest.max(p[0].x).max(p[1].x).max(p[2].x);
        }
    }
    (area, deepest)
}

#[test]
fn a_stroke_ending_inside_opens_up_to_the_blade() {
    let mut obj = block(5);
    let mut c = VolumeCutter::new(CutParameters::default());
    let y = 0.47;
    let x_end = 0.63;
    let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, -0.3));
    let plane = move |p: Vec3| p.y - y;
    sweep(&mut obj, &mut c, &edge, &range(-0.1, x_end, 20), &plane, 1e-4, 1);
    let (v0, m0) = (obj.rest_measure(), obj.total_mass());
    let before = opened_cut(&obj);
    c.finish(&mut obj);
    check_step(&obj, v0, m0, &plane, 1e-4);
    assert_eq!(volume_components(&obj), 1);
    let (area, deepest) = opened_cut(&obj);
    eprintln!(
        "before finish {before:?}, after {area} {deepest}, fallbacks {}",
        c.cone_fallbacks()
    );
    assert_eq!(c.cone_fallbacks(), 0);
    assert!(
        (x_end - deepest).abs() <= 1e-3,
        "the opening reaches x = {deepest}, the blade {x_end}"
    );
    assert!((area - 2.0 * x_end as f64).abs() <= 1e-3, "opened area {area}");
}

/// The same through-cut as one stroke and as four, the tool withdrawn (`finish`) at
/// three stops inside the block and put back there: at every stop the opening reaches
/// the blade, and both end with two components, the whole cross-section open, and the
/// volume and mass conserved.
#[test]
fn the_front_advancing_over_several_strokes_ends_like_one_stroke() {
    let y = 0.47;
    let edge = |x: f32| (Vec3::new(x, y, 1.3), Vec3::new(x, y, -0.3));
    let plane = move |p: Vec3| p.y - y;
    let run = |stops: &[f32]| {
        let mut obj = block(5);
        let (v0, m0) = (obj.rest_measure(), obj.total_mass());
        let mut c = VolumeCutter::new(CutParameters::default());
        for w in stops.windows(2) {
            sweep(&mut obj, &mut c, &edge, &range(w[0], w[1], 8), &plane, 1e-4, 2);
            c.finish(&mut obj);
            check_step(&obj, v0, m0, &plane, 1e-4);
            let (area, deepest) = opened_cut(&obj);
            if w[1] < 1.0 {
                assert_eq!(volume_components(&obj), 1);
                assert!(
                    (w[1] - deepest).abs() <= 1e-3,
                    "stop {}: opening at {deepest}",
                    w[1]
                );
                assert!(
                    (area - 2.0 * w[1] as f64).abs() <= 1e-3,
                    "stop {}: area {area}",
                    w[1]
                );
            }
        }
        assert_eq!(c.cone_fallbacks(), 0);
        (
            volume_components(&obj),
            opened_cut(&obj).0,
            obj.rest_measure(),
            obj.total_mass(),
            v0,
            m0,
        )
    };
    for stops in [vec![-0.1, 1.1], vec![-0.1, 0.3, 0.55, 0.71, 1.1]] {
        let (comps, area, v, m, v0, m0) = run(&stops);
        assert_eq!(comps, 2, "{stops:?}");
        assert!((area - 2.0).abs() <= 1e-3, "{stops:?}: area {area}");
        assert!((v - v0).abs() <= 1e-5 * v0 && (m - m0).abs() <= 1e-5 * m0);
    }
}

/// Strokes within faces (the grid plane y = 0.4), along edges (the face diagonals x = y)
/// and through vertices (y = x + 0.2) of a block, with vertex snapping: every invariant
/// after every few steps; the through-cuts within faces and along edges open exactly the
/// swept area (both sides) and give two components. Through vertices the opened area is
/// at least 90 % of the swept area (measured 93 %): see `docs/cutting.md`.
#[test]
fn strokes_within_faces_along_edges_and_through_vertices_open_the_swept_area() {
    let diag = Vec3::new(1.0, 1.0, 0.0).normalize();
    let strokes: [(&str, Vec3, Vec3, f64, bool); 3] = [
        ("within faces", Vec3::new(-0.1, 0.4, 0.0), Vec3::X, 1.0, true),
        ("along edges", Vec3::new(-0.1, -0.1, 0.0), diag, 2f64.sqrt(), true),
        (
            "through vertices",
            Vec3::new(-0.3, -0.1, 0.0),
            diag,
            0.8 * 2f64.sqrt(),
            false,
        ),
    ];
    for eps in [0.05f32, 0.2] {
        for (name, o, d, swept, exact) in strokes {
            let mut obj = block(5);
            let (v0, m0) = (obj.rest_measure(), obj.total_mass());
            let mut c = VolumeCutter::new(CutParameters {
                snap_epsilon: eps,
                ..Default::default()
            });
            let edge = |s: f32| {
                let p = o + d * s;
                (Vec3::new(p.x, p.y, 1.3), Vec3::new(p.x, p.y, -0.3))
            };
            let n = Vec3::new(-d.y, d.x, 0.0);
            let surface = move |p: Vec3| (p - o).dot(n);
            let tol = eps * 0.35;
            sweep(&mut obj, &mut c, &edge, &range(0.0, 1.8, 40), &surface, tol, 5);
            c.finish(&mut obj);
            check_step(&obj, v0, m0, &surface, tol);
            let (area, _) = opened_cut(&obj);
            if exact {
                assert!(
                    (area / 2.0 - swept).abs() <= 1e-3,
                    "ε {eps} {name}: opened {area}, swept {swept}"
                );
                assert_eq!(volume_components(&obj), 2, "ε {eps} {name}");
            } else {
                assert!(
                    area / 2.0 >= 0.9 * swept,
                    "ε {eps} {name}: opened {area}, swept {swept}"
                );
            }
        }
    }
}

/// The lowest z of the opened cut's nodes (how deep the opening reaches under a blade
/// from above).
fn lowest_cut(obj: &DeformableObject) -> f32 {
    let r = obj.nodes().rest_positions();
    let mut z = f32::MAX;
    for (s, t) in obj.triangles().iter() {
        if obj.triangles().flags(s).contains(ElementFlags::CUT_SURFACE) {
            for &i in &t {
                z = z.min(r[i as usize].z);
            }
        }
    }
    z
}

/// The partial cases on one tet, planned directly: which patterns of cut edges and face
/// points open a fan of cut faces from a centre inside the tet (through every recorded
/// point) and which cannot (their points all lie on one face).
#[test]
fn partial_cases_open_a_fan_from_a_centre_or_report_nothing_to_open() {
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    use PartialKind::*;
    // (family, cut edges (TET_EDGES index), face points (TET_FACES index, bary), cut faces).
    let fp = |k: usize| (k, Vec3::new(0.4, 0.3, 0.3));
    type Case = (PartialKind, Vec<usize>, Vec<(usize, Vec3)>, Option<usize>);
    let cases: [Case; 7] = [
        // (c) 3 edges on a path (02, 01, 13) + the face point on face 0 (123, holds 13).
        (ThreeEdgePath, vec![1, 0, 4], vec![fp(0)], Some(3)),
        // The same path, the blade pierced no face: the fan over the path's two segments.
        (ThreeEdgePath, vec![1, 0, 4], vec![], Some(2)),
        // (b) 2 edges on face 3 (01, 02) + a face point on face 2 (013, holds 01).
        (TwoEdgesOnFace, vec![0, 1], vec![fp(2)], Some(2)),
        // (b) with both face points: the blade through the tet.
        (TwoEdgesOnFace, vec![0, 1], vec![fp(2), fp(1)], Some(3)),
        // (a) 1 edge (01) + 2 face points (faces 2 and 3 hold it).
        (OneEdge, vec![0], vec![fp(2), fp(3)], Some(2)),
        // 2 edges on face 3, no face point: both nodes on face 3, nothing inside.
        (TwoEdgesOnFace, vec![0, 1], vec![], None),
        // 1 edge + 1 face point: both on face 2.
        (OneEdge, vec![0], vec![fp(2)], None),
    ];
    for (kind, edges, faces, expect) in cases {
        let mut obj = VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 3]]).build().unwrap();
        let (v0, m0) = (obj.rest_measure(), obj.total_mass());
        let mut plan = transaction::VolumePlan::new(&obj, &VolumeCutState::default(), 0.0, true);
        let e: Vec<(usize, f32)> = edges.iter().map(|&k| (k, 0.5)).collect();
        assert!(plan.remesh_with_faces(VolumeKey::Tet(0), TetCase::Partial(kind), &e, &faces));
        let outcomes = plan.partial_outcomes.clone();
        let (state, o) = plan.finish().unwrap().apply(&mut obj, false);
        let label = format!("{kind:?} {edges:?} {} face points", faces.len());
        check_step(&obj, v0, m0, &|_| 0.0, f32::MAX);
        // The lone tet's faces are all boundary: path nodes inside a face may open
        // there, the centre (the front inside) never.
        let _ = o;
        let opened = outcomes
            .get(&(kind, faces.len() as u8, PartialOpening::Opened))
            .copied();
        let nothing = outcomes
            .get(&(kind, faces.len() as u8, PartialOpening::NothingToOpen))
            .copied();
        match expect {
            Some(n) => {
                assert_eq!(opened, Some(1), "{label}: {outcomes:?}");
                // Distinct in the rest configuration (opened faces are held on both sides).
                let r = obj.nodes().rest_positions();
                let geo = distinct_rest_faces(&state.cut_faces, r);
                assert_eq!(geo.len(), n, "{label}");
                let (&_, &c) = state.centers.iter().next().expect("a centre");
                let b = state.interior_of[&c];
                assert!(b.min_element() >= 1e-3, "{label}: centre {b} inside the tet");
                let flags = obj.nodes().flags()[c as usize];
                assert!(
                    flags.contains(crate::mesh::NodeFlags::CRACK_TIP),
                    "{label}: the centre is the front"
                );
                // Every cut face holds the centre (or a copy) and is two tets' faces: one
                // face of two tets where closed, two coincident faces where it opened.
                let cr = r[c as usize].to_array().map(f32::to_bits);
                for g in &geo {
                    assert!(g.contains(&cr), "{label}");
                    let n = obj
                        .tets()
                        .unwrap()
                        .iter()
                        .flat_map(|(_, t)| crate::mesh::geometry::TET_FACES.map(|f| f.map(|i| t[i])))
                        .filter(|f| {
                            let mut h = f.map(|i| r[i as usize].to_array().map(f32::to_bits));
                            h.sort_unstable();
                            h == *g
                        })
                        .count();
                    assert_eq!(n, 2, "{label}: cut face {g:?}");
                }
                assert_eq!(
                    state.face_nodes.len(),
                    faces.len(),
                    "{label}: face points become nodes"
                );
            }
            None => {
                assert_eq!(nothing, Some(1), "{label}: {outcomes:?}");
                assert!(state.cut_faces.is_empty() && state.centers.is_empty(), "{label}");
                assert_eq!(obj.tets().unwrap().len(), 1 + edges.len(), "{label}: splits only");
            }
        }
    }
}

/// Deterministic parameters in `[0, 1)` (a 64-bit LCG), for seeded stroke families
/// whose every member is checked.
fn seeded(seed: u64) -> impl FnMut() -> f32 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// Seeded tilted and curved strokes whose blade ends inside a block (its lower end at
/// `depth`) and that stop inside: every invariant after every step; one component; the
/// opening never runs ahead of the blade or below it, reaches the blade's depth to
/// within one cell and its stop to within one cell, and opens at least what the rule
/// before (a cone only with two face points) opened.
#[test]
fn seeded_strokes_ending_inside_a_block_open_up_to_the_blade() {
    let mut next = seeded(6);
    let h = 0.25;
    let mut gained = 0.0;
    let mut end_openings = 0;
    for _ in 0..8 {
        let (y0, tilt, bend) = (0.1 + 0.8 * next(), 0.6 * next() - 0.3, next() - 0.5);
        let (depth, stop) = (0.2 + 0.6 * next(), 0.3 + 0.6 * next());
        let y = move |x: f32| y0 + tilt * (x - 0.5) + bend * (x - 0.5) * (x - 0.5);
        let edge = move |x: f32| (Vec3::new(x, y(x), 1.3), Vec3::new(x, y(x), depth));
        let surface = move |p: Vec3| p.y - y(p.x);
        let tol = 0.02 + bend.abs() * 0.01 + 0.02 * 0.45;
        let run = |before: bool| {
            let mut obj = block(4);
            let mut c = VolumeCutter::new(CutParameters {
                snap_epsilon: 0.02,
                ..Default::default()
            });
            c.two_face_points_only = before;
            sweep(&mut obj, &mut c, &edge, &range(-0.1, stop, 30), &surface, tol, 1);
            let (v0, m0) = (obj.rest_measure(), obj.total_mass());
            c.finish(&mut obj);
            check_step(&obj, v0, m0, &surface, tol);
            assert_eq!(volume_components(&obj), 1);
            let (area, deepest) = opened_cut(&obj);
            (area, deepest, lowest_cut(&obj), c.end_openings())
        };
        let label = format!("y0 {y0} tilt {tilt} bend {bend} depth {depth} stop {stop}");
        let (area, deepest, lowest, ends) = run(false);
        let (area_before, _, _, _) = run(true);
        end_openings += ends;
        assert!(
            deepest <= stop + 1e-4 && deepest >= stop - h,
            "{label}: opening at x = {deepest}"
        );
        assert!(
            lowest >= depth - 1e-4 && lowest <= depth + h,
            "{label}: opening down to z = {lowest}"
        );
        assert!(area >= area_before - 1e-9, "{label}: {area} < {area_before}");
        gained += area - area_before;
    }
    assert!(
        gained > 0.0,
        "one face point or none opened nothing more in any stroke"
    );
    assert!(end_openings > 0, "no tet opened by the blade end's path");
}

/// Seeded strokes ending inside the bundled 25k liver (the blade's lower end inside the
/// organ, stopping inside): every invariant after every step; one component; the
/// opening never below the blade or ahead of it; partial tets with one face point (case
/// (c), 3 edges on a path, and case (b)) open.
#[test]
fn seeded_strokes_ending_inside_the_bundled_liver_open_up_to_the_blade() {
    let mut next = seeded(25);
    let mut one_face_point_opened = 0;
    let mut end_openings = 0;
    for _ in 0..2 {
        let Some(mut obj) = liver("liver_tet_25k.msh") else {
            return;
        };
        let (y0, tilt) = (90.0 + 40.0 * next(), 0.2 * next() - 0.1);
        let (tip, stop) = (140.0 + 30.0 * next(), 130.0 + 60.0 * next());
        let y = move |x: f32| y0 + tilt * (x - 100.0);
        let edge = move |x: f32| (Vec3::new(x, y(x), 230.0), Vec3::new(x, y(x), tip));
        let surface = move |p: Vec3| (p.y - y(p.x)) / (1.0 + tilt * tilt).sqrt();
        let mut c = VolumeCutter::new(CutParameters::default());
        sweep(&mut obj, &mut c, &edge, &range(20.0, stop, 60), &surface, 1e-2, 1);
        let (v0, m0) = (obj.rest_measure(), obj.total_mass());
        c.finish(&mut obj);
        check_step(&obj, v0, m0, &surface, 1e-2);
        let label = format!("y0 {y0} tilt {tilt} tip {tip} stop {stop}");
        assert_eq!(volume_components(&obj), 1, "{label}");
        let (area, deepest) = opened_cut(&obj);
        assert!(
            area > 0.0 && deepest <= stop + 1e-2,
            "{label}: opening at x = {deepest}"
        );
        assert!(lowest_cut(&obj) >= tip - 1e-2, "{label}");
        one_face_point_opened += c
            .partial_outcomes()
            .iter()
            .filter(|((_, f, o), _)| *f == 1 && *o == PartialOpening::Opened)
            .map(|(_, n)| n)
            .sum::<usize>();
        end_openings += c.end_openings();
    }
    assert!(one_face_point_opened > 0);
    assert!(end_openings > 0, "no tet opened by the blade end's path");
}

/// The partial patterns whose blade points all lie on one face (1 edge + a face point on a
/// face holding it, or none; 2 edges on a face with no face point or with the point on that
/// face) open once the points where the blade's boundary crossed the other faces are
/// given (`TetRecord::ends`), planned on one tet: a fan from an inside centre, face points
/// made nodes, every invariant; without them nothing opens (as before).
#[test]
fn one_face_partial_cases_open_with_the_blade_boundary_points() {
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    use PartialKind::*;
    let fp = |k: usize| (k, Vec3::new(0.4, 0.3, 0.3));
    // (family, cut edges, blade face points, boundary points, distinct cut faces).
    type Case = (
        PartialKind,
        Vec<usize>,
        Vec<(usize, Vec3)>,
        Vec<(usize, Vec3)>,
        usize,
    );
    let cases: [Case; 5] = [
        // 1 edge (01, on faces 2 and 3) + the blade on face 2, its end's path through face 3.
        (OneEdge, vec![0], vec![fp(2)], vec![fp(3)], 2),
        // 1 edge, the blade pierced nothing: its end's path through faces 2 and 3.
        (OneEdge, vec![0], vec![], vec![fp(2), fp(3)], 2),
        // 2 edges on face 3 (01, 02), no face point; the path through face 2 (holds 01).
        (TwoEdgesOnFace, vec![0, 1], vec![], vec![fp(2)], 2),
        // The same with the blade's point on face 3 (the face holding both edges).
        (TwoEdgesOnFace, vec![0, 1], vec![fp(3)], vec![fp(2)], 2),
        // 2 edges on face 3, the path through faces 2 and 1 (the blade end passed through).
        (TwoEdgesOnFace, vec![0, 1], vec![], vec![fp(2), fp(1)], 3),
    ];
    for (kind, edges, faces, ends, expect) in cases {
        let label = format!(
            "{kind:?} {edges:?} {} face points {} ends",
            faces.len(),
            ends.len()
        );
        let e: Vec<(usize, f32)> = edges.iter().map(|&k| (k, 0.5)).collect();
        // Without the boundary points: nothing to open.
        let obj = VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 3]]).build().unwrap();
        let mut plan = transaction::VolumePlan::new(&obj, &VolumeCutState::default(), 0.0, true);
        assert!(plan.remesh_with_faces(VolumeKey::Tet(0), TetCase::Partial(kind), &e, &faces));
        assert_eq!(
            plan.partial_outcomes
                .get(&(kind, faces.len() as u8, PartialOpening::NothingToOpen)),
            Some(&1),
            "{label}: {:?}",
            plan.partial_outcomes
        );
        // With them: a cone.
        let mut obj = VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 3]]).build().unwrap();
        let (v0, m0) = (obj.rest_measure(), obj.total_mass());
        let mut plan = transaction::VolumePlan::new(&obj, &VolumeCutState::default(), 0.0, true);
        assert!(plan.remesh_with_ends(VolumeKey::Tet(0), TetCase::Partial(kind), &e, &faces, &ends));
        let n = (faces.len() + ends.len()) as u8;
        assert_eq!(
            plan.partial_outcomes.get(&(kind, n, PartialOpening::Opened)),
            Some(&1),
            "{label}: {:?}",
            plan.partial_outcomes
        );
        assert_eq!(plan.end_openings, 1, "{label}");
        let (state, _) = plan.finish().unwrap().apply(&mut obj, false);
        check_step(&obj, v0, m0, &|_| 0.0, f32::MAX);
        let r = obj.nodes().rest_positions();
        let geo = distinct_rest_faces(&state.cut_faces, r);
        assert_eq!(geo.len(), expect, "{label}");
        let (&_, &c) = state.centers.iter().next().expect("a centre");
        assert!(
            state.interior_of[&c].min_element() >= 1e-3,
            "{label}: centre inside"
        );
        assert!(
            obj.nodes().flags()[c as usize].contains(crate::mesh::NodeFlags::CRACK_TIP),
            "{label}: the centre is the front"
        );
        // Points on faces not holding two cut edges become face nodes.
        assert!(!state.face_nodes.is_empty(), "{label}");
        assert!(
            obj.tets().unwrap().len() > 1 + edges.len(),
            "{label}: more than the splits"
        );
    }
}

/// One tet, real sweeps whose blade points lie on one face: (a) a vertical blade ending
/// inside, one cut edge (23) and the blade on face 123 (holding it), its lower end's path
/// through face 023; (b) a horizontal blade moving down through the tet past its bottom in
/// one step,
/// two cut edges on face 023 (02, 23) and no blade point, its end's path through faces 123
/// and 012. Both opened nothing before; now the cut opens (cut faces, the edge node where
/// the cut reaches the boundary duplicated), every invariant after every step.
#[test]
fn a_blade_whose_points_lie_on_one_face_opens_the_tet() {
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    type Edge = Box<dyn Fn(f32) -> (Vec3, Vec3)>;
    // (label, blade at stroke parameter, parameters, family, blade points before).
    type Stroke = (&'static str, Edge, Vec<f32>, PartialKind, Option<u8>);
    let strokes: [Stroke; 2] = [
        (
            "vertical blade ending inside",
            Box::new(|x| (Vec3::new(x, 0.3, 2.0), Vec3::new(x, 0.3, 0.2))),
            range(-0.5, 0.3, 8),
            PartialKind::OneEdge,
            Some(1),
        ),
        (
            "horizontal blade passing down",
            Box::new(|z| (Vec3::new(-1.0, 0.3, z), Vec3::new(0.6, 0.3, z))),
            // One step: the blade is never inside at a step's end (no blade point).
            range(2.0, -0.3, 1),
            PartialKind::TwoEdgesOnFace,
            None,
        ),
    ];
    for (label, edge, xs, kind, blade_points) in strokes {
        for with_ends in [false, true] {
            let mut obj = VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 3]]).build().unwrap();
            let (v0, m0) = (obj.rest_measure(), obj.total_mass());
            let mut c = VolumeCutter::new(CutParameters::default());
            for (i, w) in xs.windows(2).enumerate() {
                let hits = sweep_hits_volume(&obj, c.excluded(), edge(w[0]), edge(w[1]));
                let ends = if with_ends {
                    sweep_end_pierces_volume(&obj, c.excluded(), edge(w[0]), edge(w[1]), i == 0)
                } else {
                    Vec::new()
                };
                c.step_with_ends(&mut obj, &hits, &ends, Vec3::ZERO);
                assert!(c.last_error().is_none(), "{label}");
                check_step(&obj, v0, m0, &|p| p.y - 0.3, 1e-4);
            }
            c.finish(&mut obj);
            check_step(&obj, v0, m0, &|p| p.y - 0.3, 1e-4);
            assert_eq!(volume_components(&obj), 1, "{label}");
            let cut = obj
                .triangles()
                .iter()
                .filter(|(s, _)| obj.triangles().flags(*s).contains(ElementFlags::CUT_SURFACE))
                .count();
            let outcomes = c.partial_outcomes();
            if !with_ends {
                let n = blade_points.unwrap_or(0);
                assert_eq!(
                    outcomes.get(&(kind, n, PartialOpening::NothingToOpen)),
                    Some(&1),
                    "{label}: {outcomes:?}"
                );
                assert_eq!(cut, 0, "{label}: nothing opened before");
                continue;
            }
            let opened: usize = outcomes
                .iter()
                .filter(|((k, _, o), _)| *k == kind && *o == PartialOpening::Opened)
                .map(|(_, n)| n)
                .sum();
            assert_eq!(opened, 1, "{label}: {outcomes:?}");
            assert_eq!(c.end_openings(), 1, "{label}");
            assert!(cut >= 2, "{label}: {cut} cut-surface triangles (both sides)");
            assert!(c.counters().nodes_duplicated >= 1, "{label}: the star separates");
        }
    }
}

/// A face point within `FACE_NODE_MIN_BARY` of an edge inside the face (here the segment
/// from the split edge's node to the opposite corner) is snapped onto that edge: a face
/// node on it, the tets holding it bisected, and the tet opens now; with the snap off it
/// falls back to the splits (the rule before) and opens nothing.
#[test]
fn a_face_point_near_an_inner_edge_snaps_onto_it_and_the_tet_opens() {
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    // Edge 01 cut at 0.5 (node m); on face 3 (0, 2, 1) the point 0.03 off the segment m-2.
    let e = [(0usize, 0.5f32)];
    let faces = [(3usize, Vec3::new(0.2425, 0.485, 0.2725))];
    let ends = [(2usize, Vec3::new(0.4, 0.3, 0.3))];
    let kind = PartialKind::OneEdge;
    for snap in [false, true] {
        let mut obj = VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 3]]).build().unwrap();
        let (v0, m0) = (obj.rest_measure(), obj.total_mass());
        let mut plan = transaction::VolumePlan::new(&obj, &VolumeCutState::default(), 0.0, true);
        plan.snap_face_points = snap;
        assert!(plan.remesh_with_ends(VolumeKey::Tet(0), TetCase::Partial(kind), &e, &faces, &ends));
        let opened = plan
            .partial_outcomes
            .get(&(kind, 2, PartialOpening::Opened))
            .copied();
        let fell_back = plan
            .partial_outcomes
            .get(&(kind, 2, PartialOpening::FellBack))
            .copied();
        let snapped = plan.snapped_face_points;
        let (state, _) = plan.finish().unwrap().apply(&mut obj, false);
        check_step(&obj, v0, m0, &|_| 0.0, f32::MAX);
        if !snap {
            assert_eq!(fell_back, Some(1), "no snap: the fallback");
            assert!(state.cut_faces.is_empty());
            continue;
        }
        assert_eq!(opened, Some(1), "snapped: opens");
        assert_eq!(snapped, 1);
        assert_eq!(state.face_nodes.len(), 2, "the snapped and the plain face node");
        // The snapped node lies on the segment m-2 (y = 1 - 2x, z = 0 at rest).
        let key = crate::cut::volume::transaction::sorted3([0, 1, 2]);
        let n = state.face_nodes[&key];
        let r = obj.nodes().rest_positions()[n as usize];
        assert!(r.z.abs() < 1e-6 && (r.y - (1.0 - 2.0 * r.x)).abs() < 1e-5, "{r}");
        assert!(!state.cut_faces.is_empty());
        let q = created_tet_quality(&obj);
        assert!(q.min_dihedral_deg > 1.0, "{q:?}");
    }
}

/// The BVH query of where the blade's boundary crosses tet faces gives the brute-force
/// answer, and a face shared by two tets is one crossing: both tets get bitwise the same
/// point and time.
#[test]
fn end_pierces_from_the_bvh_match_brute_force_and_shared_faces_agree() {
    use crate::collision::node_path::{SweepBoundary, TetEndPierce, sweep_end_pierces_tets};
    use crate::collision::{Aabb, Bvh};
    use crate::mesh::geometry::TET_FACES;
    let obj = block(3);
    let tets = obj.tets().unwrap();
    let pos = obj.nodes().positions();
    let bvh: Bvh<Aabb> = Bvh::build_tets(pos, tets);
    let mut next = seeded(7);
    let mut shared = 0;
    for _ in 0..20 {
        let mut pt = || Vec3::new(next(), next(), next()) * 1.2 - Vec3::splat(0.1);
        let (e0, e1) = ((pt(), pt()), (pt(), pt()));
        let none = crate::collision::ExcludedFeatures::new();
        let mut fast = Vec::new();
        let ends = SweepBoundary {
            e0,
            e1,
            start_edge: true,
        };
        sweep_end_pierces_tets(&bvh, pos, tets, &none, ends, &mut Vec::new(), &mut fast);
        let mut slow = sweep_end_pierces_volume(&obj, &none, e0, e1, true);
        let key = |p: &TetEndPierce| (p.tet, p.local_face, p.s.to_bits(), p.bary.map(f32::to_bits));
        fast.sort_by_key(key);
        slow.sort_by_key(key);
        assert_eq!(fast, slow);
        // Each crossing as (sorted face, time) → the point in sorted corner order.
        let mut by_face: std::collections::HashMap<([u32; 3], u32), Vec<[u32; 3]>> = Default::default();
        for p in &slow {
            let n = tets.get(p.tet as usize);
            let f = TET_FACES[p.local_face as usize].map(|i| n[i]);
            let mut order = [0usize, 1, 2];
            order.sort_by_key(|&i| f[i]);
            let sorted = order.map(|i| f[i]);
            by_face
                .entry((sorted, p.s.to_bits()))
                .or_default()
                .push(order.map(|i| p.bary[i].to_bits()));
        }
        for ((f, _), pts) in by_face {
            let interior = tets
                .iter()
                .filter(|(_, t)| f.iter().all(|v| t.contains(v)))
                .count()
                == 2;
            if interior {
                assert!(pts.len() >= 2, "an interior face's crossing reaches both tets");
                assert!(pts.iter().all(|b| *b == pts[0]), "the same point from both sides");
                shared += 1;
            }
        }
    }
    assert!(shared > 0);
}
