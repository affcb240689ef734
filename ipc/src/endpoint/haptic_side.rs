//! The haptic-loop role: [`Haptic`], and what only [`HapticEndpoint`] does (publish tool
//! states, receive force models).

use std::time::Instant;

use super::common::Endpoint;
use super::error::{IpcError, receive_error, send_error};
use super::role::{EndpointRole, sealed};
use crate::services::{FORCE_MODEL, TOOL_STATE};
use crate::wire::{ForceModel, Hello, Role, Status, ToolState};

/// The haptic loop's role: publishes [`ToolState`]s, receives [`ForceModel`]s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Haptic;

impl sealed::Sealed for Haptic {}

impl EndpointRole for Haptic {
    const ROLE: Role = Role::Haptic;
    const PEER: Role = Role::Core;
    type Publishes = ToolState;
    type Receives = ForceModel;
    type State = ();
}

/// The haptic-loop end of a session.
///
/// # Examples
///
/// ```no_run
/// use incise_ipc::{HapticEndpoint, Hello, Role, ToolState};
/// let mut hello = Hello::new(Role::Haptic, &[0]);
/// hello.max_force = 5.0;
/// let mut haptic = HapticEndpoint::connect("demo", hello)?;
/// haptic.publish_tool_state(&ToolState::new(0, 1, [0.0; 3], [0.0, 0.0, 0.0, 1.0], 0.0))?;
/// while let Some(model) = haptic.receive_force_model()? {
///     println!("F0 = {:?}", model.f0);
/// }
/// # Ok::<(), incise_ipc::IpcError>(())
/// ```
pub type HapticEndpoint = Endpoint<Haptic>;

impl Endpoint<Haptic> {
    /// Connects the haptic end of `session` with our `hello` (role forced to haptic; the protocol
    /// version is taken from `hello.header`). Does not wait for the core.
    pub fn connect(session: &str, mut hello: Hello) -> Result<Self, IpcError> {
        hello.role = Role::Haptic as u32;
        Self::open_as(session, hello)
    }

    /// Publishes a tool state as given (no validation: the core validates).
    pub fn publish_tool_state(&mut self, state: &ToolState) -> Result<(), IpcError> {
        self.publisher
            .send_copy(*state)
            .map_err(|e| send_error(TOOL_STATE, e))?;
        Ok(())
    }

    /// The oldest buffered force model (of any tool), unvalidated; `None` when drained.
    pub fn receive_force_model(&mut self) -> Result<Option<ForceModel>, IpcError> {
        let s = self
            .subscriber
            .receive()
            .map_err(|e| receive_error(FORCE_MODEL, e))?;
        Ok(s.map(|s| {
            self.handshake.seen(Instant::now());
            *s.payload()
        }))
    }

    /// The newest status of the core since the last call, if any.
    pub fn peer_status(&mut self) -> Option<Status> {
        self.newest_peer_status()
    }
}
