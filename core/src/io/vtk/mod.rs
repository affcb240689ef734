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
//!
//! Reading is in `read` (after the count check of `precheck`), writing in `write`.

mod precheck;
mod read;
mod write;

use std::path::Path;

use crate::mesh::elements::ElementFlags;

pub use read::{read_vtk, read_vtk_with_extras};
pub use write::{write_vtk_object, write_vtk_surface, write_vtk_volume};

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

/// Whether `path` names an XML `.vtu` file (otherwise legacy `.vtk`).
fn is_xml(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("vtu"))
}
