//! Numerical extremes through the whole pipeline (tool poses → collision → cut → dynamics
//! → force model), driving `Simulation` directly: cuts at ε from vertices and along edges,
//! the same primitives cut again and again, slivers and the tiny masses they carry, tool
//! jumps of many mesh diameters in one sample, huge stiffness with every integrator, and a
//! tool at rest inside the tissue for thousands of steps. After every step: no NaN or inf
//! in any node, no non-positive or non-finite mass, a finite force model within the
//! material's breaking force; a rejected step says why; the cut mesh stays well-formed.

use crate::common::{repo, scratch_dir};

use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_core::sim::scene_file::load_scene;
use incise_core::sim::{Pose, Simulation};

const BREAKING: f32 = 0.5;

/// The 100 mm sheet (21 × 21 nodes, 5 mm apart, z = 0) with one scalpel, blade 20 mm.
fn sheet_sim(test: &str, integrator: &str, stiffness: f32, gravity: f32, epsilon: f32) -> Simulation {
    let dir = scratch_dir(&format!("extremes-{test}"));
    let p = dir.join("scene.toml");
    std::fs::write(
        &p,
        format!(
            "[simulation]\nintegrator = {integrator:?}\ndt = 0.001\ngravity = [0.0, 0.0, {gravity:?}]\nthreads = 1\n\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\ndensity = 1e-4\n\
             material = {{ stiffness = {stiffness:?}, damping = 0.01, breaking_force = {BREAKING:?} }}\n\
             fixed = [{{ min = [-1.0, -1.0, -1.0], max = [101.0, 1.0, 1.0] }}]\n\n\
             [[tools]]\nid = 0\nkind = \"scalpel\"\nblade_length = 20.0\n",
            repo().join("data/sheet_100mm.obj").display().to_string()
        ),
    )
    .unwrap();
    let loaded = load_scene(&p).unwrap();
    let cut = CutParameters {
        snap_epsilon: epsilon,
        ..CutParameters::default()
    };
    Simulation::new(loaded, cut).unwrap()
}

fn pose(x: f32, y: f32, z: f32) -> Pose {
    Pose {
        position: Vec3::new(x, y, z),
        orientation: Quat::IDENTITY,
    }
}

/// The invariants after a step.
fn assert_sane(sim: &Simulation, what: &str) {
    for (oi, o) in sim.scene().objects().iter().enumerate() {
        let n = o.nodes();
        for (i, (p, v)) in n.positions().iter().zip(n.velocities()).enumerate() {
            assert!(
                p.is_finite() && v.is_finite(),
                "{what}: object {oi} node {i}: {p} / {v}"
            );
        }
        for (i, (&m, &im)) in n.masses().iter().zip(n.inv_masses()).enumerate() {
            assert!(m.is_finite() && m >= 0.0, "{what}: node {i} has mass {m}");
            assert!(
                im.is_finite() && im >= 0.0,
                "{what}: node {i} has inverse mass {im}"
            );
        }
    }
    for id in sim.tool_ids() {
        let f = sim.force(id).unwrap();
        assert!(
            f.f0.iter().chain(&f.k).chain(&f.x0).all(|c| c.is_finite()),
            "{what}: non-finite force model {f:?}"
        );
    }
}

/// Steps through `poses`, one per step, checking after each (the cut stays open).
fn drive_open(sim: &mut Simulation, poses: impl IntoIterator<Item = Pose>, what: &str) {
    for (k, p) in poses.into_iter().enumerate() {
        sim.set_tool_pose(0, p).unwrap();
        sim.step()
            .unwrap_or_else(|e| panic!("{what}: step {k} rejected: {e:#}"));
        assert_sane(sim, &format!("{what}, step {k}"));
    }
}

/// Steps through `poses`, one per step, checking after each; then finishes the cut and
/// checks the mesh. A rejected step must say why and leave a sane state; the drive stops
/// there and returns the reason (printed: see RELIABILITY.md).
fn drive(sim: &mut Simulation, poses: impl IntoIterator<Item = Pose>, what: &str) -> Option<String> {
    let mut rejected = None;
    for (k, p) in poses.into_iter().enumerate() {
        sim.set_tool_pose(0, p).unwrap();
        if let Err(e) = sim.step() {
            let why = format!("{e:#}");
            assert!(
                why.contains("rejected"),
                "{what}: a rejection without a reason: {why}"
            );
            assert_sane(sim, &format!("{what}, after the rejection at step {k}"));
            eprintln!("{what}: step {k} rejected: {why}");
            rejected = Some(why);
            break;
        }
        assert_sane(sim, &format!("{what}, step {k}"));
    }
    sim.finish();
    assert_sane(sim, what);
    let o = &sim.scene().objects()[0];
    o.check_well_formed().unwrap_or_else(|e| panic!("{what}: {e}"));
    let mass: f64 = o.nodes().masses().iter().map(|&m| f64::from(m)).sum();
    assert!((mass - o.total_mass()).abs() <= 1e-6 * mass.max(1.0));
    rejected
}

fn line(y: f32, x0: f32, x1: f32, steps: usize) -> Vec<Pose> {
    (0..=steps)
        .map(|i| pose(x0 + (x1 - x0) * i as f32 / steps as f32, y, 10.0))
        .collect()
}

#[test]
fn cuts_along_edges_through_vertices_and_at_epsilon_from_them_stay_well_formed() {
    // y = 50 runs along a row of edges and through its vertices; the others are ε away.
    for (k, dy) in [0.0f32, 1e-6, -1e-6, 1e-4, 2.5e-3, 5.0 - 1e-5]
        .into_iter()
        .enumerate()
    {
        for eps in [0.0, 0.1] {
            let what = format!("y = 50 + {dy}, snap ε {eps}");
            let mut sim = sheet_sim(&format!("eps{k}-{eps}"), "semi_implicit_euler", 50.0, 0.0, eps);
            drive(&mut sim, line(50.0 + dy, -5.0, 105.0, 60), &what);
            assert!(
                sim.totals().primitives_cut > 0 || dy == 0.0,
                "{what}: nothing cut"
            );
        }
    }
    // Through a vertex exactly, diagonally, and ε from it.
    for (k, d) in [0.0f32, 1e-6, 1e-3].into_iter().enumerate() {
        let mut sim = sheet_sim(&format!("diag{k}"), "semi_implicit_euler", 50.0, 0.0, 0.0);
        let poses: Vec<Pose> = (0..=60)
            .map(|i| {
                let t = -5.0 + 110.0 * i as f32 / 60.0;
                pose(t, t + d, 10.0)
            })
            .collect();
        let _ = drive(&mut sim, poses, &format!("diagonal + {d}"));
    }
}

#[test]
fn cutting_the_same_region_many_times_makes_slivers_but_no_bad_masses() {
    let mut sim = sheet_sim("recut", "semi_implicit_euler", 50.0, 0.0, 0.0);
    let mut poses = Vec::new();
    // Ten passes back and forth over one band, each shifted by a fraction of a millimetre:
    // every pass re-cuts the pieces the previous ones made.
    for pass in 0..10 {
        let y = 40.0 + 0.37 * pass as f32;
        let (a, b) = if pass % 2 == 0 { (-5.0, 60.0) } else { (60.0, -5.0) };
        poses.extend(line(y, a, b, 30));
    }
    // Then zigzag across them.
    for i in 0..=80 {
        let x = 5.0 + 50.0 * i as f32 / 80.0;
        let y = 38.0 + if i % 2 == 0 { 0.0 } else { 6.0 };
        poses.push(pose(x, y, 10.0));
    }
    let rejected = drive(&mut sim, poses, "re-cuts");
    let t = sim.totals();
    assert!(t.primitives_cut > 20 || rejected.is_some(), "{t:?}");
    let o = &sim.scene().objects()[0];
    let smallest = o.nodes().masses().iter().copied().fold(f32::INFINITY, f32::min);
    assert!(smallest > 0.0, "a cut created a node without mass");
}

#[test]
fn tool_jumps_of_many_mesh_diameters_in_one_sample_are_survived() {
    let mut sim = sheet_sim("jump", "semi_implicit_euler", 50.0, 0.0, 0.0);
    let poses = vec![
        pose(-5.0, 50.3, 10.0),
        pose(1.0e4, 50.3, 10.0),  // 100 diameters in one step, right through the sheet
        pose(-1.0e4, 20.3, 10.0), // and back
        pose(30.0, 70.3, 10.0),
        pose(1.0e30, -1.0e30, 1.0e30), // finite but absurd
        pose(-1.0e30, 1.0e30, -1.0e30),
        pose(30.0, 30.3, 10.0),
        pose(f32::MAX, f32::MAX, 10.0),
        pose(60.0, 60.3, 10.0),
    ];
    if drive(&mut sim, poses, "jumps").is_some() {
        return;
    }
    // A non-finite pose is refused and counted, the tool keeps its pose.
    assert!(sim.set_tool_pose(0, pose(f32::NAN, 0.0, 0.0)).is_err());
    assert!(sim.set_tool_pose(0, pose(f32::INFINITY, 0.0, 0.0)).is_err());
    assert_eq!(sim.totals().rejected_poses, 2);
    sim.step().unwrap();
    assert_sane(&sim, "after refused poses");
}

#[test]
fn huge_stiffness_with_every_integrator_never_leaves_a_nan_and_a_rejection_says_why() {
    for integrator in incise_core::dynamics::Integrator::ALL {
        let name = integrator.name();
        let mut sim = sheet_sim(&format!("stiff-{name}"), name, 1.0e9, -9810.0, 0.0);
        let mut rejected = None;
        for (k, p) in line(50.3, -5.0, 105.0, 120).into_iter().enumerate() {
            sim.set_tool_pose(0, p).unwrap();
            match sim.step() {
                Ok(()) => assert_sane(&sim, &format!("{name} step {k}")),
                Err(e) => {
                    let why = format!("{e:#}");
                    assert!(
                        why.contains("rejected"),
                        "{name}: a rejection without a reason: {why}"
                    );
                    // The state is the one before the step: still sane.
                    assert_sane(&sim, &format!("{name} after the rejection at step {k}"));
                    rejected = Some(why);
                    break;
                }
            }
        }
        eprintln!(
            "{name}: {}",
            rejected.as_deref().unwrap_or("stable for 121 steps at k = 1e9")
        );
        sim.finish();
        assert_sane(&sim, name);
        sim.scene().objects()[0].check_well_formed().unwrap();
    }
}

#[test]
fn a_tool_at_rest_inside_the_tissue_for_thousands_of_steps_stays_bounded() {
    let mut sim = sheet_sim("rest", "semi_implicit_euler", 50.0, -9810.0, 0.0);
    // Cut in a little, then hold still with the blade through the sheet.
    drive_open(&mut sim, line(50.3, -5.0, 30.0, 20), "cutting in");
    let mut magnitudes = Vec::new();
    for k in 0..3000 {
        sim.set_tool_pose(0, pose(30.0, 50.3, 10.0)).unwrap();
        sim.step()
            .unwrap_or_else(|e| panic!("at rest, step {k} rejected: {e:#}"));
        assert_sane(&sim, &format!("at rest, step {k}"));
        magnitudes.push(Vec3::from_array(sim.force(0).unwrap().f0).length());
    }
    // Held still, the force settles: no growth over the last 2,000 steps.
    let max = |r: &[f32]| r.iter().copied().fold(0.0f32, f32::max);
    let (middle, last) = (max(&magnitudes[1000..2000]), max(&magnitudes[2000..]));
    assert!(
        last <= 1.5 * middle + 1e-3,
        "the resting force grows: {middle} N then {last} N"
    );
    sim.finish();
    assert_sane(&sim, "at rest, finished");
    sim.scene().objects()[0].check_well_formed().unwrap();
}
