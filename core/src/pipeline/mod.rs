//! The simulation step: ordered stages, each timed.
//!
//! [`Pipeline`] owns the rayon pool (the simulation never uses the global pool), one
//! [`crate::dynamics::DynamicsWorkspace`] per object, and the per-stage timers and
//! counters, and where each object stands with its [`Fallback`]. The whole step of
//! DESIGN.md (tools, refit, collision, cut, dynamics, force model) is
//! [`crate::sim::Simulation::step`], which times each [`Stage`] with a [`StageClock`] and
//! records it here; [`Pipeline::step`] is the dynamics stage alone, for scenes without
//! tools (benches, `incise tradeoff`).
//!
//! A rejected dynamics step leaves every object as it was before it (each integrator is
//! atomic; a scene of several objects restores the ones already stepped). With a
//! fallback, the rejected object is put on it and its step is re-run there at once, so
//! the step still completes; the event is kept for [`Pipeline::take_fallback_events`].

mod fallback;
mod stages;

pub use crate::dynamics::Fallback;
pub use fallback::{FallbackEvent, SETTLE_SECONDS};
pub use stages::{PipelineBuildError, Stage, StageClock, StageTimers, StepCounters};

use fallback::FallbackState;

use std::sync::Arc;

use glam::Vec3;
use std::time::Duration;

use crate::dynamics::{
    DynamicsError, DynamicsWorkspace, IntegratorParameters, ObjectStepReport, StepInput, step_object,
};
use crate::mesh::DeformableObject;
use crate::scene::Scene;

/// What one pipeline step did.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    /// Index of the step (the scene's step counter before it).
    pub step: u64,
    /// Simulated time after the step.
    pub time: f64,
    /// Duration of each stage in this step, indexed by [`Stage`].
    pub stage_durations: [Duration; Stage::COUNT],
    /// Nodes updated by the dynamics stage, over all objects.
    pub nodes_updated: usize,
    /// Linear-solver iterations, over all objects.
    pub solver_iterations: u64,
}

/// The owner of the simulation's threads and scratch memory.
#[derive(Debug)]
pub struct Pipeline {
    pool: Arc<rayon::ThreadPool>,
    workspaces: Vec<DynamicsWorkspace>,
    timers: StageTimers,
    counters: StepCounters,
    /// Per object: whether it runs on its fallback, and for how long.
    fallback: Vec<FallbackState>,
    /// Objects put on their fallback since the last [`Pipeline::take_fallback_events`].
    events: Vec<FallbackEvent>,
    /// The state before a substepped fallback step (restored if a substep is rejected).
    substep_saved: (Vec<Vec3>, Vec<Vec3>),
}

impl Pipeline {
    /// A pipeline with its own pool of `threads` worker threads (`0` is taken as 1).
    pub fn new(threads: usize) -> Result<Self, PipelineBuildError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("incise-sim-{i}"))
            .build()
            .map_err(|e| PipelineBuildError::ThreadPool(e.to_string()))?;
        Ok(Self {
            pool: Arc::new(pool),
            workspaces: Vec::new(),
            timers: StageTimers::default(),
            counters: StepCounters::default(),
            fallback: Vec::new(),
            events: Vec::new(),
            substep_saved: (Vec::new(), Vec::new()),
        })
    }

    /// The pool the pipeline runs its parallel kernels on.
    pub fn pool(&self) -> &rayon::ThreadPool {
        &self.pool
    }
    /// The pool, shared (to install a caller's loop on it, as [`crate::sim::Simulation::run`]).
    pub fn pool_handle(&self) -> &Arc<rayon::ThreadPool> {
        &self.pool
    }
    /// Runs `f` on one of the pipeline's own worker threads, so that every kernel it
    /// starts runs on the pool without a hand-over per step (use it around a loop of
    /// [`Self::step`] calls on small scenes, where the hand-over dominates).
    pub fn run<R: Send>(&mut self, f: impl FnOnce(&mut Self) -> R + Send) -> R {
        let pool = Arc::clone(&self.pool);
        pool.install(|| f(self))
    }

    /// Number of worker threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }
    /// Per-stage timers (last step and totals).
    pub fn timers(&self) -> &StageTimers {
        &self.timers
    }
    /// Counters accumulated over all steps.
    pub fn counters(&self) -> &StepCounters {
        &self.counters
    }
    /// The dynamics workspace of object `i`, once the object has been stepped.
    pub fn workspace(&self, i: usize) -> Option<&DynamicsWorkspace> {
        self.workspaces.get(i)
    }

    /// Advances `scene` by one dynamics step (the [`Stage::Dynamics`] timer; the other
    /// stages are [`crate::sim::Simulation::step`]'s). On error every object is left as
    /// it was before the step, the scene's clock does not advance, and the error names
    /// the object, node and step; with a fallback, see the module documentation.
    pub fn step(&mut self, scene: &mut Scene) -> Result<StepReport, DynamicsError> {
        let mut clock = StageClock::start();
        let result = self.step_dynamics(scene);
        clock.lap(Stage::Dynamics);
        self.record(&clock);
        let step = scene.steps().saturating_sub(result.is_ok() as u64);
        result.map(|(nodes_updated, solver_iterations)| StepReport {
            step,
            time: scene.time(),
            stage_durations: *clock.durations(),
            nodes_updated,
            solver_iterations,
        })
    }

    /// Records one step's stage durations in the timers.
    pub fn record(&mut self, clock: &StageClock) {
        self.timers.record(clock.durations());
    }

    /// The dynamics stage, untimed: every object, atomically, with fallbacks; advances
    /// the scene's clock when accepted. Returns the nodes updated and solver iterations.
    pub fn step_dynamics(&mut self, scene: &mut Scene) -> Result<(usize, u64), DynamicsError> {
        let step = scene.steps();
        let pool = Arc::clone(&self.pool);
        let result = pool.install(|| self.dynamics(scene, step));
        match result {
            Ok((nodes_updated, solver_iterations)) => {
                scene.advance(scene.parameters().dt);
                self.counters.steps += 1;
                self.counters.nodes_updated += nodes_updated as u64;
                self.counters.solver_iterations += solver_iterations;
                self.counters.symbolic_factorizations =
                    self.workspaces.iter().map(|w| w.symbolic_factorizations()).sum();
                Ok((nodes_updated, solver_iterations))
            }
            Err(e) => {
                self.counters.rejected_steps += 1;
                Err(e)
            }
        }
    }

    /// Whether object `i` runs on its fallback.
    pub fn on_fallback(&self, i: usize) -> bool {
        self.fallback.get(i).is_some_and(|f| f.active)
    }

    /// Whether object `i` went on its fallback less than [`SETTLE_SECONDS`] of simulated
    /// time ago (`dt` the scene's step): its tools' forces are faded until it settles.
    pub fn settling(&self, i: usize, dt: f32) -> bool {
        let settle = (SETTLE_SECONDS / f64::from(dt.max(1e-9))).ceil() as u64;
        self.fallback.get(i).is_some_and(|f| f.settling(settle))
    }

    /// The objects put on their fallback since the last call, in order (empty, and no
    /// allocation, on a step without one).
    pub fn take_fallback_events(&mut self) -> std::vec::Drain<'_, FallbackEvent> {
        self.events.drain(..)
    }

    /// The dynamics stage: every object, atomically (a failure restores the objects
    /// already stepped from their saved state). An object whose step is rejected goes on
    /// the scene's fallback, and its step is re-run there.
    fn dynamics(&mut self, scene: &mut Scene, step: u64) -> Result<(usize, u64), DynamicsError> {
        let (integrator, parameters, gravity, fallback) = (
            scene.integrator(),
            *scene.parameters(),
            scene.gravity(),
            scene.fallback(),
        );
        let (objects, contacts) = scene.objects_and_contacts_mut();
        if self.workspaces.len() < objects.len() {
            self.workspaces.resize_with(objects.len(), DynamicsWorkspace::new);
            self.fallback.resize(objects.len(), FallbackState::default());
        }
        // A scene of several objects needs saved states (one object's step is atomic by
        // itself), and so does the divergence check of a scene with a fallback.
        let several = objects.len() > 1;
        let (mut nodes, mut iterations) = (0usize, 0u64);
        for (k, object) in objects.iter_mut().enumerate() {
            let input = StepInput {
                integrator,
                parameters: &parameters,
                gravity,
                contacts: &contacts[k],
                step,
                object: k,
            };
            match self.step_one(object, &input, fallback, several) {
                Ok(r) => {
                    nodes += r.nodes_updated;
                    iterations += r.solver_iterations as u64;
                }
                Err(e) => {
                    self.restore_saved(&mut objects[..k]);
                    return Err(e);
                }
            }
        }
        Ok((nodes, iterations))
    }

    /// One object's step in the dynamics stage (object `input.object`): its state saved
    /// where the stage may have to undo it (`several` objects, or a `fallback` to check
    /// for), then [`Self::try_step`], re-run on the fallback when rejected there.
    fn step_one(
        &mut self,
        object: &mut DeformableObject,
        input: &StepInput<'_>,
        fallback: Fallback,
        several: bool,
    ) -> Result<ObjectStepReport, DynamicsError> {
        let (k, check) = (input.object, fallback != Fallback::None);
        if several || check {
            self.workspaces[k].save(object.nodes().positions(), object.nodes().velocities());
        }
        if check && self.fallback[k].divergence_length == 0.0 {
            self.fallback[k].divergence_length = divergence_length(object);
        }
        let mut result = self.try_step(object, input, fallback);
        if let Err(reason) = &result
            && !self.fallback[k].active
            && check
        {
            // The object is as it was before the step: re-run it on the fallback.
            self.fallback[k].active = true;
            self.counters.fallbacks += 1;
            self.events.push(FallbackEvent {
                object: k,
                step: input.step,
                reason: reason.clone(),
                fallback,
            });
            result = self.fallback_step(object, input, fallback);
        }
        if result.is_ok() && self.fallback[k].active {
            self.fallback[k].steps_on += 1;
        }
        result
    }

    /// The object's step as it stands: on its fallback where it is on one, else its
    /// own integrator, checked for divergence where the scene has a fallback.
    fn try_step(
        &mut self,
        object: &mut DeformableObject,
        input: &StepInput<'_>,
        fallback: Fallback,
    ) -> Result<ObjectStepReport, DynamicsError> {
        let state = self.fallback[input.object];
        if state.active {
            return self.fallback_step(object, input, fallback);
        }
        let ws = &mut self.workspaces[input.object];
        let result = step_object(object, input, ws, &self.pool);
        // The fallback itself is checked for non-finite state only: a fast but sound
        // motion rejected there would end the session for nothing.
        if fallback != Fallback::None && result.is_ok() {
            return reject_divergence(object, ws, input, state.divergence_length, result);
        }
        result
    }

    /// The object's step on `fallback` (see [`step_on_fallback`]).
    fn fallback_step(
        &mut self,
        object: &mut DeformableObject,
        input: &StepInput<'_>,
        fallback: Fallback,
    ) -> Result<ObjectStepReport, DynamicsError> {
        let ws = &mut self.workspaces[input.object];
        step_on_fallback(object, input, fallback, ws, &mut self.substep_saved, &self.pool)
    }

    /// Puts `done`, the objects already stepped, back to their saved states.
    fn restore_saved(&self, done: &mut [DeformableObject]) {
        for (j, done) in done.iter_mut().enumerate() {
            let (x, v) = self.workspaces[j].saved();
            restore_state(done, x, v);
        }
    }
}

/// Multiple of the mean rest spring length a node may move in one dynamics step before
/// the step counts as diverging. Ten: a freed flap of the bundled scissors scene snaps at
/// 2.0 edge lengths per step (a first try at 2 rejected it), while an explicit method past
/// its limit grows by orders of magnitude per step, so any multiple up to the object's
/// size catches it while the state before the step is sound.
pub const DIVERGENCE_EDGE_LENGTHS: f32 = 10.0;

/// The divergence length of `object`: [`DIVERGENCE_EDGE_LENGTHS`] mean rest spring
/// lengths (the bounding box's size for an object without springs).
fn divergence_length(object: &DeformableObject) -> f32 {
    let l = object.springs().rest_lengths();
    let mean = if l.is_empty() {
        let p = object.nodes().rest_positions();
        let lo = p.iter().fold(Vec3::splat(f32::MAX), |a, &b| a.min(b));
        let hi = p.iter().fold(Vec3::splat(f32::MIN), |a, &b| a.max(b));
        (hi - lo).length()
    } else {
        (l.iter().map(|&x| f64::from(x)).sum::<f64>() / l.len() as f64) as f32
    };
    (DIVERGENCE_EDGE_LENGTHS * mean).max(f32::MIN_POSITIVE)
}

/// `result`, or a [`DynamicsError::Diverged`] (the object restored from `ws`'s saved
/// state) when a node moved farther than `limit` in the step, or now moves fast enough to
/// do so in the next (`|v|·dt > limit`: an explicit method's position lags its velocity
/// by one step, and the state before that step is the last sound one).
fn reject_divergence(
    object: &mut DeformableObject,
    ws: &DynamicsWorkspace,
    input: &StepInput<'_>,
    limit: f32,
    result: Result<ObjectStepReport, DynamicsError>,
) -> Result<ObjectStepReport, DynamicsError> {
    let (x0, v0) = ws.saved();
    let dt = input.parameters.dt;
    let nodes = object.nodes();
    let moved = |i: usize| ((nodes.positions()[i] - x0[i]).length()).max(nodes.velocities()[i].length() * dt);
    let limit2 = limit * limit;
    let far = (0..nodes.len()).position(|i| {
        (nodes.positions()[i] - x0[i]).length_squared() > limit2
            || nodes.velocities()[i].length_squared() * (dt * dt) > limit2
    });
    let Some(node) = far else { return result };
    let displacement = moved(node);
    restore_state(object, x0, v0);
    Err(DynamicsError::Diverged {
        object: input.object,
        node: node as u32,
        step: input.step,
        displacement,
        limit,
    })
}

/// One step of `object` on `fallback`, atomic like [`step_object`]: substeps restore the
/// state before the step if one of them is rejected.
fn step_on_fallback(
    object: &mut DeformableObject,
    input: &StepInput<'_>,
    fallback: Fallback,
    ws: &mut DynamicsWorkspace,
    saved: &mut (Vec<Vec3>, Vec<Vec3>),
    pool: &rayon::ThreadPool,
) -> Result<ObjectStepReport, DynamicsError> {
    match fallback {
        Fallback::None => step_object(object, input, ws, pool),
        Fallback::Integrator(integrator) => {
            step_object(object, &StepInput { integrator, ..*input }, ws, pool)
        }
        Fallback::Substeps(n) => step_substeps(object, input, n, ws, saved, pool),
    }
}

/// One step of `object` as `n` substeps of `dt / n`, atomic: `saved` keeps the state
/// before the step, restored if a substep is rejected.
fn step_substeps(
    object: &mut DeformableObject,
    input: &StepInput<'_>,
    n: u32,
    ws: &mut DynamicsWorkspace,
    saved: &mut (Vec<Vec3>, Vec<Vec3>),
    pool: &rayon::ThreadPool,
) -> Result<ObjectStepReport, DynamicsError> {
    let parameters = IntegratorParameters {
        dt: input.parameters.dt / n as f32,
        ..*input.parameters
    };
    let sub = StepInput {
        parameters: &parameters,
        ..*input
    };
    // The state before the step, kept apart from the scene's own saved states.
    let (x0, v0) = saved;
    x0.clear();
    x0.extend_from_slice(object.nodes().positions());
    v0.clear();
    v0.extend_from_slice(object.nodes().velocities());
    let mut total = ObjectStepReport::default();
    for _ in 0..n {
        match step_object(object, &sub, ws, pool) {
            Ok(r) => add_substep(&mut total, &r),
            Err(e) => {
                restore_state(object, x0, v0);
                return Err(e);
            }
        }
    }
    Ok(total)
}

/// Adds a substep's report to the step's: the most nodes any substep updated, the
/// iterations summed, the last substep's convergence and symbolic reuse.
fn add_substep(total: &mut ObjectStepReport, r: &ObjectStepReport) {
    total.nodes_updated = total.nodes_updated.max(r.nodes_updated);
    total.solver_iterations += r.solver_iterations;
    total.converged = r.converged;
    total.symbolic_reused = r.symbolic_reused;
}

/// Puts `object`'s positions and velocities back to `(x, v)`.
fn restore_state(object: &mut DeformableObject, x: &[Vec3], v: &[Vec3]) {
    let nodes = object.nodes_mut();
    nodes.positions_mut().copy_from_slice(x);
    nodes.velocities_mut().copy_from_slice(v);
}

#[cfg(test)]
mod tests;
