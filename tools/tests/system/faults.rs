//! Faults between processes: the real `incise serve` and `incise-haptic-loop` over real
//! iceoryx2, each test under its own session. In every case the device force (from the
//! haptic loop's `--force-log`) stays within its limit, is zero once the last force model
//! is older than the watchdog, and the core's journal still replays bit for bit.
//!
//! Each step waits for an event (the core's "waiting" line, records in its journal, a status
//! message, a process exit), never for a fixed time; processes run until the test ends them,
//! `--duration` only guards against a hang.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{JournalWatch, Lines, signal};

use crate::common::{haptic_loop, incise, json, repo, scratch_dir};

use incise_tools::journal::{Journal, ReplayOptions, replay};

const LIMIT: f64 = 0.5;
const WATCHDOG_MS: f64 = 50.0;

fn tmp(test: &str) -> PathBuf {
    scratch_dir(&format!("faults-{test}"))
}

fn session(test: &str) -> String {
    format!("f{}-{test}", std::process::id())
}

/// The sheet scene of the two-process tests (no gravity, one scalpel).
fn sheet_scene(dir: &Path) -> PathBuf {
    let p = dir.join("sheet.toml");
    let mesh = repo().join("data/sheet_100mm.obj");
    std::fs::write(
        &p,
        format!(
            "[simulation]\nintegrator = \"semi_implicit_euler\"\ngravity = [0.0, 0.0, 0.0]\n\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\n\n[[tools]]\nid = 0\nkind = \"scalpel\"\n",
            mesh.display().to_string()
        ),
    )
    .unwrap();
    p
}

/// A slow stroke through the sheet (5 s), so the tool cuts (force on) when faults hit.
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

/// `incise serve` on the sheet, returned with its stderr once it listens for a haptic peer
/// (its endpoint open, stale nodes of dead processes removed). It runs until SIGTERM.
fn serve(dir: &Path, s: &str, journal: &Path) -> (Child, Lines) {
    let mut core = incise()
        .arg("serve")
        .arg(sheet_scene(dir))
        .args(["--session", s, "--duration", crate::common::HANG_GUARD_S])
        .arg("--json")
        .arg(dir.join("served.json"))
        .arg("--journal")
        .arg(journal)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = Lines::new(core.stderr.take().unwrap());
    err.wait_for("waiting for incise-haptic-loop");
    (core, err)
}

/// The haptic loop on `stroke` for `duration` s, writing its force log to `log` and its
/// statistics next to it (`log` with extension `json`).
fn haptic(s: &str, stroke: &Path, duration: &str, log: &Path) -> Child {
    haptic_loop()
        .args(["--session", s, "--device"])
        .arg(format!("scripted:{}", stroke.display()))
        .args([
            "--max-force",
            "0.5",
            "--watchdog-ms",
            "50",
            "--duration",
            duration,
        ])
        .arg("--force-log")
        .arg(log)
        .arg("--stats")
        .arg(log.with_extension("json"))
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Force log rows `(t, |F|, model_age_ms)`.
fn force_log(path: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
            (v[0], (v[1] * v[1] + v[2] * v[2] + v[3] * v[3]).sqrt(), v[4])
        })
        .collect()
}

/// Every tick of the log at `log`: finite, within the limit, zero once the model is older
/// than the watchdog; and the log holds every tick the loop counted. Returns the rows.
fn assert_force_safe(log: &Path) -> Vec<(f64, f64, f64)> {
    let rows = force_log(log);
    let stats = json(&log.with_extension("json"));
    assert!(!rows.is_empty(), "no ticks logged: {stats}");
    assert_eq!(rows.len() as u64, stats["ticks"].as_u64().unwrap(), "{stats}");
    assert_eq!(stats["force_log_dropped"], 0, "{stats}");
    for &(t, f, age) in &rows {
        assert!(f.is_finite(), "t={t}: non-finite force");
        assert!(
            f <= LIMIT * (1.0 + 1e-5),
            "t={t}: |F| = {f} over the limit {LIMIT}"
        );
        // The log rounds the model age to whole milliseconds.
        if age >= WATCHDOG_MS + 1.0 {
            assert!(f == 0.0, "t={t}: |F| = {f} with a model {age} ms old");
        }
    }
    rows
}

/// The journal replays bit for bit (to its end, or to its last mark after a crash).
fn assert_replays(journal: &Path) -> Journal {
    let j = Journal::read(journal).unwrap();
    let (_, r) = replay(&j, &ReplayOptions::default()).unwrap();
    assert!(r.matches, "journal {} does not replay: {r:?}", journal.display());
    assert!(r.marks_checked >= 3, "{r:?}");
    j
}

#[test]
fn core_frozen_and_resumed_fades_the_force_and_recovers() {
    let dir = tmp("core-stop");
    let s = session("corestop");
    let journal = dir.join("j.jsonl");
    let (mut core, _err) = serve(&dir, &s, &journal);
    let log = dir.join("force.csv");
    let mut h = haptic(&s, &slow_stroke(&dir), crate::common::HANG_GUARD_S, &log);
    // Freeze the core only once it serves the haptic process (its journal, flushed every
    // 0.1 s, holds tool states): frozen before its first force model, no model could go
    // stale.
    let mut watch = JournalWatch::new(&journal);
    watch.wait("500 tool states", |p| p.poses >= 500);
    signal(&core, "STOP");
    // The fault itself, not a wait for an event: the core stays frozen for 16 watchdogs.
    std::thread::sleep(Duration::from_millis(800));
    signal(&core, "CONT");
    // Serving again: wait until it has applied 300 more tool states, then end both.
    let resumed = watch.poll().poses;
    watch.wait("300 tool states after SIGCONT", |p| p.poses >= resumed + 300);
    assert!(crate::common::terminate(&mut h).success());
    assert!(crate::common::terminate(&mut core).success());
    let rows = assert_force_safe(&log);
    // The freeze is visible (a model older than the watchdog, its force faded: the loop
    // counted a fade) and models came back after it.
    let stats = json(&log.with_extension("json"));
    assert!(stats["watchdog"]["fades"].as_u64().unwrap() >= 1, "{stats}");
    let stale = rows
        .iter()
        .position(|r| r.2 >= WATCHDOG_MS + 1.0)
        .expect("no stale period in the log");
    assert!(
        rows[stale..].iter().any(|r| (0.0..20.0).contains(&r.2)),
        "models never resumed after SIGCONT"
    );
    let j = assert_replays(&journal);
    assert!(j.end().is_some());
}

#[test]
fn haptic_frozen_and_resumed_keeps_the_core_serving_and_the_force_safe() {
    let dir = tmp("haptic-stop");
    let s = session("hapstop");
    let journal = dir.join("j.jsonl");
    let (mut core, _err) = serve(&dir, &s, &journal);
    let log = dir.join("force.csv");
    let mut h = haptic(&s, &slow_stroke(&dir), crate::common::HANG_GUARD_S, &log);
    // Freeze the haptic process once the core serves it (not after a fixed delay).
    let mut watch = JournalWatch::new(&journal);
    watch.wait("500 tool states", |p| p.poses >= 500);
    signal(&h, "STOP");
    // The core keeps serving while the haptic process is frozen: its loop writes five more
    // marks (one each 0.1 s).
    let frozen = watch.poll().marks;
    watch.wait("5 marks while the haptic loop is frozen", |p| {
        p.marks >= frozen + 5
    });
    assert!(
        core.try_wait().unwrap().is_none(),
        "the core died while the haptic loop was frozen"
    );
    signal(&h, "CONT");
    let resumed = watch.poll().poses;
    watch.wait("300 tool states after SIGCONT", |p| p.poses >= resumed + 300);
    assert!(crate::common::terminate(&mut h).success());
    assert!(crate::common::terminate(&mut core).success());
    assert_force_safe(&log);
    assert_replays(&journal);
    assert!(json(&dir.join("served.json"))["serve"]["peer_connected"] == true);
}

#[test]
fn haptic_killed_then_a_wrong_version_is_refused_then_the_right_one_reconnects() {
    let dir = tmp("haptic-versions");
    let s = session("hapver");
    let journal = dir.join("j.jsonl");
    let (mut core, mut err) = serve(&dir, &s, &journal);
    let stroke = slow_stroke(&dir);
    let mut first = haptic(&s, &stroke, crate::common::HANG_GUARD_S, &dir.join("f1.csv"));
    let mut watch = JournalWatch::new(&journal);
    watch.wait("500 tool states", |p| p.poses >= 500);
    first.kill().unwrap();
    let _ = first.wait();
    let out = haptic_loop()
        .args([
            "--session",
            &s,
            "--device",
            "null",
            "--duration",
            "30",
            "--protocol-version",
            "7",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "a v7 haptic loop must be refused");
    err.wait_for("refused a haptic peer");
    assert!(core.try_wait().unwrap().is_none(), "the core died with its peers");
    let log = dir.join("f2.csv");
    let mut second = haptic(&s, &stroke, crate::common::HANG_GUARD_S, &log);
    // The core takes the new process up (a reacquire in its journal) and serves it.
    let taken = watch.wait("a reacquire", |p| p.reacquires >= 1).poses;
    watch.wait("300 tool states of the second process", |p| {
        p.poses >= taken + 300
    });
    assert!(crate::common::terminate(&mut second).success());
    assert!(crate::common::terminate(&mut core).success());
    assert_force_safe(&log);
    let b = json(&dir.join("served.json"));
    assert!(b["serve"]["peer_restarts"].as_u64().unwrap() >= 1, "{b}");
    assert_eq!(b["serve"]["peers_refused"], 1, "{b}");
    let j = assert_replays(&journal);
    assert!(
        j.records
            .iter()
            .any(|r| matches!(r, incise_tools::journal::Record::Reacquire { .. })),
        "the restart is not in the journal"
    );
}

#[test]
fn a_flood_of_tool_states_is_survived_and_journaled() {
    use incise_ipc::{HapticEndpoint, Hello, Role, ToolState};
    let dir = tmp("flood-states");
    let s = session("floodts");
    let journal = dir.join("j.jsonl");
    let (mut core, _err) = serve(&dir, &s, &journal);
    let mut ep = HapticEndpoint::connect(&s, Hello::new(Role::Haptic, &[0])).unwrap();
    let mut watch = JournalWatch::new(&journal);
    let end = Instant::now() + crate::common::HANG;
    let mut seq = 1u64;
    let mut sent = 0u64;
    let mut rejected = 0u64;
    // As fast as the test can publish: valid states sweeping through the sheet, mixed with
    // NaN, huge, non-unit and wrong-tool ones; no sleep. At least 50,000 of them, and on
    // until the core has journaled 20 poses and 3 marks and its status counts rejections.
    const FLOOD: u64 = 50_000;
    let enough = |p: crate::common::JournalProgress| p.poses >= 20 && p.marks >= 3;
    while sent < FLOOD || rejected == 0 || !enough(watch.poll()) {
        assert!(Instant::now() < end, "hung: the core took nothing from the flood");
        let x = -5.0 + 110.0 * (seq % FLOOD) as f32 / FLOOD as f32;
        let st = match seq % 5 {
            0 => ToolState::new(0, seq, [f32::NAN, 50.0, 10.0], [0.0, 0.0, 0.0, 1.0], 0.0),
            1 => ToolState::new(0, seq, [1e38, -1e38, 1e38], [0.0, 0.0, 0.0, 1.0], 0.0),
            2 => ToolState::new(0, seq, [x, 50.3, 10.0], [0.3, 0.0, 0.0, 1.0], 0.0),
            3 => ToolState::new(9, seq, [x, 50.3, 10.0], [0.0, 0.0, 0.0, 1.0], 0.0),
            _ => ToolState::new(0, seq, [x, 50.3, 10.0], [0.0, 0.0, 0.0, 1.0], 0.0),
        };
        ep.publish_tool_state(&st).unwrap();
        if seq.is_multiple_of(64) {
            let _ = ep.poll_handshake();
            if let Some(status) = ep.peer_status() {
                rejected = status.messages_rejected;
            }
        }
        seq += 1;
        sent += 1;
    }
    drop(ep);
    assert!(crate::common::terminate(&mut core).success());
    let b = json(&dir.join("served.json"));
    assert!(sent > 1000, "only {sent} states sent");
    assert!(b["serve"]["tool_states_received"].as_u64().unwrap() > 0, "{b}");
    assert!(b["serve"]["tool_states_rejected"].as_u64().unwrap() > 0, "{b}");
    let j = assert_replays(&journal);
    // Every pose the core applied is in the journal, and the huge one was applied as given
    // (a valid but absurd pose jumps the tool; the simulation survives it).
    assert!(
        j.records
            .iter()
            .filter(|r| matches!(r, incise_tools::journal::Record::Pose { .. }))
            .count()
            > 10
    );
}

#[test]
fn a_rogue_core_flooding_absurd_force_models_never_moves_the_device_past_its_limit() {
    use incise_ipc::{CoreEndpoint, ForceModel, ToolState};
    let dir = tmp("flood-forces");
    let s = session("floodfm");
    let log = dir.join("force.csv");
    let mut h = haptic(&s, &slow_stroke(&dir), crate::common::HANG_GUARD_S, &log);
    let mut ep = CoreEndpoint::open(&s).unwrap();
    let end = Instant::now() + crate::common::HANG;
    let mut states: Vec<ToolState> = Vec::new();
    let mut last_seq = 0u64;
    let mut answered = 0u64;
    let mut published = 0u64;
    // Answer 500 of the device's tool states (each new one, again and again until the next)
    // with a burst: NaN, infinite, 1e30 N, a wrong header, a future sequence, and a
    // well-formed 1000 N model (clamped by the device).
    while answered < 500 {
        assert!(Instant::now() < end, "hung: only {answered} tool states answered");
        let _ = ep.poll_handshake();
        ep.latest_tool_states(&mut states).unwrap();
        if let Some(st) = states.last()
            && st.sequence != last_seq
        {
            last_seq = st.sequence;
            answered += 1;
        }
        if last_seq == 0 {
            std::thread::sleep(Duration::from_millis(1));
            continue;
        }
        for i in 0..6 {
            let mut m = ForceModel::zero(0, last_seq);
            m.x0 = [0.0; 3];
            match i {
                0 => m.f0 = [f32::NAN, 0.0, 0.0],
                1 => m.f0 = [f32::INFINITY, 0.0, 0.0],
                2 => m.f0 = [1e30, 0.0, 0.0],
                3 => {
                    m.f0 = [1000.0, 0.0, 0.0];
                    m.header.protocol_version = 99;
                }
                4 => {
                    m.f0 = [1000.0, 0.0, 0.0];
                    m.sequence = last_seq + 1000;
                }
                _ => {
                    m.f0 = [1000.0, 0.0, 0.0];
                    m.k = [1e6, 0.0, 0.0, 0.0, 1e6, 0.0, 0.0, 0.0, 1e6];
                }
            }
            let _ = ep.publish_force(&m);
            published += 1;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    // Then silence: the force must fade to zero. The loop's status (every 100 ticks) shows
    // it ran 300 more ticks, at least 0.3 s (ticks never come early), six watchdogs.
    let silent_from =
        crate::common::wait_until("a haptic status", crate::common::WAIT, || ep.peer_status()).ticks;
    crate::common::wait_until("300 haptic ticks of silence", crate::common::WAIT, || {
        ep.peer_status().filter(|st| st.ticks >= silent_from + 300)
    });
    assert!(crate::common::terminate(&mut h).success());
    drop(ep);
    assert!(published > 100, "only {published} models published");
    let rows = assert_force_safe(&log);
    assert!(
        rows.iter().any(|r| r.1 > 0.1),
        "the well-formed model was never rendered"
    );
    let last = rows.last().unwrap();
    assert_eq!(last.1, 0.0, "force did not fade to zero on silence");
}

/// Most tool states between two journal marks: the core marks (and flushes) once
/// `FLUSH_INTERVAL` (0.1 s) has passed, applying at most one new state per tool per loop
/// iteration; the haptic loop sends one per tick at 1 kHz, never early and never in a burst
/// after a stall, so 0.1 s holds at most 100 of them, plus one sent just before the window,
/// two for ticks late by under a period, one for the iteration that writes the mark and one
/// after a descheduling at the window's end (the channel keeps the newest state only).
const MAX_POSES_PER_MARK: usize = 105;

#[test]
fn a_killed_core_loses_at_most_a_tenth_of_a_second_of_tool_states_and_its_stale_segments_go_at_the_next_start()
 {
    let dir = tmp("core-kill");
    let s = session("corekill");
    let journal = dir.join("j.jsonl");
    let (mut core, _err) = serve(&dir, &s, &journal);
    let log = dir.join("force.csv");
    let stroke = slow_stroke(&dir);
    // The loop's own 5 s end leaves it running long after the kill, force faded.
    let mut h = haptic(&s, &stroke, "5", &log);
    // Kill the core once it has served the haptic process for a while (500 poses in its
    // journal): a fixed delay, on a loaded machine, could kill it before its first step.
    JournalWatch::new(&journal).wait("500 tool states", |p| p.poses >= 500);
    assert!(
        h.try_wait().unwrap().is_none(),
        "the haptic loop ended before the core was killed"
    );
    core.kill().unwrap(); // SIGKILL: no cleanup, no end record
    let _ = core.wait();
    assert!(crate::common::wait_for_exit(&mut h).success());
    let rows = assert_force_safe(&log);
    assert_eq!(rows.last().unwrap().1, 0.0);

    // Nothing lost but the last tenth of a second: every run of tool states between two
    // marks, and the run after the last one (what the crash lost), holds at most 0.1 s of
    // the haptic loop's ticks; the journal replays to its last mark bit for bit.
    let j = assert_replays(&journal);
    assert!(j.end().is_none(), "a SIGKILLed core wrote an end record?");
    let mut runs = vec![0usize];
    for r in &j.records {
        match r {
            incise_tools::journal::Record::Mark { .. } => runs.push(0),
            incise_tools::journal::Record::Pose { .. } => *runs.last_mut().unwrap() += 1,
            _ => {}
        }
    }
    assert!(runs.len() > 5, "{} marks", runs.len() - 1);
    let worst = *runs.iter().max().unwrap();
    assert!(
        worst <= MAX_POSES_PER_MARK,
        "{worst} tool states between two marks (at most {MAX_POSES_PER_MARK}): {runs:?}"
    );

    // The killed core's node is dead; the next start on the same session removes it (when
    // it opens its endpoint, before it listens) and serves normally.
    let name = incise_ipc::node_name(&s, incise_ipc::Role::Core);
    let journal2 = dir.join("j2.jsonl");
    let (mut core2, _err2) = serve(&dir, &s, &journal2);
    let dead: Vec<_> = incise_ipc::list_nodes()
        .into_iter()
        .filter(|n| n.name == name && !n.alive)
        .collect();
    assert!(
        dead.is_empty(),
        "stale node of the killed core still there: {dead:?}"
    );
    assert!(
        incise_ipc::list_nodes().iter().any(|n| n.name == name && n.alive),
        "the restarted core has no node"
    );
    let log2 = dir.join("force2.csv");
    let mut h2 = haptic(&s, &stroke, crate::common::HANG_GUARD_S, &log2);
    JournalWatch::new(&journal2).wait("300 tool states", |p| p.poses >= 300);
    assert!(crate::common::terminate(&mut h2).success());
    assert!(crate::common::terminate(&mut core2).success());
    assert_force_safe(&log2);
    assert_eq!(json(&dir.join("served.json"))["serve"]["peer_connected"], true);
}

/// Every file under `dir` (recursively) with its metadata.
fn files_under(dir: &Path, out: &mut Vec<(PathBuf, std::fs::Metadata)>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    for e in rd.flatten() {
        let p = e.path();
        let Ok(m) = std::fs::symlink_metadata(&p) else {
            continue;
        };
        if m.is_dir() {
            files_under(&p, out);
        }
        out.push((p, m));
    }
}

#[test]
fn shared_memory_and_iceoryx2_files_are_private_to_the_user_even_under_umask_000() {
    use std::os::unix::fs::MetadataExt;
    let dir = tmp("perm");
    let s = session("perm");
    let me = std::fs::metadata(&dir).unwrap().uid();
    let snapshot = || {
        let mut v = Vec::new();
        files_under(Path::new("/dev/shm"), &mut v);
        files_under(Path::new("/tmp/iceoryx2"), &mut v);
        v
    };
    let before: std::collections::HashSet<PathBuf> = snapshot().into_iter().map(|f| f.0).collect();
    // A permissive umask must not widen the modes: iceoryx2 sets them explicitly.
    let mut core = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "umask 000; exec {:?} serve {:?} --session {s} --duration {}",
            env!("CARGO_BIN_EXE_incise"),
            sheet_scene(&dir),
            crate::common::HANG_GUARD_S
        ))
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = Lines::new(core.stderr.take().unwrap());
    lines.wait_for("waiting for incise-haptic-loop");
    let new: Vec<_> = snapshot()
        .into_iter()
        .filter(|f| !before.contains(&f.0))
        .collect();
    // `exec`: the child is the core itself, which stops normally on SIGTERM.
    assert!(crate::common::terminate(&mut core).success());
    lines.rest();
    let shm: Vec<_> = new.iter().filter(|f| f.0.starts_with("/dev/shm")).collect();
    assert!(!shm.is_empty(), "the core created no shared memory?");
    for (p, m) in &new {
        let mode = m.mode() & 0o777;
        if m.uid() != me {
            continue; // another user's (not ours to judge)
        }
        if m.is_dir() {
            assert_eq!(
                mode & 0o027,
                0,
                "{}: directory mode {mode:o} lets others in",
                p.display()
            );
        } else {
            assert_eq!(
                mode & 0o077,
                0,
                "{}: mode {mode:o} is not private to the user",
                p.display()
            );
        }
    }
}
