//! `incise-haptic-loop`: the 1 kHz haptic-rate process of Incise.
//!
//! Start at [`run_loop`] with a [`LoopConfig`] and a [`HapticDevice`]. Modules:
//! [`device`] (the trait and the null, scripted and replay devices), [`rate`] (deadline-based
//! sleep-then-spin timing, pinning), [`safety`] (force evaluation, clamps, watchdog and
//! instability fades),
//! [`stats`] (allocation-free histograms), [`run`] (the loop, free-running or in lockstep),
//! [`output`] (stats JSON, force log).

pub mod device;
pub mod output;
pub mod rate;
pub mod run;
pub mod safety;
pub mod stats;

pub use device::{
    DeviceLimits, DeviceSample, DeviceSpec, HapticDevice, NullDevice, ReplayDevice, ScriptedDevice,
};
pub use run::{ExitReason, ForceLogEntry, LockstepWaitError, LoopConfig, LoopReport, run_loop};
pub use safety::{ForceFilter, SafetyParameters};
