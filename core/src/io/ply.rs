//! PLY (ASCII, binary little- and big-endian) through `ply-rs-bw`: element `vertex`
//! (x, y, z; texture coordinates from `u`/`v`, `s`/`t` or `texture_u`/`texture_v`) and
//! element `face` (`vertex_indices` or `vertex_index`, polygons fan-triangulated).

use std::path::Path;

use glam::{Vec2, Vec3};
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType, ScalarType,
};

use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::text::{check_finite, read_bytes};
use crate::mesh::plain::SurfaceMesh;

/// Encodings of the PLY writer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Text.
    Ascii,
    /// Binary, little-endian.
    BinaryLittleEndian,
}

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

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<SurfaceMesh, MeshReadError> {
    let bytes = read_bytes(path)?;
    let err = |line, kind| MeshReadError::new(path, line, kind);
    let mut reader = std::io::BufReader::new(&bytes[..]);
    let ply = ply_rs_bw::parser::Parser::<DefaultElement>::new()
        .read_ply(&mut reader)
        .map_err(|e| {
            err(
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
    let mut positions = Vec::with_capacity(verts.len());
    let uv_keys = [("u", "v"), ("s", "t"), ("texture_u", "texture_v")];
    let uv_key = verts
        .first()
        .and_then(|v| uv_keys.into_iter().find(|(a, b)| v.contains_key(*a) && v.contains_key(*b)));
    let mut uv = uv_key.map(|_| Vec::with_capacity(verts.len()));
    for (i, v) in verts.iter().enumerate() {
        let mut c = [0f64; 3];
        for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
            c[k] = scalar(v.get(axis)).ok_or_else(|| {
                err(
                    None,
                    K::Syntax {
                        what: format!("vertex {i}: no scalar property {axis}"),
                    },
                )
            })?;
            check_finite(path, None, i, axis.chars().next().unwrap_or('x'), c[k])?;
        }
        positions.push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
        if let (Some(uv), Some((a, b))) = (uv.as_mut(), uv_key) {
            let (u, w) = (scalar(v.get(a)).unwrap_or(0.0), scalar(v.get(b)).unwrap_or(0.0));
            check_finite(path, None, i, 'u', u)?;
            check_finite(path, None, i, 'v', w)?;
            uv.push(Vec2::new(u as f32, w as f32));
        }
    }
    let n = positions.len();
    let mut triangles = Vec::with_capacity(faces.len());
    for (e, f) in faces.iter().enumerate() {
        let list = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(list_i64)
            .ok_or_else(|| {
                err(
                    None,
                    K::Syntax {
                        what: format!("face {e}: no integer list property vertex_indices"),
                    },
                )
            })?;
        if list.len() < 3 {
            return Err(err(
                None,
                K::Syntax {
                    what: format!("face {e} has {} vertices (at least 3 needed)", list.len()),
                },
            ));
        }
        if let Some(&bad) = list.iter().find(|&&i| i < 0 || i as usize >= n) {
            return Err(err(
                None,
                K::IndexOutOfRange {
                    element: e,
                    index: bad,
                    node_count: n,
                    base: 0,
                },
            ));
        }
        for k in 1..list.len() - 1 {
            triangles.push([list[0] as u32, list[k] as u32, list[k + 1] as u32]);
        }
    }
    if triangles.is_empty() {
        return Err(err(None, K::NoElements));
    }
    Ok(SurfaceMesh { positions, triangles, uv })
}

/// Writes `mesh` as PLY (float x, y, z, and u, v when present; uchar/uint face lists).
pub fn write_ply(path: &Path, mesh: &SurfaceMesh, encoding: PlyEncoding) -> Result<(), MeshWriteError> {
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
    };
    ply.header.comments.push("written by incise".to_string());
    let mut vertex = ElementDef::new("vertex".to_string());
    let mut names = vec!["x", "y", "z"];
    if mesh.uv.is_some() {
        names.extend(["u", "v"]);
    }
    for name in &names {
        vertex
            .properties
            .add(PropertyDef::new(name.to_string(), PropertyType::Scalar(ScalarType::Float)));
    }
    ply.header.elements.add(vertex);
    let mut face = ElementDef::new("face".to_string());
    face.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::UInt),
    ));
    ply.header.elements.add(face);
    let verts = mesh
        .positions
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
        .collect();
    ply.payload.insert("vertex".into(), verts);
    let faces = mesh
        .triangles
        .iter()
        .map(|t| {
            let mut e = DefaultElement::new();
            e.insert("vertex_indices".into(), Property::ListUInt(t.to_vec()));
            e
        })
        .collect();
    ply.payload.insert("face".into(), faces);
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
