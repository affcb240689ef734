//! Two-process tests: the real `incise serve` / `incise demo` and the real
//! `incise-haptic-loop` binary, talking over real iceoryx2 shared memory, each test
//! under its own session name so they run in parallel.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{haptic_loop, incise, json, repo, scratch_dir};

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

fn wait_with_timeout(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let end = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > end {
            let _ = child.kill();
            panic!("process did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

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
    let mut core = incise()
        .arg("serve")
        .arg(sheet_scene_with(&dir, 0.0))
        .args(["--session", &s, "--exit-when-stroke-ends", "--duration", "60"])
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--json")
        .arg(&served)
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let mut haptic = haptic_loop()
        .args(["--session", &s, "--device"])
        .arg(format!("scripted:{}", stroke.display()))
        .arg("--stats")
        .arg(dir.join("haptic.json"))
        .spawn()
        .unwrap();
    assert!(wait_with_timeout(&mut haptic, Duration::from_secs(60)).success());
    assert!(wait_with_timeout(&mut core, Duration::from_secs(60)).success());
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
    let stroke = repo().join("data/strokes/sheet_scalpel.csv");
    let served = dir.join("served.json");
    let mut core = incise()
        .arg("serve")
        .arg(sheet_scene(&dir))
        .args(["--session", &s, "--duration", "6"])
        .arg("--json")
        .arg(&served)
        .arg("--out")
        .arg(dir.join("out"))
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let spawn = || {
        haptic_loop()
            .args(["--session", &s, "--device"])
            .arg(format!("scripted:{}", stroke.display()))
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut first = spawn();
    std::thread::sleep(Duration::from_millis(1200));
    first.kill().unwrap();
    let _ = first.wait();
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        core.try_wait().unwrap().is_none(),
        "the core died with the haptic process"
    );
    let mut second = spawn();
    assert!(wait_with_timeout(&mut second, Duration::from_secs(30)).success());
    assert!(wait_with_timeout(&mut core, Duration::from_secs(30)).success());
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
    use std::io::{BufRead, BufReader};
    let dir = tmp("version");
    let s = session("version");
    let served = dir.join("served.json");
    let mut core = incise()
        .arg("serve")
        .arg(sheet_scene(&dir))
        .args(["--session", &s, "--duration", "4"])
        .arg("--json")
        .arg(&served)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Start the mismatched peer once the core listens.
    let mut lines = BufReader::new(core.stderr.take().unwrap()).lines();
    for line in lines.by_ref() {
        if line.unwrap().contains("waiting for incise-haptic-loop") {
            break;
        }
    }
    let out = haptic_loop()
        .args([
            "--session",
            &s,
            "--device",
            "null",
            "--duration",
            "3",
            "--protocol-version",
            "42",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "haptic loop should be refused");
    let err = String::from_utf8_lossy(&out.stderr);
    let ours = format!("v{}", incise_ipc::PROTOCOL_VERSION);
    assert!(err.contains(&ours) && err.contains("v42"), "{err}");
    let rest: Vec<String> = lines.map(|l| l.unwrap()).collect();
    let st = wait_with_timeout(&mut core, Duration::from_secs(30));
    assert!(st.success(), "the core keeps serving after refusing a peer");
    let text = rest.join("\n");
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
    // The haptic process played its whole stroke and rendered force models of this core.
    // (No tick-count floor: how many 1 kHz ticks fit depends on the machine's load.)
    let h = &r["haptic"];
    assert_eq!(h["exit_reason"], "device_finished", "{h}");
    assert!(h["ticks"].as_u64().unwrap() > 0, "{h}");
    assert!(h["models"]["accepted"].as_u64().unwrap() > 0, "{h}");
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
    // A long slow stroke through the sheet so the core is cutting (force on) when it dies.
    let stroke = dir.join("slow.csv");
    let mut rows = vec!["t,px,py,pz,qx,qy,qz,qw,jaw".to_string()];
    for i in 0..=100 {
        let t = i as f64 * 0.05;
        rows.push(format!("{t:.3},{:.3},50.3,10,0,0,0,1,0", -5.0 + 22.0 * t));
    }
    std::fs::write(&stroke, rows.join("\n") + "\n").unwrap();
    let mut core = incise()
        .arg("serve")
        .arg(sheet_scene(&dir))
        .args(["--session", &s, "--duration", "30"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let log = dir.join("force.csv");
    let (limit, watchdog_ms) = (0.5f64, 50.0f64);
    let mut haptic = haptic_loop()
        .args(["--session", &s, "--device"])
        .arg(format!("scripted:{}", stroke.display()))
        .args(["--max-force", "0.5", "--watchdog-ms", "50", "--duration", "4"])
        .arg("--force-log")
        .arg(&log)
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2000));
    core.kill().unwrap();
    let _ = core.wait();
    assert!(wait_with_timeout(&mut haptic, Duration::from_secs(30)).success());
    let rows = force_log(&log);
    // 4 s at 1 kHz; a loaded machine misses ticks, so only a tenth are required.
    assert!(rows.len() > 400, "{} ticks logged", rows.len());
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
    let mut core = incise()
        .arg("serve")
        .arg(sheet_scene(&dir))
        .args(["--session", &s, "--duration", "3"])
        .arg("--json")
        .arg(&served)
        .arg("--out")
        .arg(dir.join("out"))
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut hello = Hello::new(Role::Haptic, &[0]);
    hello.max_force = 5.0;
    let mut ep = HapticEndpoint::connect(&s, hello).unwrap();
    let start = Instant::now();
    let mut seq = 1;
    // A NaN pose, a non-unit quaternion and a wrong header, each a few times, moving the
    // "tool" right through the sheet: none of it may cut.
    while start.elapsed() < Duration::from_millis(1500) {
        let x = -5.0 + 80.0 * start.elapsed().as_secs_f32();
        let mut states = [
            ToolState::new(0, seq, [f32::NAN, 50.0, 10.0], [0.0, 0.0, 0.0, 1.0], 0.0),
            ToolState::new(0, seq + 1, [x, 50.0, 10.0], [0.0, 0.0, 0.5, 1.0], 0.0),
            ToolState::new(0, seq + 2, [x, 50.0, 10.0], [0.0, 0.0, 0.0, 1.0], 0.0),
        ];
        states[2].header.protocol_version = 99;
        for st in &states {
            ep.publish_tool_state(st).unwrap();
            let _ = ep.poll_handshake();
            std::thread::sleep(Duration::from_millis(2));
        }
        seq += 3;
    }
    drop(ep);
    assert!(wait_with_timeout(&mut core, Duration::from_secs(30)).success());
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
