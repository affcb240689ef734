//! PLY (ASCII, binary little- and big-endian) through `ply-rs-bw`: element `vertex`
//! (x, y, z; texture coordinates from `u`/`v`, `s`/`t` or `texture_u`/`texture_v`) and
//! element `face` (`vertex_indices` or `vertex_index`, polygons fan-triangulated).

use std::path::Path;

use glam::{Vec2, Vec3};
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType, ScalarType,
};

use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::text::{capped_count, check_finite, read_bytes};
use crate::mesh::plain::SurfaceMesh;

/// Encodings of the PLY writer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Text.
    Ascii,
    /// Binary, little-endian.
    BinaryLittleEndian,
}

/// A scalar property as a number.
fn scalar(p: Option<&Property>) -> Option<f64> {
    match p? {
        Property::Float(v) => Some(*v as f64),
        Property::Double(v) => Some(*v),
        Property::Char(v) => Some(*v as f64),
        Property::UChar(v) => Some(*v as f64),
        Property::Short(v) => Some(*v as f64),
        Property::UShort(v) => Some(*v as f64),
        Property::Int(v) => Some(*v as f64),
        Property::UInt(v) => Some(*v as f64),
        _ => None,
    }
}

/// An integer list property as `i64`s.
fn list_i64(p: &Property) -> Option<Vec<i64>> {
    Some(match p {
        Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
        _ => return None,
    })
}

/// Rejects element counts the file cannot hold (each element takes at least a byte).
fn precheck_header(path: &Path, bytes: &[u8]) -> Result<(), MeshReadError> {
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate().take(1000) {
        let Ok(line) = std::str::from_utf8(raw) else { break };
        let mut it = line.split_ascii_whitespace();
        match it.next() {
            Some("end_header") => break,
            Some("element") => {
                if let Some(n) = it.nth(1).and_then(|t| t.parse::<u64>().ok()) {
                    capped_count(path, Some(i + 1), "PLY elements", n, bytes.len(), 1)?;
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// A PLY error with no line (the payload has none).
fn syntax(path: &Path, what: String) -> MeshReadError {
    MeshReadError::new(path, None, K::Syntax { what })
}

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<SurfaceMesh, MeshReadError> {
    let bytes = read_bytes(path)?;
    precheck_header(path, &bytes)?;
    let mut reader = std::io::BufReader::new(&bytes[..]);
    let ply = ply_rs_bw::parser::Parser::<DefaultElement>::new()
        .read_ply(&mut reader)
        .map_err(|e| {
            MeshReadError::new(
                path,
                e.line(),
                K::Crate {
                    crate_name: "ply-rs-bw",
                    message: e.to_string(),
                },
            )
        })?;
    let empty = Vec::new();
    let verts = ply.payload.get("vertex").unwrap_or(&empty);
    let faces = ply.payload.get("face").unwrap_or(&empty);
    let (positions, uv) = read_vertices(path, verts)?;
    let triangles = read_faces(path, faces, positions.len())?;
    if triangles.is_empty() {
        return Err(MeshReadError::new(path, None, K::NoElements));
    }
    Ok(SurfaceMesh {
        positions,
        triangles,
        uv,
    })
}

/// The positions of the `vertex` elements, and their uv when the first has a known pair.
fn read_vertices(
    path: &Path,
    verts: &[DefaultElement],
) -> Result<(Vec<Vec3>, Option<Vec<Vec2>>), MeshReadError> {
    let mut positions = Vec::with_capacity(verts.len());
    let uv_keys = [("u", "v"), ("s", "t"), ("texture_u", "texture_v")];
    let uv_key = verts.first().and_then(|v| {
        uv_keys
            .into_iter()
            .find(|(a, b)| v.contains_key(*a) && v.contains_key(*b))
    });
    let mut uv = uv_key.map(|_| Vec::with_capacity(verts.len()));
    for (i, v) in verts.iter().enumerate() {
        positions.push(vertex_position(path, i, v)?);
        if let (Some(uv), Some((a, b))) = (uv.as_mut(), uv_key) {
            let (u, w) = (scalar(v.get(a)).unwrap_or(0.0), scalar(v.get(b)).unwrap_or(0.0));
            check_finite(path, None, i, 'u', u)?;
            check_finite(path, None, i, 'v', w)?;
            uv.push(Vec2::new(u as f32, w as f32));
        }
    }
    Ok((positions, uv))
}

/// The x, y, z of vertex `i`, checked finite.
fn vertex_position(path: &Path, i: usize, v: &DefaultElement) -> Result<Vec3, MeshReadError> {
    let mut c = [0f64; 3];
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        c[k] = scalar(v.get(axis))
            .ok_or_else(|| syntax(path, format!("vertex {i}: no scalar property {axis}")))?;
        check_finite(path, None, i, axis.chars().next().unwrap_or('x'), c[k])?;
    }
    Ok(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
}

/// The `face` elements over `n` nodes, fan-triangulated.
fn read_faces(path: &Path, faces: &[DefaultElement], n: usize) -> Result<Vec<[u32; 3]>, MeshReadError> {
    let mut triangles = Vec::with_capacity(faces.len());
    for (e, f) in faces.iter().enumerate() {
        let list = face_list(path, e, f, n)?;
        for k in 1..list.len() - 1 {
            triangles.push([list[0] as u32, list[k] as u32, list[k + 1] as u32]);
        }
    }
    Ok(triangles)
}

/// The node list of face `e`: at least three nodes, each below `n`.
fn face_list(path: &Path, e: usize, f: &DefaultElement, n: usize) -> Result<Vec<i64>, MeshReadError> {
    let list = f
        .get("vertex_indices")
        .or_else(|| f.get("vertex_index"))
        .and_then(list_i64)
        .ok_or_else(|| syntax(path, format!("face {e}: no integer list property vertex_indices")))?;
    if list.len() < 3 {
        return Err(syntax(
            path,
            format!("face {e} has {} vertices (at least 3 needed)", list.len()),
        ));
    }
    if let Some(&bad) = list.iter().find(|&&i| i < 0 || i as usize >= n) {
        return Err(MeshReadError::new(
            path,
            None,
            K::IndexOutOfRange {
                element: e,
                index: bad,
                node_count: n,
                base: 0,
            },
        ));
    }
    Ok(list)
}

/// The header of a written file: `vertex` (x, y, z and, with uv, u, v as floats) and
/// `face` (a uchar/uint list).
fn ply_header(encoding: PlyEncoding, with_uv: bool) -> Ply<DefaultElement> {
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
    };
    ply.header.comments.push("written by incise".to_string());
    let mut vertex = ElementDef::new("vertex".to_string());
    let mut names = vec!["x", "y", "z"];
    if with_uv {
        names.extend(["u", "v"]);
    }
    for name in &names {
        vertex.properties.add(PropertyDef::new(
            name.to_string(),
            PropertyType::Scalar(ScalarType::Float),
        ));
    }
    ply.header.elements.add(vertex);
    let mut face = ElementDef::new("face".to_string());
    face.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::UInt),
    ));
    ply.header.elements.add(face);
    ply
}

/// The `vertex` elements of `mesh`.
fn vertex_elements(mesh: &SurfaceMesh) -> Vec<DefaultElement> {
    mesh.positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut e = DefaultElement::new();
            e.insert("x".into(), Property::Float(p.x));
            e.insert("y".into(), Property::Float(p.y));
            e.insert("z".into(), Property::Float(p.z));
            if let Some(uv) = &mesh.uv {
                e.insert("u".into(), Property::Float(uv[i].x));
                e.insert("v".into(), Property::Float(uv[i].y));
            }
            e
        })
        .collect()
}

/// The `face` elements of `mesh`.
fn face_elements(mesh: &SurfaceMesh) -> Vec<DefaultElement> {
    mesh.triangles
        .iter()
        .map(|t| {
            let mut e = DefaultElement::new();
            e.insert("vertex_indices".into(), Property::ListUInt(t.to_vec()));
            e
        })
        .collect()
}

/// Writes `mesh` as PLY (float x, y, z, and u, v when present; uchar/uint face lists).
pub fn write_ply(path: &Path, mesh: &SurfaceMesh, encoding: PlyEncoding) -> Result<(), MeshWriteError> {
    let mut ply = ply_header(encoding, mesh.uv.is_some());
    ply.payload.insert("vertex".into(), vertex_elements(mesh));
    ply.payload.insert("face".into(), face_elements(mesh));
    let f = std::fs::File::create(path).map_err(|e| MeshWriteError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    ply_rs_bw::writer::Writer::new()
        .write_ply(&mut w, &mut ply)
        .map_err(|e| MeshWriteError::Crate {
            path: path.to_path_buf(),
            crate_name: "ply-rs-bw",
            message: e.to_string(),
        })?;
    use std::io::Write;
    w.flush().map_err(|e| MeshWriteError::io(path, e))
}
