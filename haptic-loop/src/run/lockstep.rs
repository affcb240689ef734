//! Lockstep: the loop's clock is its tick count, and each tick waits for the core.
//!
//! Before the first tick the loop polls the handshake until a core of its version is
//! connected; on every tick, after publishing sequence `n`, it drains the force-model channel
//! until it has *accepted* (right core, tool, version, finite) a model echoing `n` or later.
//! The wait yields the thread between polls; it ends with a [`LockstepWaitError`] after
//! [`LoopConfig::lockstep_timeout`](super::LoopConfig::lockstep_timeout), when the core
//! restarts, or when it went silent and iceoryx2 no longer lists its process as alive (a slow
//! but live core, e.g. one taking seconds for a step, is waited for up to the timeout).
//! The protocol the core follows is in `docs/haptics.md`, "Lockstep".

use std::time::{Duration, Instant};

use incise_ipc::Role;

use super::report::{ExitReason, LoopEnd};
use super::tick::LoopState;

/// Poll interval while waiting for the core's hello (a process start-up, not a tick).
const HELLO_POLL: Duration = Duration::from_millis(1);
/// How often, while the core is silent, the loop asks iceoryx2 whether its node still lives.
const LIVENESS_EVERY: Duration = Duration::from_millis(100);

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

impl LoopState<'_> {
    /// Lockstep only (free-running: returns at once): polls the handshake until a core of our
    /// version is connected.
    pub(super) fn wait_for_core(&mut self, stop: &dyn Fn() -> bool) -> Result<(), LoopEnd> {
        if !self.config.lockstep {
            return Ok(());
        }
        let since = Instant::now();
        loop {
            self.poll_core().map_err(LoopEnd::refused)?;
            if self.core.connected {
                return Ok(());
            }
            if stop() {
                return Err(LoopEnd::normal(ExitReason::Signal));
            }
            let timeout = self.config.lockstep_timeout;
            if since.elapsed() >= timeout {
                let waited_ms = timeout.as_millis() as u64;
                return Err(LoopEnd::lockstep(LockstepWaitError::NoCore { waited_ms }));
            }
            std::thread::sleep(HELLO_POLL);
        }
    }

    /// Lockstep: takes models (at loop time `now`) until one echoing the sequence just
    /// published, or later, is accepted.
    pub(super) fn wait_for_echo(&mut self, now: Duration, stop: &dyn Fn() -> bool) -> Result<(), LoopEnd> {
        let (since, restarts) = (Instant::now(), self.core.restarts);
        let (tool_id, sequence) = (self.config.tool_id, self.seq);
        let mut checked_at = since;
        loop {
            self.take_models(now);
            if self.filter.model().is_some_and(|m| m.sequence >= sequence) {
                return Ok(());
            }
            self.poll_core().map_err(LoopEnd::refused)?;
            if self.core.restarts != restarts {
                let e = LockstepWaitError::CoreRestarted { tool_id, sequence };
                return Err(LoopEnd::lockstep(e));
            }
            if stop() {
                return Err(LoopEnd::normal(ExitReason::Signal));
            }
            let timeout = self.config.lockstep_timeout;
            if since.elapsed() >= timeout {
                let waited_ms = timeout.as_millis() as u64;
                let e = LockstepWaitError::Timeout {
                    tool_id,
                    sequence,
                    waited_ms,
                };
                return Err(LoopEnd::lockstep(e));
            }
            if !self.endpoint.peer_alive() && checked_at.elapsed() >= LIVENESS_EVERY {
                checked_at = Instant::now();
                if !core_node_alive(&self.config.session) {
                    return Err(LoopEnd::lockstep(LockstepWaitError::CoreLost {
                        tool_id,
                        sequence,
                    }));
                }
            }
            std::thread::yield_now();
        }
    }
}

/// Whether iceoryx2 lists a live core node of `session` (a node whose name it cannot read yet
/// counts as alive). Allocates; called only while the core is silent.
fn core_node_alive(session: &str) -> bool {
    let name = incise_ipc::node_name(session, Role::Core);
    incise_ipc::list_nodes()
        .iter()
        .any(|n| n.alive && (n.name == name || n.name.is_empty()))
}
