//! Virtual tools end to end: `incise run` with the scalpel, scissors and loop scenes and
//! two tools at once, `incise cut --tool scissors|loop`, the JSON report's keys, and a
//! scene building only what it needs (no volume structures for a surface, no uv without
//! texture, no BVH without a tool).

use std::path::{Path, PathBuf};

use crate::common::{incise, repo, scratch_file};

use incise_core::cut::CutParameters;
use incise_core::sim::Simulation;
use incise_core::sim::scene_file::load_scene;

fn tmp(name: &str) -> PathBuf {
    scratch_file("tools", name)
}

fn report(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Runs `incise run SCENE` with `paths` (`TOOL=STROKE`, strokes relative to the repo) and
/// extra arguments; returns the report.
fn run_scene(scene: &str, paths: &[&str], extra: &[&str], name: &str) -> serde_json::Value {
    let out = tmp(name);
    let mut cmd = incise();
    cmd.arg("run").arg(repo().join("data/scenes").join(scene));
    for p in paths {
        let (tool, file) = p.split_once('=').unwrap();
        cmd.arg("--path")
            .arg(format!("{tool}={}", repo().join(file).display()));
    }
    let st = cmd.arg("--out").arg(&out).args(extra).status().unwrap();
    assert!(st.success(), "incise run {scene} failed: {st}");
    for f in ["report.json", "render.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    report(&out.join("report.json"))
}

fn check_report_keys(v: &serde_json::Value) {
    for k in [
        "scene", "strokes", "steps", "dt", "dynamics", "needs", "objects", "tools", "totals",
    ] {
        assert!(v.get(k).is_some(), "report key {k} missing");
    }
    for k in [
        "name",
        "kind",
        "nodes",
        "triangles",
        "has_uv",
        "has_bvh",
        "components_before",
        "components_after",
        "mass_before",
        "mass_after",
        "well_formed",
        "conforming",
        "primitives_cut",
    ] {
        assert!(v["objects"][0].get(k).is_some(), "object key {k} missing");
    }
    for k in [
        "contact_steps",
        "cut_steps",
        "push_steps",
        "cut_hits",
        "displaced",
        "max_force",
        "max_force_jump",
    ] {
        assert!(
            v["tools"][0]["stats"].get(k).is_some(),
            "tool stats key {k} missing"
        );
    }
}

fn mass_conserved(o: &serde_json::Value) {
    let (a, b) = (
        o["mass_before"].as_f64().unwrap(),
        o["mass_after"].as_f64().unwrap(),
    );
    assert!(((a - b) / a).abs() < 1e-5, "mass {a} -> {b}");
}

#[test]
fn run_scissors_scene_snips_the_sheet_only_while_closing() {
    let v = run_scene(
        "scissors.toml",
        &["scissors=data/strokes/scissors_snip.csv"],
        &["--no-dynamics"],
        "scissors",
    );
    check_report_keys(&v);
    let o = &v["objects"][0];
    assert_eq!(o["well_formed"], true);
    assert_eq!(o["conforming"], true);
    assert!(o["primitives_cut"].as_u64().unwrap() >= 40, "{o}");
    mass_conserved(o);
    let s = &v["tools"][0]["stats"];
    assert!(s["cut_steps"].as_u64().unwrap() > 0 && s["push_steps"].as_u64().unwrap() > 0);
    assert_eq!(v["tools"][0]["active_edges"], 2);
}

#[test]
fn run_loop_scene_detaches_the_polyp() {
    let v = run_scene(
        "loop.toml",
        &["loop=data/strokes/loop_close.csv"],
        &["--no-dynamics"],
        "loop",
    );
    check_report_keys(&v);
    let o = &v["objects"][0];
    assert_eq!(o["well_formed"], true);
    assert_eq!(o["components_before"], 1);
    assert_eq!(o["components_after"], 2, "{o}");
    mass_conserved(o);
    assert_eq!(v["tools"][0]["active_edges"], 20);
}

#[test]
fn run_two_hands_cuts_with_both_tools_at_once() {
    let v = run_scene(
        "two_hands.toml",
        &[
            "left=data/strokes/left_scalpel.csv",
            "right=data/strokes/right_scalpel.csv",
        ],
        &[],
        "two_hands",
    );
    check_report_keys(&v);
    let o = &v["objects"][0];
    assert_eq!(o["well_formed"], true);
    assert_eq!(o["conforming"], true);
    assert_eq!(o["components_after"], 3, "two full cuts: {o}");
    mass_conserved(o);
    for t in v["tools"].as_array().unwrap() {
        let s = &t["stats"];
        assert!(s["cut_steps"].as_u64().unwrap() > 100, "{t}");
        // The force a user feels is bounded by the breaking force while cutting a free sheet.
        assert!(s["max_force"].as_f64().unwrap() <= 0.3 + 1e-4, "{t}");
    }
}

fn write_stroke(name: &str, rows: &[[f32; 9]]) -> PathBuf {
    let p = tmp(name);
    let mut s = String::from("t,px,py,pz,qx,qy,qz,qw,jaw\n");
    for r in rows {
        s += &r.map(|x| x.to_string()).join(",");
        s.push('\n');
    }
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn cut_accepts_scissors_and_loop() {
    // Scissors on the bundled sheet: pivot 3 mm under it, closing from 0.8 to −0.05 rad.
    let stroke = write_stroke(
        "snip.csv",
        &[
            [0.0, 20.0, 52.5, -3.0, 0.0, 0.0, 0.0, 1.0, 0.8],
            [1.0, 20.0, 52.5, -3.0, 0.0, 0.0, 0.0, 1.0, -0.05],
        ],
    );
    let json = tmp("cut_scissors.json");
    let st = incise()
        .args(["cut", "--tool", "scissors", "--blade-length", "50", "--mesh"])
        .arg(repo().join("data/sheet_100mm.obj"))
        .arg("--path")
        .arg(&stroke)
        .arg("--json")
        .arg(&json)
        .arg("--out")
        .arg(tmp("snipped.obj"))
        .status()
        .unwrap();
    assert!(st.success());
    let v = report(&json);
    assert!(v["primitives_cut"].as_u64().unwrap() >= 5, "{v}");
    assert_eq!(v["objects"][0]["well_formed"], true);
    assert!(tmp("snipped.obj").is_file());
    // A loop around a polyp written as OBJ.
    let m = incise_core::tool::polyp(50.0, 7.5, 25.0, 40);
    let obj = incise_core::mesh::SurfaceBuilder::new(m.positions, m.triangles)
        .build()
        .unwrap();
    let mesh = tmp("polyp.obj");
    incise_core::io::write_object(&mesh, &obj).unwrap();
    let stroke = write_stroke(
        "tighten.csv",
        &[
            [0.0, 0.0, 0.0, 13.05, 0.0, 0.0, 0.0, 1.0, 1.0],
            [1.5, 0.0, 0.0, 13.05, 0.0, 0.0, 0.0, 1.0, 0.0],
        ],
    );
    let json = tmp("cut_loop.json");
    let st = incise()
        .args(["cut", "--tool", "loop", "--blade-length", "15", "--mesh"])
        .arg(&mesh)
        .arg("--path")
        .arg(&stroke)
        .arg("--json")
        .arg(&json)
        .status()
        .unwrap();
    assert!(st.success());
    let v = report(&json);
    assert_eq!(v["objects"][0]["components_after"], 2, "{v}");
}

#[test]
fn run_rejects_unknown_tools_and_missing_strokes_with_status_2() {
    let scene = repo().join("data/scenes/two_hands.toml");
    let code = |args: &[String]| {
        incise()
            .arg("run")
            .arg(&scene)
            .args(args)
            .status()
            .unwrap()
            .code()
    };
    let stroke = repo().join("data/strokes/left_scalpel.csv").display().to_string();
    assert_eq!(code(&[]), Some(2));
    assert_eq!(code(&["--path".into(), format!("nobody={stroke}")]), Some(2));
    assert_eq!(code(&["--path".into(), "left=/nonexistent.csv".into()]), Some(2));
    assert_eq!(code(&["--path".into(), format!("left{stroke}")]), Some(2));
    // The reason is said once, with the file it concerns.
    let out = incise()
        .arg("run")
        .arg(&scene)
        .args(["--path", "left=/nonexistent.csv"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent.csv"), "{err}");
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
}

#[test]
fn a_surface_scene_builds_no_volume_structures_and_no_uv_without_texture() {
    let loaded = load_scene(&repo().join("data/scenes/scissors.toml")).unwrap();
    let obj = &loaded.scene.objects()[0];
    assert!(obj.tets().is_none(), "a surface has no tets");
    assert!(obj.topology().faces().is_none(), "a surface has no face table");
    assert!(obj.topology().face_tets().is_none());
    assert!(
        obj.layers().is_none(),
        "a single layer has no inter-layer springs"
    );
    assert!(
        !obj.nodes().has_uv(),
        "the generator gives uv, but the scene has no texture"
    );
    assert!(!loaded.needs.texture && !loaded.needs.haptics);
    let sim = Simulation::new(loaded, CutParameters::default()).unwrap();
    assert!(
        sim.bvh(0).is_some() && sim.cutter(0).is_some(),
        "a tool can touch it"
    );

    // The same object with `[needs] texture = true` keeps uv; with no tool, no BVH.
    let text = std::fs::read_to_string(repo().join("data/scenes/scissors.toml")).unwrap();
    let cut = text.find("[[tools]]").unwrap();
    let textured = format!("{}\n[needs]\ntexture = true\nhaptics = true\n", &text[..cut]);
    let p = tmp("textured.toml");
    std::fs::write(&p, textured).unwrap();
    let loaded = load_scene(&p).unwrap();
    assert!(loaded.scene.objects()[0].nodes().has_uv());
    assert!(loaded.needs.haptics);
    let sim = Simulation::new(loaded, CutParameters::default()).unwrap();
    assert!(sim.bvh(0).is_none() && sim.cutter(0).is_none(), "no tool, no BVH");
}

#[test]
fn a_tool_mesh_file_gives_the_scalpel_its_active_edge() {
    let scene = std::fs::read_to_string(repo().join("data/scenes/two_hands.toml")).unwrap();
    let mesh = repo().join("data/sheet_100mm.obj");
    let tool = repo().join("data/tools/scalpel_20mm.obj");
    let cut = scene.find("[[tools]]").unwrap();
    let text = format!(
        "{}[[tools]]\nname = \"left\"\nkind = \"scalpel\"\nmesh = {:?}\n",
        scene[..cut].replace("../sheet_100mm.obj", &mesh.display().to_string()),
        tool.display().to_string()
    );
    let p = tmp("tool_mesh.toml");
    std::fs::write(&p, text).unwrap();
    let out = tmp("tool_mesh");
    let st = incise()
        .arg("run")
        .arg(&p)
        .arg("--path")
        .arg(format!(
            "left={}",
            repo().join("data/strokes/left_scalpel.csv").display()
        ))
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let v = report(&out.join("report.json"));
    assert_eq!(v["objects"][0]["components_after"], 2, "{v}");
    assert_eq!(v["tools"][0]["active_edges"], 1);
}

#[test]
fn bad_tool_sections_are_input_errors() {
    let base = "[[objects]]\ngenerator = { kind = \"sheet\", nx = 4, ny = 4, width = 1.0, height = 1.0 }\n";
    for (tool, what) in [
        ("kind = \"loop\"\nedges = 2", "edges"),
        ("kind = \"scissors\"\njaw_min = 0.9\njaw_max = 0.5", "jaw_min"),
        ("kind = \"scissors\"\nmesh = \"x.obj\"", "tool mesh"),
        (
            "kind = \"scalpel\"\nallowed_angle_deg = 120.0",
            "allowed_angle_deg",
        ),
        ("kind = \"laser\"", "unknown kind"),
        ("kind = \"loop\"\nwire_stiffness = -1.0", "wire_stiffness"),
    ] {
        let p = tmp("bad_tool.toml");
        std::fs::write(&p, format!("{base}[[tools]]\n{tool}\n")).unwrap();
        let e = format!("{:#}", load_scene(&p).unwrap_err());
        assert!(e.contains(what), "{tool}: {e}");
    }
}
