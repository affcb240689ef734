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

mod volume;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, anyhow, bail};
use glam::{Quat, Vec3};
use incise_core::cut::{CutParameters, Scalpel, SurfaceCutter, check_conforming, components};
use incise_core::mesh::{DeformableObject, ElementFlags, SpringMaterial, SurfaceBuilder, SurfaceMesh};
use serde::Serialize;

use incise_tools::render::{RenderOptions, render_object, write_png};

use self::volume::run_volume;
use super::run::ToolCut;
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

/// The bounding box of `p`.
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

/// Milliseconds since `t`.
fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Wall time per stage (ms), by stage name.
type StageTimes = BTreeMap<String, f64>;

/// Runs `f`, recording its wall time (ms) in `times` under `stage`.
fn timed<T>(times: &mut StageTimes, stage: &str, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let v = f();
    times.insert(stage.to_owned(), ms(t));
    v
}

/// The object before the cut, as the reports compare with it.
#[derive(Clone, Copy, Debug)]
struct Before {
    /// Total mass.
    mass: f64,
    /// Rest measure (area or volume).
    measure: f64,
    /// Connected components.
    components: usize,
}

/// Runs `incise cut`.
pub fn run(args: Args) -> Result<(), Failure> {
    let total = Instant::now();
    if args.tool != "scalpel" {
        // Scissors and loop: multi-edge tools, through the simulation (`incise run`), for
        // every kind (a volume's tet hits go to its volume cutter there).
        return super::run::cut_with_tool(&tool_cut(&args));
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
    let mut times = StageTimes::new();
    let (mesh, stroke) = timed(&mut times, "read", || read_surface(&args))?;
    let (mut obj, blade_length, before) = timed(&mut times, "build", || build_surface(&args, mesh))?;
    let (steps, collision_ms, cut_ms, cutter) = run_stroke(&mut obj, &stroke, blade_length, args.epsilon);
    times.insert("collision".to_owned(), collision_ms);
    times.insert("cut".to_owned(), cut_ms);
    let report = timed(&mut times, "check", || {
        surface_report(&obj, &cutter, before, steps)
    })?;
    timed(&mut times, "write", || write_cut(&args, &obj, None))?;
    times.insert("total".to_owned(), ms(total));
    let report = Report {
        stage_times_ms: times,
        ..report
    };
    print_surface(&report);
    write_report(args.json.as_deref(), &report)
}

/// What `incise cut --tool scissors|loop` hands to the simulation.
fn tool_cut(args: &Args) -> ToolCut<'_> {
    ToolCut {
        mesh: &args.mesh,
        tool: &args.tool,
        stroke: &args.path,
        kind: match args.kind {
            Kind::Surface => "surface",
            Kind::Layered => "layered",
            Kind::Volume => "volume",
        },
        layer_thickness: args.layer_thickness,
        blade_length: args.blade_length,
        epsilon: args.epsilon,
        out: args.out.as_deref(),
        json: args.json.as_deref(),
        render: args.render.as_deref(),
    }
}

/// Reads the surface mesh and the stroke.
fn read_surface(args: &Args) -> Result<(SurfaceMesh, Vec<Sample>), Failure> {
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
    Ok((mesh, stroke))
}

/// Builds the surface (layered with `--kind layered`), renders it with
/// `--render-before`; returns it, the blade length and what it was before the cut.
fn build_surface(args: &Args, mesh: SurfaceMesh) -> Result<(DeformableObject, f32, Before), Failure> {
    let (lo, hi) = bbox(&mesh.positions);
    let diag = (hi - lo).length();
    let blade_length = blade_length(args, diag)?;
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
    let obj = builder
        .build()
        .with_context(|| format!("{}: not a valid surface", args.mesh.display()))
        .map_err(Failure::input)?;
    render_before(args, &obj)?;
    let before = Before {
        mass: obj.total_mass(),
        measure: obj.rest_measure(),
        components: components(&obj),
    };
    Ok((obj, blade_length, before))
}

/// Renders the object before the cut to `--render-before`, if given.
fn render_before(args: &Args, obj: &DeformableObject) -> Result<(), Failure> {
    if let Some(png) = &args.render_before {
        write_png(png, &render_object(obj, &RenderOptions::default())).map_err(Failure::input)?;
    }
    Ok(())
}

/// Checks the cut surface (well formed, conforming) and makes its report (stage times
/// still empty).
fn surface_report(
    obj: &DeformableObject,
    cutter: &SurfaceCutter,
    before: Before,
    steps: usize,
) -> Result<Report, Failure> {
    obj.check_well_formed()
        .context("the cut object is not well formed")
        .map_err(Failure::property)?;
    check_conforming(obj)
        .context("the cut surface is not conforming")
        .map_err(Failure::property)?;
    let (min_quality, min_angle_deg) = created_quality(obj);
    let c = cutter.counters();
    Ok(Report {
        primitives_cut: c.primitives_cut,
        primitives_created: c.primitives_created,
        temporary_created: c.temporary_created,
        nodes_created: c.nodes_created,
        nodes_duplicated: c.nodes_duplicated,
        skipped_cases: c.skipped_cases(),
        skipped_by_reason: c.skipped.iter().map(|(k, v)| (format!("{k:?}"), *v)).collect(),
        mass_before: before.mass,
        mass_after: obj.total_mass(),
        measure_before: before.measure,
        measure_after: obj.rest_measure(),
        components_before: before.components,
        components_after: components(obj),
        min_quality,
        min_angle_deg,
        stage_times_ms: BTreeMap::new(),
        steps,
        remeshes: c.remeshes,
    })
}

/// Writes the render (`--render`, created triangles highlighted; a volume's cut opened
/// by `open_cut` first) and the cut mesh (`--out`).
fn write_cut(args: &Args, obj: &DeformableObject, open_cut: Option<f32>) -> Result<(), Failure> {
    if let Some(png) = &args.render {
        let opts = RenderOptions {
            highlight_cut: true,
            ..Default::default()
        };
        let image = match open_cut {
            Some(d) => render_object(&volume::opened(obj, d), &opts),
            None => render_object(obj, &opts),
        };
        write_png(png, &image).map_err(Failure::input)?;
    }
    if let Some(out) = &args.out {
        incise_core::io::write_object(out, obj).map_err(Failure::input)?;
    }
    Ok(())
}

/// Prints the one-line summary of a surface cut.
fn print_surface(report: &Report) {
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
}

/// Writes `report` as pretty JSON (no final newline) to `--json`, if given.
fn write_report(json: Option<&Path>, report: &impl Serialize) -> Result<(), Failure> {
    if let Some(j) = json {
        let text = serde_json::to_string_pretty(report).map_err(|e| Failure::input(anyhow!(e)))?;
        std::fs::write(j, text)
            .with_context(|| format!("cannot write {}", j.display()))
            .map_err(Failure::input)?;
    }
    Ok(())
}

/// The mean rest length of the object's edges.
fn mean_edge(obj: &DeformableObject) -> f32 {
    let r = obj.nodes().rest_positions();
    let edges = obj.topology().edges();
    edges
        .iter()
        .map(|e| (r[e[0] as usize] - r[e[1] as usize]).length())
        .sum::<f32>()
        / edges.len().max(1) as f32
}

/// Calls `step(p0, p1)` for each sub-step of `stroke`, each segment split so that the
/// blade's ends move at most a third of `mean_edge` per step.
fn substeps(
    blade: Scalpel,
    stroke: &[Sample],
    mean_edge: f32,
    mut step: impl FnMut((Vec3, Quat), (Vec3, Quat)),
) {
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
            step(p0, p1);
        }
    }
}

/// Plays the stroke, sub-stepping so the blade moves at most a third of the mean edge
/// length per step; returns (steps, collision ms, cut ms, cutter).
fn run_stroke(
    obj: &mut DeformableObject,
    stroke: &[Sample],
    blade_length: f32,
    epsilon: f32,
) -> (usize, f64, f64, SurfaceCutter) {
    let mean_edge = mean_edge(obj);
    let blade = Scalpel { length: blade_length };
    let mut cutter = SurfaceCutter::new(CutParameters {
        snap_epsilon: epsilon,
        ..Default::default()
    });
    let (mut coll, mut cut, mut steps) = (0.0, 0.0, 0);
    substeps(blade, stroke, mean_edge, |p0, p1| {
        let t = Instant::now();
        let hits = blade.sweep_hits(obj, blade.active_edge(p0.0, p0.1), blade.active_edge(p1.0, p1.1));
        coll += ms(t);
        let t = Instant::now();
        cutter.step(obj, &hits, blade.sweep_normal(p0, p1));
        cut += ms(t);
        steps += 1;
    });
    let t = Instant::now();
    cutter.finish(obj);
    cut += ms(t);
    (steps, coll, cut, cutter)
}
