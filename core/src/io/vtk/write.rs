//! Writing surfaces, volumes and objects as `.vtk` (binary legacy) or `.vtu` (XML).

use std::path::Path;

use glam::Vec3;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells as VtkCells, DataSet, IOBuffer, UnstructuredGridPiece,
    Version, VertexNumbers, Vtk,
};

use super::{CellFields, is_xml};
use crate::io::error::MeshWriteError;
use crate::mesh::elements::{ElementFlags, TetSet, TriangleSet};
use crate::mesh::object::DeformableObject;
use crate::mesh::plain::{SurfaceMesh, VolumeMesh};
use crate::mesh::quality::{tet_quality, triangle_quality};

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

/// Writes `vtk` to `path`: XML for `.vtu`, binary legacy otherwise.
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

/// The non-empty fields (and `boundary`, when given) as cell attributes.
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

/// Positions as a flat `x, y, z, …` list.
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

/// 1 when `f` has `bit`, else 0.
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

/// Writes an object (see [`crate::io::write_object`] for the layout and fields).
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
