//! The cut run, stage by stage: check the options, read or generate the mesh, build the
//! scene and the simulation, run the interaction loops, finish, report.

use std::collections::BTreeMap;
use std::time::Instant;

use glam::Vec3;
use incise_core::cut::CutParameters;
use incise_core::io::{MeshData, read_mesh};
use incise_core::mesh::{DeformableObject, SpringMaterial};
use incise_core::scene::{Scene, procedural};
use incise_core::sim::Simulation;
use incise_core::sim::scene_file::{LoadedScene, ToolSpec, build_object};

use super::cut_options::{
    CutKind, CutRunError, CutRunOptions, CutRunProgress, CutTool, MAX_BLOCK, MAX_THREADS, MeshSource,
    StrokePoint,
};
use super::cut_report::{CutRunReport, LoopSample, rows, summary};
use super::cut_scene::{
    bbox, check_stroke, default_blade_length, generated_stroke, hold_base, mean_edge, scale_masses,
    stress_scene, subdivide,
};
use crate::process::cpu_seconds;

/// Cuts the mesh of `options` along its stroke, one [`Simulation::step`] per interaction
/// loop, calling `progress` after every loop, and returns the measured loops, the paper's
/// rows and the totals.
pub fn cut_run(
    options: &CutRunOptions,
    progress: &mut dyn FnMut(CutRunProgress),
) -> Result<CutRunReport, CutRunError> {
    let t = Instant::now();
    check_options(options)?;
    let (data, mesh) = load_mesh(&options.mesh)?;
    let kind = resolve_kind(options.kind, &data, &mesh)?;
    let mut setup_ms = BTreeMap::new();
    setup_ms.insert("read".to_owned(), ms(t));

    let t = Instant::now();
    let setup = build_scene(options, data, kind, &mesh)?;
    setup_ms.insert("build".to_owned(), ms(t));

    let t = Instant::now();
    let mut sim = simulation(setup.scene, setup.tool, options.threads)?;
    setup_ms.insert("simulation".to_owned(), ms(t));

    let loops = run_loops(&mut sim, &setup.poses, progress)?;
    let t = Instant::now();
    sim.finish();
    let finish_ms = ms(t);
    sim.scene().objects()[0]
        .check_well_formed()
        .map_err(CutRunError::NotWellFormed)?;
    let header = Header {
        mesh,
        kind,
        counts: setup.counts,
        blade_length: setup.blade_length,
        setup_ms,
    };
    Ok(report(options, header, &sim, loops, finish_ms))
}

/// The simulation of `scene` with its one tool (the BVH builds here).
fn simulation(scene: Scene, tool: ToolSpec, threads: usize) -> Result<Simulation, CutRunError> {
    let loaded = LoadedScene {
        scene,
        names: vec!["object".to_owned()],
        tools: vec![tool],
        threads,
        needs: Default::default(),
    };
    Simulation::new(loaded, CutParameters::default()).map_err(CutRunError::Simulation)
}

/// Checks what can be checked before the mesh is read.
fn check_options(o: &CutRunOptions) -> Result<(), CutRunError> {
    if !(1..=MAX_THREADS).contains(&o.threads) {
        return Err(CutRunError::Threads(o.threads));
    }
    if !(o.dt.is_finite() && o.dt > 0.0) {
        return Err(CutRunError::Dt(o.dt));
    }
    if !(o.advance.is_finite() && o.advance > 0.0 && o.advance <= 10.0) {
        return Err(CutRunError::Advance(o.advance));
    }
    match &o.stroke {
        Some(s) => check_stroke(s),
        None if o.tool != CutTool::Scalpel => Err(CutRunError::ToolNeedsStroke(o.tool)),
        None => Ok(()),
    }
}

/// The mesh and its name in the report (the file, or `block N`).
fn load_mesh(source: &MeshSource) -> Result<(MeshData, String), CutRunError> {
    match source {
        MeshSource::File(p) => Ok((
            read_mesh(p).map_err(CutRunError::MeshRead)?,
            p.display().to_string(),
        )),
        MeshSource::Block(n) if (1..=MAX_BLOCK).contains(n) => Ok((
            MeshData::Volume(procedural::tet_block(*n, 1.0)),
            format!("block {n}"),
        )),
        MeshSource::Block(n) => Err(CutRunError::BlockSize(*n)),
    }
}

/// The kind asked for, or the mesh's own; refuses a kind the mesh cannot be cut as.
fn resolve_kind(kind: Option<CutKind>, data: &MeshData, mesh: &str) -> Result<CutKind, CutRunError> {
    let own = if data.is_volume() {
        CutKind::Volume
    } else {
        CutKind::Surface
    };
    match (data.is_volume(), kind.unwrap_or(own)) {
        (true, CutKind::Surface | CutKind::Layered) => Err(CutRunError::VolumeAsSurface {
            mesh: mesh.to_owned(),
        }),
        (false, CutKind::Volume) => Err(CutRunError::SurfaceAsVolume {
            mesh: mesh.to_owned(),
        }),
        (_, kind) => Ok(kind),
    }
}

/// Counts of the object before the cut.
#[derive(Clone, Copy)]
struct Counts {
    nodes: usize,
    springs: usize,
    triangles: usize,
    tets: usize,
}

impl Counts {
    fn of(obj: &DeformableObject) -> Self {
        Self {
            nodes: obj.nodes().len(),
            springs: obj.springs().len(),
            triangles: obj.triangles().len(),
            tets: obj.tets().map_or(0, |t| t.len()),
        }
    }
}

/// The scene, its tool and the stroke split into interaction loops.
struct CutSetup {
    scene: Scene,
    tool: ToolSpec,
    poses: Vec<StrokePoint>,
    counts: Counts,
    blade_length: f32,
}

/// The object of `kind` with the default material, its masses scaled and its base held,
/// and its rest bounding box.
fn cut_object(
    o: &CutRunOptions,
    data: MeshData,
    kind: CutKind,
    mesh: &str,
) -> Result<(DeformableObject, (Vec3, Vec3)), CutRunError> {
    let material = SpringMaterial::default();
    let mut obj =
        build_object(data, kind.name(), 1.0, material, o.layer_thickness, false).map_err(|error| {
            CutRunError::Build {
                mesh: mesh.to_owned(),
                kind,
                error,
            }
        })?;
    scale_masses(&mut obj, material, o.dt);
    let bounds = bbox(obj.nodes().rest_positions());
    hold_base(&mut obj, bounds);
    Ok((obj, bounds))
}

/// Builds the object (masses scaled, base held), the tool and the stroke, and the scene.
fn build_scene(
    o: &CutRunOptions,
    data: MeshData,
    kind: CutKind,
    mesh: &str,
) -> Result<CutSetup, CutRunError> {
    let (obj, bounds) = cut_object(o, data, kind, mesh)?;
    let blade_length = o.blade_length.unwrap_or_else(|| default_blade_length(bounds));
    if !(blade_length.is_finite() && blade_length > 0.0) {
        return Err(CutRunError::BladeLength(blade_length));
    }
    let mut tool = ToolSpec::new(o.tool.name(), blade_length);
    tool.name = o.tool.name().to_owned();
    let stroke = match &o.stroke {
        Some(s) => s.clone(),
        None => generated_stroke(bounds, tool.jaw_max),
    };
    let poses = subdivide(&stroke, blade_length, o.advance * mean_edge(&obj));
    let counts = Counts::of(&obj);
    Ok(CutSetup {
        scene: stress_scene(o.integrator, o.dt, obj),
        tool,
        poses,
        counts,
        blade_length,
    })
}

/// The interaction loops as measured, and the wall and CPU time they took.
struct Loops {
    samples: Vec<LoopSample>,
    wall_seconds: f64,
    cpu_seconds: f64,
}

/// One [`Simulation::step`] per pose, each measured by [`step_once`].
fn run_loops(
    sim: &mut Simulation,
    poses: &[StrokePoint],
    progress: &mut dyn FnMut(CutRunProgress),
) -> Result<Loops, CutRunError> {
    let (wall0, cpu0) = (Instant::now(), cpu_seconds());
    let mut samples = Vec::with_capacity(poses.len());
    let mut before: Vec<Vec3> = Vec::new();
    for (i, point) in poses.iter().enumerate() {
        let sample = step_once(sim, point, &mut before)?;
        progress(CutRunProgress {
            done: i as u64 + 1,
            total: poses.len() as u64,
            primitives_cut: sample.primitives_cut,
        });
        samples.push(sample);
    }
    let wall_seconds = wall0.elapsed().as_secs_f64();
    let cpu_seconds = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    Ok(Loops {
        samples,
        wall_seconds,
        cpu_seconds,
    })
}

/// Moves the tool to `point`, steps once, and measures the loop and its stages
/// (`before`: scratch for the positions before the step).
fn step_once(
    sim: &mut Simulation,
    point: &StrokePoint,
    before: &mut Vec<Vec3>,
) -> Result<LoopSample, CutRunError> {
    sim.set_tool_pose(0, point.pose).map_err(CutRunError::Pose)?;
    sim.set_tool_jaw(0, point.jaw).map_err(CutRunError::Pose)?;
    let s0 = sim.totals().stage_seconds.clone();
    before.clear();
    before.extend_from_slice(sim.scene().objects()[0].nodes().positions());
    let t = Instant::now();
    sim.step().map_err(CutRunError::Step)?;
    let loop_ms = ms(t);
    let tot = sim.totals();
    let p = sim.scene().objects()[0].nodes().positions();
    let moved =
        p.iter().zip(before.iter()).filter(|(a, b)| a != b).count() + p.len().saturating_sub(before.len());
    let f = sim.force(0).unwrap_or_default();
    let s = &tot.stage_seconds;
    Ok(LoopSample {
        loop_ms,
        dynamics_ms: (s.dynamics - s0.dynamics) * 1e3,
        collision_ms: (s.collision - s0.collision) * 1e3,
        refit_ms: (s.refit - s0.refit) * 1e3,
        cut_ms: (s.cut - s0.cut) * 1e3,
        force_ms: (s.force_model - s0.force_model) * 1e3,
        nodes_updated: moved,
        primitives_cut: tot.primitives_cut,
        primitives_created: tot.primitives_created,
        cutting: f.touching || f.cutting,
    })
}

/// What the report says about the mesh and the setup.
struct Header {
    mesh: String,
    kind: CutKind,
    counts: Counts,
    blade_length: f32,
    setup_ms: BTreeMap<String, f64>,
}

fn report(o: &CutRunOptions, h: Header, sim: &Simulation, loops: Loops, finish_ms: f64) -> CutRunReport {
    let tot = sim.totals();
    CutRunReport {
        mesh: h.mesh,
        kind: h.kind.name().to_owned(),
        tool: o.tool.name().to_owned(),
        integrator: o.integrator.name().to_owned(),
        threads: o.threads,
        dt: o.dt,
        nodes: h.counts.nodes,
        springs: h.counts.springs,
        triangles: h.counts.triangles,
        tets: h.counts.tets,
        blade_length: h.blade_length,
        setup_ms: h.setup_ms,
        loops: loops.samples.len(),
        wall_seconds: loops.wall_seconds,
        cpu_seconds: loops.cpu_seconds,
        finish_ms,
        primitives_cut: tot.primitives_cut,
        primitives_created: tot.primitives_created,
        nodes_created: tot.nodes_created,
        skipped_cases: tot.skipped_cases,
        failed_remeshes: tot.failed_remeshes,
        summary: summary(&loops.samples),
        rows: rows(&loops.samples),
        per_loop: loops.samples,
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_generated_stroke_through_a_small_block_cuts_it_and_reports_every_loop() {
        let mut calls = 0;
        let r = cut_run(&CutRunOptions::new(MeshSource::Block(3)), &mut |p| {
            calls += 1;
            assert_eq!(p.done, calls);
        })
        .unwrap();
        assert_eq!((r.kind.as_str(), r.mesh.as_str()), ("volume", "block 3"));
        assert_eq!(r.tets, 6 * 27);
        assert_eq!(r.loops as u64, calls);
        assert!(r.primitives_cut > 0, "the stroke crosses the block");
        assert_eq!(r.rows[0].milestone, 0);
        assert_eq!(r.setup_ms.len(), 3);
    }

    #[test]
    fn bad_options_are_refused_with_the_offending_value() {
        let run = |o: CutRunOptions| cut_run(&o, &mut |_| {}).unwrap_err();
        let block = |n| CutRunOptions::new(MeshSource::Block(n));
        let missing = CutRunOptions::new(MeshSource::File("/nonexistent/mesh.obj".into()));
        assert!(matches!(
            run(CutRunOptions {
                dt: 0.0,
                ..missing.clone()
            }),
            CutRunError::Dt(_)
        ));
        assert!(matches!(run(missing), CutRunError::MeshRead(_)));
        assert!(matches!(run(block(0)), CutRunError::BlockSize(0)));
        let surface = CutRunOptions {
            kind: Some(CutKind::Surface),
            ..block(2)
        };
        assert!(matches!(run(surface), CutRunError::VolumeAsSurface { .. }));
        let scissors = CutRunOptions {
            tool: CutTool::Scissors,
            ..block(2)
        };
        assert!(matches!(
            run(scissors),
            CutRunError::ToolNeedsStroke(CutTool::Scissors)
        ));
        let point = StrokePoint {
            pose: incise_core::sim::Pose {
                position: Vec3::ZERO,
                orientation: glam::Quat::IDENTITY,
            },
            jaw: 0.0,
        };
        let short = CutRunOptions {
            stroke: Some(vec![point]),
            ..block(2)
        };
        assert!(matches!(run(short), CutRunError::StrokeTooShort(1)));
        let nan = StrokePoint {
            jaw: f32::NAN,
            ..point
        };
        let bad = CutRunOptions {
            stroke: Some(vec![point, nan]),
            ..block(2)
        };
        assert!(matches!(run(bad), CutRunError::StrokeSample(1)));
    }
}
