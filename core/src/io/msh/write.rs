//! MSH 4.1 writers (ASCII and binary): one node block and one element block.

use std::io::Write;
use std::path::Path;

use glam::Vec3;

use super::MshEncoding;
use crate::io::error::MeshWriteError;
use crate::mesh::plain::{SurfaceMesh, VolumeMesh};

/// What an MSH writer writes: nodes and one block of one element type.
struct MshParts<'a> {
    /// The nodes.
    positions: &'a [Vec3],
    /// The elements' nodes (0-based; written 1-based).
    elements: &'a [&'a [u32]],
    /// The dimension of the entity the blocks are on.
    dim: i32,
    /// The Gmsh element type.
    ty: i32,
}

/// Writes `parts` to `path`.
fn write_msh_parts(path: &Path, parts: &MshParts<'_>, encoding: MshEncoding) -> Result<(), MeshWriteError> {
    let f = std::fs::File::create(path).map_err(|e| MeshWriteError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e| MeshWriteError::io(path, e);
    match encoding {
        MshEncoding::Ascii => write_ascii(&mut w, parts),
        MshEncoding::Binary => w.write_all(&binary(parts)),
    }
    .map_err(io)?;
    w.flush().map_err(io)
}

/// The text of an ASCII file.
fn write_ascii(w: &mut impl Write, parts: &MshParts<'_>) -> std::io::Result<()> {
    let (dim, ty) = (parts.dim, parts.ty);
    let n = parts.positions.len() as u64;
    let m = parts.elements.len() as u64;
    writeln!(w, "$MeshFormat\n4.1 0 8\n$EndMeshFormat")?;
    writeln!(w, "$Nodes\n1 {n} 1 {n}\n{dim} 1 0 {n}")?;
    for i in 1..=n {
        writeln!(w, "{i}")?;
    }
    for p in parts.positions {
        writeln!(w, "{} {} {}", p.x, p.y, p.z)?;
    }
    writeln!(w, "$EndNodes\n$Elements\n1 {m} 1 {m}\n{dim} 1 {ty} {m}")?;
    for (e, el) in parts.elements.iter().enumerate() {
        write!(w, "{}", e + 1)?;
        for &k in el.iter() {
            write!(w, " {}", k as u64 + 1)?;
        }
        writeln!(w)?;
    }
    writeln!(w, "$EndElements")
}

/// The bytes of a binary file.
fn binary(parts: &MshParts<'_>) -> Vec<u8> {
    let mut b: Vec<u8> = Vec::new();
    b.extend_from_slice(b"$MeshFormat\n4.1 1 8\n");
    b.extend_from_slice(&1i32.to_le_bytes());
    b.extend_from_slice(b"\n$EndMeshFormat\n$Nodes\n");
    binary_nodes(&mut b, parts);
    b.extend_from_slice(b"\n$EndNodes\n$Elements\n");
    binary_elements(&mut b, parts);
    b.extend_from_slice(b"\n$EndElements\n");
    b
}

/// The binary `$Nodes` body: the block header, the tags, then the coordinates.
fn binary_nodes(b: &mut Vec<u8>, parts: &MshParts<'_>) {
    let n = parts.positions.len() as u64;
    for v in [1u64, n, 1, n.max(1)] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [parts.dim, 1, 0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&n.to_le_bytes());
    for i in 1..=n {
        b.extend_from_slice(&i.to_le_bytes());
    }
    for p in parts.positions {
        for c in p.to_array() {
            b.extend_from_slice(&(c as f64).to_le_bytes());
        }
    }
}

/// The binary `$Elements` body: the block header, then each element's tag and nodes.
fn binary_elements(b: &mut Vec<u8>, parts: &MshParts<'_>) {
    let m = parts.elements.len() as u64;
    for v in [1u64, m, 1, m.max(1)] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [parts.dim, 1, parts.ty] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&m.to_le_bytes());
    for (e, el) in parts.elements.iter().enumerate() {
        b.extend_from_slice(&(e as u64 + 1).to_le_bytes());
        for &k in el.iter() {
            b.extend_from_slice(&(k as u64 + 1).to_le_bytes());
        }
    }
}

/// Writes a volume as MSH 4.1 (one node block, one tet block on volume entity 1).
pub fn write_msh_volume(path: &Path, mesh: &VolumeMesh, encoding: MshEncoding) -> Result<(), MeshWriteError> {
    let els: Vec<&[u32]> = mesh.tets.iter().map(|t| &t[..]).collect();
    let parts = MshParts {
        positions: &mesh.positions,
        elements: &els,
        dim: 3,
        ty: 4,
    };
    write_msh_parts(path, &parts, encoding)
}

/// Writes a surface as MSH 4.1 (one node block, one triangle block on surface entity 1).
pub fn write_msh_surface(
    path: &Path,
    mesh: &SurfaceMesh,
    encoding: MshEncoding,
) -> Result<(), MeshWriteError> {
    let els: Vec<&[u32]> = mesh.triangles.iter().map(|t| &t[..]).collect();
    let parts = MshParts {
        positions: &mesh.positions,
        elements: &els,
        dim: 2,
        ty: 2,
    };
    write_msh_parts(path, &parts, encoding)
}
