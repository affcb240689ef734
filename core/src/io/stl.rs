//! STL (ASCII and binary) through `stl_io`. STL stores no shared vertices: exact
//! duplicates (same bits) are welded on read, so node order is the order of first use.

use std::path::Path;

use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::text::{check_finite, read_bytes};
use crate::mesh::geometry::triangle_normal;
use crate::mesh::plain::SurfaceMesh;
use glam::Vec3;

/// Reads an ASCII or binary STL file, welding identical vertices.
pub fn read_stl(path: &Path) -> Result<SurfaceMesh, MeshReadError> {
    let bytes = read_bytes(path)?;
    let err = |kind| MeshReadError::new(path, None, kind);
    if !looks_ascii(&bytes) {
        check_binary_size(&bytes).map_err(err)?;
    }
    let mut cursor = std::io::Cursor::new(&bytes);
    let mesh = stl_io::read_stl(&mut cursor).map_err(|e| {
        err(K::Crate {
            crate_name: "stl_io",
            message: e.to_string(),
        })
    })?;
    let positions = checked_positions(path, &mesh)?;
    let triangles: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| [f.vertices[0] as u32, f.vertices[1] as u32, f.vertices[2] as u32])
        .collect();
    if triangles.is_empty() {
        return Err(err(K::NoElements));
    }
    Ok(SurfaceMesh {
        positions,
        triangles,
        uv: None,
    })
}

/// Whether a file reads as ASCII STL: `solid`, text at the start, and a `facet` early on.
fn looks_ascii(bytes: &[u8]) -> bool {
    bytes.trim_ascii_start().starts_with(b"solid")
        && std::str::from_utf8(&bytes[..bytes.len().min(512)]).is_ok()
        && bytes.windows(5).take(4096).any(|w| w == b"facet")
}

/// Checks a binary file's size against the triangle count of its header.
fn check_binary_size(bytes: &[u8]) -> Result<(), K> {
    if bytes.len() < 84 {
        return Err(K::Truncated {
            expected: format!("an 84-byte binary STL header ({} bytes present)", bytes.len()),
        });
    }
    let declared = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
    let found = (bytes.len() as u64 - 84) / 50;
    if declared == found && (bytes.len() - 84).is_multiple_of(50) {
        return Ok(());
    }
    Err(if declared > found.saturating_add(super::text::GIGANTIC_MARGIN) {
        K::CountTooLarge {
            what: "binary STL triangles",
            declared,
            max: found,
            file_bytes: bytes.len() as u64,
        }
    } else if declared > found {
        K::Truncated {
            expected: format!("{declared} triangles of 50 bytes after the 84-byte header, found {found}"),
        }
    } else {
        K::CountMismatch {
            what: "binary STL triangles (50 bytes each after the 84-byte header)",
            declared,
            found,
        }
    })
}

/// The welded vertices, checked finite.
fn checked_positions(path: &Path, mesh: &stl_io::IndexedMesh) -> Result<Vec<Vec3>, MeshReadError> {
    let mut positions = Vec::with_capacity(mesh.vertices.len());
    for (i, v) in mesh.vertices.iter().enumerate() {
        for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            check_finite(path, None, i, axis, v.0[k] as f64)?;
        }
        positions.push(Vec3::from_array(v.0));
    }
    Ok(positions)
}

/// Writes `mesh` as binary STL (facet normals from the winding).
pub fn write_stl(path: &Path, mesh: &SurfaceMesh) -> Result<(), MeshWriteError> {
    let p = &mesh.positions;
    let tris: Vec<stl_io::Triangle> = mesh
        .triangles
        .iter()
        .map(|t| {
            let (a, b, c) = (p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
            let n = triangle_normal(a, b, c).normalize_or_zero();
            stl_io::Triangle {
                normal: stl_io::Normal::new(n.to_array()),
                vertices: [
                    stl_io::Vertex::new(a.to_array()),
                    stl_io::Vertex::new(b.to_array()),
                    stl_io::Vertex::new(c.to_array()),
                ],
            }
        })
        .collect();
    let mut f = std::fs::File::create(path).map_err(|e| MeshWriteError::io(path, e))?;
    stl_io::write_stl(&mut f, tris.iter()).map_err(|e| MeshWriteError::io(path, e))
}
