//! The hello exchange both endpoints run, and what it tells of the peer ([`PeerState`]).

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use super::error::{HandshakeError, IpcError};
use super::ports::{Pub, Sub, publisher_of, subscriber_of};
use crate::services;
use crate::wire::{Hello, MessageKind, Role};

/// How often each side re-publishes its [`Hello`].
pub const HELLO_PERIOD: Duration = Duration::from_millis(100);
/// A peer from which nothing (hello, status or data) arrived for this long is not alive.
pub const PEER_TIMEOUT: Duration = Duration::from_millis(500);

/// What this side knows of its peer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PeerState {
    /// No hello seen yet.
    Waiting,
    /// The peer's hello, and it was heard from within [`PEER_TIMEOUT`].
    Connected(Hello),
    /// The peer's last hello, but it went silent (died or hangs).
    Lost(Hello),
}

/// Hello exchange shared by both endpoints.
#[derive(Debug)]
pub(super) struct Handshake {
    pub(super) own: Hello,
    publisher: Pub<Hello>,
    subscriber: Sub<Hello>,
    last_sent: Option<Instant>,
    peer: Option<Hello>,
    last_seen: Option<Instant>,
    refused: Option<HandshakeError>,
    pub(super) peer_restarts: u64,
}

impl Handshake {
    /// Opens the hello ports of `session`: publishing `own` as `own_role`, reading `peer_role`'s.
    pub(super) fn open(
        node: &Node<ipc::Service>,
        session: &str,
        own: Hello,
        (own_role, peer_role): (Role, Role),
    ) -> Result<Self, IpcError> {
        let out = services::hello_service(node, session, own_role)?;
        let inp = services::hello_service(node, session, peer_role)?;
        let publisher = publisher_of(&out, services::hello_service_name(session, own_role))?;
        let subscriber = subscriber_of(&inp, services::hello_service_name(session, peer_role))?;
        Ok(Self {
            own,
            publisher,
            subscriber,
            last_sent: None,
            peer: None,
            last_seen: None,
            refused: None,
            peer_restarts: 0,
        })
    }

    /// Whether the peer's hello `h` is one we can talk to.
    fn check(&self, h: &Hello) -> Result<(), HandshakeError> {
        let ours = self.own.header.protocol_version;
        if h.header.protocol_version != ours {
            return Err(HandshakeError::VersionMismatch {
                ours,
                theirs: h.header.protocol_version,
            });
        }
        if h.header.message_size as usize != size_of::<Hello>() || h.header.kind != MessageKind::Hello as u32
        {
            return Err(HandshakeError::BadHello {
                reason: "wrong size or kind",
            });
        }
        if h.role == self.own.role {
            return Err(HandshakeError::BadHello {
                reason: "peer claims our own role",
            });
        }
        Ok(())
    }

    /// Re-publishes our hello when due, reads the peer's, and says where the peer stands.
    pub(super) fn poll(&mut self, now: Instant) -> Result<PeerState, HandshakeError> {
        if self
            .last_sent
            .is_none_or(|t| now.duration_since(t) >= HELLO_PERIOD)
        {
            // A failed hello send is retried next period; data still flows.
            let _ = self.publisher.send_copy(self.own);
            self.last_sent = Some(now);
        }
        while let Ok(Some(sample)) = self.subscriber.receive() {
            let h = *sample.payload();
            self.take_hello(h, now);
        }
        if let Some(e) = self.refused {
            return Err(e);
        }
        Ok(self.state(now))
    }

    /// Takes one received hello `h`: the new peer, or the reason it is refused.
    fn take_hello(&mut self, h: Hello, now: Instant) {
        match self.check(&h) {
            Ok(()) => {
                self.refused = None;
                if self.peer.is_some_and(|p| p.instance_id != h.instance_id) {
                    self.peer_restarts += 1;
                }
                self.peer = Some(h);
                self.last_seen = Some(now);
            }
            Err(e) => self.refused = Some(e),
        }
    }

    /// The peer's state as of `now`, from what was last received.
    pub(super) fn state(&self, now: Instant) -> PeerState {
        match (self.peer, self.last_seen) {
            (Some(p), Some(t)) if now.duration_since(t) <= PEER_TIMEOUT => PeerState::Connected(p),
            (Some(p), _) => PeerState::Lost(p),
            _ => PeerState::Waiting,
        }
    }

    /// Something of the peer's arrived at `now` (it is alive, once its hello was seen).
    pub(super) fn seen(&mut self, now: Instant) {
        if self.peer.is_some() {
            self.last_seen = Some(now);
        }
    }

    /// Polls until a peer of our version is connected, or `timeout` passes.
    pub(super) fn wait(&mut self, timeout: Duration) -> Result<Hello, HandshakeError> {
        let start = Instant::now();
        loop {
            let now = Instant::now();
            if let PeerState::Connected(h) = self.poll(now)? {
                return Ok(h);
            }
            if now.duration_since(start) >= timeout {
                return Err(HandshakeError::Timeout {
                    waited_ms: timeout.as_millis() as u64,
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
