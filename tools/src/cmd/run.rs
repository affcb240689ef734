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
use incise_core::cut::{
    CutCounters, check_conforming, check_conforming_volume, components, volume_components,
};
use incise_core::io::MeshData;
use incise_core::mesh::{DeformableObject, ObjectKind, SpringMaterial};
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

/// The strokes of a run: each tool's id, its stroke file and the stroke.
type Strokes = Vec<(u32, PathBuf, Vec<StrokeSample>)>;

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

/// The strokes the `--path TOOL=STROKE.csv` arguments give, each tool at most once.
fn parse_paths(sim: &Simulation, paths: &[String]) -> Result<Strokes, Failure> {
    let specs = sim.tool_specs();
    let mut out: Strokes = Vec::new();
    for p in paths {
        let (id, tool, file) = parse_path(&specs, p)?;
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

/// Splits one `--path TOOL=STROKE.csv` into the tool's id, the tool as named and the file.
fn parse_path<'p>(specs: &[&ToolSpec], p: &'p str) -> Result<(u32, &'p str, &'p str), Failure> {
    let (tool, file) = p
        .split_once('=')
        .ok_or_else(|| Failure::input(anyhow!("--path {p:?}: expected TOOL=STROKE.csv")))?;
    let id = find_tool(specs, tool).ok_or_else(|| {
        let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        Failure::input(anyhow!(
            "--path {p:?}: the scene has no tool {tool:?} (tools: {names:?})"
        ))
    })?;
    Ok((id, tool, file))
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
fn object_components(o: &DeformableObject) -> usize {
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
            let (entry, ok) = object_summary(sim, i, o, before[i]);
            sound &= ok;
            entry
        })
        .collect();
    let tools: Vec<serde_json::Value> = sim.tool_specs().iter().map(|s| tool_summary(sim, s)).collect();
    (json!(objects), json!(tools), sound)
}

/// Object `i`'s entry of the report (against its mass, components and rest measure
/// `before`), and whether it is well formed and conforming.
fn object_summary(
    sim: &Simulation,
    i: usize,
    o: &DeformableObject,
    before: (f64, usize, f64),
) -> (serde_json::Value, bool) {
    let well_formed = o.check_well_formed().err().map(|e| e.to_string());
    let conforming = if o.kind() == ObjectKind::Volume {
        check_conforming_volume(o).err().map(|e| e.to_string())
    } else {
        check_conforming(o).err().map(|e| e.to_string())
    };
    let sound = well_formed.is_none() && conforming.is_none();
    let entry = json!({
        "name": sim.names()[i],
        "kind": format!("{:?}", o.kind()).to_lowercase(),
        "nodes": o.nodes().len(),
        "triangles": o.triangles().iter().count(),
        "tets": o.tets().map(|t| t.iter().count()),
        "has_uv": o.nodes().has_uv(),
        "has_bvh": sim.bvh(i).is_some(),
        "components_before": before.1,
        "components_after": object_components(o),
        "mass_before": before.0,
        "mass_after": o.total_mass(),
        "measure_before": before.2,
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
    });
    (entry, sound)
}

/// A tool's entry of the report.
fn tool_summary(sim: &Simulation, s: &ToolSpec) -> serde_json::Value {
    json!({
        "id": s.id,
        "name": s.name,
        "kind": s.kind,
        "active_edges": sim.tool(s.id).map_or(0, |t| t.current_edges().len()),
        "stats": sim.tool_stats(s.id),
    })
}

/// Runs `incise run`.
pub fn run(args: Args) -> Result<(), Failure> {
    let total = Instant::now();
    let (mut sim, strokes) = load(&args)?;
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
    print_summary(&sim, steps, sound)
}

/// Loads the scene and its strokes (at least one).
fn load(args: &Args) -> Result<(Simulation, Strokes), Failure> {
    let loaded = load_scene(&args.scene).map_err(Failure::input)?;
    let mut sim = Simulation::new(loaded, cut_parameters(args.epsilon)?).map_err(Failure::input)?;
    sim.set_dynamics(!args.no_dynamics);
    let strokes = parse_paths(&sim, &args.paths)?;
    if strokes.is_empty() {
        return Err(Failure::input(anyhow!(
            "give at least one --path TOOL=STROKE.csv"
        )));
    }
    Ok((sim, strokes))
}

/// Prints the one-line summary of `incise run`; fails when an object is not sound.
fn print_summary(sim: &Simulation, steps: u64, sound: bool) -> Result<(), Failure> {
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

/// Writes the outputs asked for: the folder `out`, the JSON report, the render.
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

/// What `incise cut --tool scissors|loop` cuts, with what, and where it writes.
#[derive(Clone, Copy, Debug)]
pub struct ToolCut<'a> {
    /// The mesh file.
    pub mesh: &'a Path,
    /// `scissors` or `loop`.
    pub tool: &'a str,
    /// The stroke CSV.
    pub stroke: &'a Path,
    /// `surface`, `layered` or `volume`.
    pub kind: &'a str,
    /// Layer thickness of a layered surface (default: 1 % of the bounding-box diagonal).
    pub layer_thickness: Option<f32>,
    /// Blade length (default: a quarter of the bounding-box diagonal).
    pub blade_length: Option<f32>,
    /// Snapping distance as a fraction of the edge.
    pub epsilon: f32,
    /// Write the cut mesh here.
    pub out: Option<&'a Path>,
    /// Write the JSON report here.
    pub json: Option<&'a Path>,
    /// Write the render here (PNG).
    pub render: Option<&'a Path>,
}

/// `incise cut --tool scissors|loop`: the mesh as a one-object scene of `kind`
/// (`surface`, `layered` or `volume`; no dynamics, a material that parts on contact),
/// the tool of that kind following the stroke, through [`Simulation`] as `incise run`
/// (a volume: tet hits to its volume cutter); writes the mesh (`--out`), the render
/// (`--render`) and the JSON report (`--json`, the keys of `incise run`'s report).
pub fn cut_with_tool(c: &ToolCut<'_>) -> Result<(), Failure> {
    let total = Instant::now();
    let tool = c.tool;
    if !matches!(tool, "scissors" | "loop") {
        return Err(Failure::input(anyhow!(
            "unknown tool {tool:?} (expected scalpel, scissors or loop)"
        )));
    }
    let mut sim = tool_cut_simulation(c, read_tool_cut_mesh(c)?)?;
    let samples = read_stroke(c.stroke)
        .with_context(|| format!("stroke {}", c.stroke.display()))
        .map_err(Failure::input)?;
    let strokes = vec![(0u32, c.stroke.to_path_buf(), samples)];
    let before = measure_before(sim.scene());
    let steps = play(&mut sim, &strokes)?;
    let (objects, tools, sound) = summarize(&sim, &before);
    let counters = sim.cutter(0).map(|c| c.counters().clone()).unwrap_or_default();
    let report = json!({
        "tool": tool,
        "primitives_cut": counters.primitives_cut,
        "primitives_created": counters.primitives_created,
        "nodes_created": counters.nodes_created,
        "skipped_cases": counters.skipped_cases(),
        "steps": steps,
        "objects": objects,
        "tools": tools,
        "totals": sim.totals(),
        "wall_seconds": total.elapsed().as_secs_f64(),
    });
    if let Some(o) = c.out {
        incise_core::io::write_object(o, &sim.scene().objects()[0]).map_err(Failure::input)?;
    }
    finish_outputs(&sim, &report, None, c.json, c.render)?;
    print_tool_cut(&sim, tool, &counters, before[0].1, sound)
}

/// Reads the mesh of a [`ToolCut`]: tets exactly when its kind is `volume`.
fn read_tool_cut_mesh(c: &ToolCut<'_>) -> Result<MeshData, Failure> {
    let data = incise_core::io::read_mesh(c.mesh).map_err(Failure::input)?;
    match (&data, c.kind == "volume") {
        (MeshData::Volume(_), false) => Err(Failure::input(anyhow!(
            "{}: a volume mesh; cut it with --kind volume",
            c.mesh.display()
        ))),
        (MeshData::Surface(_), true) => Err(Failure::input(anyhow!(
            "{}: a surface mesh; --kind volume needs tetrahedra (.msh, .node/.ele, .vtu)",
            c.mesh.display()
        ))),
        _ => Ok(data),
    }
}

/// The one-object scene of a [`ToolCut`] (its blade length and layer thickness
/// defaulting from the bounding-box diagonal), as a simulation without dynamics.
fn tool_cut_simulation(c: &ToolCut<'_>, data: MeshData) -> Result<Simulation, Failure> {
    let p = data.positions();
    let (lo, hi) = p
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let diag = (hi - lo).length();
    let length = c.blade_length.unwrap_or(0.25 * diag);
    if !(length.is_finite() && length > 0.0) {
        return Err(Failure::input(anyhow!(
            "--blade-length must be > 0, got {length}"
        )));
    }
    let thickness = Some(c.layer_thickness.unwrap_or(0.01 * diag));
    // Like the scalpel branch of `incise cut`, a geometric cut: the tissue parts on
    // contact (breaking force 0); scissors still cut only while closing.
    let material = SpringMaterial {
        breaking_force: 0.0,
        ..SpringMaterial::default()
    };
    let kind = c.kind;
    let obj = build_object(data, kind, 1.0, material, thickness, true)
        .with_context(|| format!("{}: not a valid {kind}", c.mesh.display()))
        .map_err(Failure::input)?;
    let loaded = one_object_scene(obj, c.mesh, ToolSpec::new(c.tool, length));
    let mut sim = Simulation::new(loaded, cut_parameters(c.epsilon)?).map_err(Failure::input)?;
    sim.set_dynamics(false);
    Ok(sim)
}

/// A scene of `obj` alone (named by the stem of `mesh`) and `tool`, at dt 1 ms, one thread.
fn one_object_scene(obj: DeformableObject, mesh: &Path, tool: ToolSpec) -> LoadedScene {
    let mut scene = Scene::new(
        Default::default(),
        incise_core::dynamics::IntegratorParameters::with_dt(1e-3),
    );
    scene.add_object(obj);
    LoadedScene {
        scene,
        names: vec![
            mesh.file_stem()
                .map_or("mesh".into(), |s| s.to_string_lossy().into_owned()),
        ],
        tools: vec![tool],
        threads: 1,
        needs: Needs::default(),
    }
}

/// Prints the one-line summary of a tool cut; fails when the object is not sound.
fn print_tool_cut(
    sim: &Simulation,
    tool: &str,
    c: &CutCounters,
    components_before: usize,
    sound: bool,
) -> Result<(), Failure> {
    println!(
        "cut ({tool}): {} primitives -> {} created, {} skipped; components {} -> {}",
        c.primitives_cut,
        c.primitives_created,
        c.skipped_cases(),
        components_before,
        object_components(&sim.scene().objects()[0])
    );
    if !sound {
        return Err(Failure::property(anyhow!("the cut object is not well formed")));
    }
    Ok(())
}
