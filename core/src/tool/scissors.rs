//! Scissors: two blades about a pivot, opened by the jaw angle.
//!
//! Frame: the pivot is the tool origin; the blades point along the tool's +x axis and
//! open in its xz-plane. The upper blade (active edge 0, [`Behaviour::Cut`]) runs from
//! the pivot to `L·(cos(j/2), 0, sin(j/2))`, the lower blade (edge 1,
//! [`Behaviour::Push`], the stabilising blade) to `L·(cos(j/2), 0, −sin(j/2))`, where
//! `j` is the jaw angle clamped to `[jaw_min, jaw_max]`. Each blade's cutting direction
//! is its closing direction (perpendicular to it in the xz-plane, towards the other
//! blade). The upper blade may cut only while the jaw closes (`j` decreasing) on tissue
//! between the blades (straddling), or once the blades meet (`j ≤ jaw_meet`, pinching);
//! otherwise both push. A negative `jaw_min` lets the blades pass each other as real
//! blades do.

use glam::Vec3;

use crate::tool::edge::{Behaviour, ToolPose, WorldEdge};

/// Scissors parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scissors {
    /// Blade length (mesh units).
    pub blade_length: f32,
    /// Smallest jaw angle (radians); default −0.05.
    pub jaw_min: f32,
    /// Largest jaw angle (radians); default 0.8.
    pub jaw_max: f32,
    /// Jaw angle at which the blades meet (pinch cuts allowed below it); default 0.02.
    pub jaw_meet: f32,
}

impl Scissors {
    /// Scissors with blades of `blade_length` and the default jaw range.
    pub fn new(blade_length: f32) -> Self {
        Self {
            blade_length,
            jaw_min: -0.05,
            jaw_max: 0.8,
            jaw_meet: 0.02,
        }
    }

    /// The jaw clamped to the allowed range.
    pub fn clamp_jaw(&self, jaw: f32) -> f32 {
        if jaw.is_finite() {
            jaw.clamp(self.jaw_min, self.jaw_max)
        } else {
            self.jaw_max
        }
    }

    /// Blade directions and closing directions in the tool frame at jaw `j`:
    /// `[(upper, upper_closing), (lower, lower_closing)]`.
    pub fn local_blades(&self, jaw: f32) -> [(Vec3, Vec3); 2] {
        let h = 0.5 * self.clamp_jaw(jaw);
        let (s, c) = h.sin_cos();
        [
            (Vec3::new(c, 0.0, s), Vec3::new(s, 0.0, -c)),
            (Vec3::new(c, 0.0, -s), Vec3::new(s, 0.0, c)),
        ]
    }

    /// Whether a point (tool frame) lies between the blades at jaw `j` (within the
    /// wedge, along the blades).
    pub fn local_between(&self, p: Vec3, jaw: f32) -> bool {
        let h = 0.5 * self.clamp_jaw(jaw).max(0.0);
        if p.x <= 0.0 || p.x > self.blade_length {
            return false;
        }
        let angle = p.z.atan2(p.x);
        angle.abs() <= h + 1e-3
    }

    /// Appends the two blades at `pose` (jaw from the pose, `prev_jaw` the jaw before).
    pub(crate) fn world_edges(&self, pose: &ToolPose, prev_jaw: f32, out: &mut Vec<WorldEdge>) {
        let closing = self.clamp_jaw(pose.jaw) < self.clamp_jaw(prev_jaw) - 1e-6;
        for (k, (dir, close)) in self.local_blades(pose.jaw).into_iter().enumerate() {
            out.push(WorldEdge {
                a: pose.position,
                b: pose.to_world(dir * self.blade_length),
                behaviour: if k == 0 { Behaviour::Cut } else { Behaviour::Push },
                cut_direction: pose.orientation * close,
                may_cut: closing,
            });
        }
    }
}
