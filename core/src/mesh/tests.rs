//! Unit tests of storage, builders, topology and masses.

use glam::{Vec2, Vec3};

use super::*;
use crate::scene::procedural::{ellipsoid, sheet, tet_block};

#[test]
fn sheet_mass_equals_density_times_area() {
    let m = sheet(8, 5, 2.0, 1.0);
    let obj = SurfaceBuilder::new(m.positions, m.triangles)
        .uv(m.uv.unwrap())
        .density(3.0)
        .build()
        .unwrap();
    obj.assert_well_formed();
    assert!((obj.rest_measure() - 2.0).abs() < 1e-9);
    assert!(
        (obj.total_mass() - 6.0).abs() / 6.0 < 1e-6,
        "{}",
        obj.total_mass()
    );
    assert!(obj.nodes().has_uv());
    assert!(obj.tets().is_none());
    assert!(obj.topology().faces().is_none());
    // Euler: E = V + F - 1 for a disc.
    assert_eq!(obj.springs().len(), obj.nodes().len() + obj.triangles().len() - 1);
}

#[test]
fn block_mass_equals_density_times_volume_and_is_conforming() {
    let b = tet_block(4, 2.0);
    assert_eq!(b.tets.len(), 6 * 64);
    let obj = VolumeBuilder::new(b.positions, b.tets)
        .density(0.5)
        .build()
        .unwrap();
    obj.assert_well_formed();
    assert!((obj.rest_measure() - 8.0).abs() < 1e-5);
    assert!((obj.total_mass() - 4.0).abs() / 4.0 < 1e-6);
    let ft = obj.topology().face_tets().unwrap();
    let boundary = ft.iter().filter(|f| f[1] == crate::ids::INVALID).count();
    // 6 sides × 16 squares × 2 triangles.
    assert_eq!(boundary, 6 * 16 * 2);
    assert_eq!(obj.triangles().len(), boundary);
    assert!(!obj.nodes().has_uv());
}

#[test]
fn block_of_26_has_the_documented_size() {
    let b = tet_block(26, 1.0);
    assert_eq!(b.positions.len(), 19_683);
    assert_eq!(b.tets.len(), 105_456);
}

#[test]
fn ellipsoid_is_closed_and_outward() {
    let e = ellipsoid(Vec3::new(2.0, 1.0, 1.0), 3);
    let obj = SurfaceBuilder::new(e.positions, e.triangles).build().unwrap();
    obj.assert_well_formed();
    // Closed: every edge in exactly two triangles.
    let ee = obj.topology().edge_elements();
    assert!((0..ee.rows()).all(|i| ee.row(i).len() == 2));
    // Outward: positive enclosed volume.
    let p = obj.nodes().positions();
    let vol: f64 = obj
        .triangles()
        .iter()
        .map(|(_, t)| {
            p[t[0] as usize]
                .as_dvec3()
                .dot(p[t[1] as usize].as_dvec3().cross(p[t[2] as usize].as_dvec3()))
                / 6.0
        })
        .sum();
    assert!(vol > 0.9 * 4.0 / 3.0 * std::f64::consts::PI * 2.0, "{vol}");
}

#[test]
fn layered_surface_has_two_layers_joined_by_springs() {
    let m = sheet(4, 4, 1.0, 1.0);
    let n = m.positions.len();
    let obj = SurfaceBuilder::new(m.positions, m.triangles)
        .layered(0.1, SpringMaterial::default())
        .build()
        .unwrap();
    obj.assert_well_formed();
    assert_eq!(obj.kind(), ObjectKind::Layered);
    assert_eq!(obj.nodes().len(), 2 * n);
    let single_layer_springs = n + 32 - 1;
    assert_eq!(obj.springs().len(), 2 * single_layer_springs + n);
    let z = obj.nodes().positions()[n].z;
    assert!(
        (z + 0.1).abs() < 1e-6,
        "second layer offset against +z normals: {z}"
    );
    assert!((obj.total_mass() - 2.0).abs() < 1e-5);
}

#[test]
fn builder_names_the_bad_element() {
    let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
    assert_eq!(
        VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 7]])
            .build()
            .unwrap_err(),
        MeshBuildError::IndexOutOfRange {
            element: 0,
            index: 7,
            node_count: 4
        }
    );
    assert_eq!(
        VolumeBuilder::new(p.clone(), vec![[0, 1, 2, 3], [0, 1, 1, 3]])
            .build()
            .unwrap_err(),
        MeshBuildError::RepeatedNode { element: 1, node: 1 }
    );
    assert!(matches!(
        VolumeBuilder::new(p.clone(), vec![[0, 2, 1, 3]])
            .build()
            .unwrap_err(),
        MeshBuildError::InvertedElement { element: 0, .. }
    ));
    let fixed = VolumeBuilder::new(p.clone(), vec![[0, 2, 1, 3]])
        .fix_orientation(true)
        .build()
        .unwrap();
    fixed.assert_well_formed();
    let flat = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)];
    assert!(matches!(
        VolumeBuilder::new(flat, vec![[0, 1, 2, 3]]).build().unwrap_err(),
        MeshBuildError::DegenerateElement { element: 0, .. }
    ));
    let mut nan = p.clone();
    nan[2].y = f32::NAN;
    assert!(matches!(
        SurfaceBuilder::new(nan, vec![[0, 1, 2]]).build().unwrap_err(),
        MeshBuildError::NonFiniteCoordinate {
            node: 2,
            axis: 'y',
            ..
        }
    ));
    assert!(matches!(
        SurfaceBuilder::new(vec![Vec3::ZERO, Vec3::X, 2.0 * Vec3::X], vec![[0, 1, 2]])
            .build()
            .unwrap_err(),
        MeshBuildError::DegenerateElement { element: 0, .. }
    ));
    assert_eq!(
        SurfaceBuilder::new(p.clone(), vec![[0, 1, 2]])
            .uv(vec![Vec2::ZERO])
            .build()
            .unwrap_err(),
        MeshBuildError::UvCountMismatch {
            expected: 4,
            found: 1
        }
    );
    assert!(matches!(
        SurfaceBuilder::new(p, vec![[0, 1, 2]])
            .density(-1.0)
            .build()
            .unwrap_err(),
        MeshBuildError::InvalidParameter { name: "density", .. }
    ));
}

#[test]
fn empty_and_single_node_meshes_build() {
    let e = SurfaceBuilder::new(vec![], vec![]).build().unwrap();
    e.assert_well_formed();
    assert_eq!(e.total_mass(), 0.0);
    let s = VolumeBuilder::new(vec![Vec3::ONE], vec![]).build().unwrap();
    s.assert_well_formed();
    assert_eq!(s.nodes().len(), 1);
}

#[test]
fn node_spring_incidence_lists_each_spring_at_both_ends() {
    let b = tet_block(2, 1.0);
    let obj = VolumeBuilder::new(b.positions, b.tets).build().unwrap();
    let csr = obj.topology().node_springs();
    let mut count = vec![0; obj.springs().len()];
    for n in 0..csr.rows() {
        for &s in csr.row(n) {
            let e = obj.springs().endpoints()[s as usize];
            assert!(e.contains(&(n as u32)));
            count[s as usize] += 1;
        }
    }
    assert!(count.iter().all(|&c| c == 2));
}

#[test]
fn well_formed_check_detects_corruption() {
    let b = tet_block(2, 1.0);
    let mut obj = VolumeBuilder::new(b.positions, b.tets).build().unwrap();
    obj.nodes_mut().positions_mut()[3].x = f32::NAN;
    assert!(matches!(
        obj.check_well_formed(),
        Err(WellFormedError::NonFinite { node: 3, .. })
    ));
    let b = tet_block(2, 1.0);
    let mut obj = VolumeBuilder::new(b.positions, b.tets).build().unwrap();
    obj.springs_mut().endpoints_mut()[0] = [1, 1];
    assert!(obj.check_well_formed().is_err());
    let b = tet_block(2, 1.0);
    let mut obj = VolumeBuilder::new(b.positions, b.tets).build().unwrap();
    obj.epoch += 1;
    assert!(obj.check_well_formed().is_err());
}

#[test]
fn element_slots_are_reused_after_removal() {
    let mut s = TriangleSet::from_elements(vec![[0, 1, 2], [1, 2, 3]]);
    assert!(s.remove(0));
    assert!(!s.remove(0));
    assert!(!s.is_alive(0));
    let slot = s.insert([4, 5, 6], ElementFlags::CUT_CREATED);
    assert_eq!(slot, 0);
    assert_eq!(s.get(0), [4, 5, 6]);
    assert_eq!(s.len(), 2);
    assert!(s.flags(0).contains(ElementFlags::CUT_CREATED));
}

#[test]
fn fixed_nodes_have_zero_inverse_mass() {
    let m = sheet(3, 3, 1.0, 1.0);
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles).build().unwrap();
    let n = obj.fix_nodes_where(|x| x.y > 0.99);
    assert_eq!(n, 4);
    for i in 0..obj.nodes().len() {
        let fixed = obj.nodes().rest_positions()[i].y > 0.99;
        assert_eq!(obj.nodes().inv_masses()[i] == 0.0, fixed);
        assert!(obj.nodes().masses()[i] > 0.0);
    }
}

#[test]
fn spring_laws_agree_with_their_tangents() {
    let laws = [
        SpringLaw::Linear,
        SpringLaw::PiecewiseLinear {
            knee: 0.1,
            ratio: 10.0,
        },
        SpringLaw::Nonlinear { c: 2.0 },
    ];
    for law in laws {
        for d in [-0.5f32, -0.05, 0.03, 0.4] {
            let h = 1e-3;
            let num = (law.tension(10.0, 1.0, d + h) - law.tension(10.0, 1.0, d - h)) / (2.0 * h);
            let ana = law.tangent(10.0, 1.0, d);
            assert!(
                (num - ana).abs() <= 1e-2 * ana.abs().max(1.0),
                "{law:?} d={d}: {num} vs {ana}"
            );
        }
    }
}

#[test]
fn topology_matches_a_global_sort_reference() {
    use crate::mesh::geometry::{TET_EDGES, TET_FACES};
    let b = tet_block(3, 1.0);
    let mut obj = VolumeBuilder::new(b.positions, b.tets).build().unwrap();
    // Free a few slots so dead elements are skipped.
    {
        let parts = obj.parts_mut();
        let tets = parts.tets.unwrap();
        for s in [0usize, 7, 40] {
            tets.remove(s);
        }
    }
    obj.rebuild_topology();
    let tets = obj.tets().unwrap();
    let mut pairs: Vec<([u32; 2], u32)> = Vec::new();
    let mut faces: Vec<([u32; 3], u32)> = Vec::new();
    for (slot, t) in tets.iter() {
        for e in TET_EDGES {
            let (a, b) = (t[e[0]], t[e[1]]);
            pairs.push(([a.min(b), a.max(b)], slot as u32));
        }
        for f in TET_FACES {
            let mut s = [t[f[0]], t[f[1]], t[f[2]]];
            s.sort_unstable();
            faces.push((s, slot as u32));
        }
    }
    pairs.sort_unstable();
    faces.sort_unstable();
    let mut edges: Vec<[u32; 2]> = pairs.iter().map(|p| p.0).collect();
    edges.dedup();
    let topo = obj.topology();
    assert_eq!(topo.edges(), edges.as_slice());
    for (i, e) in edges.iter().enumerate() {
        let want: Vec<u32> = pairs.iter().filter(|p| p.0 == *e).map(|p| p.1).collect();
        assert_eq!(topo.edge_elements().row(i), want.as_slice(), "edge {e:?}");
    }
    let mut uf: Vec<[u32; 3]> = faces.iter().map(|f| f.0).collect();
    uf.dedup();
    assert_eq!(topo.faces().unwrap(), uf.as_slice());
    for (i, f) in uf.iter().enumerate() {
        let want: Vec<u32> = faces.iter().filter(|p| p.0 == *f).map(|p| p.1).collect();
        let got = topo.face_tets().unwrap()[i];
        assert_eq!(got[0], want[0]);
        assert_eq!(got[1], *want.get(1).unwrap_or(&crate::ids::INVALID));
    }
}

#[test]
fn patched_surface_topology_equals_a_rebuild() {
    use rand::{RngExt, SeedableRng};
    let m = sheet(12, 9, 1.0, 1.0);
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles).build().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for round in 0..60 {
        // Remove a random live triangle and insert it back split at its centroid.
        let live: Vec<usize> = obj.triangles().iter().map(|(s, _)| s).collect();
        let slot = live[rng.random_range(0..live.len())];
        let t = obj.triangles().get(slot);
        let c = obj.nodes().positions()[t[0] as usize];
        let id = obj.nodes_mut().push(NodeInit::at(c)).0;
        let parts = obj.parts_mut();
        parts.triangles.remove(slot);
        let ins: Vec<(usize, [u32; 3])> = [[t[0], t[1], id], [t[1], t[2], id], [t[2], t[0], id]]
            .into_iter()
            .map(|n| (parts.triangles.insert(n, ElementFlags::NONE), n))
            .collect();
        obj.patch_topology(&[(slot, t)], &ins);
        let fresh = Topology::build(
            obj.nodes().len(),
            obj.triangles(),
            None,
            obj.springs(),
            obj.epoch(),
        );
        assert_eq!(obj.topology(), &fresh, "round {round}");
    }
}

#[test]
fn all_linear_follows_every_mutation_of_the_law_column() {
    let mut s = SpringSet::new();
    let lin = SpringMaterial::default();
    let stiff = SpringMaterial {
        law: SpringLaw::Nonlinear { c: 2.0 },
        ..Default::default()
    };
    assert!(s.all_linear());
    for k in 0..6u32 {
        let m = if k == 2 || k == 4 { &stiff } else { &lin };
        s.push(crate::ids::NodeId(k), crate::ids::NodeId(k + 1), 1.0, m);
    }
    assert!(!s.all_linear());
    s.set_law(crate::ids::SpringId::new(2), SpringLaw::Linear);
    assert!(!s.all_linear());
    // Drops spring 4 (non-linear) and keeps the rest.
    s.retain(|id| id.index() != 4);
    assert!(s.all_linear());
    s.set_law(
        crate::ids::SpringId::new(0),
        SpringLaw::PiecewiseLinear {
            knee: 0.1,
            ratio: 3.0,
        },
    );
    assert!(!s.all_linear());
    s.swap_remove(crate::ids::SpringId::new(0));
    assert!(s.all_linear());
    s.set_law(crate::ids::SpringId::new(3), SpringLaw::Nonlinear { c: 1.0 });
    assert!(!s.all_linear());
    // Out of range: ignored.
    s.set_law(crate::ids::SpringId::new(9), SpringLaw::Nonlinear { c: 1.0 });
    s.truncate(3);
    assert!(s.all_linear());
    assert!(s.laws().iter().all(|l| l.is_linear()));
}
