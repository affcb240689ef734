//! `incise cut --kind volume --tool scissors|loop`: multi-edge tools on a tetrahedral
//! volume written to a mesh file (a generated slab and bar), end to end through the
//! binary: tets are cut, the result is well formed (`incise check` on the written mesh)
//! and mass and rest volume are conserved.

use std::path::{Path, PathBuf};

use glam::Vec3;
use incise_core::scene::procedural::tet_box;

use crate::common::{incise, json, scratch_file};

fn tmp(name: &str) -> PathBuf {
    scratch_file("volume_tools", name)
}

/// Writes a `t,px,py,pz,qx,qy,qz,qw,jaw` stroke.
fn write_stroke(name: &str, rows: &[[f32; 9]]) -> PathBuf {
    let mut s = String::from("t,px,py,pz,qx,qy,qz,qw,jaw\n");
    for r in rows {
        let cols: Vec<String> = r.iter().map(|v| v.to_string()).collect();
        s.push_str(&cols.join(","));
        s.push('\n');
    }
    let p = tmp(name);
    std::fs::write(&p, s).unwrap();
    p
}

/// A box of tets written as `.msh`.
fn write_box(name: &str, n: [usize; 3], extent: Vec3) -> PathBuf {
    let m = tet_box(n[0], n[1], n[2], extent);
    let p = tmp(name);
    incise_core::io::write_volume(&p, &m).unwrap();
    p
}

/// Runs `incise cut --kind volume` with `tool`, writes the cut mesh as VTU, checks it
/// with `incise check`; returns the JSON report.
fn cut(tool: &str, mesh: &Path, stroke: &Path, blade: &str, tag: &str) -> serde_json::Value {
    let (report, out) = (tmp(&format!("{tag}.json")), tmp(&format!("{tag}.vtu")));
    let st = incise()
        .args([
            "cut",
            "--kind",
            "volume",
            "--tool",
            tool,
            "--blade-length",
            blade,
            "--mesh",
        ])
        .arg(mesh)
        .arg("--path")
        .arg(stroke)
        .arg("--json")
        .arg(&report)
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success(), "incise cut --tool {tool}: {st}");
    let check = incise().arg("check").arg(&out).status().unwrap();
    assert!(check.success(), "incise check {}: {check}", out.display());
    let v = json(&report);
    let o = &v["objects"][0];
    assert_eq!(o["kind"], "volume", "{v}");
    assert_eq!(o["well_formed"], true, "{v}");
    assert_eq!(o["conforming"], true, "{v}");
    let rel = |a: &str, b: &str| {
        let (x, y) = (o[a].as_f64().unwrap(), o[b].as_f64().unwrap());
        ((y - x) / x).abs()
    };
    assert!(rel("mass_before", "mass_after") < 1e-5, "{v}");
    assert!(rel("measure_before", "measure_after") < 1e-5, "{v}");
    v
}

#[test]
fn scissors_closing_on_a_slab_cut_its_tets() {
    // A 1 × 1 × 0.1 slab; the pivot 0.3 before its x = 0 edge and just under it, the
    // blades (length 1, along +x) open 0.8 rad so the slab lies between them, then
    // closing to −0.05 rad: the upper blade cuts down through the slab, the lower one
    // closes under it (without dynamics, a lower blade pressed up through the slab
    // would flatten the tets it pushes).
    let mesh = write_box("slab.msh", [10, 10, 2], Vec3::new(1.0, 1.0, 0.1));
    let stroke = write_stroke(
        "snip.csv",
        &[
            [0.0, -0.3, 0.53, -0.02, 0.0, 0.0, 0.0, 1.0, 0.8],
            [1.0, -0.3, 0.53, -0.02, 0.0, 0.0, 0.0, 1.0, -0.05],
        ],
    );
    let v = cut("scissors", &mesh, &stroke, "1.0", "snip");
    let cut = v["primitives_cut"].as_u64().unwrap();
    assert!(cut >= 10, "{v}");
    assert!(v["tools"][0]["stats"]["cut_steps"].as_u64().unwrap() > 0, "{v}");
}

#[test]
fn a_loop_tightened_round_a_bar_cuts_it_through() {
    // A 0.3 × 0.3 × 1 bar along z; the loop (radius 0.4, in the xy-plane) round its
    // middle, tightened from open to shut.
    let mesh = write_box("bar.msh", [3, 3, 10], Vec3::new(0.3, 0.3, 1.0));
    let stroke = write_stroke(
        "tighten.csv",
        &[
            [0.0, 0.15, 0.15, 0.53, 0.0, 0.0, 0.0, 1.0, 1.0],
            [1.5, 0.15, 0.15, 0.53, 0.0, 0.0, 0.0, 1.0, 0.0],
        ],
    );
    let v = cut("loop", &mesh, &stroke, "0.4", "loop");
    assert!(v["primitives_cut"].as_u64().unwrap() >= 9, "{v}");
    assert_eq!(v["objects"][0]["components_after"], 2, "{v}");
}

#[test]
fn a_surface_mesh_with_kind_volume_and_scissors_exits_with_status_2() {
    let sheet = crate::common::repo().join("data/sheet_100mm.obj");
    let stroke = write_stroke(
        "any.csv",
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.8],
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        ],
    );
    for (kind, mesh) in [
        ("volume", sheet),
        ("surface", write_box("cube.msh", [2, 2, 2], Vec3::ONE)),
    ] {
        let st = incise()
            .args(["cut", "--kind", kind, "--tool", "scissors", "--mesh"])
            .arg(&mesh)
            .arg("--path")
            .arg(&stroke)
            .status()
            .unwrap();
        assert_eq!(st.code(), Some(2), "--kind {kind} on {}", mesh.display());
    }
}
