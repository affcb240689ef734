//! The simulation step: ordered stages, each timed.
//!
//! [`Pipeline`] owns the rayon pool (the simulation never uses the global pool), one
//! [`crate::dynamics::DynamicsWorkspace`] per object, and the per-stage timers and
//! counters. [`Pipeline::step`] runs the stages of DESIGN.md in order; stages other than
//! dynamics are empty until their modules land, but keep their timer slots.

mod stages;

pub use stages::{PipelineBuildError, Stage, StageTimers, StepCounters};

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::dynamics::{DynamicsError, DynamicsWorkspace, StepInput, step_object};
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
        })
    }

    /// The pool the pipeline runs its parallel kernels on.
    pub fn pool(&self) -> &rayon::ThreadPool {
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

    /// Advances `scene` by one step. On error every object is left as it was before
    /// the step, the scene's clock does not advance, and the error names the object,
    /// node and step.
    pub fn step(&mut self, scene: &mut Scene) -> Result<StepReport, DynamicsError> {
        let step = scene.steps();
        let mut durations = [Duration::ZERO; Stage::COUNT];
        for stage in [
            Stage::ToolKinematics,
            Stage::Collision,
            Stage::Response,
            Stage::Cut,
            Stage::ObjectUpdate,
        ] {
            // Empty until the tool, collision and cutting modules land.
            let t = Instant::now();
            durations[stage as usize] = t.elapsed();
        }

        let t = Instant::now();
        let pool = Arc::clone(&self.pool);
        let result = pool.install(|| self.dynamics(scene, step));
        durations[Stage::Dynamics as usize] = t.elapsed();

        let t = Instant::now();
        durations[Stage::ForceModel as usize] = t.elapsed();

        self.timers.record(&durations);
        match result {
            Ok((nodes_updated, solver_iterations)) => {
                scene.advance(scene.parameters().dt);
                self.counters.steps += 1;
                self.counters.nodes_updated += nodes_updated as u64;
                self.counters.solver_iterations += solver_iterations;
                self.counters.symbolic_factorizations =
                    self.workspaces.iter().map(|w| w.symbolic_factorizations()).sum();
                Ok(StepReport {
                    step,
                    time: scene.time(),
                    stage_durations: durations,
                    nodes_updated,
                    solver_iterations,
                })
            }
            Err(e) => {
                self.counters.rejected_steps += 1;
                Err(e)
            }
        }
    }

    /// The dynamics stage: every object, atomically (a failure restores the objects
    /// already stepped from their saved state).
    fn dynamics(&mut self, scene: &mut Scene, step: u64) -> Result<(usize, u64), DynamicsError> {
        let (integrator, parameters, gravity) = (scene.integrator(), *scene.parameters(), scene.gravity());
        let (objects, contacts) = scene.objects_and_contacts_mut();
        if self.workspaces.len() < objects.len() {
            self.workspaces.resize_with(objects.len(), DynamicsWorkspace::new);
        }
        // Only a scene of several objects needs saved states: one object's step is
        // atomic by itself.
        let several = objects.len() > 1;
        let (mut nodes, mut iterations) = (0usize, 0u64);
        for (k, object) in objects.iter_mut().enumerate() {
            let ws = &mut self.workspaces[k];
            if several {
                ws.save(object.nodes().positions(), object.nodes().velocities());
            }
            let input = StepInput {
                integrator,
                parameters: &parameters,
                gravity,
                contacts: &contacts[k],
                step,
                object: k,
            };
            match step_object(object, &input, ws, &self.pool) {
                Ok(r) => {
                    nodes += r.nodes_updated;
                    iterations += r.solver_iterations as u64;
                }
                Err(e) => {
                    for (j, done) in objects.iter_mut().enumerate().take(k) {
                        let (x, v) = self.workspaces[j].saved();
                        let nodes = done.nodes_mut();
                        nodes.positions_mut().copy_from_slice(x);
                        nodes.velocities_mut().copy_from_slice(v);
                    }
                    return Err(e);
                }
            }
        }
        Ok((nodes, iterations))
    }
}

#[cfg(test)]
mod tests;
