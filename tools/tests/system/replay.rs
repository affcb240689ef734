//! Nothing lost: a recorded `incise demo` session (the real core and haptic processes over
//! iceoryx2) replays bit for bit with `incise replay`, with 1 and 2 threads; a torn or
//! damaged journal is reported, never a panic.

use std::path::{Path, PathBuf};

use crate::common::{incise, json, repo, scratch_dir};

use incise_tools::journal::{Journal, JournalError, ReplayOptions, replay};

fn tmp(test: &str) -> PathBuf {
    scratch_dir(&format!("replay-{test}"))
}

#[test]
fn a_recorded_demo_replays_bit_for_bit_with_one_and_two_threads() {
    let dir = tmp("demo");
    let journal = dir.join("session.jsonl");
    let out = incise()
        .args(["demo", "--session"])
        .arg(format!("rp{}", std::process::id()))
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--journal")
        .arg(&journal)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report = json(&dir.join("out/report.json"));
    let recorded = report["state_hash"].as_str().unwrap().to_string();
    assert!(
        report["primitives_cut"].as_u64().unwrap() > 10,
        "the demo cut nothing"
    );

    let j = Journal::read(&journal).unwrap();
    assert!(j.torn.is_none());
    assert!(j.end().is_some());
    for threads in ["1", "2"] {
        let rj = dir.join(format!("replay{threads}.json"));
        let st = incise()
            .arg("replay")
            .arg(&journal)
            .args(["--threads", threads, "--json"])
            .arg(&rj)
            .arg("--out")
            .arg(dir.join(format!("replay{threads}.obj")))
            .status()
            .unwrap();
        assert!(st.success(), "replay with {threads} threads differs");
        let r = json(&rj);
        assert_eq!(
            r["replayed_hash"].as_str().unwrap(),
            recorded,
            "{threads} threads"
        );
        assert_eq!(r["matches"], true);
        assert!(
            std::fs::read(dir.join(format!("replay{threads}.obj"))).unwrap()
                == std::fs::read(dir.join("out/liver.obj")).unwrap(),
            "the replayed mesh file differs from the one the demo wrote"
        );
        assert!(r["marks_checked"].as_u64().unwrap() >= 1);
    }

    let _ = std::fs::remove_dir_all(&dir);
}

/// Records `incise demo` on the bundled sheet (fast) and returns the journal path.
fn sheet_demo(dir: &Path) -> PathBuf {
    let scene = dir.join("sheet.toml");
    std::fs::write(
        &scene,
        format!(
            "[simulation]\nintegrator = \"semi_implicit_euler\"\ngravity = [0.0, 0.0, -9810.0]\nfallback = \"none\"\n\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\n\
             fixed = [{{ min = [-1.0, -1.0, -1.0], max = [101.0, 1.0, 1.0] }}]\n\n\
             [[tools]]\nid = 0\nkind = \"scalpel\"\n",
            repo().join("data/sheet_100mm.obj").display().to_string()
        ),
    )
    .unwrap();
    let journal = dir.join("session.jsonl");
    let out = incise()
        .args(["demo", "--session"])
        .arg(format!("rs{}", std::process::id()))
        .arg("--scene")
        .arg(&scene)
        .arg("--path")
        .arg(repo().join("data/strokes/sheet_scalpel.csv"))
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--journal")
        .arg(&journal)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    journal
}

#[test]
fn torn_damaged_and_tampered_journals_are_reported_never_a_panic() {
    let dir = tmp("sheet");
    let journal = sheet_demo(&dir);
    let text = std::fs::read_to_string(&journal).unwrap();
    let bytes = text.as_bytes();
    // A crash mid-write: cut the journal in the middle of its last lines.
    let end_line = text.rfind("{\"k\":\"end\"").unwrap();
    let torn = dir.join("torn.jsonl");
    std::fs::write(&torn, &bytes[..end_line + 10]).unwrap();
    let j = Journal::read(&torn).unwrap();
    let t = j.torn.as_ref().expect("torn last line reported");
    assert_eq!(t.bytes, 10);
    assert!(j.end().is_none());
    let (_, r) = replay(&j, &ReplayOptions::default()).unwrap();
    assert!(!r.complete);
    assert!(r.matches, "the replay up to the last mark reproduces it: {r:?}");

    // A damaged record in the middle is an error naming the line (exit 2), never a panic.
    let mut lines: Vec<&str> = text.lines().collect();
    lines[2] = "{\"k\":\"pose\",\"step\":";
    let bad = dir.join("bad.jsonl");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    match Journal::read(&bad) {
        Err(JournalError::BadRecord { line, .. }) => assert_eq!(line, 3),
        other => panic!("expected a bad record at line 3, got {other:?}"),
    }
    assert_eq!(incise().arg("replay").arg(&bad).status().unwrap().code(), Some(2));

    // A tampered pose (the last one: it is the tool's final pose) changes the outcome:
    // replay says so (exit 1).
    let mut changed = false;
    let mut tampered: Vec<String> = text
        .lines()
        .rev()
        .map(|l| {
            if !changed && l.contains("\"k\":\"pose\"") && l.contains("\"accepted\":true") {
                changed = true;
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                let mut v = v;
                let x = v["p"][0].as_u64().unwrap() as u32;
                v["p"][0] = (f32::from_bits(x) + 5.0).to_bits().into();
                v.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    tampered.reverse();
    assert!(changed);
    let tj = dir.join("tampered.jsonl");
    std::fs::write(&tj, tampered.join("\n") + "\n").unwrap();
    assert_eq!(incise().arg("replay").arg(&tj).status().unwrap().code(), Some(1));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn journals_that_are_not_journals_are_refused_by_name() {
    let p = Path::new("x.jsonl");
    for (bytes, what) in [
        (&b""[..], "empty"),
        (b"not json\n", "garbage"),
        (b"{\"format\":\"other\",\"version\":1}\n", "format"),
        (b"\xff\xfe\n", "utf8"),
    ] {
        match Journal::parse(bytes, p) {
            Err(JournalError::BadHeader { .. }) => {}
            other => panic!("{what}: {other:?}"),
        }
    }
    let dir = tmp("badhdr");
    let f = dir.join("j.jsonl");
    std::fs::write(&f, "nope\n").unwrap();
    assert_eq!(incise().arg("replay").arg(&f).status().unwrap().code(), Some(2));
    assert_eq!(
        incise()
            .arg("replay")
            .arg(dir.join("missing"))
            .status()
            .unwrap()
            .code(),
        Some(2)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_session_ended_by_a_rejected_step_replays_to_the_same_rejection() {
    let dir = tmp("failed");
    // Stiffness 1e9 with an explicit integrator: the dynamics rejects a step within a few,
    // and with no fallback that ends the session (tools/tests/system/rollback.rs: with one, it
    // goes on).
    let scene = dir.join("stiff.toml");
    std::fs::write(
        &scene,
        format!(
            "[simulation]\nintegrator = \"semi_implicit_euler\"\ngravity = [0.0, 0.0, -9810.0]\nfallback = \"none\"\n\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\n\
             material = {{ stiffness = 1e9, damping = 0.01, breaking_force = 0.5 }}\n\
             fixed = [{{ min = [-1.0, -1.0, -1.0], max = [101.0, 1.0, 1.0] }}]\n",
            repo().join("data/sheet_100mm.obj").display().to_string()
        ),
    )
    .unwrap();
    let journal = dir.join("j.jsonl");
    let out = incise()
        .arg("serve")
        .arg(&scene)
        .args(["--duration", "3", "--session"])
        .arg(format!("rf{}", std::process::id()))
        .arg("--journal")
        .arg(&journal)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "the rejected step must end serve with its reason"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("non-finite") && err.contains("rejected"), "{err}");
    let j = Journal::read(&journal).unwrap();
    assert!(j.records.iter().any(
        |r| matches!(r, incise_tools::journal::Record::Failed { reason, .. } if reason.contains("rejected"))
    ));
    let (_, r) = replay(&j, &ReplayOptions::default()).unwrap();
    assert_eq!(r.failures_reproduced, 1, "{r:?}");
    assert!(r.complete && r.matches, "{r:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
