//! What several subcommands share: parameter checks and output writing.

use std::path::Path;

use incise_tools::journal::{JournalHeader, JournalWriter};

use anyhow::{Context, anyhow};
use incise_core::cut::CutParameters;
use incise_core::io::write_object;
use incise_core::mesh::ObjectKind;
use incise_core::sim::Simulation;
use incise_tools::render::{RenderOptions, render_object, write_png};

use crate::Failure;

/// Cut parameters with snapping distance `epsilon` (a fraction of the edge, 0..0.5).
pub fn cut_parameters(epsilon: f32) -> Result<CutParameters, Failure> {
    if !(epsilon.is_finite() && (0.0..0.5).contains(&epsilon)) {
        return Err(Failure::input(anyhow!("--epsilon {epsilon} must be in [0, 0.5)")));
    }
    Ok(CutParameters {
        snap_epsilon: epsilon,
        ..CutParameters::default()
    })
}

/// The journal of a session on `scene` as `sim` was built, if `path` asks for one
/// (created, its header written).
pub fn open_journal(
    path: Option<&Path>,
    scene: &Path,
    sim: &Simulation,
    cut: CutParameters,
    threads: usize,
    session: &str,
) -> Result<Option<JournalWriter>, Failure> {
    let Some(p) = path else { return Ok(None) };
    JournalHeader::new(scene, sim, cut, threads, session)
        .and_then(|h| JournalWriter::create(p, &h))
        .map(Some)
        .map_err(Failure::input)
}

/// Writes `value` as pretty JSON to `path`.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Failure::input(anyhow!(e)))?;
    std::fs::write(path, text + "\n")
        .with_context(|| format!("cannot write {}", path.display()))
        .map_err(Failure::input)
}

/// Writes every object (OBJ, and VTU for volumes), a render of the first object with the
/// cut highlighted (`render.png`) and `report.json` into `dir`.
pub fn write_outputs(
    dir: &Path,
    sim: &Simulation,
    report: &serde_json::Value,
) -> Result<Vec<String>, Failure> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create {}", dir.display()))
        .map_err(Failure::input)?;
    let mut written = write_objects(dir, sim)?;
    if let Some(obj) = sim.scene().objects().first() {
        let img = render_object(
            obj,
            &RenderOptions {
                highlight_cut: true,
                ..RenderOptions::default()
            },
        );
        let p = dir.join("render.png");
        write_png(&p, &img).map_err(Failure::input)?;
        written.push(p.display().to_string());
    }
    let p = dir.join("report.json");
    write_json(&p, report)?;
    written.push(p.display().to_string());
    Ok(written)
}

/// Writes every object into `dir` as `NAME.obj` (and `NAME.vtu` for a volume); returns
/// the paths written.
fn write_objects(dir: &Path, sim: &Simulation) -> Result<Vec<String>, Failure> {
    let mut written = Vec::new();
    for (obj, name) in sim.scene().objects().iter().zip(sim.names()) {
        let mut exts = vec!["obj"];
        if obj.kind() == ObjectKind::Volume {
            exts.push("vtu");
        }
        for ext in exts {
            let p = dir.join(format!("{name}.{ext}"));
            write_object(&p, obj)
                .with_context(|| format!("writing {}", p.display()))
                .map_err(Failure::input)?;
            written.push(p.display().to_string());
        }
    }
    Ok(written)
}
