//! The two ends of a session: [`CoreEndpoint`] (simulation process) and [`HapticEndpoint`]
//! (haptic-loop process), and the handshake between them.
//!
//! # Design
//!
//! Both ends are one type, [`Endpoint<R>`](Endpoint), generic over a sealed [`EndpointRole`]
//! that only the zero-sized [`Core`] and [`Haptic`] implement. A role names its [`Role`]
//! (node name, hello and status channels) and its peer's, the payload it publishes and the one
//! it receives (each a [`DataChannel`](crate::services::DataChannel) that knows its channel
//! name and QoS), and the [`RoleState`] it keeps of its own ([`CoreState`]: counters and the
//! last rejection; the haptic side keeps nothing). Everything the two sides share is written
//! once in `impl<R> Endpoint<R>`: opening the session (node, handshake, the four ports),
//! `session`, `hello`, `poll_handshake`, `wait_for_peer`, `peer_alive`, `peer_restarts` and
//! `publish_status`. What only one side does lives in `impl Endpoint<Core>` (`open`,
//! `latest_tool_states`, `publish_force`, `counters`, `last_rejection`) and
//! `impl Endpoint<Haptic>` (`connect`, `publish_tool_state`, `receive_force_model`); each has
//! its own `peer_status`, since only the core counts a peer status as hearing from the peer.
//!
//! Files, bottom up: `error.rs` ([`IpcError`], [`HandshakeError`]), `nodes.rs` (node names,
//! listing and cleaning up nodes), `ports.rs` (port types and their creation), `handshake.rs` (the hello exchange, [`PeerState`]),
//! `role.rs` ([`EndpointRole`]), `common.rs` ([`Endpoint`] and its shared methods),
//! `core_side.rs` and `haptic_side.rs` (each role and its own methods).
//!
//! # Handshake
//!
//! Each side re-publishes its [`Hello`](crate::Hello) every [`HELLO_PERIOD`] on its own
//! version-independent hello service (history 1) and reads the other's. Nothing waits for the
//! other side, so either process may start first, and a restarted process (new
//! `instance_id`) is picked up by the running one. A hello of another protocol version makes
//! `poll_handshake` return [`HandshakeError::VersionMismatch`]; the data services are named with
//! the version, so no data crosses between mismatched peers either way.
//!
//! Endpoints are not `Send` (iceoryx2's single-threaded `ipc::Service` ports, no locks on the
//! hot path): open each on the thread that uses it.
//!
//! Nothing here blocks, and after `open`/`connect` nothing of ours allocates except
//! [`CoreEndpoint::latest_tool_states`] growing its output vector up to the number of tools.
//! Publishing and receiving allocate nothing either (`send_copy` as patched in
//! `vendor/PATCHES.md`; `tests/tests/no_alloc_haptic.rs`).
//!
//! [`Role`]: crate::Role

mod common;
mod core_side;
mod error;
mod handshake;
mod haptic_side;
mod nodes;
mod ports;
mod role;

pub use common::Endpoint;
pub use core_side::{Core, CoreCounters, CoreEndpoint, CoreState};
pub use error::{HandshakeError, IpcError};
pub use handshake::{HELLO_PERIOD, PEER_TIMEOUT, PeerState};
pub use haptic_side::{Haptic, HapticEndpoint};
pub use nodes::{NodeInfo, list_nodes, node_name, remove_dead_nodes};
pub use role::{EndpointRole, RoleState};
