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

use super::end::{ExitReason, LockstepWaitError, LoopEnd};
use super::tick::LoopState;

/// Poll interval while waiting for the core's hello (a process start-up, not a tick).
const HELLO_POLL: Duration = Duration::from_millis(1);
/// How often, while the core is silent, the loop asks iceoryx2 whether its node still lives.
const LIVENESS_EVERY: Duration = Duration::from_millis(100);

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
        let mut wait = EchoWait::start(self);
        loop {
            self.take_models(now);
            if self.filter.model().is_some_and(|m| m.sequence >= wait.sequence) {
                return Ok(());
            }
            self.poll_core().map_err(LoopEnd::refused)?;
            self.check_echo_wait(&mut wait, stop)?;
            std::thread::yield_now();
        }
    }

    /// Ends the echo wait when the core restarted, a stop is requested, the timeout passed,
    /// or the silent core's process is gone.
    fn check_echo_wait(&self, wait: &mut EchoWait, stop: &dyn Fn() -> bool) -> Result<(), LoopEnd> {
        let (tool_id, sequence) = (wait.tool_id, wait.sequence);
        if self.core.restarts != wait.restarts {
            let e = LockstepWaitError::CoreRestarted { tool_id, sequence };
            return Err(LoopEnd::lockstep(e));
        }
        if stop() {
            return Err(LoopEnd::normal(ExitReason::Signal));
        }
        let timeout = self.config.lockstep_timeout;
        if wait.since.elapsed() >= timeout {
            let waited_ms = timeout.as_millis() as u64;
            let e = LockstepWaitError::Timeout {
                tool_id,
                sequence,
                waited_ms,
            };
            return Err(LoopEnd::lockstep(e));
        }
        if !self.endpoint.peer_alive() && wait.checked_at.elapsed() >= LIVENESS_EVERY {
            wait.checked_at = Instant::now();
            if !core_node_alive(&self.config.session) {
                return Err(LoopEnd::lockstep(LockstepWaitError::CoreLost {
                    tool_id,
                    sequence,
                }));
            }
        }
        Ok(())
    }
}

/// One tick's wait for the core's answer: what it waits for and since when.
#[derive(Debug, Clone, Copy)]
struct EchoWait {
    /// When the wait began.
    since: Instant,
    /// The core restarts counted when it began (another restart ends the wait).
    restarts: u64,
    /// When the core's node was last looked up while the core was silent.
    checked_at: Instant,
    tool_id: u32,
    /// The sequence just published, which the answer must echo (or pass).
    sequence: u64,
}

impl EchoWait {
    /// A wait starting now for the answer to the sequence `lp` just published.
    fn start(lp: &LoopState<'_>) -> Self {
        let since = Instant::now();
        Self {
            since,
            restarts: lp.core.restarts,
            checked_at: since,
            tool_id: lp.config.tool_id,
            sequence: lp.seq,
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
