//! Wavefront OBJ: positions, texture coordinates and faces (polygons fan-triangulated).
//!
//! Hand-written rather than through `tobj`: tobj re-indexes every model's vertices in
//! order of first use (so vertex order and the sharing of vertices between groups are
//! lost, and a round trip is not the identity) and its errors carry no line numbers.
//! This reader keeps the file's vertex numbering exactly: node `i` is the `i`-th `v`.
//!
//! Texture coordinates are per node (one uv column): a vertex referenced with several
//! `vt` (a uv seam) keeps the first one; [`ObjReadInfo::uv_conflicts`] counts such
//! vertices. Nodes never referenced with a `vt` get (0, 0) when any face has one.

use std::io::Write;
use std::path::Path;

use glam::{Vec2, Vec3};

use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::text::{as_text, check_finite, parse_f64, read_bytes};
use crate::mesh::plain::SurfaceMesh;

/// What the OBJ reader noticed beyond the mesh itself.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ObjReadInfo {
    /// Faces with more than three vertices (fan-triangulated).
    pub polygons_triangulated: usize,
    /// Vertices referenced with two or more different texture coordinates.
    pub uv_conflicts: usize,
    /// Vertices referenced by no face (kept, so numbering is preserved).
    pub unreferenced_vertices: usize,
}

struct Corner {
    v: i64,
    vt: Option<i64>,
}

/// Reads an OBJ file.
pub fn read_obj(path: &Path) -> Result<(SurfaceMesh, ObjReadInfo), MeshReadError> {
    let bytes = read_bytes(path)?;
    let text = as_text(path, &bytes)?;
    parse_obj(path, text)
}

fn resolve(raw: i64, count: usize, element: usize) -> Result<i64, K> {
    if raw > 0 {
        Ok(raw - 1)
    } else if raw < 0 && (-raw) as u64 <= count as u64 {
        Ok(count as i64 + raw)
    } else {
        Err(K::BadOneBasedIndex { element, index: raw })
    }
}

fn parse_corner(tok: &str, nv: usize, nvt: usize, element: usize) -> Result<Corner, K> {
    let mut parts = tok.split('/');
    let syntax = || K::Syntax {
        what: format!("face {element}: bad vertex reference {tok:?}"),
    };
    let v: i64 = parts.next().and_then(|s| s.parse().ok()).ok_or_else(syntax)?;
    let vt = match parts.next() {
        None | Some("") => None,
        Some(s) => Some(s.parse::<i64>().map_err(|_| syntax())?),
    };
    Ok(Corner {
        v: resolve(v, nv, element)?,
        vt: vt.map(|t| resolve(t, nvt, element)).transpose()?,
    })
}

fn parse_obj(path: &Path, text: &str) -> Result<(SurfaceMesh, ObjReadInfo), MeshReadError> {
    let mut positions: Vec<Vec3> = Vec::new();
    let mut texcoords: Vec<Vec2> = Vec::new();
    // (triangle, uv indices, line, face number)
    let mut tris: Vec<([i64; 3], [Option<i64>; 3], usize, usize)> = Vec::new();
    let mut info = ObjReadInfo::default();
    let mut faces = 0usize;
    for (ln, raw) in text.lines().enumerate() {
        let line = ln + 1;
        let err = |kind| MeshReadError::new(path, Some(line), kind);
        let l = raw.split('#').next().unwrap_or("");
        let mut it = l.split_ascii_whitespace();
        let Some(key) = it.next() else { continue };
        match key {
            "v" => {
                let mut c = [0f64; 3];
                for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
                    let t = it.next().ok_or_else(|| {
                        err(K::Truncated {
                            expected: format!("coordinate {axis} of vertex {}", positions.len()),
                        })
                    })?;
                    c[k] = parse_f64(t).ok_or_else(|| {
                        err(K::Syntax {
                            what: format!("vertex {}: coordinate {axis} is not a number: {t:?}", positions.len()),
                        })
                    })?;
                    check_finite(path, Some(line), positions.len(), axis, c[k])?;
                }
                positions.push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
            }
            "vt" => {
                let mut c = [0f64; 2];
                for (k, axis) in ['u', 'v'].into_iter().enumerate() {
                    match it.next() {
                        Some(t) => {
                            c[k] = parse_f64(t).ok_or_else(|| {
                                err(K::Syntax {
                                    what: format!("texture coordinate {}: {axis} is not a number: {t:?}", texcoords.len()),
                                })
                            })?;
                            check_finite(path, Some(line), texcoords.len(), axis, c[k])?;
                        }
                        None if k == 1 => {}
                        None => {
                            return Err(err(K::Truncated {
                                expected: "u of a texture coordinate".into(),
                            }));
                        }
                    }
                }
                texcoords.push(Vec2::new(c[0] as f32, c[1] as f32));
            }
            "f" => {
                let mut corners = Vec::with_capacity(4);
                for tok in it {
                    corners.push(parse_corner(tok, positions.len(), texcoords.len(), faces).map_err(err)?);
                }
                if corners.len() < 3 {
                    return Err(err(K::Syntax {
                        what: format!("face {faces} has {} vertices (at least 3 needed)", corners.len()),
                    }));
                }
                if corners.len() > 3 {
                    info.polygons_triangulated += 1;
                }
                for k in 1..corners.len() - 1 {
                    let c = [&corners[0], &corners[k], &corners[k + 1]];
                    tris.push(([c[0].v, c[1].v, c[2].v], [c[0].vt, c[1].vt, c[2].vt], line, faces));
                }
                faces += 1;
            }
            _ => {} // vn, o, g, s, usemtl, mtllib, l, p and vendor extensions: ignored
        }
    }
    let n = positions.len();
    let any_uv = tris.iter().any(|t| t.1.iter().any(Option::is_some));
    let mut uv: Option<Vec<Vec2>> = any_uv.then(|| vec![Vec2::ZERO; n]);
    let mut uv_set = vec![false; if any_uv { n } else { 0 }];
    let mut uv_conflict = vec![false; uv_set.len()];
    let mut used = vec![false; n];
    let mut triangles = Vec::with_capacity(tris.len());
    for (t, tv, line, face) in &tris {
        let mut out = [0u32; 3];
        for k in 0..3 {
            if t[k] < 0 || t[k] as usize >= n {
                return Err(MeshReadError::new(
                    path,
                    Some(*line),
                    K::IndexOutOfRange {
                        element: *face,
                        index: t[k] + 1,
                        node_count: n,
                        base: 1,
                    },
                ));
            }
            let i = t[k] as usize;
            out[k] = i as u32;
            used[i] = true;
            if let (Some(uv), Some(vt)) = (uv.as_mut(), tv[k]) {
                if vt < 0 || vt as usize >= texcoords.len() {
                    return Err(MeshReadError::new(
                        path,
                        Some(*line),
                        K::Syntax {
                            what: format!(
                                "face {face}: texture coordinate {} out of range ({} defined)",
                                vt + 1,
                                texcoords.len()
                            ),
                        },
                    ));
                }
                let w = texcoords[vt as usize];
                if !uv_set[i] {
                    uv[i] = w;
                    uv_set[i] = true;
                } else if uv[i] != w && !uv_conflict[i] {
                    uv_conflict[i] = true;
                    info.uv_conflicts += 1;
                }
            }
        }
        triangles.push(out);
    }
    if triangles.is_empty() {
        return Err(MeshReadError::new(
            path,
            None,
            if n == 0 { K::Empty } else { K::NoElements },
        ));
    }
    info.unreferenced_vertices = used.iter().filter(|u| !**u).count();
    Ok((
        SurfaceMesh {
            positions,
            triangles,
            uv: uv.take(),
        },
        info,
    ))
}

/// Writes `mesh` as OBJ (1-based, `f a/a b/b c/c` when uv is present). Coordinates
/// are written with the shortest representation that reads back to the same `f32`.
pub fn write_obj(path: &Path, mesh: &SurfaceMesh) -> Result<(), MeshWriteError> {
    write_obj_parts(path, &mesh.positions, &mesh.triangles, mesh.uv.as_deref())
}

pub(crate) fn write_obj_parts(
    path: &Path,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    uv: Option<&[Vec2]>,
) -> Result<(), MeshWriteError> {
    let f = std::fs::File::create(path).map_err(|e| MeshWriteError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e| MeshWriteError::io(path, e);
    writeln!(w, "# written by incise: {} vertices, {} triangles", positions.len(), triangles.len()).map_err(io)?;
    for p in positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z).map_err(io)?;
    }
    if let Some(uv) = uv {
        for t in uv {
            writeln!(w, "vt {} {}", t.x, t.y).map_err(io)?;
        }
        for t in triangles {
            let (a, b, c) = (t[0] + 1, t[1] + 1, t[2] + 1);
            writeln!(w, "f {a}/{a} {b}/{b} {c}/{c}").map_err(io)?;
        }
    } else {
        for t in triangles {
            writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).map_err(io)?;
        }
    }
    w.flush().map_err(io)
}
