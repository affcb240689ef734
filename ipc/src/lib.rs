//! `incise-ipc`: the wire contract between the Incise core and its haptic-loop process.
//!
//! - [`wire`]: the `#[repr(C)]` messages ([`ToolState`], [`ForceModel`], [`Status`], [`Hello`]).
//! - [`validate`]: checks the core runs on every received message before using it.
//! - [`services`]: service names under a session prefix and the QoS of each channel.
//! - [`endpoint`]: [`CoreEndpoint`] (core side) and [`HapticEndpoint`] (haptic side), with the
//!   handshake.
//! - [`stroke`]: the stroke CSV shared by `incise cut` and the scripted device.

pub mod endpoint;
pub mod services;
pub mod stroke;
pub mod validate;
pub mod wire;

pub use endpoint::{CoreEndpoint, HandshakeError, HapticEndpoint, IpcError, PeerState};
pub use validate::{ForceModelError, ToolStateError};
pub use wire::{ForceModel, Hello, MessageHeader, PROTOCOL_VERSION, Role, Status, ToolState};
