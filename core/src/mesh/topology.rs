//! Derived connectivity: unique edges, edge→elements, unique faces and face→tets
//! (volumes only), and the node→spring incidence (CSR) that the force gather walks.
//!
//! Everything here is derived from the element and spring sets and stamped with the
//! object's topology epoch; [`Topology::check_well_formed`] (in `topology/check.rs`)
//! recomputes it from scratch and compares (in a canonical order: a patched volume keeps
//! its edges and faces in patch order, found through per-node indices). A cut patches it
//! locally: [`Topology::patch_surface`] for surfaces, [`Topology::patch_volume`] and
//! [`Topology::patch_boundary`] (in `topology/volume_patch.rs`) for volumes.

mod check;
mod volume_patch;

pub use check::TopologyError;
pub use volume_patch::{BoundaryChange, SpringEdit, VolumePatch};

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
        let mut csr = Self::default();
        csr.refill(rows, pairs, &mut Vec::new());
        csr
    }

    /// Rebuilds the rows in place from `(row, item)` pairs, reusing the buffers
    /// (`fill` is scratch).
    pub fn refill(
        &mut self,
        rows: usize,
        pairs: impl Iterator<Item = (u32, u32)> + Clone,
        fill: &mut Vec<u32>,
    ) {
        self.offsets.clear();
        self.offsets.resize(rows + 1, 0);
        for (r, _) in pairs.clone() {
            self.offsets[r as usize + 1] += 1;
        }
        for i in 0..rows {
            self.offsets[i + 1] += self.offsets[i];
        }
        fill.clear();
        fill.extend_from_slice(&self.offsets);
        self.items.clear();
        self.items.resize(*self.offsets.last().unwrap_or(&0) as usize, 0);
        for (r, it) in pairs {
            let slot = &mut fill[r as usize];
            self.items[*slot as usize] = it;
            *slot += 1;
        }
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

/// Rows of ids that can be patched in place: row `i` is
/// `items[start[i]..start[i] + len[i]]`, with room up to `cap[i]`; a row that outgrows its
/// room moves to the end of `items`. Used for edge → elements, which a cut patches after
/// every re-mesh instead of re-deriving it.
#[derive(Clone, Debug, Default)]
pub struct RowSet {
    start: Vec<u32>,
    len: Vec<u32>,
    cap: Vec<u32>,
    items: Vec<u32>,
    garbage: usize,
}

impl PartialEq for RowSet {
    fn eq(&self, other: &Self) -> bool {
        self.rows() == other.rows() && (0..self.rows()).all(|i| self.row(i) == other.row(i))
    }
}

impl RowSet {
    /// Number of rows.
    #[inline]
    pub fn rows(&self) -> usize {
        self.start.len()
    }
    /// The items of row `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        let s = self.start[i] as usize;
        &self.items[s..s + self.len[i] as usize]
    }
    fn clear(&mut self) {
        self.start.clear();
        self.len.clear();
        self.cap.clear();
        self.items.clear();
        self.garbage = 0;
    }
    /// Appends a row holding `items` (room for a few more).
    fn push_row(&mut self, items: &[u32]) {
        self.start.push(self.items.len() as u32);
        self.len.push(items.len() as u32);
        self.cap.push(items.len() as u32);
        self.items.extend_from_slice(items);
    }
    /// Inserts an empty row at position `i`.
    fn insert_row(&mut self, i: usize) {
        let at = self.items.len() as u32;
        self.items.extend_from_slice(&[0; 4]);
        self.start.insert(i, at);
        self.len.insert(i, 0);
        self.cap.insert(i, 4);
    }
    /// Removes row `i`.
    fn remove_row(&mut self, i: usize) {
        self.garbage += self.cap[i] as usize;
        self.start.remove(i);
        self.len.remove(i);
        self.cap.remove(i);
    }
    /// Adds `x` to row `i`, keeping the row ascending.
    fn add(&mut self, i: usize, x: u32) {
        if self.len[i] == self.cap[i] {
            let (s, l) = (self.start[i] as usize, self.len[i] as usize);
            let new_cap = (2 * l).max(4);
            let at = self.items.len();
            self.items.extend_from_within(s..s + l);
            self.items.resize(at + new_cap, 0);
            self.garbage += self.cap[i] as usize;
            self.start[i] = at as u32;
            self.cap[i] = new_cap as u32;
        }
        let s = self.start[i] as usize;
        let l = self.len[i] as usize;
        let row = &mut self.items[s..s + l + 1];
        let mut k = l;
        while k > 0 && row[k - 1] > x {
            row[k] = row[k - 1];
            k -= 1;
        }
        row[k] = x;
        self.len[i] += 1;
    }
    /// Removes row `i` by moving the last row into its place.
    fn swap_remove_row(&mut self, i: usize) {
        self.garbage += self.cap[i] as usize;
        self.start.swap_remove(i);
        self.len.swap_remove(i);
        self.cap.swap_remove(i);
    }
    /// Rewrites the items without the slack of moved or removed rows (each row keeps
    /// room for its length).
    fn compact(&mut self) {
        let mut items = Vec::with_capacity(self.items.len() - self.garbage);
        for i in 0..self.rows() {
            let s = self.start[i] as usize;
            let l = self.len[i] as usize;
            self.start[i] = items.len() as u32;
            self.cap[i] = l as u32;
            items.extend_from_slice(&self.items[s..s + l]);
        }
        self.items = items;
        self.garbage = 0;
    }
    /// Whether moved rows left more slack than live items (time to [`Self::compact`]).
    fn wants_compaction(&self) -> bool {
        self.garbage > self.items.len() / 2 + 1024
    }
    /// Removes `x` from row `i`; returns the row's new length.
    fn remove(&mut self, i: usize, x: u32) -> usize {
        let s = self.start[i] as usize;
        let l = self.len[i] as usize;
        let row = &mut self.items[s..s + l];
        if let Some(k) = row.iter().position(|&y| y == x) {
            row.copy_within(k + 1.., k);
            self.len[i] -= 1;
        }
        self.len[i] as usize
    }
}

/// Reusable buffers of a rebuild (so a cut's rebuild does not fault fresh pages in).
/// Never part of a topology's value: any two compare equal.
#[derive(Clone, Debug, Default)]
struct Scratch {
    start: Vec<u32>,
    fill: Vec<u32>,
    edge_entries: Vec<(u32, u32)>,
    face_entries: Vec<([u32; 2], u32)>,
    spare_items: Vec<u32>,
    spare_offsets: Vec<u32>,
}

impl PartialEq for Scratch {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Connectivity derived from an object's elements and springs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    scratch: Scratch,
    epoch: u64,
    node_count: usize,
    edges: Vec<[u32; 2]>,
    edge_elements: RowSet,
    faces: Option<Vec<[u32; 3]>>,
    face_tets: Option<Vec<[u32; 2]>>,
    /// Volumes: node → ids of the edges whose smaller node it is (how [`Self::edge_id`]
    /// finds an edge once a patch has left the edges unsorted).
    edge_index: Option<RowSet>,
    /// Volumes: node → ids of the faces whose smallest node it is.
    face_index: Option<RowSet>,
    /// Whether `edges` (and `faces`) are still in lexicographic order (a fresh build).
    sorted: bool,
    node_springs: Csr,
    boundary: volume_patch::BoundaryIndex,
}

fn sorted2(a: u32, b: u32) -> [u32; 2] {
    if a < b { [a, b] } else { [b, a] }
}

fn sorted3(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

/// The counting sort's bucket starts: `start[a]` is the first entry of bucket `a` among
/// the entries whose buckets `keys` lists (`node_count` buckets, `start[node_count]`
/// the total), and `fill` a copy of it to place entries with. Returns the total.
fn bucket_starts(node_count: usize, keys: impl Iterator<Item = u32>, sc: &mut Scratch) -> usize {
    let start = &mut sc.start;
    start.clear();
    start.resize(node_count + 1, 0);
    let mut total = 0usize;
    for k in keys {
        start[k as usize + 1] += 1;
        total += 1;
    }
    for i in 0..node_count {
        start[i + 1] += start[i];
    }
    sc.fill.clear();
    sc.fill.extend_from_slice(start);
    total
}

/// Unique edges and edge → element rows from `(sorted edge, slot)` pairs given in
/// ascending slot order, written into `edges` and `csr`.
fn bucket_edges(
    node_count: usize,
    pairs: impl Iterator<Item = ([u32; 2], u32)> + Clone,
    edges: &mut Vec<[u32; 2]>,
    rows: &mut RowSet,
    sc: &mut Scratch,
) {
    let total = bucket_starts(node_count, pairs.clone().map(|(e, _)| e[0]), sc);
    let entries = &mut sc.edge_entries;
    entries.clear();
    entries.resize(total, (0, 0));
    for (e, slot) in pairs {
        let f = &mut sc.fill[e[0] as usize];
        entries[*f as usize] = (e[1], slot);
        *f += 1;
    }
    edges.clear();
    rows.clear();
    let start = &sc.start;
    let mut row: Vec<u32> = Vec::with_capacity(8);
    for a in 0..node_count {
        let bucket = &mut entries[start[a] as usize..start[a + 1] as usize];
        // Stable by the other node: slots stay ascending within an edge.
        bucket.sort_by_key(|&(b, _)| b);
        let mut i = 0;
        while i < bucket.len() {
            let b = bucket[i].0;
            row.clear();
            while i < bucket.len() && bucket[i].0 == b {
                row.push(bucket[i].1);
                i += 1;
            }
            edges.push([a as u32, b]);
            rows.push_row(&row);
        }
    }
}

/// The faces of `tets` with their slots, each face's nodes sorted.
fn tet_faces(tets: &TetSet) -> impl Iterator<Item = ([u32; 3], u32)> + '_ {
    tets.iter()
        .flat_map(|(slot, t)| TET_FACES.map(|f| (sorted3([t[f[0]], t[f[1]], t[f[2]]]), slot as u32)))
}

/// Unique faces (sorted nodes, lexicographic order) of the tets, with their one or two
/// tets (`INVALID` second for a boundary face; a third tet overwrites the second, which
/// the well-formedness check reports).
fn bucket_faces(
    node_count: usize,
    tets: &TetSet,
    faces: &mut Vec<[u32; 3]>,
    ft: &mut Vec<[u32; 2]>,
    sc: &mut Scratch,
) {
    let total = bucket_starts(node_count, tet_faces(tets).map(|(s, _)| s[0]), sc);
    let entries = &mut sc.face_entries;
    entries.clear();
    entries.resize(total, ([0; 2], 0));
    for (s, slot) in tet_faces(tets) {
        let k = &mut sc.fill[s[0] as usize];
        entries[*k as usize] = ([s[1], s[2]], slot);
        *k += 1;
    }
    faces.clear();
    ft.clear();
    let start = &sc.start;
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
}

/// Fills `rows` with, for every node, the ids of the sorted entries whose first node it
/// is (`firsts` ascending: each row is a contiguous range of ids).
fn index_sorted(node_count: usize, firsts: impl Iterator<Item = u32>, rows: &mut RowSet) {
    rows.clear();
    let mut row: Vec<u32> = Vec::with_capacity(16);
    let mut node = 0u32;
    for (id, a) in firsts.enumerate() {
        while node < a {
            rows.push_row(&row);
            row.clear();
            node += 1;
        }
        row.push(id as u32);
    }
    while (node as usize) < node_count {
        rows.push_row(&row);
        row.clear();
        node += 1;
    }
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
        let mut t = Self::default();
        t.rebuild(node_count, triangles, tets, springs, epoch);
        t
    }

    /// Derives the topology anew in place, reusing this one's buffers (same result as
    /// [`Self::build`]).
    pub fn rebuild(
        &mut self,
        node_count: usize,
        triangles: &TriangleSet,
        tets: Option<&TetSet>,
        springs: &SpringSet,
        epoch: u64,
    ) {
        self.rebuild_edges(node_count, triangles, tets);
        self.rebuild_faces(node_count, tets);
        self.sorted = true;
        self.boundary.clear();
        let ep = springs.endpoints();
        self.node_springs.refill(
            node_count,
            ep.iter()
                .enumerate()
                .flat_map(|(s, e)| [(e[0], s as u32), (e[1], s as u32)]),
            &mut self.scratch.fill,
        );
        self.epoch = epoch;
        self.node_count = node_count;
    }

    /// The edges and edge → element rows, from the tets of a volume or the triangles
    /// of a surface.
    fn rebuild_edges(&mut self, node_count: usize, triangles: &TriangleSet, tets: Option<&TetSet>) {
        // Linear-time build (a cut re-derives this after every re-mesh): bucket each
        // element edge by its smaller node (counting sort), then sort each small bucket by
        // (other node, slot). Buckets in node order give the edges in lexicographic order
        // and each edge's elements in ascending slot order, exactly as a global sort would.
        let sc = &mut self.scratch;
        match tets {
            Some(tets) => bucket_edges(
                node_count,
                tets.iter()
                    .flat_map(|(slot, t)| TET_EDGES.map(|e| (sorted2(t[e[0]], t[e[1]]), slot as u32))),
                &mut self.edges,
                &mut self.edge_elements,
                sc,
            ),
            None => bucket_edges(
                node_count,
                triangles
                    .iter()
                    .flat_map(|(slot, t)| TRI_EDGES.map(|e| (sorted2(t[e[0]], t[e[1]]), slot as u32))),
                &mut self.edges,
                &mut self.edge_elements,
                sc,
            ),
        }
    }

    /// A volume's faces with their tets and the per-node edge and face indices; none
    /// for a surface.
    fn rebuild_faces(&mut self, node_count: usize, tets: Option<&TetSet>) {
        let Some(tets) = tets else {
            self.faces = None;
            self.face_tets = None;
            self.edge_index = None;
            self.face_index = None;
            return;
        };
        let faces = self.faces.get_or_insert_with(Vec::new);
        let ft = self.face_tets.get_or_insert_with(Vec::new);
        bucket_faces(node_count, tets, faces, ft, &mut self.scratch);
        let ei = self.edge_index.get_or_insert_with(RowSet::default);
        index_sorted(node_count, self.edges.iter().map(|e| e[0]), ei);
        let fi = self.face_index.get_or_insert_with(RowSet::default);
        index_sorted(node_count, faces.iter().map(|f| f[0]), fi);
    }

    /// Patches a surface's topology after a re-mesh removed triangles `removed` (slot and
    /// the nodes it had) and inserted `inserted` (slot and nodes), instead of re-deriving
    /// it: edges and edge → elements are updated locally, the node → spring incidence is
    /// re-derived (linear). Volumes, and a patch that finds the tables inconsistent, fall
    /// back to [`Self::rebuild`]. The result equals a rebuild (tests compare them).
    pub fn patch_surface(
        &mut self,
        node_count: usize,
        triangles: &TriangleSet,
        springs: &SpringSet,
        removed: &[(usize, [u32; 3])],
        inserted: &[(usize, [u32; 3])],
        epoch: u64,
    ) {
        if self.faces.is_some() || !self.try_patch_edges(removed, inserted) {
            self.rebuild(node_count, triangles, None, springs, epoch);
            return;
        }
        if self.edge_elements.garbage > self.edge_elements.items.len() / 2 + 1024 {
            // Too much slack from moved rows: compact by re-deriving.
            self.rebuild(node_count, triangles, None, springs, epoch);
            return;
        }
        let ep = springs.endpoints();
        self.node_springs.refill(
            node_count,
            ep.iter()
                .enumerate()
                .flat_map(|(s, e)| [(e[0], s as u32), (e[1], s as u32)]),
            &mut self.scratch.fill,
        );
        self.epoch = epoch;
        self.node_count = node_count;
    }

    fn try_patch_edges(&mut self, removed: &[(usize, [u32; 3])], inserted: &[(usize, [u32; 3])]) -> bool {
        for &(slot, t) in removed {
            for e in TRI_EDGES {
                let key = sorted2(t[e[0]], t[e[1]]);
                let Ok(id) = self.edges.binary_search(&key) else {
                    return false;
                };
                if self.edge_elements.remove(id, slot as u32) == 0 {
                    self.edges.remove(id);
                    self.edge_elements.remove_row(id);
                }
            }
        }
        for &(slot, t) in inserted {
            for e in TRI_EDGES {
                let key = sorted2(t[e[0]], t[e[1]]);
                let id = match self.edges.binary_search(&key) {
                    Ok(id) => id,
                    Err(at) => {
                        self.edges.insert(at, key);
                        self.edge_elements.insert_row(at);
                        at
                    }
                };
                self.edge_elements.add(id, slot as u32);
            }
        }
        true
    }

    /// Epoch of the object when this topology was derived.
    #[inline]
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
    /// Unique edges, each `[a, b]` with `a < b`: sorted after a build; a volume patch
    /// appends new edges and moves the last edge into a removed one's place.
    #[inline]
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }
    /// The id of edge `{a, b}`, if it exists (binary search while sorted, else the
    /// node's row of the edge index).
    pub fn edge_id(&self, a: u32, b: u32) -> Option<usize> {
        let key = sorted2(a, b);
        match &self.edge_index {
            Some(ix) if !self.sorted => {
                if key[0] as usize >= ix.rows() {
                    return None;
                }
                ix.row(key[0] as usize)
                    .iter()
                    .map(|&id| id as usize)
                    .find(|&id| self.edges[id] == key)
            }
            _ => self.edges.binary_search(&key).ok(),
        }
    }
    /// Edge → element slots (triangles of a surface, tets of a volume).
    #[inline]
    pub fn edge_elements(&self) -> &RowSet {
        &self.edge_elements
    }
    /// Unique faces of a volume (sorted node ids; in lexicographic order after a build,
    /// patch order after a volume patch), `None` for a surface.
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
        let key = sorted3(f);
        let faces = self.faces.as_ref()?;
        match &self.face_index {
            Some(ix) if !self.sorted => {
                if key[0] as usize >= ix.rows() {
                    return None;
                }
                ix.row(key[0] as usize)
                    .iter()
                    .map(|&id| id as usize)
                    .find(|&id| faces[id] == key)
            }
            _ => faces.binary_search(&key).ok(),
        }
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

    /// Approximate heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.edges.capacity() * 8
            + (self.edge_elements.start.capacity() * 3 + self.edge_elements.items.capacity()) * 4
            + self.faces.as_ref().map_or(0, |f| f.capacity() * 12)
            + self.face_tets.as_ref().map_or(0, |f| f.capacity() * 8)
            + (self.node_springs.offsets.capacity() + self.node_springs.items.capacity()) * 4
            + [&self.edge_index, &self.face_index]
                .into_iter()
                .flatten()
                .map(|ix| (ix.start.capacity() * 3 + ix.items.capacity()) * 4)
                .sum::<usize>()
    }
}
