//! The simulation tells ordered quasi-static where the tools touch: the nodes the tools'
//! edges hold and the nodes of the primitives they hit become the scene's contact nodes
//! of that object (where its sweeps start), and the list empties when the tool leaves.

use crate::common::{repo, scratch_dir};

use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_core::sim::scene_file::load_scene;
use incise_core::sim::{Pose, Simulation};

fn pose(x: f32, y: f32, z: f32) -> Pose {
    Pose {
        position: Vec3::new(x, y, z),
        orientation: Quat::IDENTITY,
    }
}

#[test]
fn ordered_quasi_static_starts_where_the_tool_touches() {
    let dir = scratch_dir("contact-nodes");
    let p = dir.join("scene.toml");
    std::fs::write(
        &p,
        format!(
            "[simulation]\nintegrator = \"ordered_quasi_static\"\ndt = 0.001\ngravity = [0.0, 0.0, 0.0]\nthreads = 1\n\n\
             [[objects]]\nmesh = {:?}\nkind = \"surface\"\ndensity = 1e-4\n\
             material = {{ stiffness = 50.0, damping = 0.01, breaking_force = 1e6 }}\n\
             fixed = [{{ min = [-1.0, -1.0, -1.0], max = [101.0, 1.0, 1.0] }}]\n\n\
             [[tools]]\nid = 0\nkind = \"scalpel\"\nblade_length = 20.0\n",
            repo().join("data/sheet_100mm.obj").display().to_string()
        ),
    )
    .unwrap();
    let mut sim = Simulation::new(load_scene(&p).unwrap(), CutParameters::default()).unwrap();
    let n = sim.scene().objects()[0].nodes().len();

    // Far above the sheet: no contact, no contact nodes.
    for k in 0..3 {
        sim.set_tool_pose(0, pose(52.5, 40.0 + k as f32, 100.0)).unwrap();
        sim.step().unwrap();
        assert!(
            sim.scene().contact_nodes(0).is_empty(),
            "step {k}: contact nodes without contact"
        );
    }
    // The blade through the sheet, moved sideways (+y: pushes, the breaking force is out of
    // reach, so it never cuts): the held and hit nodes are the contact nodes.
    sim.reacquire_tools();
    let mut touched = 0;
    for k in 0..20 {
        sim.set_tool_pose(0, pose(52.5, 40.0 + 0.5 * k as f32, 10.0))
            .unwrap();
        sim.step().unwrap();
        let c = sim.scene().contact_nodes(0);
        assert!(
            c.windows(2).all(|w| w[0] < w[1]),
            "step {k}: contact nodes not sorted and unique"
        );
        assert!(
            c.iter().all(|&i| (i as usize) < n),
            "step {k}: contact node out of range"
        );
        assert!(c.len() < n, "step {k}: every node is a contact node");
        touched += !c.is_empty() as usize;
    }
    assert!(
        touched >= 10,
        "the pushing blade touched the sheet in only {touched} of 20 steps"
    );
    assert_eq!(sim.totals().primitives_cut, 0, "a sideways push cut");
    let _ = std::fs::remove_dir_all(&dir);
}
