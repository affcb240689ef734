//! Why a run of the loop ends: [`ExitReason`], [`LockstepWaitError`] (a failed lockstep wait)
//! and `LoopEnd` (the reason with the error that ended the ticks). Below both the ticks and the
//! lockstep waits, which end runs, and the report, which records why.

use incise_ipc::HandshakeError;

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

/// Why a lockstep run could not go on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LockstepWaitError {
    /// No core of our version connected before the first tick.
    #[error(
        "lockstep: no core connected within {waited_ms} ms (start `incise serve --lockstep` on the \
         same session)"
    )]
    NoCore { waited_ms: u64 },
    /// The core did not answer `sequence` in time.
    #[error(
        "lockstep: no force model for tool {tool_id} echoing sequence {sequence} within {waited_ms} \
         ms (is the core stepping in lockstep?)"
    )]
    Timeout {
        tool_id: u32,
        sequence: u64,
        waited_ms: u64,
    },
    /// The core's process went away while the loop waited for its answer to `sequence`.
    #[error("lockstep: the core went away while tool {tool_id} waited for its answer to sequence {sequence}")]
    CoreLost { tool_id: u32, sequence: u64 },
    /// Another core instance took over while the loop waited for `sequence`: it has not
    /// simulated the states before, so the run cannot go on.
    #[error(
        "lockstep: the core restarted while tool {tool_id} waited for its answer to sequence \
         {sequence}; a lockstep run cannot go on in another core's simulation"
    )]
    CoreRestarted { tool_id: u32, sequence: u64 },
}

impl LockstepWaitError {
    /// The [`ExitReason`] this error ends the loop with.
    pub fn exit_reason(&self) -> ExitReason {
        match self {
            Self::NoCore { .. } | Self::Timeout { .. } => ExitReason::LockstepTimeout,
            Self::CoreLost { .. } | Self::CoreRestarted { .. } => ExitReason::CoreLost,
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
