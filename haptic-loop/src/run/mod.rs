//! The haptic loop: one tick per period, reading the device, publishing the tool state, taking
//! the newest force model, rendering it through the [`ForceFilter`](crate::ForceFilter), and
//! measuring everything. Start at [`run_loop`].
//!
//! Files, bottom up:
//! - `config.rs`: [`LoopConfig`], what a run is asked to do.
//! - `end.rs`: [`ExitReason`] and [`LockstepWaitError`], why a run stopped.
//! - `report.rs`: [`LoopReport`], what it produced.
//! - `tick.rs`: [`run_loop`] and the stages of one tick.
//! - `lockstep.rs`: the lockstep waits (for the core's hello, then for its answer to each
//!   tick); protocol in `docs/haptics.md`, "Lockstep".
//!
//! Nothing in the tick allocates: the send-time ring, histograms, force log and record
//! buffers are allocated before the first tick, and the iceoryx2 calls used per tick
//! (`send_copy`, `receive`) copy into pre-mapped shared memory (`send_copy` as patched in
//! `vendor/PATCHES.md`; `tests/tests/no_alloc_haptic.rs` counts zero; `docs/haptics.md`,
//! "No allocation").
//! Free-running, nothing blocks on the core: every receive is a non-blocking poll, and a silent
//! core only triggers the watchdog fade. In lockstep the loop waits for the core by design,
//! bounded by [`LoopConfig::lockstep_timeout`].

mod config;
mod end;
mod lockstep;
mod report;
mod tick;

pub use config::{DEFAULT_LOCKSTEP_TIMEOUT, DEFAULT_LOG_CAPACITY, LoopConfig};
pub use end::{ExitReason, LockstepWaitError};
pub use report::{ForceLogEntry, LoopReport};
pub use tick::run_loop;
