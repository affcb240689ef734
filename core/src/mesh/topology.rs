//! Derived connectivity: unique edges, edge→elements, unique faces and face→tets
//! (volumes only), and the node→spring incidence (CSR) that the force gather walks.
//!
//! Everything here is derived from the element and spring sets and stamped with the
//! object's topology epoch; [`Topology::check_well_formed`] recomputes it from scratch
//! and compares.

use thiserror::Error;

use crate::ids::INVALID;
use crate::mesh::elements::{TetSet, TriangleSet};
use crate::mesh::geometry::{TET_EDGES, TET_FACES, TRI_EDGES};
use crate::mesh::springs::SpringSet;

/// Compressed sparse rows: row `i` is `items[offsets[i]..offsets[i + 1]]`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Csr {
    offsets: Vec<u32>,
    items: Vec<u32>,
}

impl Csr {
    /// Builds rows from `(row, item)` pairs; items keep their input order within a row.
    pub fn from_pairs(rows: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> Self {
        let mut counts = vec![0u32; rows + 1];
        for (r, _) in pairs.clone() {
            counts[r as usize + 1] += 1;
        }
        for i in 0..rows {
            counts[i + 1] += counts[i];
        }
        let offsets = counts.clone();
        let mut fill = counts;
        let mut items = vec![0u32; *offsets.last().unwrap_or(&0) as usize];
        for (r, it) in pairs {
            let slot = &mut fill[r as usize];
            items[*slot as usize] = it;
            *slot += 1;
        }
        Self { offsets, items }
    }
    /// Number of rows.
    #[inline]
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
    /// The items of row `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.items[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
    /// Row offsets (`rows() + 1` entries).
    #[inline]
    pub fn offsets(&self) -> &[u32] {
        &self.offsets
    }
    /// All items, row after row.
    #[inline]
    pub fn items(&self) -> &[u32] {
        &self.items
    }
}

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

/// Connectivity derived from an object's elements and springs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    epoch: u64,
    node_count: usize,
    edges: Vec<[u32; 2]>,
    edge_elements: Csr,
    faces: Option<Vec<[u32; 3]>>,
    face_tets: Option<Vec<[u32; 2]>>,
    node_springs: Csr,
}

fn sorted2(a: u32, b: u32) -> [u32; 2] {
    if a < b { [a, b] } else { [b, a] }
}

fn sorted3(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

/// Unique edges and edge → element rows from `(sorted edge, slot)` pairs given in
/// ascending slot order.
fn bucket_edges(
    node_count: usize,
    pairs: impl Iterator<Item = ([u32; 2], u32)> + Clone,
) -> (Vec<[u32; 2]>, Csr) {
    let mut start = vec![0u32; node_count + 1];
    let mut total = 0usize;
    for (e, _) in pairs.clone() {
        start[e[0] as usize + 1] += 1;
        total += 1;
    }
    for i in 0..node_count {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut entries = vec![(0u32, 0u32); total];
    for (e, slot) in pairs {
        let f = &mut fill[e[0] as usize];
        entries[*f as usize] = (e[1], slot);
        *f += 1;
    }
    let mut edges = Vec::with_capacity(total / 2 + 1);
    let mut offsets = Vec::with_capacity(total / 2 + 2);
    let mut items = Vec::with_capacity(total);
    offsets.push(0u32);
    for a in 0..node_count {
        let bucket = &mut entries[start[a] as usize..start[a + 1] as usize];
        // Stable by the other node: slots stay ascending within an edge.
        bucket.sort_by_key(|&(b, _)| b);
        let mut i = 0;
        while i < bucket.len() {
            let b = bucket[i].0;
            while i < bucket.len() && bucket[i].0 == b {
                items.push(bucket[i].1);
                i += 1;
            }
            edges.push([a as u32, b]);
            offsets.push(items.len() as u32);
        }
    }
    (edges, Csr { offsets, items })
}

/// Unique faces (sorted nodes, lexicographic order) of the tets, with their one or two
/// tets (`INVALID` second for a boundary face; a third tet overwrites the second, which
/// the well-formedness check reports).
fn bucket_faces(node_count: usize, tets: &TetSet) -> (Vec<[u32; 3]>, Vec<[u32; 2]>) {
    let mut start = vec![0u32; node_count + 1];
    let mut total = 0usize;
    for (_, t) in tets.iter() {
        for f in TET_FACES {
            let s = sorted3([t[f[0]], t[f[1]], t[f[2]]]);
            start[s[0] as usize + 1] += 1;
            total += 1;
        }
    }
    for i in 0..node_count {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut entries = vec![([0u32; 2], 0u32); total];
    for (slot, t) in tets.iter() {
        for f in TET_FACES {
            let s = sorted3([t[f[0]], t[f[1]], t[f[2]]]);
            let k = &mut fill[s[0] as usize];
            entries[*k as usize] = ([s[1], s[2]], slot as u32);
            *k += 1;
        }
    }
    let mut faces = Vec::with_capacity(total / 2 + 1);
    let mut ft: Vec<[u32; 2]> = Vec::with_capacity(total / 2 + 1);
    for a in 0..node_count {
        let bucket = &mut entries[start[a] as usize..start[a + 1] as usize];
        bucket.sort_by_key(|&(bc, _)| bc);
        let mut i = 0;
        while i < bucket.len() {
            let bc = bucket[i].0;
            let mut pair = [bucket[i].1, INVALID];
            i += 1;
            while i < bucket.len() && bucket[i].0 == bc {
                pair[1] = bucket[i].1;
                i += 1;
            }
            faces.push([a as u32, bc[0], bc[1]]);
            ft.push(pair);
        }
    }
    (faces, ft)
}

impl Topology {
    /// Derives the topology of `node_count` nodes with the given elements and springs.
    ///
    /// For a volume (`tets` given) edges and edge→elements come from the tets, and the
    /// unique faces with their one or two tets are built; for a surface they come from
    /// the triangles and no face table exists.
    pub fn build(
        node_count: usize,
        triangles: &TriangleSet,
        tets: Option<&TetSet>,
        springs: &SpringSet,
        epoch: u64,
    ) -> Self {
        // Linear-time build (a cut re-derives this after every re-mesh): bucket each
        // element edge by its smaller node (counting sort), then sort each small bucket by
        // (other node, slot). Buckets in node order give the edges in lexicographic order
        // and each edge's elements in ascending slot order, exactly as a global sort would.
        let (edges, edge_elements) = match tets {
            Some(tets) => bucket_edges(
                node_count,
                tets.iter()
                    .flat_map(|(slot, t)| TET_EDGES.map(|e| (sorted2(t[e[0]], t[e[1]]), slot as u32))),
            ),
            None => bucket_edges(
                node_count,
                triangles
                    .iter()
                    .flat_map(|(slot, t)| TRI_EDGES.map(|e| (sorted2(t[e[0]], t[e[1]]), slot as u32))),
            ),
        };

        let (faces, face_tets) = match tets {
            Some(tets) => {
                let (faces, ft) = bucket_faces(node_count, tets);
                (Some(faces), Some(ft))
            }
            None => (None, None),
        };

        let ep = springs.endpoints();
        let node_springs = Csr::from_pairs(
            node_count,
            ep.iter()
                .enumerate()
                .flat_map(|(s, e)| [(e[0], s as u32), (e[1], s as u32)]),
        );
        Self {
            epoch,
            node_count,
            edges,
            edge_elements,
            faces,
            face_tets,
            node_springs,
        }
    }

    /// Epoch of the object when this topology was derived.
    #[inline]
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
    /// Unique edges, each `[a, b]` with `a < b`, sorted.
    #[inline]
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }
    /// The id of edge `{a, b}`, if it exists (binary search).
    pub fn edge_id(&self, a: u32, b: u32) -> Option<usize> {
        self.edges.binary_search(&sorted2(a, b)).ok()
    }
    /// Edge → element slots (triangles of a surface, tets of a volume).
    #[inline]
    pub fn edge_elements(&self) -> &Csr {
        &self.edge_elements
    }
    /// Unique faces of a volume (sorted node ids), `None` for a surface.
    #[inline]
    pub fn faces(&self) -> Option<&[[u32; 3]]> {
        self.faces.as_deref()
    }
    /// For each unique face, its one or two tets (`INVALID` second for a boundary face).
    #[inline]
    pub fn face_tets(&self) -> Option<&[[u32; 2]]> {
        self.face_tets.as_deref()
    }
    /// The id of face `{a, b, c}` of a volume, if it exists.
    pub fn face_id(&self, f: [u32; 3]) -> Option<usize> {
        self.faces.as_ref()?.binary_search(&sorted3(f)).ok()
    }
    /// Boundary faces of a volume (faces with one tet), oriented outward.
    pub fn boundary_faces(&self, tets: &TetSet) -> Vec<[u32; 3]> {
        let mut out = Vec::new();
        let (Some(faces), Some(ft)) = (&self.faces, &self.face_tets) else {
            return out;
        };
        for (f, t) in faces.iter().zip(ft) {
            if t[1] == INVALID {
                let tet = tets.get(t[0] as usize);
                for lf in TET_FACES {
                    let tri = [tet[lf[0]], tet[lf[1]], tet[lf[2]]];
                    if sorted3(tri) == *f {
                        out.push(tri);
                        break;
                    }
                }
            }
        }
        out
    }
    /// Node → incident spring ids, in ascending spring order within each row.
    #[inline]
    pub fn node_springs(&self) -> &Csr {
        &self.node_springs
    }
    /// Number of nodes the incidence was built for.
    #[inline]
    pub fn node_count(&self) -> usize {
        self.node_count
    }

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
        for (slot, t) in triangles.iter() {
            if let Some(&n) = t.iter().find(|&&n| n as usize >= node_count) {
                return Err(TopologyError::NodeOutOfRange {
                    element: slot,
                    node: n,
                    node_count,
                });
            }
        }
        if let Some(tets) = tets {
            for (slot, t) in tets.iter() {
                if let Some(&n) = t.iter().find(|&&n| n as usize >= node_count) {
                    return Err(TopologyError::NodeOutOfRange {
                        element: slot,
                        node: n,
                        node_count,
                    });
                }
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
        let fresh = Topology::build(node_count, triangles, tets, springs, current_epoch);
        if fresh.edges != self.edges {
            return Err(TopologyError::Mismatch { table: "edges" });
        }
        for e in 0..fresh.edges.len() {
            let mut a = fresh.edge_elements.row(e).to_vec();
            let mut b = self.edge_elements.row(e).to_vec();
            a.sort_unstable();
            b.sort_unstable();
            if a != b {
                return Err(TopologyError::Mismatch {
                    table: "edge_elements",
                });
            }
        }
        if fresh.faces != self.faces {
            return Err(TopologyError::Mismatch { table: "faces" });
        }
        if let (Some(faces), Some(tets)) = (&fresh.faces, tets) {
            // Count tets per face directly (the table keeps at most two).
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
            let _ = faces;
        }
        let mut a: Vec<_> = fresh
            .face_tets
            .iter()
            .flatten()
            .map(|p| sorted2(p[0], p[1]))
            .collect();
        let mut b: Vec<_> = self
            .face_tets
            .iter()
            .flatten()
            .map(|p| sorted2(p[0], p[1]))
            .collect();
        a.sort_unstable();
        b.sort_unstable();
        if a != b {
            return Err(TopologyError::Mismatch { table: "face_tets" });
        }
        if fresh.node_springs != self.node_springs {
            return Err(TopologyError::Mismatch {
                table: "node_springs",
            });
        }
        Ok(())
    }

    /// Approximate heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.edges.capacity() * 8
            + (self.edge_elements.offsets.capacity() + self.edge_elements.items.capacity()) * 4
            + self.faces.as_ref().map_or(0, |f| f.capacity() * 12)
            + self.face_tets.as_ref().map_or(0, |f| f.capacity() * 8)
            + (self.node_springs.offsets.capacity() + self.node_springs.items.capacity()) * 4
    }
}
