use std::time::Duration;

use incise_ipc::stroke::{StrokeSample, sample_at};
use incise_ipc::wire::buttons;

use super::{DeviceLimits, DeviceSample, HapticDevice};

/// Plays a stroke (the CSV of `incise cut`): the pose at loop time `t` is the stroke sampled at
/// `t` (linear/nlerp), held at the last sample after the end, where `finished` becomes true.
#[derive(Debug, Clone)]
pub struct ScriptedDevice {
    stroke: Vec<StrokeSample>,
    limits: DeviceLimits,
    last_force: [f32; 3],
}

impl ScriptedDevice {
    /// A device playing `stroke` (must be non-empty and sorted, as `read_stroke` guarantees).
    pub fn new(stroke: Vec<StrokeSample>, limits: DeviceLimits) -> Self {
        Self { stroke, limits, last_force: [0.0; 3] }
    }

    /// Duration of the stroke in seconds (time of its last sample).
    pub fn duration_s(&self) -> f64 {
        self.stroke.last().map_or(0.0, |s| s.t)
    }

    /// The last force applied.
    pub fn last_force(&self) -> [f32; 3] {
        self.last_force
    }
}

impl HapticDevice for ScriptedDevice {
    fn name(&self) -> &str {
        "scripted"
    }
    fn limits(&self) -> DeviceLimits {
        self.limits
    }
    fn read(&mut self, now: Duration) -> DeviceSample {
        let t = now.as_secs_f64();
        let Some(s) = sample_at(&self.stroke, t) else {
            return DeviceSample { finished: true, ..DeviceSample::IDLE };
        };
        let finished = t >= self.duration_s();
        DeviceSample {
            position: s.position,
            orientation: s.orientation,
            jaw: s.jaw,
            buttons: if finished { buttons::STROKE_END } else { 0 },
            finished,
        }
    }
    fn apply_force(&mut self, force: [f32; 3]) {
        self.last_force = force;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripted_device_follows_the_stroke_and_finishes_at_its_end() {
        let text = "t,px,py,pz,qx,qy,qz,qw,jaw\n0,0,0,0,0,0,0,1,0\n0.1,1,0,0,0,0,0,1,0\n";
        let stroke = incise_ipc::stroke::parse_stroke(text).unwrap();
        let mut d = ScriptedDevice::new(stroke, DeviceLimits { max_force: 1.0, max_force_rate: 1.0 });
        let a = d.read(Duration::from_millis(50));
        assert!((a.position[0] - 0.5).abs() < 1e-6 && !a.finished);
        let b = d.read(Duration::from_millis(150));
        assert_eq!(b.position[0], 1.0);
        assert!(b.finished && b.buttons & buttons::STROKE_END != 0);
    }
}
