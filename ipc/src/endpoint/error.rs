//! [`IpcError`] and [`HandshakeError`]: why an endpoint could not be opened or used.

/// Why an endpoint could not be opened or used.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("session name `{session}` is invalid (1-64 characters of A-Z a-z 0-9 _ . -)")]
    BadSessionName { session: String },
    #[error("cannot create iceoryx2 node: {reason}")]
    NodeCreate { reason: String },
    #[error("cannot open iceoryx2 service `{service}`: {reason}")]
    ServiceOpen { service: String, reason: String },
    #[error("cannot create a port on `{service}`: {reason}")]
    PortCreate { service: String, reason: String },
    #[error("cannot send on `{service}`: {reason}")]
    Send { service: &'static str, reason: String },
    #[error("cannot receive on `{service}`: {reason}")]
    Receive { service: &'static str, reason: String },
    #[error(transparent)]
    Handshake(#[from] HandshakeError),
}

/// Why the handshake with the peer failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HandshakeError {
    /// The peer speaks another protocol version.
    #[error(
        "protocol version mismatch: this process speaks Incise protocol v{ours}, the peer speaks \
         v{theirs}; run the core and the haptic loop from the same build"
    )]
    VersionMismatch { ours: u32, theirs: u32 },
    /// The peer's hello has the right version but a wrong size, kind or role.
    #[error("peer hello is malformed: {reason}")]
    BadHello { reason: &'static str },
    /// No hello arrived in time (only from the `wait_for_peer` helpers).
    #[error("no peer hello within {waited_ms} ms")]
    Timeout { waited_ms: u64 },
}

/// A failed port creation on `service`.
pub(super) fn port_error(service: String, e: impl core::fmt::Debug) -> IpcError {
    IpcError::PortCreate {
        service,
        reason: format!("{e:?}"),
    }
}

/// A failed send on `service`.
pub(super) fn send_error(service: &'static str, e: impl core::fmt::Debug) -> IpcError {
    IpcError::Send {
        service,
        reason: format!("{e:?}"),
    }
}

/// A failed receive on `service`.
pub(super) fn receive_error(service: &'static str, e: impl core::fmt::Debug) -> IpcError {
    IpcError::Receive {
        service,
        reason: format!("{e:?}"),
    }
}
