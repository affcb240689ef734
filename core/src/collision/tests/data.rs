//! The real liver meshes for the tests, read with [`crate::io::read_mesh`] from the copies
//! bundled in the repository's `data/` or the shared ones ([`crate::test_data::find`]; a test
//! skips, with a note, when one is absent).

use glam::Vec3;

use crate::io::{MeshData, read_mesh};

fn bundled(name: &str) -> Option<MeshData> {
    let path = crate::test_data::find(name)?;
    Some(read_mesh(&path).unwrap_or_else(|e| panic!("mesh {name} unreadable: {e}")))
}

/// Positions and tets of a bundled TetGen mesh `<stem>.node/.ele`.
pub fn load_tetgen(stem: &str) -> Option<(Vec<Vec3>, Vec<[u32; 4]>)> {
    match bundled(&format!("{stem}.node"))? {
        MeshData::Volume(v) => Some((v.positions, v.tets)),
        MeshData::Surface(_) => None,
    }
}

/// Positions and triangles of a bundled OBJ surface.
pub fn load_obj(name: &str) -> Option<(Vec<Vec3>, Vec<[u32; 3]>)> {
    match bundled(name)? {
        MeshData::Surface(s) => Some((s.positions, s.triangles)),
        MeshData::Volume(_) => None,
    }
}
