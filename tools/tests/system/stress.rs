//! `incise stress` end to end on the bundled 800-triangle sheet (debug build, a second or
//! two): the paper's rows, the JSON report's keys and invariants, the plot, the scaling
//! mode on tiny blocks, and exit status 2 for what this build cannot do or bad input.

use std::path::{Path, PathBuf};

use crate::common::{incise, repo, scratch_file};

use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    scratch_file("stress", name)
}

fn stress(extra: &[&str], json: &Path) -> Value {
    let out = incise()
        .args(["stress", "--quiet", "--mesh"])
        .arg(repo().join("data/sheet_100mm.obj"))
        .args(extra)
        .arg("--json")
        .arg(json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "stress failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("cut  created"), "no table on stdout:\n{stdout}");
    serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap()
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("{k} is not a number: {v}"))
}

#[test]
fn surface_rows_follow_the_paper_and_the_report_is_consistent() {
    let png = tmp("surface.png");
    let v = stress(&["--plot", png.to_str().unwrap()], &tmp("surface.json"));
    for key in [
        "mesh",
        "kind",
        "tool",
        "integrator",
        "threads",
        "nodes",
        "springs",
        "triangles",
        "setup_ms",
        "loops",
        "primitives_cut",
        "primitives_created",
        "summary",
        "rows",
        "per_loop",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(v["kind"], "surface");
    assert_eq!(v["triangles"], 800);
    let cut = v["primitives_cut"].as_u64().unwrap();
    assert!(cut >= 25, "the generated stroke crosses the sheet: {cut} cut");
    // Every cut triangle splits into at least two permanent pieces.
    assert!(v["primitives_created"].as_u64().unwrap() >= 2 * cut);
    let loops = v["per_loop"].as_array().unwrap();
    assert_eq!(loops.len() as u64, v["loops"].as_u64().unwrap());
    // The loop's wall time encloses every stage timed inside it.
    for l in loops {
        let inner = f(l, "dynamics_ms") + f(l, "collision_ms") + f(l, "cut_ms") + f(l, "force_ms");
        assert!(
            f(l, "loop_ms") + 1e-6 >= inner,
            "loop {l} shorter than its stages"
        );
    }
    // Running counts never decrease.
    for w in loops.windows(2) {
        assert!(w[1]["primitives_cut"].as_u64() >= w[0]["primitives_cut"].as_u64());
    }
    // Rows at 0, 1 and 25 primitives cut, each the first loop to reach its milestone.
    let rows = v["rows"].as_array().unwrap();
    let ms: Vec<u64> = rows.iter().map(|r| r["milestone"].as_u64().unwrap()).collect();
    assert_eq!(&ms[..3], &[0, 1, 25]);
    for r in rows {
        let (m, step) = (
            r["milestone"].as_u64().unwrap(),
            r["step"].as_u64().unwrap() as usize,
        );
        assert!(r["primitives_cut"].as_u64().unwrap() >= m);
        assert_eq!(loops[step]["primitives_cut"], r["primitives_cut"]);
        if step > 0 {
            assert!(loops[step - 1]["primitives_cut"].as_u64().unwrap() < m);
        }
        let resp = f(r, "collision_response_ms");
        assert!(resp + 1e-9 >= f(r, "time_to_cut_ms"));
    }
    assert_eq!(ms.last().copied(), Some(cut));
    // A mobile node moved in the first loop (gravity), the held tenth did not.
    let nodes = v["nodes"].as_u64().unwrap();
    let moved = loops[0]["nodes_updated"].as_u64().unwrap();
    assert!(moved > 0 && moved < nodes, "{moved} of {nodes} moved");
    let png = std::fs::read(&png).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn a_layered_surface_cuts_both_layers() {
    let one = stress(&[], &tmp("one.json"));
    let two = stress(&["--kind", "layered"], &tmp("two.json"));
    assert_eq!(two["kind"], "layered");
    assert_eq!(two["triangles"], 1600);
    let (a, b) = (
        one["primitives_cut"].as_u64().unwrap(),
        two["primitives_cut"].as_u64().unwrap(),
    );
    assert!(b >= a + a / 2, "layered cut {b}, single {a}");
}

#[test]
fn a_given_stroke_is_played_and_other_integrators_run() {
    let v = stress(
        &[
            "--path",
            repo().join("data/strokes/sheet_scalpel.csv").to_str().unwrap(),
            "--integrator",
            "implicit_euler_cg",
            "--threads",
            "2",
        ],
        &tmp("path.json"),
    );
    assert_eq!(v["integrator"], "implicit_euler_cg");
    assert_eq!(v["threads"], 2);
    assert!(v["primitives_cut"].as_u64().unwrap() > 10);
}

#[test]
fn scissors_follow_the_strokes_jaw() {
    let v = stress(
        &[
            "--tool",
            "scissors",
            "--blade-length",
            "50",
            "--path",
            repo().join("data/strokes/scissors_snip.csv").to_str().unwrap(),
        ],
        &tmp("scissors.json"),
    );
    assert_eq!(v["tool"], "scissors");
    assert!(
        v["primitives_cut"].as_u64().unwrap() > 10,
        "{}",
        v["primitives_cut"]
    );
}

#[test]
fn scaling_mode_reports_every_size_and_thread_count() {
    let json = tmp("scaling.json");
    let png = tmp("scaling.png");
    let st = incise()
        .args([
            "stress",
            "--scaling",
            "--sizes",
            "2,3",
            "--thread-counts",
            "1,2",
            "--steps",
            "2",
            "--triad-len",
            "65536",
            "--json",
        ])
        .arg(&json)
        .arg("--plot")
        .arg(&png)
        .status()
        .unwrap();
    assert!(st.success());
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    for r in rows {
        let n = r["n"].as_u64().unwrap();
        assert_eq!(r["tets"].as_u64().unwrap(), 6 * n * n * n);
        assert_eq!(r["nodes"].as_u64().unwrap(), (n + 1).pow(3));
        assert!(f(r, "object_bytes_per_tet") > 0.0);
        assert!(f(r, "bvh_bytes_per_tet") > 0.0);
        assert!(f(r, "triad_gib_s") > 0.0);
        assert!(
            r["query_hits"].as_u64().unwrap() > 0,
            "the blade stands in the block"
        );
        let springs = r["springs"].as_u64().unwrap();
        assert_eq!(
            r["step_bytes"].as_u64().unwrap(),
            (n + 1).pow(3) * 84 + springs * 28
        );
    }
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
}

#[test]
fn what_this_build_cannot_do_and_bad_input_exit_2() {
    let sheet = repo().join("data/sheet_100mm.obj");
    let sheet = sheet.to_str().unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["--mesh", sheet, "--tool", "scissors"],
        vec!["--mesh", sheet, "--tool", "loop"],
        vec!["--mesh", sheet, "--kind", "volume"],
        vec!["--mesh", sheet, "--integrator", "leapfrog"],
        vec!["--mesh", sheet, "--threads", "0"],
        vec!["--mesh", sheet, "--advance", "0"],
        vec!["--mesh", "/nonexistent/mesh.obj"],
        vec![],
    ];
    for c in cases {
        let out = incise().arg("stress").args(&c).output().unwrap();
        assert_eq!(
            out.status.code(),
            Some(2),
            "{c:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(!out.stderr.is_empty(), "{c:?}: no message");
    }
}
