//! `incise run SCENE.toml --path TOOL=STROKE.csv … [--out DIR] [--json FILE]`: runs a
//! scene offline with scripted tools.
//!
//! Each `--path` names a tool of the scene (its `name`, or its id) and a stroke CSV
//! (`t,px,py,pz,qx,qy,qz,qw,jaw`). The scene is stepped at its `dt` from t = 0 until the
//! longest stroke ends, each tool following its stroke (linear in position and jaw,
//! normalised-linear in orientation); tools without a stroke stay out of the scene.
//! Then the tools are withdrawn (open records re-meshed), every object is checked
//! (well-formed, conforming) and the result is written: each object as OBJ (and VTU for
//! volumes), `render.png` (the first object, cut faces highlighted) and `report.json`
//! into DIR; the report also to `--json FILE`. Keys are documented in `docs/tools.md`.
//! Exit status 1 when an object is not well formed afterwards.
//!
//! `incise cut --tool scissors|loop` runs through [`cut_with_tool`] here.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, anyhow};
use glam::{Quat, Vec3};
use incise_core::cut::{check_conforming, check_conforming_volume, components, volume_components};
use incise_core::io::MeshData;
use incise_core::mesh::{ObjectKind, SpringMaterial};
use incise_core::scene::Scene;
use incise_core::sim::scene_file::{LoadedScene, Needs, ToolSpec, build_object, load_scene};
use incise_core::sim::{Pose, Simulation};
use incise_ipc::stroke::{StrokeSample, read_stroke, sample_at};
use incise_tools::render::{RenderOptions, render_object, write_png};
use serde_json::json;

use crate::Failure;
use crate::cmd::common::{cut_parameters, write_json, write_outputs};

/// Arguments of `incise run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// `TOOL=STROKE.csv`: the stroke of a tool (by name or id); repeat for several tools.
    #[arg(long = "path", value_name = "TOOL=STROKE")]
    pub paths: Vec<String>,
    /// Output folder (meshes, render.png, report.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write the render here (PNG).
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Snapping distance as a fraction of the edge (0 disables).
    #[arg(long, default_value_t = 0.0)]
    pub epsilon: f32,
    /// Cut the rest shape: no dynamics between tool steps.
    #[arg(long)]
    pub no_dynamics: bool,
}

/// Finds the tool a `--path` names (its name first, then its id).
fn find_tool(specs: &[&ToolSpec], key: &str) -> Option<u32> {
    specs
        .iter()
        .find(|s| s.name == key)
        .or_else(|| {
            specs
                .iter()
                .find(|s| key.parse::<u32>().is_ok_and(|id| id == s.id))
        })
        .map(|s| s.id)
}

fn parse_paths(
    sim: &Simulation,
    paths: &[String],
) -> Result<Vec<(u32, PathBuf, Vec<StrokeSample>)>, Failure> {
    let specs = sim.tool_specs();
    let mut out: Vec<(u32, PathBuf, Vec<StrokeSample>)> = Vec::new();
    for p in paths {
        let (tool, file) = p
            .split_once('=')
            .ok_or_else(|| Failure::input(anyhow!("--path {p:?}: expected TOOL=STROKE.csv")))?;
        let id = find_tool(&specs, tool).ok_or_else(|| {
            let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
            Failure::input(anyhow!(
                "--path {p:?}: the scene has no tool {tool:?} (tools: {names:?})"
            ))
        })?;
        if out.iter().any(|(i, ..)| *i == id) {
            return Err(Failure::input(anyhow!(
                "--path {p:?}: tool {tool:?} has two strokes"
            )));
        }
        let file = PathBuf::from(file);
        let samples = read_stroke(&file)
            .with_context(|| format!("--path {p:?}"))
            .map_err(Failure::input)?;
        if samples.is_empty() {
            return Err(Failure::input(anyhow!("{}: the stroke is empty", file.display())));
        }
        out.push((id, file, samples));
    }
    Ok(out)
}

/// Plays every stroke through the simulation at the scene's time step, then withdraws
/// the tools; returns the number of steps.
fn play(sim: &mut Simulation, strokes: &[(u32, PathBuf, Vec<StrokeSample>)]) -> Result<u64, Failure> {
    let dt = sim.scene().parameters().dt as f64;
    let end = strokes
        .iter()
        .filter_map(|(_, _, s)| s.last().map(|l| l.t))
        .fold(0.0f64, f64::max);
    let steps = ((end / dt).ceil() as u64).clamp(1, 10_000_000);
    for k in 0..=steps {
        let t = k as f64 * dt;
        for (id, _, samples) in strokes {
            let Some(s) = sample_at(samples, t) else { continue };
            let pose = Pose {
                position: Vec3::from_array(s.position),
                orientation: Quat::from_array(s.orientation),
            };
            sim.set_tool_pose(*id, pose)
                .and_then(|_| sim.set_tool_jaw(*id, s.jaw))
                .map_err(|e| Failure::input(anyhow!("stroke of tool {id} at t = {t}: {e}")))?;
        }
        sim.step().map_err(Failure::property)?;
    }
    sim.finish();
    Ok(steps + 1)
}

/// Connected components of an object: of its tets for a volume, of its triangles
/// otherwise.
fn object_components(o: &incise_core::mesh::DeformableObject) -> usize {
    if o.kind() == ObjectKind::Volume {
        volume_components(o)
    } else {
        components(o)
    }
}

/// What `summarize` compares against: each object's mass, components and rest measure
/// before the run.
fn measure_before(scene: &Scene) -> Vec<(f64, usize, f64)> {
    scene
        .objects()
        .iter()
        .map(|o| (o.total_mass(), object_components(o), o.rest_measure()))
        .collect()
}

/// The report's per-object and per-tool sections, and whether every object is sound.
fn summarize(sim: &Simulation, before: &[(f64, usize, f64)]) -> (serde_json::Value, serde_json::Value, bool) {
    let mut sound = true;
    let objects: Vec<serde_json::Value> = sim
        .scene()
        .objects()
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let well_formed = o.check_well_formed().err().map(|e| e.to_string());
            let conforming = if o.kind() == ObjectKind::Volume {
                check_conforming_volume(o).err().map(|e| e.to_string())
            } else {
                check_conforming(o).err().map(|e| e.to_string())
            };
            sound &= well_formed.is_none() && conforming.is_none();
            json!({
                "name": sim.names()[i],
                "kind": format!("{:?}", o.kind()).to_lowercase(),
                "nodes": o.nodes().len(),
                "triangles": o.triangles().iter().count(),
                "tets": o.tets().map(|t| t.iter().count()),
                "has_uv": o.nodes().has_uv(),
                "has_bvh": sim.bvh(i).is_some(),
                "components_before": before[i].1,
                "components_after": object_components(o),
                "mass_before": before[i].0,
                "mass_after": o.total_mass(),
                "measure_before": before[i].2,
                "measure_after": o.rest_measure(),
                "well_formed": well_formed.is_none(),
                "well_formed_error": well_formed,
                "conforming": conforming.is_none(),
                "conforming_error": conforming,
                "primitives_cut": sim.cutter(i).map(|c| c.counters().primitives_cut),
                "primitives_created": sim.cutter(i).map(|c| c.counters().primitives_created),
                "nodes_created": sim.cutter(i).map(|c| c.counters().nodes_created),
                "skipped_cases": sim.cutter(i).map(|c| c.counters().skipped_cases()),
                "has_boundary_bvh": sim.boundary_bvh(i).is_some(),
            })
        })
        .collect();
    let tools: Vec<serde_json::Value> = sim
        .tool_specs()
        .iter()
        .map(|s| {
            json!({
                "id": s.id,
                "name": s.name,
                "kind": s.kind,
                "active_edges": sim.tool(s.id).map_or(0, |t| t.current_edges().len()),
                "stats": sim.tool_stats(s.id),
            })
        })
        .collect();
    (json!(objects), json!(tools), sound)
}

/// Runs `incise run`.
pub fn run(args: Args) -> Result<(), Failure> {
    let total = Instant::now();
    let loaded = load_scene(&args.scene).map_err(Failure::input)?;
    let mut sim = Simulation::new(loaded, cut_parameters(args.epsilon)?).map_err(Failure::input)?;
    sim.set_dynamics(!args.no_dynamics);
    let strokes = parse_paths(&sim, &args.paths)?;
    if strokes.is_empty() {
        return Err(Failure::input(anyhow!(
            "give at least one --path TOOL=STROKE.csv"
        )));
    }
    let before = measure_before(sim.scene());
    let steps = play(&mut sim, &strokes)?;
    let (objects, tools, sound) = summarize(&sim, &before);
    let needs = sim.needs();
    let report = json!({
        "scene": args.scene.display().to_string(),
        "strokes": strokes.iter().map(|(id, f, _)| json!({"tool": id, "file": f.display().to_string()})).collect::<Vec<_>>(),
        "steps": steps,
        "dt": sim.scene().parameters().dt,
        "dynamics": !args.no_dynamics,
        "needs": {"texture": needs.texture, "haptics": needs.haptics},
        "objects": objects,
        "tools": tools,
        "totals": sim.totals(),
        "wall_seconds": total.elapsed().as_secs_f64(),
    });
    finish_outputs(
        &sim,
        &report,
        args.out.as_deref(),
        args.json.as_deref(),
        args.render.as_deref(),
    )?;
    let t = sim.totals();
    println!(
        "run: {} steps, {} primitives cut -> {} created, {} skipped, {} failed re-meshes; {}",
        steps,
        t.primitives_cut,
        t.primitives_created,
        t.skipped_cases,
        t.failed_remeshes,
        if sound {
            "every object well formed"
        } else {
            "AN OBJECT IS NOT WELL FORMED"
        }
    );
    if !sound {
        return Err(Failure::property(anyhow!(
            "an object is not well formed after the run (see the report)"
        )));
    }
    Ok(())
}

fn finish_outputs(
    sim: &Simulation,
    report: &serde_json::Value,
    out: Option<&Path>,
    json_path: Option<&Path>,
    render: Option<&Path>,
) -> Result<(), Failure> {
    if let Some(dir) = out {
        write_outputs(dir, sim, report)?;
    }
    if let Some(j) = json_path {
        write_json(j, report)?;
    }
    if let (Some(png), Some(obj)) = (render, sim.scene().objects().first()) {
        let opts = RenderOptions {
            highlight_cut: true,
            ..RenderOptions::default()
        };
        write_png(png, &render_object(obj, &opts)).map_err(Failure::input)?;
    }
    Ok(())
}

/// `incise cut --tool scissors|loop`: the mesh as a one-object scene of `kind`
/// (`surface`, `layered` or `volume`; no dynamics, a material that parts on contact),
/// the tool of that kind following the stroke, through [`Simulation`] as `incise run`
/// (a volume: tet hits to its volume cutter); writes the mesh (`--out`), the render
/// (`--render`) and the JSON report (`--json`, the keys of `incise run`'s report).
#[allow(clippy::too_many_arguments)]
pub fn cut_with_tool(
    mesh: &Path,
    tool: &str,
    stroke: &Path,
    (kind, layer_thickness): (&str, Option<f32>),
    blade_length: Option<f32>,
    epsilon: f32,
    out: Option<&Path>,
    json_path: Option<&Path>,
    render: Option<&Path>,
) -> Result<(), Failure> {
    let total = Instant::now();
    if !matches!(tool, "scissors" | "loop") {
        return Err(Failure::input(anyhow!(
            "unknown tool {tool:?} (expected scalpel, scissors or loop)"
        )));
    }
    let data = incise_core::io::read_mesh(mesh).map_err(Failure::input)?;
    match (&data, kind == "volume") {
        (MeshData::Volume(_), false) => {
            return Err(Failure::input(anyhow!(
                "{}: a volume mesh; cut it with --kind volume",
                mesh.display()
            )));
        }
        (MeshData::Surface(_), true) => {
            return Err(Failure::input(anyhow!(
                "{}: a surface mesh; --kind volume needs tetrahedra (.msh, .node/.ele, .vtu)",
                mesh.display()
            )));
        }
        _ => {}
    }
    let p = data.positions();
    let (lo, hi) = p
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let diag = (hi - lo).length();
    let length = blade_length.unwrap_or(0.25 * diag);
    if !(length.is_finite() && length > 0.0) {
        return Err(Failure::input(anyhow!(
            "--blade-length must be > 0, got {length}"
        )));
    }
    let thickness = Some(layer_thickness.unwrap_or(0.01 * diag));
    // Like the scalpel branch of `incise cut`, a geometric cut: the tissue parts on
    // contact (breaking force 0); scissors still cut only while closing.
    let material = SpringMaterial {
        breaking_force: 0.0,
        ..SpringMaterial::default()
    };
    let obj = build_object(data, kind, 1.0, material, thickness, true)
        .with_context(|| format!("{}: not a valid {kind}", mesh.display()))
        .map_err(Failure::input)?;
    let mut scene = Scene::new(
        Default::default(),
        incise_core::dynamics::IntegratorParameters::with_dt(1e-3),
    );
    scene.add_object(obj);
    let loaded = LoadedScene {
        scene,
        names: vec![
            mesh.file_stem()
                .map_or("mesh".into(), |s| s.to_string_lossy().into_owned()),
        ],
        tools: vec![ToolSpec::new(tool, length)],
        threads: 1,
        needs: Needs::default(),
    };
    let mut sim = Simulation::new(loaded, cut_parameters(epsilon)?).map_err(Failure::input)?;
    sim.set_dynamics(false);
    let samples = read_stroke(stroke)
        .with_context(|| format!("stroke {}", stroke.display()))
        .map_err(Failure::input)?;
    let strokes = vec![(0u32, stroke.to_path_buf(), samples)];
    let before = measure_before(sim.scene());
    let steps = play(&mut sim, &strokes)?;
    let (objects, tools, sound) = summarize(&sim, &before);
    let c = sim.cutter(0).map(|c| c.counters().clone()).unwrap_or_default();
    let report = json!({
        "tool": tool,
        "primitives_cut": c.primitives_cut,
        "primitives_created": c.primitives_created,
        "nodes_created": c.nodes_created,
        "skipped_cases": c.skipped_cases(),
        "steps": steps,
        "objects": objects,
        "tools": tools,
        "totals": sim.totals(),
        "wall_seconds": total.elapsed().as_secs_f64(),
    });
    if let Some(o) = out {
        incise_core::io::write_object(o, &sim.scene().objects()[0]).map_err(Failure::input)?;
    }
    finish_outputs(&sim, &report, None, json_path, render)?;
    println!(
        "cut ({tool}): {} primitives -> {} created, {} skipped; components {} -> {}",
        c.primitives_cut,
        c.primitives_created,
        c.skipped_cases(),
        before[0].1,
        object_components(&sim.scene().objects()[0])
    );
    if !sound {
        return Err(Failure::property(anyhow!("the cut object is not well formed")));
    }
    Ok(())
}
