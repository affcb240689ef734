//! Two-process tests: the real `incise serve` / `incise demo` and the real
//! `incise-haptic-loop` binary, talking over real iceoryx2 shared memory, each test
//! under its own session name so they run in parallel. Each step waits for an event (a
//! line on the core's stderr, records in its journal, a status message, a process exit),
//! never for a fixed time; processes run until the test ends them, `--duration` only guards
//! against a hang.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::Duration;

use crate::common::{haptic_loop, incise, json, repo, scratch_dir};

fn tmp(test: &str) -> PathBuf {
    scratch_dir(&format!("2p-{test}"))
}

fn session(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

/// A static sheet scene (no gravity) cut by one scalpel, as `incise cut` sees it.
fn sheet_scene(dir: &Path) -> PathBuf {
    sheet_scene_with(dir, 1.0)
}

/// The bundled sheet with a material that breaks at `breaking_force` (0: parts on
/// contact, like `incise cut`'s geometric scalpel).
fn sheet_scene_with(dir: &Path, breaking_force: f32) -> PathBuf {
    let p = dir.join("sheet.toml");
    let mesh = repo().join("data/sheet_100mm.obj");
    std::fs::write(
        &p,
        format!(
            "[simulation]\nintegrator = \"semi_implicit_euler\"\ngravity = [0.0, 0.0, 0.0]\n\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\n\
             material = {{ breaking_force = {:?} }}\n\n[[tools]]\nid = 0\nkind = \"scalpel\"\n",
            mesh.display().to_string(),
            breaking_force
        ),
    )
    .unwrap();
    p
}

/// Spawns `incise serve` and returns it with its stderr once it listens for a haptic peer.
fn serve_listening(cmd: &mut std::process::Command) -> (Child, crate::common::Lines) {
    let mut core = cmd.stdin(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let mut err = crate::common::Lines::new(core.stderr.take().unwrap());
    err.wait_for("waiting for incise-haptic-loop");
    (core, err)
}

/// A stroke of 5 s entering the sheet at 0.2 s and crossing it at 22 mm/s.
fn slow_stroke(dir: &Path) -> PathBuf {
    let p = dir.join("slow.csv");
    let mut rows = vec!["t,px,py,pz,qx,qy,qz,qw,jaw".to_string()];
    for i in 0..=100 {
        let t = i as f64 * 0.05;
        rows.push(format!("{t:.3},{:.3},50.3,10,0,0,0,1,0", -5.0 + 22.0 * t));
    }
    std::fs::write(&p, rows.join("\n") + "\n").unwrap();
    p
}

/// In lockstep (one step per tool state, whatever the load), as every comparison of results
/// between processes.
#[test]
fn scripted_stroke_through_serve_and_haptic_loop_cuts_like_incise_cut() {
    let dir = tmp("same-cut");
    let stroke = repo().join("data/strokes/sheet_scalpel.csv");
    // Offline reference.
    let offline = dir.join("offline.json");
    let st = incise()
        .args(["cut", "--mesh"])
        .arg(repo().join("data/sheet_100mm.obj"))
        .args(["--tool", "scalpel", "--path"])
        .arg(&stroke)
        .arg("--json")
        .arg(&offline)
        .status()
        .unwrap();
    assert!(st.success());
    // Two processes.
    let s = session("same");
    let served = dir.join("served.json");
    // The core ends when the stroke does; the haptic loop starts once the core listens.
    let (mut core, _err) = serve_listening(
        incise()
            .arg("serve")
            .arg(sheet_scene_with(&dir, 0.0))
            .args(["--session", &s, "--exit-when-stroke-ends", "--lockstep"])
            .args(["--duration", crate::common::HANG_GUARD_S])
            .arg("--out")
            .arg(dir.join("out"))
            .arg("--json")
            .arg(&served),
    );
    let mut haptic = haptic_loop()
        .args(["--session", &s, "--lockstep", "--tail-ms", "0", "--device"])
        .arg(format!("scripted:{}", stroke.display()))
        .arg("--stats")
        .arg(dir.join("haptic.json"))
        .spawn()
        .unwrap();
    assert!(crate::common::wait_for_exit(&mut haptic).success());
    assert!(crate::common::wait_for_exit(&mut core).success());
    let a = json(&offline);
    let b = json(&served);
    assert!(a["primitives_cut"].as_u64().unwrap() > 10);
    assert_eq!(
        a["primitives_cut"], b["totals"]["primitives_cut"],
        "offline {a}\nserved {b}"
    );
    assert_eq!(a["primitives_created"], b["totals"]["primitives_created"]);
    assert_eq!(b["serve"]["tool_states_rejected"], 0);
    assert!(b["serve"]["force_models_sent"].as_u64().unwrap() > 0);
    // The served mesh passes `incise check` and is split in two like the offline one.
    let check = dir.join("check.json");
    let st = incise()
        .arg("check")
        .arg(dir.join("out/object0.obj"))
        .arg("--json")
        .arg(&check)
        .status()
        .unwrap();
    assert!(st.success(), "the served cut mesh fails incise check");
    assert_eq!(json(&check)["components"], a["components_after"]);
}

#[test]
fn killing_the_haptic_process_leaves_the_core_running_and_a_restarted_one_reconnects() {
    let dir = tmp("restart");
    let s = session("restart");
    let served = dir.join("served.json");
    let journal = dir.join("j.jsonl");
    // The core ends once a stroke has ended; the first haptic process never gets that far.
    let (mut core, _err) = serve_listening(
        incise()
            .arg("serve")
            .arg(sheet_scene(&dir))
            .args(["--session", &s, "--exit-when-stroke-ends"])
            .args(["--duration", crate::common::HANG_GUARD_S])
            .arg("--json")
            .arg(&served)
            .arg("--journal")
            .arg(&journal)
            .arg("--out")
            .arg(dir.join("out")),
    );
    let spawn = |stroke: &Path| {
        haptic_loop()
            .args(["--session", &s, "--device"])
            .arg(format!("scripted:{}", stroke.display()))
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut first = spawn(&slow_stroke(&dir));
    // Kill the first haptic process once the core has applied its tool states for a while.
    let mut watch = crate::common::JournalWatch::new(&journal);
    watch.wait("300 tool states", |p| p.poses >= 300);
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first haptic process ended its stroke before it was killed"
    );
    first.kill().unwrap();
    let _ = first.wait();
    // The core goes on without it: its loop keeps writing marks (one each 0.1 s).
    let marks = watch.poll().marks;
    watch.wait("3 marks after the kill", |p| p.marks >= marks + 3);
    assert!(
        core.try_wait().unwrap().is_none(),
        "the core died with the haptic process"
    );
    let mut second = spawn(&repo().join("data/strokes/sheet_scalpel.csv"));
    assert!(crate::common::wait_for_exit(&mut second).success());
    assert!(crate::common::wait_for_exit(&mut core).success());
    let b = json(&served);
    assert!(b["serve"]["peer_restarts"].as_u64().unwrap() >= 1, "{b}");
    let check = incise()
        .arg("check")
        .arg(dir.join("out/object0.obj"))
        .status()
        .unwrap();
    assert!(check.success(), "mesh after a haptic restart fails incise check");
}

#[test]
fn a_haptic_process_of_another_protocol_version_is_refused_with_both_versions_named() {
    let dir = tmp("version");
    let s = session("version");
    let served = dir.join("served.json");
    // Start the mismatched peer once the core listens.
    let (mut core, mut lines) = serve_listening(
        incise()
            .arg("serve")
            .arg(sheet_scene(&dir))
            .args(["--session", &s, "--duration", crate::common::HANG_GUARD_S])
            .arg("--json")
            .arg(&served),
    );
    let out = haptic_loop()
        .args([
            "--session",
            &s,
            "--device",
            "null",
            "--duration",
            "30",
            "--protocol-version",
            "42",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "haptic loop should be refused");
    let err = String::from_utf8_lossy(&out.stderr);
    let ours = format!("v{}", incise_ipc::PROTOCOL_VERSION);
    assert!(err.contains(&ours) && err.contains("v42"), "{err}");
    // The core reports the refusal and keeps serving until told to stop.
    lines.wait_for("refused a haptic peer");
    assert!(
        core.try_wait().unwrap().is_none(),
        "the core stopped after refusing a peer"
    );
    assert!(crate::common::terminate(&mut core).success());
    let text = lines.rest();
    assert!(
        text.contains("refused") && text.contains(&ours) && text.contains("v42"),
        "{text}"
    );
    assert_eq!(json(&served)["serve"]["peers_refused"], 1);
}

#[test]
fn demo_cuts_the_bundled_liver_over_two_processes() {
    let dir = tmp("demo");
    let st = incise().args(["demo", "--out"]).arg(&dir).status().unwrap();
    assert!(st.success());
    let r = json(&dir.join("report.json"));
    assert!(r["primitives_cut"].as_u64().unwrap() > 100, "{r}");
    assert_eq!(r["well_formed"], true);
    assert_eq!(r["conforming"], true);
    let (m0, m1) = (
        r["mass_before"].as_f64().unwrap(),
        r["mass_after"].as_f64().unwrap(),
    );
    assert!(((m1 - m0) / m0).abs() < 1e-5);
    // The haptic process played its whole stroke and received valid force models for its
    // tool. Which of them it rendered depends on load, not on the product: a model answering a
    // state older than the watchdog (50 ms) is refused as late, and one that arrives before
    // the core's hello is refused as foreign. Under `stress-ng --cpu 2` a run saw 3 received,
    // 3 late; another 16 received, 11 accepted, 4 foreign, 1 late. No tick-count floor either.
    let h = &r["haptic"];
    assert_eq!(h["exit_reason"], "device_finished", "{h}");
    assert!(h["ticks"].as_u64().unwrap() > 0, "{h}");
    let models = |k: &str| h["models"][k].as_u64().unwrap();
    assert!(models("received") > 0, "{h}");
    assert_eq!((models("rejected"), models("other_tool")), (0, 0), "{h}");
    // The force felt never exceeds what the tissue can resist: the demo liver's breaking
    // force (0.8 N, data/scenes/demo.toml), however stale a model gets under load (without
    // the model's bound, 2.1–4.7 N were measured while the core took 25 ms for a step).
    let max = h["force"]["max_n"].as_f64().unwrap();
    assert!(max <= 0.8 * 1.001, "max |F| {max} N: {h}");
    for f in ["liver.obj", "render.png", "report.json"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
}

/// Force log rows `(t, |F|, model_age_ms)` of `incise-haptic-loop --force-log`.
fn force_log(path: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
            (v[0], (v[1] * v[1] + v[2] * v[2] + v[3] * v[3]).sqrt(), v[4])
        })
        .collect()
}

#[test]
fn killing_the_core_fades_the_haptic_force_to_zero_within_the_watchdog_and_never_past_the_limit() {
    let dir = tmp("kill-core");
    let s = session("killcore");
    let journal = dir.join("j.jsonl");
    let (mut core, _err) = serve_listening(
        incise()
            .arg("serve")
            .arg(sheet_scene(&dir))
            .args(["--session", &s, "--duration", crate::common::HANG_GUARD_S])
            .arg("--journal")
            .arg(&journal),
    );
    let (log, stats) = (dir.join("force.csv"), dir.join("haptic.json"));
    let (limit, watchdog_ms) = (0.5f64, 50.0f64);
    // A long slow stroke through the sheet so the core is cutting (force on) when it dies.
    // The loop's own 4 s end leaves it running long after the kill, force faded.
    let mut haptic = haptic_loop()
        .args(["--session", &s, "--device"])
        .arg(format!("scripted:{}", slow_stroke(&dir).display()))
        .args(["--max-force", "0.5", "--watchdog-ms", "50", "--duration", "4"])
        .arg("--force-log")
        .arg(&log)
        .arg("--stats")
        .arg(&stats)
        .spawn()
        .unwrap();
    // Kill the core once it has applied tool states 30 mm into the sheet.
    crate::common::JournalWatch::new(&journal).wait("a pose 30 mm into the sheet", |p| {
        p.last_position.is_some_and(|x| x[0] >= 30.0)
    });
    assert!(
        haptic.try_wait().unwrap().is_none(),
        "the haptic loop ended before the core was killed"
    );
    core.kill().unwrap();
    let _ = core.wait();
    assert!(crate::common::wait_for_exit(&mut haptic).success());
    let rows = force_log(&log);
    // The log holds every tick the loop counted.
    let h = json(&stats);
    assert_eq!(rows.len() as u64, h["ticks"].as_u64().unwrap(), "{h}");
    assert_eq!(h["force_log_dropped"], 0, "{h}");
    assert!(
        rows.iter().any(|r| r.1 > 0.05),
        "the core never rendered a force before it died"
    );
    for &(t, f, age) in &rows {
        assert!(
            f <= limit * (1.0 + 1e-5),
            "t={t}: |F| = {f} over the limit {limit}"
        );
        // The log rounds the model age to whole milliseconds.
        if age >= watchdog_ms + 1.0 {
            assert!(f == 0.0, "t={t}: |F| = {f} with a model {age} ms old");
        }
    }
    // After the core died, the force is zero from some tick on, to the end.
    let last = rows.last().unwrap();
    assert_eq!(last.1, 0.0);
    assert!(last.2 >= watchdog_ms);
}

#[test]
fn malformed_and_non_finite_tool_states_are_rejected_and_counted_never_simulated() {
    use incise_ipc::{HapticEndpoint, Hello, Role, ToolState};
    let dir = tmp("malformed");
    let s = session("malformed");
    let served = dir.join("served.json");
    let (mut core, _err) = serve_listening(
        incise()
            .arg("serve")
            .arg(sheet_scene(&dir))
            .args(["--session", &s, "--duration", crate::common::HANG_GUARD_S])
            .arg("--json")
            .arg(&served)
            .arg("--out")
            .arg(dir.join("out")),
    );
    let mut hello = Hello::new(Role::Haptic, &[0]);
    hello.max_force = 5.0;
    let mut ep = HapticEndpoint::connect(&s, hello).unwrap();
    let mut seq = 1;
    // A NaN pose, a non-unit quaternion and a wrong header, 250 times each, moving the
    // "tool" right through the sheet: none of it may cut.
    const ROUNDS: u64 = 250;
    for round in 0..ROUNDS {
        let x = -5.0 + 120.0 * round as f32 / ROUNDS as f32;
        let mut states = [
            ToolState::new(0, seq, [f32::NAN, 50.0, 10.0], [0.0, 0.0, 0.0, 1.0], 0.0),
            ToolState::new(0, seq + 1, [x, 50.0, 10.0], [0.0, 0.0, 0.5, 1.0], 0.0),
            ToolState::new(0, seq + 2, [x, 50.0, 10.0], [0.0, 0.0, 0.0, 1.0], 0.0),
        ];
        states[2].header.protocol_version = 99;
        for st in &states {
            ep.publish_tool_state(st).unwrap();
            let _ = ep.poll_handshake();
            // Paces the states so that few are overwritten before the core reads them.
            std::thread::sleep(Duration::from_millis(2));
        }
        seq += 3;
    }
    // The core's status (over iceoryx2, every 50 ms) counts the rejections.
    crate::common::wait_until(
        "a core status with more than 10 rejected states",
        crate::common::WAIT,
        || {
            let _ = ep.poll_handshake();
            ep.peer_status().filter(|st| st.messages_rejected > 10)
        },
    );
    drop(ep);
    assert!(crate::common::terminate(&mut core).success());
    let b = json(&served);
    assert!(b["serve"]["tool_states_rejected"].as_u64().unwrap() > 10, "{b}");
    assert_eq!(
        b["totals"]["primitives_cut"], 0,
        "a rejected state was simulated: {b}"
    );
    assert_eq!(b["totals"]["nodes_created"], 0);
    let check = incise()
        .arg("check")
        .arg(dir.join("out/object0.obj"))
        .status()
        .unwrap();
    assert!(check.success());
}
