//! The crack-tip re-mesh, planned: the triangles across a re-mesh's new edge points are
//! re-meshed temporarily into pieces that contain those points (a [`TempGroup`] each; see
//! [`crate::cut::crack_tip`] for the groups and why), and an opened cut's other lip gets
//! its own copy of a point on its rim.

use std::collections::BTreeMap;

use glam::{Vec2, Vec3};

use crate::cut::crack_tip::{Tip, edge_of_bary};
use crate::cut::plan_types::{CutError, NewSource, PlannedGroup};
use crate::cut::record::RecordKey;
use crate::cut::triangulate::{TriangleFrame, ear_clip};
use crate::cut::workspace::{
    PlanWorkspace, PolyVert, boundary_loop, excluded_flags, on_edges, resolve, sorted2,
};
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::NodeFlags;

/// The other lip of an opened cut at boundary edge `a–b`: a live triangle (not removed
/// by the plan) with a boundary edge `a'–b'` whose ends coincide with `a` and `b` at rest
/// (copies of them, or `a` or `b` itself where the cut ends at a crack tip), returned as
/// (slot, `a'`, `b'`). The candidates for `a'` come from the cutter's [`RestIndex`]
/// (local: the copies of `a`), not from a scan of every node.
fn twin_lip(pl: &PlanWorkspace<'_>, a: u32, b: u32) -> Option<(usize, u32, u32)> {
    let obj = pl.obj;
    let n = obj.nodes().len() as u32;
    if a >= n || b >= n {
        return None;
    }
    let rest = obj.nodes().rest_positions();
    let (ra, rb) = (rest[a as usize], rest[b as usize]);
    let tol2 = 1e-10 * (ra - rb).length_squared();
    let at = |x: u32, r: Vec3| (rest[x as usize] - r).length_squared() <= tol2;
    let topo = obj.topology();
    for c in pl.state.rest_index.at(ra).iter().copied().filter(|&c| c < n) {
        for s in pl.current_fan(c) {
            if pl.is_removed(s) {
                continue;
            }
            let t = obj.triangles().get(s);
            for k in 0..3 {
                let (x, y) = (t[k], t[(k + 1) % 3]);
                let (eu, ev) = if x == c && at(y, rb) {
                    (x, y)
                } else if y == c && at(x, rb) {
                    (y, x)
                } else {
                    continue;
                };
                if sorted2(eu, ev) == sorted2(a, b) {
                    continue;
                }
                let boundary = topo
                    .edge_id(eu, ev)
                    .is_some_and(|id| topo.edge_elements().row(id).len() == 1);
                if boundary {
                    return Some((s, eu, ev));
                }
            }
        }
    }
    None
}

/// Plans the temporary re-mesh of the triangles across the new edge points of a re-mesh.
pub(crate) fn plan_neighbours(
    pl: &mut PlanWorkspace<'_>,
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
        // The triangle across, its edge (`eu` at `u`, `ev` at `v`) and the node the new
        // point is there.
        let (s, eu, ev, node) = match others.as_slice() {
            [] => {
                // A boundary edge. If it is one lip of an opened cut, the other lip lies
                // on it at rest: that lip gets a copy of the point too (its own node, the
                // cut stays open), or the point would hang inside the other lip's edge
                // (a T-junction). Dynamics move the lips apart, so a tool may cross one
                // and not the other.
                let Some((s, eu, ev)) = twin_lip(pl, u.node, v.node) else {
                    continue;
                };
                let c = pl.new_node(NewSource::Copy(np.node), NodeFlags::CUT_CREATED);
                if pl.cut_edges.remove(&sorted2(eu, ev)) {
                    pl.plan.cut_remove.push(sorted2(eu, ev));
                    pl.add_cut_edge(eu, c);
                    pl.add_cut_edge(c, ev);
                }
                (s, eu, ev, c)
            }
            [s] => (*s, u.node, v.node, np.node),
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
                    .find(|&j| sorted2(nodes[j], nodes[(j + 1) % 3]) == sorted2(eu, ev))
                    .unwrap();
                let t = if nodes[j] == eu { f } else { 1.0 - f };
                Tip {
                    edge: j as u8,
                    t,
                    node,
                }
            }
            RecordKey::Group(g) => {
                let piece = pl.state.groups[&g].piece(s).copied().ok_or(CutError::Topology {
                    key,
                    why: "a piece is not in its group",
                })?;
                let lu = nodes.iter().position(|&x| x == eu).unwrap();
                let lv = nodes.iter().position(|&x| x == ev).unwrap();
                let b = piece.bary[lu].lerp(piece.bary[lv], f);
                let (edge, t) = edge_of_bary(b).ok_or(CutError::Topology {
                    key,
                    why: "a neighbour's edge is internal to its group",
                })?;
                Tip { edge, t, node }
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
            let flags = excluded_flags(on) | (orig.flags & ElementFlags::CUT_SURFACE);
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
