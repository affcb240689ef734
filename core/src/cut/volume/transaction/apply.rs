//! Applying a validated plan to the object at once: nodes, masses, tets and springs
//! written, groups re-slotted, crack-front flags set, and the topology and boundary
//! patched locally (or re-derived whole).

use std::collections::HashMap;

use glam::Vec3;

use super::{PlannedGroup, ReadyPlan, Source, TetRef, VolumeRemeshOutcome, sorted3};
use crate::cut::volume::record::{TetGroup, VolumeCutState};
use crate::ids::{INVALID, NodeId, SpringId};
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::{NodeFlags, NodeInit};
use crate::mesh::object::DeformableObject;
use crate::mesh::springs::SpringSet;
use crate::mesh::topology::{SpringEdit, VolumePatch};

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
