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
    Attribute, Attributes, ByteOrder, CellType, Cells as VtkCells, DataSet, IOBuffer, Piece,
    UnstructuredGridPiece, Version, VertexNumbers, Vtk,
};

use super::MeshData;
use super::error::{MeshReadError, MeshReadErrorKind as K, MeshWriteError};
use super::msh::Cells;
use super::text::{check_finite, line_of, read_bytes};
use crate::mesh::elements::ElementFlags;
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
    let len = bytes.len();
    let mut offset = 0usize;
    for raw in bytes.split(|&b| b == b'\n') {
        let here = offset;
        offset += raw.len() + 1;
        let Ok(line) = std::str::from_utf8(raw) else { continue };
        let mut it = line.split_ascii_whitespace();
        let key = it.next().unwrap_or("");
        let min_bytes = match key {
            "POINTS" => 3,
            "CELLS" | "CELL_TYPES" | "POINT_DATA" | "CELL_DATA" | "POLYGONS" => 1,
            _ => 0,
        };
        if min_bytes > 0 {
            for tok in it.take(2) {
                if let Ok(n) = tok.parse::<u64>() {
                    let max = (len / min_bytes) as u64;
                    if n > max {
                        return Err(MeshReadError::new(
                            path,
                            Some(line_of(bytes, here)),
                            K::CountTooLarge {
                                what: "VTK declared count",
                                declared: n,
                                max,
                                file_bytes: len as u64,
                            },
                        ));
                    }
                }
            }
        }
        for attr in ["NumberOfPoints=\"", "NumberOfCells=\"", "NumberOfPolys=\""] {
            let mut rest = line;
            while let Some(i) = rest.find(attr) {
                rest = &rest[i + attr.len()..];
                let digits: String = rest.chars().take_while(|c| *c != '"').collect();
                let n: u64 = digits.trim().parse().map_err(|_| {
                    MeshReadError::new(
                        path,
                        Some(line_of(bytes, here)),
                        K::Syntax {
                            what: format!("{}{digits}\" is not a count", attr),
                        },
                    )
                })?;
                if n > len as u64 {
                    return Err(MeshReadError::new(
                        path,
                        Some(line_of(bytes, here)),
                        K::CountTooLarge {
                            what: "VTK declared count",
                            declared: n,
                            max: len as u64,
                            file_bytes: len as u64,
                        },
                    ));
                }
            }
        }
    }
    Ok(())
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
    let xml = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("vtu"));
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

fn flag_array(attrs: &[Attribute], name: &str) -> Option<Vec<f64>> {
    attrs.iter().find_map(|a| match a {
        Attribute::DataArray(d) if d.name == name => d.data.clone().cast_into::<f64>(),
        _ => None,
    })
}

fn convert(path: &Path, vtk: Vtk) -> Result<(MeshData, VtkExtras), MeshReadError> {
    let mut positions: Vec<Vec3> = Vec::new();
    let mut cells = Cells::default();
    let mut extras = VtkExtras::default();
    let mut kept_flags: Vec<ElementFlags> = Vec::new();
    let mut side: Vec<([u32; 3], ElementFlags)> = Vec::new();
    let mut element = 0usize;
    let mut add_piece = |points: IOBuffer,
                         conn: Vec<u64>,
                         offsets: Vec<u64>,
                         types: Option<Vec<CellType>>,
                         data: Attributes|
     -> Result<(), MeshReadError> {
        let base = positions.len() as u64;
        let pts = points
            .cast_into::<f64>()
            .ok_or_else(|| crate_err(path, "points are not numbers".into()))?;
        if pts.len() % 3 != 0 {
            return Err(MeshReadError::new(
                path,
                None,
                K::CountMismatch {
                    what: "point coordinates (3 per point)",
                    declared: pts.len() as u64 / 3 * 3 + 3,
                    found: pts.len() as u64,
                },
            ));
        }
        for (i, c) in pts.chunks_exact(3).enumerate() {
            let node = base as usize + i;
            check_finite(path, None, node, 'x', c[0])?;
            check_finite(path, None, node, 'y', c[1])?;
            check_finite(path, None, node, 'z', c[2])?;
            positions.push(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
        }
        let n_cells = offsets.len();
        if let Some(t) = &types
            && t.len() != n_cells
        {
            return Err(MeshReadError::new(
                path,
                None,
                K::CountMismatch {
                    what: "cell types",
                    declared: n_cells as u64,
                    found: t.len() as u64,
                },
            ));
        }
        let created = flag_array(&data.cell, "created_by_cut");
        let cut = flag_array(&data.cell, "cut_surface");
        let mut start = 0u64;
        for c in 0..n_cells {
            let end = offsets[c];
            if end < start || end > conn.len() as u64 {
                return Err(crate_err(path, format!("cell {element}: bad offset {end}")));
            }
            let mut ids = Vec::with_capacity((end - start) as usize);
            for &v in &conn[start as usize..end as usize] {
                let g = v.saturating_add(base);
                if g >= u32::MAX as u64 {
                    return Err(MeshReadError::new(
                        path,
                        None,
                        K::IndexOutOfRange {
                            element,
                            index: v.min(i64::MAX as u64) as i64,
                            node_count: positions.len(),
                            base: 0,
                        },
                    ));
                }
                ids.push(g as u32);
            }
            start = end;
            let (dim, kind) = match &types {
                Some(t) => cell_kind(t[c]),
                None if ids.len() == 3 => (2, "tri3"),
                None => (2, "polygon"),
            };
            let need = match kind {
                "tet4" => 4,
                "tri3" => 3,
                _ => 0,
            };
            if need > 0 && ids.len() != need {
                return Err(MeshReadError::new(
                    path,
                    None,
                    K::CountMismatch {
                        what: "nodes of a cell",
                        declared: need as u64,
                        found: ids.len() as u64,
                    },
                ));
            }
            let mut flags = ElementFlags::NONE;
            if created.as_ref().and_then(|v| v.get(c)).is_some_and(|&x| x != 0.0) {
                flags.set(ElementFlags::CUT_CREATED, true);
            }
            if cut.as_ref().and_then(|v| v.get(c)).is_some_and(|&x| x != 0.0) {
                flags.set(ElementFlags::CUT_SURFACE, true);
            }
            cells.push(path, None, element, dim, kind, &ids)?;
            if kind == "tet4" {
                kept_flags.push(flags);
            } else if kind == "tri3" {
                side.push(([ids[0], ids[1], ids[2]], flags));
            }
            element += 1;
        }
        Ok(())
    };
    match vtk.data {
        DataSet::UnstructuredGrid { pieces, .. } => {
            for p in pieces {
                let Piece::Inline(p) = p else {
                    return Err(MeshReadError::new(
                        path,
                        None,
                        K::Unsupported {
                            what: "pieces in other files (parallel VTK)".into(),
                        },
                    ));
                };
                let p = *p;
                let (conn, offsets) = p.cells.cell_verts.into_xml();
                add_piece(p.points, conn, offsets, Some(p.cells.types), p.data)?;
            }
        }
        DataSet::PolyData { pieces, .. } => {
            for p in pieces {
                let Piece::Inline(p) = p else {
                    return Err(MeshReadError::new(
                        path,
                        None,
                        K::Unsupported {
                            what: "pieces in other files (parallel VTK)".into(),
                        },
                    ));
                };
                let p = *p;
                let (conn, offsets) = p.polys.map(|v| v.into_xml()).unwrap_or_default();
                add_piece(p.points, conn, offsets, None, p.data)?;
            }
        }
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
    let mesh = cells.finish(path, positions)?;
    if mesh.is_volume() {
        extras.element_flags = kept_flags;
        extras.side_triangles = side;
    } else {
        extras.element_flags = side.into_iter().map(|s| s.1).collect();
    }
    Ok((mesh, extras))
}

fn unstructured(points: Vec<f32>, cells: Vec<(CellType, Vec<u32>)>, cell_data: Vec<Attribute>, xml: bool) -> Vtk {
    let types = cells.iter().map(|c| c.0).collect();
    let cell_verts = if xml {
        let mut conn = Vec::new();
        let mut offsets = Vec::with_capacity(cells.len());
        for (_, v) in &cells {
            conn.extend(v.iter().map(|&i| i as u64));
            offsets.push(conn.len() as u64);
        }
        VertexNumbers::XML {
            connectivity: conn,
            offsets,
        }
    } else {
        let mut vertices = Vec::new();
        for (_, v) in &cells {
            vertices.push(v.len() as u32);
            vertices.extend_from_slice(v);
        }
        VertexNumbers::Legacy {
            num_cells: cells.len() as u32,
            vertices,
        }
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
    let cells = mesh.triangles.iter().map(|t| (CellType::Triangle, t.to_vec())).collect();
    export(path, unstructured(flat(&mesh.positions), cells, fields_attrs(fields, None), is_xml(path)))
}

/// Writes a volume as tetra cells, with optional cell fields.
pub fn write_vtk_volume(path: &Path, mesh: &VolumeMesh, fields: &CellFields) -> Result<(), MeshWriteError> {
    let cells = mesh.tets.iter().map(|t| (CellType::Tetra, t.to_vec())).collect();
    export(path, unstructured(flat(&mesh.positions), cells, fields_attrs(fields, None), is_xml(path)))
}

fn flag(f: ElementFlags, bit: ElementFlags) -> u8 {
    u8::from(f.contains(bit))
}

/// Writes an object (see [`super::write_object`] for the layout and fields).
pub fn write_vtk_object(path: &Path, obj: &DeformableObject) -> Result<(), MeshWriteError> {
    let p = obj.nodes().positions();
    let tris = obj.triangles();
    let mut cells: Vec<(CellType, Vec<u32>)> = Vec::new();
    let mut f = CellFields::default();
    let mut boundary = Vec::new();
    if let Some(tets) = obj.tets() {
        for (slot, t) in tets.iter() {
            cells.push((CellType::Tetra, t.to_vec()));
            f.quality.push(tet_quality(t.map(|i| p[i as usize])).radius_ratio as f32);
            f.created_by_cut.push(flag(tets.flags(slot), ElementFlags::CUT_CREATED));
            f.cut_surface.push(0);
            boundary.push(0);
        }
    }
    for (slot, t) in tris.iter() {
        cells.push((CellType::Triangle, t.to_vec()));
        f.quality.push((triangle_quality(t.map(|i| p[i as usize])).min_angle_deg / 60.0) as f32);
        f.created_by_cut.push(flag(tris.flags(slot), ElementFlags::CUT_CREATED));
        f.cut_surface.push(flag(tris.flags(slot), ElementFlags::CUT_SURFACE));
        boundary.push(u8::from(obj.tets().is_some()));
    }
    export(path, unstructured(flat(p), cells, fields_attrs(&f, Some(boundary)), is_xml(path)))
}
