//! `incise cut`: cut a mesh offline with a scripted tool stroke.
//!
//! `incise cut --mesh FILE --tool scalpel|scissors|loop --path STROKE.csv
//! [--kind surface|layered|volume] [--out FILE] [--json FILE] [--epsilon E]
//! [--blade-length L] [--layer-thickness H]`
//!
//! A scalpel is played here ([`run_volume`] for a volume); scissors and a loop, for
//! every kind, go through the simulation (`incise_core::sim::Simulation`, as in
//! `incise run`) with `run::cut_with_tool`.
//!
//! The stroke CSV has the header `t,px,py,pz,qx,qy,qz,qw,jaw` (seconds; mesh units; unit
//! quaternion x, y, z, w; jaw in radians, ignored by a scalpel). The scalpel's active
//! edge runs from the tool origin along its −z axis and cuts along its +x axis. The
//! JSON report's keys are documented in `docs/cutting.md`.
//!
//! Meshes are read with `incise_core::io::read_mesh` (any surface format, uv kept) and
//! written with `io::write_object`; strokes with `incise_ipc::stroke::read_stroke`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, anyhow, bail};
use glam::{Quat, Vec3};
use incise_core::cut::{CutParameters, Scalpel, SurfaceCutter, check_conforming, components};
use incise_core::mesh::{DeformableObject, ElementFlags, SpringMaterial, SurfaceBuilder};
use serde::Serialize;

use incise_tools::render::{RenderOptions, render_object, write_png};

use crate::Failure;

/// What the mesh is cut as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// A single surface.
    Surface,
    /// A surface and an inner copy offset by `--layer-thickness`, joined by springs.
    Layered,
    /// A tetrahedral volume (`.msh`, `.node`/`.ele`, `.vtu`); see [`run_volume`].
    Volume,
}

/// Arguments of `incise cut`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Mesh to cut: a surface (OBJ, …) or, with `--kind volume`, tetrahedra (`.msh`,
    /// `.node`/`.ele`, `.vtu`).
    #[arg(long)]
    pub mesh: PathBuf,
    /// Tool: `scalpel`, `scissors` (jaw from the stroke's `jaw` column) or `loop` (a
    /// 20-edge wire tightened as `jaw` goes from 1 to 0).
    #[arg(long, default_value = "scalpel")]
    pub tool: String,
    /// Stroke CSV: `t,px,py,pz,qx,qy,qz,qw,jaw`.
    #[arg(long)]
    pub path: PathBuf,
    /// Cut as a single surface, a layered surface or a tetrahedral volume.
    #[arg(long, value_enum, default_value_t = Kind::Surface)]
    pub kind: Kind,
    /// Write the cut mesh here (OBJ).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Snapping distance as a fraction of the edge (0 disables).
    #[arg(long, default_value_t = 0.0)]
    pub epsilon: f32,
    /// `--kind volume`: snap face points near a sub-triangle edge onto it instead of
    /// making no face node there (`VolumeCutter::set_snap_face_points`; off by default).
    #[arg(long)]
    pub snap_face_points: bool,
    /// Blade length (default: a quarter of the mesh's bounding-box diagonal).
    #[arg(long)]
    pub blade_length: Option<f32>,
    /// Layer thickness of `--kind layered` (default: 1 % of the bounding-box diagonal).
    #[arg(long)]
    pub layer_thickness: Option<f32>,
    /// Render the mesh before the cut to this PNG.
    #[arg(long)]
    pub render_before: Option<PathBuf>,
    /// Render the cut mesh to this PNG (created triangles highlighted).
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// `--kind volume`: for the render only, move the cut faces' nodes this far (mesh
    /// units) along their outward normals so the closed cut shows (default 0).
    #[arg(long, default_value_t = 0.0)]
    pub open_cut: f32,
}

/// One sample of a stroke.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Tool origin.
    pub position: Vec3,
    /// Tool orientation.
    pub rotation: Quat,
}

/// Reads a stroke CSV (`t,px,py,pz,qx,qy,qz,qw,jaw`) with the shared parser.
pub fn read_stroke(path: &Path) -> anyhow::Result<Vec<Sample>> {
    let samples =
        incise_ipc::stroke::read_stroke(path).with_context(|| format!("stroke {}", path.display()))?;
    if samples.len() < 2 {
        bail!("{}: a stroke needs at least two samples", path.display());
    }
    Ok(samples
        .iter()
        .map(|s| Sample {
            position: Vec3::from_array(s.position),
            rotation: Quat::from_array(s.orientation),
        })
        .collect())
}

/// The JSON report of `incise cut` (keys documented in `docs/cutting.md`).
#[derive(Debug, Serialize)]
pub struct Report {
    /// Primitives re-meshed permanently.
    pub primitives_cut: usize,
    /// Permanent triangles created.
    pub primitives_created: usize,
    /// Temporary pieces created around crack tips.
    pub temporary_created: usize,
    /// Nodes created.
    pub nodes_created: usize,
    /// Nodes duplicated where the cut opened.
    pub nodes_duplicated: usize,
    /// Records left unchanged because their pattern is not in the case table.
    pub skipped_cases: usize,
    /// Skipped cases by reason.
    pub skipped_by_reason: BTreeMap<String, usize>,
    /// Total mass before and after (kg or mesh units).
    pub mass_before: f64,
    /// Total mass after.
    pub mass_after: f64,
    /// Rest area before (both layers for a layered surface).
    pub measure_before: f64,
    /// Rest area after.
    pub measure_after: f64,
    /// Connected components before.
    pub components_before: usize,
    /// Connected components after.
    pub components_after: usize,
    /// Smallest shape quality `4√3·A / (l1² + l2² + l3²)` (1 equilateral) of the
    /// permanent triangles the cut created (1 when none).
    pub min_quality: f64,
    /// Smallest angle of the created triangles, in degrees.
    pub min_angle_deg: f64,
    /// Wall time per stage (ms): read, build, collision, cut, check, write, total.
    pub stage_times_ms: BTreeMap<String, f64>,
    /// Steps (sub-steps of the stroke) and re-meshes.
    pub steps: usize,
    /// Applied re-meshes.
    pub remeshes: usize,
}

fn bbox(p: &[Vec3]) -> (Vec3, Vec3) {
    p.iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

/// `--blade-length`, or a quarter of the bounding-box diagonal `diag`; must be positive.
fn blade_length(args: &Args, diag: f32) -> Result<f32, Failure> {
    let l = args.blade_length.unwrap_or(0.25 * diag);
    if !(l.is_finite() && l > 0.0) {
        return Err(Failure::input(anyhow!("--blade-length must be > 0, got {l}")));
    }
    Ok(l)
}

/// Shape quality and smallest angle (degrees) of the created permanent triangles.
fn created_quality(obj: &DeformableObject) -> (f64, f64) {
    let r = obj.nodes().rest_positions();
    let mut q = 1.0f64;
    let mut ang = 60.0f64;
    for (s, t) in obj.triangles().iter() {
        let f = obj.triangles().flags(s);
        if !f.contains(ElementFlags::CUT_CREATED) || f.contains(ElementFlags::TEMPORARY) {
            continue;
        }
        let p = t.map(|i| r[i as usize].as_dvec3());
        let e = [p[1] - p[0], p[2] - p[1], p[0] - p[2]];
        let area = 0.5 * e[0].cross(-e[2]).length();
        let l2: f64 = e.iter().map(|v| v.length_squared()).sum();
        q = q.min(4.0 * 3f64.sqrt() * area / l2);
        for k in 0..3 {
            let (u, v) = (e[k], -e[(k + 2) % 3]);
            ang = ang.min(u.angle_between(v).to_degrees());
        }
    }
    (q, ang)
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Runs `incise cut`.
pub fn run(args: Args) -> Result<(), Failure> {
    let total = Instant::now();
    if args.tool != "scalpel" {
        // Scissors and loop: multi-edge tools, through the simulation (`incise run`), for
        // every kind (a volume's tet hits go to its volume cutter there).
        return super::run::cut_with_tool(
            &args.mesh,
            &args.tool,
            &args.path,
            (
                match args.kind {
                    Kind::Surface => "surface",
                    Kind::Layered => "layered",
                    Kind::Volume => "volume",
                },
                args.layer_thickness,
            ),
            args.blade_length,
            args.epsilon,
            args.out.as_deref(),
            args.json.as_deref(),
            args.render.as_deref(),
        );
    }
    if !(args.epsilon.is_finite() && (0.0..0.5).contains(&args.epsilon)) {
        return Err(Failure::input(anyhow!(
            "--epsilon must be in [0, 0.5), got {}",
            args.epsilon
        )));
    }
    if args.kind == Kind::Volume {
        return run_volume(&args);
    }
    let mut times = BTreeMap::new();
    let t = Instant::now();
    let mesh = match incise_core::io::read_mesh(&args.mesh).map_err(Failure::input)? {
        incise_core::io::MeshData::Surface(m) => m,
        incise_core::io::MeshData::Volume(_) => {
            return Err(Failure::input(anyhow!(
                "{}: a volume mesh; cut it with --kind volume",
                args.mesh.display()
            )));
        }
    };
    let stroke = read_stroke(&args.path).map_err(Failure::input)?;
    times.insert("read".to_owned(), ms(t));

    let t = Instant::now();
    let (lo, hi) = bbox(&mesh.positions);
    let diag = (hi - lo).length();
    let blade_length = blade_length(&args, diag)?;
    let mut builder = SurfaceBuilder::new(mesh.positions, mesh.triangles);
    if let Some(uv) = mesh.uv {
        builder = builder.uv(uv);
    }
    if args.kind == Kind::Layered {
        builder = builder.layered(
            args.layer_thickness.unwrap_or(0.01 * diag),
            SpringMaterial::default(),
        );
    }
    let mut obj = builder
        .build()
        .with_context(|| format!("{}: not a valid surface", args.mesh.display()))
        .map_err(Failure::input)?;
    if let Some(png) = &args.render_before {
        write_png(png, &render_object(&obj, &RenderOptions::default())).map_err(Failure::input)?;
    }
    let mass_before = obj.total_mass();
    let measure_before = obj.rest_measure();
    let components_before = components(&obj);
    times.insert("build".to_owned(), ms(t));

    let (steps, collision_ms, cut_ms, cutter) = run_stroke(&mut obj, &stroke, blade_length, args.epsilon);
    times.insert("collision".to_owned(), collision_ms);
    times.insert("cut".to_owned(), cut_ms);

    let t = Instant::now();
    obj.check_well_formed()
        .context("the cut object is not well formed")
        .map_err(Failure::property)?;
    check_conforming(&obj)
        .context("the cut surface is not conforming")
        .map_err(Failure::property)?;
    let (min_quality, min_angle_deg) = created_quality(&obj);
    let c = cutter.counters();
    let report = Report {
        primitives_cut: c.primitives_cut,
        primitives_created: c.primitives_created,
        temporary_created: c.temporary_created,
        nodes_created: c.nodes_created,
        nodes_duplicated: c.nodes_duplicated,
        skipped_cases: c.skipped_cases(),
        skipped_by_reason: c.skipped.iter().map(|(k, v)| (format!("{k:?}"), *v)).collect(),
        mass_before,
        mass_after: obj.total_mass(),
        measure_before,
        measure_after: obj.rest_measure(),
        components_before,
        components_after: components(&obj),
        min_quality,
        min_angle_deg,
        stage_times_ms: BTreeMap::new(),
        steps,
        remeshes: c.remeshes,
    };
    times.insert("check".to_owned(), ms(t));
    let t = Instant::now();
    if let Some(png) = &args.render {
        let opts = RenderOptions {
            highlight_cut: true,
            ..Default::default()
        };
        write_png(png, &render_object(&obj, &opts)).map_err(Failure::input)?;
    }
    if let Some(out) = &args.out {
        incise_core::io::write_object(out, &obj).map_err(Failure::input)?;
    }
    times.insert("write".to_owned(), ms(t));
    times.insert("total".to_owned(), ms(total));
    let report = Report {
        stage_times_ms: times,
        ..report
    };
    println!(
        "cut {} primitives -> {} created ({} temporary), {} nodes created, {} skipped; components {} -> {}; \
         mass {:.6e} -> {:.6e}; min quality {:.3}",
        report.primitives_cut,
        report.primitives_created,
        report.temporary_created,
        report.nodes_created,
        report.skipped_cases,
        report.components_before,
        report.components_after,
        report.mass_before,
        report.mass_after,
        report.min_quality
    );
    if let Some(j) = &args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| Failure::input(anyhow!(e)))?;
        std::fs::write(j, text)
            .with_context(|| format!("cannot write {}", j.display()))
            .map_err(Failure::input)?;
    }
    Ok(())
}

/// Plays the stroke, sub-stepping so the blade moves at most a third of the mean edge
/// length per step; returns (steps, collision ms, cut ms, cutter).
fn run_stroke(
    obj: &mut DeformableObject,
    stroke: &[Sample],
    blade_length: f32,
    epsilon: f32,
) -> (usize, f64, f64, SurfaceCutter) {
    let r = obj.nodes().rest_positions();
    let mean_edge = obj
        .topology()
        .edges()
        .iter()
        .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length())
        .sum::<f32>()
        / obj.topology().edges().len().max(1) as f32;
    let blade = Scalpel { length: blade_length };
    let mut cutter = SurfaceCutter::new(CutParameters {
        snap_epsilon: epsilon,
        ..Default::default()
    });
    let (mut coll, mut cut, mut steps) = (0.0, 0.0, 0);
    for w in stroke.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (ea, eb) = (
            blade.active_edge(a.position, a.rotation),
            blade.active_edge(b.position, b.rotation),
        );
        let travel = (eb.0 - ea.0).length().max((eb.1 - ea.1).length());
        let n = ((travel / (0.33 * mean_edge)).ceil() as usize).clamp(1, 10_000);
        for k in 0..n {
            let s0 = k as f32 / n as f32;
            let s1 = (k + 1) as f32 / n as f32;
            let p0 = (a.position.lerp(b.position, s0), a.rotation.slerp(b.rotation, s0));
            let p1 = (a.position.lerp(b.position, s1), a.rotation.slerp(b.rotation, s1));
            let t = Instant::now();
            let hits = blade.sweep_hits(obj, blade.active_edge(p0.0, p0.1), blade.active_edge(p1.0, p1.1));
            coll += ms(t);
            let t = Instant::now();
            cutter.step(obj, &hits, blade.sweep_normal(p0, p1));
            cut += ms(t);
            steps += 1;
        }
    }
    let t = Instant::now();
    cutter.finish(obj);
    cut += ms(t);
    (steps, coll, cut, cutter)
}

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
/// with a [`incise_core::cut::VolumeCutter`] fed by a BVH over the tets (patched after
/// every re-mesh), checks every invariant and writes the object (VTU flags the created
/// tets and the cut faces).
pub fn run_volume(args: &Args) -> Result<(), Failure> {
    use incise_core::collision::node_path::{SweepBoundary, sweep_end_pierces_tets};
    use incise_core::collision::{Aabb, Bvh, SweptEdge, SweptQueryWorkspace, swept_hits};
    use incise_core::cut::volume::{
        VolumeCutter, check_conforming_volume, created_tet_quality, volume_components,
    };
    let total = Instant::now();
    let mut times = BTreeMap::new();
    let t = Instant::now();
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
    times.insert("read".to_owned(), ms(t));
    let t = Instant::now();
    let (lo, hi) = bbox(&mesh.positions);
    let blade_length = blade_length(args, (hi - lo).length())?;
    let mut obj = incise_core::mesh::VolumeBuilder::new(mesh.positions, mesh.tets)
        .fix_orientation(true)
        .build()
        .with_context(|| format!("{}: not a valid volume", args.mesh.display()))
        .map_err(Failure::input)?;
    if let Some(png) = &args.render_before {
        write_png(png, &render_object(&obj, &RenderOptions::default())).map_err(Failure::input)?;
    }
    let tets_before = obj.tets().map_or(0, |t| t.len());
    let (mass_before, measure_before) = (obj.total_mass(), obj.rest_measure());
    let components_before = volume_components(&obj);
    let mut bvh: Bvh<Aabb> = Bvh::build_tets(obj.nodes().positions(), obj.tets().expect("a volume"));
    times.insert("build".to_owned(), ms(t));

    let r = obj.nodes().rest_positions();
    let edges = obj.topology().edges();
    let mean_edge = edges
        .iter()
        .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length())
        .sum::<f32>()
        / edges.len().max(1) as f32;
    let blade = Scalpel { length: blade_length };
    let mut cutter = VolumeCutter::new(CutParameters {
        snap_epsilon: args.epsilon,
        ..Default::default()
    });
    cutter.set_snap_face_points(args.snap_face_points);
    let (mut coll, mut cut, mut steps) = (0.0, 0.0, 0usize);
    let mut ws = SweptQueryWorkspace::new();
    let mut hits = Vec::new();
    let (mut ends, mut candidates) = (Vec::new(), Vec::new());
    let patch = |bvh: &mut Bvh<Aabb>, obj: &DeformableObject, out: &incise_core::cut::CutOutcome| {
        if out.removed_tets.is_empty() && out.inserted_tets.is_empty() {
            return;
        }
        let tets = obj.tets().expect("a volume");
        let slots = out.removed_tets.iter().chain(&out.inserted_tets).copied();
        bvh.replace_leaves(slots, obj.nodes().positions(), tets);
    };
    for w in stroke.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (ea, eb) = (
            blade.active_edge(a.position, a.rotation),
            blade.active_edge(b.position, b.rotation),
        );
        let travel = (eb.0 - ea.0).length().max((eb.1 - ea.1).length());
        let n = ((travel / (0.33 * mean_edge)).ceil() as usize).clamp(1, 10_000);
        for k in 0..n {
            let s0 = k as f32 / n as f32;
            let s1 = (k + 1) as f32 / n as f32;
            let p0 = (a.position.lerp(b.position, s0), a.rotation.slerp(b.rotation, s0));
            let p1 = (a.position.lerp(b.position, s1), a.rotation.slerp(b.rotation, s1));
            let t = Instant::now();
            let (e0, e1) = (blade.active_edge(p0.0, p0.1), blade.active_edge(p1.0, p1.1));
            let sweep = SweptEdge::new(e0.0, e0.1, e1.0, e1.1);
            let tets = obj.tets().expect("a volume");
            swept_hits(
                &bvh,
                obj.nodes().positions(),
                tets,
                cutter.excluded(),
                &sweep,
                &mut ws,
                &mut hits,
            );
            // Where the blade's end paths (and its first position) cross the tets' faces.
            ends.clear();
            sweep_end_pierces_tets(
                &bvh,
                obj.nodes().positions(),
                tets,
                cutter.excluded(),
                SweepBoundary {
                    e0,
                    e1,
                    start_edge: steps == 0,
                },
                &mut candidates,
                &mut ends,
            );
            coll += ms(t);
            let t = Instant::now();
            let out = cutter.step_with_ends(&mut obj, &hits, &ends, blade.sweep_normal(p0, p1));
            patch(&mut bvh, &obj, &out);
            cut += ms(t);
            steps += 1;
        }
    }
    let t = Instant::now();
    let out = cutter.finish(&mut obj);
    patch(&mut bvh, &obj, &out);
    cut += ms(t);
    times.insert("collision".to_owned(), collision_ms_round(coll));
    times.insert("cut".to_owned(), cut);

    let t = Instant::now();
    obj.check_well_formed()
        .context("the cut object is not well formed")
        .map_err(Failure::property)?;
    check_conforming_volume(&obj)
        .context("the cut volume is not conforming")
        .map_err(Failure::property)?;
    let q = created_tet_quality(&obj);
    let c = cutter.counters();
    let remesh_ms = c.remesh_time.as_secs_f64() * 1e3;
    let created = c.primitives_created + c.temporary_created;
    let report = VolumeReport {
        tets_before,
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
        mass_before,
        mass_after: obj.total_mass(),
        measure_before,
        measure_after: obj.rest_measure(),
        components_before,
        components_after: volume_components(&obj),
        created_tets: q.count,
        min_dihedral_deg: q.min_dihedral_deg,
        min_radius_ratio: q.min_radius_ratio,
        cut_faces: obj
            .triangles()
            .iter()
            .filter(|(s, _)| obj.triangles().flags(*s).contains(ElementFlags::CUT_SURFACE))
            .count(),
        cone_fallbacks: cutter.cone_fallbacks(),
        partial_outcomes: cutter
            .partial_outcomes()
            .iter()
            .map(|((kind, faces, outcome), n)| (format!("{kind:?}/{faces}/{outcome:?}"), *n))
            .collect(),
        end_openings: cutter.end_openings(),
        snapped_face_points: cutter.snapped_face_points(),
        steps,
        remeshes: c.remeshes,
        remesh_ms,
        us_per_tet_remeshed: if created > 0 {
            remesh_ms * 1e3 / created as f64
        } else {
            0.0
        },
        stage_times_ms: BTreeMap::new(),
    };
    times.insert("check".to_owned(), ms(t));
    let t = Instant::now();
    if let Some(png) = &args.render {
        let opts = RenderOptions {
            highlight_cut: true,
            ..Default::default()
        };
        write_png(png, &render_object(&opened(&obj, args.open_cut), &opts)).map_err(Failure::input)?;
    }
    if let Some(out) = &args.out {
        incise_core::io::write_object(out, &obj).map_err(Failure::input)?;
    }
    times.insert("write".to_owned(), ms(t));
    times.insert("total".to_owned(), ms(total));
    let report = VolumeReport {
        stage_times_ms: times,
        ..report
    };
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
    if let Some(j) = &args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| Failure::input(anyhow!(e)))?;
        std::fs::write(j, text)
            .with_context(|| format!("cannot write {}", j.display()))
            .map_err(Failure::input)?;
    }
    Ok(())
}

/// A copy of `obj` whose cut-face nodes moved `d` along the mean outward normal of their
/// cut faces (the two sides move apart; front nodes, shared by both, stay).
fn opened(obj: &DeformableObject, d: f32) -> DeformableObject {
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

fn collision_ms_round(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}
