//! The object update of one volume cutter step, as one transaction: every re-mesh of the
//! step is planned on an overlay of the tet set (edge bisections of every tet of each
//! split edge's ring, cut faces, node duplications, springs, masses), the plan is
//! validated, then applied at once; a rejected plan leaves the object and the cutter
//! state exactly as before.
//!
//! # The split rule
//! Each cut edge is split by bisecting every live tet that holds it (`(a,b,c,d)` →
//! `(m,b,c,d)`, `(a,m,c,d)`), edges taken in decreasing `(max id, min id)` order. A tet
//! halved this way is always positive, its halves cover it exactly, and neighbours are
//! split together, so the mesh stays conforming with no Steiner point and no
//! intersection test. On a face with two split edges this order puts the quad's
//! diagonal through its smallest-id corner (Dompierre et al.'s rule), from global ids
//! only, so both tets sharing the face agree.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};

use glam::Vec3;

use crate::cut::mass::redistribute;
use crate::cut::springs::spring_between;
use crate::cut::volume::record::{EdgeSplit, TetGroup, VolumeCutState, VolumeKey};
use crate::cut::volume::tet_cases::{PartialKind, TetCase, edge_index};
use crate::ids::{INVALID, NodeId, SpringId};
use crate::mesh::elements::ElementFlags;
use crate::mesh::geometry::{TET_EDGES, TET_FACES, tet_volume_f64};
use crate::mesh::nodes::{NodeFlags, NodeInit};
use crate::mesh::object::DeformableObject;
use crate::mesh::springs::SpringSet;
use crate::mesh::topology::{BoundaryChange, SpringEdit, VolumePatch};
use crate::mesh::union_find::UnionFind;

/// Why a volume step's re-meshes were not applied; the object is unchanged.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum VolumeCutError {
    /// The object has no tets.
    #[error("the object is not a volume")]
    NotAVolume,
    /// A planned tet is degenerate, inverted or repeats a node.
    #[error("{key:?}: planned tet {nodes:?} is degenerate (rest volume {volume:e})")]
    DegenerateTet {
        /// The record being re-meshed (or the last one) when it was found.
        key: VolumeKey,
        /// The tet's nodes.
        nodes: [u32; 4],
        /// Its rest volume.
        volume: f64,
    },
    /// The masses could not be redistributed (zero or non-finite volume).
    #[error("mass redistribution failed (zero or non-finite dual volume)")]
    Mass,
    /// A failure injected by a test, after planning and before applying.
    #[error("injected failure")]
    Injected,
}

/// A tet of the plan: an existing slot or an inserted one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum TetRef {
    Slot(usize),
    New(usize),
}

#[derive(Clone, Copy, Debug)]
enum Source {
    Lerp {
        a: u32,
        b: u32,
        t: f32,
    },
    Copy(u32),
    /// A weighted combination of up to four nodes (weights summing to 1; unused ones 0):
    /// face nodes (of the sub-triangle they split) and cone centres (of the corners).
    Combo {
        n: [u32; 4],
        w: [f32; 4],
    },
}

#[derive(Clone, Copy, Debug)]
struct NewNode {
    source: Source,
    rest: Vec3,
}

#[derive(Clone, Debug)]
struct NewTet {
    nodes: [u32; 4],
    flags: ElementFlags,
    group: Option<u32>,
    alive: bool,
}

/// What one applied step changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VolumeRemeshOutcome {
    /// Tet slots removed.
    pub removed_tets: Vec<usize>,
    /// Tet slots inserted (a slot may also be in `removed_tets`, reused).
    pub inserted_tets: Vec<usize>,
    /// Nodes created.
    pub nodes_created: usize,
    /// Nodes duplicated where the cut opened.
    pub nodes_duplicated: usize,
    /// Original tets re-meshed permanently (complete cases).
    pub tets_cut: usize,
    /// Permanent tets those re-meshes left.
    pub tets_created: usize,
    /// Temporary pieces created (the rings of split edges).
    pub temporary_created: usize,
    /// Record transfers: a plain tet slot whose record now belongs to a group.
    pub transfers: Vec<(usize, u32)>,
    /// Boundary triangles removed and inserted by the local patch; `None` when the
    /// boundary was re-derived whole (every triangle slot may have changed).
    pub boundary: Option<BoundaryChange>,
}

/// A group as planned: corners and pieces; `None` once dissolved.
type PlannedGroup = Option<([u32; 4], Vec<TetRef>)>;

/// The plan of one step: an overlay of the object's tets.
pub(crate) struct VolumePlan<'a> {
    obj: &'a DeformableObject,
    pub(crate) state: VolumeCutState,
    base: u32,
    new_nodes: Vec<NewNode>,
    removed: HashSet<usize>,
    removed_order: Vec<usize>,
    new_tets: Vec<NewTet>,
    new_by_node: HashMap<u32, Vec<usize>>,
    /// Groups as planned: id → (corners, pieces); `None` = dissolved.
    groups: HashMap<u32, PlannedGroup>,
    transfers: HashMap<usize, u32>,
    candidates: BTreeSet<u32>,
    tets_cut: usize,
    tets_created: usize,
    temporary_created: usize,
    snap: f32,
    snap_to_vertex: bool,
    last_key: VolumeKey,
    /// Cone re-meshes that fell back (loop not on the faces, or a sliver).
    pub(crate) cone_fallbacks: usize,
    /// Partial cones opened by the blade boundary's face points (`remesh_with_ends`).
    pub(crate) end_openings: usize,
    /// Face points snapped onto a sub-triangle edge or node (`snap_face_point`).
    pub(crate) snapped_face_points: usize,
    /// Whether face points near a sub-triangle edge snap onto it (else: no face node).
    pub(crate) snap_face_points: bool,
    /// Partial re-meshes by family, number of face points and outcome.
    pub(crate) partial_outcomes: BTreeMap<(PartialKind, u8, PartialOpening), usize>,
    /// Test hook: cone only partial tets with two face points (the rule before).
    #[cfg(test)]
    pub(crate) two_face_points_only: bool,
}

/// What the re-mesh of a partial tet (the crack front ends inside it) did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PartialOpening {
    /// Re-meshed as a cone: the cut opens up to the front inside the tet.
    Opened,
    /// The recorded points span no part of the cut inside the tet (one edge node and at
    /// most one face point, or two edge nodes and no face point: all on one face): the
    /// cut edges are split, nothing opens.
    NothingToOpen,
    /// A cone was possible in principle but fell back to the edge splits (the points do
    /// not form one path along the faces, or a cone tet would be flat).
    FellBack,
}

const TEMP_FLAGS: ElementFlags = ElementFlags::TEMPORARY.union(ElementFlags::CUT_CREATED);

impl<'a> VolumePlan<'a> {
    /// An empty plan over `obj` (a volume) with a copy of the cutter state. A crossing
    /// within `snap` (a fraction of the edge) of an edge end snaps to that vertex when
    /// `snap_to_vertex`, else is clamped `snap` away from it (never below [`MIN_T`]).
    pub(crate) fn new(
        obj: &'a DeformableObject,
        state: &VolumeCutState,
        snap: f32,
        snap_to_vertex: bool,
    ) -> Self {
        Self {
            obj,
            state: state.clone(),
            base: obj.nodes().len() as u32,
            new_nodes: Vec::new(),
            removed: HashSet::new(),
            removed_order: Vec::new(),
            new_tets: Vec::new(),
            new_by_node: HashMap::new(),
            groups: HashMap::new(),
            transfers: HashMap::new(),
            candidates: BTreeSet::new(),
            tets_cut: 0,
            tets_created: 0,
            temporary_created: 0,
            snap: snap.clamp(MIN_T, 0.45),
            snap_to_vertex: snap_to_vertex && snap > MIN_T,
            last_key: VolumeKey::Tet(0),
            cone_fallbacks: 0,
            end_openings: 0,
            snapped_face_points: 0,
            snap_face_points: false,
            partial_outcomes: BTreeMap::new(),
            #[cfg(test)]
            two_face_points_only: false,
        }
    }

    fn tets(&self) -> &'a crate::mesh::TetSet {
        self.obj.tets().expect("a volume")
    }

    fn rest(&self, n: u32) -> Vec3 {
        if n < self.base {
            self.obj.nodes().rest_positions()[n as usize]
        } else {
            self.new_nodes[(n - self.base) as usize].rest
        }
    }

    fn nodes_of(&self, r: TetRef) -> [u32; 4] {
        match r {
            TetRef::Slot(s) => self.tets().get(s),
            TetRef::New(i) => self.new_tets[i].nodes,
        }
    }

    fn alive(&self, r: TetRef) -> bool {
        match r {
            TetRef::Slot(s) => self.tets().is_alive(s) && !self.removed.contains(&s),
            TetRef::New(i) => self.new_tets[i].alive,
        }
    }

    fn group_of(&self, r: TetRef) -> Option<u32> {
        match r {
            TetRef::Slot(s) => {
                let g = *self.state.piece_group.get(&s)?;
                match self.groups.get(&g) {
                    Some(None) => None,
                    _ => Some(g),
                }
            }
            TetRef::New(i) => self.new_tets[i].group,
        }
    }

    fn flags_of(&self, r: TetRef) -> ElementFlags {
        match r {
            TetRef::Slot(s) => self.tets().flags(s),
            TetRef::New(i) => self.new_tets[i].flags,
        }
    }

    /// The pre-existing tets around `p` (through its springs: every tet edge has one).
    fn old_tets_with_node(&self, p: u32, out: &mut Vec<TetRef>) {
        if p >= self.base {
            return;
        }
        let topo = self.obj.topology();
        let ep = self.obj.springs().endpoints();
        for &s in topo.node_springs().row(p as usize) {
            let e = ep[s as usize];
            let q = if e[0] == p { e[1] } else { e[0] };
            if let Some(id) = topo.edge_id(p, q) {
                for &t in topo.edge_elements().row(id) {
                    out.push(TetRef::Slot(t as usize));
                }
            }
        }
    }

    /// Live tets of the plan holding node `p`, deterministic order.
    fn tets_with_node(&self, p: u32) -> Vec<TetRef> {
        let mut out = Vec::new();
        self.old_tets_with_node(p, &mut out);
        if let Some(v) = self.new_by_node.get(&p) {
            out.extend(v.iter().map(|&i| TetRef::New(i)));
        }
        out.sort_unstable();
        out.dedup();
        out.retain(|&r| self.alive(r) && self.nodes_of(r).contains(&p));
        out
    }

    fn tets_with_edge(&self, a: u32, b: u32) -> Vec<TetRef> {
        let mut out = Vec::new();
        if a < self.base && b < self.base {
            let topo = self.obj.topology();
            if let Some(id) = topo.edge_id(a, b) {
                out.extend(
                    topo.edge_elements()
                        .row(id)
                        .iter()
                        .map(|&t| TetRef::Slot(t as usize)),
                );
            }
        }
        if let Some(v) = self.new_by_node.get(&a) {
            out.extend(v.iter().map(|&i| TetRef::New(i)));
        }
        out.sort_unstable();
        out.dedup();
        out.retain(|&r| {
            let n = self.nodes_of(r);
            self.alive(r) && n.contains(&a) && n.contains(&b)
        });
        out
    }

    fn remove(&mut self, r: TetRef) {
        match r {
            TetRef::Slot(s) => {
                if self.removed.insert(s) {
                    self.removed_order.push(s);
                }
            }
            TetRef::New(i) => self.new_tets[i].alive = false,
        }
        if let Some(g) = self.group_of(r) {
            self.touch_group(g);
            if let Some(Some((_, p))) = self.groups.get_mut(&g) {
                p.retain(|&x| x != r);
            }
        }
    }

    fn insert(&mut self, nodes: [u32; 4], flags: ElementFlags, group: Option<u32>) -> TetRef {
        let i = self.new_tets.len();
        self.new_tets.push(NewTet {
            nodes,
            flags,
            group,
            alive: true,
        });
        for &n in &nodes {
            self.new_by_node.entry(n).or_default().push(i);
        }
        let r = TetRef::New(i);
        if let Some(g) = group {
            self.touch_group(g);
            if let Some(Some((_, p))) = self.groups.get_mut(&g) {
                p.push(r);
            }
        }
        r
    }

    /// Copies group `g` from the state into the plan on first touch.
    fn touch_group(&mut self, g: u32) {
        if self.groups.contains_key(&g) {
            return;
        }
        let entry = self
            .state
            .groups
            .get(&g)
            .map(|grp| (grp.corners, grp.pieces.iter().map(|&s| TetRef::Slot(s)).collect()));
        self.groups.insert(g, entry);
    }

    fn new_node(&mut self, source: Source) -> u32 {
        let rest = match source {
            Source::Lerp { a, b, t } => self.rest(a).lerp(self.rest(b), t),
            Source::Copy(p) => self.rest(p),
            Source::Combo { n, w } => (0..4).map(|k| self.rest(n[k]) * w[k]).sum(),
        };
        self.new_nodes.push(NewNode { source, rest });
        self.base + self.new_nodes.len() as u32 - 1
    }

    /// The node on original edge `(a, b)` at parameter `t` from `a`: the existing split
    /// node, or a new one with every tet of the edge's ring bisected.
    fn split_edge(&mut self, a: u32, b: u32, t: f32) -> u32 {
        let e = if a < b { [a, b] } else { [b, a] };
        if let Some(s) = self.state.splits.get(&e) {
            return s.node;
        }
        let t = t.clamp(self.snap, 1.0 - self.snap);
        let te = if a < b { t } else { 1.0 - t };
        let m = self.new_node(Source::Lerp {
            a: e[0],
            b: e[1],
            t: te,
        });
        self.state.splits.insert(e, EdgeSplit { node: m, t: te });
        self.state.split_of.insert(m, (e, te));
        for r in self.tets_with_edge(a, b) {
            let n = self.nodes_of(r);
            let group = self.ensure_group(r);
            self.remove(r);
            for x in [e[0], e[1]] {
                let child = n.map(|v| if v == x { m } else { v });
                self.insert(child, TEMP_FLAGS, Some(group));
                self.temporary_created += 1;
            }
        }
        m
    }

    /// The group of `r`; a plain tet becomes the original of a new group.
    fn ensure_group(&mut self, r: TetRef) -> u32 {
        if let Some(g) = self.group_of(r) {
            return g;
        }
        let n = self.nodes_of(r);
        let g = self.state.next_group;
        self.state.next_group += 1;
        self.groups.insert(g, Some((n, vec![r])));
        match r {
            TetRef::Slot(s) => {
                self.state.piece_group.insert(s, g);
                self.transfers.insert(s, g);
            }
            TetRef::New(i) => self.new_tets[i].group = Some(g),
        }
        g
    }

    /// The corners of a record's original, following transfers within this plan.
    fn resolve(&self, key: VolumeKey) -> Option<(VolumeKey, [u32; 4])> {
        match key {
            VolumeKey::Tet(s) => match self.transfers.get(&s) {
                Some(&g) => self.resolve(VolumeKey::Group(g)),
                None => {
                    let r = TetRef::Slot(s);
                    (self.alive(r) && self.group_of(r).is_none()).then(|| (key, self.nodes_of(r)))
                }
            },
            VolumeKey::Group(g) => match self.groups.get(&g) {
                Some(Some((c, _))) => Some((key, *c)),
                Some(None) => None,
                None => self.state.groups.get(&g).map(|grp| (key, grp.corners)),
            },
        }
    }

    /// Plans the re-mesh of one record: its cut edges split; for a complete case the
    /// cut faces are marked, the original becomes permanent and its cut nodes are
    /// candidates for duplication. `false` when the original no longer exists. (The cutter
    /// calls [`Self::remesh_with_ends`]; the case tests call this.)
    #[cfg(test)]
    pub(crate) fn remesh(&mut self, key: VolumeKey, case: TetCase, edges: &[(usize, f32)]) -> bool {
        self.remesh_with_faces(key, case, edges, &[])
    }

    /// [`Self::remesh`] with the points where the active edge last pierced the
    /// original's faces (local face, barycentric in `TET_FACES` order). A partial case
    /// with two of them, or any case of an original already holding face nodes or a
    /// cone centre, is re-meshed as a cone (see [`Self::cone_cut`]): the face points
    /// become nodes on their faces and the cut opens up to the blade.
    #[cfg(test)]
    pub(crate) fn remesh_with_faces(
        &mut self,
        key: VolumeKey,
        case: TetCase,
        edges: &[(usize, f32)],
        faces: &[(usize, Vec3)],
    ) -> bool {
        self.remesh_with_ends(key, case, edges, faces, &[])
    }

    /// Plans the re-mesh of one record as `remesh` does (its cut edges split; for a
    /// complete case the cut faces marked, the original permanent, its cut nodes candidates
    /// for duplication; `false` when the original no longer exists), given the points where
    /// the active edge last pierced the original's faces (`faces`: local face, barycentric
    /// in `TET_FACES` order; a partial case with two of them, or any case of an original
    /// already holding face nodes or a cone centre, is re-meshed as a cone, see
    /// [`Self::cone_cut`]) and the points where the blade's boundary (its end nodes' paths,
    /// or its position at t−1 when it started cutting) crossed faces that hold no point in
    /// `faces` (`TetRecord::ends`). A partial case whose `faces` span nothing inside the
    /// original (all its points on one face) is coned with them added: the cut surface
    /// there is the swept quad clipped to the tet, bounded by the blade end's path, so
    /// those points close the front inside.
    pub(crate) fn remesh_with_ends(
        &mut self,
        key: VolumeKey,
        case: TetCase,
        edges: &[(usize, f32)],
        faces: &[(usize, Vec3)],
        ends: &[(usize, Vec3)],
    ) -> bool {
        let Some((key, corners)) = self.resolve(key) else {
            return false;
        };
        self.last_key = key;
        let mut cut_nodes = Vec::new();
        let mut edge_nodes: [Option<u32>; 6] = [None; 6];
        // Decreasing (max, min) id order: the quad diagonal through the smallest id.
        let mut order: Vec<(usize, f32)> = edges.to_vec();
        let ekey = |k: usize| {
            let (a, b) = (corners[TET_EDGES[k][0]], corners[TET_EDGES[k][1]]);
            (a.max(b), a.min(b))
        };
        order.sort_by_key(|x| std::cmp::Reverse(ekey(x.0)));
        for &(k, t) in &order {
            let (a, b) = (corners[TET_EDGES[k][0]], corners[TET_EDGES[k][1]]);
            let node = match self.snapped_vertex(a, b, t) {
                Some(v) => v,
                None => self.split_edge(a, b, t),
            };
            cut_nodes.push(node);
            edge_nodes[k] = Some(node);
        }
        let (key, corners) = self.resolve(key).unwrap_or((key, corners));
        let group = match key {
            VolumeKey::Group(g) => Some(g),
            VolumeKey::Tet(s) => self.transfers.get(&s).copied(),
        };
        let has_face_nodes = TET_FACES.iter().any(|f| {
            self.state
                .face_nodes
                .contains_key(&sorted3(f.map(|i| corners[i])))
        });
        let has_center = group.is_some_and(|g| self.state.centers.contains_key(&g));
        let partial = match case {
            TetCase::Partial(kind) => Some(kind),
            _ => None,
        };
        if partial.is_some() || has_face_nodes || has_center {
            let mut planned = self.cone_loop(corners, partial.is_none(), &edge_nodes, faces);
            let mut n_faces = faces.len();
            let mut by_ends = false;
            if partial.is_some()
                && !ends.is_empty()
                && planned.as_ref().err() == Some(&PartialOpening::NothingToOpen)
            {
                // All of them, else each alone (in face order): the first that spans a
                // path wins; a fallback only when none opens.
                let mut tries: Vec<Vec<(usize, Vec3)>> = vec![faces.iter().chain(ends).copied().collect()];
                if ends.len() > 1 {
                    tries.extend(ends.iter().map(|&e| faces.iter().copied().chain([e]).collect()));
                }
                for all in tries {
                    let with_ends = self.cone_loop(corners, false, &edge_nodes, &all);
                    if with_ends.as_ref().err() == Some(&PartialOpening::NothingToOpen) {
                        continue;
                    }
                    let ok = with_ends.is_ok();
                    if !by_ends || ok {
                        planned = with_ends;
                        n_faces = all.len();
                        by_ends = true;
                    }
                    if ok {
                        break;
                    }
                }
            }
            #[cfg(test)]
            let planned = if self.two_face_points_only && partial.is_some() && (n_faces != 2 || by_ends) {
                Err(PartialOpening::NothingToOpen)
            } else {
                planned
            };
            let outcome = match planned {
                Ok(lp) => {
                    let r = match group {
                        Some(g) => g,
                        None => match key {
                            VolumeKey::Tet(s) => self.ensure_group(TetRef::Slot(s)),
                            VolumeKey::Group(g) => g,
                        },
                    };
                    if self.cone_cut(r, corners, partial.is_none(), lp) {
                        PartialOpening::Opened
                    } else {
                        PartialOpening::FellBack
                    }
                }
                Err(o) => o,
            };
            if let Some(kind) = partial {
                *self
                    .partial_outcomes
                    .entry((kind, n_faces as u8, outcome))
                    .or_default() += 1;
            }
            if by_ends && outcome == PartialOpening::Opened {
                self.end_openings += 1;
            }
            match outcome {
                PartialOpening::Opened => return true,
                PartialOpening::FellBack => self.cone_fallbacks += 1,
                PartialOpening::NothingToOpen => {}
            }
        }
        if !case.is_complete() {
            return true;
        }
        // The original is a group now (at least one of its edges is split), or a plain
        // tet every crossing of which snapped to a vertex: the cut runs along its face.
        let g = match key {
            VolumeKey::Group(g) => g,
            VolumeKey::Tet(s) => match self.transfers.get(&s) {
                Some(&g) => g,
                None => {
                    self.cut_along_face(case, corners, &cut_nodes);
                    return true;
                }
            },
        };
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return true,
        };
        let cut: HashSet<u32> = cut_nodes.iter().copied().collect();
        // Every crossing of a corner snapped to the far ends: the cut runs along the
        // face opposite the apex, whatever the pieces split it into.
        let along = match case {
            TetCase::Corner { apex } => {
                let k = apex as usize;
                TET_FACES[k]
                    .iter()
                    .all(|&i| cut.contains(&corners[i]))
                    .then_some(k)
            }
            _ => None,
        };
        let mut found = false;
        for &r in &pieces {
            let n = self.nodes_of(r);
            for f in TET_FACES {
                let tri = [n[f[0]], n[f[1]], n[f[2]]];
                if let Some(k) = along
                    && tri
                        .iter()
                        .all(|&v| self.state.bary_in(&corners, v).is_some_and(|b| b[k] <= 1e-6))
                {
                    self.state.cut_faces.insert(sorted3(tri));
                    self.candidates.extend(tri);
                    found = true;
                    continue;
                }
                // A face on one of the original's own faces is not part of its cut
                // polygon (it only arises with snapped vertices): marking it would
                // separate two pieces on the same side.
                if tri.iter().all(|v| cut.contains(v)) && !self.on_original_face(&corners, tri) {
                    self.state.cut_faces.insert(sorted3(tri));
                    found = true;
                }
            }
        }
        // The pieces become permanent tets (pieces from earlier steps re-inserted).
        self.make_permanent(&pieces);
        self.groups.insert(g, None);
        if !found {
            // Snapping put the whole cut polygon on one of the original's faces: the cut
            // runs along that face's triangles whose corners are all cut nodes.
            let on: Vec<glam::Vec4> = cut
                .iter()
                .filter_map(|&v| self.state.bary_in(&corners, v))
                .collect();
            let face = (0..4).find(|&k| on.len() == cut.len() && on.iter().all(|b| b[k] <= 1e-6));
            if let Some(k) = face {
                for &r in &pieces {
                    let n = self.nodes_of(r);
                    for f in TET_FACES {
                        let tri = [n[f[0]], n[f[1]], n[f[2]]];
                        let on_k = tri
                            .iter()
                            .all(|&v| self.state.bary_in(&corners, v).is_some_and(|b| b[k] <= 1e-6));
                        if on_k && tri.iter().all(|v| cut.contains(v)) {
                            self.state.cut_faces.insert(sorted3(tri));
                            found = true;
                        }
                    }
                }
            }
        }
        if found {
            self.tets_cut += 1;
        }
        self.tets_created += pieces.len();
        self.candidates.extend(cut_nodes);
        true
    }

    /// The effective case of a record some of whose crossings snap to vertices (the
    /// stroke runs through vertices, along edges or within faces: a crossing exactly at a
    /// vertex is reported on every edge there). Vertices a crossing snaps to lie on the
    /// cut; the other crossings must join the remaining vertices, which then fall on two
    /// sides: no side split (the tet touches the cut: [`TetCase::NoChange`]), or one
    /// vertex against the rest, a corner whose edges to on-cut vertices are snapped to
    /// them (three on the cut: the cut runs along the face opposite it). `None` when no
    /// crossing snaps or the pattern is not of this form (the table decides).
    pub(crate) fn canonical(
        &self,
        key: VolumeKey,
        edges: &[(usize, f32)],
    ) -> Option<(TetCase, Vec<(usize, f32)>)> {
        let (_, corners) = self.resolve(key)?;
        let mut on = [false; 4];
        let mut snapped = [false; 6];
        for &(k, t) in edges {
            let [i, j] = TET_EDGES[k];
            if let Some(x) = self.snapped_vertex(corners[i], corners[j], t) {
                on[if x == corners[i] { i } else { j }] = true;
                snapped[k] = true;
            }
        }
        if !on.iter().any(|&b| b) {
            return None;
        }
        let mut rest: Vec<(usize, f32)> = Vec::new();
        for &(k, t) in edges {
            let [i, j] = TET_EDGES[k];
            if snapped[k] {
                continue;
            }
            if on[i] || on[j] {
                return None;
            }
            rest.push((k, t));
        }
        let off: Vec<usize> = (0..4).filter(|&v| !on[v]).collect();
        let apex = match (off.len(), rest.len()) {
            (1, 0) => off[0],
            (2 | 3, 0) => return Some((TetCase::NoChange, Vec::new())),
            (2, 1) => off[0],
            (3, 2) => {
                let (e, f) = (TET_EDGES[rest[0].0], TET_EDGES[rest[1].0]);
                *e.iter().find(|v| f.contains(v))?
            }
            _ => return None,
        };
        let mut out = Vec::with_capacity(3);
        for v in (0..4).filter(|&v| v != apex) {
            let k = edge_index(apex, v);
            if on[v] {
                // Exactly at the vertex; never an edge split already (it would not snap).
                if self
                    .state
                    .splits
                    .contains_key(&sorted2(corners[apex], corners[v]))
                {
                    return None;
                }
                out.push((k, if TET_EDGES[k][0] == v { 0.0 } else { 1.0 }));
            } else {
                out.push(*rest.iter().find(|e| e.0 == k)?);
            }
        }
        Some((TetCase::Corner { apex: apex as u8 }, out))
    }

    /// The vertex a crossing at `t` from `a` on original edge `(a, b)` snaps to: none
    /// when snapping is off or the edge is split already, `a` within ε of it, `b`
    /// within ε of it. A function of the crossing only, so every tet of the edge's ring
    /// decides the same.
    fn snapped_vertex(&self, a: u32, b: u32, t: f32) -> Option<u32> {
        if !self.snap_to_vertex || self.state.splits.contains_key(&sorted2(a, b)) {
            return None;
        }
        if t <= self.snap {
            Some(a)
        } else if t >= 1.0 - self.snap {
            Some(b)
        } else {
            None
        }
    }

    /// Whether the triangle `tri` (corners or nodes on split edges of the original with
    /// `corners`) lies on one of the original's faces.
    fn on_original_face(&self, corners: &[u32; 4], tri: [u32; 3]) -> bool {
        const TOL: f32 = 1e-6;
        let Some(b) = tri
            .iter()
            .map(|&n| self.state.bary_in(corners, n))
            .collect::<Option<Vec<_>>>()
        else {
            return false;
        };
        (0..4).any(|k| b.iter().all(|w| w[k] <= TOL))
    }

    /// A corner case none of whose cut edges was split: every crossing snapped. When
    /// they snapped to the three far ends, the cut runs along the face opposite the apex
    /// (it separates the apex's side); otherwise (the cut passes through the apex or an
    /// edge only) nothing opens here.
    fn cut_along_face(&mut self, case: TetCase, corners: [u32; 4], cut_nodes: &[u32]) {
        let TetCase::Corner { apex } = case else {
            return;
        };
        let f = TET_FACES[apex as usize];
        let tri = [corners[f[0]], corners[f[1]], corners[f[2]]];
        debug_assert!(!tri.contains(&corners[apex as usize]));
        if tri.iter().all(|v| cut_nodes.contains(v)) {
            self.state.cut_faces.insert(sorted3(tri));
            self.tets_cut += 1;
            self.candidates.extend(tri);
        }
    }

    /// The cut loop of an original on its faces, before any change: the segments (cut
    /// edge nodes joined along each face, through an existing face node, or to the
    /// point where the active edge pierced the face), with the pierced faces. A complete
    /// case must give one cycle; a partial one a single path, whose ends are face points
    /// or edge nodes whose other face the cut leaves at an unrecorded point (the path of
    /// the blade's end inside the tet). `NothingToOpen` when a partial path spans no
    /// triangle inside the original (all its points on one face), `FellBack` when the
    /// segments are not one path or cycle.
    fn cone_loop(
        &self,
        corners: [u32; 4],
        complete: bool,
        edge_nodes: &[Option<u32>; 6],
        faces: &[(usize, Vec3)],
    ) -> Result<ConeLoop, PartialOpening> {
        let mut current: [Option<Vec3>; 4] = [None; 4];
        if !complete {
            for &(k, b) in faces {
                current[k] = Some(b);
            }
            // A face whose two edges are cut holds the segment between them (its point is
            // dropped below): it does not count.
            for (k, f) in TET_FACES.iter().enumerate() {
                let cut = [(0, 1), (1, 2), (2, 0)]
                    .iter()
                    .filter(|&&(i, j)| edge_nodes[edge_index(f[i], f[j])].is_some())
                    .count();
                if cut == 2 {
                    current[k] = None;
                }
            }
            if current.iter().flatten().count() > 2 {
                return Err(PartialOpening::FellBack);
            }
        }
        // The loop's segments, face by face.
        let mut segs: Vec<(u32, u32)> = Vec::new();
        for k in 0..4 {
            let f = TET_FACES[k];
            let mut items: Vec<u32> = Vec::new();
            for (i, j) in [(0, 1), (1, 2), (2, 0)] {
                if let Some(n) = edge_nodes[edge_index(f[i], f[j])]
                    && !items.contains(&n)
                {
                    items.push(n);
                }
            }
            let old = self
                .state
                .face_nodes
                .get(&sorted3(f.map(|i| corners[i])))
                .copied();
            // A face whose two edges are cut holds the segment between them; a point
            // the blade pierced it at (an earlier position) is not a front there.
            if items.len() == 2 {
                current[k] = None;
            }
            match (items.len(), current[k].is_some()) {
                (0, false) => {}
                (1, false) if corners.contains(&items[0]) => {}
                // The cut leaves the tet through this face at a point not recorded.
                (1, false) if !complete => {}
                (1, true) => segs.push((items[0], CONE_FP + k as u32)),
                (2, false) => match old {
                    Some(o) => {
                        segs.push((items[0], o));
                        segs.push((o, items[1]));
                    }
                    None => segs.push((items[0], items[1])),
                },
                _ => return Err(PartialOpening::FellBack),
            }
        }
        if segs.is_empty() && !complete {
            return Err(PartialOpening::NothingToOpen);
        }
        // One path (partial) or one cycle (complete): degrees and connectivity.
        let mut deg: BTreeMap<u32, usize> = BTreeMap::new();
        for &(u, v) in &segs {
            *deg.entry(u).or_default() += 1;
            *deg.entry(v).or_default() += 1;
        }
        let ends = deg.values().filter(|&&d| d == 1).count();
        let fp_ok = deg.iter().all(|(&n, &d)| n < CONE_FP || d == 1);
        let shape_ok = if complete { ends == 0 } else { ends == 2 };
        if !fp_ok || !shape_ok || deg.values().any(|&d| d > 2) || !connected(&segs) {
            return Err(PartialOpening::FellBack);
        }
        if segs.len() < if complete { 3 } else { 2 } {
            return Err(if complete {
                PartialOpening::FellBack
            } else {
                PartialOpening::NothingToOpen
            });
        }
        // A partial path must reach inside: the mean of its points (face points as
        // recorded) off the original's faces, or the points all lie on one face.
        if !complete {
            let mut sum = glam::Vec4::ZERO;
            for &n in deg.keys() {
                if n >= CONE_FP {
                    let k = (n - CONE_FP) as usize;
                    let fb = current[k].unwrap_or(Vec3::ZERO);
                    for i in 0..3 {
                        sum[TET_FACES[k][i]] += fb[i];
                    }
                } else {
                    sum += self.state.bary_in(&corners, n).ok_or(PartialOpening::FellBack)?;
                }
            }
            if (sum / deg.len() as f32).min_element() < 1e-3 {
                return Err(PartialOpening::NothingToOpen);
            }
        }
        Ok(ConeLoop { segs, current })
    }

    /// Re-meshes the original of group `g` as a cone from a centre node over its
    /// boundary triangulation, so the cut loop `lp` on its faces (see [`Self::cone_loop`])
    /// spans cut faces `(centre, u, v)`. A partial case (the blade still in the tet, or
    /// its end's path through it) puts the centre on the blade between its two pierce
    /// points, or at the mean of the path's points when the blade pierced one face or
    /// none: the face points become nodes on their faces (the neighbour across each
    /// re-meshed to contain it), the crack front runs from one end of the path through
    /// the centre to the other, and the cut opens up to it. A complete case (an original
    /// coned or with face nodes before) closes the loop and dissolves the group. `false`
    /// (nothing opened; splits, and face nodes made, kept) when a segment is not an edge
    /// of the group's boundary triangulation, or a cone tet would be flat.
    fn cone_cut(&mut self, g: u32, corners: [u32; 4], complete: bool, lp: ConeLoop) -> bool {
        const FP: u32 = CONE_FP;
        let ConeLoop { segs, current } = lp;
        // Face nodes (new ones split the face and the tet across it).
        let mut fpn = [INVALID; 4];
        for k in 0..4 {
            if let Some(b) = current[k] {
                match self.split_face(g, corners, k, b) {
                    Some(n) => fpn[k] = n,
                    None => return false,
                }
            }
        }
        let res = |x: u32| if x >= FP { fpn[(x - FP) as usize] } else { x };
        let segs: Vec<(u32, u32)> = segs.into_iter().map(|(u, v)| (res(u), res(v))).collect();
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return false,
        };
        // The group's boundary triangles (faces of pieces on the original's faces).
        const TOL: f32 = 1e-6;
        let mut boundary: Vec<(TetRef, usize, [u32; 3], [glam::Vec4; 3])> = Vec::new();
        for &r in &pieces {
            let n = self.nodes_of(r);
            for (k, f) in TET_FACES.iter().enumerate() {
                let tri = f.map(|i| n[i]);
                let mut b = [glam::Vec4::ZERO; 3];
                for i in 0..3 {
                    match self.state.bary_in(&corners, tri[i]) {
                        Some(x) => b[i] = x,
                        None => return false,
                    }
                }
                if (0..4).any(|v| b.iter().all(|w| w[v] <= TOL)) {
                    boundary.push((r, k, tri, b));
                }
            }
        }
        // Each segment must be an edge of the boundary triangulation (or of copies of
        // its nodes, made where an earlier step opened the cut).
        let close = |a: glam::Vec4, b: glam::Vec4| (a - b).abs().max_element() <= 1e-5;
        let mut cut_edges: BTreeSet<[u32; 2]> = BTreeSet::new();
        for &(u, v) in &segs {
            let (Some(bu), Some(bv)) = (self.state.bary_in(&corners, u), self.state.bary_in(&corners, v))
            else {
                return false;
            };
            let mut any = false;
            for (_, _, tri, b) in &boundary {
                for (i, j) in [(0, 1), (1, 2), (2, 0)] {
                    if (close(b[i], bu) && close(b[j], bv)) || (close(b[i], bv) && close(b[j], bu)) {
                        cut_edges.insert(sorted2(tri[i], tri[j]));
                        any = true;
                    }
                }
            }
            if !any {
                return false;
            }
        }
        // The centre: kept from an earlier cone, else on the blade (partial) or at the
        // loop's mean (complete).
        let existing = self.state.centers.get(&g).copied();
        let (center_rest, center_bary) = match existing {
            Some(c) => (self.rest(c), None),
            None => {
                let fps: Vec<u32> = fpn.iter().copied().filter(|&n| n != INVALID).collect();
                let pts: Vec<u32> = if complete || fps.len() < 2 {
                    let mut v: Vec<u32> = segs.iter().flat_map(|&(u, v)| [u, v]).collect();
                    v.sort_unstable();
                    v.dedup();
                    v
                } else {
                    fps
                };
                let mut w = glam::Vec4::ZERO;
                for &p in &pts {
                    w += self.state.bary_in(&corners, p).unwrap_or(glam::Vec4::ZERO);
                }
                w /= pts.len() as f32;
                if w.min_element() < 1e-3 {
                    return false;
                }
                let rest: Vec3 = (0..4).map(|k| self.rest(corners[k]) * w[k]).sum();
                (rest, Some(w))
            }
        };
        // Cone tets: each boundary triangle with the centre in place of the piece's
        // opposite vertex (same side of the face, so the same orientation).
        let mut cone: Vec<(TetRef, [Option<u32>; 4])> = Vec::new();
        for &(r, k, _, _) in &boundary {
            let n = self.nodes_of(r);
            if existing.is_some_and(|c| n.contains(&c)) {
                continue;
            }
            let mut p = n.map(|v| self.rest(v));
            p[k] = center_rest;
            let vol = tet_volume_f64(p[0], p[1], p[2], p[3]);
            let l = TET_EDGES
                .iter()
                .map(|e| (p[e[0]] - p[e[1]]).length() as f64)
                .fold(0.0, f64::max);
            if vol.is_nan() || vol <= 1e-9 * l * l * l {
                return false;
            }
            let mut child = n.map(Some);
            child[k] = None;
            cone.push((r, child));
        }
        let c = match (existing, center_bary) {
            (Some(c), _) => c,
            (None, Some(w)) => {
                let c = self.new_node(Source::Combo {
                    n: corners,
                    w: w.to_array(),
                });
                self.state.interior_of.insert(c, w);
                c
            }
            (None, None) => return false,
        };
        self.state.centers.insert(g, c);
        // Every piece not already a cone of the centre goes (one wholly inside has no
        // boundary triangle: the cone covers it too).
        let gone: Vec<TetRef> = pieces
            .iter()
            .copied()
            .filter(|&r| !existing.is_some_and(|c| self.nodes_of(r).contains(&c)))
            .collect();
        for &r in &gone {
            self.remove(r);
        }
        for (_, child) in cone {
            self.insert(child.map(|v| v.unwrap_or(c)), TEMP_FLAGS, Some(g));
            self.temporary_created += 1;
        }
        for e in &cut_edges {
            self.state.cut_faces.insert(sorted3([c, e[0], e[1]]));
            self.candidates.extend(*e);
        }
        self.candidates.insert(c);
        if complete {
            let pieces = match self.groups.get(&g) {
                Some(Some((_, p))) => p.clone(),
                _ => Vec::new(),
            };
            self.make_permanent(&pieces);
            self.groups.insert(g, None);
            self.tets_cut += 1;
            self.tets_created += pieces.len();
        }
        true
    }

    /// The pieces become permanent plain tets (pieces from earlier steps re-inserted).
    fn make_permanent(&mut self, pieces: &[TetRef]) {
        for &r in pieces {
            let n = self.nodes_of(r);
            let flags = self.flags_of(r).difference(ElementFlags::TEMPORARY) | ElementFlags::CUT_CREATED;
            match r {
                TetRef::New(i) => {
                    self.new_tets[i].flags = flags;
                    self.new_tets[i].group = None;
                }
                TetRef::Slot(s) => {
                    if self.removed.insert(s) {
                        self.removed_order.push(s);
                    }
                    self.insert(n, flags, None);
                }
            }
        }
    }

    /// The node where an active edge pierced local face `k` of group `g`'s original
    /// (`bary` in `TET_FACES[k]` order): the face's node if it has one, else a new node
    /// splitting the sub-triangle holding the point into three, in both tets sharing it.
    /// `None` when no boundary triangle of the group's pieces holds the point, or when it
    /// lies within [`FACE_NODE_MIN_BARY`] of that triangle's edges.
    fn split_face(&mut self, g: u32, corners: [u32; 4], k: usize, bary: Vec3) -> Option<u32> {
        const TOL: f32 = 1e-6;
        let fc = TET_FACES[k].map(|i| corners[i]);
        let key = sorted3(fc);
        if let Some(&n) = self.state.face_nodes.get(&key) {
            return Some(n);
        }
        let mut sb = Vec3::ZERO;
        for i in 0..3 {
            let j = key.iter().position(|&v| v == fc[i])?;
            sb[j] = bary[i].max(0.0);
        }
        let sum = sb.element_sum();
        if sum.is_nan() || sum <= 0.0 {
            return None;
        }
        sb /= sum;
        let target: Vec3 = (0..3).map(|i| self.rest(key[i]) * sb[i]).sum();
        self.touch_group(g);
        let pieces = match self.groups.get(&g) {
            Some(Some((_, p))) => p.clone(),
            _ => return None,
        };
        let mut found: Option<([u32; 3], Vec3)> = None;
        'search: for &r in &pieces {
            let n = self.nodes_of(r);
            for f in TET_FACES {
                let tri = f.map(|i| n[i]);
                let on_face = tri
                    .iter()
                    .all(|&v| self.state.bary_in(&corners, v).is_some_and(|b| b[k] <= TOL));
                if !on_face {
                    continue;
                }
                let [a, b, c] = tri.map(|v| self.rest(v));
                let nrm = (b - a).cross(c - a);
                let nn = nrm.length_squared();
                if nn.is_nan() || nn <= 0.0 {
                    continue;
                }
                let wa = (b - target).cross(c - target).dot(nrm) / nn;
                let wb = (c - target).cross(a - target).dot(nrm) / nn;
                let w = Vec3::new(wa, wb, 1.0 - wa - wb);
                if w.min_element() >= -1e-4 {
                    found = Some((tri, w));
                    break 'search;
                }
            }
        }
        let (tri, w) = found?;
        // Too close to an edge of the sub-triangle: snapped onto that edge, or no face node
        // (see FACE_NODE_MIN_BARY).
        if w.min_element() < FACE_NODE_MIN_BARY {
            if !self.snap_face_points {
                return None;
            }
            return self.snap_face_point(corners, key, tri, w);
        }
        // Kept off the sub-triangle's edges, so no split tet is flat.
        let w = w.max(Vec3::splat(1e-4));
        let w = w / w.element_sum();
        let mut fb = Vec3::ZERO;
        for i in 0..3 {
            let b = self.state.bary_in(&corners, tri[i])?;
            let bf = Vec3::new(b[TET_FACES[k][0]], b[TET_FACES[k][1]], b[TET_FACES[k][2]]);
            fb += bf * w[i];
        }
        // fb is in TET_FACES[k] order; store it in sorted order.
        let mut fbs = Vec3::ZERO;
        for i in 0..3 {
            let j = key.iter().position(|&v| v == fc[i])?;
            fbs[j] = fb[i];
        }
        let p = self.new_node(Source::Combo {
            n: [tri[0], tri[1], tri[2], tri[0]],
            w: [w[0], w[1], w[2], 0.0],
        });
        self.state.face_nodes.insert(key, p);
        self.state.face_of.insert(p, (key, fbs));
        let sharing: Vec<TetRef> = self
            .tets_with_edge(tri[0], tri[1])
            .into_iter()
            .filter(|&r| self.nodes_of(r).contains(&tri[2]))
            .collect();
        for r in sharing {
            let n = self.nodes_of(r);
            let group = self.ensure_group(r);
            self.remove(r);
            for &x in &tri {
                self.insert(n.map(|v| if v == x { p } else { v }), TEMP_FLAGS, Some(group));
                self.temporary_created += 1;
            }
        }
        Some(p)
    }

    /// A face point within [`FACE_NODE_MIN_BARY`] of an edge `(u, v)` of the sub-triangle
    /// `tri` holding it (barycentric `w`) on the face with sorted corners `key` of the
    /// original `corners`: near a vertex of `tri` that is not a corner, that node; near an
    /// edge inside the face, a face node on it, with every tet holding the edge bisected
    /// there (both sides of the face), so the cut passes through it with no sliver.
    /// `None` (the fallback: no face node) near a corner or an edge on the face's boundary.
    fn snap_face_point(&mut self, corners: [u32; 4], key: [u32; 3], tri: [u32; 3], w: Vec3) -> Option<u32> {
        const TOL: f32 = 1e-6;
        let i = (0..3).min_by(|&a, &b| w[a].total_cmp(&w[b]))?;
        let (j, l) = ((i + 1) % 3, (i + 2) % 3);
        let (u, v) = (tri[j], tri[l]);
        if w[j].min(w[l]) < FACE_NODE_MIN_BARY {
            let m = if w[j] >= w[l] { u } else { v };
            return (!corners.contains(&m)).then_some(m);
        }
        let (bu, bv) = (self.state.bary_in(&corners, u)?, self.state.bary_in(&corners, v)?);
        if (0..4).filter(|&c| bu[c] > TOL || bv[c] > TOL).count() <= 2 {
            return None;
        }
        let t = w[l] / (w[j] + w[l]);
        let b = bu * (1.0 - t) + bv * t;
        let mut fbs = Vec3::ZERO;
        for (x, &c) in key.iter().enumerate() {
            fbs[x] = b[corners.iter().position(|&q| q == c)?];
        }
        let p = self.new_node(Source::Lerp { a: u, b: v, t });
        self.state.face_nodes.insert(key, p);
        self.state.face_of.insert(p, (key, fbs));
        for r in self.tets_with_edge(u, v) {
            let n = self.nodes_of(r);
            let group = self.ensure_group(r);
            self.remove(r);
            for x in [u, v] {
                self.insert(n.map(|q| if q == x { p } else { q }), TEMP_FLAGS, Some(group));
                self.temporary_created += 1;
            }
        }
        self.snapped_face_points += 1;
        Some(p)
    }

    /// Keeps every tet round a candidate node joined to one side: a tet all four of whose
    /// faces are cut faces would float free as a component of its own. That happens to a
    /// sliver whose four nodes all lie on the cut (snapped crossings on a face of the
    /// grid, the fourth node on the swept surface just off it): its own original marks
    /// the faces whose nodes are all cut nodes and the neighbouring original marks the one
    /// on their shared face (the seeded block stroke y0 = 0.25, tilt 0.064, bend 0.376,
    /// depth 0.569 detached one such tet at x = 0.58). Its largest face shared with
    /// another live tet stops being a cut face, so it stays with the tet across that face.
    fn keep_slivers_attached(&mut self) {
        let mut seen: BTreeSet<TetRef> = BTreeSet::new();
        let candidates: Vec<u32> = self.candidates.iter().copied().collect();
        for p in candidates {
            for r in self.tets_with_node(p) {
                if !seen.insert(r) {
                    continue;
                }
                let n = self.nodes_of(r);
                let faces = TET_FACES.map(|f| sorted3([n[f[0]], n[f[1]], n[f[2]]]));
                if !faces.iter().all(|t| self.state.cut_faces.contains(t)) {
                    continue;
                }
                let shared = |t: &[u32; 3]| {
                    self.tets_with_node(t[0])
                        .into_iter()
                        .any(|o| o != r && t.iter().all(|v| self.nodes_of(o).contains(v)))
                };
                let area = |t: &[u32; 3]| {
                    let [a, b, c] = t.map(|v| self.rest(v));
                    crate::mesh::geometry::triangle_area_f64(a, b, c)
                };
                let best = faces
                    .iter()
                    .filter(|t| shared(t))
                    .max_by(|a, b| area(a).total_cmp(&area(b)).then(b.cmp(a)))
                    .copied();
                if let Some(t) = best {
                    self.state.cut_faces.remove(&t);
                }
            }
        }
    }

    /// Duplicates every candidate node whose star the cut faces separate.
    fn duplicate(&mut self) -> usize {
        self.keep_slivers_attached();
        let mut duplicated = 0;
        let candidates: Vec<u32> = self.candidates.iter().copied().collect();
        for p in candidates {
            let star = self.tets_with_node(p);
            if star.len() < 2 {
                continue;
            }
            let mut uf = UnionFind::new(star.len());
            let mut first: HashMap<[u32; 3], usize> = HashMap::new();
            for (i, &r) in star.iter().enumerate() {
                let n = self.nodes_of(r);
                for f in TET_FACES {
                    let tri = sorted3([n[f[0]], n[f[1]], n[f[2]]]);
                    if !tri.contains(&p) || self.state.cut_faces.contains(&tri) {
                        continue;
                    }
                    match first.get(&tri) {
                        Some(&j) => {
                            uf.union(i as u32, j as u32);
                        }
                        None => {
                            first.insert(tri, i);
                        }
                    }
                }
            }
            let roots: Vec<u32> = (0..star.len() as u32).map(|i| uf.find(i)).collect();
            let mut comps: Vec<u32> = Vec::new();
            for &r in &roots {
                if !comps.contains(&r) {
                    comps.push(r);
                }
            }
            if comps.len() < 2 {
                continue;
            }
            for &root in &comps[1..] {
                let c = self.new_node(Source::Copy(p));
                duplicated += 1;
                if let Some(&s) = self.state.split_of.get(&p) {
                    self.state.split_of.insert(c, s);
                }
                if let Some(&f) = self.state.face_of.get(&p) {
                    self.state.face_of.insert(c, f);
                }
                if let Some(&b) = self.state.interior_of.get(&p) {
                    self.state.interior_of.insert(c, b);
                }
                for (i, &r) in star.iter().enumerate() {
                    if roots[i] != root {
                        continue;
                    }
                    let n = self.nodes_of(r);
                    for f in TET_FACES {
                        let tri = sorted3([n[f[0]], n[f[1]], n[f[2]]]);
                        if tri.contains(&p) && self.state.cut_faces.contains(&tri) {
                            self.state
                                .cut_faces
                                .insert(sorted3(tri.map(|v| if v == p { c } else { v })));
                        }
                    }
                    let relabelled = n.map(|v| if v == p { c } else { v });
                    let group = self.group_of(r);
                    if let Some(g) = group {
                        self.touch_group(g);
                        if let Some(Some((corners, _))) = self.groups.get_mut(&g) {
                            for v in corners.iter_mut() {
                                if *v == p {
                                    *v = c;
                                }
                            }
                        }
                    }
                    match r {
                        TetRef::New(j) => {
                            self.new_tets[j].nodes = relabelled;
                            self.new_by_node.entry(c).or_default().push(j);
                        }
                        TetRef::Slot(_) => {
                            let flags = self.flags_of(r);
                            self.remove(r);
                            self.insert(relabelled, flags, group);
                        }
                    }
                }
            }
        }
        duplicated
    }

    /// Finishes the plan (duplications, springs, masses) and validates it.
    pub(crate) fn finish(mut self) -> Result<ReadyPlan, VolumeCutError> {
        let duplicated = self.duplicate();
        let obj = self.obj;
        let key = self.last_key;
        // Validate the tets.
        for t in self.new_tets.iter().filter(|t| t.alive) {
            let n = t.nodes;
            let p = n.map(|v| self.rest(v));
            let v = tet_volume_f64(p[0], p[1], p[2], p[3]);
            let l = TET_EDGES
                .iter()
                .map(|e| (p[e[0]] - p[e[1]]).length() as f64)
                .fold(0.0, f64::max);
            let repeated = (0..4).any(|i| (0..i).any(|j| n[i] == n[j]));
            if repeated || v.is_nan() || v <= 1e-12 * l * l * l {
                return Err(VolumeCutError::DegenerateTet {
                    key,
                    nodes: n,
                    volume: v,
                });
            }
        }
        // Springs: edges of removed tets no tet uses any more go; new edges get one.
        let edges_of = |n: [u32; 4]| TET_EDGES.map(|e| sorted2(n[e[0]], n[e[1]]));
        let mut before: BTreeSet<[u32; 2]> = BTreeSet::new();
        for &s in &self.removed_order {
            before.extend(edges_of(self.tets().get(s)));
        }
        let mut after: BTreeSet<[u32; 2]> = BTreeSet::new();
        for t in self.new_tets.iter().filter(|t| t.alive) {
            after.extend(edges_of(t.nodes));
        }
        let topo = obj.topology();
        let mut springs_remove = Vec::new();
        for e in before.difference(&after) {
            let used = topo.edge_id(e[0], e[1]).is_some_and(|id| {
                topo.edge_elements()
                    .row(id)
                    .iter()
                    .any(|&t| !self.removed.contains(&(t as usize)))
            });
            if !used && let Some(s) = spring_between(obj, e[0], e[1]) {
                springs_remove.push(s);
            }
        }
        let mut springs_add = Vec::new();
        for e in after.difference(&before) {
            if spring_between(obj, e[0], e[1]).is_none() {
                springs_add.push((*e, (self.rest(e[0]) - self.rest(e[1])).length()));
            }
        }
        // Masses: the affected nodes share their old total by dual volume.
        let mut affected: BTreeSet<u32> = BTreeSet::new();
        for &s in &self.removed_order {
            affected.extend(self.tets().get(s));
        }
        for t in self.new_tets.iter().filter(|t| t.alive) {
            affected.extend(t.nodes);
        }
        let affected: Vec<u32> = affected.into_iter().collect();
        let total: f64 = affected
            .iter()
            .filter(|&&n| n < self.base)
            .map(|&n| obj.nodes().masses()[n as usize] as f64)
            .sum();
        let dual: Vec<f64> = affected
            .iter()
            .map(|&n| {
                self.tets_with_node(n)
                    .iter()
                    .map(|&r| {
                        let p = self.nodes_of(r).map(|v| self.rest(v));
                        0.25 * tet_volume_f64(p[0], p[1], p[2], p[3])
                    })
                    .sum()
            })
            .collect();
        let masses = if affected.is_empty() {
            Vec::new()
        } else {
            let m = redistribute(total, &dual).ok_or(VolumeCutError::Mass)?;
            affected.into_iter().zip(m).collect()
        };
        Ok(ReadyPlan {
            state: self.state,
            base: self.base,
            new_nodes: self.new_nodes,
            removed: self.removed_order,
            new_tets: self.new_tets,
            groups: self.groups,
            springs_remove,
            springs_add,
            masses,
            candidates: self.candidates.into_iter().collect(),
            duplicated,
            tets_cut: self.tets_cut,
            tets_created: self.tets_created,
            temporary_created: self.temporary_created,
            transfers: self.transfers.into_iter().collect(),
        })
    }
}

/// Placeholder ids of face points in a planned cone loop: `CONE_FP + local face`.
const CONE_FP: u32 = u32::MAX - 8;

/// A cone loop planned by `VolumePlan::cone_loop`: segments (face points as
/// placeholders) and the face points kept, per local face.
struct ConeLoop {
    segs: Vec<(u32, u32)>,
    current: [Option<Vec3>; 4],
}

/// Whether the segments form one connected graph.
fn connected(segs: &[(u32, u32)]) -> bool {
    let Some(&(start, _)) = segs.first() else {
        return true;
    };
    let mut seen: BTreeSet<u32> = BTreeSet::from([start]);
    let mut grew = true;
    while grew {
        grew = false;
        for &(u, v) in segs {
            if seen.contains(&u) != seen.contains(&v) {
                seen.insert(u);
                seen.insert(v);
                grew = true;
            }
        }
    }
    segs.iter().all(|(u, _)| seen.contains(u))
}

/// A face point whose barycentric coordinate in the sub-triangle holding it is below this
/// (it lies close to one of the sub-triangle's edges) makes no face node: splitting there
/// would make a sliver triangle and flat tets on both sides of the face (0.0156° on the
/// 25k liver's deep cut with a 1e−4 margin; 0.484° with this rule, measured in
/// `docs/bench/history/volume.md`, "The worst created tet since the cone re-mesh"). The
/// cone re-mesh falls back to edge splits in that tet, so the opening stops at the tet
/// before it until the blade moves on. Clamping the point off the edge instead was
/// measured and rejected: it moves the cut off the blade. 0.05.
pub const FACE_NODE_MIN_BARY: f32 = 0.05;

/// Smallest crossing parameter kept off a vertex, so no split makes a sliver that f32
/// rest positions cannot hold: 1e-3.
pub const MIN_T: f32 = 1e-3;

/// A validated plan.
pub(crate) struct ReadyPlan {
    state: VolumeCutState,
    base: u32,
    new_nodes: Vec<NewNode>,
    removed: Vec<usize>,
    new_tets: Vec<NewTet>,
    groups: HashMap<u32, PlannedGroup>,
    springs_remove: Vec<usize>,
    springs_add: Vec<([u32; 2], f32)>,
    masses: Vec<(u32, f32)>,
    candidates: Vec<u32>,
    duplicated: usize,
    tets_cut: usize,
    tets_created: usize,
    temporary_created: usize,
    transfers: Vec<(usize, u32)>,
}

impl ReadyPlan {
    /// Applies the plan to the object and returns the new state and what changed. The
    /// topology and boundary are patched locally, or re-derived whole when
    /// `full_rebuild` (the way before the local patch, kept for benches and tests).
    pub(crate) fn apply(
        self,
        obj: &mut DeformableObject,
        full_rebuild: bool,
    ) -> (VolumeCutState, VolumeRemeshOutcome) {
        let mut state = self.state;
        let material = *obj.material();
        let mut slot_of: Vec<Option<usize>> = vec![None; self.new_tets.len()];
        let mut removed: Vec<usize> = self.removed.clone();
        removed.sort_unstable();
        removed.dedup();
        let mut removed_nodes: Vec<(usize, [u32; 4])> = Vec::with_capacity(removed.len());
        let mut inserted_nodes: Vec<(usize, [u32; 4])> = Vec::with_capacity(self.new_tets.len());
        let mut spring_edits: Vec<SpringEdit> = Vec::new();
        let first_added: u32;
        {
            let parts = obj.parts_mut();
            let nodes = parts.nodes;
            debug_assert_eq!(nodes.len() as u32, self.base);
            for nn in &self.new_nodes {
                let init = match nn.source {
                    Source::Lerp { a, b, t } => {
                        let (a, b) = (a as usize, b as usize);
                        NodeInit {
                            position: nodes.positions()[a].lerp(nodes.positions()[b], t),
                            velocity: nodes.velocities()[a].lerp(nodes.velocities()[b], t),
                            rest: nn.rest,
                            mass: 0.0,
                            uv: nodes.uvs().map(|uv| uv[a].lerp(uv[b], t)),
                            flags: NodeFlags::CUT_CREATED,
                        }
                    }
                    Source::Combo { n, w } => {
                        let mix = |col: &[Vec3]| (0..4).map(|k| col[n[k] as usize] * w[k]).sum::<Vec3>();
                        NodeInit {
                            position: mix(nodes.positions()),
                            velocity: mix(nodes.velocities()),
                            rest: nn.rest,
                            mass: 0.0,
                            uv: nodes
                                .uvs()
                                .map(|uv| (0..4).map(|k| uv[n[k] as usize] * w[k]).sum()),
                            flags: NodeFlags::CUT_CREATED,
                        }
                    }
                    Source::Copy(p) => {
                        let i = p as usize;
                        NodeInit {
                            position: nodes.positions()[i],
                            velocity: nodes.velocities()[i],
                            rest: nodes.rest_positions()[i],
                            mass: 0.0,
                            uv: nodes.uvs().map(|uv| uv[i]),
                            flags: nodes.flags()[i] | NodeFlags::CUT_CREATED,
                        }
                    }
                };
                nodes.push(init);
            }
            for &(n, m) in &self.masses {
                nodes.set_mass(NodeId(n), m);
            }
            let tets = parts.tets.expect("a volume");
            for &s in &removed {
                removed_nodes.push((s, tets.get(s)));
                tets.remove(s);
                state.excluded.clear_slot(s as u32);
                state.piece_group.remove(&s);
            }
            for (i, t) in self.new_tets.iter().enumerate() {
                if t.alive {
                    let slot = tets.insert(t.nodes, t.flags);
                    slot_of[i] = Some(slot);
                    inserted_nodes.push((slot, t.nodes));
                    state.excluded.clear_slot(slot as u32);
                }
            }
            let springs = parts.springs;
            let mut gone = self.springs_remove.clone();
            gone.sort_unstable();
            gone.dedup();
            if full_rebuild {
                if !gone.is_empty() {
                    springs.retain(|id| gone.binary_search(&id.index()).is_err());
                }
            } else {
                spring_edits = swap_remove_springs(springs, &gone);
            }
            first_added = springs.len() as u32;
            for &(e, l) in &self.springs_add {
                springs.push(NodeId(e[0]), NodeId(e[1]), l, &material);
            }
        }
        // Groups: pieces as slots, excluded internal features.
        let mut groups: Vec<(u32, PlannedGroup)> = self.groups.into_iter().collect();
        groups.sort_by_key(|g| g.0);
        for (g, entry) in groups {
            if let Some(old) = state.groups.remove(&g) {
                for s in old.pieces {
                    if state.piece_group.get(&s) == Some(&g) {
                        state.piece_group.remove(&s);
                    }
                }
            }
            let Some((corners, pieces)) = entry else {
                state.centers.remove(&g);
                continue;
            };
            let slots: Vec<usize> = pieces
                .iter()
                .filter_map(|&r| match r {
                    TetRef::Slot(s) => obj.tets().unwrap().is_alive(s).then_some(s),
                    TetRef::New(i) => slot_of[i],
                })
                .collect();
            if slots.is_empty() {
                state.centers.remove(&g);
                continue;
            }
            for &s in &slots {
                state.piece_group.insert(s, g);
                let nodes = obj.tets().unwrap().get(s);
                let mask = state.piece_mask(&corners, &nodes);
                state.excluded.set(s as u32, mask);
            }
            state.groups.insert(
                g,
                TetGroup {
                    corners,
                    pieces: slots,
                },
            );
        }
        // Crack-front flags: a candidate whose star stayed whole is a front node.
        {
            let nodes = obj.nodes_mut();
            for &c in &self.candidates {
                nodes.set_flags(NodeId(c), NodeFlags::CRACK_TIP, true);
            }
            for i in 0..self.new_nodes.len() {
                if let Source::Copy(p) = self.new_nodes[i].source {
                    nodes.set_flags(NodeId(p), NodeFlags::CRACK_TIP, false);
                    nodes.set_flags(NodeId(self.base + i as u32), NodeFlags::CRACK_TIP, false);
                }
            }
        }
        let boundary = if full_rebuild {
            obj.rebuild_topology();
            obj.rebuild_boundary();
            flag_cut_faces(obj, &state);
            None
        } else {
            let patch = VolumePatch {
                removed_tets: &removed_nodes,
                inserted_tets: &inserted_nodes,
                spring_edits: &spring_edits,
                first_added_spring: first_added,
            };
            obj.patch_volume(&patch, |f| state.cut_faces.contains(&f).then_some(CUT_FACE_FLAGS))
        };
        let inserted: Vec<usize> = slot_of.iter().flatten().copied().collect();
        let outcome = VolumeRemeshOutcome {
            removed_tets: removed,
            inserted_tets: inserted,
            nodes_created: self.new_nodes.len(),
            nodes_duplicated: self.duplicated,
            tets_cut: self.tets_cut,
            tets_created: self.tets_created,
            temporary_created: self.temporary_created,
            transfers: self.transfers,
            boundary,
        };
        (state, outcome)
    }
}

/// Flags of a boundary triangle on the cut surface.
const CUT_FACE_FLAGS: ElementFlags = ElementFlags::CUT_SURFACE.union(ElementFlags::CUT_CREATED);

/// Removes springs `gone` (ascending, distinct) by swap removal, highest id first, so
/// only the moved springs change ids; returns every removal and move, by old id.
fn swap_remove_springs(springs: &mut SpringSet, gone: &[usize]) -> Vec<SpringEdit> {
    // Position → original id, for positions holding a moved spring.
    let mut at: HashMap<u32, u32> = HashMap::new();
    let mut edits = Vec::with_capacity(2 * gone.len());
    for &i in gone.iter().rev() {
        let orig = at.remove(&(i as u32)).unwrap_or(i as u32);
        edits.push(SpringEdit {
            old: orig,
            new: INVALID,
            ends: springs.endpoints()[i],
        });
        let last = springs.len() - 1;
        if i != last {
            let moved = at.remove(&(last as u32)).unwrap_or(last as u32);
            at.insert(i as u32, moved);
        }
        springs.swap_remove(SpringId::new(i));
    }
    for (pos, orig) in at {
        edits.push(SpringEdit {
            old: orig,
            new: pos,
            ends: springs.endpoints()[pos as usize],
        });
    }
    edits.sort_unstable();
    edits
}

/// Flags the boundary triangles lying on the cut surface `CUT_SURFACE | CUT_CREATED`.
pub(crate) fn flag_cut_faces(obj: &mut DeformableObject, state: &VolumeCutState) {
    let tris = obj.parts_mut().triangles;
    for s in 0..tris.slot_count() {
        if tris.is_alive(s) && state.cut_faces.contains(&sorted3(tris.get(s))) {
            tris.set_flags(s, CUT_FACE_FLAGS);
        }
    }
}

pub(crate) fn sorted2(a: u32, b: u32) -> [u32; 2] {
    if a < b { [a, b] } else { [b, a] }
}

pub(crate) fn sorted3(mut t: [u32; 3]) -> [u32; 3] {
    t.sort_unstable();
    t
}
