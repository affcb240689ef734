//! The volume cutter: cut records per original tet in contact, fed the swept hits of
//! each step, re-meshing every tet the tool has left (non-progressive) in one
//! transaction per step; and [`ObjectCutter`], one cutter per object whatever its kind.
//!
//! # Examples
//! ```
//! use incise_core::cut::CutParameters;
//! use incise_core::cut::volume::{VolumeCutter, check_conforming_volume, sweep_hits_volume, volume_components};
//! use incise_core::mesh::VolumeBuilder;
//! use incise_core::scene::procedural::tet_block;
//! use glam::Vec3;
//! let m = tet_block(4, 1.0);
//! let mut obj = VolumeBuilder::new(m.positions, m.tets).build().unwrap();
//! let mut cutter = VolumeCutter::new(CutParameters::default());
//! // A blade longer than the block, swept along +x through the plane y = 0.53.
//! let edge = |x: f32| (Vec3::new(x, 0.53, 1.2), Vec3::new(x, 0.53, -0.2));
//! for i in 0..30 {
//!     let (a, b) = (edge(-0.1 + i as f32 * 0.05), edge(-0.05 + i as f32 * 0.05));
//!     let hits = sweep_hits_volume(&obj, cutter.excluded(), a, b);
//!     cutter.step(&mut obj, &hits, Vec3::Y);
//! }
//! cutter.finish(&mut obj);
//! obj.assert_well_formed();
//! check_conforming_volume(&obj).unwrap();
//! assert_eq!(volume_components(&obj), 2);
//! ```

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use glam::Vec3;

use crate::collision::node_path::TetEndPierce;
use crate::collision::{ExcludedFeatures, SweptHit};
use crate::cut::cutter::{CutCounters, CutOutcome, CutParameters, SurfaceCutter};
use crate::cut::record::CutHit;
use crate::cut::triangle_cases::SkipReason;
use crate::cut::volume::record::{TetRecord, VolumeCutState, VolumeKey, add_end, add_hit};
use crate::cut::volume::tet_cases::{PartialKind, TetCase, TetSkip, classify};
use crate::cut::volume::transaction::{
    PartialOpening, ReadyPlan, VolumeCutError, VolumePlan, VolumeRemeshOutcome,
};
use crate::mesh::object::{DeformableObject, ObjectKind};
use crate::mesh::topology::BoundaryChange;

/// Cuts tetrahedral volumes from swept hits per step (see the module docs).
#[derive(Clone, Debug)]
pub struct VolumeCutter {
    params: CutParameters,
    records: BTreeMap<VolumeKey, TetRecord>,
    state: VolumeCutState,
    step: u64,
    counters: CutCounters,
    tet_skips: BTreeMap<TetSkip, usize>,
    last_error: Option<VolumeCutError>,
    cone_fallbacks: usize,
    end_openings: usize,
    snapped_face_points: usize,
    snap_face_points: bool,
    partial_outcomes: BTreeMap<(PartialKind, u8, PartialOpening), usize>,
    full_rebuild: bool,
    clamp_only: bool,
    /// Boxed: keeps [`ObjectCutter`]'s variants close in size.
    last_boundary: Option<Box<BoundaryChange>>,
    /// Test hook: reject every plan after validation.
    #[cfg(test)]
    pub(crate) inject_failure: bool,
    /// Test hook: cone only partial tets with two face points (the rule before).
    #[cfg(test)]
    pub(crate) two_face_points_only: bool,
}

impl VolumeCutter {
    /// A cutter with no records. A crossing within `params.snap_epsilon` (a fraction of
    /// the edge) of an edge end snaps to that vertex, so the cut passes through it and no
    /// sliver is made (0: no snapping; crossings are always kept
    /// [`MIN_T`](crate::cut::volume::MIN_T) off the ends); `mid_node` and
    /// `direction_tolerance` are not used by volumes.
    pub fn new(params: CutParameters) -> Self {
        Self {
            params,
            records: BTreeMap::new(),
            state: VolumeCutState::default(),
            step: 0,
            counters: CutCounters::default(),
            tet_skips: BTreeMap::new(),
            last_error: None,
            cone_fallbacks: 0,
            end_openings: 0,
            snapped_face_points: 0,
            snap_face_points: false,
            partial_outcomes: BTreeMap::new(),
            full_rebuild: false,
            clamp_only: false,
            last_boundary: None,
            #[cfg(test)]
            inject_failure: false,
            #[cfg(test)]
            two_face_points_only: false,
        }
    }

    /// Parameters.
    pub fn parameters(&self) -> &CutParameters {
        &self.params
    }
    /// Running totals (`primitives_*` count tets).
    pub fn counters(&self) -> &CutCounters {
        &self.counters
    }
    /// Skipped tet patterns by reason.
    pub fn tet_skips(&self) -> &BTreeMap<TetSkip, usize> {
        &self.tet_skips
    }
    /// Re-meshes that were to open the cut up to the front (a partial tet) or through
    /// face nodes, but fell back to edge splits only: the cut's points on the faces did
    /// not form one path (partial) or cycle (complete) along existing face edges, or a
    /// cone tet would have been flat.
    pub fn cone_fallbacks(&self) -> usize {
        self.cone_fallbacks
    }
    /// Face points that lay within [`FACE_NODE_MIN_BARY`](crate::cut::volume::transaction::FACE_NODE_MIN_BARY)
    /// of an edge of the sub-triangle holding them and were snapped onto it (a face node
    /// on that edge, or the node there) instead of making no face node.
    pub fn snapped_face_points(&self) -> usize {
        self.snapped_face_points
    }
    /// Snaps face points near a sub-triangle edge onto it (default off: no face node
    /// there, the tet falls back to edge splits and opens when the blade moves on). On,
    /// the 25k liver's deep cut has 23 fallbacks instead of 32 with the same worst tet
    /// (0.484°), but a snapped point moves the cut off the blade: up to 0.038 mm off the
    /// swept surface on the liver and 0.006 below the blade in a block
    /// (`docs/bench/history/volume.md`, "the blade end's path crossings and face-point
    /// snapping"), so the opening can run ahead of the blade.
    pub fn set_snap_face_points(&mut self, on: bool) {
        self.snap_face_points = on;
    }
    /// Partial re-meshes opened by the points where the blade's boundary crossed the
    /// faces ([`TetRecord::ends`]): the blade's last position alone spanned nothing
    /// inside the tet (its points all on one face).
    pub fn end_openings(&self) -> usize {
        self.end_openings
    }
    /// Partial re-meshes (the front ends inside the tet) by family, number of face
    /// points (where the blade's last position pierced the tet's faces, with the points
    /// where its boundary crossed them when those alone span nothing: 0, 1 or 2; more
    /// fall back) and what they did.
    pub fn partial_outcomes(&self) -> &BTreeMap<(PartialKind, u8, PartialOpening), usize> {
        &self.partial_outcomes
    }
    /// Records of the tets in contact.
    pub fn records(&self) -> &BTreeMap<VolumeKey, TetRecord> {
        &self.records
    }
    /// Groups, split edges and cut faces.
    pub fn state(&self) -> &VolumeCutState {
        &self.state
    }
    /// The internal features of temporary pieces, to pass to the swept query.
    pub fn excluded(&self) -> &ExcludedFeatures {
        &self.state.excluded
    }
    /// Re-derives the whole topology and boundary after every transaction instead of
    /// patching them locally (default off): the way before the local patch, kept so
    /// benches and tests can compare the two side by side. The cut itself is the same.
    pub fn set_full_rebuild(&mut self, on: bool) {
        self.full_rebuild = on;
    }

    /// Only clamps crossings `snap_epsilon` away from the edge ends instead of snapping
    /// them to the vertex (default off): the way before snapping, kept so the ε trade
    /// can compare the two.
    pub fn set_clamp_only(&mut self, on: bool) {
        self.clamp_only = on;
    }

    /// The boundary triangles the last applied transaction removed and inserted (for a
    /// triangle BVH or renderer to patch); `None` before any, or when that transaction
    /// re-derived the boundary whole (every triangle slot may have changed).
    pub fn last_boundary_change(&self) -> Option<&BoundaryChange> {
        self.last_boundary.as_deref()
    }

    /// The last rejected plan's error, if any.
    pub fn last_error(&self) -> Option<&VolumeCutError> {
        self.last_error.as_ref()
    }

    /// Feeds one step's hits (from [`crate::collision::swept_hits`] over the tets, or
    /// [`super::sweep_hits_volume`]); re-meshes every record the tool has left.
    /// `sweep_normal` is accepted for the surface cutter's shape and not used.
    pub fn step(&mut self, obj: &mut DeformableObject, hits: &[SweptHit], sweep_normal: Vec3) -> CutOutcome {
        self.step_with_ends(obj, hits, &[], sweep_normal)
    }

    /// [`Self::step`] with where the blade's boundary crossed the tets' faces this step
    /// (the end nodes' paths and, for an edge starting to cut, its position at t−1: from
    /// [`crate::collision::node_path::sweep_end_pierces_tets`] over the same tets, passing
    /// [`Self::excluded`]). They are recorded for tets already in contact (see
    /// [`TetRecord::ends`]) and let a partial tet whose other points lie on one of its faces
    /// open up to the front.
    pub fn step_with_ends(
        &mut self,
        obj: &mut DeformableObject,
        hits: &[SweptHit],
        ends: &[TetEndPierce],
        sweep_normal: Vec3,
    ) -> CutOutcome {
        let _ = sweep_normal;
        let t0 = self.step as f64;
        self.step += 1;
        for r in self.records.values_mut() {
            r.touched = false;
        }
        for hit in hits {
            self.record_hit(obj, hit, t0);
        }
        for end in ends {
            self.record_end(obj, end, t0);
        }
        let mut todo: Vec<(f64, VolumeKey)> = self
            .records
            .iter()
            .filter(|(_, r)| !r.touched)
            .map(|(&k, r)| (r.opened, k))
            .collect();
        todo.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        self.remesh_keys(obj, todo.into_iter().map(|(_, k)| k).collect())
    }

    /// The tool is withdrawn: re-meshes every remaining record.
    pub fn finish(&mut self, obj: &mut DeformableObject) -> CutOutcome {
        let mut todo: Vec<(f64, VolumeKey)> = self.records.iter().map(|(&k, r)| (r.opened, k)).collect();
        todo.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        self.remesh_keys(obj, todo.into_iter().map(|(_, k)| k).collect())
    }

    /// Maps a hit on a live tet slot to its original's key and local numbering.
    fn map(
        &self,
        obj: &DeformableObject,
        hit: &SweptHit,
    ) -> Option<(VolumeKey, super::record::MappedTetHit)> {
        let tets = obj.tets()?;
        let slot = hit.primitive() as usize;
        if !tets.is_alive(slot) {
            return None;
        }
        let key = self.state.key_of_slot(slot);
        let nodes = tets.get(slot);
        let corners = match key {
            VolumeKey::Tet(_) => nodes,
            VolumeKey::Group(g) => self.state.groups.get(&g)?.corners,
        };
        Some((key, self.state.map_hit(&corners, &nodes, hit)?))
    }

    fn record_end(&mut self, obj: &DeformableObject, end: &TetEndPierce, t0: f64) {
        let Some((key, mapped)) = self.map(obj, &end.as_face_hit(Vec3::ZERO)) else {
            return;
        };
        // Only tets in contact: a tet the blade's boundary crosses is also crossed by the
        // swept surface or pierced by the active edge (its record exists).
        if let Some(rec) = self.records.get_mut(&key) {
            add_end(rec, mapped, t0, end.s);
        }
    }

    fn record_hit(&mut self, obj: &DeformableObject, hit: &SweptHit, t0: f64) {
        let Some(tets) = obj.tets() else { return };
        let slot = hit.primitive() as usize;
        if !tets.is_alive(slot) {
            return;
        }
        let key = self.state.key_of_slot(slot);
        let nodes = tets.get(slot);
        let corners = match key {
            VolumeKey::Tet(_) => nodes,
            VolumeKey::Group(g) => match self.state.groups.get(&g) {
                Some(grp) => grp.corners,
                None => return,
            },
        };
        let Some(mapped) = self.state.map_hit(&corners, &nodes, hit) else {
            return;
        };
        let opened = match *hit {
            SweptHit::Edge { crossing, .. } => t0 + crossing.s as f64,
            SweptHit::Face { .. } => t0 + 1.0,
        };
        let rec = self.records.entry(key).or_insert_with(|| TetRecord::new(opened));
        add_hit(rec, mapped, t0);
    }

    /// Plans the re-mesh of every record of `keys` (in order) in one transaction and
    /// applies it.
    fn remesh_keys(&mut self, obj: &mut DeformableObject, keys: Vec<VolumeKey>) -> CutOutcome {
        if keys.is_empty() || obj.tets().is_none() {
            return CutOutcome::default();
        }
        let start = Instant::now();
        let mut plan = self.new_plan(obj);
        let mut planned = 0;
        for key in keys {
            if self.plan_record(&mut plan, key) {
                planned += 1;
            }
        }
        self.add_plan_counters(&plan);
        if planned == 0 {
            return CutOutcome::default();
        }
        let ready = plan.finish();
        self.apply_ready(obj, ready, planned, start)
    }

    /// An empty plan over `obj` with this cutter's state and settings.
    fn new_plan<'a>(&self, obj: &'a DeformableObject) -> VolumePlan<'a> {
        let mut plan = VolumePlan::new(obj, &self.state, self.params.snap_epsilon, !self.clamp_only);
        plan.snap_face_points = self.snap_face_points;
        #[cfg(test)]
        {
            plan.two_face_points_only = self.two_face_points_only;
        }
        plan
    }

    /// Takes the record of `key` and plans its re-mesh; `false` when there is none, its
    /// case changes nothing or is skipped, or its original no longer exists.
    fn plan_record(&mut self, plan: &mut VolumePlan<'_>, key: VolumeKey) -> bool {
        let Some(rec) = self.records.remove(&key) else {
            return false;
        };
        let Some((case, edges)) = self.effective_case(plan, key, &rec) else {
            return false;
        };
        let faces = rec.latest_faces();
        let ends = rec.free_ends(&faces);
        plan.remesh_with_ends(key, case, &edges, &faces, &ends)
    }

    /// The case of record `rec` and its crossings, counting a case that changes nothing
    /// or is skipped (then `None`).
    fn effective_case(
        &mut self,
        plan: &VolumePlan<'_>,
        key: VolumeKey,
        rec: &TetRecord,
    ) -> Option<(TetCase, Vec<(usize, f32)>)> {
        let mut case = classify(rec.mask());
        let mut edges = rec.crossings();
        // A pattern the table skips may be a stroke through vertices, along edges or
        // within faces: read with its snapped crossings as vertices on the cut.
        if let TetCase::Skipped(_) = case
            && let Some((c, e)) = plan.canonical(key, &edges)
        {
            case = c;
            edges = e;
        }
        match case {
            TetCase::NoChange => {
                self.counters.no_change += 1;
                None
            }
            TetCase::Skipped(r) => {
                *self.tet_skips.entry(r).or_default() += 1;
                *self.counters.skipped.entry(SkipReason::TetPattern).or_default() += 1;
                None
            }
            _ => Some((case, edges)),
        }
    }

    /// Adds a plan's cone counters to the running totals.
    fn add_plan_counters(&mut self, plan: &VolumePlan<'_>) {
        self.cone_fallbacks += plan.cone_fallbacks;
        self.end_openings += plan.end_openings;
        self.snapped_face_points += plan.snapped_face_points;
        for (&k, &n) in &plan.partial_outcomes {
            *self.partial_outcomes.entry(k).or_default() += n;
        }
    }

    /// Applies a finished plan of `planned` re-meshes started at `start`, or counts them
    /// rejected and keeps the error.
    fn apply_ready(
        &mut self,
        obj: &mut DeformableObject,
        ready: Result<ReadyPlan, VolumeCutError>,
        planned: usize,
        start: Instant,
    ) -> CutOutcome {
        #[cfg(test)]
        let ready = if self.inject_failure {
            ready.and(Err(VolumeCutError::Injected))
        } else {
            ready
        };
        let mut out = CutOutcome::default();
        match ready {
            Ok(ready) => {
                let (state, o) = ready.apply(obj, self.full_rebuild);
                self.state = state;
                self.transfer(&o);
                self.count(&o, &mut out, start.elapsed());
            }
            Err(e) => {
                *self.counters.skipped.entry(SkipReason::Rejected).or_default() += planned;
                self.last_error = Some(e);
            }
        }
        out
    }

    fn transfer(&mut self, o: &VolumeRemeshOutcome) {
        for &(s, g) in &o.transfers {
            if let Some(r) = self.records.remove(&VolumeKey::Tet(s)) {
                self.records.insert(VolumeKey::Group(g), r);
            }
        }
        // Records of originals that no longer exist (re-meshed by this step) are dropped.
        let state = &self.state;
        self.records.retain(|k, _| match *k {
            VolumeKey::Group(g) => state.groups.contains_key(&g),
            VolumeKey::Tet(_) => true,
        });
    }

    fn count(&mut self, o: &VolumeRemeshOutcome, out: &mut CutOutcome, time: Duration) {
        self.last_boundary = o.boundary.clone().map(Box::new);
        let c = &mut self.counters;
        c.remeshes += 1;
        c.remesh_time += time;
        c.primitives_cut += o.tets_cut;
        c.primitives_created += o.tets_created;
        c.temporary_created += o.temporary_created;
        c.nodes_created += o.nodes_created;
        c.nodes_duplicated += o.nodes_duplicated;
        out.primitives_cut = o.tets_cut;
        out.primitives_created = o.tets_created;
        out.nodes_created = o.nodes_created;
        out.removed_tets = o.removed_tets.clone();
        out.inserted_tets = o.inserted_tets.clone();
        if let Some(b) = &o.boundary {
            out.boundary_patched = true;
            out.removed_triangles = b.removed.clone();
            out.inserted_triangles = b.inserted.clone();
        }
    }
}

/// One cutter per object: a surface cutter for surfaces and layered surfaces, a volume
/// cutter for volumes.
#[derive(Clone, Debug)]
// One cutter per object, held for the object's life: the size difference (about 200 bytes)
// costs nothing, and boxing a variant would change the type callers match on.
#[allow(clippy::large_enum_variant)]
pub enum ObjectCutter {
    /// Surfaces and layered surfaces.
    Surface(SurfaceCutter),
    /// Tetrahedral volumes.
    Volume(VolumeCutter),
}

impl ObjectCutter {
    /// The cutter for `obj`'s kind.
    pub fn for_object(obj: &DeformableObject, params: CutParameters) -> Self {
        match obj.kind() {
            ObjectKind::Volume => Self::Volume(VolumeCutter::new(params)),
            _ => Self::Surface(SurfaceCutter::new(params)),
        }
    }

    /// Feeds one step's swept hits (triangle hits for a surface, tet hits for a volume).
    pub fn step(&mut self, obj: &mut DeformableObject, hits: &[SweptHit], sweep_normal: Vec3) -> CutOutcome {
        match self {
            Self::Surface(c) => {
                let hits: Vec<CutHit> = hits.iter().map(CutHit::from).collect();
                c.step(obj, &hits, sweep_normal)
            }
            Self::Volume(c) => c.step(obj, hits, sweep_normal),
        }
    }

    /// The tool is withdrawn: re-meshes every remaining record.
    pub fn finish(&mut self, obj: &mut DeformableObject) -> CutOutcome {
        match self {
            Self::Surface(c) => c.finish(obj),
            Self::Volume(c) => c.finish(obj),
        }
    }

    /// Running totals.
    pub fn counters(&self) -> &CutCounters {
        match self {
            Self::Surface(c) => c.counters(),
            Self::Volume(c) => c.counters(),
        }
    }

    /// Features the swept query must skip (a volume's temporary pieces; surfaces carry
    /// theirs in the triangle flags, so this is empty for them).
    pub fn excluded(&self) -> &ExcludedFeatures {
        static NONE: std::sync::OnceLock<ExcludedFeatures> = std::sync::OnceLock::new();
        match self {
            Self::Surface(_) => NONE.get_or_init(ExcludedFeatures::new),
            Self::Volume(c) => c.excluded(),
        }
    }
}
