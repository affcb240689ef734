//! The two ends of a session: [`CoreEndpoint`] (simulation process) and [`HapticEndpoint`]
//! (haptic-loop process), and the handshake between them.
//!
//! Handshake: each side re-publishes its [`Hello`] every [`HELLO_PERIOD`] on its own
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

use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::services;
use crate::validate::ToolStateError;
use crate::wire::{ForceModel, Hello, MessageKind, PROTOCOL_VERSION, Role, Status, ToolState};

type Pub<T> = Publisher<ipc::Service, T, ()>;
type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// How often each side re-publishes its [`Hello`].
pub const HELLO_PERIOD: Duration = Duration::from_millis(100);
/// A peer from which nothing (hello, status or data) arrived for this long is not alive.
pub const PEER_TIMEOUT: Duration = Duration::from_millis(500);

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

fn port_error(service: String, e: impl core::fmt::Debug) -> IpcError {
    IpcError::PortCreate {
        service,
        reason: format!("{e:?}"),
    }
}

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
            NodeState::Alive(v) => out.push(NodeInfo {
                name: v
                    .details()
                    .as_ref()
                    .map(|d| d.name().to_string())
                    .unwrap_or_default(),
                alive: true,
            }),
            NodeState::Dead(v) => out.push(NodeInfo {
                name: v
                    .details()
                    .as_ref()
                    .map(|d| d.name().to_string())
                    .unwrap_or_default(),
                alive: false,
            }),
            _ => {}
        }
        CallbackProgression::Continue
    });
    out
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

fn create_node(session: &str, role: Role) -> Result<Node<ipc::Service>, IpcError> {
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

/// Hello exchange shared by both endpoints.
#[derive(Debug)]
struct Handshake {
    own: Hello,
    publisher: Pub<Hello>,
    subscriber: Sub<Hello>,
    last_sent: Option<Instant>,
    peer: Option<Hello>,
    last_seen: Option<Instant>,
    refused: Option<HandshakeError>,
    peer_restarts: u64,
}

impl Handshake {
    fn open(node: &Node<ipc::Service>, session: &str, own: Hello, peer_role: Role) -> Result<Self, IpcError> {
        let own_role = if own.role == Role::Core as u32 {
            Role::Core
        } else {
            Role::Haptic
        };
        let out = services::hello_service(node, session, own_role)?;
        let inp = services::hello_service(node, session, peer_role)?;
        let publisher = out
            .publisher_builder()
            .create()
            .map_err(|e| port_error(services::hello_service_name(session, own_role), e))?;
        let subscriber = inp
            .subscriber_builder()
            .create()
            .map_err(|e| port_error(services::hello_service_name(session, peer_role), e))?;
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

    fn poll(&mut self, now: Instant) -> Result<PeerState, HandshakeError> {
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
        if let Some(e) = self.refused {
            return Err(e);
        }
        Ok(self.state(now))
    }

    fn state(&self, now: Instant) -> PeerState {
        match (self.peer, self.last_seen) {
            (Some(p), Some(t)) if now.duration_since(t) <= PEER_TIMEOUT => PeerState::Connected(p),
            (Some(p), _) => PeerState::Lost(p),
            _ => PeerState::Waiting,
        }
    }

    fn seen(&mut self, now: Instant) {
        if self.peer.is_some() {
            self.last_seen = Some(now);
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<Hello, HandshakeError> {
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

/// Counters of the core side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CoreCounters {
    /// Tool states received (valid or not).
    pub tool_states_received: u64,
    /// Tool states that failed [`ToolState::validate`] and were dropped.
    pub tool_states_rejected: u64,
    /// Force models published.
    pub force_models_sent: u64,
    /// Times a haptic peer with a new instance id replaced the previous one.
    pub peer_restarts: u64,
}

/// The core (simulation) end of a session.
///
/// # Examples
///
/// ```no_run
/// use incise_ipc::{CoreEndpoint, ForceModel};
/// let mut core = CoreEndpoint::open("demo")?;
/// let mut states = Vec::new();
/// loop {
///     core.latest_tool_states(&mut states)?;
///     for s in &states {
///         let mut m = ForceModel::zero(s.tool_id, s.sequence);
///         m.x0 = s.position;
///         core.publish_force(&m)?;
///     }
/// #   break;
/// }
/// # Ok::<(), incise_ipc::IpcError>(())
/// ```
#[derive(Debug)]
pub struct CoreEndpoint {
    session: String,
    handshake: Handshake,
    tool_states: Sub<ToolState>,
    forces: Pub<ForceModel>,
    status: Pub<Status>,
    peer_status: Sub<Status>,
    counters: CoreCounters,
    last_rejection: Option<ToolStateError>,
    _node: Node<ipc::Service>,
}

impl CoreEndpoint {
    /// Opens the core end of `session` (creating the services if the haptic side is not there).
    pub fn open(session: &str) -> Result<Self, IpcError> {
        Self::open_with_version(session, PROTOCOL_VERSION)
    }

    /// Like [`open`](Self::open) but announcing another protocol version: only for tests of the
    /// mismatch handling.
    #[doc(hidden)]
    pub fn open_with_version(session: &str, version: u32) -> Result<Self, IpcError> {
        services::check_session(session)?;
        let node = create_node(session, Role::Core)?;
        let mut own = Hello::new(Role::Core, &[]);
        own.header.protocol_version = version;
        let handshake = Handshake::open(&node, session, own, Role::Haptic)?;
        let name = |c| services::data_service_name(session, version, c);
        let ts = services::tool_state_service(&node, session, version)?;
        let fm = services::force_model_service(&node, session, version)?;
        let st = services::status_service(&node, session, version, Role::Core)?;
        let ps = services::status_service(&node, session, version, Role::Haptic)?;
        Ok(Self {
            session: session.to_string(),
            handshake,
            tool_states: ts
                .subscriber_builder()
                .create()
                .map_err(|e| port_error(name(services::TOOL_STATE), e))?,
            forces: fm
                .publisher_builder()
                .create()
                .map_err(|e| port_error(name(services::FORCE_MODEL), e))?,
            status: st
                .publisher_builder()
                .create()
                .map_err(|e| port_error(name(services::STATUS_CORE), e))?,
            peer_status: ps
                .subscriber_builder()
                .create()
                .map_err(|e| port_error(name(services::STATUS_HAPTIC), e))?,
            counters: CoreCounters::default(),
            last_rejection: None,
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

    /// Re-publishes our hello when due and reads the haptic side's; never blocks.
    pub fn poll_handshake(&mut self) -> Result<PeerState, HandshakeError> {
        let r = self.handshake.poll(Instant::now());
        self.counters.peer_restarts = self.handshake.peer_restarts;
        r
    }

    /// Polls until a haptic peer of our version is connected, or `timeout` passes.
    pub fn wait_for_peer(&mut self, timeout: Duration) -> Result<Hello, HandshakeError> {
        self.handshake.wait(timeout)
    }

    /// Whether the haptic side was heard from within [`PEER_TIMEOUT`] (as of the last poll).
    pub fn peer_alive(&self) -> bool {
        matches!(self.handshake.state(Instant::now()), PeerState::Connected(_))
    }

    /// Replaces `out` with the newest valid state of each tool received since the last call
    /// (empty when nothing new arrived). Invalid states are counted in
    /// [`counters`](Self::counters), remembered in [`last_rejection`](Self::last_rejection) and
    /// dropped. Also polls the handshake (a mismatch shows in [`poll_handshake`](Self::poll_handshake)).
    pub fn latest_tool_states(&mut self, out: &mut Vec<ToolState>) -> Result<usize, IpcError> {
        out.clear();
        let now = Instant::now();
        let _ = self.poll_handshake();
        loop {
            let sample = self.tool_states.receive().map_err(|e| IpcError::Receive {
                service: services::TOOL_STATE,
                reason: format!("{e:?}"),
            })?;
            let Some(sample) = sample else { break };
            let s = *sample.payload();
            self.counters.tool_states_received += 1;
            self.handshake.seen(now);
            if let Err(e) = s.validate() {
                self.counters.tool_states_rejected += 1;
                self.last_rejection = Some(e);
                continue;
            }
            match out.iter_mut().find(|o| o.tool_id == s.tool_id) {
                Some(o) => *o = s,
                None => out.push(s),
            }
        }
        Ok(out.len())
    }

    /// Publishes a force model for one tool.
    /// The model is stamped with this core's tag ([`ForceModel::core_tag`]).
    pub fn publish_force(&mut self, model: &ForceModel) -> Result<(), IpcError> {
        let mut m = *model;
        m.core_tag = self.handshake.own.instance_id as u32;
        self.forces.send_copy(m).map_err(|e| IpcError::Send {
            service: services::FORCE_MODEL,
            reason: format!("{e:?}"),
        })?;
        self.counters.force_models_sent += 1;
        Ok(())
    }

    /// Publishes the core's status.
    pub fn publish_status(&mut self, status: &Status) -> Result<(), IpcError> {
        self.status.send_copy(*status).map_err(|e| IpcError::Send {
            service: services::STATUS_CORE,
            reason: format!("{e:?}"),
        })?;
        Ok(())
    }

    /// The newest status of the haptic side since the last call, if any.
    pub fn peer_status(&mut self) -> Option<Status> {
        let mut newest = None;
        while let Ok(Some(s)) = self.peer_status.receive() {
            newest = Some(*s.payload());
        }
        if newest.is_some() {
            self.handshake.seen(Instant::now());
        }
        newest
    }

    /// Counters of received, rejected and sent messages.
    pub fn counters(&self) -> CoreCounters {
        self.counters
    }

    /// The reason the most recent rejected tool state was rejected.
    pub fn last_rejection(&self) -> Option<ToolStateError> {
        self.last_rejection
    }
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
#[derive(Debug)]
pub struct HapticEndpoint {
    session: String,
    handshake: Handshake,
    tool_states: Pub<ToolState>,
    forces: Sub<ForceModel>,
    status: Pub<Status>,
    peer_status: Sub<Status>,
    _node: Node<ipc::Service>,
}

impl HapticEndpoint {
    /// Connects the haptic end of `session` with our `hello` (role forced to haptic; the protocol
    /// version is taken from `hello.header`). Does not wait for the core.
    pub fn connect(session: &str, mut hello: Hello) -> Result<Self, IpcError> {
        services::check_session(session)?;
        hello.role = Role::Haptic as u32;
        let version = hello.header.protocol_version;
        let node = create_node(session, Role::Haptic)?;
        let handshake = Handshake::open(&node, session, hello, Role::Core)?;
        let name = |c| services::data_service_name(session, version, c);
        let ts = services::tool_state_service(&node, session, version)?;
        let fm = services::force_model_service(&node, session, version)?;
        let st = services::status_service(&node, session, version, Role::Haptic)?;
        let ps = services::status_service(&node, session, version, Role::Core)?;
        Ok(Self {
            session: session.to_string(),
            handshake,
            tool_states: ts
                .publisher_builder()
                .create()
                .map_err(|e| port_error(name(services::TOOL_STATE), e))?,
            forces: fm
                .subscriber_builder()
                .create()
                .map_err(|e| port_error(name(services::FORCE_MODEL), e))?,
            status: st
                .publisher_builder()
                .create()
                .map_err(|e| port_error(name(services::STATUS_HAPTIC), e))?,
            peer_status: ps
                .subscriber_builder()
                .create()
                .map_err(|e| port_error(name(services::STATUS_CORE), e))?,
            _node: node,
        })
    }

    /// The session name.
    pub fn session(&self) -> &str {
        &self.session
    }

    /// Our hello.
    pub fn hello(&self) -> &Hello {
        &self.handshake.own
    }

    /// Re-publishes our hello when due and reads the core's; never blocks.
    pub fn poll_handshake(&mut self) -> Result<PeerState, HandshakeError> {
        self.handshake.poll(Instant::now())
    }

    /// Polls until a core of our version is connected, or `timeout` passes.
    pub fn wait_for_peer(&mut self, timeout: Duration) -> Result<Hello, HandshakeError> {
        self.handshake.wait(timeout)
    }

    /// Whether the core was heard from within [`PEER_TIMEOUT`] (as of the last poll).
    pub fn peer_alive(&self) -> bool {
        matches!(self.handshake.state(Instant::now()), PeerState::Connected(_))
    }

    /// Times a core with a new instance id replaced the previous one.
    pub fn peer_restarts(&self) -> u64 {
        self.handshake.peer_restarts
    }

    /// Publishes a tool state as given (no validation: the core validates).
    pub fn publish_tool_state(&mut self, state: &ToolState) -> Result<(), IpcError> {
        self.tool_states.send_copy(*state).map_err(|e| IpcError::Send {
            service: services::TOOL_STATE,
            reason: format!("{e:?}"),
        })?;
        Ok(())
    }

    /// The oldest buffered force model (of any tool), unvalidated; `None` when drained.
    pub fn receive_force_model(&mut self) -> Result<Option<ForceModel>, IpcError> {
        let s = self.forces.receive().map_err(|e| IpcError::Receive {
            service: services::FORCE_MODEL,
            reason: format!("{e:?}"),
        })?;
        Ok(s.map(|s| {
            self.handshake.seen(Instant::now());
            *s.payload()
        }))
    }

    /// Publishes the haptic loop's status.
    pub fn publish_status(&mut self, status: &Status) -> Result<(), IpcError> {
        self.status.send_copy(*status).map_err(|e| IpcError::Send {
            service: services::STATUS_HAPTIC,
            reason: format!("{e:?}"),
        })?;
        Ok(())
    }

    /// The newest status of the core since the last call, if any.
    pub fn peer_status(&mut self) -> Option<Status> {
        let mut newest = None;
        while let Ok(Some(s)) = self.peer_status.receive() {
            newest = Some(*s.payload());
        }
        newest
    }
}
