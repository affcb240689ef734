//! `incise demo [--out DIR]`: the main job on a built-in default, as two processes.
//!
//! It loads the bundled patient-derived liver surface (`data/scenes/demo.toml`), spawns
//! the real `incise-haptic-loop` with a scripted scalpel stroke
//! (`data/strokes/demo_scalpel.csv`), serves the scene over iceoryx2 shared memory until
//! the stroke ends, and writes the cut mesh, a render and `report.json` to DIR.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use incise_core::cut::{check_conforming, components};
use incise_core::sim::Simulation;
use incise_core::sim::scene_file::load_scene;
use incise_ipc::CoreEndpoint;
use incise_tools::journal::{JournalHeader, JournalWriter};
use incise_tools::serve_loop::{ServeOptions, serve_journaled};

use crate::Failure;
use crate::cmd::common::{cut_parameters, write_outputs};

/// Arguments of `incise demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Session name (default: unique per run).
    #[arg(long)]
    pub session: Option<String>,
    /// Scene (default: the bundled `data/scenes/demo.toml`).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Stroke CSV for the scripted device (default: `data/strokes/demo_scalpel.csv`).
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// The haptic-loop binary (default: next to this executable).
    #[arg(long)]
    pub haptic_loop: Option<PathBuf>,
    /// Write the session journal here (replay it with `incise replay`).
    #[arg(long)]
    pub journal: Option<PathBuf>,
}

/// The bundled data folder: `$INCISE_DATA`, else the repository's `data/`, else `./data`.
pub fn data_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("INCISE_DATA") {
        return PathBuf::from(d);
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data");
    if repo.is_dir() {
        return repo;
    }
    PathBuf::from("data")
}

/// The `incise-haptic-loop` binary next to the running executable.
pub fn haptic_loop_binary() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the incise executable")?;
    let dir = exe.parent().ok_or_else(|| anyhow!("executable has no folder"))?;
    for cand in [dir.join("incise-haptic-loop"), dir.join("../incise-haptic-loop")] {
        if cand.is_file() {
            return Ok(cand);
        }
    }
    Err(anyhow!(
        "incise-haptic-loop not found next to {} (build it: cargo build --release)",
        exe.display()
    ))
}

struct KillOnDrop(Option<Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs `incise demo`.
pub fn run(args: Args) -> Result<(), Failure> {
    let data = data_dir();
    let scene_path = args
        .scene
        .clone()
        .unwrap_or_else(|| data.join("scenes/demo.toml"));
    let stroke = args
        .path
        .clone()
        .unwrap_or_else(|| data.join("strokes/demo_scalpel.csv"));
    incise_ipc::stroke::read_stroke(&stroke).map_err(Failure::input)?;
    let session = args.session.clone().unwrap_or_else(|| {
        format!(
            "demo-{}-{}",
            std::process::id(),
            Instant::now().elapsed().subsec_nanos()
        )
    });
    let haptic = match &args.haptic_loop {
        Some(p) => p.clone(),
        None => haptic_loop_binary().map_err(Failure::input)?,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))
        .map_err(Failure::input)?;

    let t0 = Instant::now();
    eprintln!("incise demo: loading {}", scene_path.display());
    let loaded = load_scene(&scene_path).map_err(Failure::input)?;
    let threads = loaded.threads;
    let cut = cut_parameters(0.0)?;
    let mut sim = Simulation::new(loaded, cut).map_err(Failure::input)?;
    let mut journal = match &args.journal {
        Some(p) => Some(
            JournalHeader::new(&scene_path, &sim, cut, threads, &session)
                .and_then(|h| JournalWriter::create(p, &h))
                .map_err(Failure::input)?,
        ),
        None => None,
    };
    let obj = &sim.scene().objects()[0];
    let mass_before = obj.total_mass();
    let measure_before = obj.rest_measure();
    let components_before = components(obj);
    eprintln!(
        "  {}: {} nodes, {} triangles, {} springs (loaded in {:.2} s)",
        sim.names()[0],
        obj.nodes().len(),
        obj.triangles().len(),
        obj.springs().len(),
        t0.elapsed().as_secs_f64()
    );
    let mut endpoint = CoreEndpoint::open(&session).map_err(Failure::input)?;
    let haptic_stats = args.out.join("haptic.json");
    eprintln!("  spawning {} (session {session})", haptic.display());
    let child = Command::new(&haptic)
        .arg("--session")
        .arg(&session)
        .arg("--device")
        .arg(format!("scripted:{}", stroke.display()))
        .arg("--stats")
        .arg(&haptic_stats)
        .stdin(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {}", haptic.display()))
        .map_err(Failure::input)?;
    let mut child = KillOnDrop(Some(child));
    let options = ServeOptions {
        exit_when_stroke_ends: true,
        connect_timeout: Some(Duration::from_secs(20)),
        duration: Some(Duration::from_secs(120)),
        progress_every: Some(Duration::from_millis(500)),
        ..Default::default()
    };
    let report = serve_journaled(&mut sim, &mut endpoint, &options, &|| false, journal.as_mut())?;
    // The haptic loop ends by itself shortly after its stroke; give it a moment.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut status = None;
    if let Some(c) = &mut child.0 {
        while Instant::now() < deadline {
            if let Some(s) = c.try_wait().context("waiting for the haptic loop")? {
                status = Some(s);
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    if status.is_some() {
        child.0 = None;
    }
    let haptic_json: serde_json::Value = std::fs::read_to_string(&haptic_stats)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or(serde_json::Value::Null);

    let obj = &sim.scene().objects()[0];
    let well_formed = obj.check_well_formed().map_err(|e| e.to_string());
    let conforming = check_conforming(obj).map_err(|e| e.to_string());
    let totals = sim.totals().clone();
    let json = serde_json::json!({
        "scene": scene_path.display().to_string(),
        "stroke": stroke.display().to_string(),
        "session": session,
        "primitives_cut": totals.primitives_cut,
        "primitives_created": totals.primitives_created,
        "nodes_created": totals.nodes_created,
        "skipped_cases": totals.skipped_cases,
        "mass_before": mass_before,
        "mass_after": obj.total_mass(),
        "measure_before": measure_before,
        "measure_after": obj.rest_measure(),
        "components_before": components_before,
        "components_after": components(obj),
        "well_formed": well_formed.is_ok(),
        "conforming": conforming.is_ok(),
        "sim": report,
        "totals": totals,
        "state_hash": incise_tools::journal::hex(sim.state_hash()),
        "haptic": haptic_json,
        "haptic_exit": status.map(|s| s.to_string()),
    });
    let written = write_outputs(&args.out, &sim, &json)?;
    let h = &json["haptic"];
    println!("incise demo: done in {:.1} s", t0.elapsed().as_secs_f64());
    println!(
        "  cut: {} primitives cut, {} created, {} nodes created, {} skipped",
        totals.primitives_cut, totals.primitives_created, totals.nodes_created, totals.skipped_cases
    );
    println!(
        "  mass {:.6e} -> {:.6e}; area {:.3} -> {:.3}; well-formed {}, conforming {}",
        mass_before,
        obj.total_mass(),
        measure_before,
        obj.rest_measure(),
        well_formed.is_ok(),
        conforming.is_ok()
    );
    println!(
        "  sim: {:.0} steps/s over {:.2} s; {} tool states ({} rejected), {} force models",
        report.sim_rate_hz,
        report.wall_seconds,
        report.tool_states_received,
        report.tool_states_rejected,
        report.force_models_sent
    );
    println!(
        "  haptic: {} ticks, {} missed deadlines, period p99 {} us, round trip p50 {} us p99 {} us, max |F| {} N",
        h["ticks"],
        h["missed_deadlines"],
        h["period_us"]["p99"],
        h["round_trip_us"]["p50"],
        h["round_trip_us"]["p99"],
        h["force"]["max_n"]
    );
    for w in written {
        println!("  wrote {w}");
    }
    if let Some(j) = &journal {
        println!(
            "  journal {} ({} records, final state hash {})",
            j.path().display(),
            j.records(),
            incise_tools::journal::hex(sim.state_hash())
        );
    }
    if let Err(e) = well_formed.and(conforming) {
        return Err(Failure::property(anyhow!(
            "the cut mesh violates an invariant: {e}"
        )));
    }
    Ok(())
}
