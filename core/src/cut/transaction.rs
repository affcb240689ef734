//! The object update of one re-mesh, as one transaction: the planner plans everything
//! (new nodes, triangles to remove, insert and relabel, springs to add, remove and
//! re-attach, the neighbours' temporary re-mesh, node duplications, masses) and validates
//! the plan (`cut::planner`), then `apply` applies it. A plan that fails
//! validation is dropped and the object is exactly as before; the error names the
//! primitive and why.

use glam::{Vec2, Vec3};

use crate::cut::crack_tip::{Piece, TempGroup};
pub use crate::cut::plan_types::{CutError, CutState};
use crate::cut::plan_types::{NewNode, NewSource, Plan, PlannedGroup};
use crate::ids::NodeId;
use crate::mesh::elements::TriangleSet;
use crate::mesh::nodes::{NodeFlags, NodeInit, NodeSet};
use crate::mesh::object::DeformableObject;
use crate::mesh::springs::SpringSet;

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

/// Applies a validated plan to the object and the cutter state.
pub(crate) fn apply(
    plan: Plan,
    obj: &mut DeformableObject,
    state: &mut CutState,
) -> (RemeshOutcome, Vec<(usize, u32)>) {
    // What changed, for a local patch of the topology instead of a rebuild.
    let mut patch = TopologyPatch::default();
    let parts = obj.parts_mut();
    apply_nodes(&plan, parts.nodes);
    let slots = apply_triangles(&plan, parts.triangles, &mut patch);
    apply_springs(&plan, parts.springs);
    // Cutter state: groups, then cut edges.
    let transfer = apply_groups(&plan, state, &slots);
    for e in &plan.cut_remove {
        state.cut_edges.remove(e);
    }
    for e in &plan.cut_add {
        state.cut_edges.insert(*e);
    }
    let outcome = RemeshOutcome::of(plan, slots);
    obj.patch_topology(&patch.removed, &patch.inserted);
    (outcome, transfer)
}

impl RemeshOutcome {
    /// What applying `plan` changed, its inserted triangles now in `slots`.
    fn of(plan: Plan, slots: Vec<usize>) -> Self {
        Self {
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
            removed_triangles: plan.removed,
            inserted_triangles: slots,
        }
    }
}

/// The triangles one re-mesh removed and inserted (slot, nodes), for
/// [`DeformableObject::patch_topology`]; a relabelled slot is in both.
#[derive(Default)]
struct TopologyPatch {
    removed: Vec<(usize, [u32; 3])>,
    inserted: Vec<(usize, [u32; 3])>,
}

/// Pushes the plan's new nodes, then sets its masses and node flags.
fn apply_nodes(plan: &Plan, nodes: &mut NodeSet) {
    for nn in &plan.new_nodes {
        let init = node_init(nodes, nn);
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
}

/// The fields of planned node `nn` (mass zero: the plan's masses set it).
fn node_init(nodes: &NodeSet, nn: &NewNode) -> NodeInit {
    match nn.source {
        NewSource::Interp { corners, bary } => interp_init(nodes, corners, bary, nn.flags),
        NewSource::Copy(src) => NodeInit::copy_of(nodes, src as usize, nn.flags),
    }
}

/// The fields of a node interpolated at `bary` in the triangle `corners` (flags `flags`,
/// and the corners' layer).
fn interp_init(nodes: &NodeSet, corners: [u32; 3], bary: Vec3, flags: NodeFlags) -> NodeInit {
    let w = bary.to_array();
    let mix = |col: &[Vec3]| -> Vec3 { (0..3).map(|k| col[corners[k] as usize] * w[k]).sum() };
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
        flags: flags | layer,
    }
}

/// Removes, inserts and relabels the plan's triangles, recording each in `patch`; the
/// slots the inserted ones got, in plan order.
fn apply_triangles(plan: &Plan, tris: &mut TriangleSet, patch: &mut TopologyPatch) -> Vec<usize> {
    for &s in &plan.removed {
        if tris.is_alive(s) {
            patch.removed.push((s, tris.get(s)));
        }
        tris.remove(s);
    }
    let mut slots = Vec::with_capacity(plan.inserted.len());
    for &(t, f) in &plan.inserted {
        let slot = tris.insert(t, f);
        patch.inserted.push((slot, t));
        slots.push(slot);
    }
    for (&s, &t) in &plan.modified {
        patch.removed.push((s, tris.get(s)));
        patch.inserted.push((s, t));
        tris.replace(s, t);
    }
    slots
}

/// Re-attaches, adds and removes the plan's springs (in that order).
fn apply_springs(plan: &Plan, springs: &mut SpringSet) {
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
}

/// Drops the re-meshed group and the groups the plan replaces, and records its new
/// crack-tip groups (pieces in `slots`); the (slot, group) pairs whose record moves
/// from a plain triangle to its new group.
fn apply_groups(plan: &Plan, state: &mut CutState, slots: &[usize]) -> Vec<(usize, u32)> {
    if let Some(g) = plan.main_group {
        remove_group(state, g);
    }
    let mut transfer = Vec::new();
    for pg in &plan.groups {
        if let Some(g) = pg.replaces {
            remove_group(state, g);
        }
        let id = pg.replaces.unwrap_or_else(|| {
            state.next_group += 1;
            state.next_group - 1
        });
        insert_group(state, id, pg, slots);
        if let Some(s) = pg.from_slot {
            transfer.push((s, id));
        }
    }
    transfer
}

/// Removes group `g` (if it exists) and its pieces' slot entries.
fn remove_group(state: &mut CutState, g: u32) {
    if let Some(grp) = state.groups.remove(&g) {
        for p in grp.pieces {
            state.piece_group.remove(&p.slot);
        }
    }
}

/// Records planned group `pg` as group `id`, its pieces in the inserted `slots`.
fn insert_group(state: &mut CutState, id: u32, pg: &PlannedGroup, slots: &[usize]) {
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
}
