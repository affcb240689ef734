//! Volumes in the simulation: `incise run` cuts the bundled 25k-tet liver and a tet
//! block with a scalpel (well formed and conforming after, mass and rest volume
//! conserved, the block cut through falls into two components); through the
//! `Simulation` API, a sideways scalpel pushes a volume and cuts nothing, the force over a
//! stroke is bounded and has no jumps, two scalpels cut one volume, a block pushed then cut
//! through falls in two whatever the breaking force and speed, a loop drawn tight cuts a
//! block in two, scissors cut a volume only while closing, and ordered quasi-static gets
//! the nodes of the tets a tool cuts as its contact nodes; `incise stress` cuts a volume.

use std::path::PathBuf;

use glam::{Quat, Vec3};
use incise_core::cut::{CutParameters, check_conforming_volume, volume_components};
use incise_core::sim::scene_file::load_scene;
use incise_core::sim::{Pose, Simulation};

use crate::common::{incise, json as report, repo, scratch_file};

fn tmp(name: &str) -> PathBuf {
    scratch_file("volume-sim", name)
}

fn pose(p: Vec3) -> Pose {
    Pose {
        position: p,
        orientation: Quat::IDENTITY,
    }
}

/// Relative change from `a` to `b`.
fn rel(a: f64, b: f64) -> f64 {
    ((b - a) / a).abs()
}

/// Checks what every cut volume must satisfy in an `incise run` report's object entry.
fn sound_volume(o: &serde_json::Value) {
    assert_eq!(o["kind"], "volume", "{o}");
    assert_eq!(o["well_formed"], true, "{o}");
    assert_eq!(o["conforming"], true, "{o}");
    assert_eq!(o["has_bvh"], true);
    assert_eq!(o["has_boundary_bvh"], true);
    assert!(o["primitives_cut"].as_u64().unwrap() > 0, "no tet cut: {o}");
    let f = |k: &str| o[k].as_f64().unwrap();
    assert!(rel(f("mass_before"), f("mass_after")) < 1e-5, "{o}");
    assert!(rel(f("measure_before"), f("measure_after")) < 1e-5, "{o}");
}

/// A stroke CSV (`t,px,py,pz,qx,qy,qz,qw,jaw`) moving the upright tool from `a` to `b`
/// over `secs` seconds in `n` segments.
fn write_line_stroke(name: &str, a: Vec3, b: Vec3, secs: f32, n: usize) -> PathBuf {
    let p = tmp(name);
    let mut s = String::from("t,px,py,pz,qx,qy,qz,qw,jaw\n");
    for i in 0..=n {
        let u = i as f32 / n as f32;
        let x = a.lerp(b, u);
        s += &format!("{},{},{},{},0,0,0,1,0\n", secs * u, x.x, x.y, x.z);
    }
    std::fs::write(&p, s).unwrap();
    p
}

/// A scene of one generated 6×6×6 tet block ([0, 1]³, 1296 tets) held along its
/// bottom face, with scalpels named `tools` (blades 1.6 long).
fn block_scene(name: &str, integrator: &str, breaking_force: f32, tools: &[&str]) -> PathBuf {
    let mut s = format!(
        "[simulation]\nintegrator = \"{integrator}\"\ndt = 0.001\ngravity = [0.0, 0.0, 0.0]\nviscous_drag = 20.0\n\n\
         [[objects]]\nname = \"block\"\ngenerator = {{ kind = \"block\", n = 6, size = 1.0 }}\nkind = \"volume\"\n\
         material = {{ stiffness = 10.0, damping = 0.01, breaking_force = {breaking_force} }}\n\
         fixed = [{{ min = [-1.0, -1.0, -1.0], max = [2.0, 2.0, 0.01] }}]\n"
    );
    for t in tools {
        s += &format!("\n[[tools]]\nname = \"{t}\"\nkind = \"scalpel\"\nblade_length = 1.6\n");
    }
    let p = tmp(name);
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn incise_run_cuts_the_bundled_liver_volume() {
    // The first 0.2 s of the bundled stroke: the blade pushes the boundary, enters and
    // cuts ~140 steps (the whole stroke runs the same way; it is only longer).
    let text = std::fs::read_to_string(repo().join("data/strokes/liver_volume_scalpel.csv")).unwrap();
    let stroke = tmp("liver_volume_head.csv");
    std::fs::write(
        &stroke,
        text.lines().take(22).collect::<Vec<_>>().join("\n") + "\n",
    )
    .unwrap();
    let out = tmp("liver_volume");
    let st = incise()
        .arg("run")
        .arg(repo().join("data/scenes/liver_volume.toml"))
        .arg("--path")
        .arg(format!("scalpel={}", stroke.display()))
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success(), "incise run failed: {st}");
    let v = report(&out.join("report.json"));
    let o = &v["objects"][0];
    sound_volume(o);
    assert_eq!(o["components_before"], 1);
    assert!(o["tets"].as_u64().unwrap() > 25789, "{o}");
    assert!(o["primitives_cut"].as_u64().unwrap() >= 50, "{o}");
    let s = &v["tools"][0]["stats"];
    assert!(s["cut_steps"].as_u64().unwrap() > 50, "{s}");
    // The force a user feels while cutting is the breaking force (0.5 N), smoothed.
    assert!(s["max_force"].as_f64().unwrap() <= 0.5 + 1e-4, "{s}");
    assert!(s["max_force"].as_f64().unwrap() >= 0.4, "{s}");
    for f in ["liver.obj", "liver.vtu", "render.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn incise_run_cuts_a_block_through_into_two_components() {
    let scene = block_scene("block.toml", "semi_implicit_euler", 0.05, &["scalpel"]);
    let stroke = write_line_stroke(
        "block_stroke.csv",
        Vec3::new(-0.1, 0.53, 1.3),
        Vec3::new(1.1, 0.53, 1.3),
        0.08,
        8,
    );
    let out = tmp("block");
    let st = incise()
        .arg("run")
        .arg(&scene)
        .arg("--path")
        .arg(format!("scalpel={}", stroke.display()))
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success(), "incise run failed: {st}");
    let v = report(&out.join("report.json"));
    let o = &v["objects"][0];
    sound_volume(o);
    assert_eq!(o["components_before"], 1);
    assert_eq!(o["components_after"], 2, "{o}");
    assert!(out.join("block.vtu").is_file());
}

#[test]
fn a_sideways_scalpel_pushes_a_volume_and_cuts_nothing() {
    let scene = block_scene("sideways.toml", "semi_implicit_euler", 0.05, &["scalpel"]);
    let mut sim = Simulation::new(load_scene(&scene).unwrap(), CutParameters::default()).unwrap();
    // Cutting direction +x, moved along +y into the y = 0 face.
    for k in 0..=40 {
        sim.set_tool_pose(0, pose(Vec3::new(0.47, -0.2 + 0.01 * k as f32, 1.3)))
            .unwrap();
        sim.step().unwrap();
    }
    let s = sim.tool_stats(0).unwrap().clone();
    assert_eq!(sim.totals().primitives_cut, 0, "a sideways push cut");
    assert_eq!(s.cut_steps, 0);
    assert_eq!(s.cut_hits, 0);
    assert!(s.push_steps >= 10 && s.displaced > 0, "{s:?}");
    assert!(
        s.max_force > 0.0 && s.max_force.is_finite(),
        "the springs push back: {s:?}"
    );
    let o = &sim.scene().objects()[0];
    o.assert_well_formed();
    // The blade stopped 0.2 inside the face; the pushed face went along with it.
    let p = o.nodes().positions();
    let ahead = (0..p.len()).filter(|&i| p[i].y > 0.15).count();
    assert!(ahead > 0, "nothing was pushed ahead of the blade");
}

#[test]
fn the_force_over_a_volume_cut_is_bounded_and_has_no_jumps() {
    let breaking = 0.5;
    let scene = block_scene("force.toml", "semi_implicit_euler", breaking, &["scalpel"]);
    let mut sim = Simulation::new(load_scene(&scene).unwrap(), CutParameters::default()).unwrap();
    let (mut prev, mut max_jump, mut max_f, mut max_raw) = (Vec3::ZERO, 0.0f32, 0.0f32, 0.0f32);
    let (mut remesh_rise, mut remeshes, mut cut_before) = (0.0f32, 0, 0);
    for k in 0..=120 {
        sim.set_tool_pose(0, pose(Vec3::new(-0.1 + 0.01 * k as f32, 0.53, 1.3)))
            .unwrap();
        sim.step().unwrap();
        let f = Vec3::from_array(sim.force(0).unwrap().f0);
        assert!(f.is_finite());
        max_jump = max_jump.max((f - prev).length());
        if sim.totals().primitives_cut > cut_before {
            remeshes += 1;
            remesh_rise = remesh_rise.max(f.length() - prev.length());
        }
        cut_before = sim.totals().primitives_cut;
        max_f = max_f.max(f.length());
        max_raw = max_raw.max(sim.contact(0, 0).unwrap().edge_force(0).length());
        prev = f;
    }
    sim.finish();
    println!(
        "force: largest |F0| {max_f}, raw {max_raw}, largest jump {max_jump}, largest rise on a re-mesh {remesh_rise}"
    );
    let o = &sim.scene().objects()[0];
    o.assert_well_formed();
    check_conforming_volume(o).unwrap();
    assert_eq!(volume_components(o), 2);
    assert!(remeshes > 10, "{remeshes} re-meshing steps");
    assert_eq!(sim.tool_stats(0).unwrap().max_force_jump, max_jump);
    // Bounded by the largest raw contact force (the spring reaction at the push-to-cut
    // switch, the breaking force while cutting); F0 moves 20 % of the way to its target
    // per step, so no step changes it by more than 2 · 0.2 of that; and no re-mesh makes
    // it rise by more than a quarter of the breaking force (no spike when tets are cut).
    assert!(max_f >= 0.5 * breaking, "the tool felt the tissue: {max_f}");
    assert!(max_f <= max_raw + 1e-4, "{max_f} vs raw {max_raw}");
    assert!(
        max_jump <= 2.0 * 0.2 * max_raw + 1e-4,
        "jump {max_jump}, raw {max_raw}"
    );
    assert!(remesh_rise <= 0.25 * breaking, "rise {remesh_rise} on a re-mesh");
}

#[test]
fn two_scalpels_cut_one_volume_into_three() {
    let scene = block_scene("two.toml", "semi_implicit_euler", 0.05, &["left", "right"]);
    let mut sim = Simulation::new(load_scene(&scene).unwrap(), CutParameters::default()).unwrap();
    let ids = sim.tool_ids();
    for k in 0..=60 {
        let x = -0.1 + 0.02 * k as f32;
        // Both blades move along +x at once, in the planes y = 0.31 and y = 0.72.
        sim.set_tool_pose(ids[0], pose(Vec3::new(x, 0.31, 1.3))).unwrap();
        sim.set_tool_pose(ids[1], pose(Vec3::new(x, 0.72, 1.3))).unwrap();
        sim.step().unwrap();
        let o = &sim.scene().objects()[0];
        if k % 10 == 0 {
            o.assert_well_formed();
            check_conforming_volume(o).unwrap();
        }
    }
    sim.finish();
    let o = &sim.scene().objects()[0];
    o.assert_well_formed();
    check_conforming_volume(o).unwrap();
    assert_eq!(volume_components(o), 3);
    for id in ids {
        let s = sim.tool_stats(id).unwrap();
        assert!(s.cut_steps > 20 && s.cut_hits > 0, "tool {id}: {s:?}");
    }
}

#[test]
fn ordered_quasi_static_starts_at_the_tets_a_tool_cuts() {
    let scene = block_scene("oqs.toml", "ordered_quasi_static", 0.0, &["scalpel"]);
    let mut sim = Simulation::new(load_scene(&scene).unwrap(), CutParameters::default()).unwrap();
    let n = sim.scene().objects()[0].nodes().len();
    let mut touched = 0;
    for k in 0..=30 {
        sim.set_tool_pose(0, pose(Vec3::new(-0.1 + 0.02 * k as f32, 0.53, 1.3)))
            .unwrap();
        sim.step().unwrap();
        let c = sim.scene().contact_nodes(0);
        let len = sim.scene().objects()[0].nodes().len();
        assert!(
            c.windows(2).all(|w| w[0] < w[1]),
            "step {k}: not sorted and unique"
        );
        assert!(c.iter().all(|&i| (i as usize) < len), "step {k}: out of range");
        assert!(c.len() < n, "step {k}: every node is a contact node");
        touched += !c.is_empty() as usize;
    }
    assert!(touched >= 15, "contact nodes in only {touched} of 31 steps");
    assert!(sim.totals().primitives_cut > 0);
}

/// The tet faces shared by a tet on each side of the plane `y` (by rest centroid): what
/// holds two halves together that a cut through should have parted.
fn bridges(o: &incise_core::mesh::DeformableObject, y: f32) -> Vec<[Vec3; 3]> {
    let tets = o.tets().unwrap();
    let r = o.nodes().rest_positions();
    let side = |t: [u32; 4]| t.iter().map(|&i| r[i as usize].y).sum::<f32>() / 4.0 > y;
    let mut faces: std::collections::HashMap<[u32; 3], Vec<usize>> = Default::default();
    for (s, t) in tets.iter() {
        for f in [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]] {
            let mut k = f.map(|j| t[j]);
            k.sort_unstable();
            faces.entry(k).or_default().push(s);
        }
    }
    faces
        .iter()
        .filter(|(_, v)| v.len() == 2 && side(tets.get(v[0])) != side(tets.get(v[1])))
        .map(|(k, _)| k.map(|i| r[i as usize]))
        .collect()
}

#[test]
fn a_block_pushed_then_cut_through_falls_in_two_whatever_the_threshold_and_speed() {
    // Breaking force (N), blade advance per step, cut plane: a push of one step (stuck on
    // the fixed bottom row, it cuts within the step), pushes of several steps, a slow
    // blade. The dynamics let the pushed nodes relax back behind the blade; the cut must
    // still part the block (the catch-up sweep from where the push began).
    for (breaking, advance, y) in [
        (0.05f32, 0.02f32, 0.31f32),
        (0.5, 0.01, 0.53),
        (2.0, 0.01, 0.47),
        (0.5, 0.005, 0.6),
    ] {
        let scene = block_scene("sweep.toml", "semi_implicit_euler", breaking, &["scalpel"]);
        let mut sim = Simulation::new(load_scene(&scene).unwrap(), CutParameters::default()).unwrap();
        let n = (1.2 / advance).ceil() as usize;
        for k in 0..=n {
            sim.set_tool_pose(0, pose(Vec3::new(-0.1 + advance * k as f32, y, 1.3)))
                .unwrap();
            sim.step().unwrap();
        }
        sim.finish();
        let what = format!("breaking {breaking}, advance {advance}, y {y}");
        let s = sim.tool_stats(0).unwrap();
        assert!(s.displaced > 0, "{what}: the blade never pushed");
        let o = &sim.scene().objects()[0];
        o.assert_well_formed();
        check_conforming_volume(o).unwrap();
        assert_eq!(volume_components(o), 2, "{what}: bridges {:?}", bridges(o, y));
    }
}

#[test]
fn incise_stress_cuts_a_volume_and_reports_the_papers_rows() {
    let json = tmp("stress_block.json");
    let out = incise()
        .args(["stress", "--quiet", "--block", "5", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "incise stress --block 5: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = report(&json);
    assert_eq!(v["kind"], "volume");
    assert_eq!(v["tets"], 750);
    let cut = v["primitives_cut"].as_u64().unwrap();
    assert!(cut >= 25, "{cut} tets cut");
    assert!(v["primitives_created"].as_u64().unwrap() > cut);
    assert_eq!(v["failed_remeshes"], 0);
    let rows = v["rows"].as_array().unwrap();
    let milestones: Vec<u64> = rows.iter().map(|r| r["milestone"].as_u64().unwrap()).collect();
    assert_eq!(&milestones[..3], &[0, 1, 25], "{milestones:?}");
    for r in rows {
        for k in [
            "loop_ms",
            "object_update_ms",
            "collision_detection_ms",
            "time_to_cut_ms",
        ] {
            assert!(r[k].as_f64().unwrap() >= 0.0, "{k} in {r}");
        }
    }
    // The same through a mesh file (the bundled liver volume) is `--mesh FILE`; a surface
    // mesh asked to be cut as a volume is still an input error.
    let st = incise()
        .args(["stress", "--quiet", "--kind", "volume", "--mesh"])
        .arg(repo().join("data/sheet_100mm.obj"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
}

#[test]
fn a_loop_drawn_tight_around_a_block_cuts_it_in_two() {
    // A 20-edge loop of radius 1 (open) in the plane z = 0.53 around the block's axis,
    // drawn tight over 150 steps: its edges move inwards (their cutting direction) and cut
    // from all four sides.
    let p = tmp("loop.toml");
    std::fs::write(
        &p,
        "[simulation]\ndt = 0.001\ngravity = [0.0, 0.0, 0.0]\n\n\
         [[objects]]\ngenerator = { kind = \"block\", n = 5, size = 1.0 }\nkind = \"volume\"\n\
         material = { stiffness = 10.0, damping = 0.01, breaking_force = 0.0 }\n\n\
         [[tools]]\nname = \"loop\"\nkind = \"loop\"\nloop_radius = 1.0\n",
    )
    .unwrap();
    let mut sim = Simulation::new(load_scene(&p).unwrap(), CutParameters::default()).unwrap();
    sim.set_dynamics(false);
    for k in 0..=150 {
        sim.set_tool_pose(0, pose(Vec3::new(0.5, 0.5, 0.53))).unwrap();
        sim.set_tool_jaw(0, 1.0 - k as f32 / 150.0).unwrap();
        sim.step().unwrap();
    }
    sim.finish();
    let o = &sim.scene().objects()[0];
    o.assert_well_formed();
    check_conforming_volume(o).unwrap();
    println!("loop on a block: {:?}", sim.totals());
    assert!(sim.totals().primitives_cut > 0);
    assert_eq!(volume_components(o), 2);
}

#[test]
fn scissors_cut_a_volume_only_while_closing() {
    // Pivot 0.3 before the block's x = 0 face at mid height, blades of 1.6 along +x in the
    // plane y = 0.53, opening in xz: the upper blade sweeps down through the block as the
    // jaw closes from 0.8 to −0.05 rad, then back up as it opens.
    let p = tmp("scissors.toml");
    std::fs::write(
        &p,
        "[simulation]\ndt = 0.001\ngravity = [0.0, 0.0, 0.0]\n\n\
         [[objects]]\ngenerator = { kind = \"block\", n = 5, size = 1.0 }\nkind = \"volume\"\n\
         material = { stiffness = 10.0, damping = 0.01, breaking_force = 0.0 }\n\n\
         [[tools]]\nname = \"scissors\"\nkind = \"scissors\"\nblade_length = 1.6\n",
    )
    .unwrap();
    let mut sim = Simulation::new(load_scene(&p).unwrap(), CutParameters::default()).unwrap();
    sim.set_dynamics(false);
    let rot = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2); // blades open in xz
    let at = Pose {
        position: Vec3::new(-0.3, 0.53, 0.5),
        orientation: rot,
    };
    let jaw = |u: f32| 0.8 + (-0.05 - 0.8) * u;
    for k in 0..=100 {
        sim.set_tool_pose(0, at).unwrap();
        sim.set_tool_jaw(0, jaw(k as f32 / 100.0)).unwrap();
        sim.step().unwrap();
    }
    let closed = sim.totals().primitives_cut;
    let hits = sim.tool_stats(0).unwrap().cut_hits;
    // Opening from the closed jaw (k = 0 would repeat the last pose: a paused blade keeps
    // its records open, which is not opening).
    for k in 1..=100 {
        sim.set_tool_pose(0, at).unwrap();
        sim.set_tool_jaw(0, jaw(1.0 - k as f32 / 100.0)).unwrap();
        sim.step().unwrap();
    }
    sim.finish();
    println!("scissors on a block: {closed} cut closing, {:?}", sim.totals());
    assert!(closed > 0, "closing cut nothing");
    assert_eq!(sim.tool_stats(0).unwrap().cut_hits, hits, "opening cut");
    let o = &sim.scene().objects()[0];
    o.assert_well_formed();
    check_conforming_volume(o).unwrap();
}
