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
