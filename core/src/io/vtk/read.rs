//! Reading `.vtk` and `.vtu` files into meshes under the element policy of
//! [`crate::io::msh`], with their cut flags.

use std::path::Path;

use glam::Vec3;
use vtkio::model::{
    Attribute, Attributes, CellType, DataSet, IOBuffer, Piece, PolyDataPiece, UnstructuredGridPiece,
    VertexNumbers, Vtk,
};

use super::precheck::precheck;
use super::{VtkExtras, is_xml};
use crate::io::MeshData;
use crate::io::cells::Cells;
use crate::io::error::{MeshReadError, MeshReadErrorKind as K};
use crate::io::text::{check_finite, read_bytes};
use crate::mesh::elements::ElementFlags;

/// Dimension and name of a VTK cell type; "tet4"/"tri3" are the kept kinds.
fn cell_kind(t: CellType) -> (u8, &'static str) {
    use CellType::*;
    match t {
        Vertex | PolyVertex => (0, "vertex"),
        Line | PolyLine | QuadraticEdge | CubicLine => (1, "line"),
        Triangle => (2, "tri3"),
        TriangleStrip => (2, "triangle strip"),
        Polygon => (2, "polygon"),
        Pixel => (2, "pixel"),
        Quad => (2, "quad"),
        QuadraticTriangle | BiquadraticTriangle => (2, "tri6"),
        QuadraticQuad | BiquadraticQuad | QuadraticLinearQuad => (2, "quadratic quad"),
        Tetra => (3, "tet4"),
        QuadraticTetra => (3, "tet10"),
        Voxel => (3, "voxel"),
        Hexahedron => (3, "hexahedron"),
        Wedge => (3, "wedge"),
        Pyramid => (3, "pyramid"),
        _ => (3, "other 3-D cell"),
    }
}

/// Reads a `.vtk` or `.vtu` file.
pub fn read_vtk(path: &Path) -> Result<MeshData, MeshReadError> {
    read_vtk_with_extras(path).map(|(m, _)| m)
}

/// An error of vtkio (or of what it returned), with no line.
fn crate_err(path: &Path, message: String) -> MeshReadError {
    MeshReadError::new(
        path,
        None,
        K::Crate {
            crate_name: "vtkio",
            message,
        },
    )
}

/// Reads a `.vtk` or `.vtu` file with its cut flags.
pub fn read_vtk_with_extras(path: &Path) -> Result<(MeshData, VtkExtras), MeshReadError> {
    let bytes = read_bytes(path)?;
    precheck(path, &bytes)?;
    let xml = is_xml(path);
    let parsed = std::panic::catch_unwind(|| {
        if xml {
            Vtk::parse_xml(std::io::BufReader::new(&bytes[..]))
        } else {
            Vtk::parse_legacy_be(&bytes[..])
        }
    });
    let vtk = match parsed {
        Ok(Ok(v)) => v,
        Ok(Err(e)) => return Err(crate_err(path, e.to_string())),
        Err(_) => return Err(crate_err(path, "the parser panicked on malformed input".into())),
    };
    convert(path, vtk)
}

/// A `CountMismatch` error (no line: vtkio reports none).
fn mismatch(path: &Path, what: &'static str, declared: u64, found: u64) -> MeshReadError {
    MeshReadError::new(
        path,
        None,
        K::CountMismatch {
            what,
            declared,
            found,
        },
    )
}

/// The values of the cell array `name`, when the file has one.
fn flag_array(attrs: &[Attribute], name: &str) -> Option<Vec<f64>> {
    attrs.iter().find_map(|a| match a {
        Attribute::DataArray(d) if d.name == name => d.data.clone().cast_into::<f64>(),
        _ => None,
    })
}

/// The cut flags of cell `c` from the `created_by_cut` and `cut_surface` arrays.
fn cell_flags(created: Option<&[f64]>, cut: Option<&[f64]>, c: usize) -> ElementFlags {
    let mut flags = ElementFlags::NONE;
    if created.and_then(|v| v.get(c)).is_some_and(|&x| x != 0.0) {
        flags.set(ElementFlags::CUT_CREATED, true);
    }
    if cut.and_then(|v| v.get(c)).is_some_and(|&x| x != 0.0) {
        flags.set(ElementFlags::CUT_SURFACE, true);
    }
    flags
}

/// Dimension and name of cell `c` with `nodes` nodes: from its type, or (polydata
/// polygons, which have none) a triangle when it has three nodes.
fn piece_cell_kind(types: Option<&[CellType]>, c: usize, nodes: usize) -> (u8, &'static str) {
    match types {
        Some(t) => cell_kind(t[c]),
        None if nodes == 3 => (2, "tri3"),
        None => (2, "polygon"),
    }
}

/// The data of an inline piece; pieces in other files are an error.
fn inline_piece<P>(path: &Path, piece: Piece<P>) -> Result<P, MeshReadError> {
    let Piece::Inline(p) = piece else {
        return Err(MeshReadError::new(
            path,
            None,
            K::Unsupported {
                what: "pieces in other files (parallel VTK)".into(),
            },
        ));
    };
    Ok(*p)
}

/// One piece's points and cells as plain lists.
struct PieceLists {
    /// Point coordinates, three per point.
    points: IOBuffer,
    /// The node numbers of all cells, local to the piece.
    conn: Vec<u64>,
    /// The end offset of each cell in `conn`.
    offsets: Vec<u64>,
    /// Cell types (unstructured grids); `None` for polydata polygons.
    types: Option<Vec<CellType>>,
    /// The piece's attributes (the cut flags among them).
    data: Attributes,
}

/// The mesh gathered from a file's pieces, in file order.
struct VtkAssembly<'a> {
    /// The file.
    path: &'a Path,
    /// Points of all pieces so far.
    positions: Vec<Vec3>,
    /// Cells under the element policy of [`crate::io::msh`].
    cells: Cells,
    /// Flags of the tetrahedra.
    kept_flags: Vec<ElementFlags>,
    /// Triangles with their flags.
    side: Vec<([u32; 3], ElementFlags)>,
    /// Number of the next cell over all pieces.
    element: usize,
}

/// The mesh and cut flags of a parsed file.
fn convert(path: &Path, vtk: Vtk) -> Result<(MeshData, VtkExtras), MeshReadError> {
    let mut assembly = VtkAssembly {
        path,
        positions: Vec::new(),
        cells: Cells::default(),
        kept_flags: Vec::new(),
        side: Vec::new(),
        element: 0,
    };
    match vtk.data {
        DataSet::UnstructuredGrid { pieces, .. } => assembly.add_grid_pieces(pieces)?,
        DataSet::PolyData { pieces, .. } => assembly.add_polydata_pieces(pieces)?,
        _ => {
            return Err(MeshReadError::new(
                path,
                None,
                K::Unsupported {
                    what: "VTK data sets other than unstructured grids and polydata".into(),
                },
            ));
        }
    }
    assembly.finish()
}

impl VtkAssembly<'_> {
    /// Adds the pieces of an unstructured grid.
    fn add_grid_pieces(&mut self, pieces: Vec<Piece<UnstructuredGridPiece>>) -> Result<(), MeshReadError> {
        for p in pieces {
            let p = inline_piece(self.path, p)?;
            let (conn, offsets) = cell_lists(self.path, p.cells.cell_verts)?;
            self.add_piece(PieceLists {
                points: p.points,
                conn,
                offsets,
                types: Some(p.cells.types),
                data: p.data,
            })?;
        }
        Ok(())
    }

    /// Adds the polygons of polydata pieces (their other cells are not read).
    fn add_polydata_pieces(&mut self, pieces: Vec<Piece<PolyDataPiece>>) -> Result<(), MeshReadError> {
        for p in pieces {
            let p = inline_piece(self.path, p)?;
            let (conn, offsets) = match p.polys {
                Some(v) => cell_lists(self.path, v)?,
                None => Default::default(),
            };
            self.add_piece(PieceLists {
                points: p.points,
                conn,
                offsets,
                types: None,
                data: p.data,
            })?;
        }
        Ok(())
    }

    /// Adds one piece: its points, then its cells with their flags.
    fn add_piece(&mut self, piece: PieceLists) -> Result<(), MeshReadError> {
        let base = self.push_points(piece.points)?;
        let n_cells = piece.offsets.len();
        if let Some(t) = &piece.types
            && t.len() != n_cells
        {
            return Err(mismatch(self.path, "cell types", n_cells as u64, t.len() as u64));
        }
        let created = flag_array(&piece.data.cell, "created_by_cut");
        let cut = flag_array(&piece.data.cell, "cut_surface");
        let mut start = 0u64;
        for c in 0..n_cells {
            let end = piece.offsets[c];
            if end < start || end > piece.conn.len() as u64 {
                return Err(crate_err(
                    self.path,
                    format!("cell {}: bad offset {end}", self.element),
                ));
            }
            let ids = self.cell_ids(&piece.conn[start as usize..end as usize], base)?;
            start = end;
            let (dim, kind) = piece_cell_kind(piece.types.as_deref(), c, ids.len());
            let flags = cell_flags(created.as_deref(), cut.as_deref(), c);
            self.push_cell(dim, kind, &ids, flags)?;
        }
        Ok(())
    }

    /// Appends a piece's points (checked finite); returns the number of its first node.
    fn push_points(&mut self, points: IOBuffer) -> Result<u64, MeshReadError> {
        let base = self.positions.len() as u64;
        let pts = points
            .cast_into::<f64>()
            .ok_or_else(|| crate_err(self.path, "points are not numbers".into()))?;
        if pts.len() % 3 != 0 {
            return Err(mismatch(
                self.path,
                "point coordinates (3 per point)",
                pts.len() as u64 / 3 * 3 + 3,
                pts.len() as u64,
            ));
        }
        for (i, c) in pts.chunks_exact(3).enumerate() {
            let node = base as usize + i;
            check_finite(self.path, None, node, 'x', c[0])?;
            check_finite(self.path, None, node, 'y', c[1])?;
            check_finite(self.path, None, node, 'z', c[2])?;
            self.positions
                .push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
        }
        Ok(base)
    }

    /// The global node numbers of the current cell's piece-local `conn`.
    fn cell_ids(&self, conn: &[u64], base: u64) -> Result<Vec<u32>, MeshReadError> {
        let mut ids = Vec::with_capacity(conn.len());
        for &v in conn {
            let g = v.saturating_add(base);
            if g >= u32::MAX as u64 {
                return Err(MeshReadError::new(
                    self.path,
                    None,
                    K::IndexOutOfRange {
                        element: self.element,
                        index: v.min(i64::MAX as u64) as i64,
                        node_count: self.positions.len(),
                        base: 0,
                    },
                ));
            }
            ids.push(g as u32);
        }
        Ok(ids)
    }

    /// Checks the node count of a tet or triangle, then adds the cell and its flags.
    fn push_cell(
        &mut self,
        dim: u8,
        kind: &'static str,
        ids: &[u32],
        flags: ElementFlags,
    ) -> Result<(), MeshReadError> {
        let need = match kind {
            "tet4" => 4,
            "tri3" => 3,
            _ => 0,
        };
        if need > 0 && ids.len() != need {
            return Err(mismatch(
                self.path,
                "nodes of a cell",
                need as u64,
                ids.len() as u64,
            ));
        }
        self.cells.push(self.path, None, self.element, dim, kind, ids)?;
        if kind == "tet4" {
            self.kept_flags.push(flags);
        } else if kind == "tri3" {
            self.side.push(([ids[0], ids[1], ids[2]], flags));
        }
        self.element += 1;
        Ok(())
    }

    /// The mesh under the element policy, and the flags that go with it.
    fn finish(self) -> Result<(MeshData, VtkExtras), MeshReadError> {
        let mesh = self.cells.finish(self.path, self.positions)?;
        let extras = if mesh.is_volume() {
            VtkExtras {
                element_flags: self.kept_flags,
                side_triangles: self.side,
            }
        } else {
            VtkExtras {
                element_flags: self.side.into_iter().map(|s| s.1).collect(),
                side_triangles: Vec::new(),
            }
        };
        Ok((mesh, extras))
    }
}

/// Connectivity and end offsets of cells (vtkio's own `into_xml` asserts on
/// inconsistent legacy lists; this reports them).
fn cell_lists(path: &Path, v: VertexNumbers) -> Result<(Vec<u64>, Vec<u64>), MeshReadError> {
    match v {
        VertexNumbers::XML {
            connectivity,
            offsets,
        } => Ok((connectivity, offsets)),
        VertexNumbers::Legacy { num_cells, vertices } => legacy_cell_lists(path, num_cells, &vertices),
    }
}

/// [`cell_lists`] of a legacy list (each cell's node count, then its nodes).
fn legacy_cell_lists(
    path: &Path,
    num_cells: u32,
    vertices: &[u32],
) -> Result<(Vec<u64>, Vec<u64>), MeshReadError> {
    let mut conn = Vec::with_capacity(vertices.len());
    let mut offsets = Vec::new();
    let mut i = 0usize;
    while i < vertices.len() {
        let n = vertices[i] as usize;
        let cell = vertices.get(i + 1..i + 1 + n).ok_or_else(|| {
            MeshReadError::new(
                path,
                None,
                K::Truncated {
                    expected: format!("{n} node numbers of cell {}", offsets.len()),
                },
            )
        })?;
        conn.extend(cell.iter().map(|&x| x as u64));
        offsets.push(conn.len() as u64);
        i += 1 + n;
    }
    if offsets.len() != num_cells as usize {
        return Err(mismatch(path, "cells", num_cells as u64, offsets.len() as u64));
    }
    Ok((conn, offsets))
}
