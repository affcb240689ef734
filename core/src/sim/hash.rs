//! [`Simulation::state_hash`]: one 64-bit fingerprint of everything a session changes,
//! so a replayed session can be compared with the recorded one bit for bit.
//!
//! The hash is FNV-1a (64 bit) over, per object in scene order: the node count, the bits
//! of every position, velocity, rest position and mass; the live triangles and tets
//! (slot and nodes); the springs (endpoints, rest-length bits); then, per tool, the bits
//! of its current pose, jaw and force model. Floats enter as their IEEE-754 bits, so `-0.0`
//! and `0.0` differ and any change in any bit changes the hash (with probability
//! 1 − 2⁻⁶⁴). It does not depend on timings, thread counts or the wall clock.

use glam::Vec3;

use crate::mesh::DeformableObject;
use crate::sim::Simulation;
use crate::sim::simulation::ToolRuntime;

/// FNV-1a, 64 bit.
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// Mixes in bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// Mixes in a `u32` (little-endian bytes).
    pub fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    /// Mixes in a `u64` (little-endian bytes).
    pub fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    /// Mixes in the bits of an `f32`.
    pub fn f32(&mut self, v: f32) {
        self.u32(v.to_bits());
    }
    /// Mixes in the bits of each coordinate.
    pub fn vec3s(&mut self, vs: &[Vec3]) {
        self.u64(vs.len() as u64);
        for v in vs {
            self.f32(v.x);
            self.f32(v.y);
            self.f32(v.z);
        }
    }
    /// The hash so far.
    pub fn finish(self) -> u64 {
        self.0
    }
}

/// The FNV-1a hash of a byte string (the journal's scene-file hash).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a::default();
    h.bytes(bytes);
    h.finish()
}

impl Simulation {
    /// Whether dynamics run (see [`Simulation::set_dynamics`]); recorded in journals.
    pub fn dynamics_enabled(&self) -> bool {
        self.dynamics_enabled
    }

    /// The state hash: positions, velocities, rest shape, masses, topology and tool state
    /// (see the module documentation). Equal hashes mean the same session outcome.
    pub fn state_hash(&self) -> u64 {
        let mut h = Fnv1a::default();
        h.u64(self.scene.objects().len() as u64);
        for obj in self.scene.objects() {
            hash_object(&mut h, obj);
        }
        for t in &self.tools {
            hash_tool(&mut h, t);
        }
        h.finish()
    }
}

/// One object's part of the state hash: nodes, masses, elements (slot and nodes) and
/// springs.
fn hash_object(h: &mut Fnv1a, obj: &DeformableObject) {
    let n = obj.nodes();
    h.vec3s(n.positions());
    h.vec3s(n.velocities());
    h.vec3s(n.rest_positions());
    for &m in n.masses() {
        h.f32(m);
    }
    let tris = obj.triangles();
    h.u64(tris.len() as u64);
    for (slot, nodes) in tris.iter() {
        h.u64(slot as u64);
        nodes.iter().for_each(|&v| h.u32(v));
    }
    if let Some(tets) = obj.tets() {
        h.u64(tets.len() as u64);
        for (slot, nodes) in tets.iter() {
            h.u64(slot as u64);
            nodes.iter().for_each(|&v| h.u32(v));
        }
    }
    let s = obj.springs();
    h.u64(s.len() as u64);
    for (e, &l) in s.endpoints().iter().zip(s.rest_lengths()) {
        h.u32(e[0]);
        h.u32(e[1]);
        h.f32(l);
    }
}

/// One tool's part of the state hash: id, pose, jaw and force model.
fn hash_tool(h: &mut Fnv1a, t: &ToolRuntime) {
    h.u32(t.spec.id);
    match t.current {
        Some(p) => {
            h.vec3s(&[p.position]);
            p.orientation.to_array().iter().for_each(|&c| h.f32(c));
        }
        None => h.u32(u32::MAX),
    }
    h.f32(t.jaw);
    let f = &t.force;
    f.f0.iter().chain(&f.k).chain(&f.x0).for_each(|&c| h.f32(c));
    h.u32(u32::from(f.touching) | u32::from(f.cutting) << 1);
}
