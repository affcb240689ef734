//! The `incise check`, `convert` and `render` commands: exit codes (0 well formed, 1 an
//! invariant violated, 2 unreadable), outputs, and a render snapshot.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::scratch_file;

use incise_core::io::{MeshData, read_mesh, write_surface, write_volume};
use incise_core::mesh::{SurfaceMesh, VolumeMesh};
use incise_core::scene::procedural::{sheet, tet_block};
use incise_tools::render::{RenderOptions, View, read_png, render_mesh};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(name)
}

fn tmp(name: &str) -> PathBuf {
    scratch_file("cli", name)
}

fn incise(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_incise"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn check(path: &Path) -> (i32, serde_json::Value) {
    let json = tmp(&format!("{}.json", path.file_name().unwrap().to_string_lossy()));
    let (code, _, err) = incise(&["check", path.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    let v = if code == 2 {
        serde_json::Value::Null
    } else {
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap())
            .unwrap_or_else(|e| panic!("{e}: {err}"))
    };
    (code, v)
}

#[test]
fn check_reports_the_bundled_livers_closed_and_conforming() {
    let (code, v) = check(&data("liver_cgal_surface.obj"));
    assert_eq!(code, 0);
    assert_eq!(v["kind"], "surface");
    assert_eq!(v["nodes"], 56000);
    assert_eq!(v["triangles"], 111996);
    assert_eq!(v["surface_topology"]["closed"], true);
    assert_eq!(v["surface_topology"]["manifold"], true);
    assert_eq!(v["surface_topology"]["euler_characteristic"], 2);
    assert_eq!(v["components"], 1);
    assert!(
        (v["volume"].as_f64().unwrap() - 1596235.81).abs() < 1.0,
        "{}",
        v["volume"]
    );
    for name in ["liver_tet_25k.msh", "liver_tet_25k.node"] {
        let (code, v) = check(&data(name));
        assert_eq!(code, 0, "{name}");
        assert_eq!(v["kind"], "volume");
        assert_eq!(
            (v["nodes"].as_u64(), v["tets"].as_u64()),
            (Some(5337), Some(25789))
        );
        assert_eq!(v["volume_topology"]["conforming"], true);
        assert_eq!(v["volume_topology"]["boundary_faces"], 3500);
        assert_eq!(v["surface_topology"]["closed"], true);
        assert_eq!(v["inverted"], 0);
        // As measured by the data's provenance (Gmsh gamma agrees).
        let rr = v["quality"]["radius_ratio"]["min"].as_f64().unwrap();
        assert!((rr - 0.1236).abs() < 1e-4, "{rr}");
        let d = &v["quality"]["dihedral_deg"];
        assert!(
            (d["min"].as_f64().unwrap() - 9.14).abs() < 0.01
                && (d["max"].as_f64().unwrap() - 155.45).abs() < 0.01
        );
        assert!((v["volume"].as_f64().unwrap() - 1589213.6).abs() < 1.0);
    }
}

#[test]
fn check_exit_codes_follow_the_invariants() {
    // An open sheet: valid, reported open.
    let p = tmp("sheet.obj");
    write_surface(&p, &sheet(4, 4, 1.0, 1.0)).unwrap();
    let (code, v) = check(&p);
    assert_eq!(code, 0);
    assert_eq!(v["surface_topology"]["closed"], false);
    assert_eq!(v["well_formed"], true);
    // A non-manifold edge: three triangles on edge 0-1.
    let fan = SurfaceMesh {
        positions: vec![
            glam::Vec3::ZERO,
            glam::Vec3::X,
            glam::Vec3::Y,
            glam::Vec3::Z,
            glam::Vec3::new(0.5, -1.0, 0.3),
        ],
        triangles: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
        uv: None,
    };
    let p = tmp("fan.obj");
    write_surface(&p, &fan).unwrap();
    let (code, v) = check(&p);
    assert_eq!(code, 1);
    assert_eq!(v["surface_topology"]["non_manifold_edges"], 1);
    // Inconsistent winding: two triangles traverse edge 0-1 the same way.
    let flip = SurfaceMesh {
        triangles: vec![[0, 1, 2], [0, 1, 3]],
        ..fan.clone()
    };
    let p = tmp("flip.obj");
    write_surface(&p, &flip).unwrap();
    let (code, v) = check(&p);
    assert_eq!(code, 1);
    assert_eq!(v["surface_topology"]["inconsistent_edges"], 1);
    // A degenerate triangle.
    let flat = SurfaceMesh {
        positions: vec![glam::Vec3::ZERO, glam::Vec3::X, 2.0 * glam::Vec3::X],
        triangles: vec![[0, 1, 2]],
        uv: None,
    };
    let p = tmp("flat.stl");
    write_surface(&p, &flat).unwrap();
    assert_eq!(check(&p).0, 1);
    // An inverted tet.
    let mut block = tet_block(2, 1.0);
    block.tets[3].swap(0, 1);
    let p = tmp("inverted.msh");
    write_volume(&p, &block).unwrap();
    let (code, v) = check(&p);
    assert_eq!(code, 1);
    assert_eq!(v["inverted"], 1);
    // A tet that repeats a node.
    let mut block = tet_block(1, 1.0);
    let n = block.positions.len() as u32;
    block.positions.push(glam::Vec3::new(2.0, 0.0, 0.0));
    block.tets.push([0, 1, n, 1]);
    let p = tmp("repeated.vtu");
    write_volume(&p, &block).unwrap();
    let (code, v) = check(&p);
    assert_eq!(code, 1);
    assert_eq!(v["repeated_node_elements"], 1);
    // Not conforming: a third tet on one face.
    let three = VolumeMesh {
        positions: vec![
            glam::Vec3::ZERO,
            glam::Vec3::X,
            glam::Vec3::Y,
            glam::Vec3::Z,
            -glam::Vec3::Z,
            glam::Vec3::new(0.2, 0.2, 0.5),
        ],
        tets: vec![[0, 1, 2, 3], [0, 2, 1, 4], [0, 1, 2, 5]],
    };
    let p = tmp("three.node");
    write_volume(&p, &three).unwrap();
    let (code, v) = check(&p);
    assert_eq!(code, 1);
    assert_eq!(v["volume_topology"]["conforming"], false);
    assert_eq!(v["volume_topology"]["overshared_faces"], 1);
    // Not conforming: a hanging node. Tet 0 sits on face (0, 1, 2); below it two tets
    // split that face at node 5, the midpoint of edge 0-1.
    let mut hanging = VolumeMesh {
        positions: vec![
            glam::Vec3::ZERO,
            glam::Vec3::X,
            glam::Vec3::Y,
            glam::Vec3::Z,
            -glam::Vec3::Z,
            glam::Vec3::new(0.5, 0.0, 0.0),
        ],
        tets: vec![[0, 1, 2, 3], [0, 2, 5, 4], [5, 2, 1, 4]],
    };
    for t in &mut hanging.tets {
        let q = t.map(|i| hanging.positions[i as usize]);
        if (q[1] - q[0]).cross(q[2] - q[0]).dot(q[3] - q[0]) < 0.0 {
            t.swap(0, 1);
        }
    }
    let p = tmp("hanging.msh");
    write_volume(&p, &hanging).unwrap();
    let (code, v) = check(&p);
    assert_eq!(code, 1);
    assert_eq!(v["volume_topology"]["conforming"], false);
    assert_eq!(v["inverted"], 0);
    // Unreadable: exit 2.
    let p = tmp("garbage.obj");
    std::fs::write(&p, [0xffu8, 0xfe, 0x00, 0x13]).unwrap();
    assert_eq!(check(&p).0, 2);
    let (code, _, err) = incise(&["check", "/nonexistent/mesh.msh"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/mesh.msh"), "{err}");
    let (code, _, _) = incise(&["check", p.with_extension("xyz").to_str().unwrap()]);
    assert_eq!(code, 2);
}

#[test]
fn check_json_to_stdout_is_one_object_with_the_documented_keys() {
    let (code, out, _) = incise(&[
        "check",
        data("liver_tet_25k.msh").to_str().unwrap(),
        "--json",
        "-",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "file",
        "format",
        "kind",
        "nodes",
        "triangles",
        "tets",
        "unreferenced_nodes",
        "bounds",
        "components",
        "surface_topology",
        "volume_topology",
        "area",
        "volume",
        "quality",
        "inverted",
        "degenerate",
        "repeated_node_elements",
        "well_formed",
        "problems",
        "notes",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
}

#[test]
fn convert_round_trips_the_liver_through_every_volume_format() {
    let src = data("liver_tet_25k.msh");
    let MeshData::Volume(orig) = read_mesh(&src).unwrap() else {
        panic!()
    };
    for ext in ["vtu", "vtk", "node", "msh"] {
        let out = tmp(&format!("liver.{ext}"));
        let (code, stdout, err) = incise(&["convert", src.to_str().unwrap(), out.to_str().unwrap()]);
        assert_eq!(code, 0, "{ext}: {err}");
        assert!(stdout.contains("25789 tets"), "{stdout}");
        let MeshData::Volume(v) = read_mesh(&out).unwrap() else {
            panic!()
        };
        assert_eq!(
            (v.positions == orig.positions, v.tets == orig.tets),
            (true, true),
            "{ext}"
        );
    }
    let out = tmp("liver_bin.msh");
    assert_eq!(
        incise(&[
            "convert",
            src.to_str().unwrap(),
            out.to_str().unwrap(),
            "--binary"
        ])
        .0,
        0
    );
    let MeshData::Volume(v) = read_mesh(&out).unwrap() else {
        panic!()
    };
    assert_eq!(v.tets, orig.tets);
    // A volume to OBJ: its boundary surface, closed.
    let out = tmp("liver_boundary.obj");
    assert_eq!(
        incise(&["convert", src.to_str().unwrap(), out.to_str().unwrap()]).0,
        0
    );
    let (code, v) = check(&out);
    assert_eq!(code, 0);
    assert_eq!(
        (v["triangles"].as_u64(), v["surface_topology"]["closed"].as_bool()),
        (Some(3500), Some(true))
    );
    // Bad input or an unwritable target: exit 2.
    assert_eq!(
        incise(&["convert", "/nonexistent.obj", out.to_str().unwrap()]).0,
        2
    );
    assert_eq!(
        incise(&[
            "convert",
            src.to_str().unwrap(),
            tmp("x.unknown").to_str().unwrap()
        ])
        .0,
        2
    );
    let surf = data("liver_cgal_surface.obj");
    assert_eq!(
        incise(&["convert", surf.to_str().unwrap(), tmp("s.node").to_str().unwrap()]).0,
        2
    );
}

#[test]
fn render_writes_a_png_and_rejects_bad_input() {
    let out = tmp("liver.png");
    let (code, _, err) = incise(&[
        "render",
        data("liver_tet_25k.msh").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--view",
        "front",
        "--size",
        "120x90",
    ]);
    assert_eq!(code, 0, "{err}");
    let img = read_png(&out).unwrap();
    assert_eq!((img.width, img.height), (120, 90));
    let bg = img.get(0, 0);
    assert!(
        img.pixels.iter().filter(|p| **p != bg).count() > 120 * 90 / 5,
        "the liver covers the picture"
    );
    assert_eq!(
        incise(&["render", "/nonexistent.obj", "--out", out.to_str().unwrap()]).0,
        2
    );
    assert_eq!(
        incise(&[
            "render",
            data("liver_tet_25k.msh").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--size",
            "0x5"
        ])
        .0,
        2
    );
}

fn mean_abs_diff(a: &incise_tools::render::RgbImage, b: &incise_tools::render::RgbImage) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let s: u64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] as i32 - q[k] as i32).unsigned_abs() as u64))
        .sum();
    s as f64 / (3 * a.pixels.len()) as f64
}

#[test]
fn render_matches_the_stored_snapshot() {
    let mesh = read_mesh(&data("liver_tet_25k.msh")).unwrap();
    let opts = RenderOptions {
        view: View::Iso,
        width: 160,
        height: 120,
        ..RenderOptions::default()
    };
    let img = render_mesh(&mesh, &[], &[], &opts);
    let again = render_mesh(&mesh, &[], &[], &opts);
    assert_eq!(img, again, "deterministic");
    let snap = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/liver_tet_25k_iso_160x120.png");
    if std::env::var_os("INCISE_UPDATE_SNAPSHOTS").is_some() {
        incise_tools::render::write_png(&snap, &img).unwrap();
    }
    let stored = read_png(&snap).unwrap();
    let d = mean_abs_diff(&img, &stored);
    assert!(d < 1.0, "mean absolute difference {d} from {}", snap.display());
    // The comparison is not vacuous: another view differs by far more.
    let side = render_mesh(
        &mesh,
        &[],
        &[],
        &RenderOptions {
            view: View::Side,
            ..opts
        },
    );
    assert!(mean_abs_diff(&side, &stored) > 5.0);
}

#[test]
fn large_liver_reads_checks_and_round_trips_when_opted_in() {
    let Some(dir) = std::env::var_os("INCISE_LARGE_MESHES") else {
        println!("skipped: set INCISE_LARGE_MESHES=/path/to/shared/data to run on liver_tet_500k");
        return;
    };
    let dir = PathBuf::from(dir);
    for name in ["liver_tet_500k.msh", "liver_tet_500k.node"] {
        let (code, v) = check(&dir.join(name));
        assert_eq!(code, 0, "{name}");
        assert_eq!(
            (v["nodes"].as_u64(), v["tets"].as_u64()),
            (Some(81467), Some(445677))
        );
        assert_eq!(v["volume_topology"]["conforming"], true);
        assert_eq!(v["volume_topology"]["boundary_faces"], 19828);
    }
    let MeshData::Volume(orig) = read_mesh(&dir.join("liver_tet_500k.msh")).unwrap() else {
        panic!()
    };
    for ext in ["vtu", "vtk", "node", "msh"] {
        let out = tmp(&format!("big.{ext}"));
        write_volume(&out, &orig).unwrap();
        let MeshData::Volume(v) = read_mesh(&out).unwrap() else {
            panic!()
        };
        assert_eq!(
            (v.positions == orig.positions, v.tets == orig.tets),
            (true, true),
            "{ext}"
        );
    }
}

#[test]
fn highlighted_cut_faces_get_the_second_colour_only_when_asked() {
    use incise_core::mesh::{ElementFlags, VolumeBuilder};
    use incise_tools::render::render_object;
    let MeshData::Volume(v) = read_mesh(&data("liver_tet_25k.msh")).unwrap() else {
        panic!()
    };
    let mut obj = VolumeBuilder::new(v.positions, v.tets).build().unwrap();
    // Flag (by hand, no cut) the tets whose centroid lies in a slab, and their faces.
    let p = obj.nodes().positions().to_vec();
    let slab = |t: [u32; 4]| {
        let c = t.iter().map(|&i| p[i as usize]).sum::<glam::Vec3>() / 4.0;
        (120.0..140.0).contains(&c.x)
    };
    let flagged: Vec<usize> = obj
        .tets()
        .unwrap()
        .iter()
        .filter(|(_, t)| slab(*t))
        .map(|(i, _)| i)
        .collect();
    assert!(!flagged.is_empty());
    {
        let parts = obj.parts_mut();
        let tets = parts.tets.unwrap();
        for &i in &flagged {
            tets.set_flags(i, ElementFlags::CUT_CREATED);
        }
    }
    let opts = RenderOptions {
        width: 200,
        height: 150,
        highlight_cut: true,
        ..RenderOptions::default()
    };
    let is_cut_colour = |c: [u8; 3]| c[1] as i32 > c[2] as i32 + 60 && c[0] as i32 > c[2] as i32 + 60; // yellow
    let on = render_object(&obj, &opts);
    let off = render_object(
        &obj,
        &RenderOptions {
            highlight_cut: false,
            ..opts
        },
    );
    let n_on = on.pixels.iter().filter(|c| is_cut_colour(**c)).count();
    let n_off = off.pixels.iter().filter(|c| is_cut_colour(**c)).count();
    assert!(n_on > 200 && n_off == 0, "{n_on} {n_off}");
    // The same through a VTU file and the CLI.
    let vtu = tmp("flagged.vtu");
    incise_core::io::write_object(&vtu, &obj).unwrap();
    let png = tmp("flagged.png");
    let (code, _, err) = incise(&[
        "render",
        vtu.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
        "--size",
        "200x150",
        "--highlight-cut",
    ]);
    assert_eq!(code, 0, "{err}");
    let img = read_png(&png).unwrap();
    assert_eq!(img, on, "file and object renders agree");
    if std::env::var_os("INCISE_UPDATE_DOC_IMAGES").is_some() {
        let big = render_object(
            &obj,
            &RenderOptions {
                width: 800,
                height: 600,
                ..opts
            },
        );
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/images/liver_tet_25k_flagged_slab.png");
        incise_tools::render::write_png(&out, &big).unwrap();
    }
}
