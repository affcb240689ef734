//! What a run of the loop produced ([`LoopReport`]) and why it stopped ([`ExitReason`]).

use std::time::Duration;

use incise_ipc::{HandshakeError, ToolState};

use super::lockstep::LockstepWaitError;
use crate::safety::SafetyParameters;
use crate::stats::LoopStats;

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitReason {
    /// `duration` elapsed.
    Duration,
    /// The device finished and the tail elapsed.
    DeviceFinished,
    /// The stop callback asked (SIGINT/SIGTERM in the binary).
    Signal,
    /// The core speaks another protocol version.
    VersionMismatch,
    /// Lockstep: no core connected, or no answer came, within the lockstep timeout
    /// ([`LockstepWaitError::NoCore`], [`LockstepWaitError::Timeout`]).
    LockstepTimeout,
    /// Lockstep: the core went away or restarted while the loop waited for it
    /// ([`LockstepWaitError::CoreLost`], [`LockstepWaitError::CoreRestarted`]).
    CoreLost,
}

impl ExitReason {
    /// The `exit_reason` string of the stats JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Duration => "duration",
            Self::DeviceFinished => "device_finished",
            Self::Signal => "signal",
            Self::VersionMismatch => "version_mismatch",
            Self::LockstepTimeout => "lockstep_timeout",
            Self::CoreLost => "core_lost",
        }
    }
}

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

/// How the tick loop ended, with the error that ended it.
#[derive(Debug, Clone, Copy)]
pub(super) struct LoopEnd {
    pub(super) reason: ExitReason,
    pub(super) handshake_error: Option<HandshakeError>,
    pub(super) lockstep_error: Option<LockstepWaitError>,
}

impl LoopEnd {
    /// An end without an error.
    pub(super) fn normal(reason: ExitReason) -> Self {
        Self {
            reason,
            handshake_error: None,
            lockstep_error: None,
        }
    }

    /// The core refused us (version mismatch).
    pub(super) fn refused(e: HandshakeError) -> Self {
        Self {
            handshake_error: Some(e),
            ..Self::normal(ExitReason::VersionMismatch)
        }
    }

    /// A lockstep wait failed.
    pub(super) fn lockstep(e: LockstepWaitError) -> Self {
        Self {
            lockstep_error: Some(e),
            ..Self::normal(e.exit_reason())
        }
    }
}
