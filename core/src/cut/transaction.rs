//! The object update of one re-mesh, as one transaction: the planner plans everything
//! (new nodes, triangles to remove, insert and relabel, springs to add, remove and
//! re-attach, the neighbours' temporary re-mesh, node duplications, masses) and validates
//! the plan ([`crate::cut::planner`]), then [`apply`] applies it. A plan that fails
//! validation is dropped and the object is exactly as before; the error names the
//! primitive and why.

use glam::{Vec2, Vec3};

use crate::cut::crack_tip::{Piece, TempGroup};
pub use crate::cut::plan_types::{CutError, CutState};
use crate::cut::plan_types::{NewSource, Plan};
use crate::ids::NodeId;
use crate::mesh::nodes::{NodeFlags, NodeInit};
use crate::mesh::object::DeformableObject;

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
