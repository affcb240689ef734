//! One dynamics step of one object with the chosen integrator.

use glam::Vec3;

use crate::dynamics::error::{DynamicsError, Rejection};
use crate::dynamics::explicit::{self, State};
use crate::dynamics::forces::{ForceModel, ForceRun, SignedIncidence, SpringWindow};
use crate::dynamics::implicit;
use crate::dynamics::integrator::{Integrator, IntegratorParameters};
use crate::dynamics::quasi_static;
use crate::dynamics::workspace::DynamicsWorkspace;
use crate::mesh::object::DeformableObject;
use crate::mesh::topology::Topology;

/// What one object's step needs besides the object: method, parameters, gravity,
/// contact nodes (for ordered quasi-static), and where it is (for error reports).
#[derive(Clone, Copy, Debug)]
pub struct StepInput<'a> {
    /// The integrator.
    pub integrator: Integrator,
    /// Its parameters.
    pub parameters: &'a IntegratorParameters,
    /// Gravity acceleration.
    pub gravity: Vec3,
    /// Contact nodes, where ordered quasi-static starts (may be empty).
    pub contacts: &'a [u32],
    /// The scene's step counter (named in errors).
    pub step: u64,
    /// Index of the object in its scene (named in errors).
    pub object: usize,
}

/// What one object's step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ObjectStepReport {
    /// Nodes whose state the step changed (all mobile nodes, except for ordered
    /// quasi-static which reports the distinct nodes it updated).
    pub nodes_updated: usize,
    /// Conjugate-gradient iterations (implicit CG), else 0.
    pub solver_iterations: u32,
    /// Whether an iterative solver met its tolerance (true when there is none).
    pub converged: bool,
    /// Whether the Cholesky symbolic factorization was reused (false otherwise).
    pub symbolic_reused: bool,
}

/// Advances `object` by one step of `input.integrator`. On error the object's
/// positions and velocities are exactly what they were before the call.
///
/// # Examples
/// ```
/// use incise_core::dynamics::{DynamicsWorkspace, Integrator, IntegratorParameters, StepInput, step_object};
/// use incise_core::mesh::VolumeBuilder;
/// use incise_core::scene::procedural::tet_block;
/// let m = tet_block(2, 1.0);
/// let mut obj = VolumeBuilder::new(m.positions, m.tets).build().unwrap();
/// let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
/// let params = IntegratorParameters::with_dt(1e-3);
/// let input = StepInput {
///     integrator: Integrator::SemiImplicitEuler,
///     parameters: &params,
///     gravity: glam::Vec3::new(0.0, 0.0, -9.81),
///     contacts: &[],
///     step: 0,
///     object: 0,
/// };
/// let mut ws = DynamicsWorkspace::new();
/// step_object(&mut obj, &input, &mut ws, &pool).unwrap();
/// assert!(obj.nodes().velocities()[0].z < 0.0);
/// ```
pub fn step_object(
    object: &mut DeformableObject,
    input: &StepInput<'_>,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<ObjectStepReport, DynamicsError> {
    let p = input.parameters;
    if let Some((name, value)) = p.invalid() {
        return Err(DynamicsError::InvalidParameter { name, value });
    }
    let epoch = object.epoch();
    let DeformableObject {
        nodes,
        springs,
        topology,
        ..
    } = object;
    check_topology(topology, nodes.len(), input.object)?;
    let key = (
        epoch,
        nodes.len(),
        springs.len(),
        topology.node_springs().items().len(),
    );
    let signed_ok = ws.refresh_signed(key, topology.node_springs(), springs.endpoints());
    // Moved out for the step so the model can borrow them while the kernels borrow `ws`.
    let (signed, window) = (std::mem::take(&mut ws.signed), ws.window.take());
    let (x, v, f, masses, w) = nodes.dynamics_columns_mut();
    let model = ForceModel::new(
        springs,
        topology.node_springs(),
        masses,
        input.gravity,
        p.viscous_drag,
    );
    let caches = signed_ok.then_some((&signed, window.as_ref()));
    let model = with_caches(model, input.integrator, caches, ws.window_on);
    let r = step_with(&model, input, state_parts(x, v, f, w), epoch, ws, pool);
    ws.signed = signed;
    ws.window = window;
    r
}

/// Rejects a topology built for another node count than the object's `n` nodes.
fn check_topology(topology: &Topology, n: usize, object: usize) -> Result<(), DynamicsError> {
    if topology.node_count() != n || topology.node_springs().rows() != n {
        return Err(DynamicsError::StaleTopology {
            object,
            topology_nodes: topology.node_count(),
            nodes: n,
        });
    }
    Ok(())
}

/// `model` with the cached signed incidence and spring window `caches` (present when
/// the incidence is usable). The windowed pass is used by the fused semi-implicit step
/// only, where the workspace switches it on (the other integrators keep the two-pass
/// force accumulation).
fn with_caches<'a>(
    model: ForceModel<'a>,
    integrator: Integrator,
    caches: Option<(&'a SignedIncidence, Option<&'a SpringWindow>)>,
    window_on: bool,
) -> ForceModel<'a> {
    let Some((signed, window)) = caches else {
        return model;
    };
    let model = model.with_signed_incidence(signed);
    match window {
        Some(win) if integrator == Integrator::SemiImplicitEuler && window_on => {
            model.with_spring_window(win)
        }
        _ => model,
    }
}

/// The columns of one object's state as a [`State`].
fn state_parts<'a>(x: &'a mut [Vec3], v: &'a mut [Vec3], f: &'a mut [Vec3], w: &'a [f32]) -> State<'a> {
    State { x, v, f, w }
}

/// [`step_object`] once the model is built: the integrator's kernel, then the report.
fn step_with(
    model: &ForceModel<'_>,
    input: &StepInput<'_>,
    state: State<'_>,
    epoch: u64,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<ObjectStepReport, DynamicsError> {
    let (p, w) = (input.parameters, state.w);
    let (method, dt) = (p.force_accumulation, p.dt);
    let done = match input.integrator {
        Integrator::ExplicitEuler => explicit::explicit_euler(model, method, state, dt, ws, pool),
        Integrator::SemiImplicitEuler => {
            explicit::semi_implicit_euler(model, method, state, dt, &mut ws.spring_forces, pool)
        }
        Integrator::Rk2 => explicit::rk2(model, method, state, dt, ws, pool),
        Integrator::Rk4 => explicit::rk4(model, method, state, dt, ws, pool),
        Integrator::QuasiStatic => quasi_static::quasi_static(model, method, state, p, ws, pool).map(|_| ()),
        Integrator::OrderedQuasiStatic => {
            let nodes_updated = quasi_static::ordered_quasi_static(model, state, input.contacts, p, ws)
                .map_err(|r| reject(input, r))?;
            return Ok(ObjectStepReport {
                nodes_updated,
                converged: true,
                ..Default::default()
            });
        }
        Integrator::ImplicitEulerCg | Integrator::ImplicitEulerCholesky => {
            return step_implicit(model, input, state, epoch, ws, pool);
        }
    };
    done.map_err(|r| reject(input, r))?;
    Ok(ObjectStepReport {
        nodes_updated: mobile_count(w),
        converged: true,
        ..Default::default()
    })
}

/// The implicit Euler step (CG or sparse Cholesky) and its solver's report.
fn step_implicit(
    model: &ForceModel<'_>,
    input: &StepInput<'_>,
    state: State<'_>,
    epoch: u64,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<ObjectStepReport, DynamicsError> {
    let (p, w) = (input.parameters, state.w);
    let method = p.force_accumulation;
    let (iw, scratch) = (&mut ws.implicit, &mut ws.spring_forces);
    let solved = if input.integrator == Integrator::ImplicitEulerCg {
        implicit::solve_cg(model, method, state, p, iw, scratch, pool)
    } else {
        implicit::solve_cholesky(model, ForceRun { method, pool }, state, p, epoch, iw, scratch)
    };
    let r = solved.map_err(|r| solver_error(input, r))?;
    Ok(ObjectStepReport {
        nodes_updated: mobile_count(w),
        solver_iterations: r.iterations,
        converged: r.converged,
        symbolic_reused: r.symbolic_reused,
    })
}

/// Number of mobile (positive inverse mass) nodes.
fn mobile_count(w: &[f32]) -> usize {
    w.iter().filter(|&&wi| wi > 0.0).count()
}

/// A kernel's rejection as the step's error.
fn reject(input: &StepInput<'_>, r: Rejection) -> DynamicsError {
    DynamicsError::NonFinite {
        object: input.object,
        node: r.node as u32,
        step: input.step,
        field: r.field,
    }
}

/// An implicit solver's rejection as the step's error: a solver failure where it
/// gives a reason, else a non-finite node.
fn solver_error(input: &StepInput<'_>, r: Rejection) -> DynamicsError {
    match r.reason {
        Some(reason) => DynamicsError::SolverFailed {
            object: input.object,
            step: input.step,
            solver: if input.integrator == Integrator::ImplicitEulerCg {
                "conjugate gradients"
            } else {
                "sparse Cholesky"
            },
            reason: format!("{}: {reason}", r.field),
        },
        None => reject(input, Rejection::at(r.node, r.field)),
    }
}
