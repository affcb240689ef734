//! [`Endpoint`]: the parts both sides share (session, node, handshake, liveness, status) and
//! the set-up of their ports, written once for any [`EndpointRole`].

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use super::error::{HandshakeError, IpcError, send_error};
use super::handshake::{Handshake, PeerState};
use super::nodes::create_node;
use super::ports::{Pub, Sub, publisher_of, subscriber_of};
use super::role::{EndpointRole, RoleState};
use crate::services::{self, DataChannel};
use crate::wire::{Hello, Status};

/// One end of a session, of role `R` ([`Core`](super::Core) or [`Haptic`](super::Haptic)):
/// use it as [`CoreEndpoint`](super::CoreEndpoint) or [`HapticEndpoint`](super::HapticEndpoint).
#[derive(Debug)]
pub struct Endpoint<R: EndpointRole> {
    pub(super) session: String,
    pub(super) handshake: Handshake,
    /// Our data channel (core: force models; haptic: tool states).
    pub(super) publisher: Pub<R::Publishes>,
    /// The peer's data channel.
    pub(super) subscriber: Sub<R::Receives>,
    status: Pub<Status>,
    peer_status: Sub<Status>,
    /// What `R` keeps of its own.
    pub(super) state: R::State,
    _node: Node<ipc::Service>,
}

impl<R: EndpointRole> Endpoint<R> {
    /// Opens `R`'s end of `session` announcing `hello` (whose role is `R`'s and whose
    /// header carries the protocol version), creating the services the peer has not.
    pub(super) fn open_as(session: &str, hello: Hello) -> Result<Self, IpcError> {
        services::check_session(session)?;
        let version = hello.header.protocol_version;
        let node = create_node(session, R::ROLE)?;
        let handshake = Handshake::open(&node, session, hello, (R::ROLE, R::PEER))?;
        let name = |c| services::data_service_name(session, version, c);
        let publishes = R::Publishes::open_service(&node, session, version)?;
        let receives = R::Receives::open_service(&node, session, version)?;
        let status = services::status_service(&node, session, version, R::ROLE)?;
        let peer_status = services::status_service(&node, session, version, R::PEER)?;
        Ok(Self {
            session: session.to_string(),
            handshake,
            publisher: publisher_of(&publishes, name(R::Publishes::CHANNEL))?,
            subscriber: subscriber_of(&receives, name(R::Receives::CHANNEL))?,
            status: publisher_of(&status, name(services::status_channel(R::ROLE)))?,
            peer_status: subscriber_of(&peer_status, name(services::status_channel(R::PEER)))?,
            state: R::State::default(),
            _node: node,
        })
    }

    /// The session name.
    pub fn session(&self) -> &str {
        &self.session
    }

    /// Our hello (its `instance_id` identifies this process to the peer).
    pub fn hello(&self) -> &Hello {
        &self.handshake.own
    }

    /// Re-publishes our hello when due and reads the peer's; never blocks.
    pub fn poll_handshake(&mut self) -> Result<PeerState, HandshakeError> {
        let r = self.handshake.poll(Instant::now());
        self.state.handshake_polled(self.handshake.peer_restarts);
        r
    }

    /// Polls until a peer of our version is connected, or `timeout` passes.
    pub fn wait_for_peer(&mut self, timeout: Duration) -> Result<Hello, HandshakeError> {
        self.handshake.wait(timeout)
    }

    /// Whether the peer was heard from within [`PEER_TIMEOUT`](super::PEER_TIMEOUT) (as of
    /// the last poll).
    pub fn peer_alive(&self) -> bool {
        matches!(self.handshake.state(Instant::now()), PeerState::Connected(_))
    }

    /// Times a peer with a new instance id replaced the previous one.
    pub fn peer_restarts(&self) -> u64 {
        self.handshake.peer_restarts
    }

    /// Publishes our status.
    pub fn publish_status(&mut self, status: &Status) -> Result<(), IpcError> {
        let service = services::status_channel(R::ROLE);
        self.status
            .send_copy(*status)
            .map_err(|e| send_error(service, e))?;
        Ok(())
    }

    /// The newest status of the peer since the last call, if any (drains the channel).
    pub(super) fn newest_peer_status(&mut self) -> Option<Status> {
        let mut newest = None;
        while let Ok(Some(s)) = self.peer_status.receive() {
            newest = Some(*s.payload());
        }
        newest
    }
}
