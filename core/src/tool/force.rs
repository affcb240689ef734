//! The force a user feels from one tool: the average of its contact forces (the paper's
//! single resultant), the contact stiffness K, smoothed between steps so that
//! re-meshing a primitive or touching a fresh cut edge never makes it jump.
//!
//! Bound: each step moves F0 (and K) at most `smoothing` of the way to the new average,
//! so `|ΔF0| ≤ smoothing · |F_target − F0|`; with contact forces bounded by `F_max`
//! (`breaking_force` while cutting, the spring reaction at the switch while pushing),
//! no step changes F0 by more than `2 · smoothing · F_max`.

use glam::{Mat3, Vec3};

/// Parameters of the force model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceParameters {
    /// Fraction of the way F0 and K move to their new values each step (0..=1);
    /// default 0.2.
    pub smoothing: f32,
}

impl Default for ForceParameters {
    fn default() -> Self {
        Self { smoothing: 0.2 }
    }
}

/// The local linear force model `F(x) = F0 + K (x − x0)` of one tool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolForceModel {
    /// Force at `x0` (what the tissue exerts on the tool).
    pub f0: Vec3,
    /// Contact stiffness (force per mesh unit of tool displacement).
    pub k: Mat3,
    /// Linearisation point: the tool origin.
    pub x0: Vec3,
    /// Some active edge is in contact.
    pub touching: bool,
    /// Some active edge is cutting.
    pub cutting: bool,
}

impl Default for ToolForceModel {
    fn default() -> Self {
        Self {
            f0: Vec3::ZERO,
            k: Mat3::ZERO,
            x0: Vec3::ZERO,
            touching: false,
            cutting: false,
        }
    }
}

impl ToolForceModel {
    /// Moves the model towards `target` (average force and stiffness; `None` when no
    /// edge touches) at the new tool origin `x0`.
    pub fn update(&mut self, target: Option<(Vec3, Mat3, bool)>, x0: Vec3, params: &ForceParameters) {
        let a = params.smoothing.clamp(0.0, 1.0);
        let (f, k, cutting) = target.unwrap_or((Vec3::ZERO, Mat3::ZERO, false));
        let (f, k) = if f.is_finite() && k.is_finite() {
            (f, k)
        } else {
            (Vec3::ZERO, Mat3::ZERO)
        };
        self.f0 += (f - self.f0) * a;
        self.k += (k - self.k) * a;
        self.x0 = x0;
        self.touching = target.is_some();
        self.cutting = cutting;
    }

    /// Evaluates `F0 + K (x − x0)`.
    pub fn evaluate(&self, x: Vec3) -> Vec3 {
        self.f0 + self.k * (x - self.x0)
    }
}
