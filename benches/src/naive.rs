//! The naive baseline: array-of-structs nodes and springs, forces scattered spring by
//! spring, one thread. What a first mass-spring implementation looks like; the benches
//! compare the structure-of-arrays parallel gather against it.

use glam::Vec3;
use incise_core::mesh::DeformableObject;

/// One node, all fields together.
#[derive(Clone, Copy, Debug, Default)]
pub struct NaiveNode {
    /// Position.
    pub position: Vec3,
    /// Velocity.
    pub velocity: Vec3,
    /// Accumulated force.
    pub force: Vec3,
    /// Mass.
    pub mass: f32,
    /// Inverse mass (0: fixed).
    pub inv_mass: f32,
}

/// One spring, all fields together.
#[derive(Clone, Copy, Debug, Default)]
pub struct NaiveSpring {
    /// First endpoint.
    pub a: usize,
    /// Second endpoint.
    pub b: usize,
    /// Rest length.
    pub rest: f32,
    /// Stiffness.
    pub stiffness: f32,
    /// Damping along the spring.
    pub damping: f32,
}

/// A whole mass-spring system as two arrays of structs.
#[derive(Clone, Debug, Default)]
pub struct NaiveSystem {
    /// Nodes.
    pub nodes: Vec<NaiveNode>,
    /// Springs.
    pub springs: Vec<NaiveSpring>,
    /// Gravity acceleration.
    pub gravity: Vec3,
}

impl NaiveSystem {
    /// Copies an object's state and springs (linear law).
    pub fn from_object(object: &DeformableObject, gravity: Vec3) -> Self {
        let n = object.nodes();
        let s = object.springs();
        Self {
            nodes: (0..n.len())
                .map(|i| NaiveNode {
                    position: n.positions()[i],
                    velocity: n.velocities()[i],
                    force: Vec3::ZERO,
                    mass: n.masses()[i],
                    inv_mass: n.inv_masses()[i],
                })
                .collect(),
            springs: (0..s.len())
                .map(|i| NaiveSpring {
                    a: s.endpoints()[i][0] as usize,
                    b: s.endpoints()[i][1] as usize,
                    rest: s.rest_lengths()[i],
                    stiffness: s.stiffnesses()[i],
                    damping: s.dampings()[i],
                })
                .collect(),
            gravity,
        }
    }

    /// One semi-implicit Euler step: clear, scatter spring forces, integrate.
    pub fn step(&mut self, dt: f32) {
        for n in &mut self.nodes {
            n.force = self.gravity * n.mass;
        }
        for s in &self.springs {
            let (pa, pb) = (self.nodes[s.a].position, self.nodes[s.b].position);
            let d = pb - pa;
            let l = d.length();
            if l > 0.0 {
                let dir = d / l;
                let rel = self.nodes[s.b].velocity - self.nodes[s.a].velocity;
                let f = dir * (s.stiffness * (l - s.rest) + s.damping * rel.dot(dir));
                self.nodes[s.a].force += f;
                self.nodes[s.b].force -= f;
            }
        }
        for n in &mut self.nodes {
            if n.inv_mass > 0.0 {
                n.velocity += n.force * (dt * n.inv_mass);
                n.position += n.velocity * dt;
            }
        }
    }
}
