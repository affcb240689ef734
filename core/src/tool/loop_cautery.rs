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
//!
//! The tissue pushes back: each wire node has the mass `stiffness / (2π·frequency)²`, so
//! that `stiffness` is the force per mesh unit with which the jaw pulls a node towards
//! its target, and feels half the contact force of each of its two edges ([`WireLoad`],
//! what the tissue exerts on them in the last contact step: the spring reaction of
//! the nodes they push, or the cutting resistance while they cut), linearised about the
//! wire at that step with the edges' contact stiffness. A stalk whose springs resist
//! with more than the jaw can pull holds the wire open; a wire cuts only once its push
//! has reached the breaking force. The sub-steps and the damping follow the stiffer of
//! the wire and the wire plus tissue, so a stiff stalk does not make the wire unstable.

use std::f32::consts::TAU;

use glam::{Mat3, Vec3};

use crate::tool::edge::{Behaviour, ToolPose, WorldEdge};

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
    /// Force per mesh unit with which the jaw pulls a wire node towards its target (sets
    /// the node mass with `frequency`); default 1 (N/mm in millimetre scenes).
    pub stiffness: f32,
}

/// What the tissue exerts on the wire, per active edge, measured in the last contact
/// step (see [`crate::tool::Tool::feel_contacts`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WireLoad {
    /// Force on edge `k` (what the tissue exerts on it).
    pub forces: Vec<Vec3>,
    /// Its contact stiffness (d force / d edge displacement).
    pub stiffnesses: Vec<Mat3>,
    /// The wire node positions the load was measured at.
    pub at: Vec<Vec3>,
}

impl WireLoad {
    /// No load.
    pub fn is_empty(&self) -> bool {
        self.forces.iter().all(|f| *f == Vec3::ZERO)
    }

    /// The force and stiffness node `i` of `n` feels: half of each neighbouring edge's.
    fn node(&self, i: usize, n: usize) -> (Vec3, Mat3) {
        let j = (i + n - 1) % n;
        let f = |k: usize| self.forces.get(k).copied().unwrap_or(Vec3::ZERO);
        let s = |k: usize| self.stiffnesses.get(k).copied().unwrap_or(Mat3::ZERO);
        let (f, s) = (0.5 * (f(i) + f(j)), (s(i) + s(j)) * 0.5);
        if f.is_finite() && s.is_finite() {
            (f, s)
        } else {
            (Vec3::ZERO, Mat3::ZERO)
        }
    }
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
            stiffness: 1.0,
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

    /// Advances the wire by `dt` towards the loop of `pose`, with no tissue load.
    pub fn step_wire(&self, wire: &mut LoopState, pose: &ToolPose, dt: f32) {
        self.step_wire_loaded(wire, pose, dt, &WireLoad::default());
    }

    /// Advances the wire by `dt` towards the loop of `pose` under the tissue's `load`.
    pub fn step_wire_loaded(&self, wire: &mut LoopState, pose: &ToolPose, dt: f32, load: &WireLoad) {
        let n = self.n();
        if wire.positions.len() != n {
            *wire = self.initial_state(pose);
            return;
        }
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 1e-3 };
        let omega = TAU * self.frequency.max(1e-3);
        let k = omega * omega;
        let tissue = self.tissue_per_mass(load, n, k);
        let r = self.radius_at(pose.jaw);
        let chord = 2.0 * r * (std::f32::consts::PI / n as f32).sin();
        let dynamics = WireDynamics::new(k, &tissue, dt, chord);
        let targets: Vec<Vec3> = (0..n).map(|i| self.target(pose, i)).collect();
        dynamics.integrate(wire, &targets, &tissue, load);
        // A wire at absurd coordinates restarts on its target rather than going non-finite.
        if wire
            .positions
            .iter()
            .chain(&wire.velocities)
            .any(|p| !p.is_finite())
        {
            *wire = self.initial_state(pose);
        }
    }

    /// Per node of `n`: the tissue's force and stiffness per unit mass (the wire's
    /// anchoring stiffness per mass is `k`); empty when there is no load measured at this
    /// wire.
    fn tissue_per_mass(&self, load: &WireLoad, n: usize, k: f32) -> Vec<(Vec3, Mat3)> {
        let stiffness = if self.stiffness.is_finite() && self.stiffness > 0.0 {
            self.stiffness
        } else {
            1.0
        };
        let loaded = load.at.len() == n && !load.is_empty();
        let per_mass = k / stiffness;
        if loaded {
            (0..n)
                .map(|i| {
                    let (f, s) = load.node(i, n);
                    (f * per_mass, s * per_mass)
                })
                .collect()
        } else {
            Vec::new()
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

/// The wire's dynamics over one step: anchoring and segment stiffness per mass `k`,
/// critical damping `c` and `sub` sub-steps of `h`, set by the stiffest node (wire plus
/// tissue), and the segments' rest length `chord`.
struct WireDynamics {
    k: f32,
    c: f32,
    chord: f32,
    sub: usize,
    h: f32,
}

impl WireDynamics {
    /// The dynamics of a step of `dt` with per-node `tissue` load (per mass).
    fn new(k: f32, tissue: &[(Vec3, Mat3)], dt: f32, chord: f32) -> Self {
        // The stiffest node sets the sub-step and the damping.
        let k_tissue = tissue
            .iter()
            .map(|(_, s)| {
                (s.x_axis.length_squared() + s.y_axis.length_squared() + s.z_axis.length_squared()).sqrt()
            })
            .fold(0.0f32, f32::max);
        let omega_eff = (k + k_tissue).sqrt();
        let c = 2.0 * omega_eff;
        let sub = ((dt * omega_eff / 0.25).ceil() as usize).clamp(1, 4000);
        let h = dt / sub as f32;
        Self { k, c, chord, sub, h }
    }

    /// Semi-implicit Euler over the sub-steps: every node's acceleration, then every
    /// node's velocity and position.
    fn integrate(&self, wire: &mut LoopState, targets: &[Vec3], tissue: &[(Vec3, Mat3)], load: &WireLoad) {
        let n = wire.positions.len();
        let mut acc = vec![Vec3::ZERO; n];
        for _ in 0..self.sub {
            for (i, a) in acc.iter_mut().enumerate() {
                *a = self.acceleration(wire, i, targets[i], tissue.get(i), load);
            }
            for i in 0..n {
                wire.velocities[i] += self.h * acc[i];
                wire.positions[i] += self.h * wire.velocities[i];
            }
        }
    }

    /// Node `i`'s acceleration: its anchor towards `target`, the damping, its two
    /// segments, and the tissue's linearised push (`tissue`, per mass, measured at
    /// `load.at`).
    #[inline]
    fn acceleration(
        &self,
        wire: &LoopState,
        i: usize,
        target: Vec3,
        tissue: Option<&(Vec3, Mat3)>,
        load: &WireLoad,
    ) -> Vec3 {
        let (k, n) = (self.k, wire.positions.len());
        let x = wire.positions[i];
        let mut a = k * (target - x) - self.c * wire.velocities[i];
        for j in [(i + 1) % n, (i + n - 1) % n] {
            let d = wire.positions[j] - x;
            let l = d.length();
            if l > 1e-12 {
                a += 0.5 * k * (l - self.chord) * d / l;
            }
        }
        if let Some(&(f0, s)) = tissue {
            // The tissue only pushes: a linearised force that would pull (the wire
            // backed off further than the indentation) is none.
            let f = f0 + s * (x - load.at[i]);
            if f.dot(f0) > 0.0 {
                a += f;
            }
        }
        a
    }
}
