//! One dynamics step of one object with the chosen integrator.

use glam::Vec3;

use crate::dynamics::error::{DynamicsError, Rejection};
use crate::dynamics::explicit::{self, State};
use crate::dynamics::forces::{ForceModel, ForceRun};
use crate::dynamics::implicit;
use crate::dynamics::integrator::{Integrator, IntegratorParameters};
use crate::dynamics::quasi_static;
use crate::dynamics::workspace::DynamicsWorkspace;
use crate::mesh::object::DeformableObject;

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
    let n = nodes.len();
    if topology.node_count() != n || topology.node_springs().rows() != n {
        return Err(DynamicsError::StaleTopology {
            object: input.object,
            topology_nodes: topology.node_count(),
            nodes: n,
        });
    }
    let key = (epoch, n, springs.len(), topology.node_springs().items().len());
    let signed_ok = ws.refresh_signed(key, topology.node_springs(), springs.endpoints());
    // Moved out for the step so the model can borrow it while the kernels borrow `ws`.
    let signed = std::mem::take(&mut ws.signed);
    let (x, v, f, masses, w) = nodes.dynamics_columns_mut();
    let mut model = ForceModel::new(
        springs,
        topology.node_springs(),
        masses,
        input.gravity,
        p.viscous_drag,
    );
    if signed_ok {
        model = model.with_signed_incidence(&signed);
    }
    // The windowed pass is used by the fused semi-implicit step only (the other
    // integrators keep the two-pass force accumulation).
    let window = ws.window.take();
    if let Some(win) = &window
        && input.integrator == Integrator::SemiImplicitEuler
        && signed_ok
        && ws.window_on
    {
        model = model.with_spring_window(win);
    }
    let r = step_with(&model, input, state_parts(x, v, f, w), epoch, ws, pool);
    ws.signed = signed;
    ws.window = window;
    r
}

/// The columns of one object's state as a [`State`].
fn state_parts<'a>(x: &'a mut [Vec3], v: &'a mut [Vec3], f: &'a mut [Vec3], w: &'a [f32]) -> State<'a> {
    State { x, v, f, w }
}

/// [`step_object`] once the model is built.
fn step_with(
    model: &ForceModel<'_>,
    input: &StepInput<'_>,
    state: State<'_>,
    epoch: u64,
    ws: &mut DynamicsWorkspace,
    pool: &rayon::ThreadPool,
) -> Result<ObjectStepReport, DynamicsError> {
    let p = input.parameters;
    let w = state.w;
    let method = p.force_accumulation;
    let mobile = || w.iter().filter(|&&wi| wi > 0.0).count();
    let reject = |r: Rejection| DynamicsError::NonFinite {
        object: input.object,
        node: r.node as u32,
        step: input.step,
        field: r.field,
    };
    let mut report = ObjectStepReport {
        converged: true,
        ..Default::default()
    };
    match input.integrator {
        Integrator::ExplicitEuler => {
            explicit::explicit_euler(model, method, state, p.dt, ws, pool).map_err(reject)?;
            report.nodes_updated = mobile();
        }
        Integrator::SemiImplicitEuler => {
            explicit::semi_implicit_euler(model, method, state, p.dt, &mut ws.spring_forces, pool)
                .map_err(reject)?;
            report.nodes_updated = mobile();
        }
        Integrator::Rk2 => {
            explicit::rk2(model, method, state, p.dt, ws, pool).map_err(reject)?;
            report.nodes_updated = mobile();
        }
        Integrator::Rk4 => {
            explicit::rk4(model, method, state, p.dt, ws, pool).map_err(reject)?;
            report.nodes_updated = mobile();
        }
        Integrator::QuasiStatic => {
            quasi_static::quasi_static(model, method, state, p, ws, pool).map_err(reject)?;
            report.nodes_updated = mobile();
        }
        Integrator::OrderedQuasiStatic => {
            report.nodes_updated =
                quasi_static::ordered_quasi_static(model, state, input.contacts, p, ws).map_err(reject)?;
        }
        Integrator::ImplicitEulerCg | Integrator::ImplicitEulerCholesky => {
            let solved = if input.integrator == Integrator::ImplicitEulerCg {
                implicit::solve_cg(
                    model,
                    method,
                    state,
                    p,
                    &mut ws.implicit,
                    &mut ws.spring_forces,
                    pool,
                )
            } else {
                implicit::solve_cholesky(
                    model,
                    ForceRun { method, pool },
                    state,
                    p,
                    epoch,
                    &mut ws.implicit,
                    &mut ws.spring_forces,
                )
            };
            let r = solved.map_err(|r| match r.reason {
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
                None => reject(Rejection::at(r.node, r.field)),
            })?;
            report.nodes_updated = mobile();
            report.solver_iterations = r.iterations;
            report.converged = r.converged;
            report.symbolic_reused = r.symbolic_reused;
        }
    }
    Ok(report)
}
