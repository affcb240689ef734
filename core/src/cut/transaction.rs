//! The object update of one re-mesh, as one transaction: plan everything (new nodes,
//! triangles to remove, insert and relabel, springs to add, remove and re-attach, the
//! neighbours' temporary re-mesh, node duplications, masses), validate the plan, then
//! apply it. A plan that fails validation is dropped and the object is exactly as
//! before; the error names the primitive and why.

use std::collections::{BTreeMap, HashMap, HashSet};

use glam::{Vec2, Vec3};
use thiserror::Error;

use crate::cut::crack_tip::{Piece, TempGroup, Tip, edge_of_bary};
use crate::cut::mass::{redistribute, voronoi_area};
use crate::cut::record::RecordKey;
use crate::cut::triangle_cases::{PathPoint, TriangleCase};
use crate::cut::triangulate::{TriangleFrame, cross2, ear_clip};
use crate::ids::NodeId;
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::{NodeFlags, NodeInit};
use crate::mesh::object::DeformableObject;
use crate::mesh::springs::SpringMaterial;

/// Why a re-mesh was not applied; the object is unchanged.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum CutError {
    /// The record's primitive no longer exists.
    #[error("{key:?}: the primitive no longer exists")]
    MissingPrimitive {
        /// The primitive.
        key: RecordKey,
    },
    /// The case table gives no re-mesh for this record.
    #[error("{key:?}: case {case:?} has no re-mesh")]
    NotARemesh {
        /// The primitive.
        key: RecordKey,
        /// The case.
        case: TriangleCase,
    },
    /// The polygon around the cut could not be triangulated with positive areas.
    #[error("{key:?}: no positive-area triangulation of the {what}")]
    Triangulation {
        /// The primitive.
        key: RecordKey,
        /// Which polygon.
        what: &'static str,
    },
    /// A planned triangle is degenerate or repeats a node.
    #[error("{key:?}: planned triangle {nodes:?} is degenerate (rest area {area:e})")]
    DegenerateTriangle {
        /// The primitive.
        key: RecordKey,
        /// The triangle's nodes.
        nodes: [u32; 3],
        /// Its rest area.
        area: f64,
    },
    /// The mesh around the primitive is not a manifold the cut can handle.
    #[error("{key:?}: {why}")]
    Topology {
        /// The primitive.
        key: RecordKey,
        /// What is wrong.
        why: &'static str,
    },
    /// The masses could not be redistributed (zero or non-finite area).
    #[error("{key:?}: mass redistribution failed (zero or non-finite area)")]
    Mass {
        /// The primitive.
        key: RecordKey,
    },
    /// A failure injected by a test, after planning and before applying.
    #[error("{key:?}: injected failure")]
    Injected {
        /// The primitive.
        key: RecordKey,
    },
}

/// State of a surface cutter that outlives one re-mesh: crack-tip groups, the map from
/// pieces to groups, and the cut edges not yet opened.
#[derive(Clone, Debug, Default)]
pub struct CutState {
    /// Crack-tip groups by id.
    pub groups: HashMap<u32, TempGroup>,
    /// Piece slot → group id.
    pub piece_group: HashMap<usize, u32>,
    /// Cut segments (sorted node pairs); an edge in this set never joins the two sides
    /// of a node's fan when duplications are decided.
    pub cut_edges: HashSet<[u32; 2]>,
    /// Next group id.
    pub next_group: u32,
}

impl CutState {
    /// The record key of the primitive a triangle slot belongs to.
    pub fn key_of_slot(&self, slot: usize) -> RecordKey {
        match self.piece_group.get(&slot) {
            Some(&g) => RecordKey::Group(g),
            None => RecordKey::Triangle(slot),
        }
    }
}

fn sorted2(a: u32, b: u32) -> [u32; 2] {
    if a < b { [a, b] } else { [b, a] }
}

fn unit(k: usize) -> Vec3 {
    let mut b = [0.0; 3];
    b[k] = 1.0;
    Vec3::from_array(b)
}

/// How a planned node gets its fields.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum NewSource {
    /// Barycentric interpolation of three existing corner nodes.
    Interp { corners: [u32; 3], bary: Vec3 },
    /// A copy (duplicate) of another node, existing or planned earlier.
    Copy(u32),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct NewNode {
    pub source: NewSource,
    pub flags: NodeFlags,
}

/// A triangle of the plan: an existing slot or an inserted one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum TriRef {
    Slot(usize),
    Inserted(usize),
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PlannedGroup {
    /// The group this one replaces (its pieces are removed), if any.
    replaces: Option<u32>,
    /// The plain triangle it is made from, if any (its record moves to the group).
    from_slot: Option<usize>,
    /// (index into `inserted`, corner barys, on-edge).
    pieces: Vec<(usize, [Vec3; 3], [Option<u8>; 3])>,
    original_flags: ElementFlags,
}

/// The planned update of one re-mesh.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub key: RecordKey,
    pub case: TriangleCase,
    base: u32,
    pub new_nodes: Vec<NewNode>,
    pub removed: Vec<usize>,
    pub inserted: Vec<([u32; 3], ElementFlags)>,
    pub modified: BTreeMap<usize, [u32; 3]>,
    groups: Vec<PlannedGroup>,
    main_group: Option<u32>,
    cut_add: Vec<[u32; 2]>,
    cut_remove: Vec<[u32; 2]>,
    springs_remove: Vec<usize>,
    springs_reattach: Vec<(usize, [u32; 2])>,
    springs_add: Vec<([u32; 2], f32, SpringMaterial)>,
    masses: Vec<(u32, f32)>,
    flags_on: Vec<(u32, NodeFlags)>,
    flags_off: Vec<(u32, NodeFlags)>,
    /// Permanent triangles inserted (the cut primitive's replacement).
    pub permanent_created: usize,
    /// Temporary pieces inserted (neighbours around crack tips).
    pub temporary_created: usize,
    /// The face node of a partial re-mesh.
    pub tip_node: Option<u32>,
}

/// What one applied re-mesh changed (for BVH patching and counters).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RemeshOutcome {
    /// Triangle slots removed (their BVH leaves go).
    pub removed_triangles: Vec<usize>,
    /// Triangle slots inserted (new BVH leaves; a slot may also be in `removed`, reused).
    pub inserted_triangles: Vec<usize>,
    /// Live slots relabelled in place to a duplicated node (same geometry).
    pub modified_triangles: Vec<usize>,
    /// Nodes created (edge points, face points, duplicates).
    pub nodes_created: usize,
    /// Permanent triangles created.
    pub permanent_created: usize,
    /// Temporary pieces created around crack tips.
    pub temporary_created: usize,
    /// Nodes duplicated (the cut opened there).
    pub nodes_duplicated: usize,
    /// The face node a partial re-mesh left as a crack tip, if any.
    pub tip_node: Option<u32>,
}

/// The original triangle a re-mesh works on.
struct Original {
    corners: [u32; 3],
    tips: Vec<Tip>,
    removed: Vec<usize>,
    flags: ElementFlags,
}

fn resolve(obj: &DeformableObject, state: &CutState, key: RecordKey) -> Result<Original, CutError> {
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
struct PolyVert {
    bary: Vec3,
    node: u32,
}

/// The boundary loop of an original: corners and edge points, counter-clockwise.
fn boundary_loop(corners: [u32; 3], points: &[Tip]) -> Vec<PolyVert> {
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
fn on_edges(b: [Vec3; 3]) -> [Option<u8>; 3] {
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

fn excluded_flags(on: [Option<u8>; 3]) -> ElementFlags {
    let mut f = ElementFlags(ElementFlags::TEMPORARY.0 | ElementFlags::CUT_CREATED.0);
    for (k, e) in on.iter().enumerate() {
        if e.is_none() {
            f.0 |= ElementFlags::EXCLUDED_BASE << k;
        }
    }
    f
}

/// Tolerance (edge parameter) within which a crossing uses an existing tip on its edge.
const TIP_SNAP: f32 = 0.1;

struct Planner<'a> {
    obj: &'a DeformableObject,
    state: &'a CutState,
    plan: Plan,
    /// Cut edges as the plan would leave them (state plus planned changes).
    cut_edges: HashSet<[u32; 2]>,
}

impl<'a> Planner<'a> {
    fn rest(&self, id: u32) -> Vec3 {
        let n = self.obj.nodes().len() as u32;
        if id < n {
            return self.obj.nodes().rest_positions()[id as usize];
        }
        match self.plan.new_nodes[(id - n) as usize].source {
            NewSource::Interp { corners, bary } => {
                let r = self.obj.nodes().rest_positions();
                r[corners[0] as usize] * bary.x + r[corners[1] as usize] * bary.y + r[corners[2] as usize] * bary.z
            }
            NewSource::Copy(src) => self.rest(src),
        }
    }

    fn origin(&self, id: u32) -> u32 {
        let n = self.obj.nodes().len() as u32;
        if id < n {
            return id;
        }
        match self.plan.new_nodes[(id - n) as usize].source {
            NewSource::Copy(src) => self.origin(src),
            NewSource::Interp { .. } => id,
        }
    }

    fn new_node(&mut self, source: NewSource, flags: NodeFlags) -> u32 {
        self.plan.new_nodes.push(NewNode { source, flags });
        self.plan.base + self.plan.new_nodes.len() as u32 - 1
    }

    fn is_removed(&self, slot: usize) -> bool {
        self.plan.removed.contains(&slot)
    }

    /// Live triangles of the current mesh containing node `p` (via its springs).
    fn current_fan(&self, p: u32) -> Vec<usize> {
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

    fn nodes_of(&self, t: TriRef) -> [u32; 3] {
        match t {
            TriRef::Slot(s) => *self
                .plan
                .modified
                .get(&s)
                .unwrap_or(&self.obj.triangles().get(s)),
            TriRef::Inserted(i) => self.plan.inserted[i].0,
        }
    }

    fn set_nodes(&mut self, t: TriRef, nodes: [u32; 3]) {
        match t {
            TriRef::Slot(s) => {
                self.plan.modified.insert(s, nodes);
            }
            TriRef::Inserted(i) => self.plan.inserted[i].0 = nodes,
        }
    }

    /// Triangles containing `p` after the plan.
    fn post_fan(&self, p: u32) -> Vec<TriRef> {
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

    fn add_cut_edge(&mut self, a: u32, b: u32) {
        let e = sorted2(a, b);
        self.plan.cut_add.push(e);
        self.cut_edges.insert(e);
    }

    fn triangulate(&self, key: RecordKey, frame: &TriangleFrame, poly: &[PolyVert], what: &'static str) -> Result<Vec<[u32; 3]>, CutError> {
        let pts: Vec<Vec2> = poly.iter().map(|v| frame.local(v.bary)).collect();
        let tris = ear_clip(&pts).ok_or(CutError::Triangulation { key, what })?;
        Ok(tris
            .iter()
            .map(|t| [poly[t[0]].node, poly[t[1]].node, poly[t[2]].node])
            .collect())
    }
}

/// Plans the re-mesh of `key` for `case`, without touching anything.
pub(crate) fn plan_remesh(
    obj: &DeformableObject,
    state: &CutState,
    key: RecordKey,
    case: TriangleCase,
) -> Result<Plan, CutError> {
    let orig = resolve(obj, state, key)?;
    let mut pl = Planner {
        obj,
        state,
        plan: Plan {
            key,
            case,
            base: obj.nodes().len() as u32,
            new_nodes: Vec::new(),
            removed: orig.removed.clone(),
            inserted: Vec::new(),
            modified: BTreeMap::new(),
            groups: Vec::new(),
            main_group: match key {
                RecordKey::Group(g) => Some(g),
                RecordKey::Triangle(_) => None,
            },
            cut_add: Vec::new(),
            cut_remove: Vec::new(),
            springs_remove: Vec::new(),
            springs_reattach: Vec::new(),
            springs_add: Vec::new(),
            masses: Vec::new(),
            flags_on: Vec::new(),
            flags_off: Vec::new(),
            permanent_created: 0,
            temporary_created: 0,
            tip_node: None,
        },
        cut_edges: state.cut_edges.clone(),
    };
    let rest = obj.nodes().rest_positions();
    let corner_rest = orig.corners.map(|c| rest[c as usize]);
    let frame = TriangleFrame::new(corner_rest).ok_or(CutError::Topology {
        key,
        why: "the original triangle is degenerate at rest",
    })?;

    // 1. Path points → nodes; new edge points join the boundary loop.
    let mut tips = orig.tips.clone();
    let mut new_edge_points: Vec<Tip> = Vec::new();
    let mut boundary_node = |pl: &mut Planner<'_>, p: PathPoint| -> u32 {
        match p {
            PathPoint::Vertex(v) => orig.corners[v as usize],
            PathPoint::Edge { edge, t } => {
                let near = tips
                    .iter()
                    .filter(|q| q.edge == edge)
                    .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()));
                if let Some(q) = near
                    && (q.t - t).abs() < TIP_SNAP
                {
                    return q.node;
                }
                let node = pl.new_node(
                    NewSource::Interp {
                        corners: orig.corners,
                        bary: p.bary(),
                    },
                    NodeFlags::CUT_CREATED,
                );
                let tip = Tip { edge, t, node };
                tips.push(tip);
                new_edge_points.push(tip);
                node
            }
        }
    };
    enum Shape {
        Complete { path: Vec<u32> },
        Partial { boundary: u32, face: u32 },
    }
    let shape = match case {
        TriangleCase::Complete { entry, exit, mid } => {
            let a = boundary_node(&mut pl, entry);
            let b = boundary_node(&mut pl, exit);
            let mut path = vec![a];
            if let Some(m) = mid {
                path.push(pl.new_node(
                    NewSource::Interp {
                        corners: orig.corners,
                        bary: m,
                    },
                    NodeFlags::CUT_CREATED,
                ));
            }
            path.push(b);
            Shape::Complete { path }
        }
        TriangleCase::Partial { boundary, face, .. } => {
            let b = boundary_node(&mut pl, boundary);
            let f = pl.new_node(
                NewSource::Interp {
                    corners: orig.corners,
                    bary: face,
                },
                NodeFlags::CUT_CREATED,
            );
            pl.plan.tip_node = Some(f);
            Shape::Partial { boundary: b, face: f }
        }
        _ => return Err(CutError::NotARemesh { key, case }),
    };
    let lp = boundary_loop(orig.corners, &tips);

    // 2. Triangulate the original along the path.
    let mut out_tris: Vec<[u32; 3]> = Vec::new();
    match &shape {
        Shape::Complete { path } => {
            let (a, b) = (path[0], *path.last().unwrap());
            let ia = lp.iter().position(|v| v.node == a);
            let ib = lp.iter().position(|v| v.node == b);
            let (Some(ia), Some(ib)) = (ia, ib) else {
                return Err(CutError::Topology {
                    key,
                    why: "a cut end is not on the boundary loop",
                });
            };
            if ia == ib {
                return Err(CutError::Topology {
                    key,
                    why: "the cut enters and leaves at one point",
                });
            }
            let interior: Vec<PolyVert> = path[1..path.len() - 1]
                .iter()
                .map(|&n| PolyVert {
                    bary: match pl.plan.new_nodes[(n - pl.plan.base) as usize].source {
                        NewSource::Interp { bary, .. } => bary,
                        NewSource::Copy(_) => Vec3::ZERO,
                    },
                    node: n,
                })
                .collect();
            let m = lp.len();
            for (from, to, fwd) in [(ia, ib, false), (ib, ia, true)] {
                let mut poly = Vec::new();
                let mut i = from;
                loop {
                    poly.push(lp[i]);
                    if i == to {
                        break;
                    }
                    i = (i + 1) % m;
                }
                if fwd {
                    poly.extend(interior.iter().copied());
                } else {
                    poly.extend(interior.iter().rev().copied());
                }
                out_tris.extend(pl.triangulate(key, &frame, &poly, "cut sides")?);
            }
            for w in path.windows(2) {
                pl.add_cut_edge(w[0], w[1]);
            }
        }
        Shape::Partial { boundary, face } => {
            let fb = match pl.plan.new_nodes[(*face - pl.plan.base) as usize].source {
                NewSource::Interp { bary, .. } => bary,
                NewSource::Copy(_) => Vec3::ZERO,
            };
            let f2 = frame.local(fb);
            let m = lp.len();
            for i in 0..m {
                let (u, v) = (lp[i], lp[(i + 1) % m]);
                if cross2(f2, frame.local(u.bary), frame.local(v.bary)) <= 0.0 {
                    return Err(CutError::Triangulation {
                        key,
                        what: "fan around the face point",
                    });
                }
                out_tris.push([*face, u.node, v.node]);
            }
            pl.add_cut_edge(*boundary, *face);
        }
    }
    let tri_flags = ElementFlags(orig.flags.0 & !(ElementFlags::TEMPORARY.0) & 0b1000_0011 | ElementFlags::CUT_CREATED.0);
    for t in out_tris {
        pl.plan.inserted.push((t, tri_flags));
        pl.plan.permanent_created += 1;
    }

    // 3. Neighbours across new edge points: re-mesh them temporarily to contain them.
    plan_neighbours(&mut pl, key, &orig.corners, &lp, &new_edge_points)?;

    // 4. Duplicate the path's boundary nodes where the cut separates their fan.
    let path_nodes: Vec<u32> = match &shape {
        Shape::Complete { path } => path.clone(),
        Shape::Partial { boundary, face } => vec![*boundary, *face],
    };
    let mut splits: Vec<(u32, Vec<Vec<TriRef>>, Vec<u32>)> = Vec::new();
    for &p in &path_nodes {
        let fan = pl.post_fan(p);
        let comps = fan_components(&pl, p, &fan);
        if comps.len() > 1 {
            let mut copies = vec![p];
            for comp in &comps[1..] {
                let c = pl.new_node(NewSource::Copy(p), NodeFlags::CUT_CREATED);
                copies.push(c);
                for &t in comp {
                    let n = pl.nodes_of(t).map(|x| if x == p { c } else { x });
                    pl.set_nodes(t, n);
                }
            }
            pl.plan.flags_off.push((p, NodeFlags::CRACK_TIP));
            splits.push((p, comps, copies));
        } else {
            pl.plan.flags_on.push((p, NodeFlags::CRACK_TIP));
        }
    }
    for (_, _, copies) in &splits {
        for &c in &copies[1..] {
            pl.plan.flags_off.push((c, NodeFlags::CRACK_TIP));
        }
    }

    // 5. Springs.
    plan_springs(&mut pl, &splits);

    // 6. Masses.
    plan_masses(&mut pl, key)?;

    // 7. Validate.
    validate(&pl, key)?;
    Ok(pl.plan)
}

/// Temporary re-mesh of the triangles across new edge points.
fn plan_neighbours(
    pl: &mut Planner<'_>,
    key: RecordKey,
    _corners: &[u32; 3],
    lp: &[PolyVert],
    new_points: &[Tip],
) -> Result<(), CutError> {
    let topo = pl.obj.topology();
    let tris = pl.obj.triangles();
    // neighbour key → tips to add (in the neighbour's numbering).
    let mut work: BTreeMap<RecordKey, Vec<Tip>> = BTreeMap::new();
    let m = lp.len();
    for np in new_points {
        let i = lp.iter().position(|v| v.node == np.node).unwrap();
        let (u, v) = (lp[(i + m - 1) % m], lp[(i + 1) % m]);
        let k = np.edge as usize;
        let (tu, tv) = (u.bary.to_array()[(k + 1) % 3], v.bary.to_array()[(k + 1) % 3]);
        let f = (np.t - tu) / (tv - tu);
        if pl.cut_edges.remove(&sorted2(u.node, v.node)) {
            pl.plan.cut_remove.push(sorted2(u.node, v.node));
            pl.add_cut_edge(u.node, np.node);
            pl.add_cut_edge(np.node, v.node);
        }
        let Some(eid) = topo.edge_id(u.node, v.node) else {
            return Err(CutError::Topology {
                key,
                why: "an edge of the primitive is missing from the topology",
            });
        };
        let others: Vec<usize> = topo
            .edge_elements()
            .row(eid)
            .iter()
            .map(|&s| s as usize)
            .filter(|s| !pl.is_removed(*s))
            .collect();
        let s = match others.as_slice() {
            [] => continue,
            [s] => *s,
            _ => {
                return Err(CutError::Topology {
                    key,
                    why: "a cut edge is shared by more than two triangles",
                });
            }
        };
        let nk = pl.state.key_of_slot(s);
        let nodes = tris.get(s);
        let tip = match nk {
            RecordKey::Triangle(_) => {
                let j = (0..3)
                    .find(|&j| sorted2(nodes[j], nodes[(j + 1) % 3]) == sorted2(u.node, v.node))
                    .unwrap();
                let t = if nodes[j] == u.node { f } else { 1.0 - f };
                Tip {
                    edge: j as u8,
                    t,
                    node: np.node,
                }
            }
            RecordKey::Group(g) => {
                let piece = pl.state.groups[&g].piece(s).copied().ok_or(CutError::Topology {
                    key,
                    why: "a piece is not in its group",
                })?;
                let lu = nodes.iter().position(|&x| x == u.node).unwrap();
                let lv = nodes.iter().position(|&x| x == v.node).unwrap();
                let b = piece.bary[lu].lerp(piece.bary[lv], f);
                let (edge, t) = edge_of_bary(b).ok_or(CutError::Topology {
                    key,
                    why: "a neighbour's edge is internal to its group",
                })?;
                Tip {
                    edge,
                    t,
                    node: np.node,
                }
            }
        };
        work.entry(nk).or_default().push(tip);
    }
    for (nk, new_tips) in work {
        let orig = resolve(pl.obj, pl.state, nk)?;
        let mut tips = orig.tips.clone();
        tips.extend(new_tips);
        let rest = pl.obj.nodes().rest_positions();
        let frame = TriangleFrame::new(orig.corners.map(|c| rest[c as usize])).ok_or(CutError::Topology {
            key,
            why: "a neighbour is degenerate at rest",
        })?;
        let lp = boundary_loop(orig.corners, &tips);
        let pts: Vec<Vec2> = lp.iter().map(|v| frame.local(v.bary)).collect();
        let local = ear_clip(&pts).ok_or(CutError::Triangulation {
            key,
            what: "neighbour around a crack tip",
        })?;
        let mut group = PlannedGroup {
            replaces: match nk {
                RecordKey::Group(g) => Some(g),
                RecordKey::Triangle(_) => None,
            },
            from_slot: match nk {
                RecordKey::Triangle(s) => Some(s),
                RecordKey::Group(_) => None,
            },
            pieces: Vec::new(),
            original_flags: orig.flags,
        };
        pl.plan.removed.extend(orig.removed.iter().copied());
        for t in local {
            let b = [lp[t[0]].bary, lp[t[1]].bary, lp[t[2]].bary];
            let on = on_edges(b);
            let flags = ElementFlags(excluded_flags(on).0 | (orig.flags.0 & ElementFlags::CUT_SURFACE.0));
            pl.plan
                .inserted
                .push(([lp[t[0]].node, lp[t[1]].node, lp[t[2]].node], flags));
            pl.plan.temporary_created += 1;
            group.pieces.push((pl.plan.inserted.len() - 1, b, on));
        }
        pl.plan.groups.push(group);
    }
    Ok(())
}

/// Connected components of `p`'s fan, adjacency across edges `p–x` that are not cut.
fn fan_components(pl: &Planner<'_>, p: u32, fan: &[TriRef]) -> Vec<Vec<TriRef>> {
    let nodes: Vec<[u32; 3]> = fan.iter().map(|&t| pl.nodes_of(t)).collect();
    let mut parent: Vec<usize> = (0..fan.len()).collect();
    fn find(parent: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while parent[r] != r {
            r = parent[r];
        }
        parent[i] = r;
        r
    }
    for i in 0..fan.len() {
        for j in i + 1..fan.len() {
            for &x in &nodes[i] {
                if x != p && nodes[j].contains(&x) && !pl.cut_edges.contains(&sorted2(p, x)) {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    parent[a] = b;
                }
            }
        }
    }
    let mut comps: BTreeMap<usize, Vec<TriRef>> = BTreeMap::new();
    for i in 0..fan.len() {
        let r = find(&mut parent, i);
        comps.entry(r).or_default().push(fan[i]);
    }
    comps.into_values().collect()
}

fn tri_edges(t: [u32; 3]) -> [[u32; 2]; 3] {
    [sorted2(t[0], t[1]), sorted2(t[1], t[2]), sorted2(t[2], t[0])]
}

fn spring_between(obj: &DeformableObject, a: u32, b: u32) -> Option<usize> {
    if a as usize >= obj.nodes().len() || b as usize >= obj.nodes().len() {
        return None;
    }
    let ep = obj.springs().endpoints();
    obj.topology()
        .node_springs()
        .row(a as usize)
        .iter()
        .map(|&s| s as usize)
        .find(|&s| sorted2(ep[s][0], ep[s][1]) == sorted2(a, b))
}

fn material_of(obj: &DeformableObject, s: usize) -> SpringMaterial {
    let sp = obj.springs();
    SpringMaterial {
        stiffness: sp.stiffnesses()[s],
        damping: sp.dampings()[s],
        law: sp.laws()[s],
        breaking_force: obj.material().breaking_force,
    }
}

fn plan_springs(pl: &mut Planner<'_>, splits: &[(u32, Vec<Vec<TriRef>>, Vec<u32>)]) {
    let obj = pl.obj;
    let topo = obj.topology();
    let mut before: HashSet<[u32; 2]> = HashSet::new();
    let mut affected_slots: HashSet<usize> = pl.plan.removed.iter().copied().collect();
    for &s in &pl.plan.removed {
        before.extend(tri_edges(obj.triangles().get(s)));
    }
    for &s in pl.plan.modified.keys() {
        before.extend(tri_edges(obj.triangles().get(s)));
        affected_slots.insert(s);
    }
    let mut after: HashSet<[u32; 2]> = HashSet::new();
    for (t, _) in &pl.plan.inserted {
        after.extend(tri_edges(*t));
    }
    for t in pl.plan.modified.values() {
        after.extend(tri_edges(*t));
    }
    let mut removed_springs: Vec<usize> = Vec::new();
    let mut before_sorted: Vec<_> = before.difference(&after).copied().collect();
    before_sorted.sort_unstable();
    for e in before_sorted {
        let still_used = topo.edge_id(e[0], e[1]).is_some_and(|id| {
            topo.edge_elements()
                .row(id)
                .iter()
                .any(|&s| !affected_slots.contains(&(s as usize)))
        });
        if !still_used && let Some(s) = spring_between(obj, e[0], e[1]) {
            removed_springs.push(s);
        }
    }
    let mut after_sorted: Vec<_> = after.iter().copied().collect();
    after_sorted.sort_unstable();
    for e in after_sorted {
        let exists = e[1] < pl.plan.base && topo.edge_id(e[0], e[1]).is_some();
        if exists {
            continue;
        }
        let (oa, ob) = (pl.origin(e[0]), pl.origin(e[1]));
        let mat = spring_between(obj, oa, ob)
            .map(|s| material_of(obj, s))
            .unwrap_or(*obj.material());
        let l = (pl.rest(e[0]) - pl.rest(e[1])).length();
        pl.plan.springs_add.push((e, l, mat));
    }
    // Non-edge springs (between layers) at duplicated nodes: each side keeps its own.
    for (p, comps, copies) in splits {
        if *p >= pl.plan.base {
            continue;
        }
        let rp = pl.rest(*p);
        let offsets: Vec<Vec3> = comps
            .iter()
            .map(|c| {
                let mut s = Vec3::ZERO;
                for &t in c {
                    let n = pl.nodes_of(t);
                    s += (pl.rest(n[0]) + pl.rest(n[1]) + pl.rest(n[2])) / 3.0;
                }
                s / c.len().max(1) as f32 - rp
            })
            .collect();
        let ep = obj.springs().endpoints();
        for &s in topo.node_springs().row(*p as usize) {
            let s = s as usize;
            let e = ep[s];
            let x = if e[0] == *p { e[1] } else { e[0] };
            if topo.edge_id(*p, x).is_some() || removed_springs.contains(&s) {
                continue;
            }
            let side = side_of_partner(pl, x, &offsets);
            match side {
                Some(0) => {}
                Some(c) => {
                    let ne = if e[0] == *p { [copies[c], x] } else { [x, copies[c]] };
                    pl.plan.springs_reattach.push((s, ne));
                }
                None => {
                    let l = obj.springs().rest_lengths()[s];
                    for &c in &copies[1..] {
                        pl.plan.springs_add.push(([c, x], l, material_of(obj, s)));
                    }
                }
            }
        }
    }
    pl.plan.springs_remove = removed_springs;
}

/// The side (component index) a non-edge spring partner `x` belongs to, or `None` when
/// `x`'s own fan is closed or ambiguous (then the spring is duplicated to every side).
fn side_of_partner(pl: &Planner<'_>, x: u32, offsets: &[Vec3]) -> Option<usize> {
    let obj = pl.obj;
    let fan = pl.current_fan(x);
    if fan.is_empty() {
        return None;
    }
    // A closed fan (every edge at x shared by two triangles) is not split: duplicate.
    let mut count: HashMap<u32, usize> = HashMap::new();
    let mut c = Vec3::ZERO;
    for &s in &fan {
        let n = obj.triangles().get(s);
        for &y in &n {
            if y != x {
                *count.entry(y).or_default() += 1;
            }
        }
        c += (pl.rest(n[0]) + pl.rest(n[1]) + pl.rest(n[2])) / 3.0;
    }
    if count.values().all(|&k| k == 2) {
        return None;
    }
    let dx = c / fan.len() as f32 - pl.rest(x);
    let mut dots: Vec<(f32, usize)> = offsets
        .iter()
        .enumerate()
        .map(|(i, d)| (d.normalize_or_zero().dot(dx.normalize_or_zero()), i))
        .collect();
    dots.sort_by(|a, b| b.0.total_cmp(&a.0));
    if dots.len() >= 2 && dots[0].0 - dots[1].0 > 0.3 {
        Some(dots[0].1)
    } else {
        None
    }
}

fn plan_masses(pl: &mut Planner<'_>, key: RecordKey) -> Result<(), CutError> {
    let obj = pl.obj;
    let mut affected: Vec<u32> = Vec::new();
    let push = |n: u32, v: &mut Vec<u32>| {
        if !v.contains(&n) {
            v.push(n);
        }
    };
    for &s in &pl.plan.removed {
        for n in obj.triangles().get(s) {
            push(n, &mut affected);
        }
    }
    for (&s, t) in &pl.plan.modified {
        for n in obj.triangles().get(s).into_iter().chain(*t) {
            push(n, &mut affected);
        }
    }
    for (t, _) in &pl.plan.inserted {
        for &n in t {
            push(n, &mut affected);
        }
    }
    affected.sort_unstable();
    let base = pl.plan.base;
    let total: f64 = affected
        .iter()
        .filter(|&&n| n < base)
        .map(|&n| obj.nodes().masses()[n as usize] as f64)
        .sum();
    let areas: Vec<f64> = affected
        .iter()
        .map(|&n| {
            let fan: Vec<[u32; 3]> = pl.post_fan(n).iter().map(|&t| pl.nodes_of(t)).collect();
            voronoi_area(n, &fan, |i| pl.rest(i))
        })
        .collect();
    let m = redistribute(total, &areas).ok_or(CutError::Mass { key })?;
    pl.plan.masses = affected.into_iter().zip(m).collect();
    Ok(())
}

fn validate(pl: &Planner<'_>, key: RecordKey) -> Result<(), CutError> {
    let limit = pl.plan.base + pl.plan.new_nodes.len() as u32;
    let check = |t: [u32; 3]| -> Result<(), CutError> {
        let (a, b, c) = (pl.rest(t[0]), pl.rest(t[1]), pl.rest(t[2]));
        let area = 0.5 * (b - a).as_dvec3().cross((c - a).as_dvec3()).length();
        let l2 = (b - a)
            .length_squared()
            .max((c - b).length_squared())
            .max((a - c).length_squared()) as f64;
        let repeated = t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
        if repeated || t.iter().any(|&n| n >= limit) || !(area > 1e-12 * l2) {
            return Err(CutError::DegenerateTriangle { key, nodes: t, area });
        }
        Ok(())
    };
    for (t, _) in &pl.plan.inserted {
        check(*t)?;
    }
    for t in pl.plan.modified.values() {
        check(*t)?;
    }
    if pl.plan.masses.iter().any(|(_, m)| !(m.is_finite() && *m >= 0.0)) {
        return Err(CutError::Mass { key });
    }
    Ok(())
}

/// Applies a validated plan to the object and the cutter state.
pub(crate) fn apply(plan: Plan, obj: &mut DeformableObject, state: &mut CutState) -> (RemeshOutcome, Vec<(usize, u32)>) {
    let outcome;
    let mut transfer = Vec::new();
    {
        let parts = obj.parts_mut();
        let nodes = parts.nodes;
        for nn in &plan.new_nodes {
            let init = match nn.source {
                NewSource::Interp { corners, bary } => {
                    let w = bary.to_array();
                    let mix = |col: &[Vec3]| -> Vec3 { (0..3).map(|k| col[corners[k] as usize] * w[k]).sum() };
                    NodeInit {
                        position: mix(nodes.positions()),
                        velocity: mix(nodes.velocities()),
                        rest: mix(nodes.rest_positions()),
                        mass: 0.0,
                        uv: nodes
                            .uvs()
                            .map(|uv| (0..3).map(|k| uv[corners[k] as usize] * w[k]).sum::<Vec2>()),
                        flags: nn.flags,
                    }
                }
                NewSource::Copy(src) => {
                    let i = src as usize;
                    NodeInit {
                        position: nodes.positions()[i],
                        velocity: nodes.velocities()[i],
                        rest: nodes.rest_positions()[i],
                        mass: 0.0,
                        uv: nodes.uvs().map(|uv| uv[i]),
                        flags: NodeFlags(nodes.flags()[i].0 | nn.flags.0),
                    }
                }
            };
            nodes.push(init);
        }
        for &(n, m) in &plan.masses {
            nodes.set_mass(NodeId(n), m);
        }
        for &(n, f) in &plan.flags_on {
            nodes.set_flags(NodeId(n), f, true);
        }
        for &(n, f) in &plan.flags_off {
            nodes.set_flags(NodeId(n), f, false);
        }
        let tris = parts.triangles;
        for &s in &plan.removed {
            tris.remove(s);
        }
        let mut slots = Vec::with_capacity(plan.inserted.len());
        for &(t, f) in &plan.inserted {
            slots.push(tris.insert(t, f));
        }
        for (&s, &t) in &plan.modified {
            tris.replace(s, t);
        }
        let springs = parts.springs;
        for &(s, e) in &plan.springs_reattach {
            springs.endpoints_mut()[s] = e;
        }
        for &(e, l, ref m) in &plan.springs_add {
            springs.push(NodeId(e[0]), NodeId(e[1]), l, m);
        }
        let gone: HashSet<usize> = plan.springs_remove.iter().copied().collect();
        if !gone.is_empty() {
            springs.retain(|id| !gone.contains(&id.index()));
        }
        // Cutter state: groups.
        if let Some(g) = plan.main_group
            && let Some(grp) = state.groups.remove(&g)
        {
            for p in grp.pieces {
                state.piece_group.remove(&p.slot);
            }
        }
        for pg in &plan.groups {
            if let Some(g) = pg.replaces
                && let Some(grp) = state.groups.remove(&g)
            {
                for p in grp.pieces {
                    state.piece_group.remove(&p.slot);
                }
            }
            let id = pg.replaces.unwrap_or_else(|| {
                state.next_group += 1;
                state.next_group - 1
            });
            let pieces: Vec<Piece> = pg
                .pieces
                .iter()
                .map(|&(i, bary, on_edge)| Piece {
                    slot: slots[i],
                    bary,
                    on_edge,
                })
                .collect();
            for p in &pieces {
                state.piece_group.insert(p.slot, id);
            }
            state.groups.insert(
                id,
                TempGroup {
                    pieces,
                    original_flags: pg.original_flags,
                },
            );
            if let Some(s) = pg.from_slot {
                transfer.push((s, id));
            }
        }
        for e in &plan.cut_remove {
            state.cut_edges.remove(e);
        }
        for e in &plan.cut_add {
            state.cut_edges.insert(*e);
        }
        outcome = RemeshOutcome {
            removed_triangles: plan.removed.clone(),
            inserted_triangles: slots,
            modified_triangles: plan.modified.keys().copied().collect(),
            nodes_created: plan.new_nodes.len(),
            permanent_created: plan.permanent_created,
            temporary_created: plan.temporary_created,
            nodes_duplicated: plan
                .new_nodes
                .iter()
                .filter(|n| matches!(n.source, NewSource::Copy(_)))
                .count(),
            tip_node: plan.tip_node,
        };
    }
    obj.rebuild_topology();
    (outcome, transfer)
}
