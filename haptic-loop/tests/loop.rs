//! Spawns the real `incise-haptic-loop` binary against a fake core built on `CoreEndpoint`, over
//! real iceoryx2 shared memory; each test has its own session.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use incise_ipc::stroke::{parse_stroke, sample_at};
use incise_ipc::{CoreEndpoint, ForceModel, PROTOCOL_VERSION, ToolState};

const BIN: &str = env!("CARGO_BIN_EXE_incise-haptic-loop");
const STROKE: &str = "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n0.5,0.1,0,0,0,0,0,1,0\n";

fn tmp_dir(tag: &str) -> PathBuf {
    let d =
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("loop-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn session(tag: &str) -> String {
    format!(
        "looptest-{tag}-{}-{}",
        std::process::id(),
        incise_ipc::wire::new_instance_id() % 1_000_000
    )
}

/// A core that answers every tool state with `model(state)`, for `publish_for` (then it goes
/// silent and drops its endpoint, like a dead process), until `stop` is set.
struct FakeCore {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<u64>,
}

impl FakeCore {
    fn spawn(
        session: &str,
        version: u32,
        publish_for: Duration,
        model: fn(&ToolState) -> ForceModel,
    ) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (s, flag) = (session.to_string(), stop.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let mut core = CoreEndpoint::open_with_version(&s, version).unwrap();
            ready_tx.send(()).unwrap();
            let mut states = Vec::new();
            let mut sent = 0;
            let mut started: Option<Instant> = None;
            while !flag.load(Ordering::Relaxed) {
                let _ = core.poll_handshake();
                core.latest_tool_states(&mut states).unwrap();
                if !states.is_empty() && started.is_none() {
                    started = Some(Instant::now());
                }
                if started.is_some_and(|t| t.elapsed() > publish_for) {
                    break;
                }
                for st in &states {
                    core.publish_force(&model(st)).unwrap();
                    sent += 1;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
            sent
        });
        ready_rx.recv().unwrap();
        Self { stop, handle }
    }

    fn finish(self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap()
    }
}

fn run_loop_bin(session: &str, dir: &Path, extra: &[&str]) -> (Output, serde_json::Value, Vec<[f64; 5]>) {
    let stroke = dir.join("stroke.csv");
    std::fs::write(&stroke, STROKE).unwrap();
    let (stats, log) = (dir.join("stats.json"), dir.join("force.csv"));
    let out = Command::new(BIN)
        .args(["--session", session, "--device"])
        .arg(format!("scripted:{}", stroke.display()))
        .arg("--stats")
        .arg(&stats)
        .arg("--force-log")
        .arg(&log)
        .args(extra)
        .output()
        .unwrap();
    let json: serde_json::Value = std::fs::read_to_string(&stats)
        .map(|t| serde_json::from_str(&t).unwrap())
        .unwrap_or(serde_json::Value::Null);
    let rows = std::fs::read_to_string(&log)
        .map(|t| {
            t.lines()
                .skip(1)
                .map(|l| {
                    let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                    [v[0], v[1], v[2], v[3], v[4]]
                })
                .collect()
        })
        .unwrap_or_default();
    (out, json, rows)
}

fn norm(f: [f64; 3]) -> f64 {
    (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()
}

/// F0 = (0, 1, 0), K = -20 I, x0 = 0: F = (-20 x, 1 - 20 y, -20 z).
fn spring_model(st: &ToolState) -> ForceModel {
    let mut m = ForceModel::zero(st.tool_id, st.sequence);
    m.f0 = [0.0, 1.0, 0.0];
    m.k = [-20.0, 0.0, 0.0, 0.0, -20.0, 0.0, 0.0, 0.0, -20.0];
    m
}

#[test]
fn loop_renders_the_linear_force_model_clamped_to_the_limit() {
    let s = session("render");
    let dir = tmp_dir("render");
    let core = FakeCore::spawn(&s, PROTOCOL_VERSION, Duration::from_secs(30), spring_model);
    let (out, stats, rows) = run_loop_bin(&s, &dir, &["--max-force", "1.5", "--tail-ms", "100"]);
    let sent = core.finish();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(sent > 100, "fake core answered {sent} states");
    let stroke = parse_stroke(STROKE).unwrap();
    let (mut checked, mut clamped) = (0, 0);
    let first_model = rows
        .iter()
        .position(|r| r[4] >= 0.0)
        .expect("no model ever rendered");
    for r in &rows[first_model + 5..] {
        let f = [r[1], r[2], r[3]];
        assert!(
            norm(f) <= 1.5 + 1e-5,
            "|F| = {} over the limit at t={}",
            norm(f),
            r[0]
        );
        if r[4] > 20.0 {
            continue; // a late model is being faded: not the steady state checked here
        }
        let x = sample_at(&stroke, r[0]).unwrap().position[0] as f64;
        let raw = [-20.0 * x, 1.0, 0.0];
        let n = norm(raw);
        let expect = if n > 1.5 { raw.map(|c| c * 1.5 / n) } else { raw };
        for k in 0..3 {
            assert!(
                (f[k] - expect[k]).abs() < 2e-3,
                "t={}: F={f:?}, expected {expect:?}",
                r[0]
            );
        }
        checked += 1;
        clamped += usize::from(n > 1.5);
    }
    assert!(
        checked > 100 && clamped > 30,
        "checked {checked}, clamped {clamped}"
    );
    assert_eq!(stats["exit_reason"], "device_finished");
    assert_eq!(stats["core"]["connected"], true);
    assert!(stats["round_trip_us"]["count"].as_u64().unwrap() > 100);
    assert!(stats["force"]["max_n"].as_f64().unwrap() <= 1.5 + 1e-5);
    assert_eq!(stats["models"]["rejected"], 0);
    std::fs::remove_dir_all(&dir).ok();
}

fn constant_model(st: &ToolState) -> ForceModel {
    let mut m = ForceModel::zero(st.tool_id, st.sequence);
    m.f0 = [0.0, 0.0, 3.0];
    m
}

#[test]
fn force_fades_to_zero_within_the_watchdog_when_the_core_goes_silent() {
    let s = session("fade");
    let dir = tmp_dir("fade");
    let core = FakeCore::spawn(&s, PROTOCOL_VERSION, Duration::from_millis(250), constant_model);
    let (out, stats, rows) = run_loop_bin(&s, &dir, &["--duration", "0.6", "--watchdog-ms", "50"]);
    core.finish();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut full = 0;
    let mut silent = 0;
    for r in &rows {
        let (f, age) = (norm([r[1], r[2], r[3]]), r[4]);
        assert!(f <= 5.0 + 1e-5, "over the limit at t={}", r[0]);
        // The log rounds the age to 1 us; beyond that the watchdog has expired.
        if age >= 50.001 {
            assert_eq!(f, 0.0, "force {f} N at model age {age} ms (t={})", r[0]);
            silent += 1;
        } else if age > 25.0 {
            let bound = 3.0 * (50.0 - age) / 25.0 + 0.05;
            assert!(f <= bound, "fade: {f} N at age {age} ms above {bound}");
        } else if age >= 0.0 && (f - 3.0).abs() < 1e-4 {
            full += 1;
        }
    }
    assert!(full > 50, "only {full} ticks at full force");
    assert!(silent > 50, "only {silent} ticks after the watchdog expired");
    assert_eq!(rows.last().map(|r| norm([r[1], r[2], r[3]])), Some(0.0));
    assert!(stats["watchdog"]["fades"].as_u64().unwrap() >= 1);
    assert!(stats["force"]["max_rate_n_per_s"].as_f64().unwrap() <= 500.0 * 1.001);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_core_of_another_protocol_version_is_refused_with_a_clear_error() {
    let s = session("version");
    let dir = tmp_dir("version");
    let theirs = PROTOCOL_VERSION + 41;
    let core = FakeCore::spawn(&s, theirs, Duration::from_secs(30), constant_model);
    let (out, stats, rows) = run_loop_bin(&s, &dir, &["--duration", "10"]);
    core.finish();
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("v{PROTOCOL_VERSION}")) && err.contains(&format!("v{theirs}")),
        "{err}"
    );
    assert_eq!(stats["exit_reason"], "version_mismatch");
    assert!(stats["error"].as_str().unwrap().contains("version mismatch"));
    assert!(
        rows.iter().all(|r| norm([r[1], r[2], r[3]]) == 0.0),
        "a mismatched core produced force"
    );
    assert!(stats["duration_s"].as_f64().unwrap() < 5.0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn replay_sends_the_same_bits_as_the_recorded_session() {
    let dir = tmp_dir("replay");
    let (a, b) = (dir.join("a.bin"), dir.join("b.bin"));
    let (out, _, _) = run_loop_bin(
        &session("rec"),
        &dir,
        &["--record", a.to_str().unwrap(), "--tail-ms", "20"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = Command::new(BIN)
        .args(["--session", &session("replay"), "--tail-ms", "0", "--device"])
        .arg(format!("replay:{}", a.display()))
        .arg("--record")
        .arg(&b)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let ra = incise_haptic_loop::device::read_record(&a).unwrap();
    let rb = incise_haptic_loop::device::read_record(&b).unwrap();
    assert!(
        ra.len() > 100 && rb.len() >= ra.len(),
        "{} vs {}",
        ra.len(),
        rb.len()
    );
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!(x.sequence, y.sequence);
        assert_eq!(x.position.map(f32::to_bits), y.position.map(f32::to_bits));
        assert_eq!(x.orientation.map(f32::to_bits), y.orientation.map(f32::to_bits));
        assert_eq!(
            (x.jaw.to_bits(), x.buttons, x.tool_id),
            (y.jaw.to_bits(), y.buttons, y.tool_id)
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_device_input_exits_with_status_2_and_names_the_problem() {
    let dir = tmp_dir("bad");
    let p = dir.join("bad.csv");
    std::fs::write(&p, "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,2,0\n").unwrap();
    let out = Command::new(BIN)
        .args(["--session", &session("bad"), "--device"])
        .arg(format!("scripted:{}", p.display()))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 2"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigterm_stops_the_loop_and_stats_are_still_written() {
    let dir = tmp_dir("sigterm");
    let stats = dir.join("stats.json");
    let mut child = Command::new(BIN)
        .args(["--session", &session("sigterm"), "--device", "null", "--stats"])
        .arg(&stats)
        .spawn()
        .unwrap();
    // Long enough for the loop to tick well past 50 times even when the machine is loaded
    // (this file's tests run side by side, each with its own 1 kHz loop): at 400 ms a
    // loaded run once stopped a loop that had started late, before its 50th tick.
    std::thread::sleep(Duration::from_millis(1000));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["exit_reason"], "signal");
    assert!(json["ticks"].as_u64().unwrap() > 50);
    std::fs::remove_dir_all(&dir).ok();
}

fn other_constant_model(st: &ToolState) -> ForceModel {
    let mut m = ForceModel::zero(st.tool_id, st.sequence);
    m.f0 = [1.0, 0.0, 0.0];
    m
}

#[test]
fn a_restarted_core_is_picked_up_by_the_running_loop() {
    let s = session("corerestart");
    let dir = tmp_dir("corerestart");
    let s2 = s.clone();
    let cores = std::thread::spawn(move || {
        let first = FakeCore::spawn(&s2, PROTOCOL_VERSION, Duration::from_millis(200), constant_model);
        // Ends by itself 200 ms after the loop's first state, however late the loop starts.
        first.handle.join().unwrap();
        let second = FakeCore::spawn(
            &s2,
            PROTOCOL_VERSION,
            Duration::from_secs(30),
            other_constant_model,
        );
        std::thread::sleep(Duration::from_millis(500));
        second.finish();
    });
    std::thread::sleep(Duration::from_millis(50));
    let (out, stats, rows) = run_loop_bin(&s, &dir, &["--duration", "0.8"]);
    cores.join().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let saw_first = rows.iter().any(|r| (r[3] - 3.0).abs() < 1e-4);
    let saw_second = rows.iter().any(|r| (r[1] - 1.0).abs() < 1e-4 && r[3] == 0.0);
    assert!(
        saw_first && saw_second,
        "first core {saw_first}, second core {saw_second}"
    );
    assert!(
        stats["core"]["restarts"].as_u64().unwrap() >= 1,
        "{}",
        stats["core"]
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_haptic_process_can_restart_and_reconnect_to_a_running_core() {
    let s = session("kill");
    let mut core = CoreEndpoint::open(&s).unwrap();
    let spawn = |secs: &str| {
        Command::new(BIN)
            .args(["--session", &s, "--device", "null", "--duration", secs])
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let wait_for_states = |core: &mut CoreEndpoint, restarts: u64| {
        let mut states = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let _ = core.poll_handshake();
            core.latest_tool_states(&mut states).unwrap();
            if !states.is_empty() && core.counters().peer_restarts >= restarts && core.peer_alive() {
                return states[0];
            }
            assert!(Instant::now() < deadline, "no tool states (restarts {restarts})");
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    let mut first = spawn("20");
    wait_for_states(&mut core, 0);
    first.kill().unwrap(); // SIGKILL: no cleanup in the haptic process
    first.wait().unwrap();
    let mut second = spawn("0.5");
    let st = wait_for_states(&mut core, 1);
    assert!(st.validate().is_ok());
    assert!(second.wait().unwrap().success());
    assert_eq!(core.counters().tool_states_rejected, 0);
}

/// Only the connected core drives the device: an impostor that publishes on the session's
/// force-model service without being that core (no hello of its own; it reads the tool
/// states to echo valid sequences) is counted as foreign and never rendered.
#[test]
fn models_not_stamped_by_the_connected_core_are_never_rendered() {
    use iceoryx2::prelude::*;
    let s = session("foreign");
    let dir = tmp_dir("foreign");
    fn small(st: &ToolState) -> ForceModel {
        let mut m = ForceModel::zero(st.tool_id, st.sequence);
        m.f0 = [0.0, 0.0, 0.5];
        m
    }
    let core = FakeCore::spawn(&s, PROTOCOL_VERSION, Duration::from_secs(5), small);
    let stop = Arc::new(AtomicBool::new(false));
    let (s2, flag) = (s.clone(), stop.clone());
    let impostor = std::thread::spawn(move || {
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let ts = incise_ipc::services::tool_state_service(&node, &s2, PROTOCOL_VERSION).unwrap();
        let fm = incise_ipc::services::force_model_service(&node, &s2, PROTOCOL_VERSION).unwrap();
        let sub = ts.subscriber_builder().create().unwrap();
        let publ = fm.publisher_builder().create().unwrap();
        let mut sent = 0u64;
        while !flag.load(Ordering::Relaxed) {
            while let Ok(Some(st)) = sub.receive() {
                let mut m = ForceModel::zero(st.tool_id, st.sequence);
                m.f0 = [0.0, 0.0, 4.0];
                m.core_tag = 0xdead_beef;
                publ.send_copy(m).unwrap();
                sent += 1;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        sent
    });
    let (out, stats, rows) = run_loop_bin(&s, &dir, &["--duration", "0.6"]);
    stop.store(true, Ordering::Relaxed);
    let sent = impostor.join().unwrap();
    core.finish();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(sent > 50, "the impostor sent only {sent} models");
    assert!(stats["models"]["foreign"].as_u64().unwrap() > 50, "{stats}");
    assert!(stats["models"]["accepted"].as_u64().unwrap() > 50, "{stats}");
    for r in &rows {
        let f = norm([r[1], r[2], r[3]]);
        assert!(
            f <= 0.5 + 1e-5,
            "t={}: |F| = {f}: the impostor's 4 N model was rendered",
            r[0]
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
