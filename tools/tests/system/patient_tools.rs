//! Scissors and loop on the bundled patient liver surface (`data/liver_cgal_surface.obj`,
//! 112k triangles, mm), through the real `incise run` binary: the cut happened, the mesh
//! is well formed and conforming after it, the mass is conserved to 1e-5 and the force a
//! user feels stays within the material's breaking force (and moves smoothly).
//!
//! The runs use `--no-dynamics` (the tissue is moved only by the tools' pushes), which
//! keeps each under a few seconds in a debug build; the pictures in `docs/img/` come
//! from the same scenes with dynamics.
//!
//! Also here: the loop detaching the polyp when its plane is tilted by 3°.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The breaking force of both liver scenes (N).
const BREAKING: f64 = 0.1;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("incise-patient-tools-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `incise run data/scenes/SCENE --path TOOL=STROKE --no-dynamics`; returns the
/// report.
fn run(scene: &str, path: &str, stroke: &Path, name: &str) -> serde_json::Value {
    run_scene(&repo().join("data/scenes").join(scene), path, stroke, name, false)
}

/// Runs `incise run SCENE --path TOOL=STROKE` (with `--no-dynamics` unless `dynamics`);
/// returns the report.
fn run_scene(scene: &Path, path: &str, stroke: &Path, name: &str, dynamics: bool) -> serde_json::Value {
    let out = out_dir(name);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_incise"));
    cmd.arg("run")
        .arg(scene)
        .arg("--path")
        .arg(format!("{path}={}", stroke.display()));
    if !dynamics {
        cmd.arg("--no-dynamics");
    }
    let st = cmd.arg("--out").arg(&out).status().unwrap();
    assert!(st.success(), "incise run {} failed: {st}", scene.display());
    assert!(out.join("liver.obj").is_file() || out.join("polyp.obj").is_file());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&out);
    v
}

/// The checks every liver run must pass; returns the primitives cut.
fn check_liver_run(v: &serde_json::Value, active_edges: u64) -> u64 {
    let o = &v["objects"][0];
    assert_eq!(o["name"], "liver");
    assert_eq!(o["triangles"].as_u64().map(|t| t > 100_000), Some(true), "{o}");
    assert_eq!(o["well_formed"], true, "{o}");
    assert_eq!(o["conforming"], true, "{o}");
    let (a, b) = (
        o["mass_before"].as_f64().unwrap(),
        o["mass_after"].as_f64().unwrap(),
    );
    assert!(((a - b) / a).abs() < 1e-5, "mass {a} -> {b}");
    let t = &v["tools"][0];
    assert_eq!(t["active_edges"], active_edges);
    let s = &t["stats"];
    // Every edge's contact force is capped at the breaking force (pushing) or equals it
    // (cutting); their average, smoothed, cannot exceed it, and moves at most 20 % of
    // the way to a new value per step.
    let (f, jump) = (
        s["max_force"].as_f64().unwrap(),
        s["max_force_jump"].as_f64().unwrap(),
    );
    assert!(f > 0.0 && f <= BREAKING * (1.0 + 1e-4), "max force {f}");
    assert!(jump <= 0.2 * 2.0 * BREAKING + 1e-6, "max force jump {jump}");
    assert!(s["cut_steps"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(v["totals"]["failed_remeshes"], 0);
    o["primitives_cut"].as_u64().unwrap()
}

#[test]
fn scissors_snip_into_the_edge_of_the_liver() {
    // The scene's stroke up to the end of the closing (t ≤ 1 s): the opening only pushes,
    // and takes a third of the run.
    let text = std::fs::read_to_string(repo().join("data/strokes/liver_scissors_edge.csv")).unwrap();
    let closing: Vec<&str> = text
        .lines()
        .take_while(|l| {
            l.split(',')
                .next()
                .and_then(|t| t.parse::<f32>().ok())
                .is_none_or(|t| t <= 1.0)
        })
        .collect();
    assert!(closing.len() > 100, "{} rows", closing.len());
    let stroke = out_dir("scissors-stroke").join("closing.csv");
    std::fs::write(&stroke, closing.join("\n") + "\n").unwrap();
    let v = run("liver_scissors.toml", "scissors", &stroke, "scissors");
    let cut = check_liver_run(&v, 2);
    assert!(cut >= 40, "the snip cut {cut} primitives");
    let s = &v["tools"][0]["stats"];
    // The blades first push the lobe's rim, then cut only while closing.
    assert!(s["push_steps"].as_u64().unwrap() > 0, "{s}");
    assert!(s["cut_steps"].as_u64().unwrap() < s["contact_steps"].as_u64().unwrap());
}

#[test]
fn a_loop_drawn_tight_round_the_right_lobes_tip_cuts_round_it() {
    let v = run(
        "liver_loop.toml",
        "loop",
        &repo().join("data/strokes/liver_loop_tip.csv"),
        "loop",
    );
    let cut = check_liver_run(&v, 20);
    // The section the loop closes on crosses about 260 triangles; most are cut.
    assert!(cut >= 150, "the loop cut {cut} primitives");
    let o = &v["objects"][0];
    eprintln!(
        "liver loop: {cut} primitives cut, {} components after",
        o["components_after"]
    );
    // The tip comes off: the slit closes round the section (the first cutting edge's two
    // t−1 pierce points, 1.4 mm apart in triangles that share no edge, are joined by a walk).
    assert_eq!(o["components_after"], 2, "{o}");
}

/// The liver loop with dynamics by semi-implicit Euler (explicit): the cascade of cuts
/// through cut-created triangles round the tip once made nodes of 4e-8 kg (mean 1.5e-4)
/// and the step diverged at step 339 ("non-finite velocity"); the re-mesh's absolute mass
/// floor (`cut::mass::MIN_NODE_MASS_FRACTION`) keeps every step finite.
#[test]
fn the_liver_loop_with_an_explicit_integrator_stays_finite_and_detaches_the_tip() {
    let dir = out_dir("liver-loop-explicit");
    let text = std::fs::read_to_string(repo().join("data/scenes/liver_loop.toml")).unwrap();
    assert!(text.contains("integrator = \"implicit_euler_cg\""));
    let mesh = repo().join("data/liver_cgal_surface.obj");
    let text = text
        .replace(
            "integrator = \"implicit_euler_cg\"",
            "integrator = \"semi_implicit_euler\"",
        )
        .replace(
            "\"../liver_cgal_surface.obj\"",
            &format!("{:?}", mesh.display().to_string()),
        );
    let scene = dir.join("liver_loop_explicit.toml");
    std::fs::write(&scene, text).unwrap();
    let v = run_scene(
        &scene,
        "loop",
        &repo().join("data/strokes/liver_loop_tip.csv"),
        "liver-loop-explicit-run",
        true,
    );
    let cut = check_liver_run(&v, 20);
    assert!(cut >= 150, "the loop cut {cut} primitives");
    assert_eq!(v["objects"][0]["components_after"], 2, "{}", v["objects"][0]);
}

/// The polyp scene with the loop's plane tilted 3° about x (the stroke of
/// `data/strokes/loop_close.csv`, orientation replaced).
#[test]
fn a_loop_tilted_by_three_degrees_still_detaches_the_polyp() {
    let text = std::fs::read_to_string(repo().join("data/strokes/loop_close.csv")).unwrap();
    let (s, c) = (1.5f64.to_radians().sin(), 1.5f64.to_radians().cos());
    let mut rows = text.lines();
    let mut out = format!("{}\n", rows.next().unwrap());
    for r in rows {
        let mut f: Vec<String> = r.split(',').map(str::to_owned).collect();
        f[4] = format!("{s:.6}");
        f[5] = "0".into();
        f[6] = "0".into();
        f[7] = format!("{c:.6}");
        out.push_str(&f.join(","));
        out.push('\n');
    }
    let stroke = out_dir("tilted-stroke").join("loop_tilted.csv");
    std::fs::write(&stroke, out).unwrap();
    let v = run("loop.toml", "loop", &stroke, "tilted");
    assert_eq!(v["objects"][0]["components_after"], 2, "{}", v["objects"][0]);
}
