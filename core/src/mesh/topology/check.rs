//! The well-formedness check of a topology: the element and spring sets validated, the
//! tables recomputed from scratch and compared with the stored ones in canonical order
//! (a patched volume keeps its edges and faces in patch order), and no face shared by
//! more than two tets.

use thiserror::Error;

use super::{Topology, sorted2, sorted3};
use crate::mesh::elements::{TetSet, TriangleSet};
use crate::mesh::geometry::TET_FACES;
use crate::mesh::springs::SpringSet;

/// What [`Topology::check_well_formed`] found wrong.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum TopologyError {
    /// The stored topology is older than the element sets.
    #[error("topology epoch {stored} is stale (object epoch {current})")]
    StaleEpoch {
        /// Epoch the topology was built at.
        stored: u64,
        /// Current object epoch.
        current: u64,
    },
    /// An element references a node that does not exist.
    #[error("element {element} references node {node}, but there are {node_count} nodes")]
    NodeOutOfRange {
        /// Element slot.
        element: usize,
        /// Offending node index.
        node: u32,
        /// Number of nodes.
        node_count: usize,
    },
    /// A stored table differs from the one recomputed from the elements.
    #[error("stored {table} differs from the one recomputed from the elements")]
    Mismatch {
        /// Which table.
        table: &'static str,
    },
    /// A face is shared by more than two tetrahedra (the volume is not conforming).
    #[error("face {face:?} is shared by {count} tetrahedra")]
    NonManifoldFace {
        /// The face's sorted nodes.
        face: [u32; 3],
        /// How many tets share it.
        count: usize,
    },
    /// A spring joins a node to itself or to a missing node.
    #[error("spring {spring} has invalid endpoints {endpoints:?}")]
    BadSpring {
        /// Spring index.
        spring: usize,
        /// Its endpoints.
        endpoints: [u32; 2],
    },
}

impl Topology {
    /// Recomputes everything from the elements and compares it with what is stored.
    pub fn check_well_formed(
        &self,
        node_count: usize,
        triangles: &TriangleSet,
        tets: Option<&TetSet>,
        springs: &SpringSet,
        current_epoch: u64,
    ) -> Result<(), TopologyError> {
        if self.epoch != current_epoch {
            return Err(TopologyError::StaleEpoch {
                stored: self.epoch,
                current: current_epoch,
            });
        }
        check_elements(node_count, triangles, tets, springs)?;
        let fresh = Topology::build(node_count, triangles, tets, springs, current_epoch);
        self.check_edges(&fresh)?;
        self.check_faces(&fresh, tets)?;
        if !self.indices_consistent() {
            return Err(TopologyError::Mismatch {
                table: "edge and face indices",
            });
        }
        if fresh.node_springs != self.node_springs {
            return Err(TopologyError::Mismatch {
                table: "node_springs",
            });
        }
        Ok(())
    }

    /// The stored edges and their element rows against `fresh`'s, in canonical order.
    fn check_edges(&self, fresh: &Topology) -> Result<(), TopologyError> {
        let (a, b) = (fresh.canon_edges(), self.canon_edges());
        if a.len() != b.len() || a.iter().zip(&b).any(|(x, y)| x.0 != y.0) {
            return Err(TopologyError::Mismatch { table: "edges" });
        }
        if a != b {
            return Err(TopologyError::Mismatch {
                table: "edge_elements",
            });
        }
        Ok(())
    }

    /// The stored faces and their tet pairs against `fresh`'s, in canonical order, and
    /// no face of `tets` shared by more than two tets.
    fn check_faces(&self, fresh: &Topology, tets: Option<&TetSet>) -> Result<(), TopologyError> {
        let (a, b) = (fresh.canon_faces(), self.canon_faces());
        if fresh.faces.is_some() != self.faces.is_some()
            || a.len() != b.len()
            || a.iter().zip(&b).any(|(x, y)| x.0 != y.0)
        {
            return Err(TopologyError::Mismatch { table: "faces" });
        }
        if let Some(tets) = tets {
            check_face_counts(tets)?;
        }
        if a != b {
            return Err(TopologyError::Mismatch { table: "face_tets" });
        }
        Ok(())
    }

    /// Edges with their sorted element rows, in canonical (sorted) order.
    fn canon_edges(&self) -> Vec<([u32; 2], Vec<u32>)> {
        let mut v: Vec<([u32; 2], Vec<u32>)> = (0..self.edges.len())
            .map(|e| {
                let mut r = self.edge_elements.row(e).to_vec();
                r.sort_unstable();
                (self.edges[e], r)
            })
            .collect();
        v.sort_unstable();
        v
    }

    /// Faces with their sorted tet pairs, in canonical order.
    fn canon_faces(&self) -> Vec<([u32; 3], [u32; 2])> {
        let mut v: Vec<([u32; 3], [u32; 2])> = self
            .faces
            .iter()
            .flatten()
            .zip(self.face_tets.iter().flatten())
            .map(|(f, p)| (*f, sorted2(p[0], p[1])))
            .collect();
        v.sort_unstable();
        v
    }
}

/// Every element node below `node_count`, and every spring joining two distinct
/// existing nodes.
fn check_elements(
    node_count: usize,
    triangles: &TriangleSet,
    tets: Option<&TetSet>,
    springs: &SpringSet,
) -> Result<(), TopologyError> {
    let out_of_range = |slot: usize, t: &[u32]| {
        t.iter()
            .find(|&&n| n as usize >= node_count)
            .map(|&n| TopologyError::NodeOutOfRange {
                element: slot,
                node: n,
                node_count,
            })
    };
    for (slot, t) in triangles.iter() {
        if let Some(e) = out_of_range(slot, &t) {
            return Err(e);
        }
    }
    for (slot, t) in tets.iter().flat_map(|tets| tets.iter()) {
        if let Some(e) = out_of_range(slot, &t) {
            return Err(e);
        }
    }
    for (s, e) in springs.endpoints().iter().enumerate() {
        if e[0] == e[1] || e[0] as usize >= node_count || e[1] as usize >= node_count {
            return Err(TopologyError::BadSpring {
                spring: s,
                endpoints: *e,
            });
        }
    }
    Ok(())
}

/// No face shared by more than two of `tets` (counted directly: the table keeps at most
/// two).
fn check_face_counts(tets: &TetSet) -> Result<(), TopologyError> {
    let mut fl: Vec<[u32; 3]> = Vec::new();
    for (_, t) in tets.iter() {
        for f in TET_FACES {
            fl.push(sorted3([t[f[0]], t[f[1]], t[f[2]]]));
        }
    }
    fl.sort_unstable();
    let mut i = 0;
    while i < fl.len() {
        let mut j = i;
        while j < fl.len() && fl[j] == fl[i] {
            j += 1;
        }
        if j - i > 2 {
            return Err(TopologyError::NonManifoldFace {
                face: fl[i],
                count: j - i,
            });
        }
        i = j;
    }
    Ok(())
}
