//! [`EndpointRole`]: what makes an [`Endpoint`](super::Endpoint) the core's or the haptic
//! loop's end. Sealed: its only implementors are [`Core`](super::Core) and
//! [`Haptic`](super::Haptic).

use core::fmt::Debug;

use crate::services::DataChannel;
use crate::wire::Role;

/// Keeps [`EndpointRole`] to the two roles of this crate.
pub(super) mod sealed {
    /// Implemented only by [`Core`](crate::endpoint::Core) and
    /// [`Haptic`](crate::endpoint::Haptic).
    pub trait Sealed {}
}

/// One side of a session, as a zero-sized type: its [`Role`], the payload it publishes and the
/// one it receives (each bound to its channel by [`DataChannel`]), and what it keeps of its
/// own besides the shared parts.
pub trait EndpointRole: sealed::Sealed + Debug + Sized + 'static {
    /// This side's role (its node name, hello and status channels).
    const ROLE: Role;
    /// The other side's role.
    const PEER: Role;
    /// What this side publishes on its data channel.
    type Publishes: DataChannel;
    /// What this side receives on the peer's data channel.
    type Receives: DataChannel;
    /// What this side keeps besides the ports and the handshake (counters, the last rejection).
    type State: RoleState;
}

/// The role-specific part of an endpoint's state.
pub trait RoleState: Debug + Default {
    /// Called after every handshake poll with the peer restarts counted so far.
    #[inline]
    fn handshake_polled(&mut self, _peer_restarts: u64) {}
}

/// The haptic side keeps nothing of its own.
impl RoleState for () {}
