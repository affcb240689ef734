//! The surface cutter: cut records per primitive in contact, fed a slice of hits per
//! step, re-meshing each primitive the tool has left (non-progressive) or in which it
//! changed direction.
//!
//! # Examples
//! ```
//! use incise_core::cut::{CutParameters, Scalpel, SurfaceCutter};
//! use incise_core::mesh::SurfaceBuilder;
//! use incise_core::scene::procedural::sheet;
//! use glam::Vec3;
//! let m = sheet(4, 4, 1.0, 1.0);
//! let mut obj = SurfaceBuilder::new(m.positions, m.triangles).build().unwrap();
//! let mut cutter = SurfaceCutter::new(CutParameters::default());
//! let blade = Scalpel { length: 0.4 };
//! // A vertical blade sweeping across the sheet along +x at y = 0.53.
//! let pose = |x: f32| (Vec3::new(x, 0.53, 0.2), glam::Quat::IDENTITY);
//! for i in 0..40 {
//!     let (a, b) = (pose(-0.1 + i as f32 * 0.03), pose(-0.1 + (i + 1) as f32 * 0.03));
//!     let hits = blade.sweep_hits(&obj, blade.active_edge(a.0, a.1), blade.active_edge(b.0, b.1));
//!     cutter.step(&mut obj, &hits, blade.sweep_normal(a, b));
//! }
//! cutter.finish(&mut obj);
//! obj.assert_well_formed();
//! assert!(cutter.counters().primitives_cut >= 8);
//! ```

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use glam::Vec3;

use crate::cut::crack_tip::{MappedHit, map_piece_hit};
use crate::cut::plan_types::{CutError, CutState};
use crate::cut::planner::{plan_remesh, snapped_vertex};
use crate::cut::record::{CutHit, CutRecord, RecordKey};
use crate::cut::transaction::{RemeshOutcome, apply};
use crate::cut::triangle_cases::{CaseParameters, SkipReason, TriangleCase, classify};
use crate::mesh::object::DeformableObject;

/// Parameters of a surface cutter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutParameters {
    /// Snapping distance as a fraction of the edge (default 0: no snapping).
    pub snap_epsilon: f32,
    /// Whether a complete cut gets a mid node at the last face point (default false).
    pub mid_node: bool,
    /// Change-of-direction tolerance, as a fraction of the primitive's mean edge length:
    /// a face sample farther than this from the averaged swept plane re-meshes the
    /// primitive at once (default 0.25; 0 disables).
    pub direction_tolerance: f32,
}

impl Default for CutParameters {
    fn default() -> Self {
        Self {
            snap_epsilon: 0.0,
            mid_node: false,
            direction_tolerance: 0.25,
        }
    }
}

/// Running totals of a cutter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CutCounters {
    /// Primitives re-meshed permanently (each cut original triangle once).
    pub primitives_cut: usize,
    /// Permanent triangles created by those re-meshes.
    pub primitives_created: usize,
    /// Temporary pieces created around crack tips.
    pub temporary_created: usize,
    /// Nodes created (edge points, face points, duplicates).
    pub nodes_created: usize,
    /// Nodes duplicated where the cut opened.
    pub nodes_duplicated: usize,
    /// Records with no topological change (face point only, vertex only).
    pub no_change: usize,
    /// Skipped cases by reason (never applied, mesh untouched).
    pub skipped: BTreeMap<SkipReason, usize>,
    /// Re-meshes triggered by a change of direction.
    pub direction_changes: usize,
    /// Applied re-meshes and their total time.
    pub remeshes: usize,
    /// Total time spent planning and applying re-meshes.
    pub remesh_time: Duration,
}

impl CutCounters {
    /// Number of skipped cases, all reasons.
    pub fn skipped_cases(&self) -> usize {
        self.skipped.values().sum()
    }
}

/// What one step changed: BVH patch lists, counts, and what was skipped or failed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CutOutcome {
    /// Triangle slots removed, in order.
    pub removed_triangles: Vec<usize>,
    /// Triangle slots inserted, in order (a slot may be removed then reused).
    pub inserted_triangles: Vec<usize>,
    /// Live slots relabelled in place (same geometry; BVH leaves unchanged).
    pub modified_triangles: Vec<usize>,
    /// Tet slots removed, in order (volumes; their boundary triangles are rebuilt).
    pub removed_tets: Vec<usize>,
    /// Tet slots inserted, in order (volumes; a slot may be removed then reused).
    pub inserted_tets: Vec<usize>,
    /// Volumes: the step patched the boundary locally, and `removed_triangles` /
    /// `inserted_triangles` name every boundary triangle it changed (possibly none);
    /// false when it re-derived the boundary whole (every triangle slot may be new).
    pub boundary_patched: bool,
    /// Nodes created.
    pub nodes_created: usize,
    /// Primitives re-meshed permanently.
    pub primitives_cut: usize,
    /// Permanent triangles created.
    pub primitives_created: usize,
    /// Records left alone, with their case.
    pub skipped: Vec<(RecordKey, TriangleCase)>,
    /// Re-meshes whose plan was rejected (the object is as before each of them).
    pub failures: Vec<CutError>,
}

/// Cuts surfaces and layered surfaces from hits per step (see the module docs).
#[derive(Clone, Debug)]
pub struct SurfaceCutter {
    params: CutParameters,
    records: BTreeMap<RecordKey, CutRecord>,
    state: CutState,
    step: u64,
    pending_tip: Option<u32>,
    counters: CutCounters,
    /// Test hook: reject every plan after validation.
    #[cfg(test)]
    pub(crate) inject_failure: bool,
}

impl SurfaceCutter {
    /// A cutter with no records.
    pub fn new(params: CutParameters) -> Self {
        Self {
            params,
            records: BTreeMap::new(),
            state: CutState::default(),
            step: 0,
            pending_tip: None,
            counters: CutCounters::default(),
            #[cfg(test)]
            inject_failure: false,
        }
    }

    /// Parameters.
    pub fn parameters(&self) -> &CutParameters {
        &self.params
    }
    /// Running totals.
    pub fn counters(&self) -> &CutCounters {
        &self.counters
    }
    /// Records of the primitives in contact.
    pub fn records(&self) -> &BTreeMap<RecordKey, CutRecord> {
        &self.records
    }
    /// Crack-tip groups and cut edges.
    pub fn state(&self) -> &CutState {
        &self.state
    }

    fn case_parameters(&self) -> CaseParameters {
        CaseParameters {
            snap_epsilon: self.params.snap_epsilon,
            mid_node: self.params.mid_node,
        }
    }

    /// Feeds one step's hits (from any source); `sweep_normal` is the normal of the
    /// swept surface this step (zero disables the change-of-direction test). Re-meshes
    /// every record the tool has left.
    pub fn step(&mut self, obj: &mut DeformableObject, hits: &[CutHit], sweep_normal: Vec3) -> CutOutcome {
        self.step_with_normals(obj, hits, |_| sweep_normal)
    }

    /// [`Self::step`] for tools with several active edges: `normals[i]` is the normal of
    /// the surface swept by the edge that produced `hits[i]` (a missing entry is zero,
    /// which disables the change-of-direction test for that hit).
    pub fn step_multi(
        &mut self,
        obj: &mut DeformableObject,
        hits: &[CutHit],
        normals: &[Vec3],
    ) -> CutOutcome {
        self.step_with_normals(obj, hits, |i| normals.get(i).copied().unwrap_or(Vec3::ZERO))
    }

    fn step_with_normals(
        &mut self,
        obj: &mut DeformableObject,
        hits: &[CutHit],
        normal_of: impl Fn(usize) -> Vec3,
    ) -> CutOutcome {
        let t0 = self.step as f64;
        self.step += 1;
        for r in self.records.values_mut() {
            r.touched = false;
            r.pierced = false;
        }
        for (i, hit) in hits.iter().enumerate() {
            self.record_hit(obj, hit, t0, normal_of(i));
        }
        let mut todo: Vec<(f64, RecordKey)> = Vec::new();
        let mut forced: Vec<RecordKey> = Vec::new();
        for (&k, r) in &self.records {
            if !r.pierced {
                todo.push((r.opened, k));
            } else if self.direction_changed(obj, k, r) {
                todo.push((r.opened, k));
                forced.push(k);
            }
        }
        todo.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let keys: Vec<RecordKey> = todo.into_iter().map(|(_, k)| k).collect();
        self.remesh_keys(obj, keys, &forced)
    }

    /// The tool is withdrawn: re-meshes every remaining record.
    pub fn finish(&mut self, obj: &mut DeformableObject) -> CutOutcome {
        let mut todo: Vec<(f64, RecordKey)> = self.records.iter().map(|(&k, r)| (r.opened, k)).collect();
        todo.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let keys = todo.into_iter().map(|(_, k)| k).collect();
        let out = self.remesh_keys(obj, keys, &[]);
        self.pending_tip = None;
        out
    }

    /// Adds `hit` (step start `t0`, swept-surface `normal`) to the record of its
    /// primitive, opening one if needed; hits on dead triangles and on a piece's internal
    /// edges are dropped.
    fn record_hit(&mut self, obj: &DeformableObject, hit: &CutHit, t0: f64, normal: Vec3) {
        let slot = hit.triangle();
        if !obj.triangles().is_alive(slot) {
            return;
        }
        let key = self.state.key_of_slot(slot);
        let Some(mapped) = self.map_hit(key, slot, hit) else {
            return;
        };
        let corners = match key {
            RecordKey::Triangle(s) => Some(obj.triangles().get(s)),
            RecordKey::Group(g) => self.state.groups[&g].corners(obj.triangles()),
        };
        let Some(corners) = corners else { return };
        let opened = hit_time(mapped, t0);
        let pending = self.pending_tip;
        let rec = self.records.entry(key).or_insert_with(|| {
            let mut r = CutRecord::new(opened);
            if let Some(tip) = pending {
                r.entry_vertex = corners.iter().position(|&c| c == tip).map(|v| v as u8);
            }
            r
        });
        match mapped {
            MappedHit::Edge { edge, t, s } => rec.add_edge(edge as usize, t, t0 + s as f64),
            MappedHit::FaceAt { bary, s } => rec.add_face_at(bary, t0 + s as f64),
            MappedHit::Face(b) => {
                let x = obj.nodes().positions();
                let p = x[corners[0] as usize] * b.x
                    + x[corners[1] as usize] * b.y
                    + x[corners[2] as usize] * b.z;
                rec.add_pierce(b, t0 + 1.0, p, normal);
            }
        }
    }

    /// `hit` on triangle `slot` in the local numbering of the primitive `key` it belongs
    /// to: as it is for a plain triangle, mapped through the piece for a group (`None` on
    /// an internal edge, or a slot not in the group).
    fn map_hit(&self, key: RecordKey, slot: usize, hit: &CutHit) -> Option<MappedHit> {
        match key {
            RecordKey::Triangle(_) => Some(match *hit {
                CutHit::Edge { local_edge, t, s, .. } => MappedHit::Edge {
                    edge: local_edge,
                    t,
                    s,
                },
                CutHit::Face { bary, .. } => MappedHit::Face(Vec3::from_array(bary)),
                CutHit::FaceAt { bary, s, .. } => MappedHit::FaceAt {
                    bary: Vec3::from_array(bary),
                    s,
                },
            }),
            RecordKey::Group(g) => {
                let piece = self.state.groups.get(&g).and_then(|grp| grp.piece(slot))?;
                map_piece_hit(piece, hit)
            }
        }
    }

    fn direction_changed(&self, obj: &DeformableObject, key: RecordKey, r: &CutRecord) -> bool {
        let tol = self.params.direction_tolerance;
        if tol <= 0.0 || r.edges_cut() == 0 {
            return false;
        }
        let (Some(p0), Some(f)) = (r.plane_point, r.latest_face) else {
            return false;
        };
        let n = r.normal_sum.normalize_or_zero();
        if n == Vec3::ZERO {
            return false;
        }
        let corners = match key {
            RecordKey::Triangle(s) => obj.triangles().get(s),
            RecordKey::Group(g) => match self.state.groups[&g].corners(obj.triangles()) {
                Some(c) => c,
                None => return false,
            },
        };
        let x = obj.nodes().positions();
        let c = corners.map(|i| x[i as usize]);
        let mean = ((c[1] - c[0]).length() + (c[2] - c[1]).length() + (c[0] - c[2]).length()) / 3.0;
        let p = c[0] * f.bary.x + c[1] * f.bary.y + c[2] * f.bary.z;
        (p - p0).dot(n).abs() > tol * mean
    }

    /// Re-meshes the records of `keys` in order (`forced`: those re-meshed for a change
    /// of direction); a record whose triangle becomes a group follows it, later in `keys`
    /// too.
    fn remesh_keys(
        &mut self,
        obj: &mut DeformableObject,
        mut keys: Vec<RecordKey>,
        forced: &[RecordKey],
    ) -> CutOutcome {
        let mut out = CutOutcome::default();
        let mut i = 0;
        while i < keys.len() {
            let key = keys[i];
            i += 1;
            let Some(rec) = self.records.remove(&key) else {
                continue;
            };
            let Some(case) = self.remesh_case(key, &rec, &mut out) else {
                continue;
            };
            let start = Instant::now();
            match self.plan_and_apply(obj, key, case) {
                Ok((o, transfers)) => {
                    self.counters.remesh_time += start.elapsed();
                    self.count_remesh(&o, &mut out);
                    if rec.entry_vertex.is_some() {
                        self.pending_tip = None;
                    }
                    if forced.contains(&key) {
                        self.counters.direction_changes += 1;
                        self.pending_tip = o.tip_node;
                    }
                    self.transfer_records(&transfers, &mut keys[i..]);
                }
                Err(e) => {
                    *self.counters.skipped.entry(SkipReason::Rejected).or_default() += 1;
                    out.skipped
                        .push((key, TriangleCase::Skipped(SkipReason::Rejected)));
                    out.failures.push(e);
                }
            }
        }
        out
    }

    /// The case of record `rec` if it is a re-mesh; a case with no change or a skip is
    /// counted (and a skip listed in `out`) instead.
    fn remesh_case(&mut self, key: RecordKey, rec: &CutRecord, out: &mut CutOutcome) -> Option<TriangleCase> {
        let mut case = classify(rec, &self.case_parameters());
        // A cut clipping a corner within the vertex snap passes through the vertex.
        if let TriangleCase::Complete { entry, exit, .. } = case
            && snapped_vertex(entry).is_some()
            && snapped_vertex(entry) == snapped_vertex(exit)
        {
            case = TriangleCase::NoChange;
        }
        match case {
            TriangleCase::NoChange => {
                self.counters.no_change += 1;
                None
            }
            TriangleCase::Skipped(r) => {
                *self.counters.skipped.entry(r).or_default() += 1;
                out.skipped.push((key, case));
                None
            }
            _ => Some(case),
        }
    }

    /// Counts applied re-mesh `o` in the running totals and in `out`.
    fn count_remesh(&mut self, o: &RemeshOutcome, out: &mut CutOutcome) {
        self.counters.remeshes += 1;
        self.counters.primitives_cut += 1;
        self.counters.primitives_created += o.permanent_created;
        self.counters.temporary_created += o.temporary_created;
        self.counters.nodes_created += o.nodes_created;
        self.counters.nodes_duplicated += o.nodes_duplicated;
        out.primitives_cut += 1;
        out.primitives_created += o.permanent_created;
        out.nodes_created += o.nodes_created;
        out.removed_triangles.extend(&o.removed_triangles);
        out.inserted_triangles.extend(&o.inserted_triangles);
        out.modified_triangles.extend(&o.modified_triangles);
    }

    /// Moves the record of each plain triangle `s` that became group `g` (`transfers`)
    /// to the group, and renames it in the keys still to re-mesh (`later`).
    fn transfer_records(&mut self, transfers: &[(usize, u32)], later: &mut [RecordKey]) {
        for &(s, g) in transfers {
            let from = RecordKey::Triangle(s);
            if let Some(r) = self.records.remove(&from) {
                self.records.insert(RecordKey::Group(g), r);
            }
            for k in later.iter_mut() {
                if *k == from {
                    *k = RecordKey::Group(g);
                }
            }
        }
    }

    fn plan_and_apply(
        &mut self,
        obj: &mut DeformableObject,
        key: RecordKey,
        case: TriangleCase,
    ) -> Result<(RemeshOutcome, Vec<(usize, u32)>), CutError> {
        self.state.rest_index.update(obj.nodes().rest_positions());
        if self.state.mass_floor.is_none() && !obj.nodes().is_empty() {
            let mean = obj.total_mass() / obj.nodes().len() as f64;
            self.state.mass_floor = Some(crate::cut::mass::MIN_NODE_MASS_FRACTION * mean);
        }
        let plan = plan_remesh(obj, &self.state, key, case)?;
        #[cfg(test)]
        if self.inject_failure {
            return Err(CutError::Injected { key });
        }
        Ok(apply(plan, obj, &mut self.state))
    }

    /// Re-meshes the record of `key` now, whatever its contact state; the object is
    /// unchanged when it fails.
    pub fn try_remesh(
        &mut self,
        obj: &mut DeformableObject,
        key: RecordKey,
    ) -> Result<RemeshOutcome, CutError> {
        let rec = self.records.get(&key).ok_or(CutError::MissingPrimitive { key })?;
        let case = classify(rec, &self.case_parameters());
        let (o, transfers) = self.plan_and_apply(obj, key, case)?;
        self.records.remove(&key);
        self.transfer_records(&transfers, &mut []);
        Ok(o)
    }
}

/// The global time of mapped hit `m` in the step starting at `t0` (a face sample: the
/// step's end).
fn hit_time(m: MappedHit, t0: f64) -> f64 {
    match m {
        MappedHit::Edge { s, .. } => t0 + s as f64,
        MappedHit::Face(_) => t0 + 1.0,
        MappedHit::FaceAt { s, .. } => t0 + s as f64,
    }
}
