use std::time::Duration;

use super::{DeviceLimits, DeviceSample, HapticDevice};

/// A device that stays at the origin and discards forces (for benches and smoke tests).
#[derive(Debug, Clone)]
pub struct NullDevice {
    limits: DeviceLimits,
    last_force: [f32; 3],
}

impl NullDevice {
    /// A null device reporting `limits`.
    pub fn new(limits: DeviceLimits) -> Self {
        Self { limits, last_force: [0.0; 3] }
    }

    /// The last force applied.
    pub fn last_force(&self) -> [f32; 3] {
        self.last_force
    }
}

impl HapticDevice for NullDevice {
    fn name(&self) -> &str {
        "null"
    }
    fn limits(&self) -> DeviceLimits {
        self.limits
    }
    fn read(&mut self, _now: Duration) -> DeviceSample {
        DeviceSample::IDLE
    }
    fn apply_force(&mut self, force: [f32; 3]) {
        self.last_force = force;
    }
}
