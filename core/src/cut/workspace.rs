//! The workspace of one re-mesh's planning: read-only views of the object as the plan
//! would leave it (post-state fans, planned node positions), the original triangle a
//! record refers to, and its boundary loop. The planner and its helpers (crack-tip
//! neighbours, springs, masses) all write their part of the plan through it.

use std::collections::{BTreeMap, HashSet};

use glam::{Vec2, Vec3};

use crate::cut::crack_tip::Tip;
use crate::cut::plan_types::{CutError, CutState, NewNode, NewSource, Plan, TriRef};
use crate::cut::record::RecordKey;
use crate::cut::triangle_cases::PathPoint;
use crate::cut::triangulate::{TriangleFrame, ear_clip};
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::NodeFlags;
use crate::mesh::object::DeformableObject;
use crate::mesh::union_find::UnionFind;

pub(crate) fn sorted2(a: u32, b: u32) -> [u32; 2] {
    if a < b { [a, b] } else { [b, a] }
}

pub(crate) fn unit(k: usize) -> Vec3 {
    let mut b = [0.0; 3];
    b[k] = 1.0;
    Vec3::from_array(b)
}

/// The original triangle a re-mesh works on.
pub(crate) struct Original {
    pub(crate) corners: [u32; 3],
    pub(crate) tips: Vec<Tip>,
    pub(crate) removed: Vec<usize>,
    pub(crate) flags: ElementFlags,
}

pub(crate) fn resolve(
    obj: &DeformableObject,
    state: &CutState,
    key: RecordKey,
) -> Result<Original, CutError> {
    let tris = obj.triangles();
    match key {
        RecordKey::Triangle(s) => {
            if !tris.is_alive(s) || state.piece_group.contains_key(&s) {
                return Err(CutError::MissingPrimitive { key });
            }
            Ok(Original {
                corners: tris.get(s),
                tips: Vec::new(),
                removed: vec![s],
                flags: tris.flags(s),
            })
        }
        RecordKey::Group(g) => {
            let grp = state.groups.get(&g).ok_or(CutError::MissingPrimitive { key })?;
            let corners = grp.corners(tris).ok_or(CutError::Topology {
                key,
                why: "crack-tip group lost a corner",
            })?;
            Ok(Original {
                corners,
                tips: grp.tips(tris),
                removed: grp.pieces.iter().map(|p| p.slot).collect(),
                flags: grp.original_flags,
            })
        }
    }
}

/// A vertex of a polygon being triangulated: barycentric in its original, and node.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PolyVert {
    pub(crate) bary: Vec3,
    pub(crate) node: u32,
}

/// The boundary loop of an original: corners and edge points, counter-clockwise.
pub(crate) fn boundary_loop(corners: [u32; 3], points: &[Tip]) -> Vec<PolyVert> {
    let mut out = Vec::with_capacity(3 + points.len());
    for k in 0..3u8 {
        out.push(PolyVert {
            bary: unit(k as usize),
            node: corners[k as usize],
        });
        let mut on: Vec<&Tip> = points.iter().filter(|t| t.edge == k).collect();
        on.sort_by(|a, b| a.t.total_cmp(&b.t));
        for t in on {
            out.push(PolyVert {
                bary: PathPoint::Edge { edge: k, t: t.t }.bary(),
                node: t.node,
            });
        }
    }
    out
}

/// Which original edge each edge of a piece lies on.
pub(crate) fn on_edges(b: [Vec3; 3]) -> [Option<u8>; 3] {
    let mut out = [None; 3];
    for k in 0..3 {
        let (p, q) = (b[k].to_array(), b[(k + 1) % 3].to_array());
        for j in 0..3 {
            let opp = (j + 2) % 3;
            if p[opp].abs() < 1e-6 && q[opp].abs() < 1e-6 {
                out[k] = Some(j as u8);
            }
        }
    }
    out
}

pub(crate) fn excluded_flags(on: [Option<u8>; 3]) -> ElementFlags {
    let mut f = ElementFlags::TEMPORARY | ElementFlags::CUT_CREATED;
    for (k, e) in on.iter().enumerate() {
        if e.is_none() {
            f |= ElementFlags::excluded(k);
        }
    }
    f
}

/// Tolerance (edge parameter) within which a crossing uses an existing tip on its edge.
pub(crate) const TIP_SNAP: f32 = 0.1;

/// The plan of one re-mesh being built, with the object and cutter state it is built
/// against.
pub(crate) struct PlanWorkspace<'a> {
    pub(crate) obj: &'a DeformableObject,
    pub(crate) state: &'a CutState,
    pub(crate) plan: Plan,
    /// Cut edges as the plan would leave them (state plus planned changes).
    pub(crate) cut_edges: HashSet<[u32; 2]>,
}

impl<'a> PlanWorkspace<'a> {
    /// A workspace building `plan` against `obj` and `state` (cut edges as in `state`).
    pub(crate) fn new(obj: &'a DeformableObject, state: &'a CutState, plan: Plan) -> Self {
        Self {
            obj,
            state,
            plan,
            cut_edges: state.cut_edges.clone(),
        }
    }

    pub(crate) fn rest(&self, id: u32) -> Vec3 {
        let n = self.obj.nodes().len() as u32;
        if id < n {
            return self.obj.nodes().rest_positions()[id as usize];
        }
        match self.plan.new_nodes[(id - n) as usize].source {
            NewSource::Interp { corners, bary } => {
                let r = self.obj.nodes().rest_positions();
                r[corners[0] as usize] * bary.x
                    + r[corners[1] as usize] * bary.y
                    + r[corners[2] as usize] * bary.z
            }
            NewSource::Copy(src) => self.rest(src),
        }
    }

    pub(crate) fn origin(&self, id: u32) -> u32 {
        let n = self.obj.nodes().len() as u32;
        if id < n {
            return id;
        }
        match self.plan.new_nodes[(id - n) as usize].source {
            NewSource::Copy(src) => self.origin(src),
            NewSource::Interp { .. } => id,
        }
    }

    pub(crate) fn new_node(&mut self, source: NewSource, flags: NodeFlags) -> u32 {
        self.plan.new_nodes.push(NewNode { source, flags });
        self.plan.base + self.plan.new_nodes.len() as u32 - 1
    }

    pub(crate) fn is_removed(&self, slot: usize) -> bool {
        self.plan.removed.contains(&slot)
    }

    /// Live triangles of the current mesh containing node `p` (via its springs).
    pub(crate) fn current_fan(&self, p: u32) -> Vec<usize> {
        let topo = self.obj.topology();
        let mut out = Vec::new();
        if p as usize >= self.obj.nodes().len() {
            return out;
        }
        let ep = self.obj.springs().endpoints();
        for &s in topo.node_springs().row(p as usize) {
            let e = ep[s as usize];
            let x = if e[0] == p { e[1] } else { e[0] };
            if let Some(id) = topo.edge_id(p, x) {
                for &el in topo.edge_elements().row(id) {
                    if !out.contains(&(el as usize)) {
                        out.push(el as usize);
                    }
                }
            }
        }
        out
    }

    pub(crate) fn nodes_of(&self, t: TriRef) -> [u32; 3] {
        match t {
            TriRef::Slot(s) => *self.plan.modified.get(&s).unwrap_or(&self.obj.triangles().get(s)),
            TriRef::Inserted(i) => self.plan.inserted[i].0,
        }
    }

    pub(crate) fn set_nodes(&mut self, t: TriRef, nodes: [u32; 3]) {
        match t {
            TriRef::Slot(s) => {
                self.plan.modified.insert(s, nodes);
            }
            TriRef::Inserted(i) => self.plan.inserted[i].0 = nodes,
        }
    }

    /// Triangles containing `p` after the plan.
    pub(crate) fn post_fan(&self, p: u32) -> Vec<TriRef> {
        let mut cands: Vec<usize> = self.current_fan(p);
        for &s in self.plan.modified.keys() {
            if !cands.contains(&s) {
                cands.push(s);
            }
        }
        let mut out: Vec<TriRef> = cands
            .into_iter()
            .filter(|&s| !self.is_removed(s))
            .map(TriRef::Slot)
            .filter(|&t| self.nodes_of(t).contains(&p))
            .collect();
        for (i, (n, _)) in self.plan.inserted.iter().enumerate() {
            if n.contains(&p) {
                out.push(TriRef::Inserted(i));
            }
        }
        out
    }

    /// Adds cut edge `a–b` to the plan.
    pub(crate) fn add_cut_edge(&mut self, a: u32, b: u32) {
        let e = sorted2(a, b);
        self.plan.cut_add.push(e);
        self.cut_edges.insert(e);
    }

    /// Where `a–b` is a cut edge, replaces it by `a–mid` and `mid–b` (a new point on it).
    pub(crate) fn split_cut_edge(&mut self, a: u32, b: u32, mid: u32) {
        if self.cut_edges.remove(&sorted2(a, b)) {
            self.plan.cut_remove.push(sorted2(a, b));
            self.add_cut_edge(a, mid);
            self.add_cut_edge(mid, b);
        }
    }

    pub(crate) fn triangulate(
        &self,
        key: RecordKey,
        frame: &TriangleFrame,
        poly: &[PolyVert],
        what: &'static str,
    ) -> Result<Vec<[u32; 3]>, CutError> {
        let pts: Vec<Vec2> = poly.iter().map(|v| frame.local(v.bary)).collect();
        let tris = ear_clip(&pts).ok_or(CutError::Triangulation { key, what })?;
        Ok(tris
            .iter()
            .map(|t| [poly[t[0]].node, poly[t[1]].node, poly[t[2]].node])
            .collect())
    }
}

/// Connected components of `p`'s fan, adjacency across edges `p–x` that are not cut.
pub(crate) fn fan_components(pl: &PlanWorkspace<'_>, p: u32, fan: &[TriRef]) -> Vec<Vec<TriRef>> {
    let nodes: Vec<[u32; 3]> = fan.iter().map(|&t| pl.nodes_of(t)).collect();
    let mut uf = UnionFind::new(fan.len());
    for i in 0..fan.len() {
        for j in i + 1..fan.len() {
            for &x in &nodes[i] {
                if x != p && nodes[j].contains(&x) && !pl.cut_edges.contains(&sorted2(p, x)) {
                    uf.union(i as u32, j as u32);
                }
            }
        }
    }
    // Pieces in the order of their roots (fixed by the unions, see `UnionFind`).
    let mut comps: BTreeMap<u32, Vec<TriRef>> = BTreeMap::new();
    for (i, &t) in fan.iter().enumerate() {
        comps.entry(uf.find(i as u32)).or_default().push(t);
    }
    comps.into_values().collect()
}
