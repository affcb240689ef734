use glam::Vec3;

use crate::dynamics::{DynamicsError, Integrator, IntegratorParameters};
use crate::mesh::VolumeBuilder;
use crate::pipeline::{Pipeline, Stage};
use crate::scene::Scene;
use crate::scene::procedural::tet_block;

fn scene(objects: usize) -> Scene {
    let mut s = Scene::new(Integrator::SemiImplicitEuler, IntegratorParameters::with_dt(1e-3));
    for k in 0..objects {
        let m = tet_block(3, 1.0);
        let mut o = VolumeBuilder::new(m.positions, m.tets)
            .density(1000.0)
            .build()
            .unwrap();
        for p in o.nodes_mut().positions_mut() {
            p.x += 2.0 * k as f32;
        }
        s.add_object(o);
    }
    s
}

#[test]
fn steps_advance_the_clock_and_time_the_dynamics_stage() {
    let mut s = scene(1);
    let mut p = Pipeline::new(2).unwrap();
    assert_eq!(p.threads(), 2);
    for i in 0..5 {
        let r = p.step(&mut s).unwrap();
        assert_eq!(r.step, i);
        assert_eq!(r.nodes_updated, s.objects()[0].nodes().len());
    }
    assert_eq!(s.steps(), 5);
    assert!((s.time() - 5e-3).abs() < 1e-9);
    assert_eq!(p.counters().steps, 5);
    assert_eq!(p.timers().steps(), 5);
    assert!(p.timers().total(Stage::Dynamics) > std::time::Duration::ZERO);
    assert!(p.timers().total(Stage::Dynamics) >= p.timers().max(Stage::Dynamics));
    let v = s.objects()[0].nodes().velocities()[0];
    assert!((v.z + 9.81 * 5e-3).abs() < 1e-4, "{v}");
}

#[test]
fn a_failed_step_restores_every_object_of_the_scene() {
    let mut s = scene(2);
    let mut p = Pipeline::new(1).unwrap();
    p.step(&mut s).unwrap();
    s.object_mut(1).unwrap().nodes_mut().velocities_mut()[3] = Vec3::new(0.0, f32::INFINITY, 0.0);
    let before: Vec<Vec<Vec3>> = s
        .objects()
        .iter()
        .map(|o| o.nodes().positions().to_vec())
        .collect();
    let vbefore = s.objects()[0].nodes().velocities().to_vec();
    match p.step(&mut s) {
        Err(DynamicsError::NonFinite {
            object: 1, step: 1, ..
        }) => {}
        other => panic!("{other:?}"),
    }
    for (o, b) in s.objects().iter().zip(&before) {
        assert_eq!(o.nodes().positions(), &b[..]);
    }
    assert_eq!(s.objects()[0].nodes().velocities(), &vbefore[..]);
    assert_eq!(s.steps(), 1);
    assert_eq!(p.counters().rejected_steps, 1);
}

#[test]
fn a_single_thread_pipeline_runs_every_integrator() {
    for integrator in Integrator::ALL {
        let mut s = scene(1);
        s.set_integrator(integrator);
        s.set_contact_nodes(0, vec![0, 1]);
        let mut p = Pipeline::new(1).unwrap();
        for _ in 0..3 {
            p.step(&mut s).unwrap();
        }
        s.objects()[0].assert_well_formed();
    }
}
