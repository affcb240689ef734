//! Loop cautery: a wire loop of N active edges with its own mass-spring dynamics,
//! tightened by the jaw value, cutting what it encloses as it closes.
//!
//! Frame: the loop lies in the tool's xy-plane, centred on the tool origin. Its rest
//! radius is `radius · clamp(jaw / jaw_max, min_fraction, 1)`: `jaw = jaw_max` is fully
//! open, `jaw = 0` drawn tight. Wire node `k` is anchored to the point of that circle at
//! angle `2πk/N` and joined to its neighbours by springs whose rest length is the
//! circle's chord; each edge `k → k+1` is a [`Behaviour::Cut`] edge whose cutting
//! direction points inwards (towards the loop's axis, in its plane). The wire follows
//! its target with natural frequency `frequency` (Hz), critically damped, integrated by
//! semi-implicit Euler in sub-steps of at most a quarter of its period over 2π.

use std::f32::consts::TAU;

use glam::Vec3;

use crate::tool::model::{Behaviour, ToolPose, WorldEdge};

/// Loop cautery parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopCautery {
    /// Number of active edges (wire segments); default 20.
    pub edges: usize,
    /// Radius of the open loop (mesh units).
    pub radius: f32,
    /// Jaw value of the fully open loop; default 1.
    pub jaw_max: f32,
    /// Smallest radius as a fraction of `radius`; default 0.02.
    pub min_fraction: f32,
    /// Natural frequency of the wire's anchoring and segment springs (Hz); default 50.
    pub frequency: f32,
}

/// The wire's own state: node positions and velocities (world).
#[derive(Clone, Debug, PartialEq)]
pub struct LoopState {
    /// Wire node positions.
    pub positions: Vec<Vec3>,
    /// Wire node velocities.
    pub velocities: Vec<Vec3>,
}

impl LoopCautery {
    /// A loop of 20 edges with open radius `radius`.
    pub fn new(radius: f32) -> Self {
        Self {
            edges: 20,
            radius,
            jaw_max: 1.0,
            min_fraction: 0.02,
            frequency: 50.0,
        }
    }

    /// The rest radius at jaw `jaw`.
    pub fn radius_at(&self, jaw: f32) -> f32 {
        let f = if jaw.is_finite() && self.jaw_max > 0.0 {
            (jaw / self.jaw_max).clamp(self.min_fraction, 1.0)
        } else {
            1.0
        };
        self.radius * f
    }

    fn n(&self) -> usize {
        self.edges.max(3)
    }

    fn target(&self, pose: &ToolPose, k: usize) -> Vec3 {
        let a = TAU * k as f32 / self.n() as f32;
        let r = self.radius_at(pose.jaw);
        pose.to_world(Vec3::new(r * a.cos(), r * a.sin(), 0.0))
    }

    /// The wire at rest on its target circle.
    pub fn initial_state(&self, pose: &ToolPose) -> LoopState {
        let positions: Vec<Vec3> = (0..self.n()).map(|k| self.target(pose, k)).collect();
        LoopState {
            velocities: vec![Vec3::ZERO; positions.len()],
            positions,
        }
    }

    /// Advances the wire by `dt` towards the loop of `pose`.
    pub fn step_wire(&self, wire: &mut LoopState, pose: &ToolPose, dt: f32) {
        let n = self.n();
        if wire.positions.len() != n {
            *wire = self.initial_state(pose);
            return;
        }
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 1e-3 };
        let omega = TAU * self.frequency.max(1e-3);
        let k = omega * omega;
        let c = 2.0 * omega;
        let sub = ((dt * omega / 0.25).ceil() as usize).clamp(1, 1000);
        let h = dt / sub as f32;
        let r = self.radius_at(pose.jaw);
        let chord = 2.0 * r * (std::f32::consts::PI / n as f32).sin();
        let targets: Vec<Vec3> = (0..n).map(|i| self.target(pose, i)).collect();
        let mut acc = vec![Vec3::ZERO; n];
        for _ in 0..sub {
            for i in 0..n {
                let x = wire.positions[i];
                let mut a = k * (targets[i] - x) - c * wire.velocities[i];
                for j in [(i + 1) % n, (i + n - 1) % n] {
                    let d = wire.positions[j] - x;
                    let l = d.length();
                    if l > 1e-12 {
                        a += 0.5 * k * (l - chord) * d / l;
                    }
                }
                acc[i] = a;
            }
            for i in 0..n {
                wire.velocities[i] += h * acc[i];
                wire.positions[i] += h * wire.velocities[i];
            }
        }
    }

    /// Appends the wire's edges.
    pub(crate) fn world_edges(&self, wire: &LoopState, pose: &ToolPose, out: &mut Vec<WorldEdge>) {
        let n = wire.positions.len();
        let axis = pose.orientation * Vec3::Z;
        for i in 0..n {
            let (a, b) = (wire.positions[i], wire.positions[(i + 1) % n]);
            let m = 0.5 * (a + b);
            let inward = pose.position - m;
            let inward = (inward - axis * inward.dot(axis)).normalize_or_zero();
            out.push(WorldEdge {
                a,
                b,
                behaviour: Behaviour::Cut,
                cut_direction: inward,
                may_cut: true,
            });
        }
    }
}
