//! Unit tests of the writers of objects, the quality measures and property-based round
//! trips (bad files and real meshes live in `core/tests/io.rs`).

use std::path::PathBuf;

use glam::{Vec2, Vec3};
use proptest::prelude::*;

use super::vtk::read_vtk_with_extras;
use super::*;
use crate::mesh::quality::{tet_quality, triangle_quality};
use crate::mesh::{ElementFlags, SurfaceBuilder, VolumeBuilder};
use crate::scene::procedural::{sheet, tet_block};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("incise-io-unit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn quality_of_regular_and_right_elements_matches_closed_forms() {
    let s = 1.0 / 2f32.sqrt();
    let regular = [
        Vec3::new(1., 0., -s),
        Vec3::new(-1., 0., -s),
        Vec3::new(0., -1., s),
        Vec3::new(0., 1., s),
    ];
    let q = tet_quality(regular);
    assert!((q.radius_ratio - 1.0).abs() < 1e-6 && (q.aspect - 1.0).abs() < 1e-6);
    let d = (1.0f64 / 3.0).acos().to_degrees();
    assert!((q.min_dihedral_deg - d).abs() < 1e-4 && (q.max_dihedral_deg - d).abs() < 1e-4);
    // The corner tet: three right dihedral angles, three of acos(1/√3).
    let corner = tet_quality([Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z]);
    assert!((corner.max_dihedral_deg - 90.0).abs() < 1e-4);
    assert!((corner.min_dihedral_deg - (1.0f64 / 3f64.sqrt()).acos().to_degrees()).abs() < 1e-4);
    assert!((corner.volume - 1.0 / 6.0).abs() < 1e-12);
    // Inverted: the radius ratio changes sign.
    let inv = tet_quality([Vec3::ZERO, Vec3::Y, Vec3::X, Vec3::Z]);
    assert!((inv.radius_ratio + corner.radius_ratio).abs() < 1e-12 && inv.volume < 0.0);
    let t = triangle_quality([Vec3::ZERO, Vec3::X, Vec3::new(0.5, 3f32.sqrt() / 2.0, 0.0)]);
    assert!((t.min_angle_deg - 60.0).abs() < 1e-4 && (t.aspect - 1.0).abs() < 1e-6);
    let r = triangle_quality([Vec3::ZERO, Vec3::X, Vec3::Y]);
    assert!((r.min_angle_deg - 45.0).abs() < 1e-4 && (r.max_angle_deg - 90.0).abs() < 1e-4);
}

#[test]
fn check_of_procedural_meshes_agrees_with_their_construction() {
    let r = check::check_mesh(&MeshData::Volume(tet_block(3, 2.0)));
    assert!(r.well_formed, "{:?}", r.problems);
    assert_eq!(r.tets, 6 * 27);
    assert!((r.volume - 8.0).abs() < 1e-5 && (r.area - 24.0).abs() < 1e-4);
    assert_eq!(r.surface_topology.euler_characteristic, 2);
    let s = check::check_mesh(&MeshData::Surface(sheet(4, 3, 1.0, 1.0)));
    assert!(s.well_formed && !s.surface_topology.closed);
    assert_eq!(s.surface_topology.boundary_edges, 2 * (4 + 3));
}

#[test]
fn volume_object_writes_vtu_with_quality_and_cut_flags() {
    let mut obj = VolumeBuilder::new(tet_block(2, 1.0).positions, tet_block(2, 1.0).tets)
        .build()
        .unwrap();
    let n_tets = obj.tets().unwrap().len();
    let n_tris = obj.triangles().len();
    {
        let parts = obj.parts_mut();
        let tets = parts.tets.unwrap();
        tets.set_flags(3, ElementFlags::CUT_CREATED);
        parts.triangles.set_flags(5, ElementFlags::CUT_SURFACE);
    }
    for ext in ["vtu", "vtk"] {
        let p = tmp(&format!("obj.{ext}"));
        write_object(&p, &obj).unwrap();
        let (mesh, extras) = read_vtk_with_extras(&p).unwrap();
        let MeshData::Volume(v) = mesh else { panic!() };
        assert_eq!(v.tets, obj.tets().unwrap().to_vec());
        assert_eq!(extras.element_flags.len(), n_tets);
        assert_eq!(extras.side_triangles.len(), n_tris);
        let created: Vec<usize> = (0..n_tets)
            .filter(|&i| extras.element_flags[i].contains(ElementFlags::CUT_CREATED))
            .collect();
        assert_eq!(created, vec![3]);
        let cut: Vec<usize> = (0..n_tris)
            .filter(|&i| extras.side_triangles[i].1.contains(ElementFlags::CUT_SURFACE))
            .collect();
        assert_eq!(cut, vec![5]);
        assert_eq!(extras.side_triangles[5].0, obj.triangles().get(5));
    }
    let text = std::fs::read_to_string(tmp("obj.vtu")).unwrap();
    for name in ["quality", "created_by_cut", "cut_surface", "boundary"] {
        assert!(text.contains(&format!("Name=\"{name}\"")), "{name}");
    }
    // OBJ: the boundary surface on the boundary nodes only; closed.
    let p = tmp("obj_boundary.obj");
    write_object(&p, &obj).unwrap();
    let MeshData::Surface(s) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!(s.triangles.len(), n_tris);
    assert_eq!(
        s.positions.len(),
        26,
        "the 27 nodes of a 2x2x2 block less its centre"
    );
    assert!(check::check_mesh(&MeshData::Surface(s)).surface_topology.closed);
    // MSH and TetGen: the tets.
    for ext in ["msh", "node"] {
        let p = tmp(&format!("obj.{ext}"));
        write_object(&p, &obj).unwrap();
        let MeshData::Volume(v) = read_mesh(&p).unwrap() else {
            panic!()
        };
        assert_eq!(v.tets, obj.tets().unwrap().to_vec());
    }
}

#[test]
fn surface_object_with_uv_writes_obj_with_uv_and_current_positions() {
    let m = sheet(3, 2, 2.0, 1.0);
    let uv: Vec<Vec2> = m.positions.iter().map(|p| Vec2::new(p.x / 2.0, p.y)).collect();
    let mut obj = SurfaceBuilder::new(m.positions.clone(), m.triangles.clone())
        .uv(uv.clone())
        .build()
        .unwrap();
    obj.nodes_mut().positions_mut()[0] += Vec3::Z;
    let p = tmp("uv_obj.obj");
    write_object(&p, &obj).unwrap();
    let MeshData::Surface(s) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!(s.uv.as_deref(), Some(&uv[..]));
    assert_eq!(
        s.positions[0],
        m.positions[0] + Vec3::Z,
        "the current configuration is written"
    );
    assert_eq!(s.triangles, m.triangles);
    let r = check::check_object(&obj);
    assert!(r.well_formed && !r.surface_topology.closed);
}

fn arb_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1e3f32..1e3f32,
        any::<f32>().prop_filter("finite", |v| v.is_finite()),
        Just(0.0f32),
        Just(-0.0f32),
        Just(f32::MIN_POSITIVE),
        Just(f32::MAX),
    ]
}

fn arb_mesh() -> impl Strategy<Value = (Vec<Vec3>, Vec<[u32; 4]>)> {
    (4usize..40).prop_flat_map(|n| {
        (
            prop::collection::vec(
                (arb_f32(), arb_f32(), arb_f32()).prop_map(|(x, y, z)| Vec3::new(x, y, z)),
                n,
            ),
            prop::collection::vec([0..n as u32, 0..n as u32, 0..n as u32, 0..n as u32], 1..30),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// Any node coordinates (finite f32, extremes included) and any connectivity read
    /// back bit-exactly from every format (readers check structure, not geometry).
    #[test]
    fn any_mesh_round_trips_bit_exactly_through_every_format((p, tets) in arb_mesh()) {
        let vol = VolumeMesh { positions: p.clone(), tets: tets.clone() };
        for ext in ["msh", "node", "vtk", "vtu"] {
            let path = tmp(&format!("prop.{ext}"));
            write_volume(&path, &vol).unwrap();
            let MeshData::Volume(v) = read_mesh(&path).unwrap() else { panic!() };
            prop_assert_eq!(v.positions.iter().map(|q| q.to_array().map(f32::to_bits)).collect::<Vec<_>>(),
                            p.iter().map(|q| q.to_array().map(f32::to_bits)).collect::<Vec<_>>(), "{}", ext);
            prop_assert_eq!(&v.tets, &tets);
        }
        let path = tmp("prop_b.msh");
        msh::write_msh_volume(&path, &vol, MshEncoding::Binary).unwrap();
        let MeshData::Volume(v) = read_mesh(&path).unwrap() else { panic!() };
        prop_assert_eq!(&v.tets, &tets);
        let tris: Vec<[u32; 3]> = tets.iter().map(|t| [t[0], t[1], t[2]]).collect();
        let uv: Vec<Vec2> = p.iter().map(|q| Vec2::new(q.x, q.z)).collect();
        let surf = SurfaceMesh { positions: p.clone(), triangles: tris.clone(), uv: Some(uv.clone()) };
        for ext in ["obj", "ply"] {
            let path = tmp(&format!("prop.{ext}"));
            write_surface(&path, &surf).unwrap();
            let MeshData::Surface(s) = read_mesh(&path).unwrap() else { panic!() };
            prop_assert_eq!(&s.triangles, &tris);
            prop_assert_eq!(s.positions.iter().map(|q| q.to_array().map(f32::to_bits)).collect::<Vec<_>>(),
                            p.iter().map(|q| q.to_array().map(f32::to_bits)).collect::<Vec<_>>(), "{}", ext);
            prop_assert_eq!(s.uv.as_deref().map(|u| u.iter().map(|w| w.to_array().map(f32::to_bits)).collect::<Vec<_>>()),
                            Some(uv.iter().map(|w| w.to_array().map(f32::to_bits)).collect::<Vec<_>>()));
        }
    }
}
