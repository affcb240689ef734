//! The planner of one re-mesh: from a record's case to a validated [`Plan`], without
//! touching anything. Its stages: path points become nodes, the original is triangulated
//! along the path, the neighbours across new edge points are re-meshed around their crack
//! tips ([`crate::cut::neighbours`]), the path's nodes are duplicated where the cut
//! separates their fan, then springs and masses are planned and the whole plan checked.

use std::collections::BTreeMap;

use glam::Vec3;

use crate::cut::crack_tip::Tip;
use crate::cut::mass::plan_masses;
use crate::cut::neighbours::plan_neighbours;
use crate::cut::plan_types::{CutError, CutState, NewSource, Plan, TriRef};
use crate::cut::record::RecordKey;
use crate::cut::springs::plan_springs;
use crate::cut::triangle_cases::{PathPoint, TriangleCase};
use crate::cut::triangulate::{TriangleFrame, cross2};
use crate::cut::workspace::{PlanWorkspace, PolyVert, TIP_SNAP, boundary_loop, fan_components, resolve};
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::NodeFlags;
use crate::mesh::object::DeformableObject;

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
    let mut pl = PlanWorkspace {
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
    let mut boundary_node = |pl: &mut PlanWorkspace<'_>, p: PathPoint| -> u32 {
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
fn validate(pl: &PlanWorkspace<'_>, key: RecordKey) -> Result<(), CutError> {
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
