//! VTK legacy `.vtk` (ASCII or binary) and XML `.vtu` through `vtkio` 0.6 (which does
//! both; 0.7's release candidate is not needed). Unstructured grids (and legacy
//! polydata polygons) are read under the element policy of [`super::msh`]: 3-D cells
//! must all be tetrahedra, lower-dimensional cells are then ignored (their `cut_surface`
//! flags are kept in [`VtkExtras`]); otherwise triangles form a surface.
//!
//! Before vtkio sees a file, every count it declares (`POINTS`, `CELLS`, `CELL_TYPES`,
//! `POINT_DATA`, `CELL_DATA`, `NumberOfPoints`, `NumberOfCells`) is checked against the
//! file size, because vtkio's legacy parser reserves declared counts up front. vtkio
//! panics on some malformed input; those panics are contained and reported as errors.

use std::path::Path;

use glam::Vec3;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells as VtkCells, DataSet, IOBuffer, Piece, PolyDataPiece,
    UnstructuredGridPiece, Version, VertexNumbers, Vtk,
};

use super::MeshData;
use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::msh::Cells;
use super::text::{check_finite, line_of, read_bytes};
use crate::mesh::elements::{ElementFlags, TetSet, TriangleSet};
use crate::mesh::object::DeformableObject;
use crate::mesh::plain::{SurfaceMesh, VolumeMesh};
use crate::mesh::quality::{tet_quality, triangle_quality};

/// Optional per-cell fields written with a mesh (one entry per element, or empty).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellFields {
    /// `quality` per element.
    pub quality: Vec<f32>,
    /// `created_by_cut` per element (0/1).
    pub created_by_cut: Vec<u8>,
    /// `cut_surface` per element (0/1).
    pub cut_surface: Vec<u8>,
}

/// What a VTK file holds beyond the mesh: the cut flags of its elements and of the
/// boundary triangles written beside a volume's tets.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VtkExtras {
    /// Element flags of the mesh's elements (from `created_by_cut` / `cut_surface`).
    pub element_flags: Vec<ElementFlags>,
    /// Triangles that were ignored beside tetrahedra, with their flags.
    pub side_triangles: Vec<([u32; 3], ElementFlags)>,
}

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

/// Rejects declared counts larger than the file can hold (see the module doc).
fn precheck(path: &Path, bytes: &[u8]) -> Result<(), MeshReadError> {
    let mut offset = 0usize;
    for raw in bytes.split(|&b| b == b'\n') {
        let start = offset;
        offset += raw.len() + 1;
        let Ok(text) = std::str::from_utf8(raw) else {
            continue;
        };
        let line = CountLine {
            path,
            bytes,
            start,
            text,
        };
        line.check_keyword_counts()?;
        line.check_attribute_counts()?;
    }
    Ok(())
}

/// One line of a file under [`precheck`], with what its errors name.
struct CountLine<'a> {
    /// The file.
    path: &'a Path,
    /// The whole file.
    bytes: &'a [u8],
    /// Byte offset of the line's start.
    start: usize,
    /// The line.
    text: &'a str,
}

impl CountLine<'_> {
    /// An error at this line.
    fn err(&self, kind: K) -> MeshReadError {
        MeshReadError::new(self.path, Some(line_of(self.bytes, self.start)), kind)
    }

    /// A `CountTooLarge` error at this line.
    fn too_large(&self, declared: u64, max: u64) -> MeshReadError {
        self.err(K::CountTooLarge {
            what: "VTK declared count",
            declared,
            max,
            file_bytes: self.bytes.len() as u64,
        })
    }

    /// The counts after a legacy keyword (`POINTS n`, `CELLS n size`, …).
    fn check_keyword_counts(&self) -> Result<(), MeshReadError> {
        let mut it = self.text.split_ascii_whitespace();
        let min_bytes = match it.next().unwrap_or("") {
            "POINTS" => 3,
            "CELLS" | "CELL_TYPES" | "POINT_DATA" | "CELL_DATA" | "POLYGONS" => 1,
            _ => 0,
        };
        if let Some(max) = self.bytes.len().checked_div(min_bytes) {
            let max = max as u64;
            for tok in it.take(2) {
                if let Ok(n) = tok.parse::<u64>()
                    && n > max.saturating_add(super::text::GIGANTIC_MARGIN)
                {
                    return Err(self.too_large(n, max));
                }
            }
        }
        Ok(())
    }

    /// The counts of XML attributes (`NumberOfPoints="n"`, …).
    fn check_attribute_counts(&self) -> Result<(), MeshReadError> {
        let len = self.bytes.len() as u64;
        for attr in ["NumberOfPoints=\"", "NumberOfCells=\"", "NumberOfPolys=\""] {
            let mut rest = self.text;
            while let Some(i) = rest.find(attr) {
                rest = &rest[i + attr.len()..];
                let digits: String = rest.chars().take_while(|c| *c != '"').collect();
                let n: u64 = digits.trim().parse().map_err(|_| {
                    self.err(K::Syntax {
                        what: format!("{}{digits}\" is not a count", attr),
                    })
                })?;
                if n > len.saturating_add(super::text::GIGANTIC_MARGIN) {
                    return Err(self.too_large(n, len));
                }
            }
        }
        Ok(())
    }
}

/// Reads a `.vtk` or `.vtu` file.
pub fn read_vtk(path: &Path) -> Result<MeshData, MeshReadError> {
    read_vtk_with_extras(path).map(|(m, _)| m)
}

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
    /// Cells under the element policy of [`super::msh`].
    cells: Cells,
    /// Flags of the tetrahedra.
    kept_flags: Vec<ElementFlags>,
    /// Triangles with their flags.
    side: Vec<([u32; 3], ElementFlags)>,
    /// Number of the next cell over all pieces.
    element: usize,
}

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

/// XML cell lists: all connectivity, then each cell's end offset.
fn xml_cell_verts(cells: &[(CellType, Vec<u32>)]) -> VertexNumbers {
    let mut conn = Vec::new();
    let mut offsets = Vec::with_capacity(cells.len());
    for (_, v) in cells {
        conn.extend(v.iter().map(|&i| i as u64));
        offsets.push(conn.len() as u64);
    }
    VertexNumbers::XML {
        connectivity: conn,
        offsets,
    }
}

/// Legacy cell lists: each cell's node count, then its nodes.
fn legacy_cell_verts(cells: &[(CellType, Vec<u32>)]) -> VertexNumbers {
    let mut vertices = Vec::new();
    for (_, v) in cells {
        vertices.push(v.len() as u32);
        vertices.extend_from_slice(v);
    }
    VertexNumbers::Legacy {
        num_cells: cells.len() as u32,
        vertices,
    }
}

/// An unstructured grid of one inline piece, ready to export.
fn unstructured(
    points: Vec<f32>,
    cells: Vec<(CellType, Vec<u32>)>,
    cell_data: Vec<Attribute>,
    xml: bool,
) -> Vtk {
    let types = cells.iter().map(|c| c.0).collect();
    let cell_verts = if xml {
        xml_cell_verts(&cells)
    } else {
        legacy_cell_verts(&cells)
    };
    Vtk {
        version: Version { major: 4, minor: 2 },
        title: "written by incise".into(),
        byte_order: ByteOrder::BigEndian,
        file_path: None,
        data: DataSet::inline(UnstructuredGridPiece {
            points: IOBuffer::F32(points),
            cells: VtkCells { cell_verts, types },
            data: Attributes {
                point: Vec::new(),
                cell: cell_data,
            },
        }),
    }
}

fn is_xml(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("vtu"))
}

fn export(path: &Path, vtk: Vtk) -> Result<(), MeshWriteError> {
    let r = if is_xml(path) {
        vtk.export(path)
    } else {
        // vtkio's `export` for `.vtk` writes binary legacy; keep that (lossless, compact).
        std::fs::File::create(path)
            .map_err(vtkio::Error::from)
            .and_then(|f| vtk.write_legacy(std::io::BufWriter::new(f)))
    };
    r.map_err(|e| MeshWriteError::Crate {
        path: path.to_path_buf(),
        crate_name: "vtkio",
        message: e.to_string(),
    })
}

fn fields_attrs(f: &CellFields, boundary: Option<Vec<u8>>) -> Vec<Attribute> {
    let mut out = Vec::new();
    if !f.quality.is_empty() {
        out.push(Attribute::scalars("quality", 1).with_data(f.quality.clone()));
    }
    if !f.created_by_cut.is_empty() {
        out.push(Attribute::scalars("created_by_cut", 1).with_data(f.created_by_cut.clone()));
    }
    if !f.cut_surface.is_empty() {
        out.push(Attribute::scalars("cut_surface", 1).with_data(f.cut_surface.clone()));
    }
    if let Some(b) = boundary {
        out.push(Attribute::scalars("boundary", 1).with_data(b));
    }
    out
}

fn flat(p: &[Vec3]) -> Vec<f32> {
    p.iter().flat_map(|v| v.to_array()).collect()
}

/// Writes a surface as triangle cells, with optional cell fields.
pub fn write_vtk_surface(path: &Path, mesh: &SurfaceMesh, fields: &CellFields) -> Result<(), MeshWriteError> {
    let cells = mesh
        .triangles
        .iter()
        .map(|t| (CellType::Triangle, t.to_vec()))
        .collect();
    export(
        path,
        unstructured(
            flat(&mesh.positions),
            cells,
            fields_attrs(fields, None),
            is_xml(path),
        ),
    )
}

/// Writes a volume as tetra cells, with optional cell fields.
pub fn write_vtk_volume(path: &Path, mesh: &VolumeMesh, fields: &CellFields) -> Result<(), MeshWriteError> {
    let cells = mesh.tets.iter().map(|t| (CellType::Tetra, t.to_vec())).collect();
    export(
        path,
        unstructured(
            flat(&mesh.positions),
            cells,
            fields_attrs(fields, None),
            is_xml(path),
        ),
    )
}

fn flag(f: ElementFlags, bit: ElementFlags) -> u8 {
    u8::from(f.contains(bit))
}

/// The cells of an object being written, with their fields, in file order.
#[derive(Default)]
struct ObjectCells {
    /// Cell types and nodes.
    cells: Vec<(CellType, Vec<u32>)>,
    /// `quality`, `created_by_cut` and `cut_surface` per cell.
    fields: CellFields,
    /// `boundary` per cell (1 for a volume's boundary triangles).
    boundary: Vec<u8>,
}

impl ObjectCells {
    /// Appends the tets (quality: radius ratio).
    fn push_tets(&mut self, p: &[Vec3], tets: &TetSet) {
        for (slot, t) in tets.iter() {
            self.cells.push((CellType::Tetra, t.to_vec()));
            self.fields
                .quality
                .push(tet_quality(t.map(|i| p[i as usize])).radius_ratio as f32);
            self.fields
                .created_by_cut
                .push(flag(tets.flags(slot), ElementFlags::CUT_CREATED));
            self.fields.cut_surface.push(0);
            self.boundary.push(0);
        }
    }

    /// Appends the triangles (quality: smallest angle / 60°), marked `boundary` 0 or 1.
    fn push_triangles(&mut self, p: &[Vec3], tris: &TriangleSet, boundary: u8) {
        for (slot, t) in tris.iter() {
            self.cells.push((CellType::Triangle, t.to_vec()));
            self.fields
                .quality
                .push((triangle_quality(t.map(|i| p[i as usize])).min_angle_deg / 60.0) as f32);
            self.fields
                .created_by_cut
                .push(flag(tris.flags(slot), ElementFlags::CUT_CREATED));
            self.fields
                .cut_surface
                .push(flag(tris.flags(slot), ElementFlags::CUT_SURFACE));
            self.boundary.push(boundary);
        }
    }
}

/// Writes an object (see [`super::write_object`] for the layout and fields).
pub fn write_vtk_object(path: &Path, obj: &DeformableObject) -> Result<(), MeshWriteError> {
    let p = obj.nodes().positions();
    let mut out = ObjectCells::default();
    if let Some(tets) = obj.tets() {
        out.push_tets(p, tets);
    }
    out.push_triangles(p, obj.triangles(), u8::from(obj.tets().is_some()));
    let attrs = fields_attrs(&out.fields, Some(out.boundary));
    export(path, unstructured(flat(p), out.cells, attrs, is_xml(path)))
}
