//! Applying a validated plan to the object at once: nodes, masses, tets and springs
//! written, groups re-slotted, crack-front flags set, and the topology and boundary
//! patched locally (or re-derived whole).

use std::collections::HashMap;

use glam::Vec3;

use super::{NewNode, PlannedGroup, ReadyPlan, Source, TetRef, VolumeRemeshOutcome, sorted3};
use crate::cut::volume::record::{TetGroup, VolumeCutState};
use crate::ids::{INVALID, NodeId, SpringId};
use crate::mesh::TetSet;
use crate::mesh::elements::ElementFlags;
use crate::mesh::nodes::{NodeFlags, NodeInit, NodeSet};
use crate::mesh::object::DeformableObject;
use crate::mesh::springs::{SpringMaterial, SpringSet};
use crate::mesh::topology::{BoundaryChange, SpringEdit, VolumePatch};

impl ReadyPlan {
    /// Applies the plan to the object and returns the new state and what changed. The
    /// topology and boundary are patched locally, or re-derived whole when
    /// `full_rebuild` (the way before the local patch, kept for benches and tests).
    pub(crate) fn apply(
        mut self,
        obj: &mut DeformableObject,
        full_rebuild: bool,
    ) -> (VolumeCutState, VolumeRemeshOutcome) {
        let mut removed: Vec<usize> = self.removed.clone();
        removed.sort_unstable();
        removed.dedup();
        let written = self.write(obj, &removed, full_rebuild);
        self.reslot_groups(obj.tets().unwrap(), &written.slot_of);
        self.flag_crack_front(obj);
        let boundary = self.patch_boundary(obj, &written, full_rebuild);
        let inserted: Vec<usize> = written.slot_of.iter().flatten().copied().collect();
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
        (self.state, outcome)
    }

    /// Writes the new nodes, masses, tets (`removed`: the removed slots, sorted) and
    /// springs into the object's sets.
    fn write(&mut self, obj: &mut DeformableObject, removed: &[usize], full_rebuild: bool) -> Written {
        let material = *obj.material();
        let mut written = Written {
            slot_of: vec![None; self.new_tets.len()],
            removed_nodes: Vec::with_capacity(removed.len()),
            inserted_nodes: Vec::with_capacity(self.new_tets.len()),
            spring_edits: Vec::new(),
            first_added: 0,
        };
        let parts = obj.parts_mut();
        let nodes = parts.nodes;
        debug_assert_eq!(nodes.len() as u32, self.base);
        for nn in &self.new_nodes {
            let init = node_init(nodes, nn);
            nodes.push(init);
        }
        for &(n, m) in &self.masses {
            nodes.set_mass(NodeId(n), m);
        }
        self.write_tets(parts.tets.expect("a volume"), removed, &mut written);
        self.write_springs(parts.springs, &material, full_rebuild, &mut written);
        written
    }

    /// Removes the planned springs (by swap removal, recording the edits in `written`,
    /// or in place when `full_rebuild`) and adds the new ones.
    fn write_springs(
        &self,
        springs: &mut SpringSet,
        material: &SpringMaterial,
        full_rebuild: bool,
        written: &mut Written,
    ) {
        let mut gone = self.springs_remove.clone();
        gone.sort_unstable();
        gone.dedup();
        if full_rebuild {
            if !gone.is_empty() {
                springs.retain(|id| gone.binary_search(&id.index()).is_err());
            }
        } else {
            written.spring_edits = swap_remove_springs(springs, &gone);
        }
        written.first_added = springs.len() as u32;
        for &(e, l) in &self.springs_add {
            springs.push(NodeId(e[0]), NodeId(e[1]), l, material);
        }
    }

    /// Removes the `removed` tet slots and inserts the live new tets, recording both
    /// and the slot of each new tet in `written`.
    fn write_tets(&mut self, tets: &mut TetSet, removed: &[usize], written: &mut Written) {
        let state = &mut self.state;
        for &s in removed {
            written.removed_nodes.push((s, tets.get(s)));
            tets.remove(s);
            state.excluded.clear_slot(s as u32);
            state.piece_group.remove(&s);
        }
        for (i, t) in self.new_tets.iter().enumerate() {
            if t.alive {
                let slot = tets.insert(t.nodes, t.flags);
                written.slot_of[i] = Some(slot);
                written.inserted_nodes.push((slot, t.nodes));
                state.excluded.clear_slot(slot as u32);
            }
        }
    }

    /// Groups: pieces as slots (`slot_of` each new tet), excluded internal features, in
    /// id order.
    fn reslot_groups(&mut self, tets: &TetSet, slot_of: &[Option<usize>]) {
        let mut groups: Vec<(u32, PlannedGroup)> = std::mem::take(&mut self.groups).into_iter().collect();
        groups.sort_by_key(|g| g.0);
        for (g, entry) in groups {
            reslot_group(&mut self.state, tets, g, entry, slot_of);
        }
    }

    /// Crack-front flags: a candidate whose star stayed whole is a front node.
    fn flag_crack_front(&self, obj: &mut DeformableObject) {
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

    /// Patches the topology and boundary for the `written` change (or re-derives them
    /// whole when `full_rebuild`: then `None`).
    fn patch_boundary(
        &self,
        obj: &mut DeformableObject,
        written: &Written,
        full_rebuild: bool,
    ) -> Option<BoundaryChange> {
        let state = &self.state;
        if full_rebuild {
            obj.rebuild_topology();
            obj.rebuild_boundary();
            flag_cut_faces(obj, state);
            return None;
        }
        let patch = VolumePatch {
            removed_tets: &written.removed_nodes,
            inserted_tets: &written.inserted_nodes,
            spring_edits: &written.spring_edits,
            first_added_spring: written.first_added,
        };
        obj.patch_volume(&patch, |f| state.cut_faces.contains(&f).then_some(CUT_FACE_FLAGS))
    }
}

/// What writing a plan into the object's sets left for the groups and the topology
/// patch.
struct Written {
    /// The slot of each new tet (`None`: not inserted).
    slot_of: Vec<Option<usize>>,
    /// Removed slots with their nodes.
    removed_nodes: Vec<(usize, [u32; 4])>,
    /// Inserted slots with their nodes.
    inserted_nodes: Vec<(usize, [u32; 4])>,
    /// Spring removals and moves (empty for a full rebuild).
    spring_edits: Vec<SpringEdit>,
    /// The id of the first added spring.
    first_added: u32,
}

/// The initial values of new node `nn`, from the nodes it is made of.
fn node_init(nodes: &NodeSet, nn: &NewNode) -> NodeInit {
    match nn.source {
        Source::Lerp { a, b, t } => lerp_init(nodes, (a as usize, b as usize), t, nn.rest),
        Source::Combo { n, w } => combo_init(nodes, n, w, nn.rest),
        Source::Copy(p) => NodeInit::copy_of(nodes, p as usize, NodeFlags::CUT_CREATED),
    }
}

/// A node at `t` between nodes `a` and `b`.
fn lerp_init(nodes: &NodeSet, (a, b): (usize, usize), t: f32, rest: Vec3) -> NodeInit {
    NodeInit {
        position: nodes.positions()[a].lerp(nodes.positions()[b], t),
        velocity: nodes.velocities()[a].lerp(nodes.velocities()[b], t),
        rest,
        mass: 0.0,
        uv: nodes.uvs().map(|uv| uv[a].lerp(uv[b], t)),
        flags: NodeFlags::CUT_CREATED,
    }
}

/// A node combining nodes `n` with weights `w`.
fn combo_init(nodes: &NodeSet, n: [u32; 4], w: [f32; 4], rest: Vec3) -> NodeInit {
    let mix = |col: &[Vec3]| (0..4).map(|k| col[n[k] as usize] * w[k]).sum::<Vec3>();
    NodeInit {
        position: mix(nodes.positions()),
        velocity: mix(nodes.velocities()),
        rest,
        mass: 0.0,
        uv: nodes
            .uvs()
            .map(|uv| (0..4).map(|k| uv[n[k] as usize] * w[k]).sum()),
        flags: NodeFlags::CUT_CREATED,
    }
}

/// Re-slots group `g` as planned (`entry`; `None`: dissolved): its old pieces released,
/// its live pieces (`slot_of` each new tet) recorded with their excluded features.
fn reslot_group(
    state: &mut VolumeCutState,
    tets: &TetSet,
    g: u32,
    entry: PlannedGroup,
    slot_of: &[Option<usize>],
) {
    release_group(state, g);
    let Some((corners, pieces)) = entry else {
        state.centers.remove(&g);
        return;
    };
    let slots = live_slots(&pieces, tets, slot_of);
    if slots.is_empty() {
        state.centers.remove(&g);
        return;
    }
    for &s in &slots {
        state.piece_group.insert(s, g);
        let mask = state.piece_mask(&corners, &tets.get(s));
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

/// Removes group `g`'s old record and its pieces' claims on their slots.
fn release_group(state: &mut VolumeCutState, g: u32) {
    if let Some(old) = state.groups.remove(&g) {
        for s in old.pieces {
            if state.piece_group.get(&s) == Some(&g) {
                state.piece_group.remove(&s);
            }
        }
    }
}

/// The slots of the live `pieces` (`slot_of` each new tet).
fn live_slots(pieces: &[TetRef], tets: &TetSet, slot_of: &[Option<usize>]) -> Vec<usize> {
    pieces
        .iter()
        .filter_map(|&r| match r {
            TetRef::Slot(s) => tets.is_alive(s).then_some(s),
            TetRef::New(i) => slot_of[i],
        })
        .collect()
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
