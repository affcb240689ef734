//! The haptic loop against a fake core built on `CoreEndpoint`, over real iceoryx2 shared
//! memory; each test has its own session. Most tests spawn the real `incise-haptic-loop`
//! binary; the lockstep tests run `run_loop` in-process.
//!
//! No test waits for time: each waits for an event (a message, a counter the product keeps, a
//! process exit) under [`HANG`], a bound that only catches hangs. Time bounds the product
//! promises are asserted on its own counters (ticks, model age), never on the wall clock.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use incise_haptic_loop::{
    DeviceLimits, ExitReason, LockstepWaitError, LoopConfig, LoopReport, NullDevice, ScriptedDevice, run_loop,
};
use incise_ipc::stroke::{parse_stroke, sample_at};
use incise_ipc::testing::{WaitBound, wait_until};
use incise_ipc::wire::{buttons, contact};
use incise_ipc::{CoreEndpoint, ForceModel, PROTOCOL_VERSION, ToolState};

const BIN: &str = env!("CARGO_BIN_EXE_incise-haptic-loop");
const STROKE: &str = "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n0.5,0.1,0,0,0,0,0,1,0\n";
/// 0.1 s: 101 lockstep ticks at 1 kHz with a zero tail.
const SHORT_STROKE: &str = "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n0.1,0.1,0,0,0,0,0,1,0.2\n";
/// Longest any wait of these tests may take: it only catches hangs.
const HANG: Duration = Duration::from_secs(30);
/// Every wait of these tests: [`HANG`], polling every millisecond.
const WAIT: WaitBound = WaitBound {
    limit: HANG,
    poll_every: Duration::from_millis(1),
};
const LIMITS: DeviceLimits = DeviceLimits {
    max_force: 5.0,
    max_force_rate: 500.0,
};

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

/// Which tool states a [`FakeCore`] answers.
#[derive(Debug, Clone, Copy)]
enum Answer {
    /// Every state, until `finish`.
    Always,
    /// States up to this sequence; then no more models, but the core stays connected.
    UpTo(u64),
    /// States up to this sequence; then the core drops its endpoint, like a dead process.
    UpToThenGone(u64),
}

/// What a [`FakeCore`] has done, readable from the test thread.
#[derive(Debug, Default)]
struct FakeCoreCounters {
    /// Force models published.
    answered: AtomicU64,
    /// `ticks` of the newest haptic-loop `Status` (published every 100 ticks).
    haptic_ticks: AtomicU64,
    /// Sequences of the tool states received, in order.
    seen: Mutex<Vec<u64>>,
}

/// A core thread that answers tool states with `model(state)` as [`Answer`] says, until
/// `finish` (or [`HANG`]).
struct FakeCore {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<()>,
    counters: Arc<FakeCoreCounters>,
}

impl FakeCore {
    fn spawn(session: &str, answer: Answer, model: fn(&ToolState) -> ForceModel) -> Self {
        Self::spawn_with(session, PROTOCOL_VERSION, answer, Duration::ZERO, model)
    }

    /// As [`spawn`](Self::spawn), announcing `version` and taking `delay` before each answer
    /// (a slow core step).
    fn spawn_with(
        session: &str,
        version: u32,
        answer: Answer,
        delay: Duration,
        model: fn(&ToolState) -> ForceModel,
    ) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(FakeCoreCounters::default());
        let (s, flag, c) = (session.to_string(), stop.clone(), counters.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let mut core = CoreEndpoint::open_with_version(&s, version).unwrap();
            ready_tx.send(()).unwrap();
            let mut states = Vec::new();
            let since = Instant::now();
            while !flag.load(Ordering::Relaxed) && since.elapsed() < HANG {
                let _ = core.poll_handshake();
                core.latest_tool_states(&mut states).unwrap();
                if let Some(st) = core.peer_status() {
                    c.haptic_ticks.store(st.ticks, Ordering::Relaxed);
                }
                let mut gone = false;
                for st in &states {
                    c.seen.lock().unwrap().push(st.sequence);
                    let last = match answer {
                        Answer::Always => u64::MAX,
                        Answer::UpTo(n) => n,
                        Answer::UpToThenGone(n) => {
                            gone |= st.sequence >= n;
                            n
                        }
                    };
                    if st.sequence <= last {
                        if !delay.is_zero() {
                            std::thread::sleep(delay); // a slow step, not synchronisation
                        }
                        core.publish_force(&model(st)).unwrap();
                        c.answered.fetch_add(1, Ordering::Relaxed);
                    }
                }
                if gone {
                    break;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        });
        ready_rx.recv().unwrap();
        Self {
            stop,
            handle,
            counters,
        }
    }

    fn answered(&self) -> u64 {
        self.counters.answered.load(Ordering::Relaxed)
    }

    fn haptic_ticks(&self) -> u64 {
        self.counters.haptic_ticks.load(Ordering::Relaxed)
    }

    /// Stops the core (if it still runs) and returns the sequences it received.
    fn finish(self) -> Vec<u64> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap();
        std::mem::take(&mut *self.counters.seen.lock().unwrap())
    }
}

/// A running `incise-haptic-loop` on the scripted [`STROKE`], with stats and force log.
struct LoopProcess {
    child: Child,
    stats: PathBuf,
    log: PathBuf,
}

impl LoopProcess {
    fn spawn(session: &str, dir: &Path, extra: &[&str]) -> Self {
        let stroke = dir.join("stroke.csv");
        std::fs::write(&stroke, STROKE).unwrap();
        let (stats, log) = (dir.join("stats.json"), dir.join("force.csv"));
        let child = Command::new(BIN)
            .args(["--session", session, "--device"])
            .arg(format!("scripted:{}", stroke.display()))
            .arg("--stats")
            .arg(&stats)
            .arg("--force-log")
            .arg(&log)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        Self { child, stats, log }
    }

    /// SIGTERM: the loop stops at its next tick and writes its outputs.
    fn terminate(&self) {
        let killed = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
    }

    /// Waits for the exit; the output, the stats JSON and the force log rows
    /// `[t, fx, fy, fz, model_age_ms]`.
    fn wait(self) -> (Output, serde_json::Value, Vec<[f64; 5]>) {
        let out = self.child.wait_with_output().unwrap();
        let json: serde_json::Value = std::fs::read_to_string(&self.stats)
            .map(|t| serde_json::from_str(&t).unwrap())
            .unwrap_or(serde_json::Value::Null);
        let rows = std::fs::read_to_string(&self.log)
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
}

/// Runs the binary to its end (a hang guard: `--duration 60` where a test ends it by signal).
fn run_loop_bin(session: &str, dir: &Path, extra: &[&str]) -> (Output, serde_json::Value, Vec<[f64; 5]>) {
    LoopProcess::spawn(session, dir, extra).wait()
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
    let core = FakeCore::spawn(&s, Answer::Always, spring_model);
    let (out, stats, rows) = run_loop_bin(&s, &dir, &["--max-force", "1.5", "--tail-ms", "100"]);
    let sent = core.answered();
    core.finish();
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
    // The core answers the first 150 states, then stays connected but sends nothing.
    let core = FakeCore::spawn(&s, Answer::UpTo(150), constant_model);
    let run = LoopProcess::spawn(&s, &dir, &["--duration", "60", "--watchdog-ms", "50"]);
    // Ticks never come early, so 450 ticks after the last answer the model is at least
    // 450 ms old, whatever the load: the watchdog has long expired.
    wait_until("600 haptic ticks", WAIT, || {
        (core.haptic_ticks() >= 600).then_some(())
    });
    run.terminate();
    let (out, stats, rows) = run.wait();
    core.finish();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stats["exit_reason"], "signal");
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
    let core = FakeCore::spawn_with(&s, theirs, Answer::Always, Duration::ZERO, constant_model);
    // Refused, not run out: the exit reason says it stopped on the mismatch, long before
    // the 60 s duration (a hang guard).
    let (out, stats, rows) = run_loop_bin(&s, &dir, &["--duration", "60"]);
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
    let s = session("sigterm");
    let dir = tmp_dir("sigterm");
    let stats = dir.join("stats.json");
    // A core that only listens: the loop's status says how far it got.
    let mut core = CoreEndpoint::open(&s).unwrap();
    let mut child = Command::new(BIN)
        .args(["--session", &s, "--device", "null", "--stats"])
        .arg(&stats)
        .spawn()
        .unwrap();
    wait_until("a haptic status at 100 ticks", WAIT, || {
        let _ = core.poll_handshake();
        core.peer_status().filter(|st| st.ticks >= 100)
    });
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["exit_reason"], "signal");
    assert!(json["ticks"].as_u64().unwrap() >= 100);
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
    let first = FakeCore::spawn(&s, Answer::UpToThenGone(200), constant_model);
    let run = LoopProcess::spawn(&s, &dir, &["--duration", "60"]);
    // The first core ends by itself once it answered sequence 200.
    first.handle.join().unwrap();
    let second = FakeCore::spawn(&s, Answer::Always, other_constant_model);
    // The second core's hello goes out before its first answer, so the loop knows it well
    // before its 300th.
    wait_until("300 answers of the second core", WAIT, || {
        (second.answered() >= 300).then_some(())
    });
    run.terminate();
    let (out, stats, rows) = run.wait();
    second.finish();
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
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let wait_for_states = |core: &mut CoreEndpoint, restarts: u64| {
        let mut states = Vec::new();
        wait_until(&format!("tool states (restarts {restarts})"), WAIT, || {
            let _ = core.poll_handshake();
            core.latest_tool_states(&mut states).unwrap();
            let ready = core.counters().peer_restarts >= restarts && core.peer_alive();
            states.first().copied().filter(|_| ready)
        })
    };
    let mut first = spawn("60");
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
    let core = FakeCore::spawn(&s, Answer::Always, small);
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let (s2, flag, count) = (s.clone(), stop.clone(), sent.clone());
    let impostor = std::thread::spawn(move || {
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let ts = incise_ipc::services::tool_state_service(&node, &s2, PROTOCOL_VERSION).unwrap();
        let fm = incise_ipc::services::force_model_service(&node, &s2, PROTOCOL_VERSION).unwrap();
        let sub = ts.subscriber_builder().create().unwrap();
        let publ = fm.publisher_builder().create().unwrap();
        while !flag.load(Ordering::Relaxed) {
            while let Ok(Some(st)) = sub.receive() {
                let mut m = ForceModel::zero(st.tool_id, st.sequence);
                m.f0 = [0.0, 0.0, 4.0];
                m.core_tag = 0xdead_beef;
                publ.send_copy(m).unwrap();
                count.fetch_add(1, Ordering::Relaxed);
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    });
    let run = LoopProcess::spawn(&s, &dir, &["--duration", "60"]);
    wait_until(
        "200 impostor models, 200 answers and 500 haptic ticks",
        WAIT,
        || {
            let done =
                sent.load(Ordering::Relaxed) >= 200 && core.answered() >= 200 && core.haptic_ticks() >= 500;
            done.then_some(())
        },
    );
    run.terminate();
    let (out, stats, rows) = run.wait();
    stop.store(true, Ordering::Relaxed);
    impostor.join().unwrap();
    core.finish();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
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

// ---- Lockstep (in-process `run_loop`) -------------------------------------------------------

/// A lockstep configuration: 1 kHz, zero tail, logs for 1000 ticks.
fn lockstep_config(session: &str, timeout: Duration) -> LoopConfig {
    let mut c = LoopConfig::new(session);
    c.lockstep = true;
    c.lockstep_timeout = timeout;
    c.tail = Duration::ZERO;
    c.record_capacity = 1000;
    c.force_log_capacity = 1000;
    c
}

fn run_lockstep_on_short_stroke(config: &LoopConfig) -> LoopReport {
    let mut device = ScriptedDevice::new(parse_stroke(SHORT_STROKE).unwrap(), LIMITS);
    run_loop(config, &mut device, &|| false).unwrap()
}

#[test]
fn lockstep_samples_the_stroke_at_virtual_times_and_waits_for_every_answer() {
    let s = session("lockstep");
    // 2 ms per answer: a free-running loop would send two states per answer and the core
    // would see gaps.
    let core = FakeCore::spawn_with(
        &s,
        PROTOCOL_VERSION,
        Answer::Always,
        Duration::from_millis(2),
        constant_model,
    );
    let report = run_lockstep_on_short_stroke(&lockstep_config(&s, HANG));
    let seen = core.finish();
    assert_eq!(
        report.exit_reason,
        ExitReason::DeviceFinished,
        "{:?}",
        report.error_text()
    );
    // Ticks 0..=100 sample t = 0, 1, ..., 100 ms; the last (t = 0.1 s, the stroke's end) is
    // the first finished sample and carries STROKE_END; the zero tail sends nothing more.
    let stroke = parse_stroke(SHORT_STROKE).unwrap();
    assert_eq!(report.record.len(), 101);
    for (i, st) in report.record.iter().enumerate() {
        let t = Duration::from_millis(i as u64);
        let expect = sample_at(&stroke, t.as_secs_f64()).unwrap();
        assert_eq!(st.sequence, i as u64 + 1);
        assert_eq!(st.timestamp_ns, t.as_nanos() as u64);
        assert_eq!(st.position.map(f32::to_bits), expect.position.map(f32::to_bits));
        assert_eq!(st.jaw.to_bits(), expect.jaw.to_bits());
        assert_eq!(st.buttons & buttons::STROKE_END != 0, i == 100, "tick {i}");
    }
    assert_eq!(
        seen,
        (1..=101).collect::<Vec<u64>>(),
        "the core saw every state, in order"
    );
    // Every tick rendered the answer to its own state, at virtual time `tick` ms.
    assert_eq!(report.force_log.len(), 101);
    for (i, row) in report.force_log.iter().enumerate() {
        assert_eq!(row.t, Duration::from_millis(i as u64).as_secs_f64());
        assert_eq!(row.model_age_ms, 0.0, "tick {i}");
    }
    assert_eq!(report.stats.round_trip.summary().count, 101);
    assert_eq!(
        report.stats.period.summary().count,
        0,
        "no deadline accounting in lockstep"
    );
    assert_eq!(report.stats.missed_deadlines, 0);
    assert_eq!(report.stats.watchdog_expired_ticks, 0);
}

#[test]
fn lockstep_ends_with_a_timeout_naming_the_sequence_the_core_left_unanswered() {
    let s = session("lstimeout");
    let core = FakeCore::spawn(&s, Answer::UpTo(5), constant_model);
    let mut device = NullDevice::new(LIMITS);
    let config = lockstep_config(&s, Duration::from_millis(300));
    let report = run_loop(&config, &mut device, &|| false).unwrap();
    core.finish();
    assert_eq!(report.exit_reason, ExitReason::LockstepTimeout);
    assert_eq!(
        report.lockstep_error,
        Some(LockstepWaitError::Timeout {
            tool_id: 0,
            sequence: 6,
            waited_ms: 300
        })
    );
    assert!(report.error_text().unwrap().contains("sequence 6"));
    assert_eq!(report.record.len(), 6);
    assert_eq!(report.stats.ticks, 5, "the sixth tick never completed");
    assert_eq!(device.last_force(), [0.0; 3]);
}

#[test]
fn lockstep_without_a_core_ends_before_the_first_tick() {
    let s = session("lsnocore");
    let mut device = NullDevice::new(LIMITS);
    let config = lockstep_config(&s, Duration::from_millis(200));
    let report = run_loop(&config, &mut device, &|| false).unwrap();
    assert_eq!(report.exit_reason, ExitReason::LockstepTimeout);
    assert_eq!(
        report.lockstep_error,
        Some(LockstepWaitError::NoCore { waited_ms: 200 })
    );
    assert!(report.record.is_empty() && report.stats.ticks == 0);
}

#[test]
fn lockstep_stops_waiting_when_the_core_goes_away() {
    let s = session("lsgone");
    let core = FakeCore::spawn(&s, Answer::UpToThenGone(5), constant_model);
    let mut device = NullDevice::new(LIMITS);
    // The timeout is the hang guard: the loop must notice the core is gone long before.
    let report = run_loop(&lockstep_config(&s, HANG), &mut device, &|| false).unwrap();
    core.finish();
    assert_eq!(
        report.exit_reason,
        ExitReason::CoreLost,
        "{:?}",
        report.error_text()
    );
    assert_eq!(
        report.lockstep_error,
        Some(LockstepWaitError::CoreLost {
            tool_id: 0,
            sequence: 6
        })
    );
}

/// 3 N along z, flagged UNSTABLE for sequences 21..=60.
fn unstable_model(st: &ToolState) -> ForceModel {
    let mut m = constant_model(st);
    m.contact_flags = contact::TOUCHING;
    if (21..=60).contains(&st.sequence) {
        m.contact_flags |= contact::UNSTABLE;
    }
    m
}

#[test]
fn an_unstable_flag_fades_the_force_to_zero_and_the_force_returns_rate_limited() {
    let s = session("unstable");
    let core = FakeCore::spawn(&s, Answer::Always, unstable_model);
    let report = run_lockstep_on_short_stroke(&lockstep_config(&s, HANG));
    core.finish();
    assert_eq!(
        report.exit_reason,
        ExitReason::DeviceFinished,
        "{:?}",
        report.error_text()
    );
    // Lockstep: tick i renders the answer to sequence i + 1, so ticks 20..=59 are flagged.
    assert_eq!(report.stats.unstable_ticks, 40);
    assert_eq!(report.stats.unstable_episodes, 1);
    let f: Vec<f32> = report.force_log.iter().map(|r| r.force[2]).collect();
    assert_eq!(f[19], 3.0, "full force before the flag");
    // Default unstable fade 25 ms: linear from tick 20, zero from tick 45 on.
    for (k, &x) in f[20..60].iter().enumerate() {
        let expect = (3.0 * (25.0 - k as f32) / 25.0).max(0.0);
        assert!((x - expect).abs() < 1e-4, "tick {}: {x} vs {expect}", 20 + k);
    }
    assert!(f[45..60].iter().all(|&x| x == 0.0));
    // Back through the 500 N/s limit: 0.5 N per tick, 3 N after six ticks.
    for (k, &x) in f[60..66].iter().enumerate() {
        assert!((x - 0.5 * (k + 1) as f32).abs() < 1e-5, "tick {}: {x}", 60 + k);
    }
    assert_eq!(f[70], 3.0);
}

#[test]
fn the_binary_in_lockstep_records_virtual_time_samples_counts_unstable_ticks_and_exits_4_without_a_core() {
    let dir = tmp_dir("lsbin");
    let record = dir.join("rec.bin");
    let s = session("lsbin");
    let core = FakeCore::spawn(&s, Answer::Always, unstable_model);
    let args = [
        "--lockstep",
        "--tail-ms",
        "0",
        "--record",
        record.to_str().unwrap(),
    ];
    let (out, stats, _) = run_loop_bin(&s, &dir, &args);
    let seen = core.finish();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stats["exit_reason"], "device_finished");
    assert_eq!(stats["lockstep"]["enabled"], true);
    assert_eq!(stats["lockstep"]["timeout_ms"], 10_000.0);
    // Sequences 21..=60 flagged: in lockstep exactly 40 ticks, one run.
    assert_eq!(stats["unstable_ticks"], 40);
    assert_eq!(stats["unstable_episodes"], 1);
    assert!((stats["force"]["unstable_fade_ms"].as_f64().unwrap() - 25.0).abs() < 1e-9);
    // The 0.5 s stroke at 1 kHz: t = 0, 1, ..., 500 ms.
    let states = incise_haptic_loop::device::read_record(&record).unwrap();
    assert_eq!(states.len(), 501);
    assert!(
        states
            .iter()
            .enumerate()
            .all(|(i, st)| st.sequence == i as u64 + 1 && st.timestamp_ns == i as u64 * 1_000_000)
    );
    assert_eq!(seen.len(), 501);
    let (out, stats, _) = run_loop_bin(
        &session("lsbin-none"),
        &dir,
        &["--lockstep", "--lockstep-timeout-ms", "200"],
    );
    assert_eq!(out.status.code(), Some(4));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("lockstep: no core connected within 200 ms"), "{err}");
    assert_eq!(stats["exit_reason"], "lockstep_timeout");
    std::fs::remove_dir_all(&dir).ok();
}
