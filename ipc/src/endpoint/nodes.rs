//! The iceoryx2 nodes of a session: their names, the list of the installation's nodes, the
//! clean-up of dead ones, and the creation of an endpoint's own node.

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use super::error::IpcError;
use crate::wire::Role;

/// The iceoryx2 node name of one side of a session: `incise-<core|haptic>-<session>`.
pub fn node_name(session: &str, role: Role) -> String {
    let r = match role {
        Role::Core => "core",
        Role::Haptic => "haptic",
    };
    format!("incise-{r}-{session}")
}

/// A node of the local iceoryx2 installation, as [`list_nodes`] sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The node's name (empty when its details cannot be read).
    pub name: String,
    /// Whether its process is alive (`false`: it died without cleaning up).
    pub alive: bool,
}

/// Every node of the local iceoryx2 installation (alive and dead); nodes whose state
/// cannot be read (being created or removed) are left out.
pub fn list_nodes() -> Vec<NodeInfo> {
    let mut out = Vec::new();
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        match &state {
            NodeState::Alive(v) => out.push(node_info(v, true)),
            NodeState::Dead(v) => out.push(node_info(v, false)),
            _ => {}
        }
        CallbackProgression::Continue
    });
    out
}

/// The [`NodeInfo`] of a listed node `v`.
fn node_info(v: &impl NodeView, alive: bool) -> NodeInfo {
    NodeInfo {
        name: v
            .details()
            .as_ref()
            .map(|d| d.name().to_string())
            .unwrap_or_default(),
        alive,
    }
}

/// Removes the shared-memory segments, locks and service registrations left behind by
/// every dead node (a process that was SIGKILLed or crashed), using iceoryx2's dead-node
/// detection. Returns how many dead nodes were cleaned up. Every endpoint calls this when
/// it opens, so stale segments of a crashed session are gone at the next start.
pub fn remove_dead_nodes() -> usize {
    let mut dead = Vec::new();
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(v) = state {
            dead.push(v);
        }
        CallbackProgression::Continue
    });
    dead.into_iter()
        .filter(|v| v.clone().try_remove_stale_resources().is_ok())
        .count()
}

/// Creates the node of `role` in `session`, after cleaning up dead nodes.
pub(super) fn create_node(session: &str, role: Role) -> Result<Node<ipc::Service>, IpcError> {
    // iceoryx2 warns on stderr that it found no config file and uses its defaults, which
    // is what we want; keep its errors, let IOX2_LOG_LEVEL override.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let cleaned = remove_dead_nodes();
    if cleaned > 0 {
        eprintln!("incise-ipc: removed the stale resources of {cleaned} dead iceoryx2 node(s)");
    }
    let name = NodeName::new(&node_name(session, role)).map_err(|e| IpcError::NodeCreate {
        reason: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IpcError::NodeCreate {
            reason: format!("{e:?}"),
        })
}
