//! Plain indexed meshes: what readers produce and builders consume.

use glam::{Vec2, Vec3};

/// A plain indexed surface: positions, counter-clockwise triangles, optional uv.
#[derive(Clone, Debug, Default)]
pub struct SurfaceMesh {
    /// Node positions.
    pub positions: Vec<Vec3>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Texture coordinates, one per node, if any.
    pub uv: Option<Vec<Vec2>>,
}

/// A plain indexed tetrahedral mesh.
#[derive(Clone, Debug, Default)]
pub struct VolumeMesh {
    /// Node positions.
    pub positions: Vec<Vec3>,
    /// Positively oriented tetrahedra.
    pub tets: Vec<[u32; 4]>,
}
