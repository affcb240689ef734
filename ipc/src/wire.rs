//! The messages on the wire: fixed-size `#[repr(C)]` Pod structs with a [`MessageHeader`] first.
//!
//! Every field is an integer or `[f32; N]`; padding is explicit (`_pad*`, always zero); sizes are
//! asserted at compile time. Times are nanoseconds of the sender's clock (informational only:
//! latency is measured by the sender of a [`ToolState`] on its own clock).

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// Version of the data messages ([`ToolState`], [`ForceModel`], [`Status`]). Bump on any layout
/// or meaning change; the [`Hello`] layout never changes.
pub const PROTOCOL_VERSION: u32 = 2;

/// Most tools one session carries (sizes [`Hello::tool_ids`] and the subscriber buffers).
pub const MAX_TOOLS: usize = 8;

/// What a message is; stored in [`MessageHeader::kind`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    ToolState = 1,
    ForceModel = 2,
    Status = 3,
    Hello = 4,
}

/// First field of every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
#[type_name("incise::MessageHeader")]
pub struct MessageHeader {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub protocol_version: u32,
    /// `size_of` the whole message in bytes.
    pub message_size: u32,
    /// A [`MessageKind`] as `u32`.
    pub kind: u32,
    /// Always zero.
    pub _pad: u32,
}

impl MessageHeader {
    /// The header for a message of type `T` of our protocol version.
    pub const fn new(kind: MessageKind, size: usize) -> Self {
        Self {
            protocol_version: PROTOCOL_VERSION,
            message_size: size as u32,
            kind: kind as u32,
            _pad: 0,
        }
    }
}

/// Bit flags of [`ToolState::buttons`].
pub mod buttons {
    /// Primary device button (e.g. "cut enabled").
    pub const PRIMARY: u32 = 1;
    /// Secondary device button.
    pub const SECONDARY: u32 = 2;
    /// Set on the last state of a scripted stroke.
    pub const STROKE_END: u32 = 1 << 31;
}

/// Tool pose sent by the haptic loop every tick (1 kHz).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("incise::ToolState")]
pub struct ToolState {
    pub header: MessageHeader,
    /// Increases by one per tick of the sending loop, starting at 1 (0 = never sent).
    pub sequence: u64,
    /// Sender's clock, nanoseconds.
    pub timestamp_ns: u64,
    pub tool_id: u32,
    /// [`buttons`] flags.
    pub buttons: u32,
    /// Tool origin, mesh units.
    pub position: [f32; 3],
    /// Unit quaternion `[x, y, z, w]`.
    pub orientation: [f32; 4],
    /// Jaw angle, radians.
    pub jaw: f32,
}

/// Bit flags of [`ForceModel::contact_flags`].
pub mod contact {
    /// The tool touches the tissue.
    pub const TOUCHING: u32 = 1;
    /// The tool is cutting.
    pub const CUTTING: u32 = 2;
    /// The object this tool touches had a step rolled back and runs on its fallback
    /// integrator: the haptic side fades this tool's force to zero until the flag clears
    /// (then the force returns through its rate limit). A flag bit only: no layout change, no
    /// version bump (a peer that does not know it renders the model as before).
    pub const UNSTABLE: u32 = 4;
}

/// Local linear contact model `F(x) = F0 + K (x - x0)` published by the core per tool.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("incise::ForceModel")]
pub struct ForceModel {
    pub header: MessageHeader,
    /// `sequence` of the [`ToolState`] this model answers.
    pub sequence: u64,
    /// Sender's clock, nanoseconds.
    pub timestamp_ns: u64,
    pub tool_id: u32,
    /// [`contact`] flags.
    pub contact_flags: u32,
    /// Force at `x0`, newtons.
    pub f0: [f32; 3],
    /// Stiffness `dF/dx`, row-major 3x3, N per mesh unit.
    pub k: [f32; 9],
    /// Linearisation point, mesh units.
    pub x0: [f32; 3],
    /// The low 32 bits of the publishing core's [`Hello::instance_id`], stamped by
    /// `CoreEndpoint::publish_force`: the haptic loop renders only models of the core it
    /// is connected to (not a second or a previous core on the same session).
    pub core_tag: u32,
    /// Largest |F| the model gives anywhere, N ([`ForceModel::evaluate`] clamps to it); 0 =
    /// no bound of the model's own (the haptic loop's device limit still applies). The core
    /// sends the largest force the tissue can exert: no contact force exceeds the breaking
    /// force of its material (it cuts first), so extrapolating `F0 + K (x − x0)` past it
    /// while a model is stale (tens of ms under load) would render a force the tissue
    /// cannot produce. Added in protocol version 2.
    pub max_force: f32,
    /// Always zero.
    pub _pad: u32,
}

/// Who sends a [`Status`] or [`Hello`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Core = 1,
    Haptic = 2,
}

/// [`Status::state`] values.
pub mod state {
    pub const STARTING: u32 = 0;
    pub const RUNNING: u32 = 1;
    pub const STOPPING: u32 = 2;
}

/// Periodic liveness and counters of either process.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
#[type_name("incise::Status")]
pub struct Status {
    pub header: MessageHeader,
    /// A [`Role`] as `u32`.
    pub who: u32,
    /// A [`state`] value.
    pub state: u32,
    /// Random per process start; a change means the peer restarted.
    pub instance_id: u64,
    /// Loop ticks (haptic) or simulation steps (core).
    pub ticks: u64,
    pub messages_sent: u64,
    pub messages_received: u64,
    pub messages_rejected: u64,
    /// Haptic: periods longer than 1.5x nominal. Core: unused (0).
    pub missed_deadlines: u64,
}

/// Handshake message, re-published periodically by both sides on a version-independent service.
///
/// This layout is frozen for all protocol versions (new fields go into `_reserved`), so a peer of
/// any version can read it and report a clear mismatch.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("incise::Hello")]
pub struct Hello {
    pub header: MessageHeader,
    /// A [`Role`] as `u32`.
    pub role: u32,
    /// Number of valid entries in `tool_ids`.
    pub tool_count: u32,
    /// Random per process start; a change means the peer restarted.
    pub instance_id: u64,
    pub pid: u32,
    pub _pad: u32,
    pub tool_ids: [u32; MAX_TOOLS],
    /// Device force limit, N (haptic; 0 from the core).
    pub max_force: f32,
    /// Device force-rate limit, N/s (haptic; 0 from the core).
    pub max_force_rate: f32,
    /// Nominal loop period, microseconds (haptic; 0 from the core).
    pub period_us: u32,
    pub _reserved: [u32; 11],
}

const _: () = assert!(size_of::<MessageHeader>() == 16);
const _: () = assert!(size_of::<ToolState>() == 72);
const _: () = assert!(size_of::<ForceModel>() == 112);
const _: () = assert!(size_of::<Status>() == 72);
const _: () = assert!(size_of::<Hello>() == 128);
const _: () = assert!(align_of::<ToolState>() == 8 && align_of::<ForceModel>() == 8);
const _: () = assert!(
    contact::TOUCHING & contact::CUTTING == 0
        && (contact::TOUCHING | contact::CUTTING) & contact::UNSTABLE == 0
);

impl ToolState {
    /// A state of our protocol version with the given pose.
    pub fn new(tool_id: u32, sequence: u64, position: [f32; 3], orientation: [f32; 4], jaw: f32) -> Self {
        Self {
            header: MessageHeader::new(MessageKind::ToolState, size_of::<Self>()),
            sequence,
            timestamp_ns: 0,
            tool_id,
            buttons: 0,
            position,
            orientation,
            jaw,
        }
    }
}

impl ForceModel {
    /// A zero-force model of our protocol version answering `sequence`.
    pub fn zero(tool_id: u32, sequence: u64) -> Self {
        Self {
            header: MessageHeader::new(MessageKind::ForceModel, size_of::<Self>()),
            sequence,
            timestamp_ns: 0,
            tool_id,
            contact_flags: 0,
            f0: [0.0; 3],
            k: [0.0; 9],
            x0: [0.0; 3],
            core_tag: 0,
            max_force: 0.0,
            _pad: 0,
        }
    }

    /// A model of our protocol version answering `sequence` (stamped with [`now_ns`]).
    pub fn new(
        tool_id: u32,
        sequence: u64,
        f0: [f32; 3],
        k: [f32; 9],
        x0: [f32; 3],
        contact_flags: u32,
    ) -> Self {
        Self {
            timestamp_ns: now_ns(),
            contact_flags,
            f0,
            k,
            x0,
            ..Self::zero(tool_id, sequence)
        }
    }

    /// `F0 + K (x - x0)`, scaled down to magnitude [`ForceModel::max_force`] when that is
    /// positive and the force longer.
    ///
    /// # Examples
    ///
    /// ```
    /// let mut m = incise_ipc::ForceModel::zero(0, 1);
    /// m.f0 = [0.0, 1.0, 0.0];
    /// m.k = [-100.0, 0.0, 0.0, 0.0, -100.0, 0.0, 0.0, 0.0, -100.0];
    /// assert_eq!(m.evaluate([0.0, 0.01, 0.0]), [0.0, 0.0, 0.0]);
    /// // Far from x0 the linear model would give 10 N; the bound holds it at 1.5 N.
    /// m.max_force = 1.5;
    /// assert_eq!(m.evaluate([0.0, -0.09, 0.0]), [0.0, 1.5, 0.0]);
    /// ```
    #[inline]
    pub fn evaluate(&self, x: [f32; 3]) -> [f32; 3] {
        let d = [x[0] - self.x0[0], x[1] - self.x0[1], x[2] - self.x0[2]];
        let k = &self.k;
        let f = [
            self.f0[0] + k[0] * d[0] + k[1] * d[1] + k[2] * d[2],
            self.f0[1] + k[3] * d[0] + k[4] * d[1] + k[5] * d[2],
            self.f0[2] + k[6] * d[0] + k[7] * d[1] + k[8] * d[2],
        ];
        let n = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        if self.max_force > 0.0 && n > self.max_force {
            let s = self.max_force / n;
            [f[0] * s, f[1] * s, f[2] * s]
        } else {
            f
        }
    }
}

impl Status {
    /// A status of our protocol version.
    pub fn new(who: Role, instance_id: u64) -> Self {
        Self {
            header: MessageHeader::new(MessageKind::Status, size_of::<Self>()),
            who: who as u32,
            instance_id,
            ..Zeroable::zeroed()
        }
    }
}

impl Hello {
    /// A hello of our protocol version; at most [`MAX_TOOLS`] ids are kept.
    pub fn new(role: Role, tool_ids: &[u32]) -> Self {
        let mut ids = [0u32; MAX_TOOLS];
        let n = tool_ids.len().min(MAX_TOOLS);
        ids[..n].copy_from_slice(&tool_ids[..n]);
        Self {
            header: MessageHeader::new(MessageKind::Hello, size_of::<Self>()),
            role: role as u32,
            tool_count: n as u32,
            instance_id: new_instance_id(),
            pid: std::process::id(),
            tool_ids: ids,
            ..Zeroable::zeroed()
        }
    }

    /// The valid tool ids.
    pub fn tools(&self) -> &[u32] {
        &self.tool_ids[..(self.tool_count as usize).min(MAX_TOOLS)]
    }
}

/// A process-unique id from the clock, the pid and a counter (not cryptographic).
pub fn new_instance_id() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let mut x = (t as u64) ^ ((std::process::id() as u64) << 32) ^ COUNTER.fetch_add(1, Ordering::Relaxed);
    // splitmix64 finaliser
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d049bb133111eb);
    (x ^ (x >> 31)) | 1
}

/// Nanoseconds of the system clock (the `timestamp_ns` of messages).
#[inline]
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
