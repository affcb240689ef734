//! Lockstep two-process runs: the real `incise serve --lockstep` and the real
//! `incise-haptic-loop --lockstep` over iceoryx2. The core steps once per tool-state
//! sequence and the haptic loop waits for each answer, so what the session does cannot
//! depend on how loaded the machine is: the same stroke gives the same cut as `incise cut`,
//! and two sessions end in the same state hash, bit for bit.

use std::path::{Path, PathBuf};
use std::process::Stdio;

use crate::common::{haptic_loop, incise, json, repo, scratch_dir};

/// The bundled sheet, no gravity, a material that parts on contact (as `incise cut`'s
/// geometric scalpel), one scalpel.
fn sheet_scene(dir: &Path) -> PathBuf {
    let p = dir.join("sheet.toml");
    std::fs::write(
        &p,
        format!(
            "[simulation]\nintegrator = \"semi_implicit_euler\"\ngravity = [0.0, 0.0, 0.0]\n\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\nmaterial = {{ breaking_force = 0.0 }}\n\n\
             [[tools]]\nid = 0\nkind = \"scalpel\"\n",
            repo().join("data/sheet_100mm.obj").display().to_string()
        ),
    )
    .unwrap();
    p
}

/// One lockstep session over `stroke`; returns the core's report.
fn lockstep_session(dir: &Path, tag: &str, stroke: &Path) -> serde_json::Value {
    let s = format!("t{}-lock-{tag}", std::process::id());
    let served = dir.join(format!("{tag}.json"));
    let mut core = incise()
        .arg("serve")
        .arg(sheet_scene(dir))
        .args(["--session", &s, "--exit-when-stroke-ends", "--lockstep"])
        .args(["--duration", crate::common::HANG_GUARD_S])
        .arg("--out")
        .arg(dir.join(tag))
        .arg("--json")
        .arg(&served)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = crate::common::Lines::new(core.stderr.take().unwrap());
    err.wait_for("waiting for incise-haptic-loop");
    let mut haptic = haptic_loop()
        .args(["--session", &s, "--lockstep", "--tail-ms", "0", "--device"])
        .arg(format!("scripted:{}", stroke.display()))
        .spawn()
        .unwrap();
    assert!(crate::common::wait_for_exit(&mut haptic).success());
    assert!(
        crate::common::wait_for_exit(&mut core).success(),
        "{}",
        err.rest()
    );
    json(&served)
}

#[test]
fn a_lockstep_session_cuts_like_incise_cut_and_two_of_them_agree_bit_for_bit() {
    let dir = scratch_dir("lockstep-same-cut");
    let stroke = repo().join("data/strokes/sheet_scalpel.csv");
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
    let a = json(&offline);
    let first = lockstep_session(&dir, "first", &stroke);
    let second = lockstep_session(&dir, "second", &stroke);
    assert!(a["primitives_cut"].as_u64().unwrap() > 10, "{a}");
    for b in [&first, &second] {
        assert_eq!(
            a["primitives_cut"], b["totals"]["primitives_cut"],
            "offline {a}\nserved {b}"
        );
        assert_eq!(
            a["primitives_created"], b["totals"]["primitives_created"],
            "offline {a}\nserved {b}"
        );
        // One step per tool state, none by the wall clock.
        assert_eq!(b["serve"]["lockstep_steps"], b["totals"]["steps"], "{b}");
        assert_eq!(b["serve"]["tool_states_rejected"], 0, "{b}");
    }
    assert_eq!(first["totals"]["steps"], second["totals"]["steps"]);
    assert_eq!(
        first["state_hash"], second["state_hash"],
        "two lockstep sessions differ"
    );
    let mesh = |tag: &str| std::fs::read(dir.join(tag).join("object0.obj")).unwrap();
    assert_eq!(
        mesh("first"),
        mesh("second"),
        "the two sessions wrote different meshes"
    );
}
