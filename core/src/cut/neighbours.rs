//! The crack-tip re-mesh, planned: the triangles across a re-mesh's new edge points are
//! re-meshed temporarily into pieces that contain those points (a
//! [`TempGroup`](crate::cut::crack_tip::TempGroup) each; see [`crate::cut::crack_tip`]
//! for the groups and why), and an opened cut's other lip gets its own copy of a point on
//! its rim.

use std::collections::BTreeMap;

use glam::Vec2;

use crate::cut::crack_tip::{Tip, edge_of_bary};
use crate::cut::plan_types::{CutError, NewSource, PlannedGroup};
use crate::cut::record::RecordKey;
use crate::cut::triangulate::{TriangleFrame, ear_clip};
use crate::cut::workspace::{
    PlanWorkspace, PolyVert, boundary_loop, excluded_flags, on_edges, resolve, sorted2,
};
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::NodeFlags;
use crate::mesh::object::DeformableObject;

/// Plans the temporary re-mesh of the triangles across the new edge points of a re-mesh
/// (`lp`: the re-meshed original's boundary loop).
pub(crate) fn plan_neighbours(
    pl: &mut PlanWorkspace<'_>,
    key: RecordKey,
    lp: &[PolyVert],
    new_points: &[Tip],
) -> Result<(), CutError> {
    // neighbour key → tips to add (in the neighbour's numbering).
    let mut work: BTreeMap<RecordKey, Vec<Tip>> = BTreeMap::new();
    for np in new_points {
        if let Some((nk, tip)) = neighbour_tip(pl, key, lp, np)? {
            work.entry(nk).or_default().push(tip);
        }
    }
    for (nk, new_tips) in work {
        plan_temporary_group(pl, key, nk, new_tips)?;
    }
    Ok(())
}

/// The triangle across new edge point `np`, its edge (`eu` at the point's loop
/// neighbour `u`, `ev` at `v`) and the node the new point is there.
struct Across {
    slot: usize,
    eu: u32,
    ev: u32,
    node: u32,
}

/// The neighbour across new edge point `np` and the tip the point is there (in the
/// neighbour's numbering); `None` on an open boundary. A cut edge `u–v` the point lies
/// on is split at it.
fn neighbour_tip(
    pl: &mut PlanWorkspace<'_>,
    key: RecordKey,
    lp: &[PolyVert],
    np: &Tip,
) -> Result<Option<(RecordKey, Tip)>, CutError> {
    let m = lp.len();
    let i = lp.iter().position(|v| v.node == np.node).unwrap();
    let (u, v) = (lp[(i + m - 1) % m], lp[(i + 1) % m]);
    let k = np.edge as usize;
    let (tu, tv) = (u.bary.to_array()[(k + 1) % 3], v.bary.to_array()[(k + 1) % 3]);
    let f = (np.t - tu) / (tv - tu);
    pl.split_cut_edge(u.node, v.node, np.node);
    let Some(across) = edge_across(pl, key, u.node, v.node, np.node)? else {
        return Ok(None);
    };
    let nk = pl.state.key_of_slot(across.slot);
    let tip = tip_in_neighbour(pl, key, nk, &across, f)?;
    Ok(Some((nk, tip)))
}

/// The triangle across edge `u–v` of the original, where the new edge point is node
/// `point`: the one other triangle on the edge, or on a boundary edge the other lip of an
/// opened cut ([`other_lip`]), if any.
fn edge_across(
    pl: &mut PlanWorkspace<'_>,
    key: RecordKey,
    u: u32,
    v: u32,
    point: u32,
) -> Result<Option<Across>, CutError> {
    let topo = pl.obj.topology();
    let Some(eid) = topo.edge_id(u, v) else {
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
    match others.as_slice() {
        [] => Ok(other_lip(pl, u, v, point)),
        [s] => Ok(Some(Across {
            slot: *s,
            eu: u,
            ev: v,
            node: point,
        })),
        _ => Err(CutError::Topology {
            key,
            why: "a cut edge is shared by more than two triangles",
        }),
    }
}

/// A boundary edge `u–v`: if it is one lip of an opened cut, the other lip lies on it at
/// rest, and that lip gets a copy of `point` too (its own node, the cut stays open), or
/// the point would hang inside the other lip's edge (a T-junction). Dynamics move the lips
/// apart, so a tool may cross one and not the other.
fn other_lip(pl: &mut PlanWorkspace<'_>, u: u32, v: u32, point: u32) -> Option<Across> {
    let (slot, eu, ev) = twin_lip(pl, u, v)?;
    let c = pl.new_node(NewSource::Copy(point), NodeFlags::CUT_CREATED);
    pl.split_cut_edge(eu, ev, c);
    Some(Across {
        slot,
        eu,
        ev,
        node: c,
    })
}

/// The tip the new point is in neighbour `nk` (`f`: its parameter from `across.eu` to
/// `across.ev`): on the triangle's own edge, or mapped through the piece to the group's
/// original edge.
fn tip_in_neighbour(
    pl: &PlanWorkspace<'_>,
    key: RecordKey,
    nk: RecordKey,
    across: &Across,
    f: f32,
) -> Result<Tip, CutError> {
    let &Across {
        slot: s,
        eu,
        ev,
        node,
    } = across;
    let nodes = pl.obj.triangles().get(s);
    match nk {
        RecordKey::Triangle(_) => {
            let j = (0..3)
                .find(|&j| sorted2(nodes[j], nodes[(j + 1) % 3]) == sorted2(eu, ev))
                .unwrap();
            let t = if nodes[j] == eu { f } else { 1.0 - f };
            Ok(Tip {
                edge: j as u8,
                t,
                node,
            })
        }
        RecordKey::Group(g) => tip_in_piece(pl, key, g, across, f),
    }
}

/// [`tip_in_neighbour`] for a piece of group `g`: the point mapped through the piece to
/// the original's edge it lies on.
fn tip_in_piece(
    pl: &PlanWorkspace<'_>,
    key: RecordKey,
    g: u32,
    across: &Across,
    f: f32,
) -> Result<Tip, CutError> {
    let &Across {
        slot: s,
        eu,
        ev,
        node,
    } = across;
    let nodes = pl.obj.triangles().get(s);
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
    Ok(Tip { edge, t, node })
}

/// Plans neighbour `nk` re-meshed temporarily, as a crack-tip group, around its tips
/// and `new_tips`: its pieces replace it (or its old pieces).
fn plan_temporary_group(
    pl: &mut PlanWorkspace<'_>,
    key: RecordKey,
    nk: RecordKey,
    new_tips: Vec<Tip>,
) -> Result<(), CutError> {
    let orig = resolve(pl.obj, pl.state, nk)?;
    let mut tips = orig.tips.clone();
    tips.extend(new_tips);
    let lp = boundary_loop(orig.corners, &tips);
    let local = triangulate_neighbour(pl.obj, key, orig.corners, &lp)?;
    let mut group = PlannedGroup {
        replaces: nk.group(),
        from_slot: nk.triangle(),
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
    Ok(())
}

/// The triangulation (indices into `lp`) of a neighbour with corners `corners` and
/// boundary loop `lp`, in its rest frame.
fn triangulate_neighbour(
    obj: &DeformableObject,
    key: RecordKey,
    corners: [u32; 3],
    lp: &[PolyVert],
) -> Result<Vec<[usize; 3]>, CutError> {
    let rest = obj.nodes().rest_positions();
    let frame = TriangleFrame::new(corners.map(|c| rest[c as usize])).ok_or(CutError::Topology {
        key,
        why: "a neighbour is degenerate at rest",
    })?;
    let pts: Vec<Vec2> = lp.iter().map(|v| frame.local(v.bary)).collect();
    ear_clip(&pts).ok_or(CutError::Triangulation {
        key,
        what: "neighbour around a crack tip",
    })
}

/// The other lip of an opened cut at boundary edge `a–b`: a live triangle (not removed
/// by the plan) with a boundary edge `a'–b'` whose ends coincide with `a` and `b` at rest
/// (copies of them, or `a` or `b` itself where the cut ends at a crack tip), returned as
/// (slot, `a'`, `b'`). The candidates for `a'` come from the cutter's
/// [`RestIndex`](crate::cut::crack_tip::RestIndex) (local: the copies of `a`), not from a
/// scan of every node.
fn twin_lip(pl: &PlanWorkspace<'_>, a: u32, b: u32) -> Option<(usize, u32, u32)> {
    let obj = pl.obj;
    let n = obj.nodes().len() as u32;
    if a >= n || b >= n {
        return None;
    }
    let rest = obj.nodes().rest_positions();
    let (ra, rb) = (rest[a as usize], rest[b as usize]);
    let tol2 = 1e-10 * (ra - rb).length_squared();
    let at_b = |x: u32| (rest[x as usize] - rb).length_squared() <= tol2;
    for c in pl.state.rest_index.at(ra).iter().copied().filter(|&c| c < n) {
        for s in pl.current_fan(c) {
            if pl.is_removed(s) {
                continue;
            }
            if let Some((eu, ev)) = lip_edge(obj, obj.triangles().get(s), c, sorted2(a, b), at_b) {
                return Some((s, eu, ev));
            }
        }
    }
    None
}

/// The boundary edge of triangle `t` from node `c` to a node at `b`'s rest position
/// (`at_b`), other than `ab` itself, as (the end at `c`, the end at `b`).
fn lip_edge(
    obj: &DeformableObject,
    t: [u32; 3],
    c: u32,
    ab: [u32; 2],
    at_b: impl Fn(u32) -> bool,
) -> Option<(u32, u32)> {
    let topo = obj.topology();
    for k in 0..3 {
        let (x, y) = (t[k], t[(k + 1) % 3]);
        let (eu, ev) = if x == c && at_b(y) {
            (x, y)
        } else if y == c && at_b(x) {
            (y, x)
        } else {
            continue;
        };
        if sorted2(eu, ev) == ab {
            continue;
        }
        let boundary = topo
            .edge_id(eu, ev)
            .is_some_and(|id| topo.edge_elements().row(id).len() == 1);
        if boundary {
            return Some((eu, ev));
        }
    }
    None
}
