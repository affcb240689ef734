//! Service names (all under `incise/<session>/`) and the QoS of each channel, in one place.
//!
//! Data channels carry the protocol version in their name (`incise/<s>/v1/tool_state`), so peers
//! of different versions never exchange data; the hello channels (`incise/<s>/hello/core`,
//! `incise/<s>/hello/haptic`) are version-independent and carry the frozen [`Hello`] layout, so a
//! mismatch is reported, not silently ignored.

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::endpoint::IpcError;
use crate::wire::{ForceModel, Hello, MAX_TOOLS, Role, Status, ToolState};

/// First component of every service name.
pub const PREFIX: &str = "incise";
/// Haptic → core, one [`ToolState`] per tool per tick.
pub const TOOL_STATE: &str = "tool_state";
/// Core → haptic, one [`ForceModel`] per tool per simulation step.
pub const FORCE_MODEL: &str = "force_model";
/// Core's [`Status`].
pub const STATUS_CORE: &str = "status/core";
/// Haptic loop's [`Status`].
pub const STATUS_HAPTIC: &str = "status/haptic";
/// Core's [`Hello`] (version-independent).
pub const HELLO_CORE: &str = "hello/core";
/// Haptic loop's [`Hello`] (version-independent).
pub const HELLO_HAPTIC: &str = "hello/haptic";

/// Most publishers per data service: one haptic process per tool, plus as many restarted ones
/// whose dead nodes were not yet cleaned up.
pub const MAX_PUBLISHERS: usize = 2 * MAX_TOOLS;
/// Most subscribers per service (the peer, a monitor, a recorder, a bridge).
pub const MAX_SUBSCRIBERS: usize = 4;
/// Most nodes per service.
pub const MAX_NODES: usize = MAX_PUBLISHERS + MAX_SUBSCRIBERS;

/// Checks a session name: 1 to 64 characters of `[A-Za-z0-9_.-]`.
pub fn check_session(session: &str) -> Result<(), IpcError> {
    let ok = !session.is_empty()
        && session.len() <= 64
        && session
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.');
    if ok {
        Ok(())
    } else {
        Err(IpcError::BadSessionName {
            session: session.to_string(),
        })
    }
}

/// `incise/<session>/v<version>/<channel>` for a data channel.
pub fn data_service_name(session: &str, version: u32, channel: &str) -> String {
    format!("{PREFIX}/{session}/v{version}/{channel}")
}

/// `incise/<session>/hello/<core|haptic>`.
pub fn hello_service_name(session: &str, role: Role) -> String {
    let channel = match role {
        Role::Core => HELLO_CORE,
        Role::Haptic => HELLO_HAPTIC,
    };
    format!("{PREFIX}/{session}/{channel}")
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| IpcError::ServiceOpen {
        service: name.to_string(),
        reason: format!("{e:?}"),
    })
}

/// Opens (or creates) a latest-value channel: no history, `buffer` newest samples, safe overflow.
fn latest_value<T>(
    node: &Node<ipc::Service>,
    name: &str,
    history: usize,
    buffer: usize,
) -> Result<PortFactory<ipc::Service, T, ()>, IpcError>
where
    T: core::fmt::Debug + ZeroCopySend + 'static,
{
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .history_size(history)
        .subscriber_max_buffer_size(buffer)
        .enable_safe_overflow(true)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::ServiceOpen {
            service: name.to_string(),
            reason: format!("{e:?}"),
        })
}

/// Tool states: latest value per tool (history 0, buffer [`MAX_TOOLS`] so that several tools on
/// one channel each keep their newest state, safe overflow).
pub fn tool_state_service(
    node: &Node<ipc::Service>,
    session: &str,
    version: u32,
) -> Result<PortFactory<ipc::Service, ToolState, ()>, IpcError> {
    latest_value(
        node,
        &data_service_name(session, version, TOOL_STATE),
        0,
        MAX_TOOLS,
    )
}

/// Force models: latest value per tool (history 0, buffer [`MAX_TOOLS`], safe overflow).
pub fn force_model_service(
    node: &Node<ipc::Service>,
    session: &str,
    version: u32,
) -> Result<PortFactory<ipc::Service, ForceModel, ()>, IpcError> {
    latest_value(
        node,
        &data_service_name(session, version, FORCE_MODEL),
        0,
        MAX_TOOLS,
    )
}

/// A data channel's payload, bound to its channel name and to the function that opens it
/// with its QoS ([`ToolState`]: [`TOOL_STATE`], [`ForceModel`]: [`FORCE_MODEL`]).
pub trait DataChannel: core::fmt::Debug + Copy + ZeroCopySend + 'static {
    /// The channel name under `incise/<session>/v<version>/`.
    const CHANNEL: &'static str;

    /// Opens (or creates) this payload's data service of `session` at `version`.
    fn open_service(
        node: &Node<ipc::Service>,
        session: &str,
        version: u32,
    ) -> Result<PortFactory<ipc::Service, Self, ()>, IpcError>;
}

impl DataChannel for ToolState {
    const CHANNEL: &'static str = TOOL_STATE;

    fn open_service(
        node: &Node<ipc::Service>,
        session: &str,
        version: u32,
    ) -> Result<PortFactory<ipc::Service, Self, ()>, IpcError> {
        tool_state_service(node, session, version)
    }
}

impl DataChannel for ForceModel {
    const CHANNEL: &'static str = FORCE_MODEL;

    fn open_service(
        node: &Node<ipc::Service>,
        session: &str,
        version: u32,
    ) -> Result<PortFactory<ipc::Service, Self, ()>, IpcError> {
        force_model_service(node, session, version)
    }
}

/// The status channel of `role`: [`STATUS_CORE`] or [`STATUS_HAPTIC`].
pub const fn status_channel(role: Role) -> &'static str {
    match role {
        Role::Core => STATUS_CORE,
        Role::Haptic => STATUS_HAPTIC,
    }
}

/// Status of `role`: latest value (history 0, buffer 1, safe overflow).
pub fn status_service(
    node: &Node<ipc::Service>,
    session: &str,
    version: u32,
    role: Role,
) -> Result<PortFactory<ipc::Service, Status, ()>, IpcError> {
    let channel = status_channel(role);
    latest_value(node, &data_service_name(session, version, channel), 0, 1)
}

/// Hello of `role`: history 1 so a late joiner gets the last one at once, buffer 1, safe
/// overflow. Frozen across protocol versions (changing it would break mismatch reporting).
pub fn hello_service(
    node: &Node<ipc::Service>,
    session: &str,
    role: Role,
) -> Result<PortFactory<ipc::Service, Hello, ()>, IpcError> {
    latest_value(node, &hello_service_name(session, role), 1, 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_session_and_version() {
        assert_eq!(data_service_name("s1", 1, TOOL_STATE), "incise/s1/v1/tool_state");
        assert_eq!(hello_service_name("s1", Role::Haptic), "incise/s1/hello/haptic");
        assert!(check_session("demo-42_a.b").is_ok());
        assert!(check_session("").is_err());
        assert!(check_session("a/b").is_err());
        assert!(check_session(&"x".repeat(65)).is_err());
    }
}
