//! `incise-ipc`: the wire contract between the Incise core and its haptic-loop process.
//!
//! - [`wire`]: the `#[repr(C)]` messages ([`ToolState`], [`ForceModel`], [`Status`], [`Hello`]).
//! - [`validate`]: checks the core runs on every received message before using it.
//! - [`services`]: service names under a session prefix and the QoS of each channel.
//! - [`endpoint`]: [`CoreEndpoint`] (core side) and [`HapticEndpoint`] (haptic side), the two
//!   roles of one [`Endpoint`] type, with the handshake.
//! - [`stroke`]: the stroke CSV shared by `incise cut` and the scripted device.
//! - [`testing`]: [`testing::wait_until`], the event wait of the workspace's integration tests.

pub mod endpoint;
pub mod services;
pub mod stroke;
pub mod testing;
pub mod validate;
pub mod wire;

pub use endpoint::{
    CoreEndpoint, Endpoint, EndpointRole, HandshakeError, HapticEndpoint, IpcError, NodeInfo, PeerState,
    list_nodes, node_name, remove_dead_nodes,
};
pub use validate::{ForceModelError, ToolStateError};
pub use wire::{ForceModel, Hello, MessageHeader, PROTOCOL_VERSION, Role, Status, ToolState};

/// Lowers iceoryx2's own logging to errors only (it warns, e.g., when no config file exists).
pub fn quiet_iceoryx2_logging() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}
