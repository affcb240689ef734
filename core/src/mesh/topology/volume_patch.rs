//! The local patch of a volume's topology and boundary after a re-mesh: only the edges,
//! faces and node → spring rows around the removed and inserted tets change, so a cut
//! costs what it touches, not what the mesh holds (the node → spring CSR, which the
//! force gather reads as one contiguous array, is the exception: it is re-packed with
//! one copy of its untouched runs).
//!
//! Edge and face ids stop being sorted once patched: a new edge or face is appended and
//! a removed one is replaced by the last (swap removal); per-node indices
//! (`edge_index`, `face_index`) find them. [`Topology::check_well_formed`] compares a
//! patched topology with a fresh build in canonical order.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use super::{RowSet, Topology, sorted2, sorted3};
use crate::ids::INVALID;
use crate::mesh::elements::{ElementFlags, TetSet, TriangleSet};
use crate::mesh::geometry::{TET_EDGES, TET_FACES};
use crate::mesh::springs::SpringSet;

/// A spring whose id a re-mesh changed: removed (`new == INVALID`), or moved from
/// `old` to `new` by a swap removal. Ids are those before and after the whole change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct SpringEdit {
    /// Id before the change.
    pub old: u32,
    /// Id after the change; `INVALID` when the spring was removed.
    pub new: u32,
    /// Its endpoints (unchanged by a move).
    pub ends: [u32; 2],
}

/// What one volume re-mesh changed, for [`Topology::patch_volume`].
#[derive(Clone, Copy, Debug, Default)]
pub struct VolumePatch<'a> {
    /// Tet slots removed, with the nodes they had.
    pub removed_tets: &'a [(usize, [u32; 4])],
    /// Tet slots inserted, with their nodes (a slot may also be in `removed_tets`).
    pub inserted_tets: &'a [(usize, [u32; 4])],
    /// Springs removed or moved.
    pub spring_edits: &'a [SpringEdit],
    /// Springs from this id on were added by the change.
    pub first_added_spring: u32,
}

impl VolumePatch<'_> {
    /// The faces (sorted nodes) of the removed and inserted tets: where the boundary
    /// can have changed. Sorted, no repeats.
    pub fn touched_faces(&self) -> Vec<[u32; 3]> {
        let mut out: Vec<[u32; 3]> = self
            .removed_tets
            .iter()
            .chain(self.inserted_tets)
            .flat_map(|(_, t)| TET_FACES.map(|f| sorted3([t[f[0]], t[f[1]], t[f[2]]])))
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// The boundary triangles a [`Topology::patch_boundary`] removed and inserted.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BoundaryChange {
    /// Triangle slots removed.
    pub removed: Vec<usize>,
    /// Triangle slots inserted (a slot may also be in `removed`, reused).
    pub inserted: Vec<usize>,
}

/// Multiplicative hash of small integer keys (FxHash's constant); the tables it serves
/// are keyed by node ids, which need no protection against chosen collisions.
#[derive(Clone, Copy, Default)]
pub(super) struct IdHasher(u64);

impl Hasher for IdHasher {
    fn write(&mut self, bytes: &[u8]) {
        for c in bytes.chunks(4) {
            let mut w = [0u8; 4];
            w[..c.len()].copy_from_slice(c);
            self.write_u32(u32::from_le_bytes(w));
        }
    }
    #[inline]
    fn write_u32(&mut self, x: u32) {
        self.0 = (self.0.rotate_left(5) ^ x as u64).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
    #[inline]
    fn write_usize(&mut self, x: usize) {
        self.write_u32(x as u32);
    }
    #[inline]
    fn finish(&self) -> u64 {
        self.0.rotate_left(26)
    }
}

type IdMap<K, V> = HashMap<K, V, BuildHasherDefault<IdHasher>>;

/// Sorted boundary triangle → its slot in the object's triangle set: a cache built on
/// the first boundary patch and cleared by every rebuild. Never part of a topology's
/// value: any two compare equal.
#[derive(Clone, Debug, Default)]
pub(super) struct BoundaryIndex(Option<IdMap<[u32; 3], u32>>);

impl PartialEq for BoundaryIndex {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl BoundaryIndex {
    pub(super) fn clear(&mut self) {
        self.0 = None;
    }
    fn get_or_build(&mut self, triangles: &TriangleSet) -> &mut IdMap<[u32; 3], u32> {
        self.0.get_or_insert_with(|| {
            let mut m = IdMap::default();
            m.reserve(triangles.len());
            for (s, t) in triangles.iter() {
                m.insert(sorted3(t), s as u32);
            }
            m
        })
    }
}

/// A touched face (sorted), its boundary triangle's slot before, and its outward triangle
/// after (if it is a boundary face then).
type FacePlan = ([u32; 3], Option<usize>, Option<[u32; 3]>);

/// The face `f` (sorted) of `tet` in the tet's local orientation (outward).
fn oriented_face(tet: [u32; 4], f: [u32; 3]) -> Option<[u32; 3]> {
    TET_FACES
        .iter()
        .map(|lf| [tet[lf[0]], tet[lf[1]], tet[lf[2]]])
        .find(|tri| sorted3(*tri) == f)
}

/// Whether `a` and `b` are the same triangle up to rotation (same orientation).
fn same_rotation(a: [u32; 3], b: [u32; 3]) -> bool {
    (0..3).any(|r| (0..3).all(|k| a[k] == b[(k + r) % 3]))
}

impl Topology {
    /// Clears the boundary cache (the triangles were replaced).
    pub(crate) fn forget_boundary(&mut self) {
        self.boundary.clear();
    }

    /// Patches a volume's topology after a re-mesh instead of re-deriving it: the
    /// edges, edge → tets, faces and face → tets of the removed and inserted tets are
    /// updated locally, and the node → spring rows of the springs' endpoints are
    /// rebuilt (the CSR is re-packed by copying its untouched runs). `tets` and
    /// `springs` are the sets after the change. A surface, or a patch that finds the
    /// tables inconsistent, falls back to [`Self::rebuild`]. The result equals a rebuild
    /// in canonical order ([`Self::check_well_formed`] compares them).
    pub fn patch_volume(
        &mut self,
        node_count: usize,
        tets: &TetSet,
        springs: &SpringSet,
        patch: &VolumePatch<'_>,
        epoch: u64,
    ) {
        if !self.try_patch_volume(node_count, patch) {
            self.rebuild(node_count, &TriangleSet::new(), Some(tets), springs, epoch);
            return;
        }
        self.patch_node_springs(node_count, springs, patch);
        for ix in [&mut self.edge_elements]
            .into_iter()
            .chain(self.edge_index.as_mut())
            .chain(self.face_index.as_mut())
        {
            if ix.wants_compaction() {
                ix.compact();
            }
        }
        self.epoch = epoch;
        self.node_count = node_count;
    }

    fn try_patch_volume(&mut self, node_count: usize, patch: &VolumePatch<'_>) -> bool {
        if self.faces.is_none() || self.edge_index.is_none() || self.face_index.is_none() {
            return false;
        }
        if node_count < self.node_count {
            return false;
        }
        self.sorted = false;
        for ix in [self.edge_index.as_mut(), self.face_index.as_mut()]
            .into_iter()
            .flatten()
        {
            while ix.rows() < node_count {
                ix.push_row(&[]);
            }
        }
        patch
            .removed_tets
            .iter()
            .all(|&(slot, t)| self.unlink_tet(slot, t))
            && patch
                .inserted_tets
                .iter()
                .all(|&(slot, t)| self.link_tet(slot, t, node_count))
    }

    /// Takes removed tet `t` (slot `slot`) out of its edges' rows and faces' pairs,
    /// dropping the edges and faces no tet uses any more; false where an edge or face
    /// is missing or the face does not list the tet.
    fn unlink_tet(&mut self, slot: usize, t: [u32; 4]) -> bool {
        for e in TET_EDGES {
            let Some(id) = self.edge_id(t[e[0]], t[e[1]]) else {
                return false;
            };
            if self.edge_elements.remove(id, slot as u32) == 0 {
                self.remove_edge(id);
            }
        }
        for f in TET_FACES {
            let Some(id) = self.face_id([t[f[0]], t[f[1]], t[f[2]]]) else {
                return false;
            };
            let ft = &mut self.face_tets.as_mut().expect("a volume")[id];
            if ft[0] == slot as u32 {
                *ft = [ft[1], INVALID];
            } else if ft[1] == slot as u32 {
                ft[1] = INVALID;
            } else {
                return false;
            }
            if ft[0] == INVALID {
                self.remove_face(id);
            }
        }
        true
    }

    /// Adds inserted tet `t` (slot `slot`) to its edges' rows and faces' pairs, adding
    /// the edges and faces that are new; false where a node is not below `node_count`.
    fn link_tet(&mut self, slot: usize, t: [u32; 4], node_count: usize) -> bool {
        for e in TET_EDGES {
            let (a, b) = (t[e[0]], t[e[1]]);
            if a as usize >= node_count || b as usize >= node_count {
                return false;
            }
            let id = match self.edge_id(a, b) {
                Some(id) => id,
                None => self.push_edge(sorted2(a, b)),
            };
            self.edge_elements.add(id, slot as u32);
        }
        for f in TET_FACES {
            let key = sorted3([t[f[0]], t[f[1]], t[f[2]]]);
            match self.face_id(key) {
                Some(id) => {
                    // A third tet overwrites the second, as a build does (the check
                    // reports the non-manifold face).
                    let ft = &mut self.face_tets.as_mut().expect("a volume")[id];
                    ft[1] = slot as u32;
                }
                None => self.push_face(key, slot as u32),
            }
        }
        true
    }

    fn push_edge(&mut self, key: [u32; 2]) -> usize {
        let id = self.edges.len();
        self.edges.push(key);
        self.edge_elements.push_row(&[]);
        self.edge_index
            .as_mut()
            .expect("a volume")
            .add(key[0] as usize, id as u32);
        id
    }

    fn remove_edge(&mut self, id: usize) {
        let last = self.edges.len() - 1;
        let ix = self.edge_index.as_mut().expect("a volume");
        ix.remove(self.edges[id][0] as usize, id as u32);
        if id != last {
            let moved = self.edges[last][0] as usize;
            ix.remove(moved, last as u32);
            ix.add(moved, id as u32);
        }
        self.edges.swap_remove(id);
        self.edge_elements.swap_remove_row(id);
    }

    fn push_face(&mut self, key: [u32; 3], tet: u32) {
        let faces = self.faces.as_mut().expect("a volume");
        let id = faces.len();
        faces.push(key);
        self.face_tets.as_mut().expect("a volume").push([tet, INVALID]);
        self.face_index
            .as_mut()
            .expect("a volume")
            .add(key[0] as usize, id as u32);
    }

    fn remove_face(&mut self, id: usize) {
        let faces = self.faces.as_mut().expect("a volume");
        let last = faces.len() - 1;
        let ix = self.face_index.as_mut().expect("a volume");
        ix.remove(faces[id][0] as usize, id as u32);
        if id != last {
            let moved = faces[last][0] as usize;
            ix.remove(moved, last as u32);
            ix.add(moved, id as u32);
        }
        faces.swap_remove(id);
        self.face_tets.as_mut().expect("a volume").swap_remove(id);
    }

    /// Rebuilds the node → spring rows of every endpoint of an edited or added spring
    /// and re-packs the CSR around them.
    fn patch_node_springs(&mut self, node_count: usize, springs: &SpringSet, patch: &VolumePatch<'_>) {
        let ep = springs.endpoints();
        let first_added = (patch.first_added_spring as usize).min(ep.len());
        // (row, spring) of the added springs, by row.
        let mut added: Vec<(u32, u32)> = (first_added..ep.len())
            .flat_map(|s| [(ep[s][0], s as u32), (ep[s][1], s as u32)])
            .collect();
        added.sort_unstable();
        let mut dirty: Vec<u32> = patch
            .spring_edits
            .iter()
            .flat_map(|e| e.ends)
            .chain(added.iter().map(|a| a.0))
            .collect();
        dirty.sort_unstable();
        dirty.dedup();
        let (lens, items) = self.node_springs.rebuilt_rows(&dirty, &added, patch);
        let sc = &mut self.scratch;
        self.node_springs.patch_rows(
            node_count,
            &dirty,
            &lens,
            &items,
            &mut sc.spare_offsets,
            &mut sc.spare_items,
        );
    }

    /// Updates a volume's boundary triangles after [`Self::patch_volume`]: each face in
    /// `touched` (sorted nodes; [`VolumePatch::touched_faces`]) that is now a boundary
    /// face (one tet) gets a triangle, oriented outward, and one that is not loses its
    /// triangle. A new triangle, and a kept one on a face for which `cut_flags` answers,
    /// take those flags; other kept triangles keep theirs. Returns the slots removed and
    /// inserted, or `None` when `triangles` was not this volume's boundary (nothing is
    /// changed then: re-derive it with `DeformableObject::rebuild_boundary`).
    pub fn patch_boundary(
        &mut self,
        tets: &TetSet,
        triangles: &mut TriangleSet,
        touched: &[[u32; 3]],
        cut_flags: impl Fn([u32; 3]) -> Option<ElementFlags>,
    ) -> Option<BoundaryChange> {
        // Plan first, so a stale cache changes nothing.
        let plan = self.plan_boundary(tets, triangles, touched)?;
        let index = self.boundary.get_or_build(triangles);
        let mut change = BoundaryChange::default();
        for (f, before, after) in plan {
            match (before, after) {
                (Some(s), Some(tri)) => {
                    if !same_rotation(triangles.get(s), tri) {
                        triangles.replace(s, tri);
                    }
                    if let Some(fl) = cut_flags(f) {
                        triangles.set_flags(s, fl);
                    }
                }
                (Some(s), None) => {
                    triangles.remove(s);
                    index.remove(&f);
                    change.removed.push(s);
                }
                (None, Some(tri)) => {
                    let s = triangles.insert(tri, cut_flags(f).unwrap_or(ElementFlags::NONE));
                    index.insert(f, s as u32);
                    change.inserted.push(s);
                }
                (None, None) => {}
            }
        }
        Some(change)
    }

    /// The plan of [`Self::patch_boundary`]: per touched face, its boundary triangle's
    /// slot now and its outward triangle after. `None` (and the boundary index cleared
    /// where it was stale) when this is not a volume or `triangles` is not its boundary.
    fn plan_boundary(
        &mut self,
        tets: &TetSet,
        triangles: &TriangleSet,
        touched: &[[u32; 3]],
    ) -> Option<Vec<FacePlan>> {
        let mut plan: Vec<FacePlan> = Vec::with_capacity(touched.len());
        let after = self.boundary_after(tets, touched)?;
        let index = self.boundary.get_or_build(triangles);
        for (&f, after) in touched.iter().zip(after) {
            let before = index.get(&f).map(|&s| s as usize);
            if let Some(s) = before
                && (!triangles.is_alive(s) || sorted3(triangles.get(s)) != f)
            {
                self.boundary.clear();
                return None;
            }
            plan.push((f, before, after));
        }
        Some(plan)
    }

    /// Per touched face, its outward triangle where it is a boundary face (one tet) of
    /// the patched volume; `None` for a topology without faces.
    fn boundary_after(&self, tets: &TetSet, touched: &[[u32; 3]]) -> Option<Vec<Option<[u32; 3]>>> {
        let (Some(ft), true) = (self.face_tets.as_ref(), self.faces.is_some()) else {
            return None;
        };
        let ft: &[[u32; 2]] = ft;
        let after = touched
            .iter()
            .map(|&f| {
                let id = self.face_id(f)?;
                let p = ft[id];
                (p[1] == INVALID).then_some(p[0])
            })
            .map(|t| t.map(|t| tets.get(t as usize)))
            .zip(touched)
            .map(|(tet, &f)| tet.and_then(|tet| oriented_face(tet, f)))
            .collect();
        Some(after)
    }

    /// Whether the per-node edge and face indices list every id exactly once, under
    /// its entry's smallest node (always true without indices).
    pub(super) fn indices_consistent(&self) -> bool {
        fn check(ix: &RowSet, firsts: &[u32]) -> bool {
            let mut seen = vec![false; firsts.len()];
            let mut count = 0;
            for n in 0..ix.rows() {
                for &id in ix.row(n) {
                    let id = id as usize;
                    if id >= firsts.len() || firsts[id] as usize != n || seen[id] {
                        return false;
                    }
                    seen[id] = true;
                    count += 1;
                }
            }
            count == firsts.len()
        }
        let edges: Vec<u32> = self.edges.iter().map(|e| e[0]).collect();
        let ok_e = self.edge_index.as_ref().is_none_or(|ix| check(ix, &edges));
        let ok_f = match (&self.face_index, &self.faces) {
            (Some(ix), Some(f)) => check(ix, &f.iter().map(|f| f[0]).collect::<Vec<_>>()),
            _ => true,
        };
        ok_e && ok_f
    }
}

impl super::Csr {
    /// The new rows `dirty` (ascending) of a node → spring CSR: per row, its springs
    /// renumbered by the patch's spring edits (dropped where removed), then its `added`
    /// springs (`(row, spring)`, by row), sorted. Returns the row lengths and items.
    fn rebuilt_rows(
        &self,
        dirty: &[u32],
        added: &[(u32, u32)],
        patch: &VolumePatch<'_>,
    ) -> (Vec<u32>, Vec<u32>) {
        let map: IdMap<u32, u32> = patch.spring_edits.iter().map(|e| (e.old, e.new)).collect();
        let mut lens = Vec::with_capacity(dirty.len());
        let mut items = Vec::with_capacity(dirty.len() * 8);
        let mut k = 0;
        for &n in dirty {
            let at = items.len();
            if (n as usize) < self.rows() {
                for &s in self.row(n as usize) {
                    match map.get(&s) {
                        Some(&new) if new == INVALID => {}
                        Some(&new) => items.push(new),
                        None => items.push(s),
                    }
                }
            }
            while k < added.len() && added[k].0 < n {
                k += 1;
            }
            while k < added.len() && added[k].0 == n {
                items.push(added[k].1);
                k += 1;
            }
            items[at..].sort_unstable();
            lens.push((items.len() - at) as u32);
        }
        (lens, items)
    }

    /// Replaces rows `dirty` (ascending) with `items` (`lens[i]` items for `dirty[i]`)
    /// and grows to `rows` rows (new rows empty unless dirty), copying the untouched
    /// runs of items once; `offsets`/`items` scratch buffers are swapped in.
    pub(super) fn patch_rows(
        &mut self,
        rows: usize,
        dirty: &[u32],
        lens: &[u32],
        new_items: &[u32],
        spare_offsets: &mut Vec<u32>,
        spare_items: &mut Vec<u32>,
    ) {
        let old_rows = self.rows();
        let old_start = |r: usize| self.offsets.get(r.min(old_rows)).copied().unwrap_or(0) as usize;
        let (no, ni) = (spare_offsets, spare_items);
        no.clear();
        ni.clear();
        no.reserve(rows + 1);
        ni.reserve(self.items.len() + new_items.len());
        no.push(0);
        let (mut r, mut j, mut k) = (0usize, 0usize, 0usize);
        while r < rows {
            if j < dirty.len() && dirty[j] as usize == r {
                let l = lens[j] as usize;
                ni.extend_from_slice(&new_items[k..k + l]);
                k += l;
                j += 1;
                r += 1;
                no.push(ni.len() as u32);
            } else {
                let next = if j < dirty.len() {
                    (dirty[j] as usize).min(rows)
                } else {
                    rows
                };
                let (a, b) = (old_start(r), old_start(next));
                let base = ni.len();
                ni.extend_from_slice(&self.items[a..b]);
                for x in r + 1..=next {
                    no.push((old_start(x) - a + base) as u32);
                }
                r = next;
            }
        }
        std::mem::swap(&mut self.offsets, no);
        std::mem::swap(&mut self.items, ni);
    }
}
