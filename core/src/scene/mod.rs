//! Scenes: the objects and parameters one simulation runs on, and procedural meshes.
//!
//! A [`Scene`] holds the deformable objects, gravity, the integrator and its
//! parameters, and per-object contact nodes; [`crate::pipeline::Pipeline::step`]
//! advances it.

use glam::Vec3;

use crate::dynamics::{Fallback, Integrator, IntegratorParameters};
use crate::mesh::DeformableObject;

pub mod procedural;

/// Everything one simulation steps: objects, gravity, integrator, parameters.
///
/// # Examples
/// ```
/// use incise_core::dynamics::{Integrator, IntegratorParameters};
/// use incise_core::mesh::VolumeBuilder;
/// use incise_core::pipeline::Pipeline;
/// use incise_core::scene::{Scene, procedural::tet_block};
/// let m = tet_block(2, 1.0);
/// let mut scene = Scene::new(Integrator::SemiImplicitEuler, IntegratorParameters::with_dt(1e-3));
/// scene.add_object(VolumeBuilder::new(m.positions, m.tets).build().unwrap());
/// let mut pipeline = Pipeline::new(1).unwrap();
/// let report = pipeline.step(&mut scene).unwrap();
/// assert_eq!(report.step, 0);
/// assert_eq!(scene.steps(), 1);
/// ```
#[derive(Clone, Debug)]
pub struct Scene {
    objects: Vec<DeformableObject>,
    contacts: Vec<Vec<u32>>,
    gravity: Vec3,
    integrator: Integrator,
    parameters: IntegratorParameters,
    fallback: Fallback,
    time: f64,
    steps: u64,
}

impl Scene {
    /// An empty scene with gravity `(0, 0, −9.81)`.
    pub fn new(integrator: Integrator, parameters: IntegratorParameters) -> Self {
        Self {
            objects: Vec::new(),
            contacts: Vec::new(),
            gravity: Vec3::new(0.0, 0.0, -9.81),
            integrator,
            parameters,
            fallback: Fallback::default(),
            time: 0.0,
            steps: 0,
        }
    }

    /// Adds an object; returns its index.
    pub fn add_object(&mut self, object: DeformableObject) -> usize {
        self.objects.push(object);
        self.contacts.push(Vec::new());
        self.objects.len() - 1
    }
    /// The objects.
    #[inline]
    pub fn objects(&self) -> &[DeformableObject] {
        &self.objects
    }
    /// The objects, mutable.
    #[inline]
    pub fn objects_mut(&mut self) -> &mut [DeformableObject] {
        &mut self.objects
    }
    /// Object `i`, if it exists.
    pub fn object(&self, i: usize) -> Option<&DeformableObject> {
        self.objects.get(i)
    }
    /// Object `i`, mutable.
    pub fn object_mut(&mut self, i: usize) -> Option<&mut DeformableObject> {
        self.objects.get_mut(i)
    }
    /// Gravity acceleration (default `(0, 0, −9.81)`).
    #[inline]
    pub fn gravity(&self) -> Vec3 {
        self.gravity
    }
    /// Sets gravity.
    pub fn set_gravity(&mut self, gravity: Vec3) {
        self.gravity = gravity;
    }
    /// The integrator.
    #[inline]
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }
    /// Sets the integrator.
    pub fn set_integrator(&mut self, integrator: Integrator) {
        self.integrator = integrator;
    }
    /// The integrator's parameters.
    #[inline]
    pub fn parameters(&self) -> &IntegratorParameters {
        &self.parameters
    }
    /// The integrator's parameters, mutable.
    #[inline]
    pub fn parameters_mut(&mut self) -> &mut IntegratorParameters {
        &mut self.parameters
    }
    /// What an object whose step is rejected runs on from then; default
    /// [`Fallback::None`] (the step's error is returned).
    #[inline]
    pub fn fallback(&self) -> Fallback {
        self.fallback
    }
    /// Sets the fallback ([`Fallback::None`]: a rejected step is an error).
    pub fn set_fallback(&mut self, fallback: Fallback) {
        self.fallback = fallback;
    }
    /// Contact nodes of object `i` (where ordered quasi-static starts); empty if none.
    pub fn contact_nodes(&self, i: usize) -> &[u32] {
        self.contacts.get(i).map_or(&[], |c| c.as_slice())
    }
    /// Sets the contact nodes of object `i` (ignored when there is no such object).
    pub fn set_contact_nodes(&mut self, i: usize, nodes: Vec<u32>) {
        if let Some(c) = self.contacts.get_mut(i) {
            *c = nodes;
        }
    }
    /// Simulated time in seconds.
    #[inline]
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Number of accepted steps.
    #[inline]
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Records one accepted step of `dt` seconds.
    pub(crate) fn advance(&mut self, dt: f32) {
        self.time += dt as f64;
        self.steps += 1;
    }
    /// Objects and contacts, split borrows (for the pipeline).
    pub(crate) fn objects_and_contacts_mut(&mut self) -> (&mut [DeformableObject], &[Vec<u32>]) {
        (&mut self.objects, &self.contacts)
    }
}
