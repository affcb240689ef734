//! `incise cut --kind volume`: a scalpel through a tet mesh, with a
//! [`VolumeCutter`] fed by a BVH over the tets (patched after every re-mesh).

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{Context, anyhow};
use glam::{Quat, Vec3};
use incise_core::collision::node_path::{SweepBoundary, TetEndPierce, sweep_end_pierces_tets};
use incise_core::collision::{Aabb, Bvh, SweptEdge, SweptHit, SweptQueryWorkspace, swept_hits};
use incise_core::cut::volume::{
    VolumeCutter, check_conforming_volume, created_tet_quality, volume_components,
};
use incise_core::cut::{CutOutcome, CutParameters, Scalpel};
use incise_core::mesh::{DeformableObject, ElementFlags, VolumeMesh};
use serde::Serialize;

use super::{
    Args, Before, Sample, StageTimes, bbox, blade_length, mean_edge, ms, read_stroke, render_before,
    substeps, timed, write_cut, write_report,
};
use crate::Failure;

/// The JSON report of `incise cut --kind volume` (keys documented in `docs/cutting.md`).
#[derive(Debug, Serialize)]
pub struct VolumeReport {
    /// Tets in the mesh before the cut.
    pub tets_before: usize,
    /// Tets after.
    pub tets_after: usize,
    /// Original tets re-meshed permanently (complete cases).
    pub tets_cut: usize,
    /// Permanent tets those re-meshes left.
    pub tets_created: usize,
    /// Temporary pieces created (rings of split edges).
    pub temporary_created: usize,
    /// Nodes created.
    pub nodes_created: usize,
    /// Nodes duplicated where the cut opened.
    pub nodes_duplicated: usize,
    /// Skipped tet patterns by reason.
    pub skipped_by_reason: BTreeMap<String, usize>,
    /// Rejected steps (plans that failed validation; the mesh is as before each).
    pub rejected: usize,
    /// Total mass before.
    pub mass_before: f64,
    /// Total mass after.
    pub mass_after: f64,
    /// Rest volume before.
    pub measure_before: f64,
    /// Rest volume after.
    pub measure_after: f64,
    /// Connected components (of the tets) before.
    pub components_before: usize,
    /// Connected components after.
    pub components_after: usize,
    /// Created tets (permanent and temporary).
    pub created_tets: usize,
    /// Smallest dihedral angle of the created tets, degrees.
    pub min_dihedral_deg: f64,
    /// Smallest radius ratio of the created tets (1 regular).
    pub min_radius_ratio: f64,
    /// Boundary triangles on the cut surface.
    pub cut_faces: usize,
    /// Partial re-meshes that could have opened up to the front but fell back to edge
    /// splits (`VolumeCutter::cone_fallbacks`).
    pub cone_fallbacks: usize,
    /// Partial re-meshes by `family/face points/outcome` (`VolumeCutter::partial_outcomes`;
    /// e.g. `OneEdge/2/Opened`).
    pub partial_outcomes: BTreeMap<String, usize>,
    /// Partial re-meshes opened by the points where the blade's end paths crossed the tets'
    /// faces (`VolumeCutter::end_openings`).
    pub end_openings: usize,
    /// Face points near a sub-triangle edge snapped onto it (`VolumeCutter::snapped_face_points`).
    pub snapped_face_points: usize,
    /// Steps and applied re-mesh transactions.
    pub steps: usize,
    /// Applied re-mesh transactions (at most one per step).
    pub remeshes: usize,
    /// Time in re-mesh transactions (ms), and per permanent or temporary tet created (µs).
    pub remesh_ms: f64,
    /// `remesh_ms` per tet created (permanent and temporary), µs.
    pub us_per_tet_remeshed: f64,
    /// Wall time per stage (ms): read, build, collision, cut, check, write, total.
    pub stage_times_ms: BTreeMap<String, f64>,
}

/// `incise cut --kind volume`: reads a tet mesh with `io::read_mesh`, plays the stroke
/// with a [`VolumeCutter`] fed by a BVH over the tets (patched after
/// every re-mesh), checks every invariant and writes the object (VTU flags the created
/// tets and the cut faces).
pub fn run_volume(args: &Args) -> Result<(), Failure> {
    let total = Instant::now();
    let mut times = StageTimes::new();
    let (mesh, stroke) = timed(&mut times, "read", || read_volume(args))?;
    let (mut obj, blade_length, before, bvh) = timed(&mut times, "build", || build_volume(args, mesh))?;
    let mut play = VolumeStroke::new(&obj, bvh, blade_length, args);
    play.run(&mut obj, &stroke);
    times.insert("collision".to_owned(), collision_ms_round(play.collision_ms));
    times.insert("cut".to_owned(), play.cut_ms);
    let report = timed(&mut times, "check", || volume_report(&obj, &play, &before))?;
    timed(&mut times, "write", || write_cut(args, &obj, Some(args.open_cut)))?;
    times.insert("total".to_owned(), ms(total));
    let report = VolumeReport {
        stage_times_ms: times,
        ..report
    };
    print_volume(&report);
    write_report(args.json.as_deref(), &report)
}

/// Reads the tet mesh and the stroke.
fn read_volume(args: &Args) -> Result<(VolumeMesh, Vec<Sample>), Failure> {
    let mesh = match incise_core::io::read_mesh(&args.mesh).map_err(Failure::input)? {
        incise_core::io::MeshData::Volume(m) => m,
        incise_core::io::MeshData::Surface(_) => {
            return Err(Failure::input(anyhow!(
                "{}: a surface mesh; --kind volume needs tetrahedra (.msh, .node/.ele, .vtu)",
                args.mesh.display()
            )));
        }
    };
    let stroke = read_stroke(&args.path).map_err(Failure::input)?;
    Ok((mesh, stroke))
}

/// The volume before the cut, and its tet count.
#[derive(Clone, Copy, Debug)]
struct VolumeBefore {
    /// Mass, rest volume and tet components.
    before: Before,
    /// Tets.
    tets: usize,
}

/// The volume as built, the blade length, what the volume was before the cut, and the
/// BVH over its tets.
type BuiltVolume = (DeformableObject, f32, VolumeBefore, Bvh<Aabb>);

/// Builds the volume (orientation fixed), renders it with `--render-before`, and builds
/// the BVH over its tets.
fn build_volume(args: &Args, mesh: VolumeMesh) -> Result<BuiltVolume, Failure> {
    let (lo, hi) = bbox(&mesh.positions);
    let blade_length = blade_length(args, (hi - lo).length())?;
    let obj = incise_core::mesh::VolumeBuilder::new(mesh.positions, mesh.tets)
        .fix_orientation(true)
        .build()
        .with_context(|| format!("{}: not a valid volume", args.mesh.display()))
        .map_err(Failure::input)?;
    render_before(args, &obj)?;
    let before = VolumeBefore {
        tets: obj.tets().map_or(0, |t| t.len()),
        before: Before {
            mass: obj.total_mass(),
            measure: obj.rest_measure(),
            components: volume_components(&obj),
        },
    };
    let bvh = Bvh::build_tets(obj.nodes().positions(), obj.tets().expect("a volume"));
    Ok((obj, blade_length, before, bvh))
}

/// A scalpel's stroke through a volume: the cutter, the tet BVH it patches after every
/// re-mesh, the query scratch, and the time and steps so far.
struct VolumeStroke {
    blade: Scalpel,
    cutter: VolumeCutter,
    bvh: Bvh<Aabb>,
    mean_edge: f32,
    ws: SweptQueryWorkspace,
    hits: Vec<SweptHit>,
    ends: Vec<TetEndPierce>,
    candidates: Vec<u32>,
    /// Collision time so far (ms).
    collision_ms: f64,
    /// Cut time so far (ms).
    cut_ms: f64,
    /// Sub-steps played.
    steps: usize,
}

impl VolumeStroke {
    /// The stroke's state before its first step on `obj` (its tets in `bvh`): a cutter
    /// with `--epsilon` and `--snap-face-points`.
    fn new(obj: &DeformableObject, bvh: Bvh<Aabb>, blade_length: f32, args: &Args) -> Self {
        let mut cutter = VolumeCutter::new(CutParameters {
            snap_epsilon: args.epsilon,
            ..Default::default()
        });
        cutter.set_snap_face_points(args.snap_face_points);
        Self {
            blade: Scalpel { length: blade_length },
            cutter,
            bvh,
            mean_edge: mean_edge(obj),
            ws: SweptQueryWorkspace::new(),
            hits: Vec::new(),
            ends: Vec::new(),
            candidates: Vec::new(),
            collision_ms: 0.0,
            cut_ms: 0.0,
            steps: 0,
        }
    }

    /// Plays `stroke` through `obj`, then finishes the open cuts.
    fn run(&mut self, obj: &mut DeformableObject, stroke: &[Sample]) {
        substeps(self.blade, stroke, self.mean_edge, |p0, p1| {
            self.step(obj, p0, p1)
        });
        let t = Instant::now();
        let out = self.cutter.finish(obj);
        self.patch(obj, &out);
        self.cut_ms += ms(t);
    }

    /// One sub-step from pose `p0` to `p1`: the swept query and the end pierces, then
    /// the cut and the BVH patch.
    fn step(&mut self, obj: &mut DeformableObject, p0: (Vec3, Quat), p1: (Vec3, Quat)) {
        let t = Instant::now();
        let blade = self.blade;
        let (e0, e1) = (blade.active_edge(p0.0, p0.1), blade.active_edge(p1.0, p1.1));
        let sweep = SweptEdge::new(e0.0, e0.1, e1.0, e1.1);
        let tets = obj.tets().expect("a volume");
        swept_hits(
            &self.bvh,
            obj.nodes().positions(),
            tets,
            self.cutter.excluded(),
            &sweep,
            &mut self.ws,
            &mut self.hits,
        );
        // Where the blade's end paths (and its first position) cross the tets' faces.
        self.ends.clear();
        sweep_end_pierces_tets(
            &self.bvh,
            obj.nodes().positions(),
            tets,
            self.cutter.excluded(),
            SweepBoundary {
                e0,
                e1,
                start_edge: self.steps == 0,
            },
            &mut self.candidates,
            &mut self.ends,
        );
        self.collision_ms += ms(t);
        let t = Instant::now();
        let out = self
            .cutter
            .step_with_ends(obj, &self.hits, &self.ends, blade.sweep_normal(p0, p1));
        self.patch(obj, &out);
        self.cut_ms += ms(t);
        self.steps += 1;
    }

    /// Replaces the BVH leaves of the tets a re-mesh removed or inserted.
    fn patch(&mut self, obj: &DeformableObject, out: &CutOutcome) {
        if out.removed_tets.is_empty() && out.inserted_tets.is_empty() {
            return;
        }
        let tets = obj.tets().expect("a volume");
        let slots = out.removed_tets.iter().chain(&out.inserted_tets).copied();
        self.bvh.replace_leaves(slots, obj.nodes().positions(), tets);
    }
}

/// Checks the cut volume (well formed, conforming) and makes its report (stage times
/// still empty).
fn volume_report(
    obj: &DeformableObject,
    play: &VolumeStroke,
    before: &VolumeBefore,
) -> Result<VolumeReport, Failure> {
    obj.check_well_formed()
        .context("the cut object is not well formed")
        .map_err(Failure::property)?;
    check_conforming_volume(obj)
        .context("the cut volume is not conforming")
        .map_err(Failure::property)?;
    let q = created_tet_quality(obj);
    let cutter = &play.cutter;
    let c = cutter.counters();
    let remesh_ms = c.remesh_time.as_secs_f64() * 1e3;
    let created = c.primitives_created + c.temporary_created;
    Ok(VolumeReport {
        tets_before: before.tets,
        tets_after: obj.tets().map_or(0, |t| t.len()),
        tets_cut: c.primitives_cut,
        tets_created: c.primitives_created,
        temporary_created: c.temporary_created,
        nodes_created: c.nodes_created,
        nodes_duplicated: c.nodes_duplicated,
        skipped_by_reason: cutter
            .tet_skips()
            .iter()
            .map(|(k, v)| (format!("{k:?}"), *v))
            .collect(),
        rejected: c
            .skipped
            .get(&incise_core::cut::SkipReason::Rejected)
            .copied()
            .unwrap_or(0),
        mass_before: before.before.mass,
        mass_after: obj.total_mass(),
        measure_before: before.before.measure,
        measure_after: obj.rest_measure(),
        components_before: before.before.components,
        components_after: volume_components(obj),
        created_tets: q.count,
        min_dihedral_deg: q.min_dihedral_deg,
        min_radius_ratio: q.min_radius_ratio,
        cut_faces: cut_faces(obj),
        cone_fallbacks: cutter.cone_fallbacks(),
        partial_outcomes: partial_outcomes(cutter),
        end_openings: cutter.end_openings(),
        snapped_face_points: cutter.snapped_face_points(),
        steps: play.steps,
        remeshes: c.remeshes,
        remesh_ms,
        us_per_tet_remeshed: if created > 0 {
            remesh_ms * 1e3 / created as f64
        } else {
            0.0
        },
        stage_times_ms: BTreeMap::new(),
    })
}

/// Boundary triangles on the cut surface.
fn cut_faces(obj: &DeformableObject) -> usize {
    obj.triangles()
        .iter()
        .filter(|(s, _)| obj.triangles().flags(*s).contains(ElementFlags::CUT_SURFACE))
        .count()
}

/// The cutter's partial re-meshes by `family/face points/outcome`.
fn partial_outcomes(cutter: &VolumeCutter) -> BTreeMap<String, usize> {
    cutter
        .partial_outcomes()
        .iter()
        .map(|((kind, faces, outcome), n)| (format!("{kind:?}/{faces}/{outcome:?}"), *n))
        .collect()
}

/// Prints the one-line summary of a volume cut.
fn print_volume(report: &VolumeReport) {
    println!(
        "cut {} tets -> {} created ({} temporary), {} nodes created ({} duplicated), {} skipped; \
         components {} -> {}; volume {:.6e} -> {:.6e}; mass {:.6e} -> {:.6e}; min dihedral {:.2} deg",
        report.tets_cut,
        report.tets_created,
        report.temporary_created,
        report.nodes_created,
        report.nodes_duplicated,
        report.skipped_by_reason.values().sum::<usize>(),
        report.components_before,
        report.components_after,
        report.measure_before,
        report.measure_after,
        report.mass_before,
        report.mass_after,
        report.min_dihedral_deg
    );
}

/// A copy of `obj` whose cut-face nodes moved `d` along the mean outward normal of their
/// cut faces (the two sides move apart; front nodes, shared by both, stay).
pub(super) fn opened(obj: &DeformableObject, d: f32) -> DeformableObject {
    let mut o = obj.clone();
    if d == 0.0 {
        return o;
    }
    let p = obj.nodes().positions();
    let mut n = vec![Vec3::ZERO; p.len()];
    for (s, t) in obj.triangles().iter() {
        if obj.triangles().flags(s).contains(ElementFlags::CUT_SURFACE) {
            let [a, b, c] = t.map(|i| p[i as usize]);
            let w = (b - a).cross(c - a);
            for &i in &t {
                n[i as usize] += w;
            }
        }
    }
    for (x, v) in o.nodes_mut().positions_mut().iter_mut().zip(&n) {
        *x += v.normalize_or_zero() * d;
    }
    o
}

/// `x` (ms) rounded to the microsecond.
fn collision_ms_round(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}
