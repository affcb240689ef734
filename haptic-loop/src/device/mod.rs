//! Haptic devices behind one small trait, [`HapticDevice`], and the built-in ones: [`NullDevice`],
//! [`ScriptedDevice`] (a stroke CSV) and [`ReplayDevice`] (a recorded session).
//!
//! A hardware driver (OpenHaptics, Force Dimension DHD, Haply) implements the trait; see
//! `docs/haptics.md`. The loop calls [`HapticDevice::read`] then [`HapticDevice::apply_force`]
//! once per tick, from one thread, and never calls anything that may allocate or block in between.

mod null;
mod replay;
mod scripted;

pub use null::NullDevice;
pub use replay::{ReplayDevice, ReplayError, read_record, write_record};
pub use scripted::ScriptedDevice;

use std::time::Duration;

/// Force limits of a device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceLimits {
    /// Largest force magnitude the device may render, N.
    pub max_force: f32,
    /// Largest rate of change of the force magnitude (per component vector), N/s.
    pub max_force_rate: f32,
}

/// One reading of the device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceSample {
    /// Tool origin, mesh units (a driver maps device coordinates to the scene).
    pub position: [f32; 3],
    /// Unit quaternion `[x, y, z, w]`.
    pub orientation: [f32; 4],
    /// Jaw angle, radians.
    pub jaw: f32,
    /// `incise_ipc::wire::buttons` flags.
    pub buttons: u32,
    /// The device has nothing more to give (end of a script or a recording).
    pub finished: bool,
}

impl DeviceSample {
    /// The identity pose at the origin.
    pub const IDLE: Self =
        Self { position: [0.0; 3], orientation: [0.0, 0.0, 0.0, 1.0], jaw: 0.0, buttons: 0, finished: false };
}

/// A haptic device as the loop sees it. Implementations must not block or allocate in `read` and
/// `apply_force` (they run at 1 kHz inside the deadline).
pub trait HapticDevice: Send {
    /// A short name for logs and the stats file.
    fn name(&self) -> &str;
    /// The device's force limits; the loop enforces the smaller of these and its CLI limits.
    fn limits(&self) -> DeviceLimits;
    /// Reads the pose at loop time `now` (time since the loop started).
    fn read(&mut self, now: Duration) -> DeviceSample;
    /// Renders `force` (N, scene axes) until the next call. The loop has already clamped it.
    fn apply_force(&mut self, force: [f32; 3]);
}

/// Which device `--device` asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceSpec {
    /// `null`
    Null,
    /// `scripted:PATH` (a stroke CSV)
    Scripted(std::path::PathBuf),
    /// `replay:PATH` (a file written by `--record`)
    Replay(std::path::PathBuf),
}

/// Why a `--device` argument is not understood.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown device `{spec}`: expected `null`, `scripted:PATH` or `replay:PATH`")]
pub struct DeviceSpecParseError {
    pub spec: String,
}

impl std::str::FromStr for DeviceSpec {
    type Err = DeviceSpecParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.split_once(':') {
            None if s == "null" => Ok(Self::Null),
            Some(("scripted", p)) if !p.is_empty() => Ok(Self::Scripted(p.into())),
            Some(("replay", p)) if !p.is_empty() => Ok(Self::Replay(p.into())),
            _ => Err(DeviceSpecParseError { spec: s.to_string() }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_specs_parse() {
        assert_eq!("null".parse::<DeviceSpec>(), Ok(DeviceSpec::Null));
        assert_eq!("scripted:a/b.csv".parse::<DeviceSpec>(), Ok(DeviceSpec::Scripted("a/b.csv".into())));
        assert_eq!("replay:r.bin".parse::<DeviceSpec>(), Ok(DeviceSpec::Replay("r.bin".into())));
        assert!("scripted:".parse::<DeviceSpec>().is_err());
        assert!("phantom".parse::<DeviceSpec>().is_err());
    }
}
