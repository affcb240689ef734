//! What a run of the loop produced: [`LoopReport`] and the rows of its force log.

use std::time::Duration;

use incise_ipc::{HandshakeError, ToolState};

use super::end::{ExitReason, LockstepWaitError};
use crate::safety::SafetyParameters;
use crate::stats::LoopStats;

/// One row of the force log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLogEntry {
    /// Loop time, s (virtual in lockstep).
    pub t: f64,
    /// Rendered force, N.
    pub force: [f32; 3],
    /// Time since the last accepted force model, ms (negative: none yet).
    pub model_age_ms: f32,
}

/// What a run of the loop produced.
#[derive(Debug, Clone)]
pub struct LoopReport {
    pub exit_reason: ExitReason,
    /// Set when the exit reason is [`ExitReason::VersionMismatch`].
    pub handshake_error: Option<HandshakeError>,
    /// Set when the exit reason is [`ExitReason::LockstepTimeout`] or [`ExitReason::CoreLost`].
    pub lockstep_error: Option<LockstepWaitError>,
    pub stats: LoopStats,
    pub elapsed: Duration,
    pub device_name: String,
    /// Limits actually enforced (CLI and device, the smaller of each).
    pub safety: SafetyParameters,
    /// Whether this run was in lockstep.
    pub lockstep: bool,
    pub core_connected: bool,
    pub core_restarts: u64,
    pub force_log: Vec<ForceLogEntry>,
    pub record: Vec<ToolState>,
}

impl LoopReport {
    /// The text of the error that ended the run (handshake or lockstep), if one did.
    pub fn error_text(&self) -> Option<String> {
        match (&self.handshake_error, &self.lockstep_error) {
            (Some(e), _) => Some(e.to_string()),
            (None, Some(e)) => Some(e.to_string()),
            (None, None) => None,
        }
    }
}
