use glam::Vec3;

use crate::dynamics::*;
use crate::ids::NodeId;
use crate::mesh::{DeformableObject, NodeFlags, SpringMaterial, SurfaceBuilder, VolumeBuilder};
use crate::scene::procedural::{sheet, tet_block};

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn block(n: usize, stiffness: f32, damping: f32) -> DeformableObject {
    let m = tet_block(n, 1.0);
    VolumeBuilder::new(m.positions, m.tets)
        .material(SpringMaterial {
            stiffness,
            damping,
            ..Default::default()
        })
        .density(1000.0)
        .build()
        .unwrap()
}

/// Fixes the nodes at z = 0 and stretches the rest along z by 10 % (so it moves).
fn hanging(mut obj: DeformableObject) -> DeformableObject {
    obj.fix_nodes_where(|p| p.z < 1e-6);
    for p in obj.nodes_mut().positions_mut() {
        p.z *= 1.1;
        p.x += 0.01 * p.y;
    }
    obj
}

fn run(
    obj: &mut DeformableObject,
    integrator: Integrator,
    params: &IntegratorParameters,
    steps: u64,
    pool: &rayon::ThreadPool,
) -> Result<(), DynamicsError> {
    let mut ws = DynamicsWorkspace::new();
    for step in 0..steps {
        let input = StepInput {
            integrator,
            parameters: params,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            contacts: &[],
            step,
            object: 0,
        };
        step_object(obj, &input, &mut ws, pool)?;
    }
    Ok(())
}

fn bits(obj: &DeformableObject) -> Vec<[u32; 3]> {
    obj.nodes()
        .positions()
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

#[test]
fn one_and_two_threads_give_the_same_bits_after_twenty_steps() {
    let base = hanging(block(7, 1e3, 1.0));
    let (p1, p2) = (pool(1), pool(2));
    for method in [ForceAccumulation::NodeGather, ForceAccumulation::SpringScratch] {
        for integrator in [
            Integrator::SemiImplicitEuler,
            Integrator::Rk4,
            Integrator::ImplicitEulerCg,
        ] {
            let params = IntegratorParameters {
                dt: 1e-3,
                force_accumulation: method,
                ..Default::default()
            };
            let (mut a, mut b) = (base.clone(), base.clone());
            run(&mut a, integrator, &params, 20, &p1).unwrap();
            run(&mut b, integrator, &params, 20, &p2).unwrap();
            assert_eq!(bits(&a), bits(&b), "{integrator} {method:?}");
            assert_ne!(bits(&a), bits(&base));
        }
    }
}

#[test]
fn node_gather_and_spring_scratch_agree() {
    let obj = hanging(block(5, 1e3, 2.0));
    let n = obj.nodes().len();
    let v: Vec<Vec3> = (0..n).map(|i| Vec3::new(0.01 * i as f32, 0.0, -0.02)).collect();
    let model = ForceModel::new(
        obj.springs(),
        obj.topology().node_springs(),
        obj.nodes().masses(),
        Vec3::new(0.0, 0.0, -9.81),
        0.1,
    );
    let p = pool(2);
    let mut fa = vec![Vec3::ZERO; n];
    let mut fb = vec![Vec3::ZERO; n];
    let mut scratch = ForceScratch::new();
    let x = obj.nodes().positions();
    accumulate_forces(
        &model,
        ForceRun {
            method: ForceAccumulation::NodeGather,
            pool: &p,
        },
        x,
        &v,
        &mut fa,
        &mut scratch,
        |_, _, _, _| true,
    );
    accumulate_forces(
        &model,
        ForceRun {
            method: ForceAccumulation::SpringScratch,
            pool: &p,
        },
        x,
        &v,
        &mut fb,
        &mut scratch,
        |_, _, _, _| true,
    );
    let scale = fa.iter().map(|f| f.length()).fold(0.0, f32::max);
    for i in 0..n {
        assert!(
            (fa[i] - fb[i]).length() <= 1e-5 * scale,
            "node {i}: {} vs {}",
            fa[i],
            fb[i]
        );
    }
}

#[test]
fn spring_forces_conserve_momentum() {
    let mut obj = block(4, 1e4, 3.0);
    for (i, p) in obj.nodes_mut().positions_mut().iter_mut().enumerate() {
        *p += Vec3::new((i % 7) as f32, (i % 3) as f32, (i % 5) as f32) * 0.01;
    }
    let n = obj.nodes().len();
    let v: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(0.0, 0.1 * (i % 4) as f32, 0.0))
        .collect();
    let model = ForceModel::new(
        obj.springs(),
        obj.topology().node_springs(),
        obj.nodes().masses(),
        Vec3::ZERO,
        0.0,
    );
    let mut f = vec![Vec3::ZERO; n];
    accumulate_forces(
        &model,
        ForceRun {
            method: ForceAccumulation::NodeGather,
            pool: &pool(1),
        },
        obj.nodes().positions(),
        &v,
        &mut f,
        &mut ForceScratch::new(),
        |_, _, _, _| true,
    );
    let sum: glam::DVec3 = f.iter().map(|f| f.as_dvec3()).sum();
    let mag: f64 = f.iter().map(|f| f.as_dvec3().length()).sum();
    assert!(mag > 1.0);
    assert!(sum.length() <= 1e-5 * mag, "net force {sum} of total {mag}");
}

#[test]
fn an_unstretched_free_block_falls_with_gravity() {
    let mut obj = block(3, 1e3, 1.0);
    let params = IntegratorParameters::with_dt(1e-3);
    for integrator in [
        Integrator::ExplicitEuler,
        Integrator::SemiImplicitEuler,
        Integrator::Rk2,
        Integrator::Rk4,
        Integrator::ImplicitEulerCg,
        Integrator::ImplicitEulerCholesky,
    ] {
        let mut o = obj.clone();
        run(&mut o, integrator, &params, 100, &pool(1)).unwrap();
        for v in o.nodes().velocities() {
            assert!((v.z + 9.81 * 0.1).abs() < 1e-3, "{integrator}: {v}");
            assert!(v.x.abs() < 1e-4 && v.y.abs() < 1e-4);
        }
    }
    run(&mut obj, Integrator::SemiImplicitEuler, &params, 1, &pool(1)).unwrap();
}

#[test]
fn fixed_nodes_never_move_under_any_integrator() {
    let base = hanging(block(3, 1e3, 1.0));
    let fixed: Vec<usize> = (0..base.nodes().len())
        .filter(|&i| base.nodes().is_fixed(NodeId::new(i)))
        .collect();
    assert!(!fixed.is_empty());
    for integrator in Integrator::ALL {
        let mut o = base.clone();
        run(
            &mut o,
            integrator,
            &IntegratorParameters::with_dt(1e-3),
            30,
            &pool(2),
        )
        .unwrap();
        for &i in &fixed {
            assert_eq!(
                o.nodes().positions()[i],
                base.nodes().positions()[i],
                "{integrator}"
            );
        }
        assert!(o.nodes().positions().iter().all(|p| p.is_finite()));
        assert_ne!(bits(&o), bits(&base), "{integrator} moved nothing");
    }
}

#[test]
fn rk4_conserves_energy_of_an_undamped_oscillating_block() {
    let mut obj = block(3, 1e3, 0.0);
    for p in obj.nodes_mut().positions_mut() {
        p.z *= 1.1;
    }
    let energy = |o: &DeformableObject| {
        let m = ForceModel::new(
            o.springs(),
            o.topology().node_springs(),
            o.nodes().masses(),
            Vec3::ZERO,
            0.0,
        );
        total_energy(&m, o.nodes().positions(), o.nodes().velocities())
    };
    let e0 = energy(&obj);
    let mut ws = DynamicsWorkspace::new();
    let params = IntegratorParameters::with_dt(2e-4);
    let p = pool(1);
    let mut max_dev = 0.0f64;
    for step in 0..500 {
        let input = StepInput {
            integrator: Integrator::Rk4,
            parameters: &params,
            gravity: Vec3::ZERO,
            contacts: &[],
            step,
            object: 0,
        };
        step_object(&mut obj, &input, &mut ws, &p).unwrap();
        max_dev = max_dev.max((energy(&obj) - e0).abs() / e0);
    }
    assert!(e0 > 0.0);
    assert!(max_dev < 1e-3, "energy drift {max_dev}");
}

#[test]
fn explicit_euler_diverges_where_implicit_euler_stays_stable() {
    // Stiff: k = 1e6 with node masses ~ 0.4, dt = 5e-3 is ~ 10x the explicit limit.
    let base = hanging(block(3, 1e6, 10.0));
    let params = IntegratorParameters::with_dt(5e-3);
    let p = pool(2);
    for integrator in [
        Integrator::ExplicitEuler,
        Integrator::SemiImplicitEuler,
        Integrator::Rk2,
        Integrator::Rk4,
    ] {
        let mut o = base.clone();
        let mut ws = DynamicsWorkspace::new();
        let mut failed = None;
        for step in 0..2000 {
            let before = bits(&o);
            let vbefore = o.nodes().velocities().to_vec();
            let input = StepInput {
                integrator,
                parameters: &params,
                gravity: Vec3::ZERO,
                contacts: &[],
                step,
                object: 0,
            };
            if let Err(e) = step_object(&mut o, &input, &mut ws, &p) {
                assert_eq!(bits(&o), before, "rejected step changed positions");
                assert_eq!(o.nodes().velocities(), &vbefore[..]);
                failed = Some(e);
                break;
            }
        }
        match failed {
            Some(DynamicsError::NonFinite {
                object: 0,
                node,
                step,
                ..
            }) => {
                assert!((node as usize) < o.nodes().len());
                assert!(step > 0);
            }
            other => panic!("{integrator} should diverge, got {other:?}"),
        }
        o.assert_well_formed();
    }
    for integrator in [Integrator::ImplicitEulerCg, Integrator::ImplicitEulerCholesky] {
        let mut o = base.clone();
        run(&mut o, integrator, &params, 100, &p).unwrap();
        let max = o
            .nodes()
            .positions()
            .iter()
            .map(|p| p.length())
            .fold(0.0, f32::max);
        assert!(max < 3.0, "{integrator} blew up: {max}");
        let vmax = o
            .nodes()
            .velocities()
            .iter()
            .map(|v| v.length())
            .fold(0.0, f32::max);
        assert!(vmax < 1.0, "{integrator}: velocity {vmax}");
    }
}

#[test]
fn cg_and_cholesky_give_the_same_step() {
    let base = hanging(block(4, 1e4, 5.0));
    let params = IntegratorParameters {
        dt: 1e-2,
        cg_tolerance: 1e-7,
        cg_max_iterations: 2000,
        ..Default::default()
    };
    let (mut a, mut b) = (base.clone(), base.clone());
    run(&mut a, Integrator::ImplicitEulerCg, &params, 1, &pool(1)).unwrap();
    run(&mut b, Integrator::ImplicitEulerCholesky, &params, 1, &pool(1)).unwrap();
    let scale = base
        .nodes()
        .velocities()
        .iter()
        .chain(b.nodes().velocities())
        .map(|v| v.length())
        .fold(0.0, f32::max);
    assert!(scale > 1e-3);
    for (va, vb) in a.nodes().velocities().iter().zip(b.nodes().velocities()) {
        assert!((*va - *vb).length() <= 1e-3 * scale, "{va} vs {vb}");
    }
}

#[test]
fn cholesky_symbolic_factorization_is_reused_until_the_epoch_changes() {
    let mut obj = hanging(block(3, 1e4, 1.0));
    let params = IntegratorParameters::with_dt(1e-2);
    let p = pool(1);
    let mut ws = DynamicsWorkspace::new();
    let step = |obj: &mut DeformableObject, ws: &mut DynamicsWorkspace, i| {
        let input = StepInput {
            integrator: Integrator::ImplicitEulerCholesky,
            parameters: &params,
            gravity: Vec3::ZERO,
            contacts: &[],
            step: i,
            object: 0,
        };
        step_object(obj, &input, ws, &p).unwrap()
    };
    assert!(!step(&mut obj, &mut ws, 0).symbolic_reused);
    assert!(step(&mut obj, &mut ws, 1).symbolic_reused);
    assert!(step(&mut obj, &mut ws, 2).symbolic_reused);
    assert_eq!(ws.symbolic_factorizations(), 1);
    obj.rebuild_topology();
    assert!(!step(&mut obj, &mut ws, 3).symbolic_reused);
    assert!(step(&mut obj, &mut ws, 4).symbolic_reused);
    assert_eq!(ws.symbolic_factorizations(), 2);
    // A change of the fixed set changes the system's unknowns: rebuilt too.
    obj.nodes_mut().set_flags(NodeId::new(40), NodeFlags::FIXED, true);
    assert!(!step(&mut obj, &mut ws, 5).symbolic_reused);
    assert_eq!(ws.symbolic_factorizations(), 3);
}

#[test]
fn ordered_quasi_static_updates_only_nodes_near_the_contact() {
    let mut obj = block(8, 1e3, 0.0);
    obj.fix_nodes_where(|p| p.z < 1e-6);
    // Push one top node down: the contact.
    let top = (0..obj.nodes().len())
        .max_by(|&a, &b| {
            let (pa, pb) = (obj.nodes().positions()[a], obj.nodes().positions()[b]);
            (pa.z - (pa.x - 0.5).abs() - (pa.y - 0.5).abs())
                .total_cmp(&(pb.z - (pb.x - 0.5).abs() - (pb.y - 0.5).abs()))
        })
        .unwrap();
    obj.nodes_mut().positions_mut()[top].z -= 0.05;
    let params = IntegratorParameters {
        quasi_static_threshold: 1e-3,
        quasi_static_iterations: 3,
        ..Default::default()
    };
    let mut ws = DynamicsWorkspace::new();
    let contacts = [top as u32];
    let input = StepInput {
        integrator: Integrator::OrderedQuasiStatic,
        parameters: &params,
        gravity: Vec3::ZERO,
        contacts: &contacts,
        step: 0,
        object: 0,
    };
    let before = obj.nodes().positions().to_vec();
    let r = step_object(&mut obj, &input, &mut ws, &pool(1)).unwrap();
    let moved = (0..before.len())
        .filter(|&i| obj.nodes().positions()[i] != before[i])
        .count();
    assert!(r.nodes_updated > 1, "{r:?}");
    assert!(
        r.nodes_updated < obj.nodes().len() / 4,
        "updated {} of {}",
        r.nodes_updated,
        obj.nodes().len()
    );
    assert_eq!(moved, r.nodes_updated);
    // With a zero threshold it spreads to every mobile node.
    let params0 = IntegratorParameters {
        quasi_static_threshold: 0.0,
        quasi_static_iterations: 1,
        ..params
    };
    let input0 = StepInput {
        parameters: &params0,
        ..input
    };
    let r0 = step_object(&mut obj, &input0, &mut ws, &pool(1)).unwrap();
    let mobile = obj.nodes().inv_masses().iter().filter(|&&w| w > 0.0).count();
    assert_eq!(r0.nodes_updated, mobile);
}

#[test]
fn quasi_static_methods_reach_the_static_equilibrium() {
    let m = sheet(6, 6, 1.0, 1.0);
    let mut obj = SurfaceBuilder::new(m.positions, m.triangles)
        .material(SpringMaterial {
            stiffness: 1e3,
            damping: 0.0,
            ..Default::default()
        })
        .build()
        .unwrap();
    obj.fix_nodes_where(|p| p.y > 1.0 - 1e-6);
    for integrator in [Integrator::QuasiStatic, Integrator::OrderedQuasiStatic] {
        let mut o = obj.clone();
        let params = IntegratorParameters {
            quasi_static_iterations: 50,
            ..Default::default()
        };
        let mut ws = DynamicsWorkspace::new();
        for step in 0..60 {
            let input = StepInput {
                integrator,
                parameters: &params,
                gravity: Vec3::new(0.0, -9.81, 0.0),
                contacts: &[],
                step,
                object: 0,
            };
            step_object(&mut o, &input, &mut ws, &pool(2)).unwrap();
        }
        let model = ForceModel::new(
            o.springs(),
            o.topology().node_springs(),
            o.nodes().masses(),
            Vec3::new(0.0, -9.81, 0.0),
            0.0,
        );
        let n = o.nodes().len();
        let mut f = vec![Vec3::ZERO; n];
        accumulate_forces(
            &model,
            ForceRun {
                method: ForceAccumulation::NodeGather,
                pool: &pool(1),
            },
            o.nodes().positions(),
            &vec![Vec3::ZERO; n],
            &mut f,
            &mut ForceScratch::new(),
            |_, _, _, _| true,
        );
        let weight = 9.81 * o.total_mass() as f32 / n as f32;
        let resid = (0..n)
            .filter(|&i| o.nodes().inv_masses()[i] > 0.0)
            .map(|i| f[i].length())
            .fold(0.0, f32::max);
        assert!(
            resid < 1e-2 * weight,
            "{integrator}: residual {resid} vs node weight {weight}"
        );
        let sag = obj
            .nodes()
            .positions()
            .iter()
            .zip(o.nodes().positions())
            .map(|(a, b)| a.y - b.y)
            .fold(0.0, f32::max);
        assert!(sag > 1e-4, "{integrator}: the sheet did not sag ({sag})");
    }
}

#[test]
fn non_finite_state_is_rejected_naming_node_and_step() {
    let mut obj = block(3, 1e3, 1.0);
    let params = IntegratorParameters::with_dt(1e-3);
    let p = pool(2);
    for integrator in Integrator::ALL {
        let mut o = obj.clone();
        run(&mut o, integrator, &params, 3, &p).unwrap();
        o.nodes_mut().velocities_mut()[0] = Vec3::new(f32::NAN, 0.0, 0.0);
        let before = o.nodes().positions().to_vec();
        let mut ws = DynamicsWorkspace::new();
        let input = StepInput {
            integrator,
            parameters: &params,
            gravity: Vec3::ZERO,
            contacts: &[],
            step: 3,
            object: 2,
        };
        match step_object(&mut o, &input, &mut ws, &p) {
            Err(DynamicsError::NonFinite {
                object: 2,
                node: 0,
                step: 3,
                ..
            }) => {}
            Err(DynamicsError::SolverFailed { step: 3, .. }) if integrator.is_implicit() => {}
            // Quasi-static methods ignore velocities and reset them: the NaN is cleared.
            Ok(_) if integrator.is_quasi_static() => continue,
            other => panic!("{integrator}: {other:?}"),
        }
        assert_eq!(o.nodes().positions(), &before[..]);
    }
    obj.nodes_mut().positions_mut()[5].y = f32::INFINITY;
    let input = StepInput {
        integrator: Integrator::QuasiStatic,
        parameters: &params,
        gravity: Vec3::ZERO,
        contacts: &[],
        step: 9,
        object: 0,
    };
    let e = step_object(&mut obj, &input, &mut DynamicsWorkspace::new(), &p).unwrap_err();
    assert!(matches!(e, DynamicsError::NonFinite { step: 9, .. }), "{e}");
}

#[test]
fn invalid_parameters_are_reported() {
    let mut obj = block(1, 1e3, 1.0);
    for params in [
        IntegratorParameters::with_dt(0.0),
        IntegratorParameters::with_dt(f32::NAN),
        IntegratorParameters {
            cg_tolerance: -1.0,
            ..Default::default()
        },
    ] {
        let input = StepInput {
            integrator: Integrator::Rk4,
            parameters: &params,
            gravity: Vec3::ZERO,
            contacts: &[],
            step: 0,
            object: 0,
        };
        let e = step_object(&mut obj, &input, &mut DynamicsWorkspace::new(), &pool(1)).unwrap_err();
        assert!(matches!(e, DynamicsError::InvalidParameter { .. }), "{e}");
    }
}

#[test]
fn integrator_names_round_trip_through_from_str() {
    for i in Integrator::ALL {
        assert_eq!(i.name().parse::<Integrator>().unwrap(), i);
    }
    assert!("leapfrog".parse::<Integrator>().is_err());
    assert_eq!(
        "Semi-Implicit-Euler".parse::<Integrator>().unwrap(),
        Integrator::SemiImplicitEuler
    );
}

mod extremes;

/// A block with every node displaced and moving, so every spring is stretched and damped.
fn perturbed(n: usize) -> (DeformableObject, Vec<Vec3>) {
    let mut obj = block(n, 1e3, 2.0);
    for (i, p) in obj.nodes_mut().positions_mut().iter_mut().enumerate() {
        *p += Vec3::new((i % 7) as f32, (i % 3) as f32, (i % 5) as f32) * 0.013;
    }
    let v = (0..obj.nodes().len())
        .map(|i| Vec3::new(0.01 * (i % 9) as f32, -0.02 * (i % 4) as f32, 0.005))
        .collect();
    (obj, v)
}

#[test]
fn signed_incidence_splits_each_row_by_end_keeping_the_csr_order() {
    let (obj, _) = perturbed(3);
    let (csr, ends) = (obj.topology().node_springs(), obj.springs().endpoints());
    let mut signed = SignedIncidence::new();
    assert!(signed_incidence(csr, ends, &mut signed));
    assert_eq!(signed.springs().len(), csr.items().len());
    assert_eq!(signed.split().len(), csr.rows());
    let mut both = 0;
    for i in 0..csr.rows() {
        let (a, m, b) = (
            csr.offsets()[i] as usize,
            signed.split()[i] as usize,
            csr.offsets()[i + 1] as usize,
        );
        assert!(a <= m && m <= b, "row {i}");
        let iu = i as u32;
        // First the springs node i is the first end of, then the others, each in CSR order.
        let first: Vec<u32> = csr
            .row(i)
            .iter()
            .copied()
            .filter(|&s| ends[s as usize][0] == iu)
            .collect();
        let second: Vec<u32> = csr
            .row(i)
            .iter()
            .copied()
            .filter(|&s| ends[s as usize][1] == iu)
            .collect();
        assert_eq!(&signed.springs()[a..m], &first[..], "row {i}");
        assert_eq!(&signed.springs()[m..b], &second[..], "row {i}");
        both += usize::from(!first.is_empty() && !second.is_empty());
    }
    assert!(both > 0, "some rows have springs of both ends");
    // A CSR that does not belong to these springs is refused, not mis-signed.
    let mut wrong = ends.to_vec();
    wrong[0] = [wrong[0][1] + 1, wrong[0][1] + 2];
    assert!(!signed_incidence(csr, &wrong, &mut signed));
    assert!(signed.springs().is_empty() && signed.split().is_empty());
}

#[test]
fn spring_scratch_variants_give_the_same_bits_and_match_a_brute_force_sum() {
    // 13³ cubes: 2744 nodes, 11 tiles of the windowed pass, several tasks per thread count.
    let (obj, v) = perturbed(13);
    let n = obj.nodes().len();
    let x = obj.nodes().positions();
    let g = Vec3::new(0.0, 0.0, -9.81);
    let mut signed = SignedIncidence::new();
    assert!(signed_incidence(
        obj.topology().node_springs(),
        obj.springs().endpoints(),
        &mut signed
    ));
    let window = SpringWindow::new(obj.springs().endpoints(), n).expect("builder springs are sorted");
    let mut results = Vec::new();
    for threads in [1, 2, 3] {
        let p = pool(threads);
        for (use_signed, simd, windowed) in [
            (false, false, false),
            (false, true, false),
            (true, false, false),
            (true, true, false),
            (true, false, true),
            (true, true, true),
        ] {
            let mut model = ForceModel::new(
                obj.springs(),
                obj.topology().node_springs(),
                obj.nodes().masses(),
                g,
                0.1,
            )
            .with_simd(simd);
            if use_signed {
                model = model.with_signed_incidence(&signed);
            }
            if windowed {
                model = model.with_spring_window(&window);
            }
            let mut f = vec![Vec3::ZERO; n];
            accumulate_forces(
                &model,
                ForceRun {
                    method: ForceAccumulation::SpringScratch,
                    pool: &p,
                },
                x,
                &v,
                &mut f,
                &mut ForceScratch::new(),
                |_, _, _, _| true,
            );
            results.push(
                f.iter()
                    .map(|f| f.to_array().map(f32::to_bits))
                    .collect::<Vec<_>>(),
            );
        }
    }
    assert!(results.windows(2).all(|w| w[0] == w[1]));
    // Brute force in f64: scatter every spring into both ends.
    let s = obj.springs();
    let m = obj.nodes().masses();
    let mut want: Vec<glam::DVec3> = (0..n)
        .map(|i| (g.as_dvec3() - v[i].as_dvec3() * 0.1) * m[i] as f64)
        .collect();
    for (k, &[a, b]) in s.endpoints().iter().enumerate() {
        let (a, b) = (a as usize, b as usize);
        let d = x[b].as_dvec3() - x[a].as_dvec3();
        let l = d.length();
        let dir = d / l;
        let t = s.stiffnesses()[k] as f64 * (l - s.rest_lengths()[k] as f64)
            + s.dampings()[k] as f64 * (v[b].as_dvec3() - v[a].as_dvec3()).dot(dir);
        want[a] += dir * t;
        want[b] -= dir * t;
    }
    let scale = want.iter().map(|f| f.length()).fold(0.0, f64::max);
    assert!(scale > 1.0);
    for (i, bits) in results[0].iter().enumerate() {
        let got = Vec3::from_array(bits.map(f32::from_bits)).as_dvec3();
        assert!(
            (got - want[i]).length() <= 1e-5 * scale,
            "node {i}: {got} vs {}",
            want[i]
        );
    }
}

#[test]
fn the_step_follows_a_spring_change_after_rebuild_topology() {
    // The signed incidence is cached per topology epoch: removing springs and
    // rebuilding the topology must be seen by the next step.
    let base = hanging(block(4, 1e3, 1.0));
    let params = IntegratorParameters::with_dt(1e-3);
    let p = pool(2);
    let mut ws = DynamicsWorkspace::new();
    let mut a = base.clone();
    let input = StepInput {
        integrator: Integrator::SemiImplicitEuler,
        parameters: &params,
        gravity: Vec3::new(0.0, 0.0, -9.81),
        contacts: &[],
        step: 0,
        object: 0,
    };
    step_object(&mut a, &input, &mut ws, &p).unwrap();
    let half = a.springs().len() / 2;
    a.springs_mut().truncate(half);
    a.rebuild_topology();
    let mut b = a.clone();
    step_object(&mut a, &input, &mut ws, &p).unwrap();
    step_object(&mut b, &input, &mut DynamicsWorkspace::new(), &p).unwrap();
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn the_spring_window_needs_springs_sorted_by_lower_endpoint() {
    let (obj, _) = perturbed(3);
    let n = obj.nodes().len();
    let ends = obj.springs().endpoints();
    let w = SpringWindow::new(ends, n).unwrap();
    assert!(w.ring_len().is_power_of_two());
    let mut unsorted = ends.to_vec();
    unsorted.reverse();
    assert!(SpringWindow::new(&unsorted, n).is_none());
    let mut out_of_range = ends.to_vec();
    out_of_range[0] = [0, n as u32];
    assert!(SpringWindow::new(&out_of_range, n).is_none());
    assert!(SpringWindow::new(ends, 0).is_none());
    // A plan for other springs is ignored (the two-pass path runs), not misused.
    let model = ForceModel::new(
        obj.springs(),
        obj.topology().node_springs(),
        obj.nodes().masses(),
        Vec3::ZERO,
        0.0,
    );
    let other = SpringWindow::new(&ends[..ends.len() / 2], n).unwrap();
    let (mut fa, mut fb) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    let p = pool(2);
    let x = obj.nodes().positions();
    let v = obj.nodes().velocities();
    let none = |_: usize, _: Vec3, _: Vec3, _: Vec3| true;
    accumulate_forces(
        &model,
        ForceRun {
            method: ForceAccumulation::SpringScratch,
            pool: &p,
        },
        x,
        v,
        &mut fa,
        &mut ForceScratch::new(),
        none,
    );
    let with = model.with_spring_window(&other);
    accumulate_forces(
        &with,
        ForceRun {
            method: ForceAccumulation::SpringScratch,
            pool: &p,
        },
        x,
        v,
        &mut fb,
        &mut ForceScratch::new(),
        none,
    );
    assert_eq!(fa, fb);
}

/// Bits of a column of vectors.
fn column_bits(c: &[Vec3]) -> Vec<[u32; 3]> {
    c.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}

/// One semi-implicit step of `(x, v)` of `obj` through `explicit::semi_implicit_euler`,
/// with or without the signed incidence (with it, the update is fused into the gather).
fn semi_implicit_once(
    obj: &DeformableObject,
    x: &mut [Vec3],
    v: &mut [Vec3],
    signed: Option<&SignedIncidence>,
    window: Option<&SpringWindow>,
    threads: usize,
) -> Result<Vec<Vec3>, Rejection> {
    let n = obj.nodes().len();
    let mut model = ForceModel::new(
        obj.springs(),
        obj.topology().node_springs(),
        obj.nodes().masses(),
        Vec3::new(0.0, 0.0, -9.81),
        0.1,
    );
    if let Some(s) = signed {
        model = model.with_signed_incidence(s);
    }
    if let Some(w) = window {
        model = model.with_spring_window(w);
    }
    let mut f = vec![Vec3::ZERO; n];
    let state = State {
        x,
        v,
        f: &mut f,
        w: obj.nodes().inv_masses(),
    };
    explicit::semi_implicit_euler(
        &model,
        ForceAccumulation::SpringScratch,
        state,
        1e-3,
        &mut ForceScratch::new(),
        &pool(threads),
    )?;
    Ok(f)
}

#[test]
fn fused_semi_implicit_step_gives_the_bits_of_the_two_pass_step_for_any_thread_count() {
    // 13³ cubes: 2744 nodes, two node chunks, with fixed (inverse mass 0) nodes.
    let (mut obj, v0) = perturbed(13);
    obj.fix_nodes_where(|p| p.z < 1e-6);
    let mut signed = SignedIncidence::new();
    assert!(signed_incidence(
        obj.topology().node_springs(),
        obj.springs().endpoints(),
        &mut signed
    ));
    let window = SpringWindow::new(obj.springs().endpoints(), obj.nodes().len()).expect("sorted springs");
    let x0 = obj.nodes().positions().to_vec();
    let mut runs = Vec::new();
    for threads in [1, 2, 3] {
        // Two passes (no signed incidence), fused, fused and windowed.
        for (fused, windowed) in [(false, false), (true, false), (true, true)] {
            let (mut x, mut v) = (x0.clone(), v0.clone());
            let mut f = Vec::new();
            let (s, w) = (fused.then_some(&signed), windowed.then_some(&window));
            // Three steps, so the second and third start from a state the first moved.
            for _ in 0..3 {
                f = semi_implicit_once(&obj, &mut x, &mut v, s, w, threads).unwrap();
            }
            runs.push((column_bits(&x), column_bits(&v), column_bits(&f)));
        }
    }
    assert!(runs.windows(2).all(|w| w[0] == w[1]));
    // The step moved the free nodes and left the fixed ones where they were.
    let w = obj.nodes().inv_masses();
    let (x1, _, _) = &runs[0];
    for i in 0..x0.len() {
        let moved = column_bits(&x0[i..i + 1])[0] != x1[i];
        assert_eq!(moved, w[i] > 0.0, "node {i}");
    }
}

#[test]
fn fused_semi_implicit_step_rejects_a_non_finite_node_and_leaves_the_state_untouched() {
    let (obj, v0) = perturbed(13);
    let mut signed = SignedIncidence::new();
    assert!(signed_incidence(
        obj.topology().node_springs(),
        obj.springs().endpoints(),
        &mut signed
    ));
    let mut x = obj.nodes().positions().to_vec();
    let mut v = v0.clone();
    // A NaN velocity: its node and, through the damping, every neighbour go non-finite;
    // the first of them (lowest index) is named, whichever thread found it.
    let bad = 2000;
    v[bad] = Vec3::new(f32::NAN, 0.0, 0.0);
    let first = obj
        .springs()
        .endpoints()
        .iter()
        .filter(|e| e.contains(&(bad as u32)))
        .flatten()
        .map(|&i| i as usize)
        .min()
        .unwrap();
    assert!(first < bad);
    let (xb, vb) = (column_bits(&x), column_bits(&v));
    let window = SpringWindow::new(obj.springs().endpoints(), obj.nodes().len()).expect("sorted springs");
    for threads in [1, 2, 3] {
        for w in [None, Some(&window)] {
            let e = semi_implicit_once(&obj, &mut x, &mut v, Some(&signed), w, threads).unwrap_err();
            assert_eq!(e.node, first);
            assert_eq!(column_bits(&x), xb);
            assert_eq!(column_bits(&v), vb);
        }
    }
}

#[test]
fn step_object_gives_the_same_bits_with_and_without_the_spring_window() {
    let (mut base, v0) = perturbed(9);
    base.fix_nodes_where(|p| p.z < 1e-6);
    base.nodes_mut().velocities_mut().copy_from_slice(&v0);
    let params = IntegratorParameters::with_dt(1e-3);
    let mut runs = Vec::new();
    for threads in [1, 2, 3] {
        for policy in [false, true] {
            let mut obj = base.clone();
            let mut ws = DynamicsWorkspace::new().with_spring_window(policy);
            for step in 0..3 {
                let input = StepInput {
                    integrator: Integrator::SemiImplicitEuler,
                    parameters: &params,
                    gravity: Vec3::new(0.0, 0.0, -9.81),
                    contacts: &[],
                    step,
                    object: 0,
                };
                step_object(&mut obj, &input, &mut ws, &pool(threads)).unwrap();
            }
            runs.push((
                column_bits(obj.nodes().positions()),
                column_bits(obj.nodes().velocities()),
            ));
        }
    }
    assert!(runs.windows(2).all(|w| w[0] == w[1]));
    assert_ne!(runs[0].0, column_bits(base.nodes().positions()));
}

#[test]
fn springs_reaching_past_the_state_are_clamped_not_read_out_of_bounds() {
    // The springs and incidence of a 4³ block over the state of its first 30 nodes: a
    // caller's error. The spring kernel's range check fails, so it takes the clamped
    // loads (no panic, no read past the state), the same in SIMD and scalar.
    let (obj, v) = perturbed(4);
    let n = 30;
    assert!(
        obj.springs()
            .endpoints()
            .iter()
            .flatten()
            .any(|&e| e as usize >= n)
    );
    let (x, v) = (&obj.nodes().positions()[..n], &v[..n]);
    let mut runs = Vec::new();
    for simd in [false, true] {
        let model = ForceModel::new(
            obj.springs(),
            obj.topology().node_springs(),
            &obj.nodes().masses()[..n],
            Vec3::new(0.0, 0.0, -9.81),
            0.1,
        )
        .with_simd(simd);
        let mut f = vec![Vec3::ZERO; n];
        let bad = accumulate_forces(
            &model,
            ForceRun {
                method: ForceAccumulation::SpringScratch,
                pool: &pool(2),
            },
            x,
            v,
            &mut f,
            &mut ForceScratch::new(),
            |_, f, _, _| f.is_finite(),
        );
        assert_eq!(bad, None);
        runs.push(column_bits(&f));
    }
    assert_eq!(runs[0], runs[1]);
}
