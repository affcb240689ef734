//! `incise-haptic-loop`: the 1 kHz haptic-rate process of Incise.
//!
//! Start at [`run_loop`] with a [`LoopConfig`] and a [`HapticDevice`]. Modules:
//! [`device`] (the trait and the null, scripted and replay devices), [`rate`] (deadline-based
//! sleep-then-spin timing, pinning), [`safety`] (force evaluation, clamps, watchdog fade),
//! [`stats`] (allocation-free histograms), [`run`] (the loop), [`output`] (stats JSON, force log).

pub mod device;
pub mod output;
pub mod rate;
pub mod run;
pub mod safety;
pub mod stats;

pub use device::{DeviceLimits, DeviceSample, DeviceSpec, HapticDevice, NullDevice, ReplayDevice, ScriptedDevice};
pub use run::{ExitReason, ForceLogEntry, LoopConfig, LoopReport, run_loop};
pub use safety::{ForceFilter, SafetyParameters};
