//! A rejected step is rolled back and the session goes on (issue: "a bad step rolled
//! back"): the object returns to its state before the dynamics stage, the step is re-run
//! on the scene's fallback, the object stays on it, the event is journaled and replayed,
//! and the force model tells the haptic side to fade that tool's force while the object
//! settles. In-process through `Simulation`, and through the real `incise serve` and the
//! real `incise-haptic-loop` over iceoryx2.

use crate::common::{haptic_loop, incise, json, repo, scratch_dir};

use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_core::dynamics::Fallback;
use incise_core::sim::{Pose, Simulation, load_scene};

/// The bundled 100 mm sheet held along y = 0, one 20 mm scalpel, no gravity (the sheet
/// rests exactly until the tool moves it), with `integrator` at `stiffness` and
/// `fallback` (absent: the scene file's default).
fn scene(
    dir: &std::path::Path,
    integrator: &str,
    stiffness: f32,
    fallback: Option<&str>,
) -> std::path::PathBuf {
    let p = dir.join("scene.toml");
    let fallback = fallback.map_or(String::new(), |f| format!("fallback = {f:?}\n"));
    std::fs::write(
        &p,
        format!(
            "[simulation]\nintegrator = {integrator:?}\ndt = 0.001\ngravity = [0.0, 0.0, 0.0]\nthreads = 1\n{fallback}\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\ndensity = 1e-4\n\
             material = {{ stiffness = {stiffness:?}, damping = 0.01, breaking_force = 0.5 }}\n\
             fixed = [{{ min = [-1.0, -1.0, -1.0], max = [101.0, 1.0, 1.0] }}]\n\n\
             [[tools]]\nid = 0\nkind = \"scalpel\"\nblade_length = 20.0\n",
            repo().join("data/sheet_100mm.obj").display().to_string()
        ),
    )
    .unwrap();
    p
}

fn pose(x: f32) -> Pose {
    Pose {
        position: Vec3::new(x, 50.3, 10.0),
        orientation: Quat::IDENTITY,
    }
}

/// Every node finite.
fn finite(sim: &Simulation) -> bool {
    let n = sim.scene().objects()[0].nodes();
    n.positions().iter().chain(n.velocities()).all(|p| p.is_finite())
}

/// Drives the blade across the sheet, one pose per step; returns the steps whose force
/// model said "unstable".
fn drive(sim: &mut Simulation, steps: usize) -> Result<usize, String> {
    let mut unstable = 0;
    for k in 0..steps {
        sim.set_tool_pose(0, pose(-5.0 + 110.0 * k as f32 / steps as f32))
            .unwrap();
        sim.step().map_err(|e| format!("step {k}: {e}"))?;
        assert!(finite(sim), "step {k} left a non-finite node");
        unstable += usize::from(sim.force(0).unwrap().unstable);
    }
    Ok(unstable)
}

#[test]
fn an_explicit_step_past_its_limit_is_rolled_back_and_rerun_implicitly() {
    let dir = scratch_dir("rollback-implicit");
    let mut sim = Simulation::new(
        load_scene(&scene(&dir, "explicit_euler", 1.0e7, None)).unwrap(),
        CutParameters::default(),
    )
    .unwrap();
    assert_eq!(sim.scene().fallback(), Fallback::RECOMMENDED);
    let unstable = drive(&mut sim, 400).unwrap();
    let events: Vec<_> = sim.take_fallback_events().collect();
    assert_eq!(events.len(), 1, "{events:?}");
    assert_eq!(events[0].object, 0);
    let why = events[0].reason.to_string();
    assert!(why.contains("diverging") || why.contains("non-finite"), "{why}");
    assert!(sim.pipeline().on_fallback(0));
    assert_eq!(sim.totals().fallbacks, 1);
    assert_eq!(sim.totals().steps, 400, "every step completed");
    // The tool touched the sheet while it settled: its force model said so, for at most
    // the settle window (0.1 s = 100 steps).
    assert!((1..=100).contains(&unstable), "unstable for {unstable} steps");
    assert!(sim.totals().primitives_cut > 0, "the session went on cutting");
    sim.finish();
    sim.scene().objects()[0].check_well_formed().unwrap();
}

#[test]
fn substeps_are_a_fallback_too_and_none_keeps_the_rejection() {
    // Semi-implicit Euler at k = 1e5 and dt = 1 ms is past its limit (ω·dt ≈ 15); 32
    // substeps bring each under 2.
    let dir = scratch_dir("rollback-substeps");
    let mut sim = Simulation::new(
        load_scene(&scene(&dir, "semi_implicit_euler", 1.0e5, Some("substeps:32"))).unwrap(),
        CutParameters::default(),
    )
    .unwrap();
    drive(&mut sim, 300).unwrap();
    assert_eq!(sim.totals().fallbacks, 1);
    assert!(sim.pipeline().on_fallback(0));

    let dir = scratch_dir("rollback-none");
    let mut sim = Simulation::new(
        load_scene(&scene(&dir, "semi_implicit_euler", 1.0e5, Some("none"))).unwrap(),
        CutParameters::default(),
    )
    .unwrap();
    let err = drive(&mut sim, 300).unwrap_err();
    assert!(err.contains("non-finite"), "{err}");
    assert!(finite(&sim), "a rejected step leaves the state before it");
    assert_eq!(sim.totals().fallbacks, 0);
}

#[test]
fn a_bad_fallback_name_is_an_input_error_naming_the_key() {
    let dir = scratch_dir("rollback-bad-name");
    for bad in ["substeps:1", "substeps:x", "warp"] {
        let e = load_scene(&scene(&dir, "explicit_euler", 1.0, Some(bad)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("[simulation] fallback") && e.contains(bad), "{e}");
    }
}

#[test]
fn through_serve_and_the_haptic_loop_the_session_goes_on_and_replays() {
    let dir = scratch_dir("rollback-serve");
    let s = format!("t{}-rollback", std::process::id());
    let journal = dir.join("session.jsonl");
    let served = dir.join("served.json");
    let stats = dir.join("haptic.json");
    let mut core = incise()
        .arg("serve")
        .arg(scene(&dir, "explicit_euler", 1.0e7, None))
        .args(["--session", &s, "--exit-when-stroke-ends", "--lockstep"])
        .args(["--duration", crate::common::HANG_GUARD_S])
        .arg("--journal")
        .arg(&journal)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--json")
        .arg(&served)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = crate::common::Lines::new(core.stderr.take().unwrap());
    err.wait_for("waiting for incise-haptic-loop");
    let mut haptic = haptic_loop()
        .args(["--session", &s, "--lockstep", "--device"])
        .arg(format!(
            "scripted:{}",
            repo().join("data/strokes/sheet_scalpel.csv").display()
        ))
        .arg("--stats")
        .arg(&stats)
        .spawn()
        .unwrap();
    assert!(crate::common::wait_for_exit(&mut haptic).success());
    assert!(
        crate::common::wait_for_exit(&mut core).success(),
        "{}",
        err.rest()
    );
    let b = json(&served);
    assert_eq!(b["serve"]["fallbacks"], 1, "{b}");
    assert_eq!(b["totals"]["fallbacks"], 1, "{b}");
    assert_eq!(b["serve"]["stop_reason"], "stroke ended", "{b}");
    assert!(b["totals"]["primitives_cut"].as_u64().unwrap() > 0, "{b}");
    // The haptic side faded the tool's force while the sheet settled on its fallback.
    let h = json(&stats);
    assert!(h["unstable_ticks"].as_u64().unwrap() > 0, "{h}");
    // The journal holds the event, and a replay reproduces it and the final state.
    let text = std::fs::read_to_string(&journal).unwrap();
    assert_eq!(text.matches("\"k\":\"fallback\"").count(), 1);
    let replay = dir.join("replay.json");
    let st = incise()
        .arg("replay")
        .arg(&journal)
        .arg("--json")
        .arg(&replay)
        .status()
        .unwrap();
    assert!(st.success(), "the replay differs");
    let r = json(&replay);
    assert_eq!(r["fallbacks_reproduced"], 1, "{r}");
    assert_eq!(r["matches"], true, "{r}");
    // The mesh the session left is well formed.
    let st = incise()
        .arg("check")
        .arg(dir.join("out/object0.obj"))
        .status()
        .unwrap();
    assert!(st.success(), "the served mesh fails incise check");
}
