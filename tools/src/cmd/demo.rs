//! `incise demo [--out DIR]`: the main job on a built-in default, as two processes.
//!
//! It loads the bundled patient-derived liver surface (`data/scenes/demo.toml`), spawns
//! the real `incise-haptic-loop` with a scripted scalpel stroke
//! (`data/strokes/demo_scalpel.csv`), serves the scene over iceoryx2 shared memory until
//! the stroke ends, and writes the cut mesh, a render and `report.json` to DIR.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use incise_core::cut::{check_conforming, components};
use incise_core::sim::Simulation;
use incise_core::sim::scene_file::load_scene;
use incise_ipc::CoreEndpoint;
use incise_tools::journal::JournalWriter;
use incise_tools::serve_loop::{ServeOptions, ServeReport, serve_journaled};

use crate::Failure;
use crate::cmd::common::{cut_parameters, open_journal, write_outputs};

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

/// The haptic-loop child, killed (and reaped) when dropped unless it already ended.
struct KillOnDrop(Option<Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// What the demo runs: the scene, the stroke, the session name and the haptic binary.
struct DemoInputs {
    scene: PathBuf,
    stroke: PathBuf,
    session: String,
    haptic: PathBuf,
}

/// The object before the cut, as the report compares with it.
struct Before {
    mass: f64,
    measure: f64,
    components: usize,
}

/// How the demo serves: until the stroke ends (at most 120 s), giving up when the
/// haptic loop has not connected within 20 s, with a progress line every 0.5 s.
fn serve_options() -> ServeOptions {
    ServeOptions {
        exit_when_stroke_ends: true,
        connect_timeout: Some(Duration::from_secs(20)),
        duration: Some(Duration::from_secs(120)),
        progress_every: Some(Duration::from_millis(500)),
        ..Default::default()
    }
}

/// Runs `incise demo`.
pub fn run(args: Args) -> Result<(), Failure> {
    let inputs = resolve(&args)?;
    let t0 = Instant::now();
    let (mut sim, mut journal, before) = load(&args, &inputs, t0)?;
    let mut endpoint = CoreEndpoint::open(&inputs.session).map_err(Failure::input)?;
    let haptic_stats = args.out.join("haptic.json");
    let mut child = spawn_haptic(&inputs, &haptic_stats)?;
    let report = serve_journaled(
        &mut sim,
        &mut endpoint,
        &serve_options(),
        &|| false,
        journal.as_mut(),
    )?;
    let status = wait_haptic(&mut child)?;
    let session = DemoSession {
        inputs,
        sim,
        before,
        report,
        haptic_json: read_haptic_stats(&haptic_stats),
        haptic_exit: status.map(|s| s.to_string()),
    };
    let checks = session.checks();
    let json = session.json(&checks);
    let written = write_outputs(&args.out, &session.sim, &json)?;
    session.print(t0, &checks, &json["haptic"]);
    for w in written {
        println!("  wrote {w}");
    }
    session.print_journal(journal.as_ref());
    if let Err(e) = checks.0.and(checks.1) {
        return Err(Failure::property(anyhow!(
            "the cut mesh violates an invariant: {e}"
        )));
    }
    Ok(())
}

/// The demo's inputs from the arguments (the bundled defaults), the stroke checked and
/// the output folder created.
fn resolve(args: &Args) -> Result<DemoInputs, Failure> {
    let data = data_dir();
    let scene = args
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
    Ok(DemoInputs {
        scene,
        stroke,
        session,
        haptic,
    })
}

/// Loads the scene (and opens the journal), printing what was loaded since `t0`;
/// returns the simulation, the journal and the first object before the cut.
fn load(
    args: &Args,
    inputs: &DemoInputs,
    t0: Instant,
) -> Result<(Simulation, Option<JournalWriter>, Before), Failure> {
    eprintln!("incise demo: loading {}", inputs.scene.display());
    let loaded = load_scene(&inputs.scene).map_err(Failure::input)?;
    let threads = loaded.threads;
    let cut = cut_parameters(0.0)?;
    let sim = Simulation::new(loaded, cut).map_err(Failure::input)?;
    let journal = open_journal(
        args.journal.as_deref(),
        &inputs.scene,
        &sim,
        cut,
        threads,
        &inputs.session,
    )?;
    let obj = &sim.scene().objects()[0];
    let before = Before {
        mass: obj.total_mass(),
        measure: obj.rest_measure(),
        components: components(obj),
    };
    eprintln!(
        "  {}: {} nodes, {} triangles, {} springs (loaded in {:.2} s)",
        sim.names()[0],
        obj.nodes().len(),
        obj.triangles().len(),
        obj.springs().len(),
        t0.elapsed().as_secs_f64()
    );
    Ok((sim, journal, before))
}

/// Spawns the haptic loop on the session with the scripted stroke, its stats to
/// `haptic_stats`.
fn spawn_haptic(inputs: &DemoInputs, haptic_stats: &Path) -> Result<KillOnDrop, Failure> {
    eprintln!(
        "  spawning {} (session {})",
        inputs.haptic.display(),
        inputs.session
    );
    let child = Command::new(&inputs.haptic)
        .arg("--session")
        .arg(&inputs.session)
        .arg("--device")
        .arg(format!("scripted:{}", inputs.stroke.display()))
        .arg("--stats")
        .arg(haptic_stats)
        .stdin(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {}", inputs.haptic.display()))
        .map_err(Failure::input)?;
    Ok(KillOnDrop(Some(child)))
}

/// Waits up to 10 s for the haptic loop to end by itself (it does shortly after its
/// stroke); its exit status, if it ended.
fn wait_haptic(child: &mut KillOnDrop) -> Result<Option<ExitStatus>, Failure> {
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
    Ok(status)
}

/// The haptic loop's stats file as JSON (null when missing or malformed).
fn read_haptic_stats(path: &Path) -> serde_json::Value {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// The cut object's checks: well formed, conforming.
type Checks = (Result<(), String>, Result<(), String>);

/// A finished demo session: what it ran, the simulation after it, and what the two
/// processes reported.
struct DemoSession {
    inputs: DemoInputs,
    sim: Simulation,
    before: Before,
    report: ServeReport,
    haptic_json: serde_json::Value,
    haptic_exit: Option<String>,
}

impl DemoSession {
    /// Checks the cut object.
    fn checks(&self) -> Checks {
        let obj = &self.sim.scene().objects()[0];
        let well_formed = obj.check_well_formed().map_err(|e| e.to_string());
        let conforming = check_conforming(obj).map_err(|e| e.to_string());
        (well_formed, conforming)
    }

    /// The JSON report (`report.json`).
    fn json(&self, (well_formed, conforming): &Checks) -> serde_json::Value {
        let obj = &self.sim.scene().objects()[0];
        let totals = self.sim.totals().clone();
        serde_json::json!({
            "scene": self.inputs.scene.display().to_string(),
            "stroke": self.inputs.stroke.display().to_string(),
            "session": self.inputs.session,
            "primitives_cut": totals.primitives_cut,
            "primitives_created": totals.primitives_created,
            "nodes_created": totals.nodes_created,
            "skipped_cases": totals.skipped_cases,
            "mass_before": self.before.mass,
            "mass_after": obj.total_mass(),
            "measure_before": self.before.measure,
            "measure_after": obj.rest_measure(),
            "components_before": self.before.components,
            "components_after": components(obj),
            "well_formed": well_formed.is_ok(),
            "conforming": conforming.is_ok(),
            "sim": self.report,
            "totals": totals,
            "state_hash": incise_tools::journal::hex(self.sim.state_hash()),
            "haptic": self.haptic_json,
            "haptic_exit": self.haptic_exit,
        })
    }

    /// Prints the summary: time since `t0`, the cut, the simulation, the haptic loop
    /// (`h`, its stats).
    fn print(&self, t0: Instant, (well_formed, conforming): &Checks, h: &serde_json::Value) {
        let obj = &self.sim.scene().objects()[0];
        let totals = self.sim.totals();
        let report = &self.report;
        println!("incise demo: done in {:.1} s", t0.elapsed().as_secs_f64());
        println!(
            "  cut: {} primitives cut, {} created, {} nodes created, {} skipped",
            totals.primitives_cut, totals.primitives_created, totals.nodes_created, totals.skipped_cases
        );
        println!(
            "  mass {:.6e} -> {:.6e}; area {:.3} -> {:.3}; well-formed {}, conforming {}",
            self.before.mass,
            obj.total_mass(),
            self.before.measure,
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
    }

    /// Prints where the journal went, if there is one.
    fn print_journal(&self, journal: Option<&JournalWriter>) {
        if let Some(j) = journal {
            println!(
                "  journal {} ({} records, final state hash {})",
                j.path().display(),
                j.records(),
                incise_tools::journal::hex(self.sim.state_hash())
            );
        }
    }
}
