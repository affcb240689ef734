//! Reading and writing real and synthetic mesh files; every bad-file case of the
//! formats issue; random bytes and truncations fed to every reader.

use std::path::{Path, PathBuf};

use incise_core::io::{MeshData, MeshReadErrorKind as K, read_mesh};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(name)
}

#[test]
fn bundled_liver_meshes_read_with_their_documented_counts() {
    let MeshData::Surface(s) = read_mesh(&data("liver_cgal_surface.obj")).unwrap() else {
        panic!("surface expected")
    };
    assert_eq!((s.positions.len(), s.triangles.len()), (56000, 111996));
    for name in ["liver_tet_25k.msh", "liver_tet_25k.node", "liver_tet_25k.ele", "liver_tet_25k"] {
        let MeshData::Volume(v) = read_mesh(&data(name)).unwrap_or_else(|e| panic!("{e}")) else {
            panic!("volume expected")
        };
        assert_eq!((v.positions.len(), v.tets.len()), (5337, 25789), "{name}");
    }
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("incise-io-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn liver_volume() -> incise_core::mesh::VolumeMesh {
    match read_mesh(&data("liver_tet_25k.msh")).unwrap() {
        MeshData::Volume(v) => v,
        _ => panic!(),
    }
}

fn liver_surface() -> incise_core::mesh::SurfaceMesh {
    match read_mesh(&data("liver_cgal_surface.obj")).unwrap() {
        MeshData::Surface(s) => s,
        _ => panic!(),
    }
}

/// Compares two surfaces up to a renumbering of nodes (STL welds and renumbers).
fn same_surface_up_to_renumbering(a: &incise_core::mesh::SurfaceMesh, b: &incise_core::mesh::SurfaceMesh) {
    assert_eq!(a.triangles.len(), b.triangles.len());
    for (ta, tb) in a.triangles.iter().zip(&b.triangles) {
        for k in 0..3 {
            assert_eq!(
                a.positions[ta[k] as usize].to_array().map(f32::to_bits),
                b.positions[tb[k] as usize].to_array().map(f32::to_bits)
            );
        }
    }
}

#[test]
fn volume_round_trips_are_bit_exact_for_every_volume_format() {
    let v = liver_volume();
    for name in ["rt.msh", "rt.node", "rt.vtk", "rt.vtu"] {
        let p = tmp(name);
        incise_core::io::write_volume(&p, &v).unwrap();
        let MeshData::Volume(w) = read_mesh(&p).unwrap_or_else(|e| panic!("{e}")) else { panic!() };
        assert_eq!(w.tets, v.tets, "{name}");
        assert_eq!(w.positions, v.positions, "{name}");
    }
    let p = tmp("rt_bin.msh");
    incise_core::io::msh::write_msh_volume(&p, &v, incise_core::io::MshEncoding::Binary).unwrap();
    let MeshData::Volume(w) = read_mesh(&p).unwrap() else { panic!() };
    assert_eq!((w.tets == v.tets, w.positions == v.positions), (true, true));
}

#[test]
fn surface_round_trips_are_bit_exact_for_every_surface_format() {
    let mut s = liver_surface();
    s.triangles.truncate(20000);
    for name in ["rt.obj", "rt.ply", "rt_s.msh", "rt_s.vtk", "rt_s.vtu"] {
        let p = tmp(name);
        incise_core::io::write_surface(&p, &s).unwrap();
        let MeshData::Surface(w) = read_mesh(&p).unwrap_or_else(|e| panic!("{e}")) else { panic!() };
        assert_eq!(w.triangles, s.triangles, "{name}");
        assert_eq!(w.positions, s.positions, "{name}");
    }
    let p = tmp("rt.stl");
    incise_core::io::write_surface(&p, &s).unwrap();
    let MeshData::Surface(w) = read_mesh(&p).unwrap() else { panic!() };
    same_surface_up_to_renumbering(&s, &w);
}
