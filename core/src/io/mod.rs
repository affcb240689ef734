//! Mesh files in and out.
//!
//! Start at [`read_mesh`] (format by extension) and [`write_object`] /
//! [`write_surface`] / [`write_volume`]. Surfaces: Wavefront OBJ (with uv), STL (ASCII
//! and binary), PLY (ASCII and binary). Volumes: Gmsh MSH (4.1 ASCII and binary, 2.2
//! ASCII), TetGen `.node`/`.ele`, VTK legacy `.vtk` and XML `.vtu` unstructured grids.
//!
//! Readers never panic on bad input and never allocate what a file merely declares:
//! every failure is a [`MeshReadError`] naming the file, the line (text formats) or
//! the element, and the problem. [`read_mesh`] checks structure (syntax, counts,
//! indices, finite coordinates); [`read_mesh_strict`] also rejects degenerate and
//! inverted elements (which `incise check` reports instead of refusing the file).
//!
//! # Examples
//! ```
//! use incise_core::io::{MeshData, read_mesh, write_surface};
//! use incise_core::scene::procedural::sheet;
//! let dir = std::env::temp_dir().join(format!("incise-io-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("sheet.obj");
//! write_surface(&path, &sheet(3, 3, 1.0, 1.0)).unwrap();
//! let MeshData::Surface(s) = read_mesh(&path).unwrap() else { panic!() };
//! assert_eq!(s.triangles.len(), 18);
//! ```

#[cfg(feature = "io")]
mod cells;
pub mod check;
pub mod error;
#[cfg(feature = "io")]
pub mod msh;
pub mod obj;
#[cfg(feature = "io")]
pub mod ply;
#[cfg(feature = "io")]
pub mod stl;
pub mod tetgen;
mod text;
#[cfg(feature = "io")]
pub mod vtk;

#[cfg(all(test, feature = "io"))]
mod tests;

use std::path::Path;

use glam::Vec3;

pub use error::{MeshReadError, MeshReadErrorKind, MeshWriteError};
#[cfg(feature = "io")]
pub use msh::MshEncoding;

use crate::mesh::geometry::{TET_EDGES, tet_volume_f64, triangle_area_f64};
use crate::mesh::object::DeformableObject;
use crate::mesh::plain::{SurfaceMesh, VolumeMesh};

/// A mesh as read from a file: a triangle surface or a tetrahedral volume.
#[derive(Clone, Debug)]
pub enum MeshData {
    /// Triangles (OBJ, STL, PLY, or MSH/VTK files without 3-D cells).
    Surface(SurfaceMesh),
    /// Tetrahedra.
    Volume(VolumeMesh),
}

impl MeshData {
    /// Node positions.
    pub fn positions(&self) -> &[Vec3] {
        match self {
            MeshData::Surface(s) => &s.positions,
            MeshData::Volume(v) => &v.positions,
        }
    }
    /// Whether this is a volume.
    pub fn is_volume(&self) -> bool {
        matches!(self, MeshData::Volume(_))
    }
}

/// The mesh file formats, by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    /// `.obj`
    Obj,
    /// `.stl`
    Stl,
    /// `.ply`
    Ply,
    /// `.msh`
    Msh,
    /// `.node` / `.ele` (or a stem given with this format explicitly)
    TetGen,
    /// `.vtk` (legacy)
    Vtk,
    /// `.vtu` (XML)
    Vtu,
}

/// The extensions [`MeshFormat::from_path`] knows.
pub const SUPPORTED_EXTENSIONS: &str = "obj, stl, ply, msh, node, ele, vtk, vtu";

/// What a path of a format that needs core's `io` feature reads or writes as, in a build
/// without it.
#[cfg(not(feature = "io"))]
fn needs_io_feature(format: MeshFormat) -> String {
    format!(
        "{} files need incise-core's `io` feature (on by default); this build has only obj \
         and tetgen (.node/.ele)",
        format.name()
    )
}

impl MeshFormat {
    /// The format named by `path`'s extension (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "obj" => Self::Obj,
            "stl" => Self::Stl,
            "ply" => Self::Ply,
            "msh" => Self::Msh,
            "node" | "ele" => Self::TetGen,
            "vtk" => Self::Vtk,
            "vtu" => Self::Vtu,
            _ => return None,
        })
    }
    /// Short lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Obj => "obj",
            Self::Stl => "stl",
            Self::Ply => "ply",
            Self::Msh => "msh",
            Self::TetGen => "tetgen",
            Self::Vtk => "vtk",
            Self::Vtu => "vtu",
        }
    }
}

fn format_of(path: &Path) -> Result<MeshFormat, MeshReadError> {
    if let Some(f) = MeshFormat::from_path(path) {
        return Ok(f);
    }
    // A TetGen stem: `mesh` (or `mesh.1`) with `mesh.node` beside it.
    if tetgen::tetgen_paths(path).0.is_file() {
        return Ok(MeshFormat::TetGen);
    }
    MeshFormat::from_path(path).ok_or_else(|| {
        MeshReadError::new(
            path,
            None,
            MeshReadErrorKind::UnknownFormat {
                extension: path
                    .extension()
                    .map(|e| e.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                supported: SUPPORTED_EXTENSIONS,
            },
        )
    })
}

/// Reads a mesh, choosing the format by extension (a path without a known extension
/// whose `.node` sibling exists is a TetGen stem); checks structure (see the module doc).
pub fn read_mesh(path: &Path) -> Result<MeshData, MeshReadError> {
    let data = match format_of(path)? {
        MeshFormat::Obj => MeshData::Surface(obj::read_obj(path)?.0),
        MeshFormat::TetGen => MeshData::Volume(tetgen::read_tetgen(path)?),
        #[cfg(feature = "io")]
        MeshFormat::Stl => MeshData::Surface(stl::read_stl(path)?),
        #[cfg(feature = "io")]
        MeshFormat::Ply => MeshData::Surface(ply::read_ply(path)?),
        #[cfg(feature = "io")]
        MeshFormat::Msh => msh::read_msh(path)?,
        #[cfg(feature = "io")]
        MeshFormat::Vtk | MeshFormat::Vtu => vtk::read_vtk(path)?,
        #[cfg(not(feature = "io"))]
        other => {
            return Err(MeshReadError::new(
                path,
                None,
                MeshReadErrorKind::Unsupported {
                    what: needs_io_feature(other),
                },
            ));
        }
    };
    check_indices(path, &data)?;
    Ok(data)
}

/// [`read_mesh`], then rejects repeated nodes, degenerate elements and inverted tets.
pub fn read_mesh_strict(path: &Path) -> Result<MeshData, MeshReadError> {
    let data = read_mesh(path)?;
    check_geometry(path, &data)?;
    Ok(data)
}

pub use crate::mesh::quality::DEGENERATE_REL;
use crate::mesh::quality::is_degenerate;

fn check_indices(path: &Path, data: &MeshData) -> Result<(), MeshReadError> {
    let n = data.positions().len();
    let bad = |element: usize, index: u32| {
        MeshReadError::new(
            path,
            None,
            MeshReadErrorKind::IndexOutOfRange {
                element,
                index: index as i64,
                node_count: n,
                base: 0,
            },
        )
    };
    match data {
        MeshData::Surface(s) => {
            for (e, t) in s.triangles.iter().enumerate() {
                if let Some(&i) = t.iter().find(|&&i| i as usize >= n) {
                    return Err(bad(e, i));
                }
            }
            if let Some(uv) = &s.uv
                && uv.len() != n
            {
                return Err(MeshReadError::new(
                    path,
                    None,
                    MeshReadErrorKind::CountMismatch {
                        what: "texture coordinates",
                        declared: n as u64,
                        found: uv.len() as u64,
                    },
                ));
            }
        }
        MeshData::Volume(v) => {
            for (e, t) in v.tets.iter().enumerate() {
                if let Some(&i) = t.iter().find(|&&i| i as usize >= n) {
                    return Err(bad(e, i));
                }
            }
        }
    }
    Ok(())
}

/// The first geometric problem of a mesh: a repeated node, a degenerate element or an
/// inverted tet (in that order of checking per element).
pub fn check_geometry(path: &Path, data: &MeshData) -> Result<(), MeshReadError> {
    let err = |kind| MeshReadError::new(path, None, kind);
    let p = data.positions();
    let repeated = |e: usize, t: &[u32]| -> Result<(), MeshReadError> {
        for k in 0..t.len() {
            if t[..k].contains(&t[k]) {
                return Err(err(MeshReadErrorKind::RepeatedNode {
                    element: e,
                    node: t[k],
                }));
            }
        }
        Ok(())
    };
    match data {
        MeshData::Surface(s) => {
            for (e, t) in s.triangles.iter().enumerate() {
                repeated(e, t)?;
                let (a, b, c) = (p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
                let area = triangle_area_f64(a, b, c);
                let l2 = (b - a)
                    .length_squared()
                    .max((c - b).length_squared())
                    .max((a - c).length_squared()) as f64;
                if is_degenerate(area, l2) {
                    return Err(err(MeshReadErrorKind::Degenerate {
                        element: e,
                        measure: area,
                    }));
                }
            }
        }
        MeshData::Volume(v) => {
            for (e, t) in v.tets.iter().enumerate() {
                repeated(e, t)?;
                let q = t.map(|i| p[i as usize]);
                let vol = tet_volume_f64(q[0], q[1], q[2], q[3]);
                let l = TET_EDGES
                    .iter()
                    .map(|k| (q[k[0]] - q[k[1]]).length() as f64)
                    .fold(0.0, f64::max);
                if is_degenerate(vol, l * l * l) {
                    return Err(err(MeshReadErrorKind::Degenerate {
                        element: e,
                        measure: vol,
                    }));
                }
                if vol < 0.0 {
                    return Err(err(MeshReadErrorKind::Inverted {
                        element: e,
                        volume: vol,
                    }));
                }
            }
        }
    }
    Ok(())
}

fn write_format(path: &Path, writable: &'static str) -> Result<MeshFormat, MeshWriteError> {
    MeshFormat::from_path(path).ok_or_else(|| MeshWriteError::UnknownFormat {
        path: path.to_path_buf(),
        extension: path
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default(),
        supported: writable,
    })
}

/// Writes a surface by extension: `.obj` (with uv), `.stl` (binary), `.ply` (binary
/// little-endian), `.msh` (4.1 ASCII, triangles), `.vtk`, `.vtu` (triangle cells).
pub fn write_surface(path: &Path, mesh: &SurfaceMesh) -> Result<(), MeshWriteError> {
    match write_format(path, "obj, stl, ply, msh, vtk, vtu")? {
        MeshFormat::Obj => obj::write_obj(path, mesh),
        #[cfg(feature = "io")]
        MeshFormat::Stl => stl::write_stl(path, mesh),
        #[cfg(feature = "io")]
        MeshFormat::Ply => ply::write_ply(path, mesh, ply::PlyEncoding::BinaryLittleEndian),
        #[cfg(feature = "io")]
        MeshFormat::Msh => msh::write_msh_surface(path, mesh, MshEncoding::Ascii),
        #[cfg(feature = "io")]
        MeshFormat::Vtk | MeshFormat::Vtu => vtk::write_vtk_surface(path, mesh, &vtk::CellFields::default()),
        MeshFormat::TetGen => Err(MeshWriteError::Unsupported {
            path: path.to_path_buf(),
            what: "TetGen .node/.ele holds tetrahedra; a surface cannot be written to it".into(),
        }),
        #[cfg(not(feature = "io"))]
        other => Err(MeshWriteError::Unsupported {
            path: path.to_path_buf(),
            what: needs_io_feature(other),
        }),
    }
}

/// Writes a volume by extension: `.msh` (4.1 ASCII), `.node`/`.ele`, `.vtk`, `.vtu`;
/// `.obj`, `.stl`, `.ply` get its boundary surface.
pub fn write_volume(path: &Path, mesh: &VolumeMesh) -> Result<(), MeshWriteError> {
    match write_format(path, SUPPORTED_EXTENSIONS)? {
        #[cfg(feature = "io")]
        MeshFormat::Msh => msh::write_msh_volume(path, mesh, MshEncoding::Ascii),
        MeshFormat::TetGen => tetgen::write_tetgen(path, mesh),
        #[cfg(feature = "io")]
        MeshFormat::Vtk | MeshFormat::Vtu => vtk::write_vtk_volume(path, mesh, &vtk::CellFields::default()),
        MeshFormat::Obj | MeshFormat::Stl | MeshFormat::Ply => write_surface(path, &boundary_surface(mesh)),
        #[cfg(not(feature = "io"))]
        other => Err(MeshWriteError::Unsupported {
            path: path.to_path_buf(),
            what: needs_io_feature(other),
        }),
    }
}

/// Writes a mesh read by [`read_mesh`] (see [`write_surface`] and [`write_volume`]).
pub fn write_mesh(path: &Path, mesh: &MeshData) -> Result<(), MeshWriteError> {
    match mesh {
        MeshData::Surface(s) => write_surface(path, s),
        MeshData::Volume(v) => write_volume(path, v),
    }
}

/// The boundary faces of a tet mesh (faces of exactly one tet, outward), on the nodes
/// they use, renumbered in order of first use.
pub fn boundary_surface(mesh: &VolumeMesh) -> SurfaceMesh {
    let faces = crate::mesh::quality::boundary_faces(&mesh.tets);
    compact(&mesh.positions, &faces, None)
}

/// Keeps only the nodes `triangles` use, renumbered in order of first use.
pub(crate) fn compact(positions: &[Vec3], triangles: &[[u32; 3]], uv: Option<&[glam::Vec2]>) -> SurfaceMesh {
    let mut map = vec![u32::MAX; positions.len()];
    let mut out_p = Vec::new();
    let mut out_uv = uv.map(|_| Vec::new());
    let tris = triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                let m = &mut map[i as usize];
                if *m == u32::MAX {
                    *m = out_p.len() as u32;
                    out_p.push(positions[i as usize]);
                    if let (Some(o), Some(u)) = (out_uv.as_mut(), uv) {
                        o.push(u[i as usize]);
                    }
                }
                *m
            })
        })
        .collect();
    SurfaceMesh {
        positions: out_p,
        triangles: tris,
        uv: out_uv,
    }
}

/// The surface of an object in its current configuration: all nodes and the live
/// triangles (a volume's triangles are its boundary), with uv when the object has them.
pub fn object_surface(obj: &DeformableObject) -> SurfaceMesh {
    SurfaceMesh {
        positions: obj.nodes().positions().to_vec(),
        triangles: obj.triangles().to_vec(),
        uv: obj.nodes().uvs().map(<[_]>::to_vec),
    }
}

/// The tets of a volume object in its current configuration (`None` for surfaces).
pub fn object_volume(obj: &DeformableObject) -> Option<VolumeMesh> {
    obj.tets().map(|t| VolumeMesh {
        positions: obj.nodes().positions().to_vec(),
        tets: t.to_vec(),
    })
}

/// Writes an object by extension, in its current configuration:
/// - `.obj`, `.stl`, `.ply`: its triangles (surface, both layers, or a volume's
///   boundary surface on the boundary nodes only), with uv in OBJ when present;
/// - `.vtu`, `.vtk`: a volume's tets followed by its boundary triangles as triangle
///   cells, with cell data `quality` (radius ratio for tets, normalised minimum angle
///   for triangles), `created_by_cut` (ElementFlags::CUT_CREATED), `cut_surface`
///   (ElementFlags::CUT_SURFACE) and `boundary` (1 on the triangles); a surface's
///   triangles with the same fields;
/// - `.msh`, `.node`/`.ele`: the tets (a surface's triangles to `.msh`).
pub fn write_object(path: &Path, obj: &DeformableObject) -> Result<(), MeshWriteError> {
    let format = write_format(path, SUPPORTED_EXTENSIONS)?;
    let surface = object_surface(obj);
    let volume = object_volume(obj);
    match (format, &volume) {
        #[cfg(feature = "io")]
        (MeshFormat::Vtu | MeshFormat::Vtk, _) => vtk::write_vtk_object(path, obj),
        (MeshFormat::Msh | MeshFormat::TetGen, Some(v)) => write_volume(path, v),
        (MeshFormat::Obj | MeshFormat::Stl | MeshFormat::Ply, Some(_)) => write_surface(
            path,
            &compact(&surface.positions, &surface.triangles, surface.uv.as_deref()),
        ),
        _ => write_surface(path, &surface),
    }
}
