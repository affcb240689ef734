//! The local topology and boundary patch of volume cuts: after every step of seeded
//! random cuts the patched object equals the same cut with the topology and boundary
//! re-derived whole (canonical order), and a fresh rebuild of itself.

use glam::Vec3;
use proptest::prelude::*;

use super::*;
use crate::cut::CutParameters;
use crate::mesh::{DeformableObject, ElementFlags, VolumeBuilder};
use crate::scene::procedural::tet_block;

fn block(n: usize) -> DeformableObject {
    let m = tet_block(n, 1.0);
    VolumeBuilder::new(m.positions, m.tets)
        .density(3.0)
        .build()
        .unwrap()
}

/// Boundary triangles rotated to start at their smallest node (orientation kept), with
/// whether each is flagged on the cut, sorted.
fn canonical_boundary(obj: &DeformableObject) -> Vec<([u32; 3], bool)> {
    let tris = obj.triangles();
    let mut v: Vec<([u32; 3], bool)> = tris
        .iter()
        .map(|(s, t)| {
            let k = (0..3).min_by_key(|&k| t[k]).unwrap();
            (
                [t[k], t[(k + 1) % 3], t[(k + 2) % 3]],
                tris.flags(s).contains(ElementFlags::CUT_SURFACE),
            )
        })
        .collect();
    v.sort_unstable();
    v
}

/// Springs as sorted `(endpoints, rest length bits, stiffness bits)`.
fn canonical_springs(obj: &DeformableObject) -> Vec<([u32; 2], u32, u32)> {
    let sp = obj.springs();
    let mut v: Vec<_> = (0..sp.len())
        .map(|s| {
            let e = sp.endpoints()[s];
            (
                [e[0].min(e[1]), e[0].max(e[1])],
                sp.rest_lengths()[s].to_bits(),
                sp.stiffnesses()[s].to_bits(),
            )
        })
        .collect();
    v.sort_unstable();
    v
}

/// The patched object `a` (cut by `ca`) against a fresh rebuild of itself and against
/// `b`, the same cut with everything re-derived whole.
fn assert_patch_equals_rebuild(a: &DeformableObject, ca: &VolumeCutter, b: &DeformableObject, what: &str) {
    // The topology against a fresh build, in canonical order (and the indices).
    a.assert_well_formed();
    // The boundary against a fresh derivation from the tets.
    let mut fresh = a.clone();
    fresh.rebuild_boundary();
    let (pa, pf) = (canonical_boundary(a), canonical_boundary(&fresh));
    assert_eq!(pa.len(), pf.len(), "{what}: boundary size");
    for (x, y) in pa.iter().zip(&pf) {
        assert_eq!(x.0, y.0, "{what}: boundary triangle");
    }
    // Cut flags exactly on the cut faces.
    for (s, t) in a.triangles().iter() {
        let mut k = t;
        k.sort_unstable();
        let on_cut = ca.state().cut_faces.contains(&k);
        let flagged = a.triangles().flags(s).contains(ElementFlags::CUT_SURFACE);
        assert_eq!(on_cut, flagged, "{what}: triangle {t:?} cut flag");
    }
    // The same cut with full rebuilds: identical tets, nodes, springs and boundary.
    let (ta, tb) = (a.tets().unwrap(), b.tets().unwrap());
    assert_eq!(ta.slot_count(), tb.slot_count(), "{what}: tet slots");
    for s in 0..ta.slot_count() {
        assert_eq!(ta.is_alive(s), tb.is_alive(s), "{what}: tet {s}");
        if ta.is_alive(s) {
            assert_eq!(ta.get(s), tb.get(s), "{what}: tet {s}");
            assert_eq!(ta.flags(s), tb.flags(s), "{what}: tet {s} flags");
        }
    }
    assert_eq!(a.nodes().rest_positions(), b.nodes().rest_positions(), "{what}");
    assert_eq!(a.nodes().positions(), b.nodes().positions(), "{what}");
    let bits = |o: &DeformableObject| o.nodes().masses().iter().map(|m| m.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(a), bits(b), "{what}: masses");
    assert_eq!(a.nodes().flags(), b.nodes().flags(), "{what}: node flags");
    assert_eq!(canonical_springs(a), canonical_springs(b), "{what}: springs");
    assert_eq!(
        pa,
        canonical_boundary(b),
        "{what}: boundary against the rebuilt cut"
    );
    if let Err(e) = check_conforming_volume(a) {
        panic!("{what}: {e}");
    }
}

/// Cuts `a` (patched) and `b` (rebuilt) with the same blade `edge(x)` over `xs`,
/// comparing them after every step; then withdraws the tool and compares again.
fn twin_sweep(
    a: &mut DeformableObject,
    ca: &mut VolumeCutter,
    b: &mut DeformableObject,
    cb: &mut VolumeCutter,
    edge: &dyn Fn(f32) -> (Vec3, Vec3),
    xs: &[f32],
) {
    for (i, w) in xs.windows(2).enumerate() {
        let ha = sweep_hits_volume(a, ca.excluded(), edge(w[0]), edge(w[1]));
        let hb = sweep_hits_volume(b, cb.excluded(), edge(w[0]), edge(w[1]));
        assert_eq!(ha, hb, "step {i}: the same hits");
        let (oa, ob) = (ca.step(a, &ha, Vec3::ZERO), cb.step(b, &hb, Vec3::ZERO));
        assert!(ca.last_error().is_none(), "{:?}", ca.last_error());
        assert_eq!(oa.removed_tets, ob.removed_tets);
        assert_eq!(oa.inserted_tets, ob.inserted_tets);
        if !oa.inserted_tets.is_empty() {
            // The boundary change names live inserted slots and dead or reused removed ones.
            let ch = ca.last_boundary_change().expect("patched locally");
            // The outcome carries the same change, for the BVH patch.
            assert!(oa.boundary_patched && !ob.boundary_patched);
            assert_eq!(oa.removed_triangles, ch.removed);
            assert_eq!(oa.inserted_triangles, ch.inserted);
            assert!(ch.inserted.iter().all(|&s| a.triangles().is_alive(s)));
            assert!(
                ch.removed
                    .iter()
                    .all(|&s| !a.triangles().is_alive(s) || ch.inserted.contains(&s))
            );
            assert!(
                cb.last_boundary_change().is_none(),
                "the twin re-derives its boundary"
            );
        }
        assert_patch_equals_rebuild(a, ca, b, &format!("step {i}"));
    }
    ca.finish(a);
    cb.finish(b);
    assert_patch_equals_rebuild(a, ca, b, "finish");
}

fn twins(obj: DeformableObject) -> (DeformableObject, VolumeCutter, DeformableObject, VolumeCutter) {
    let ca = VolumeCutter::new(CutParameters::default());
    let mut cb = VolumeCutter::new(CutParameters::default());
    cb.set_full_rebuild(true);
    (obj.clone(), ca, obj, cb)
}

fn range(from: f32, to: f32, steps: usize) -> Vec<f32> {
    (0..=steps)
        .map(|i| from + (to - from) * i as f32 / steps as f32)
        .collect()
}

#[test]
fn a_cut_through_a_block_and_a_crossing_cut_patch_like_a_rebuild() {
    let (mut a, mut ca, mut b, mut cb) = twins(block(4));
    let e1 = |x: f32| (Vec3::new(x, 0.47, 1.3), Vec3::new(x, 0.47, -0.3));
    twin_sweep(&mut a, &mut ca, &mut b, &mut cb, &e1, &range(-0.1, 1.1, 24));
    assert_eq!(volume_components(&a), 2);
    let e2 = |y: f32| (Vec3::new(0.53, y, 1.3), Vec3::new(0.53, y, -0.3));
    twin_sweep(&mut a, &mut ca, &mut b, &mut cb, &e2, &range(-0.1, 1.1, 24));
    assert_eq!(volume_components(&a), 4);
    // The patch changed the boundary locally: cut faces were added as triangles.
    assert!(a.triangles().len() > block(4).triangles().len());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, ..ProptestConfig::default() })]

    /// Tilted, curved, partial and deep strokes (through vertices and along faces at the
    /// grid values), then a second crossing stroke: after every step the patched object
    /// equals the rebuilt one.
    #[test]
    fn seeded_random_cuts_patch_like_a_rebuild_after_every_step(
        y0 in prop_oneof![Just(0.25f32), Just(0.5f32), 0.1f32..0.9],
        tilt in -0.3f32..0.3,
        bend in prop_oneof![Just(0.0f32), -0.5f32..0.5],
        depth in prop_oneof![Just(-0.3f32), 0.2f32..0.8],
        stop in prop_oneof![Just(1.1f32), 0.3f32..0.9],
        x1 in 0.2f32..0.8,
    ) {
        let (mut a, mut ca, mut b, mut cb) = twins(block(3));
        let y = move |x: f32| y0 + tilt * (x - 0.5) + bend * (x - 0.5) * (x - 0.5);
        let edge = move |x: f32| (Vec3::new(x, y(x), 1.3), Vec3::new(x, y(x), depth));
        twin_sweep(&mut a, &mut ca, &mut b, &mut cb, &edge, &range(-0.1, stop, 16));
        let cross = move |t: f32| (Vec3::new(x1, t, 1.3), Vec3::new(x1, t, depth));
        twin_sweep(&mut a, &mut ca, &mut b, &mut cb, &cross, &range(-0.1, 1.1, 16));
    }
}

/// A part of the deep liver cut (`../data` or the shared data; skipped when absent),
/// compared with the rebuilt cut after every step.
#[test]
fn a_cut_into_the_bundled_liver_patches_like_a_rebuild_after_every_step() {
    let Some(path) = crate::test_data::find("liver_tet_25k.msh") else {
        return;
    };
    let crate::io::MeshData::Volume(m) = crate::io::read_mesh(&path).unwrap() else {
        panic!("a volume mesh");
    };
    let obj = VolumeBuilder::new(m.positions, m.tets)
        .fix_orientation(true)
        .build()
        .unwrap();
    let (mut a, mut ca, mut b, mut cb) = twins(obj);
    let y = 110.3;
    let edge = |x: f32| (Vec3::new(x, y, 230.0), Vec3::new(x, y, 110.0));
    twin_sweep(&mut a, &mut ca, &mut b, &mut cb, &edge, &range(60.0, 110.0, 40));
    assert!(ca.counters().primitives_cut > 20, "{:?}", ca.counters());
}
