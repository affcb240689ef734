//! A blade embedded in a volume, in the simulation with dynamics: a scalpel cut into a
//! tet block and then moved sideways pushes the tissue ahead of it (the interior nodes
//! in its path are carried along, the force opposes the motion, at most the breaking
//! force) and cuts nothing; the block stays well formed and conforming, mass conserved.

use std::path::PathBuf;

use glam::{Quat, Vec3};
use incise_core::cut::{CutParameters, check_conforming_volume};
use incise_core::sim::scene_file::load_scene;
use incise_core::sim::{Pose, Simulation};
use incise_core::tool::EdgeMode;

use crate::common::scratch_file;

const BREAKING: f32 = 0.5;

/// A 6×6×6 tet block ([0, 1]³) held along its bottom face, one scalpel whose blade
/// (0.8 long) reaches from z = 1.3 down to z = 0.5, halfway into the block.
fn scene() -> PathBuf {
    let s = format!(
        "[simulation]\nintegrator = \"semi_implicit_euler\"\ndt = 0.001\ngravity = [0.0, 0.0, 0.0]\n\
         viscous_drag = 20.0\n\n[[objects]]\nname = \"block\"\n\
         generator = {{ kind = \"block\", n = 6, size = 1.0 }}\nkind = \"volume\"\n\
         material = {{ stiffness = 10.0, damping = 0.01, breaking_force = {BREAKING} }}\n\
         fixed = [{{ min = [-1.0, -1.0, -1.0], max = [2.0, 2.0, 0.01] }}]\n\n\
         [[tools]]\nname = \"scalpel\"\nkind = \"scalpel\"\nblade_length = 0.8\n"
    );
    let p = scratch_file("embedded_push", "block.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// Moves the tool from `a` to `b` in `steps` steps; returns the force model's F0 and the
/// mode of the blade after each.
fn stroke(sim: &mut Simulation, id: u32, a: Vec3, b: Vec3, steps: usize) -> Vec<(Vec3, EdgeMode)> {
    (1..=steps)
        .map(|i| {
            let p = a.lerp(b, i as f32 / steps as f32);
            sim.set_tool_pose(
                id,
                Pose {
                    position: p,
                    orientation: Quat::IDENTITY,
                },
            )
            .unwrap();
            sim.step().unwrap();
            let f = Vec3::from_array(sim.force(id).unwrap().f0);
            (f, sim.contact(id, 0).unwrap().mode(0))
        })
        .collect()
}

#[test]
fn an_embedded_scalpel_moved_sideways_pushes_and_cuts_nothing_under_dynamics() {
    let mut sim = Simulation::new(load_scene(&scene()).unwrap(), CutParameters::default()).unwrap();
    let id = sim.tool_ids()[0];
    let (m0, v0) = {
        let o = &sim.scene().objects()[0];
        (o.total_mass(), o.rest_measure())
    };
    // Cut in along +x (the cutting direction) to the middle, 0.6 s.
    let (entry, inside) = (Vec3::new(-0.1, 0.53, 1.3), Vec3::new(0.47, 0.53, 1.3));
    let cut_in = stroke(&mut sim, id, entry, inside, 600);
    assert!(cut_in.iter().any(|s| s.1 == EdgeMode::Cut), "the blade cuts in");
    let hits_in = sim.tool_stats(id).unwrap().cut_hits;
    assert!(hits_in > 0);
    // Then sideways (+y) by almost two tet edges in 0.3 s.
    let to = inside + Vec3::new(0.0, 0.3, 0.0);
    let side = stroke(&mut sim, id, inside, to, 300);
    assert_eq!(
        sim.tool_stats(id).unwrap().cut_hits,
        hits_in,
        "the sideways stroke cut"
    );
    assert!(side.iter().all(|s| s.1 != EdgeMode::Cut));
    let pushing = side.iter().filter(|s| s.1 == EdgeMode::Push).count();
    assert!(pushing >= 270, "pushing in {pushing} of 300 steps");
    // Past the first steps (the force model follows the contact smoothly), the force
    // opposes the motion, and never exceeds the breaking force.
    for (i, (f, _)) in side.iter().enumerate() {
        assert!(f.length() <= BREAKING * (1.0 + 1e-4), "step {i}: {f}");
        if i >= 30 {
            assert!(f.y < -0.05 * BREAKING, "step {i}: {f}");
        }
    }
    let o = &sim.scene().objects()[0];
    let x = o.nodes().positions();
    // The interior nodes near the blade's path (under the top face, above its tip: the
    // boundary push alone never sees them) were carried along: the dynamics pulls the
    // held nodes back between the steps, but they follow the blade. Measured: a mean
    // 0.089 along +y, against 0.033 when only the boundary is pushed.
    let r = o.nodes().rest_positions();
    let in_path: Vec<usize> = (0..r.len())
        .filter(|&n| {
            let p = r[n];
            (p.x - inside.x).abs() < 0.15 && p.y > inside.y && p.y < to.y - 0.05 && p.z > 0.55 && p.z < 0.95
        })
        .collect();
    assert!(in_path.len() >= 4, "{}", in_path.len());
    let dy = in_path.iter().map(|&n| x[n].y - r[n].y).sum::<f32>() / in_path.len() as f32;
    assert!(dy > 0.06, "the tissue in the path moved {dy} on average");
    let inverted = o
        .tets()
        .unwrap()
        .iter()
        .filter(|(_, t)| {
            let [a, b, c, d] = t.map(|n| x[n as usize]);
            (b - a).dot((c - a).cross(d - a)) <= 0.0
        })
        .count();
    println!(
        "inverted tets after the sideways stroke: {inverted} of {}",
        o.tets().unwrap().len()
    );
    sim.finish();
    let o = &sim.scene().objects()[0];
    o.assert_well_formed();
    check_conforming_volume(o).unwrap();
    assert!(((o.total_mass() - m0) / m0).abs() < 1e-5);
    assert!(((o.rest_measure() - v0) / v0).abs() < 1e-5);
}
