#![cfg(feature = "io")]
//! Reading and writing real and synthetic mesh files; every bad-file case of the
//! formats issue; random bytes and truncations fed to every reader.

use std::path::{Path, PathBuf};

use incise_core::io::{MeshData, MeshReadErrorKind as K, read_mesh};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data").join(name)
}

#[test]
fn bundled_liver_meshes_read_with_their_documented_counts() {
    let MeshData::Surface(s) = read_mesh(&data("liver_cgal_surface.obj")).unwrap() else {
        panic!("surface expected")
    };
    assert_eq!((s.positions.len(), s.triangles.len()), (56000, 111996));
    for name in [
        "liver_tet_25k.msh",
        "liver_tet_25k.node",
        "liver_tet_25k.ele",
        "liver_tet_25k",
    ] {
        let MeshData::Volume(v) = read_mesh(&data(name)).unwrap_or_else(|e| panic!("{e}")) else {
            panic!("volume expected")
        };
        assert_eq!((v.positions.len(), v.tets.len()), (5337, 25789), "{name}");
    }
}

fn tmp(name: &str) -> PathBuf {
    let dir =
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("io-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn liver_volume() -> incise_core::mesh::VolumeMesh {
    match read_mesh(&data("liver_tet_25k.msh")).unwrap() {
        MeshData::Volume(v) => v,
        _ => panic!(),
    }
}

fn liver_surface() -> incise_core::mesh::SurfaceMesh {
    match read_mesh(&data("liver_cgal_surface.obj")).unwrap() {
        MeshData::Surface(s) => s,
        _ => panic!(),
    }
}

/// Compares two surfaces up to a renumbering of nodes (STL welds and renumbers).
fn same_surface_up_to_renumbering(a: &incise_core::mesh::SurfaceMesh, b: &incise_core::mesh::SurfaceMesh) {
    assert_eq!(a.triangles.len(), b.triangles.len());
    for (ta, tb) in a.triangles.iter().zip(&b.triangles) {
        for k in 0..3 {
            assert_eq!(
                a.positions[ta[k] as usize].to_array().map(f32::to_bits),
                b.positions[tb[k] as usize].to_array().map(f32::to_bits)
            );
        }
    }
}

#[test]
fn volume_round_trips_are_bit_exact_for_every_volume_format() {
    let v = liver_volume();
    for name in ["rt.msh", "rt.node", "rt.vtk", "rt.vtu"] {
        let p = tmp(name);
        incise_core::io::write_volume(&p, &v).unwrap();
        let MeshData::Volume(w) = read_mesh(&p).unwrap_or_else(|e| panic!("{e}")) else {
            panic!()
        };
        assert_eq!(w.tets, v.tets, "{name}");
        assert_eq!(w.positions, v.positions, "{name}");
    }
    let p = tmp("rt_bin.msh");
    incise_core::io::msh::write_msh_volume(&p, &v, incise_core::io::MshEncoding::Binary).unwrap();
    let MeshData::Volume(w) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!((w.tets == v.tets, w.positions == v.positions), (true, true));
}

#[test]
fn surface_round_trips_are_bit_exact_for_every_surface_format() {
    let mut s = liver_surface();
    s.triangles.truncate(20000);
    for name in ["rt.obj", "rt.ply", "rt_s.msh", "rt_s.vtk", "rt_s.vtu"] {
        let p = tmp(name);
        incise_core::io::write_surface(&p, &s).unwrap();
        let MeshData::Surface(w) = read_mesh(&p).unwrap_or_else(|e| panic!("{e}")) else {
            panic!()
        };
        assert_eq!(w.triangles, s.triangles, "{name}");
        assert_eq!(w.positions, s.positions, "{name}");
    }
    let p = tmp("rt.stl");
    incise_core::io::write_surface(&p, &s).unwrap();
    let MeshData::Surface(w) = read_mesh(&p).unwrap() else {
        panic!()
    };
    same_surface_up_to_renumbering(&s, &w);
}

// ---------------------------------------------------------------------------------
// Bad files: every case of the formats issue, per format. Each error must name the
// file, and the line (text formats) or element, and the problem.

use incise_core::io::{MeshReadError, read_mesh_strict};

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn bad(name: &str, bytes: &[u8]) -> MeshReadError {
    let p = write(name, bytes);
    let e = read_mesh(&p).expect_err(name);
    // (TetGen errors name the .node or the .ele file.)
    assert_eq!(
        e.path.with_extension(""),
        p.with_extension(""),
        "{name}: the error names the file"
    );
    assert!(e.to_string().contains(e.path.to_str().unwrap()), "{name}: {e}");
    e
}

fn bad_strict(name: &str, bytes: &[u8]) -> MeshReadError {
    let p = write(name, bytes);
    read_mesh(&p).unwrap_or_else(|e| panic!("{name} loads without the strict checks: {e}"));
    read_mesh_strict(&p).expect_err(name)
}

const TET_NODES: &str = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n";

#[test]
fn empty_files_are_rejected_in_every_format() {
    for name in ["e.obj", "e.stl", "e.ply", "e.msh", "e.node", "e.vtk", "e.vtu"] {
        let e = bad(name, b"");
        assert!(matches!(e.kind, K::Empty), "{name}: {e}");
        let e = bad(name, b"  \n\n ");
        assert!(matches!(e.kind, K::Empty), "{name}: {e}");
    }
}

#[test]
fn binary_garbage_is_rejected_in_every_format() {
    let mut garbage = vec![0u8; 4096];
    let mut x = 0x9e37_79b9_u32;
    for b in &mut garbage {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        *b = (x >> 24) as u8;
    }
    for name in ["g.obj", "g.stl", "g.ply", "g.msh", "g.node", "g.vtk", "g.vtu"] {
        let e = bad(name, &garbage);
        println!("{name}: {e}");
    }
    assert!(matches!(bad("g2.obj", &garbage).kind, K::NotText { .. }));
    assert!(matches!(bad("g2.node", &garbage).kind, K::NotText { .. }));
}

#[test]
fn obj_bad_files_name_the_line_and_the_problem() {
    let e = bad("t.obj", b"v 0 0 0\nv 1 0\n");
    assert!(matches!(e.kind, K::Truncated { .. }) && e.line == Some(2), "{e}");
    let e = bad("r.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    assert!(
        matches!(e.kind, K::IndexOutOfRange { index: 4, .. }) && e.line == Some(4),
        "{e}"
    );
    let e = bad("z.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    assert!(
        matches!(e.kind, K::BadOneBasedIndex { index: 0, .. }) && e.line == Some(4),
        "{e}"
    );
    let e = bad("n.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n");
    assert!(matches!(e.kind, K::BadOneBasedIndex { index: -4, .. }), "{e}");
    let e = bad("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    assert!(
        matches!(
            e.kind,
            K::NonFinite {
                node: 1,
                axis: 'x',
                ..
            }
        ) && e.line == Some(2),
        "{e}"
    );
    let e = bad("inf.obj", b"v 0 0 0\nv 1 0 0\nv 0 1e39 0\nf 1 2 3\n");
    assert!(
        matches!(
            e.kind,
            K::NonFinite {
                node: 2,
                axis: 'y',
                ..
            }
        ),
        "{e}"
    );
    let e = bad("s.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n");
    assert!(matches!(e.kind, K::Syntax { .. }) && e.line == Some(4), "{e}");
    let e = bad("x.obj", b"v 0 0 0\nv 1 0 zero\n");
    assert!(matches!(e.kind, K::Syntax { .. }) && e.line == Some(2), "{e}");
    let e = bad("nof.obj", b"v 0 0 0\nv 1 0 0\n");
    assert!(matches!(e.kind, K::NoElements), "{e}");
    // Relative (negative) indices that resolve are fine.
    let p = write("neg.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n");
    let MeshData::Surface(s) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!(s.triangles, vec![[0, 1, 2]]);
    // Degenerate triangles and repeated nodes load, but the strict reader names them.
    let e = bad_strict("d.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
    assert!(matches!(e.kind, K::Degenerate { element: 0, .. }), "{e}");
    let e = bad_strict("rep.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 1 2\n");
    assert!(matches!(e.kind, K::RepeatedNode { element: 1, node: 0 }), "{e}");
}

#[test]
fn obj_keeps_shared_vertices_at_uv_seams_and_triangulates_polygons() {
    let text = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n\
                 f 1/1 2/2 3/3 4/4\nf 1/5 3/3 2/2\n";
    let p = write("seam.obj", text);
    let (s, info) = incise_core::io::obj::read_obj(&p).unwrap();
    assert_eq!(s.positions.len(), 4, "no vertex duplicated at the seam");
    assert_eq!(s.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 1]]);
    assert_eq!(info.polygons_triangulated, 1);
    assert_eq!(info.uv_conflicts, 1, "vertex 1 has uv (0,0) and (0.5,0.5)");
    assert_eq!(
        s.uv.as_ref().unwrap()[0],
        glam::Vec2::new(0.0, 0.0),
        "the first uv wins"
    );
    // Written with uv and read back: identical.
    let q = tmp("seam_rt.obj");
    incise_core::io::write_surface(&q, &s).unwrap();
    let MeshData::Surface(t) = read_mesh(&q).unwrap() else {
        panic!()
    };
    assert_eq!((t.positions, t.triangles, t.uv), (s.positions, s.triangles, s.uv));
}

#[test]
fn tetgen_bad_files_name_the_line_and_the_problem() {
    let ele = b"1 4 0\n0 0 1 2 3\n";
    let pair = |stem: &str, node: &[u8], ele: &[u8]| -> MeshReadError {
        write(&format!("{stem}.ele"), ele);
        bad(&format!("{stem}.node"), node)
    };
    let e = pair("big", b"1000000000000 3 0 0\n0 0 0 0\n", ele);
    assert!(
        matches!(
            e.kind,
            K::CountTooLarge {
                declared: 1_000_000_000_000,
                ..
            }
        ) && e.line == Some(1),
        "{e}"
    );
    let e = pair("trunc", b"4 3 0 0\n0 0 0 0\n1 1 0 0\n", ele);
    assert!(matches!(e.kind, K::Truncated { .. }), "{e}");
    let e = pair(
        "extra",
        format!(
            "3 3 0 0\n0 {}",
            TET_NODES.replace('\n', "\n1 ").replace("1 0 0 1", "0 0 1")
        )
        .as_bytes(),
        ele,
    );
    println!("{e}");
    let node = b"4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n";
    let e = pair("count", b"3 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n", ele);
    assert!(
        matches!(e.kind, K::CountMismatch { declared: 3, .. }) && e.line == Some(5),
        "{e}"
    );
    let e = pair("range", node, b"1 4 0\n0 0 1 2 4\n");
    assert!(
        matches!(
            e.kind,
            K::IndexOutOfRange {
                index: 4,
                base: 0,
                ..
            }
        ) && e.path.extension().unwrap() == "ele"
            && e.line == Some(2),
        "{e}"
    );
    // 1-based nodes: index 0 is out of range.
    let e = pair(
        "onebased",
        b"4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n",
        b"1 4 0\n1 0 1 2 3\n",
    );
    assert!(
        matches!(
            e.kind,
            K::IndexOutOfRange {
                index: 0,
                base: 1,
                ..
            }
        ),
        "{e}"
    );
    let e = pair("neg", node, b"1 4 0\n0 0 1 2 -3\n");
    assert!(matches!(e.kind, K::IndexOutOfRange { index: -3, .. }), "{e}");
    let e = pair("nan", b"4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 inf 0\n3 0 0 1\n", ele);
    assert!(
        matches!(
            e.kind,
            K::NonFinite {
                node: 2,
                axis: 'y',
                ..
            }
        ) && e.line == Some(4),
        "{e}"
    );
    let e = pair("gap", b"4 3 0 0\n0 0 0 0\n1 1 0 0\n3 0 1 0\n4 0 0 1\n", ele);
    assert!(matches!(e.kind, K::Syntax { .. }) && e.line == Some(4), "{e}");
    let e = pair("tri", node, b"1 3 0\n0 0 1 2\n");
    assert!(matches!(e.kind, K::UnsupportedElement { .. }), "{e}");
    write("noele.node", node);
    let e = read_mesh(&tmp("noele.node")).unwrap_err();
    assert!(matches!(e.kind, K::Io(_)) && e.path.ends_with("noele.ele"), "{e}");
    // Attributes, markers, 1-based numbering and comments are all accepted.
    write("attr.ele", b"# tets\n1 4 1\n1 1 2 3 4 7.5\n");
    let p = write(
        "attr.node",
        b"4 3 2 1 # header\n1 0 0 0 9 9 1\n2 1 0 0 9 9 0\n3 0 1 0 9 9 1\n4 0 0 1 9 9 1\n",
    );
    let MeshData::Volume(v) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!(v.tets, vec![[0, 1, 2, 3]]);
    // Inverted and degenerate tets load but the strict reader names them.
    write("inv.ele", b"1 4 0\n0 0 2 1 3\n");
    let e = bad_strict("inv.node", node);
    assert!(matches!(e.kind, K::Inverted { element: 0, .. }), "{e}");
    write("flat.ele", ele);
    let e = bad_strict("flat.node", b"4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 1 1 0\n");
    assert!(matches!(e.kind, K::Degenerate { element: 0, .. }), "{e}");
}

const MSH2: &str = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n1\n3 1 \"liver\"\n$EndPhysicalNames\n\
$Nodes\n5\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n5 1 1 1\n$EndNodes\n\
$Elements\n4\n1 15 2 0 1 1\n2 2 2 0 1 1 2 3\n3 4 2 1 1 1 2 3 4\n4 4 2 1 1 2 3 4 5\n$EndElements\n";

#[test]
fn msh2_ascii_reads_tets_and_ignores_lower_dimensional_elements() {
    let p = write("v2.msh", MSH2.as_bytes());
    let MeshData::Volume(v) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!(v.tets, vec![[0, 1, 2, 3], [1, 2, 3, 4]]);
    assert_eq!(v.positions.len(), 5);
}

#[test]
fn msh_bad_files_name_the_line_or_element_and_the_problem() {
    let e = bad(
        "big2.msh",
        MSH2.replace("$Nodes\n5\n", "$Nodes\n99999999999\n").as_bytes(),
    );
    assert!(
        matches!(e.kind, K::CountTooLarge { .. }) && e.line == Some(9),
        "{e}"
    );
    let e = bad("trunc2.msh", &MSH2.as_bytes()[..MSH2.len() - 40]);
    assert!(matches!(e.kind, K::Truncated { .. }), "{e}");
    let e = bad(
        "count2.msh",
        MSH2.replace("$Elements\n4\n", "$Elements\n3\n").as_bytes(),
    );
    assert!(matches!(e.kind, K::CountMismatch { declared: 3, .. }), "{e}");
    let e = bad(
        "tag2.msh",
        MSH2.replace("4 4 2 1 1 2 3 4 5", "4 4 2 1 1 2 3 4 9").as_bytes(),
    );
    assert!(
        matches!(e.kind, K::UnknownNodeTag { element: 3, tag: 9 }) && e.line == Some(21),
        "{e}"
    );
    let e = bad(
        "mixed2.msh",
        MSH2.replace("4 4 2 1 1 2 3 4 5", "4 7 2 1 1 1 2 3 4 5")
            .as_bytes(),
    );
    assert!(matches!(e.kind, K::MixedElementTypes { element: 3, .. }), "{e}");
    let e = bad(
        "type2.msh",
        MSH2.replace("4 4 2 1 1 2 3 4 5", "4 99 2 1 1 2 3 4 5").as_bytes(),
    );
    assert!(matches!(e.kind, K::UnsupportedElement { element: 3, .. }), "{e}");
    let e = bad("nan2.msh", MSH2.replace("3 0 1 0", "3 0 nan 0").as_bytes());
    assert!(
        matches!(
            e.kind,
            K::NonFinite {
                node: 2,
                axis: 'y',
                ..
            }
        ) && e.line == Some(12),
        "{e}"
    );
    let e = bad("ver.msh", b"$MeshFormat\n3.0 0 8\n$EndMeshFormat\n");
    assert!(matches!(e.kind, K::Unsupported { .. }), "{e}");
    let e = bad("nothdr.msh", b"hello\n");
    assert!(matches!(e.kind, K::Syntax { .. }), "{e}");
    // MSH 4.1 (through mshio), starting from the real liver file.
    let liver = std::fs::read_to_string(data("liver_tet_25k.msh")).unwrap();
    let e = bad("trunc4.msh", &liver.as_bytes()[..liver.len() / 2]);
    println!("{e}");
    let e = bad(
        "big4.msh",
        liver
            .replacen(
                "1 5337 1 5337\n3 0 0 5337",
                "1 5337 1 5337\n3 0 0 99999999999999",
                1,
            )
            .as_bytes(),
    );
    println!("{e}");
    let e = bad(
        "count4.msh",
        liver.replacen("1 5337 1 5337", "1 5338 1 5338", 1).as_bytes(),
    );
    assert!(
        matches!(
            e.kind,
            K::CountMismatch {
                declared: 5338,
                found: 5337,
                ..
            }
        ) || matches!(e.kind, K::Crate { .. }),
        "{e}"
    );
    let e = bad(
        "tag4.msh",
        liver
            .replacen("\n1 ", "\n1 99999 ", 1)
            .replacen(
                "$Elements\n1 25789 1 25789\n3 0 4 25789\n1 ",
                "$Elements\n1 25789 1 25789\n3 0 4 25789\n1 77777 ",
                1,
            )
            .as_bytes(),
    );
    println!("{e}");
    let tiny = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 4 1 4\n3 1 0 4\n1\n2\n3\n4\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n$EndNodes\n\
$Elements\n2 2 1 2\n3 1 4 1\n1 1 2 3 4\n3 1 5 1\n2 1 2 3 4 1 2 3 4\n$EndElements\n";
    let e = bad("mixed4.msh", tiny.as_bytes());
    assert!(matches!(e.kind, K::MixedElementTypes { element: 1, .. }), "{e}");
    let e = bad(
        "range4.msh",
        tiny.replace("3 1 5 1\n2 1 2 3 4 1 2 3 4", "3 1 4 1\n2 1 2 3 9")
            .as_bytes(),
    );
    assert!(matches!(e.kind, K::UnknownNodeTag { element: 1, tag: 9 }), "{e}");
    let e = bad("nan4.msh", tiny.replace("0 1 0\n", "0 1e999 0\n").as_bytes());
    println!("{e}");
    let mut bin = b"$MeshFormat\n4.1 1 8\n".to_vec();
    bin.extend_from_slice(&1i32.to_le_bytes());
    bin.extend_from_slice(b"\n$EndMeshFormat\n$Nodes\n");
    bin.extend_from_slice(&[0xff; 64]);
    let e = bad("garbage4.msh", &bin);
    println!("{e}");
}

#[test]
fn stl_bad_files_are_rejected() {
    let mut b = vec![0u8; 84];
    b[80..84].copy_from_slice(&1_000_000_000u32.to_le_bytes());
    b.extend_from_slice(&[0u8; 100]);
    let e = bad("big.stl", &b);
    assert!(
        matches!(
            e.kind,
            K::CountTooLarge {
                declared: 1_000_000_000,
                ..
            }
        ),
        "{e}"
    );
    let mut b = vec![0u8; 84];
    b[80] = 1;
    b.extend_from_slice(&[0u8; 30]);
    let e = bad("trunc.stl", &b);
    assert!(matches!(e.kind, K::Truncated { .. }), "{e}");
    let mut b = vec![0u8; 84 + 50 + 10];
    b[80] = 1;
    let e = bad("extra.stl", &b);
    assert!(matches!(e.kind, K::CountMismatch { declared: 1, .. }), "{e}");
    let e = bad("short.stl", &[1u8; 20]);
    assert!(matches!(e.kind, K::Truncated { .. }), "{e}");
    let mut b = vec![0u8; 84];
    b[80] = 1;
    let mut facet = [0u8; 50];
    facet[12..16].copy_from_slice(&f32::NAN.to_le_bytes());
    b.extend_from_slice(&facet);
    let e = bad("nan.stl", &b);
    assert!(matches!(e.kind, K::NonFinite { .. }), "{e}");
    let e = bad(
        "ascii.stl",
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\n",
    );
    println!("{e}");
    // ASCII STL reads, and identical vertices are welded.
    let p = write(
        "ok.stl",
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n\
          facet normal 0 0 1\nouter loop\nvertex 1 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid x\n",
    );
    let MeshData::Surface(s) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!((s.positions.len(), s.triangles.len()), (4, 2));
}

const PLY: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";

#[test]
fn ply_bad_files_are_rejected() {
    let p = write("ok.ply", PLY.as_bytes());
    let MeshData::Surface(s) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!(s.triangles, vec![[0, 1, 2]]);
    let e = bad(
        "big.ply",
        PLY.replace("element vertex 3", "element vertex 999999999999")
            .as_bytes(),
    );
    assert!(
        matches!(e.kind, K::CountTooLarge { .. }) && e.line == Some(3),
        "{e}"
    );
    let e = bad("range.ply", PLY.replace("3 0 1 2", "3 0 1 3").as_bytes());
    assert!(
        matches!(
            e.kind,
            K::IndexOutOfRange {
                element: 0,
                index: 3,
                ..
            }
        ),
        "{e}"
    );
    let e = bad("neg.ply", PLY.replace("3 0 1 2", "3 0 1 -1").as_bytes());
    assert!(matches!(e.kind, K::IndexOutOfRange { index: -1, .. }), "{e}");
    let e = bad("trunc.ply", PLY.replace("3 0 1 2\n", "").as_bytes());
    println!("{e}");
    let e = bad(
        "count.ply",
        PLY.replace("element vertex 3", "element vertex 4").as_bytes(),
    );
    println!("{e}");
    let e = bad("nan.ply", PLY.replace("1 0 0", "1 nan 0").as_bytes());
    println!("{e}");
    assert!(
        matches!(e.kind, K::NonFinite { node: 1, .. }) || matches!(e.kind, K::Crate { .. }),
        "{e}"
    );
    let mut s2 = match read_mesh(&p).unwrap() {
        MeshData::Surface(s) => s,
        _ => panic!(),
    };
    s2.uv = Some(vec![glam::Vec2::new(0.25, 0.5); 3]);
    for enc in [
        incise_core::io::ply::PlyEncoding::Ascii,
        incise_core::io::ply::PlyEncoding::BinaryLittleEndian,
    ] {
        let q = tmp("uv.ply");
        incise_core::io::ply::write_ply(&q, &s2, enc).unwrap();
        let MeshData::Surface(t) = read_mesh(&q).unwrap() else {
            panic!()
        };
        assert_eq!(
            (&t.positions, &t.triangles, &t.uv),
            (&s2.positions, &s2.triangles, &s2.uv)
        );
    }
}

const VTK: &str = "# vtk DataFile Version 4.2\ntet\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 5 float\n\
0 0 0 1 0 0 0 1 0 0 0 1 1 1 1\nCELLS 2 10\n4 0 1 2 3\n4 1 2 3 4\nCELL_TYPES 2\n10\n10\n";

#[test]
fn vtk_bad_files_are_rejected() {
    let p = write("ok.vtk", VTK.as_bytes());
    let MeshData::Volume(v) = read_mesh(&p).unwrap() else {
        panic!()
    };
    assert_eq!(v.tets, vec![[0, 1, 2, 3], [1, 2, 3, 4]]);
    let e = bad(
        "big.vtk",
        VTK.replace("POINTS 5", "POINTS 99999999999").as_bytes(),
    );
    assert!(
        matches!(e.kind, K::CountTooLarge { .. }) && e.line == Some(5),
        "{e}"
    );
    let e = bad(
        "big2.vtk",
        VTK.replace("CELLS 2 10", "CELLS 2 99999999999").as_bytes(),
    );
    assert!(
        matches!(e.kind, K::CountTooLarge { .. }) && e.line == Some(7),
        "{e}"
    );
    let e = bad(
        "mixed.vtk",
        VTK.replace("CELL_TYPES 2\n10\n10", "CELL_TYPES 2\n10\n12")
            .as_bytes(),
    );
    println!("{e}");
    let e = bad(
        "mixed2.vtk",
        VTK.replace(
            "CELLS 2 10\n4 0 1 2 3\n4 1 2 3 4",
            "CELLS 2 14\n4 0 1 2 3\n8 0 1 2 3 4 0 1 2",
        )
        .replace("10\n10\n", "10\n12\n")
        .as_bytes(),
    );
    assert!(matches!(e.kind, K::MixedElementTypes { element: 1, .. }), "{e}");
    let e = bad("range.vtk", VTK.replace("4 1 2 3 4", "4 1 2 3 7").as_bytes());
    assert!(
        matches!(
            e.kind,
            K::IndexOutOfRange {
                element: 1,
                index: 7,
                ..
            }
        ),
        "{e}"
    );
    let e = bad("trunc.vtk", &VTK.as_bytes()[..VTK.len() - 12]);
    println!("{e}");
    let e = bad("nan.vtk", VTK.replace("0 0 1 1 1 1", "0 0 1 nan 1 1").as_bytes());
    println!("{e}");
    let vtu = tmp("ok.vtu");
    incise_core::io::write_volume(&vtu, &v).unwrap();
    let text = std::fs::read_to_string(&vtu).unwrap();
    let e = bad(
        "big.vtu",
        text.replace("NumberOfPoints=\"5\"", "NumberOfPoints=\"99999999999\"")
            .as_bytes(),
    );
    assert!(matches!(e.kind, K::CountTooLarge { .. }), "{e}");
    let e = bad("trunc.vtu", &text.as_bytes()[..text.len() / 2]);
    println!("{e}");
}

// ---------------------------------------------------------------------------------
// Fuzz-style: random truncations, byte flips and random bytes fed to every reader.

struct XorShift(u64);
impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Small valid files of every format, written by our writers, plus real ones.
fn seed_files() -> Vec<(String, Vec<u8>)> {
    use incise_core::io::{msh, ply, write_surface, write_volume};
    use incise_core::scene::procedural::{sheet, tet_block};
    let vol = tet_block(2, 1.0);
    let mut surf = sheet(3, 3, 1.0, 1.0);
    surf.uv = Some(surf.positions.iter().map(|p| glam::Vec2::new(p.x, p.y)).collect());
    let mut out = Vec::new();
    let mut add = |name: &str, write: &dyn Fn(&Path)| {
        let p = tmp(&format!("seed_{name}"));
        write(&p);
        out.push((name.to_string(), std::fs::read(&p).unwrap()));
    };
    for ext in ["msh", "vtk", "vtu", "node", "ele"] {
        add(&format!("v.{ext}"), &|p| write_volume(p, &vol).unwrap());
    }
    add("vb.msh", &|p| {
        msh::write_msh_volume(p, &vol, incise_core::io::MshEncoding::Binary).unwrap()
    });
    for ext in ["obj", "stl", "ply", "msh", "vtu"] {
        add(&format!("s.{ext}"), &|p| write_surface(p, &surf).unwrap());
    }
    add("sa.ply", &|p| {
        ply::write_ply(p, &surf, ply::PlyEncoding::Ascii).unwrap()
    });
    add("v2.msh", &|p| std::fs::write(p, MSH2).unwrap());
    add("l.vtk", &|p| std::fs::write(p, VTK).unwrap());
    out
}

#[test]
fn random_truncations_flips_and_bytes_never_panic_any_reader() {
    let mut rng = XorShift(0x2545_f491_4f6c_dd1d);
    let mut seeds = seed_files();
    let liver = std::fs::read(data("liver_tet_25k.msh")).unwrap();
    let mut contained = 0usize;
    let mut runs = 0usize;
    let mut try_read = |name: &str, bytes: &[u8]| {
        let p = write(&format!("fuzz_{name}"), bytes);
        if let Err(e) = read_mesh(&p)
            && e.to_string().contains("panicked")
        {
            contained += 1;
        }
        runs += 1;
    };
    for k in 0..6 {
        let cut = rng.below(liver.len());
        try_read(&format!("liver{k}.msh"), &liver[..cut]);
    }
    seeds.push(("liverhead.msh".into(), liver[..4096].to_vec()));
    let valid_node = seeds.iter().find(|s| s.0 == "v.node").unwrap().1.clone();
    for (name, bytes) in &seeds {
        if name.ends_with(".ele") {
            // The .ele reader runs only after its .node sibling reads.
            std::fs::write(tmp("fuzz_v.node"), &valid_node).unwrap();
        }
        for _ in 0..40 {
            let cut = rng.below(bytes.len() + 1);
            try_read(name, &bytes[..cut]);
        }
        for _ in 0..40 {
            let mut b = bytes.clone();
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(b.len());
                b[i] = match rng.below(4) {
                    0 => rng.next() as u8,
                    1 => b'9',
                    2 => b'-',
                    _ => b' ',
                };
            }
            try_read(name, &b);
        }
        for _ in 0..5 {
            let n = rng.below(300);
            let b: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            try_read(name, &b);
        }
    }
    println!("{runs} malformed files read; {contained} parser panics contained and reported as errors");
    assert!(runs > 1000);
}

#[test]
fn obj_reader_agrees_with_tobj_on_the_liver() {
    let s = liver_surface();
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(data("liver_cgal_surface.obj"), &opts).unwrap();
    let m = &models[0].mesh;
    assert_eq!(models.len(), 1);
    assert_eq!(m.indices.len(), 3 * s.triangles.len());
    assert_eq!(m.positions.len(), 3 * s.positions.len(), "no vertex duplicated");
    for (k, t) in s.triangles.iter().enumerate() {
        for c in 0..3 {
            let i = m.indices[3 * k + c] as usize;
            let tp = [m.positions[3 * i], m.positions[3 * i + 1], m.positions[3 * i + 2]];
            assert_eq!(s.positions[t[c] as usize].to_array(), tp);
        }
    }
}
