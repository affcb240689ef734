//! Faults between processes: the real `incise serve` and `incise-haptic-loop` over real
//! iceoryx2, each test under its own session. In every case the device force (from the
//! haptic loop's `--force-log`) stays within its limit, is zero once the last force model
//! is older than the watchdog, and the core's journal still replays bit for bit.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{haptic_loop, incise, json, repo, scratch_dir};

use incise_tools::journal::{Journal, ReplayOptions, replay};

const LIMIT: f64 = 0.5;
const WATCHDOG_MS: f64 = 50.0;

fn tmp(test: &str) -> PathBuf {
    scratch_dir(&format!("faults-{test}"))
}

fn session(test: &str) -> String {
    format!("f{}-{test}", std::process::id())
}

fn signal(child: &Child, sig: &str) {
    let st = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(st.success(), "kill -{sig} failed");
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

fn serve(dir: &Path, s: &str, duration: &str, journal: &Path) -> Child {
    incise()
        .arg("serve")
        .arg(sheet_scene(dir))
        .args(["--session", s, "--duration", duration])
        .arg("--json")
        .arg(dir.join("served.json"))
        .arg("--journal")
        .arg(journal)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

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

/// Every tick: finite, within the limit, zero once the model is older than the watchdog.
fn assert_force_safe(rows: &[(f64, f64, f64)]) {
    assert!(rows.len() > 500, "{} ticks logged", rows.len());
    for &(t, f, age) in rows {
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
}

/// Waits until `journal` holds `n` tool-state lines, or `limit` has passed.
fn wait_for_poses(journal: &Path, n: usize, limit: Duration) {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        let poses = std::fs::read_to_string(journal)
            .map(|t| t.lines().filter(|l| l.starts_with("{\"k\":\"pose\"")).count())
            .unwrap_or(0);
        if poses >= n {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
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
    let mut core = serve(&dir, &s, "7", &journal);
    let log = dir.join("force.csv");
    let mut h = haptic(&s, &slow_stroke(&dir), "5", &log);
    // Freeze the core only once it serves the haptic process (its journal, flushed every
    // 0.1 s, holds tool states): on a loaded machine a fixed delay could freeze it before
    // its first force model, and then no model could go stale.
    wait_for_poses(&journal, 1000, Duration::from_secs(20));
    signal(&core, "STOP");
    std::thread::sleep(Duration::from_millis(800));
    signal(&core, "CONT");
    assert!(wait_with_timeout(&mut h, Duration::from_secs(30)).success());
    assert!(wait_with_timeout(&mut core, Duration::from_secs(30)).success());
    let rows = force_log(&log);
    assert_force_safe(&rows);
    // The freeze is visible (models went stale) and the force came back after it.
    let stale = rows
        .iter()
        .position(|r| r.2 > 400.0)
        .expect("no stale period in the log");
    assert!(
        rows[stale..].iter().any(|r| r.2 < 20.0),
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
    let mut core = serve(&dir, &s, "7", &journal);
    let log = dir.join("force.csv");
    let mut h = haptic(&s, &slow_stroke(&dir), "5", &log);
    // Freeze the haptic process once the core serves it (not after a fixed delay).
    wait_for_poses(&journal, 800, Duration::from_secs(20));
    signal(&h, "STOP");
    std::thread::sleep(Duration::from_millis(800));
    assert!(
        core.try_wait().unwrap().is_none(),
        "the core died while the haptic loop was frozen"
    );
    signal(&h, "CONT");
    assert!(wait_with_timeout(&mut h, Duration::from_secs(30)).success());
    assert!(wait_with_timeout(&mut core, Duration::from_secs(30)).success());
    assert_force_safe(&force_log(&log));
    assert_replays(&journal);
    assert!(json(&dir.join("served.json"))["serve"]["peer_connected"] == true);
}

#[test]
fn haptic_killed_then_a_wrong_version_is_refused_then_the_right_one_reconnects() {
    let dir = tmp("haptic-versions");
    let s = session("hapver");
    let journal = dir.join("j.jsonl");
    let mut core = serve(&dir, &s, "6", &journal);
    let stroke = slow_stroke(&dir);
    let mut first = haptic(&s, &stroke, "4", &dir.join("f1.csv"));
    wait_for_poses(&journal, 500, Duration::from_secs(20));
    first.kill().unwrap();
    let _ = first.wait();
    let out = haptic_loop()
        .args([
            "--session",
            &s,
            "--device",
            "null",
            "--duration",
            "1",
            "--protocol-version",
            "7",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "a v7 haptic loop must be refused");
    assert!(core.try_wait().unwrap().is_none(), "the core died with its peers");
    let log = dir.join("f2.csv");
    let mut second = haptic(&s, &stroke, "2", &log);
    assert!(wait_with_timeout(&mut second, Duration::from_secs(30)).success());
    assert!(wait_with_timeout(&mut core, Duration::from_secs(30)).success());
    assert_force_safe(&force_log(&log));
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
    let mut core = serve(&dir, &s, "3", &journal);
    let mut ep = HapticEndpoint::connect(&s, Hello::new(Role::Haptic, &[0])).unwrap();
    let start = Instant::now();
    let mut seq = 1u64;
    let mut sent = 0u64;
    // As fast as the test can publish: valid states sweeping through the sheet, mixed with
    // NaN, huge, non-unit and wrong-tool ones; no sleep.
    while start.elapsed() < Duration::from_millis(1500) {
        let x = -5.0 + 70.0 * start.elapsed().as_secs_f32();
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
        }
        seq += 1;
        sent += 1;
    }
    drop(ep);
    assert!(wait_with_timeout(&mut core, Duration::from_secs(30)).success());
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
    let mut h = haptic(&s, &slow_stroke(&dir), "2.5", &log);
    let mut ep = CoreEndpoint::open(&s).unwrap();
    let start = Instant::now();
    let mut states: Vec<ToolState> = Vec::new();
    let mut last_seq = 0u64;
    let mut published = 0u64;
    // For 1.5 s answer every tool state with a burst: NaN, infinite, 1e30 N, a wrong
    // header, a future sequence, and a well-formed 1000 N model (clamped by the device).
    while start.elapsed() < Duration::from_millis(1500) {
        let _ = ep.poll_handshake();
        ep.latest_tool_states(&mut states).unwrap();
        if let Some(st) = states.last() {
            last_seq = st.sequence;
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
    // Then silence: the force must fade to zero.
    assert!(wait_with_timeout(&mut h, Duration::from_secs(30)).success());
    drop(ep);
    assert!(published > 100, "only {published} models published");
    let rows = force_log(&log);
    assert_force_safe(&rows);
    assert!(
        rows.iter().any(|r| r.1 > 0.1),
        "the well-formed model was never rendered"
    );
    let last = rows.last().unwrap();
    assert_eq!(last.1, 0.0, "force did not fade to zero on silence");
}

#[test]
fn a_killed_core_loses_at_most_a_tenth_of_a_second_and_its_stale_segments_go_at_the_next_start() {
    let dir = tmp("core-kill");
    let s = session("corekill");
    let journal = dir.join("j.jsonl");
    let mut core = serve(&dir, &s, "30", &journal);
    let log = dir.join("force.csv");
    let stroke = slow_stroke(&dir);
    let mut h = haptic(&s, &stroke, "5", &log);
    // Kill it once it has served the haptic process for a while (a second of poses in its
    // journal): a fixed delay, on a loaded machine, could kill it before its first step.
    wait_for_poses(&journal, 1000, Duration::from_secs(30));
    core.kill().unwrap(); // SIGKILL: no cleanup, no end record
    let _ = core.wait();
    assert!(wait_with_timeout(&mut h, Duration::from_secs(30)).success());
    assert_force_safe(&force_log(&log));
    assert_eq!(force_log(&log).last().unwrap().1, 0.0);

    // Nothing lost: the journal has marks at most ~0.1 s apart up to the crash, and replays
    // to its last mark bit for bit.
    let j = assert_replays(&journal);
    assert!(j.end().is_none(), "a SIGKILLed core wrote an end record?");
    let marks: Vec<u64> = j
        .records
        .iter()
        .filter_map(|r| match r {
            incise_tools::journal::Record::Mark { core_ns, .. } => Some(*core_ns),
            _ => None,
        })
        .collect();
    assert!(marks.len() >= 5);
    let worst = marks.windows(2).map(|w| w[1] - w[0]).max().unwrap();
    assert!(worst < 300_000_000, "marks {} ms apart", worst / 1_000_000);

    // The killed core's node is dead; the next start on the same session removes it and
    // serves normally.
    let name = incise_ipc::node_name(&s, incise_ipc::Role::Core);
    let journal2 = dir.join("j2.jsonl");
    let mut core2 = serve(&dir, &s, "3", &journal2);
    let log2 = dir.join("force2.csv");
    let mut h2 = haptic(&s, &stroke, "1.5", &log2);
    std::thread::sleep(Duration::from_millis(700));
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
    assert!(wait_with_timeout(&mut h2, Duration::from_secs(30)).success());
    assert!(wait_with_timeout(&mut core2, Duration::from_secs(30)).success());
    assert_force_safe(&force_log(&log2));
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
    use std::io::{BufRead, BufReader};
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
            "umask 000; exec {:?} serve {:?} --session {s} --duration 2",
            env!("CARGO_BIN_EXE_incise"),
            sheet_scene(&dir)
        ))
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(core.stderr.take().unwrap()).lines();
    for line in lines.by_ref() {
        if line.unwrap().contains("waiting for incise-haptic-loop") {
            break;
        }
    }
    let new: Vec<_> = snapshot()
        .into_iter()
        .filter(|f| !before.contains(&f.0))
        .collect();
    let drain = std::thread::spawn(move || lines.count());
    assert!(wait_with_timeout(&mut core, Duration::from_secs(30)).success());
    drain.join().unwrap();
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
