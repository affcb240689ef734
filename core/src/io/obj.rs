//! Wavefront OBJ: positions, texture coordinates and faces (polygons fan-triangulated).
//!
//! Hand-written rather than through `tobj`: tobj re-indexes every model's vertices in
//! order of first use (so vertex order and the sharing of vertices between groups are
//! lost, and a round trip is not the identity) and its errors carry no line numbers.
//! This reader keeps the file's vertex numbering exactly: node `i` is the `i`-th `v`.
//!
//! Texture coordinates are per node (one uv column): a vertex referenced with several
//! `vt` (a uv seam) keeps the first one; [`ObjReadInfo::uv_conflicts`] counts such
//! vertices. Nodes never referenced with a `vt` get (0, 0) when any face has one,
//! except in a file with one `vt` per `v` referenced as `i/i` (what [`write_obj`]
//! writes), whose uv column is the `vt` list itself.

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

/// A triangle as written: node indices, uv indices, line, face number.
type RawTriangle = ([i64; 3], [Option<i64>; 3], usize, usize);

/// A face corner: node and (optional) texture coordinate, 0-based.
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

/// A 1-based (or negative, from the end) index among `count` items, 0-based.
fn resolve(raw: i64, count: usize, element: usize) -> Result<i64, K> {
    if raw > 0 {
        Ok(raw - 1)
    } else if raw < 0 && (-raw) as u64 <= count as u64 {
        Ok(count as i64 + raw)
    } else {
        Err(K::BadOneBasedIndex { element, index: raw })
    }
}

/// One `v[/vt[/vn]]` reference of face `element`, resolved.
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

/// A line of the file, for errors.
#[derive(Clone, Copy)]
struct LineAt<'a> {
    /// The file.
    path: &'a Path,
    /// 1-based line.
    line: usize,
}

impl LineAt<'_> {
    /// An error at this line.
    fn err(self, kind: K) -> MeshReadError {
        MeshReadError::new(self.path, Some(self.line), kind)
    }
}

/// What the line pass of [`parse_obj`] collects: the `v` and `vt` lists and the
/// triangles as written.
#[derive(Default)]
struct ObjLists {
    positions: Vec<Vec3>,
    texcoords: Vec<Vec2>,
    tris: Vec<RawTriangle>,
    info: ObjReadInfo,
    /// Faces read so far.
    faces: usize,
}

/// Parses OBJ text: the line pass, then the assembly.
fn parse_obj(path: &Path, text: &str) -> Result<(SurfaceMesh, ObjReadInfo), MeshReadError> {
    let mut lists = ObjLists::default();
    for (ln, raw) in text.lines().enumerate() {
        let at = LineAt { path, line: ln + 1 };
        let l = raw.split('#').next().unwrap_or("");
        let mut it = l.split_ascii_whitespace();
        let Some(key) = it.next() else { continue };
        match key {
            "v" => lists.push_vertex(at, it)?,
            "vt" => lists.push_texcoord(at, it)?,
            "f" => lists.push_face(at, it)?,
            _ => {} // vn, o, g, s, usemtl, mtllib, l, p and vendor extensions: ignored
        }
    }
    lists.assemble(path)
}

impl ObjLists {
    /// A `v x y z` line.
    fn push_vertex<'t>(
        &mut self,
        at: LineAt<'_>,
        mut it: impl Iterator<Item = &'t str>,
    ) -> Result<(), MeshReadError> {
        let mut c = [0f64; 3];
        for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            let t = it.next().ok_or_else(|| {
                at.err(K::Truncated {
                    expected: format!("coordinate {axis} of vertex {}", self.positions.len()),
                })
            })?;
            c[k] = parse_f64(t).ok_or_else(|| {
                at.err(K::Syntax {
                    what: format!(
                        "vertex {}: coordinate {axis} is not a number: {t:?}",
                        self.positions.len()
                    ),
                })
            })?;
            check_finite(at.path, Some(at.line), self.positions.len(), axis, c[k])?;
        }
        self.positions
            .push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
        Ok(())
    }

    /// A `vt u [v]` line.
    fn push_texcoord<'t>(
        &mut self,
        at: LineAt<'_>,
        mut it: impl Iterator<Item = &'t str>,
    ) -> Result<(), MeshReadError> {
        let mut c = [0f64; 2];
        for (k, axis) in ['u', 'v'].into_iter().enumerate() {
            match it.next() {
                Some(t) => {
                    c[k] = parse_f64(t).ok_or_else(|| {
                        at.err(K::Syntax {
                            what: format!(
                                "texture coordinate {}: {axis} is not a number: {t:?}",
                                self.texcoords.len()
                            ),
                        })
                    })?;
                    check_finite(at.path, Some(at.line), self.texcoords.len(), axis, c[k])?;
                }
                None if k == 1 => {}
                None => {
                    return Err(at.err(K::Truncated {
                        expected: "u of a texture coordinate".into(),
                    }));
                }
            }
        }
        self.texcoords.push(Vec2::new(c[0] as f32, c[1] as f32));
        Ok(())
    }

    /// An `f` line, fan-triangulated.
    fn push_face<'t>(
        &mut self,
        at: LineAt<'_>,
        it: impl Iterator<Item = &'t str>,
    ) -> Result<(), MeshReadError> {
        let faces = self.faces;
        let corners = self.face_corners(at, it)?;
        if corners.len() > 3 {
            self.info.polygons_triangulated += 1;
        }
        for k in 1..corners.len() - 1 {
            let c = [&corners[0], &corners[k], &corners[k + 1]];
            self.tris.push((
                [c[0].v, c[1].v, c[2].v],
                [c[0].vt, c[1].vt, c[2].vt],
                at.line,
                faces,
            ));
        }
        self.faces += 1;
        Ok(())
    }

    /// The corners of the current face (at least three).
    fn face_corners<'t>(
        &self,
        at: LineAt<'_>,
        it: impl Iterator<Item = &'t str>,
    ) -> Result<Vec<Corner>, MeshReadError> {
        let faces = self.faces;
        let mut corners = Vec::with_capacity(4);
        for tok in it {
            corners.push(
                parse_corner(tok, self.positions.len(), self.texcoords.len(), faces)
                    .map_err(|k| at.err(k))?,
            );
        }
        if corners.len() < 3 {
            return Err(at.err(K::Syntax {
                what: format!("face {faces} has {} vertices (at least 3 needed)", corners.len()),
            }));
        }
        Ok(corners)
    }

    /// Whether the file is one `vt` per `v` with every corner `i/i` (what [`write_obj`]
    /// writes).
    fn uv_is_the_vt_list(&self) -> bool {
        self.texcoords.len() == self.positions.len()
            && self.tris.iter().all(|t| (0..3).all(|k| t.1[k] == Some(t.0[k])))
    }

    /// The mesh: triangles checked against the lists, the uv column per node.
    fn assemble(self, path: &Path) -> Result<(SurfaceMesh, ObjReadInfo), MeshReadError> {
        let n = self.positions.len();
        let any_uv = self.tris.iter().any(|t| t.1.iter().any(Option::is_some));
        let mut corners = CornerPass {
            path,
            node_count: n,
            texcoords: &self.texcoords,
            uv: any_uv.then(|| UvColumn::new(n)),
            used: vec![false; n],
            uv_conflicts: 0,
        };
        let triangles = corners.triangles(&self.tris)?;
        if triangles.is_empty() {
            return Err(MeshReadError::new(
                path,
                None,
                if n == 0 { K::Empty } else { K::NoElements },
            ));
        }
        let mut info = self.info.clone();
        info.uv_conflicts += corners.uv_conflicts;
        info.unreferenced_vertices = corners.used.iter().filter(|u| !**u).count();
        let uv = corners.uv.map(|c| c.uv);
        // One `vt` per `v`, every corner `i/i`: the uv column is the `vt` list itself (this
        // keeps the uv of unreferenced vertices too, so our own files round-trip exactly).
        let uv = if self.uv_is_the_vt_list() {
            Some(self.texcoords)
        } else {
            uv
        };
        let mesh = SurfaceMesh {
            positions: self.positions,
            triangles,
            uv,
        };
        Ok((mesh, info))
    }
}

/// The uv column being filled from the corners: each node keeps its first `vt`.
struct UvColumn {
    uv: Vec<Vec2>,
    /// Whether a node has its uv.
    set: Vec<bool>,
    /// Whether a node was met with a second, different uv.
    conflict: Vec<bool>,
}

impl UvColumn {
    /// A column of `n` zeros, none set.
    fn new(n: usize) -> Self {
        Self {
            uv: vec![Vec2::ZERO; n],
            set: vec![false; n],
            conflict: vec![false; n],
        }
    }

    /// Gives node `i` the uv `w` unless it has one; true when this is its first conflict.
    fn assign(&mut self, i: usize, w: Vec2) -> bool {
        if !self.set[i] {
            self.uv[i] = w;
            self.set[i] = true;
        } else if self.uv[i] != w && !self.conflict[i] {
            self.conflict[i] = true;
            return true;
        }
        false
    }
}

/// The pass of [`ObjLists::assemble`] over the triangles' corners.
struct CornerPass<'a> {
    path: &'a Path,
    node_count: usize,
    texcoords: &'a [Vec2],
    /// The uv column, when any corner has a `vt`.
    uv: Option<UvColumn>,
    /// Whether a node is used by a triangle.
    used: Vec<bool>,
    /// Nodes met with two different uv.
    uv_conflicts: usize,
}

impl CornerPass<'_> {
    /// The triangles' nodes, checked, with their uv recorded.
    fn triangles(&mut self, tris: &[RawTriangle]) -> Result<Vec<[u32; 3]>, MeshReadError> {
        let mut triangles = Vec::with_capacity(tris.len());
        for tri in tris {
            triangles.push(self.triangle(tri)?);
        }
        Ok(triangles)
    }

    /// One triangle's nodes, checked, with their uv recorded.
    fn triangle(&mut self, (t, tv, line, face): &RawTriangle) -> Result<[u32; 3], MeshReadError> {
        let n = self.node_count;
        let mut out = [0u32; 3];
        for k in 0..3 {
            if t[k] < 0 || t[k] as usize >= n {
                return Err(MeshReadError::new(
                    self.path,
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
            self.used[i] = true;
            if let Some(vt) = tv[k] {
                self.corner_uv(i, vt, *line, *face)?;
            }
        }
        Ok(out)
    }

    /// Records texture coordinate `vt` (0-based) for node `i`, when uv is collected.
    fn corner_uv(&mut self, i: usize, vt: i64, line: usize, face: usize) -> Result<(), MeshReadError> {
        let Some(uv) = self.uv.as_mut() else {
            return Ok(());
        };
        if vt < 0 || vt as usize >= self.texcoords.len() {
            return Err(MeshReadError::new(
                self.path,
                Some(line),
                K::Syntax {
                    what: format!(
                        "face {face}: texture coordinate {} out of range ({} defined)",
                        vt + 1,
                        self.texcoords.len()
                    ),
                },
            ));
        }
        if uv.assign(i, self.texcoords[vt as usize]) {
            self.uv_conflicts += 1;
        }
        Ok(())
    }
}

/// Writes `mesh` as OBJ (1-based, `f a/a b/b c/c` when uv is present). Coordinates
/// are written with the shortest representation that reads back to the same `f32`.
pub fn write_obj(path: &Path, mesh: &SurfaceMesh) -> Result<(), MeshWriteError> {
    write_obj_parts(path, &mesh.positions, &mesh.triangles, mesh.uv.as_deref())
}

/// Writes positions, triangles and (when given) one uv per position as OBJ.
pub(crate) fn write_obj_parts(
    path: &Path,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    uv: Option<&[Vec2]>,
) -> Result<(), MeshWriteError> {
    let f = std::fs::File::create(path).map_err(|e| MeshWriteError::io(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e| MeshWriteError::io(path, e);
    writeln!(
        w,
        "# written by incise: {} vertices, {} triangles",
        positions.len(),
        triangles.len()
    )
    .map_err(io)?;
    for p in positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z).map_err(io)?;
    }
    write_uv_and_faces(&mut w, triangles, uv).map_err(io)?;
    w.flush().map_err(io)
}

/// The `vt` lines and `f a/a b/b c/c` faces with uv, or `f a b c` faces without.
fn write_uv_and_faces(
    w: &mut impl Write,
    triangles: &[[u32; 3]],
    uv: Option<&[Vec2]>,
) -> std::io::Result<()> {
    if let Some(uv) = uv {
        for t in uv {
            writeln!(w, "vt {} {}", t.x, t.y)?;
        }
        for t in triangles {
            let (a, b, c) = (t[0] + 1, t[1] + 1, t[2] + 1);
            writeln!(w, "f {a}/{a} {b}/{b} {c}/{c}")?;
        }
    } else {
        for t in triangles {
            writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
        }
    }
    Ok(())
}
