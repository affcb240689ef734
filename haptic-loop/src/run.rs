//! The haptic loop: one tick per period, reading the device, publishing the tool state, taking
//! the newest force model, rendering it through the [`ForceFilter`], and measuring everything.
//!
//! Nothing in the tick allocates: the send-time ring, histograms, force log and record buffers
//! are allocated before the first tick, and the iceoryx2 calls used per tick (`send_copy`,
//! `receive`) copy into pre-mapped shared memory. Nothing blocks on the core: every receive is
//! a non-blocking poll, and a silent core only triggers the watchdog fade.

use std::time::{Duration, Instant};

use incise_ipc::wire::{Role, now_ns, state};
use incise_ipc::{
    HandshakeError, HapticEndpoint, Hello, IpcError, PROTOCOL_VERSION, PeerState, Status, ToolState,
};

use crate::device::HapticDevice;
use crate::safety::{ForceFilter, SafetyParameters};
use crate::stats::LoopStats;

/// Entries of the sequence → send-time ring (4 s at 1 kHz).
const SEND_RING: usize = 4096;
/// Ticks between two [`Status`] messages.
const STATUS_EVERY: u64 = 100;
/// Most ticks a force log or record keeps when the run length is not known (10 min at 1 kHz).
pub const DEFAULT_LOG_CAPACITY: usize = 600_000;

/// Parameters of [`run_loop`].
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Session name (service prefix). Required.
    pub session: String,
    /// Tool id of this device. Default 0.
    pub tool_id: u32,
    /// Nominal period. Default 1 ms (1 kHz).
    pub period: Duration,
    /// Time before each deadline spent spinning instead of sleeping. Default 200 µs.
    pub spin: Duration,
    /// Force limits and watchdog (the device's own limits are applied on top).
    pub safety: SafetyParameters,
    /// Stop after this long. Default: until the device finishes (plus `tail`) or a stop request.
    pub duration: Option<Duration>,
    /// Time the loop keeps running after the device reports `finished`. Default 200 ms.
    pub tail: Duration,
    /// Keep a per-tick force log of at most this many ticks (0: none).
    pub force_log_capacity: usize,
    /// Keep the sent tool states, at most this many (0: none).
    pub record_capacity: usize,
    /// Protocol version announced; only tests set anything but [`PROTOCOL_VERSION`].
    pub protocol_version: u32,
}

impl LoopConfig {
    /// Defaults for `session`: 1 kHz, 200 µs spin, 5 N, 500 N/s, 50 ms watchdog, no logs.
    pub fn new(session: &str) -> Self {
        Self {
            session: session.to_string(),
            tool_id: 0,
            period: Duration::from_millis(1),
            spin: Duration::from_micros(200),
            safety: SafetyParameters::default(),
            duration: None,
            tail: Duration::from_millis(200),
            force_log_capacity: 0,
            record_capacity: 0,
            protocol_version: PROTOCOL_VERSION,
        }
    }
}

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitReason {
    /// `duration` elapsed.
    Duration,
    /// The device finished and the tail elapsed.
    DeviceFinished,
    /// The stop callback asked (SIGINT/SIGTERM in the binary).
    Signal,
    /// The core speaks another protocol version.
    VersionMismatch,
}

impl ExitReason {
    /// The `exit_reason` string of the stats JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Duration => "duration",
            Self::DeviceFinished => "device_finished",
            Self::Signal => "signal",
            Self::VersionMismatch => "version_mismatch",
        }
    }
}

/// One row of the force log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLogEntry {
    /// Loop time, s.
    pub t: f64,
    /// Rendered force, N.
    pub force: [f32; 3],
    /// Time since the last accepted force model, ms (negative: none yet).
    pub model_age_ms: f32,
}

/// What a run of the loop produced.
#[derive(Debug, Clone)]
pub struct LoopReport {
    pub exit_reason: ExitReason,
    /// Set when the exit reason is [`ExitReason::VersionMismatch`].
    pub handshake_error: Option<HandshakeError>,
    pub stats: LoopStats,
    pub elapsed: Duration,
    pub device_name: String,
    /// Limits actually enforced (CLI and device, the smaller of each).
    pub safety: SafetyParameters,
    pub core_connected: bool,
    pub core_restarts: u64,
    pub force_log: Vec<ForceLogEntry>,
    pub record: Vec<ToolState>,
}

/// Per-tick state besides the stats (kept together so the tick function stays short).
struct TickState {
    seq: u64,
    ring: Vec<(u64, Duration)>,
    last_rtt_seq: u64,
    core_instance: u64,
    core_connected: bool,
    core_restarts: u64,
    had_model: bool,
    was_expired: bool,
    prev_force: [f32; 3],
}

/// Runs the loop until `duration`, the device's end (+ tail), a version mismatch, or `stop()`
/// returns true (checked once per tick). Connects to the session first; never waits for the core.
///
/// # Examples
///
/// ```no_run
/// use std::time::Duration;
/// use incise_haptic_loop::{DeviceLimits, LoopConfig, NullDevice, run_loop};
/// let mut config = LoopConfig::new("demo");
/// config.duration = Some(Duration::from_secs(2));
/// let mut device = NullDevice::new(DeviceLimits { max_force: 5.0, max_force_rate: 500.0 });
/// let report = run_loop(&config, &mut device, &|| false)?;
/// println!("missed {} of {} deadlines", report.stats.missed_deadlines, report.stats.ticks);
/// # Ok::<(), incise_ipc::IpcError>(())
/// ```
pub fn run_loop(
    config: &LoopConfig,
    device: &mut dyn HapticDevice,
    stop: &dyn Fn() -> bool,
) -> Result<LoopReport, IpcError> {
    let limits = device.limits();
    let safety = SafetyParameters {
        max_force: config.safety.max_force.min(limits.max_force),
        max_force_rate: config.safety.max_force_rate.min(limits.max_force_rate),
        ..config.safety
    };
    let mut hello = Hello::new(Role::Haptic, &[config.tool_id]);
    hello.header.protocol_version = config.protocol_version;
    hello.max_force = safety.max_force;
    hello.max_force_rate = safety.max_force_rate;
    hello.period_us = config.period.as_micros() as u32;
    let mut endpoint = HapticEndpoint::connect(&config.session, hello)?;
    let mut filter = ForceFilter::new(safety);
    let mut stats = LoopStats::default();
    let mut force_log = Vec::with_capacity(config.force_log_capacity);
    let mut record = Vec::with_capacity(config.record_capacity);
    let mut ts = TickState {
        seq: 0,
        ring: vec![(0, Duration::ZERO); SEND_RING],
        last_rtt_seq: 0,
        core_instance: 0,
        core_connected: false,
        core_restarts: 0,
        had_model: false,
        was_expired: true,
        prev_force: [0.0; 3],
    };
    let mut status = Status::new(Role::Haptic, endpoint.hello().instance_id);
    let start = Instant::now();
    let mut rate = crate::rate::RateControl::new(config.period, config.spin, start);
    let mut prev = start;
    let mut finished_at: Option<Duration> = None;
    let period_us = config.period.as_secs_f64() * 1e6;
    let (exit_reason, handshake_error) = loop {
        let woke = rate.wait();
        let now = woke - start;
        let dt = woke - prev;
        prev = woke;
        if stats.ticks > 0 {
            let us = dt.as_secs_f64() * 1e6;
            stats.period.add(us);
            stats.jitter.add((us - period_us).abs());
            if us > 1.5 * period_us {
                stats.missed_deadlines += 1;
            }
        }
        if stop() {
            break (ExitReason::Signal, None);
        }
        if config.duration.is_some_and(|d| now >= d) {
            break (ExitReason::Duration, None);
        }
        let sample = device.read(now);
        if sample.finished {
            let at = *finished_at.get_or_insert(now);
            if config.duration.is_none() && now - at >= config.tail {
                break (ExitReason::DeviceFinished, None);
            }
        }
        ts.seq += 1;
        let mut msg = ToolState::new(
            config.tool_id,
            ts.seq,
            sample.position,
            sample.orientation,
            sample.jaw,
        );
        msg.header.protocol_version = config.protocol_version;
        msg.buttons = sample.buttons;
        msg.timestamp_ns = now_ns();
        if endpoint.publish_tool_state(&msg).is_err() {
            stats.send_errors += 1;
        }
        ts.ring[(ts.seq as usize) % SEND_RING] = (ts.seq, start.elapsed());
        if record.len() < record.capacity() {
            record.push(msg);
        } else if config.record_capacity > 0 {
            stats.record_dropped += 1;
        }
        take_models(
            &mut endpoint,
            &mut filter,
            &mut stats,
            &mut ts,
            config,
            start,
            now,
        );
        if let Err(e) = poll_core(&mut endpoint, &mut filter, &mut ts) {
            device.apply_force([0.0; 3]);
            break (ExitReason::VersionMismatch, Some(e));
        }
        let f = filter.update(sample.position, now, dt.as_secs_f32());
        device.apply_force(f);
        account_force(&mut stats, &mut ts, &filter, f, now, dt);
        if force_log.len() < force_log.capacity() {
            let age = if ts.had_model {
                (now.saturating_sub(filter.model_received_at())).as_secs_f32() * 1e3
            } else {
                -1.0
            };
            force_log.push(ForceLogEntry {
                t: now.as_secs_f64(),
                force: f,
                model_age_ms: age,
            });
        } else if config.force_log_capacity > 0 {
            stats.force_log_dropped += 1;
        }
        stats.ticks += 1;
        if stats.ticks % STATUS_EVERY == 0 {
            status.state = state::RUNNING;
            status.ticks = stats.ticks;
            status.messages_sent = ts.seq;
            status.messages_received = stats.models_received;
            status.messages_rejected = stats.models_rejected;
            status.missed_deadlines = stats.missed_deadlines;
            let _ = endpoint.publish_status(&status);
        }
    };
    device.apply_force([0.0; 3]);
    status.state = state::STOPPING;
    let _ = endpoint.publish_status(&status);
    Ok(LoopReport {
        exit_reason,
        handshake_error,
        stats,
        elapsed: start.elapsed(),
        device_name: device.name().to_string(),
        safety,
        core_connected: ts.core_connected,
        core_restarts: ts.core_restarts,
        force_log,
        record,
    })
}

/// Drains the force-model channel, accepting the newest valid, fresh model for our tool.
fn take_models(
    endpoint: &mut HapticEndpoint,
    filter: &mut ForceFilter,
    stats: &mut LoopStats,
    ts: &mut TickState,
    config: &LoopConfig,
    start: Instant,
    now: Duration,
) {
    while let Ok(Some(m)) = endpoint.receive_force_model() {
        stats.models_received += 1;
        if m.tool_id != config.tool_id {
            stats.models_other_tool += 1;
            continue;
        }
        // Only the core we are connected to (its hello's instance id) may drive the device.
        if ts.core_instance == 0 || m.core_tag != ts.core_instance as u32 {
            stats.models_foreign += 1;
            continue;
        }
        if m.validate().is_err() || m.sequence == 0 || m.sequence > ts.seq {
            stats.models_rejected += 1;
            continue;
        }
        if filter.model().is_some_and(|c| m.sequence < c.sequence) {
            stats.models_late += 1;
            continue;
        }
        let (sent_seq, sent_at) = ts.ring[(m.sequence as usize) % SEND_RING];
        if sent_seq != m.sequence || now.saturating_sub(sent_at) > config.safety.watchdog {
            stats.models_late += 1;
            continue;
        }
        if m.sequence > ts.last_rtt_seq {
            stats
                .round_trip
                .add(start.elapsed().saturating_sub(sent_at).as_secs_f64() * 1e6);
            ts.last_rtt_seq = m.sequence;
        }
        filter.set_model(m, now);
        stats.models_accepted += 1;
        ts.had_model = true;
    }
}

/// Polls the handshake; a core restart drops the old model. Only a version mismatch is fatal.
fn poll_core(
    endpoint: &mut HapticEndpoint,
    filter: &mut ForceFilter,
    ts: &mut TickState,
) -> Result<(), HandshakeError> {
    match endpoint.poll_handshake() {
        Err(e @ HandshakeError::VersionMismatch { .. }) => return Err(e),
        Ok(PeerState::Connected(h)) => {
            ts.core_connected = true;
            if h.instance_id != ts.core_instance {
                if ts.core_instance != 0 {
                    ts.core_restarts += 1;
                    filter.clear_model();
                }
                ts.core_instance = h.instance_id;
            }
        }
        _ => {}
    }
    Ok(())
}

fn account_force(
    stats: &mut LoopStats,
    ts: &mut TickState,
    filter: &ForceFilter,
    f: [f32; 3],
    now: Duration,
    dt: Duration,
) {
    let n = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    stats.max_force = stats.max_force.max(n);
    let d = [
        f[0] - ts.prev_force[0],
        f[1] - ts.prev_force[1],
        f[2] - ts.prev_force[2],
    ];
    let dn = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if dt > Duration::ZERO {
        stats.max_force_rate = stats.max_force_rate.max(dn / dt.as_secs_f32());
    }
    ts.prev_force = f;
    let expired = filter.expired(now);
    if ts.had_model && expired {
        stats.watchdog_expired_ticks += 1;
        if !ts.was_expired {
            stats.watchdog_fades += 1;
        }
    }
    ts.was_expired = expired;
}
