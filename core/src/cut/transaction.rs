//! The object update of one re-mesh, as one transaction: plan everything (new nodes,
//! triangles to remove, insert and relabel, springs to add, remove and re-attach, the
//! neighbours' temporary re-mesh, node duplications, masses), validate the plan, then
//! apply it. A plan that fails validation is dropped and the object is exactly as
//! before; the error names the primitive and why.

use std::collections::{BTreeMap, HashMap, HashSet};

use glam::{Vec2, Vec3};
use thiserror::Error;

use crate::cut::crack_tip::{Piece, TempGroup, Tip, plan_neighbours};
use crate::cut::mass::plan_masses;
use crate::cut::planner::{Planner, PolyVert, TIP_SNAP, boundary_loop, fan_components, resolve};
use crate::cut::record::RecordKey;
use crate::cut::springs::plan_springs;
use crate::cut::triangle_cases::{PathPoint, TriangleCase};
use crate::cut::triangulate::{TriangleFrame, cross2};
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
    /// A failure injected by a unit test, after planning and before applying (only in
    /// core's own test build: a user of the crate never sees it).
    #[cfg(test)]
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
    /// Nodes by rest position (the other lip of an opened cut, `crack_tip::twin_lip`).
    pub rest_index: crate::cut::crack_tip::RestIndex,
    /// Smallest mass a re-mesh gives a node where its total allows
    /// ([`crate::cut::mass::MIN_NODE_MASS_FRACTION`] of the object's mean node mass at its
    /// first re-mesh); `None` before it.
    pub mass_floor: Option<f64>,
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
    pub(crate) source: NewSource,
    pub(crate) flags: NodeFlags,
}

/// A triangle of the plan: an existing slot or an inserted one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum TriRef {
    Slot(usize),
    Inserted(usize),
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PlannedGroup {
    /// The group this one replaces (its pieces are removed), if any.
    pub(crate) replaces: Option<u32>,
    /// The plain triangle it is made from, if any (its record moves to the group).
    pub(crate) from_slot: Option<usize>,
    /// (index into `inserted`, corner barys, on-edge).
    pub(crate) pieces: Vec<(usize, [Vec3; 3], [Option<u8>; 3])>,
    pub(crate) original_flags: ElementFlags,
}

/// The planned update of one re-mesh.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub(crate) base: u32,
    pub(crate) new_nodes: Vec<NewNode>,
    pub(crate) removed: Vec<usize>,
    pub(crate) inserted: Vec<([u32; 3], ElementFlags)>,
    pub(crate) modified: BTreeMap<usize, [u32; 3]>,
    pub(crate) groups: Vec<PlannedGroup>,
    pub(crate) main_group: Option<u32>,
    pub(crate) cut_add: Vec<[u32; 2]>,
    pub(crate) cut_remove: Vec<[u32; 2]>,
    pub(crate) springs_remove: Vec<usize>,
    pub(crate) springs_reattach: Vec<(usize, [u32; 2])>,
    pub(crate) springs_add: Vec<([u32; 2], f32, SpringMaterial)>,
    pub(crate) masses: Vec<(u32, f32)>,
    pub(crate) flags_on: Vec<(u32, NodeFlags)>,
    pub(crate) flags_off: Vec<(u32, NodeFlags)>,
    /// Permanent triangles inserted (the cut primitive's replacement).
    pub(crate) permanent_created: usize,
    /// Temporary pieces inserted (neighbours around crack tips).
    pub(crate) temporary_created: usize,
    /// The face node of a partial re-mesh.
    pub(crate) tip_node: Option<u32>,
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

/// Edge parameter within which a new edge point is the edge's end vertex: a point closer
/// would leave a sliver in the triangle across, which the crack-tip re-mesh cannot
/// triangulate (seen with the oblique loop on the polyp).
const VERTEX_SNAP: f32 = 0.01;

/// The vertex a path point is, after [`VERTEX_SNAP`].
pub(crate) fn snapped_vertex(p: PathPoint) -> Option<u8> {
    match p {
        PathPoint::Vertex(v) => Some(v),
        PathPoint::Edge { edge, t } if t < VERTEX_SNAP => Some(edge),
        PathPoint::Edge { edge, t } if t > 1.0 - VERTEX_SNAP => Some((edge + 1) % 3),
        PathPoint::Edge { .. } => None,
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
            PathPoint::Edge { .. } if let Some(v) = snapped_vertex(p) => orig.corners[v as usize],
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
        AlongEdge { path: Vec<u32> },
    }
    let shape = match case {
        TriangleCase::AlongEdge { edge } => {
            let (u, v) = (orig.corners[edge as usize], orig.corners[(edge as usize + 1) % 3]);
            if obj.topology().edge_id(u, v).is_none() {
                return Err(CutError::NotARemesh { key, case });
            }
            // Nothing is re-meshed: the edge joins the cut and its ends may open.
            pl.plan.removed.clear();
            Shape::AlongEdge { path: vec![u, v] }
        }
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
                if poly.len() < 3 {
                    // The cut runs along this part of the boundary: nothing on this side.
                    continue;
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
        Shape::AlongEdge { path } => pl.add_cut_edge(path[0], path[1]),
    }
    let tri_flags = ElementFlags::from_bits_retain(
        orig.flags.bits() & !ElementFlags::TEMPORARY.bits() & 0b1000_0011 | ElementFlags::CUT_CREATED.bits(),
    );
    for t in out_tris {
        pl.plan.inserted.push((t, tri_flags));
        pl.plan.permanent_created += 1;
    }

    // 3. Neighbours across new edge points: re-mesh them temporarily to contain them.
    plan_neighbours(&mut pl, key, &orig.corners, &lp, &new_edge_points)?;

    // 4. Duplicate the path's boundary nodes where the cut separates their fan.
    let path_nodes: Vec<u32> = match &shape {
        Shape::Complete { path } | Shape::AlongEdge { path } => path.clone(),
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

/// Checks a plan: every planned triangle non-degenerate, indices in range, masses finite.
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
        if repeated || t.iter().any(|&n| n >= limit) || area.is_nan() || area <= 1e-12 * l2 {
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
pub(crate) fn apply(
    plan: Plan,
    obj: &mut DeformableObject,
    state: &mut CutState,
) -> (RemeshOutcome, Vec<(usize, u32)>) {
    let outcome;
    let mut transfer = Vec::new();
    // What changed, for a local patch of the topology instead of a rebuild.
    let mut topo_removed: Vec<(usize, [u32; 3])> = Vec::new();
    let mut topo_inserted: Vec<(usize, [u32; 3])> = Vec::new();
    {
        let parts = obj.parts_mut();
        let nodes = parts.nodes;
        for nn in &plan.new_nodes {
            let init = match nn.source {
                NewSource::Interp { corners, bary } => {
                    let w = bary.to_array();
                    let mix =
                        |col: &[Vec3]| -> Vec3 { (0..3).map(|k| col[corners[k] as usize] * w[k]).sum() };
                    // A point of a layered surface's second layer is in that layer (its
                    // triangle's corners all are).
                    let second = NodeFlags::SECOND_LAYER;
                    let layer = if nodes.flags()[corners[0] as usize].contains(second) {
                        second
                    } else {
                        NodeFlags::NONE
                    };
                    NodeInit {
                        position: mix(nodes.positions()),
                        velocity: mix(nodes.velocities()),
                        rest: mix(nodes.rest_positions()),
                        mass: 0.0,
                        uv: nodes
                            .uvs()
                            .map(|uv| (0..3).map(|k| uv[corners[k] as usize] * w[k]).sum::<Vec2>()),
                        flags: nn.flags | layer,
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
                        flags: nodes.flags()[i] | nn.flags,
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
            if tris.is_alive(s) {
                topo_removed.push((s, tris.get(s)));
            }
            tris.remove(s);
        }
        let mut slots = Vec::with_capacity(plan.inserted.len());
        for &(t, f) in &plan.inserted {
            let slot = tris.insert(t, f);
            topo_inserted.push((slot, t));
            slots.push(slot);
        }
        for (&s, &t) in &plan.modified {
            topo_removed.push((s, tris.get(s)));
            topo_inserted.push((s, t));
            tris.replace(s, t);
        }
        let springs = parts.springs;
        for &(s, e) in &plan.springs_reattach {
            springs.endpoints_mut()[s] = e;
        }
        for &(e, l, ref m) in &plan.springs_add {
            springs.push(NodeId(e[0]), NodeId(e[1]), l, m);
        }
        // A handful of springs out of the whole set: a sorted list beats hashing every id.
        let mut gone: Vec<usize> = plan.springs_remove.clone();
        gone.sort_unstable();
        gone.dedup();
        if !gone.is_empty() {
            springs.retain(|id| gone.binary_search(&id.index()).is_err());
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
    obj.patch_topology(&topo_removed, &topo_inserted);
    (outcome, transfer)
}
