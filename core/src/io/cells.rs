//! The element policy shared by the MSH and VTK readers (see [`super::msh`]): tetrahedra
//! when the file has 3-D cells, otherwise triangles.

use std::path::Path;

use glam::Vec3;

use super::MeshData;
use super::error::{MeshReadError, MeshReadErrorKind as K};
use crate::mesh::plain::{SurfaceMesh, VolumeMesh};

/// Collects tets and triangles while enforcing the element policy of [`super::msh`].
#[derive(Default)]
pub(crate) struct Cells {
    tets: Vec<[u32; 4]>,
    tris: Vec<[u32; 3]>,
    first_3d: Option<&'static str>,
    first_2d: Option<&'static str>,
}

impl Cells {
    /// Adds element `element` of dimension `dim` and kind `kind` ("tet4" and "tri3" are
    /// kept, points and lines ignored), or reports at `line` of `path` the policy it breaks.
    pub(crate) fn push(
        &mut self,
        path: &Path,
        line: Option<usize>,
        element: usize,
        dim: u8,
        kind: &'static str,
        ids: &[u32],
    ) -> Result<(), MeshReadError> {
        match dim {
            3 => self.push_3d(element, kind, ids),
            2 => self.push_2d(element, kind, ids),
            0 | 1 => Ok(()),
            _ => Err(K::UnsupportedElement {
                element,
                found: kind.into(),
            }),
        }
        .map_err(|kind| MeshReadError::new(path, line, kind))
    }

    /// [`Cells::push`] of a 3-D cell: a tet, unless the cells are of another 3-D kind.
    fn push_3d(&mut self, element: usize, kind: &'static str, ids: &[u32]) -> Result<(), K> {
        let first = *self.first_3d.get_or_insert(kind);
        if kind != "tet4" {
            return Err(if first == "tet4" || !self.tets.is_empty() {
                K::MixedElementTypes {
                    element,
                    found: kind.into(),
                    expected: "tet4".into(),
                }
            } else {
                K::UnsupportedElement {
                    element,
                    found: kind.into(),
                }
            });
        }
        if let Some(f) = self.first_3d.filter(|f| *f != "tet4") {
            return Err(K::MixedElementTypes {
                element,
                found: "tet4".into(),
                expected: f.into(),
            });
        }
        self.tets.push([ids[0], ids[1], ids[2], ids[3]]);
        Ok(())
    }

    /// [`Cells::push`] of a 2-D cell: a triangle is kept; another kind beside triangles of
    /// a surface is an error.
    fn push_2d(&mut self, element: usize, kind: &'static str, ids: &[u32]) -> Result<(), K> {
        self.first_2d.get_or_insert(kind);
        if kind == "tri3" {
            self.tris.push([ids[0], ids[1], ids[2]]);
        } else if self.first_3d.is_none() && !self.tris.is_empty() {
            return Err(K::MixedElementTypes {
                element,
                found: kind.into(),
                expected: "tri3".into(),
            });
        }
        Ok(())
    }

    /// The mesh on `positions`: the tets if any, else the triangles.
    pub(crate) fn finish(self, path: &Path, positions: Vec<Vec3>) -> Result<MeshData, MeshReadError> {
        if !self.tets.is_empty() {
            return Ok(MeshData::Volume(VolumeMesh {
                positions,
                tets: self.tets,
            }));
        }
        if !self.tris.is_empty() {
            return self.finish_surface(path, positions);
        }
        Err(MeshReadError::new(
            path,
            None,
            match self.first_2d {
                Some(k) => K::UnsupportedElement {
                    element: 0,
                    found: k.into(),
                },
                None => K::NoElements,
            },
        ))
    }

    /// [`Cells::finish`] of triangles, when no other 2-D kind came first.
    fn finish_surface(self, path: &Path, positions: Vec<Vec3>) -> Result<MeshData, MeshReadError> {
        if let Some(k) = self.first_2d.filter(|k| *k != "tri3") {
            return Err(MeshReadError::new(
                path,
                None,
                K::MixedElementTypes {
                    element: 0,
                    found: k.into(),
                    expected: "tri3".into(),
                },
            ));
        }
        Ok(MeshData::Surface(SurfaceMesh {
            positions,
            triangles: self.tris,
            uv: None,
        }))
    }
}
