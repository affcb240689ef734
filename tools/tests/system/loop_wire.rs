//! The loop's wire feels the tissue through the whole simulation (`Simulation::step`
//! hands each tool its contacts before moving it): the polyp of `data/scenes/loop.toml`
//! made unbreakable holds the wire open when its springs are stiff and lets it close when
//! they are soft; the wire, the nodes and the force model stay finite when the loop is
//! thrown far away and back, and with a stalk of absurd stiffness.

use glam::{Quat, Vec3};
use incise_core::cut::CutParameters;
use incise_core::sim::scene_file::load_scene;
use incise_core::sim::{Pose, Simulation};

/// The polyp of `loop.toml` (stalk radius 7.5 mm, 25 mm tall) with an unbreakable
/// material of spring stiffness `stiffness`, and the 15 mm loop; no dynamics.
fn polyp_sim(name: &str, stiffness: f32) -> Simulation {
    let dir = std::env::temp_dir().join(format!("incise-loop-wire-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("scene.toml");
    std::fs::write(
        &p,
        format!(
            "[simulation]\nintegrator = \"implicit_euler_cg\"\ndt = 0.001\ngravity = [0.0, 0.0, 0.0]\n\n\
             [[objects]]\nname = \"polyp\"\n\
             generator = {{ kind = \"polyp\", outer = 50.0, radius = 7.5, height = 25.0, segments = 40 }}\n\
             kind = \"surface\"\ndensity = 1.0e-4\n\
             material = {{ stiffness = {stiffness:?}, damping = 0.002, breaking_force = 1.0e9 }}\n\
             fixed = [{{ min = [-51.0, -51.0, -1.0], max = [-45.0, 51.0, 1.0] }}, {{ min = [45.0, -51.0, -1.0], max = [51.0, 51.0, 1.0] }}]\n\n\
             [[tools]]\nname = \"loop\"\nkind = \"loop\"\nloop_radius = 15.0\n"
        ),
    )
    .unwrap();
    let mut sim = Simulation::new(load_scene(&p).unwrap(), CutParameters::default()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    sim.set_dynamics(false);
    sim
}

fn at(z: f32) -> Pose {
    Pose {
        position: Vec3::new(0.0, 0.0, z),
        orientation: Quat::IDENTITY,
    }
}

fn assert_finite(sim: &Simulation, what: &str) {
    let w = sim.tool(0).unwrap().wire().unwrap();
    assert!(
        w.positions.iter().chain(&w.velocities).all(|p| p.is_finite()),
        "{what}: wire {w:?}"
    );
    let n = sim.scene().objects()[0].nodes();
    assert!(n.positions().iter().all(|p| p.is_finite()), "{what}: nodes");
    let f = sim.force(0).unwrap();
    assert!(
        f.f0.iter().chain(&f.k).all(|c| c.is_finite()),
        "{what}: force {f:?}"
    );
}

/// Draws the loop tight round the stalk at z = 13 mm over 300 steps and holds it for
/// 100; returns the wire's mean distance from the axis.
fn close(sim: &mut Simulation) -> f32 {
    for i in 0..=400 {
        sim.set_tool_pose(0, at(13.05)).unwrap();
        sim.set_tool_jaw(0, (1.0 - i as f32 / 300.0).max(0.0)).unwrap();
        sim.step().unwrap();
        assert_finite(sim, &format!("closing, step {i}"));
    }
    let w = &sim.tool(0).unwrap().wire().unwrap().positions;
    w.iter().map(|p| p.truncate().length()).sum::<f32>() / w.len() as f32
}

#[test]
fn through_the_simulation_a_stiff_stalk_holds_the_wire_open() {
    let mut stiff = polyp_sim("stiff", 1.0e3);
    let r_stiff = close(&mut stiff);
    let mut soft = polyp_sim("soft", 1.0e-3);
    let r_soft = close(&mut soft);
    eprintln!("wire radius: stiff stalk {r_stiff} mm, soft stalk {r_soft} mm");
    // Drawn tight the wire's rest radius is 2 % of 15 mm = 0.3 mm.
    assert!(r_stiff > 5.0, "stiff stalk (radius 7.5 mm): wire at {r_stiff} mm");
    assert!(
        r_stiff > 2.0 * r_soft,
        "stiff {r_stiff} mm against soft {r_soft} mm"
    );
    for sim in [&stiff, &soft] {
        assert_eq!(sim.totals().primitives_cut, 0, "unbreakable");
    }
}

#[test]
fn the_wire_stays_finite_when_thrown_far_away_and_back_and_on_an_absurdly_stiff_stalk() {
    let mut sim = polyp_sim("absurd", 1.0e12);
    close(&mut sim);
    // Thrown a kilometre away in one step, a jaw far outside its range, and back.
    for (k, (z, jaw)) in [(1.0e6, 1.0e6), (-1.0e6, -1.0e6), (13.05, 0.0), (13.05, 1.0)]
        .into_iter()
        .enumerate()
    {
        sim.set_tool_pose(0, at(z)).unwrap();
        sim.set_tool_jaw(0, jaw).unwrap();
        for _ in 0..5 {
            sim.step().unwrap();
            assert_finite(&sim, &format!("jump {k}"));
        }
    }
    sim.finish();
    sim.scene().objects()[0].check_well_formed().unwrap();
}
