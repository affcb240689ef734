//! Extremes: stiffness 1e-3..1e7, time steps past the explicit limits,
//! masses of 1e-9, zero rest lengths, a fully fixed mesh, an empty mesh, a single node.
//! None may panic; a diverging step is reported and leaves the state as it was.

use glam::Vec3;

use super::{block, hanging, pool};
use crate::dynamics::*;
use crate::mesh::{DeformableObject, VolumeBuilder};

/// Steps `obj` up to `steps` times; returns the first error, after checking that the
/// rejected step left positions and velocities untouched.
fn try_run(obj: &mut DeformableObject, integrator: Integrator, dt: f32, steps: u64) -> Option<DynamicsError> {
    let params = IntegratorParameters::with_dt(dt);
    let p = pool(2);
    let mut ws = DynamicsWorkspace::new();
    for step in 0..steps {
        let (x, v) = (
            obj.nodes().positions().to_vec(),
            obj.nodes().velocities().to_vec(),
        );
        let input = StepInput {
            integrator,
            parameters: &params,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            contacts: &[],
            step,
            object: 0,
        };
        if let Err(e) = step_object(obj, &input, &mut ws, &p) {
            assert_eq!(
                obj.nodes().positions(),
                &x[..],
                "{integrator}: rejected step moved nodes"
            );
            assert_eq!(obj.nodes().velocities(), &v[..]);
            return Some(e);
        }
        assert!(
            obj.nodes().positions().iter().all(|p| p.is_finite()),
            "{integrator}: silent non-finite"
        );
    }
    None
}

#[test]
fn stiffness_from_1e_minus_3_to_1e7_never_panics_and_implicit_stays_finite() {
    for k in [1e-3f32, 1.0, 1e3, 1e5, 1e7] {
        let base = hanging(block(2, k, 0.01 * k.sqrt()));
        for integrator in Integrator::ALL {
            let mut o = base.clone();
            let r = try_run(&mut o, integrator, 1e-3, 40);
            if integrator.is_implicit() || integrator.is_quasi_static() || k <= 1e3 {
                assert!(r.is_none(), "k = {k}, {integrator}: {r:?}");
            }
            o.assert_well_formed();
        }
    }
}

#[test]
fn time_steps_at_and_past_the_explicit_limit_are_reported_as_diverged() {
    // Block of k = 1e4, masses ~ 1e3 / 64 / ... : explicit limits ~ 1e-2 s; 0.5 s is far past.
    let base = hanging(block(2, 1e4, 0.0));
    for integrator in Integrator::ALL.into_iter().filter(|i| i.is_explicit()) {
        let mut o = base.clone();
        let e = try_run(&mut o, integrator, 0.5, 400);
        assert!(
            matches!(e, Some(DynamicsError::NonFinite { .. })),
            "{integrator}: {e:?}"
        );
    }
    for integrator in [Integrator::ImplicitEulerCg, Integrator::ImplicitEulerCholesky] {
        let mut o = base.clone();
        assert!(try_run(&mut o, integrator, 0.5, 50).is_none(), "{integrator}");
    }
}

#[test]
fn nano_gram_masses_diverge_explicitly_and_stay_finite_implicitly() {
    let mut base = hanging(block(2, 1e3, 0.0));
    let m = vec![1e-9f32; base.nodes().len()];
    base.nodes_mut().set_masses(&m);
    let mut o = base.clone();
    assert!(try_run(&mut o, Integrator::SemiImplicitEuler, 1e-3, 100).is_some());
    for integrator in [
        Integrator::ImplicitEulerCg,
        Integrator::ImplicitEulerCholesky,
        Integrator::QuasiStatic,
    ] {
        let mut o = base.clone();
        let r = try_run(&mut o, integrator, 1e-3, 20);
        assert!(r.is_none(), "{integrator}: {r:?}");
    }
}

#[test]
fn zero_rest_length_and_coincident_nodes_give_no_nan() {
    let mut o = block(2, 1e3, 1.0);
    o.springs_mut()
        .rest_lengths_mut()
        .iter_mut()
        .for_each(|l| *l = 0.0);
    // Two nodes on top of each other: a zero-length spring between them.
    let p0 = o.nodes().positions()[0];
    o.nodes_mut().positions_mut()[1] = p0;
    for integrator in Integrator::ALL {
        let mut oo = o.clone();
        let r = try_run(&mut oo, integrator, 1e-4, 10);
        assert!(r.is_none(), "{integrator}: {r:?}");
    }
}

#[test]
fn a_fully_fixed_mesh_does_not_move() {
    let mut o = block(2, 1e3, 1.0);
    o.fix_nodes_where(|_| true);
    let x = o.nodes().positions().to_vec();
    for integrator in Integrator::ALL {
        let mut oo = o.clone();
        assert!(try_run(&mut oo, integrator, 1e-3, 5).is_none(), "{integrator}");
        assert_eq!(oo.nodes().positions(), &x[..], "{integrator}");
    }
}

#[test]
fn an_empty_mesh_and_a_single_node_step_cleanly() {
    let empty = VolumeBuilder::new(vec![], vec![]).build().unwrap();
    let mut single = VolumeBuilder::new(vec![Vec3::ONE], vec![]).build().unwrap();
    for integrator in Integrator::ALL {
        let mut e = empty.clone();
        assert!(try_run(&mut e, integrator, 1e-3, 3).is_none(), "{integrator}");
        // A massless single node is immobile.
        let mut s = single.clone();
        assert!(try_run(&mut s, integrator, 1e-3, 3).is_none(), "{integrator}");
        assert_eq!(s.nodes().positions()[0], Vec3::ONE);
    }
    // With a mass it falls freely.
    single.nodes_mut().set_mass(crate::ids::NodeId(0), 1.0);
    assert!(try_run(&mut single, Integrator::SemiImplicitEuler, 1e-2, 10).is_none());
    assert!((single.nodes().velocities()[0].z + 0.981).abs() < 1e-4);
}
