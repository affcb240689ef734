//! Executable invariants of a cut volume: conformity (every interior face shared by
//! exactly two tets, every boundary face by one, no hanging node on any face or edge),
//! connected components, and the quality of the tets a cut created.

use std::collections::HashMap;

use glam::Vec3;
use thiserror::Error;

use crate::cut::node_grid::NodeGrid;
use crate::mesh::TetSet;
use crate::mesh::elements::ElementFlags;
use crate::mesh::geometry::TET_FACES;
use crate::mesh::object::DeformableObject;
use crate::mesh::quality::tet_quality;
use crate::mesh::topology::Topology;
use crate::mesh::union_find::UnionFind;

/// Why a volume is not conforming.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum VolumeConformityError {
    /// The object has no tets.
    #[error("the object is not a volume")]
    NotAVolume,
    /// A face is used by more than two tets.
    #[error("face {face:?} is used by {count} tets")]
    NonManifoldFace {
        /// The face (sorted nodes).
        face: [u32; 3],
        /// How many tets use it.
        count: usize,
    },
    /// Two tets sharing a face lie on the same side of it.
    #[error("face {face:?} is traversed the same way by both its tets")]
    InconsistentOrientation {
        /// The face (sorted nodes).
        face: [u32; 3],
    },
    /// A node lies inside a boundary face or on one of its edges without being one of
    /// its corners or coinciding with one (a hanging node).
    #[error("node {node} hangs on boundary face {face:?}")]
    HangingNode {
        /// The node.
        node: u32,
        /// The face.
        face: [u32; 3],
    },
    /// The object's triangles are not its boundary faces.
    #[error("{boundary} boundary faces but {triangles} boundary triangles")]
    BoundaryMismatch {
        /// Faces used by one tet.
        boundary: usize,
        /// Live triangles.
        triangles: usize,
    },
}

fn sorted3(mut t: [u32; 3]) -> [u32; 3] {
    t.sort_unstable();
    t
}

/// Checks every face is used by one or two tets with opposite orientations, the
/// triangles are the boundary faces, and no node hangs on a boundary face (rest
/// configuration; a node coinciding with a corner — a duplicate across the cut — is
/// not hanging, nor is a node not joined by edges to the corners of the face part it
/// lies on: it is on the other side of an opened cut, whose two sides coincide at
/// rest). Needs the object's topology to be current.
pub fn check_conforming_volume(obj: &DeformableObject) -> Result<(), VolumeConformityError> {
    let tets = obj.tets().ok_or(VolumeConformityError::NotAVolume)?;
    let boundary = boundary_faces(&face_uses(tets))?;
    if boundary.len() != obj.triangles().len() {
        return Err(VolumeConformityError::BoundaryMismatch {
            boundary: boundary.len(),
            triangles: obj.triangles().len(),
        });
    }
    hanging_nodes(obj, &boundary)
}

/// Each face of the tets (sorted nodes) → the orientations its tets give it.
type FaceUses = HashMap<[u32; 3], Vec<[u32; 3]>>;

/// The faces of every tet, by sorted nodes.
fn face_uses(tets: &TetSet) -> FaceUses {
    let mut uses: FaceUses = HashMap::new();
    for (_, t) in tets.iter() {
        for f in TET_FACES {
            let tri = [t[f[0]], t[f[1]], t[f[2]]];
            uses.entry(sorted3(tri)).or_default().push(tri);
        }
    }
    uses
}

/// The faces used by one tet (as it orients them), in sorted face order; an error for a
/// face used by more than two tets or by two on the same side of it.
fn boundary_faces(uses: &FaceUses) -> Result<Vec<[u32; 3]>, VolumeConformityError> {
    let mut boundary: Vec<[u32; 3]> = Vec::new();
    let mut keys: Vec<&[u32; 3]> = uses.keys().collect();
    keys.sort_unstable();
    for k in keys {
        let u = &uses[k];
        match u.len() {
            1 => boundary.push(u[0]),
            2 => {
                // Opposite orientations: the second is an odd permutation of the first.
                let a = u[0];
                let b = u[1];
                let rot = |t: [u32; 3], i: usize| [t[i], t[(i + 1) % 3], t[(i + 2) % 3]];
                if (0..3).any(|i| rot(a, i) == b) {
                    return Err(VolumeConformityError::InconsistentOrientation { face: *k });
                }
            }
            n => {
                return Err(VolumeConformityError::NonManifoldFace { face: *k, count: n });
            }
        }
    }
    Ok(boundary)
}

/// The first node hanging on a `boundary` face, face by face.
fn hanging_nodes(obj: &DeformableObject, boundary: &[[u32; 3]]) -> Result<(), VolumeConformityError> {
    let rest = obj.nodes().rest_positions();
    let topo = obj.topology();
    let tets = obj.tets().ok_or(VolumeConformityError::NotAVolume)?;
    let grid = NodeGrid::new(
        rest,
        tets.iter().flat_map(|(_, t)| t),
        boundary.iter().map(|f| [f[0], f[1]]),
    );
    for f in boundary {
        let Some(face) = FaceFrame::new(*f, rest) else {
            continue;
        };
        let lo = grid.key(face.c[0].min(face.c[1]).min(face.c[2]));
        let hi = grid.key(face.c[0].max(face.c[1]).max(face.c[2]));
        if let Some(v) = grid
            .near(lo, hi)
            .find(|&v| !f.contains(&v) && face.hangs(v, rest[v as usize], topo))
        {
            return Err(VolumeConformityError::HangingNode { node: v, face: *f });
        }
    }
    Ok(())
}

/// A boundary face at rest: its nodes, corners, edges from the first corner, normal
/// (twice the area), squared normal and longest edge.
struct FaceFrame {
    f: [u32; 3],
    c: [Vec3; 3],
    e1: Vec3,
    e2: Vec3,
    n: Vec3,
    a2: f32,
    scale: f32,
}

impl FaceFrame {
    /// The frame of face `f` at rest positions `rest`; `None` for a degenerate face.
    fn new(f: [u32; 3], rest: &[Vec3]) -> Option<Self> {
        let c = f.map(|i| rest[i as usize]);
        let (e1, e2) = (c[1] - c[0], c[2] - c[0]);
        let n = e1.cross(e2);
        let a2 = n.length_squared();
        if a2 <= 0.0 {
            return None;
        }
        let scale = e1.length().max(e2.length()).max((c[2] - c[1]).length());
        Some(Self {
            f,
            c,
            e1,
            e2,
            n,
            a2,
            scale,
        })
    }

    /// Whether node `v` (not a corner; at rest `p`) hangs on the face: on it within
    /// 1e-5 of its size, not at a corner, and joined by edges to the corners of the face
    /// part it splits.
    fn hangs(&self, v: u32, p: Vec3, topo: &Topology) -> bool {
        let (c, f, n, a2) = (&self.c, &self.f, self.n, self.a2);
        if c.iter().any(|&q| (q - p).length() <= 1e-5 * self.scale) {
            return false;
        }
        let d = (p - c[0]).dot(n) / a2.sqrt();
        if d.abs() > 1e-5 * self.scale {
            return false;
        }
        let r = p - c[0];
        let b1 = r.cross(self.e2).dot(n) / a2;
        let b2 = self.e1.cross(r).dot(n) / a2;
        let b0 = 1.0 - b1 - b2;
        let tol = -1e-5;
        // A T-junction's node is joined by edges to the corners of the face part it
        // splits (both ends of the edge it lies on, or all three corners). A node on the
        // other side of an opened cut lies on this side's coincident faces without being
        // joined to them (the crack is closed at rest): it does not hang.
        let joined = [(b0, f[0]), (b1, f[1]), (b2, f[2])]
            .iter()
            .filter(|(b, _)| *b > 1e-4)
            .all(|&(_, c)| topo.edge_id(v, c).is_some());
        joined && b0 >= tol && b1 >= tol && b2 >= tol
    }
}

/// Number of connected components of the tets (joined through shared nodes).
pub fn volume_components(obj: &DeformableObject) -> usize {
    let Some(tets) = obj.tets() else { return 0 };
    let n = obj.nodes().len();
    let mut uf = UnionFind::new(n);
    let mut used = vec![false; n];
    for (_, t) in tets.iter() {
        for &k in &t {
            used[k as usize] = true;
        }
        for k in 1..4 {
            uf.union(t[0], t[k]);
        }
    }
    uf.count_roots(|i| used[i as usize])
}

/// Quality of the tets a cut created (flagged `CUT_CREATED`, temporary ones included).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CreatedTetQuality {
    /// Created tets (permanent and temporary).
    pub count: usize,
    /// Smallest dihedral angle, degrees (90 when none).
    pub min_dihedral_deg: f64,
    /// Smallest radius ratio `3 r_in / r_circ` (1 regular; 1 when none).
    pub min_radius_ratio: f64,
}

/// The quality of the created tets in the rest configuration.
pub fn created_tet_quality(obj: &DeformableObject) -> CreatedTetQuality {
    let mut q = CreatedTetQuality {
        count: 0,
        min_dihedral_deg: 90.0,
        min_radius_ratio: 1.0,
    };
    let Some(tets) = obj.tets() else { return q };
    let r = obj.nodes().rest_positions();
    for (s, t) in tets.iter() {
        if !tets.flags(s).contains(ElementFlags::CUT_CREATED) {
            continue;
        }
        let tq = tet_quality(t.map(|i| r[i as usize]));
        q.count += 1;
        q.min_dihedral_deg = q.min_dihedral_deg.min(tq.min_dihedral_deg);
        q.min_radius_ratio = q.min_radius_ratio.min(tq.radius_ratio);
    }
    q
}
