//! The core (simulation) role: [`Core`], its [`CoreCounters`], and what only
//! [`CoreEndpoint`] does (validate and collect tool states, publish force models).

use std::time::Instant;

use super::common::Endpoint;
use super::error::{IpcError, receive_error, send_error};
use super::role::{EndpointRole, RoleState, sealed};
use crate::services::{FORCE_MODEL, TOOL_STATE};
use crate::validate::ToolStateError;
use crate::wire::{ForceModel, Hello, PROTOCOL_VERSION, Role, Status, ToolState};

/// The core's role: publishes [`ForceModel`]s, receives [`ToolState`]s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Core;

impl sealed::Sealed for Core {}

impl EndpointRole for Core {
    const ROLE: Role = Role::Core;
    const PEER: Role = Role::Haptic;
    type Publishes = ForceModel;
    type Receives = ToolState;
    type State = CoreState;
}

/// Counters of the core side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CoreCounters {
    /// Tool states received (valid or not).
    pub tool_states_received: u64,
    /// Tool states that failed [`ToolState::validate`] and were dropped.
    pub tool_states_rejected: u64,
    /// Force models published.
    pub force_models_sent: u64,
    /// Times a haptic peer with a new instance id replaced the previous one.
    pub peer_restarts: u64,
}

/// What the core side keeps besides the shared parts.
#[derive(Debug, Clone, Copy, Default)]
pub struct CoreState {
    counters: CoreCounters,
    last_rejection: Option<ToolStateError>,
}

impl RoleState for CoreState {
    #[inline]
    fn handshake_polled(&mut self, peer_restarts: u64) {
        self.counters.peer_restarts = peer_restarts;
    }
}

/// The core (simulation) end of a session.
///
/// # Examples
///
/// ```no_run
/// use incise_ipc::{CoreEndpoint, ForceModel};
/// let mut core = CoreEndpoint::open("demo")?;
/// let mut states = Vec::new();
/// loop {
///     core.latest_tool_states(&mut states)?;
///     for s in &states {
///         let mut m = ForceModel::zero(s.tool_id, s.sequence);
///         m.x0 = s.position;
///         core.publish_force(&m)?;
///     }
/// #   break;
/// }
/// # Ok::<(), incise_ipc::IpcError>(())
/// ```
pub type CoreEndpoint = Endpoint<Core>;

impl Endpoint<Core> {
    /// Opens the core end of `session` (creating the services if the haptic side is not there).
    pub fn open(session: &str) -> Result<Self, IpcError> {
        Self::open_with_version(session, PROTOCOL_VERSION)
    }

    /// Like [`open`](Self::open) but announcing another protocol version: only for tests of the
    /// mismatch handling.
    #[doc(hidden)]
    pub fn open_with_version(session: &str, version: u32) -> Result<Self, IpcError> {
        let mut own = Hello::new(Role::Core, &[]);
        own.header.protocol_version = version;
        Self::open_as(session, own)
    }

    /// Replaces `out` with the newest valid state of each tool received since the last call
    /// (empty when nothing new arrived). Invalid states are counted in
    /// [`counters`](Self::counters), remembered in [`last_rejection`](Self::last_rejection) and
    /// dropped. Also polls the handshake (a mismatch shows in [`poll_handshake`](Self::poll_handshake)).
    pub fn latest_tool_states(&mut self, out: &mut Vec<ToolState>) -> Result<usize, IpcError> {
        out.clear();
        let now = Instant::now();
        let _ = self.poll_handshake();
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|e| receive_error(TOOL_STATE, e))?;
            let Some(sample) = sample else { break };
            self.take_tool_state(*sample.payload(), now, out);
        }
        Ok(out.len())
    }

    /// Counts and validates one received state `s`; a valid one replaces its tool's in `out`.
    fn take_tool_state(&mut self, s: ToolState, now: Instant, out: &mut Vec<ToolState>) {
        self.state.counters.tool_states_received += 1;
        self.handshake.seen(now);
        if let Err(e) = s.validate() {
            self.state.counters.tool_states_rejected += 1;
            self.state.last_rejection = Some(e);
            return;
        }
        match out.iter_mut().find(|o| o.tool_id == s.tool_id) {
            Some(o) => *o = s,
            None => out.push(s),
        }
    }

    /// Publishes a force model for one tool.
    /// The model is stamped with this core's tag ([`ForceModel::core_tag`]).
    pub fn publish_force(&mut self, model: &ForceModel) -> Result<(), IpcError> {
        let mut m = *model;
        m.core_tag = self.handshake.own.instance_id as u32;
        self.publisher
            .send_copy(m)
            .map_err(|e| send_error(FORCE_MODEL, e))?;
        self.state.counters.force_models_sent += 1;
        Ok(())
    }

    /// The newest status of the haptic side since the last call, if any (it counts as
    /// hearing from the peer).
    pub fn peer_status(&mut self) -> Option<Status> {
        let newest = self.newest_peer_status();
        if newest.is_some() {
            self.handshake.seen(Instant::now());
        }
        newest
    }

    /// Counters of received, rejected and sent messages.
    pub fn counters(&self) -> CoreCounters {
        self.state.counters
    }

    /// The reason the most recent rejected tool state was rejected.
    pub fn last_rejection(&self) -> Option<ToolStateError> {
        self.state.last_rejection
    }
}
