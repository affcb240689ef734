//! `incise cut` end to end: a bundled sheet and stroke, the JSON report's keys and
//! values, and exit status 2 for bad input or an unsupported tool.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use crate::common::{incise, repo, scratch_file};

fn tmp(name: &str) -> PathBuf {
    scratch_file("cut", name)
}

fn report(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn cut_sheet_writes_a_report_with_every_key_and_splits_the_sheet() {
    let json = tmp("sheet.json");
    let out = tmp("sheet_cut.obj");
    let st = incise()
        .args(["cut", "--mesh"])
        .arg(repo().join("data/sheet_100mm.obj"))
        .args(["--tool", "scalpel", "--path"])
        .arg(repo().join("data/strokes/sheet_scalpel.csv"))
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .status()
        .unwrap();
    assert!(st.success());
    let v = report(&json);
    for key in [
        "primitives_cut",
        "primitives_created",
        "nodes_created",
        "skipped_cases",
        "mass_before",
        "mass_after",
        "measure_before",
        "measure_after",
        "components_before",
        "components_after",
        "min_quality",
        "stage_times_ms",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(v["components_before"], 1);
    assert_eq!(v["components_after"], 2);
    let (m0, m1) = (
        v["mass_before"].as_f64().unwrap(),
        v["mass_after"].as_f64().unwrap(),
    );
    assert!(((m1 - m0) / m0).abs() < 1e-5);
    let (a0, a1) = (
        v["measure_before"].as_f64().unwrap(),
        v["measure_after"].as_f64().unwrap(),
    );
    assert!(((a1 - a0) / a0).abs() < 1e-5);
    assert!(v["primitives_cut"].as_u64().unwrap() >= 20);
    assert!(v["min_quality"].as_f64().unwrap() > 0.0);
    // The written mesh has the original 441 vertices and the created ones.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.lines().filter(|l| l.starts_with("v ")).count() > 441);
}

#[test]
fn cut_layered_sheet_separates_into_two_pieces() {
    let json = tmp("layered.json");
    let st = incise()
        .args([
            "cut",
            "--kind",
            "layered",
            "--layer-thickness",
            "2",
            "--epsilon",
            "0.05",
            "--mesh",
        ])
        .arg(repo().join("data/sheet_100mm.obj"))
        .arg("--path")
        .arg(repo().join("data/strokes/sheet_scalpel.csv"))
        .arg("--json")
        .arg(&json)
        .status()
        .unwrap();
    assert!(st.success());
    let v = report(&json);
    assert_eq!(v["components_before"], 1);
    assert_eq!(v["components_after"], 2);
}

#[test]
fn unsupported_tool_and_bad_input_exit_with_status_2() {
    let sheet = repo().join("data/sheet_100mm.obj");
    let stroke = repo().join("data/strokes/sheet_scalpel.csv");
    let code = |args: &[&OsStr]| incise().arg("cut").args(args).status().unwrap().code();
    let (m, p, t) = (OsStr::new("--mesh"), OsStr::new("--path"), OsStr::new("--tool"));
    assert_eq!(
        code(&[
            m,
            sheet.as_os_str(),
            t,
            OsStr::new("laser"),
            p,
            stroke.as_os_str()
        ]),
        Some(2)
    );
    assert_eq!(
        code(&[m, OsStr::new("/nonexistent.obj"), p, stroke.as_os_str()]),
        Some(2)
    );
    let bad = tmp("bad.csv");
    std::fs::write(&bad, "t,x,y\n0,1,2\n").unwrap();
    assert_eq!(code(&[m, sheet.as_os_str(), p, bad.as_os_str()]), Some(2));
    let nan = tmp("nan.csv");
    std::fs::write(
        &nan,
        "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n1,NaN,0,0,0,0,0,1,0\n",
    )
    .unwrap();
    assert_eq!(code(&[m, sheet.as_os_str(), p, nan.as_os_str()]), Some(2));
}

#[test]
fn cut_liver_volume_conserves_volume_and_mass_and_flags_the_cut_in_the_vtu() {
    let json = tmp("liver_tet.json");
    let out = tmp("liver_tet_cut.vtu");
    let st = incise()
        .args(["cut", "--kind", "volume", "--blade-length", "120", "--mesh"])
        .arg(repo().join("data/liver_tet_25k.msh"))
        .arg("--path")
        .arg(repo().join("data/strokes/liver_tet_scalpel.csv"))
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .status()
        .unwrap();
    assert!(st.success());
    let v = report(&json);
    let rel = |a: &str, b: &str| {
        let (x, y) = (v[a].as_f64().unwrap(), v[b].as_f64().unwrap());
        ((y - x) / x).abs()
    };
    assert!(rel("mass_before", "mass_after") < 1e-5);
    assert!(rel("measure_before", "measure_after") < 1e-5);
    assert_eq!(v["tets_before"], 25789);
    assert!(v["tets_cut"].as_u64().unwrap() >= 100, "{v}");
    assert!(v["nodes_duplicated"].as_u64().unwrap() > 0);
    assert!(v["cut_faces"].as_u64().unwrap() > 0);
    assert_eq!(v["rejected"], 0);
    // 0.484° measured; 0.0156° before face nodes kept off sub-triangle edges.
    let dihedral = v["min_dihedral_deg"].as_f64().unwrap();
    assert!(dihedral > 0.25, "created tets min dihedral {dihedral}°");
    // Partial re-meshes by family/face points/outcome, and the cone fallbacks.
    assert!(v["cone_fallbacks"].is_u64(), "{v}");
    let outcomes = v["partial_outcomes"].as_object().expect("partial_outcomes");
    assert!(!outcomes.is_empty(), "{v}");
    let mut fell_back = 0;
    for (key, n) in outcomes {
        let parts: Vec<&str> = key.split('/').collect();
        assert_eq!(parts.len(), 3, "{key}");
        assert!(
            ["OneEdge", "TwoEdgesOnFace", "ThreeEdgePath"].contains(&parts[0]),
            "{key}"
        );
        assert!(parts[1].parse::<u8>().unwrap() <= 4, "{key}");
        assert!(
            ["Opened", "NothingToOpen", "FellBack"].contains(&parts[2]),
            "{key}"
        );
        assert!(n.as_u64().unwrap() > 0, "{key}");
        if parts[2] == "FellBack" {
            fell_back += n.as_u64().unwrap();
        }
    }
    assert!(outcomes.keys().any(|k| k.ends_with("/Opened")), "{v}");
    // Every partial fallback is a cone fallback (complete cases of coned tets may add).
    assert!(v["cone_fallbacks"].as_u64().unwrap() >= fell_back, "{v}");
    assert!(v["end_openings"].as_u64().unwrap() > 0, "{v}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("created_by_cut") && text.contains("cut_surface"));
}

#[test]
fn volume_kind_on_a_surface_mesh_exits_with_status_2() {
    let st = incise()
        .args(["cut", "--kind", "volume", "--mesh"])
        .arg(repo().join("data/sheet_100mm.obj"))
        .arg("--path")
        .arg(repo().join("data/strokes/sheet_scalpel.csv"))
        .status()
        .unwrap();
    assert_eq!(st.code(), Some(2));
}
